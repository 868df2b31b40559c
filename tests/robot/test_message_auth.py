"""After the handshake every message is authenticated: a forged, replayed or reordered one ends the
session and stops the robot, whatever it carried."""

import socket
import threading
import time

import pytest

from evopolctl.robot.client.adapter import make_upload
from evopolctl.robot.client.errors import AbortCode, RobotAborted
from evopolctl.robot.protocol import (
    HEADER, Arm, Armed, ConnectionClosed, Fault, FaultCode, Start, Started, Uploaded, parse_address,
)

from tests.robot.conftest import ATTACKS, Heartbeats, raw_session, recv_reply, robot_executor

pytestmark = pytest.mark.exclusive  # wall-clock timing (heartbeats, stops within a second)


@ATTACKS
def test_a_forged_replayed_or_reordered_message_stops_the_running_robot_and_closes_the_session(
        bridge, short_pattern, attack, words):
    server = bridge(realtime=True)  # 5 s at 1 kHz: the rollout is running when the attack comes
    stream, _ = raw_session(server.address)
    beats = Heartbeats(stream)
    up = make_upload(short_pattern, "attacked")
    for msg, reply in ((up, Uploaded), (Arm(digest=up.digest), Armed), (Start(), Started)):
        stream.send(msg)
        assert isinstance(recv_reply(stream), reply)
    beats.stop()
    stream.sock.sendall(attack(stream))
    t0, fault = time.monotonic(), None
    while time.monotonic() - t0 < 3.0:
        try:
            msg = stream.recv()  # the bridge's own messages still verify under its key
        except ConnectionClosed:
            break
        fault = msg if isinstance(msg, Fault) else fault
    assert time.monotonic() - t0 < 3.0, "the session stayed open"
    assert fault is not None and fault.code is FaultCode.AUTH and words in fault.reason
    (rejected,) = server.events_of("message_rejected")
    assert words in rejected.detail["reason"] and "robot stopped, session closed" in rejected.detail["reason"]
    (stopped,) = server.events_of("rollout_stopped")
    assert stopped.detail["rollout"] == 1 and words in stopped.detail["reason"]
    assert not server.events_of("done") and not server.events_of("estop")  # the forged e-stop was not obeyed
    stream.sock.close()


def test_the_client_and_the_bridge_use_different_keys_so_a_message_cannot_be_reflected(bridge):
    """A bridge's own heartbeat sent back to it fails its MAC (each direction has its own key)."""
    server = bridge()
    stream, _ = raw_session(server.address)
    echo = None
    while echo is None:  # a raw frame of the bridge's, as it came off the wire
        data = stream.sock.recv(1 << 16)
        echo = data if data else None
    stream.sock.sendall(echo)
    t0 = time.monotonic()
    while not server.events_of("message_rejected") and time.monotonic() - t0 < 3.0:
        time.sleep(0.02)
    (rejected,) = server.events_of("message_rejected")
    assert "authentication failed" in rejected.detail["reason"]
    stream.sock.close()


class Tamperer:
    """A relay on loopback between one client and a bridge that flips one bit of the MAC of the
    bridge's ``nth`` message after the welcome, as someone on the robot's network could."""

    def __init__(self, bridge_address: str, nth: int):
        self.bridge = parse_address(bridge_address)
        self.nth = nth
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.address = f"tcp://127.0.0.1:{self.listener.getsockname()[1]}"
        self.tampered = threading.Event()
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self) -> None:
        client, _ = self.listener.accept()
        bridge = socket.create_connection(self.bridge)
        threading.Thread(target=self._copy, args=(client, bridge), daemon=True).start()
        self._tamper(bridge, client)

    @staticmethod
    def _copy(src: socket.socket, dst: socket.socket) -> None:
        try:
            while data := src.recv(1 << 16):
                dst.sendall(data)
        except OSError:
            pass
        finally:
            dst.close()

    def _tamper(self, src: socket.socket, dst: socket.socket) -> None:
        buf, count = b"", 0
        try:
            while data := src.recv(1 << 16):
                buf += data
                while len(buf) >= 4 and len(buf) >= 4 + (size := HEADER.unpack_from(buf)[0]):
                    frame, buf = bytearray(buf[:4 + size]), buf[4 + size:]
                    if count == 2 + self.nth:  # after the challenge and the welcome
                        frame[-1] ^= 1
                        self.tampered.set()
                    count += 1
                    dst.sendall(bytes(frame))
        except OSError:
            pass
        finally:
            dst.close()


def test_the_client_refuses_a_tampered_message_from_the_bridge_and_e_stops(bridge, short_pattern):
    server = bridge()
    relay = Tamperer(server.address, nth=40)
    with pytest.raises(RobotAborted) as info:
        robot_executor(relay.address).run(short_pattern)
    assert relay.tampered.is_set()
    exc = info.value
    assert exc.code is AbortCode.AUTH and "message authentication failed" in exc.reason, exc.reason
    assert exc.metrics["frames_received"] > 0  # the telemetry before it is kept
    (estop,) = server.events_of("estop")  # the client's e-stop (its own messages still verify) stopped the robot
    assert estop.detail["by"] == "client" and "message authentication failed" in estop.detail["reason"]
    assert not server.events_of("done")
