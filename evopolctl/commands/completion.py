"""Shell completion from the store: run ids and names, comparison groups, studies.

Typer calls these while the user presses Tab (``evopolctl --install-completion``), with the
command line parsed so far: its ``--db`` (else ``EVOPOL_DB``, else runs/evopol.db) names the
store. A SQLite store's runs are read with the standard library's sqlite3, read-only: the
store's own interface would import SQLAlchemy, most of a Tab's time; a database URL is read
through the store. A store that cannot be read completes nothing: completion never prints an
error.
"""

from __future__ import annotations

import json
import os
import sqlite3
from contextlib import closing
from pathlib import Path
from typing import NamedTuple

import typer

from evopolctl.errors import EvopolError
from evopolctl.store.location import given_db, sqlite_file


class _Run(NamedTuple):
    run_id: int
    name: str
    task: str
    group: str | None
    study: str | None


def _sqlite_runs(path: str) -> list[_Run]:
    if not os.path.isfile(path):
        return []
    with closing(sqlite3.connect(f"{Path(path).as_uri()}?mode=ro", uri=True, timeout=1.0)) as connection:
        rows = connection.execute("SELECT id, name, task, group_name, config FROM runs ORDER BY id").fetchall()
    return [_Run(i, name, task, group, json.loads(config).get("study")) for i, name, task, group, config in rows]


def _runs(ctx: typer.Context) -> list[_Run]:
    try:
        db = given_db(ctx.params.get("db"))
        path = sqlite_file(db)
        if path is not None:
            return _sqlite_runs(path)
        from evopolctl.commands.common import store_at

        with store_at(db) as store:
            return [_Run(r.run_id, r.name, r.task, r.group, r.config.get("study")) for r in store.list_runs()]
    except (EvopolError, OSError, sqlite3.Error, ValueError, AttributeError):  # AttributeError: a config not an object
        return []


def complete_run(ctx: typer.Context, incomplete: str) -> list[tuple[str, str]]:
    """Run ids and names that start with ``incomplete``, each with what it is."""
    found = []
    for run in _runs(ctx):
        if str(run.run_id).startswith(incomplete):
            found.append((str(run.run_id), f"{run.name}, {run.task}"))
        if run.name.startswith(incomplete) and not incomplete.isdigit():
            found.append((run.name, f"run {run.run_id}, {run.task}"))
    return found


def complete_group(ctx: typer.Context, incomplete: str) -> list[str]:
    """Comparison groups (a study's: one per point) that start with ``incomplete``."""
    return sorted({r.group for r in _runs(ctx) if r.group and r.group.startswith(incomplete)})


def complete_study(ctx: typer.Context, incomplete: str) -> list[str]:
    """Studies that start with ``incomplete``."""
    return sorted({r.study for r in _runs(ctx) if r.study and r.study.startswith(incomplete)})
