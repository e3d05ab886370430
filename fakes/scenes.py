"""Random scenes: ``groundstation sim --scenario random:SEED``, the scene benchmark and the tests.

A director trains on scenes nobody tuned the station for, and the tests fly the same ones:
one to three actors standing or walking (0.3-1.5 m/s: loops, lines walked back and forth,
circles, rounded rectangles) anywhere in the room up to ``wall_margin`` from the walls, the
drone on the floor at a random corner, and shots drawn from the PSL vocabulary (every size,
one or two subjects, a profile, a vertical angle and screen positions or the director's
defaults). The draw is a pure function of the seed and the arena (Python's
:class:`random.Random`, the same on every machine).

A draw whose actors do not fit the room (two of them within ``min_apart`` of each other, an
actor walking over the drone's pad, a path past the walls) is drawn again from the next
sub-seed, and the scene's description says how often and why. ``[random]`` of
``scenarios.toml`` sets the draw (:class:`SceneDraw`); a user folder's file overrides it.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, fields
from typing import Mapping

from groundstation.config import ArenaConfig, ConfigError, number
from groundstation.fakes.actors import ActorScript, DroneStart, Scenario, actor_pose, circle, rounded_rectangle

PREFIX = "random:"
#: ``chase:SEED``: the scene ``random:SEED`` with one actor who turns on the drone
CHASE_PREFIX = "chase:"

#: the vocabulary, as the PSL grammar spells it (groundstation/psl/psl.lark); sizes weighted
#: towards the ones a director uses most
SIZES = (("CU", 1), ("MCU", 2), ("MS", 3), ("MLS", 2), ("FS", 2), ("LS", 1), ("ECU", 0.3), ("BCU", 0.3),
         ("ELS", 0.3))
PROFILES = ("front", "34left", "left", "34backleft", "back", "34backright", "right", "34right")
ANGLES = ("high angle", "low angle", "eye-level")
SCREEN_X = ("screenleft", "screencenter", "screenright")
SCREEN_Y = ("screentop", "screenmiddle", "screenbottom")


@dataclass(frozen=True)
class SceneDraw:
    """``[random]`` of ``scenarios.toml``: what a random scene draws from (m, m/s, s)."""

    actors_min: int = 1
    actors_max: int = 3
    speed_min: float = 0.3
    speed_max: float = 1.5
    #: the share of actors that walk (the others stand, facing anywhere)
    walking: float = 0.6
    shots: int = 2
    #: how long each shot is given before the next line (its transition and a hold)
    hold_s: float = 25.0
    #: how close to the walls actors stand and walk (m): a person's half width
    wall_margin: float = 0.3
    #: actors never come closer than this to each other (m)
    min_apart: float = 0.7
    #: the drone's pad: this far from the two walls of its corner (m); no actor comes
    #: within the safety radius plus ``pad_clearance`` of it
    corner_inset: float = 1.0
    pad_clearance: float = 0.5
    #: "ardupilot", "px4", or "any" (drawn)
    autopilot: str = "ardupilot"
    attempts: int = 200


def scene_draw_from_table(table: Mapping | None) -> SceneDraw:
    """A :class:`SceneDraw` from ``[random]``; unknown keys and bad values are one-line errors."""
    where = "scenarios.toml: random"
    if table is None:
        return SceneDraw()
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where}: must be a table")
    known = {f.name: f for f in fields(SceneDraw)}
    kwargs: dict = {}
    for key, value in table.items():
        if key not in known:
            raise ConfigError(f"{where}: unknown key {key!r} (known: {', '.join(sorted(known))})")
        if key == "autopilot":
            if value not in ("ardupilot", "px4", "any"):
                raise ConfigError(f"{where}.autopilot: expected 'ardupilot', 'px4' or 'any', got {value!r}")
            kwargs[key] = value
        elif key in ("actors_min", "actors_max", "shots", "attempts"):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"{where}.{key}: must be a positive whole number, got {value!r}")
            kwargs[key] = value
        else:
            kwargs[key] = number(value, f"{where}.{key}", positive=key not in ("walking", "pad_clearance"))
            if kwargs[key] < 0:
                raise ConfigError(f"{where}.{key}: must not be negative, got {value!r}")
    draw = SceneDraw(**kwargs)
    if draw.actors_min > draw.actors_max:
        raise ConfigError(f"{where}: actors_min {draw.actors_min} is above actors_max {draw.actors_max}")
    if draw.speed_min > draw.speed_max:
        raise ConfigError(f"{where}: speed_min {draw.speed_min} is above speed_max {draw.speed_max}")
    if draw.walking > 1.0:
        raise ConfigError(f"{where}.walking: a share in [0, 1], got {draw.walking}")
    return draw


def seed_of(name: str, prefix: str = PREFIX) -> int | None:
    """The seed of a ``random:SEED`` (or ``chase:SEED``, ``prefix``) scenario name (None:
    not such a scene); a seed that is not a whole number is a one-line error."""
    if not name.startswith(prefix):
        return None
    text = name[len(prefix):].strip()
    try:
        seed = int(text)
    except ValueError:
        raise ConfigError(f"scenario {name!r}: the seed of a random scene must be a whole number "
                          f"({prefix}SEED, e.g. {prefix}7), got {text!r}") from None
    if seed < 0:
        raise ConfigError(f"scenario {name!r}: the seed must not be negative")
    return seed


# --------------------------------------------------------------------------- drawing


def _room(arena: ArenaConfig, margin: float) -> tuple[float, float, float, float]:
    hx, hy = arena.size[0] / 2.0 - margin, arena.size[1] / 2.0 - margin
    return -hx, hx, -hy, hy


def _point(rng: random.Random, box: tuple[float, float, float, float]) -> tuple[float, float]:
    return (round(rng.uniform(box[0], box[1]), 2), round(rng.uniform(box[2], box[3]), 2))


def _walk(rng: random.Random, name: str, box: tuple[float, float, float, float], speed: float,
          duration: float) -> tuple[ActorScript, str]:
    """One walking actor: a path of one of four kinds inside ``box`` at ``speed``."""
    x0, x1, y0, y1 = box
    kind = rng.choice(("loop", "line", "circle", "rectangle"))
    pauses: tuple[float, ...] = ()
    loop = True
    if kind == "loop":
        pts = [_point(rng, box) for _ in range(rng.randint(3, 5))]
        pauses = tuple(rng.choice((0.0, 0.0, 1.0, 2.0)) for _ in pts)
        said = f"walks a loop of {len(pts)} points"
    elif kind == "line":
        pts = [_point(rng, box), _point(rng, box)]
        pauses = tuple(rng.choice((0.0, 1.0, 2.0)) for _ in pts)
        said = f"walks back and forth between ({pts[0][0]:.2f}, {pts[0][1]:.2f}) and ({pts[1][0]:.2f}, {pts[1][1]:.2f})"
    elif kind == "circle":
        r = round(rng.uniform(0.8, min(2.0, 0.5 * (x1 - x0), 0.5 * (y1 - y0))), 2)
        c = (round(rng.uniform(x0 + r, x1 - r), 2), round(rng.uniform(y0 + r, y1 - r), 2))
        clockwise = rng.random() < 0.5
        pts = circle(c, r, rng.uniform(0.0, 360.0), max(1.0, duration * speed / (2 * math.pi * r) + 1.0), 10.0,
                     clockwise)
        loop = False
        said = f"walks circles of {r:.2f} m round ({c[0]:.2f}, {c[1]:.2f}) {'clockwise' if clockwise else 'anticlockwise'}"
    else:
        w = round(rng.uniform(1.5, min(5.0, x1 - x0)), 2)
        h = round(rng.uniform(1.0, min(3.5, y1 - y0)), 2)
        c = (round(rng.uniform(x0 + w / 2, x1 - w / 2), 2), round(rng.uniform(y0 + h / 2, y1 - h / 2), 2))
        pts = rounded_rectangle(c, (w, h), 0.4)
        said = f"walks a {w:.1f} x {h:.1f} m rectangle round ({c[0]:.2f}, {c[1]:.2f})"
    delay = round(rng.choice((0.0, 0.0, rng.uniform(0.0, 15.0))), 1)
    accel = rng.choice((None, 1.0))
    script = ActorScript(name, tuple(pts), speed=round(speed, 2), pauses=pauses, loop=loop,
                         start_delay=delay, accel=accel)
    said += f" at {speed:.2f} m/s" + (f", setting off at {delay:.1f} s" if delay else "")
    return script, said


def _stand(rng: random.Random, name: str, box: tuple[float, float, float, float]) -> tuple[ActorScript, str]:
    p = _point(rng, box)
    heading = round(rng.uniform(-180.0, 180.0))
    return (ActorScript(name, (p,), heading=math.radians(heading)),
            f"stands at ({p[0]:.2f}, {p[1]:.2f}) facing {heading:+d} deg")


def _sentence(rng: random.Random, names: list[str]) -> str:
    """A shot of the vocabulary: one subject, or two when there are two actors or more."""
    size = rng.choices([s for s, _ in SIZES], [w for _, w in SIZES])[0]
    angle = rng.choice(ANGLES) + " " if rng.random() < 0.3 else ""
    if len(names) >= 2 and rng.random() < 0.4:
        a, b = rng.sample(names, 2)
        if rng.random() < 0.5:
            left, right = ("screenleft", "screenright") if rng.random() < 0.5 else ("screenright", "screenleft")
            return f"{angle}{size} on {a} {left} and {b} {right}"
        return f"{angle}{size} on {a} and {b}"
    a = rng.choice(names)
    words = [f"{angle}{size} on {a}"]
    if rng.random() < 0.7:
        words.append(rng.choice(PROFILES))
    if rng.random() < 0.5:
        words.append(rng.choice(SCREEN_X))
        if rng.random() < 0.3:
            words.append(rng.choice(SCREEN_Y))
    return " ".join(words)


def _fits(actors: Mapping[str, ActorScript], pad: tuple[float, float], arena: ArenaConfig, draw: SceneDraw,
          duration: float) -> str | None:
    """Why these actors do not fit the room with the drone's pad (None: they fit)."""
    x0, x1, y0, y1 = _room(arena, draw.wall_margin - 1e-6)
    keep = arena.actor_radius + draw.pad_clearance
    names = list(actors)
    steps = int(duration / 0.1) + 1
    for k in range(steps):
        t = 0.1 * k
        where = {n: actor_pose(s, t).position for n, s in actors.items()}
        for n, p in where.items():
            if not (x0 <= p[0] <= x1 and y0 <= p[1] <= y1):
                return f"{n} walks past the walls at {t:.1f} s"
            if math.hypot(p[0] - pad[0], p[1] - pad[1]) < keep:
                return f"{n} walks over the drone's pad at {t:.1f} s"
        for i, a in enumerate(names):
            for b in names[i + 1:]:
                pa, pb = where[a], where[b]
                if math.hypot(pa[0] - pb[0], pa[1] - pb[1]) < draw.min_apart:
                    return f"{a} and {b} come within {draw.min_apart:.1f} m of each other at {t:.1f} s"
    return None


def random_scene(seed: int, arena: ArenaConfig, draw: SceneDraw | None = None) -> Scenario:
    """The scene ``random:SEED`` in ``arena`` (module docstring). A draw that does not fit is
    drawn again (said in the description); none fitting in ``draw.attempts`` is a
    :class:`ConfigError`."""
    draw = draw or SceneDraw()
    duration = 3.0 + 6.0 + draw.shots * draw.hold_s + 6.0  # take-off, the shots, the landing
    box = _room(arena, draw.wall_margin)
    if box[0] >= box[1] or box[2] >= box[3]:
        raise ConfigError(f"random:{seed}: the room ({arena.size[0]:g} x {arena.size[1]:g} m) has no floor "
                          f"{draw.wall_margin:g} m from its walls for the actors")
    cx, cy = arena.size[0] / 2.0 - draw.corner_inset, arena.size[1] / 2.0 - draw.corner_inset
    why: list[str] = []
    # how many actors is the scene's own (a redraw that dropped crowded ones would make
    # three-actor scenes rare); where they are and walk is drawn again
    count = random.Random(f"{seed}").randint(draw.actors_min, draw.actors_max)
    for attempt in range(draw.attempts):
        rng = random.Random(f"{seed}:{attempt}")
        names = [chr(ord("A") + i) for i in range(count)]
        actors: dict[str, ActorScript] = {}
        said: dict[str, str] = {}
        for n in names:
            if rng.random() < draw.walking:
                speed = rng.uniform(draw.speed_min, draw.speed_max)
                actors[n], said[n] = _walk(rng, n, box, speed, duration)
            else:
                actors[n], said[n] = _stand(rng, n, box)
        sx, sy = rng.choice((-1.0, 1.0)), rng.choice((-1.0, 1.0))
        pad = (sx * cx, sy * cy)
        heading = rng.uniform(-180.0, 180.0)
        autopilot = draw.autopilot if draw.autopilot != "any" else rng.choice(("ardupilot", "px4"))
        shots = [_sentence(rng, names) for _ in range(draw.shots)]
        bad = _fits(actors, pad, arena, draw, duration)
        if bad is not None:
            why.append(bad)
            continue
        lines = ["takeoff 1.6", "wait 3s"]
        for s in shots:
            lines += [s, f"wait {draw.hold_s:g}s"]
        lines += ["land", "wait 6s"]  # the navigator's descent to min_height, then LAND
        text = "; ".join(f"{n} {said[n]}" for n in names)
        text += f"; the drone ({autopilot}) at ({pad[0]:.1f}, {pad[1]:.1f}) facing {heading:+.0f} deg"
        text += "; shots: " + " | ".join(shots)
        if why:
            text += f" (drawn {len(why) + 1} times: {why[0]}" + (f", and {len(why) - 1} more" if len(why) > 1 else "") + ")"
        drone = DroneStart("D1", "drone1", autopilot, pad, math.radians(heading))
        return Scenario(f"{PREFIX}{seed}", text, actors, {"D1": drone}, "\n".join(lines) + "\n")
    raise ConfigError(f"random:{seed}: no draw of {draw.actors_min}-{draw.actors_max} actors fits the "
                      f"{arena.size[0]:g} x {arena.size[1]:g} m room in {draw.attempts} attempts "
                      f"(last: {why[-1]})")


def chase_scene(seed: int, arena: ArenaConfig, draw: SceneDraw | None = None, *, escape_speed: float = 2.0,
                actor_speed: float = 0.8, body: str = "drone1") -> Scenario:
    """``chase:SEED``: the scene ``random:SEED`` in which the first shot's subject, at a
    moment drawn anywhere from the take-off to the last shot, turns towards the drone
    (mocap ``body``) and walks at it for 2-8 s (fakes/actors.py :class:`Chase`): a walker
    at their walking speed, drawn again up to the navigator's ``escape_speed`` (m/s); a
    standing actor setting off at up to ``actor_speed`` (m/s), the most the navigator
    keeps a reserve for. The tests' adversarial walker (the drone's every state: taking
    off, holding, in a transition, on a held or moving shot, landing)."""
    from dataclasses import replace
    from groundstation.fakes.actors import Chase
    draw = draw or SceneDraw()
    base = random_scene(seed, arena, draw)
    rng = random.Random(f"{CHASE_PREFIX}{seed}")
    first = base.script.splitlines()[2]  # takeoff, wait, the first shot
    words = first.split()
    who = words[words.index("on") + 1] if "on" in words and words[words.index("on") + 1] in base.actors \
        else sorted(base.actors)[0]
    script = base.actors[who]
    walking = len(script.waypoints) > 1
    speed = round(rng.uniform(0.3, escape_speed if walking else actor_speed), 2)
    end = 3.0 + 6.0 + draw.shots * draw.hold_s
    after = round(rng.uniform(2.0, max(2.5, end - 4.0)), 1)
    duration = round(rng.uniform(2.0, 8.0), 1)
    chaser = replace(script, speed=speed if walking else script.speed, chase=Chase(body, after, duration, speed))
    said = (f"; {who} {'walking' if walking else 'standing'} turns on the drone at {after:.1f} s and walks at it "
            f"for {duration:.1f} s at {speed:.2f} m/s")
    return replace(base, name=f"{CHASE_PREFIX}{seed}", description=base.description + said,
                   actors={**base.actors, who: chaser})


# --------------------------------------------------------------------------- the verdict


def verdict(summary: Mapping, picture: bool = True, closest_landing: bool = True) -> list[str]:
    """Why a flown scene fails (empty: it passes), from ``sim``'s summary: the station
    landed a drone by itself, a drone came inside the safety radius (flying; and with
    ``closest_landing`` while it landed) or left the arena (the safety), and with
    ``picture`` the subjects were in frame on less than 98 % of the held ticks, a sentence
    was refused, or a shot flown got no steady figure (its transition never ended)."""
    out = []
    for t, drone, what, why in summary.get("interventions", []):
        if what == "land":
            out.append(f"landed by the station at {t:.1f} s ({drone}: {why})")
    radius = summary.get("safety_radius_m", 1.0)
    closest = summary.get("min_actor_distance_m")
    if closest is not None and closest < radius:
        out.append(f"inside the safety radius: {closest:.2f} m from an actor's eye (radius {radius:.2f} m)")
    landing = summary.get("min_actor_distance_landing_m")
    if closest_landing and landing is not None and landing < radius:
        out.append(f"inside the safety radius while landing: {landing:.2f} m from an actor's eye (the "
                   f"autopilot's landing gives way to no one)")
    if summary.get("left_arena"):
        out.append("left the arena")
    if not picture:
        return out
    ratio = summary.get("in_frame_ratio_steady")
    if ratio is not None and ratio < 0.98:
        out.append(f"subjects in frame on {ratio:.1%} of the held ticks")
    for r in summary.get("replies", []):
        if not r.get("ok"):
            out.append(f"refused: {r.get('line')!r}: {r.get('message')}")
    for shot in summary.get("shots", []):
        if shot.get("ticks") and shot.get("framing_error_rms_steady") is None:
            out.append(f"no steady figure for {shot.get('sentence')!r} ({shot.get('ticks')} ticks, none held)")
    return out
