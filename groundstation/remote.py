"""The runtime's telemetry and commands over eclipse-zenoh, for remote operators and viewers.

Keys (groundstation/telemetry.py): ``gs/<drone>/telemetry`` (one :class:`Telemetry` JSON
per sample, at most ``rate_hz`` per drone), ``gs/<drone>/command`` (a UTF-8 line, or JSON
``{"id": ..., "line": ...}`` to have the reply carry the same ``id``), ``gs/<drone>/reply``
(a :class:`Reply` JSON, plus ``id``), ``gs/scene/<station>`` (a :class:`Scene` JSON, 2 Hz,
one per station process) and ``gs/<drone>/crew`` (groundstation/crew.py: where each drone
is, for the other stations' separation). A station answers the commands of the drones it
owns only, so several station processes share one zenoh fabric and one remote prompt.

:class:`StationBridge` serves a running station on a session; :class:`RemoteStation` is
the other end, a :class:`~groundstation.telemetry.Station` itself, so the same prompt
(``groundstation remote``) directs a shoot from another host. zenoh calls back on its own
threads: everything is handed to the event loop with ``call_soon_threadsafe``.
Sessions come from ``mocap/zenoh.py`` (one home for endpoints; multicast scouting off).
"""

from __future__ import annotations

import argparse
import asyncio
import itertools
import json
import sys
from dataclasses import replace
from typing import Any, Sequence

from groundstation.clock import monotonic
from groundstation.telemetry import (Reply, Scene, Telemetry, command_key, reply_key, telemetry_key)

SCENE_KEY = "gs/scene/{station}"
SCENE_ALL = "gs/scene/*"
#: s: a station's scene older than this is left out of the merged one (published at 2 Hz)
SCENE_TIMEOUT_S = 5.0


def scene_key(station: str) -> str:
    """The zenoh key a station process's :class:`Scene` is published on (``station``
    reduced to the characters a key chunk may hold)."""
    return SCENE_KEY.format(station="".join(c if c.isalnum() or c in "-_.+" else "_" for c in station) or "station")


def _drone_of(key: str) -> str:
    parts = str(key).split("/")
    return parts[1] if len(parts) >= 3 else ""


class StationBridge:
    """Publish a station's telemetry and scene on ``session``; run the commands it receives."""

    def __init__(self, station: Any, session: Any, rate_hz: float = 20.0, scene_hz: float = 2.0) -> None:
        self.station = station
        self.session = session
        self.period = 1.0 / rate_hz
        self.scene_period = 1.0 / scene_hz
        self._last: dict[str, float] = {}
        self._loop: asyncio.AbstractEventLoop | None = None
        self._subs: list[Any] = []
        self._task: asyncio.Task | None = None
        self.published = 0
        self.commands = 0

    def start(self) -> None:
        self._loop = asyncio.get_running_loop()
        self.station.listeners.append(self._on_tick)
        # its own drones' commands only: another station process answers for its drones
        self._subs = [self.session.declare_subscriber(command_key(d), self._on_command) for d in self.station.drones]
        self._task = self._loop.create_task(self._scene_loop())

    def close(self) -> None:
        if self._on_tick in self.station.listeners:
            self.station.listeners.remove(self._on_tick)
        for sub in self._subs:
            sub.undeclare()
        self._subs = []
        if self._task is not None:
            self._task.cancel()

    def _on_tick(self, tel: Telemetry) -> None:
        now = monotonic()
        if now - self._last.get(tel.drone, -1e9) < self.period:
            return
        self._last[tel.drone] = now
        self.session.put(telemetry_key(tel.drone), tel.to_json())
        self.published += 1

    async def _scene_loop(self) -> None:
        while True:
            try:
                self.session.put(scene_key(getattr(self.station, "station_name", "station")),
                                 json.dumps(self.station.scene().to_dict()).encode())
            except Exception:  # noqa: BLE001 - a viewer's picture never stops the station
                pass
            await asyncio.sleep(self.scene_period)

    def _on_command(self, sample: Any) -> None:  # zenoh's thread
        drone = _drone_of(sample.key_expr)
        raw = sample.payload.to_bytes().decode("utf-8", errors="replace")
        try:
            self._loop.call_soon_threadsafe(lambda: self._loop.create_task(self._run(drone, raw)))
        except RuntimeError:  # the loop is closed
            pass

    async def _run(self, drone: str, raw: str) -> None:
        self.commands += 1
        ident = None
        line = raw.strip()
        if line.startswith("{"):
            try:
                d = json.loads(line)
                ident, line = d.get("id"), str(d.get("line", ""))
            except ValueError:
                pass
        if drone not in self.station.drones:
            reply = Reply(False, f"unknown drone {drone!r} (known: {', '.join(self.station.drones)})", drone, line)
        else:
            reply = await self.station.execute(line, drone)
        payload = json.loads(reply.to_json())
        payload["id"] = ident
        self.session.put(reply_key(drone), json.dumps(payload).encode())


class RemoteStation:
    """A station on another host, through zenoh: telemetry as it comes, commands with replies."""

    def __init__(self, session: Any, timeout: float = 5.0) -> None:
        self.session = session
        self.timeout = timeout
        self._tel: dict[str, Telemetry] = {}
        self._scenes: dict[str, tuple[float, Scene]] = {}  # key -> (heard at, monotonic s; scene)
        self._waiting: dict[str, asyncio.Future] = {}
        self._ids = itertools.count(1)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._subs: list[Any] = []
        self._selected = ""
        self.listeners: list = []
        #: telemetry samples heard per drone
        self.heard: dict[str, int] = {}
        self.bad_scenes = 0

    def start(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._subs = [self.session.declare_subscriber("gs/*/telemetry", self._on_telemetry),
                      self.session.declare_subscriber("gs/*/reply", self._on_reply),
                      self.session.declare_subscriber(SCENE_ALL, self._on_scene)]

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()
        self._subs = []

    def _hand(self, fn, *args) -> None:
        try:
            self._loop.call_soon_threadsafe(fn, *args)
        except RuntimeError:
            pass

    def _on_telemetry(self, sample: Any) -> None:  # zenoh's thread
        try:
            tel = Telemetry.from_json(sample.payload.to_bytes())
        except (ValueError, TypeError, KeyError):
            return
        self._hand(self._store, tel)

    def _store(self, tel: Telemetry) -> None:
        self._tel[tel.drone] = tel
        self.heard[tel.drone] = self.heard.get(tel.drone, 0) + 1
        if not self._selected:
            self._selected = tel.drone
        for fn in self.listeners:
            fn(tel)

    def _on_reply(self, sample: Any) -> None:
        try:
            d = json.loads(sample.payload.to_bytes())
        except ValueError:
            return
        self._hand(self._answer, d)

    def _answer(self, d: dict) -> None:
        fut = self._waiting.pop(str(d.pop("id", None)), None)
        if fut is not None and not fut.done():
            d["warnings"] = tuple(d.get("warnings", ()))
            fut.set_result(Reply(**d))

    def _on_scene(self, sample: Any) -> None:  # zenoh's thread
        try:
            scene = Scene.from_dict(json.loads(sample.payload.to_bytes()))
        except (ValueError, TypeError, KeyError, IndexError, AttributeError):
            self.bad_scenes += 1  # counted and dropped
            return
        self._hand(self._heard_scene, str(sample.key_expr), scene)

    def _heard_scene(self, key: str, scene: Scene) -> None:
        self._scenes[key] = (monotonic(), scene)

    # -- Station ---------------------------------------------------------------

    @property
    def drones(self) -> Sequence[str]:
        return sorted(self._tel)

    @property
    def actors(self) -> Sequence[str]:
        scene = self.scene()
        return sorted(scene.actors) if scene is not None else []

    @property
    def stations(self) -> Sequence[str]:
        """The station processes heard (their scene keys' last chunk)."""
        return sorted(k.rsplit("/", 1)[-1] for k in self._scenes)

    @property
    def selected(self) -> str:
        return self._selected

    def telemetry(self, drone: str) -> Telemetry | None:
        return self._tel.get(drone)

    def scene(self) -> Scene | None:
        """Every station's scene in one: the actors as the latest one heard has them, every
        station's cameras and paths; a station silent for ``SCENE_TIMEOUT_S`` is left out
        (the latest scene stays when all are). None before any scene is heard."""
        if not self._scenes:
            return None
        now = monotonic()
        # a station that went silent (stopped, or its host lost) leaves its cameras out
        scenes = sorted((sc for sc in self._scenes.values() if now - sc[0] <= SCENE_TIMEOUT_S),
                        key=lambda sc: sc[0]) or [max(self._scenes.values(), key=lambda sc: sc[0])]
        last = scenes[-1][1]
        return replace(last, cameras=tuple(c for _, sc in scenes for c in sc.cameras),
                       paths={k: v for _, sc in scenes for k, v in sc.paths.items()})

    async def execute(self, line: str, drone: str | None = None) -> Reply:
        """Send ``line`` to ``drone`` (default: the selected one) and wait for its reply."""
        target = drone or self._selected
        text = line.strip()
        if text.lower().startswith("drone "):
            name = text.split(None, 1)[1].strip()
            if name not in self._tel:
                return Reply(False, f"unknown drone {name!r} (known: {', '.join(self.drones) or 'none yet'})", target, line)
            self._selected = name
            return Reply(True, "selected", name, line)  # shown as "D2: selected"
        head, colon, rest = text.partition(":")
        if colon and head.strip() and " " not in head.strip():
            # "D3: land": D3's own command key, whichever station process owns D3
            name = head.strip()
            if name not in self._tel:
                return Reply(False, f"unknown drone {name!r} (heard: {', '.join(self.drones) or 'none yet'})",
                             name, line)
            target, text = name, rest.strip()
        if not target:
            return Reply(False, "no drone heard yet (is the station publishing telemetry?)", "", line)
        if target not in self._tel:
            return Reply(False, f"unknown drone {target!r} (heard: {', '.join(self.drones) or 'none yet'})",
                         target, line)
        ident = str(next(self._ids))
        fut = self._loop.create_future()
        self._waiting[ident] = fut
        self.session.put(command_key(target), json.dumps({"id": ident, "line": text}).encode())
        try:
            return await asyncio.wait_for(fut, self.timeout)
        except asyncio.TimeoutError:
            self._waiting.pop(ident, None)
            return Reply(False, f"no reply within {self.timeout:g} s", target, line)


# --------------------------------------------------------------------------- CLI


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                        help="the station's zenoh endpoint, e.g. tcp/10.0.0.2:7447 (repeat; default: mocap.toml)")
    parser.add_argument("--config", default=None, metavar="DIR", help="a folder of TOML files over the defaults")
    parser.add_argument("--script", default=None, metavar="FILE",
                        help="play this script first (D3: lines go to D3 on whichever station owns it), then "
                             "the prompt; without a terminal, keep listening until SIGINT or SIGTERM")
    parser.add_argument("--timeout", type=float, default=90.0, metavar="S",
                        help="how long a command waits for its reply (default 90 s: a take-off's reply waits "
                             "for a booting autopilot's pre-arm checks, station.toml arm_wait)")
    parser.add_argument("--wait-for", default=None, metavar="D1,D2",
                        help="before the script, wait until these drones' telemetry is heard (at most 60 s)")
    try:
        from groundstation.ui import add_ui_arguments
        add_ui_arguments(parser)  # the web page of every station's drones, from this host
    except ImportError:  # pragma: no cover - the UI is optional
        pass


def heard_lines(remote: "RemoteStation") -> list[str]:
    """One line per drone heard: samples, and the last telemetry's mode, height and shot."""
    out = []
    for d in remote.drones:
        tel = remote.telemetry(d)
        z = f"{tel.position[2]:.2f} m" if tel is not None and tel.position is not None else "?"
        out.append(f"heard {d}: {remote.heard.get(d, 0)} telemetry samples; last: mode {tel.mode or '?'}, "
                   f"armed {tel.armed}, height {z}, shot {tel.shot or '-'}")
    return out


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace
    from pathlib import Path
    from groundstation.config import ConfigError
    from groundstation.operator import (LoopClock, ScriptError, _format_reply, read_script, run_prompt,
                                        run_script, stdin_is_terminal)
    from groundstation.mocap.zenoh import load_zenoh_config, open_session
    try:
        cfg = load_zenoh_config(args.config)
        lines = read_script(args.script) if args.script else None
    except (ConfigError, ScriptError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    wait_for = [d.strip() for d in (args.wait_for or "").split(",") if d.strip()]
    if not args.timeout > 0:
        print(f"error: --timeout must be positive, got {args.timeout}", file=sys.stderr)
        return 2
    cfg = replace(cfg, listen=(), connect=tuple(args.connect) or cfg.listen)
    from groundstation.runtime import checked_ui_options
    try:
        ui_opts = checked_ui_options(args)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    tty = stdin_is_terminal()
    if not tty and lines is None and ui_opts is None:
        print("error: no terminal on stdin for the prompt: give --script FILE or --ui", file=sys.stderr)
        return 2

    async def main() -> int:
        import signal
        from groundstation.runtime import cancel_on_signals
        session = open_session(cfg)
        remote = RemoteStation(session, timeout=args.timeout)
        remote.start()

        ui_task = None
        if ui_opts is not None:
            from groundstation.ui import serve_ui
            for _ in range(600):  # the page is drawn from a scene: wait for the first one
                if remote.scene() is not None and remote.drones:
                    break
                await asyncio.sleep(0.1)
            else:
                print("error: no station's scene heard on zenoh in 60 s (gs/scene/*): is a station running "
                      "with --zenoh, and are the endpoints right?", file=sys.stderr)
                remote.close()
                session.close()
                return 1
            ui_task = asyncio.get_running_loop().create_task(serve_ui(
                remote, **ui_opts, on_ready=lambda url: print(f"web interface: {url}", flush=True)))

        async def work() -> None:
            if wait_for:
                for _ in range(600):
                    if all(d in remote.drones for d in wait_for):
                        break
                    await asyncio.sleep(0.1)
                missing = [d for d in wait_for if d not in remote.drones]
                print(f"heard {', '.join(remote.drones) or 'no drone'}" +
                      (f"; not heard in 60 s: {', '.join(missing)}" if missing else ""), flush=True)
            if lines is not None:
                def show(_sl, r: Reply) -> None:
                    for text in _format_reply(r):
                        print(text, flush=True)
                done = await run_script(remote, lines, LoopClock(), show, source=str(Path(args.script)))
                print(f"script {args.script} done: {len(done)} lines, {sum(not r.ok for r in done)} failed",
                      flush=True)
            if tty:
                await run_prompt(remote)
            elif ui_task is not None:
                await ui_task  # the web page is the operator's: until a signal
            else:
                await asyncio.Event().wait()  # listening, until a signal

        task = asyncio.get_running_loop().create_task(work())
        restore = cancel_on_signals(task, (signal.SIGTERM,) if tty else (signal.SIGINT, signal.SIGTERM))
        try:
            try:
                await task
            except asyncio.CancelledError:
                if restore() is None:
                    raise
        finally:
            restore()
            if ui_task is not None:
                ui_task.cancel()
            for text in heard_lines(remote):
                print(text, flush=True)
            remote.close()
            session.close()
        return 0

    return asyncio.run(main())
