"""Kalman estimation of the drone's state from mocap position and yaw (TECHNICAL_NOTES 6.3).

Three filterpy ``KalmanFilter``s over the models of :mod:`.models`: translation
[x, vx, y, vy], course [c, omega] and vertical [z, vz]. Each control tick calls
:meth:`StateEstimator.step` with the time, the command that was actually sent (the
saturated one) and the mocap pose of this tick or None; a missing or late pose is a
predict without update. The course innovation is wrapped to [-pi, pi).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter

from groundstation.control.models import (ControlConfig, body_accel_from_attitude, course_model,
                                          first_order_axis, translation_model, vertical_model)
from groundstation.frames import wrap_pi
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


def wrapped_update(kf: KalmanFilter, z: float, buffer: np.ndarray | None = None) -> None:
    """``kf.update`` of an angle measurement (rad) of the first state (H = [1, 0...]) with
    the innovation wrapped to [-pi, pi); ``buffer`` (1x1) is reused for z if given."""
    hx = float(kf.x[0, 0])
    zz = np.empty((1, 1)) if buffer is None else buffer
    zz[0, 0] = hx + wrap_pi(z - hx)
    kf.update(zz, H=kf.H)
    kf.x[0, 0] = wrap_pi(float(kf.x[0, 0]))


def _inv1(S: np.ndarray) -> np.ndarray:
    """The inverse of a 1x1 innovation covariance (filterpy's ``inv`` hook)."""
    return np.array([[1.0 / S[0, 0]]])


def _inv2(S: np.ndarray) -> np.ndarray:
    """The inverse of a 2x2 innovation covariance, in closed form (filterpy's ``inv`` hook)."""
    a, b, c, d = S[0, 0], S[0, 1], S[1, 0], S[1, 1]
    det = a * d - b * c
    return np.array([[d / det, -b / det], [-c / det, a / det]])


class StateEstimator:
    """Translation, course and vertical Kalman filters, initialised from the first pose.

    The translation input is the body tilt acceleration u_b rotated into the world by the
    course estimate, u~ = R(c) u_b, through the constant B0 (x) I: the same product as the
    time-variant B_k = B0 (x) R(c_k) applied to u_b (models.translation_model), without
    building B_k each tick. Inputs and measurements go through preallocated arrays and
    the innovation covariances are inverted in closed form: filterpy's own predict and
    update, less numpy overhead (benchmarks/bench_control.py).
    """

    def __init__(self, cfg: ControlConfig, first: Pose) -> None:
        self.cfg = cfg
        T = cfg.dt
        x, y, z = first.position
        self.t = first.t
        self.translation = KalmanFilter(dim_x=4, dim_z=2, dim_u=2)
        tr = self.translation
        tr.F, _ = translation_model(T, cfg.tau, cfg.k, 0.0)
        _, B0 = first_order_axis(T, cfg.tau, cfg.k)
        tr.B = np.kron(np.eye(2), B0)  # world input (u~x, u~y)
        tr.inv = _inv2
        tr.H = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])
        tr.R = np.eye(2) * cfg.sigma_pos ** 2
        tr.Q = Q_discrete_white_noise(dim=2, dt=T, var=cfg.accel_noise ** 2, block_size=2, order_by_dim=True)
        tr.x = np.array([[x], [0.0], [y], [0.0]])
        tr.P = np.diag([cfg.sigma_pos ** 2, 1.0, cfg.sigma_pos ** 2, 1.0])

        self.course = KalmanFilter(dim_x=2, dim_z=1, dim_u=1)
        co = self.course
        co.F, co.B = course_model(T, cfg.tau_course, cfg.k_course)
        co.H = np.array([[1.0, 0.0]])
        co.R = np.array([[cfg.sigma_yaw ** 2]])
        co.Q = Q_discrete_white_noise(dim=2, dt=T, var=cfg.yaw_accel_noise ** 2)
        co.x = np.array([[wrap_pi(first.heading)], [0.0]])
        co.P = np.diag([cfg.sigma_yaw ** 2, 1.0])
        co.inv = _inv1

        self.vertical = KalmanFilter(dim_x=2, dim_z=1, dim_u=1)
        ve = self.vertical
        ve.F, ve.B = vertical_model(T, cfg.tau_climb, cfg.k_climb)
        ve.H = np.array([[1.0, 0.0]])
        ve.R = np.array([[cfg.sigma_pos ** 2]])
        ve.Q = Q_discrete_white_noise(dim=2, dt=T, var=cfg.accel_noise ** 2)
        ve.x = np.array([[z], [0.0]])
        ve.P = np.diag([cfg.sigma_pos ** 2, 1.0])
        ve.inv = _inv1
        self._updated = True
        self._u_tr, self._u_co, self._u_ve = np.zeros((2, 1)), np.zeros((1, 1)), np.zeros((1, 1))
        self._z_tr, self._z_co, self._z_ve = np.zeros((2, 1)), np.zeros((1, 1)), np.zeros((1, 1))

    def predict(self, command: AttitudeCommand | None) -> None:
        """Advance one period T under ``command`` (the saturated one that was sent; None = hover)."""
        cfg = self.cfg
        u_tr, u_co, u_ve = self._u_tr, self._u_co, self._u_ve
        if command is None:
            u_tr[0, 0] = u_tr[1, 0] = u_co[0, 0] = u_ve[0, 0] = 0.0
        else:
            fwd, left = body_accel_from_attitude(command.roll, command.pitch, cfg.g)
            c = float(self.course.x[0, 0])
            cc, sc = math.cos(c), math.sin(c)
            u_tr[0, 0] = cc * fwd - sc * left  # R(c) u_b
            u_tr[1, 0] = sc * fwd + cc * left
            u_co[0, 0] = command.yaw_rate
            u_ve[0, 0] = command.climb_rate
        self.translation.predict(u=u_tr)
        self.course.predict(u=u_co)
        self.course.x[0, 0] = wrap_pi(float(self.course.x[0, 0]))
        self.vertical.predict(u=u_ve)
        self.t += cfg.dt

    def update(self, pose: Pose) -> None:
        """Correct with one mocap pose (position m, yaw from its orientation)."""
        x, y, z = pose.position
        z_tr, z_ve = self._z_tr, self._z_ve
        z_tr[0, 0], z_tr[1, 0], z_ve[0, 0] = x, y, z
        self.translation.update(z_tr, H=self.translation.H)
        wrapped_update(self.course, pose.heading, self._z_co)
        self.vertical.update(z_ve, H=self.vertical.H)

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
        tr, co, ve = self.translation.x.ravel(), self.course.x.ravel(), self.vertical.x.ravel()
        return EstimatedState(self.t, (float(tr[0]), float(tr[2]), float(ve[0])),
                              (float(tr[1]), float(tr[3]), float(ve[1])),
                              wrap_pi(float(co[0])), float(co[1]), self._updated)
