"""NatNet benchmark (a script, not a test): parse rate and loopback latency.

Writes benchmarks/results/natnet.json: NAT_FRAMEOFDATA frames parsed per second with 10
rigid bodies (one core, per version), and the latency from a packet leaving the fake
(its transmit stamp, monotonic ns) to the PoseFrame in the client and on to the
tracker's WorldState update (median, p99, ms).
Run: python benchmarks/bench_natnet.py
"""

from __future__ import annotations

import asyncio
import json
import platform
import statistics
import time
from pathlib import Path

from groundstation.fakes.natnet import NatNetServer
from groundstation.types import Pose
from groundstation.world import Tracker, load_tracker_config
from groundstation.mocap import natnet as nn


def parse_rate(version, n_bodies: int = 10, seconds: float = 1.0) -> float:
    frame = nn.FrameOfData(1, tuple(nn.RigidBody(i, (0.1 * i, 1.0, 2.0), (1.0, 0.0, 0.0, 0.0), 0.001, 1)
                                    for i in range(n_bodies)), timestamp=1.0)
    raw = nn.encode(frame, version)
    parser = nn.NatNetParser(version)
    names = {i: f"b{i}" for i in range(n_bodies)}
    n = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(1000):
            nn.frame_to_poses(parser.feed(raw), names, 0.0)
        n += 1000
    return n / (time.perf_counter() - t0)


async def latency(n_frames: int = 1000, rate_hz: float = 240.0) -> dict:
    bodies = {f"b{i}": (lambda t, i=i: Pose.from_heading(t, (0.1 * i, 0.0, 1.0), 0.0)) for i in range(10)}
    lat, world = [], []
    tracker = Tracker(load_tracker_config())
    async with NatNetServer(bodies, rate_hz=rate_hz) as srv:
        async with nn.NatNetClient("127.0.0.1", srv.command_port) as c:
            it = c.frames()
            await it.__anext__()
            while len(lat) < n_frames:
                f = await it.__anext__()
                lat.append((f.t * 1e9 - f.timing.transmit) / 1e6)  # both time.monotonic: same host
                tracker.update(f)
                world.append((time.monotonic_ns() - f.timing.transmit) / 1e6)
            await it.aclose()
            stats = c.stats
    lat.sort()
    world.sort()
    return {"frames": len(lat), "median_ms": statistics.median(lat), "p99_ms": lat[int(0.99 * len(lat)) - 1],
            "max_ms": lat[-1], "to_worldstate_median_ms": statistics.median(world),
            "to_worldstate_p99_ms": world[int(0.99 * len(world)) - 1], "rejected": stats.rejected}


def main() -> None:
    out = {"python": platform.python_version(), "machine": platform.machine(),
           "parse_frames_per_s_10_bodies": {f"{v[0]}.{v[1]}": round(parse_rate(v)) for v in nn.SUPPORTED_VERSIONS},
           "loopback_latency": asyncio.run(latency())}
    path = Path(__file__).resolve().parent / "results" / "natnet.json"
    path.parent.mkdir(exist_ok=True)
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
