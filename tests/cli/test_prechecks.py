"""What can be refused before a run exists is refused before: exit 2, no run left, the install hint."""

import json
import os
import socket
import subprocess
import sys

import pytest

from tests.cli.conftest import RUNS, cli


def cli_without(module: str, *args: str) -> subprocess.CompletedProcess:
    """The CLI in a Python where ``module`` cannot be imported (an optional extra not installed)."""
    code = f"import sys; sys.modules[{module!r}] = None; from evopolctl.cli import main; main(sys.argv[1:])"
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=120)


def runs_in(db: str) -> list:
    if not os.path.exists(db):
        return []
    return json.loads(cli("runs", "list", "--db", db, "--json").stdout)


@pytest.mark.slow
def test_compare_with_cma_but_without_the_cma_extra_creates_no_run(small_function, db):
    proc = cli_without("cma", "compare", str(small_function), "--seeds", "2", "--variants", "fixed,evolving,cma",
                       "--db", db)
    assert proc.returncode == 2, proc.stderr
    assert "pip install 'evopolctl[cma]'" in proc.stderr and "--variants cma" in proc.stderr
    assert runs_in(db) == []


@pytest.mark.slow
def test_learn_on_ray_without_ray_creates_no_run(small_function, db):
    proc = cli_without("ray", "learn", str(small_function), "--backend", "ray", "--workers", "2", "--db", db)
    assert proc.returncode == 2, proc.stderr
    assert "pip install 'evopolctl[ray]'" in proc.stderr and runs_in(db) == []


@pytest.mark.slow
def test_compare_on_ray_without_ray_creates_no_run(small_function, db):
    proc = cli_without("ray", "compare", str(small_function), "--seeds", "1", "--backend", "ray", "--db", db)
    assert proc.returncode == 2 and "pip install 'evopolctl[ray]'" in proc.stderr and runs_in(db) == []


@pytest.mark.slow
def test_learn_with_an_unreachable_robot_creates_no_run(db):
    with socket.socket() as s:  # a port nobody listens on: bound, never listening
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        proc = cli("learn", str(RUNS / "walking-short.toml"), "--robot", f"tcp://127.0.0.1:{port}", "--yes",
                   "--db", db, env={"EVOPOL_ROBOT_SECRET": "test-secret-0123456789abcdef0123456789abcdef"},
                   check=2)
    assert f"--robot tcp://127.0.0.1:{port}: " in proc.stderr and "no run was created" in proc.stderr
    assert runs_in(db) == []
