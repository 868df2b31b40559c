"""`evopolctl serve` as a user starts it: the real command on a real loopback socket."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request

import pytest

from .conftest import cli, experiment, serving


def get(url: str, token: str | None = None) -> tuple[int, bytes]:
    request = urllib.request.Request(url, headers={"Authorization": f"Bearer {token}"} if token else {})
    try:
        with urllib.request.urlopen(request, timeout=30) as response:
            return response.status, response.read()
    except urllib.error.HTTPError as exc:
        return exc.code, exc.read()


def serve_exits(*args: str, prelude: str = "pass") -> subprocess.CompletedProcess:
    code = f"import sys; {prelude}; from evopolctl.cli import main; main(sys.argv[1:])"
    return subprocess.run([sys.executable, "-c", code, "serve", *args], capture_output=True, text=True, timeout=120)


def test_serve_without_its_extra_says_how_to_install_it_and_exits_2(function_store):
    proc = serve_exits("--db", str(function_store), prelude="sys.modules['plotly'] = None")
    assert proc.returncode == 2 and "needs the `plotly` package: pip install 'evopolctl[serve]'" in proc.stderr


def test_a_busy_port_or_a_missing_store_is_bad_input(function_store, tmp_path):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        proc = serve_exits("--db", str(function_store), "--port", str(port))
    assert proc.returncode == 2 and f"--port {port}: cannot listen there" in proc.stderr
    proc = serve_exits("--db", str(tmp_path / "none.db"), "--port", "0")
    assert proc.returncode == 2 and "none.db" in proc.stderr


def test_another_host_than_loopback_gets_a_token_printed_once_and_every_request_needs_it(function_store):
    with serving(str(function_store), "--host", "0.0.0.0") as (url, lines):
        [token_line] = [line for line in lines if "token" in line and "shown once" in line]
        token = token_line.split()[-1]
        local = url.replace("0.0.0.0", "127.0.0.1")
        assert get(f"{local}api/runs")[0] == 401 and get(local)[0] == 401
        assert get(f"{local}api/runs", "not-it")[0] == 401
        status, body = get(f"{local}api/runs", token)
        assert status == 200 and json.loads(body)["total"] == 3
        assert token not in lines[-1]  # the serving line does not repeat it


def test_loopback_needs_no_token_and_a_given_token_is_kept(function_store):
    with serving(str(function_store)) as (url, lines):
        assert url.startswith("http://127.0.0.1:") and get(f"{url}api/runs")[0] == 200
        assert not any("token" in line for line in lines)
    with serving(str(function_store), "--token", "chosen") as (url, lines):
        assert get(f"{url}api/runs")[0] == 401 and get(f"{url}api/runs", "chosen")[0] == 200
        assert not any("chosen" in line for line in lines)


def test_the_token_can_come_from_the_environment_and_is_then_not_printed(function_store, monkeypatch):
    monkeypatch.setenv("EVOPOL_SERVE_TOKEN", "from-env")
    with serving(str(function_store), "--host", "0.0.0.0") as (url, lines):
        local = url.replace("0.0.0.0", "127.0.0.1")
        assert get(f"{local}api/runs")[0] == 401 and get(f"{local}api/runs", "from-env")[0] == 200
        assert not any("from-env" in line or "shown once" in line for line in lines)


@pytest.mark.slow
@pytest.mark.exclusive  # times the polls against the wall clock
def test_a_poll_sees_the_rollouts_a_learn_writes_within_2_s(tmp_path):
    db = str(tmp_path / "store.db")
    cli("learn", str(experiment(tmp_path, 2, "first")), "--db", db)  # the store exists before serve opens it
    with serving(db) as (url, _):
        learn = subprocess.Popen([sys.executable, "-m", "evopolctl.cli", "learn", str(experiment(tmp_path, 1500)),
                                  "--db", db], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        seen, after = [], -1
        while learn.poll() is None:
            status, body = get(f"{url}api/runs/2/rollouts?after={after}")
            if status == 200 and json.loads(body)["index"]:
                after = json.loads(body)["index"][-1]
                seen.append(time.monotonic())
            time.sleep(0.5)
        assert learn.wait() == 0, learn.stderr.read()
    assert len(seen) >= 4 and max(b - a for a, b in zip(seen, seen[1:])) < 2.0
