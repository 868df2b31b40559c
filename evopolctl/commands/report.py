"""`report RUN --out DIR` and `report --all --out DIR`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from evopolctl.commands.common import DbOpt, err, writable_dir
from evopolctl.commands.completion import complete_run
from evopolctl.errors import BadInput
from evopolctl.store.store import RolloutStore


def report(
    run: Annotated[str | None, typer.Argument(help="Run id or name (not with --all).", autocompletion=complete_run)] = None,
    every: Annotated[bool, typer.Option("--all", help="Every run and comparison group of the store: DIR/index.html, "
                                        "each run's report in DIR/RUN (redrawn when the run changed).")] = False,
    out_dir: Annotated[Path | None, typer.Option("--out", help="Folder for the figures [default: reports/RUN, or reports with --all].")] = None,
    db: DbOpt = None,
) -> None:
    """Draw a run's report (the paper's figures from the store, summary.json, index.html
    headed by the result), or with --all an index of the whole store."""
    if every == (run is not None):
        raise BadInput("report: name one RUN, or give --all (not both)")
    from evopolctl.report.summary import build_report  # matplotlib: only for this command

    with RolloutStore(db, create=False) as store:
        if every:
            from evopolctl.report.overview import build_overview

            out = writable_dir(out_dir or Path("reports"))
            build_overview(store, out, lambda r, state: err.print(f"run {r.run_id} ({r.name}): {state}"))
        else:
            info = store.get_run(run)
            out = writable_dir(out_dir or Path("reports") / str(info.run_id))
            build_report(store, info, out)
    err.print(f"report written to {out / 'index.html'}")


def register(app: typer.Typer) -> None:
    app.command()(report)
