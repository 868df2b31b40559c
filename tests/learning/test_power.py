"""PoWER ask/tell (the paper's section 3.2) and the O(sigma N) evolving parametrization."""

import math

import numpy as np
import pytest

from evopolctl.config import FunctionTaskParams, ScheduleKind, ScheduleParams
from evopolctl.errors import EvopolError
from evopolctl.learners.power import PoWER, exploration_noise
from evopolctl.learners.schedules import Progress, initial_resolution, next_resolution
from evopolctl.policy import SplinePolicy
from evopolctl.tasks.function import FunctionTask

TASK = FunctionTask(FunctionTaskParams())
SETTINGS = dict(n_iter=100, sigma=3, variance=0.01, decay=0.965)


def schedule_step(sp, learner):
    return next_resolution(sp, Progress(learner.n_told + 1, learner.n_iter, learner.resolution,
                                        learner.last_grown, tuple(learner.best_history)))


def run_sigma_way(seed, sp):
    k = initial_resolution(sp)
    learner = PoWER(seed=seed, initial=TASK.initial(k), n_knots=k, **SETTINGS)
    executed = []
    while not learner.done:
        c = learner.ask()
        learner.tell(c, TASK.evaluate(c.policies).reward)
        learner.grow(schedule_step(sp, learner))
        executed.append(c.params.copy())
    return executed


def run_reference_way(seed, sp):
    """The reference code's way: keep every rollout and re-parametrize ALL of them on growth."""
    k = initial_resolution(sp)
    mean = TASK.initial(k)[0]
    variance = np.full(k, SETTINGS["variance"])
    past: list[tuple[float, int, np.ndarray]] = []  # (reward, index, params at the current resolution)
    executed = []
    n_iter = SETTINGS["n_iter"]
    for index in range(n_iter + 1):
        if index == 0:
            theta = mean.copy()
        elif index == n_iter:
            theta = sorted(past, key=lambda e: (-e[0], e[1]))[0][2].copy()
        else:
            theta = np.clip(mean + exploration_noise(seed, index, (1, mean.size))[0] * np.sqrt(variance), 0, 1)
        executed.append(theta[None, :].copy())
        reward = TASK.evaluate((SplinePolicy(theta),)).reward
        past.append((reward, index, theta))
        elite = sorted(past, key=lambda e: (-e[0], e[1]))[: SETTINGS["sigma"]]
        w = np.array([e[0] for e in elite])
        mean = mean + np.tensordot(w, np.stack([e[2] for e in elite]) - mean, axes=1) / w.sum()
        variance = variance * SETTINGS["decay"]

        target = next_resolution(sp, Progress(index + 2, n_iter, mean.size, 0, ()))
        if target > mean.size:
            new_x = np.linspace(0, 1, target)  # Algorithm 1, written out
            variance = np.interp(new_x, np.linspace(0, 1, mean.size), variance)
            mean = SplinePolicy(mean)(new_x)
            past = [(r, i, SplinePolicy(p)(new_x)) for r, i, p in past]
    return executed


@pytest.mark.parametrize("seed", [0, 1, 7, 42])
@pytest.mark.parametrize("kind", [ScheduleKind.LINEAR, ScheduleKind.DOUBLING])
def test_regrowing_only_the_importance_sampled_set_matches_regrowing_every_rollout(seed, kind):
    sp = ScheduleParams(kind=kind, knots_from=4, knots_to=30)
    ours, reference = run_sigma_way(seed, sp), run_reference_way(seed, sp)
    assert len(ours) == len(reference) == 101
    for a, b in zip(ours, reference):
        np.testing.assert_array_equal(a, b)


def test_the_first_rollout_is_the_initial_policy_and_the_last_the_best_without_noise():
    learner = PoWER(seed=3, initial=0.5, n_knots=5, **{**SETTINGS, "n_iter": 10})
    rewards = {}
    while not learner.done:
        c = learner.ask()
        r = TASK.evaluate(c.policies).reward
        rewards[c.index] = (r, c.params)
        learner.tell(c, r)
        if c.index == 0:
            assert c.noiseless and np.all(c.params == 0.5)
    last = c
    best_index = max((i for i in rewards if i < 10), key=lambda i: rewards[i][0])
    assert last.index == 10 and last.noiseless
    np.testing.assert_array_equal(last.params, rewards[best_index][1])


def test_mean_update_is_the_reward_weighted_average_of_the_elite():
    learner = PoWER(seed=0, initial=0.5, n_knots=4, sigma=2, n_iter=10, variance=0.01, decay=1.0)
    told = []
    for reward in (0.2, 0.5, 0.3):
        c = learner.ask()
        learner.tell(c, reward)
        told.append((reward, c.params))
    (r1, p1), (r2, p2) = sorted(told, key=lambda e: -e[0])[:2]
    np.testing.assert_allclose(learner.mean, (r1 * p1 + r2 * p2) / (r1 + r2), atol=1e-15)


def test_exploration_variance_decays_per_iteration():
    learner = PoWER(seed=0, initial=0.5, n_knots=4, n_iter=20, sigma=3, variance=0.04, decay=0.9)
    for _ in range(5):
        c = learner.ask()
        learner.tell(c, 0.5)
    np.testing.assert_allclose(learner.variance, 0.04 * 0.9**5)


def test_noise_of_a_rollout_depends_only_on_seed_and_index():
    a = exploration_noise(5, 17, (2, 6))
    np.testing.assert_array_equal(a, exploration_noise(5, 17, (2, 6)))
    assert not np.array_equal(a, exploration_noise(5, 18, (2, 6)))
    assert not np.array_equal(a, exploration_noise(6, 17, (2, 6)))


@pytest.mark.parametrize("reward", [0.0, -1.0, math.nan, math.inf])
def test_non_positive_or_non_finite_rewards_are_an_error(reward):
    learner = PoWER(seed=0, initial=0.5, n_knots=4, **SETTINGS)
    with pytest.raises(EvopolError, match="positive"):
        learner.tell(learner.ask(), reward)


def test_state_round_trip_continues_identically():
    sp = ScheduleParams(kind=ScheduleKind.LINEAR, knots_from=4, knots_to=12)
    a = PoWER(seed=9, initial=0.5, n_knots=4, **SETTINGS)
    for _ in range(37):
        c = a.ask()
        a.tell(c, TASK.evaluate(c.policies).reward)
        a.grow(schedule_step(sp, a))
    b = PoWER.from_state(a.state())
    while not a.done:
        ca, cb = a.ask(), b.ask()
        np.testing.assert_array_equal(ca.params, cb.params)
        r = TASK.evaluate(ca.policies).reward
        a.tell(ca, r)
        b.tell(cb, r)
        a.grow(schedule_step(sp, a))
        b.grow(schedule_step(sp, b))


def test_cyclic_learner_keeps_first_knot_equal_to_last():
    learner = PoWER(seed=1, initial=0.5, n_knots=5, cyclic=True, **SETTINGS)
    for _ in range(10):
        c = learner.ask()
        assert c.params[0, 0] == c.params[0, -1]
        learner.tell(c, 0.5 + c.index / 100)
    learner.grow(9)
    assert learner.mean[0, 0] == learner.mean[0, -1]
