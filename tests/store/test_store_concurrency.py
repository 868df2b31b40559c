"""WAL and the busy timeout: reading while `learn` writes, a second writer waiting its turn."""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
import textwrap
import threading
import time

import pytest

from evopolctl.store import RolloutStore


def _hold_write_transaction(db_path) -> sqlite3.Connection:
    """Another connection in the middle of a write: an uncommitted rollout of run 1."""
    writer = sqlite3.connect(db_path, isolation_level=None, check_same_thread=False)
    writer.execute("BEGIN IMMEDIATE")
    writer.execute("UPDATE runs SET n_rollouts = 99 WHERE id = 1")
    return writer


def test_reader_in_another_process_reads_while_a_write_is_open(sqlite_only, store, db_path, run, make_record):
    store.record(run.run_id, make_record(0), {"i": 0})
    writer = _hold_write_transaction(db_path)
    reader = textwrap.dedent(f"""
        import json
        from evopolctl.store import RolloutStore
        with RolloutStore({str(db_path)!r}, create=False) as s:
            run = s.get_run(1)
            print(json.dumps([run.n_rollouts, len(s.rollouts(1)), s.latest_state(1)]))
    """)
    try:
        start = time.monotonic()
        out = subprocess.run([sys.executable, "-c", reader], capture_output=True, text=True,
                             timeout=20, check=True).stdout
        elapsed = time.monotonic() - start
    finally:
        writer.execute("ROLLBACK")
        writer.close()
    assert json.loads(out) == [1, 1, {"i": 0}]  # the committed state, not the open write
    assert elapsed < 10  # it did not wait for the writer's lock


def test_second_store_reads_while_a_write_is_open(sqlite_only, store, db_path, run, make_record):
    store.record(run.run_id, make_record(0), {"i": 0})
    writer = _hold_write_transaction(db_path)
    try:
        with RolloutStore(str(db_path), create=False) as reader:
            assert reader.get_run(run.run_id).n_rollouts == 1
            assert [r.index for r in reader.rollouts(run.run_id)] == [0]
    finally:
        writer.execute("ROLLBACK")
        writer.close()


def test_writer_waits_for_another_writers_lock(sqlite_only, store, db_path, run, make_record):
    writer = _hold_write_transaction(db_path)
    threading.Timer(0.5, lambda: (writer.execute("ROLLBACK"), writer.close())).start()
    start = time.monotonic()
    store.record(run.run_id, make_record(0), {"i": 0})  # blocks in BEGIN IMMEDIATE, then writes
    assert time.monotonic() - start >= 0.4
    assert store.get_run(run.run_id).n_rollouts == 1


WRITER = """
import sys
from evopolctl.store import RolloutIndexConflict, RolloutRecord, RolloutStore

pytestmark = pytest.mark.exclusive  # wall-clock timing (heartbeats, stops within a second)
url, run_id, writer, total = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
mine = 0
with RolloutStore(url, create=False) as store:
    while True:
        n = store.get_run(run_id).n_rollouts
        if n >= total:
            break
        record = RolloutRecord(index=n, iteration=n, resolution=2, knots=[0.5, 0.5], reward=0.5,
                               metrics={"writer": writer})
        try:
            store.record(run_id, record, {"n": n + 1, "writer": writer})
            mine += 1
        except RolloutIndexConflict:
            pass
print(mine)
"""


@pytest.mark.slow
def test_several_writers_on_one_run_lose_and_double_nothing(store, store_url, run):
    total, writers = 60, 4
    procs = [subprocess.Popen([sys.executable, "-c", WRITER, store_url, str(run.run_id), str(w), str(total)],
                              stdout=subprocess.PIPE, text=True) for w in range(writers)]
    written = [int(p.communicate(timeout=120)[0]) for p in procs]
    assert all(p.returncode == 0 for p in procs)
    rollouts = store.rollouts(run.run_id)
    assert [r.index for r in rollouts] == list(range(total))
    assert sum(written) == total
    assert sorted(written) == sorted(sum(r.metrics["writer"] == w for r in rollouts) for w in range(writers))
    assert store.latest_state(run.run_id)["n"] == total
