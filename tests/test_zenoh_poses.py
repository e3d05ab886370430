"""Pose streams over zenoh: payload codec, config, and publisher <-> subscriber on loopback.

Every session here is on 127.0.0.1 with multicast scouting off (asserted).
"""

import asyncio
import json
import math
import os
import socket
import struct
import subprocess
import sys
import textwrap
import time
import tomllib
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from groundstation.config import ConfigError
from groundstation.types import Pose, PoseFrame
from groundstation.mocap.zenoh import (PAYLOAD_SIZE, PayloadError, PosePublisher, PoseSubscriber, ZenohConfig, body_key,
                         body_of_key, bridge, decode_pose, encode_pose, load_zenoh_config, open_session,
                         session_config)

ROOT = Path(__file__).resolve().parent.parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def assert_no_multicast(cfg: ZenohConfig):
    assert json.loads(session_config(cfg).get_json("scouting/multicast/enabled")) is False


# --- codec -------------------------------------------------------------------

f64 = st.floats(allow_nan=False, allow_infinity=False)
f32 = st.floats(allow_nan=False, allow_infinity=False, width=32)


@given(t=f64, p=st.tuples(f64, f64, f64), q=st.tuples(f32, f32, f32, f32), valid=st.booleans())
def test_payload_round_trip(t, p, q, valid):
    payload = encode_pose(Pose(t, p, q), valid)
    assert len(payload) == PAYLOAD_SIZE == 50
    pose, ok = decode_pose(payload)
    assert pose == Pose(t, p, q) and ok is valid


def test_payload_layout_is_the_documented_one():
    payload = encode_pose(Pose(12.5, (1.0, -2.0, 3.25), (0.5, 0.5, -0.5, 0.5)))
    assert payload[0] == 1 and payload[1] == 0x01
    assert struct.unpack_from("<d", payload, 2)[0] == 12.5
    assert struct.unpack_from("<3d", payload, 10) == (1.0, -2.0, 3.25)
    assert struct.unpack_from("<4f", payload, 34) == (0.5, 0.5, -0.5, 0.5)


@settings(max_examples=300)
@given(st.binary(max_size=120))
def test_payload_fuzz_never_crashes(data):
    try:
        pose, _ = decode_pose(data)
    except PayloadError as exc:
        assert exc.reason in ("length", "version", "flags")
    else:
        assert len(data) == PAYLOAD_SIZE and isinstance(pose, Pose)


@pytest.mark.parametrize("data,reason", [
    (b"", "length"), (b"\x01" * 49, "length"), (b"\x01" * 51, "length"),
    (b"\x02" + encode_pose(Pose(0, (0, 0, 0)))[1:], "version"),
    (encode_pose(Pose(0, (0, 0, 0)))[:1] + b"\x03" + encode_pose(Pose(0, (0, 0, 0)))[2:], "flags"),
])
def test_bad_payload_reasons(data, reason):
    with pytest.raises(PayloadError) as exc:
        decode_pose(data)
    assert exc.value.reason == reason


def test_keys():
    assert body_key("drone1") == "mocap/drone1"
    assert body_of_key("mocap/drone1") == "drone1"
    assert body_of_key("site/mocap/A", prefix="site/mocap") == "A"
    for bad in ("", "/x", "x/", "a//b", "a*", "$x"):
        with pytest.raises(ValueError):
            body_key(bad)
    with pytest.raises(PayloadError):
        body_of_key("gs/drone1/telemetry")


# --- config ------------------------------------------------------------------


def test_default_config_is_peer_on_loopback_without_multicast():
    table = tomllib.loads((ROOT / "config" / "mocap.toml").read_text())["zenoh"]
    cfg = ZenohConfig.from_table(table)
    assert cfg == ZenohConfig() == load_zenoh_config()
    assert cfg.mode == "peer" and cfg.multicast_scouting is False
    assert all("127.0.0.1" in e for e in cfg.listen + cfg.connect)
    assert_no_multicast(cfg)
    assert json.loads(session_config(cfg).get_json("mode")) == "peer"


def test_config_errors_name_the_key():
    with pytest.raises(ConfigError, match="zenoh.mode"):
        ZenohConfig.from_table({"mode": "broker"})
    with pytest.raises(ConfigError, match="zenoh.listen"):
        ZenohConfig.from_table({"listen": "tcp/127.0.0.1:1"})
    with pytest.raises(ConfigError, match="multicast_scouting"):
        ZenohConfig.from_table({"multicast_scouting": "no"})
    with pytest.raises(ConfigError, match="key_prefix"):
        ZenohConfig.from_table({"key_prefix": "/mocap"})


# --- loopback ----------------------------------------------------------------


def test_publisher_subscriber_in_one_process_and_bridge():
    port = free_port()
    listen = ZenohConfig(listen=(f"tcp/127.0.0.1:{port}",))
    connect = ZenohConfig(listen=(), connect=(f"tcp/127.0.0.1:{port}",))
    assert_no_multicast(listen), assert_no_multicast(connect)
    frames = [PoseFrame(1.0 + k * 0.01, {"A": Pose(1.0 + k * 0.01, (k, 0.0, 0.0)),
                                         "drone1": Pose(1.0 + k * 0.01, (0.0, k, 1.0))}) for k in range(20)]

    async def go():
        s_sub = open_session(listen)
        s_pub = open_session(connect)
        try:
            async with PoseSubscriber(s_sub) as sub:
                pub = PosePublisher(s_pub)
                # wait until the route is up: publish a probe until it arrives
                deadline = time.monotonic() + 5.0
                while sub.stats.received == 0 and time.monotonic() < deadline:
                    pub.put("probe", Pose(0.0, (0, 0, 0)))
                    await asyncio.sleep(0.02)
                assert sub.stats.received > 0
                while not sub._queue.empty():
                    sub._queue.get_nowait()

                async def source():
                    for f in frames:
                        yield f
                        # paced like a mocap stream: the publisher drops under congestion
                        # (a late pose is worth less than a fresh one), a burst would lose some
                        await asyncio.sleep(0.005)
                assert await bridge(source(), pub) == 20
                got = {}
                it = sub.frames()
                while sum(len(f.bodies) for t, f in got.items() if t > 0.5) < 40:
                    f = await asyncio.wait_for(it.__anext__(), 5.0)
                    bodies = {n: p for n, p in f.bodies.items() if n != "probe"}  # a late probe
                    if bodies:
                        got.setdefault(f.t, PoseFrame(f.t, {})).bodies.update(bodies)
                pub.close()
                return got
        finally:
            s_pub.close()
            s_sub.close()

    got = asyncio.run(go())
    for f in frames:
        assert got[f.t].bodies == f.bodies


CHILD = textwrap.dedent("""
    import json, sys, time
    from groundstation.types import Pose
    from groundstation.mocap.zenoh import PosePublisher, ZenohConfig, open_session, session_config
    cfg = ZenohConfig(listen=(sys.argv[1],), connect=())
    assert json.loads(session_config(cfg).get_json("scouting/multicast/enabled")) is False
    session = open_session(cfg)
    pub = PosePublisher(session)
    print("ready", flush=True)
    bad = session.declare_publisher("mocap/garbage")
    k = 0
    end = time.monotonic() + 20.0
    while time.monotonic() < end:
        t = time.monotonic()
        pub.put("A", Pose(t, (0.01 * k, 1.0, 0.0)))
        pub.put("drone1", Pose(t, (0.0, 0.01 * k, 1.5), (0.0, 0.0, 0.0, 1.0)))
        pub.put("ghost", Pose(t, (0.0, 0.0, 0.0)), valid=False)
        bad.put(b"not a pose")
        k += 1
        time.sleep(0.01)
""")


def test_two_processes_on_loopback_without_multicast():
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    child = subprocess.Popen([sys.executable, "-c", CHILD, endpoint], cwd=str(ROOT), env=env,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "ready", child.stderr.read()
        cfg = ZenohConfig(listen=(), connect=(endpoint,))
        assert_no_multicast(cfg)

        async def go():
            session = open_session(cfg)
            try:
                async with PoseSubscriber(session, clock=time.monotonic) as sub:
                    seen = {}
                    deadline = time.monotonic() + 10.0
                    async for frame in sub.frames():
                        for name, pose in frame.bodies.items():
                            seen.setdefault(name, []).append(pose)
                        if (min(len(seen.get("A", ())), len(seen.get("drone1", ()))) >= 20
                                and sub.stats.dropped["length"] >= 3) or time.monotonic() > deadline:
                            break
                    return seen, sub.stats
            finally:
                session.close()

        seen, stats = asyncio.run(go())
        now = time.monotonic()
    finally:
        child.kill()
        child.wait(5)
    assert set(seen) == {"A", "drone1"}  # the untracked ghost never reaches the queue
    assert len(seen["A"]) >= 20 and len(seen["drone1"]) >= 20
    assert stats.dropped["length"] >= 3  # the garbage payloads, counted
    assert stats.dropped["untracked"] >= 1
    xs = [p.position[0] for p in seen["A"]]
    assert xs == sorted(xs)  # in order
    assert seen["drone1"][-1].orientation == (0.0, 0.0, 0.0, 1.0)
    assert all(math.isfinite(p.t) for p in seen["A"])
    assert 0.0 <= now - seen["A"][-1].t < 2.0  # mapped onto this process's clock


def test_clock_offset_maps_a_remote_clock():
    from groundstation.mocap.zenoh import ClockOffset
    off = ClockOffset(reset_s=1.0)
    # remote clock = local - 5000 s; latency 2 ms, one sample only 1 ms late
    assert off.local(100.0, 5100.002) == pytest.approx(5100.002)
    assert off.local(100.01, 5100.011) == pytest.approx(5100.011)  # less delayed: new minimum
    assert off.local(100.02, 5100.025) == pytest.approx(5100.021)  # later ones keep the spacing
    assert off.local(7.0, 5200.0) == pytest.approx(5200.0)  # the publisher restarted: reset
