"""Learning through the robot path: the same run as on the simulation executor, and a fault
mid-run that is stored as aborted, never learned from, and resumed past."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from evopolctl.config import load_experiment
from evopolctl.loop import RunAborted, learn, start_run
from evopolctl.store import RolloutStore
from evopolctl.tasks.walking import WalkingTask
from tests.walking.conftest import short_toml

from .conftest import robot_executor

pytestmark = [pytest.mark.slow, pytest.mark.exclusive]  # exclusive: wall-clock timing


def fingerprint(store, run_id):
    return [(r.status.value, r.knots.tolist(), r.reward, r.energy) for r in store.rollouts(run_id)
            if r.status.value != "aborted"]


@pytest.fixture(scope="module")
def experiment(tmp_path_factory):
    return load_experiment(short_toml(tmp_path_factory.mktemp("robot-learning"), n_iter=4))


@pytest.fixture(scope="module")
def direct(experiment, tmp_path_factory):
    with RolloutStore(str(tmp_path_factory.mktemp("direct") / "d.db")) as store:
        run = start_run(store, experiment, seed=5)
        learn(store, run, experiment=experiment, task=WalkingTask(experiment.task))
        return fingerprint(store, run.run_id)


def test_a_run_through_the_emulator_equals_the_run_on_the_simulation(experiment, direct, bridge, tmp_path):
    with RolloutStore(str(tmp_path / "r.db")) as store:
        run = start_run(store, experiment, seed=5)
        task = WalkingTask(experiment.task, robot_executor(bridge(), sim_params=experiment.task.sim))
        learn(store, run, experiment=experiment, task=task)
        assert fingerprint(store, run.run_id) == direct


def test_a_fault_mid_run_is_an_aborted_rollout_and_resume_carries_on(experiment, direct, bridge, tmp_path):
    with RolloutStore(str(tmp_path / "f.db")) as store:
        run = start_run(store, experiment, seed=5)
        faulty = WalkingTask(experiment.task, robot_executor(bridge(faults=("drop@rollout=3,at=1.0",)),
                                                              sim_params=experiment.task.sim))
        with pytest.raises(RunAborted, match="rollout 2 of run 1 was aborted: connection"):
            learn(store, run, experiment=experiment, task=faulty)
        aborted = store.rollout(run.run_id, 2)
        assert aborted.status.value == "aborted" and store.latest_state(run.run_id)["n_told"] == 2
        assert store.get_run(run.run_id).status.value == "interrupted"
        healthy = WalkingTask(experiment.task, robot_executor(bridge(), sim_params=experiment.task.sim))
        learn(store, store.get_run(run.run_id), experiment=experiment, task=healthy)
        assert fingerprint(store, run.run_id) == direct
        assert store.rollout(run.run_id, 3).knots.tolist() == aborted.knots.tolist()  # asked again


def test_learn_with_robot_and_yes_runs_the_file_on_the_bridge(experiment, direct, bridge, tmp_path, monkeypatch, capsys):
    from evopolctl.cli import main

    from .conftest import SECRET

    monkeypatch.setenv("EVOPOL_ROBOT_SECRET", SECRET.decode())
    server = bridge()
    file = short_toml(tmp_path, n_iter=4)
    db = str(tmp_path / "cli.db")
    with pytest.raises(SystemExit) as exit_info:
        main(["learn", str(file), "--seed", "5", "--robot", server.address, "--yes", "--db", db, "--workers", "2"])
    assert exit_info.value.code == 2 and "--robot drives one robot" in capsys.readouterr().err
    assert not (tmp_path / "cli.db").exists()  # bad input leaves no run behind
    main(["learn", str(file), "--seed", "5", "--robot", server.address, "--yes", "--db", db])
    with RolloutStore(db, create=False) as store:
        runs = store.list_runs()
        assert len(runs) == 1 and fingerprint(store, runs[0].run_id) == direct
        assert {r.executor for r in store.rollouts(runs[0].run_id)} == {f"robot {server.address}"}


RUNS = Path(__file__).resolve().parents[2] / "runs"


@pytest.mark.parametrize("stdin", ["empty", "closed"])
def test_learn_on_the_robot_without_yes_asks_and_no_answer_moves_nothing(stdin, bridge, tmp_path):
    """runs/walking-sim.toml says nothing about confirming: the operator is still asked, and an
    empty or closed standard input aborts before anything is sent to the robot."""
    from .conftest import SECRET

    server = bridge()
    db = str(tmp_path / "safe.db")
    env = {**os.environ, "EVOPOL_ROBOT_SECRET": SECRET.decode()}
    proc = subprocess.run(
        [sys.executable, "-m", "evopolctl.cli", "learn", str(RUNS / "walking-sim.toml"), "--robot", server.address,
         "--db", db], stdin=subprocess.DEVNULL if stdin == "empty" else None, capture_output=True, text=True,
        env=env, timeout=120, preexec_fn=(lambda: os.close(0)) if stdin == "closed" else None)
    assert proc.returncode == 1, proc.stderr
    assert "run it on the robot?" in proc.stderr and "operator" in proc.stderr
    # learn checks that the robot answers before it creates the run; nothing is uploaded or moved
    assert not {"upload", "armed", "started"} & {e.event for e in server.events}
    with RolloutStore(db, create=False) as store:
        (run,) = store.list_runs()
        (rollout,) = store.rollouts(run.run_id)
        assert rollout.status.value == "aborted" and rollout.executor == f"robot {server.address}"
        assert "operator" in rollout.reason
