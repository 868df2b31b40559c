"""Every report is stamped with what it was drawn from: `report --all` after `report RUN`, or
after itself, redraws nothing that is current; it shows progress per report and per figure."""

import os

import pytest

from tests.cli.conftest import cli


def mtimes(folder) -> dict[str, int]:
    """Every file of a report folder and when it was last written, ns."""
    return {p.name: p.stat().st_mtime_ns for p in sorted(folder.iterdir())}


@pytest.fixture
def two_runs(run_cli, small_function, db):
    for name in ("first", "second"):
        code, _, err = run_cli("learn", str(small_function), "--name", name, "--db", db)
        assert code == 0, err
    return db


def test_report_all_after_report_run_keeps_that_report_and_a_second_report_all_redraws_nothing(
        run_cli, two_runs, tmp_path, monkeypatch):
    monkeypatch.setenv("EVOPOL_PROGRESS_EVERY", "0")
    monkeypatch.chdir(tmp_path)  # the default folders: reports/RUN and reports
    code, _, err = run_cli("report", "first", "--db", two_runs)
    assert code == 0, err
    assert "report run 1: 0/1 reports, run 1: rewards.png" in err and "report run 1: 1/1 reports" in err
    drawn = mtimes(tmp_path / "reports" / "1")
    assert ".evopolctl-drawn-from" in drawn

    code, _, err = run_cli("report", "--all", "--db", two_runs)
    assert code == 0, err
    assert "run 1 (first): current" in err and "run 2 (second): drawn" in err
    # progress: one report to draw (run 1 is current), a line per figure, then per report
    assert "report --all: 0/1 reports, run 2: rollouts.png" in err and "report --all: 0/1 reports, run 2: rewards.png" in err
    assert "report --all: 1/1 reports, run 2: drawn" in err and "run 1: rewards.png" not in err
    assert mtimes(tmp_path / "reports" / "1") == drawn
    second = mtimes(tmp_path / "reports" / "2")

    code, _, err = run_cli("report", "--all", "--db", two_runs)
    assert err.count(": current") == 2 and ": drawn" not in err
    assert "report --all:" not in err  # nothing to draw: no progress line, no figure
    assert mtimes(tmp_path / "reports" / "1") == drawn and mtimes(tmp_path / "reports" / "2") == second


def test_a_report_drawn_without_its_video_is_current_only_for_another_without(run_cli, two_runs, tmp_path):
    out = tmp_path / "all"
    assert run_cli("report", "--all", "--no-video", "--out", str(out), "--db", two_runs)[0] == 0
    code, _, err = run_cli("report", "--all", "--no-video", "--out", str(out), "--db", two_runs)
    assert code == 0 and err.count(": current") == 2 and ": drawn" not in err
    code, _, err = run_cli("report", "--all", "--out", str(out), "--db", two_runs)
    assert code == 0 and err.count(": drawn") == 2


@pytest.mark.slow
def test_a_changed_run_is_redrawn_and_force_redraws_every_report(run_cli, two_runs, tmp_path):
    out = tmp_path / "all"
    assert run_cli("report", "--all", "--out", str(out), "--db", two_runs)[0] == 0
    run_cli("runs", "note", "second", "new springs", "--db", two_runs)  # the run changed: its report shows the note
    code, _, err = run_cli("report", "--all", "--out", str(out), "--db", two_runs)
    assert "run 1 (first): current" in err and "run 2 (second): drawn" in err
    assert "new springs" in (out / "2" / "index.html").read_text()
    code, _, err = run_cli("report", "--all", "--force", "--out", str(out), "--db", two_runs)
    assert code == 0 and err.count(": drawn") == 2
    code, _, err = run_cli("report", "first", "--force", "--db", two_runs)
    assert code == 2 and "--force goes with --all" in err


@pytest.mark.slow
def test_report_all_on_a_terminal_shows_a_bar_naming_each_figure(two_runs, tmp_path):
    proc = cli("report", "--all", "--out", str(tmp_path / "all"), "--db", two_runs,
               env={"TTY_COMPATIBLE": "1", "COLUMNS": "160", "TERM": os.environ.get("TERM", "xterm")})
    assert "report --all" in proc.stderr and "run 2: " in proc.stderr and "2/2" in proc.stderr
    assert "report --all: " not in proc.stderr  # a bar, not the plain lines
