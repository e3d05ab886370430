"""The runtime's outward interface: a telemetry snapshot per drone per tick, and commands in.

One interface for every client (the prompt's status line, the flight log, zenoh
``gs/<drone>/telemetry`` and ``gs/<drone>/command``, the web UI), so no client carries a
second copy of the logic: a client reads :class:`Telemetry` and :class:`Scene` values and
sends command lines (PSL sentences or control-panel commands) that come back as a
:class:`Reply`. Pure values with JSON codecs; the transport lives in the runtime and
``mocap/zenoh.py``.

Units: s, m, m/s, rad (``*_deg`` fields are degrees, for display), screen units in [-1, 1].
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Mapping, Protocol, Sequence

from groundstation.types import Vec3

TELEMETRY_KEY = "gs/{drone}/telemetry"
COMMAND_KEY = "gs/{drone}/command"
REPLY_KEY = "gs/{drone}/reply"


def telemetry_key(drone: str) -> str:
    """The zenoh key a drone's telemetry is published on."""
    return TELEMETRY_KEY.format(drone=drone)


def command_key(drone: str) -> str:
    """The zenoh key a drone's commands are accepted on (payload: one UTF-8 line)."""
    return COMMAND_KEY.format(drone=drone)


def reply_key(drone: str) -> str:
    """The zenoh key the replies to that drone's commands are published on."""
    return REPLY_KEY.format(drone=drone)


def _clean(v: Any) -> Any:
    """JSON-safe: non-finite floats become None, tuples lists."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    return v


@dataclass(frozen=True)
class Telemetry:
    """One drone at one tick ``t`` (s, the runtime's clock; simulated time in ``sim``).

    ``distance_to_setpoint`` (m) from the drone to its navigation setpoint;
    ``framing_error`` (screen units, RMS over the shot's subjects) from where the actors
    are on the drone's real image to where the shot wants them; ``in_frame`` every
    subject inside the image; ``shot_progress`` 0..1 through the current transition
    (1 = holding the shot); ``safety`` the supervisor's state ("ok", "hold", "landing",
    "link-lost", ...); ``jitter_ms`` the last tick's lateness. ``aim_error_deg`` (deg) the
    angle between where the camera looks, as mounted, and the look-at that would put the
    subjects on their targets from the drone's real position; ``plan_framing_error``
    (screen units) the framing the planner's goal itself reaches (a goal the arena's walls
    clamped cannot reach the composition: the part of the error no controller can remove).
    """

    t: float
    drone: str
    mode: str = ""
    armed: bool = False
    link_ok: bool = False
    mocap_ok: bool = False
    battery: float | None = None
    position: Vec3 | None = None
    velocity: Vec3 | None = None
    yaw: float | None = None
    pitch: float | None = None
    roll: float | None = None
    setpoint: Vec3 | None = None
    goal: Vec3 | None = None
    distance_to_setpoint: float | None = None
    framing_error: float | None = None
    in_frame: bool | None = None
    aim_error_deg: float | None = None
    plan_framing_error: float | None = None
    screen: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    target_screen: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    shot: str = ""
    shot_progress: float | None = None
    safety: str = "ok"
    deadline_misses: int = 0
    jitter_ms: float = 0.0
    camera: str = ""
    recording: bool = False
    warnings: Sequence[str] = ()
    #: MAVLink dropped on the drone's link, by reason (impostor source, foreign sysid, bad
    #: CRC, garbage, ...): nonzero means someone else is talking on the vehicle's port
    mavlink_dropped: Mapping[str, int] = field(default_factory=dict)
    #: NatNet datagrams the mocap edge rejected, by reason (foreign source, unparsable,
    #: stale, off arena, ...; mocap/natnet_guard.py): nonzero means stray or hostile traffic
    natnet_rejected: Mapping[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict:
        return _clean(asdict(self))

    def to_json(self) -> bytes:
        return json.dumps(self.to_dict(), separators=(",", ":")).encode()

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> "Telemetry":
        known = {f.name for f in fields(Telemetry)}
        kw = {k: v for k, v in d.items() if k in known}
        for k in ("position", "velocity", "setpoint", "goal"):
            if kw.get(k) is not None:
                kw[k] = tuple(kw[k])
        for k in ("screen", "target_screen"):
            if kw.get(k) is not None:
                kw[k] = {n: tuple(xy) for n, xy in kw[k].items()}
        if "warnings" in kw:
            kw["warnings"] = tuple(kw["warnings"])
        return Telemetry(**kw)

    @staticmethod
    def from_json(payload: bytes | str) -> "Telemetry":
        return Telemetry.from_dict(json.loads(payload))


@dataclass(frozen=True)
class Reply:
    """The answer to one command line: ``ok``, a one-line ``message``, the ``drone`` it went
    to, and the director's ``warnings`` when the line was a PSL sentence."""

    ok: bool
    message: str
    drone: str = ""
    line: str = ""
    warnings: Sequence[str] = ()

    def to_json(self) -> bytes:
        return json.dumps(_clean(asdict(self)), separators=(",", ":")).encode()

    @staticmethod
    def from_json(payload: bytes | str) -> "Reply":
        d = json.loads(payload)
        d["warnings"] = tuple(d.get("warnings", ()))
        return Reply(**d)


@dataclass(frozen=True)
class CameraView:
    """What a drone's camera sees with: position (m), orientation (yaw, pitch, roll rad, as
    :class:`groundstation.framing.camera.Orientation`: the camera as mounted, so ``roll``
    is the image's real roll, which the UI's frustum and preview draw), lens and mount."""

    drone: str
    position: Vec3
    yaw: float
    pitch: float
    roll: float
    hfov: float  # rad
    aspect: float  # width / height
    mount: str  # "fixed" | "gimbal"


@dataclass(frozen=True)
class Scene:
    """The slow-changing and per-tick geometry a viewer draws: ``arena`` (x, y, z size, m,
    centred on the origin at floor level), ``obstacles`` (list of {"center", "size"}), the
    ``actors`` (name -> eye point, m) with their ``actor_radius`` (m), the ``cameras`` of
    every drone, and each drone's planned ``path`` (points, m) of the current transition."""

    t: float
    arena: Vec3
    obstacles: Sequence[Mapping[str, Any]] = ()
    actors: Mapping[str, Vec3] = field(default_factory=dict)
    actor_headings: Mapping[str, float] = field(default_factory=dict)
    actor_radius: float = 1.0
    cameras: Sequence[CameraView] = ()
    paths: Mapping[str, Sequence[Vec3]] = field(default_factory=dict)
    #: the programme (groundstation/editor.py): {"on_air": drone or None, "since": s,
    #: "auto": bool, "cuts": [{"t", "drone", "sentence", "reason"}, ...] (the last 50)}
    programme: Mapping[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict:
        return _clean(asdict(self))

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> "Scene":
        """The inverse of :meth:`to_dict` (a scene heard over zenoh); KeyError/TypeError/
        ValueError on a malformed one."""
        vec3 = lambda v: (float(v[0]), float(v[1]), float(v[2]))  # noqa: E731
        cams = tuple(CameraView(str(c["drone"]), vec3(c["position"]), float(c["yaw"]), float(c["pitch"]),
                                float(c.get("roll") or 0.0), float(c["hfov"]), float(c["aspect"]), str(c["mount"]))
                     for c in d.get("cameras", ()))
        return Scene(float(d["t"]), vec3(d["arena"]), tuple(d.get("obstacles", ())),
                     {str(k): vec3(v) for k, v in (d.get("actors") or {}).items()},
                     {str(k): float(v) for k, v in (d.get("actor_headings") or {}).items()},
                     float(d.get("actor_radius", 1.0)), cams,
                     {str(k): tuple(vec3(p) for p in v) for k, v in (d.get("paths") or {}).items()},
                     dict(d.get("programme") or {}))


class Station(Protocol):
    """What a client may ask of a running ground station (the runtime implements it)."""

    @property
    def drones(self) -> Sequence[str]: ...

    @property
    def actors(self) -> Sequence[str]: ...

    @property
    def selected(self) -> str: ...

    async def execute(self, line: str, drone: str | None = None) -> Reply:
        """Run one command line (PSL or a control-panel command) for ``drone`` (default:
        the selected one; ``D2: MS on A`` addresses another). Never raises on bad input:
        the reply says what was wrong and the current shot keeps flying."""
        ...

    def telemetry(self, drone: str) -> Telemetry | None:
        """The drone's latest snapshot (None before its first tick)."""
        ...

    def scene(self) -> Scene:
        """The geometry of the present moment."""
        ...
