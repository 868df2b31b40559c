"""Outputs for scripts and logs: plain tables, --format, CSV cells, --version, completion,
progress lines off a terminal, help and messages that keep their square brackets, and
unwritable --out paths."""

import csv
import io
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import typer

from evopolctl.cli import app
from tests.cli.conftest import RUNS, cli


def learn_json(run_cli, file, db, *extra):
    code, out, err = run_cli("learn", str(file), "--db", db, "--json", *extra)
    assert code == 0, err
    return json.loads(out)


# -- tables and formats ---------------------------------------------------------------------

def test_tables_are_plain_and_whole_when_stdout_is_not_a_terminal(run_cli, small_function, db, monkeypatch):
    monkeypatch.setenv("COLUMNS", "40")
    long_name = "a-run-name-" + "x" * 120
    learn_json(run_cli, small_function, db, "--name", long_name)
    for args in (("runs", "list"), ("runs", "show", "1"), ("rollouts", "list", "1")):
        code, out, _ = run_cli(*args, "--db", db)
        assert code == 0 and not re.search("[\u2500-\u257f]", out), out  # no box drawing
        assert "\u2026" not in out  # nothing cut with an ellipsis
        assert all(line == line.rstrip() for line in out.splitlines())
    assert long_name in run_cli("runs", "list", "--db", db)[1].splitlines()[1].split()


@pytest.mark.parametrize("listing", [("runs", "list"), ("rollouts", "list", "1")])
def test_listings_take_format_table_json_csv_and_json_still_works(run_cli, small_function, db, listing):
    learn_json(run_cli, small_function, db)
    _, as_json, _ = run_cli(*listing, "--db", db, "--json")
    _, as_format_json, _ = run_cli(*listing, "--db", db, "--format", "json")
    assert json.loads(as_json) == json.loads(as_format_json)
    docs = json.loads(as_json)
    code, out, _ = run_cli(*listing, "--db", db, "--format", "csv")
    rows = list(csv.DictReader(io.StringIO(out)))
    assert code == 0 and len(rows) == len(docs) and list(rows[0]) == list(docs[0])
    code, _, err = run_cli(*listing, "--db", db, "--format", "csv", "--json")
    assert code == 2 and "--json and --format csv disagree" in err


def test_csv_export_writes_nested_metrics_as_json_and_booleans_as_true_false(run_cli, db, tmp_path):
    text = (RUNS / "obstacles.toml").read_text()
    small = tmp_path / "obstacles-small.toml"
    small.write_text(re.sub(r"n_iter = \d+", "n_iter = 5", text))
    learn_json(run_cli, small, db)
    from evopolctl.store.store import RolloutStore

    # a nested metric, as the walking task's energy_by_joint: stored, then exported
    with RolloutStore(db) as store:
        from evopolctl.store.domain import RolloutRecord
        import numpy as np

        store.create_run(name="nested", task="function", config={}, config_hash="h", seed=0)
        store.record(2, RolloutRecord(index=0, iteration=0, resolution=2, knots=np.zeros(2), reward=0.5,
                                      metrics={"by_joint": {"knee": 1.5}, "flag": True}, noiseless=True), {})
    for run, check in (("1", "metric_distance"), ("nested", "metric_by_joint")):
        out = tmp_path / f"{run}.csv"
        code, _, err = run_cli("export", run, "--out", str(out), "--db", db)
        assert code == 0, err
        rows = list(csv.DictReader(out.open()))
        assert rows[0]["noiseless"] in ("true", "false") and rows[-1]["noiseless"] == "true"
        assert check in rows[0]
    nested = list(csv.DictReader((tmp_path / "nested.csv").open()))[0]
    assert json.loads(nested["metric_by_joint"]) == {"knee": 1.5} and nested["metric_flag"] == "true"


@pytest.mark.slow
def test_version_and_shell_completion():
    import evopolctl

    assert cli("--version").stdout.strip() == f"evopolctl {evopolctl.__version__}"
    script = str(Path(sys.executable).with_name("evopolctl"))  # the console script, as a user calls it
    # the script for bash, named explicitly: --show-completion guesses the shell from the process
    # tree, which a test runner's may not show
    shown = subprocess.run([script], capture_output=True, text=True, timeout=60,
                           env={**os.environ, "_EVOPOLCTL_COMPLETE": "source_bash"})
    assert "_EVOPOLCTL_COMPLETE=complete_bash" in shown.stdout and "complete -o default" in shown.stdout
    # the completion itself: what bash gets for `evopolctl ru<TAB>` and `evopolctl runs l<TAB>`
    for words, cword, expected in (("evopolctl ru", "1", "runs"), ("evopolctl runs l", "2", "list")):
        done = subprocess.run([script], capture_output=True, text=True, timeout=60, env={
            **os.environ, "_EVOPOLCTL_COMPLETE": "complete_bash", "COMP_WORDS": words, "COMP_CWORD": cword})
        assert expected in done.stdout.split(), done


# -- progress off a terminal ----------------------------------------------------------------

@pytest.mark.slow
def test_learn_prints_progress_lines_and_a_summary_in_the_tasks_units_when_stderr_is_a_file(db, tmp_path):
    exp = tmp_path / "walking.toml"
    exp.write_text((RUNS / "walking-short.toml").read_text().replace("n_iter = 7 ", "n_iter = 3 ", 1))
    proc = cli("learn", str(exp), "--db", db, env={"EVOPOL_PROGRESS_EVERY": "0"})
    lines = proc.stderr.splitlines()
    progress = [line for line in lines if line.startswith("run 1: ")]
    assert len(progress) == 4, proc.stderr  # one per rollout at EVOPOL_PROGRESS_EVERY=0
    assert re.match(r"run 1: 4/4 rollouts, knots \d+, best energy [\d.]+ J per cycle at rollout \d "
                    r"\([-\d.]+ % below the initial gait's [\d.]+\), elapsed \d:\d\d:\d\d, about 0:00:00 left$",
                    progress[-1]), progress[-1]
    summary = [line for line in lines if line.startswith("run 1 (")]
    assert len(summary) == 1 and "finished, 4 rollouts" in summary[0] and "J per cycle" in summary[0]
    assert lines[-1] == f"next: evopolctl report 1 --db {db}"


@pytest.mark.slow
def test_progress_lines_are_spaced_by_the_interval(small_function, db):
    quiet = cli("learn", str(small_function), "--db", db, env={"EVOPOL_PROGRESS_EVERY": "3600"})
    assert not [line for line in quiet.stderr.splitlines() if line.startswith("run 1: ")]
    assert "next: evopolctl report 1" in quiet.stderr  # the summary comes whatever the interval
    bad = cli("learn", str(small_function), "--db", db, env={"EVOPOL_PROGRESS_EVERY": "soon"}, check=2)
    assert "EVOPOL_PROGRESS_EVERY='soon'" in bad.stderr


# -- square brackets ------------------------------------------------------------------------

def _commands(group, path: tuple[str, ...] = ()):
    """Every (sub)command of a click group, with its path of names."""
    for name, command in group.commands.items():
        yield (*path, name), command
        if hasattr(command, "commands"):  # a group (typer's own click)
            yield from _commands(command, (*path, name))


def _squeeze(text: str) -> str:
    # Help is wrapped to the terminal, even inside long words: compare without whitespace.
    return "".join(text.split())


def test_every_commands_help_shows_its_texts_with_their_brackets():
    from typer.testing import CliRunner

    runner = CliRunner()
    top = typer.main.get_command(app)  # lazy: a command is loaded when asked for (evopolctl/cli.py)
    top.commands.update({name: top.get_command(None, name) for name in top.list_commands(None)})
    commands = list(_commands(top))
    assert len(commands) > 20
    for path, command in commands:
        shown = runner.invoke(app, [*path, "--help"], prog_name="evopolctl")
        assert shown.exit_code == 0, path
        text = _squeeze(shown.output)
        for param in command.params:
            if getattr(param, "help", None):  # every option's help, whole: no bracket eaten as markup
                assert _squeeze(param.help) in text, (path, param.name)
        assert _squeeze((command.help or "").split("\n\n")[0]) in text, path
    assert "[default: the file's seed]" in runner.invoke(app, ["learn", "--help"]).output
    assert "whose [sim] table" in runner.invoke(app, ["robot", "emulate", "--help"]).output


@pytest.mark.slow
def test_messages_keep_square_brackets_install_hints_run_names_and_reasons(small_function, db):
    learned = cli("learn", str(small_function), "--db", db, "--name", "[bold]mine[/bold]")
    assert "run 1 ([bold]mine[/bold])" in learned.stderr
    assert "[bold]mine[/bold]" in cli("runs", "list", "--db", db).stdout
    bad = cli("runs", "show", "[red]x[/red]", "--db", db, check=2)
    assert "no run named '[red]x[/red]'" in bad.stderr
    import numpy as np

    from evopolctl.store.domain import RolloutRecord, RolloutStatus
    from evopolctl.store.store import RolloutStore

    with RolloutStore(db) as store:  # an abort reason with brackets, as a bridge may send one
        run = store.create_run(name="aborted", task="walking", config={}, config_hash="h", seed=0)
        store.record(run.run_id, RolloutRecord(index=0, iteration=0, resolution=2, knots=np.zeros(2), reward=float("nan"),
                                               status=RolloutStatus.ABORTED, reason="e-stop [bridge] at 3.2 s"), {})
    assert "e-stop [bridge] at 3.2 s" in cli("rollouts", "list", "aborted", "--db", db).stdout


# -- unwritable --out -----------------------------------------------------------------------

def _out_commands(db, tmp_path):
    """Every command that takes --out (or another output path), with its other arguments."""
    return {
        "export": ("export", "1", "--db", db, "--out"),
        "rollouts traces": ("rollouts", "traces", "1", "0", "--db", db, "--out"),
        "report": ("report", "1", "--db", db, "--out"),
        "report --all": ("report", "--all", "--db", db, "--out"),
        "schema": ("schema", "--out"),
        "gait plan": ("gait", "plan", str(RUNS / "gait.toml"), "--out"),
        "gait plan --plot": ("gait", "plan", str(RUNS / "gait.toml"), "--out", str(tmp_path / "g.npz"), "--plot"),
        "sim run": ("sim", "run", str(RUNS / "sim.toml"), "--out"),
    }


def test_every_output_path_that_cannot_be_written_is_bad_input(run_cli, small_function, db, tmp_path):
    learn_json(run_cli, small_function, db)
    a_file = tmp_path / "file"
    a_file.write_text("")
    commands = _out_commands(db, tmp_path)
    root = typer.main.get_command(app)
    with_out = {" ".join(p) for p, c in _commands(root) if any("--out" in getattr(x, "opts", ()) for x in c.params)}
    assert with_out <= {k.replace(" --all", "").replace(" --plot", "") for k in commands}  # none forgotten
    for what, args in commands.items():
        target = "x.npz" if what in ("rollouts traces", "gait plan", "sim run") else "x.csv"
        for bad in (f"/proc/{target}", str(a_file / target)):
            code, _, err = run_cli(*args, bad)  # in this process: a traceback would fail the test
            assert code == 2 and f"{bad}: cannot write" in err, (what, bad, err)
    code, _, err = run_cli("export", "1", "--db", db, "--out", str(tmp_path))
    assert code == 2 and "is a folder" in err


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_folder_is_bad_input(small_function, db, tmp_path):
    cli("learn", str(small_function), "--db", db)
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o555)
    proc = cli("export", "1", "--db", db, "--out", str(locked / "x.csv"), check=2)
    assert "Permission denied" in proc.stderr
