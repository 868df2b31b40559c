"""The robot's mass distribution, its whole-body centre of mass, and the waist that puts it on a plan.

The cart-table model (:mod:`evopolctl.gait.zmp`) plans a point-mass CoM. The robot's CoM is
the mass-weighted mean of its links' centres, which move with the legs: a waist at a fixed
height above the planned CoM leaves the real CoM off the plan wherever the legs are not in the
standing pose (the swing leg carries 38 % of the mass forward and back). :func:`waist_for_com`
finds the waist positions that put the model's CoM exactly on the plan, with the same mass
numbers the MuJoCo model is built from (:mod:`evopolctl.coman`).
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass, field
from functools import cache, lru_cache

import numpy as np

from evopolctl.coman import GEOMETRY, Inertial, Side, leg_inertials, payload_inertial, waist_inertial
from evopolctl.errors import GaitError
from evopolctl.gait.ik import LEG_LINKS, check_joint_limits, leg_chain, leg_trig

#: Largest CoM error :func:`waist_for_com` leaves, m.
COM_TOLERANCE = 1e-9
#: The error :func:`waist_for_com` leaves on the coarse grids, m: far below that of their
#: splines at the finer grid's samples (1e-4 m from every 64th sample, 2.4e-7 m from every 8th).
COARSE_TOLERANCE = 1e-8
#: Iterations :func:`waist_for_com` may take on each grid (it needs 1 to 5).
MAX_ITERATIONS = 30
#: Samples between those of the grids :func:`waist_for_com` solves first, coarsest first.
GRIDS = (64, 8)


@dataclass(frozen=True)
class MassModel:
    """Mass properties of the robot: rigid loads on the waist, and each leg's links.

    Attributes
    ----------
    waist : tuple of Inertial
        Everything fixed to the waist frame (the waist, a payload).
    legs : dict
        Side -> the leg's link inertials in :data:`~evopolctl.gait.ik.LEG_LINKS` order.
    """

    waist: tuple[Inertial, ...]
    legs: dict[Side, tuple[Inertial, ...]] = field(hash=False)

    @property
    def total_mass(self) -> float:
        return sum(i.mass for i in self.waist) + sum(i.mass for leg in self.legs.values() for i in leg)


@lru_cache(maxsize=16)
def mass_model(payload_mass: float = 0.0, payload_height: float = 0.0) -> MassModel:
    """COMAN's lower body (:func:`~evopolctl.coman.waist_inertial`, :func:`~evopolctl.coman.leg_inertials`),
    with a payload of ``payload_mass`` kg at ``payload_height`` m above the waist origin if any."""
    waist = (waist_inertial(),) + ((payload_inertial(payload_mass, payload_height),) if payload_mass > 0 else ())
    return MassModel(waist=waist, legs={s: tuple(leg_inertials(s)[k] for k in LEG_LINKS) for s in Side})


#: The paper's robot: the lower body alone.
LOWER_BODY = mass_model()


@lru_cache(maxsize=16)
def _leg_moment_terms(body: MassModel) -> np.ndarray:
    """The constants of each leg's mass moment about the waist in nested form, shape (7, 3, 2).

    Link l's centre lies at w + sum over k <= l of R_{k-1} o_k, plus R_l c_l (R_k the frame
    of link k, R_{-1} the waist's, o_k the joint offsets of
    :func:`~evopolctl.gait.ik.leg_chain`, c_l the link's centre in its frame). Summed with
    the masses m_l, the moment about w is, with R_k = R_{k-1} T_k(q_k),
    ``K_0 + T_0(K_1 + T_1(K_2 + ... + T_5(K_6)))``, where
    ``K_l = m_{l-1} c_{l-1} + (m_l + ... + m_5) o_l``: six joint rotations of one vector
    instead of six link frames. Axis 1 is xyz, axis 2 the side (left, right).
    """
    terms = np.zeros((7, 3, 2))
    for k, side in enumerate((Side.LEFT, Side.RIGHT)):
        links = body.legs[side]
        for l, (offset, _) in enumerate(leg_chain(side)):
            terms[l, :, k] += sum(i.mass for i in links[l:]) * np.asarray(offset)
            terms[l + 1, :, k] += links[l].mass * np.asarray(links[l].com)
    return terms


def whole_body_com(body: MassModel, waist: np.ndarray, q_left: np.ndarray, q_right: np.ndarray) -> np.ndarray:
    """The robot's centre of mass with an upright waist (no yaw).

    Parameters
    ----------
    body : MassModel
    waist : array, shape (n, 3)
        Waist origin, m.
    q_left, q_right : arrays, shape (n, 6)
        Leg joint angles (link side) in LEG_JOINTS order, rad.

    Returns
    -------
    com : array, shape (n, 3), m
    """
    q_left, q_right = (np.atleast_2d(np.asarray(q, dtype=float)) for q in (q_left, q_right))
    return _com_of(body, waist, [(np.cos(q), np.sin(q)) for q in (q_left, q_right)])


def _com_of(body: MassModel, waist: np.ndarray, trig: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """:func:`whole_body_com` from the cosines and sines of the joint angles: for the left
    leg, then the right, a pair of arrays of shape (n, 6) in LEG_JOINTS order."""
    waist = np.atleast_2d(np.asarray(waist, dtype=float))
    terms = _leg_moment_terms(body)
    moment = sum(i.mass * np.asarray(i.com) for i in body.waist)
    for k, (cos, sin) in enumerate(trig):
        cos, sin = cos.T, sin.T  # joint-major: each joint's samples contiguous (as leg_trig makes them)
        v = list(terms[6, :, k])  # x, y, z: scalars, then arrays of shape (n,) once turned
        for l, (_, axis) in reversed(list(enumerate(leg_chain(Side.LEFT)))):
            i, j = [(1, 2), (2, 0), (0, 1)][axis]
            v[i], v[j] = cos[l] * v[i] - sin[l] * v[j], sin[l] * v[i] + cos[l] * v[j]
            v = [v[c] + terms[l, c, k] for c in range(3)]
        moment = moment + np.stack(v, axis=-1)
    return waist + moment / body.total_mass


class _Body(ctypes.Structure):
    """What the compiled :func:`_com_and_trig` needs of the robot (the C struct ``Body``)."""

    _fields_ = [(name, ctypes.c_double) for name in
                "thigh shank thigh2 shank2 knee_den d_max d_min ankle_to_sole".split()] + [
        ("hip_y", ctypes.c_double * 2), ("terms", ctypes.c_double * 42), ("moment", ctypes.c_double * 3),
        ("total_mass", ctypes.c_double), ("axis", ctypes.c_int * 6)]


@cache
def _native():
    """The compiled ``leg_com`` (the ``_leg_com`` extension), or None where it was not built (no
    C compiler when evopolctl was installed): numpy computes the same numbers then."""
    try:
        from evopolctl.gait import _leg_com
        f = ctypes.CDLL(_leg_com.__file__).leg_com
    except (ImportError, OSError, AttributeError):
        return None
    f.argtypes, f.restype = [ctypes.c_void_p, ctypes.c_long] + [ctypes.c_void_p] * 6, ctypes.c_long
    return f


@lru_cache(maxsize=16)
def _body(body: MassModel, knee_min: float) -> _Body:
    # each constant as leg_trig and _com_of compute it, so that the C rounds as they do
    g = GEOMETRY
    l1, l2 = g.thigh, g.shank
    return _Body(thigh=l1, shank=l2, thigh2=l1**2, shank2=l2**2, knee_den=2 * l1 * l2,
                 d_max=float(np.sqrt(l1**2 + l2**2 + 2 * l1 * l2 * np.cos(knee_min))), d_min=abs(l1 - l2),
                 ankle_to_sole=g.ankle_to_sole, hip_y=(Side.LEFT.sign * g.hip_y, Side.RIGHT.sign * g.hip_y),
                 terms=tuple(_leg_moment_terms(body).ravel()),
                 moment=tuple(sum(i.mass * np.asarray(i.com) for i in body.waist)),
                 total_mass=body.total_mass, axis=tuple(axis for _, axis in leg_chain(Side.LEFT)))


def _com_and_trig(body: MassModel, waist: np.ndarray, feet: tuple[np.ndarray, np.ndarray], knee_min: float,
                  t: np.ndarray | None) -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
    """The whole-body CoM with each leg's IK (:func:`~evopolctl.gait.ik.leg_trig`) from ``waist``
    to its foot, shape (n, 3), and the legs' (cos, sin), left then right, each shape (n, 6).

    In C where the extension was built (the same numbers to the bit), else in numpy; a pose out
    of reach raises from numpy's, which names it.
    """
    native = _native()
    if native is not None:
        n = waist.shape[0]
        w, left, right = (np.ascontiguousarray(a, dtype=float) for a in (waist, *feet))
        com, cos, sin = np.empty((n, 3)), np.empty((2, 6, n)), np.empty((2, 6, n))
        if native(ctypes.byref(_body(body, knee_min)), n, *(a.ctypes.data for a in (w, left, right, com, cos, sin))) < 0:
            return com, [(cos[k].T, sin[k].T) for k in range(2)]
    trig = [leg_trig(waist, f, side, knee_min=knee_min, t=t) for side, f in zip((Side.LEFT, Side.RIGHT), feet)]
    return _com_of(body, waist, trig), trig


def waist_for_com(body: MassModel, com: np.ndarray, foot_left: np.ndarray, foot_right: np.ndarray, *,
                  knee_min: float, t: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Waist positions whose leg IK puts the whole-body CoM on ``com``, and those joint angles.

    Newton's method on grids that get finer (every :data:`GRIDS`-th sample, then every
    sample), each sample on its own until its error is below the grid's tolerance
    (:data:`COARSE_TOLERANCE`, then :data:`COM_TOLERANCE`) after at least one step. The
    coarsest grid starts from a standing pose, with each sample's own Jacobian at each iterate
    (forward differences, four iterations); each finer grid starts from the cubic spline of the
    coarser one's waist offset (waist - CoM), with the inverse Jacobians interpolated from the
    coarsest (to about 1e-3), and takes one step, or two for a few samples. On every sample the
    spline from every 8th leaves an error below 3e-7 m, and the step below 3e-10 m: the cost is
    about two evaluations (IK and CoM) of every sample.

    Parameters
    ----------
    body : MassModel
    com : array, shape (n, 3)
        Planned CoM, m.
    foot_left, foot_right : arrays, shape (n, 3)
        Sole points below the ankles (flat feet), m.
    knee_min : float
        Least knee flexion the IK accepts, rad.
    t : array, shape (n,), optional
        Sample times, s, named in error messages.

    Returns
    -------
    waist : array, shape (n, 3)
        Waist origin, m (upright, no yaw).
    joints : array, shape (n, 12)
        Joint angles in :data:`~evopolctl.coman.JOINT_NAMES` order, rad.

    Raises
    ------
    GaitError
        The IK cannot reach a pose on the way or the solution leaves a joint's limits (naming the
        sample and the leg), or the error does not fall below :data:`COM_TOLERANCE` in
        :data:`MAX_ITERATIONS` iterations.
    """
    from scipy.interpolate import CubicSpline  # here: SciPy costs the CLI's start-up a third of a second

    com = np.atleast_2d(np.asarray(com, dtype=float))
    n = com.shape[0]
    feet = ((Side.LEFT, foot_left), (Side.RIGHT, foot_right))

    def solve(w: np.ndarray, rows: np.ndarray, jacobian: bool) -> tuple[np.ndarray, list, np.ndarray | None]:
        # the CoM at w and each leg's (cos, sin) of its joint angles, and with ``jacobian`` the
        # inverse Jacobians by forward differences, the three displaced poses in the same call
        m, h = rows.size, 1e-5
        if jacobian:
            w, rows = np.concatenate([w] + [w + h * e for e in np.eye(3)]), np.tile(rows, 4)
        now, trig = _com_and_trig(body, w, (foot_left[rows], foot_right[rows]), knee_min,
                                  None if t is None else t[rows])
        if not jacobian:
            return now, trig, None
        now = now.reshape(4, m, 3)
        return now[0], trig, np.linalg.inv(np.stack([(now[k] - now[0]) / h for k in (1, 2, 3)], axis=-1))

    def newton(rows: np.ndarray, waist: np.ndarray, tolerance: float,
               steps=None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        # steps(i): the inverse Jacobians of rows[i]; None: each sample's own at each iterate,
        # returned as well (those of its last iterate). Joint limits are checked on the
        # solution only: an iterate on the way may pass them.
        waist, joints = waist.copy(), np.empty((rows.size, 12))
        own = np.empty((rows.size, 3, 3)) if steps is None else None
        active = np.arange(rows.size)  # samples not yet on the plan

        def at() -> slice | np.ndarray:  # ``active`` as a slice while it is every sample: no copies
            return slice(None) if active.size == rows.size else active

        for iteration in range(MAX_ITERATIONS):
            now, trig, inverse = solve(waist[at()], rows[at()], jacobian=steps is None)
            if own is not None:
                own[at()] = inverse
            err = com[rows[at()]] - now
            # every sample takes a step: stopping those already within tolerance would leave
            # neighbours a step apart, a residual that is small but not smooth
            worst = np.abs(err)
            worst = np.maximum(np.maximum(worst[:, 0], worst[:, 1]), worst[:, 2])  # a sixth of max(axis=1)
            done = (worst < tolerance) & (iteration > 0)
            if done.any():  # the angles of those done only (a displaced pose's are never needed)
                joints[active[done]] = np.hstack([np.arctan2(sin[:done.size][done], cos[:done.size][done])
                                                  for cos, sin in trig])
                active, err, worst = active[~done], err[~done], worst[~done]
            if not active.size:
                return waist, joints, own
            step = own[at()] if steps is None else steps(active)
            waist[at()] += np.einsum("nij,nj->ni", step, err)
        i = int(worst.argmax())
        raise GaitError(f"sample {rows[active[i]]}: the model's CoM stays {1e3 * worst[i]:.3g} mm off "
                        f"the plan after {MAX_ITERATIONS} iterations of the waist")

    def grid(every: int) -> np.ndarray:
        return np.unique(np.r_[np.arange(0, n, every), n - 1])

    # The coarsest grid from a reachable pose (hips half a thigh above the CoM). The residual
    # must be smooth as well as small: the inverse dynamics differentiates the waist twice,
    # and a 1e-6 m kink between two samples 1 ms apart is an acceleration of 1 m/s^2.
    rows = grid(GRIDS[0])
    waist, _, inverse = newton(rows, com[rows] + np.array([0.0, 0.0, GEOMETRY.thigh / 2]), COARSE_TOLERANCE)
    jacobians = CubicSpline(rows, inverse)
    for finer in [grid(every) for every in GRIDS[1:]] + [np.arange(n)]:
        start = com[finer] + CubicSpline(rows, waist - com[rows])(finer)
        tolerance = COM_TOLERANCE if finer.size == n else COARSE_TOLERANCE
        waist, joints, _ = newton(finer, start, tolerance, lambda i, at=finer: jacobians(at[i]))
        rows = finer
    for i, (side, _) in enumerate(feet):
        check_joint_limits(joints[:, 6 * i:6 * i + 6], side, t)
    return waist, joints
