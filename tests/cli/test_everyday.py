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


# -- item 3: runs list on a terminal, readable default groups ---------------------------------

def plain(text: str) -> str:
    """A terminal's output without its colour and bold escapes."""
    return re.sub(r"\x1b\[[0-9;]*m", "", text)


def terminal_rows(text: str) -> list[list[str]]:
    """The rows of a boxed rich table, each cell's wrapped lines joined (a row starts where the
    id column has a value)."""
    rows: list[list[str]] = []
    for line in text.splitlines():
        if not line.startswith("\u2502"):
            continue
        cells = [c.strip() for c in line.strip("\u2502").split("\u2502")]
        if cells[0]:
            rows.append(cells)
        else:
            rows[-1] = [a + b for a, b in zip(rows[-1], cells)]
    return rows


@pytest.mark.parametrize("width", [80, 100])
def test_runs_list_on_a_narrow_terminal_shows_variant_and_headline_and_never_cuts_a_name(small_function, db, width):
    cli("compare", str(small_function), "--seeds", "1", "--db", db)
    cli("compare", str(small_function), "--seeds", "1", "--db", db, "--sweep-param", "learner.variance=0.01,0.02")
    names = [r["name"] for r in json.loads(cli("runs", "list", "--db", db, "--json").stdout)]
    shown = plain(cli("runs", "list", "--db", db, env={"TTY_COMPATIBLE": "1", "COLUMNS": str(width)}).stdout)
    assert "\u2501" in shown and "\u2026" not in shown  # boxed, as on a terminal; nothing cut with an ellipsis
    assert max(len(line) for line in shown.splitlines()) <= width
    header = [h.strip() for h in next(line for line in shown.splitlines() if "\u2503" in line).strip("\u2503").split("\u2503")]
    assert header[:2] == ["id", "name"] and {"status", "variant", "best"} <= set(header)
    rows = terminal_rows(shown)
    assert [r[1] for r in rows] == names  # every name whole, wrapped where it must be
    assert [r[header.index("variant")] for r in rows] == ["fixed", "evolving"] * 3
    docs = json.loads(cli("runs", "list", "--db", db, "--json").stdout)
    assert [float(r[header.index("best")]) for r in rows] == pytest.approx([d["headline_value"] for d in docs], rel=1e-3)
    wide = plain(cli("runs", "list", "--db", db, env={"TTY_COMPATIBLE": "1", "COLUMNS": "250"}).stdout)
    header = [h.strip() for h in next(line for line in wide.splitlines() if "\u2503" in line).strip("\u2503").split("\u2503")]
    assert {"group", "point", "reward", "task", "rollouts", "created"} <= set(header)


def test_default_groups_are_the_files_name_and_the_minute_and_never_join_an_existing_group(small_function, db):
    first = json.loads(cli("compare", str(small_function), "--seeds", "1", "--db", db, "--json").stdout)["group"]
    second = json.loads(cli("compare", str(small_function), "--seeds", "1", "--db", db, "--json").stdout)["group"]
    study = json.loads(cli("compare", str(small_function), "--seeds", "1", "--db", db, "--json",
                           "--sweep-param", "learner.variance=0.01,0.02").stdout)["study"]
    assert re.fullmatch(r"function-\d{4}-\d\d-\d\d-\d{4}", first), first
    # the same minute: a counter; the next minute: its own name
    assert second == f"{first}-2" or (second > first and re.fullmatch(r"function-\d{4}-\d\d-\d\d-\d{4}", second))
    assert re.fullmatch(r"function-study-\d{4}-\d\d-\d\d-\d{4}(-\d+)?", study), study
    with RolloutStore(db, create=False) as store:
        assert [len(store.list_runs(group=g)) for g in (first, second)] == [2, 2]
        assert {r.config["variant"] for r in store.list_runs(group=first)} == {"fixed", "evolving"}


def test_default_group_adds_a_counter_for_a_taken_name_and_a_study_point_takes_it_too(db):
    from datetime import datetime, timezone

    from evopolctl.compare import default_group
    from evopolctl.config import load_experiment

    experiment = load_experiment(RUNS / "walking-sim.toml")
    now = datetime(2026, 12, 17, 17, 14, 59, tzinfo=timezone.utc)
    with RolloutStore(db) as store:
        assert default_group(store, experiment, study=False, now=now) == "walking-sim-2026-12-17-1714"
        for group in ("walking-sim-2026-12-17-1714", "walking-sim-study-2026-12-17-1714:spring_stiffness=156"):
            store.create_run(name=None, task="walking", config={"group": group}, config_hash="h", seed=0)
        assert default_group(store, experiment, study=False, now=now) == "walking-sim-2026-12-17-1714-2"
        assert default_group(store, experiment, study=True, now=now) == "walking-sim-study-2026-12-17-1714-2"
