"""The commands as a user runs them: JSON documents, tables, files, exit codes."""

import csv
import json

import pytest

from evopolctl.store.store import RolloutStore


def learn_json(run_cli, file, db, *extra):
    code, out, err = run_cli("learn", str(file), "--db", db, "--json", *extra)
    assert code == 0, err
    return json.loads(out)


def test_learn_prints_the_finished_run_as_json(run_cli, small_function, db):
    doc = learn_json(run_cli, small_function, db, "--seed", "4", "--name", "mine")
    assert doc["status"] == "finished" and doc["n_rollouts"] == 21 and doc["seed"] == 4 and doc["name"] == "mine"
    for key in ("run_id", "task", "best_reward", "best_rollout", "resolution"):
        assert key in doc


def test_runs_list_and_show_json(run_cli, small_function, db):
    a = learn_json(run_cli, small_function, db)
    code, out, _ = run_cli("runs", "list", "--db", db, "--json")
    runs = json.loads(out)
    assert code == 0 and [r["run_id"] for r in runs] == [a["run_id"]]
    assert {"run_id", "name", "task", "status", "n_rollouts"} <= set(runs[0])
    code, out, _ = run_cli("runs", "show", a["name"], "--db", db, "--json")
    shown = json.loads(out)
    assert shown["best_reward"] == a["best_reward"] and shown["resolution"] == a["resolution"]


def test_rollouts_list_best_and_show(run_cli, small_function, db):
    run = learn_json(run_cli, small_function, db)
    code, out, _ = run_cli("rollouts", "list", str(run["run_id"]), "--db", db, "--json")
    rollouts = json.loads(out)
    assert [r["index"] for r in rollouts] == list(range(21))
    assert {"index", "iteration", "resolution", "reward", "status", "knots"} <= set(rollouts[0])
    assert len(rollouts[0]["knots"]) == rollouts[0]["resolution"]
    code, out, _ = run_cli("rollouts", "list", str(run["run_id"]), "--best", "3", "--db", db, "--json")
    best = json.loads(out)
    assert [r["reward"] for r in best] == sorted((r["reward"] for r in rollouts), reverse=True)[:3]
    code, out, _ = run_cli("rollouts", "show", str(run["run_id"]), "5", "--db", db, "--json")
    assert json.loads(out)["knots"] == rollouts[5]["knots"]


def test_tables_without_json(run_cli, small_function, db):
    run = learn_json(run_cli, small_function, db)
    for args in (("runs", "list"), ("runs", "show", "1"), ("rollouts", "list", "1", "--best", "2")):
        code, out, _ = run_cli(*args, "--db", db)
        assert code == 0 and str(run["run_id"]) in out


def test_export_csv_and_parquet(run_cli, small_function, db, tmp_path):
    run = learn_json(run_cli, small_function, db)
    code, _, _ = run_cli("export", str(run["run_id"]), "--format", "csv", "--out", str(tmp_path / "r.csv"), "--db", db)
    assert code == 0
    rows = list(csv.DictReader((tmp_path / "r.csv").open()))
    assert len(rows) == 21 and float(rows[-1]["reward"]) == pytest.approx(run["best_reward"])
    assert len(json.loads(rows[0]["knots"])) == int(rows[0]["resolution"])
    pq = pytest.importorskip("pyarrow.parquet")
    code, _, _ = run_cli("export", str(run["run_id"]), "--format", "parquet", "--out", str(tmp_path / "r.parquet"), "--db", db)
    assert code == 0 and pq.read_table(tmp_path / "r.parquet").num_rows == 21


def test_report_writes_figures_summary_and_index(run_cli, small_function, db, tmp_path):
    run = learn_json(run_cli, small_function, db)
    out = tmp_path / "report"
    code, _, err = run_cli("report", str(run["run_id"]), "--out", str(out), "--db", db)
    assert code == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["best_reward"] == run["best_reward"]
    index = (out / "index.html").read_text()
    for name in ("rollouts.png", "rewards.png", "summary.json"):
        assert (out / name).stat().st_size > 0 and name in index


@pytest.mark.slow
def test_compare_json_has_both_variants_and_the_report_draws_them(run_cli, small_function, db, tmp_path):
    code, out, err = run_cli("compare", str(small_function), "--seeds", "3", "--seed-base", "10", "--db", db, "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert set(doc["variants"]) == {"fixed", "evolving"}
    for v in doc["variants"].values():
        assert len(v["mean"]) == len(v["std"]) == 21 and v["seeds"] == [10, 11, 12]
        assert v["final_mean"] == pytest.approx(v["mean"][-1])
    assert doc["variants"]["fixed"]["final_resolution"] == [30]
    run_id = doc["variants"]["evolving"]["runs"][0]
    code, _, err = run_cli("report", str(run_id), "--out", str(tmp_path / "rep"), "--db", db)
    assert code == 0, err
    assert (tmp_path / "rep" / "convergence.png").exists()
    assert set(json.loads((tmp_path / "rep" / "summary.json").read_text())["comparison"]) == {"fixed", "evolving"}


def test_learn_in_pieces_equals_one_go(run_cli, small_function, tmp_path):
    whole, pieces = str(tmp_path / "a.db"), str(tmp_path / "b.db")
    learn_json(run_cli, small_function, whole, "--seed", "2")
    first = learn_json(run_cli, small_function, pieces, "--seed", "2", "--rollouts", "7")
    assert first["status"] == "interrupted" and first["n_rollouts"] == 7
    for _ in range(3):
        code, out, err = run_cli("resume", str(first["run_id"]), "--db", pieces, "--rollouts", "4", "--json")
        assert code == 0, err
    code, out, _ = run_cli("resume", str(first["run_id"]), "--db", pieces, "--json")
    assert json.loads(out)["status"] == "finished"
    with RolloutStore(whole) as a, RolloutStore(pieces) as b:
        ra, rb = a.rollouts(1), b.rollouts(1)
        assert [(r.reward, r.knots.tolist()) for r in ra] == [(r.reward, r.knots.tolist()) for r in rb]


def test_schema_check_fails_on_a_stale_file(run_cli, tmp_path):
    path = tmp_path / "schema.json"
    assert run_cli("schema", "--out", str(path))[0] == 0
    assert run_cli("schema", "--out", str(path), "--check")[0] == 0
    path.write_text("{}")
    code, _, err = run_cli("schema", "--out", str(path), "--check")
    assert code == 1 and "stale" in err


def test_checked_in_schema_is_current(run_cli):
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    assert run_cli("schema", "--out", str(root / "schemas" / "experiment.schema.json"), "--check")[0] == 0


def test_json_has_null_where_a_number_is_not_finite(run_cli, db):
    from evopolctl.config import Experiment, LearnerParams
    from evopolctl.loop import RunAborted, learn, start_run
    from tests.learning.test_loop_aborts import FaultyOnce

    exp = Experiment(learner=LearnerParams(n_iter=5))
    with RolloutStore(db) as store:
        with pytest.raises(RunAborted):
            learn(store, start_run(store, exp, seed=0), experiment=exp, task=FaultyOnce(exp.task, fail_at=2))
    code, out, _ = run_cli("rollouts", "list", "1", "--db", db, "--json")
    rollouts = json.loads(out)  # strict JSON: no NaN
    assert code == 0 and rollouts[1]["status"] == "aborted" and rollouts[1]["reward"] is None
