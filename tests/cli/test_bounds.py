"""Bounds and bad input (issue 21, items 12-20): each is refused with one line naming the
option or value, exit 2, before any run exists; what has to be capped is capped and said."""

import pytest

from evopolctl.store.store import RolloutStore


def runs_in(db: str) -> list:
    with RolloutStore(db) as store:
        return store.list_runs()


def test_workers_beyond_a_batch_are_not_started_and_a_warning_says_so(run_cli, small_function, db):
    code, _, err = run_cli("learn", str(small_function), "--workers", "24", "--rollouts", "2", "--db", db)
    assert code == 0, err
    assert ("--workers 24: at most 1 rollout run at a time (learner.batch_size = 1); using 1 worker (this process)"
            in err)
    assert "evopolctl resume 1 --db" in err and "--workers" not in err.split("continue with:")[-1]


@pytest.mark.slow
def test_workers_beyond_a_comparisons_runs_are_not_started(run_cli, small_function, db):
    code, _, err = run_cli("compare", str(small_function), "--seeds", "1", "--workers", "5", "--db", db)
    assert code == 0 and "--workers 5: at most 2 runs run at a time (the comparison has 2); using 2 workers" in err, err


def test_workers_above_the_maximum_are_refused_before_any_run(run_cli, small_function, db):
    for command in (("learn",), ("compare", "--seeds", "1")):
        code, _, err = run_cli(command[0], str(small_function), *command[1:], "--workers", "257", "--db", db)
        assert code == 2 and "--workers must be from 1 to 256, got 257" in err, err
    assert runs_in(db) == []


def test_a_study_of_too_many_points_is_refused_at_once_before_any_run(run_cli, small_function, db):
    import time

    values = ",".join(str((v + 1) / 1000) for v in range(1000))
    t0 = time.monotonic()
    code, _, err = run_cli("compare", str(small_function), "--seeds", "1", "--db", db,
                           "--sweep-param", f"task.k={values}", "--sweep-param", f"learner.variance={values}")
    assert code == 2 and "1000 x 1000 values make 1000000 points; a study has at most 1000" in err, err
    assert time.monotonic() - t0 < 30
    assert runs_in(db) == []


def test_bad_progress_intervals_and_repeated_variants_leave_no_run(run_cli, small_function, db, monkeypatch):
    for every in ("abc", "-1", "nan"):
        monkeypatch.setenv("EVOPOL_PROGRESS_EVERY", every)
        for command in (("learn",), ("compare", "--seeds", "1")):
            code, _, err = run_cli(command[0], str(small_function), *command[1:], "--db", db)
            assert code == 2 and f"EVOPOL_PROGRESS_EVERY={every!r}" in err, err
    assert runs_in(db) == []
    monkeypatch.delenv("EVOPOL_PROGRESS_EVERY")
    code, _, err = run_cli("compare", str(small_function), "--seeds", "1", "--variants", "fixed,fixed", "--db", db)
    assert code == 2 and "--variants fixed,fixed: a variant is named twice" in err, err
    assert runs_in(db) == []


@pytest.mark.parametrize("case", ["deep toml", "since", "best", "long db (reading)", "long db (learn)"])
def test_input_that_overflowed_or_recursed_is_one_line_exit_2(run_cli, small_function, tmp_path, db, case):
    deep = tmp_path / "deep.toml"
    deep.write_text("[learner]\n[schedule]\n[task]\nx = " + "[" * 3000 + "]" * 3000 + "\n")
    assert run_cli("learn", str(small_function), "--rollouts", "2", "--db", db)[0] == 0
    long_db = str(tmp_path / ("a" * 5000)) + ".db"
    args, says = {
        "deep toml": (("learn", str(deep), "--db", db), f"{deep}: nested too deeply"),
        "since": (("runs", "list", "--since", "999999999999d", "--db", db), "--since '999999999999d': an age that reaches"),
        "best": (("rollouts", "list", "1", "--best", "100000000000000000000", "--db", db), "'--best'"),
        "long db (reading)": (("runs", "list", "--db", long_db), "characters): File name too long"),
        "long db (learn)": (("learn", str(small_function), "--db", long_db), "characters): File name too long"),
    }[case]
    code, _, err = run_cli(*args)
    assert code == 2 and says in err.strip().splitlines()[-1] and "Traceback" not in err, err


@pytest.mark.parametrize("option", ["--name", "--group", "rename", "tag"])
def test_control_characters_and_huge_names_are_refused(run_cli, small_function, db, option):
    assert run_cli("learn", str(small_function), "--rollouts", "2", "--db", db)[0] == 0
    for name in ("a\nb\x1b[31m", "a\x00b", "x" * 1_000_000):
        args = {"--name": ("learn", str(small_function), "--name", name),
                "--group": ("compare", str(small_function), "--seeds", "1", "--group", name),
                "rename": ("runs", "rename", "1", name),
                "tag": ("runs", "tag", "1", f"note={name}")}[option]
        code, _, err = run_cli(*args, "--db", db)
        assert code == 2 and ("control character" in err or "characters, got" in err), err
        assert len(err) < 500  # one line, not the name
    assert [r.name for r in runs_in(db)] == ["function-1"]


def test_an_experiment_name_with_a_control_character_is_refused(run_cli, small_function, db):
    small_function.write_text('name = "a\\u0000b"\n' + small_function.read_text().split("\n", 3)[3])
    code, _, err = run_cli("learn", str(small_function), "--db", db)
    assert code == 2 and "name: Value error, has the control character" in err, err


def test_an_empty_task_table_takes_the_default_task_and_one_without_kind_names_the_kinds(run_cli, tmp_path, db):
    empty = tmp_path / "empty-task.toml"
    empty.write_text("[learner]\nn_iter = 3\n[schedule]\n[task]\n")
    code, out, err = run_cli("learn", str(empty), "--db", db, "--json")
    assert code == 0 and '"task": "function"' in out, err
    kindless = tmp_path / "kindless.toml"
    kindless.write_text("[learner]\n[schedule]\n[task]\nk = 2.0\n")
    code, _, err = run_cli("learn", str(kindless), "--db", db)
    assert code == 2 and "task.kind: missing; give one of function, obstacles, walking, python, gymnasium" in err, err
