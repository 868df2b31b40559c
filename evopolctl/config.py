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
from typing import Annotated, Any, Literal

from pydantic import BaseModel, Field, field_validator, model_validator

from evopolctl.errors import ConfigError, control_character
from evopolctl.tables import PARAMS_CONFIG, read_toml, validate
from evopolctl.gait.params import GaitParams
from evopolctl.sim.params import SimParams, check_sampling

#: Upper bounds of the counts (docs/cli.md lists them): beyond these a run would take days or
#: exhaust memory, so they are refused before a run is created.
MAX_ITERATIONS = 100_000
MAX_BATCH_SIZE = 1_000
MAX_ROLLOUTS = 1_000_000
MAX_KNOTS = 1_000
MAX_SAMPLES = 100_000
MAX_ITEMS = 1_000
#: Steps of a gymnasium episode (its open-loop actions are planned for every step at once).
MAX_EPISODE_STEPS = 100_000
#: Seconds the code of a python or gymnasium task may take for one rollout (task.timeout).
MAX_TASK_TIMEOUT_S = 86_400.0
#: The largest seed the store keeps (a signed 64-bit integer).
MAX_SEED = 2**63 - 1
#: Most seeds per variant, and constant values of the sweep, that one `compare` runs.
MAX_SEEDS = 1_000
MAX_SWEEP_POINTS = 1_000
#: The fewest knots of a policy, open (False) and cyclic (True): a cyclic spline's first knot
#: is its last, so two would leave one free value (evopolctl.policy.SplinePolicy refuses fewer).
MIN_KNOTS = {False: 2, True: 3}
#: The tables an experiment file must have (an empty file would silently run the defaults).
TABLES = ("learner", "schedule", "task")


class _Strict(BaseModel):
    model_config = PARAMS_CONFIG


class LearnerParams(_Strict):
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


class LadderStep(_Strict):
    """ladder: grow to ``knots`` once the best reward reaches ``reward``, or at the latest
    before iteration ``by_iteration``."""

    knots: int = Field(ge=2, le=MAX_KNOTS)
    reward: float = Field(gt=0.0)
    by_iteration: int = Field(ge=1, le=MAX_ITERATIONS)


class ScheduleParams(_Strict):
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


class FunctionTaskParams(_Strict):
    """Experiment 1: approximate the paper's eq. (1) on [0, 1]."""

    kind: Literal["function"] = "function"
    k: float = Field(1.0, gt=0.0, description="Reward exp(-k * sum of squared errors).")
    n_samples: int = Field(101, ge=2, le=MAX_SAMPLES, description="Samples t = 0 : 1/(n-1) : 1 where the error is summed.")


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
    start: tuple[float, float] = Field((0.0, 0.0), strict=False, description="Where the path starts (x, y).")
    goal: tuple[float, float] = Field((1.0, 1.0), strict=False, description="Where the path should end (x, y).")
    goal_radius: float = Field(0.05, gt=0.0, description="A run 'reaches the goal' when its final point is this close.")
    n_samples: int = Field(400, ge=10, le=MAX_SAMPLES, description="Points along the path where collisions are checked.")
    obstacles: tuple[Rect, ...] = Field((), strict=False, max_length=MAX_ITEMS)


class WalkingTaskParams(_Strict):
    """The COMAN walking task: a cyclic CoM-height policy, reward exp(-k E / normalisation).

    E is the electric energy per walk cycle of the 6 sagittal drives (the paper's eqs. 3-4,
    the ``sim.energy_variant`` total), over the gait's measured cycles. A rollout that cannot be
    planned, falls, reaches the spring deflection limit or lets the measured ZMP leave the
    support polygon gets ``failure_reward`` (below any walking gait's reward) and is stored with
    its status and reason.
    """

    kind: Literal["walking"] = "walking"
    executor: Literal["mujoco", "robot"] = Field("mujoco", description="Who executes the rollouts: the MuJoCo model or the real COMAN (the hardware adapter).")
    k: float = Field(10.0, gt=0.0, description="Reward exp(-k * E / normalisation).")
    normalisation: float = Field(21.21, gt=0.0, description="Energy that E is divided by in the reward, J per cycle (the nominal gait's energy, so E / normalisation = 1 at the baseline).")
    failure_reward: float = Field(1e-30, gt=0.0, lt=1e-6, description="Reward of a failed rollout (positive: PoWER needs it; far below any walking gait's).")
    deflection_limit_deg: float = Field(11.25, gt=0.0, description="A rollout whose spring deflection reaches this has failed, deg (COMAN's mechanical limit).")
    zmp_inside_min: float = Field(0.98, ge=0.0, le=1.0, description="A rollout whose measured ZMP is inside the support polygon for less than this share of the supported samples has failed.")
    zmp_polygon: Literal["planned", "measured"] = Field("planned", description="The support polygon of the ZMP rule: of the planned footholds, or of the feet where leg odometry (encoders and IMU) puts them (a compliant robot's feet land off their plan: docs/coman-model.md).")
    trace_step: float = Field(0.01, gt=0.0, le=0.1, description="Sample step of the traces stored per rollout, s (a whole multiple of gait.dt).")
    gait: GaitParams = Field(default_factory=GaitParams, description="The walking pattern (`[task.gait]`).")
    sim: SimParams = Field(default_factory=SimParams, description="The MuJoCo executor (`[task.sim]`).")

    @model_validator(mode="before")
    @classmethod
    def _confirm_is_the_command_lines(cls, data: object) -> object:
        # Files used to switch the robot's prompt off; now only `--yes` on the command line can.
        if isinstance(data, dict) and "confirm" in data:
            raise ValueError("task.confirm is no longer a setting: on the robot the operator confirms every "
                             "rollout unless the command line says --yes")
        return data

    @model_validator(mode="after")
    def _sampling(self) -> "WalkingTaskParams":
        # Checked here, not when the first rollout runs: that would leave a failed run behind.
        if self.executor == "mujoco":
            check_sampling(self.gait, self.sim)
        return self


class UserTaskParams(_Strict):
    """What every task of code this project does not own (python, gymnasium) has: how the
    failures of that code are handled (:class:`evopolctl.tasks.user.UserTask`)."""

    max_failures: int = Field(10, ge=1, description="The run stops (status failed, exit 2) once this many rollouts' evaluate raised or returned something that is not an outcome; each such rollout is stored failed with the exception.")
    failure_reward: float = Field(1e-30, gt=0.0, description="Reward told to the learner for a rollout whose evaluate raised (positive: PoWER needs it), and for a failed outcome without a reward.")
    timeout: float = Field(600.0, gt=0.0, le=MAX_TASK_TIMEOUT_S, description="Seconds the task's code may take for one rollout's evaluate (and for its import, its entry and initial): past it the rollout fails (counted by max_failures), or the task cannot be built (exit 2).")


class HeadlineParams(_Strict):
    """The figure a python task's results lead with (``[task.headline]``): one of its metrics."""

    metric: str = Field(min_length=1, max_length=100, description="The metric (a key of each outcome's metrics) that `runs list`, `runs show`, progress, summaries and reports lead with, reward beside it.")
    unit: str = Field("", max_length=40, description="Its unit, printed after the value (e.g. `m`).")
    lower_is_better: bool = Field(True, description="Whether a lower value is better (a saving against the initial policy is shown then).")


class PythonTaskParams(UserTaskParams):
    """A task from Python: ``entry`` builds it from ``[task.params]`` (docs/tasks.md)."""

    kind: Literal["python"] = "python"
    headline: HeadlineParams | None = Field(None, description="The metric results lead with (`[task.headline]`); unset: the reward. Not part of the run's identity: changing it never stops a resume.")
    entry: str | None = Field(None, description="`module:callable` (a dotted attribute after the colon), or the name of an entry point in the group `evopolctl.tasks`; the callable gets [task.params] as keywords and returns a Task. Unset only for a task object handed to the library API.")
    params: dict[str, Any] = Field(default_factory=dict, description="Keyword arguments of the entry's callable (`[task.params]`).")


class GymnasiumTaskParams(UserTaskParams):
    """An open-loop policy for a Gymnasium environment: one spline per action dimension over
    the episode's time, reward exp((return - return_target) / return_scale)."""

    kind: Literal["gymnasium"] = "gymnasium"
    env: str = Field(description="A registered environment id, e.g. `InvertedPendulum-v5`.")
    env_kwargs: dict[str, Any] = Field(default_factory=dict, description="Keyword arguments of `gymnasium.make`.")
    steps: int | None = Field(None, ge=2, le=MAX_EPISODE_STEPS, description="Episode length, steps: the policy's time [0, 1] spans it; unset: the environment's max_episode_steps.")
    return_target: float | None = Field(None, description="Return at which the reward is 1; unset: the environment's reward_threshold.")
    return_scale: float | None = Field(None, gt=0.0, description="Return difference that changes the reward by a factor e; unset: |return_target| / 10 (1 when that is 0).")

    @field_validator("env_kwargs")
    @classmethod
    def _no_window(cls, kwargs: dict[str, Any]) -> dict[str, Any]:
        # "human" rendering opens a window (GLFW), which aborts the process where there is no
        # display and would stall every rollout where there is one.
        mode = kwargs.get("render_mode")
        if mode is not None and "human" in str(mode):
            raise ValueError(f"render_mode = {mode!r} opens a window; leave it out, or use \"rgb_array\"")
        return kwargs


TaskParams = Annotated[FunctionTaskParams | ObstacleTaskParams | WalkingTaskParams | PythonTaskParams
                       | GymnasiumTaskParams, Field(discriminator="kind")]


TASK_KINDS = ("function", "obstacles", "walking", "python", "gymnasium")


class Experiment(_Strict):
    """One experiment file."""

    name: str | None = Field(None, max_length=100, description="Name of the experiment (prefix of `compare` groups), printable text.")
    seed: int = Field(0, ge=0, le=MAX_SEED, description="Seed of the run when `learn --seed` is not given.")
    learner: LearnerParams = LearnerParams()
    schedule: ScheduleParams = ScheduleParams()
    task: TaskParams = Field(default_factory=FunctionTaskParams)

    @field_validator("name")
    @classmethod
    def _printable(cls, name: str | None) -> str | None:
        bad = None if name is None else control_character(name)
        if bad is not None:
            raise ValueError(f"has the control character {bad!r}; names are printed text")
        return name

    @model_validator(mode="after")
    def _enough_knots(self) -> "Experiment":
        # walking's policy is cyclic; a python task's is known once its code is built
        # (evopolctl.loop.check_knots, before its run exists)
        message = self.knots_problem(self.task.kind == "walking")
        if message is not None:
            raise ValueError(message)
        return self

    def knots_problem(self, cyclic: bool) -> str | None:
        """Why the schedule starts with too few knots for a policy that is ``cyclic`` or not
        (:data:`MIN_KNOTS`), naming the field; None when it does not."""
        fixed = self.schedule.kind is ScheduleKind.FIXED
        field, start = ("knots_to", self.schedule.knots_to) if fixed else ("knots_from", self.schedule.knots_from)
        least = MIN_KNOTS[cyclic]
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


def validate_experiment(doc: dict, source: str = "experiment") -> Experiment:
    """Validate a parsed experiment document; problems become a :class:`ConfigError`.

    An empty ``[task]`` table takes its defaults, as every table does: the default task
    (experiment 1); a task table without ``kind`` is refused naming the kinds there are.
    """
    task = doc.get("task")
    if isinstance(task, dict) and "kind" not in task:
        if task:
            raise ConfigError(f"{source}: task.kind: missing; give one of {', '.join(TASK_KINDS)}")
        doc = {**doc, "task": {"kind": FunctionTaskParams().kind}}
    return validate(Experiment, doc, source, drop=TASK_KINDS)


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
