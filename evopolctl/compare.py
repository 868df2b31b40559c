"""Fixed vs evolving parametrization over many seeds (the paper's Fig. 4 and 6).

Each (variant, seed) is an ordinary run in the store, tagged with a comparison group, so the
comparison can be summarised, reported and extended from the store alone.
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np

from evopolctl.config import Experiment
from evopolctl.loop import RolloutEvent, fixed_variant, learn, start_run
from evopolctl.store.domain import RunInfo
from evopolctl.store.store import RolloutStore

VARIANTS = ("fixed", "evolving")


def variants_of(experiment: Experiment) -> dict[str, Experiment]:
    """``fixed``: ``knots_to`` knots throughout; ``evolving``: the file's own schedule."""
    return {"fixed": fixed_variant(experiment), "evolving": experiment}


def run_comparison(store: RolloutStore, experiment: Experiment, *, seeds: int, seed_base: int = 0,
                   source: str | None = None, group: str | None = None,
                   on_rollout: Callable[[str, int, RolloutEvent], None] | None = None) -> dict:
    """Learn every variant for seeds ``seed_base .. seed_base + seeds - 1``; return :func:`summarize`."""
    group = group or f"{experiment.name or experiment.task.kind}-compare-{int(time.time() * 1000)}"
    for variant, exp in variants_of(experiment).items():
        for seed in range(seed_base, seed_base + seeds):
            run = start_run(store, exp, seed=seed, name=f"{group}-{variant}-s{seed}", source=source,
                            group=group, variant=variant)
            callback = None if on_rollout is None else (lambda ev, v=variant, s=seed: on_rollout(v, s, ev))
            learn(store, run, experiment=exp, on_rollout=callback)
    return summarize(store, group)


def group_runs(store: RolloutStore, group: str) -> dict[str, list[RunInfo]]:
    """The runs of a comparison group, by variant, in seed order."""
    runs: dict[str, list[RunInfo]] = {v: [] for v in VARIANTS}
    for run in store.list_runs():
        if run.config.get("group") == group and run.config.get("variant") in runs:
            runs[run.config["variant"]].append(run)
    for lst in runs.values():
        lst.sort(key=lambda r: r.seed)
    return runs


def reward_matrix(store: RolloutStore, runs: list[RunInfo]) -> np.ndarray:
    """Rewards of every rollout of each run, shape (n_runs, n_rollouts) (NaN where missing)."""
    rows = [[r.reward for r in store.rollouts(run.run_id)] for run in runs]
    width = max((len(r) for r in rows), default=0)
    out = np.full((len(rows), width), np.nan)
    for i, row in enumerate(rows):
        out[i, : len(row)] = row
    return out


def summarize(store: RolloutStore, group: str) -> dict:
    """Per variant: final reward mean and std, per-rollout mean and std curves, goal share."""
    doc: dict = {"group": group, "variants": {}}
    for variant, runs in group_runs(store, group).items():
        if not runs:
            continue
        rewards = reward_matrix(store, runs)
        finals = rewards[:, -1]
        last = [store.rollouts(run.run_id, start=run.n_rollouts - 1)[0] for run in runs]
        entry = {
            "runs": [run.run_id for run in runs],
            "seeds": [run.seed for run in runs],
            "final_mean": float(np.nanmean(finals)),
            # population std, as the reference code's std(x, 1)
            "final_std": float(np.nanstd(finals)),
            "final_resolution": sorted({r.resolution for r in last}),
            "mean": np.nanmean(rewards, axis=0).tolist(),
            "std": np.nanstd(rewards, axis=0).tolist(),
        }
        if all("reached_goal" in r.metrics for r in last):
            entry["goal_share"] = float(np.mean([r.metrics["reached_goal"] for r in last]))
        doc["variants"][variant] = entry
    return doc
