"""Gait parameters: one self-contained pydantic model, also the ``[gait]`` table of experiment files.

Defaults reproduce the paper's Table 1 timing; the geometric numbers are ours and docs/gait.md
says why each was chosen. Lengths in metres, times in seconds, angles in radians.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, Field, model_validator

from evopolctl.coman import GEOMETRY
from evopolctl.tables import PARAMS_CONFIG, find_table, read_toml, validate

#: Longest duration of one phase, s (Table 1's longest is 5 s).
MAX_PHASE_S = 120.0
#: Bytes a rollout holds per sample of its pattern or simulation: the plan, the inverse
#: dynamics, MuJoCo's states and sensors and the traces. Measured: a walking rollout's peak
#: memory grows by 87 MiB when wait_2 grows by 30 s at 1 kHz (3 kB per sample), rounded up.
BYTES_PER_SAMPLE = 4096
#: Most memory one rollout may take, bytes: a gait longer than fits is refused before anything
#: is allocated (at 1 kHz, 2 GiB is 524 s of walking).
MAX_ROLLOUT_BYTES = 2 * 2**30


class GaitParams(BaseModel):
    """Everything the walking pattern generator needs besides the CoM-height policy."""

    model_config = PARAMS_CONFIG

    # Table 1 durations. The walking phases 5..10 share two durations (single, double support)
    # so that one walk cycle is the same wherever it starts; the end of the walk is ours.
    wait_1: float = Field(1.0, ge=0.0, le=MAX_PHASE_S, description="Table 1 phase 1: standing still, s.")
    initialization: float = Field(1.0, ge=0.0, le=MAX_PHASE_S, description="Phase 2: CoM from initial_height to nominal_height, s.")
    wait_2: float = Field(5.0, ge=0.0, le=MAX_PHASE_S, description="Phase 3: standing at the nominal height, s.")
    transfer: float = Field(0.6, gt=0.0, le=MAX_PHASE_S, description="Phase 4: ZMP from between the feet to the right foot, s.")
    single_support: float = Field(0.5, gt=0.0, le=MAX_PHASE_S, description="Phases 5, 7, 9 (and the stopping step), s.")
    double_support: float = Field(0.15, gt=0.0, le=MAX_PHASE_S, description="Phases 6, 8, 10, s.")
    stop_transfer: float = Field(0.6, gt=0.0, le=MAX_PHASE_S, description="Final double support: ZMP back between the feet, s.")
    wait_end: float = Field(1.0, ge=0.0, le=MAX_PHASE_S, description="Final wait, standing, s.")
    n_cycles: int = Field(4, ge=1, le=100, description="Walk cycles (phases 7..10 repeated), all measured.")

    # Footsteps.
    step_length: float = Field(0.045, ge=0.0, le=0.15, description="Forward distance between successive footholds of the two feet, m.")
    step_width: float = Field(round(2 * GEOMETRY.hip_y, 4), ge=GEOMETRY.foot_width + 0.01, le=0.30,
                              description="Lateral distance between the ankle centres, m.")
    swing_clearance: float = Field(0.025, gt=0.0, le=0.10, description="Peak height of the swing sole above the ground, m.")
    touchdown_speed: float = Field(0.0, ge=0.0, le=0.5, description="Downward speed of the swing sole when it lands, m/s: 0 lands it at rest, more gives a heel-strike-like impact (docs/gait.md).")
    zmp_offset_x: float = Field(0.0, ge=-0.05, le=0.10, description="ZMP reference ahead of the stance ankle, m.")
    zmp_offset_y: float = Field(0.0, ge=0.0, le=0.04, description="ZMP reference inward of the stance ankle, m.")

    # Vertical CoM (heights of the CoM above the ground).
    height_min: float = Field(0.27, gt=0.0, description="CoM height for policy value 0, m.")
    height_max: float = Field(0.325, gt=0.0, description="CoM height for policy value 1, m (the model reaches 0.326 m standing with knee_min 0.1 rad).")
    nominal_height: float = Field(0.305, gt=0.0, description="Standing height and constant-policy baseline, m.")
    initial_height: float | None = Field(None, gt=0.0, description="CoM height during wait 1 [default: height_max], m.")

    # Sampling and inverse kinematics.
    dt: float = Field(0.001, ge=1e-4, le=0.01, description="Sample step of the pattern (and of the IK), s; with the MuJoCo executor a whole multiple of sim.timestep. "
                    f"The walk, sampled at the finer of the two, may take at most {MAX_ROLLOUT_BYTES / 2**30:g} GiB at {BYTES_PER_SAMPLE} bytes a sample.")
    knee_min: float = Field(0.1, ge=0.0, le=1.0, description="Least knee flexion the IK accepts (never straight), rad.")

    @model_validator(mode="after")
    def _heights_ordered(self) -> "GaitParams":
        if not self.height_min < self.height_max:
            raise ValueError(f"height_min ({self.height_min}) must be below height_max ({self.height_max})")
        if not self.height_min <= self.nominal_height <= self.height_max:
            raise ValueError(f"nominal_height ({self.nominal_height}) must lie in [height_min, height_max]")
        check_rollout_memory(self, self.dt, "dt")
        return self

    @property
    def duration(self) -> float:
        """The whole walk, s: the phases before the walk cycles, the cycles, the stop."""
        before = self.wait_1 + self.initialization + self.wait_2 + self.transfer
        first_step = self.single_support + self.double_support
        stop = self.single_support + self.stop_transfer + self.wait_end
        return before + first_step + self.n_cycles * self.cycle_duration + stop

    @property
    def cycle_duration(self) -> float:
        """One walk cycle: left single + double + right single + double, s (1.30 s in Table 1)."""
        return 2.0 * (self.single_support + self.double_support)

    @property
    def stride(self) -> float:
        """Distance the robot advances per walk cycle (two steps), m."""
        return 2.0 * self.step_length

    @property
    def walking_speed(self) -> float:
        """Mean forward speed over the walk cycles, m/s (the same for every CoM policy)."""
        return self.stride / self.cycle_duration

    @property
    def start_height(self) -> float:
        """CoM height during wait 1, m."""
        return self.height_max if self.initial_height is None else self.initial_height

    @property
    def nominal_value(self) -> float:
        """Policy value in [0, 1] that maps to ``nominal_height`` (the learner's initial policy)."""
        return (self.nominal_height - self.height_min) / (self.height_max - self.height_min)

    def height_from_value(self, value: float | np.ndarray) -> float | np.ndarray:
        """Map policy values in [0, 1] to CoM heights, m (linear; works on arrays)."""
        return self.height_min + (self.height_max - self.height_min) * value


def check_rollout_memory(params: GaitParams, step: float, step_field: str) -> None:
    """Refuse a gait whose rollout, sampled every ``step`` s, would take more than
    :data:`MAX_ROLLOUT_BYTES` (estimated at :data:`BYTES_PER_SAMPLE` per sample).

    Raises
    ------
    ValueError
        Naming the durations, ``step_field`` and the estimate (pydantic turns it into the
        validation error of the model being checked).
    """
    samples = params.duration / step
    if samples * BYTES_PER_SAMPLE > MAX_ROLLOUT_BYTES:
        raise ValueError(
            f"the walk lasts {params.duration:g} s (wait_1 + initialization + wait_2 + transfer + "
            f"n_cycles walk cycles + the stop): {samples:.3g} samples of {step_field} = {step:g} s "
            f"would need about {samples * BYTES_PER_SAMPLE / 2**30:.3g} GiB, more than the "
            f"{MAX_ROLLOUT_BYTES / 2**30:g} GiB a rollout may take; shorten the phases or lengthen {step_field}")


def gait_params_from_mapping(doc: dict[str, Any], prefix: str = "", where: str = "gait") -> GaitParams:
    """Validate a gait table; problems become a ConfigError naming each field (after ``prefix``)."""
    return validate(GaitParams, doc, where, prefix)


def load_gait_params(path: str | Path) -> GaitParams:
    """Gait parameters from a TOML file: its ``[gait]`` table, an experiment's ``[task.gait]``,
    or a bare table.

    Raises
    ------
    ConfigError
        The file cannot be read or parsed, or a field does not validate (the message names it).
    """
    doc = read_toml(path)
    table, prefix = find_table(doc, "gait", str(path)) or (doc, "")
    return gait_params_from_mapping(table, prefix, str(path))
