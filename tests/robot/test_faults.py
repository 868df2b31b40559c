"""Every injected fault aborts the rollout with its reason; the emulator and the next rollout go on."""

import time

import numpy as np
import pytest

from evopolctl.errors import BadInput, RolloutAborted
from evopolctl.robot.client.adapter import make_upload
from evopolctl.robot.client.session import BridgeClient, ClientTiming
from evopolctl.robot.client.errors import AbortCode, RobotAborted
from evopolctl.robot.bridge.faults import FaultKind, parse_fault
from evopolctl.robot.protocol import PROTOCOL_VERSION, Arm, Armed, ConnectionClosed, Fault, FaultCode, Refused, Start, Started, Upload, Uploaded
from evopolctl.execution import RolloutStatus

from tests.robot.conftest import SECRET, TIMING, Heartbeats, assert_same_outcome, raw_session, recv_reply, robot_executor

pytestmark = pytest.mark.exclusive  # wall-clock timing (heartbeats, stops within a second)

#: fault spec, abort code, words of the reason, client timing (None: the default of the tests)
CASES = [
    ("drop@rollout=1,at=2.0", AbortCode.CONNECTION, "connection to", None),
    ("delay@rollout=1,at=2.0,for=1.5", AbortCode.TELEMETRY_STALLED, "nothing from the bridge for 0.5 s while running", None),
    ("stop@rollout=1,at=2.0", AbortCode.TELEMETRY_STALLED, "nothing from the bridge for 0.5 s while running", None),
    # telemetry may wait longer than the heartbeat: the lost heartbeat is what is seen
    ("mute@rollout=1,at=2.0", AbortCode.HEARTBEAT, "no heartbeat from the bridge",
     TIMING.model_copy(update={"telemetry_timeout": 3.0})),
    ("gap@rollout=1,at=2.0,frames=5", AbortCode.TELEMETRY_GAP, "frame 2005 arrived after frame 1999: 5 frames lost", None),
    ("nan@rollout=1,at=2.0,channel=current,joint=l_knee", AbortCode.BAD_READING, "non-finite reading current[l_knee]", None),
    ("range@rollout=1,at=2.0,channel=voltage,joint=r_hip_pitch", AbortCode.BAD_READING,
     "voltage[r_hip_pitch] = 144 outside its range [-48, 48]", None),
    ("spring@rollout=1,at=2.0,joint=r_knee", AbortCode.BRIDGE_FAULT,
     "spring_limit): r_knee spring deflection 13.50 deg over its 11.25 deg limit at t = 2.000 s", None),
    ("version@rollout=1", AbortCode.VERSION, f"speaks protocol {PROTOCOL_VERSION + 1}, this client {PROTOCOL_VERSION}", None),
]


@pytest.mark.slow
@pytest.mark.parametrize("spec, code, words, timing", CASES, ids=[c[0].split("@")[0] for c in CASES])
def test_each_fault_aborts_with_its_reason_and_the_next_rollout_runs(bridge, short_pattern, short_direct,
                                                                     spec, code, words, timing):
    server = bridge(faults=(spec,))
    ex = robot_executor(server, timing=timing or TIMING)
    t0 = time.monotonic()
    with pytest.raises(RobotAborted) as info:
        ex.run(short_pattern)
    assert time.monotonic() - t0 < 10.0
    exc = info.value
    assert isinstance(exc, RolloutAborted)
    assert exc.code is code and words in exc.reason, exc.reason
    assert exc.reason.startswith(code.value + ": ")
    kind = parse_fault(spec).kind
    assert any(spec.split(",")[0].split("@")[0] in e.detail["fault"] for e in server.events_of("fault_injected"))
    if kind is not FaultKind.VERSION:
        # the telemetry before the fault is kept, contiguous, and ends before it
        t = exc.traces["t"]
        np.testing.assert_array_equal(t, short_direct.traces["t"][: t.size])
        np.testing.assert_array_equal(exc.traces["current"], short_direct.traces["current"][: t.size])
        assert t[-1] < 2.0 + 0.01 and exc.metrics["frames_received"] == t.size
    # the emulator carries on: the next rollout runs to its end and equals the simulation
    assert_same_outcome(ex.run(short_pattern), short_direct)


def test_a_client_that_detects_a_fault_e_stops_the_bridge_and_the_bridge_logs_it(bridge, short_pattern):
    server = bridge(faults=("nan@rollout=1,at=1.0",))
    with pytest.raises(RobotAborted, match="non-finite"):
        robot_executor(server).run(short_pattern)
    (estop,) = server.events_of("estop")
    assert estop.detail["by"] == "client" and estop.detail["running"] and "non-finite" in estop.detail["reason"]
    assert not server.events_of("done")


def test_a_delay_shorter_than_the_telemetry_timeout_is_no_fault(bridge, short_pattern, short_direct):
    """Late frames are not lost frames: a 0.1 s hold with a 2 s timeout runs to its end unchanged."""
    server = bridge(faults=("delay@rollout=1,at=2.0,for=0.1",))
    out = robot_executor(server, timing=TIMING.model_copy(update={"telemetry_timeout": 2.0})).run(short_pattern)
    assert_same_outcome(out, short_direct)
    assert server.events_of("fault_injected")


@pytest.mark.slow
def test_faults_fire_on_the_rollout_they_name_counting_every_rollout_run(bridge, short_pattern):
    server = bridge(faults=("drop@rollout=2,at=3.0",))
    ex = robot_executor(server)
    assert ex.run(short_pattern).status is RolloutStatus.OK
    with pytest.raises(RobotAborted, match="connection"):
        ex.run(short_pattern)
    assert ex.run(short_pattern).status is RolloutStatus.OK  # rollout 3: the fault fired once
    assert [e.detail["rollout"] for e in server.events_of("fault_injected")] == [2]
    assert server.events_of("fault_injected")[0].detail["t"] == 3.0


def test_a_lost_client_heartbeat_stops_the_robot_side(bridge, short_pattern):
    """A client that goes silent mid-rollout: the bridge stops within its heartbeat timeout."""
    server = bridge(realtime=True)  # 5 s of telemetry at 1 kHz: the rollout is still running when it stops
    stream, welcome = raw_session(server.address)
    beats = Heartbeats(stream)
    up = make_upload(short_pattern, "silent")
    stream.send(up)
    assert isinstance(recv_reply(stream), Uploaded)
    stream.send(Arm(digest=up.digest))
    assert isinstance(recv_reply(stream), Armed)
    stream.send(Start())
    assert isinstance(recv_reply(stream), Started)
    beats.stop()
    t0 = time.monotonic()
    fault = None
    while fault is None and time.monotonic() - t0 < 3.0:
        try:
            msg = stream.recv()
        except ConnectionClosed:
            break
        fault = msg if isinstance(msg, Fault) else None
    assert fault is not None and fault.code is FaultCode.HEARTBEAT_LOST
    assert time.monotonic() - t0 < welcome.capabilities.heartbeat_timeout + 0.5
    (lost,) = server.events_of("heartbeat_lost")
    assert "robot stopped" in lost.detail["reason"] and not server.events_of("done")
    stream.sock.close()


def test_the_bridge_refuses_an_upload_it_will_not_run(bridge, short_pattern):
    server = bridge()
    stream, _ = raw_session(server.address)
    up = make_upload(short_pattern, "tampered")
    joints = up.joints.copy()
    joints[10, 0] += 0.01  # not what the digest says
    stream.send(Upload(**{**up.model_dump(), "joints": joints}))
    reply = recv_reply(stream)
    assert isinstance(reply, Refused) and "digest" in reply.reason
    stream.send(Start())
    assert "not armed" in recv_reply(stream).reason
    assert server.events_of("upload_refused") and not server.events_of("upload")
    stream.sock.close()


def test_a_second_client_is_refused_while_the_robot_is_held(bridge):
    server = bridge()
    stream, _ = raw_session(server.address)
    beats = Heartbeats(stream)  # a live holder: the newcomer's wait for it to end runs out
    with pytest.raises(RobotAborted, match="another session holds the robot") as info:
        with BridgeClient(server.address, SECRET, TIMING) as client:
            client.connect()
    assert info.value.code is AbortCode.REFUSED
    assert server.events_of("refused")[0].detail["code"] == "busy"
    beats.stop()
    stream.sock.close()


@pytest.mark.parametrize("text, words", [
    ("drop", "expected KIND@"), ("boom@rollout=1", "kind"), ("drop@rollout=0", "rollout"),
    ("drop@rollout=1,at", "not key=value"), ("nan@rollout=1,channel=warp", "channel"),
    ("spring@rollout=1,joint=l_hip_roll", "joint"), ("drop@rollout=1,speed=3", "speed"),
])
def test_bad_fault_specs_are_bad_input_naming_the_part(text, words):
    with pytest.raises(BadInput, match=words):
        parse_fault(text)


def test_fault_specs_parse():
    f = parse_fault("delay@rollout=2,at=5.0,for=1.5")
    assert (f.kind, f.rollout, f.at, f.duration) == (FaultKind.DELAY, 2, 5.0, 1.5)
    assert parse_fault("spring@rollout=1,at=2").target_joint == "r_knee"
    assert isinstance(ClientTiming().telemetry_timeout, float)
