"""Stores of earlier commits of main read, report, summarise and resume today.

Each ``<commit>.sql.gz`` here is the dump of a store that the code of that commit wrote
through its own command line (tests/eras/make_eras.py says how). One store per alembic
revision: 0001 (built from the 0002 store by replaying revision 0001's schema: without the
index 0002 adds), 0002 (aefbf43: walking runs carrying ``task.confirm``, model 1), the lease
migration stamped 0003 (df247bf), 0004 (a0e869c: model 1, without ``task.confirm``; 87fdf73:
model 2 and a study), 0005 (ded80cf) and 0006 (e287863: a note on run 1, documents without a
version; 7778b8a: documents at doc_version 2). Every command on them (runs list, show; rollouts list,
show, traces; export; report; study; resume) gives a result or a one-line
refusal, never a traceback.
"""

from __future__ import annotations

import gzip
import json
import sqlite3
from pathlib import Path

import pytest

from evopolctl.coman import MODEL_VERSION
from evopolctl.store import head_revision

HERE = Path(__file__).resolve().parent
#: (the commit that wrote the store, the revision it is at)
ERAS = [("aefbf43", "0001"), ("aefbf43", "0002"), ("df247bf", "0003"), ("a0e869c", "0004"), ("87fdf73", "0004"),
        ("ded80cf", "0005"), ("e287863", "0006"), ("7778b8a", "0006")]


def _store(commit: str, revision: str, folder: Path) -> str:
    db = folder / f"{commit}.db"
    connection = sqlite3.connect(db)
    connection.executescript(gzip.decompress((HERE / f"{commit}.sql.gz").read_bytes()).decode())
    if revision == "0001":  # what 0002 adds, taken away: the schema of revision 0001
        connection.execute("DROP INDEX ix_rollouts_best")
        connection.execute("UPDATE evopolctl_alembic_version SET version_num = '0001'")
    connection.commit()
    assert connection.execute("SELECT version_num FROM evopolctl_alembic_version").fetchone() == (revision,)
    connection.close()
    return str(db)


def _result_or_refusal(run_cli, *args: str) -> tuple[int, str]:
    """Run a command; it succeeds, or it refuses in one line (exit 2). Returns (code, stderr)."""
    code, _, stderr = run_cli(*args)
    assert "Traceback" not in stderr, stderr
    if code:
        assert code == 2 and len(stderr.strip().splitlines()) == 1, (args, code, stderr)
    return code, stderr


def _runs(db: str) -> list[tuple[int, str, dict]]:
    connection = sqlite3.connect(db)
    rows = [(i, name, json.loads(config)) for i, name, config in connection.execute("SELECT id, name, config FROM runs")]
    connection.close()
    return rows


@pytest.mark.slow
@pytest.mark.parametrize(("commit", "revision"), ERAS, ids=[f"{c}-{r}" for c, r in ERAS])
def test_every_store_of_main_reads_reports_and_resumes_or_refuses_in_one_line(commit, revision, tmp_path, run_cli,
                                                                               monkeypatch):
    monkeypatch.chdir(tmp_path)
    db = _store(commit, revision, tmp_path)
    if revision != head_revision():  # an older schema: refused until upgraded
        code, stderr = _result_or_refusal(run_cli, "runs", "list", "--db", db)
        assert code == 2 and "evopolctl db upgrade" in stderr
        assert run_cli("db", "upgrade", "--db", db)[0] == 0
    code, out, _ = run_cli("runs", "list", "--db", db, "--json")
    assert code == 0
    runs = _runs(db)
    assert len(json.loads(out)) == len(runs) >= 7
    for run_id, name, config in runs:
        for args in (["runs", "show", str(run_id)], ["rollouts", "list", str(run_id)], ["rollouts", "show", str(run_id), "0"],
                     ["export", str(run_id), "--out", str(tmp_path / f"rollouts-{run_id}.csv")]):
            assert _result_or_refusal(run_cli, *args, "--db", db)[0] == 0, args
        code, stderr = _result_or_refusal(run_cli, "rollouts", "traces", str(run_id), "0", "--db", db,
                                          "--out", str(tmp_path / f"traces-{run_id}.npz"))
        assert code == 0 if name.startswith("walking") else "no traces" in stderr, stderr
        if name == "walking-interrupted":  # drawn as walking-finished is (a walking report takes ~20 s)
            continue
        assert run_cli("report", str(run_id), "--db", db, "--out", str(tmp_path / f"report-{run_id}"), "--no-video")[0] == 0
        summary = json.loads((tmp_path / f"report-{run_id}" / "summary.json").read_text())
        assert summary["n_rollouts"] > 0
    assert _result_or_refusal(run_cli, "study", "--db", db)[0] == 0
    for study in {c["study"] for _, _, c in runs if c.get("study")}:
        code, out, _ = run_cli("study", study, "--db", db, "--json")
        assert code == 0 and len(json.loads(out)["points"]) == 2

    for run_id, name, config in runs:
        if not name.endswith("-interrupted"):
            continue
        code, stderr = _result_or_refusal(run_cli, "resume", str(run_id), "--db", db)
        model = config.get("model", 1) if config["experiment"]["task"]["kind"] == "walking" else None
        if model not in (None, MODEL_VERSION):
            assert f"learned on version {model} of the COMAN model" in stderr
        else:
            assert code == 0, stderr


def test_the_stores_hold_the_shapes_their_migrations_are_for(tmp_path):
    """The old shapes are there: task.confirm and gait.waist_above_com (model 1) before the
    safety change, waist_above_com without confirm after it, neither from model 2 on; the
    0006 stores have run 1's note, without and with document versions."""
    def walking(commit):
        return [c for _, _, c in _runs(_store(commit, dict(ERAS)[commit], tmp_path))
                if c["experiment"]["task"]["kind"] == "walking"]

    for commit, confirm, model_1 in (("aefbf43", True, True), ("a0e869c", False, True), ("87fdf73", False, False)):
        for config in walking(commit):
            task = config["experiment"]["task"]
            assert ("confirm" in task, "waist_above_com" in task["gait"], "model" in config) == \
                (confirm, model_1, not model_1)
    for commit, versioned in (("e287863", False), ("7778b8a", True)):
        db = _store(commit, "0006", tmp_path)
        connection = sqlite3.connect(db)
        assert connection.execute("SELECT note FROM runs WHERE id = 1").fetchone() == ("a note of its era",)
        connection.close()
        assert {"doc_version" in c for _, _, c in _runs(db)} == {versioned}
