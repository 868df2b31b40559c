"""RolloutStore: the only door to the database of runs, rollouts, traces and learner states.

The store knows nothing of tasks or learners: it takes and returns the dataclasses of
:mod:`evopolctl.store.domain`. Every database access runs in :meth:`RolloutStore._session`,
one transaction each, and SQLAlchemy's errors leave it as the project's exceptions.
"""

from __future__ import annotations

import collections
import fnmatch
import itertools
import math
import operator
import os
import signal
import socket
import sqlite3
import threading
import time
import uuid
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import datetime, timezone
from typing import Any

import numpy as np
from sqlalchemy import Select, bindparam, case, delete, event, func, insert, or_, select, tuple_, update
from sqlalchemy.exc import IntegrityError, OperationalError, SQLAlchemyError
from sqlalchemy.orm import Session, sessionmaker

import evopolctl
from evopolctl.errors import RunNotFound, StoreError, StoreInputError, control_character
from evopolctl.gcpause import paused_gc
from evopolctl.store import codec
from evopolctl.store.database import (
    BUSY_TIMEOUT_S,
    DEFAULT_DB,
    WAL_CHECKPOINT_PAGES,
    WRITE,
    describe,
    open_engine,
    resolve_url,
    schema_revision,
    scrub,
    sqlite_path,
    upgrade,
)
from evopolctl.store.domain import (
    Lease,
    ListedRun,
    Reparametrization,
    Rollout,
    RolloutRecord,
    RolloutScore,
    RolloutStatus,
    RunInfo,
    RunRow,
    RunStatus,
)
from evopolctl.store.errors import (DuplicateRunName, LeaseLost, RolloutIndexConflict, RolloutNotFound, RunDeleted,
                                    RunLeased)
from evopolctl.store.models import (
    LearnerStateModel,
    ReparametrizationModel,
    RolloutModel,
    RunModel,
    RunTagModel,
    TraceModel,
)

__all__ = ["DEFAULT_DB", "RolloutStore", "resolve_url", "schema_revision", "upgrade"]

_SEED_RANGE = range(-(2**63), 2**63)  # BIGINT (run ids fit it too)

#: A lease whose heartbeat is older than this is stale (its holder is taken for dead), s.
#: ``EVOPOL_LEASE_TTL_S`` overrides it (tests use a short one).
LEASE_TTL_S = 30.0


def lease_ttl() -> float:
    """The lease time-to-live in force, s (:data:`LEASE_TTL_S` or ``EVOPOL_LEASE_TTL_S``)."""
    value = os.environ.get("EVOPOL_LEASE_TTL_S")
    try:
        ttl = float(value) if value else LEASE_TTL_S
    except ValueError:
        raise StoreInputError(f"EVOPOL_LEASE_TTL_S={value!r}: give seconds, e.g. 30") from None
    if not (math.isfinite(ttl) and ttl > 0):
        raise StoreInputError(f"EVOPOL_LEASE_TTL_S={value!r}: give a positive number of seconds")
    return ttl


def _alive(host: str | None, pid: int | None) -> bool:
    """Whether the lease holder may still live: on another host we cannot tell (True); here,
    whether the process exists."""
    if host != socket.gethostname() or pid is None:
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: it exists
        return True
    return True


def _lease_live(row: RunModel, now: datetime) -> bool:
    """Whether the run's lease is held by a live process: renewed within the TTL, and its
    process not known to be dead."""
    if row.lease_token is None or row.heartbeat_at is None:
        return False
    age = (now - _utc(row.heartbeat_at)).total_seconds()
    return age < lease_ttl() and _alive(row.lease_host, row.lease_pid)

# record()'s statements, built once: building a SQLAlchemy statement costs more than running it.
_RUNS = RunModel.__table__
_INSERT_ROLLOUT = insert(RolloutModel.__table__).returning(RolloutModel.__table__.c.id)
_INSERT_TRACE = insert(TraceModel.__table__)
_INSERT_STATE = insert(LearnerStateModel.__table__)
_INSERT_REFIT = insert(ReparametrizationModel.__table__)
# Advances the run by one rollout; matches no row unless the rollout's index is the next one.
_ADVANCE = (
    update(_RUNS)
    .where(_RUNS.c.id == bindparam("run"), _RUNS.c.n_rollouts == bindparam("index"))
    .values(n_rollouts=bindparam("count"), updated_at=bindparam("now"),
            resolution=bindparam("knots_now"))
)
# The same for an ok rollout, which competes for best. All SET expressions see the row before
# the update, so both compare against the old best.
_BETTER = or_(_RUNS.c.best_reward.is_(None), _RUNS.c.best_reward < bindparam("reward"))
_ADVANCE_BEST = _ADVANCE.values(
    best_reward=case((_BETTER, bindparam("reward")), else_=_RUNS.c.best_reward),
    best_rollout=case((_BETTER, bindparam("index")), else_=_RUNS.c.best_rollout),
)

# list_runs' and runs_with_scores' statements (a run's columns, and its best and first rollouts'
# scores), and scores_at's.
_ROLLOUTS = RolloutModel.__table__
_BEST, _FIRST = _ROLLOUTS.alias("best_of_run"), _ROLLOUTS.alias("first_of_run")
_SCORE_COLUMNS = ("idx", "status", "reward", "energy", "metrics", "resolution")
_LISTED = select(_RUNS)
_WITH_SCORES = (
    select(_RUNS, *(_BEST.c[c].label(f"at_best_{c}") for c in _SCORE_COLUMNS),
           *(_FIRST.c[c].label(f"at_first_{c}") for c in _SCORE_COLUMNS))
    .outerjoin(_BEST, (_BEST.c.run_id == _RUNS.c.id) & (_BEST.c.idx == _RUNS.c.best_rollout))
    .outerjoin(_FIRST, (_FIRST.c.run_id == _RUNS.c.id) & (_FIRST.c.idx == 0))
)
_SCORES = select(_ROLLOUTS.c.run_id, *(_ROLLOUTS.c[c].label(f"at_{c}") for c in _SCORE_COLUMNS))
# where a _WITH_SCORES row holds the best rollout's and the first's columns
_BEST_AT = slice(len(_RUNS.c), len(_RUNS.c) + len(_SCORE_COLUMNS))
_FIRST_AT = slice(_BEST_AT.stop, _BEST_AT.stop + len(_SCORE_COLUMNS))


class RolloutStore:
    """Runs, their rollouts with traces, learner states and re-parametrizations.

    Parameters
    ----------
    db
        A SQLite path or SQLAlchemy URL; None for ``EVOPOL_DB`` or ``runs/evopol.db``
        (see :func:`~evopolctl.store.database.resolve_url`).
    create
        Whether a new database (or missing SQLite file, and its folder) is created at the
        current schema. Reading commands pass False: a missing file is then an error.

    Raises
    ------
    StoreInputError
        Not a database, a missing file with ``create=False``, or a database of other tables.
    SchemaVersionError
        The database's schema is older (``evopolctl db upgrade``) or newer than this code's.
    """

    def __init__(self, db: str | None = None, *, create: bool = True):
        self._engine, url = open_engine(db, create=create)
        self._url = url
        self.location = describe(url)
        path = sqlite_path(url)
        self._checkpointer = None if path is None else _Checkpointer(path)
        if path is not None:
            event.listen(self._engine, "connect", _no_autocheckpoint)
            self._engine.dispose()  # the connection open_engine checked the schema on still checkpoints
        #: The resolved URL, password included, for worker processes that open the same store.
        self.url = url.render_as_string(hide_password=False)
        self._sessions = sessionmaker(self._engine)

    def close(self) -> None:
        """Release the database's connections (after the checkpoint in progress, if any)."""
        if self._checkpointer is not None:
            self._checkpointer.close()
        self._engine.dispose()

    def __enter__(self) -> RolloutStore:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"RolloutStore({self.location!r})"

    @contextmanager
    def _session(self, *, write: bool = False) -> Iterator[Session]:
        """One transaction: committed when the block ends, rolled back when it raises."""
        try:
            with self._sessions.begin() as session:
                if write:
                    session.connection(execution_options={WRITE: True})
                yield session
        except SQLAlchemyError as exc:
            raise self._error(exc) from exc

    def _error(self, exc: SQLAlchemyError) -> StoreError:
        cause = scrub(str(getattr(exc, "orig", None) or exc), self._url)
        if isinstance(exc, OperationalError) and "locked" in cause:
            return StoreError(
                f"{self.location} is locked: another process kept it busy for more than "
                f"{BUSY_TIMEOUT_S:g} s ({cause})"
            )
        if isinstance(exc, OperationalError) and "readonly" in cause:
            return StoreInputError(
                f"{self.location} is read-only (the file, its folder or the file system): "
                f"it can be read but not written ({cause})"
            )
        return StoreError(f"{self.location}: {cause}")

    # -- runs ----------------------------------------------------------------------------

    def create_run(
        self, *, name: str | None, task: str, config: dict, config_hash: str, seed: int,
        name_prefix: str | None = None,
    ) -> RunInfo:
        """Create a run with status ``pending`` and no rollouts.

        Parameters
        ----------
        name
            Unique, not all digits (those are run ids); None names the run
            ``f"{name_prefix}-{run_id}"`` (the prefix defaults to ``task``), with a further
            ``-2``, ``-3`` ... where another run has taken that name (by ``runs rename``).
        name_prefix
            What a default name starts with: the experiment's name, when it has one.
        config
            The experiment's configuration, stored as JSON.

        Raises
        ------
        DuplicateRunName
            Another run has the name.
        StoreInputError
            An empty or all-digit name, an empty task, a seed outside 64 bits, a config that
            is not JSON.
        """
        if name is not None:
            _run_name(name)
        if not task:
            raise StoreInputError("a run needs a task name")
        seed = operator.index(seed)
        if seed not in _SEED_RANGE:
            raise StoreInputError(f"seed {seed} does not fit in 64 bits")
        now = _now()
        row = {
            "name": name if name is not None else f"unnamed-{uuid.uuid4().hex}",
            "task": task,
            "status": RunStatus.PENDING.value,
            "config": codec.to_json(dict(config), "run config"),
            "config_hash": str(config_hash),
            "seed": seed,
            "code_version": evopolctl.__version__,
            "host": socket.gethostname(),
            "created_at": now,
            "updated_at": now,
            "n_rollouts": 0,
            "group_name": None if config.get("group") is None else printable("group", str(config["group"]), MAX_NAME_CHARS),
        }
        with self._session(write=True) as s:
            try:
                run_id = s.execute(insert(RunModel).returning(RunModel.id), row).scalar_one()
                if name is None:
                    name = self._free_name(s, f"{name_prefix or task}-{run_id}")
                    s.execute(update(RunModel).where(RunModel.id == run_id).values(name=name))
            except IntegrityError:
                raise DuplicateRunName(
                    f"a run named {name!r} exists in {self.location}; choose another name"
                ) from None
            return self._run_info(s, self._run_row(s, run_id))

    @staticmethod
    def _free_name(s: Session, name: str) -> str:
        """``name``, or ``name-2``, ``name-3`` ... the first no run has."""
        taken = set(s.scalars(select(RunModel.name).where(RunModel.name.startswith(name, autoescape=True))))
        return next(c for c in itertools.chain([name], (f"{name}-{k}" for k in itertools.count(2))) if c not in taken)

    def get_run(self, ref: int | str) -> RunInfo:
        """A run by id (an int or a digit string) or by name.

        Raises
        ------
        RunNotFound
            No run has that id or name.
        """
        with self._session() as s:
            if isinstance(ref, str) and not (ref.isascii() and ref.isdigit()):
                row = s.scalars(select(RunModel).where(RunModel.name == ref)).one_or_none()
                if row is None:
                    raise RunNotFound(f"no run named {ref!r} in {self.location}")
                return self._run_info(s, row)
            run_id = int(ref) if isinstance(ref, str) else _count(ref, "run id")
            if run_id not in _SEED_RANGE:  # ids are 64-bit at most: the database could not compare it
                raise self._run_not_found(run_id)
            return self._run_info(s, self._run_row(s, run_id))

    def list_runs(
        self,
        *,
        status: Sequence[RunStatus | str] = (),
        task: str | None = None,
        group: str | None = None,
        tags: Mapping[str, str] | None = None,
        name: str | None = None,
        since: datetime | None = None,
        group_prefix: str | None = None,
        config_hash: str | None = None,
    ) -> list[RunInfo]:
        """The runs that pass every filter given, oldest first (no filter: all runs).

        Parameters
        ----------
        status
            Any of these statuses, as read (a ``running`` run whose holder died is ``interrupted``).
        task, group
            This task name; this comparison group (the indexed ``group_name`` column: only
            the matching runs are read).
        tags
            Every one of these ``key: value`` tags.
        name
            A shell-style pattern (``*``, ``?``, ``[...]``) the whole name matches, case-sensitive.
        since
            Created at or after this moment (a naive datetime is taken as UTC).
        group_prefix
            A group whose name starts with this, case-sensitive (a study's points: ``STUDY:``).
        config_hash
            Learned from the experiment of this :meth:`~evopolctl.config.Experiment.config_hash`.
        """
        return [_run_info(row, tags_of, read) for row, read, tags_of in
                self._listed(_LISTED, status=status, task=task, group=group, tags=tags, name=name, since=since,
                             group_prefix=group_prefix, config_hash=config_hash)]

    def runs_with_scores(self, **filters: Any) -> list[ListedRun]:
        """The runs :meth:`list_runs` gives for the same ``filters``, each with the scores of
        its best rollout and of rollout 0: one statement (a probe of the ``(run_id, idx)``
        index per rollout), so that a listing of 10 000 runs can be filtered on their best
        metrics and sorted by their headlines without reading rollouts run by run. Each
        run's config document and its rollouts' metrics are decoded when first asked for
        (:class:`~evopolctl.store.domain.ListedRun`)."""
        listed = self._listed(_WITH_SCORES, **filters)
        with paused_gc():
            return [ListedRun(read, tags, row, _Listed) for row, read, tags in listed]

    def _listed(self, query: Select, *, status: Sequence[RunStatus | str] = (), name: str | None = None,
                group_prefix: str | None = None,
                **filters: Any) -> list[tuple[Any, RunRow, dict[str, str]]]:
        """(the row read, its :class:`RunRow`, its tags) of the runs :meth:`list_runs`'s filters
        admit, read with ``query`` (the runs' columns, and whatever else it selects); the leases
        of all are judged at one moment."""
        query = _filtered(query.order_by(RunModel.id), group_prefix=group_prefix, **filters)
        wanted = {_enum(RunStatus, v, "run status") for v in status}
        with paused_gc(), self._session() as s:  # thousands of rows and runs, no cycles among them
            result = s.execute(query)
            # as named tuples: a Row's attribute costs a microsecond, some 20 of them per run
            plain = collections.namedtuple("Listed", result.keys())._make
            rows = [row for row in map(plain, result) if (name is None or fnmatch.fnmatchcase(row.name, name))
                    and (group_prefix is None or row.group_name.startswith(group_prefix))]
            tags_of = self._tags(s, [row.id for row in rows])
            now = _now()
            runs = [(row, _run_row_of(row, now), tags_of.get(row.id, {})) for row in rows]
        # the status a reader sees depends on the lease, so it is filtered after reading
        return [run for run in runs if not wanted or run[1].status in wanted]

    def run_rows(self, *, status: Sequence[RunStatus | str] = (), task: str | None = None,
                 group: str | None = None, tags: Mapping[str, str] | None = None) -> list[RunRow]:
        """The listing columns of the runs that pass every filter given, oldest first: as
        :meth:`list_runs` without decoding config documents or reading tags, so that a page
        of a large store can be sorted and cut before its runs are read (:meth:`runs_by_id`)."""
        wanted = {_enum(RunStatus, v, "run status") for v in status}
        query = _filtered(select(*(getattr(RunModel, c) for c in _ROW_COLUMNS)).order_by(RunModel.id),
                          task=task, group=group, tags=tags)
        now = _now()
        with self._session() as s:
            rows = [_run_row_of(row, now) for row in s.execute(query)]
        return [row for row in rows if not wanted or row.status in wanted]

    def runs_by_id(self, run_ids: Sequence[int]) -> list[RunInfo]:
        """The runs of these ids, in the order given; an id of no run is left out."""
        ids = [operator.index(i) for i in run_ids]
        found: dict[int, RunInfo] = {}
        with self._session() as s:
            for start in range(0, len(ids), 250):  # a database limits the parameters of one statement
                rows = list(s.scalars(select(RunModel).where(RunModel.id.in_(ids[start:start + 250]))))
                tags_of = self._tags(s, [row.id for row in rows])
                found.update((row.id, _run_info(row, tags_of.get(row.id, {}))) for row in rows)
        return [found[i] for i in ids if i in found]

    def groups(self) -> list[str]:
        """The comparison groups of the store, in the order of their first runs (one column is read)."""
        query = (select(RunModel.group_name).where(RunModel.group_name.is_not(None))
                 .group_by(RunModel.group_name).order_by(func.min(RunModel.id)))
        with self._session() as s:
            return list(s.scalars(query))

    def rename_run(self, run_id: int, name: str) -> RunInfo:
        """Give a run another name; its id, rollouts and everything else stay.

        Raises
        ------
        DuplicateRunName
            Another run has the name.
        StoreInputError
            An empty or all-digit name.
        """
        _run_name(name)
        with self._session(write=True) as s:
            row = self._run_row(s, run_id)
            if row.name != name:
                try:
                    s.execute(update(RunModel).where(RunModel.id == run_id).values(name=name))
                except IntegrityError:
                    raise DuplicateRunName(
                        f"a run named {name!r} exists in {self.location}; choose another name"
                    ) from None
                s.refresh(row)
            return self._run_info(s, row)

    def tag_run(self, run_id: int, tags: Mapping[str, str]) -> RunInfo:
        """Set ``key: value`` tags on a run (a key it has already gets the new value).

        Raises
        ------
        StoreInputError
            An empty key, a key with ``=`` or longer than 100 characters, a value longer than
            500.
        """
        checked = {_tag_key(k): _tag_value(k, v) for k, v in tags.items()}
        with self._session(write=True) as s:
            row = self._run_row(s, run_id)
            if checked:
                s.execute(delete(RunTagModel).where(RunTagModel.run_id == run_id,
                                                    RunTagModel.key.in_(list(checked))))
                s.execute(insert(RunTagModel), [{"run_id": run_id, "key": k, "value": v}
                                                for k, v in checked.items()])
            return self._run_info(s, row)

    def note_run(self, run_id: int, note: str | None) -> RunInfo:
        """Set a run's free-text note (it replaces the one it had); None or ``""`` removes it.

        Raises
        ------
        StoreInputError
            More than 10000 characters, or a control character other than a newline or a tab.
        """
        if note:
            printable("note", note.replace("\n", " ").replace("\t", " "), MAX_NOTE_CHARS)
        with self._session(write=True) as s:
            row = self._run_row(s, run_id)
            s.execute(update(RunModel).where(RunModel.id == run_id).values(note=note or None, updated_at=_now()))
            s.refresh(row)
            return self._run_info(s, row)

    def untag_run(self, run_id: int, keys: Sequence[str]) -> RunInfo:
        """Remove the tags with these keys from a run (keys it has not are ignored)."""
        with self._session(write=True) as s:
            row = self._run_row(s, run_id)
            s.execute(delete(RunTagModel).where(RunTagModel.run_id == run_id, RunTagModel.key.in_(list(keys))))
            return self._run_info(s, row)

    def _tags(self, s: Session, run_ids: Sequence[int]) -> dict[int, dict[str, str]]:
        found: dict[int, dict[str, str]] = {}
        # In chunks: a database limits the parameters of one statement.
        for start in range(0, len(run_ids), 500):
            for run_id, key, value in s.execute(
                select(RunTagModel.run_id, RunTagModel.key, RunTagModel.value)
                .where(RunTagModel.run_id.in_(run_ids[start:start + 500]))
                .order_by(RunTagModel.key)
            ):
                found.setdefault(run_id, {})[key] = value
        return found

    def _run_info(self, s: Session, row: RunModel) -> RunInfo:
        return _run_info(row, self._tags(s, [row.id]).get(row.id, {}))

    def set_status(self, run_id: int, status: RunStatus | str) -> None:
        """Set a run's status (``running``, ``interrupted``, ``finished``, ``failed``)."""
        status = _enum(RunStatus, status, "run status")
        with self._session(write=True) as s:
            result = s.execute(
                update(RunModel)
                .where(RunModel.id == run_id)
                .values(status=status.value, updated_at=_now())
            )
            if result.rowcount == 0:
                raise self._run_not_found(run_id)

    def update_config(self, run_id: int, config: dict) -> RunInfo:
        """Replace a run's stored config (e.g. to record a change its resume allowed)."""
        text = codec.to_json(dict(config), "run config")
        with self._session(write=True) as s:
            result = s.execute(update(RunModel).where(RunModel.id == run_id).values(config=text, updated_at=_now()))
            if result.rowcount == 0:
                raise self._run_not_found(run_id)
            return self._run_info(s, self._run_row(s, run_id))

    # -- leases: one process learns a run at a time -------------------------------------

    def acquire_lease(self, run_id: int) -> Lease:
        """Hold ``run_id`` for this process and mark it ``running``.

        A lease is free when nobody holds it, or its holder's heartbeat is older than
        :func:`lease_ttl`, or its holder is a process of this host that no longer exists
        (killed): a dead holder never blocks a later resume.

        Raises
        ------
        RunLeased
            A live process holds the run; the message names its host and pid.
        """
        token = uuid.uuid4().hex
        host, pid = socket.gethostname(), os.getpid()
        dead = self._outlived_heartbeat_ahead(run_id)
        with self._session(write=True) as s:
            row = self._run_row(s, run_id)
            now = _now()
            if _lease_live(row, now) and (row.lease_token, row.heartbeat_at) != dead:
                age = (now - _utc(row.heartbeat_at)).total_seconds()
                beat = f"heartbeat {age:.0f} s ago" if age >= 0 else \
                    f"heartbeat {-age:.0f} s ahead of this host's clock, and still renewed"
                raise RunLeased(f"run {run_id} ({row.name}) is being learned by pid {row.lease_pid} on host "
                                f"{row.lease_host} ({beat}): wait for it to stop, or stop it")
            # Conditional on the lease seen, so two processes racing for it cannot both win.
            won = s.execute(
                update(RunModel).where(RunModel.id == run_id, _same(RunModel.lease_token, row.lease_token))
                .values(lease_token=token, lease_host=host, lease_pid=pid, heartbeat_at=now,
                        status=RunStatus.RUNNING.value, updated_at=now)).rowcount
            if not won:
                raise RunLeased(f"run {run_id} ({row.name}) was taken by another process just now")
        return Lease(run_id, token, host, pid)

    def _outlived_heartbeat_ahead(self, run_id: int) -> tuple[str, datetime] | None:
        """The lease of ``run_id`` if its heartbeat is ahead of this host's clock (the holder's
        clock runs ahead) and stays unchanged for the TTL measured here: its holder is dead.

        Such a heartbeat has no age on this clock, and would otherwise block the run for the
        whole skew. A live holder renews it every quarter of the TTL: then None, and the lease
        is judged as any other.
        """
        def seen() -> tuple[str | None, datetime | None, bool]:
            with self._session() as s:
                row = self._run_row(s, run_id)
                ahead = _lease_live(row, _now()) and _utc(row.heartbeat_at) > _now()
                return row.lease_token, row.heartbeat_at, ahead

        token, beat, ahead = seen()
        if not ahead:
            return None
        ttl = lease_ttl()
        deadline = time.monotonic() + ttl
        while time.monotonic() < deadline:
            time.sleep(min(1.0, ttl / 8))
            if seen()[:2] != (token, beat):
                return None
        return token, beat

    def renew_lease(self, lease: Lease) -> None:
        """The holder's heartbeat.

        Raises
        ------
        LeaseLost
            Another process took the run over (this one's heartbeat had gone stale).
        """
        with self._session(write=True) as s:
            renewed = s.execute(update(RunModel).where(RunModel.id == lease.run_id, RunModel.lease_token == lease.token)
                                .values(heartbeat_at=_now())).rowcount
            if not renewed and s.get(RunModel, lease.run_id) is None:
                raise RunDeleted(lease.run_id)
        if not renewed:
            raise LeaseLost(f"run {lease.run_id}: another process took it over; this one stops")

    def release_lease(self, lease: Lease, status: RunStatus) -> None:
        """Give the run up with its final ``status``; nothing changes if the lease was lost."""
        status = _enum(RunStatus, status, "run status")
        with self._session(write=True) as s:
            s.execute(update(RunModel).where(RunModel.id == lease.run_id, RunModel.lease_token == lease.token)
                      .values(status=status.value, lease_token=None, lease_host=None, lease_pid=None,
                              heartbeat_at=None, updated_at=_now()))

    def delete_run(self, run_id: int) -> None:
        """Delete a run with all its rollouts, traces, states and re-parametrizations."""
        with self._session(write=True) as s:
            # The foreign keys cascade (SQLite's are switched on in database.py).
            if s.execute(delete(RunModel).where(RunModel.id == run_id)).rowcount == 0:
                raise self._run_not_found(run_id)

    def _run_row(self, s: Session, run_id: int) -> RunModel:
        row = s.get(RunModel, run_id)
        if row is None:
            raise self._run_not_found(run_id)
        return row

    def _run_not_found(self, run_id: int) -> RunNotFound:
        return RunNotFound(f"no run with id {run_id} in {self.location}")

    # -- writing rollouts ----------------------------------------------------------------

    def record(
        self,
        run_id: int,
        rollout: RolloutRecord,
        state: Mapping[str, Any],
        reparametrizations: Sequence[Reparametrization] = (),
    ) -> None:
        """Store a rollout and the learner state it produced, in one transaction.

        The rollout, its traces, ``state``, the ``reparametrizations`` and the run's
        ``n_rollouts``, ``best_*`` and ``resolution`` are written together or not at all.

        Parameters
        ----------
        rollout
            Its ``index`` must be the run's ``n_rollouts``.
        state
            The learner's whole state, stored as JSON (numpy arrays become lists, numpy
            scalars numbers; floats exact). :meth:`latest_state` returns it.
        reparametrizations
            Re-fits of rollouts of this run (this one included) made by a grow.

        Raises
        ------
        RolloutIndexConflict
            ``rollout.index`` is not the run's next index (a doubled or skipped rollout).
        RunNotFound
            No such run.
        StoreInputError
            A value that cannot be stored (checked before anything is written).
        """
        self.write(run_id, encode_rollout(rollout, state, reparametrizations))

    def write(self, run_id: int, encoded: EncodedRollout) -> None:
        """:meth:`record` a rollout that :func:`encode_rollout` has encoded (perhaps in a
        worker process, so that the one writer only writes). Same transaction, same errors."""
        row, traces, state_json, refits = encoded.row, encoded.traces, encoded.state_json, encoded.refits
        now = _now()
        with self._session(write=True) as s:
            # Advancing n_rollouts only from the expected index serialises writers on the run
            # row: a doubled rollout finds the count moved and writes nothing.
            advance = {"run": run_id, "index": row["idx"], "count": row["idx"] + 1,
                       "now": now, "knots_now": row["resolution"], "reward": row["reward"]}
            ok = row["status"] == RolloutStatus.OK.value
            if s.execute(_ADVANCE_BEST if ok else _ADVANCE, advance).rowcount == 0:
                raise self._index_conflict(s, run_id, row["idx"])
            rollout_id = s.execute(
                _INSERT_ROLLOUT, {**row, "run_id": run_id, "created_at": now}
            ).scalar_one()
            if traces:
                s.execute(_INSERT_TRACE, [
                    {"rollout_id": rollout_id, "name": name, "dtype": t.dtype,
                     "shape": codec.to_json(t.shape, "trace shape"), "codec": t.codec,
                     "data": t.data, "checksum": t.checksum}
                    for name, t in traces
                ])
            s.execute(_INSERT_STATE, {"rollout_id": rollout_id, "state": state_json})
            if refits:
                ids = self._rollout_ids(s, run_id, {index for index, _ in refits})
                s.execute(_INSERT_REFIT, [
                    {**columns, "rollout_id": ids[index]} for index, columns in refits
                ])
            _fault_point(row["idx"])
        if self._checkpointer is not None:
            self._checkpointer.wrote(sum(len(t.data) for _, t in traces) + len(state_json) + len(row["metrics"]))

    def _index_conflict(self, s: Session, run_id: int, index: int) -> StoreError:
        n = self._run_row(s, run_id).n_rollouts
        return RolloutIndexConflict(
            f"run {run_id} has {n} rollouts, so the next is index {n}, not {index}: "
            + ("that rollout is stored already" if index < n else "rollouts would be skipped")
        )

    def _rollout_ids(self, s: Session, run_id: int, indices: set[int]) -> dict[int, int]:
        ids = dict(s.execute(
            select(RolloutModel.idx, RolloutModel.id)
            .where(RolloutModel.run_id == run_id, RolloutModel.idx.in_(indices))
        ).all())
        missing = sorted(indices - ids.keys())
        if missing:
            raise RolloutNotFound(f"run {run_id} has no rollout {missing[0]}")
        return ids

    # -- reading rollouts ----------------------------------------------------------------

    def latest_state(self, run_id: int) -> dict | None:
        """The learner state stored with the run's last rollout; None before the first."""
        with self._session() as s:
            text = s.scalars(
                select(LearnerStateModel.state)
                .join(RolloutModel, LearnerStateModel.rollout_id == RolloutModel.id)
                .where(RolloutModel.run_id == run_id)
                .order_by(RolloutModel.idx.desc())
                .limit(1)
            ).first()
            if text is None:
                self._run_row(s, run_id)
                return None
            return codec.from_json(text, f"the learner state of run {run_id}")

    def rollouts(self, run_id: int, *, best: int | None = None, start: int = 0, told: bool = False) -> list[Rollout]:
        """A run's rollouts from index ``start`` on, by index.

        Parameters
        ----------
        best
            If given, only the ``best`` ok rollouts with the highest rewards, best first
            (ties by index).
        told
            Only the rollouts the learner was told of (``aborted`` attempts left out): item i
            is then the learner's rollout i, whatever faults interrupted the run.
        """
        query = select(RolloutModel).where(RolloutModel.run_id == run_id)
        if told:
            query = query.where(RolloutModel.status != RolloutStatus.ABORTED.value)
        if start:
            query = query.where(RolloutModel.idx >= start)
        if best is None:
            query = query.order_by(RolloutModel.idx)
        else:
            if operator.index(best) < 0:
                raise StoreInputError(f"best must be a count of rollouts, got {best}")
            query = (
                query.where(RolloutModel.status == RolloutStatus.OK.value,
                            RolloutModel.reward.is_not(None))
                .order_by(RolloutModel.reward.desc(), RolloutModel.idx)
                .limit(best)
            )
        with self._session() as s:
            self._run_row(s, run_id)
            return self._with_trace_names(s, query)

    def scores(self, run_id: int, *, start: int = 0) -> list[RolloutScore]:
        """What a run's rollouts from index ``start`` on scored, by index: :meth:`rollouts`
        without knots or trace names, what a page that follows a learning run polls for.

        Raises
        ------
        RunNotFound
        """
        query = _SCORES.where(_ROLLOUTS.c.run_id == run_id, _ROLLOUTS.c.idx >= start).order_by(_ROLLOUTS.c.idx)
        with self._session() as s:
            self._run_row(s, run_id)
            return [_score(row[1:], run_id) for row in s.execute(query)]

    def rollout(self, run_id: int, index: int) -> Rollout:
        """One rollout of a run.

        Raises
        ------
        RolloutNotFound, RunNotFound
        """
        query = select(RolloutModel).where(RolloutModel.run_id == run_id, RolloutModel.idx == index)
        with self._session() as s:
            found = self._with_trace_names(s, query)
            if not found:
                raise self._rollout_not_found(s, run_id, index)
            return found[0]

    def scores_at(self, wanted: Sequence[tuple[int, int]]) -> dict[tuple[int, int], RolloutScore]:
        """The scores of the rollouts at these ``(run_id, index)`` places, by place; a place with none is left out."""
        pairs = sorted(set(wanted))
        found: dict[tuple[int, int], RolloutScore] = {}
        with self._session() as s:
            for start in range(0, len(pairs), 250):  # a database limits the parameters of one statement
                # one row-value IN, a probe of the (run_id, idx) index each: building an OR of
                # 250 comparisons cost SQLAlchemy more than the database took to answer it
                query = _SCORES.where(tuple_(_ROLLOUTS.c.run_id, _ROLLOUTS.c.idx).in_(pairs[start:start + 250]))
                for row in s.execute(query):
                    found[(row.run_id, row.at_idx)] = _score(row[1:], row.run_id)
        return found

    def _with_trace_names(self, s: Session, query: Select) -> list[Rollout]:
        rows = s.scalars(query).all()
        names: dict[int, list[str]] = {row.id: [] for row in rows}
        if rows:
            ids = query.with_only_columns(RolloutModel.id)
            for rollout_id, name in s.execute(
                select(TraceModel.rollout_id, TraceModel.name)
                .where(TraceModel.rollout_id.in_(ids))
                .order_by(TraceModel.id)
            ):
                names[rollout_id].append(name)
        return [_rollout(row, tuple(names[row.id])) for row in rows]

    def _rollout_not_found(self, s: Session, run_id: int, index: int) -> RolloutNotFound:
        n = self._run_row(s, run_id).n_rollouts
        return RolloutNotFound(
            f"run {run_id} has no rollout {index}; its rollouts are 0 to {n - 1}"
            if n else f"run {run_id} has no rollout {index}; it has no rollouts yet"
        )

    def traces(
        self, run_id: int, index: int, names: Sequence[str] | None = None
    ) -> dict[str, np.ndarray]:
        """A rollout's traces (all, or those named), each verified against its checksum.

        Raises
        ------
        TraceCorrupted
            A trace's bytes do not match its checksum; the message names the trace.
        StoreInputError
            A name the rollout has no trace of; also RolloutNotFound and RunNotFound.
        """
        with self._session() as s:
            rollout_id = s.scalars(
                select(RolloutModel.id)
                .where(RolloutModel.run_id == run_id, RolloutModel.idx == index)
            ).one_or_none()
            if rollout_id is None:
                raise self._rollout_not_found(s, run_id, index)
            query = select(TraceModel).where(TraceModel.rollout_id == rollout_id)
            if names is not None:
                query = query.where(TraceModel.name.in_(list(names)))
            rows = {row.name: row for row in s.scalars(query.order_by(TraceModel.id))}
            missing = [n for n in names or () if n not in rows]
            if missing:
                stored = s.scalars(
                    select(TraceModel.name).where(TraceModel.rollout_id == rollout_id)
                ).all()
                raise StoreInputError(
                    f"rollout {index} of run {run_id} has no trace {missing[0]!r} "
                    f"(it has: {', '.join(stored) or 'none'})"
                )
            return {
                name: codec.decode_trace(
                    f"trace {name!r} of rollout {index} of run {run_id}", rows[name].dtype,
                    tuple(codec.from_json(rows[name].shape, f"the shape of trace {name!r}")), rows[name].codec,
                    rows[name].data, rows[name].checksum,
                )
                for name in (rows if names is None else names)
            }

    def reparametrizations(self, run_id: int) -> list[Reparametrization]:
        """A run's re-parametrizations, in the order they were recorded."""
        with self._session() as s:
            self._run_row(s, run_id)
            return [
                Reparametrization(
                    rollout_index=index, resolution=p.resolution,
                    knots=codec.knots_from_json(p.knots, f"the re-fitted knots of rollout {index} of run {run_id}"),
                    error=p.error, iteration=p.iteration,
                )
                for p, index in s.execute(
                    select(ReparametrizationModel, RolloutModel.idx)
                    .join(RolloutModel, ReparametrizationModel.rollout_id == RolloutModel.id)
                    .where(RolloutModel.run_id == run_id)
                    .order_by(ReparametrizationModel.id)
                )
            ]


# -- SQLite's WAL checkpoints ------------------------------------------------------------


def _no_autocheckpoint(dbapi_connection, _record) -> None:
    # after database.py's settings: the store's connections leave checkpoints to _Checkpointer
    dbapi_connection.execute("PRAGMA wal_autocheckpoint = 0")


class _Checkpointer:
    """Copies a SQLite store's write-ahead log into the database file on a thread of its own.

    SQLite's automatic checkpoint runs inside the commit that crosses its threshold: one
    :meth:`RolloutStore.record` in about 80 paid for copying 64 MiB and two fsyncs (some
    200 ms, 40 % of record()'s mean time). The store's connections therefore do not
    checkpoint; after record() has committed about :data:`WAL_CHECKPOINT_PAGES` WAL frames (pages),
    this thread runs a PASSIVE checkpoint on a connection of its own, which blocks neither the
    writer nor readers (sqlite3 releases the GIL while it runs), as the next rollout is computed.
    What is committed and when it is durable does not change: synchronous=NORMAL makes a commit
    durable at the next checkpoint either way. The last connection to close checkpoints the rest.

    Parameters
    ----------
    path
        The SQLite database file.
    """

    _PAGE = 4096
    #: WAL frames a commit of record() writes besides its payload: the run row, the tables' and
    #: indexes' leaves it touches (measured: 8.4 frames per rollout of experiment 1, whose
    #: payload is under a page; 198 with 768 kB of traces, 188 pages of payload).
    _FRAMES_PER_COMMIT = 10

    def __init__(self, path) -> None:
        self._path = str(path)
        self._pending = 0  # WAL frames committed since the last checkpoint was asked for
        self._wake = threading.Event()
        self._stop = False
        self._thread: threading.Thread | None = None
        self._pid = os.getpid()

    def wrote(self, n_bytes: int) -> None:
        """Count a commit of ``n_bytes`` of payload; wake the thread once enough are in the WAL."""
        self._pending += -(-n_bytes // self._PAGE) + self._FRAMES_PER_COMMIT
        if self._pending < WAL_CHECKPOINT_PAGES:
            return
        self._pending = 0
        if self._thread is None or self._pid != os.getpid():  # first use, or a forked child
            self._pid, self._stop = os.getpid(), False
            self._wake = threading.Event()
            self._thread = threading.Thread(target=self._run, name="evopolctl-wal-checkpoint", daemon=True)
            self._thread.start()
        self._wake.set()

    def _run(self) -> None:
        connection = sqlite3.connect(self._path, timeout=BUSY_TIMEOUT_S, isolation_level=None,
                                     check_same_thread=False)
        try:
            while True:
                self._wake.wait()
                self._wake.clear()
                if self._stop:
                    return
                try:
                    connection.execute("PRAGMA wal_checkpoint(PASSIVE)").fetchall()
                except sqlite3.Error:
                    pass  # a busy or vanished database: the next checkpoint, or the last close, copies it
        finally:
            connection.close()

    def close(self) -> None:
        """Stop the thread (after the checkpoint it is running, if any)."""
        if self._thread is not None and self._pid == os.getpid():
            self._stop = True
            self._wake.set()
            self._thread.join()
        self._thread = None


# -- rows <-> domain objects ------------------------------------------------------------


#: Fault injection for the crash tests: the process SIGKILLs itself inside the transaction of
#: the rollout with this index, after all its rows are written and before the commit.
FAULT_ENV = "EVOPOL_FAULT_SIGKILL_IN_COMMIT"


@dataclass(frozen=True)
class EncodedRollout:
    """A rollout, its learner state and re-parametrizations as :meth:`RolloutStore.write`
    stores them: rows, encoded traces and JSON, checked (:func:`encode_rollout`)."""

    row: dict[str, Any]
    traces: list[tuple[str, codec.EncodedTrace]]
    state_json: str
    refits: list[tuple[int, dict[str, Any]]]


def encode_rollout(rollout: RolloutRecord, state: Mapping[str, Any],
                   reparametrizations: Sequence[Reparametrization] = ()) -> EncodedRollout:
    """Check and encode what :meth:`RolloutStore.record` stores; touches no database.

    Raises
    ------
    StoreInputError
        A value that cannot be stored.
    """
    return EncodedRollout(
        row=_rollout_row(rollout),
        traces=[(name, codec.encode_trace(f"trace {_trace_name(name)!r}", value))
                for name, value in rollout.traces.items()],
        state_json=codec.to_json(dict(state), "learner state"),
        refits=[_refit_row(r) for r in reparametrizations])


def _fault_point(index: int) -> None:
    target = os.environ.get(FAULT_ENV)
    if target is not None and int(target) == index:
        os.kill(os.getpid(), signal.SIGKILL)


def _now() -> datetime:
    return datetime.now(timezone.utc)


def _utc(moment: datetime) -> datetime:
    # SQLite keeps no time zone (the store writes UTC only); PostgreSQL answers in the
    # session's zone.
    return moment.astimezone(timezone.utc) if moment.tzinfo else moment.replace(tzinfo=timezone.utc)


def _enum(kind: type, value: Any, what: str) -> Any:
    try:
        return kind(value)
    except ValueError:
        raise StoreInputError(
            f"{what} {value!r}: must be one of {', '.join(m.value for m in kind)}"
        ) from None


def _count(value: Any, what: str, least: int = 0) -> int:
    try:
        count = operator.index(value)
    except TypeError:
        raise StoreInputError(f"{what} must be an integer, got {value!r}") from None
    if count < least:
        raise StoreInputError(f"{what} must be at least {least}, got {count}")
    return count


def _finite_or_none(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def _trace_name(name: Any) -> str:
    if not isinstance(name, str) or not 0 < len(name) <= 100:
        raise StoreInputError(f"trace name {name!r}: must be a string of 1 to 100 characters")
    return name


def _rollout_row(r: RolloutRecord) -> dict[str, Any]:
    """Validated column values of a rollout (all but run, id and time)."""
    index = _count(r.index, "rollout index")
    what = f"rollout {index}"
    status = _enum(RolloutStatus, r.status, f"{what}: status")
    reward = float(r.reward)
    if status is RolloutStatus.OK and not math.isfinite(reward):
        raise StoreInputError(f"{what}: an ok rollout needs a finite reward, got {reward}")
    resolution = _count(r.resolution, f"{what}: resolution", least=1)
    return {
        "idx": index,
        "iteration": _count(r.iteration, f"{what}: iteration"),
        "resolution": resolution,
        "knots": codec.knots_to_json(r.knots, resolution, what),
        "reward": _finite_or_none(reward),
        "status": status.value,
        "reason": None if r.reason is None else str(r.reason),
        "energy": _finite_or_none(r.energy),
        "executor": str(r.executor),
        "duration_s": float(r.duration_s),
        "metrics": codec.to_json(dict(r.metrics), f"{what}: metrics"),
        "noiseless": bool(r.noiseless),
    }


def _refit_row(p: Reparametrization) -> tuple[int, dict[str, Any]]:
    """The re-parametrized rollout's index, and validated column values but the rollout's id."""
    index = _count(p.rollout_index, "re-parametrization: rollout index")
    what = f"re-parametrization of rollout {index}"
    resolution = _count(p.resolution, f"{what}: resolution", least=1)
    error = float(p.error)
    if not math.isfinite(error):
        raise StoreInputError(f"{what}: the error must be finite, got {error}")
    return index, {
        "iteration": _count(p.iteration, f"{what}: iteration"),
        "resolution": resolution,
        "knots": codec.knots_to_json(p.knots, resolution, what),
        "error": error,
    }


def _same(column, value):
    return column.is_(None) if value is None else column == value


#: Most characters of a run's or a group's name (the columns' length).
MAX_NAME_CHARS = 200
#: Characters of a run's note (runs note) at most.
MAX_NOTE_CHARS = 10_000


def printable(what: str, text: str, limit: int) -> str:
    """``text`` if it has at most ``limit`` characters and no control character (a newline or
    an escape would rewrite the terminal of whoever lists it), else StoreInputError."""
    if len(text) > limit:
        raise StoreInputError(f"{what} {text[:20]!r}...: at most {limit} characters, got {len(text)}")
    bad = control_character(text)
    if bad is not None:
        raise StoreInputError(f"{what} {text[:40]!r}: has the control character {bad!r}; names are printed text")
    return text


def _run_name(name: Any) -> str:
    if not isinstance(name, str) or not name or (name.isascii() and name.isdigit()):
        raise StoreInputError(f"run name {name!r}: give a name that is not empty or a number")
    return printable("run name", name, MAX_NAME_CHARS)


def _tag_key(key: Any) -> str:
    if not isinstance(key, str) or not 0 < len(key) <= 100 or "=" in key:
        raise StoreInputError(f"tag key {key!r}: must be 1 to 100 characters without '='")
    return printable("tag key", key, 100)


def _tag_value(key: str, value: Any) -> str:
    value = str(value)
    if len(value) > 500:
        raise StoreInputError(f"tag {key!r}: the value may have at most 500 characters, got {len(value)}")
    return printable(f"tag {key!r}", value, 500)


def _filtered(query: Select, *, task: str | None = None, group: str | None = None,
              tags: Mapping[str, str] | None = None, since: datetime | None = None,
              group_prefix: str | None = None, config_hash: str | None = None) -> Select:
    """``query`` over runs narrowed by :meth:`RolloutStore.list_runs`'s filters done in SQL."""
    if task is not None:
        query = query.where(RunModel.task == task)
    if group is not None:
        query = query.where(RunModel.group_name == group)
    if group_prefix is not None:  # LIKE is case-blind in SQLite: list_runs tests it exactly
        query = query.where(RunModel.group_name.startswith(group_prefix, autoescape=True))
    if config_hash is not None:
        query = query.where(RunModel.config_hash == config_hash)
    for key, value in (tags or {}).items():
        query = query.where(RunModel.id.in_(
            select(RunTagModel.run_id).where(RunTagModel.key == key, RunTagModel.value == value)))
    if since is not None:
        query = query.where(RunModel.created_at >= _utc(since))
    return query


#: The columns of a :class:`RunRow` (and the lease's, to read its status).
_ROW_COLUMNS = ("id", "name", "task", "status", "group_name", "n_rollouts", "best_reward", "best_rollout",
                "created_at", "updated_at", "lease_token", "lease_host", "lease_pid", "heartbeat_at")


def _status_read(row: Any, now: datetime) -> tuple[RunStatus, bool]:
    """(the status a reader should believe, whether the lease is live) of a run's row."""
    status, live = RunStatus(row.status), _lease_live(row, now)
    if status is RunStatus.RUNNING and not live:
        status = RunStatus.INTERRUPTED  # its process died without saying so
    return status, live


def _run_row_of(row: Any, now: datetime) -> RunRow:
    status, live = _status_read(row, now)
    return RunRow(run_id=row.id, name=row.name, task=row.task, status=status, group=row.group_name,
                  n_rollouts=row.n_rollouts, best_reward=row.best_reward, best_rollout=row.best_rollout,
                  created_at=_utc(row.created_at), updated_at=_utc(row.updated_at), live=live)


def _config(row: Any) -> dict[str, Any]:
    return codec.from_json(row.config, f"the config of run {row.id}")


def _run_info(row: Any, tags: Mapping[str, str], read: RunRow | None = None,
              config: dict[str, Any] | None = None) -> RunInfo:
    # row: a RunModel, or a row of the runs table's columns (list_runs reads no ORM objects);
    # read: its RunRow, if made already (a listing judges all its runs' leases at one moment);
    # config: its config document, if decoded already
    read = _run_row_of(row, _now()) if read is None else read
    return RunInfo(
        run_id=row.id, name=row.name, task=row.task, status=read.status,
        holder=(row.lease_host, row.lease_pid) if read.live else None,
        config=_config(row) if config is None else config, config_hash=row.config_hash, seed=row.seed,
        code_version=row.code_version, host=row.host, created_at=read.created_at,
        updated_at=read.updated_at, n_rollouts=row.n_rollouts,
        best_reward=row.best_reward, best_rollout=row.best_rollout, resolution=row.resolution,
        group=row.group_name, tags=dict(tags), note=row.note,
    )


class _Listed:
    """How a :class:`ListedRun` of :meth:`RolloutStore.runs_with_scores` decodes the rest of
    its row (its ``source``): one for all, so that a listing makes no object per run for it."""

    config = staticmethod(_config)

    @staticmethod
    def run(listed: ListedRun, config: dict[str, Any]) -> RunInfo:
        return _run_info(listed.source, listed.tags, listed.row, config)

    @staticmethod
    def best(row: Any) -> RolloutScore | None:
        return _score(row[_BEST_AT], row.id)

    @staticmethod
    def first(row: Any) -> RolloutScore | None:
        return _score(row[_FIRST_AT], row.id)


def _score(values: Sequence[Any], run_id: int) -> RolloutScore | None:
    """The score of a rollout of ``run_id`` from its :data:`_SCORE_COLUMNS`' values, in that
    order (all None where an outer join found no rollout: then None)."""
    index, status, reward, energy, metrics, resolution = values
    if index is None:
        return None
    return RolloutScore(index, RolloutStatus(status), math.nan if reward is None else reward, energy,
                        codec.from_json(metrics, f"the metrics of rollout {index} of run {run_id}"), resolution)


def _rollout(row: RolloutModel, trace_names: tuple[str, ...]) -> Rollout:
    return Rollout(
        run_id=row.run_id, index=row.idx, iteration=row.iteration, resolution=row.resolution,
        knots=codec.knots_from_json(row.knots, f"the knots of rollout {row.idx} of run {row.run_id}"),
        reward=math.nan if row.reward is None else row.reward,
        status=RolloutStatus(row.status), reason=row.reason, energy=row.energy,
        executor=row.executor, duration_s=row.duration_s, metrics=codec.from_json(row.metrics, f"the metrics of rollout {row.idx} of run {row.run_id}"),
        noiseless=row.noiseless, created_at=_utc(row.created_at), trace_names=trace_names,
    )
