"""The constant sweep baseline: constant policies at evenly spaced values, one rollout each.

For walking it finds the best constant height: what a learned gait must beat to show that
*varying* the height saves energy. Deterministic, so a comparison has one sweep run, not one
per seed. A :class:`~evopolctl.learners.base.Learner` of one resolution that resumes by
replay.
"""

from __future__ import annotations

import numpy as np

from evopolctl.learners.base import Candidate, Capability, EliteEntry, check_not_done, check_reward, check_told
from evopolctl.policy import SplinePolicy


class ConstantSweep:
    """Constant policies at ``n`` evenly spaced values of [0, 1], one rollout each (ask/tell).

    Rollout 0 is the ``first`` value (the task's initial policy, the baseline of every run);
    the grid follows in increasing order, without ``first`` if it lies on it.

    Parameters
    ----------
    n : int
        Number of grid values, at least 2.
    first : float
        Value of rollout 0.
    n_knots, dims : int
        Shape of each policy (D, K); the spline of equal knots is the constant.
    cyclic : bool
    """

    capabilities = Capability.NONE
    replays = None

    def __init__(self, n: int, first: float, n_knots: int, dims: int = 1, cyclic: bool = False):
        grid = np.linspace(0.0, 1.0, n)
        self.values = np.concatenate([[first], grid[~np.isclose(grid, first)]])
        self.shape = (dims, n_knots)
        self.cyclic = cyclic
        self.n_told = 0
        self.best: EliteEntry | None = None
        self._pending: Candidate | None = None

    @property
    def n_rollouts(self) -> int:
        return int(self.values.shape[0])

    @property
    def resolution(self) -> int:
        return self.shape[1]

    @property
    def done(self) -> bool:
        return self.n_told >= self.n_rollouts

    def ask(self) -> Candidate:
        """The next constant (the same one again until it is told)."""
        check_not_done(self)
        if self._pending is None:
            params = np.full(self.shape, self.values[self.n_told])
            policies = tuple(SplinePolicy(row, self.cyclic) for row in params)
            self._pending = Candidate(self.n_told, self.n_told + 1, params, policies, True, 0)
        return self._pending

    def ask_batch(self) -> list[Candidate]:
        return [self.ask()]

    def tell(self, candidate: Candidate, reward: float, stored_as: int | None = None) -> bool:
        """Take the asked rollout's reward; returns False (there is no schedule to apply)."""
        check_told(self.n_told, self._pending, candidate)
        check_reward("the constant sweep", candidate, reward)
        self._pending = None
        self.n_told += 1
        if self.best is None or reward > self.best.reward:
            self.best = EliteEntry(candidate.index if stored_as is None else stored_as, float(reward), candidate.params)
        return False

    def state(self) -> dict:
        return {"algorithm": "sweep", "values": self.values.tolist(), "n_told": self.n_told}
