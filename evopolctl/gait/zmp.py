"""Horizontal CoM from the ZMP reference for a given vertical CoM (the paper's Appendix, eq. 6-13).

The one-mass ZMP equation (eq. 6), q = p - p'' p_z / (p_z'' + g), discretised with the central
second difference (eq. 7), gives at every interior sample i = 1 .. n-1 (eq. 8, 9):

    c_i p_{i-1} + b_i p_i + c_i p_{i+1} = q_i,   c_i = -p_z,i / ((p_z''_i + g) dt^2),  b_i = 1 - 2 c_i,

a tridiagonal system in p_1 .. p_{n-1} once p_0 and p_n are given. With p_z > 0 and
p_z'' + g > 0, c_i < 0 and |b_i| = 1 + 2 |c_i| > 2 |c_i|: strictly diagonally dominant, so
elimination without pivoting (the Thomas algorithm, eq. 10-13) is stable; otherwise the
system is refused. The same equations hold for x and y, so both axes are solved at once.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_banded

from evopolctl.coman import GRAVITY
from evopolctl.errors import GaitError


def zmp_coefficients(pz: np.ndarray, pz_dd: np.ndarray, dt: float, g: float = GRAVITY) -> np.ndarray:
    """Off-diagonal coefficients c_i of eq. 9, shape (n,), after checking diagonal dominance.

    Parameters
    ----------
    pz, pz_dd : arrays, shape (n,)
        CoM height above the ZMP plane, m, and its second time derivative, m/s^2.
    dt : float
        Sample step, s.

    Raises
    ------
    GaitError
        Where p_z <= 0 or p_z'' + g <= 0 (the first such sample is named).
    """
    pz = np.asarray(pz, dtype=float)
    denom = np.asarray(pz_dd, dtype=float) + g
    for bad, what in ((pz <= 0.0, "CoM height p_z <= 0"), (denom <= 0.0, "p_z'' + g <= 0 (the CoM falls faster than gravity)")):
        if np.any(bad):
            i = int(np.argmax(bad))
            raise GaitError(f"ZMP system refused at sample {i} (t = {i * dt:.4f} s): {what} "
                            f"(p_z = {pz[i]:.6g} m, p_z'' = {denom[i] - g:.6g} m/s^2); "
                            "the tridiagonal system loses diagonal dominance")
    return -pz / (denom * dt * dt)


def _prepare(q, p0, pn):
    q = np.asarray(q, dtype=float)
    if q.ndim not in (1, 2) or q.shape[0] < 3:
        raise GaitError(f"ZMP reference must have shape (n,) or (n, k) with n >= 3, got {q.shape}")
    tail = q.shape[1:]
    return q, np.broadcast_to(np.asarray(p0, dtype=float), tail), np.broadcast_to(np.asarray(pn, dtype=float), tail)


def solve_com_thomas(q, pz, pz_dd, dt: float, p0, pn, g: float = GRAVITY) -> np.ndarray:
    """Reference solver: the Thomas algorithm exactly as eq. 10-13 write it (a Python loop).

    Parameters
    ----------
    q : array, shape (n,) or (n, k)
        ZMP reference at every sample, m (columns: axes).
    pz, pz_dd : arrays, shape (n,)
        CoM height, m, and its second derivative, m/s^2.
    dt : float
        Sample step, s.
    p0, pn : float or array, shape (k,)
        CoM at the first and the last sample, m.

    Returns
    -------
    p : array, shape like ``q``
        Horizontal CoM, m, with ``p[0] = p0`` and ``p[-1] = pn``.
    """
    q, p0, pn = _prepare(q, p0, pn)
    c = zmp_coefficients(pz, pz_dd, dt, g)
    b = 1.0 - 2.0 * c
    n = q.shape[0] - 1
    e = np.zeros(n + 1)
    f = np.zeros((n + 1,) + q.shape[1:])
    f[1] = p0  # e(1) = 0, f(1) = p(0): p(0) = e(1) p(1) + f(1)
    for i in range(1, n):
        denom = c[i] * e[i] + b[i]
        e[i + 1] = -c[i] / denom
        f[i + 1] = (q[i] - c[i] * f[i]) / denom
    p = np.empty_like(q)
    p[0], p[n] = p0, pn
    for i in range(n - 1, 0, -1):
        p[i] = e[i + 1] * p[i + 1] + f[i + 1]
    return p


def solve_com(q, pz, pz_dd, dt: float, p0, pn, g: float = GRAVITY) -> np.ndarray:
    """Fast solver: the same system through LAPACK's banded solver, all axes at once.

    Same parameters and result as :func:`solve_com_thomas`.
    """
    q, p0, pn = _prepare(q, p0, pn)
    c = zmp_coefficients(pz, pz_dd, dt, g)[1:-1]
    ab = np.zeros((3, c.shape[0]))
    ab[0, 1:] = c[:-1]  # super-diagonal: row i's coefficient of p_{i+1}
    ab[1] = 1.0 - 2.0 * c
    ab[2, :-1] = c[1:]  # sub-diagonal: row i's coefficient of p_{i-1}
    rhs = q[1:-1].copy()
    rhs[0] -= c[0] * p0
    rhs[-1] -= c[-1] * pn
    p = np.empty_like(q)
    p[0], p[-1] = p0, pn
    p[1:-1] = solve_banded((1, 1), ab, rhs, overwrite_ab=True, overwrite_b=True, check_finite=False)
    return p


def zmp_from_com(p, pz, pz_dd, dt: float, g: float = GRAVITY) -> np.ndarray:
    """ZMP of a CoM trajectory with the same stencil (eq. 6 with eq. 7), interior samples only.

    Parameters
    ----------
    p : array, shape (n,) or (n, k)
        Horizontal CoM, m.
    pz, pz_dd : arrays, shape (n,)
        CoM height, m, and its second derivative, m/s^2.

    Returns
    -------
    q : array, shape (n - 2,) or (n - 2, k)
        ZMP at samples 1 .. n-2, m.
    """
    p = np.asarray(p, dtype=float)
    acc = (p[2:] - 2.0 * p[1:-1] + p[:-2]) / (dt * dt)
    scale = np.asarray(pz, dtype=float)[1:-1] / (np.asarray(pz_dd, dtype=float)[1:-1] + g)
    if p.ndim == 2:
        scale = scale[:, None]
    return p[1:-1] - acc * scale
