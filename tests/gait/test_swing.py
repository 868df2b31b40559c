"""Swing feet: lift-off and touch-down at rest (zero velocity and acceleration), peak at the clearance."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evopolctl.gait.pattern import plan_gait
from evopolctl.gait.swing import swing_trajectory

coord = st.floats(-1.0, 1.0)


@settings(max_examples=60, deadline=None)
@given(x0=coord, y0=coord, x1=coord, y1=coord, h=st.floats(0.005, 0.1), T=st.floats(0.2, 1.5))
def test_swing_starts_and_ends_on_the_ground_at_rest(x0, y0, x1, y1, h, T):
    pos, vel, acc = swing_trajectory(np.array([0.0, 1.0]), np.array([x0, y0]), np.array([x1, y1]), h, T)
    np.testing.assert_allclose(pos[0], [x0, y0, 0.0], atol=1e-15)
    np.testing.assert_allclose(pos[1], [x1, y1, 0.0], atol=1e-15)
    assert np.all(vel == 0.0) and np.all(acc == 0.0)


def test_swing_peaks_at_the_clearance_at_mid_swing():
    tau = np.linspace(0.0, 1.0, 1001)
    pos, _, _ = swing_trajectory(tau, np.zeros(2), np.array([0.09, 0.0]), 0.025, 0.5)
    assert pos[:, 2].max() == pytest.approx(0.025, abs=1e-15)
    assert np.argmax(pos[:, 2]) == 500 and pos[500, 0] == pytest.approx(0.045)
    assert np.all(pos[1:-1, 2] > 0.0)


@pytest.mark.parametrize("touchdown_speed", [0.0, 0.15])
def test_swing_derivatives_are_the_time_derivatives_of_the_position(touchdown_speed):
    T, dt = 0.5, 1e-5
    t = np.linspace(0.01, 0.49, 49)
    args = (np.array([-0.045, 0.07]), np.array([0.045, 0.07]), 0.025, T, touchdown_speed)
    pos = lambda tt: swing_trajectory(tt / T, *args)[0]  # noqa: E731
    _, vel, acc = swing_trajectory(t / T, *args)
    np.testing.assert_allclose(vel, (pos(t + dt) - pos(t - dt)) / (2 * dt), atol=1e-6)
    np.testing.assert_allclose(acc, (pos(t + dt) - 2 * pos(t) + pos(t - dt)) / dt**2, atol=1e-3)


def test_planned_swing_feet_meet_the_ground_smoothly(short_params):
    g = plan_gait(short_params)
    for j, foot in enumerate((g.foot_left, g.foot_right)):
        off = ~g.contact[:, j]
        assert off.any()
        assert np.all(foot[g.contact[:, j], 2] == 0.0)
        assert foot[:, 2].max() == pytest.approx(short_params.swing_clearance, rel=1e-6)
        # finite-difference velocity and acceleration vanish at lift-off and touch-down (to O(dt))
        v = np.gradient(foot, g.dt, axis=0)
        edges = np.flatnonzero(np.diff(off.astype(int)) != 0)
        assert np.abs(v[edges]).max() < 1e-4


@settings(max_examples=40, deadline=None)
@given(v=st.floats(0.01, 0.5), h=st.floats(0.005, 0.1), T=st.floats(0.2, 1.5))
def test_a_touchdown_speed_lands_the_sole_at_that_speed_and_leaves_lift_off_at_rest(v, h, T):
    pos, vel, acc = swing_trajectory(np.array([0.0, 1.0]), np.zeros(2), np.array([0.09, 0.0]), h, T, v)
    np.testing.assert_allclose(pos[:, 2], [0.0, 0.0], atol=1e-15)
    assert np.all(vel[0] == 0.0) and np.all(acc[0] == 0.0)
    assert vel[1, 2] == pytest.approx(-v, rel=1e-12)

