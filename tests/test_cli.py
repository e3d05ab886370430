"""`groundstation place`: text and JSON output, and clear errors without tracebacks."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from groundstation.cli import main
from groundstation.config import load_config
from groundstation.framing.camera import Orientation, project


def run(*args):
    """The real command, as a user runs it, in a fresh interpreter."""
    return subprocess.run([sys.executable, "-m", "groundstation", *args], capture_output=True, text=True,
                          timeout=60)


def test_place_json_has_the_documented_keys():
    r = run("place", "MS on A 34left screencenter", "--actor", "A=0,0,1.7,90", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    cam = out["camera"]
    assert cam["position"] == pytest.approx([-0.601735, 0.601735, 1.706199], abs=1e-6)
    assert cam["yaw_deg"] == pytest.approx(-45.0, abs=1e-9)
    assert cam["pitch_deg"] == pytest.approx(-10.0, abs=1e-9)
    assert cam["hfov_deg"] == pytest.approx(84.0) and cam["aspect"] == pytest.approx(16 / 9)
    assert out["screen"]["A"] == pytest.approx([0.0, 1 / 3], abs=1e-9)
    assert isinstance(out["warnings"], list)


def test_place_json_screen_is_where_the_actors_really_land():
    """Re-project the actors through the reported camera: the same screen positions, and
    the reported residual is the real distance to the spec (the drone cannot roll)."""
    r = run("place", "MS on A screenleft and B screenright", "--actor", "A=-1,0,1.6,0",
            "--actor", "B=1,0,1.7,180", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    camera = load_config().camera()
    o = Orientation(math.radians(out["camera"]["yaw_deg"]), math.radians(out["camera"]["pitch_deg"]), 0.0)
    worst = 0.0
    for name, xyz in (("A", (-1, 0, 1.6)), ("B", (1, 0, 1.7))):
        x, y, _ = project(camera, tuple(out["camera"]["position"]), o, xyz)
        assert out["screen"][name] == pytest.approx([x, y], abs=1e-9)
        want = out["spec"]["screen"][name]
        worst = max(worst, math.hypot(x - want[0], y - want[1]))
    assert out["residual"] == pytest.approx(worst, abs=1e-9)
    assert out["residual"] > 1e-4  # a fixed camera, actors of different heights
    assert out["manifold"] == "torus"


def test_place_text_output(capsys):
    assert main(["place", "MS on A front", "--actor", "A=0,0,1.6,0", "--camera", "gimbal"]) == 0
    text = capsys.readouterr().out
    assert "camera    x +0.851" in text and "yaw +180.00 deg" in text.replace("-180.00", "+180.00")
    assert "screen    A: x +0.000  y +0.333" in text.replace("-0.000", "+0.000")


def test_actors_outside_the_shot_are_reported_too():
    r = run("place", "MS on A", "--actor", "A=0,0,1.7,90", "--actor", "B=0,3,1.7,0", "--json")
    out = json.loads(r.stdout)
    assert out["screen"]["B"] is None and out["in_frame"]["B"] is False


@pytest.mark.parametrize("args, message", [
    (["place", "MS on A 34lft", "--actor", "A=0,0,1.7,90"],
     "error: column 9: unknown profile '34lft'; expected one of front, back, left, right, 34left, "
     "34right, 34backleft, 34backright"),
    (["place", "MS on C", "--actor", "A=0,0,1.7,90"], "error: column 7: unknown actor 'C'; known actors: A"),
    (["place", "MS on A", "--actor", "A=0,0,1.7"],
     "error: --actor 'A=0,0,1.7': expected 4 numbers x,y,z,heading_deg, got 3"),
    (["place", "MS on A", "--actor", "A=0,0,x,90"], "error: --actor 'A=0,0,x,90': 'x' is not a number"),
    (["place", "MS on A", "--actor", "0,0,1,90"], "error: --actor '0,0,1,90': expected NAME=x,y,z,heading_deg"),
    (["place", "MS on A", "--actor", "A=0,0,1,90", "--actor", "A=1,0,1,90"],
     "error: --actor 'A=1,0,1,90': actor 'A' is given twice"),
    (["place", "MS on A", "--actor", "A=0,0,1,90", "--camera", "tele"],
     "error: camera.toml: no camera 'tele' (known: fixed, gimbal, gimbal3, zoom)"),
    (["place", "MS on A and B", "--actor", "A=0,0,1.6,0", "--actor", "B=0,0,1.6,0"],
     "error: subjects 'A' and 'B' are at the same point"),
])
def test_errors_are_one_line_without_traceback(args, message):
    r = run(*args)
    assert r.returncode == 2
    assert r.stderr.strip() == message
    assert "Traceback" not in r.stderr and r.stdout == ""


def test_bad_config_folder_is_a_clear_error(tmp_path):
    (tmp_path / "framing.toml").write_text('[shot_sizes]\nMS = { framed_height = -1, eye_line = 0.3 }\n')
    r = run("place", "MS on A", "--actor", "A=0,0,1.6,0", "--config", str(tmp_path))
    assert r.returncode == 2
    assert r.stderr.strip() == "error: framing.toml: shot_sizes.MS.framed_height: must be positive, got -1"


def test_place_does_not_load_the_io_commands():
    """`place` starts fast: pymavlink and zenoh load only for the commands that use them."""
    code = ("import sys, io, contextlib; from groundstation.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            "    assert main(['place', 'MS on A', '--actor', 'A=0,0,1.6,0']) == 0\n"
            "print(sorted(m for m in ('pymavlink', 'zenoh', 'drivers.bench', 'fakes.sitl') if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


def test_the_runtime_never_loads_filterpy():
    """filterpy pulls in scipy.stats (~0.4 s of start-up): the estimator and the tracker
    are its filters in plain floats (filterpy is their reference in the tests only), so
    neither importing the runtime nor running an estimator loads it."""
    code = ("import sys; import groundstation.runtime, groundstation.remote\n"
            "from groundstation.control.estimator import StateEstimator\n"
            "from groundstation.control.models import ControlConfig\n"
            "from groundstation.types import Pose\n"
            "StateEstimator(ControlConfig(), Pose.from_heading(0.0, (0, 0, 1), 0.0)).step(0.02, None, None)\n"
            "print(sorted(m for m in ('filterpy', 'scipy.stats') if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]", r.stdout
