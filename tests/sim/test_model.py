"""The MJCF model carries COMAN's numbers: masses, chain, springs, drives, names."""

import mujoco
import numpy as np
import pytest

from evopolctl.coman import (DRIVE, GEOMETRY, JOINT_NAMES, MASSES, SEA_DEFLECTION_LIMIT, SEA_JOINTS, SEA_STIFFNESS,
                             URDF_LEG_INERTIALS, URDF_WAIST_INERTIAL, Side)
from evopolctl.gait.body import whole_body_com
from evopolctl.gait.ik import fk
from evopolctl.sim import mjcf
from evopolctl.sim.model import load_model
from evopolctl.sim.params import SimParams


def _body_mass(m, prefix: str) -> float:
    return sum(m.body_mass[i] for i in range(m.nbody) if m.body(i).name.startswith(prefix))


def test_masses_match_the_paper_each_leg_6_816_kg_waist_4_41_kg(coman):
    m = coman.model
    assert _body_mass(m, "l_") == pytest.approx(6.816, abs=1e-6)
    assert _body_mass(m, "r_") == pytest.approx(6.816, abs=1e-6)
    assert m.body("waist").mass[0] == pytest.approx(4.41, abs=1e-9)
    # the parts, not the paper's inconsistent 17.772 kg total (coman.Masses says why)
    assert m.body_subtreemass[m.body("waist").id] == pytest.approx(MASSES.total, abs=1e-6)


def test_every_link_has_the_urdf_mass_centre_and_inertia_tensor_scaled_to_the_paper_mass(coman):
    m = coman.model
    raw = URDF_LEG_INERTIALS
    scale = MASSES.leg / sum(i.mass for i in raw.values())
    assert scale == pytest.approx(6.816 / 6.4235)
    for side in Side:
        for link, urdf in raw.items():
            body = m.body(f"{side.value}_{link}")
            mirror = np.array([1.0, side.sign * -1.0, 1.0])  # the table is the right leg's
            assert body.mass[0] == pytest.approx(urdf.mass * scale, rel=1e-9)
            np.testing.assert_allclose(body.ipos, np.array(urdf.com) * mirror, atol=1e-12)
            ixx, iyy, izz, ixy, ixz, iyz = urdf.inertia
            s = side.sign * -1.0
            tensor = scale * np.array([[ixx, s * ixy, ixz], [s * ixy, iyy, s * iyz], [ixz, s * iyz, izz]])
            rot = np.zeros(9)
            mujoco.mju_quat2Mat(rot, body.iquat)
            rot = rot.reshape(3, 3)
            np.testing.assert_allclose(rot @ np.diag(body.inertia) @ rot.T, tensor, atol=1e-9)
    waist = m.body("waist")
    np.testing.assert_allclose(waist.ipos, URDF_WAIST_INERTIAL.com, atol=1e-12)


def test_the_gait_generators_whole_body_com_is_the_models_at_any_configuration():
    """The mass model the gait plans with and the MJCF are the same numbers: at random joint
    angles (and with a payload) numpy's CoM equals MuJoCo's subtree CoM."""
    rng = np.random.default_rng(3)
    for payload in (0.0, 5.0):
        params = SimParams(payload_mass=payload, payload_height=0.25)
        cm = load_model(params)
        d = mujoco.MjData(cm.model)
        for _ in range(5):
            links = rng.uniform(-0.4, 0.4, size=(1, 12))
            waist = rng.uniform(-0.1, 0.1, size=(1, 3)) + [0, 0, 0.45]
            d.qpos[:] = cm.qpos_from(waist, links, rng.uniform(-0.1, 0.1, size=(1, 4)))[0]
            mujoco.mj_forward(cm.model, d)
            expected = d.subtree_com[cm.model.body("waist").id]
            got = whole_body_com(params.body(), waist, links[:, :6], links[:, 6:])[0]
            np.testing.assert_allclose(got, expected, atol=1e-12)
        assert params.body().total_mass == pytest.approx(cm.model.body_subtreemass[1])


def test_joint_and_actuator_names_follow_coman_joint_order(coman):
    m = coman.model
    actuators = [m.actuator(i).name for i in coman.actuator]
    assert actuators == list(JOINT_NAMES)
    for name in JOINT_NAMES:
        joint = m.actuator(name).trnid[0]
        assert m.joint(joint).name == mjcf.motor_joint(name)
    for name in SEA_JOINTS:
        spring = m.joint(mjcf.spring_joint(name))
        assert spring.stiffness[0] == pytest.approx(SEA_STIFFNESS)
        np.testing.assert_allclose(spring.range, [-SEA_DEFLECTION_LIMIT, SEA_DEFLECTION_LIMIT])
        np.testing.assert_allclose(spring.axis, m.joint(mjcf.motor_joint(name)).axis)


def test_drive_is_the_rbe_motor_with_100_to_1_gear_and_reflected_rotor_inertia(coman):
    m = coman.model
    for a in coman.actuator:
        assert m.actuator_gear[a, 0] == pytest.approx(DRIVE.gear_ratio)
        assert m.actuator_armature[a] * m.actuator_gear[a, 0] ** 2 == pytest.approx(DRIVE.reflected_inertia)
        assert m.actuator_forcerange[a, 1] == pytest.approx(DRIVE.torque_constant * DRIVE.current_limit)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC


def test_kinematic_chain_agrees_with_the_gait_forward_kinematics(coman):
    """Random link angles: MuJoCo's sole points equal evopolctl.gait.ik.fk's, sole 60.3 mm below the ankle."""
    m = coman.model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    q = rng.uniform(-0.5, 0.5, size=(20, 12))
    waist = np.column_stack([rng.uniform(-0.1, 0.1, (20, 2)), rng.uniform(0.3, 0.6, 20)])
    deflection = rng.uniform(-0.1, 0.1, (20, 4))
    qpos = coman.qpos_from(waist, q, deflection)
    for side, cols in ((Side.LEFT, slice(0, 6)), (Side.RIGHT, slice(6, 12))):
        chain = fk(q[:, cols], side, waist)
        for i in range(20):
            d.qpos[:] = qpos[i]
            mujoco.mj_kinematics(m, d)
            np.testing.assert_allclose(d.site(mjcf.sole_site(side)).xpos, chain.sole[i], atol=1e-12)
            ankle = d.body(mjcf.foot_body(side)).xpos
            np.testing.assert_allclose(np.linalg.norm(ankle - chain.sole[i]), GEOMETRY.ankle_to_sole, atol=1e-12)


def test_link_angle_is_motor_plus_spring(coman):
    qpos = coman.qpos_from(np.zeros((1, 3)), np.full((1, 12), 0.3), np.full((1, 4), 0.05))
    np.testing.assert_allclose(coman.link_angles(qpos), 0.3)
    np.testing.assert_allclose(coman.deflections(qpos), 0.05)
    np.testing.assert_allclose(qpos[0, coman.motor_qpos[coman.sea]], 0.25)


def test_springs_and_friction_are_settings_of_the_sim_table():
    from evopolctl.coman import COULOMB_FRICTION_LINK
    from evopolctl.sim.model import load_model
    from evopolctl.sim.params import SimParams

    stiff = load_model(SimParams(spring_stiffness=5000.0, timestep=0.0005, joint_friction=False, joint_damping=0.3))
    m = stiff.model
    assert stiff.spring_stiffness == 5000.0
    for name in SEA_JOINTS:
        assert m.joint(mjcf.spring_joint(name)).stiffness[0] == 5000.0
    for name in JOINT_NAMES:
        joint = m.joint(mjcf.motor_joint(name))
        assert joint.frictionloss[0] == 0.0 and joint.damping[0] == pytest.approx(0.3)
    default = load_model(SimParams()).model
    for name in JOINT_NAMES:
        assert default.joint(mjcf.motor_joint(name)).frictionloss[0] == COULOMB_FRICTION_LINK[name.split("_", 1)[1]]
