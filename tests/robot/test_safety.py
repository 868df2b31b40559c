"""Safety checks before upload; a rejected pattern never reaches the bridge."""

import dataclasses

import numpy as np
import pytest

from evopolctl.coman import SEA_DEFLECTION_LIMIT
from evopolctl.gait.com_height import policy_from_knots
from evopolctl.gait.params import GaitParams
from evopolctl.gait.pattern import plan_gait
from evopolctl.robot.client.safety import SafetyCheck, SafetyLimits, cart_table_zmp, check_pattern
from evopolctl.execution import RolloutStatus

from tests.robot.conftest import robot_executor

pytestmark = pytest.mark.exclusive  # wall-clock timing (heartbeats, stops within a second)

SHORT = dict(wait_1=0.2, initialization=0.3, wait_2=0.5, wait_end=0.3, n_cycles=1)


@pytest.fixture(scope="module")
def deflecting_pattern():
    """Long steps, deep and bouncing CoM: inverse dynamics predicts 12.61 deg on the right knee spring."""
    return plan_gait(GaitParams(**SHORT, step_length=0.09, height_min=0.265),
                     policy_from_knots([0.15, 0.85, 0.15, 0.85, 0.15, 0.85, 0.15]))


def test_the_nominal_gait_passes_every_check(short_pattern):
    report = check_pattern(short_pattern)
    assert report.ok and report.reason is None
    assert report.figures["zmp_outside_samples"] == 0
    assert max(report.figures["max_predicted_deflection_deg"].values()) < np.rad2deg(SEA_DEFLECTION_LIMIT) / 2


def test_the_cart_table_zmp_of_the_com_motion_is_the_generators_reference(short_pattern):
    """Within 1 um: the check differentiates p_z numerically, the generator analytically."""
    np.testing.assert_allclose(cart_table_zmp(short_pattern), short_pattern.zmp_ref[1:-1], atol=1e-6)


def test_the_default_deflection_limit_is_the_11_25_deg_mechanical_stop():
    assert SafetyLimits().deflection_limit == SEA_DEFLECTION_LIMIT == pytest.approx(np.deg2rad(11.25))


def _shifted(pattern, field: str, rows: slice, cols, delta: float):
    a = getattr(pattern, field).copy()
    a[rows, cols] += delta
    return dataclasses.replace(pattern, **{field: a})


@pytest.mark.parametrize("check, make, words", [
    # the CoM swings 8 cm sideways within 50 ms: its ZMP leaves the sole
    (SafetyCheck.ZMP, lambda p: _shifted(p, "com", slice(3000, 3050), 1, 0.08), "support polygon"),
    (SafetyCheck.JOINTS, lambda p: _shifted(p, "joints", slice(2000, 2400), 3, 2.0), "l_knee"),
    # a 0.02 rad step in one sample is 20 rad/s
    (SafetyCheck.VELOCITY, lambda p: _shifted(p, "joints", slice(2500, None), 6, 0.02), "r_hip_pitch"),
    (SafetyCheck.COM_HEIGHT, lambda p: _shifted(p, "com", slice(None), 2, 0.03), "outside [0.26, 0.35] m"),
])
def test_each_check_rejects_its_violation_with_the_sample_named(short_pattern, check, make, words):
    report = check_pattern(make(short_pattern))
    assert not report.ok
    assert check in {v.check for v in report.violations}
    message = next(v.message for v in report.violations if v.check is check)
    assert words in message and "t = " in message


def test_a_predicted_spring_deflection_past_11_25_deg_is_rejected(deflecting_pattern):
    report = check_pattern(deflecting_pattern)
    assert [v.check for v in report.violations] == [SafetyCheck.DEFLECTION]
    assert "r_knee spring predicted up to 12.61 deg" in report.reason and "over the limit 11.25 deg from t = " in report.reason


def test_a_rejected_pattern_never_reaches_the_bridge(bridge, deflecting_pattern, short_pattern):
    server = bridge()
    ex = robot_executor(server)
    out = ex.run(deflecting_pattern)
    assert out.status is RolloutStatus.FAILED and out.traces == {}
    assert out.reason.startswith("unsafe: deflection: r_knee spring predicted up to 12.61 deg")
    assert out.metrics["rejected"] is True and out.metrics["rejected_by"] == "safety"
    assert out.metrics["execution"]["safety"]["violations"][0]["check"] == "deflection"
    # the emulator's log: not even a connection was made
    assert [e.event for e in server.events] == ["listening"]
    # and a safe pattern after it goes through, the only upload the bridge ever saw
    assert ex.run(short_pattern).status is RolloutStatus.OK
    assert len(server.events_of("upload")) == 1
