"""The other process of benchmarks/bench_station.py: N SITL fakes and the NatNet fake with
the N drones' and M actors' bodies (fakes/world.py World on a generated scenario), pinned to
core 1 where the machine has one.

``python benchmarks/bench_world.py --drones N --actors M [--physics-hz 100] [--cpu 1]``
prints the World's ports JSON line when ready, then serves until stdin closes (fakes/world.py
``serve``: the same fault lines work). The SITL fakes keep their autopilot logic; their
physics step is ``--physics-hz`` (sitl.toml physics_rate_hz, 250 by default there; 100 here
so twenty of them fit on one core).

Layout (arena 8 m x 6 m): the actors stand still in a row at y = +2.2 m facing -y; the
drones wait on a 0.8 m grid at y = -2.3 .. +0.1 m (36 places), well outside every actor's
safety radius, so a hover never meets a rule of the supervisor.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from groundstation.fakes import world as world_mod  # noqa: E402
from groundstation.fakes.actors import scenarios_from_raw  # noqa: E402

MAX_DRONES = 36


def drone_homes(n: int) -> list[tuple[float, float]]:
    if n > MAX_DRONES:
        raise ValueError(f"at most {MAX_DRONES} drones fit the grid, asked {n}")
    return [(-3.2 + 0.8 * (i % 9), -2.3 + 0.8 * (i // 9)) for i in range(n)]


def actor_names(m: int) -> list[str]:
    return [f"A{i + 1}" for i in range(m)]


def scenario_raw(n: int, m: int) -> dict:
    actors = {}
    for i, name in enumerate(actor_names(m)):
        x = -3.4 + (6.8 * i / max(1, m - 1) if m > 1 else 3.4)
        actors[name] = {"waypoints": [[round(x, 3), 2.2]], "heading_deg": -90.0}
    drones = {f"D{i + 1}": {"body": f"drone{i + 1}", "home": [x, y], "heading_deg": 90.0}
              for i, (x, y) in enumerate(drone_homes(n))}
    return {"bench": {"description": f"bench_station: {n} drones, {m} actors", "script": "",
                      "actors": actors, "drones": drones}}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--drones", type=int, default=1)
    p.add_argument("--actors", type=int, default=10)
    p.add_argument("--physics-hz", type=float, default=100.0)
    p.add_argument("--cpu", type=int, default=1, help="pin to this core (-1: no pinning)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    if args.cpu >= 0 and hasattr(os, "sched_setaffinity"):
        try:  # widen or move: a parent pinned elsewhere (the station) hands its mask down
            os.sched_setaffinity(0, {args.cpu})
        except OSError as exc:
            print(f"bench_world: not pinned to core {args.cpu}: {exc}", file=sys.stderr)
    scenario = scenarios_from_raw(scenario_raw(args.drones, args.actors))["bench"]
    base_sitl = world_mod.Sitl

    def sitl(*a, overrides=None, **kw):  # the world's own SITLs, physics at --physics-hz
        return base_sitl(*a, overrides={**(overrides or {}), "physics_rate_hz": args.physics_hz}, **kw)

    world_mod.Sitl = sitl  # type: ignore[assignment]
    world = world_mod.World(scenario, 1.0, args.seed)
    try:
        asyncio.run(world_mod.serve(world))
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
