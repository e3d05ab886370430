"""The crew scenarios of config/scenarios.toml flown lock-step (virtual time), each shot
also flown alone, and a drone's link cut mid-shot (issue 16's "Must show").

* ``dialogue-2``: paper-3's actors, D1 (ArduPilot) over B's shoulder onto A and D2 (PX4)
  the reverse, at once: no drone in the other's image, each framing within 1.5x of the
  same shot flown alone.
* ``crossing-3``: paper-4's actors crossing, D1 (ArduPilot) a two-shot, D2 (PX4) and D3
  (ArduPilot) a single each: separation, safety radius, arena, framing within 1.5x alone;
  the singles' drones cannot be kept out of the two-shot's image in this room with this
  lens (README), and the replies say so.
* ``crossing-3`` with D2's link cut mid-shot: D2 lands by its autopilot's failsafe, D1 and
  D3 keep their shots and their separation from D2.

The nine flights are deterministic (lock-step), so they are flown in the background while
the rest of the suite runs (tests/lockstep_pool.py).
"""

from __future__ import annotations

import re
import pytest
from lockstep_pool import fly_all

from groundstation.clock import run_virtual
from groundstation.fakes.actors import load_scenario
from groundstation.sim import run_lockstep

SAFETY_RADIUS = 1.0
FAULT_AT = 24.0  # s after the script starts: the shots have settled (14 s + the transitions)


def alone(script: str, drone: str) -> str:
    """The scenario's script with only ``drone``'s lines (and the waits): its shot flown
    alone, the other drones left on the floor at their homes, at the same times."""
    keep = []
    for line in script.splitlines():
        body = re.sub(r"^\s*at\s+[^:]*:\s*", "", line)
        m = re.match(r"^\s*(D\d+)\s*:", body)
        if m is None or m.group(1) == drone:
            keep.append(line)
    return "\n".join(keep)


#: dialogue-2's sentences given to no drone: a cast: block (the second sentence's
#: placement is the nearer to D1's home), then an any: line when no drone is free
CAST = """
D1: takeoff 1.6
D2: takeoff 1.6
at 12s: cast:
  MS on A screenleft and B screenright
  MS on B screenright and A screenleft
end
at 20s: any: MS on A
at 22s: D1: land
at 22s: D2: land
wait 4s
"""


def fly(job: tuple[str, str | None, bool]) -> dict:
    scenario, drone, cut = job
    script = load_scenario(scenario).script
    if drone == "cast":
        script = CAST
    elif drone is not None:
        script = alone(script, drone)
    faults = [(FAULT_AT, "link D2 down")] if cut else []
    return run_virtual(run_lockstep(scenario, script=script, faults=faults))


JOBS = [("crossing-3", None, False), ("crossing-3", None, True), ("crossing-3", "D1", False),
        ("crossing-3", "D2", False), ("crossing-3", "D3", False), ("dialogue-2", None, False),
        ("dialogue-2", "D1", False), ("dialogue-2", "D2", False), ("dialogue-2", "cast", False)]
LOCKSTEP = [(fly, JOBS)]  # flown in the background while the suite runs (tests/lockstep_pool.py)


@pytest.fixture(scope="module")
def flights() -> dict:
    return dict(zip(JOBS, fly_all(fly, JOBS)))


def _common(s: dict, names: set[str]) -> None:
    assert set(s["drones"]) == names
    assert s["min_drone_distance_m"] is not None and s["min_drone_distance_m"] >= 1.5, s["min_drone_distance_m"]
    assert not s["left_arena"]
    for name, d in s["drones"].items():
        assert d["min_actor_distance_m"] >= SAFETY_RADIUS, (name, d["min_actor_distance_m"])
        assert not d["left_arena"], name
        assert all(gap >= 1.5 for gap in d["closest_drones_m"].values()), (name, d["closest_drones_m"])


def _within_alone(flights: dict, scenario: str) -> dict:
    crew = flights[(scenario, None, False)]
    ratios = {}
    for name, d in crew["drones"].items():
        solo = flights[(scenario, name, False)]["drones"][name]
        ratios[name] = d["framing_error_rms"] / solo["framing_error_rms"]
        assert d["framing_error_rms"] <= 1.5 * solo["framing_error_rms"], (name, d["framing_error_rms"],
                                                                            solo["framing_error_rms"])
    return ratios


def test_dialogue_2_both_cameras_clean_and_framed_as_well_as_alone(flights):
    s = flights[("dialogue-2", None, False)]
    _common(s, {"D1", "D2"})
    assert s["drone_in_frame_ratio"] == 0.0 and s["occlusion_ratio"] == 0.0, s["drones_seen_ticks"]
    assert s["drone_in_frame_ratio_moving"] == 0.0
    for name, d in s["drones"].items():
        assert d["in_frame_ratio"] == 1.0, (name, d["in_frame_ratio"])
        assert d["shooting_ticks"] > 500, name
    _within_alone(flights, "dialogue-2")
    # the planner said it moved the cameras within their families, and why
    said = " ".join(r["message"] + " ".join(r["warnings"]) for r in s["replies"]) + " ".join(s["events"])
    assert "family" in said, said


def test_crossing_3_keeps_apart_and_frames_as_well_as_alone(flights):
    s = flights[("crossing-3", None, False)]
    _common(s, {"D1", "D2", "D3"})
    for name, d in s["drones"].items():  # paper-4's two-shot is hard alone too (the pair swaps sides)
        solo = flights[("crossing-3", name, False)]["drones"][name]
        assert d["in_frame_ratio"] >= solo["in_frame_ratio"] - 0.05, (name, d["in_frame_ratio"], solo["in_frame_ratio"])
    _within_alone(flights, "crossing-3")
    # no free placement exists for this crew in this room: the share is measured, and the
    # replies said which drone stays in which image
    assert s["drone_in_frame_ratio"] is not None and s["occlusion_ratio"] is not None
    if s["drone_in_frame_ratio"] > 0:
        assert any("no placement" in " ".join(r["warnings"]) for r in s["replies"]) or \
            any("no placement" in e for e in s["events"]), s["replies"]


def test_crossing_3_a_lost_link_lands_that_drone_and_the_others_fly_on(flights):
    s = flights[("crossing-3", None, True)]
    clean = flights[("crossing-3", None, False)]
    assert s["faults"] and "ok link D2 down" in s["faults"][0]
    d2 = s["drones"]["D2"]
    assert d2["position"][2] < 0.2, d2["position"]  # on the floor: its autopilot's failsafe landed it
    assert any("D2" in e and "link" in e for e in s["events"]), s["events"]
    for name in ("D1", "D3"):
        d = s["drones"][name]
        assert d["shot"] == clean["drones"][name]["shot"], name
        # kept their shots (as framed as without the fault, within 1.5x) and their separation from D2
        assert d["in_frame_ratio"] >= clean["drones"][name]["in_frame_ratio"] - 0.05, (name, d["in_frame_ratio"])
        assert d["framing_error_rms"] <= 1.5 * clean["drones"][name]["framing_error_rms"], name
        assert d["closest_drones_m"]["D2"] >= 1.5, (name, d["closest_drones_m"])
        assert d["min_actor_distance_m"] >= SAFETY_RADIUS


def test_a_cast_block_goes_to_the_drones_best_placed_and_any_waits_for_a_free_one(flights):
    s = flights[("dialogue-2", "cast", False)]
    cast = next(r for r in s["replies"] if r["line"].startswith("cast:"))
    assert cast["ok"], cast
    # D1 (home (2.6, -2.2)) is nearer the second sentence's placement, D2 the first's
    assert cast["message"] == ("D2: MS on A screenleft and B screenright; D1: MS on B screenright and A screenleft"), cast
    assert s["drones"]["D1"]["shot"] == "MS on B screenright and A screenleft"
    assert s["drones"]["D2"]["shot"] == "MS on A screenleft and B screenright"
    refused = next(r for r in s["replies"] if r["line"].startswith("any:"))
    assert not refused["ok"] and "0 free drones" in refused["message"] and "D1 flies" in refused["message"], refused
    assert s["drone_in_frame_ratio"] == 0.0
