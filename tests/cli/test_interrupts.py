"""Exact resume after SIGKILL at random moments (one inside a commit) and after Ctrl-C."""

import os
import random
import signal
import subprocess
import sys
import time

import pytest

from evopolctl.store.store import RolloutStore

from .conftest import RUNS, cli

pytestmark = [pytest.mark.slow, pytest.mark.exclusive]  # exclusive: wall-clock timing


def long_function(tmp_path, n_iter: int):
    text = (RUNS / "function.toml").read_text().replace("n_iter = 100", f"n_iter = {n_iter}")
    path = tmp_path / "function-long.toml"
    path.write_text(text)
    return path


def _as_from_a_terminal() -> None:
    # evopolctl keeps an inherited "ignore" of SIGTERM and SIGHUP (nohup's promise): a suite
    # run under nohup must still start its children as a terminal does
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_DFL)


def start(*args: str, env: dict | None = None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "evopolctl.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env={**os.environ, **(env or {})},
                            preexec_fn=_as_from_a_terminal)


def wait_for_rollouts(db: str, n: int, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if os.path.exists(db):
            try:
                with RolloutStore(db, create=False) as store:
                    runs = store.list_runs()
                    if runs and runs[0].n_rollouts >= n:
                        return
            except Exception:
                pass
        time.sleep(0.02)
    raise AssertionError(f"no {n} rollouts in {db} after {timeout} s")


def fingerprint(db: str) -> list[tuple[int, int, float, list]]:
    with RolloutStore(db, create=False) as store:
        return [(r.index, r.resolution, r.reward, r.knots.tolist()) for r in store.rollouts(1)]


def test_sigkill_at_random_moments_then_resume_gives_the_uninterrupted_run(tmp_path):
    exp = long_function(tmp_path, 1200)  # the kills below take a few hundred rollouts at most
    reference, killed = str(tmp_path / "ref.db"), str(tmp_path / "killed.db")
    cli("learn", str(exp), "--db", reference, "--seed", "11")
    rng = random.Random(2024)

    # 1) killed inside a transaction: the fault hook SIGKILLs the process after the rollout's rows
    #    are written and before they are committed.
    proc = start("learn", str(exp), "--db", killed, "--seed", "11", env={"EVOPOL_FAULT_SIGKILL_IN_COMMIT": "37"})
    assert proc.wait(timeout=120) == -signal.SIGKILL
    with RolloutStore(killed, create=False) as store:
        assert store.get_run(1).n_rollouts == 37  # rollout 37 was never committed

    # 2) killed at random moments while resuming, several times.
    for _ in range(4):
        with RolloutStore(killed, create=False) as store:
            before = store.get_run(1).n_rollouts
        proc = start("resume", "1", "--db", killed)
        wait_for_rollouts(killed, before + 1)
        time.sleep(rng.uniform(0.0, 0.3))
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        with RolloutStore(killed, create=False) as store:
            assert store.get_run(1).n_rollouts > before

    cli("resume", "1", "--db", killed)
    ours, theirs = fingerprint(killed), fingerprint(reference)
    assert [r[0] for r in ours] == list(range(1201))  # nothing lost, nothing doubled
    assert ours == theirs


def test_a_run_started_with_sigint_ignored_keeps_ignoring_it_and_finishes(tmp_path):
    """As a shell's background job (SIGINT ignored): a SIGINT, even one that falls in a
    commit's deferral window, neither stops the run nor loses a rollout."""
    exp = long_function(tmp_path, 300)
    db = str(tmp_path / "ign.db")
    proc = subprocess.Popen([sys.executable, "-m", "evopolctl.cli", "learn", str(exp), "--db", db, "--seed", "5"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    wait_for_rollouts(db, 20)
    for _ in range(50):  # some land inside a commit
        proc.send_signal(signal.SIGINT)
        time.sleep(0.005)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    with RolloutStore(db, create=False) as store:
        run = store.get_run(1)
        assert run.status.value == "finished"
        assert [r.index for r in store.rollouts(1)] == list(range(301))


def test_ctrl_c_leaves_a_resumable_run_exits_130_and_prints_the_resume_command(tmp_path):
    exp = long_function(tmp_path, 3000)
    db = str(tmp_path / "int.db")
    proc = start("learn", str(exp), "--db", db, "--seed", "5")
    wait_for_rollouts(db, 20)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert f"evopolctl resume 1 --db {db}" in err
    with RolloutStore(db, create=False) as store:
        run = store.get_run(1)
        assert run.status.value == "interrupted"
        n = run.n_rollouts
        assert [r.index for r in store.rollouts(1)] == list(range(n))
        state = store.latest_state(1)
        assert state["n_told"] == n
