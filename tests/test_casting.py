"""Several drones on one set (groundstation/casting.py, issue 16): the geometry of a drone
in another's image or line of sight, the family of a shot, the crew planner, assignment,
the config, and the operator's ``any:`` / ``cast:`` lines."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from groundstation.casting import (Candidate, CastingError, CrewMember, Request, assign, choose_placement, conflicts,
                                   crew_config_from_table, crossing_cost, family, load_crew_config, plan_crew,
                                   subject_points)
from groundstation.config import ConfigError, load_config
from groundstation.director import direct
from groundstation.framing import vec
from groundstation.framing.camera import Orientation, blocks_sight, in_frame, project, sphere_in_image
from groundstation.framing.placement import place
from groundstation.operator import Cast, OperatorError, ScriptError, format_command, parse_line, parse_script
from groundstation.planner import final_placement, load_planner_config
from groundstation.psl import parse
from groundstation.types import Pose

CONFIG = load_config()
FIXED = CONFIG.camera("fixed")
GIMBAL = CONFIG.camera("gimbal")
PLANNER = load_planner_config()
CREW = load_crew_config()
ARENA = CONFIG.arena
SEPARATION = 1.5


def pose(x: float, y: float, heading: float, z: float = 1.6) -> Pose:
    return Pose(0.0, (x, y, z), (math.cos(heading / 2), 0.0, 0.0, math.sin(heading / 2)))


def spec(text: str, actors=("A", "B")):
    return direct(parse(text), CONFIG.framing, list(actors))


# --------------------------------------------------------------------------- geometry


def _ball_seen(camera, eye, o, centre, radius) -> bool:
    """Independent of sphere_in_image: project points of the ball and look for one inside."""
    pts = [centre]
    n = 96
    golden = math.pi * (3.0 - math.sqrt(5.0))
    for i in range(n):
        z = 1.0 - 2.0 * (i + 0.5) / n
        r = math.sqrt(1.0 - z * z)
        pts.append(vec.add(centre, vec.scale((r * math.cos(golden * i), r * math.sin(golden * i), z), radius)))
    for p in pts:
        x, y, depth = project(camera, eye, o, p)
        if depth > 0 and in_frame((x, y), depth):
            return True
    return False


def test_a_ball_ahead_is_in_the_image_one_beside_or_behind_is_not():
    o = Orientation(0.0, 0.0, 0.0)  # looking along +x
    eye = (0.0, 0.0, 1.5)
    assert sphere_in_image(FIXED, eye, o, (3.0, 0.0, 1.5), 0.3)
    assert not sphere_in_image(FIXED, eye, o, (-3.0, 0.0, 1.5), 0.3)
    half = FIXED.hfov / 2
    # just outside the left edge: its centre is, its ball is not
    edge = (3.0, 3.0 * math.tan(half) + 0.2, 1.5)
    assert sphere_in_image(FIXED, eye, o, edge, 0.3)
    far = (3.0, 3.0 * math.tan(half) + 0.6, 1.5)
    assert not sphere_in_image(FIXED, eye, o, far, 0.3)


@settings(max_examples=300, deadline=None)
@given(st.floats(-5, 5), st.floats(-5, 5), st.floats(-2, 2), st.floats(-math.pi, math.pi), st.floats(-0.6, 0.6),
       st.floats(0.05, 0.6))
def test_sphere_in_image_never_misses_a_ball_the_camera_sees(x, y, z, yaw, pitch, radius):
    eye = (0.0, 0.0, 1.5)
    centre = (x, y, 1.5 + z)
    if math.dist(eye, centre) <= radius:
        return
    o = Orientation(yaw, pitch, 0.0)
    if _ball_seen(FIXED, eye, o, centre, radius):
        assert sphere_in_image(FIXED, eye, o, centre, radius)


def test_blocks_sight_is_the_segment_not_the_line():
    assert blocks_sight((0, 0, 1.5), (4, 0, 1.5), (2, 0.2, 1.5), 0.3)
    assert not blocks_sight((0, 0, 1.5), (4, 0, 1.5), (2, 0.5, 1.5), 0.3)
    assert not blocks_sight((0, 0, 1.5), (4, 0, 1.5), (5, 0.0, 1.5), 0.3)  # beyond the subject
    assert not blocks_sight((0, 0, 1.5), (4, 0, 1.5), (-1, 0.0, 1.5), 0.3)  # behind the camera


def test_conflicts_name_every_way_two_drones_meet():
    o = Orientation(0.0, 0.0, 0.0)
    other = CrewMember("D2", (2.0, 0.0, 1.5), (2.0, 0.0, 1.5), Orientation(math.pi, 0.0, 0.0), FIXED,
                       ((-1.0, 0.0, 1.5),))
    c = conflicts((0.0, 0.0, 1.5), o, FIXED, [(4.0, 0.0, 1.5)], [other], 0.3, SEPARATION)
    assert c.in_image == ("D2",) and c.occluding == ("D2",) and c.seen_by == ("D2",) and c.blocking == ("D2",)
    assert not c.too_close and not c.free
    assert "D2 in the image" in c.describe() and "D2 sees this drone" in c.describe()
    near = conflicts((0.0, 0.0, 1.5), o, FIXED, [], [CrewMember("D3", (0.0, -1.0, 1.5))], 0.3, SEPARATION)
    assert near.too_close == ("D3",) and "D3 too close" in near.describe()


# --------------------------------------------------------------------------- the family


POSES = {"A": pose(-1.0, 0.0, 0.0), "B": pose(1.0, 0.0, math.pi)}


def test_the_family_starts_with_the_sentence_and_keeps_what_it_gave():
    s = spec("MS on A 34left")
    members = list(family(s, POSES, GIMBAL, CREW))
    assert members[0].spec is s and members[0].cost == 0.0
    costs = [m.cost for m in members]
    assert costs == sorted(costs)
    tol = math.radians(CREW.profile_tolerance_deg) + 1e-9
    for m in members:
        assert abs(vec.wrap(m.spec.main.profile - s.main.profile)) <= tol
        assert abs(m.spec.framed_height / s.framed_height - 1.0) <= CREW.size_tolerance + 1e-9
    # a profile the sentence did not give turns further; a fixed camera has no vertical freedom
    free = list(family(spec("MS on A"), POSES, FIXED, CREW))
    spread = max(abs(vec.wrap(m.spec.main.profile)) for m in free)
    assert spread == pytest.approx(math.radians(CREW.profile_span_deg), abs=math.radians(CREW.step_deg))
    assert {m.spec.elevation for m in free} == {0.0}


def test_alone_the_sentence_is_flown_unchanged():
    s = spec("MS on A screenleft and B screenright")
    c = choose_placement(s, POSES, FIXED, [], CREW, ARENA, PLANNER, separation=SEPARATION, actors=["A", "B"])
    assert c.spec is s and c.free and c.message == ""
    assert c.placement.position == final_placement(s, POSES, FIXED, PLANNER, ARENA, ["A", "B"]).position


def test_a_drone_in_the_way_moves_the_camera_within_the_family_and_the_reply_says_so():
    s = spec("MS on A")  # no profile given: the camera may turn round A
    # A alone (with B 2 m in front of A, the MS's placement is where both actors' radii
    # meet: every member of the family near it is moved onto that one point)
    poses = {"A": POSES["A"]}
    nominal = final_placement(s, poses, FIXED, PLANNER, ARENA, ["A"])
    # another drone hovering on the camera's line to A, 1.6 m past it
    ahead = vec.add(nominal.position, vec.scale(vec.unit(vec.sub(poses["A"].position, nominal.position)), -1.6))
    blocker = CrewMember("D9", ahead)
    # (behind the camera: not in its image) -> stays
    c = choose_placement(s, poses, FIXED, [blocker], CREW, ARENA, PLANNER, separation=SEPARATION,
                         actors=["A"])
    assert c.free and c.spec is s
    # beyond A, in the image 30 deg right of A (the lens' half-angle is 42 deg)
    look = vec.sub(poses["A"].position, nominal.position)
    bearing = math.atan2(look[1], look[0]) - math.radians(30.0)
    beyond = vec.add(nominal.position, (3.2 * math.cos(bearing), 3.2 * math.sin(bearing), 0.0))
    assert sphere_in_image(FIXED, nominal.position, nominal.orientation, beyond, CREW.drone_radius)
    c = choose_placement(s, poses, FIXED, [CrewMember("D9", beyond)], CREW, ARENA, PLANNER,
                         separation=SEPARATION, actors=["A"])
    assert c.free and c.spec is not s and "D9" in c.message and "family" in c.message
    assert not sphere_in_image(FIXED, c.placement.position, c.placement.orientation, beyond, CREW.drone_radius)


def test_no_free_placement_is_said_and_the_separation_kept():
    s = spec("MS on A")
    crowd = [CrewMember(f"D{i}", vec.add(POSES["A"].position, (2.6 * math.cos(a), 2.6 * math.sin(a), 0.0)))
             for i, a in enumerate([k * math.pi / 6 for k in range(12)])]
    c = choose_placement(s, POSES, FIXED, crowd, CREW, ARENA, PLANNER, separation=SEPARATION, actors=["A", "B"])
    assert not c.free and "no placement" in c.message and "in the image" in c.message
    assert all(math.dist(c.placement.position, m.position) >= SEPARATION for m in crowd) or "keeps" in c.message


def test_the_shot_and_its_reverse_at_once_leave_each_camera_clean():
    """paper-3's pair flown by two drones (dialogue-2): each sentence's own placement has
    the other drone in the image; the crew planner turns both round the pair."""
    a, b = spec("MS on B screenright and A screenleft"), spec("MS on A screenleft and B screenright")
    pa = final_placement(a, POSES, FIXED, PLANNER, ARENA, ["A", "B"])
    pb = final_placement(b, POSES, FIXED, PLANNER, ARENA, ["A", "B"])
    assert sphere_in_image(FIXED, pa.position, pa.orientation, pb.position, CREW.drone_radius)
    out = plan_crew([Request("D1", a, FIXED, POSES), Request("D2", b, FIXED, POSES)], [], CREW, ARENA, PLANNER,
                    separation=SEPARATION, actors=["A", "B"])
    p1, p2 = out["D1"].placement, out["D2"].placement
    assert out["D1"].free and out["D2"].free
    assert not _ball_seen(FIXED, p1.position, p1.orientation, p2.position, CREW.drone_radius)
    assert not _ball_seen(FIXED, p2.position, p2.orientation, p1.position, CREW.drone_radius)
    assert math.dist(p1.position, p2.position) >= SEPARATION
    # the screen composition is kept: each member frames its subjects as well as the sentence
    assert p1.residual <= max(2 * pa.residual, 0.01) and p2.residual <= max(2 * pb.residual, 0.01)
    # a drone already flying a free member keeps it
    again = plan_crew([Request("D1", a, FIXED, POSES, out["D1"].spec), Request("D2", b, FIXED, POSES, out["D2"].spec)],
                      [], CREW, ARENA, PLANNER, separation=SEPARATION, actors=["A", "B"])
    assert again["D1"].spec == out["D1"].spec and again["D2"].spec == out["D2"].spec


# --------------------------------------------------------------------------- property: random scenes

SENTENCES_1 = ["MS on {a}", "MLS on {a}", "FS on {a}", "MS on {a} 34left", "MS on {a} 34right", "MCU on {a}",
               "MS on {a} left", "high angle MS on {a}"]
SENTENCES_2 = ["MS on {a} screenleft and {b} screenright", "MLS on {a} and {b}", "FS on {a} and {b}"]


@st.composite
def scenes(draw):
    n_actors = draw(st.integers(1, 3))
    names = ["A", "B", "C"][:n_actors]
    poses = {}
    for n in names:
        for _ in range(20):
            x, y = draw(st.floats(-2.0, 2.0)), draw(st.floats(-1.3, 1.3))
            if all(math.dist((x, y), p.position[:2]) > 1.5 for p in poses.values()):
                break
        else:
            x, y = (len(poses) * 1.6 - 1.6, 0.0)
        poses[n] = pose(x, y, draw(st.floats(-math.pi, math.pi)))
    n_drones = draw(st.integers(2, 4))
    requests = []
    for i in range(n_drones):
        a = draw(st.sampled_from(names))
        if n_actors > 1 and draw(st.booleans()):
            b = draw(st.sampled_from([n for n in names if n != a]))
            text = draw(st.sampled_from(SENTENCES_2)).format(a=a, b=b)
        else:
            text = draw(st.sampled_from(SENTENCES_1)).format(a=a)
        camera = draw(st.sampled_from([FIXED, GIMBAL]))
        requests.append(Request(f"D{i + 1}", spec(text, names), camera, poses))
    return poses, requests


@settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenes())
def test_random_crews_never_too_close_and_never_seen_when_the_planner_says_free(scene):
    """>= 1000 random scenes of 2-4 drones and 1-3 actors (derandomized in CI): every pair
    of placements the planner did not report too close is at least the separation apart,
    and a drone reported free has no other drone's airframe in its image (checked by
    projecting points of the other's drone_radius ball, not with the planner's own test)."""
    poses, requests = scene
    out = plan_crew(requests, [], CREW, ARENA, PLANNER, separation=SEPARATION, actors=list(poses), limit=6)
    assert set(out) == {r.name for r in requests}
    for r in requests:
        mine = out[r.name]
        for q in requests:
            if q is r:
                continue
            theirs = out[q.name]
            gap = math.dist(mine.placement.position, theirs.placement.position)
            if q.name not in mine.conflicts.too_close:
                assert gap >= SEPARATION - 1e-9, (r.name, q.name, gap, mine.conflicts)
            if mine.free:
                p = mine.placement
                assert not _ball_seen(r.camera, p.position, p.orientation, theirs.placement.position,
                                      CREW.drone_radius), (r.name, q.name, mine.message)
        if not mine.free:
            assert mine.message.startswith("no placement"), mine.message


# --------------------------------------------------------------------------- assignment


def test_assignment_takes_the_least_total_travel():
    specs = [spec("MS on A"), spec("MS on B")]
    pa = place(specs[0], POSES, FIXED).position
    pb = place(specs[1], POSES, FIXED).position
    near_a, near_b = vec.add(pa, (0.3, 0.0, 0.0)), vec.add(pb, (0.3, 0.0, 0.0))
    drones = [Candidate("D1", near_b, FIXED), Candidate("D2", near_a, FIXED)]
    assert assign(specs, drones, POSES, [], CREW) == ["D2", "D1"]
    assert assign(specs[:1], drones, POSES, [], CREW) == ["D2"]
    with pytest.raises(CastingError, match="2 shots for 1 free drone"):
        assign(specs, drones[:1], POSES, [], CREW)


def test_assignment_avoids_crossing_another_cameras_line_of_sight():
    s = spec("MS on B")
    goal = place(s, POSES, FIXED).position
    # D1 is nearer but its straight path cuts a filming drone's line of sight to A
    d1 = vec.add(goal, (0.0, -2.0, 0.0))
    d2 = vec.add(goal, (2.3, 0.0, 0.0))
    mid = vec.scale(vec.add(d1, goal), 0.5)
    watcher = CrewMember("D3", vec.add(mid, (3.0, 0.0, 0.0)), vec.add(mid, (3.0, 0.0, 0.0)), Orientation(math.pi, 0, 0),
                         FIXED, (vec.add(mid, (-3.0, 0.0, 0.0)),))
    assert crossing_cost(d1, goal, [watcher], 0.55) == 1
    assert crossing_cost(d2, goal, [watcher], 0.55) == 0
    assert assign([s], [Candidate("D1", d1, FIXED), Candidate("D2", d2, FIXED)], POSES, [watcher], CREW) == ["D2"]


# --------------------------------------------------------------------------- config and operator lines


def test_crew_config_errors_name_the_key():
    with pytest.raises(ConfigError, match=r"crew.toml: crew: unknown key 'radius'"):
        crew_config_from_table({"radius": 1})
    with pytest.raises(ConfigError, match=r"crew.toml: crew.drone_radius: must be positive"):
        crew_config_from_table({"drone_radius": 0})
    with pytest.raises(ConfigError, match=r"crew.toml: crew.image_margin: must be a number"):
        crew_config_from_table({"image_margin": "x"})
    with pytest.raises(ConfigError, match=r"elevation_min_deg"):
        crew_config_from_table({"elevation_min_deg": 40})
    assert replace(CREW) == crew_config_from_table({})


def test_any_and_cast_lines():
    c = parse_line("any: MS on A 34left", ["D1", "D2"], "D1")
    assert c == Cast("D1", ("MS on A 34left",), "any")
    assert format_command(parse_line("cast: MS on A;  MS on B ", ["D1"], "D1")) == "cast: MS on A; MS on B"
    for bad, why in (("any:", "give a sentence"), ("any: MS on A; MS on B", "takes one sentence"),
                     ("cast: MS on A;; MS on B", "empty sentence"), ("cast: D1: MS on A", "names a drone"),
                     ("any: MS on", "sentence 1: column")):
        with pytest.raises(OperatorError, match=why):
            parse_line(bad, ["D1"], "D1")
    lines = parse_script("takeoff\ncast:\n  MS on A\n  MS on B  # the singles\nend\nwait 2s\n")
    assert [x.line for x in lines] == ["takeoff", "cast: MS on A; MS on B", "wait 2s"]
    with pytest.raises(ScriptError, match=r"FILE:2: the cast: block is not closed"):
        parse_script("takeoff\ncast:\n  MS on A\n")
    with pytest.raises(ScriptError, match=r"FILE:3: inside a cast: block only sentences"):
        parse_script("cast:\n  MS on A\n  wait 2s\nend\n")
    assert subject_points(spec("MS on A and B"), POSES) == (POSES["A"].position, POSES["B"].position)


# --------------------------------------------------------------------------- the live editor's wish


def test_a_drone_off_air_is_placed_where_a_cut_from_the_programme_may_go():
    """With D1 on air south of the line A-B, D2's single of A (no profile given: the family
    turns round A) is placed on D1's side of the line, not across it (the 180 degree rule;
    groundstation/editor.py), at EDIT_COST, more than any member's own distance."""
    from groundstation.casting import EDIT_COST
    from groundstation.editor import EditorConfig, ShotView, cut_legal
    poses = {"A": pose(-1.0, 0.0, math.radians(35)), "B": pose(1.0, 0.0, math.pi)}
    eyes = {n: p.position for n, p in poses.items()}
    on_air = ShotView("D1", "MS on A screenleft and B screenright", spec("MS on A").size, ("A", "B"),
                      (0.0, -3.0, 1.6), eyes)
    s = spec("MS on A")
    alone = plan_crew([Request("D2", s, FIXED, poses)], [CrewMember("D1", on_air.camera)], CREW, ARENA, PLANNER,
                      separation=SEPARATION)["D2"]
    assert alone.placement.position[1] > 0.3  # the sentence's own placement: north of the line

    def extra(member, position):
        view = ShotView("D2", "", member.size, ("A",), position, eyes)
        return 0.0 if cut_legal(on_air, view, EditorConfig()).ok else EDIT_COST
    wished = plan_crew([Request("D2", s, FIXED, poses, extra=extra)], [CrewMember("D1", on_air.camera)], CREW,
                       ARENA, PLANNER, separation=SEPARATION)["D2"]
    assert extra(wished.spec, wished.placement.position) == 0.0, wished.placement.position
    assert wished.free and wished.spec != s  # another member of the family, said in the reply
