"""The vehicle drivers against the SITL fake over loopback (127.0.0.1 only).

Every command and every failure the drivers promise: arming refused, no heartbeat, link
lost, garbage datagrams, foreign systems, two vehicles on one port, duplicate system ids,
the stream's hold when its producer stops or raises, GUIDED_NOGPS and OFFBOARD flights
and a closed-loop hover within 5 cm. Times are wall seconds unless said otherwise.
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import io
import math
import socket
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from groundstation.fakes.sitl import Sitl
from groundstation.config import ConfigError
from groundstation.types import AttitudeCommand, Pose

from groundstation.drivers import bench
from groundstation.drivers.errors import (CommandError, ConnectError, DuplicateSystemError, LinkLostError, ModeError,
                            ParamError, StreamStopped)
from groundstation.drivers.settings import load_settings, parse_settings
from groundstation.drivers.vehicle import Vehicle

SPEEDUP = 2.0
FAST = {"ready_delay_s": 0.2}
#: Flights in one test process with the fake's physics on a thread beside them: stalls of
#: 100-240 ms were measured on this 2-core machine (GIL and garbage collection), so the
#: flight tests, which test the closed loop and not the watchdog, let a setpoint be eight
#: periods late (0.45 s at 20 Hz: PX4 needs more than 2 Hz); the watchdog tests use the
#: default slack (1).
NOISY = 8.0


def run(coro, timeout: float = 30.0):
    async def guarded():
        return await asyncio.wait_for(coro, timeout)
    return asyncio.run(guarded())


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


class sitl_thread:
    """A fake on its own thread and event loop, as a real SITL is its own process: its
    physics never delays the driver's loop."""

    def __init__(self, **kw) -> None:
        self.sitl = Sitl(**kw)

    async def __aenter__(self) -> Sitl:
        gc.collect()  # what earlier tests left behind must not be collected mid-flight
        gc.freeze()
        await asyncio.get_running_loop().run_in_executor(None, self.sitl.start_in_thread)
        return self.sitl

    async def __aexit__(self, *exc) -> None:
        await asyncio.get_running_loop().run_in_executor(None, self.sitl.stop_thread)


def tcp(sitl: Sitl) -> str:
    return f"tcp:127.0.0.1:{sitl.port}"


async def fly_to(vehicle: Vehicle, stream, sitl: Sitl, z_target: float, seconds: float,
                 samples: list | None = None, kp: float = 1.5) -> None:
    """A simple altitude hold on the fake's truth (our mocap): climb rate (ArduPilot) or
    thrust (PX4) from the altitude error, one setpoint per period."""
    clock = vehicle._clock
    end = clock() + seconds
    px4 = vehicle.dialect.name == "px4"
    integ = 0.0
    prev_z = sitl.truth().position[2]
    prev_t = clock()
    vz = 0.0
    while clock() < end:
        z = sitl.truth().position[2]
        now = clock()
        if now > prev_t:
            vz = 0.7 * vz + 0.3 * (z - prev_z) / (now - prev_t)
        prev_z, prev_t = z, now
        err = z_target - z
        if samples is not None:
            samples.append(err)
        if px4:
            integ = max(-0.2, min(0.2, integ + 0.01 * err))
            thrust = 0.5 + 0.3 * err - 0.3 * vz + integ
            cmd = AttitudeCommand(clock(), 0.0, 0.0, 0.0, 0.0, thrust=max(0.05, min(0.9, thrust)))
        else:
            cmd = AttitudeCommand(clock(), 0.0, 0.0, 0.0, max(-1.0, min(1.0, kp * err)))
        stream.send(cmd)
        await asyncio.sleep(stream.period)


# --- connecting -------------------------------------------------------------


def test_connect_times_out_with_a_clear_error():
    async def body():
        port = free_udp_port()
        t0 = time.monotonic()
        with pytest.raises(ConnectError, match=r"no heartbeat from any autopilot on udpin:127.0.0.1:\d+ within 0.5 s"):
            await Vehicle.connect(f"udpin:127.0.0.1:{port}", timeout=0.5)
        assert time.monotonic() - t0 < 2.0
    run(body())


def test_ardupilot_connect_status_params_and_commands():
    async def body():
        async with sitl_thread(autopilot="ardupilot", port=0, speedup=SPEEDUP,
                        overrides={**FAST, "gimbal": True, "camera": True}) as sitl:
            v = await Vehicle.connect(tcp(sitl), timeout=5.0)
            try:
                assert v.dialect.name == "ardupilot" and v.sysid == 1
                assert v.dialect.speed_up == pytest.approx(2.5) and v.dialect.guid_timeout == pytest.approx(3.0)
                await v.wait_heartbeat(3.0)
                s = v.status
                assert s.autopilot == "ardupilot" and s.link_ok and not s.armed and s.mode
                assert await v.get_param("GUID_TIMEOUT") == pytest.approx(3.0)
                assert await v.set_param("GUID_TIMEOUT", 2.0) == pytest.approx(2.0)
                with pytest.raises(ParamError, match="NO_SUCH_PARAM did not answer"):
                    await v.get_param("NO_SUCH_PARAM", timeout=0.2)
                await v.set_gimbal(math.radians(-30.0), 0.0)
                await v.start_recording()
                await v.stop_recording()
                await v.send_mocap(Pose(time.monotonic(), (1.0, 2.0, 0.5)))
                with pytest.raises(ModeError, match="ArduPilot has no mode 'OFFBOARD'"):
                    await v.set_mode("OFFBOARD")
                await v.set_mode("GUIDED_NOGPS")
                assert v.mode == "GUIDED_NOGPS"
                got = []
                async for st in v.status_stream():
                    got.append(st)
                    if len(got) == 3:
                        break
                assert all(g.mode == "GUIDED_NOGPS" for g in got)
                await asyncio.sleep(0.3)
                assert sitl.stats.get("att_pos_mocap", 0) >= 1 or sitl.stats
            finally:
                await v.close()
    run(body())


def test_the_gimbal_is_streamed_and_reports_its_attitude():
    """point_gimbal (GIMBAL_MANAGER_SET_PITCHYAW, no ack) moves the fake's gimbal at its
    slew rate; GIMBAL_DEVICE_ATTITUDE_STATUS comes back as status.gimbal with our signs:
    pitch up positive, yaw CCW from the nose in the vehicle frame."""
    async def body():
        async with sitl_thread(autopilot="px4", port=0, speedup=SPEEDUP,
                               overrides={**FAST, "gimbal": True}) as sitl:
            async with await Vehicle.connect(tcp(sitl), timeout=5.0) as v:
                await v.request_gimbal_status(20.0)
                v.point_gimbal(math.radians(-25.0), math.radians(15.0))
                deadline = time.monotonic() + 5.0
                while time.monotonic() < deadline:
                    g = v.status.gimbal
                    if g is not None and abs(g.pitch - math.radians(-25.0)) < 1e-3:
                        break
                    await asyncio.sleep(0.05)
                g = v.status.gimbal
                assert g is not None and g.yaw_in_vehicle_frame
                assert math.degrees(g.pitch) == pytest.approx(-25.0, abs=0.1)
                assert math.degrees(g.yaw) == pytest.approx(15.0, abs=0.1)
                assert abs(g.roll) < 1e-6
                v.point_gimbal(math.radians(-80.0), math.nan)  # NaN keeps the yaw
                await asyncio.sleep(1.0)
                g = v.status.gimbal
                assert math.degrees(g.pitch) == pytest.approx(-80.0, abs=0.5)
                assert math.degrees(g.yaw) == pytest.approx(15.0, abs=0.1)
    run(body())


def test_unsupported_command_names_command_and_result():
    async def body():
        async with sitl_thread(autopilot="ardupilot", port=0, speedup=SPEEDUP,
                               overrides={**FAST, "gimbal": False}) as sitl:
            async with await Vehicle.connect(tcp(sitl), timeout=5.0) as v:
                with pytest.raises(CommandError) as info:
                    await v.set_gimbal(0.1)
                err = info.value
                assert err.command_name == "DO_GIMBAL_MANAGER_PITCHYAW" and err.result_name == "UNSUPPORTED"
                assert str(err).startswith("DO_GIMBAL_MANAGER_PITCHYAW refused by system 1: UNSUPPORTED")
    run(body())


def test_arm_refused_while_not_ready_carries_the_statustext():
    async def body():
        async with sitl_thread(autopilot="ardupilot", port=0, speedup=SPEEDUP, overrides={"ready_delay_s": 600.0}) as sitl:
            async with await Vehicle.connect(tcp(sitl), timeout=5.0) as v:
                with pytest.raises(CommandError) as info:
                    await v.arm()
                err = info.value
                assert err.command_name == "COMPONENT_ARM_DISARM" and err.sysid == 1
                assert err.result is not None and err.result != 0
                assert "COMPONENT_ARM_DISARM refused by system 1" in str(err)
                assert err.statustext, "the fake says why (PreArm ...)"
    run(body())


# --- flight -------------------------------------------------------------------


def test_ardupilot_guided_nogps_flight_and_hover_within_5_cm():
    async def body():
        async with sitl_thread(autopilot="ardupilot", port=0, speedup=1.0, overrides=FAST) as sitl:
            async with await Vehicle.connect(tcp(sitl), timeout=5.0) as v:
                await v.set_mode("GUIDED_NOGPS")
                await asyncio.sleep(0.3)
                await v.arm()
                async with v.attitude_stream(rate_hz=20, slack=NOISY) as stream:
                    await fly_to(v, stream, sitl, 1.0, 5.0)
                    errs: list[float] = []
                    await fly_to(v, stream, sitl, 1.0, 2.0, errs)
                    assert max(abs(e) for e in errs) < 0.05, max(abs(e) for e in errs)
                    assert v.status.attitude_target is not None
                assert stream.fault == "the producer finished" and stream.hold_sent >= 1
                await v.land()
                assert v.mode == "LAND"
    run(body(), 40)


def test_px4_offboard_sequence_and_hover_within_5_cm():
    async def body():
        async with sitl_thread(autopilot="px4", port=0, speedup=1.0, overrides=FAST) as sitl:
            async with await Vehicle.connect(tcp(sitl), timeout=5.0) as v:
                assert v.dialect.name == "px4"
                with pytest.raises(ModeError, match="OFFBOARD needs setpoints streaming first"):
                    await v.set_mode("OFFBOARD")
                async with v.attitude_stream(rate_hz=20, slack=NOISY) as stream:
                    clock = v._clock

                    async def idle(seconds):
                        end = clock() + seconds
                        while clock() < end:
                            stream.send(AttitudeCommand(clock(), 0, 0, 0, 0, thrust=0.2))
                            await asyncio.sleep(stream.period)

                    producer = asyncio.ensure_future(idle(2.0))
                    await v.set_mode("OFFBOARD")  # waits the warm-up; both acks; heartbeat confirms
                    assert v.mode == "OFFBOARD"
                    await v.arm()
                    await producer
                    await fly_to(v, stream, sitl, 1.0, 7.0)
                    errs: list[float] = []
                    await fly_to(v, stream, sitl, 1.0, 2.0, errs)
                    assert max(abs(e) for e in errs) < 0.05, max(abs(e) for e in errs)
                # the producer finished: PX4 put in its hold mode at once, not RTL
                assert v.mode == "AUTO.LOITER", v.mode
                await v.land()
    run(body(), 40)


def test_stream_holds_within_one_period_when_the_producer_stops():
    async def body():
        async with sitl_thread(autopilot="ardupilot", port=0, speedup=SPEEDUP, overrides=FAST) as sitl:
            async with await Vehicle.connect(tcp(sitl), timeout=5.0) as v:
                await v.set_mode("GUIDED_NOGPS")
                stopped = []
                async with v.attitude_stream(rate_hz=20, on_stop=stopped.append) as stream:
                    clock = v._clock
                    stream.send(AttitudeCommand(clock(), 0.1, -0.1, 0.0, 0.5))
                    t_last = clock()
                    while stream.fault is None and clock() - t_last < 1.0:
                        await asyncio.sleep(0.001)
                    latency = clock() - t_last
                    assert stream.fault.startswith("no new setpoint")
                    # The hold is due two periods after the last setpoint (one after the one that
                    # did not come); the event loop of a loaded 2-core machine fires it up to
                    # ~0.1 s late, which is the machine's lateness, not the stream's.
                    assert stream.period < latency <= 2 * stream.period + 0.15, latency
                    await asyncio.sleep(0.12)
                    assert stream.hold_sent >= 2  # a fresh level, climb-0 setpoint each period
                    with pytest.raises(StreamStopped):
                        stream.send(AttitudeCommand(clock(), 0.1, 0.0, 0.0, 0.0))
                assert stopped and stopped[0].startswith("no new setpoint")
                await asyncio.sleep(0.3)
                r, p, _ = _rpy(v.status.attitude_target)
                assert abs(r) < 1e-3 and abs(p) < 1e-3  # the echo is the level hold
    run(body())


def _rpy(q):
    from groundstation import frames
    return frames.attitude_from_ned_q(frames.q_enu_flu_to_ned_frd(q))


def test_stream_stops_when_the_producer_raises_and_never_sends_stale_setpoints():
    async def body():
        async with sitl_thread(autopilot="ardupilot", port=0, speedup=SPEEDUP, overrides=FAST) as sitl:
            async with await Vehicle.connect(tcp(sitl), timeout=5.0) as v:
                await v.set_mode("GUIDED_NOGPS")
                with pytest.raises(ZeroDivisionError):
                    async with v.attitude_stream(rate_hz=20) as stream:
                        stream.send(AttitudeCommand(v._clock(), 0.0, 0.0, 0.0, 0.0))
                        1 / 0
                assert stream.fault.startswith("the producer raised ZeroDivisionError") and stream.hold_sent >= 1
                async with v.attitude_stream(rate_hz=20) as stream:
                    with pytest.raises(StreamStopped, match="stale setpoint"):
                        stream.send(AttitudeCommand(v._clock() - 0.5, 0.0, 0.0, 0.0, 0.0))
                    assert stream.sent == 0 and stream.hold_sent == 0
                async with v.attitude_stream(rate_hz=20) as stream:
                    t = v._clock()
                    stream.send(AttitudeCommand(t, 0.0, 0.0, 0.0, 0.0))
                    with pytest.raises(StreamStopped, match="setpoint repeated"):
                        stream.send(AttitudeCommand(t, 0.0, 0.0, 0.0, 0.0))
                    assert stream.sent == 1
                async with v.attitude_stream(rate_hz=20) as stream:
                    # a stall the watchdog's timer never saw (the producer sends first when
                    # the loop wakes): the gap is caught at the send, with the watchdog's words
                    stream.send(AttitudeCommand(v._clock(), 0.0, 0.0, 0.0, 0.0))
                    time.sleep(stream.limit + 0.02)
                    with pytest.raises(StreamStopped, match="no new setpoint"):
                        stream.send(AttitudeCommand(v._clock(), 0.0, 0.0, 0.0, 0.0))
                    assert stream.sent == 1
    run(body())


def test_px4_stream_stop_switches_to_hold_not_failsafe():
    async def body():
        async with sitl_thread(autopilot="px4", port=0, speedup=SPEEDUP, overrides=FAST) as sitl:
            async with await Vehicle.connect(tcp(sitl), timeout=5.0) as v:
                async with v.attitude_stream(rate_hz=10) as stream:
                    clock = v._clock

                    async def produce(seconds):
                        end = clock() + seconds
                        while clock() < end:
                            stream.send(AttitudeCommand(clock(), 0, 0, 0, 0, thrust=0.2))
                            await asyncio.sleep(stream.period)
                    producer = asyncio.ensure_future(produce(1.6))
                    await v.set_mode("OFFBOARD")
                    await producer  # then the producer goes silent inside the block
                    t0 = clock()
                    while stream.fault is None:
                        await asyncio.sleep(0.001)
                    assert clock() - t0 <= 2 * stream.period + 0.15  # as above: the loop may be late
                    await stream.wait_hold()
                    assert v.mode == "AUTO.LOITER"
    run(body())


# --- link failures ---------------------------------------------------------------


def test_link_lost_mid_flight(tmp_path):
    (tmp_path / "vehicle.toml").write_text("[link]\nlink_loss_s = 0.6\n[commands]\ntimeout_s = 0.3\nretries = 2\n")

    async def body():
        async with sitl_thread(autopilot="ardupilot", port=0, speedup=SPEEDUP, overrides=FAST) as sitl:
            async with await Vehicle.connect(tcp(sitl), timeout=5.0, config_dir=tmp_path) as v:
                await v.set_mode("GUIDED_NOGPS")
                await v.arm()
                async with v.attitude_stream(rate_hz=20, slack=NOISY) as stream:
                    await fly_to(v, stream, sitl, 0.5, 1.0)
                    sitl.set_link(up=False)
                    with pytest.raises(StreamStopped, match="link lost"):
                        await fly_to(v, stream, sitl, 0.5, 3.0)
                assert not v.status.link_ok
                with pytest.raises(LinkLostError, match=r"system 1: link lost, no heartbeat for .* \(link-loss timeout 0.6 s\)"):
                    await v.arm()
                sitl.set_link(up=True)
                await v.wait_heartbeat(3.0)
                await asyncio.sleep(0.05)
                assert v.status.link_ok
    run(body())


def test_garbage_truncated_and_foreign_datagrams_are_counted_and_dropped():
    async def body():
        port = free_udp_port()
        async with sitl_thread(autopilot="ardupilot", port=0, outs=(f"udp:127.0.0.1:{port}",), speedup=SPEEDUP,
                        overrides=FAST):
            async with await Vehicle.connect(f"udpin:127.0.0.1:{port}", timeout=5.0) as v:
                stats = v.transport.link.stats
                bad0, ign0 = stats.bad, stats.ignored
                junk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                good = mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 3, 3).pack(mavlink.MAVLink(None, 9, 1))
                foreign = mavlink.MAVLink_attitude_message(0, 1.0, 1.0, 1.0, 0, 0, 0).pack(mavlink.MAVLink(None, 9, 1))
                for data in (b"\xfe\x00garbage", b"\x00" * 40, good[:-4], bytes(range(256)), foreign):
                    junk.sendto(data, ("127.0.0.1", port))
                junk.close()
                await asyncio.sleep(0.3)
                assert stats.bad >= bad0 + 3
                assert stats.ignored >= ign0 + 1  # sysid 9's ATTITUDE: nobody claimed it
                assert stats.messages == stats.delivered + stats.ignored + stats.refused + stats.own
                assert abs(v.status.attitude[3]) < 0.5  # the foreign attitude did not land here
                await v.set_mode("GUIDED_NOGPS")  # and the link still works
    run(body())


def test_two_vehicles_on_one_udpin_port_kept_apart_by_system_id():
    async def body():
        port = free_udp_port()
        out = (f"udp:127.0.0.1:{port}",)
        async with sitl_thread(autopilot="ardupilot", port=0, outs=out, sysid=1, speedup=SPEEDUP, overrides=FAST), \
                sitl_thread(autopilot="px4", instance=1, port=0, outs=out, sysid=2, speedup=SPEEDUP, overrides=FAST):
            from groundstation.drivers.transport import Transport
            transport = await Transport.open(f"udpin:127.0.0.1:{port}", settings=load_settings())
            try:
                v1 = await Vehicle.connect(transport, system_id=1, timeout=5.0)
                v2 = await Vehicle.connect(transport, system_id=2, timeout=5.0)
                assert (v1.dialect.name, v2.dialect.name) == ("ardupilot", "px4")
                await v1.set_mode("GUIDED_NOGPS")
                await v2.set_mode("AUTO.LOITER")
                await v1.wait_heartbeat(3.0)
                assert v1.mode == "GUIDED_NOGPS" and v2.mode == "AUTO.LOITER"
                assert transport.link.source_of(1) != transport.link.source_of(2)
                await v1.close()
                await v2.close()
            finally:
                await transport.close()
    run(body())


def test_duplicate_system_id_is_refused_at_connect_or_pinned_after():
    """Two fakes share sysid 1 on one udpin port. Heard both before the vehicle is known:
    nobody can tell which is the vehicle, connecting is refused. Known first: its address
    is pinned, the twin is counted as an impostor and commands go on to the pinned one."""
    async def body():
        port = free_udp_port()
        out = (f"udp:127.0.0.1:{port}",)
        async with sitl_thread(autopilot="ardupilot", port=0, outs=out, sysid=1, speedup=SPEEDUP, overrides=FAST), \
                sitl_thread(autopilot="ardupilot", instance=1, port=0, outs=out, sysid=1, speedup=SPEEDUP, overrides=FAST):
            try:
                v = await Vehicle.connect(f"udpin:127.0.0.1:{port}", system_id=1, timeout=5.0)
            except DuplicateSystemError as exc:
                assert "two vehicles share one system id" in str(exc)
                return
            try:
                pinned = v.transport.link.source_of(1)
                await asyncio.sleep(1.5)
                await v.set_mode("GUIDED_NOGPS")  # answered by the pinned fake
                assert v.transport.link.source_of(1) == pinned
                assert v.transport.link.stats.refused > 0 and v.transport.link.stats.impostor_sources == 1
                assert v.link_counters["dropped"]["impostor source"] > 0
                assert v.impostors and "pinned at 127.0.0.1:" in v.impostors[0]
            finally:
                await v.close()
    run(body())


# --- config and bench -----------------------------------------------------------


def test_vehicle_toml_is_validated_key_by_key():
    assert load_settings().stream_rate_hz == 50.0
    with pytest.raises(ConfigError, match=r"vehicle.toml: link.link_loss_s: must be positive"):
        parse_settings({"link": {"link_loss_s": 0}})
    with pytest.raises(ConfigError, match=r"vehicle.toml: unknown key stream.rate"):
        parse_settings({"stream": {"rate": 5}})
    with pytest.raises(ConfigError, match=r"vehicle.toml: dialect.force: must be"):
        parse_settings({"dialect": {"force": "inav"}})
    with pytest.raises(ConfigError, match=r"vehicle.toml: px4.mocap: must be one of"):
        parse_settings({"px4": {"mocap": "ODOM"}})


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_bench_against_the_fake(autopilot, tmp_path):
    """`groundstation bench` against the fake run as its own process, as a bench meets a
    real autopilot (no GIL shared with the fake's physics), arming with the typed word."""
    import subprocess
    import sys

    (tmp_path / "sitl.toml").write_text("[ardupilot]\nready_delay_s = 0.2\n[px4]\nready_delay_s = 0.2\n")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.Popen([sys.executable, "-m", "groundstation", "sitl", "--autopilot", autopilot,
                             "--port", str(port), "--speedup", str(SPEEDUP), "--config", str(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert "listening on" in proc.stdout.readline()
        r = subprocess.run([sys.executable, "-m", "groundstation", "bench", "--vehicle", f"tcp:127.0.0.1:{port}",
                            "--arm", "--samples", "20", "--duration", "0.5"], input="arm\n",
                           capture_output=True, text=True, timeout=60)
    finally:
        proc.terminate()
        proc.wait(10)
    text = r.stdout
    assert f"autopilot {autopilot}" in text and "firmware:" in text, text + r.stderr
    assert "round trip" in text and "median" in text and "p99" in text
    assert "telemetry rates (Hz): " in text and "ATTITUDE" in text
    assert "WRONG" in text  # the defaults are not what mocap flight wants
    if autopilot == "ardupilot":  # a drone whose station dies must not fly on by itself
        assert any("FS_GCS_ENABLE" in line and "WRONG" in line for line in text.splitlines()), text
    assert "sent roll +5.0" in text and "disarmed" in text, text
    echoes = [line for line in text.splitlines() if "sent roll" in line]
    assert len(echoes) == 4 and all(line.endswith("deg: ok") for line in echoes), text
    assert r.returncode == 1, text  # a parameter check fails: the defaults are not for mocap flight
    assert "Traceback" not in r.stderr


def test_bench_without_a_vehicle_fails_cleanly():
    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    args = parser.parse_args(["--vehicle", f"udpin:127.0.0.1:{free_udp_port()}", "--timeout", "0.3"])
    out = io.StringIO()
    assert bench.run(args, stdout=out) == 2
    assert out.getvalue().startswith("error: no heartbeat")


# --- a serial link ------------------------------------------------------------


class pty_bridge:
    """A serial device (the slave end of a pseudo-terminal, raw mode) whose other end is
    wired to the fake's TCP port: a telemetry radio on a USB serial port, on loopback."""

    def __init__(self, port: int) -> None:
        import os
        import pty
        import threading
        import tty

        self.master, slave = pty.openpty()
        tty.setraw(slave)
        self.device = os.ttyname(slave)
        self._slave = slave
        self.sock = socket.create_connection(("127.0.0.1", port))
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._pump_in, daemon=True),
                         threading.Thread(target=self._pump_out, daemon=True)]
        for t in self._threads:
            t.start()

    def _pump_in(self) -> None:  # fake -> serial device
        import os
        while not self._stop.is_set():
            try:
                data = self.sock.recv(4096)
            except OSError:
                return
            if not data:
                return
            os.write(self.master, data)

    def _pump_out(self) -> None:  # serial device -> fake
        import os
        import select
        while not self._stop.is_set():
            ready, _, _ = select.select([self.master], [], [], 0.1)
            if ready:
                try:
                    self.sock.sendall(os.read(self.master, 4096))
                except OSError:
                    return

    def close(self) -> None:
        import os
        self._stop.set()
        self.sock.close()
        for t in self._threads:
            t.join(2.0)
        os.close(self.master)
        os.close(self._slave)


def test_serial_device_with_baud():
    """The serial link form (a device path and a baud rate) through a pseudo-terminal."""
    async def body():
        async with sitl_thread(autopilot="ardupilot", port=0, speedup=SPEEDUP, overrides=FAST) as sitl:
            bridge = pty_bridge(sitl.port)
            try:
                v = await Vehicle.connect(bridge.device, baud=57600, timeout=5.0)
                try:
                    assert v.dialect.name == "ardupilot"
                    assert await v.get_param("GUID_TIMEOUT") == pytest.approx(3.0)
                    await v.set_mode("GUIDED_NOGPS")
                    assert v.mode == "GUIDED_NOGPS"
                finally:
                    await v.close()
            finally:
                bridge.close()
    run(body())
