"""The navigator: steering behaviours from the planner's moving goal to a safe setpoint
(paper, section 4.3; Reynolds 1999; TECHNICAL_NOTES 5).

The paper's four-stage loop, once per tick, as a pure function of the previous
:class:`NavigatorState` and time:

1. velocities: the goal's from its finite difference (low-passed, ``goal_velocity_tau``);
   the actors' from the tracker (``WorldState.velocities``);
2. the goal: the planner's :class:`CameraGoal` for now;
3. steering: *arrive* at the goal pursued ``lookahead`` ahead (speed min(max_speed,
   sqrt(2 a_b d), max_speed d / slowing_radius) plus the goal's velocity as
   feed-forward), then, with priority over it, *avoid* every actor, static obstacle and
   geofence wall: a barrier on the velocity towards each of them, at most the u
   with u dt + u^2 / (2 a_b) = h for a gap h to its boundary, so the drone can always
   brake in time (a_b = ``brake_fraction`` x ``max_accel``; the rest is reserve for several
   barriers at once). The desired velocity is projected (Dykstra's alternating
   projections) onto the barriers, the speed limit and the velocities reachable within
   ``max_accel`` this tick. When that has no answer within ``max_speed`` (an actor
   walking towards the drone faster than it: the barrier asks for more than ``max_speed``
   along its normal), the projection is made again within ``escape_speed``: following
   the goal never flies faster than ``max_speed``, fleeing a walker may. Before the
   projection, another drone in the way adds a :func:`sidestep` to the desired velocity
   (reciprocal avoidance, ORCA's convention: each of the two passes to its own right), or
   two drones swapping places head-on would brake face to face and wait for ever;
4. the setpoint: position, velocity and course (where the camera must look: the goal's
   yaw, corrected for how far the drone lags behind the goal so the subjects stay where
   the goal put them).

The state is the reference the controller tracks (a point mass that obeys the limits),
seeded by :func:`initial_state` from the tracker; re-seed it after a cut or a landing.
A gap h never crosses zero: the displacement towards a boundary is at most h (the
distance to a convex obstacle grows at least as fast as its normal component), and
speed and acceleration never exceed their limits (the speed limit is ``max_speed``, or
up to ``escape_speed`` while a barrier needs more to keep clear of a walking actor).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Callable, Collection, Mapping

from groundstation.config import ArenaConfig, ConfigError, load_raw, number
from groundstation.framing import vec
from groundstation.safety import flight_bounds
from groundstation.types import CameraGoal, NavSetpoint, Vec3, WorldState

_ZERO: Vec3 = (0.0, 0.0, 0.0)


# ---------------------------------------------------------------------------
# Configuration
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Box:
    """A static obstacle: an axis-aligned box, low and high corners (m, world ENU)."""

    low: Vec3
    high: Vec3


@dataclass(frozen=True)
class NavigatorConfig:
    """``[navigator]`` of ``config/planner.toml`` (m, s, m/s, m/s^2)."""

    max_speed: float = 1.0
    max_accel: float = 1.5
    brake_fraction: float = 0.5
    slowing_radius: float = 1.0
    lookahead: float = 0.5
    goal_velocity_tau: float = 0.2
    clearance_margin: float = 0.05
    tracking_margin: float = 0.25
    max_dt: float = 0.2
    actor_speed: float = 0.8
    escape_speed: float = 2.0
    #: m/s^2: the acceleration a flight from an actor may use when max_accel cannot keep
    #: clear (an actor setting off at the drone faster than actor_speed); within the
    #: controller's tilt limit (20 deg: 3.6 m/s^2)
    escape_accel: float = 3.0
    min_separation: float = 1.5
    sidestep_speed: float = 0.5
    sidestep_range: float = 1.5
    #: s between the setpoint and the drone's braking at a wall (the tick, the link, the
    #: attitude loop: the supervisor's brake_reaction): a wall is approached no faster than
    #: the setpoint can stop at it after that long, so the drone's own braking path ends
    #: inside the geofence, not past it
    fence_reaction: float = 0.25
    obstacles: tuple[Box, ...] = ()

    @property
    def brake_accel(self) -> float:
        return self.brake_fraction * self.max_accel

    @property
    def keep_out(self) -> float:
        """What the setpoint keeps beyond an actor's radius or a box (m): the margin, and
        the drone's tracking error about its setpoint, so the drone itself stays out."""
        return self.clearance_margin + self.tracking_margin


def nav_bounds(arena: ArenaConfig, cfg: NavigatorConfig) -> tuple[Vec3, Vec3]:
    """The volume the setpoints stay in (m): the flight volume (safety.flight_bounds: the
    geofence, above arena.min_height). Its walls are approached no faster than a setpoint
    can stop at them after ``fence_reaction`` (:func:`barriers`): the geofence is a hard
    limit of motion, not a line the supervisor lands the drone at."""
    return flight_bounds(arena)


def _vec3(value, where: str) -> Vec3:
    if not isinstance(value, list) or len(value) != 3:
        raise ConfigError(f"{where}: must be [x, y, z] in metres, got {value!r}")
    return tuple(number(v, where) for v in value)  # type: ignore[return-value]


def navigator_config_from_table(table: Mapping) -> NavigatorConfig:
    """A :class:`NavigatorConfig` from the ``[navigator]`` table; unknown keys are errors."""
    where = "planner.toml: navigator"
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where}: must be a table")
    known = {f.name for f in fields(NavigatorConfig)}
    kwargs: dict = {}
    for key, value in table.items():
        if key not in known:
            raise ConfigError(f"{where}: unknown key {key!r} (known: {', '.join(sorted(known))})")
        if key == "obstacles":
            if not isinstance(value, list):
                raise ConfigError(f"{where}.obstacles: must be a list of {{ min = [x, y, z], max = [x, y, z] }}")
            boxes = []
            for i, item in enumerate(value):
                w = f"{where}.obstacles[{i}]"
                if not isinstance(item, Mapping) or set(item) != {"min", "max"}:
                    raise ConfigError(f"{w}: must be {{ min = [x, y, z], max = [x, y, z] }}, got {item!r}")
                low, high = _vec3(item["min"], f"{w}.min"), _vec3(item["max"], f"{w}.max")
                if any(low[k] > high[k] for k in range(3)):
                    raise ConfigError(f"{w}: min {list(low)} is above max {list(high)}")
                boxes.append(Box(low, high))
            kwargs[key] = tuple(boxes)
            continue
        zero_ok = key in ("clearance_margin", "tracking_margin", "actor_speed", "sidestep_speed", "fence_reaction")
        kwargs[key] = number(value, f"{where}.{key}", positive=not zero_ok)
        if zero_ok and kwargs[key] < 0:
            raise ConfigError(f"{where}.{key}: must not be negative, got {value!r}")
    cfg = NavigatorConfig(**kwargs)
    if not cfg.brake_fraction <= 1.0:
        raise ConfigError(f"{where}.brake_fraction: must be in (0, 1], got {cfg.brake_fraction}")
    if cfg.escape_speed < cfg.max_speed:
        raise ConfigError(f"{where}.escape_speed: must be at least max_speed ({cfg.max_speed}), "
                          f"got {cfg.escape_speed}")
    if cfg.escape_accel < cfg.max_accel:
        raise ConfigError(f"{where}.escape_accel: must be at least max_accel ({cfg.max_accel}), "
                          f"got {cfg.escape_accel}")
    return cfg


def load_navigator_config(user_dir: str | Path | None = None) -> NavigatorConfig:
    """The defaults of ``planner.toml`` ``[navigator]`` with the user folder's keys on top."""
    raw = load_raw(user_dir).get("planner.toml", {})
    for key in raw:
        if key not in ("planner", "navigator"):
            raise ConfigError(f"planner.toml: unknown table {key!r} (known: navigator, planner)")
    return navigator_config_from_table(raw.get("navigator", {}))


# ---------------------------------------------------------------------------
# State and output
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class NavigatorState:
    """The reference at time ``t`` (s): position (m), velocity (m/s); the last goal
    position (m) and its filtered velocity (m/s), for the goal's finite difference."""

    t: float
    position: Vec3
    velocity: Vec3 = _ZERO
    goal_position: Vec3 | None = None
    goal_velocity: Vec3 = _ZERO


@dataclass(frozen=True)
class NavOutput:
    """One tick: the setpoint, the feed-forward acceleration (m/s^2) that made it, the
    new state and what went wrong (a barrier that could not be met, a stalled loop)."""

    setpoint: NavSetpoint
    accel: Vec3
    state: NavigatorState
    warnings: tuple[str, ...] = ()


def initial_state(position: Vec3, velocity: Vec3, t: float) -> NavigatorState:
    """A state seeded from the tracker: the drone's position (m) and velocity (m/s) at t (s)."""
    return NavigatorState(float(t), tuple(map(float, position)), tuple(map(float, velocity)))  # type: ignore[arg-type]


# ---------------------------------------------------------------------------
# Vector helpers: groundstation.framing.vec, plus the two limits this module needs
# ---------------------------------------------------------------------------


def _truncate(a: Vec3, limit: float) -> Vec3:
    n = vec.norm(a)
    return a if n <= limit else vec.scale(a, limit / n)


def _ball(v: Vec3, centre: Vec3, radius: float) -> Vec3:
    return vec.add(centre, _truncate(vec.sub(v, centre), radius))


# ---------------------------------------------------------------------------
# Barriers
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Barrier:
    """Velocity constraint v . normal >= bound (m/s): ``normal`` (unit) points from the
    obstacle to the drone; ``gap`` (m) the distance to its boundary; ``name`` for warnings."""

    normal: Vec3
    bound: float
    gap: float
    name: str


def _approach_limit(gap: float, brake: float, dt: float, reaction: float = 0.0) -> float:
    """Largest speed u (m/s) towards a boundary ``gap`` m away that can still stop at it
    after this tick and ``reaction`` s more: u (dt + reaction) + u^2 / (2 a_b) = gap. Exact
    for the discrete steps (the next tick's limit is at most a_b dt lower), about
    sqrt(2 a_b gap) far away, gap / dt near."""
    gap = max(0.0, gap - 1e-6)  # a micrometre short of the boundary: rounding stays outside
    lag = dt + reaction
    return brake * (math.sqrt(lag * lag + 2.0 * gap / brake) - lag)


def actor_reserve(speed: float, cfg: NavigatorConfig) -> float:
    """Distance (m) kept on top of an actor's radius: a walking actor can turn towards the
    drone at any moment (the braking distance of its ``speed``, m/s, at the planned
    deceleration), and a still one can set off at ``cfg.actor_speed`` (matched with the
    whole ``max_accel``)."""
    return max(speed * speed / (2.0 * cfg.brake_accel), cfg.actor_speed ** 2 / (2.0 * cfg.max_accel))


def walking_reserve(world: WorldState, actors: Collection[str], cfg: NavigatorConfig) -> dict[str, float]:
    """Per walking actor, how much more (m) :func:`actor_reserve` keeps from it than from a
    still one: the planner keeps its goals out by as much (planner.goal_at ``walking``),
    or the barrier and the goal fight and the drone is pushed about (issue 14: walk-circle's
    1.5 m/s walker kept 2.8 m off while the medium shot was placed at 1.55 m)."""
    still = actor_reserve(0.0, cfg)
    out = {}
    for name in actors:
        v = world.velocities.get(name)
        if v is not None:
            extra = actor_reserve(math.hypot(v[0], v[1]), cfg) - still
            if extra > 1e-3:
                out[name] = extra
    return out


def barriers(position: Vec3, world: WorldState, actors: Collection[str], radius: float,
             arena: ArenaConfig, cfg: NavigatorConfig, dt: float, speed: float | None = None,
             drones: Mapping[str, tuple[Vec3, Vec3]] | None = None) -> list[Barrier]:
    """Every barrier near ``position``: the geofence's six walls, each actor's sphere of
    ``radius`` + ``cfg.keep_out`` (moving with the actor's tracked velocity, grown by
    :func:`actor_reserve`), each other drone's sphere of ``cfg.min_separation`` +
    ``cfg.tracking_margin`` (``drones``: name -> (position, velocity), m and m/s, moving
    with that velocity) and the static boxes. Far ones (more than a braking distance plus
    a tick away at ``speed``, m/s: the fastest this tick can fly, default ``escape_speed``)
    are left out: none of them can bind (an acute wedge's tip is farther than its sides).

    Other drones get no reserve: each drone's navigator brakes for the others as they
    move now, so between two drones the closing speed is limited by both (reciprocal);
    only an other drone's approach counts (one that moves away is not followed)."""
    brake = cfg.brake_accel
    fastest = cfg.escape_speed if speed is None else min(cfg.escape_speed, speed)
    reach = fastest ** 2 / (2.0 * brake) + 2.0 * fastest * dt + 0.1
    out: list[Barrier] = []
    lo, hi = nav_bounds(arena, cfg)
    for i in range(3):
        for sign, wall in ((1.0, lo[i]), (-1.0, hi[i])):
            gap = sign * (position[i] - wall)
            if gap < reach:
                n = [0.0, 0.0, 0.0]
                n[i] = sign
                out.append(Barrier(tuple(n), -_approach_limit(gap, brake, dt, cfg.fence_reaction),  # type: ignore[arg-type]
                                   gap, "the geofence"))
    r = radius + cfg.keep_out
    for name in actors:
        pose = world.bodies.get(name)
        if pose is None:
            continue
        d = vec.sub(position, pose.position)
        dist = vec.norm(d)
        va = world.velocities.get(name, _ZERO)
        gap = dist - r - actor_reserve(vec.norm(va), cfg)
        if gap > reach + 2.0 * vec.norm(va) * dt + vec.norm(va) * fastest / brake:
            continue
        n = vec.scale(d, 1.0 / dist) if dist > 1e-9 else (1.0, 0.0, 0.0)
        out.append(Barrier(n, vec.dot(va, n) - _approach_limit(gap, brake, dt), gap, repr(name)))
    for name, (p, vd) in (drones or {}).items():
        d = vec.sub(position, p)
        dist = vec.norm(d)
        gap = dist - cfg.min_separation - cfg.tracking_margin
        if gap > reach + 2.0 * vec.norm(vd) * dt + vec.norm(vd) * fastest / brake:
            continue
        n = vec.scale(d, 1.0 / dist) if dist > 1e-9 else (1.0, 0.0, 0.0)
        # only its approach counts: a drone that moves away (braking for us) is not
        # followed, or two drones chase each other off their shots
        out.append(Barrier(n, max(vec.dot(vd, n), 0.0) - _approach_limit(gap, brake, dt), gap, f"drone {name}"))
    for k, box in enumerate(cfg.obstacles):
        closest = tuple(min(box.high[i], max(box.low[i], position[i])) for i in range(3))
        d = vec.sub(position, closest)  # type: ignore[arg-type]
        gap = vec.norm(d) - cfg.keep_out
        if gap < reach:
            if vec.norm(d) > 1e-9:
                n = vec.scale(d, 1.0 / vec.norm(d))
            else:  # inside the box: out through the nearest face
                faces = [(position[i] - box.low[i], i, -1.0) for i in range(3)]
                faces += [(box.high[i] - position[i], i, 1.0) for i in range(3)]
                _, i, sign = min(faces)
                n = tuple(sign if j == i else 0.0 for j in range(3))  # type: ignore[assignment]
                gap = -min(faces)[0] - cfg.keep_out
            out.append(Barrier(n, -_approach_limit(gap, brake, dt), gap, f"obstacle {k}"))
    return out + _wedges(out, brake, dt)


def _wedges(found: list[Barrier], brake: float, dt: float) -> list[Barrier]:
    """A barrier at the tip of every acute wedge two barriers make (an actor near the
    floor or a wall): the drone brakes for the tip along the wedge, where braking is
    cheap; braking for each side alone would need more than the reserve as the sides
    close in. The tip is where both boundaries meet, in the plane of their normals."""
    out = []
    for i in range(len(found)):
        for j in range(i + 1, len(found)):
            a, b = found[i], found[j]
            c = vec.dot(a.normal, b.normal)
            if not -0.999999 < c < 0.0 or a.gap < 0.0 or b.gap < 0.0:
                continue
            k1 = (-a.gap + c * b.gap) / (1.0 - c * c)
            k2 = (-b.gap + c * a.gap) / (1.0 - c * c)
            tip = vec.add(vec.scale(a.normal, k1), vec.scale(b.normal, k2))  # from the drone to the tip
            d = vec.norm(tip)
            if d < 1e-9:
                continue
            n = vec.scale(tip, -1.0 / d)
            moving = max(0.0, a.bound + _approach_limit(a.gap, brake, dt),
                         b.bound + _approach_limit(b.gap, brake, dt))
            out.append(Barrier(n, moving - _approach_limit(d, brake, dt), d, f"{a.name} and {b.name}"))
    return out


def _half_space(v: Vec3, b: Barrier) -> Vec3:
    excess = vec.dot(v, b.normal) - b.bound
    return v if excess >= 0.0 else vec.sub(v, vec.scale(b.normal, excess))


def _dykstra(start: Vec3, sets, feasible, iterations: int) -> Vec3:
    """Dykstra's alternating projections of ``start`` onto the intersection of ``sets``."""
    x = start
    corrections = [_ZERO] * len(sets)
    for _ in range(iterations):
        for k, project in enumerate(sets):
            y = vec.add(x, corrections[k])
            new = project(y)
            corrections[k] = vec.sub(y, new)
            x = new
        if feasible(x):
            break
    return x


def safe_velocity(desired: Vec3, current: Vec3, found: list[Barrier], cfg: NavigatorConfig,
                  dt: float, iterations: int = 40, speed_limit: float | None = None,
                  accel_limit: float | None = None) -> tuple[Vec3, bool]:
    """The velocity nearest ``desired`` that meets every barrier, the speed limit
    (``speed_limit``, default ``cfg.max_speed``) and the acceleration limit from ``current``
    (``accel_limit``, default ``cfg.max_accel``).

    Dykstra's projections onto the intersection give a candidate that meets the limits;
    when the barriers are not met to rounding (a thin intersection converges slowly), the
    answer is the farthest point towards it (projected onto the barriers alone) from the
    velocity nearest ``current`` that meets the barriers and the speed limit (a segment
    in a convex set: bisection). Returns (velocity, met); ``met`` False when even that
    point is out of the acceleration limit's reach (then the limits are kept and the
    barriers are not).
    """
    dv = (cfg.max_accel if accel_limit is None else accel_limit) * dt
    vmax = cfg.max_speed if speed_limit is None else speed_limit
    speed = lambda v: _ball(v, _ZERO, vmax)  # noqa: E731
    accel = lambda v: _ball(v, current, dv)  # noqa: E731
    halves = [lambda v, b=b: _half_space(v, b) for b in found]

    def meets_barriers(v: Vec3, tol: float = 1e-12) -> bool:
        return all(vec.dot(v, b.normal) >= b.bound - tol for b in found)

    def meets_limits(v: Vec3, tol: float = 1e-12) -> bool:
        return vec.norm(v) <= vmax + tol and vec.norm(vec.sub(v, current)) <= dv + tol

    x = accel(speed(desired))
    if meets_barriers(x):
        return x, True
    x = _dykstra(desired, [speed, accel] + halves, lambda v: meets_barriers(v, 1e-12) and meets_limits(v, 1e-12),
                 iterations)
    x = accel(speed(x))
    if meets_barriers(x):
        return x, True
    base = _dykstra(current, [speed] + halves, lambda v: meets_barriers(v) and vec.norm(v) <= vmax + 1e-12,
                    4 * iterations)
    base = speed(base)
    if not (meets_limits(base) and meets_barriers(base)):
        return accel(speed(base)), False
    def farthest(towards: Vec3) -> tuple[Vec3, float]:
        lo, hi = 0.0, 1.0
        step = vec.sub(towards, base)
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            v = vec.add(base, vec.scale(step, mid))
            if meets_barriers(v) and meets_limits(v):
                lo = mid
            else:
                hi = mid
        return vec.add(base, vec.scale(step, lo)), lo

    v, reach = farthest(x)
    if reach < 1e-3:
        # Stuck at base: the candidate misses the barriers by Dykstra's last residue (a
        # drone in a corner: the floor, a wall and another drone). Projected onto the
        # barriers alone (a polyhedron, quick), the segment from base lies inside them and
        # only the limits cut it, instead of the residue stopping the drone where it is.
        # (Only then: it doubles the solver's cost, and a crowd of 20 drones meets this
        # fallback every tick.)
        y = _dykstra(x, halves, meets_barriers, iterations)
        if meets_barriers(y):
            v, _ = farthest(y)
    return v, True


# ---------------------------------------------------------------------------
# Reciprocal avoidance between drones
# ---------------------------------------------------------------------------


def _room(p: Vec3, r: Vec3, lo: Vec3, hi: Vec3) -> float:
    """How far (m) from ``p`` along the horizontal unit ``r`` the geofence goes on."""
    room = math.inf
    for i in (0, 1):
        if r[i] > 1e-12:
            room = min(room, (hi[i] - p[i]) / r[i])
        elif r[i] < -1e-12:
            room = min(room, (p[i] - lo[i]) / -r[i])
    return room


def sidestep(position: Vec3, velocity: Vec3, desired: Vec3, goal: Vec3,
             drones: Mapping[str, tuple[Vec3, Vec3]], found: Collection[Barrier],
             arena: ArenaConfig, cfg: NavigatorConfig) -> Vec3:
    """The lateral velocity (m/s) added to ``desired`` (m/s) so that two drones in each
    other's way pass instead of braking face to face: the barriers only brake, and two
    drones swapping places exactly head-on stopped 1.75 m apart and waited for ever.

    ORCA's convention (van den Berg et al., 2011), without its linear program: each drone
    takes half of the avoidance and both turn the same way, each to its own right in the
    horizontal plane (right of the line to the other drone), so the pair turns about its
    midpoint and they pass; the barriers then slide them round each other. ``position``
    (m) and ``velocity`` (m/s) are the drone's, ``goal`` (m) the goal's. Another drone
    (``drones``: name -> (position m, velocity m/s)) counts when it is

    - near: its barrier (``min_separation`` + ``tracking_margin`` about it) less than
      ``cfg.sidestep_range`` (m) away;
    - ahead and in the way: the line along ``desired`` runs into that sphere, and the goal
      lies beyond its centre along that line (a goal on another drone is waited for at its
      barrier, like a goal inside an actor, and one just behind it is reached round one
      side to the nearest point of the sphere: no circling round it);
    - met head-on (the relative velocity closes in and runs into the sphere) or blocking
      (its barrier in ``found`` brakes ``desired``: the drone is stopped in front of it).

    Each counts ``cfg.sidestep_speed`` x (1 - gap / sidestep_range) x (how squarely it is
    in the way: full within half the sphere's radius of the line) x (how far the goal is
    beyond it: full from the sphere's radius on), each factor at most 1, to the right of
    it; to the left when the geofence leaves no room to pass it on the right at the drone's
    height and more on the left (another drone hovering by a wall). The sum is at most
    ``cfg.sidestep_speed``; each term is perpendicular to the line to its drone (it does
    not close in on that one; the barriers keep the distance in any case). Zero when no
    drone counts (a single drone, drones not in each other's way): then the navigator is
    what it was without it. Plain floats: a few multiplications per other drone.
    """
    top = cfg.sidestep_speed
    if top <= 0.0 or not drones:
        return _ZERO
    speed = vec.norm(desired)
    if speed < 1e-6:
        return _ZERO
    u = vec.scale(desired, 1.0 / speed)
    sphere = cfg.min_separation + cfg.tracking_margin
    reach = cfg.sidestep_range
    far = (sphere + reach) ** 2
    sx = sy = 0.0
    bounds = None
    for name, (p, vd) in drones.items():
        d = (p[0] - position[0], p[1] - position[1], p[2] - position[2])
        dist2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
        if dist2 >= far or dist2 < 1e-18:
            continue  # not near (most of them: this is all they cost)
        along = vec.dot(d, u)
        if along <= 0.0:
            continue  # behind or beside the drone
        miss = math.sqrt(max(0.0, dist2 - along * along))
        if miss >= sphere:
            continue  # the way ahead passes it by
        beyond = vec.dot(vec.sub(goal, position), u) - along
        if beyond <= 0.0:
            continue  # the goal is before it, or on it: wait at its barrier
        dist = math.sqrt(dist2)
        w = vec.scale(d, 1.0 / dist)
        vr = vec.sub(velocity, vd)
        closing = vec.dot(vr, w)
        vr2 = vec.dot(vr, vr)
        head_on = closing > 1e-3 and dist2 * (vr2 - closing * closing) < sphere * sphere * vr2
        if not head_on:
            label = f"drone {name}"
            if not any(b.name == label and vec.dot(desired, b.normal) < b.bound for b in found):
                continue
        h = math.hypot(w[0], w[1])
        if h > 1e-9:
            rx, ry = w[1] / h, -w[0] / h
        else:  # straight above or below: the lower one to -x, the upper one to +x
            rx, ry = (-1.0 if w[2] > 0.0 else 1.0), 0.0
        # The side: the right, unless the geofence leaves no room there to pass it at this
        # height, and more on the left. Measured across the way to the goal, which turns
        # little while the drone slides round (across the line to the other drone it would
        # turn with the slide, and the choice flip back and forth).
        if bounds is None:
            bounds = nav_bounds(arena, cfg)
        uh = math.hypot(u[0], u[1])
        across = (u[1] / uh, -u[0] / uh, 0.0) if uh > 1e-6 else (rx, ry, 0.0)
        need = math.sqrt(max(0.0, sphere * sphere - d[2] * d[2]))
        right = _room(p, across, *bounds)
        if right < need and _room(p, (-across[0], -across[1], 0.0), *bounds) > right:
            rx, ry = -rx, -ry
        weight = (min(1.0, 1.0 - (dist - sphere) / reach) * min(1.0, 2.0 * (1.0 - miss / sphere))
                  * min(1.0, beyond / sphere))
        sx += weight * rx
        sy += weight * ry
    n = math.hypot(sx, sy)
    if n < 1e-12:
        return _ZERO
    k = top * min(1.0, n) / n
    return (sx * k, sy * k, 0.0)


def round_actors(position: Vec3, desired: Vec3, goal: Vec3, world: WorldState, actors: Collection[str],
                 radius: float, found: list[Barrier], arena: ArenaConfig, cfg: NavigatorConfig) -> Vec3:
    """The lateral velocity (m/s) that takes the drone round an actor standing in its way
    to the goal: a barrier only brakes, and a drone whose goal lay beyond an actor standing
    near a wall slid up the actor's sphere to the ceiling and stayed there (random:2).

    An actor counts when its barrier in ``found`` brakes ``desired`` and the goal lies
    beyond it along ``desired`` (a goal just behind it is reached round one side: no
    circling); the drone goes round it horizontally, to the right of the way to the goal
    unless the geofence leaves no room there at the drone's height and more on the left,
    at up to ``cfg.sidestep_speed`` (full when the actor is squarely in the way), the whole
    avoidance its own (an actor does not step aside). Zero when no actor counts."""
    top = cfg.sidestep_speed
    speed = vec.norm(desired)
    if top <= 0.0 or speed < 1e-6:
        return _ZERO
    u = vec.scale(desired, 1.0 / speed)
    uh = math.hypot(u[0], u[1])
    if uh < 1e-6:
        return _ZERO  # straight up or down: the barrier's slide is round it already
    across = (u[1] / uh, -u[0] / uh, 0.0)
    braking = {b.name for b in found if vec.dot(desired, b.normal) < b.bound - 1e-9}
    bounds = None
    sx = sy = 0.0
    for name in actors:
        if repr(name) not in braking:
            continue
        pose = world.bodies.get(name)
        if pose is None:
            continue
        p = pose.position
        d = vec.sub(p, position)
        along = vec.dot(d, u)
        sphere = radius + cfg.keep_out + actor_reserve(vec.norm(world.velocities.get(name, _ZERO)), cfg)
        miss = math.sqrt(max(0.0, vec.dot(d, d) - along * along))
        beyond = vec.dot(vec.sub(goal, position), u) - along
        if along <= 0.0 or miss >= sphere or beyond <= 0.0:
            continue
        if bounds is None:
            bounds = nav_bounds(arena, cfg)
        need = math.sqrt(max(0.0, sphere * sphere - d[2] * d[2]))
        side = across
        right = _room(p, across, *bounds)
        if right < need and _room(p, (-across[0], -across[1], 0.0), *bounds) > right:
            side = (-across[0], -across[1], 0.0)
        weight = min(1.0, 2.0 * (1.0 - miss / sphere)) * min(1.0, beyond / sphere)
        sx += weight * side[0]
        sy += weight * side[1]
    n = math.hypot(sx, sy)
    if n < 1e-12:
        return _ZERO
    k = top * min(1.0, n) / n
    return (sx * k, sy * k, 0.0)


def detour(position: Vec3, goal: Vec3, world: WorldState, actors: Collection[str], radius: float,
           arena: ArenaConfig, cfg: NavigatorConfig) -> Vec3 | None:
    """The point (m) to steer for instead of ``goal`` when an actor's keep-out (its radius,
    ``cfg.keep_out`` and :func:`actor_reserve`, at the drone's height) lies across the
    straight way to it: the tangent point round the actor's side that has room between it
    and the walls (the shorter way when both do), so the drone flies round the actor the
    way a pilot would. None when the way is clear, or when neither side has room (the
    barriers and :func:`round_actors` are all there is then).

    Why: a barrier only brakes and slides. A drone between a wall and an actor standing
    0.96 m from it, its goal on the actor's far side along the wall, slid down the
    actor's sphere into the corner of the wall and the floor and stayed there, its camera
    facing the floor, for the rest of the shot (random:23); the way round the open side
    was never taken. Horizontal: an actor is passed round, never over or under."""
    lo, hi = nav_bounds(arena, cfg)
    x2, g2 = (position[0], position[1]), (goal[0], goal[1])
    seg = (g2[0] - x2[0], g2[1] - x2[1])
    length = math.hypot(*seg)
    if length < 1e-6:
        return None
    u = (seg[0] / length, seg[1] / length)
    best = None
    for name in actors:
        pose = world.bodies.get(name)
        if pose is None:
            continue
        p = pose.position
        sphere = radius + cfg.keep_out + actor_reserve(vec.norm(world.velocities.get(name, _ZERO)), cfg)
        dz = position[2] - p[2]
        if abs(dz) >= sphere:
            continue
        r = math.sqrt(sphere * sphere - dz * dz) + 0.05
        c = (p[0] - x2[0], p[1] - x2[1])
        along = c[0] * u[0] + c[1] * u[1]
        miss = c[0] * u[1] - c[1] * u[0]
        if along <= 0.0 or along >= length or abs(miss) >= r or math.hypot(g2[0] - p[0], g2[1] - p[1]) < r:
            continue
        if best is None or along < best[0]:
            best = (along, p, r, c)
    if best is None:
        return None
    _, p, r, c = best
    dist = math.hypot(*c)
    bearing = math.atan2(-c[1], -c[0])  # from the actor to the drone
    # the tangent points round each side (on the circle where the drone is inside it)
    half = math.acos(min(1.0, r / dist)) if dist > r else 0.0
    options = []
    for sign in (1.0, -1.0):  # +1: counter-clockwise round the actor, i.e. passing it on the right
        a = bearing + sign * (half if half > 0.0 else 0.35)  # inside the circle: along it
        t = (p[0] + r * math.cos(a), p[1] + r * math.sin(a))
        # room on that side: the circle's point off the way, and the tangent point, in bounds
        side = (sign * u[1], -sign * u[0])
        far = (p[0] + side[0] * r, p[1] + side[1] * r)
        if all(lo[i] - 1e-6 <= q[i] <= hi[i] + 1e-6 for q in (t, far) for i in (0, 1)):
            around = math.hypot(t[0] - x2[0], t[1] - x2[1]) + math.hypot(g2[0] - t[0], g2[1] - t[1])
            options.append((around, t))
    if not options:
        return None
    t = min(options)[1]
    return (t[0], t[1], goal[2])


# ---------------------------------------------------------------------------
# The loop
# ---------------------------------------------------------------------------


def course_from(goal: CameraGoal, position: Vec3, world: WorldState) -> float:
    """The goal's yaw, turned by how differently the subjects bear from ``position`` than
    from the goal's position (their mean change of azimuth): the camera keeps them where
    the goal put them while the drone lags. Subjects from ``goal.framing.subjects``."""
    names = getattr(goal.framing, "subjects", ()) or ()
    turns = []
    for name in names:
        pose = world.bodies.get(name)
        if pose is None:
            continue
        p = pose.position
        dg = (p[0] - goal.position[0], p[1] - goal.position[1])
        dp = (p[0] - position[0], p[1] - position[1])
        if math.hypot(*dg) < 0.3 or math.hypot(*dp) < 0.3:
            continue
        turn = math.atan2(dp[1], dp[0]) - math.atan2(dg[1], dg[0])
        turns.append((math.cos(turn), math.sin(turn)))
    yaw = goal.yaw
    if turns:
        yaw += math.atan2(sum(s for _, s in turns), sum(c for c, _ in turns))
    return (yaw + math.pi) % (2.0 * math.pi) - math.pi


def navigate(state: NavigatorState, goal: CameraGoal, world: WorldState, t: float, cfg: NavigatorConfig,
             arena: ArenaConfig, actor_radius: float | None = None, *,
             actors: Collection[str] | None = None,
             drones: Mapping[str, tuple[Vec3, Vec3]] | None = None) -> NavOutput:
    """One tick of the navigation loop at time ``t`` (s) towards ``goal``.

    ``actor_radius`` (m; default ``arena.actor_radius``) is kept, plus
    ``cfg.keep_out``, from every body named in ``actors`` (default: the goal's
    subjects, ``goal.framing.subjects``; pass every actor's name); ``drones`` (name ->
    (position, velocity)) are the other drones, kept ``cfg.min_separation`` away and passed
    on the right when in the way (:func:`sidestep`). A tick at or before
    ``state.t`` returns the state's own setpoint; a gap longer than ``cfg.max_dt`` is
    integrated as ``cfg.max_dt`` (with a warning).
    """
    names = tuple(actors) if actors is not None else tuple(getattr(goal.framing, "subjects", ()) or ())
    return _step(state, tuple(map(float, goal.position)), lambda x: course_from(goal, x, world), world, t, cfg,
                 arena, actor_radius, names, drones)


def hold(state: NavigatorState, position: Vec3, course: float, world: WorldState, t: float,
         cfg: NavigatorConfig, arena: ArenaConfig, actor_radius: float | None = None, *,
         actors: Collection[str] = (), drones: Mapping[str, tuple[Vec3, Vec3]] | None = None) -> NavOutput:
    """One tick of a hold (or a take-off climb) at ``position`` (m), facing ``course`` (rad):
    the same arrival and the same barriers as :func:`navigate`, so a drone holding, or
    climbing, gives way to an actor who walks at it and never leaves the flight volume
    (a hold that sent its point straight to the controller let a walker walk into it)."""
    g = tuple(map(float, position))
    # a held point does not move: no goal velocity (a new hold point is no 'goal motion')
    still = replace(state, goal_position=g, goal_velocity=_ZERO)  # type: ignore[arg-type]
    return _step(still, g, lambda x: course, world, t, cfg, arena, actor_radius, tuple(actors), drones)


def give_way(found: list[Barrier], limit: float, iterations: int = 80) -> Vec3:
    """The slowest velocity (m/s, at most ``limit``) that meets every barrier: zero when
    standing still is safe, else the least motion that keeps out of the way of an actor or
    a drone closing in (what a braking drone should slow to, not a dead stop in a
    walker's path)."""
    halves = [lambda v, b=b: _half_space(v, b) for b in found]
    if all(b.bound <= 0.0 for b in found):
        return _ZERO
    v = _dykstra(_ZERO, halves, lambda v: all(vec.dot(v, b.normal) >= b.bound - 1e-9 for b in found), iterations)
    return _truncate(v, limit)


def _step(state: NavigatorState, g: Vec3, course: Callable[[Vec3], float], world: WorldState, t: float,
          cfg: NavigatorConfig, arena: ArenaConfig, actor_radius: float | None, names: tuple[str, ...],
          drones: Mapping[str, tuple[Vec3, Vec3]] | None) -> NavOutput:
    """The navigator's tick towards the point ``g`` (m): :func:`navigate` and :func:`hold`."""
    radius = arena.actor_radius if actor_radius is None else actor_radius
    dt = t - state.t
    warnings: list[str] = []
    if dt <= 0.0:
        sp = NavSetpoint(state.t, state.position, state.velocity, course(state.position))
        return NavOutput(sp, _ZERO, state, ())
    if dt > cfg.max_dt:
        warnings.append(f"{dt:.3f} s since the last tick: integrated as {cfg.max_dt:.3f} s")
        dt = cfg.max_dt
    x, v = state.position, state.velocity

    # 1. The goal's velocity, from its finite difference, low-passed.
    if state.goal_position is None:
        vg = _ZERO
    else:
        raw = vec.scale(vec.sub(g, state.goal_position), 1.0 / dt)  # type: ignore[arg-type]
        k = min(1.0, dt / cfg.goal_velocity_tau)
        vg = _truncate(vec.add(state.goal_velocity, vec.scale(vec.sub(raw, state.goal_velocity), k)), cfg.max_speed)

    # 2-3. Arrive at the goal pursued ahead, the goal's velocity as feed-forward.
    offset = vec.sub(g, x)  # type: ignore[arg-type]
    ahead = min(cfg.lookahead, vec.norm(offset) / cfg.max_speed)
    target = vec.add(g, vec.scale(vg, ahead))  # type: ignore[arg-type]
    o = vec.sub(target, x)
    d = vec.norm(o)
    speed = min(cfg.max_speed, math.sqrt(2.0 * cfg.brake_accel * d), cfg.max_speed * d / cfg.slowing_radius)
    # an actor across the way: steer for the tangent point round its open side
    via = detour(x, target, world, names, radius, arena, cfg) if names else None
    feed = vg
    if via is not None:
        o = vec.sub(via, x)
        feed = _ZERO if vec.dot(vg, o) < 0.0 else vg  # no feed-forward back into the actor
    n = vec.norm(o)
    desired = vec.add(feed, vec.scale(o, speed / n)) if n > 1e-12 and d > 1e-12 else feed
    desired = _truncate(desired, cfg.max_speed)

    # 3. Avoid, with priority: project onto the barriers and the limits.
    # no velocity this tick can be faster than the present one plus escape_accel x dt
    found = barriers(x, world, names, radius, arena, cfg, dt, vec.norm(v) + cfg.escape_accel * dt, drones)
    if drones:
        # another drone in the way: pass it on the right (both do), not brake before it
        side = sidestep(x, v, desired, g, drones, found, arena, cfg)  # type: ignore[arg-type]
        if side != _ZERO:
            # the pull into the drones' barriers first goes (one pass of projections), or
            # drones blocked by several others at once (four swapping across a circle)
            # have it cancel the sidestep and stay blocked
            labels = {f"drone {name}" for name in drones}
            for b in found:
                if b.name in labels and vec.dot(desired, b.normal) < b.bound:
                    desired = _half_space(desired, b)
            desired = _truncate(vec.add(desired, side), cfg.max_speed)
    if names:
        # an actor standing in the way to the goal: round it, not up its sphere
        side = round_actors(x, desired, g, world, names, radius, found, arena, cfg)
        if side != _ZERO:
            desired = _truncate(vec.add(desired, side), cfg.max_speed)
    v_new, met = safe_velocity(desired, v, found, cfg, dt)
    if not met and cfg.escape_speed > cfg.max_speed:
        # An actor walking at the drone faster than max_speed: flee up to escape_speed.
        v_new, met = safe_velocity(desired, v, found, cfg, dt, speed_limit=cfg.escape_speed)
    if not met and cfg.escape_accel > cfg.max_accel:
        # ... and one setting off at it faster than actor_speed (or a wall and an actor
        # closing in at once): with up to escape_accel too.
        v_new, met = safe_velocity(desired, v, found, cfg, dt, speed_limit=cfg.escape_speed,
                                   accel_limit=cfg.escape_accel)
    if not met:
        tight = sorted((b for b in found if vec.dot(v_new, b.normal) < b.bound - 1e-6), key=lambda b: b.gap)
        # a wedge's name is its two sides' ("'A' and the geofence"): each named once
        who = ", ".join(dict.fromkeys(part for b in tight for part in b.name.split(" and "))) or "the limits"
        warnings.append(f"cannot keep clear of {who} within the speed and acceleration limits")

    # 4. The setpoint, never outside the flight volume (nav_bounds): the barriers keep it in
    # to rounding, and a rounding micrometre past a wall is put back on it (the velocity is
    # left to the next tick's barrier, so no limit is broken by the correction). A setpoint
    # already outside (a drone taking off below the floor of the volume) is only kept from
    # going further out.
    x_new = vec.add(x, vec.scale(v_new, dt))
    lo, hi = nav_bounds(arena, cfg)
    if not all(lo[i] <= x_new[i] <= hi[i] for i in range(3)):
        x_new = tuple(min(max(x_new[i], min(lo[i], x[i])), max(hi[i], x[i]))  # type: ignore[assignment]
                      for i in range(3))
        if not met:
            # a wall and an actor closing in at once (the barriers could not all be met):
            # the geofence holds, and the setpoint's velocity does not point through it
            # (its feed-forward carried a drone cornered by a walker 0.3 m past the wall)
            v_new = tuple(0.0 if (x_new[i] <= lo[i] and v_new[i] < 0.0) or (x_new[i] >= hi[i] and v_new[i] > 0.0)
                          else v_new[i] for i in range(3))  # type: ignore[assignment]
    accel = vec.scale(vec.sub(v_new, v), 1.0 / dt)
    new_state = NavigatorState(t, x_new, v_new, g, vg)  # type: ignore[arg-type]
    sp = NavSetpoint(t, x_new, v_new, course(x_new))
    return NavOutput(sp, accel, new_state, tuple(warnings))
