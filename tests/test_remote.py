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
    assert scene is not None and "A" in scene["actors"]
