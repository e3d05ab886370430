"""The programme's cut list (groundstation/cutlist.py, issue 17's second part): the .otio
reads back with opentimelineio and its clips match the cuts to the frame; the EDL reads
back through the CMX 3600 adapter with the same events; bad input is one line."""

from __future__ import annotations

import json

import opentimelineio as otio
import pytest

from groundstation.cli import main
from groundstation.cutlist import Cut, CutListError, cuts_from_log, parse_rate, timeline, write

CUTS = [Cut(3.02, "D1", "MS on B screenright and A screenleft", "operator"),
        Cut(7.51, "D2", "MS on A screenleft and B screenright", "auto: D1 on air 4.5 s"),
        Cut(12.0, "D1", "MS on B screenright and A screenleft", "operator")]
END = 16.49


def test_the_otio_reads_back_and_matches_the_cuts_to_the_frame(tmp_path):
    tl = timeline(CUTS, END, rate=25.0, media={"D1": "file:///takes/D1.mp4"})
    write(tl, tmp_path / "p.otio", tmp_path / "p.edl")
    back = otio.adapters.read_from_file(str(tmp_path / "p.otio"))
    clips = list(back.tracks[0])
    assert [c.metadata["groundstation"]["drone"] for c in clips] == ["D1", "D2", "D1"]
    frames = [round(c.t * 25) for c in CUTS] + [round(END * 25)]  # 76, 188, 300, 412
    assert back.global_start_time.to_frames() == frames[0]
    for i, c in enumerate(clips):
        assert c.source_range.start_time.to_frames() == frames[i]  # recordings start at t = 0
        assert c.source_range.duration.to_frames() == frames[i + 1] - frames[i]
        rng = c.range_in_parent()
        assert rng.start_time.to_frames() == frames[i] - frames[0]
    assert back.duration().to_frames() == frames[-1] - frames[0]
    assert clips[0].media_reference.target_url == "file:///takes/D1.mp4"
    assert clips[1].media_reference.target_url == "D2.mp4"
    edl = otio.adapters.read_from_file(str(tmp_path / "p.edl"), adapter_name="cmx_3600", rate=25)
    events = list(edl.tracks[0])
    assert len(events) == 3
    for a, b in zip(events, clips):
        assert a.source_range.start_time.to_frames() == b.source_range.start_time.to_frames()
        assert a.source_range.duration.to_frames() == b.source_range.duration.to_frames()
    text = (tmp_path / "p.edl").read_text()
    assert "00:00:03:01" in text  # the first clip's source in: 76 frames at 25 fps into D1's recording
    assert text.splitlines()[2].split()[1] == "D1"  # the reel is the drone


def test_a_recording_that_started_later_shifts_the_source_timecode():
    tl = timeline(CUTS, END, rate=25.0, recording_start={"D2": 2.0})
    d2 = list(tl.tracks[0])[1]
    assert d2.source_range.start_time.to_frames() == round(7.51 * 25) - 50
    with pytest.raises(CutListError, match="before its recording started"):
        timeline(CUTS, END, recording_start={"D1": 5.0})


def test_bad_cut_lists_and_rates_are_one_line():
    with pytest.raises(CutListError, match="no cuts"):
        timeline([], 3.0)
    with pytest.raises(CutListError, match="comes before"):
        timeline([Cut(5.0, "D1"), Cut(4.0, "D2")], 8.0)
    with pytest.raises(CutListError, match=r"--rate 'fast': not a number"):
        parse_rate("fast")
    with pytest.raises(CutListError, match="must be a positive"):
        parse_rate("0")
    assert parse_rate("29.97") == 29.97


def test_edit_command_from_a_flight_log(tmp_path, capsys):
    log = tmp_path / "shoot.gslog"
    lines = [{"kind": "header", "t": 0.0, "version": 1, "meta": {}}]
    lines += [{"kind": "cut", "t": c.t, "drone": c.drone, "sentence": c.sentence, "reason": c.reason} for c in CUTS]
    lines += [{"kind": "event", "t": END, "drone": "D1", "level": "info", "message": "landed"}]
    log.write_text("".join(json.dumps(x) + "\n" for x in lines))
    assert cuts_from_log(lines) == CUTS
    assert main(["edit", str(log), "--otio", str(tmp_path / "s.otio"), "--edl", str(tmp_path / "s.edl")]) == 0
    assert "3 clips" in capsys.readouterr().out
    assert len(list(otio.adapters.read_from_file(str(tmp_path / "s.otio")).tracks[0])) == 3
    assert main(["edit", str(log), "--edl", str(tmp_path / "x.edl"), "--rate", "abc"]) == 2
    assert "--rate 'abc': not a number" in capsys.readouterr().err
    assert main(["edit", str(log)]) == 2
    assert "give --otio FILE and/or --edl FILE" in capsys.readouterr().err
    empty = tmp_path / "empty.gslog"
    empty.write_text(json.dumps(lines[0]) + "\n")
    assert main(["edit", str(empty), "--otio", str(tmp_path / "e.otio")]) == 2
    assert "no cut records" in capsys.readouterr().err
    assert main(["edit", str(tmp_path / "missing.gslog"), "--otio", str(tmp_path / "m.otio")]) == 2
    assert "cannot read the flight log" in capsys.readouterr().err


def test_black_is_a_gap_and_a_log_of_several_runs_gives_its_last(tmp_path, capsys):
    cuts = [Cut(1.0, "D1"), Cut(3.0, ""), Cut(4.0, "D2"), Cut(6.0, "")]  # black between, black at the end
    tl = timeline(cuts, 9.0, rate=25.0)
    items = list(tl.tracks[0])
    assert [type(x).__name__ for x in items] == ["Clip", "Gap", "Clip"]  # no gap after the last shot
    assert [x.range_in_parent().start_time.to_frames() for x in items] == [0, 50, 75]
    assert tl.duration().to_frames() == 125
    log = tmp_path / "two.gslog"
    first = [{"kind": "header", "t": 0.0, "version": 1, "meta": {}}, {"kind": "cut", "t": 2.0, "drone": "D9"},
             {"kind": "event", "t": 5.0, "drone": "D9", "level": "info", "message": "x"}]
    second = [{"kind": "header", "t": 0.0, "version": 1, "meta": {}}] + [
        {"kind": "cut", "t": c.t, "drone": c.drone} for c in CUTS] + [{"kind": "event", "t": END, "level": "info"}]
    log.write_text("".join(json.dumps(x) + "\n" for x in first + second))
    assert main(["edit", str(log), "--otio", str(tmp_path / "last.otio")]) == 0
    assert "3 clips" in capsys.readouterr().out
    last = otio.adapters.read_from_file(str(tmp_path / "last.otio"))  # held: its track dies with it
    assert [c.name for c in last.tracks[0]] == ["D1", "D2", "D1"]
    assert main(["edit", str(log), "--otio", str(tmp_path / "first.otio"), "--run", "1"]) == 0
    assert "1 clip," in capsys.readouterr().out
    assert main(["edit", str(log), "--otio", str(tmp_path / "x.otio"), "--run", "3"]) == 2
    assert "--run 3: the log has 2 runs" in capsys.readouterr().err
