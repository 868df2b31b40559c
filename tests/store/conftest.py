"""Fixtures of the store tests: real SQLite files in tmp_path and, where the environment
variable EVOPOL_TEST_POSTGRES names a PostgreSQL server (an admin URL; `.ci/run` starts one),
a fresh PostgreSQL database per test. No mocks."""

from __future__ import annotations

import os
import uuid

import numpy as np
import pytest
import sqlalchemy as sa

from evopolctl.store import RolloutRecord, RolloutStore


@pytest.fixture
def db_path(tmp_path):
    return tmp_path / "runs" / "evopol.db"


POSTGRES_ENV = "EVOPOL_TEST_POSTGRES"


@pytest.fixture
def postgres_url():
    """The URL of a new, empty PostgreSQL database, dropped after the test."""
    admin_url = os.environ.get(POSTGRES_ENV)
    if not admin_url:
        if os.environ.get("CI"):
            pytest.fail(f"CI must run the store tests on PostgreSQL too: set {POSTGRES_ENV}")
        pytest.skip(f"no PostgreSQL server ({POSTGRES_ENV} is unset)")
    name = f"evopol_test_{uuid.uuid4().hex[:12]}"
    admin = sa.create_engine(admin_url, isolation_level="AUTOCOMMIT")
    with admin.connect() as c:
        c.execute(sa.text(f'CREATE DATABASE "{name}"'))
    yield sa.make_url(admin_url).set(database=name).render_as_string(hide_password=False)
    with admin.connect() as c:
        c.execute(sa.text(f'DROP DATABASE "{name}" WITH (FORCE)'))
    admin.dispose()


@pytest.fixture(params=["sqlite", "postgresql"])
def store_url(request, db_path):
    """Each test that takes a store runs on SQLite and on PostgreSQL."""
    if request.param == "sqlite":
        return str(db_path)
    return request.getfixturevalue("postgres_url")


def table_counts(url: str, tables: tuple[str, ...]) -> dict[str, int]:
    """Row counts of ``tables`` in the store at ``url`` (a path or a URL), read with plain SQL."""
    engine = sa.create_engine(url if "://" in url else f"sqlite:///{url}")
    with engine.connect() as c:
        counts = {t: c.execute(sa.text(f"SELECT count(*) FROM {t}")).scalar_one() for t in tables}
    engine.dispose()
    return counts


@pytest.fixture
def sqlite_only(store_url, db_path):
    """For tests of SQLite's own behaviour (WAL, raw sqlite3 access): skip the PostgreSQL run."""
    if store_url != str(db_path):
        pytest.skip("SQLite-specific")


@pytest.fixture
def store(store_url):
    with RolloutStore(store_url) as s:
        yield s


@pytest.fixture
def run(store):
    return store.create_run(name=None, task="function", config={"n_iter": 10}, config_hash="abc", seed=7)


@pytest.fixture
def make_record():
    """Factory of a valid RolloutRecord; keyword arguments override its fields."""

    def make(index: int, **fields) -> RolloutRecord:
        rng = np.random.default_rng(index)
        values = {"iteration": index, "resolution": 4, "knots": rng.random(4),
                  "reward": float(rng.random()), **fields}
        return RolloutRecord(index=index, **values)

    return make
