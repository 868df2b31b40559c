"""`schema` and `db upgrade`."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from evopolctl.commands.common import DbOpt, err, writable
from evopolctl.config import json_schema
from evopolctl.errors import EvopolError
from evopolctl.store.store import upgrade

SCHEMA_PATH = Path("schemas/experiment.schema.json")

db_app = typer.Typer(help="Rollout store maintenance.", no_args_is_help=True)


def schema_text() -> str:
    return json.dumps(json_schema(), indent=2, sort_keys=True) + "\n"


def schema(
    out_path: Annotated[Path, typer.Option("--out", help="Where to write the schema.")] = SCHEMA_PATH,
    check: Annotated[bool, typer.Option("--check", help="Only check that the file is up to date (exit 1 if stale).")] = False,
) -> None:
    """Write the JSON Schema of experiment files (schemas/experiment.schema.json)."""
    text = schema_text()
    if check:
        if not out_path.exists() or out_path.read_text() != text:
            raise EvopolError(f"{out_path} is stale: run `evopolctl schema` and commit the result")
        err.print(f"{out_path} is up to date")
        return
    writable(out_path).write_text(text)
    err.print(f"wrote {out_path}")


@db_app.command("upgrade")
def db_upgrade(db: DbOpt = None, create: Annotated[bool, typer.Option(
        "--create", help="Make a new store if the SQLite file does not exist (else a missing file is refused).")] = False) -> None:
    """Migrate the rollout store to the schema of this evopolctl."""
    before, after = upgrade(db, create=create)
    if before == after:
        err.print(f"the store is already at revision {after}")
    else:
        err.print(f"migrated the store from revision {before or '(empty)'} to {after}")


def register(app: typer.Typer) -> None:
    app.command()(schema)
    app.add_typer(db_app, name="db")
