"""Several drones on one set: where each one's shot goes so no drone spoils another's
(issue 16), and which drone takes a shot no one was named for.

Pure functions over immutable values; the runtime gives them the actors' poses and what
every other drone is doing.

* **A shot is a family of placements.** The sphere and the torus leave freedom where the
  sentence is silent: a one-subject shot with no profile may turn round the subject, a shot
  with no vertical angle may rise or sink, and every size is a range (a medium shot framed
  a little tighter or wider is still a medium shot). A profile or a vertical angle the
  director gave is kept within a tolerance (a "3/4 left" is a range of angles on a set).
  :func:`family` lists the members, nearest the sentence first.
* **No drone in another's shot** (Galvane et al. 2018, Nägeli et al. 2017):
  :func:`choose_placement` takes the nearest member whose camera sees no other drone (its
  bounding ball of ``drone_radius`` + ``image_margin``, projected through this camera as
  mounted) and has none between it and a subject, that puts this drone in no other
  drone's image nor line of sight, and that keeps ``min_separation`` from every drone
  (where each one holds its shot, or hovers). When no member is free, the nearest that keeps
  separation is flown and the reply says which drone is still seen.
* **Assignment**: :func:`assign` gives each sentence of a ``cast:`` block (or one ``any:``
  sentence) to a free drone, least total travel, a drone whose path crosses another
  camera's line of sight to its subjects costing more (``scipy.optimize.linear_sum_assignment``).

Units: m, rad (``*_deg`` config keys are degrees), screen units in [-1, 1].
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Callable, Collection, Iterable, Iterator, Mapping, Sequence

from groundstation.config import ArenaConfig, ConfigError, load_raw, number
from groundstation.framing import vec
from groundstation.framing.camera import Camera, Orientation, blocks_sight, sphere_in_image
from groundstation.framing.placement import Placement, PlacementError, place
from groundstation.framing.vec import Vec
from groundstation.planner import PlannerConfig, final_placement
from groundstation.types import Pose, ShotSpec


class CastingError(ValueError):
    """A sentence no drone can take (none free, none flying), with the reason."""


@dataclass(frozen=True)
class CrewConfig:
    """``config/crew.toml`` ``[crew]``: how drones share a set (m, deg, s)."""

    #: m: the ball round a drone's centre that holds its airframe and propellers
    drone_radius: float = 0.3
    #: m more round another drone when planning, so a drone that drifts by its tracking
    #: error (about 0.2 m) stays out of the image
    image_margin: float = 0.25
    #: a free profile (a one-subject shot without one, or theta along a two-shot) is
    #: searched this far either side of where the sentence alone puts the camera
    profile_span_deg: float = 60.0
    #: a profile the sentence gave is kept within this
    profile_tolerance_deg: float = 12.0
    #: a free vertical angle is searched within [elevation_min_deg, elevation_max_deg]
    elevation_min_deg: float = -10.0
    elevation_max_deg: float = 30.0
    #: a vertical angle the sentence gave is kept within this
    elevation_tolerance_deg: float = 8.0
    #: the shot size's range: framed height (or an OTS's shoulder distance) within +- this share
    size_tolerance: float = 0.15
    #: the family is sampled every this many degrees
    step_deg: float = 6.0
    #: s: a drone holding its shot looks this often whether another drone came into its
    #: image (or it into another's): then it re-plans within its family
    replan_period_s: float = 1.0


def crew_config_from_table(table: Mapping, where: str = "crew.toml: crew") -> CrewConfig:
    """A :class:`CrewConfig` from the ``[crew]`` table; unknown keys and bad values are errors."""
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where}: must be a table")
    known = {f.name for f in fields(CrewConfig)}
    kwargs = {}
    for key, value in table.items():
        if key not in known:
            raise ConfigError(f"{where}: unknown key {key!r} (known: {', '.join(sorted(known))})")
        kwargs[key] = number(value, f"{where}.{key}", positive=key in ("drone_radius", "step_deg",
                                                                         "replan_period_s"))
        if key not in ("elevation_min_deg", "elevation_max_deg") and kwargs[key] < 0:
            raise ConfigError(f"{where}.{key}: must not be negative, got {value!r}")
    cfg = CrewConfig(**kwargs)
    if not -90.0 < cfg.elevation_min_deg <= cfg.elevation_max_deg < 90.0:
        raise ConfigError(f"{where}: elevation_min_deg {cfg.elevation_min_deg} .. elevation_max_deg "
                          f"{cfg.elevation_max_deg} must be an interval within (-90, 90)")
    if cfg.size_tolerance >= 1.0:
        raise ConfigError(f"{where}.size_tolerance: must be below 1, got {cfg.size_tolerance}")
    return cfg


def load_crew_config(user_dir: str | Path | None = None) -> CrewConfig:
    """The defaults of ``crew.toml`` with the user folder's keys on top."""
    raw = load_raw(user_dir).get("crew.toml", {})
    for key in raw:
        if key != "crew":
            raise ConfigError(f"crew.toml: unknown table {key!r} (known: crew)")
    return crew_config_from_table(raw.get("crew", {}))


@dataclass(frozen=True)
class CrewMember:
    """Another drone as a placement must respect it: ``position`` (m) where it holds (its
    shot's placement when it flies one, else where it is); its camera there (``eye`` m,
    ``orientation``, ``camera``) and its subjects' points (m), or None for a drone that
    shoots nothing (hovering, landing) or whose camera this station does not know."""

    name: str
    position: Vec
    eye: Vec | None = None
    orientation: Orientation | None = None
    camera: Camera | None = None
    subjects: tuple[Vec, ...] = ()


@dataclass(frozen=True)
class Conflicts:
    """What is wrong with one camera placement among the crew (drone names)."""

    in_image: tuple[str, ...] = ()  # drones this camera sees
    occluding: tuple[str, ...] = ()  # drones between this camera and a subject
    seen_by: tuple[str, ...] = ()  # drones whose image this one is in
    blocking: tuple[str, ...] = ()  # drones whose line of sight this one cuts
    too_close: tuple[str, ...] = ()  # drones nearer than the separation

    @property
    def free(self) -> bool:
        return not (self.in_image or self.occluding or self.seen_by or self.blocking or self.too_close)

    def describe(self) -> str:
        parts = []
        for what, names in (("in the image", self.in_image), ("between the camera and a subject", self.occluding),
                            ("sees this drone", self.seen_by), ("has this drone in its line of sight", self.blocking),
                            ("too close", self.too_close)):
            if names:
                parts.append(f"{', '.join(names)} {what}")
        return "; ".join(parts) or "free"


def conflicts(eye: Vec, orientation: Orientation, camera: Camera, subjects: Sequence[Vec],
              others: Sequence[CrewMember], radius: float, separation: float) -> Conflicts:
    """Every way a camera at ``eye`` looking along ``orientation`` at ``subjects`` (m) and
    the drones ``others`` get in each other's way: balls of ``radius`` (m) round every
    drone, ``separation`` (m) between centres."""
    in_image, occluding, seen_by, blocking, too_close = [], [], [], [], []
    for o in others:
        if math.dist(eye, o.position) < separation:
            too_close.append(o.name)
        if sphere_in_image(camera, eye, orientation, o.position, radius):
            in_image.append(o.name)
        if any(blocks_sight(eye, s, o.position, radius) for s in subjects):
            occluding.append(o.name)
        if o.eye is not None and o.orientation is not None and o.camera is not None:
            if sphere_in_image(o.camera, o.eye, o.orientation, eye, radius):
                seen_by.append(o.name)
            if any(blocks_sight(o.eye, s, eye, radius) for s in o.subjects):
                blocking.append(o.name)
    return Conflicts(tuple(in_image), tuple(occluding), tuple(seen_by), tuple(blocking), tuple(too_close))


# ---------------------------------------------------------------------------
# The family of a shot
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Member:
    """One placement of a shot's family: the spec that realizes it, how far it is from the
    sentence (``cost``, 1 = at a tolerance's edge) and what changed (for the reply)."""

    spec: ShotSpec
    cost: float
    changes: tuple[str, ...] = ()


def _offsets(span: float, step: float) -> list[float]:
    n = int(span / step + 1e-9)
    out = [0.0]
    for i in range(1, n + 1):
        out += [i * step, -i * step]
    return out


def _bearing(main: Pose, position: Vec) -> float:
    """The camera's bearing from the subject relative to its heading (rad)."""
    return vec.wrap(math.atan2(position[1] - main.position[1], position[0] - main.position[0]) - main.heading)


def family(spec: ShotSpec, subjects: Mapping[str, Pose], camera: Camera, cfg: CrewConfig,
           nominal: Placement | None = None) -> Iterator[Member]:
    """The shot's family, nearest the sentence first (the sentence itself first of all); an
    iterator, each member's spec made when it is reached.

    Free parameters (see the module docstring): the profile round a single subject (or
    theta along a two-shot, as the main subject's profile), the vertical angle, the size
    (framed height; an OTS's shoulder distance). ``nominal`` is ``place(spec, ...)``."""
    nominal = nominal if nominal is not None else place(spec, subjects, camera)
    main = spec.main
    pose = subjects[main.name]
    step = math.radians(cfg.step_deg)
    two = len(spec.subjects) == 2
    # the profile (round the main subject)
    if spec.over_shoulder is not None:
        p0, p_offsets, p_scale = None, [0.0], 1.0
    elif two:
        fixed = any(s.profile is not None for s in spec.subjects)
        span = math.radians(cfg.profile_tolerance_deg if fixed else cfg.profile_span_deg)
        p0, p_offsets = _bearing(pose, nominal.position), _offsets(span, step)
        p_scale = max(span, 1e-9)
    else:
        given = main.profile_given
        span = math.radians(cfg.profile_tolerance_deg if given else cfg.profile_span_deg)
        p0 = main.profile if main.profile is not None else 0.0
        p_offsets, p_scale = _offsets(span, step), max(span, 1e-9)
    # the vertical angle
    e0 = spec.elevation if spec.elevation_given or not two else nominal.elevation
    if spec.elevation_given:
        tol = math.radians(cfg.elevation_tolerance_deg)
        lo, hi = e0 - tol, e0 + tol
    else:
        lo, hi = math.radians(cfg.elevation_min_deg), math.radians(cfg.elevation_max_deg)
    # a fixed camera's pitch sets the vertical angle (the placement puts the subject's
    # screen height there with altitude): no freedom
    e_offsets = [0.0] if camera.mount.is_fixed else [
        d for d in _offsets(max(hi - e0, e0 - lo, 0.0), step) if d == 0.0 or lo - 1e-9 <= e0 + d <= hi + 1e-9]
    e_scale = max(hi - lo, 1e-9) / 2.0
    # the size (or the shoulder distance)
    tol = cfg.size_tolerance
    sizes = [0.0] + ([tol / 2, -tol / 2, tol, -tol] if tol > 0 else [])
    grid = sorted(((abs(dp) / p_scale + abs(de) / e_scale + (abs(ds) / tol if tol > 0 else 0.0), abs(dp), dp, de, ds)
                   for dp in p_offsets for de in e_offsets for ds in sizes), key=lambda g: (g[0], g[1]))
    for cost, _, dp, de, ds in grid:  # each member's spec is made only when it is reached
        if dp == 0.0 and de == 0.0 and ds == 0.0:
            yield Member(spec, 0.0)
            continue
        s, changes = spec, []
        if dp != 0.0 and p0 is not None:
            subs = list(s.subjects)
            subs[0] = replace(subs[0], profile=vec.wrap(p0 + dp), profile_given=True)
            s = replace(s, subjects=tuple(subs))
            changes.append(f"profile {math.degrees(dp):+.0f} deg")
        if de != 0.0:
            s = replace(s, elevation=e0 + de, elevation_given=True)
            changes.append(f"vertical angle {math.degrees(e0 + de):.0f} deg")
        if ds != 0.0:
            if s.over_shoulder is not None:
                s = replace(s, shoulder_distance=s.shoulder_distance * (1.0 + ds))
                changes.append(f"shoulder distance {s.shoulder_distance:.2f} m")
            else:
                s = replace(s, framed_height=s.framed_height * (1.0 + ds))
                changes.append(f"framed {s.framed_height:.2f} m high")
        yield Member(s, cost, tuple(changes))


# ---------------------------------------------------------------------------
# Choosing within the family
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class CrewChoice:
    """The family member a drone flies: its ``spec`` and ``placement``, whether it is
    ``free`` of every other drone, what is still wrong (``conflicts``), and the one-line
    ``message`` for the reply ("" when the sentence's own placement was free)."""

    spec: ShotSpec
    placement: Placement
    free: bool
    conflicts: Conflicts
    message: str = ""


def subject_points(spec: ShotSpec, poses: Mapping[str, Pose]) -> tuple[Vec, ...]:
    """The points a camera must see of its subjects: their eye points (m)."""
    return tuple(poses[s.name].position for s in spec.subjects if s.name in poses)


@dataclass(frozen=True)
class Request:
    """One drone of this process whose shot the crew planner places: its ``name``, the
    director's ``spec`` (the family's centre), its ``camera``, the subjects' ``poses`` as
    its planner frames them, and ``current``: the member it flies now, if any (kept while
    it is free: a camera does not wander for nothing)."""

    name: str
    spec: ShotSpec
    camera: Camera
    poses: Mapping[str, Pose]
    current: ShotSpec | None = None
    #: what else a member costs (the live editor: a shot a cut from the programme to it
    #: would break a continuity rule with costs ``EDIT_COST``); None: nothing
    extra: Callable[[ShotSpec, Vec], float] | None = None  # (member, camera position m) -> cost


@dataclass(frozen=True)
class _Option:
    member: Member
    placement: Placement
    cost: float
    points: tuple[Vec, ...]
    fixed: Conflicts  # against the drones this search does not move


def _options(req: Request, fixed: Sequence[CrewMember], cfg: CrewConfig, arena: ArenaConfig,
             planner: PlannerConfig, separation: float, actors: Collection[str], limit: int) -> list[_Option]:
    """The first ``limit`` members of the request's family the planner can hold (its
    current one first), each with its cost and its conflicts with the ``fixed`` drones."""
    radius = cfg.drone_radius + cfg.image_margin
    nominal = final_placement(req.spec, req.poses, req.camera, planner, arena, actors)
    worst = max(2.0 * nominal.residual, 0.01)
    points = subject_points(req.spec, req.poses)
    here = None
    if req.current is not None and req.current != req.spec:
        try:
            here = final_placement(req.current, req.poses, req.camera, planner, arena, actors)
        except PlacementError:
            here = None
    anchor = here.position if here is not None else nominal.position
    out: list[_Option] = []
    members: Iterable[Member] = family(req.spec, req.poses, req.camera, cfg, place(req.spec, req.poses, req.camera))
    if here is not None:
        members = itertools.chain([Member(req.current, 0.0, ("as flown now",))],
                                  (m for m in members if m.spec != req.current))
    for member in members:
        if len(out) >= limit:
            break
        if member.spec is req.spec:
            pl = nominal
        elif here is not None and member.spec == req.current:
            pl = here
        else:
            try:
                pl = final_placement(member.spec, req.poses, req.camera, planner, arena, actors)
            except PlacementError:
                continue
            if pl.residual > worst:
                continue
            # members the safety rules move onto one placement (two actors' radii meeting)
            # are one option: the limit counts distinct placements
            if any(math.dist(pl.position, o.placement.position) < 0.05 for o in out):
                continue
        # staying costs nothing more than the member itself; moving, a little per metre
        cost = member.cost + 0.5 * math.dist(pl.position, anchor) * (here is not None)
        if req.extra is not None:
            cost += req.extra(member.spec, pl.position)
        c = conflicts(pl.position, pl.orientation, req.camera, points, fixed, radius, separation)
        out.append(_Option(member, pl, cost, points, c))
    return out


def _clash(a: _Option, cam_a: Camera, b: _Option, cam_b: Camera, radius: float, separation: float) -> int:
    """0 when two drones' options leave each other alone; 1 when one sees or hides the
    other's subjects; 2 when they are nearer than the separation."""
    pa, pb = a.placement.position, b.placement.position
    if math.dist(pa, pb) < separation:
        return 2
    if sphere_in_image(cam_a, pa, a.placement.orientation, pb, radius) or \
            sphere_in_image(cam_b, pb, b.placement.orientation, pa, radius):
        return 1
    if any(blocks_sight(pa, s, pb, radius) for s in a.points) or any(blocks_sight(pb, s, pa, radius) for s in b.points):
        return 1
    return 0


#: the search's penalties: a pair of drones in each other's way, or too close, costs this
#: much more than any family member's distance from its sentence
_SEEN, _CLOSE = 100.0, 10000.0
#: a member a cut from the programme could not go to (groundstation/editor.py) costs this:
#: more than any member's distance from its sentence, less than a drone in the way
EDIT_COST = 30.0


def plan_crew(requests: Sequence[Request], fixed: Sequence[CrewMember], cfg: CrewConfig, arena: ArenaConfig,
              planner: PlannerConfig, *, separation: float, actors: Collection[str] = (),
              limit: int = 24, budget: int = 800) -> dict[str, CrewChoice]:
    """Place several drones' shots at once: one member of each request's family, all free
    of each other and of the ``fixed`` drones (other stations', landing, hovering ones),
    nearest the sentences in sum (and nearest where each flies now).

    Over the first ``limit`` members of each family the planner can hold: a pair of drones
    in each other's way costs ``_SEEN``, too close ``_CLOSE``, so when no combination is
    free the one with the fewest drones in the way (separation first) wins, and its choices
    say so. A greedy pick improved drone by drone (each takes its best option against the
    others' picks, until none changes), then a branch-and-bound search from that bound,
    looking at most at ``budget`` partial combinations (the best found is kept)."""
    radius = cfg.drone_radius + cfg.image_margin
    opts = [_options(r, fixed, cfg, arena, planner, separation, actors, limit) for r in requests]
    for r, o in zip(requests, opts):
        if not o:
            raise CastingError(f"{r.name}: no placement of {r.spec.text or 'the shot'!r} can be held")

    def own(o: _Option) -> float:
        return o.cost + _CLOSE * bool(o.fixed.too_close) + _SEEN * (not o.fixed.free and not o.fixed.too_close)

    for o in opts:
        o.sort(key=own)
    n = len(requests)
    cache: dict[tuple[int, int, int, int], int] = {}

    def clash(i: int, a: int, j: int, b: int) -> int:
        if i > j:
            i, a, j, b = j, b, i, a
        key = (i, a, j, b)
        if key not in cache:
            cache[key] = _clash(opts[i][a], requests[i].camera, opts[j][b], requests[j].camera, radius, separation)
        return cache[key]

    def penalty(k: int) -> float:
        return _CLOSE if k == 2 else _SEEN if k == 1 else 0.0

    def total(picks: list[int]) -> float:
        return sum(own(opts[i][a]) for i, a in enumerate(picks)) + sum(
            penalty(clash(i, picks[i], j, picks[j])) for i in range(n) for j in range(i + 1, n))

    # greedy, then drone by drone until no pick changes
    picks: list[int] = []
    for i in range(n):
        picks.append(min(range(len(opts[i])), key=lambda a: own(opts[i][a]) + sum(
            penalty(clash(j, picks[j], i, a)) for j in range(i))))
    for _ in range(4 * n):
        changed = False
        for i in range(n):
            def score(a: int) -> float:
                return own(opts[i][a]) + sum(penalty(clash(j, picks[j], i, a)) for j in range(n) if j != i)
            a = min(range(len(opts[i])), key=score)
            if score(a) < score(picks[i]) - 1e-12:
                picks[i], changed = a, True
        if not changed:
            break
    best: list = [total(picks), list(picks)]
    visited = 0
    floor = [min(own(o) for o in opts[i]) for i in range(n)]

    def search(i: int, chosen: list[int], acc: float) -> None:
        nonlocal visited
        if acc + sum(floor[i:]) >= best[0] - 1e-12 or visited >= budget:
            return
        if i == n:
            best[0], best[1] = acc, list(chosen)
            return
        for a, o in enumerate(opts[i]):
            visited += 1
            extra = own(o)
            if acc + extra + sum(floor[i + 1:]) >= best[0] - 1e-12:
                break  # options are sorted by their own cost: no later one can do better
            for j, b in enumerate(chosen):
                extra += penalty(clash(j, b, i, a))
            chosen.append(a)
            search(i + 1, chosen, acc + extra)
            chosen.pop()
            if visited >= budget:
                return

    if n > 1:
        search(0, [], 0.0)
    picks = best[1]
    out: dict[str, CrewChoice] = {}
    for i, r in enumerate(requests):
        o = opts[i][picks[i]]
        seen = [requests[j].name for j in range(n) if j != i and clash(i, picks[i], j, picks[j]) == 1]
        close = [requests[j].name for j in range(n) if j != i and clash(i, picks[i], j, picks[j]) == 2]
        c = o.fixed
        if seen or close:
            c = replace(c, in_image=tuple(sorted(set(c.in_image) | set(seen))),
                        too_close=tuple(sorted(set(c.too_close) | set(close))))
        free = c.free
        if free:
            message = _moved(r.spec, o.member, [m.name for m in fixed] + [q.name for q in requests if q is not r])
        elif not c.too_close:
            message = (f"no placement of {r.spec.text or 'the shot'!r} keeps every drone out of the image and "
                       f"the lines of sight: the nearest that keeps {separation:.2f} m from every drone is "
                       f"flown ({c.describe()}){_changes(o.member)}")
        else:
            message = (f"no placement of {r.spec.text or 'the shot'!r} keeps {separation:.2f} m from every drone "
                       f"({c.describe()}): the nearest is planned, the navigator keeps the separation")
        out[r.name] = CrewChoice(o.member.spec, o.placement, free, c, message)
    return out


def choose_placement(spec: ShotSpec, poses: Mapping[str, Pose], camera: Camera, others: Sequence[CrewMember],
                     cfg: CrewConfig, arena: ArenaConfig, planner: PlannerConfig, *, separation: float,
                     actors: Collection[str] = ()) -> CrewChoice:
    """The member of ``spec``'s family one drone should fly among ``others`` (which stay
    where they are): :func:`plan_crew` for one request. Each member is taken where the
    planner would really hold it (:func:`groundstation.planner.final_placement`: out of
    the actors' safety radii, inside the geofence); a member that frames the subjects worse
    than the sentence's own (a screen residual above twice its, and 0.01) is no member.
    With no other drone: the sentence's own placement, unchanged."""
    if not others:
        return CrewChoice(spec, final_placement(spec, poses, camera, planner, arena, actors), True, Conflicts())
    return plan_crew([Request("", spec, camera, poses)], others, cfg, arena, planner, separation=separation,
                     actors=actors)[""]


def _changes(member: Member) -> str:
    return f": {', '.join(member.changes)}" if member.changes else ""


def _moved(spec: ShotSpec, member: Member, others: Sequence[str]) -> str:
    if member.spec is spec:
        return ""
    names = ", ".join(n for n in others if n)
    return (f"placed within the shot's family to keep {names} out of its image and lines of sight "
            f"(and this drone out of theirs){_changes(member)}")


# ---------------------------------------------------------------------------
# Assignment
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Candidate:
    """A drone that may take a shot: where it is (m) and the camera it carries."""

    name: str
    position: Vec
    camera: Camera


def crossing_cost(start: Vec, end: Vec, others: Sequence[CrewMember], radius: float) -> int:
    """How many other drones' lines of sight to their subjects the straight path from
    ``start`` to ``end`` (m) cuts (sampled every 0.25 m; a ball of ``radius`` m)."""
    n = max(2, int(math.dist(start, end) / 0.25) + 1)
    cut = 0
    for o in others:
        if o.eye is None or not o.subjects:
            continue
        for i in range(n + 1):
            p = vec.add(start, vec.scale(vec.sub(end, start), i / n))
            if any(blocks_sight(o.eye, s, p, radius) for s in o.subjects):
                cut += 1
                break
    return cut


def assign(specs: Sequence[ShotSpec], drones: Sequence[Candidate], poses: Mapping[str, Pose],
           others: Sequence[CrewMember], cfg: CrewConfig, *, crossing_penalty: float = 3.0) -> list[str]:
    """The drone for each spec (same order): least total travel from each drone to its
    shot's placement, each other drone's line of sight the straight path cuts costing
    ``crossing_penalty`` (m) more (``scipy.optimize.linear_sum_assignment``).
    Raises :class:`CastingError` when there are fewer free drones than shots."""
    if len(specs) > len(drones):
        raise CastingError(f"{len(specs)} shots for {len(drones)} free drone{'s' if len(drones) != 1 else ''} "
                           f"({', '.join(d.name for d in drones) or 'none'})")
    if not specs:
        return []
    import numpy as np
    from scipy.optimize import linear_sum_assignment

    radius = cfg.drone_radius + cfg.image_margin
    cost = np.zeros((len(specs), len(drones)))
    for i, spec in enumerate(specs):
        for j, d in enumerate(drones):
            pl = place(spec, poses, d.camera)
            cost[i, j] = math.dist(d.position, pl.position) + crossing_penalty * crossing_cost(
                d.position, pl.position, others, radius)
    rows, cols = linear_sum_assignment(cost)
    out = [""] * len(specs)
    for r, c in zip(rows, cols):
        out[r] = drones[c].name
    return out
