"""Tasks: experiment 1 (function), experiment 2 (obstacles), the COMAN walking task, and the
tasks of other code: a Python entry and the Gymnasium environments (:mod:`evopolctl.tasks.user`)."""

from __future__ import annotations

from evopolctl.config import (Experiment, FunctionTaskParams, GymnasiumTaskParams, ObstacleTaskParams,
                              PythonTaskParams, WalkingTaskParams)
from evopolctl.errors import BadInput
from evopolctl.tasks.base import Outcome, RolloutStatus, SeededTask, Task, rollout_seed


def make_task(experiment: Experiment, executor=None) -> Task:
    """The task an experiment file describes; ``executor`` (the walking task only) replaces
    the one the file names, e.g. the hardware adapter of ``learn --robot``.

    A ``python`` task imports its entry and calls it here (so each worker process builds its
    own); a bad entry is a :class:`~evopolctl.tasks.user.TaskEntryError` naming it.
    """
    params = experiment.task
    if executor is not None and not isinstance(params, WalkingTaskParams):
        raise BadInput(f"--robot runs the walking task only; this experiment's task is {params.kind!r}")
    if isinstance(params, FunctionTaskParams):
        from evopolctl.tasks.function import FunctionTask

        return FunctionTask(params)
    if isinstance(params, ObstacleTaskParams):
        from evopolctl.tasks.obstacles import ObstacleTask

        return ObstacleTask(params)
    if isinstance(params, WalkingTaskParams):
        from evopolctl.tasks.walking import WalkingTask

        return WalkingTask(params, executor)
    if isinstance(params, PythonTaskParams):
        from evopolctl.tasks.user import build_python_task

        return build_python_task(params)
    if isinstance(params, GymnasiumTaskParams):
        from evopolctl.tasks.gym import GymEnvError, GymnasiumEpisodes
        from evopolctl.tasks.user import TaskExited, TaskSource, TaskTimedOut, UserTask, distribution_of, user_code

        try:
            with user_code("gymnasium.make", params.timeout):
                episodes = GymnasiumEpisodes(params)
        except (TaskTimedOut, TaskExited, SystemExit) as exc:  # what GymnasiumEpisodes' own checks let through
            raise GymEnvError(f"task.env {params.env!r}: cannot make it: {type(exc).__name__}: {exc}") from None
        entry = episodes.env.spec.entry_point if isinstance(episodes.env.spec.entry_point, str) else "gymnasium"
        return UserTask(episodes, TaskSource(episodes.name, params.env, *distribution_of(entry)), params)
    raise TypeError(f"no task for {type(params).__name__}")


__all__ = ["Outcome", "RolloutStatus", "SeededTask", "Task", "make_task", "rollout_seed"]
