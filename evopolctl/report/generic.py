"""The report of a task that has no figures of its own (``python``, ``gymnasium``), from the store alone.

Its figures: the reward per rollout, the policy curves of every rollout (one panel per
spline, the best in red), every trace of the best rollout, and for a comparison's run the
mean +- std of the reward over seeds per variant. Nothing here imports the task's code: what
it needs of the task (dims, cyclic) is in the run's stored task source.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from evopolctl.groups import group_runs, summarize
from evopolctl.report import figures
from evopolctl.store.domain import Rollout, RunInfo
from evopolctl.store.store import RolloutStore
from evopolctl.tasks.user import ERROR_KEY

plt = figures.plt
#: Columns of a trace drawn as lines; wider traces are drawn as their first ones.
MAX_COLUMNS = 12


def policy_figure(path: Path, rollouts: list[Rollout], cyclic: bool, title: str) -> Path:
    """Every rollout's splines on t in [0, 1], one panel per spline, the best in red."""
    t = np.linspace(0.0, 1.0, 201)
    dims = np.atleast_2d(rollouts[0].knots).shape[0]
    best = figures._best(rollouts)
    fig, axes = plt.subplots(1, dims, figsize=(5 * dims, 4), squeeze=False)
    colours = figures._greens(len(rollouts))
    for d, ax in enumerate(axes[0]):
        for r, colour in zip(rollouts, colours):
            ax.plot(t, figures._policies(r, cyclic)[d](t), color=colour, lw=0.8)
        ax.plot(t, figures._policies(best, cyclic)[d](t), color="red", lw=2,
                label=f"best: rollout {best.index}, R = {best.reward:.4g}")
        ax.set(xlim=(0, 1), xlabel="t (episode time, normalised)", ylabel=f"spline {d}", title=title)
        ax.legend(loc="best", fontsize=8)
    return figures.save_figure(fig, path)


def trace_figure(path: Path, traces: dict[str, np.ndarray], title: str) -> Path | None:
    """One panel per numeric trace of one rollout, against its trace ``t`` where the lengths
    agree (else the sample index); None when it has no trace to draw."""
    t = traces.get("t")
    drawn = {name: np.asarray(a, dtype=float) for name, a in traces.items()
             if name != "t" and np.asarray(a).dtype.kind in "biuf" and np.asarray(a).ndim in (1, 2)
             and np.asarray(a).size > 1}
    if not drawn:
        return None
    fig, axes = plt.subplots(len(drawn), 1, figsize=(8, 2.4 * len(drawn)), squeeze=False)
    for ax, (name, a) in zip(axes[:, 0], drawn.items()):
        x = t if t is not None and t.ndim == 1 and len(t) == len(a) else np.arange(len(a))
        columns = a.reshape(len(a), -1)[:, :MAX_COLUMNS]
        ax.plot(x, columns, lw=1, label=[f"{name}[{j}]" for j in range(columns.shape[1])])
        ax.set(ylabel=name)
        if columns.shape[1] > 1:  # which line is which column of the trace
            ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    axes[-1, 0].set_xlabel("t" if t is not None else "sample")
    axes[0, 0].set_title(title)
    return figures.save_figure(fig, path)


def generic_section(store: RolloutStore, run: RunInfo, experiment, out: Path, summary: dict) -> tuple[list, dict, str]:
    """The report of a task kind without one of its own (python, gymnasium):
    :func:`generic_report`."""
    entries, summary = generic_report(store, run, out, summary)
    return entries, summary, ""


def generic_report(store: RolloutStore, run: RunInfo, out: Path, summary: dict) -> tuple[list[tuple[str, str]], dict]:
    """Draw the generic figures of ``run`` into ``out``; (index entries, summary with the
    task's source, the best rollout's metrics and the count of rollouts its code failed)."""
    rollouts = store.rollouts(run.run_id, told=True)
    source = run.config.get("task") or {}
    summary = {**summary, "task_source": source or None,
               "n_task_errors": sum(ERROR_KEY in r.metrics for r in rollouts)}
    entries: list[tuple[str, str]] = []
    if not rollouts:
        return entries, summary
    label = source.get("label", run.task)
    entries.append(figures.rewards_png(out, run, rollouts, f"run {run.run_id} ({label})"))
    policy_figure(out / "policies.png", rollouts, bool(source.get("cyclic", False)), f"run {run.run_id}: all rollouts")
    entries.append(("policies.png", "The policy of every rollout, the best in red"))
    best = figures._best(rollouts)
    summary["best_metrics"] = {k: v for k, v in best.metrics.items() if k != ERROR_KEY}
    if best.trace_names and trace_figure(out / "traces.png", store.traces(run.run_id, best.index),
                                         f"run {run.run_id}: traces of the best rollout ({best.index})"):
        entries.append(("traces.png", f"Traces of the best rollout ({best.index})"))
    group = run.config.get("group")
    if group:
        doc = summarize(store, group)
        summary["comparison"] = {v: {k: e[k] for k in e if k not in ("mean", "std")} for v, e in doc["variants"].items()}
        curves = {v: (np.asarray(e["mean"]), np.asarray(e["std"])) for v, e in doc["variants"].items() if v != "sweep"}
        runs = group_runs(store, group)
        figures.convergence_figure(out / "convergence.png", curves, f"{label}: mean +- std over {len(runs['evolving'])} seeds",
                                   figures.knot_texts(runs))
        entries.append(("convergence.png", "Convergence per variant, mean +- std over seeds"))
    return entries, summary
