"""Studies: comparisons repeated over swept settings (``compare --sweep-param``), summarised.

A study's runs are ordinary comparison runs; each records the study's name (``study``) and the
settings of its point (``overrides``) in its config, and belongs to the point's comparison
group (:func:`evopolctl.compare.point_group`).

For a walking study, :func:`summarize_study` answers per point (one robot, one set of
settings) whether learning a *varying* CoM height beats the best *constant* height of the same
robot, under three energy metrics, and how the learned gait uses the springs and the robot's
modes. docs/study.md defines every number.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any, Callable

import numpy as np

from evopolctl.config import WalkingTaskParams
from evopolctl.groups import energy_summary, group_runs, summarize, walked
from evopolctl.errors import StudyNotFound
from evopolctl.runs import experiment_of, on_this_model
from evopolctl.sim.params import Controller
from evopolctl.spectrum import detrended, dominant_frequency
from evopolctl.store.domain import Rollout, RunInfo, RunStatus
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


def study_names(store: RolloutStore) -> list[str]:
    """The studies of the store, in the order their first runs were created (read from the
    runs of the groups that can be a study's point: :func:`~evopolctl.compare.point_group`)."""
    return list(dict.fromkeys(run.config["study"] for group in store.groups() if ":" in group
                              for run in store.list_runs(group=group)[:1] if run.config.get("study")))


def study_runs(store: RolloutStore, study: str) -> list[RunInfo]:
    """The runs of ``study``, oldest first: those of its point groups (``STUDY:...``)."""
    return [run for run in store.list_runs(group_prefix=f"{study}:") if run.config.get("study") == study]


def study_groups(store: RolloutStore, study: str) -> list[tuple[dict, str]]:
    """The points of a study in the order their runs were created: (overrides, group).

    Raises
    ------
    StudyNotFound
        No run of the store belongs to ``study``; the message names the studies there are.
    """
    seen: dict[str, dict] = {}
    for run in study_runs(store, study):
        seen.setdefault(run.group, run.config["overrides"])
    if not seen:
        names = study_names(store)
        raise StudyNotFound(f"no study {study!r} in the store; "
                            + (f"studies: {', '.join(names)}" if names else "it has no study "
                               "(`evopolctl compare FILE --sweep-param PATH=V1,V2 --group NAME` makes one)"))
    return [(overrides, group) for group, overrides in seen.items()]


def list_studies(store: RolloutStore) -> list[dict]:
    """Each study: its name, swept settings (path -> values, in order) and run counts."""
    docs = []
    for name in study_names(store):
        runs = study_runs(store, name)
        swept: dict[str, list] = {}
        for run in runs:
            for path, value in run.config["overrides"].items():
                if value not in swept.setdefault(path, []):
                    swept[path].append(value)
        docs.append({"study": name, "swept": swept, "n_points": len({run.group for run in runs}),
                     "n_runs": len(runs), "n_finished": sum(run.status is RunStatus.FINISHED for run in runs)})
    return docs


def summarize_study(store: RolloutStore, study: str) -> dict:
    """Per point of ``study``, in creation order, what it found (JSON-ready; docs/study.md).

    Every point has ``overrides`` (setting path -> value), ``group`` and ``unfinished`` (ids of
    its runs not finished: left out of every number). A walking point also has:

    - ``best_constant``: the sweep's best constant height under each metric of :data:`METRICS`
      (``energy`` J per cycle, ``rollout``, ``height_m``), and the spring deflection
      ``max_deflection_deg`` and ``spring_energy_per_cycle`` (J) of the reward's best; None
      without a finished sweep;
    - ``variants``: per learned variant, ``per_seed`` (one dict per finished run, see
      :func:`seed_summary`) and the mean and population std over seeds of each of its numbers;
    - ``modes``: the robot's lightly damped linear modes at the point's settings
      (:func:`lightly_damped_modes`); none for a study learned on another version of the model.

    Another task's point has ``comparison``: :func:`evopolctl.groups.summarize` without the
    per-rollout curves.
    """
    return {"study": study, "points": [_point(store, overrides, group) for overrides, group in study_groups(store, study)]}


def _point(store: RolloutStore, overrides: dict, group: str) -> dict:
    runs = group_runs(store, group)
    every = [run for lst in runs.values() for run in lst]
    doc: dict[str, Any] = {"overrides": overrides, "group": group,
                           "unfinished": [run.run_id for run in every if run.status is not RunStatus.FINISHED]}
    finished = {v: [run for run in lst if run.status is RunStatus.FINISHED] for v, lst in runs.items()}
    if every[0].task != "walking":
        doc["comparison"] = {v: {k: e[k] for k in e if k not in ("mean", "std")}
                             for v, e in summarize(store, group)["variants"].items()}
        return doc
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
    doc["modes"] = lightly_damped_modes(experiment_of(every[0]).task) if on_this_model(every[0]) else []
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


def _pm(spread: dict | None, scale: float = 1.0, unit: str = "", digits: int = 1) -> str:
    """``mean +- std`` of a spread (times ``scale``), or ``-`` where there is none."""
    if spread is None:
        return "-"
    return f"{scale * spread['mean']:.{digits}f} +- {scale * spread['std']:.{digits}f}{unit}"


#: The columns of :func:`study_rows` that give way on a narrow terminal (highest first; the
#: others, the swept settings among them, never do: their cells wrap instead).
GIVES_WAY = {"modes Hz": 5, "CoM z Hz": 4, "deflection deg": 3, "vs initial %": 2}


def study_rows(doc: dict) -> list[dict]:
    """The table of ``study NAME``: one row per point and learned variant (of another task:
    per variant, its final reward), cells as text. The energies are the reward's metric, J per
    walk cycle: the initial gait's, the best constant height's and the learned best's; the
    other metrics, the springs' energy and every per-seed number are in the summary
    (``--json``)."""
    rows = []
    for point in doc["points"]:
        settings = {path.rsplit(".", 1)[-1]: value for path, value in point["overrides"].items()}
        constant = point.get("best_constant")
        unfinished = len(point["unfinished"]) or ""
        modes = ", ".join(f"{m['frequency_hz']:.2f} {m['label']}" for m in point.get("modes", []))
        for variant, v in point.get("variants", {}).items():
            rows.append({
                **settings, "variant": variant, "seeds": len(v["seeds"]),
                "initial J": f"{v['baseline_energy']['mean']:.2f}",
                "constant J": f"{constant['reward']['energy']:.2f}" if constant else "-",
                "learned J": _pm(v["best_energy"], digits=2),
                "vs constant %": _pm((v["saving_vs_best_constant"] or {}).get("reward"), 100),
                "vs initial %": _pm(v["saving_vs_initial"], 100),
                "deflection deg": _pm(v["max_deflection_deg"], digits=2),
                "CoM z Hz": _pm(v["com_dominant_hz"]["vertical"], digits=2),
                "modes Hz": modes or "-",
                "unfinished": unfinished,
            })
        for variant, v in point.get("comparison", {}).items():  # another task than walking
            rows.append({**settings, "variant": variant, "seeds": len(v["seeds"]),
                         "final reward": f"{v['final_mean']:.4g} +- {v['final_std']:.4g}", "unfinished": unfinished})
        if not point.get("variants") and not point.get("comparison"):
            # finished runs and no number: every learned run's rollouts failed (or there are none)
            rows.append({**settings, "variant": "(not finished)" if point["unfinished"] else "(none walked)",
                         "unfinished": unfinished})
    return rows
