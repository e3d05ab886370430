"""Issue 14's pure pieces: the followed heading, the planned (predicted) world, the
aim error, and the pan-in of subjects outside the frame at a shot's start."""

from __future__ import annotations

import math
from dataclasses import replace

from hypothesis import given, strategies as st

from groundstation.config import load_config
from groundstation.framing.camera import Orientation
from groundstation.planner import (PlannerConfig, as_planned, follow_heading, goal_at, load_planner_config,
                                   plan_transition)
from groundstation.director import direct
from groundstation.psl import parse
from groundstation.runtime import aim_error, framing_of
from groundstation.types import Pose, WorldState

CFG = load_config()
CAM = CFG.camera("fixed")


def test_the_followed_heading_turns_at_most_the_configured_rate():
    cfg = PlannerConfig(profile_rate_deg=30.0, profile_tau=0.5)
    h = follow_heading(None, 0.0, 0.0, cfg)
    assert h.heading == 0.0
    for i in range(1, 11):  # a 90 deg corner, 50 Hz
        prev = h.heading
        h = follow_heading(h, i * 0.02, math.radians(90.0), cfg)
        assert 0.0 < h.heading - prev <= math.radians(30.0) * 0.02 + 1e-12
    for i in range(11, 1000):
        h = follow_heading(h, i * 0.02, math.radians(90.0), cfg)
    assert math.isclose(h.heading, math.radians(90.0), abs_tol=1e-6)


@given(st.floats(-3.1, 3.1), st.floats(-3.1, 3.1))
def test_the_followed_heading_goes_the_short_way_round(start, target):
    cfg = PlannerConfig(profile_rate_deg=1000.0, profile_tau=0.1)
    h = follow_heading(None, 0.0, start, cfg)
    nxt = follow_heading(h, 0.01, target, cfg)
    err0 = math.remainder(target - start, math.tau)
    err1 = math.remainder(target - nxt.heading, math.tau)
    assert abs(err1) <= abs(err0) + 1e-9


def test_the_planned_world_predicts_over_the_mocap_age_and_faces_the_followed_heading():
    pose = Pose(9.9, (1.0, 2.0, 1.6), (1.0, 0.0, 0.0, 0.0))
    world = WorldState(10.0, {"A": pose}, {"A": (1.0, -0.5, 0.0)})
    out = as_planned(world, {"A": math.radians(45.0)}, lead=0.02)
    p = out.bodies["A"].position
    assert math.isclose(p[0], 1.0 + 0.12) and math.isclose(p[1], 2.0 - 0.06) and p[2] == 1.6
    assert math.isclose(out.bodies["A"].heading, math.radians(45.0))
    assert world.bodies["A"] is pose  # the tracker's world is not touched
    stale = replace(world, stale=frozenset({"A"}))
    assert as_planned(stale, {}, lead=0.02).bodies["A"].position == pose.position


def test_the_aim_error_is_the_angle_to_the_look_at():
    actor = Pose(0.0, (3.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0))
    position = (0.0, 0.0, 1.0)
    targets = {"A": (0.0, 0.0)}
    assert aim_error(CAM, position, Orientation(0.0, 0.0), {"A": actor}, targets) < 1e-6
    off = aim_error(CAM, position, Orientation(math.radians(5.0), 0.0), {"A": actor}, targets)
    assert math.isclose(off, 5.0, abs_tol=1e-6)
    two = {"A": actor, "B": Pose(0.0, (3.0, -1.0, 1.0))}
    err, _, _ = framing_of(CAM, position, Orientation(0.0, 0.0), two, {"A": (-0.3, 0.0), "B": (0.3, 0.0)})
    assert err is not None and aim_error(CAM, position, Orientation(0.0, 0.0), two,
                                         {"A": (-0.3, 0.0), "B": (0.3, 0.0)}) >= 0.0
    assert aim_error(CAM, position, Orientation(0.0, 0.0), {}, targets) is None


def test_subjects_outside_the_frame_are_panned_in_not_stepped():
    """A camera looking 60 deg away from its subject: the goal's yaw at the start is the
    camera's own (the subject where it is seen), and it turns to frame the subject within
    pan_in_s, smoothly (no step bigger than a flyable yaw rate)."""
    cfg = load_planner_config()
    actor = Pose.from_heading(0.0, (0.0, 0.0, 0.0), math.pi)
    world = WorldState(0.0, {"A": actor})
    drone = Pose.from_heading(0.0, (-3.0, 0.0, 1.6), math.radians(-60.0))
    spec = direct(parse("MS on A"), CFG.framing, ["A"])
    tr = plan_transition(spec, world, drone, CAM, 0.0, cfg, CFG.arena, actors=("A",))
    assert tr.pan_from is not None
    yaws = [goal_at(tr, world, i * 0.02, CAM, cfg, CFG.arena).goal.yaw for i in range(int(cfg.pan_in_s / 0.02) + 1)]
    assert abs(math.remainder(yaws[0] - drone.heading, math.tau)) < math.radians(3.0)
    steps = [abs(math.remainder(b - a, math.tau)) / 0.02 for a, b in zip(yaws, yaws[1:])]
    assert max(steps) < math.radians(150.0)  # deg/s: an autopilot flies this, not a 60 deg step
    no_pan = plan_transition(spec, world, drone, CAM, 0.0, replace(cfg, pan_in_s=0.0), CFG.arena, actors=("A",))
    assert no_pan.pan_from is None


def test_a_walking_actor_is_framed_from_where_the_navigator_lets_the_drone_be():
    """The navigator keeps a walker's braking distance on top of the clearance (it may turn
    towards the drone); the planner keeps its goals out by as much, so the two never fight
    (walk-circle's 1.5 m/s walker: the goal at 1.55 m, the barrier at 2.8 m)."""
    from groundstation.navigator import actor_reserve, load_navigator_config, walking_reserve
    nav = load_navigator_config()
    cfg = load_planner_config()
    actor = Pose.from_heading(0.0, (0.0, 0.0, 0.0), 0.0)
    still = WorldState(0.0, {"A": actor}, {"A": (0.0, 0.0, 0.0)})
    walking = WorldState(0.0, {"A": actor}, {"A": (1.5, 0.0, 0.0)})
    assert walking_reserve(still, ["A"], nav) == {}
    extra = walking_reserve(walking, ["A"], nav)
    assert math.isclose(extra["A"], actor_reserve(1.5, nav) - actor_reserve(0.0, nav))
    spec = direct(parse("MS on A 34left"), CFG.framing, ["A"])
    drone = Pose.from_heading(0.0, (-3.0, -2.0, 1.6), 0.0)
    tr = plan_transition(spec, still, drone, CAM, 0.0, cfg, CFG.arena, actors=("A",))
    near = goal_at(tr, still, 100.0, CAM, cfg, CFG.arena).goal.position
    far = goal_at(tr, walking, 100.0, CAM, cfg, CFG.arena, walking=extra)
    assert math.dist(far.goal.position, actor.position) >= CFG.arena.actor_radius + cfg.clearance_margin + extra["A"] - 1e-6
    assert math.dist(far.goal.position, actor.position) > math.dist(near, actor.position) + 0.5
    assert any("walker" in w for w in far.warnings), far.warnings
