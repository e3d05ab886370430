"""Issue 14's numbers in the closed loop: the paper's experiments and walk-circle flown
lock-step (groundstation.sim.run_lockstep: the real runtime against the SITL fake over
loopback MAVLink and NatNet, virtual time, so the numbers repeat on any machine) with the
3-axis gimbal camera (camera.toml gimbal3), on both autopilot personalities.

The station aims the gimbal at the look-at of the shot's subjects from where the drone
really is, streams it as GIMBAL_MANAGER_SET_PITCHYAW, and judges the framing through the
camera the gimbal REPORTS (GIMBAL_DEVICE_ATTITUDE_STATUS), never through what it asked.
The fixed camera (it leans with the body) is flown by tests/test_closed_loop_paper.py.

Bounds are the issue's where the scenario can reach them: framing RMS <= 0.03 on paper-1,
<= 0.05 on paper-2, walk-circle's steady framing <= 0.02. paper-3 and paper-4 ask for a
camera outside the arena's geofence for part of the move: their bound is the plan's own
floor (plan_framing_error_rms: the goals the geofence clamps) plus what the flight adds.
"""

from __future__ import annotations

import json

import pytest
from lockstep_pool import fly_all, folder

from groundstation.clock import run_virtual
from groundstation.config import load_config
from groundstation.sim import run_lockstep

RADIUS = load_config().arena.actor_radius
RUNS: dict = {}
#: framing RMS bound per scenario (issue 14), and what the flight may add to the plan floor
RMS = {"paper-1": 0.03, "paper-2": 0.05}
OVER_FLOOR = 0.05


SCENARIOS = ("paper-1", "paper-2", "paper-3", "paper-4", "walk-circle")
AUTOPILOTS = ("ardupilot", "px4")


def fly(job: tuple[str, str, str]) -> tuple[dict, list]:
    """One scenario on one personality with the gimbal3 camera, its log in ``folder`` (a
    worker of lockstep_pool): the summary and the log's ticks with a framing error."""
    name, autopilot, folder = job
    with open(f"{folder}/station.toml", "w") as f:
        f.write('[drones.D1]\ncamera = "gimbal3"\n')
    if autopilot != "ardupilot":
        with open(f"{folder}/scenarios.toml", "w") as f:
            f.write(f'[{name}.drones.D1]\nautopilot = "{autopilot}"\n')
    log = f"{folder}/{name}.gslog"
    out = run_virtual(run_lockstep(name, log_path=log, config_dir=folder))
    with open(log) as f:
        ticks = [r for r in map(json.loads, f.read().splitlines())
                 if r.get("kind") == "tick" and r.get("framing_error") is not None]
    return out, ticks


JOBS = [(n, a, folder(f"framing-{n}-{a}-gimbal3")) for n in SCENARIOS for a in AUTOPILOTS]
LOCKSTEP = [(fly, JOBS)]  # flown in the background while the suite runs (tests/lockstep_pool.py)


@pytest.fixture(scope="module", autouse=True)
def _fly_them_all():
    """Every scenario of this file on both personalities, flown in the background before its tests."""
    for (n, a, _), run in zip(JOBS, fly_all(fly, JOBS)):
        RUNS[n, a] = run


def flown(name: str, autopilot: str, tmp_path_factory) -> tuple[dict, list]:
    if (name, autopilot) not in RUNS:
        RUNS[name, autopilot] = fly((name, autopilot, str(tmp_path_factory.mktemp(f"{name}-{autopilot}-gimbal3"))))
    out, _ = RUNS[name, autopilot]
    print(f"{name} on {autopilot}, gimbal3: framing RMS {out['framing_error_rms']:.3f} (steady "
          f"{out['framing_error_rms_steady']}), plan floor {out['plan_framing_error_rms']:.3f}, aim RMS "
          f"{out['aim_error_deg_rms']:.2f} deg, in frame {out['in_frame_ratio']:.3f}, closest "
          f"{out['min_actor_distance_m']:.2f} m")
    return RUNS[name, autopilot]


@pytest.mark.parametrize("autopilot", AUTOPILOTS)
@pytest.mark.parametrize("name", SCENARIOS)
def test_the_gimbal_camera_holds_the_shot(name, autopilot, tmp_path_factory):
    out, ticks = flown(name, autopilot, tmp_path_factory)
    assert all(r["ok"] for r in out["replies"]), out["replies"]
    # the camera was judged by the gimbal's own report, every shooting tick
    judged = [r["camera"]["gimbal"] for r in ticks if r["phase"] == "flying" and r.get("camera")]
    assert judged and set(judged) == {"reported"}, set(judged)
    assert out["min_actor_distance_m"] >= RADIUS, out
    assert out["left_arena"] is False, out
    if name in RMS:
        assert out["framing_error_rms"] <= RMS[name], out
    else:
        assert out["framing_error_rms"] <= out["plan_framing_error_rms"] + OVER_FLOOR, out
    if name == "walk-circle":
        assert out["framing_error_rms_steady"] <= 0.02, out
    assert out["in_frame_ratio"] >= (0.95 if name == "paper-4" else 0.98), out
