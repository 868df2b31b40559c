"""Shell completion from the store: run ids and names, comparison groups, studies.

Typer calls these while the user presses Tab (``evopolctl --install-completion``), with the
command line parsed so far: its ``--db`` (else ``EVOPOL_DB``, else runs/evopol.db) names the
store. A store that cannot be read completes nothing: completion never prints an error.
"""

from __future__ import annotations

import typer

from evopolctl.errors import EvopolError


def _runs(ctx: typer.Context) -> list:
    from evopolctl.commands.common import store_at

    try:
        with store_at(ctx.params.get("db")) as store:
            return store.list_runs()
    except (EvopolError, OSError):
        return []


def complete_run(ctx: typer.Context, incomplete: str) -> list[tuple[str, str]]:
    """Run ids and names that start with ``incomplete``, each with what it is."""
    found = []
    for run in _runs(ctx):
        if str(run.run_id).startswith(incomplete):
            found.append((str(run.run_id), f"{run.name}, {run.task}, {run.status.value}"))
        if run.name.startswith(incomplete) and not incomplete.isdigit():
            found.append((run.name, f"run {run.run_id}, {run.task}, {run.status.value}"))
    return found


def complete_group(ctx: typer.Context, incomplete: str) -> list[str]:
    """Comparison groups (a study's: one per point) that start with ``incomplete``."""
    return sorted({r.group for r in _runs(ctx) if r.group and r.group.startswith(incomplete)})


def complete_study(ctx: typer.Context, incomplete: str) -> list[str]:
    """Studies that start with ``incomplete``."""
    studies = {r.config.get("study") for r in _runs(ctx)} - {None}
    return sorted(s for s in studies if s.startswith(incomplete))
