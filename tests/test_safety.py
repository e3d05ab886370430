"""The safety supervisor: every path of supervise() and may_take_off(), with mocap drops
of 50, 200 and 1000 ms simulated tick by tick (50 Hz control, 100 Hz mocap)."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from groundstation.config import ArenaConfig, ConfigError
from groundstation.safety import (
    ACTIONS,
    APPROACH_EPS,
    SafetyConfig,
    SupervisorInputs,
    SupervisorState,
    brake_attitude,
    brake_conflict,
    braking_distance,
    geofence_excess,
    link_loss_failsafe,
    load_safety_config,
    may_take_off,
    safety_config,
    supervise,
)
from groundstation.types import Pose

CFG = SafetyConfig()
TICK = 0.02  # s, 50 Hz
FRAME = 0.01  # s, 100 Hz mocap


def hover_pose(t: float) -> Pose:
    """A hovering drone: a little motion, so no two frames repeat."""
    return Pose(t, (0.01 * math.sin(3 * t), 0.0, 1.5 + 0.005 * math.cos(2 * t)), (1.0, 0.0, 0.0, 0.0))


def fly(duration: float, *, drop: tuple[float, float] | None = None, frozen: tuple[float, float] | None = None,
        nan: tuple[float, float] | None = None, **extra) -> list[tuple[float, str, tuple]]:
    """Tick the supervisor over ``duration`` s of hover; mocap frames stop during ``drop``,
    repeat their bytes during ``frozen``, are NaN during ``nan``. Returns (t, action, events)."""
    state = SupervisorState()
    out = []
    last_frame: Pose | None = None
    frozen_pose: Pose | None = None
    n_ticks = round(duration / TICK)
    for k in range(n_ticks + 1):
        t = k * TICK
        # the latest frame at or before t (frames every FRAME s)
        ft = math.floor(t / FRAME + 1e-9) * FRAME
        while drop and drop[0] <= ft < drop[1]:
            ft -= FRAME
        if drop and ft >= drop[1] or not drop or ft < drop[0]:
            pose = hover_pose(ft)
            if frozen and frozen[0] <= ft < frozen[1]:
                frozen_pose = frozen_pose or pose
                pose = Pose(ft, frozen_pose.position, frozen_pose.orientation)
            if nan and nan[0] <= ft < nan[1]:
                pose = Pose(ft, (math.nan, 0.0, 1.5))
            last_frame = pose
        assert last_frame is not None
        inputs = SupervisorInputs(mocap_age=t - last_frame.t, pose=last_frame, armed=True, airborne=True,
                                  link_ok=True, **extra)
        state, d = supervise(state, inputs, t, CFG)
        out.append((t, d.action, d.events))
    return out


def first(run, action):
    return next((t for t, a, _ in run if a == action), None)


def test_50ms_mocap_drop_keeps_flying():
    run = fly(2.0, drop=(1.0, 1.05))
    assert {a for _, a, _ in run} == {"fly"}
    assert all(not ev for _, _, ev in run)


def test_200ms_mocap_drop_holds_then_flies_on():
    run = fly(2.0, drop=(1.0, 1.2))
    actions = [a for _, a, _ in run]
    assert "land" not in actions
    t_hold = first(run, "hold")
    # the last frame before the drop may be one FRAME before it
    assert t_hold is not None and 1.0 - FRAME + CFG.mocap_hold_timeout <= t_hold <= 1.0 + CFG.mocap_hold_timeout + TICK
    # flying again once the mocap has been back for mocap_resume
    resumed = next(t for t, a, _ in run if t > t_hold and a == "fly")
    assert 1.2 + CFG.mocap_resume - 1e-9 <= resumed <= 1.2 + CFG.mocap_resume + 2 * TICK
    assert actions[-1] == "fly"
    msgs = [e.message for _, _, evs in run for e in evs]
    assert len(msgs) == 2 and "holding" in msgs[0] and "flying on" in msgs[1]


def test_1000ms_mocap_drop_holds_then_lands_and_stays_landing():
    run = fly(3.0, drop=(1.0, 2.0))
    t_hold, t_land = first(run, "hold"), first(run, "land")
    assert t_hold is not None and t_land is not None and t_hold < t_land
    assert 1.0 + CFG.mocap_land_timeout <= t_land <= 1.0 + CFG.mocap_land_timeout + TICK
    # latched: the mocap is back at 2.0 s but the drone keeps landing
    assert all(a == "land" for t, a, _ in run if t >= t_land)
    levels = [e.level for _, _, evs in run for e in evs]
    assert levels == ["warning", "error"]


def test_frozen_pose_counts_as_lost_from_its_first_repeat():
    run = fly(3.0, frozen=(1.0, 3.0))
    t_hold, t_land = first(run, "hold"), first(run, "land")
    assert t_hold is not None and t_land is not None
    # lost from the first repeated frame, detected after frozen_frames of them
    assert t_hold <= 1.0 + max(CFG.mocap_hold_timeout, CFG.frozen_frames * FRAME) + 2 * TICK
    assert t_land <= 1.0 + CFG.mocap_land_timeout + 2 * TICK
    msgs = " ".join(e.message for _, _, evs in run for e in evs)
    assert "frozen" in msgs


def test_short_frozen_run_is_not_lost():
    run = fly(2.0, frozen=(1.0, 1.0 + (CFG.frozen_frames - 2) * FRAME))
    assert {a for _, a, _ in run} == {"fly"}


def test_identical_poses_on_the_ground_are_not_frozen():
    state = SupervisorState()
    for k in range(50):
        t = k * TICK
        state, d = supervise(state, SupervisorInputs(0.005, Pose(t - 0.005, (0.0, 0.0, 0.0))), t, CFG)
    assert d.action == "fly" and d.state == "ok"
    assert may_take_off(state, SupervisorInputs(0.005, Pose(1.0, (0.0, 0.0, 0.0))), 1.0, CFG) is None


def test_nan_pose_holds_then_lands():
    run = fly(2.5, nan=(1.0, 2.5))
    t_hold, t_land = first(run, "hold"), first(run, "land")
    assert t_hold is not None and t_land is not None
    assert t_hold <= 1.0 + CFG.mocap_hold_timeout + 2 * TICK
    assert t_land <= 1.0 + CFG.mocap_land_timeout + 2 * TICK
    assert "NaN" in " ".join(e.message for _, _, evs in run for e in evs)


def airborne(**kw) -> SupervisorInputs:
    base = dict(mocap_age=0.01, pose=None, armed=True, airborne=True, link_ok=True)
    base.update(kw)
    return SupervisorInputs(**base)


@pytest.mark.parametrize("autopilot, words", [
    ("ardupilot", ("GUIDED_NOGPS", "3 s", "levels", "FS_GCS_TIMEOUT")),
    ("px4", ("OFFBOARD", "1 s", "COM_OBL_RC_ACT 0 (Position)", "Return")),
    ("", ("unknown autopilot",)),
])
def test_link_loss_stops_streaming_and_says_what_the_autopilot_does(autopilot, words):
    s, d = supervise(SupervisorState(), airborne(), 0.0, CFG)
    s, d = supervise(s, airborne(link_ok=False, autopilot=autopilot), 0.02, CFG)
    assert d.action == "stop-streaming" and d.state == "link-lost"
    for w in words:
        assert w in d.failsafe
    assert len(d.events) == 1 and d.events[0].level == "error" and d.failsafe in d.events[0].message
    s, d = supervise(s, airborne(link_ok=False, autopilot=autopilot), 0.04, CFG)
    assert d.action == "stop-streaming" and not d.events  # said once
    # the link back while still in the air: land, latched
    s, d = supervise(s, airborne(), 3.0, CFG)
    assert d.action == "land" and "link back" in d.events[0].message
    s, d = supervise(s, airborne(), 3.02, CFG)
    assert d.action == "land"
    # down and disarmed: released
    s, d = supervise(s, SupervisorInputs(0.01, armed=False, airborne=False), 10.0, CFG)
    assert d.state == "ok" and d.action == "fly"


def test_failsafe_report_uses_the_autopilot_parameters():
    assert "COM_OBL_RC_ACT 4 (Land)" in link_loss_failsafe("px4", {"COM_OBL_RC_ACT": 4, "COM_OF_LOSS_T": 0.5})
    assert "NAV_RCL_ACT" not in link_loss_failsafe("px4", {"COM_OBL_RC_ACT": 5})
    assert "1.5 s (GUID_TIMEOUT)" in link_loss_failsafe("ardupilot", {"GUID_TIMEOUT": 1.5})


def test_low_battery_warns_once_then_lands():
    s = SupervisorState()
    events = []
    actions = []
    for k, b in enumerate([0.5, 0.24, 0.22, 0.2, 0.15, 0.3]):
        s, d = supervise(s, airborne(battery=b), k * TICK, CFG)
        events += d.events
        actions.append(d.action)
    assert actions == ["fly", "fly", "fly", "fly", "land", "land"]  # a battery reading back up does not cancel
    assert [e.level for e in events] == ["warning", "error"]
    assert "15%" in events[1].message


def test_planner_failure_holds_never_flies_then_lands():
    s = SupervisorState()
    s, d = supervise(s, airborne(failure="placement: no camera position"), 0.0, CFG)
    assert d.action == "hold" and d.state == "hold" and "placement" in d.events[0].message
    s, d = supervise(s, airborne(failure="placement: no camera position"), 0.02, CFG)
    assert d.action == "hold" and not d.events
    s, d = supervise(s, airborne(), 0.04, CFG)
    assert d.action == "fly" and "working again" in d.events[0].message
    t = 1.0
    while True:
        s, d = supervise(s, airborne(failure="controller: NaN command"), t, CFG)
        if d.action != "hold":
            break
        t += TICK
    assert d.action == "land" and math.isclose(t - 1.0, CFG.failure_land_timeout, abs_tol=TICK + 1e-9)


def test_geofence_breach_lands():
    arena = ArenaConfig((8.0, 6.0, 3.0), 0.5, 1.0)
    s, d = supervise(SupervisorState(), airborne(position=(3.6, 0.0, 1.0)), 0.0, CFG, arena)
    assert d.action == "fly"  # 0.1 m past the fence: inside the tolerance
    s, d = supervise(s, airborne(position=(3.9, 0.0, 1.0)), 0.02, CFG, arena)
    assert d.action == "land" and "geofence" in d.events[0].message


def test_take_off_needs_fresh_good_mocap_link_and_battery():
    s = SupervisorState()
    ground = dict(armed=True, airborne=False, link_ok=True)
    ok = SupervisorInputs(0.02, Pose(0.0, (0.0, 0.0, 0.0)), battery=0.9, **ground)
    assert may_take_off(s, ok, 0.0, CFG) is None
    cases = {
        "link": SupervisorInputs(0.02, battery=0.9, armed=True, link_ok=False),
        "no mocap": SupervisorInputs(None, battery=0.9, **ground),
        "0.50 s old": SupervisorInputs(0.5, battery=0.9, **ground),
        "invalid": SupervisorInputs(0.02, Pose(0.0, (math.nan, 0.0, 0.0)), **ground),
        "battery 20%": SupervisorInputs(0.02, battery=0.2, **ground),
        "planner": SupervisorInputs(0.02, failure="planner: no shot", **ground),
    }
    for word, inputs in cases.items():
        reason = may_take_off(s, inputs, 0.0, CFG)
        assert reason is not None and word in reason and reason.startswith("take-off refused")
    landing = SupervisorState(state="landing", reason="battery")
    assert "landing in progress" in may_take_off(landing, ok, 0.0, CFG)


def test_on_the_ground_without_mocap_says_so_once():
    # a station that just started: the drone's first frames are on their way, not said yet
    s, d = supervise(SupervisorState(), SupervisorInputs(None), 0.0, CFG)
    assert d.state == "no-mocap" and d.action == "fly" and not d.events
    s, d = supervise(s, SupervisorInputs(None), 2.1, CFG)  # never seen after 2 s: said
    assert d.state == "no-mocap" and "take-off refused" in d.events[0].message
    s, d = supervise(s, SupervisorInputs(None), 2.12, CFG)
    assert not d.events
    s, d = supervise(s, SupervisorInputs(0.01), 2.14, CFG)
    assert d.state == "ok" and not d.events
    # seen, then lost on the ground: said at once
    s, d = supervise(s, SupervisorInputs(0.5), 2.16, CFG)
    assert d.state == "no-mocap" and "take-off refused" in d.events[0].message


def test_config_from_arena_toml_and_its_errors():
    assert load_safety_config() == SafetyConfig()  # the shipped file says the defaults
    assert safety_config({"mocap_hold_timeout": 0.2, "mocap_land_timeout": 1.0}).mocap_land_timeout == 1.0
    with pytest.raises(ConfigError, match=r"arena.toml: unknown key safety.mocap_timeout"):
        safety_config({"mocap_timeout": 1})
    with pytest.raises(ConfigError, match=r"safety.low_battery: must be a fraction"):
        safety_config({"low_battery": 15})
    with pytest.raises(ConfigError, match=r"safety.frozen_frames"):
        safety_config({"frozen_frames": 1.5})
    with pytest.raises(ConfigError, match=r"mocap_land_timeout .* must be longer"):
        safety_config({"mocap_land_timeout": 0.05})


inputs_st = st.builds(
    SupervisorInputs,
    mocap_age=st.one_of(st.none(), st.floats(0.0, 3.0)),
    pose=st.one_of(st.none(), st.builds(lambda x, t: Pose(t, (x, 0.0, 1.0)),
                                        st.sampled_from([0.0, 1.0, math.nan]), st.floats(0, 10))),
    pose_valid=st.booleans(),
    link_ok=st.booleans(),
    battery=st.one_of(st.none(), st.floats(0.0, 1.0)),
    failure=st.one_of(st.none(), st.just("planner: boom")),
    armed=st.booleans(),
    airborne=st.booleans(),
    autopilot=st.sampled_from(["ardupilot", "px4", ""]),
)


@settings(max_examples=150, deadline=None)
@given(st.lists(inputs_st, min_size=1, max_size=40))
def test_supervisor_properties(seq):
    """Whatever happens: a known action; a failing planner, stale mocap or a lost link in
    the air never flies; a landing in the air stays a landing (or stops streaming) until
    the drone is down and disarmed."""
    s = SupervisorState()
    landing = False
    last_good = None
    for k, i in enumerate(seq):
        t = k * TICK
        s, d = supervise(s, i, t, CFG)
        if i.mocap_age is not None and i.pose_valid and (i.pose is None or math.isfinite(i.pose.position[0])):
            last_good = t - i.mocap_age
        assert d.action in ACTIONS
        assert all(e.level in ("info", "warning", "error") and e.message for e in d.events)
        up = i.airborne
        if up and not i.link_ok:
            assert d.action == "stop-streaming" and d.failsafe
        if up and i.link_ok:
            if i.failure or last_good is None or t - last_good > CFG.mocap_hold_timeout:
                assert d.action != "fly"
            if landing:
                assert d.action == "land"
        if not up:
            landing = False
        elif d.action == "land":
            landing = True


def test_landing_holds_through_touch_down_until_disarmed():
    s, d = supervise(SupervisorState(), airborne(battery=0.1), 0.0, CFG)
    assert d.action == "land"
    s, d = supervise(s, SupervisorInputs(0.01, armed=True, airborne=False, battery=0.1), 5.0, CFG)
    assert d.action == "land" and d.state == "landing"
    s, d = supervise(s, SupervisorInputs(0.01, armed=False, airborne=False, battery=0.1), 6.0, CFG)
    assert d.state == "ok" and "cleared" in d.events[0].message
    assert "battery 10%" in may_take_off(s, SupervisorInputs(0.01, battery=0.1), 6.0, CFG)


# ---------------------------------------------------------------------------
# The drone itself: its braking path, divergence, the geofence's numbers, take-off
# ---------------------------------------------------------------------------

ARENA = ArenaConfig((8.0, 6.0, 3.0), 0.5, 1.0)
EYE = (0.0, 0.0, 1.6)


def flying_at(t: float, position, velocity, heading: float = 0.0, **kw) -> SupervisorInputs:
    """An airborne drone with fresh mocap at ``position`` (m, plus 0.1 mm of jitter, so
    no two frames repeat) moving at ``velocity`` (m/s)."""
    position = (position[0] + 1e-4 * math.sin(97.0 * t), position[1], position[2])
    pose = Pose.from_heading(t - 0.005, position, heading)
    base = dict(mocap_age=0.005, pose=pose, armed=True, airborne=True, link_ok=True, position=tuple(position),
                velocity=tuple(velocity), actors={"A": EYE})
    base.update(kw)
    return SupervisorInputs(**base)


def simulated_path(position, velocity, cfg=CFG, dt=1e-3):
    """The braking point mass itself, integrated: |v| for brake_reaction, then brake_accel
    against the velocity until it stands. Positions (m)."""
    p, v = list(position), list(velocity)
    speed = math.sqrt(sum(c * c for c in v))
    out, t = [tuple(p)], 0.0
    while speed > 1e-9:
        if t >= cfg.brake_reaction:
            new = max(0.0, speed - cfg.brake_accel * dt)
            v = [c * new / speed for c in v]
            speed = new
        p = [p[k] + v[k] * dt for k in range(3)]
        out.append(tuple(p))
        t += dt
    return out


def test_the_braking_distance_is_reaction_plus_stopping():
    assert braking_distance(1.0, CFG) == pytest.approx(1.0 * 0.25 + 1.0 / (2 * 2.0))
    assert braking_distance(0.0, CFG) == 0.0
    path = simulated_path((0.0, 0.0, 1.0), (0.6, 0.8, 0.0))
    assert math.dist(path[0], path[-1]) == pytest.approx(braking_distance(1.0, CFG), abs=2e-3)


def test_a_drone_flying_at_an_actor_brakes_with_its_numbers():
    # 1.40 m from A's eye at 1 m/s straight at it: the path (0.50 m) ends 0.90 m from it
    s, d = supervise(SupervisorState(), flying_at(0.0, (-1.4, 0.0, 1.6), (1.0, 0.0, 0.0)), 0.0, CFG, ARENA)
    assert d.action == "brake" and d.state == "brake"
    (e,) = d.events
    assert e.level == "warning" and "'A'" in e.message and "0.90 m" in e.message and "1.00 m/s" in e.message
    assert "1.40 m away" in e.message
    # the same speed 1.60 m out stops 1.10 m from A: flies
    _, d = supervise(SupervisorState(), flying_at(0.0, (-1.6, 0.0, 1.6), (1.0, 0.0, 0.0)), 0.0, CFG, ARENA)
    assert d.action == "fly" and not d.events
    # passing by 1.2 m to the side: flies
    _, d = supervise(SupervisorState(), flying_at(0.0, (-1.0, 1.2, 1.6), (1.0, 0.0, 0.0)), 0.0, CFG, ARENA)
    assert d.action == "fly"


def test_braking_goes_on_until_the_drone_stands_then_it_flies_on():
    """A drone flying at A at 1 m/s from 3 m: the rule fires as its path first touches the
    radius, the drone (braking at brake_accel after the reaction) stands outside it, and
    the supervisor lets it fly on once it is slower than brake_release_speed."""
    s = SupervisorState()
    x, v, t, actions, braking_since = -3.0, 1.0, 0.0, [], None
    while t < 4.0:
        s, d = supervise(s, flying_at(t, (x, 0.0, 1.6), (v, 0.0, 0.0)), t, CFG, ARENA)
        actions.append((t, x, d.action, d.events))
        if d.action == "brake" and braking_since is None:
            braking_since = t
        if braking_since is not None and t - braking_since >= CFG.brake_reaction:
            v = max(0.0, v - CFG.brake_accel * TICK)
        x += v * TICK
        t += TICK
    t_brake = first([(tt, a, e) for tt, _, a, e in actions], "brake")
    x_brake = next(xx for tt, xx, _, _ in actions if tt == t_brake)
    # the path (0.50 m at 1 m/s) first reaches the 1.00 m radius 1.50 m from the eye
    assert -1.5 - TICK <= x_brake <= -1.5 + 1e-9
    released = next(tt for tt, _, a, _ in actions if tt > t_brake and a == "fly")
    stop = t_brake + CFG.brake_reaction + (1.0 - CFG.brake_release_speed) / CFG.brake_accel
    assert stop - 2 * TICK <= released <= stop + 4 * TICK  # whole ticks of reaction and of braking
    assert all(a == "brake" for tt, _, a, _ in actions if t_brake <= tt < released)
    assert all(a == "fly" for tt, _, a, _ in actions if tt >= released or tt < t_brake)
    msgs = [e.message for _, _, _, evs in actions for e in evs]
    assert len(msgs) == 2 and "braking" in msgs[0] and "braked to" in msgs[1] and "flying on" in msgs[1]
    assert math.dist((x, 0.0, 1.6), EYE) >= ARENA.actor_radius - TICK * 1.0  # it stood outside


def test_a_drone_that_does_not_stop_lands_after_brake_land_timeout():
    s = SupervisorState()
    t, landed = 0.0, None
    while t < 5.0:
        s, d = supervise(s, flying_at(t, (-1.4, 0.0, 1.6), (1.0, 0.0, 0.0)), t, CFG, ARENA)
        if d.action == "land":
            landed = (t, d.events)
            break
        assert d.action == "brake"
        t += TICK
    assert landed is not None and landed[0] == pytest.approx(CFG.brake_land_timeout, abs=TICK + 1e-9)
    (e,) = landed[1]
    assert e.level == "error" and "still braking" in e.message and "1.00 m/s" in e.message and "'A'" in e.message


def test_a_drone_inside_the_radius_moving_out_or_hovering_is_not_braked():
    # the actor walked up to it: the navigator moves it out; braking in place would not
    for v in ((-0.5, 0.0, 0.0), (0.0, 0.005, 0.0), (0.0, 0.0, 0.0)):
        _, d = supervise(SupervisorState(), flying_at(0.0, (-0.8, 0.0, 1.6), v), 0.0, CFG, ARENA)
        assert d.action == "fly", v
    _, d = supervise(SupervisorState(), flying_at(0.0, (-0.8, 0.0, 1.6), (0.3, 0.0, 0.0)), 0.0, CFG, ARENA)
    assert d.action == "brake"  # ... but closing in further is


def test_an_actor_walking_away_from_a_following_drone_is_no_threat():
    inputs = flying_at(0.0, (-1.3, 0.0, 1.6), (0.8, 0.0, 0.0))
    _, d = supervise(SupervisorState(), inputs, 0.0, CFG, ARENA)
    assert d.action == "brake"  # a standing actor: the path ends 0.96 m from the eye
    walking = replace(inputs, actor_velocities={"A": (0.8, 0.0, 0.0)})
    _, d = supervise(SupervisorState(), walking, 0.0, CFG, ARENA)
    assert d.action == "fly"
    # one walking towards the drone is not credited: the drone's own path decides
    towards = replace(inputs, actor_velocities={"A": (-0.8, 0.0, 0.0)})
    _, d = supervise(SupervisorState(), towards, 0.0, CFG, ARENA)
    assert d.action == "brake"


def test_a_braking_path_out_of_the_geofence_brakes_and_names_the_wall():
    # x max of the fence is 3.50 m; at 1 m/s from 3.30 m the path ends at 3.80 m
    s, d = supervise(SupervisorState(), flying_at(0.0, (3.3, 0.0, 1.0), (1.0, 0.0, 0.0), actors={}), 0.0, CFG,
                     ARENA)
    assert d.action == "brake"
    (e,) = d.events
    assert "0.30 m past the geofence (x max 3.50 m)" in e.message and "1.00 m/s" in e.message
    assert "-0.20 m past it" in e.message
    # gliding along the fence, a hair past it: flies
    _, d = supervise(SupervisorState(), flying_at(0.0, (3.52, 0.0, 1.0), (0.0, 1.0, 0.0), actors={}), 0.0, CFG,
                     ARENA)
    assert d.action == "fly"
    # coming back in from past it: flies (the landing rule's tolerance has not been passed)
    _, d = supervise(SupervisorState(), flying_at(0.0, (3.7, 0.0, 1.0), (-1.0, 0.0, 0.0), actors={}), 0.0, CFG,
                     ARENA)
    assert d.action == "fly"


vec3 = st.tuples(st.floats(-3.0, 3.0), st.floats(-2.5, 2.5), st.floats(0.2, 2.5))
vel3 = st.tuples(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0), st.floats(-1.0, 1.0))


@settings(max_examples=300, deadline=None)
@given(vec3, vel3, vec3)
def test_the_braking_rule_is_exactly_the_path_of_the_braking_drone(position, velocity, eye):
    """Against the point mass integrated on its own: a path that enters the radius from
    outside always brakes; a rule that says clear means the drone, braking, stays out
    (or, already inside, gets no more than APPROACH_EPS closer)."""
    r = ARENA.actor_radius
    c = brake_conflict(position, velocity, {"A": eye}, CFG, None, r)
    path = simulated_path(position, velocity, dt=2e-3)
    now = math.dist(position, eye)
    closest = min(math.dist(p, eye) for p in path)
    if c is None:
        assert closest >= r - 2e-3 or (now < r and now - closest <= APPROACH_EPS + 2e-3)
    else:
        assert c.actor and c.distance == pytest.approx(closest, abs=3e-3) and c.distance < r
        assert now >= r or now - c.distance > APPROACH_EPS
        assert c.speed == pytest.approx(math.sqrt(sum(v * v for v in velocity)))


@settings(max_examples=200, deadline=None)
@given(st.tuples(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0), st.just(0.0)), st.floats(-math.pi, math.pi),
       st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.just(0.0)) | st.just((0.0, 0.0, 0.0)))
def test_the_brake_command_decelerates_towards_its_target(velocity, heading, target):
    # the target: rest, or the least motion that gives way to a walker (navigator.give_way)
    roll, pitch = brake_attitude(velocity, heading, CFG, target=target)
    velocity = tuple(velocity[k] - target[k] for k in range(3))
    g = 9.80665
    fwd, left = -g * math.tan(pitch), -g * math.tan(roll)  # the controller's convention, inverted
    ax = math.cos(heading) * fwd - math.sin(heading) * left
    ay = math.sin(heading) * fwd + math.cos(heading) * left
    speed = math.hypot(velocity[0], velocity[1])
    a = math.hypot(ax, ay)
    assert a <= CFG.brake_accel + 1e-9
    assert a == pytest.approx(min(CFG.brake_accel, CFG.brake_gain * speed), abs=1e-9)
    if speed > 1e-6:
        assert (ax * velocity[0] + ay * velocity[1]) / (a * speed) == pytest.approx(-1.0, abs=1e-9)
    assert brake_attitude((0.0, 0.0, 0.0), heading, CFG) == (0.0, 0.0)
    assert brake_attitude(target, heading, CFG, target=target) == (0.0, 0.0)


def hover_with(t: float, heading: float, setpoint, course: float, **kw) -> SupervisorInputs:
    return flying_at(t, (-2.0, -1.5, 1.5), (0.0, 0.0, 0.0), heading, actors={}, setpoint=setpoint, course=course, **kw)


def test_a_heading_that_runs_away_from_the_course_brakes_then_lands():
    s, run = SupervisorState(), []
    t = 0.0
    while t < 6.0:  # the heading drifts off the course at 40 deg/s
        heading = math.radians(40.0) * t
        s, d = supervise(s, hover_with(t, heading, (-2.0, -1.5, 1.5), 0.0), t, CFG, ARENA)
        run.append((t, d.action, d.events))
        if d.action == "land":
            break
        t += TICK
    crossed = 45.0 / 40.0
    t_brake, t_land = first(run, "brake"), first(run, "land")
    assert t_brake == pytest.approx(crossed + CFG.divergence_time, abs=2 * TICK)
    assert t_land == pytest.approx(t_brake + CFG.divergence_recover, abs=2 * TICK)
    assert all(a == "fly" for tt, a, _ in run if tt < t_brake)
    msgs = [e for _, _, evs in run for e in evs]
    assert [e.level for e in msgs] == ["error", "error"]
    assert "diverging" in msgs[0].message and "deg off the setpoint's course" in msgs[0].message
    assert "bound 45 deg" in msgs[0].message
    assert "still diverging" in msgs[1].message and "landing" in msgs[1].message


def test_a_growing_tracking_error_brakes_a_shrinking_one_does_not():
    def run(distance_at):
        s, out = SupervisorState(), []
        for k in range(300):
            t = k * TICK
            sp = (-2.0 + distance_at(t), -1.5, 1.5)
            s, d = supervise(s, hover_with(t, 0.0, sp, 0.0), t, CFG, ARENA)
            out.append((t, d.action, d.events))
        return out
    growing = run(lambda t: 0.5 + 0.4 * t)  # past 1.0 m at 1.25 s
    t_brake = first(growing, "brake")
    assert t_brake == pytest.approx(1.25 + CFG.divergence_time, abs=2 * TICK)
    msg = next(e.message for _, _, evs in growing for e in evs)
    assert "from the setpoint and growing" in msg and "bound 1.00 m" in msg
    # take-off: 1.6 m below the setpoint at first, closing in: never
    climbing = run(lambda t: max(0.1, 1.6 - 0.5 * t))
    assert {a for _, a, _ in climbing} == {"fly"}
    # a shot's course jumping 120 deg and the drone turning to it at 60 deg/s: never
    s = SupervisorState()
    for k in range(200):
        t = k * TICK
        heading = min(math.radians(120.0), math.radians(60.0) * t)
        s, d = supervise(s, hover_with(t, heading, (-2.0, -1.5, 1.5), math.radians(120.0)), t, CFG, ARENA)
        assert d.action == "fly"


def test_divergence_that_recovers_flies_on():
    s = SupervisorState()
    for k in range(200):  # past 45 deg at 1.5 s, 60 deg off from 2 s: braking from 3 s
        t = k * TICK
        s, d = supervise(s, hover_with(t, math.radians(min(60.0, 30 * t)), (-2.0, -1.5, 1.5), 0.0), t, CFG, ARENA)
    assert d.action == "brake"
    s, d = supervise(s, hover_with(4.0, 0.1, (-2.0, -1.5, 1.5), 0.0), 4.0, CFG, ARENA)
    assert d.action == "fly" and "back within bounds" in d.events[0].message


def test_the_geofence_landing_says_how_far_past_it_the_drone_is():
    s, d = supervise(SupervisorState(), airborne(position=(3.9, 0.0, 1.0)), 0.0, CFG, ARENA)
    assert d.action == "land"
    assert "0.40 m past the geofence (x max 3.50 m" in d.events[0].message
    s, d = supervise(SupervisorState(), airborne(position=(0.0, -3.0, 1.0)), 0.0, CFG, ARENA)
    assert "0.50 m past the geofence (y min -2.50 m" in d.events[0].message
    assert geofence_excess(ARENA, (0.0, 0.0, 2.9)) == (pytest.approx(0.4), "z max 2.50 m")
    assert geofence_excess(ARENA, (0.0, 0.0, 1.0)) == (0.0, "")


def test_take_off_is_refused_outside_the_geofence():
    s = SupervisorState()
    ground = dict(armed=False, airborne=False, link_ok=True, battery=0.9)
    inside = SupervisorInputs(0.02, Pose(0.0, (-3.0, -2.0, 0.0)), position=(-3.0, -2.0, 0.0), **ground)
    assert may_take_off(s, inside, 0.0, CFG, ARENA) is None
    # the PX4 origin put the floor 0.42 m below the arena
    below = SupervisorInputs(0.02, Pose(0.0, (-3.0, -2.0, -0.42)), position=(-3.0, -2.0, -0.42), **ground)
    reason = may_take_off(s, below, 0.0, CFG, ARENA)
    assert reason is not None and reason.startswith("take-off refused")
    assert "0.42 m past the geofence (z min 0.00 m" in reason
    out = SupervisorInputs(0.02, Pose(0.0, (3.9, 0.0, 0.0)), position=(3.9, 0.0, 0.0), **ground)
    assert "0.40 m past the geofence (x max 3.50 m" in may_take_off(s, out, 0.0, CFG, ARENA)
    # the freshness check still comes first
    stale = replace(below, mocap_age=0.5)
    assert "0.50 s old" in may_take_off(s, stale, 0.0, CFG, ARENA)


def test_the_brake_and_divergence_keys_are_checked():
    cfg = safety_config({"brake_accel": 3.0, "brake_reaction": 0.0, "divergence_yaw_deg": 30})
    assert cfg.brake_accel == 3.0 and cfg.brake_reaction == 0.0 and cfg.divergence_yaw_deg == 30.0
    with pytest.raises(ConfigError, match=r"safety.brake_accel"):
        safety_config({"brake_accel": 0.0})
    with pytest.raises(ConfigError, match=r"safety.brake_geofence_margin: must not be negative"):
        safety_config({"brake_geofence_margin": -0.1})
    with pytest.raises(ConfigError, match=r"safety.divergence_time"):
        safety_config({"divergence_time": "long"})
    with pytest.raises(ConfigError, match=r"divergence_yaw_deg must be below 180"):
        safety_config({"divergence_yaw_deg": 200})


def test_a_brake_that_speeds_the_drone_up_lands_at_once():
    """A plant that does not do what it is asked (a mirrored heading): braking makes the
    drone faster, so the supervisor lands it instead of braking for brake_land_timeout."""
    s, t, v, x, out = SupervisorState(), 0.0, 1.0, -3.0, []
    while t < 3.0:
        s, d = supervise(s, flying_at(t, (x, 0.0, 1.6), (v, 0.0, 0.0)), t, CFG, ARENA)
        out.append((t, d.action, d.events))
        if d.action == "land":
            break
        if d.action == "brake":
            v += CFG.brake_accel * TICK  # the wrong way
        x += v * TICK
        t += TICK
    t_brake, t_land = first(out, "brake"), first(out, "land")
    assert t_brake is not None and t_land is not None
    assert t_land - t_brake <= 2 * CFG.brake_reaction + 2 * TICK
    msg = [e.message for _, _, evs in out for e in evs][-1]
    assert "braking is not slowing the drone (1.00 ->" in msg and "landing" in msg
