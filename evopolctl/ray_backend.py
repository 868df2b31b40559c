"""The Ray backend of :mod:`evopolctl.workers` (optional extra ``ray``).

A pool of Ray actors, each holding what an initializer built once (a task, say), behind the
same small interface as the local pool (:class:`evopolctl.pool.Pool`), so the rest of
evopolctl sees one kind of pool whatever runs it.
"""

from __future__ import annotations

import time
from typing import Any, Callable, Hashable, Iterator

from evopolctl.extras import import_extra
from evopolctl.pool import Event


def _ray():
    return import_extra("ray", "--backend ray")


class _Done:
    """The last value a Ray job yields: its generator's return value."""

    def __init__(self, value: Any):
        self.value = value


class RayPool:
    """``workers`` Ray actors behind :class:`evopolctl.pool.Pool`: each runs one generator
    job at a time and streams what it yields (a Ray generator).

    The actors only compute: the driver, which holds the runs, commits what they send. They
    are owned by the driver, so they die with it (Ray's fate sharing), and a local Ray
    instance started here dies with it too.

    Parameters
    ----------
    workers : int
        Number of actors.
    address : str or None
        Ray cluster address (``ray://HOST:10001`` or ``auto``); None starts a local Ray instance.
    initializer, initargs
        Called once in each actor before any job, as for ``ProcessPoolExecutor``.
    """

    def __init__(self, workers: int, address: str | None, initializer: Callable | None = None, initargs: tuple = ()):
        ray = _ray()
        self._ray = ray
        self._started_here = not ray.is_initialized()
        if self._started_here:
            ray.init(address=address, include_dashboard=False, log_to_driver=False, configure_logging=False)

        @ray.remote(num_cpus=1)
        class _Worker:
            def __init__(self) -> None:
                if initializer is not None:
                    initializer(*initargs)

            def run(self, job: Callable, *args):
                value = yield from job(*args)
                yield _Done(value)

        self._idle = [_Worker.remote() for _ in range(workers)]
        self._running: dict = {}  # generator -> (key, actor)

    def idle(self) -> int:
        return len(self._idle)

    def size(self) -> int:
        return len(self._idle) + len(self._running)

    def submit(self, key: Hashable, job: Callable[..., Iterator], *args: Any) -> None:
        actor = self._idle.pop()
        self._running[actor.run.remote(job, *args)] = (key, actor)

    def next(self) -> Event:
        return self._next(None)

    def _next(self, timeout: float | None) -> Event | None:
        """The next event of a running job, or None when ``timeout`` seconds pass without one."""
        ready, _ = self._ray.wait(list(self._running), num_returns=1, timeout=timeout)
        if not ready:
            return None
        generator = ready[0]
        key, actor = self._running[generator]
        exceptions = self._ray.exceptions
        try:
            value = self._ray.get(next(generator))
        except (exceptions.RayActorError, exceptions.WorkerCrashedError) as exc:
            del self._running[generator]
            return Event(key, "lost", f"Ray actor {actor} died: {type(exc).__name__}")
        except exceptions.RayTaskError as exc:
            self._finished(generator)
            return Event(key, "error", exc.cause if exc.cause is not None else exc)
        if isinstance(value, _Done):
            self._finished(generator)
            return Event(key, "done", value.value)
        return Event(key, "item", value)

    def _finished(self, generator) -> None:
        _, actor = self._running.pop(generator)
        self._idle.append(actor)

    def stop(self, grace: float) -> Iterator[Event]:
        # An actor cannot be told to stop mid-job: what is ready now is all that is kept.
        deadline = time.monotonic() + grace
        while self._running:
            event = self._next(max(deadline - time.monotonic(), 0.0))
            if event is None:
                break
            if event.kind == "item":
                yield event
        self.close()

    def close(self) -> None:
        for actor in [*self._idle, *(a for _, a in self._running.values())]:
            self._ray.kill(actor)
        self._idle, self._running = [], {}
        if self._started_here:
            self._ray.shutdown()
            self._started_here = False

    def __enter__(self) -> "RayPool":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
