import os
import subprocess
import sys
from pathlib import Path

import pytest

RUNS = Path(__file__).resolve().parents[2] / "runs"


@pytest.fixture
def db(tmp_path) -> str:
    return str(tmp_path / "store.db")


@pytest.fixture
def small_function(tmp_path) -> Path:
    """Experiment 1 with 20 iterations, so a run takes well under a second."""
    text = (RUNS / "function.toml").read_text().replace("n_iter = 100", "n_iter = 20")
    path = tmp_path / "function-small.toml"
    path.write_text(text)
    return path


def cli(*args: str, env: dict | None = None, check: int | None = 0) -> subprocess.CompletedProcess:
    """Run the real console entry point in a subprocess (exit codes, stdout/stderr as a user sees them)."""
    proc = subprocess.run([sys.executable, "-m", "evopolctl.cli", *args], capture_output=True, text=True,
                          env={**os.environ, **(env or {})}, timeout=300)
    if check is not None:
        assert proc.returncode == check, f"exit {proc.returncode}\nstdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
    return proc


@pytest.fixture(scope="session")
def walking_store(tmp_path_factory) -> Path:
    """A folder whose runs/evopol.db (the default store) holds, as the README makes them, a
    walking run (run 1, 4 rollouts of runs/walking-short.toml), then a comparison of it over
    one seed with every variant (runs 2-5: evolving, fixed, cma, a 3-point sweep)."""
    folder = tmp_path_factory.mktemp("walking-store")
    exp = folder / "walking.toml"
    exp.write_text((RUNS / "walking-short.toml").read_text().replace("n_iter = 7 ", "n_iter = 3 ", 1))
    env = {k: v for k, v in os.environ.items() if k != "EVOPOL_DB"}
    for args in (["learn", str(exp)],
                 ["compare", str(exp), "--seeds", "1", "--variants", "evolving,fixed,cma,sweep", "--sweep-points", "3",
                  "--group", "walk"]):
        proc = subprocess.run([sys.executable, "-m", "evopolctl.cli", *args], cwd=folder, env=env,
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr
    return folder
