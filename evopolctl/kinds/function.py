"""Experiment 1 (the paper's section 3.1): approximate a function on [0, 1]."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from evopolctl.kinds.base import Figure, TaskKind, register
from evopolctl.limits import MAX_SAMPLES
from evopolctl.tables import StrictParams


class FunctionTaskParams(StrictParams):
    """Experiment 1: approximate the paper's eq. (1) on [0, 1]."""

    kind: Literal["function"] = "function"
    k: float = Field(1.0, gt=0.0, description="Reward exp(-k * sum of squared errors).")
    n_samples: int = Field(101, ge=2, le=MAX_SAMPLES, description="Samples t = 0 : 1/(n-1) : 1 where the error is summed.")


FUNCTION = register(TaskKind(
    "function", FunctionTaskParams, build="evopolctl.tasks.function:FunctionTask", cyclic=False,
    figure=Figure("sse", "squared error"), report="evopolctl.report.summary:paper_section",
    paper_figures=("Fig. 3", "Fig. 4")))
