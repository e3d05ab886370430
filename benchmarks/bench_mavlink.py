"""MAVLink driver benchmark (a script, not a test): writes benchmarks/results/mavlink.json.

* setpoints encoded and sent per second on one core: ``AttitudeStream.send`` (checks,
  yaw integration, SET_ATTITUDE_TARGET encoding, UDP sendto) in a tight loop, and the
  bare dialect encoder + pack for comparison;
* round-trip latency on loopback: COMMAND_LONG -> COMMAND_ACK and PARAM_REQUEST_READ ->
  PARAM_VALUE through the whole driver (reader thread, event loop) against a minimal
  responder thread speaking real MAVLink on 127.0.0.1 (median and p99, ms).

Run: ``python benchmarks/bench_mavlink.py``.
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import socket
import statistics
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from groundstation.drivers.ardupilot import ArduPilotDialect  # noqa: E402
from groundstation.drivers.vehicle import Vehicle  # noqa: E402
from groundstation.types import AttitudeCommand  # noqa: E402


class Responder(threading.Thread):
    """A tiny MAVLink peer: heartbeats and ATTITUDE at 10 Hz, answers commands and params."""

    def __init__(self, gcs_port: int) -> None:
        super().__init__(daemon=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.dest = ("127.0.0.1", gcs_port)
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.stop = threading.Event()

    def send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self.dest)

    def run(self) -> None:
        next_beat = 0.0
        while not self.stop.is_set():
            now = time.monotonic()
            if now >= next_beat:
                self.send(mavlink.MAVLink_heartbeat_message(2, 3, 0, 20, 3, 3))
                self.send(mavlink.MAVLink_attitude_message(0, 0, 0, 0.3, 0, 0, 0))
                next_beat = now + 0.1
            try:
                data, _ = self.sock.recvfrom(65535)
            except socket.timeout:
                continue
            for msg in self.parser.parse_buffer(data) or []:
                kind = msg.get_type()
                if kind == "COMMAND_LONG":
                    self.send(mavlink.MAVLink_command_ack_message(msg.command, 0))
                elif kind == "PARAM_REQUEST_READ":
                    self.send(mavlink.MAVLink_param_value_message(b"GUID_TIMEOUT", 3.0, 9, 1, 0))


def encode_rate(seconds: float = 1.0) -> float:
    d = ArduPilotDialect()
    codec = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        cmd = AttitudeCommand(n * 0.02, 0.05, -0.05, 0.1, 0.2)
        d.encode(cmd, 0.3, n, 1, 1).pack(codec)
        n += 1
    return n / (time.perf_counter() - t0)


async def main() -> dict:
    port_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    port_sock.bind(("127.0.0.1", 0))
    port = port_sock.getsockname()[1]
    port_sock.close()
    responder = Responder(port)
    responder.start()
    vehicle = await Vehicle.connect(f"udpin:127.0.0.1:{port}", timeout=5.0, setup=False)
    try:
        # round trips
        cmd_times, param_times = [], []
        for _ in range(300):
            t0 = time.perf_counter()
            await vehicle.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, 148)
            cmd_times.append((time.perf_counter() - t0) * 1e3)
            t0 = time.perf_counter()
            await vehicle.get_param("GUID_TIMEOUT")
            param_times.append((time.perf_counter() - t0) * 1e3)
        # stream throughput on this core
        clock = vehicle._clock
        async with vehicle.attitude_stream(rate_hz=10.0) as stream:  # 0.1 s staleness: no false stops under load
            n, t0 = 0, time.perf_counter()
            last = 0.0
            while time.perf_counter() - t0 < 1.0:
                t = max(clock(), last + 1e-9)
                stream.send(AttitudeCommand(t, 0.05, -0.05, 0.1, 0.2))
                last = t
                n += 1
            stream_rate = n / (time.perf_counter() - t0)
    finally:
        await vehicle.close()
        responder.stop.set()

    def summary(xs):
        xs = sorted(xs)
        return {"median_ms": statistics.median(xs), "p99_ms": xs[min(len(xs) - 1, math.ceil(0.99 * len(xs)) - 1)],
                "samples": len(xs)}

    return {
        "setpoints_per_s_per_core": {"stream_send": stream_rate, "encode_and_pack": encode_rate()},
        "round_trip_loopback": {"command_long_ack": summary(cmd_times), "param_read": summary(param_times)},
        "python": sys.version.split()[0],
        "cpu_count": os.cpu_count(),
    }


if __name__ == "__main__":
    result = asyncio.run(main())
    out = Path(__file__).resolve().parent / "results" / "mavlink.json"
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
