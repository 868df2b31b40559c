"""Access: the shared secret, challenge-response both ways, refusals logged, loopback by default."""

import os
import socket
import stat
import threading

import pytest

from evopolctl.errors import BadInput
from evopolctl.robot import auth
from evopolctl.robot.client.adapter import make_upload
from evopolctl.robot.bridge.server import BridgeConfig, BridgeServer
from evopolctl.robot.client.session import BridgeClient
from evopolctl.robot.bridge.emulator import MujocoPlant
from evopolctl.robot.client.errors import AbortCode, RobotAborted
from evopolctl.robot.protocol import (
    PROTOCOL_VERSION, Auth, Challenge, ConnectionClosed, Hello, MessageStream, Refused, Upload, Welcome, parse_address,
)

from tests.robot.conftest import SECRET, TIMING, recv_reply

pytestmark = pytest.mark.exclusive  # wall-clock timing (heartbeats, stops within a second)


@pytest.fixture
def config_home(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path))
    monkeypatch.delenv(auth.SECRET_ENV, raising=False)
    return tmp_path


def test_the_secret_file_is_created_owner_only_and_then_reused(config_home):
    secret = auth.load_secret(create=True)
    path = auth.secret_path()
    assert path == config_home / "evopolctl" / "robot-secret"
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert stat.S_IMODE(path.parent.stat().st_mode) == 0o700
    assert len(secret) == 64 and auth.load_secret() == secret == auth.load_secret(create=True)


def test_the_environment_variable_wins_over_the_file(config_home, monkeypatch):
    auth.load_secret(create=True)
    monkeypatch.setenv(auth.SECRET_ENV, "from-the-environment-0123")
    assert auth.load_secret() == b"from-the-environment-0123"


def test_a_secret_file_others_can_read_is_refused(config_home):
    auth.load_secret(create=True)
    os.chmod(auth.secret_path(), 0o644)
    with pytest.raises(BadInput, match="mode 0600"):
        auth.load_secret()


def test_no_secret_anywhere_is_bad_input_naming_both_sources(config_home):
    with pytest.raises(BadInput, match=f"{auth.SECRET_ENV}.*robot emulate"):
        auth.load_secret()
    assert not auth.secret_path().exists()  # a client never creates one


def test_a_short_secret_is_refused(config_home, monkeypatch):
    monkeypatch.setenv(auth.SECRET_ENV, "short")
    with pytest.raises(BadInput, match="at least 16"):
        auth.load_secret()


def test_a_wrong_secret_is_refused_and_the_refusal_logged(bridge):
    server = bridge()
    with pytest.raises(RobotAborted, match="authentication failed") as info:
        with BridgeClient(server.address, b"not-the-secret-at-all-000", TIMING) as client:
            client.connect()
    assert info.value.code is AbortCode.AUTH
    (refused,) = server.events_of("refused")
    assert refused.detail["code"] == "auth" and refused.detail["peer"].startswith("tcp://127.0.0.1:")
    assert not server.events_of("authenticated")


def test_a_client_without_the_secret_is_refused_whatever_it_sends(bridge, short_pattern):
    server = bridge()
    attempts = [
        [Hello(protocol=PROTOCOL_VERSION, client="x", nonce=auth.new_nonce()), Auth(mac=b"\0" * 32)],
        [Hello(protocol=PROTOCOL_VERSION, client="x", nonce=auth.new_nonce()), Auth(mac=b"")],
        [make_upload(short_pattern, "no-auth")],  # straight to an upload
    ]
    for messages in attempts:
        with socket.create_connection(parse_address(server.address), timeout=5) as sock:
            stream = MessageStream(sock)
            try:
                for msg in messages:
                    stream.send(msg)
                    reply = recv_reply(stream)
                assert isinstance(reply, Refused) and reply.code.value == "auth"
            except ConnectionClosed:
                # the upload is far over the pre-auth size limit: the bridge refuses it from its
                # length prefix and closes while the client may still be sending the body
                assert messages[0].kind.value == "upload"
    assert len(server.events_of("refused")) == 3 and not server.events_of("upload")


class _Recorder:
    """A socket that keeps a copy of every byte it receives."""

    def __init__(self, sock: socket.socket, log: bytearray):
        self.sock, self.log = sock, log

    def recv(self, n: int) -> bytes:
        data = self.sock.recv(n)
        self.log.extend(data)
        return data

    def sendall(self, data: bytes) -> None:
        self.sock.sendall(data)


def test_the_secret_never_travels_on_the_wire_and_an_impostor_bridge_is_caught():
    """A listener on loopback that records every byte a client sends while it authenticates."""
    received = bytearray()
    lsock = socket.create_server(("127.0.0.1", 0))
    address = f"tcp://127.0.0.1:{lsock.getsockname()[1]}"
    caps = BridgeServer(MujocoPlant(), SECRET).capabilities

    def fake_bridge():
        conn, _ = lsock.accept()
        with conn:
            conn.settimeout(5)
            stream = MessageStream(_Recorder(conn, received))
            stream.recv()
            stream.send(Challenge(protocol=PROTOCOL_VERSION, bridge="recorder", nonce=auth.new_nonce()))
            stream.recv()
            # an impostor that does not know the secret sends a MAC of its own making
            stream.send(Welcome(mac=b"\1" * 32, session=1, capabilities=caps))
            try:
                while stream.recv():
                    pass
            except Exception:
                pass
        lsock.close()

    th = threading.Thread(target=fake_bridge)
    th.start()
    with pytest.raises(RobotAborted, match="could not prove it knows the secret") as info:
        with BridgeClient(address, SECRET, TIMING) as client:
            client.connect()
    th.join(5)
    assert info.value.code is AbortCode.AUTH
    assert len(received) > 64  # the hello and the auth were recorded
    assert SECRET not in bytes(received) and SECRET.hex().encode() not in bytes(received)


def test_the_client_refuses_a_bridge_of_another_protocol_version(bridge):
    server = bridge(faults=("version@rollout=1",))
    with pytest.raises(RobotAborted, match=f"speaks protocol {PROTOCOL_VERSION + 1}, this client {PROTOCOL_VERSION}") as info:
        with BridgeClient(server.address, SECRET, TIMING) as client:
            client.connect()
    assert info.value.code is AbortCode.VERSION


def test_the_bridge_refuses_a_client_of_another_protocol_version(bridge):
    server = bridge()
    with socket.create_connection(parse_address(server.address), timeout=5) as sock:
        stream = MessageStream(sock)
        stream.send(Hello(protocol=PROTOCOL_VERSION + 1, client="future", nonce=auth.new_nonce()))
        reply = stream.recv()
    assert isinstance(reply, Refused) and reply.code.value == "version"
    assert f"bridge speaks {PROTOCOL_VERSION}, client {PROTOCOL_VERSION + 1}" in server.events_of("refused")[0].detail["reason"]


def test_the_bridge_listens_on_loopback_unless_told_otherwise(bridge):
    assert BridgeConfig().host == "127.0.0.1"
    assert bridge().address.startswith("tcp://127.0.0.1:")


def test_the_bridge_listens_on_ipv6_loopback_when_asked(bridge):
    if not socket.has_ipv6:
        pytest.skip("no IPv6")
    try:
        server = bridge(host="::1")
    except OSError:
        pytest.skip("no ::1 here")
    with BridgeClient(server.address, SECRET, TIMING) as client:
        assert client.connect().protocol == PROTOCOL_VERSION
    assert server.address.startswith("tcp://[::1]:")


def test_an_upload_before_authentication_never_reaches_the_plant(bridge, short_pattern):
    server = bridge()
    up = make_upload(short_pattern, "sneaky")
    assert isinstance(up, Upload)
    with socket.create_connection(parse_address(server.address), timeout=5) as sock:
        MessageStream(sock).send(up)
        assert isinstance(recv_reply(MessageStream(sock)), Refused)
    assert not server.events_of("upload") and not server.events_of("armed")
