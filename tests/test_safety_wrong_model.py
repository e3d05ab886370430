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
def test_a_mirrored_heading_is_caught_by_the_braking_rule_and_landed(tmp_path, autopilot):
    """yaw_sign = -1: the controller's tilt pushes the drone the wrong way as soon as it
    corrects a position error; the braking-path rule fires on B before the drone is 0.6 m
    past its start, the brake (through the same mirrored plant) speeds the drone up, and
    the supervisor lands it within 2 brake_reaction of braking."""
    out = fly(tmp_path, autopilot, "yaw_sign = -1")
    print(out["closest"], [e for e in out["events"] if e[1] != "info"])
    msgs = [(t, m) for t, lvl, m in out["events"] if lvl != "info"]
    t_brake, brake = next((t, m) for t, m in msgs if m.startswith("braking:"))
    assert "'B'" in brake and "inside the 1.00 m safety radius" in brake
    t_land, land = next((t, m) for t, m in msgs if "landing" in m)
    assert "braking is not slowing the drone" in land and t_land - t_brake <= 0.6
    assert out["last"]["phase"] == "ground" and not out["last"]["armed"], out["events"]


@pytest.mark.xfail(strict=True, reason="an attitude brake through a mirrored plant accelerates the drone "
                   "(1.0 -> 2.0 m/s in 0.5 s) and the autopilot's LAND coasts on: the drone comes to ~0.5 m "
                   "of B's eye; stopping it needs a brake that checks its own effect (level, or inverted)")
@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_a_mirrored_heading_never_enters_the_radius(tmp_path, autopilot):
    out = fly(tmp_path, autopilot, "yaw_sign = -1")
    assert out["closest"][0] >= RADIUS, out["closest"]
