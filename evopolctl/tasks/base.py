"""The Task protocol: what the learning loop needs from a task, and what a rollout returns."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Protocol

import numpy as np

from evopolctl.policy import SplinePolicy


@dataclass(frozen=True)
class Outcome:
    """The result of one rollout.

    ``status`` is ``"ok"``, ``"aborted"`` (stopped by a limit or an operator) or ``"failed"``
    (a fall, a fault); a task still gives a positive ``reward`` for those (documented per task),
    so the learner never sees a crash.
    """

    reward: float
    status: str = "ok"
    reason: str | None = None
    energy: float | None = None
    metrics: Mapping[str, float] = field(default_factory=dict)
    traces: Mapping[str, np.ndarray] = field(default_factory=dict)
    executor: str = "none"


class Task(Protocol):
    """A task turns policies into rewards."""

    #: Number of splines in a policy (1: a curve; 2: a planar path x(s), y(s)).
    dims: int
    #: Whether the splines are periodic (first knot = last knot).
    cyclic: bool
    name: str

    def initial(self, n_knots: int) -> np.ndarray:
        """The task's starting policy values, shape (dims, n_knots)."""

    def evaluate(self, policies: tuple[SplinePolicy, ...]) -> Outcome:
        """Execute one rollout."""
