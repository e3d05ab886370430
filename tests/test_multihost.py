"""Several hosts over zenoh (issue 15): one mocap host, two station hosts with two drones
each, and a remote operator's host, each a network namespace this test creates.

The namespaces are joined by veth pairs among themselves only (10.77.N.0/24, star round the
mocap host; nothing reaches the host's own interfaces, nothing leaves the machine), and
every zenoh session has multicast scouting off with its endpoints listed:

* mocap host: the NatNet fake (paper-3's two actors) and ``groundstation mocap bridge``
  (NatNet -> zenoh ``mocap/<body>``), whose session is the zenoh **router** every other host
  connects to as a client;
* station hosts: two SITL fakes each (an ArduPilot and a PX4 personality), each seen by the
  motion capture as its rigid body (``groundstation sitl --mocap-zenoh drone<N>``: what the
  OptiTrack would report of the real drone), and ``groundstation fly --drones D1,D2``
  (``D3,D4``) on ``--mocap zenoh --zenoh``;
* remote host: ``groundstation remote`` playing the director's script (``D3: ...`` lines go
  to D3 on whichever station owns it), and an observer that records every drone's true pose
  (the SITL fakes' mocap bodies) and every telemetry sample.

Measured: all four drones fly their shots; the remote hears all of them; D3 (station 2)
is sent to D1's own placement (station 1) and stops ``min_separation`` short of it; killing
station 2 (SIGKILL) lands D3 and D4 through their autopilots' failsafes (ArduPilot's GCS
failsafe, FS_GCS_ENABLE 5 as a pilot sets it for indoor flight; PX4's offboard loss) while
D1 and D2 keep their shots. Skipped with the reason where namespaces cannot be made.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
import uuid
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _unavailable() -> str | None:
    if sys.platform != "linux":
        return "network namespaces are Linux's"
    if os.geteuid() != 0:
        return "creating network namespaces needs root (ip netns add)"
    if shutil.which("ip") is None:
        return "the ip tool (iproute2) is not installed"
    return None


pytestmark = pytest.mark.skipif(_unavailable() is not None, reason=str(_unavailable()))

HOSTS = ("st1", "st2", "remote")  # each joined to the mocap host by its own veth pair
MIN_SEPARATION = 1.5
# drone -> (station host, personality, port, home x, y)
DRONES = {"D1": ("st1", "ardupilot", 5760, -3.0, 1.6), "D2": ("st1", "px4", 5770, 3.0, 1.6),
          "D3": ("st2", "ardupilot", 5760, -3.0, -1.6), "D4": ("st2", "px4", 5770, 3.0, -1.6)}
SCRIPT = """\
D1: takeoff 1.6
D2: takeoff 1.6
D3: takeoff 1.6
D4: takeoff 1.6
wait 7s
D1: MS on A back
D2: MS on B right
D3: MS on A right
D4: MS on B left
wait 10s
# D1's own shot for D3, flown by the other station: D3 must stop short of D1
D3: MS on A back
wait 10s
"""
OBSERVER = r"""
import json, sys, time, zenoh
from groundstation.mocap.zenoh import ZenohConfig, open_session, decode_pose
from groundstation.telemetry import Telemetry
out = open(sys.argv[2], "w", buffering=1)
s = open_session(ZenohConfig(mode="client", listen=(), connect=(sys.argv[1],)))
def pose(sample):
    body = str(sample.key_expr).split("/", 1)[1]
    if body.startswith("drone"):
        p, ok = decode_pose(sample.payload.to_bytes())
        out.write(json.dumps({"k": "pose", "w": time.monotonic(), "body": body, "p": list(p.position)}) + "\n")
def tel(sample):
    t = Telemetry.from_json(sample.payload.to_bytes())
    out.write(json.dumps({"k": "tel", "w": time.monotonic(), "drone": t.drone, "p": t.position, "mode": t.mode,
                          "armed": t.armed, "shot": t.shot, "in_frame": t.in_frame,
                          "framing_error": t.framing_error}) + "\n")
subs = [s.declare_subscriber("mocap/**", pose), s.declare_subscriber("gs/*/telemetry", tel)]
print("observing", flush=True)
while True:
    time.sleep(1)
"""


def _warnings(log: Path) -> str:
    """A station's warnings and errors from its output (why a line of the shoot failed)."""
    lines = [x for x in log.read_text(errors="replace").splitlines() if "warning" in x.lower() or "error" in x.lower()]
    return "\n".join(lines)[-3000:]


def _ip(*args: str, ns: str | None = None) -> None:
    cmd = (["ip", "netns", "exec", ns, "ip"] if ns else ["ip"]) + list(args)
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: {r.stderr.strip()}")


class Hosts:
    """The namespaces and their veth pairs; removed on exit (the veths go with them)."""

    def __init__(self) -> None:
        tag = uuid.uuid4().hex[:6]
        self.ns = {h: f"gs-{h}-{tag}" for h in ("mocap",) + HOSTS}
        self.tag = tag

    def __enter__(self) -> "Hosts":
        made = []
        try:
            for ns in self.ns.values():
                _ip("netns", "add", ns)
                made.append(ns)
                _ip("link", "set", "lo", "up", ns=ns)
            for i, h in enumerate(HOSTS, start=1):
                a, b = f"gm{i}{self.tag}", f"gh{i}{self.tag}"
                _ip("link", "add", a, "type", "veth", "peer", "name", b)
                _ip("link", "set", a, "netns", self.ns["mocap"])
                _ip("link", "set", b, "netns", self.ns[h])
                _ip("addr", "add", f"10.77.{i}.1/24", "dev", a, ns=self.ns["mocap"])
                _ip("addr", "add", f"10.77.{i}.2/24", "dev", b, ns=self.ns[h])
                _ip("link", "set", a, "up", ns=self.ns["mocap"])
                _ip("link", "set", b, "up", ns=self.ns[h])
        except RuntimeError as exc:
            for ns in made:
                subprocess.run(["ip", "netns", "del", ns], capture_output=True)
            pytest.skip(f"cannot make the test's network namespaces here: {exc}")
        return self

    def __exit__(self, *exc) -> None:
        for ns in self.ns.values():
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)

    def router(self, host: str) -> str:
        """The mocap host's endpoint on ``host``'s link."""
        return f"tcp/10.77.{HOSTS.index(host) + 1}.1:7447"


def _write(folder: Path, files: dict[str, str]) -> str:
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        (folder / name).write_text(textwrap.dedent(text))
    return str(folder)


def _zenoh_toml(mode: str, listen=(), connect=()) -> str:
    return (f"[zenoh]\nmode = {json.dumps(mode)}\nlisten = {json.dumps(list(listen))}\n"
            f"connect = {json.dumps(list(connect))}\nmulticast_scouting = false\n")


@pytest.mark.quiet  # its figures need the machine's time: after the background flights
def test_two_station_hosts_a_mocap_host_and_a_remote_share_one_shoot(tmp_path):
    procs: dict[str, subprocess.Popen] = {}
    logs: dict[str, Path] = {}
    env = dict(os.environ, PYTHONUNBUFFERED="1", PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))

    def start(name: str, ns: str, *args: str) -> subprocess.Popen:
        logs[name] = tmp_path / f"{name}.log"
        p = subprocess.Popen(["ip", "netns", "exec", ns, sys.executable, *args], cwd=ROOT, env=env,
                             stdin=subprocess.DEVNULL, stdout=open(logs[name], "w"), stderr=subprocess.STDOUT)
        procs[name] = p
        return p

    def wait_log(name: str, text: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in logs[name].read_text(errors="replace"):
                return
            if procs[name].poll() is not None:
                break
            time.sleep(0.1)
        raise AssertionError(f"{name}: no {text!r} in {timeout} s:\n{logs[name].read_text(errors='replace')[-3000:]}")

    def tails() -> str:
        return "\n".join(f"--- {n} ---\n{p.read_text(errors='replace')[-1500:]}" for n, p in logs.items())

    with Hosts() as hosts:
        ns = hosts.ns
        try:
            # the mocap host: NatNet fake -> bridge, the bridge's session the zenoh router
            mocap_dir = _write(tmp_path / "mocap", {"mocap.toml": _zenoh_toml(
                "router", listen=[hosts.router(h) for h in HOSTS])})
            start("natnet", ns["mocap"], "-m", "groundstation", "mocap", "serve", "--scenario", "paper-3",
                  "--host", "127.0.0.1")
            start("bridge", ns["mocap"], "-m", "groundstation", "mocap", "bridge", "--from", "natnet://127.0.0.1",
                  "--to", "zenoh", "--config", mocap_dir)
            # the station hosts: SITL fakes seen by the mocap, a station owning two drones
            station_toml = "[station]\nrate_hz = 50.0\n[actors]\nnames = [\"A\", \"B\"]\n" + "".join(
                f"[drones.{d}]\nbody = \"drone{d[1]}\"\ncamera = \"fixed\"\nvehicle = \"tcp:127.0.0.1:{port}\"\n"
                for d, (_, _, port, _, _) in DRONES.items())
            for d, (host, autopilot, port, x, y) in DRONES.items():
                cfg = _write(tmp_path / d, {"mocap.toml": _zenoh_toml("client", connect=[hosts.router(host)]),
                                            # booted in 2 s (the real ones: ~40 s and ~10 s)
                                            "sitl.toml": f"[sitl]\nhome = [{x}, {y}, 0.0]\n"
                                                         f"home_heading_deg = {0.0 if x < 0 else 180.0}\n"
                                                         f"[{autopilot}]\nready_delay_s = 2.0\n"
                                                         # a pilot's setting: a lost station lands it
                                                         + ("[ardupilot.params]\nFS_GCS_ENABLE = 5\n"
                                                            if autopilot == "ardupilot" else "")})
                start(f"sitl-{d}", ns[host], "-m", "groundstation", "sitl", "--autopilot", autopilot, "--port",
                      str(port), "--sysid", d[1], "--config", cfg, "--mocap-zenoh", f"drone{d[1]}")
            for host, owned in (("st1", "D1,D2"), ("st2", "D3,D4")):
                cfg = _write(tmp_path / host, {"mocap.toml": _zenoh_toml("client", connect=[hosts.router(host)]),
                                               "station.toml": station_toml})
                for d in owned.split(","):
                    wait_log(f"sitl-{d}", "listening on", 60)
                start(host, ns[host], "-m", "groundstation", "fly", "--drones", owned, "--mocap", "zenoh", "--zenoh",
                      "--station-name", host, "--config", cfg, "--log", str(tmp_path / f"{host}.gslog"))
            # the remote host: the observer, then the director's prompt playing the script
            obs = tmp_path / "observed.jsonl"
            start("observer", ns["remote"], "-c", OBSERVER, hosts.router("remote"), str(obs))
            remote_dir = _write(tmp_path / "remote", {"mocap.toml": _zenoh_toml("client")})
            script = tmp_path / "shoot.txt"
            script.write_text(SCRIPT)
            for host in ("st1", "st2"):
                wait_log(host, "until SIGINT or SIGTERM", 90)
            start("remote", ns["remote"], "-m", "groundstation", "remote", "--connect", hosts.router("remote"),
                  "--config", remote_dir, "--wait-for", "D1,D2,D3,D4", "--script", str(script))
            wait_log("remote", "done:", 150)
            t_kill = time.monotonic()
            procs["st2"].send_signal(signal.SIGKILL)  # station 2 dies: no landing of its own
            time.sleep(16.0)
            for name in ("remote", "st1"):
                procs[name].send_signal(signal.SIGINT)
            for name in ("remote", "st1"):
                procs[name].wait(timeout=30)
        finally:
            for p in procs.values():
                if p.poll() is None:
                    p.kill()
            for p in procs.values():
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    pass

    remote_out = logs["remote"].read_text(errors="replace")
    rows = [json.loads(line) for line in obs.read_text().splitlines() if line.strip()]
    poses = [r for r in rows if r["k"] == "pose"]
    tels = [r for r in rows if r["k"] == "tel"]
    assert "heard D1, D2, D3, D4" in remote_out, tails()
    assert "0 failed" in remote_out, remote_out + "".join(f"\n--- {h}'s warnings ---\n{_warnings(logs[h])}" for h in ("st1", "st2"))
    for d in DRONES:  # the remote hears every drone of both stations
        assert f"heard {d}: " in remote_out, remote_out

    # every drone's true height, and the pairwise distances, in 0.05 s bins
    def at(body: str, w0: float, w1: float) -> list[list[float]]:
        return [r["p"] for r in poses if r["body"] == body and w0 <= r["w"] < w1]

    w_kill = t_kill  # the observer stamps on the same CLOCK_MONOTONIC (one machine, any namespace)
    bins: dict[int, dict[str, list[float]]] = {}
    for r in poses:
        bins.setdefault(int(r["w"] / 0.05), {})[r["body"]] = r["p"]
    closest = {}
    for b in bins.values():
        for i, a in enumerate(sorted(b)):
            for c in sorted(b)[i + 1:]:
                if b[a][2] > 0.3 and b[c][2] > 0.3:  # both flying
                    key = f"{a}-{c}"
                    closest[key] = min(closest.get(key, math.inf), math.dist(b[a], b[c]))
    print("closest approach (m):", json.dumps({k: round(v, 3) for k, v in sorted(closest.items())}))
    assert closest, tails()
    # separation, within and across stations; D3 was sent onto D1's placement
    assert min(closest.values()) >= MIN_SEPARATION, closest
    assert closest["drone1-drone3"] < MIN_SEPARATION + 0.6, closest  # it did come as close as allowed

    # the shots: every drone airborne and framing its subject before station 2 died
    shots = {d: [r for r in tels if r["drone"] == d and r["w"] < w_kill and r["shot"]] for d in DRONES}
    for d, rs in shots.items():
        assert rs, (d, tails())
        # a sample the station could not judge (in_frame None: no fresh pose that tick) counts as not framed
        framed = [bool(r["in_frame"]) for r in rs[len(rs) // 2:]]
        assert sum(framed) / len(framed) > 0.9, (d, sum(framed) / len(framed))
        last = next((r for r in reversed(rs) if r["p"] is not None), rs[-1])  # (None: no fresh pose that tick)
        assert last["p"] is not None and last["p"][2] > 1.0, (d, last)
    # station 2 killed: its drones land on their autopilots' failsafes; station 1's fly on
    for body in ("drone3", "drone4"):
        late = at(body, w_kill + 13.0, w_kill + 16.0)
        assert late and max(p[2] for p in late) < 0.2, (body, late[-3:] if late else None)
    for d, body in (("D1", "drone1"), ("D2", "drone2")):
        late = at(body, w_kill + 13.0, w_kill + 16.0)
        assert late and min(p[2] for p in late) > 1.0, (body, late[-3:] if late else None)
        kept = [r for r in tels if r["drone"] == d and w_kill + 5.0 <= r["w"] < w_kill + 16.0]
        assert kept and all(r["in_frame"] for r in kept), (d, kept[-3:])
