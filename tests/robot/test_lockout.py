"""Unauthenticated connections cannot lock the robot out: a short handshake deadline, a small
pre-auth size limit, and handshakes that never count against the authenticated session."""

import socket
import threading
import time

import pytest

from evopolctl.robot import auth
from evopolctl.robot.bridge.server import MAX_PENDING
from evopolctl.robot.client.session import BridgeClient
from evopolctl.robot.protocol import HEADER, PRE_AUTH_MAX_BYTES, PROTOCOL_VERSION, Hello, Refused, decode, encode, parse_address
from evopolctl.execution import RolloutStatus

from tests.robot.conftest import SECRET, TIMING, assert_same_outcome, robot_executor

pytestmark = pytest.mark.exclusive  # wall-clock timing (heartbeats, stops within a second)


def _closed_within(sock: socket.socket, seconds: float) -> float | None:
    """Seconds until the peer closed ``sock`` (reading and dropping what it sent), or None."""
    t0 = time.monotonic()
    sock.settimeout(0.05)
    while (elapsed := time.monotonic() - t0) < seconds:
        try:
            if not sock.recv(1 << 16):
                return elapsed
        except TimeoutError:
            continue
        except ConnectionResetError:
            return elapsed
    return None


def test_an_idle_connection_is_closed_at_the_handshake_deadline(bridge):
    server = bridge(handshake_timeout=0.5)
    with socket.create_connection(parse_address(server.address)) as sock:
        closed = _closed_within(sock, 3.0)
    assert closed is not None and 0.4 < closed < 1.5
    assert "no handshake within 0.5 s" in server.events_of("handshake_timeout")[0].detail["reason"]


def test_a_slowloris_hello_is_closed_at_the_deadline_however_steadily_its_bytes_come(bridge):
    server = bridge(handshake_timeout=0.5)
    hello = encode(Hello(protocol=PROTOCOL_VERSION, client="slow", nonce=auth.new_nonce()))
    with socket.create_connection(parse_address(server.address)) as sock:
        t0 = time.monotonic()
        try:
            for byte in hello:  # one byte every 50 ms: each read is fast, the whole hello is not
                sock.sendall(bytes([byte]))
                time.sleep(0.05)
        except (BrokenPipeError, ConnectionResetError):
            pass
        closed = time.monotonic() - t0
    assert closed < 1.5 < len(hello) * 0.05
    assert server.events_of("handshake_timeout")


def test_a_length_prefix_over_the_pre_auth_limit_closes_the_connection_without_reading_the_body(bridge):
    server = bridge(handshake_timeout=10.0)
    with socket.create_connection(parse_address(server.address)) as sock:
        sock.sendall(HEADER.pack(64 * 2**20))  # announces 64 MiB; the body is never sent
        t0 = time.monotonic()
        reply = b""
        sock.settimeout(5.0)
        while chunk := sock.recv(1 << 16):
            reply += chunk
        closed = time.monotonic() - t0
    assert closed < 1.0  # at once, not at the 10 s deadline: nothing more was waited for
    refusal = decode(reply[4:])
    assert isinstance(refusal, Refused) and refusal.code.value == "auth"
    assert f"limit {PRE_AUTH_MAX_BYTES}" in refusal.reason and "not read" in refusal.reason
    assert server.events_of("refused")[0].detail["reason"] == refusal.reason


def test_idle_connections_beyond_the_handshake_slots_never_lock_out_the_real_client(bridge):
    server = bridge(handshake_timeout=30.0)  # none of them times out during the test
    idle = [socket.create_connection(parse_address(server.address)) for _ in range(2 * MAX_PENDING)]
    try:
        time.sleep(0.2)
        with BridgeClient(server.address, SECRET, TIMING) as client:
            assert client.connect().protocol == PROTOCOL_VERSION
        assert len(server.events_of("evicted")) >= MAX_PENDING + 1
        assert server.events_of("authenticated") and not [e for e in server.events_of("refused")
                                                          if e.detail["code"] == "busy"]
    finally:
        for sock in idle:
            sock.close()


class Flood:
    """``n`` unauthenticated connections kept open from one thread: half idle, half trickling a
    hello one byte at a time; one the bridge closes is opened again, until :meth:`stop`."""

    def __init__(self, address: str, n: int):
        self.address = parse_address(address)
        self.hello = encode(Hello(protocol=PROTOCOL_VERSION, client="flood", nonce=auth.new_nonce()))
        self.conns: list[tuple[socket.socket, int]] = [(self._open(), 0) for _ in range(n)]
        self.reopened = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _open(self) -> socket.socket:
        sock = socket.create_connection(self.address)
        sock.setblocking(False)
        return sock

    def _run(self) -> None:
        while not self._stop.wait(0.1):
            for k, (sock, sent) in enumerate(self.conns):
                try:
                    if sock.recv(1 << 16) == b"":
                        raise ConnectionResetError
                except BlockingIOError:
                    pass  # still open
                except OSError:
                    sock.close()
                    self.conns[k] = (self._open(), 0)
                    self.reopened += 1
                    continue
                if k % 2 and sent < len(self.hello):
                    try:
                        sock.send(self.hello[sent:sent + 1])
                        self.conns[k] = (sock, sent + 1)
                    except OSError:
                        pass

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()
        for sock, _ in self.conns:
            sock.close()


@pytest.mark.slow
def test_a_flood_of_unauthenticated_connections_neither_aborts_a_running_rollout_nor_locks_out_the_client(
        bridge, short_pattern, short_direct):
    server = bridge(realtime=True)  # 5 s at 1 kHz, and the default 2 s handshake deadline
    ex = robot_executor(server)
    result: dict = {}
    runner = threading.Thread(target=lambda: result.update(out=ex.run(short_pattern)))
    runner.start()
    while not server.events_of("started"):
        time.sleep(0.01)
    flood = Flood(server.address, 24)
    try:
        runner.join(timeout=30)
        out = result["out"]
        assert out.status is RolloutStatus.OK
        assert_same_outcome(out, short_direct)
        assert flood.reopened > 0  # the bridge closed them at the deadline; the flood went on
        with BridgeClient(server.address, SECRET, TIMING) as client:  # and the next session gets in
            assert client.connect().protocol == PROTOCOL_VERSION
    finally:
        flood.stop()
    assert not server.events_of("rollout_stopped")


@pytest.mark.slow
def test_a_client_that_reconnects_right_after_its_session_is_never_refused(bridge):
    """docs/hardware.md: the session a client just closed never makes its next one busy."""
    server = bridge()
    busy = threading.Event()

    def load() -> None:  # a loaded machine: the bridge's reader threads run late
        while not busy.is_set():
            sum(range(1000))

    hog = threading.Thread(target=load, daemon=True)
    hog.start()
    try:
        for _ in range(60):
            with BridgeClient(server.address, SECRET, TIMING) as client:
                client.connect()
    finally:
        busy.set()
    assert [e.detail for e in server.events_of("refused")] == []  # every connect() above returned: none refused
