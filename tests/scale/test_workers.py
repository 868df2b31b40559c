"""Results do not depend on the worker count or the backend; a killed worker loses nothing."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from evopolctl.comparison import run_comparison
from tests.cli.test_interrupts import wait_for_rollouts
from evopolctl.config import load_experiment
from evopolctl.loop import learn, start_run
from evopolctl.store.store import RolloutStore
from evopolctl.workers import Backend, PoolEvaluator

pytestmark = pytest.mark.exclusive  # wall-clock timing (heartbeats, stops within a second)

RUNS = Path(__file__).resolve().parents[2] / "runs"


def batched(tmp_path, batch_size=4, n_iter=12, name="function.toml"):
    text = (RUNS / name).read_text().replace("n_iter = 100", f"n_iter = {n_iter}")
    text = text.replace("[learner]\n", f"[learner]\nbatch_size = {batch_size}\n")
    path = tmp_path / f"batched-{name}"
    path.write_text(text)
    return path


def learned(db: str, file: Path, seed: int, workers: int, backend=Backend.LOCAL):
    experiment = load_experiment(file)
    with RolloutStore(db) as store:
        run = start_run(store, experiment, seed=seed)
        if workers == 1 and backend is Backend.LOCAL:
            learn(store, run)
        else:
            with PoolEvaluator(experiment, workers, backend, run_seed=seed) as evaluator:
                learn(store, run, evaluator=evaluator)
        return [(r.index, r.iteration, r.resolution, r.reward, r.knots.tolist()) for r in store.rollouts(run.run_id)]


def test_a_batch_run_has_the_rollouts_its_experiment_file_says(tmp_path):
    rollouts = learned(str(tmp_path / "a.db"), batched(tmp_path, batch_size=4, n_iter=12), 3, 1)
    assert len(rollouts) == (12 - 1) * 4 + 2
    assert [r[1] for r in rollouts[:6]] == [1, 2, 2, 2, 2, 3]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["function.toml", "obstacles.toml"])
def test_the_same_seed_gives_the_same_rollouts_with_1_2_and_4_workers(tmp_path, name):
    file = batched(tmp_path, name=name)
    results = [learned(str(tmp_path / f"w{w}.db"), file, 7, w) for w in (1, 2, 4)]
    assert results[0] == results[1] == results[2]


@pytest.mark.slow
def test_the_same_seed_gives_the_same_rollouts_on_ray(tmp_path):
    pytest.importorskip("ray")
    file = batched(tmp_path, n_iter=6)
    assert learned(str(tmp_path / "local.db"), file, 2, 1) == learned(str(tmp_path / "ray.db"), file, 2, 2, Backend.RAY)


def compared(db: str, file: Path, workers: int, backend=Backend.LOCAL) -> dict:
    with RolloutStore(db) as store:
        doc = run_comparison(store, load_experiment(file), seeds=3, workers=workers, backend=backend, group="g",
                             variants=("fixed", "evolving", "cma"))
        return {v: (e["runs"], e["mean"], e["final_mean"]) for v, e in doc["variants"].items()}


@pytest.mark.slow
def test_compare_gives_the_same_runs_with_1_and_2_workers(tmp_path):
    file = batched(tmp_path, batch_size=1, n_iter=15)
    assert compared(str(tmp_path / "c1.db"), file, 1) == compared(str(tmp_path / "c2.db"), file, 2)


@pytest.mark.slow
def test_compare_gives_the_same_runs_on_ray(tmp_path):
    pytest.importorskip("ray")
    file = batched(tmp_path, batch_size=1, n_iter=10)
    assert compared(str(tmp_path / "c1.db"), file, 1) == compared(str(tmp_path / "r.db"), file, 2, Backend.RAY)


def workers_of(pid: int) -> list[int]:
    """The worker processes of ``pid``: its forkserver's children (or its own children, but
    its resource tracker, where workers are forked from it)."""
    found = []
    for child in children(pid):
        if "forkserver" in cmdline(child):
            found += children(child)
        elif "resource_tracker" not in cmdline(child):
            found.append(child)
    return found


def children(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except (FileNotFoundError, ProcessLookupError):  # it exited (and was reaped) after the kill(0) above: ENOENT or ESRCH
        return False
    return state != "Z"  # a zombie has exited


def wait_gone(pids: list[int], timeout: float) -> float:
    """Seconds until every pid has exited (AssertionError after ``timeout``)."""
    t0 = time.monotonic()
    while any(alive(p) for p in pids):
        assert time.monotonic() - t0 < timeout, f"still alive after {timeout} s: {[p for p in pids if alive(p)]}"
        time.sleep(0.01)
    return time.monotonic() - t0


def start(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "evopolctl.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def started_workers(proc: subprocess.Popen, n: int) -> list[int]:
    deadline = time.monotonic() + 60
    while len(found := workers_of(proc.pid)) < n:
        assert time.monotonic() < deadline and proc.poll() is None, "the workers did not start"
        time.sleep(0.05)
    return found


def stored(db: str) -> dict[int, tuple[str, list[int]]]:
    """Per run: its status and the indices of its stored rollouts."""
    with RolloutStore(db, create=False) as store:
        return {run.run_id: (run.status.value, [r.index for r in store.rollouts(run.run_id)])
                for run in store.list_runs()}


def contiguous(runs: dict) -> bool:
    return all(indices == list(range(len(indices))) for _, indices in runs.values())


LONG = {"batch_size": 2, "n_iter": 3000}


def learning_on_two_workers(tmp_path, command: str, db: str) -> tuple[subprocess.Popen, list[int]]:
    """``learn`` (or a one-seed ``compare``) of a long experiment-1 run on 2 workers, once 30
    rollouts are stored: the process and its workers."""
    extra = ["--seeds", "1"] if command == "compare" else []
    proc = start(command, str(batched(tmp_path, **LONG)), "--db", db, "--workers", "2", *extra)
    workers = started_workers(proc, 2)
    wait_for_rollouts(db, 30)
    return proc, workers


@pytest.mark.slow
@pytest.mark.parametrize("command", ["learn", "compare"])
def test_ctrl_c_stops_every_worker_within_a_second_keeps_what_finished_and_exits_130(tmp_path, command):
    db = str(tmp_path / "c.db")
    proc, workers = learning_on_two_workers(tmp_path, command, db)
    proc.send_signal(signal.SIGINT)  # the parent only, as `kill -INT`; a terminal's Ctrl-C reaches the workers too
    waited = wait_gone(workers, 5.0)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert waited < 1.0 + 0.5  # a second, and some slack for a shared machine
    assert "Traceback" not in err
    assert ("evopolctl resume 1" if command == "learn" else "evopolctl compare") in err
    runs = stored(db)
    assert contiguous(runs) and all(status == "interrupted" for status, _ in runs.values())
    assert stored(db) == runs  # nothing writes after the command has exited


@pytest.mark.slow
@pytest.mark.parametrize("command", ["learn", "compare"])
def test_workers_die_with_a_sigkilled_parent_and_write_nothing_after(tmp_path, command):
    db = str(tmp_path / "k.db")
    proc, workers = learning_on_two_workers(tmp_path, command, db)
    proc.kill()
    proc.wait(timeout=10)
    wait_gone(workers, 2.0)
    runs = stored(db)
    time.sleep(0.5)
    assert stored(db) == runs and contiguous(runs)
    assert all(status == "interrupted" for status, _ in runs.values())  # the dead holder blocks nobody


@pytest.mark.slow
def test_killing_a_worker_finishes_its_batch_stores_it_and_leaves_the_run_resumable(tmp_path):
    # Walking rollouts take long enough that both workers are mid-rollout of batch [1, 2] when one is killed.
    file = batched(tmp_path, batch_size=2, n_iter=7, name="walking-short.toml")
    db = str(tmp_path / "w.db")
    proc = start("learn", str(file), "--db", db, "--workers", "2")
    workers = started_workers(proc, 2)
    wait_for_rollouts(db, 1)
    time.sleep(0.2)
    os.kill(workers[-1], signal.SIGKILL)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1
    assert "Traceback" not in err and "BrokenProcessPool" not in err
    assert err.strip().splitlines()[-1].startswith("stopped: worker ")
    assert "evopolctl resume 1" in err.strip().splitlines()[-1]
    (status, indices), = stored(db).values()
    # The killed worker's rollout was run again by the other: the batch it was in is stored
    # whole (rollout 0, then batches of 2), whichever batch the kill fell in.
    assert status == "interrupted" and indices == list(range(len(indices)))
    assert len(indices) >= 3 and len(indices) % 2 == 1
    assert cli_code("resume", "1", "--db", db, "--workers", "2", "--rollouts", "2") == 0
    with RolloutStore(db, create=False) as store:
        assert store.get_run(1).n_rollouts == len(indices) + 2


@pytest.mark.slow
def test_killing_a_worker_of_a_comparison_prints_one_line_and_leaves_its_runs_resumable(tmp_path):
    file, db = batched(tmp_path, **LONG), str(tmp_path / "k.db")
    proc = start("compare", str(file), "--db", db, "--workers", "2", "--seeds", "1", "--group", "g")
    workers = started_workers(proc, 2)
    wait_for_rollouts(db, 30)
    os.kill(workers[0], signal.SIGKILL)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 1
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert last.startswith("stopped: worker ") and "evopolctl compare" in last and "--group g" in last
    runs = stored(db)
    assert contiguous(runs) and sorted(status for status, _ in runs.values()) == ["interrupted", "interrupted"]


def cli_code(*args: str) -> int:
    return subprocess.run([sys.executable, "-m", "evopolctl.cli", *args], capture_output=True, text=True,
                          timeout=300).returncode


def descendants(pid: int) -> list[int]:
    return [d for c in children(pid) for d in (c, *descendants(c))]


def ray_processes() -> set[int]:
    """Processes of this machine that Ray named ``ray::...``."""
    return {int(p.name) for p in Path("/proc").iterdir() if p.name.isdigit() and cmdline(int(p.name)).startswith("ray::")}


@pytest.mark.slow
def test_ray_workers_die_with_a_sigkilled_driver_and_write_nothing_after(tmp_path):
    pytest.importorskip("ray")
    before = ray_processes()
    file, db = batched(tmp_path, **LONG), str(tmp_path / "r.db")
    proc = start("compare", str(file), "--db", db, "--workers", "2", "--seeds", "1", "--backend", "ray")
    wait_for_rollouts(db, 30, timeout=120)
    processes = descendants(proc.pid)
    try:
        proc.kill()
        proc.wait(timeout=10)
        wait_gone([p for p in processes if "Agent" not in cmdline(p)], 30.0)  # the raylet, the GCS, the actors
        runs = stored(db)
        time.sleep(0.5)
        assert stored(db) == runs and contiguous(runs)
    finally:
        # Ray's dashboard and runtime-env agents outlive a killed driver (idle, touching no
        # store, deaf to SIGTERM): end the ones this test made.
        for p in ray_processes() - before:
            if "Agent" in cmdline(p):
                os.kill(p, signal.SIGKILL)


def cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except (FileNotFoundError, ProcessLookupError, PermissionError):
        return ""


def test_workers_that_stored_traces_end_cleanly_and_leave_no_semaphore_behind(tmp_path):
    """Encoding traces (numcodecs' Blosc) makes a multiprocessing semaphore in each worker; a
    worker that ends by returning releases it, where os._exit left it to the resource
    tracker's "leaked semaphore objects" warning at the command's end."""
    reach = Path(__file__).resolve().parents[2] / "examples" / "reach-task"
    exp = tmp_path / "reach.toml"
    exp.write_text((reach / "reach.toml").read_text().replace('entry = "reach"', 'entry = "evopolctl_reach:make_task"')
                   .replace("n_iter = 30", "n_iter = 4"))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(reach), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run([sys.executable, "-m", "evopolctl.cli", "compare", str(exp), "--seeds", "2", "--workers", "2",
                           "--db", str(tmp_path / "c.db")], capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr
    assert "leaked" not in proc.stderr and "Warning" not in proc.stderr, proc.stderr
    with RolloutStore(str(tmp_path / "c.db"), create=False) as store:
        assert all(store.traces(r.run_id, 0) for r in store.list_runs())  # the workers did encode traces


HOLDER = '''
import threading, time

def hold():  # a task's own code that starts a thread and never ends it
    threading.Thread(target=time.sleep, args=(3600,), daemon=False).start()

def one():
    yield 1
'''

PARENT = '''
import os, signal, sys
import holder
from evopolctl.workers import LocalPool
pool = LocalPool(1, holder.hold)
pool.submit("k", holder.one)
print(pool.next().value, pool._workers[0].process.pid, flush=True)
os.kill(os.getpid(), signal.SIGKILL)
'''


@pytest.mark.exclusive
def test_an_idle_worker_whose_parent_was_killed_ends_though_a_thread_of_its_task_lives(tmp_path):
    (tmp_path / "holder.py").write_text(HOLDER)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run([sys.executable, "-c", PARENT], capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    value, pid = proc.stdout.split()
    assert value == "1"
    assert wait_gone([int(pid)], 5.0) < 2.0
