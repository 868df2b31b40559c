"""The robot side of the protocol: a bridge server in front of a :class:`~evopolctl.robot.bridge.plant.Plant`.

On COMAN the plant is the real-time controller (Xenomai, RTnet, 1 kHz) and the bridge is a
separate process beside it; here the plant is the MuJoCo model (:mod:`evopolctl.robot.bridge.emulator`).
One authenticated session at a time holds the robot: handshake (challenge-response on the
shared secret, then per-message MACs under the session's keys), then upload -> arm -> start ->
telemetry -> done, any number of times, until BYE.

Connections that have not authenticated cannot lock anyone out: each has
``handshake_timeout`` in all (however slowly its bytes come) and may send at most
:data:`~evopolctl.robot.protocol.PRE_AUTH_MAX_BYTES` per message; they never count against
an authenticated session, and when :data:`MAX_PENDING` handshakes are open the oldest is closed.

What the bridge does on its own, whatever the client says:

- refuses an upload that is not at its control rate, too long, not finite, outside the joint
  limits, or whose digest does not match its content;
- watches every spring deflection reading (link minus motor encoder on the SEA joints) and
  e-stops past the mechanical limit (FAULT spring_limit);
- stops the robot when no message from the client arrived within ``heartbeat_timeout``
  (FAULT heartbeat_lost), whether idle, armed or running;
- stops the robot and ends the session at the first message that fails its MAC or sequence
  check (FAULT auth): a forged, replayed or reordered message;
- logs every connection, refusal, upload (with its digest), rollout, fault and e-stop
  (:class:`~evopolctl.robot.bridge.log.BridgeLog`).

Fault injection is not here: it wraps the plant and the links
(:class:`~evopolctl.robot.bridge.faults.FaultyPlant`).
"""

from __future__ import annotations

import queue
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from evopolctl.coman import DRIVE, JOINT_NAMES, SEA_DEFLECTION_LIMIT, SEA_JOINTS, joint_limit_arrays
from evopolctl.robot import auth
from evopolctl.robot.bridge.log import BridgeEvent, BridgeLog
from evopolctl.robot.bridge.plant import End, Frames, Plant
from evopolctl.robot.protocol import (
    CHANNELS, DEFAULT_PORT, PROTOCOL_VERSION, Arm, Armed, Auth, Bye, Capabilities, Challenge, ConnectionClosed,
    Done, EStop, Fault, FaultCode, Heartbeat, Hello, MessageRejected, MessageStream, MessageTooLarge, ProtocolError, RefusalCode, Refused,
    Start, Started, Stopped, Telemetry, Upload, Uploaded, Welcome, format_address, upload_digest,
)


_SEA_COLUMNS = np.array([JOINT_NAMES.index(j) for j in SEA_JOINTS])
#: Handshakes open at once; at this many the oldest unauthenticated connection is closed.
MAX_PENDING = 16
#: Seconds an authenticated client waits for the session that holds the robot to end before it
#: is refused as busy (within the 2 s handshake deadline).
CLAIM_GRACE_S = 1.0
#: Chunks of frames the plant may run ahead of the stream.
_PLANT_AHEAD = 4


class BridgeConfig(BaseModel):
    """Settings of a bridge. Times in s."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    host: str = Field("127.0.0.1", description="Address to listen on (loopback unless told otherwise).")
    port: int = Field(DEFAULT_PORT, ge=0, le=65535, description="TCP port; 0 picks a free one.")
    heartbeat_interval: float = Field(0.1, gt=0, description="Both ends send a heartbeat this often.")
    heartbeat_timeout: float = Field(0.5, gt=0, description="A peer silent this long is lost.")
    frames_per_chunk: int = Field(10, ge=1, le=1000, description="Telemetry frames per message.")
    realtime: bool = Field(True, description="Stream at the control rate (False: as fast as the link allows).")
    handshake_timeout: float = Field(2.0, gt=0, description="The whole handshake, from connect to welcome.")
    max_duration: float = Field(60.0, gt=0, description="Longest pattern accepted.")


@dataclass(frozen=True)
class _Stop:
    """How a rollout stream ended early: ``close`` ends the session too."""

    reason: str
    close: bool


@dataclass(frozen=True)
class _Gone:
    """Queued by a session's reader thread when the client's connection ends or a message is refused."""

    reason: str
    rejected: bool = False  # a message failed its MAC or sequence check


@dataclass(frozen=True)
class _PlantFailed:
    """Queued by the producer when the plant's stream raised or ended without an End."""

    reason: str


class BridgeServer:
    """A bridge listening for clients (``start()`` / ``stop()``, or a context manager).

    Parameters
    ----------
    plant : Plant
    secret : bytes
        The shared secret.
    config : BridgeConfig, optional
    log : BridgeLog, optional
        Where events go [default: a new one, in memory].
    link : callable, optional
        Wraps each session's :class:`~evopolctl.robot.protocol.MessageStream` (fault injection
        on the link: :meth:`evopolctl.robot.bridge.faults.FaultyPlant.link`) [default: none].
    """

    def __init__(self, plant: Plant, secret: bytes, config: BridgeConfig | None = None, log: BridgeLog | None = None,
                 link: Callable[[MessageStream], Any] | None = None):
        self.plant = plant
        self.secret = secret
        self.config = config or BridgeConfig()
        self.log = log or BridgeLog()
        self.link = link or (lambda stream: stream)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._listener: socket.socket | None = None
        self._accept_thread: threading.Thread | None = None
        self._open: set[_Session] = set()
        self._holder: _Session | None = None  # the authenticated session that holds the robot
        self._sessions = 0
        self._rollouts = 0
        lo, hi = joint_limit_arrays()
        self.capabilities = Capabilities(
            bridge=plant.name, emulated=plant.emulated, protocol=PROTOCOL_VERSION,
            control_rate_hz=1.0 / plant.control_period, joint_names=list(JOINT_NAMES), sea_joints=list(SEA_JOINTS),
            joint_limits=np.column_stack([lo, hi]), velocity_limit=DRIVE.no_load_speed,
            current_limit=DRIVE.current_limit, voltage_limit=DRIVE.voltage_limit,
            spring_deflection_limit=SEA_DEFLECTION_LIMIT, channels=list(CHANNELS), ranges=plant.reading_ranges(),
            max_samples=int(round(self.config.max_duration / plant.control_period)) + 1,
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
        sock.listen(64)  # a burst of connects waits in the kernel, not refused
        sock.settimeout(0.1)  # the accept loop polls the stop flag
        self._listener = sock
        self.log("listening", address=self.address)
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
        """Stop listening, end the sessions in progress, join the threads."""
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
                pending = sorted((s for s in self._open if not s.authenticated), key=lambda s: s.number)
                evicted = pending[:max(0, len(pending) - MAX_PENDING + 1)]
                self._sessions += 1
                session = _Session(self, sock, peer_s, self._sessions)
                self._open.add(session)
            for old in evicted:
                old.log("evicted", reason=f"{MAX_PENDING} handshakes open: the oldest unauthenticated one is closed")
                old.close()
            session.start()

    def claim(self, session: _Session) -> bool:
        """Let an authenticated session hold the robot, unless another one does.

        The holder is waited for (up to :data:`CLAIM_GRACE_S`) before a refusal, so a client
        that reconnects right after its last session is not refused as busy: its goodbye or
        hang-up may not have been read yet (the holder's reader thread has not run), so the
        holder's ``ending`` cannot decide it alone.
        """
        deadline = time.monotonic() + CLAIM_GRACE_S
        while True:
            with self._lock:
                holder = self._holder
                if holder is None or holder is session or not holder.alive:
                    self._holder = session
                    return True
            if time.monotonic() > deadline:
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
        return self.log.events

    def events_of(self, name: str) -> list[BridgeEvent]:
        return self.log.of(name)

    def begin_rollout(self) -> int:
        """Count a rollout: 1, 2, ..."""
        with self._lock:
            self._rollouts += 1
            return self._rollouts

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


class _Session:
    """One client connection: handshake, then commands until BYE, a drop or a lost heartbeat."""

    def __init__(self, server: BridgeServer, sock: socket.socket, peer: str, number: int):
        self.server = server
        self.cfg = server.config
        self.sock = sock
        self.peer = peer
        self.number = number
        self.deadline = time.monotonic() + self.cfg.handshake_timeout
        self.stream = server.link(MessageStream(sock))
        self.inbox: queue.Queue = queue.Queue()
        self.closing = threading.Event()
        self.authenticated = False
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

    def _spawn(self, target: Callable[..., None], what: str, *args: Any) -> threading.Thread:
        th = threading.Thread(target=target, args=args, name=f"bridge-{what}-{self.number}", daemon=True)
        th.start()
        self._threads.append(th)
        return th

    def _run(self) -> None:
        reason = "bye"
        try:
            self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            try:
                if not self._handshake():
                    reason = "refused"
                    return
            except TimeoutError:
                reason = f"no handshake within {self.cfg.handshake_timeout:g} s"
                self.log("handshake_timeout", reason=reason)
                return
            self.sock.settimeout(max(1.0, self.cfg.heartbeat_timeout))
            self.last_rx = time.monotonic()
            self._spawn(self._read_loop, "reader")
            self._spawn(self._heartbeat_loop, "heartbeat")
            reason = self._serve()
        except (ConnectionClosed, ProtocolError, OSError) as exc:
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
        """Hello, challenge, auth, welcome, all before :attr:`deadline`; then secure the stream."""
        try:
            hello = self.stream.recv(deadline=self.deadline)
        except MessageTooLarge as exc:
            return self._refuse(RefusalCode.AUTH, f"authenticate first: {exc} before authentication, not read")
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
        self.stream.send(Challenge(protocol=PROTOCOL_VERSION, bridge=self.server.plant.name, nonce=nonce))
        try:
            reply = self.stream.recv(deadline=self.deadline)
        except ProtocolError as exc:
            return self._refuse(RefusalCode.AUTH, f"not an auth: {exc}")
        if not isinstance(reply, Auth) or not auth.verify(auth.client_proof(self.server.secret, nonce, hello.nonce), reply.mac):
            return self._refuse(RefusalCode.AUTH, "authentication failed: wrong or missing secret")
        self.authenticated = True
        if not self.server.claim(self):
            return self._refuse(RefusalCode.BUSY, "another session holds the robot")
        self.stream.send(Welcome(mac=auth.bridge_proof(self.server.secret, hello.nonce, nonce), session=self.number,
                                 capabilities=self.server.capabilities))
        keys = auth.session_keys(self.server.secret, hello.nonce, nonce)
        self.stream.secure(send_key=keys.bridge, recv_key=keys.client)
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
                self.inbox.put(_Gone(str(exc), rejected=isinstance(exc, MessageRejected)))
                return
            self.last_rx = time.monotonic()
            self.ending = isinstance(msg, Bye)
            if not isinstance(msg, Heartbeat):
                self.inbox.put(msg)

    def _heartbeat_loop(self) -> None:
        seq = 0
        while not self.closing.is_set():
            try:
                self.stream.send(Heartbeat(seq=seq, sent_ns=time.monotonic_ns()))
            except ConnectionClosed:
                return
            seq += 1
            self.closing.wait(self.cfg.heartbeat_interval)

    def _fault(self, code: FaultCode, reason: str) -> None:
        """Tell the client the robot side stopped (if it can still hear)."""
        try:
            self.stream.send(Fault(code=code, reason=reason))
        except ConnectionClosed:
            pass

    def _lost(self) -> _Stop | None:
        silent = time.monotonic() - self.last_rx
        if silent <= self.cfg.heartbeat_timeout:
            return None
        reason = f"no heartbeat from the client for {silent:.3f} s (timeout {self.cfg.heartbeat_timeout:g} s): robot stopped"
        self.log("heartbeat_lost", reason=reason)
        self._fault(FaultCode.HEARTBEAT_LOST, reason)
        return _Stop(reason, close=True)

    def _gone(self, gone: _Gone) -> _Stop:
        """The session ends: the client left, or sent a message that failed its MAC or sequence check."""
        if not gone.rejected:
            return _Stop(gone.reason, close=True)
        reason = f"{gone.reason}: robot stopped, session closed"
        self.log("message_rejected", reason=reason)
        self._fault(FaultCode.AUTH, reason)
        return _Stop(reason, close=True)

    # -- commands --------------------------------------------------------------------------

    def _serve(self) -> str:
        upload: Upload | None = None
        armed = False
        while True:
            msg = self._command()
            if isinstance(msg, _Stop):
                return msg.reason
            if isinstance(msg, Upload):
                problem = self.server.check_upload(msg)
                if problem is not None:
                    self.log("upload_refused", rollout=msg.rollout, digest=msg.digest.hex(), reason=problem)
                    self.stream.send(Refused(code=RefusalCode.BAD_REQUEST, reason=f"upload refused: {problem}"))
                    continue
                upload, armed = msg, False
                self.log("upload", rollout=msg.rollout, digest=msg.digest.hex(), samples=msg.n)
                self.stream.send(Uploaded(digest=msg.digest, n_samples=msg.n, duration=msg.n * msg.dt))
            elif isinstance(msg, Arm):
                if upload is None or msg.digest != upload.digest:
                    self.stream.send(Refused(code=RefusalCode.BAD_REQUEST, reason="arm: no upload with this digest"))
                    continue
                self.server.plant.arm(upload)
                armed = True
                self.log("armed", rollout=upload.rollout, digest=upload.digest.hex(), samples=upload.n)
                self.stream.send(Armed(digest=upload.digest))
            elif isinstance(msg, Start):
                if not armed:
                    self.stream.send(Refused(code=RefusalCode.BAD_REQUEST, reason="start: not armed"))
                    continue
                number = self.server.begin_rollout()
                self.log("started", rollout=number, label=upload.rollout)
                self.stream.send(Started(rollout=number))
                end = self._stream_rollout(upload, number)
                upload, armed = None, False  # a rollout is run once; the next needs its own upload
                if end is not None and end.close:
                    return end.reason
            elif isinstance(msg, EStop):
                armed = False
                self.log("estop", by="client", reason=msg.reason, running=False)
                self.stream.send(Stopped(reason=msg.reason))
            elif isinstance(msg, Bye):
                return "bye"
            else:
                self.stream.send(Refused(code=RefusalCode.BAD_REQUEST, reason=f"unexpected {msg.kind.value}"))

    def _command(self) -> Any:
        """The next command, or a _Stop when the session must end."""
        while True:
            if self.closing.is_set() or self.server.stopping:
                return _Stop("bridge stopped", close=True)
            lost = self._lost()
            if lost is not None:
                return lost
            try:
                msg = self.inbox.get(timeout=self.cfg.heartbeat_interval)
            except queue.Empty:
                continue
            return self._gone(msg) if isinstance(msg, _Gone) else msg

    def _poll(self) -> _Stop | None:
        """While running: act on an e-stop, a goodbye, a drop, a refused message or a lost heartbeat, without waiting."""
        if self.closing.is_set() or self.server.stopping:
            return _Stop("bridge stopped", close=True)
        while True:
            try:
                msg = self.inbox.get_nowait()
            except queue.Empty:
                return self._lost()
            if isinstance(msg, _Gone):
                return self._gone(msg)
            if isinstance(msg, EStop):
                self.log("estop", by="client", reason=msg.reason, running=True)
                self.stream.send(Stopped(reason=msg.reason))
                return _Stop(f"e-stop by the client: {msg.reason}", close=False)
            if isinstance(msg, Bye):
                return _Stop("bye while running", close=True)
            self.stream.send(Refused(code=RefusalCode.BAD_REQUEST, reason=f"{msg.kind.value}: a rollout is running"))

    def _hold(self, seconds: float) -> _Stop | None:
        """Wait ``seconds``, polling the client."""
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            stop = self._poll()
            if stop is not None:
                return stop
            self.closing.wait(min(self.cfg.heartbeat_interval, left))
        return None

    # -- the stream ------------------------------------------------------------------------

    def _stream_rollout(self, upload: Upload, number: int) -> _Stop | None:
        """Run the rollout on the plant and stream its frames as they come; None when it ran to DONE.

        The plant runs in a producer thread, a few chunks ahead at most; whatever ends the
        rollout early sets ``stop``, and the plant stops the robot.
        """
        stop = threading.Event()
        items: queue.Queue = queue.Queue(maxsize=_PLANT_AHEAD)
        producer = self._spawn(self._produce, "plant", upload, stop, items)
        end: _Stop | None = _Stop("the session failed", close=True)
        try:
            end = self._send_frames(items, number)
        except ConnectionClosed as exc:
            end = _Stop(f"connection lost: {exc}", close=True)
            raise
        finally:
            stop.set()
            producer.join(timeout=5.0)
            if end is not None:
                self.log("rollout_stopped", rollout=number, reason=end.reason)
        return end

    def _produce(self, upload: Upload, stop: threading.Event, items: queue.Queue) -> None:
        def put(item: Any) -> bool:
            while not stop.is_set():
                try:
                    items.put(item, timeout=0.05)
                    return True
                except queue.Full:
                    continue
            return False

        try:
            for item in self.server.plant.stream(upload, stop):
                if not put(item) or isinstance(item, End):
                    return
            if not stop.is_set():
                put(_PlantFailed("the plant's stream ended without an end"))
        except Exception as exc:  # the controller failed: the bridge reports it and stops
            put(_PlantFailed(f"the plant failed: {type(exc).__name__}: {exc}"))

    def _send_frames(self, items: queue.Queue, number: int) -> _Stop | None:
        fpc = self.cfg.frames_per_chunk
        start: float | None = None  # when frame 0 is due: as soon as the plant has measured it
        sent = 0
        while True:
            try:
                item = items.get(timeout=self.cfg.heartbeat_interval)
            except queue.Empty:
                stop = self._poll()
                if stop is not None:
                    return stop
                continue
            if isinstance(item, _PlantFailed):
                self.log("plant_failed", rollout=number, reason=item.reason)
                self._fault(FaultCode.INTERNAL, item.reason)
                return _Stop(item.reason, close=False)
            if isinstance(item, End):
                self.stream.send(Done(status=item.status, reason=item.reason, n_frames=item.n_frames))
                self.log("done", rollout=number, status=item.status, reason=item.reason, frames=item.n_frames,
                         lost=item.n_frames - sent)
                return None
            if start is None:
                start = time.monotonic() - float(item.t[0])
            for i in range(0, item.n, fpc):
                msg = item.select(slice(i, i + fpc))
                stop = self._hold(start + msg.t[-1] - time.monotonic()) if self.cfg.realtime else self._poll()
                if stop is not None:
                    return stop
                over = _spring_over(msg)
                if over is not None:
                    msg = msg.select(slice(None, over + 1))
                self.stream.send(Telemetry(seq=msg.seq, t=msg.t, sent_ns=time.monotonic_ns(), channels=msg.channels))
                sent += msg.n
                if over is not None:
                    return self._spring_estop(msg, number)

    def _spring_estop(self, frames: Frames, number: int) -> _Stop:
        """E-stop at the last of ``frames``, whose spring deflection reading is over the limit."""
        d = np.abs(frames.channels["link_angle"][-1, _SEA_COLUMNS] - frames.channels["motor_angle"][-1, _SEA_COLUMNS])
        j = int(np.argmax(d))
        reason = (f"{SEA_JOINTS[j]} spring deflection {np.rad2deg(d[j]):.2f} deg over its "
                  f"{np.rad2deg(SEA_DEFLECTION_LIMIT):.2f} deg limit at t = {frames.t[-1]:.3f} s: e-stop")
        self.log("estop", by="bridge", rollout=number, code=FaultCode.SPRING_LIMIT.value, reason=reason)
        self._fault(FaultCode.SPRING_LIMIT, reason)
        return _Stop(reason, close=False)


def _spring_over(frames: Frames) -> int | None:
    """First of ``frames`` whose spring deflection reading passes the mechanical limit."""
    d = frames.channels["link_angle"][:, _SEA_COLUMNS] - frames.channels["motor_angle"][:, _SEA_COLUMNS]
    over = (np.abs(d) > SEA_DEFLECTION_LIMIT).any(axis=1)
    return int(np.argmax(over)) if over.any() else None
