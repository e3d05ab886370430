"""Scripted actors: paths, speeds, pauses, headings, determinism, the paper's scenarios."""

import math

import pytest

from groundstation.fakes.actors import ActorScript, actor_pose, load_scenario, load_scenarios, scenarios_from_raw
from groundstation.config import ConfigError


def _speed(script, t, dt=1e-3):
    a, b = actor_pose(script, t).position, actor_pose(script, t + dt).position
    return math.hypot(b[0] - a[0], b[1] - a[1]) / dt


def test_straight_walk_speed_end_and_eye_height():
    s = ActorScript("A", ((0.0, 0.0), (3.0, 4.0)), speed=1.0)
    assert actor_pose(s, 0.0).position == (0.0, 0.0, 1.6)
    assert actor_pose(s, 2.5).position == pytest.approx((1.5, 2.0, 1.6))
    assert _speed(s, 1.0) == pytest.approx(1.0)
    assert actor_pose(s, 5.0).position == pytest.approx((3.0, 4.0, 1.6))
    assert actor_pose(s, 50.0).position == pytest.approx((3.0, 4.0, 1.6)) and _speed(s, 50.0) == 0.0
    assert actor_pose(s, 1.0).heading == pytest.approx(math.atan2(4, 3))
    assert actor_pose(ActorScript("B", ((0.0, 0.0),), eye_height=1.7), 3.0).position[2] == 1.7


def test_pause_holds_position():
    s = ActorScript("A", ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0)), speed=0.5, pauses=(0.0, 2.0, 0.0))
    for t in (2.0, 2.5, 3.9):
        assert actor_pose(s, t).position[:2] == pytest.approx((1.0, 0.0))
    assert actor_pose(s, 5.0).position[:2] == pytest.approx((1.0, 0.5))


def test_heading_turns_smoothly_at_the_turn_rate():
    rate = math.radians(90)
    s = ActorScript("A", ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0)), speed=1.0, turn_rate=rate)
    assert actor_pose(s, 0.5).heading == pytest.approx(0.0)
    assert actor_pose(s, 1.5).heading == pytest.approx(0.5 * rate)  # half a second into the turn
    assert actor_pose(s, 1.999).heading == pytest.approx(math.pi / 2, abs=1e-2)
    hs = [actor_pose(s, 1.0 + k * 0.01).heading for k in range(120)]
    assert max(abs(b - a) for a, b in zip(hs, hs[1:])) <= rate * 0.01 + 1e-9


def test_fixed_heading_and_final_heading():
    s = ActorScript("A", ((0.0, 0.0), (1.0, 0.0)), heading=math.radians(90), final_heading=math.pi)
    assert actor_pose(s, 0.5).heading == pytest.approx(math.radians(90))
    assert abs(actor_pose(s, 10.0).heading) == pytest.approx(math.pi)


def test_determinism():
    sc = load_scenario("paper-2")
    a = [actor_pose(sc.actors["A"], k * 0.37) for k in range(200)]
    b = [actor_pose(load_scenario("paper-2").actors["A"], k * 0.37) for k in range(200)]
    assert a == b


def test_paper_1_and_3_static():
    a = load_scenario("paper-1").actors["A"]
    p = actor_pose(a, 7.0)
    assert p.position == (0.0, 0.0, 1.6) and p.heading == pytest.approx(0.0)
    sc = load_scenario("paper-3")
    assert actor_pose(sc.actors["A"], 3.0).position[:2] == (-1.0, 0.0)
    assert actor_pose(sc.actors["B"], 3.0).position[:2] == (1.0, 0.0)
    assert abs(actor_pose(sc.actors["B"], 3.0).heading) == pytest.approx(math.pi)


def test_paper_2_rounded_rectangle_speed_pauses_and_loop():
    a = load_scenario("paper-2").actors["A"]
    period = a._plan.period
    # perimeter of a 4 x 2 rectangle with 0.5 m arcs (polyline, slightly shorter), plus 2 x 2 s pauses
    perimeter = 2 * (3.0 + 1.0) + 2 * math.pi * 0.5
    assert period == pytest.approx(perimeter / 0.8 + 4.0, rel=0.01)
    ts = [k * 0.05 for k in range(int(period / 0.05))]
    speeds = [_speed(a, t) for t in ts]
    paused = sum(1 for v in speeds if v < 1e-9) * 0.05
    assert paused == pytest.approx(4.0, abs=0.15)
    assert max(speeds) == pytest.approx(0.8, rel=1e-6)
    for t in ts:
        x, y, _ = actor_pose(a, t).position
        assert abs(x) <= 2.0 + 1e-9 and abs(y) <= 1.0 + 1e-9
    assert actor_pose(a, 1.3).position == pytest.approx(actor_pose(a, 1.3 + 3 * period).position)
    # faces where it walks on a straight side (away from the corners)
    t_side = next(t for t in ts if abs(actor_pose(a, t).position[1] - 1.0) < 1e-9 and abs(actor_pose(a, t).position[0]) < 0.5)
    assert abs(actor_pose(a, t_side).heading) == pytest.approx(math.pi, abs=1e-6)


def test_paper_4_crossing_then_facing_each_other():
    sc = load_scenario("paper-4")
    a, b = sc.actors["A"], sc.actors["B"]
    assert _speed(a, 1.0) == pytest.approx(0.6) and _speed(b, 1.0) == pytest.approx(1.0)
    end = 30.0
    pa, pb = actor_pose(a, end), actor_pose(b, end)
    assert pa.position[:2] == pytest.approx((2.0, 1.0)) and pb.position[:2] == pytest.approx((-1.0, 1.5))
    assert pa.heading == pytest.approx(math.atan2(0.5, -3.0))
    assert pb.heading == pytest.approx(math.atan2(-0.5, 3.0))


def test_all_four_scenarios_ship():
    assert {"paper-1", "paper-2", "paper-3", "paper-4", "walk-circle"} <= set(load_scenarios())


def test_circle_after_waypoints_walks_the_line_then_a_whole_lap():
    raw = {"s": {"actors": {"A": {"waypoints": [[3.0, 1.5], [-1.0, 1.5]], "speed": 1.5,
                                  "circle": {"center": [-1.0, 0.0], "radius": 1.5, "start_deg": 90.0,
                                             "laps": 1, "per_deg": 5.0}}}}}
    a = scenarios_from_raw(raw)["s"].actors["A"]
    assert len(a.waypoints) == 2 + 72  # the circle's first point is the line's end: not repeated
    lap = 72 * 2 * 1.5 * math.sin(math.radians(2.5))  # the polygon's perimeter
    assert a._plan.segs[-1].t1 == pytest.approx(4.0 / 1.5 + lap / 1.5)
    t_line = 4.0 / 1.5
    assert actor_pose(a, 1.0).position[:2] == pytest.approx((1.5, 1.5))
    assert abs(actor_pose(a, 1.0).heading) == pytest.approx(math.pi)  # faces where they walk: west
    ts = [t_line + 0.05 * k for k in range(1, int(lap / 1.5 / 0.05))]
    for t in ts:
        x, y, _ = actor_pose(a, t).position
        assert math.hypot(x + 1.0, y) == pytest.approx(1.5, abs=0.01)  # on the circle
        assert _speed(a, t) == pytest.approx(1.5, rel=0.01)  # (a vertex inside dt cuts the corner)
    # counter-clockwise: a quarter lap in, at the circle's west point, walking south
    q = t_line + lap / 4 / 1.5
    assert actor_pose(a, q).position[:2] == pytest.approx((-2.5, 0.0), abs=0.01)
    assert actor_pose(a, q + 0.1).heading == pytest.approx(-math.pi / 2, abs=math.radians(6))
    assert actor_pose(a, 100.0).position[:2] == pytest.approx((-1.0, 1.5))  # one lap: back at the start
    cw = scenarios_from_raw({"s": {"actors": {"A": {"circle": {"radius": 1.0, "clockwise": True, "laps": 0.25,
                                                                "per_deg": 30}}}}})["s"].actors["A"]
    assert [tuple(round(v, 9) + 0.0 for v in p) for p in cw.waypoints] == [(1.0, 0.0), (0.866025404, -0.5),
                                                                         (0.5, -0.866025404), (0.0, -1.0)]
    with pytest.raises(ConfigError, match=r"A.circle.radius: must be positive"):
        scenarios_from_raw({"s": {"actors": {"A": {"circle": {"radius": 0}}}}})
    with pytest.raises(ConfigError, match=r"A.circle: unknown key 'centre'"):
        scenarios_from_raw({"s": {"actors": {"A": {"circle": {"radius": 1, "centre": [0, 0]}}}}})


def test_walk_circle_stays_inside_the_arena_with_margin():
    a = load_scenario("walk-circle").actors["A"]
    end = a._plan.segs[-1].t1
    assert 8.0 < end - a.start_delay < 10.0  # 4 m + a 1.5 m circle at 1.5 m/s
    for k in range(int(end / 0.1) + 1):
        x, y, _ = actor_pose(a, k * 0.1).position
        assert abs(x) <= 3.0 + 1e-9 and abs(y) <= 1.5 + 1e-9  # the arena is 8 m x 6 m


def test_bad_scenario_config_names_the_key():
    with pytest.raises(ConfigError, match=r"s1.actors.A.speed: must be positive, got -1"):
        scenarios_from_raw({"s1": {"actors": {"A": {"waypoints": [[0, 0], [1, 0]], "speed": -1}}}})
    with pytest.raises(ConfigError, match="unknown key 'sped'"):
        scenarios_from_raw({"s1": {"actors": {"A": {"waypoints": [[0, 0]], "sped": 1}}}})
    with pytest.raises(ConfigError, match="no actor 'C'"):
        scenarios_from_raw({"s1": {"actors": {"A": {"waypoints": [[0, 0]], "face": "C"}}}})
    with pytest.raises(ConfigError, match="no scenario 'paper-9'"):
        load_scenario("paper-9")


def test_an_actor_with_an_acceleration_starts_and_stops_as_a_person_does():
    """accel: each walk between stops ramps 0 -> speed -> 0 at accel, later by speed/accel;
    the path is the same, the pauses keep their length; None keeps the instant steps."""
    import math
    from groundstation.fakes.actors import ActorScript, actor_pose
    walk = ((0.0, 0.0), (4.0, 0.0), (4.0, 2.0))
    ramped = ActorScript("A", walk, speed=1.5, pauses=(1.0, 0.0, 0.0), accel=1.0)
    instant = ActorScript("A", walk, speed=1.5, pauses=(1.0, 0.0, 0.0))
    dt = 0.01
    speeds = []
    for i in range(1, 900):
        a, b = actor_pose(ramped, (i - 1) * dt).position, actor_pose(ramped, i * dt).position
        speeds.append(math.dist(a, b) / dt)
    accels = [abs(v1 - v0) / dt for v0, v1 in zip(speeds, speeds[1:])]
    assert max(speeds) <= 1.5 + 1e-6 and max(speeds) > 1.49
    # away from the corner (a direction change, not a speed change: 1 s standing, 1.5 s of
    # ramp over 1.125 m, 2.875 m at 1.5 m/s) the speed ramps
    corner = 1.0 + 1.5 + 2.875 / 1.5
    assert max(a for i, a in enumerate(accels) if abs(i * dt - corner) > 0.1) <= 1.0 + 0.05
    end_r = actor_pose(ramped, 20.0).position
    assert end_r == actor_pose(instant, 20.0).position == (4.0, 2.0, 1.6)
    # 6 m at 1.5 m/s after 1 s standing: instant at 5.0 s, ramped 1.5 s later
    assert actor_pose(instant, 5.0).position == (4.0, 2.0, 1.6)
    assert actor_pose(ramped, 6.4).position != (4.0, 2.0, 1.6)
    assert actor_pose(ramped, 6.55).position == pytest.approx((4.0, 2.0, 1.6), abs=1e-9)
    with pytest.raises(ValueError, match="accel must be positive"):
        ActorScript("A", walk, accel=0.0)


def test_a_chaser_turns_on_its_target_walks_at_it_and_stands_after_its_time():
    from groundstation.fakes.actors import Chase, Chaser
    s = ActorScript("A", ((0.0, 0.0),), heading=math.pi, chase=Chase("drone1", after=1.0, duration=3.0, speed=1.0,
                                                                       stop_at=0.5))
    target = (2.0, 0.0, 1.5)
    c = Chaser(s, lambda: target)
    poses = [c(0.02 * k) for k in range(300)]
    assert poses[40].position[:2] == (0.0, 0.0)  # before the chase: the script
    # turns round (180 deg/s: 1 s) and walks: at most 1 m/s, never nearer than stop_at
    xs = [p.position[0] for p in poses]
    assert all(b - a <= 0.02 * 1.0 + 1e-9 for a, b in zip(xs, xs[1:]))
    end = poses[-1].position
    assert math.dist(end[:2], target[:2]) == pytest.approx(0.5, abs=0.02)
    assert poses[-1].heading == pytest.approx(math.atan2(target[1] - end[1], target[0] - end[0]), abs=1e-6)
    assert poses[-1].position == poses[250].position  # its time over: it stands


def test_a_chase_of_the_scenarios_file_is_checked(tmp_path):
    from groundstation.config import ConfigError
    raw = {"s": {"actors": {"A": {"waypoints": [[0.0, 0.0]], "chase": {"body": "drone1", "after": 2.0}}}}}
    with pytest.raises(ConfigError, match=r"s.actors.A.chase: missing key 'duration'"):
        scenarios_from_raw(raw)
    raw["s"]["actors"]["A"]["chase"] = {"body": "drone1", "after": 2.0, "duration": 3.0, "speed": 1.0, "run": 1}
    with pytest.raises(ConfigError, match="unknown key 'run'"):
        scenarios_from_raw(raw)


def test_chase_scenes_are_random_scenes_with_a_subject_turning_on_the_drone():
    from groundstation.config import load_config
    from groundstation.fakes.scenes import chase_scene, random_scene
    arena = load_config().arena
    for seed in range(6):
        base, chase = random_scene(seed, arena), chase_scene(seed, arena)
        chasers = [n for n, s in chase.actors.items() if s.chase is not None]
        assert len(chasers) == 1 and chase.script == base.script
        c = chase.actors[chasers[0]].chase
        assert 0.3 <= c.speed <= 2.0 and 2.0 <= c.duration <= 8.0 and "turns on the drone" in chase.description
        if len(base.actors[chasers[0]].waypoints) == 1:
            assert c.speed <= 0.8  # a standing actor sets off at most at the navigator's actor_speed
