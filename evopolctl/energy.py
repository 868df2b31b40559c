"""Electric walking energy from current and voltage traces (the paper, section 4.2, eqs. 3-4).

E_j = integral of I_j U_j dt per joint (eq. 3); the rollout's metric is the average per walk
cycle over the measured cycles, summed over the 6 sagittal joints (eq. 4). Three ways to book
regeneration (:class:`EnergyVariant`, docs/energy.md):

- ideal: integral of sum_j P_j (a regenerating drive gives its energy back),
- no regeneration per drive: integral of sum_j max(P_j, 0),
- shared DC bus: integral of max(sum_j P_j, 0).

For any traces, ideal <= shared bus <= no regeneration. Integrals are the rectangle rule over
samples of length ``dt`` (the traces are per-step values of a fixed-step simulation).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum

import numpy as np

from evopolctl.coman import SAGITTAL_JOINTS
from evopolctl.errors import BadInput


class EnergyVariant(str, Enum):
    """How drive power is booked when a drive regenerates (U I < 0); see docs/energy.md."""

    #: Integral of sum_j U_j I_j: regenerated energy is fully recovered.
    IDEAL = "ideal"
    #: Integral of sum_j max(U_j I_j, 0): each drive's regeneration is lost (the default).
    NO_REGENERATION = "no_regeneration"
    #: Integral of max(sum_j U_j I_j, 0): drives share a DC bus, the bus cannot recharge.
    SHARED_BUS = "shared_bus"


def _window(power: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    power = np.asarray(power, dtype=float)
    if power.ndim != 2:
        raise BadInput(f"power: expected shape (n, J), got {power.shape}")
    if mask is None:
        return power
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != power.shape[:1]:
        raise BadInput(f"mask: expected shape ({power.shape[0]},), got {mask.shape}")
    return power[mask]


def drive_energy(power: np.ndarray, dt: float, mask: np.ndarray | None = None, *, regenerate: bool = True) -> np.ndarray:
    """Energy per drive, J: eq. 3 over the masked samples.

    Parameters
    ----------
    power : ndarray, shape (n, J)
        Electric power U I per drive, W.
    dt : float
        Sample length, s.
    mask : ndarray of bool, shape (n,), optional
        Samples to integrate over (default: all).
    regenerate : bool
        If False, negative power (regeneration) counts as zero.

    Returns
    -------
    ndarray, shape (J,)
    """
    p = _window(power, mask)
    if not regenerate:
        p = np.maximum(p, 0.0)
    return p.sum(axis=0) * dt


def energy_totals(power: np.ndarray, dt: float, mask: np.ndarray | None = None) -> dict[EnergyVariant, float]:
    """Energy of all columns of ``power`` together, J, under each regeneration variant."""
    p = _window(power, mask)
    return {
        EnergyVariant.IDEAL: float(p.sum() * dt),
        EnergyVariant.NO_REGENERATION: float(np.maximum(p, 0.0).sum() * dt),
        EnergyVariant.SHARED_BUS: float(np.maximum(p.sum(axis=1), 0.0).sum() * dt),
    }


@dataclass(frozen=True)
class WalkingEnergy:
    """The paper's energy metric of one rollout (eq. 4) and its parts.

    Attributes
    ----------
    variants : dict
        J per cycle over the sagittal joints, for each :class:`EnergyVariant`.
    by_joint : dict
        J per cycle for every joint given, booked per drive: with regeneration for the ideal
        variant, without it otherwise (a shared bus does not split into drives).
    n_cycles : int
        Number of measured walk cycles c.
    variant : EnergyVariant
        The variant the reward uses.
    """

    variants: dict[EnergyVariant, float]
    by_joint: dict[str, float]
    n_cycles: int
    variant: EnergyVariant

    @property
    def per_cycle(self) -> float:
        """The reward's energy, J per cycle."""
        return self.variants[self.variant]


def walking_energy(
    current: np.ndarray,
    voltage: np.ndarray,
    dt: float,
    measured: np.ndarray,
    n_cycles: int,
    joint_names: Sequence[str],
    variant: EnergyVariant = EnergyVariant.NO_REGENERATION,
    metric_joints: Sequence[str] = SAGITTAL_JOINTS,
) -> WalkingEnergy:
    """Eq. 4: energy per measured walk cycle, summed over the metric's joints.

    Parameters
    ----------
    current, voltage : ndarray, shape (n, J)
        Drive current, A, and terminal voltage, V, per sample.
    dt : float
        Sample length, s.
    measured : ndarray of bool, shape (n,)
        The energy window (phases 7 to 10 of the measured cycles).
    n_cycles : int
        Number of walk cycles in the window (c).
    joint_names : sequence of str, length J
        Names of the columns.
    variant : EnergyVariant
        The total that :attr:`WalkingEnergy.per_cycle` returns.
    metric_joints : sequence of str
        Joints summed in the metric (default: the 6 sagittal joints).
    """
    if n_cycles < 1:
        raise BadInput(f"n_cycles: must be at least 1, got {n_cycles}")
    names = list(joint_names)
    missing = [j for j in metric_joints if j not in names]
    if missing:
        raise BadInput(f"joint_names: missing {missing}")
    p = np.asarray(current, dtype=float) * np.asarray(voltage, dtype=float)
    cols = [names.index(j) for j in metric_joints]
    totals = energy_totals(p[:, cols], dt, measured)
    per_drive = drive_energy(p, dt, measured, regenerate=variant is EnergyVariant.IDEAL)
    return WalkingEnergy(
        variants={v: e / n_cycles for v, e in totals.items()},
        by_joint={name: float(e) / n_cycles for name, e in zip(names, per_drive)},
        n_cycles=n_cycles,
        variant=variant,
    )
