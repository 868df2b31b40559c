"""The walking task on the real MuJoCo model (short gaits): reward, energy, traces, failures."""

import dataclasses
import math

import numpy as np
import pytest

from evopolctl.coman import JOINT_NAMES, SAGITTAL_JOINTS
from evopolctl.config import WalkingTaskParams, validate_experiment
from evopolctl.errors import ConfigError, RolloutAborted
from evopolctl.execution import RolloutStatus
from evopolctl.loop import evaluate
from evopolctl.policy import SplinePolicy
from evopolctl.store.codec import decode_trace, encode_trace
from evopolctl.tasks import make_task
from evopolctl.tasks.walking import KEPT_TRACES, WalkingTask, cumulative_energy, heel_strikes


def test_initial_policy_is_the_constant_nominal_height(task, short_params):
    init = task.initial(5)
    assert init.shape == (1, 5)
    assert np.allclose(init, short_params.gait.nominal_value)
    assert task.dims == 1 and task.cyclic


def test_nominal_rollout_walks_and_its_reward_is_exp_of_minus_k_e(nominal, short_params):
    _, result, outcome = nominal
    assert outcome.status == "ok" and outcome.reason is None
    assert outcome.metrics["energy_per_cycle"] == pytest.approx(result.metrics["energy_per_cycle"])
    assert 5.0 < outcome.metrics["energy_per_cycle"] < 40.0
    assert outcome.reward == pytest.approx(math.exp(-short_params.k * outcome.metrics["energy_per_cycle"] / short_params.normalisation))
    assert outcome.executor == "mujoco"


def test_stored_traces_are_downsampled_and_the_cumulative_energy_adds_up_to_the_metric(nominal, short_params):
    pattern, result, outcome = nominal
    tr = outcome.traces
    assert set(KEPT_TRACES) | {"energy_cumulative", "foot_size"} == set(tr)
    every = round(short_params.trace_step / pattern.dt)
    assert tr["t"].shape[0] == -(-result.traces["t"].shape[0] // every)
    assert np.allclose(np.diff(tr["t"]), short_params.trace_step)
    assert tr["com"].dtype == np.float32 and tr["contact"].dtype == bool
    cols = [JOINT_NAMES.index(j) for j in SAGITTAL_JOINTS]
    total = tr["energy_cumulative"][-1, cols].sum() / short_params.gait.n_cycles
    assert total == pytest.approx(outcome.metrics["energy_per_cycle"], rel=1e-5)  # the no-regeneration total, booked per drive


def test_a_walking_rollouts_traces_are_stored_at_float32_bit_exact_and_over_2_3_times_smaller(nominal):
    # The precision is the task's choice (float32, t float64); the store keeps what it is given
    # to the bit. Today's codec stores this rollout's traces 2.49x smaller than the arrays;
    # Blosc of the values without their second differences, 1.88x.
    traces = nominal[2].traces
    assert {v.dtype.str for k, v in traces.items() if v.dtype.kind == "f" and k != "t"} == {"<f4"}
    assert traces["t"].dtype == np.float64
    stored = 0
    for name, array in traces.items():
        t = encode_trace(name, array)
        decoded = decode_trace(name, t.dtype, t.shape, t.codec, t.data, t.checksum)
        assert decoded.dtype == array.dtype and decoded.tobytes() == array.tobytes(), name
        stored += len(t.data)
    assert sum(a.nbytes for a in traces.values()) > 2.3 * stored


def test_cumulative_energy_books_only_the_window_and_drops_regeneration():
    power = np.array([[1.0, -2.0], [3.0, 4.0], [5.0, 6.0]])
    window = np.array([False, True, True])
    assert np.allclose(cumulative_energy(power, 0.5, window, regenerate=False), [[0, 0], [1.5, 2], [4, 5]])
    assert np.allclose(cumulative_energy(power, 1.0, np.ones(3, bool), regenerate=True)[-1], [9, 8])


def test_heel_strikes_are_the_touchdowns():
    t = np.arange(6) * 0.1
    contact = np.array([[1, 1], [1, 0], [1, 0], [1, 1], [0, 1], [1, 1]], dtype=bool)
    assert np.allclose(heel_strikes(t, contact), [0.3, 0.5])


def test_an_unplannable_policy_is_a_failed_rollout_with_the_failure_reward(task, short_params):
    wild = np.tile([0.0, 1.0], 8)[:15]
    wild[-1] = wild[0]
    outcome = task.evaluate((SplinePolicy(wild, cyclic=True),))
    assert outcome.status == "failed"
    assert outcome.reason.startswith("gait:")
    assert outcome.reward == short_params.failure_reward > 0.0
    assert outcome.metrics.get("energy_per_cycle") is None


@pytest.mark.parametrize("change, status, words", [
    ({"status": RolloutStatus.FAILED, "reason": "fell: waist tilted 30.0 deg"}, "failed", "fell"),
    ({"metrics": {"max_deflection_deg": 11.25}}, "failed", "spring deflection"),
    ({"metrics": {"zmp_inside_fraction": 0.9}}, "failed", "measured ZMP"),
])
def test_falls_and_limits_get_the_failure_reward_and_a_reason(nominal, task, short_params, change, status, words):
    pattern, result, _ = nominal
    metrics = {**result.metrics, **change.pop("metrics", {})}
    outcome = task.judge(dataclasses.replace(result, metrics=metrics, **change), pattern.dt)
    assert outcome.status == status
    assert words in outcome.reason
    assert outcome.reward == short_params.failure_reward
    assert outcome.traces  # a failed rollout keeps its traces for the report


def test_an_executor_fault_is_an_aborted_rollout_that_names_the_executor(task):
    """Executors raise RolloutAborted for a fault; the loop stores it aborted, without reward,
    under the executor's own name (not "none")."""

    class Faulty:
        name = "robot tcp://10.0.0.2:7311"

        def run(self, p):
            raise RolloutAborted("connection: the link dropped", metrics={"frames": 12})

    outcome, _ = evaluate(WalkingTask(task.params, Faulty()), (SplinePolicy(np.full(5, 0.5), cyclic=True),))
    assert (outcome.status, outcome.reason, outcome.executor) == (
        RolloutStatus.ABORTED, "connection: the link dropped", "robot tcp://10.0.0.2:7311")
    assert outcome.reward is None and outcome.metrics == {"frames": 12}


def test_the_robot_executor_must_be_passed_in():
    with pytest.raises(ConfigError, match="executor"):
        WalkingTask(WalkingTaskParams(executor="robot"))


def test_experiment_files_validate_and_make_the_walking_task(short_experiment):
    assert short_experiment.task.kind == "walking"
    assert isinstance(make_task(short_experiment), WalkingTask)
    with pytest.raises(ConfigError, match="failure_reward"):
        validate_experiment({"task": {"kind": "walking", "failure_reward": 0.0}})
    with pytest.raises(ConfigError, match="unknown field"):
        validate_experiment({"task": {"kind": "walking", "gait": {"n_cycle": 3}}})
