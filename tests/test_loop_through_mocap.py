"""The loop closes through mocap as in the lab: the SITL fake's ground truth goes out as
real NatNet packets, comes back through the NatNet client and the tracker, and is the
pose the autopilot really has (its LOCAL_POSITION_NED, read by the driver)."""

from __future__ import annotations

import asyncio

import pytest

from groundstation.drivers.vehicle import Vehicle
from groundstation.fakes.actors import load_scenario
from groundstation.fakes.natnet import NatNetServer
from groundstation.fakes.sitl import Sitl
from groundstation import frames
from groundstation.world import Tracker, load_tracker_config
from groundstation.mocap.natnet import NatNetClient


def test_sitl_truth_and_scripted_actors_through_natnet_into_the_world_state():
    async def body():
        sitl = Sitl(autopilot="ardupilot", port=0, speedup=1.0, overrides={"ready_delay_s": 0.2})
        await asyncio.get_running_loop().run_in_executor(None, sitl.start_in_thread)
        try:
            scenario = load_scenario("paper-3")
            sources = {**scenario.sources(), "drone1": sitl.truth}
            async with NatNetServer(sources, rate_hz=120) as server:
                async with NatNetClient("127.0.0.1", server.command_port, timeout_s=3.0) as client:
                    vehicle = await Vehicle.connect(f"tcp:127.0.0.1:{sitl.port}", timeout=5.0)
                    try:
                        tracker = Tracker(load_tracker_config())
                        world, n = None, 0
                        async for frame in client.frames():
                            world = tracker.update(frame)
                            n += 1
                            if len(world.bodies) == 3 and n >= 30:  # a quarter second of frames
                                break
                        ned = await vehicle.wait_message("LOCAL_POSITION_NED", 3.0)
                    finally:
                        await vehicle.close()
            return world, ned
        finally:
            await asyncio.get_running_loop().run_in_executor(None, sitl.stop_thread)

    world, ned = asyncio.run(asyncio.wait_for(body(), 30))
    assert set(world.bodies) == {"A", "B", "drone1"}
    assert world.bodies["A"].position == pytest.approx((-1.0, 0.0, 1.6), abs=1e-3)
    assert world.bodies["B"].position == pytest.approx((1.0, 0.0, 1.6), abs=1e-3)
    # The drone sits at home, (-3, -2, 0) ENU, heading +x; the autopilot says the same in NED.
    assert world.bodies["drone1"].position == pytest.approx((-3.0, -2.0, 0.0), abs=0.02)
    assert frames.ned_to_enu((ned.x, ned.y, ned.z)) == pytest.approx(world.bodies["drone1"].position, abs=0.05)
    assert abs(world.headings.get("drone1", world.bodies["drone1"].heading)) < 0.05
