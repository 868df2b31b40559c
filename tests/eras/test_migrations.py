"""The migrations of stored run documents (evopolctl.runs), on runs in a real SQLite store."""

from __future__ import annotations

import json

import sqlalchemy as sa

from evopolctl.config import load_experiment
from evopolctl.loop import start_run
from evopolctl.runs import DOC_VERSION, MIGRATIONS, experiment_of, migrate
from evopolctl.store import RolloutStore

from tests.cli.conftest import RUNS


def _stored(db: str, run_id: int, edit) -> None:
    engine = sa.create_engine(f"sqlite:///{db}")
    with engine.begin() as c:
        config = json.loads(c.execute(sa.text("SELECT config FROM runs WHERE id = :i"), {"i": run_id}).scalar_one())
        c.execute(sa.text("UPDATE runs SET config = :c WHERE id = :i"), {"c": json.dumps(edit(config)), "i": run_id})
    engine.dispose()


def test_a_new_run_records_the_document_version_and_reads_back_unchanged(tmp_path):
    db = str(tmp_path / "s.db")
    experiment = load_experiment(RUNS / "walking-short.toml")
    with RolloutStore(db) as store:
        run = start_run(store, experiment, source=None)
        assert run.config["doc_version"] == DOC_VERSION == MIGRATIONS[-1].to
        assert migrate(run.config) == run.config
        assert experiment_of(store.get_run(run.run_id)) == experiment


def test_an_unversioned_walking_document_with_confirm_and_model_1_is_migrated_in_order(tmp_path):
    db = str(tmp_path / "s.db")
    with RolloutStore(db) as store:
        run_id = start_run(store, load_experiment(RUNS / "walking-short.toml"), source=None).run_id

    def old(config):  # as aefbf43 stored it: no versions, confirm and waist_above_com in the task
        del config["doc_version"], config["model"]
        config["experiment"]["task"]["confirm"] = True
        config["experiment"]["task"]["gait"]["waist_above_com"] = 0.14
        return config

    _stored(db, run_id, old)
    with RolloutStore(db, create=False) as store:
        run = store.get_run(run_id)
        doc = migrate(run.config)
        assert (doc["model"], doc["doc_version"]) == (1, DOC_VERSION)
        assert "confirm" not in doc["experiment"]["task"] and "waist_above_com" not in doc["experiment"]["task"]["gait"]
        assert run.config["experiment"]["task"]["confirm"] is True  # the stored document is not changed
        assert migrate(doc) == doc
        assert experiment_of(run).task.gait.n_cycles == 1


def test_a_stored_experiment_no_migration_makes_valid_is_one_line_naming_run_and_field(tmp_path, run_cli):
    db = str(tmp_path / "s.db")
    with RolloutStore(db) as store:
        run_id = start_run(store, load_experiment(RUNS / "function.toml"), source=None).run_id
    _stored(db, run_id, lambda c: {**c, "experiment": {**c["experiment"], "task": {**c["experiment"]["task"],
                                                                                  "k": -1.0}}})
    for args in (["report", "1", "--out", str(tmp_path / "r")], ["resume", "1"]):
        code, _, err = run_cli(*args, "--db", db)
        assert code == 2, err
        assert len(err.strip().splitlines()) == 1
        assert "run 1 (" in err and "task.function.k" in err and "cannot read" in err
