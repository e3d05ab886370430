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
