"""Two drones in one simulated world (lock-step, virtual time): the summary gives each
drone's figures and the crew's closest approach, and the navigators keep them apart
(issue 16's first figures; issue 15's separation in one process)."""

from __future__ import annotations

from groundstation.clock import run_virtual
from groundstation.sim import run_lockstep

SCRIPT = """
D1: takeoff 1.6
D2: takeoff 1.6
wait 4s
D1: MS on A screenleft and B screenright
D2: MS on B screenright and A screenleft
wait 12s
D1: land
D2: land
wait 4s
"""


def test_two_drones_one_world_per_drone_figures_and_their_separation(tmp_path):
    (tmp_path / "scenarios.toml").write_text(
        '[paper-3.drones.D1]\nbody = "drone1"\nhome = [-3.0, -2.0]\n'
        '[paper-3.drones.D2]\nbody = "drone2"\nautopilot = "px4"\nhome = [3.0, 2.0]\nheading_deg = 180.0\n')
    s = run_virtual(run_lockstep("paper-3", script=SCRIPT, config_dir=str(tmp_path)))
    assert set(s["drones"]) == {"D1", "D2"}
    for name, d in s["drones"].items():
        assert d["ticks"] > 500 and d["framing_error_rms"] is not None and d["in_frame_ratio"] is not None, (name, d)
        assert d["min_actor_distance_m"] >= 1.0, (name, d)
    assert s["min_drone_distance_m"] is not None and s["min_drone_distance_m"] >= 1.5, s["min_drone_distance_m"]
    # the crew's figures are over both drones' ticks
    assert s["ticks"] == s["drones"]["D1"]["ticks"] + s["drones"]["D2"]["ticks"]
