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

MuJoCo is stepped one step at a time (:func:`step_loop`); the loop's own work runs once a
controller period, so its cost is the step's plus a few microseconds (benchmarks/bench_speed.py).
:class:`LoadFriction`, the drives' load-dependent friction, runs in the same loop under either
controller.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from evopolctl.coman import DRIVE, GRAVITY, Side, coulomb_friction
from evopolctl.gait.body import whole_body_com
from evopolctl.sim import mjcf
from evopolctl.sim.feedforward import InverseDynamics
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
    ctrl : ndarray, shape (n, nu)
        dcmotor inputs of every step before feedback: rotor angle and speed of the link
        reference, the nominal model's torque (interpolated), rotor space.
    tick : int
        Simulation steps per controller period.
    com_rel, com_rel_rate : ndarray, shape (m, 3)
        Planned CoM relative to the load-weighted supporting sole point, m, and its rate, m/s,
        at each controller period (m = ceil(n / tick)).
    shares : ndarray, shape (m, 2)
        Planned (left, right) share of the load.
    omega : ndarray, shape (m,)
        sqrt(g / h) of the planned CoM height h above the supporting soles, 1/s.
    deflection : ndarray, shape (n, 4)
        The spring deflections the nominal model predicts, rad (for the rollout's metrics).
    qpos0 : ndarray, shape (nq,)
        The initial configuration, the springs loaded as the nominal model predicts.
    """

    ctrl: np.ndarray
    tick: int
    com_rel: np.ndarray
    com_rel_rate: np.ndarray
    shares: np.ndarray
    omega: np.ndarray
    deflection: np.ndarray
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
    ref = ff.reference(0, rows.size)
    t, t_tick = np.arange(n) * dt, rows * dt

    def on_steps(x: np.ndarray) -> np.ndarray:
        return np.column_stack([np.interp(t, t_tick, c) for c in x.T])

    n_gear = DRIVE.gear_ratio
    ctrl = np.zeros((n, cm.model.nu))
    ctrl[:, cm.ctrl_pos] = n_gear * links
    ctrl[:, cm.ctrl_vel] = n_gear * np.gradient(links, dt, axis=0)
    if params.torque_feedforward:
        ctrl[:, cm.ctrl_ff] = on_steps(ref.motor_torque) / n_gear
    # the plan's whole-body CoM (the nominal model's: it scales the masses alike, so the plant's)
    com = whole_body_com(params.body(), waist[rows], links[rows, :6], links[rows, 6:])
    support = np.einsum("mk,mkj->mj", ff.shares, ff.soles)
    com_rel = com - support
    return ComanReferences(
        ctrl=ctrl, tick=tick, com_rel=com_rel, com_rel_rate=np.gradient(com_rel, tick * dt, axis=0),
        shares=ff.shares, omega=np.sqrt(GRAVITY / np.maximum(com_rel[:, 2], MIN_PENDULUM_HEIGHT)),
        deflection=on_steps(ref.deflection), qpos0=ref.qpos[0])


class Stabilizer:
    """The ``coman`` controller's feedback of one rollout (its :meth:`update` runs once a
    controller period in :func:`step_loop`).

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
        self._shares = refs.shares.tolist()  # rows of Python floats (see update)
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

    def update(self, j: int, c: np.ndarray) -> None:
        """Write the corrections of controller period ``j`` into ``c``, shape (nu,), from the sensors."""
        # Scalars in plain floats: at 200 Hz numpy's per-call cost on 3-vectors would be most of the loop's.
        p, refs, n_gear = self.p, self.refs, DRIVE.gear_ratio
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
    ``frictionloss`` set to ``F0 + mu |tau|`` once a controller period (:func:`step_loop`),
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

    def update(self, j: int, c: np.ndarray) -> None:
        """Set the friction of controller period ``j`` (``c``, the corrections, is left alone)."""
        self._loss[self._dof] = self._base + self._mu * np.abs(self._force[self._actuator] * self._gear)


#: One periodic part of a stepped loop: ``update(j, correction)`` at controller period j.
Update = Callable[[int, np.ndarray], None]


def step_loop(m: mujoco.MjModel, d: mujoco.MjData, controls: Callable[[int, int], np.ndarray], tick: int,
              updates: list[Update], bounds: list[tuple[int, int]]) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Step MuJoCo from Python one step at a time, chunk by chunk, running ``updates`` once every
    ``tick`` steps (each adds its corrections to the inputs until the next period).

    Parameters
    ----------
    controls : callable
        ``controls(start, stop)``: the open-loop inputs of those steps, shape (stop - start, nu).
    bounds : list of (start, stop)
        The chunks.

    Yields
    ------
    t, qpos, sensordata : ndarray, shapes (c,), (c, nq), (c, nsensordata)
        Of each step of a chunk, at its start (as ``mujoco.rollout`` records them).
    """
    correction = np.zeros(m.nu)
    d_qpos, d_ctrl, d_sensors = d.qpos, d.ctrl, d.sensordata  # views, taken once
    for start, stop in bounds:
        ctrl = controls(start, stop)
        t_out = np.empty(stop - start)
        qpos_out, sensors_out = np.empty((stop - start, m.nq)), np.empty((stop - start, m.nsensordata))
        for k in range(start, stop):
            if k % tick == 0:
                correction[:] = 0.0
                for update in updates:
                    update(k // tick, correction)
            np.add(ctrl[k - start], correction, out=d_ctrl)
            t_out[k - start] = d.time
            qpos_out[k - start] = d_qpos
            mujoco.mj_step(m, d)
            sensors_out[k - start] = d_sensors
        yield t_out, qpos_out, sensors_out
