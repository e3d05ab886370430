"""Benchmark: the camera moves of the ``moves`` scenario on every camera, as one table.

    python benchmarks/bench_moves.py [--out benchmarks/results/moves.json]

The scenario's own script (LS on A, dolly in, track right, crane up, pan left to B, FS on A
front then zoom out to LS) flown lock-step (groundstation.sim.run_lockstep: the same numbers
on any machine) with the fixed camera on PX4 and the 2-axis gimbal on ArduPilot
(camera.toml), each move measured on the flight log the way tests/test_moves.py does
(which asserts the issue's bounds on the zoom camera): the drone's drift from where a pan
began and the yaw it swept, the distance to the subject over a dolly, track, crane or zoom
(ratio end / start, and the largest departure from the start for those that keep it), the
largest move of the subject's screen position (through the camera as mounted), the
vertical angle a crane rose. Results: one row per camera and move.
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
from pathlib import Path

import numpy as np

from groundstation.clock import run_virtual
from groundstation.sim import run_lockstep

FLIGHTS = (("fixed", "px4"), ("gimbal", "ardupilot"))


def _ticks(log: Path) -> list:
    return [r for r in map(json.loads, log.read_text().splitlines())
            if r.get("kind") == "tick" and r.get("pose") and r["phase"] == "flying"]


def _legs(ticks: list) -> dict:
    out: dict = {}
    for r in ticks:
        if r["move"]:
            out.setdefault(r["move"], []).append(r)
    legs = {}
    for move, rs in out.items():
        end = next(i for i, r in enumerate(rs) if r["progress"] is not None and r["progress"] >= 1.0)
        legs[move] = [r for r in rs if r["t"] <= rs[end]["t"] + 2.0]
    return legs


def _measure(move: str, rs: list) -> dict:
    p = [np.array(r["pose"]["p"]) for r in rs]
    name = next(iter(rs[-1]["target_screen"]))
    eye = [np.array(r["actors"][name]) for r in rs]
    d = [float(np.linalg.norm(a - b)) for a, b in zip(p, eye)]
    screen = [np.array(r["screen"][name]) for r in rs if name in r["screen"]]
    row = {"move": move, "subject": name, "seconds": rs[-1]["t"] - rs[0]["t"],
           "drift_m": max(float(np.linalg.norm(x - p[0])) for x in p),
           "distance_ratio": d[-1] / d[0], "distance_spread": max(abs(x / d[0] - 1.0) for x in d),
           "screen_moved": max(float(np.linalg.norm(s - screen[0])) for s in screen) if screen else None,
           "yaw_swept_deg": (math.degrees(rs[-1]["camera"]["yaw"] - rs[0]["camera"]["yaw"]) + 180.0) % 360.0 - 180.0,
           "pitch_swept_deg": math.degrees(rs[-1]["camera"]["pitch"] - rs[0]["camera"]["pitch"]),
           "vertical_rise_deg": math.degrees(math.asin((p[-1] - eye[-1])[2] / d[-1]) - math.asin((p[0] - eye[0])[2] / d[0]))}
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="benchmarks/results/moves.json")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for camera, autopilot in FLIGHTS:
            where = Path(tmp, camera)
            where.mkdir()
            (where / "station.toml").write_text(f'[drones.D1]\ncamera = "{camera}"\n')
            (where / "scenarios.toml").write_text(f'[moves.drones.D1]\nautopilot = "{autopilot}"\n')
            log = where / "moves.gslog"
            out = run_virtual(run_lockstep("moves", log_path=log, config_dir=str(where)))
            for move, rs in _legs(_ticks(log)).items():
                rows.append({"camera": camera, "autopilot": autopilot, **_measure(move, rs)})
            rows.append({"camera": camera, "autopilot": autopilot, "move": "(whole flight)",
                         "framing_error_rms": out["framing_error_rms"], "in_frame_ratio": out["in_frame_ratio"],
                         "refused": [r["line"] for r in out["replies"] if not r["ok"]]})
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"rows": rows}, indent=1) + "\n")
    for r in rows:
        print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
