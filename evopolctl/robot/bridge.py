"""The robot side of the protocol: a bridge server in front of a :class:`Plant`.

On COMAN the plant is the real-time controller (Xenomai, RTnet, 1 kHz) and the bridge is a
separate process beside it; here the plant is the MuJoCo model (:mod:`evopolctl.robot.emulator`).
The bridge lets one authenticated session at a time hold the robot (an unauthenticated
connection cannot lock others out): handshake (challenge-response on the shared secret),
then upload -> arm -> start -> telemetry -> done, any number of times, until BYE.

What the bridge does on its own, whatever the client says:

- refuses an upload that is not at its control rate, too long, not finite, outside the joint
  limits, or whose digest does not match its content;
- watches every spring deflection reading (link minus motor encoder on the SEA joints) and
  e-stops past the mechanical limit (FAULT spring_limit);
- stops the robot when no message from the client arrived within ``heartbeat_timeout``
  (FAULT heartbeat_lost), whether idle, armed or running;
- logs every connection, refusal, upload (with its digest), rollout, fault and e-stop
  (:attr:`BridgeServer.events`, the ``evopolctl.robot.bridge`` logger, and a JSON-lines file).

Injected faults (:mod:`evopolctl.robot.faults`) act on the stream, as a broken link or sensor
would; the plant's physics is not changed by them.
"""

from __future__ import annotations

import json
import logging
import queue
import socket
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from evopolctl.coman import DRIVE, JOINT_NAMES, SEA_DEFLECTION_LIMIT, SEA_JOINTS, joint_limit_arrays
from evopolctl.robot import auth
from evopolctl.robot.faults import Fault, FaultKind
from evopolctl.robot.protocol import (
    CHANNELS, DEFAULT_PORT, PROTOCOL_VERSION, Arm, Armed, Auth, Bye, Capabilities, Challenge, ConnectionClosed,
    Done, EStop, FaultCode, Heartbeat, Hello, MessageStream, ProtocolError, ReadingRange, RefusalCode, Refused,
    Start, Started, Stopped, Telemetry, Upload, Uploaded, Welcome, format_address, upload_digest,
)
from evopolctl.robot.protocol import Fault as FaultMsg
from evopolctl.robot.safety import NO_LOAD_SPEED

logger = logging.getLogger("evopolctl.robot.bridge")

_SEA_COLUMNS = np.array([JOINT_NAMES.index(j) for j in SEA_JOINTS])
_READING_FAULTS = (FaultKind.NAN, FaultKind.RANGE, FaultKind.SPRING)
#: Connections open at once (handshakes included); one authenticated session holds the robot.
MAX_CONNECTIONS = 8


class BridgeConfig(BaseModel):
    """Settings of a bridge. Times in s."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    host: str = Field("127.0.0.1", description="Address to listen on (loopback unless told otherwise).")
    port: int = Field(DEFAULT_PORT, ge=0, le=65535, description="TCP port; 0 picks a free one.")
    heartbeat_interval: float = Field(0.1, gt=0, description="Both ends send a heartbeat this often.")
    heartbeat_timeout: float = Field(0.5, gt=0, description="A peer silent this long is lost.")
    frames_per_chunk: int = Field(10, ge=1, le=1000, description="Telemetry frames per message.")
    realtime: bool = Field(True, description="Stream at the control rate (False: as fast as the link allows).")
    handshake_timeout: float = Field(5.0, gt=0, description="Each handshake step.")
    max_duration: float = Field(60.0, gt=0, description="Longest pattern accepted.")
    faults: tuple[Fault, ...] = ()


@dataclass(frozen=True)
class PlantRun:
    """What the plant measured over one rollout (k frames at the control period).

    ``channels`` holds every channel of :data:`~evopolctl.robot.protocol.CHANNELS`, (k, *shape);
    ``status`` is ``ok`` or ``failed`` (the robot fell; ``reason`` says how).
    """

    t: np.ndarray
    channels: dict[str, np.ndarray]
    status: str
    reason: str | None

    @property
    def n(self) -> int:
        return int(self.t.shape[0])


class Plant(Protocol):
    """The controller behind a bridge."""

    name: str
    emulated: bool
    control_period: float

    def reading_ranges(self) -> list[ReadingRange]:
        """Plausible readings per channel (a reading outside is a sensor fault)."""

    def run(self, upload: Upload) -> PlantRun:
        """Execute an uploaded pattern (called at ARM; the frames are streamed at START)."""


@dataclass(frozen=True)
class BridgeEvent:
    """One line of the bridge's log: seconds since the bridge started, an event name, details."""

    time: float
    event: str
    detail: dict[str, Any]


@dataclass(frozen=True)
class _Stop:
    """How a rollout stream ended early: ``close`` ends the session too."""

    reason: str
    close: bool


class _Gone:
    """Queued by a session's reader thread when the client's connection ends."""

    def __init__(self, reason: str):
        self.reason = reason


class BridgeServer:
    """A bridge listening for clients (``start()`` / ``stop()``, or a context manager).

    Parameters
    ----------
    plant : Plant
    secret : bytes
        The shared secret.
    config : BridgeConfig, optional
    log_path : Path, optional
        Also append every event to this JSON-lines file.
    """

    def __init__(self, plant: Plant, secret: bytes, config: BridgeConfig | None = None, log_path: Path | None = None):
        self.plant = plant
        self.secret = secret
        self.config = config or BridgeConfig()
        self.log_path = log_path
        self._events: list[BridgeEvent] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._listener: socket.socket | None = None
        self._accept_thread: threading.Thread | None = None
        self._open: set[_Session] = set()
        self._holder: _Session | None = None  # the authenticated session that holds the robot
        self._sessions = 0
        self._rollouts = 0
        self._fired: set[int] = set()
        self._t0 = time.monotonic()
        lo, hi = joint_limit_arrays()
        self.capabilities = Capabilities(
            bridge=plant.name, emulated=plant.emulated, protocol=PROTOCOL_VERSION,
            control_rate_hz=1.0 / plant.control_period, joint_names=list(JOINT_NAMES), sea_joints=list(SEA_JOINTS),
            joint_limits=np.column_stack([lo, hi]), velocity_limit=NO_LOAD_SPEED, current_limit=DRIVE.current_limit,
            voltage_limit=DRIVE.voltage_limit, spring_deflection_limit=SEA_DEFLECTION_LIMIT, channels=list(CHANNELS),
            ranges=plant.reading_ranges(), max_samples=int(round(self.config.max_duration / plant.control_period)) + 1,
            frames_per_chunk=self.config.frames_per_chunk, heartbeat_interval=self.config.heartbeat_interval,
            heartbeat_timeout=self.config.heartbeat_timeout)

    # -- life cycle ----------------------------------------------------------------------

    def __enter__(self) -> BridgeServer:
        return self.start()

    def __exit__(self, *exc_info: object) -> None:
        self.stop()

    def start(self) -> BridgeServer:
        """Bind, listen and serve in a background thread."""
        cfg = self.config
        family = socket.AF_INET6 if ":" in cfg.host else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((cfg.host, cfg.port))
        sock.listen(4)
        sock.settimeout(0.1)  # the accept loop polls the stop flag
        self._listener = sock
        self.log("listening", address=self.address, faults=[f.spec() for f in cfg.faults])
        self._accept_thread = threading.Thread(target=self._accept_loop, name="bridge-accept", daemon=True)
        self._accept_thread.start()
        return self

    @property
    def address(self) -> str:
        """``tcp://HOST:PORT`` the bridge listens on (with the real port when 0 was asked)."""
        host, port = self._listener.getsockname()[:2]
        return format_address(host, port)

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    def stop(self) -> None:
        """Stop listening, end the session in progress, join the threads."""
        self._stop.set()
        if self._accept_thread is not None:
            self._accept_thread.join(timeout=5.0)
        if self._listener is not None:
            self._listener.close()
        with self._lock:
            sessions = list(self._open)
        for session in sessions:
            session.close()
            session.join()
        self.log("stopped")

    def _accept_loop(self) -> None:
        while not self._stop.is_set():
            try:
                sock, peer = self._listener.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            peer_s = format_address(*peer[:2])
            self.log("connected", peer=peer_s)
            with self._lock:
                self._open = {s for s in self._open if s.alive}
                full = len(self._open) >= MAX_CONNECTIONS
                if not full:
                    self._sessions += 1
                    session = _Session(self, sock, peer_s, self._sessions)
                    self._open.add(session)
                    session.start()
            if full:
                _refuse_busy(self, sock, peer_s, f"{MAX_CONNECTIONS} connections are open")

    def claim(self, session: _Session) -> bool:
        """Let an authenticated session hold the robot, unless another one does.

        A holder whose client has said goodbye or hung up is waited for (up to a second), so a
        client that reconnects right after its last session is not refused as busy.
        """
        deadline = time.monotonic() + 1.0
        while True:
            with self._lock:
                holder = self._holder
                if holder is None or holder is session or not holder.alive:
                    self._holder = session
                    return True
            if not holder.ending or time.monotonic() > deadline:
                return False
            time.sleep(0.005)

    def release(self, session: _Session) -> None:
        with self._lock:
            if self._holder is session:
                self._holder = None

    # -- shared state ----------------------------------------------------------------------

    @property
    def events(self) -> list[BridgeEvent]:
        """A copy of the log so far."""
        with self._lock:
            return list(self._events)

    def events_of(self, name: str) -> list[BridgeEvent]:
        return [e for e in self.events if e.event == name]

    def log(self, event: str, **detail: Any) -> None:
        ev = BridgeEvent(round(time.monotonic() - self._t0, 6), event, detail)
        with self._lock:
            self._events.append(ev)
            if self.log_path is not None:
                with self.log_path.open("a", encoding="utf-8") as fh:
                    fh.write(json.dumps({"time": ev.time, "event": event, **detail}) + "\n")
        logger.info("%s %s", event, " ".join(f"{k}={v}" for k, v in detail.items()))

    def announced_protocol(self) -> int:
        """The version this handshake announces: another one if a version fault is due now."""
        with self._lock:
            due = self._due(FaultKind.VERSION, self._rollouts + 1)
        if due:
            self.log("fault_injected", fault=due[0].spec(), detail="announcing another protocol version")
            return PROTOCOL_VERSION + 1
        return PROTOCOL_VERSION

    def begin_rollout(self) -> tuple[int, list[Fault]]:
        """Count a rollout and take the stream faults planned for it."""
        with self._lock:
            self._rollouts += 1
            n = self._rollouts
            return n, [f for kind in FaultKind if kind is not FaultKind.VERSION for f in self._due(kind, n)]

    def _due(self, kind: FaultKind, rollout: int) -> list[Fault]:
        """Unfired faults of ``kind`` for ``rollout``, marked fired (call under the lock)."""
        due = [(i, f) for i, f in enumerate(self.config.faults)
               if f.kind is kind and f.rollout == rollout and i not in self._fired]
        self._fired.update(i for i, _ in due)
        return [f for _, f in due]

    def check_upload(self, up: Upload) -> str | None:
        """Why the bridge will not run ``up``, or None."""
        caps = self.capabilities
        if up.joint_names != caps.joint_names:
            return f"joint_names: expected {caps.joint_names}"
        if abs(up.dt - caps.control_period) > 1e-12:
            return f"dt {up.dt:g} s is not the control period {caps.control_period:g} s"
        if up.n > caps.max_samples:
            return f"{up.n} samples, at most {caps.max_samples} ({self.config.max_duration:g} s)"
        if not all(np.isfinite(a).all() for a in (up.joints, up.waist, up.zmp)):
            return "references must be finite"
        if not up.contact.any(axis=1).all():
            return "every sample needs a foot on the ground"
        lo, hi = caps.joint_limits[:, 0], caps.joint_limits[:, 1]
        out = (up.joints < lo) | (up.joints > hi)
        if out.any():
            i, j = np.unravel_index(np.argmax(out), out.shape)
            return f"{JOINT_NAMES[j]} reference {up.joints[i, j]:.4f} rad at sample {i} outside its limits"
        if upload_digest(up.dt, up.joints, up.waist, up.zmp, up.contact, up.phases) != up.digest:
            return "the digest does not match the content"
        return None


def _refuse_busy(server: BridgeServer, sock: socket.socket, peer: str, reason: str) -> None:
    server.log("refused", peer=peer, code=RefusalCode.BUSY.value, reason=reason)
    try:
        sock.settimeout(1.0)
        MessageStream(sock).send(Refused(code=RefusalCode.BUSY, reason=reason))
    except (ConnectionClosed, OSError):
        pass
    finally:
        sock.close()


class _Session:
    """One client connection: handshake, then commands until BYE, a drop or a lost heartbeat."""

    def __init__(self, server: BridgeServer, sock: socket.socket, peer: str, number: int):
        self.server = server
        self.cfg = server.config
        self.sock = sock
        self.peer = peer
        self.number = number
        self.stream = MessageStream(sock)
        self.inbox: queue.Queue = queue.Queue()
        self.closing = threading.Event()
        self.muted = False
        self.ending = False  # the client said goodbye or hung up
        self.last_rx = time.monotonic()
        self._threads: list[threading.Thread] = []
        self._main = threading.Thread(target=self._run, name=f"bridge-session-{number}", daemon=True)

    @property
    def alive(self) -> bool:
        return self._main.is_alive()

    def start(self) -> None:
        self._main.start()

    def join(self) -> None:
        self._main.join(timeout=5.0)

    def close(self) -> None:
        """Break the connection (unblocks every thread of the session)."""
        self.closing.set()
        try:
            self.sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass

    def log(self, event: str, **detail: Any) -> None:
        self.server.log(event, session=self.number, peer=self.peer, **detail)

    def _run(self) -> None:
        reason = "bye"
        try:
            self.sock.settimeout(self.cfg.handshake_timeout)
            self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            if not self._handshake():
                reason = "refused"
                return
            self.sock.settimeout(max(1.0, self.cfg.heartbeat_timeout))
            self.last_rx = time.monotonic()
            for target, what in ((self._read_loop, "reader"), (self._heartbeat_loop, "heartbeat")):
                th = threading.Thread(target=target, name=f"bridge-{what}-{self.number}", daemon=True)
                th.start()
                self._threads.append(th)
            reason = self._serve()
        except (ConnectionClosed, ProtocolError, TimeoutError, OSError) as exc:
            reason = f"{type(exc).__name__}: {exc}"
        finally:
            self.server.release(self)
            self.close()
            self.sock.close()
            for th in self._threads:
                th.join(timeout=2.0)
            self.log("closed", reason=reason)

    # -- handshake -------------------------------------------------------------------------

    def _refuse(self, code: RefusalCode, reason: str) -> bool:
        self.log("refused", code=code.value, reason=reason)
        try:
            self.stream.send(Refused(code=code, reason=reason))
        except ConnectionClosed:
            pass
        return False

    def _handshake(self) -> bool:
        try:
            hello = self.stream.recv()
        except ProtocolError as exc:
            return self._refuse(RefusalCode.BAD_REQUEST, f"not a hello: {exc}")
        if not isinstance(hello, Hello):
            return self._refuse(RefusalCode.AUTH, f"authenticate first (got {hello.kind.value})")
        if hello.protocol != PROTOCOL_VERSION:
            return self._refuse(RefusalCode.VERSION, f"protocol version mismatch: bridge speaks {PROTOCOL_VERSION}, "
                                                     f"client {hello.protocol}")
        if len(hello.nonce) != auth.NONCE_BYTES:
            return self._refuse(RefusalCode.AUTH, f"the client nonce must have {auth.NONCE_BYTES} bytes")
        nonce = auth.new_nonce()
        self.stream.send(Challenge(protocol=self.server.announced_protocol(), bridge=self.server.plant.name, nonce=nonce))
        try:
            reply = self.stream.recv()
        except ProtocolError as exc:
            return self._refuse(RefusalCode.AUTH, f"not an auth: {exc}")
        if not isinstance(reply, Auth) or not auth.verify(auth.client_proof(self.server.secret, nonce, hello.nonce), reply.mac):
            return self._refuse(RefusalCode.AUTH, "authentication failed: wrong or missing secret")
        if not self.server.claim(self):
            return self._refuse(RefusalCode.BUSY, "another session holds the robot")
        self.stream.send(Welcome(mac=auth.bridge_proof(self.server.secret, hello.nonce, nonce), session=self.number,
                                 capabilities=self.server.capabilities))
        self.log("authenticated", client=hello.client)
        return True

    # -- threads ---------------------------------------------------------------------------

    def _read_loop(self) -> None:
        while not self.closing.is_set():
            try:
                msg = self.stream.recv()
            except TimeoutError:
                continue
            except (ConnectionClosed, ProtocolError) as exc:
                self.ending = True
                self.inbox.put(_Gone(str(exc)))
                return
            self.last_rx = time.monotonic()
            self.ending = isinstance(msg, Bye)
            if not isinstance(msg, Heartbeat):
                self.inbox.put(msg)

    def _heartbeat_loop(self) -> None:
        seq = 0
        while not self.closing.is_set():
            if not self.muted:
                try:
                    self.stream.send(Heartbeat(seq=seq, sent_ns=time.monotonic_ns()))
                except ConnectionClosed:
                    return
                seq += 1
            self.closing.wait(self.cfg.heartbeat_interval)

    def _lost(self) -> _Stop | None:
        silent = time.monotonic() - self.last_rx
        if silent <= self.cfg.heartbeat_timeout:
            return None
        reason = f"no heartbeat from the client for {silent:.3f} s (timeout {self.cfg.heartbeat_timeout:g} s): robot stopped"
        self.log("heartbeat_lost", reason=reason)
        try:
            self.stream.send(FaultMsg(code=FaultCode.HEARTBEAT_LOST, reason=reason))
        except ConnectionClosed:
            pass
        return _Stop(reason, close=True)

    # -- commands --------------------------------------------------------------------------

    def _serve(self) -> str:
        upload: Upload | None = None
        armed: PlantRun | None = None
        while True:
            msg = self._command()
            if isinstance(msg, _Stop):
                return msg.reason
            if isinstance(msg, _Gone):
                return msg.reason
            if isinstance(msg, Upload):
                problem = self.server.check_upload(msg)
                if problem is not None:
                    self.log("upload_refused", rollout=msg.rollout, digest=msg.digest.hex(), reason=problem)
                    self.stream.send(Refused(code=RefusalCode.BAD_REQUEST, reason=f"upload refused: {problem}"))
                    continue
                upload, armed = msg, None
                self.log("upload", rollout=msg.rollout, digest=msg.digest.hex(), samples=msg.n)
                self.stream.send(Uploaded(digest=msg.digest, n_samples=msg.n, duration=msg.n * msg.dt))
            elif isinstance(msg, Arm):
                if upload is None or msg.digest != upload.digest:
                    self.stream.send(Refused(code=RefusalCode.BAD_REQUEST, reason="arm: no upload with this digest"))
                    continue
                armed = self.server.plant.run(upload)
                self.log("armed", rollout=upload.rollout, digest=upload.digest.hex(), frames=armed.n)
                self.stream.send(Armed(digest=upload.digest))
            elif isinstance(msg, Start):
                if armed is None:
                    self.stream.send(Refused(code=RefusalCode.BAD_REQUEST, reason="start: not armed"))
                    continue
                number, faults = self.server.begin_rollout()
                self.log("started", rollout=number, label=upload.rollout, faults=[f.spec() for f in faults])
                self.stream.send(Started(rollout=number))
                end = self._stream_rollout(armed, number, faults)
                upload = armed = None  # a rollout is run once; the next needs its own upload
                if end is not None and end.close:
                    return end.reason
            elif isinstance(msg, EStop):
                armed = None
                self.log("estop", by="client", reason=msg.reason, running=False)
                self.stream.send(Stopped(reason=msg.reason))
            elif isinstance(msg, Bye):
                return "bye"
            else:
                self.stream.send(Refused(code=RefusalCode.BAD_REQUEST, reason=f"unexpected {msg.kind.value}"))

    def _command(self) -> Any:
        """The next command, or a _Stop when the client's heartbeat is lost."""
        while True:
            if self.closing.is_set() or self.server.stopping:
                return _Stop("bridge stopped", close=True)
            lost = self._lost()
            if lost is not None:
                return lost
            try:
                return self.inbox.get(timeout=self.cfg.heartbeat_interval)
            except queue.Empty:
                continue

    def _poll(self) -> _Stop | None:
        """While running: act on an e-stop, a goodbye, a drop or a lost heartbeat, without waiting."""
        if self.closing.is_set() or self.server.stopping:
            return _Stop("bridge stopped", close=True)
        while True:
            try:
                msg = self.inbox.get_nowait()
            except queue.Empty:
                return self._lost()
            if isinstance(msg, _Gone):
                return _Stop(msg.reason, close=True)
            if isinstance(msg, EStop):
                self.log("estop", by="client", reason=msg.reason, running=True)
                self.stream.send(Stopped(reason=msg.reason))
                return _Stop(f"e-stop by the client: {msg.reason}", close=False)
            if isinstance(msg, Bye):
                return _Stop("bye while running", close=True)
            self.stream.send(Refused(code=RefusalCode.BAD_REQUEST, reason=f"{msg.kind.value}: a rollout is running"))

    def _hold(self, seconds: float | None) -> _Stop | None:
        """Wait ``seconds`` (None: until something ends the rollout), polling the client."""
        end = None if seconds is None else time.monotonic() + seconds
        while end is None or time.monotonic() < end:
            stop = self._poll()
            if stop is not None:
                return stop
            left = self.cfg.heartbeat_interval if end is None else min(self.cfg.heartbeat_interval, end - time.monotonic())
            self.closing.wait(max(left, 0.0))
        return None

    # -- the stream ------------------------------------------------------------------------

    def _stream_rollout(self, run: PlantRun, number: int, faults: list[Fault]) -> _Stop | None:
        """Send the rollout's frames in chunks, with faults injected; None when it ran to DONE."""
        n, fpc = run.n, self.cfg.frames_per_chunk
        at = {id(f): int(np.searchsorted(run.t, f.at - 1e-9)) for f in faults}
        channels = _with_reading_faults(run, [f for f in faults if f.kind in _READING_FAULTS], at,
                                        self.server.capabilities.ranges)
        keep = np.ones(n, dtype=bool)
        for f in faults:
            if f.kind is FaultKind.GAP:
                keep[at[id(f)]:at[id(f)] + f.frames] = False
        pending = sorted(faults, key=lambda f: at[id(f)])
        seq = np.arange(n, dtype=np.uint64)
        start = time.monotonic()
        for i in range(0, n, fpc):
            j = min(n, i + fpc)
            while pending and at[id(pending[0])] < j:
                f = pending.pop(0)
                stop = self._inject(f, run.t[at[id(f)]], number)
                if stop is not None:
                    return stop
            if self.cfg.realtime:
                stop = self._hold(start + run.t[j - 1] - time.monotonic())
            else:
                stop = self._poll()
            if stop is not None:
                return stop
            over = _spring_over(channels, i, j)
            last = j if over is None else over + 1
            sel = np.flatnonzero(keep[i:last]) + i
            if sel.size:
                self.stream.send(Telemetry(seq=seq[sel], t=run.t[sel], sent_ns=time.monotonic_ns(),
                                           channels={c: a[sel] for c, a in channels.items()}))
            if over is not None:
                return self._spring_estop(channels, over, run.t[over], number)
        self.stream.send(Done(status=run.status, reason=run.reason, n_frames=n))
        self.log("done", rollout=number, status=run.status, reason=run.reason, frames=n, lost=int((~keep).sum()),
                 faults_not_fired=[f.spec() for f in pending])
        return None

    def _inject(self, f: Fault, t: float, number: int) -> _Stop | None:
        """Fire a stream fault at rollout time ``t``."""
        self.log("fault_injected", rollout=number, fault=f.spec(), t=round(float(t), 6))
        if f.kind is FaultKind.DROP:
            self.close()
            return _Stop(f"connection dropped by the fault {f.spec()}", close=True)
        if f.kind is FaultKind.DELAY:
            return self._hold(f.duration)
        if f.kind in (FaultKind.STOP, FaultKind.MUTE):
            self.muted = f.kind is FaultKind.MUTE
            return self._hold(None)
        return None  # gaps and readings are already in the frames

    def _spring_estop(self, channels: dict[str, np.ndarray], i: int, t: float, number: int) -> _Stop:
        d = np.abs(channels["link_angle"][i, _SEA_COLUMNS] - channels["motor_angle"][i, _SEA_COLUMNS])
        j = int(np.argmax(d))
        reason = (f"{SEA_JOINTS[j]} spring deflection {np.rad2deg(d[j]):.2f} deg over its "
                  f"{np.rad2deg(SEA_DEFLECTION_LIMIT):.2f} deg limit at t = {t:.3f} s: e-stop")
        self.log("estop", by="bridge", rollout=number, code=FaultCode.SPRING_LIMIT.value, reason=reason)
        self.stream.send(FaultMsg(code=FaultCode.SPRING_LIMIT, reason=reason))
        return _Stop(reason, close=False)


def _spring_over(channels: dict[str, np.ndarray], i: int, j: int) -> int | None:
    """First frame in [i, j) whose spring deflection reading passes the mechanical limit."""
    d = channels["link_angle"][i:j, _SEA_COLUMNS] - channels["motor_angle"][i:j, _SEA_COLUMNS]
    over = (np.abs(d) > SEA_DEFLECTION_LIMIT).any(axis=1)
    return i + int(np.argmax(over)) if over.any() else None


def _with_reading_faults(run: PlantRun, faults: list[Fault], at: dict[int, int],
                         ranges: list[ReadingRange]) -> dict[str, np.ndarray]:
    """The run's channels with the reading faults written in (copies; the run is not changed)."""
    if not faults:
        return run.channels
    chans = {c: a.copy() for c, a in run.channels.items()}
    bounds = {r.channel: r for r in ranges}
    for f in faults:
        i = at[id(f)]
        if i >= run.n:
            continue  # the rollout ends before the fault would fire
        a = chans[f.channel]
        j = JOINT_NAMES.index(f.target_joint) if a.shape[1:] == (len(JOINT_NAMES),) else 0
        frame = a[i].reshape(-1)  # a view of frame i
        if f.kind is FaultKind.NAN:
            frame[j] = np.nan
        elif f.kind is FaultKind.RANGE:
            r = bounds[f.channel]
            lo = np.broadcast_to(r.lo, a.shape[1:]).reshape(-1)[j]
            hi = np.broadcast_to(r.hi, a.shape[1:]).reshape(-1)[j]
            frame[j] = hi + (hi - lo)  # one range width above the upper bound
        else:
            k = JOINT_NAMES.index(f.target_joint)
            sign = 1.0 if chans["link_angle"][i, k] >= chans["motor_angle"][i, k] else -1.0
            chans["link_angle"][i, k] = chans["motor_angle"][i, k] + sign * 1.2 * SEA_DEFLECTION_LIMIT
    return chans
