"""Shared fixtures of the walking tests: a short walking experiment and one real rollout of it."""

from pathlib import Path

import pytest

from evopolctl.config import Experiment, WalkingTaskParams, load_experiment
from evopolctl.policy import SplinePolicy
from evopolctl.tasks.walking import WalkingTask

REPO = Path(__file__).resolve().parents[2]
WALKING_SIM = REPO / "runs" / "walking-sim.toml"

#: Table 1 walking phases, shortened waits, one measured cycle: a rollout of about 5 s simulated.
SHORT_GAIT = """
[task.gait]
wait_1 = 0.2
initialization = 0.3
wait_2 = 0.5
wait_end = 0.3
n_cycles = 1
"""


def short_toml(tmp_path: Path, n_iter: int = 7) -> Path:
    """runs/walking-sim.toml with a short gait and ``n_iter`` iterations (n_iter + 1 rollouts)."""
    text = WALKING_SIM.read_text()
    head = text[: text.index("[task.gait]")].replace("n_iter = 179", f"n_iter = {n_iter}")
    tail = text[text.index("[task.sim]"):]
    path = tmp_path / "walking-short.toml"
    path.write_text(head + SHORT_GAIT + "\n" + tail)
    return path


@pytest.fixture(scope="session")
def short_experiment(tmp_path_factory) -> Experiment:
    return load_experiment(short_toml(tmp_path_factory.mktemp("walking")))


@pytest.fixture(scope="session")
def short_params(short_experiment) -> WalkingTaskParams:
    return short_experiment.task


@pytest.fixture(scope="session")
def task(short_params) -> WalkingTask:
    return WalkingTask(short_params)


@pytest.fixture(scope="session")
def nominal(task):
    """The executor's result and the task's outcome of the constant nominal height (the baseline)."""
    pattern = task.plan(SplinePolicy(task.initial(4)[0], cyclic=True))
    result = task.executor.run(pattern)
    return pattern, result, task.judge(result, pattern.dt)
