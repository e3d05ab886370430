"""Hostile MAVLink absorbed per second on one core (a script, not a test): writes
benchmarks/results/mavlink_hostile.json.

The link state (groundstation/drivers/link.py, sans-IO: the part of the driver that every
datagram goes through) fed a mix like tests/test_mavlink_hostile.py's flood: random bytes,
bad-CRC heartbeats, HEARTBEATs of a foreign system, and HEARTBEAT / ATTITUDE / COMMAND_ACK
claiming to be the pinned vehicle from another port; and the same with only the vehicle's
own traffic, for comparison. Datagrams per second, best of 3.

Run: ``python benchmarks/bench_mavlink_hostile.py``.
"""

from __future__ import annotations

import json
import os
import random
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from groundstation.drivers.link import LinkState  # noqa: E402

VEHICLE, SPOOF, JUNK = ("127.0.0.1", 41117), ("127.0.0.1", 50185), ("127.0.0.1", 50999)


def frames(sysid: int, msgs) -> list[bytes]:
    codec = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
    out = []
    for m in msgs:
        out.append(bytes(m.pack(codec)))
        codec.seq = (codec.seq + 1) % 256
    return out


def mix(n: int) -> list[tuple[bytes, tuple]]:
    rng = random.Random(19)
    hb = mavlink.MAVLink_heartbeat_message(2, 3, 0, 9, 3, 3)
    spoof = frames(1, [hb, mavlink.MAVLink_attitude_message(0, 1.0, 1.0, 1.0, 0, 0, 0),
                       mavlink.MAVLink_command_ack_message(400, 4)] * 30)
    foreign = frames(77, [mavlink.MAVLink_heartbeat_message(2, 3, 128, 4, 4, 3)] * 30)
    bad = bytearray(frames(1, [hb])[0])
    bad[-1] ^= 0xFF
    garbage = [os.urandom(rng.randint(1, 280)) for _ in range(100)]
    kinds = [(g, JUNK) for g in garbage] + [(s, SPOOF) for s in spoof] + [(f, JUNK) for f in foreign] \
        + [(bytes(bad), JUNK)] * 30
    return [kinds[rng.randrange(len(kinds))] for _ in range(n)]


def own(n: int) -> list[tuple[bytes, tuple]]:
    msgs = frames(1, [mavlink.MAVLink_attitude_message(0, 0.1, 0.1, 0.1, 0, 0, 0)] * n)
    return [(m, VEHICLE) for m in msgs]


def rate(data: list[tuple[bytes, tuple]]) -> float:
    best = 0.0
    for _ in range(3):
        link = LinkState()
        link.receive_bytes(frames(1, [mavlink.MAVLink_heartbeat_message(2, 3, 0, 4, 4, 3)])[0], VEHICLE, 0.0)
        link.claim(1)
        t0 = time.perf_counter()
        for i, (d, src) in enumerate(data):
            link.receive_bytes(d, src, i * 1e-5)
        best = max(best, len(data) / (time.perf_counter() - t0))
    return best


def main() -> None:
    n = 100_000
    out = {"datagrams": n, "hostile_per_s": round(rate(mix(n))), "own_traffic_per_s": round(rate(own(n))),
           "python": sys.version.split()[0]}
    res = Path(__file__).resolve().parent / "results"
    res.mkdir(exist_ok=True)
    (res / "mavlink_hostile.json").write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
