"""Kill a short walking run (SIGKILL mid-run, or stop it with --rollouts) and resume it: same rollouts."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from evopolctl.errors import StoreError
from evopolctl.store.store import RolloutStore

from tests.walking.conftest import short_toml

pytestmark = pytest.mark.slow


def cli(*args: str) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, "-m", "evopolctl.cli", *args], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return proc


def stored(db: str, run: int = 1) -> list[tuple]:
    with RolloutStore(db, create=False) as store:
        if not store.list_runs():
            return []
        return [(r.index, r.status.value, r.reward, r.energy, tuple(np.asarray(r.knots).round(12)))
                for r in store.rollouts(run)]


@pytest.fixture(scope="module")
def experiment_file(tmp_path_factory):
    return short_toml(tmp_path_factory.mktemp("resume"), n_iter=7)


@pytest.fixture(scope="module")
def uninterrupted(experiment_file, tmp_path_factory) -> list[tuple]:
    db = str(tmp_path_factory.mktemp("whole") / "store.db")
    cli("learn", str(experiment_file), "--db", db)
    return stored(db)


def test_a_run_stopped_after_some_rollouts_resumes_to_the_same_rollouts(experiment_file, uninterrupted, tmp_path):
    db = str(tmp_path / "store.db")
    cli("learn", str(experiment_file), "--db", db, "--rollouts", "3")
    assert len(stored(db)) == 3
    cli("resume", "1", "--db", db)
    assert stored(db) == uninterrupted
    assert len(uninterrupted) == 8 and uninterrupted[0][1] == "ok"


def test_a_run_killed_mid_rollout_resumes_to_the_same_rollouts(experiment_file, uninterrupted, tmp_path):
    db = str(tmp_path / "store.db")
    proc = subprocess.Popen([sys.executable, "-m", "evopolctl.cli", "learn", str(experiment_file), "--db", db],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            if len(stored(db)) >= 3:
                break
        except StoreError:  # the store is still being created
            pass
        time.sleep(0.05)
    assert proc.poll() is None, "the run ended before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    n = len(stored(db))
    assert 3 <= n < 8
    cli("resume", "1", "--db", db)
    assert stored(db) == uninterrupted
