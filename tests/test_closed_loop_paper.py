"""The paper's four experiments in the closed loop: the real runtime (tracker, planner,
navigator, controller) flying the SITL fake over loopback MAVLink and NatNet, lock-step on
virtual time (groundstation.sim.run_lockstep), so the numbers are the same on any machine.

What it shows: the transition starts where the drone really is and the camera keeps the
actors framed while it moves (paper-4 starts with the pair seen in the other left/right
order: the camera orbits A round the end of the pair), and the drone itself, not only its
setpoint, stays outside every actor's safety radius and inside the arena.
Flown on the ArduCopter personality of the fake (fitted to the recorded ArduCopter), with
the model the runtime picks for its dialect, and judged through the fixed camera as
mounted (it tilts with the body). About 35 s (four flights). Both personalities fly the
3-axis gimbal camera in tests/test_closed_loop_framing.py (issue 14's numbers), and every
camera on both in benchmarks/bench_framing.py.

Bounds: in frame at least 95 % of the shot; framing RMS under 0.3, except paper-4 under
0.4: its actors walk through each other's line of sight, where the best composition a
kinematic camera can hold already has an RMS of 0.37 (tests/test_transitions.py).
"""

from __future__ import annotations

import pytest
from lockstep_pool import fly_all, folder

from groundstation.clock import run_virtual
from groundstation.config import load_config
from groundstation.sim import run_lockstep

SCENARIOS = ("paper-1", "paper-2", "paper-3", "paper-4")
#: the fixed camera on ArduPilot; both personalities fly the gimbal camera in
#: tests/test_closed_loop_framing.py (and every camera on both in benchmarks/bench_framing.py)
AUTOPILOTS = ("ardupilot",)
RADIUS = load_config().arena.actor_radius
RMS_BOUND = {"paper-4": 0.4}
RUNS: dict = {}


def fly(job: tuple[str, str, str]) -> dict:
    """One scenario on one personality, its log in ``folder`` (a worker of lockstep_pool)."""
    name, autopilot, folder = job
    config_dir = None
    if autopilot != "ardupilot":  # the scenario's drone on the other personality
        with open(f"{folder}/scenarios.toml", "w") as f:
            f.write(f'[{name}.drones.D1]\nautopilot = "{autopilot}"\n')
        config_dir = folder
    return run_virtual(run_lockstep(name, log_path=f"{folder}/{name}.gslog", config_dir=config_dir))


JOBS = [(n, a, folder(f"paper-{n}-{a}")) for n in SCENARIOS for a in AUTOPILOTS]
LOCKSTEP = [(fly, JOBS)]  # flown in the background while the suite runs (tests/lockstep_pool.py)


@pytest.fixture(scope="module", autouse=True)
def _fly_them_all():
    """Every scenario of this file, flown in the background before its tests."""
    for (n, a, _), out in zip(JOBS, fly_all(fly, JOBS)):
        RUNS[n, a] = out


def flown(name: str, tmp_path_factory, autopilot: str = "ardupilot") -> dict:
    if (name, autopilot) not in RUNS:
        RUNS[name, autopilot] = fly((name, autopilot, str(tmp_path_factory.mktemp(f"{name}-{autopilot}"))))
    out = RUNS[name, autopilot]
    print(f"{name} on {autopilot}: in frame {out['in_frame_ratio']:.3f}, framing RMS / max "
          f"{out['framing_error_rms']:.3f} / {out['framing_error_max']:.3f}, closest "
          f"{out['min_actor_distance_m']:.2f} m, tracking RMS {out['tracking_error_rms_m']:.3f} m")
    return out


@pytest.mark.parametrize("autopilot", AUTOPILOTS)
@pytest.mark.parametrize("name", SCENARIOS)
def test_the_paper_in_the_closed_loop(name, autopilot, tmp_path_factory):
    out = flown(name, tmp_path_factory, autopilot)
    assert all(r["ok"] for r in out["replies"]), out["replies"]
    assert out["in_frame_ratio"] >= 0.95, out
    assert out["framing_error_rms"] < RMS_BOUND.get(name, 0.3), out
    assert out["min_actor_distance_m"] >= RADIUS, out
    assert out["left_arena"] is False, out
    # issue 14: once a transition has ended the shot is held to a few hundredths (paper-2's
    # actor walks corners all shot long: a fixed camera leans with every turn); the aim and
    # the plan's own framing are reported
    steady = out["framing_error_rms_steady"]
    if steady is not None:
        assert steady < (0.25 if name == "paper-2" else 0.03), out
    assert 0.0 <= out["aim_error_deg_rms"] < 15.0, out
    assert 0.0 <= out["plan_framing_error_rms"] <= out["framing_error_rms"] + 0.05, out
