"""The flight log: appendable JSON lines, readable after a crash up to its last whole record."""

from __future__ import annotations

import math

import pytest

from groundstation.flightlog import (FlightLog, FlightLogError, decode_command, decode_pose, encode_command,
                                     encode_pose, read_log)
from groundstation.types import AttitudeCommand, Pose


def test_records_round_trip_and_a_second_run_appends(tmp_path):
    path = tmp_path / "f.gslog"
    pose = Pose(1.5, (1.0, 2.0, 3.0), (0.5, 0.5, 0.5, 0.5))
    cmd = AttitudeCommand(1.5, 0.1, -0.2, 0.3, 0.4, 0.55)
    with FlightLog(path, {"scenario": "x"}) as log:
        log.append({"kind": "tick", "t": 1.5, "drone": "D1", "pose": encode_pose(pose), "command": encode_command(cmd)})
        log.event(1.6, "D1", "warning", "mocap lost")
    with FlightLog(path) as log:
        log.append({"kind": "tick", "t": 2.0, "drone": "D1", "pose": None, "command": None})
    got = read_log(path)
    assert not got.truncated
    assert [r["kind"] for r in got.records] == ["header", "tick", "event", "header", "tick"]
    assert decode_pose(got.records[1]["pose"]) == pose
    assert decode_command(got.records[1]["command"]) == cmd
    assert got.records[0]["meta"] == {"scenario": "x"}


def test_a_cut_last_line_is_dropped_and_reported(tmp_path):
    path = tmp_path / "f.gslog"
    with FlightLog(path) as log:
        for i in range(5):
            log.append({"kind": "tick", "t": float(i)})
    data = path.read_bytes()
    path.write_bytes(data[:-7])  # the crash cut the last record
    got = read_log(path)
    assert got.truncated and [r["t"] for r in got.records[1:]] == [0.0, 1.0, 2.0, 3.0]


def test_a_corrupt_record_in_the_middle_names_file_and_line(tmp_path):
    path = tmp_path / "f.gslog"
    path.write_text('{"kind":"header","t":0}\nnot json\n{"kind":"tick","t":1}\n')
    with pytest.raises(FlightLogError, match=r"f\.gslog:2"):
        read_log(path)
    with pytest.raises(FlightLogError, match="cannot read"):
        read_log(tmp_path / "missing.gslog")


def test_non_finite_numbers_are_logged_as_null(tmp_path):
    path = tmp_path / "f.gslog"
    with FlightLog(path) as log:
        log.append({"kind": "tick", "t": 0.0, "pose": encode_pose(Pose(0.0, (math.nan, 0.0, 0.0)))})
    rec = read_log(path).records[1]
    assert rec["pose"]["p"][0] is None
    assert math.isnan(decode_pose(rec["pose"]).position[0])
    with pytest.raises(ValueError, match="kind"):
        FlightLog(tmp_path / "g.gslog").append({"t": 0})
