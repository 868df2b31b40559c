"""Spline policies: values at K uniform knots on [0, 1], and their evolution (Algorithm 1).

A policy's parameters are the spline's values at its knots x_k = k / (K - 1), normalised to
[0, 1] (the task maps them to physical units). Two kinds:

- open: not-a-knot cubic spline (as the paper's reference code), for experiments 1 and 2;
- cyclic: periodic cubic spline over one cycle, first knot = last knot, so that position and
  velocity are continuous when the cycle repeats (the paper's Fig. 9). A cyclic policy with K
  knots has K - 1 free parameters; we keep all K values and enforce ``values[-1] == values[0]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy.interpolate import CubicSpline

from evopolctl.limits import MIN_KNOTS
from evopolctl.errors import BadInput


def knot_positions(k: int) -> np.ndarray:
    """Uniform knot abscissae on [0, 1], shape (k,)."""
    return np.linspace(0.0, 1.0, k)


def _spline(values: np.ndarray, cyclic: bool) -> CubicSpline:
    x = knot_positions(values.shape[0])
    if cyclic:
        return CubicSpline(x, values, bc_type="periodic")
    if values.shape[0] < 4:
        # scipy's not-a-knot needs 4 points; fewer define the interpolating polynomial itself.
        return CubicSpline(x, values, bc_type="not-a-knot" if values.shape[0] > 2 else "natural")
    return CubicSpline(x, values, bc_type="not-a-knot")


@dataclass(frozen=True, eq=False)
class SplinePolicy:
    """A spline through ``values`` at uniform knots on [0, 1].

    Parameters
    ----------
    values : array, shape (K,)
        Spline values at the knots. Must lie in [0, 1]; use :meth:`clipped` to make them so.
    cyclic : bool
        Periodic spline (``values[0] == values[-1]`` is enforced) instead of not-a-knot.
    """

    values: np.ndarray
    cyclic: bool = False
    _spl: CubicSpline = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        v = np.array(self.values, dtype=float, copy=True).reshape(-1)
        if v.shape[0] < MIN_KNOTS[self.cyclic]:
            raise BadInput(f"a {'cyclic' if self.cyclic else 'open'} spline policy needs at least "
                           f"{MIN_KNOTS[self.cyclic]} knots, got {v.shape[0]}")
        if not np.all(np.isfinite(v)):
            raise BadInput("policy values must be finite")
        if self.cyclic:
            v[-1] = v[0]
        v.setflags(write=False)
        object.__setattr__(self, "values", v)
        object.__setattr__(self, "_spl", _spline(v, self.cyclic))

    @property
    def n_knots(self) -> int:
        return int(self.values.shape[0])

    @classmethod
    def clipped(cls, values: np.ndarray, cyclic: bool = False) -> tuple["SplinePolicy", int]:
        """Policy with ``values`` clipped to [0, 1], and how many entries were clipped."""
        v = np.asarray(values, dtype=float)
        n_clipped = int(np.count_nonzero((v < 0.0) | (v > 1.0)))
        return cls(np.clip(v, 0.0, 1.0), cyclic), n_clipped

    @classmethod
    def constant(cls, value: float, n_knots: int, cyclic: bool = False) -> "SplinePolicy":
        return cls(np.full(n_knots, float(value)), cyclic)

    def __call__(self, t: np.ndarray | float, nu: int = 0) -> np.ndarray:
        """Evaluate the spline (or its ``nu``-th derivative) at ``t`` in [0, 1] (cyclic: any t)."""
        t = np.asarray(t, dtype=float)
        if self.cyclic:
            t = np.mod(t, 1.0)
        return self._spl(t, nu)

    @cached_property
    def coefficients(self) -> np.ndarray:
        """Piecewise cubic coefficients, shape (4, K - 1), highest power first (scipy's layout)."""
        return self._spl.c

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, SplinePolicy) and other.cyclic == self.cyclic
                and np.array_equal(other.values, self.values))

    def __hash__(self) -> int:
        return hash((self.cyclic, self.values.tobytes()))


def max_abs_difference(a: SplinePolicy, b: SplinePolicy) -> float:
    """Largest |a(t) - b(t)| over [0, 1], exactly (up to rounding).

    On each interval between the union of both splines' knots the difference is one cubic;
    its extremes lie at the interval's ends or where its derivative (a quadratic) vanishes.
    """
    edges = np.union1d(knot_positions(a.n_knots), knot_positions(b.n_knots))
    lo, hi = edges[:-1], edges[1:]
    nodes = np.array([0.0, 1 / 3, 2 / 3, 1.0])
    t = lo[:, None] + (hi - lo)[:, None] * nodes  # (m, 4)
    d = a(t) - b(t)
    # Cubic in the local coordinate u in [0, 1] through the 4 nodes, highest power first.
    c3, c2, c1, _ = np.linalg.solve(np.vander(nodes, 4), d.T)  # each (m,)
    # Roots of the derivative 3 c3 u^2 + 2 c2 u + c1, vectorised; a linear one where c3 = 0.
    qa, qb = 3 * c3, 2 * c2
    disc = np.sqrt(np.maximum(qb * qb - 4 * qa * c1, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        quad = np.abs(qa) > 1e-300
        r1 = np.where(quad, (-qb + disc) / (2 * qa), -c1 / qb)
        r2 = np.where(quad, (-qb - disc) / (2 * qa), np.nan)
    u = np.stack([r1, r2], axis=1)  # (m, 2)
    ok = np.isfinite(u) & (u > 0.0) & (u < 1.0)
    tt = (lo[:, None] + (hi - lo)[:, None] * np.where(ok, u, 0.0))[ok]
    best = float(np.max(np.abs(d)))
    if tt.size:
        best = max(best, float(np.max(np.abs(a(tt) - b(tt)))))
    return best


def evolve(policy: SplinePolicy, n_knots: int) -> tuple[SplinePolicy, float]:
    """Algorithm 1 (EvolvePolicy-Spline): re-parametrize ``policy`` with ``n_knots`` knots.

    The current spline is evaluated at ``n_knots`` uniform knots and a new spline of the same
    kind is built through those values.

    Returns
    -------
    new : SplinePolicy
        The policy at the new resolution.
    error : float
        Largest absolute difference between the old and the new curve over [0, 1]
        (:func:`max_abs_difference`). Zero up to rounding for K -> 2K - 1.
    """
    if n_knots < policy.n_knots:
        raise BadInput(f"evolve only grows a policy: {policy.n_knots} -> {n_knots} knots")
    if n_knots == policy.n_knots:
        return policy, 0.0
    new = SplinePolicy(policy(knot_positions(n_knots)), policy.cyclic)
    return new, max_abs_difference(new, policy)
