"""`runs list`, `search_runs` and the dashboard's runs page read every run's headline and best
metrics in one statement (RolloutStore.runs_with_scores) and list what reading each run's
rollouts one by one gave: the same headline values, the same filter matches, the same order, on
a store of every task kind that needs no extra package (walking, function, obstacles, a python
task with its own headline), a run whose initial rollout aborted, and a run with no rollouts."""

from __future__ import annotations

import json
import sqlite3

import numpy as np
import pytest

from evopolctl.api import search_runs
from evopolctl.headline import figure_of
from evopolctl.search import search
from evopolctl.serve.queries import RunsQuery, runs_page
from evopolctl.store import RolloutScore, RolloutRecord, RolloutStatus, RolloutStore, RunScores
from tests.cli.conftest import RUNS, cli
from tests.cli.test_everyday import EXAMPLES

pytest.importorskip("starlette", reason="the runs page is evopolctl serve's, the extra evopolctl[serve]")

WHERE = [None, "headline < 20", "energy_per_cycle > 0", "sse >= 0 or distance >= 0", "saving > 0",
         "task = walking and variant = evolving", "headline_initial > 0 and best_reward > 0", "learner.n_iter >= 3",
         "status = pending or tags.lab = b"]
SORT = [None, "headline", "headline asc", "headline desc", "energy_per_cycle", "sse desc", "variant", "saving desc",
        "best_reward", "learner.n_iter desc", "task"]


@pytest.fixture(scope="module")
def mixed_store(walking_store, tmp_path_factory) -> str:
    """The walking store (a run and a comparison of every variant), and two function runs, an
    obstacles run, a python task's run with its own headline, a run whose rollout 0 aborted and
    one with no rollouts yet."""
    folder = tmp_path_factory.mktemp("mixed-store")
    db = str(folder / "store.db")
    source, copy = sqlite3.connect(walking_store / "runs" / "evopol.db"), sqlite3.connect(db)
    source.backup(copy)  # the session's walking store is shared: runs are added to a copy
    source.close()
    copy.close()
    for name, text in (("function", (RUNS / "function.toml").read_text().replace("n_iter = 100", "n_iter = 5")),
                       ("obstacles", (RUNS / "obstacles.toml").read_text().replace("n_iter = 100", "n_iter = 5"))):
        (folder / f"{name}.toml").write_text(text)
    cli("learn", str(folder / "function.toml"), "--db", db)
    cli("learn", str(folder / "function.toml"), "--db", db, "--seed", "3")
    cli("learn", str(folder / "obstacles.toml"), "--db", db)
    reach = folder / "reach.toml"
    reach.write_text((EXAMPLES / "reach-task" / "reach.toml").read_text()
                     .replace('entry = "reach"', 'entry = "evopolctl_reach:make_task"').replace("n_iter = 30", "n_iter = 3")
                     + '\n[task.headline]\nmetric = "distance"\nunit = "m"\n')
    cli("learn", str(reach), "--db", db, env={"PYTHONPATH": str(EXAMPLES / "reach-task")})
    with RolloutStore(db, create=False) as store:
        config = store.get_run(store.list_runs(task="function")[0].run_id).config
        faulty = store.create_run(name="faulty", task="function", config=config, config_hash="h", seed=1)
        for index, (reward, status, sse) in enumerate(((float("nan"), "aborted", 1.0), (0.3, "ok", 0.7), (0.6, "ok", 0.4))):
            store.record(faulty.run_id, RolloutRecord(index=index, iteration=index, resolution=4, knots=np.full(4, 0.5),
                                                      reward=reward, status=status, metrics={"sse": sse}), {})
        store.create_run(name="pending", task="function", config=config, config_hash="h", seed=2)
        store.tag_run(faulty.run_id, {"lab": "b"})
    return db


def one_by_one(store: RolloutStore) -> list[RunScores]:
    """Every run with its best and first rollouts read as before: each run's rollouts, one by one."""
    def score(run_id: int, index: int | None) -> RolloutScore | None:
        if index is None:
            return None
        r = store.rollout(run_id, index)
        return RolloutScore(r.index, r.status, r.reward, r.energy, r.metrics, r.resolution)

    return [RunScores(run, score(run.run_id, run.best_rollout), score(run.run_id, 0 if run.n_rollouts else None))
            for run in store.list_runs()]


@pytest.mark.slow
def test_every_filter_and_sort_lists_what_reading_each_runs_rollouts_gave(mixed_store):
    with RolloutStore(mixed_store, create=False) as store:
        runs = store.list_runs()
        assert {r.task for r in runs} == {"walking", "function", "obstacles", "python"}
        before = one_by_one(store)
        for where in WHERE:
            for sort in SORT:
                assert search_runs(where, db=mixed_store, sort=sort) == search(store, before, where, sort), (where, sort)
        # a filter that narrows: the walking runs alone have an energy per cycle
        assert [d["run_id"] for d in search_runs("energy_per_cycle > 0", db=mixed_store)] == \
            [r.run_id for r in runs if r.task == "walking" and r.best_rollout is not None]


@pytest.mark.slow
def test_each_runs_headline_is_its_best_rollouts_figure_and_its_first_told_ones(mixed_store):
    docs = {d["run_id"]: d for d in search_runs(db=mixed_store)}
    with RolloutStore(mixed_store, create=False) as store:
        for run in store.list_runs():
            doc, figure = docs[run.run_id], figure_of(run)
            if run.best_rollout is None:
                assert (doc["headline_value"], doc["headline_initial"]) == (None, None)
                continue
            told = [r for r in store.rollouts(run.run_id) if r.status is not RolloutStatus.ABORTED]
            assert doc["headline_value"] == figure.value(store.rollout(run.run_id, run.best_rollout)), run.name
            assert doc["headline_initial"] == figure.value(told[0]), run.name
        assert {docs[r.run_id]["headline"] for r in store.list_runs()} == \
            {"energy", "squared error", "distance to the goal", "distance"}
        faulty = store.get_run("faulty")
    # the faulty run's initial is rollout 1's: rollout 0 aborted
    assert docs[faulty.run_id]["headline_initial"] == pytest.approx(0.7)


@pytest.mark.slow
def test_runs_list_and_the_runs_page_sort_and_filter_as_search_runs(mixed_store):
    listed = json.loads(cli("runs", "list", "--db", mixed_store, "--json", "--where", "headline_initial > 0",
                            "--sort", "headline desc").stdout)
    assert [d["run_id"] for d in listed] == \
        [d["run_id"] for d in search_runs("headline_initial > 0", db=mixed_store, sort="headline desc")]
    with RolloutStore(mixed_store, create=False) as store:
        for query, where, sort in ((RunsQuery(sort="headline", per_page=4, page=2), None, "headline desc"),
                                   (RunsQuery(sort="headline", descending=False, per_page=50), None, "headline asc"),
                                   (RunsQuery(sort="variant", per_page=3), None, "variant desc"),
                                   (RunsQuery(where="energy_per_cycle > 0", sort="rollouts"), "energy_per_cycle > 0", None)):
            rows, total = runs_page(store, query)
            expected = search(store, one_by_one(store), where, sort)
            if query.sort == "rollouts":
                expected.sort(key=lambda d: d["n_rollouts"], reverse=True)
            first = (query.page - 1) * query.per_page
            assert total == len(expected) and [r["run_id"] for r in rows] == \
                [d["run_id"] for d in expected[first:first + query.per_page]], query
            assert [r["headline_value"] for r in rows] == [d["headline_value"] for d in expected[first:first + query.per_page]]
