"""Pose streams over eclipse-zenoh: one key per rigid body, ``mocap/<body>``.

Why zenoh: several ground stations, drones and viewers on different hosts share one key
space without a home-made broker (ARCHITECTURE.md, "Growing past one machine").

Payload (one pose per sample, 50 bytes, little-endian, ``struct`` format ``<BBd3d4f``)::

    offset size type     field
    0      1    uint8    version, = 1
    1      1    uint8    flags: bit 0 = tracking valid; bits 1-7 reserved, sent as 0
    2      8    float64  t, monotonic seconds of the publishing host (the time the pose describes)
    10     24   3xfloat64 position x, y, z: metres, world ENU
    34     16   4xfloat32 orientation w, x, y, z: q_ENU<-body (unit)

The body's name is the last chunk(s) of the key expression (``mocap/drone1`` -> ``drone1``),
never inside the payload. A payload of another length, another version or with a reserved
flag set is counted (by reason) and dropped; the decoder judges structure only, values
(NaN, non-unit quaternions, teleports) are the tracker's to reject and count. A pose whose
tracking-valid flag is clear is dropped by the subscriber and counted as ``untracked``, so
the tracker sees the body as missing (and stale after its timeout).

Sessions run in peer mode on loopback by default with multicast scouting OFF: one side
listens, the other connects to that endpoint (TECHNICAL_NOTES.md 9). Endpoints come from
``config/mocap.toml`` section ``[zenoh]``::

    mode = "peer"                          # "peer" | "client" | "router"
    listen = ["tcp/127.0.0.1:7447"]        # endpoints to listen on
    connect = []                           # endpoints to connect to
    multicast_scouting = false             # keep false on shared networks and in tests
    key_prefix = "mocap"                   # poses are published on <key_prefix>/<body>
"""

from __future__ import annotations

import asyncio
import json
import struct
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import AsyncIterator, Callable, Iterable

import zenoh

from groundstation.clock import ClockOffset
from groundstation.config import ConfigError, load_raw
from groundstation.types import Pose, PoseFrame

VERSION = 1
FLAG_TRACKING_VALID = 0x01
_FORMAT = struct.Struct("<BBd3d4f")
PAYLOAD_SIZE = _FORMAT.size  # 50 bytes


class PayloadError(ValueError):
    """A payload that is not a pose; ``reason`` is the counter key."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


# --- sans-IO codec -----------------------------------------------------------


def encode_pose(pose: Pose, valid: bool = True) -> bytes:
    """The 50-byte payload of one pose (layout in the module docstring)."""
    x, y, z = pose.position
    qw, qx, qy, qz = pose.orientation
    return _FORMAT.pack(VERSION, FLAG_TRACKING_VALID if valid else 0, float(pose.t),
                        float(x), float(y), float(z), qw, qx, qy, qz)


def decode_pose(payload: bytes) -> tuple[Pose, bool]:
    """(pose, tracking valid) of a payload, or :class:`PayloadError` with a reason."""
    if len(payload) != PAYLOAD_SIZE:
        raise PayloadError("length", f"payload of {len(payload)} bytes, expected {PAYLOAD_SIZE}")
    version, flags, t, x, y, z, qw, qx, qy, qz = _FORMAT.unpack(payload)
    if version != VERSION:
        raise PayloadError("version", f"payload version {version}, expected {VERSION}")
    if flags & ~FLAG_TRACKING_VALID:
        raise PayloadError("flags", f"reserved flag bits set: {flags:#04x}")
    return Pose(t, (x, y, z), (qw, qx, qy, qz)), bool(flags & FLAG_TRACKING_VALID)


def body_key(body: str, prefix: str = "mocap") -> str:
    """The key expression of a body's poses; a name that would break the key is an error."""
    if not body or body.startswith("/") or body.endswith("/") or "//" in body \
            or any(c in body for c in "*$?#"):
        raise ValueError(f"body name {body!r} cannot be a zenoh key chunk")
    return f"{prefix}/{body}"


def body_of_key(key: str, prefix: str = "mocap") -> str:
    """The body name of a key expression ``<prefix>/<body>``, or :class:`PayloadError`."""
    head = prefix + "/"
    if not key.startswith(head) or len(key) == len(head):
        raise PayloadError("key", f"key {key!r} is not {prefix}/<body>")
    return key[len(head):]


# --- configuration -----------------------------------------------------------


@dataclass(frozen=True)
class ZenohConfig:
    """Where a zenoh session listens and connects (``[zenoh]`` of mocap.toml)."""

    mode: str = "peer"
    listen: tuple[str, ...] = ("tcp/127.0.0.1:7447",)
    connect: tuple[str, ...] = ()
    multicast_scouting: bool = False
    key_prefix: str = "mocap"
    #: s a ``client`` waits at open for its router (started later, rebooting); then it fails
    connect_timeout_s: float = 30.0

    @staticmethod
    def from_table(table: dict, where: str = "mocap.toml: zenoh") -> "ZenohConfig":
        """Validate a ``[zenoh]`` table; missing keys take the defaults above."""
        d = ZenohConfig()
        mode = table.get("mode", d.mode)
        if mode not in ("peer", "client", "router"):
            raise ConfigError(f"{where}.mode: must be 'peer', 'client' or 'router', got {mode!r}")
        lists = {}
        for key in ("listen", "connect"):
            value = table.get(key, list(getattr(d, key)))
            if not isinstance(value, list) or not all(isinstance(v, str) and "/" in v for v in value):
                raise ConfigError(f"{where}.{key}: must be a list of endpoints like 'tcp/127.0.0.1:7447', got {value!r}")
            lists[key] = tuple(value)
        ms = table.get("multicast_scouting", d.multicast_scouting)
        if not isinstance(ms, bool):
            raise ConfigError(f"{where}.multicast_scouting: must be true or false, got {ms!r}")
        prefix = table.get("key_prefix", d.key_prefix)
        if not isinstance(prefix, str) or not prefix or prefix.startswith("/") or prefix.endswith("/") \
                or any(c in prefix for c in "*$?#"):
            raise ConfigError(f"{where}.key_prefix: must be a key expression like 'mocap', got {prefix!r}")
        timeout = table.get("connect_timeout_s", d.connect_timeout_s)
        if not isinstance(timeout, (int, float)) or isinstance(timeout, bool) or not 0 <= timeout <= 3600:
            raise ConfigError(f"{where}.connect_timeout_s: must be a number of seconds in 0..3600, got {timeout!r}")
        return ZenohConfig(mode, lists["listen"], lists["connect"], ms, prefix, float(timeout))


def load_zenoh_config(user_dir: str | Path | None = None) -> ZenohConfig:
    """The ``[zenoh]`` section of the shipped mocap.toml with the user folder's on top."""
    raw = load_raw(user_dir)
    return ZenohConfig.from_table(raw.get("mocap.toml", {}).get("zenoh", {}))


def session_config(cfg: ZenohConfig) -> zenoh.Config:
    """A :class:`zenoh.Config` for ``cfg`` (mode, endpoints, multicast scouting)."""
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(cfg.mode))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(cfg.multicast_scouting))
    conf.insert_json5("listen/endpoints", json.dumps(list(cfg.listen)))
    conf.insert_json5("connect/endpoints", json.dumps(list(cfg.connect)))
    if cfg.mode == "client":  # keep trying the router this long at open (zenoh's default: once)
        conf.insert_json5("connect/timeout_ms", json.dumps(int(cfg.connect_timeout_s * 1000)))
    return conf


def open_session(cfg: ZenohConfig) -> zenoh.Session:
    """Open a zenoh session for ``cfg``; close it with ``session.close()``."""
    return zenoh.open(session_config(cfg))


# --- publisher ---------------------------------------------------------------


class PosePublisher:
    """Publishes every pose of a PoseFrame on ``<prefix>/<body>`` (express, drop when congested)."""

    def __init__(self, session: zenoh.Session, prefix: str = "mocap"):
        self._session = session
        self._prefix = prefix
        self._pubs: dict[str, zenoh.Publisher] = {}
        self.sent = 0

    def put(self, body: str, pose: Pose, valid: bool = True) -> None:
        pub = self._pubs.get(body)
        if pub is None:
            pub = self._session.declare_publisher(
                body_key(body, self._prefix), express=True,
                congestion_control=zenoh.CongestionControl.DROP, priority=zenoh.Priority.REAL_TIME)
            self._pubs[body] = pub
        pub.put(encode_pose(pose, valid))
        self.sent += 1

    def publish(self, frame: PoseFrame) -> None:
        """Publish each body of the frame (one sample per body)."""
        for body, pose in frame.bodies.items():
            self.put(body, pose)

    def close(self) -> None:
        for pub in self._pubs.values():
            pub.undeclare()
        self._pubs.clear()

    def __enter__(self) -> "PosePublisher":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# --- subscriber --------------------------------------------------------------


@dataclass
class SubscriberStats:
    received: int = 0
    dropped: Counter = field(default_factory=Counter)  # reason -> count


class PoseSubscriber:
    """Subscribes to ``<prefix>/**`` and hands decoded poses to an asyncio queue.

    zenoh calls back on its own thread; the callback decodes (cheap, sans-IO) and passes
    ``(body, pose)`` to the event loop with ``loop.call_soon_threadsafe``. When the queue is
    full the oldest pose is dropped (counted as ``overflow``): a late pose is worth less
    than a fresh one. Given ``clock`` (e.g. ``time.monotonic``), pose times are mapped from
    the publisher's clock onto it with a :class:`ClockOffset` per body, for a publisher on
    another host; without it they are kept as sent. Use inside a running loop::

        async with PoseSubscriber(session) as sub:
            async for frame in sub.frames():
                tracker.update(frame)
    """

    def __init__(self, session: zenoh.Session, prefix: str = "mocap", maxsize: int = 1024,
                 loop: asyncio.AbstractEventLoop | None = None,
                 clock: Callable[[], float] | None = None):
        self._session = session
        self._clock = clock
        self._offsets: dict[str, ClockOffset] = {}
        self._prefix = prefix
        self._loop = loop
        self._maxsize = maxsize
        self._queue: asyncio.Queue | None = None
        self._sub = None
        self.stats = SubscriberStats()

    def start(self) -> None:
        self._loop = self._loop or asyncio.get_running_loop()
        self._queue = asyncio.Queue(self._maxsize)
        self._sub = self._session.declare_subscriber(f"{self._prefix}/**", self._on_sample)

    def _on_sample(self, sample) -> None:  # zenoh's thread
        try:
            body = body_of_key(str(sample.key_expr), self._prefix)
            pose, valid = decode_pose(sample.payload.to_bytes())
        except PayloadError as exc:
            item = ("bad", exc.reason)
        else:
            if valid and self._clock is not None:
                t = self._offsets.setdefault(body, ClockOffset()).local(pose.t, self._clock())
                pose = Pose(t, pose.position, pose.orientation)
            item = ("ok", body, pose) if valid else ("bad", "untracked")
        try:
            self._loop.call_soon_threadsafe(self._deliver, item)
        except RuntimeError:  # the loop is closed: nothing to deliver to
            pass

    def _deliver(self, item) -> None:  # the event loop's thread
        if item[0] == "bad":
            self.stats.dropped[item[1]] += 1
            return
        self.stats.received += 1
        if self._queue.full():
            self._queue.get_nowait()
            self.stats.dropped["overflow"] += 1
        self._queue.put_nowait((item[1], item[2]))

    async def get(self) -> tuple[str, Pose]:
        """The next ``(body, pose)``."""
        return await self._queue.get()

    async def frames(self) -> AsyncIterator[PoseFrame]:
        """PoseFrames: each waits for one pose and merges every queued pose of the same t."""
        pending = None
        while True:
            body, pose = pending if pending is not None else await self._queue.get()
            pending = None
            bodies = {body: pose}
            while not self._queue.empty():
                nbody, npose = self._queue.get_nowait()
                if npose.t != pose.t or nbody in bodies:
                    pending = (nbody, npose)  # the next frame starts here
                    break
                bodies[nbody] = npose
            yield PoseFrame(pose.t, bodies)

    def close(self) -> None:
        if self._sub is not None:
            self._sub.undeclare()
            self._sub = None

    async def __aenter__(self) -> "PoseSubscriber":
        self.start()
        return self

    async def __aexit__(self, *exc) -> None:
        self.close()


# --- bridge ------------------------------------------------------------------


async def bridge(source: AsyncIterator[PoseFrame], publisher: PosePublisher,
                 on_frame: Callable[[PoseFrame], None] | None = None) -> int:
    """Republish every frame of ``source`` (NatNet, a replay, ...) until it ends; frames sent."""
    n = 0
    async for frame in source:
        publisher.publish(frame)
        n += 1
        if on_frame is not None:
            on_frame(frame)
    return n


def frames_to_poses(frames: Iterable[PoseFrame]) -> Iterable[tuple[str, Pose]]:
    """Flatten frames to ``(body, pose)`` pairs (what goes on the wire)."""
    for frame in frames:
        yield from frame.bodies.items()
