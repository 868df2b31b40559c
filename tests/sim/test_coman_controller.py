"""The ``coman`` controller (evopolctl/sim/controller.py): it walks where the ideal one cannot,
on what a real robot measures, and lets the springs act; a diverged simulation is never a walk."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

from evopolctl.coman import SEA_JOINTS
from evopolctl.config import load_experiment
from evopolctl.execution import RolloutStatus
from evopolctl.gait.params import GaitParams
from evopolctl.gait.pattern import plan_gait
from evopolctl.sim.controller import nominal_model
from evopolctl.sim.executor import MujocoExecutor
from evopolctl.sim.model import load_model
from evopolctl.policy import SplinePolicy
from evopolctl.sim.params import Controller, SimParams
from evopolctl.tasks import make_task

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def default_gait():
    """The default gait (GaitParams()): Table 1's phases, 4 measured walk cycles."""
    return plan_gait(GaitParams())


def servo(kp: float) -> dict:
    """kp with kd scaled to keep the servo's damping ratio (kd ~ sqrt(kp): 10 at 300 Nm/rad)."""
    return {"kp": kp, "kd": 10.0 * np.sqrt(kp / 300.0)}


@pytest.mark.slow
@pytest.mark.parametrize("kp", [50.0, 100.0, 300.0])
@pytest.mark.parametrize("stiffness", [156.0, 2000.0])
def test_the_default_gait_walks_its_four_cycles_under_coman_at_kp_50_100_300_on_both_robots(default_gait, kp,
                                                                                              stiffness):
    out = MujocoExecutor(SimParams(controller="coman", spring_stiffness=stiffness, **servo(kp))).run(default_gait)
    assert out.status is RolloutStatus.OK, out.reason
    assert out.metrics["n_cycles"] == 4


@pytest.mark.slow
@pytest.mark.parametrize("kp", [50.0, 300.0])
def test_on_the_stiff_robot_under_coman_the_measured_zmp_stays_in_the_planned_support_polygon(default_gait, kp):
    """At 156 Nm/rad it does not always (0.86 to 0.99 of the supported samples, docs/coman-model.md):
    the sagging legs land the feet off their planned footholds and the soft ankles tilt them."""
    out = MujocoExecutor(SimParams(controller="coman", spring_stiffness=2000.0, **servo(kp))).run(default_gait)
    assert out.metrics["zmp_inside_fraction"] >= 0.98


@pytest.mark.slow
def test_the_ideal_controller_falls_at_kp_50_where_coman_walks(default_gait):
    """Nothing closes the balance loop under ``ideal``: a compliant servo tips the robot over."""
    out = MujocoExecutor(SimParams(controller="ideal", **servo(50.0))).run(default_gait)
    assert out.status is RolloutStatus.FAILED and out.reason.startswith("fell")


@pytest.mark.slow
def test_under_coman_the_link_motion_depends_on_the_spring_stiffness_and_under_ideal_it_does_not(default_gait):
    knees = [i for i, name in enumerate(default_gait.joint_names) if name.endswith("knee")]
    measured = default_gait.measured
    rms = {}
    for controller in Controller:
        links = [MujocoExecutor(SimParams(controller=controller, spring_stiffness=k)).run(default_gait)
                 .traces["link_angle"][measured][:, knees] for k in (156.0, 2000.0)]
        rms[controller] = float(np.rad2deg(np.sqrt(np.mean((links[0] - links[1]) ** 2))))
    # ideal: the plant's exact torques and deflections fed forward, the links follow the plan
    assert rms[Controller.IDEAL] < 0.2, rms
    # coman: the soft robot's knees sag and swing differently, by degrees
    assert rms[Controller.COMAN] > 1.0, rms


@pytest.mark.slow
def test_a_rollout_records_the_controller_that_ran_it(default_gait):
    for controller in Controller:
        out = MujocoExecutor(SimParams(controller=controller)).run(default_gait)
        assert out.metrics["execution"]["controller"] == controller.value


@pytest.mark.parametrize("controller", list(Controller))
def test_a_diverged_simulation_is_a_failed_rollout_not_a_walk(controller):
    """MuJoCo resets a diverged state to the model's default pose and goes on without raising:
    the rollout must end there, failed, rather than be measured as a walk of the reset robot."""
    pattern = plan_gait(GaitParams(wait_1=0.2, initialization=0.3, wait_2=0.5, wait_end=0.3, n_cycles=1))
    # far past the stable stiffness at a 1 ms step (SimParams refuses it; model_copy does not validate)
    params = SimParams(controller=controller).model_copy(update={"spring_stiffness": 1e9})
    out = MujocoExecutor(params).run(pattern)
    assert out.status is RolloutStatus.FAILED
    assert out.reason.startswith("simulation diverged"), out.reason
    assert out.traces["t"].size < pattern.n


def test_the_nominal_model_keeps_every_com_and_is_off_in_its_torques_by_the_model_error(default_gait):
    cm = load_model(SimParams())
    nominal = nominal_model(cm, 0.1)
    qpos = cm.qpos_from(default_gait.waist[:1], default_gait.joints[:1], np.zeros((1, len(SEA_JOINTS))))[0]
    frc = []
    for model in (cm.inverse_model, nominal.inverse_model):
        d = mujoco.MjData(model)
        d.qpos[:] = qpos
        mujoco.mj_inverse(model, d)  # at rest: gravity alone
        frc.append(d.qfrc_inverse.copy())
        com = d.subtree_com[1].copy()
        if model is cm.inverse_model:
            plant_com = com
    np.testing.assert_allclose(com, plant_com, atol=1e-12)
    np.testing.assert_allclose(frc[1], 1.1 * frc[0], rtol=1e-9, atol=1e-9)
    assert nominal_model(cm, 0.0) is cm


@pytest.mark.slow
def test_the_zmp_rule_on_the_measured_feet_passes_a_compliant_walk_whose_feet_land_off_their_plan():
    """Under coman the 156 Nm/rad robot at kp 100 puts its feet down centimetres off the planned
    footholds: its ZMP stays on its own feet, not on the planned ones."""
    experiment = load_experiment(REPO / "runs" / "walking-sim.toml")
    task = experiment.task
    sim = task.sim.model_copy(update={"controller": Controller.COMAN, **servo(100.0)})
    policy = (SplinePolicy(np.full(4, task.gait.nominal_value), cyclic=True),)
    judged = {}
    for polygon in ("planned", "measured"):
        judged[polygon] = make_task(experiment.model_copy(update={"task": task.model_copy(update={
            "sim": sim, "zmp_polygon": polygon})})).evaluate(policy)
    planned, measured = judged["planned"], judged["measured"]
    assert planned.status is RolloutStatus.FAILED and "(planned feet)" in planned.reason
    assert planned.metrics["zmp_inside_fraction"] < 0.98 <= planned.metrics["zmp_inside_fraction_measured_feet"]
    assert measured.status is RolloutStatus.OK and measured.metrics["energy_per_cycle"] > 0


@pytest.mark.slow
def test_under_ideal_the_measured_feet_are_the_planned_ones(default_gait):
    m = MujocoExecutor(SimParams()).run(default_gait).metrics
    assert m["zmp_inside_fraction_measured_feet"] == pytest.approx(m["zmp_inside_fraction"], abs=1e-3)


@pytest.mark.slow
@pytest.mark.parametrize("controller", list(Controller))
def test_load_dependent_friction_costs_energy_under_either_controller_and_leaves_the_cached_model(default_gait,
                                                                                                 controller):
    cm = load_model(SimParams())
    friction = cm.model.dof_frictionloss.copy()
    energy = {mu: MujocoExecutor(SimParams(controller=controller, joint_friction_load=mu)).run(default_gait)
              .metrics["energy_per_cycle"] for mu in (0.0, 0.1)}
    assert energy[0.1] > energy[0.0]
    np.testing.assert_array_equal(cm.model.dof_frictionloss, friction)
