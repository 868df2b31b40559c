"""Vertical CoM: the cyclic policy mapped to the height range, repeated with continuous position and
velocity (the paper's Fig. 9), analytic second derivative, a range reachable with margin."""

import numpy as np
import pytest

from evopolctl.errors import GaitError
from evopolctl.gait.com_height import com_height, nominal_policy, policy_from_knots
from evopolctl.gait.params import GaitParams
from evopolctl.gait.pattern import plan_gait
from evopolctl.gait.phases import build_timeline
from evopolctl.policy import SplinePolicy


def _height(params, policy, t):
    return com_height(t, params, build_timeline(params), policy)


def test_policy_values_map_linearly_to_the_height_range_while_walking(short_params):
    tl = build_timeline(short_params)
    t = np.linspace(tl.walk_start, tl.walk_end, 500)
    for v in (0.0, 0.25, 1.0):
        z, zd, zdd = _height(short_params, SplinePolicy.constant(v, 4, cyclic=True), t)
        np.testing.assert_allclose(z, short_params.height_min + v * (short_params.height_max - short_params.height_min))
        assert np.all(zd == 0.0) and np.all(zdd == 0.0)


def test_without_a_policy_the_height_is_the_constant_nominal_one(short_params):
    g = plan_gait(short_params)
    after_init = g.t >= short_params.wait_1 + short_params.initialization
    assert np.all(g.com[after_init, 2] == short_params.nominal_height)
    value = (short_params.nominal_height - short_params.height_min) / (short_params.height_max - short_params.height_min)
    assert short_params.nominal_value == pytest.approx(value)
    assert nominal_policy(short_params)(0.3) == pytest.approx(value)


def test_the_policy_repeats_every_cycle_with_continuous_position_and_velocity(short_params, wavy_policy):
    tl = build_timeline(short_params)
    period = short_params.cycle_duration
    t = tl.walk_start + np.linspace(0.0, period, 97)
    z0 = _height(short_params, wavy_policy, t)
    z1 = _height(short_params, wavy_policy, t + period)
    for a, b in zip(z0, z1):
        np.testing.assert_allclose(a, b, atol=1e-12)
    eps = 1e-9
    for k in range(short_params.n_cycles + 1):  # at each cycle boundary
        tb = tl.walk_start + k * period
        before, after = (_height(short_params, wavy_policy, np.array([tb + s])) for s in (-eps, eps))
        for i in (0, 1):
            assert before[i][0] == pytest.approx(after[i][0], abs=1e-6)


def test_second_derivative_is_analytic_and_continuous_over_the_whole_gait(short_params, wavy_policy):
    params = short_params.model_copy(update={"initial_height": 0.33})
    tl = build_timeline(params)
    h = 1e-4
    t = np.arange(0.0, tl.total, 0.0037)
    z, zd, zdd = _height(params, wavy_policy, t)
    zp, zm = (_height(params, wavy_policy, t + s)[0] for s in (h, -h))
    np.testing.assert_allclose(zd, (zp - zm) / (2 * h), atol=1e-7)
    np.testing.assert_allclose(zdd, (zp - 2 * z + zm) / h**2, atol=2e-3)
    assert np.all(np.abs(np.diff(_height(params, wavy_policy, np.arange(0.0, tl.total, 1e-4))[2])) < 0.01)


def test_initialization_lowers_the_robot_from_the_start_height(short_params):
    g = plan_gait(short_params)
    assert g.com[0, 2] == short_params.height_max  # default start: the top of the range
    assert g.com[-1, 2] == short_params.nominal_height


@pytest.mark.parametrize("value", [0.0, 1.0], ids=["lowest", "highest"])
def test_the_whole_height_range_is_reachable_with_the_knee_never_straight(value):
    params = GaitParams(initial_height=None)
    g = plan_gait(params, SplinePolicy.constant(value, 3, cyclic=True))
    knees = g.joints[:, [3, 9]]
    assert knees.min() > params.knee_min  # 15 degrees of flexion at the top of the range
    assert knees.max() < 1.7  # about 91 degrees at the bottom
    assert g.zmp_inside(g.zmp_ref).all()


def test_policy_must_be_cyclic_and_in_range(short_params):
    with pytest.raises(GaitError, match="cyclic"):
        plan_gait(short_params, SplinePolicy(np.array([0.5, 0.5, 0.5, 0.5])))
    with pytest.raises(GaitError, match=r"\[0, 1\]"):
        plan_gait(short_params, SplinePolicy(np.array([0.5, 1.2, 0.5]), cyclic=True))


def test_knot_lists_are_checked(short_params):
    assert policy_from_knots([0.2, 0.7, 0.2]).cyclic
    for bad, needle in (([0.2, 0.7], "at least 3"), ([0.2, 1.5, 0.2], r"\[0, 1\]"), ([0.2, 0.7, 0.3], "last knot")):
        with pytest.raises(GaitError, match=needle):
            policy_from_knots(bad)


def test_a_policy_that_falls_faster_than_gravity_is_refused(short_params):
    zigzag = SplinePolicy(np.r_[np.tile([0.0, 1.0], 8), 0.0], cyclic=True)
    with pytest.raises(GaitError, match=r"p_z'' \+ g <= 0"):
        plan_gait(short_params, zigzag)
