"""Experiment 2 (the paper's section 3.2): a planar path around obstacles to a goal."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from evopolctl.kinds.base import Figure, TaskKind, register
from evopolctl.limits import MAX_ITEMS, MAX_SAMPLES
from evopolctl.tables import StrictParams


class Rect(StrictParams):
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


class ObstacleTaskParams(StrictParams):
    """Experiment 2: a path from ``start`` to ``goal`` around rectangular obstacles."""

    kind: Literal["obstacles"] = "obstacles"
    k: float = Field(3.0, gt=0.0, description="Reward exp(-k * distance from the last reached point to the goal).")
    start: tuple[float, float] = Field((0.0, 0.0), strict=False, description="Where the path starts (x, y).")
    goal: tuple[float, float] = Field((1.0, 1.0), strict=False, description="Where the path should end (x, y).")
    goal_radius: float = Field(0.05, gt=0.0, description="A run 'reaches the goal' when its final point is this close.")
    n_samples: int = Field(400, ge=10, le=MAX_SAMPLES, description="Points along the path where collisions are checked.")
    obstacles: tuple[Rect, ...] = Field((), strict=False, max_length=MAX_ITEMS)


OBSTACLES = register(TaskKind(
    "obstacles", ObstacleTaskParams, build="evopolctl.tasks.obstacles:ObstacleTask", cyclic=False,
    figure=Figure("distance", "distance to the goal"), report="evopolctl.report.summary:paper_section",
    paper_figures=("Fig. 5", "Fig. 6")))
