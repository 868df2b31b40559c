"""The Task protocol: what the learning loop needs from a task.

A task's ``evaluate`` returns an :class:`~evopolctl.execution.Outcome` with its reward; the
outcome type and the rollout statuses live in :mod:`evopolctl.execution`.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from evopolctl.execution import Outcome
from evopolctl.policy import SplinePolicy
from evopolctl.status import RolloutStatus

__all__ = ["Outcome", "RolloutStatus", "SeededTask", "Task", "rollout_seed"]

#: spawn_key tail of a rollout's task seed; the learner's noise of rollout i is spawn_key (i,).
_TASK_STREAM = 1


class Task(Protocol):
    """A task turns policies into rewards.

    A task of other code (docs/tasks.md) needs only ``dims``, ``cyclic``, ``initial`` and
    ``evaluate``: :class:`~evopolctl.tasks.user.UserTask` adapts it and gives ``name`` and
    ``executor_name`` the entry's name unless it has its own.
    """

    #: Number of splines in a policy (1: a curve; 2: a planar path x(s), y(s)).
    dims: int
    #: Whether the splines are periodic (first knot = last knot).
    cyclic: bool
    name: str
    #: What executes its rollouts, as the store names it (``mujoco``, ``robot tcp://host:port``;
    #: the task's own name for a task computed in this process).
    executor_name: str

    def initial(self, n_knots: int) -> np.ndarray:
        """The task's starting policy values, shape (dims, n_knots)."""

    def evaluate(self, policies: tuple[SplinePolicy, ...]) -> Outcome:
        """Execute one rollout: ``ok`` or ``failed``, with a positive reward (the learner is told
        both); raise :class:`~evopolctl.errors.RolloutAborted` for a fault that is not the
        policy's doing."""


@runtime_checkable
class SeededTask(Protocol):
    """A task whose rollouts are random (an environment's reset): the loop hands it the
    rollout's own seed, :func:`rollout_seed`, instead of calling ``evaluate``."""

    def evaluate_seeded(self, policies: tuple[SplinePolicy, ...], seed: int) -> Outcome:
        """``evaluate`` with the rollout's seed."""


def rollout_seed(run_seed: int, index: int) -> int:
    """The task's seed of the learner's rollout ``index`` of a run seeded ``run_seed``.

    From ``SeedSequence(run_seed, spawn_key=(index, 1))``, a stream apart from the rollout's
    exploration noise: it depends on nothing but the run's seed and the rollout's index, so
    resume (an aborted rollout asked again gets its seed again) and any worker count give
    the same episodes. An int in [0, 2**32).
    """
    sequence = np.random.SeedSequence(run_seed, spawn_key=(index, _TASK_STREAM))
    return int(sequence.generate_state(1, np.uint32)[0])
