"""What the dashboard's pages and JSON show, read through the store's interface (domain objects,
never ORM rows) and the library's own functions: the filter language of :mod:`evopolctl.search`,
the headline of :mod:`evopolctl.headline`, study summaries and tables of :mod:`evopolctl.study` and :mod:`evopolctl.study_table`.

Every function here is a pure read; none writes to the store.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from evopolctl.errors import BadInput
from evopolctl.gcpause import paused_gc
from evopolctl.headline import figure_of, headline
from evopolctl.policy import SplinePolicy, knot_positions
from evopolctl.search import matches, run_docs
from evopolctl.store.domain import Rollout, RunInfo, RunStatus
from evopolctl.store.store import RolloutStore

#: Sortable columns a run's row holds (sorted before any run is read): name -> the field of a
#: RunRow and of a run's doc (the same names), "duration" from the two times.
ROW_SORTS = {"id": "run_id", "name": "name", "status": "status", "task": "task", "group": "group",
             "rollouts": "n_rollouts", "best_reward": "best_reward", "best_rollout": "best_rollout",
             "started": "created_at", "updated": "updated_at", "duration": "duration"}
#: The most samples of a trace sent to a browser (longer ones are thinned evenly).
MAX_SAMPLES = 2000
#: Points on which a policy's splines are drawn.
POLICY_POINTS = 201


@dataclass(frozen=True)
class RunsQuery:
    """The runs page's filters, sort and page (its query string).

    ``where`` is the filter language of :mod:`evopolctl.search`; ``sort`` a key of
    :data:`ROW_SORTS` (sorted over the runs' rows) or any key of that language (``headline``,
    ``variant``, ``energy_per_cycle``: every run is then read with its best and first
    rollouts' scores, in one statement).
    """

    status: tuple[str, ...] = ()
    task: str | None = None
    group: str | None = None
    tags: dict[str, str] = field(default_factory=dict)
    where: str | None = None
    sort: str = "id"
    descending: bool = True
    page: int = 1
    per_page: int = 50


def runs_page(store: RolloutStore, q: RunsQuery) -> tuple[list[dict], int]:
    """(the docs of the runs on page ``q.page``, the number of runs that pass the filters).

    Each doc is :func:`evopolctl.search.run_doc`'s, with ``live`` (a process holds the run)
    and ``duration_s`` (from creation to the last write). The filters and sorts of a run's row
    are done before any run is read; a ``where`` filter or another sort key reads them all,
    as ``runs list`` does (:meth:`~evopolctl.store.store.RolloutStore.runs_with_scores`), but
    decodes of each only what its keys name, and builds the docs of the page's runs alone
    (:func:`evopolctl.search.matches`).
    """
    try:
        statuses = tuple(RunStatus(s) for s in q.status)
    except ValueError:
        raise BadInput(f"status {', '.join(q.status)!r}: choose from {', '.join(s.value for s in RunStatus)}") from None
    first = (q.page - 1) * q.per_page
    field_of = ROW_SORTS.get(q.sort)
    if q.where is None and field_of is not None:
        rows = store.run_rows(status=statuses, task=q.task, group=q.group, tags=q.tags)
        rows.sort(key=lambda r: _order(vars(r), field_of), reverse=q.descending)
        chosen = rows[first:first + q.per_page]
        live = {r.run_id: r.live for r in chosen}  # by id: a run deleted meanwhile is left out
        docs = run_docs(store, store.runs_by_id(list(live)))
        return [_listed(d, live[d["run_id"]]) for d in docs], len(rows)
    runs = store.runs_with_scores(status=statuses, task=q.task, group=q.group, tags=q.tags)
    with paused_gc():  # thousands of records, no cycles among them
        found = matches(store, runs, where=q.where, sort=None if field_of else f"{q.sort} {'desc' if q.descending else 'asc'}")
        if field_of is not None:
            found.sort(key=lambda m: _order(vars(m.listed.row), field_of), reverse=q.descending)
        return [_listed(m.doc, m.listed.row.live) for m in found[first:first + q.per_page]], len(found)


def _order(fields: dict, name: str) -> tuple[int, Any]:
    """The sort key of a run's row or doc by ``name``: runs without it first ascending, last descending."""
    value = (fields["updated_at"] - fields["created_at"]).total_seconds() if name == "duration" else fields[name]
    value = value.value if isinstance(value, RunStatus) else value
    return (0, 0) if value is None else (1, value)


def _listed(doc: dict, live: bool) -> dict:
    return {**doc, "live": live, "duration_s": (doc["updated_at"] - doc["created_at"]).total_seconds()}


def run_summary(store: RolloutStore, run: RunInfo) -> dict:
    """A run's page head: its doc, the headline's sentence, its figure's label and its settings."""
    doc = run_docs(store, [run])[0]
    return {**_listed(doc, run.holder is not None), "headline_text": headline(store, run).text(),
            "figure_label": figure_of(run).label(), "settings": settings_of(run)}


def settings_of(run: RunInfo) -> dict[str, Any]:
    """Every setting of the run's experiment as dotted path -> value (a study point's applied),
    as its report lists them; as stored where today's code cannot read it."""
    from evopolctl.errors import StoredRunUnreadable
    from evopolctl.report.summary import flat_settings
    from evopolctl.runs import experiment_of

    try:
        doc = experiment_of(run).model_dump(mode="json")
    except StoredRunUnreadable:
        doc = run.config.get("experiment", {})
    return dict(flat_settings(doc))


def rollout_points(store: RolloutStore, run: RunInfo, after: int = -1) -> dict:
    """The rollouts of ``run`` after index ``after``, as columns (what the run page's curves
    poll): index, reward, the headline figure (None where it has none), knots, status. NaN
    (an unfinished reward, a sample without a ZMP) is null in the JSON (:func:`evopolctl.jsondoc.dumps`)."""
    figure = figure_of(run)
    rollouts = store.scores(run.run_id, start=after + 1)  # no knots, no traces: polled every second
    run = store.get_run(run.run_id)
    return {"run_id": run.run_id, "status": run.status.value, "live": run.holder is not None,
            "n_rollouts": run.n_rollouts, "best_rollout": run.best_rollout,
            "figure": figure.label(), "lower_is_better": figure.lower_is_better,
            "index": [r.index for r in rollouts], "reward": [r.reward for r in rollouts],
            "headline": [figure.value(r) for r in rollouts], "resolution": [r.resolution for r in rollouts],
            "status_of": [r.status.value for r in rollouts]}


def policy_curves(run: RunInfo, rollout: Rollout) -> dict:
    """The policy of ``rollout``: for walking the CoM height over one walk cycle, m; for any
    other task each spline on normalised time; the knots themselves as markers."""
    from evopolctl.runs import experiment_of

    knots = np.atleast_2d(rollout.knots)
    # drawn through its knots too, so that each knot lies on its curve
    s = np.union1d(np.linspace(0.0, 1.0, POLICY_POINTS), knot_positions(knots.shape[1]))
    if run.task == "walking":
        gait = experiment_of(run).task.gait
        z = gait.height_from_value(SplinePolicy(knots[0], True)(s))
        at = knot_positions(knots.shape[1])
        return {"x_label": "time in the walk cycle, s", "y_label": "CoM height, m", "curves": [
            {"name": "CoM height", "x": (s * gait.cycle_duration).tolist(), "y": z.tolist(),
             "knots_x": (at * gait.cycle_duration).tolist(), "knots_y": gait.height_from_value(knots[0]).tolist()}]}
    cyclic = bool((run.config.get("task") or {}).get("cyclic", False))
    curves = []
    for d, row in enumerate(knots):
        policy = SplinePolicy(row, cyclic)
        at = knot_positions(len(row))
        curves.append({"name": f"spline {d}", "x": s.tolist(), "y": policy(s).tolist(),
                       "knots_x": at.tolist(), "knots_y": row.tolist()})
    return {"x_label": "t (episode time, normalised)", "y_label": "policy value", "curves": curves}


def trace_plots(run: RunInfo, traces: dict[str, np.ndarray]) -> list[dict]:
    """One plot per numeric time series of a rollout (against its trace ``t``, if any), each
    column a line, thinned to :data:`MAX_SAMPLES`; for walking first the ZMP against the soles
    of its footholds and the CoM height against its plan."""
    t = traces.get("t")
    plots = _walking_plots(traces) if run.task == "walking" else []
    for name, a in traces.items():
        a = np.asarray(a)
        if name == "t" or a.dtype.kind not in "biuf" or a.ndim not in (1, 2, 3) or len(a) < 2:
            continue
        if t is not None and len(a) != len(t):  # not a time series (a walking rollout's foot size)
            continue
        x = np.arange(len(a)) if t is None else t
        columns = a.reshape(len(a), -1).astype(float)
        keep = _thinned(len(a))
        plots.append({"title": name, "x_label": "t, s" if x is t else "sample", "lines": [
            {"name": f"{name}[{j}]" if columns.shape[1] > 1 else name, "x": x[keep].tolist(),
             "y": columns[keep, j].tolist()} for j in range(columns.shape[1])]})
    return plots


def _walking_plots(traces: dict[str, np.ndarray]) -> list[dict]:
    from evopolctl.coman import GEOMETRY
    from evopolctl.report.walking import footholds

    needed = ("zmp_measured", "zmp_ref", "contact", "foot_left", "foot_right", "foot_size", "com", "com_planned", "t")
    if not all(name in traces for name in needed):
        return []
    supported = traces["contact"].any(axis=1)
    keep = _thinned(int(supported.sum()))
    zmp, ref = traces["zmp_measured"][supported][keep], traces["zmp_ref"][supported][keep]
    length, width = traces["foot_size"]
    lines = [{"name": "ZMP reference", "x": ref[:, 0].tolist(), "y": ref[:, 1].tolist()},
             {"name": "measured ZMP", "x": zmp[:, 0].tolist(), "y": zmp[:, 1].tolist()}]
    for side, contact in (("left", traces["contact"][:, 0]), ("right", traces["contact"][:, 1])):
        xs, ys = [], []
        for _, x, y in footholds(traces[f"foot_{side}"], contact):
            cx = x + GEOMETRY.foot_x_offset
            xs += [cx - length / 2, cx + length / 2, cx + length / 2, cx - length / 2, cx - length / 2, None]
            ys += [y - width / 2, y - width / 2, y + width / 2, y + width / 2, y - width / 2, None]
        lines.append({"name": f"{side} soles", "x": xs, "y": ys})
    t, keep = traces["t"], _thinned(len(traces["t"]))
    com = {"title": "CoM height against the plan", "x_label": "t, s", "lines": [
        {"name": name, "x": t[keep].tolist(), "y": traces[name][keep, 2].tolist()} for name in ("com_planned", "com")]}
    return [{"title": "ZMP against the soles of the footholds (support polygons)", "x_label": "x, m", "y_label": "y, m",
             "equal_axes": True, "lines": lines}, com]


def _thinned(n: int) -> np.ndarray:
    return np.unique(np.linspace(0, n - 1, min(n, MAX_SAMPLES)).astype(int)) if n else np.arange(0)


def compared(store: RolloutStore, run_ids: list[int]) -> dict:
    """Runs side by side: each one's doc and curve (headline figure per rollout), and the
    settings in which they differ (path -> value per run)."""
    runs = store.runs_by_id(run_ids)
    missing = sorted(set(run_ids) - {r.run_id for r in runs})
    if missing:
        raise BadInput(f"runs={','.join(map(str, run_ids))}: no run {missing[0]} in {store.location}")
    settings = [settings_of(r) for r in runs]
    paths = sorted(set().union(*settings))
    differ = {p: [s.get(p) for s in settings] for p in paths if len({repr(s.get(p)) for s in settings}) > 1}
    return {"runs": run_docs(store, runs), "curves": [rollout_points(store, r) for r in runs], "differences": differ}


def study_view(store: RolloutStore, name: str) -> dict:
    """A study's table (:func:`evopolctl.study_table.study_rows`), its savings against each swept
    setting and the parallel coordinates over swept settings and outcomes."""
    from evopolctl.study import summarize_study
    from evopolctl.study_table import study_rows

    doc = summarize_study(store, name)
    outcomes = [_outcomes(point) for point in doc["points"]]
    swept = sorted({path for point in doc["points"] for path in point["overrides"]})
    dims = swept + sorted({k for o in outcomes for row in o for k in row if k != "variant"})
    rows = [{**point["overrides"], **row} for point, o in zip(doc["points"], outcomes) for row in o]
    return {"study": name, "table": study_rows(doc), "swept": swept, "dimensions": dims, "rows": rows}


def _outcomes(point: dict) -> list[dict]:
    """Per learned variant of a study's point, its numbers: a walking point's saving against
    the initial gait, % and learned energy, J per cycle; another task's final reward."""
    rows = []
    for variant, v in point.get("variants", {}).items():
        saving = v.get("saving_vs_initial") or {}
        rows.append({"variant": variant, "saving vs initial %": _scaled(saving.get("mean"), 100),
                     "learned J per cycle": (v.get("best_energy") or {}).get("mean")})
    for variant, v in point.get("comparison", {}).items():
        rows.append({"variant": variant, "final reward": v.get("final_mean")})
    return rows


def _scaled(x: float | None, k: float) -> float | None:
    return None if x is None else k * x
