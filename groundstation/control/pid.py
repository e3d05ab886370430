"""Cascaded PID position controller, the structure of ArduPilot's AC_PosControl (baseline).

Position error -P-> velocity demand (plus the setpoint's velocity, limited) -PID-> world
acceleration (plus the reference acceleration) -> tilt, as :mod:`.feedback` does. The
velocity integrator is clamped and frozen while the acceleration saturates (no wind-up).
The aim is :func:`~.feedback.aim` (an absolute course for the autopilot to track) and the
tilt is meant about the yaw that is sent, as in the LQR; altitude: P plus the setpoint's
climb rate. Same interface as :class:`~.feedback.LqrController`.
"""

from __future__ import annotations

import math

from groundstation.control.estimator import EstimatedState
from groundstation.control.feedback import CourseRate, ThrustLoop, aim, attitude_from_world_accel, clamp
from groundstation.control.models import ControlConfig
from groundstation.types import AttitudeCommand, NavSetpoint, Vec3


class PidController:
    """Cascaded P / PID tracking of a :class:`NavSetpoint`; holds the integrator and the
    previous velocity error (for D), advanced once per call of :meth:`command`."""

    def __init__(self, cfg: ControlConfig) -> None:
        self.cfg = cfg
        self.integral = [0.0, 0.0]  # m/s^2, world x, y
        self._prev_err: list[float] | None = None
        self._prev_t: float | None = None
        self.thrust_loop = ThrustLoop(cfg)
        self.course_rate = CourseRate(limit=cfg.max_yaw_rate)

    def command(self, t: float, est: EstimatedState, sp: NavSetpoint, accel: Vec3 = (0.0, 0.0, 0.0),
                course_rate: float | None = None) -> AttitudeCommand:
        """The saturated command at ``t`` (s); see :meth:`LqrController.command`."""
        cfg = self.cfg
        rate = self.course_rate.update(t, sp.course)
        yaw, yaw_rate = aim(sp.course, rate if course_rate is None else course_rate, cfg)
        dt = cfg.dt if self._prev_t is None else max(1e-4, t - self._prev_t)
        # position P -> velocity demand, limited in magnitude
        v_dem = [sp.velocity[i] + cfg.pid_pos_p * (sp.position[i] - est.position[i]) for i in range(2)]
        speed = math.hypot(*v_dem)
        if speed > cfg.max_speed:
            v_dem = [v * cfg.max_speed / speed for v in v_dem]
        err = [v_dem[i] - est.velocity[i] for i in range(2)]
        d = [0.0, 0.0] if self._prev_err is None else [(err[i] - self._prev_err[i]) / dt for i in range(2)]
        a_unsat = [accel[i] + cfg.pid_vel_p * err[i] + self.integral[i] + cfg.pid_vel_d * d[i] for i in range(2)]
        roll, pitch, u_b = attitude_from_world_accel((a_unsat[0], a_unsat[1]), yaw, cfg.g, cfg.max_tilt)
        cc, sc = math.cos(yaw), math.sin(yaw)
        a_sat = (cc * u_b[0] - sc * u_b[1], sc * u_b[0] + cc * u_b[1])  # R(c) u_b
        # anti-windup: integrate only while unsaturated, or when it unwinds
        saturated = math.hypot(a_sat[0] - a_unsat[0], a_sat[1] - a_unsat[1]) > 1e-9
        for i in range(2):
            if not saturated or err[i] * self.integral[i] < 0.0:
                self.integral[i] = clamp(self.integral[i] + cfg.pid_vel_i * err[i] * dt, cfg.pid_vel_imax)
        self._prev_err, self._prev_t = err, t
        climb = clamp(sp.velocity[2] + cfg.pid_z_p * (sp.position[2] - est.position[2]), cfg.max_climb_rate)
        thrust = self.thrust_loop.thrust(t, est, climb, roll, pitch)
        return AttitudeCommand(t, roll, pitch, yaw_rate, climb, thrust, yaw)
