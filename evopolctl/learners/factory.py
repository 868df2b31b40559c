"""The learner of each comparison variant: PoWER, or a baseline (CMA-ES, the constant sweep).

What :mod:`evopolctl.loop` builds a run's learner with, fresh or to be restored
(:func:`evopolctl.loop.learner_at`).
"""

from __future__ import annotations

import math

import numpy as np

from evopolctl.config import Experiment
from evopolctl.learners.base import Learner
from evopolctl.learners.power import PoWER
from evopolctl.learners.schedules import initial_resolution
from evopolctl.learners.sweep import ConstantSweep
from evopolctl.tasks.base import Task

#: The comparison variants learned by a baseline learner instead of PoWER.
BASELINES = ("cma", "sweep")
#: Constant values a sweep run tries unless its comparison said otherwise.
SWEEP_POINTS = 21


def learner_class(variant: str | None) -> type[Learner]:
    """The learner of a comparison's ``variant`` (None: a plain run): PoWER, or a baseline."""
    if variant == "cma":
        from evopolctl.learners.cmaes import CMAES

        return CMAES
    return ConstantSweep if variant == "sweep" else PoWER


def make_learner(variant: str | None, experiment: Experiment, task: Task, seed: int,
                 sweep_points: int = SWEEP_POINTS) -> Learner:
    """A fresh learner of ``variant``: PoWER at the schedule's initial resolution; CMA-ES at
    ``knots_to`` knots with PoWER's budget; the sweep's ``sweep_points`` constants."""
    lp = experiment.learner
    cls = learner_class(variant)
    k = initial_resolution(experiment.schedule) if cls is PoWER else experiment.schedule.knots_to
    initial = task.initial(k) if lp.initial is None else lp.initial
    if cls is PoWER:
        return PoWER(seed=seed, n_iter=lp.n_iter, sigma=lp.sigma, variance=lp.variance, decay=lp.decay,
                     initial=initial, n_knots=k, dims=task.dims, cyclic=task.cyclic, batch_size=lp.batch_size)
    if cls is ConstantSweep:
        first = float(np.mean(initial))  # the initial policy's constant (every task starts constant)
        return ConstantSweep(sweep_points, first, 3 if task.cyclic else 2, task.dims, task.cyclic)
    return cls(seed=seed, n_rollouts=lp.n_rollouts, initial=initial, n_knots=k, dims=task.dims,
               sigma0=lp.cma_sigma0 or math.sqrt(lp.variance), cyclic=task.cyclic)
