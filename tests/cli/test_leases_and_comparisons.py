"""One process per run (the lease), pending comparison runs, and interrupted comparisons that
finish: through the real CLI in subprocesses."""

import json
import os
import signal
import socket
import time

import pytest

from evopolctl.comparison import run_comparison
from evopolctl.config import load_experiment
from evopolctl.store.store import RolloutStore

from .conftest import cli
from .test_interrupts import long_function, start, wait_for_rollouts

pytestmark = pytest.mark.slow


def fingerprint(db: str, name: str) -> list:
    with RolloutStore(db, create=False) as store:
        run = store.get_run(name)
        return [(r.status.value, r.reward, r.knots.tolist()) for r in store.rollouts(run.run_id, told=True)]


def test_a_second_resume_is_refused_up_front_and_the_first_finishes_unharmed(tmp_path):
    db = str(tmp_path / "l.db")
    file = long_function(tmp_path, 3000)
    cli("learn", str(file), "--db", db, "--rollouts", "5")
    first = start("resume", "1", "--db", db)
    try:
        wait_for_rollouts(db, 200)
        second = cli("resume", "1", "--db", db, check=2)
        assert f"pid {first.pid} on host {socket.gethostname()}" in second.stderr
        assert "Traceback" not in second.stderr
        assert first.wait(timeout=300) == 0, first.stderr
    finally:
        first.kill()
    runs = json.loads(cli("runs", "list", "--db", db, "--json").stdout)
    assert runs[0]["status"] == "finished" and runs[0]["n_rollouts"] == 3001


def test_a_killed_run_reads_interrupted_and_resumes(tmp_path):
    db = str(tmp_path / "k.db")
    proc = start("learn", str(long_function(tmp_path, 3000)), "--db", db)
    wait_for_rollouts(db, 100)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    runs = json.loads(cli("runs", "list", "--db", db, "--json").stdout)
    assert runs[0]["status"] == "interrupted"  # not "running": its process is gone
    cli("resume", "1", "--db", db)
    assert json.loads(cli("runs", "list", "--db", db, "--json").stdout)[0]["status"] == "finished"


def test_an_interrupted_comparison_resumes_and_its_group_finishes_as_if_never_interrupted(tmp_path, small_function):
    """Ctrl-C during the comparison's first run: `resume` of that run works (the file is
    checked as its variant reads it), the runs not started are `pending`, and `compare --group`
    again finishes the group with the uninterrupted comparison's rollouts."""
    whole, cut = str(tmp_path / "whole.db"), str(tmp_path / "cut.db")
    variants = "fixed,evolving,cma,sweep"
    cli("compare", str(small_function), "--seeds", "2", "--variants", variants, "--sweep-points", "5",
        "--group", "G", "--db", whole)

    def stop_after(n: int):
        seen = []

        def tick(variant, seed, event):
            seen.append(event)
            if len(seen) == n:
                raise KeyboardInterrupt
        return tick

    with RolloutStore(cut) as store, pytest.raises(KeyboardInterrupt):
        run_comparison(store, load_experiment(small_function), seeds=2, variants=tuple(variants.split(",")),
                       sweep_points=5, group="G", source=os.path.abspath(small_function), on_rollout=stop_after(7))
    runs = {r["name"]: r["status"] for r in json.loads(cli("runs", "list", "--db", cut, "--json").stdout)}
    assert runs["G-fixed-s0"] == "interrupted" and runs["G-evolving-s1"] == "pending" and runs["G-sweep-s0"] == "pending"
    cli("resume", "G-fixed-s0", "--db", cut)
    with RolloutStore(cut, create=False) as store, pytest.raises(KeyboardInterrupt):  # and once more, in cma
        run_comparison(store, load_experiment(small_function), seeds=2, variants=tuple(variants.split(",")),
                       sweep_points=5, group="G", source=os.path.abspath(small_function), on_rollout=stop_after(60))
    done = cli("compare", str(small_function), "--seeds", "2", "--variants", variants, "--sweep-points", "5",
               "--group", "G", "--db", cut, "--json")
    assert {r["status"] for r in json.loads(cli("runs", "list", "--db", cut, "--json").stdout)} == {"finished"}
    for name in runs:
        assert fingerprint(cut, name) == fingerprint(whole, name), name
    assert json.loads(done.stdout)["variants"].keys() == {"fixed", "evolving", "cma", "sweep"}


def test_compare_hint_after_ctrl_c_names_the_group(tmp_path):
    db = str(tmp_path / "h.db")
    file = long_function(tmp_path, 3000)
    proc = start("compare", str(file), "--seeds", "2", "--group", "H", "--db", db)
    wait_for_rollouts(db, 50)
    time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert f"evopolctl compare {file} --group H --seeds 2 --seed-base 0 --variants fixed,evolving --db {db}" in stderr
