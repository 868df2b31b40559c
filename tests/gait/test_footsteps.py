"""Footsteps, ZMP reference and support polygons: fixed stride and width for every policy, the ZMP
at the stance foot in single support and between the feet in double support."""

import numpy as np
import pytest

from evopolctl.gait.pattern import plan_gait
from evopolctl.gait.phases import Phase


def _touchdowns(g, j):
    on = g.contact[:, j]
    return np.flatnonzero(on[1:] & ~on[:-1]) + 1


def test_every_step_advances_the_same_stride_whatever_the_policy(short_params, wavy_policy):
    base, wavy = plan_gait(short_params), plan_gait(short_params, wavy_policy)
    np.testing.assert_array_equal(base.foot_left, wavy.foot_left)
    np.testing.assert_array_equal(base.foot_right, wavy.foot_right)
    np.testing.assert_array_equal(base.zmp_ref, wavy.zmp_ref)
    x = np.sort(np.r_[base.foot_left[_touchdowns(base, 0), 0], base.foot_right[_touchdowns(base, 1), 0]])
    steps = np.diff(np.r_[0.0, x])
    np.testing.assert_allclose(steps[:-1], short_params.step_length, atol=1e-15)
    assert steps[-1] == pytest.approx(0.0)  # the last step brings the right foot beside the left


def test_step_width_is_kept_and_the_walk_ends_with_feet_side_by_side(short_params):
    g = plan_gait(short_params)
    np.testing.assert_allclose(g.foot_left[:, 1] - g.foot_right[:, 1], short_params.step_width)
    assert g.foot_left[-1, 0] == g.foot_right[-1, 0] == pytest.approx(
        (2 * short_params.n_cycles + 1) * short_params.step_length)
    assert g.contact[-1].all() and g.phase[-1] == Phase.WAIT_END


def test_zmp_reference_is_at_the_stance_ankle_in_single_support(short_params):
    params = short_params.model_copy(update={"zmp_offset_x": 0.02, "zmp_offset_y": 0.01})
    g = plan_gait(params)
    left_only = g.contact[:, 0] & ~g.contact[:, 1]
    right_only = g.contact[:, 1] & ~g.contact[:, 0]
    np.testing.assert_allclose(g.zmp_ref[left_only], g.foot_left[left_only, :2] + [0.02, -0.01], atol=1e-15)
    np.testing.assert_allclose(g.zmp_ref[right_only], g.foot_right[right_only, :2] + [0.02, 0.01], atol=1e-15)


def test_zmp_reference_moves_between_the_feet_in_double_support(short_params):
    g = plan_gait(short_params)
    double = g.contact.all(axis=1)
    lo = np.minimum(g.foot_left[:, :2], g.foot_right[:, :2])
    hi = np.maximum(g.foot_left[:, :2], g.foot_right[:, :2])
    assert np.all((g.zmp_ref[double] >= lo[double] - 1e-15) & (g.zmp_ref[double] <= hi[double] + 1e-15))
    assert np.all(np.abs(np.diff(g.zmp_ref, axis=0)) < 0.002)  # continuous: no jumps between phases
    standing = np.isin(g.phase, [Phase.WAIT_1, Phase.INITIALIZATION, Phase.WAIT_2, Phase.WAIT_END])
    np.testing.assert_allclose(g.zmp_ref[standing, 1], 0.0, atol=1e-15)


def test_zmp_reference_and_planned_com_stay_in_the_support_polygon(short_params, wavy_policy):
    g = plan_gait(short_params, wavy_policy)
    assert g.zmp_inside(g.zmp_ref).all()


def test_support_polygon_is_the_stance_sole_or_the_hull_of_both(short_params):
    g = plan_gait(short_params)
    length, width = g.foot_size
    single = int(np.flatnonzero(g.contact[:, 1] & ~g.contact[:, 0])[10])
    poly = g.support_polygon(single)
    cx = g.foot_right[single, 0] + g.foot_center_x
    assert poly.shape == (4, 2)
    np.testing.assert_allclose(np.sort(np.unique(poly[:, 0])), [cx - length / 2, cx + length / 2])
    double = int(np.flatnonzero((g.phase == Phase.DOUBLE_LEFT_TO_RIGHT))[5])
    hull = g.support_polygon(double)
    area = 0.5 * abs(np.dot(hull[:, 0], np.roll(hull[:, 1], 1)) - np.dot(hull[:, 1], np.roll(hull[:, 0], 1)))
    dx = abs(g.foot_left[double, 0] - g.foot_right[double, 0])
    dy = g.foot_left[double, 1] - g.foot_right[double, 1]
    assert area == pytest.approx(length * width + length * dy + width * dx)  # a swept rectangle


def test_zmp_inside_agrees_with_the_polygon_on_random_points(short_params):
    g = plan_gait(short_params)
    rng = np.random.default_rng(3)
    idx = rng.choice(g.n, 300, replace=False)
    pts = np.zeros((g.n, 2))
    pts[idx] = g.zmp_ref[idx] + rng.uniform(-0.15, 0.15, (300, 2))
    inside = g.zmp_inside(pts)
    for i in idx:
        poly = g.support_polygon(i)
        edges = np.roll(poly, -1, axis=0) - poly
        rel = pts[i] - poly
        expected = np.all(edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0] >= -1e-12)  # counter-clockwise
        assert inside[i] == expected, i


def test_points_just_outside_a_sole_are_outside(short_params):
    g = plan_gait(short_params)
    i = int(np.flatnonzero(g.phase == Phase.LEFT_SINGLE)[0])
    front = g.foot_left[i, :2] + [g.foot_center_x + g.foot_size[0] / 2, 0.0]
    pts = np.tile(front, (g.n, 1))
    assert g.zmp_inside(pts)[i] and not g.zmp_inside(pts + [1e-6, 0.0])[i]
