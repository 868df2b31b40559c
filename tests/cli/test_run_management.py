"""runs delete / rename / tag / untag and the filters of runs list, through the CLI."""

import json
import sqlite3
import subprocess
import sys

import pytest

from tests.cli.conftest import cli


def learn(run_cli, file, db, *extra) -> dict:
    code, out, err = run_cli("learn", str(file), "--db", db, "--json", *extra)
    assert code == 0, err
    return json.loads(out)


def listed(run_cli, db, *filters) -> list[dict]:
    code, out, err = run_cli("runs", "list", "--db", db, "--json", *filters)
    assert code == 0, err
    return json.loads(out)


def table_counts(db: str) -> dict[str, int]:
    with sqlite3.connect(db) as c:
        return {t: c.execute(f"SELECT count(*) FROM {t}").fetchone()[0]
                for t in ("runs", "rollouts", "traces", "learner_states", "reparametrizations", "run_tags")}


def rows_of(db: str, run_id: int) -> dict[str, list]:
    """Every row that belongs to a run, table by table."""
    with sqlite3.connect(db) as c:
        ids = "(SELECT id FROM rollouts WHERE run_id = ?)"
        return {
            "runs": c.execute("SELECT * FROM runs WHERE id = ?", (run_id,)).fetchall(),
            "rollouts": c.execute("SELECT * FROM rollouts WHERE run_id = ?", (run_id,)).fetchall(),
            "traces": c.execute(f"SELECT * FROM traces WHERE rollout_id IN {ids}", (run_id,)).fetchall(),
            "learner_states": c.execute(f"SELECT * FROM learner_states WHERE rollout_id IN {ids}", (run_id,)).fetchall(),
            "reparametrizations": c.execute(f"SELECT * FROM reparametrizations WHERE rollout_id IN {ids}",
                                            (run_id,)).fetchall(),
            "run_tags": c.execute("SELECT * FROM run_tags WHERE run_id = ?", (run_id,)).fetchall(),
        }


def test_a_deleted_run_is_gone_with_everything_it_owned_and_nothing_else_changes(run_cli, small_function, db):
    a, b = learn(run_cli, small_function, db), learn(run_cli, small_function, db, "--seed", "1")
    assert run_cli("runs", "tag", str(a["run_id"]), "k=v", "--db", db)[0] == 0
    kept = rows_of(db, b["run_id"])
    owned = rows_of(db, a["run_id"])
    assert all(owned[t] for t in ("rollouts", "learner_states", "reparametrizations", "run_tags"))
    code, _, err = run_cli("runs", "delete", a["name"], "--yes", "--db", db)
    assert code == 0 and f"deleted {a['run_id']}" in err
    assert all(rows == [] for rows in rows_of(db, a["run_id"]).values())
    assert rows_of(db, b["run_id"]) == kept
    assert [r["run_id"] for r in listed(run_cli, db)] == [b["run_id"]]


@pytest.mark.slow
def test_delete_asks_and_a_no_or_an_unknown_run_deletes_nothing(run_cli, small_function, db):
    learn(run_cli, small_function, db)
    before = table_counts(db)
    refused = cli("runs", "delete", "1", "--db", db, check=1)  # stdin is empty: no answer is no
    assert "nothing deleted" in refused.stderr
    code, _, err = run_cli("runs", "delete", "1", "99", "--yes", "--db", db)
    assert code == 2 and "no run with id 99" in err and table_counts(db) == before
    yes = subprocess.run([sys.executable, "-m", "evopolctl.cli", "runs", "delete", "1", "--db", db],
                         input="y\n", capture_output=True, text=True, timeout=60)
    assert yes.returncode == 0, yes.stderr
    assert table_counts(db)["runs"] == 0 and table_counts(db)["rollouts"] == 0


def test_a_renamed_run_keeps_its_id_and_everything_else(run_cli, small_function, db):
    a = learn(run_cli, small_function, db, "--name", "old")
    b = learn(run_cli, small_function, db, "--name", "other")
    before = rows_of(db, a["run_id"])
    code, out, err = run_cli("runs", "rename", "old", "new", "--db", db, "--json")
    assert code == 0, err
    assert json.loads(out)["run_id"] == a["run_id"] and json.loads(out)["name"] == "new"
    after = rows_of(db, a["run_id"])
    assert after["rollouts"] == before["rollouts"] and after["traces"] == before["traces"]
    # the run row: only the name differs
    assert [v for v in after["runs"][0] if v not in ("old", "new")] == [v for v in before["runs"][0] if v not in ("old", "new")]
    code, _, err = run_cli("runs", "rename", "new", "other", "--db", db)
    assert code == 2 and "a run named 'other' exists" in err
    code, _, err = run_cli("runs", "rename", "new", "42", "--db", db)
    assert code == 2 and "not empty or a number" in err
    assert [r["name"] for r in listed(run_cli, db)] == ["new", b["name"]]


def test_tags_are_set_replaced_removed_and_carried_by_runs_list(run_cli, small_function, db):
    a = learn(run_cli, small_function, db)
    assert run_cli("runs", "tag", str(a["run_id"]), "robot=coman", "note=[ok] x=y", "--db", db)[0] == 0
    assert run_cli("runs", "tag", str(a["run_id"]), "robot=sim", "--db", db)[0] == 0
    assert listed(run_cli, db)[0]["tags"] == {"note": "[ok] x=y", "robot": "sim"}
    code, out, _ = run_cli("runs", "list", "--db", db)
    assert "note=[ok] x=y,robot=sim" in out  # the tags column, brackets kept
    code, _, err = run_cli("runs", "untag", str(a["run_id"]), "note", "--db", db)
    assert code == 0 and "tags: robot=sim" in err
    code, _, err = run_cli("runs", "tag", str(a["run_id"]), "novalue", "--db", db)
    assert code == 2 and "'novalue': write KEY=VALUE" in err


def test_runs_list_filters_by_status_task_group_tag_name_and_time(run_cli, small_function, db, tmp_path):
    code, out, err = run_cli("compare", str(small_function), "--seeds", "1", "--group", "g1", "--db", db, "--json")
    assert code == 0, err
    solo = learn(run_cli, small_function, db, "--name", "solo-run", "--rollouts", "3")  # stays interrupted
    run_cli("runs", "tag", "solo-run", "kind=try", "--db", db)
    everything = listed(run_cli, db)
    assert len(everything) == 3
    assert {r["group"] for r in everything} == {"g1", None}
    assert [r["name"] for r in listed(run_cli, db, "--group", "g1")] == ["g1-fixed-s0", "g1-evolving-s0"]
    assert [r["run_id"] for r in listed(run_cli, db, "--status", "interrupted")] == [solo["run_id"]]
    assert len(listed(run_cli, db, "--status", "interrupted", "--status", "finished")) == 3
    assert [r["run_id"] for r in listed(run_cli, db, "--tag", "kind=try")] == [solo["run_id"]]
    assert listed(run_cli, db, "--tag", "kind=other") == []
    assert [r["name"] for r in listed(run_cli, db, "--name", "g1-*-s0", "--task", "function")] == \
        ["g1-fixed-s0", "g1-evolving-s0"]
    assert listed(run_cli, db, "--task", "walking") == []
    assert len(listed(run_cli, db, "--since", "1h")) == 3
    assert listed(run_cli, db, "--since", "2999-01-01") == []
    code, _, err = run_cli("runs", "list", "--since", "yesterday", "--db", db)
    assert code == 2 and "--since 'yesterday'" in err
    code, _, err = run_cli("runs", "list", "--status", "done", "--db", db)
    assert code == 2


def test_group_and_tags_are_columns_of_runs_list_as_table_and_csv(run_cli, small_function, db):
    import csv
    import io

    run_cli("compare", str(small_function), "--seeds", "1", "--group", "g2", "--db", db)
    run_cli("runs", "tag", "1", "a=1", "--db", db)
    code, out, _ = run_cli("runs", "list", "--db", db)
    header, first = (line.split() for line in out.splitlines()[:2])
    assert code == 0 and header[:6] == ["id", "name", "task", "status", "variant", "group"]
    assert first[4:6] == ["fixed", "g2"] and first[header.index("tags") - 1] == "a=1"  # point is empty
    code, out, _ = run_cli("runs", "list", "--db", db, "--format", "csv")
    rows = list(csv.DictReader(io.StringIO(out)))
    assert code == 0 and [r["group"] for r in rows] == ["g2", "g2"]
    assert json.loads(rows[0]["tags"]) == {"a": "1"} and json.loads(rows[1]["tags"]) == {}
