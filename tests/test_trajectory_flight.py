"""Predefined trajectories flown in the closed loop (issue 18's "Must show"), lock-step on
the SITL fake (tests/lockstep_pool.py), each measured on the flight log with geometry
written here (none of groundstation/trajectory.py or planner.py):

- a framing-space trajectory flown round paper-2's walking actor keeps its keyframes: the
  subject's screen position through the camera as mounted (the gimbal's report) against
  the keyframes' screen positions interpolated here (the sine ease of each segment), RMS
  <= 0.05; a bad trajectory file loaded mid-flight is refused in one line and the
  trajectory flies on;
- a take: paper-1's transition round the still actor, extracted from the flight log with
  ``groundstation traj extract`` and flown again on the same scenario, reproduces the
  camera's path relative to the actor (its position in the actor's frame) within 10 cm RMS.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from lockstep_pool import fly_all, folder

from groundstation.clock import run_virtual
from groundstation.sim import run_lockstep

#: the trajectory flown round the walking actor: 18 s, turning round A's left, widening
ROUND = """
name = "round-A"
easing = "sine"

[[key]]
t = 0.0
subjects = ["A"]
screen = { A = [0.0, 0.33] }
profile_deg = 45.0
vertical_deg = 5.0
size = "MS"

[[key]]
t = 8.0
subjects = ["A"]
screen = { A = [-0.3, 0.3] }
profile_deg = 90.0
vertical_deg = 15.0
size = "MLS"

[[key]]
t = 18.0
subjects = ["A"]
screen = { A = [0.3, 0.2] }
profile_deg = 30.0
vertical_deg = 0.0
size = "FS"
"""
#: the screen keyframes of ROUND, for the checker: (t, x, y)
ROUND_SCREEN = [(0.0, 0.0, 0.33), (8.0, -0.3, 0.3), (18.0, 0.3, 0.2)]
BAD = '[[key]]\nt = 0.0\nsubjects = ["A"]\nscreen = { A = [0.0, 0.3] }\n[[key]]\nt = "six"\n'


def _ticks(log: Path) -> list:
    return [r for r in map(json.loads, log.read_text().splitlines())
            if r.get("kind") == "tick" and r.get("pose") and r["phase"] == "flying"]


def _station(where: str, autopilot: str, scenario: str) -> None:
    Path(where, "station.toml").write_text('[drones.D1]\ncamera = "gimbal3"\n')
    Path(where, "scenarios.toml").write_text(f'[{scenario}.drones.D1]\nautopilot = "{autopilot}"\n')


def _fly(scenario: str, script: str, where: str, log: str) -> tuple[dict, list]:
    path = Path(where, log)
    path.unlink(missing_ok=True)  # a log opened again appends a run
    out = run_virtual(run_lockstep(scenario, script=script, log_path=path, config_dir=where))
    return out, _ticks(path)


def fly_round(job: tuple[str, str]) -> tuple[dict, list]:
    """paper-2 with the round trajectory, and a bad file loaded while it flies."""
    autopilot, where = job
    _station(where, autopilot, "paper-2")
    Path(where, "round.toml").write_text(ROUND)
    Path(where, "bad.toml").write_text(BAD)
    script = (f"takeoff 1.6\nwait 3s\ntraj load round {where}/round.toml\ntraj fly round\nwait 5s\n"
              f"traj load bad {where}/bad.toml\nwait 22s\nland\nwait 4s\n")
    return _fly("paper-2", script, where, "round.gslog")


def fly_take(job: tuple[str, str]) -> tuple[dict, list, dict, list, str, float]:
    """paper-1's transition flown, extracted as a take with the command line, flown again."""
    from groundstation.cli import main
    autopilot, where = job
    _station(where, autopilot, "paper-1")
    # `status` marks the take's start in the log (the same script time in both flights)
    first, ticks = _fly("paper-1", "takeoff 1.6\nwait 3s\nMS on A front\nat 13s: status\nMS on A 34backright\n"
                        "wait 12s\nland\nwait 4s\n", where, "first.gslog")
    t0 = next(r["t"] for r in map(json.loads, Path(where, "first.gslog").read_text().splitlines())
              if r.get("kind") == "operator" and r["line"] == "status")
    take = f"{where}/take.toml"
    assert main(["traj", "extract", f"{where}/first.gslog", take, "--drone", "D1", "--from", f"{t0}",
                 "--to", f"{t0 + 11.0}", "--config", where]) == 0
    again, ticks2 = _fly("paper-1", f"takeoff 1.6\nwait 3s\nMS on A front\nat 13s: traj load take {take}\n"
                         "at 13s: traj fly take\nwait 12s\nland\nwait 4s\n", where, "again.gslog")
    return first, ticks, again, ticks2, Path(take).read_text(), t0


ROUND_JOBS = [("ardupilot", folder("traj-round-ardupilot"))]
TAKE_JOBS = [("px4", folder("traj-take-px4"))]
LOCKSTEP = [(fly_round, ROUND_JOBS), (fly_take, TAKE_JOBS)]  # flown in the background


@pytest.fixture(scope="module")
def round_flight():
    (run,) = fly_all(fly_round, ROUND_JOBS)
    return run


@pytest.fixture(scope="module")
def take_flights():
    (run,) = fly_all(fly_take, TAKE_JOBS)
    return run


def _keyframe_screen(tau: float) -> tuple[float, float]:
    """ROUND's screen position at ``tau`` s: each segment's sine ease, linear in x and y."""
    for (ta, xa, ya), (tb, xb, yb) in zip(ROUND_SCREEN, ROUND_SCREEN[1:]):
        if ta <= tau <= tb:
            w = 0.5 * (1.0 - math.cos(math.pi * (tau - ta) / (tb - ta)))
            return xa + w * (xb - xa), ya + w * (yb - ya)
    return ROUND_SCREEN[-1][1:]


def test_a_trajectory_round_a_walking_actor_keeps_its_keyframes(round_flight):
    out, ticks = round_flight
    replies = {r["line"].split()[1] + " " + r["line"].split()[2] if r["line"].startswith("traj") else r["line"]: r
               for r in out["replies"]}
    fly = replies["fly round"]
    assert fly["ok"], fly
    joined = float(fly["message"].split("joining them over ")[1].split(" s")[0]) if "joining" in fly["message"] else 0.0
    flown = [r for r in ticks if r["shot"] == "traj fly round"]
    t0 = flown[0]["t"]
    # the keyframes from the end of the join (the approach blends into them) to the last
    judged = [r for r in flown if joined <= r["t"] - t0 <= 18.0]
    assert len(judged) > 50 * (18.0 - joined) * 0.95, len(judged)
    err = []
    for r in judged:
        x, y = _keyframe_screen(r["t"] - t0)
        sx, sy = r["screen"]["A"]
        err.append((sx - x) ** 2 + (sy - y) ** 2)
    rms = math.sqrt(sum(err) / len(err))
    assert all(r["in_frame"] for r in judged)
    print(f"round-A on paper-2 (gimbal3, ArduPilot): joined over {joined:.1f} s, framing RMS against the "
          f"keyframes {rms:.4f}, max {math.sqrt(max(err)):.4f} over {len(judged)} ticks")
    assert rms <= 0.05, rms
    # the bad file: one line naming file and key; the trajectory flew on
    bad = replies["load bad"]
    assert not bad["ok"] and "bad.toml: key[2].t: must be a number" in bad["message"] and "\n" not in bad["message"]
    after = [r for r in ticks if r["t"] > t0 + 6.0 and r["t"] - t0 <= 18.0]
    assert after and all(r["shot"] == "traj fly round" for r in after)


def _actor_frame(r) -> np.ndarray:
    """The camera's position in the actor's frame: x ahead of A, y to its left, z up (m)."""
    d = np.array(r["pose"]["p"]) - np.array(r["actors"]["A"])
    h = r["headings"]["A"]
    c, s = math.cos(h), math.sin(h)
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]])


def test_a_take_flown_again_reproduces_the_cameras_path_relative_to_the_actor(take_flights):
    first, ticks, again, ticks2, take, t_take = take_flights
    assert take.startswith("# D1's take") and 'easing = "linear"' in take and take.count("[[key]]") > 40
    fly = next(r for r in again["replies"] if r["line"] == "traj fly take")
    assert fly["ok"] and "joining" not in fly["message"], fly  # it began where the take began
    t0 = next(r["t"] for r in ticks2 if r["shot"] == "traj fly take")
    t_first = [r["t"] for r in ticks]
    errors = []
    for r in ticks2:
        tau = r["t"] - t0
        if not 0.0 <= tau <= 11.0:
            continue
        i = int(np.argmin(np.abs(np.array(t_first) - (t_take + tau))))
        errors.append(float(np.linalg.norm(_actor_frame(r) - _actor_frame(ticks[i]))))
    rms = math.sqrt(sum(e * e for e in errors) / len(errors))
    moved = max(float(np.linalg.norm(_actor_frame(r) - _actor_frame(ticks2[0]))) for r in ticks2)
    print(f"take on paper-1 (gimbal3, PX4): {len(errors)} ticks, path relative to A RMS {rms * 100:.1f} cm, "
          f"max {max(errors) * 100:.1f} cm (the camera moved {moved:.2f} m round A)")
    assert len(errors) > 500 and moved > 2.0
    assert rms <= 0.10, rms
