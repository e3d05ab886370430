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
from groundstation.framing.camera import Camera, Orientation
from groundstation.framing.placement import Placement
from groundstation.planner import EASES, FramingPoint, blend, ease
from groundstation.types import Pose, ShotSize, ShotSpec, SubjectSpec, Vec3, WorldState

SPACES = ("framing", "world")
#: m: a drone this near the first keyframe (placed now, the safety rules applied) starts
#: on the keyframes at once, without an approach (a take flown again from where it began)
JOIN_WITHIN = 0.25
#: placements of a trajectory checked when it is flown (safety moves, speed), at most
CHECK_SAMPLES = 64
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


# ---------------------------------------------------------------------------
# Flying a trajectory (planner.Transition with ``trajectory`` set)
# ---------------------------------------------------------------------------
#
# The keyframes' clock starts at the command (``traj fly``). A drone not on the first
# keyframe joins the moving path over ``approach_s`` (the distance to the first keyframe
# at the planner's default speed, at least its min_duration): the framing the camera has
# blends into the keyframes' with the planner's ease; none within JOIN_WITHIN of it.
# After the last keyframe it is held, re-solved on the actors as they move. Framing
# keyframes are realised against the actors' live poses every tick (planner.realize) and
# the safety rules apply as to any shot (planner._allowed: an actor's radius, the
# geofence); world keyframes are the camera's pose itself, pushed out of an actor's way.


def base_spec(traj: Trajectory) -> ShotSpec:
    """The shot a framing trajectory is flown as (its first keyframe's subjects, screen
    positions, angles and size; every tick re-places the blended keyframe on it), or, for
    world space, a shot with no subjects."""
    first = traj.keyframes[0]
    text = f"traj fly {traj.name}"
    if first.point is None:
        return ShotSpec(ShotSize.MS, 1.0, (), 0.0, text=text)
    p = first.point
    if p.pair is None:
        subjects = (SubjectSpec(p.subjects[0], p.screen[0], p.profile),)
    else:
        subjects = tuple(SubjectSpec(n, s, None) for n, s in zip(p.subjects, p.screen))
    return ShotSpec(ShotSize.MS, p.framed_height, subjects, p.vertical, elevation_given=True, text=text)


def _world_placement(position: Vec3, orientation: Orientation) -> Placement:
    return Placement(position=position, orientation=orientation, exact_orientation=orientation, screen={},
                     depth={}, residual=0.0, framed_height=math.inf, elevation=0.0, sphere=None, toric=None)


def _at(tr: Any, poses: Mapping[str, Pose], t: float, camera: Camera, cfg: Any, arena: Any,
        hint: Placement | None, extra: Mapping[str, float] | None) -> tuple[Placement, FramingPoint, list[str]]:
    """The flight's placement and framing point at ``t`` (s), before the progress."""
    from groundstation.planner import _allowed, clear_position, realize
    traj: Trajectory = tr.trajectory
    tau = max(0.0, t - tr.t0)
    w = ease(cfg.ease, tau / tr.approach_s) if tau < tr.approach_s else 1.0
    if traj.space == "world":
        key = pose_at(traj, tau)
        p0, o0 = tr.start_position, tr.start_orientation
        p = tuple(a + w * (b - a) for a, b in zip(p0, key.position))
        yaw = vec.wrap(o0.yaw + w * vec.wrap(key.yaw - o0.yaw))
        pitch = o0.pitch + w * (key.pitch - o0.pitch)
        radius = arena.actor_radius + cfg.clearance_margin
        safe = clear_position(p, poses, tr.actors, radius, arena, extra, cfg.fence_margin)  # type: ignore[arg-type]
        warnings = [] if math.dist(safe, p) < 1e-9 else [
            f"the trajectory passes ({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}), inside a safety radius or outside "
            "the geofence: pushed out"]
        point = FramingPoint((), (), 0.0, 0.0, 1.0, weight=w)
        return _world_placement(safe, Orientation(yaw, camera.mount.clamp_pitch(pitch), 0.0)), point, warnings
    point = point_at(traj, tau) if w >= 1.0 else blend(tr.start, point_at(traj, tau), w)
    placement = realize(point, tr.spec, poses, camera, hint)
    # a trajectory follows its keyframes: never the room's search, never beyond the reach
    placement, more = _allowed(placement, point, tr.spec, poses, camera, arena, cfg, tr.actors, hint, extra,
                               room=False, holding=False)
    return placement, point, list(placement.warnings) + more


def flight_tick(tr: Any, poses: Mapping[str, Pose], t: float, camera: Camera, cfg: Any, arena: Any,
                hint: Placement | None, extra: Mapping[str, float] | None
                ) -> tuple[Placement, FramingPoint, float, list[str]]:
    """planner._tick for a trajectory's flight."""
    placement, point, warnings = _at(tr, poses, t, camera, cfg, arena, hint, extra)
    return placement, point, tr.progress(t), warnings


def _moved(traj: Trajectory, span: list) -> str:
    first, a, b = span
    when = f"at {a:.1f} s" if b - a < 0.05 else f"from {a:.1f} to {b:.1f} s (as the actors are now)"
    return f"{traj.name} {when}: the safety rules move the camera; first: {first}"


def plan_flight(traj: Trajectory, world: WorldState, drone: Pose, camera: Camera, t0: float, cfg: Any,
                arena: Any, *, camera_pitch: float | None = None,
                actors: Collection[str] | None = None) -> Any:
    """The planner.Transition that flies ``traj`` from where the drone is at ``t0`` (s).
    Its warnings say where the safety rules move a keyframe and where the trajectory asks
    the camera to move faster than the planner's ``max_goal_speed``. Raises
    :class:`TrajectoryError` when a subject has no pose."""
    from dataclasses import replace
    from groundstation.planner import Transition, camera_orientation, recover
    missing = [s for s in traj.subjects if s not in world.bodies or s in world.stale]
    if missing:
        raise TrajectoryError(f"{traj.name}: no fresh mocap of {', '.join(missing)}")
    spec = base_spec(traj)
    poses = world.bodies
    orientation = camera_orientation(drone, camera, camera_pitch)
    names = tuple(actors) if actors is not None else traj.subjects
    warnings: list[str] = []
    if traj.space == "framing":
        start, _ = recover(spec, poses, drone.position, orientation, camera, cfg.frame_margin)
        if start.manifold != traj.keyframes[0].point.manifold:
            start = traj.keyframes[0].point
            warnings.append(f"{traj.name}: the camera sees the pair the other way round: it goes straight "
                            "to the first keyframe")
    else:
        start = FramingPoint((), (), 0.0, 0.0, 1.0)
    draft = Transition(spec, "framing", t0, t0 + traj.duration, start, drone.position, orientation,
                       drone.position, orientation, 0.0, cfg.ease, names, trajectory=traj)
    first, _, _ = _at(draft, poses, t0, camera, cfg, arena, None, None)  # the first keyframe, placed now
    reach = math.dist(drone.position, first.position)
    approach = 0.0 if reach <= JOIN_WITHIN else max(cfg.min_duration, reach / cfg.default_speed)
    draft = replace(draft, tf=t0 + max(approach, traj.duration), approach_s=approach, end_position=first.position)
    # the trajectory's own moves against the poses now: where it asks too much. At most
    # CHECK_SAMPLES placements (this runs on the station's loop: ~0.3 ms each, so a long
    # trajectory sampled every 0.1 s would stall the control ticks)
    step, last, fastest = max(0.1, traj.duration / CHECK_SAMPLES), None, (0.0, 0.0)
    span: list = []  # [first warning, from, to] of the samples the safety rules moved
    n = int(traj.duration / step) + 1
    for i in range(n + 1):
        tau = min(traj.duration, i * step)
        placement, _, said = _at(draft, poses, t0 + tau, camera, cfg, arena, None, None)
        if last is not None:
            speed = math.dist(last, placement.position) / step
            if speed > fastest[0]:
                fastest = (speed, tau)
        last = placement.position
        if said and span and span[2] >= tau - 1.5 * step:
            span[2] = tau
        elif said:
            if span:
                warnings.append(_moved(traj, span))
            span = [said[0], tau, tau]
    if span:
        warnings.append(_moved(traj, span))
    if fastest[0] > cfg.max_goal_speed:
        warnings.append(f"{traj.name}: the camera moves at up to {fastest[0]:.2f} m/s (at {fastest[1]:.1f} s), above "
                        f"the planner's {cfg.max_goal_speed:.2f} m/s: the drone will lag there")
    return replace(draft, warnings=tuple(warnings), length=0.0)


# ---------------------------------------------------------------------------
# Takes: a flown interval of a flight log as a framing-space trajectory
# ---------------------------------------------------------------------------


def extract(records: list[Mapping[str, Any]], drone: str, t_from: float, t_to: float, camera: Camera,
            step: float = 0.25, name: str = "take") -> Trajectory:
    """The framing-space trajectory the camera of ``drone`` flew between ``t_from`` and
    ``t_to`` (s, the log's time): a keyframe every ``step`` s, each the framing point of
    the camera's goal that tick (where the station's planner put it: flown again, the
    drone follows the same goals and so flies the same path, its own lag included; a tick
    without a goal, where the drone was, a fixed camera's aim taken level at the mount's
    pitch) against where its subjects were and the heading they were framed by
    (planner.recover: the profile from that heading, the vertical angle, the size from
    the distance, the screen positions), linear between keyframes (the take's own speed,
    not an ease stopping at each). The subjects are the shot's (the ticks'
    ``target_screen``). Raises :class:`TrajectoryError`."""
    from groundstation.planner import recover
    ticks = [r for r in records if r.get("kind") == "tick" and r.get("drone") == drone
             and t_from - 1e-9 <= float(r.get("t", -1.0)) <= t_to + 1e-9 and r.get("phase") == "flying"
             and r.get("pose") and r.get("camera") and r.get("target_screen")]
    if not ticks:
        raise TrajectoryError(f"no flying tick of {drone} with a shot between {t_from:g} and {t_to:g} s")
    subjects = tuple(ticks[0]["target_screen"])
    if not 1 <= len(subjects) <= 2:
        raise TrajectoryError(f"{drone} at {ticks[0]['t']:.2f} s frames {len(subjects)} subjects: a take has one or two")
    frames: list[Keyframe] = []
    next_t = ticks[0]["t"]
    for r in ticks:
        if r["t"] < next_t - 1e-9 and r is not ticks[-1]:
            continue
        if tuple(r["target_screen"]) != subjects:
            raise TrajectoryError(f"{drone} frames {', '.join(subjects)} at {ticks[0]['t']:.2f} s but "
                                  f"{', '.join(r['target_screen'])} at {r['t']:.2f} s: extract one shot at a time")
        # the heading the camera framed each subject by (the planner follows an actor's turn
        # at a camera operator's rate): the take's profiles are relative to it, as the
        # planner flying it again will apply them
        headings = {**(r.get("headings") or {}), **(r.get("followed") or {})}
        if any(s not in headings for s in subjects):
            raise TrajectoryError(f"the tick at {r['t']:.2f} s has no heading of {', '.join(subjects)} (a log "
                                  "written before takes could be extracted)")
        poses = {s: Pose.from_heading(r["t"], tuple(r["actors"][s]), headings[s]) for s in subjects}
        goal = r.get("goal")
        if goal:  # where the planner put the camera: flown again, the drone follows the same goals
            position, orientation = tuple(goal["p"]), Orientation(goal["yaw"], goal["camera_pitch"], 0.0)
        else:
            pitch = camera.mount.pitch if camera.mount.is_fixed else r["camera"]["pitch"]
            position, orientation = tuple(r["pose"]["p"]), Orientation(r["camera"]["yaw"], pitch, 0.0)
        spec = ShotSpec(ShotSize.MS, 1.0, tuple(SubjectSpec(s, tuple(r["target_screen"][s]), None) for s in subjects),
                        0.0)
        point, _ = recover(spec, poses, position, orientation, camera)
        if point.manifold == "orbit":
            raise TrajectoryError(f"at {r['t']:.2f} s the camera sees {' and '.join(subjects)} the other way round "
                                  "than the shot: no torus keyframe there")
        if point.pair is not None and point.subjects[0] != point.pair[0]:  # the file's pairs: screen-left first
            point = FramingPoint(point.pair, (point.screen_of(point.pair[0]), point.screen_of(point.pair[1])),
                                 point.profile, point.vertical, point.framed_height, point.pair)
        t = r["t"] - ticks[0]["t"]
        if frames and t <= frames[-1].t + 1e-9:
            continue
        frames.append(Keyframe(t, point, where=f"key[{len(frames) + 1}]"))
        next_t = r["t"] + step
    if len(frames) < 2:
        raise TrajectoryError(f"{t_from:g}..{t_to:g} s gives fewer than two keyframes: a longer interval")
    return Trajectory(name, "framing", tuple(frames), "linear", "")


def _clip(x: float) -> float:
    return max(-1.0, min(1.0, x))


def to_toml(traj: Trajectory, comment: str = "") -> str:
    """A framing-space trajectory as the file format of docs/trajectory.md."""
    lines = [f"# {c}" for c in comment.splitlines()] + [
        f"name = {json.dumps(traj.name)}", 'space = "framing"', f"easing = {json.dumps(traj.easing)}", ""]
    for k in traj.keyframes:
        p = k.point
        assert p is not None
        screen = ", ".join(f"{n} = [{_clip(x):.5f}, {_clip(y):.5f}]" for n, (x, y) in zip(p.subjects, p.screen))
        lines += ["[[key]]", f"t = {k.t:.3f}", f"subjects = {json.dumps(list(p.subjects))}", f"screen = {{ {screen} }}"]
        if p.pair is None:
            lines += [f"profile_deg = {math.degrees(p.profile):.4f}", f"vertical_deg = {math.degrees(p.vertical):.4f}"]
        else:
            lines += [f"theta_deg = {math.degrees(p.profile) % 360.0:.4f}", f"phi_deg = {math.degrees(p.vertical):.4f}"]
        lines += [f"framed_height = {p.framed_height:.5f}", ""]
    return "\n".join(lines)


def add_arguments(parser: Any) -> None:
    sub = parser.add_subparsers(dest="traj_command", required=True)
    p = sub.add_parser("extract", help="a flown interval of a flight log as a framing-space trajectory (a take)",
                       description="Turn what a drone's camera flew between two times into a trajectory file "
                                   "of framing-space keyframes, to fly again relative to the actors.")
    p.add_argument("log", metavar="LOG", help="a flight log (.gslog)")
    p.add_argument("file", metavar="FILE", help="the trajectory to write (.toml)")
    p.add_argument("--drone", default="D1", help="whose camera (default D1)")
    p.add_argument("--from", dest="t_from", type=float, required=True, metavar="T", help="from this time (s, the log's)")
    p.add_argument("--to", dest="t_to", type=float, required=True, metavar="T", help="to this time (s)")
    p.add_argument("--step", type=float, default=0.25, metavar="S", help="a keyframe every S s (default 0.25)")
    p.add_argument("--camera", default=None, help="the drone's camera in camera.toml (default: the station's)")
    p.add_argument("--config", default=None, metavar="DIR", help="a config folder over the defaults")
    p.add_argument("--run", type=int, default=None, metavar="N", help="which run of the log (default the last)")


def run(args: Any) -> int:
    """``groundstation traj extract``: a one-line error (exit 2) for a bad log or interval."""
    import sys

    from groundstation.config import ConfigError, load_config
    from groundstation.cutlist import runs
    from groundstation.flightlog import FlightLogError, read_log
    try:
        if not (math.isfinite(args.t_from) and math.isfinite(args.t_to) and args.t_to > args.t_from):
            raise TrajectoryError(f"--from {args.t_from:g} --to {args.t_to:g}: the interval must run forward")
        if not args.step > 0:
            raise TrajectoryError(f"--step {args.step:g}: must be positive")
        config = load_config(args.config)
        camera_name = args.camera
        if camera_name is None:
            from groundstation.runtime import load_station_config
            station = load_station_config(args.config)
            camera_name = next((d.camera for d in station.drones if d.name == args.drone), "") or None
        camera = config.camera(camera_name)
        every = runs(read_log(args.log).records)
        n = len(every) if args.run is None else args.run
        if not 1 <= n <= len(every):
            raise TrajectoryError(f"--run {n}: the log has {len(every)} run(s)")
        name = Path(args.file).stem
        traj = extract(every[n - 1], args.drone, args.t_from, args.t_to, camera, args.step, name)
        Path(args.file).write_text(to_toml(traj, f"{args.drone}'s take from {args.log}, {args.t_from:g}..{args.t_to:g} s"),
                                   encoding="utf-8")
    except (TrajectoryError, FlightLogError, ConfigError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{name}: {len(traj.keyframes)} keyframes over {traj.duration:.2f} s on {', '.join(traj.subjects)} -> {args.file}")
    return 0
