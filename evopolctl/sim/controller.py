"""The ``coman`` controller: what a real COMAN's controller can know and do.

The ``ideal`` controller (:func:`evopolctl.sim.executor.drive_controls` on the plant's own
inverse dynamics) feeds the drives the plant's exact torques and spring deflections, open loop,
so the links follow the plan whatever the springs do. This one closes the loop on what the
robot measures, as a real COMAN's would (docs/coman-model.md, "The controllers"):

- **Joint servo** (the joint boards, every simulation step): the dcmotor's PD in rotor space on a
  motor-side reference. On the SEA joints that reference is the link reference itself
  (``spring_compensation = "off"``: the springs deflect under load as they will), or the link
  reference minus the *measured* deflection (the joint torque sensor over the stiffness),
  low-passed at ``spring_compensation_hz`` (``"measured"``).
- **Torque feed-forward** from a *nominal* model (:func:`nominal_model`): the inverse dynamics
  of the plan on a copy of the model whose bodies' masses and inertias are scaled by
  ``1 + controller_model_error``, computed at the controller's rate and interpolated.
- **Friction compensation** from the *measured* motor speed (the Coulomb values of the joints,
  through a tanh whose slope at rest takes back at most :data:`FRICTION_DAMPING_SHARE` of kd),
  or off.
- **Balance stabilizer** at ``controller_rate`` Hz (the robot's control PC), from the pelvis
  IMU, the encoders and the feet's force sensors: the CoM relative to the supporting soles (what
  leg odometry gives from the encoders and the IMU's attitude) and its rate are compared with
  the plan's; the error's divergent component ``xi = e + e' / omega`` (the DCM of the linear
  inverted pendulum) is fed back as a horizontal virtual force on the CoM, and the trunk's roll
  and pitch as a virtual moment on the waist. The supporting legs realise both through their
  Jacobians transposed, ``tau = -J^T w``, shared between the feet as the plan shares the load.
  This is the DCM feedback of Kajita et al. (2010) and Englsberger et al. (2015) realised as a
  virtual model (Pratt et al., 2001) on the joint torques instead of a moved waist reference.

``mujoco.rollout`` steps the physics; the feedback runs as MuJoCo's control callback
(:class:`ClosedLoop`), in C where the extension is built (``_closed_loop.c``, this module's
:meth:`Stabilizer.period` line for line), so the loop costs a rollout's own time plus the
controller's arithmetic (benchmarks/bench_speed.py). :class:`LoadFriction`, the drives'
load-dependent friction, runs in the same callback under either controller.
"""

from __future__ import annotations

import copy
import ctypes
import functools
import math
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from evopolctl.coman import DRIVE, GRAVITY, Side, coulomb_friction
from evopolctl.gait.body import whole_body_com
from evopolctl.sim import mjcf, native
from evopolctl.sim.feedforward import DriveReference, InverseDynamics
from evopolctl.sim.model import ComanModel, index_model

if TYPE_CHECKING:
    from evopolctl.sim.params import SimParams

#: Least motor speed over which measured-speed friction compensation reaches its full value, rad/s.
FRICTION_SPEED = 0.02
#: Largest share of the servo's damping kd that the friction compensation's slope at zero speed
#: may take back: a tanh over speed band b adds coulomb / b of negative damping there, and at
#: COMAN's 2 Nm over 0.02 rad/s (100 Nm s/rad against kd = 10) the joints chatter.
FRICTION_DAMPING_SHARE = 0.5
#: Cut-off of the low-pass on the CoM's measured rate (a difference of leg odometry), Hz.
RATE_FILTER_HZ = 20.0
#: Least CoM height above the supporting soles that the pendulum's omega is computed for, m.
MIN_PENDULUM_HEIGHT = 0.05


def steps_per_period(params: SimParams, timestep: float) -> int:
    """Simulation steps of ``timestep`` s per controller period (``params.controller_rate``)."""
    return max(1, round(1.0 / (params.controller_rate * timestep)))


def nominal_model(cm: ComanModel, model_error: float) -> ComanModel:
    """The controller's model of the robot: ``cm`` with every body's mass and rotational inertia
    scaled by ``1 + model_error``.

    Each link's centre of mass stays where it is, so the whole-body CoM the planner places is the
    same; the torques of gravity and inertia are off by the fraction ``model_error``.
    """
    if model_error == 0.0:
        return cm
    m = copy.copy(cm.model)
    for array in (m.body_mass, m.body_subtreemass, m.body_inertia):  # subtreemass: a compiled sum of the masses
        array[1:] *= 1.0 + model_error
    return index_model(m)


@dataclass(frozen=True)
class ComanReferences:
    """What the controller computes before it moves (the bridge's ARM): open-loop inputs per
    step and the plan's balance references per controller period.

    Attributes
    ----------
    controls : callable
        ``controls(start, stop)``: the dcmotor inputs of those steps before feedback, shape
        (stop - start, nu): rotor angle and speed of the link reference, the nominal model's
        torque (interpolated), rotor space. Its inverse dynamics is computed a range at a time,
        so a rollout computes a chunk's while the one before is simulated.
    tick : int
        Simulation steps per controller period.
    com_rel, com_rel_rate : ndarray, shape (m, 3)
        Planned CoM relative to the load-weighted supporting sole point, m, and its rate, m/s,
        at each controller period (m = ceil(n / tick)).
    shares : ndarray, shape (m, 2)
        Planned (left, right) share of the load.
    omega : ndarray, shape (m,)
        sqrt(g / h) of the planned CoM height h above the supporting soles, 1/s.
    deflection : callable
        ``deflection(k)``: the spring deflections the nominal model predicts for the first k
        steps, rad, shape (k, 4) (for the rollout's metrics).
    qpos0 : ndarray, shape (nq,)
        The initial configuration, the springs loaded as the nominal model predicts.
    """

    controls: Callable[[int, int], np.ndarray]
    tick: int
    com_rel: np.ndarray
    com_rel_rate: np.ndarray
    shares: np.ndarray
    omega: np.ndarray
    deflection: Callable[[int], np.ndarray]
    qpos0: np.ndarray


def coman_references(cm: ComanModel, waist: np.ndarray, links: np.ndarray, contact: np.ndarray, zmp: np.ndarray,
                     params: SimParams) -> ComanReferences:
    """The :class:`ComanReferences` of a planned motion on the simulation grid.

    Parameters
    ----------
    cm : ComanModel
        The plant (only its layout and step are used; the numbers come from the nominal model).
    waist : ndarray, shape (n, 3)
        Planned waist origin, m, every simulation step.
    links : ndarray, shape (n, 12)
        Planned link angles, rad.
    contact : ndarray of bool, shape (n, 2)
    zmp : ndarray, shape (n, 2)
        Planned ZMP, m.
    params : SimParams
        ``controller_rate``, ``controller_model_error``, ``torque_feedforward``.
    """
    nominal = nominal_model(cm, params.controller_model_error)
    dt = cm.timestep
    n = links.shape[0]
    tick = steps_per_period(params, dt)
    rows = np.arange(0, n, tick)
    ff = InverseDynamics(nominal, waist[rows], links[rows], contact[rows], zmp[rows], tick * dt)
    t, t_tick = np.arange(n) * dt, rows * dt

    def on_steps(start: int, stop: int, x: Callable[[DriveReference], np.ndarray]) -> np.ndarray:
        # the rows that bracket every step of [start, stop): np.interp of each step reads only
        # those two, so any range gives what the whole motion does, to the bit
        lo, hi = start // tick, min(rows.size, -(-stop // tick) + 1)
        y = x(ff.reference(lo, hi))
        return np.column_stack([np.interp(t[start:stop], t_tick[lo:hi], c) for c in y.T])

    n_gear = DRIVE.gear_ratio
    ctrl = np.zeros((n, cm.model.nu))
    ctrl[:, cm.ctrl_pos] = n_gear * links
    ctrl[:, cm.ctrl_vel] = n_gear * np.gradient(links, dt, axis=0)

    def controls(start: int, stop: int) -> np.ndarray:
        if params.torque_feedforward:
            ctrl[start:stop, cm.ctrl_ff] = on_steps(start, stop, lambda ref: ref.motor_torque) / n_gear
        return ctrl[start:stop]

    # the plan's whole-body CoM (the nominal model's: it scales the masses alike, so the plant's)
    com = whole_body_com(params.body(), waist[rows], links[rows, :6], links[rows, 6:])
    support = np.einsum("mk,mkj->mj", ff.shares, ff.soles)
    com_rel = com - support
    return ComanReferences(
        controls=controls, tick=tick, com_rel=com_rel, com_rel_rate=np.gradient(com_rel, tick * dt, axis=0),
        shares=ff.shares, omega=np.sqrt(GRAVITY / np.maximum(com_rel[:, 2], MIN_PENDULUM_HEIGHT)),
        deflection=lambda k: on_steps(0, k, lambda ref: ref.deflection), qpos0=ff.reference(0, 1).qpos[0])


class Stabilizer:
    """The ``coman`` controller's feedback of one rollout: :meth:`period` runs once a controller
    period (in :class:`ClosedLoop`, which also holds the compiled twin of this code).

    Parameters
    ----------
    cm : ComanModel
        The plant.
    refs : ComanReferences
    params : SimParams
        The stabilizer's gains and the compensations.
    data : mujoco.MjData
        Of ``cm.model``, in the rollout's initial state.
    """

    def __init__(self, cm: ComanModel, refs: ComanReferences, params: SimParams, data: mujoco.MjData):
        m = cm.model
        self.cm, self.refs, self.p, self.d = cm, refs, params, data
        self._period = refs.tick * m.opt.timestep
        self._sites = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, mjcf.sole_site(s)) for s in (Side.LEFT, Side.RIGHT)]
        self._feet = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, mjcf.foot_body(s)) for s in (Side.LEFT, Side.RIGHT)]
        jacs = [np.zeros((6, m.nv)), np.zeros((6, m.nv))]
        self._jac = [(jac, jac[:3], jac[3:]) for jac in jacs]  # per foot: translation rows, rotation rows
        self._motor_dof, self._ctrl_ff = cm.motor_dof, cm.ctrl_ff
        self._spring_qpos, self._sea_ctrl_pos = cm.spring_qpos[cm.sea], cm.ctrl_pos[cm.sea]
        self._wrench = np.zeros(6)
        self._coulomb = coulomb_friction()  # joint side, Nm
        self._friction_band = np.maximum(FRICTION_SPEED, self._coulomb / (FRICTION_DAMPING_SHARE * max(params.kd, 1e-9)))
        self._rate_alpha = 1.0 - math.exp(-2.0 * math.pi * RATE_FILTER_HZ * self._period)
        self._rate: list[float] | None = None
        self._shares = refs.shares.tolist()  # rows of Python floats (see period)
        self._plan_rel, self._plan_rate = refs.com_rel[:, :2].tolist(), refs.com_rel_rate[:, :2].tolist()
        self._omega = refs.omega.tolist()
        hz = params.spring_compensation_hz if params.spring_compensation == "measured" else None
        self._alpha = None if hz is None else 1.0 - math.exp(-2.0 * math.pi * hz * self._period)
        self._deflection = np.zeros(int(cm.sea.sum()))
        self._previous: tuple[float, float] | None = None
        # views into the data, taken once (each attribute read makes a new one)
        self._qpos, self._qvel = data.qpos, data.qvel
        self._soles = [data.site_xpos[site] for site in self._sites]
        self._com_row = data.subtree_com[1]

    def period(self, j: int, c: np.ndarray) -> None:
        """Write the corrections of controller period ``j`` into ``c``, shape (nu,), from the sensors."""
        # Scalars in plain floats: at 200 Hz numpy's per-call cost on 3-vectors would be most of the loop's.
        p, n_gear = self.p, DRIVE.gear_ratio
        qpos, qvel = self._qpos, self._qvel
        if self._alpha is not None:
            self._deflection += self._alpha * (qpos[self._spring_qpos] - self._deflection)
            c[self._sea_ctrl_pos] = -n_gear * self.p.spring_compensation_gain * self._deflection
        a_left, a_right = self._shares[j]
        com, left, right = self._com_row, self._soles[0], self._soles[1]
        rel_x = com[0] - a_left * left[0] - a_right * right[0]
        rel_y = com[1] - a_left * left[1] - a_right * right[1]
        plan_x, plan_y = self._plan_rel[j]
        plan_vx, plan_vy = self._plan_rate[j]
        if self._previous is None:
            self._rate = [plan_vx, plan_vy]
        else:
            k = self._rate_alpha / self._period
            self._rate[0] += k * (rel_x - self._previous[0]) - self._rate_alpha * self._rate[0]
            self._rate[1] += k * (rel_y - self._previous[1]) - self._rate_alpha * self._rate[1]
        self._previous = (rel_x, rel_y)
        ex_v, ey_v = self._rate[0] - plan_vx, self._rate[1] - plan_vy
        omega = self._omega[j]
        w = self._wrench
        w[0] = -p.dcm_gain * (rel_x - plan_x + ex_v / omega) - p.com_damping * ex_v
        w[1] = -p.dcm_gain * (rel_y - plan_y + ey_v / omega) - p.com_damping * ey_v
        qw, qx, qy, qz = qpos[3:7]
        roll = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
        pitch = math.asin(max(-1.0, min(1.0, 2.0 * (qw * qy - qz * qx))))
        w[3] = -p.attitude_gain * roll - p.attitude_damping * qvel[3]
        w[4] = -p.attitude_gain * pitch - p.attitude_damping * qvel[4]
        tau = None
        for share, foot, (jac, jac_p, jac_r) in zip((a_left, a_right), self._feet, self._jac):
            if share > 0.0:
                # at the CoM, as a point of the foot: the waist's motion there relative to a
                # standing foot is minus the foot's relative to the waist
                mujoco.mj_jac(self.cm.model, self.d, jac_p, jac_r, com, foot)
                t = w @ jac
                tau = share * t if tau is None else tau + share * t
        # virtual work: w on the body at the CoM takes the leg torques -J^T w
        drive = -tau[self._motor_dof]
        if p.friction_compensation:
            drive += self._coulomb * np.tanh(qvel[self._motor_dof] / self._friction_band)
        c[self._ctrl_ff] = drive / n_gear


class LoadFriction:
    """Coulomb friction that grows with the torque each drive transmits: the motor-side hinges'
    ``frictionloss`` set to ``F0 + mu |tau|`` once a controller period (:class:`ClosedLoop`),
    F0 the compiled value, tau the drive's joint-side torque, mu ``joint_friction_load``.

    Parameters
    ----------
    cm : ComanModel
        Its model is changed: pass a rollout's own copy.
    mu : float
    data : mujoco.MjData
    """

    def __init__(self, cm: ComanModel, mu: float, data: mujoco.MjData):
        self._loss = cm.model.dof_frictionloss  # a view: writing it changes the model
        self._dof, self._actuator, self._mu = cm.motor_dof, cm.actuator, mu
        self._base = self._loss[self._dof].copy()
        self._force = data.actuator_force  # rotor side, Nm
        self._gear = cm.model.actuator_gear[cm.actuator, 0]

    def period(self, j: int, c: np.ndarray) -> None:
        """Set the friction of controller period ``j`` (``c``, the corrections, is left alone)."""
        self._loss[self._dof] = self._base + self._mu * np.abs(self._force[self._actuator] * self._gear)



#: One periodic part of a closed loop: ``period(j, correction)`` at controller period j.
Part = Stabilizer | LoadFriction
#: mjcb_control is one pointer for the whole process: one closed loop steps at a time.
_CALLBACK = threading.Lock()


class ClosedLoop:
    """The per-step work of a closed-loop rollout, run as MuJoCo's control callback
    (``mjcb_control``, once a step between the velocity and the actuation stages) while
    ``mujoco.rollout`` steps the physics: once every ``tick`` steps each part recomputes its
    corrections from the sensors (:meth:`Stabilizer.period`, :meth:`LoadFriction.period`), and
    every step the corrections are added to the inputs the rollout set.

    The parts run in C (``evopolctl/sim/_closed_loop.c``, the same code line for line, without
    Python or its lock) where the extension was built (:func:`_native`), and in Python otherwise.

    Parameters
    ----------
    cm : ComanModel
        The plant the rollout steps (its own copy where a part changes the model).
    data : mujoco.MjData
        The rollout's data (the parts hold views into it).
    tick : int
        Simulation steps per controller period.
    stabilizer : Stabilizer or None
    friction : LoadFriction or None
    """

    def __init__(self, cm: ComanModel, data: mujoco.MjData, tick: int, stabilizer: Stabilizer | None,
                 friction: LoadFriction | None):
        self.model, self.tick = cm.model, tick
        self.parts: list[Part] = [p for p in (stabilizer, friction) if p is not None]
        self._correction = np.zeros(cm.model.nu)
        self._ctrl = data.ctrl
        self._step = 0
        compiled = _native()
        self._context = None if compiled is None else _context(compiled, cm, data, tick, stabilizer, friction,
                                                               self._correction)
        self._callback = self._python if self._context is None else compiled.control

    @property
    def step(self) -> int:
        """Simulation steps run so far."""
        return self._step if self._context is None else self._context.c.step

    def _python(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        if m is not self.model:
            return
        if self._step % self.tick == 0:
            self._correction[:] = 0.0
            for part in self.parts:
                part.period(self._step // self.tick, self._correction)
        np.add(self._ctrl, self._correction, out=self._ctrl)
        self._step += 1

    @contextmanager
    def installed(self) -> Iterator[None]:
        """The callback in place for the ``with`` block (never across a ``yield``: other rollouts wait)."""
        with _CALLBACK:
            if self._context is not None:
                _native().set(ctypes.byref(self._context.c))
            mujoco.set_mjcb_control(self._callback)
            try:
                yield
            finally:
                mujoco.set_mjcb_control(None)
                if self._context is not None:
                    _native().set(None)


class _Fields(ctypes.Structure):
    """``Context`` of _closed_loop.c, field for field (every pointer a ``c_void_p``)."""

    _fields_ = [(name, kind) for names, kind in (
        ("model mj_jac", ctypes.c_void_p), ("step", ctypes.c_long), ("tick nu nv", ctypes.c_int),
        ("ctrl qpos qvel com sole_left sole_right actuator_force shares plan_rel plan_rate omega", ctypes.c_void_p),
        ("left_body right_body", ctypes.c_int),
        ("period dcm_gain com_damping attitude_gain attitude_damping rate_alpha gear", ctypes.c_double),
        ("n_motor", ctypes.c_int), ("motor_dof ctrl_ff coulomb band", ctypes.c_void_p), ("n_sea", ctypes.c_int),
        ("spring_qpos sea_ctrl_pos", ctypes.c_void_p), ("deflection_alpha deflection_gain mu", ctypes.c_double),
        ("frictionloss friction_base actuator_gear friction_dof friction_actuator", ctypes.c_void_p),
        ("n_friction", ctypes.c_int), ("correction deflection jac tau", ctypes.c_void_p),
        ("rate previous", ctypes.c_double * 2), ("has_previous", ctypes.c_int),
    ) for name in names.split()]


@dataclass
class _Context:
    """The C context of one closed loop and the arrays it points into (kept alive with it)."""

    c: _Fields
    arrays: list[np.ndarray]


class _Native:
    """The compiled closed loop (the ``_closed_loop`` extension) reached through ctypes."""

    def __init__(self, lib: ctypes.CDLL):
        self.set = lib.closed_loop_set
        self.set.argtypes, self.set.restype = [ctypes.c_void_p], None
        self.control = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)(("closed_loop_control", lib))
        self.mj_jac = native.mujoco_function("mj_jac")


@functools.cache
def _native() -> _Native | None:
    """The compiled closed loop, or None where the extension was not built: the Python twin runs then."""
    lib = native.extension("evopolctl.sim._closed_loop", "closed_loop_set", "closed_loop_control")
    return None if lib is None else _Native(lib)


def _context(compiled: _Native, cm: ComanModel, data: mujoco.MjData, tick: int, stabilizer: Stabilizer | None,
             friction: LoadFriction | None, correction: np.ndarray) -> _Context:
    """The C context of a :class:`ClosedLoop`: pointers into ``data``, ``cm.model`` and the
    parts' state (shared, so both sides see every write), and into copies of their references."""
    m, arrays = cm.model, []

    def view(a: np.ndarray) -> int:
        if a.dtype != np.float64 or not a.flags.c_contiguous:
            raise TypeError("the closed loop shares this array with C: it must be contiguous float64")
        return a.ctypes.data

    def owned(a: np.ndarray, dtype=np.float64) -> int:
        arrays.append(np.ascontiguousarray(a, dtype=dtype))
        return arrays[-1].ctypes.data

    f = _Fields(model=m._address, mj_jac=compiled.mj_jac, step=0, tick=tick, nu=m.nu, nv=m.nv,
                ctrl=view(data.ctrl), qpos=view(data.qpos), qvel=view(data.qvel),
                actuator_force=view(data.actuator_force), correction=view(correction))
    if stabilizer is not None:
        s, refs, p = stabilizer, stabilizer.refs, stabilizer.p
        f.com, f.sole_left, f.sole_right = view(s._com_row), view(s._soles[0]), view(s._soles[1])
        f.shares, f.plan_rel = owned(refs.shares), owned(refs.com_rel[:, :2])
        f.plan_rate, f.omega = owned(refs.com_rel_rate[:, :2]), owned(refs.omega)
        f.left_body, f.right_body = s._feet
        f.period, f.dcm_gain, f.com_damping = s._period, p.dcm_gain, p.com_damping
        f.attitude_gain, f.attitude_damping = p.attitude_gain, p.attitude_damping
        f.rate_alpha, f.gear = s._rate_alpha, DRIVE.gear_ratio
        f.n_motor, f.motor_dof, f.ctrl_ff = len(s._motor_dof), owned(s._motor_dof, np.intc), owned(s._ctrl_ff, np.intc)
        if p.friction_compensation:
            f.coulomb, f.band = owned(s._coulomb), owned(s._friction_band)
        f.n_sea = len(s._spring_qpos)
        f.spring_qpos, f.sea_ctrl_pos = owned(s._spring_qpos, np.intc), owned(s._sea_ctrl_pos, np.intc)
        f.deflection_alpha, f.deflection_gain = s._alpha or 0.0, p.spring_compensation_gain
        f.deflection, f.jac, f.tau = view(s._deflection), owned(np.zeros((6, m.nv))), owned(np.zeros(m.nv))
    if friction is not None:
        f.mu, f.frictionloss, f.friction_base = friction._mu, view(friction._loss), owned(friction._base)
        f.actuator_gear, f.n_friction = owned(friction._gear), len(friction._dof)
        f.friction_dof, f.friction_actuator = owned(friction._dof, np.intc), owned(friction._actuator, np.intc)
    return _Context(f, arrays)
