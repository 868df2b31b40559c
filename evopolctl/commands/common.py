"""Options and output helpers shared by every command module."""

from __future__ import annotations

import csv
import os
import shlex
import sys
from collections.abc import Callable, Sequence
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.console import Console
from rich.table import Column, Table
from rich.text import Text

# Messages go to stderr (err); stdout (out) carries data only (tables or one JSON document).
# Neither reads rich markup: run names, reasons and install hints (``evopolctl[cma]``) print as they are.
from evopolctl.commands.console import err, out, say  # noqa: F401 (the commands' consoles, from here)
from evopolctl.errors import BadInput
from evopolctl.export import csv_cell
from evopolctl.jsondoc import dumps

if TYPE_CHECKING:
    from evopolctl.store.store import RolloutStore

JsonOpt = Annotated[bool, typer.Option("--json", help="Print one JSON document on stdout.")]


class OutputFormat(str, Enum):
    TABLE = "table"
    JSON = "json"
    CSV = "csv"


FormatOpt = Annotated[OutputFormat | None, typer.Option(
    "--format", help="table (aligned text), json (as --json) or csv (nested values as JSON) [default: table].")]


def store_at(db: str | None, create: bool = False) -> RolloutStore:
    """The store ``--db`` names. SQLAlchemy is imported here, when a command runs: Tab
    completion builds every command of a group and must not wait for it."""
    from evopolctl.store.store import RolloutStore

    return RolloutStore(db, create=create)


def output_format(fmt: OutputFormat | None, as_json: bool) -> OutputFormat:
    """The format of a listing from ``--format`` and ``--json`` (which must agree)."""
    if as_json and fmt not in (None, OutputFormat.JSON):
        raise BadInput(f"--json and --format {fmt.value} disagree: give one of them")
    return OutputFormat.JSON if as_json else (fmt or OutputFormat.TABLE)


def print_table(table: Table) -> None:
    """A table on stdout: boxed on a terminal; plain, untruncated aligned text otherwise."""
    if out.is_terminal:
        out.print(table)
        return
    table.box, table.show_edge, table.pad_edge = None, False, False
    # As wide as the longest row needs: a pipe or a file must never get a cut cell.
    wide = Console(markup=False, highlight=False, width=1 << 20, color_system=None)
    with wide.capture() as captured:
        wide.print(table)
    sys.stdout.write("".join(line.rstrip() + "\n" for line in captured.get().splitlines()))
    sys.stdout.flush()


#: A listing's column: header, the cell of a doc, and (optional) when it gives way on a narrow
#: terminal: 0 never (its cells wrap instead), higher numbers first.
ListingColumn = tuple[str, Callable[[dict], Any]] | tuple[str, Callable[[dict], Any], int]


def print_listing(docs: Sequence[dict], columns: Sequence[ListingColumn], fmt: OutputFormat) -> None:
    """Records on stdout: a table of ``columns``, a JSON list of the docs, or CSV of every key
    of the docs. On a terminal the table fits its width: columns empty in every row, then
    those that give way first are left out (``--format json|csv`` or a pipe has them all), and
    what still does not fit wraps: a cell is never cut."""
    if fmt is OutputFormat.JSON:
        print_json(list(docs))
    elif fmt is OutputFormat.CSV:
        keys = list(dict.fromkeys(k for d in docs for k in d))
        writer = csv.writer(sys.stdout, lineterminator="\n")
        writer.writerow(keys)
        writer.writerows([csv_cell(d.get(k)) for k in keys] for d in docs)
        sys.stdout.flush()
    else:
        cells = [[_cell(c[1](d)) for d in docs] for c in columns]
        shown = list(range(len(columns)))
        if out.is_terminal:
            shown = _fitting(columns, cells, out.width)
        table = Table(*(Column(columns[i][0], overflow="fold") for i in shown))
        for row in range(len(docs)):
            table.add_row(*(Text(cells[i][row]) for i in shown))
        print_table(table)


def _fitting(columns: Sequence[ListingColumn], cells: list[list[str]], width: int) -> list[int]:
    """The columns of a terminal table of ``width``: without those empty in every row, then
    without those that may give way (rank > 0), highest first, until the rest fit unwrapped."""
    rank = [c[2] if len(c) > 2 else 0 for c in columns]
    shown = [i for i, col in enumerate(cells) if any(col)]

    def needed(chosen: list[int]) -> int:  # rich's box: 3 characters per column and 1 more
        return sum(max(len(columns[i][0]), *(len(c) for c in cells[i]), 0) + 3 for i in chosen) + 1

    for i in sorted((i for i in shown if rank[i]), key=lambda i: -rank[i]):
        if needed(shown) <= width:
            break
        shown.remove(i)
    return shown


def _cell(value: Any) -> str:
    return "" if value is None else str(value)


def writable(path: Path, option: str = "--out") -> Path:
    """``path`` if a file can be written there (its folder made if missing), else BadInput.

    Checked before any work, so an unwritable ``--out`` (``/proc/x.csv``, a read-only
    folder, a path through a file) costs nothing and prints no traceback.
    """
    folder = path.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
        if path.is_dir():
            raise BadInput(f"{option} {path}: is a folder; name a file")
        existed = path.exists()
        open(path, "ab").close()  # "a": an existing file is not truncated
        if not existed:
            path.unlink()
    except OSError as exc:
        raise BadInput(f"{option} {path}: cannot write there ({exc.strerror or exc})") from None
    return path


def writable_dir(path: Path, option: str = "--out") -> Path:
    """``path`` as a folder that files can be written in (made if missing), else BadInput."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".evopolctl-write-test"
        probe.touch()
        probe.unlink()
    except OSError as exc:
        raise BadInput(f"{option} {path}: cannot write files there ({exc.strerror or exc})") from None
    return path
DbOpt = Annotated[
    str | None,
    typer.Option("--db", envvar="EVOPOL_DB", help="SQLAlchemy URL or SQLite path of the rollout store [default: runs/evopol.db]."),
]


def print_json(doc: Any) -> None:
    """Write ``doc`` as one JSON document on stdout (numpy scalars and arrays allowed; NaN and
    infinities, which JSON has not, become null)."""
    sys.stdout.write(dumps(doc, indent=2) + "\n")
    sys.stdout.flush()


def parse_knots(text: str | None) -> list[float] | None:
    """Parse ``--knots v1,v2,...`` into floats; a bad entry is a BadInput naming it."""
    from evopolctl.errors import BadInput

    if text is None:
        return None
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError as exc:
        raise BadInput(f"--knots: {exc}") from exc


def rollout_doc(r) -> dict:
    """A rollout as the JSON of ``rollouts list`` / ``rollouts show``."""
    return {
        "index": r.index, "iteration": r.iteration, "resolution": r.resolution, "reward": r.reward,
        "status": r.status.value, "reason": r.reason, "energy": r.energy, "executor": r.executor,
        "duration_s": r.duration_s, "noiseless": r.noiseless, "knots": r.knots.tolist(),
        "metrics": dict(r.metrics), "traces": list(r.trace_names),
    }


def with_db(command: str, db: str | None) -> str:
    """``command`` with the same --db, for a user to run next (its password masked: never printed)."""
    from evopolctl.store.database import ENV_VAR, mask_password

    if not db or db == os.environ.get(ENV_VAR):  # from EVOPOL_DB: still set for the next command
        return command
    shown = mask_password(db)
    hint = f"{command} --db {shown}"
    return hint if shown == db else f"{hint}   (the password is masked: put it back, or set {ENV_VAR})"


def resume_hint(run_id: int, db: str | None, options: Sequence[str] = ()) -> str:
    """The command that resumes a run, with ``options`` (the words a resume needs again, such
    as ``--robot ADDR``) and the same --db (:func:`with_db`)."""
    return with_db(shlex.join(["evopolctl", "resume", str(run_id), *options]), db)
