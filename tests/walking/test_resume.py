"""Kill a short walking run (SIGKILL mid-run, or stop it with --rollouts) and resume it: same rollouts."""

import json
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


def test_a_walking_run_of_the_first_model_is_not_resumed_but_still_reads(experiment_file, tmp_path):
    """A run learned before the model changed (no ``model`` in its config, the gait's
    ``waist_above_com`` in its experiment) would continue on another robot: resume refuses it,
    naming the versions; its report and listings still read it."""
    import sqlalchemy as sa

    from evopolctl.coman import MODEL_VERSION
    from evopolctl.runs import experiment_of

    db = str(tmp_path / "store.db")
    cli("learn", str(experiment_file), "--db", db, "--rollouts", "2")
    engine = sa.create_engine(f"sqlite:///{db}")
    with engine.begin() as conn:
        config = json.loads(conn.execute(sa.text("SELECT config FROM runs WHERE id = 1")).scalar_one())
        assert config.pop("model") == MODEL_VERSION
        del config["doc_version"]  # as the runs of model 1 were stored
        config["experiment"]["task"]["gait"]["waist_above_com"] = 0.14
        conn.execute(sa.text("UPDATE runs SET config = :c WHERE id = 1"), {"c": json.dumps(config)})
    engine.dispose()
    proc = subprocess.run([sys.executable, "-m", "evopolctl.cli", "resume", "1", "--db", db],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    assert f"version 1 of the COMAN model; this evopolctl simulates version {MODEL_VERSION}" in proc.stderr
    with RolloutStore(db, create=False) as store:
        assert experiment_of(store.get_run(1)).task.gait.nominal_height == 0.305
    cli("runs", "show", "1", "--db", db)
