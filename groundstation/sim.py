"""``groundstation sim``: the simulated world and the ground station, over real sockets.

The world (fakes/world.py: SITL fakes, the NatNet fake, the scenario's scripted actors) runs
in a process of its own; this process is the ground station exactly as in ``fly``: MAVLink
over TCP to each SITL, NatNet over UDP, the fixed-rate loop, the prompt or a script. With
``--json`` or ``--script``, or with no terminal on stdin (the prompt off; ``--ui`` then serves
the page while it runs), it runs the script (default: the scenario's own) to the end and
prints a summary (:func:`summarize`); ``--speed N`` runs world and station N times faster
than real time, and the summary says when the machine could not keep up.

``groundstation replay FILE`` flies the SITL fake against a recorded take (.gsrec or a
Motive CSV) in lock-step (:func:`run_lockstep`): world and station in one process on
virtual time, still over loopback sockets, so the same take, script and seed give the
same setpoint log tick for tick. Its default script frames the take's first actor for the
take's length.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Sequence

from groundstation.config import ConfigError, load_config
from groundstation.framing.camera import blocks_sight, sphere_in_image
from groundstation.framing.placement import eye_point
from groundstation.runtime import (Clock, DroneConfig, Runtime, checked_ui_options, connect_station,
                                   default_log_path, load_station_config)
from groundstation.telemetry import Telemetry
from groundstation.types import Vec3

READY_TIMEOUT_S = 20.0


def stream_slack(rate_hz: float, speed: float) -> float:
    """The driver's stream watchdog in periods: 4 (100 ms at 50 Hz), as in flight, at real
    time; faster than real time the periods shrink in wall time but this process's
    scheduling hiccups do not, so the watchdog never allows under 150 wall ms there (at
    --speed N that is 150 x N scene ms)."""
    if speed <= 1.0:
        return 4.0
    return max(4.0, 0.15 * rate_hz * speed - 1.0)


# --------------------------------------------------------------------------- summary


@dataclass
class Collector:
    """What a run did, tick by tick, for the summary (station time; metres; screen units)."""

    arena: tuple[float, float, float]
    actor_radius: float
    rate_hz: float
    ticks_with_shot: int = 0
    ticks_in_frame: int = 0
    framing_errors: list = field(default_factory=list)
    steady_errors: list = field(default_factory=list)  # after the transition ended
    aim_errors: list = field(default_factory=list)  # deg
    plan_errors: list = field(default_factory=list)
    tracking_errors: list = field(default_factory=list)
    min_actor_distance: float = math.inf
    #: when a flying drone first came inside an actor's safety radius (s, station time)
    inside_radius_at: float | None = None
    #: the closest an actor came to a landing drone (m): the autopilot's LAND avoids nothing
    min_actor_distance_landing: float = math.inf
    left_arena: bool = False
    max_speed: float = 0.0
    t_first: float | None = None
    t_last: float | None = None
    events: list = field(default_factory=list)
    #: the closest two airborne drones came (m, centre to centre, mocap positions)
    min_drone_distance: float = math.inf
    #: each drone's own figures (a Collector per drone; None in a drone's own)
    per_drone: dict | None = field(default_factory=dict)
    #: shooting ticks (a shot held: its transition ended) and those whose camera, as
    #: mounted, saw another drone (its crew.toml drone_radius ball, wherever it was:
    #: flying, landing or on the floor), and those with another drone between the camera
    #: and a subject's eye point; the drones seen, by name; the same while moving to a shot
    ticks_shooting: int = 0
    ticks_drone_in_frame: int = 0
    ticks_occluded: int = 0
    ticks_moving: int = 0
    ticks_moving_drone_in_frame: int = 0
    drones_seen: dict = field(default_factory=dict)
    crew: bool = False  # more than one drone flew
    #: while this drone was airborne, the closest each other drone came (m, mocap
    #: positions, the other wherever it was: flying, landing, on the floor)
    closest: dict = field(default_factory=dict)
    #: the programme (live editing): the on-air drone's ticks, those with its subjects in
    #: frame (the camera as mounted), those whose image held another drone
    ticks_on_air: int = 0
    ticks_on_air_in_frame: int = 0
    ticks_on_air_drone_seen: int = 0
    #: held ticks (a shot's transition ended) and those with every subject in frame
    ticks_steady: int = 0
    ticks_steady_in_frame: int = 0
    #: every sentence flown, in order: its own figures (:class:`ShotFigures`)
    shots: list = field(default_factory=list)
    _shot_of: dict = field(default_factory=dict)  # drone -> (the director's spec, its ShotFigures)

    def _near_actors(self, t: float, p: Vec3, rt: Runtime, landing: bool = False) -> None:
        world = rt.world(t)
        for name in rt.actor_names(world):
            if name in world.bodies:
                gap = math.dist(p, eye_point(world.bodies[name]))
                if landing:
                    self.min_actor_distance_landing = min(self.min_actor_distance_landing, gap)
                else:
                    self.min_actor_distance = min(self.min_actor_distance, gap)
                    if gap < self.actor_radius and self.inside_radius_at is None:
                        self.inside_radius_at = t

    def __call__(self, tel: Telemetry, rt: Runtime) -> None:
        self.t_first = tel.t if self.t_first is None else self.t_first
        self.t_last = tel.t
        if self.per_drone is not None:
            mine = self.per_drone.get(tel.drone)
            if mine is None:
                mine = self.per_drone[tel.drone] = Collector(self.arena, self.actor_radius, self.rate_hz,
                                                             per_drone=None)
            seen_before = mine.ticks_drone_in_frame + mine.ticks_moving_drone_in_frame
            mine(tel, rt)
            if rt.programme.on_air == tel.drone:
                self.ticks_on_air += 1
                self.ticks_on_air_in_frame += bool(tel.in_frame)
                self.ticks_on_air_drone_seen += mine.ticks_drone_in_frame + mine.ticks_moving_drone_in_frame \
                    > seen_before
        d = rt.drone_loops[tel.drone]
        if d.phase == "landing" and tel.position is not None and tel.position[2] > 0.3:
            # a landing drone comes down wherever it is (the autopilot's LAND: no avoidance):
            # a walker walking into it is counted apart
            self._near_actors(tel.t, tel.position, rt, landing=True)
        airborne = d.phase == "flying" and tel.position is not None and tel.position[2] > 0.3
        if not airborne:
            return
        p = tel.position
        if len(rt.drone_loops) > 1:
            world = rt.world(tel.t)
            for other in rt.drone_loops.values():
                pose = world.bodies.get(other.cfg.body)
                if other is d or pose is None:
                    continue
                gap = math.dist(p, pose.position)
                if self.per_drone is None:
                    self.closest[other.name] = min(self.closest.get(other.name, math.inf), gap)
                elif other.phase == "flying" and pose.position[2] > 0.3:
                    self.min_drone_distance = min(self.min_drone_distance, gap)
        half_x, half_y = self.arena[0] / 2, self.arena[1] / 2
        if abs(p[0]) > half_x or abs(p[1]) > half_y or p[2] > self.arena[2]:
            self.left_arena = True
        self._near_actors(tel.t, p, rt)
        if tel.velocity is not None:
            self.max_speed = max(self.max_speed, math.hypot(*tel.velocity))
        if tel.distance_to_setpoint is not None:
            self.tracking_errors.append(tel.distance_to_setpoint)
        if tel.shot and tel.in_frame is not None:
            self.ticks_with_shot += 1
            self.ticks_in_frame += bool(tel.in_frame)
            held = tel.shot_progress is None or tel.shot_progress >= 1.0
            if held:
                self.ticks_steady += 1
                self.ticks_steady_in_frame += bool(tel.in_frame)
            self._shot_tick(tel, d, held)
            if len(rt.drone_loops) > 1 and d.camera_seen is not None:
                self.crew = True
                self._crew_view(tel, rt, d, world)
            if tel.framing_error is not None:
                self.framing_errors.append(tel.framing_error)
                if tel.shot_progress is None or tel.shot_progress >= 1.0:
                    self.steady_errors.append(tel.framing_error)
            if tel.aim_error_deg is not None:
                self.aim_errors.append(tel.aim_error_deg)
            if tel.plan_framing_error is not None:
                self.plan_errors.append(tel.plan_framing_error)

    def _shot_tick(self, tel: Telemetry, d: Any, held: bool) -> None:
        """This tick in its sentence's own figures: a new sentence (the director's spec)
        starts a new entry, the same words said again too."""
        asked = d.spec_asked
        mine = self._shot_of.get(tel.drone)
        if mine is None or mine[0] is not asked:
            mine = (asked, ShotFigures(tel.drone, tel.shot, tel.t))
            self._shot_of[tel.drone] = mine
            self.shots.append(mine[1])
        mine[1].add(tel, held)

    def _crew_view(self, tel: Telemetry, rt: Runtime, d: Any, world: Any) -> None:
        """Whether this shot tick's image holds another drone, or one hides a subject."""
        radius = rt.crew_config.drone_radius
        subjects = [eye_point(world.bodies[s.name]) for s in d.spec.subjects if s.name in world.bodies] \
            if d.spec is not None else []
        seen = hidden = False
        for other in rt.drone_loops.values():
            pose = world.bodies.get(other.cfg.body)
            if other is d or pose is None:
                continue
            if sphere_in_image(d.camera, tel.position, d.camera_seen, pose.position, radius):
                seen = True
                if tel.shot_progress is None or tel.shot_progress >= 1.0:
                    self.drones_seen[other.name] = self.drones_seen.get(other.name, 0) + 1
            if any(blocks_sight(tel.position, s, pose.position, radius) for s in subjects):
                hidden = True
        if tel.shot_progress is None or tel.shot_progress >= 1.0:
            self.ticks_shooting += 1
            self.ticks_drone_in_frame += seen
            self.ticks_occluded += hidden
        else:
            self.ticks_moving += 1
            self.ticks_moving_drone_in_frame += seen


@dataclass
class ShotFigures:
    """One sentence as flown by one drone: from its first tick, its ticks, those held (its
    transition ended) and their framing."""

    drone: str
    sentence: str
    t: float
    ticks: int = 0
    steady_ticks: int = 0
    steady_in_frame: int = 0
    steady_errors: list = field(default_factory=list)
    plan_errors: list = field(default_factory=list)

    def add(self, tel: Telemetry, held: bool) -> None:
        self.ticks += 1
        if tel.plan_framing_error is not None:
            self.plan_errors.append(tel.plan_framing_error)
        if held:
            self.steady_ticks += 1
            self.steady_in_frame += bool(tel.in_frame)
            if tel.framing_error is not None:
                self.steady_errors.append(tel.framing_error)

    def figures(self) -> dict:
        return {"drone": self.drone, "sentence": self.sentence, "t": self.t, "ticks": self.ticks,
                "steady_ticks": self.steady_ticks,
                "in_frame_ratio_steady": self.steady_in_frame / self.steady_ticks if self.steady_ticks else None,
                "framing_error_rms_steady": _rms(self.steady_errors),
                "plan_framing_error_rms": _rms(self.plan_errors)}


def _rms(xs: Sequence[float]) -> float | None:
    return math.sqrt(sum(x * x for x in xs) / len(xs)) if xs else None


def _p99(xs: Sequence[float]) -> float:
    if not xs:
        return 0.0
    s = sorted(xs)
    return s[min(len(s) - 1, int(math.ceil(0.99 * len(s))) - 1)]


def _figures(c: Collector) -> dict:
    """The figures of the flight a Collector saw (the whole crew's, or one drone's)."""
    return {
        "in_frame_ratio": (c.ticks_in_frame / c.ticks_with_shot) if c.ticks_with_shot else None,
        # the same over the held ticks only (each shot's transition ended)
        "in_frame_ratio_steady": (c.ticks_steady_in_frame / c.ticks_steady) if c.ticks_steady else None,
        "framing_error_rms": _rms(c.framing_errors),
        "framing_error_max": max(c.framing_errors) if c.framing_errors else None,
        # the shot held once its transition ended, and the camera's aim from where the drone is
        "framing_error_rms_steady": _rms(c.steady_errors),
        "aim_error_deg_rms": _rms(c.aim_errors),
        # what the planner's own goals reach (walls, reach): the floor under framing_error_rms
        "plan_framing_error_rms": _rms(c.plan_errors),
        "min_actor_distance_m": None if math.isinf(c.min_actor_distance) else c.min_actor_distance,
        "inside_radius_at_s": c.inside_radius_at,
        "min_actor_distance_landing_m": None if math.isinf(c.min_actor_distance_landing)
        else c.min_actor_distance_landing,
        "left_arena": c.left_arena,
        "tracking_error_rms_m": _rms(c.tracking_errors),
        "max_speed_mps": c.max_speed,
        # several drones: the share of shooting ticks (a shot held) with another drone in the
        # image, or between the camera and a subject; the same while moving to a shot (None
        # with one drone)
        "drone_in_frame_ratio": (c.ticks_drone_in_frame / c.ticks_shooting) if c.ticks_shooting and c.crew else None,
        "occlusion_ratio": (c.ticks_occluded / c.ticks_shooting) if c.ticks_shooting and c.crew else None,
        "drone_in_frame_ratio_moving": (c.ticks_moving_drone_in_frame / c.ticks_moving)
        if c.ticks_moving and c.crew else None,
        "shooting_ticks": c.ticks_shooting if c.crew else None,
        "drones_seen_ticks": dict(c.drones_seen) if c.crew else None,
    }


def summarize(c: Collector, rt: Runtime, speed: float) -> dict:
    """The run in numbers (names as the issue gives them; times in station seconds): the
    crew's, and under ``drones`` each drone's (its own deadline misses and jitter too);
    ``min_drone_distance_m`` the closest two airborne drones came (None with one drone)."""
    lateness = [x for d in rt.drone_loops.values() for x in d.stats.lateness]
    misses = sum(d.stats.deadline_misses for d in rt.drone_loops.values())
    ticks = sum(d.stats.ticks for d in rt.drone_loops.values())
    period = 1.0 / rt.cfg.rate_hz
    jitter_p99 = _p99(lateness)
    kept_up = ticks > 0 and misses <= 0.02 * ticks and jitter_p99 < period
    drones = {}
    for name, d in rt.drone_loops.items():
        mine = (c.per_drone or {}).get(name)
        figures = _figures(mine) if mine is not None else _figures(Collector(c.arena, c.actor_radius, c.rate_hz))
        pose = rt.world(rt.clock.now()).bodies.get(d.cfg.body)
        drones[name] = {**figures, "deadline_misses": d.stats.deadline_misses,
                        "interventions": [[t, what, why] for t, what, why in d.interventions],
                        "jitter_p99_ms": _p99(d.stats.lateness) * 1000.0, "ticks": d.stats.ticks,
                        "closest_drones_m": dict(mine.closest) if mine is not None else {},
                        "phase": d.phase, "shot": d.sentence,
                        "position": list(pose.position) if pose is not None else None}
    return {
        **_figures(c),
        "min_drone_distance_m": None if math.isinf(c.min_drone_distance) else c.min_drone_distance,
        "deadline_misses": misses,
        "jitter_p99_ms": jitter_p99 * 1000.0,
        "duration_s": (c.t_last - c.t_first) if c.t_first is not None else 0.0,
        "ticks": ticks,
        "speed": speed,
        "kept_up": kept_up,
        "safety_radius_m": c.actor_radius,
        "drones": drones,
        # every sentence flown, by drone, in order: its ticks, its held ticks and their figures
        "shots": [f.figures() for f in c.shots],
        # the supervisor's own landings and brakes while flying (t, action, why), every drone
        "interventions": sorted([t, d.name, what, why] for d in rt.drone_loops.values()
                                for t, what, why in d.interventions),
        # live editing: the cuts, and the on-air drone's ticks (None before the first cut)
        "programme": {
            "cuts": len(rt.programme.cuts),
            "on_air_ticks": c.ticks_on_air,
            "on_air_in_frame_ratio": c.ticks_on_air_in_frame / c.ticks_on_air if c.ticks_on_air else None,
            "on_air_drone_in_frame_ratio": c.ticks_on_air_drone_seen / c.ticks_on_air if c.ticks_on_air else None,
            "on_air": [[cut.t, cut.drone, cut.reason] for cut in rt.programme.cuts],
        } if rt.programme.cuts else None,
        "events": [f"{t:.2f} {d or '-'} {lvl}: {m}" for t, d, lvl, m in rt.events if lvl != "info"][-50:],
    }


# --------------------------------------------------------------------------- the simulation


class Simulation:
    """The world process and a connected :class:`Runtime`; ``async with`` starts and stops both."""

    def __init__(self, scenario: str = "paper-1", *, speed: float = 1.0, seed: int = 0,
                 config_dir: str | None = None, log_path: str | Path | None = None,
                 interpolation: str = "framing", take: str | None = None) -> None:
        if not speed > 0:
            raise ConfigError(f"--speed must be positive, got {speed}")
        from groundstation.fakes.actors import load_scenario
        self.scenario = load_scenario(scenario, config_dir)
        self.take = take
        if take is not None:
            self.scenario = take_scenario(self.scenario, take)
        self.speed = float(speed)
        self.seed = seed
        self.config_dir = config_dir
        self.log_path = Path(log_path) if log_path else None
        self.interpolation = interpolation
        self.proc: asyncio.subprocess.Process | None = None
        self.runtime: Runtime | None = None
        self.collector: Collector | None = None
        self.clock = Clock(self.speed)
        self._mocap: asyncio.Task | None = None
        self._lock = asyncio.Lock()

    async def __aenter__(self) -> "Simulation":
        await self.start()
        return self

    async def __aexit__(self, *exc: Any) -> None:
        await self.stop()

    async def start(self) -> None:
        cmd = [sys.executable, "-m", "groundstation.fakes.world", "--scenario", self.scenario.name, "--speed", str(self.speed),
               "--seed", str(self.seed)]
        if self.config_dir:
            cmd += ["--config", self.config_dir]
        if self.take:
            cmd += ["--take", str(self.take)]
        env = dict(os.environ)
        root = str(Path(__file__).resolve().parent.parent)
        env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
        self.proc = await asyncio.create_subprocess_exec(*cmd, stdin=asyncio.subprocess.PIPE,
                                                         stdout=asyncio.subprocess.PIPE, env=env)
        try:
            line = await asyncio.wait_for(self.proc.stdout.readline(), READY_TIMEOUT_S)
            ports = json.loads(line)
        except (asyncio.TimeoutError, ValueError):
            await self._kill()
            raise RuntimeError(f"the simulated world did not start (python -m groundstation.fakes.world --scenario "
                               f"{self.scenario.name})") from None
        base = load_station_config(self.config_dir)
        camera = base.drones[0].camera if base.drones else ""
        drones = tuple(DroneConfig(name, ports["bodies"][name], camera, f"tcp:127.0.0.1:{port}")
                       for name, port in ports["mavlink"].items())
        cfg = replace(base, drones=drones, actors=tuple(self.scenario.actors))
        config = load_config(self.config_dir)
        self.runtime = await connect_station(
            cfg, config, self.clock, {d.name: d.vehicle for d in drones}, config_dir=self.config_dir,
            log_path=self.log_path, interpolation=self.interpolation, stream_slack=stream_slack(cfg.rate_hz, self.speed),
            meta={"command": "sim", "scenario": self.scenario.name, "speed": self.speed, "seed": self.seed})
        rt = self.runtime
        self.collector = Collector(tuple(config.arena.size), config.arena.actor_radius, cfg.rate_hz)
        rt.listeners.append(lambda tel: self.collector(tel, rt))
        self._mocap = asyncio.get_running_loop().create_task(rt.run_mocap(f"natnet://127.0.0.1:{ports['natnet']}"))
        await rt.start()
        await self.wait_for_mocap()

    async def wait_for_mocap(self, timeout: float = 10.0, steady: float = 1.0) -> None:
        """Until every body has been tracked without a gap for ``steady`` station seconds
        (the world's first second, while its processes warm up, is not a take)."""
        rt = self.runtime
        bodies = {d.cfg.body for d in rt.drone_loops.values()} | set(self.scenario.actors)
        loop = asyncio.get_running_loop()
        end = loop.time() + timeout
        since = None
        while loop.time() < end:
            t = self.clock.now()
            world = rt.world(t)
            fresh = bodies <= set(world.bodies) and all(t - world.bodies[b].t < 0.1 for b in bodies)
            since = (since if since is not None else t) if fresh else None
            if since is not None and t - since >= steady:
                return
            await asyncio.sleep(0.01)
        raise RuntimeError(f"no steady mocap of {', '.join(sorted(bodies))} within {timeout:g} s")

    async def world_control(self, line: str) -> str:
        """One fault-injection line to the world process (fakes/world.py); its answer."""
        async with self._lock:
            self.proc.stdin.write((line.strip() + "\n").encode())
            await self.proc.stdin.drain()
            return (await asyncio.wait_for(self.proc.stdout.readline(), 5.0)).decode().strip()

    def summary(self) -> dict:
        return summarize(self.collector, self.runtime, self.speed)

    async def stop(self) -> None:
        if self.runtime is not None:
            await self.runtime.stop()
        if self._mocap is not None:
            self._mocap.cancel()
            await asyncio.gather(self._mocap, return_exceptions=True)
        await self._kill()

    async def _kill(self) -> None:
        p, self.proc = self.proc, None
        if p is None:
            return
        try:
            p.stdin.close()
            await asyncio.wait_for(p.wait(), 5.0)
        except (asyncio.TimeoutError, ProcessLookupError, BrokenPipeError, ConnectionResetError):
            p.kill()
            await p.wait()


def take_scenario(base: Any, path: str) -> Any:
    """``base`` with the take's actors (every body but the drones') and a default script that
    frames the first of them for the take's length."""
    from groundstation.fakes.actors import ActorScript
    from groundstation.mocap.recording import open_frames
    frames = open_frames(path)
    if not frames:
        raise ConfigError(f"{path}: the take has no frames")
    drones = {d.body for d in base.drones.values()}
    names = sorted({n for f in frames for n in f.bodies} - drones)
    if not names:
        raise ConfigError(f"{path}: the take has no actor bodies (only {', '.join(sorted(drones))})")
    length = frames[-1].t - frames[0].t
    actors = {n: ActorScript(n, ((0.0, 0.0),)) for n in names}  # names only: the take moves them
    script = f"takeoff\nwait 3s\nMS on {names[0]}\nwait {max(1.0, length):.1f}s\nland\nwait 4s\n"
    return replace(base, name=base.name, description=f"replay of {path}", actors=actors, script=script)


async def run_simulation(scenario: str, *, script: str | None, speed: float, seed: int = 0,
                         config_dir: str | None = None, log_path: str | Path | None = None,
                         interpolation: str = "framing", on_reply=None, take: str | None = None,
                         ui: dict | None = None, on_ui_ready=None, stop_signals: Sequence[Any] = ()) -> dict:
    """Fly ``script`` (text; default the scenario's own) in the simulated world; the summary.

    ``ui`` (``serve_ui`` options) serves the web interface while the script runs: a
    station without a terminal (no prompt) is operated from the page until the script ends
    (issue 13). ``stop_signals`` (SIGINT, SIGTERM) cut the script short and still give the
    summary of what flew."""
    from groundstation.operator import parse_script, run_script
    from groundstation.runtime import cancel_on_signals
    async with Simulation(scenario, speed=speed, seed=seed, config_dir=config_dir, log_path=log_path,
                          interpolation=interpolation, take=take) as sim:
        text = sim.scenario.script if script is None else script
        lines = parse_script(text, f"{scenario} script")
        loop = asyncio.get_running_loop()
        serving = None
        if ui is not None:
            from groundstation.ui import serve_ui
            serving = loop.create_task(serve_ui(sim.runtime, **ui, on_ready=on_ui_ready))
        replies: list = []
        work = loop.create_task(run_script(sim.runtime, lines, sim.clock, lambda _sl, r: replies.append(r)))
        restore = cancel_on_signals(work, stop_signals)
        try:
            if serving is not None:
                await asyncio.wait({work, serving}, return_when=asyncio.FIRST_COMPLETED)
                if serving.done() and not work.done():  # the page is the operator's: no page, no run
                    work.cancel()
                    await asyncio.gather(work, return_exceptions=True)
                    serving.result()
                    raise RuntimeError("the web interface stopped")
            try:
                await work
            except asyncio.CancelledError:
                if restore() is None:
                    raise
        finally:
            restore()
            if serving is not None:
                serving.cancel()
                await asyncio.gather(serving, return_exceptions=True)
        out = sim.summary()
        out["scenario"] = scenario
        out["scene"] = sim.scenario.description
        out["replies"] = [{"line": r.line, "ok": r.ok, "message": r.message} for r in replies]
        if on_reply:
            for r in replies:
                on_reply(r)
    return out


async def run_lockstep(scenario: str, *, script: str | None = None, seed: int = 0, config_dir: str | None = None,
                       log_path: str | Path | None = None, take: str | None = None,
                       interpolation: str = "framing", faults: Sequence[tuple[float, str]] = ()) -> dict:
    """The same flight in ONE process on virtual time (run it with
    :func:`groundstation.clock.run_virtual`): the world's SITLs and NatNet fake on this
    loop, still over loopback sockets, the clock jumping from timer to timer. Nothing
    depends on the machine's speed or load, so the same take, script and seed give the same
    setpoints, tick for tick. ``faults``: (s after the script starts, a fault line of
    fakes/world.py, e.g. ``link D2 down``); their answers are in the summary's ``faults``."""
    from groundstation.fakes.actors import load_scenario
    from groundstation.fakes.world import World
    from groundstation.operator import parse_script, run_script
    from groundstation.mocap.recording import open_frames
    sc = load_scenario(scenario, config_dir)
    frames = None
    if take is not None:
        sc = take_scenario(sc, take)
        frames = open_frames(take)
    world = World(sc, 1.0, seed, config_dir=config_dir, take=frames)
    await world.start()
    try:
        base = load_station_config(config_dir)
        camera = base.drones[0].camera if base.drones else ""
        ports = world.ports()
        drones = tuple(DroneConfig(n, ports["bodies"][n], camera, f"tcp:127.0.0.1:{port}")
                       for n, port in ports["mavlink"].items())
        cfg = replace(base, drones=drones, actors=tuple(sc.actors))
        config = load_config(config_dir)
        clock = Clock(1.0)
        rt = await connect_station(cfg, config, clock, {d.name: d.vehicle for d in drones}, config_dir=config_dir,
                                   log_path=log_path, interpolation=interpolation,
                                   meta={"command": "replay", "scenario": sc.name, "seed": seed, "lockstep": True})
        collector = Collector(tuple(config.arena.size), config.arena.actor_radius, cfg.rate_hz)
        rt.listeners.append(lambda tel: collector(tel, rt))
        mocap = asyncio.get_running_loop().create_task(rt.run_mocap(f"natnet://127.0.0.1:{ports['natnet']}"))
        await rt.start()
        try:
            sim = Simulation.__new__(Simulation)  # only for its mocap wait
            sim.runtime, sim.scenario, sim.clock = rt, sc, clock
            await sim.wait_for_mocap()
            text = sc.script if script is None else script
            answers: list[str] = []

            async def inject() -> None:
                t0 = clock.now()
                for at, line in sorted(faults):
                    await clock.sleep(t0 + at - clock.now())
                    answers.append(f"{clock.now() - t0:.2f} {line}: {world.control(line)}")
                    rt.event(None, "warning", f"fault injected: {line}")

            injector = asyncio.get_running_loop().create_task(inject())
            try:
                replies = await run_script(rt, parse_script(text, f"{sc.name} script"), clock)
            finally:
                injector.cancel()
            out = summarize(collector, rt, 1.0)
            out["scene"] = sc.description
            out["replies"] = [{"line": r.line, "ok": r.ok, "message": r.message, "warnings": list(r.warnings)}
                              for r in replies]
            out["faults"] = answers
        finally:
            await rt.stop()
            mocap.cancel()
            await asyncio.gather(mocap, return_exceptions=True)
    finally:
        await world.stop()
    return out


# --------------------------------------------------------------------------- CLI


def add_arguments(parser: argparse.ArgumentParser) -> None:
    if parser.prog.endswith("replay"):
        parser.add_argument("file", metavar="FILE", help="a .gsrec take")
    parser.add_argument("--scenario", default="paper-1", help="a scenario of scenarios.toml (see --list)")
    parser.add_argument("--list", action="store_true", help="list the scenarios and exit")
    parser.add_argument("--script", default=None, metavar="FILE", help="run this script and exit with a summary")
    parser.add_argument("--json", action="store_true", help="run the script to the end; print the summary as JSON")
    parser.add_argument("--speed", type=float, default=1.0, help="N times faster than real time (default 1)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the world's noise and wind")
    parser.add_argument("--config", default=None, metavar="DIR", help="a folder of TOML files over the defaults")
    parser.add_argument("--log", default=None, metavar="FILE", help="flight log (default: log_dir/sim-<time>.gslog)")
    parser.add_argument("--interpolation", choices=("framing", "linear"), default="framing",
                        help="transitions in framing space (default) or the paper's linear-world baseline")
    try:
        from groundstation.ui import add_ui_arguments
        add_ui_arguments(parser)
    except ImportError:  # pragma: no cover
        pass


def format_summary(s: dict) -> str:
    def f(v, fmt):
        return "-" if v is None else format(v, fmt)
    lines = [f"scenario {s.get('scenario', '?')}: {s['duration_s']:.1f} s at speed {s['speed']:g}"]
    if str(s.get("scenario", "")).startswith(("random:", "chase:")) and s.get("scene"):
        lines.append(f"  the scene: {s['scene']}")
    lines += [
             f"  in frame {f(s['in_frame_ratio'], '.1%')} of the shot's ticks; framing error rms "
             f"{f(s['framing_error_rms'], '.3f')} max {f(s['framing_error_max'], '.3f')} (screen units), "
             f"{f(s.get('framing_error_rms_steady'), '.3f')} once each transition ended; aim error rms "
             f"{f(s.get('aim_error_deg_rms'), '.2f')} deg; the plan's own framing rms {f(s.get('plan_framing_error_rms'), '.3f')}",
             f"  closest to an actor {f(s['min_actor_distance_m'], '.2f')} m (safety radius "
             f"{s['safety_radius_m']:.2f} m); left the arena: {'YES' if s['left_arena'] else 'no'}",
             f"  tracking error rms {f(s['tracking_error_rms_m'], '.3f')} m; top speed {s['max_speed_mps']:.2f} m/s",
             f"  {s['ticks']} ticks, {s['deadline_misses']} deadline misses, jitter p99 {s['jitter_p99_ms']:.1f} ms"]
    if not s["kept_up"]:
        lines.append(f"  WARNING: this machine did not keep up at speed {s['speed']:g}: try a lower --speed")
    for r in s.get("replies", []):
        if not r["ok"]:
            lines.append(f"  refused: {r['line']!r}: {r['message']}")
    for e in s.get("events", []):
        lines.append(f"  event {e}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from groundstation.fakes.actors import load_scenarios
    try:
        scenarios = load_scenarios(args.config)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.list:
        for name, sc in scenarios.items():
            print(f"{name:10s} {sc.description}")
        print(f"{'random:SEED':10s} a scene drawn from the seed: 1-3 actors standing or walking anywhere, "
              "the drone at a corner, shots from the vocabulary ([random] of scenarios.toml)")
        print(f"{'chase:SEED':10s} random:SEED with the first shot's subject turning on the drone and walking at it")
        return 0
    take = getattr(args, "file", None)
    if take is not None and not Path(take).is_file():
        print(f"error: {take}: no such file", file=sys.stderr)
        return 2
    if args.scenario not in scenarios:
        from groundstation.fakes.actors import load_scenario
        try:  # random:SEED or chase:SEED, a scene drawn for this arena (fakes/scenes.py)
            load_scenario(args.scenario, args.config)
        except ConfigError as exc:
            if not args.scenario.startswith(("random:", "chase:")):
                exc = ConfigError(f"--scenario {args.scenario!r}: no such scenario (known: {', '.join(scenarios)}, "
                                  "or random:SEED, chase:SEED)")
            print(f"error: {exc}", file=sys.stderr)
            return 2
    if not args.speed > 0:
        print(f"error: --speed must be positive, got {args.speed}", file=sys.stderr)
        return 2
    cfg = load_station_config(args.config)
    log_path = Path(args.log) if args.log else default_log_path(cfg, "sim")
    script = None
    if args.script:
        try:
            script = Path(args.script).read_text(encoding="utf-8")
        except OSError as exc:
            print(f"error: --script {args.script}: {exc.strerror}", file=sys.stderr)
            return 2
    if take is not None:  # replay: lock-step on virtual time, repeatable tick for tick
        from groundstation.clock import run_virtual
        try:
            summary = run_virtual(run_lockstep(args.scenario, script=script, seed=args.seed, config_dir=args.config,
                                               log_path=log_path, take=take, interpolation=args.interpolation))
        except (ConfigError, RuntimeError, ValueError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 1
        summary.update(scenario=f"replay of {take}", flight_log=str(log_path))
        print(json.dumps(summary) if args.json else format_summary(summary))
        return 0
    from groundstation.operator import stdin_is_terminal
    try:
        ui_opts = checked_ui_options(args)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    batch = args.json or args.script is not None
    tty = stdin_is_terminal()
    if tty and (ui_opts is not None or not batch):
        return asyncio.run(_interactive(args, log_path, script, ui_opts))
    # the script to its end and a summary: asked for (--json, --script), or no terminal for
    # the prompt (a service, a container, ssh without a tty): then --ui is the operator's
    import signal
    from groundstation.runtime import headless_note
    said = sys.stderr if args.json else sys.stdout  # --json: stdout is the summary alone
    which = args.script or f"the {args.scenario} script"

    def ready(url: str) -> None:
        print(f"web interface: {url}", file=said, flush=True)
        if not tty:
            print(headless_note(url, False, f"running {which} to its end"), file=said, flush=True)
    if not tty and ui_opts is None and not batch:
        print(headless_note(None, False, f"running {which} to its end"), file=said, flush=True)
    try:
        summary = asyncio.run(run_simulation(args.scenario, script=script, speed=args.speed, seed=args.seed,
                                             config_dir=args.config, log_path=log_path,
                                             interpolation=args.interpolation, take=take, ui=ui_opts,
                                             on_ui_ready=ready, stop_signals=(signal.SIGINT, signal.SIGTERM)))
    except (ConfigError, RuntimeError, ValueError) as exc:  # ValueError: a bad script line, a busy --ui-port
        print(f"error: {exc}", file=sys.stderr)
        return 1
    summary["flight_log"] = str(log_path)
    print(json.dumps(summary) if args.json else format_summary(summary))
    return 0


async def _interactive(args: argparse.Namespace, log_path: Path, script: str | None,
                       ui_opts: dict | None) -> int:
    from groundstation.operator import parse_script, run_prompt, run_script
    async with Simulation(args.scenario, speed=args.speed, seed=args.seed, config_dir=args.config,
                          log_path=log_path, interpolation=args.interpolation) as sim:
        if args.scenario.startswith("random:"):
            print(f"the scene: {sim.scenario.description}", flush=True)
        ui = None
        if ui_opts is not None:
            from groundstation.ui import serve_ui
            ui = asyncio.get_running_loop().create_task(
                serve_ui(sim.runtime, **ui_opts, on_ready=lambda url: print(f"web interface: {url}", flush=True)))
        try:
            if script is not None:
                await run_script(sim.runtime, parse_script(script, args.script), sim.clock)
            await run_prompt(sim.runtime, history_file=log_path.parent / ".history", clock=sim.clock)
        finally:
            if ui is not None:
                ui.cancel()
                await asyncio.gather(ui, return_exceptions=True)
        print(format_summary({**sim.summary(), "scenario": args.scenario, "scene": sim.scenario.description}))
    print(f"flight log: {log_path}")
    return 0
