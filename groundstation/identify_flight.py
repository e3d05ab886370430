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
from typing import Any, Sequence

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


async def wait_for_pose(poses: Any, ready_timeout: float, out=sys.stdout):
    """The vehicle's first pose, waiting up to ``ready_timeout`` s for a booting autopilot
    (said once)."""
    try:
        return await poses.wait(min(5.0, ready_timeout))
    except TimeoutError:
        print(f"waiting up to {ready_timeout:g} s for the autopilot's pose (LOCAL_POSITION_NED + ATTITUDE): "
              "it may still be booting", file=out, flush=True)
        return await poses.wait(max(0.0, ready_timeout - 5.0))


async def fly_step_tests(url: str, log_path: str | Path, *, config_dir: str | Path | None = None,
                         drone: str = "drone", altitude: float = 1.5, plan: Sequence[StepTest] | None = None,
                         slack: float | None = None, ready_timeout: float = 120.0, hold: Hold | None = None,
                         out=sys.stdout) -> None:
    """Connect to ``url``, wait for it to be ready, take off ``altitude`` m, fly ``plan``
    (default: :func:`default_plan`) on the conservative hold, log every tick and step to
    ``log_path``, land."""
    from dataclasses import replace

    from drivers.vehicle import Vehicle
    from groundstation.control.models import load_control_config
    from groundstation.flight import VehiclePoses, take_off
    from groundstation.flightlog import FlightLog, encode_command, encode_pose

    vehicle = await Vehicle.connect(url, config_dir=config_dir, timeout=10.0)
    poses = VehiclePoses(vehicle)
    try:
        thrust = vehicle.dialect.name == "px4" or bool(getattr(vehicle.dialect, "thrust_is_thrust", False))
        ap = vehicle.dialect.name if vehicle.dialect.name in ("ardupilot", "px4") else None
        cfg = load_control_config(config_dir, ap)
        hold = hold or Hold(hover=cfg.hover_thrust)
        plan = tuple(plan if plan is not None else default_plan(thrust))
        clock = vehicle.transport.clock
        await wait_for_pose(poses, ready_timeout, out)
        with FlightLog(log_path, {"what": "identification step tests", "url": url, "drone": drone,
                                  "autopilot": vehicle.dialect.name}, t=clock()) as log:
            await take_off(vehicle, poses, altitude, ready_timeout=ready_timeout)
            print(f"took off to {altitude:g} m; flying {len(plan)} step tests on the conservative hold",
                  file=out, flush=True)
            here = poses.pose
            home, yaw = tuple(here.position), here.heading
            schedule, t_next = [], clock() + 2.0
            for test in plan:
                schedule.append((t_next, test))
                t_next += test.duration + test.rest
            end = t_next
            state = {"yaw": yaw}
            async with vehicle.attitude_stream(slack=slack) as stream:
                first, mode = True, None
                while clock() < end:
                    now = clock()
                    pose, vel = poses.pose, poses.velocity or (0.0, 0.0, 0.0)
                    cmd = hold_command(now, pose, vel, home, state["yaw"], hold, thrust, cfg.g)
                    for t0, test in schedule:
                        if t0 <= now <= t0 + test.duration + test.rest:
                            if (t0, test) not in state.get("done", ()):
                                state.setdefault("done", set()).add((t0, test))
                                state["yaw0"] = state["yaw"]
                                log.append({"kind": "step", "t": now, "drone": drone, "axis": test.axis,
                                            "amplitude": test.amplitude, "duration": test.duration,
                                            "level": test.level})
                                state["t0"] = now
                            cmd = step_command(test, now - state["t0"], cmd, state["yaw0"])
                            if test.axis == "yaw_ramp":
                                state["yaw"] = state["yaw0"] + test.amplitude * min(now - state["t0"], test.duration)
                            break
                    stream.send(cmd)
                    log.append({"kind": "tick", "t": now, "drone": drone, "pose": encode_pose(pose),
                                "command": encode_command(cmd)})
                    if first:  # the mode is asked for while the stream runs (it must not wait)
                        mode = asyncio.ensure_future(vehicle.set_mode(vehicle.dialect.attitude_mode))
                        first = False
                    elif mode is not None and mode.done():
                        mode.result()  # a refused mode change ends the flight with its reason
                        mode = None
                    await asyncio.sleep(max(0.0, cfg.dt - (clock() - now)))
            await vehicle.land()
    finally:
        poses.close()
        await vehicle.close()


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
