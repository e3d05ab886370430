"""The flight log: one JSON object per line, appended and flushed record by record.

Why JSON Lines: a log must be readable after a crash up to its last whole record, and
appendable by the next run. A line is written whole (``write`` + ``flush``) so a crash can
only cut the last one; :func:`read_log` stops at a cut last line and says so, and names
the line of any corrupt record in the middle.

Every record is a dict with ``kind`` (str) and ``t`` (s, the ground station's monotonic
clock). The kinds in use, with the encoders of this module for their values:

* ``header``: ``version``, ``created`` (ISO 8601 wall time), free ``meta``.
* ``tick``: one control tick of one ``drone``: ``pose`` (the drone's mocap pose or
  null), ``command`` (the command sent), and whatever the runtime adds (``goal``,
  ``setpoint``, ``status``, ``world``, ``framing_error``...).
* ``event``: ``drone`` (or null), ``level`` ("info" | "warning" | "error"), ``message``.
* ``operator``: ``drone``, ``line`` (a command or PSL sentence as typed), ``reply``.
* ``step``: an identification step test: ``drone``, ``axis``, ``amplitude`` (its unit),
  ``duration`` (s); t is when it began. Axes (groundstation.control.identify): ``pitch``,
  ``roll`` (rad), ``yaw_rate`` (rad/s), ``climb_rate`` (m/s).
* ``tlog``: ``drone``'s MAVLink link is recorded to ``path`` (pymavlink's .tlog, beside
  this log: :func:`tlog_path`; a bare name is relative to this log's folder), with the
  time mapping ``wall0`` (s since the Unix epoch), ``t0`` (s, station), ``speed``
  (station seconds per loop second): a record at station time ``t`` happened at .tlog
  time ``wall0 + (t - t0) / speed`` (:func:`tlog_time`). The runtime takes ``wall0`` and
  ``t0`` from this run's header (``created`` and ``t``), so the mapping is exact; a
  frame's stamp is the moment it was sent or received, so it lies after its tick's ``t``
  by the tick's ``lateness`` and the time the tick took (well within one tick).
  A recording that failed is an ``event`` of that drone, level "error", beginning "tlog ".

Time: ``t`` is station time, 0 when the runtime's clock started; the header's
``created`` is the wall time at its ``t`` (:attr:`FlightLog.created_wall`).
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Mapping

from groundstation.types import AttitudeCommand, CameraGoal, NavSetpoint, Pose

VERSION = 1


class FlightLogError(ValueError):
    """A flight log that cannot be read: says which file and line."""


def _finite(x: float | None) -> float | None:
    """JSON has no NaN: a non-finite number is written as null."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def encode_pose(pose: Pose | None) -> dict | None:
    """``{"t", "p": [x, y, z], "q": [w, x, y, z]}`` (s, m, ENU) or None."""
    if pose is None:
        return None
    return {"t": _finite(pose.t), "p": [_finite(v) for v in pose.position],
            "q": [_finite(v) for v in pose.orientation]}


def decode_pose(d: Mapping | None) -> Pose | None:
    """The inverse of :func:`encode_pose` (a null coordinate reads as NaN)."""
    if d is None:
        return None
    nan = float("nan")
    p = tuple(nan if v is None else float(v) for v in d["p"])
    q = tuple(nan if v is None else float(v) for v in d["q"])
    return Pose(float(d["t"]), p, q)  # type: ignore[arg-type]


def encode_command(cmd: AttitudeCommand | None) -> dict | None:
    """The command's fields (rad, rad/s, m/s, 0..1), or None."""
    if cmd is None:
        return None
    return {"t": _finite(cmd.t), "roll": _finite(cmd.roll), "pitch": _finite(cmd.pitch),
            "yaw_rate": _finite(cmd.yaw_rate), "climb_rate": _finite(cmd.climb_rate),
            "thrust": _finite(cmd.thrust), "yaw": _finite(cmd.yaw)}


def decode_command(d: Mapping | None) -> AttitudeCommand | None:
    """The inverse of :func:`encode_command`."""
    if d is None:
        return None
    return AttitudeCommand(float(d["t"]), float(d["roll"]), float(d["pitch"]), float(d["yaw_rate"]),
                           float(d["climb_rate"]), d.get("thrust"), d.get("yaw"))


def encode_setpoint(sp: NavSetpoint | None) -> dict | None:
    """``{"t", "p", "v", "course"}`` (s, m, m/s, rad) or None."""
    if sp is None:
        return None
    return {"t": _finite(sp.t), "p": [_finite(v) for v in sp.position],
            "v": [_finite(v) for v in sp.velocity], "course": _finite(sp.course)}


def decode_setpoint(d: Mapping | None) -> NavSetpoint | None:
    """The inverse of :func:`encode_setpoint`."""
    if d is None:
        return None
    return NavSetpoint(float(d["t"]), tuple(d["p"]), tuple(d["v"]), float(d["course"]))  # type: ignore[arg-type]


def encode_goal(goal: CameraGoal | None) -> dict | None:
    """``{"t", "p", "yaw", "camera_pitch"}`` (s, m, rad) or None (the framing is not kept)."""
    if goal is None:
        return None
    return {"t": _finite(goal.t), "p": [_finite(v) for v in goal.position], "yaw": _finite(goal.yaw),
            "camera_pitch": _finite(goal.camera_pitch)}


class FlightLog:
    """An open flight log. ``append`` writes one record as one line and flushes it.

    Opening an existing file appends to it (a new ``header`` marks the new run). ``fsync``
    (default off) also forces each record to the disk, for a crash of the machine itself.
    """

    def __init__(self, path: str | os.PathLike, meta: Mapping[str, Any] | None = None, *,
                 t: float = 0.0, fsync: bool = False) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "a", encoding="utf-8")
        self._fsync = fsync
        self.records = 0
        #: the header's ``created`` (s since the Unix epoch) and ``t`` (s, station): the
        #: anchor of the wall-time mapping of this run (the .tlog stamps use it)
        self.created_wall = time.time()
        self.t0 = float(t)
        created = _dt.datetime.fromtimestamp(self.created_wall, _dt.timezone.utc).isoformat()
        self.append({"kind": "header", "t": t, "version": VERSION, "created": created, "meta": dict(meta or {})})

    def append(self, record: Mapping[str, Any]) -> None:
        """Write ``record`` (needs ``kind`` and ``t``) as one whole line."""
        if "kind" not in record or "t" not in record:
            raise ValueError("a flight-log record needs 'kind' and 't'")
        line = json.dumps(record, separators=(",", ":"), allow_nan=False, default=_default)
        self._f.write(line + "\n")
        self._f.flush()
        if self._fsync:
            os.fsync(self._f.fileno())
        self.records += 1

    def event(self, t: float, drone: str | None, level: str, message: str) -> None:
        """Append an ``event`` record."""
        self.append({"kind": "event", "t": t, "drone": drone, "level": level, "message": message})

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()

    def __enter__(self) -> "FlightLog":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def tlog_path(log_path: str | os.PathLike, drone: str) -> Path:
    """The .tlog of ``drone``'s link beside the flight log: ``flightlogs/sim-X.gslog`` ->
    ``flightlogs/sim-X.D1.tlog`` (characters other than letters, digits, ``-`` and ``_``
    in the drone's name become ``_``)."""
    p = Path(log_path)
    return p.with_name(f"{p.stem}.{re.sub(r'[^A-Za-z0-9_-]', '_', drone) or '_'}.tlog")


def tlog_time(record: Mapping[str, Any], t: float) -> float:
    """The .tlog time (s since the Unix epoch) of station time ``t`` (s), by a ``tlog``
    record's mapping: ``wall0 + (t - t0) / speed``."""
    return float(record["wall0"]) + (float(t) - float(record["t0"])) / float(record.get("speed", 1.0))


def _default(o: object) -> object:
    if isinstance(o, (set, frozenset, tuple)):
        return list(o)
    if hasattr(o, "item"):  # numpy scalars
        return o.item()  # type: ignore[no-any-return]
    if hasattr(o, "tolist"):
        return o.tolist()  # type: ignore[no-any-return]
    raise TypeError(f"cannot log a {type(o).__name__}")


@dataclass(frozen=True)
class LogContents:
    """What :func:`read_log` found: the records, and whether the last line was cut."""

    records: list[dict]
    truncated: bool


def iter_records(path: str | os.PathLike) -> Iterator[dict]:
    """The whole records of ``path`` in order; a cut last line is skipped, a corrupt line
    elsewhere raises :class:`FlightLogError` naming file and line."""
    yield from read_log(path).records


def read_log(path: str | os.PathLike) -> LogContents:
    """Read a flight log (see the module docstring); a missing file is an error."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise FlightLogError(f"{p}: cannot read the flight log ({e.strerror or e})") from None
    lines = data.split(b"\n")
    ends_whole = data.endswith(b"\n") or not data
    if ends_whole:
        lines = lines[:-1]
    records: list[dict] = []
    truncated = False
    for number, raw in enumerate(lines, start=1):
        last = number == len(lines)
        if not raw.strip():
            continue
        try:
            rec = json.loads(raw)
            if not isinstance(rec, dict) or "kind" not in rec:
                raise ValueError("not a record")
        except ValueError:
            if last and not ends_whole:
                truncated = True  # the crash cut this one
                break
            raise FlightLogError(f"{p}:{number}: not a flight-log record: {raw[:60]!r}") from None
        if last and not ends_whole:
            # parsed, but without its newline: whole JSON, still the last write of a crash
            pass
        records.append(rec)
    return LogContents(records, truncated)
