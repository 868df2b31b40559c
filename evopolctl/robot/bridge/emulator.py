"""The emulator: the bridge (:mod:`evopolctl.robot.bridge.server`) backed by the MuJoCo model of COMAN.

:class:`MujocoPlant` runs an uploaded pattern exactly as
:class:`~evopolctl.sim.executor.MujocoExecutor` does, under the same controller (``[sim]
controller``: :func:`evopolctl.sim.executor.prepare`, chunked simulation with fall and
divergence checks, on the same compiled physics), so the telemetry it streams is bit for bit
what the simulation executor measures: the channels come from the same
:func:`evopolctl.sim.executor.channels`.

The control period is the model's timestep (1 kHz by default). At ARM the plant computes the
controller's references (the feed-forward of the planned motion); at START it simulates and
streams: each chunk of :func:`evopolctl.sim.executor.simulate_chunks` (``check_interval`` s)
is handed to the bridge as soon as it is simulated, as a real controller fills its telemetry
buffer.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator

import numpy as np

import evopolctl
from evopolctl.coman import DRIVE, SEA_DEFLECTION_LIMIT, GRAVITY, joint_limit_arrays
from evopolctl.robot.bridge.plant import End, Frames
from evopolctl.robot.protocol import ReadingRange, Upload
from evopolctl.sim.controller import ComanReferences
from evopolctl.sim.executor import channels, prepare, simulate_chunks
from evopolctl.sim.model import load_model
from evopolctl.sim.params import SimParams

#: Supply voltage, V: no terminal voltage reading can exceed it (coman-facts: 48 V appears for the supply).
SUPPLY_VOLTAGE = 48.0
#: Full scales of the pelvis IMU: 2000 deg/s and 16 g, usual for MEMS parts.
GYRO_RANGE = float(np.deg2rad(2000.0))
ACC_RANGE = 16.0 * GRAVITY
#: Encoder readings may pass the joint limits by this much (the limits are soft constraints), rad.
ENCODER_MARGIN = 0.05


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
        self.model = load_model(p)
        self.control_period = self.model.timestep
        self.name = f"evopolctl {evopolctl.__version__} MuJoCo emulator of COMAN ({1 / self.control_period:g} Hz)"
        self._armed: tuple[bytes, np.ndarray | ComanReferences, np.ndarray] | None = None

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

    def arm(self, upload: Upload) -> None:
        """Compute the references of ``upload`` under the plant's controller and its initial state
        (the upload's dt is the control period)."""
        drive = prepare(self.model, upload.waist, upload.joints, upload.contact, upload.zmp, self.params)
        inputs = drive.inputs if isinstance(drive.inputs, ComanReferences) else drive.inputs(0, upload.n)
        self._armed = (upload.digest, inputs, drive.state0)

    def stream(self, upload: Upload, stop: threading.Event) -> Iterator[Frames | End]:
        """Simulate the armed ``upload`` and yield each chunk of frames as soon as it is simulated."""
        if self._armed is None or self._armed[0] != upload.digest:
            raise RuntimeError("stream: the upload is not the armed one")
        _, ctrl, state0 = self._armed
        first, reason = 0, None
        for qpos, sensors, reason in simulate_chunks(self.model, state0, ctrl, upload.waist[:, 2], self.params):
            if stop.is_set():
                return
            seq = np.arange(first, first + qpos.shape[0], dtype=np.uint64)
            measured = {c: np.ascontiguousarray(a, dtype="<f8") for c, a in channels(self.model, qpos, sensors).items()}
            yield Frames(seq=seq, t=np.arange(first, first + qpos.shape[0]) * upload.dt, channels=measured)
            first += qpos.shape[0]
        yield End(status="ok" if reason is None else "failed", reason=reason, n_frames=first)
