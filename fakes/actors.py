"""Scripted actors: people walking polylines, pure functions of time.

An :class:`ActorScript` walks its waypoints at ``speed`` (m/s), pausing ``pauses[i]`` s
at waypoint i, optionally looping; it faces where it walks (or a fixed heading), turning
at most ``turn_rate`` rad/s, and at the end turns to ``final_heading``. ``actor_pose(script,
t)`` gives the eye point (``eye_height`` m above the floor) in world ENU at time t (s).
Scenarios (``config/scenarios.toml``) are read with :func:`load_scenarios`; their paths are
waypoints, a :func:`rounded_rectangle`, and/or a :func:`circle` walked after them.
"""

from __future__ import annotations

import bisect
import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Mapping

from groundstation.config import ConfigError, defaults_dir, number
from groundstation.frames import wrap_pi
from groundstation.types import Pose

Vec2 = tuple[float, float]


@dataclass(frozen=True)
class ActorScript:
    """A walk: waypoints (m, ENU floor), speed (m/s), pauses (s) per waypoint, headings (rad)."""

    name: str
    waypoints: tuple[Vec2, ...]
    speed: float = 1.0
    pauses: tuple[float, ...] = ()
    loop: bool = False
    heading: float | None = None  # None: face where they walk
    final_heading: float | None = None
    turn_rate: float = math.radians(180.0)  # rad/s
    eye_height: float = 1.6  # m
    start_delay: float = 0.0  # s standing at the first waypoint before walking
    #: m/s^2 a walk between stops starts and ends with (a person does not reach 1.5 m/s in
    #: one step); None: the speed changes at once, as the paper's scripted actors
    accel: float | None = None
    #: an actor who turns towards a drone and walks at it (:class:`Chase`; the fake world
    #: flies it, fakes/world.py): the tests' adversarial walker
    chase: "Chase | None" = None
    _plan: "_Plan" = field(default=None, init=False, repr=False, compare=False)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if not self.waypoints:
            raise ValueError(f"actor {self.name}: needs at least one waypoint")
        if self.speed <= 0 or self.turn_rate <= 0:
            raise ValueError(f"actor {self.name}: speed and turn_rate must be positive")
        if self.accel is not None and not self.accel > 0:
            raise ValueError(f"actor {self.name}: accel must be positive")
        object.__setattr__(self, "_plan", _Plan.build(self))


@dataclass(frozen=True)
class Chase:
    """From ``after`` (s) on, for ``duration`` (s), the actor leaves their script, turns
    towards the drone whose mocap body is ``body`` (at the script's ``turn_rate``) and walks
    at it at ``speed`` (m/s) up to ``stop_at`` (m, horizontal) from it; then stands there,
    facing it. Only a world that knows where the drone is can play it (fakes/world.py);
    :func:`actor_pose` plays the script alone."""

    body: str
    after: float
    duration: float
    speed: float
    stop_at: float = 0.0

    def __post_init__(self) -> None:
        if not (self.after >= 0.0 and self.duration > 0.0 and self.speed > 0.0 and self.stop_at >= 0.0):
            raise ValueError(f"chase of {self.body}: after >= 0, duration and speed > 0, stop_at >= 0")


class Chaser:
    """The pose source of an actor with a :class:`Chase`: ``target()`` gives the drone's
    position (m) when asked. Stateful (it integrates the walk), so poses are asked in time
    order (a NatNet server's frames are)."""

    def __init__(self, script: ActorScript, target: "Callable[[], tuple[float, float, float]]") -> None:
        assert script.chase is not None
        self.script, self.target = script, target
        self._t: float | None = None
        self._xy: Vec2 = (0.0, 0.0)
        self._h = 0.0

    def __call__(self, t: float) -> Pose:
        s, c = self.script, self.script.chase
        if t <= c.after:
            return actor_pose(s, t)
        if self._t is None:
            p = actor_pose(s, c.after)
            self._t, self._xy, self._h = c.after, (p.position[0], p.position[1]), p.heading
        end = min(t, c.after + c.duration)
        if end > self._t:
            dt = end - self._t
            tx, ty, _ = self.target()
            dx, dy = tx - self._xy[0], ty - self._xy[1]
            d = math.hypot(dx, dy)
            if d > 1e-9:
                self._h = _chase(self._h, math.atan2(dy, dx), s.turn_rate * dt)
                # walks along the way it faces (a person turns, then walks), never past stop_at
                step = min(c.speed * dt, max(0.0, d - c.stop_at)) * max(0.0, math.cos(wrap_pi(math.atan2(dy, dx) - self._h)))
                self._xy = (self._xy[0] + step * math.cos(self._h), self._xy[1] + step * math.sin(self._h))
            self._t = end
        return Pose.from_heading(t, (self._xy[0], self._xy[1], s.eye_height), self._h)


@dataclass(frozen=True)
class _Seg:
    t0: float
    t1: float
    p0: Vec2
    p1: Vec2


class _Plan:
    """Piecewise-linear position segments and heading events, built once per script."""

    def __init__(self, segs, period, head0, events):
        self.segs, self.period, self.head0, self.events = segs, period, head0, events
        self.starts = [s.t0 for s in segs]
        self.event_t = [e[0] for e in events]

    @staticmethod
    def build(s: ActorScript) -> "_Plan":
        pts = [tuple(map(float, p)) for p in s.waypoints]
        pauses = list(s.pauses) + [0.0] * (len(pts) - len(s.pauses))
        segs: list[_Seg] = []
        t = 0.0
        if s.start_delay > 0:
            segs.append(_Seg(0.0, s.start_delay, pts[0], pts[0]))
            t = s.start_delay
        order = list(range(len(pts)))
        if s.loop and len(pts) > 1:
            order.append(0)
        walk_dirs: list[tuple[float, float]] = []  # (time the leg starts, heading)
        for k, i in enumerate(order):
            if pauses[i] > 0 and not (s.loop and k == len(order) - 1 and k > 0):
                segs.append(_Seg(t, t + pauses[i], pts[i], pts[i]))
                t += pauses[i]
            if k + 1 < len(order):
                a, b = pts[i], pts[order[k + 1]]
                d = math.hypot(b[0] - a[0], b[1] - a[1])
                if d > 0:
                    walk_dirs.append((t, math.atan2(b[1] - a[1], b[0] - a[0])))
                    segs.append(_Seg(t, t + d / s.speed, a, b))
                    t += d / s.speed
        if not segs:
            segs.append(_Seg(0.0, 0.0, pts[0], pts[0]))
        period = t if s.loop and t > 0 else 0.0
        # heading targets: (time, target); the heading turns toward the target at turn_rate
        if s.heading is not None:
            head0 = s.heading
            targets = []
        else:
            head0 = walk_dirs[0][1] if walk_dirs else (s.final_heading or 0.0)
            targets = list(walk_dirs)
        if s.final_heading is not None and not s.loop:
            targets.append((t, s.final_heading))
        # heading at each event (rate-limited chase), so heading(t) is a lookup plus one step
        events = []  # (time, heading at that time, new target)
        h, tgt, te = head0, head0, 0.0
        reps = 3 if period else 1  # enough laps to settle a periodic chase
        for lap in range(reps):
            for (tt, target) in targets:
                tt = tt + lap * period
                h = _chase(h, tgt, s.turn_rate * (tt - te))
                tgt, te = target, tt
                events.append((tt, h, tgt))
        plan = _Plan(segs, period, head0, events)
        if s.accel is not None:
            plan.warp = _Warp.of(segs, s.speed, s.accel, period)
        return plan

    warp: "_Warp | None" = None

    def position(self, t: float) -> Vec2:
        if self.warp is not None:
            t = self.warp.old(t)
        if self.period:
            t = t % self.period
        i = max(0, bisect.bisect_right(self.starts, t) - 1)
        sg = self.segs[i]
        if t >= sg.t1 or sg.t1 <= sg.t0:
            return sg.p1 if t >= sg.t1 else sg.p0
        u = (t - sg.t0) / (sg.t1 - sg.t0)
        return (sg.p0[0] + u * (sg.p1[0] - sg.p0[0]), sg.p0[1] + u * (sg.p1[1] - sg.p0[1]))

    def heading(self, t: float, rate: float) -> float:
        if self.warp is not None:
            t = self.warp.old(t)
        if self.period and t > self.period:
            # laps after the first two repeat the second one (the chase has settled by then)
            lap = int(t // self.period)
            if lap >= 2:
                t = t - (lap - 1) * self.period
        i = bisect.bisect_right(self.event_t, t) - 1
        if i < 0:
            return wrap_pi(self.head0)
        te, h, tgt = self.events[i]
        return wrap_pi(_chase(h, tgt, rate * (t - te)))


class _Warp:
    """Time with accelerations: each walk between stops (consecutive moving segments at
    ``speed``) starts from rest and ends at rest at ``accel``, taking longer; everything
    after it later by as much. ``old(t)`` is the time of the instant-speed plan whose pose
    the actor has at ``t`` (s)."""

    def __init__(self, pieces: list[tuple[float, float, float, float, float]], period: float,
                 old_period: float, speed: float, accel: float) -> None:
        self.pieces = pieces  # (new t0, new t1, old t0, old t1, run length m; 0 = a stop)
        self.starts = [p[0] for p in pieces]
        self.period, self.old_period, self.v, self.a = period, old_period, speed, accel

    @staticmethod
    def of(segs: list["_Seg"], speed: float, accel: float, period: float) -> "_Warp":
        runs: list[list[float]] = []  # [old t0, old t1, moving?]
        for sg in segs:
            moving = sg.p0 != sg.p1
            if runs and runs[-1][2] == moving and abs(runs[-1][1] - sg.t0) < 1e-12:
                runs[-1][1] = sg.t1
            else:
                runs.append([sg.t0, sg.t1, moving])
        pieces, t = [], 0.0
        for o0, o1, moving in runs:
            if not moving:
                pieces.append((t, t + (o1 - o0), o0, o1, 0.0))
                t += o1 - o0
                continue
            length = speed * (o1 - o0)
            ramp = speed * speed / accel  # m to reach speed and to stop again
            dur = length / speed + speed / accel if length >= ramp else 2.0 * math.sqrt(length / accel)
            pieces.append((t, t + dur, o0, o1, length))
            t += dur
        return _Warp(pieces, t if period else 0.0, period, speed, accel)

    def _distance(self, tau: float, length: float) -> float:
        v, a = self.v, self.a
        if length < v * v / a:  # a triangle: never at full speed
            half = math.sqrt(length / a)
            return 0.5 * a * tau * tau if tau <= half else length - 0.5 * a * (2 * half - tau) ** 2
        t_ramp = v / a
        total = length / v + t_ramp
        if tau <= t_ramp:
            return 0.5 * a * tau * tau
        if tau >= total - t_ramp:
            return length - 0.5 * a * (total - tau) ** 2
        return 0.5 * v * t_ramp + v * (tau - t_ramp)

    def old(self, t: float) -> float:
        lap = 0.0
        if self.period:
            lap, t = t // self.period, t % self.period
        i = max(0, bisect.bisect_right(self.starts, t) - 1)
        n0, n1, o0, o1, length = self.pieces[i]
        if t >= n1:
            old = o1 + (t - n1)  # past the end of the plan: standing where it ends
        elif length == 0.0:
            old = o0 + (t - n0)
        else:
            old = o0 + self._distance(t - n0, length) / self.v
        return lap * self.old_period + old


def _chase(h: float, target: float, step: float) -> float:
    d = wrap_pi(target - h)
    if abs(d) <= step:
        return target
    return h + math.copysign(step, d)


def actor_pose(script: ActorScript, t: float) -> Pose:
    """The actor's eye point and facing at time t (s): world ENU, level, heading in rad."""
    x, y = script._plan.position(t)
    return Pose.from_heading(t, (x, y, script.eye_height), script._plan.heading(t, script.turn_rate))


def rounded_rectangle(center: Vec2, size: Vec2, radius: float, per_corner: int = 6) -> list[Vec2]:
    """Waypoints of a rectangle (m) with arcs of ``radius`` at the corners, counter-clockwise,
    starting at the first arc of the (+x, -y) corner. Corner k's middle is index k*per_corner
    + per_corner // 2."""
    cx, cy = center
    hx, hy = size[0] / 2 - radius, size[1] / 2 - radius
    if hx < 0 or hy < 0:
        raise ValueError("corner_radius larger than half the rectangle")
    pts = []
    centers = [(cx + hx, cy - hy, -math.pi / 2), (cx + hx, cy + hy, 0.0), (cx - hx, cy + hy, math.pi / 2),
               (cx - hx, cy - hy, math.pi)]
    for (ax, ay, a0) in centers:
        for j in range(per_corner + 1):
            a = a0 + (math.pi / 2) * j / per_corner
            pts.append((ax + radius * math.cos(a), ay + radius * math.sin(a)))
    return pts


def circle(center: Vec2, radius: float, start_deg: float = 0.0, laps: float = 1.0, per_deg: float = 5.0,
           clockwise: bool = False) -> list[Vec2]:
    """Waypoints of ``laps`` turns (m) around ``center`` at ``radius``, from the bearing
    ``start_deg`` (deg CCW from +x), counter-clockwise unless ``clockwise``, a vertex every
    ``per_deg`` degrees or a little less (the last one lands on the end bearing); a whole
    number of laps ends where it started."""
    if radius <= 0 or laps <= 0 or per_deg <= 0:
        raise ValueError("radius, laps and per_deg must be positive")
    cx, cy = center
    sweep = 360.0 * laps
    n = max(1, math.ceil(sweep / per_deg - 1e-9))
    sign = -1.0 if clockwise else 1.0
    pts = []
    for k in range(n + 1):
        a = math.radians(start_deg + sign * sweep * k / n)
        pts.append((cx + radius * math.cos(a), cy + radius * math.sin(a)))
    return pts


# --- scenarios --------------------------------------------------------------------


@dataclass(frozen=True)
class DroneStart:
    """Where a scenario's drone waits: ``home`` (x, y) on the floor (m, ENU), ``heading``
    (rad, CCW from +x), its mocap ``body`` name and the SITL ``autopilot`` personality."""

    name: str
    body: str
    autopilot: str = "ardupilot"
    home: Vec2 = (-3.0, -2.0)
    heading: float = 0.0


@dataclass(frozen=True)
class Scenario:
    """A scene: scripted ``actors``, the ``drones`` that film it, and a default ``script``
    (the operator's lines, groundstation/operator.py) that flies it."""

    name: str
    description: str
    actors: Mapping[str, ActorScript]
    drones: Mapping[str, DroneStart] = field(default_factory=dict)
    script: str = ""

    def sources(self) -> dict:
        """name -> callable(t) -> Pose, for :class:`fakes.natnet.NatNetServer`."""
        return {n: (lambda t, s=s: actor_pose(s, t)) for n, s in self.actors.items()}


_num = number  # one home for config number checks: groundstation.config


def _actor(name: str, t: Mapping, where: str) -> tuple[ActorScript, str | None]:
    known = {"waypoints", "rounded_rectangle", "circle", "speed", "pause_s", "pauses", "loop", "heading_deg",
             "final_heading_deg", "face", "turn_rate_deg", "eye_height", "start_delay", "accel", "chase"}
    for key in t:
        if key not in known:
            raise ConfigError(f"{where}: unknown key {key!r} (known: {', '.join(sorted(known))})")
    pauses: list[float] = []
    if "rounded_rectangle" in t:
        rr = t["rounded_rectangle"]
        w = f"{where}.rounded_rectangle"
        per = 6
        try:
            pts = rounded_rectangle(tuple(rr.get("center", (0.0, 0.0))), tuple(rr["size"]),
                                    _num(rr.get("corner_radius", 0.5), f"{w}.corner_radius", True), per)
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"{w}: {exc}") from None
        pauses = [0.0] * len(pts)
        for k in rr.get("pause_corners", []):
            pauses[(int(k) % 4) * (per + 1) + per // 2] = _num(rr.get("pause_s", 2.0), f"{w}.pause_s")
    elif "waypoints" in t:
        try:
            pts = [(float(p[0]), float(p[1])) for p in t["waypoints"]]
        except (TypeError, ValueError, IndexError):
            raise ConfigError(f"{where}.waypoints: must be a list of [x, y] in metres") from None
        if not pts:
            raise ConfigError(f"{where}.waypoints: needs at least one point")
    elif "circle" not in t:
        raise ConfigError(f"{where}: needs waypoints, rounded_rectangle or circle")
    else:
        pts = []
    if "circle" in t:  # appended after the waypoints (or the rounded rectangle): walk there, then round
        c = t["circle"]
        w = f"{where}.circle"
        if not isinstance(c, Mapping):
            raise ConfigError(f"{w}: expected {{ center = [x, y], radius = r, ... }}")
        unknown = set(c) - {"center", "radius", "start_deg", "laps", "per_deg", "clockwise"}
        if unknown:
            raise ConfigError(f"{w}: unknown key {sorted(unknown)[0]!r} "
                              "(known: center, radius, start_deg, laps, per_deg, clockwise)")
        if "radius" not in c:
            raise ConfigError(f"{w}: missing key 'radius'")
        center = c.get("center", [0.0, 0.0])
        if not isinstance(center, list) or len(center) != 2:
            raise ConfigError(f"{w}.center: expected [x, y] in metres, got {center!r}")
        clockwise = c.get("clockwise", False)
        if not isinstance(clockwise, bool):
            raise ConfigError(f"{w}.clockwise: expected true or false, got {clockwise!r}")
        ring = circle((_num(center[0], f"{w}.center[0]"), _num(center[1], f"{w}.center[1]")),
                      _num(c["radius"], f"{w}.radius", True), _num(c.get("start_deg", 0.0), f"{w}.start_deg"),
                      _num(c.get("laps", 1.0), f"{w}.laps", True),
                      _num(c.get("per_deg", 5.0), f"{w}.per_deg", True), clockwise)
        if pts and math.hypot(ring[0][0] - pts[-1][0], ring[0][1] - pts[-1][1]) < 1e-9:
            ring = ring[1:]  # the walk already ends on the circle's first point
        pts = pts + ring
    if "pauses" in t:
        pauses = [_num(p, f"{where}.pauses") for p in t["pauses"]]
    deg = lambda k: math.radians(_num(t[k], f"{where}.{k}")) if k in t else None  # noqa: E731
    script = ActorScript(
        name=name, waypoints=tuple(pts), speed=_num(t.get("speed", 1.0), f"{where}.speed", True),
        pauses=tuple(pauses), loop=bool(t.get("loop", False)),
        heading=deg("heading_deg") if "heading_deg" in t else (0.0 if len(pts) == 1 else None),
        final_heading=deg("final_heading_deg"),
        turn_rate=math.radians(_num(t.get("turn_rate_deg", 180.0), f"{where}.turn_rate_deg", True)),
        eye_height=_num(t.get("eye_height", 1.6), f"{where}.eye_height", True),
        start_delay=_num(t.get("start_delay", 0.0), f"{where}.start_delay"),
        accel=_num(t["accel"], f"{where}.accel", True) if "accel" in t else None,
        chase=_chase_of(t["chase"], f"{where}.chase") if "chase" in t else None)
    face = t.get("face")
    return script, (str(face) if face is not None else None)


def _chase_of(c: object, where: str) -> Chase:
    """``chase = { body = "D1", after = 8.0, duration = 4.0, speed = 1.5, stop_at = 0.0 }``."""
    if not isinstance(c, Mapping):
        raise ConfigError(f"{where}: expected {{ body = \"D1\", after = s, duration = s, speed = m/s }}")
    unknown = set(c) - {"body", "after", "duration", "speed", "stop_at"}
    if unknown:
        raise ConfigError(f"{where}: unknown key {sorted(unknown)[0]!r} (known: after, body, duration, speed, stop_at)")
    for key in ("body", "after", "duration", "speed"):
        if key not in c:
            raise ConfigError(f"{where}: missing key {key!r}")
    if not isinstance(c["body"], str):
        raise ConfigError(f"{where}.body: expected a mocap body's name, got {c['body']!r}")
    return Chase(c["body"], _num(c["after"], f"{where}.after"), _num(c["duration"], f"{where}.duration", True),
                 _num(c["speed"], f"{where}.speed", True), _num(c.get("stop_at", 0.0), f"{where}.stop_at"))


def _drones(sname: str, table: object) -> dict[str, DroneStart]:
    """``[NAME.drones.D1] body, autopilot, home = [x, y], heading_deg``; default one drone D1."""
    if table is None:
        return {"D1": DroneStart("D1", "drone1")}
    if not isinstance(table, Mapping) or not table:
        raise ConfigError(f"scenarios.toml: {sname}.drones: expected [{sname}.drones.NAME] tables")
    out = {}
    for i, (name, t) in enumerate(table.items()):
        where = f"scenarios.toml: {sname}.drones.{name}"
        if not isinstance(t, Mapping):
            raise ConfigError(f"{where}: expected a table")
        unknown = set(t) - {"body", "autopilot", "home", "heading_deg"}
        if unknown:
            raise ConfigError(f"{where}: unknown key {sorted(unknown)[0]!r} (known: body, autopilot, home, heading_deg)")
        autopilot = str(t.get("autopilot", "ardupilot"))
        if autopilot not in ("ardupilot", "px4"):
            raise ConfigError(f"{where}.autopilot: expected 'ardupilot' or 'px4', got {autopilot!r}")
        home = t.get("home", [-3.0, -2.0 + 2.0 * i])
        if not isinstance(home, list) or len(home) != 2:
            raise ConfigError(f"{where}.home: expected [x, y] in metres, got {home!r}")
        out[name] = DroneStart(name, str(t.get("body", f"drone{i + 1}")), autopilot,
                               (_num(home[0], f"{where}.home[0]"), _num(home[1], f"{where}.home[1]")),
                               math.radians(_num(t.get("heading_deg", 0.0), f"{where}.heading_deg")))
    return out


def _script(sname: str, text: object) -> str:
    if not isinstance(text, str):
        raise ConfigError(f"scenarios.toml: {sname}.script: expected a string of script lines")
    return text


def scenarios_from_raw(raw: Mapping) -> dict[str, Scenario]:
    """Every scenario of a parsed scenarios.toml; ``face = "B"`` turns to B's final spot."""
    out = {}
    for sname, st in raw.items():
        if sname == "random":
            continue  # the draw of random scenes (fakes/scenes.py), not a scene
        if not isinstance(st, Mapping) or not isinstance(st.get("actors"), Mapping):
            raise ConfigError(f"scenarios.toml: {sname}: needs an [{sname}.actors.NAME] table")
        built = {}
        faces = {}
        for aname, at in st["actors"].items():
            built[aname], faces[aname] = _actor(aname, at, f"scenarios.toml: {sname}.actors.{aname}")
        for aname, other in faces.items():
            if other is None:
                continue
            if other not in built:
                raise ConfigError(f"scenarios.toml: {sname}.actors.{aname}.face: no actor {other!r}")
            a, b = built[aname].waypoints[-1], built[other].waypoints[-1]
            s = built[aname]
            built[aname] = replace(s, final_heading=math.atan2(b[1] - a[1], b[0] - a[0]))
        out[sname] = Scenario(sname, str(st.get("description", "")), built, _drones(sname, st.get("drones")),
                              _script(sname, st.get("script", "")))
    return out


def _raw_scenarios(user_dir: str | Path | None) -> dict:
    from groundstation.config import _merge
    entry = defaults_dir().joinpath("scenarios.toml")
    try:
        raw = tomllib.loads(entry.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"defaults/scenarios.toml: {exc}") from None
    if user_dir is not None:
        path = Path(user_dir) / "scenarios.toml"
        if path.exists():
            try:
                raw = _merge(raw, tomllib.loads(path.read_text(encoding="utf-8")))
            except tomllib.TOMLDecodeError as exc:
                raise ConfigError(f"{path}: {exc}") from None
    return raw


def load_scenarios(user_dir: str | Path | None = None) -> dict[str, Scenario]:
    """The shipped scenarios.toml, with a user folder's file of the same name on top."""
    return scenarios_from_raw(_raw_scenarios(user_dir))


def load_scenario(name: str, user_dir: str | Path | None = None) -> Scenario:
    """A scenario of scenarios.toml by name, or ``random:SEED``: a scene drawn in the
    arena of ``arena.toml`` as ``[random]`` says (fakes/scenes.py)."""
    from groundstation.fakes.scenes import CHASE_PREFIX, chase_scene, random_scene, scene_draw_from_table, seed_of
    seed = seed_of(name)
    if seed is not None:
        from groundstation.config import load_config
        draw = scene_draw_from_table(_raw_scenarios(user_dir).get("random"))
        return random_scene(seed, load_config(user_dir).arena, draw)
    seed = seed_of(name, CHASE_PREFIX)
    if seed is not None:
        from groundstation.config import load_config
        from groundstation.navigator import load_navigator_config
        draw = scene_draw_from_table(_raw_scenarios(user_dir).get("random"))
        nav = load_navigator_config(user_dir)
        return chase_scene(seed, load_config(user_dir).arena, draw, escape_speed=nav.escape_speed,
                           actor_speed=nav.actor_speed)
    all_ = load_scenarios(user_dir)
    if name not in all_:
        raise ConfigError(f"scenarios.toml: no scenario {name!r} (known: {', '.join(sorted(all_))}, "
                          "or random:SEED, chase:SEED)")
    return all_[name]
