"""Rollouts: exact round trips, listings, best-N, traces by name, re-parametrizations."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evopolctl.errors import BadInput, StoreInputError
from evopolctl.store import (
    Reparametrization,
    RolloutNotFound,
    RolloutRecord,
    RolloutStatus,
    RolloutStore,
)

TRICKY = [0.1, 1 / 3, -0.0, 5e-324, sys.float_info.max, sys.float_info.min, 1 - 2**-53, 2.0**60]


def test_floats_round_trip_exactly(store, run, make_record):
    knots = np.array([TRICKY[:4], TRICKY[4:]])
    state = {"mean": np.array(TRICKY), "var": np.float32(0.01), "n": np.int64(3),
             "rng": np.random.default_rng(5).bit_generator.state, "best": -math.inf}
    store.record(run.run_id, make_record(0, knots=knots, resolution=4, reward=TRICKY[1],
                                         energy=TRICKY[0], metrics={"e": TRICKY}), state)
    got = store.rollout(run.run_id, 0)
    assert got.knots.tobytes() == knots.tobytes()  # bit for bit, -0.0 included
    assert (got.reward, got.energy, got.metrics) == (TRICKY[1], TRICKY[0], {"e": TRICKY})
    saved = store.latest_state(run.run_id)
    assert [x.hex() for x in saved["mean"]] == [x.hex() for x in TRICKY]
    assert saved["var"] == float(np.float32(0.01)) and saved["n"] == 3 and saved["best"] == -math.inf
    # The generator resumes exactly where it was.
    resumed = np.random.default_rng()
    resumed.bit_generator.state = saved["rng"]
    assert resumed.random() == np.random.default_rng(5).random()


@pytest.fixture(scope="module")
def shared_store(tmp_path_factory):
    with RolloutStore(str(tmp_path_factory.mktemp("floats") / "f.db")) as store:
        yield store


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(allow_nan=False), min_size=1, max_size=30))
def test_any_float_round_trips(shared_store, values):
    run = shared_store.create_run(name=None, task="t", config={"v": values}, config_hash="h", seed=0)
    knots = np.array([v for v in values if math.isfinite(v)] or [0.0])
    record = RolloutRecord(0, 0, len(knots), knots, 1.0, metrics={"v": values})
    shared_store.record(run.run_id, record, {"v": values})
    assert shared_store.latest_state(run.run_id) == {"v": values}
    got = shared_store.rollout(run.run_id, 0)
    assert got.knots.tobytes() == knots.tobytes() and got.metrics == {"v": values}
    assert shared_store.get_run(run.run_id).config == {"v": values}


def test_rollout_fields_round_trip(store, run, make_record):
    record = make_record(0, status=RolloutStatus.ABORTED, reason="fell at 1.2 s", energy=None,
                         executor="mujoco", duration_s=1.25, noiseless=True, reward=float("nan"),
                         traces={"zmp": np.zeros((3, 2)), "current": np.ones(4)})
    store.record(run.run_id, record, {})
    got = store.rollout(run.run_id, 0)
    assert (got.status, got.reason, got.executor, got.duration_s, got.noiseless) == (
        RolloutStatus.ABORTED, "fell at 1.2 s", "mujoco", 1.25, True)
    assert math.isnan(got.reward) and got.energy is None
    assert got.trace_names == ("zmp", "current") and got.run_id == run.run_id
    with pytest.raises(ValueError):
        got.knots[0] = 1.0  # read-only


def test_ok_rollout_needs_a_finite_reward(store, run, make_record):
    with pytest.raises(StoreInputError, match="finite reward"):
        store.record(run.run_id, make_record(0, reward=float("inf")), {})


def test_best_n_ordering(store, run, make_record):
    rewards = [0.5, 0.9, 0.1, 0.9, 0.7, 0.95]
    for i, reward in enumerate(rewards):
        status = RolloutStatus.FAILED if i == 5 else RolloutStatus.OK
        store.record(run.run_id, make_record(i, reward=reward, status=status), {})
    best = store.rollouts(run.run_id, best=3)
    # Best first; ties by index; the failed rollout's 0.95 does not count.
    assert [(r.index, r.reward) for r in best] == [(1, 0.9), (3, 0.9), (4, 0.7)]
    assert [r.index for r in store.rollouts(run.run_id)] == [0, 1, 2, 3, 4, 5]
    assert [r.index for r in store.rollouts(run.run_id, start=4)] == [4, 5]
    assert [r.index for r in store.rollouts(run.run_id, best=2, start=2)] == [3, 4]
    assert store.rollouts(run.run_id, best=0) == []


def test_trace_names_listed_per_rollout(store, run, make_record):
    store.record(run.run_id, make_record(0, traces={"b": np.ones(2), "a": np.ones(3)}), {})
    store.record(run.run_id, make_record(1), {})
    assert [r.trace_names for r in store.rollouts(run.run_id)] == [("b", "a"), ()]


def test_missing_rollout_is_bad_input_naming_run_and_index(store, run, make_record):
    store.record(run.run_id, make_record(0), {})
    for call in (lambda: store.rollout(run.run_id, 5), lambda: store.traces(run.run_id, 5)):
        with pytest.raises(RolloutNotFound, match=f"run {run.run_id} has no rollout 5") as info:
            call()
        assert isinstance(info.value, BadInput)


def test_traces_by_name(store, run, make_record):
    traces = {"current": np.arange(6.0).reshape(2, 3), "ok": np.array([True, False]),
              "steps": np.arange(10, dtype=np.int32)}
    store.record(run.run_id, make_record(0, traces=traces), {})
    got = store.traces(run.run_id, 0)
    assert list(got) == list(traces)
    for name, value in traces.items():
        assert got[name].dtype == value.dtype and np.array_equal(got[name], value)
    assert list(store.traces(run.run_id, 0, ["steps", "ok"])) == ["steps", "ok"]
    with pytest.raises(StoreInputError, match="no trace 'voltage' .*current, ok, steps"):
        store.traces(run.run_id, 0, ["current", "voltage"])


@pytest.mark.parametrize("value", [np.array(["a", "b"]), np.array([{}, 1], dtype=object)])
def test_non_numeric_trace_refused(store, run, make_record, value):
    with pytest.raises(StoreInputError, match="trace 'bad'"):
        store.record(run.run_id, make_record(0, traces={"bad": value}), {})


def test_knots_must_match_resolution(store, run, make_record):
    with pytest.raises(StoreInputError, match="resolution 5 but 4 knots"):
        store.record(run.run_id, make_record(0, resolution=5), {})


def test_reparametrizations_round_trip(store, run, make_record):
    store.record(run.run_id, make_record(0), {})
    grown = [Reparametrization(0, 5, np.linspace(0, 1, 5), 1e-3, 1),
             Reparametrization(1, 5, np.full((2, 5), 0.25), 0.0, 1)]
    store.record(run.run_id, make_record(1), {}, grown)  # rollout 1 refits itself too
    got = store.reparametrizations(run.run_id)
    assert [(p.rollout_index, p.resolution, p.error, p.iteration) for p in got] == [
        (0, 5, 1e-3, 1), (1, 5, 0.0, 1)]
    assert np.array_equal(got[1].knots, grown[1].knots)
