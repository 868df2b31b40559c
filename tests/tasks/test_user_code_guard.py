"""User code cannot take the process down: whatever it raises (SystemExit, GeneratorExit),
os._exit, sleeping or spinning past task.timeout, printing on stdout; and resume notices a
changed module that no package installed."""

import json
import subprocess
import sys

import pytest

from evopolctl.store.store import RolloutStore

from .test_python_tasks import experiment

pytestmark = pytest.mark.slow

#: A task whose evaluate (or entry) misbehaves as [task.params] mode says.
EVIL = '''
import os
import sys
import time

from toy import Toy


def make(mode="", **params):
    if mode == "factory-exit":
        sys.exit(0)
    if mode == "factory-sleep":
        time.sleep(60)
    return Evil(mode, **params)


class Evil(Toy):
    def __init__(self, mode, **params):
        super().__init__(**params)
        self.mode = mode

    def evaluate(self, policies, seed=None):
        if self.mode == "exit-0":
            sys.exit(0)
        if self.mode == "exit-3":
            sys.exit(3)
        if self.mode == "generator-exit":
            raise GeneratorExit
        if self.mode == "os-exit":
            os._exit(0)
        if self.mode == "sleep":
            time.sleep(60)
        if self.mode == "spin":
            while True:
                try:
                    pass
                except Exception:  # code that swallows everything it can
                    pass
        if self.mode == "print":
            print("HELLO")
        return super().evaluate(policies, seed)
'''


@pytest.fixture
def evil(site):
    """Modules in ``site`` that no package installed: ``evil``, and two that misbehave on import."""
    (site / "evil.py").write_text(EVIL)
    (site / "exits_on_import.py").write_text("import sys\nsys.exit(0)\ndef make(): pass\n")
    (site / "sleeps_on_import.py").write_text("import time\ntime.sleep(60)\ndef make(): pass\n")
    yield site
    for module in ("evil", "exits_on_import", "sleeps_on_import"):
        sys.modules.pop(module, None)


def run(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    """The CLI in a subprocess, with a deadline that the old code (which hung) missed."""
    return subprocess.run([sys.executable, "-m", "evopolctl.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.parametrize("mode, says", [("exit-0", "SystemExit: 0"), ("exit-3", "SystemExit: 3"),
                                        ("generator-exit", "GeneratorExit"),
                                        ("os-exit", "TaskExited: called os._exit(0)")])
def test_systemexit_generatorexit_and_os_exit_in_evaluate_are_failed_rollouts(evil, tmp_path, mode, says):
    db = str(tmp_path / "s.db")
    done = run("learn", str(experiment(tmp_path, entry="evil:make", params=f'mode = "{mode}"',
                                       extra="max_failures = 2")), "--db", db)
    assert done.returncode == 2, done.stderr
    assert "2 rollouts failed in the task's code" in done.stderr and says in done.stderr, done.stderr
    assert "Traceback" not in done.stderr
    with RolloutStore(db, create=False) as store:
        assert store.get_run(1).status.value == "failed"
        assert [says in r.reason for r in store.rollouts(1)] == [True, True]


@pytest.mark.parametrize("entry, says", [("exits_on_import:make", "cannot import 'exits_on_import': SystemExit: 0"),
                                         ("evil:make", "raised: SystemExit: 0")])
def test_systemexit_at_import_or_in_the_entry_is_bad_input_and_leaves_no_run(evil, tmp_path, entry, says):
    db = str(tmp_path / "s.db")
    done = run("learn", str(experiment(tmp_path, entry=entry, params='mode = "factory-exit"')), "--db", db)
    assert done.returncode == 2 and says in done.stderr, done.stderr
    with RolloutStore(db) as store:
        assert store.list_runs() == []


@pytest.mark.parametrize("mode, workers", [("sleep", "1"), ("spin", "1"), ("sleep", "2")])
def test_an_evaluate_past_task_timeout_fails_its_rollout_and_max_failures_stops_the_run(evil, tmp_path, mode,
                                                                                       workers):
    db = str(tmp_path / "s.db")
    done = run("learn", str(experiment(tmp_path, entry="evil:make", params=f'mode = "{mode}"',
                                       extra="max_failures = 2\ntimeout = 0.5")), "--db", db, "--workers", workers)
    assert done.returncode == 2, done.stderr
    assert "took more than 0.5 s (task.timeout)" in done.stderr, done.stderr
    with RolloutStore(db, create=False) as store:
        assert [r.status.value for r in store.rollouts(1)] == ["failed", "failed"]


@pytest.mark.parametrize("entry", ["sleeps_on_import:make", "evil:make"])
def test_an_import_or_entry_past_task_timeout_is_bad_input(evil, tmp_path, entry):
    done = run("learn", str(experiment(tmp_path, entry=entry, params='mode = "factory-sleep"', extra="timeout = 0.5")),
               "--db", str(tmp_path / "s.db"), timeout=60)
    assert done.returncode == 2 and "took more than 0.5 s (task.timeout)" in done.stderr, done.stderr


def test_what_user_code_prints_goes_to_stderr_and_json_stays_json(evil, tmp_path):
    done = run("learn", str(experiment(tmp_path, entry="evil:make", params='mode = "print"', n_iter=2)),
               "--db", str(tmp_path / "s.db"), "--json")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["status"] == "finished" and "HELLO" in done.stderr


def test_resume_refuses_a_changed_module_that_no_package_installed_unless_allowed(evil, tmp_path):
    db = str(tmp_path / "s.db")
    assert run("learn", str(experiment(tmp_path, entry="evil:make")), "--db", db, "--rollouts", "3").returncode == 0
    (evil / "evil.py").write_text(EVIL.replace("return super().evaluate", "return 0.5 + 0 * super().evaluate"))
    refused = run("resume", "1", "--db", db)
    assert refused.returncode == 2 and "source sha256" in refused.stderr and "--allow-changed-task" in refused.stderr, \
        refused.stderr
    allowed = run("resume", "1", "--db", db, "--allow-changed-task")
    assert allowed.returncode == 0, allowed.stderr
    with RolloutStore(db, create=False) as store:
        (change,) = store.get_run(1).config["task_changes"]
        assert change["from"]["source_hash"] != change["to"]["source_hash"]


def test_a_gymnasium_render_mode_that_opens_a_window_is_refused(tmp_path):
    path = tmp_path / "gym.toml"
    path.write_text('[learner]\n[schedule]\n[task]\nkind = "gymnasium"\nenv = "InvertedPendulum-v5"\n'
                    'env_kwargs = {render_mode = "human"}\n')
    done = run("learn", str(path), "--db", str(tmp_path / "s.db"))
    assert done.returncode == 2 and "task.env_kwargs" in done.stderr and "opens a window" in done.stderr, done.stderr


@pytest.mark.parametrize("steps", ["1e12", "1000000000000"])
def test_a_gymnasium_episode_length_beyond_the_bound_is_refused(tmp_path, steps):
    path = tmp_path / "gym.toml"
    path.write_text(f'[learner]\n[schedule]\n[task]\nkind = "gymnasium"\nenv = "InvertedPendulum-v5"\nsteps = {steps}\n')
    done = run("learn", str(path), "--db", str(tmp_path / "s.db"))
    assert done.returncode == 2 and "task.steps" in done.stderr and "Traceback" not in done.stderr, done.stderr
