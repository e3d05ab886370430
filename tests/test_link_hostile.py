"""Issue 19, the link's own rules with real bytes (drivers/link.py, sans-IO): once a
vehicle's system id is claimed its source is pinned; a second source claiming it is
dropped and counted (one event per new source), never followed; garbage, bad CRCs and
foreign systems are counted by reason; the counters add up to what was fed."""

from __future__ import annotations

import os
import random

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from groundstation.drivers.link import DuplicateSystem, Heartbeat, LinkState

VEHICLE, SPOOF, JUNK = ("127.0.0.1", 41117), ("127.0.0.1", 50185), ("127.0.0.1", 50999)


def frame(sysid: int, msg, seq: int = 0) -> bytes:
    codec = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
    codec.seq = seq % 256
    return bytes(msg.pack(codec))


def heartbeat(sysid: int, seq: int = 0, base: int = 0) -> bytes:
    return frame(sysid, mavlink.MAVLink_heartbeat_message(2, 3, base, 4, 4, 3), seq)


def test_a_pinned_vehicle_is_never_taken_over_and_each_impostor_is_said_once():
    link = LinkState()
    link.receive_bytes(heartbeat(1), VEHICLE, 0.0)
    link.claim(1)
    assert link.is_pinned(1) and link.source_of(1) == VEHICLE
    events = []
    for i in range(500):
        events += link.receive_bytes(heartbeat(1, i, base=0), SPOOF, 0.01 * i)
    dups = [e for e in events if isinstance(e, DuplicateSystem)]
    assert len(dups) == 1 and "127.0.0.1:50185" in dups[0].message and "41117" in dups[0].message
    assert not [e for e in events if isinstance(e, Heartbeat)]  # nothing of the impostor delivered
    assert link.source_of(1) == VEHICLE
    assert link.stats.dropped["impostor source"] == 500 and link.stats.impostor_sources == 1
    # the real vehicle is still heard
    assert any(isinstance(e, Heartbeat) for e in link.receive_bytes(heartbeat(1, 7), VEHICLE, 6.0))


def test_garbage_bad_crc_and_foreign_systems_are_counted_by_reason_and_add_up():
    rng = random.Random(19)
    link = LinkState()
    link.receive_bytes(heartbeat(1), VEHICLE, 0.0)
    link.claim(1)
    bad_crc = bytearray(heartbeat(1, 3))
    bad_crc[-1] ^= 0xFF
    sent = {"garbage": 0, "bad CRC": 0, "foreign sysid": 0}
    before = dict(link.stats.dropped)  # the vehicle's own first heartbeat, heard before it was claimed
    for i in range(3000):
        kind = i % 3
        if kind == 0:
            data = bytes([rng.choice([b for b in range(256) if b not in (0xFD, 0xFE)])]) + os.urandom(rng.randint(0, 200))
            sent["garbage"] += 1
        elif kind == 1:
            data = bytes(bad_crc)
            sent["bad CRC"] += 1
        else:
            data = heartbeat(77, i)
            sent["foreign sysid"] += 1
        events = link.receive_bytes(data, JUNK, 0.001 * i)
        assert not [e for e in events if isinstance(e, Heartbeat) and e.sysid == 1]
    for reason, n in sent.items():
        assert link.stats.dropped[reason] - before[reason] == n, (reason, link.stats.dropped)
    assert link.source_of(1) == VEHICLE
