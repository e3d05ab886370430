"""The tracker's per-axis filter (groundstation/world.py _Track) against filterpy's 9-state
KalmanFilter, the reference it replaces: the same states and covariance to 1e-9 over
irregular frames (a late one, a gap), for any pose sequence (hypothesis)."""

from __future__ import annotations

import math

import numpy as np
from filterpy.common import Q_continuous_white_noise
from filterpy.kalman import KalmanFilter
from hypothesis import given, settings, strategies as st

from groundstation.types import Pose
from groundstation.kalman import white_jerk_q
from groundstation.world import TrackerConfig, _Track


def reference(first: Pose, cfg: TrackerConfig) -> KalmanFilter:
    kf = KalmanFilter(dim_x=9, dim_z=3)
    kf.x = np.zeros((9, 1))
    kf.x[[0, 3, 6], 0] = first.position
    kf.P = np.kron(np.eye(3), np.diag([cfg.position_sigma ** 2, (0.5 * cfg.max_speed) ** 2, 10.0 ** 2]))
    kf.H = np.zeros((3, 9))
    kf.H[0, 0] = kf.H[1, 3] = kf.H[2, 6] = 1.0
    kf.R = np.eye(3) * cfg.position_sigma ** 2
    return kf


def f_block(dt: float) -> np.ndarray:
    return np.kron(np.eye(3), np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]]))


def test_the_closed_form_process_noise_is_filterpys():
    for dt in (1e-4, 1 / 120, 0.05, 0.7):
        q = Q_continuous_white_noise(dim=3, dt=dt, spectral_density=50.0)
        mine = white_jerk_q(dt, 50.0)
        assert np.allclose([q[0, 0], q[0, 1], q[0, 2], q[1, 1], q[1, 2], q[2, 2]], mine, rtol=1e-12, atol=0)


steps = st.lists(st.tuples(st.floats(0.001, 0.3), st.floats(-0.05, 0.05), st.floats(-0.05, 0.05),
                           st.floats(-0.05, 0.05)), min_size=1, max_size=60)


@settings(max_examples=60, deadline=None)
@given(steps=steps, psd=st.floats(1.0, 500.0), sigma=st.floats(0.0005, 0.02))
def test_the_tracker_filter_is_filterpys_to_1e9(steps, psd, sigma):
    cfg = TrackerConfig(position_sigma=sigma, jerk_psd=psd)
    t, p = 0.0, [0.3, -1.2, 1.6]
    first = Pose(t, tuple(p))
    mine, ref = _Track(first, cfg), reference(first, cfg)
    for dt, dx, dy, dz in steps:
        t += dt
        p = [p[0] + dx, p[1] + dy, p[2] + dz]
        pose = Pose(t, tuple(p))
        mine.add(pose)
        ref.predict(F=f_block(dt), Q=Q_continuous_white_noise(dim=3, dt=dt, spectral_density=psd, block_size=3,
                                                               order_by_dim=True))
        ref.update(np.asarray(p, dtype=float).reshape(3, 1))
        x = ref.x[:, 0]
        for axis in range(3):
            for k in range(3):
                want = x[3 * axis + k]
                assert math.isclose(mine.x[axis][k], want, rel_tol=1e-9, abs_tol=1e-9), (axis, k)
        P = ref.P
        for i, (a, b) in enumerate(((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))):
            for axis in range(3):
                want = P[3 * axis + a, 3 * axis + b]
                assert math.isclose(mine.P[i], want, rel_tol=1e-9, abs_tol=1e-12), (i, axis)
        # the axes never couple
        assert np.allclose(P[0:3, 3:9], 0.0) and np.allclose(P[3:6, 6:9], 0.0)
    v, a = mine.estimate(t + 0.02)
    xr = f_block(0.02) @ ref.x
    assert np.allclose(v, xr[[1, 4, 7], 0], rtol=1e-9, atol=1e-9)
    assert np.allclose(a, xr[[2, 5, 8], 0], rtol=1e-9, atol=1e-9)
