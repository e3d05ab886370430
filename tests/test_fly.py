"""``groundstation fly`` as a pilot runs it: an autopilot's own SITL (here the fake's PX4
personality, in its own process), the actors from a NatNet server (the NatNet fake, in
another), the drone's pose from its autopilot's estimate (``--drone-pose vehicle``), a
script, then the prompt at end of input."""

from __future__ import annotations

import re
import subprocess
import sys
import time

from groundstation.flightlog import read_log


def _start(args: list[str], pattern: str) -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen([sys.executable, "-m", "groundstation", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    end = time.monotonic() + 20
    while time.monotonic() < end:
        line = proc.stdout.readline()
        m = re.search(pattern, line)
        if m:
            return proc, m.group(1)
    proc.kill()
    raise AssertionError(f"{args[0]} did not start")


def test_fly_a_px4_sitl_with_actors_from_natnet_and_the_autopilots_own_pose(tmp_path):
    script = tmp_path / "take.txt"
    script.write_text("# a short take\ntakeoff 1.5\nwait 3s\nMS on A front\nwait 4s\nMS on Q\nland\nwait 3s\n")
    log = tmp_path / "fly.gslog"
    sitl, url = _start(["sitl", "--autopilot", "px4", "--port", "0"], r"listening on (tcp:\S+)")
    natnet, port = _start(["mocap", "serve", "--scenario", "paper-1", "--command-port", "0", "--data-port", "0"],
                          r"command port (\d+)")
    try:
        out = subprocess.run([sys.executable, "-m", "groundstation", "fly", "--vehicle", url, "--mocap",
                              f"natnet://127.0.0.1:{port}", "--drone-pose", "vehicle", "--script", str(script),
                              "--log", str(log)], stdin=subprocess.DEVNULL, capture_output=True, text=True,
                             timeout=120)
    finally:
        for p in (sitl, natnet):
            p.terminate()
            p.wait(10)
    assert out.returncode == 0, out.stderr[-2000:]
    records = read_log(log).records
    ops = {r["line"]: r for r in records if r["kind"] == "operator"}
    assert ops["takeoff 1.5"]["ok"] and ops["MS on A front"]["ok"] and ops["land"]["ok"], ops
    assert not ops["MS on Q"]["ok"] and "Q" in ops["MS on Q"]["reply"]
    ticks = [r for r in records if r["kind"] == "tick" and r["pose"]]
    events = [(round(r["t"], 2), r["message"]) for r in records if r["kind"] == "event"]
    assert max(r["pose"]["p"][2] for r in ticks) > 1.3, events  # it flew
    assert any(r["mode"] == "OFFBOARD" and r["armed"] for r in ticks)
    framed = [r["framing_error"] for r in ticks if r["framing_error"] is not None]
    assert framed and max(framed) < 0.3
