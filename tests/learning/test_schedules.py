"""Knot schedules (the reference code's linear growth, exact doubling, and our plateau rule)."""

from evopolctl.config import ScheduleKind, ScheduleParams
from evopolctl.learners.schedules import Progress, doubling_steps, initial_resolution, next_resolution


def resolutions(sp: ScheduleParams, n_iter: int = 100, history=lambda it: ()) -> list[int]:
    """Resolution of each iteration; ``history(it)`` is the best-reward history before it."""
    k, last, out = initial_resolution(sp), 0, []
    for it in range(1, n_iter + 1):
        new = next_resolution(sp, Progress(it, n_iter, k, last, history(it)))
        if new > k:
            last = it - 1
        k = new
        out.append(k)
    return out


def test_linear_grows_one_knot_every_round_n_over_to_minus_from_iterations():
    ks = resolutions(ScheduleParams(kind=ScheduleKind.LINEAR, knots_from=4, knots_to=26))
    # round(100 / 22) = 5: the reference code ends at 4 + 20 = 24 knots.
    assert ks[-1] == 24
    assert [i + 1 for i in range(1, 100) if ks[i] > ks[i - 1]][:3] == [5, 10, 15]
    assert ks[4] == 5  # the first growth, before iteration 5


def test_linear_4_to_30_ends_at_29_knots_as_the_reference():
    assert resolutions(ScheduleParams(kind=ScheduleKind.LINEAR, knots_from=4, knots_to=30))[-1] == 29


def test_fixed_uses_knots_to_throughout():
    sp = ScheduleParams(kind=ScheduleKind.FIXED, knots_from=4, knots_to=30)
    assert set(resolutions(sp)) == {30}


def test_doubling_passes_through_2k_minus_1():
    assert doubling_steps(4, 30) == [7, 13, 25]
    ks = resolutions(ScheduleParams(kind=ScheduleKind.DOUBLING, knots_from=4, knots_to=30))
    assert sorted(set(ks)) == [4, 7, 13, 25]


def test_plateau_grows_only_when_the_best_reward_stalls():
    sp = ScheduleParams(kind=ScheduleKind.PLATEAU, knots_from=4, knots_to=30, patience=3, tolerance=0.01)
    rising = resolutions(sp, history=lambda it: tuple(0.1 * 1.5**i for i in range(it - 1)))
    assert set(rising) == {4}
    flat = resolutions(sp, history=lambda it: tuple([0.5] * (it - 1)))
    assert flat[-1] == 30 and flat[3] == 4 and flat[4] == 5


def test_no_growth_past_knots_to_nor_past_the_last_iteration():
    sp = ScheduleParams(kind=ScheduleKind.LINEAR, knots_from=4, knots_to=6)
    assert resolutions(sp)[-1] == 6
    assert next_resolution(sp, Progress(101, 100, 4, 0, ())) == 4


def test_ladder_steps_when_the_best_reward_reaches_each_level_or_the_deadline():
    sp = ScheduleParams(kind=ScheduleKind.LADDER, knots_from=6, knots_to=20, ladder=(
        {"knots": 10, "reward": 0.4, "by_iteration": 40}, {"knots": 20, "reward": 0.75, "by_iteration": 80}))
    assert next_resolution(sp, Progress(5, 100, 6, 0, (0.3,))) == 6
    assert next_resolution(sp, Progress(5, 100, 6, 0, (0.41,))) == 10
    assert next_resolution(sp, Progress(5, 100, 6, 0, (0.8,))) == 20
    assert next_resolution(sp, Progress(40, 100, 6, 0, (0.1,))) == 10
    assert next_resolution(sp, Progress(80, 100, 10, 0, (0.5,))) == 20
    assert next_resolution(sp, Progress(100, 100, 6, 0, (0.9,))) == 6  # not before the final rollout


def test_plateau_with_the_longest_patience_still_grows():
    from evopolctl.learners.power import HISTORY

    sp = ScheduleParams(kind=ScheduleKind.PLATEAU, knots_from=4, knots_to=30, patience=64, tolerance=0.01)
    assert next_resolution(sp, Progress(80, 100, 4, 0, tuple([0.5] * HISTORY))) == 5
