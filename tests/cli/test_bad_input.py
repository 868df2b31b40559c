"""Bad input: a clear message naming what is wrong, exit code 2, and no partial run left."""

import sqlite3
from pathlib import Path

import pytest

from evopolctl.store.store import RolloutStore


def write(tmp_path, text: str):
    path = tmp_path / "exp.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("text, needle", [
    ("[learner]\nsigmaa = 3\n", "learner.sigmaa: unknown field"),
    ("[learner]\nsigma = 0\n", "learner.sigma"),
    ("[learner]\nvariance = -0.1\n", "learner.variance"),
    ("[schedule]\nknots_from = 10\nknots_to = 5\n", "knots_from (10) must not exceed knots_to (5)"),
    ("[task]\nkind = \"function\"\nk = \"big\"\n", "task.k"),
    ("[task]\nkind = \"juggling\"\n", "task"),
    ("colour = 1\n", "colour: unknown field"),
    ("[learner\n", "not valid TOML"),
])
def test_bad_experiment_files_name_the_field_and_leave_no_run(run_cli, tmp_path, db, text, needle):
    code, out, err = run_cli("learn", str(write(tmp_path, text)), "--db", db)
    assert code == 2
    assert needle in err
    assert not (tmp_path / "store.db").exists() or RolloutStore(db).list_runs() == []


def test_missing_experiment_file(run_cli, tmp_path, db):
    code, _, err = run_cli("learn", str(tmp_path / "nope.toml"), "--db", db)
    assert code == 2 and "no such file" in err


def test_a_run_that_does_not_exist(run_cli, small_function, db):
    run_cli("learn", str(small_function), "--db", db)
    for args in (("runs", "show", "99"), ("resume", "99"), ("rollouts", "list", "nosuchrun"), ("report", "99")):
        code, _, err = run_cli(*args, "--db", db)
        assert code == 2, args
        assert "99" in err or "nosuchrun" in err


def test_a_rollout_that_does_not_exist(run_cli, small_function, db):
    run_cli("learn", str(small_function), "--db", db)
    code, _, err = run_cli("rollouts", "show", "1", "500", "--db", db)
    assert code == 2 and "500" in err


def test_a_db_path_that_is_not_a_database(run_cli, small_function, tmp_path):
    junk = tmp_path / "junk.db"
    junk.write_bytes(b"this is not sqlite" * 100)
    for args in (("learn", str(small_function)), ("runs", "list")):
        code, _, err = run_cli(*args, "--db", str(junk))
        assert code == 2 and "junk.db" in err
    assert junk.read_bytes() == b"this is not sqlite" * 100


def test_reading_commands_do_not_create_a_database(run_cli, tmp_path):
    code, _, err = run_cli("runs", "list", "--db", str(tmp_path / "absent.db"))
    assert code == 2 and not (tmp_path / "absent.db").exists()


def test_a_database_of_a_newer_schema(run_cli, small_function, db):
    run_cli("learn", str(small_function), "--db", db)
    with sqlite3.connect(db) as con:
        con.execute("UPDATE evopolctl_alembic_version SET version_num = '9999_future'")
    code, _, err = run_cli("runs", "list", "--db", db)
    assert code == 2 and "newer" in err


def test_env_var_names_the_database(run_cli, small_function, tmp_path, monkeypatch):
    monkeypatch.setenv("EVOPOL_DB", str(tmp_path / "env.db"))
    assert run_cli("learn", str(small_function))[0] == 0
    assert RolloutStore(str(tmp_path / "env.db")).list_runs()[0].n_rollouts == 21


def test_resume_of_a_finished_run_refuses(run_cli, small_function, db):
    run_cli("learn", str(small_function), "--db", db)
    code, _, err = run_cli("resume", "1", "--db", db)
    assert code == 2 and "finished" in err


def test_resume_after_the_experiment_file_changed_refuses(run_cli, small_function, db):
    run_cli("learn", str(small_function), "--db", db, "--rollouts", "3")
    small_function.write_text(small_function.read_text().replace("sigma = 3", "sigma = 4"))
    code, _, err = run_cli("resume", "1", "--db", db)
    assert code == 2 and "changed" in err
    assert RolloutStore(db).get_run(1).n_rollouts == 3


def test_bad_option_values_are_exit_2(run_cli, small_function, db):
    assert run_cli("learn", str(small_function), "--db", db, "--rollouts", "0")[0] == 2
    assert run_cli("compare", str(small_function), "--db", db, "--seeds", "0")[0] == 2


def test_a_ladder_must_rise(run_cli, tmp_path, db):
    text = ("[schedule]\nkind = \"ladder\"\nknots_from = 6\nknots_to = 20\n"
            "[[schedule.ladder]]\nknots = 5\nreward = 0.4\nby_iteration = 40\n")
    code, _, err = run_cli("learn", str(write(tmp_path, text)), "--db", db)
    assert code == 2 and "ladder knots must rise" in err


def test_a_robot_experiment_without_a_robot_is_bad_input_and_leaves_no_run(run_cli, tmp_path, db):
    from .conftest import RUNS

    code, _, err = run_cli("learn", str(RUNS / "walking-coman.toml"), "--db", db)
    assert code == 2 and "--robot tcp://HOST:PORT" in err
    assert not (tmp_path / "store.db").exists()


def test_robot_for_a_task_other_than_walking_is_bad_input(run_cli, small_function, db):
    code, _, err = run_cli("learn", str(small_function), "--robot", "tcp://127.0.0.1:1", "--db", db)
    assert code == 2 and "walking task only" in err


def test_a_cyclic_policy_with_too_few_knots_is_refused_before_any_run(run_cli, tmp_path, db):
    code, _, err = run_cli("learn", str(write(tmp_path, "[schedule]\nknots_from = 2\n[task]\nkind = \"walking\"\n")),
                           "--db", db)
    assert code == 2 and "at least 3 knots" in err
    assert not (tmp_path / "store.db").exists()


def test_compare_again_keeps_a_finished_group_and_refuses_another_file_for_it(run_cli, small_function, db, tmp_path):
    args = ("compare", str(small_function), "--seeds", "1", "--variants", "fixed", "--group", "G", "--db", db)
    assert run_cli(*args)[0] == 0
    before = RolloutStore(db).list_runs()
    assert run_cli(*args)[0] == 0  # nothing left to learn
    assert RolloutStore(db).list_runs() == before
    other = tmp_path / "other.toml"
    other.write_text(small_function.read_text().replace("variance = 0.01", "variance = 0.02"))
    code, _, err = run_cli("compare", str(other), "--seeds", "1", "--variants", "fixed", "--group", "G", "--db", db)
    assert code == 2 and "learned from another experiment" in err
    assert len(RolloutStore(db).list_runs()) == 1
    code, _, err = run_cli("compare", str(small_function), "--seeds", "1", "--workers", "2", "--address", "x",
                           "--group", "H", "--db", db)
    assert code == 2 and "--address" in err and len(RolloutStore(db).list_runs()) == 1


@pytest.mark.slow
def test_resume_under_another_controller_refuses_naming_both(run_cli, tmp_path, db):
    """A run is learned under one controller: every rollout records the one that ran it."""
    exp = tmp_path / "walking.toml"
    exp.write_text((Path(__file__).resolve().parents[2] / "runs" / "walking-short.toml").read_text())
    assert run_cli("learn", str(exp), "--db", db, "--rollouts", "2")[0] == 0
    store = RolloutStore(db)
    assert [r.metrics["execution"]["controller"] for r in store.rollouts(1)] == ["ideal", "ideal"]
    exp.write_text(exp.read_text().replace('energy_variant = "no_regeneration"',
                                           'energy_variant = "no_regeneration"\ncontroller = "coman"'))
    code, _, err = run_cli("resume", "1", "--db", db)
    assert code == 2
    assert "controller = 'ideal'" in err and "'coman'" in err
    assert store.get_run(1).n_rollouts == 2


def test_db_upgrade_of_a_missing_file_is_refused_unless_create(run_cli, tmp_path):
    path = tmp_path / "tpyo" / "evopol.db"
    code, _, err = run_cli("db", "upgrade", "--db", str(path))
    assert code == 2 and f"no database at {path}" in err and "--create" in err, err
    assert not path.parent.exists()  # neither the file nor its folder
    code, _, err = run_cli("db", "upgrade", "--db", str(path), "--create")
    assert code == 0 and path.exists(), err


def test_learn_and_compare_never_make_the_folder_of_a_mistyped_db(run_cli, small_function, tmp_path, monkeypatch):
    path = tmp_path / "tpyo" / "evopol.db"
    for command in (("learn",), ("compare", "--seeds", "1")):
        code, _, err = run_cli(command[0], str(small_function), *command[1:], "--db", str(path))
        assert code == 2 and f"there is no folder {path.parent}" in err, err
    monkeypatch.setenv("EVOPOL_DB", str(path))
    assert run_cli("learn", str(small_function))[0] == 2
    assert not path.parent.exists()
