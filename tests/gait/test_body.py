"""The planner's compiled leg IK and whole-body CoM (evopolctl/gait/_leg_com.c): built where
evopolctl is installed, and the same numbers as the numpy it stands in for, to the bit."""

import dataclasses
from unittest import mock

import numpy as np
import pytest

import evopolctl.gait.body as body
from evopolctl.errors import GaitError
from evopolctl.gait.body import LOWER_BODY, mass_model
from evopolctl.gait.pattern import plan_gait


def numpy_only():
    return mock.patch.object(body, "_native", lambda: None)


def test_the_compiled_leg_com_is_built_where_evopolctl_is_installed():
    """setup.py builds it (optional=True hides a failed build: this test does not)."""
    assert body._native() is not None


@pytest.mark.parametrize("mass", [LOWER_BODY, mass_model(payload_mass=2.0, payload_height=0.25)], ids=["lower body", "payload"])
def test_the_compiled_leg_com_plans_the_gait_numpy_plans_to_the_bit(short_params, wavy_policy, mass):
    compiled = plan_gait(short_params, wavy_policy, mass)
    with numpy_only():
        reference = plan_gait(short_params, wavy_policy, mass)
    for f in dataclasses.fields(compiled):
        a, b = getattr(compiled, f.name), getattr(reference, f.name)
        if isinstance(a, np.ndarray):
            assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), f.name
    assert not np.array_equal(compiled.waist, plan_gait(short_params, None, mass).waist)  # the policy acts


def test_a_pose_out_of_reach_is_refused_with_the_same_words_by_both():
    waist = np.array([[0.0, 0.0, 0.4], [0.0, 0.0, 0.9]])  # the second: the hips far above the feet
    feet = (np.array([[0.0, 0.0726, 0.0]] * 2), np.array([[0.0, -0.0726, 0.0]] * 2))
    t = np.array([0.0, 0.25])
    with pytest.raises(GaitError) as compiled:
        body._com_and_trig(LOWER_BODY, waist, feet, 0.1, t)
    with numpy_only(), pytest.raises(GaitError) as reference:
        body._com_and_trig(LOWER_BODY, waist, feet, 0.1, t)
    assert str(compiled.value) == str(reference.value)
    assert "ankle out of reach" in str(compiled.value) and "0.25" in str(compiled.value)
