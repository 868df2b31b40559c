"""The cyclic garbage collector held off while a listing builds many objects that form no cycles.

Reading 10 000 runs builds some 300 000 dicts, dataclasses and tuples, none of them garbage;
the collector, started every 700 new objects, scanned them again and again: a third of
``runs list --sort headline``'s time (benchmarks/bench_serve.py, docs/benchmarks.md). Threads
may nest pauses (the dashboard serves requests on a thread pool): the collector is switched
back on when the last pause ends, if it was on when the first began.
"""

from __future__ import annotations

import gc
import threading
from collections.abc import Iterator
from contextlib import contextmanager

_lock = threading.Lock()
_pauses = 0
_was_enabled = True


@contextmanager
def paused_gc() -> Iterator[None]:
    """A block during which the cyclic garbage collector does not run (reference counting
    still frees what is dropped)."""
    global _pauses, _was_enabled
    with _lock:
        if _pauses == 0:
            _was_enabled = gc.isenabled()
            gc.disable()
        _pauses += 1
    try:
        yield
    finally:
        with _lock:
            _pauses -= 1
            if _pauses == 0 and _was_enabled:
                gc.enable()
