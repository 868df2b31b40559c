"""Parameters of the MuJoCo executor: the ``[sim]`` table of an experiment file."""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, Field, model_validator

from evopolctl.energy import EnergyVariant
from evopolctl.errors import ConfigError
from evopolctl.gait.body import MassModel, mass_model
from evopolctl.gait.params import GaitParams, check_rollout_memory
from evopolctl.tables import PARAMS_CONFIG, find_table, read_toml, validate


class Controller(str, Enum):
    """Which controller drives the model (``[task.sim] controller``)."""

    IDEAL = "ideal"  # the plant's exact inverse dynamics and spring deflections, open loop
    COMAN = "coman"  # what a real COMAN can run: evopolctl.sim.controller


#: Largest spring_stiffness * timestep^2, N m s^2/rad: an undamped SEA spring on the foot (about
#: 3e-3 kg m^2 about the ankle) stays stable below it. Measured on the walking gait: 2000 Nm/rad
#: walks at 1 ms, 3000 and 5000 diverge at some heights; 5000 walks at 0.5 ms.
MAX_SPRING_STIFFNESS_STEP2 = 2000.0 * 0.001**2


class SimParams(BaseModel):
    """Settings of one MuJoCo rollout.

    Gains are joint-space (link side) and apply to every drive's motor-side servo; the model
    turns them into the dcmotor's rotor-space gains (divided by N^2).
    """

    model_config = PARAMS_CONFIG

    timestep: float = Field(0.001, ge=0.0005, le=0.001, description="Integration step, s.")
    kp: float = Field(300.0, gt=0, description="Motor-side position gain, Nm/rad (joint space).")
    kd: float = Field(10.0, ge=0, description="Motor-side velocity gain, Nm s/rad (joint space).")
    spring_stiffness: float = Field(156.0, gt=0, le=8000.0, description="Stiffness of each SEA spring (knee and ankle pitch), Nm/rad (COMAN: 156). A large value is practically rigid: 2000 Nm/rad deflects 0.4 deg in walking. At most 2000 at a 1 ms step, 8000 at 0.5 ms: a stiffer undamped spring on the foot is unstable at that step.")
    spring_damping: float = Field(0.0, ge=0, description="Viscous damping of each SEA spring, Nm s/rad.")
    joint_friction: bool = Field(True, description="Coulomb friction on every joint, link side (the measured mid values: hip pitch 2.2, knee 2.4, ankle pitch 2.0, other joints 2.0 to 2.2 Nm); false: none.")
    joint_friction_load: float = Field(0.0, ge=0.0, le=1.0, description="Coulomb friction grows by this share of the torque each drive transmits (F = F0 + mu |tau|, a harmonic drive's load-dependent friction; COMAN's is not published), updated every 1 / controller_rate s; 0: load-independent. Under either controller (in MuJoCo's control callback, evopolctl/sim/controller.py ClosedLoop).")
    joint_damping: float = Field(0.0, ge=0, le=100.0, description="Viscous friction on every joint, link side, Nm s/rad (not measured on COMAN: 0 by default).")
    payload_mass: float = Field(0.0, ge=0, le=20.0, description="A load fixed on the waist, kg, shaped as the URDF's torso (the full COMAN's upper body weighs 7.66 kg); the gait plans the CoM with it. 0: none.")
    payload_height: float = Field(0.2, ge=0, le=0.6, description="Height of the payload's CoM above the waist origin (the hip pitch axes), m.")
    controller: Controller = Field(Controller.IDEAL, strict=False, description="ideal: the plant's exact inverse dynamics and spring deflections fed open loop (the springs cannot act); coman: what a real COMAN can run, a joint servo on the link reference, torque feed-forward from a nominal model, and a balance stabilizer on the IMU, encoders and foot sensors (docs/coman-model.md).")
    friction_compensation: bool = Field(True, description="The controller adds the modelled Coulomb friction (the joint_friction values) to each drive's torque feed-forward, in the direction of the motor speed (smoothed over 0.02 rad/s): the planned speed under controller = ideal, the measured speed under coman.")
    spring_feedforward: bool = Field(True, description="controller = ideal only: motor reference = link reference + tau / k on SEA joints (under coman, spring_compensation decides).")
    torque_feedforward: bool = Field(True, description="Feed the inverse-dynamics joint torque to the drives (under coman: of the nominal model).")
    controller_rate: float = Field(200.0, ge=50.0, le=1000.0, description="controller = coman: rate of the balance stabilizer and of the torque feed-forward, Hz (the joint servos run every step); also the rate at which joint_friction_load updates the friction.")
    controller_model_error: float = Field(0.05, ge=-0.5, le=0.5, description="controller = coman: the nominal model's bodies weigh 1 + this times the plant's (masses and inertias; the CoMs stay), so the torque feed-forward is off by this fraction.")
    spring_compensation: Literal["off", "measured"] = Field("off", description="controller = coman: off, the SEA motor reference is the link reference and the springs deflect under load; measured, the measured deflection (torque sensor / k), low-passed at spring_compensation_hz, is subtracted (stable only while kp is below about the spring's stiffness).")
    spring_compensation_hz: float = Field(5.0, gt=0.0, le=100.0, description="controller = coman, spring_compensation = measured: cut-off of the first-order low-pass on the measured deflection, Hz.")
    spring_compensation_gain: float = Field(1.0, ge=0.0, le=1.0, description="controller = coman, spring_compensation = measured: share of the measured deflection subtracted (1: all of it).")
    dcm_gain: float = Field(400.0, ge=0.0, le=20000.0, description="controller = coman: virtual horizontal force on the CoM per metre of divergent-component (DCM) error, N/m.")
    com_damping: float = Field(40.0, ge=0.0, le=5000.0, description="controller = coman: virtual horizontal force on the CoM per m/s of CoM rate error, N s/m.")
    attitude_gain: float = Field(60.0, ge=0.0, le=2000.0, description="controller = coman: virtual moment on the waist per rad of trunk roll or pitch, Nm/rad.")
    attitude_damping: float = Field(6.0, ge=0.0, le=200.0, description="controller = coman: virtual moment on the waist per rad/s of trunk roll or pitch rate, Nm s/rad.")
    fall_height_drop: float = Field(
        0.08, gt=0, description="Fall when the waist is this far below its planned height, m."
    )
    fall_tilt_deg: float = Field(25.0, gt=0, lt=90, description="Fall when the waist tilts beyond this, deg.")
    check_interval: float = Field(
        1.0, gt=0, le=60.0, description="Simulated seconds between fall checks (a fall ends the rollout early), s."
    )
    energy_variant: EnergyVariant = Field(
        EnergyVariant.NO_REGENERATION, strict=False, description="Energy total the reward uses."
    )


    @model_validator(mode="after")
    def _spring_stable(self) -> "SimParams":
        if self.spring_stiffness * self.timestep**2 > MAX_SPRING_STIFFNESS_STEP2 * (1 + 1e-9):
            step = (MAX_SPRING_STIFFNESS_STEP2 / self.spring_stiffness) ** 0.5
            raise ValueError(f"spring_stiffness {self.spring_stiffness:g} Nm/rad is unstable at timestep "
                             f"{self.timestep * 1e3:g} ms: it needs timestep <= {step * 1e3:.3g} ms (2000 Nm/rad "
                             "at 1 ms, 8000 at 0.5 ms; docs/coman-model.md)")
        return self

    def body(self) -> MassModel:
        """The mass distribution these settings give the robot (what the gait plans the CoM of)."""
        return mass_model(self.payload_mass, self.payload_height)


def steps_per_sample(dt: float, timestep: float) -> int:
    """Simulation steps per pattern sample: ``dt / timestep``, which must be a whole number.

    Raises
    ------
    ValueError
        ``dt`` is not a whole multiple of ``timestep`` (both in s).
    """
    ratio = round(dt / timestep)
    if ratio < 1 or abs(ratio * timestep - dt) > 1e-9:
        raise ValueError(f"gait.dt ({dt:g} s) must be a whole multiple of sim.timestep ({timestep:g} s)")
    return ratio


def check_sampling(gait: GaitParams, sim: SimParams) -> None:
    """Refuse a gait the MuJoCo executor cannot run: ``gait.dt`` not a whole multiple of
    ``sim.timestep``, or a walk whose simulation would take too much memory.

    Raises
    ------
    ValueError
        Naming the fields.
    """
    steps_per_sample(gait.dt, sim.timestep)
    check_rollout_memory(gait, sim.timestep, "sim.timestep")


def checked_sampling(gait: GaitParams, sim: SimParams, where: str) -> None:
    """:func:`check_sampling` for parameters read from ``where``: a :class:`ConfigError`."""
    try:
        check_sampling(gait, sim)
    except ValueError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def load_sim_params(path: str | Path) -> SimParams:
    """The ``[sim]`` table of a TOML file, or of an experiment's ``[task.sim]`` (defaults where
    the file has none).

    Raises
    ------
    ConfigError
        The file cannot be read or parsed, ``sim`` is not a table, or a field does not validate.
    """
    found = find_table(read_toml(path), "sim", str(path))
    table, prefix = found or ({}, "sim.")
    return validate(SimParams, table, str(path), prefix)
