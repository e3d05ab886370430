"""Camera moves flown by their invariants (issue 18, groundstation/moves.py).

The closed-loop half flies the ``moves`` scenario lock-step (the real runtime against the
SITL fake over loopback MAVLink and NatNet, virtual time) and measures each move on the
flight log's tick records with geometry written here (numpy; none of moves.py or
planner.py): a pan or tilt keeps the drone within 5 cm of where it began and sweeps the
angle the end composition asks from there within 2 degrees; a dolly keeps the subject's
screen position within 0.03 (the camera as mounted: the gimbal's report) while the distance
changes by the sizes' ratio within 5 %; a track keeps the distance within 5 %; a crane keeps
it within 5 % while the vertical angle changes by the one asked within 2 degrees. The first
half checks the refusals and the words' directions on the pure functions.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from lockstep_pool import fly_all, folder

from groundstation.clock import run_virtual
from groundstation.config import load_config
from groundstation.director import direct_all
from groundstation.moves import MoveError, segments_of
from groundstation.planner import final_placement, goal_at, load_planner_config, plan_transition
from groundstation.psl import parse
from groundstation.sim import run_lockstep
from groundstation.types import Pose, WorldState

CONFIG = load_config()
PLANNER = load_planner_config()
#: the sizes' framed heights and the angles as config/framing.toml has them (m, deg)
FRAMED = {"FS": 2.00, "LS": 3.50}
HIGH_STEP = 15.0  # planner.toml's crane_step_deg: "crane up" without an angle word

# ---------------------------------------------------------------------------
# The words, on the pure planner
# ---------------------------------------------------------------------------

A = Pose.from_heading(0.0, (0.0, 1.5, 1.6), -math.pi / 2)
B = Pose.from_heading(0.0, (-2.0, 1.5, 1.6), -math.pi / 2)
WORLD = WorldState(0.0, {"A": A, "B": B})


def _plan(sentence: str, camera: str = "gimbal"):
    """The sentence's move from its first composition, as placed now."""
    cam = CONFIG.cameras[camera]
    shot = parse(sentence)
    specs = direct_all(shot, CONFIG.framing, ["A", "B"])
    start = final_placement(specs[0], WORLD.bodies, cam, PLANNER, CONFIG.arena)
    drone = Pose.from_heading(0.0, start.position, start.orientation.yaw)
    tr = plan_transition(specs[1], WORLD, drone, cam, 0.0, PLANNER, CONFIG.arena, move=shot.movements[0],
                         camera_pitch=start.orientation.pitch, actors=("A", "B"))
    return tr, goal_at(tr, WORLD, 0.0, cam, PLANNER, CONFIG.arena), goal_at(tr, WORLD, tr.tf, cam, PLANNER, CONFIG.arena)


@pytest.mark.parametrize("sentence, why", [
    ("FS on A front tilt up to FS on A screenbottom", "fixed to the body"),
    ("FS on A front dolly out to MS on A", "'dolly in'"),
    ("MS on A front dolly in to CU on A", "cannot keep moving"),  # MS is at the safety radius already
    ("FS on A front dolly in to FS on A", "nothing to dolly"),
    ("FS on A front track left to FS on B", "not all in frame"),
    ("FS on A screenleft and B screenright track left to FS on A screenleft and B screenright", "two-shot"),
    ("FS on A front crane down to high angle FS on A", "'crane up'"),
    ("FS on A front crane to FS on A", "say where the crane goes"),
    ("FS on A front pan left to FS on A", "nothing to pan"),
])
def test_a_move_whose_invariant_cannot_hold_is_refused_with_the_reason(sentence, why):
    with pytest.raises(MoveError, match=why if why.startswith("'") else why):
        _plan(sentence, "fixed" if "tilt" in sentence else "gimbal")


def test_a_sphere_move_keeps_its_subject_and_names_its_column():
    from groundstation.moves import plan_legs
    cam = CONFIG.cameras["gimbal"]
    s = "FS on A front dolly in to MS on B"
    legs = segments_of(parse(s), direct_all(parse(s), CONFIG.framing, ["A", "B"]))
    drone = Pose.from_heading(0.0, (0.0, -1.0, 1.6), math.pi / 2)
    with pytest.raises(MoveError, match=r"^column 15: dolly in: a dolly keeps its subject: the camera frames A, "
                                        r"the end composition B \(pan to change the subject\)"):
        plan_legs(legs, WORLD, drone, cam, 0.0, PLANNER, CONFIG.arena, actors=("A", "B"))
    s = "track left to FS on B"  # from the shot flying now, which frames A
    legs = segments_of(parse(s), direct_all(parse(s), CONFIG.framing, ["A", "B"]))
    with pytest.raises(MoveError, match="keeps its subject"):
        plan_legs(legs, WORLD, drone, cam, 0.0, PLANNER, CONFIG.arena, framing=("A",))


def test_the_words_directions():
    # A faces -y; the camera in front of it is on its -y side. Tracking to the camera's
    # right circles A counter-clockwise seen from above: its profile grows (34left = +45).
    tr, start, end = _plan("FS on A front track right to FS on A 34left")
    assert tr.move == "track" and math.isclose(tr.move_asked, math.radians(45.0), abs_tol=1e-6)
    assert not any("long way" in w for w in tr.warnings)
    tr, _, _ = _plan("FS on A front track left to FS on A 34left")
    assert math.isclose(tr.move_asked, math.radians(-315.0), abs_tol=1e-6)
    assert any("long way" in w for w in tr.warnings)
    # from A's front, B (2 m to A's right, as A faces) is to the camera's left: a pan left
    tr, start, end = _plan("FS on A front pan left to FS on B")
    assert tr.move == "pan" and 0.0 < tr.move_asked < math.pi and start.goal.position == end.goal.position
    tr, _, _ = _plan("FS on A front pan right to FS on B")
    assert tr.move_asked < -math.pi and any("long way" in w for w in tr.warnings)
    # a zoom on a lens without one is a dolly, and the reply says so
    tr, start, end = _plan("FS on A front zoom out to LS on A")
    assert tr.move == "dolly" and any("no zoom" in w for w in tr.warnings)
    ratio = math.dist(end.goal.position, A.position) / math.dist(start.goal.position, A.position)
    assert math.isclose(ratio, FRAMED["LS"] / FRAMED["FS"], rel_tol=1e-3)
    # a dolly the safety radius stops early goes as far as allowed, and says so
    tr, _, end = _plan("LS on A front dolly in to MLS on A")
    assert any("stops" in w and "safety radius" in w for w in tr.warnings)
    assert math.dist(end.goal.position, A.position) >= CONFIG.arena.actor_radius


def test_a_moving_shot_is_its_legs():
    specs = lambda s: direct_all(parse(s), CONFIG.framing, ["A", "B"])  # noqa: E731
    s = "FS on A front dolly in to MS on A in 4s"
    legs = segments_of(parse(s), specs(s))
    assert [leg.move and leg.move.kind.value for leg in legs] == [None, "dolly"]
    assert legs[0].spec.duration_s is None and legs[1].spec.duration_s == 4.0  # the timing is the move's
    s = "pan left to MS on B"
    legs = segments_of(parse(s), specs(s))
    assert len(legs) == 1 and legs[0].move.kind.value == "pan"
    s = "MS on A hold to MS on B"  # hold: the plain transition to the last composition, as ever
    legs = segments_of(parse(s), specs(s))
    assert len(legs) == 1 and legs[0].move is None and legs[0].spec.subjects[0].name == "B"


# ---------------------------------------------------------------------------
# The closed loop
# ---------------------------------------------------------------------------

#: the closed-loop flight, on the zoom camera (camera.toml "zoom": a 3-axis gimbal, a 4x lens):
#: the scenario's moves, a tilt after the pan, a refused move while the tilt's shot flies,
#: then the lens zoomed in and out where the camera stands
SCRIPT = """
takeoff 1.6
wait 3s
LS on A front
wait 10s
dolly in to FS on A in 4s
wait 7s
track right to FS on A 34left in 5s
wait 8s
crane up to FS on A in 4s
wait 7s
pan left to FS on B in 4s
wait 7s
tilt up to FS on B screenbottom in 3s
wait 5s
dolly out to MS on B
wait 1s
zoom in to FS on B in 3s
wait 6s
zoom out to LS on B in 3s
wait 6s
land
wait 4s
"""


def fly(job: tuple[str, str, str]) -> tuple[dict, list]:
    """SCRIPT on the moves scenario's actors with ``camera`` on ``autopilot`` (a worker
    of lockstep_pool): the summary and the log's flying ticks."""
    camera, autopilot, where = job
    with open(f"{where}/station.toml", "w") as f:
        f.write(f'[drones.D1]\ncamera = "{camera}"\n')
    with open(f"{where}/scenarios.toml", "w") as f:
        f.write(f'[moves.drones.D1]\nautopilot = "{autopilot}"\n')
    with open(f"{where}/sitl.toml", "w") as f:
        f.write("[sitl]\ncamera = true\n")  # a camera that takes MAV_CMD_SET_CAMERA_ZOOM
    log = Path(where) / "moves.gslog"
    log.unlink(missing_ok=True)  # a log opened again appends a run
    out = run_virtual(run_lockstep("moves", script=SCRIPT, log_path=log, config_dir=where))
    with open(log) as f:
        ticks = [r for r in map(json.loads, f.read().splitlines())
                 if r.get("kind") == "tick" and r.get("pose") and r["phase"] == "flying"]
    return out, ticks


JOBS = [("zoom", "ardupilot", folder("moves-zoom-ardupilot"))]
LOCKSTEP = [(fly, JOBS)]  # flown in the background while the suite runs (tests/lockstep_pool.py)


@pytest.fixture(scope="module")
def flight():
    (run,) = fly_all(fly, JOBS)
    return run


def _legs(ticks: list) -> dict:
    """Each move's ticks (the log's ``move`` field), from its first tick to 2 s after its
    progress reached 1, keyed by the words."""
    out: dict = {}
    for r in ticks:
        if r["move"]:
            out.setdefault(r["move"], []).append(r)
    legs = {}
    for move, rs in out.items():
        end = next(i for i, r in enumerate(rs) if r["progress"] is not None and r["progress"] >= 1.0)
        legs[move] = [r for r in rs if r["t"] <= rs[end]["t"] + 2.0]
    return legs


def _p(r) -> np.ndarray:
    return np.array(r["pose"]["p"])


def _eye(r, name: str) -> np.ndarray:
    return np.array(r["actors"][name])


def _dist(r, name: str) -> float:
    return float(np.linalg.norm(_p(r) - _eye(r, name)))


def _elevation(r, name: str) -> float:
    d = _p(r) - _eye(r, name)
    return math.degrees(math.asin(d[2] / np.linalg.norm(d)))


def _wrap(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


def _sy(camera: str) -> float:
    cam = CONFIG.cameras[camera]
    return cam.aspect / math.tan(0.5 * cam.hfov)


def _framed(r, name: str, camera: str) -> float:
    """The height (m) the frame covers at the subject's depth, the lens at the tick's zoom."""
    cam = CONFIG.cameras[camera]
    sy = _sy(camera) * (r.get("zoom") or 1.0)
    sx = sy / cam.aspect
    x, y = r["screen"][name]
    depth = _dist(r, name) / math.sqrt((x / sx) ** 2 + 1.0 + (y / sy) ** 2)
    return 2.0 * depth / sy


def _aim_move(rs: list, camera: str) -> tuple[float, float, float, float, float]:
    """A pan or tilt: the drift (m), the yaw and pitch swept (deg) and asked (deg): the aim
    that puts the end subject at its screen position from where the camera began (a
    roll-free camera: yaw to the subject for screen x 0, pitch off the ray by atan(y / sy))."""
    s, e = rs[0], rs[-1]
    name = next(iter(e["target_screen"]))
    drift = max(float(np.linalg.norm(_p(r) - _p(s))) for r in rs)
    d = _eye(e, name) - _p(s)
    x, y = e["target_screen"][name]
    assert abs(x) < 1e-6
    yaw = _wrap(math.degrees(e["camera"]["yaw"] - s["camera"]["yaw"]))
    pitch = math.degrees(e["camera"]["pitch"] - s["camera"]["pitch"])
    want_yaw = _wrap(math.degrees(math.atan2(d[1], d[0]) - s["camera"]["yaw"]))
    want_pitch = math.degrees(math.atan2(d[2], math.hypot(d[0], d[1])) - math.atan(y / _sy(camera))
                              - s["camera"]["pitch"])
    return drift, yaw, want_yaw, pitch, want_pitch


def test_each_move_keeps_its_invariant(flight):
    out, ticks = flight
    legs = _legs(ticks)
    assert set(legs) == {"dolly in", "track right", "crane up", "pan left", "tilt up", "zoom in", "zoom out"}, set(legs)
    figures: dict = {}
    for move in ("pan left", "tilt up"):
        drift, yaw, want_yaw, pitch, want_pitch = _aim_move(legs[move], "zoom")
        figures[move] = (drift, yaw, want_yaw, pitch, want_pitch)
        assert drift <= 0.05, (move, drift)
        assert abs(yaw - want_yaw) <= 2.0 and abs(pitch - want_pitch) <= 2.0, figures[move]
        assert abs(yaw if move == "pan left" else pitch) > 15.0  # a real sweep
    assert figures["pan left"][1] > 0.0 and figures["tilt up"][3] > 0.0  # left: CCW; up: looking higher
    for move, ratio in (("dolly in", FRAMED["FS"] / FRAMED["LS"]),):
        rs = legs[move]
        start = np.array(rs[0]["screen"]["A"])
        moved = max(float(np.linalg.norm(np.array(r["screen"]["A"]) - start)) for r in rs)
        got = _dist(rs[-1], "A") / _dist(rs[0], "A")
        figures[move] = (moved, got, ratio)
        assert moved <= 0.03, (move, moved)
        assert abs(got / ratio - 1.0) <= 0.05, (move, got, ratio)
    rs = legs["track right"]
    d0 = _dist(rs[0], "A")
    spread = max(abs(_dist(r, "A") / d0 - 1.0) for r in rs)
    bearing = [math.degrees(math.atan2(*(_p(r) - _eye(r, "A"))[1::-1])) for r in (rs[0], rs[-1])]
    figures["track right"] = (spread, _wrap(bearing[1] - bearing[0]))
    assert spread <= 0.05 and abs(_wrap(bearing[1] - bearing[0]) - 45.0) <= 2.0, figures["track right"]
    rs = legs["crane up"]
    d0 = _dist(rs[0], "A")
    spread = max(abs(_dist(r, "A") / d0 - 1.0) for r in rs)
    rise = _elevation(rs[-1], "A") - _elevation(rs[0], "A")
    figures["crane up"] = (spread, rise)
    assert spread <= 0.05 and abs(rise - HIGH_STEP) <= 2.0, figures["crane up"]
    print("moves:", {k: tuple(round(float(x), 4) for x in v) for k, v in figures.items()})
    assert out["in_frame_ratio"] > 0.9
    # a move refused while the tilt's shot flies: one line, the reason; the shot flies on
    refused = next(o for o in out["replies"] if o["line"] == "dolly out to MS on B")
    assert not refused["ok"] and "tighter" in refused["message"] and "'dolly in'" in refused["message"], refused
    t = next(o for o in ticks if o["move"] == "tilt up")["t"]
    zoom = next(o for o in ticks if o["move"] == "zoom in")["t"]
    kept = [r for r in ticks if t + 4.0 < r["t"] < zoom]
    assert zoom - t > 5.5
    assert kept and all(r["shot"].startswith("tilt up") for r in kept)


def test_a_zoom_lens_zooms_where_the_camera_stands(flight):
    """camera.toml's zoom lens: the camera holds its position, the subject keeps its screen
    position (through the lens as zoomed), the focal length changes by the sizes' ratio:
    from B framed where the tilt left it to FS, then from FS to LS."""
    out, ticks = flight
    legs = _legs(ticks)
    before = legs["zoom in"][0]
    framed = _framed(before, "B", "zoom")
    figures = {}
    for move, ratio in (("zoom in", framed / FRAMED["FS"]), ("zoom out", FRAMED["FS"] / FRAMED["LS"])):
        rs = legs[move]
        name = "B"
        drift = max(float(np.linalg.norm(_p(r) - _p(rs[0]))) for r in rs)
        start = np.array(rs[0]["screen"][name])
        moved = max(float(np.linalg.norm(np.array(r["screen"][name]) - start)) for r in rs)
        got = rs[-1]["zoom"] / rs[0]["zoom"]
        figures[move] = (drift, moved, got, ratio)
        assert drift <= 0.05 and moved <= 0.03, figures[move]
        assert abs(got / ratio - 1.0) <= 0.05, figures[move]
    print("zoom lens:", {k: tuple(round(float(x), 4) for x in v) for k, v in figures.items()})
    assert legs["zoom out"][-1]["zoom"] > 1.0  # the lens stays where it was left
    assert not any("zoom is not the vehicle's" in e for e in out.get("events", [])), out.get("events")


def test_a_zoom_lens_plans_its_focal_length_and_stops_at_its_ends():
    from groundstation.config import ConfigError, camera_from_table
    cam = CONFIG.cameras["zoom"]
    assert cam.zoom_max == 4.0 and cam.zoom == 1.0
    tele = cam.at_zoom(2.0)
    assert math.isclose(math.tan(0.5 * tele.hfov) * 2.0, math.tan(0.5 * cam.hfov)) and tele.sy == pytest.approx(2 * cam.sy)
    assert tele.at_zoom(1.0).hfov == pytest.approx(cam.hfov) and cam.at_zoom(9.0).zoom == 4.0
    tr, start, end = _plan("FS on A front zoom in to MS on A", "zoom")
    assert tr.move == "zoom" and start.goal.position == end.goal.position
    assert tr.zoom_to == pytest.approx(2.0 / 0.85) and end.goal.framing.zoom == pytest.approx(2.0 / 0.85)
    tr, _, _ = _plan("FS on A front zoom in to CU on A", "zoom")  # 5.7x asked of a 4x lens
    assert tr.zoom_to == 4.0 and any("the lens stops at 4.00x" in w for w in tr.warnings)
    with pytest.raises(MoveError, match="nothing to zoom"):
        _plan("FS on A front zoom out to LS on A", "zoom")  # at its widest already
    with pytest.raises(MoveError, match="'zoom in'"):
        _plan("FS on A front zoom out to MS on A", "zoom")
    with pytest.raises(ConfigError, match="zoom_max"):
        camera_from_table({"hfov_deg": 84.0, "aspect": 1.5, "mount": "fixed", "pitch_deg": 0.0, "zoom_max": 0.5}, "c")
