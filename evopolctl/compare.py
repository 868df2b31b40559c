"""Fixed vs evolving parametrization over many seeds (the paper's Fig. 4 and 6).

Each (variant, seed) is an ordinary run in the store, tagged with a comparison group, so the
comparison can be summarised, reported and extended from the store alone.
"""

from __future__ import annotations

import time
from concurrent.futures import as_completed
from typing import Callable

import numpy as np

from evopolctl.config import Experiment
from evopolctl.loop import RolloutEvent, fixed_variant, learn, start_run
from evopolctl.store.domain import RunInfo
from evopolctl.store.store import RolloutStore
from evopolctl.workers import Backend, make_pool

VARIANTS = ("fixed", "evolving")


def variants_of(experiment: Experiment) -> dict[str, Experiment]:
    """``fixed``: ``knots_to`` knots throughout; ``evolving``: the file's own schedule."""
    return {"fixed": fixed_variant(experiment), "evolving": experiment}


def run_comparison(store: RolloutStore, experiment: Experiment, *, seeds: int, seed_base: int = 0,
                   source: str | None = None, group: str | None = None,
                   on_rollout: Callable[[str, int, RolloutEvent | None], None] | None = None,
                   workers: int = 1, backend: Backend = Backend.LOCAL, address: str | None = None) -> dict:
    """Learn every variant for seeds ``seed_base .. seed_base + seeds - 1``; return :func:`summarize`.

    All runs are created first, so their ids do not depend on the worker count. With one
    worker they are learned here, one after another, and ``on_rollout(variant, seed, event)``
    follows every rollout; with more, each run is learned whole by a worker process (which
    opens the store by its URL) and ``on_rollout(variant, seed, None)`` follows each run.
    """
    group = group or f"{experiment.name or experiment.task.kind}-compare-{int(time.time() * 1000)}"
    planned = []
    for variant, exp in variants_of(experiment).items():
        for seed in range(seed_base, seed_base + seeds):
            run = start_run(store, exp, seed=seed, name=f"{group}-{variant}-s{seed}", source=source,
                            group=group, variant=variant)
            planned.append((variant, seed, run))
    if workers == 1 and backend is Backend.LOCAL:
        for variant, seed, run in planned:
            callback = None if on_rollout is None else (lambda ev, v=variant, s=seed: on_rollout(v, s, ev))
            learn(store, run, on_rollout=callback)
    else:
        with make_pool(workers, backend, address) as pool:
            futures = {pool.submit(learn_by_id, store.url, run.run_id): (variant, seed) for variant, seed, run in planned}
            for future in as_completed(futures):
                future.result()
                if on_rollout is not None:
                    on_rollout(*futures[future], None)
    return summarize(store, group)


def learn_by_id(db_url: str, run_id: int) -> int:
    """Learn run ``run_id`` of the store at ``db_url`` to the end (the body of a worker job)."""
    with RolloutStore(db_url, create=False) as store:
        return learn(store, store.get_run(run_id)).n_rollouts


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
