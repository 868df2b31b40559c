"""Walking phases: the paper's Table 1 as data, and the timeline of a whole gait.

Sequence: wait 1, initialization, wait 2, transfer (double), right single, double, then the
walk cycle (left single, double, right single, double: phases 7 to 10) ``n_cycles`` times,
then the end of the walk (ours; the paper does not list it): a left single support in which
the right foot steps beside the left one, a double support that brings the ZMP back between
the feet, and a final wait. "Right single" means the right foot supports (the left swings).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum, IntEnum

import numpy as np

from evopolctl.gait.params import GaitParams


class Phase(IntEnum):
    """Phase labels; 1..10 are the rows of Table 1, 11..13 end the walk."""

    WAIT_1 = 1
    INITIALIZATION = 2
    WAIT_2 = 3
    TRANSFER = 4
    FIRST_RIGHT_SINGLE = 5
    FIRST_DOUBLE = 6
    LEFT_SINGLE = 7
    DOUBLE_LEFT_TO_RIGHT = 8
    RIGHT_SINGLE = 9
    DOUBLE_RIGHT_TO_LEFT = 10
    STOP_LEFT_SINGLE = 11
    STOP_TRANSFER = 12
    WAIT_END = 13


class Support(Enum):
    """Which feet carry the robot during a phase."""

    BOTH = "both"
    LEFT = "left"
    RIGHT = "right"


@dataclass(frozen=True)
class PhaseKind:
    """What a phase is: its description, its support, and the GaitParams field of its duration."""

    description: str
    support: Support
    duration_field: str


PHASE_KINDS: dict[Phase, PhaseKind] = {
    Phase.WAIT_1: PhaseKind("Wait 1", Support.BOTH, "wait_1"),
    Phase.INITIALIZATION: PhaseKind("Initialization", Support.BOTH, "initialization"),
    Phase.WAIT_2: PhaseKind("Wait 2", Support.BOTH, "wait_2"),
    Phase.TRANSFER: PhaseKind("Transfer (double)", Support.BOTH, "transfer"),
    Phase.FIRST_RIGHT_SINGLE: PhaseKind("Right single", Support.RIGHT, "single_support"),
    Phase.FIRST_DOUBLE: PhaseKind("Double", Support.BOTH, "double_support"),
    Phase.LEFT_SINGLE: PhaseKind("Left single", Support.LEFT, "single_support"),
    Phase.DOUBLE_LEFT_TO_RIGHT: PhaseKind("Double", Support.BOTH, "double_support"),
    Phase.RIGHT_SINGLE: PhaseKind("Right single", Support.RIGHT, "single_support"),
    Phase.DOUBLE_RIGHT_TO_LEFT: PhaseKind("Double", Support.BOTH, "double_support"),
    Phase.STOP_LEFT_SINGLE: PhaseKind("Left single (last step, feet side by side)", Support.LEFT, "single_support"),
    Phase.STOP_TRANSFER: PhaseKind("Transfer (double, to standing)", Support.BOTH, "stop_transfer"),
    Phase.WAIT_END: PhaseKind("Wait (standing)", Support.BOTH, "wait_end"),
}

#: The paper's Table 1: (phase, start time s, duration s).
TABLE_1: tuple[tuple[Phase, float, float], ...] = (
    (Phase.WAIT_1, 0.00, 1.00),
    (Phase.INITIALIZATION, 1.00, 1.00),
    (Phase.WAIT_2, 2.00, 5.00),
    (Phase.TRANSFER, 7.00, 0.60),
    (Phase.FIRST_RIGHT_SINGLE, 7.60, 0.50),
    (Phase.FIRST_DOUBLE, 8.10, 0.15),
    (Phase.LEFT_SINGLE, 8.25, 0.50),
    (Phase.DOUBLE_LEFT_TO_RIGHT, 8.75, 0.15),
    (Phase.RIGHT_SINGLE, 8.90, 0.50),
    (Phase.DOUBLE_RIGHT_TO_LEFT, 9.40, 0.15),
)

#: One walk cycle, phases 7 to 10 (the energy metric's unit).
WALK_CYCLE: tuple[Phase, ...] = (
    Phase.LEFT_SINGLE, Phase.DOUBLE_LEFT_TO_RIGHT, Phase.RIGHT_SINGLE, Phase.DOUBLE_RIGHT_TO_LEFT,
)

_BEFORE_CYCLES = (Phase.WAIT_1, Phase.INITIALIZATION, Phase.WAIT_2, Phase.TRANSFER,
                  Phase.FIRST_RIGHT_SINGLE, Phase.FIRST_DOUBLE)
_AFTER_CYCLES = (Phase.STOP_LEFT_SINGLE, Phase.STOP_TRANSFER, Phase.WAIT_END)


@dataclass(frozen=True)
class Timeline:
    """The gait's phases in order, one row per phase occurrence (segment).

    Attributes
    ----------
    phase : array of int, shape (m,)
        :class:`Phase` value of each segment.
    start, duration : arrays, shape (m,)
        Start time and duration, s.
    cycle : array of int, shape (m,)
        Walk-cycle index (0 .. n_cycles - 1) of segments in phases 7..10, else -1.
    """

    phase: np.ndarray
    start: np.ndarray
    duration: np.ndarray
    cycle: np.ndarray

    @property
    def end(self) -> np.ndarray:
        return self.start + self.duration

    @property
    def total(self) -> float:
        """Duration of the whole gait, s."""
        return float(self.start[-1] + self.duration[-1])

    @property
    def walk_start(self) -> float:
        """Start of the first walk cycle (phase 7), s: the energy window's t1."""
        return float(self.start[np.argmax(self.cycle == 0)])

    @property
    def walk_end(self) -> float:
        """End of the last walk cycle (phase 10), s: the energy window's t2."""
        last = np.flatnonzero(self.cycle >= 0)[-1]
        return float(self.start[last] + self.duration[last])

    def segment_of(self, t: np.ndarray) -> np.ndarray:
        """Index of the segment each time falls in, shape (n,); a boundary belongs to the later
        segment (a tolerance of 1e-9 s absorbs rounding of i * dt)."""
        k = np.searchsorted(self.start, np.asarray(t, dtype=float) + 1e-9, side="right") - 1
        return np.clip(k, 0, self.start.shape[0] - 1)


def build_timeline(params: GaitParams) -> Timeline:
    """Lay out the phases of a gait with ``params.n_cycles`` walk cycles; zero-length waits are dropped."""
    phases = [*_BEFORE_CYCLES, *(WALK_CYCLE * params.n_cycles), *_AFTER_CYCLES]
    cycles = [-1] * len(_BEFORE_CYCLES) + [c for c in range(params.n_cycles) for _ in WALK_CYCLE]
    cycles += [-1] * len(_AFTER_CYCLES)
    durations = [float(getattr(params, PHASE_KINDS[p].duration_field)) for p in phases]
    keep = [i for i, d in enumerate(durations) if d > 0.0]
    duration = np.array([durations[i] for i in keep])
    start = np.concatenate([[0.0], np.cumsum(duration)[:-1]])
    return Timeline(
        phase=np.array([int(phases[i]) for i in keep]),
        start=start,
        duration=duration,
        cycle=np.array([cycles[i] for i in keep]),
    )


def support_of(phase: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Whether the left and the right foot support in each phase, two bool arrays like ``phase``."""
    lut_left = np.zeros(max(Phase) + 1, dtype=bool)
    lut_right = np.zeros_like(lut_left)
    for p, kind in PHASE_KINDS.items():
        lut_left[p] = kind.support is not Support.RIGHT
        lut_right[p] = kind.support is not Support.LEFT
    phase = np.asarray(phase)
    return lut_left[phase], lut_right[phase]
