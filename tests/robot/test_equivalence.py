"""The same GaitPattern through RobotExecutor -> loopback emulator -> MuJoCo equals MujocoExecutor directly."""

from pathlib import Path

import numpy as np
import pytest

from evopolctl.config import load_experiment
from evopolctl.errors import BadInput
from evopolctl.gait.com_height import policy_from_knots
from evopolctl.gait.params import GaitParams
from evopolctl.gait.pattern import plan_gait
from evopolctl.policy import SplinePolicy
from evopolctl.robot.bridge.server import BridgeConfig, BridgeServer
from evopolctl.robot.bridge.emulator import MujocoPlant
from evopolctl.execution import RolloutStatus
from evopolctl.sim.executor import MujocoExecutor
from evopolctl.sim.params import SimParams
from evopolctl.tasks.walking import WalkingTask

from tests.robot.conftest import FAST, SECRET, assert_same_outcome, robot_executor

pytestmark = pytest.mark.exclusive  # wall-clock timing (heartbeats, stops within a second)

RUNS = Path(__file__).resolve().parents[2] / "runs"
SHORT_GAIT = dict(wait_1=0.2, initialization=0.3, wait_2=0.5, wait_end=0.3, n_cycles=1)


def test_emulated_rollout_has_the_simulation_executors_traces_and_energies(bridge, short_pattern, short_direct):
    out = robot_executor(bridge()).run(short_pattern)
    assert out.status is RolloutStatus.OK
    assert_same_outcome(out, short_direct)
    # the energy is the measured I and U's, to the bit
    assert out.metrics["energy_per_cycle"] == short_direct.metrics["energy_per_cycle"]
    np.testing.assert_array_equal(out.traces["current"], short_direct.traces["current"])
    np.testing.assert_array_equal(out.traces["voltage"], short_direct.traces["voltage"])


def test_robot_and_sim_outcomes_of_one_pattern_carry_the_same_trace_names_and_metric_keys(bridge, short_pattern,
                                                                                         short_direct):
    out = robot_executor(bridge()).run(short_pattern)
    assert set(out.traces) == set(short_direct.traces)
    assert set(out.metrics) == set(short_direct.metrics)
    for name, want in short_direct.traces.items():
        assert out.traces[name].shape == want.shape, name


@pytest.mark.slow
def test_a_sequence_of_policies_gives_the_same_rollouts_as_the_simulation(bridge):
    """As a learning run would: several candidates, one emulator, one session per rollout."""
    gait = GaitParams(**SHORT_GAIT)
    server = bridge()
    robot, sim = robot_executor(server), MujocoExecutor()
    for knots in ([0.5, 0.5, 0.5], [0.2, 0.8, 0.2], [0.7, 0.4, 0.9, 0.7]):
        pattern = plan_gait(gait, policy_from_knots(knots))
        assert_same_outcome(robot.run(pattern), sim.run(pattern))
    assert [e.detail["rollout"] for e in server.events_of("started")] == [1, 2, 3]


def test_a_fall_on_the_robot_side_is_a_failed_outcome_as_in_simulation(short_pattern):
    """Without feed-forward the robot falls; the bridge reports it in DONE, the outcome says failed."""
    params = SimParams(spring_feedforward=False, torque_feedforward=False)
    with BridgeServer(MujocoPlant(params), SECRET, BridgeConfig(port=0, realtime=False, **FAST)) as server:
        out = robot_executor(server, sim_params=params).run(short_pattern)
    direct = MujocoExecutor(params).run(short_pattern)
    assert direct.metrics["fell"] and out.metrics["fell"] and out.reason.startswith("fell")
    assert_same_outcome(out, direct)
    assert out.metrics["energy_per_cycle"] is None


def test_a_pattern_off_the_control_rate_is_bad_input(bridge):
    pattern = plan_gait(GaitParams(wait_1=0.2, initialization=0.3, wait_2=0.5, wait_end=0.3, n_cycles=1, dt=0.002))
    server = bridge()
    with pytest.raises(BadInput, match="control period"):
        robot_executor(server, sim_params=SimParams(timestep=0.001)).run(pattern)
    assert not server.events_of("upload")


@pytest.mark.slow
def test_the_whole_table1_gait_streams_all_frames_and_matches_the_simulation(bridge):
    """The default 15.55 s gait: 15 551 frames of every channel, none lost, as fast as the link allows."""
    pattern = plan_gait(GaitParams())
    ex = robot_executor(bridge())
    out = ex.run(pattern)
    assert ex.last_recording.n == pattern.n == 15551
    np.testing.assert_array_equal(ex.last_recording.seq, np.arange(pattern.n))
    assert_same_outcome(out, MujocoExecutor().run(pattern))


@pytest.mark.slow
def test_the_walking_task_gets_the_same_rewards_and_energies_through_the_emulator(bridge):
    """The walking task of runs/walking-sim.toml (short waits, one cycle) on either executor."""
    params = load_experiment(RUNS / "walking-sim.toml").task
    params = params.model_copy(update={"gait": params.gait.model_copy(update=SHORT_GAIT)})
    server = bridge()
    sim = WalkingTask(params)
    robot = WalkingTask(params, executor=robot_executor(server, sim_params=params.sim))
    for knots in ([0.5, 0.5, 0.5, 0.5, 0.5], [0.3, 0.7, 0.4, 0.6, 0.3]):
        policy = (SplinePolicy(np.array(knots), cyclic=True),)
        a, b = sim.evaluate(policy), robot.evaluate(policy)
        assert (b.status, b.reward, b.metrics["energy_per_cycle"]) == (a.status, a.reward, a.metrics["energy_per_cycle"]) and b.executor == f"robot {server.address}"
        assert set(b.traces) == set(a.traces)
        for name, want in a.traces.items():
            np.testing.assert_allclose(b.traces[name], want, rtol=0, atol=1e-6, equal_nan=True, err_msg=name)
