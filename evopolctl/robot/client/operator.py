"""The operator's say before each robot rollout: run, skip, or abort.

:class:`RobotExecutor <evopolctl.robot.client.adapter.RobotExecutor>` calls ``operator.confirm(summary)``
after the safety checks passed and before anything is sent. ``--yes`` (a supervised batch) is
:class:`AutoConfirm`; otherwise :class:`ConsolePrompt` asks on the terminal.

- ``run``: upload, arm and start.
- ``skip``: this pattern is not run; the executor returns a ``failed`` outcome with the reason
  "skipped by the operator" (the learner is told, as for a pattern the safety checks reject, so
  the run moves on to another candidate).
- ``abort``: :class:`~evopolctl.robot.client.errors.RobotAborted` with code ``operator``: the run stops
  where it is, resumable, and this candidate is asked again on resume.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager
from dataclasses import dataclass
from enum import Enum
from typing import TYPE_CHECKING, Protocol, TextIO

from rich.console import Console

if TYPE_CHECKING:
    from evopolctl.gait.pattern import GaitPattern
    from evopolctl.robot.client.safety import SafetyReport


class Decision(str, Enum):
    RUN = "run"
    SKIP = "skip"
    ABORT = "abort"


@dataclass(frozen=True)
class RolloutSummary:
    """What the operator sees before a rollout (SI units; angles in deg)."""

    label: str
    address: str
    duration_s: float
    samples: int
    com_height_range: tuple[float, float]
    max_predicted_deflection_deg: float
    deflection_limit_deg: float
    max_joint_speed: float

    @classmethod
    def of(cls, label: str, address: str, pattern: GaitPattern, report: SafetyReport, deflection_limit_deg: float) -> RolloutSummary:
        defl = report.figures.get("max_predicted_deflection_deg") or {}
        lo, hi = report.figures["com_height_range"]
        return cls(label=label, address=address, duration_s=float(pattern.n * pattern.dt), samples=pattern.n,
                   com_height_range=(lo, hi), max_predicted_deflection_deg=max(defl.values(), default=float("nan")),
                   deflection_limit_deg=deflection_limit_deg, max_joint_speed=report.figures["max_joint_speed"])

    def line(self) -> str:
        return (f"{self.label} on {self.address}: {self.duration_s:.2f} s ({self.samples} samples), "
                f"CoM {self.com_height_range[0]:.3f}-{self.com_height_range[1]:.3f} m, predicted spring deflection "
                f"{self.max_predicted_deflection_deg:.2f} of {self.deflection_limit_deg:.2f} deg, "
                f"joint speed up to {self.max_joint_speed:.2f} rad/s")


#: Stops any live display (a progress bar) while the operator is asked and yields what is about
#: to run in the caller's words (``run 1, rollout 5``; "" if it has none). The command line
#: passes one; the default stops nothing.
Hold = Callable[[], AbstractContextManager[str]]


@contextlib.contextmanager
def no_hold() -> Iterator[str]:
    yield ""


class Operator(Protocol):
    def confirm(self, summary: RolloutSummary) -> Decision:
        """Run, skip or abort the rollout ``summary`` describes."""


class AutoConfirm:
    """``--yes``: every safe rollout runs; each is still announced (a supervised batch)."""

    def __init__(self, console: Console | None = None):
        self.console = console or Console(stderr=True, soft_wrap=True, markup=False)

    def confirm(self, summary: RolloutSummary) -> Decision:
        self.console.print(f"robot: running {summary.line()}", highlight=False)
        return Decision.RUN


class ConsolePrompt:
    """Ask ``[r]un / [s]kip / [a]bort`` on the terminal; end of input, an input that cannot be
    read, or no valid answer after ``attempts`` tries aborts, so an unattended run never moves
    the robot."""

    _ANSWERS = {"r": Decision.RUN, "run": Decision.RUN, "s": Decision.SKIP, "skip": Decision.SKIP,
                "a": Decision.ABORT, "abort": Decision.ABORT}

    def __init__(self, stdin: TextIO | None = None, console: Console | None = None, attempts: int = 3,
                 hold: Hold = no_hold):
        self.stdin = stdin
        self.console = console or Console(stderr=True, soft_wrap=True, markup=False)
        self.attempts = attempts
        self.hold = hold

    def confirm(self, summary: RolloutSummary) -> Decision:
        # A live bar redraws its line many times a second: the question would be overwritten
        # while the operator reads it, so the bar stops until the answer is in.
        with self.hold() as where:
            return self._ask(summary, where)

    def _ask(self, summary: RolloutSummary, where: str) -> Decision:
        stdin = self.stdin or sys.stdin
        self.console.print(f"\nrobot: next rollout{f' ({where})' if where else ''}: {summary.line()}; "
                           "safety checks: passed", highlight=False)
        for _ in range(self.attempts):
            self.console.print("run it on the robot? [r]un / [s]kip / [a]bort: ", end="", highlight=False, markup=False)
            try:
                answer = stdin.readline() if stdin is not None else ""  # None: the process has no stdin
            except (OSError, ValueError, UnicodeDecodeError):  # closed, not readable, not text
                answer = ""
            if not answer:
                self.console.print("\n(end of input: abort)")
                return Decision.ABORT
            decision = self._ANSWERS.get(answer.strip().lower())
            if decision is not None:
                return decision
        return Decision.ABORT


def operator_for(yes: bool, console: Console | None = None, hold: Hold = no_hold) -> Operator:
    """The operator of a ``learn --robot`` run: ``--yes`` confirms every rollout, else prompt.

    ``console``: where both print (the command line's, so that an announcement goes above its
    progress bar, never onto it); ``hold``: see :data:`Hold`.
    """
    return AutoConfirm(console) if yes else ConsolePrompt(console=console, hold=hold)
