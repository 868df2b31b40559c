"""Linear modes of the standing robot, from MuJoCo's finite-difference transition matrix.

The robot stands still in a gait's standing posture (:func:`evopolctl.sim.resonance.standing`,
the drives holding it as in a rollout) and settles; ``mjd_transitionFD`` then gives the
discrete-time transition x' = A x of the state x = (dq, qvel) at the controls that hold it,
contacts included. Each complex eigenvalue pair lambda of A is a mode with continuous pole
s = ln(lambda) / dt: frequency |Im s| / 2 pi, damping ratio -Re s / |s|. The mode's shape
(the position part of its eigenvector) moves the centre of mass by J_com dq: the mode is
labelled by the direction the CoM moves most (fore-aft: the sagittal sway; lateral; vertical),
or ``internal`` when the CoM barely moves (a leg swinging against the other).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from evopolctl.errors import BadInput
from evopolctl.sim.params import Controller, SimParams
from evopolctl.sim.resonance import Direction, standing

if TYPE_CHECKING:
    from evopolctl.gait.pattern import GaitPattern

#: A mode whose CoM moves less than this (m per unit of its largest coordinate) is internal.
INTERNAL_COM_RATIO = 0.01
#: Modes are reported up to this frequency, Hz (above it: drive and contact dynamics).
MAX_FREQUENCY_HZ = 60.0
#: Poles slower than this, Hz, are drift (the free floating base on friction), not modes.
MIN_FREQUENCY_HZ = 0.05


@dataclass(frozen=True)
class Mode:
    """One underdamped linear mode.

    Attributes
    ----------
    frequency_hz : float
        Damped frequency |Im s| / 2 pi, Hz.
    damping_ratio : float
        -Re s / |s| (0: undamped, 1: critical).
    label : str
        ``fore-aft``, ``lateral``, ``vertical`` (the CoM's main direction) or ``internal``.
    com_direction : tuple of float
        |J_com dq| along x, y, z, scaled to a largest entry of 1.
    com_ratio : float
        CoM motion per unit of the mode's largest coordinate, m/rad (or m/m).
    dominant_joint : str
        The joint (MuJoCo name) that moves most in the mode, the floating base left out.
    """

    frequency_hz: float
    damping_ratio: float
    label: str
    com_direction: tuple[float, float, float]
    com_ratio: float
    dominant_joint: str

    def as_dict(self) -> dict:
        return {"frequency_hz": self.frequency_hz, "damping_ratio": self.damping_ratio, "label": self.label,
                "com_direction": list(self.com_direction), "com_ratio": self.com_ratio,
                "dominant_joint": self.dominant_joint}


def standing_modes(pattern: GaitPattern, params: SimParams | None = None, settle: float = 3.0,
                   eps: float = 1e-6) -> list[Mode]:
    """The underdamped modes of the robot standing in ``pattern``'s standing posture, by frequency.

    Parameters
    ----------
    pattern : GaitPattern
        Supplies the standing posture.
    params : SimParams, optional
        Model, gains, springs.
    settle : float
        Simulated standing before the linearisation, s (the feed-forward's residue dies out).
    eps : float
        Finite-difference step of ``mjd_transitionFD`` (centred).
    """
    p = params or SimParams()
    if p.controller is Controller.COMAN:
        raise BadInput("sim modes linearises MuJoCo's own dynamics, and the coman controller's balance loop "
                       "runs outside them: its modes would be the ideal controller's; shake the robot under "
                       "it with `evopolctl sim resonance` instead")
    stand = standing(pattern, p)
    m = stand.cm.model
    d = mujoco.MjData(m)
    d.qpos[:] = stand.qpos
    d.ctrl[:] = stand.ctrl
    mujoco.mj_forward(m, d)
    for _ in range(int(round(settle / m.opt.timestep))):
        mujoco.mj_step(m, d)
    n = 2 * m.nv + m.na
    a = np.zeros((n, n))
    mujoco.mjd_transitionFD(m, d, eps, True, a, None, None, None)
    jac = np.zeros((3, m.nv))
    mujoco.mj_jacSubtreeCom(m, d, jac, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "waist"))
    dof_joint = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in m.dof_jntid]
    joints = m.jnt_type[m.dof_jntid] != mujoco.mjtJoint.mjJNT_FREE
    eigenvalues, vectors = np.linalg.eig(a)
    poles = np.log(eigenvalues.astype(complex)) / m.opt.timestep
    modes = []
    for s, v in zip(poles, vectors.T):
        f = s.imag / (2 * np.pi)
        if not MIN_FREQUENCY_HZ < f <= MAX_FREQUENCY_HZ:  # one of each conjugate pair, in the band
            continue
        shape = np.abs(v[: m.nv])
        com = np.abs(jac @ v[: m.nv])
        ratio = float(com.max() / shape.max())
        label = [d.value for d in (Direction.FORE_AFT, Direction.LATERAL, Direction.VERTICAL)][int(np.argmax(com))]
        modes.append(Mode(frequency_hz=float(f), damping_ratio=float(-s.real / abs(s)),
                          label=label if ratio >= INTERNAL_COM_RATIO else "internal",
                          com_direction=tuple((com / com.max()).round(4).tolist()), com_ratio=ratio,
                          dominant_joint=dof_joint[int(np.argmax(np.where(joints, shape, 0.0)))]))
    return sorted(modes, key=lambda mode: mode.frequency_hz)
