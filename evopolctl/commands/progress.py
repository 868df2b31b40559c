"""Progress of the long commands (rollouts; reports): a bar on a terminal, lines elsewhere.

On a terminal stderr shows a rich progress bar. Piped or redirected (``learn ... 2>log``, a
batch job), it gets a plain line every ``EVOPOL_PROGRESS_EVERY`` seconds (default 5): the
rollouts done, the best so far in the task's units, the time elapsed and left.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from datetime import timedelta

from rich.progress import BarColumn, MofNCompleteColumn, Progress, ProgressColumn, Task, TextColumn, TimeElapsedColumn
from rich.text import Text

from evopolctl.commands.common import err
from evopolctl.errors import BadInput

#: Seconds between two progress lines when stderr is not a terminal.
EVERY_ENV = "EVOPOL_PROGRESS_EVERY"


def clock(seconds: float) -> str:
    """``0:05:02``: a duration as hours:minutes:seconds."""
    return str(timedelta(seconds=round(seconds)))


class Lines:
    """A progress line on stderr at most every ``every`` seconds.

    Parameters
    ----------
    total : int
        Rollouts the command will execute.
    description : str
        What runs (``run 3``, ``compare``).
    every : float
        Seconds between lines, s; 0 prints one per rollout.
    status : callable, optional
        The best so far in words; called only when a line is printed.
    unit : str
        What is counted.
    """

    def __init__(self, total: int, description: str, every: float, status: Callable[[], str] | None = None,
                 unit: str = "rollouts"):
        self.total, self.description, self.every, self.status, self.unit = total, description, every, status, unit
        self.done = 0
        self.start = self.last = time.monotonic()

    def set_total(self, total: int) -> None:
        """The rollouts the command will run, once it knows (a comparison plans its runs first)."""
        self.total = total

    def advance(self, n: int = 1, info: str = "") -> None:
        self.done += n
        now = time.monotonic()
        if now - self.last >= self.every:
            self.last = now
            err.print(self.line(now - self.start, info))

    def line(self, elapsed: float, info: str = "") -> str:
        parts = [f"{self.description}: {self.done}/{self.total} {self.unit}"]
        if info:
            parts.append(info)
        if self.status is not None:
            parts.append(self.status())
        left = elapsed / self.done * (self.total - self.done) if self.done else None
        parts.append(f"elapsed {clock(elapsed)}" + ("" if left is None else f", about {clock(left)} left"))
        return ", ".join(parts)


class LeftColumn(ProgressColumn):
    """The time left: the rollouts left at the rate measured since the start (rich's own
    estimate weighs the last seconds only, and a slow start of workers makes it jump)."""

    def render(self, task: Task) -> Text:
        if not task.completed or task.total is None or task.elapsed is None:
            return Text("-:--:--", style="progress.remaining")
        return Text(clock(task.elapsed / task.completed * max(task.total - task.completed, 0)), style="progress.remaining")


class Bar:
    """The rich progress bar with the same ``advance`` as :class:`Lines`."""

    def __init__(self, progress: Progress, status: Callable[[], str] | None):
        self.progress, self.status = progress, status
        self.task = progress.add_task("", total=None, info="")

    def set_total(self, total: int) -> None:
        self.progress.update(self.task, total=total)

    def advance(self, n: int = 1, info: str = "") -> None:
        text = ", ".join(p for p in (info, self.status() if self.status else "") if p)
        self.progress.update(self.task, advance=n, info=text)


class Pause:
    """The operator's :data:`~evopolctl.robot.client.operator.Hold` for one command: the bar
    stops while a question is asked (it would redraw over it many times a second) and starts
    again after the answer; ``where`` names the rollout about to run."""

    def __init__(self) -> None:
        self.live: Progress | None = None
        self.where: Callable[[], str] = str

    @contextmanager
    def __call__(self) -> Iterator[str]:
        live = self.live
        if live is not None:
            live.stop()
        try:
            yield self.where()
        finally:
            if live is not None:
                live.start()


def every_s() -> float:
    """The interval of progress lines from ``EVOPOL_PROGRESS_EVERY``."""
    text = os.environ.get(EVERY_ENV, "5")
    try:
        every = float(text)
    except ValueError:
        every = -1.0
    if not every >= 0:
        raise BadInput(f"{EVERY_ENV}={text!r}: give the seconds between progress lines, 0 or more")
    return every


@contextmanager
def progress(total: int, description: str, status: Callable[[], str] | None = None,
             pause: Pause | None = None, unit: str = "rollouts") -> Iterator[Lines | Bar]:
    """A progress display on stderr for ``total`` rollouts (or other ``unit``s): a bar on a
    terminal, else lines; ``pause`` stops the bar while the operator is asked."""
    if not err.is_terminal:
        yield Lines(total, description, every_s(), status, unit)
        return
    # markup=False: a run name or reason in the text is shown as it is
    columns = [TextColumn("{task.description}", markup=False), BarColumn(), MofNCompleteColumn(),
               TextColumn("{task.fields[info]}", markup=False),
               TimeElapsedColumn(), LeftColumn()]
    with Progress(*columns, console=err, transient=False) as bar:
        shown = Bar(bar, status)
        bar.update(shown.task, total=total, description=description)
        if pause is not None:
            pause.live = bar
        try:
            yield shown
        finally:
            if pause is not None:
                pause.live = None
