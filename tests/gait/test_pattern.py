"""GaitPattern as built by plan_gait: fields and shapes, joint order, speed, and the gait parameters."""

import time
from pathlib import Path

import numpy as np

from evopolctl.gait.body import COM_TOLERANCE, LOWER_BODY, whole_body_com
import pytest

from evopolctl.coman import JOINT_NAMES, Side
from evopolctl.errors import ConfigError
from evopolctl.gait.ik import fk
from evopolctl.gait.params import GaitParams, gait_params_from_mapping, load_gait_params
from evopolctl.gait.pattern import plan_gait
from evopolctl.gait.phases import build_timeline

REPO = Path(__file__).resolve().parents[2]


def test_fields_and_shapes(short_params):
    g = plan_gait(short_params)
    n = g.n
    assert n == int(round(build_timeline(short_params).total / short_params.dt)) + 1
    np.testing.assert_allclose(np.diff(g.t), short_params.dt)
    for name, shape in (("com", (n, 3)), ("com_acc", (n, 3)), ("zmp_ref", (n, 2)), ("waist", (n, 3)),
                        ("foot_left", (n, 3)), ("foot_right", (n, 3)), ("contact", (n, 2)), ("foot_size", (2,)),
                        ("phase", (n,)), ("cycle", (n,)), ("measured", (n,)), ("joints", (n, 12))):
        assert getattr(g, name).shape == shape, name
    assert g.contact.dtype == bool and g.measured.dtype == bool
    assert g.joint_names == JOINT_NAMES
    # the waist puts the robot's whole-body CoM (not a point a fixed offset below it) on the plan
    np.testing.assert_allclose(whole_body_com(LOWER_BODY, g.waist, g.joints[:, :6], g.joints[:, 6:]), g.com,
                               rtol=0, atol=1e-6)
    np.testing.assert_allclose(g.foot_size, [0.20, 0.10])


def test_the_models_com_is_on_the_plan_within_com_tolerance_and_its_error_is_smooth(short_params, wavy_policy):
    # Smooth: the inverse dynamics differentiates the waist twice, and an error that jumps by
    # COM_TOLERANCE between samples 1 ms apart is an acceleration of 1e-3 m/s^2 (which moved
    # the walking energy by 0.15 %).
    for policy in (None, wavy_policy):
        g = plan_gait(short_params, policy)
        err = whole_body_com(LOWER_BODY, g.waist, g.joints[:, :6], g.joints[:, 6:]) - g.com
        assert np.abs(err).max() < COM_TOLERANCE
        assert np.abs(np.diff(err, 2, axis=0)).max() / g.dt**2 < 2e-4


def test_joints_follow_joint_names_order(short_params):
    g = plan_gait(short_params)
    left = fk(g.joints[:, [JOINT_NAMES.index(f"l_{j}") for j in ("hip_pitch", "hip_roll", "hip_yaw", "knee",
                                                                  "ankle_roll", "ankle_pitch")]], Side.LEFT, g.waist)
    assert np.abs(left.sole - g.foot_left).max() < 1e-12


def test_com_acceleration_is_the_second_difference_of_the_com(short_params, wavy_policy):
    g = plan_gait(short_params, wavy_policy)
    dd = (g.com[2:, :2] - 2 * g.com[1:-1, :2] + g.com[:-2, :2]) / g.dt**2
    assert np.abs(dd - g.com_acc[1:-1, :2]).max() < 1e-6
    assert np.abs(g.com[0, :2] - g.zmp_ref[0]).max() == 0.0  # at rest on the ZMP at both ends


def test_plan_gait_of_a_16_s_gait_at_1_ms_is_under_half_a_second(wavy_policy):
    params = GaitParams()
    plan_gait(params, wavy_policy)  # warm caches and imports
    t0 = time.perf_counter()
    g = plan_gait(params, wavy_policy)
    elapsed = time.perf_counter() - t0
    assert g.n == 15551
    assert elapsed < 0.5, elapsed  # about 0.2 s: placing the waist for the model's CoM is most of it


def test_npz_dict_has_the_cli_names(short_params):
    d = plan_gait(short_params).to_npz_dict()
    for name in ("t", "com", "zmp_ref", "foot_left", "foot_right", "contact", "foot_size", "joints", "joint_names"):
        assert isinstance(d[name], np.ndarray), name
    assert d["joint_names"].tolist() == list(JOINT_NAMES)
    assert d["joints"].shape[1] == len(JOINT_NAMES)


def test_params_forbid_unknown_fields_and_name_the_bad_one():
    with pytest.raises(ConfigError, match=r"gait\.stride_lenght: unknown field"):
        gait_params_from_mapping({"stride_lenght": 0.1}, "gait.")
    with pytest.raises(ConfigError, match=r"single_support: Input should be greater than 0"):
        gait_params_from_mapping({"single_support": 0.0})
    with pytest.raises(ConfigError, match="nominal_height"):
        gait_params_from_mapping({"nominal_height": 0.35})


def test_params_load_from_a_gait_table_or_a_bare_table(tmp_path):
    exp = tmp_path / "exp.toml"
    exp.write_text("[task]\nname = 'walking'\n\n[gait]\nn_cycles = 2\nwait_2 = 1.0\n")
    bare = tmp_path / "bare.toml"
    bare.write_text("n_cycles = 2\nwait_2 = 1.0\n")
    assert load_gait_params(exp) == load_gait_params(bare) == GaitParams(n_cycles=2, wait_2=1.0)
    exp.write_text("[gait]\nn_cycles = 0\n")
    with pytest.raises(ConfigError, match=r"exp\.toml: .*gait\.n_cycles"):
        load_gait_params(exp)
    with pytest.raises(ConfigError, match="not valid TOML"):
        bare.write_text("n_cycles = = 2")
        load_gait_params(bare)
    with pytest.raises(ConfigError, match="cannot read"):
        load_gait_params(tmp_path / "missing.toml")


def test_the_ready_example_is_the_default_gait():
    assert load_gait_params(REPO / "runs" / "gait.toml") == GaitParams()


def test_speed_is_stride_over_cycle_time():
    p = GaitParams()
    assert p.stride == pytest.approx(0.09)
    assert p.walking_speed == pytest.approx(0.09 / 1.3)
