"""Issue 15: N drones and M actors in ONE station process, pinned to one core.

For each N (default 1, 5, 10, 20) a fresh station process (this file with ``--one N``)
pins itself to core 0 and starts the world process (benchmarks/bench_world.py: N SITL
fakes and the NatNet fake with the N drones' and M actors' bodies, pinned to core 1). The
station is groundstation.runtime's own: ``connect_station`` over TCP MAVLink to each SITL,
``run_mocap`` on NatNet over UDP, one DroneLoop per drone at ``--rate`` (100 Hz). Every
drone takes off (1.6 m) and hovers (``--shot``: each flies ``MS on A<k>`` instead, k the
drone's number modulo M); after ``--settle`` s the counters are reset and ``--seconds`` s
are measured:

* ``tick_cpu_ms``: main-thread CPU (time.thread_time_ns) per DroneLoop.tick, mean and p99,
  and ``process_cpu_ms_per_drone_tick``: the whole process's CPU (time.process_time, all
  threads: the drivers' reader and writer threads, NatNet, the tracker) over the window /
  ticks;
* ``split_ms``: mean per tick of each phase (the off-by-default ``profile`` hooks of
  Runtime and DroneLoop: tracker update per frame, tracker state per tick, supervisor,
  planner, navigator, estimator+controller, encode+send, publish (telemetry, framing));
* ``deadline_misses``, ``lateness_p99_ms`` (DroneLoop.stats);
* ``latency_ms``: mocap to setpoint on the wire: from the receive stamp (NatNet client's
  monotonic time at the datagram) of the newest frame fed to the tracker before the tick
  began, to the moment that tick's SET_ATTITUDE_TARGET bytes are handed to the TCP socket
  (by the ticking thread itself when the socket takes them at once, else by the driver's
  writer thread); median, p99; ``tick_to_wire_ms`` the same from the tick's start;
* ``maxrss_mb`` (resource.getrusage), the world process's CPU share (did it keep up).

``python benchmarks/bench_station.py [--drones 1,5,10,20] [--actors 10] [--seconds 60]
[--markdown]`` writes benchmarks/results/station.json.
"""

from __future__ import annotations

import argparse
import asyncio
import collections
import json
import math
import os
import resource
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
RESULTS = ROOT / "benchmarks" / "results" / "station.json"
SET_ATTITUDE_TARGET = 82
PHASES = ("tracker_update", "tracker_state", "supervisor", "planner", "navigator", "estimator_controller",
          "encode_send", "publish")


def pct(xs, q):
    if not xs:
        return None
    s = sorted(xs)
    return s[min(len(s) - 1, max(0, int(math.ceil(q * len(s))) - 1))]


def msgid(buf: bytes) -> int | None:
    if len(buf) >= 10 and buf[0] == 0xFD:
        return buf[7] | (buf[8] << 8) | (buf[9] << 16)
    if len(buf) >= 6 and buf[0] == 0xFE:
        return buf[5]
    return None


def proc_cpu_s(pid: int) -> float:
    try:
        f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return math.nan


def core_times(cpu: int) -> tuple[float, dict[str, float]] | None:
    """/proc/stat's counters of one core (s): total and by kind (user, system, softirq, ...)."""
    names = ("user", "nice", "system", "idle", "iowait", "irq", "softirq", "steal")
    try:
        for line in Path("/proc/stat").read_text().splitlines():
            if line.startswith(f"cpu{cpu} "):
                v = [int(x) / os.sysconf("SC_CLK_TCK") for x in line.split()[1:9]]
                return sum(v), dict(zip(names, v))
    except OSError:
        pass
    return None


def core_busy(a, b) -> dict | None:
    """What the core did between two :func:`core_times`: the share of each kind, and busy."""
    if a is None or b is None or b[0] <= a[0]:
        return None
    span = b[0] - a[0]
    out = {k: (b[1][k] - a[1][k]) / span for k in a[1]}
    out["busy"] = 1.0 - out["idle"] - out["iowait"]
    return {k: round(v, 3) for k, v in out.items() if v or k == "busy"}


# --------------------------------------------------------------------------- one N


async def run_one(n: int, m: int, seconds: float, settle: float, rate: float, shot: bool,
                  physics_hz: float, cpu: int, min_separation: float = 0.5) -> dict:
    from groundstation.clock import Clock, monotonic
    from groundstation.config import load_config
    from groundstation.mocap import natnet as nn
    from groundstation.runtime import DroneConfig, connect_station, load_station_config

    last_rx = [None]  # receive stamp (monotonic s) of the newest frame handed to the tracker
    orig_frames = nn.NatNetClient.frames

    async def frames(self):
        async for f in orig_frames(self):
            last_rx[0] = f.t
            yield f
    nn.NatNetClient.frames = frames  # this process only: the stamp, nothing else changes

    cmd = [sys.executable, str(ROOT / "benchmarks" / "bench_world.py"), "--drones", str(n), "--actors", str(m),
           "--physics-hz", str(physics_hz), "--cpu", str(1 - cpu if cpu in (0, 1) else -1)]
    world = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        ports = json.loads(world.stdout.readline())
        base = load_station_config(None)
        camera = base.drones[0].camera if base.drones else ""
        drones = tuple(DroneConfig(name, ports["bodies"][name], camera, f"tcp:127.0.0.1:{port}")
                       for name, port in ports["mavlink"].items())
        actors = tuple(f"A{i + 1}" for i in range(m))
        cfg = replace(base, drones=drones, actors=actors, rate_hz=rate)
        clock = Clock(1.0)
        rt = await connect_station(cfg, load_config(None), clock, {d.name: d.vehicle for d in drones},
                                   config_dir=None, log_path=None, meta={"command": "bench_station"})
        # the drones wait 0.8 m apart (bench_world.py): small drones' separation, not the
        # shipped 1.5 m, or every drone starts inside its neighbours' barriers
        rt.navigator_config = replace(rt.navigator_config, min_separation=min_separation)
        mocap = asyncio.get_running_loop().create_task(rt.run_mocap(f"natnet://127.0.0.1:{ports['natnet']}"))
        await rt.start()
        bodies = {d.body for d in drones} | set(actors)
        end = time.monotonic() + 15.0
        while time.monotonic() < end:
            w = rt.world(clock.now())
            if bodies <= set(w.bodies) and all(clock.now() - w.bodies[b].t < 0.1 for b in bodies):
                break
            await asyncio.sleep(0.05)
        else:
            raise RuntimeError("no mocap of every body within 15 s")
        await asyncio.sleep(1.0)
        replies = await asyncio.gather(*(rt.execute("takeoff 1.6", d.name) for d in drones))
        failed = [f"{r.drone}: {r.message}" for r in replies if not r.ok]
        await asyncio.sleep(3.0)
        if shot:
            replies = await asyncio.gather(*(rt.execute(f"MS on A{i % m + 1}", d.name)
                                             for i, d in enumerate(drones)))
            failed += [f"{r.drone}: {r.message}" for r in replies if not r.ok]
        await asyncio.sleep(settle)

        # -- instruments (instance attributes: the runtime's code is untouched) ----------
        cpu_ns: list[int] = []
        lat: list[float] = []
        tick_to_wire: list[float] = []
        prof: dict[str, int] = {}
        rt_prof: dict[str, int] = {}
        in_tick: dict[str, tuple] = {}
        for d in rt.drone_loops.values():
            d.profile = prof
            fifo: collections.deque = collections.deque()
            orig_tick, tr = d.tick, d.vehicle.transport
            orig_send, orig_send_all = tr.send, tr._send_all

            def tick(t, w, orig=orig_tick, name=d.name):
                in_tick[name] = (last_rx[0], monotonic())
                c0 = time.thread_time_ns()
                orig(t, w)
                cpu_ns.append(time.thread_time_ns() - c0)
                in_tick.pop(name, None)

            def send(msg, sysid=None, orig=orig_send, name=d.name, fifo=fifo):
                if msg.get_msgId() == SET_ATTITUDE_TARGET:
                    fifo.append(in_tick.get(name))
                orig(msg, sysid)

            def send_all(sock, buf, orig=orig_send_all, fifo=fifo):
                orig(sock, buf)
                if msgid(buf) == SET_ATTITUDE_TARGET and fifo:
                    now, stamps = monotonic(), fifo.popleft()
                    if stamps is not None:
                        if stamps[0] is not None:
                            lat.append(now - stamps[0])
                        tick_to_wire.append(now - stamps[1])

            def send_now(sock, buf, orig=tr._send_now, fifo=fifo):  # bytes sent from the ticking thread
                rest = orig(sock, buf)
                if msgid(buf) == SET_ATTITUDE_TARGET and fifo:
                    now, stamps = monotonic(), fifo.popleft()  # the first bytes are on the wire
                    if stamps is not None:
                        if stamps[0] is not None:
                            lat.append(now - stamps[0])
                        tick_to_wire.append(now - stamps[1])
                return rest

            d.tick, tr.send, tr._send_all, tr._send_now = tick, send, send_all, send_now
        rt.profile = rt_prof
        frames0 = rt.mocap_frames
        for d in rt.drone_loops.values():
            d.stats.ticks, d.stats.deadline_misses, d.stats.late_max = 0, 0, 0.0
            d.stats.lateness.clear()
        c0 = core_times(cpu)
        p0, w0, t0 = time.process_time(), proc_cpu_s(world.pid), time.monotonic()
        await asyncio.sleep(seconds)
        p1, w1, t1 = time.process_time(), proc_cpu_s(world.pid), time.monotonic()
        c1 = core_times(cpu)
        rt.profile = None
        for d in rt.drone_loops.values():
            d.profile = None
        loops = list(rt.drone_loops.values())
        ticks = sum(d.stats.ticks for d in loops)
        lateness = [x for d in loops for x in d.stats.lateness]
        nframes = rt.mocap_frames - frames0
        flying = sum(d.phase == "flying" for d in loops)
        safety = collections.Counter(d.safety_label for d in loops)
        events = [f"{t:.2f} {dr or '-'} {lvl}: {msg}" for t, dr, lvl, msg in rt.events if lvl != "info"]
        split = {k: prof.get(k, 0) / 1e6 / max(1, len(cpu_ns)) for k in PHASES[2:]}
        split["tracker_state"] = rt_prof.get("tracker_state", 0) / 1e6 / max(1, ticks)
        split_frame = rt_prof.get("tracker_update", 0) / 1e6 / max(1, nframes)
        out = {
            "drones": n, "actors": m, "rate_hz": rate, "seconds": t1 - t0, "shot": "MS on A<k>" if shot else "hover",
            "flying_at_end": flying, "safety": dict(safety), "commands_failed": failed,
            "ticks": ticks, "ticks_expected": int(n * rate * (t1 - t0)),
            "deadline_misses": sum(d.stats.deadline_misses for d in loops),
            "lateness_p99_ms": (pct(lateness, 0.99) or 0.0) * 1e3,
            "lateness_max_ms": max((d.stats.late_max for d in loops), default=0.0) * 1e3,
            "tick_cpu_ms_mean": sum(cpu_ns) / max(1, len(cpu_ns)) / 1e6,
            "tick_cpu_ms_p99": (pct(cpu_ns, 0.99) or 0) / 1e6,
            "process_cpu_ms_per_drone_tick": (p1 - p0) * 1e3 / max(1, ticks),
            "station_core_load": (p1 - p0) / (t1 - t0),
            "station_core": core_busy(c0, c1),  # the whole core: this process, softirq (loopback), others
            "split_ms_per_tick": split, "tracker_update_ms_per_frame": split_frame,
            "mocap_frames_per_s": nframes / (t1 - t0),
            "latency_ms_median": (pct(lat, 0.5) or math.nan) * 1e3, "latency_ms_p99": (pct(lat, 0.99) or math.nan) * 1e3,
            "latency_samples": len(lat),
            "tick_to_wire_ms_median": (pct(tick_to_wire, 0.5) or math.nan) * 1e3,
            "tick_to_wire_ms_p99": (pct(tick_to_wire, 0.99) or math.nan) * 1e3,
            "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
            "world_core_load": (w1 - w0) / (t1 - t0),
            "affinity": {"station": sorted(os.sched_getaffinity(0)), "world": sorted(os.sched_getaffinity(world.pid))},
            "switch_interval_s": sys.getswitchinterval(), "threads": threading.active_count(),
            "events": events[-20:],
        }
        # land all at once (Runtime.stop lands one after the other, 5 s each)
        await asyncio.gather(*(asyncio.wait_for(d.land(), 10.0) for d in loops if d.phase == "flying"),
                             return_exceptions=True)
        await rt.stop()
        mocap.cancel()
        await asyncio.gather(mocap, return_exceptions=True)
        return out
    finally:
        try:
            world.stdin.close()
            world.wait(10)
        except Exception:  # noqa: BLE001
            world.kill()


# --------------------------------------------------------------------------- the table


def markdown(rows: list[dict]) -> str:
    head = ("| drones | actors | ticks / expected | misses | lateness p99 ms | tick CPU ms/drone (mean, p99) "
            "| process CPU ms/drone-tick | station core | latency ms (median, p99) | tick→wire ms (median) "
            "| RSS MB | world core | flying |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['drones']} | {r.get('actors', '')} | error: {r['error']} |")
            continue
        lines.append(
            f"| {r['drones']} | {r['actors']} | {r['ticks']} / {r['ticks_expected']} | {r['deadline_misses']} "
            f"| {r['lateness_p99_ms']:.2f} | {r['tick_cpu_ms_mean']:.3f}, {r['tick_cpu_ms_p99']:.3f} "
            f"| {r['process_cpu_ms_per_drone_tick']:.3f} | {r['station_core_load']:.0%} "
            f"| {r['latency_ms_median']:.2f}, {r['latency_ms_p99']:.2f} | {r['tick_to_wire_ms_median']:.2f} "
            f"| {r['maxrss_mb']:.0f} | {r['world_core_load']:.0%} | {r['flying_at_end']}/{r['drones']} |")
    lines.append("")
    split_head = "| drones | tracker update ms/frame | " + " | ".join(PHASES[1:]) + " (ms per drone tick) |"
    lines += [split_head, "|" + "---|" * (split_head.count("|") - 1)]
    for r in rows:
        if "error" in r:
            continue
        s = r["split_ms_per_tick"]
        lines.append(f"| {r['drones']} | {r['tracker_update_ms_per_frame']:.3f} | "
                     + " | ".join(f"{s[k]:.3f}" for k in PHASES[1:]) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--drones", default="1,5,10,20", help="comma-separated N (40 optional; at most 36)")
    p.add_argument("--actors", type=int, default=10)
    p.add_argument("--seconds", type=float, default=60.0)
    p.add_argument("--settle", type=float, default=3.0, help="s after take-off before measuring")
    p.add_argument("--rate", type=float, default=100.0)
    p.add_argument("--shot", action="store_true", help="each drone flies MS on A<k> instead of hovering")
    p.add_argument("--physics-hz", type=float, default=100.0, help="the SITL fakes' physics step")
    p.add_argument("--cpu", type=int, default=0, help="the station's core (the world gets the other)")
    p.add_argument("--switch-interval", type=float, default=None, metavar="S",
                   help="sys.setswitchinterval in the station process (Python's default 0.005 s)")
    p.add_argument("--min-separation", type=float, default=0.5, metavar="M",
                   help="the drones' separation (m; the grid is 0.8 m, so below 0.55 with the tracking margin)")
    p.add_argument("--markdown", action="store_true")
    p.add_argument("--out", default=str(RESULTS))
    p.add_argument("--one", type=int, default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.one is not None:
        if hasattr(os, "sched_setaffinity"):
            os.sched_setaffinity(0, {args.cpu})
        if args.switch_interval:
            sys.setswitchinterval(args.switch_interval)
        import logging
        logging.basicConfig(level=logging.WARNING, format="%(message)s")
        out = asyncio.run(run_one(args.one, args.actors, args.seconds, args.settle, args.rate, args.shot,
                                  args.physics_hz, args.cpu, args.min_separation))
        print("RESULT " + json.dumps(out), flush=True)
        return 0
    rows = []
    for n in (int(x) for x in args.drones.split(",") if x.strip()):
        cmd = [sys.executable, __file__, "--one", str(n), "--actors", str(args.actors), "--seconds", str(args.seconds),
               "--settle", str(args.settle), "--rate", str(args.rate), "--physics-hz", str(args.physics_hz),
               "--cpu", str(args.cpu), "--min-separation", str(args.min_separation)] \
            + (["--shot"] if args.shot else []) \
            + (["--switch-interval", str(args.switch_interval)] if args.switch_interval else [])
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=args.seconds + 180)
        res = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
        if res:
            rows.append(json.loads(res[-1][len("RESULT "):]))
        else:
            rows.append({"drones": n, "actors": args.actors, "error": (proc.stderr.strip().splitlines() or ["?"])[-1]})
        print(f"N={n}: done", file=sys.stderr, flush=True)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    meta = {"cpus": os.cpu_count(), "station_core": args.cpu, "rate_hz": args.rate, "seconds": args.seconds,
            "actors": args.actors, "physics_hz": args.physics_hz, "shot": args.shot,
            "min_separation_m": args.min_separation,
            "switch_interval_s": args.switch_interval or sys.getswitchinterval(),
            "when": time.strftime("%Y-%m-%d %H:%M:%S")}
    out.write_text(json.dumps({"meta": meta, "runs": rows}, indent=1) + "\n")
    if args.markdown:
        print(markdown(rows))
    else:
        print(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
