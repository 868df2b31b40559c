"""Session-wide.

- The tests that press Ctrl-C (SIGINT) on a child process need SIGINT to be delivered. A shell
  ignores SIGINT in the jobs it starts in the background, and children inherit that; so the
  test session restores Python's own handler, which children then get as the default.
- Under pytest-xdist (``-n``), a test marked ``exclusive`` (it times something against the wall
  clock: a heartbeat, a stop within a second) runs while no other test does: every test holds
  a lock file shared, an exclusive one holds it alone, and a turnstile lets a waiting
  exclusive test in before the next shared one.
"""

import contextlib
import fcntl
import signal
import tempfile
from pathlib import Path

import pytest

from evopolctl.cli import main


def pytest_configure(config):
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


@contextlib.contextmanager
def _locked(path: Path, mode: int):
    with open(path, "a") as f:
        fcntl.flock(f, mode)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _lock_base(config) -> Path | None:
    run = getattr(config, "workerinput", {}).get("testrunuid")
    return None if run is None else Path(tempfile.gettempdir()) / f"evopolctl-tests-{run}"


def pytest_unconfigure(config):
    # a worker that is done needs no lock: the other, if still running, runs alone
    if (base := _lock_base(config)) is not None:
        for suffix in (".turnstile", ".lock"):
            base.with_suffix(suffix).unlink(missing_ok=True)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    base = _lock_base(item.config)
    if base is None:  # not under xdist: one test at a time anyway
        yield
        return
    exclusive = item.get_closest_marker("exclusive") is not None
    with contextlib.ExitStack() as held:
        with _locked(base.with_suffix(".turnstile"), fcntl.LOCK_EX):
            held.enter_context(_locked(base.with_suffix(".lock"), fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH))
        yield


@pytest.fixture
def run_cli(capsys):
    """Call the CLI in this process; returns (exit code, stdout, stderr)."""

    def call(*args: str) -> tuple[int, str, str]:
        try:
            main(list(args))
            code = 0
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
        captured = capsys.readouterr()
        return code, captured.out, captured.err

    return call
