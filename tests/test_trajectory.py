"""Predefined trajectories (groundstation/trajectory.py, issue 18's first part): the file
format in TOML and JSON, the keyframes as framing points, sampling between them with the
planner's easing, and a one-line error naming file and key for every kind of bad file."""

from __future__ import annotations

import json
import math

import pytest

from groundstation.config import load_config
from groundstation.planner import ease
from groundstation.trajectory import TrajectoryError, load_trajectory, parse_trajectory, point_at, pose_at

FRAMING = load_config().framing
ACTORS = ("A", "B")
GOOD = """
name = "round-A"
[[key]]
t = 0.0
subjects = ["A"]
screen = { A = [0.0, 0.2] }
profile_deg = 0.0
vertical_deg = 10.0
size = "MS"
[[key]]
t = 6.0
subjects = ["A"]
screen = { A = [-0.3, 0.2] }
profile_deg = 90.0
vertical_deg = 20.0
size = "MCU"
"""


def test_a_framing_trajectory_samples_its_keyframes_and_eases_between():
    tr = parse_trajectory(GOOD, "round-A.toml", FRAMING, ACTORS)
    assert tr.name == "round-A" and tr.space == "framing" and tr.duration == 6.0 and tr.subjects == ("A",)
    p0, p1 = point_at(tr, 0.0), point_at(tr, 6.0)
    assert p0.screen == ((0.0, 0.2),) and math.degrees(p1.profile) == pytest.approx(90.0)
    assert p0.framed_height == FRAMING.sizes[next(s for s in FRAMING.sizes if s.value == "MS")].framed_height
    mid = point_at(tr, 1.5)
    w = ease("sine", 0.25)
    assert math.degrees(mid.profile) == pytest.approx(90.0 * w)
    assert math.degrees(mid.vertical) == pytest.approx(10.0 + 10.0 * w)
    assert mid.screen[0][0] == pytest.approx(-0.3 * w)
    assert math.log(mid.framed_height) == pytest.approx((1 - w) * math.log(p0.framed_height)
                                                        + w * math.log(p1.framed_height))
    assert point_at(tr, -1.0) == p0 and point_at(tr, 60.0) == p1  # clamped


def test_json_two_subjects_and_world_space(tmp_path):
    doc = {"name": "pair", "easing": "linear", "key": [
        {"t": 0, "subjects": ["A", "B"], "screen": {"A": [-0.33, 0.1], "B": [0.33, 0.1]}, "theta_deg": 60},
        {"t": 4, "subjects": ["A", "B"], "screen": {"A": [-0.5, 0.1], "B": [0.2, 0.1]}, "theta_deg": 100,
         "phi_deg": 10}]}
    (tmp_path / "pair.json").write_text(json.dumps(doc))
    tr = load_trajectory(tmp_path / "pair.json", FRAMING, ACTORS)
    mid = point_at(tr, 2.0)
    assert mid.pair == ("A", "B") and math.degrees(mid.profile) == pytest.approx(80.0)
    assert math.degrees(mid.vertical) == pytest.approx(5.0)
    world = parse_trajectory('space = "world"\n[[key]]\nt = 0\nposition = [0, -3, 1.5]\nyaw_deg = 170\n'
                             '[[key]]\nt = 2\nposition = [2, -3, 1.5]\nyaw_deg = -170\npitch_deg = -10\n',
                             "w.toml", FRAMING)
    half = pose_at(world, 1.0)
    assert half.position[0] == pytest.approx(1.0)
    assert abs(math.degrees(half.yaw)) == pytest.approx(180.0)  # the short way round, through 180
    with pytest.raises(TrajectoryError, match="no framing points"):
        point_at(world, 1.0)


@pytest.mark.parametrize("change, message", [
    (lambda t: t.replace("t = 6.0", "t = -2.0"), r"round-A.toml: key\[2\].t: times must increase"),
    (lambda t: t.replace('subjects = ["A"]\nscreen = { A = [-0.3', 'subjects = ["C"]\nscreen = { C = [-0.3'),
     r"key\[2\].subjects: unknown subject 'C' \(actors: A, B\)"),
    (lambda t: t.replace("profile_deg = 90.0", 'profile_deg = "ninety"'),
     r"key\[2\].profile_deg: must be a number, got 'ninety'"),
    (lambda t: t.replace('size = "MCU"', 'size = "huge"'), r"key\[2\].size: 'huge' is not a shot size"),
    (lambda t: t.replace("screen = { A = [-0.3, 0.2] }\n", ""), r"key\[2\]: missing key 'screen'"),
    (lambda t: t.replace("t = 0.0\n", ""), r"key\[1\]: missing key 't'"),
    (lambda t: t.replace("[-0.3, 0.2]", "[-1.3, 0.2]"), r"key\[2\].screen.A: \[-1.3, 0.2\] is off the screen"),
    (lambda t: t.replace("vertical_deg = 20.0", "vertical = 20.0"), r"key\[2\]: unknown key 'vertical'"),
    (lambda t: t.split("[[key]]\nt = 6.0")[0], r"key: give at least two keyframes"),
    (lambda t: t.replace("t = 0.0", "t = 1.0"), r"key\[1\].t: the first keyframe is at 0 s"),
    (lambda t: t + "speed = 3\n", r"round-A.toml: key\[2\]: unknown key 'speed'"),
    (lambda t: t.replace("[[key]]", "[[key", 1), r"round-A.toml: not TOML"),
])
def test_bad_files_are_one_line_naming_file_and_key(change, message):
    with pytest.raises(TrajectoryError, match=message) as e:
        parse_trajectory(change(GOOD), "round-A.toml", FRAMING, ACTORS)
    assert "\n" not in str(e.value)


def test_bad_json_names_its_line_and_a_missing_file_is_one_line(tmp_path):
    (tmp_path / "bad.json").write_text('{"key": [\n  {"t": 0}\n  {"t": 1}\n]}')
    with pytest.raises(TrajectoryError, match=r"bad.json:3: not JSON"):
        load_trajectory(tmp_path / "bad.json", FRAMING)
    with pytest.raises(TrajectoryError, match=r"cannot read the trajectory"):
        load_trajectory(tmp_path / "none.toml", FRAMING)
    two = {"key": [{"t": 0, "subjects": ["B", "A"], "screen": {"A": [-0.3, 0], "B": [0.3, 0]}, "theta_deg": 60},
                   {"t": 1, "subjects": ["A"], "screen": {"A": [0, 0]}}]}
    with pytest.raises(TrajectoryError, match=r"key\[1\].subjects: the pair is given screen-left first"):
        parse_trajectory(json.dumps(two), "p.json", FRAMING, ACTORS, "json")
    two["key"][0]["subjects"] = ["A", "B"]
    with pytest.raises(TrajectoryError, match=r"key\[2\].subjects: 1 subject\(s\) after 2"):
        parse_trajectory(json.dumps(two), "p.json", FRAMING, ACTORS, "json")


def test_the_docs_example_parses():
    import re
    from pathlib import Path
    text = (Path(__file__).resolve().parent.parent / "docs" / "trajectory.md").read_text()
    example = re.search(r"```toml\n(.*?)```", text, re.S).group(1)
    tr = parse_trajectory(example, "docs/trajectory.md", FRAMING, ACTORS)
    assert tr.name == "round-A" and len(tr.keyframes) == 2 and tr.duration == 6.0


# --- flying one, on the pure planner; a take from log records; the commands -----------

CONFIG = load_config()
WORLD_TRAJ = """
space = "world"
easing = "linear"
[[key]]
t = 0.0
position = [-2.0, -2.0, 1.5]
yaw_deg = 0.0
[[key]]
t = 4.0
position = [2.0, -2.0, 2.0]
yaw_deg = 90.0
pitch_deg = -20.0
"""


def _flight(text: str, drone_at: tuple, camera: str = "gimbal"):
    from groundstation.planner import load_planner_config
    from groundstation.trajectory import plan_flight
    from groundstation.types import Pose, WorldState
    tr = parse_trajectory(text, "t.toml", FRAMING, ACTORS)
    world = WorldState(0.0, {"A": Pose.from_heading(0.0, (0.0, 1.0, 1.6), 0.0),
                             "B": Pose.from_heading(0.0, (1.0, 1.0, 1.6), math.pi)})
    cfg = load_planner_config()
    flight = plan_flight(tr, world, Pose.from_heading(0.0, drone_at, 0.0), CONFIG.cameras[camera], 10.0, cfg,
                         CONFIG.arena, actors=ACTORS)
    return tr, world, cfg, flight


def test_a_world_trajectory_is_flown_as_its_keyframes_from_the_command():
    from groundstation.planner import goal_at
    tr, world, cfg, flight = _flight(WORLD_TRAJ, (-2.0, -2.0, 1.5))
    assert flight.approach_s == 0.0 and flight.tf == 14.0  # on the first keyframe: no join
    for tau in (0.0, 1.0, 2.5, 4.0, 6.0):
        goal = goal_at(flight, world, 10.0 + tau, CONFIG.cameras["gimbal"], cfg, CONFIG.arena).goal
        w = min(tau, 4.0) / 4.0
        assert math.dist(goal.position, (-2.0 + 4.0 * w, -2.0, 1.5 + 0.5 * w)) < 1e-9
        assert math.isclose(goal.yaw, math.radians(90.0 * w), abs_tol=1e-9)
        assert math.isclose(goal.camera_pitch, math.radians(-20.0 * w), abs_tol=1e-9)
    # from elsewhere it joins the moving path at the default speed, blending into it
    _, _, _, far = _flight(WORLD_TRAJ, (-2.0, 1.0, 1.5))
    assert math.isclose(far.approach_s, 3.0 / cfg.default_speed)


def test_a_framing_trajectory_is_placed_on_the_actors_every_tick():
    from groundstation.planner import goal_at
    from groundstation.framing.camera import project
    tr, world, cfg, flight = _flight(GOOD.replace('size = "MS"', 'size = "FS"').replace('"MCU"', '"LS"'),
                                     (0.0, -1.0, 1.6))
    cam = CONFIG.cameras["gimbal"]
    for tau in (0.0, 3.0, 6.0):
        out = goal_at(flight, world, 10.0 + max(tau, flight.approach_s), cam, cfg, CONFIG.arena)
        want = point_at(tr, max(tau, flight.approach_s))
        x, y, _ = project(cam, out.goal.position, out.placement.orientation, world.bodies["A"].position)
        assert math.hypot(x - want.screen[0][0], y - want.screen[0][1]) < 1e-6
    # a keyframe inside an actor's safety radius is moved out, and the reply says when
    tight = GOOD  # MS and MCU are nearer than the 1.55 m the planner keeps
    _, _, _, moved = _flight(tight, (0.0, -1.0, 1.6))
    assert any("safety rules move the camera" in w for w in moved.warnings)


def _tick(t: float, pose: tuple, actor: tuple, heading: float, camera: dict, screen: tuple) -> dict:
    return {"kind": "tick", "t": t, "drone": "D1", "phase": "flying", "pose": {"p": list(pose)},
            "actors": {"A": list(actor)}, "headings": {"A": heading}, "goal": None, "camera": camera,
            "target_screen": {"A": list(screen)}}


def test_a_take_from_log_records_is_the_cameras_framing_round_its_subject():
    from groundstation.framing.camera import rollfree_aim
    from groundstation.trajectory import extract, to_toml
    cam = CONFIG.cameras["gimbal"]
    records = []
    for i in range(21):  # the camera circles A at 2 m, 10 deg above, A at the centre of the frame
        t = 5.0 + 0.1 * i
        bearing = math.radians(9.0 * i)
        actor = (0.5, 0.0, 1.6)
        pose = (actor[0] + 2 * math.cos(math.radians(10)) * math.cos(bearing),
                actor[1] + 2 * math.cos(math.radians(10)) * math.sin(bearing), actor[2] + 2 * math.sin(math.radians(10)))
        yaw, pitch = rollfree_aim(cam, pose, actor, (0.0, 0.0))
        records.append(_tick(t, pose, actor, math.radians(30.0), {"yaw": yaw, "pitch": pitch}, (0.0, 0.0)))
    traj = extract(records, "D1", 5.0, 7.0, cam, step=0.5)
    assert [k.t for k in traj.keyframes] == pytest.approx([0.0, 0.5, 1.0, 1.5, 2.0])
    for k, i in zip(traj.keyframes, range(0, 21, 5)):
        assert math.isclose(math.degrees(k.point.profile), 9.0 * i - 30.0, abs_tol=1e-6)  # from A's heading
        assert math.isclose(math.degrees(k.point.vertical), 10.0, abs_tol=1e-6)
        assert math.hypot(*k.point.screen[0]) < 1e-9
    again = parse_trajectory(to_toml(traj, "a take"), "take.toml", FRAMING, ACTORS)
    assert again.easing == "linear" and len(again.keyframes) == 5
    assert all(math.isclose(a.point.profile, b.point.profile, abs_tol=1e-6) and
               math.isclose(a.point.framed_height, b.point.framed_height, rel_tol=1e-5)
               for a, b in zip(traj.keyframes, again.keyframes))
    with pytest.raises(TrajectoryError, match="no flying tick of D2"):
        extract(records, "D2", 5.0, 7.0, cam)
    old = [{k: v for k, v in r.items() if k != "headings"} for r in records]
    with pytest.raises(TrajectoryError, match="no heading of A"):
        extract(old, "D1", 5.0, 7.0, cam)


@pytest.mark.parametrize("args, says", [
    (["--from", "5", "--to", "4"], "the interval must run forward"),
    (["--from", "0", "--to", "4", "--step", "0"], "--step 0: must be positive"),
    (["--from", "100", "--to", "104"], "no flying tick of D1"),
])
def test_traj_extract_errors_are_one_line(tmp_path, capsys, args, says):
    from groundstation.cli import main
    log = tmp_path / "x.gslog"
    log.write_text(json.dumps({"kind": "header", "t": 0.0, "version": 1}) + "\n")
    assert main(["traj", "extract", str(log), str(tmp_path / "take.toml"), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and says in err and "\n" not in err, err
    assert main(["traj", "extract", str(tmp_path / "none.gslog"), str(tmp_path / "t.toml"), "--from", "0",
                 "--to", "1"]) == 2
    assert "cannot read the flight log" in capsys.readouterr().err


def test_the_traj_commands_parse():
    from groundstation.operator import Control, OperatorError, format_command, parse_line
    assert parse_line("traj load round docs/my take.toml", ["D1"], "D1") == \
        Control("D1", "traj", ("load", "round", "docs/my take.toml"))
    assert parse_line("D1: traj fly round", ["D1"], "D1") == Control("D1", "traj", ("fly", "round"))
    assert parse_line("traj list", ["D1"], "D1") == Control("D1", "traj", ("list",))
    assert format_command(parse_line("traj fly round", ["D1"], "D1")) == "traj fly round"
    for bad in ("traj", "traj fly", "traj fly a b", "traj load a", "traj go a"):
        with pytest.raises(OperatorError, match="traj: say"):
            parse_line(bad, ["D1"], "D1")
