"""Compile the COMAN model and map names to MuJoCo indices.

:func:`load_model` compiles :func:`evopolctl.sim.mjcf.coman_mjcf` once per distinct setting
(cached); :class:`ComanModel` carries the compiled model with the index maps that the executor
and the resonance test use, in :data:`~evopolctl.coman.JOINT_NAMES` order.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np

from evopolctl.coman import JOINT_NAMES, SEA_JOINTS, Side
from evopolctl.sim import mjcf
from evopolctl.sim.params import SimParams

#: The rollout state layout: time, qpos, qvel, act (mujoco.rollout's default minus plugins).
STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS


@dataclass(frozen=True)
class ComanModel:
    """A compiled model and its index maps (arrays are in :data:`JOINT_NAMES` order, shape (12,)).

    Attributes
    ----------
    model : mujoco.MjModel
    inverse_model : mujoco.MjModel
        A copy without constraints (contacts, limits, friction loss), for ``mj_inverse``.
    actuator : ndarray of int
        Actuator id of each drive.
    motor_qpos, motor_dof : ndarray of int
        qpos / dof address of the hinge each drive turns (the motor side of an SEA).
    spring_qpos, spring_dof : ndarray of int
        qpos / dof address of the spring hinge; -1 for a rigid joint.
    sea : ndarray of bool
        Which joints are series elastic.
    sea_columns : ndarray of int, shape (4,)
        Positions of the SEA joints in :data:`JOINT_NAMES` (the order of ``deflection`` traces).
    spring_stiffness : float
        Of the SEA springs, Nm/rad (read from the compiled model).
    ctrl_pos, ctrl_vel, ctrl_ff : ndarray of int
        ctrl addresses of each drive's three inputs (rotor angle, rotor speed, rotor torque).
    ctrl_shaker : int
        ctrl address of the waist shaker.
    sensor_torque, sensor_speed : ndarray of int
        sensordata addresses of each drive's rotor torque and rotor speed.
    sensor_com : int
        sensordata address of the CoM (3 values).
    sensor_gyro, sensor_acc : int
        sensordata addresses of the pelvis IMU's gyro and accelerometer (3 values each).
    sensor_wrench : dict
        Side -> sensordata address of the foot contact sensor: found, force (3), torque (3), pos (3).
    state_qpos, state_qvel : int
        Offsets of qpos and qvel in a rollout state vector.
    nstate : int
        Length of a rollout state vector.
    """

    model: mujoco.MjModel
    inverse_model: mujoco.MjModel
    actuator: np.ndarray
    motor_qpos: np.ndarray
    motor_dof: np.ndarray
    spring_qpos: np.ndarray
    spring_dof: np.ndarray
    sea: np.ndarray
    sea_columns: np.ndarray
    spring_stiffness: float
    ctrl_pos: np.ndarray
    ctrl_vel: np.ndarray
    ctrl_ff: np.ndarray
    ctrl_shaker: int
    sensor_torque: np.ndarray
    sensor_speed: np.ndarray
    sensor_com: int
    sensor_gyro: int
    sensor_acc: int
    sensor_wrench: dict[Side, int]
    state_qpos: int
    state_qvel: int
    nstate: int

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    def link_angles(self, qpos: np.ndarray) -> np.ndarray:
        """Link angles, rad, shape (..., 12): motor side plus spring deflection."""
        q = qpos[..., self.motor_qpos].copy()
        q[..., self.sea] += qpos[..., self.spring_qpos[self.sea]]
        return q

    def deflections(self, qpos: np.ndarray) -> np.ndarray:
        """Spring deflections of the SEA joints, rad, shape (..., 4) in :data:`SEA_JOINTS` order."""
        return qpos[..., self.spring_qpos[self.sea]]

    def qpos_from(self, waist_pos: np.ndarray, links: np.ndarray, deflection: np.ndarray) -> np.ndarray:
        """Full qpos rows from waist position (upright, no yaw), link angles and SEA deflections.

        Parameters
        ----------
        waist_pos : ndarray, shape (n, 3)
            Waist origin, m.
        links : ndarray, shape (n, 12)
            Link angles, rad.
        deflection : ndarray, shape (n, 4)
            Spring deflections, rad (motor side = link - deflection).

        Returns
        -------
        ndarray, shape (n, nq)
        """
        n = waist_pos.shape[0]
        qpos = np.zeros((n, self.model.nq))
        qpos[:, 0:3] = waist_pos
        qpos[:, 3] = 1.0  # identity quaternion: upright, no yaw
        qpos[:, self.motor_qpos] = links
        qpos[:, self.motor_qpos[self.sea]] -= deflection
        qpos[:, self.spring_qpos[self.sea]] = deflection
        return qpos


def _sensor_adr(m: mujoco.MjModel, name: str) -> int:
    return int(m.sensor_adr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, name)])


def index_model(m: mujoco.MjModel) -> ComanModel:
    """Build the index maps of a compiled COMAN model."""
    def joint(name: str) -> int:
        return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)

    def actuator(name: str) -> int:
        return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, name)

    motor = [joint(mjcf.motor_joint(n)) for n in JOINT_NAMES]
    spring = [joint(mjcf.spring_joint(n)) if n in SEA_JOINTS else -1 for n in JOINT_NAMES]
    act = [actuator(n) for n in JOINT_NAMES]
    ctrl0 = m.actuator_ctrladr[act]  # inputs in canonical order: pos, vel, ff
    state_off = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_TIME)
    mi = copy.copy(m)
    # no contacts in the feed-forward; no sensors either (mj_inverse would compute them all,
    # a third of its time, and they do not enter qfrc_inverse)
    mi.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT | mujoco.mjtDisableBit.mjDSBL_SENSOR
    return ComanModel(
        model=m,
        inverse_model=mi,
        actuator=np.array(act),
        motor_qpos=m.jnt_qposadr[motor].astype(int),
        motor_dof=m.jnt_dofadr[motor].astype(int),
        spring_qpos=np.array([m.jnt_qposadr[j] if j >= 0 else -1 for j in spring]),
        spring_dof=np.array([m.jnt_dofadr[j] if j >= 0 else -1 for j in spring]),
        sea=np.array([n in SEA_JOINTS for n in JOINT_NAMES]),
        sea_columns=np.array([JOINT_NAMES.index(n) for n in SEA_JOINTS]),
        spring_stiffness=float(m.jnt_stiffness[spring[JOINT_NAMES.index(SEA_JOINTS[0])]]),
        ctrl_pos=ctrl0.astype(int),
        ctrl_vel=(ctrl0 + 1).astype(int),
        ctrl_ff=(ctrl0 + 2).astype(int),
        ctrl_shaker=int(m.actuator_ctrladr[actuator(mjcf.SHAKER_ACTUATOR)]),
        sensor_torque=np.array([_sensor_adr(m, f"{n}_rotor_torque") for n in JOINT_NAMES]),
        sensor_speed=np.array([_sensor_adr(m, f"{n}_rotor_speed") for n in JOINT_NAMES]),
        sensor_com=_sensor_adr(m, "com"),
        sensor_gyro=_sensor_adr(m, "imu_gyro"),
        sensor_acc=_sensor_adr(m, "imu_acc"),
        sensor_wrench={s: _sensor_adr(m, f"{s.value}_foot_wrench") for s in Side},
        state_qpos=state_off,
        state_qvel=state_off + m.nq,
        nstate=mujoco.mj_stateSize(m, STATE_SPEC),
    )


@lru_cache(maxsize=8)
def _compiled(timestep: float, gains: mjcf.DriveGains, mech: mjcf.Mechanics) -> ComanModel:
    xml = mjcf.coman_mjcf(timestep, gains, mech)
    return index_model(mujoco.MjModel.from_xml_string(xml))


def load_model(params: SimParams | None = None) -> ComanModel:
    """The compiled model for ``params`` (cached: treat the returned model as read-only)."""
    p = params or SimParams()
    return _compiled(p.timestep, mjcf.DriveGains(kp=p.kp, kd=p.kd), mechanics(p))


def mechanics(params: SimParams) -> mjcf.Mechanics:
    """The joints' springs and friction that ``params`` sets."""
    return mjcf.Mechanics(spring_stiffness=params.spring_stiffness, spring_damping=params.spring_damping,
                          joint_friction=params.joint_friction, joint_damping=params.joint_damping,
                          payload_mass=params.payload_mass, payload_height=params.payload_height)
