"""Hostile NatNet traffic for tests and benchmarks: forged, damaged and replayed datagrams.

Built from frames captured off a real stream (the fake's), so they look like Motive's:
each kind is a way a stray or hostile sender gets a datagram wrong, and :data:`EXPECTED`
is the reason the client's gate (``mocap/natnet_guard.py``) must count it under, when that
reason is unambiguous (a random bit flip or random bytes may land anywhere: "any").
``send`` paces them at a socket (datagrams/s), since a kernel that drops datagrams from a
full receive buffer would hide them from the counters.
"""

from __future__ import annotations

import dataclasses
import math
import random
import socket
import time
from typing import Sequence

from groundstation.mocap import natnet as nn

# kind -> the gate's reason (or "any" when several are possible), for datagrams sent from
# the server's own address and port; from any other port every kind is "foreign_source"
EXPECTED = {
    "truncated": "unparsable",
    "lying_count": "unparsable",
    "bit_flip": "any",
    "bad_quaternion": "bad_quaternion",
    "nan": "non_finite",
    "off_arena": "off_arena",
    "undeclared_body": "undeclared_body",
    "replay": "stale",
    "random": "any",
}
KINDS = tuple(EXPECTED)


def _with_body(frame: nn.FrameOfData, i: int, **change) -> nn.FrameOfData:
    rbs = list(frame.rigid_bodies)
    rbs[i] = dataclasses.replace(rbs[i], **change)
    return dataclasses.replace(frame, rigid_bodies=tuple(rbs))


def make(kind: str, captured: Sequence[bytes], rng: random.Random, version=(4, 1),
         undeclared_id: int = 999) -> bytes:
    """One hostile datagram of ``kind`` (see :data:`EXPECTED`) from a captured frame."""
    raw = captured[rng.randrange(len(captured))]
    if kind == "truncated":
        return raw[:rng.randrange(len(raw))]
    if kind == "bit_flip":
        b = bytearray(raw)
        bit = rng.randrange(len(b) * 8)
        b[bit // 8] ^= 1 << (bit % 8)
        return bytes(b)
    if kind == "random":
        return rng.randbytes(rng.randrange(0, 600))
    if kind == "replay":
        return raw
    frame = nn.decode(raw, version)
    assert isinstance(frame, nn.FrameOfData) and frame.rigid_bodies, "captured datagrams must be frames with bodies"
    i = rng.randrange(len(frame.rigid_bodies))
    rb = frame.rigid_bodies[i]
    if kind == "lying_count":
        b = bytearray(raw)
        # 4.1 frame: header 4, frame number 4, marker sets count+size 8, other markers
        # count+size 8: the rigid-body count is at offset 24 (its size at 28)
        n = len(frame.rigid_bodies)
        lie = rng.choice((n + 1, n - 1, n + 1000, -1, 1 << 24)) if version >= (4, 1) else n + 1
        b[24:28] = int(lie).to_bytes(4, "little", signed=True)
        return bytes(b)
    if kind == "bad_quaternion":
        s = rng.choice((0.0, 0.5, 1.5, 3.0))
        forged = _with_body(frame, i, orientation=tuple(s * q for q in rb.orientation))
    elif kind == "nan":
        bad = rng.choice((math.nan, math.inf, -math.inf))
        if rng.random() < 0.5:
            p = list(rb.position)
            p[rng.randrange(3)] = bad
            forged = _with_body(frame, i, position=tuple(p))
        else:
            q = list(rb.orientation)
            q[rng.randrange(4)] = bad
            forged = _with_body(frame, i, orientation=tuple(q))
    elif kind == "off_arena":
        p = list(rb.position)
        p[rng.randrange(3)] += rng.choice((-1, 1)) * rng.uniform(20.0, 1000.0)
        forged = _with_body(frame, i, position=tuple(p))
    elif kind == "undeclared_body":
        forged = _with_body(frame, i, id=undeclared_id + rng.randrange(100))
    else:
        raise ValueError(f"no hostile kind {kind!r} (known: {', '.join(KINDS)})")
    # forged frames jump ahead in number and time: only the value checks can catch them
    forged = dataclasses.replace(forged, frame_number=forged.frame_number + 10_000_000,
                                 timestamp=forged.timestamp + 1e6)
    return nn.encode(forged, version)


def plan(n: int, captured: Sequence[bytes], seed: int = 0, foreign_share: float = 0.2,
         pool: int = 500, version=(4, 1)) -> list[tuple[str, bool, bytes]]:
    """``n`` datagrams as (kind, from_server_port, bytes), kinds in turn; a pool of
    ``pool`` distinct datagrams per kind is cycled (building 100,000 frames one by one
    takes longer than sending them)."""
    rng = random.Random(seed)
    pools = {k: [make(k, captured, rng, version) for _ in range(pool)] for k in KINDS}
    out = []
    for j in range(n):
        kind = KINDS[j % len(KINDS)]
        out.append((kind, rng.random() >= foreign_share, pools[kind][rng.randrange(pool)]))
    return out


def send(datagrams: Sequence[tuple[str, bool, bytes]], target, server_sock: socket.socket,
         foreign_sock: socket.socket, rate: float) -> float:
    """Send them to ``target`` at ``rate`` datagrams/s (paced per 200); returns seconds."""
    t0 = time.perf_counter()
    period = 1.0 / rate
    for j, (_, own, data) in enumerate(datagrams):
        (server_sock if own else foreign_sock).sendto(data, target)
        if j % 200 == 199:
            ahead = t0 + (j + 1) * period - time.perf_counter()
            if ahead > 0:
                time.sleep(ahead)
    return time.perf_counter() - t0
