"""Every next command printed is one that works: it keeps the options the command needs."""

import shlex
import signal

import pytest

from evopolctl.store.store import RolloutStore

from .conftest import RUNS, cli
from .test_interrupts import long_function, start, wait_for_rollouts

pytestmark = pytest.mark.slow


def test_the_compare_hint_after_ctrl_c_keeps_the_workers_and_continues_the_comparison(tmp_path):
    exp = long_function(tmp_path, 400)
    db = str(tmp_path / "cmp.db")
    proc = start("compare", str(exp), "--seeds", "2", "--workers", "2", "--group", "G", "--db", db)
    wait_for_rollouts(db, 5)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    hint = err.strip().splitlines()[-1].strip()
    assert hint.startswith("evopolctl compare ") and "--workers 2" in hint, err
    cli(*shlex.split(hint)[1:])
    with RolloutStore(db, create=False) as store:
        assert {r.status.value for r in store.list_runs()} == {"finished"}


def test_resume_of_a_robot_run_without_robot_names_the_option(tmp_path):
    """A run of `task.executor = "robot"` (runs/walking-coman.toml) cannot go on without the
    robot: resume says which option it needs, as learn does."""
    db = str(tmp_path / "robot.db")
    with RolloutStore(db) as store:
        from evopolctl.config import load_experiment
        from evopolctl.loop import start_run

        start_run(store, load_experiment(RUNS / "walking-coman.toml"), source=str(RUNS / "walking-coman.toml"))
    done = cli("resume", "1", "--db", db, check=2)
    assert "--robot tcp://HOST:PORT" in done.stderr and "run 1 (walking-coman-1)" in done.stderr, done.stderr
