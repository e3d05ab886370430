"""The safety supervisor: every path of supervise() and may_take_off(), with mocap drops
of 50, 200 and 1000 ms simulated tick by tick (50 Hz control, 100 Hz mocap)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from groundstation.config import ArenaConfig, ConfigError
from groundstation.safety import (
    ACTIONS,
    SafetyConfig,
    SupervisorInputs,
    SupervisorState,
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
    s, d = supervise(SupervisorState(), SupervisorInputs(None), 0.0, CFG)
    assert d.state == "no-mocap" and d.action == "fly" and "take-off refused" in d.events[0].message
    s, d = supervise(s, SupervisorInputs(None), 0.02, CFG)
    assert not d.events
    s, d = supervise(s, SupervisorInputs(0.01), 0.04, CFG)
    assert d.state == "ok"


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
