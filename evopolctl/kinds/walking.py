"""The COMAN walking task (the paper's section 4): its `[task]` table and what it says of itself."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from evopolctl.coman import MODEL_VERSION
from evopolctl.gait.params import GaitParams
from evopolctl.kinds.base import Figure, TaskKind, register
from evopolctl.sim.params import SimParams, check_sampling
from evopolctl.tables import StrictParams


class WalkingTaskParams(StrictParams):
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


WALKING = register(TaskKind(
    "walking", WalkingTaskParams, build="evopolctl.tasks.walking:WalkingTask", cyclic=True,
    figure=Figure("energy", "energy", "J per cycle"), report="evopolctl.report.walking:walking_section",
    headline_rows="evopolctl.report.walking:walking_rows",
    study="evopolctl.walking_study:point_numbers", model_version=MODEL_VERSION,
    energy_metric="energy_per_cycle", takes_executor=True))
