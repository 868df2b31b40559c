"""Footsteps and the ZMP reference.

Feet start side by side at x = 0, y = +-step_width / 2 (left at +y). Every step puts the
swing foot ``step_length`` ahead of the stance foot, so each step advances the robot by the
same distance in the same time whatever the CoM policy; the last step (phase 11) puts the
right foot beside the left one. The ZMP reference rests at the stance foot's ZMP point in
single support and moves between the feet with the quintic smoothstep in double support;
standing, it lies midway between the feet.

A foot's position is the point on its sole directly below the ankle axes (z = 0 on the ground).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evopolctl.gait.params import GaitParams
from evopolctl.gait.phases import PHASE_KINDS, Phase, Support, Timeline, support_of
from evopolctl.gait.smooth import quintic
from evopolctl.gait.swing import swing_trajectory


@dataclass(frozen=True)
class FootPlan:
    """Per segment of a :class:`Timeline` (m rows): feet and ZMP at its start and its end, m.

    Attributes
    ----------
    left_from, left_to, right_from, right_to : arrays, shape (m, 2)
        Ankle (x, y) of each foot at the start and the end of the segment.
    zmp_from, zmp_to : arrays, shape (m, 2)
        ZMP reference at the start and the end of the segment.
    """

    left_from: np.ndarray
    left_to: np.ndarray
    right_from: np.ndarray
    right_to: np.ndarray
    zmp_from: np.ndarray
    zmp_to: np.ndarray


def _zmp_point(foot: np.ndarray, side_sign: float, params: GaitParams) -> np.ndarray:
    """The ZMP reference point of a stance foot at ankle (x, y); inward means toward y = 0."""
    return foot + np.array([params.zmp_offset_x, -side_sign * params.zmp_offset_y])


def plan_footsteps(params: GaitParams, timeline: Timeline) -> FootPlan:
    """Footholds and ZMP way-points of every segment of ``timeline``."""
    feet = {Support.LEFT: np.array([0.0, params.step_width / 2]),
            Support.RIGHT: np.array([0.0, -params.step_width / 2])}
    sign = {Support.LEFT: 1.0, Support.RIGHT: -1.0}
    other = {Support.LEFT: Support.RIGHT, Support.RIGHT: Support.LEFT}

    def mid() -> np.ndarray:
        return (_zmp_point(feet[Support.LEFT], 1.0, params) + _zmp_point(feet[Support.RIGHT], -1.0, params)) / 2

    phases = [Phase(p) for p in timeline.phase]
    rows: list[tuple[np.ndarray, ...]] = []
    zmp = mid()
    for k, phase in enumerate(phases):
        support = PHASE_KINDS[phase].support
        before = (feet[Support.LEFT].copy(), feet[Support.RIGHT].copy())
        zmp_from = zmp
        if support is not Support.BOTH:  # single support: the other foot steps
            swing = other[support]
            ahead = 0.0 if phase is Phase.STOP_LEFT_SINGLE else params.step_length
            feet[swing] = np.array([feet[support][0] + ahead, feet[swing][1]])
            zmp = zmp_from = _zmp_point(feet[support], sign[support], params)
        elif phase in (Phase.TRANSFER, Phase.FIRST_DOUBLE, Phase.DOUBLE_LEFT_TO_RIGHT, Phase.DOUBLE_RIGHT_TO_LEFT):
            # Toward the foot that supports next (the following segment is a single support).
            nxt = next(PHASE_KINDS[p].support for p in phases[k + 1:] if PHASE_KINDS[p].support is not Support.BOTH)
            zmp = _zmp_point(feet[nxt], sign[nxt], params)
        elif phase is Phase.STOP_TRANSFER:
            zmp = mid()
        rows.append((*before, feet[Support.LEFT].copy(), feet[Support.RIGHT].copy(), zmp_from, zmp))
    lf, rf, lt, rt, zf, zt = (np.array(col) for col in zip(*rows))
    return FootPlan(left_from=lf, left_to=lt, right_from=rf, right_to=rt, zmp_from=zf, zmp_to=zt)


def zmp_reference(plan: FootPlan, timeline: Timeline, t: np.ndarray) -> np.ndarray:
    """ZMP reference (x, y) at times ``t``, shape (n, 2), m."""
    k = timeline.segment_of(t)
    s, _, _ = quintic((t - timeline.start[k]) / timeline.duration[k])
    return plan.zmp_from[k] + (plan.zmp_to[k] - plan.zmp_from[k]) * s[:, None]


def foot_trajectories(
    plan: FootPlan, timeline: Timeline, t: np.ndarray, clearance: float, touchdown_speed: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sole points of both feet and their contacts at times ``t`` (swing feet by
    :func:`~evopolctl.gait.swing.swing_trajectory` with ``clearance``, m, and ``touchdown_speed``, m/s).

    Returns
    -------
    left, right : arrays, shape (n, 3)
        Sole point below each ankle, m.
    contact : bool array, shape (n, 2)
        Whether the left and the right foot is on the ground (a swing foot is off it for its
        whole single-support phase, lift-off and touch-down instants included).
    """
    k = timeline.segment_of(t)
    tau = (t - timeline.start[k]) / timeline.duration[k]
    contact = np.column_stack(support_of(timeline.phase[k]))
    feet = []
    for j, (fr, to) in enumerate(((plan.left_from, plan.left_to), (plan.right_from, plan.right_to))):
        pos = np.column_stack([fr[k], np.zeros(t.shape[0])])
        i = np.flatnonzero(~contact[:, j])
        pos[i], _, _ = swing_trajectory(tau[i], fr[k[i]], to[k[i]], clearance, timeline.duration[k[i]],
                                        touchdown_speed)
        feet.append(pos)
    return feet[0], feet[1], contact
