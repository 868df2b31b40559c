"""Knot schedules: when the policy grows, and to how many knots.

A schedule is asked after every tell: ``next_resolution(params, progress)`` returns the
number of knots the next rollout should have (the current number when it should not grow).
It sees only the learner's progress, so it keeps no state of its own and resumes for free.
Iterations count from 1, and rollout ``i`` belongs to iteration ``i + 1`` (the reference
code's 1-based loop): "grow every m iterations" grows before iterations m, 2m, ...

- fixed: ``knots_to`` knots throughout (the paper's baseline).
- linear: one knot more every round(n_iter / (to - from)) iterations (the paper's reference
  code).
- doubling: K -> 2K - 1 (the refits are exact for not-a-knot splines) at evenly spaced
  iterations, as long as 2K - 1 <= to.
- plateau: ours (the paper's section 6.1 names adaptive growth as open work): grow by one
  knot when the best reward has risen by less than ``tolerance`` (relative) over the last
  ``patience`` iterations, at most once every ``patience`` iterations.
- ladder: ours, the best we found on experiment 1: a few large steps, each taken once the best
  reward reaches the step's level (or at the latest before a given iteration). Few knots
  explore fast; each step adds resolution only when the coarse shape has been found, and the
  run ends at the resolution that suffices instead of diluting exploration over more knots.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from evopolctl.config import ScheduleKind, ScheduleParams


@dataclass(frozen=True)
class Progress:
    """What a schedule may look at after a tell."""

    iteration: int  # the iteration about to start (1-based)
    n_iter: int
    resolution: int
    last_grown: int  # iteration after which the resolution last grew (0: never)
    best_history: tuple[float, ...]  # best reward after each recent iteration, newest last


def initial_resolution(params: ScheduleParams) -> int:
    return params.knots_to if params.kind is ScheduleKind.FIXED else params.knots_from


def doubling_steps(knots_from: int, knots_to: int) -> list[int]:
    """Resolutions a doubling schedule passes through after the first: K -> 2K - 1 <= to."""
    steps, k = [], knots_from
    while 2 * k - 1 <= knots_to:
        k = 2 * k - 1
        steps.append(k)
    return steps


def _round(x: float) -> int:
    """Round half away from zero, as the reference code's MATLAB ``round``."""
    return int(math.floor(x + 0.5))


def next_resolution(params: ScheduleParams, p: Progress) -> int:
    """The resolution the policy should have for iteration ``p.iteration``."""
    if p.resolution >= params.knots_to or params.kind is ScheduleKind.FIXED or p.iteration > p.n_iter:
        return p.resolution
    if params.kind is ScheduleKind.LINEAR:
        interval = max(1, _round(p.n_iter / (params.knots_to - params.knots_from)))
        return p.resolution + 1 if p.iteration % interval == 0 else p.resolution
    if params.kind is ScheduleKind.DOUBLING:
        steps = doubling_steps(params.knots_from, params.knots_to)
        interval = max(1, _round(p.n_iter / (len(steps) + 1)))
        if p.iteration % interval == 0:
            later = [k for k in steps if k > p.resolution]
            return later[0] if later else p.resolution
        return p.resolution
    if params.kind is ScheduleKind.LADDER:
        # Never refit right before the final rollout, which re-executes the best as it ran.
        if p.iteration >= p.n_iter or not p.best_history:
            return p.resolution
        k = p.resolution
        for step in params.ladder:
            if k < step.knots and (p.best_history[-1] >= step.reward or p.iteration >= step.by_iteration):
                k = step.knots
        return k
    # plateau
    if p.iteration - p.last_grown < params.patience or len(p.best_history) <= params.patience:
        return p.resolution
    then, now = p.best_history[-1 - params.patience], p.best_history[-1]
    return p.resolution + 1 if now - then <= params.tolerance * abs(then) else p.resolution
