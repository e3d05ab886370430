"""The station's servo control flying a SITL fake personality in one process, fast.

No sockets and no runtime: the per-autopilot :class:`ControlConfig` the runtime would pick
(config/control.toml [ardupilot] / [px4]), the estimator and controller, the driver's
own dialect encoder (the SET_ATTITUDE_TARGET the vehicle would get, bytes aside), and the
fake's pure :class:`~fakes.sitl.autopilot.Autopilot` (``handle`` / ``advance``) with its
physics knobs overridable (``yaw_lag_scale``, ``tilt_tau_scale``, ``yaw_sign``), so a
robustness sweep of dozens of flights runs in seconds. The mocap pose is the airframe's
truth (with the fake's noise) delayed by ``latency`` s, as a real mocap would be.
Used by tests/test_robustness.py; the MAVLink tests (tests/test_control_mavlink.py) fly
the same through real sockets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Callable

from pymavlink.dialects.v20 import ardupilotmega as mav

from groundstation.drivers import ardupilot, px4
from groundstation.fakes.sitl.autopilot import make_autopilot
from groundstation.fakes.sitl.config import load_settings
from groundstation import frames
from groundstation.control import make_controller
from groundstation.control.estimator import StateEstimator
from groundstation.control.models import ControlConfig, load_control_config
from groundstation.types import AttitudeCommand, NavSetpoint, Pose, Vec3

#: reference(t s) -> the navigator's setpoint and its acceleration (m/s^2)
Reference = Callable[[float], tuple[NavSetpoint, Vec3]]


@dataclass(frozen=True)
class Sample:
    """One control tick: time (s), the airframe's truth position (m) and heading (rad,
    ENU), the setpoint, and the command sent."""

    t: float
    position: Vec3
    heading: float
    roll: float
    pitch: float
    setpoint: NavSetpoint
    command: AttitudeCommand


def control_config(personality: str, **changes) -> ControlConfig:
    """The model the runtime flies this personality with (its dialect's table), changed."""
    cfg = load_control_config(autopilot=personality)
    if personality == "px4":
        cfg = replace(cfg, thrust_mode=True)
    return replace(cfg, **changes)


class InProcessFlight:
    """One drone under the station's control on a fake autopilot, stepped in sim time."""

    def __init__(self, personality: str, *, overrides: dict | None = None, cfg: ControlConfig | None = None,
                 start: Vec3 = (0.0, 0.0, 0.0), heading: float = 0.0, latency: float = 0.01,
                 seed: int = 0) -> None:
        over = {"ready_delay_s": 0.0, "home": list(start), "home_heading_deg": math.degrees(heading)}
        over.update(overrides or {})
        self.ap = make_autopilot(personality, load_settings(personality, overrides=over, seed=seed).autopilot)
        self.personality = personality
        self.cfg = cfg or control_config(personality)
        self.dialect = ardupilot.ArduPilotDialect() if personality == "ardupilot" else px4.PX4Dialect()
        self.controller = make_controller(self.cfg)
        self.latency = latency
        self.t = 0.0
        self.samples: list[Sample] = []
        self._truth: list[Pose] = []
        self.yaw = heading
        self.estimator: StateEstimator | None = None
        self.last: AttitudeCommand | None = None

    # -- the autopilot's side -------------------------------------------------------

    def _send(self, msg) -> None:
        self.ap.handle(msg, self.t)

    def _command(self, command: int, *p: float) -> None:
        p = list(p) + [0.0] * (7 - len(p))
        self._send(mav.MAVLink_command_long_message(1, 1, command, 0, *p))

    def _advance(self, dt: float) -> None:
        self.t += dt
        self.ap.advance(self.t)
        self._truth.append(self.ap.truth())
        del self._truth[:-200]

    def pose(self) -> Pose:
        """The mocap pose now: the truth ``latency`` s ago (stamped with its own time)."""
        want = self.t - self.latency
        for p in reversed(self._truth):
            if p.t <= want + 1e-9:
                return p
        return self._truth[0]

    def _setpoint(self, cmd: AttitudeCommand) -> None:
        if cmd.yaw is not None:
            self.yaw = frames.wrap_pi(cmd.yaw)
        msg = self.dialect.encode(cmd, self.yaw, int(self.t * 1000), 1, 1)
        self._send(msg)

    def arm(self) -> None:
        """Into the attitude mode and armed, as the driver does it (PX4: stream first)."""
        idle = AttitudeCommand(0.0, 0.0, 0.0, 0.0, 0.0, 0.0 if self.cfg.thrust_mode else None)
        self._advance(0.02)
        if self.personality == "ardupilot":
            self._command(mav.MAV_CMD_DO_SET_MODE, 1, 20)
            self._command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        else:
            for _ in range(75):  # 1.5 s of setpoints before OFFBOARD
                self._setpoint(idle)
                self._advance(self.cfg.dt)
            self._command(mav.MAV_CMD_DO_SET_MODE, 1, 6)
            self._command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        self._advance(self.cfg.dt)
        assert self.ap.armed, f"{self.personality} fake did not arm"

    # -- the station's side ----------------------------------------------------------

    def fly(self, reference: Reference, seconds: float) -> list[Sample]:
        """Fly ``reference`` for ``seconds``; the samples of this phase."""
        cfg = self.cfg
        out = []
        for _ in range(int(round(seconds / cfg.dt))):
            pose = self.pose()
            if self.estimator is None:
                self.estimator = StateEstimator(cfg, pose)
            est = self.estimator.step(self.t, self.last, pose)
            sp, acc = reference(self.t)
            cmd = self.controller.command(self.t, est, sp, acc)
            self._setpoint(cmd)
            self.last = cmd
            s = self.ap.state
            out.append(Sample(self.t, s.position, s.yaw, s.roll, s.pitch, sp, cmd))
            self._advance(cfg.dt)
        self.samples += out
        return out


# --- references ---------------------------------------------------------------------


def hover(position: Vec3, course: float) -> Reference:
    """Stay at ``position`` (m) facing ``course`` (rad)."""
    return lambda t: (NavSetpoint(t, position, (0.0, 0.0, 0.0), course), (0.0, 0.0, 0.0))


def orbit(center: Vec3, radius: float, speed: float, t0: float, height: float = 1.5,
          start_angle: float = -math.pi / 2) -> Reference:
    """Circle ``center`` at ``radius`` (m) and ``speed`` (m/s) from ``start_angle`` (rad,
    the bearing from the centre at ``t0``), the camera on the centre: the course turns at
    speed/radius (rad/s) the whole time."""
    w = speed / radius

    def ref(t: float):
        a = start_angle + w * (t - t0)
        x, y = center[0] + radius * math.cos(a), center[1] + radius * math.sin(a)
        v = (-speed * math.sin(a), speed * math.cos(a), 0.0)
        acc = (-speed * w * math.cos(a), -speed * w * math.sin(a), 0.0)
        course = math.atan2(center[1] - y, center[0] - x)
        return NavSetpoint(t, (x, y, height), v, frames.wrap_pi(course)), acc
    return ref


def yaw_error(s: Sample) -> float:
    """|heading - setpoint course| (rad), wrapped: how far the fixed camera is off its aim."""
    return abs(frames.wrap_pi(s.heading - s.setpoint.course))


def position_error(s: Sample) -> float:
    """|position - setpoint| (m)."""
    return math.dist(s.position, s.setpoint.position)


def turning(position: Vec3, course0: float, rate: float, t0: float) -> Reference:
    """Hover at ``position`` with the course turning at ``rate`` (rad/s) from ``course0`` at ``t0``."""
    return lambda t: (NavSetpoint(t, position, (0.0, 0.0, 0.0), frames.wrap_pi(course0 + rate * (t - t0))),
                      (0.0, 0.0, 0.0))


def ramp_lag(personality: str, overrides: dict | None = None, rate: float = math.radians(30.0)) -> float:
    """How far (s) the fake's yaw trails a quaternion yaw ramp at ``rate`` (rad/s), sent
    with no lead: the plant's own ``yaw_lag``, measured as the recordings measured it."""
    f = InProcessFlight(personality, overrides=overrides, cfg=control_config(personality, yaw_lag=0.0))
    f.arm()
    f.fly(hover((0.0, 0.0, 1.5), 0.0), 4.0)
    out = f.fly(turning((0.0, 0.0, 1.5), 0.0, rate, f.t), 4.0)
    last = [s for s in out if s.t >= out[-1].t - 1.0]
    return sum(frames.wrap_pi(s.setpoint.course - s.heading) for s in last) / len(last) / rate
