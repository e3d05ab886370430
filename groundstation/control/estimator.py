"""Kalman estimation of the drone's state from mocap pose (TECHNICAL_NOTES 6.3).

Three Kalman filters: translation [x, vx, ax, y, vy, ay] over the tilt-lag model of
:mod:`.models` (input: the commanded tilt acceleration in the body of the yaw that was
sent, rotated into the world), measured by the mocap position and, from the pose's roll
and pitch, the tilt acceleration itself (so a wrong tilt lag in the model is corrected by
what the drone really does); course [c, omega] as a constant-rate model measured by the
mocap heading, with no input at all (the autopilot flies the yaw: no yaw model to be
wrong); vertical [z, vz] over the climb-rate lag. Each control tick calls
:meth:`StateEstimator.step` with the time, the command that was actually sent (the
saturated one) and the mocap pose of this tick or None; a missing or late pose is a
predict without update. The course innovation is wrapped to [-pi, pi).

The filters are filterpy's ``KalmanFilter`` (predict, then the update) written out in
plain floats, as the tracker's (groundstation/world.py): the translation's two axes share
their model, noises and initial covariance, so they share one 3x3 covariance for all
time; the models are chains of integrators (upper-triangular transitions) and every
covariance is kept as its upper triangle (P - K S K', equal to filterpy's Joseph form for
the optimal gain). ``tests/test_estimator_filter.py`` runs filterpy's filters beside them and
asks for the same numbers to 1e-9; the ticks no longer pay numpy's and filterpy's
per-call costs on 3x3 matrices (issue 15: ~77 of the ~97 microseconds of
estimator + controller were filterpy's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from groundstation import frames
from groundstation.control.models import (ControlConfig, body_accel_from_attitude, tilt_axis, vertical_model)
from groundstation.frames import wrap_pi
from groundstation.kalman import predict2, predict3, update2, update3, upper_triangle, white_acceleration_q
from groundstation.types import AttitudeCommand, Pose, Vec3

@dataclass(frozen=True)
class EstimatedState:
    """The estimate at time ``t`` (s): position (m), velocity (m/s) in world ENU, course
    (rad, CCW from +x, in [-pi, pi)) and course rate (rad/s); ``updated`` False when this
    tick had no usable mocap frame."""

    t: float
    position: Vec3
    velocity: Vec3
    course: float
    course_rate: float
    updated: bool = True
    acceleration: tuple[float, float] = (0.0, 0.0)  # m/s^2, the tilt acceleration (world x, y)


def tilt_acceleration(orientation: frames.Quat, g: float) -> tuple[float, float]:
    """The horizontal world acceleration (m/s^2) a body tilted as ``orientation``
    (q_ENU<-FLU) gets when its thrust holds its weight: g (u_x, u_y)/u_z of its up axis."""
    ux, uy, uz = frames.q_rotate(orientation, (0.0, 0.0, 1.0))
    uz = max(0.3, uz)
    return g * ux / uz, g * uy / uz


class StateEstimator:
    """Translation, course and vertical Kalman filters, initialised from the first pose.

    The translation input is the commanded body tilt acceleration rotated into the world by
    the yaw that was sent with it, u~ = R(psi) u_b, through the constant B0 (x) I: the same
    product as the time-variant B_k = B0 (x) R(psi_k) applied to u_b
    (models.translation_model), without building B_k each tick. ``axes`` holds the
    [position, velocity, tilt acceleration] of x and of y (m, m/s, m/s^2), ``P_tr`` the
    upper triangle of their shared covariance; ``course`` [c rad, omega rad/s] with
    ``P_co``; ``vertical`` [z m, vz m/s] with ``P_ve``.
    """

    def __init__(self, cfg: ControlConfig, first: Pose) -> None:
        self.cfg = cfg
        T = cfg.dt
        x, y, z = first.position
        self.t = first.t
        A, B0 = tilt_axis(T, cfg.tau, cfg.k, cfg.tau_tilt)
        self.F_tr = upper_triangle(A, 3, "tilt_axis")
        self.B_tr = tuple(float(v) for v in B0[:, 0])
        q00, q01, q11 = white_acceleration_q(T, cfg.accel_noise ** 2)
        self.Q_tr = (q00, q01, 0.0, q11, 0.0, (cfg.tilt_noise * T) ** 2)
        self.R_tr = ((cfg.sigma_pos ** 2, (cfg.g * cfg.sigma_tilt) ** 2) if cfg.measure_tilt
                     else (cfg.sigma_pos ** 2,))
        a0 = tilt_acceleration(first.orientation, cfg.g)
        self.axes = [[float(x), 0.0, a0[0]], [float(y), 0.0, a0[1]]]
        self.P_tr = (cfg.sigma_pos ** 2, 0.0, 0.0, 1.0, 0.0, 1.0)

        self.F_co = (1.0, T, 1.0)
        self.Q_co = white_acceleration_q(T, cfg.yaw_accel_noise ** 2)
        self.course = [wrap_pi(first.heading), 0.0]
        self.P_co = (cfg.sigma_yaw ** 2, 0.0, 1.0)

        Fv, Bv = vertical_model(T, cfg.tau_climb, cfg.k_climb)
        self.F_ve = upper_triangle(Fv, 2, "vertical_model")
        self.B_ve = tuple(float(v) for v in Bv[:, 0])
        self.Q_ve = white_acceleration_q(T, cfg.accel_noise ** 2)
        self.vertical = [float(z), 0.0]
        self.P_ve = (cfg.sigma_pos ** 2, 0.0, 1.0)
        self._updated = True

    def predict(self, command: AttitudeCommand | None) -> None:
        """Advance one period T under ``command`` (the saturated one that was sent; None = hover)."""
        cfg = self.cfg
        if command is None:
            ux = uy = uz = 0.0
        else:
            fwd, left = body_accel_from_attitude(command.roll, command.pitch, cfg.g)
            c = self.course[0] if command.yaw is None else command.yaw
            cc, sc = math.cos(c), math.sin(c)
            ux, uy = cc * fwd - sc * left, sc * fwd + cc * left  # R(psi) u_b
            uz = command.climb_rate
        f00, f01, f02, f11, f12, f22 = self.F_tr
        b0, b1, b2 = self.B_tr
        for x, u in zip(self.axes, (ux, uy)):
            x0, x1, x2 = x
            x[0] = f00 * x0 + f01 * x1 + f02 * x2 + b0 * u
            x[1] = f11 * x1 + f12 * x2 + b1 * u
            x[2] = f22 * x2 + b2 * u
        self.P_tr = predict3(self.P_tr, self.F_tr, self.Q_tr)
        c, w = self.course
        self.course = [wrap_pi(c + cfg.dt * w), w]
        self.P_co = predict2(self.P_co, self.F_co, self.Q_co)
        g00, g01, g11 = self.F_ve
        z, vz = self.vertical
        self.vertical = [g00 * z + g01 * vz + self.B_ve[0] * uz, g11 * vz + self.B_ve[1] * uz]
        self.P_ve = predict2(self.P_ve, self.F_ve, self.Q_ve)
        self.t += cfg.dt

    def update(self, pose: Pose) -> None:
        """Correct with one mocap pose (position m, yaw and tilt from its orientation)."""
        x, y, z = pose.position
        if self.cfg.measure_tilt:
            ax, ay = tilt_acceleration(pose.orientation, self.cfg.g)
            zs = [(x, ax), (y, ay)]
        else:
            zs = [(x,), (y,)]
        self.P_tr = update3(self.P_tr, self.axes, zs, self.R_tr)
        c = self.course[0]  # the heading's innovation the short way round
        self.P_co = update2(self.P_co, self.course, c + wrap_pi(pose.heading - c), self.cfg.sigma_yaw ** 2)
        self.course[0] = wrap_pi(self.course[0])
        self.P_ve = update2(self.P_ve, self.vertical, z, self.cfg.sigma_pos ** 2)

    def covariances(self) -> tuple[list[list[float]], list[list[float]], list[list[float]]]:
        """(translation per axis 3x3, course 2x2, vertical 2x2) as full matrices."""
        p00, p01, p02, p11, p12, p22 = self.P_tr

        def two(P: tuple) -> list[list[float]]:
            return [[P[0], P[1]], [P[1], P[2]]]
        return [[p00, p01, p02], [p01, p11, p12], [p02, p12, p22]], two(self.P_co), two(self.P_ve)

    def step(self, t: float, command: AttitudeCommand | None, pose: Pose | None) -> EstimatedState:
        """One tick at time ``t`` (s): predict under ``command``, then update with ``pose``
        unless it is None or late (older than ``max_age`` before ``t``)."""
        self.predict(command)
        self.t = t
        usable = pose is not None and t - pose.t <= self.cfg.max_age
        if usable:
            self.update(pose)
        self._updated = usable
        return self.state()

    def state(self) -> EstimatedState:
        """The present estimate as an immutable value."""
        (x, vx, ax), (y, vy, ay) = self.axes
        return EstimatedState(self.t, (x, y, self.vertical[0]), (vx, vy, self.vertical[1]),
                              wrap_pi(self.course[0]), self.course[1], self._updated, (ax, ay))
