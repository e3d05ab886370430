"""OptiTrack NatNet 3.0/3.1/4.0/4.1: a sans-IO protocol, then an asyncio client.

The first half is pure: bytes in, message values out, and back (``encode``/``decode``,
:class:`NatNetParser`), with no socket and no clock, so every layout is testable on bytes
built by hand. The second half (:class:`NatNetClient`) is the imperative shell: command
port handshake, version negotiation, model definitions, keepalives, unicast or multicast,
yielding :class:`NatNetPoseFrame` (a :class:`~groundstation.types.PoseFrame` in world ENU).

Layout sources (all little-endian). "SDK-py" is NaturalPoint's NatNet SDK sample
``NatNetClient.py`` (Apache-2.0, "Copyright 2018 Naturalpoint"; code index id 36288165532);
"SDK-py-2025" the later SDK sample (code index id 12899846212, read for facts only);
"SDK-h" ``NatNetTypes.h``'s ``sSender_Server`` (code index id 7185710733).

* Packet header: uint16 message id, uint16 payload byte count (SDK-py ``__process_message``).
  Bytes after the declared payload are ignored: the SDK sample itself sends a NUL after
  zero-length requests (``send_request``).
* NAT_CONNECT: 271-byte payload, "Ping" then NULs, bytes 265..268 the requested NatNet
  version (SDK-py ``send_request``).
* NAT_SERVERINFO: char[256] app name, uint8[4] app version, uint8[4] NatNet version,
  uint64 high-resolution clock frequency (ticks/s), uint16 data port, uint8 is-multicast,
  uint8[4] multicast group (SDK-h ``sSender_Server``, packed).
* NAT_RESPONSE: an int32 when the payload is 4 bytes, else a NUL-terminated string (SDK-py).
* NAT_FRAMEOFDATA: see :func:`decode_frame`; NAT_MODELDEF: see :func:`decode_modeldef`.
"""

from __future__ import annotations

import asyncio
import inspect
import logging
import socket
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import AsyncIterator, Mapping, Sequence, Union

from groundstation.clock import monotonic
from groundstation.frames import motive_q_to_enu, motive_to_enu
from groundstation.types import Pose, PoseFrame

log = logging.getLogger("groundstation.mocap.natnet")

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]
Version = tuple[int, int]

# --- message ids (SDK-py class constants) -----------------------------------
NAT_CONNECT = 0
NAT_SERVERINFO = 1
NAT_REQUEST = 2
NAT_RESPONSE = 3
NAT_REQUEST_MODELDEF = 4
NAT_MODELDEF = 5
NAT_REQUEST_FRAMEOFDATA = 6
NAT_FRAMEOFDATA = 7
NAT_MESSAGESTRING = 8
NAT_DISCONNECT = 9
NAT_KEEPALIVE = 10
NAT_UNRECOGNIZED_REQUEST = 100

DEFAULT_COMMAND_PORT = 1510
DEFAULT_DATA_PORT = 1511
DEFAULT_MULTICAST_GROUP = "239.255.42.99"

SUPPORTED_VERSIONS: tuple[Version, ...] = ((3, 0), (3, 1), (4, 0), (4, 1))


class NatNetVersionError(ValueError):
    """A NatNet bitstream version this module does not decode (only 3.0, 3.1, 4.0, 4.1)."""


class NatNetParseError(ValueError):
    """A malformed packet (the parser counts and drops these; :func:`decode` raises them)."""


class NatNetTruncated(NatNetParseError):
    """A packet shorter than its layout needs."""


def check_version(version: Sequence[int]) -> Version:
    """(major, minor) if supported, else :class:`NatNetVersionError` naming the supported ones."""
    v = (int(version[0]), int(version[1]))
    if v not in SUPPORTED_VERSIONS:
        ok = ", ".join(f"{a}.{b}" for a, b in SUPPORTED_VERSIONS)
        raise NatNetVersionError(f"NatNet version {v[0]}.{v[1]} is not supported (supported: {ok})")
    return v


def parse_version(text: str) -> Version:
    """'4.1' -> (4, 1), checked."""
    try:
        major, minor = (int(p) for p in str(text).strip().split(".")[:2])
    except ValueError:
        raise NatNetVersionError(f"NatNet version {text!r}: expected MAJOR.MINOR such as 4.1") from None
    return check_version((major, minor))


# --- message values -----------------------------------------------------------


@dataclass(frozen=True)
class Connect:
    """NAT_CONNECT: the client asks for the server info, stating the version it wants."""

    version: tuple[int, int, int, int] = (4, 1, 0, 0)


@dataclass(frozen=True)
class ServerInfo:
    """NAT_SERVERINFO. ``clock_frequency`` in ticks/s of the server's high-resolution clock."""

    app_name: str
    app_version: tuple[int, int, int, int]
    natnet_version: tuple[int, int, int, int]
    clock_frequency: int = 0
    data_port: int = DEFAULT_DATA_PORT
    multicast: bool = False
    multicast_group: str = DEFAULT_MULTICAST_GROUP


@dataclass(frozen=True)
class Request:
    """NAT_REQUEST: a command string such as ``Bitstream,4.1``."""

    command: str


@dataclass(frozen=True)
class Response:
    """NAT_RESPONSE: an int32 result or a string."""

    value: Union[int, str]


@dataclass(frozen=True)
class RequestModelDef:
    """NAT_REQUEST_MODELDEF."""


@dataclass(frozen=True)
class RequestFrame:
    """NAT_REQUEST_FRAMEOFDATA."""


@dataclass(frozen=True)
class KeepAlive:
    """NAT_KEEPALIVE: a unicast client says it is still there."""


@dataclass(frozen=True)
class Disconnect:
    """NAT_DISCONNECT."""


@dataclass(frozen=True)
class MessageString:
    """NAT_MESSAGESTRING."""

    text: str


@dataclass(frozen=True)
class UnrecognizedRequest:
    """NAT_UNRECOGNIZED_REQUEST."""


@dataclass(frozen=True)
class MarkerSetDescription:
    name: str
    marker_names: tuple[str, ...] = ()


@dataclass(frozen=True)
class RBMarker:
    """A rigid body's marker in its description (v >= 3): offset (m), active label, name (v >= 4)."""

    offset: Vec3
    active_label: int = 0
    name: str = ""


@dataclass(frozen=True)
class RigidBodyDescription:
    name: str
    id: int
    parent_id: int = -1
    offset: Vec3 = (0.0, 0.0, 0.0)
    markers: tuple[RBMarker, ...] = ()


@dataclass(frozen=True)
class SkeletonDescription:
    name: str
    id: int
    rigid_bodies: tuple[RigidBodyDescription, ...] = ()


@dataclass(frozen=True)
class CameraDescription:
    name: str
    position: Vec3
    orientation: Quat  # (x, y, z, w) as on the wire


@dataclass(frozen=True)
class OpaqueDescription:
    """A description type we skip (force plate, device, asset) in 4.1, where its size is sent."""

    type: int
    data: bytes


Description = Union[MarkerSetDescription, RigidBodyDescription, SkeletonDescription,
                    CameraDescription, OpaqueDescription]


@dataclass(frozen=True)
class ModelDef:
    """NAT_MODELDEF. ``complete`` is False when decoding stopped at a type it cannot skip."""

    descriptions: tuple[Description, ...]
    complete: bool = True

    def rigid_body_names(self) -> dict[int, str]:
        """Rigid-body id -> name, from the rigid body descriptions (skeleton bones excluded)."""
        return {d.id: d.name for d in self.descriptions if isinstance(d, RigidBodyDescription)}


@dataclass(frozen=True)
class MarkerSet:
    name: str
    markers: tuple[Vec3, ...] = ()


@dataclass(frozen=True)
class RigidBody:
    """One rigid body of a frame, in Motive's frame: position (m), orientation (w, x, y, z).

    ``params`` bit 0 = tracking valid (SDK-py ``__unpack_rigid_body``, v >= 2.6);
    ``mean_error`` (m) the mean marker error.
    """

    id: int
    position: Vec3
    orientation: Quat = (1.0, 0.0, 0.0, 0.0)
    mean_error: float = 0.0
    params: int = 1

    @property
    def tracking_valid(self) -> bool:
        return bool(self.params & 0x01)


@dataclass(frozen=True)
class Skeleton:
    id: int
    rigid_bodies: tuple[RigidBody, ...] = ()


@dataclass(frozen=True)
class AssetMarker:
    id: int
    position: Vec3
    size: float = 0.0
    params: int = 0
    residual: float = 0.0


@dataclass(frozen=True)
class Asset:
    """A 4.1 asset: rigid bodies (same 38-byte layout) and markers (26 bytes each)."""

    id: int
    rigid_bodies: tuple[RigidBody, ...] = ()
    markers: tuple[AssetMarker, ...] = ()


@dataclass(frozen=True)
class LabeledMarker:
    """id: model = id >> 16, marker = id & 0xFFFF. ``residual`` (m) as on the wire."""

    id: int
    position: Vec3
    size: float = 0.0
    params: int = 0
    residual: float = 0.0


@dataclass(frozen=True)
class AnalogDevice:
    """A force plate or device: per channel, that frame's sample values."""

    id: int
    channels: tuple[tuple[float, ...], ...] = ()


@dataclass(frozen=True)
class FrameOfData:
    """NAT_FRAMEOFDATA, every section kept so that it round-trips.

    ``timestamp`` (s, Motive's software clock); ``stamp_*`` in high-resolution ticks
    (divide by :attr:`ServerInfo.clock_frequency`); ``precision_*`` (4.1, usually PTP).
    ``params`` bit 0 = Motive is recording, bit 1 = tracked models changed.
    """

    frame_number: int
    rigid_bodies: tuple[RigidBody, ...] = ()
    marker_sets: tuple[MarkerSet, ...] = ()
    other_markers: tuple[Vec3, ...] = ()
    skeletons: tuple[Skeleton, ...] = ()
    assets: tuple[Asset, ...] = ()
    labeled_markers: tuple[LabeledMarker, ...] = ()
    force_plates: tuple[AnalogDevice, ...] = ()
    devices: tuple[AnalogDevice, ...] = ()
    timecode: int = 0
    timecode_sub: int = 0
    timestamp: float = 0.0
    stamp_mid_exposure: int = 0
    stamp_data_received: int = 0
    stamp_transmit: int = 0
    precision_secs: int = 0
    precision_frac: int = 0
    params: int = 0

    @property
    def models_changed(self) -> bool:
        return bool(self.params & 0x02)


Message = Union[Connect, ServerInfo, Request, Response, RequestModelDef, ModelDef, RequestFrame,
                FrameOfData, MessageString, Disconnect, KeepAlive, UnrecognizedRequest]

# --- structs --------------------------------------------------------------------
_HDR = struct.Struct("<HH")
_I32 = struct.Struct("<i")
_U32 = struct.Struct("<I")
_F32 = struct.Struct("<f")
_V3 = struct.Struct("<3f")
_V7 = struct.Struct("<7f")
_RB = struct.Struct("<i3f4ffh")  # id, x y z, qx qy qz qw, mean error, params: 38 bytes (v >= 3)
_LM = struct.Struct("<i3ffhf")  # id, x y z, size, params, residual: 26 bytes (v >= 3)
_AM = _LM  # asset marker: same fields in the same order (SDK-py __unpack_asset_marker_data)
_SUFFIX3 = struct.Struct("<IIdQQQh")  # timecode, sub, timestamp, mid-exposure, received, transmit, params
_SUFFIX41 = struct.Struct("<IIdQQQIIh")  # ... + precision secs, precision fraction
_SERVERINFO = struct.Struct("<256s4B4BQHB4B")  # 279 bytes, SDK-h sSender_Server (packed)
_MAX_COUNT = 1 << 20


def _has_sizes(v: Version) -> bool:
    """4.1+ sends an int32 byte count after each frame section's count and after each
    model definition's type (SDK-py ``__unpack_data_size``; SDK-py-2025 data descriptions)."""
    return v >= (4, 1)


# --- encoding -------------------------------------------------------------------


def _packet(msg_id: int, payload: bytes) -> bytes:
    if len(payload) > 0xFFFF:
        raise ValueError(f"NatNet payload of {len(payload)} bytes does not fit the uint16 size field")
    return _HDR.pack(msg_id, len(payload)) + payload


def _cstr(s: str) -> bytes:
    return s.encode("utf-8") + b"\0"


def _section(v: Version, count: int, body: bytes) -> bytes:
    if _has_sizes(v):
        return _I32.pack(count) + _I32.pack(len(body)) + body
    return _I32.pack(count) + body


def _enc_rb(rb: RigidBody) -> bytes:
    w, x, y, z = rb.orientation
    return _RB.pack(rb.id, *rb.position, x, y, z, w, rb.mean_error, rb.params)


def encode_frame(frame: FrameOfData, version: Version) -> bytes:
    """A NAT_FRAMEOFDATA packet (header included) in the given bitstream version."""
    v = check_version(version)
    out = [_I32.pack(frame.frame_number)]
    ms = b"".join(_cstr(m.name) + _I32.pack(len(m.markers)) + b"".join(_V3.pack(*p) for p in m.markers)
                  for m in frame.marker_sets)
    out.append(_section(v, len(frame.marker_sets), ms))
    out.append(_section(v, len(frame.other_markers), b"".join(_V3.pack(*p) for p in frame.other_markers)))
    out.append(_section(v, len(frame.rigid_bodies), b"".join(_enc_rb(rb) for rb in frame.rigid_bodies)))
    sk = b"".join(_I32.pack(s.id) + _I32.pack(len(s.rigid_bodies)) + b"".join(_enc_rb(r) for r in s.rigid_bodies)
                  for s in frame.skeletons)
    out.append(_section(v, len(frame.skeletons), sk))
    if v >= (4, 1):
        assets = b"".join(
            _I32.pack(a.id) + _I32.pack(len(a.rigid_bodies)) + b"".join(_enc_rb(r) for r in a.rigid_bodies)
            + _I32.pack(len(a.markers))
            + b"".join(_AM.pack(m.id, *m.position, m.size, m.params, m.residual) for m in a.markers)
            for a in frame.assets)
        out.append(_section(v, len(frame.assets), assets))
    lm = b"".join(_LM.pack(m.id, *m.position, m.size, m.params, m.residual) for m in frame.labeled_markers)
    out.append(_section(v, len(frame.labeled_markers), lm))
    for group in (frame.force_plates, frame.devices):
        body = b"".join(_I32.pack(d.id) + _I32.pack(len(d.channels))
                        + b"".join(_I32.pack(len(ch)) + struct.pack(f"<{len(ch)}f", *ch) for ch in d.channels)
                        for d in group)
        out.append(_section(v, len(group), body))
    if v >= (4, 1):
        out.append(_SUFFIX41.pack(frame.timecode, frame.timecode_sub, frame.timestamp, frame.stamp_mid_exposure,
                                  frame.stamp_data_received, frame.stamp_transmit, frame.precision_secs,
                                  frame.precision_frac, frame.params))
    else:
        out.append(_SUFFIX3.pack(frame.timecode, frame.timecode_sub, frame.timestamp, frame.stamp_mid_exposure,
                                 frame.stamp_data_received, frame.stamp_transmit, frame.params))
    return _packet(NAT_FRAMEOFDATA, b"".join(out))


def _enc_rb_desc(d: RigidBodyDescription, v: Version) -> bytes:
    out = [_cstr(d.name), _I32.pack(d.id), _I32.pack(d.parent_id), _V3.pack(*d.offset)]
    out.append(_I32.pack(len(d.markers)))
    out.extend(_V3.pack(*m.offset) for m in d.markers)
    out.extend(_I32.pack(m.active_label) for m in d.markers)
    if v >= (4, 0):
        out.extend(_cstr(m.name) for m in d.markers)
    return b"".join(out)


def _enc_desc(d: Description, v: Version) -> tuple[int, bytes]:
    if isinstance(d, MarkerSetDescription):
        return 0, _cstr(d.name) + _I32.pack(len(d.marker_names)) + b"".join(_cstr(n) for n in d.marker_names)
    if isinstance(d, RigidBodyDescription):
        return 1, _enc_rb_desc(d, v)
    if isinstance(d, SkeletonDescription):
        return 2, (_cstr(d.name) + _I32.pack(d.id) + _I32.pack(len(d.rigid_bodies))
                   + b"".join(_enc_rb_desc(r, v) for r in d.rigid_bodies))
    if isinstance(d, CameraDescription):
        return 5, _cstr(d.name) + _V7.pack(*d.position, *d.orientation)
    if isinstance(d, OpaqueDescription):
        if not _has_sizes(v):
            raise ValueError(f"description type {d.type} can only be sent opaque in NatNet 4.1")
        return d.type, d.data
    raise TypeError(f"not a NatNet description: {d!r}")


def encode_modeldef(model: ModelDef, version: Version) -> bytes:
    """A NAT_MODELDEF packet: int32 count; each int32 type, [4.1: int32 size], the description."""
    v = check_version(version)
    out = [_I32.pack(len(model.descriptions))]
    for d in model.descriptions:
        kind, body = _enc_desc(d, v)
        out.append(_I32.pack(kind))
        if _has_sizes(v):
            out.append(_I32.pack(len(body)))
        out.append(body)
    return _packet(NAT_MODELDEF, b"".join(out))


def _ip4(text: str) -> tuple[int, int, int, int]:
    return tuple(socket.inet_aton(text))  # type: ignore[return-value]


def encode(msg: Message, version: Version = (4, 1)) -> bytes:
    """Any message as a packet. ``version`` matters for frames and model definitions only."""
    if isinstance(msg, FrameOfData):
        return encode_frame(msg, version)
    if isinstance(msg, ModelDef):
        return encode_modeldef(msg, version)
    if isinstance(msg, Connect):
        payload = bytearray(271)
        payload[0:4] = b"Ping"
        payload[265:269] = bytes(msg.version)
        return _packet(NAT_CONNECT, bytes(payload))
    if isinstance(msg, ServerInfo):
        name = msg.app_name.encode("utf-8")[:255]
        return _packet(NAT_SERVERINFO, _SERVERINFO.pack(name, *msg.app_version, *msg.natnet_version,
                                                        msg.clock_frequency, msg.data_port, int(msg.multicast),
                                                        *_ip4(msg.multicast_group)))
    if isinstance(msg, Request):
        return _packet(NAT_REQUEST, _cstr(msg.command))
    if isinstance(msg, Response):
        if isinstance(msg.value, int):
            return _packet(NAT_RESPONSE, _I32.pack(msg.value))
        return _packet(NAT_RESPONSE, _cstr(msg.value))
    if isinstance(msg, MessageString):
        return _packet(NAT_MESSAGESTRING, _cstr(msg.text))
    simple = {RequestModelDef: NAT_REQUEST_MODELDEF, RequestFrame: NAT_REQUEST_FRAMEOFDATA,
              KeepAlive: NAT_KEEPALIVE, Disconnect: NAT_DISCONNECT, UnrecognizedRequest: NAT_UNRECOGNIZED_REQUEST}
    for cls, mid in simple.items():
        if isinstance(msg, cls):
            return _packet(mid, b"")
    raise TypeError(f"not a NatNet message: {msg!r}")


# --- decoding -------------------------------------------------------------------


class _Reader:
    """A cursor over one payload; every read past the end is :class:`NatNetTruncated`."""

    __slots__ = ("buf", "pos", "end")

    def __init__(self, buf: bytes, pos: int, end: int):
        self.buf, self.pos, self.end = buf, pos, end

    def take(self, st: struct.Struct) -> tuple:
        p = self.pos
        q = p + st.size
        if q > self.end:
            raise NatNetTruncated(f"needs {q - self.end} more bytes at offset {p}")
        self.pos = q
        return st.unpack_from(self.buf, p)

    def i32(self) -> int:
        return self.take(_I32)[0]

    def count(self, min_item: int, what: str) -> int:
        n = self.i32()
        if n < 0 or n > _MAX_COUNT:
            raise NatNetParseError(f"{what} count {n} is impossible")
        if n * min_item > self.end - self.pos:
            raise NatNetTruncated(f"{what} count {n} needs at least {n * min_item} bytes, "
                                  f"{self.end - self.pos} left")
        return n

    def cstr(self) -> str:
        i = self.buf.find(b"\0", self.pos, self.end)
        if i < 0:
            raise NatNetTruncated(f"string at offset {self.pos} has no NUL")
        raw = self.buf[self.pos:i]
        self.pos = i + 1
        return raw.decode("utf-8", errors="replace")

    def skip(self, n: int) -> bytes:
        if n < 0:
            raise NatNetParseError(f"negative size {n}")
        if self.pos + n > self.end:
            raise NatNetTruncated(f"size {n} runs past the end")
        raw = self.buf[self.pos:self.pos + n]
        self.pos += n
        return raw


def _section_start(r: _Reader, v: Version, min_item: int, what: str) -> tuple[int, int]:
    """(count, position where the section must end, or -1 when no size is sent)."""
    n = r.count(min_item, what)
    if _has_sizes(v):
        size = r.i32()
        if size < 0 or r.pos + size > r.end:
            raise NatNetTruncated(f"{what} size {size} runs past the end")
        return n, r.pos + size
    return n, -1


def _section_end(r: _Reader, stop: int, what: str) -> None:
    if stop >= 0 and r.pos != stop:
        raise NatNetParseError(f"{what} section is {r.pos - stop:+d} bytes off its declared size")


def _rb(t: tuple) -> RigidBody:
    return RigidBody(t[0], (t[1], t[2], t[3]), (t[7], t[4], t[5], t[6]), t[8], t[9])


def decode_frame(buf: bytes, version: Version, start: int = 4, end: int | None = None) -> FrameOfData:
    """Decode a NAT_FRAMEOFDATA payload ``buf[start:end]`` (v = bitstream version).

    Layout (SDK-py ``__unpack_mocap_data`` and helpers; "[size]" = int32 byte count, 4.1+):
    int32 frame number; marker sets: count [size], each NUL name, int32 n, n x 3 float32;
    legacy other markers: count [size], n x 3 float32; rigid bodies: count [size], each
    38 bytes (int32 id, 3 float32 position, float32 qx qy qz qw, float32 mean error, int16
    params); skeletons: count [size], each int32 id, int32 n, n rigid bodies; (4.1) assets:
    count [size], each int32 id, int32 n, n rigid bodies, int32 m, m markers of 26 bytes;
    labeled markers: count [size], 26 bytes each (int32 id, 3 float32, float32 size,
    int16 params, float32 residual); force plates then devices: count [size], each int32
    id, int32 channels, per channel int32 n and n float32; suffix: uint32 timecode, uint32
    sub, float64 timestamp, uint64 mid-exposure, uint64 received, uint64 transmit ticks,
    (4.1) uint32 precision seconds, uint32 fraction, int16 params.

    4.0 suffix: SDK-py reads the precision stamps for every major >= 4 (its comment says
    "4.1 and later"), SDK-py-2025 only for 4.1+; a 4.0 frame is accepted either way,
    decided by the bytes left.
    """
    v = version
    r = _Reader(buf, start, len(buf) if end is None else end)
    frame_number = r.i32()

    n, stop = _section_start(r, v, 5, "marker set")
    marker_sets = []
    for _ in range(n):
        name = r.cstr()
        k = r.count(12, "marker")
        pts = tuple(r.take(_V3) for _ in range(k))
        marker_sets.append(MarkerSet(name, pts))
    _section_end(r, stop, "marker set")

    n, stop = _section_start(r, v, 12, "other marker")
    other = tuple(r.take(_V3) for _ in range(n))
    _section_end(r, stop, "other marker")

    n, stop = _section_start(r, v, _RB.size, "rigid body")
    take, rbst = r.take, _RB
    rigid_bodies = tuple([_rb(take(rbst)) for _ in range(n)])
    _section_end(r, stop, "rigid body")

    n, stop = _section_start(r, v, 8, "skeleton")
    skeletons = []
    for _ in range(n):
        sid = r.i32()
        k = r.count(_RB.size, "skeleton rigid body")
        skeletons.append(Skeleton(sid, tuple(_rb(r.take(_RB)) for _ in range(k))))
    _section_end(r, stop, "skeleton")

    assets = []
    if v >= (4, 1):
        n, stop = _section_start(r, v, 12, "asset")
        for _ in range(n):
            aid = r.i32()
            k = r.count(_RB.size, "asset rigid body")
            arbs = tuple(_rb(r.take(_RB)) for _ in range(k))
            k = r.count(_AM.size, "asset marker")
            ams = []
            for _ in range(k):
                t = r.take(_AM)
                ams.append(AssetMarker(t[0], (t[1], t[2], t[3]), t[4], t[5], t[6]))
            assets.append(Asset(aid, arbs, tuple(ams)))
        _section_end(r, stop, "asset")

    n, stop = _section_start(r, v, _LM.size, "labeled marker")
    labeled = []
    for _ in range(n):
        t = r.take(_LM)
        labeled.append(LabeledMarker(t[0], (t[1], t[2], t[3]), t[4], t[5], t[6]))
    _section_end(r, stop, "labeled marker")

    groups = []
    for what in ("force plate", "device"):
        n, stop = _section_start(r, v, 8, what)
        items = []
        for _ in range(n):
            did = r.i32()
            nch = r.count(4, f"{what} channel")
            chans = []
            for _ in range(nch):
                k = r.count(4, f"{what} sample")
                chans.append(r.take(struct.Struct(f"<{k}f")) if k else ())
            items.append(AnalogDevice(did, tuple(tuple(c) for c in chans)))
        _section_end(r, stop, what)
        groups.append(tuple(items))

    left = r.end - r.pos
    if v >= (4, 1) or (v == (4, 0) and left >= _SUFFIX41.size):
        tc, tcs, ts, mid, rec, tx, psec, pfrac, params = r.take(_SUFFIX41)
    else:
        tc, tcs, ts, mid, rec, tx, params = r.take(_SUFFIX3)
        psec = pfrac = 0
    return FrameOfData(frame_number, rigid_bodies, tuple(marker_sets), other, tuple(skeletons), tuple(assets),
                       tuple(labeled), groups[0], groups[1], tc, tcs, ts, mid, rec, tx, psec, pfrac, params)


def _dec_rb_desc(r: _Reader, v: Version) -> RigidBodyDescription:
    # SDK-py __unpack_rigid_body_description: name, id, parent id, 3 float32 offset; (v >= 3)
    # int32 n, n x 3 float32 offsets, n x int32 active labels, (v >= 4) n NUL names.
    name = r.cstr()
    rid = r.i32()
    parent = r.i32()
    off = r.take(_V3)
    n = r.count(16, "rigid body marker")
    offsets = [r.take(_V3) for _ in range(n)]
    labels = [r.i32() for _ in range(n)]
    names = [r.cstr() for _ in range(n)] if v >= (4, 0) else [""] * n
    return RigidBodyDescription(name, rid, parent, off,
                                tuple(RBMarker(o, a, nm) for o, a, nm in zip(offsets, labels, names)))


def decode_modeldef(buf: bytes, version: Version, start: int = 4, end: int | None = None) -> ModelDef:
    """Decode a NAT_MODELDEF payload (SDK-py ``__unpack_data_descriptions``).

    int32 count; each int32 type (0 marker set, 1 rigid body, 2 skeleton, 3 force plate,
    4 device, 5 camera, 6 asset), in 4.1 an int32 byte size (SDK-py-2025), then the
    description. 4.1 skips types 3, 4, 6 by their size; before 4.1 decoding stops there
    (``complete=False``), as the SDK sample does for a type it does not know.
    """
    v = version
    r = _Reader(buf, start, len(buf) if end is None else end)
    n = r.count(4, "description")
    out: list[Description] = []
    for _ in range(n):
        kind = r.i32()
        stop = -1
        if _has_sizes(v):
            size = r.i32()
            if size < 0 or r.pos + size > r.end:
                raise NatNetTruncated(f"description size {size} runs past the end")
            stop = r.pos + size
        if kind == 0:
            name = r.cstr()
            k = r.count(1, "marker name")
            out.append(MarkerSetDescription(name, tuple(r.cstr() for _ in range(k))))
        elif kind == 1:
            out.append(_dec_rb_desc(r, v))
        elif kind == 2:
            name = r.cstr()
            sid = r.i32()
            k = r.count(21, "bone")
            out.append(SkeletonDescription(name, sid, tuple(_dec_rb_desc(r, v) for _ in range(k))))
        elif kind == 5:
            name = r.cstr()
            t = r.take(_V7)
            out.append(CameraDescription(name, t[0:3], t[3:7]))
        elif stop >= 0:
            out.append(OpaqueDescription(kind, r.skip(stop - r.pos)))
        else:
            return ModelDef(tuple(out), complete=False)
        if stop >= 0 and r.pos != stop:
            raise NatNetParseError(f"description type {kind} is {r.pos - stop:+d} bytes off its declared size")
    return ModelDef(tuple(out))


def decode(data: bytes, version: Version = (4, 1)) -> Message:
    """One packet to a message value; :class:`NatNetParseError` when malformed.

    ``version`` is the bitstream version in use (frames and model definitions depend on it).
    """
    if len(data) < 4:
        raise NatNetTruncated(f"{len(data)} bytes cannot hold the 4-byte header")
    msg_id, size = _HDR.unpack_from(data, 0)
    end = 4 + size
    if end > len(data):
        raise NatNetTruncated(f"header says {size} payload bytes, {len(data) - 4} arrived")
    if msg_id == NAT_FRAMEOFDATA:
        return decode_frame(data, version, 4, end)
    if msg_id == NAT_MODELDEF:
        return decode_modeldef(data, version, 4, end)
    payload = bytes(data[4:end])
    if msg_id == NAT_CONNECT:
        if size >= 269:
            return Connect(tuple(payload[265:269]))  # type: ignore[arg-type]
        return Connect((0, 0, 0, 0))
    if msg_id == NAT_SERVERINFO:
        if size < _SERVERINFO.size:
            if size < 264:
                raise NatNetTruncated(f"server info of {size} bytes")
            # pre-3.0 servers send only name and versions (SDK-py __unpack_server_info)
            payload = payload[:264] + bytes(_SERVERINFO.size - 264)
        t = _SERVERINFO.unpack_from(payload, 0)
        name = t[0].split(b"\0", 1)[0].decode("utf-8", errors="replace")
        return ServerInfo(name, t[1:5], t[5:9], t[9], t[10], bool(t[11]), socket.inet_ntoa(bytes(t[12:16])))
    if msg_id == NAT_RESPONSE:
        if size == 4:
            return Response(_I32.unpack_from(payload, 0)[0])
        return Response(payload.split(b"\0", 1)[0].decode("utf-8", errors="replace"))
    if msg_id == NAT_REQUEST:
        return Request(payload.split(b"\0", 1)[0].decode("utf-8", errors="replace"))
    if msg_id == NAT_MESSAGESTRING:
        return MessageString(payload.split(b"\0", 1)[0].decode("utf-8", errors="replace"))
    simple = {NAT_REQUEST_MODELDEF: RequestModelDef, NAT_REQUEST_FRAMEOFDATA: RequestFrame,
              NAT_KEEPALIVE: KeepAlive, NAT_DISCONNECT: Disconnect, NAT_UNRECOGNIZED_REQUEST: UnrecognizedRequest}
    if msg_id in simple:
        return simple[msg_id]()
    raise NatNetParseError(f"unknown message id {msg_id}")


@dataclass
class ParseStats:
    """Counters of a parser: every packet is either ``parsed`` or one of the rejections."""

    received: int = 0
    parsed: int = 0
    truncated: int = 0
    malformed: int = 0
    unknown: int = 0
    last_error: str = ""

    @property
    def rejected(self) -> int:
        return self.truncated + self.malformed + self.unknown


class NatNetParser:
    """The sans-IO receiver: ``feed(bytes) -> Message | None``, never raising on bad bytes."""

    def __init__(self, version: Version = (4, 1)):
        self.version = check_version(version)
        self.stats = ParseStats()

    def set_version(self, version: Sequence[int]) -> None:
        """Switch the bitstream version (:class:`NatNetVersionError` if unsupported)."""
        self.version = check_version(version)

    def feed(self, data: bytes) -> Message | None:
        s = self.stats
        s.received += 1
        try:
            msg = decode(data, self.version)
        except NatNetTruncated as exc:
            s.truncated += 1
            s.last_error = f"truncated: {exc}"
            return None
        except NatNetParseError as exc:
            if str(exc).startswith("unknown message id"):
                s.unknown += 1
            else:
                s.malformed += 1
            s.last_error = str(exc)
            return None
        except (struct.error, ValueError, IndexError, OverflowError, MemoryError) as exc:  # defensive
            s.malformed += 1
            s.last_error = f"{type(exc).__name__}: {exc}"
            return None
        s.parsed += 1
        return msg


# --- frames to poses --------------------------------------------------------------


@dataclass(frozen=True)
class NatNetTiming:
    """NatNet's own stamps of one frame: ``timestamp`` (s, Motive), ticks and their rate (Hz)."""

    frame_number: int
    timestamp: float
    mid_exposure: int
    data_received: int
    transmit: int
    clock_frequency: int
    precision_secs: int = 0
    precision_frac: int = 0

    @property
    def software_latency(self) -> float | None:
        """Seconds from camera data received to transmit (Motive's processing)."""
        if not self.clock_frequency or not self.data_received:
            return None
        return (self.transmit - self.data_received) / self.clock_frequency

    @property
    def system_latency(self) -> float | None:
        """Seconds from mid-exposure to transmit; None when the cameras do not stamp it."""
        if not self.clock_frequency or not self.mid_exposure:
            return None
        return (self.transmit - self.mid_exposure) / self.clock_frequency


@dataclass(frozen=True)
class NatNetPoseFrame(PoseFrame):
    """A PoseFrame (world ENU, ``t`` = local monotonic receive time, s) with NatNet extras.

    ``bodies`` holds the tracked bodies only; ``untracked`` the named bodies whose
    tracking-valid flag was clear; ``errors`` the mean marker error (m) per body.
    """

    timing: NatNetTiming | None = None
    untracked: frozenset[str] = frozenset()
    errors: Mapping[str, float] = field(default_factory=dict)


def frame_to_poses(frame: FrameOfData, names: Mapping[int, str], t: float,
                   clock_frequency: int = 0) -> NatNetPoseFrame:
    """The named rigid bodies of a frame in world ENU (via :mod:`groundstation.frames`)."""
    bodies: dict[str, Pose] = {}
    untracked = set()
    errors = {}
    for rb in frame.rigid_bodies:
        name = names.get(rb.id)
        if name is None:
            continue
        if not rb.params & 0x01:
            untracked.add(name)
            continue
        bodies[name] = Pose(t, motive_to_enu(rb.position), motive_q_to_enu(rb.orientation))
        errors[name] = rb.mean_error
    timing = NatNetTiming(frame.frame_number, frame.timestamp, frame.stamp_mid_exposure, frame.stamp_data_received,
                          frame.stamp_transmit, clock_frequency, frame.precision_secs, frame.precision_frac)
    return NatNetPoseFrame(t, bodies, timing, frozenset(untracked), errors)


# --- configuration ------------------------------------------------------------------


@dataclass(frozen=True)
class NatNetConfig:
    """``config/mocap.toml`` [natnet]: where Motive is and how to listen (ports are UDP)."""

    server: str = "127.0.0.1"
    local: str = "127.0.0.1"
    command_port: int = DEFAULT_COMMAND_PORT
    data_port: int = DEFAULT_DATA_PORT
    multicast: bool = False
    multicast_group: str | None = None
    version: Version = (4, 1)
    keepalive_s: float = 1.0
    timeout_s: float = 2.0
    bodies: Mapping[str, int] = field(default_factory=dict)
    arena_margin: float = 1.0  # m a position may lie outside arena.toml's arena (mocap/natnet_guard.py)
    restart_after_s: float = 2.0  # s of silence after which a frame that goes back is a server restart


def load_mocap_raw(user_dir: str | Path | None = None) -> dict:
    """mocap.toml as a dict: the default, with the user folder's keys on top."""
    from groundstation import config as gc
    raw = gc.load_raw(user_dir)
    if "mocap.toml" in raw:
        return raw["mocap.toml"]
    entry = gc.defaults_dir().joinpath("mocap.toml")
    data = gc._read_toml(entry.read_text(encoding="utf-8"), "defaults/mocap.toml") if entry.is_file() else {}
    if user_dir is not None:
        path = Path(user_dir) / "mocap.toml"
        if path.exists():
            data = gc._merge(data, gc._read_toml(path.read_text(encoding="utf-8"), str(path)))
    return data


def load_natnet_config(user_dir: str | Path | None = None) -> NatNetConfig:
    """The [natnet] table checked; a bad value is a ConfigError naming mocap.toml and the key."""
    from groundstation.config import ConfigError
    t = load_mocap_raw(user_dir).get("natnet", {})
    w = "mocap.toml: natnet"

    def port(key: str, default: int) -> int:
        value = t.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 65535:
            raise ConfigError(f"{w}.{key}: must be a UDP port 0..65535, got {value!r}")
        return value

    def pos(key: str, default: float) -> float:
        value = t.get(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
            raise ConfigError(f"{w}.{key}: must be a positive number, got {value!r}")
        return float(value)

    try:
        version = parse_version(str(t.get("version", "4.1")))
    except NatNetVersionError as exc:
        raise ConfigError(f"{w}.version: {exc}") from None
    bodies = t.get("bodies", {})
    if not isinstance(bodies, Mapping) or not all(isinstance(v, int) and not isinstance(v, bool)
                                                  for v in bodies.values()):
        raise ConfigError(f"{w}.bodies: must map body names to integer rigid-body ids")
    group = t.get("multicast_group") or None
    if group is not None:
        try:
            socket.inet_aton(group)
        except (OSError, TypeError):
            raise ConfigError(f"{w}.multicast_group: not an IPv4 address: {group!r}") from None
    return NatNetConfig(str(t.get("server", "127.0.0.1")), str(t.get("local", "127.0.0.1")),
                        port("command_port", DEFAULT_COMMAND_PORT), port("data_port", DEFAULT_DATA_PORT),
                        bool(t.get("multicast", False)), group, version, pos("keepalive_s", 1.0),
                        pos("timeout_s", 2.0), dict(bodies), pos("arena_margin", 1.0), pos("restart_after_s", 2.0))


# --- the asyncio client -----------------------------------------------------------------


class _Proto(asyncio.DatagramProtocol):
    def __init__(self, sink):
        self.sink = sink

    def datagram_received(self, data: bytes, addr) -> None:
        self.sink(data, addr, monotonic())

    def error_received(self, exc: Exception) -> None:  # ICMP port unreachable and the like
        log.debug("natnet socket error: %s", exc)


class NatNetTimeout(TimeoutError):
    """The server did not answer the handshake in time."""


class NatNetClient:
    """Connects to a NatNet server (Motive or :class:`fakes.natnet.NatNetServer`).

    Unicast: NAT_CONNECT to the command port, SERVERINFO back, optional ``Bitstream,M.m``
    request, NAT_REQUEST_MODELDEF, then frames arrive on the command socket (the SDK
    sample's command thread decodes NAT_FRAMEOFDATA too) while we send NAT_KEEPALIVE every
    ``keepalive_s``. Multicast: the data socket joins the group (from config, else from
    SERVERINFO) on ``local`` and binds the data port. ``names`` (config: name -> id)
    overrides the model definitions.

    Every datagram goes through a :class:`~groundstation.mocap.natnet_guard.NatNetGate`
    (``limits``: arena bounds, quaternion tolerance, restart silence): only the server's
    frames with sane values, in order, reach :meth:`frames`; the rest are counted by
    reason in :attr:`counters`. Frames that arrive before the model definition are held
    (up to ``queue_size``) and checked once it is known.
    """

    def __init__(self, server: str = "127.0.0.1", command_port: int = DEFAULT_COMMAND_PORT, *,
                 local: str = "127.0.0.1", data_port: int | None = None, multicast: bool = False,
                 multicast_group: str | None = None, version: Version = (4, 1),
                 names: Mapping[str, int] | None = None, keepalive_s: float = 1.0, timeout_s: float = 2.0,
                 queue_size: int = 256, limits=None, rcvbuf: int = 4 << 20):
        from groundstation.mocap.natnet_guard import NatNetGate
        self.server, self.command_port, self.local = server, command_port, local
        self.data_port, self.multicast, self.multicast_group = data_port, multicast, multicast_group
        self.requested_version = check_version(version)
        self.config_names = dict(names or {})
        self.keepalive_s, self.timeout_s = keepalive_s, timeout_s
        self.parser = NatNetParser(self.requested_version)
        self.gate = NatNetGate(self.parser, limits)
        self.rcvbuf = rcvbuf  # bytes: a burst of stray datagrams is absorbed, not dropped unseen
        self._pending: list[tuple[FrameOfData, float]] = []
        self.server_info: ServerInfo | None = None
        self.model: ModelDef | None = None
        self.names: dict[int, str] = {}
        self.warnings: list[str] = []
        self._control: asyncio.Queue = asyncio.Queue()
        self._frames: asyncio.Queue = asyncio.Queue(maxsize=queue_size)
        self._cmd: asyncio.DatagramTransport | None = None
        self._data: asyncio.DatagramTransport | None = None
        self._tasks: list[asyncio.Task] = []
        self._checked_names = False

    @classmethod
    def from_config(cls, cfg: NatNetConfig, arena_size: Sequence[float] | None = None, **over) -> "NatNetClient":
        """A client as mocap.toml says; ``arena_size`` (arena.toml, m) bounds positions
        with ``cfg.arena_margin``; None: no position bound."""
        from groundstation.mocap.natnet_guard import EdgeLimits
        limits = (EdgeLimits.from_arena(arena_size, cfg.arena_margin, restart_after_s=cfg.restart_after_s)
                  if arena_size is not None else EdgeLimits(restart_after_s=cfg.restart_after_s))
        kw = dict(local=cfg.local, data_port=cfg.data_port, multicast=cfg.multicast,
                  multicast_group=cfg.multicast_group, version=cfg.version, names=cfg.bodies,
                  keepalive_s=cfg.keepalive_s, timeout_s=cfg.timeout_s, limits=limits)
        kw.update(over)
        return cls(cfg.server, cfg.command_port, **kw)

    @property
    def stats(self) -> ParseStats:
        return self.parser.stats

    @property
    def counters(self):
        """A :class:`~groundstation.mocap.natnet_guard.NatNetCounters` snapshot (immutable)."""
        return self.gate.counters

    @property
    def overflow(self) -> int:
        """Accepted frames dropped because nobody read them (the oldest go first)."""
        return self.gate.counters.overflow

    @property
    def version(self) -> Version:
        return self.parser.version

    # -- receive ----------------------------------------------------------------
    def _on_packet(self, data: bytes, addr, t: float) -> None:
        msg = self.gate.feed(data, addr, t)
        if msg is None:
            return
        if isinstance(msg, FrameOfData):
            if self.gate.declared is None:  # no model definition yet: hold it unchecked
                if len(self._pending) >= self._frames.maxsize:
                    self.gate.count("overflow")
                else:
                    self._pending.append((msg, t))
                return
            self._queue(msg, t)
        elif isinstance(msg, ModelDef):
            self._apply_model(msg)
            self._control.put_nowait(msg)
        else:
            self._control.put_nowait(msg)

    def _queue(self, frame: FrameOfData, t: float) -> None:
        if self._frames.full():
            self._frames.get_nowait()
            self.gate.count("overflow")
        self._frames.put_nowait((frame, t))

    def _apply_model(self, model: ModelDef) -> None:
        self.model = model
        names = model.rigid_body_names()
        for name, rid in self.config_names.items():
            names = {k: v for k, v in names.items() if v != name}
            names[rid] = name
        self.names = names
        self.gate.declare(names)
        pending, self._pending = self._pending, []
        for frame, t in pending:
            if self.gate.check_frame(frame, t):
                self._queue(frame, t)

    async def _expect(self, kind, timeout: float):
        deadline = asyncio.get_running_loop().time() + timeout
        while True:
            left = deadline - asyncio.get_running_loop().time()
            if left <= 0:
                raise NatNetTimeout(f"no {kind.__name__} from {self.server}:{self.command_port} in {timeout:.1f} s")
            try:
                msg = await asyncio.wait_for(self._control.get(), left)
            except asyncio.TimeoutError:
                continue
            if isinstance(msg, kind):
                return msg

    def _send(self, msg: Message) -> None:
        assert self._cmd is not None
        self._cmd.sendto(encode(msg, self.version), (self.server, self.command_port))

    async def _ask(self, msg: Message, kind, tries: int = 3):
        for attempt in range(tries):
            self._send(msg)
            try:
                return await self._expect(kind, self.timeout_s / tries)
            except NatNetTimeout:
                if attempt == tries - 1:
                    raise
        raise AssertionError("unreachable")

    # -- connect ----------------------------------------------------------------
    async def connect(self) -> ServerInfo:
        """Handshake; raises :class:`NatNetTimeout` or :class:`NatNetVersionError`."""
        loop = asyncio.get_running_loop()
        # the server's address, resolved once: datagrams from anywhere else are not Motive's
        server_ip = (await loop.getaddrinfo(self.server, self.command_port, family=socket.AF_INET,
                                            type=socket.SOCK_DGRAM))[0][4][0]
        self.gate.set_peer(server_ip, self.command_port)
        self._cmd, _ = await loop.create_datagram_endpoint(lambda: _Proto(self._on_packet),
                                                           local_addr=(self.local, 0), family=socket.AF_INET)
        self._grow_rcvbuf(self._cmd.get_extra_info("socket"))
        want = self.requested_version
        info = await self._ask(Connect((want[0], want[1], 0, 0)), ServerInfo)
        self.server_info = info
        try:
            served = check_version(info.natnet_version[:2])
        except NatNetVersionError as exc:
            await self.close()
            raise NatNetVersionError(f"server {info.app_name!r}: {exc}") from None
        self.parser.set_version(served)
        if served != want and served >= (4, 0) and not self.multicast:
            # SDK-py set_nat_net_version: "Bitstream,M.m" over NAT_REQUEST, unicast and 4.x only
            reply = await self._ask(Request(f"Bitstream,{want[0]}.{want[1]}"), Response)
            if reply.value == 0 or (isinstance(reply.value, str) and not reply.value.lower().startswith("fail")):
                self.parser.set_version(want)
        if self.multicast:
            # multicast frames leave Motive's data socket (any port), from its address
            self.gate.set_peer(server_ip, None)
            await self._open_multicast(info)
        else:
            self._tasks.append(asyncio.create_task(self._keepalive()))
        self.gate.expect_model = True
        model = await self._ask(RequestModelDef(), ModelDef)
        self.gate.handshake = False  # from now on only frames and requested model definitions
        if self.model is not model:
            self._apply_model(model)
        return info

    def _grow_rcvbuf(self, sock) -> None:
        if sock is not None and self.rcvbuf:
            try:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, self.rcvbuf)
            except OSError as exc:  # capped by net.core.rmem_max; the default still works
                log.debug("SO_RCVBUF %d: %s", self.rcvbuf, exc)

    async def _open_multicast(self, info: ServerInfo) -> None:
        group = self.multicast_group or info.multicast_group
        port = self.data_port if self.data_port is not None else info.data_port
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(("", port))
        sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP,
                        socket.inet_aton(group) + socket.inet_aton(self.local))
        sock.setblocking(False)
        self._grow_rcvbuf(sock)
        loop = asyncio.get_running_loop()
        self._data, _ = await loop.create_datagram_endpoint(lambda: _Proto(self._on_packet), sock=sock)

    async def _keepalive(self) -> None:
        while True:
            await asyncio.sleep(self.keepalive_s)
            if self._cmd is not None and not self._cmd.is_closing():
                self._send(KeepAlive())

    def _check_names(self, frame: FrameOfData) -> None:
        self._checked_names = True
        sent = {rb.id for rb in frame.rigid_bodies}
        described = set(self.model.rigid_body_names()) if self.model else set()
        for name, rid in self.config_names.items():
            if rid not in sent:
                where = "described but not streamed" if rid in described else "neither described nor streamed"
                text = (f"mocap.toml natnet.bodies: {name!r} = {rid} is {where} by "
                        f"{self.server_info.app_name if self.server_info else 'the server'}")
                self.warnings.append(text)
                log.warning(text)

    async def frames(self) -> AsyncIterator[NatNetPoseFrame]:
        """Pose frames as they arrive, forever (``t`` = time.monotonic() at receive)."""
        freq = self.server_info.clock_frequency if self.server_info else 0
        while True:
            frame, t = await self._frames.get()
            if not self._checked_names:
                self._check_names(frame)
            if frame.models_changed and self._cmd is not None:
                self.gate.expect_model = True
                self._send(RequestModelDef())
            yield frame_to_poses(frame, self.names, t, freq)

    async def next_frame(self, timeout: float | None = None) -> NatNetPoseFrame:
        """The next pose frame (``asyncio.TimeoutError`` after ``timeout`` s)."""
        it = self.frames()
        try:
            return await asyncio.wait_for(it.__anext__(), timeout)
        finally:
            await it.aclose()

    async def close(self) -> None:
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            try:
                await task
            except (asyncio.CancelledError, Exception):
                pass
        self._tasks.clear()
        for tr in (self._data, self._cmd):
            if tr is not None:
                tr.close()
        self._data = self._cmd = None

    async def __aenter__(self) -> "NatNetClient":
        await self.connect()
        return self

    async def __aexit__(self, *exc) -> None:
        await self.close()


def accepts_time(fn) -> bool:
    """True when a pose source takes the time argument (``f(t)``), False for ``f()``."""
    try:
        params = [p for p in inspect.signature(fn).parameters.values()
                  if p.default is p.empty and p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    except (TypeError, ValueError):
        return True
    return len(params) >= 1

