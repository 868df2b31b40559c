"""SQLAlchemy ORM models of the rollout store: the schema, and nothing else.

Rows of these classes never leave :mod:`evopolctl.store.store`; callers get the dataclasses of
:mod:`evopolctl.store.domain`. Every change here needs an alembic migration in
``migrations/versions`` (a test checks that the migrated schema equals these models).
Column types are dialect-neutral: the same models serve SQLite and PostgreSQL. docs/store.md
describes the columns for researchers who query the database directly.
"""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import (
    BigInteger,
    Boolean,
    CheckConstraint,
    DateTime,
    Double,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    MetaData,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column

from evopolctl.store.domain import RolloutStatus, RunStatus

#: Deterministic constraint names, so migrations can address constraints on every dialect.
NAMING_CONVENTION = {
    "ix": "ix_%(column_0_N_label)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


def _one_of(column: str, enum: type) -> str:
    return f"{column} IN ({', '.join(repr(m.value) for m in enum)})"


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING_CONVENTION)


class RunModel(Base):
    """One learning run; ``n_rollouts``, ``best_*`` and ``resolution`` follow its rollouts."""

    __tablename__ = "runs"
    # AUTOINCREMENT: SQLite never gives a deleted run's id to a new one (migration 0005)
    __table_args__ = (CheckConstraint(_one_of("status", RunStatus), name="status"), {"sqlite_autoincrement": True})

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(200), unique=True)
    task: Mapped[str] = mapped_column(String(100))
    status: Mapped[str] = mapped_column(String(16))
    config: Mapped[str] = mapped_column(Text)  # JSON
    config_hash: Mapped[str] = mapped_column(String(128))
    seed: Mapped[int] = mapped_column(BigInteger)
    code_version: Mapped[str] = mapped_column(String(64))
    host: Mapped[str] = mapped_column(String(255))
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    updated_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    n_rollouts: Mapped[int] = mapped_column(Integer)
    best_reward: Mapped[float | None] = mapped_column(Double)
    best_rollout: Mapped[int | None] = mapped_column(Integer)  # a rollout index
    resolution: Mapped[int | None] = mapped_column(Integer)
    # Migration 0004: the lease of the process working on the run (NULL: nobody): a random token, where it
    # runs, and when it last said it is alive (docs/store.md, "Leases").
    lease_token: Mapped[str | None] = mapped_column(String(32))
    lease_host: Mapped[str | None] = mapped_column(String(255))
    lease_pid: Mapped[int | None] = mapped_column(Integer)
    heartbeat_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    # Migration 0003: the comparison group (the config's "group"), a column so runs filter by it.
    group_name: Mapped[str | None] = mapped_column(String(200), index=True)
    # Migration 0006: the user's free-text note on the run (runs note), NULL for none.
    note: Mapped[str | None] = mapped_column(Text)


class RunTagModel(Base):
    """A user's label on a run, ``key=value``; one value per key and run (migration 0003)."""

    __tablename__ = "run_tags"
    __table_args__ = (UniqueConstraint("run_id", "key"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"))
    key: Mapped[str] = mapped_column(String(100))
    value: Mapped[str] = mapped_column(String(500))


class RolloutModel(Base):
    """One executed policy and its outcome; ``idx`` counts 0, 1, 2, ... within the run."""

    __tablename__ = "rollouts"
    __table_args__ = (
        # Doubled rollouts are impossible, and (run_id, idx) lookups are one index probe.
        UniqueConstraint("run_id", "idx"),
        CheckConstraint(_one_of("status", RolloutStatus), name="status"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"))
    idx: Mapped[int] = mapped_column(Integer)
    iteration: Mapped[int] = mapped_column(Integer)
    resolution: Mapped[int] = mapped_column(Integer)
    knots: Mapped[str] = mapped_column(Text)  # JSON: [k, ...] or [[k, ...], ...]
    reward: Mapped[float | None] = mapped_column(Double)  # NULL: non-finite, not ok
    status: Mapped[str] = mapped_column(String(16))
    reason: Mapped[str | None] = mapped_column(Text)
    energy: Mapped[float | None] = mapped_column(Double)
    executor: Mapped[str] = mapped_column(String(255))
    duration_s: Mapped[float] = mapped_column(Double)
    metrics: Mapped[str] = mapped_column(Text)  # JSON object
    noiseless: Mapped[bool] = mapped_column(Boolean)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))


# Migration 0002: the best-N listing reads a run's ok rollouts by descending reward.
Index("ix_rollouts_best", RolloutModel.run_id, RolloutModel.status, RolloutModel.reward)


class TraceModel(Base):
    """One named array recorded during a rollout (see :mod:`evopolctl.store.codec`)."""

    __tablename__ = "traces"
    __table_args__ = (UniqueConstraint("rollout_id", "name"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    rollout_id: Mapped[int] = mapped_column(ForeignKey("rollouts.id", ondelete="CASCADE"))
    name: Mapped[str] = mapped_column(String(100))
    dtype: Mapped[str] = mapped_column(String(16))  # numpy dtype.str, little-endian: "<f8"
    shape: Mapped[str] = mapped_column(Text)  # JSON list of ints
    codec: Mapped[str] = mapped_column(String(32))
    data: Mapped[bytes] = mapped_column(LargeBinary)
    checksum: Mapped[str] = mapped_column(String(64))


class LearnerStateModel(Base):
    """The learner's whole state after a rollout, written in that rollout's transaction."""

    __tablename__ = "learner_states"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    rollout_id: Mapped[int] = mapped_column(
        ForeignKey("rollouts.id", ondelete="CASCADE"), unique=True
    )
    state: Mapped[str] = mapped_column(Text)  # JSON object


class ReparametrizationModel(Base):
    """A stored rollout's policy re-fitted at another resolution when the learner grew."""

    __tablename__ = "reparametrizations"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    rollout_id: Mapped[int] = mapped_column(
        ForeignKey("rollouts.id", ondelete="CASCADE"), index=True
    )
    iteration: Mapped[int] = mapped_column(Integer)
    resolution: Mapped[int] = mapped_column(Integer)
    knots: Mapped[str] = mapped_column(Text)  # JSON, as rollouts.knots
    error: Mapped[float] = mapped_column(Double)
