"""A kinematic rehearsal of the paper's four experiments: director, planner, navigator,
and a drone that is exactly where the navigator's setpoint says (no physics).

Shared by tests/test_transitions.py and benchmarks/plot_transitions.py. Scripts follow
shared/reference/SCENARIOS.md; the actors are fakes/actors.py's paper-1..paper-4.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

from groundstation.fakes.actors import actor_pose, load_scenario
from groundstation.config import Config, load_config
from groundstation.director import direct
from groundstation.framing.camera import Camera, Orientation, in_frame, project
from groundstation.navigator import NavigatorConfig, initial_state, load_navigator_config, navigate
from groundstation.planner import PlannerConfig, goal_at, load_planner_config, plan_transition
from groundstation.psl import parse
from groundstation.runtime import look_at
from groundstation.types import Pose, WorldState

#: (start time s, sentence) per scenario, and how long each runs (s).
SCRIPTS: Mapping[str, tuple[tuple[tuple[float, str], ...], float]] = {
    "paper-1": (((0.0, "MS on A front"), (16.0, "MS on A 34backright"),
                 (34.0, "CU on A 34left screenleft"), (50.0, "FS on A left")), 64.0),
    "paper-2": (((0.0, "MS on A 34left screencenter"),), 40.0),
    "paper-3": (((0.0, "MS on A screenleft and B screenright"),
                 (20.0, "MS on B screenright and A screenleft")), 44.0),
    "paper-4": (((0.0, "MS on A screenleft and B screenright"),), 24.0),
}
START = (-3.0, -2.0, 1.5)  # after take-off from (-3, -2, 0), heading +x (SCENARIOS.md)


@dataclass(frozen=True)
class Tick:
    """One tick of a rehearsal: the drone, its goal, and what its camera sees."""

    t: float
    shot: int
    progress: float
    position: tuple[float, float, float]
    velocity: tuple[float, float, float]
    accel: tuple[float, float, float]
    course: float
    goal: tuple[float, float, float]
    seen: Mapping[str, tuple[float, float, float]]  # subject -> screen x, y, depth
    wanted: Mapping[str, tuple[float, float]]  # subject -> the goal's screen position
    actors: Mapping[str, tuple[float, float, float]]
    in_frame: bool
    error: float  # max screen distance seen - wanted, normalized units
    clearance: float  # min distance to any actor (m)


def world_at(scripts, t: float, dt: float) -> WorldState:
    poses = {n: actor_pose(s, t) for n, s in scripts.items()}
    before = {n: actor_pose(s, t - dt) for n, s in scripts.items()}
    vel = {n: tuple((poses[n].position[i] - before[n].position[i]) / dt for i in range(3)) for n in poses}
    return WorldState(t, poses, vel)


def rehearse(name: str, mode: str = "framing", camera: Camera | None = None, dt: float = 0.05,
             config: Config | None = None, planner: PlannerConfig | None = None,
             navigator: NavigatorConfig | None = None) -> list[Tick]:
    """Fly scenario ``name`` kinematically; one :class:`Tick` per ``dt`` (s)."""
    config = config or load_config()
    planner = planner or load_planner_config()
    navigator = navigator or load_navigator_config()
    camera = camera or config.camera()
    scripts = load_scenario(name).actors
    shots, t_end = SCRIPTS[name]
    names = tuple(scripts)
    state = initial_state(START, (0.0, 0.0, 0.0), 0.0)
    course, pitch = 0.0, camera.mount.clamp_pitch(0.0)
    ticks: list[Tick] = []
    k, tr, hint = -1, None, None
    steps = int(round(t_end / dt))
    for i in range(steps + 1):
        t = i * dt
        world = world_at(scripts, t, dt)
        if k + 1 < len(shots) and t >= shots[k + 1][0] - 1e-9:
            k += 1
            spec = direct(parse(shots[k][1]), config.framing, names)
            drone = Pose.from_heading(t, state.position, course)
            tr = plan_transition(spec, world, drone, camera, t, planner, config.arena, mode=mode,
                                 camera_pitch=pitch, actors=names)
            hint = None
        out = goal_at(tr, world, t, camera, planner, config.arena, hint)
        hint = out.placement
        nav = navigate(state, out.goal, world, t, navigator, config.arena, actors=names)
        state = nav.state
        sp = nav.setpoint
        course, pitch = sp.course, out.goal.camera_pitch
        if not camera.mount.is_fixed:
            # a gimbal is aimed from where the drone is, as the runtime aims it (look_at)
            targets = {n: out.goal.framing.screen_of(n) for n in (s.name for s in tr.spec.subjects)}
            aim = look_at(camera, sp.position, world.bodies, targets)
            if aim is not None:
                pitch = camera.mount.clamp_pitch(aim.pitch)
        o = Orientation(course, pitch, 0.0)
        seen = {s.name: project(camera, sp.position, o, world.bodies[s.name].position) for s in tr.spec.subjects}
        wanted = {n: out.goal.framing.screen_of(n) for n in seen}
        ok = all(in_frame((x, y), d) for x, y, d in seen.values())
        err = max((math.hypot(x - wanted[n][0], y - wanted[n][1]) if d > 0 else math.inf)
                  for n, (x, y, d) in seen.items())
        ticks.append(Tick(t, k, out.progress, sp.position, sp.velocity, nav.accel, course, out.goal.position,
                          seen, wanted, {n: p.position for n, p in world.bodies.items()}, ok, err,
                          min(math.dist(sp.position, p.position) for p in world.bodies.values())))
    return ticks


def summary(ticks: list[Tick]) -> dict:
    """In-frame ratio, composition error (RMS, max), clearance, speed and accel maxima."""
    errs = [k.error for k in ticks[1:]]  # tick 0 is where the drone was before the first goal
    finite = [e for e in errs if math.isfinite(e)]
    return {
        "in_frame": sum(k.in_frame for k in ticks[1:]) / max(1, len(ticks) - 1),
        "error_max": max(errs) if errs else 0.0,
        "error_rms": math.sqrt(sum(e * e for e in finite) / len(finite)) if finite else math.inf,
        "clearance_min": min(k.clearance for k in ticks),
        "speed_max": max(math.hypot(*k.velocity) for k in ticks),
        "accel_max": max(math.hypot(*k.accel) for k in ticks),
    }
