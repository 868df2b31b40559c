"""`report RUN --out DIR` and `report --all --out DIR [--force]`."""

from __future__ import annotations

from contextlib import ExitStack
from pathlib import Path
from typing import Annotated

import typer

from evopolctl.commands.common import DbOpt, err, store_at, writable_dir
from evopolctl.commands.completion import complete_run
from evopolctl.commands.progress import Bar, Lines, progress
from evopolctl.errors import BadInput
from evopolctl.store.domain import RunInfo


class Shown:
    """Progress of reports on stderr: per report drawn (a bar, or lines) and per figure (the
    bar's text, or a line at most every EVOPOL_PROGRESS_EVERY seconds); one line per run's
    outcome. A :class:`evopolctl.report.overview.Watcher`."""

    def __init__(self, stack: ExitStack, description: str):
        self.stack, self.description = stack, description
        self.shown: Lines | Bar | None = None

    def planned(self, n_draw: int) -> None:
        self.shown = self.stack.enter_context(progress(n_draw, self.description, unit="reports"))

    def file(self, run: RunInfo, path: Path) -> None:
        self.shown.advance(0, f"run {run.run_id}: {path.name}")

    def done(self, run: RunInfo, state: str) -> None:
        if state == "drawn":
            self.shown.advance(1, f"run {run.run_id}: drawn")
        err.print(f"run {run.run_id} ({run.name}): {state}")


def report(
    run: Annotated[str | None, typer.Argument(help="Run id or name (not with --all).", autocompletion=complete_run)] = None,
    every: Annotated[bool, typer.Option("--all", help="Every run and comparison group of the store: DIR/index.html, "
                                        "each run's report in DIR/RUN (redrawn when the run changed).")] = False,
    force: Annotated[bool, typer.Option("--force", help="With --all: redraw every run's report, current or not.")] = False,
    no_video: Annotated[bool, typer.Option("--no-video", help="Leave out the video of a walking run's best rollout "
                                           "(rendering it is most of a walking report's time).")] = False,
    out_dir: Annotated[Path | None, typer.Option("--out", help="Folder for the figures [default: reports/RUN, or reports with --all].")] = None,
    db: DbOpt = None,
) -> None:
    """Draw a run's report (the paper's figures from the store, summary.json, index.html
    headed by the result), or with --all an index of the whole store. Every report is stamped
    with what it was drawn from: --all keeps a report that is current."""
    if every == (run is not None):
        raise BadInput("report: name one RUN, or give --all (not both)")
    if force and not every:
        raise BadInput("report: --force goes with --all (report RUN always draws)")
    from evopolctl.report.summary import build_report  # matplotlib: only for this command

    with store_at(db) as store, ExitStack() as stack:
        if every:
            from evopolctl.report.overview import build_overview

            out = writable_dir(out_dir or Path("reports"))
            build_overview(store, out, Shown(stack, "report --all"), force=force, video=not no_video)
        else:
            info = store.get_run(run)
            out = writable_dir(out_dir or Path("reports") / str(info.run_id))
            shown = Shown(stack, f"report run {info.run_id}")
            shown.planned(1)
            build_report(store, info, out, on_file=lambda path: shown.file(info, path), video=not no_video)
            shown.shown.advance(1, f"run {info.run_id}: drawn")
    err.print(f"report written to {out / 'index.html'}")


def register(app: typer.Typer) -> None:
    app.command()(report)
