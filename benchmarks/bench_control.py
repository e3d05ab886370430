"""Benchmark: one controller step per drone (estimate + feedback), median and p99.

Not a test. Writes benchmarks/results/control.json and prints it. Aim (issue 5): under
100 microseconds median for one step of one drone. The estimator is filterpy's
KalmanFilter (its predict and update), with the numpy overhead around it removed: a
constant input matrix fed the world-frame input (exactly the time-variant model),
preallocated input/measurement arrays, closed-form inverses of the 1x1/2x2 innovation
covariances (filterpy's ``inv`` hook). One frame in seven is missing (predict only).

    python benchmarks/bench_control.py
"""

from __future__ import annotations

import dataclasses
import json
import math
import platform
import random
import statistics
import sys
import time
from pathlib import Path

from groundstation.control import load_control_config, make_controller
from groundstation.control.estimator import StateEstimator
from groundstation.types import NavSetpoint, Pose

STEPS = 5000


def bench(controller_name: str) -> dict:
    cfg = dataclasses.replace(load_control_config(), controller=controller_name)
    rng = random.Random(3)
    est = StateEstimator(cfg, Pose.from_heading(0.0, (0.0, 0.0, 1.5), 0.0))
    ctl = make_controller(cfg)
    cmd = None
    samples, est_ns = [], []
    dt = cfg.dt
    for k in range(STEPS):
        t = (k + 1) * dt
        a = 0.5 * t  # a 1 m/s circle of 2 m radius, seen by a noisy mocap
        pose = None if k % 7 == 3 else Pose.from_heading(
            t, (2 * math.cos(a) + rng.gauss(0, 0.001), 2 * math.sin(a) + rng.gauss(0, 0.001), 1.5), a + math.pi / 2)
        sp = NavSetpoint(t, (2 * math.cos(a), 2 * math.sin(a), 1.5), (-math.sin(a), math.cos(a), 0.0),
                         a + math.pi / 2)
        t0 = time.perf_counter_ns()
        state = est.step(t, cmd, pose)
        t1 = time.perf_counter_ns()
        cmd = ctl.command(t, state, sp)
        samples.append(time.perf_counter_ns() - t0)
        est_ns.append(t1 - t0)
    us = sorted(s / 1000.0 for s in samples)
    return {"median_us": statistics.median(us), "p99_us": us[int(0.99 * len(us))], "steps": len(us),
            "estimate_median_us": statistics.median(est_ns) / 1000.0,
            "feedback_median_us": statistics.median(a - b for a, b in zip(samples, est_ns)) / 1000.0}


def main(argv: list[str]) -> int:
    out = {"what": "one control step per drone (estimator step + feedback), microseconds",
           "python": platform.python_version(), "machine": platform.machine(),
           "results": {name: bench(name) for name in ("lqr", "pid")}}
    path = Path(argv[1]) if len(argv) > 1 else Path(__file__).parent / "results" / "control.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
