"""Domain objects of the rollout store: what goes in and what comes out, never ORM rows.

The store hands these frozen dataclasses to its callers, so code that reads runs and rollouts
depends on this module only, never on the database schema (:mod:`evopolctl.store.models`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import datetime
from enum import Enum
from functools import cached_property
from typing import TYPE_CHECKING, Any

from evopolctl.status import RolloutStatus

if TYPE_CHECKING:  # the arrays' type only
    import numpy as np


class RunStatus(str, Enum):
    """Life cycle of a run: ``pending`` (created, never started), ``running`` while a process
    holds its lease, then ``interrupted`` (resumable: stopped, aborted, or its process died),
    ``finished`` or ``failed``."""

    PENDING = "pending"
    RUNNING = "running"
    INTERRUPTED = "interrupted"
    FINISHED = "finished"
    FAILED = "failed"


@dataclass(frozen=True)
class Lease:
    """A process's hold on a run (:meth:`~evopolctl.store.store.RolloutStore.acquire_lease`).

    ``token`` is random and secret to the holder; ``host`` and ``pid`` say who holds it.
    """

    run_id: int
    token: str
    host: str
    pid: int


@dataclass(frozen=True)
class RunInfo:
    """One run as stored.

    ``n_rollouts``, ``best_reward``, ``best_rollout`` (an index) and ``resolution`` (the number
    of knots of the latest rollout) are kept on the run's row and updated by every
    :meth:`~evopolctl.store.store.RolloutStore.record`, in the same transaction. Only rollouts
    with status ``ok`` compete for best. ``group`` is the comparison group (None for a run of
    its own); ``tags`` the user's ``key: value`` labels, ``note`` their free text (or None).

    ``status`` is what a reader should believe: a ``running`` run whose holder died (its
    lease stale) reads ``interrupted``. ``holder`` is ``(host, pid)`` of the live lease, or None.
    """

    run_id: int
    name: str
    task: str
    status: RunStatus
    config: dict[str, Any]
    config_hash: str
    seed: int
    code_version: str
    host: str
    created_at: datetime
    updated_at: datetime
    n_rollouts: int
    best_reward: float | None
    best_rollout: int | None
    resolution: int | None
    group: str | None = None
    tags: Mapping[str, str] = field(default_factory=dict)
    holder: tuple[str, int] | None = None
    note: str | None = None


@dataclass(frozen=True)
class RunRow:
    """A run's listing columns, read without its config document or tags
    (:meth:`~evopolctl.store.store.RolloutStore.run_rows`): what sorting and paging a store
    of 10 000 runs needs. ``status`` is read as :class:`RunInfo`'s is; ``live`` says its
    lease is held by a live process."""

    run_id: int
    name: str
    task: str
    status: RunStatus
    group: str | None
    n_rollouts: int
    best_reward: float | None
    best_rollout: int | None
    created_at: datetime
    updated_at: datetime
    live: bool


@dataclass(frozen=True)
class RolloutRecord:
    """One rollout as the learning loop hands it to ``record()``.

    Parameters
    ----------
    index
        Position in the run, 0, 1, 2, ...; must be the run's next index.
    iteration
        The learner's iteration that produced it.
    resolution
        Number of knots; equals ``knots.shape[-1]``.
    knots
        Policy values at the knots, shape ``(K,)`` or ``(D, K)`` for multi-dimensional
        policies; finite.
    reward
        Finite for an ``ok`` rollout; a non-finite reward of an aborted or failed one is
        stored as NULL and read back as NaN.
    traces
        Named numeric arrays (bool, int, uint, float, complex) of any shape.
    """

    index: int
    iteration: int
    resolution: int
    knots: np.ndarray
    reward: float
    status: RolloutStatus = RolloutStatus.OK
    reason: str | None = None
    energy: float | None = None
    executor: str = "none"
    duration_s: float = 0.0
    metrics: dict[str, Any] = field(default_factory=dict)
    traces: Mapping[str, np.ndarray] = field(default_factory=dict)
    noiseless: bool = False


@dataclass(frozen=True)
class Rollout:
    """One stored rollout: a :class:`RolloutRecord` without its traces' data.

    ``trace_names`` lists the stored traces, in the order they were given; read them with
    :meth:`~evopolctl.store.store.RolloutStore.traces`. ``knots`` is read-only.
    """

    run_id: int
    index: int
    iteration: int
    resolution: int
    knots: np.ndarray
    reward: float
    status: RolloutStatus
    reason: str | None
    energy: float | None
    executor: str
    duration_s: float
    metrics: dict[str, Any]
    noiseless: bool
    created_at: datetime
    trace_names: tuple[str, ...]


@dataclass(frozen=True)
class RolloutScore:
    """What a stored rollout scored, without its knots or traces: what a run's headline, a
    filter on its metrics and a page's curves read. ``reward`` is NaN where it was not finite,
    as :class:`Rollout`'s; ``resolution`` is its number of knots."""

    index: int
    status: RolloutStatus
    reward: float
    energy: float | None
    metrics: dict[str, Any]
    resolution: int


@dataclass(frozen=True)
class RunScores:
    """A run with the scores of its best rollout (at ``run.best_rollout``) and of its first
    (index 0); None where it has none. :func:`evopolctl.headline.headlines` builds these from
    :meth:`~evopolctl.store.store.RolloutStore.scores_at`; a listing reads the same as
    :class:`ListedRun` (:meth:`~evopolctl.store.store.RolloutStore.runs_with_scores`)."""

    run: RunInfo
    best: RolloutScore | None
    first: RolloutScore | None


class ListedRun:
    """A run of a listing with its best and first rollouts' scores
    (:meth:`~evopolctl.store.store.RolloutStore.runs_with_scores`), all read in one statement
    but decoded when first asked for: ``row`` (its listing columns) and ``tags`` at once;
    ``config`` (its config document), ``run`` (its :class:`RunInfo`), ``best`` and ``first``
    (as :class:`RunScores`', their metrics decoded) on first use. A sort or filter of 10 000
    runs so decodes only what its keys need, and everything only for the runs it shows.

    Parameters
    ----------
    row, tags
        The run's listing columns and its tags, as ``run`` will have them.
    source
        What the rest is decoded from (the store's row of the run).
    decode
        The store's decoder, one for all runs of a listing: ``decode.config(source)``,
        ``decode.run(listed, config)``, ``decode.best(source)``, ``decode.first(source)``
        (None where the run has no such rollout); each is called once at most.
    """

    def __init__(self, row: RunRow, tags: Mapping[str, str], source: Any, decode: Any) -> None:
        self.row, self.tags, self.source, self._decode = row, tags, source, decode

    @cached_property
    def config(self) -> dict[str, Any]:
        return self._decode.config(self.source)

    @cached_property
    def run(self) -> RunInfo:
        return self._decode.run(self, self.config)

    @cached_property
    def best(self) -> RolloutScore | None:
        return self._decode.best(self.source)

    @cached_property
    def first(self) -> RolloutScore | None:
        return self._decode.first(self.source)


@dataclass(frozen=True)
class Reparametrization:
    """A stored rollout's policy re-fitted at another resolution when the learner grew.

    Parameters
    ----------
    rollout_index
        Index of the re-parametrized rollout, in the same run; stored rollouts keep the knots
        they were executed with.
    resolution
        Number of knots of the refit; equals ``knots.shape[-1]``.
    knots
        The refit's knot values, shape ``(L,)`` or ``(D, L)``.
    error
        The refit error reported by ``evolve()``.
    iteration
        The learner's iteration at which the grow happened.
    """

    rollout_index: int
    resolution: int
    knots: np.ndarray
    error: float
    iteration: int
