"""The robot's mass distribution, its whole-body centre of mass, and the waist that puts it on a plan.

The cart-table model (:mod:`evopolctl.gait.zmp`) plans a point-mass CoM. The robot's CoM is
the mass-weighted mean of its links' centres, which move with the legs: a waist at a fixed
height above the planned CoM leaves the real CoM off the plan wherever the legs are not in the
standing pose (the swing leg carries 38 % of the mass forward and back). :func:`waist_for_com`
finds the waist positions that put the model's CoM exactly on the plan, with the same mass
numbers the MuJoCo model is built from (:mod:`evopolctl.coman`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicSpline, interp1d

from evopolctl.coman import GEOMETRY, Inertial, Side, leg_inertials, payload_inertial, waist_inertial
from evopolctl.errors import GaitError
from evopolctl.gait.ik import LEG_LINKS, check_joint_limits, ik, link_frames

#: Largest CoM error :func:`waist_for_com` leaves, m.
COM_TOLERANCE = 1e-9
#: Iterations :func:`waist_for_com` may take at each stage (it needs 2 to 10).
MAX_ITERATIONS = 30
#: Samples between those :func:`waist_for_com` solves first.
COARSE = 8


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


def mass_model(payload_mass: float = 0.0, payload_height: float = 0.0) -> MassModel:
    """COMAN's lower body (:func:`~evopolctl.coman.waist_inertial`, :func:`~evopolctl.coman.leg_inertials`),
    with a payload of ``payload_mass`` kg at ``payload_height`` m above the waist origin if any."""
    waist = (waist_inertial(),) + ((payload_inertial(payload_mass, payload_height),) if payload_mass > 0 else ())
    return MassModel(waist=waist, legs={s: tuple(leg_inertials(s)[k] for k in LEG_LINKS) for s in Side})


#: The paper's robot: the lower body alone.
LOWER_BODY = mass_model()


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
    waist = np.atleast_2d(np.asarray(waist, dtype=float))
    moment = waist * sum(i.mass for i in body.waist) + sum(i.mass * np.asarray(i.com) for i in body.waist)
    for side, q in ((Side.LEFT, q_left), (Side.RIGHT, q_right)):
        links = body.legs[side]
        pos, rot = link_frames(q, side, waist)
        mass = np.array([i.mass for i in links])
        centre = np.array([i.com for i in links])  # (6, 3), each in its link frame
        moment = moment + np.einsum("l,nli->ni", mass, pos + (rot @ centre[:, :, None])[..., 0])
    return moment / body.total_mass


def waist_for_com(body: MassModel, com: np.ndarray, foot_left: np.ndarray, foot_right: np.ndarray, *,
                  knee_min: float, t: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Waist positions whose leg IK puts the whole-body CoM on ``com``, and those joint angles.

    Newton's method in three stages: the first sample, with its Jacobian (the CoM moves with
    the waist almost as a rigid shift scaled by the share of the mass above the feet, so one
    Jacobian shrinks the error about tenfold per iteration); every :data:`COARSE`-th sample
    with that Jacobian; then every sample with its own Jacobian, interpolated from the coarse
    ones, which converges in two iterations.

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
    com = np.atleast_2d(np.asarray(com, dtype=float))
    n = com.shape[0]
    feet = ((Side.LEFT, foot_left), (Side.RIGHT, foot_right))

    def solve(w: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # joint limits are checked on the solution only: an iterate on the way may pass them
        q = np.hstack([ik(w, f[rows], side, knee_min=knee_min, t=None if t is None else t[rows], check_limits=False)
                       for side, f in feet])
        return whole_body_com(body, w, q[:, :6], q[:, 6:]), q

    def newton(rows: np.ndarray, waist: np.ndarray, step: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        for _ in range(MAX_ITERATIONS):
            now, joints = solve(waist, rows)
            err = com[rows] - now
            if np.abs(err).max() < COM_TOLERANCE:
                return waist, joints
            waist = waist + np.einsum("...ij,...j->...i", step, err)
        i = int(np.abs(err).max(axis=1).argmax())
        raise GaitError(f"sample {rows[i]}: the model's CoM stays {1e3 * np.abs(err[i]).max():.3g} mm off "
                        f"the plan after {MAX_ITERATIONS} iterations of the waist")

    def inverse_jacobian(rows: np.ndarray, waist: np.ndarray) -> np.ndarray:
        h = 1e-5
        base, _ = solve(waist, rows)
        jac = np.stack([(solve(waist + h * e, rows)[0] - base) / h for e in np.eye(3)], axis=-1)
        return np.linalg.inv(jac)

    # The first sample from a reachable pose (hips half a thigh above the CoM), with its own
    # Jacobian, which then serves every sample; then every COARSE-th sample; then all, starting
    # from the waist offset interpolated by a cubic spline. The residual must be smooth as well
    # as small: the inverse dynamics differentiates the waist twice, and a 1e-6 m kink between
    # two samples 1 ms apart is an acceleration of 1 m/s^2.
    first = np.array([0])
    waist = com[first] + np.array([0.0, 0.0, GEOMETRY.thigh / 2])
    step = inverse_jacobian(first, waist)[0]
    waist, _ = newton(first, waist, step)
    coarse = np.unique(np.r_[np.arange(0, n, COARSE), n - 1])
    waist, _ = newton(coarse, com[coarse] + (waist - com[first]), step)
    # each sample's own Jacobian (interpolated), for the last stage to converge in two steps
    steps = interp1d(coarse, inverse_jacobian(coarse, waist), axis=0)(np.arange(n))
    offset = CubicSpline(coarse, waist - com[coarse])(np.arange(n))
    waist, joints = newton(np.arange(n), com + offset, steps)
    for i, (side, _) in enumerate(feet):
        check_joint_limits(joints[:, 6 * i:6 * i + 6], side, t)
    return waist, joints
