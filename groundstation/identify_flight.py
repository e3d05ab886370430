"""``identify --fly``: the step tests flown on an unknown vehicle (the imperative shell).

The vehicle is unknown, so nothing here depends on the model being identified: between
and around the tests a conservative hold of its own flies the drone (:func:`hold_command`:
a low-gain position PD on the vehicle's own LOCAL_POSITION_NED, tilt at most 8 deg, the
absolute yaw held by the autopilot's attitude loop, height by a clamped climb rate or, on
a thrust autopilot, the shipped hover thrust with a small PD). The steps are small: tilt
5 deg (roll and pitch, both signs, 1.2 s, then 0.5 s level), yaw ramps of 30 deg/s for 2 s
given only as the quaternion's yaw, climb-rate steps of +-0.5 m/s for 1.5 s (ArduPilot) or
thrust steps of +-0.05 for 1 s (PX4). Every tick (the pose, the command sent) and every
step goes to the flight log; :func:`groundstation.control.identify.log_responses` reads it.

A booting autopilot is waited for (its pose, its arming) for up to ``ready_timeout`` s,
saying once that it waits.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from groundstation.types import AttitudeCommand, Pose, Vec3


@dataclass(frozen=True)
class StepTest:
    """One step: ``axis`` (a :data:`~groundstation.control.identify.STEP_AXES` name) at
    ``amplitude`` (rad, rad/s, m/s or thrust change) for ``duration`` s, then ``rest`` s of
    hold (the first ``level`` s of it level, for a tilt step)."""

    axis: str
    amplitude: float
    duration: float
    rest: float
    level: float = 0.5


_TILT, _RAMP = math.radians(5.0), math.radians(30.0)
TILT_PLAN = (StepTest("roll", _TILT, 1.2, 3.0), StepTest("roll", -_TILT, 1.2, 3.0),
             StepTest("pitch", _TILT, 1.2, 3.0), StepTest("pitch", -_TILT, 1.2, 3.0))
YAW_PLAN = (StepTest("yaw_ramp", _RAMP, 2.0, 2.5), StepTest("yaw_ramp", -_RAMP, 2.0, 2.5))
CLIMB_PLAN = (StepTest("climb_rate", 0.5, 1.5, 3.0), StepTest("climb_rate", -0.5, 1.5, 3.0))
THRUST_PLAN = (StepTest("thrust", 0.05, 1.0, 3.0), StepTest("thrust", -0.05, 1.0, 3.0))


def default_plan(thrust: bool) -> tuple[StepTest, ...]:
    """The step tests for a climb-rate (ArduPilot) or thrust (PX4) autopilot."""
    return TILT_PLAN + YAW_PLAN + (THRUST_PLAN if thrust else CLIMB_PLAN)


@dataclass(frozen=True)
class Hold:
    """The conservative hold's gains (pure data): horizontal a = -kp e - kd v (1/s^2, 1/s),
    tilt at most ``max_tilt`` rad; climb rate = kz e_z within +-``max_climb`` m/s; on thrust
    T = hover (1 + (kz_t e_z - kv_t vz)/g) / cos tilt."""

    kp: float = 0.8
    kd: float = 1.4
    max_tilt: float = math.radians(8.0)
    kz: float = 1.0
    max_climb: float = 0.4
    kz_t: float = 1.0
    kv_t: float = 1.5
    hover: float = 0.5


def hold_command(t: float, pose: Pose, velocity: Vec3, home: Vec3, yaw: float, hold: Hold, thrust: bool,
                 g: float = 9.80665) -> AttitudeCommand:
    """The hold's command at ``t`` (s) for the vehicle's pose and velocity (m/s, ENU), held
    at ``home`` (m, ENU) facing ``yaw`` (rad, ENU): roll/pitch in the body of the SENT yaw."""
    ax = -hold.kp * (pose.position[0] - home[0]) - hold.kd * velocity[0]
    ay = -hold.kp * (pose.position[1] - home[1]) - hold.kd * velocity[1]
    c, s = math.cos(yaw), math.sin(yaw)
    fwd, left = c * ax + s * ay, -s * ax + c * ay
    lim = hold.max_tilt
    pitch = max(-lim, min(lim, -math.atan2(fwd, g)))
    roll = max(-lim, min(lim, -math.atan2(left, g)))
    ez = home[2] - pose.position[2]
    if thrust:
        az = hold.kz_t * ez - hold.kv_t * velocity[2]
        level = hold.hover * (1.0 + az / g) / max(0.5, math.cos(roll) * math.cos(pitch))
        return AttitudeCommand(t, roll, pitch, 0.0, 0.0, min(1.0, max(0.0, level)), yaw)
    climb = max(-hold.max_climb, min(hold.max_climb, hold.kz * ez))
    return AttitudeCommand(t, roll, pitch, 0.0, climb, None, yaw)


def step_command(test: StepTest, since: float, base: AttitudeCommand, yaw0: float) -> AttitudeCommand:
    """The hold's command ``base`` with the step of ``test`` applied ``since`` s into it."""
    from dataclasses import replace

    if test.axis in ("roll", "pitch"):
        if since <= test.duration + test.level:  # the step, then level: horizontally open loop
            angle = test.amplitude if since <= test.duration else 0.0
            return replace(base, roll=angle if test.axis == "roll" else 0.0,
                           pitch=angle if test.axis == "pitch" else 0.0, yaw=yaw0)
        return replace(base, yaw=yaw0)
    if test.axis == "yaw_ramp":
        yaw = yaw0 + test.amplitude * min(max(0.0, since), test.duration)
        return replace(base, roll=0.0, pitch=0.0, yaw=yaw) if since <= test.duration else replace(base, yaw=yaw)
    if since > test.duration:
        return base
    if test.axis == "climb_rate":
        return replace(base, climb_rate=test.amplitude)
    return replace(base, thrust=(base.thrust or 0.0) + test.amplitude)


class StepProgram:
    """The step tests as a command program for the runtime's per-drone loop
    (:attr:`groundstation.runtime.DroneLoop.program`): the conservative hold at ``home``
    (captured at the first call: the pose then, at ``altitude``), and once :meth:`start`
    gave the time, each test of ``plan`` in turn; ``on_step`` gets one flight-log record
    per test as it begins (what the fitters read). ``done`` once the last rest is over."""

    def __init__(self, plan: Sequence[StepTest], hold: Hold, thrust: bool, altitude: float, g: float = 9.80665,
                 on_step=None, drone: str = "drone") -> None:
        self.plan, self.hold, self.thrust, self.altitude, self.g = tuple(plan), hold, thrust, altitude, g
        self.on_step = on_step
        self.drone = drone
        self.home: Vec3 | None = None
        self.yaw = 0.0
        self.schedule: list[tuple[float, StepTest]] = []
        self.end: float | None = None
        self._running: tuple[float, StepTest, float] | None = None  # (t0, test, yaw at its start)

    def start(self, t: float, lead: float = 2.0) -> None:
        """Schedule the plan from ``t + lead`` (s)."""
        t_next = t + lead
        for test in self.plan:
            self.schedule.append((t_next, test))
            t_next += test.duration + test.rest
        self.end = t_next

    def done(self, t: float) -> bool:
        return self.end is not None and t >= self.end

    def __call__(self, t: float, pose: Pose, velocity: Vec3) -> AttitudeCommand:
        if self.home is None:
            self.home = (pose.position[0], pose.position[1], self.altitude)
            self.yaw = pose.heading
        cmd = hold_command(t, pose, velocity, self.home, self.yaw, self.hold, self.thrust, self.g)
        for t0, test in self.schedule:
            if t0 <= t <= t0 + test.duration + test.rest:
                if self._running is None or self._running[0] != t0:
                    self._running = (t0, test, self.yaw)
                    if self.on_step is not None:
                        self.on_step({"kind": "step", "t": t, "drone": self.drone, "axis": test.axis,
                                      "amplitude": test.amplitude, "duration": test.duration,
                                      "level": test.level})
                since, yaw0 = t - t0, self._running[2]
                cmd = step_command(test, since, cmd, yaw0)
                if test.axis == "yaw_ramp":
                    self.yaw = yaw0 + test.amplitude * min(since, test.duration)
                break
        return cmd


async def _until(clock, condition, timeout: float, what: str) -> None:
    end = clock.now() + timeout
    while not condition():
        if clock.now() > end:
            raise TimeoutError(f"{what} within {timeout:g} s")
        await clock.sleep(0.05)


async def fly_step_tests(url: str, log_path: str | Path, *, config_dir: str | Path | None = None,
                         drone: str = "drone", altitude: float = 1.5, plan: Sequence[StepTest] | None = None,
                         slack: float | None = None, ready_timeout: float = 120.0, hold: Hold | None = None,
                         out=sys.stdout) -> None:
    """Connect to ``url`` and fly the step tests through the station's own per-drone loop
    (groundstation/runtime.py: the same take-off, arming, supervisor, setpoint stream and
    flight log as ``fly``), the drone's pose from its own LOCAL_POSITION_NED/ATTITUDE:
    wait for it to be ready, take off ``altitude`` m on the conservative hold, fly ``plan``
    (default: :func:`default_plan`), land; every tick and step in ``log_path``."""
    from dataclasses import replace

    from groundstation.drivers.vehicle import Vehicle
    from groundstation.clock import Clock
    from groundstation.config import load_config
    from groundstation.runtime import DroneConfig, Runtime, load_station_config

    base = load_station_config(config_dir)
    dc = DroneConfig(drone, drone, "", url)
    cfg = replace(base, drones=(dc,), actors=(), arm_wait=ready_timeout)
    clock = Clock(1.0)
    vehicle = await Vehicle.connect(url, config_dir=config_dir, timeout=10.0)
    try:
        rt = Runtime(cfg, load_config(config_dir), clock, config_dir=None if config_dir is None else str(config_dir),
                     log_path=Path(log_path), stream_slack=4.0 if slack is None else slack,
                     meta={"what": "identification step tests", "url": url, "drone": drone,
                           "autopilot": vehicle.dialect.name})
    except BaseException:
        await vehicle.close()
        raise
    d = rt.add_drone(dc, vehicle)
    # the station's own events (pre-arm waits, safety) on the operator's screen
    rt.event_listeners.append(lambda t, who, level, message: print(f"{level}: {message}", file=out, flush=True)
                              if level != "info" or "waiting" in message else None)
    thrust = d.control_config.thrust_mode
    program = StepProgram(plan if plan is not None else default_plan(thrust),
                          hold or Hold(hover=d.control_config.hover_thrust), thrust, altitude, d.control_config.g,
                          on_step=rt.flightlog.append if rt.flightlog is not None else None, drone=drone)
    rt.vehicle_pose = {drone}
    try:
        await rt.start()
        posed = lambda: drone in rt.world(clock.now()).bodies  # noqa: E731
        try:
            await _until(clock, posed, min(5.0, ready_timeout), "no pose")
        except TimeoutError:
            print(f"waiting up to {ready_timeout:g} s for the autopilot's pose (LOCAL_POSITION_NED + ATTITUDE): "
                  "it may still be booting", file=out, flush=True)
            await _until(clock, posed, ready_timeout, "no LOCAL_POSITION_NED + ATTITUDE from the vehicle")
        d.program = program
        reply = await rt.execute(f"takeoff {altitude:g}", drone)
        if not reply.ok:
            raise RuntimeError(reply.message)
        height = lambda: (p := d.drone_pose(rt.world(clock.now()))) is not None and p.position[2] >= altitude - 0.15  # noqa: E731
        await _until(clock, height, 20.0, f"not at {altitude:g} m")
        print(f"took off to {altitude:g} m; flying {len(program.plan)} step tests on the conservative hold",
              file=out, flush=True)
        program.start(clock.now())
        await _until(clock, lambda: program.done(clock.now()) or d.phase != "flying",
                     (program.end or 0.0) - clock.now() + 5.0, "the step tests did not end")
        if d.phase != "flying":
            raise RuntimeError(f"the flight ended before the step tests did ({d.safety_label}: "
                               f"{rt.events[-1][3] if rt.events else ''})")
        await rt.execute("land", drone)
        await _until(clock, lambda: d.phase == "ground", 30.0, "not landed and disarmed")
    finally:
        await rt.stop()


def fly_from_cli(args: argparse.Namespace) -> int:
    """``identify --fly``: 0 when flown, 2 on bad options, 1 when the flight failed."""
    from groundstation.config import ConfigError

    if not args.log_out:
        print("error: --fly needs --log FILE (where the step tests are logged)", file=sys.stderr)
        return 2
    if args.slack is not None and args.slack < 0:
        print(f"error: --slack must not be negative, got {args.slack}", file=sys.stderr)
        return 2
    if args.altitude <= 0.3:
        print(f"error: --altitude must be above 0.3 m, got {args.altitude}", file=sys.stderr)
        return 2
    if args.ready_timeout <= 0:
        print(f"error: --ready-timeout must be positive, got {args.ready_timeout}", file=sys.stderr)
        return 2
    try:
        asyncio.run(fly_step_tests(args.fly, args.log_out, config_dir=args.config, drone=args.drone or "drone",
                                   altitude=args.altitude, slack=args.slack, ready_timeout=args.ready_timeout))
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - a failed flight is one line, not a traceback
        print(f"error: step tests on {args.fly} failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    return 0
