"""``groundstation report``: a flight log written with FlightLog, drawn to PNG files."""

from __future__ import annotations

import math

import pytest

from groundstation.cli import main
from groundstation.flightlog import FlightLog, encode_command, encode_goal, encode_pose, encode_setpoint, read_log
from groundstation.frames import q_from_euler
from groundstation.report import log_series, series_stats
from groundstation.types import AttitudeCommand, CameraGoal, NavSetpoint, Pose

RATE = 10.0  # Hz: a small log


def write_log(path, seconds: float = 6.0) -> None:
    """Two drones circling two walking actors; D1 trails its setpoint by 0.1 m; D2 loses
    the framing for the last second and its supervisor holds."""
    with FlightLog(path, {"arena": [8.0, 6.0, 3.0], "scenario": "test"}) as log:
        n = int(seconds * RATE)
        for k in range(n):
            t = k / RATE
            actors = {"A": [-1.0 + 0.2 * t, 0.0, 1.6], "B": [1.0, -0.5 + 0.1 * t, 1.6]}
            for i, name in enumerate(("D1", "D2")):
                a = 0.3 * t + i * math.pi
                sp = (2.0 * math.cos(a), 2.0 * math.sin(a), 1.5)
                p = (sp[0] + 0.1, sp[1], sp[2]) if name == "D1" else sp
                yaw = a + math.pi
                late = name == "D2" and t >= seconds - 1.0
                log.append({
                    "kind": "tick", "t": t, "drone": name,
                    "pose": encode_pose(Pose(t, p, q_from_euler(0.0, 0.0, yaw))),
                    "actors": actors,
                    "setpoint": encode_setpoint(NavSetpoint(t, sp, (0.0, 0.0, 0.0), yaw)),
                    "goal": encode_goal(CameraGoal(t, sp, yaw, -0.1)),
                    "command": encode_command(AttitudeCommand(t, 0.0, 0.0, 0.0, 0.0)),
                    "framing_error": 0.3 if late else 0.02,
                    "in_frame": not late,
                    "safety": "hold" if late else "ok",
                })
            if k == n - int(RATE):
                log.event(t, "D2", "warning", "drone mocap lost: holding")


def test_series_and_numbers(tmp_path):
    path = tmp_path / "take.log"
    write_log(path)
    s = log_series(read_log(path).records)
    assert sorted(s.drones) == ["D1", "D2"] and sorted(s.actors) == ["A", "B"]
    assert s.arena == (8.0, 6.0, 3.0)
    assert len(s.actors["A"][0]) == 60  # one point per tick, not one per drone
    d1 = series_stats(s.drones["D1"])
    assert d1["tracking_error_rms_m"] == pytest.approx(0.1) and d1["tracking_error_max_m"] == pytest.approx(0.1)
    assert d1["in_frame_ratio"] == 1.0 and d1["framing_error_rms"] == pytest.approx(0.02)
    d2 = series_stats(s.drones["D2"])
    assert d2["tracking_error_rms_m"] == pytest.approx(0.0, abs=1e-12)
    assert d2["in_frame_ratio"] == pytest.approx(50 / 60)
    assert d2["framing_error_max"] == pytest.approx(0.3)
    assert d2["duration_s"] == pytest.approx(5.9)
    heading = s.drones["D1"].heading[0]
    assert math.isclose(math.cos(heading), -1.0, abs_tol=1e-9)  # yaw = pi at t = 0
    assert [e["message"] for e in s.events] == ["drone mocap lost: holding"]


def test_report_command_writes_three_pngs(tmp_path, capsys):
    path = tmp_path / "take.log"
    write_log(path)
    out = tmp_path / "figures"
    assert main(["report", str(path), "--out", str(out)]) == 0
    printed = capsys.readouterr().out.splitlines()
    files = [out / f"take-{w}.png" for w in ("paths", "framing", "tracking")]
    assert [str(f) for f in files] == printed[:3]
    import matplotlib.image as mpimg

    for f in files:
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        img = mpimg.imread(f)
        # something was drawn: many pixels are neither white nor one flat colour
        dark = (img[..., :3].sum(axis=2) < 2.4).mean()
        assert 0.005 < dark < 0.5
    assert printed[3].startswith("D1: 5.9 s, 60 ticks") and "tracking rms 0.100 m" in printed[3]
    assert "in frame 83%" in printed[4]


def test_report_beside_the_log_and_after_a_crash(tmp_path, capsys):
    path = tmp_path / "crash.log"
    write_log(path, seconds=2.0)
    with open(path, "a") as f:
        f.write('{"kind":"tick","t":2.0,"dro')  # the crash cut the last line
    assert main(["report", str(path)]) == 0
    cap = capsys.readouterr()
    assert "the last record was cut" in cap.err
    assert (tmp_path / "crash-paths.png").is_file()


@pytest.mark.parametrize("content, message", [
    (None, "cannot read the flight log"),
    ('{"kind":"header","t":0}\n', "no tick records to draw"),
    ('{"kind":"header","t":0}\nnot json\n{"kind":"event","t":1}\n', ":2: not a flight-log record"),
    ('{"kind":"tick","t":0}\n', "record 1: a tick needs 'drone'"),
])
def test_report_errors_are_one_line(tmp_path, capsys, content, message):
    path = tmp_path / "bad.log"
    if content is not None:
        path.write_text(content)
    assert main(["report", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and err.count("\n") == 1
