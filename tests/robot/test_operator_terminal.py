"""The operator's prompt as the operator sees it: `learn --robot` on a pseudo-terminal, with its
live progress bar, and the resume hint that works after an abort."""

import os
import pty
import re
import select
import sys
import time

import pytest

from tests.walking.conftest import short_toml

from .conftest import SECRET

pytestmark = [pytest.mark.slow, pytest.mark.exclusive]  # exclusive: wall-clock timing

PROMPT = "run it on the robot? [r]un / [s]kip / [a]bort: "
ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]")


class Terminal:
    """A command on a pseudo-terminal (stdin, stdout and stderr), as in tmux."""

    def __init__(self, *args: str):
        env = {**os.environ, "EVOPOL_ROBOT_SECRET": SECRET.decode(), "COLUMNS": "200", "TERM": "xterm"}
        self.pid, self.fd = pty.fork()
        if self.pid == 0:  # the child: exec at once
            os.execve(sys.executable, [sys.executable, "-m", "evopolctl.cli", *args], env)
        self.seen = ""

    def read(self, seconds: float, until: str | None = None) -> str:
        """What the terminal shows within ``seconds`` (sooner once ``until`` is shown)."""
        start, end = len(self.seen), time.monotonic() + seconds
        while time.monotonic() < end and not (until and until in self.seen[start:]):
            ready, _, _ = select.select([self.fd], [], [], 0.05)
            if ready:
                try:
                    self.seen += os.read(self.fd, 65536).decode(errors="replace")
                except OSError:  # the command ended
                    break
        return self.seen[start:]

    def type(self, text: str) -> None:
        os.write(self.fd, text.encode())

    def exit_code(self, seconds: float = 60) -> int:
        self.read(seconds, until="\x00never")  # drain until the command ends
        _, status = os.waitpid(self.pid, 0)
        return os.waitstatus_to_exitcode(status)


def test_the_prompt_stands_alone_on_its_line_and_the_bar_stops_while_it_waits(bridge, tmp_path):
    server = bridge()
    db = str(tmp_path / "robot.db")
    term = Terminal("learn", str(short_toml(tmp_path, n_iter=2)), "--robot", server.address, "--db", db)
    shown = term.read(90, until=PROMPT)
    assert PROMPT in shown, f"no prompt on the terminal: {shown[-400:]!r}"
    # the bar stopped: nothing is drawn over the question while the operator reads it
    assert term.read(1.5) == ""
    lines = ANSI.sub("", shown.replace("\r\n", "\n")).split("\n")
    # the question is the whole of its line, after a line of its own (not glued onto the bar)
    # that says what is about to run and the safety check's verdict
    assert lines[-1].strip("\r") == PROMPT, lines[-3:]
    assert lines[-2].startswith("robot: next rollout (run 1, rollout 0): "), lines[-3:]
    assert lines[-2].endswith("safety checks: passed"), lines[-3:]
    term.type("a\n")
    assert term.exit_code() == 1
    # the hint names the robot: without --robot the run would go on without it
    assert f"evopolctl resume 1 --robot {server.address} --db {db}" in ANSI.sub("", term.seen)
    assert not {"upload", "armed", "started"} & {e.event for e in server.events}
