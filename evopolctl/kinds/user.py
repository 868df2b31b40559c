"""Tasks of code this project does not own: a Python entry (``kind = "python"``) and a
Gymnasium environment (``kind = "gymnasium"``); their code runs in :mod:`evopolctl.tasks.user`."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, field_validator

from evopolctl.kinds.base import Figure, TaskKind, register
from evopolctl.limits import MAX_EPISODE_STEPS, MAX_TASK_TIMEOUT_S
from evopolctl.tables import StrictParams


class UserTaskParams(StrictParams):
    """What every task of code this project does not own (python, gymnasium) has: how the
    failures of that code are handled (:class:`evopolctl.tasks.user.UserTask`)."""

    max_failures: int = Field(10, ge=1, description="The run stops (status failed, exit 2) once this many rollouts' evaluate raised or returned something that is not an outcome; each such rollout is stored failed with the exception.")
    failure_reward: float = Field(1e-30, gt=0.0, description="Reward told to the learner for a rollout whose evaluate raised (positive: PoWER needs it), and for a failed outcome without a reward.")
    timeout: float = Field(600.0, gt=0.0, le=MAX_TASK_TIMEOUT_S, description="Seconds the task's code may take for one rollout's evaluate (and for its import, its entry and initial): past it the rollout fails (counted by max_failures), or the task cannot be built (exit 2).")


class HeadlineParams(StrictParams):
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


# a python task's policy is cyclic or not as its code says; its headline is in its table
PYTHON = register(TaskKind("python", PythonTaskParams, build="evopolctl.tasks.user:build_python_task", cyclic=None,
                           counts_failures=True))
GYMNASIUM = register(TaskKind(
    "gymnasium", GymnasiumTaskParams, build="evopolctl.tasks.gym:build_gymnasium_task", cyclic=False,
    figure=Figure("return", "return", lower_is_better=False), counts_failures=True))
