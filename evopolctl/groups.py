"""A comparison group's runs and what they found, read from the store (no learning here).

:mod:`evopolctl.comparison` makes a group's runs; this module, the reports and
:mod:`evopolctl.study` read them: by variant (:func:`group_runs`, through the store's indexed
``group_name`` column), their rewards (:func:`reward_matrix`, :func:`summarize`) and, for
walking, their energies (:func:`energy_summary`).
"""

from __future__ import annotations

import numpy as np

from evopolctl.headline import Headline, headlines
from evopolctl.learners.factory import BASELINES
from evopolctl.store.domain import RolloutStatus, RunInfo
from evopolctl.store.store import RolloutStore

#: Every variant; ``fixed`` and ``evolving`` are the paper's comparison and the default.
VARIANTS = ("fixed", "evolving", *BASELINES)
DEFAULT_VARIANTS = ("fixed", "evolving")


def group_runs(store: RolloutStore, group: str) -> dict[str, list[RunInfo]]:
    """The runs of a comparison group, by variant, in seed order (fixed and evolving always present)."""
    runs: dict[str, list[RunInfo]] = {v: [] for v in VARIANTS}
    for run in store.list_runs(group=group):
        if run.config.get("variant") in runs:
            runs[run.config["variant"]].append(run)
    for lst in runs.values():
        lst.sort(key=lambda r: r.seed)
    return {v: lst for v, lst in runs.items() if lst or v in DEFAULT_VARIANTS}


def reward_matrix(store: RolloutStore, runs: list[RunInfo]) -> np.ndarray:
    """Rewards of the told rollouts of each run, shape (n_runs, n_rollouts) (NaN where missing)."""
    rows = [[r.reward for r in store.rollouts(run.run_id, told=True)] for run in runs]
    width = max((len(r) for r in rows), default=0)
    out = np.full((len(rows), width), np.nan)
    for i, row in enumerate(rows):
        out[i, : len(row)] = row
    return out


def summarize(store: RolloutStore, group: str) -> dict:
    """Per variant: the best in the task's units over seeds (``headline_mean``, ``headline_std``,
    ``headline``, ``headline_unit``), final reward mean and std, per-rollout mean and std
    curves, goal share.

    Runs with no told rollout yet (planned, not started) are left out; a run's final reward
    is that of its last told rollout.
    """
    doc: dict = {"group": group, "variants": {}}
    for variant, runs in group_runs(store, group).items():
        told = {run.run_id: store.rollouts(run.run_id, told=True) for run in runs}
        runs = [run for run in runs if told[run.run_id]]
        if not runs:
            continue
        rewards = reward_matrix(store, runs)
        last = [told[run.run_id][-1] for run in runs]
        finals = np.array([r.reward for r in last])
        entry = {
            "runs": [run.run_id for run in runs],
            "seeds": [run.seed for run in runs],
            "final_mean": float(np.mean(finals)),
            # population std, as the reference code's std(x, 1)
            "final_std": float(np.std(finals)),
            "final_resolution": sorted({r.resolution for r in last}),
            "mean": np.nanmean(rewards, axis=0).tolist(),
            "std": np.nanstd(rewards, axis=0).tolist(),
        }
        entry.update(_headline_stats(list(headlines(store, runs).values())))
        if all("reached_goal" in r.metrics for r in last):
            entry["goal_share"] = float(np.mean([r.metrics["reached_goal"] for r in last]))
        energies = [energy_summary(told[run.run_id]) for run in runs]
        if all(e is not None for e in energies):
            entry.update(_energy_stats(energies))
        doc["variants"][variant] = entry
    return doc


def _headline_stats(heads: list[Headline]) -> dict:
    """Mean and population std over runs of each run's best in the task's units (what the
    summary leads with), the quantity and its unit; the means are None where no run has one."""
    values = [h.best for h in heads if h.best is not None]
    return {"headline": heads[0].quantity, "headline_unit": heads[0].unit,
            "headline_mean": float(np.mean(values)) if values else None,
            "headline_std": float(np.std(values)) if values else None}


def headline_text(entry: dict) -> str:
    """``best energy 18.37 +- 0.21 J per cycle``: a summarised variant's lead (:func:`summarize`)."""
    if entry.get("headline_mean") is None:
        return f"best {entry['headline']}: none yet"
    unit = f" {entry['headline_unit']}" if entry["headline_unit"] else ""
    return f"best {entry['headline']} {entry['headline_mean']:.4g} +- {entry['headline_std']:.2g}{unit}"


def walked(rollouts: list) -> list:
    """The rollouts that count for energies: ok and measured (failed and aborted ones are out)."""
    return [r for r in rollouts if r.status is RolloutStatus.OK and r.energy is not None]


def energy_summary(rollouts: list) -> dict | None:
    """A walking run's energies: baseline (rollout 0), best ok rollout, saving; None without energies.

    The best is the ok rollout of least energy (for PoWER and CMA-ES runs the last rollout
    re-executes it; a sweep has no such rollout, its best is its least-energy constant).
    """
    ok = walked(rollouts)
    if not ok or rollouts[0].energy is None:
        return None
    best = min(ok, key=lambda r: (r.energy, r.index))
    # The first rollout to reach the best energy (the final one re-executes it).
    found = min((r for r in ok if r.energy <= best.energy + 1e-9), key=lambda r: r.index)
    return {"baseline_energy": rollouts[0].energy, "best_energy": best.energy, "best_found_at": found.index,
            "best_knots": np.asarray(best.knots).tolist(), "saving": 1.0 - best.energy / rollouts[0].energy,
            "n_failed": sum(r.status is not RolloutStatus.OK for r in rollouts)}


def _energy_stats(energies: list[dict]) -> dict:
    best = np.array([e["best_energy"] for e in energies])
    saving = np.array([e["saving"] for e in energies])
    return {"best_energy_mean": float(best.mean()), "best_energy_std": float(best.std()),
            "saving_mean": float(saving.mean()), "saving_std": float(saving.std()),
            "per_run": energies}
