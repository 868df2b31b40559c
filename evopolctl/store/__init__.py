"""The rollout store: runs, rollouts, traces, learner states, re-parametrizations.

:class:`RolloutStore` is the only door to the database; see docs/store.md.
"""

from evopolctl.store.database import (
    DEFAULT_DB,
    head_revision,
    resolve_url,
    schema_revision,
    upgrade,
)
from evopolctl.store.domain import (
    Reparametrization,
    Rollout,
    RolloutRecord,
    RolloutStatus,
    RunInfo,
    RunStatus,
)
from evopolctl.store.errors import (
    DuplicateRunName,
    RolloutIndexConflict,
    RolloutNotFound,
    TraceCorrupted,
)
from evopolctl.store.store import RolloutStore

__all__ = [
    "DEFAULT_DB",
    "DuplicateRunName",
    "Reparametrization",
    "Rollout",
    "RolloutIndexConflict",
    "RolloutNotFound",
    "RolloutRecord",
    "RolloutStatus",
    "RolloutStore",
    "RunInfo",
    "RunStatus",
    "TraceCorrupted",
    "head_revision",
    "resolve_url",
    "schema_revision",
    "upgrade",
]
