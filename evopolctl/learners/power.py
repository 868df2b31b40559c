"""PoWER (Kober and Peters) with an evolving spline parametrization, in ask/tell form.

The learner holds a mean policy of D splines with K knots each (an array of shape (D, K)),
a per-knot exploration variance of the same shape, and the ``sigma`` best rollouts so far
(the importance-sampled set, "elite" here) at the current resolution. One iteration is one
rollout, as in the paper and its reference code. A run of ``n_iter`` iterations has
``n_iter + 1`` rollouts: rollout 0 executes the initial policy without noise (the baseline),
rollouts 1 .. n_iter - 1 explore, and rollout ``n_iter`` re-executes the best one so far.

1. ``ask()``: theta = clip(mean + N(0, variance), 0, 1), or the noiseless policy above.
2. ``tell(reward)``: the rollout joins the elite if it is among the ``sigma`` best; then
   mean <- mean + sum_j R_j (theta_j - mean) / sum_j R_j over the elite, and
   variance <- decay * variance (so rollout i explores with variance_0 * decay^i).
3. ``grow(L)``: Algorithm 1 on the mean, the variance profile and ONLY the elite's
   parameters. This is exact: rewards never change, so a rollout that has left the top
   ``sigma`` can never re-enter it, and re-parametrizing it would be wasted work.

Each rollout's noise is drawn from its own stream, ``SeedSequence(seed, spawn_key=(index,))``,
so the noise of rollout ``i`` does not depend on how many processes ran the others, nor on
when the learner was stopped and resumed. The whole state is plain data (:meth:`state`),
stored with each rollout.
"""

from __future__ import annotations

import numpy as np

from evopolctl.errors import EvopolError
from evopolctl.learners.base import (Candidate, Capability, EliteEntry, Regrowth, check_not_done, check_reward,
                                     check_told)
from evopolctl.learners.schedules import Progress
from evopolctl.policy import SplinePolicy, evolve, knot_positions


#: Iterations of best-reward history kept in the state: the plateau schedule compares the
#: best now with the best ``patience`` (at most 64) iterations ago.
HISTORY = 65


def exploration_noise(seed: int, index: int, shape: tuple[int, ...]) -> np.ndarray:
    """Standard normal noise of rollout ``index`` of a run with ``seed``, shape ``shape``."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))
    return rng.standard_normal(shape)


class PoWER:
    """PoWER learner over D spline policies (a :class:`~evopolctl.learners.base.Learner` that
    grows and restores from its state).

    Parameters
    ----------
    seed : int
        Seed of the run; rollout ``i`` explores with ``exploration_noise(seed, i, ...)``.
    n_iter : int
        Iterations: the first executes the initial policy, the next ``n_iter - 1`` explore
        with ``batch_size`` rollouts each, and a final rollout re-executes the best.
    sigma : int
        Size of the importance-sampled set.
    variance, decay : float
        Initial per-knot exploration variance and its multiplier per iteration.
    initial : float or array (D, K)
        Initial mean policy values.
    n_knots : int
        Initial resolution K.
    dims : int
        Number of splines D (1 for a curve, 2 for a planar path).
    cyclic : bool
        Periodic splines (first knot = last knot).
    batch_size : int
        Rollouts per exploring iteration; the mean and the variance change once per iteration.
    """

    capabilities = Capability.GROWS | Capability.RESTORES
    replays = None

    def __init__(self, *, seed: int, n_iter: int, sigma: int, variance: float, decay: float,
                 initial: float | np.ndarray, n_knots: int, dims: int = 1, cyclic: bool = False,
                 batch_size: int = 1):
        if sigma < 1:
            raise EvopolError(f"sigma must be at least 1, got {sigma}")
        if batch_size < 1:
            raise EvopolError(f"batch_size must be at least 1, got {batch_size}")
        self.seed = int(seed)
        self.n_iter = int(n_iter)
        self.sigma = int(sigma)
        self.decay = float(decay)
        self.cyclic = bool(cyclic)
        self.batch_size = int(batch_size)
        self.mean = self._tie(np.broadcast_to(np.asarray(initial, dtype=float), (dims, n_knots)).copy())
        self.variance = np.full((dims, n_knots), float(variance))
        self.elite: list[EliteEntry] = []
        self.n_told = 0
        self.best_history: list[float] = []  # best reward after each of the last HISTORY iterations
        self.last_grown = 0  # iterations done when the resolution last grew
        self._pending: dict[int, Candidate] = {}

    # -- ask / tell ---------------------------------------------------------------------

    @property
    def resolution(self) -> int:
        return int(self.mean.shape[1])

    @property
    def dims(self) -> int:
        return int(self.mean.shape[0])

    @property
    def n_rollouts(self) -> int:
        """Rollouts in the whole run: the initial one, batch_size per exploring iteration, the best."""
        return (self.n_iter - 1) * self.batch_size + 2

    @property
    def done(self) -> bool:
        return self.n_told >= self.n_rollouts

    @property
    def best(self) -> EliteEntry | None:
        return self.elite[0] if self.elite else None

    def iteration_of(self, index: int) -> int:
        """The (1-based) iteration of rollout ``index``; the final rollout counts as n_iter + 1."""
        if index == 0:
            return 1
        if index == self.n_rollouts - 1:
            return self.n_iter + 1
        return 1 + -(-index // self.batch_size)

    @property
    def iterations_done(self) -> int:
        """Iterations whose every rollout has been told."""
        if self.n_told == 0:
            return 0
        last = self.iteration_of(self.n_told - 1)
        return last if self.n_told == self.n_rollouts or self.iteration_of(self.n_told) > last else last - 1

    def ask_batch(self) -> list[Candidate]:
        """The rollouts of the current iteration that have not been told yet, in index order.

        They all explore around the same mean, so they may run side by side; their results
        must be told in index order.
        """
        check_not_done(self)
        iteration = self.iteration_of(self.n_told)
        indices = range(self.n_told, self.n_rollouts)
        return [self._candidate(i) for i in indices if self.iteration_of(i) == iteration]

    def ask(self) -> Candidate:
        """The next rollout to execute. Asking twice without a tell returns the same one."""
        check_not_done(self)
        return self._candidate(self.n_told)

    def _candidate(self, index: int) -> Candidate:
        if index in self._pending:
            return self._pending[index]
        final = index == self.n_rollouts - 1
        if index == 0:
            raw = self.mean
        elif final:
            raw = self.best.params
        else:
            raw = self.mean + exploration_noise(self.seed, index, self.mean.shape) * np.sqrt(self.variance)
        n_clipped = int(np.count_nonzero((raw < 0.0) | (raw > 1.0)))
        params = self._tie(np.clip(raw, 0.0, 1.0))
        policies = tuple(SplinePolicy(row, self.cyclic) for row in params)
        candidate = Candidate(index, min(self.iteration_of(index), self.n_iter), params, policies,
                              index == 0 or final, n_clipped)
        self._pending[index] = candidate
        return candidate

    def tell(self, candidate: Candidate, reward: float, stored_as: int | None = None) -> bool:
        """Take the reward of ``candidate`` (the next rollout in index order) and update.

        ``stored_as`` is the rollout's index in the store when that differs from the
        candidate's (rollouts aborted by a fault take store indices but are never told); the
        elite refers to rollouts by it.

        Returns True when this completed an iteration: then the mean and the variance were
        updated, and the schedule may grow the policy.
        """
        check_told(self.n_told, self._pending.get(candidate.index), candidate)
        check_reward("PoWER", candidate, reward)
        del self._pending[candidate.index]
        iteration = self.iteration_of(self.n_told)
        self.n_told += 1
        self._admit(EliteEntry(candidate.index if stored_as is None else stored_as, float(reward), candidate.params))
        if not self.done and self.iteration_of(self.n_told) == iteration:
            return False
        self.best_history = (self.best_history + [self.best.reward])[-HISTORY:]
        weights = np.array([e.reward for e in self.elite])
        deltas = np.stack([e.params for e in self.elite]) - self.mean
        self.mean = self._tie(self.mean + np.tensordot(weights, deltas, axes=1) / weights.sum())
        self.variance = self.variance * self.decay
        return True

    def _admit(self, entry: EliteEntry) -> None:
        # Stable: among equal rewards the earlier rollout ranks first.
        elite = self.elite + [entry]
        elite.sort(key=lambda e: (-e.reward, e.index))
        self.elite = elite[: self.sigma]

    # -- evolving parametrization -------------------------------------------------------

    def progress(self) -> Progress:
        """Where the run stands for its schedule, after the iteration just told."""
        return Progress(iteration=self.iterations_done + 1, n_iter=self.n_iter, resolution=self.resolution,
                        last_grown=self.last_grown, best_history=tuple(self.best_history))

    def grow(self, n_knots: int) -> list[Regrowth]:
        """Re-parametrize the mean, the variance and the elite to ``n_knots`` knots."""
        if n_knots <= self.resolution:
            return []
        # The variance is a per-knot profile, not a curve: carry it over by linear interpolation.
        old_x, new_x = knot_positions(self.resolution), knot_positions(n_knots)
        self.mean = self._evolve_rows(self.mean, n_knots)[0]
        self.variance = np.stack([np.interp(new_x, old_x, row) for row in self.variance])
        regrown = []
        elite = []
        for e in self.elite:
            params, error = self._evolve_rows(e.params, n_knots)
            elite.append(EliteEntry(e.index, e.reward, params))
            regrown.append(Regrowth(e.index, n_knots, params, error))
        self.elite = elite
        self.last_grown = self.iterations_done
        return regrown

    def _evolve_rows(self, params: np.ndarray, n_knots: int) -> tuple[np.ndarray, float]:
        rows, errors = zip(*(evolve(SplinePolicy(row, self.cyclic), n_knots) for row in params))
        return np.stack([p.values for p in rows]), float(max(errors))

    def _tie(self, params: np.ndarray) -> np.ndarray:
        if self.cyclic:
            params[:, -1] = params[:, 0]
        return params

    # -- state --------------------------------------------------------------------------

    def state(self) -> dict:
        """Everything needed to continue exactly, as JSON-ready data."""
        return {
            "algorithm": "power",
            "seed": self.seed,
            "n_iter": self.n_iter,
            "sigma": self.sigma,
            "decay": self.decay,
            "cyclic": self.cyclic,
            "batch_size": self.batch_size,
            "mean": self.mean.tolist(),
            "variance": self.variance.tolist(),
            "elite": [{"index": e.index, "reward": e.reward, "params": e.params.tolist()} for e in self.elite],
            "n_told": self.n_told,
            "best_history": self.best_history,
            "last_grown": self.last_grown,
        }

    @classmethod
    def from_state(cls, state: dict) -> "PoWER":
        """Rebuild a learner from :meth:`state` output."""
        if state.get("algorithm") != "power":
            raise EvopolError(f"not a PoWER learner's state (algorithm {state.get('algorithm')!r})")
        mean = np.array(state["mean"], dtype=float)
        self = cls(seed=state["seed"], n_iter=state["n_iter"], sigma=state["sigma"], variance=0.0,
                   decay=state["decay"], initial=mean, n_knots=mean.shape[1], dims=mean.shape[0],
                   cyclic=state["cyclic"], batch_size=state.get("batch_size", 1))
        self.variance = np.array(state["variance"], dtype=float)
        self.elite = [EliteEntry(e["index"], e["reward"], np.array(e["params"], dtype=float)) for e in state["elite"]]
        self.n_told = state["n_told"]
        self.best_history = list(state["best_history"])
        self.last_grown = state["last_grown"]
        return self
