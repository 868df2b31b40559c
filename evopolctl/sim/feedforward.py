"""Drive references for a planned motion: spring and joint-torque feed-forward.

Position PD alone lets the stance leg sag and the robot falls within seconds
(../shared/coman-facts.md), so every drive gets

- a motor-side reference q_motor = q_link + tau_link / k on the SEA joints (the spring's static
  deflection, so the link reaches its reference), and
- the joint torque of the planned motion from inverse dynamics (``mj_inverse`` without
  constraints), with the ground reaction split between the feet by the planned ZMP.

The split: the total contact wrench W about a point Q on the segment between the two sole
points (below the ankles) is found from the free joint's six equations; each supporting foot i
carries the share a_i of W (force a_i f at its sole point s_i, moment a_i m_Q), with
sum a_i = 1 and sum a_i s_i = Q (:func:`load_shares`; the stance sole point in single
support). The shares' sum about Q is W, so the free joint is balanced exactly.

MuJoCo's calls per sample (``mj_inverse``, ``mj_jac``, ``mj_kinematics``) run in C where the
extension is built (``_feedforward.c``: the same calls, so the same numbers to the bit, without
the GIL, so the physics of one chunk and the feed-forward of the next share two cores), and in
Python otherwise.
"""

from __future__ import annotations

import ctypes
import functools
from dataclasses import dataclass

import mujoco
import numpy as np

from evopolctl.coman import Side
from evopolctl.errors import GaitError
from evopolctl.sim import mjcf, native
from evopolctl.sim.model import ComanModel


@dataclass(frozen=True)
class DriveReference:
    """Per-sample references of the 12 drives, joint space, :data:`JOINT_NAMES` order.

    Attributes
    ----------
    link_angle, link_speed : ndarray, shape (n, 12)
        Planned link angles, rad, and their rates, rad/s.
    motor_angle, motor_speed : ndarray, shape (n, 12)
        Motor-side reference, rad and rad/s (link reference plus spring deflection on SEAs).
    motor_torque : ndarray, shape (n, 12)
        Torque the drive must deliver at the joint, Nm (link torque plus the rotor's inertia).
    link_torque : ndarray, shape (n, 12)
        Torque across the joint, Nm (the SEA spring carries it).
    deflection : ndarray, shape (n, 4)
        Planned spring deflections of the SEA joints, rad (:data:`SEA_JOINTS` order).
    qpos : ndarray, shape (n, nq)
        The planned full configuration (with the planned deflections).
    """

    link_angle: np.ndarray
    link_speed: np.ndarray
    motor_angle: np.ndarray
    motor_speed: np.ndarray
    motor_torque: np.ndarray
    link_torque: np.ndarray
    deflection: np.ndarray
    qpos: np.ndarray


class _Data(ctypes.Structure):
    """``Data`` of _feedforward.c, field for field: a model, its data and views into the data."""

    _fields_ = [(name, kind) for names, kind in (
        ("model data mj_inverse mj_kinematics mj_jac", ctypes.c_void_p), ("nq nv nsite", ctypes.c_int),
        ("qpos qvel qacc qfrc_inverse site_xpos", ctypes.c_void_p),
    ) for name in names.split()]


@functools.cache
def _native() -> ctypes.CDLL | None:
    """The compiled loops, or None where the extension was not built: the Python loops run then."""
    lib = native.extension("evopolctl.sim._feedforward", "inverse_rows", "site_positions")
    if lib is not None:
        lib.inverse_rows.argtypes = [ctypes.c_void_p, ctypes.c_long, *[ctypes.c_void_p] * 6, ctypes.c_int,
                                     ctypes.c_int, *[ctypes.c_void_p] * 3]
        lib.site_positions.argtypes = [ctypes.c_void_p, ctypes.c_long, ctypes.c_void_p, ctypes.c_void_p]
        lib.inverse_rows.restype = lib.site_positions.restype = None
    return lib


def _data(m: mujoco.MjModel, d: mujoco.MjData) -> _Data:
    """The C side's view of ``d`` (``d`` must outlive it)."""
    return _Data(model=m._address, data=d._address, mj_inverse=native.mujoco_function("mj_inverse"),
                 mj_kinematics=native.mujoco_function("mj_kinematics"), mj_jac=native.mujoco_function("mj_jac"),
                 nq=m.nq, nv=m.nv, nsite=m.nsite, qpos=d.qpos.ctypes.data, qvel=d.qvel.ctypes.data,
                 qacc=d.qacc.ctypes.data, qfrc_inverse=d.qfrc_inverse.ctypes.data, site_xpos=d.site_xpos.ctypes.data)


def _pointer(a: np.ndarray, dtype=np.float64) -> int:
    """The address of ``a``'s data; C reads it row after row, so it must be contiguous."""
    if a.dtype != dtype or not a.flags.c_contiguous:
        raise TypeError("an array handed to _feedforward.c must be contiguous and of its dtype")
    return a.ctypes.data


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open index ranges [a, b) where ``mask`` is True."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


def load_shares(cm: ComanModel, qpos: np.ndarray, contact: np.ndarray, zmp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Left-foot share of the ground reaction, and the sole points, per sample.

    In single support the stance foot carries everything. In double support the share is the
    planned ZMP's position along the segment between the two sole points (below the ankles),
    corrected by a linear-in-time offset so that it meets the neighbouring single supports'
    shares exactly (a ZMP reference with an offset from the ankle would otherwise make it jump,
    and a jump in the torque is a kick through the rotor's inertia).

    Parameters
    ----------
    cm : ComanModel
    qpos : ndarray, shape (n, nq)
    contact : ndarray of bool, shape (n, 2)
        Planned (left, right) contact.
    zmp : ndarray, shape (n, 2)
        Planned ZMP, m.

    Returns
    -------
    share_left : ndarray, shape (n,)
        In [0, 1]; the right foot carries 1 - share_left.
    soles : ndarray, shape (n, 2, 3)
        World positions of the (left, right) sole points, m.
    """
    shares = LoadShares(cm, qpos, contact, zmp)
    shares.locate(qpos.shape[0])
    return shares.share, shares.soles


class LoadShares:
    """:func:`load_shares` of a motion, a range of samples at a time: a double support's
    offset needs the sole points at its two ends only, so the kinematics of the rest of a
    motion waits until a range needs it (as :class:`InverseDynamics`'s does). Any ranges give
    the same numbers, to the bit, as the whole motion at once. Parameters as :func:`load_shares`.

    Attributes
    ----------
    share, soles : ndarray, shapes (n,) and (n, 2, 3)
        As :func:`load_shares` returns them; rows ``[0, located)`` are final.
    """

    def __init__(self, cm: ComanModel, qpos: np.ndarray, contact: np.ndarray, zmp: np.ndarray):
        m = cm.model
        self._m, self._d, self._qpos, self._zmp = m, mujoco.MjData(m), qpos, zmp
        self._native = _native()
        self._c = None if self._native is None else _data(m, self._d)
        self._sites = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, mjcf.sole_site(s)) for s in (Side.LEFT, Side.RIGHT)]
        n = qpos.shape[0]
        self.share = contact[:, 0].astype(float)  # single support: 1 on the left foot, 0 on the right
        self.soles = np.empty((n, 2, 3))
        self.located = 0
        self._ramps = []  # (a, b, the offset along the double support [a, b)); share[a - 1], share[b] single
        for a, b in _runs(contact.all(axis=1)):
            ends = np.array([a, b - 1])
            u = self._along(self._sole_points(ends), ends)
            start = self.share[a - 1] - u[0] if a > 0 else 0.0
            end = self.share[b] - u[1] if b < n else 0.0
            self._ramps.append((a, b, np.linspace(start, end, b - a)))

    def _sole_points(self, rows: np.ndarray | slice) -> np.ndarray:
        m, d, qpos = self._m, self._d, np.ascontiguousarray(self._qpos[rows])
        site_xpos = np.empty((qpos.shape[0], m.nsite, 3))
        if self._native is not None:
            self._native.site_positions(ctypes.byref(self._c), qpos.shape[0], _pointer(qpos), _pointer(site_xpos))
        else:
            d_qpos, d_xpos = d.qpos, d.site_xpos  # views into d, taken once: each attribute read makes a new one
            for i in range(qpos.shape[0]):
                d_qpos[:] = qpos[i]
                mujoco.mj_kinematics(m, d)
                site_xpos[i] = d_xpos
        return site_xpos[:, self._sites]

    def _along(self, soles: np.ndarray, rows: np.ndarray | slice) -> np.ndarray:
        """Where the planned ZMP lies along the segment from the right sole point to the left, 0 to 1."""
        seg = soles[:, 0, :2] - soles[:, 1, :2]
        return (np.einsum("ij,ij->i", self._zmp[rows] - soles[:, 1, :2], seg)
                / np.maximum(np.einsum("ij,ij->i", seg, seg), 1e-12))

    def locate(self, stop: int) -> None:
        """Make rows up to ``stop`` (at most the motion's end) final."""
        lo, hi = self.located, min(stop, self.share.shape[0])
        if hi <= lo:
            return
        self.soles[lo:hi] = soles = self._sole_points(slice(lo, hi))
        u = self._along(soles, slice(lo, hi))
        share = self.share
        for a, b, ramp in self._ramps:
            if a < hi and b > lo:
                first, last = max(a, lo), min(b, hi)
                share[first:last] = u[first - lo:last - lo] + ramp[first - a:last - a]
        share[lo:hi] = np.clip(share[lo:hi], 0.0, 1.0)
        self.located = hi


def _derivatives(x: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    v = np.gradient(x, dt, axis=0)
    return v, np.gradient(v, dt, axis=0)


def inverse_dynamics(
    cm: ComanModel,
    waist: np.ndarray,
    links: np.ndarray,
    contact: np.ndarray,
    zmp: np.ndarray,
    dt: float,
) -> DriveReference:
    """Drive references that realise a planned motion (see the module docstring).

    Parameters
    ----------
    cm : ComanModel
    waist : ndarray, shape (n, 3)
        Planned waist origin, m (upright, no yaw).
    links : ndarray, shape (n, 12)
        Planned link angles, rad.
    contact : ndarray of bool, shape (n, 2)
        Planned (left, right) contact; every sample needs at least one foot down.
    zmp : ndarray, shape (n, 2)
        Planned ZMP, m.
    dt : float
        Sample step, s.

    Returns
    -------
    DriveReference
    """
    return InverseDynamics(cm, waist, links, contact, zmp, dt).reference(0, links.shape[0])


class InverseDynamics:
    """:func:`inverse_dynamics` of a planned motion, computed a range of samples at a time.

    The planned derivatives are computed for the whole motion at once; the load shares
    (:class:`LoadShares`) and the inverse dynamics of a sample only when a range that needs
    it is asked for, so an
    executor can simulate one chunk while it computes the next, and a rollout that ends in a
    fall never pays for the rest. Any ranges give the same numbers, to the bit, as one range
    over the whole motion. Parameters as :func:`inverse_dynamics`.
    """

    #: Samples beyond a range whose joint torques its references need: the deflection's
    #: second derivative is a central difference of central differences.
    MARGIN = 2

    def __init__(self, cm: ComanModel, waist: np.ndarray, links: np.ndarray, contact: np.ndarray, zmp: np.ndarray,
                 dt: float):
        contact = np.asarray(contact, dtype=bool)
        if not contact.any(axis=1).all():
            raise GaitError("contact: every sample needs a foot on the ground")
        m = cm.model
        self.n = n = links.shape[0]
        self._cm, self._dt, self._waist, self._links = cm, dt, waist, links
        self._rigid_qpos = cm.qpos_from(waist, links, np.zeros((n, int(cm.sea.sum()))))
        wv, wa = _derivatives(waist, dt)
        self._link_speed, la = _derivatives(links, dt)
        self._qvel = np.zeros((n, m.nv))
        self._qacc = np.zeros((n, m.nv))
        self._qvel[:, 0:3], self._qacc[:, 0:3] = wv, wa  # free joint: linear part in the world frame; no rotation
        # rigid pass: the whole motion on the motor side
        self._qvel[:, cm.motor_dof], self._qacc[:, cm.motor_dof] = self._link_speed, la

        self._loads = LoadShares(cm, self._rigid_qpos, contact, zmp)  # rows as _solve needs them
        self._shares, self._q_point = np.empty((n, 2)), np.empty((n, 3))
        self._supports = np.empty((n, 2), dtype=bool)
        self._bodies = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, mjcf.foot_body(side))
                        for side in (Side.LEFT, Side.RIGHT)]
        self._data = mujoco.MjData(cm.inverse_model)
        self._native = _native()
        self._c = None if self._native is None else _data(cm.inverse_model, self._data)
        self._qfrc = np.empty((n, m.nv))  # joint torques of the planned motion, rows [0, _solved) final
        self._solved = 0

    @property
    def rigid_qpos(self) -> np.ndarray:
        """The planned configurations with the springs undeflected, shape (n, nq)."""
        return self._rigid_qpos

    @property
    def shares(self) -> np.ndarray:
        """(left, right) share of the ground reaction per sample, shape (n, 2) (:func:`load_shares`)."""
        self._locate(self.n)
        return self._shares

    @property
    def soles(self) -> np.ndarray:
        """World positions of the (left, right) sole points per sample, m, shape (n, 2, 3)."""
        self._locate(self.n)
        return self._loads.soles

    def _locate(self, stop: int) -> None:
        """The load shares and the point Q of the samples up to ``stop``."""
        loads, lo = self._loads, self._loads.located
        if stop <= lo:
            return
        loads.locate(stop)
        share, soles = loads.share[lo:stop], loads.soles[lo:stop]
        self._shares[lo:stop] = shares = np.column_stack([share, 1.0 - share])
        self._q_point[lo:stop] = shares[:, 0, None] * soles[:, 0] + shares[:, 1, None] * soles[:, 1]
        self._supports[lo:stop] = shares > 0.0

    def _solve(self, stop: int) -> None:
        """Joint torques (contact loads taken off) of the samples up to ``stop``."""
        a, b = self._solved, stop
        if b <= a:
            return
        self._locate(b)
        mi, d, nv = self._cm.inverse_model, self._data, self._cm.model.nv
        rigid_qpos, qvel, qacc, q_point, soles = self._rigid_qpos, self._qvel, self._qacc, self._q_point, self._loads.soles
        supports, bodies = self._supports[a:b], self._bodies
        # MuJoCo's calls alone in the loop, each writing into its row of a preallocated array;
        # the linear algebra runs over the range afterwards (the same LAPACK and BLAS calls
        # per sample as one at a time, so the results are the same to the bit).
        qfrc = np.empty((b - a, nv))
        jac_q = np.zeros((b - a, 2, 3, nv))  # translational, rotational Jacobian at the point Q
        jac_feet = np.zeros((b - a, 2, 2, 3, nv))  # per foot, at its sole point
        if self._native is not None:
            self._native.inverse_rows(
                ctypes.byref(self._c), b - a,
                *(_pointer(x[a:b]) for x in (rigid_qpos, qvel, qacc, q_point, soles)),
                _pointer(supports, np.bool_), *bodies, *(_pointer(x) for x in (qfrc, jac_q, jac_feet)))
        else:
            d_qpos, d_qvel, d_qacc, d_qfrc = d.qpos, d.qvel, d.qacc, d.qfrc_inverse  # views, taken once
            for j, i in enumerate(range(a, b)):
                d_qpos[:], d_qvel[:], d_qacc[:] = rigid_qpos[i], qvel[i], qacc[i]
                mujoco.mj_inverse(mi, d)
                qfrc[j] = d_qfrc
                mujoco.mj_jac(mi, d, jac_q[j, 0], jac_q[j, 1], q_point[i], bodies[0])  # root columns: any body
                for k in (0, 1):
                    if supports[j, k]:
                        mujoco.mj_jac(mi, d, jac_feet[j, k, 0], jac_feet[j, k, 1], soles[i, k], bodies[k])
        # The free joint's six equations: the contact wrench about Q, (force, moment) per sample.
        root = jac_q[..., :6].reshape(b - a, 6, 6).transpose(0, 2, 1)
        wrench = np.linalg.solve(root, qfrc[:, :6, None])
        for k in (0, 1):
            jp, jr = jac_feet[:, k, 0].transpose(0, 2, 1), jac_feet[:, k, 1].transpose(0, 2, 1)
            load = self._shares[a:b, k, None] * (np.matmul(jp, wrench[:, :3])[..., 0]
                                                 + np.matmul(jr, wrench[:, 3:])[..., 0])
            qfrc = np.where(supports[:, k, None], qfrc - load, qfrc)
        self._qfrc[a:b] = qfrc
        self._solved = b

    def reference(self, start: int, stop: int) -> DriveReference:
        """The references of samples ``start`` to ``stop`` (excluded)."""
        cm, dt, n = self._cm, self._dt, self.n
        lo, hi = max(0, start - self.MARGIN), min(n, stop + self.MARGIN)
        self._solve(hi)
        qfrc = self._qfrc[lo:hi]
        link_torque = qfrc[:, cm.motor_dof].copy()
        # The rigid pass put the rotor's inertia on the SEA joints' link torque; the spring does not carry it.
        link_torque[:, cm.sea] = qfrc[:, cm.spring_dof[cm.sea]]
        deflection = -link_torque[:, cm.sea] / cm.spring_stiffness  # spring torque -k x balances the link torque
        # differences over [lo, hi) are exact on [start, stop): central inside, one-sided only
        # where lo or hi is an end of the motion, as over the whole of it
        dv, da = _derivatives(deflection, dt)
        m = cm.model
        armature = m.actuator_armature[cm.actuator] * m.actuator_gear[cm.actuator, 0] ** 2  # reflected, kg m^2
        motor_torque = qfrc[:, cm.motor_dof].copy()
        motor_torque[:, cm.sea] -= armature[cm.sea] * da  # the rotor follows link minus deflection
        rows = slice(start - lo, stop - lo)
        links, waist = self._links[start:stop], self._waist[start:stop]
        motor_angle = links.copy()
        motor_angle[:, cm.sea] -= deflection[rows]
        motor_speed = self._link_speed[start:stop].copy()
        motor_speed[:, cm.sea] -= dv[rows]
        return DriveReference(
            link_angle=links,
            link_speed=self._link_speed[start:stop],
            motor_angle=motor_angle,
            motor_speed=motor_speed,
            motor_torque=motor_torque[rows],
            link_torque=link_torque[rows],
            deflection=deflection[rows],
            qpos=cm.qpos_from(waist, links, deflection[rows]),
        )
