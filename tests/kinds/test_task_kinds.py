"""A task kind describes itself (evopolctl.kinds): a new kind is one module, and learn, resume,
compare, runs list, runs show and report take it from there."""

import json
import os
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from evopolctl.config import MIN_KNOTS, validate_experiment
from evopolctl.errors import ConfigError
from evopolctl.kinds import kind_of, kinds

HERE = Path(__file__).resolve().parent

#: The CLI with the tiny kind's module imported first, as a plugin would be.
CLI = "import sys, tiny_kind, evopolctl.cli; evopolctl.cli.main(sys.argv[1:])"


def tiny_cli(*args: str, check: int = 0) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, "-c", CLI, *args], capture_output=True, text=True, timeout=300,
                          env={**os.environ, "PYTHONPATH": str(HERE)})
    assert proc.returncode == check, f"exit {proc.returncode}\n{proc.stdout}\n{proc.stderr}"
    return proc


def test_every_built_in_kind_says_what_the_rest_of_evopolctl_asks_of_it():
    names = [k.name for k in kinds()]
    assert names[:5] == ["function", "obstacles", "walking", "python", "gymnasium"]
    assert kind_of("walking").min_knots == MIN_KNOTS[True] == 3
    assert kind_of("function").min_knots == 2 and kind_of("python").min_knots is None
    assert kind_of("walking").figure.label() == "energy (J per cycle)" and kind_of("python").figure is None
    assert kind_of("walking").model_version is not None and kind_of("obstacles").model_version is None
    assert [k.name for k in kinds() if k.counts_failures] == ["python", "gymnasium"]
    # the knot minimum of validation is the kind's
    with pytest.raises(ConfigError, match="knots_from = 2: the walking task's policy is cyclic and needs at least 3"):
        validate_experiment({"task": {"kind": "walking"}, "schedule": {"knots_from": 2}})


def test_the_kinds_are_named_without_importing_them_and_listed_in_one_order_whichever_loads_first():
    probe = ("import sys; from evopolctl.kinds import kind_names; names = kind_names(); "
             "assert 'numpy' not in sys.modules and 'evopolctl.kinds.walking' not in sys.modules, sorted(sys.modules); "
             "import evopolctl.kinds.user, evopolctl.kinds.walking; from evopolctl.kinds import kinds; "
             "import json; print(json.dumps([names, [k.name for k in kinds()]]))")
    proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    named, listed = json.loads(proc.stdout)
    assert named == listed == ["function", "obstacles", "walking", "python", "gymnasium"]


def test_a_kind_that_takes_a_built_in_name_is_refused_where_it_registers_not_later():
    probe = ("from evopolctl.kinds.function import FunctionTaskParams\n"
             "from evopolctl.kinds import TaskKind, kind_of, kinds, register\n"
             "try:\n    register(TaskKind('walking', FunctionTaskParams, build='x:y', cyclic=False))\n"
             "except ValueError as exc:\n    print(exc)\n"
             "print([k.name for k in kinds()], kind_of('walking').build)")
    proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    refused, listed = proc.stdout.splitlines()
    assert refused == "task kind 'walking' is registered already (by evopolctl.tasks.walking:WalkingTask)"
    assert listed == "['function', 'obstacles', 'walking', 'python', 'gymnasium'] evopolctl.tasks.walking:WalkingTask"


@pytest.mark.slow
def test_a_new_task_kind_is_one_module_that_learns_compares_lists_and_reports(tmp_path):
    db = f"sqlite:///{tmp_path / 'tiny.db'}"
    exp = tmp_path / "tiny.toml"
    exp.write_text('[learner]\nn_iter = 12\n[schedule]\nknots_from = 3\nknots_to = 5\n[task]\nkind = "tiny"\nlevel = 0.25\n')
    tiny_cli("learn", str(exp), "--db", db, "--seed", "3", "--rollouts", "6")
    tiny_cli("resume", "1", "--db", db)
    listed = json.loads(tiny_cli("runs", "list", "--db", db, "--json").stdout)
    (run,) = listed
    assert (run["task"], run["status"], run["headline"], run["headline_unit"]) == ("tiny", "finished", "gap", "m")
    with sqlite3.connect(tmp_path / "tiny.db") as con:  # the kind's model version, stored with the run
        assert json.loads(con.execute("SELECT config FROM runs").fetchone()[0])["model"] == 7
    rollouts = json.loads(tiny_cli("rollouts", "list", "1", "--db", db, "--json").stdout)
    assert len(rollouts) == 13 and all(r["energy"] == pytest.approx(2 * r["metrics"]["gap"]) for r in rollouts
                                       if r["status"] == "ok")  # its energy_metric fills the column
    out = tmp_path / "report"
    tiny_cli("report", "1", "--db", db, "--out", str(out))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["headline"] == "gap" and summary["least_gap"] == pytest.approx(run["headline_value"])
    assert (out / "gaps.txt").read_text().count("\n") == 13 and "<p>tiny</p>" in (out / "index.html").read_text()
    tiny_cli("compare", str(exp), "--db", db, "--seeds", "2", "--group", "tinies")
    tiny_cli("compare", str(exp), "--db", db, "--seeds", "2", "--group", "tinies-2", "--workers", "2")  # workers know it
    best: dict = {}
    for r in json.loads(tiny_cli("runs", "list", "--db", db, "--json").stdout):
        best.setdefault(r["group"], []).append((r["status"], r["headline_value"]))
    assert set(best) == {None, "tinies", "tinies-2"} and best["tinies-2"] == best["tinies"]
    # its policy is cyclic: two knots are refused before a run exists, naming the field
    exp.write_text(exp.read_text().replace("knots_from = 3", "knots_from = 2"))
    refused = tiny_cli("learn", str(exp), "--db", db, check=2)
    assert "schedule.knots_from = 2: the tiny task's policy is cyclic and needs at least 3 knots" in refused.stderr
    # and evopolctl without the module names the kinds it has
    plain = subprocess.run([sys.executable, "-m", "evopolctl.cli", "learn", str(exp), "--db", db],
                           capture_output=True, text=True, timeout=300)
    assert plain.returncode == 2 and "'function', 'obstacles', 'walking', 'python', 'gymnasium'" in plain.stderr
