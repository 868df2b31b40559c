"""Hardening (issue 14, points 8 to 12): passwords never printed, bounded and strict inputs,
clear messages instead of tracebacks, no run left by input refused up front."""

from __future__ import annotations

import json
import os
import re
import secrets
import shutil
import sqlite3
import subprocess
import sys

import pytest

from evopolctl.store.store import RolloutStore
from tests.cli.conftest import RUNS, cli


def write(tmp_path, text: str, name: str = "exp.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def no_runs(db: str) -> bool:
    return not os.path.exists(db) or RolloutStore(db, create=False).list_runs() == []


def assert_refused(run_cli, db: str, path, needle: str) -> None:
    """``learn`` refuses the file with exit 2 and a message holding ``needle``, and leaves no run
    (``--rollouts 1``: were it accepted, one rollout only)."""
    code, _, err = run_cli("learn", str(path), "--db", db, "--rollouts", "1")
    assert code == 2 and needle in err, err
    assert no_runs(db)


def _reject_constant(name: str):
    raise ValueError(f"not strict JSON: {name}")


def strict_json(text: str):
    """JSON as any other program reads it: NaN and Infinity refused."""
    return json.loads(text, parse_constant=_reject_constant)


# -- 8: the database password is masked wherever a URL is printed ---------------------------


def _outputs(run_cli, db: str, tmp_path, file) -> tuple[set[int], str]:
    """The exit codes of several commands with ``--db db``, and everything they print."""
    commands = [("learn", str(file), "--rollouts", "2"), ("runs", "list"), ("runs", "show", "1"),
                ("runs", "show", "1", "--json"), ("rollouts", "list", "1"), ("resume", "1", "--rollouts", "1"),
                ("export", "1", "--out", str(tmp_path / "r.csv")), ("db", "upgrade")]
    codes, texts = set(), []
    for args in commands:
        code, out, err = run_cli(*args, "--db", db)
        codes.add(code)
        texts.append(f"$ {' '.join(args)} (exit {code})\n{out}{err}")
    return codes, "\n".join(texts)


@pytest.mark.parametrize("url", [
    "postgresql+psycopg://evo:{pw}@127.0.0.1:1/evopol",      # no server there
    "postgresql+nosuchdriver://evo:{pw}@127.0.0.1/evopol",  # no such driver
    "postgresql+psycopg://evo:{pw}@127.0.0.1:port/evopol",  # not a URL SQLAlchemy reads
    "sqlite://evo:{pw}@//tmp/evopol.db",                     # SQLite takes no password
])
def test_a_database_password_is_never_printed_in_errors(run_cli, tmp_path, small_function, url):
    password = f"pw{secrets.token_hex(8)}"
    codes, text = _outputs(run_cli, url.format(pw=password), tmp_path, small_function)
    assert codes == {2}, text
    assert password not in text, text


def test_every_next_command_printed_masks_the_password(tmp_path, monkeypatch):
    """The resume, compare and report hints all give --db through one helper, masked."""
    from evopolctl.commands.common import resume_hint, with_db
    from evopolctl.commands.learning import compare_hint

    monkeypatch.delenv("EVOPOL_DB", raising=False)
    password = f"pw{secrets.token_hex(8)}"
    url = f"postgresql+psycopg://evo:{password}@127.0.0.1:5432/evopol"
    hints = [resume_hint(3, url), with_db("evopolctl report 3", url),
             compare_hint(tmp_path / "f.toml", "G", 2, 0, ("fixed", "evolving"), 21, url)]
    for hint in hints:
        assert password not in hint and "--db postgresql+psycopg://evo:***@127.0.0.1:5432/evopol" in hint, hint


def test_a_postgresql_password_is_never_printed(run_cli, tmp_path, small_function, postgres_user_url):
    url, password = postgres_user_url
    db = url.render_as_string(hide_password=False)
    codes, text = _outputs(run_cli, db, tmp_path, small_function)
    assert codes == {0}, text
    assert password not in text, text
    # the resume hint is there, with the password masked
    assert f"evopolctl resume 1 --db {url.render_as_string(hide_password=True)}" in text, text
    # from EVOPOL_DB, the hint needs no --db at all
    proc = cli("learn", str(small_function), "--rollouts", "1", env={"EVOPOL_DB": db})
    assert password not in proc.stdout + proc.stderr and "continue with: evopolctl resume 2\n" in proc.stderr


# -- 9: upper bounds on counts and durations -------------------------------------------------

FUNCTION = "[learner]\n{learner}\n[schedule]\n{schedule}\n[task]\nkind = \"function\"\n{task}\n"


@pytest.mark.parametrize("learner, schedule, task, needle", [
    ("n_iter = 1e9", "", "", "learner.n_iter: Input should be a valid integer"),
    ("n_iter = 9223372036854775807", "", "", "learner.n_iter: Input should be less than or equal to 100000"),
    ("batch_size = 100000000", "", "", "learner.batch_size: Input should be less than or equal to 1000"),
    ("n_iter = 100000\nbatch_size = 1000", "", "", "more than the 1000000 a run may have"),
    ("sigma = 100000", "", "", "learner.sigma: Input should be less than or equal to 1000"),
    ("", "knots_to = 100000", "", "schedule.knots_to: Input should be less than or equal to 1000"),
    ("", "", "n_samples = 1000000000", "task.n_samples: Input should be less than or equal to 100000"),
])
def test_counts_beyond_their_bound_are_refused_before_a_run(run_cli, tmp_path, db, learner, schedule, task, needle):
    assert_refused(run_cli, db, write(tmp_path, FUNCTION.format(learner=learner, schedule=schedule, task=task)), needle)


def walking(tmp_path, gait: dict | None = None, sim: dict | None = None) -> str:
    """runs/walking-short.toml with the values ``gait`` in [task.gait] and ``sim`` in [task.sim]."""
    text = (RUNS / "walking-short.toml").read_text()
    for table, values in (("gait", gait or {}), ("sim", sim or {})):
        for key in values:  # each key occurs once in the file
            text = re.sub(rf"^{key} = .*\n", "", text, flags=re.M)
        lines = "".join(f"{key} = {value}\n" for key, value in values.items())
        text = text.replace(f"[task.{table}]\n", f"[task.{table}]\n{lines}")
    return str(write(tmp_path, text, "walk.toml"))


@pytest.mark.parametrize("gait, sim, needle", [
    ({"wait_1": "1e9"}, None, "task.gait.wait_1: Input should be less than or equal to 120"),
    # each phase within its bound, but the walk too long for memory at its sample step ...
    ({"wait_1": "120.0", "wait_2": "120.0", "dt": "0.0001"}, None,
     "task.gait: Value error, the walk lasts 244.25 s (wait_1 + initialization + wait_2 + transfer + n_cycles walk "
     "cycles + the stop): 2.44e+06 samples of dt = 0.0001 s would need about 9.32 GiB"),
    # ... or at the simulation's finer step
    ({"n_cycles": "100", "wait_1": "120.0", "wait_2": "120.0", "dt": "0.01"}, {"timestep": "0.0005"},
     "samples of sim.timestep = 0.0005 s would need about 2.85 GiB"),
])
def test_a_walk_too_long_for_memory_is_refused_naming_the_field(run_cli, tmp_path, db, gait, sim, needle):
    assert_refused(run_cli, db, walking(tmp_path, gait, sim), needle)


def test_compare_seeds_are_bounded(run_cli, small_function, db):
    code, _, err = run_cli("compare", str(small_function), "--seeds", "99999999999999999999", "--db", db)
    assert code == 2 and "--seeds" in err
    assert no_runs(db)


def test_the_json_schema_states_the_bounds(run_cli, tmp_path):
    assert run_cli("schema", "--out", str(tmp_path / "s.json"))[0] == 0
    defs = json.loads((tmp_path / "s.json").read_text())["$defs"]
    assert defs["LearnerParams"]["properties"]["n_iter"]["maximum"] == 100_000
    assert defs["LearnerParams"]["properties"]["batch_size"]["maximum"] == 1_000
    assert defs["GaitParams"]["properties"]["wait_1"]["maximum"] == 120.0
    assert defs["ScheduleParams"]["properties"]["ladder"]["maxItems"] == 1_000


# -- 10: no inf or nan, strict types, the tables named, fault specs --------------------------


@pytest.mark.parametrize("learner, task, needle", [
    ("variance = inf", "", "learner.variance: Input should be a finite number"),
    ("variance = nan", "", "learner.variance: Input should be a finite number"),
    ("cma_sigma0 = inf", "", "learner.cma_sigma0: Input should be a finite number"),
    ("", "k = inf", "task.k: Input should be a finite number"),
    ("n_iter = \"100\"", "", "learner.n_iter: Input should be a valid integer"),
    ("initial = true", "", "learner.initial: Input should be a valid number"),
    ("", "n_samples = 10.0", "task.n_samples: Input should be a valid integer"),
])
def test_non_finite_and_mistyped_values_are_refused(run_cli, tmp_path, db, learner, task, needle):
    assert_refused(run_cli, db, write(tmp_path, FUNCTION.format(learner=learner, schedule="", task=task)), needle)


@pytest.mark.parametrize("text, needle", [
    ("seed = true\n[learner]\n[schedule]\n[task]\n", "seed: Input should be a valid integer"),
    ("[learner]\n[schedule]\n[task]\nkind = \"obstacles\"\ngoal = [1.0, inf]\n", "task.goal.1: Input should be a finite number"),
    ("[learner]\n[schedule]\n[task]\nkind = \"walking\"\n[task.gait]\nstep_length = nan\n", "task.gait.step_length"),
    ("[learner]\n[schedule]\n[task]\nkind = \"walking\"\n[task.sim]\nkp = inf\n", "task.sim.kp: Input should be a finite number"),
    ("", "missing tables learner, schedule, task"),
    ("[learner]\nn_iter = 5\n", "missing tables schedule, task"),
])
def test_strict_top_level_and_nested_values_and_missing_tables(run_cli, tmp_path, db, text, needle):
    assert_refused(run_cli, db, write(tmp_path, text), needle)


@pytest.mark.slow
@pytest.mark.parametrize("spec, needle", [
    ("drop@rollout=1,at=inf", "at: must be a finite number of seconds"),
    ("delay@rollout=1,at=1.0,for=inf", "for: must be a finite number of seconds"),
    ("drop@rollout=1,at=1.0,at=2.0", "'at' is given twice"),
    ("drop@rollout=1,rollout=2", "'rollout' is given twice"),
])
def test_fault_specs_with_infinite_times_or_doubled_keys_are_refused(spec, needle):
    # In a subprocess with a timeout: an emulator that accepted the spec would serve forever.
    try:
        proc = subprocess.run([sys.executable, "-m", "evopolctl.cli", "robot", "emulate", "--port", "0", "--fault", spec],
                              capture_output=True, text=True, timeout=30)
    except subprocess.TimeoutExpired:
        pytest.fail(f"the emulator accepted --fault {spec}")
    assert proc.returncode == 2 and needle in proc.stderr, proc.stderr


# -- 11: messages, not tracebacks ------------------------------------------------------------


def test_an_experiment_file_that_is_not_utf8(run_cli, tmp_path, db):
    path = tmp_path / "latin1.toml"
    path.write_bytes("name = \"mar\xe9e\"\n[learner]\n[schedule]\n[task]\n".encode("latin-1"))
    code, _, err = run_cli("learn", str(path), "--db", db)
    assert code == 2 and "not UTF-8" in err and "latin1.toml" in err, err


def test_a_run_id_beyond_64_bits(run_cli, small_function, db):
    run_cli("learn", str(small_function), "--db", db)
    code, _, err = run_cli("runs", "show", "99999999999999999999999", "--db", db)
    assert code == 2 and "no run with id 99999999999999999999999" in err, err


@pytest.mark.parametrize("content", ["bytes", "folder"])
def test_a_secret_file_that_cannot_be_a_secret(run_cli, tmp_path, monkeypatch, content):
    monkeypatch.delenv("EVOPOL_ROBOT_SECRET", raising=False)
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path))
    path = tmp_path / "evopolctl" / "robot-secret"
    path.parent.mkdir()
    if content == "folder":
        path.mkdir(mode=0o700)
        needle = "must be a file, not a folder"
    else:
        path.write_bytes("s\xe9cret-with-a-non-ascii-byte-in-it".encode("latin-1"))
        path.chmod(0o600)
        needle = "must be ASCII text; byte 1 is not"
    code, _, err = run_cli("robot", "check", "--robot", "tcp://127.0.0.1:1")
    assert code == 2 and needle in err and str(path) in err, err


@pytest.mark.parametrize("table, column, where, command, needle", [
    ("rollouts", "metrics", "idx = 1", ("rollouts", "list", "1"), "the metrics of rollout 1 of run 1"),
    ("rollouts", "knots", "idx = 2", ("rollouts", "show", "1", "2"), "the knots of rollout 2 of run 1"),
    ("runs", "config", "id = 1", ("runs", "show", "1"), "the config of run 1"),
    ("learner_states", "state", "1 = 1", ("resume", "1"), "the learner state of run 1"),
])
def test_invalid_json_in_a_store_row(run_cli, small_function, db, table, column, where, command, needle):
    assert run_cli("learn", str(small_function), "--db", db, "--rollouts", "3")[0] == 0
    with sqlite3.connect(db) as con:
        con.execute(f"UPDATE {table} SET {column} = '{{not json' WHERE {where}")
    code, _, err = run_cli(*command, "--db", db)
    assert code == 1 and f"{needle} in the store is not valid JSON" in err, err


def _read_only(folder) -> list[str]:
    """A command prefix under which ``folder`` is read-only: its permissions for a user, a
    read-only bind mount in a user namespace for root (whom permissions do not stop)."""
    if os.geteuid() != 0:
        for p in folder.iterdir():
            p.chmod(0o444)
        folder.chmod(0o555)
        return []
    if shutil.which("unshare") is None:
        pytest.skip("root without unshare: no read-only file system to test on")
    probe = subprocess.run(["unshare", "-rm", "true"], capture_output=True)
    if probe.returncode != 0:
        pytest.skip(f"unshare cannot make a mount namespace here: {probe.stderr.decode().strip()}")
    return ["unshare", "-rm", "sh", "-c",
            f'mount --bind "{folder}" "{folder}" && mount -o remount,ro,bind "{folder}" && exec "$0" "$@"']


@pytest.mark.slow
def test_a_store_on_a_read_only_file_system_can_be_listed(small_function, tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()  # learn makes no folder for a --db path
    db = str(folder / "store.db")
    cli("learn", str(small_function), "--db", db, "--rollouts", "3")
    before = (folder / "store.db").read_bytes()
    prefix = _read_only(folder)
    try:
        def run(*args: str) -> subprocess.CompletedProcess:
            return subprocess.run([*prefix, sys.executable, "-m", "evopolctl.cli", *args, "--db", db],
                                  capture_output=True, text=True, timeout=120)

        listed = run("runs", "list", "--json")
        assert listed.returncode == 0, listed.stderr
        assert [r["n_rollouts"] for r in json.loads(listed.stdout)] == [3]
        assert run("rollouts", "show", "1", "2", "--json").returncode == 0
        resumed = run("resume", "1")
        assert resumed.returncode == 2 and "is read-only" in resumed.stderr and "Traceback" not in resumed.stderr, \
            resumed.stderr
    finally:
        folder.chmod(0o755)
    assert (folder / "store.db").read_bytes() == before


def test_an_in_memory_sqlite_store_is_refused(run_cli, small_function):
    for args in (("learn", str(small_function)), ("runs", "list")):
        code, _, err = run_cli(*args, "--db", "sqlite://")
        assert code == 2 and "in-memory SQLite database keeps nothing" in err, err


def test_emulate_with_a_log_it_cannot_write(run_cli, tmp_path):
    """A path through a file cannot be made (a missing folder is made, as for every output)."""
    (tmp_path / "afile").write_text("")
    code, _, err = run_cli("robot", "emulate", "--port", "0", "--log", str(tmp_path / "afile" / "x.jsonl"))
    assert code == 2 and "--log" in err and "cannot write there" in err and "listen" not in err, err


# -- 12: refused before any run; summary.json is strict JSON ----------------------------------


def test_a_gait_dt_the_simulation_cannot_step_leaves_no_run(run_cli, tmp_path, db):
    assert_refused(run_cli, db, walking(tmp_path, {"dt": "0.0005"}),
                   "gait.dt (0.0005 s) must be a whole multiple of sim.timestep (0.001 s)")


@pytest.mark.slow
def test_summary_json_has_no_nan_when_the_last_rollout_aborted(run_cli, tmp_path, db):
    from evopolctl.config import Experiment, LearnerParams
    from evopolctl.loop import RunAborted, learn, start_run
    from tests.learning.test_loop_aborts import FaultyOnce

    exp = Experiment(learner=LearnerParams(n_iter=5))
    with RolloutStore(db) as store:
        with pytest.raises(RunAborted):
            learn(store, start_run(store, exp, seed=0), experiment=exp, task=FaultyOnce(exp.task, fail_at=4))
        assert store.rollouts(1)[-1].status.value == "aborted"
        told = store.rollouts(1)[-2].reward
    code, _, err = run_cli("report", "1", "--db", db, "--out", str(tmp_path / "report"))
    assert code == 0, err
    summary = strict_json((tmp_path / "report" / "summary.json").read_text())
    assert summary["final_reward"] == told  # the last rollout that has a reward
