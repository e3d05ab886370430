"""The supervisor against a deliberately wrong plant (issue 12): the station flies the SITL
fake lock-step on virtual time (groundstation.sim.run_lockstep, as test_closed_loop_paper)
while the fake's physics is not what the controller's model says: ``yaw_lag_scale = 20``
(the yaw that many times slower) or ``yaw_sign = -1`` (the heading sense mirrored), with an
actor B standing beside the drone's start and the shot framing A. What is measured: the
closest the drone's mocap came to any actor's eye point over the whole flight (every tick,
landing included), how it ended, and which supervisor rules fired (the flight log's events).
"""

from __future__ import annotations

import math

import pytest

from groundstation.clock import run_virtual
from groundstation.config import load_config
from groundstation.flightlog import read_log
from groundstation.sim import run_lockstep

RADIUS = load_config().arena.actor_radius
SCRIPT = '''
takeoff 1.6
wait 3s
MS on A 34backright
wait 12s
land
wait 8s
'''


def scenario(name: str, autopilot: str) -> str:
    return f'''
[{name}]
description = "A framed, B standing beside the drone's start; the plant is wrong"
script = """{SCRIPT}"""
[{name}.drones.D1]
autopilot = "{autopilot}"
home = [-1.5, -1.5]
[{name}.actors.A]
waypoints = [[0.0, 0.0]]
heading_deg = 0.0
[{name}.actors.B]
waypoints = [[-3.2, -1.0]]
heading_deg = 0.0
'''


def fly(tmp_path, autopilot: str, physics: str) -> dict:
    folder = tmp_path / "config"
    folder.mkdir()
    name = f"wrong-{autopilot}"
    (folder / "scenarios.toml").write_text(scenario(name, autopilot))
    (folder / "sitl.toml").write_text(f"[physics]\n{physics}\n")
    log = tmp_path / "flight.gslog"
    run_virtual(run_lockstep(name, config_dir=str(folder), log_path=log))
    recs = read_log(log).records
    ticks = [r for r in recs if r["kind"] == "tick" and r["pose"]]
    closest = min((math.dist(r["pose"]["p"], eye), n, r["t"]) for r in ticks for n, eye in r["actors"].items())
    events = [(r["t"], r["level"], r["message"]) for r in recs if r["kind"] == "event"]
    return {"closest": closest, "last": ticks[-1], "events": events}


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_a_yaw_20_times_slower_keeps_the_drone_out_of_every_radius_and_lands(tmp_path, autopilot):
    out = fly(tmp_path, autopilot, "yaw_lag_scale = 20.0")
    print(out["closest"], [e for e in out["events"] if e[1] != "info"])
    assert out["closest"][0] >= RADIUS, out["closest"]
    last = out["last"]
    assert last["pose"]["p"][2] < 0.1, last  # down
    # the phase follows the vehicle's confirmed state: "ground" exactly when it says disarmed
    # (the PX4 fake stays armed in AUTO.LAND on the floor past COM_DISARM_LAND: still "landing")
    assert (last["phase"] == "ground") == (not last["armed"]), last
    if autopilot == "ardupilot":
        assert last["phase"] == "ground" and any("landed and disarmed" in m for _, _, m in out["events"])


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_a_mirrored_heading_is_caught_braked_through_its_mirror_and_landed(tmp_path, autopilot):
    """yaw_sign = -1: the controller's tilt pushes the drone the wrong way as soon as it
    corrects a position error. The response map (groundstation/control/response.py) sees
    the drone accelerate 180 deg from where it is asked within a fraction of a second of
    flying off; the supervisor brakes, through that measured response (so the brake slows
    it instead of speeding it up), then lands it. Never inside any actor's radius."""
    out = fly(tmp_path, autopilot, "yaw_sign = -1")
    print(out["closest"], [e for e in out["events"] if e[1] != "info"])
    assert out["closest"][0] >= RADIUS, out["closest"]
    msgs = [(t, m) for t, lvl, m in out["events"] if lvl != "info"]
    t_brake, brake = next((t, m) for t, m in msgs if m.startswith("diverging:"))
    assert "from where it is asked" in brake or "mirrored" in brake, brake
    t_land, land = next((t, m) for t, m in msgs if "landing" in m)
    assert t_land > t_brake
    last = out["last"]
    assert last["pose"]["p"][2] < 0.1, last  # down
    assert (last["phase"] == "ground") == (not last["armed"]), last
