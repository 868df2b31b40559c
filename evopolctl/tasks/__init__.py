"""Tasks: experiment 1 (function), experiment 2 (obstacles), the COMAN walking task, and the
tasks of other code: a Python entry and the Gymnasium environments (:mod:`evopolctl.tasks.user`)."""

from __future__ import annotations

from evopolctl.config import Experiment
from evopolctl.errors import BadInput
from evopolctl.kinds import kind_of, resolve
from evopolctl.tasks.base import Outcome, RolloutStatus, SeededTask, Task, rollout_seed


def make_task(experiment: Experiment, executor=None) -> Task:
    """The task an experiment file describes, built as its kind says
    (:attr:`~evopolctl.kinds.base.TaskKind.build`); ``executor`` (a kind that takes one: walking)
    replaces the one the file names, e.g. the hardware adapter of ``learn --robot``.

    A ``python`` task imports its entry and calls it here (so each worker process builds its
    own); a bad entry is a :class:`~evopolctl.tasks.user.TaskEntryError` naming it.
    """
    params = experiment.task
    kind = kind_of(params.kind)
    if executor is not None and not kind.takes_executor:
        raise BadInput(f"--robot runs the walking task only; this experiment's task is {params.kind!r}")
    build = resolve(kind.build)
    return build(params, executor) if kind.takes_executor else build(params)


__all__ = ["Outcome", "RolloutStatus", "SeededTask", "Task", "make_task", "rollout_seed"]
