"""Safety: the rules any camera position must respect (the geofence and actor
clearance), and the per-drone supervisor that decides each tick whether the drone flies,
holds, lands or stops streaming.

Pure functions over positions (m, world ENU) and frozen values; the planner, the CLI and
the runtime ask them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Any, Mapping

from groundstation.config import ArenaConfig, ConfigError, load_raw, number
from groundstation.framing.vec import Vec
from groundstation.types import Pose


def geofence_bounds(arena: ArenaConfig) -> tuple[Vec, Vec]:
    """(low corner, high corner) of the volume the drone may fly in, metres.

    The arena's origin is the centre of its floor; the geofence is ``geofence_margin``
    inside the walls and below the ceiling (the floor itself is allowed: take-off).
    """
    sx, sy, sz = arena.size
    m = arena.geofence_margin
    return (-0.5 * sx + m, -0.5 * sy + m, 0.0), (0.5 * sx - m, 0.5 * sy - m, sz - m)


def flight_bounds(arena: ArenaConfig, inset: float = 0.0) -> tuple[Vec, Vec]:
    """(low corner, high corner) of the volume a drone flies its shots in, metres: the
    geofence ``inset`` (m) further in from the walls and the ceiling, and from the floor
    ``arena.min_height`` up (a drone on the floor neither frames nor escapes a walker).
    The navigator keeps its setpoints in it (no inset: its walls are approached no faster
    than a setpoint stops at them after ``fence_reaction``, navigator.nav_bounds), the
    planner its goals ``fence_margin`` further in."""
    lo, hi = geofence_bounds(arena)
    top = hi[2] - inset
    floor = min(arena.min_height, top)
    return (lo[0] + inset, lo[1] + inset, floor), (hi[0] - inset, hi[1] - inset, top)


def inside_geofence(arena: ArenaConfig, position: Vec) -> bool:
    lo, hi = geofence_bounds(arena)
    return all(lo[i] <= position[i] <= hi[i] for i in range(3))


def clearance_warnings(arena: ArenaConfig, position: Vec, actors: Mapping[str, Vec]) -> list[str]:
    """Warnings for a camera position inside an actor's safety radius or outside the geofence."""
    out = []
    for name, p in sorted(actors.items()):
        d = math.dist(position, p)
        if d < arena.actor_radius:
            out.append(f"camera {d:.2f} m from {name!r}: inside the {arena.actor_radius:.2f} m "
                       "safety radius (a wider size or a narrower lens keeps the drone clear)")
    if not inside_geofence(arena, position):
        lo, hi = geofence_bounds(arena)
        out.append("camera at ({:.2f}, {:.2f}, {:.2f}) is outside the geofence "
                   "x [{:.2f}, {:.2f}], y [{:.2f}, {:.2f}], z [{:.2f}, {:.2f}] m".format(
                       *position, lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]))
    return out


def geofence_excess(arena: ArenaConfig, position: Vec) -> tuple[float, str]:
    """How far (m) ``position`` is past the geofence, and which wall (e.g. "x max
    3.50 m"); (0.0, "") inside it. The largest excess of the six walls."""
    lo, hi = geofence_bounds(arena)
    worst, wall = 0.0, ""
    for k, axis in enumerate("xyz"):
        for excess, side, bound in ((lo[k] - position[k], "min", lo[k]), (position[k] - hi[k], "max", hi[k])):
            if excess > worst:
                worst, wall = excess, f"{axis} {side} {bound:.2f} m"
    return worst, wall


def braking_distance(speed: float, cfg: "SafetyConfig") -> float:
    """How far (m) a drone at ``speed`` (m/s) travels before it stands: the reaction
    ``brake_reaction`` (s) at that speed, then a constant ``brake_accel`` (m/s^2)."""
    return speed * cfg.brake_reaction + speed * speed / (2.0 * cfg.brake_accel)


def _segment_distance(a: Vec, b: Vec, point: Vec) -> float:
    """Closest distance (m) from ``point`` to the segment a-b."""
    ab = tuple(b[k] - a[k] for k in range(3))
    ap = tuple(point[k] - a[k] for k in range(3))
    n2 = sum(c * c for c in ab)
    u = 0.0 if n2 <= 0.0 else max(0.0, min(1.0, sum(ab[k] * ap[k] for k in range(3)) / n2))
    return math.dist(point, tuple(a[k] + u * ab[k] for k in range(3)))


@dataclass(frozen=True)
class BrakeConflict:
    """Why the drone must brake: ``what`` it would reach ("'A'" or "the geofence (x max
    3.50 m)"), ``distance`` (m) its braking path comes to an actor's eye point, or how far
    past the geofence it ends (m), ``now`` (m) the same measure at the drone's position,
    ``speed`` (m/s)."""

    what: str
    distance: float
    now: float
    speed: float
    actor: bool

    def message(self, radius: float) -> str:
        if self.actor:
            return (f"braking: at {self.speed:.2f} m/s the drone would stop {self.distance:.2f} m from "
                    f"{self.what}'s eye point, inside the {radius:.2f} m safety radius (now {self.now:.2f} m away)")
        return (f"braking: at {self.speed:.2f} m/s the drone would stop {self.distance:.2f} m past "
                f"{self.what} (now {self.now:+.2f} m past it)")


def braking_track(position: Vec, velocity: Vec, cfg: "SafetyConfig", samples: int = 16) -> list[tuple[float, Vec]]:
    """The drone's braking path as (time (s), position (m)) samples from now until it
    stands: ``brake_reaction`` at ``velocity`` (m/s), then a constant ``brake_accel``
    against it."""
    speed = math.sqrt(sum(v * v for v in velocity))
    if not speed > 0.0:
        return [(0.0, position)]
    t_stop = cfg.brake_reaction + speed / cfg.brake_accel
    out = []
    for k in range(samples + 1):
        tau = t_stop * k / samples
        late = max(0.0, tau - cfg.brake_reaction)
        s_ = speed * min(tau, cfg.brake_reaction) + speed * late - 0.5 * cfg.brake_accel * late * late
        out.append((tau, tuple(position[j] + velocity[j] / speed * s_ for j in range(3))))
    return out


def brake_conflict(position: Vec, velocity: Vec, actors: Mapping[str, Vec], cfg: "SafetyConfig",
                   arena: ArenaConfig | None, radius: float,
                   actor_velocities: Mapping[str, Vec] | None = None) -> BrakeConflict | None:
    """The first thing the drone's braking path reaches, or None.

    The path (:func:`braking_track`): from ``position`` (m) along ``velocity`` (m/s) until
    the drone stands. Against each actor's eye point (``actors``, m) moving on at its
    tracked velocity (``actor_velocities``, m/s) while the drone brakes, but only with the
    part of that velocity that takes the actor away from the drone: an actor walking
    towards the drone is the navigator's to avoid (braking in place would not help), one
    walking away in front of a following drone is no threat. The path enters the actor's
    sphere of ``radius`` (m) when it comes closer than ``radius`` and closer than the drone
    is now (by more than APPROACH_EPS, so a drone inside because the actor walked up to it
    is not frozen there). It leaves the geofence when its end is more than
    ``brake_geofence_margin`` past a wall and further out than the drone is now. The
    closest actor comes first, then the geofence."""
    speed = math.sqrt(sum(v * v for v in velocity))
    if not (math.isfinite(speed) and all(math.isfinite(c) for c in position)):
        return None
    track = braking_track(position, velocity, cfg)
    end = track[-1][1]
    # how far the drone can get along its path, and how long it takes: an actor farther
    # than that plus its own walk plus the radius cannot be reached (no segment test)
    reach = sum(math.dist(a[1], b[1]) for a, b in zip(track, track[1:]))
    t_end = track[-1][0]
    found: list[tuple[float, BrakeConflict]] = []
    for name, eye in sorted(actors.items()):
        if not all(math.isfinite(c) for c in eye):
            continue
        now = math.dist(position, eye)
        va = tuple((actor_velocities or {}).get(name, (0.0, 0.0, 0.0)))
        if not all(math.isfinite(c) for c in va):
            va = (0.0, 0.0, 0.0)
        if now - reach - math.sqrt(sum(c * c for c in va)) * t_end > radius:
            continue
        if now > 1e-9:
            n = tuple((position[k] - eye[k]) / now for k in range(3))
            toward = sum(va[k] * n[k] for k in range(3))
            if toward > 0.0:
                va = tuple(va[k] - toward * n[k] for k in range(3))
        rel = [tuple(p[k] - eye[k] - va[k] * tau for k in range(3)) for tau, p in track]
        closest = min(_segment_distance(a, b, (0.0, 0.0, 0.0)) for a, b in zip(rel, rel[1:])) \
            if len(rel) > 1 else now
        if closest < radius and (now >= radius or now - closest > APPROACH_EPS):
            found.append((closest, BrakeConflict(repr(name), closest, now, speed, True)))
    if found:
        return min(found, key=lambda f: f[0])[1]
    if arena is not None:
        excess, wall = geofence_excess(arena, end)
        now, _ = geofence_excess(arena, position)
        if excess > cfg.brake_geofence_margin and excess > now:
            lo, hi = geofence_bounds(arena)
            # the same wall's signed excess at the drone now (negative: inside)
            axis, side = "xyz".index(wall[0]), wall.split()[1]
            signed = (lo[axis] - position[axis]) if side == "min" else (position[axis] - hi[axis])
            return BrakeConflict(f"the geofence ({wall})", excess, signed, speed, False)
    return None


def brake_attitude(velocity: Vec, heading: float, cfg: "SafetyConfig", g: float = 9.80665,
                   through: "Callable[[tuple[float, float]], tuple[float, float]] | None" = None,
                   target: Vec = (0.0, 0.0, 0.0)) -> tuple[float, float]:
    """(roll, pitch) (rad, aviation: roll right-side-down, pitch nose-up) of a level-height
    braking command: the horizontal acceleration min(brake_accel, brake_gain |v - v_t|)
    (m/s^2) from the horizontal ``velocity`` (m/s) towards ``target`` (m/s: at rest, or the
    least motion that keeps out of a walker's way, navigator.give_way), in the frame of the
    drone's measured ``heading`` (rad, ENU), pitch = atan(-a_forward / g), roll =
    atan(-a_left / g) (the controller's convention, groundstation/control/feedback.py).
    Zero once at the target. ``through`` maps the wanted world acceleration to the command
    that gives it on this plant (groundstation/control/response.py: a mirrored plant is
    braked through its mirror)."""
    vx, vy = velocity[0] - target[0], velocity[1] - target[1]
    speed = math.hypot(vx, vy)
    if not (speed > 0.0 and math.isfinite(speed) and math.isfinite(heading)):
        return 0.0, 0.0
    a = min(cfg.brake_accel, cfg.brake_gain * speed)
    ax, ay = -vx / speed * a, -vy / speed * a
    if through is not None:
        ax, ay = through((ax, ay))
        n = math.hypot(ax, ay)
        if n > cfg.brake_accel * 1.5:  # the inverse of a weak map asks for too much
            ax, ay = ax * cfg.brake_accel * 1.5 / n, ay * cfg.brake_accel * 1.5 / n
    from groundstation.control.feedback import attitude_from_world_accel  # the one world -> tilt conversion
    roll, pitch, _ = attitude_from_world_accel((ax, ay), heading, g, math.radians(89.0))  # already limited above
    return roll, pitch


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi



# ---------------------------------------------------------------------------
# The supervisor: what the drone may do this tick, given what is known of it
# ---------------------------------------------------------------------------
#
# Pure: the runtime keeps a SupervisorState per drone and calls supervise() every tick
# with that tick's SupervisorInputs and its clock t (s); it obeys the Decision's action
# and shows and logs its events. Timeouts (config/arena.toml [safety]):
#
# * the drone's own mocap older than mocap_hold_timeout (0.1 s: five 50 Hz ticks, ~12
#   frames at 120 Hz) -> "hold" (level, zero climb); back and fresh for mocap_resume
#   (0.1 s) -> "fly" again. A 50 ms drop is ridden through; a 200 ms drop holds for
#   about 0.2 s and flies on.
# * lost for longer than mocap_land_timeout (0.5 s, counted from the last good pose) ->
#   "land", latched until the drone is disarmed: levelled but without position, a drone
#   drifts ~0.15 m/s (TECHNICAL_NOTES 7.2a), so it comes down before it can reach a wall.
# * a NaN pose, or frozen_frames new frames with exactly the same position and
#   orientation bytes while airborne (a flying drone never repeats to the bit; on the
#   ground a noiseless simulator may), count as lost from the first bad frame.
# * planner or controller failure -> "hold" (never the last setpoint again); failing for
#   failure_land_timeout (2 s) -> "land".
# * battery at or below low_battery (fraction) while airborne -> "land" (latched);
#   below battery_warning an event once.
# * the autopilot link lost -> "stop-streaming" (nothing can reach the vehicle; the
#   event says what its own failsafe does); the link back while airborne -> "land".
# * the drone outside the geofence by more than geofence_tolerance -> "land".
# * the DRONE (not its setpoint) about to reach an actor or a wall: from its measured
#   position and velocity (the tracker's mocap velocity) its braking path, reaction
#   |v| brake_reaction plus stopping distance |v|^2 / (2 brake_accel), along the velocity;
#   that path entering an actor's safety radius (a sphere about the actor's eye point,
#   the navigator's convention) or ending more than brake_geofence_margin past the
#   geofence -> "brake" (the runtime commands a deceleration opposing the velocity,
#   whatever the controller asks). Slower than brake_release_speed with the path clear ->
#   "fly" again; still braking after brake_land_timeout, or faster (by
#   brake_release_speed) than when braking began once 2 brake_reaction have passed (the
#   plant does not do what it is asked) -> "land".
# * the controller diverging: the drone's heading more than divergence_yaw_deg from the
#   setpoint's course, or the drone more than divergence_distance from the setpoint and
#   not closing in, for divergence_time -> "brake" (stop, level); not back within both
#   bounds after divergence_recover more -> "land".
# "fly" means no override: the planner's and the operator's commands go through.

ACTIONS = ("fly", "hold", "brake", "land", "stop-streaming")

#: [safety] keys of arena.toml read here (actor_radius belongs to ArenaConfig)
_SAFETY_KEYS = ("actor_radius", "mocap_hold_timeout", "mocap_land_timeout", "mocap_resume",
                "frozen_frames", "failure_land_timeout", "low_battery", "battery_warning",
                "takeoff_mocap_max_age", "takeoff_min_battery", "geofence_tolerance",
                "brake_accel", "brake_reaction", "brake_geofence_margin", "brake_release_speed",
                "brake_land_timeout", "brake_gain", "divergence_yaw_deg", "divergence_distance",
                "divergence_time", "divergence_recover", "brake_track_error")

#: keys that may be zero (the rest must be positive)
_ZERO_OK = ("geofence_tolerance", "brake_reaction", "brake_geofence_margin", "brake_track_error")

#: a path that gets less than this much closer to an actor than the drone already is
#: does not count as entering (m): a hovering drone's mocap velocity noise (~0.02 m/s)
#: draws a path of a few millimetres, and one already inside the radius because the
#: actor walked up to it is pushed out by the navigator, not braked in place.
APPROACH_EPS = 0.02
#: how much more than at the crossing of its bound an error must be to count as growing
#: (m, rad): the mocap's own noise is well below these.
GROWTH_EPS_M = 0.02
GROWTH_EPS_RAD = math.radians(2.0)


@dataclass(frozen=True)
class SafetyConfig:
    """Supervisor limits: times in s, battery as a fraction [0, 1], distances in m."""

    mocap_hold_timeout: float = 0.15
    mocap_land_timeout: float = 0.6
    mocap_resume: float = 0.1
    frozen_frames: int = 5
    failure_land_timeout: float = 2.0
    low_battery: float = 0.15
    battery_warning: float = 0.25
    takeoff_mocap_max_age: float = 0.15
    takeoff_min_battery: float = 0.3
    geofence_tolerance: float = 0.3
    #: m/s^2: the deceleration a braking small indoor drone is counted on for (about 12
    #: degrees of tilt); the runtime's braking command asks for it
    brake_accel: float = 2.0
    #: s: from the measurement to the deceleration (a tick, the link, the attitude loop)
    brake_reaction: float = 0.25
    #: m: the braking path may end at most this far past the geofence (the landing rule
    #: allows geofence_tolerance; this keeps a drone gliding along the fence flying)
    brake_geofence_margin: float = 0.15
    #: m/s: braking ends once the drone is slower than this and its path is clear
    brake_release_speed: float = 0.1
    #: s: still braking after this long (it does not stop, or the path never clears): land
    brake_land_timeout: float = 3.0
    #: 1/s: the braking command's deceleration is min(brake_accel, brake_gain |v|)
    brake_gain: float = 4.0
    #: deg: the drone's heading this far from the setpoint's course counts as diverging
    divergence_yaw_deg: float = 45.0
    #: m: the drone this far from its setpoint, and not closing in, counts as diverging
    divergence_distance: float = 1.0
    #: s: diverging this long: brake to a stop and hold level
    divergence_time: float = 1.5
    #: s: not back within both bounds this long after that: land
    divergence_recover: float = 2.0
    #: m: the braking-path rule acts once the drone is this far from its setpoint (or has
    #: none): a drone on the navigator's plan brakes by the navigator's own barriers, which
    #: start earlier and gentler than the supervisor's reaction-time model; 0 = always
    brake_track_error: float = 0.4


def safety_config(raw: Mapping[str, Any] | None, where: str = "arena.toml") -> SafetyConfig:
    """The ``[safety]`` table of arena.toml as a SafetyConfig (every key optional);
    an unknown key or a bad value is a ConfigError naming file and key."""
    table = dict(raw or {})
    kw: dict[str, Any] = {}
    for key, value in table.items():
        w = f"{where}: safety.{key}"
        if key not in _SAFETY_KEYS:
            raise ConfigError(f"{where}: unknown key safety.{key} (known: {', '.join(_SAFETY_KEYS)})")
        if key == "actor_radius":
            continue
        if key == "frozen_frames":
            if isinstance(value, bool) or not isinstance(value, int) or value < 2:
                raise ConfigError(f"{w}: must be an integer of at least 2, got {value!r}")
            kw[key] = value
        elif key in ("low_battery", "battery_warning", "takeoff_min_battery"):
            v = number(value, w)
            if not 0.0 <= v <= 1.0:
                raise ConfigError(f"{w}: must be a fraction within [0, 1], got {value!r}")
            kw[key] = v
        else:
            kw[key] = number(value, w, positive=key not in _ZERO_OK)
            if kw[key] < 0:
                raise ConfigError(f"{w}: must not be negative, got {value!r}")
    cfg = SafetyConfig(**kw)
    if not cfg.divergence_yaw_deg < 180.0:
        raise ConfigError(f"{where}: safety.divergence_yaw_deg must be below 180 (a heading error never "
                          f"exceeds it), got {cfg.divergence_yaw_deg}")
    if cfg.mocap_land_timeout <= cfg.mocap_hold_timeout:
        raise ConfigError(f"{where}: safety.mocap_land_timeout ({cfg.mocap_land_timeout}) must be "
                          f"longer than safety.mocap_hold_timeout ({cfg.mocap_hold_timeout})")
    return cfg


def load_safety_config(user_dir: str | Path | None = None) -> SafetyConfig:
    """The shipped [safety] table with the user folder's keys on top."""
    return safety_config(load_raw(user_dir).get("arena.toml", {}).get("safety", {}))


@dataclass(frozen=True)
class SupervisorInputs:
    """What the runtime knows of one drone this tick.

    ``mocap_age`` (s) since the drone's own latest mocap pose (None: never seen);
    ``pose`` that pose (for the NaN and frozen checks); ``pose_valid`` False when the
    tracker itself marks it bad; ``battery`` fraction or None (unknown: no action);
    ``failure`` the planner's or controller's one-line error this tick, or None;
    ``autopilot`` "ardupilot" | "px4" | "" and ``autopilot_params`` (name -> value, as
    read from it) for the link-loss report; ``position`` (m) for the geofence.

    For the braking and divergence rules: ``velocity`` (m/s, world ENU) the tracker's
    velocity of the drone (None: not known, the rules wait); ``actors`` name -> eye
    point (m) of every actor, ``actor_velocities`` name -> tracked velocity (m/s); ``setpoint`` (m) and ``course`` (rad, ENU) what the
    controller was last asked to track, None while no setpoint is flown (hold, take-off
    before the first one).
    """

    mocap_age: float | None
    pose: Pose | None = None
    pose_valid: bool = True
    link_ok: bool = True
    battery: float | None = None
    failure: str | None = None
    armed: bool = False
    airborne: bool = False
    autopilot: str = ""
    autopilot_params: Mapping[str, float] = field(default_factory=dict)
    position: Vec | None = None
    velocity: Vec | None = None
    actors: Mapping[str, Vec] = field(default_factory=dict)
    actor_velocities: Mapping[str, Vec] = field(default_factory=dict)
    setpoint: Vec | None = None
    course: float | None = None
    response_fault: str | None = None
    #: m/s: what the brake slows the drone to (navigator.give_way: rest, or the least
    #: motion that keeps out of a walker's way); its rules measure the speed against it
    give_way: Vec | None = None


@dataclass(frozen=True)
class SafetyEvent:
    """One thing to show on the prompt and write to the flight log."""

    level: str  # "info" | "warning" | "error"
    message: str


@dataclass(frozen=True)
class Decision:
    """What the drone does this tick: ``action`` (one of ACTIONS), ``state`` (the
    Telemetry.safety word), ``reason`` (one line, "" when all is well), the ``events``
    new this tick, and for "stop-streaming" the autopilot's own ``failsafe``."""

    action: str
    state: str
    reason: str = ""
    events: tuple[SafetyEvent, ...] = ()
    failsafe: str = ""


@dataclass(frozen=True)
class SupervisorState:
    """The supervisor's memory of one drone (start with ``SupervisorState()``).

    ``state``: "ok" | "no-mocap" (on the ground) | "hold" | "landing" | "link-lost";
    ``reason`` why; ``last_good`` the clock time (s) of the latest good pose;
    ``fresh_since`` since when the mocap has been good again while holding; the rest
    detects frozen poses, times failures and remembers one-shot warnings.
    """

    state: str = "ok"
    reason: str = ""
    since: float = 0.0
    last_good: float | None = None
    fresh_since: float | None = None
    last_bytes: tuple | None = None
    last_pose_t: float | None = None
    repeats: int = 0
    repeat_since: float | None = None
    failing_since: float | None = None
    link_lost_at: float | None = None
    battery_warned: bool = False
    #: the first tick's time (s), and whether "no fresh mocap" was said on the ground
    started: float | None = None
    no_mocap_said: bool = False
    #: divergence: since when (s) each error has been above its bound, and its value then
    #: (m, rad); None while within it
    yaw_since: float | None = None
    yaw_at: float = 0.0
    track_since: float | None = None
    track_at: float = 0.0
    #: the drone's speed (m/s) when braking began
    brake_speed: float = 0.0


_PX4_OBL_ACTIONS = {0: "Position", 1: "Altitude", 2: "Stabilized", 3: "Return", 4: "Land", 5: "Hold",
                    6: "Terminate", 7: "Disarm"}


def link_loss_failsafe(autopilot: str, params: Mapping[str, float] | None = None) -> str:
    """What the autopilot does by itself once our setpoints stop (TECHNICAL_NOTES 7.2,
    7.2a, 7.3, 7.3a), with its parameter values when known, else the documented defaults."""
    p = dict(params or {})
    if autopilot == "ardupilot":
        from groundstation.drivers.ardupilot import GCS_FAILSAFE_ACTIONS  # the table's home: the dialect
        guid = p.get("GUID_TIMEOUT", 3.0)
        gcs = p.get("FS_GCS_TIMEOUT", 5.0)
        return (f"ArduPilot GUIDED_NOGPS: {guid:g} s (GUID_TIMEOUT) after the last attitude target it "
                "levels at its current yaw with zero climb rate (holds altitude, not position: drifts); "
                f"after {gcs:g} s (FS_GCS_TIMEOUT) without our heartbeat its GCS failsafe acts if "
                "FS_GCS_ENABLE is set" + (f" (FS_GCS_ENABLE {int(p['FS_GCS_ENABLE'])}: "
                                          f"{GCS_FAILSAFE_ACTIONS.get(int(p['FS_GCS_ENABLE']), 'an unknown action')})"
                                          if "FS_GCS_ENABLE" in p else ""))
    if autopilot == "px4":
        loss = p.get("COM_OF_LOSS_T", 1.0)
        act = int(p.get("COM_OBL_RC_ACT", 0))
        name = _PX4_OBL_ACTIONS.get(act, f"action {act}")
        text = (f"PX4 OFFBOARD: {loss:g} s (COM_OF_LOSS_T) after the last setpoint the offboard-loss "
                f"failsafe runs COM_OBL_RC_ACT {act} ({name})")
        if act in (0, 1, 2):
            text += ("; without manual control it falls back to NAV_RCL_ACT (default Return: climbs "
                     "to ~10 m, returns, lands, disarms)")
        return text
    return "unknown autopilot: its own setpoint-loss failsafe decides what happens"


def _pose_bytes(pose: Pose) -> tuple:
    return tuple(float(v) for v in pose.position) + tuple(float(v) for v in pose.orientation)


def _finite_pose(pose: Pose | None) -> bool:
    return pose is not None and all(math.isfinite(v) for v in _pose_bytes(pose))


def _watch_pose(s: SupervisorState, i: SupervisorInputs, cfg: SafetyConfig, t: float
                ) -> tuple[SupervisorState, bool, str]:
    """Update the frozen-pose counter and the time of the last good pose.

    Returns (state, good, why not good). A new frame (a new pose time) with exactly the
    previous frame's bytes is a repeat; frozen_frames in a row while airborne = frozen,
    lost since the first repeat."""
    pose = i.pose
    if i.mocap_age is None:
        return s, False, "no mocap of the drone"
    if not i.pose_valid:
        return s, False, "the tracker marks the drone's pose invalid"
    if pose is not None and not _finite_pose(pose):
        return replace(s, repeats=0, repeat_since=None, last_bytes=None), False, "the drone's pose is NaN"
    if pose is not None and pose.t != s.last_pose_t:
        b = _pose_bytes(pose)
        if i.airborne and b == s.last_bytes:
            s = replace(s, repeats=s.repeats + 1,
                        repeat_since=s.repeat_since if s.repeats else t - i.mocap_age)
        else:
            s = replace(s, repeats=0, repeat_since=None)
        s = replace(s, last_bytes=b, last_pose_t=pose.t)
    if s.repeats + 1 >= cfg.frozen_frames and s.repeat_since is not None:
        lg = s.repeat_since if s.last_good is None else min(s.last_good, s.repeat_since)
        return replace(s, last_good=lg), False, f"the drone's pose is frozen ({s.repeats + 1} identical frames)"
    good_t = t - i.mocap_age
    return replace(s, last_good=good_t), True, ""


def _enter(s: SupervisorState, state: str, reason: str, t: float, events: list[SafetyEvent],
           level: str, message: str) -> SupervisorState:
    if s.state != state or s.reason != reason:
        events.append(SafetyEvent(level, message))
        # any change of state restarts the divergence watch: it times only flying ticks
        s = replace(s, state=state, reason=reason, since=t, yaw_since=None, track_since=None)
    return s


def _errors(i: SupervisorInputs) -> tuple[float | None, float | None]:
    """(heading error (rad) from the setpoint's course, distance (m) from the setpoint),
    None where not known."""
    yaw = track = None
    if i.pose is not None and i.course is not None and math.isfinite(i.course):
        h = i.pose.heading
        if math.isfinite(h):
            yaw = abs(_wrap(h - i.course))
    if i.position is not None and i.setpoint is not None:
        d = math.dist(i.position, i.setpoint)
        if math.isfinite(d):
            track = d
    return yaw, track


def _above(since: float | None, at: float, err: float | None, bound: float, t: float
           ) -> tuple[float | None, float]:
    """The divergence timer of one error: (since when above ``bound``, its value then)."""
    if err is None or err <= bound:
        return None, 0.0
    return (t, err) if since is None else (since, at)


def _describe_errors(yaw: float | None, track: float | None) -> str:
    parts = []
    if yaw is not None:
        parts.append(f"heading {math.degrees(yaw):.0f} deg off the setpoint's course")
    if track is not None:
        parts.append(f"{track:.2f} m from the setpoint")
    return ", ".join(parts) or "errors unknown"


def _watch_drone(s: SupervisorState, i: SupervisorInputs, t: float, cfg: SafetyConfig,
                 arena: ArenaConfig | None, ev: list[SafetyEvent]) -> tuple[SupervisorState, Decision | None]:
    """The braking-path and divergence rules for an airborne drone with good mocap: the
    new state, and a Decision when they override the controller (None: they do not)."""
    radius = arena.actor_radius if arena is not None else 0.0
    conflict = None
    speed = math.inf
    if i.velocity is not None and i.position is not None:
        speed = math.sqrt(sum(v * v for v in i.velocity))
        conflict = brake_conflict(i.position, i.velocity, i.actors, cfg, arena, radius, i.actor_velocities)
    yaw, track = _errors(i)
    yaw_bound = math.radians(cfg.divergence_yaw_deg)
    if conflict is not None and track is not None and track < cfg.brake_track_error and s.state != "brake":
        conflict = None  # on its plan: the navigator brakes for this, earlier and gentler

    if s.state == "brake":
        held = t - s.since
        if i.give_way is not None and i.velocity is not None:
            # giving way to a walker is what the brake asks: not a failure to slow
            speed = math.sqrt(sum((i.velocity[k] - i.give_way[k]) ** 2 for k in range(3)))
        if s.reason == "divergence":
            within = ((yaw is None or yaw <= yaw_bound) and (track is None or track <= cfg.divergence_distance)
                      and not i.response_fault)
            if within and conflict is None:
                ev.append(SafetyEvent("info", f"back within bounds after {held:.2f} s of braking "
                                      f"({_describe_errors(yaw, track)}): flying on"))
                s = replace(s, state="ok", reason="", since=t, yaw_since=None, track_since=None)
                return s, None
            if held >= 2.0 * cfg.brake_reaction and speed > s.brake_speed + cfg.brake_release_speed:
                s = _enter(s, "landing", "divergence", t, ev, "error",
                           f"braking is not slowing the diverging drone ({s.brake_speed:.2f} -> {speed:.2f} m/s "
                           f"in {held:.2f} s; {_describe_errors(yaw, track)}): landing")
                return s, Decision("land", "landing", "the controller diverged", tuple(ev))
            if held >= cfg.divergence_recover:
                s = _enter(s, "landing", "divergence", t, ev, "error",
                           f"still diverging {held:.1f} s after braking ({_describe_errors(yaw, track)}; bounds "
                           f"{cfg.divergence_yaw_deg:g} deg, {cfg.divergence_distance:.2f} m"
                           + (f"; {i.response_fault}" if i.response_fault else "") + "): landing")
                return s, Decision("land", "landing", "the controller diverged", tuple(ev))
            return s, Decision("brake", "brake", "the controller diverged", tuple(ev))
        if conflict is None and speed < cfg.brake_release_speed:
            ev.append(SafetyEvent("info", f"braked to {speed:.2f} m/s in {held:.2f} s, the path is clear: flying on"))
            s = replace(s, state="ok", reason="", since=t, yaw_since=None, track_since=None)
            return s, None
        if held >= 2.0 * cfg.brake_reaction and speed > s.brake_speed + cfg.brake_release_speed:
            # the brake is not braking (a plant whose attitude is not what it is asked,
            # e.g. a mirrored heading): level and down by the autopilot's own landing
            s = _enter(s, "landing", "brake", t, ev, "error",
                       f"braking is not slowing the drone ({s.brake_speed:.2f} -> {speed:.2f} m/s in {held:.2f} s): "
                       "landing")
            return s, Decision("land", "landing", "braking did not slow the drone", tuple(ev))
        if held >= cfg.brake_land_timeout:
            why = conflict.message(radius) if conflict is not None else "the path is clear"
            s = _enter(s, "landing", "brake", t, ev, "error",
                       f"still braking after {held:.1f} s at {speed:.2f} m/s (limit {cfg.brake_land_timeout:g} s; "
                       f"{why}): landing")
            return s, Decision("land", "landing", "braking did not stop the drone", tuple(ev))
        return s, Decision("brake", "brake", s.reason, tuple(ev))

    if i.response_fault:
        # the plant does not answer as modelled: every correction of the controller may push
        # the wrong way; brake (through the learned response), land unless it recovers
        msg = (f"diverging: {i.response_fault}: braking to a stop through the measured response; "
               f"lands unless back within bounds in {cfg.divergence_recover:g} s")
        s = _enter(s, "brake", "divergence", t, ev, "error", msg)
        s = replace(s, brake_speed=speed)
        return s, Decision("brake", "brake", "the drone does not answer as modelled", tuple(ev))

    if conflict is not None:
        s = _enter(s, "brake", "brake", t, ev, "warning", conflict.message(radius))
        s = replace(s, brake_speed=speed)
        return s, Decision("brake", "brake", conflict.message(radius), tuple(ev))

    if s.state != "ok":
        return s, None
    ys, ya = _above(s.yaw_since, s.yaw_at, yaw, yaw_bound, t)
    ts, ta = _above(s.track_since, s.track_at, track, cfg.divergence_distance, t)
    s = replace(s, yaw_since=ys, yaw_at=ya, track_since=ts, track_at=ta)
    why = []
    if ys is not None and t - ys >= cfg.divergence_time and yaw > ya + GROWTH_EPS_RAD:
        why.append(f"heading {math.degrees(yaw):.0f} deg off the setpoint's course (bound "
                   f"{cfg.divergence_yaw_deg:g} deg; {math.degrees(ya):.0f} deg {t - ys:.1f} s ago)")
    if ts is not None and t - ts >= cfg.divergence_time and track > ta + GROWTH_EPS_M:
        why.append(f"{track:.2f} m from the setpoint and growing (bound {cfg.divergence_distance:.2f} m; "
                   f"{ta:.2f} m {t - ts:.1f} s ago)")
    if why:
        msg = (f"diverging: {'; '.join(why)}: braking to a stop, level; lands unless back within bounds "
               f"in {cfg.divergence_recover:g} s")
        s = _enter(s, "brake", "divergence", t, ev, "error", msg)
        s = replace(s, brake_speed=speed)
        return s, Decision("brake", "brake", "the controller diverged", tuple(ev))
    return s, None


#: s: a drone the mocap has not yet seen since the station started is not reported missing
#: before this (its first frames are on their way; take-off is refused all the same)
NEVER_SEEN_GRACE_S = 2.0


def supervise(state: SupervisorState, inputs: SupervisorInputs, t: float,
              cfg: SafetyConfig = SafetyConfig(), arena: ArenaConfig | None = None
              ) -> tuple[SupervisorState, Decision]:
    """One tick of the safety supervisor for one drone at time ``t`` (s).

    Priority: link lost, then latched landing, battery, geofence, mocap loss, planner or
    controller failure. Events come once, on each change of state or reason."""
    s, i = state, inputs
    ev: list[SafetyEvent] = []
    if s.started is None:
        s = replace(s, started=t)
    s, good, why = _watch_pose(s, i, cfg, t)
    lost_for = math.inf if s.last_good is None else max(0.0, t - s.last_good)
    if good and lost_for > cfg.mocap_hold_timeout:
        why = f"the drone's mocap is {lost_for:.2f} s old"

    if not i.airborne:
        # on the ground: no hold or landing to fly, only what take-off needs
        if not i.link_ok:
            s = _enter(s, "link-lost", "link", t, ev, "error", "autopilot link lost (on the ground)")
            return s, Decision("stop-streaming", s.state, "autopilot link lost", tuple(ev),
                               link_loss_failsafe(i.autopilot, i.autopilot_params))
        if s.state == "landing" and i.armed:
            return s, Decision("land", "landing", s.reason, tuple(ev))  # down, not yet disarmed
        if s.state in ("landing", "hold", "link-lost"):
            ev.append(SafetyEvent("info", f"safety: on the ground, {s.state} cleared"))
        s = replace(s, failing_since=None, link_lost_at=None, fresh_since=None)
        fresh = good and lost_for <= cfg.takeoff_mocap_max_age
        new = "ok" if fresh else "no-mocap"
        if fresh:
            s = replace(s, no_mocap_said=False)
        elif not s.no_mocap_said and not (s.last_good is None and t - s.started < NEVER_SEEN_GRACE_S):
            # said once; not while a station that just started waits for the mocap's first frames
            ev.append(SafetyEvent("warning", f"no fresh mocap of the drone ({why}): "
                                  "take-off refused until it is back"))
            s = replace(s, no_mocap_said=True)
        if s.state != new:
            s = replace(s, state=new, reason="", since=t)
        return s, Decision("fly", s.state, "" if fresh else why, tuple(ev))

    # link
    if not i.link_ok:
        failsafe = link_loss_failsafe(i.autopilot, i.autopilot_params)
        if s.state != "link-lost":
            s = replace(s, link_lost_at=t)
        s = _enter(s, "link-lost", "link", t, ev, "error",
                   f"autopilot link lost: streaming stopped; {failsafe}")
        return s, Decision("stop-streaming", "link-lost", "autopilot link lost", tuple(ev), failsafe)
    if s.link_lost_at is not None:
        gone = t - s.link_lost_at
        s = replace(s, link_lost_at=None)
        s = _enter(s, "landing", "link-back", t, ev, "warning",
                   f"autopilot link back after {gone:.1f} s while airborne: landing "
                   "(its own failsafe may have changed mode)")

    if s.state == "landing":
        return s, Decision("land", "landing", s.reason, tuple(ev))

    # battery
    if i.battery is not None and math.isfinite(i.battery):
        if i.battery <= cfg.low_battery:
            s = _enter(s, "landing", "battery", t, ev, "error",
                       f"battery {i.battery:.0%} at or below {cfg.low_battery:.0%}: landing")
            return s, Decision("land", "landing", "low battery", tuple(ev))
        if i.battery <= cfg.battery_warning and not s.battery_warned:
            ev.append(SafetyEvent("warning", f"battery {i.battery:.0%}: lands by itself at {cfg.low_battery:.0%}"))
            s = replace(s, battery_warned=True)

    # geofence
    if arena is not None and i.position is not None and all(math.isfinite(v) for v in i.position):
        excess, wall = geofence_excess(arena, i.position)
        if excess > cfg.geofence_tolerance:
            x, y, z = i.position
            s = _enter(s, "landing", "geofence", t, ev, "error",
                       f"drone at ({x:.2f}, {y:.2f}, {z:.2f}) m is {excess:.2f} m past the geofence ({wall}; "
                       f"tolerance {cfg.geofence_tolerance:.2f} m): landing")
            return s, Decision("land", "landing", "outside the geofence", tuple(ev))

    # mocap
    if lost_for > cfg.mocap_land_timeout:
        s = _enter(s, "landing", "mocap", t, ev, "error",
                   f"drone mocap lost for {lost_for:.2f} s (limit {cfg.mocap_land_timeout:g} s): landing")
        return s, Decision("land", "landing", f"mocap lost: {why}", tuple(ev))
    if lost_for > cfg.mocap_hold_timeout:
        s = replace(s, fresh_since=None)
        s = _enter(s, "hold", "mocap", t, ev, "warning",
                   f"drone mocap lost ({why}): holding level, zero climb; "
                   f"lands after {cfg.mocap_land_timeout:g} s")
        return s, Decision("hold", "hold", f"mocap lost: {why}", tuple(ev))
    if s.state == "hold" and s.reason == "mocap":
        fresh_since = s.fresh_since if s.fresh_since is not None else t
        s = replace(s, fresh_since=fresh_since)
        if t - fresh_since < cfg.mocap_resume:
            return s, Decision("hold", "hold", "mocap back, waiting for it to stay", tuple(ev))
        ev.append(SafetyEvent("info", f"drone mocap back after {t - s.since:.2f} s of hold: flying on"))
        s = replace(s, state="ok", reason="", since=t, fresh_since=None)

    # the drone itself: its braking path, and whether it follows its setpoint at all
    s, decision = _watch_drone(s, i, t, cfg, arena, ev)
    if decision is not None:
        return s, decision

    # planner / controller
    if i.failure:
        since = s.failing_since if s.failing_since is not None else t
        s = replace(s, failing_since=since)
        if t - since >= cfg.failure_land_timeout:
            s = _enter(s, "landing", "failure", t, ev, "error",
                       f"planner/controller failing for {t - since:.1f} s: landing ({i.failure})")
            return s, Decision("land", "landing", i.failure, tuple(ev))
        s = _enter(s, "hold", "failure", t, ev, "error",
                   f"planner/controller failed: holding level, zero climb ({i.failure})")
        return s, Decision("hold", "hold", i.failure, tuple(ev))
    if s.failing_since is not None:
        ev.append(SafetyEvent("info", f"planner/controller working again after {t - s.failing_since:.2f} s"))
        s = replace(s, failing_since=None)

    if s.state != "ok":
        s = replace(s, state="ok", reason="", since=t)
    return s, Decision("fly", "ok", "", tuple(ev))


def may_take_off(state: SupervisorState, inputs: SupervisorInputs, t: float,
                 cfg: SafetyConfig = SafetyConfig(), arena: ArenaConfig | None = None) -> str | None:
    """Why the drone may not take off now (one line), or None when it may: it needs the
    link, fresh good mocap of itself (at most takeoff_mocap_max_age old), to stand inside
    the geofence of ``arena`` (within geofence_tolerance, the landing rule's own: a drone
    it would land at once, or one whose pose is referenced wrongly, stays on the ground),
    enough battery, a working planner and no landing in progress. The runtime asks this
    before any mode change or arming."""
    i = inputs
    if not i.link_ok:
        return "take-off refused: the autopilot link is down"
    if state.state == "landing":
        return f"take-off refused: landing in progress ({state.reason})"
    if i.mocap_age is None:
        return "take-off refused: no mocap of the drone (is its rigid body tracked and named?)"
    if not i.pose_valid or (i.pose is not None and not _finite_pose(i.pose)):
        return "take-off refused: the drone's mocap pose is invalid"
    if i.mocap_age > cfg.takeoff_mocap_max_age:
        return (f"take-off refused: the drone's mocap is {i.mocap_age:.2f} s old "
                f"(needs at most {cfg.takeoff_mocap_max_age:g} s)")
    if state.repeats + 1 >= cfg.frozen_frames:
        return "take-off refused: the drone's mocap pose is frozen"
    where = i.position if i.position is not None else (i.pose.position if i.pose is not None else None)
    if arena is not None and where is not None:
        excess, wall = geofence_excess(arena, where)
        if excess > cfg.geofence_tolerance:
            return ("take-off refused: the drone at ({:.2f}, {:.2f}, {:.2f}) m is {:.2f} m past the geofence "
                    "({}; tolerance {:.2f} m)".format(*where, excess, wall, cfg.geofence_tolerance))
    if i.battery is not None and i.battery < cfg.takeoff_min_battery:
        return f"take-off refused: battery {i.battery:.0%} below {cfg.takeoff_min_battery:.0%}"
    if i.failure:
        return f"take-off refused: {i.failure}"
    return None
