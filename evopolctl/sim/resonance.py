"""Resonances of the standing model: shake the waist, find the peak of the response.

The robot stands in a gait's standing posture (the end of Wait 2, at the nominal height) with
static references and feed-forward (:func:`standing`); a force on the waist along one
:class:`Direction` (vertical, fore-aft or lateral) follows a logarithmic chirp and the CoM is
recorded along it. The frequency response H(f) = X(f) / F(f) (ratio of the two spectra over the
chirp) peaks at that direction's resonance. The paper (section 6.2) reports 0.925 to 1.04 Hz
for the real COMAN; docs/coman-model.md discusses what this model gives, and
:mod:`evopolctl.sim.modes` finds every mode at once from a linearisation.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass
from enum import Enum
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from evopolctl.coman import DRIVE, RESONANCE_BAND_HZ
from evopolctl.errors import BadInput
from evopolctl.sim.executor import initial_state, prepare, simulate
from evopolctl.sim.feedforward import inverse_dynamics
from evopolctl.sim.mjcf import SHAKER_ACTUATOR
from evopolctl.sim.model import ComanModel, load_model
from evopolctl.sim.params import Controller, SimParams

if TYPE_CHECKING:
    from evopolctl.gait.pattern import GaitPattern


class Direction(str, Enum):
    """Axis of a shake test, in the world frame (the robot walks along +x)."""

    VERTICAL = "vertical"
    FORE_AFT = "fore-aft"
    LATERAL = "lateral"

    @property
    def axis(self) -> int:
        return {Direction.FORE_AFT: 0, Direction.LATERAL: 1, Direction.VERTICAL: 2}[self]


@dataclass(frozen=True)
class Resonance:
    """Result of a shake test.

    Attributes
    ----------
    direction : Direction
    frequency_hz : float
        Peak of the CoM's response along ``direction``, Hz.
    frequencies : ndarray, shape (m,)
        Hz, the chirp's band.
    gain : ndarray, shape (m,)
        |X / F| there, m/N.
    com_height : float
        CoM height of the standing posture, m.
    max_deflection_deg : float
        Largest SEA deflection during the chirp, deg.
    """

    direction: Direction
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
    """Logarithmic chirp from ``f0`` to ``f1`` Hz over ``t[0]..t[-1]``, amplitude in N."""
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


@dataclass(frozen=True)
class Standing:
    """The robot standing still in a gait's standing posture.

    Attributes
    ----------
    cm : ComanModel
    ctrl : ndarray, shape (nu,)
        Drive inputs that hold the posture (motor angles with the spring feed-forward, the
        inverse-dynamics torque); the shaker's input is zero.
    qpos : ndarray, shape (nq,)
        The planned configuration (springs at their predicted static deflection).
    waist_z : float
        Planned waist height, m.
    """

    cm: ComanModel
    ctrl: np.ndarray
    qpos: np.ndarray
    waist_z: float


def standing(pattern: GaitPattern, params: SimParams) -> Standing:
    """The standing posture of ``pattern`` (:func:`standing_sample`) and the inputs that hold it."""
    cm = load_model(params)
    i = standing_sample(pattern)
    ref = inverse_dynamics(
        cm,
        np.repeat(pattern.waist[i : i + 1], 3, axis=0),
        np.repeat(pattern.joints[i : i + 1], 3, axis=0),
        np.ones((3, 2), dtype=bool),
        np.repeat(pattern.zmp_ref[i : i + 1], 3, axis=0),
        cm.timestep,
    )
    ctrl = np.zeros(cm.model.nu)
    ctrl[cm.ctrl_pos] = DRIVE.gear_ratio * ref.motor_angle[1]
    ctrl[cm.ctrl_ff] = ref.motor_torque[1] / DRIVE.gear_ratio
    return Standing(cm=cm, ctrl=ctrl, qpos=ref.qpos[1], waist_z=float(pattern.waist[i, 2]))


def _shaken(cm: ComanModel, direction: Direction) -> ComanModel:
    """A copy of the model whose waist shaker pushes along ``direction`` (the cached one stays)."""
    m = copy.copy(cm.model)
    gear = np.zeros(6)
    gear[direction.axis] = 1.0
    m.actuator_gear[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, SHAKER_ACTUATOR)] = gear
    return dataclasses.replace(cm, model=m)


def resonance(
    pattern: GaitPattern,
    params: SimParams | None = None,
    direction: Direction = Direction.VERTICAL,
    force: float = 10.0,
    band: tuple[float, float] = (0.3, 20.0),
    duration: float = 30.0,
    settle: float = 2.0,
) -> Resonance:
    """Shake the standing robot along ``direction``; the frequency of the response's peak.

    Parameters
    ----------
    pattern : GaitPattern
        Supplies the standing posture (:func:`standing_sample`).
    params : SimParams, optional
        Model and gains.
    direction : Direction
        Axis of the force on the waist and of the CoM response.
    force : float
        Amplitude of the force on the waist, N.
    band : (float, float)
        Chirp from, to, Hz (the peak is searched inside it, away from its ends).
    duration : float
        Length of the chirp, s.
    settle : float
        Standing still before the chirp, s.
    """
    p = params or SimParams()
    stand = standing(pattern, p)
    cm = _shaken(stand.cm, direction)
    dt = cm.timestep
    n = int(round((settle + duration) / dt))
    t = np.arange(n) * dt
    chirping = t >= settle
    shake = chirp(t[chirping], band[0], band[1], force)
    if p.controller is Controller.COMAN:  # the closed loop holds the posture; the shaker is one more input
        i = standing_sample(pattern)
        drive = prepare(cm, np.repeat(pattern.waist[i:i + 1], n, axis=0), np.repeat(pattern.joints[i:i + 1], n, axis=0),
                        np.ones((n, 2), dtype=bool), np.repeat(pattern.zmp_ref[i:i + 1], n, axis=0), p)
        ctrl = drive.inputs.controls(0, n).copy()
        ctrl[chirping, cm.ctrl_shaker] = shake
        inputs, state0 = dataclasses.replace(drive.inputs, controls=lambda start, stop: ctrl[start:stop]), drive.state0
    else:
        ctrl = np.tile(stand.ctrl, (n, 1))
        ctrl[chirping, cm.ctrl_shaker] = shake
        inputs, state0 = ctrl, initial_state(cm, stand.qpos)
    qpos, sensors, reason = simulate(cm, state0, inputs, np.full(n, stand.waist_z), p)
    if reason is not None:
        raise BadInput(f"resonance test ({direction.value}): the standing robot {reason}; lower the force")
    x = sensors[chirping, cm.sensor_com + direction.axis]
    win = np.hanning(x.size)
    freq = np.fft.rfftfreq(x.size, dt)
    h = np.abs(np.fft.rfft((x - x.mean()) * win) / np.fft.rfft(ctrl[chirping, cm.ctrl_shaker] * win))
    inside = (freq >= band[0] * 1.5) & (freq <= band[1] / 1.5)  # the chirp's ends are not steady
    freq, h = freq[inside], h[inside]
    smooth = np.convolve(h, np.ones(5) / 5, mode="same")
    return Resonance(
        direction=direction,
        frequency_hz=float(freq[np.argmax(smooth)]),
        frequencies=freq,
        gain=h,
        com_height=float(sensors[0, cm.sensor_com + 2]),
        max_deflection_deg=float(np.rad2deg(np.abs(cm.deflections(qpos)).max())),
    )
