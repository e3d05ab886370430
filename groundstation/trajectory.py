"""Predefined camera trajectories (issue 18, first part): keyframes in framing space, so a
trajectory re-solves on wherever the actors are, or in world space; read from TOML or
JSON (docs/trajectory.md), and sampled between keyframes with the planner's easing.

Pure: text in, a :class:`Trajectory` out, or a one-line :class:`TrajectoryError` naming
the file and the key (``orbit.toml: key[2].t: ...``; a JSON syntax error its line).
A framing keyframe is a :class:`groundstation.planner.FramingPoint`: one subject, the
sphere (``profile_deg`` round it from its front, ``vertical_deg`` seen from it, the size
by name or ``framed_height`` m); two subjects, the torus (``theta_deg``, ``phi_deg``) with
the pair screen-left first. :func:`point_at` blends consecutive keyframes with
:func:`groundstation.planner.blend` (angles the short way, the size in log) at the eased
progress of their segment; :func:`pose_at` does the same for world keyframes (position,
yaw the short way, pitch). Times in s, angles in degrees in the file (radians inside),
screen positions normalized to [-1, 1].
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Collection, Mapping

from groundstation.config import FramingConfig
from groundstation.framing import vec
from groundstation.planner import EASES, FramingPoint, blend, ease
from groundstation.types import ShotSize, Vec3

SPACES = ("framing", "world")
_FRAMING_KEYS = {"t", "subjects", "screen", "profile_deg", "vertical_deg", "size", "framed_height", "theta_deg",
                 "phi_deg"}
_WORLD_KEYS = {"t", "position", "yaw_deg", "pitch_deg"}


class TrajectoryError(ValueError):
    """A trajectory file that cannot be flown; the message is one line naming where."""


@dataclass(frozen=True)
class WorldKey:
    """A world-space keyframe's camera: ``position`` (m, ENU), ``yaw`` and ``pitch`` (rad)."""

    position: Vec3
    yaw: float
    pitch: float


@dataclass(frozen=True)
class Keyframe:
    """At ``t`` (s from the trajectory's start) the camera is at ``point`` (framing space)
    or ``world`` (world space); ``where`` names it in its file (``key[2]``)."""

    t: float
    point: FramingPoint | None = None
    world: WorldKey | None = None
    where: str = ""


@dataclass(frozen=True)
class Trajectory:
    """A named list of keyframes of one ``space``, times increasing from 0, blended with
    the ``easing`` of planner.py (``linear``, ``sine``, ``smoothstep``) per segment."""

    name: str
    space: str
    keyframes: tuple[Keyframe, ...]
    easing: str = "sine"
    source: str = ""

    @property
    def duration(self) -> float:
        """The last keyframe's time (s)."""
        return self.keyframes[-1].t

    @property
    def subjects(self) -> tuple[str, ...]:
        """Every subject a framing keyframe names, in order of appearance."""
        out: list[str] = []
        for k in self.keyframes:
            for s in (k.point.subjects if k.point is not None else ()):
                if s not in out:
                    out.append(s)
        return tuple(out)


def load_trajectory(path: str | Path, framing: FramingConfig, actors: Collection[str] | None = None) -> Trajectory:
    """Read a ``.toml`` or ``.json`` trajectory (see :func:`parse_trajectory`)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as e:
        raise TrajectoryError(f"{p}: cannot read the trajectory ({e.strerror or e})") from None
    return parse_trajectory(text, str(p), framing, actors, "json" if p.suffix.lower() == ".json" else "toml")


def parse_trajectory(text: str, source: str, framing: FramingConfig, actors: Collection[str] | None = None,
                     fmt: str = "toml") -> Trajectory:
    """A trajectory from its text (``fmt`` "toml" or "json"); ``actors``, when given, the
    subjects a framing keyframe may name. Raises :class:`TrajectoryError`."""
    if fmt == "json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise TrajectoryError(f"{source}:{e.lineno}: not JSON ({e.msg}, column {e.colno})") from None
    else:
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise TrajectoryError(f"{source}: not TOML ({e})") from None
    if not isinstance(data, dict):
        raise TrajectoryError(f"{source}: a trajectory is a table (name, space, key = [...])")
    unknown = set(data) - {"name", "space", "easing", "key"}
    if unknown:
        raise TrajectoryError(f"{source}: unknown key {sorted(unknown)[0]!r} (known: easing, key, name, space)")
    name = data.get("name", Path(source).stem)
    if not isinstance(name, str) or not name.strip():
        raise TrajectoryError(f"{source}: name: must be a text, got {name!r}")
    space = data.get("space", "framing")
    if space not in SPACES:
        raise TrajectoryError(f"{source}: space: {space!r} is not one of {', '.join(SPACES)}")
    easing = data.get("easing", "sine")
    if easing not in EASES:
        raise TrajectoryError(f"{source}: easing: {easing!r} is not one of {', '.join(EASES)}")
    keys = data.get("key")
    if not isinstance(keys, list) or len(keys) < 2:
        raise TrajectoryError(f"{source}: key: give at least two keyframes ([[key]] tables in TOML, "
                              "a \"key\" list in JSON)")
    frames: list[Keyframe] = []
    for i, raw in enumerate(keys, start=1):
        where = f"{source}: key[{i}]"
        if not isinstance(raw, dict):
            raise TrajectoryError(f"{where}: must be a table")
        k = _world_key(raw, where) if space == "world" else _framing_key(raw, where, framing, actors)
        if frames and not k.t > frames[-1].t:
            raise TrajectoryError(f"{where}.t: times must increase ({k.t:g} s after {frames[-1].t:g} s)")
        if not frames and k.t != 0.0:
            raise TrajectoryError(f"{where}.t: the first keyframe is at 0 s, got {k.t:g}")
        if frames and k.point is not None and frames[-1].point is not None and \
                len(k.point.subjects) != len(frames[-1].point.subjects):
            raise TrajectoryError(f"{where}.subjects: {len(k.point.subjects)} subject(s) after "
                                  f"{len(frames[-1].point.subjects)}: a trajectory keeps its manifold "
                                  "(one subject or two); split it in two")
        frames.append(Keyframe(k.t, k.point, k.world, where.split(": ", 1)[1]))
    return Trajectory(name.strip(), space, tuple(frames), easing, source)


def _number(raw: Mapping, key: str, where: str, default: float | None = None) -> float:
    if key not in raw:
        if default is None:
            raise TrajectoryError(f"{where}: missing key {key!r}")
        return default
    v = raw[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise TrajectoryError(f"{where}.{key}: must be a number, got {v!r}")
    return float(v)


def _pair(v: Any, where: str) -> tuple[float, float]:
    if not isinstance(v, list) or len(v) != 2 or any(
            isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) for x in v):
        raise TrajectoryError(f"{where}: must be two numbers [x, y], got {v!r}")
    x, y = float(v[0]), float(v[1])
    if abs(x) > 1.0 or abs(y) > 1.0:
        raise TrajectoryError(f"{where}: [{x:g}, {y:g}] is off the screen (each within -1..1)")
    return x, y


def _framing_key(raw: Mapping, where: str, framing: FramingConfig, actors: Collection[str] | None) -> Keyframe:
    unknown = set(raw) - _FRAMING_KEYS
    if unknown:
        raise TrajectoryError(f"{where}: unknown key {sorted(unknown)[0]!r} (known: {', '.join(sorted(_FRAMING_KEYS))})")
    t = _number(raw, "t", where)
    subjects = raw.get("subjects")
    if not isinstance(subjects, list) or not 1 <= len(subjects) <= 2 or not all(isinstance(s, str) for s in subjects):
        raise TrajectoryError(f"{where}.subjects: one or two actor names, got {subjects!r}")
    if len(set(subjects)) != len(subjects):
        raise TrajectoryError(f"{where}.subjects: {subjects[0]!r} twice")
    for s in subjects:
        if actors is not None and s not in actors:
            raise TrajectoryError(f"{where}.subjects: unknown subject {s!r} (actors: {', '.join(sorted(actors))})")
    screen_raw = raw.get("screen")
    if not isinstance(screen_raw, dict):
        raise TrajectoryError(f"{where}: missing key 'screen' (a table subject = [x, y])")
    missing = [s for s in subjects if s not in screen_raw]
    if missing:
        raise TrajectoryError(f"{where}.screen: no position of {missing[0]!r}")
    extra = [s for s in screen_raw if s not in subjects]
    if extra:
        raise TrajectoryError(f"{where}.screen.{extra[0]}: not one of the keyframe's subjects")
    screen = tuple(_pair(screen_raw[s], f"{where}.screen.{s}") for s in subjects)
    if len(subjects) == 1:
        for k in ("theta_deg", "phi_deg"):
            if k in raw:
                raise TrajectoryError(f"{where}.{k}: a torus angle on a one-subject keyframe (use profile_deg, "
                                      "vertical_deg)")
        height = _height(raw, where, framing)
        profile = math.radians(_number(raw, "profile_deg", where, 0.0))
        vertical = math.radians(_number(raw, "vertical_deg", where, 0.0))
        if not -90.0 < math.degrees(vertical) < 90.0:
            raise TrajectoryError(f"{where}.vertical_deg: must be within -90..90, got {math.degrees(vertical):g}")
        return Keyframe(t, FramingPoint(tuple(subjects), screen, vec.wrap(profile), vertical, height))
    for k in ("profile_deg", "vertical_deg"):
        if k in raw:
            raise TrajectoryError(f"{where}.{k}: a two-subject keyframe is on the torus (use theta_deg, phi_deg)")
    if screen[0][0] >= screen[1][0]:
        raise TrajectoryError(f"{where}.subjects: the pair is given screen-left first ({subjects[0]} at "
                              f"x {screen[0][0]:g}, {subjects[1]} at x {screen[1][0]:g})")
    theta = math.radians(_number(raw, "theta_deg", where))
    phi = math.radians(_number(raw, "phi_deg", where, 0.0))
    if not 0.0 < theta < 2.0 * math.pi:
        raise TrajectoryError(f"{where}.theta_deg: must be within 0..360 (exclusive), got {math.degrees(theta):g}")
    height = _height(raw, where, framing) if ("size" in raw or "framed_height" in raw) else 1.0
    return Keyframe(t, FramingPoint(tuple(subjects), screen, theta, vec.wrap(phi), height,
                                    (subjects[0], subjects[1])))


def _height(raw: Mapping, where: str, framing: FramingConfig) -> float:
    if "size" in raw and "framed_height" in raw:
        raise TrajectoryError(f"{where}: give size or framed_height, not both")
    if "framed_height" in raw:
        h = _number(raw, "framed_height", where)
        if h <= 0:
            raise TrajectoryError(f"{where}.framed_height: must be positive, got {h:g}")
        return h
    size = raw.get("size", "MS")
    try:
        return framing.sizes[ShotSize(str(size).upper())].framed_height
    except (ValueError, KeyError):
        raise TrajectoryError(f"{where}.size: {size!r} is not a shot size "
                              f"({', '.join(s.value for s in ShotSize)})") from None


def _world_key(raw: Mapping, where: str) -> Keyframe:
    unknown = set(raw) - _WORLD_KEYS
    if unknown:
        raise TrajectoryError(f"{where}: unknown key {sorted(unknown)[0]!r} (known: {', '.join(sorted(_WORLD_KEYS))})")
    t = _number(raw, "t", where)
    p = raw.get("position")
    if not isinstance(p, list) or len(p) != 3 or any(
            isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) for x in p):
        raise TrajectoryError(f"{where}.position: must be three numbers [x, y, z] (m), got {p!r}")
    yaw = math.radians(_number(raw, "yaw_deg", where))
    pitch = math.radians(_number(raw, "pitch_deg", where, 0.0))
    return Keyframe(t, world=WorldKey((float(p[0]), float(p[1]), float(p[2])), vec.wrap(yaw), pitch))


def _segment(traj: Trajectory, t: float) -> tuple[Keyframe, Keyframe, float]:
    """The keyframes around ``t`` (clamped to the trajectory) and the eased weight between."""
    ks = traj.keyframes
    if t <= 0.0:
        return ks[0], ks[0], 1.0
    if t >= ks[-1].t:
        return ks[-1], ks[-1], 1.0
    for a, b in zip(ks, ks[1:]):
        if a.t <= t < b.t:
            return a, b, ease(traj.easing, (t - a.t) / (b.t - a.t))
    raise AssertionError("unreachable")  # pragma: no cover - times increase


def point_at(traj: Trajectory, t: float) -> FramingPoint:
    """The framing point at ``t`` s from the start (clamped to 0..duration)."""
    if traj.space != "framing":
        raise TrajectoryError(f"{traj.name}: a {traj.space}-space trajectory has no framing points")
    a, b, w = _segment(traj, t)
    assert a.point is not None and b.point is not None
    return b.point if a is b else blend(a.point, b.point, w)


def pose_at(traj: Trajectory, t: float) -> WorldKey:
    """The world-space camera at ``t`` s from the start (clamped): position linear, yaw the
    short way, pitch linear, at the eased weight."""
    if traj.space != "world":
        raise TrajectoryError(f"{traj.name}: a {traj.space}-space trajectory has no world poses")
    a, b, w = _segment(traj, t)
    assert a.world is not None and b.world is not None
    if a is b:
        return b.world
    p = tuple((1.0 - w) * x + w * y for x, y in zip(a.world.position, b.world.position))
    yaw = vec.wrap(a.world.yaw + w * vec.wrap(b.world.yaw - a.world.yaw))
    return WorldKey(p, yaw, (1.0 - w) * a.world.pitch + w * b.world.pitch)  # type: ignore[arg-type]
