"""CMA-ES baseline (the ``cma`` package, optional extra ``evopolctl[cma]``) in PoWER's ask/tell form.

It searches the same spline policy as PoWER at one fixed resolution with the same rollout
budget and the same run structure: rollout 0 executes the initial policy without noise (the
baseline), rollouts 1 .. n - 2 are CMA-ES samples, and the last one re-executes the best so
far. CMA-ES minimises, so it is told -log R (for R = exp(-k E / E0) that is k E / E0, the
energy itself up to a factor). Samples are clipped to [0, 1] like PoWER's, and a cyclic
policy's last knot is tied to its first (CMA-ES sees only the free knots).

``cma`` keeps its own random state, so the stored state is for inspection only: a CMA-ES run
resumes by replay (:func:`evopolctl.loop.learner_at`): a new learner with the run's seed is
asked and told the stored rewards again, which re-creates the same generations exactly, under
the same version of ``cma`` (each stored state records it; another one is refused).
"""

from __future__ import annotations

import math

import numpy as np

from evopolctl.errors import EvopolError
from evopolctl.extras import import_extra
from evopolctl.learners.base import Candidate, Capability, EliteEntry, check_not_done, check_reward, check_told
from evopolctl.policy import SplinePolicy


def _cma():
    return import_extra("cma", "the CMA-ES baseline")


class CMAES:
    """CMA-ES over D splines of K knots each, values in [0, 1] (a
    :class:`~evopolctl.learners.base.Learner` of one resolution that resumes by replay).

    Parameters
    ----------
    seed : int
        Seed of the run (``cma`` is seeded with ``seed + 1``: its 0 means "from the clock").
    n_rollouts : int
        Whole budget, the baseline and the final re-execution included (at least 3).
    initial : float or array (D, K)
        Initial policy values (the mean of the first generation and rollout 0).
    sigma0 : float
        Initial step size, normalised units (PoWER's sqrt(variance) compares).
    cyclic : bool
        Periodic splines: the last knot repeats the first, so K - 1 values per spline are free.
    popsize : int, optional
        Samples per generation [default: cma's 4 + 3 ln(n)].
    """

    capabilities = Capability.NONE

    def __init__(self, *, seed: int, n_rollouts: int, initial: float | np.ndarray, n_knots: int, dims: int = 1,
                 sigma0: float = 0.1, cyclic: bool = False, popsize: int | None = None):
        if n_rollouts < 3:
            raise EvopolError(f"CMA-ES needs at least 3 rollouts, got {n_rollouts}")
        self.cyclic = bool(cyclic)
        self.shape = (dims, n_knots)
        self.n_free = n_knots - 1 if self.cyclic else n_knots
        x0 = np.broadcast_to(np.asarray(initial, dtype=float), self.shape)[:, : self.n_free]
        opts = {"seed": int(seed) + 1, "bounds": [0.0, 1.0], "verbose": -9}
        if popsize is not None:
            opts["popsize"] = int(popsize)
        cma = _cma()
        self.replays = f"cma {cma.__version__}"  # what the replay of this run depends on
        self.es = cma.CMAEvolutionStrategy(x0.reshape(-1).tolist(), float(sigma0), opts)
        self.initial = self._full(x0.reshape(-1))
        self._n_rollouts = int(n_rollouts)
        self.n_told = 0
        self.best: EliteEntry | None = None
        self._batch: list[np.ndarray] = []  # the generation being evaluated (free parameters)
        self._fitness: list[float] = []
        self._pending: Candidate | None = None

    @property
    def n_rollouts(self) -> int:
        return self._n_rollouts

    @property
    def resolution(self) -> int:
        return self.shape[1]

    @property
    def done(self) -> bool:
        return self.n_told >= self._n_rollouts

    def _full(self, x: np.ndarray) -> np.ndarray:
        """Free parameters (D * n_free,) -> knot values (D, K), clipped, the cyclic knot tied."""
        v = np.clip(np.asarray(x, dtype=float).reshape(self.shape[0], self.n_free), 0.0, 1.0)
        return np.hstack([v, v[:, :1]]) if self.cyclic else v

    def ask(self) -> Candidate:
        """The next rollout (the same one again until it is told)."""
        check_not_done(self)
        if self._pending is not None:
            return self._pending
        index = self.n_told
        last = self._n_rollouts - 1
        if index == 0:
            params = self.initial
        elif index == last:
            params = self.best.params
        else:
            if not self._batch:
                self._batch = [np.asarray(x) for x in self.es.ask()]
                self._fitness = []
            params = self._full(self._batch[len(self._fitness)])
        policies = tuple(SplinePolicy(row, self.cyclic) for row in params)
        self._pending = Candidate(index, index + 1, params, policies, index in (0, last), 0)
        return self._pending

    def ask_batch(self) -> list[Candidate]:
        """One rollout at a time (a generation is told sample by sample)."""
        return [self.ask()]

    def tell(self, candidate: Candidate, reward: float, stored_as: int | None = None) -> bool:
        """Take the reward of the pending ``candidate``; a full generation updates CMA-ES.

        ``stored_as``: the rollout's store index (the best refers to it). Returns False: there
        is no schedule to apply."""
        check_told(self.n_told, self._pending, candidate)
        check_reward("CMA-ES", candidate, reward)
        self._pending = None
        self.n_told += 1
        if self.best is None or reward > self.best.reward:
            self.best = EliteEntry(candidate.index if stored_as is None else stored_as, float(reward), candidate.params)
        if candidate.noiseless:
            return False
        self._fitness.append(-math.log(reward))
        if len(self._fitness) == len(self._batch):
            self.es.tell(self._batch, self._fitness)
            self._batch = []
        return False

    def state(self) -> dict:
        """What a rollout's stored state shows of CMA-ES (for inspection; resuming replays)."""
        return {
            "algorithm": "cma",
            "replays": self.replays,
            "n_told": self.n_told,
            "n_rollouts": self._n_rollouts,
            "mean": self._full(self.es.mean).tolist(),
            "sigma": float(self.es.sigma),
            "generation": int(self.es.countiter),
            "best_index": None if self.best is None else self.best.index,
        }
