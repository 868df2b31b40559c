"""DC-motor electrical model: current, voltage and power from rotor torque and speed.

Stateless (L/R = 0.48 ms is below the 0.5 to 1 ms step): I = tau_rotor / K_t,
U = R I + K_e omega_rotor, P = U I = R I^2 + tau_rotor omega_rotor. Pure numpy; any shapes
that broadcast.
"""

from __future__ import annotations

import numpy as np

from evopolctl.coman import DRIVE, Drive


def current(rotor_torque: np.ndarray, drive: Drive = DRIVE) -> np.ndarray:
    """Winding current, A, from the electromagnetic rotor torque, Nm."""
    return np.asarray(rotor_torque) / drive.torque_constant


def voltage(current_a: np.ndarray, rotor_speed: np.ndarray, drive: Drive = DRIVE) -> np.ndarray:
    """Terminal voltage, V, from current, A, and rotor speed, rad/s (resistive drop + back EMF)."""
    return drive.resistance * np.asarray(current_a) + drive.back_emf_constant * np.asarray(rotor_speed)


def power(current_a: np.ndarray, voltage_v: np.ndarray) -> np.ndarray:
    """Electric power into the drive, W (negative when it regenerates)."""
    return np.asarray(current_a) * np.asarray(voltage_v)


def joule_loss(current_a: np.ndarray, drive: Drive = DRIVE) -> np.ndarray:
    """Resistive loss R I^2, W."""
    return drive.resistance * np.square(current_a)
