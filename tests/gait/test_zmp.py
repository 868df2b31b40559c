"""The CoM solver (the paper's eq. 6-13): exactness, the constant-height closed form, convergence,
agreement of both solvers, and refusal where diagonal dominance is lost."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from evopolctl.coman import GRAVITY
from evopolctl.errors import GaitError
from evopolctl.gait.pattern import plan_gait
from evopolctl.gait.zmp import solve_com, solve_com_thomas, zmp_from_com


@pytest.mark.parametrize("varying", [False, True], ids=["constant-height", "varying-height"])
def test_zmp_of_generated_com_equals_reference_to_1e_9_at_every_interior_sample(short_params, wavy_policy, varying):
    g = plan_gait(short_params, wavy_policy if varying else None)
    walking = g.measured
    if varying:
        assert np.ptp(g.com[walking, 2]) > 0.03 and np.abs(g.com_acc[:, 2]).max() > 1.0
    else:
        assert np.ptp(g.com[walking, 2]) == 0.0
    q = zmp_from_com(g.com[:, :2], g.com[:, 2], g.com_acc[:, 2], g.dt)
    assert np.abs(q - g.zmp_ref[1:-1]).max() < 1e-9


def _closed_form(t, q, p0, pn, w):
    T = t[-1]
    return q + (p0 - q) * np.sinh(w * (T - t)) / np.sinh(w * T) + (pn - q) * np.sinh(w * t) / np.sinh(w * T)


@pytest.mark.parametrize("solver", [solve_com, solve_com_thomas])
def test_constant_height_equals_the_exact_discrete_solution_to_1e_10(solver):
    dt, z, T, q, p0, pn = 1e-3, 0.305, 2.0, 0.03, -0.02, 0.11
    t = np.arange(int(round(T / dt)) + 1) * dt
    w = np.arccosh(1.0 + GRAVITY * dt**2 / (2 * z)) / dt
    p = solver(np.full_like(t, q), np.full_like(t, z), np.zeros_like(t), dt, p0, pn)
    assert np.abs(p - _closed_form(t, q, p0, pn, w)).max() < 1e-10


def test_constant_height_converges_to_the_continuous_lipm_at_second_order():
    z, T, q, p0, pn = 0.305, 1.0, 0.0, 0.05, -0.03
    omega = np.sqrt(GRAVITY / z)
    errors = []
    for dt in (0.01, 0.005, 0.0025, 0.00125):
        t = np.arange(int(round(T / dt)) + 1) * dt
        p = solve_com(np.zeros_like(t), np.full_like(t, z), np.zeros_like(t), dt, p0, pn)
        errors.append(np.abs(p - _closed_form(t, q, p0, pn, omega)).max())
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 1.95) & (orders < 2.05)), orders


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(3, 400),
    dt=st.sampled_from([5e-4, 1e-3, 2e-3, 5e-3]),
    seed=st.integers(0, 2**32 - 1),
)
def test_thomas_and_banded_solvers_agree_to_1e_12(n, dt, seed):
    rng = np.random.default_rng(seed)
    pz = rng.uniform(0.2, 0.4, n)
    pz_dd = rng.uniform(-8.0, 30.0, n)  # p_z'' + g stays positive
    q = rng.uniform(-0.5, 0.5, (n, 2))
    p0, pn = rng.uniform(-0.5, 0.5, 2), rng.uniform(-0.5, 0.5, 2)
    fast = solve_com(q, pz, pz_dd, dt, p0, pn)
    ref = solve_com_thomas(q, pz, pz_dd, dt, p0, pn)
    assert np.abs(fast - ref).max() < 1e-12
    # one axis at a time gives the same as both at once
    assert np.abs(solve_com(q[:, 1], pz, pz_dd, dt, p0[1], pn[1]) - fast[:, 1]).max() == 0.0


def test_thomas_and_banded_solvers_agree_on_a_planned_gait(short_params, wavy_policy):
    g = plan_gait(short_params, wavy_policy)
    args = (g.zmp_ref, g.com[:, 2], g.com_acc[:, 2], g.dt, g.zmp_ref[0], g.zmp_ref[-1])
    assert np.abs(solve_com(*args) - solve_com_thomas(*args)).max() < 1e-12


@given(arrays(float, 50, elements=st.floats(-1.0, 1.0)))
def test_solution_keeps_the_given_end_points(q):
    p = solve_com(q, np.full(50, 0.3), np.zeros(50), 1e-3, 0.25, -0.75)
    assert p[0] == 0.25 and p[-1] == -0.75


@pytest.mark.parametrize("solver", [solve_com, solve_com_thomas])
@pytest.mark.parametrize(
    "pz, pz_dd, needle",
    [(0.0, 0.0, "p_z <= 0"), (-0.1, 0.0, "p_z <= 0"), (0.3, -GRAVITY, "p_z'' + g <= 0"), (0.3, -12.0, "p_z'' + g <= 0")],
)
def test_refuses_where_diagonal_dominance_is_lost_naming_the_sample(solver, pz, pz_dd, needle):
    z, zdd = np.full(100, 0.3), np.zeros(100)
    z[37], zdd[37] = pz, pz_dd
    with pytest.raises(GaitError, match=r"sample 37 \(t = 0\.0370 s\).*" + needle.replace("+", r"\+")):
        solver(np.zeros(100), z, zdd, 1e-3, 0.0, 0.0)
