"""Transitions in framing space (paper, section 4.2).

A transition goes from the framing the drone has now to a :class:`ShotSpec` over
[t0, tf]. Its start is the inverse of the framing core: the visual properties the
drone's camera sees from where it is (``recover`` below). Every tick each property is
blended with the paper's clamped formula

    P(t) = P(t0) zeta((tf - t) / (tf - t0)) + P(tf) zeta((t - t0) / (tf - t0)),

(with an optional ease applied to the weight) and the blend is placed again against the
actors' *current* poses, so moving actors stay framed while the drone moves; after tf
the shot is held and keeps tracking. ``P(tf)`` is re-solved every tick too (a profile is
relative to the actor's heading).

The properties (:class:`FramingPoint`): the screen position of every subject; one
subject (the sphere): profile angle, vertical angle and size (framed height, blended in
log so a zoom feels uniform); two subjects (the torus of the screen-left A and the
screen-right B): theta (where the camera sits along the pair: the two-subject profile)
and phi (the vertical angle); their size follows from theta. Angles go the short way
round unless ``turn`` asks for a direction; theta is not an angle round anything and is
blended linearly.

``mode="linear"`` is the paper's failing baseline (its figure of the linear
interpolation): world position and camera yaw/pitch blended straight from the drone's
pose to the shot's placement at t0.

Safety (``_allowed``): a placement inside an actor's safety radius (plus
``clearance_margin``) or outside the geofence is replaced by the nearest one allowed,
with a warning. One subject: the camera moves out along its ray from the subject (the
same profile and vertical angle) and the shot gets wider; or in along it to stay inside
the geofence. Two subjects: theta is clamped into the interval where both distances are
allowed (TECHNICAL_NOTES 2.7), or moved along the torus into the geofence. When the
manifold has no allowed point, the position is clamped into the geofence and pushed out
of every actor, and the camera re-aimed (the framing is degraded; the warning says so).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Collection, Mapping

from groundstation.config import ArenaConfig, ConfigError, load_raw, number
from groundstation.framing import vec
from groundstation.framing.camera import Camera, Orientation, project
from groundstation.framing.constrained import Composition, Held, Space, aim as _aim_points, solve
from groundstation.framing.placement import Placement, PlacementError, place
from groundstation.framing.sphere import sphere_coords
from groundstation.framing.toric import ToricCoords, screen_alpha, toric_coords, toric_position
from groundstation.framing.vec import Vec
from groundstation.safety import flight_bounds
from groundstation.types import CameraGoal, Movement, Pose, ShotSpec, SubjectSpec, Transition as Cut, WorldState

EASES = ("linear", "sine", "smoothstep")
MODES = ("framing", "linear")
_THETA_MARGIN = 2e-3  # rad: theta is kept this far from the two subjects (placement's margin x 2)


class PlannerError(ValueError):
    """A transition that cannot be planned (bad mode, a subject without a pose)."""


# ---------------------------------------------------------------------------
# Configuration
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class PlannerConfig:
    """``[planner]`` of ``config/planner.toml`` (speeds m/s, times s, lengths m)."""

    default_speed: float = 0.5
    min_duration: float = 1.0
    max_goal_speed: float = 0.8
    ease: str = "sine"
    clearance_margin: float = 0.55
    frame_margin: float = 0.05
    path_samples: int = 16
    #: subjects seen outside the frame but in front of the camera, within ``start_reach``
    #: (screen units), are panned in over ``pan_in_s`` (s, eased) from where they are seen
    #: to the edge of the frame, at a yaw rate an autopilot can fly, instead of one yaw
    #: step the camera cannot follow (0: the step)
    start_reach: float = 3.0
    pan_in_s: float = 1.0
    #: how a camera operator follows a subject's heading for a profile angle (front,
    #: 34left, ...): low-passed over ``profile_tau`` (s) and turning at most
    #: ``profile_rate_deg`` (deg/s), so a walking actor's corner does not swing the camera
    #: round them faster than the drone can fly (:func:`follow_heading`)
    profile_rate_deg: float = 60.0
    profile_tau: float = 0.4
    #: the actors are planned where they will be this far ahead (s) of the tick: the mocap's
    #: age and the control period are added to it by the runtime (latency compensation)
    lead_s: float = 0.0
    #: camera moves (groundstation/moves.py): a pan or tilt without a duration turns at
    #: ``pan_rate_deg`` (deg/s, eased); a track or crane whose end composition gives no
    #: profile / vertical angle goes ``track_step_deg`` / ``crane_step_deg`` (deg) its way
    pan_rate_deg: float = 20.0
    track_step_deg: float = 30.0
    crane_step_deg: float = 15.0
    #: goals stay this far (m) inside the geofence's walls and ceiling, and above
    #: arena.min_height (safety.flight_bounds: the navigator's volume), so rounding never
    #: puts one on the wrong side
    fence_margin: float = 0.05
    #: m: the constrained placement (framing.constrained) holds the best composition within
    #: this of the exact placement as the safety rules move it (its projection into the
    #: goal space): it follows that continuously, tick to tick, where the best composition
    #: of the whole room could jump from one end of a wall to the other
    placement_reach: float = 1.0
    #: m: ... and moves at most this far a tick from the last tick's (50 Hz: 2.5 m/s, above
    #: the navigator's speed, so the goal never holds the drone back and never jumps)
    placement_step: float = 0.05
    #: s: where nothing near the exact placement holds the subjects in the frame, the room's
    #: best is searched (framing.constrained.search: 2-6 ms) at most this often per drone
    search_period: float = 0.5


def _check_tables(raw: Mapping) -> None:
    for key in raw:
        if key not in ("planner", "navigator"):
            raise ConfigError(f"planner.toml: unknown table {key!r} (known: navigator, planner)")


def planner_config_from_table(table: Mapping) -> PlannerConfig:
    """A :class:`PlannerConfig` from the ``[planner]`` table; unknown keys are errors."""
    where = "planner.toml: planner"
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where}: must be a table")
    known = {f.name for f in fields(PlannerConfig)}
    kwargs: dict = {}
    for key, value in table.items():
        if key not in known:
            raise ConfigError(f"{where}: unknown key {key!r} (known: {', '.join(sorted(known))})")
        if key == "ease":
            if value not in EASES:
                raise ConfigError(f"{where}.ease: must be one of {', '.join(EASES)}, got {value!r}")
            kwargs[key] = value
        elif key == "path_samples":
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"{where}.path_samples: must be a positive integer, got {value!r}")
            kwargs[key] = value
        else:
            kwargs[key] = number(value, f"{where}.{key}",
                                 positive=key in ("default_speed", "max_goal_speed", "profile_rate_deg", "pan_rate_deg",
                                                "track_step_deg", "crane_step_deg", "placement_reach",
                                                "placement_step", "search_period"))
            if kwargs[key] < 0:
                raise ConfigError(f"{where}.{key}: must not be negative, got {value!r}")
    cfg = PlannerConfig(**kwargs)
    if not cfg.frame_margin < 1.0:
        raise ConfigError(f"{where}.frame_margin: must be below 1 (screen units), got {cfg.frame_margin}")
    return cfg


@dataclass(frozen=True)
class FollowedHeading:
    """A subject's heading as the camera follows it (rad) at time ``t`` (s)."""

    t: float
    heading: float


def follow_heading(prev: FollowedHeading | None, t: float, heading: float, cfg: PlannerConfig,
                   distance: float | None = None) -> FollowedHeading:
    """The next followed heading: the subject's ``heading`` (rad) low-passed over
    ``cfg.profile_tau`` and rate-limited to ``cfg.profile_rate_deg``, the short way round.
    None (a new subject) starts on the heading itself.

    ``distance`` (m): how far the camera is from the subject. A profile turns the camera
    round the subject with the heading, at distance x rate: the rate is also limited to
    ``cfg.max_goal_speed`` / distance, what the drone can fly (a walker circling at
    0.95 m/s turned a full shot's camera at 3.5 m round the room faster than it could go,
    and the goal whipped from wall to wall)."""
    if prev is None or t <= prev.t:
        return FollowedHeading(t, heading) if prev is None else prev
    dt = t - prev.t
    err = vec.wrap(heading - prev.heading)
    step = err * min(1.0, dt / cfg.profile_tau) if cfg.profile_tau > 0.0 else err
    rate = math.radians(cfg.profile_rate_deg)
    if distance is not None and distance > 1e-6:
        rate = min(rate, cfg.max_goal_speed / distance)
    limit = rate * dt
    step = max(-limit, min(limit, step))
    return FollowedHeading(t, vec.wrap(prev.heading + step))


def as_planned(world: WorldState, headings: Mapping[str, float], lead: float) -> WorldState:
    """The world the planner frames: the named bodies facing their followed ``headings``
    (rad) and every body moved ``lead`` (s) ahead along the tracker's velocity (the loop's
    latency: mocap age, control period), so the camera aims where the actors are when the
    command acts, not where they were seen."""
    bodies = dict(world.bodies)
    heads = dict(world.headings)
    for name, pose in world.bodies.items():
        v = world.velocities.get(name)
        ahead = lead + max(0.0, world.t - pose.t)
        p = pose.position
        if v is not None and ahead > 0.0 and name not in world.stale:
            p = (p[0] + v[0] * ahead, p[1] + v[1] * ahead, p[2] + v[2] * ahead)
        if name in headings:
            bodies[name] = Pose.from_heading(pose.t, p, headings[name])
            heads[name] = headings[name]
        elif p is not pose.position:
            bodies[name] = Pose(pose.t, p, pose.orientation)
    return replace(world, bodies=bodies, headings=heads)


def load_planner_config(user_dir: str | Path | None = None) -> PlannerConfig:
    """The defaults of ``planner.toml`` ``[planner]`` with the user folder's keys on top."""
    raw = load_raw(user_dir).get("planner.toml", {})
    _check_tables(raw)
    return planner_config_from_table(raw.get("planner", {}))


#: the fastest an even path moves per unit of progress, in path lengths, through each ease
#: (its derivative's peak: 1, pi/2, 3/2)
EASE_PEAK = {"linear": 1.0, "sine": 0.5 * math.pi, "smoothstep": 1.5}


def ease(kind: str, s: float) -> float:
    """The blend weight for the clamped progress ``s`` in [0, 1]."""
    s = min(1.0, max(0.0, s))
    if kind == "sine":
        return 0.5 * (1.0 - math.cos(math.pi * s))
    if kind == "smoothstep":
        return s * s * (3.0 - 2.0 * s)
    return s


# ---------------------------------------------------------------------------
# Framing space
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class FramingPoint:
    """A point of framing space: the visual properties a transition blends.

    ``subjects`` in the spec's order (main first) and their ``screen`` positions
    (normalized). Sphere (one subject): ``profile`` (rad) the camera's bearing from the
    subject relative to its heading, ``vertical`` (rad) the elevation seen from the
    subject, ``framed_height`` (m) the size. Torus (``pair`` = (screen-left,
    screen-right)): ``profile`` is theta (rad), ``vertical`` is phi (rad);
    ``framed_height`` is what theta gives (not blended). Orbit (``pair`` and
    ``distance`` set: a start that sees the pair in the other left/right order):
    ``profile`` (rad) the camera's bearing round the main subject from the direction to
    the other one, ``vertical`` (rad) its elevation from the main subject, ``distance``
    (m) how far from it (blended in log). ``weight`` is the blend weight that made it
    (1 = the shot itself).
    """

    subjects: tuple[str, ...]
    screen: tuple[tuple[float, float], ...]
    profile: float
    vertical: float
    framed_height: float
    pair: tuple[str, str] | None = None
    weight: float = 1.0
    distance: float | None = None
    #: a zoom lens's zoom factor the point asks for (a zoom move); None: as it is
    zoom: float | None = None

    @property
    def manifold(self) -> str:
        if self.pair is None:
            return "sphere"
        return "torus" if self.distance is None else "orbit"

    def screen_of(self, name: str) -> tuple[float, float]:
        return self.screen[self.subjects.index(name)]


def turned(a0: float, a1: float, turn: int) -> float:
    """The angle from a0 to a1 (rad): the short way (turn 0), CCW (+1) or CW (-1)."""
    d = vec.wrap(a1 - a0)
    if turn > 0 and d < 0.0:
        d += 2.0 * math.pi
    elif turn < 0 and d > 0.0:
        d -= 2.0 * math.pi
    return d


def blend(p0: FramingPoint, pf: FramingPoint, w: float, turn: int = 0) -> FramingPoint:
    """(1 - w) P0 + w Pf for every property; angles by :func:`turned`, size in log."""
    screen = tuple(((1.0 - w) * a[0] + w * b[0], (1.0 - w) * a[1] + w * b[1])
                   for a, b in zip(p0.screen, pf.screen))
    if pf.pair is None:
        profile = p0.profile + w * turned(p0.profile, pf.profile, turn)
        vertical = (1.0 - w) * p0.vertical + w * pf.vertical
    else:
        profile = (1.0 - w) * p0.profile + w * pf.profile
        vertical = p0.vertical + w * turned(p0.vertical, pf.vertical, 0)
    height = math.exp((1.0 - w) * math.log(p0.framed_height) + w * math.log(pf.framed_height))
    if p0.distance is not None and pf.distance is not None:  # orbit: every coordinate an angle
        profile = p0.profile + w * turned(p0.profile, pf.profile, turn)
        vertical = (1.0 - w) * p0.vertical + w * pf.vertical
        distance = math.exp((1.0 - w) * math.log(p0.distance) + w * math.log(pf.distance))
        return FramingPoint(pf.subjects, screen, vec.wrap(profile), vertical, height, pf.pair, w, distance)
    return FramingPoint(pf.subjects, screen, vec.wrap(profile) if pf.pair is None else profile,
                        vec.wrap(vertical), height, pf.pair, w)


def _pair_alpha(camera: Camera, point: FramingPoint) -> float:
    assert point.pair is not None
    return screen_alpha(camera.ray(point.screen_of(point.pair[0])), camera.ray(point.screen_of(point.pair[1])))


def _clamp_theta(theta: float, alpha: float) -> float:
    return min(max(theta, _THETA_MARGIN), 2.0 * (math.pi - alpha) - _THETA_MARGIN)


def realize(point: FramingPoint, spec: ShotSpec, poses: Mapping[str, Pose], camera: Camera,
            hint: Placement | None = None) -> Placement:
    """The placement of a framing point against the current poses (the framing core).

    The point becomes a ShotSpec of the same subjects that :func:`place` solves: on the
    sphere its profile, vertical angle and size directly; on the torus theta and phi
    become the main subject's vantage (the profile that puts the camera at that theta)
    and the vertical angle (pinned with a gimbal; a fixed mount fits phi to the screen).
    """
    if point.pair is None:
        name = point.subjects[0]
        s = replace(spec, subjects=(SubjectSpec(name, point.screen[0], point.profile),),
                    framed_height=point.framed_height, elevation=point.vertical,
                    elevation_given=True, over_shoulder=None, warnings=())
        return place(s, poses, camera, hint)
    left, right = point.pair
    alpha = _pair_alpha(camera, point)
    theta = _clamp_theta(point.profile, alpha)
    a, b = poses[left].position, poses[right].position
    c = toric_position(a, b, ToricCoords(alpha, theta, point.vertical))
    main, other = point.subjects
    m = poses[main]
    bearing = math.atan2(c[1] - m.position[1], c[0] - m.position[0])
    subjects = (SubjectSpec(main, point.screen_of(main), vec.wrap(bearing - m.heading)),
                SubjectSpec(other, point.screen_of(other), None))
    s = replace(spec, subjects=subjects, elevation=point.vertical,
                elevation_given=not camera.mount.is_fixed, over_shoulder=None, warnings=())
    return place(s, poses, camera, hint)


def end_point(spec: ShotSpec, placement: Placement) -> FramingPoint:
    """The framing point of the shot itself, as placed against the current poses."""
    names = tuple(s.name for s in spec.subjects)
    screen = tuple(s.screen for s in spec.subjects)
    if placement.sphere is not None:
        return FramingPoint(names, screen, placement.sphere.profile, placement.sphere.elevation,
                            spec.framed_height)
    assert placement.toric is not None
    return FramingPoint(names, screen, placement.toric.theta, placement.toric.phi,
                        placement.framed_height, placement.toric_pair)


def camera_orientation(drone: Pose, camera: Camera, camera_pitch: float | None = None) -> Orientation:
    """The camera's orientation on a drone: its heading, the mount's pitch (rad)."""
    pitch = camera.mount.clamp_pitch(camera_pitch if camera_pitch is not None else 0.0)
    return Orientation(drone.heading, pitch, 0.0)


def recover(spec: ShotSpec, poses: Mapping[str, Pose], position: Vec, orientation: Orientation,
            camera: Camera, frame_margin: float = 0.05, reach: float = 0.0) -> tuple[FramingPoint, list[str]]:
    """The framing point a camera at ``position`` with ``orientation`` realises for ``spec``'s
    subjects (the inverse of the framing core, the start of every transition).

    With ``reach`` (screen units, > 1) subjects all in front of the camera and within it
    are taken where they are seen, outside the frame too (the start of the pan-in:
    :class:`Transition` ``pan_from``). Otherwise a subject outside the frame starts from
    the nearest point ``frame_margin`` inside it;
    one behind the camera (or two seen in the wrong left/right order) from the shot's own
    screen position: the camera turns to it at once. Each substitution is a warning.
    """
    warnings: list[str] = []
    names = tuple(s.name for s in spec.subjects)
    edge = 1.0 - frame_margin

    def seen(o: Orientation) -> list[tuple[float, float, float]]:
        return [project(camera, position, o, poses[n].position) for n in names]

    def framed(views: list[tuple[float, float, float]]) -> bool:
        return all(d > 0.0 and abs(x) <= edge and abs(y) <= edge for x, y, d in views)

    views = seen(orientation)
    if reach > edge and all(d > 0.0 and abs(x) <= reach and abs(y) <= reach for x, y, d in views):
        edge = reach  # outside the frame but in front: as seen (the pan-in's start)
    elif not framed(views):
        # The camera turns at once (a pan, no move) to frame the subjects as the shot does.
        turned = _aim(camera, position, names, tuple(s.screen for s in spec.subjects), poses)
        if framed(seen(turned)):
            warnings.append(f"{' and '.join(repr(n) for n in names)} not all in frame at the start: the "
                            f"camera turns at once to yaw {math.degrees(turned.yaw):.1f} deg first")
            views = seen(turned)
    screens = []
    for s, (x, y, depth) in zip(spec.subjects, views):
        if depth <= 0.0 or not (math.isfinite(x) and math.isfinite(y)):
            warnings.append(f"{s.name!r} is behind the camera at the start: the transition starts "
                            "from the shot's screen position (the camera turns to it at once)")
            screens.append(s.screen)
        elif abs(x) > edge or abs(y) > edge:
            warnings.append(f"{s.name!r} is outside the frame at the start ({x:+.2f}, {y:+.2f}): the "
                            "transition starts from the edge of the frame")
            screens.append((min(edge, max(-edge, x)), min(edge, max(-edge, y))))
        else:
            screens.append((x, y))
    if len(names) == 1:
        pose = poses[names[0]]
        coords = sphere_coords(pose.position, pose.heading, position)
        distance = max(coords.distance, 1e-3)
        height = camera.framed_height(distance / vec.norm(camera.ray(screens[0])))
        return FramingPoint(names, tuple(screens), coords.profile, coords.elevation, height), warnings
    s0, s1 = spec.subjects
    left, right = (s0.name, s1.name) if s0.screen[0] < s1.screen[0] else (s1.name, s0.name)
    by_name = dict(zip(names, screens))
    if not by_name[left][0] < by_name[right][0]:
        warnings.append(f"{left!r} and {right!r} are seen in the other left/right order at the start: "
                        f"the camera orbits {names[0]!r} round the end of the pair to the shot's side")
        return orbit_point(names, tuple(screens), (left, right), position, poses,
                           camera.framed_height(max(1e-3, views[0][2]))), warnings
    coords = toric_coords(poses[left].position, poses[right].position, position)
    alpha = screen_alpha(camera.ray(by_name[left]), camera.ray(by_name[right]))
    theta = _clamp_theta(coords.theta, alpha)
    depth = max(1e-3, views[0][2])
    return FramingPoint(names, tuple(by_name[n] for n in names), theta, coords.phi,
                        camera.framed_height(depth), (left, right)), warnings


# ---------------------------------------------------------------------------
# Orbit: from the other side of the pair
# ---------------------------------------------------------------------------
#
# A camera that sees the pair in the other left/right order is on the other side of the
# line between them: every point of the shot's torus is on this side. Blending theta and
# phi from there goes over the top of the pair (a fixed mount cannot look down at them)
# and the start is not where the drone is. Instead the camera orbits the main subject:
# its bearing from the direction to the other subject, elevation and distance blend from
# where the drone is (exact) to the shot's allowed placement, round the main subject's
# end of the pair (the bearing passes pi: away from the other subject, never between
# them), where both stay in view, one behind the other as the screen positions cross. A
# wall in the way moves the camera in, or up where that would come too near.


def _orbit_frame(main: Vec, other: Vec) -> float:
    """The bearing (rad) of the pair's axis, from the main subject to the other."""
    return math.atan2(other[1] - main[1], other[0] - main[0])


def orbit_point(names: tuple[str, ...], screens: tuple[tuple[float, float], ...], pair: tuple[str, str],
                position: Vec, poses: Mapping[str, Pose], framed_height: float, weight: float = 1.0) -> FramingPoint:
    """The orbit coordinates of a camera at ``position`` round ``names[0]`` (module notes)."""
    m, o = poses[names[0]].position, poses[names[1]].position
    d = vec.sub(position, m)
    horizontal = math.hypot(d[0], d[1])
    bearing = math.atan2(d[1], d[0]) if horizontal > 1e-9 else _orbit_frame(m, o) + math.pi
    return FramingPoint(names, screens, vec.wrap(bearing - _orbit_frame(m, o)), math.atan2(d[2], horizontal),
                        framed_height, pair, weight, max(vec.norm(d), 1e-3))


def orbit_position(point: FramingPoint, poses: Mapping[str, Pose]) -> Vec:
    """Where an orbit point puts the camera, walls or not: a wall in the way is the
    constrained placement's to go round (:func:`_allowed`), continuously."""
    assert point.distance is not None
    m, o = poses[point.subjects[0]].position, poses[point.subjects[1]].position
    bearing = _orbit_frame(m, o) + point.profile
    d, e = point.distance, point.vertical
    horizontal, up = d * math.cos(e), d * math.sin(e)
    return (m[0] + horizontal * math.cos(bearing), m[1] + horizontal * math.sin(bearing), m[2] + up)


def _orbit_tick(start: FramingPoint, final: Placement, pf: FramingPoint, w: float, turn: int,
                poses: Mapping[str, Pose], camera: Camera) -> tuple[Placement, FramingPoint]:
    """The orbit's placement at blend weight ``w``: aimed at the blended screen positions,
    turned by ``w`` of the way to the shot's exact orientation, so it ends on ``final``."""
    assert pf.pair is not None
    order = [pf.subjects.index(n) for n in start.subjects]  # round the start's pivot (its first)
    end = orbit_point(start.subjects, tuple(pf.screen[k] for k in order), pf.pair, final.position, poses,
                      pf.framed_height)
    # Round the main subject's end (through a profile of pi), never through the pair.
    point = blend(start, end, w, turn or (1 if start.profile > 0.0 else -1))
    position = orbit_position(point, poses)
    aim = _aim(camera, position, point.subjects, point.screen, poses)
    at_end = _aim(camera, final.position, point.subjects, pf.screen, poses)
    o = final.orientation
    yaw = vec.wrap(aim.yaw + w * vec.wrap(o.yaw - at_end.yaw))
    pitch = camera.mount.clamp_pitch(aim.pitch + w * (o.pitch - at_end.pitch))
    orientation = Orientation(yaw, pitch, 0.0)
    return placement_at(position, orientation, point, poses, camera), point


def _orbit_pivot(start: FramingPoint, warnings: list[str], poses: Mapping[str, Pose], position: Vec,
                 arena: ArenaConfig, cfg: PlannerConfig, actors: Collection[str]) -> tuple[FramingPoint, list[str]]:
    """The subject the orbit goes round: the main one, unless the room leaves no way past
    its far end (a wall closer behind it than its safety radius) and does past the other's."""
    space = goal_space(poses, set(actors) | set(start.subjects), arena, cfg)

    def passable(pivot: str, other: str) -> bool:
        m, o = poses[pivot].position, poses[other].position
        u = vec.sub(m, o)
        h = math.hypot(u[0], u[1]) or 1e-9
        keep = max(r for _, r in space.balls) + 0.05
        z = min(space.hi[2], max(space.lo[2], m[2]))
        return space.allows((m[0] + u[0] / h * keep, m[1] + u[1] / h * keep, z))

    main, other = start.subjects
    if passable(main, other) or not passable(other, main):
        return start, warnings
    turned = orbit_point((other, main), (start.screen[1], start.screen[0]), start.pair, position, poses,
                         start.framed_height)
    said = [w.replace(f"orbits {main!r}", f"orbits {other!r} (no room past {main!r}'s end)") for w in warnings]
    return turned, said


# ---------------------------------------------------------------------------
# Safety: the nearest allowed placement
# ---------------------------------------------------------------------------


def goal_space(poses: Mapping[str, Pose], actors: Collection[str], arena: ArenaConfig, cfg: PlannerConfig,
               extra: Mapping[str, float] | None = None) -> Space:
    """Where goals may be: the flight volume ``cfg.fence_margin`` inside the geofence
    (safety.flight_bounds), out of every actor's safety radius plus ``clearance_margin``
    and its ``extra`` (m: a walking actor's reserve)."""
    extra = extra or {}
    lo, hi = flight_bounds(arena, cfg.fence_margin)
    radius = arena.actor_radius + cfg.clearance_margin
    balls = tuple((poses[n].position, radius + extra.get(n, 0.0)) for n in sorted(actors) if n in poses)
    return Space(lo, hi, balls)


def _aim(camera: Camera, position: Vec, names: tuple[str, ...], screens: tuple[tuple[float, float], ...],
         poses: Mapping[str, Pose]) -> Orientation:
    """A roll-free orientation from ``position`` that puts the subjects (their midpoint,
    for two) at the given screen positions (their mean): framing.constrained.aim."""
    return _aim_points(camera, position, [poses[n].position for n in names], screens)


def placement_at(position: Vec, orientation: Orientation, point: FramingPoint,
                 poses: Mapping[str, Pose], camera: Camera, warnings: tuple[str, ...] = ()) -> Placement:
    """A Placement for a camera pose chosen by hand: what it frames, and how far off."""
    screen, depth, distances = {}, {}, {}
    residual = 0.0
    for name in point.subjects:
        target = poses[name].position
        x, y, d = project(camera, position, orientation, target)
        screen[name], depth[name] = (x, y), d
        distances[name] = math.dist(position, target)
        want = point.screen_of(name)
        residual = max(residual, math.hypot(x - want[0], y - want[1]) if d > 0 else math.inf)
    main = point.subjects[0]
    sphere = toric = None
    if point.pair is None:
        sphere = sphere_coords(poses[main].position, poses[main].heading, position)
        elevation = sphere.elevation
    else:
        toric = toric_coords(poses[point.pair[0]].position, poses[point.pair[1]].position, position)
        elevation = toric.phi
    return Placement(position=position, orientation=orientation, exact_orientation=orientation,
                     screen=screen, depth=depth, residual=residual,
                     framed_height=camera.framed_height(depth[main]) if depth[main] > 0 else math.inf,
                     elevation=elevation, sphere=sphere, toric=toric,
                     toric_pair=point.pair, warnings=warnings, distances=distances)


def clear_position(position: Vec, poses: Mapping[str, Pose], actors: Collection[str], radius: float,
                   arena: ArenaConfig, extra: Mapping[str, float] | None = None, fence_margin: float = 0.05) -> Vec:
    """The nearest point to ``position`` inside the flight volume (``fence_margin`` inside
    the geofence) and outside every actor's ``radius`` (plus its ``extra``): Space.project."""
    extra = extra or {}
    lo, hi = flight_bounds(arena, fence_margin)
    balls = tuple((poses[n].position, radius + extra.get(n, 0.0)) for n in sorted(actors) if n in poses)
    return Space(lo, hi, balls).project(position)


def composition_gap(h: Held) -> str:
    """How far a held composition is from the asked one, in the director's words."""
    parts = ["the subjects in frame" if h.in_frame else "NOT every subject in frame"]
    if math.isfinite(h.screen_error):
        parts.append(f"within {h.screen_error:.2f} of their screen positions")
    if abs(h.size_ratio - 1.0) >= 0.02:
        parts.append(f"framed {h.size_ratio:.2f}x {'wider' if h.size_ratio > 1.0 else 'tighter'}")
    if h.turned_deg >= 2.0:
        parts.append(f"seen {h.turned_deg:.0f} deg round from the asked side")
    return ", ".join(parts)


def _subject_radius(placement: Placement, point: FramingPoint, spec: ShotSpec, poses: Mapping[str, Pose],
                    camera: Camera, keep: Mapping[str, float], hint: Placement | None
                    ) -> tuple[Placement, FramingPoint, list[str]]:
    """A placement inside a subject's kept radius (``keep``, m per subject), moved on the
    shot's own manifold, where the screen positions stay exact: one subject, out along its
    ray (the same profile and vertical angle, a wider shot); two, along the torus (theta
    into the interval where both are far enough, TECHNICAL_NOTES 2.7). Said."""
    warnings: list[str] = []
    if point.pair is None:
        name = point.subjects[0]
        d = math.dist(placement.position, poses[name].position)
        if d < keep[name]:
            grown = replace(point, framed_height=point.framed_height * keep[name] / max(d, 1e-6) * (1.0 + 1e-9))
            moved = realize(grown, spec, poses, camera, hint)
            walker = " and a walker's reserve" if keep[name] > min(keep.values()) + 1e-9 else ""
            warnings.append(f"{spec.size.value} of {name!r} puts the camera {d:.2f} m from it, inside its "
                            f"safety radius ({keep[name]:.2f} m with the margin{walker}): moved out along its "
                            f"ray (framed {grown.framed_height / point.framed_height:.2f}x wider)")
            return moved, grown, warnings
        return placement, point, warnings
    if point.distance is not None or placement.toric is None:
        return placement, point, warnings
    left, right = point.pair
    toric = placement.toric
    a, b = poses[left].position, poses[right].position
    k = max(keep[left], keep[right]) * math.sin(toric.alpha) / math.dist(a, b)
    if k < 1.0 and math.asin(k) <= 0.5 * (math.pi - toric.alpha):
        beta_lo, beta_hi = math.asin(k) + 1e-6, math.pi - toric.alpha - math.asin(k) - 1e-6
        beta = min(beta_hi, max(beta_lo, toric.beta))
        if abs(beta - toric.beta) > 1e-12:
            moved_point = replace(point, profile=2.0 * beta, vertical=toric.phi)
            moved = realize(moved_point, spec, poses, camera, hint)
            warnings.append(f"the camera would be {min(placement.distances.values()):.2f} m from an actor: moved "
                            f"along the torus of {left!r} and {right!r} (theta {math.degrees(toric.theta):.1f} -> "
                            f"{math.degrees(2 * beta):.1f} deg), keeping the screen positions")
            return moved, moved_point, warnings
    return placement, point, warnings


def _allowed(placement: Placement, point: FramingPoint, spec: ShotSpec, poses: Mapping[str, Pose],
             camera: Camera, arena: ArenaConfig, cfg: PlannerConfig, actors: Collection[str],
             hint: Placement | None, extra: Mapping[str, float] | None = None,
             warm: Vec | None = None, travel: float | None = None,
             room: bool = True, holding: bool = True) -> tuple[Placement, list[str]]:
    """The best allowed placement for ``point``: ``placement`` itself when it is allowed;
    inside a subject's safety radius, moved on the shot's manifold (:func:`_subject_radius`:
    the screen positions exact); and where that is still not allowed (a wall, another
    actor), the composition nearest the asked one that a camera can hold from the goal space
    (:func:`goal_space`; framing.constrained), searched from where the manifold put it (or
    ``warm``, m): it moves with the exact placement, continuously. Said: how far from the
    asked composition, and why. ``extra`` (m) per actor on top of the clearance: a walking
    actor's reserve. ``room``: where nothing near holds the subjects in the frame, the
    room's best is searched (a held shot and a plan; a transition's goals never jump);
    ``holding``: a held shot's answer is followed beyond the reach (framing.constrained.solve's
    ``free``; a transition's follows its path)."""
    extra = extra or {}
    everyone = set(actors) | set(point.subjects)
    space = goal_space(poses, everyone, arena, cfg, extra)
    if space.allows(placement.position):
        return placement, []
    names = tuple(point.subjects)
    order = sorted(n for n in everyone if n in poses)
    radius = {n: r for n, (_, r) in zip(order, space.balls)}
    close = [n for n in order if math.dist(placement.position, poses[n].position) < radius[n] - 1e-9]
    exact = placement
    moved, moved_point, warnings = _subject_radius(placement, point, spec, poses, camera, radius, hint)
    if space.allows(moved.position):
        return moved, warnings
    comp = Composition(tuple(poses[n].position for n in names), tuple(point.screen), exact.position,
                       orbit=point.manifold == "orbit")
    h = solve(camera, comp, space, moved.position, cfg.placement_reach,
              warm if warm is not None else hint.position if hint is not None else None, travel, room, holding)
    if close:
        walkers = [n for n in close if extra.get(n, 0.0) > 0.0]
        why = (f"inside the safety radius of {', '.join(repr(n) for n in close)}"
               + (" and the reserve a walker keeps" if walkers else ""))
    else:
        why = "outside the geofence"
    what = f"{spec.size.value} of {' and '.join(repr(n) for n in names)}" if spec.subjects else "the shot"
    held = placement_at(h.position, h.orientation, moved_point, poses, camera, placement.warnings)
    return held, [f"the exact {what} puts the camera {why}: the best the room allows is held instead "
                  f"({composition_gap(h)})"]


def final_placement(spec: ShotSpec, poses: Mapping[str, Pose], camera: Camera, cfg: PlannerConfig,
                    arena: ArenaConfig, actors: Collection[str] = ()) -> Placement:
    """Where a transition to ``spec`` ends against ``poses``: the shot's placement as the
    rules above move it (the geofence, every actor's safety radius and ``clearance_margin``;
    ``actors`` on top of the shot's subjects), i.e. what the drone will really hold."""
    final = place(spec, poses, camera)
    allowed, _ = _allowed(final, end_point(spec, final), spec, poses, camera, arena, cfg, tuple(actors), None)
    return allowed


# ---------------------------------------------------------------------------
# Transitions
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Transition:
    """One planned transition: from ``start`` (the framing the drone had at t0) to ``spec``.

    ``t0``/``tf`` (s); ``length`` (m) the estimated path length that set tf. Linear mode
    also keeps the world poses it interpolates between (``start_position`` and
    ``end_position``, m; ``start_orientation``/``end_orientation``). ``actors`` are the
    bodies the goals keep clear of; ``turn`` the direction angles blend in (0 short way,
    +1 counter-clockwise, -1 clockwise); ``warnings`` what planning substituted.
    """

    spec: ShotSpec
    mode: str
    t0: float
    tf: float
    start: FramingPoint
    start_position: Vec
    start_orientation: Orientation
    end_position: Vec
    end_orientation: Orientation
    length: float
    ease: str
    actors: tuple[str, ...]
    turn: int = 0
    warnings: tuple[str, ...] = ()
    #: the framing the camera really had when subjects were outside the frame: the start
    #: pans from it to ``start`` over ``PlannerConfig.pan_in_s``
    pan_from: FramingPoint | None = None
    #: a camera move (groundstation/moves.py): the invariant flown ("pan", "tilt",
    #: "dolly", "track", "crane"; "" a plain transition), the words as written, and its
    #: amount as asked (rad of sweep; a dolly's end / start distance)
    move: str = ""
    move_said: str = ""
    move_asked: float = 0.0
    #: a predefined trajectory flown (groundstation/trajectory.py: plan_flight), the drone
    #: joining its moving keyframes over ``approach_s`` (s; 0: it began on the first)
    trajectory: object = None
    approach_s: float = 0.0
    #: a zoom lens's zoom factor at the start of a zoom move, and at its end
    zoom_from: float = 1.0
    zoom_to: float = 1.0

    def progress(self, t: float) -> float:
        """Clamped (t - t0) / (tf - t0): 0 before the start, 1 from tf on."""
        if self.tf <= self.t0:
            return 1.0
        return min(1.0, max(0.0, (t - self.t0) / (self.tf - self.t0)))


@dataclass(frozen=True)
class PlannerOutput:
    """The goal at one tick: ``goal`` (its ``framing`` is the FramingPoint it realises),
    ``progress`` in [0, 1], the allowed ``placement`` and what was substituted."""

    goal: CameraGoal
    progress: float
    placement: Placement
    warnings: tuple[str, ...] = ()


def _poses(spec: ShotSpec, world: WorldState) -> Mapping[str, Pose]:
    for s in spec.subjects:
        if s.name not in world.bodies:
            known = ", ".join(sorted(world.bodies)) or "none"
            raise PlannerError(f"no pose for subject {s.name!r} of {spec.text or 'the shot'!r} "
                               f"(poses known: {known})")
    return world.bodies


def _lerp(a: Vec, b: Vec, w: float) -> Vec:
    return (a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1]), a[2] + w * (b[2] - a[2]))


def _linear_goal(tr: Transition, w: float, point: FramingPoint, poses: Mapping[str, Pose], camera: Camera,
                 arena: ArenaConfig, cfg: PlannerConfig) -> tuple[Placement, list[str]]:
    """The baseline: world position and yaw/pitch straight from the start pose to the end."""
    p = _lerp(tr.start_position, tr.end_position, w)
    o0, o1 = tr.start_orientation, tr.end_orientation
    o = Orientation(vec.wrap(o0.yaw + w * turned(o0.yaw, o1.yaw, 0)),
                    camera.mount.clamp_pitch(o0.pitch + w * (o1.pitch - o0.pitch)), 0.0)
    radius = arena.actor_radius + cfg.clearance_margin
    safe = clear_position(p, poses, set(tr.actors) | set(point.subjects), radius, arena, None, cfg.fence_margin)
    warnings = []
    if math.dist(safe, p) > 1e-9:
        warnings.append(f"the straight line passes ({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}), inside a safety "
                        "radius or outside the geofence: pushed out")
    return placement_at(safe, o, point, poses, camera), warnings


def _tick(tr: Transition, poses: Mapping[str, Pose], t: float, camera: Camera, cfg: PlannerConfig,
          arena: ArenaConfig, hint: Placement | None,
          extra: Mapping[str, float] | None = None,
          ticking: bool = True, search: bool = True) -> tuple[Placement, FramingPoint, float, list[str]]:
    if tr.move in ("pan", "tilt", "zoom"):
        return _aim_tick(tr, poses, t, camera, cfg, arena, extra)
    if tr.trajectory is not None:
        from groundstation.trajectory import flight_tick
        return flight_tick(tr, poses, t, camera, cfg, arena, hint, extra)
    warm = hint  # the constrained placement starts from the last tick's
    if tr.start.manifold == "orbit":
        hint = None  # an orbit's placements are on the other side of the pair: no hint for its torus
    final = place(tr.spec, poses, camera, hint)
    pf = end_point(tr.spec, final)
    s = tr.progress(t)
    w = ease(tr.ease, s)
    if s >= 1.0:
        placement, point, warnings = final, pf, list(final.warnings)
    elif tr.mode == "linear":
        point = replace(pf, weight=w)
        placement, warnings = _linear_goal(tr, w, point, poses, camera, arena, cfg)
    elif tr.start.manifold == "orbit":
        # the end, from where it was planned to be (a cold search every tick could jump)
        end, warnings = _allowed(final, pf, tr.spec, poses, camera, arena, cfg, tr.actors, None, extra,
                                 tr.end_position, room=False, holding=False)
        placement, point = _orbit_tick(tr.start, end, pf, w, tr.turn, poses, camera)
    else:
        start = tr.start
        if tr.pan_from is not None and t < tr.t0 + cfg.pan_in_s:
            start = blend(tr.pan_from, tr.start, ease(tr.ease, max(0.0, (t - tr.t0) / cfg.pan_in_s)))
        point = blend(start, pf, w, tr.turn)
        placement = realize(point, tr.spec, poses, camera, hint)
        warnings = list(placement.warnings)
    placement, more = _allowed(placement, point, tr.spec, poses, camera, arena, cfg, tr.actors, warm, extra,
                               travel=cfg.placement_step if ticking else None, room=search and s >= 1.0,
                               holding=s >= 1.0)
    return placement, point, s, warnings + more


def _aim_stub(spec: ShotSpec, w: float = 1.0) -> FramingPoint:
    names = tuple(s.name for s in spec.subjects)
    return FramingPoint(names, tuple(s.screen for s in spec.subjects), 0.0, 0.0, spec.framed_height, weight=w)


def _aimed(stub: FramingPoint, position: Vec, orientation: Orientation, poses: Mapping[str, Pose],
           camera: Camera) -> tuple[Placement, FramingPoint]:
    """What a camera at ``position`` aimed so frames, and the framing point that says it
    (each subject where it is seen; one behind the camera far outside the frame)."""
    placement = placement_at(position, orientation, stub, poses, camera)
    screen = tuple(placement.screen[n] if placement.depth[n] > 0.0 else (9.0, 0.0) for n in stub.subjects)
    return placement, replace(stub, screen=screen)


def _aim_tick(tr: Transition, poses: Mapping[str, Pose], t: float, camera: Camera, cfg: PlannerConfig,
              arena: ArenaConfig, extra: Mapping[str, float] | None) -> tuple[Placement, FramingPoint, float, list[str]]:
    """A pan, tilt or a zoom lens's zoom (groundstation/moves.py): the camera where the move
    started (pushed out of an actor's way, if one walks up to it); a pan or tilt turns its
    aim by the eased weight from the start's orientation to the aim at the end composition
    from there, a zoom moves the focal length geometrically from ``zoom_from`` to
    ``zoom_to`` aiming to keep the start's screen positions; re-solved on the poses now;
    after tf the end held, tracking the subjects."""
    s = tr.progress(t)
    w = ease(tr.ease, s)
    stub = _aim_stub(tr.spec, w)
    radius = arena.actor_radius + cfg.clearance_margin
    position = clear_position(tr.start_position, poses, set(tr.actors) | set(stub.subjects), radius, arena, extra,
                              cfg.fence_margin)
    warnings = []
    if math.dist(position, tr.start_position) > 1e-9:
        warnings.append(f"an actor came within the safety radius of the {tr.move}'s camera position: the camera "
                        f"steps out of the way to ({position[0]:.2f}, {position[1]:.2f}, {position[2]:.2f})")
    if tr.move == "zoom":  # the lens zooms, the aim keeps the subject where it was on screen
        zoom = tr.zoom_from * (tr.zoom_to / tr.zoom_from) ** w
        lens = camera.at_zoom(zoom)
        stub = replace(stub, screen=tr.start.screen, zoom=zoom)
        placement, point = _aimed(stub, position, _aim(lens, position, stub.subjects, stub.screen, poses), poses, lens)
        return placement, replace(point, zoom=zoom), s, warnings
    end = _aim(camera, position, stub.subjects, stub.screen, poses)
    o0 = tr.start_orientation
    yaw = vec.wrap(o0.yaw + w * turned(o0.yaw, end.yaw, tr.turn))
    pitch = camera.mount.clamp_pitch(o0.pitch + w * (end.pitch - o0.pitch))
    placement, point = _aimed(stub, position, Orientation(yaw, pitch, 0.0), poses, camera)
    return placement, point, s, warnings


def _plan_aim_move(spec: ShotSpec, poses: Mapping[str, Pose], drone: Pose, orientation: Orientation,
                   camera: Camera, t0: float, cfg: PlannerConfig, mode: str, names: tuple[str, ...],
                   move: Movement) -> Transition:
    """A pan or tilt from where the camera stands and looks (moves.plan_aim_move)."""
    from groundstation.moves import plan_aim_move
    stub = _aim_stub(spec)
    end = _aim(camera, drone.position, stub.subjects, stub.screen, poses)
    held, _ = _aimed(stub, drone.position, end, poses, camera)
    framed = {n: camera.framed_height(d) for n, d in held.depth.items() if d > 0.0}
    plan = plan_aim_move(move, spec, drone.position, orientation, end, held.residual, framed, camera)
    _, start = _aimed(_aim_stub(spec, 0.0), drone.position, orientation, poses, camera)
    if spec.duration_s is not None:
        duration = spec.duration_s
    else:
        duration = abs(plan.asked) / math.radians(cfg.pan_rate_deg)
    duration = max(duration, cfg.min_duration)
    return Transition(spec, mode, t0, t0 + duration, start, drone.position, orientation, drone.position, end,
                      0.0, cfg.ease, names, plan.turn, plan.notes, None, plan.kind, plan.said, plan.asked)


def _within_limits(plan, start: FramingPoint, poses: Mapping[str, Pose], camera: Camera, cfg: PlannerConfig,
                   arena: ArenaConfig, actors: Collection[str]):
    """A sphere move (moves.MovePlan) whose end the safety rules move (an actor's safety
    radius, the geofence): a dolly goes as far as allowed (said), a track or crane, which
    keep the distance, is refused."""
    from groundstation.moves import MoveError, sphere_spec
    from groundstation.framing.placement import sphere_distance
    name = start.subjects[0]
    asked = sphere_distance(camera, plan.end.framed_height, plan.end.screen[0])
    final = place(plan.spec, poses, camera)
    allowed, why = _allowed(final, end_point(plan.spec, final), plan.spec, poses, camera, arena, cfg,
                            tuple(actors), None)
    reached = allowed.distances.get(name, asked)
    if abs(reached - asked) <= 0.02 * asked:
        return plan
    begun = sphere_distance(camera, start.framed_height, start.screen[0])
    limit = "; ".join(why) or "the safety rules"
    if plan.kind == "dolly" and abs(math.log(reached / begun)) >= math.log(1.05) and allowed.sphere is not None:
        end = replace(plan.end, framed_height=plan.end.framed_height * reached / asked)
        note = (f"{plan.said}: the camera stops {reached:.2f} m from {name!r} instead of {asked:.2f} m "
                f"({'its safety radius' if reached > asked else 'the geofence'}): framed {end.framed_height:.2f} m high")
        return replace(plan, end=end, spec=sphere_spec(end, plan.spec), asked=reached / begun,
                       notes=plan.notes + (note,))
    raise MoveError(f"{plan.said}: the {plan.kind} cannot keep {'its distance' if plan.kind != 'dolly' else 'moving'} "
                    f"from {name!r} ({begun:.2f} m): at its end {limit}")


def _plan_zoom(spec: ShotSpec, poses: Mapping[str, Pose], drone: Pose, orientation: Orientation, camera: Camera,
               t0: float, cfg: PlannerConfig, names: tuple[str, ...], move: Movement) -> Transition:
    """A zoom lens's zoom from what the camera frames now (moves.plan_zoom)."""
    from groundstation.moves import ZOOM_DOUBLING_S, MoveError, plan_zoom
    start, warnings = recover(spec, poses, drone.position, orientation, camera, cfg.frame_margin)
    if warnings:
        raise MoveError(f"{move.kind.value}: {warnings[0]}: frame the subject first")
    plan = plan_zoom(move, spec, start, end_point(spec, place(spec, poses, camera)), camera, drone.position)
    duration = spec.duration_s if spec.duration_s is not None else ZOOM_DOUBLING_S * abs(math.log2(plan.asked))
    duration = max(duration, cfg.min_duration)
    return Transition(spec, "framing", t0, t0 + duration, start, drone.position, orientation, drone.position,
                      orientation, 0.0, cfg.ease, names, 0, plan.notes, None, plan.kind, plan.said, plan.asked,
                      zoom_from=camera.zoom, zoom_to=camera.zoom * plan.asked)


def held_end(tr: Transition, world: WorldState, t: float, camera: Camera, cfg: PlannerConfig,
             arena: ArenaConfig) -> tuple[Placement, FramingPoint]:
    """Where ``tr`` holds its shot once done, against the poses of ``world`` (the start of
    the next move of a moving shot)."""
    placement, point, _, _ = _tick(tr, _poses(tr.spec, world), max(t, tr.tf), camera, cfg, arena, None)
    return placement, point


def plan_transition(spec: ShotSpec, world: WorldState, drone: Pose, camera: Camera, t0: float,
                    cfg: PlannerConfig, arena: ArenaConfig, *, mode: str = "framing",
                    camera_pitch: float | None = None, actors: Collection[str] | None = None,
                    turn: int = 0, move: Movement | None = None) -> Transition:
    """Plan the move from the drone's current framing to ``spec``, starting at ``t0`` (s).

    ``drone`` is the drone's pose now (its heading is the camera's yaw); ``camera_pitch``
    (rad) the gimbal's pitch now (a fixed mount has its own). ``actors``: every body the
    goals must keep clear of (default: the shot's subjects). ``turn``: 0 blends angles the
    short way round, +1 / -1 counter-clockwise / clockwise round the subject.

    tf = t0 + the sentence's duration; else the length of the realized world path (the
    goals, sampled against the poses at t0) over the sentence's speed or
    ``cfg.default_speed``; at least ``cfg.min_duration``, and long enough that the goal,
    eased, never moves faster than ``cfg.max_goal_speed`` along it (warned). A cut
    (``spec.transition`` = cut) has tf = t0: the goal is the shot at once.

    ``move``: a PSL movement word flown by its invariant (groundstation/moves.py; ``hold``
    is the plain transition); a refused one raises :class:`~groundstation.moves.MoveError`.
    """
    from groundstation.moves import SPHERE_MOVES, MoveError, invariant_of, plan_sphere_move
    if mode not in MODES:
        raise PlannerError(f"transition mode must be one of {', '.join(MODES)}, not {mode!r}")
    if turn not in (-1, 0, 1):
        raise PlannerError(f"turn must be -1, 0 or +1, not {turn!r}")
    poses = _poses(spec, world)
    orientation = camera_orientation(drone, camera, camera_pitch)
    names = tuple(actors) if actors is not None else tuple(s.name for s in spec.subjects)
    kind = invariant_of(move, camera) if move is not None and move.kind.value != "hold" else ""
    if kind:
        spec = replace(spec, transition=Cut.CONTINUOUS)  # a move is flown, never cut
    if kind in ("pan", "tilt"):
        return _plan_aim_move(spec, poses, drone, orientation, camera, t0, cfg, "framing", names, move)
    if kind == "zoom":
        return _plan_zoom(spec, poses, drone, orientation, camera, t0, cfg, names, move)
    start, warnings = recover(spec, poses, drone.position, orientation, camera, cfg.frame_margin)
    if start.manifold == "orbit":
        start, warnings = _orbit_pivot(start, warnings, poses, drone.position, arena, cfg, names)
    plan = None
    if kind in SPHERE_MOVES:
        assert move is not None
        if warnings:
            raise MoveError(f"{move.kind.value}: {warnings[0]}: frame the subject first "
                            f"('MS on A then {move.kind.value} ... to ...')")
        plan = plan_sphere_move(move, spec, start, end_point(spec, place(spec, poses, camera)), camera, cfg)
        plan = _within_limits(plan, start, poses, camera, cfg, arena, names)
        spec, turn, mode = plan.spec, plan.turn, "framing"
        warnings = list(plan.notes)
    pan_from = None
    if plan is None and warnings and cfg.start_reach > 1.0 and cfg.pan_in_s > 0.0 and start.manifold != "orbit":
        seen, seen_warnings = recover(spec, poses, drone.position, orientation, camera, cfg.frame_margin,
                                      cfg.start_reach)
        if seen.manifold == start.manifold and not any("behind" in w or "order" in w for w in seen_warnings):
            pan_from = seen
    final = place(spec, poses, camera)
    # where the shot will be held: the exact placement, or the best the room allows (said)
    allowed, held_note = _allowed(final, end_point(spec, final), spec, poses, camera, arena, cfg, names, None)
    warnings += [w for w in held_note if w not in warnings]
    draft = Transition(spec, mode, t0, t0 + 1.0, start, drone.position, orientation, allowed.position,
                       allowed.orientation, 0.0, cfg.ease, names, turn)
    if plan is not None:
        draft = replace(draft, move=plan.kind, move_said=plan.said, move_asked=plan.asked)
    if spec.transition is Cut.CUT:
        return replace(draft, tf=t0, warnings=tuple(warnings))
    # The realized world path, sampled at even steps of time through the ease: its length
    # sets tf from the asked speed; its fastest step, that the goal never outruns
    # cfg.max_goal_speed (the navigator, up to its own max_speed, follows it).
    n = cfg.path_samples
    length, fastest, last, hint = 0.0, 0.0, drone.position, None
    for i in range(n + 1):
        p, _, _, _ = _tick(draft, poses, t0 + i / n, camera, cfg, arena, hint, ticking=False)
        step = math.dist(last, p.position)
        length += step
        if i > 0:
            fastest = max(fastest, step * n)  # m per unit of progress
        last, hint = p.position, p
    # Where the allowed space has no continuous way (a walker's or a wall's radius closing
    # a passage), the best placement jumps between two samples: that step is the
    # navigator's to fly, at its own speed round the barriers, and is not allowed to time
    # the whole move. An even path peaks at EASE_PEAK its length per unit of progress (pi/2
    # sine-eased); an uneven one is timed as at most 1.1 times that (2.5 lengths let one
    # jump stretch a 10.5 m two-shot's move to 30 s: random:1).
    fastest = min(fastest, 1.1 * EASE_PEAK[cfg.ease] * length)
    if spec.duration_s is not None:
        duration = spec.duration_s
    else:
        duration = length / (spec.speed_mps or cfg.default_speed)
    if duration < cfg.min_duration:
        duration = cfg.min_duration
    if fastest / duration > cfg.max_goal_speed:
        slow = fastest / cfg.max_goal_speed
        asked = (f"{spec.duration_s:g} s" if spec.duration_s is not None else
                 f"{spec.speed_mps or cfg.default_speed:g} m/s")
        warnings.append(f"the move is {length:.2f} m long: {asked} would move the camera at up to "
                        f"{fastest / duration:.2f} m/s, above the {cfg.max_goal_speed:.2f} m/s allowed; "
                        f"it takes {slow:.1f} s instead")
        duration = slow
    return replace(draft, tf=t0 + duration, length=length, warnings=tuple(warnings), pan_from=pan_from)


def goal_at(tr: Transition, world: WorldState, t: float, camera: Camera, cfg: PlannerConfig,
            arena: ArenaConfig, hint: Placement | None = None,
            walking: Mapping[str, float] | None = None, search: bool = True) -> PlannerOutput:
    """The camera goal at time ``t`` (s) against the actors' current poses in ``world``.

    ``hint``: the previous tick's ``PlannerOutput.placement`` (speeds up the torus fit).
    ``walking``: metres each walking actor is kept on top of the clearance (the
    navigator's reserve for an actor who may turn towards the drone: the runtime gives
    navigator.walking_reserve), so the goal is one the navigator lets the drone reach.
    ``search``: a held shot whose subjects nothing near frames may search the room this
    tick (framing.constrained.solve's ``room``; the runtime asks every
    ``cfg.search_period`` s).
    Before t0 the goal is the start framing; after tf the shot held, tracking the actors.
    Raises :class:`PlannerError` when a subject has no pose.
    """
    poses = _poses(tr.spec, world)
    try:
        placement, point, s, warnings = _tick(tr, poses, t, camera, cfg, arena, hint, walking, search=search)
    except PlacementError as exc:
        raise PlannerError(str(exc)) from None
    o = placement.orientation
    goal = CameraGoal(t, placement.position, o.yaw, o.pitch, framing=point)  # framing.zoom: a zoom move's lens
    return PlannerOutput(goal, s, placement, tuple(warnings))
