"""One execution path: the executor protocol, the outcome of a rollout, and
:func:`measure`, which turns the measured channels of a walk into traces and metrics.

Both executors of a gait pattern, the MuJoCo model (:class:`evopolctl.sim.executor.MujocoExecutor`)
and the real robot behind its bridge (:class:`evopolctl.robot.client.adapter.RobotExecutor`), record
the same :data:`CHANNELS` (the simulation from its sensors, the robot from its telemetry) and
hand them to :func:`measure`: "the robot path equals the simulation" holds by construction.

This module is light (numpy only): tasks, the store's domain and the robot's wire format
import it without MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Mapping, Protocol

import numpy as np

from evopolctl.coman import JOINT_NAMES, SEA_JOINTS, SEA_STIFFNESS, Side
from evopolctl.energy import EnergyVariant, walking_energy
from evopolctl.status import RolloutStatus

if TYPE_CHECKING:
    from evopolctl.gait.pattern import GaitPattern

#: Below this total vertical foot force, N, no ZMP is measured (the sample's ZMP is NaN).
MIN_SUPPORT_FORCE = 1.0


@dataclass(frozen=True)
class Outcome:
    """The result of one rollout, from an executor (no reward yet) or a task (judged).

    Attributes
    ----------
    status : RolloutStatus
    reward : float or None
        Set by the task that judged the rollout; None from an executor and for ``aborted``.
    reason : str or None
        Why it failed or was aborted.
    metrics : mapping of str to object
        Scalars and small dicts, JSON-ready.
    traces : mapping of str to ndarray
        Named arrays of the rollout.
    executor : str
        What executed it: ``mujoco``, ``robot tcp://host:port``, or the task's own name.
    """

    status: RolloutStatus = RolloutStatus.OK
    reward: float | None = None
    reason: str | None = None
    metrics: Mapping[str, Any] = field(default_factory=dict)
    traces: Mapping[str, np.ndarray] = field(default_factory=dict, repr=False)
    executor: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "status", RolloutStatus(self.status))


class Executor(Protocol):
    """Anything that executes a gait pattern: the MuJoCo model, or the robot behind its bridge."""

    #: Names the executor in the store (``mujoco``, ``robot tcp://host:port``).
    name: str

    def run(self, pattern: GaitPattern) -> Outcome:
        """Execute ``pattern``: ``ok`` or ``failed`` with traces and metrics from :func:`measure`;
        raises :class:`~evopolctl.errors.RolloutAborted` for a fault that is not the pattern's doing."""


@dataclass(frozen=True)
class Channel:
    """One measured channel: per sample an array of ``shape`` in ``unit``."""

    name: str
    shape: tuple[int, ...]
    unit: str
    description: str


#: What an executor measures at every control step, in this order (the robot's telemetry frame).
CHANNELS: tuple[Channel, ...] = (
    Channel("current", (12,), "A", "winding current per joint"),
    Channel("voltage", (12,), "V", "terminal voltage per joint"),
    Channel("motor_angle", (12,), "rad", "motor-side encoder, joint space"),
    Channel("link_angle", (12,), "rad", "link-side encoder (motor + spring on SEAs)"),
    Channel("foot_wrench", (2, 9), "N, N m, m",
            "left, right: ground reaction force (3) and moment (3) about point (3), world axes, from the ankle F/T"),
    Channel("imu_quat", (4,), "1", "pelvis orientation (w, x, y, z), world frame"),
    Channel("imu_gyro", (3,), "rad/s", "pelvis angular velocity, body frame"),
    Channel("imu_acc", (3,), "m/s^2", "pelvis specific force, body frame"),
    Channel("base_pos", (3,), "m", "waist origin, state estimate, world frame"),
    Channel("com", (3,), "m", "centre of mass, state estimate, world frame"),
)
CHANNEL_NAMES: tuple[str, ...] = tuple(c.name for c in CHANNELS)

_SEA_COLUMNS = np.array([JOINT_NAMES.index(j) for j in SEA_JOINTS])


def quat_to_matrix(quat: np.ndarray) -> np.ndarray:
    """Rotation matrices, shape (n, 3, 3), from (w, x, y, z) quaternions, shape (n, 4)."""
    q = np.asarray(quat, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
    ], axis=-2)


def tilt(quat: np.ndarray) -> np.ndarray:
    """Angle between the body's z axis and the world's, rad, from (w, x, y, z) quaternions (..., 4)."""
    c = 1.0 - 2.0 * (quat[..., 1] ** 2 + quat[..., 2] ** 2)
    return np.arccos(np.clip(c, -1.0, 1.0))


def roll_pitch_yaw(quat: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (x-y-z extrinsic), rad, shape (..., 3), from (w, x, y, z) quaternions."""
    w, x, y, z = np.moveaxis(quat, -1, 0)
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


def measured_zmp(foot_wrench: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """ZMP from the feet's contact wrenches, and the vertical force under each foot.

    Each foot's wrench is one net force f and torque tau at a point p (world frame); the ZMP is
    where the summed wrench has no horizontal moment on the ground plane.

    Parameters
    ----------
    foot_wrench : ndarray, shape (n, 2, 9)
        Left, right: f (N), tau (N m), p (m).

    Returns
    -------
    zmp : ndarray, shape (n, 2)
        m; NaN where the feet carry less than :data:`MIN_SUPPORT_FORCE`.
    force_z : ndarray, shape (n, 2)
        Vertical force under the (left, right) foot, N.
    """
    f, tau, p = foot_wrench[..., 0:3], foot_wrench[..., 3:6], foot_wrench[..., 6:9]
    num = np.zeros((foot_wrench.shape[0], 2))
    for k in range(2):
        num[:, 0] += p[:, k, 0] * f[:, k, 2] - p[:, k, 2] * f[:, k, 0] - tau[:, k, 1]
        num[:, 1] += p[:, k, 1] * f[:, k, 2] - p[:, k, 2] * f[:, k, 1] + tau[:, k, 0]
    fz = np.ascontiguousarray(f[..., 2])
    total = fz.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        zmp = np.where((total > MIN_SUPPORT_FORCE)[:, None], num / total[:, None], np.nan)
    return zmp, fz


def planned_traces(pattern: GaitPattern, n: int) -> dict[str, np.ndarray]:
    """The plan's arrays kept beside a rollout's measurements, its first ``n`` samples."""
    return {
        "com_planned": pattern.com[:n],
        "zmp_ref": pattern.zmp_ref[:n],
        "foot_left": pattern.foot_left[:n],
        "foot_right": pattern.foot_right[:n],
        "contact": pattern.contact[:n],
        "foot_size": pattern.foot_size,
        "phase": pattern.phase[:n],
        "cycle": pattern.cycle[:n],
        "measured": pattern.measured[:n],
    }


def zmp_inside_fraction(pattern: GaitPattern, zmp: np.ndarray, n: int,
                        soles: np.ndarray | None = None) -> float:
    """Fraction of the first ``n`` supported samples (single and double support) whose
    measured ZMP, shape (n, 2), is in the support polygon: of the planned footholds, or with
    ``soles`` (shape (n, 2, 3): the measured (left, right) sole points) of the feet where they are."""
    from evopolctl.gait.pattern import inside_support  # scipy's, kept out of the module's import

    supported = pattern.contact[:n].any(axis=1)
    if not supported.any():
        return 0.0
    if soles is None:
        left, right = (c[:n] for c in pattern.foot_centres())
    else:
        centre = np.array([pattern.foot_center_x, 0.0])
        left, right = soles[:, 0, :2] + centre, soles[:, 1, :2] + centre
    ok = np.isfinite(zmp).all(axis=1)
    inside = ok & inside_support(np.where(ok[:, None], zmp, 0.0), left, right, pattern.contact[:n], pattern.foot_size)
    return float(inside[supported].mean())


def spring_energy(deflection: np.ndarray, stiffness: float, mask: np.ndarray) -> float:
    """Elastic energy put into the springs over the masked steps, J: the sum of the increases of
    (1/2) k x^2 per spring (what the springs store and can give back; their decreases are the same
    up to the energy held at the ends).

    Parameters
    ----------
    deflection : ndarray, shape (k, S)
        Spring deflections, rad, one row per control step.
    stiffness : float
        Nm/rad.
    mask : ndarray of bool, shape (k,)
        Steps to book (an increase counts at the step it ends).
    """
    stored = 0.5 * stiffness * np.asarray(deflection, dtype=float) ** 2
    rise = np.maximum(np.diff(stored, axis=0), 0.0)
    return float(rise[np.asarray(mask, dtype=bool)[1:]].sum())


def sole_points(link_angle: np.ndarray, base_pos: np.ndarray, quat: np.ndarray | None) -> np.ndarray:
    """The (left, right) sole points by leg odometry from the waist pose and link angles, m,
    shape (n, 2, 3); for the plan pass its waist and joints.

    Parameters
    ----------
    link_angle : ndarray, shape (n, 12)
    base_pos : ndarray, shape (n, 3)
    quat : ndarray, shape (n, 4) or None
        Waist orientation (w, x, y, z); None: upright.
    """
    from evopolctl.gait.ik import sole_point  # numpy only; kept out of the module's import for light readers

    rot = None if quat is None else quat_to_matrix(quat)
    return np.stack([sole_point(link_angle[:, 6 * i:6 * i + 6], side, base_pos, rot)
                     for i, side in enumerate((Side.LEFT, Side.RIGHT))], axis=1)


def support_points(soles: np.ndarray, contact: np.ndarray) -> np.ndarray:
    """Mean sole point of the feet in (planned) contact, m, shape (n, 3).

    Parameters
    ----------
    soles : ndarray, shape (n, 2, 3)
        (left, right) sole points (:func:`sole_points`).
    contact : ndarray of bool, shape (n, 2)
    """
    w = np.asarray(contact, dtype=float)
    return (soles * w[..., None]).sum(axis=1) / np.maximum(w.sum(axis=1), 1.0)[:, None]


def com_offsets(com: np.ndarray, com_planned: np.ndarray, support: np.ndarray, support_planned: np.ndarray,
                mask: np.ndarray) -> dict[str, float]:
    """How far the measured CoM is from the plan over the masked samples, horizontally, mm.

    ``world_*``: in the world frame. ``support_*``: relative to the feet on the ground, i.e.
    after taking off how far the feet themselves are from their planned footholds (open-loop
    walking drifts: a foot that slips half a millimetre at lift-off moves every later step).
    Each as the mean and the RMS of the offset's length.
    """
    m = np.asarray(mask, dtype=bool)
    if not m.any():
        return {}
    world = np.linalg.norm((com - com_planned)[m, :2], axis=1)
    rel = np.linalg.norm(((com - support) - (com_planned - support_planned))[m, :2], axis=1)
    return {"world_mean": 1e3 * float(world.mean()), "world_rms": 1e3 * float(np.sqrt((world**2).mean())),
            "support_mean": 1e3 * float(rel.mean()), "support_rms": 1e3 * float(np.sqrt((rel**2).mean()))}


def measure(pattern: GaitPattern, channels: Mapping[str, np.ndarray], *, step: float, energy_variant: EnergyVariant,
            deflection_planned: np.ndarray, reason: str | None, wall_s: float,
            execution: Mapping[str, Any], spring_stiffness: float = SEA_STIFFNESS) -> Outcome:
    """The outcome of an executed pattern from its measured channels: traces, energy, metrics.

    Parameters
    ----------
    pattern : GaitPattern
        What was executed (n samples at ``pattern.dt``).
    channels : mapping of str to ndarray
        Every :data:`CHANNELS` entry, shape (k, *shape), one row per control step of length
        ``step`` from the start (k steps; fewer than planned when the walk ended early).
    step : float
        Control step, s; a whole fraction of ``pattern.dt``. Energy is integrated at this step,
        traces are kept at the pattern's samples.
    energy_variant : EnergyVariant
        The regeneration booking of ``energy_per_cycle`` (docs/energy.md).
    deflection_planned : ndarray, shape (n', 4)
        The spring deflections the feed-forward predicted, rad, at the pattern's samples.
    reason : str or None
        Why the walk ended early (a fall): the outcome is ``failed``; None: ``ok``.
    wall_s : float
        Wall time of the rollout, s.
    execution : mapping
        The executor's own figures (stored as ``metrics["execution"]``).
    spring_stiffness : float
        Of the SEA springs, Nm/rad (for the elastic energy).
    """
    ratio = round(pattern.dt / step)
    k = channels["current"].shape[0]
    current, voltage = channels["current"], channels["voltage"]
    n_cycles = int(np.unique(pattern.cycle[pattern.measured]).size)
    measured_full = np.repeat(pattern.measured, ratio)[:k]
    energy = walking_energy(current, voltage, step, measured_full, max(n_cycles, 1), JOINT_NAMES, energy_variant)
    zmp, fz = measured_zmp(channels["foot_wrench"])

    sel = slice(0, k, ratio)
    n = len(range(*sel.indices(k)))
    link, motor = channels["link_angle"][sel], channels["motor_angle"][sel]
    deflection = link[:, _SEA_COLUMNS] - motor[:, _SEA_COLUMNS]
    quat = channels["imu_quat"][sel]
    traces = {
        "t": pattern.t[:n],
        "current": current[sel],
        "voltage": voltage[sel],
        "power": (current * voltage)[sel],
        "joint_names": np.array(JOINT_NAMES),
        "sea_joint_names": np.array(SEA_JOINTS),
        "motor_angle": motor,
        "link_angle": link,
        "deflection": deflection,
        "deflection_planned": deflection_planned[:n],
        "waist_pos": channels["base_pos"][sel],
        "waist_rpy": roll_pitch_yaw(quat),
        "com": channels["com"][sel],
        "zmp_measured": zmp[sel],
        "foot_force_z": fz[sel],
        "imu_gyro": channels["imu_gyro"][sel],
        "imu_acc": channels["imu_acc"][sel],
        "foot_wrench": channels["foot_wrench"][sel],
        **planned_traces(pattern, n),
    }
    complete = reason is None
    peak = np.rad2deg(np.abs(deflection).max(axis=0))
    spring = offsets = on_feet = None
    if complete:  # of a whole walk only, as its energy (leg odometry over every sample is not free)
        full_deflection = channels["link_angle"][:, _SEA_COLUMNS] - channels["motor_angle"][:, _SEA_COLUMNS]
        spring = spring_energy(full_deflection, spring_stiffness, measured_full) / max(n_cycles, 1)
        soles = sole_points(link, traces["waist_pos"], quat)
        support = support_points(soles, traces["contact"])
        support_planned = support_points(sole_points(pattern.joints[:n], pattern.waist[:n], None), traces["contact"])
        offsets = com_offsets(traces["com"], traces["com_planned"], support, support_planned, traces["measured"])
        on_feet = zmp_inside_fraction(pattern, traces["zmp_measured"], n, soles)
    metrics: dict[str, Any] = {
        "fell": not complete,
        "reason": reason,
        "energy_variant": energy_variant.value,
        "energy_per_cycle": energy.per_cycle if complete else None,
        "energy_by_joint": energy.by_joint if complete else None,
        "energy_variants": {v.value: e for v, e in energy.variants.items()} if complete else None,
        "n_cycles": n_cycles,
        "spring_energy_per_cycle": spring,
        "com_offset_mm": offsets,
        "max_deflection_deg": float(peak.max()),
        "max_deflection_by_joint_deg": dict(zip(SEA_JOINTS, peak.tolist())),
        "zmp_inside_fraction": zmp_inside_fraction(pattern, traces["zmp_measured"], n),
        "zmp_inside_fraction_measured_feet": on_feet,
        "distance_walked": float(traces["com"][-1, 0] - traces["com"][0, 0]),
        "distance_planned": float(pattern.com[-1, 0] - pattern.com[0, 0]),
        "max_tilt_deg": float(np.rad2deg(tilt(quat).max())),
        "max_current_a": float(np.abs(current).max()),
        "max_voltage_v": float(np.abs(voltage).max()),
        "sim_time_s": float(k * step),
        "wall_time_s": wall_s,
        "realtime_factor": float(k * step / wall_s),
        "execution": dict(execution),
    }
    status = RolloutStatus.OK if complete else RolloutStatus.FAILED
    return Outcome(status=status, reason=reason, traces=traces, metrics=metrics)


def not_run(reason: str, by: str, **metrics: Any) -> Outcome:
    """A pattern that was never executed (refused by a check or skipped by the operator):
    ``failed``, without traces; ``metrics["rejected_by"]`` says who refused it."""
    doc = {"fell": False, "reason": reason, "rejected": True, "rejected_by": by, "energy_per_cycle": None,
           "energy_by_joint": None, "energy_variants": None, **metrics}
    return Outcome(status=RolloutStatus.FAILED, reason=reason, metrics=doc)
