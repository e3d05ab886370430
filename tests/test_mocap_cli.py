"""`groundstation mocap record | replay`: the shipped take through the real commands."""

from __future__ import annotations

import asyncio
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from groundstation.mocap.natnet import NatNetClient
from groundstation.mocap.recording import read_recording

TAKE = Path(__file__).parent / "data" / "paper2_take.gsrec"


def gs(*args, **kw):
    return subprocess.run([sys.executable, "-m", "groundstation", *args], capture_output=True, text=True,
                          timeout=60, **kw)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_record_from_a_replay_is_the_same_take(tmp_path):
    out = tmp_path / "copy.gsrec"
    r = gs("mocap", "record", "--from", f"replay:{TAKE}", "--out", str(out), "--speed", "inf")
    assert r.returncode == 0, r.stderr
    original, copy = read_recording(TAKE), read_recording(out)
    assert len(copy) == len(original) == int(r.stdout.split()[1])
    assert [f.bodies for f in copy] == [f.bodies for f in original]


def test_replay_as_natnet_is_read_by_the_natnet_client():
    port = free_udp_port()
    proc = subprocess.Popen([sys.executable, "-m", "groundstation", "mocap", "replay", str(TAKE), "--to", "natnet",
                             "--port", str(port), "--seconds", "6"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        assert "serving" in proc.stdout.readline()

        async def first_frames():
            async with NatNetClient("127.0.0.1", port, timeout_s=3.0) as client:
                frames = []
                async for f in client.frames():
                    frames.append(f)
                    if len(frames) == 20:
                        return client, frames
        client, frames = asyncio.run(asyncio.wait_for(first_frames(), 20))
        names = set().union(*(f.bodies for f in frames))
        assert {"A", "drone1"} <= names | set().union(*(f.untracked for f in frames))
        assert all(abs(p.position[2]) < 5 for f in frames for p in f.bodies.values())
    finally:
        proc.terminate()
        proc.wait(10)


@pytest.mark.parametrize("args, message", [
    (["mocap", "record", "--from", "replay:/nonexistent.gsrec", "--out", "x.gsrec"], "No such file"),
    (["mocap", "record", "--from", "natnet://", "--out", "x.gsrec"], "expected natnet://HOST[:PORT]"),
    (["mocap", "record", "--from", "ftp://x", "--out", "x.gsrec"], "expected natnet://HOST[:PORT], zenoh or replay:FILE"),
])
def test_bad_sources_are_one_line_errors(tmp_path, args, message):
    r = gs(*args, cwd=tmp_path)
    assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_bridge_republishes_natnet_on_zenoh(tmp_path):
    """`mocap bridge --from natnet://HOST:PORT --to zenoh`, a real process between a NatNet
    server and a zenoh subscriber (loopback, multicast scouting off)."""
    from groundstation.fakes.natnet import NatNetServer
    from groundstation.types import Pose
    from groundstation.mocap.zenoh import PoseSubscriber, ZenohConfig, open_session

    zport = free_tcp_port()
    (tmp_path / "mocap.toml").write_text(f'[zenoh]\nlisten = ["tcp/127.0.0.1:{zport}"]\nconnect = []\n')

    async def body():
        actor = lambda t: Pose.from_heading(t, (1.0, 2.0, 1.6), 0.5)  # noqa: E731
        async with NatNetServer({"A": actor}, rate_hz=100) as server:
            proc = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "groundstation", "mocap", "bridge", "--from",
                f"natnet://127.0.0.1:{server.command_port}", "--seconds", "8", "--config", str(tmp_path),
                stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE)
            try:
                await asyncio.sleep(1.0)
                session = open_session(ZenohConfig(listen=(), connect=(f"tcp/127.0.0.1:{zport}",)))
                try:
                    async with PoseSubscriber(session) as sub:
                        async def first():
                            async for frame in sub.frames():
                                if "A" in frame.bodies:
                                    return frame.bodies["A"]
                        return await asyncio.wait_for(first(), 10)
                finally:
                    session.close()
            finally:
                proc.terminate()
                await proc.wait()

    pose = asyncio.run(body())
    assert pose.position == pytest.approx((1.0, 2.0, 1.6), abs=1e-5)
    assert pose.heading == pytest.approx(0.5, abs=1e-5)
