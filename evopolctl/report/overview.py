"""``report --all``: one page of every run and comparison group in the store.

Each run with rollouts gets its report in ``DIR/RUN_ID/``, redrawn only when what it draws
changed: the run, or any run of its comparison group or study (the stamp that every report
leaves, :mod:`evopolctl.report.stamp`; ``report RUN`` into the same folder counts too).
``DIR/index.html`` lists the runs (status, task, variant, group, tags, the best in the task's
units, its saving, the best reward, a link to each report) and the groups (each variant's
result over its seeds). Rerunning the command refreshes it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Protocol

from evopolctl.groups import headline_text, summarize
from evopolctl.errors import EvopolError
from evopolctl.headline import headlines
from evopolctl.report.stamp import current, stamp_of
from evopolctl.report.summary import build_report, html_table, link, page
from evopolctl.store.domain import RunInfo
from evopolctl.store.store import RolloutStore


def _variant_text(v: dict) -> str:
    text = f"{headline_text(v)}, final reward {v['final_mean']:.4g} +- {v['final_std']:.4g} over {len(v['runs'])} runs"
    if "saving_mean" in v:
        text += f", saving {100 * v['saving_mean']:.1f} +- {100 * v['saving_std']:.1f} %"
    if "goal_share" in v:
        text += f", goal reached in {100 * v['goal_share']:.0f} %"
    return text


class Watcher(Protocol):
    """What ``report --all`` tells as it goes (the CLI shows it: a bar, or lines)."""

    def planned(self, n_draw: int) -> None:
        """The number of reports that will be drawn (the others are current)."""

    def file(self, run: RunInfo, path: Path) -> None:
        """A figure (or video) of ``run``'s report was written."""

    def done(self, run: RunInfo, state: str) -> None:
        """``run``'s report is ``drawn``, ``current`` (kept), ``no rollouts`` or the error that stopped it."""


def build_overview(store: RolloutStore, out: Path, watcher: Watcher | None = None, force: bool = False,
                   video: bool = True) -> dict:
    """Draw the store's overview into ``out``; returns its document (also ``out/overview.json``).

    Each run with rollouts gets its report in ``out/RUN_ID``, drawn unless its stamp says it is
    current (``force``: every one is drawn); ``video`` as :func:`~evopolctl.report.summary.build_report`'s.
    """
    out.mkdir(parents=True, exist_ok=True)
    runs = store.list_runs()
    heads = headlines(store, runs)
    # which reports are current, before drawing any: the progress counts the others
    kept = {run.run_id: None if force else current(out / str(run.run_id), stamp_of(run, runs, video))
            for run in runs if run.n_rollouts}
    if watcher is not None:
        watcher.planned(sum(summary is None for summary in kept.values()))
    rows, docs = [], []
    for run in runs:
        folder = out / str(run.run_id)
        summary, state = kept.get(run.run_id), "no rollouts"
        if run.n_rollouts:
            state = "current"
            if summary is None:
                try:
                    summary = build_report(store, run, folder, runs,
                                           None if watcher is None else lambda path, run=run: watcher.file(run, path),
                                           video)
                    state = "drawn"
                except EvopolError as exc:  # one run that cannot be drawn must not hide the others
                    state = f"no report: {exc}"
        if watcher is not None:
            watcher.done(run, state)
        head = heads[run.run_id]
        name = link(f"{run.run_id}/index.html", run.name) if summary is not None else run.name
        rows.append([str(run.run_id), name, run.task, run.status.value, run.config.get("variant") or "", run.group or "",
                     ",".join(f"{k}={v}" for k, v in run.tags.items()), str(run.n_rollouts),
                     f"{head.quantity} {head.value_text()}" if head.best is not None else "",
                     "" if head.saving is None else f"{100 * head.saving:.1f} %",
                     "" if run.best_reward is None else f"{run.best_reward:.4g}",
                     run.created_at.strftime("%Y-%m-%d %H:%M"), "" if state in ("drawn", "current") else state])
        # numbers as numbers, each unit in its own field
        docs.append({"run_id": run.run_id, "name": run.name, "status": run.status.value, "task": run.task,
                     "group": run.group, "variant": run.config.get("variant"),
                     "report": f"{run.run_id}/index.html" if summary is not None else None,
                     **head.doc(), "best_reward": run.best_reward})
    groups = sorted({r.group for r in runs if r.group})
    group_rows, group_docs = [], []
    for group in groups:
        doc = summarize(store, group)
        members = [r for r in runs if r.group == group]
        shown = next((r for r in members if r.config.get("variant") == "evolving" and r.n_rollouts), None)
        cell = link(f"{shown.run_id}/index.html", f"run {shown.run_id}") if shown else ""
        group_rows.append([group, members[0].task, str(len(members)),
                           "; ".join(f"{v}: {_variant_text(e)}" for v, e in doc["variants"].items()), cell])
        group_docs.append({"group": group, "runs": [r.run_id for r in members], "variants": {
            v: {k: e[k] for k in ("runs", "headline", "headline_mean", "headline_std", "headline_unit", "final_mean",
                                  "final_std", "saving_mean", "saving_std") if k in e}
            for v, e in doc["variants"].items()}})
    body = [f"<p>{len(runs)} runs, {len(groups)} comparison groups in {store.location}. "
            "Rerun <code>evopolctl report --all</code> to refresh.</p>", "<h2>Comparison groups</h2>",
            html_table(["group", "task", "runs", "result per variant", "comparison figures"], group_rows)
            if group_rows else "<p>none</p>", "<h2>Runs</h2>",
            html_table(["id", "name", "task", "status", "variant", "group", "tags", "rollouts", "best",
                        "saving vs initial", "best reward", "created (UTC)", "note"], rows)]
    page(out / "index.html", "evopolctl: every run in the store", "\n".join(body))
    overview = {"store": store.location, "runs": docs, "groups": group_docs}
    (out / "overview.json").write_text(json.dumps(overview, indent=2) + "\n")
    return overview
