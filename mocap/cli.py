"""``groundstation mocap record | replay | bridge``: move pose streams between sources.

Sources (``--from``): ``natnet://HOST[:PORT]`` (a Motive or the NatNet fake, unicast),
``zenoh`` (poses on ``mocap/<body>``, endpoints from mocap.toml), ``replay:FILE`` (a
``.gsrec`` recording or a Motive ``.csv`` take, on its own clock). Sinks: a recording
file, ``zenoh``, or ``natnet`` (serve the poses as a NatNet server).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import math
import sys
from typing import AsyncIterator

from groundstation.config import ConfigError
from groundstation.types import Pose, PoseFrame


class SourceError(ValueError):
    """A ``--from`` or ``--to`` that names nothing we can open."""


@contextlib.asynccontextmanager
async def open_source(url: str, config_dir: str | None = None, speed: float = 1.0, clients: list | None = None):
    """An async iterator of PoseFrame for ``url`` (see the module docstring). A NatNet
    client is appended to ``clients`` (when given) so its counters can be read."""
    if url.startswith("natnet://"):
        from groundstation.mocap.natnet import DEFAULT_COMMAND_PORT, NatNetClient, load_natnet_config

        host, _, port = url[len("natnet://"):].partition(":")
        if not host:
            raise SourceError(f"--from {url!r}: expected natnet://HOST[:PORT]")
        try:
            command_port = int(port) if port else DEFAULT_COMMAND_PORT
        except ValueError:
            raise SourceError(f"--from {url!r}: port {port!r} is not a number") from None
        import dataclasses

        from groundstation.config import load_config

        cfg = dataclasses.replace(load_natnet_config(config_dir), server=host, command_port=command_port)
        async with NatNetClient.from_config(cfg, arena_size=load_config(config_dir).arena.size) as client:
            if clients is not None:
                clients.append(client)
            yield client.frames()
    elif url == "zenoh":
        from groundstation.mocap.zenoh import PoseSubscriber, load_zenoh_config, open_session

        cfg = load_zenoh_config(config_dir)
        session = open_session(cfg)
        try:
            async with PoseSubscriber(session, cfg.key_prefix) as sub:
                yield sub.frames()
        finally:
            session.close()
    elif url.startswith("replay:"):
        from groundstation.mocap.recording import replay

        path = url[len("replay:"):]
        if not path:
            raise SourceError(f"--from {url!r}: expected replay:FILE")
        yield replay(path, speed=speed)
    else:
        raise SourceError(f"--from {url!r}: expected natnet://HOST[:PORT], zenoh or replay:FILE")


async def _limited(frames: AsyncIterator[PoseFrame], seconds: float | None) -> AsyncIterator[PoseFrame]:
    """The frames of the first ``seconds`` of wall time (all of them when None)."""
    loop = asyncio.get_running_loop()
    end = math.inf if seconds is None else loop.time() + seconds
    while True:
        remaining = end - loop.time()
        if remaining <= 0:
            return
        try:
            frame = await asyncio.wait_for(anext(frames), None if math.isinf(remaining) else remaining)
        except (StopAsyncIteration, asyncio.TimeoutError):
            return
        yield frame


async def _record(args) -> int:
    from groundstation.mocap.recording import record

    clients: list = []
    async with open_source(args.source, args.config, args.speed, clients) as frames:
        n = await record(_limited(frames, args.seconds), args.output)
        counters = clients[0].counters if clients else None
    print(f"recorded {n} frames to {args.output}")
    if counters is not None:  # what the NatNet edge let through and why it dropped the rest
        print("natnet: " + " ".join(f"{k}={v}" for k, v in counters.as_dict().items()), flush=True)
    return 0


async def _to_zenoh(frames: AsyncIterator[PoseFrame], config_dir: str | None) -> int:
    from groundstation.mocap.zenoh import PosePublisher, bridge, load_zenoh_config, open_session

    cfg = load_zenoh_config(config_dir)
    session = open_session(cfg)
    try:
        publisher = PosePublisher(session, cfg.key_prefix)
        try:
            return await bridge(frames, publisher)
        finally:
            publisher.close()
    finally:
        session.close()


async def _to_natnet(frames: AsyncIterator[PoseFrame], bodies: list[str], port: int) -> int:
    """Serve the latest pose of each body as a NatNet server (bodies known in advance)."""
    from groundstation.fakes.natnet import NatNetServer

    latest: dict[str, Pose] = {}
    sources = {name: (lambda name=name: latest.get(name, Pose(0.0, (0.0, 0.0, 0.0)))) for name in bodies}
    count = 0
    async with NatNetServer(sources, command_port=port):
        print(f"serving {', '.join(bodies)} as NatNet on 127.0.0.1:{port}", flush=True)
        async for frame in frames:
            latest.update(frame.bodies)
            count += 1
    return count


async def _replay(args) -> int:
    from groundstation.mocap.recording import open_frames

    recorded = open_frames(args.file)
    bodies = sorted({name for f in recorded for name in f.bodies})
    async with open_source(f"replay:{args.file}", args.config, args.speed) as frames:
        frames = _limited(frames, args.seconds)
        if args.to == "zenoh":
            n = await _to_zenoh(frames, args.config)
        else:
            n = await _to_natnet(frames, bodies, args.port)
    print(f"replayed {n} frames")
    return 0


async def _bridge(args) -> int:
    async with open_source(args.source, args.config) as frames:
        n = await _to_zenoh(_limited(frames, args.seconds), args.config)
    print(f"bridged {n} frames")
    return 0


def add_record_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--from", dest="source", required=True, metavar="SOURCE",
                   help="natnet://HOST[:PORT], zenoh or replay:FILE")
    p.add_argument("--out", dest="output", required=True, metavar="FILE", help="recording to append to (.gsrec)")
    p.add_argument("--seconds", type=float, default=None, help="stop after this long (default: ^C)")
    p.add_argument("--speed", type=float, default=1.0, help="replay speed for a replay: source")
    p.add_argument("--config", default=None, metavar="DIR")
    p.set_defaults(func=lambda a: _run(_record(a)))


def add_replay_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", help="a .gsrec recording or a Motive .csv take")
    p.add_argument("--to", choices=("zenoh", "natnet"), default="zenoh", help="where the poses go")
    p.add_argument("--speed", type=float, default=1.0, help="time scale (2 = twice as fast)")
    p.add_argument("--port", type=int, default=1510, help="NatNet command port for --to natnet")
    p.add_argument("--seconds", type=float, default=None, help="stop after this long")
    p.add_argument("--config", default=None, metavar="DIR")
    p.set_defaults(func=lambda a: _run(_replay(a)))


def add_bridge_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--from", dest="source", required=True, metavar="SOURCE", help="natnet://HOST[:PORT]")
    p.add_argument("--to", choices=("zenoh",), default="zenoh", help="republish on zenoh mocap/<body>")
    p.add_argument("--seconds", type=float, default=None, help="stop after this long")
    p.add_argument("--config", default=None, metavar="DIR")
    p.set_defaults(func=lambda a: _run(_bridge(a)))


def _run(coro) -> int:
    """Run a command; user errors become one line on stderr and status 2."""
    from groundstation.mocap.natnet import NatNetTimeout, NatNetVersionError
    from groundstation.mocap.recording import RecordingError

    try:
        return asyncio.run(coro)
    except KeyboardInterrupt:
        return 0
    except (SourceError, ConfigError, RecordingError, NatNetTimeout, NatNetVersionError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
