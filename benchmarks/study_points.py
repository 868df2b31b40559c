"""What the study scripts (policy_swap.py, fidelity.py, robustness.py) share: their command line
and the learned runs of each point of a study."""

from __future__ import annotations

import argparse
from collections.abc import Iterator

from evopolctl.store import RolloutStore
from evopolctl.study import summarize_study


def study_parser(doc: str) -> argparse.ArgumentParser:
    """``STUDY --db URL [--variant NAME]``, described by the first line of ``doc``."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("study")
    ap.add_argument("--db", required=True, help="the study's store (SQLAlchemy URL or SQLite path)")
    ap.add_argument("--variant", default="evolving", help="the learned variant")
    return ap


def learned_points(store: RolloutStore, study: str, variant: str) -> Iterator[tuple[dict, list[dict]]]:
    """Each point of ``study`` that has learned runs of ``variant``, with their per-seed
    summaries (``run``, ``seed``, ``best_rollout``, ...; ``evopolctl study --json``)."""
    for point in summarize_study(store, study)["points"]:
        seeds = point["variants"].get(variant, {}).get("per_seed", [])
        if seeds:
            yield point, seeds


def label(overrides: dict) -> str:
    """A point's swept settings, short: ``spring_stiffness=156, step_length=0.1``."""
    return ", ".join(f"{k.rsplit('.', 1)[-1]}={v}" for k, v in overrides.items())
