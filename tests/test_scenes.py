"""Scenes nobody tuned for (issue 25), flown lock-step by the whole station against the
SITL fake: the random scenes' verdict, and the adversarial walker.

* ``random:SEED`` for the seeds 0 .. RANDOM_SEEDS-1 (fakes/scenes.py: one to three actors
  standing or walking anywhere, a drone at a corner, two shots of the vocabulary), on the
  ArduPilot personality with the fixed camera and on PX4 with the 3-axis gimbal: each passes
  the safety half of :func:`fakes.scenes.verdict` (never landed by its own station, never
  inside the safety radius in flight, never out of the arena; a walker walking into the
  autopilot's landing, which gives way to no one, is the benchmark's class of its own). The picture half (the subjects in
  frame on 98 % of the held ticks, a steady figure for every shot) is the benchmark's
  (benchmarks/bench_scenes.py, the README's table): today it fails on about half of these
  scenes, and a test that fails on every run says nothing new. The seeds are a range, not
  a choice.
* ``chase:SEED``: the same scenes with the first shot's subject turning on the drone at a
  moment drawn anywhere from the take-off to the landing (a walker at up to the
  navigator's escape speed, a standing actor setting off at up to its actor_speed): the
  drone never comes inside the radius, or the station said it could not keep clear before
  it did.

Deterministic (virtual time), flown in the background while the suite runs
(tests/lockstep_pool.py).
"""

from __future__ import annotations

import pytest
from lockstep_pool import fly_all, folder

from groundstation.clock import run_virtual
from groundstation.fakes.scenes import verdict
from groundstation.sim import run_lockstep

RANDOM_SEEDS = 20
CHASE_SEEDS = 12
COMBOS = (("ardupilot", "fixed"), ("px4", "gimbal3"))


def _config(autopilot: str, camera: str) -> str:
    from pathlib import Path
    d = Path(folder(f"scenes-{autopilot}-{camera}"))
    (d / "scenarios.toml").write_text(f'[random]\nautopilot = "{autopilot}"\n')
    if camera != "fixed":
        (d / "camera.toml").write_text(f'default = "{camera}"\n')
        (d / "station.toml").write_text(f'[drones.D1]\ncamera = "{camera}"\n')
    return str(d)


def fly(job: tuple[str, str, str]) -> dict:
    scene, autopilot, camera = job
    out = run_virtual(run_lockstep(scene, config_dir=_config(autopilot, camera)))
    return {k: out.get(k) for k in ("scene", "min_actor_distance_m", "inside_radius_at_s", "interventions",
                                    "events", "in_frame_ratio_steady", "shots", "replies", "left_arena",
                                    "safety_radius_m")} | {"verdict": verdict(out),
                                                        "safety": verdict(out, picture=False, closest_landing=False)}


RANDOM = [(f"random:{s}", *COMBOS[s % 2]) for s in range(RANDOM_SEEDS)]
CHASE = [(f"chase:{s}", *COMBOS[s % 2]) for s in range(CHASE_SEEDS)]
LOCKSTEP = [(fly, RANDOM + CHASE)]


@pytest.fixture(scope="module")
def flights() -> dict:
    jobs = RANDOM + CHASE
    return dict(zip(jobs, fly_all(fly, jobs)))


@pytest.mark.parametrize("job", RANDOM, ids=[f"{j[0]}-{j[1]}-{j[2]}" for j in RANDOM])
def test_a_random_scene_is_flown_safely(flights, job):
    s = flights[job]
    assert not s["safety"], (s["scene"], s["safety"], s["events"][-8:])


#: s before the crossing the station must have said it could not keep clear
WARNED_WITHIN = 5.0


def _said_before(s: dict, t: float) -> bool:
    """Whether the station said it could not keep clear (or its supervisor braked or landed
    the drone) in the WARNED_WITHIN s before ``t`` (s)."""
    for line in s["events"]:
        stamp, _, text = line.partition(" ")
        if t - WARNED_WITHIN <= float(stamp) <= t and ("cannot keep clear of" in text or "braking" in text):
            return True
    return any(t - WARNED_WITHIN <= at <= t for at, *_ in s["interventions"])


@pytest.mark.parametrize("job", CHASE, ids=[f"{j[0]}-{j[1]}-{j[2]}" for j in CHASE])
def test_a_walker_who_turns_on_the_drone_never_gets_inside_the_radius_unannounced(flights, job):
    s = flights[job]
    radius = s["safety_radius_m"] or 1.0
    at = s["inside_radius_at_s"]
    assert at is None or _said_before(s, at), (s["scene"], s["min_actor_distance_m"], at, s["events"][-8:])
    if at is None:
        assert s["min_actor_distance_m"] is None or s["min_actor_distance_m"] >= radius
