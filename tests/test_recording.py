"""Recorder and replayer: identity, crash cuts, paced replay, Motive CSV import, the shipped take."""

import asyncio
import math
import tomllib
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from groundstation.config import ConfigError
from groundstation.frames import heading_of_enu_q
from groundstation.types import Pose, PoseFrame
from groundstation.world import Tracker
from groundstation.mocap.motive_csv import MotiveCsvError, read_motive_csv, write_motive_csv
from groundstation.mocap.recording import (HEADER_SIZE, Recorder, RecordingConfig, RecordingError, RecordingReader,
                             encode_frame, header, load_recording_config, parse, read_recording, record, replay)

DATA = Path(__file__).resolve().parent / "data"
ROOT = DATA.parent.parent


def some_frames(n=6):
    out = []
    for k in range(n):
        t = 10.0 + 0.01 * k
        bodies = {"A": Pose.from_heading(t, (0.1 * k, -1.0, 0.0), 0.2 * k)}
        if k % 2:
            bodies["drone1"] = Pose(t, (1.0, 2.0 + k, 1.5), (0.5, 0.5, 0.5, 0.5))
        out.append(PoseFrame(t, bodies))
    return out


def run(coro):
    return asyncio.run(coro)


class FakeClock:
    """A monotonic clock that only moves when the replayer sleeps (or a test moves it)."""

    def __init__(self, start=500.0):
        self.now = start
        self.sleeps = []

    def __call__(self):
        return self.now

    async def sleep(self, dt):
        self.sleeps.append(dt)
        self.now += dt


def test_recorder_replayer_identity(tmp_path):
    frames = some_frames()
    path = tmp_path / "a.gsrec"
    with Recorder(path) as rec:
        for f in frames:
            rec.write(f)
    assert read_recording(path) == frames
    got = run(_collect(replay(path, speed=math.inf)))
    assert got == frames


async def _collect(it):
    return [f async for f in it]


names = st.text(st.characters(blacklist_categories=("Cs",)), min_size=1, max_size=12)
finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
poses = st.builds(Pose, finite, st.tuples(finite, finite, finite), st.tuples(finite, finite, finite, finite))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.builds(PoseFrame, finite, st.dictionaries(names, poses, max_size=4)), max_size=5))
def test_codec_round_trip_property(frames):
    data = b"".join(encode_frame(f) for f in frames)
    got, end = parse(header() + data)
    assert got == frames and end == HEADER_SIZE + len(data)


def test_cut_at_every_byte_reads_back_whole_frames(tmp_path):
    frames = some_frames(6)
    path = tmp_path / "full.gsrec"
    with Recorder(path) as rec:
        for f in frames:
            rec.write(f)
    data = path.read_bytes()
    ends = [HEADER_SIZE]
    for f in frames:
        ends.append(ends[-1] + len(encode_frame(f)))
    assert ends[-1] == len(data)
    cut = tmp_path / "cut.gsrec"
    for offset in range(len(data) + 1):
        cut.write_bytes(data[:offset])
        reader = RecordingReader(cut)
        whole = sum(1 for e in ends[1:] if e <= offset)
        assert reader.frames == frames[:whole], offset
        assert reader.end + reader.tail == offset


def test_append_after_a_crash_cuts_the_torn_tail(tmp_path):
    frames = some_frames(6)
    path = tmp_path / "crash.gsrec"
    with Recorder(path) as rec:
        for f in frames[:3]:
            rec.write(f)
    torn = encode_frame(frames[3])
    with open(path, "ab") as f:
        f.write(torn[: len(torn) // 2])  # the process died here
    with Recorder(path) as rec:  # append: the torn half-record goes
        for f in frames[3:]:
            rec.write(f)
    assert read_recording(path) == frames
    assert RecordingReader(path).tail == 0


def test_corrupt_record_stops_the_reader(tmp_path):
    frames = some_frames(4)
    path = tmp_path / "bad.gsrec"
    with Recorder(path) as rec:
        for f in frames:
            rec.write(f)
    data = bytearray(path.read_bytes())
    second = HEADER_SIZE + len(encode_frame(frames[0]))
    data[second + 12] ^= 0xFF  # a payload byte of the second record: its CRC fails
    path.write_bytes(bytes(data))
    assert read_recording(path) == frames[:1]


def test_not_a_recording(tmp_path):
    path = tmp_path / "x.gsrec"
    path.write_bytes(b"hello world, this is text\n")
    with pytest.raises(RecordingError, match="not a pose recording"):
        read_recording(path)
    path.write_bytes(b"GSREC\x00\r\n\x07\x00\x00\x00")
    with pytest.raises(RecordingError, match="version 7"):
        read_recording(path)


def test_record_an_async_source(tmp_path):
    async def source():
        for f in some_frames():
            yield f
    path = tmp_path / "rec.gsrec"
    assert run(record(source(), path)) == 6
    assert run(record(source(), path)) == 6  # appends
    assert read_recording(path) == some_frames() + some_frames()


@pytest.mark.parametrize("speed", [1.0, 2.0, 0.5])
def test_scaled_replay_timing_on_an_injected_clock(speed):
    frames = some_frames(5)
    clock = FakeClock()
    out = []

    async def go():
        async for f in replay(frames, speed=speed, sleep=clock.sleep, clock=clock):
            out.append((clock(), f))
    run(go())
    assert [f for _, f in out] == frames
    for wall, f in out:
        assert wall - 500.0 == pytest.approx((f.t - frames[0].t) / speed, abs=1e-9)


def test_replay_catches_up_and_retimes():
    frames = some_frames(5)
    clock = FakeClock()
    stamps = []

    async def go():
        async for f in replay(frames, speed=2.0, sleep=clock.sleep, clock=clock, retime=True):
            stamps.append(f)
            clock.now += 0.02  # a slow consumer: 20 ms per frame, frames due every 5 ms
    run(go())
    assert clock.sleeps == []  # always late: never sleeps, never drifts further
    assert [f.t for f in stamps] == pytest.approx([500.0 + 0.005 * k for k in range(5)])
    assert stamps[1].bodies["drone1"].t == stamps[1].t
    with pytest.raises(ValueError, match="positive"):
        run(_collect(replay(frames, speed=0.0)))


def test_replay_into_the_tracker():
    tracker = Tracker()
    clock = FakeClock()

    async def go():
        async for f in replay(DATA / "paper2_take.gsrec", speed=4.0, sleep=clock.sleep, clock=clock):
            ws = tracker.update(f)
        return ws
    ws = run(go())
    assert set(ws.bodies) == {"A", "drone1"}
    assert ws.velocities["A"][0] == pytest.approx(0.8, abs=0.1)
    assert tracker.rejections == {}
    assert clock.now - 500.0 == pytest.approx((240 - 1) / 60 / 4.0)


def test_shipped_take_reads():
    path = DATA / "paper2_take.gsrec"
    assert path.stat().st_size < 200_000
    reader = RecordingReader(path)
    assert reader.tail == 0
    assert len(reader) == 240
    assert all("A" in f.bodies for f in reader)
    assert sum("drone1" in f.bodies for f in reader) < 240  # occlusions
    assert reader.frames[-1].t - reader.frames[0].t == pytest.approx(239 / 60)
    # the script makes the same take again
    import importlib.util
    spec = importlib.util.spec_from_file_location("make_take", DATA / "make_take.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.frames() == reader.frames


def test_recording_config():
    table = tomllib.loads((ROOT / "config" / "mocap.toml").read_text())["recording"]
    assert RecordingConfig.from_table(table) == RecordingConfig() == load_recording_config()
    with pytest.raises(ConfigError, match="recording.speed"):
        RecordingConfig.from_table({"speed": 0})


# --- Motive CSV --------------------------------------------------------------

MOTIVE = """\
Format Version,1.25,Take Name,walk_01,Take Notes,,Capture Frame Rate,120.000000,Export Frame Rate,120.000000,Capture Start Time,2024-03-05 02.14.07.512 PM,Capture Start Frame,0,Total Frames in Take,3,Total Exported Frames,3,Rotation Type,Quaternion,Length Units,Millimeters,Coordinate Space,Global

,Type,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body Marker,Rigid Body Marker,Rigid Body Marker,Rigid Body Marker,Marker,Marker,Marker,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body
,Name,drone1,drone1,drone1,drone1,drone1,drone1,drone1,drone1,drone1:Marker1,drone1:Marker1,drone1:Marker1,drone1:Marker1,Unlabeled 1000,Unlabeled 1000,Unlabeled 1000,actor,actor,actor,actor,actor,actor,actor,actor
,ID,1,1,1,1,1,1,1,1,1,1,1,1,9F1A,9F1A,9F1A,2,2,2,2,2,2,2,2
,Parent,,,,,,,,,,,,,,,,,,,,,,,
,,Rotation,Rotation,Rotation,Rotation,Position,Position,Position,Mean Marker Error,Position,Position,Position,Marker Quality,Position,Position,Position,Rotation,Rotation,Rotation,Rotation,Position,Position,Position,Mean Marker Error
Frame,Time (Seconds),X,Y,Z,W,X,Y,Z,,X,Y,Z,,X,Y,Z,X,Y,Z,W,X,Y,Z,
0,0.000000,0.000000,0.000000,0.000000,1.000000,1000.000000,1500.000000,-2000.000000,0.000210,1010.0,1500.0,-2000.0,1.0,5.0,6.0,7.0,0.000000,0.342020,0.000000,0.939693,-500.000000,900.000000,250.000000,0.000300
1,0.008333,0.000000,0.000000,0.000000,1.000000,1001.000000,1500.000000,-2000.000000,0.000210,1011.0,1500.0,-2000.0,1.0,,,,,,,,,,,
2,0.016667,0.000000,0.000000,0.000000,1.000000,1002.000000,1500.000000,-2000.000000,0.000210,1012.0,1500.0,-2000.0,1.0,5.0,6.0,7.0,0.000000,0.342020,0.000000,0.939693,-500.000000,900.000000,250.000000,0.000300
"""


def test_motive_csv_import(tmp_path):
    path = tmp_path / "walk_01.csv"
    path.write_text(MOTIVE)
    frames = read_motive_csv(path, t0=100.0)
    assert [f.t for f in frames] == pytest.approx([100.0, 100.008333, 100.016667])
    assert set(frames[0].bodies) == {"drone1", "actor"}
    assert set(frames[1].bodies) == {"drone1"}  # the actor was not tracked in frame 1
    d = frames[0].bodies["drone1"]
    # Motive (x, y up, z) mm -> ENU (x, -z, y) m
    assert d.position == pytest.approx((1.0, 2.0, 1.5))
    assert frames[2].bodies["drone1"].position == pytest.approx((1.002, 2.0, 1.5))
    a = frames[0].bodies["actor"]
    assert a.position == pytest.approx((-0.5, -0.25, 0.9))
    # 40 deg about Motive +y (up) is an ENU heading of +40 deg
    assert heading_of_enu_q(a.orientation) == pytest.approx(math.radians(40), abs=1e-5)
    # and it replays like a recording
    got = run(_collect(replay(path, speed=math.inf)))
    assert len(got) == 3


def test_motive_csv_refuses_euler(tmp_path):
    path = tmp_path / "euler.csv"
    path.write_text(MOTIVE.replace("Rotation Type,Quaternion", "Rotation Type,XYZ"))
    with pytest.raises(MotiveCsvError, match="Rotation Type is 'XYZ'.*Rotation Type = Quaternion"):
        read_motive_csv(path)


def test_motive_csv_errors(tmp_path):
    path = tmp_path / "x.csv"
    path.write_text("Frame,Time\n0,0\n")
    with pytest.raises(MotiveCsvError, match="not a Motive CSV export"):
        read_motive_csv(path)
    path.write_text(MOTIVE.replace("Length Units,Millimeters", "Length Units,Inches"))
    with pytest.raises(MotiveCsvError, match="Inches"):
        read_motive_csv(path)
    no_rb = "\n".join(MOTIVE.splitlines()[:2] + [",Type,Marker,Marker,Marker", ",Name,m,m,m", ",,Position,Position,Position",
                                                 "Frame,Time (Seconds),X,Y,Z", "0,0.0,1,2,3"])
    path.write_text(no_rb)
    with pytest.raises(MotiveCsvError, match="no rigid body columns"):
        read_motive_csv(path)


def test_motive_csv_writer_round_trip(tmp_path):
    frames = some_frames(6)
    path = tmp_path / "rt.csv"
    write_motive_csv(path, frames, units="Centimeters")
    got = read_motive_csv(path, t0=frames[0].t)
    assert len(got) == len(frames)
    for a, b in zip(got, frames):
        assert a.t == pytest.approx(b.t, abs=1e-6)
        assert set(a.bodies) == set(b.bodies)
        for n in a.bodies:
            assert a.bodies[n].position == pytest.approx(b.bodies[n].position, abs=1e-9)
            assert a.bodies[n].orientation == pytest.approx(b.bodies[n].orientation, abs=1e-12)
