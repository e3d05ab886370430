"""The simulated world of ``groundstation sim``: SITL fakes, the NatNet fake and scripted
actors on one clock, in their own process.

Why a process of its own: the ground station must see the world only through its sockets,
as on set (MAVLink over TCP per drone, NatNet over UDP), and a fake on a thread of the
ground station's process stalls its event loop (the GIL). Everything here runs ``speed``
scene seconds per wall second: the SITLs' ``speedup``, the NatNet scene time, the actors.

``python -m groundstation.fakes.world --scenario paper-1 [--speed 2] [--seed 0]`` prints one JSON line
``{"mavlink": {"D1": port, ...}, "natnet": port, "bodies": {...}}`` when it is ready, then
reads fault-injection lines on stdin (each answered by one line ``ok ...`` or
``error ...``) and stops at EOF:

* ``occlude BODY SECONDS``: the body is untracked in the NatNet frames for that long;
* ``nan BODY SECONDS`` / ``freeze BODY SECONDS``: its pose is NaN / frozen for that long;
* ``link DRONE down|up``: every MAVLink message to and from that drone is dropped;
* ``battery DRONE FRACTION``: its battery's state of charge is set (0..1);
* ``truth``: one JSON line of every drone's true pose (for tests).

``--take FILE`` (a .gsrec recording or a Motive CSV take) replaces the scenario's actors
by the take's bodies (all but the drones' own), replayed on the scene clock from the
take's first frame, holding each body's last pose at the end.
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import json
import math
import random
import sys
from dataclasses import replace
from typing import Callable

from groundstation.fakes.actors import Chaser, Scenario, load_scenario
from groundstation.types import PoseFrame
from groundstation.fakes.natnet import NatNetServer
from groundstation.fakes.sitl import Sitl
from groundstation.config import ConfigError
from groundstation.types import Pose

NATNET_RATE_HZ = 100.0  # scene frames per scene second
#: Scene seconds an autopilot takes to pass its pre-arm checks here. The real ArduCopter
#: SITL needs ~40 s (GPS lock, EKF) and PX4 SIH ~10 s (sitl.toml ready_delay_s); a take
#: starts with the drones already powered up, so the world skips most of that boot.
BOOT_S = 2.0


MOCAP_NOISE_M = 0.0002  # m, 1 sigma per axis: Motive's jitter on a still rigid body


def mocap_jitter(pose: Pose, rng: random.Random) -> Pose:
    """A pose as a camera system measures it: never twice the same bytes (a real stream
    that repeats itself exactly is frozen, and the station treats it so)."""
    x, y, z = pose.position
    g = rng.gauss
    return Pose(pose.t, (x + g(0.0, MOCAP_NOISE_M), y + g(0.0, MOCAP_NOISE_M), z + g(0.0, MOCAP_NOISE_M)),
                pose.orientation)


def take_sources(frames: list[PoseFrame], skip: set[str]) -> dict[str, Callable[[float], Pose]]:
    """name -> pose at scene time t (s since the take's first frame), linearly interpolated
    in position, the nearer frame's orientation; the last pose after the end."""
    import bisect
    if not frames:
        raise ValueError("the take has no frames")
    t0 = frames[0].t
    tracks: dict[str, tuple[list[float], list[Pose]]] = {}
    for f in frames:
        for name, pose in f.bodies.items():
            if name in skip:
                continue
            ts, ps = tracks.setdefault(name, ([], []))
            ts.append(f.t - t0)
            ps.append(pose)

    def source(ts: list[float], ps: list[Pose]) -> Callable[[float], Pose]:
        def at(t: float) -> Pose:
            i = bisect.bisect_right(ts, t)
            if i <= 0:
                return replace(ps[0], t=t)
            if i >= len(ts):
                return replace(ps[-1], t=t)
            a, b = ps[i - 1], ps[i]
            w = (t - ts[i - 1]) / max(1e-9, ts[i] - ts[i - 1])
            pos = tuple(pa + w * (pb - pa) for pa, pb in zip(a.position, b.position))
            return Pose(t, pos, (a if w < 0.5 else b).orientation)  # type: ignore[arg-type]
        return at

    return {name: source(ts, ps) for name, (ts, ps) in tracks.items()}


class World:
    """A scenario's actors and drones, live on sockets in the running loop."""

    def __init__(self, scenario: Scenario, speed: float = 1.0, seed: int = 0,
                 natnet_rate_hz: float = NATNET_RATE_HZ, config_dir: str | None = None,
                 boot_s: float = BOOT_S, take: list[PoseFrame] | None = None) -> None:
        if not speed > 0:
            raise ValueError(f"--speed must be positive, got {speed}")
        self.scenario = scenario
        self.speed = float(speed)
        self.sitls: dict[str, Sitl] = {}
        for i, (name, d) in enumerate(scenario.drones.items()):
            self.sitls[name] = Sitl(autopilot=d.autopilot, port=0, speedup=self.speed, seed=seed + i, sysid=i + 1,
                                    overrides={"home": [d.home[0], d.home[1], 0.0],
                                               "home_heading_deg": math.degrees(d.heading),
                                               "ready_delay_s": boot_s,
                                               # set up as a pilot sets up an indoor drone: a
                                               # station that dies gets it landed (not a default)
                                               **({"FS_GCS_ENABLE": 5} if d.autopilot == "ardupilot"
                                                  else {})},
                                    config_dir=config_dir)
        self._faults: dict[str, tuple[str, float, Pose | None]] = {}  # body -> (kind, until, frozen)
        sources: dict[str, Callable[..., Pose]] = {}
        actors = (take_sources(take, {d.body for d in scenario.drones.values()}) if take is not None
                  else scenario.sources())
        by_body = {d.body: self.sitls[n] for n, d in scenario.drones.items()}
        for name, script in (scenario.actors.items() if take is None else ()):
            if script.chase is not None:
                if script.chase.body not in by_body:
                    raise ValueError(f"actor {name}: chases {script.chase.body!r}, no drone of the scene "
                                     f"(bodies: {', '.join(by_body) or 'none'})")
                sitl = by_body[script.chase.body]
                actors[name] = Chaser(script, lambda s=sitl: s.truth().position)
        for name, fn in actors.items():
            sources[name] = self._faulty(name, fn)
        rng = random.Random(seed * 104729 + 7)
        for name, d in scenario.drones.items():
            sitl = self.sitls[name]
            sources[d.body] = self._faulty(d.body, lambda t, s=sitl: mocap_jitter(s.truth(), rng))
        # Wall rate: scene rate x speed, at most 400 frames per wall second.
        self.natnet = NatNetServer(sources, rate_hz=min(natnet_rate_hz * self.speed, 400.0),
                                   time_scale=self.speed, seed=seed)

    def _faulty(self, body: str, fn: Callable[[float], Pose]) -> Callable[[float], Pose]:
        def source(t: float) -> Pose:
            fault = self._faults.get(body)
            if fault is not None and t >= fault[1]:
                self._faults.pop(body, None)
                self.natnet.occlude(body, False)
                fault = None
            pose = fn(t)
            if fault is None:
                return pose
            kind, _, frozen = fault
            if kind == "nan":
                nan = math.nan
                return Pose(pose.t, (nan, nan, nan), (nan, nan, nan, nan))
            if kind == "freeze":
                if frozen is None:
                    self._faults[body] = (kind, fault[1], pose)
                    return pose
                return frozen
            return pose
        return source

    async def start(self) -> None:
        for sitl in self.sitls.values():
            await sitl.start()
        await self.natnet.start()

    async def stop(self) -> None:
        await self.natnet.stop()
        for sitl in self.sitls.values():
            await sitl.stop()

    def ports(self) -> dict:
        return {"mavlink": {n: s.port for n, s in self.sitls.items()}, "natnet": self.natnet.command_port,
                "bodies": {n: d.body for n, d in self.scenario.drones.items()},
                "autopilots": {n: d.autopilot for n, d in self.scenario.drones.items()},
                "speed": self.speed}

    def control(self, line: str) -> str:
        """One fault-injection line (see the module docstring); the one-line answer."""
        words = line.split()
        if not words:
            return "error empty line"
        cmd, args = words[0], words[1:]
        try:
            if cmd in ("occlude", "nan", "freeze") and len(args) == 2:
                body, seconds = args[0], float(args[1])
                if body not in self.natnet.sources:
                    return f"error no body {body!r} (known: {', '.join(self.natnet.sources)})"
                until = self.natnet.scene_time() + seconds
                self._faults[body] = (cmd, until, None)
                if cmd == "occlude":
                    self.natnet.occlude(body, True)
                return f"ok {cmd} {body} until scene t={until:.3f}"
            if cmd == "link" and len(args) == 2 and args[1] in ("up", "down"):
                self._sitl(args[0]).set_link(args[1] == "up")
                return f"ok link {args[0]} {args[1]}"
            if cmd == "battery" and len(args) == 2:
                sitl, soc = self._sitl(args[0]), float(args[1])
                quad = sitl.autopilot.quad
                quad.state = replace(quad.state, soc=min(1.0, max(0.0, soc)))
                return f"ok battery {args[0]} {soc:g}"
            if cmd == "truth" and not args:
                return "ok " + json.dumps({n: {"t": p.t, "p": list(p.position), "q": list(p.orientation)}
                                           for n, p in ((n, s.truth()) for n, s in self.sitls.items())})
        except (KeyError, ValueError) as exc:
            return f"error {exc}"
        return f"error unknown command {line.strip()!r}"

    def _sitl(self, drone: str) -> Sitl:
        if drone not in self.sitls:
            raise KeyError(f"no drone {drone!r} (known: {', '.join(self.sitls)})")
        return self.sitls[drone]


async def serve(world: World) -> None:
    """Start, print the ports, answer stdin lines until EOF, stop."""
    await world.start()
    # Everything loaded so far (pymavlink's dialect alone is tens of thousands of objects) is
    # permanent: keep it out of the collector, whose full passes otherwise stall the scene
    # clock for 50-100 ms (frames and physics late, the station sees a lost drone).
    gc.collect()
    gc.freeze()
    print(json.dumps(world.ports()), flush=True)
    loop = asyncio.get_running_loop()
    reader = asyncio.StreamReader()
    await loop.connect_read_pipe(lambda: asyncio.StreamReaderProtocol(reader), sys.stdin)
    try:
        while True:
            line = await reader.readline()
            if not line:
                break
            print(world.control(line.decode(errors="replace")), flush=True)
    finally:
        await world.stop()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m groundstation.fakes.world", description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="paper-1")
    p.add_argument("--speed", type=float, default=1.0, help="scene seconds per wall second")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--config", default=None, metavar="DIR")
    p.add_argument("--take", default=None, metavar="FILE", help="actors from this recording (.gsrec or Motive CSV)")
    args = p.parse_args(argv)
    try:
        take = None
        if args.take:
            from groundstation.mocap.recording import open_frames
            take = open_frames(args.take)
        world = World(load_scenario(args.scenario, args.config), args.speed, args.seed, config_dir=args.config,
                      take=take)
    except (ConfigError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        asyncio.run(serve(world))
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
