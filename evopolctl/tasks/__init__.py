"""Tasks: experiment 1 (function), experiment 2 (obstacles), and the COMAN walking task."""

from __future__ import annotations

from evopolctl.config import Experiment, FunctionTaskParams, ObstacleTaskParams, WalkingTaskParams
from evopolctl.tasks.base import Outcome, Task


def make_task(experiment: Experiment) -> Task:
    """The task an experiment file describes."""
    params = experiment.task
    if isinstance(params, FunctionTaskParams):
        from evopolctl.tasks.function import FunctionTask

        return FunctionTask(params)
    if isinstance(params, ObstacleTaskParams):
        from evopolctl.tasks.obstacles import ObstacleTask

        return ObstacleTask(params)
    if isinstance(params, WalkingTaskParams):
        from evopolctl.tasks.walking import WalkingTask

        return WalkingTask(params)
    raise TypeError(f"no task for {type(params).__name__}")


__all__ = ["Outcome", "Task", "make_task"]
