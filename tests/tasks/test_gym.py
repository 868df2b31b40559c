"""kind = "gymnasium": an open-loop spline per action dimension, the return mapped to a reward,
episodes seeded from the run (InvertedPendulum-v5: gymnasium[mujoco], the extra evopolctl[gym])."""

import math

import numpy as np
import pytest

import evopolctl
from evopolctl.config import validate_experiment
from evopolctl.tasks import rollout_seed
from evopolctl.tasks.gym import reward_of_return

from tests.cli.conftest import cli

pytest.importorskip("gymnasium", reason="the gymnasium task needs the extra evopolctl[gym]")

PENDULUM = {"learner": {"n_iter": 6, "batch_size": 2}, "schedule": {"knots_from": 3, "knots_to": 5},
            "task": {"kind": "gymnasium", "env": "InvertedPendulum-v5", "steps": 60, "return_target": 60.0}}


def rows(store, run_id):
    return [(r.index, r.reward, r.knots.tolist(), r.metrics["seed"]) for r in store.rollouts(run_id)]


def test_a_pendulum_run_maps_each_episodes_return_and_seeds_it_from_the_run(tmp_path):
    experiment = validate_experiment(PENDULUM)
    with evopolctl.open_store(str(tmp_path / "s.db")) as store:
        run = evopolctl.learn(experiment, db=store, seed=4)
        rollouts = store.rollouts(run.run_id)
        assert run.status.value == "finished" and len(rollouts) == 12
        assert run.config["task"]["label"] == "gymnasium:InvertedPendulum-v5" and run.config["task"]["dims"] == 1
        assert run.config["task"]["distribution"] == "gymnasium"
        for r in rollouts:
            # target 60 and the default scale |target| / 10 = 6
            assert r.reward == pytest.approx(math.exp((r.metrics["return"] - 60.0) / 6.0))
            assert r.metrics["seed"] == rollout_seed(4, r.index)
        traces = store.traces(run.run_id, 0)
        n = rollouts[0].metrics["steps"]
        assert traces["action"].shape == (n, 1) and traces["observation"].shape == (n + 1, 4)
        assert np.all(np.abs(traces["action"]) <= 3.0)  # the box's bounds
        assert traces["t"][1] == pytest.approx(0.04)  # the environment's dt, s


@pytest.mark.slow
def test_a_pendulum_run_has_the_same_episodes_with_2_workers_and_after_a_resume(tmp_path):
    experiment = validate_experiment(PENDULUM)
    with evopolctl.open_store(str(tmp_path / "s.db")) as store:
        one = evopolctl.learn(experiment, db=store, seed=9)
        two = evopolctl.learn(experiment, db=store, seed=9, workers=2)
        cut = evopolctl.learn(experiment, db=store, seed=9, rollouts=5)
        evopolctl.resume(cut.run_id, db=store)
        assert rows(store, one.run_id) == rows(store, two.run_id) == rows(store, cut.run_id)
        other = evopolctl.learn(experiment, db=store, seed=10)
        assert rows(store, other.run_id)[1][3] != rows(store, one.run_id)[1][3]


def test_the_reward_of_any_return_is_positive_and_finite():
    assert reward_of_return(60.0, 60.0, 6.0, 1e-30) == 1.0
    assert reward_of_return(1e9, 60.0, 6.0, 1e-30) == math.exp(700.0)
    assert reward_of_return(-1e9, 60.0, 6.0, 1e-30) == 1e-30


@pytest.mark.slow
@pytest.mark.parametrize("task, says", [
    ({"env": "NoSuchEnv-v0"}, "task.env 'NoSuchEnv-v0': cannot make it"),
    ({"env": "CartPole-v1"}, "is not a 1-D box with finite bounds"),
    ({"env": "InvertedPendulum-v5", "env_kwargs": {"wobble": 1}}, "unexpected keyword argument 'wobble'"),
])
def test_an_environment_an_open_loop_spline_cannot_drive_is_bad_input(tmp_path, task, says):
    path = tmp_path / "gym.toml"
    kwargs = "".join(f"\n[task.env_kwargs]\n{k} = {v}\n" for k, v in task.get("env_kwargs", {}).items())
    path.write_text(f'[learner]\n[schedule]\n[task]\nkind = "gymnasium"\nenv = "{task["env"]}"\n{kwargs}')
    proc = cli("learn", str(path), "--db", str(tmp_path / "s.db"), check=2)
    assert says in proc.stderr and "Traceback" not in proc.stderr
