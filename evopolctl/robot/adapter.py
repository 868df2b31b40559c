"""The hardware executor: runs a gait pattern on COMAN through its bridge.

:class:`RobotExecutor` has the :class:`~evopolctl.sim.executor.Executor` interface of the
simulation executor and returns the same :class:`~evopolctl.sim.executor.SimOutcome`, with the
traces and metrics computed from the measured telemetry: the energy from the measured current
and voltage through :func:`evopolctl.energy.walking_energy`, the ZMP from the feet's wrenches,
tilt from the IMU. Per rollout:

1. safety checks (:mod:`evopolctl.robot.safety`); an unsafe pattern is never sent: the outcome
   is ``failed`` with the reason "unsafe: ..." and ``metrics["rejected"] = True``;
2. the operator confirms (:mod:`evopolctl.robot.operator`): run, skip (a ``failed`` outcome,
   "skipped by the operator"), or abort (:class:`RobotAborted`, code ``operator``);
3. one session with the bridge: connect and authenticate, upload, arm, start, receive the
   checked telemetry until DONE. A fall the robot side reports gives a ``failed`` outcome, as
   in simulation.

Any fault on the way (connection, version, authentication, heartbeat, telemetry gap or stall,
a bad reading, an e-stop of the robot side) raises :class:`~evopolctl.robot.errors.RobotAborted`
(an :class:`evopolctl.errors.RolloutAborted`) with the reason and the telemetry received so
far: an aborted rollout never becomes a SimOutcome, so it can never be given a reward.
"""

from __future__ import annotations

import itertools
import os
import time
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any

import numpy as np

from evopolctl.coman import JOINT_NAMES, SEA_JOINTS, Side
from evopolctl.energy import walking_energy
from evopolctl.errors import BadInput
from evopolctl.robot.auth import load_secret
from evopolctl.robot.client import BridgeClient, ClientTiming, Recording
from evopolctl.robot.errors import AbortCode, RobotAborted
from evopolctl.robot.operator import ConsolePrompt, Decision, Operator, RolloutSummary
from evopolctl.robot.protocol import Capabilities, Upload, parse_address, upload_digest
from evopolctl.robot.safety import SafetyLimits, SafetyReport, check_pattern
from evopolctl.sim.executor import (RolloutStatus, SimOutcome, measured_zmp, planned_traces, roll_pitch_yaw, tilt,
                                    zmp_inside_fraction)
from evopolctl.sim.params import SimParams

if TYPE_CHECKING:
    from evopolctl.gait.pattern import GaitPattern

_SEA_COLUMNS = np.array([JOINT_NAMES.index(j) for j in SEA_JOINTS])
#: ``measured_zmp`` reads each foot's contact-sensor block (found, force, torque, point) at these
#: offsets; the telemetry's foot_wrench carries the same nine values per foot.
_WRENCH_LAYOUT = SimpleNamespace(sensor_wrench={Side.LEFT: 0, Side.RIGHT: 10})


def phase_table(pattern: GaitPattern) -> np.ndarray:
    """The pattern's phases as rows (phase number, first sample, sample count, walk cycle), int64."""
    key = np.column_stack([pattern.phase, pattern.cycle])
    starts = np.flatnonzero(np.r_[True, (key[1:] != key[:-1]).any(axis=1)])
    counts = np.diff(np.r_[starts, pattern.n])
    return np.column_stack([pattern.phase[starts], starts, counts, pattern.cycle[starts]]).astype("<i8")


def make_upload(pattern: GaitPattern, label: str) -> Upload:
    """The UPLOAD message of a pattern (references, planned waist, ZMP and contact, phase table)."""
    arrays = {
        "joints": np.ascontiguousarray(pattern.joints, dtype="<f8"),
        "waist": np.ascontiguousarray(pattern.waist, dtype="<f8"),
        "zmp": np.ascontiguousarray(pattern.zmp_ref, dtype="<f8"),
        "contact": np.ascontiguousarray(pattern.contact, dtype=bool),
        "phases": phase_table(pattern),
    }
    return Upload(rollout=label, dt=float(pattern.dt), joint_names=list(pattern.joint_names),
                  digest=upload_digest(float(pattern.dt), *arrays.values()), **arrays)


class RobotExecutor:
    """Executes gait patterns on the robot behind a bridge (``tcp://HOST:PORT``).

    Parameters
    ----------
    address : str
        The bridge, ``tcp://HOST:PORT``.
    secret : bytes, optional
        The shared secret [default: :func:`~evopolctl.robot.auth.load_secret`].
    sim_params : SimParams, optional
        The ``[sim]`` table: the model that predicts spring deflections for the safety check,
        and the energy variant of the reward.
    limits : SafetyLimits, optional
    operator : Operator, optional
        Asked before each rollout [default: :class:`~evopolctl.robot.operator.ConsolePrompt`].
    timing : ClientTiming, optional
    """

    name = "robot"

    def __init__(self, address: str, *, secret: bytes | None = None, sim_params: SimParams | None = None,
                 limits: SafetyLimits | None = None, operator: Operator | None = None,
                 timing: ClientTiming | None = None):
        parse_address(address)
        self.address = address
        self.secret = load_secret() if secret is None else secret
        self.sim_params = sim_params or SimParams()
        self.limits = limits or SafetyLimits()
        self.operator = operator or ConsolePrompt()
        self.timing = timing or ClientTiming()
        self._count = itertools.count(1)
        #: The telemetry of the last rollout that streamed (for benchmarks and diagnosis).
        self.last_recording: Recording | None = None

    def run(self, pattern: GaitPattern, *, label: str | None = None) -> SimOutcome:
        """Check, confirm and run ``pattern`` on the robot; see the module docstring.

        Parameters
        ----------
        pattern : GaitPattern
            At the bridge's control period (1 ms on COMAN).
        label : str, optional
            Names the rollout for the operator and the bridge's log [default: ``<pid>-<n>``].

        Raises
        ------
        RobotAborted
            The rollout did not run to its end (any fault, or the operator aborted).
        BadInput
            The pattern's dt is not the bridge's control period.
        """
        label = label or f"{os.getpid()}-{next(self._count)}"
        wall0 = time.perf_counter()
        report = check_pattern(pattern, self.limits, self.sim_params)
        if not report.ok:
            return _not_run(f"unsafe: {report.reason}", "safety", report)
        summary = RolloutSummary.of(label, self.address, pattern, report, float(np.rad2deg(self.limits.deflection_limit)))
        decision = self.operator.confirm(summary)
        if decision is Decision.SKIP:
            return _not_run("skipped by the operator", "operator", report)
        if decision is Decision.ABORT:
            raise RobotAborted(AbortCode.OPERATOR, f"the operator aborted before {label}")
        upload = make_upload(pattern, label)
        with BridgeClient(self.address, self.secret, self.timing) as client:
            caps = client.connect()
            if abs(caps.control_period - pattern.dt) > 1e-12:
                raise BadInput(f"gait.dt: the pattern's {pattern.dt:g} s is not the robot's control period "
                               f"{caps.control_period:g} s")
            client.upload(upload)
            client.arm(upload.digest)
            rec = client.run()
        self.last_recording = rec
        return self._outcome(pattern, rec, report, caps, time.perf_counter() - wall0)

    def _outcome(self, pattern: GaitPattern, rec: Recording, report: SafetyReport, caps: Capabilities,
                 wall: float) -> SimOutcome:
        """The SimOutcome of a streamed rollout, measured as MujocoExecutor measures a simulated one."""
        k, dt = rec.n, pattern.dt
        ch = rec.channels
        current, voltage = ch["current"], ch["voltage"]
        n_cycles = int(np.unique(pattern.cycle[pattern.measured]).size)
        energy = walking_energy(current, voltage, dt, pattern.measured[:k], max(n_cycles, 1), JOINT_NAMES,
                                self.sim_params.energy_variant)
        blocks = np.zeros((k, 20))
        blocks[:, 1:10], blocks[:, 11:20] = ch["foot_wrench"][:, 0], ch["foot_wrench"][:, 1]
        zmp, fz = measured_zmp(_WRENCH_LAYOUT, blocks)
        deflection = ch["link_angle"][:, _SEA_COLUMNS] - ch["motor_angle"][:, _SEA_COLUMNS]
        traces = {
            "t": pattern.t[:k],
            "current": current,
            "voltage": voltage,
            "power": current * voltage,
            "joint_names": np.array(JOINT_NAMES),
            "sea_joint_names": np.array(SEA_JOINTS),
            "motor_angle": ch["motor_angle"],
            "link_angle": ch["link_angle"],
            "deflection": deflection,
            "deflection_planned": report.prediction.deflection[:k],
            "waist_pos": ch["base_pos"],
            "waist_rpy": roll_pitch_yaw(ch["imu_quat"]),
            "com": ch["com"],
            "zmp_measured": zmp,
            "foot_force_z": fz,
            **planned_traces(pattern, k),
            "imu_gyro": ch["imu_gyro"],
            "imu_acc": ch["imu_acc"],
            "foot_wrench": ch["foot_wrench"],
        }
        complete = rec.status == "ok"
        metrics: dict[str, Any] = {
            "fell": not complete,
            "reason": rec.reason,
            "energy_variant": self.sim_params.energy_variant.value,
            "energy_per_cycle": energy.per_cycle if complete else None,
            "energy_by_joint": energy.by_joint if complete else None,
            "energy_variants": {v.value: e for v, e in energy.variants.items()} if complete else None,
            "n_cycles": n_cycles,
            "max_deflection_deg": float(np.rad2deg(np.abs(deflection).max())),
            "max_deflection_by_joint_deg": dict(zip(SEA_JOINTS, np.rad2deg(np.abs(deflection).max(axis=0)).tolist())),
            "zmp_inside_fraction": zmp_inside_fraction(pattern, zmp, k),
            "distance_walked": float(ch["com"][-1, 0] - ch["com"][0, 0]),
            "distance_planned": float(pattern.com[-1, 0] - pattern.com[0, 0]),
            "max_tilt_deg": float(np.rad2deg(tilt(ch["imu_quat"]).max())),
            "max_current_a": float(np.abs(current).max()),
            "max_voltage_v": float(np.abs(voltage).max()),
            "sim_time_s": float(k * dt),
            "wall_time_s": wall,
            "realtime_factor": float(k * dt / wall),
            "rejected": False,
            "safety": report.as_dict(),
            "robot": {"bridge": caps.bridge, "emulated": caps.emulated, "frames": k,
                      "chunks": int(rec.latency_ns.size), "bytes_in": rec.bytes_in,
                      "max_chunk_gap_ms": float(np.diff(rec.arrival_ns).max() / 1e6) if rec.arrival_ns.size > 1 else 0.0},
        }
        status = RolloutStatus.OK if complete else RolloutStatus.FAILED
        return SimOutcome(status=status, reason=rec.reason, traces=traces, metrics=metrics)


def _not_run(reason: str, by: str, report: SafetyReport) -> SimOutcome:
    """A pattern that was never sent: a ``failed`` outcome without traces."""
    metrics = {"fell": False, "reason": reason, "rejected": True, "rejected_by": by, "energy_per_cycle": None,
               "energy_by_joint": None, "energy_variants": None, "safety": report.as_dict()}
    return SimOutcome(status=RolloutStatus.FAILED, reason=reason, traces={}, metrics=metrics)
