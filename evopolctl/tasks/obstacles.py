"""Experiment 2 (the paper's section 3.4): plan a path around obstacles.

The policy is two open splines, x(s) and y(s) on s in [0, 1]. The path is pinned to the start
by a blend that fades out along s, p(s) = spline(s) + (1 - s) (start - spline(0)), so every
rollout starts at ``start`` while its shape and end stay free. The path is followed sample by
sample, in straight segments, and stops at the last point before a segment touches an obstacle
(a corner cut between two samples too) or a point leaves the unit square; the reward is
exp(-k * distance from that point to the goal).
"""

from __future__ import annotations

import numpy as np

from evopolctl.config import ObstacleTaskParams
from evopolctl.policy import SplinePolicy, knot_positions
from evopolctl.tasks.base import Outcome
from evopolctl.tasks.function import positive_reward


def path_points(policies: tuple[SplinePolicy, SplinePolicy], start: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Points of the pinned path at parameters ``s``, shape (len(s), 2)."""
    raw = np.stack([policies[0](s), policies[1](s)], axis=1)
    offset = start - np.array([policies[0](0.0), policies[1](0.0)])
    return raw + (1.0 - s)[:, None] * offset


def segments_hit(points: np.ndarray, rects: np.ndarray) -> np.ndarray:
    """Whether each straight segment between consecutive points touches an obstacle.

    A segment that cuts an obstacle's corner between two samples outside it hits it too
    (Liang-Barsky clipping of every segment against every rectangle).

    Parameters
    ----------
    points : array (n, 2)
    rects : array (m, 4) of x0, y0, x1, y1

    Returns
    -------
    array (n - 1,) of bool
    """
    start, step = points[:-1, None, :], np.diff(points, axis=0)[:, None, :]  # (n-1, 1, 2)
    lo, hi = rects[None, :, :2], rects[None, :, 2:]  # (1, m, 2)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # a tiny step's infinities are the limits
        a, b = (lo - start) / step, (hi - start) / step
    parallel = step == 0.0
    # an axis the segment does not move along admits all of it, or none of it
    enter = np.where(parallel, np.where((start >= lo) & (start <= hi), -np.inf, np.inf), np.minimum(a, b))
    leave = np.where(parallel, np.where((start >= lo) & (start <= hi), np.inf, -np.inf), np.maximum(a, b))
    t0 = np.maximum(enter.max(axis=2), 0.0)
    t1 = np.minimum(leave.min(axis=2), 1.0)
    return (t0 <= t1).any(axis=1)


def first_blocked(points: np.ndarray, rects: np.ndarray) -> int | None:
    """Index of the first point that cannot be reached, or None: a point outside the unit
    square (or not finite), or inside an obstacle, or the end of the first segment that
    touches one.

    Parameters
    ----------
    points : array (n, 2)
    rects : array (m, 4) of x0, y0, x1, y1
    """
    blocked = np.any((points < 0.0) | (points > 1.0) | ~np.isfinite(points), axis=1)
    if rects.size:
        x, y = points[:, :1], points[:, 1:]
        blocked |= ((x >= rects[:, 0]) & (x <= rects[:, 2]) & (y >= rects[:, 1]) & (y <= rects[:, 3])).any(axis=1)
        blocked[1:] |= segments_hit(points, rects)
    hits = np.flatnonzero(blocked)
    return int(hits[0]) if hits.size else None


class ObstacleTask:
    """Reward exp(-k * |last reached point - goal|)."""

    dims = 2
    cyclic = False
    name = "obstacles"
    executor_name = "obstacles"  # computed in this process

    def __init__(self, params: ObstacleTaskParams):
        self.params = params
        self.start = np.array(params.start, dtype=float)
        self.goal = np.array(params.goal, dtype=float)
        self.rects = np.array([[r.x0, r.y0, r.x1, r.y1] for r in params.obstacles], dtype=float).reshape(-1, 4)
        self.s = np.linspace(0.0, 1.0, params.n_samples)

    def initial(self, n_knots: int) -> np.ndarray:
        """The straight line from start to goal, shape (2, n_knots)."""
        x = knot_positions(n_knots)
        return self.start[:, None] + (self.goal - self.start)[:, None] * x[None, :]

    def trajectory(self, policies: tuple[SplinePolicy, SplinePolicy]) -> np.ndarray:
        """The part of the path that is actually travelled, shape (m, 2), m >= 1."""
        pts = path_points(policies, self.start, self.s)
        hit = first_blocked(pts, self.rects)
        return pts if hit is None else pts[: max(hit, 1)]

    def evaluate(self, policies: tuple[SplinePolicy, ...]) -> Outcome:
        travelled = self.trajectory(policies)
        distance = float(np.linalg.norm(travelled[-1] - self.goal))
        collided = travelled.shape[0] < self.s.shape[0]
        return Outcome(
            reward=positive_reward(-self.params.k * distance),
            metrics={"distance": distance, "collided": float(collided),
                     "reached_goal": float(distance <= self.params.goal_radius)},
        )
