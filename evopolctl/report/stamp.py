"""What a drawn report was drawn from, so that ``report --all`` redraws only what changed.

Every report (``report RUN`` and each of ``report --all``) leaves a stamp file in its folder:
the ids of the runs it draws (the run, its comparison group's, its study's) and their latest
``updated_at``, which every stored rollout and status change moves. A folder whose stamp
equals the store's is current.
"""

from __future__ import annotations

import json
from pathlib import Path

from evopolctl.store.domain import RunInfo

STAMP = ".evopolctl-drawn-from"


def stamp_of(run: RunInfo, runs: list[RunInfo], video: bool = True) -> str:
    """What ``run``'s report is drawn from, among the store's ``runs``: it and its group's runs
    (ids and latest change); a study run's report draws every point of the study. A report
    drawn without its video (``--no-video``) says so: it is not the report with one."""
    study = run.config.get("study")
    drawn = [r for r in runs if r.run_id == run.run_id or (run.group and r.group == run.group)
             or (study and r.config.get("study") == study)]
    return json.dumps({"runs": sorted(r.run_id for r in drawn),
                       "updated_at": max(r.updated_at for r in drawn).isoformat(), **({} if video else {"video": False})})


def current(folder: Path, stamp: str) -> dict | None:
    """The summary.json in ``folder`` if its report was drawn from what ``stamp`` says, else None."""
    try:
        if (folder / STAMP).read_text() != stamp or not (folder / "index.html").exists():
            return None
        return json.loads((folder / "summary.json").read_text())
    except (OSError, ValueError):
        return None


def write_stamp(folder: Path, stamp: str) -> None:
    (folder / STAMP).write_text(stamp)
