"""`evopolctl robot emulate` and `robot check` as a user runs them (subprocesses, loopback)."""

import json
import os
import signal
import subprocess
import sys

import pytest

from evopolctl.gait.params import GaitParams
from evopolctl.gait.pattern import plan_gait
from evopolctl.robot.auth import SECRET_ENV, load_secret
from evopolctl.robot.client.errors import RobotAborted
from evopolctl.robot.protocol import PROTOCOL_VERSION
from evopolctl.execution import RolloutStatus
from evopolctl.sim.executor import MujocoExecutor

from tests.robot.conftest import assert_same_outcome, robot_executor

pytestmark = pytest.mark.exclusive  # wall-clock timing (heartbeats, stops within a second)


def _cli(*args: str, env: dict) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "evopolctl.cli", *args], capture_output=True, text=True, env=env,
                          timeout=120)


@pytest.fixture
def env(tmp_path):
    e = {k: v for k, v in os.environ.items() if k != SECRET_ENV}
    e["XDG_CONFIG_HOME"] = str(tmp_path / "config")
    return e


@pytest.fixture
def emulator(env, tmp_path):
    """Start ``robot emulate --port 0``; yields (address, log path, process); stopped with SIGTERM."""
    procs = []

    def start(*extra: str):
        log = tmp_path / f"bridge-{len(procs)}.jsonl"
        proc = subprocess.Popen([sys.executable, "-m", "evopolctl.cli", "robot", "emulate", "--port", "0", "--log", str(log),
                                 *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        procs.append(proc)
        address = proc.stdout.readline().strip()
        assert address.startswith("tcp://127.0.0.1:"), proc.stderr.read()
        return address, log, proc

    yield start
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            proc.wait(timeout=10)


def _events(log):
    return [json.loads(line) for line in log.read_text().splitlines()]


@pytest.mark.slow
def test_emulate_creates_the_secret_and_check_prints_the_capabilities(emulator, env, tmp_path):
    address, log, proc = emulator("--fast")
    secret = tmp_path / "config" / "evopolctl" / "robot-secret"
    assert secret.stat().st_mode & 0o777 == 0o600
    done = _cli("robot", "check", "--robot", address, "--json", env=env)
    assert done.returncode == 0, done.stderr
    caps = json.loads(done.stdout)
    assert caps["protocol"] == PROTOCOL_VERSION and caps["control_rate_hz"] == 1000.0 and caps["emulated"] is True
    assert [c["name"] for c in caps["channels"]][:4] == ["current", "voltage", "motor_angle", "link_angle"]
    text = _cli("robot", "check", "--robot", address, env=env)
    assert text.returncode == 0 and "spring_deflection_limit: 0.196" in text.stdout
    # a client with another secret is refused (exit 1) and the bridge logs the refusal
    wrong = _cli("robot", "check", "--robot", address, env={**env, SECRET_ENV: "another-secret-entirely"})
    assert wrong.returncode == 1 and "authentication failed" in wrong.stderr
    assert [e["code"] for e in _events(log) if e["event"] == "refused"] == ["auth"]
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=10) == 0
    assert "refused" in proc.stderr.read()


@pytest.mark.slow
def test_check_without_any_secret_is_bad_input(env):
    done = _cli("robot", "check", "--robot", "tcp://127.0.0.1:9", env=env)
    assert done.returncode == 2 and SECRET_ENV in done.stderr


@pytest.mark.slow
def test_check_of_an_unreachable_bridge_fails(env):
    done = _cli("robot", "check", "--robot", "tcp://127.0.0.1:9", env={**env, SECRET_ENV: "x" * 20})
    assert done.returncode == 1 and "cannot connect" in done.stderr


@pytest.mark.slow
@pytest.mark.parametrize("args, words", [(["--fault", "drop@rollout=x"], "rollout"),
                                         (["--heartbeat-interval", "1", "--heartbeat-timeout", "0.5"], "heartbeat")])
def test_emulate_with_bad_options_exits_2(env, args, words):
    done = _cli("robot", "emulate", "--port", "0", *args, env=env)
    assert done.returncode == 2 and words in done.stderr


@pytest.mark.slow
def test_a_drop_five_seconds_into_the_second_rollout_then_the_third_runs(emulator, env, monkeypatch):
    """The issue's example, `--fault drop@rollout=2,at=5.0`, on a gait long enough to reach 5 s."""
    address, log, _ = emulator("--fast", "--fault", "drop@rollout=2,at=5.0")
    monkeypatch.setenv("XDG_CONFIG_HOME", env["XDG_CONFIG_HOME"])
    monkeypatch.delenv(SECRET_ENV, raising=False)
    pattern = plan_gait(GaitParams(wait_1=0.5, initialization=1.0, wait_2=1.0, n_cycles=2))
    ex = robot_executor(address, secret=load_secret())
    first = ex.run(pattern)
    with pytest.raises(RobotAborted, match="connection") as info:
        ex.run(pattern)
    assert 4.9 < info.value.traces["t"][-1] < 5.0
    third = ex.run(pattern)
    direct = MujocoExecutor().run(pattern)
    assert first.status is RolloutStatus.OK
    assert_same_outcome(first, direct)
    assert_same_outcome(third, direct)
    fired = [e for e in _events(log) if e["event"] == "fault_injected"]
    assert [(e["rollout"], e["t"]) for e in fired] == [(2, 5.0)]
