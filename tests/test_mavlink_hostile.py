"""Issue 19: hostile MAVLink on the vehicle's UDP port must not take the drone away.

The SITL fake (its own thread and loop, as a real SITL is its own process) sends to
``udp:127.0.0.1:U``; ``groundstation fly --vehicle udpin:127.0.0.1:U --drone-pose vehicle``
(a subprocess) takes off and holds ``MS on A front`` on an actor from the NatNet fake. In
one flight a second process floods U with more than 100,000 datagrams: random bytes,
HEARTBEATs of system 77, and HEARTBEAT/ATTITUDE/COMMAND_ACK claiming to be system 1 from
another port. The same flight without the flood is the reference for deadline misses.
"""

from __future__ import annotations

import math
import re
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from groundstation.fakes.sitl.server import Sitl
from groundstation.flightlog import read_log

FLOOD_S = 6.0
FAST = {"ready_delay_s": 0.2}  # ready to arm at once (as in tests/test_drivers_vehicle.py)
FLOOD_N = 108_000

FLOODER = r"""
import os, random, socket, sys, time
from pymavlink.dialects.v20 import ardupilotmega as mavlink
port, n, seconds = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
rng = random.Random(19)
junk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); junk.bind(("127.0.0.1", 0))
spoof = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); spoof.bind(("127.0.0.1", 0))
foreign = mavlink.MAVLink(None, srcSystem=77, srcComponent=1)
fake1 = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
def pack(codec, msg):
    buf = msg.pack(codec); codec.seq = (codec.seq + 1) % 256; return buf
garbage = [os.urandom(rng.randint(1, 280)) for _ in range(200)]
garbage += [b"\xfd" + os.urandom(rng.randint(11, 60)) for _ in range(100)]  # a start byte, then noise
bad_crc = bytearray(pack(fake1, mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 3, 3))); bad_crc[-1] ^= 0xFF
kinds = []
for i in range(64):
    kinds.append((junk, garbage[i % len(garbage)]))
    kinds.append((junk, pack(foreign, mavlink.MAVLink_heartbeat_message(2, 3, 128, 4, 4, 3))))
    kinds.append((spoof, pack(fake1, mavlink.MAVLink_heartbeat_message(2, 3, 0, 9, 3, 3))))  # disarmed, LAND
    kinds.append((spoof, pack(fake1, mavlink.MAVLink_attitude_message(0, 1.0, 1.0, 1.0, 0, 0, 0))))
    kinds.append((spoof, pack(fake1, mavlink.MAVLink_command_ack_message(400, 4))))
    kinds.append((junk, bytes(bad_crc)))
dest = ("127.0.0.1", port)
t0 = time.monotonic(); sent = 0; errors = 0
while sent < n:
    sock, data = kinds[sent % len(kinds)]
    try:
        sock.sendto(data, dest)
    except OSError:
        errors += 1
    sent += 1
    if sent % 200 == 0:
        ahead = t0 + seconds * sent / n - time.monotonic()
        if ahead > 0:
            time.sleep(ahead)
print(sent, errors, round(time.monotonic() - t0, 2), spoof.getsockname()[1], flush=True)
"""


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(args: list[str], pattern: str) -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen([sys.executable, "-m", "groundstation", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    end = time.monotonic() + 20
    while time.monotonic() < end:
        m = re.search(pattern, proc.stdout.readline())
        if m:
            return proc, m.group(1)
    proc.kill()
    raise AssertionError(f"{args[0]} did not start")


def _fly(tmp: Path, natnet_port: str, flood: bool) -> dict:
    """One take (takeoff, the shot held, land); with ``flood``, the flood once the shot is held."""
    port = _free_udp_port()
    sitl = Sitl(autopilot="ardupilot", port=0, outs=(f"udp:127.0.0.1:{port}",), overrides=FAST)
    sitl.start_in_thread()
    script = tmp / f"take-{flood}.txt"
    script.write_text("takeoff 1.5\nwait 2s\nMS on A front\nwait 4s\nwait 7s\nland\nwait 5s\n")
    log = tmp / f"fly-{flood}.gslog"
    fly = subprocess.Popen([sys.executable, "-m", "groundstation", "fly", "--vehicle", f"udpin:127.0.0.1:{port}",
                            "--mocap", f"natnet://127.0.0.1:{natnet_port}", "--drone-pose", "vehicle",
                            "--script", str(script), "--log", str(log)],
                           stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    result: dict = {"flood": None}
    try:
        out = []
        end = time.monotonic() + 30
        while sitl.truth().position[2] < 1.2:  # the takeoff is done: then wait 3 s, the shot, 5 s
            assert time.monotonic() < end and fly.poll() is None, "no takeoff"
            time.sleep(0.05)
        time.sleep(6.0)  # 2 s, the shot, 4 s of it: held
        before = sitl.stats["messages_in"]
        t_start, wall_start = time.monotonic(), time.time()
        if flood:
            flooder = subprocess.run([sys.executable, "-c", FLOODER, str(port), str(FLOOD_N), str(FLOOD_S)],
                                     capture_output=True, text=True, timeout=60)
            assert flooder.returncode == 0, flooder.stderr
            sent, errors, took, spoof_port = flooder.stdout.split()
            result["flood"] = {"sent": int(sent), "errors": int(errors), "s": float(took), "spoof_port": int(spoof_port)}
        else:
            time.sleep(FLOOD_S)
        t_end, wall_end = time.monotonic(), time.time()
        result["fake_messages_in_per_s"] = (sitl.stats["messages_in"] - before) / (t_end - t_start)
        rest, _ = fly.communicate(timeout=90)
        out.append(rest)
        result["stdout"] = "".join(out)
        result["returncode"] = fly.returncode
        result["fake"] = sitl.stats
    finally:
        if fly.poll() is None:
            fly.kill()
        sitl.stop_thread()
    records = read_log(log).records
    result["records"] = records
    ops = {r["line"]: r for r in records if r["kind"] == "operator"}
    result["ops"] = ops
    ticks = [r for r in records if r["kind"] == "tick"]
    # the flood's window on the flight log's clock, by the log's own wall-clock anchor (the
    # tlog record: wall = wall0 + (t - t0) / speed, groundstation/flightlog.py)
    anchor = next(r for r in records if r["kind"] == "tlog")
    lo = anchor["t0"] + (wall_start - anchor["wall0"]) * anchor.get("speed", 1.0)
    hi = anchor["t0"] + (wall_end - anchor["wall0"]) * anchor.get("speed", 1.0)
    held = [r for r in ticks if r["pose"] and r["goal"] and r["shot"] == "MS on A front" and lo <= r["t"] <= hi]
    result["ticks"], result["held"] = ticks, held
    period = 1 / 50.0
    result["misses"] = sum(1 for r in ticks if r["lateness"] > period)
    result["events"] = [r["message"] for r in records if r["kind"] == "event"]
    return result


def _displacement(run: dict) -> float:
    """The drone's largest distance from where the shot places it while it holds the shot."""
    worst = 0.0
    for r in run["held"]:
        worst = max(worst, math.dist(r["pose"]["p"], r["goal"]["p"]))
    return worst


@pytest.mark.quiet  # its figures need the machine's time: after the background flights
def test_a_flood_of_garbage_foreign_and_spoofed_mavlink_does_not_take_the_drone(tmp_path):
    natnet, nport = _start(["mocap", "serve", "--scenario", "paper-1", "--command-port", "0", "--data-port", "0"],
                           r"command port (\d+)")
    try:
        quiet = _fly(tmp_path, nport, flood=False)
        hostile = _fly(tmp_path, nport, flood=True)
    finally:
        natnet.terminate()
        natnet.wait(10)
    for run in (quiet, hostile):
        assert run["returncode"] == 0, run["stdout"][-3000:]
        ops = run["ops"]
        assert ops["takeoff 1.5"]["ok"] and ops["MS on A front"]["ok"], ops
        assert ops["land"]["ok"], (ops["land"].get("reply"), run["events"][-20:])
    flood = hostile["flood"]
    assert flood["sent"] >= 100_000 and flood["errors"] < flood["sent"] // 100, flood
    # setpoints kept reaching the fake at the stream's rate during the flood (50 Hz + heartbeats)
    assert hostile["fake_messages_in_per_s"] > 40, hostile["fake_messages_in_per_s"]
    # the station saw the flood, counted it by reason, reported the impostor once
    events = hostile["events"]
    impostor = [e for e in events if "pinned at 127.0.0.1:" in e]
    assert len(impostor) == 1 and f"127.0.0.1:{flood['spoof_port']}" in impostor[0], impostor
    dropped = [e for e in events if e.startswith("MAVLink dropped:")]
    last = dropped[-1]
    counts = {k.strip(): int(v) for k, v in re.findall(r"([a-zA-Z ]+?) (\d+)(?:,|$| \()", last.split(": ", 1)[1])}
    # most of the flood reached the station and was counted, each datagram by its reason, in
    # the flood's own mix (half spoofed from the impostor, a sixth each foreign, garbage and
    # bad CRC); shares, not counts: a slower machine drops more of the flood in the kernel
    reasons = ("impostor source", "foreign sysid", "garbage", "bad CRC")
    total = sum(counts.get(k, 0) for k in reasons)
    assert total >= 0.6 * flood["sent"], (total, flood["sent"], last)
    share = {k: counts.get(k, 0) / total for k in reasons}
    assert 0.45 <= share["impostor source"] <= 0.55, (share, last)
    assert all(0.12 <= share[k] <= 0.21 for k in reasons[1:]), (share, last)
    assert not any("setpoint stream stopped" in e or "refused" in e and "system id" in e for e in events), events
    # it held the shot within 0.3 m through the flood, and landed disarmed
    for run in (quiet, hostile):
        assert len(run["held"]) > 0.8 * 50 * FLOOD_S, len(run["held"])  # it ticked through the window
        assert _displacement(run) < 0.3, _displacement(run)
        assert any("landed and disarmed" in e for e in run["events"]), run["events"][-10:]
    assert hostile["misses"] <= max(3, 2 * quiet["misses"]), (hostile["misses"], quiet["misses"])
    print(f"\nflood: {flood['sent']} datagrams in {flood['s']} s; displacement quiet "
          f"{_displacement(quiet):.3f} m, flood {_displacement(hostile):.3f} m; deadline misses quiet "
          f"{quiet['misses']}, flood {hostile['misses']}; fake got {hostile['fake_messages_in_per_s']:.0f} msg/s")
