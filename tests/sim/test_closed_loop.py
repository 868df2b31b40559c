"""The closed loop in MuJoCo's control callback (evopolctl/sim/controller.py, ClosedLoop): its C
twin (_closed_loop.c) computes what the Python code does, it is built where evopolctl is
installed, and it leaves MuJoCo's callback as it found it."""

from unittest import mock

import mujoco
import numpy as np
import pytest

import evopolctl.sim.controller as controller
from evopolctl.execution import RolloutStatus
from evopolctl.gait.params import GaitParams
from evopolctl.gait.pattern import plan_gait
from evopolctl.sim.executor import MujocoExecutor
from evopolctl.sim.params import SimParams


@pytest.fixture(scope="module")
def short_gait():
    """One measured walk cycle after the shortened waits: every phase of Table 1, in 4.8 s."""
    return plan_gait(GaitParams(wait_1=0.2, initialization=1.0, wait_2=0.3, n_cycles=1))


def run(gait, params: SimParams, compiled: bool):
    native = controller._native() if compiled else None
    with mock.patch.object(controller, "_native", lambda: native):
        return MujocoExecutor(params).run(gait)


def test_the_compiled_closed_loop_is_built_where_evopolctl_is_installed():
    """setup.py builds it (optional=True hides a failed build: this test does not)."""
    assert controller._native() is not None


@pytest.mark.parametrize("settings", [
    {"controller": "coman", "kp": 50.0, "kd": 4.08},
    # every branch of the C code: measured spring compensation, no friction compensation, the
    # drives' load-dependent friction
    {"controller": "coman", "kp": 50.0, "kd": 4.08, "spring_compensation": "measured",
     "spring_compensation_gain": 0.5, "friction_compensation": False, "joint_friction_load": 0.1},
    {"controller": "ideal", "joint_friction_load": 0.2},
])
def test_the_compiled_closed_loop_computes_what_the_python_one_does(short_gait, settings):
    params = SimParams(**settings)
    c, py = run(short_gait, params, compiled=True), run(short_gait, params, compiled=False)
    assert c.metrics["execution"] == py.metrics["execution"]
    assert c.status is py.status is RolloutStatus.OK
    for name in ("link_angle", "motor_angle", "current", "com"):
        np.testing.assert_allclose(c.traces[name], py.traces[name], rtol=0, atol=1e-9, err_msg=name)
    assert c.metrics["energy_per_cycle"] == pytest.approx(py.metrics["energy_per_cycle"], rel=1e-9)


def test_the_closed_loop_acts_each_branch_changes_the_walk(short_gait):
    """The comparison above would pass for a C loop that did nothing in both: it does not."""
    servo = {"kp": 50.0, "kd": 4.08}
    base = run(short_gait, SimParams(controller="coman", **servo), compiled=True).metrics["energy_per_cycle"]
    for change in ({"dcm_gain": 100.0, "attitude_gain": 20.0}, {"friction_compensation": False},
                   {"spring_compensation": "measured", "spring_compensation_gain": 0.5}, {"joint_friction_load": 0.2}):
        params = SimParams(controller="coman", **servo, **change)
        energy = run(short_gait, params, compiled=True).metrics["energy_per_cycle"]
        assert abs(energy - base) > 1e-3 * base, change


def test_a_closed_loop_rollout_leaves_no_control_callback_behind_even_when_it_diverges(short_gait):
    # 1e9 Nm/rad at a 1 ms step diverges at once (tests/sim/test_coman_controller.py)
    params = SimParams(controller="coman", spring_stiffness=2000.0)
    stiff = params.model_copy(update={"spring_stiffness": 1e9})
    out = MujocoExecutor(stiff).run(short_gait)
    assert out.reason.startswith("simulation diverged")
    assert mujoco.get_mjcb_control() is None
    assert MujocoExecutor(params).run(short_gait).status is RolloutStatus.OK
    assert mujoco.get_mjcb_control() is None
