"""Phases: Table 1 as data, the repeated walk cycle, configurable durations, per-sample labels."""

import numpy as np
import pytest

from evopolctl.gait.params import GaitParams
from evopolctl.gait.pattern import plan_gait
from evopolctl.gait.phases import PHASE_KINDS, TABLE_1, WALK_CYCLE, Phase, Support, build_timeline


def test_default_timeline_reproduces_table_1():
    tl = build_timeline(GaitParams())
    for row, (phase, start, duration) in enumerate(TABLE_1):
        assert tl.phase[row] == phase
        assert tl.start[row] == pytest.approx(start, abs=1e-12)
        assert tl.duration[row] == pytest.approx(duration, abs=1e-12)


def test_walk_cycle_is_phases_7_to_10_repeated_n_cycles_times_and_lasts_1_3_s():
    params = GaitParams(n_cycles=4)
    tl = build_timeline(params)
    walking = tl.cycle >= 0
    assert tl.phase[walking].tolist() == [int(p) for p in WALK_CYCLE] * 4
    assert tl.cycle[walking].tolist() == [c for c in range(4) for _ in range(4)]
    assert params.cycle_duration == pytest.approx(1.30)
    assert tl.walk_start == pytest.approx(8.25)  # t1: start of phase 7
    assert tl.walk_end == pytest.approx(8.25 + 4 * 1.30)  # t2: end of phase 10, fourth cycle


def test_walk_ends_with_a_left_step_a_transfer_and_a_wait():
    tl = build_timeline(GaitParams())
    assert tl.phase[-3:].tolist() == [Phase.STOP_LEFT_SINGLE, Phase.STOP_TRANSFER, Phase.WAIT_END]
    assert tl.total == pytest.approx(15.55)


def test_right_single_means_the_right_foot_supports():
    assert PHASE_KINDS[Phase.FIRST_RIGHT_SINGLE].support is Support.RIGHT
    assert PHASE_KINDS[Phase.LEFT_SINGLE].support is Support.LEFT
    assert PHASE_KINDS[Phase.TRANSFER].support is Support.BOTH


def test_every_duration_is_configurable_and_zero_waits_are_dropped():
    params = GaitParams(wait_1=0.0, initialization=0.0, wait_2=0.25, transfer=0.4, single_support=0.6,
                        double_support=0.2, stop_transfer=0.5, wait_end=0.0, n_cycles=2)
    tl = build_timeline(params)
    assert Phase.WAIT_1 not in tl.phase and Phase.INITIALIZATION not in tl.phase
    assert tl.total == pytest.approx(0.25 + 0.4 + 0.8 + 2 * 1.6 + 0.6 + 0.5)
    np.testing.assert_allclose(tl.end[:-1], tl.start[1:])


def test_each_sample_carries_its_phase_and_cycle(short_params):
    g = plan_gait(short_params)
    tl = build_timeline(short_params)
    for k in range(tl.phase.shape[0]):
        i = int(round(tl.start[k] / g.dt))
        assert g.phase[i] == tl.phase[k] and g.cycle[i] == tl.cycle[k]
        assert g.phase[i - 1] == tl.phase[k - 1] if k else True
    assert np.array_equal(g.measured, g.cycle >= 0)
    assert np.isin(g.phase[g.measured], [int(p) for p in WALK_CYCLE]).all()
    window = g.t[g.measured]
    assert window[0] == pytest.approx(tl.walk_start)
    assert window[-1] + g.dt == pytest.approx(tl.walk_end)
