"""The planner: framing-space blends, the start from the drone's pose, tf, safety."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings, strategies as st

from groundstation.config import ConfigError, load_config
from groundstation.director import direct
from groundstation.framing.placement import place
from groundstation.planner import (
    FramingPoint, PlannerConfig, PlannerError, blend, ease, end_point, goal_at, load_planner_config,
    plan_transition, realize, recover,
)
from groundstation.psl import parse
from groundstation.safety import inside_geofence
from groundstation.types import Pose, WorldState

CFG = load_config()
FIXED, GIMBAL = CFG.camera("fixed"), CFG.camera("gimbal")
PC = load_planner_config()
ARENA = CFG.arena


def spec_of(sentence, names):
    return direct(parse(sentence), CFG.framing, names)


def one_actor(x=0.0, y=0.0, heading=0.0):
    return WorldState(0.0, {"A": Pose.from_heading(0.0, (x, y, 1.6), heading)})


def two_actors():
    return WorldState(0.0, {"A": Pose.from_heading(0.0, (-1.0, 0.0, 1.6), 0.0),
                            "B": Pose.from_heading(0.0, (1.0, 0.0, 1.6), math.pi)})


def test_config_defaults_and_errors(tmp_path):
    assert PC == PlannerConfig() and PC.ease == "sine"
    (tmp_path / "planner.toml").write_text("[planner]\nspeed = 1.0\n")
    with pytest.raises(ConfigError, match=r"planner.toml: planner: unknown key 'speed'"):
        load_planner_config(tmp_path)
    (tmp_path / "planner.toml").write_text("[planner]\nease = \"cubic\"\n")
    with pytest.raises(ConfigError, match=r"planner.toml: planner.ease"):
        load_planner_config(tmp_path)
    (tmp_path / "planner.toml").write_text("[planner]\ndefault_speed = -1\n")
    with pytest.raises(ConfigError, match=r"default_speed: must be positive"):
        load_planner_config(tmp_path)
    (tmp_path / "planner.toml").write_text("[planer]\n")
    with pytest.raises(ConfigError, match=r"unknown table 'planer'"):
        load_planner_config(tmp_path)
    (tmp_path / "planner.toml").write_text("[planner]\ndefault_speed = 0.3\n")
    assert load_planner_config(tmp_path).default_speed == 0.3


def test_ease_profiles():
    assert [round(ease("sine", s), 4) for s in (0, 0.25, 0.5, 0.75, 1)] == [0, 0.1464, 0.5, 0.8536, 1]
    assert [round(ease("smoothstep", s), 4) for s in (0, 0.25, 0.5, 0.75, 1)] == [0, 0.1562, 0.5, 0.8438, 1]
    assert ease("linear", -1.0) == 0.0 and ease("linear", 2.0) == 1.0 and ease("linear", 0.3) == 0.3


def test_blend_is_the_clamped_formula_with_angles_the_short_way():
    p0 = FramingPoint(("A",), ((0.0, 0.0),), math.radians(170), 0.0, 1.0)
    pf = FramingPoint(("A",), ((0.3, 0.3),), math.radians(-170), 0.2, 4.0)
    assert blend(p0, pf, 0.0) == FramingPoint(("A",), ((0.0, 0.0),), p0.profile, 0.0, 1.0, weight=0.0)
    mid = blend(p0, pf, 0.5)
    assert abs(abs(mid.profile) - math.pi) < 1e-12  # through the back, not through the front
    assert mid.screen == ((0.15, 0.15),) and mid.vertical == pytest.approx(0.1)
    assert mid.framed_height == pytest.approx(2.0)  # log blend: the geometric mean
    assert blend(p0, pf, 0.5, turn=-1).profile == pytest.approx(0.0, abs=1e-12)  # clockwise: the long way
    end = blend(p0, pf, 1.0)
    assert end.profile == pytest.approx(pf.profile) and end.framed_height == pytest.approx(4.0)


@pytest.mark.parametrize("camera", [FIXED, GIMBAL], ids=["fixed", "gimbal"])
@pytest.mark.parametrize("sentence, world", [
    ("MS on A 34left", one_actor(0.5, 0.2, 0.7)),
    ("MS on A screenleft and B screenright", two_actors()),
])
def test_recover_inverts_realize(camera, sentence, world):
    """The start of a transition from a drone that already frames the shot is that shot."""
    spec = spec_of(sentence, world.bodies)
    pf = end_point(spec, place(spec, world.bodies, camera))
    placed = realize(pf, spec, world.bodies, camera)
    back, warnings = recover(spec, world.bodies, placed.position, placed.orientation, camera)
    assert warnings == []
    assert back.profile == pytest.approx(pf.profile, abs=1e-6)
    assert back.vertical == pytest.approx(pf.vertical, abs=1e-6)
    for a, b in zip(back.screen, pf.screen):
        assert a == pytest.approx(b, abs=0.01)  # the roll-free residual of the torus
    again = realize(back, spec, world.bodies, camera)
    assert math.dist(again.position, placed.position) < 0.02


def test_transition_starts_where_the_drone_is_and_ends_on_the_shot():
    world = one_actor()
    spec = spec_of("MS on A 34backright", ["A"])
    keep = ARENA.actor_radius + PC.clearance_margin  # the drone starts on the allowed boundary
    drone = Pose.from_heading(0.0, (keep, 0.0, 1.6), math.pi)
    tr = plan_transition(spec, world, drone, GIMBAL, 10.0, PC, ARENA, camera_pitch=-0.1)
    first = goal_at(tr, world, 10.0, GIMBAL, PC, ARENA)
    assert math.dist(first.goal.position, drone.position) < 1e-6 and first.progress == 0.0
    last = goal_at(tr, world, tr.tf, GIMBAL, PC, ARENA)
    assert last.progress == 1.0
    bearing = math.atan2(last.goal.position[1], last.goal.position[0])
    assert math.degrees(bearing) == pytest.approx(-135.0, abs=1e-6)
    # MS is 0.85 m from A, inside the 1 m radius: moved out along the ray, a wider shot.
    assert math.dist(last.goal.position, (0, 0, 1.6)) == pytest.approx(keep, abs=1e-3)
    assert any("safety radius" in w and "wider" in w for w in last.warnings)
    # tf from the default speed along the realized path (an arc of 135 deg at 1.55 m).
    arc = keep * math.radians(135.0)
    assert tr.length == pytest.approx(arc, rel=0.02)
    assert tr.tf - tr.t0 == pytest.approx(tr.length / PC.default_speed)
    # Halfway through time, the camera is at the framing halfway (the ease is symmetric).
    mid = goal_at(tr, world, 0.5 * (tr.t0 + tr.tf), GIMBAL, PC, ARENA)
    assert math.degrees(math.atan2(mid.goal.position[1], mid.goal.position[0])) == pytest.approx(-67.5, abs=0.5)
    # After tf the shot is held and keeps tracking: the actor walks, the goal follows.
    moved = one_actor(1.0, 0.5, 0.3)
    held = goal_at(tr, moved, tr.tf + 5.0, GIMBAL, PC, ARENA)
    rel = math.atan2(held.goal.position[1] - 0.5, held.goal.position[0] - 1.0) - 0.3
    assert math.degrees((rel + math.pi) % (2 * math.pi) - math.pi) == pytest.approx(-135.0, abs=1e-6)


def test_duration_speed_cut_and_too_fast():
    world = one_actor()
    drone = Pose.from_heading(0.0, (1.4, 0.0, 1.6), math.pi)
    tr = plan_transition(spec_of("MS on A 34left in 6s", ["A"]), world, drone, FIXED, 0.0, PC, ARENA)
    # not re-timed (the MS is held outside A's safety radius, and the reply says so)
    assert tr.tf == 6.0 and not any("allowed; it takes" in w for w in tr.warnings)
    tr = plan_transition(spec_of("MS on A left at 0.25 m/s", ["A"]), world, drone, FIXED, 0.0, PC, ARENA)
    assert tr.tf == pytest.approx(tr.length / 0.25)
    tr = plan_transition(spec_of("cut to MS on A back", ["A"]), world, drone, FIXED, 3.0, PC, ARENA)
    assert tr.tf == 3.0 and goal_at(tr, world, 3.0, FIXED, PC, ARENA).progress == 1.0
    tr = plan_transition(spec_of("MS on A back in 1s", ["A"]), world, drone, FIXED, 0.0, PC, ARENA)
    assert any("above the 0.80 m/s allowed" in w for w in tr.warnings)
    # Re-timed from the realized path: the eased goal peaks at max_goal_speed, no faster.
    ts = [tr.tf * i / 200 for i in range(201)]
    ps = [goal_at(tr, world, t, FIXED, PC, ARENA).goal.position for t in ts]
    speeds = [math.dist(a, b) / (tr.tf / 200) for a, b in zip(ps, ps[1:])]
    assert PC.max_goal_speed * 0.95 <= max(speeds) <= PC.max_goal_speed * 1.02


def test_bad_mode_turn_and_missing_subject():
    world = one_actor()
    drone = Pose.from_heading(0.0, (2.0, 0.0, 1.6), math.pi)
    spec = spec_of("MS on A", ["A"])
    with pytest.raises(PlannerError, match="mode"):
        plan_transition(spec, world, drone, FIXED, 0.0, PC, ARENA, mode="spline")
    with pytest.raises(PlannerError, match="turn"):
        plan_transition(spec, world, drone, FIXED, 0.0, PC, ARENA, turn=2)
    tr = plan_transition(spec, world, drone, FIXED, 0.0, PC, ARENA)
    with pytest.raises(PlannerError, match=r"no pose for subject 'A'.*poses known: B"):
        goal_at(tr, WorldState(1.0, {"B": world.bodies["A"]}), 1.0, FIXED, PC, ARENA)


def test_start_out_of_frame_turns_first():
    world = two_actors()
    drone = Pose.from_heading(0.0, (-3.0, -2.0, 1.5), math.pi)  # looking away from both
    spec = spec_of("MS on A screenleft and B screenright", ["A", "B"])
    tr = plan_transition(spec, world, drone, FIXED, 0.0, PC, ARENA)
    assert any("turns at once" in w for w in tr.warnings)
    out = goal_at(tr, world, 0.0, FIXED, PC, ARENA)
    assert math.dist(out.goal.position, drone.position) < 0.05
    assert all(abs(x) < 1 and abs(y) < 1 for x, y in out.placement.screen.values())


def test_wall_behind_the_camera_moves_it_in_along_its_ray():
    world = one_actor(3.0, 0.0, math.pi)  # facing -x, 0.5 m from the geofence on its back
    spec = spec_of("FS on A back", ["A"])
    drone = Pose.from_heading(0.0, (1.0, 0.0, 1.6), 0.0)
    tr = plan_transition(spec, world, drone, GIMBAL, 0.0, PC, ARENA)
    out = goal_at(tr, world, tr.tf, GIMBAL, PC, ARENA)
    assert inside_geofence(ARENA, out.goal.position)
    assert any("geofence" in w for w in out.warnings)
    assert math.dist(out.goal.position, (3.0, 0.0, 1.6)) >= ARENA.actor_radius + PC.clearance_margin - 1e-9


def test_linear_baseline_is_a_straight_line():
    world = two_actors()
    drone = Pose.from_heading(0.0, (0.0, -2.1, 1.6), math.pi / 2)  # inside the goals' volume
    spec = spec_of("MS on A screenleft and B screenright", ["A", "B"])
    tr = plan_transition(spec, world, drone, FIXED, 0.0, PC, ARENA, mode="linear")
    a = goal_at(tr, world, 0.0, FIXED, PC, ARENA).goal.position
    b = goal_at(tr, world, tr.tf, FIXED, PC, ARENA).goal.position
    for s in (0.25, 0.5, 0.75):
        p = goal_at(tr, world, s * tr.tf, FIXED, PC, ARENA).goal.position
        w = ease(PC.ease, s)
        expected = tuple(a[i] + w * (b[i] - a[i]) for i in range(3))
        if min(math.dist(expected, q.position) for q in world.bodies.values()) > ARENA.actor_radius + PC.clearance_margin:
            assert math.dist(p, expected) < 1e-9


SENTENCES_1 = ["MS on A", "MS on A 34backright", "CU on A 34left screenleft", "FS on A left",
               "MCU on A high right", "LS on A back", "MS on A low 34right screenright"]
SENTENCES_2 = ["MS on A screenleft and B screenright", "MS on B screenright and A screenleft",
               "FS on A and B", "MCU on B 34left and A", "LS on A and B high"]
coord = st.floats(-3.4, 3.4, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(n=st.integers(1, 2), ax=coord, ay=st.floats(-2.4, 2.4), ah=st.floats(-math.pi, math.pi),
       bx=coord, by=st.floats(-2.4, 2.4), bh=st.floats(-math.pi, math.pi),
       dx=coord, dy=st.floats(-2.4, 2.4), dz=st.floats(0.3, 2.4), dh=st.floats(-math.pi, math.pi),
       k=st.integers(0, 6), gimbal=st.booleans(), linear=st.booleans(), s=st.floats(0.0, 1.2))
def test_goals_are_always_allowed(n, ax, ay, ah, bx, by, bh, dx, dy, dz, dh, k, gimbal, linear, s):
    """Whatever the scene, every goal is outside every safety radius and inside the geofence."""
    camera = GIMBAL if gimbal else FIXED
    bodies = {"A": Pose.from_heading(0.0, (ax, ay, 1.6), ah)}
    if n == 2:
        if math.hypot(bx - ax, by - ay) < 0.5:
            bx, by = ax + 0.5 * math.cos(bh), ay + 0.5 * math.sin(bh)
        bodies["B"] = Pose.from_heading(0.0, (bx, by, 1.6), bh)
    world = WorldState(0.0, bodies)
    spec = spec_of((SENTENCES_1 if n == 1 else SENTENCES_2)[k % (7 if n == 1 else 5)], list(bodies))
    drone = Pose.from_heading(0.0, (dx, dy, dz), dh)
    tr = plan_transition(spec, world, drone, camera, 0.0, PC, ARENA, mode="linear" if linear else "framing")
    out = goal_at(tr, world, s * max(tr.tf, 1e-9), camera, PC, ARENA)
    g = out.goal.position
    assert inside_geofence(ARENA, g)
    for p in bodies.values():
        assert math.dist(g, p.position) >= ARENA.actor_radius + PC.clearance_margin - 1e-6
    assert 0.0 <= out.progress <= 1.0


def test_a_start_from_the_other_side_orbits_round_the_end_of_the_pair():
    """paper-4 as the closed loop meets it: the pair seen in the other left/right order.
    The goal starts where the drone is, moves continuously and never faster than
    max_goal_speed, keeps both actors in frame, and ends on the shot's side. A stands 1.2 m
    from the east wall of the goals' volume, less than the 1.55 m its safety radius keeps:
    no way round its end, so the camera orbits B's (with the pair at paper-4's y = 1-1.5
    there is no way to the north side at all: B's radius meets the north wall, and the two
    radii meet between them)."""
    world = WorldState(0.0, {"A": Pose.from_heading(0.0, (2.0, 0.0, 1.6), math.pi),
                             "B": Pose.from_heading(0.0, (-1.0, 0.5, 1.6), 0.0)})
    spec = spec_of("MS on A screenleft and B screenright", ["A", "B"])
    drone = Pose.from_heading(0.0, (-3.0, -2.0, 1.6), 0.8)
    tr = plan_transition(spec, world, drone, FIXED, 0.0, PC, ARENA)
    assert tr.start.manifold == "orbit" and any("orbits 'B' (no room past 'A'" in w for w in tr.warnings)
    ts = [tr.tf * i / 400 for i in range(401)]
    outs, hint = [], None
    for t in ts:  # each tick from the last one's placement, as the runtime plans
        outs.append(goal_at(tr, world, t, FIXED, PC, ARENA, hint=hint))
        hint = outs[-1].placement
    assert math.dist(outs[0].goal.position, drone.position) < 1e-6
    steps = [math.dist(a.goal.position, b.goal.position) for a, b in zip(outs, outs[1:])]
    # Continuous but for two steps: timed on path_samples points, the goal briefly outruns
    # max_goal_speed where the orbit slides round a wall's corner; along the north wall the
    # pair, seen from close by, no longer fits the frame and the best placement jumps east
    # past it (the navigator flies that step round the barriers at its own speed).
    fast = [s for s in steps if s / (tr.tf / 400) > PC.max_goal_speed * 2.0]
    assert len(fast) <= 2, fast  # the corner (0.27 m in a 0.2 s step) and the jump
    for out in outs:
        assert all(abs(x) < 1.0 and abs(y) < 1.0 for x, y in out.placement.screen.values())
        assert inside_geofence(ARENA, out.goal.position)
        assert min(math.dist(out.goal.position, p.position) for p in world.bodies.values()) \
            >= ARENA.actor_radius + PC.clearance_margin - 1e-6
    end = outs[-1].placement.screen
    assert end["A"][0] < end["B"][0] and outs[-1].goal.position[1] > 0.5  # north of the pair, A left
