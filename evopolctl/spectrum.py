"""Amplitude spectra of sampled signals (numpy only): the walking report's CoM spectrum and a
study's dominant CoM frequencies."""

from __future__ import annotations

import numpy as np


def spectrum(z: np.ndarray, dt: float, pad: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Amplitude spectrum of a signal (mean removed, Hann window) and its frequencies, Hz.

    Parameters
    ----------
    z : (n,) the signal, in its unit (m for a CoM coordinate).
    dt : sample step, s.
    pad : zero padding to ``pad`` times the length. It interpolates the spectrum (no new
        resolution: that is 1 / duration), so the dominant peak is located between bins.

    Returns
    -------
    freq : (pad n // 2 + 1,) frequencies, Hz.  amp : same shape, amplitudes in z's unit.
    """
    x = (z - z.mean()) * np.hanning(z.size)
    n = pad * z.size
    return np.fft.rfftfreq(n, dt), 2 * np.abs(np.fft.rfft(x, n)) / np.hanning(z.size).sum()


def detrended(z: np.ndarray) -> np.ndarray:
    """``z`` (n,) less its least-squares line (the fore-aft CoM advances as the robot walks)."""
    z = np.asarray(z, dtype=float)
    k = np.arange(z.size)
    return z - np.polyval(np.polyfit(k, z, 1), k)


def dominant_frequency(z: np.ndarray, dt: float) -> float:
    """The frequency, Hz, of the largest spectral peak of ``z`` (n,), sampled every ``dt`` s.

    Only frequencies of at least one period in the window (>= 1 / (n dt)) count: below that
    the padded spectrum shows the window's leakage, not a motion.
    """
    freq, amp = spectrum(np.asarray(z, dtype=float), dt)
    resolved = freq >= 1.0 / (len(z) * dt)
    return float(freq[resolved][np.argmax(amp[resolved])])
