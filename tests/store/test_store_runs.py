"""Runs: creation, naming, lookup, status, deletion; and the run row's counters."""

from __future__ import annotations

from datetime import timezone

import numpy as np
import pytest

from evopolctl.errors import BadInput, RunNotFound
from evopolctl.store import DuplicateRunName, Reparametrization, RolloutStatus, RunStatus

from .conftest import table_counts


def test_create_run_names_it_after_task_and_id(store, run):
    assert run.name == f"function-{run.run_id}"
    assert run.status is RunStatus.PENDING
    assert (run.n_rollouts, run.best_reward, run.best_rollout, run.resolution) == (0, None, None, None)
    assert run.config == {"n_iter": 10} and run.seed == 7 and run.config_hash == "abc"
    assert run.created_at.tzinfo is timezone.utc and run.code_version and run.host


def test_get_run_by_id_digit_string_and_name(store, run):
    named = store.create_run(name="evolving", task="function", config={}, config_hash="h", seed=1)
    assert store.get_run(run.run_id) == run
    assert store.get_run(str(run.run_id)) == run
    assert store.get_run("evolving") == named
    assert [r.run_id for r in store.list_runs()] == [run.run_id, named.run_id]


def test_duplicate_name_is_bad_input_and_writes_nothing(store):
    store.create_run(name="a", task="function", config={}, config_hash="h", seed=1)
    with pytest.raises(DuplicateRunName, match="'a' exists") as info:
        store.create_run(name="a", task="obstacles", config={}, config_hash="h", seed=2)
    assert isinstance(info.value, BadInput)
    assert len(store.list_runs()) == 1


@pytest.mark.parametrize("name", ["", "42"])
def test_empty_or_numeric_name_refused(store, name):
    with pytest.raises(BadInput):
        store.create_run(name=name, task="function", config={}, config_hash="h", seed=1)


def test_missing_run_is_run_not_found_naming_it(store, run, make_record):
    for call in (
        lambda: store.get_run(999),
        lambda: store.get_run("999"),
        lambda: store.set_status(999, RunStatus.FINISHED),
        lambda: store.delete_run(999),
        lambda: store.latest_state(999),
        lambda: store.rollouts(999),
        lambda: store.reparametrizations(999),
        lambda: store.record(999, make_record(0), {}),
    ):
        with pytest.raises(RunNotFound, match="999"):
            call()
    with pytest.raises(RunNotFound, match="'nope'"):
        store.get_run("nope")


def test_set_status(store, run):
    store.set_status(run.run_id, RunStatus.INTERRUPTED)
    store.set_status(run.run_id, "finished")
    info = store.get_run(run.run_id)
    assert info.status is RunStatus.FINISHED and info.updated_at >= run.updated_at
    with pytest.raises(BadInput, match="run status"):
        store.set_status(run.run_id, "paused")


def test_run_row_follows_its_rollouts(store, run, make_record):
    rewards = [0.3, 0.8, 0.9, 0.5]
    statuses = [RolloutStatus.OK, RolloutStatus.OK, RolloutStatus.ABORTED, RolloutStatus.OK]
    for i, (reward, status) in enumerate(zip(rewards, statuses)):
        store.record(run.run_id, make_record(i, reward=reward, status=status,
                                             resolution=4 + i, knots=np.full(4 + i, 0.5)), {})
    info = store.get_run(run.run_id)
    # The aborted rollout's 0.9 does not compete for best.
    assert (info.n_rollouts, info.best_reward, info.best_rollout, info.resolution) == (4, 0.8, 1, 7)


def test_delete_run_removes_every_row_of_it(store, store_url, run, make_record):
    other = store.create_run(name="kept", task="function", config={}, config_hash="h", seed=1)
    for r in (run, other):
        for i in range(2):
            store.record(r.run_id, make_record(i, traces={"x": np.arange(5)}), {"i": i},
                         [Reparametrization(i, 5, np.ones(5), 0.0, i)])
    store.delete_run(run.run_id)
    with pytest.raises(RunNotFound):
        store.get_run(run.run_id)
    counts = table_counts(store_url, ("runs", "rollouts", "traces", "learner_states", "reparametrizations"))
    assert counts == {"runs": 1, "rollouts": 2, "traces": 2, "learner_states": 2, "reparametrizations": 2}


def test_a_runs_group_comes_from_its_config_and_tags_are_set_replaced_and_removed(store):
    grouped = store.create_run(name="g-1", task="function", config={"group": "g"}, config_hash="h", seed=1)
    alone = store.create_run(name="solo", task="walking", config={}, config_hash="h", seed=2)
    assert (grouped.group, alone.group, grouped.tags) == ("g", None, {})
    tagged = store.tag_run(alone.run_id, {"robot": "coman", "note": "x"})
    assert tagged.tags == {"note": "x", "robot": "coman"}
    assert store.tag_run(alone.run_id, {"robot": "sim"}).tags == {"note": "x", "robot": "sim"}
    assert store.untag_run(alone.run_id, ["note", "absent"]).tags == {"robot": "sim"}
    assert store.get_run("solo").tags == {"robot": "sim"} and store.get_run("g-1").tags == {}
    for bad in ({"": "v"}, {"a=b": "v"}, {"k": "v" * 501}):
        with pytest.raises(BadInput):
            store.tag_run(alone.run_id, bad)


def test_list_runs_filters_combine(store):
    from datetime import datetime, timedelta

    a = store.create_run(name="walk-a", task="walking", config={"group": "g"}, config_hash="h", seed=1)
    b = store.create_run(name="walk-b", task="walking", config={}, config_hash="h", seed=2)
    c = store.create_run(name="fun-c", task="function", config={"group": "g"}, config_hash="h", seed=3)
    store.set_status(b.run_id, RunStatus.FINISHED)
    store.tag_run(a.run_id, {"k": "1", "j": "2"})
    store.tag_run(c.run_id, {"k": "1"})
    ids = lambda **f: [r.run_id for r in store.list_runs(**f)]  # noqa: E731
    assert ids() == [a.run_id, b.run_id, c.run_id]
    assert ids(status=["pending"]) == [a.run_id, c.run_id]
    assert ids(task="walking", group="g") == [a.run_id]
    assert ids(tags={"k": "1"}) == [a.run_id, c.run_id] and ids(tags={"k": "1", "j": "2"}) == [a.run_id]
    assert ids(name="walk-*") == [a.run_id, b.run_id] and ids(name="WALK-*") == []
    now = datetime.now(timezone.utc)
    assert ids(since=now - timedelta(hours=1)) == ids() and ids(since=now + timedelta(hours=1)) == []


def test_rename_keeps_the_id_and_refuses_a_taken_name(store, run, make_record):
    store.record(run.run_id, make_record(index=0), {"s": 1})
    other = store.create_run(name="taken", task="function", config={}, config_hash="h", seed=1)
    renamed = store.rename_run(run.run_id, "new-name")
    assert (renamed.run_id, renamed.name, renamed.n_rollouts) == (run.run_id, "new-name", 1)
    assert store.get_run("new-name").run_id == run.run_id
    with pytest.raises(DuplicateRunName):
        store.rename_run(run.run_id, "taken")
    assert store.get_run(other.run_id).name == "taken" and store.get_run(run.run_id).name == "new-name"


def test_deleting_a_run_deletes_its_tags(store, run, store_url):
    store.tag_run(run.run_id, {"a": "1"})
    store.delete_run(run.run_id)
    assert table_counts(store_url, ("runs", "run_tags")) == {"runs": 0, "run_tags": 0}


def test_the_id_of_a_deleted_run_is_never_given_again(store):
    """Deleting the newest run and creating one gives a new id (SQLite AUTOINCREMENT, a
    PostgreSQL sequence): an old hint, export or script never names another run."""
    first, second = (store.create_run(name=None, task="function", config={}, config_hash="h", seed=s) for s in (1, 2))
    store.delete_run(second.run_id)
    third = store.create_run(name=None, task="function", config={}, config_hash="h", seed=3)
    assert third.run_id > second.run_id > first.run_id and third.name != second.name
