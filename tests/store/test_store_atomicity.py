"""One transaction per rollout: all of it and its learner state, or nothing."""

from __future__ import annotations

import sqlite3
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from evopolctl.errors import StoreError, StoreInputError
from evopolctl.store import Reparametrization, RolloutIndexConflict, RolloutNotFound, RolloutStore

from .conftest import table_counts


def _counts(url) -> dict[str, int]:
    return table_counts(str(url), ("rollouts", "traces", "learner_states", "reparametrizations"))


NOTHING = {"rollouts": 0, "traces": 0, "learner_states": 0, "reparametrizations": 0}


def test_bad_trace_value_writes_neither_rollout_nor_state(store, store_url, run, make_record):
    traces = {"good": np.ones(10), "bad": np.array([object(), 1], dtype=object)}
    with pytest.raises(StoreInputError, match="trace 'bad'"):
        store.record(run.run_id, make_record(0, traces=traces), {"mean": [1.0]})
    assert _counts(store_url) == NOTHING
    assert store.latest_state(run.run_id) is None and store.get_run(run.run_id).n_rollouts == 0


def test_failure_after_rows_were_written_rolls_all_back(store, store_url, run, make_record):
    # A re-parametrization of a rollout that does not exist fails only after the rollout, its
    # traces and its state were inserted; the rollback must take them all away.
    store.record(run.run_id, make_record(0), {"i": 0})
    refit = [Reparametrization(rollout_index=7, resolution=5, knots=np.ones(5), error=0.0, iteration=1)]
    with pytest.raises(RolloutNotFound):
        store.record(run.run_id, make_record(1, traces={"x": np.ones(3)}), {"i": 1}, refit)
    assert _counts(store_url) == {**NOTHING, "rollouts": 1, "learner_states": 1}
    assert store.latest_state(run.run_id) == {"i": 0} and store.get_run(run.run_id).n_rollouts == 1


def test_database_error_inside_record_rolls_all_back(sqlite_only, store, db_path, run, make_record):
    # The database itself refuses the last insert of the transaction (the learner state).
    with sqlite3.connect(db_path) as c:
        c.execute("CREATE TRIGGER refuse BEFORE INSERT ON learner_states "
                  "BEGIN SELECT RAISE(ABORT, 'disk on fire'); END")
    with pytest.raises(StoreError, match="disk on fire"):
        store.record(run.run_id, make_record(0, traces={"x": np.ones(3)}), {"i": 0})
    assert _counts(db_path) == NOTHING
    info = store.get_run(run.run_id)
    assert (info.n_rollouts, info.best_reward, info.resolution) == (0, None, None)


def test_doubled_index_refused(store, run, make_record):
    store.record(run.run_id, make_record(0), {"i": 0})
    with pytest.raises(RolloutIndexConflict, match="stored already"):
        store.record(run.run_id, make_record(0), {"i": "again"})
    with pytest.raises(RolloutIndexConflict, match="skipped"):
        store.record(run.run_id, make_record(2), {"i": 2})
    assert store.latest_state(run.run_id) == {"i": 0}
    assert not isinstance(RolloutIndexConflict("x"), StoreInputError)  # a bug, exit code 1


def test_unique_index_is_a_database_constraint(sqlite_only, store, db_path, run, make_record):
    store.record(run.run_id, make_record(0), {})
    with sqlite3.connect(db_path) as c, pytest.raises(sqlite3.IntegrityError, match="UNIQUE"):
        c.execute("INSERT INTO rollouts (run_id, idx, iteration, resolution, knots, status, "
                  "executor, duration_s, metrics, noiseless, created_at) "
                  "SELECT run_id, idx, iteration, resolution, knots, status, executor, "
                  "duration_s, metrics, noiseless, created_at FROM rollouts")


@pytest.mark.slow
def test_killed_writer_leaves_every_rollout_with_its_state(db_path):
    """SIGKILL at a random instant: whatever was committed is whole, nothing else is there."""
    writer = textwrap.dedent(f"""
        import numpy as np
        from evopolctl.store import RolloutRecord, RolloutStore
        store = RolloutStore({str(db_path)!r})
        run = store.create_run(name="k", task="t", config={{}}, config_hash="h", seed=0)
        print("ready", flush=True)
        traces = {{f"t{{j}}": np.random.default_rng(j).random(16000) for j in range(6)}}
        for i in range(100000):
            store.record(run.run_id, RolloutRecord(i, i, 3, np.ones(3), 1.0, traces=traces), {{"i": i}})
    """)
    proc = subprocess.Popen([sys.executable, "-c", writer], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline() == "ready\n"
    time.sleep(0.8)
    proc.kill()
    proc.wait()
    with RolloutStore(str(db_path), create=False) as store:
        run = store.get_run("k")
        rollouts = store.rollouts(run.run_id)
        assert run.n_rollouts == len(rollouts) > 0
        assert [r.index for r in rollouts] == list(range(run.n_rollouts))
        assert store.latest_state(run.run_id) == {"i": run.n_rollouts - 1}
        assert all(len(r.trace_names) == 6 for r in rollouts)
        assert len(store.traces(run.run_id, run.n_rollouts - 1)) == 6
    assert _counts(db_path)["learner_states"] == run.n_rollouts
