"""The drone's pose from its autopilot (``--drone-pose vehicle``): the imperative shell's
vehicle-side pose source, used by the runtime's per-drone loop (groundstation/runtime.py),
the one loop that flies ``fly``, ``sim``, ``identify --fly`` and the MAVLink bench tests.

* :class:`VehiclePoses`: the drone's pose from the vehicle's own telemetry
  (LOCAL_POSITION_NED for the position, ATTITUDE for the orientation), stamped with its
  arrival time on the ground station's clock; on a mocap-fed autopilot that is the mocap
  pose as the autopilot fused it, on the SITL fake the airframe's truth plus its noise.
* :class:`FloorReference`: where that autopilot's local frame is in the arena.
"""

from __future__ import annotations

import asyncio
from dataclasses import replace
from typing import Any

from groundstation import frames
from groundstation.types import Pose, Vec3


class FloorReference:
    """Where the autopilot's local frame is in the arena, for ``--drone-pose vehicle``.

    A GPS/baro autopilot's local origin is not the arena's: PX4's z origin was anywhere
    from -0.42 to +0.70 m off the floor across seven boots, which put the floor below the
    arena. Given ``origin`` (world ENU, m; station.toml ``vehicle_origin``) it is added to
    every pose. Without it, x and y are taken as the arena's and the floor is found from
    the pose on the ground: the mean local z over the last ``window`` samples while the
    vehicle is on the ground and disarmed, frozen at arming (so a flight never moves it).
    """

    def __init__(self, origin: Vec3 | None = None, window: int = 25) -> None:
        self.fixed = origin is not None
        self.origin: Vec3 = tuple(origin) if origin is not None else (0.0, 0.0, 0.0)
        self.window = window
        self._ground: list[float] = []
        self.found = self.fixed
        self.found_now = False

    def apply(self, pose: Pose, on_ground: bool) -> Pose:
        """``pose`` in the arena (its position moved by the origin); learns the floor from
        ``pose`` while ``on_ground``."""
        self.found_now = False
        if not self.fixed and on_ground:
            self._ground.append(pose.position[2])
            del self._ground[:-self.window]
            self.origin = (0.0, 0.0, -sum(self._ground) / len(self._ground))
            if not self.found and len(self._ground) >= self.window:
                self.found = self.found_now = True
        o = self.origin
        return replace(pose, position=(pose.position[0] + o[0], pose.position[1] + o[1], pose.position[2] + o[2]))

    def describe(self) -> str:
        if self.fixed:
            return f"vehicle pose: the autopilot's origin at {self.origin} m (station.toml vehicle_origin)"
        return (f"vehicle pose: the floor is the pose on the ground, {-self.origin[2]:+.2f} m in the "
                f"autopilot's local z (set vehicle_origin in station.toml to fix it instead)")


class VehiclePoses:
    """The newest pose from the vehicle's LOCAL_POSITION_NED and ATTITUDE (world ENU,
    q_ENU<-FLU); ``pose.t`` is when the position arrived (s, the transport's clock)."""

    def __init__(self, vehicle: Any) -> None:
        from groundstation.drivers.link import Message

        self._message_type = Message
        self.pose: Pose | None = None
        self.velocity: Vec3 | None = None  # m/s, ENU, as the vehicle reports it
        self.count = 0
        self._q: tuple[float, float, float, float] | None = None
        self._unsub = vehicle.transport.subscribe(vehicle.sysid, self._on_event)

    def _on_event(self, event: Any) -> None:
        if not isinstance(event, self._message_type):
            return
        msg = event.msg
        mtype = msg.get_type()
        if mtype == "ATTITUDE":
            self._q = frames.q_ned_frd_to_enu_flu(frames.q_from_euler(msg.roll, msg.pitch, msg.yaw))
        elif mtype == "LOCAL_POSITION_NED" and self._q is not None:
            self.pose = Pose(event.t, frames.ned_to_enu((msg.x, msg.y, msg.z)), self._q)
            self.velocity = frames.ned_to_enu((msg.vx, msg.vy, msg.vz))
            self.count += 1

    async def wait(self, timeout: float = 5.0) -> Pose:
        """The first pose (waits up to ``timeout`` s); TimeoutError if none comes."""
        loop = asyncio.get_running_loop()
        end = loop.time() + timeout
        while self.pose is None:
            if loop.time() > end:
                raise TimeoutError(f"no LOCAL_POSITION_NED + ATTITUDE from the vehicle within {timeout:g} s")
            await asyncio.sleep(0.01)
        return self.pose

    def close(self) -> None:
        self._unsub()
