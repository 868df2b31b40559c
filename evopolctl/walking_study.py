"""A walking study's point (docs/study.md): does learning a *varying* CoM height beat the best
*constant* height of the same robot, under three energy metrics, and how does the learned gait
use the springs and the robot's modes? The walking kind's
:attr:`~evopolctl.kinds.base.TaskKind.study`; the numbers are recomputed here from the stored
rollouts (and, for the modes, from today's model).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any, Callable

import numpy as np

from evopolctl.config import WalkingTaskParams
from evopolctl.groups import energy_summary, walked
from evopolctl.runs import experiment_of, on_this_model
from evopolctl.sim.params import Controller
from evopolctl.spectrum import detrended, dominant_frequency
from evopolctl.store.domain import Rollout, RunInfo
from evopolctl.store.store import RolloutStore

#: The variants that learn (each over seeds); ``sweep`` is the constant-height baseline.
LEARNED = ("evolving", "fixed", "cma")
#: Modes with a damping ratio below this are the ones a gait could ride (lightly damped).
LIGHT_DAMPING = 0.3

#: The energy metrics a saving is measured under, J per cycle of a rollout: the reward's
#: (no regeneration, 6 sagittal drives), the paper's signed one (6 sagittal drives, regenerated
#: energy counted back), and all 12 drives.
METRICS: dict[str, Callable[[Rollout], float]] = {
    "reward": lambda r: float(r.energy),
    "ideal": lambda r: float(r.metrics["energy_variants"]["ideal"]),
    "all_drives": lambda r: float(sum(r.metrics["energy_by_joint"].values())),
}


def point_numbers(store: RolloutStore, finished: dict[str, list[RunInfo]], first: RunInfo) -> dict:
    """A walking point's ``best_constant``, ``variants`` and ``modes``
    (:func:`evopolctl.study.summarize_study`) from its finished runs by variant; ``first`` is
    one of its runs (the point's robot)."""
    doc: dict[str, Any] = {}
    sweeps = finished.get("sweep", [])
    constant = best_constant(store, sweeps[0]) if sweeps else None
    doc["best_constant"] = constant
    doc["variants"] = {}
    for variant in LEARNED:
        per_seed = [s for s in (seed_summary(store, run, constant) for run in finished.get(variant, [])) if s]
        if per_seed:
            doc["variants"][variant] = {"runs": [s["run"] for s in per_seed], "seeds": [s["seed"] for s in per_seed],
                                        **_spread(per_seed), "per_seed": per_seed}
    # today's model's modes: a study learned on another model has none (its robot is not today's)
    doc["modes"] = lightly_damped_modes(experiment_of(first).task) if on_this_model(first) else []
    return doc


def best_constant(store: RolloutStore, sweep: RunInfo) -> dict | None:
    """A sweep run's best constant height under each metric (least energy over its ok rollouts).

    Returns ``{metric: {"energy": J per cycle, "rollout": index, "height_m": m}, ...,
    "max_deflection_deg": deg, "spring_energy_per_cycle": J}`` (the last two: of the reward's
    best), or None when no rollout walked.
    """
    ok = walked(store.rollouts(sweep.run_id, told=True))
    if not ok:
        return None
    gait = experiment_of(sweep).task.gait
    doc: dict[str, Any] = {"run": sweep.run_id}
    for name, energy in METRICS.items():
        best = min(ok, key=lambda r: (energy(r), r.index))
        # a constant policy: every knot holds the same value
        doc[name] = {"energy": energy(best), "rollout": best.index,
                     "height_m": float(gait.height_from_value(float(np.mean(best.knots))))}
    reward_best = next(r for r in ok if r.index == doc["reward"]["rollout"])
    doc["max_deflection_deg"] = float(reward_best.metrics["max_deflection_deg"])
    doc["spring_energy_per_cycle"] = float(reward_best.metrics["spring_energy_per_cycle"])
    return doc


def seed_summary(store: RolloutStore, run: RunInfo, constant: dict | None) -> dict | None:
    """One learned run's numbers, from its best rollout (the ok rollout of least reward energy).

    Returns None when nothing walked, else: ``run``, ``seed``, ``best_rollout``,
    ``baseline_energy`` and ``best_energy`` (J per cycle, the reward's metric; baseline =
    rollout 0), ``saving_vs_initial`` (1 - best / baseline), ``saving_vs_initial_by_metric``
    (metric -> the same under each metric of :data:`METRICS`), ``saving_vs_best_constant``
    (metric -> 1 - best / best constant, both under that metric; None without a sweep),
    ``max_deflection_deg`` (deg), ``spring_energy_per_cycle`` (J), ``com_offset_mm``
    (mm; as the task measures it) and ``com_dominant_hz`` (``vertical``, ``fore_aft``:
    :func:`com_frequencies` of the best's traces).
    """
    rollouts = store.rollouts(run.run_id, told=True)
    stats = energy_summary(rollouts)
    if stats is None:
        return None
    best = min(walked(rollouts), key=lambda r: (r.energy, r.index))
    initial = rollouts[0]  # the baseline: its energy is there (energy_summary)
    traces = store.traces(run.run_id, best.index, names=("t", "com", "measured"))
    return {
        "run": run.run_id, "seed": run.seed, "best_rollout": best.index,
        "baseline_energy": stats["baseline_energy"], "best_energy": stats["best_energy"],
        "saving_vs_initial": stats["saving"],
        "saving_vs_initial_by_metric": {name: 1.0 - energy(best) / energy(initial) for name, energy in METRICS.items()},
        "saving_vs_best_constant": None if constant is None else {
            name: 1.0 - energy(best) / constant[name]["energy"] for name, energy in METRICS.items()},
        "max_deflection_deg": float(best.metrics["max_deflection_deg"]),
        "spring_energy_per_cycle": float(best.metrics["spring_energy_per_cycle"]),
        "com_offset_mm": {k: float(v) for k, v in best.metrics["com_offset_mm"].items()},
        "com_dominant_hz": com_frequencies(traces),
    }


def com_signals(traces: dict[str, np.ndarray]) -> tuple[float, dict[str, np.ndarray]]:
    """The CoM motion a spectrum is taken of, over the measured window of a rollout's traces
    (``t`` (n,) s, ``com`` (n, 3) m, ``measured`` (n,)): the sample step, s, and
    ``{"vertical": z, "fore_aft": x detrended}``, each (m,) m."""
    win = np.asarray(traces["measured"], dtype=bool)
    t, com = traces["t"][win], np.asarray(traces["com"], dtype=float)[win]
    return float(t[1] - t[0]), {"vertical": com[:, 2], "fore_aft": detrended(com[:, 0])}


def com_frequencies(traces: dict[str, np.ndarray]) -> dict[str, float]:
    """Dominant frequencies, Hz, of the CoM's vertical and fore-aft motion (:func:`com_signals`)."""
    dt, signals = com_signals(traces)
    return {axis: dominant_frequency(z, dt) for axis, z in signals.items()}


def _spread(per_seed: list[dict]) -> dict:
    """Mean and population std over seeds of every number of the per-seed dicts (nested dicts
    alike; None where a seed has none): ``{"best_energy": {"mean": .., "std": ..}, ...}``."""
    out: dict[str, Any] = {}
    for key, first in per_seed[0].items():
        if key in ("run", "seed", "best_rollout"):
            continue
        values = [s[key] for s in per_seed]
        if any(v is None for v in values):
            out[key] = None
        elif isinstance(first, dict):
            out[key] = _spread(values)
        else:
            out[key] = {"mean": float(np.mean(values)), "std": float(np.std(values))}
    return out


def lightly_damped_modes(params: WalkingTaskParams) -> list[dict]:
    """The lightly damped (damping ratio < :data:`LIGHT_DAMPING`) linear modes of the robot of
    a walking task, standing in its gait's posture: :meth:`evopolctl.sim.modes.Mode.as_dict`
    each, by frequency. Computed once per robot and posture in a process."""
    return [dict(m) for m in _modes(params.model_dump_json())]


@lru_cache(maxsize=64)
def _modes(task_json: str) -> tuple[dict, ...]:
    # keyed by the task's JSON: the points of a study, and a report after a summary, share it
    from evopolctl.gait import plan_gait
    from evopolctl.sim.modes import standing_modes

    params = WalkingTaskParams.model_validate_json(task_json)
    # the plant under its joint servos: a coman controller's balance loop runs outside the
    # dynamics that are linearised (sim modes refuses it), so it is left out here
    sim = params.sim.model_copy(update={"controller": Controller.IDEAL})
    return tuple(m.as_dict() for m in standing_modes(plan_gait(params.gait, body=sim.body()), sim)
                 if m.damping_ratio < LIGHT_DAMPING)
