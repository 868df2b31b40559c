"""What a pool of workers is, whichever runs it: the :class:`Pool` protocol and its :class:`Event`.

:mod:`evopolctl.workers` has the local processes and the two uses (a batch's rollouts, a
comparison's runs); :mod:`evopolctl.ray_backend` the Ray actors. Both import this module,
never each other.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Hashable, Iterator, Protocol


@dataclass(frozen=True)
class Event:
    """What a pool reports of a job: ``item`` (a value the job yielded), ``done`` (the job's
    return value), ``error`` (the exception it raised) or ``lost`` (its worker died: a message)."""

    key: Hashable
    kind: str
    value: Any


class Pool(Protocol):
    """Workers that run generator jobs and report each yielded value as it comes."""

    def idle(self) -> int:
        """Workers without a job."""

    def size(self) -> int:
        """Workers still alive."""

    def submit(self, key: Hashable, job: Callable[..., Iterator], *args: Any) -> None:
        """Start ``job(*args)`` on an idle worker; its events carry ``key``."""

    def next(self) -> Event:
        """Wait for the next event of a running job."""

    def stop(self, grace: float) -> Iterator[Event]:
        """Stop every worker: the events of what they finish within ``grace`` seconds, then
        none is left running."""
