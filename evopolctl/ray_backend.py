"""The Ray backend of :mod:`evopolctl.workers` (optional extra ``ray``).

A pool of Ray actors, each holding what an initializer built once (a task, say), behind the
``submit`` half of ``concurrent.futures.Executor``, so the rest of evopolctl sees one kind of
pool whatever runs it.
"""

from __future__ import annotations

import itertools
from concurrent.futures import Executor, Future
from typing import Callable

from evopolctl.errors import BadInput


def _ray():
    try:
        import ray
    except ImportError:
        raise BadInput("--backend ray needs Ray: pip install 'evopolctl[ray]'") from None
    return ray


class RayPool(Executor):
    """``workers`` Ray actors; ``submit(fn, *args)`` runs ``fn`` on the next actor in turn.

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

            def run(self, fn: Callable, *args):
                return fn(*args)

        self._actors = [_Worker.remote() for _ in range(workers)]
        self._next = itertools.cycle(self._actors)

    def submit(self, fn: Callable, /, *args, **kwargs) -> Future:
        if kwargs:
            raise TypeError("RayPool.submit takes positional arguments only")
        return next(self._next).run.remote(fn, *args).future()

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        for actor in self._actors:
            self._ray.kill(actor)
        self._actors = []
        if self._started_here:
            self._ray.shutdown()
