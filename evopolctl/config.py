"""Experiment files: pydantic models of the TOML a user writes, and the JSON Schema source.

An experiment file has a ``[learner]``, a ``[schedule]`` and a ``[task]`` table (``kind``
selects the task). Unknown keys are errors that name the field, so a typo never silently
falls back to a default.
"""

from __future__ import annotations

import hashlib
import json
import tomllib
from enum import Enum
from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from evopolctl.errors import ConfigError


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class LearnerParams(_Strict):
    """PoWER settings (the paper's reference values as defaults)."""

    n_iter: int = Field(100, ge=2, description="Iterations; a run has (n_iter - 1) * batch_size + 2 rollouts: the initial policy, the explorations, and the best one re-executed without noise (n_iter + 1 for batch_size 1).")
    sigma: int = Field(3, ge=1, description="Number of best rollouts so far that are importance-sampled.")
    variance: float = Field(0.01, ge=0.0, description="Initial exploration variance per knot (normalised units).")
    decay: float = Field(0.965, gt=0.0, le=1.0, description="Variance multiplier per iteration.")
    batch_size: int = Field(1, ge=1, description="Rollouts per exploring iteration (the paper: 1). Decides what is learned; `--workers` only runs a batch side by side.")
    initial: float | None = Field(None, ge=0.0, le=1.0, description="Initial policy value at every knot; unset: the task's own start (function: 0.5, obstacles: the straight line).")

    @property
    def n_rollouts(self) -> int:
        """Rollouts in a run: the initial policy, batch_size per exploring iteration, the best."""
        return (self.n_iter - 1) * self.batch_size + 2


class ScheduleKind(str, Enum):
    FIXED = "fixed"
    LINEAR = "linear"
    DOUBLING = "doubling"
    PLATEAU = "plateau"


class ScheduleParams(_Strict):
    """How the number of knots grows while learning (see :mod:`evopolctl.learners.schedules`)."""

    kind: ScheduleKind = ScheduleKind.LINEAR
    knots_from: int = Field(4, ge=2, description="Knots at the start (for kind = fixed: ignored, knots_to is used).")
    knots_to: int = Field(30, ge=2, description="Most knots the policy may reach.")
    patience: int = Field(3, ge=1, le=64, description="plateau: iterations without enough improvement before growing.")
    tolerance: float = Field(0.01, ge=0.0, description="plateau: relative improvement of the best reward that counts.")

    @model_validator(mode="after")
    def _order(self) -> "ScheduleParams":
        if self.knots_from > self.knots_to:
            raise ValueError(f"knots_from ({self.knots_from}) must not exceed knots_to ({self.knots_to})")
        return self


class FunctionTaskParams(_Strict):
    """Experiment 1: approximate the paper's eq. (1) on [0, 1]."""

    kind: Literal["function"] = "function"
    k: float = Field(1.0, gt=0.0, description="Reward exp(-k * sum of squared errors).")
    n_samples: int = Field(101, ge=2, description="Samples t = 0 : 1/(n-1) : 1 where the error is summed.")


class Rect(_Strict):
    """Axis-aligned obstacle [x0, x1] x [y0, y1] in the unit square."""

    x0: float
    y0: float
    x1: float
    y1: float

    @model_validator(mode="after")
    def _ordered(self) -> "Rect":
        if not (self.x0 < self.x1 and self.y0 < self.y1):
            raise ValueError(f"obstacle needs x0 < x1 and y0 < y1, got {self.model_dump()}")
        return self


class ObstacleTaskParams(_Strict):
    """Experiment 2: a path from ``start`` to ``goal`` around rectangular obstacles."""

    kind: Literal["obstacles"] = "obstacles"
    k: float = Field(3.0, gt=0.0, description="Reward exp(-k * distance from the last reached point to the goal).")
    start: tuple[float, float] = (0.0, 0.0)
    goal: tuple[float, float] = (1.0, 1.0)
    goal_radius: float = Field(0.05, gt=0.0, description="A run 'reaches the goal' when its final point is this close.")
    n_samples: int = Field(400, ge=10, description="Points along the path where collisions are checked.")
    obstacles: tuple[Rect, ...] = ()


TaskParams = Annotated[FunctionTaskParams | ObstacleTaskParams, Field(discriminator="kind")]


class Experiment(_Strict):
    """One experiment file."""

    name: str | None = Field(None, description="Name of the experiment (prefix of `compare` groups).")
    seed: int = Field(0, ge=0, description="Seed of the run when `learn --seed` is not given.")
    learner: LearnerParams = LearnerParams()
    schedule: ScheduleParams = ScheduleParams()
    task: TaskParams = Field(default_factory=FunctionTaskParams)

    def config_hash(self) -> str:
        """SHA-256 of the canonical JSON of the validated experiment, the seed excluded."""
        doc = self.model_dump(mode="json", exclude={"seed", "name"})
        return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def format_validation_error(exc: ValidationError, source: str) -> str:
    """One line per problem, naming the field as a dotted path."""
    lines = []
    for e in exc.errors():
        loc = ".".join(str(p) for p in e["loc"] if not (isinstance(p, str) and p in ("function", "obstacles")))
        msg = "unknown field" if e["type"] == "extra_forbidden" else e["msg"]
        lines.append(f"{source}: {loc or '(top level)'}: {msg}")
    return "\n".join(lines)


def validate_experiment(doc: dict, source: str = "experiment") -> Experiment:
    """Validate a parsed experiment document; problems become a :class:`ConfigError`."""
    try:
        return Experiment.model_validate(doc)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc, source)) from None


def load_toml(path: str | Path) -> dict:
    """Read a TOML file; a missing file or bad syntax is a :class:`ConfigError`."""
    p = Path(path)
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None


def load_experiment(path: str | Path) -> Experiment:
    """Read and validate an experiment file."""
    return validate_experiment(load_toml(path), str(path))


def json_schema() -> dict:
    """The JSON Schema of experiment files (written to schemas/experiment.schema.json)."""
    schema = Experiment.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "evopolctl experiment"
    return schema
