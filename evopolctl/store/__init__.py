"""The rollout store: runs, rollouts, traces, learner states, re-parametrizations.

:class:`RolloutStore` is the only door to the database; see docs/store.md.

The names below are imported on first use (PEP 562): ``evopolctl.store.domain``'s enums cost
nothing, while the database modules import SQLAlchemy, which the CLI's start-up and its
completion should not pay for.
"""

import importlib

_WHERE = {
    "DEFAULT_DB": "database", "head_revision": "database", "resolve_url": "database",
    "schema_revision": "database", "upgrade": "database",
    "ListedRun": "domain", "Reparametrization": "domain", "Rollout": "domain", "RolloutRecord": "domain", "RolloutScore": "domain",
    "RolloutStatus": "domain", "RunInfo": "domain", "RunRow": "domain", "RunScores": "domain", "RunStatus": "domain",
    "DuplicateRunName": "errors", "RolloutIndexConflict": "errors", "RolloutNotFound": "errors",
    "TraceCorrupted": "errors",
    "RolloutStore": "store",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_WHERE[name]}"), name)
