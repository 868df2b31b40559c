"""Parameters of the MuJoCo executor: the ``[sim]`` table of an experiment file."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from evopolctl.energy import EnergyVariant
from evopolctl.errors import ConfigError


class SimParams(BaseModel):
    """Settings of one MuJoCo rollout.

    Gains are joint-space (link side) and apply to every drive's motor-side servo; the model
    turns them into the dcmotor's rotor-space gains (divided by N^2).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    timestep: float = Field(0.001, ge=0.0005, le=0.001, description="Integration step, s.")
    kp: float = Field(300.0, gt=0, description="Motor-side position gain, Nm/rad (joint space).")
    kd: float = Field(10.0, ge=0, description="Motor-side velocity gain, Nm s/rad (joint space).")
    spring_damping: float = Field(0.0, ge=0, description="Viscous damping of each SEA spring, Nm s/rad.")
    spring_feedforward: bool = Field(True, description="Motor reference = link reference + tau / k on SEA joints.")
    torque_feedforward: bool = Field(True, description="Feed the inverse-dynamics joint torque to the drives.")
    fall_height_drop: float = Field(
        0.08, gt=0, description="Fall when the waist is this far below its planned height, m."
    )
    fall_tilt_deg: float = Field(25.0, gt=0, lt=90, description="Fall when the waist tilts beyond this, deg.")
    check_interval: float = Field(
        1.0, gt=0, description="Simulated seconds between fall checks (a fall ends the rollout early), s."
    )
    energy_variant: EnergyVariant = Field(
        EnergyVariant.NO_REGENERATION, description="Energy total the reward uses."
    )


def sim_params_from_mapping(doc: dict[str, Any], where: str = "sim") -> SimParams:
    """Validate a ``[sim]`` table; a ValidationError becomes a ConfigError naming each bad field."""
    try:
        return SimParams.model_validate(doc)
    except ValidationError as exc:
        fields = "; ".join(f"{'.'.join(str(p) for p in (where, *e['loc']))}: {e['msg']}" for e in exc.errors())
        raise ConfigError(f"invalid sim parameters: {fields}") from exc


def load_sim_params(path: str | Path) -> SimParams:
    """The ``[sim]`` table of a TOML file (defaults where the file has none).

    Raises
    ------
    ConfigError
        The file cannot be read or parsed, ``sim`` is not a table, or a field does not validate.
    """
    p = Path(path)
    try:
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read: {exc.strerror or exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from exc
    table = doc.get("sim", {})
    if not isinstance(table, dict):
        raise ConfigError(f"{p.name}: sim: must be a table")
    return sim_params_from_mapping(table, f"{p.name}: sim")
