"""The SITL fake over real sockets on 127.0.0.1, talked to as any ground control station
would: plain pymavlink (``mavutil.mavlink_connection``), no project code but the fake."""

import asyncio
import math
import os
import random
import signal
import socket
import subprocess
import sys
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav2

from groundstation.fakes.sitl import Sitl

PREARM = 0x10000000


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def ardupilot():
    sitl = Sitl(autopilot="ardupilot", port=0, speedup=10.0, overrides={"ready_delay_s": 2.0})
    sitl.start_in_thread()
    yield sitl
    sitl.stop_thread()


class Gcs:
    """A pymavlink connection plus the latest message of each type."""

    def __init__(self, url: str):
        self.m = mavutil.mavlink_connection(url, source_system=255, source_component=190)
        self.last: dict = {}
        self.texts: list[str] = []
        self.acks: list = []

    def pump(self, seconds: float, every=None, period=0.02):
        end = time.monotonic() + seconds
        next_send = 0.0
        while time.monotonic() < end:
            if every is not None and time.monotonic() >= next_send:
                every()
                next_send = time.monotonic() + period
            msg = self.m.recv_match(blocking=True, timeout=0.005)
            while msg is not None:
                kind = msg.get_type()
                self.last[kind] = msg
                if kind == "STATUSTEXT":
                    self.texts.append(msg.text)
                if kind == "COMMAND_ACK":
                    self.acks.append(msg)
                msg = self.m.recv_match(blocking=False)

    def wait(self, predicate, timeout: float, every=None, period=0.02):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.pump(0.05, every, period)
            if predicate():
                return True
        return False

    def command(self, cmd, *p, timeout=2.0, every=None):
        p = list(p) + [0.0] * (7 - len(p))
        self.acks.clear()
        self.m.mav.command_long_send(self.m.target_system, self.m.target_component, cmd, 0, *p)
        assert self.wait(lambda: any(a.command == cmd for a in self.acks), timeout, every), f"no ack for {cmd}"
        return [a.result for a in self.acks if a.command == cmd]

    def interval(self, msg_id, hz):
        return self.command(511, msg_id, 1e6 / hz)

    def attitude_target(self, roll, pitch, yaw, thrust):
        # what a GCS computes with pymavlink alone: Euler (NED/FRD) to quaternion
        from pymavlink.quaternion import QuaternionBase
        q = QuaternionBase([roll, pitch, yaw]).q
        self.m.mav.set_attitude_target_send(0, self.m.target_system, self.m.target_component, 7,
                                            [float(c) for c in q], 0, 0, 0, thrust)


def test_ardupilot_as_any_gcs_sees_it(ardupilot):
    g = Gcs(f"tcp:127.0.0.1:{ardupilot.port}")
    hb = g.m.wait_heartbeat(timeout=5)
    assert (hb.type, hb.autopilot, hb.custom_mode) == (2, 3, 0)
    assert g.m.target_system == 1
    g.m.target_component = 1
    for msg_id in (30, 32, 1, 245):  # ATTITUDE, LOCAL_POSITION_NED, SYS_STATUS, EXTENDED_SYS_STATE
        assert g.interval(msg_id, 20) == [0]
    assert g.wait(lambda: "SYS_STATUS" in g.last and g.last["SYS_STATUS"].onboard_control_sensors_health & PREARM, 5)
    assert g.command(176, 1, 20) == [0]
    assert g.command(400, 1) == [0]
    assert g.wait(lambda: g.last["HEARTBEAT"].custom_mode == 20 and g.last["HEARTBEAT"].base_mode & 128, 3)
    assert g.last["EXTENDED_SYS_STATE"].landed_state == 1
    z0 = g.last["LOCAL_POSITION_NED"].z
    yaw = g.last["ATTITUDE"].yaw  # hold the present heading
    roll = math.radians(10.0)
    g.pump(1.0, lambda: g.attitude_target(roll, 0.0, yaw, 0.8), period=0.04)  # 10 s simulated
    att, lp = g.last["ATTITUDE"], g.last["LOCAL_POSITION_NED"]
    assert att.roll == pytest.approx(roll, abs=math.radians(1.0))
    assert att.yaw == pytest.approx(yaw, abs=math.radians(2.0))
    assert z0 - lp.z > 5.0  # NED: up is negative z; 0.8 climbs at 1.5 m/s
    assert lp.vy < -1.0 or lp.vy > 1.0 or abs(lp.vx) > 1.0  # rolled: it moves sideways
    assert g.last["EXTENDED_SYS_STATE"].landed_state == 2
    # ground truth agrees with what it reported
    truth = ardupilot.truth()
    assert truth.position[2] == pytest.approx(-lp.z, abs=1.0)
    assert ardupilot.stats["setpoints_accepted"] > 10
    g.m.close()


def test_px4_offboard_sequence_over_udp_out():
    port = free_udp_port()
    sitl = Sitl(autopilot="px4", port=0, outs=(f"udp:127.0.0.1:{port}",), speedup=5.0,
                overrides={"ready_delay_s": 1.0})
    sitl.start_in_thread()
    try:
        g = Gcs(f"udpin:127.0.0.1:{port}")
        hb = g.m.wait_heartbeat(timeout=5)
        assert (hb.type, hb.autopilot, hb.custom_mode) == (2, 12, 0x03040000)
        g.m.target_component = 1
        # PX4 streams by default
        assert g.wait(lambda: "SYS_STATUS" in g.last and g.last["SYS_STATUS"].onboard_control_sensors_health & PREARM, 5)
        yaw = g.last["ATTITUDE"].yaw
        stream = lambda: g.attitude_target(0.0, 0.0, yaw, 0.3)  # noqa: E731 - level at the present yaw
        g.pump(0.5, stream)  # 2.5 s simulated at 50 Hz wall (10 Hz simulated)
        results = g.command(176, 1, 6, 0, every=stream)
        g.pump(0.2, stream)
        results = [a.result for a in g.acks if a.command == 176]
        assert results == [0, 0]  # the mavlink module's ack, then the commander's
        assert (g.last["HEARTBEAT"].custom_mode >> 16) & 0xFF == 6 or \
            g.wait(lambda: (g.last["HEARTBEAT"].custom_mode >> 16) & 0xFF == 6, 2, stream)
        assert g.command(400, 1, every=stream) == [0]
        assert g.wait(lambda: "Takeoff detected" in g.texts, 3, lambda: g.attitude_target(0.0, 0.0, yaw, 0.7))
        # setpoints stop: failsafe to AUTO.LAND after COM_OF_LOSS_T (as recorded on PX4 SIH, no RC)
        assert g.wait(lambda: "Failsafe activated" in g.texts, 2)
        assert g.wait(lambda: g.last["HEARTBEAT"].custom_mode == 0x06040000
                      and g.last["HEARTBEAT"].system_status == 5, 2)
        # replies arrive on the out socket too: a truncated datagram is counted, not fatal
        bad = sitl.stats["bad_packets"]
        g.m.write(b"\xfd\x09\x00\x00")
        g.m.write(bytes(random.Random(1).getrandbits(8) for _ in range(64)))
        assert g.command(520) == [0]
        assert sitl.stats["bad_packets"] >= bad + 1
        g.m.close()
    finally:
        sitl.stop_thread()


def test_garbage_bytes_are_counted_and_dropped(ardupilot):
    g = Gcs(f"tcp:127.0.0.1:{ardupilot.port}")
    g.m.wait_heartbeat(timeout=5)
    g.m.target_component = 1
    rng = random.Random(7)
    g.m.write(bytes(rng.getrandbits(8) for _ in range(300)))
    g.m.write(b"\x00" * 300)  # whatever the junk started, this flushes it
    assert g.command(520, timeout=3) == [0]
    assert g.wait(lambda: "AUTOPILOT_VERSION" in g.last, 2)
    assert ardupilot.stats["bad_packets"] > 0
    g.m.close()


def test_another_system_id_is_ignored(ardupilot):
    g = Gcs(f"tcp:127.0.0.1:{ardupilot.port}")
    g.m.wait_heartbeat(timeout=5)
    g.m.mav.command_long_send(7, 1, 520, 0, 1, 0, 0, 0, 0, 0, 0)
    g.pump(0.5)
    assert not g.acks
    assert ardupilot.stats["ignored_other_system"] == 1
    g.m.close()


def test_sysid_one_client_at_a_time_and_link_fault():
    sitl = Sitl(autopilot="ardupilot", port=0, speedup=10.0, sysid=3, overrides={"ready_delay_s": 1.0})
    sitl.start_in_thread()
    try:
        g = Gcs(f"tcp:127.0.0.1:{sitl.port}")
        hb = g.m.wait_heartbeat(timeout=5)
        assert hb.get_srcSystem() == 3 and hb.get_srcComponent() == 1
        g.m.target_component = 1
        # a second client is turned away while the first is connected
        with socket.create_connection(("127.0.0.1", sitl.port), timeout=2) as s2:
            s2.settimeout(2)
            assert s2.recv(100) == b""
        assert sitl.stats["tcp_refused"] == 1
        sitl.set_link(False)
        g.pump(0.3)
        g.last.clear()
        g.pump(0.5)
        assert "HEARTBEAT" not in g.last
        sitl.set_link(True)
        assert g.wait(lambda: "HEARTBEAT" in g.last, 2)
        assert sitl.stats["dropped_link_down"] > 0
        g.m.close()
    finally:
        sitl.stop_thread()


def test_ardupilot_time_waits_for_a_client():
    sitl = Sitl(autopilot="ardupilot", port=0, speedup=10.0)
    sitl.start_in_thread()
    try:
        time.sleep(0.3)
        assert sitl.sim_time == 0.0
        g = Gcs(f"tcp:127.0.0.1:{sitl.port}")
        g.m.wait_heartbeat(timeout=5)
        time.sleep(0.2)
        assert sitl.sim_time > 1.0
        g.m.close()
    finally:
        sitl.stop_thread()


def test_async_api_real_bytes():
    async def main():
        async with Sitl(autopilot="px4", port=0, speedup=5.0) as sitl:
            reader, writer = await asyncio.open_connection("127.0.0.1", sitl.port)
            parser = mav2.MAVLink(None)
            got = []
            while not got:
                data = await asyncio.wait_for(reader.read(1000), 3)
                got = [m for m in parser.parse_buffer(data) or [] if m.get_type() == "HEARTBEAT"]
            writer.close()
            assert got[0].autopilot == 12
            assert sitl.truth().position == (-3.0, -2.0, 0.0)
            assert sitl.stats["messages_out"] > 0

    asyncio.run(main())


@pytest.mark.quiet  # its figures need the machine's time: after the background flights
def test_cli_prints_where_it_listens_and_exits_cleanly_on_ctrl_c(tmp_path):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([os.getcwd()] + sys.path))
    err = (tmp_path / "stderr.txt").open("w+")  # a file, not a pipe: the child never blocks writing to it
    # Ctrl-C at a terminal reaches a foreground process with SIGINT's default disposition;
    # a suite started in the background by a shell without job control ignores SIGINT, and
    # a child inherits an ignored signal (the first CI runs of issue 18 timed out here so)
    p = subprocess.Popen([sys.executable, "-m", "groundstation.fakes.sitl", "--autopilot", "px4", "--port", "0", "--speedup", "5"],
                         stdout=subprocess.PIPE, stderr=err, text=True, env=env,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        line = p.stdout.readline()
        assert "listening on tcp:127.0.0.1:" in line
        port = int(line.split("tcp:127.0.0.1:")[1].split()[0])
        m = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}")
        assert m.wait_heartbeat(timeout=5).autopilot == 12
        m.close()
        p.send_signal(signal.SIGINT)
        try:
            code = p.wait(10)
        except subprocess.TimeoutExpired:
            state = (f"SIGINT here: {signal.getsignal(signal.SIGINT)}, blocked: "
                     f"{sorted(signal.pthread_sigmask(signal.SIG_BLOCK, []))}")
            raise AssertionError(f"no exit 10 s after SIGINT ({state}); its stderr:\n"
                                 f"{(tmp_path / 'stderr.txt').read_text()[-3000:]}") from None
        assert code == 0
        assert "Traceback" not in (tmp_path / "stderr.txt").read_text()
    finally:
        if p.poll() is None:
            p.kill()
        err.close()


def test_cli_bad_config_is_one_line_error(tmp_path):
    (tmp_path / "sitl.toml").write_text("[physics]\nmass_kg = -2\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([os.getcwd()] + sys.path))
    p = subprocess.run([sys.executable, "-m", "groundstation.fakes.sitl", "--config", str(tmp_path)], capture_output=True,
                       text=True, env=env, timeout=30)
    assert p.returncode == 2
    assert p.stderr.strip() == "error: sitl.toml: physics.mass_kg: must be positive, got -2"


def test_link_latency_from_config():
    sitl = Sitl(autopilot="px4", port=0, speedup=2.0, overrides={"latency_s": 0.3})
    sitl.start_in_thread()
    try:
        g = Gcs(f"tcp:127.0.0.1:{sitl.port}")
        g.m.wait_heartbeat(timeout=5)
        g.m.target_component = 1
        t0 = time.monotonic()
        assert g.command(520, timeout=3) == [0]
        # 0.3 simulated s each way at speedup 2: at least 0.3 s of wall time
        assert time.monotonic() - t0 >= 0.28
        g.m.close()
    finally:
        sitl.stop_thread()
