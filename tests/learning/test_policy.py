"""Spline policies and Algorithm 1 (the paper's section 3.1)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evopolctl.errors import BadInput
from evopolctl.policy import SplinePolicy, evolve, knot_positions

values = st.integers(4, 20).flatmap(
    lambda k: st.lists(st.floats(0.0, 1.0), min_size=k, max_size=k).map(np.array))


@given(values, st.booleans())
@settings(max_examples=60, deadline=None)
def test_k_to_2k_minus_1_is_exact(v, cyclic):
    p = SplinePolicy(v, cyclic)
    q, error = evolve(p, 2 * p.n_knots - 1)
    t = np.linspace(0, 1, 2001)
    assert np.max(np.abs(q(t) - p(t))) < 1e-12
    assert error < 1e-12


@given(values, st.integers(1, 15), st.booleans())
@settings(max_examples=60, deadline=None)
def test_k_to_l_stays_within_the_reported_error(v, extra, cyclic):
    p = SplinePolicy(v, cyclic)
    q, error = evolve(p, p.n_knots + extra)
    t = np.random.default_rng(0).random(5000)
    assert np.max(np.abs(q(t) - p(t))) <= error * (1 + 1e-9) + 1e-12


def test_k_to_k_plus_1_is_not_exact_in_general():
    p = SplinePolicy(np.array([0.1, 0.9, 0.2, 0.8, 0.3]))
    _, error = evolve(p, 6)
    assert error > 1e-3


def test_the_new_policy_passes_through_the_old_curve_at_its_knots():
    p = SplinePolicy(np.array([0.1, 0.9, 0.2, 0.8, 0.3]))
    q, _ = evolve(p, 11)
    np.testing.assert_allclose(q.values, p(knot_positions(11)), atol=1e-15)


@given(values)
@settings(max_examples=40, deadline=None)
def test_cyclic_policies_are_c1_and_c2_across_the_cycle_boundary(v):
    p = SplinePolicy(v, cyclic=True)
    for nu in (0, 1, 2):
        assert p(1.0 - 1e-12, nu) == pytest.approx(p(0.0, nu), abs=1e-6)
    assert p.values[-1] == p.values[0]


def test_cyclic_policies_repeat_with_period_one():
    p = SplinePolicy(np.array([0.2, 0.7, 0.4, 0.2]), cyclic=True)
    t = np.linspace(0, 1, 50)
    np.testing.assert_allclose(p(t + 3.0), p(t), atol=1e-12)


def test_clipping_is_counted():
    p, n = SplinePolicy.clipped(np.array([-0.1, 0.5, 1.2, 1.0]))
    assert n == 2
    np.testing.assert_array_equal(p.values, [0.0, 0.5, 1.0, 1.0])


def test_evolve_refuses_to_shrink():
    with pytest.raises(BadInput):
        evolve(SplinePolicy(np.full(5, 0.5)), 4)


def test_too_few_knots_is_bad_input():
    with pytest.raises(BadInput, match="at least"):
        SplinePolicy(np.array([0.5]))
