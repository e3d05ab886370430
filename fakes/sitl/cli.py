"""Command line of the SITL fake (wired by the lead as ``groundstation sitl``)."""

from __future__ import annotations

import argparse
import asyncio
import sys

from groundstation.config import ConfigError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``python -m groundstation.fakes.sitl`` / ``groundstation sitl``."""
    parser.add_argument("--autopilot", choices=("ardupilot", "px4"), default="ardupilot",
                        help="personality (default ardupilot)")
    parser.add_argument("--instance", type=int, default=0, help="TCP port 5760 + 10*N (default 0)")
    parser.add_argument("--port", type=int, default=None, help="TCP port (overrides --instance; 0 = any free)")
    parser.add_argument("--out", action="append", default=[], metavar="udp:HOST:PORT",
                        help="also send to this UDP address and accept replies there (repeatable)")
    parser.add_argument("--speedup", type=float, default=1.0, help="simulated seconds per wall second")
    parser.add_argument("--seed", type=int, default=0, help="seed of wind, noise and link loss")
    parser.add_argument("--sysid", type=int, default=1, help="MAVLink system id (SYSID_THISMAV)")
    parser.add_argument("--config", default=None, metavar="DIR", help="folder with a sitl.toml over the defaults")
    parser.add_argument("--mocap-zenoh", default=None, metavar="BODY",
                        help="be seen by the motion capture: publish the airframe's true pose as rigid body BODY "
                             "on zenoh (mocap.toml [zenoh] of --config: <key_prefix>/BODY), as a mocap system "
                             "would see the drone (several hosts sharing one world)")
    parser.add_argument("--mocap-rate", type=float, default=120.0, metavar="HZ",
                        help="poses per second for --mocap-zenoh (default 120)")


async def _be_seen(sitl, body: str, rate_hz: float, config_dir: str | None) -> None:
    """Publish the airframe's truth as mocap rigid body ``body`` until cancelled: what an
    OptiTrack would report of the real drone, stamped on this host's monotonic clock, with
    its sub-millimetre jitter (as the simulated world's NatNet fake: a drone waiting on the
    floor for its motors would otherwise send bit-identical frames, which the station
    rightly calls a frozen stream and lands the drone for)."""
    import random
    import time

    from groundstation.mocap.zenoh import PosePublisher, load_zenoh_config, open_session
    from groundstation.types import Pose

    from ..world import mocap_jitter

    rng = random.Random(body)

    cfg = load_zenoh_config(config_dir)
    session = open_session(cfg)
    try:
        with PosePublisher(session, prefix=cfg.key_prefix) as pub:
            period = 1.0 / rate_hz
            next_t = time.monotonic()
            while True:
                truth = sitl.truth()
                pub.put(body, mocap_jitter(Pose(time.monotonic(), truth.position, truth.orientation), rng))
                next_t += period
                await asyncio.sleep(max(0.0, next_t - time.monotonic()))
    finally:
        session.close()


def run(args: argparse.Namespace) -> int:
    """Run until Ctrl-C; 0 on a clean exit, 2 on a bad option or config value."""
    from .server import Sitl

    if args.speedup <= 0:
        print(f"error: --speedup must be positive, got {args.speedup}", file=sys.stderr)
        return 2
    if not 1 <= args.sysid <= 255:
        print(f"error: --sysid must be 1..255, got {args.sysid}", file=sys.stderr)
        return 2
    try:
        sitl = Sitl(autopilot=args.autopilot, instance=args.instance, port=args.port, outs=tuple(args.out),
                    speedup=args.speedup, seed=args.seed, sysid=args.sysid, config_dir=args.config)
    except (ConfigError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2

    if args.mocap_rate <= 0:
        print(f"error: --mocap-rate must be positive, got {args.mocap_rate}", file=sys.stderr)
        return 2

    async def main() -> None:
        await sitl.start()
        outs = "".join(f", sending to udp:{h}:{p}" for h, p in sitl.outs)
        seen = f", seen by the mocap as {args.mocap_zenoh!r} on zenoh" if args.mocap_zenoh else ""
        print(f"SITL {args.autopilot} sysid {args.sysid} listening on tcp:127.0.0.1:{sitl.port}{outs}"
              f" (speedup {args.speedup:g}){seen}", flush=True)
        try:
            if args.mocap_zenoh:
                await _be_seen(sitl, args.mocap_zenoh, args.mocap_rate, args.config)
            else:
                await asyncio.Event().wait()
        finally:
            await sitl.stop()

    try:
        asyncio.run(main())
    except KeyboardInterrupt:
        pass
    except OSError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0
