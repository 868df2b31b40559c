"""Faults the emulator injects, as wrappers around its plant and its links, not inside the bridge.

:class:`FaultyPlant` wraps a :class:`~evopolctl.robot.bridge.plant.Plant`: it corrupts, holds
back or loses the frames the plant streams, as a broken sensor or a stalled controller would;
its :meth:`FaultyPlant.link` wraps a session's message stream for the faults of the network
and of the bridge itself (a dropped connection, a frozen bridge, another protocol version).
The bridge sees only a plant and a link that misbehave, and reacts as it would on a robot.

A fault is written ``KIND@rollout=N,at=SECONDS[,for=S][,frames=K][,channel=C][,joint=J]``.

``rollout`` counts the rollouts the bridge runs (started), from 1; ``at`` is the rollout's own
time, s (not wall time, so a fault lands on the same frame whether the bridge streams in real
time or as fast as it can). Each fault fires once. Examples::

    drop@rollout=2,at=5.0                 close the connection 5 s into the second rollout
    delay@rollout=1,at=2.0,for=1.5        hold telemetry back for 1.5 s, then go on
    stop@rollout=1,at=2.0                 stop telemetry (heartbeats go on)
    mute@rollout=1,at=2.0                 stop telemetry and heartbeats (the socket stays open)
    gap@rollout=1,at=2.0,frames=5         lose 5 frames (their sequence numbers are skipped)
    nan@rollout=1,at=2.0,channel=current,joint=l_knee     one NaN reading
    range@rollout=1,at=2.0,channel=voltage,joint=r_knee   one reading twice its range's bound
    spring@rollout=1,at=2.0,joint=r_knee  a spring deflection reading over 11.25 deg: the bridge e-stops
    version@rollout=3                     the handshake before rollout 3 announces another protocol version
"""

from __future__ import annotations

import math
import socket
import threading
from collections.abc import Callable, Iterable, Iterator
from enum import Enum
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from evopolctl.coman import JOINT_NAMES, SEA_DEFLECTION_LIMIT, SEA_JOINTS
from evopolctl.errors import BadInput
from evopolctl.robot.bridge.plant import End, Frames, Plant
from evopolctl.robot.protocol import (
    CHANNEL_NAMES, Challenge, ConnectionClosed, MessageStream, ReadingRange, Telemetry, Upload,
)


class FaultKind(str, Enum):
    DROP = "drop"
    DELAY = "delay"
    STOP = "stop"
    MUTE = "mute"
    GAP = "gap"
    NAN = "nan"
    RANGE = "range"
    SPRING = "spring"
    VERSION = "version"


#: Faults of the plant's stream and readings (:meth:`FaultyPlant.stream`).
PLANT_FAULTS = frozenset({FaultKind.GAP, FaultKind.DELAY, FaultKind.STOP, FaultKind.NAN, FaultKind.RANGE,
                          FaultKind.SPRING})
#: Faults of the link and the bridge (:class:`FaultyLink`).
LINK_FAULTS = frozenset({FaultKind.DROP, FaultKind.MUTE, FaultKind.VERSION})

#: Channels with a declared reading range (the targets of a ``range`` fault).
RANGED_CHANNELS = ("current", "voltage", "motor_angle", "link_angle", "imu_gyro", "imu_acc")


class InjectedFault(BaseModel):
    """One fault to inject (module docstring). Times in s."""

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)

    kind: FaultKind
    rollout: int = Field(ge=1)
    at: float = Field(0.0, ge=0.0)
    duration: float = Field(1.0, gt=0.0, alias="for")
    frames: int = Field(10, ge=1)
    channel: str = "current"
    joint: str | None = None

    @model_validator(mode="after")
    def _targets(self) -> InjectedFault:
        if self.channel not in CHANNEL_NAMES:
            raise ValueError(f"channel: one of {', '.join(CHANNEL_NAMES)}")
        if self.kind is FaultKind.RANGE and self.channel not in RANGED_CHANNELS:
            raise ValueError(f"channel: a range fault needs one of {', '.join(RANGED_CHANNELS)}")
        joints = SEA_JOINTS if self.kind is FaultKind.SPRING else JOINT_NAMES
        if self.joint is not None and self.joint not in joints:
            raise ValueError(f"joint: one of {', '.join(joints)}")
        return self

    @property
    def target_joint(self) -> str:
        """The joint a reading fault corrupts (default: the right knee, an SEA joint)."""
        return self.joint or "r_knee"

    def spec(self) -> str:
        """The fault in its command-line form."""
        return f"{self.kind.value}@rollout={self.rollout},at={self.at:g}"


def parse_fault(text: str) -> InjectedFault:
    """Parse ``KIND@key=value,...``; a bad spec is a BadInput that names the bad part."""
    kind, sep, rest = text.partition("@")
    if not sep:
        raise BadInput(f"--fault {text}: expected KIND@rollout=N[,at=SECONDS,...]")
    fields: dict[str, str] = {"kind": kind.strip()}
    for item in filter(None, (p.strip() for p in rest.split(","))):
        key, eq, value = item.partition("=")
        if not eq:
            raise BadInput(f"--fault {text}: {item!r} is not key=value")
        if key.strip() in fields:
            raise BadInput(f"--fault {text}: {key.strip()!r} is given twice")
        fields[key.strip()] = value.strip()
    try:
        fault = InjectedFault.model_validate(fields)
    except ValidationError as exc:
        msg = "; ".join(f"{'.'.join(map(str, e['loc'])) or 'fault'}: {e['msg']}" for e in exc.errors())
        raise BadInput(f"--fault {text}: {msg}") from exc
    # A fault at or for an infinite (or NaN) time would never fire, or never end.
    for key, value in fault.model_dump(by_alias=True).items():
        if isinstance(value, float) and not math.isfinite(value):
            raise BadInput(f"--fault {text}: {key}: must be a finite number of seconds, got {fields[key]}")
    return fault


class FaultyPlant:
    """``plant`` with ``faults`` injected; a :class:`~evopolctl.robot.bridge.plant.Plant` itself.

    Parameters
    ----------
    plant : Plant
    faults : iterable of InjectedFault
        Each fires once, on the rollout it names (counting the rollouts this plant streams).
    log : callable
        ``log(event, **detail)``, the bridge's :class:`~evopolctl.robot.bridge.log.BridgeLog`:
        every fault that fires is logged as ``fault_injected``.
    """

    def __init__(self, plant: Plant, faults: Iterable[InjectedFault], log: Callable[..., None]):
        self.plant = plant
        self.faults = tuple(faults)
        self.log = log
        self.name, self.emulated, self.control_period = plant.name, plant.emulated, plant.control_period
        self._lock = threading.Lock()
        self._fired: set[int] = set()
        self.rollouts = 0

    def reading_ranges(self) -> list[ReadingRange]:
        return self.plant.reading_ranges()

    def arm(self, upload: Upload) -> None:
        self.plant.arm(upload)

    def take(self, kinds: frozenset[FaultKind], rollout: int) -> list[InjectedFault]:
        """The faults of ``kinds`` due on ``rollout`` that have not fired, now marked fired, by time."""
        with self._lock:
            due = [(i, f) for i, f in enumerate(self.faults)
                   if f.kind in kinds and f.rollout == rollout and i not in self._fired]
            self._fired.update(i for i, _ in due)
        return sorted((f for _, f in due), key=lambda f: f.at)

    def link(self, stream: MessageStream) -> FaultyLink:
        """A session's message stream with the link faults injected."""
        return FaultyLink(stream, self)

    def stream(self, upload: Upload, stop: threading.Event) -> Iterator[Frames | End]:
        """The plant's stream with this rollout's plant faults injected at their rollout times."""
        with self._lock:
            self.rollouts += 1
            number = self.rollouts
        pending = self.take(PLANT_FAULTS, number)
        ranges = {r.channel: r for r in self.plant.reading_ranges()}
        lost_below = 0  # frames with a sequence number under this are lost (a gap fault)
        for item in self.plant.stream(upload, stop):
            if isinstance(item, End):
                if pending:
                    self.log("faults_not_fired", rollout=number, faults=[f.spec() for f in pending])
                yield item
                return
            frames = item
            while pending and pending[0].at - 1e-9 <= frames.t[-1]:
                f = pending.pop(0)
                i = int(np.searchsorted(frames.t, f.at - 1e-9))
                self.log("fault_injected", rollout=number, fault=f.spec(), t=round(float(frames.t[i]), 6))
                if f.kind is FaultKind.GAP:
                    lost_below = int(frames.seq[i]) + f.frames
                elif f.kind in (FaultKind.DELAY, FaultKind.STOP):
                    yield from _kept(frames.select(slice(None, i)), lost_below)
                    frames = frames.select(slice(i, None))
                    if stop.wait(f.duration if f.kind is FaultKind.DELAY else None):
                        return
                else:
                    frames = _with_reading_fault(frames, i, f, ranges)
            yield from _kept(frames, lost_below)


def _kept(frames: Frames, lost_below: int) -> Iterator[Frames]:
    """``frames`` without those a gap fault loses, unless none is left."""
    if frames.n and frames.seq[0] < lost_below:
        frames = frames.select(frames.seq >= lost_below)
    if frames.n:
        yield frames


def _with_reading_fault(frames: Frames, i: int, f: InjectedFault, ranges: dict[str, ReadingRange]) -> Frames:
    """A copy of ``frames`` with frame ``i``'s reading corrupted by ``f`` (nan, range or spring)."""
    chans = {c: a.copy() for c, a in frames.channels.items()}
    a = chans[f.channel]
    j = JOINT_NAMES.index(f.target_joint) if a.shape[1:] == (len(JOINT_NAMES),) else 0
    frame = a[i].reshape(-1)  # a view of frame i
    if f.kind is FaultKind.NAN:
        frame[j] = np.nan
    elif f.kind is FaultKind.RANGE:
        r = ranges[f.channel]
        lo = np.broadcast_to(r.lo, a.shape[1:]).reshape(-1)[j]
        hi = np.broadcast_to(r.hi, a.shape[1:]).reshape(-1)[j]
        frame[j] = hi + (hi - lo)  # one range width above the upper bound
    else:
        k = JOINT_NAMES.index(f.target_joint)
        link, motor = chans["link_angle"], chans["motor_angle"]
        sign = 1.0 if link[i, k] >= motor[i, k] else -1.0
        link[i, k] = motor[i, k] + sign * 1.2 * SEA_DEFLECTION_LIMIT
    return Frames(frames.seq, frames.t, chans)


class FaultyLink:
    """A session's :class:`~evopolctl.robot.protocol.MessageStream` with the link faults injected.

    ``version`` rewrites the challenge before the rollout it names; ``drop`` closes the
    connection and ``mute`` swallows every message from then on (telemetry and heartbeats),
    both at the first frame of their rollout time. Everything else is the stream's own.
    """

    def __init__(self, stream: MessageStream, owner: FaultyPlant):
        self._stream = stream
        self._owner = owner
        self._muted = False
        self._rollout = 0
        self._pending: list[InjectedFault] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)

    def send(self, msg: Any) -> None:
        if self._muted:
            return
        if isinstance(msg, Challenge):
            for f in self._owner.take(frozenset({FaultKind.VERSION}), self._owner.rollouts + 1):
                self._owner.log("fault_injected", fault=f.spec(), detail="announcing another protocol version")
                msg = msg.model_copy(update={"protocol": msg.protocol + 1})
        elif isinstance(msg, Telemetry):
            msg = self._telemetry(msg)
            if msg is None:
                return
        self._stream.send(msg)

    def _telemetry(self, msg: Telemetry) -> Telemetry | None:
        """What is left of ``msg`` to send once a drop or a mute due in it has fired (None: nothing)."""
        if self._rollout != self._owner.rollouts:
            self._rollout = self._owner.rollouts
            self._pending = self._owner.take(LINK_FAULTS - {FaultKind.VERSION}, self._rollout)
        if not self._pending or self._pending[0].at - 1e-9 > msg.t[-1]:
            return msg
        f = self._pending.pop(0)
        i = int(np.searchsorted(msg.t, f.at - 1e-9))
        self._owner.log("fault_injected", rollout=self._rollout, fault=f.spec(), t=round(float(msg.t[i]), 6))
        if i:
            self._stream.send(msg.model_copy(update={"seq": msg.seq[:i], "t": msg.t[:i],
                                                     "channels": {c: a[:i] for c, a in msg.channels.items()}}))
        if f.kind is FaultKind.MUTE:
            self._muted = True
            return None
        try:
            self._stream.sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        raise ConnectionClosed(f"connection dropped by the fault {f.spec()}")
