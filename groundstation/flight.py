"""Flying the servo control on one vehicle through MAVLink: the imperative shell of
:mod:`groundstation.control` (sockets, the clock and asyncio live here, the math does not).

* :class:`VehiclePoses`: the drone's pose from the vehicle's own telemetry
  (LOCAL_POSITION_NED for the position, ATTITUDE for the orientation), stamped with its
  arrival time on the ground station's clock; on a mocap-fed autopilot that is the mocap
  pose as the autopilot fused it, on the SITL fake the airframe's truth plus its noise.
* :func:`take_off`: the drivers' takeoff, waited until the altitude is reached.
* :class:`ControlLoop`: estimator + controller at the config's period (50 Hz), one
  setpoint per tick through ``vehicle.attitude_stream``; a phase is flown with
  :meth:`ControlLoop.follow` (a reference, an optional command override for step tests,
  an optional pose filter for latency/noise/loss tests) and returns its ticks; each tick
  can go to a :class:`~groundstation.flightlog.FlightLog` as a ``tick`` record.
"""

from __future__ import annotations

import asyncio
import math
from dataclasses import dataclass, replace
from typing import Any, Callable

from groundstation import frames
from groundstation.control import make_controller
from groundstation.control.estimator import EstimatedState, StateEstimator
from groundstation.control.models import ControlConfig
from groundstation.flightlog import FlightLog, encode_command, encode_pose, encode_setpoint
from groundstation.types import AttitudeCommand, NavSetpoint, Pose, Vec3

#: reference(t since the phase began, s) -> (setpoint, reference acceleration m/s^2, course rate rad/s)
Reference = Callable[[float], tuple[NavSetpoint, Vec3, float]]
#: override(t since the phase began, the controller's command) -> the command to send
Override = Callable[[float, AttitudeCommand], AttitudeCommand]
#: pose_filter(tick time s, the newest telemetry pose or None) -> the pose the controller gets, or None
PoseFilter = Callable[[float, Pose | None], Pose | None]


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
        from drivers.link import Message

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


async def take_off(vehicle: Any, poses: VehiclePoses, altitude: float, timeout: float = 20.0,
                   ready_timeout: float = 90.0) -> Pose:
    """Arm (asking again for up to ``ready_timeout`` s while the autopilot refuses: it may
    still be booting) and take off ``altitude`` m above where the drone is (the drivers'
    ``takeoff``: GUIDED + NAV_TAKEOFF on ArduPilot, AUTO.TAKEOFF on PX4); wait until it is
    within 0.15 m of that height (``timeout`` s); returns the pose there."""
    from drivers.errors import CommandError

    ground = await poses.wait()
    if vehicle.dialect.name == "ardupilot":
        await vehicle.set_mode("GUIDED")
    loop = asyncio.get_running_loop()
    ready_by = loop.time() + ready_timeout
    while True:  # an autopilot still booting (GPS, EKF) refuses to arm: ask again
        try:
            await vehicle.arm()
            break
        except CommandError:
            if loop.time() > ready_by:
                raise
            await asyncio.sleep(1.0)
    await vehicle.takeoff(altitude)
    end = loop.time() + timeout
    while poses.pose is None or poses.pose.position[2] < ground.position[2] + altitude - 0.15:
        if loop.time() > end:
            z = poses.pose.position[2] if poses.pose else float("nan")
            raise TimeoutError(f"takeoff to {altitude:g} m: still at {z - ground.position[2]:.2f} m after {timeout:g} s")
        await asyncio.sleep(0.02)
    return poses.pose


def hold(position: Vec3, course: float) -> Reference:
    """A reference that holds ``position`` (m, ENU) and ``course`` (rad)."""
    sp = NavSetpoint(0.0, tuple(position), (0.0, 0.0, 0.0), course)  # type: ignore[arg-type]
    return lambda t: (sp, (0.0, 0.0, 0.0), 0.0)


@dataclass(frozen=True)
class Tick:
    """One control tick: time (s), the pose the controller got (None: predicted only), the
    newest telemetry pose (what really happened, for scoring), the estimate, the
    setpoint and the command sent."""

    t: float
    pose: Pose | None
    truth: Pose | None
    estimate: EstimatedState
    setpoint: NavSetpoint
    command: AttitudeCommand


class ControlLoop:
    """The 50 Hz loop of one drone: poses in, estimate, feedback, one setpoint out per tick."""

    def __init__(self, cfg: ControlConfig, poses: VehiclePoses, clock: Callable[[], float], *,
                 log: FlightLog | None = None, drone: str = "drone") -> None:
        self.cfg = cfg
        self.poses = poses
        self.clock = clock
        self.log = log
        self.drone = drone
        self.controller = make_controller(cfg)
        self.estimator: StateEstimator | None = None
        self.reference: Reference | None = None
        self.override: Override | None = None
        self.pose_filter: PoseFilter | None = None
        self.phase_t0 = 0.0
        self.ticks: list[Tick] = []
        self.late_ticks = 0
        self.fault: str | None = None
        self.dropped = 0  # setpoints computed too late to send
        self._last_cmd: AttitudeCommand | None = None
        self._last_pose_t = -math.inf
        self._stopped = False

    def tick(self, t: float) -> Tick | None:
        """One tick at ``t`` (s): estimate (under the last command *sent*), reference,
        feedback, override; None before the first pose. :meth:`commit` it once sent."""
        newest = self.poses.pose
        fresh = newest if newest is not None and newest.t > self._last_pose_t else None
        if fresh is not None:
            self._last_pose_t = fresh.t
        pose = self.pose_filter(t, fresh) if self.pose_filter is not None else fresh
        if self.estimator is None:
            if pose is None:
                return None
            self.estimator = StateEstimator(self.cfg, pose)
            self.estimator.t = t
            est = self.estimator.state()
        else:
            est = self.estimator.step(t, self._last_cmd, pose)
        if self.reference is None:
            self.reference = hold(est.position, est.course)
        rel = t - self.phase_t0
        sp, accel, course_rate = self.reference(rel)
        cmd = self.controller.command(t, est, sp, accel, course_rate)
        if self.override is not None:
            cmd = self.override(rel, cmd)
        return Tick(t, pose, newest, est, sp, cmd)

    def commit(self, tick: Tick) -> None:
        """``tick``'s command was sent: the estimator's next input, and a ``tick`` record."""
        self._last_cmd = tick.command
        self.ticks.append(tick)
        if self.log is not None:
            self.log.append({"kind": "tick", "t": tick.t, "drone": self.drone, "pose": encode_pose(tick.pose),
                             "command": encode_command(tick.command), "setpoint": encode_setpoint(tick.setpoint)})

    async def run(self, stream: Any) -> None:
        """Tick every ``cfg.dt`` s on the clock and send through ``stream`` until :meth:`stop`
        or the stream stops (then ``fault`` says why). A setpoint that took longer than a
        period to compute (the process was not scheduled) is dropped, not sent stale: the
        autopilot keeps the last one, and so does the estimator."""
        import gc

        from drivers.errors import StreamStopped

        # A full garbage collection over everything imported (numpy, scipy, pymavlink) takes
        # 50-80 ms here, longer than the period: what exists now is frozen out of it.
        gc.collect()
        gc.freeze()
        period = self.cfg.dt
        due = self.clock()
        while not self._stopped:
            t = self.clock()
            tick = self.tick(t)
            if tick is not None:
                if self.clock() - t > period:
                    self.dropped += 1
                else:
                    try:
                        stream.send(tick.command)
                    except StreamStopped as exc:
                        self.fault = str(exc)
                        return
                    self.commit(tick)
            due += period
            wait = due - self.clock()
            if wait < -period:  # more than a period late: count it, do not burst to catch up
                self.late_ticks += 1
                due = self.clock()
                wait = 0.0
            await asyncio.sleep(max(0.0, wait))

    def stop(self) -> None:
        self._stopped = True

    async def follow(self, reference: Reference, seconds: float, *, override: Override | None = None,
                     pose_filter: PoseFilter | None = None) -> list[Tick]:
        """Fly ``reference`` (its time from now) for ``seconds`` s; the ticks of that phase."""
        n0 = len(self.ticks)
        self.phase_t0 = self.clock()
        self.reference, self.override, self.pose_filter = reference, override, pose_filter
        await asyncio.sleep(seconds)
        return self.ticks[n0:]

    def here(self) -> tuple[Vec3, float]:
        """Where the estimate says the drone is: position (m) and course (rad)."""
        if self.estimator is None:
            raise RuntimeError("no pose yet")
        s = self.estimator.state()
        return s.position, s.course
