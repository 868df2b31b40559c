"""Stop signals held while a rollout is committed, so a commit is never cut in half."""

from __future__ import annotations

import contextlib
import signal
from typing import Iterator

#: The signals that stop learning: held during a commit (Ctrl-C; SIGTERM and SIGHUP, which
#: the command line turns into :class:`~evopolctl.errors.Terminated`).
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """Hold Ctrl-C, SIGTERM and SIGHUP until the block is done, so a commit is never cut in
    half by Python; then deliver each as the process would have without the block
    (KeyboardInterrupt, the command line's handler, the default, or nothing where it is
    ignored, as SIGINT in a job started in the background)."""
    received: list[int] = []
    try:
        previous = {sig: signal.signal(sig, lambda signum, _: received.append(signum)) for sig in STOP_SIGNALS}
    except ValueError:  # not the main thread: nothing to defer
        yield
        return
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        for sig in dict.fromkeys(received):
            signal.raise_signal(sig)
