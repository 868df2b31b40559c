"""Sybil parsers for the shell blocks of README.md and docs/ (docs/cli.md, "How the examples are
checked").

- ```` ```console ```` blocks are sessions: ``$ COMMAND`` lines, each followed by the output it
  prints (stdout and stderr together, as a terminal shows them). The block runs as one bash
  script in the document's folder, so ``echo $?`` and files written by an earlier command work;
  a block of plain ``evopolctl ARGS`` commands calls the console entry point in this process
  instead (the same function the script runs, without an interpreter's start-up per command).
  Each command's output is matched by :func:`mismatch`.
- ```` ```bash ```` blocks are scripts without output: they must exit 0.

Both run the venv's ``evopolctl`` (the directory of ``sys.executable`` leads PATH), in the folder
``example.namespace["folder"]``, never with the caller's ``EVOPOL_DB``: the default store is that
folder's runs/evopol.db. :func:`run_session` runs a block elsewhere, on a store a test built
(tests/walking/test_study.py checks docs/cli.md's study table on its tiny study).
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import shlex
import subprocess
import sys
from decimal import Decimal
from pathlib import Path

from sybil import Example
from sybil.parsers.markdown import CodeBlockParser

#: A number as the docs write one: an optional sign, digits, decimals, an exponent.
NUMBER = r"[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?"
TOKEN = re.compile(rf"(\.\.\.)|({NUMBER})|(\s+)")
MARK = "\x1e@@evopolctl-docs-command@@"
#: a command the entry point can run without a shell
PLAIN = re.compile(r"evopolctl(\s[^|&;<>$`\\\n]*)?")


def _pattern(expected: str) -> tuple[re.Pattern, list[str]]:
    """A shown output line as a regex: ``...`` is any text, whitespace any whitespace, and each
    number a group of its own (compared by :func:`_agrees`), the rest literal."""
    parts, numbers, at = [], [], 0
    for m in TOKEN.finditer(expected):
        parts.append(re.escape(expected[at:m.start()]))
        wildcard, number, _space = m.groups()
        if wildcard:
            parts.append(".*?")
        elif number:
            parts.append(f"({NUMBER})")
            numbers.append(number)
        else:
            parts.append(r"\s+")
        at = m.end()
    parts.append(re.escape(expected[at:]))
    return re.compile("".join(parts)), numbers


def _agrees(shown: str, printed: str) -> bool:
    """The tolerance: the printed number, rounded to the digits the doc shows, is the doc's
    number (so 21.23 stands for 21.225 <= x < 21.235, and an integer is exact)."""
    a, b = Decimal(shown), Decimal(printed)
    return abs(a - b) <= Decimal(5).scaleb(a.as_tuple().exponent - 1)


def line_matches(expected: str, printed: str) -> bool:
    """One shown line against one printed line (trailing space ignored)."""
    pattern, numbers = _pattern(expected.rstrip())
    m = pattern.fullmatch(printed.rstrip())
    return bool(m) and all(_agrees(s, p) for s, p in zip(numbers, m.groups()))


def mismatch(expected: list[str], printed: list[str]) -> str | None:
    """None when the printed lines are what the doc shows, else what differs. A line that is
    ``...`` alone stands for any number of lines, none included."""
    printed = [p for p in printed if p.strip()]

    def match(i: int, j: int, memo: dict) -> bool:
        if (i, j) in memo:
            return memo[(i, j)]
        if i == len(expected):
            ok = j == len(printed)
        elif expected[i].strip() == "...":
            ok = match(i + 1, j, memo) or (j < len(printed) and match(i, j + 1, memo))
        else:
            ok = j < len(printed) and line_matches(expected[i], printed[j]) and match(i + 1, j + 1, memo)
        memo[(i, j)] = ok
        return ok

    if match(0, 0, {}):
        return None
    return "the docs show:\n" + "\n".join(expected) + "\n\nit printed:\n" + "\n".join(printed)


def session(source: str) -> list[tuple[str, list[str]]]:
    """A console block as (command, shown output lines); a command continues on lines after one
    that ends in a backslash."""
    steps: list[tuple[str, list[str]]] = []
    continued = False
    for line in source.splitlines():
        if continued:
            steps[-1] = (steps[-1][0] + "\n" + line, [])
            continued = line.endswith("\\")
        elif line.startswith("$ "):
            steps.append((line[2:], []))
            continued = line.endswith("\\")
        elif line.strip():
            if not steps:
                raise ValueError(f"output before the first command: {line!r}")
            steps[-1][1].append(line)
    return steps


def _bash(script: str, folder: Path, db: str | None = None) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("EVOPOL_DB", "COLUMNS", "EVOPOLCTL_DEBUG")}
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    env["NO_COLOR"] = "1"
    if db is not None:
        env["EVOPOL_DB"] = db
    return subprocess.run(["bash", "-c", script], cwd=folder, env=env, stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True, timeout=600)


def _in_process(command: str) -> str:
    """What ``evopolctl ARGS`` prints, stdout and stderr in the order written, from the console
    entry point called in this process (no interpreter start and imports: a second or more
    each on the loaded 2-core machine)."""
    from evopolctl.cli import main

    printed = io.StringIO()
    with contextlib.redirect_stdout(printed), contextlib.redirect_stderr(printed):
        try:
            main(shlex.split(command, comments=True)[1:])
        except SystemExit:
            pass
    return printed.getvalue()


def run_session(source: str, folder: Path, db: str | None = None, in_process: bool = False) -> str | None:
    """Run a console block's commands in ``folder`` (on the store ``db``, else the folder's
    default one); None when each printed what the block shows, else the first difference.

    ``in_process`` (the caller's working directory being ``folder``, without ``EVOPOL_DB``): a
    block whose every command is a plain ``evopolctl ARGS`` (no pipe, redirection, ``$``) calls
    the entry point here; any other block runs in bash, so ``echo $?`` and pipes work."""
    steps = session(source)
    if in_process and all(PLAIN.fullmatch(command) for command, _ in steps):
        outputs = [_in_process(command) for command, _ in steps]
    else:
        # each command's status survives the marker line, so `echo $?` reads the command's own
        script = "\n".join(f"{command}\n__status=$?; echo '{MARK}'; (exit $__status)" for command, _ in steps)
        outputs = _bash(script, folder, db).stdout.split(MARK + "\n")
    for (command, shown), printed in zip(steps, outputs):
        problem = mismatch(shown, printed.splitlines())
        if problem:
            return f"$ {command}\n{problem}"
    return None


class ConsoleParser(CodeBlockParser):
    """```` ```console ```` blocks: commands and the output they print."""

    def __init__(self) -> None:
        super().__init__(language="console")

    def evaluate(self, example: Example) -> str | None:
        return run_session(example.parsed, example.namespace["folder"], in_process=True)


class BashParser(CodeBlockParser):
    """```` ```bash ```` blocks: scripts that must exit 0."""

    def __init__(self) -> None:
        super().__init__(language="bash")

    def evaluate(self, example: Example) -> str | None:
        proc = _bash("set -e\n" + example.parsed, example.namespace["folder"])
        return None if proc.returncode == 0 else f"exit {proc.returncode}:\n{proc.stdout}"
