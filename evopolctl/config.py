"""Experiment files: pydantic models of the TOML a user writes, and the JSON Schema source.

An experiment file has a ``[learner]``, a ``[schedule]`` and a ``[task]`` table (``kind``
selects the task). Unknown keys are errors that name the field, so a typo never silently
falls back to a default.
"""

from __future__ import annotations

import hashlib
import json
from enum import Enum
from pathlib import Path
from typing import Annotated, Union

from pydantic import Field, field_validator, model_validator

from evopolctl.errors import ConfigError, control_character
from evopolctl.kinds import TaskKind, kind_names, kind_of, kinds, on_register
# the built-in tasks' tables, where they have always been imported from
from evopolctl.kinds.function import FunctionTaskParams
from evopolctl.kinds.obstacles import ObstacleTaskParams, Rect
from evopolctl.kinds.user import GymnasiumTaskParams, HeadlineParams, PythonTaskParams, UserTaskParams
from evopolctl.kinds.walking import WalkingTaskParams
from evopolctl.tables import StrictParams, read_toml, validate

# the bounds live in evopolctl.limits (the task kinds' tables use them too); named here as well
from evopolctl.limits import (MAX_BATCH_SIZE, MAX_EPISODE_STEPS, MAX_ITEMS, MAX_ITERATIONS, MAX_KNOTS,
                              MAX_ROLLOUTS, MAX_SAMPLES, MAX_SEED, MAX_SEEDS, MAX_SWEEP_POINTS, MAX_TASK_TIMEOUT_S,
                              MIN_KNOTS)

__all__ = [
    "Experiment", "FunctionTaskParams", "GymnasiumTaskParams", "HeadlineParams", "LadderStep", "LearnerParams",
    "ObstacleTaskParams", "PythonTaskParams", "Rect", "ScheduleKind", "ScheduleParams", "TABLES", "TaskParams",
    "UserTaskParams", "WalkingTaskParams", "json_schema", "load_experiment", "validate_experiment",
    "MAX_BATCH_SIZE", "MAX_EPISODE_STEPS", "MAX_ITEMS", "MAX_ITERATIONS", "MAX_KNOTS", "MAX_ROLLOUTS", "MAX_SAMPLES",
    "MAX_SEED", "MAX_SEEDS", "MAX_SWEEP_POINTS", "MAX_TASK_TIMEOUT_S", "MIN_KNOTS",
]

#: The tables an experiment file must have (an empty file would silently run the defaults).
TABLES = ("learner", "schedule", "task")


class LearnerParams(StrictParams):
    """PoWER settings (the paper's reference values as defaults)."""

    n_iter: int = Field(100, ge=2, le=MAX_ITERATIONS, description="Iterations; a run has (n_iter - 1) * batch_size + 2 rollouts: the initial policy, the explorations, and the best one re-executed without noise (n_iter + 1 for batch_size 1); at most " f"{MAX_ROLLOUTS:,} rollouts in all.")
    sigma: int = Field(3, ge=1, le=MAX_ITEMS, description="Number of best rollouts so far that are importance-sampled.")
    variance: float = Field(0.01, ge=0.0, description="Initial exploration variance per knot (normalised units).")
    decay: float = Field(0.965, gt=0.0, le=1.0, description="Variance multiplier per iteration.")
    cma_sigma0: float | None = Field(None, gt=0.0, description="Initial step size of the CMA-ES baseline (`compare --variants cma`); unset: sqrt(variance), PoWER's exploration per knot.")
    batch_size: int = Field(1, ge=1, le=MAX_BATCH_SIZE, description="Rollouts per exploring iteration (the paper: 1). Decides what is learned; `--workers` only runs a batch side by side.")
    initial: float | None = Field(None, ge=0.0, le=1.0, description="Initial policy value at every knot; unset: the task's own start (function: 0.5, obstacles: the straight line).")

    @property
    def n_rollouts(self) -> int:
        """Rollouts in a run: the initial policy, batch_size per exploring iteration, the best."""
        return (self.n_iter - 1) * self.batch_size + 2

    @model_validator(mode="after")
    def _bounded(self) -> "LearnerParams":
        if self.n_rollouts > MAX_ROLLOUTS:
            raise ValueError(f"n_iter ({self.n_iter}) and batch_size ({self.batch_size}) give {self.n_rollouts} "
                             f"rollouts, more than the {MAX_ROLLOUTS} a run may have")
        return self


class ScheduleKind(str, Enum):
    FIXED = "fixed"
    LINEAR = "linear"
    DOUBLING = "doubling"
    PLATEAU = "plateau"
    LADDER = "ladder"


class LadderStep(StrictParams):
    """ladder: grow to ``knots`` once the best reward reaches ``reward``, or at the latest
    before iteration ``by_iteration``."""

    knots: int = Field(ge=2, le=MAX_KNOTS)
    reward: float = Field(gt=0.0)
    by_iteration: int = Field(ge=1, le=MAX_ITERATIONS)


class ScheduleParams(StrictParams):
    """How the number of knots grows while learning (see :mod:`evopolctl.learners.schedules`)."""

    kind: ScheduleKind = Field(ScheduleKind.LINEAR, strict=False)
    knots_from: int = Field(4, ge=2, le=MAX_KNOTS, description="Knots at the start (for kind = fixed: ignored, knots_to is used).")
    knots_to: int = Field(30, ge=2, le=MAX_KNOTS, description="Most knots the policy may reach.")
    patience: int = Field(3, ge=1, le=64, description="plateau: iterations without enough improvement before growing.")
    tolerance: float = Field(0.01, ge=0.0, description="plateau: relative improvement of the best reward that counts.")
    ladder: tuple[LadderStep, ...] = Field((), strict=False, max_length=MAX_ITEMS, description="ladder: the steps, in increasing knots.")

    @model_validator(mode="after")
    def _order(self) -> "ScheduleParams":
        if self.knots_from > self.knots_to:
            raise ValueError(f"knots_from ({self.knots_from}) must not exceed knots_to ({self.knots_to})")
        knots = [self.knots_from, *(step.knots for step in self.ladder)]
        if any(a >= b for a, b in zip(knots, knots[1:])) or knots[-1] > self.knots_to:
            raise ValueError(f"ladder knots must rise from knots_from to at most knots_to, got {knots}")
        if self.kind is ScheduleKind.LADDER and not self.ladder:
            raise ValueError("kind = \"ladder\" needs at least one [[schedule.ladder]] step")
        return self


def _task_union() -> object:
    """The ``[task]`` table: one of the registered kinds' tables, chosen by its ``kind``."""
    return Annotated[Union[tuple(k.params for k in kinds())], Field(discriminator="kind")]


TaskParams = _task_union()


class Experiment(StrictParams):
    """One experiment file."""

    name: str | None = Field(None, max_length=100, description="Name of the experiment (prefix of `compare` groups), printable text.")
    seed: int = Field(0, ge=0, le=MAX_SEED, description="Seed of the run when `learn --seed` is not given.")
    learner: LearnerParams = LearnerParams()
    schedule: ScheduleParams = ScheduleParams()
    task: TaskParams = Field(default_factory=FunctionTaskParams)  # type: ignore[valid-type]

    @field_validator("name")
    @classmethod
    def _printable(cls, name: str | None) -> str | None:
        bad = None if name is None else control_character(name)
        if bad is not None:
            raise ValueError(f"has the control character {bad!r}; names are printed text")
        return name

    @model_validator(mode="after")
    def _enough_knots(self) -> "Experiment":
        # a python task's policy is cyclic or not as its code says: checked as open here, and
        # again once its task is built (evopolctl.loop.check_knots, before its run exists)
        message = self.knots_problem(bool(kind_of(self.task.kind).cyclic))
        if message is not None:
            raise ValueError(message)
        return self

    def knots_problem(self, cyclic: bool) -> str | None:
        """Why the schedule starts with too few knots for a policy that is ``cyclic`` or not
        (:data:`MIN_KNOTS`), naming the field; None when it does not."""
        fixed = self.schedule.kind is ScheduleKind.FIXED
        field, start = ("knots_to", self.schedule.knots_to) if fixed else ("knots_from", self.schedule.knots_from)
        least = MIN_KNOTS[cyclic]  # the task kinds' min_knots
        if start >= least:
            return None
        return (f"schedule.{field} = {start}: the {self.task.kind} task's policy is {'cyclic' if cyclic else 'open'} "
                f"and needs at least {least} knots")

    def config_hash(self) -> str:
        """SHA-256 of the canonical JSON of the validated experiment, the seed, the name and the
        python task's headline excluded."""
        # how results are shown (task.headline) is not what was learned
        doc = self.model_dump(mode="json", exclude={"seed": True, "name": True, "task": {"headline": True}})
        return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def _add_kind(kind: TaskKind) -> None:
    # a kind registered after this module was read: experiments may name it from now on
    Experiment.model_fields["task"].annotation = _task_union().__origin__
    Experiment.model_rebuild(force=True)


on_register(_add_kind)


def validate_experiment(doc: dict, source: str = "experiment") -> Experiment:
    """Validate a parsed experiment document; problems become a :class:`ConfigError`.

    An empty ``[task]`` table takes its defaults, as every table does: the default task
    (experiment 1); a task table without ``kind`` is refused naming the kinds there are.
    """
    task = doc.get("task")
    if isinstance(task, dict) and "kind" not in task:
        if task:
            raise ConfigError(f"{source}: task.kind: missing; give one of {', '.join(kind_names())}")
        doc = {**doc, "task": {"kind": FunctionTaskParams().kind}}
    return validate(Experiment, doc, source, drop=kind_names())


def load_experiment(path: str | Path) -> Experiment:
    """Read and validate an experiment file, which must have every table of :data:`TABLES`."""
    doc = read_toml(path)
    experiment = validate_experiment(doc, str(path))
    # After the fields: their errors say more. An empty file would silently run the defaults.
    missing = [t for t in TABLES if t not in doc]
    if missing:
        raise ConfigError(f"{path}: missing table{'s' * (len(missing) > 1)} {', '.join(missing)}: an experiment "
                          f"file needs the tables {', '.join(TABLES)} (an empty table takes the defaults)")
    return experiment


def json_schema() -> dict:
    """The JSON Schema of experiment files (written to schemas/experiment.schema.json)."""
    schema = Experiment.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "evopolctl experiment"
    return schema
