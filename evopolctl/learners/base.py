"""The learner contract: ask/tell in one shape for every learner, and what each one can do.

The loop (:mod:`evopolctl.loop`) drives every learner the same way, as pycma's
``OOOptimizer`` and Optuna's samplers have one interface::

    while not learner.done:
        for candidate in learner.ask_batch():      # the rollouts that may run side by side
            ...execute...
            completed = learner.tell(candidate, reward, stored_as)   # in index order

What differs between learners is declared, never found out by their class
(:class:`Capability`): whether the schedule may grow the policy (PoWER), and whether a
learner resumes from its stored state or by replay (a new learner with the run's seed is
asked again and told each stored reward). A learner that replays a third-party optimizer
names it and its version (:attr:`Learner.replays`), so a resume under another version is
refused (:func:`evopolctl.loop.learner_at`).

Every learner keeps the same rules, tested over each of them through ``ask_batch`` as the
loop calls it (tests/learning/test_learner_contract.py): ``tell`` takes the asked candidates in
index order, each once, with a finite positive reward (else :class:`~evopolctl.errors.EvopolError`);
``ask_batch`` after the last tell is an error; ``state()`` is JSON data naming its ``algorithm``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Flag, auto
from typing import TYPE_CHECKING, ClassVar, Protocol

import numpy as np

from evopolctl.errors import EvopolError
from evopolctl.policy import SplinePolicy

if TYPE_CHECKING:
    from evopolctl.learners.schedules import Progress


@dataclass(frozen=True)
class EliteEntry:
    """A rollout in the importance-sampled set: its index, reward and parameters (D, K)."""

    index: int
    reward: float
    params: np.ndarray


@dataclass(frozen=True)
class Candidate:
    """What ``ask_batch`` hands out: the parameters to execute, as splines and as an array."""

    index: int
    iteration: int
    params: np.ndarray  # (D, K), in [0, 1]
    policies: tuple[SplinePolicy, ...]
    noiseless: bool
    n_clipped: int

    @property
    def resolution(self) -> int:
        return int(self.params.shape[1])


@dataclass(frozen=True)
class Regrowth:
    """One re-parametrized elite entry (for the store's reparametrizations table)."""

    rollout_index: int
    resolution: int
    params: np.ndarray
    error: float


class Capability(Flag):
    """What a learner declares it can do beyond ask/tell (``Learner.capabilities``)."""

    NONE = 0
    #: ``grow(n_knots)`` and ``progress()``: the run's schedule may re-parametrize it.
    GROWS = auto()
    #: ``from_state(state)``: it resumes from its latest stored state; without it, by replay.
    RESTORES = auto()


class Learner(Protocol):
    """What the loop needs of a learner (see the module's notes)."""

    capabilities: ClassVar[Capability]
    #: The third-party optimizer a replay re-creates and its version, ``"cma 4.4.1"`` (None:
    #: evopolctl's own code); its stored state records it.
    replays: str | None
    n_rollouts: int
    done: bool
    resolution: int
    best: EliteEntry | None

    def ask_batch(self) -> list[Candidate]:
        """The rollouts that may run now (side by side), in index order; error when done."""

    def tell(self, candidate: Candidate, reward: float, stored_as: int | None = None) -> bool:
        """Take an asked candidate's reward (next in index order); ``stored_as``: its store
        index. True when that completed an iteration (the schedule may apply)."""

    def state(self) -> dict:
        """The learner's state as JSON data (``algorithm`` names it), stored with each rollout."""


class Growing(Learner, Protocol):
    """A learner with :attr:`Capability.GROWS`."""

    iterations_done: int  # iterations whose every rollout has been told

    def progress(self) -> Progress:
        """Where the run stands, for its schedule (:func:`~evopolctl.learners.schedules.next_resolution`)."""

    def grow(self, n_knots: int) -> list[Regrowth]:
        """Re-parametrize to ``n_knots`` knots; the regrown elite entries."""


def check_reward(learner: str, candidate: Candidate, reward: float) -> None:
    """Refuse a reward no learner takes: not finite, or not positive (PoWER weighs by it,
    CMA-ES is told -log R)."""
    if not (math.isfinite(reward) and reward > 0.0):
        raise EvopolError(f"{learner} needs positive rewards; rollout {candidate.index} returned {reward!r}")


def check_told(expected: int, pending: Candidate | None, candidate: Candidate) -> None:
    """Refuse a tell of anything but the candidate asked for at index ``expected``."""
    if pending is None or candidate.index != expected or candidate is not pending:
        raise EvopolError(f"tell() expects rollout {expected} as asked, got rollout {candidate.index}")


def check_not_done(learner: Learner) -> None:
    if learner.done:
        raise EvopolError("the run is complete: no rollout left to ask for")
