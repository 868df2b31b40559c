"""Session-wide: the tests that press Ctrl-C (SIGINT) on a child process need SIGINT to be
delivered. A shell ignores SIGINT in the jobs it starts in the background, and children
inherit that; so the test session restores Python's own handler, which children then get as
the default."""

import signal

import pytest

from evopolctl.cli import main


def pytest_configure(config):
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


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
