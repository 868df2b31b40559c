"""Telemetry at 1 kHz with all channels, for a whole 16 s rollout, in real time, without loss."""

import numpy as np
import pytest

from evopolctl.gait.params import GaitParams
from evopolctl.gait.pattern import plan_gait
from evopolctl.robot.protocol import CHANNELS
from evopolctl.sim.executor import MujocoExecutor

from tests.robot.conftest import assert_same_outcome, robot_executor

pytestmark = pytest.mark.exclusive  # wall-clock timing (heartbeats, stops within a second)


@pytest.mark.slow
def test_a_whole_table1_rollout_streams_at_1khz_in_real_time_without_loss(bridge):
    pattern = plan_gait(GaitParams())  # Table 1: 15.55 s, 15 551 samples at 1 kHz
    ex = robot_executor(bridge(realtime=True))
    out = ex.run(pattern)
    rec = ex.last_recording
    assert rec.n == pattern.n == 15551
    np.testing.assert_array_equal(rec.seq, np.arange(pattern.n, dtype=np.uint64))
    assert all(rec.channels[c.name].shape == (pattern.n, *c.shape) for c in CHANNELS)
    streamed = (rec.arrival_ns[-1] - rec.arrival_ns[0]) / 1e9
    assert 15.3 < streamed < 16.5  # paced at the control rate, not bursts
    assert np.diff(rec.arrival_ns).max() < 0.5e9  # never near the telemetry timeout
    assert_same_outcome(out, MujocoExecutor().run(pattern))
