"""kind = "python": entries, registered names, bad user code, resume and workers with user code."""

import csv
import json
import shutil

import pytest

import evopolctl
from evopolctl.errors import BadInput, ResumeRefused
from evopolctl.report.stamp import STAMP
from evopolctl.store.store import RolloutStore
from evopolctl.tasks.user import ERROR_KEY, TaskFailing

from tests.cli.conftest import cli


def experiment(tmp_path, entry="toy:make", params="", n_iter=8, extra="", batch_size=1):
    path = tmp_path / "toy.toml"
    path.write_text(f"""
[learner]
n_iter = {n_iter}
batch_size = {batch_size}
[schedule]
knots_from = 3
knots_to = 6
[task]
kind = "python"
entry = "{entry}"
{extra}
[task.params]
{params}
""")
    return path


def fingerprint(store, run_id):
    return [(r.index, r.status.value, r.reward, r.knots.tolist(), r.reason) for r in store.rollouts(run_id)]


@pytest.mark.slow
def test_an_entry_builds_its_task_from_task_params_and_the_run_stores_it_with_its_version(site, tmp_path):
    db = str(tmp_path / "s.db")
    cli("learn", str(experiment(tmp_path, params="target = 0.7")), "--db", db)
    with RolloutStore(db, create=False) as store:
        run = store.get_run(1)
        assert run.task == "python" and run.status.value == "finished"
        assert run.config["task"] == {"label": "toy:make", "entry": "toy:make", "distribution": "toy-tasks",
                                      "version": "1.0", "dims": 1, "cyclic": False,
                                      "source_hash": None}  # packaged: its version tells a change
        best = store.rollout(1, run.best_rollout)
        assert best.executor == "toy:make"  # executor_name defaults to the entry
        assert best.trace_names == ("t", "y")
        assert abs(store.traces(1, best.index)["y"].mean() - 0.7) < 0.2  # learned towards target = 0.7
    listed = json.loads(cli("rollouts", "list", "1", "--db", db, "--json").stdout)
    assert listed[0]["metrics"]["sse"] > listed[-1]["metrics"]["sse"] and listed[0]["traces"] == ["t", "y"]
    cli("export", "1", "--db", db, "--out", str(tmp_path / "r.csv"))
    rows = list(csv.DictReader(open(tmp_path / "r.csv")))
    assert len(rows) == 9 and float(rows[-1]["metric_sse"]) < float(rows[0]["metric_sse"])
    shown = json.loads(cli("runs", "show", "1", "--db", db, "--json").stdout)
    assert shown["task_source"]["version"] == "1.0"


def test_a_name_registered_in_the_entry_point_group_finds_the_task_of_its_package(site, tmp_path):
    with evopolctl.open_store(str(tmp_path / "s.db")) as store:
        run = evopolctl.learn(experiment(tmp_path, entry="toy"), db=store)
        assert run.config["task"]["entry"] == "toy" and run.config["task"]["distribution"] == "toy-tasks"
        assert run.n_rollouts == 9


@pytest.mark.slow
@pytest.mark.parametrize("entry, says", [
    ("fails_to_import:make", ["cannot import 'fails_to_import'", "ImportError: needs torch"]),
    ("no_such_module:make", ["cannot import 'no_such_module'", "ModuleNotFoundError"]),
    ("toy:nothing_here", ["'toy' has no attribute 'nothing_here'"]),
    ("toy:not_callable", ["is a int, not a callable"]),
    ("toy:broken", ["RuntimeError: no licence for the simulator"]),
    ("toy:not_a_task", ["built a object, which is not a task", "dims, cyclic, initial, evaluate"]),
    ("toy:WrongInitial", ["initial(3) returned shape (3, 3), not (1, 3)"]),
    ("toy-task", ["no installed package registers it", "(registered: ", "toy)"]),
])
def test_a_bad_entry_is_bad_input_naming_it_and_the_exception_and_leaves_no_run(site, tmp_path, entry, says):
    db = str(tmp_path / "s.db")
    proc = cli("learn", str(experiment(tmp_path, entry=entry)), "--db", db, check=2)
    assert entry in proc.stderr and all(s in proc.stderr for s in says), proc.stderr
    assert "Traceback" not in proc.stderr
    with RolloutStore(db) as store:
        # A bad initial policy is found when the learner starts: the run exists, failed, empty.
        assert [r.n_rollouts for r in store.list_runs()] == ([0] if "initial" in says[0] else [])


def test_an_exception_in_evaluate_stores_that_rollout_failed_with_its_reason_and_the_run_goes_on(site, tmp_path):
    with evopolctl.open_store(str(tmp_path / "s.db")) as store:
        run = evopolctl.learn(experiment(tmp_path, params="fail_at = [2, 5]"), db=store)
        assert run.status.value == "finished" and run.n_rollouts == 9
        rollouts = store.rollouts(run.run_id)
        failed = [r for r in rollouts if r.status.value == "failed"]
        assert [r.index for r in failed] == [2, 5]
        assert failed[0].reason == "toy:make: evaluate raised RuntimeError: the simulator crashed at call 2"
        assert failed[0].reward == 1e-30  # told with task.failure_reward
        error = failed[0].metrics[ERROR_KEY]
        assert error["type"] == "RuntimeError" and "Traceback" in error["traceback"] and "toy.py" in error["traceback"]


@pytest.mark.parametrize("returns, says", [('"fine"', "evaluate returned a str, not an Outcome or a reward"),
                                           ("-1.0", "evaluate returned reward -1.0 for an ok rollout")])
def test_an_evaluate_that_returns_no_outcome_or_a_reward_power_cannot_use_is_a_failed_rollout(site, tmp_path, returns,
                                                                                             says):
    with evopolctl.open_store(str(tmp_path / "s.db")) as store:
        with pytest.raises(TaskFailing):
            evopolctl.learn(experiment(tmp_path, params=f"returns = {returns}", extra="max_failures = 2"), db=store)
        assert [(r.status.value, says in r.reason) for r in store.rollouts(1)] == [("failed", True)] * 2


@pytest.mark.slow
def test_max_failures_stops_the_run_failed_exit_2_and_a_resume_keeps_counting(site, tmp_path):
    db = str(tmp_path / "s.db")
    exp = experiment(tmp_path, params="fail_every = true", extra="max_failures = 3")
    proc = cli("learn", str(exp), "--db", db, check=2)
    assert "3 rollouts failed in the task's code (task.max_failures = 3)" in proc.stderr
    assert "toy:make: evaluate raised RuntimeError" in proc.stderr
    with RolloutStore(db, create=False) as store:
        assert store.get_run(1).status.value == "failed" and store.get_run(1).n_rollouts == 3
    cli("resume", "1", "--db", db, check=2)  # the 4th failure is over the budget at once
    with RolloutStore(db, create=False) as store:
        assert store.get_run(1).n_rollouts == 4


@pytest.mark.slow
def test_resume_rebuilds_the_task_and_refuses_when_its_entry_no_longer_imports(site, tmp_path):
    db, whole = str(tmp_path / "s.db"), str(tmp_path / "whole.db")
    exp = experiment(tmp_path, params="noise = 0.1")
    cli("learn", str(exp), "--db", whole)
    cli("learn", str(exp), "--db", db, "--rollouts", "4")
    shutil.move(site / "toy.py", tmp_path / "toy.py")
    proc = cli("resume", "1", "--db", db, check=2)
    assert "run 1 (python-1) cannot be resumed" in proc.stderr and "cannot import 'toy'" in proc.stderr
    shutil.move(tmp_path / "toy.py", site / "toy.py")
    cli("resume", "1", "--db", db)
    with RolloutStore(db, create=False) as a, RolloutStore(whole, create=False) as b:
        assert fingerprint(a, 1) == fingerprint(b, 1)  # the seeded noise too: seeds come from the run


@pytest.mark.slow
def test_resume_refuses_a_changed_version_unless_allowed_and_records_the_change(site, tmp_path):
    db = str(tmp_path / "s.db")
    cli("learn", str(experiment(tmp_path)), "--db", db, "--rollouts", "3")
    (site / "toy_tasks-1.0.dist-info").rename(site / "toy_tasks-2.0.dist-info")
    (site / "toy_tasks-2.0.dist-info" / "METADATA").write_text("Metadata-Version: 2.1\nName: toy-tasks\nVersion: 2.0\n")
    proc = cli("resume", "1", "--db", db, check=2)
    assert "toy:make (toy-tasks 1.0)" in proc.stderr and "toy:make (toy-tasks 2.0)" in proc.stderr
    assert "--allow-changed-task" in proc.stderr
    cli("resume", "1", "--db", db, "--allow-changed-task")
    shown = json.loads(cli("runs", "show", "1", "--db", db, "--json").stdout)
    assert shown["status"] == "finished" and shown["task_source"]["version"] == "2.0"
    (change,) = shown["task_changes"]
    assert (change["from"]["version"], change["to"]["version"], change["at_rollout"]) == ("1.0", "2.0", 3)


@pytest.mark.slow
def test_workers_import_the_task_themselves_and_give_the_same_rollouts(site, tmp_path):
    exp = experiment(tmp_path, params="noise = 0.2", batch_size=3, n_iter=5)
    with evopolctl.open_store(str(tmp_path / "s.db")) as store:
        one = evopolctl.learn(exp, db=store, seed=7)
        two = evopolctl.learn(exp, db=store, seed=7, workers=2)
        cut = evopolctl.learn(exp, db=store, seed=7, workers=2, rollouts=5)
        cut = evopolctl.resume(cut.run_id, db=store)
        runs = [fingerprint(store, r.run_id) for r in (one, two, cut)]
        assert runs[0] == runs[1] == runs[2] and len(runs[0]) == 14
        seeds = [r.metrics["seed"] for r in store.rollouts(one.run_id)]
        assert len(set(seeds)) == len(seeds)  # each rollout its own seed


@pytest.mark.slow
def test_a_compare_of_a_registered_task_reports_its_generic_figures(site, tmp_path):
    db = str(tmp_path / "s.db")
    cli("compare", str(experiment(tmp_path, entry="toy")), "--seeds", "2", "--db", db, "--workers", "2")
    cli("report", "1", "--db", db, "--out", str(tmp_path / "rep"))
    made = sorted(p.name for p in (tmp_path / "rep").iterdir() if p.name != STAMP)  # the stamp is report --all's
    assert made == ["convergence.png", "index.html", "policies.png", "rewards.png", "summary.json", "traces.png"]
    summary = json.loads((tmp_path / "rep" / "summary.json").read_text())
    assert summary["task_source"]["entry"] == "toy" and set(summary["comparison"]) == {"fixed", "evolving"}


def test_a_bad_entry_through_the_library_is_bad_input_too(site, tmp_path):
    with evopolctl.open_store(str(tmp_path / "s.db")) as store, pytest.raises(BadInput, match="toy:broken"):
        evopolctl.learn(experiment(tmp_path, entry="toy:broken"), db=store)
    with evopolctl.open_store(str(tmp_path / "s.db")) as store:
        assert store.list_runs() == []
    assert issubclass(ResumeRefused, BadInput)


@pytest.mark.slow
def test_continuing_a_comparison_whose_task_changed_version_is_bad_input(site, tmp_path):
    db, exp = str(tmp_path / "s.db"), experiment(tmp_path, n_iter=4)
    cli("compare", str(exp), "--seeds", "1", "--group", "g", "--db", db)
    (site / "toy_tasks-1.0.dist-info").rename(site / "toy_tasks-1.1.dist-info")
    (site / "toy_tasks-1.1.dist-info" / "METADATA").write_text("Metadata-Version: 2.1\nName: toy-tasks\nVersion: 1.1\n")
    proc = cli("compare", str(exp), "--seeds", "2", "--group", "g", "--db", db, check=2)
    assert "toy:make (toy-tasks 1.0)" in proc.stderr and "toy:make (toy-tasks 1.1)" in proc.stderr
    assert "choose another --group" in proc.stderr
    with RolloutStore(db, create=False) as store:
        assert len(store.list_runs()) == 2  # nothing was added to the group
