"""Make tests/data/paper2_take.gsrec: 4 s at 60 Hz of a walking actor and a drone.

The actor walks east at 0.8 m/s with a slight sway, facing along its path; the drone
holds 3 m behind and 1.5 m up, trailing it with a lag, nose toward the actor. A few
frames drop the drone (occlusion). Run from the checkout: ``python tests/data/make_take.py``.
"""

from __future__ import annotations

import math
from pathlib import Path

from groundstation.types import Pose, PoseFrame
from groundstation.mocap.recording import Recorder

RATE = 60.0
SECONDS = 4.0
OUT = Path(__file__).resolve().parent / "paper2_take.gsrec"
T0 = 1000.0  # s, a monotonic clock reading of the recording host


def frames() -> list[PoseFrame]:
    out = []
    for k in range(int(RATE * SECONDS)):
        t = T0 + k / RATE
        s = k / RATE
        ax, ay = -2.0 + 0.8 * s, 0.05 * math.sin(2 * math.pi * 0.9 * s)
        heading = math.atan2(0.05 * 2 * math.pi * 0.9 * math.cos(2 * math.pi * 0.9 * s), 0.8)
        actor = Pose.from_heading(t, (round(ax, 6), round(ay, 6), 0.0), heading)
        bodies = {"A": actor}
        if k % 37 not in (20, 21):  # the drone is occluded for two frames now and then
            dx, dy = ax - 3.0 + 0.2 * math.exp(-s), ay + 0.5
            bodies["drone1"] = Pose.from_heading(t, (round(dx, 6), round(dy, 6), 1.5),
                                                 math.atan2(ay - dy, ax - dx))
        out.append(PoseFrame(t, bodies))
    return out


def main() -> None:
    with Recorder(OUT, append=False) as rec:
        for f in frames():
            rec.write(f)
    print(f"{OUT}: {rec.frames} frames, {OUT.stat().st_size} bytes")


if __name__ == "__main__":
    main()
