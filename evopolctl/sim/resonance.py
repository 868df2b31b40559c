"""Vertical resonance of the standing model: shake the waist, find the peak of the response.

The robot stands in a gait's standing posture (the end of Wait 2, at the nominal height) with
static references and feed-forward; a vertical force on the waist sweeps a logarithmic chirp
and the CoM height is recorded. The frequency response H(f) = Z(f) / F(f) (ratio of the two
spectra over the sweep) peaks at the vertical resonance. The paper (section 6.2) reports
0.925 to 1.04 Hz for the real COMAN; docs/coman-model.md discusses what this model gives.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from evopolctl.coman import DRIVE, RESONANCE_BAND_HZ
from evopolctl.errors import BadInput
from evopolctl.sim.executor import initial_state, simulate
from evopolctl.sim.feedforward import inverse_dynamics
from evopolctl.sim.model import load_model
from evopolctl.sim.params import SimParams

if TYPE_CHECKING:
    from evopolctl.gait.pattern import GaitPattern


@dataclass(frozen=True)
class Resonance:
    """Result of a vertical shake test.

    Attributes
    ----------
    frequency_hz : float
        Peak of the CoM-height response, Hz.
    frequencies : ndarray, shape (m,)
        Hz, the sweep's band.
    gain : ndarray, shape (m,)
        |Z / F| there, m/N.
    com_height : float
        CoM height of the standing posture, m.
    max_deflection_deg : float
        Largest SEA deflection during the sweep, deg.
    """

    frequency_hz: float
    frequencies: np.ndarray
    gain: np.ndarray
    com_height: float
    max_deflection_deg: float

    @property
    def in_paper_band(self) -> bool:
        lo, hi = RESONANCE_BAND_HZ
        return lo <= self.frequency_hz <= hi


def chirp(t: np.ndarray, f0: float, f1: float, amplitude: float) -> np.ndarray:
    """Logarithmic sweep from ``f0`` to ``f1`` Hz over ``t[0]..t[-1]``, amplitude in N."""
    span = t[-1] - t[0]
    k = (f1 / f0) ** (1.0 / span)
    return amplitude * np.sin(2 * np.pi * f0 * (k ** (t - t[0]) - 1.0) / np.log(k))


def standing_sample(pattern: GaitPattern) -> int:
    """Index of the last sample of Wait 2 (standing at the nominal height)."""
    from evopolctl.gait.phases import Phase

    idx = np.flatnonzero(pattern.phase == Phase.WAIT_2)
    if idx.size == 0:
        raise BadInput("gait.wait_2: the resonance test stands in Wait 2; it must last longer than 0 s")
    return int(idx[-1])


def vertical_resonance(
    pattern: GaitPattern,
    params: SimParams | None = None,
    force: float = 10.0,
    band: tuple[float, float] = (0.3, 20.0),
    duration: float = 30.0,
    settle: float = 2.0,
) -> Resonance:
    """Shake the standing robot vertically and return the frequency of the response's peak.

    Parameters
    ----------
    pattern : GaitPattern
        Supplies the standing posture (:func:`standing_sample`).
    params : SimParams, optional
        Model and gains.
    force : float
        Amplitude of the vertical force on the waist, N.
    band : (float, float)
        Sweep from, to, Hz (the peak is searched inside it, away from its ends).
    duration : float
        Length of the sweep, s.
    settle : float
        Standing still before the sweep, s.
    """
    p = params or SimParams()
    cm = load_model(p)
    dt = cm.timestep
    i = standing_sample(pattern)
    n = int(round((settle + duration) / dt))
    ref = inverse_dynamics(
        cm,
        np.repeat(pattern.waist[i : i + 1], 3, axis=0),
        np.repeat(pattern.joints[i : i + 1], 3, axis=0),
        np.ones((3, 2), dtype=bool),
        np.repeat(pattern.zmp_ref[i : i + 1], 3, axis=0),
        dt,
    )
    ctrl = np.zeros((n, cm.model.nu))
    ctrl[:, cm.ctrl_pos] = DRIVE.gear_ratio * ref.motor_angle[1]
    ctrl[:, cm.ctrl_ff] = ref.motor_torque[1] / DRIVE.gear_ratio
    t = np.arange(n) * dt
    sweep = t >= settle
    ctrl[sweep, cm.ctrl_shaker] = chirp(t[sweep], band[0], band[1], force)
    qpos, sensors, reason = simulate(cm, initial_state(cm, ref.qpos[1]), ctrl, np.full(n, pattern.waist[i, 2]), p)
    if reason is not None:
        raise BadInput(f"resonance test: the standing robot {reason}; lower the force")
    z = sensors[sweep, cm.sensor_com + 2]
    win = np.hanning(z.size)
    freq = np.fft.rfftfreq(z.size, dt)
    h = np.abs(np.fft.rfft((z - z.mean()) * win) / np.fft.rfft(ctrl[sweep, cm.ctrl_shaker] * win))
    inside = (freq >= band[0] * 1.5) & (freq <= band[1] / 1.5)  # the sweep's ends are not steady
    freq, h = freq[inside], h[inside]
    smooth = np.convolve(h, np.ones(5) / 5, mode="same")
    return Resonance(
        frequency_hz=float(freq[np.argmax(smooth)]),
        frequencies=freq,
        gain=h,
        com_height=float(sensors[0, cm.sensor_com + 2]),
        max_deflection_deg=float(np.rad2deg(np.abs(cm.deflections(qpos)).max())),
    )
