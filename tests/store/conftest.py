"""Fixtures of the store tests: real SQLite files in tmp_path, no mocks."""

from __future__ import annotations

import numpy as np
import pytest

from evopolctl.store import RolloutRecord, RolloutStore


@pytest.fixture
def db_path(tmp_path):
    return tmp_path / "runs" / "evopol.db"


@pytest.fixture
def store(db_path):
    with RolloutStore(str(db_path)) as s:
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
