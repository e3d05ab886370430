"""NatNet client <-> fake server over real sockets on 127.0.0.1 (multicast only in a netns)."""

import asyncio
import json
import logging
import math
import os
import shutil
import subprocess
import sys
import uuid

import pytest

from groundstation.fakes.natnet import NatNetServer
from groundstation.types import Pose
from groundstation.mocap import natnet as nn

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run(coro):
    return asyncio.run(asyncio.wait_for(coro, 20.0))


def _static(x, y, z, heading=0.0):
    return lambda t: Pose.from_heading(t, (x, y, z), heading)


@pytest.mark.parametrize("version", [(3, 0), (3, 1), (4, 0), (4, 1)])
def test_unicast_names_from_model_definitions_and_enu(version):
    async def go():
        bodies = {"A": _static(1.0, 2.0, 1.6, math.radians(30)), "drone": lambda: Pose(0.0, (-1.0, 0.5, 2.0))}
        async with NatNetServer(bodies, rate_hz=200, version=version) as srv:
            async with nn.NatNetClient("127.0.0.1", srv.command_port, version=version, keepalive_s=0.05) as c:
                assert c.version == version and c.names == {1: "A", 2: "drone"}
                frame = await c.next_frame(2.0)
                await asyncio.sleep(0.15)
                assert len(srv.clients) == 1  # keepalives keep us registered
                return frame, c.stats
    frame, stats = run(go())
    assert isinstance(frame, nn.NatNetPoseFrame)
    a = frame.bodies["A"]
    assert a.position == pytest.approx((1.0, 2.0, 1.6), abs=1e-6)  # ENU in, Motive on the wire, ENU out
    assert a.heading == pytest.approx(math.radians(30), abs=1e-6)
    assert frame.bodies["drone"].position == pytest.approx((-1.0, 0.5, 2.0), abs=1e-6)
    assert frame.timing.clock_frequency == 10**9 and frame.timing.system_latency > 0
    assert stats.rejected == 0


def test_version_negotiation_bitstream_request():
    async def go():
        async with NatNetServer({"A": _static(0, 0, 1)}, version=(4, 1)) as srv:
            async with nn.NatNetClient("127.0.0.1", srv.command_port, version=(3, 1)) as c:
                await c.next_frame(2.0)
                return c.version, srv.version, c.server_info
    cv, sv, info = run(go())
    assert cv == (3, 1) and sv == (3, 1) and info.natnet_version[:2] == (4, 1)


def test_unsupported_server_version_is_a_clear_error():
    async def go():
        srv = NatNetServer({"A": _static(0, 0, 1)}, version=(4, 1))
        srv.server_info = lambda: nn.ServerInfo("Motive", (9, 0, 0, 0), (4, 2, 0, 0))
        async with srv:
            c = nn.NatNetClient("127.0.0.1", srv.command_port, version=(4, 1))
            with pytest.raises(nn.NatNetVersionError, match="4.2 is not supported"):
                await c.connect()
    run(go())


def test_occlusion_and_dropped_frames():
    async def go():
        async with NatNetServer({"A": _static(0, 0, 1), "B": _static(1, 0, 1)}, rate_hz=200) as srv:
            async with nn.NatNetClient("127.0.0.1", srv.command_port) as c:
                await c.next_frame(2.0)
                srv.occlude("A")
                await asyncio.sleep(0.05)
                it = c.frames()
                while True:  # skip frames already queued before the occlusion
                    f = await it.__anext__()
                    if "A" in f.untracked:
                        break
                assert "A" not in f.bodies and "B" in f.bodies
                srv.occlude("A", False)
                srv.drop_frames(5)
                numbers = []
                for _ in range(12):
                    numbers.append((await it.__anext__()).timing.frame_number)
                await it.aclose()
                return numbers, srv.dropped_frames
    numbers, dropped = run(go())
    gaps = [b - a for a, b in zip(numbers, numbers[1:])]
    assert dropped == 5 and 6 in gaps  # five frame numbers missing


def test_drop_probability_is_seeded():
    counts = []
    for _ in range(2):
        srv = NatNetServer({"A": _static(0, 0, 1)}, drop_probability=0.3, seed=7)
        for k in range(200):
            srv.step(k / 120)
        counts.append(srv.dropped_frames)
    assert counts[0] == counts[1] and 30 < counts[0] < 90


def test_config_name_never_streamed_warns(caplog):
    async def go():
        async with NatNetServer({"A": _static(0, 0, 1)}) as srv:
            async with nn.NatNetClient("127.0.0.1", srv.command_port, names={"ghost": 42, "A": 1}) as c:
                f = await c.next_frame(2.0)
                return f, c.warnings
    with caplog.at_level(logging.WARNING, logger="groundstation.mocap.natnet"):
        frame, warnings = run(go())
    assert "A" in frame.bodies
    assert warnings == ["mocap.toml natnet.bodies: 'ghost' = 42 is neither described nor streamed by "
                        "Motive (groundstation fake)"]
    assert "ghost" in caplog.text


def test_garbage_on_the_wire_is_counted_not_fatal():
    async def go():
        async with NatNetServer({"A": _static(0, 0, 1)}) as srv:
            async with nn.NatNetClient("127.0.0.1", srv.command_port) as c:
                addr = c._cmd.get_extra_info("sockname")
                srv._cmd.sendto(b"\x07\x00\xff\xff" + b"\x01" * 10, addr)
                srv._cmd.sendto(b"\x01", addr)
                await asyncio.sleep(0.05)
                await c.next_frame(2.0)
                return c.stats
    stats = run(go())
    assert stats.truncated >= 2 and stats.parsed > 0


def test_handshake_timeout():
    async def go():
        import socket
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))  # nobody answers
        c = nn.NatNetClient("127.0.0.1", s.getsockname()[1], timeout_s=0.3)
        with pytest.raises(nn.NatNetTimeout):
            await c.connect()
        await c.close()
        s.close()
    run(go())


def test_config_defaults_load():
    cfg = nn.load_natnet_config()
    assert cfg.command_port == 1510 and cfg.version == (4, 1) and cfg.multicast is False


# --- multicast, only inside a network namespace made here ------------------------------

_MULTICAST_SCRIPT = r"""
import asyncio, json
from groundstation.fakes.natnet import NatNetServer
from groundstation.types import Pose
from groundstation.mocap import natnet as nn
async def main():
    bodies = {"A": lambda t: Pose.from_heading(t, (1.0, 2.0, 1.6), 0.5)}
    async with NatNetServer(bodies, rate_hz=200, multicast_group="239.255.42.99", data_port=15511) as srv:
        async with nn.NatNetClient("127.0.0.1", srv.command_port, multicast=True) as c:
            f = await c.next_frame(3.0)
            print(json.dumps({"clients": len(srv.clients), "pos": f.bodies["A"].position,
                              "group": c.server_info.multicast_group, "mc": c.server_info.multicast}))
asyncio.run(main())
"""


def _netns_unavailable():
    if os.geteuid() != 0:
        return "multicast test needs root to create a network namespace"
    if shutil.which("ip") is None:
        return "multicast test needs the ip tool (iproute2)"
    return None


@pytest.mark.skipif(_netns_unavailable() is not None, reason=str(_netns_unavailable()))
def test_multicast_inside_a_private_network_namespace():
    ns = f"gs-natnet-{uuid.uuid4().hex[:8]}"
    if subprocess.run(["ip", "netns", "add", ns], capture_output=True).returncode != 0:
        pytest.skip("cannot create a network namespace here (ip netns add failed)")
    try:
        for cmd in (["ip", "link", "set", "lo", "up"], ["ip", "link", "set", "lo", "multicast", "on"],
                    ["ip", "route", "add", "224.0.0.0/4", "dev", "lo"]):
            subprocess.run(["ip", "netns", "exec", ns, *cmd], check=True, capture_output=True)
        out = subprocess.run(["ip", "netns", "exec", ns, sys.executable, "-c", _MULTICAST_SCRIPT], cwd=ROOT,
                             capture_output=True, text=True, timeout=30)
        assert out.returncode == 0, out.stderr
        result = json.loads(out.stdout.strip().splitlines()[-1])
    finally:
        subprocess.run(["ip", "netns", "del", ns], capture_output=True)
    assert result["mc"] is True and result["group"] == "239.255.42.99"
    assert result["clients"] == 1  # registered by NAT_CONNECT, but frames came by multicast
    assert result["pos"] == pytest.approx([1.0, 2.0, 1.6], abs=1e-6)


def test_serve_cli_runs_and_rejects_a_bad_version(capsys):
    import argparse
    from groundstation.fakes import natnet_cli
    p = argparse.ArgumentParser()
    natnet_cli.add_arguments(p)
    assert natnet_cli.run(p.parse_args(["--scenario", "paper-3", "--seconds", "0.2", "--command-port", "0",
                                        "--data-port", "0"])) == 0
    assert "scenario paper-3 (A, B)" in capsys.readouterr().out
    assert natnet_cli.run(p.parse_args(["--version", "5.0"])) == 2
    assert "5.0 is not supported" in capsys.readouterr().err
