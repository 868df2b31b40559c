"""Vertical CoM: the cyclic spline policy mapped to a height, over the whole gait.

The policy's [0, 1] is one walk cycle starting at phase 7 (left single support); it repeats
with the cycle (a periodic spline, so position, velocity and acceleration are continuous
across cycles: the paper's Fig. 9) and runs from phase 5 to phase 11, since phases 5-6 and 11
have the timing of the second and first half of a cycle. Its values map linearly to
[height_min, height_max]. Outside walking the robot stands at nominal_height; the
initialization phase lowers it from the start height, and the transfer phases blend between
standing and the policy with the quintic smoothstep, so the height stays twice continuously
differentiable everywhere and its second derivative is analytic (the ZMP solver needs it).
"""

from __future__ import annotations

import numpy as np

from evopolctl.errors import GaitError
from evopolctl.gait.params import GaitParams
from evopolctl.gait.phases import Phase, Timeline
from evopolctl.gait.smooth import quintic
from evopolctl.policy import SplinePolicy


def nominal_policy(params: GaitParams) -> SplinePolicy:
    """The constant cyclic policy at the nominal height (the baseline gait)."""
    return SplinePolicy.constant(params.nominal_value, 3, cyclic=True)


def policy_from_knots(values: list[float] | np.ndarray) -> SplinePolicy:
    """The cyclic policy through knot values given in full (first = last), in [0, 1].

    Raises
    ------
    GaitError
        Fewer than 3 values, a value outside [0, 1], or a last value that differs from the first.
    """
    v = np.asarray(values, dtype=float).reshape(-1)
    if v.shape[0] < 3:
        raise GaitError(f"a cyclic CoM-height policy needs at least 3 knot values, got {v.shape[0]}")
    if np.any((v < 0.0) | (v > 1.0)) or not np.all(np.isfinite(v)):
        raise GaitError(f"knot values must lie in [0, 1], got {v.tolist()}")
    if v[-1] != v[0]:
        raise GaitError(f"a cyclic policy's last knot must equal its first ({v[0]:g}), got {v[-1]:g}")
    return SplinePolicy(v, cyclic=True)


def _ramp(t: np.ndarray, timeline: Timeline, phase: Phase) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic 0 -> 1 over the (single) segment of ``phase`` and its time derivatives.

    A phase of zero duration is absent from the timeline: its step is then immediate (1 throughout).
    """
    k = np.flatnonzero(timeline.phase == phase)
    if k.size == 0:
        return np.ones_like(t), np.zeros_like(t), np.zeros_like(t)
    t0, d = timeline.start[k[0]], timeline.duration[k[0]]
    s, ds, dds = quintic((t - t0) / d)
    return s, ds / d, dds / d**2


def com_height(
    t: np.ndarray, params: GaitParams, timeline: Timeline, policy: SplinePolicy
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """CoM height above the ground and its first two time derivatives.

    Parameters
    ----------
    t : array, shape (n,)
        Sample times, s.
    params : GaitParams
    timeline : Timeline
        The gait's phases (from :func:`evopolctl.gait.phases.build_timeline`).
    policy : SplinePolicy
        Cyclic policy, values in [0, 1], over one walk cycle.

    Returns
    -------
    z, zd, zdd : arrays, shape (n,)
        Height m, velocity m/s, acceleration m/s^2.

    Raises
    ------
    GaitError
        The policy is not cyclic or has values outside [0, 1].
    """
    if not policy.cyclic:
        raise GaitError("the CoM-height policy must be cyclic (one walk cycle over [0, 1])")
    if np.any((policy.values < 0.0) | (policy.values > 1.0)):
        raise GaitError(f"CoM-height policy values must lie in [0, 1], got {np.round(policy.values, 4).tolist()}")
    t = np.asarray(t, dtype=float)
    span = params.height_max - params.height_min
    period = params.cycle_duration
    phase = (t - timeline.walk_start) / period
    p = params.height_from_value(policy(phase))
    pd = span * policy(phase, 1) / period
    pdd = span * policy(phase, 2) / period**2

    # Standing height: the start height, lowered to the nominal one during initialization.
    a, ad, add = _ramp(t, timeline, Phase.INITIALIZATION)
    drop = params.nominal_height - params.start_height
    s, sd, sdd = params.start_height + drop * a, drop * ad, drop * add
    # Weight of the policy: 0 standing, 1 while walking, quintic ramps in both transfers.
    w_in, wd_in, wdd_in = _ramp(t, timeline, Phase.TRANSFER)
    w_out, wd_out, wdd_out = _ramp(t, timeline, Phase.STOP_TRANSFER)
    w, wd, wdd = w_in - w_out, wd_in - wd_out, wdd_in - wdd_out
    # z = s + w (p - s), differentiated twice.
    z = s + w * (p - s)
    zd = sd + wd * (p - s) + w * (pd - sd)
    zdd = sdd + wdd * (p - s) + 2.0 * wd * (pd - sd) + w * (pdd - sdd)
    return z, zd, zdd
