"""Shared fixtures of the walking tests: a short walking experiment and one real rollout of it."""

from pathlib import Path

import pytest

from evopolctl.config import Experiment, WalkingTaskParams, load_experiment
from evopolctl.policy import SplinePolicy
from evopolctl.tasks.walking import WalkingTask

REPO = Path(__file__).resolve().parents[2]

#: Table 1 walking phases, shortened waits, one measured cycle: a rollout of about 5 s simulated.
WALKING_SHORT = REPO / "runs" / "walking-short.toml"


def short_toml(tmp_path: Path, n_iter: int = 7) -> Path:
    """runs/walking-short.toml with ``n_iter`` iterations (n_iter + 1 rollouts)."""
    path = tmp_path / "walking-short.toml"
    path.write_text(WALKING_SHORT.read_text().replace("n_iter = 7 ", f"n_iter = {n_iter} ", 1))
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
