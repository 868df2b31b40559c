"""The walking pattern: one object with everything an executor needs, built by :func:`plan_gait`."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.spatial import ConvexHull

from evopolctl.coman import GEOMETRY, GRAVITY, JOINT_NAMES
from evopolctl.gait.com_height import com_height, nominal_policy
from evopolctl.gait.footsteps import foot_trajectories, plan_footsteps, zmp_reference
from evopolctl.gait.body import LOWER_BODY, MassModel, waist_for_com
from evopolctl.gait.params import GaitParams
from evopolctl.gait.phases import Timeline, build_timeline
from evopolctl.gait.zmp import solve_com
from evopolctl.policy import SplinePolicy


def inside_support(points: np.ndarray, left: np.ndarray, right: np.ndarray, contact: np.ndarray,
                   foot_size: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Whether each sample's point lies in the support polygon of soles centred at ``left`` and
    ``right`` (axis-aligned rectangles of ``foot_size``).

    The polygon is the stance sole in single support and the convex hull of both soles in
    double support. The hull of two equal axis-aligned rectangles centred at a and b is the
    rectangle swept along the segment ab, so p is inside iff some s in [0, 1] puts p within
    the half sizes of a + s (b - a) on both axes: an interval intersection, vectorised.

    Parameters
    ----------
    points, left, right : array, shape (n, 2)
        One point per sample, and the (left, right) sole centres, m.
    contact : bool array, shape (n, 2)
        Which soles support; a sample with none is outside.
    foot_size : array, shape (2,)
        Sole length and width, m.
    tol : float
        Points this close outside the boundary count as inside, m.

    Returns
    -------
    inside : bool array, shape (n,)
    """
    p = np.asarray(points, dtype=float)
    a = np.where(contact[:, :1], left, right)
    b = np.where(contact[:, 1:], right, left)
    d = b - a
    half = foot_size / 2 + tol
    lo_off, hi_off = p - a - half, p - a + half  # s * d must lie in [lo_off, hi_off]
    with np.errstate(divide="ignore", invalid="ignore"):
        s1, s2 = lo_off / d, hi_off / d
    s_lo = np.where(d == 0, np.where((lo_off <= 0) & (hi_off >= 0), 0.0, np.inf), np.minimum(s1, s2))
    s_hi = np.where(d == 0, np.where((lo_off <= 0) & (hi_off >= 0), 1.0, -np.inf), np.maximum(s1, s2))
    lo = np.maximum(s_lo.max(axis=1), 0.0)
    hi = np.minimum(s_hi.min(axis=1), 1.0)
    return (lo <= hi) & contact.any(axis=1)


@dataclass(frozen=True, eq=False)
class GaitPattern:
    """A planned gait, n samples at a fixed step. World frame: x forward, y left, z up, metres.

    Attributes
    ----------
    t : (n,) s.  dt : float, s.
    com : (n, 3) CoM position; com_acc : (n, 3) its acceleration, m/s^2.
    zmp_ref : (n, 2) ZMP reference on the ground.
    waist : (n, 3) waist origin (upright, no yaw) that puts the robot's whole-body CoM on ``com``.
    foot_left, foot_right : (n, 3) sole point directly below each ankle (z = 0 on the ground).
    contact : (n, 2) bool, (left, right) on the ground.
    foot_size : (2,) sole length and width.
    phase : (n,) int, :class:`evopolctl.gait.phases.Phase` values.
    cycle : (n,) int, walk-cycle index, -1 outside the walk cycles.
    measured : (n,) bool, True in phases 7..10 of the measured cycles (energy window t1..t2).
    joints : (n, 12) joint references, rad, in ``joint_names`` order.
    joint_names : tuple of str, :data:`evopolctl.coman.JOINT_NAMES`.
    foot_center_x : float, sole centre ahead of the ankle.
    """

    t: np.ndarray
    dt: float
    com: np.ndarray
    com_acc: np.ndarray
    zmp_ref: np.ndarray
    waist: np.ndarray
    foot_left: np.ndarray
    foot_right: np.ndarray
    contact: np.ndarray
    foot_size: np.ndarray
    phase: np.ndarray
    cycle: np.ndarray
    measured: np.ndarray
    joints: np.ndarray
    joint_names: tuple[str, ...] = JOINT_NAMES
    foot_center_x: float = GEOMETRY.foot_x_offset

    @property
    def n(self) -> int:
        return int(self.t.shape[0])

    def foot_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """The planned (left, right) sole centres, shape (n, 2) each, m."""
        off = np.array([self.foot_center_x, 0.0])
        return self.foot_left[:, :2] + off, self.foot_right[:, :2] + off

    def zmp_inside(self, points: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        """Whether each sample's point lies in that sample's planned support polygon
        (:func:`inside_support` of the planned footholds; ``points`` and ``tol`` as there)."""
        return inside_support(points, *self.foot_centres(), self.contact, self.foot_size, tol)

    def support_polygon(self, i: int) -> np.ndarray:
        """Vertices of sample ``i``'s support polygon, counter-clockwise, shape (k, 2), m."""
        corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * self.foot_size / 2
        centres = [c[i] for c, on in zip(self.foot_centres(), self.contact[i]) if on]
        pts = np.concatenate([c + corners for c in centres])
        return pts if len(centres) == 1 else pts[ConvexHull(pts).vertices]

    def summary(self) -> dict[str, object]:
        """A few figures of the pattern (for the CLI): samples, times, distance, heights, margins."""
        window = self.t[self.measured]
        touchdowns = int(np.count_nonzero(self.contact[1:] & ~self.contact[:-1]))
        knees = self.joints[:, [self.joint_names.index(n) for n in self.joint_names if n.endswith("_knee")]]
        return {
            "samples": self.n,
            "dt_s": self.dt,
            "duration_s": float(self.t[-1]),
            "measured_window_s": [float(window[0]), float(window[-1] + self.dt)] if window.size else None,
            "steps": touchdowns,
            "distance_m": round(float((self.foot_left[-1, 0] + self.foot_right[-1, 0]) / 2), 6),
            "com_height_m": [round(float(self.com[:, 2].min()), 6), round(float(self.com[:, 2].max()), 6)],
            "knee_rad": [round(float(knees.min()), 4), round(float(knees.max()), 4)],
            "zmp_ref_inside_support": bool(self.zmp_inside(self.zmp_ref).all()),
        }

    def to_npz_dict(self) -> dict[str, np.ndarray]:
        """The pattern as named arrays (``numpy.savez``; no pickles needed to load them)."""
        return {
            "t": self.t, "dt": np.float64(self.dt), "com": self.com, "com_acc": self.com_acc,
            "zmp_ref": self.zmp_ref, "waist": self.waist, "foot_left": self.foot_left,
            "foot_right": self.foot_right, "contact": self.contact, "foot_size": self.foot_size,
            "foot_center_x": np.float64(self.foot_center_x), "phase": self.phase, "cycle": self.cycle,
            "measured": self.measured, "joints": self.joints, "joint_names": np.array(self.joint_names),
        }


@lru_cache(maxsize=8)
def _layout(params: GaitParams) -> tuple[Timeline, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """What no policy changes, made once per ``params`` (a learning run plans hundreds of gaits
    with the same): the timeline, the sample times ``t`` (n,), s, the ZMP reference (n, 2), the
    sole points of both feet (n, 3) each, m, and the contacts (n, 2). The arrays are shared by
    every pattern of ``params``, so they are read-only."""
    timeline = build_timeline(params)
    n = int(np.floor(timeline.total / params.dt + 1e-9)) + 1
    t = np.arange(n) * params.dt
    feet = plan_footsteps(params, timeline)
    arrays = (t, zmp_reference(feet, timeline, t),
              *foot_trajectories(feet, timeline, t, params.swing_clearance, params.touchdown_speed))
    for a in arrays:
        a.flags.writeable = False
    return (timeline, *arrays)


def plan_gait(params: GaitParams, policy: SplinePolicy | None = None, body: MassModel = LOWER_BODY) -> GaitPattern:
    """Plan a whole gait: phases, footsteps, ZMP reference, CoM, feet and joint references.

    Parameters
    ----------
    params : GaitParams
    policy : SplinePolicy, optional
        Cyclic CoM-height policy over one walk cycle, values in [0, 1] [default: the constant
        nominal height].
    body : MassModel
        The robot's mass distribution: the waist is placed so that its whole-body CoM follows
        the plan [default: COMAN's lower body].

    Raises
    ------
    GaitError
        The policy is unusable, the ZMP system loses diagonal dominance, or the IK cannot reach
        a pose within the joint limits (the message names the sample and the leg).
    """
    timeline, t, zmp, foot_left, foot_right, contact = _layout(params)
    dt = params.dt
    z, _, zdd = com_height(t, params, timeline, nominal_policy(params) if policy is None else policy)
    # The robot is at rest on its ZMP at both ends (long waits make the boundary immaterial).
    xy = solve_com(zmp, z, zdd, dt, zmp[0], zmp[-1])
    xy_acc = (xy - zmp) * ((zdd + GRAVITY) / z)[:, None]  # eq. 6 solved for p''
    com = np.column_stack([xy, z])
    waist, joints = waist_for_com(body, com, foot_left, foot_right, knee_min=params.knee_min, t=t)
    k = timeline.segment_of(t)
    cycle = timeline.cycle[k]
    return GaitPattern(
        t=t, dt=dt, com=com, com_acc=np.column_stack([xy_acc, zdd]), zmp_ref=zmp, waist=waist,
        foot_left=foot_left, foot_right=foot_right, contact=contact,
        foot_size=np.array([GEOMETRY.foot_length, GEOMETRY.foot_width]),
        phase=timeline.phase[k], cycle=cycle, measured=cycle >= 0, joints=joints,
    )
