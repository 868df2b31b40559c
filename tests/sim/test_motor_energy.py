"""DC-motor electrical model and the energy metric (eqs. 3 and 4) with its three variants."""

import numpy as np
import pytest

from evopolctl.coman import DRIVE, JOINT_NAMES, SAGITTAL_JOINTS
from evopolctl.energy import EnergyVariant, drive_energy, energy_totals, walking_energy
from evopolctl.errors import BadInput
from evopolctl.sim import motor


def test_drive_held_at_constant_current_uses_r_i_squared_t():
    dt, n, current = 0.001, 2500, 3.0  # 2.5 s at 3 A, stalled (rotor speed 0)
    i = np.full((n, 1), current)
    u = motor.voltage(i, np.zeros((n, 1)))
    energy = drive_energy(motor.power(i, u), dt)
    assert energy[0] == pytest.approx(DRIVE.resistance * current**2 * n * dt, rel=1e-12)


def test_power_is_joule_loss_plus_rotor_power_for_any_torque_and_speed():
    rng = np.random.default_rng(1)
    tau, omega = rng.normal(0, 0.05, 1000), rng.normal(0, 100, 1000)
    i = motor.current(tau)
    p = motor.power(i, motor.voltage(i, omega))
    np.testing.assert_allclose(p, motor.joule_loss(i) + tau * omega, rtol=1e-12, atol=1e-12)


def test_regeneration_variants_are_ordered_ideal_shared_bus_no_regeneration():
    rng = np.random.default_rng(2)
    p = rng.normal(0.5, 3.0, size=(5000, 6))  # drives that often regenerate
    e = energy_totals(p, 0.001)
    assert e[EnergyVariant.IDEAL] < e[EnergyVariant.SHARED_BUS] < e[EnergyVariant.NO_REGENERATION]
    assert e[EnergyVariant.IDEAL] == pytest.approx(p.sum() * 0.001)


def test_variants_agree_when_no_drive_regenerates():
    p = np.abs(np.random.default_rng(3).normal(size=(100, 6)))
    e = energy_totals(p, 0.01)
    assert e[EnergyVariant.IDEAL] == pytest.approx(e[EnergyVariant.NO_REGENERATION])
    assert e[EnergyVariant.IDEAL] == pytest.approx(e[EnergyVariant.SHARED_BUS])


def test_walking_energy_sums_sagittal_joints_in_the_window_per_cycle():
    n, dt = 4000, 0.001
    current = np.zeros((n, 12))
    voltage = np.zeros((n, 12))
    cols = [JOINT_NAMES.index(j) for j in SAGITTAL_JOINTS]
    current[:, cols], voltage[:, cols] = 2.0, 1.0  # 2 W per sagittal drive
    current[:, JOINT_NAMES.index("l_hip_roll")], voltage[:, JOINT_NAMES.index("l_hip_roll")] = 5.0, 5.0
    measured = np.zeros(n, dtype=bool)
    measured[1000:3000] = True  # 2 s
    e = walking_energy(current, voltage, dt, measured, 4, JOINT_NAMES)
    assert e.per_cycle == pytest.approx(6 * 2.0 * 2.0 / 4)  # hip roll is outside the metric
    assert e.by_joint["l_hip_roll"] == pytest.approx(25.0 * 2.0 / 4)
    assert e.variant is EnergyVariant.NO_REGENERATION


def test_walking_energy_refuses_a_mask_of_the_wrong_length():
    with pytest.raises(BadInput, match="mask"):
        walking_energy(np.zeros((10, 12)), np.zeros((10, 12)), 0.001, np.ones(9, bool), 4, JOINT_NAMES)
