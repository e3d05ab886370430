"""The navigator: arrive with ease-in and ease-out, barriers that are never crossed,
speed and acceleration limits, the course."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings, strategies as st

from groundstation.config import ConfigError, load_config
from groundstation.navigator import (
    Box, NavigatorConfig, actor_reserve, barriers, detour, give_way, hold, initial_state, load_navigator_config,
    nav_bounds, navigate,
)
from groundstation.planner import FramingPoint
from groundstation.safety import geofence_bounds
from groundstation.types import CameraGoal, Pose, WorldState

ARENA = load_config().arena
NC = load_navigator_config()
LO, HI = geofence_bounds(ARENA)
EMPTY = WorldState(0.0, {})


def fly(state, goal_at, world_at, t_end, dt, cfg=NC, actors=()):
    """Run the loop; yields every NavOutput. goal_at(t) -> CameraGoal, world_at(t) -> WorldState."""
    t = state.t
    while t < t_end - 1e-9:
        t += dt
        out = navigate(state, goal_at(t), world_at(t), t, cfg, ARENA, actors=actors)
        yield state, out
        state = out.state


def test_config_defaults_and_errors(tmp_path):
    assert NC == NavigatorConfig() and NC.obstacles == ()
    (tmp_path / "planner.toml").write_text("[navigator]\nmax_sped = 2\n")
    with pytest.raises(ConfigError, match=r"planner.toml: navigator: unknown key 'max_sped'"):
        load_navigator_config(tmp_path)
    (tmp_path / "planner.toml").write_text("[navigator]\nobstacles = [{ min = [0, 0, 0], max = [1, 1] }]\n")
    with pytest.raises(ConfigError, match=r"obstacles\[0\].max: must be \[x, y, z\]"):
        load_navigator_config(tmp_path)
    (tmp_path / "planner.toml").write_text("[navigator]\nbrake_fraction = 1.5\n")
    with pytest.raises(ConfigError, match="brake_fraction"):
        load_navigator_config(tmp_path)
    (tmp_path / "planner.toml").write_text(
        "[navigator]\nmax_speed = 0.5\nobstacles = [{ min = [0, 0, 0], max = [1, 1, 3] }]\n")
    cfg = load_navigator_config(tmp_path)
    assert cfg.max_speed == 0.5 and cfg.obstacles == (Box((0.0, 0.0, 0.0), (1.0, 1.0, 3.0)),)


def test_arrive_eases_in_and_out_and_stops_on_the_goal():
    goal = CameraGoal(0.0, (2.0, 1.0, 1.5), 0.3, 0.0)
    state = initial_state((-2.0, -1.0, 1.5), (0.0, 0.0, 0.0), 0.0)
    outs = [o for _, o in fly(state, lambda t: goal, lambda t: EMPTY, 12.0, 0.02)]
    speeds = [math.hypot(*o.setpoint.velocity) for o in outs]
    assert speeds[0] < 0.05 and max(speeds) == pytest.approx(NC.max_speed)  # ease in, cruise
    assert all(math.hypot(*o.accel) <= NC.max_accel + 1e-9 for o in outs)
    end = outs[-1].setpoint
    assert math.dist(end.position, goal.position) < 0.01 and math.hypot(*end.velocity) < 0.02  # ease out
    # No overshoot past the goal along the line of travel.
    along = [(o.setpoint.position[0] - 2.0) for o in outs]
    assert max(along) < 0.02
    assert end.course == pytest.approx(0.3)


def test_moving_goal_is_followed_without_lag_once_caught_up():
    v = (0.4, 0.0, 0.0)

    def goal(t):
        return CameraGoal(t, (-2.0 + v[0] * t, 0.0, 1.5), 0.0, 0.0)
    state = initial_state((-2.0, 0.0, 1.5), v, 0.0)
    outs = [o for _, o in fly(state, goal, lambda t: EMPTY, 6.0, 0.02)]
    assert math.dist(outs[-1].setpoint.position, goal(6.0).position) < 0.05
    assert outs[-1].setpoint.velocity[0] == pytest.approx(0.4, abs=0.02)


def test_a_goal_inside_an_actor_is_approached_to_the_barrier_only():
    world = WorldState(0.0, {"A": Pose.from_heading(0.0, (0.0, 0.0, 1.6), 0.0)})
    goal = CameraGoal(0.0, (0.0, 0.0, 1.6), 0.0, 0.0)
    state = initial_state((-3.0, 0.0, 1.6), (0.0, 0.0, 0.0), 0.0)
    outs = [o for _, o in fly(state, lambda t: goal, lambda t: world, 10.0, 0.05, actors=("A",))]
    clearance = [math.dist(o.setpoint.position, (0, 0, 1.6)) for o in outs]
    keep = ARENA.actor_radius + NC.keep_out
    assert min(clearance) >= keep - 1e-9
    assert clearance[-1] == pytest.approx(keep + actor_reserve(0.0, NC), abs=0.02)


def test_a_hold_gives_way_to_a_walker_and_comes_back():
    # a drone holding at eye height; an actor walks straight through its point at 0.8 m/s
    point = (0.0, 0.0, 1.6)
    state = initial_state(point, (0.0, 0.0, 0.0), 0.0)
    dt, t, closest = 0.02, 0.0, math.inf
    keep = ARENA.actor_radius + NC.keep_out
    while t < 16.0:
        t += dt
        eye = (-3.0 + 0.8 * t, 0.1, 1.6) if t < 7.5 else (3.0, 0.1, 1.6)
        world = WorldState(t, {"A": Pose.from_heading(t, eye, 0.0)},
                           velocities={"A": (0.8, 0.0, 0.0) if t < 7.5 else (0.0, 0.0, 0.0)})
        out = hold(state, point, 0.0, world, t, NC, ARENA, actors=("A",))
        state = out.state
        closest = min(closest, math.dist(state.position, eye))
    assert closest >= keep - 1e-6
    # the walker gone past, the drone is back on its point (within the walker's reserve)
    assert math.dist(state.position, point) < 0.05


def test_give_way_is_rest_when_standing_is_safe_and_away_from_a_walker_when_not():
    world = WorldState(0.0, {"A": Pose.from_heading(0.0, (0.0, 0.0, 1.6), 0.0)}, velocities={"A": (0.0, 0.0, 0.0)})
    found = barriers((2.0, 0.0, 1.6), world, ("A",), ARENA.actor_radius, ARENA, NC, 0.02)
    assert give_way(found, NC.escape_speed) == (0.0, 0.0, 0.0)
    walking = WorldState(0.0, {"A": Pose.from_heading(0.0, (0.0, 0.0, 1.6), 0.0)}, velocities={"A": (0.8, 0.0, 0.0)})
    near = (ARENA.actor_radius + NC.keep_out + 0.2, 0.0, 1.6)
    found = barriers(near, walking, ("A",), ARENA.actor_radius, ARENA, NC, 0.02)
    v = give_way(found, NC.escape_speed)
    assert v[0] > 0.5 and abs(v[1]) < 1e-6  # retreats along the walk, at most its speed
    assert all(v[0] * b.normal[0] + v[1] * b.normal[1] + v[2] * b.normal[2] >= b.bound - 1e-6 for b in found)


def test_an_actor_near_a_wall_across_the_way_is_flown_round_its_open_side():
    # random:23: the drone between the wall and an actor standing 0.96 m from it, its goal
    # on the far side along the wall: the way along the wall is shut (the keep-out is
    # wider than the gap), the drone goes round the room's side and gets there
    lo, hi = nav_bounds(ARENA, NC)
    eye = (0.65, lo[1] + 0.96, 1.6)
    world = WorldState(0.0, {"A": Pose.from_heading(0.0, eye, 0.0)}, velocities={"A": (0.0, 0.0, 0.0)})
    goal = CameraGoal(0.0, (2.43, lo[1] + 0.05, 1.45), 2.7, 0.0)
    start = (-0.69, lo[1] + 0.06, 1.5)
    via = detour(start, goal.position, world, ("A",), ARENA.actor_radius, ARENA, NC)
    assert via is not None and via[1] > start[1] + 0.2  # round the side away from the wall
    assert detour(start, (-2.0, lo[1] + 0.05, 1.5), world, ("A",), ARENA.actor_radius, ARENA, NC) is None
    state = initial_state(start, (0.0, 0.0, 0.0), 0.0)
    keep = ARENA.actor_radius + NC.keep_out
    outs = [o for _, o in fly(state, lambda t: goal, lambda t: world, 25.0, 0.05, actors=("A",))]
    assert min(math.dist(o.setpoint.position, eye) for o in outs) >= keep - 1e-9
    assert all(lo[i] - 1e-9 <= o.setpoint.position[i] <= hi[i] + 1e-9 for o in outs for i in range(3))
    assert math.dist(outs[-1].setpoint.position, goal.position) < 0.05


def test_goal_behind_a_box_never_enters_it():
    cfg = NavigatorConfig(obstacles=(Box((-0.5, -0.5, 0.0), (0.5, 0.5, 3.0)),))
    goal = CameraGoal(0.0, (2.0, 0.0, 1.5), 0.0, 0.0)
    state = initial_state((-2.0, 0.0, 1.5), (0.0, 0.0, 0.0), 0.0)
    for _, o in fly(state, lambda t: goal, lambda t: EMPTY, 8.0, 0.05, cfg=cfg):
        x, y, _ = o.setpoint.position
        assert not (-0.5 - cfg.keep_out + 1e-9 < x < 0.5 + cfg.keep_out - 1e-9
                    and -0.5 - cfg.keep_out + 1e-9 < y < 0.5 + cfg.keep_out - 1e-9)


def test_course_turns_with_the_lag_and_a_stale_tick_is_a_no_op():
    world = WorldState(0.0, {"A": Pose.from_heading(0.0, (0.0, 0.0, 1.6), 0.0)})
    point = FramingPoint(("A",), ((0.0, 0.0),), 0.0, 0.0, 1.0)
    goal = CameraGoal(0.0, (2.0, 0.0, 1.6), math.pi, 0.0, framing=point)
    state = initial_state((0.0, -2.0, 1.6), (0.0, 0.0, 0.0), 0.0)
    out = navigate(state, goal, world, 0.02, NC, ARENA)
    bearing = math.atan2(-out.setpoint.position[1], -out.setpoint.position[0])
    assert out.setpoint.course == pytest.approx(bearing, abs=1e-9)  # still looking at A from where it is
    again = navigate(out.state, goal, world, 0.02, NC, ARENA)
    assert again.state == out.state and again.accel == (0.0, 0.0, 0.0)
    late = navigate(out.state, goal, world, 5.0, NC, ARENA)
    assert any("integrated as" in w for w in late.warnings)


coord_x = st.floats(LO[0], HI[0], allow_nan=False)
coord_y = st.floats(LO[1], HI[1], allow_nan=False)
coord_z = st.floats(0.2, HI[2], allow_nan=False)
unit = st.floats(-1.0, 1.0, allow_nan=False)
point = st.tuples(st.floats(-6, 6, allow_nan=False), st.floats(-5, 5, allow_nan=False),
                  st.floats(-1, 4, allow_nan=False))


@settings(max_examples=1000, deadline=None)
@given(actors=st.lists(st.tuples(coord_x, coord_y, st.floats(1.0, 1.8)), max_size=3),
       start=st.tuples(coord_x, coord_y, coord_z), v0=st.tuples(unit, unit, unit),
       goals=st.lists(point, min_size=1, max_size=3), dt=st.floats(0.02, 0.12))
def test_never_inside_a_radius_outside_the_arena_or_over_the_limits(actors, start, v0, goals, dt):
    """1,000 random scenes: up to three actors standing anywhere (near walls, near the
    floor, near each other), the drone anywhere outside them with a velocity it can still
    brake from, goals anywhere (inside actors, beyond the walls) jumping every second, the
    tick anywhere from 20 to 120 ms. (Walking actors: the paper-2 and paper-4 rehearsals
    in test_transitions.py; a walker can corner a drone against a wall.)"""
    bodies = {f"P{i}": Pose.from_heading(0.0, p, 0.0) for i, p in enumerate(actors)}
    keep = ARENA.actor_radius + NC.keep_out
    for p in bodies.values():
        if math.dist(start, p.position) < keep + actor_reserve(0.0, NC) + 0.01:
            return  # the drone starts clear of everyone (an assume that rejects too often)
    # A start velocity the drone can brake from: towards each wall of the flight volume
    # (the floor is arena.min_height) and each actor, within reach.
    v = list(v0)
    flo, fhi = nav_bounds(ARENA, NC)
    for i in range(3):
        for sign, gap in ((1.0, start[i] - flo[i]), (-1.0, fhi[i] - start[i])):
            limit = math.sqrt(2 * NC.brake_accel * max(0.0, gap))
            if -sign * v[i] > limit:
                v[i] = -sign * limit
    for p in bodies.values():
        d = [start[i] - p.position[i] for i in range(3)]
        n = math.sqrt(sum(x * x for x in d))
        approach = -sum(v[i] * d[i] / n for i in range(3))
        limit = math.sqrt(2 * NC.brake_accel * (n - keep - actor_reserve(0.0, NC)))
        if approach > limit:
            v = [v[i] + (approach - limit) * d[i] / n for i in range(3)]
    speed = math.sqrt(sum(x * x for x in v))
    if speed > NC.max_speed:
        v = [x * NC.max_speed / speed for x in v]
    def world_at(t):
        return WorldState(t, bodies)

    def goal_at(t):
        return CameraGoal(t, goals[min(int(t), len(goals) - 1)], 0.0, 0.0)

    state = initial_state(start, tuple(v), 0.0)
    for prev, out in fly(state, goal_at, world_at, 3.0, dt, actors=tuple(bodies)):
        sp = out.setpoint
        # To a micrometre: a drone squeezed into the tip of a wedge (an actor near the floor)
        # creeps there at rounding speeds.
        assert all(LO[i] - 1e-6 <= sp.position[i] <= HI[i] + 1e-6 for i in range(3)), sp.position
        world = world_at(sp.t)
        for name, p in world.bodies.items():
            assert math.dist(sp.position, p.position) >= ARENA.actor_radius + NC.keep_out - 1e-6, \
                (name, sp.position)
        assert math.hypot(*sp.velocity) <= NC.max_speed + 1e-9
        # within max_accel, or escape_accel where max_accel cannot keep clear; where even
        # that cannot (said: a wall and an actor closing in at once) the wall holds first
        if not any("cannot keep clear" in w for w in out.warnings):
            assert math.hypot(*out.accel) <= NC.escape_accel + 1e-6
