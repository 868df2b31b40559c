"""Leg kinematics: forward kinematics follows COMAN's chain and sign conventions, the closed-form
IK inverts it for COMAN's joint order, and unreachable poses or joint limits name sample and leg."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evopolctl.coman import GEOMETRY as G
from evopolctl.coman import LEG_JOINTS, Side, joint_limits
from evopolctl.errors import GaitError
from evopolctl.gait.ik import fk, ik, leg_trig, sole_point
from evopolctl.gait.params import GaitParams
from evopolctl.gait.pattern import plan_gait

LEG = G.thigh + G.shank + G.ankle_to_sole


def _rot(axis: int, angle: np.ndarray) -> np.ndarray:
    """Rotations about a coordinate axis (0 x, 1 y, 2 z), shape (n, 3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    r = np.zeros(np.shape(angle) + (3, 3))
    r[..., axis, axis] = 1.0
    r[..., i, i] = c
    r[..., j, j] = c
    r[..., i, j] = -s
    r[..., j, i] = s
    return r


def _limits(side, knee_min=0.05):
    lims = np.array([joint_limits(f"{side.value}_{j}") for j in LEG_JOINTS])
    lims[3, 0] = knee_min  # the IK's branch: a flexed knee
    return lims


def _random_poses(seed, side, n):
    """n random leg poses within the joint limits, waist positions and waist orientations."""
    rng = np.random.default_rng(seed)
    lims = _limits(side)
    q = rng.uniform(lims[:, 0], lims[:, 1], size=(n, 6))
    waist = rng.uniform(-1.0, 1.0, (n, 3))
    waist_rot = _rot(2, rng.uniform(-np.pi, np.pi, n)) @ _rot(1, rng.uniform(-0.5, 0.5, n)) @ _rot(0, rng.uniform(-0.5, 0.5, n))
    return q, waist, waist_rot


def _transform_chain(q, side):
    """The chain written as 4x4 homogeneous transforms, one sample: an independent FK."""
    def T(rot=np.eye(3), pos=(0.0, 0.0, 0.0)):
        m = np.eye(4)
        m[:3, :3], m[:3, 3] = rot, pos
        return m

    s = side.sign
    chain = [T(pos=(0, s * G.hip_pitch_y, 0)), T(_rot(1, q[0])), T(pos=(0, s * G.hip_roll_y, 0)), T(_rot(0, q[1])),
             T(pos=(0, 0, -G.roll_to_yaw_z)), T(_rot(2, q[2])), T(pos=(0, 0, -G.yaw_to_knee_z)), T(_rot(1, q[3])),
             T(pos=(0, 0, -G.shank)), T(_rot(0, q[4])), T(_rot(1, q[5])), T(pos=(0, 0, -G.ankle_to_sole))]
    m = np.eye(4)
    for link in chain:
        m = m @ link
    return m


def test_zero_pose_hangs_the_sole_straight_below_the_hip():
    for side in Side:
        chain = fk(np.zeros((1, 6)), side)
        np.testing.assert_allclose(chain.sole[0], [0.0, side.sign * G.hip_y, -LEG], atol=1e-15)
        np.testing.assert_allclose(chain.foot_rot[0], np.eye(3), atol=1e-15)


def test_sign_conventions_of_coman_py():
    def sole(joint, angle, side=Side.LEFT):
        q = np.zeros((1, 6))
        q[0, LEG_JOINTS.index(joint)] = angle
        return fk(q, side).sole[0]

    assert sole("hip_pitch", 0.3)[0] < 0  # positive hip pitch swings the leg backward
    assert sole("knee", 0.3)[0] < 0  # positive knee flexes: the shank swings back
    assert sole("hip_roll", 0.2)[1] > G.hip_y  # positive roll on the left leg: outward
    assert sole("hip_roll", 0.2, Side.RIGHT)[1] > -G.hip_y  # the right leg mirrors: inward
    q = np.zeros((1, 6))
    q[0, 5] = 0.3  # positive ankle pitch turns the toes down: the foot's +x points below horizontal
    assert fk(q, Side.LEFT).foot_rot[0][2, 0] < 0


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), side=st.sampled_from(list(Side)))
def test_fk_matches_the_chain_of_homogeneous_transforms(seed, side):
    rng = np.random.default_rng(seed)
    lims = _limits(side)
    q = rng.uniform(lims[:, 0], lims[:, 1])
    m = _transform_chain(q, side)
    chain = fk(q[None], side)
    np.testing.assert_allclose(chain.sole[0], m[:3, 3], atol=1e-14)
    np.testing.assert_allclose(chain.foot_rot[0], m[:3, :3], atol=1e-14)


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), side=st.sampled_from(list(Side)))
def test_sole_point_is_the_chain_of_homogeneous_transforms_for_any_waist_pose(seed, side):
    q, waist, waist_rot = _random_poses(seed, side, 20)
    for rot in (None, waist_rot):
        expected = [waist[i] + (np.eye(3) if rot is None else rot[i]) @ _transform_chain(q[i], side)[:3, 3] for i in range(20)]
        np.testing.assert_allclose(sole_point(q, side, waist, rot), expected, atol=1e-14)


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), side=st.sampled_from(list(Side)))
def test_ik_round_trip_through_fk_for_any_waist_and_foot_pose(seed, side):
    q, waist, waist_rot = _random_poses(seed, side, 200)
    chain = fk(q, side, waist, waist_rot)
    back = ik(waist, chain.sole, side, waist_rot, chain.foot_rot)
    assert np.abs(back - q).max() < 1e-10


def test_ik_of_a_planned_gait_reproduces_its_feet(short_params):
    g = plan_gait(short_params)
    for side, cols, foot in ((Side.LEFT, slice(0, 6), g.foot_left), (Side.RIGHT, slice(6, 12), g.foot_right)):
        chain = fk(g.joints[:, cols], side, g.waist)
        assert np.abs(chain.sole - foot).max() < 1e-12
        assert np.abs(chain.foot_rot - np.eye(3)).max() < 1e-12  # feet flat, no yaw
        np.testing.assert_allclose(chain.hip[:, 1] - g.waist[:, 1], side.sign * G.hip_y)


def test_pitch_roll_yaw_hip_needs_yaw_to_keep_a_rolled_leg_straight():
    # A sideways, crouched foot: textbook yaw-roll-pitch hips would not yaw; COMAN's hip must.
    q = ik(np.array([[0.0, 0.0, 0.0]]), np.array([[0.05, 0.12, -0.38]]), Side.LEFT)
    assert abs(q[0, 2]) > 1e-3
    assert np.abs(fk(q, Side.LEFT).sole - [[0.05, 0.12, -0.38]]).max() < 1e-12


def test_unreachable_pose_names_sample_and_leg():
    waist = np.zeros((5, 3))
    foot = np.tile([0.0, -G.hip_y, -0.40], (5, 1))
    foot[3, 2] = -LEG  # needs a straight knee
    with pytest.raises(GaitError, match=r"sample 3 \(t = 0\.003 s\), right leg: ankle out of reach"):
        ik(waist, foot, Side.RIGHT, knee_min=0.1, t=np.arange(5) * 1e-3)
    foot[3, 2] = -0.40
    foot[2] = [0.0, -G.hip_y + 0.45, -0.10]  # far across, beyond the leg's lateral reach
    with pytest.raises(GaitError, match=r"sample 2, right leg: ankle out of reach"):
        ik(waist, foot, Side.RIGHT)


def test_joint_limit_names_sample_leg_and_joint():
    waist = np.zeros((4, 3))
    foot = np.tile([0.0, G.hip_y, -0.40], (4, 1))
    rot = np.broadcast_to(np.eye(3), (4, 3, 3)).copy()
    rot[2] = _rot(2, np.array(1.2))  # the foot yawed beyond the hip yaw's 0.8727 rad
    with pytest.raises(GaitError, match=r"sample 2 \(t = 0\.200 s\), left leg: hip_yaw = 1\.\d+ rad outside "
                                        r"its limits \[-0\.8727, 0\.8727\]"):
        ik(waist, foot, Side.LEFT, foot_rot=rot, t=np.arange(4) * 0.1)
    assert ik(waist, foot, Side.LEFT, foot_rot=rot, check_limits=False)[2, 2] > 0.8727


def test_plan_gait_refuses_a_height_beyond_reach_naming_sample_and_leg():
    params = GaitParams(height_max=0.40, nominal_height=0.40, wait_1=0.1, initialization=0.1, wait_2=0.2, n_cycles=1)
    with pytest.raises(GaitError, match=r"sample 0 \(t = 0\.000 s\), left leg: ankle out of reach"):
        plan_gait(params)



def _assert_trig_of_angles(*args):
    angles, (cos, sin) = ik(*args), leg_trig(*args)
    np.testing.assert_allclose(cos, np.cos(angles), rtol=0, atol=1e-14)
    np.testing.assert_allclose(sin, np.sin(angles), rtol=0, atol=1e-14)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), side=st.sampled_from(list(Side)))
def test_leg_trig_gives_the_cosines_and_sines_of_the_ik_angles_for_rotated_waist_and_foot(seed, side):
    q, waist, waist_rot = _random_poses(seed, side, 50)
    chain = fk(q, side, waist, waist_rot)
    _assert_trig_of_angles(waist, chain.sole, side, waist_rot, chain.foot_rot)


def test_leg_trig_gives_the_cosines_and_sines_of_the_ik_angles_for_the_planners_upright_waist_and_flat_feet(short_params):
    g = plan_gait(short_params)
    _assert_trig_of_angles(g.waist, g.foot_left, Side.LEFT)
    _assert_trig_of_angles(g.waist, g.foot_right, Side.RIGHT)
