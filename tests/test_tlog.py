"""The MAVLink link recording (.tlog, pymavlink's format) beside the flight log.

What it shows: the writer's records are an 8-byte big-endian microsecond stamp and the
frame's own bytes; pymavlink's reader (``mavutil.mavlink_connection``) reads what a real
transport recorded, both ways, on a real loop (the writer thread) and in a lock-step
flight on virtual time (inline); the stamps map onto the flight log's ``t`` by the log's
``tlog`` record (the first SET_ATTITUDE_TARGET after take-off within a tick of the first
tick with a command, and every one after it); ``vehicle.toml link.tlog = false`` records
nothing; a file that cannot be written is reported once and the flight goes on.
Everything on 127.0.0.1; no assertion on the wall clock.
"""

from __future__ import annotations

import asyncio
import struct

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from groundstation.drivers.settings import parse_settings
from groundstation.drivers.transport import TlogRecorder, TlogSpec, Transport, tlog_record, tlog_stamp_us
from groundstation.cli import main
from groundstation.clock import run_virtual
from groundstation.config import ConfigError
from groundstation.flightlog import read_log, tlog_path, tlog_time
from groundstation.report import tlogs_of
from groundstation.sim import run_lockstep

TICK = 0.02  # s, one control period at 50 Hz
SCRIPT = "takeoff\nwait 2s\nland\nwait 3s\n"


def frame(sysid: int = 1, seq_codec: mavlink.MAVLink | None = None) -> bytes:
    c = seq_codec or mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
    return mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 3, 3).pack(c)


def read_tlog(path) -> list:
    """Every message of a .tlog through pymavlink's own reader (its ``_timestamp`` in s)."""
    conn = mavutil.mavlink_connection(str(path))
    out = []
    while True:
        msg = conn.recv_match()
        if msg is None:
            break
        out.append(msg)
    conn.close()
    return out


# --------------------------------------------------------------------------- the writer


def test_record_is_a_big_endian_microsecond_stamp_then_the_frame():
    buf = frame()
    rec = tlog_record(1797349425.123457, buf)
    assert len(rec) == 8 + len(buf) and rec[8:] == buf
    (usec,) = struct.unpack(">Q", rec[:8])
    assert usec == 1797349425123456  # 4 us resolution: the low two bits are pymavlink's link number
    assert rec[:8] == usec.to_bytes(8, "big")
    assert tlog_stamp_us(1.000003) & 3 == 0 and tlog_stamp_us(1.000004) == 1000004


def test_recorder_writes_what_pymavlink_reads_back(tmp_path):
    path = tmp_path / "a.tlog"

    async def body():
        c = mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
        frames = []
        for i in range(5):
            c.seq = i
            frames.append(frame(seq_codec=c))
        rec = TlogRecorder(TlogSpec(path, wall0=1_800_000_000.0, mono0=100.0), lambda: 0.0, threaded=True)
        rec.start()
        for i, f in enumerate(frames):
            rec.record(100.0 + 0.25 * i, f)
        await rec.close()
        return frames

    frames = asyncio.run(body())
    data = path.read_bytes()
    assert data == b"".join(tlog_record(1_800_000_000.0 + 0.25 * i, f) for i, f in enumerate(frames))
    msgs = read_tlog(path)
    assert [m.get_type() for m in msgs] == ["HEARTBEAT"] * 5
    assert [m.get_srcSystem() for m in msgs] == [7] * 5
    assert [m.get_seq() for m in msgs] == [0, 1, 2, 3, 4]
    assert [m._timestamp for m in msgs] == pytest.approx([1_800_000_000.0 + 0.25 * i for i in range(5)], abs=4e-6)


@pytest.mark.parametrize("threaded", [True, False])
def test_a_write_error_is_reported_once_and_stops_the_recording(threaded):
    """/dev/full: open works, every write fails (ENOSPC), as a full disk mid-flight."""
    reports = []

    async def body():
        rec = TlogRecorder(TlogSpec("/dev/full", on_error=reports.append), lambda: 0.0, threaded=threaded)
        rec.start()
        for i in range(3):
            rec.record(0.01 * i, frame())
            rec.flush()
            await asyncio.sleep(0.05)  # the writer thread fails; its report comes back on the loop
        rec.record(1.0, frame())  # after the failure: dropped, not an error again
        rec.flush()
        await rec.close()
        return rec

    rec = asyncio.run(body())
    assert len(reports) == 1, reports
    assert "/dev/full" in reports[0] and "recording of the MAVLink link stopped" in reports[0]
    assert rec.stopped and rec.error == reports[0]


def test_the_switch_is_validated():
    assert parse_settings({}).tlog is True
    assert parse_settings({"link": {"tlog": False}}).tlog is False
    with pytest.raises(ConfigError, match=r"vehicle.toml: link.tlog: must be true or false, got 'no'"):
        parse_settings({"link": {"tlog": "no"}})


def test_tlog_named_beside_the_flight_log():
    assert str(tlog_path("flightlogs/sim-20261215-153000.gslog", "D1")) == "flightlogs/sim-20261215-153000.D1.tlog"
    assert tlog_path("x/run.gslog", "drone 2/a").name == "run.drone_2_a.tlog"


# --------------------------------------------------------------------------- a real transport


async def _autopilot(reader: asyncio.StreamReader, writer: asyncio.StreamWriter, got: list) -> None:
    """A minimal autopilot on 127.0.0.1: HEARTBEATs of system 1 every 50 ms; keeps what it hears."""
    codec = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    parser = mavlink.MAVLink(None)

    async def listen():
        while data := await reader.read(4096):
            got.extend(parser.parse_buffer(data) or [])

    task = asyncio.get_running_loop().create_task(listen())
    try:
        while True:
            writer.write(mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 3, 3).pack(codec))
            await writer.drain()
            await asyncio.sleep(0.05)
    except (ConnectionError, asyncio.CancelledError):
        pass
    finally:
        task.cancel()
        writer.close()


def test_a_threaded_transport_records_both_ways_on_its_anchor(tmp_path):
    """A real loop: reader and writer threads, the recorder's own thread. The received
    heartbeats' stamps are their events' loop times on the given anchor, exactly."""
    path = tmp_path / "link.tlog"
    got: list = []

    async def body():
        server = await asyncio.start_server(lambda r, w: _autopilot(r, w, got), "127.0.0.1", 0)
        port = server.sockets[0].getsockname()[1]
        loop = asyncio.get_running_loop()
        anchor = (1_800_000_000.0, loop.time())
        transport = await Transport.open(f"tcp:127.0.0.1:{port}", tlog=TlogSpec(path, *anchor))
        assert transport._reader is not None and transport.tlog.threaded
        heard = []
        transport.subscribe(None, lambda ev: heard.append(ev) if type(ev).__name__ == "Heartbeat" else None)
        while len(heard) < 3:
            await asyncio.sleep(0.01)
        transport.send(mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0), 1)
        while not any(m.get_type() == "COMMAND_LONG" for m in got):
            await asyncio.sleep(0.01)
        await transport.close()
        server.close()
        await server.wait_closed()
        return anchor, heard

    (wall0, mono0), heard = asyncio.run(asyncio.wait_for(body(), 20.0))
    msgs = read_tlog(path)
    assert not [m for m in msgs if m.get_type() == "BAD_DATA"]
    ours = [m for m in msgs if m.get_srcSystem() == 255]
    theirs = [m for m in msgs if m.get_srcSystem() == 1]
    assert {m.get_type() for m in ours} >= {"HEARTBEAT", "COMMAND_LONG"}  # what we sent
    assert [m.get_type() for m in theirs][:3] == ["HEARTBEAT"] * 3  # what the vehicle sent
    for ev, m in zip(heard[:3], theirs[:3]):
        assert m._timestamp == pytest.approx(wall0 + (ev.t - mono0), abs=4e-6)
    # what went out is what the autopilot got, byte for byte
    sent = [m for m in ours if m.get_type() == "COMMAND_LONG"]
    assert bytes(sent[0].get_msgbuf()) == bytes([x for x in got if x.get_type() == "COMMAND_LONG"][0].get_msgbuf())


# --------------------------------------------------------------------------- a flight


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tlog-flight")
    log = folder / "sim-20261215-153000.gslog"
    out = run_virtual(run_lockstep("paper-1", script=SCRIPT, log_path=log))
    return log, out


def test_a_lockstep_flight_records_the_link_on_the_flight_logs_time(flight):
    log, out = flight
    assert all(r["ok"] for r in out["replies"]), out["replies"]
    path = log.with_name("sim-20261215-153000.D1.tlog")
    assert path.is_file()
    records = read_log(log).records
    (where,) = [r for r in records if r["kind"] == "tlog"]
    assert where["drone"] == "D1" and where["path"] == path.name
    header = records[0]
    assert header["kind"] == "header" and where["t0"] == header["t"]

    msgs = read_tlog(path)
    assert not [m for m in msgs if m.get_type() == "BAD_DATA"]
    stamps = [m._timestamp for m in msgs]
    assert stamps == sorted(stamps)  # one loop, one clock: in order

    sat = [m for m in msgs if m.get_type() == "SET_ATTITUDE_TARGET" and m.get_srcSystem() == 255]
    beats = [m for m in msgs if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1]
    assert len(sat) > 100 and len(beats) >= 5
    rate = (len(sat) - 1) / (sat[-1]._timestamp - sat[0]._timestamp)
    assert 45 < rate < 55, rate  # the 50 Hz stream
    gaps = [b._timestamp - a._timestamp for a, b in zip(beats, beats[1:])]
    assert all(0.9 < g < 1.1 for g in gaps), gaps  # the autopilot's 1 Hz heartbeat

    # take-off's first setpoint (the stream idles while arming) is sent in the first tick
    # with a command; the first one flown, in the first "flying" tick; and so on, tick for
    # tick (the stream's one extra setpoint is its hold at the end)
    ticks = [r for r in records if r["kind"] == "tick" and r["drone"] == "D1" and r["command"] is not None]
    assert ticks[0]["phase"] == "arming"
    assert abs(sat[0]._timestamp - tlog_time(where, ticks[0]["t"])) < TICK
    k = next(i for i, r in enumerate(ticks) if r["phase"] == "flying")
    assert abs(sat[k]._timestamp - tlog_time(where, ticks[k]["t"])) < TICK
    assert 0 <= len(sat) - len(ticks) <= 2
    worst = max(abs(m._timestamp - tlog_time(where, r["t"])) for m, r in zip(sat, ticks))
    assert worst < TICK, worst
    # the take-off's reply comes after the arming, while the setpoints already flow
    takeoff = next(r for r in records if r["kind"] == "operator" and r["line"] == "takeoff")
    assert sat[0]._timestamp < tlog_time(where, takeoff["t"]) <= sat[k]._timestamp + TICK
    # virtual time: the recording spans the flight's virtual seconds, not the CPU's
    last_t = max(r["t"] for r in records if r["kind"] == "tick")
    assert abs(stamps[-1] - tlog_time(where, last_t)) < 0.5


def test_report_says_where_the_tlog_is(flight, capsys):
    log, _ = flight
    assert main(["report", str(log), "--out", str(log.parent / "fig")]) == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if "MAVLink recording" in ln]
    assert lines == [f"D1: MAVLink recording {log.with_name('sim-20261215-153000.D1.tlog')} "
                     "(opens in MAVExplorer, QGroundControl, mavlogdump.py)"]


def test_tlog_false_records_nothing_and_report_says_so(tmp_path, capsys):
    (tmp_path / "vehicle.toml").write_text("[link]\ntlog = false\n")
    log = tmp_path / "off.gslog"
    out = run_virtual(run_lockstep("paper-1", script="takeoff\nwait 1s\nland\nwait 2s\n", log_path=log,
                                   config_dir=str(tmp_path)))
    assert all(r["ok"] for r in out["replies"]), out["replies"]
    assert not list(tmp_path.glob("*.tlog"))
    records = read_log(log).records
    assert not [r for r in records if r["kind"] == "tlog"]
    assert tlogs_of(records, log) == []
    assert main(["report", str(log), "--out", str(tmp_path / "fig")]) == 0
    assert "no MAVLink recording (.tlog) for this log" in capsys.readouterr().out


def test_a_tlog_that_cannot_be_written_is_reported_once_and_the_flight_goes_on(tmp_path, capsys):
    """Where the .tlog should go there is a folder (a read-only folder does not stop root,
    this does): opening it fails; the flight flies its whole script all the same."""
    log = tmp_path / "ro.gslog"
    log.with_name("ro.D1.tlog").mkdir()
    out = run_virtual(run_lockstep("paper-1", script="takeoff\nwait 1s\nland\nwait 2s\n", log_path=log))
    assert [r["ok"] for r in out["replies"]] == [True, True], out["replies"]
    records = read_log(log).records
    errors = [r for r in records if r["kind"] == "event" and r["message"].startswith("tlog ")]
    assert len(errors) == 1 and errors[0]["drone"] == "D1" and errors[0]["level"] == "error"
    assert "recording of the MAVLink link stopped (the flight goes on)" in errors[0]["message"]
    ticks = [r for r in records if r["kind"] == "tick" and r["command"] is not None]
    assert len(ticks) > 50  # it flew
    assert main(["report", str(log), "--out", str(tmp_path / "fig")]) == 0
    line = [ln for ln in capsys.readouterr().out.splitlines() if "MAVLink recording" in ln]
    assert len(line) == 1 and "not written" in line[0]
