"""`runs`, `rollouts` and `export`: reading the store, and managing its runs."""

from __future__ import annotations

import re
from datetime import datetime, timedelta, timezone
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.table import Table
from rich.text import Text

from evopolctl.commands.common import (
    DbOpt, FormatOpt, JsonOpt, err, output_format, print_json, print_listing, print_table, rollout_doc,
    store_at, writable,
)
from evopolctl.commands.completion import complete_group, complete_run
from evopolctl.errors import BadInput
from evopolctl.export import ExportFormat, TraceFormat, export, export_traces
from evopolctl.jsondoc import dumps
from evopolctl.kinds.base import kind_names
from evopolctl.limits import MAX_ROLLOUTS
from evopolctl.store.domain import RunStatus

if TYPE_CHECKING:
    from evopolctl.store.store import RolloutStore

runs_app = typer.Typer(help="List, inspect, rename, tag, note and delete runs.", no_args_is_help=True)
rollouts_app = typer.Typer(help="List and inspect the rollouts of a run, and write out their traces.",
                           no_args_is_help=True)

RunArg = Annotated[str, typer.Argument(help="Run id or name.", autocompletion=complete_run)]


def _record(store: RolloutStore, run) -> dict:
    """runs show's record of ``run`` (evopolctl.search reads the task kinds: imported here, not
    when completion or --help loads this module)."""
    from evopolctl.search import run_docs

    return run_docs(store, [run])[0]


def _show(doc: dict, as_json: bool) -> None:
    """One record: a JSON document, or a two-column table of its fields, nested ones a row per
    entry (``metrics.distance``, ``knots[1]``), never Python's repr of a dict or list."""
    if as_json:
        print_json(doc)
        return
    table = Table("field", "value", show_header=False)
    for k, v in doc.items():
        for field, text in _rows(k, v):
            table.add_row(field, Text(text))
    print_table(table)


def _rows(key: str, value) -> list[tuple[str, str]]:
    """The table rows of one field: a mapping a row per key, a list of lists a row per list."""
    if key == "tags":
        return [(key, _tags_text(value))]
    if isinstance(value, dict) and value:
        return [row for k, v in value.items() for row in _rows(f"{key}.{k}", v)]
    if isinstance(value, list) and value and all(isinstance(v, list) for v in value):
        return [(f"{key}[{i}]", _text(v)) for i, v in enumerate(value)]
    return [(key, _text(value))]


def _text(value) -> str:
    """A value as a person reads it: numbers to 6 digits, lists comma-separated, JSON for the rest."""
    if value is None or value == [] or value == {}:
        return ""
    if isinstance(value, float):
        return _fmt(value)
    if isinstance(value, datetime):
        return value.strftime("%Y-%m-%d %H:%M:%S %Z").strip()
    if isinstance(value, list) and all(isinstance(v, (int, float, str)) for v in value):
        return ", ".join(_text(v) for v in value)
    if isinstance(value, (list, dict)):
        return dumps(value)
    return str(value)


def _fmt(x: float | None, spec: str = ".6g") -> str:
    return "" if x is None else format(x, spec)


def _tags_text(tags: dict) -> str:
    return ",".join(f"{k}={v}" for k, v in tags.items())


def _key_values(pairs: list[str], what: str) -> dict[str, str]:
    """``KEY=VALUE`` arguments as a dict; one without ``=`` is BadInput naming it."""
    found = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise BadInput(f"{what} {pair!r}: write KEY=VALUE")
        found[key] = value
    return found


_AGO = re.compile(r"^(\d+(?:\.\d+)?)([mhdw])$")
_UNITS = {"m": "minutes", "h": "hours", "d": "days", "w": "weeks"}


def parse_since(text: str, now: datetime | None = None) -> datetime:
    """``--since``: an ISO date or time (``2026-12-01``, ``2026-12-01T08:00``; UTC unless it
    says its zone) or an age, ``30m``, ``6h``, ``2d``, ``1w`` before ``now``."""
    ago = _AGO.match(text.strip())
    if ago:
        try:
            return (now or datetime.now(timezone.utc)) - timedelta(**{_UNITS[ago[2]]: float(ago[1])})
        except OverflowError:  # before year 1
            raise BadInput(f"--since {text!r}: an age that reaches back before year 1") from None
    try:
        moment = datetime.fromisoformat(text.strip())
    except ValueError:
        raise BadInput(f"--since {text!r}: give a date (2026-12-01), a time (2026-12-01T08:00) "
                       "or an age (30m, 6h, 2d, 1w)") from None
    return moment if moment.tzinfo else moment.replace(tzinfo=timezone.utc)


def _point_text(point: dict) -> str:
    """A study point's settings, by their last name: ``spring_stiffness=156``."""
    return ",".join(f"{path.rsplit('.', 1)[-1]}={value}" for path, value in point.items())


def _headline_text(d: dict) -> str:
    value = d["headline_value"]
    return "" if value is None else f"{value:.4g} {d['headline_unit']}".rstrip()


#: runs list's columns; the third number says which give way first on a narrow terminal (group
#: and point last: a comparison's run names them already, ``GROUP-VARIANT-sSEED``).
RUN_COLUMNS = (
    ("id", lambda d: d["run_id"], 0), ("name", lambda d: d["name"], 0), ("task", lambda d: d["task"], 5),
    ("status", lambda d: d["status"], 0), ("variant", lambda d: d["variant"], 0), ("group", lambda d: d["group"], 1),
    ("point", lambda d: _point_text(d["point"]), 1), ("best", _headline_text, 0),
    ("reward", lambda d: _fmt(d["best_reward"], ".4g"), 4), ("rollouts", lambda d: d["n_rollouts"], 3),
    ("knots", lambda d: d["resolution"], 7), ("seed", lambda d: d["seed"], 8),
    ("tags", lambda d: _tags_text(d["tags"]), 2), ("created", lambda d: d["created_at"].strftime("%Y-%m-%d %H:%M"), 6),
)


@runs_app.command("list")
def runs_list(
    status: Annotated[list[RunStatus] | None, typer.Option(help="Only runs with this status (repeat for several).")] = None,
    task: Annotated[str | None, typer.Option(help=f"Only runs of this task: {', '.join(kind_names())}.")] = None,
    group: Annotated[str | None, typer.Option(help="Only the runs of this comparison group.", autocompletion=complete_group)] = None,
    tag: Annotated[list[str] | None, typer.Option(help="Only runs tagged KEY=VALUE (repeat: all of them).")] = None,
    name: Annotated[str | None, typer.Option(help="Only runs whose name matches this shell pattern ('walk*').")] = None,
    since: Annotated[str | None, typer.Option(help="Only runs created since a date (2026-12-01), a time or an age (6h, 2d).")] = None,
    where: Annotated[str | None, typer.Option(help="Only runs this filter admits: comparisons of metrics (of the best rollout), settings and fields joined by and/or, e.g. 'energy_per_cycle < 19 and sim.spring_stiffness >= 1000'.")] = None,
    sort: Annotated[str | None, typer.Option(help="Order by a key (headline: best first; any metric, setting or field), optionally followed by asc or desc: 'energy_per_cycle desc'.")] = None,
    fmt: FormatOpt = None,
    db: DbOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """The runs in the store, oldest first (or --sort), with their variant, group and best in the task's units (filters combine)."""
    from evopolctl.search import parse, search

    chosen = output_format(fmt, as_json)
    tags = _key_values(tag or [], "--tag")
    moment = None if since is None else parse_since(since)
    if where is not None:
        parse(where)  # a bad filter is refused before the store is read
    with store_at(db) as store:
        runs = store.runs_with_scores(status=status or (), task=task, group=group, tags=tags, name=name, since=moment)
        docs = search(store, runs, where=where, sort=sort)
    print_listing(docs, RUN_COLUMNS, chosen)


@runs_app.command("show")
def runs_show(run: RunArg, db: DbOpt = None, as_json: JsonOpt = False) -> None:
    """One run: status, progress, best rollout, resolution, group, tags, where it came from."""
    with store_at(db) as store:
        _show(_record(store, store.get_run(run)), as_json)


@runs_app.command("delete")
def runs_delete(
    runs: Annotated[list[str], typer.Argument(help="Run ids or names.", autocompletion=complete_run)],
    yes: Annotated[bool, typer.Option("--yes", help="Delete without asking.")] = False,
    db: DbOpt = None,
) -> None:
    """Delete runs with everything they own: rollouts, traces, learner states, re-fits, tags."""
    with store_at(db) as store:
        found = list({info.run_id: info for info in map(store.get_run, runs)}.values())  # all exist, or none goes
        listing = ", ".join(f"{r.run_id} ({r.name}, {r.status.value}, {r.n_rollouts} rollouts)" for r in found)
        if not yes:
            try:
                confirmed = typer.confirm(f"delete {listing}?", default=False, err=True)
            except typer.Abort:  # end of input
                confirmed = False
            if not confirmed:
                err.print("nothing deleted")
                raise typer.Exit(1)
        for info in found:
            store.delete_run(info.run_id)
    err.print(f"deleted {listing}")


@runs_app.command("rename")
def runs_rename(run: RunArg, new: Annotated[str, typer.Argument(help="The new name (unique, not a number).")],
                db: DbOpt = None, as_json: JsonOpt = False) -> None:
    """Give a run a new name; its id and everything it holds stay."""
    with store_at(db) as store:
        info = store.get_run(run)
        renamed = store.rename_run(info.run_id, new)
        if as_json:
            print_json(_record(store, renamed))
    if not as_json:
        err.print(f"run {renamed.run_id}: {info.name} -> {renamed.name}")


@runs_app.command("tag")
def runs_tag(run: RunArg, tags: Annotated[list[str], typer.Argument(help="KEY=VALUE pairs.")],
             db: DbOpt = None, as_json: JsonOpt = False) -> None:
    """Set tags on a run (a key it has gets the new value)."""
    pairs = _key_values(tags, "tag")
    with store_at(db) as store:
        _tags_done(store, store.tag_run(store.get_run(run).run_id, pairs), as_json)


@runs_app.command("note")
def runs_note(run: RunArg, text: Annotated[str, typer.Argument(help='The note (free text; "" removes it).')],
              db: DbOpt = None, as_json: JsonOpt = False) -> None:
    """Keep a free-text note with a run (it replaces the one it had), shown by runs show and the report."""
    with store_at(db) as store:
        noted = store.note_run(store.get_run(run).run_id, text)
        if as_json:
            print_json(_record(store, noted))
    if not as_json:
        err.print(f"run {noted.run_id} ({noted.name}) note: {noted.note or 'none'}")


@runs_app.command("untag")
def runs_untag(run: RunArg, keys: Annotated[list[str], typer.Argument(help="Keys of the tags to remove.")],
               db: DbOpt = None, as_json: JsonOpt = False) -> None:
    """Remove tags from a run."""
    with store_at(db) as store:
        _tags_done(store, store.untag_run(store.get_run(run).run_id, keys), as_json)


def _tags_done(store: RolloutStore, info, as_json: bool) -> None:
    if as_json:
        print_json(_record(store, info))
    else:
        err.print(f"run {info.run_id} ({info.name}) tags: {_tags_text(info.tags) or 'none'}")


ROLLOUT_COLUMNS = (
    ("index", lambda d: d["index"]), ("iter", lambda d: d["iteration"]), ("knots", lambda d: d["resolution"]),
    ("reward", lambda d: _fmt(d["reward"])), ("status", lambda d: d["status"]), ("energy", lambda d: _fmt(d["energy"])),
    ("reason", lambda d: d["reason"]),
)


@rollouts_app.command("list")
def rollouts_list(
    run: RunArg,
    best: Annotated[int | None, typer.Option(min=1, max=MAX_ROLLOUTS, help="Only the N best rollouts, best first.")] = None,
    fmt: FormatOpt = None,
    db: DbOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """The rollouts of a run, in order (or the best N)."""
    chosen = output_format(fmt, as_json)
    with store_at(db) as store:
        rollouts = store.rollouts(store.get_run(run).run_id, best=best)
    print_listing([rollout_doc(r) for r in rollouts], ROLLOUT_COLUMNS, chosen)


@rollouts_app.command("show")
def rollouts_show(
    run: RunArg,
    index: Annotated[int, typer.Argument(min=0, help="Rollout index (0-based).")],
    db: DbOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """One rollout: knots, reward, status, metrics and the names of its traces."""
    with store_at(db) as store:
        _show(rollout_doc(store.rollout(store.get_run(run).run_id, index)), as_json)


@rollouts_app.command("traces")
def rollouts_traces(
    run: RunArg,
    index: Annotated[int, typer.Argument(min=0, help="Rollout index (0-based).")],
    out_path: Annotated[Path, typer.Option("--out", help="File to write: .npz (numpy), .csv (pandas, MATLAB) or .parquet.")],
    names: Annotated[str | None, typer.Option("--names", help="Comma-separated trace names [default: all].")] = None,
    db: DbOpt = None,
) -> None:
    """Write a rollout's traces to a file: .npz keeps every array as stored; .csv and .parquet
    are one row per sample (columns NAME or NAME_j), for traces of one length."""
    fmt = TraceFormat.of(out_path)
    chosen = None if names is None else [n.strip() for n in names.split(",") if n.strip()]
    writable(out_path)
    with store_at(db) as store:
        info = store.get_run(run)
        traces = store.traces(info.run_id, index, chosen)
    if not traces:
        raise BadInput(f"rollout {index} of run {info.run_id} has no traces (a {info.task} rollout keeps none)")
    written = export_traces(traces, fmt, out_path, chosen=chosen is not None)
    err.print(f"wrote {len(traces)} traces of rollout {index} of run {info.run_id} to {out_path} ({written})")


def export_cmd(
    run: RunArg,
    fmt: Annotated[ExportFormat | None, typer.Option("--format", help="Table format [default: by --out's suffix, .csv or .parquet; else csv].")] = None,
    out_path: Annotated[Path, typer.Option("--out", help="File to write.")] = Path("rollouts.csv"),
    db: DbOpt = None,
) -> None:
    """Write a run's rollouts (one row each; knots and nested metrics as JSON, booleans
    true/false) to CSV or Parquet."""
    chosen = ExportFormat.of(fmt, out_path)
    writable(out_path)
    with store_at(db) as store:
        n = export(store.rollouts(store.get_run(run).run_id), chosen, out_path)
    err.print(f"wrote {n} rollouts to {out_path}")


def register(app: typer.Typer) -> None:
    app.add_typer(runs_app, name="runs")
    app.add_typer(rollouts_app, name="rollouts")
    app.command("export")(export_cmd)
