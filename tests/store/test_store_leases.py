"""Leases: one live process learns a run; a dead or silent holder never blocks a later one."""

from __future__ import annotations

import os
import socket
import subprocess
import sys

import pytest
import sqlalchemy as sa

from evopolctl.store import RunStatus
from evopolctl.store.errors import LeaseLost, RunLeased

pytestmark = pytest.mark.exclusive  # wall-clock timing (heartbeats, stops within a second)


def test_a_second_holder_is_refused_naming_the_holders_host_and_pid(store, run):
    lease = store.acquire_lease(run.run_id)
    assert store.get_run(run.run_id).status is RunStatus.RUNNING
    assert store.get_run(run.run_id).holder == (socket.gethostname(), os.getpid())
    with pytest.raises(RunLeased, match=f"pid {os.getpid()} on host {socket.gethostname()}"):
        store.acquire_lease(run.run_id)
    store.renew_lease(lease)  # the holder is unharmed
    store.release_lease(lease, RunStatus.INTERRUPTED)
    assert store.get_run(run.run_id).status is RunStatus.INTERRUPTED and store.get_run(run.run_id).holder is None
    store.release_lease(store.acquire_lease(run.run_id), RunStatus.FINISHED)  # free again


def test_a_killed_holder_on_this_host_blocks_nobody_and_reads_interrupted(store, run, store_url):
    """A holder that died without releasing (SIGKILL): its pid no longer exists."""
    child = subprocess.run([sys.executable, "-c", (
        "import sys; from evopolctl.store import RolloutStore\n"
        f"s = RolloutStore({store_url!r}, create=False); s.acquire_lease({run.run_id}); print('held')\n"
        "import os, signal; os.kill(os.getpid(), signal.SIGKILL)")], capture_output=True, text=True, timeout=60)
    assert child.returncode == -9 and "held" in child.stdout
    dead = store.get_run(run.run_id)
    assert dead.status is RunStatus.INTERRUPTED and dead.holder is None  # `runs list` shows it so
    store.release_lease(store.acquire_lease(run.run_id), RunStatus.FINISHED)


def test_a_holder_whose_heartbeat_went_stale_loses_the_run(store, run, store_url, monkeypatch):
    """On another host nobody can see the process: the heartbeat's age decides."""
    lease = store.acquire_lease(run.run_id)
    engine = sa.create_engine(store_url if "://" in store_url else f"sqlite:///{store_url}")
    with engine.begin() as c:
        c.execute(sa.text("UPDATE runs SET lease_host = 'elsewhere', heartbeat_at = :t WHERE id = :id"),
                  {"t": "2020-01-01 00:00:00", "id": run.run_id})
    engine.dispose()
    assert store.get_run(run.run_id).status is RunStatus.INTERRUPTED
    taker = store.acquire_lease(run.run_id)
    with pytest.raises(LeaseLost):
        store.renew_lease(lease)
    store.release_lease(lease, RunStatus.FAILED)  # the loser's release changes nothing
    assert store.get_run(run.run_id).status is RunStatus.RUNNING
    store.release_lease(taker, RunStatus.FINISHED)
    assert store.get_run(run.run_id).status is RunStatus.FINISHED


def test_the_lease_ttl_comes_from_the_environment(monkeypatch):
    from evopolctl.errors import BadInput
    from evopolctl.store.store import LEASE_TTL_S, lease_ttl

    assert lease_ttl() == LEASE_TTL_S
    monkeypatch.setenv("EVOPOL_LEASE_TTL_S", "2.5")
    assert lease_ttl() == 2.5
    monkeypatch.setenv("EVOPOL_LEASE_TTL_S", "soon")
    with pytest.raises(BadInput, match="EVOPOL_LEASE_TTL_S"):
        lease_ttl()


def _heartbeat_ahead(store_url: str, run_id: int, seconds: float) -> None:
    """The lease as a holder on a host whose clock runs ``seconds`` ahead writes it."""
    from datetime import datetime, timedelta, timezone

    at = (datetime.now(timezone.utc) + timedelta(seconds=seconds)).strftime("%Y-%m-%d %H:%M:%S.%f")
    engine = sa.create_engine(store_url if "://" in store_url else f"sqlite:///{store_url}")
    with engine.begin() as c:
        c.execute(sa.text("UPDATE runs SET lease_token = 'other', lease_host = 'elsewhere', lease_pid = 1, "
                          "heartbeat_at = :t, status = 'running' WHERE id = :id"), {"t": at, "id": run_id})
    engine.dispose()


def test_a_dead_holder_whose_clock_ran_ahead_blocks_only_for_the_ttl_on_this_clock(store, run, store_url, monkeypatch):
    """heartbeat -3583 s ago: a holder on a host an hour ahead died; its heartbeat, in the
    future here, has no age, and stays unchanged for the TTL on this clock: it is stale."""
    import time

    monkeypatch.setenv("EVOPOL_LEASE_TTL_S", "0.5")
    _heartbeat_ahead(store_url, run.run_id, 3583)
    t0 = time.monotonic()
    lease = store.acquire_lease(run.run_id)
    assert 0.5 <= time.monotonic() - t0 < 5
    store.release_lease(lease, RunStatus.FINISHED)


def test_a_live_holder_whose_clock_runs_ahead_keeps_the_run(store, run, store_url, monkeypatch):
    import threading

    monkeypatch.setenv("EVOPOL_LEASE_TTL_S", "1")
    _heartbeat_ahead(store_url, run.run_id, 3583)
    stop = threading.Event()

    def renew() -> None:  # the holder's heartbeat, every quarter of the TTL
        while not stop.wait(0.25):
            _heartbeat_ahead(store_url, run.run_id, 3583)

    beats = threading.Thread(target=renew)
    beats.start()
    try:
        with pytest.raises(RunLeased, match="pid 1 on host elsewhere .heartbeat 358[34] s ahead of this host's clock"):
            store.acquire_lease(run.run_id)
    finally:
        stop.set()
        beats.join()
