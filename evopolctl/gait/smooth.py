"""Smooth unit transitions shared by the ZMP reference, the swing feet and the height blends."""

from __future__ import annotations

import numpy as np


def quintic(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic smoothstep s = 10 tau^3 - 15 tau^4 + 6 tau^5 and its first two derivatives.

    s(0) = 0, s(1) = 1, with zero first and second derivatives at both ends, so anything
    blended with it stays continuous in position, velocity and acceleration.

    Parameters
    ----------
    tau : array, shape (n,)
        Normalised time; clipped to [0, 1].

    Returns
    -------
    s, ds, dds : arrays, shape (n,)
        The value and its derivatives with respect to ``tau``.
    """
    x = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    s = x**3 * (10.0 - 15.0 * x + 6.0 * x**2)
    ds = 30.0 * x**2 * (1.0 - x) ** 2
    dds = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x)
    return s, ds, dds
