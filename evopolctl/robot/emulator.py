"""The emulator: the bridge (:mod:`evopolctl.robot.bridge`) backed by the MuJoCo model of COMAN.

:class:`MujocoPlant` runs an uploaded pattern exactly as
:class:`~evopolctl.sim.executor.MujocoExecutor` does (the same feed-forward, drive controls,
initial state and chunked ``mujoco.rollout`` with fall checks, on the same compiled physics), so
the telemetry it streams is bit for bit what the simulation executor measures. Its model only
adds a gyro and an accelerometer at the IMU site: sensors do not act on the physics.

The control period is the model's timestep (1 kHz by default); a pattern is run at ARM and its
frames are streamed at START, paced at the control rate or as fast as the link allows.
"""

from __future__ import annotations

from functools import lru_cache

import mujoco
import numpy as np

import evopolctl
from evopolctl.coman import DRIVE, SEA_DEFLECTION_LIMIT, GRAVITY, Side, joint_limit_arrays
from evopolctl.robot.bridge import PlantRun
from evopolctl.robot.protocol import ReadingRange, Upload
from evopolctl.sim import mjcf, motor
from evopolctl.sim.executor import drive_controls, initial_state, simulate
from evopolctl.sim.feedforward import inverse_dynamics
from evopolctl.sim.model import ComanModel, index_model
from evopolctl.sim.params import SimParams

#: Supply voltage, V: no terminal voltage reading can exceed it (coman-facts: 48 V appears for the supply).
SUPPLY_VOLTAGE = 48.0
#: Full scales of the pelvis IMU: 2000 deg/s and 16 g, usual for MEMS parts.
GYRO_RANGE = float(np.deg2rad(2000.0))
ACC_RANGE = 16.0 * GRAVITY
#: Encoder readings may pass the joint limits by this much (the limits are soft constraints), rad.
ENCODER_MARGIN = 0.05

_IMU_SENSORS = ('    <gyro name="imu_gyro" site="imu"/>  <!-- rad/s, body frame -->\n'
                '    <accelerometer name="imu_acc" site="imu"/>  <!-- m/s^2, body frame -->\n')


@lru_cache(maxsize=4)
def _model(timestep: float, kp: float, kd: float, spring_damping: float) -> tuple[ComanModel, int, int]:
    xml = mjcf.coman_mjcf(timestep, mjcf.DriveGains(kp=kp, kd=kd), spring_damping)
    xml = xml.replace("  </sensor>", _IMU_SENSORS + "  </sensor>")
    cm = index_model(mujoco.MjModel.from_xml_string(xml))
    m = cm.model
    gyro, acc = (int(m.sensor_adr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, n)]) for n in ("imu_gyro", "imu_acc"))
    return cm, gyro, acc


class MujocoPlant:
    """COMAN in MuJoCo behind the bridge.

    Parameters
    ----------
    params : SimParams, optional
        The ``[sim]`` table: timestep (the control period), gains, feed-forwards, fall checks.
    """

    emulated = True

    def __init__(self, params: SimParams | None = None):
        self.params = params or SimParams()
        p = self.params
        self.model, self._gyro, self._acc = _model(p.timestep, p.kp, p.kd, p.spring_damping)
        self.control_period = self.model.timestep
        self.name = f"evopolctl {evopolctl.__version__} MuJoCo emulator of COMAN ({1 / self.control_period:g} Hz)"

    def reading_ranges(self) -> list[ReadingRange]:
        lo, hi = joint_limit_arrays()
        spring = SEA_DEFLECTION_LIMIT + ENCODER_MARGIN

        def rng(channel: str, a: float | np.ndarray, b: float | np.ndarray) -> ReadingRange:
            return ReadingRange(channel=channel, lo=np.asarray(a, dtype=float), hi=np.asarray(b, dtype=float))

        return [
            rng("current", -DRIVE.current_limit, DRIVE.current_limit),
            rng("voltage", -SUPPLY_VOLTAGE, SUPPLY_VOLTAGE),
            rng("motor_angle", lo - ENCODER_MARGIN, hi + ENCODER_MARGIN),
            rng("link_angle", lo - spring, hi + spring),
            rng("imu_gyro", -GYRO_RANGE, GYRO_RANGE),
            rng("imu_acc", -ACC_RANGE, ACC_RANGE),
        ]

    def run(self, upload: Upload) -> PlantRun:
        """Simulate the uploaded pattern and return every channel at the control rate.

        The bridge has checked that ``upload.dt`` is the control period (the model's timestep).
        """
        cm, p = self.model, self.params
        ref = inverse_dynamics(cm, upload.waist, upload.joints, upload.contact, upload.zmp, upload.dt)
        ctrl = drive_controls(cm, ref, p)
        qpos, sensors, reason = simulate(cm, initial_state(cm, ref.qpos[0]), ctrl, upload.waist[:, 2], p)
        k = qpos.shape[0]
        current = motor.current(sensors[:, cm.sensor_torque])
        wrench = np.stack([sensors[:, a + 1:a + 10] for a in (cm.sensor_wrench[Side.LEFT], cm.sensor_wrench[Side.RIGHT])],
                          axis=1)
        channels = {
            "current": current,
            "voltage": motor.voltage(current, sensors[:, cm.sensor_speed]),
            "motor_angle": qpos[:, cm.motor_qpos],
            "link_angle": cm.link_angles(qpos),
            "foot_wrench": wrench,
            "imu_quat": qpos[:, 3:7],
            "imu_gyro": sensors[:, self._gyro:self._gyro + 3],
            "imu_acc": sensors[:, self._acc:self._acc + 3],
            "base_pos": qpos[:, 0:3],
            "com": sensors[:, cm.sensor_com:cm.sensor_com + 3],
        }
        channels = {c: np.ascontiguousarray(a, dtype="<f8") for c, a in channels.items()}
        return PlantRun(t=np.arange(k) * upload.dt, channels=channels, status="ok" if reason is None else "failed",
                        reason=reason)
