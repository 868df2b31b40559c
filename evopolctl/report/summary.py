"""A run's report: figures, summary.json and an index.html that leads with the answer.

index.html opens with the headline table (the result in the task's units: for walking the
best energy and its savings, falls, ZMP and spring deflection; for experiments 1 and 2 the
final reward, against the fixed-resolution baseline when the run is part of a comparison),
then links every file and shows every figure.
"""

from __future__ import annotations

import html
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np

from evopolctl.groups import DEFAULT_VARIANTS, group_runs, headline_text, reward_matrix, summarize
from evopolctl.headline import headline_of
from evopolctl.jsondoc import dumps
from evopolctl.kinds import kind_of, resolve
from evopolctl.runs import experiment_of
from evopolctl.report import figures
from evopolctl.report.stamp import stamp_of, write_stamp
from evopolctl.store.domain import RunInfo
from evopolctl.store.store import RolloutStore
from evopolctl.tasks import make_task
from evopolctl.tasks.obstacles import ObstacleTask

def run_summary(run: RunInfo, rollouts: list) -> dict:
    """What every report's summary.json says of the run; ``rollouts`` are its told ones. It
    leads with the best in the task's own units (:mod:`evopolctl.headline`), numbers as numbers."""
    best = next((r for r in rollouts if r.index == run.best_rollout), None)
    head = headline_of(run, best, rollouts[0] if rollouts else None)
    return {"run": run.run_id, "name": run.name, "task": run.task, "status": run.status.value,
            "n_rollouts": run.n_rollouts, **head.doc(), "best_reward": run.best_reward, "best_rollout": run.best_rollout,
            "resolution": run.resolution, "seed": run.seed, "group": run.group, "tags": dict(run.tags), "note": run.note,
            "variant": run.config.get("variant"), "updated_at": run.updated_at.isoformat(),
            "n_aborted": run.n_rollouts - len(rollouts), "final_reward": rollouts[-1].reward if rollouts else None}


def build_report(store: RolloutStore, run: RunInfo, out: Path, runs: list[RunInfo] | None = None,
                 on_file: Callable[[Path], None] | None = None, video: bool = True) -> dict:
    """Draw the report of ``run`` into ``out`` and stamp it (:mod:`evopolctl.report.stamp`);
    returns the summary document.

    Parameters
    ----------
    runs
        The store's runs, when the caller has them (the stamp names those the report draws).
    on_file
        Called with the path of each figure (and video) once it is written: progress.
    video
        Render the video of a walking run's best rollout (False: ``report --no-video``).
    """
    from evopolctl.report.render import videos

    # the stamp of the store as it is before drawing: a rollout stored meanwhile redraws next time
    stamp = stamp_of(run, store.list_runs() if runs is None else runs, video)
    out.mkdir(parents=True, exist_ok=True)
    with figures.watching(on_file or (lambda path: None)), videos(video):
        summary = _draw(store, run, out)
    write_stamp(out, stamp)
    return summary


def _draw(store: RolloutStore, run: RunInfo, out: Path) -> dict:
    """The report its task kind draws (:attr:`~evopolctl.kinds.base.TaskKind.report`)."""
    experiment = experiment_of(run)
    section = resolve(kind_of(run.task).report)
    entries, summary, sections = section(store, run, experiment, out,
                                         run_summary(run, store.rollouts(run.run_id, told=True)))
    return _finish(out, run, summary, entries, sections)


def paper_section(store: RolloutStore, run: RunInfo, experiment, out: Path, summary: dict) -> tuple[list, dict, str]:
    """The report of experiments 1 and 2: the paper's rollouts and convergence figures."""
    task = make_task(experiment)
    rollouts = store.rollouts(run.run_id, told=True)
    fig_rollouts, fig_convergence = kind_of(run.task).paper_figures
    entries: list[tuple[str, str]] = []
    entries.append(figures.rewards_png(out, run, rollouts, f"run {run.run_id}"))
    obstacle_task = task if isinstance(task, ObstacleTask) else None

    group = run.config.get("group")
    if group:
        runs = group_runs(store, group)
        doc = summarize(store, group)
        summary["comparison"] = {v: {k: e[k] for k in e if k not in ("mean", "std")} for v, e in doc["variants"].items()}
        # The constant baseline's rollouts are not a learning curve: only learners are drawn.
        curves = {v: (np.asarray(e["mean"]), np.asarray(e["std"])) for v, e in doc["variants"].items() if v != "sweep"}
        knots = figures.knot_texts(runs)
        figures.convergence_figure(out / "convergence.png", curves,
                                   f"{fig_convergence}: mean +- std over {len(runs['evolving'])} seeds", knots)
        entries.append(("convergence.png", f"{fig_convergence}: convergence, fixed vs evolving, mean +- std over seeds"))
        # Panels a) fixed and b) evolving for the same seed as this run (the paper's layout).
        same_seed = {v: next((r for r in runs[v] if r.seed == run.seed), None) for v in DEFAULT_VARIANTS}
        panels = [(f"{'ab'[i]}) {v}: {knots[v]}, seed {run.seed}", store.rollouts(r.run_id, told=True))
                  for i, (v, r) in enumerate(same_seed.items()) if r is not None]
        figures.rollouts_figure(out / "rollouts.png", panels, obstacle_task)
        summary["final_rewards"] = {v: reward_matrix(store, lst)[:, -1].tolist() for v, lst in runs.items()}
    else:
        figures.rollouts_figure(out / "rollouts.png", [(f"run {run.run_id}: all rollouts", rollouts)], obstacle_task)
    entries.insert(0, ("rollouts.png", f"{fig_rollouts}: all rollouts, the best in red"))
    return entries, summary, ""


def _finish(out: Path, run: RunInfo, summary: dict, entries: list[tuple[str, str]], sections: str = "") -> dict:
    """Write summary.json and index.html (headline first, then ``sections``, HTML; the links and
    the experiment's settings before the figures); returns the summary."""
    (out / "summary.json").write_text(dumps(summary, indent=2) + "\n")
    entries.append(("summary.json", "Summary (JSON)"))
    write_index(out / "index.html", f"evopolctl report: run {run.run_id} ({run.name})", entries,
                headline_rows(summary), sections, settings_section(run))
    return summary


def settings_section(run: RunInfo) -> str:
    """The run's experiment, every setting as ``path = value`` (with a study point's values
    applied), folded: what the figures were drawn from."""
    rows = [[path, value if isinstance(value, str) else dumps(value)]
            for path, value in flat_settings(experiment_of(run).model_dump(mode="json"))]
    return (f"<details><summary>Experiment settings ({len(rows)}, config hash {html.escape(run.config_hash[:12])})"
            f"</summary>{html_table(['setting', 'value'], rows)}</details>")


def flat_settings(doc: dict, prefix: str = "") -> list[tuple[str, object]]:
    """A nested mapping's leaves as (dotted path, value); lists are values."""
    out: list[tuple[str, object]] = []
    for key, value in doc.items():
        path = f"{prefix}{key}"
        out += flat_settings(value, f"{path}.") if isinstance(value, dict) and value else [(path, value)]
    return out


def pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def seeds_text(seeds: list) -> str:
    return f"{len(seeds)} seed" + ("" if len(seeds) == 1 else "s")


def headline_rows(summary: dict) -> list[tuple[str, str]]:
    """The answer of a report, as (what, value) rows, from its summary document."""
    s = summary
    rows = [("run", f"{s['run']} ({s['name']}), {s['task']}, {s['status']}, {s['n_rollouts']} rollouts, "
             f"{s['resolution']} knots")]
    if s.get("note"):
        rows.append(("note", s["note"]))
    kind = kind_of(s["task"])
    if kind is not None and kind.headline_rows is not None:  # the kind's own answer (walking's energies)
        return rows + resolve(kind.headline_rows)(s)
    if s.get("headline_value") is not None and s["headline"] != "reward":
        unit = f" {s['headline_unit']}" if s["headline_unit"] else ""
        told = f"{s['headline_value']:.4g}{unit}, rollout {s['best_rollout']}"
        if s["headline_initial"] is not None:
            told += f" (the initial policy's {s['headline_initial']:.4g})"
        rows.append((f"best {s['headline']}", told))
    if s["best_reward"] is not None:
        rows.append(("best reward", f"{s['best_reward']:.4g}, rollout {s['best_rollout']}"))
    if s["final_reward"] is not None:
        rows.append(("final reward", f"{s['final_reward']:.4g} (the last rollout, the best mean without noise)"))
    comparison = s.get("comparison", {})
    for v, e in comparison.items():
        goal = f", goal reached in {pct(e['goal_share'])}" if "goal_share" in e else ""
        if e.get("headline", "reward") != "reward":
            rows.append((f"{e['headline']}, {v}", f"{headline_text(e)} over {seeds_text(e['runs'])}"))
        rows.append((f"final reward, {v}", f"{e['final_mean']:.4g} +- {e['final_std']:.4g} over {seeds_text(e['runs'])}{goal}"))
    if "fixed" in comparison and "evolving" in comparison:
        gain = comparison["evolving"]["final_mean"] - comparison["fixed"]["final_mean"]
        rows.append(("evolving vs the fixed baseline", f"{gain:+.4g} final reward ({'better' if gain > 0 else 'not better'})"))
    return rows


def html_table(header: list[str] | None, rows: list[list[str]]) -> str:
    """An HTML table of text cells (escaped here); a cell given as ``Markup`` is kept as is."""
    head = "" if header is None else "<tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in header) + "</tr>"
    body = "".join("<tr>" + "".join(f"<td>{c if isinstance(c, Markup) else text_html(str(c))}</td>" for c in row)
                   + "</tr>" for row in rows)
    return f"<table>{head}{body}</table>"


def text_html(text: str) -> str:
    """Text as HTML: escaped, a `command` in backticks as code (not literal backticks)."""
    return re.sub(r"`([^`]+)`", r"<code>\1</code>", html.escape(text))


class Markup(str):
    """HTML that :func:`html_table` must not escape (a link built with escaped parts)."""


def link(href: str, text: str) -> Markup:
    return Markup(f'<a href="{html.escape(href)}">{html.escape(text)}</a>')


STYLE = ("body{font-family:sans-serif;max-width:1100px;margin:1em auto;padding:0 1em}"
         "table{border-collapse:collapse;margin:0.5em 0 1.5em}td,th{border:1px solid #ccc;padding:4px 8px;"
         "text-align:left;vertical-align:top}th{background:#f0f0f0}")


def page(path: Path, title: str, body: str) -> None:
    """Write a standalone HTML page (no scripts, no external resources)."""
    path.write_text(f"<!doctype html>\n<html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
                    f"<style>{STYLE}</style></head><body><h1>{html.escape(title)}</h1>\n{body}\n</body></html>\n")


def write_index(path: Path, title: str, entries: list[tuple[str, str]],
                headline: list[tuple[str, str]] = (), sections: str = "", settings: str = "") -> None:
    """A run's page: the headline table, ``sections`` (HTML), links to every file, ``settings``
    (HTML: the experiment's), then every figure."""
    parts = []
    if headline:
        parts.append(html_table(None, [[what, value] for what, value in headline]))
    if sections:
        parts.append(sections)
    parts.append("<ul>" + "".join(f"<li>{link(name, caption)} ({html.escape(name)})</li>" for name, caption in entries)
                 + "</ul>")
    if settings:
        parts.append(settings)
    for name, caption in entries:
        if name.endswith((".png", ".gif")):
            cap = html.escape(caption)
            # a click shows the figure at full size, where the page had to shrink it
            parts.append(f'<figure id="{html.escape(name)}"><a href="{html.escape(name)}"><img src="{html.escape(name)}" '
                         f'alt="{cap}" style="max-width:100%"></a><figcaption>{cap}</figcaption></figure>')
    page(path, title, "\n".join(parts))
