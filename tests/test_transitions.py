"""The paper's four experiments, flown kinematically (no physics): framing-space
interpolation keeps every actor in frame at every tick; the linear-world baseline loses
one (paper, section 4.2 and its figure of the linear interpolation)."""

from __future__ import annotations

import math

import pytest

from groundstation.config import load_config
from groundstation.navigator import load_navigator_config
from groundstation.planner import load_planner_config
from groundstation.safety import geofence_bounds
from kinematic import rehearse, summary

#: a shot that starts with its subjects outside the frame pans them in over this (s)
PAN_IN = load_planner_config().pan_in_s

CFG = load_config()
NC = load_navigator_config()
LO, HI = geofence_bounds(CFG.arena)
#: Largest composition error (screen distance, normalized units) allowed per scenario.
#: paper-4's pair walks through each other's line, so "A left of B" needs the camera on
#: the other side of the pair within seconds: the drone's 1 m/s lags (further out since
#: the keep-out covers the tracking error: 1.02 at worst), both stay in frame.
BOUND = {"paper-1": 0.05, "paper-2": 0.25, "paper-3": 0.2, "paper-4": 1.1}
RUNS: dict = {}


def run(name, mode, camera="fixed"):
    key = (name, mode, camera)
    if key not in RUNS:
        RUNS[key] = rehearse(name, mode, CFG.camera(camera), dt=0.05)
    return RUNS[key]


@pytest.mark.parametrize("camera", ["fixed", "gimbal"])
@pytest.mark.parametrize("name", sorted(BOUND))
def test_framing_space_keeps_every_actor_in_frame(name, camera):
    ticks = run(name, "framing", camera)
    s = summary(ticks)
    # the first shot starts from wherever take-off left the camera: its subjects may be
    # outside the frame, and the transition pans them in over PAN_IN seconds (no yaw step)
    start = min(k.t for k in ticks if k.shot == 0)
    late = [k.t for k in ticks[1:] if not k.in_frame and not (k.shot == 0 and k.t < start + PAN_IN)]
    assert not late, late[:5]
    assert s["in_frame"] >= 0.99
    assert s["error_max"] <= BOUND[name]
    assert s["clearance_min"] >= CFG.arena.actor_radius
    # following the goal never goes past max_speed; fleeing a walker at a wall may, up to
    # the navigator's escape_speed (paper-2's corners: 1.04 m/s)
    assert s["speed_max"] <= (NC.escape_speed if name == "paper-2" else NC.max_speed) + 1e-9
    # ... and its acceleration up to escape_accel where max_accel cannot keep clear
    assert s["accel_max"] <= (NC.escape_accel if name == "paper-2" else NC.max_accel) + 1e-6
    for k in ticks:
        assert all(LO[i] - 1e-6 <= k.position[i] <= HI[i] + 1e-6 for i in range(3))
    if name == "paper-3":
        # Over the shoulder and back: the drone stays on its side of the line A-B.
        assert max(k.position[1] for k in ticks) < 0.0
    if name == "paper-1":
        # Each shot settles: at the end of every hold the composition is the spec's.
        for shot in range(4):
            last = [k for k in ticks if k.shot == shot][-1]
            assert last.progress == 1.0 and last.error < 0.02


def test_the_linear_baseline_loses_an_actor():
    lost = {name: summary(run(name, "linear"))["in_frame"] for name in sorted(BOUND)}
    assert lost["paper-3"] < 1.0  # the paper's figure: the straight line loses the pair
    assert min(lost.values()) < 0.9
    # The same moves in framing space kept them (test above): the difference is the method.
    # The over-the-shoulder reverse: pushed out of the (tracking-safe) radius, the straight
    # line keeps the pair in frame there, but its composition is off by 0.52 at worst,
    # framing space by 0.14.
    second = {mode: max(k.error for k in run("paper-3", mode) if k.shot == 1 and k.progress < 1.0)
              for mode in ("linear", "framing")}
    assert second["linear"] > 3.0 * second["framing"], second
