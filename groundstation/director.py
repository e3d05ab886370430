"""The Director: a parsed PSL sentence to an exact ShotSpec (paper, section 4.1).

The paper assigns *exact* values instead of ranges: each specified property gets its
value from the tables in ``config/framing.toml``, each unspecified one its default, and
"when two constraints conflict, the latest conflicting one is ignored and solving
resumes". Every dropped constraint becomes a warning that names it, its column and why.

Conflict rules (each has a test):

1. A subject named twice in one composition: the later mention is dropped.
2. More than two subjects: the third and later are dropped (a drone frames one subject
   on the sphere or two on the torus).
3. A modifier given twice for one subject (two profiles, two screen positions, two
   sizes): the later is dropped.
4. Two vertical angles (before the size and after a subject, or on both subjects): the
   later is dropped; the shot has one camera elevation.
5. Two subjects on the same screen spot, or on the same screen vertical: the later
   subject's screen position is dropped and it takes the other side.
6. Two profiles in a two-subject shot: both would fix where the camera sits along the
   pair (theta); the later is dropped.
7. An over-the-shoulder shot and a profile both fix theta: the later is dropped.
   Over the shoulder of the only subject, or of a third subject, is dropped too.
8. A size for the second subject of a two-subject shot: the torus has one scale, set by
   the main (first-named) subject; the later size is dropped.
9. Both a duration and a speed: the later is dropped.

An actor the tracker does not know is an error (:class:`DirectorError`) that lists the
known ones; nothing is dropped silently and nothing half-made is returned.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Sequence

from groundstation.config import FramingConfig
from groundstation.types import (
    Composition,
    Located,
    ScreenX,
    Shot,
    ShotSize,
    ShotSpec,
    SubjectSpec,
    SubjectTerm,
)


class DirectorError(ValueError):
    """A sentence the director cannot turn into a shot (an unknown actor, no subject)."""

    def __init__(self, message: str, column: int | None = None):
        super().__init__(message)
        self.message = message
        self.column = column


@dataclass
class _Subject:
    """A subject while its constraints are being resolved."""

    name: str
    column: int
    profile: Located | None = None
    screen_x: Located | None = None
    screen_y: Located | None = None
    sizes: list[Located] = field(default_factory=list)


def _resolve_name(name: str, column: int, known: Sequence[str]) -> str:
    if name in known:
        return name
    folded = [k for k in known if k.lower() == name.lower()]
    if len(folded) == 1:
        return folded[0]
    listing = ", ".join(sorted(known)) if known else "none (no actor is tracked)"
    raise DirectorError(f"column {column}: unknown actor {name!r}; known actors: {listing}", column)


def _first_of(items: Sequence[Located], what: str, owner: str, warnings: list[str]) -> Located | None:
    """Keep the earliest of a property written several times; warn about the others."""
    if not items:
        return None
    kept = items[0]
    for later in items[1:]:
        if later.value == kept.value:
            warnings.append(f"column {later.column}: {what} {later.text!r} of {owner} repeats "
                            f"column {kept.column}; ignored")
        else:
            warnings.append(f"column {later.column}: {what} {later.text!r} of {owner} dropped: it "
                            f"conflicts with {kept.text!r} (column {kept.column})")
    return kept


def _mirror(x: ScreenX) -> ScreenX:
    return ScreenX.LEFT if x in (ScreenX.RIGHT,) else ScreenX.RIGHT


def direct_composition(shot: Shot, composition: Composition, framing: FramingConfig,
                       known: Sequence[str]) -> ShotSpec:
    """The exact ShotSpec of one composition of ``shot``."""
    warnings: list[str] = []
    subjects: list[_Subject] = []

    def add_subject(term: SubjectTerm) -> None:
        name = _resolve_name(term.name, term.column, known)
        for s in subjects:
            if s.name == name:
                warnings.append(f"column {term.column}: subject {name!r} is already in the shot "
                                f"(column {s.column}); the second mention is dropped")
                return
        if len(subjects) == 2:
            warnings.append(f"column {term.column}: subject {name!r} dropped: a shot frames at most "
                            "two subjects (one on the sphere, two on the torus)")
            return
        owner = repr(name)
        subjects.append(_Subject(
            name=name,
            column=term.column,
            profile=_first_of(term.profiles, "profile", owner, warnings),
            screen_x=_first_of(term.screens_x, "screen position", owner, warnings),
            screen_y=_first_of(term.screens_y, "screen position", owner, warnings),
            sizes=list(term.sizes),
        ))

    for term in composition.subjects:
        add_subject(term)
    if not subjects:
        raise DirectorError("the shot names no subject")

    # Over the shoulder (rule 7, first half).
    shoulder: Located | None = composition.over_shoulder
    if shoulder is not None:
        name = _resolve_name(str(shoulder.value), shoulder.column, known)
        if not any(s.name == name for s in subjects):
            if len(subjects) == 1:
                subjects.append(_Subject(name=name, column=shoulder.column))
            else:
                warnings.append(f"column {shoulder.column}: over the shoulder of {name!r} dropped: "
                                "the shot already frames two other subjects")
                shoulder = None
        elif len(subjects) == 1:
            warnings.append(f"column {shoulder.column}: over the shoulder of {name!r} dropped: it is "
                            "the only subject of the shot")
            shoulder = None
        if shoulder is not None:
            shoulder = Located(name, shoulder.column, shoulder.text)

    # Sizes (rules 3 and 8).
    size_loc = composition.size
    main = subjects[0]
    # The parser files the composition's own size under the subject written after it.
    for s in subjects:
        s.sizes = [z for z in s.sizes if z.column != size_loc.column]
    _first_of([size_loc] + main.sizes, "size", repr(main.name), warnings)
    for other in subjects[1:]:
        for extra in other.sizes:
            warnings.append(f"column {extra.column}: size {extra.text!r} of {other.name!r} dropped: a "
                            f"two-subject shot has one scale, set by the main subject {main.name!r} "
                            f"({size_loc.text!r}, column {size_loc.column})")

    # Vertical angle (rule 4): composition-wide and per-subject, one for the shot.
    angles = sorted(list(composition.angles) + [a for t in composition.subjects for a in t.angles],
                    key=lambda a: a.column)
    angle = _first_of(angles, "vertical angle", "the shot", warnings)

    # Profiles and over-the-shoulder (rules 6 and 7).
    if len(subjects) == 2:
        theta_sources = [(s.profile.column, "profile", s) for s in subjects if s.profile is not None]
        if shoulder is not None:
            theta_sources.append((shoulder.column, "ots", None))
        theta_sources.sort(key=lambda item: item[0])
        for column, kind, subject in theta_sources[1:]:
            first_col, first_kind, first_subject = theta_sources[0]
            first = (f"the profile {first_subject.profile.text!r} of {first_subject.name!r}"
                     if first_kind == "profile" else f"over the shoulder of {shoulder.value!r}")
            first += f" (column {first_col})"
            if kind == "profile":
                warnings.append(f"column {column}: profile {subject.profile.text!r} of {subject.name!r} "
                                f"dropped: {first} already fixes where the camera sits along the pair")
                subject.profile = None
            else:
                warnings.append(f"column {column}: over the shoulder of {shoulder.value!r} dropped: "
                                f"{first} already fixes where the camera sits along the pair")
                shoulder = None

    # Screen positions (rule 5) and defaults.
    size: ShotSize = size_loc.value  # type: ignore[assignment]
    eye_line = framing.sizes[size].eye_line
    if len(subjects) == 2:
        a, b = subjects
        if a.screen_x is not None and b.screen_x is not None and a.screen_x.value == b.screen_x.value:
            same_y = (a.screen_y.value if a.screen_y else None) == (b.screen_y.value if b.screen_y else None)
            late = b if b.screen_x.column > a.screen_x.column else a
            early = a if late is b else b
            spot = "the same screen spot" if same_y else "the same screen vertical"
            warnings.append(f"column {late.screen_x.column}: screen position {late.screen_x.text!r} of "
                            f"{late.name!r} dropped: {early.name!r} is already at {spot} "
                            f"(column {early.screen_x.column}); {late.name!r} takes the other side")
            late.screen_x = None
            late.screen_y = None
        xs: list[ScreenX] = []
        if a.screen_x is None and b.screen_x is None:
            xs = [framing.first_screen, framing.second_screen]
        elif a.screen_x is None:
            xs = [_mirror(b.screen_x.value), b.screen_x.value]
        elif b.screen_x is None:
            xs = [a.screen_x.value, _mirror(a.screen_x.value)]
        else:
            xs = [a.screen_x.value, b.screen_x.value]
    else:
        xs = [main.screen_x.value if main.screen_x is not None else ScreenX.CENTER]

    specs = []
    for subject, x in zip(subjects, xs):
        y = framing.screen_y[subject.screen_y.value] if subject.screen_y is not None else eye_line
        profile = subject.profile
        if profile is None and len(subjects) == 1:
            value, label = framing.profiles[framing.default_profile], framing.default_profile.value
        elif profile is None:
            value, label = None, ""
        else:
            value, label = framing.profiles[profile.value], profile.text
        specs.append(SubjectSpec(name=subject.name, screen=(framing.screen_x[x], y),
                                 profile=value, profile_label=label, profile_given=profile is not None))

    # Duration or speed (rule 9): both set tf; the later one is dropped.
    duration, speed = shot.duration_s, shot.speed_mps
    if duration is not None and speed is not None:
        first, later = sorted(shot.timing, key=lambda t: t.column)[:2] if len(shot.timing) >= 2 else (None, None)
        if later is not None and later.value == "duration":
            warnings.append(f"column {later.column}: duration {later.text!r} dropped: the speed "
                            f"{first.text!r} (column {first.column}) already sets the transition time")
            duration = None
        else:
            where = f"column {later.column}: " if later is not None else ""
            what = repr(later.text) if later is not None else f"{speed:g} m/s"
            since = f"{first.text!r} (column {first.column})" if first is not None else f"{duration:g} s"
            warnings.append(f"{where}speed {what} dropped: the duration {since} already sets the "
                            "transition time")
            speed = None

    elevation_key = angle.value if angle is not None else framing.default_vertical_angle
    return ShotSpec(
        size=size,
        framed_height=framing.sizes[size].framed_height,
        subjects=tuple(specs),
        elevation=framing.vertical_angles[elevation_key],  # type: ignore[index]
        elevation_given=angle is not None,
        transition=shot.transition,
        duration_s=duration,
        speed_mps=speed,
        over_shoulder=str(shoulder.value) if shoulder is not None else None,
        shoulder_distance=framing.shoulder_distance,
        warnings=tuple(warnings),
        text=shot.text,
    )


def direct(shot: Shot, framing: FramingConfig, known: Iterable[str]) -> ShotSpec:
    """The exact ShotSpec where ``shot`` ends (its last composition)."""
    return direct_composition(shot, shot.final, framing, list(known))


def direct_all(shot: Shot, framing: FramingConfig, known: Iterable[str]) -> tuple[ShotSpec, ...]:
    """One ShotSpec per composition of a moving shot (``... pan left to ...``), in order."""
    names = list(known)
    return tuple(direct_composition(shot, c, framing, names) for c in shot.compositions)
