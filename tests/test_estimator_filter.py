"""The drone's state estimator (groundstation/control/estimator.py) is filterpy's Kalman
filters written out in plain floats: filterpy's own ``KalmanFilter`` with the same
matrices (the 6-state translation, the course with its wrapped innovation, the vertical),
run beside it on random commands and poses, with frames missing, must give the same
numbers to 1e-9, states and covariances alike.
"""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter

from groundstation.control.estimator import StateEstimator, tilt_acceleration
from groundstation.control.models import ControlConfig, body_accel_from_attitude, tilt_axis, vertical_model
from groundstation.frames import wrap_pi
from groundstation.types import AttitudeCommand, Pose


class FilterpyEstimator:
    """The reference: three filterpy filters as the estimator had them before (issue 15)."""

    def __init__(self, cfg: ControlConfig, first: Pose) -> None:
        self.cfg, T = cfg, cfg.dt
        x, y, z = first.position
        tr = self.translation = KalmanFilter(dim_x=6, dim_z=4 if cfg.measure_tilt else 2, dim_u=2)
        A, B0 = tilt_axis(T, cfg.tau, cfg.k, cfg.tau_tilt)
        tr.F, tr.B = np.kron(np.eye(2), A), np.kron(np.eye(2), B0)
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
        co = self.course = KalmanFilter(dim_x=2, dim_z=1)
        co.F, co.H = np.array([[1.0, T], [0.0, 1.0]]), np.array([[1.0, 0.0]])
        co.R = np.array([[cfg.sigma_yaw ** 2]])
        co.Q = Q_discrete_white_noise(dim=2, dt=T, var=cfg.yaw_accel_noise ** 2)
        co.x = np.array([[wrap_pi(first.heading)], [0.0]])
        co.P = np.diag([cfg.sigma_yaw ** 2, 1.0])
        ve = self.vertical = KalmanFilter(dim_x=2, dim_z=1, dim_u=1)
        ve.F, ve.B = vertical_model(T, cfg.tau_climb, cfg.k_climb)
        ve.H, ve.R = np.array([[1.0, 0.0]]), np.array([[cfg.sigma_pos ** 2]])
        ve.Q = Q_discrete_white_noise(dim=2, dt=T, var=cfg.accel_noise ** 2)
        ve.x, ve.P = np.array([[z], [0.0]]), np.diag([cfg.sigma_pos ** 2, 1.0])

    def predict(self, command: AttitudeCommand | None) -> None:
        cfg = self.cfg
        if command is None:
            u, uz = np.zeros((2, 1)), np.zeros((1, 1))
        else:
            fwd, left = body_accel_from_attitude(command.roll, command.pitch, cfg.g)
            c = float(self.course.x[0, 0]) if command.yaw is None else command.yaw
            u = np.array([[math.cos(c) * fwd - math.sin(c) * left], [math.sin(c) * fwd + math.cos(c) * left]])
            uz = np.array([[command.climb_rate]])
        self.translation.predict(u=u)
        self.course.predict()
        self.course.x[0, 0] = wrap_pi(float(self.course.x[0, 0]))
        self.vertical.predict(u=uz)

    def update(self, pose: Pose) -> None:
        x, y, z = pose.position
        zt = [x, y] + (list(tilt_acceleration(pose.orientation, self.cfg.g)) if self.cfg.measure_tilt else [])
        self.translation.update(np.array(zt, dtype=float).reshape(-1, 1))
        hx = float(self.course.x[0, 0])
        self.course.update(np.array([[hx + wrap_pi(pose.heading - hx)]]))
        self.course.x[0, 0] = wrap_pi(float(self.course.x[0, 0]))
        self.vertical.update(np.array([[z]]))


def _pose(rng: random.Random, t: float, heading: float) -> Pose:
    p = Pose.from_heading(t, (rng.uniform(-3, 3), rng.uniform(-2, 2), rng.uniform(0.5, 2.5)), heading)
    # a small random tilt on top, so the tilt acceleration is measured too
    r, q = rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2)
    w, xq, yq, zq = p.orientation
    cr, sr, cq, sq = math.cos(r / 2), math.sin(r / 2), math.cos(q / 2), math.sin(q / 2)
    tilt = (cr * cq, sr * cq, cr * sq, -sr * sq)
    a = (w, xq, yq, zq)
    prod = (a[0] * tilt[0] - a[1] * tilt[1] - a[2] * tilt[2] - a[3] * tilt[3],
            a[0] * tilt[1] + a[1] * tilt[0] + a[2] * tilt[3] - a[3] * tilt[2],
            a[0] * tilt[2] - a[1] * tilt[3] + a[2] * tilt[0] + a[3] * tilt[1],
            a[0] * tilt[3] + a[1] * tilt[2] - a[2] * tilt[1] + a[3] * tilt[0])
    return Pose(t, p.position, prod)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("measure_tilt", [True, False])
def test_the_float_filters_are_filterpys_to_1e9(seed, measure_tilt):
    rng = random.Random(seed)
    cfg = ControlConfig(tau=rng.uniform(0.5, 4.0), k=rng.uniform(0.8, 1.1), tau_tilt=rng.uniform(0.1, 0.3),
                        measure_tilt=measure_tilt)
    first = _pose(rng, 0.0, rng.uniform(-math.pi, math.pi))
    ours, ref = StateEstimator(cfg, first), FilterpyEstimator(cfg, first)
    heading = first.heading
    for k in range(1, 400):
        t = k * cfg.dt
        cmd = None if rng.random() < 0.1 else AttitudeCommand(
            t, rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), 0.0, rng.uniform(-1, 1),
            yaw=None if rng.random() < 0.2 else rng.uniform(-math.pi, math.pi))
        heading = wrap_pi(heading + rng.uniform(-0.3, 0.3))  # crosses +-pi now and then
        pose = None if rng.random() < 0.15 else _pose(rng, t, heading)
        s = ours.step(t, cmd, pose)
        ref.predict(cmd)
        if pose is not None:
            ref.update(pose)
        tr, co, ve = ref.translation, ref.course, ref.vertical
        assert s.position == pytest.approx((tr.x[0, 0], tr.x[3, 0], ve.x[0, 0]), abs=1e-9)
        assert s.velocity == pytest.approx((tr.x[1, 0], tr.x[4, 0], ve.x[1, 0]), abs=1e-9)
        assert s.acceleration == pytest.approx((tr.x[2, 0], tr.x[5, 0]), abs=1e-9)
        assert abs(wrap_pi(s.course - co.x[0, 0])) < 1e-9 and s.course_rate == pytest.approx(co.x[1, 0], abs=1e-9)
        # the shared 3x3 covariance is each axis' block of filterpy's 6x6
        P_tr, P_co, P_ve = ours.covariances()
        for o in (0, 3):
            assert np.allclose(np.array(P_tr), tr.P[o:o + 3, o:o + 3], rtol=0, atol=1e-9)
        assert np.allclose(np.array(P_co), co.P, rtol=0, atol=1e-9)
        assert np.allclose(np.array(P_ve), ve.P, rtol=0, atol=1e-9)
