"""Record PoseFrames to a crash-safe, appendable file and replay them on their own clock.

Why: a flight replays from a log (ARCHITECTURE.md), tests feed the tracker a real take, and
a recorder killed mid-write must not lose what it already wrote.

File layout (``.gsrec``, little-endian)::

    header, 12 bytes:
        8 bytes  magic b"GSREC\\x00\\r\\n"  (the CR LF catches text-mode mangling)
        uint16   format version, = 1
        uint16   reserved, = 0
    then records, one per PoseFrame, back to back:
        uint32   n, payload length in bytes
        uint32   CRC-32 (zlib.crc32) of the payload
        n bytes  payload:
            float64  t, frame time (s, the recording host's monotonic clock)
            uint16   body count
            per body:
                uint8        name length L (bytes), then L bytes of UTF-8 name
                float64      pose t (s)
                3 x float64  position x, y, z (m, world ENU)
                4 x float64  orientation w, x, y, z

A reader stops at the first record that is incomplete or fails its CRC: a file cut
anywhere reads back every whole frame before the cut (``RecordingReader.tail`` says how
many bytes were left over). Opening an existing file to append first truncates such a
torn tail, so later frames stay reachable. The recorder flushes after every frame (safe
against a crash of the process); ``fsync=True`` also survives a power cut.

Use: ``await record(source, "take.gsrec")``; ``async for f in replay("take.gsrec",
speed=2.0): tracker.update(f)``; out to zenoh: ``await mocap.zenoh.bridge(replay(path),
publisher)``. :func:`replay` also takes Motive ``.csv`` exports (:mod:`mocap.motive_csv`).
"""

from __future__ import annotations

import asyncio
import math
import os
import struct
import time
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import AsyncIterator, Awaitable, Callable, Iterable, Iterator

from groundstation.config import ConfigError, load_raw
from groundstation.types import Pose, PoseFrame

MAGIC = b"GSREC\x00\r\n"
VERSION = 1
_HEADER = struct.Struct("<8sHH")
HEADER_SIZE = _HEADER.size  # 12
_RECORD = struct.Struct("<II")
_FRAME = struct.Struct("<dH")
_BODY = struct.Struct("<d3d4d")
MAX_RECORD = 16 * 1024 * 1024  # a longer length prefix is corruption, not a frame


class RecordingError(ValueError):
    """A file that is not a recording (bad magic or version); says which file."""


# --- sans-IO codec -----------------------------------------------------------


def encode_frame(frame: PoseFrame) -> bytes:
    """One whole record (length, CRC, payload) for a frame."""
    parts = [_FRAME.pack(float(frame.t), len(frame.bodies))]
    for name, pose in frame.bodies.items():
        raw = name.encode("utf-8")
        if len(raw) > 255:
            raise ValueError(f"body name {name[:20]!r}...: longer than 255 bytes")
        parts.append(bytes([len(raw)]) + raw)
        parts.append(_BODY.pack(float(pose.t), *map(float, pose.position), *map(float, pose.orientation)))
    payload = b"".join(parts)
    return _RECORD.pack(len(payload), zlib.crc32(payload)) + payload


def decode_payload(payload: bytes) -> PoseFrame:
    """The PoseFrame of a CRC-checked payload; ValueError if it does not parse."""
    t, count = _FRAME.unpack_from(payload, 0)
    at = _FRAME.size
    bodies = {}
    for _ in range(count):
        n = payload[at]
        name = payload[at + 1:at + 1 + n].decode("utf-8")
        at += 1 + n
        v = _BODY.unpack_from(payload, at)
        at += _BODY.size
        bodies[name] = Pose(v[0], (v[1], v[2], v[3]), (v[4], v[5], v[6], v[7]))
    if at != len(payload):
        raise ValueError(f"{len(payload) - at} stray bytes after the last body")
    return PoseFrame(t, bodies)


def header() -> bytes:
    return _HEADER.pack(MAGIC, VERSION, 0)


def _check_header(data: bytes, where: str) -> bool:
    """True if ``data`` starts with a whole valid header; False if it is a cut-off one."""
    if len(data) < HEADER_SIZE:
        if header().startswith(data):
            return False
        raise RecordingError(f"{where}: not a pose recording (bad magic)")
    magic, version, _ = _HEADER.unpack_from(data, 0)
    if magic != MAGIC:
        raise RecordingError(f"{where}: not a pose recording (bad magic)")
    if version != VERSION:
        raise RecordingError(f"{where}: recording format version {version}, this reader knows {VERSION}")
    return True


def parse(data: bytes, where: str = "<bytes>") -> tuple[list[PoseFrame], int]:
    """Every whole frame of a recording's bytes, and the offset just after the last one."""
    if not _check_header(data, where):
        return [], 0
    frames, at = [], HEADER_SIZE
    while at + _RECORD.size <= len(data):
        n, crc = _RECORD.unpack_from(data, at)
        end = at + _RECORD.size + n
        if n > MAX_RECORD or end > len(data):
            break
        payload = data[at + _RECORD.size:end]
        if zlib.crc32(payload) != crc:
            break
        try:
            frames.append(decode_payload(payload))
        except (ValueError, struct.error, IndexError, UnicodeDecodeError):
            break
        at = end
    return frames, at


# --- files -------------------------------------------------------------------


class RecordingReader:
    """Reads a recording: ``frames`` (whole frames only) and ``tail`` (bytes past the last)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        data = self.path.read_bytes()
        self.frames, self.end = parse(data, str(self.path))
        self.tail = len(data) - self.end  # a cut-off header: end 0, everything is tail

    def __iter__(self) -> Iterator[PoseFrame]:
        return iter(self.frames)

    def __len__(self) -> int:
        return len(self.frames)


def read_recording(path: str | Path) -> list[PoseFrame]:
    """Every whole frame of a ``.gsrec`` file."""
    return RecordingReader(path).frames


class Recorder:
    """Appends PoseFrames to a recording, one flushed record per frame.

    An existing file is appended to after its last whole frame (a torn tail left by a
    crash is cut off first); ``append=False`` starts the file afresh.
    """

    def __init__(self, path: str | Path, append: bool = True, fsync: bool = False):
        self.path = Path(path)
        self.fsync = fsync
        self.frames = 0
        if append and self.path.exists() and self.path.stat().st_size > 0:
            data = self.path.read_bytes()
            _, end = parse(data, str(self.path))
            self._file = open(self.path, "r+b")
            if end == 0:
                self._file.truncate(0)
                self._file.write(header())
            else:
                self._file.truncate(end)
                self._file.seek(end)
        else:
            self._file = open(self.path, "wb")
            self._file.write(header())
        self._file.flush()

    def write(self, frame: PoseFrame) -> None:
        self._file.write(encode_frame(frame))
        self._file.flush()
        if self.fsync:
            os.fsync(self._file.fileno())
        self.frames += 1

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


async def record(source: AsyncIterator[PoseFrame], path: str | Path, append: bool = True,
                 fsync: bool = False) -> int:
    """Record every frame of ``source`` until it ends (or the task is cancelled); frames written."""
    with Recorder(path, append=append, fsync=fsync) as rec:
        async for frame in source:
            rec.write(frame)
        return rec.frames


# --- replay ------------------------------------------------------------------


@dataclass(frozen=True)
class RecordingConfig:
    """``[recording]`` of mocap.toml: replay speed factor and fsync after every frame."""

    speed: float = 1.0
    fsync: bool = False

    @staticmethod
    def from_table(table: dict, where: str = "mocap.toml: recording") -> "RecordingConfig":
        speed = table.get("speed", 1.0)
        if isinstance(speed, bool) or not isinstance(speed, (int, float)) or not speed > 0:
            raise ConfigError(f"{where}.speed: must be a positive number, got {speed!r}")
        fsync = table.get("fsync", False)
        if not isinstance(fsync, bool):
            raise ConfigError(f"{where}.fsync: must be true or false, got {fsync!r}")
        return RecordingConfig(float(speed), fsync)


def load_recording_config(user_dir: str | Path | None = None) -> RecordingConfig:
    return RecordingConfig.from_table(load_raw(user_dir).get("mocap.toml", {}).get("recording", {}))


def open_frames(path: str | Path) -> list[PoseFrame]:
    """The frames of a ``.gsrec`` recording or a Motive ``.csv`` take export."""
    p = Path(path)
    if p.suffix.lower() == ".csv":
        from groundstation.mocap.motive_csv import read_motive_csv
        return read_motive_csv(p)
    return read_recording(p)


async def replay(source: str | Path | Iterable[PoseFrame], speed: float = 1.0,
                 sleep: Callable[[float], Awaitable[None]] = asyncio.sleep,
                 clock: Callable[[], float] = time.monotonic,
                 retime: bool = False) -> AsyncIterator[PoseFrame]:
    """Yield the frames of a recording paced by their own timestamps, ``speed`` times faster.

    Frame k is yielded at ``start + (t_k - t_0) / speed`` on ``clock`` (s); the schedule is
    absolute, so a slow consumer catches up instead of drifting. ``speed=math.inf`` replays
    as fast as possible. Frames keep their recorded times unless ``retime``, which maps them
    onto ``clock`` (t = start + (t_k - t_0) / speed, poses shifted the same way) for a live
    runtime that expects its own monotonic time. ``sleep`` and ``clock`` are injectable so
    tests need not wait.
    """
    if not speed > 0:
        raise ValueError(f"replay speed must be positive, got {speed}")
    frames = open_frames(source) if isinstance(source, (str, Path)) else source
    start = t0 = None
    for frame in frames:
        if t0 is None:
            t0, start = frame.t, clock()
        due = start + (frame.t - t0) / speed if math.isfinite(speed) else start
        delay = due - clock()
        if delay > 0:
            await sleep(delay)
        if retime:
            def shift(t: float) -> float:
                return start + (t - t0) / speed
            frame = PoseFrame(shift(frame.t), {name: Pose(shift(p.t), p.position, p.orientation)
                                               for name, p in frame.bodies.items()})
        yield frame
