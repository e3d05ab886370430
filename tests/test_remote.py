"""A remote operator directs the shoot over zenoh (gs/<drone>/telemetry, gs/<drone>/command),
against the real runtime flying the simulated world; loopback only, multicast scouting off."""

from __future__ import annotations

import asyncio
import socket

from groundstation.remote import RemoteStation
from groundstation.sim import Simulation
from groundstation.mocap.zenoh import ZenohConfig, open_session


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_remote_prompt_takes_off_directs_and_is_refused_a_bad_sentence(tmp_path):
    port = _free_port()

    async def body():
        async with Simulation("paper-1", speed=2.0, log_path=tmp_path / "remote.gslog") as sim:
            station_side = open_session(ZenohConfig(listen=(f"tcp/127.0.0.1:{port}",), connect=()))
            operator_side = open_session(ZenohConfig(listen=(), connect=(f"tcp/127.0.0.1:{port}",)))
            try:
                bridge = sim.runtime.serve_zenoh(station_side)
                remote = RemoteStation(operator_side, timeout=10.0)
                remote.start()
                for _ in range(200):  # the first telemetry names the drones
                    if remote.drones:
                        break
                    await asyncio.sleep(0.05)
                assert remote.drones == ["D1"]
                up = await remote.execute("takeoff 1.5")
                await sim.clock.sleep(4.0)
                shot = await remote.execute("MS on A front")
                bad = await remote.execute("MS on Q")
                unknown = await remote.execute("D9: land")
                await sim.clock.sleep(1.0)
                tel = remote.telemetry("D1")
                remote.close()
                bridge.close()
                return up, shot, bad, unknown, tel, remote.scene()
            finally:
                operator_side.close()
                station_side.close()

    up, shot, bad, unknown, tel, scene = asyncio.run(asyncio.wait_for(body(), 120))
    assert up.ok and shot.ok, (up, shot)
    assert not bad.ok and "Q" in bad.message
    assert not unknown.ok and "D9" in unknown.message
    # the drone travels in Reply.drone, not in the message: the remote prompt names it once
    assert up.drone == shot.drone == bad.drone == "D1"
    assert up.message == "taking off to 1.50 m" and shot.message == "MS on A front", (up, shot)
    assert tel.armed and tel.shot == "MS on A front" and tel.position[2] > 1.2
    assert scene is not None and "A" in scene.actors and [c.drone for c in scene.cameras] == ["D1"]


def test_the_remote_serves_the_web_page_of_the_stations_it_hears(tmp_path):
    """``groundstation remote --ui`` on another process: the page's server lists the drones
    and actors it hears over zenoh, and the page is served."""
    import json
    import subprocess
    import sys
    import urllib.request
    from pathlib import Path

    zport, uport = _free_port(), _free_port()
    root = Path(__file__).resolve().parent.parent

    async def body():
        async with Simulation("paper-1", speed=1.0, log_path=tmp_path / "remote-ui.gslog") as sim:
            station_side = open_session(ZenohConfig(listen=(f"tcp/127.0.0.1:{zport}",), connect=()))
            bridge = sim.runtime.serve_zenoh(station_side)
            proc = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "groundstation", "remote", "--connect", f"tcp/127.0.0.1:{zport}", "--ui",
                "--ui-port", str(uport), cwd=root, stdin=asyncio.subprocess.DEVNULL,
                stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.STDOUT)
            state, page = None, None
            try:
                for _ in range(300):
                    await asyncio.sleep(0.1)
                    try:
                        state = await asyncio.to_thread(
                            lambda: json.load(urllib.request.urlopen(f"http://127.0.0.1:{uport}/api/state", timeout=2)))
                        page = await asyncio.to_thread(
                            lambda: urllib.request.urlopen(f"http://127.0.0.1:{uport}/", timeout=10).read())
                        break
                    except OSError:
                        continue
            finally:
                proc.send_signal(2)
                out = (await asyncio.wait_for(proc.communicate(), 30))[0].decode(errors="replace")
                bridge.close()
                station_side.close()
            return state, page, out

    state, page, out = asyncio.run(asyncio.wait_for(body(), 120))
    assert state is not None, out
    assert state["drones"] == ["D1"] and "A" in state["actors"], state
    assert b"Command interpreter" in page
    assert "web interface: http://127.0.0.1:" in out and "heard D1:" in out, out
