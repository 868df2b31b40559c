"""Swing-foot trajectories: smooth lift-off and placement.

Horizontally the sole point moves with the quintic smoothstep; vertically it follows
z = 64 h u^3 with u = tau (1 - tau), which peaks at the clearance h at mid-swing. Both have
zero velocity and zero acceleration at lift-off (tau = 0) and touch-down (tau = 1), so the
foot leaves and meets the ground without an impact in the reference. A touch-down speed v
adds v T tau^3 (1 - tau) (T the swing's duration): zero with its slope and curvature at
lift-off and zero at touch-down, where the sole then comes down at v m/s, an impact.
"""

from __future__ import annotations

import numpy as np

from evopolctl.gait.smooth import quintic


def swing_trajectory(
    tau: np.ndarray, start: np.ndarray, end: np.ndarray, clearance: float, duration: float,
    touchdown_speed: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sole point of a swing foot, with its velocity and acceleration.

    Parameters
    ----------
    tau : array, shape (n,)
        Normalised swing time in [0, 1] (clipped).
    start, end : arrays, shape (n, 2) or (2,)
        Lift-off and touch-down points on the ground (x, y), m.
    clearance : float
        Peak height of the sole above the ground, m.
    duration : float or array, shape (n,)
        Swing duration, s (scales the derivatives).
    touchdown_speed : float
        Downward speed of the sole at touch-down, m/s (0: it lands at rest).

    Returns
    -------
    pos, vel, acc : arrays, shape (n, 3)
        Position m, velocity m/s, acceleration m/s^2.
    """
    tau = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    start = np.broadcast_to(np.asarray(start, dtype=float), tau.shape + (2,))
    delta = np.broadcast_to(np.asarray(end, dtype=float), tau.shape + (2,)) - start
    s, ds, dds = quintic(tau)
    u = tau * (1.0 - tau)
    du = 1.0 - 2.0 * tau
    z = 64.0 * clearance * u**3
    dz = 192.0 * clearance * u**2 * du
    ddz = 384.0 * clearance * u * (du**2 - u)
    duration = np.broadcast_to(np.asarray(duration, dtype=float), tau.shape)
    if touchdown_speed:
        vt = touchdown_speed * duration  # in units of tau
        z = z + vt * tau**3 * (1.0 - tau)
        dz = dz + vt * (3.0 * tau**2 - 4.0 * tau**3)
        ddz = ddz + vt * (6.0 * tau - 12.0 * tau**2)
    duration = duration[:, None]
    pos = np.column_stack([start + delta * s[:, None], z])
    vel = np.column_stack([delta * ds[:, None], dz]) / duration
    acc = np.column_stack([delta * dds[:, None], ddz]) / duration**2
    return pos, vel, acc
