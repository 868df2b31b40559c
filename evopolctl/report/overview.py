"""``report --all``: one page of every run and comparison group in the store.

Each run with rollouts gets its report in ``DIR/RUN_ID/``, redrawn only when what it draws
changed: the run, or any run of its comparison group (a stamp file keeps their ids and latest
``updated_at``). ``DIR/index.html`` lists the runs
(status, task, variant, group, tags, the best in the task's units, its saving, the best
reward, a link to each report) and the groups (each
variant's result over its seeds). Rerunning the command refreshes it.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

from evopolctl.groups import headline_text, summarize
from evopolctl.errors import EvopolError
from evopolctl.headline import headlines
from evopolctl.report.summary import build_report, html_table, link, page
from evopolctl.store.domain import RunInfo
from evopolctl.store.store import RolloutStore


STAMP = ".evopolctl-drawn-from"


def _stamp(run: RunInfo, runs: list[RunInfo]) -> str:
    """What a run's report is drawn from: it and its group's runs (ids and latest change)."""
    study = run.config.get("study")  # a study run's report draws every point of the study
    drawn = [r for r in runs if r.run_id == run.run_id or (run.group and r.group == run.group)
             or (study and r.config.get("study") == study)]
    return json.dumps({"runs": sorted(r.run_id for r in drawn),
                       "updated_at": max(r.updated_at for r in drawn).isoformat()})


def _current(folder: Path, stamp: str) -> dict | None:
    """The summary.json in ``folder`` if its report was drawn from what ``stamp`` says."""
    try:
        if (folder / STAMP).read_text() != stamp or not (folder / "index.html").exists():
            return None
        return json.loads((folder / "summary.json").read_text())
    except (OSError, ValueError):
        return None


def _variant_text(v: dict) -> str:
    text = f"{headline_text(v)}, final reward {v['final_mean']:.4g} +- {v['final_std']:.4g} over {len(v['runs'])} runs"
    if "saving_mean" in v:
        text += f", saving {100 * v['saving_mean']:.1f} +- {100 * v['saving_std']:.1f} %"
    if "goal_share" in v:
        text += f", goal reached in {100 * v['goal_share']:.0f} %"
    return text


def build_overview(store: RolloutStore, out: Path,
                   on_run: Callable[[RunInfo, str], None] | None = None) -> dict:
    """Draw the store's overview into ``out``; returns its document (also ``out/overview.json``).

    Parameters
    ----------
    on_run
        Called with each run and what happened to its report: ``drawn``, ``current`` (kept),
        ``no rollouts`` or the error that stopped it.
    """
    out.mkdir(parents=True, exist_ok=True)
    runs = store.list_runs()
    heads = headlines(store, runs)
    rows, docs = [], []
    for run in runs:
        folder = out / str(run.run_id)
        summary, state = None, "no rollouts"
        if run.n_rollouts:
            stamp = _stamp(run, runs)
            summary = _current(folder, stamp)
            state = "current"
            if summary is None:
                try:
                    summary, state = build_report(store, run, folder), "drawn"
                    (folder / STAMP).write_text(stamp)
                except EvopolError as exc:  # one run that cannot be drawn must not hide the others
                    state = f"no report: {exc}"
        if on_run is not None:
            on_run(run, state)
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
