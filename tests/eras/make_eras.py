"""Make the stores of earlier commits of main that tests/eras/test_eras.py replays.

Each ``<commit>.sql.gz`` is the SQL dump (``sqlite3.Connection.iterdump``) of a store that the
code of that commit wrote itself, through its own command line: so the schema, the alembic
revision and every stored document are exactly what a user of that commit has on disk.

    python tests/eras/make_eras.py aefbf43 df247bf a0e869c 87fdf73 ded80cf e287863 7778b8a

Each commit is exported with ``git archive`` into a temporary folder and run with this
venv's Python (``PYTHONPATH`` = that folder). What each store holds:

- a finished and an interrupted run of a small function experiment (runs/function.toml, 6
  iterations), and a comparison group of it (fixed, evolving, sweep; one seed);
- a finished and an interrupted walking run of runs/walking-short.toml (2 iterations, traces
  every 0.1 s to keep the dump small);
- where the commit has ``--sweep-param``: a study of the function experiment over
  learner.variance;
- where the commit has revision 0006: a note on run 1.
"""

from __future__ import annotations

import gzip
import os
import re
import sqlite3
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]


def _edit(text: str, replacements: dict[str, str]) -> str:
    for pattern, new in replacements.items():
        text, n = re.subn(pattern, new, text, count=1, flags=re.M)
        assert n == 1, pattern
    return text


def make(commit: str) -> Path:
    with tempfile.TemporaryDirectory() as tmp:
        code, db = Path(tmp) / "code", Path(tmp) / "store.db"
        code.mkdir()
        archive = subprocess.run(["git", "-C", str(REPO), "archive", commit], check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(code)], input=archive, check=True)
        function = code / "function-small.toml"
        function.write_text(_edit((code / "runs/function.toml").read_text(), {r"^n_iter = \d+": "n_iter = 6",
                                                                               r"^knots_to = \d+": "knots_to = 10"}))
        walking = code / "walking-small.toml"
        walking.write_text(_edit((code / "runs/walking-short.toml").read_text(),
                                 {r"^n_iter = \d+": "n_iter = 2", r"^trace_step = [0-9.]+": "trace_step = 0.1"}))
        env = {**os.environ, "PYTHONPATH": str(code), "EVOPOL_PROGRESS": "lines"}

        def cli(*args: str) -> None:
            proc = subprocess.run([sys.executable, "-m", "evopolctl.cli", *args, "--db", str(db)], cwd=code, env=env,
                                  capture_output=True, text=True)
            assert proc.returncode == 0, (args, proc.stderr[-2000:])

        cli("learn", str(function), "--name", "function-finished")
        cli("learn", str(function), "--name", "function-interrupted", "--rollouts", "3")
        cli("compare", str(function), "--seeds", "1", "--variants", "fixed,evolving,sweep", "--sweep-points", "3",
            "--group", f"group-{commit}")
        cli("learn", str(walking), "--name", "walking-finished")
        cli("learn", str(walking), "--name", "walking-interrupted", "--rollouts", "1")
        if "--sweep-param" in (code / "evopolctl/commands/learning.py").read_text():
            cli("compare", str(function), "--seeds", "1", "--variants", "fixed,evolving", "--group", f"study-{commit}",
                "--sweep-param", "learner.variance=0.01,0.04")
        if (code / "evopolctl/store/migrations/versions/0006_run_note.py").exists():
            cli("runs", "note", "1", "a note of its era")
        connection = sqlite3.connect(db)
        dump = "\n".join(connection.iterdump()) + "\n"
        connection.close()
    out = HERE / f"{commit}.sql.gz"
    out.write_bytes(gzip.compress(dump.encode(), mtime=0))
    return out


if __name__ == "__main__":
    for commit in sys.argv[1:]:
        out = make(commit)
        print(out, f"{out.stat().st_size / 1e3:.0f} kB")
