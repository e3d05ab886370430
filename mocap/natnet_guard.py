"""The NatNet edge: which datagrams may become frames (sans-IO: addresses, bytes, values in).

A NatNet stream is plain UDP: anything on the host or the network can send to the
client's socket, and a parser that does not crash is not enough (issue 19: 14,600 hostile
datagrams out of 100,000 parsed as frames and went into a take, NaN and off-arena poses
with them). :class:`NatNetGate` decides, per datagram, in this order, and counts each
rejection under one reason (:data:`REASONS`):

1. ``foreign_source``: not from the server we connected to (unicast: its address and the
   command port that answered the handshake; multicast: its address, any port).
2. ``unparsable``: the parser's truncated / malformed / unknown id (:class:`ParseStats`).
3. ``unexpected``: a well-formed message we did not ask for (a model definition nobody
   requested, a server info after the handshake...): it must not rename bodies.
4. Values of every tracked rigid body, before anyone records or tracks them:
   ``non_finite`` (NaN/inf position, quaternion, error or timestamp), ``bad_quaternion``
   (|norm - 1| > tolerance), ``off_arena`` (ENU position outside the arena by more than
   the margin, m), ``undeclared_body`` (an id the model definition never declared).
   The whole frame goes: one impossible value says the datagram is corrupt or forged, and
   its other bodies are no more trustworthy. The tracker's own checks stay behind this.
5. Order (:class:`FrameOrder`): ``duplicate`` (the frame number repeats) and ``stale``
   (the frame number or Motive's timestamp does not move forward).

Values are checked before order so that the reason is unambiguous for a forged frame,
and a rejected frame never moves the order state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Iterable, Sequence

from groundstation.mocap.natnet import FrameOfData, Message, ModelDef, NatNetParser

Bounds = tuple[tuple[float, float, float], tuple[float, float, float]]

REASONS = ("foreign_source", "unparsable", "unexpected", "non_finite", "bad_quaternion", "off_arena",
           "undeclared_body", "stale", "duplicate", "overflow")


@dataclass(frozen=True)
class NatNetCounters:
    """What the gate did with every datagram it saw: ``accepted`` frames, the other
    messages it passed (``messages``), one counter per rejection reason, and ``restarts``
    (a server restart accepted after a silence; not a rejection)."""

    accepted: int = 0
    messages: int = 0
    foreign_source: int = 0
    unparsable: int = 0
    unexpected: int = 0
    non_finite: int = 0
    bad_quaternion: int = 0
    off_arena: int = 0
    undeclared_body: int = 0
    stale: int = 0
    duplicate: int = 0
    overflow: int = 0
    restarts: int = 0

    @property
    def rejected(self) -> int:
        return sum(getattr(self, r) for r in REASONS)

    def as_dict(self) -> dict[str, int]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def summary(self) -> str:
        """One line: accepted, then every non-zero rejection, e.g. for ``status``."""
        bad = ", ".join(f"{r.replace('_', ' ')} {getattr(self, r)}" for r in REASONS if getattr(self, r))
        return f"{self.accepted} frames accepted, {self.rejected} rejected" + (f" ({bad})" if bad else "")


@dataclass(frozen=True)
class EdgeLimits:
    """What a pose may be. ``bounds``: ENU box (m) a position must lie in (None: no check),
    already widened by the margin; ``quaternion_tolerance``: allowed |norm - 1| (the
    tracker's default, mocap.toml [tracker]); ``restart_after_s``: seconds without an
    accepted frame after which a frame that goes back is taken as a server restart."""

    bounds: Bounds | None = None
    quaternion_tolerance: float = 0.05
    restart_after_s: float = 2.0

    @classmethod
    def from_arena(cls, size: Sequence[float], margin: float, **kw) -> "EdgeLimits":
        """The arena of arena.toml (origin at the floor's centre, ENU, ``size`` m) plus
        ``margin`` m on every side (below the floor too: a marker may sit under z = 0)."""
        sx, sy, sz = (float(v) for v in size)
        m = float(margin)
        return cls(((-sx / 2 - m, -sy / 2 - m, -m), (sx / 2 + m, sy / 2 + m, sz + m)), **kw)


_isfinite = math.isfinite


def check_values(frame: FrameOfData, declared: frozenset[int] | set[int] | None, limits: EdgeLimits) -> str | None:
    """The rejection reason for a frame's values, or None when every tracked body is sane.

    Untracked bodies (tracking-valid clear) carry no pose anyone uses; only their id is
    checked. ``declared`` None skips the id check (no model definition yet)."""
    if not _isfinite(frame.timestamp):
        return "non_finite"
    tol = limits.quaternion_tolerance
    b = limits.bounds
    for rb in frame.rigid_bodies:
        if declared is not None and rb.id not in declared:
            return "undeclared_body"
        if not rb.params & 0x01:
            continue
        x, y, z = rb.position
        w, qx, qy, qz = rb.orientation
        if not (_isfinite(x) and _isfinite(y) and _isfinite(z) and _isfinite(w) and _isfinite(qx)
                and _isfinite(qy) and _isfinite(qz) and _isfinite(rb.mean_error)):
            return "non_finite"
        if abs(math.sqrt(w * w + qx * qx + qy * qy + qz * qz) - 1.0) > tol:
            return "bad_quaternion"
        if b is not None:
            e, n, u = x, -z, y  # Motive (x, y up, z) -> ENU (groundstation/frames.py motive_to_enu)
            lo, hi = b
            if not (lo[0] <= e <= hi[0] and lo[1] <= n <= hi[1] and lo[2] <= u <= hi[2]):
                return "off_arena"
    return None


class FrameOrder:
    """Frame numbers and Motive timestamps must both move forward.

    Frame numbers are int32 on the wire and compared modulo 2**32 (serial-number
    arithmetic, RFC 1982): 2**31 - 1 -> -2**31 is a step forward, anything more than 2**31
    back is back; more than ``max_jump`` (2**24: 39 h at 120 Hz) ahead is not this
    stream's next frame either (a flipped high bit) and counts as stale. Timestamps (s)
    must grow strictly (both 0: a server that does not stamp,
    not checked). A server restart starts both again near 0: a frame that goes back is
    accepted as a restart only when no frame was accepted for ``restart_after_s`` seconds
    (receive time); during a live stream it is a replay. Trade-off, documented in the
    README: after such a silence the first frame from the server's address wins, forged
    or not; the source check is the defence there.
    """

    def __init__(self, restart_after_s: float = 2.0, max_jump: int = 1 << 24):
        self.restart_after_s = float(restart_after_s)
        self.max_jump = int(max_jump)
        self.number: int | None = None
        self.stamp = 0.0
        self.t = 0.0
        self.restarts = 0

    def check(self, number: int, stamp: float, t: float) -> str | None:
        """None (and the state moves on) for a frame in order, else "duplicate" or "stale"."""
        if self.number is not None:
            d = (number - self.number) & 0xFFFFFFFF
            back = d == 0 or d > self.max_jump or (not stamp > self.stamp and (stamp or self.stamp))
            if back:
                if t - self.t < self.restart_after_s:
                    return "duplicate" if d == 0 and stamp == self.stamp else "stale"
                self.restarts += 1
        self.number, self.stamp, self.t = number, stamp, t
        return None


class NatNetGate:
    """Source, parse, expectation, values and order checks over one parser, with counters.

    The client calls :meth:`feed` per datagram; nothing here touches a socket or a clock.
    """

    def __init__(self, parser: NatNetParser, limits: EdgeLimits | None = None):
        self.parser = parser
        self.limits = limits or EdgeLimits()
        self.order = FrameOrder(self.limits.restart_after_s)
        self.peer: tuple[str, int | None] | None = None
        self.declared: frozenset[int] | None = None
        self.expect_model = False
        self.handshake = True
        self._n = dict.fromkeys(("accepted", "messages") + REASONS, 0)

    def set_peer(self, host: str, port: int | None) -> None:
        """Accept datagrams only from ``host`` (an IPv4 address) and, when given, ``port``."""
        self.peer = (host, port)

    def declare(self, ids: Iterable[int]) -> None:
        self.declared = frozenset(ids)

    def count(self, reason: str, n: int = 1) -> None:
        self._n[reason] += n

    @property
    def counters(self) -> NatNetCounters:
        return NatNetCounters(restarts=self.order.restarts, **self._n)

    def feed(self, data: bytes, addr, t: float) -> Message | None:
        """The message a datagram from ``addr`` (host, port) received at ``t`` (s) carries,
        or None when rejected (counted). Frames are checked only once :meth:`declare` was
        called: before that the caller holds them (``check_frame``)."""
        peer = self.peer
        if peer is not None and (addr[0] != peer[0] or (peer[1] is not None and addr[1] != peer[1])):
            self._n["foreign_source"] += 1
            return None
        msg = self.parser.feed(data)
        if msg is None:
            self._n["unparsable"] += 1
            return None
        if isinstance(msg, FrameOfData):
            if self.declared is None:
                return msg
            return msg if self.check_frame(msg, t) else None
        if isinstance(msg, ModelDef):
            if not self.expect_model:
                self._n["unexpected"] += 1
                return None
            self.expect_model = False
        elif not self.handshake:
            self._n["unexpected"] += 1
            return None
        self._n["messages"] += 1
        return msg

    def check_frame(self, frame: FrameOfData, t: float) -> bool:
        """True (counted accepted) when the frame's values and order are sane."""
        reason = check_values(frame, self.declared, self.limits)
        if reason is None:
            reason = self.order.check(frame.frame_number, frame.timestamp, t)
        if reason is not None:
            self._n[reason] += 1
            return False
        self._n["accepted"] += 1
        return True
