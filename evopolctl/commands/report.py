"""`report RUN --out DIR`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from evopolctl.commands.common import DbOpt, err
from evopolctl.store.store import RolloutStore


def report(
    run: Annotated[str, typer.Argument(help="Run id or name.")],
    out_dir: Annotated[Path | None, typer.Option("--out", help="Folder for the figures [default: reports/RUN].")] = None,
    db: DbOpt = None,
) -> None:
    """Draw a run's figures (the paper's, from the store), summary.json and index.html."""
    from evopolctl.report.summary import build_report  # matplotlib: only for this command

    with RolloutStore(db, create=False) as store:
        info = store.get_run(run)
        out = out_dir or Path("reports") / str(info.run_id)
        build_report(store, info, out)
    err.print(f"report written to {out / 'index.html'}")


def register(app: typer.Typer) -> None:
    app.command()(report)
