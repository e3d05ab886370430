"""The paper's four experiments in the closed loop: the real runtime (tracker, planner,
navigator, controller) flying the SITL fake over loopback MAVLink and NatNet, lock-step on
virtual time (groundstation.sim.run_lockstep), so the numbers are the same on any machine.

What it shows: the transition starts where the drone really is and the camera keeps the
actors framed while it moves (paper-4 starts with the pair seen in the other left/right
order: the camera orbits A round the end of the pair), and the drone itself, not only its
setpoint, stays outside every actor's safety radius and inside the arena.
About 35 s (four flights of about 8 s each).
"""

from __future__ import annotations

import pytest

from groundstation.clock import run_virtual
from groundstation.config import load_config
from groundstation.sim import run_lockstep

SCENARIOS = ("paper-1", "paper-2", "paper-3", "paper-4")
RADIUS = load_config().arena.actor_radius
RUNS: dict = {}


def flown(name: str, tmp_path_factory) -> dict:
    if name not in RUNS:
        log = tmp_path_factory.mktemp(name) / f"{name}.gslog"
        RUNS[name] = run_virtual(run_lockstep(name, log_path=log))
    return RUNS[name]


@pytest.mark.parametrize("name", SCENARIOS)
def test_the_paper_in_the_closed_loop(name, tmp_path_factory):
    out = flown(name, tmp_path_factory)
    assert all(r["ok"] for r in out["replies"]), out["replies"]
    assert out["in_frame_ratio"] >= 0.95, out
    assert out["framing_error_rms"] < 0.3, out
    assert out["min_actor_distance_m"] >= RADIUS, out
    assert out["left_arena"] is False, out
