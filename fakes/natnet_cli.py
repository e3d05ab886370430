"""``groundstation mocap serve``: stream a scenario's actors as a fake Motive (NatNet)."""

from __future__ import annotations

import argparse
import asyncio

from groundstation.fakes.actors import load_scenario
from groundstation.fakes.natnet import NatNetServer
from groundstation.config import ConfigError
from groundstation.mocap.natnet import NatNetVersionError, load_mocap_raw, parse_version


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default=None, help="scenario of scenarios.toml (default: mocap.toml fake.scenario)")
    parser.add_argument("--rate", type=float, default=None, help="frames per second (default 120)")
    parser.add_argument("--version", default=None, help="NatNet bitstream: 3.0, 3.1, 4.0 or 4.1 (default 4.1)")
    parser.add_argument("--host", default="127.0.0.1", help="address to serve on")
    parser.add_argument("--command-port", type=int, default=1510, help="UDP command port (default 1510)")
    parser.add_argument("--data-port", type=int, default=1511, help="UDP data port (default 1511)")
    parser.add_argument("--multicast-group", default=None, help="also stream to this multicast group")
    parser.add_argument("--seconds", type=float, default=None, help="stop after this long (default: run until ^C)")
    parser.add_argument("--config", default=None, help="user config folder")


def run(args: argparse.Namespace) -> int:
    """Serve until interrupted; 0 on a clean stop, 2 on a configuration error (message on stderr)."""
    import sys
    try:
        fake = load_mocap_raw(args.config).get("fake", {})
        scenario = load_scenario(args.scenario or fake.get("scenario", "paper-2"), args.config)
        version = parse_version(args.version or str(fake.get("version", "4.1")))
        rate = float(args.rate or fake.get("rate_hz", 120.0))
        if rate <= 0:
            raise ConfigError(f"--rate: must be positive, got {rate}")
    except (ConfigError, NatNetVersionError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2

    async def serve() -> None:
        srv = NatNetServer(scenario.sources(), rate_hz=rate, version=version, host=args.host,
                           command_port=args.command_port, data_port=args.data_port,
                           multicast_group=args.multicast_group)
        async with srv:
            print(f"NatNet {version[0]}.{version[1]} fake on {args.host}: command port {srv.command_port}, "
                  f"data port {srv.data_port}, {rate:g} Hz, scenario {scenario.name} "
                  f"({', '.join(scenario.actors)})", flush=True)
            if args.seconds is None:
                await asyncio.Event().wait()
            await asyncio.sleep(args.seconds)

    try:
        asyncio.run(serve())
    except KeyboardInterrupt:
        pass
    except OSError as exc:
        print(f"error: cannot serve on {args.host}: {exc}", file=sys.stderr)
        return 1
    return 0
