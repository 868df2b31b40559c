"""The COMAN walking task (the paper's section 4): learn the vertical CoM that saves energy.

The policy is one cyclic spline over a walk cycle (the paper's Fig. 9), values in [0, 1]
mapped to the gait's height range ``[gait.height_min, gait.height_max]``. Each rollout plans
the whole walk with that height (:func:`evopolctl.gait.plan_gait`: the same footsteps and
phase times for every policy, so the speed never changes), executes it, and measures the
electric energy per walk cycle of the 6 sagittal drives (eqs. 3 and 4, the executor's
``energy_variant``). The reward is R = exp(-k E / normalisation).

A rollout that cannot be walked is never a crash. It gets the reward ``failure_reward``
(positive, as PoWER needs, and far below any walking gait's) and is stored with a status and
a reason:

- ``failed``: the gait generator refuses the policy (a spline that overshoots the height range
  or falls faster than gravity: :class:`~evopolctl.errors.GaitError`), the robot falls, a
  spring deflection reached ``deflection_limit_deg``, or the measured ZMP was inside the
  support polygon for less than ``zmp_inside_min`` of the supported samples.

A rollout cut short by a fault that is not the policy's doing (the hardware executor's
:class:`~evopolctl.errors.RolloutAborted`: a dropped connection, a telemetry gap, the
operator) is not judged here: the exception reaches the learning loop, which stores the
rollout as ``aborted``, does not tell the learner, and stops the run for ``resume``.
"""

from __future__ import annotations

import math

import numpy as np

from evopolctl.config import WalkingTaskParams
from evopolctl.energy import EnergyVariant
from evopolctl.errors import ConfigError, GaitError
from evopolctl.gait import GaitPattern, plan_gait
from evopolctl.policy import SplinePolicy
from evopolctl.execution import Executor, Outcome
from evopolctl.status import RolloutStatus

#: Executor traces kept per rollout (downsampled to ``trace_step``): what the report draws.
KEPT_TRACES = ("t", "com", "com_planned", "zmp_measured", "zmp_ref", "foot_left", "foot_right", "contact",
               "deflection", "waist_pos", "waist_rpy", "link_angle", "measured", "phase")


def cumulative_energy(power: np.ndarray, dt: float, measured: np.ndarray, regenerate: bool) -> np.ndarray:
    """Each drive's energy since the start of the measured window, J, shape (n, J).

    Parameters
    ----------
    power : ndarray, shape (n, J)
        Electric power U I per drive, W, at the pattern's samples.
    dt : float
        Sample step, s.
    measured : ndarray of bool, shape (n,)
        The energy window; outside it nothing is booked (the curve is flat).
    regenerate : bool
        Book negative power (the ideal variant); otherwise it counts as zero, as in the metric.
    """
    p = power if regenerate else np.maximum(power, 0.0)
    return np.cumsum(np.where(measured[:, None], p, 0.0), axis=0) * dt


def kept_traces(traces: dict[str, np.ndarray], dt: float, trace_step: float,
                variant: EnergyVariant) -> dict[str, np.ndarray]:
    """The traces a walking rollout stores: :data:`KEPT_TRACES` every ``trace_step`` s.

    The cumulative per-joint energy (``energy_cumulative``, J, (m, 12)) is integrated at the
    full sample step first and then sampled, so it is exact at the kept samples. Floats are
    stored as float32 (micrometres and millijoules are far below what the figures resolve).
    """
    every = max(1, round(trace_step / dt))
    energy = cumulative_energy(traces["power"], dt, traces["measured"], variant is EnergyVariant.IDEAL)
    kept = {name: traces[name][::every] for name in KEPT_TRACES}
    kept["energy_cumulative"] = energy[::every]
    kept["foot_size"] = traces["foot_size"]
    return {k: v.astype(np.float32) if v.dtype.kind == "f" and k != "t" else v for k, v in kept.items()}


def heel_strikes(t: np.ndarray, contact: np.ndarray) -> np.ndarray:
    """Times at which a foot touches down, s: samples where a contact flag turns on.

    Parameters
    ----------
    t : ndarray, shape (n,)
    contact : ndarray of bool, shape (n, 2)
    """
    on = np.asarray(contact, dtype=bool)
    return t[1:][(on[1:] & ~on[:-1]).any(axis=1)]


class WalkingTask:
    """Learn COMAN's vertical CoM over one walk cycle for the least electric energy.

    Parameters
    ----------
    params : WalkingTaskParams
    executor : Executor, optional
        Runs a :class:`~evopolctl.gait.GaitPattern` and returns its measured
        :class:`~evopolctl.execution.Outcome` (``ok`` or ``failed``), or raises
        :class:`~evopolctl.errors.RolloutAborted`.
        Default: the MuJoCo model with ``params.sim`` (``executor = "mujoco"``); the real robot's
        adapter is passed in by whoever builds it.
    """

    dims = 1
    cyclic = True
    name = "walking"

    def __init__(self, params: WalkingTaskParams, executor: Executor | None = None):
        self.params = params
        if executor is None:
            if params.executor != "mujoco":
                raise ConfigError(f"task.executor = {params.executor!r} needs its executor: on the command line "
                                  "--robot tcp://HOST:PORT, from Python the hardware adapter passed in; only "
                                  "'mujoco' is built here")
            from evopolctl.sim.executor import MujocoExecutor  # mujoco loads only when a task runs

            executor = MujocoExecutor(params.sim)
        self.executor = executor

    @property
    def executor_name(self) -> str:
        return self.executor.name

    def initial(self, n_knots: int) -> np.ndarray:
        """The constant nominal height (the baseline gait), shape (1, n_knots)."""
        return np.full((1, n_knots), self.params.gait.nominal_value)

    def reward(self, energy: float) -> float:
        """R = exp(-k E / normalisation) for an energy per cycle E, J."""
        return math.exp(-self.params.k * energy / self.params.normalisation)

    def plan(self, policy: SplinePolicy) -> GaitPattern:
        """The gait of ``policy``; raises :class:`~evopolctl.errors.GaitError` if it cannot be planned."""
        return plan_gait(self.params.gait, policy, self.params.sim.body())

    def _failure(self, reason: str, **extra) -> Outcome:
        return Outcome(reward=self.params.failure_reward, status=RolloutStatus.FAILED, reason=reason,
                       executor=self.executor.name, **extra)

    def evaluate(self, policies: tuple[SplinePolicy, ...]) -> Outcome:
        """Plan, execute and measure one rollout (never raises for a policy the robot cannot walk)."""
        (policy,) = policies
        try:
            pattern = self.plan(policy)
        except GaitError as exc:
            return self._failure(f"gait: {exc}")
        result = self.executor.run(pattern)
        return self.judge(result, pattern.dt)

    def judge(self, result: Outcome, dt: float) -> Outcome:
        """Turn an executor's result into the learner's outcome: limits, energy, reward, traces."""
        p = self.params
        m = result.metrics
        metrics = {k: v for k, v in m.items() if k != "reason"}
        traces = kept_traces(result.traces, dt, p.trace_step, p.sim.energy_variant) if result.traces else {}
        energy = m.get("energy_per_cycle")
        if result.status is not RolloutStatus.OK:
            return self._failure(result.reason or result.status.value, metrics=metrics, traces=traces)
        if m["max_deflection_deg"] >= p.deflection_limit_deg:
            return self._failure(f"spring deflection {m['max_deflection_deg']:.2f} deg reached the "
                                 f"{p.deflection_limit_deg:g} deg limit", metrics=metrics, traces=traces)
        inside = m["zmp_inside_fraction" if p.zmp_polygon == "planned" else "zmp_inside_fraction_measured_feet"]
        if inside < p.zmp_inside_min:
            return self._failure(f"measured ZMP inside the support polygon ({p.zmp_polygon} feet) for "
                                 f"{100 * inside:.2f} % of the supported samples "
                                 f"(at least {100 * p.zmp_inside_min:g} % required)",
                                 metrics=metrics, traces=traces)
        metrics["energy_ratio"] = energy / p.normalisation
        return Outcome(reward=self.reward(energy), status=RolloutStatus.OK, metrics=metrics, traces=traces,
                       executor=self.executor.name)


__all__ = ["KEPT_TRACES", "WalkingTask", "cumulative_energy", "heel_strikes", "kept_traces"]
