"""Everyday use (issue 22): default names from the experiment file, export formats by suffix,
rollouts show as a table, notes, listings with the task's headline, sorting and filtering,
progress totals."""

import json
import os
import re
from pathlib import Path

import pytest

from evopolctl.store.store import RolloutStore
from tests.cli.conftest import RUNS, cli

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def learn_json(run_cli, file, db, *extra):
    code, out, err = run_cli("learn", str(file), "--db", db, "--json", *extra)
    assert code == 0, err
    return json.loads(out)


# -- item 6: the experiment's name is the default run name ------------------------------------

def test_the_experiment_files_name_is_the_default_run_name_with_the_run_id_as_counter(tmp_path, db):
    reach = tmp_path / "reach.toml"
    reach.write_text((EXAMPLES / "reach-task" / "reach.toml").read_text()
                     .replace('entry = "reach"', 'entry = "evopolctl_reach:make_task"').replace("n_iter = 30", "n_iter = 3"))
    env = {"PYTHONPATH": os.pathsep.join([str(EXAMPLES / "reach-task"), os.environ.get("PYTHONPATH", "")])}
    first = json.loads(cli("learn", str(reach), "--db", db, "--json", env=env).stdout)
    second = json.loads(cli("learn", str(reach), "--db", db, "--json", env=env).stdout)
    assert (first["name"], second["name"]) == ("reach-1", "reach-2")
    # a name taken by a rename is not given again: the default gets a further counter
    cli("runs", "rename", "2", "reach-3", "--db", db)
    third = json.loads(cli("learn", str(reach), "--db", db, "--json", env=env).stdout)
    assert third["name"] == "reach-3-2"
    with RolloutStore(db, create=False) as store:
        assert sorted(r.name for r in store.list_runs()) == ["reach-1", "reach-3", "reach-3-2"]


def test_a_file_without_a_name_still_names_runs_after_the_task(run_cli, tmp_path, db):
    nameless = tmp_path / "nameless.toml"
    nameless.write_text(re.sub(r'(?m)^name = .*$', "", (RUNS / "function.toml").read_text()).replace("n_iter = 100", "n_iter = 3"))
    assert learn_json(run_cli, nameless, db)["name"] == "function-1"


# -- item 7: export takes its format from --out's suffix --------------------------------------

def test_export_without_format_writes_what_the_suffix_names_and_refuses_a_contradiction(run_cli, small_function, db, tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    learn_json(run_cli, small_function, db)
    code, _, err = run_cli("export", "1", "--out", str(tmp_path / "r.parquet"), "--db", db)
    assert code == 0, err
    assert (tmp_path / "r.parquet").read_bytes()[:4] == b"PAR1"
    assert pq.read_table(tmp_path / "r.parquet").num_rows == 21
    code, _, err = run_cli("export", "1", "--out", str(tmp_path / "r.CSV"), "--db", db)
    assert code == 0 and (tmp_path / "r.CSV").read_text().startswith("run_id,index,")
    # another suffix, no --format: CSV as before
    code, _, _ = run_cli("export", "1", "--out", str(tmp_path / "r.txt"), "--db", db)
    assert code == 0 and (tmp_path / "r.txt").read_text().startswith("run_id,index,")
    for out, fmt in (("x.parquet", "csv"), ("x.csv", "parquet")):
        code, _, err = run_cli("export", "1", "--out", str(tmp_path / out), "--format", fmt, "--db", db)
        assert code == 2 and f".{out.split('.')[1]} file" in err and f"--format is {fmt}" in err, err
        assert not (tmp_path / out).exists()
    code, _, _ = run_cli("export", "1", "--out", str(tmp_path / "y.parquet"), "--format", "parquet", "--db", db)
    assert code == 0 and (tmp_path / "y.parquet").read_bytes()[:4] == b"PAR1"


# -- item 8: rollouts show is a table, or JSON ------------------------------------------------

def test_rollouts_show_prints_a_row_per_field_and_metric_never_a_python_dict(run_cli, db, tmp_path):
    obstacles = tmp_path / "obstacles.toml"
    obstacles.write_text(re.sub(r"n_iter = \d+", "n_iter = 3", (RUNS / "obstacles.toml").read_text()))
    learn_json(run_cli, obstacles, db)
    code, out, _ = run_cli("rollouts", "show", "1", "2", "--db", db)
    assert code == 0 and "{" not in out and "[[" not in out and "'" not in out, out
    rows = dict(line.split(None, 1) if len(line.split()) > 1 else (line.strip(), "") for line in out.splitlines())
    _, doc, _ = run_cli("rollouts", "show", "1", "2", "--db", db, "--json")
    doc = json.loads(doc)
    assert float(rows["metrics.distance"]) == pytest.approx(doc["metrics"]["distance"], rel=1e-5)
    assert [float(v) for v in rows["knots[1]"].split(",")] == pytest.approx(doc["knots"][1], rel=1e-5)
    assert float(rows["reward"]) == pytest.approx(doc["reward"], rel=1e-5) and rows["status"] == "ok"


# -- item 5: a free-text note on a run ---------------------------------------------------------

def test_runs_note_keeps_a_note_shown_by_runs_show_and_the_report_and_removes_it(run_cli, small_function, db, tmp_path):
    learn_json(run_cli, small_function, db)
    code, _, err = run_cli("runs", "note", "1", "first day, new springs", "--db", db)
    assert code == 0 and "run 1 (function-1) note: first day, new springs" in err
    _, out, _ = run_cli("runs", "show", "1", "--db", db)
    assert any(line.split(None, 1) == ["note", "first day, new springs"] for line in out.splitlines()), out
    assert json.loads(run_cli("runs", "show", "function-1", "--db", db, "--json")[1])["note"] == "first day, new springs"
    assert json.loads(run_cli("runs", "list", "--db", db, "--json")[1])[0]["note"] == "first day, new springs"
    code, _, err = run_cli("report", "1", "--out", str(tmp_path / "r"), "--db", db)
    assert code == 0, err
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["note"] == "first day, new springs"
    assert "<td>note</td><td>first day, new springs</td>" in (tmp_path / "r" / "index.html").read_text()
    # a note replaces the last; a control character is refused; "" removes it
    code, _, err = run_cli("runs", "note", "1", "bad \x1b[2J", "--db", db)
    assert code == 2 and "control character" in err
    assert json.loads(run_cli("runs", "note", "1", "two\nlines", "--db", db, "--json")[1])["note"] == "two\nlines"
    code, _, err = run_cli("runs", "note", "1", "", "--db", db)
    assert code == 0 and "note: none" in err
    assert json.loads(run_cli("runs", "show", "1", "--db", db, "--json")[1])["note"] is None
    assert run_cli("runs", "note", "7", "x", "--db", db)[0] == 2
