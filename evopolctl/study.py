"""Studies: comparisons repeated over swept settings (``compare --sweep-param``), summarised.

A study's runs are ordinary comparison runs; each records the study's name (``study``) and the
settings of its point (``overrides``) in its config, and belongs to the point's comparison
group (:func:`evopolctl.compare.point_group`).
"""

from __future__ import annotations

from evopolctl.compare import summarize
from evopolctl.store.store import RolloutStore


def study_groups(store: RolloutStore, study: str) -> list[tuple[dict, str]]:
    """The points of a study in the order their runs were created: (overrides, group)."""
    seen: dict[str, dict] = {}
    for run in store.list_runs():
        if run.config.get("study") == study and run.config["group"] not in seen:
            seen[run.config["group"]] = run.config["overrides"]
    return [(overrides, group) for group, overrides in seen.items()]


def summarize_study(store: RolloutStore, study: str) -> dict:
    """Per point of ``study``: its settings and the comparison's :func:`~evopolctl.compare.summarize`."""
    return {"study": study, "points": [{"overrides": overrides, **summarize(store, group)}
                                       for overrides, group in study_groups(store, study)]}
