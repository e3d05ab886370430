"""The live editor's rules (issue 17, first part): may the programme cut from the shot on
air to another drone's shot now? Pure logic, no I/O: what is on air and what a drone
offers in, a :class:`Decision` out, whose refusal names the rule that forbids the cut.

The rules are those of continuity editing (Thompson & Bowen, *Grammar of the Edit*;
formalized by Ronfard and Galvane, e.g. Galvane et al. 2015, *Continuity editing for 3D
animation*; Lino et al. 2011), each a small function, each configurable
(:class:`EditorConfig`):

* ``line`` (the 180 degree rule): consecutive shots of two actors keep the cameras on one
  side of the line between them, unless one of the two cameras stands on the line (within
  ``neutral_deg`` of it seen from the actors' midpoint): a neutral shot, through which a
  cut may cross.
* ``jump`` (the 30 degree rule and the size rule): consecutive shots of the same subject
  differ by at least ``min_angle_deg`` round it or by at least ``min_size_steps`` shot
  sizes; else the cut is a jump cut.
* ``length``: the shot on air has run at least ``min_shot_s``. (``max_shot_s`` is when the
  automatic editor wants to cut: :func:`overdue`.)
* ``settled``: the shot cut to is settled: its transition ended, its subjects in frame
  and its framing error below ``settled_error``.

The programme (:class:`Programme`: what is on air since when, every cut) and the automatic
editor (:func:`auto_cut`: cut once the shot on air has run ``auto_shot_s`` to the legal,
settled shot off air longest; at once, whatever its length, when the shot on air lost its
subjects) are values and functions too; the runtime holds the value and logs the cuts.

Units: s, m, degrees in the config (radians inside), screen units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Callable, Mapping, Sequence

from groundstation.config import ConfigError, number
from groundstation.cutlist import Cut
from groundstation.types import ShotSize, Vec3

SIZES = tuple(ShotSize)  # tightest first: the size steps count along this


@dataclass(frozen=True)
class EditorConfig:
    """The editing rules' settings (s, degrees, size steps, screen units)."""

    min_shot_s: float = 2.0
    max_shot_s: float = 12.0
    auto_shot_s: float = 6.0  # the automatic editor's rhythm: it cuts after this long on air
    min_angle_deg: float = 30.0
    min_size_steps: int = 2
    neutral_deg: float = 10.0
    settled_error: float = 0.05


def editor_config_from_table(table: Mapping, where: str = "editor") -> EditorConfig:
    """An :class:`EditorConfig` from a TOML table; unknown keys and bad values are errors."""
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where}: must be a table")
    known = {f.name for f in fields(EditorConfig)}
    kwargs: dict = {}
    for key, value in table.items():
        if key not in known:
            raise ConfigError(f"{where}: unknown key {key!r} (known: {', '.join(sorted(known))})")
        if key == "min_size_steps":
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"{where}.min_size_steps: must be a positive integer, got {value!r}")
            kwargs[key] = value
            continue
        kwargs[key] = number(value, f"{where}.{key}", positive=key in ("max_shot_s", "auto_shot_s", "settled_error"))
        if kwargs[key] < 0:
            raise ConfigError(f"{where}.{key}: must not be negative, got {value!r}")
    cfg = EditorConfig(**kwargs)
    if cfg.max_shot_s <= cfg.min_shot_s:
        raise ConfigError(f"{where}: max_shot_s {cfg.max_shot_s:g} must be above min_shot_s {cfg.min_shot_s:g}")
    if not cfg.min_shot_s <= cfg.auto_shot_s <= cfg.max_shot_s:
        raise ConfigError(f"{where}: auto_shot_s {cfg.auto_shot_s:g} must be within min_shot_s "
                          f"{cfg.min_shot_s:g} .. max_shot_s {cfg.max_shot_s:g}")
    return cfg


def load_editor_config(user_dir=None) -> EditorConfig:
    """The defaults of ``editor.toml`` (``[editor]``) with the user folder's keys on top."""
    from groundstation.config import load_raw

    raw = load_raw(user_dir).get("editor.toml", {})
    for key in raw:
        if key != "editor":
            raise ConfigError(f"editor.toml: unknown table {key!r} (known: editor)")
    return editor_config_from_table(raw.get("editor", {}), "editor.toml: editor")


@dataclass(frozen=True)
class ShotView:
    """What one drone shoots now: its ``drone``, the ``sentence``, the shot ``size``, the
    ``subjects`` (names, main first), where its camera is (``camera``, m) and the actors
    of the scene (``actors``: name -> eye point, m), whether its subjects are ``in_frame``
    and its ``framing_error`` (screen units, None when unknown), its transition's
    ``progress``."""

    drone: str
    sentence: str
    size: ShotSize
    subjects: tuple[str, ...]
    camera: Vec3
    actors: Mapping[str, Vec3]
    in_frame: bool = True
    framing_error: float | None = None
    #: how far its transition to the shot has come (0..1; None: none, the shot is held);
    #: the framing error is measured against the transition's present composition, so a
    #: shot on its way is not settled however small its error
    progress: float | None = None


@dataclass(frozen=True)
class Decision:
    """A cut allowed (``ok``) or refused by ``rule`` ("line", "jump", "length", "settled"),
    with a one-line ``reason``."""

    ok: bool
    rule: str = ""
    reason: str = ""

    def __str__(self) -> str:
        return "cut allowed" if self.ok else f"{self.rule} rule: {self.reason}"


ALLOWED = Decision(True)


def _side(a: Vec3, b: Vec3, p: Vec3) -> float:
    """Which side of the line a -> b (horizontal plane) p is on: the cross product's sign
    (m^2): > 0 left of a -> b, < 0 right."""
    return (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])


def _off_line_deg(a: Vec3, b: Vec3, p: Vec3) -> float:
    """The angle (deg) between the line a-b and the camera p, seen from the midpoint."""
    mx, my = 0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])
    lx, ly = b[0] - a[0], b[1] - a[1]
    cx, cy = p[0] - mx, p[1] - my
    ang = abs(math.degrees(math.atan2(lx * cy - ly * cx, lx * cx + ly * cy)))
    return min(ang, 180.0 - ang)


def line_rule(prev: ShotView, nxt: ShotView, cfg: EditorConfig) -> Decision:
    """The 180 degree rule between two shots whose subjects together are two actors."""
    pair = sorted(set(prev.subjects) | set(nxt.subjects))
    if len(pair) != 2 or any(n not in nxt.actors for n in pair):
        return ALLOWED
    a, b = nxt.actors[pair[0]], nxt.actors[pair[1]]
    if math.hypot(b[0] - a[0], b[1] - a[1]) < 1e-6:
        return ALLOWED
    for view in (prev, nxt):
        if _off_line_deg(a, b, view.camera) <= cfg.neutral_deg:
            return ALLOWED  # a neutral shot on the line: the cut may cross it
    s0, s1 = _side(a, b, prev.camera), _side(a, b, nxt.camera)
    if s0 * s1 < 0:
        return Decision(False, "line", f"{nxt.drone} is on the other side of the line between {pair[0]} and "
                                       f"{pair[1]} from {prev.drone} (the 180 degree rule): the actors would "
                                       "swap sides on screen; cut through a neutral shot on the line first")
    return ALLOWED


def _bearing_deg(subject: Vec3, camera: Vec3) -> float:
    return math.degrees(math.atan2(camera[1] - subject[1], camera[0] - subject[0]))


def jump_rule(prev: ShotView, nxt: ShotView, cfg: EditorConfig) -> Decision:
    """The 30 degree and size rules between two shots of the same main subject."""
    if not prev.subjects or not nxt.subjects or prev.subjects[0] != nxt.subjects[0]:
        return ALLOWED
    name = nxt.subjects[0]
    if name not in nxt.actors:
        return ALLOWED
    where = nxt.actors[name]
    turn = abs((_bearing_deg(where, nxt.camera) - _bearing_deg(where, prev.camera) + 180.0) % 360.0 - 180.0)
    steps = abs(SIZES.index(nxt.size) - SIZES.index(prev.size))
    if turn >= cfg.min_angle_deg or steps >= cfg.min_size_steps:
        return ALLOWED
    return Decision(False, "jump", f"{nxt.drone}'s {nxt.size.value} of {name} is {turn:.0f} deg round "
                                   f"{name} from {prev.drone}'s {prev.size.value} and {steps} size "
                                   f"step{'s' if steps != 1 else ''} from it: a jump cut (needs "
                                   f"{cfg.min_angle_deg:g} deg or {cfg.min_size_steps} sizes)")


def length_rule(on_air_for: float, cfg: EditorConfig) -> Decision:
    """The shot on air has run ``on_air_for`` (s): at least ``min_shot_s`` before a cut."""
    if on_air_for >= cfg.min_shot_s:
        return ALLOWED
    return Decision(False, "length", f"the shot on air has run {on_air_for:.1f} s, less than the "
                                     f"{cfg.min_shot_s:g} s a shot lasts at least")


def settled_rule(nxt: ShotView, cfg: EditorConfig) -> Decision:
    """The shot cut to has arrived (its transition ended), its subjects in frame and its
    framing error under the threshold."""
    if nxt.progress is not None and nxt.progress < 1.0:
        return Decision(False, "settled", f"{nxt.drone} is still on its way to its shot "
                                          f"({nxt.progress:.0%} of the transition)")
    if not nxt.in_frame:
        return Decision(False, "settled", f"{nxt.drone} does not have its subjects in frame")
    if nxt.framing_error is None or nxt.framing_error > cfg.settled_error:
        err = "unknown" if nxt.framing_error is None else f"{nxt.framing_error:.3f}"
        return Decision(False, "settled", f"{nxt.drone}'s framing error is {err}, above the "
                                          f"{cfg.settled_error:g} a settled shot has")
    return ALLOWED


def may_cut(on_air: ShotView | None, on_air_for: float, nxt: ShotView, cfg: EditorConfig) -> Decision:
    """Whether the programme may cut from ``on_air`` (on air ``on_air_for`` s; None: nothing
    on air yet) to ``nxt`` now: the first rule that refuses, else allowed."""
    if on_air is not None and on_air.drone == nxt.drone:
        return Decision(False, "same", f"{nxt.drone} is already on air")
    checks: Sequence[Callable[[], Decision]] = [lambda: settled_rule(nxt, cfg)]
    if on_air is not None:
        checks = [lambda: length_rule(on_air_for, cfg), lambda: settled_rule(nxt, cfg),
                  lambda: line_rule(on_air, nxt, cfg), lambda: jump_rule(on_air, nxt, cfg)]
    for check in checks:
        d = check()
        if not d.ok:
            return d
    return ALLOWED


def overdue(on_air_for: float, cfg: EditorConfig) -> bool:
    """The shot on air has run its ``max_shot_s``: the automatic editor should cut."""
    return on_air_for >= cfg.max_shot_s


def cut_legal(on_air: ShotView, nxt: ShotView, cfg: EditorConfig) -> Decision:
    """The rules between two shots only (line, jump), whatever their lengths and framing:
    what the planner asks of the drones off air, so that a cut to them is legal when they
    have settled."""
    for rule in (line_rule, jump_rule):
        d = rule(on_air, nxt, cfg)
        if not d.ok:
            return d
    return ALLOWED


#: the drone of a cut to nothing: the programme goes to black (the shot on air ended and
#: no other is settled); a gap in the cut list
BLACK = ""


@dataclass(frozen=True)
class Programme:
    """The programme: the drone ``on_air`` (None before the first cut) ``since`` (station
    s), whether the automatic editor cuts (``auto``), and every ``cuts`` so far."""

    on_air: str | None = None
    since: float = 0.0
    auto: bool = False
    cuts: tuple[Cut, ...] = ()

    def on_air_for(self, t: float) -> float:
        """Seconds the shot on air has run at ``t`` (0 with nothing on air)."""
        return 0.0 if self.on_air is None else max(0.0, t - self.since)

    def cut(self, t: float, drone: str, sentence: str, reason: str) -> "Programme":
        """The programme after a cut to ``drone`` at ``t`` (:data:`BLACK`: to nothing)."""
        return Programme(drone or None, t, self.auto, self.cuts + (Cut(t, drone, sentence, reason),))

    def last_on_air(self, drone: str) -> float:
        """When ``drone`` last went on air (-inf: never)."""
        return max((c.t for c in self.cuts if c.drone == drone), default=-math.inf)


def auto_cut(prog: Programme, t: float, views: Mapping[str, ShotView], cfg: EditorConfig
             ) -> tuple[str, str] | None:
    """The automatic editor at ``t``: (drone, reason) to cut to now, or None.

    ``views``: every drone offering a shot now (the one on air among them while it still
    shoots). Nothing on air: the first settled shot. The shot on air lost (its drone no
    longer shoots, or its subjects left the frame): at once, to a settled shot the line and
    jump rules allow (else to any settled shot: a programme showing no subjects is worse
    than a continuity error, and the reason says so); a drone that no longer shoots and
    nothing settled to cut to: to :data:`BLACK` (the end of the take). Otherwise once it has run
    ``auto_shot_s``: to the shot off air longest that :func:`may_cut` allows (ties: the
    smaller framing error). None when no shot qualifies: the shot on air runs on."""
    settled = {n: v for n, v in views.items() if n != prog.on_air and settled_rule(v, cfg).ok}
    order = sorted(settled, key=lambda n: (prog.last_on_air(n), settled[n].framing_error or 0.0, n))
    if prog.on_air is None:
        return (order[0], "auto: the first settled shot") if order else None
    here = views.get(prog.on_air)
    if here is None or not here.in_frame:
        why = f"{prog.on_air} {'no longer shoots' if here is None else 'lost its subjects'}"
        for n in order:
            if here is None or cut_legal(here, settled[n], cfg).ok:
                return n, f"auto: {why}"
        if order:
            return order[0], f"auto: {why}; no legal shot, cut to the settled one"
        return (BLACK, f"auto: {why} and no shot is settled: black") if here is None else None
    ran = prog.on_air_for(t)
    if ran < cfg.auto_shot_s:
        return None
    for n in order:
        if may_cut(here, ran, settled[n], cfg).ok:
            return n, f"auto: {prog.on_air}'s shot ran {ran:.1f} s; {n} offers a legal, settled shot"
    return None
