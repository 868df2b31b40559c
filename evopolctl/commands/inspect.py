"""`runs`, `rollouts` and `export`: reading the store."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from evopolctl.commands.common import DbOpt, JsonOpt, err, out, print_json, rollout_doc, run_doc
from evopolctl.export import ExportFormat, export
from evopolctl.store.store import RolloutStore

runs_app = typer.Typer(help="List and inspect runs.", no_args_is_help=True)
rollouts_app = typer.Typer(help="List and inspect the rollouts of a run.", no_args_is_help=True)

RunArg = Annotated[str, typer.Argument(help="Run id or name.")]


def _show(doc: dict, as_json: bool) -> None:
    """One record: a JSON document, or a two-column table of its fields."""
    if as_json:
        print_json(doc)
        return
    table = Table("field", "value", show_header=False)
    for k, v in doc.items():
        table.add_row(k, "" if v is None else str(v))
    out.print(table)


def _fmt(x: float | None, spec: str = ".6g") -> str:
    return "" if x is None else format(x, spec)


@runs_app.command("list")
def runs_list(db: DbOpt = None, as_json: JsonOpt = False) -> None:
    """All runs in the store."""
    with RolloutStore(db, create=False) as store:
        runs = store.list_runs()
    if as_json:
        print_json([run_doc(r) for r in runs])
        return
    table = Table("id", "name", "task", "status", "rollouts", "best", "knots", "seed")
    for r in runs:
        table.add_row(str(r.run_id), r.name, r.task, r.status.value, str(r.n_rollouts), _fmt(r.best_reward),
                      _fmt(r.resolution, "d"), str(r.seed))
    out.print(table)


@runs_app.command("show")
def runs_show(run: RunArg, db: DbOpt = None, as_json: JsonOpt = False) -> None:
    """One run: status, progress, best rollout, resolution, where it came from."""
    with RolloutStore(db, create=False) as store:
        _show(run_doc(store.get_run(run)), as_json)


@rollouts_app.command("list")
def rollouts_list(
    run: RunArg,
    best: Annotated[int | None, typer.Option(min=1, help="Only the N best rollouts, best first.")] = None,
    db: DbOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """The rollouts of a run, in order (or the best N)."""
    with RolloutStore(db, create=False) as store:
        rollouts = store.rollouts(store.get_run(run).run_id, best=best)
    if as_json:
        print_json([rollout_doc(r) for r in rollouts])
        return
    table = Table("index", "iter", "knots", "reward", "status", "energy", "reason")
    for r in rollouts:
        table.add_row(str(r.index), str(r.iteration), str(r.resolution), _fmt(r.reward), r.status.value,
                      _fmt(r.energy), r.reason or "")
    out.print(table)


@rollouts_app.command("show")
def rollouts_show(
    run: RunArg,
    index: Annotated[int, typer.Argument(min=0, help="Rollout index (0-based).")],
    db: DbOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """One rollout: knots, reward, status, metrics and the names of its traces."""
    with RolloutStore(db, create=False) as store:
        _show(rollout_doc(store.rollout(store.get_run(run).run_id, index)), as_json)


def export_cmd(
    run: RunArg,
    fmt: Annotated[ExportFormat, typer.Option("--format", help="Table format.")] = ExportFormat.CSV,
    out_path: Annotated[Path, typer.Option("--out", help="File to write.")] = Path("rollouts.csv"),
    db: DbOpt = None,
) -> None:
    """Write a run's rollouts (one row each, knots as JSON) to CSV or Parquet."""
    with RolloutStore(db, create=False) as store:
        n = export(store.rollouts(store.get_run(run).run_id), fmt, out_path)
    err.print(f"wrote {n} rollouts to {out_path}")


def register(app: typer.Typer) -> None:
    app.add_typer(runs_app, name="runs")
    app.add_typer(rollouts_app, name="rollouts")
    app.command("export")(export_cmd)
