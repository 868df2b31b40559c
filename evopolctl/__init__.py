"""evopolctl: policy search with evolving spline parametrizations on the compliant humanoid COMAN.

The library API (docs/api.md)::

    import evopolctl
    run = evopolctl.learn("experiment.toml", MyTask(), db="runs/evopol.db")

Its names are imported on first use, so ``import evopolctl`` (and the CLI's start-up) stays light.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

#: Public name -> the module that defines it.
_LAZY = {
    "learn": "evopolctl.api",
    "resume": "evopolctl.api",
    "open_store": "evopolctl.api",
    "search_runs": "evopolctl.api",
    "compare": "evopolctl.api",
    "Outcome": "evopolctl.execution",
    "RolloutStatus": "evopolctl.status",
    "Task": "evopolctl.tasks.base",
    "RolloutAborted": "evopolctl.errors",
    "BadInput": "evopolctl.errors",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module 'evopolctl' has no attribute {name!r}")
    value = getattr(importlib.import_module(_LAZY[name]), name)
    globals()[name] = value  # looked up once
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])
