"""The crew: every drone's whereabouts, shared between station processes over zenoh.

A shoot that outgrows one station process runs several, each owning some drones
(``groundstation fly --drones D1,D2``). They share the world: the mocap poses come to all
of them (``groundstation mocap bridge``), and each publishes, per drone it owns, a
:class:`CrewState` on ``gs/<drone>/crew`` (:func:`crew_key`) at the telemetry rate: where
the drone is, how fast it goes and where its navigator plans it next. Every station keeps
the others' latest states on a :class:`CrewBoard` and its navigator keeps
``min_separation`` from every other drone (groundstation/navigator.py), whichever
process flies it.

Pure values, a JSON codec that names what is wrong, and a board that takes time as an
argument; the zenoh shell is :class:`CrewLink` (its callbacks hand everything to the
event loop). Units: m, m/s, s (``sent`` is the sender's wall clock, for display only:
ages are measured on the receiver's clock, from when a state arrived).
"""

from __future__ import annotations

import asyncio
import json
import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

from groundstation.types import Vec3

CREW_KEY = "gs/{drone}/crew"
CREW_ALL = "gs/*/crew"
#: s: a crew state older than this (on the receiver's clock) is no longer believed
CREW_TIMEOUT_S = 0.5


def crew_key(drone: str) -> str:
    """The zenoh key ``drone``'s :class:`CrewState` is published on."""
    return CREW_KEY.format(drone=drone)


class CrewError(ValueError):
    """A crew payload that cannot be used; ``reason`` is a short counter name."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


@dataclass(frozen=True)
class CrewState:
    """One drone as its station sees it: ``position`` (m, world ENU: the mocap's or the
    autopilot's estimate), ``velocity`` (m/s, the navigator's planned velocity in flight,
    else the tracked one), ``planned`` (m, the navigation setpoint, None on the ground),
    ``phase`` (ground | arming | flying | landing), the owning ``station`` and ``body``
    (its mocap rigid body, which other stations must not take for an actor)."""

    drone: str
    station: str
    body: str
    position: Vec3
    velocity: Vec3
    planned: Vec3 | None
    phase: str
    sent: float = 0.0

    def to_json(self) -> bytes:
        return json.dumps({"drone": self.drone, "station": self.station, "body": self.body,
                           "position": list(self.position), "velocity": list(self.velocity),
                           "planned": list(self.planned) if self.planned is not None else None,
                           "phase": self.phase, "sent": self.sent}, separators=(",", ":")).encode()

    @staticmethod
    def from_json(payload: bytes | str) -> "CrewState":
        """Decode; :class:`CrewError` saying which field is wrong."""
        try:
            d = json.loads(payload)
        except (ValueError, UnicodeDecodeError) as exc:
            raise CrewError("not_json", f"crew state: not JSON ({exc})") from None
        if not isinstance(d, dict):
            raise CrewError("not_object", "crew state: not a JSON object")

        def text(key: str) -> str:
            v = d.get(key)
            if not isinstance(v, str) or not v:
                raise CrewError("bad_field", f"crew state: {key!r} must be a non-empty string, got {v!r}")
            return v

        def vec3(key: str, optional: bool = False) -> Vec3 | None:
            v = d.get(key)
            if v is None and optional:
                return None
            if (not isinstance(v, list) or len(v) != 3
                    or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                               for x in v)):
                raise CrewError("bad_field", f"crew state: {key!r} must be [x, y, z] of finite numbers, got {v!r}")
            return (float(v[0]), float(v[1]), float(v[2]))

        sent = d.get("sent", 0.0)
        if not isinstance(sent, (int, float)) or isinstance(sent, bool) or not math.isfinite(sent):
            raise CrewError("bad_field", f"crew state: 'sent' must be a finite number, got {sent!r}")
        return CrewState(text("drone"), text("station"), text("body"), vec3("position"),  # type: ignore[arg-type]
                         vec3("velocity"), vec3("planned", optional=True), text("phase"),  # type: ignore[arg-type]
                         float(sent))


@dataclass
class CrewBoard:
    """The other stations' drones, latest state each, stamped with the receiver's time."""

    timeout_s: float = CREW_TIMEOUT_S
    states: dict[str, tuple[float, CrewState]] = field(default_factory=dict)
    rejected: Counter = field(default_factory=Counter)
    heard: int = 0

    def hear(self, state: CrewState, t: float) -> None:
        """``state`` arrived at ``t`` (s, the receiver's clock)."""
        self.states[state.drone] = (t, state)
        self.heard += 1

    def reject(self, reason: str) -> None:
        self.rejected[reason] += 1

    def bodies(self) -> set[str]:
        """Every crew drone's mocap body ever heard (never an actor, even when silent)."""
        return {s.body for _, s in self.states.values()}

    def fresh(self, t: float, exclude: Any = ()) -> dict[str, tuple[float, CrewState]]:
        """The states younger than ``timeout_s`` at ``t``: drone -> (age s, state)."""
        return {n: (t - at, s) for n, (at, s) in self.states.items()
                if n not in exclude and t - at <= self.timeout_s}


def others(me: str, own: Mapping[str, tuple[Vec3, Vec3]], bodies: Mapping[str, tuple[Vec3, Vec3]],
           crew: Mapping[str, tuple[float, CrewState]],
           known: Mapping[str, str] | None = None) -> dict[str, tuple[Vec3, Vec3]]:
    """Every drone but ``me`` as the navigator keeps clear of it: name -> (position m,
    velocity m/s).

    ``own``: this station's other drones (already position and planned velocity);
    ``bodies``: mocap body -> (position, tracked velocity) of the bodies the world sees now;
    ``crew`` (:meth:`CrewBoard.fresh`): the other stations' drones heard lately;
    ``known``: drone -> mocap body of every drone known by name (station.toml's, and every
    crew drone ever heard). A drone the mocap sees is where the mocap has it, moving at the
    velocity its station plans when heard lately, else at its tracked velocity (a station
    that went silent leaves a drone in the air: still a drone to keep clear of); one the
    mocap does not see is where its station last said, extrapolated over the state's age."""
    out = {n: pv for n, pv in own.items() if n != me}
    names = dict(known or {})
    for name, (_, s) in crew.items():
        names.setdefault(name, s.body)
    for name, body in names.items():
        if name == me or name in out:
            continue
        heard = crew.get(name)
        seen = bodies.get(body)
        if seen is not None:
            out[name] = (seen[0], heard[1].velocity if heard is not None else seen[1])
        elif heard is not None:
            age, s = heard
            p = tuple(s.position[i] + s.velocity[i] * age for i in range(3))
            out[name] = (p, s.velocity)  # type: ignore[assignment]
    return out


class CrewLink:
    """Publish this station's drones on ``gs/<drone>/crew``; hear the others' on ``gs/*/crew``.

    ``own`` names the drones this process owns (their own states, echoed back by zenoh, are
    ignored); ``clock`` gives the receive stamps (the station's clock, s)."""

    def __init__(self, session: Any, board: CrewBoard, own: Any, clock: Callable[[], float]) -> None:
        self.session = session
        self.board = board
        self.own = set(own)
        self.clock = clock
        self._loop: asyncio.AbstractEventLoop | None = None
        self._sub: Any = None
        self._pubs: dict[str, Any] = {}
        self.published = 0

    def start(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._sub = self.session.declare_subscriber(CREW_ALL, self._on_sample)

    def publish(self, state: CrewState) -> None:
        pub = self._pubs.get(state.drone)
        if pub is None:
            pub = self._pubs[state.drone] = self.session.declare_publisher(crew_key(state.drone))
        pub.put(state.to_json())
        self.published += 1

    def _on_sample(self, sample: Any) -> None:  # zenoh's thread
        try:
            state: CrewState | str = CrewState.from_json(sample.payload.to_bytes())
            if str(sample.key_expr) != crew_key(state.drone):  # type: ignore[union-attr]
                state = "key_mismatch"
        except CrewError as exc:
            state = exc.reason
        try:
            self._loop.call_soon_threadsafe(self._deliver, state)  # type: ignore[union-attr]
        except RuntimeError:  # the loop is closed
            pass

    def _deliver(self, state: CrewState | str) -> None:  # the event loop's thread
        if isinstance(state, str):
            self.board.reject(state)
        elif state.drone not in self.own:
            self.board.hear(state, self.clock())

    def close(self) -> None:
        if self._sub is not None:
            self._sub.undeclare()
            self._sub = None
        for pub in self._pubs.values():
            pub.undeclare()
        self._pubs.clear()
