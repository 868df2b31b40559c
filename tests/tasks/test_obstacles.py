"""Experiment 2's collision rule (evopolctl/tasks/obstacles.py): the path is travelled in
straight segments between its samples, so a segment that cuts a wall's corner between two
samples outside it stops the path as a sample inside it does."""

from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from evopolctl.config import load_experiment
from evopolctl.policy import SplinePolicy
from evopolctl.tasks.obstacles import ObstacleTask, first_blocked, segments_hit

RUNS = Path(__file__).resolve().parents[2] / "runs"
WALL = np.array([[0.19, 0.0, 0.5, 0.21]])


def inside(points: np.ndarray, rects: np.ndarray) -> np.ndarray:
    x, y = points[:, :1], points[:, 1:]
    return ((x >= rects[:, 0]) & (x <= rects[:, 2]) & (y >= rects[:, 1]) & (y <= rects[:, 3])).any(axis=1)


def finer(points: np.ndarray, times: int) -> np.ndarray:
    """``points`` with ``times - 1`` more points on each segment, shape ((n - 1) * times + 1, 2)."""
    t = np.linspace(0.0, 1.0, times + 1)[:-1, None, None]
    inner = points[:-1] + t * np.diff(points, axis=0)
    return np.vstack([inner.transpose(1, 0, 2).reshape(-1, 2), points[-1:]])


def test_a_segment_that_cuts_a_corner_between_two_samples_outside_the_wall_stops_the_path():
    path = np.array([[0.05, 0.05], [0.1, 0.1], [0.3, 0.3], [0.4, 0.4]])  # (0.2, 0.2) is inside
    assert not inside(path, WALL).any()
    assert segments_hit(path, WALL).tolist() == [False, True, False]
    assert first_blocked(path, WALL) == 2


def test_segments_beside_along_and_through_a_wall():
    wall = np.array([[0.4, 0.4, 0.6, 0.6]])
    beside = np.array([[0.1, 0.39], [0.9, 0.39]])  # parallel to its lower edge, below it
    along = np.array([[0.1, 0.4], [0.9, 0.4]])  # on its lower edge: touches it
    through = np.array([[0.5, 0.1], [0.5, 0.9]])  # vertical, across it
    diagonal_clear = np.array([[0.0, 0.3], [0.3, 0.0]])
    assert [segments_hit(p, wall)[0] for p in (beside, along, through, diagonal_clear)] == [False, True, True, False]
    assert first_blocked(beside, wall) is None and first_blocked(through, np.empty((0, 4))) is None


@settings(max_examples=60, deadline=None)
@given(knots=st.lists(st.floats(0.0, 1.0), min_size=8, max_size=8), n=st.integers(4, 12))
def test_no_travelled_path_enters_a_wall_even_between_its_samples(knots, n):
    """Experiment 2's own walls: the travelled part of any path, resampled 50 times finer,
    never has a point inside one (before this rule, 77 of 4040 learned paths cut a corner)."""
    task = ObstacleTask(load_experiment(RUNS / "obstacles.toml").task.model_copy(update={"n_samples": n * 10}))
    xs, ys = np.array(knots[:4]), np.array(knots[4:])
    travelled = task.trajectory((SplinePolicy.clipped(xs)[0], SplinePolicy.clipped(ys)[0]))
    assert not inside(finer(travelled, 50), task.rects).any()
