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


def _turn(r: np.ndarray, axis: int, angle: np.ndarray) -> np.ndarray:
    """``r @ _rot(axis, angle)`` by columns, shape (n, 3, 3): two columns mix, one stays."""
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    out = np.empty_like(r)
    out[:, :, axis] = r[:, :, axis]
    out[:, :, i] = r[:, :, i] * c + r[:, :, j] * s
    out[:, :, j] = r[:, :, j] * c - r[:, :, i] * s
    return out


def _apply(r: np.ndarray | None, v) -> np.ndarray:
    """Rotate vectors: (n, 3, 3) times (3,) or (n, 3) -> (n, 3); None is no rotation (v as it is)."""
    if r is None:
        return np.asarray(v, dtype=float)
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


def leg_chain(side: Side, geometry: LegGeometry = GEOMETRY) -> tuple[tuple[tuple[float, float, float], int], ...]:
    """Each link of :data:`LEG_LINKS`: its joint's offset from the previous link's frame (the
    waist's for the first), m, and its joint's axis (0 x, 1 y, 2 z)."""
    g, s = geometry, side.sign
    return (((0.0, s * g.hip_pitch_y, 0.0), 1), ((0.0, s * g.hip_roll_y, 0.0), 0),
            ((0.0, 0.0, -g.roll_to_yaw_z), 2), ((0.0, 0.0, -g.yaw_to_knee_z), 1),
            ((0.0, 0.0, -g.shank), 0), ((0.0, 0.0, 0.0), 1))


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
    pos, rot = np.empty((n, 6, 3)), np.empty((n, 6, 3, 3))
    p = np.zeros((n, 3)) if waist_pos is None else np.asarray(waist_pos, dtype=float)
    r = _frames(n, waist_rot)
    for i, (offset, axis) in enumerate(leg_chain(side, geometry)):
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


def sole_point(
    q: np.ndarray,
    side: Side,
    waist_pos: np.ndarray,
    waist_rot: np.ndarray | None = None,
    geometry: LegGeometry = GEOMETRY,
) -> np.ndarray:
    """The sole point of one leg (:attr:`LegChain.sole` of :func:`fk`), world frame, m, shape
    (n, 3): the sole's offset turned joint by joint up the chain, one vector per sample instead
    of every link's frame (a quarter of :func:`fk`'s time; the same point to about 1e-15 m).
    Parameters as :func:`link_frames`.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    cos, sin = np.cos(q), np.sin(q)
    v = np.zeros((q.shape[0], 3))
    v[:, 2] = -geometry.ankle_to_sole
    for i, (offset, axis) in reversed(list(enumerate(leg_chain(side, geometry)))):
        a, b = [(1, 2), (2, 0), (0, 1)][axis]
        va, vb = v[:, a].copy(), v[:, b]  # column b is read whole before it is written
        v[:, a] = cos[:, i] * va - sin[:, i] * vb  # the joint's rotation, then its offset in the parent link
        v[:, b] = sin[:, i] * va + cos[:, i] * vb
        v += offset
    return np.asarray(waist_pos, dtype=float) + _apply(waist_rot, v)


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
    cos, sin = leg_trig(waist_pos, foot_pos, side, waist_rot, foot_rot, knee_min, t, geometry)
    q = np.arctan2(sin, cos)
    if check_limits:
        check_joint_limits(q, side, t)
    return q


def leg_trig(waist_pos: np.ndarray, foot_pos: np.ndarray, side: Side, waist_rot: np.ndarray | None = None,
             foot_rot: np.ndarray | None = None, knee_min: float = 0.0, t: np.ndarray | None = None,
             geometry: LegGeometry = GEOMETRY) -> tuple[np.ndarray, np.ndarray]:
    """The cosines and sines of the joint angles :func:`ik` returns (its angles are their
    ``arctan2``), each shape (n, 6), in LEG_JOINTS order; parameters as :func:`ik`.

    Each follows from the pose algebraically: numpy's float64 ``cos`` and ``sin`` are 5 to 10
    times slower than ``arctan2``, and the walking planner's CoM needs these, not the angles.

    Raises
    ------
    GaitError
        A pose is out of reach (the message names the first such sample and the leg).
    """
    waist_pos = np.atleast_2d(np.asarray(waist_pos, dtype=float))
    foot_pos = np.atleast_2d(np.asarray(foot_pos, dtype=float))
    n = waist_pos.shape[0]
    g = geometry
    l1, l2 = g.thigh, g.shank
    # None stays None: the walking planner's upright waist and flat feet skip every rotation
    rw = None if waist_rot is None else np.asarray(waist_rot, dtype=float)
    rf = None if foot_rot is None else np.asarray(foot_rot, dtype=float)
    hip = waist_pos + _apply(rw, [0.0, side.sign * g.hip_y, 0.0])
    ankle = foot_pos + _apply(rf, [0.0, 0.0, g.ankle_to_sole])
    r = hip - ankle if rf is None else np.einsum("nji,nj->ni", rf, hip - ankle)  # ankle -> hip in the foot frame
    rx, ry, rz = np.ascontiguousarray(r.T)  # whole rows: the arithmetic below runs on contiguous memory

    d = np.sqrt(rx * rx + ry * ry + rz * rz)
    d_max = np.sqrt(l1**2 + l2**2 + 2 * l1 * l2 * np.cos(knee_min))
    d_min = abs(l1 - l2)
    bad = (d > d_max) | (d < d_min)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise GaitError(f"{_where(i, t, side)}: ankle out of reach: hip-ankle distance {d[i]:.5f} m "
                        f"outside [{d_min:.5f}, {d_max:.5f}] m (knee flexion at least {knee_min:g} rad)")
    cos_knee = np.clip((d * d - l1**2 - l2**2) / (2 * l1 * l2), -1.0, 1.0)
    sin_knee = np.sqrt(1.0 - cos_knee * cos_knee)  # the flexed branch: knee in [0, pi]
    # v: ankle -> hip in the frame after the ankle roll, (-l1 sin knee, 0, l1 cos knee + l2).
    vx, vz = -l1 * sin_knee, l1 * cos_knee + l2
    sin_roll = ry / vz
    bad = np.abs(sin_roll) > 1.0
    if np.any(bad):
        i = int(np.argmax(bad))
        raise GaitError(f"{_where(i, t, side)}: ankle out of reach: the hip lies {ry[i]:.5f} m to the side "
                        f"of the foot, more than the leg's {vz[i]:.5f} m allow")
    cos_roll = np.sqrt(1.0 - sin_roll * sin_roll)  # |ankle roll| < pi / 2
    # ankle pitch = a - b with a = atan2(vx, vz cos roll), b = atan2(rx, rz)
    vzc = vz * cos_roll
    norm = np.sqrt((vx * vx + vzc * vzc) * (rx * rx + rz * rz))
    cp, sp = (vzc * rz + vx * rx) / norm, (vx * rz - vzc * rx) / norm
    cr, sr, ck, sk = cos_roll, sin_roll, cos_knee, sin_knee
    # Hip: R_y(pitch) R_x(roll) R_z(yaw) = Rw^T Rf B, B = R_y(-ankle_pitch) R_x(-ankle_roll) R_y(-knee),
    # of which the angles need row 1 and column 2
    m = {(1, 0): sr * sk, (1, 1): cr, (1, 2): sr * ck, (0, 2): -cp * sk - sp * cr * ck, (2, 2): -sp * sk + cp * cr * ck}
    if rw is not None or rf is not None:
        m.update({(0, 0): cp * ck - sp * cr * sk, (0, 1): sp * sr, (2, 0): sp * ck + cp * cr * sk, (2, 1): -cp * sr})
        rel = _frames(n, rf) if rw is None else np.swapaxes(rw, 1, 2) @ _frames(n, rf)
        full = rel @ np.stack([m[i, j] for i in range(3) for j in range(3)], axis=-1).reshape(n, 3, 3)
        m = {key: full[:, key[0], key[1]] for key in m}
    # R_y(p) R_x(r) R_z(y) has row 1 (cos r sin y, cos r cos y, -sin r) and column 2
    # (sin p cos r, -sin r, cos p cos r), with cos r >= 0 on the IK's branch
    roll_cos = np.sqrt(m[1, 0] ** 2 + m[1, 1] ** 2)
    pitch_norm = np.sqrt(m[0, 2] ** 2 + m[2, 2] ** 2)
    roll_norm = np.sqrt(roll_cos ** 2 + m[1, 2] ** 2)
    # built joint-major, (6, n), returned transposed: the CoM's recursion reads them by joint
    cos = np.stack([m[2, 2] / pitch_norm, roll_cos / roll_norm, m[1, 1] / roll_cos, ck, cr, cp]).T
    sin = np.stack([m[0, 2] / pitch_norm, -m[1, 2] / roll_norm, m[1, 0] / roll_cos, sk, sr, sp]).T
    return cos, sin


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
