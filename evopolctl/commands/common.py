"""Options and output helpers shared by every command module."""

from __future__ import annotations

import json
import sys
from typing import Annotated, Any

import typer
from rich.console import Console

#: Messages go to stderr; stdout carries data only (tables or one JSON document).
err = Console(stderr=True)
out = Console()

JsonOpt = Annotated[bool, typer.Option("--json", help="Print one JSON document on stdout.")]
DbOpt = Annotated[
    str | None,
    typer.Option("--db", envvar="EVOPOL_DB", help="SQLAlchemy URL or SQLite path of the rollout store [default: runs/evopol.db]."),
]


def print_json(doc: Any) -> None:
    """Write ``doc`` as one JSON document on stdout (numpy scalars and arrays allowed)."""
    sys.stdout.write(json.dumps(doc, indent=2, default=_json_default) + "\n")
    sys.stdout.flush()


def _json_default(o: Any) -> Any:
    import numpy as np

    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if hasattr(o, "isoformat"):
        return o.isoformat()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def parse_knots(text: str | None) -> list[float] | None:
    """Parse ``--knots v1,v2,...`` into floats; a bad entry is a BadInput naming it."""
    from evopolctl.errors import BadInput

    if text is None:
        return None
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError as exc:
        raise BadInput(f"--knots: {exc}") from exc
