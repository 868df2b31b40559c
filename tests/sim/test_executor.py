"""The executor walks the constant-height gait, measures it honestly, and detects falls."""

import mujoco
import numpy as np
import pytest

from evopolctl.coman import DRIVE, SEA_JOINTS, SEA_STIFFNESS
from evopolctl.energy import EnergyVariant
from evopolctl.sim import motor
from evopolctl.execution import RolloutStatus
from evopolctl.sim.executor import MujocoExecutor, initial_state
from evopolctl.sim.feedforward import inverse_dynamics
from evopolctl.sim.model import STATE_SPEC, load_model
from evopolctl.sim.params import SimParams
from evopolctl.sim.resonance import standing_sample


@pytest.mark.slow
def test_constant_height_gait_walks_four_cycles_without_falling(walk, walk_pattern):
    assert walk.status is RolloutStatus.OK and walk.reason is None
    assert walk.metrics["n_cycles"] == 4
    assert walk.traces["t"].shape == walk_pattern.t.shape


@pytest.mark.slow
def test_walk_covers_the_planned_distance_within_10_percent(walk):
    planned, walked = walk.metrics["distance_planned"], walk.metrics["distance_walked"]
    assert planned > 0.3
    assert abs(walked - planned) <= 0.1 * planned


@pytest.mark.slow
def test_measured_zmp_is_inside_the_support_polygon_95_percent_of_the_time(walk):
    assert walk.metrics["zmp_inside_fraction"] >= 0.95


@pytest.mark.slow
def test_power_equals_joule_loss_plus_rotor_power_at_every_sample_of_a_walk(walk, coman):
    tr = walk.traces
    i, u = tr["current"], tr["voltage"]
    tau = i * DRIVE.torque_constant  # the recorded rotor torque, back from the current
    omega = (u - DRIVE.resistance * i) / DRIVE.back_emf_constant
    # the rotor speed is the motor-side joint speed times N: check it independently of U
    rate = np.gradient(tr["motor_angle"], tr["t"], axis=0) * DRIVE.gear_ratio
    inner = slice(10, -10)
    assert np.median(np.abs(omega[inner] - rate[inner])) < 0.05 * np.abs(rate).max()
    np.testing.assert_allclose(tr["power"], motor.joule_loss(i) + tau * omega, atol=1e-9)
    np.testing.assert_allclose(tr["power"], i * u)


@pytest.mark.slow
def test_energy_variants_of_a_walk_are_ordered_and_the_reward_uses_the_configured_one(walk):
    v = walk.metrics["energy_variants"]
    assert v["ideal"] <= v["shared_bus"] <= v["no_regeneration"]
    assert walk.metrics["energy_per_cycle"] == v[EnergyVariant.NO_REGENERATION.value]
    assert 0 < walk.metrics["energy_per_cycle"] < 200


@pytest.mark.slow
def test_spring_deflections_stay_below_the_mechanical_limit(walk):
    assert 0.5 < walk.metrics["max_deflection_deg"] < 11.25


def test_static_spring_deflection_under_a_known_load_is_tau_over_k(short_pattern):
    """Standing still: the spring carries the knee and ankle load, deflecting by tau / k.

    The load is read from the simulation at rest (gravity minus the ground's contact forces on
    each spring hinge); damped springs settle the sway the start excites (damping changes
    nothing at rest).
    """
    params = SimParams(spring_damping=2.0)
    coman = load_model(params)
    m = coman.model
    i = standing_sample(short_pattern)
    rows = [i, i, i]
    ref = inverse_dynamics(coman, short_pattern.waist[rows], short_pattern.joints[rows],
                           np.ones((3, 2), bool), short_pattern.zmp_ref[rows], coman.timestep)
    d = mujoco.MjData(m)
    mujoco.mj_setState(m, d, initial_state(coman, ref.qpos[1]), STATE_SPEC)
    d.ctrl[coman.ctrl_pos] = DRIVE.gear_ratio * ref.motor_angle[1]
    d.ctrl[coman.ctrl_ff] = ref.motor_torque[1] / DRIVE.gear_ratio
    for _ in range(3000):
        mujoco.mj_step(m, d)
    assert np.abs(d.qvel).max() < 1e-3  # at rest
    dofs = coman.spring_dof[coman.sea]
    load = d.qfrc_bias[dofs] - d.qfrc_constraint[dofs]  # Nm the spring must hold
    knees = [SEA_JOINTS.index(n) for n in SEA_JOINTS if n.endswith("knee")]
    assert np.abs(load[knees]).min() > 1.0  # the ankles carry little: the CoM stands over them
    np.testing.assert_allclose(coman.deflections(d.qpos), -load / SEA_STIFFNESS, rtol=1e-3, atol=1e-7)
    # and the feed-forward predicted that load (its split of the weight between the feet is ours)
    np.testing.assert_allclose(ref.link_torque[1, coman.sea], load, rtol=0.05, atol=0.05)


def test_position_pd_alone_falls_and_the_rollout_ends_failed_with_the_reason(short_pattern):
    ex = MujocoExecutor(SimParams(spring_feedforward=False, torque_feedforward=False, check_interval=0.25))
    out = ex.run(short_pattern)
    assert out.status is RolloutStatus.FAILED and out.metrics["fell"]
    assert out.reason.startswith("fell")
    assert out.metrics["energy_per_cycle"] is None
    assert out.traces["t"].shape[0] < short_pattern.n  # ended early
    assert out.traces["current"].shape[0] == out.traces["t"].shape[0]


def test_half_millisecond_step_walks_the_short_gait_like_one_millisecond(short_pattern):
    a = MujocoExecutor(SimParams(timestep=0.001)).run(short_pattern)
    b = MujocoExecutor(SimParams(timestep=0.0005)).run(short_pattern)
    assert not a.metrics["fell"] and not b.metrics["fell"]
    assert b.traces["t"].shape == a.traces["t"].shape
    assert b.metrics["energy_per_cycle"] == pytest.approx(a.metrics["energy_per_cycle"], rel=0.05)


@pytest.mark.parametrize("stiffness, timestep", [(2000.0, 0.001), (5000.0, 0.0005)])
def test_stiffer_springs_walk_and_deflect_by_tau_over_their_own_k(short_pattern, stiffness, timestep):
    """The feed-forward predicts the deflection with the model's own stiffness: the planned and
    the measured deflections shrink about k / 156 times, and the robot walks (at a step that
    keeps the stiff spring stable)."""
    soft = MujocoExecutor(SimParams()).run(short_pattern)
    stiff = MujocoExecutor(SimParams(spring_stiffness=stiffness, timestep=timestep)).run(short_pattern)
    assert stiff.status is RolloutStatus.OK
    ratio = np.abs(soft.traces["deflection_planned"]).max() / np.abs(stiff.traces["deflection_planned"]).max()
    assert ratio == pytest.approx(stiffness / 156.0, rel=0.05)
    assert stiff.metrics["max_deflection_deg"] < soft.metrics["max_deflection_deg"] / 10


def test_a_spring_too_stiff_for_the_step_is_refused_naming_the_step_it_needs():
    """Undamped, 3000 and 5000 Nm/rad springs diverge on the walking gait at 1 ms (the foot's
    3e-3 kg m^2 on the ankle spring); 5000 walks at 0.5 ms."""
    from pydantic import ValidationError

    SimParams(spring_stiffness=2000.0)
    SimParams(spring_stiffness=5000.0, timestep=0.0005)
    with pytest.raises(ValidationError, match=r"spring_stiffness 5000 Nm/rad is unstable at timestep 1 ms: it needs timestep <= 0\.632 ms"):
        SimParams(spring_stiffness=5000.0)


def test_inverse_dynamics_by_ranges_equals_the_whole_motion_to_the_bit(coman, short_pattern):
    from evopolctl.sim.feedforward import InverseDynamics

    p = short_pattern
    args = (coman, p.waist, p.joints, p.contact, p.zmp_ref, p.dt)
    whole = inverse_dynamics(*args)
    ff = InverseDynamics(*args)
    bounds = [0, 1, 2, 3, 50, 51, 300, p.n - 2, p.n - 1, p.n]  # ranges of 1 sample, at both ends, and long ones
    parts = [ff.reference(a, b) for a, b in zip(bounds[:-1], bounds[1:])]
    for name in whole.__dataclass_fields__:
        np.testing.assert_array_equal(np.concatenate([getattr(r, name) for r in parts]), getattr(whole, name),
                                      err_msg=name)


def test_the_compiled_feedforward_loops_are_built_where_evopolctl_is_installed():
    """setup.py builds them (optional=True hides a failed build: this test does not)."""
    from evopolctl.sim import feedforward

    assert feedforward._native() is not None


def test_the_compiled_feedforward_gives_the_python_loops_numbers_to_the_bit(coman, short_pattern):
    """_feedforward.c makes MuJoCo's calls of InverseDynamics._solve and load_shares: the same
    references, bit for bit, by ranges (as an executor asks) and over the whole motion."""
    from unittest import mock

    from evopolctl.sim import feedforward

    p = short_pattern
    args = (coman, p.waist, p.joints, p.contact, p.zmp_ref, p.dt)
    compiled = feedforward.InverseDynamics(*args)
    parts = [compiled.reference(a, b) for a, b in ((0, 7), (7, 400), (400, p.n))]
    with mock.patch.object(feedforward, "_native", lambda: None):
        python = feedforward.inverse_dynamics(*args)
        shares, soles = feedforward.load_shares(coman, python.qpos, p.contact, p.zmp_ref)
    assert ((compiled.shares[:, 0] > 0) & (compiled.shares[:, 0] < 1)).any()  # both feet carry load somewhere
    compiled_shares, compiled_soles = feedforward.load_shares(coman, python.qpos, p.contact, p.zmp_ref)
    assert compiled_shares.tobytes() == shares.tobytes() and compiled_soles.tobytes() == soles.tobytes()
    for name in python.__dataclass_fields__:
        joined = np.concatenate([getattr(r, name) for r in parts])
        assert joined.tobytes() == getattr(python, name).tobytes(), name
    assert np.abs(python.motor_torque).max() > 1.0  # a motion with load: the comparison is not of zeros


def test_a_compiled_library_without_the_loops_functions_leaves_the_python_loops_to_run():
    """A stale build, or a platform that exports only a module's init, is no library to call."""
    from evopolctl.sim import native

    assert native.extension("evopolctl.gait._leg_com", "closed_loop_set") is None
    assert native.extension("evopolctl.sim._closed_loop", "closed_loop_set", "closed_loop_control") is not None
