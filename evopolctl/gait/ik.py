"""Forward and inverse kinematics of COMAN's legs, vectorised over samples.

The chain (evopolctl.coman, parent to child; left leg at +y, the right mirrored):
waist -> hip pitch (+y) at (0, +-hip_pitch_y, 0) -> hip roll (+x) at (0, +-hip_roll_y, 0)
-> hip yaw (+z) at z -roll_to_yaw_z -> knee (+y) at z -yaw_to_knee_z -> ankle roll (+x) at
z -shank -> ankle pitch (+y) at the same point -> sole at z -ankle_to_sole.

The three hip axes meet at one point (the lateral offsets lie along the pitch axis, the yaw
axis passes through the roll joint), and both ankle axes meet at the ankle, so the leg is a
spherical hip, a knee and a two-axis ankle. The IK is closed form: the knee from the
hip-ankle distance, the ankle roll and pitch from that vector seen in the foot frame (roll
comes before pitch going down the leg, unlike the textbook pitch-roll ankle), and the hip from
the remaining rotation, decomposed in COMAN's pitch-roll-yaw order (not the textbook yaw-roll-pitch).
Branch: knee flexed (>= 0), |hip roll| and |ankle roll| below 90 degrees.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from evopolctl.coman import GEOMETRY, LEG_JOINTS, LegGeometry, Side, joint_limits
from evopolctl.errors import GaitError


def _rot(axis: int, angle: np.ndarray) -> np.ndarray:
    """Rotations about a coordinate axis (0 x, 1 y, 2 z), shape (n, 3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    r = np.zeros(np.shape(angle) + (3, 3))
    r[..., axis, axis] = 1.0
    r[..., i, i] = c
    r[..., j, j] = c
    r[..., i, j] = -s
    r[..., j, i] = s
    return r


def _turn(r: np.ndarray, axis: int, angle: np.ndarray) -> np.ndarray:
    """``r @ _rot(axis, angle)`` by columns, shape (n, 3, 3): two columns mix, one stays."""
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    out = np.empty_like(r)
    out[:, :, axis] = r[:, :, axis]
    out[:, :, i] = r[:, :, i] * c + r[:, :, j] * s
    out[:, :, j] = r[:, :, j] * c - r[:, :, i] * s
    return out


def _apply(r: np.ndarray, v) -> np.ndarray:
    """Rotate vectors: (n, 3, 3) times (3,) or (n, 3) -> (n, 3)."""
    return np.einsum("nij,nj->ni", r, np.broadcast_to(v, r.shape[:-1]))


def _frames(n: int, rot: np.ndarray | None) -> np.ndarray:
    return np.broadcast_to(np.eye(3), (n, 3, 3)) if rot is None else np.asarray(rot, dtype=float)


class LegChain(NamedTuple):
    """Points along one leg, world frame, each shape (n, 3), m; and the foot frame (n, 3, 3)."""

    hip: np.ndarray  # where the three hip axes meet
    knee: np.ndarray
    ankle: np.ndarray  # where both ankle axes meet
    sole: np.ndarray  # sole point directly below the ankle axes
    foot_rot: np.ndarray


#: The leg's links in chain order, each entered through the joint of LEG_JOINTS at the same place.
LEG_LINKS: tuple[str, ...] = ("hip_motor", "thigh_upper", "thigh_lower", "shank", "foot_motor", "foot")


def link_frames(
    q: np.ndarray,
    side: Side,
    waist_pos: np.ndarray | None = None,
    waist_rot: np.ndarray | None = None,
    geometry: LegGeometry = GEOMETRY,
) -> tuple[np.ndarray, np.ndarray]:
    """Frames of one leg's links (:data:`LEG_LINKS`), joint by joint along the chain.

    A link's frame sits on its joint's axis and turns with the joint (as MJCF bodies do).

    Parameters
    ----------
    q : array, shape (n, 6)
        Joint angles in :data:`evopolctl.coman.LEG_JOINTS` order (hip pitch, hip roll, hip yaw,
        knee, ankle roll, ankle pitch), rad.
    side : Side
    waist_pos : array, shape (n, 3), optional
        Waist origin, m [default: the origin].
    waist_rot : array, shape (n, 3, 3), optional
        Waist orientation [default: upright, no yaw].

    Returns
    -------
    pos : array, shape (n, 6, 3)
        Link frame origins, world frame, m.
    rot : array, shape (n, 6, 3, 3)
        Link frame orientations.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    n = q.shape[0]
    g, s = geometry, side.sign
    # (offset from the previous link's frame, axis) per link
    chain = (((0.0, s * g.hip_pitch_y, 0.0), 1), ((0.0, s * g.hip_roll_y, 0.0), 0),
             ((0.0, 0.0, -g.roll_to_yaw_z), 2), ((0.0, 0.0, -g.yaw_to_knee_z), 1),
             ((0.0, 0.0, -g.shank), 0), ((0.0, 0.0, 0.0), 1))
    pos, rot = np.empty((n, 6, 3)), np.empty((n, 6, 3, 3))
    p = np.zeros((n, 3)) if waist_pos is None else np.asarray(waist_pos, dtype=float)
    r = _frames(n, waist_rot)
    for i, (offset, axis) in enumerate(chain):
        p = p + _apply(r, offset)
        r = _turn(r, axis, q[:, i])
        pos[:, i], rot[:, i] = p, r
    return pos, rot


def fk(
    q: np.ndarray,
    side: Side,
    waist_pos: np.ndarray | None = None,
    waist_rot: np.ndarray | None = None,
    geometry: LegGeometry = GEOMETRY,
) -> LegChain:
    """Forward kinematics of one leg: the points the IK works with. Parameters as
    :func:`link_frames`."""
    pos, rot = link_frames(q, side, waist_pos, waist_rot, geometry)
    sole = pos[:, 5] + _apply(rot[:, 5], [0.0, 0.0, -geometry.ankle_to_sole])
    return LegChain(hip=pos[:, 1], knee=pos[:, 3], ankle=pos[:, 4], sole=sole, foot_rot=rot[:, 5])


def _where(i: int, t: np.ndarray | None, side: Side) -> str:
    when = "" if t is None else f" (t = {t[i]:.3f} s)"
    return f"sample {i}{when}, {'left' if side is Side.LEFT else 'right'} leg"


def ik(
    waist_pos: np.ndarray,
    foot_pos: np.ndarray,
    side: Side,
    waist_rot: np.ndarray | None = None,
    foot_rot: np.ndarray | None = None,
    knee_min: float = 0.0,
    t: np.ndarray | None = None,
    check_limits: bool = True,
    geometry: LegGeometry = GEOMETRY,
) -> np.ndarray:
    """Inverse kinematics of one leg: joint angles that put the sole at ``foot_pos``.

    Parameters
    ----------
    waist_pos : array, shape (n, 3)
        Waist origin, m.
    foot_pos : array, shape (n, 3)
        Sole point directly below the ankle axes, m.
    side : Side
    waist_rot, foot_rot : arrays, shape (n, 3, 3), optional
        Orientations [default: upright waist, flat foot, no yaw].
    knee_min : float
        Least knee flexion accepted, rad: a pose that needs a straighter knee is out of reach.
    t : array, shape (n,), optional
        Sample times, s, named in error messages.
    check_limits : bool
        Refuse joint angles outside :func:`evopolctl.coman.joint_limits`.

    Returns
    -------
    q : array, shape (n, 6)
        Joint angles in LEG_JOINTS order, rad.

    Raises
    ------
    GaitError
        A pose is out of reach or a joint leaves its limits; the message names the first such
        sample and the leg.
    """
    waist_pos = np.atleast_2d(np.asarray(waist_pos, dtype=float))
    foot_pos = np.atleast_2d(np.asarray(foot_pos, dtype=float))
    n = waist_pos.shape[0]
    g = geometry
    l1, l2 = g.thigh, g.shank
    rw, rf = _frames(n, waist_rot), _frames(n, foot_rot)
    hip = waist_pos + _apply(rw, [0.0, side.sign * g.hip_y, 0.0])
    ankle = foot_pos + _apply(rf, [0.0, 0.0, g.ankle_to_sole])
    r = np.einsum("nji,nj->ni", rf, hip - ankle)  # ankle -> hip in the foot frame

    d = np.linalg.norm(r, axis=1)
    d_max = np.sqrt(l1**2 + l2**2 + 2 * l1 * l2 * np.cos(knee_min))
    d_min = abs(l1 - l2)
    bad = (d > d_max) | (d < d_min)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise GaitError(f"{_where(i, t, side)}: ankle out of reach: hip-ankle distance {d[i]:.5f} m "
                        f"outside [{d_min:.5f}, {d_max:.5f}] m (knee flexion at least {knee_min:g} rad)")
    knee = np.arccos(np.clip((d**2 - l1**2 - l2**2) / (2 * l1 * l2), -1.0, 1.0))
    # v: ankle -> hip in the frame after the ankle roll, (-l1 sin knee, 0, l1 cos knee + l2).
    vx, vz = -l1 * np.sin(knee), l1 * np.cos(knee) + l2
    sin_roll = r[:, 1] / vz
    bad = np.abs(sin_roll) > 1.0
    if np.any(bad):
        i = int(np.argmax(bad))
        raise GaitError(f"{_where(i, t, side)}: ankle out of reach: the hip lies {r[i, 1]:.5f} m to the side "
                        f"of the foot, more than the leg's {vz[i]:.5f} m allow")
    ankle_roll = np.arcsin(sin_roll)
    ankle_pitch = np.arctan2(vx, vz * np.cos(ankle_roll)) - np.arctan2(r[:, 0], r[:, 2])
    ankle_pitch = (ankle_pitch + np.pi) % (2 * np.pi) - np.pi
    # Hip: R_y(pitch) R_x(roll) R_z(yaw) = Rw^T Rf R_y(-ankle_pitch) R_x(-ankle_roll) R_y(-knee).
    m = (np.swapaxes(rw, 1, 2) @ rf @ _rot(1, -ankle_pitch) @ _rot(0, -ankle_roll) @ _rot(1, -knee))
    hip_roll = np.arctan2(-m[:, 1, 2], np.hypot(m[:, 1, 0], m[:, 1, 1]))
    hip_yaw = np.arctan2(m[:, 1, 0], m[:, 1, 1])
    hip_pitch = np.arctan2(m[:, 0, 2], m[:, 2, 2])
    q = np.column_stack([hip_pitch, hip_roll, hip_yaw, knee, ankle_roll, ankle_pitch])
    if check_limits:
        check_joint_limits(q, side, t)
    return q


def check_joint_limits(q: np.ndarray, side: Side, t: np.ndarray | None = None) -> None:
    """Raise GaitError naming the first sample, the leg and the joint outside its limits.

    Parameters
    ----------
    q : array, shape (n, 6)
        Joint angles of one leg in LEG_JOINTS order, rad.
    """
    lims = np.array([joint_limits(f"{side.value}_{j}") for j in LEG_JOINTS])
    bad = (q < lims[:, 0]) | (q > lims[:, 1])
    if np.any(bad):
        i = int(np.argmax(bad.any(axis=1)))
        j = int(np.argmax(bad[i]))
        raise GaitError(f"{_where(i, t, side)}: {LEG_JOINTS[j]} = {q[i, j]:.4f} rad outside its limits "
                        f"[{lims[j, 0]:.4f}, {lims[j, 1]:.4f}]")
