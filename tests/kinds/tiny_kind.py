"""A task kind of its own, in one module: its [task] table, its task, its report section and
what it says of itself. Importing it registers ``kind = "tiny"``; nothing in evopolctl knows it."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field

from evopolctl.execution import Outcome, RolloutStatus
from evopolctl.kinds import Figure, TaskKind, register
from evopolctl.tables import StrictParams


class TinyTaskParams(StrictParams):
    """Hold a periodic curve at ``level``; a policy that reaches ``ceiling`` anywhere fails."""

    kind: Literal["tiny"] = "tiny"
    level: float = Field(0.3, ge=0.0, le=1.0)
    ceiling: float = Field(0.95, gt=0.0, le=1.0)


class TinyTask:
    dims, cyclic, name, executor_name = 1, True, "tiny", "tiny"

    def __init__(self, params: TinyTaskParams):
        self.params, self.t = params, np.linspace(0.0, 1.0, 41)

    def initial(self, n_knots: int) -> np.ndarray:
        return np.full((1, n_knots), 0.5)

    def evaluate(self, policies) -> Outcome:
        y = policies[0](self.t)
        gap = float(np.mean(np.abs(y - self.params.level)))
        if y.max() >= self.params.ceiling:
            return Outcome(status=RolloutStatus.FAILED, reward=1e-9, reason="over the ceiling", metrics={"gap": gap})
        return Outcome(reward=math.exp(-5 * gap), metrics={"gap": gap, "effort": 2 * gap})


def tiny_section(store, run, experiment, out: Path, summary: dict):
    """The tiny kind's report: one text file and one number of its own."""
    rollouts = store.rollouts(run.run_id, told=True)
    (out / "gaps.txt").write_text("\n".join(f"{r.index} {r.metrics['gap']:.6f}" for r in rollouts) + "\n")
    summary["least_gap"] = min(r.metrics["gap"] for r in rollouts)
    return [("gaps.txt", "The gap of every rollout")], summary, "<p>tiny</p>"


TINY = register(TaskKind(
    "tiny", TinyTaskParams, build="tiny_kind:TinyTask", cyclic=True,
    figure=Figure("gap", "gap", "m"), report="tiny_kind:tiny_section",
    model_version=7, energy_metric="effort"))
