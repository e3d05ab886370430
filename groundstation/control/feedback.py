"""Full-state feedback on the estimated state, and the aim (TECHNICAL_NOTES 6.4).

Translation: gains from the discrete algebraic Riccati equation on the tilt-lag model of
:mod:`.models`; world virtual acceleration u~ = u_ff - L ([x^, v^, a^] - [x_r, v_r, a_r])
per axis with u_ff = (a_r + v_r/tau)/k, turned into roll/pitch IN THE FRAME OF THE YAW
THAT IS SENT (real autopilots turn the thrust vector to the target's at once and the yaw
after it, so the tilt must be meant about the target yaw, not the measured one), saturated
to the tilt limit, the position error limited so that it asks for at most ``max_speed``.

Aim (:func:`aim`): the absolute course the camera needs, led by the inverse of the
autopilot's yaw loop to second order (its measured lag behind a yaw ramp, ``yaw_lag``
times the course rate, plus ``yaw_lag2`` times the course acceleration; both from
:class:`CourseTracker`), with the course rate as body yaw-rate feed-forward where
configured. The station closes no yaw loop of its own: the autopilot's attitude loop
tracks an absolute target, and nothing the station integrates can drift away from the
real yaw; the lead is feed-forward only, so a wrong yaw model cannot destabilise it.
Altitude through the climb-rate model. No integral state, so saturation cannot wind
anything up; the returned (saturated) command is the one to feed :meth:`StateEstimator.step`.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import solve_discrete_are

from groundstation.control.estimator import EstimatedState
from groundstation.control.models import ControlConfig, HoverThrust, tilt_axis, vertical_model
from groundstation.frames import wrap_pi
from groundstation.kalman import constant_acceleration, predict3, update3, white_jerk_q
from groundstation.types import AttitudeCommand, NavSetpoint, Vec3


def dlqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Discrete LQR gain L = (R + B'PB)^-1 B'PA with P from ``solve_discrete_are``."""
    P = solve_discrete_are(A, B, Q, R)
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)


def course_error(course: float, reference: float) -> float:
    """course - reference (rad), wrapped to [-pi, pi): the short way across +-180 deg."""
    return wrap_pi(course - reference)


def clamp(v: float, limit: float) -> float:
    """``v`` limited to [-limit, limit]."""
    return max(-limit, min(limit, v))


def saturate_body_accel(u_b: tuple[float, float], g: float, max_tilt: float) -> tuple[float, float]:
    """(a_fwd, a_left) (m/s^2) scaled down, direction kept, so neither tilt exceeds ``max_tilt``."""
    a_max = g * math.tan(max_tilt)
    biggest = max(abs(u_b[0]), abs(u_b[1]))
    if biggest <= a_max:
        return u_b
    s = a_max / biggest
    return u_b[0] * s, u_b[1] * s


def attitude_from_world_accel(a_world: tuple[float, float], course: float, g: float,
                              max_tilt: float) -> tuple[float, float, tuple[float, float]]:
    """Aviation (roll, pitch) (rad) for a horizontal world acceleration (m/s^2) at ``course``
    (rad): u_b = R(c)' a, saturated, then pitch = atan(-a_fwd/g), roll = atan(-a_left/g)
    (forward needs nose down, left needs left side down). Also returns the saturated u_b."""
    cc, sc = math.cos(course), math.sin(course)  # R(c)' a, in scalars (this runs every tick)
    fwd, left = cc * a_world[0] + sc * a_world[1], -sc * a_world[0] + cc * a_world[1]
    fwd, left = saturate_body_accel((fwd, left), g, max_tilt)
    return math.atan(-left / g), math.atan(-fwd / g), (fwd, left)


class CourseRate:
    """The course reference's rate (rad/s) by differencing successive setpoints' courses
    (wrapped), each difference limited to ``limit`` (rad/s: a course step is not a turn)
    and low-passed over ``tau`` (s): the navigator gives a course, not its rate."""

    def __init__(self, tau: float = 0.1, limit: float = math.radians(90.0)) -> None:
        self.tau = tau
        self.limit = limit
        self.rate = 0.0
        self._last: tuple[float, float] | None = None

    def update(self, t: float, course: float) -> float:
        if self._last is not None and t > self._last[0]:
            dt = t - self._last[0]
            raw = clamp(wrap_pi(course - self._last[1]) / dt, self.limit)
            self.rate += min(1.0, dt / self.tau) * (raw - self.rate)
        self._last = (t, course)
        return self.rate


class CourseTracker:
    """The course reference's rate (rad/s) and acceleration (rad/s^2) from the successive
    setpoints' courses: a Kalman filter on [course, rate, acceleration] with white-jerk
    process noise ``jerk`` (rad/s^3) measured by the course (jitter ``sigma``, rad). The
    navigator gives a course, not its derivatives; differencing and low-passing them (the
    older :class:`CourseRate`) lags the rate by its time constant and has no acceleration
    at all, so the aim came late into every turn and overshot out of it. An innovation
    beyond ``step`` (rad) is a course step, not a turn: the course is reset to it, the rate
    and acceleration kept; so is a gap beyond ``max_gap`` (s). Plain floats (groundstation/kalman.py)."""

    def __init__(self, jerk: float = 20.0, sigma: float = math.radians(0.3),
                 step: float = math.radians(15.0), max_gap: float = 0.5) -> None:
        self.jerk, self.sigma, self.step, self.max_gap = jerk, sigma, step, max_gap
        self.course = self.rate = self.accel = 0.0
        self.t: float | None = None
        self._P = (sigma * sigma, 0.0, 0.0, 1.0, 0.0, 10.0)  # upper triangle (groundstation/kalman.py)

    def _reset(self, t: float, course: float) -> None:
        self.t, self.course = t, course
        self._P = (self.sigma * self.sigma, 0.0, 0.0, 1.0, 0.0, 10.0)

    def update(self, t: float, course: float) -> tuple[float, float]:
        """(rate rad/s, acceleration rad/s^2) after the course (rad) at ``t`` (s)."""
        if self.t is None or t - self.t > self.max_gap:
            self._reset(t, course)
            self.rate = self.accel = 0.0
            return self.rate, self.accel
        dt = t - self.t
        if dt <= 0.0:
            return self.rate, self.accel
        self.t = t
        # predict: x = F x, P = F P F' + Q (constant acceleration, white jerk)
        c = self.course + dt * self.rate + 0.5 * dt * dt * self.accel
        r = self.rate + dt * self.accel
        a = self.accel
        P = predict3(self._P, constant_acceleration(dt), white_jerk_q(dt, self.jerk * self.jerk))
        innovation = wrap_pi(course - c)
        if abs(innovation) > self.step:  # a step, not a turn
            self.course, self.rate, self.accel, self._P = wrap_pi(course), r, a, P
            return self.rate, self.accel
        x = [c, r, a]
        self._P = update3(P, (x,), ((c + innovation,),), (self.sigma * self.sigma,))
        self.course, self.rate, self.accel = wrap_pi(x[0]), x[1], x[2]
        return self.rate, self.accel


def aim(course: float, course_rate: float, cfg: ControlConfig,
        course_accel: float = 0.0) -> tuple[float, float]:
    """(yaw to send rad, body yaw-rate feed-forward rad/s) for a camera that must point
    along ``course`` (rad, ENU) turning at ``course_rate`` (rad/s) and speeding its turn up
    at ``course_accel`` (rad/s^2): the course led by the inverse of the autopilot's yaw loop
    to second order, ``yaw_lag`` x the rate (its ramp lag) + ``yaw_lag2`` x the acceleration
    (the lag of a turn's onset and end: models.lead_series), so its yaw arrives on the
    course, not behind it on the way in and past it on the way out; the rate limited to
    ``max_yaw_rate``, the acceleration to ``max_yaw_accel``; the feed-forward only with
    ``yaw_rate_ff``."""
    rate = clamp(course_rate, cfg.max_yaw_rate)
    accel = clamp(course_accel, cfg.max_yaw_accel)
    return wrap_pi(course + cfg.yaw_lag * rate + cfg.yaw_lag2 * accel), (rate if cfg.yaw_rate_ff else 0.0)


class ThrustLoop:
    """Climb-rate command -> thrust (0..1) for thrust autopilots, with the online hover-thrust
    estimate: each call first learns from the previous tick (the thrust sent then, and the
    vertical acceleration the estimate showed since), then asks for the vertical
    acceleration the climb-rate model expects, (k_z u - vz^)/tau_z."""

    def __init__(self, cfg: ControlConfig) -> None:
        self.cfg = cfg
        self.hover = HoverThrust(cfg.hover_thrust, cfg.hover_tau)
        self._prev: tuple[float, float, float, float] | None = None  # t, vz, thrust, tilt cos

    def thrust(self, t: float, est: EstimatedState, climb: float, roll: float, pitch: float) -> float | None:
        """The thrust at ``t`` (s), or None unless ``thrust_mode``."""
        cfg = self.cfg
        if not cfg.thrust_mode:
            return None
        vz = est.velocity[2]
        if self._prev is not None and t > self._prev[0]:
            t0, vz0, thrust0, cos0 = self._prev
            self.hover = self.hover.update(thrust0, cos0, (vz - vz0) / (t - t0), t - t0, cfg.g)
        tilt_cos = math.cos(roll) * math.cos(pitch)
        out = self.hover.thrust_for((cfg.k_climb * climb - vz) / cfg.tau_climb, tilt_cos, cfg.g)
        self._prev = (t, vz, out, tilt_cos)
        return out


#: m/s^3: the reference's tilt-acceleration rate fed forward is limited to this (a
#: setpoint's acceleration step, a new shot, is not a rate to lead)
JERK_LIMIT = 10.0


class LqrController:
    """Discrete LQR tracking of a :class:`NavSetpoint` (gains computed once from ``cfg``)."""

    def __init__(self, cfg: ControlConfig) -> None:
        self.cfg = cfg
        # gains as Python floats: numpy scalar arithmetic is slow in the 50 Hz tick
        A, B = tilt_axis(cfg.dt, cfg.tau, cfg.k, cfg.tau_tilt)
        self.L = dlqr(A, B, np.diag([cfg.lqr_q_pos, cfg.lqr_q_vel, cfg.lqr_q_acc]),
                      np.array([[cfg.lqr_r]])).ravel().tolist()
        self.e_max = cfg.max_speed * self.L[1] / self.L[0]  # m, position error at max_speed
        Az, Bz = vertical_model(cfg.dt, cfg.tau_climb, cfg.k_climb)
        self.L_z = dlqr(Az, Bz, np.diag([cfg.lqr_q_z, cfg.lqr_q_vz]), np.array([[cfg.lqr_r_z]])).ravel().tolist()
        self.thrust_loop = ThrustLoop(cfg)
        self.course_ref = CourseTracker(cfg.course_jerk_noise, cfg.sigma_course, cfg.course_step)
        self._a_ref: tuple[float, list[float]] | None = None  # (t, the last tick's a_r per axis)

    def command(self, t: float, est: EstimatedState, sp: NavSetpoint, accel: Vec3 = (0.0, 0.0, 0.0),
                course_rate: float | None = None, course_accel: float | None = None) -> AttitudeCommand:
        """The saturated command at ``t`` (s) for setpoint ``sp`` with reference acceleration
        ``accel`` (m/s^2, ENU) as feed-forward and the course's rate (rad/s) and acceleration
        (rad/s^2) (None: tracked from the setpoints' courses; a rate given alone: no
        acceleration)."""
        cfg, L = self.cfg, self.L
        rate, c_acc = self.course_ref.update(t, sp.course)
        if course_rate is not None:
            rate, c_acc = course_rate, 0.0 if course_accel is None else course_accel
        elif course_accel is not None:
            c_acc = course_accel
        yaw, yaw_rate = aim(sp.course, rate, cfg, c_acc)
        # u = ff - L1 (v - v_r + (L0/L1) e) - L2 (a - a_r): far away, (L0/L1) e is a speed
        # demand; it is limited to max_speed so a drone is not flung at a distant target
        ex, ey = est.position[0] - sp.position[0], est.position[1] - sp.position[1]
        e = math.hypot(ex, ey)
        if e > self.e_max:
            ex, ey = ex * self.e_max / e, ey * self.e_max / e
        a_world = []
        # the reference's tilt acceleration a_r = accel + v_r / tau and its rate (m/s^3),
        # by difference over the last tick: the autopilot's tilt lags its command by
        # tau_tilt, so the command leads a_r by tau_tilt x its rate (u_ff = (a_r + tau_tilt
        # a_r') / k: the reference then satisfies the model and a walker's corner is
        # tracked on the setpoint, not 0.1-0.2 m behind it)
        a_refs = [accel[i] + sp.velocity[i] / cfg.tau for i in range(2)]
        prev = self._a_ref
        rates = [0.0, 0.0]
        if prev is not None and 0.0 < t - prev[0] <= 2.5 * cfg.dt:
            rates = [clamp((a_refs[i] - prev[1][i]) / (t - prev[0]), JERK_LIMIT) for i in range(2)]
        self._a_ref = (t, a_refs)
        for i, err in enumerate((ex, ey)):
            a_ref = a_refs[i]
            a_world.append((a_ref + cfg.tau_tilt * rates[i]) / cfg.k - L[0] * err
                           - L[1] * (est.velocity[i] - sp.velocity[i]) - L[2] * (est.acceleration[i] - a_ref))
        roll, pitch, _ = attitude_from_world_accel((a_world[0], a_world[1]), yaw, cfg.g, cfg.max_tilt)
        climb = (sp.velocity[2] / cfg.k_climb - self.L_z[0] * (est.position[2] - sp.position[2])
                 - self.L_z[1] * (est.velocity[2] - sp.velocity[2]))
        climb = clamp(climb, cfg.max_climb_rate)
        thrust = self.thrust_loop.thrust(t, est, climb, roll, pitch)
        return AttitudeCommand(t, roll, pitch, yaw_rate, climb, thrust, yaw)
