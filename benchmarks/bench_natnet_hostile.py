"""Hostile NatNet traffic benchmark (a script, not a test): datagrams absorbed per second.

Writes benchmarks/results/natnet_hostile.json:

* ``gate``: the sans-IO gate alone (``NatNetGate.feed``, one core, no socket), datagrams/s
  per kind of fakes/natnet_hostile.py, sent as from the server's port, and from a foreign
  port (rejected before parsing);
* ``client``: a real :class:`NatNetClient` connected to the NatNet fake (paper-2, 120 Hz)
  on 127.0.0.1 while this process floods its socket from the server's port
  (SO_REUSEPORT) and a foreign one: the highest paced rate at which no datagram was lost
  (all counted), and what it cost.

Run: python benchmarks/bench_natnet_hostile.py
"""

from __future__ import annotations

import asyncio
import json
import platform
import random
import socket
import time
from pathlib import Path

from groundstation.config import load_config
from groundstation.fakes import natnet_hostile as hostile
from groundstation.fakes.actors import load_scenario
from groundstation.fakes.natnet import NatNetServer
from groundstation.mocap import natnet as nn
from groundstation.mocap.natnet_guard import EdgeLimits, NatNetGate


async def _capture(n: int = 240) -> tuple[list[bytes], dict[int, str]]:
    srv = NatNetServer(load_scenario("paper-2").sources(), rate_hz=240, keep_sent=True)
    async with srv:
        async with nn.NatNetClient("127.0.0.1", srv.command_port) as c:
            while len(srv.sent) < n:
                await asyncio.sleep(0.05)
            return list(srv.sent[:n]), dict(c.names)


def gate_rate(captured: list[bytes], names: dict[int, str], seconds: float = 0.5) -> dict:
    arena = load_config().arena
    out = {}
    rng = random.Random(1)
    for kind in hostile.KINDS + ("foreign",):
        data = [hostile.make("replay" if kind == "foreign" else kind, captured, rng) for _ in range(500)]
        gate = NatNetGate(nn.NatNetParser((4, 1)), EdgeLimits.from_arena(arena.size, 1.0))
        gate.set_peer("127.0.0.1", 1510)
        gate.declare(names)
        gate.handshake = False
        gate.check_frame(nn.decode(captured[-1]), 0.0)  # live: the captured frames are old
        addr = ("127.0.0.1", 40000 if kind == "foreign" else 1510)
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            for d in data:
                gate.feed(d, addr, 1.0)
            n += len(data)
        out[kind] = round(n / (time.perf_counter() - t0))
    return out


async def client_rates(captured: list[bytes], rates, n: int = 30_000) -> list[dict]:
    """One fake, a fresh client per rate; the captured frames are this fake's own, older
    than its live stream (a replay is then stale, as it would be from a real Motive)."""
    srv = NatNetServer(load_scenario("paper-2").sources(), rate_hz=120, reuse_port=True, client_timeout_s=120,
                       keep_sent=True)
    out = []
    async with srv:
        async with nn.NatNetClient("127.0.0.1", srv.command_port):
            while len(srv.sent) < len(captured):
                await asyncio.sleep(0.05)
            captured = list(srv.sent[:len(captured)])
        for rate in rates:
            plan = hostile.plan(n, captured, seed=2)
            c = nn.NatNetClient.from_config(nn.load_natnet_config(), arena_size=load_config().arena.size,
                                            queue_size=100_000)
            c.server, c.command_port = "127.0.0.1", srv.command_port
            async with c:
                while c.counters.accepted < 5:  # the first frame sets the order: let Motive's come first
                    await asyncio.sleep(0.01)
                target = c._cmd.get_extra_info("sockname")
                own = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                own.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
                own.bind(("127.0.0.1", srv.command_port))
                foreign = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                foreign.bind(("127.0.0.1", 0))
                loop = asyncio.get_running_loop()
                sent0 = len(srv.sent)
                took = await loop.run_in_executor(None, hostile.send, plan, target, own, foreign, rate)
                await asyncio.sleep(0.5)
                own.close()
                foreign.close()
                k = c.counters
                real = len(srv.sent) - sent0
            r = {"paced_rate": rate, "sent": n, "seconds": round(took, 2), "counted": k.rejected,
                 "lost": n - k.rejected, "accepted_frames": k.accepted, "real_frames_meanwhile": real,
                 "counters": k.as_dict()}
            print(r)
            out.append(r)
    return out


def main() -> None:
    captured, names = asyncio.run(_capture())
    gate = gate_rate(captured, names)
    print("gate (datagrams/s, one core):", gate)
    runs = asyncio.run(client_rates(captured, (5_000, 10_000, 20_000, 40_000, 80_000)))
    best = max((r["paced_rate"] for r in runs if r["lost"] == 0), default=0)
    out = {"machine": platform.processor() or platform.machine(), "python": platform.python_version(),
           "gate": gate, "client_runs": runs, "client_lossless_rate": best}
    path = Path(__file__).resolve().parent / "results" / "natnet_hostile.json"
    path.parent.mkdir(exist_ok=True)
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
