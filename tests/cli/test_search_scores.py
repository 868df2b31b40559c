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
from evopolctl.search import lookup, matches, parse, run_docs, search
from evopolctl.serve.queries import ROW_SORTS, RunsQuery, runs_page
from evopolctl.store import ListedRun, RolloutRecord, RolloutScore, RolloutStatus, RolloutStore, RunInfo, RunScores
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


class Read:
    """A ListedRun's decoder over runs read whole beforehand (its source: their RunScores)."""

    @staticmethod
    def config(source: RunScores) -> dict:
        return source.run.config

    @staticmethod
    def run(listed: ListedRun, config: dict) -> RunInfo:
        return listed.source.run

    @staticmethod
    def best(source: RunScores) -> RolloutScore | None:
        return source.best

    @staticmethod
    def first(source: RunScores) -> RolloutScore | None:
        return source.first


def one_by_one(store: RolloutStore) -> list[ListedRun]:
    """Every run with its best and first rollouts read as before: each run's rollouts, one by one."""
    def score(run_id: int, index: int | None) -> RolloutScore | None:
        if index is None:
            return None
        r = store.rollout(run_id, index)
        return RolloutScore(r.index, r.status, r.reward, r.energy, r.metrics, r.resolution)

    rows = {row.run_id: row for row in store.run_rows()}
    return [ListedRun(rows[run.run_id], run.tags, RunScores(run, score(run.run_id, run.best_rollout),
                                                            score(run.run_id, 0 if run.n_rollouts else None)), Read)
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


def whole_path(store: RolloutStore, where: str | None, sort: str | None) -> list[dict]:
    """What the listing was before the runs page read only what decides (the full path): every
    run's whole doc (config, both rollouts' scores, headline) and record built first, each run's
    best rollout read on its own, then the filter and the order."""
    runs = store.list_runs()
    docs = run_docs(store, runs)
    rows = []
    for run, doc in zip(runs, docs):
        best = {} if run.best_rollout is None else store.rollout(run.run_id, run.best_rollout).metrics
        rows.append((run, doc, {"fields": {**doc, "headline": doc["headline_value"], "best": doc["headline_value"]},
                                "metrics": best, "tags": dict(run.tags), "settings": run.config.get("experiment", {})}))
    chosen = [row for row in rows if where is None or parse(where)(row[2])]
    if sort is None:
        return [doc for _, doc, _ in chosen]
    key, *order = sort.split()
    descending = order[0] == "desc" if order else bool(chosen) and not figure_of(chosen[0][0]).lower_is_better
    keyed = [(lookup(rec, key), doc) for _, doc, rec in chosen]
    present = sorted(((v, d) for v, d in keyed if v is not None),
                     key=lambda vd: (0, vd[0]) if isinstance(vd[0], float) else (1, str(vd[0])), reverse=descending)
    return [d for _, d in present] + [d for v, d in keyed if v is None]


PAGE_SORTS = [("headline", True), ("headline", False), ("energy_per_cycle", False), ("sse", True), ("variant", False),
              ("learner.n_iter", True), ("saving", True), ("id", True), ("rollouts", True), ("status", False)]


@pytest.mark.slow
def test_every_page_of_every_filter_and_sort_is_what_building_every_runs_whole_doc_first_gave(mixed_store):
    with RolloutStore(mixed_store, create=False) as store:
        assert {r.task for r in store.list_runs()} == {"walking", "function", "obstacles", "python"}
        for where in WHERE:
            for sort, descending in PAGE_SORTS:
                if sort in ROW_SORTS:  # a column of the run's row: sorted after the filter, stably
                    expected = whole_path(store, where, None)
                    field = ROW_SORTS[sort]
                    expected.sort(key=lambda d: (0, 0) if d[field] is None else (1, d[field]), reverse=descending)
                else:
                    expected = whole_path(store, where, f"{sort} {'desc' if descending else 'asc'}")
                for page, per_page in ((1, 50), (1, 3), (2, 3), (3, 4)):
                    query = RunsQuery(where=where, sort=sort, descending=descending, page=page, per_page=per_page)
                    rows, total = runs_page(store, query)
                    first = (page - 1) * per_page
                    assert total == len(expected), query
                    assert [{k: r[k] for k in d} for r, d in zip(rows, expected[first:first + per_page])] == \
                        expected[first:first + per_page] and len(rows) == len(expected[first:first + per_page]), query
        # and the listing's own orders: headline alone (best first), and no order (oldest first)
        for where in WHERE:
            for sort in (None, "headline"):
                assert search(store, store.runs_with_scores(), where, sort) == whole_path(store, where, sort), (where, sort)


@pytest.mark.slow
def test_each_key_a_record_reads_is_what_the_runs_whole_doc_rollout_and_config_say(mixed_store):
    with RolloutStore(mixed_store, create=False) as store:
        runs = store.list_runs()
        whole = {run.run_id: doc for run, doc in zip(runs, run_docs(store, runs))}
        records = matches(store, store.runs_with_scores())
        keys = [*whole[runs[0].run_id], "headline", "best", "sse", "energy_per_cycle", "distance", "metrics.sse",
                "learner.n_iter", "params.learner.n_iter", "task.kind", "sim.spring_stiffness", "tags.lab", "nothing"]
        for rec in records:
            run = store.get_run(rec.listed.row.run_id)
            doc = whole[run.run_id]
            best = {} if run.best_rollout is None else store.rollout(run.run_id, run.best_rollout).metrics
            expected = {"fields": {**doc, "headline": doc["headline_value"], "best": doc["headline_value"]},
                        "metrics": best, "tags": dict(run.tags), "settings": run.config.get("experiment", {})}
            for key in keys:
                assert lookup(rec, key) == lookup(expected, key), (run.name, key)
            assert rec.doc == doc and rec.listed.run == run


@pytest.mark.slow
def test_a_headline_sort_decodes_the_configs_of_python_tasks_alone_and_no_initial_rollout(mixed_store):
    with RolloutStore(mixed_store, create=False) as store:
        listed = store.runs_with_scores()
        found = matches(store, listed, sort="headline desc")
        # the first run's doc names the fields a key may be; beyond it, a python task's config
        # holds its headline, and built-in kinds' figures need no config
        first = listed[0].row.run_id
        python = {r.row.run_id for r in listed if r.row.task == "python"}
        assert python and {r.row.run_id for r in listed if "config" in vars(r)} == {first} | python
        assert {r.row.run_id for r in listed if "first" in vars(r)} == {first}
        assert not [m for m in found[1:] if "doc" in vars(m)]  # no doc is built until asked for
        # a filter on a setting reads every config, and still no initial rollout
        listed = store.runs_with_scores()
        matches(store, listed, "learner.n_iter >= 3")
        assert all("config" in vars(r) for r in listed)
        assert {r.row.run_id for r in listed if "first" in vars(r)} == {first}
