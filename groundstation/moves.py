"""Camera moves as a camera operator means them (issue 18): each PSL movement word flown
by its own invariant, re-solved every tick on the actors' live poses.

A plain transition (planner.py) blends every property of framing space at once, so a
pan, a dolly and a track would all come out as one blend. Here each word keeps what the
word keeps and changes only what it changes:

- ``pan`` / ``tilt``: the camera stays where it stands (the drone holds position); only
  the aim turns, from where the camera looks at the move's start to the aim that puts the
  end composition's subjects on their screen positions from there. A pan turns the yaw
  (``left`` = counter-clockwise seen from above), a tilt the pitch (``up`` = looking
  higher) -- both turn the whole aim, the word says which sweep was asked. A tilt needs
  a gimbal: a fixed camera tilts only with the body, which holds level to hold position.
- ``dolly in|out`` (and ``zoom`` on a fixed lens: a dolly, said in the reply): the
  camera moves along its ray to the subject, the profile, vertical angle and screen
  position kept, the size (the distance) changing to the end composition's.
- ``track left|right`` (``dolly left|right``): the camera moves sideways keeping its
  distance, vertical angle and the subject's screen position: round a still subject an
  arc (the profile changes), beside a walking one a parallel path (the profile is
  relative to the subject's heading).
- ``crane up|down``: the vertical angle changes, the distance, profile and screen
  position kept.

The sphere moves (dolly, track, crane) work on one-subject compositions (the sphere of
the subject: TECHNICAL_NOTES 2). A two-shot's camera is fixed by its two screen positions
(the torus) and has no free distance to dolly nor angle to crane that keeps them: those
are refused, as are moves whose subject changes (pan to change the subject). A movement
whose invariant cannot hold is refused with the reason (:class:`MoveError`); one that
can hold only approximately (a pan whose end screen positions cannot all be met from
where the camera stands, a track whose end composition asks another size) is flown as
the nearest move that keeps the invariant, with a warning saying what was not flown.

Directions: profile angles are bearings from the subject, counter-clockwise (world ENU);
a camera tracking to its left circles the subject clockwise (the profile decreases).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Mapping

from groundstation.framing import vec
from groundstation.framing.camera import Camera, Orientation
from groundstation.types import Movement, MovementKind, Pose, Shot, ShotSpec, SubjectSpec, WorldState

from groundstation.config import ArenaConfig
from groundstation.planner import FramingPoint, PlannerConfig, Transition, turned

#: the words flown by an invariant (hold is the plain framing-space transition)
MOVES = ("pan", "tilt", "dolly", "track", "crane", "zoom")
SPHERE_MOVES = ("dolly", "track", "crane")


class MoveError(ValueError):
    """A movement whose invariant cannot hold: refused, with the reason."""


@dataclass(frozen=True)
class MovePlan:
    """How one movement is flown. ``kind``: the invariant flown (``pan``, ``tilt``,
    ``dolly``, ``track``, ``crane``; a zoom on a fixed lens is a ``dolly``); ``said``: the
    words as written ("zoom in"); ``spec``: the shot held once the move is done (for the
    sphere moves the start's framing with the one property changed); ``end``: the framing
    point the sphere moves end on; ``turn``: the direction angles blend in (+1 CCW, -1 CW,
    0 the short way); ``asked``: the move's amount as asked -- rad of sweep (pan: yaw,
    tilt: pitch, track: profile, crane: vertical angle) or, for a dolly, the ratio of end
    to start distance; ``notes``: what the reply should say."""

    kind: str
    said: str
    spec: ShotSpec
    end: FramingPoint | None
    turn: int
    asked: float
    notes: tuple[str, ...] = ()


def said(move: Movement) -> str:
    """The movement as written: ``"pan left"``, ``"dolly"``."""
    return move.kind.value + (f" {move.direction}" if move.direction else "")


def invariant_of(move: Movement, camera: Camera) -> str:
    """The invariant a movement word is flown by on ``camera``: a zoom on a lens without
    a zoom is a dolly, ``dolly left|right`` a track."""
    kind = move.kind.value
    if kind == "zoom":
        return "zoom" if camera.zoom_max > 1.0 else "dolly"
    if kind == "dolly" and move.direction in ("left", "right"):
        return "track"
    return kind


def sphere_spec(point: FramingPoint, spec: ShotSpec) -> ShotSpec:
    """The one-subject shot that holds ``point`` (its profile, vertical angle, size and
    screen position), with ``spec``'s timing and text: what a sphere move ends on."""
    main = spec.subjects[0]
    subject = SubjectSpec(point.subjects[0], tuple(point.screen[0]), point.profile,
                          main.profile_label, True)
    return replace(spec, subjects=(subject,), framed_height=point.framed_height, elevation=point.vertical,
                   elevation_given=True, over_shoulder=None)


def _fixed_crane(point: FramingPoint, start: FramingPoint, camera: Camera, words: str) -> FramingPoint:
    """A fixed camera's crane: its pitch is the mount's, so the vertical angle is the
    subject's screen height (camera.elevation_for_pitch); the screen y that gives the
    crane's angle, and the framed height that keeps the distance with it."""
    from groundstation.framing.camera import elevation_for_pitch
    x = point.screen[0][0]
    pitch = camera.mount.pitch

    def vertical(y: float) -> float:
        return -elevation_for_pitch(camera, (x, y), pitch)

    lo, hi = -0.95, 0.95
    if not min(vertical(lo), vertical(hi)) <= point.vertical <= max(vertical(lo), vertical(hi)):
        raise MoveError(f"{words}: the camera is fixed to the body at pitch {math.degrees(pitch):.0f} deg: at a "
                        f"vertical angle of {math.degrees(point.vertical):.0f} deg {point.subjects[0]!r} would be "
                        "outside the frame")
    rising = vertical(hi) > vertical(lo)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if (vertical(mid) < point.vertical) == rising:
            lo = mid
        else:
            hi = mid
    y = 0.5 * (lo + hi)
    ray0, ray1 = vec.norm(camera.ray(start.screen[0])), vec.norm(camera.ray((x, y)))
    return replace(point, screen=((x, y),), framed_height=start.framed_height * ray0 / ray1)


def _deg(a: float) -> str:
    return f"{math.degrees(a):.0f} deg"


def plan_aim_move(move: Movement, spec: ShotSpec, position: tuple[float, float, float], start: Orientation,
                  end: Orientation, residual: float, framed: Mapping[str, float], camera: Camera) -> MovePlan:
    """A pan or tilt from ``start`` (the camera's orientation at the move's start) to
    ``end`` (the aim at the end composition from ``position``). ``residual``: how far
    (screen units) that aim leaves the end composition's subjects from their screen
    positions; ``framed``: the framed height (m) each subject would have from there."""
    kind = move.kind.value
    if kind == "tilt" and camera.mount.is_fixed:
        raise MoveError(f"{said(move)}: this camera is fixed to the body (camera.toml mount = \"fixed\"): it "
                        "tilts only when the drone leans, and the drone holds level to hold its position; "
                        "a gimbal tilts, or 'crane up|down' changes the vertical angle")
    if not math.isfinite(residual) or residual > 1.0:
        raise MoveError(f"{said(move)}: from where the camera stands ({position[0]:.2f}, {position[1]:.2f}, "
                        f"{position[2]:.2f}) no aim puts {' and '.join(repr(s.name) for s in spec.subjects)} "
                        "in the frame as the end composition asks: move the camera there instead "
                        "(without the movement word)")
    notes = []
    if residual > 0.05:
        notes.append(f"{said(move)}: from where the camera stands the end composition's screen positions "
                     f"cannot all hold (off by {residual:.2f}): the {kind} ends on the nearest aim")
    turn = {"left": 1, "right": -1}.get(move.direction or "", 0) if kind == "pan" else 0
    sweep_yaw = turned(start.yaw, end.yaw, turn)
    sweep_pitch = end.pitch - start.pitch
    if kind == "tilt" and move.direction in ("up", "down"):
        if (move.direction == "up") != (sweep_pitch > 0.0) and abs(sweep_pitch) > math.radians(0.5):
            raise MoveError(f"{said(move)}: the end composition is {'below' if sweep_pitch < 0 else 'above'} "
                            f"the present aim (pitch {math.degrees(start.pitch):.1f} -> "
                            f"{math.degrees(end.pitch):.1f} deg): 'tilt {'down' if sweep_pitch < 0 else 'up'}'")
    if kind == "pan" and abs(sweep_yaw) > math.pi:
        notes.append(f"{said(move)}: {_deg(abs(sweep_yaw))} the long way round, as asked")
    asked = sweep_yaw if kind == "pan" else sweep_pitch
    if kind == "pan" and abs(sweep_yaw) < math.radians(1.0) or kind == "tilt" and abs(sweep_pitch) < math.radians(1.0):
        raise MoveError(f"{said(move)}: the end composition is where the camera already looks "
                        f"({'yaw' if kind == 'pan' else 'pitch'} changes {math.degrees(asked):+.1f} deg): nothing to "
                        f"{kind}")
    for name, height in framed.items():
        if abs(math.log(height / spec.framed_height)) > math.log(1.15) and name == spec.subjects[0].name:
            notes.append(f"{said(move)}: the camera stays where it is, so {name!r} is framed {height:.2f} m high "
                         f"(the {spec.size.value} asks {spec.framed_height:.2f} m)")
    return MovePlan("pan" if kind == "pan" else "tilt", said(move), spec, None, turn, asked, tuple(notes))


#: s a zoom without a duration takes per doubling (or halving) of the focal length
ZOOM_DOUBLING_S = 2.0


def plan_zoom(move: Movement, spec: ShotSpec, start: FramingPoint, end: FramingPoint, camera: Camera,
              position: tuple[float, float, float]) -> MovePlan:
    """A zoom of a zoom lens (camera.toml ``zoom_max``): the camera stays where it stands,
    the subject keeps its screen position (the aim follows it), the focal length goes from
    the lens's present ``camera.zoom`` to what frames the subject at the end composition's
    size from there: ``asked`` is the end zoom over the start's."""
    words = said(move)
    if len(spec.subjects) != 1 or start.pair is not None:
        raise MoveError(f"{words}: a zoom keeps one subject's screen position: frame one subject")
    z0 = camera.zoom
    want = z0 * start.framed_height / end.framed_height
    z1 = min(camera.zoom_max, max(1.0, want))
    notes = []
    if abs(z1 - want) > 1e-9 * want:
        notes.append(f"{words}: the lens stops at {z1:.2f}x (it zooms 1..{camera.zoom_max:g}x): "
                     f"{start.subjects[0]!r} framed {start.framed_height * z0 / z1:.2f} m high instead of "
                     f"{end.framed_height:.2f} m")
    if abs(math.log(z1 / z0)) < math.log(1.02):
        raise MoveError(f"{words}: the lens is at {z0:.2f}x and the end composition needs {want:.2f}x "
                        f"(it zooms 1..{camera.zoom_max:g}x): nothing to zoom")
    if move.direction in ("in", "out") and (move.direction == "in") != (z1 > z0):
        raise MoveError(f"{words}: the end composition is {'tighter' if z1 > z0 else 'wider'} than the frame now "
                        f"({start.framed_height:.2f} -> {end.framed_height:.2f} m framed): "
                        f"'zoom {'in' if z1 > z0 else 'out'}'")
    if any(abs(a - b) > 0.02 for a, b in zip(start.screen[0], end.screen[0])):
        notes.append(f"{words}: a zoom keeps the start's screen position: the end composition's screen "
                     "position not flown")
    return MovePlan("zoom", words, spec, replace(start, framed_height=start.framed_height * z0 / z1), 0, z1 / z0,
                    tuple(notes))


def plan_sphere_move(move: Movement, spec: ShotSpec, start: FramingPoint, end: FramingPoint,
                     camera: Camera, cfg: PlannerConfig) -> MovePlan:
    """A dolly, track or crane from the framing point ``start`` towards ``end`` (the end
    composition as placed now): only the word's property of ``start`` changes."""
    kind = invariant_of(move, camera)
    words = said(move)
    if len(spec.subjects) != 1 or start.pair is not None or len(start.subjects) != 1:
        raise MoveError(f"{words}: a {kind} keeps one subject's screen position while it "
                        f"{'changes the distance' if kind == 'dolly' else 'moves the camera'}: a two-shot's "
                        "camera is fixed by its two screen positions (the torus); say it without the "
                        "movement word (a framing-space transition) or frame one subject")
    notes = []
    if move.kind is MovementKind.ZOOM:
        notes.append(f"{words}: the camera has no zoom: flown as a dolly {'in' if end.framed_height < start.framed_height else 'out'} "
                     "(the camera moves along its ray to the subject; the size changes, the perspective too)")
    turn = 0
    if kind == "dolly":
        ratio = end.framed_height / start.framed_height
        if abs(math.log(ratio)) < math.log(1.02):
            raise MoveError(f"{words}: the end composition's size is the start's ({start.framed_height:.2f} m "
                            "framed): nothing to dolly")
        if move.direction in ("in", "out") and (move.direction == "in") != (ratio < 1.0):
            raise MoveError(f"{words}: the end composition is {'wider' if ratio > 1 else 'tighter'} than the start "
                            f"({start.framed_height:.2f} -> {end.framed_height:.2f} m framed): "
                            f"'{move.kind.value} {'out' if ratio > 1 else 'in'}'")
        point = replace(start, framed_height=end.framed_height)
        asked = ratio
        kept = ("profile", abs(vec.wrap(end.profile - start.profile)) > math.radians(2.0)), \
               ("vertical angle", abs(end.vertical - start.vertical) > math.radians(2.0))
    elif kind == "track":
        turn = {"left": -1, "right": 1}.get(move.direction or "", 0)
        if spec.subjects[0].profile_given or not turn:
            target = end.profile
        else:
            target = start.profile + turn * math.radians(cfg.track_step_deg)
        sweep = turned(start.profile, target, turn)
        if abs(sweep) < math.radians(1.0):
            raise MoveError(f"{words}: the end composition's profile is the start's: nothing to track (give a "
                            "profile, e.g. 'track left to MS on A 34left', or a direction)")
        if abs(sweep) > math.pi:
            notes.append(f"{words}: {_deg(abs(sweep))} round {start.subjects[0]!r} the long way, as asked")
        point = replace(start, profile=vec.wrap(start.profile + sweep))
        asked = sweep
        kept = ("size", abs(math.log(end.framed_height / start.framed_height)) > math.log(1.05)), \
               ("vertical angle", abs(end.vertical - start.vertical) > math.radians(2.0))
    elif kind == "crane":
        if spec.elevation_given:
            target = spec.elevation  # as asked (a fixed camera's placement cannot show it)
        elif move.direction in ("up", "down"):
            target = start.vertical + (1 if move.direction == "up" else -1) * math.radians(cfg.crane_step_deg)
        else:
            raise MoveError(f"{words}: say where the crane goes: a vertical angle ('crane to high angle MS on A') "
                            "or a direction ('crane up')")
        target = max(math.radians(-60.0), min(math.radians(80.0), target))
        sweep = target - start.vertical
        if abs(sweep) < math.radians(1.0):
            raise MoveError(f"{words}: the end composition's vertical angle is the start's "
                            f"({math.degrees(start.vertical):.0f} deg): nothing to crane")
        if move.direction in ("up", "down") and (move.direction == "up") != (sweep > 0.0):
            raise MoveError(f"{words}: the end composition's vertical angle is {'lower' if sweep < 0 else 'higher'} "
                            f"({math.degrees(start.vertical):.0f} -> {math.degrees(target):.0f} deg): "
                            f"'crane {'down' if sweep < 0 else 'up'}'")
        point = replace(start, vertical=target)
        if camera.mount.is_fixed:
            point = _fixed_crane(point, start, camera, words)
            notes.append(f"{words}: the camera is fixed to the body: {start.subjects[0]!r} moves to screen y "
                         f"{point.screen[0][1]:+.2f} as the vertical angle changes (a gimbal keeps it)")
        asked = sweep
        kept = ("size", abs(math.log(end.framed_height / start.framed_height)) > math.log(1.05)), \
               ("profile", abs(vec.wrap(end.profile - start.profile)) > math.radians(2.0)
                and spec.subjects[0].profile_given)
    else:  # pragma: no cover - callers pass sphere moves only
        raise MoveError(f"{words}: not a sphere move")
    dropped = [name for name, differs in kept if differs]
    if any(abs(a - b) > 0.02 for a, b in zip(point.screen[0], end.screen[0])) and point.screen == start.screen:
        dropped.append("screen position")
    if dropped:
        notes.append(f"{words}: a {kind} keeps the start's {' and '.join(dropped)}: the end composition's "
                     f"{' and '.join(dropped)} not flown")
    return MovePlan(kind, words, sphere_spec(point, spec), point, turn, asked, tuple(notes))



# ---------------------------------------------------------------------------
# A moving shot: its compositions one after the other
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Segment:
    """One leg of a shot: reach ``spec`` by ``move`` (None: a plain transition)."""

    move: Movement | None
    spec: ShotSpec


def segments_of(shot: Shot, specs: tuple[ShotSpec, ...]) -> tuple[Segment, ...]:
    """The legs of a shot (``specs``: director.direct_all, one per composition). A
    sentence without a movement word other than ``hold`` is one leg to its last
    composition, as ever. Otherwise ``MS on A front dolly in to FS on A``: a plain
    transition to the first composition (at the default speed: the sentence's timing is
    the move's), then each move from one composition to the next; ``pan left to MS on B``
    (a movement first): the move from wherever the camera is."""
    moves = list(shot.movements)
    if not any(m.kind is not MovementKind.HOLD for m in moves):
        return (Segment(None, specs[-1]),)
    legs: list[tuple[Movement | None, ShotSpec]]
    if len(moves) == len(specs):
        legs = list(zip(moves, specs))
    else:
        legs = [(None, replace(specs[0], duration_s=None, speed_mps=None))] + list(zip(moves, specs[1:]))
    return tuple(Segment(m if m is not None and m.kind is not MovementKind.HOLD else None, s) for m, s in legs)


def plan_leg(prev: Transition | None, leg: Segment, world: WorldState, drone: Pose, camera: Camera, t: float,
             cfg: PlannerConfig, arena: ArenaConfig, *, mode: str = "framing",
             camera_pitch: float | None = None, actors: tuple[str, ...] | None = None,
             framing: tuple[str, ...] = ()) -> Transition:
    """The transition of ``leg`` at ``t`` (s): from where the drone is (``drone``, the
    gimbal's ``camera_pitch``) for the first leg, from where ``prev`` holds its shot for
    the next ones (so each move starts on the composition the sentence gave it).
    ``framing``: the subjects the camera frames before the first leg (a dolly, track or
    crane keeps its subject)."""
    from groundstation.planner import held_end, plan_transition
    before = tuple(s.name for s in prev.spec.subjects) if prev is not None else framing
    wanted = tuple(s.name for s in leg.spec.subjects)
    if leg.move is not None and invariant_of(leg.move, camera) in SPHERE_MOVES and before and \
            set(before) != set(wanted):
        raise MoveError(f"{said(leg.move)}: a {invariant_of(leg.move, camera)} keeps its subject: the camera frames "
                        f"{' and '.join(before)}, the end composition {' and '.join(wanted)} (pan to change the subject)")
    if prev is not None:
        placement, _ = held_end(prev, world, t, camera, cfg, arena)
        drone = Pose.from_heading(t, placement.position, placement.orientation.yaw)
        camera_pitch = placement.orientation.pitch
    return plan_transition(leg.spec, world, drone, camera, t, cfg, arena, mode=mode if leg.move is None else "framing",
                           camera_pitch=camera_pitch, actors=actors, move=leg.move)


def plan_legs(legs: tuple[Segment, ...], world: WorldState, drone: Pose, camera: Camera, t: float,
              cfg: PlannerConfig, arena: ArenaConfig, **kw) -> tuple[Transition, ...]:
    """Every leg planned against the poses of ``world``, each from the previous one's
    end: the check a moving shot passes before it flies (a refused move raises
    :class:`MoveError` naming the move), and the first leg to fly."""
    out: list = []
    for leg in legs:
        try:
            out.append(plan_leg(out[-1] if out else None, leg, world, drone, camera, t, cfg, arena, **kw))
        except MoveError as exc:
            if leg.move is None or not leg.move.column:
                raise
            raise MoveError(f"column {leg.move.column}: {exc}") from None
    return tuple(out)
