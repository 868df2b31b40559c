"""The store's reads for a page of a large store (evopolctl serve, runs list): run_rows (the listing
columns without config documents), runs_by_id (the page's runs), runs_with_scores (every run with
its best and first rollouts' scores, in one statement) and scores_at, on SQLite and PostgreSQL."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from sqlalchemy import event

from evopolctl.errors import RunNotFound
from evopolctl.store import RolloutScore, RolloutStatus, RunStatus


def test_run_rows_hold_what_list_runs_says_and_filter_alike(store, make_record):
    a = store.create_run(name="walk-a", task="walking", config={"group": "g"}, config_hash="h", seed=1)
    b = store.create_run(name="walk-b", task="walking", config={}, config_hash="h", seed=2)
    c = store.create_run(name="fun-c", task="function", config={"group": "g"}, config_hash="h", seed=3)
    store.record(b.run_id, make_record(0, reward=0.5), {"s": 0})
    store.record(b.run_id, make_record(1, reward=0.9), {"s": 1})
    store.set_status(b.run_id, RunStatus.FINISHED)
    store.tag_run(c.run_id, {"k": "1"})
    for filters in ({}, {"status": ["pending"]}, {"task": "walking"}, {"group": "g"}, {"tags": {"k": "1"}},
                    {"task": "walking", "status": ["finished"]}):
        rows, runs = store.run_rows(**filters), store.list_runs(**filters)
        assert [r.run_id for r in rows] == [r.run_id for r in runs], filters
    row = {r.run_id: r for r in store.run_rows()}[b.run_id]
    info = store.get_run(b.run_id)
    assert (row.name, row.task, row.status, row.group, row.n_rollouts, row.best_reward, row.best_rollout,
            row.created_at, row.updated_at, row.live) == \
        (info.name, info.task, RunStatus.FINISHED, None, 2, 0.9, 1, info.created_at, info.updated_at, False)
    assert {r.run_id: r.group for r in store.run_rows()} == {a.run_id: "g", b.run_id: None, c.run_id: "g"}


def test_run_rows_read_a_held_run_as_live_and_a_dead_holders_as_interrupted(store, run):
    lease = store.acquire_lease(run.run_id)
    [row] = store.run_rows()
    assert (row.status, row.live) == (RunStatus.RUNNING, True)
    assert store.run_rows(status=["running"]) == [row]
    store.release_lease(lease, RunStatus.INTERRUPTED)
    assert dataclasses.replace(row, status=RunStatus.INTERRUPTED, live=False, updated_at=store.get_run(run.run_id).updated_at) \
        == store.run_rows()[0]


def test_runs_by_id_keeps_the_order_given_and_leaves_out_unknown_ids(store):
    ids = [store.create_run(name=None, task="function", config={"i": i}, config_hash="h", seed=i).run_id
           for i in range(300)]  # more than one statement's worth of parameters
    store.tag_run(ids[5], {"k": "v"})
    wanted = [ids[5], ids[299], 10**9, ids[0], *ids[100:290]]
    found = store.runs_by_id(wanted)
    assert [r.run_id for r in found] == [i for i in wanted if i != 10**9]
    assert found[0] == store.get_run(ids[5]) and found[0].tags == {"k": "v"} and found[0].config == {"i": 5}
    assert store.runs_by_id([]) == []


def test_scores_at_finds_each_place_asked_for_and_leaves_out_the_others(store, make_record):
    runs = [store.create_run(name=None, task="function", config={}, config_hash="h", seed=i).run_id for i in range(140)]
    for run_id in runs:
        for index in range(2):
            store.record(run_id, make_record(index, reward=0.1 * index + 1e-3 * run_id, energy=2.0 + index,
                                             metrics={"sse": run_id + index}), {"s": index})
    wanted = [(run_id, index) for run_id in runs for index in (0, 1, 5)] + [(10**9, 0)]  # more than one statement's
    found = store.scores_at(wanted)
    assert sorted(found) == sorted((run_id, index) for run_id in runs for index in (0, 1))
    one = store.rollout(runs[7], 1)
    assert found[(runs[7], 1)] == RolloutScore(1, RolloutStatus.OK, one.reward, 3.0, {"sse": runs[7] + 1}, resolution=4)
    assert one.reward == 0.1 + 1e-3 * runs[7]
    assert store.scores_at([]) == {}


def test_runs_with_scores_are_list_runs_runs_with_their_best_and_first_rollouts(store, make_record):
    empty = store.create_run(name="empty", task="function", config={"group": "g"}, config_hash="h", seed=1)
    learned = store.create_run(name="learned", task="walking", config={"group": "g"}, config_hash="h", seed=2)
    faulty = store.create_run(name="faulty", task="function", config={}, config_hash="h", seed=3)
    for index, reward in enumerate((0.2, 0.7, 0.5)):
        store.record(learned.run_id, make_record(index, reward=reward, energy=10.0 - index, metrics={"m": index}), {})
    store.record(faulty.run_id, make_record(0, reward=float("nan"), status="aborted", reason="fall"), {})
    store.record(faulty.run_id, make_record(1, reward=0.4), {})
    store.set_status(learned.run_id, RunStatus.FINISHED)
    store.tag_run(faulty.run_id, {"k": "v"})
    for filters in ({}, {"status": ["finished"]}, {"task": "function"}, {"group": "g"}, {"tags": {"k": "v"}},
                    {"name": "*ed"}, {"since": empty.created_at}, {"group_prefix": "g", "status": ["pending"]}):
        assert [o.run for o in store.runs_with_scores(**filters)] == store.list_runs(**filters), filters
    by_id = {o.run.run_id: o for o in store.runs_with_scores()}
    assert (by_id[empty.run_id].best, by_id[empty.run_id].first) == (None, None)
    assert by_id[learned.run_id].best == RolloutScore(1, RolloutStatus.OK, 0.7, 9.0, {"m": 1}, resolution=4)
    assert by_id[learned.run_id].first == RolloutScore(0, RolloutStatus.OK, 0.2, 10.0, {"m": 0}, resolution=4)
    first = by_id[faulty.run_id].first  # an aborted rollout's reward reads back as NaN, as a Rollout's
    assert (first.index, first.status, math.isnan(first.reward)) == (0, RolloutStatus.ABORTED, True)
    assert by_id[faulty.run_id].best.index == 1 and by_id[faulty.run_id].run.tags == {"k": "v"}


def test_runs_with_scores_reads_a_store_in_two_statements_however_many_runs_it_has(store, make_record):
    selects: list[str] = []

    def seen(_connection, _cursor, statement, *_):
        if statement.lstrip().upper().startswith("SELECT"):
            selects.append(statement)

    event.listen(store._engine, "before_cursor_execute", seen)
    counts = []
    for n_runs in (1, 120):
        while len(store.list_runs()) < n_runs:
            run_id = store.create_run(name=None, task="function", config={}, config_hash="h", seed=1).run_id
            store.record(run_id, make_record(0), {})
            store.record(run_id, make_record(1, reward=2.0), {})
        selects.clear()
        found = store.runs_with_scores()
        assert len(found) == n_runs and all(o.best.index == 1 and o.first.index == 0 for o in found)
        counts.append(len(selects))
    assert counts == [2, 2]  # the runs with their rollouts' scores, and their tags


def test_scores_are_a_runs_rollouts_from_an_index_on_without_knots_or_traces(store, run, make_record):
    for index in range(5):
        store.record(run.run_id, make_record(index, resolution=3 + index, knots=np.zeros(3 + index), energy=float(index),
                                             status="aborted" if index == 2 else "ok", metrics={"i": index},
                                             traces={"t": np.arange(3.0)}), {})
    for start in (0, 2, 5):
        want = [RolloutScore(r.index, r.status, r.reward, r.energy, r.metrics, r.resolution)
                for r in store.rollouts(run.run_id, start=start)]
        assert store.scores(run.run_id, start=start) == want and len(want) == 5 - start
    assert [o.resolution for o in store.scores(run.run_id)] == [3, 4, 5, 6, 7]
    with pytest.raises(RunNotFound):
        store.scores(10**9)
