"""Tracker benchmark (a script, not a test): the cost of one body update (issue 15).

Writes benchmarks/results/tracker.json: microseconds per body update of
groundstation.world.Tracker (the checks, the per-axis Kalman filter and the WorldState of
the frame) for 1, 10 and 30 bodies at 120 Hz, and the same filter as filterpy's 9-state
KalmanFilter (the reference tests/test_world_filter.py holds it to, and the tracker's
filter before issue 15) for comparison; one core, this process.
Run: python benchmarks/bench_tracker.py
"""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path

import numpy as np

from groundstation.types import Pose, PoseFrame
from groundstation.world import Tracker, TrackerConfig

OUT = Path(__file__).resolve().parent / "results" / "tracker.json"


def tracker_us(n_bodies: int, frames: int = 2000) -> float:
    tr = Tracker()
    t0 = time.perf_counter()
    for i in range(frames):
        t = i / 120.0
        tr.update(PoseFrame(t, {f"b{k}": Pose(t, (0.01 * i + k, 0.002 * i, 1.0), (1.0, 0.0, 0.0, 0.0))
                                for k in range(n_bodies)}))
    return (time.perf_counter() - t0) / (frames * n_bodies) * 1e6


def filterpy_us(updates: int = 2000) -> float:
    from filterpy.common import Q_continuous_white_noise
    from filterpy.kalman import KalmanFilter
    cfg = TrackerConfig()
    kf = KalmanFilter(dim_x=9, dim_z=3)
    kf.x = np.zeros((9, 1))
    kf.P = np.eye(9)
    kf.H = np.zeros((3, 9))
    kf.H[0, 0] = kf.H[1, 3] = kf.H[2, 6] = 1.0
    kf.R = np.eye(3) * cfg.position_sigma ** 2
    dt = 1 / 120.0
    one = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    t0 = time.perf_counter()
    for i in range(updates):
        kf.predict(F=np.kron(np.eye(3), one), Q=Q_continuous_white_noise(
            dim=3, dt=dt, spectral_density=cfg.jerk_psd, block_size=3, order_by_dim=True))
        kf.update(np.array([[0.01 * i], [0.0], [1.0]]))
    return (time.perf_counter() - t0) / updates * 1e6


def main() -> None:
    out = {"machine": platform.machine(), "python": platform.python_version(),
           "tracker_us_per_body_update": {str(n): round(tracker_us(n), 2) for n in (1, 10, 30)},
           "filterpy_9_state_us_per_update": round(filterpy_us(), 2)}
    out["cores_for_30_bodies_at_120_hz"] = round(out["tracker_us_per_body_update"]["30"] * 30 * 120 / 1e6, 4)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
