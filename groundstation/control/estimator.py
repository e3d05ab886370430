"""Kalman estimation of the drone's state from mocap pose (TECHNICAL_NOTES 6.3).

Three filterpy ``KalmanFilter``s: translation [x, vx, ax, y, vy, ay] over the tilt-lag
model of :mod:`.models` (input: the commanded tilt acceleration in the body of the yaw
that was sent, rotated into the world), measured by the mocap position and, from the
pose's roll and pitch, the tilt acceleration itself (so a wrong tilt lag in the model
is corrected by what the drone really does); course [c, omega] as a constant-rate model
measured by the mocap heading, with no input at all (the autopilot flies the yaw: no yaw
model to be wrong); vertical [z, vz] over the climb-rate lag. Each control tick calls
:meth:`StateEstimator.step` with the time, the command that was actually sent (the
saturated one) and the mocap pose of this tick or None; a missing or late pose is a
predict without update. The course innovation is wrapped to [-pi, pi).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from groundstation import frames
from groundstation.control.models import (ControlConfig, body_accel_from_attitude, tilt_axis, vertical_model)
from groundstation.frames import wrap_pi
from groundstation.types import AttitudeCommand, Pose, Vec3

if TYPE_CHECKING:
    from filterpy.kalman import KalmanFilter


def load_filterpy():
    """filterpy's ``KalmanFilter`` and ``Q_discrete_white_noise``, imported on first use:
    ``filterpy.kalman`` pulls in scipy.stats (~0.4 s), which no command but a flying one
    needs (the runtime warms it up before its first tick, :meth:`Runtime.warm_up`)."""
    from filterpy.common import Q_discrete_white_noise
    from filterpy.kalman import KalmanFilter
    return KalmanFilter, Q_discrete_white_noise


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
    (models.translation_model), without building B_k each tick. Inputs and measurements
    go through preallocated arrays; filterpy's own predict and update.
    """

    def __init__(self, cfg: ControlConfig, first: Pose) -> None:
        KalmanFilter, Q_discrete_white_noise = load_filterpy()
        self.cfg = cfg
        T = cfg.dt
        x, y, z = first.position
        self.t = first.t
        self.translation = KalmanFilter(dim_x=6, dim_z=4 if cfg.measure_tilt else 2, dim_u=2)
        tr = self.translation
        A, B0 = tilt_axis(T, cfg.tau, cfg.k, cfg.tau_tilt)
        tr.F = np.kron(np.eye(2), A)
        tr.B = np.kron(np.eye(2), B0)  # world input (u~x, u~y)
        if cfg.measure_tilt:
            tr.H = np.zeros((4, 6))
            tr.H[0, 0] = tr.H[1, 3] = tr.H[2, 2] = tr.H[3, 5] = 1.0
            sa = cfg.g * cfg.sigma_tilt
            tr.R = np.diag([cfg.sigma_pos ** 2, cfg.sigma_pos ** 2, sa ** 2, sa ** 2])
        else:
            tr.H = np.zeros((2, 6))
            tr.H[0, 0] = tr.H[1, 3] = 1.0
            tr.R = np.eye(2) * cfg.sigma_pos ** 2
        q_axis = Q_discrete_white_noise(dim=2, dt=T, var=cfg.accel_noise ** 2)
        Q = np.zeros((6, 6))
        for o in (0, 3):
            Q[o:o + 2, o:o + 2] = q_axis
            Q[o + 2, o + 2] = (cfg.tilt_noise * T) ** 2
        tr.Q = Q
        a0 = tilt_acceleration(first.orientation, cfg.g)
        tr.x = np.array([[x], [0.0], [a0[0]], [y], [0.0], [a0[1]]])
        tr.P = np.diag([cfg.sigma_pos ** 2, 1.0, 1.0, cfg.sigma_pos ** 2, 1.0, 1.0])

        self.course = KalmanFilter(dim_x=2, dim_z=1)
        co = self.course
        co.F = np.array([[1.0, T], [0.0, 1.0]])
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
        self._u_tr, self._u_ve = np.zeros((2, 1)), np.zeros((1, 1))
        self._z_tr = np.zeros((4 if cfg.measure_tilt else 2, 1))
        self._z_co, self._z_ve = np.zeros((1, 1)), np.zeros((1, 1))

    def predict(self, command: AttitudeCommand | None) -> None:
        """Advance one period T under ``command`` (the saturated one that was sent; None = hover)."""
        cfg = self.cfg
        u_tr, u_ve = self._u_tr, self._u_ve
        if command is None:
            u_tr[0, 0] = u_tr[1, 0] = u_ve[0, 0] = 0.0
        else:
            fwd, left = body_accel_from_attitude(command.roll, command.pitch, cfg.g)
            c = float(self.course.x[0, 0]) if command.yaw is None else command.yaw
            cc, sc = math.cos(c), math.sin(c)
            u_tr[0, 0] = cc * fwd - sc * left  # R(psi) u_b
            u_tr[1, 0] = sc * fwd + cc * left
            u_ve[0, 0] = command.climb_rate
        self.translation.predict(u=u_tr)
        self.course.predict()
        self.course.x[0, 0] = wrap_pi(float(self.course.x[0, 0]))
        self.vertical.predict(u=u_ve)
        self.t += cfg.dt

    def update(self, pose: Pose) -> None:
        """Correct with one mocap pose (position m, yaw and tilt from its orientation)."""
        x, y, z = pose.position
        z_tr, z_ve = self._z_tr, self._z_ve
        z_tr[0, 0], z_tr[1, 0], z_ve[0, 0] = x, y, z
        if self.cfg.measure_tilt:
            z_tr[2, 0], z_tr[3, 0] = tilt_acceleration(pose.orientation, self.cfg.g)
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
        return EstimatedState(self.t, (float(tr[0]), float(tr[3]), float(ve[0])),
                              (float(tr[1]), float(tr[4]), float(ve[1])),
                              wrap_pi(float(co[0])), float(co[1]), self._updated,
                              (float(tr[2]), float(tr[5])))
