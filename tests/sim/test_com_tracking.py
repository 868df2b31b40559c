"""The simulated CoM follows the planned one: the planner plans the model's own whole-body CoM.

Before, the waist sat a fixed 0.14 m above a point-mass CoM and the simulated CoM ran 13 to
40 mm off the plan (docs/results.md, issue 11). Offsets are measured relative to the feet on
the ground (``support_*``: open-loop walking drifts with the feet, which slip about half a
millimetre at each lift-off and touchdown), and reported in the world frame as well.
"""

from pathlib import Path

import numpy as np
import pytest

from evopolctl.config import load_experiment
from evopolctl.execution import RolloutStatus
from evopolctl.policy import SplinePolicy
from evopolctl.tasks import make_task

WALKING = Path(__file__).resolve().parents[2] / "runs" / "walking-sim.toml"


@pytest.mark.slow
def test_the_simulated_com_follows_the_plan_for_the_constant_gait_and_random_feasible_policies():
    experiment = load_experiment(WALKING)
    task = make_task(experiment)
    nominal = experiment.task.gait.nominal_value
    rng = np.random.default_rng(11)
    policies = [np.full(4, nominal)] + [np.clip(nominal + 0.25 * rng.standard_normal(rng.integers(4, 13)), 0, 1)
                                        for _ in range(7)]
    feasible = 0
    for knots in policies:
        out = task.evaluate((SplinePolicy(knots, cyclic=True),))
        if out.status is not RolloutStatus.OK:
            continue
        feasible += 1
        off = out.metrics["com_offset_mm"]
        assert off["support_mean"] <= 3.0 and off["support_rms"] <= 5.0, (knots, off)
    assert feasible >= 5


def test_without_friction_compensation_the_lagging_joints_leave_the_com_further_off_the_plan():
    """The drives' Coulomb friction (2 to 2.4 Nm) against a 300 Nm/rad servo lags each joint by
    about 0.4 deg unless the controller compensates it; the CoM then runs off the plan."""
    experiment = load_experiment(WALKING)
    sim = experiment.task.sim
    off = {}
    for compensated in (True, False):
        exp = experiment.model_copy(update={"task": experiment.task.model_copy(update={
            "sim": sim.model_copy(update={"friction_compensation": compensated})})})
        out = make_task(exp).evaluate((SplinePolicy(np.full(4, experiment.task.gait.nominal_value), cyclic=True),))
        off[compensated] = out.metrics["com_offset_mm"]
    assert off[False]["support_mean"] > 2 * off[True]["support_mean"]
    assert off[False]["world_mean"] > 2 * off[True]["world_mean"]
