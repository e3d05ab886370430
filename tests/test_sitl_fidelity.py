"""The SITL fake against the recorded real autopilots (tests/data/autopilot/*).

For each personality and each recorded test (yaw steps, yaw-rate variants, tilt steps,
climb/thrust steps, setpoint loss) the fake is put in the recorded state at the test's start
(hover at 1.5 m, the recorded yaw), fed the recorded SET_ATTITUDE_TARGET stream (sent.tlog)
at the recorded times on the autopilot's clock, advanced in-process (``Autopilot.handle`` /
``advance``, no sockets), and its response is measured with the *same* functions as the
recording's ATTITUDE / LOCAL_POSITION_NED (PX4: SIH truth where the README says so).

Time base (as in the READMEs): the host send time h of a setpoint is put on the autopilot
clock by t_ap = (h - c) * rate, rate the recorded clock ratio and c the smallest
(host receive time - t_boot / rate) of the ATTITUDE rows within 0.45 s of the test start,
i.e. the smallest observed telemetry latency. Every time below is relative to the test's
first setpoint on that clock.

Run with ``-s`` to see ERRORS, the achieved error per test (fake - real).
"""

from __future__ import annotations

import csv
import gzip
import json
import math
import os
import tempfile
from functools import lru_cache
from pathlib import Path

import pytest
from pymavlink import mavutil

from groundstation.fakes.sitl.autopilot import PX4_LAND, PX4_OFFBOARD, make_autopilot
from groundstation.fakes.sitl.config import load_settings
from groundstation.fakes.sitl.physics import QuadState
from groundstation import frames

DATA = Path(__file__).parent / "data" / "autopilot"
FOLDER = {"ardupilot": "ardupilot-copter", "px4": "px4-sih"}
WARM_S = 1.5  # s of the recorded hover stream replayed before each test (fills the loops' dead times)
QUIET = {"noise.position_m": 0.0, "noise.velocity_mps": 0.0, "noise.attitude_deg": 0.0, "ready_delay_s": 0.0}

# Achieved error per test, filled by the tests: ERRORS[personality][test][metric] = (fake, real).
ERRORS: dict[str, dict[str, dict[str, tuple[float, float]]]] = {"ardupilot": {}, "px4": {}}

# --- tolerances, each with why --------------------------------------------------------------
# Telemetry is 50 Hz: every measured time is quantised to 20 ms, on the recording and on the
# fake's samples (taken at the recorded ATTITUDE times), so two measurements of the same time
# may differ by up to 2 quanta = 0.04 s before any model error.
Q = 0.02
TOL = {
    # yaw steps: ArduCopter's fake is the two-stage model (shaped target, then tracking) fitted
    # by least squares on these very replays (six steps and the eight ramp/ff tests together):
    # it leaves 0.41-0.87 deg per step; 2x that worst step plus 0.25 deg for the start offset
    # and the 20 ms sampling. PX4: the one-stage cascade fit leaves 0.49-4.14 deg per step in
    # the README; 2x its worst step plus 0.5 deg.
    "yaw_rms_deg": {"ardupilot": 2 * 0.87 + 0.25, "px4": 2 * 4.14 + 0.5},
    # dead time / t63 / t90 of the yaw steps: fit residual (ArduCopter 1 % of the step ~
    # 0.02 s at the steepest part; PX4 up to 4 % ~ 0.05 s) plus 2 quanta.
    "yaw_time_s": {"ardupilot": 0.02 + 2 * Q, "px4": 0.06 + 2 * Q},
    # overshoot (points of %): the two-stage fit gets ArduCopter's 3-10 % within 1.1 points
    # (3 allowed); PX4's 12-27 % is from an underdamped loop the cascade fit reproduces within ~8.
    "yaw_overshoot_pct": {"ardupilot": 3.0, "px4": 9.0},
    # peak yaw rate: ArduCopter's fitted target acceleration (236 deg/s^2, where the target
    # alone shows 270.6) and the tracking's damping leave the peak -5..+2 % of the recorded
    # 91-200 deg/s, + 5 deg/s of 50 Hz differentiation noise: 10 %. PX4's R 164 vs 170
    # measured: 4 %, + 10 deg/s of its noisier gyro: 12 %.
    "yaw_peak_rate_rel": {"ardupilot": 0.10, "px4": 0.12},
    # yaw-rate tests: the lag behind a perfect ramp at the end of the 2 s (README "yaw behind
    # the ramp at the end": ArduCopter ramp 0.25-0.27 s, ff 0.09 s, rate 0.15-0.20 s; PX4 ramp
    # 0.35 s, ff ~0). ArduCopter: the ramps and ff were part of the two-stage fit, which
    # leaves 0.00-0.011 s (ramp) and 0.006-0.017 s (ff) there; the lag is read from one
    # sample (the last), so + 1 quantum and a margin: 0.04 s. (With the one-stage "shaped"
    # form the ramp lag was L + 1/Kp = 0.36 s and ff 0.17 s; the tolerance was 0.15 / 0.10 s
    # then: test_a_perturbed_fake_fails shows that form now fails.) `rate` (body rates only)
    # was not fitted: the target integrates the slewed rate, lag r/(2A) + tracking, 0.155 /
    # 0.145-0.149 s at 30 deg/s and 0.22 / 0.20 s at 60 deg/s: 0.02 s + 1.5 quanta = 0.05 s.
    "ramp_lag_s": {"ardupilot": 0.04, "px4": 0.06},
    "ff_lag_s": {"ardupilot": 0.04, "px4": 0.07},
    "rate_lag_s": {"ardupilot": 0.05, "px4": 0.35},  # PX4: 0.56-0.80 s between the four tests
    # tilt: FOPDT fits leave 0.03-0.05 s spread of the delay between steps; + 2 quanta.
    "tilt_t63_s": {"ardupilot": 0.02 + 2 * Q, "px4": 0.04 + 2 * Q},
    # acceleration per degree: the drag fit's RMS 0.031 / 0.035 m/s^2 over a ~0.7-1.5 m/s^2
    # acceleration is 2-5 %, alpha 0.976 (ArduCopter) is not modelled (2.4 %), PX4 per-degree
    # numbers are against the SIH truth tilt sampled at 25 Hz: 15 % (ArduCopter 8 %).
    "accel_per_deg_rel": {"ardupilot": 0.08, "px4": 0.32},
    # (PX4: the recorded per-degree values of six alike steps spread 0.086-0.114, 30 %: the
    # SIH truth tilt differs from the estimate PX4 holds by up to 1.4 deg in a 5 deg step.)
    # climb: unit-gain SOPDT fits within 0.9-2.2 % of the step; t63 within 0.04 s + 1 quantum.
    "climb_t63_s": {"ardupilot": 0.06, "px4": 0.06},
    # PX4 thrust steps: speed after 1 s, model fit RMS 0.0036 m/s, the hover thrust of the fake
    # (0.491) vs the recorder's mean (0.4901-0.4926) shifts the steady speed by up to 0.01 m/s
    # per 0.001 of thrust: 0.05 m/s.
    "thrust_speed_mps": {"px4": 0.05},
    # setpoint loss timings: the real timers run at their own loop rates; heartbeats are 1 Hz
    # (mode only known within 1 s), texts arrive within a quantum: 0.1 s for failsafe/timeout,
    # 0.3 s for the descent start and touchdown (the fake's descent controller is the fake's
    # own), 0.5 s for the land detector and the disarm after it.
    "loss_timer_s": 0.1,
    "loss_descent_s": 0.3,
    "loss_land_s": 0.5,
}


# --- the recordings -------------------------------------------------------------------------


@lru_cache(maxsize=None)
def recording(kind: str):
    """(rows, tests by name, fits, t0_unix, clock rate) of one recording."""
    folder = DATA / FOLDER[kind]
    with gzip.open(folder / "steps.csv.gz", "rt") as f:
        rows = []
        for r in csv.DictReader(f):
            rows.append({k: (float(v) if v not in ("",) and k not in ("test", "mode") else v) for k, v in r.items()})
    meta = json.loads((folder / "tests.json").read_text())
    fits = json.loads((folder / "fits.json").read_text())
    rate = fits["telemetry"]["autopilot_clock_rate_vs_real_time"]
    return rows, {t["name"]: t for t in meta["tests"]}, fits, meta["t0_unix"], rate, meta["events"]


@lru_cache(maxsize=None)
def sent(kind: str) -> list:
    """Every SET_ATTITUDE_TARGET sent: (host time s, message)."""
    t0 = recording(kind)[3]
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "sent.tlog")
        with gzip.open(DATA / FOLDER[kind] / "sent.tlog.gz", "rb") as f, open(path, "wb") as g:
            g.write(f.read())
        conn = mavutil.mavlink_connection(path, dialect="ardupilotmega")
        out = []
        while True:
            m = conn.recv_match(type="SET_ATTITUDE_TARGET")
            if m is None:
                break
            out.append((m._timestamp - t0, m))
        conn.close()
    return out


def clock(kind: str, t_host: float):
    """The host -> autopilot clock map around ``t_host`` (see the module docstring)."""
    rows, _, _, _, rate, _ = recording(kind)
    c = min(r["t"] - r["t_boot"] / rate for r in rows if abs(r["t"] - t_host) <= 0.45)
    return lambda h: (h - c) * rate


# --- replay ---------------------------------------------------------------------------------


def replay(kind: str, name: str, overrides: dict | None = None):
    """Run the fake through one recorded test. Returns (T0 on the autopilot clock, recorded rows
    of the window, fake samples at those rows' t_boot, texts with their times, the autopilot)."""
    rows, tests, _, _, rate, _ = recording(kind)
    test = tests[name]
    to_ap = clock(kind, test["t_start"])
    t0 = to_ap(test["t_start"])
    t_end = test["t_end"] + (2.5 if kind == "px4" and name == "setpoint_loss" else 0.0)
    cfg = load_settings(kind, overrides={**QUIET, **(overrides or {})}).autopilot
    ap = make_autopilot(kind, cfg)
    ap.streams = {}  # the fake's state is read directly; its texts come back from advance()
    start = t0 - WARM_S
    ap.t = ap.physics_t = start
    st = test["state_at_start"]
    yaw = frames.yaw_ned_to_enu(math.radians(st["yaw_deg"]))
    ap.quad.state = QuadState(position=(0.0, 0.0, 1.5), yaw=yaw, landed=False, motor=cfg.physics.hover_throttle)
    ap.armed = ap.flying = ap._took_off_since_arm = True
    ap.custom_mode = 20 if kind == "ardupilot" else PX4_OFFBOARD
    if kind == "ardupilot":
        ap.vz_int = cfg.physics.hover_throttle - ap.hover_estimate()  # trimmed, as after a long hover
    else:
        ap._sp_run_start, ap._sp_last = start - 2.0, start  # a live stream before the replay
    ap.capture_hold()
    msgs = [(to_ap(h), m) for h, m in sent(kind) if test["t_start"] - WARM_S / rate - 0.05 <= h <= test["t_end"]]
    msgs = [(t, m) for t, m in msgs if t >= start]
    ap.handle(msgs[0][1], start)  # the stream is live when the replay starts
    win = [r for r in rows if t0 - 0.2 <= r["t_boot"] <= to_ap(t_end)]
    events = sorted([(t, 0, m) for t, m in msgs[1:]] + [(r["t_boot"], 1, None) for r in win],
                    key=lambda e: (e[0], e[1]))
    samples, texts = [], []
    for t, is_row, m in events:
        for out in ap.advance(t):
            if out.get_type() == "STATUSTEXT":
                texts.append((ap.t - t0, out.text))
        if is_row:
            s = ap.state
            samples.append({"t": t - t0, "state": s, "mode": ap.custom_mode, "armed": ap.armed,
                            "timed_out": getattr(ap, "guided_timed_out", False)})
        else:
            ap.handle(m, t)
    return t0, win, samples, texts, ap


# --- measurements (the same on the recording and on the fake) -------------------------------


def unwrap(deg: list[float]) -> list[float]:
    out = [deg[0]]
    for v in deg[1:]:
        out.append(out[-1] + (v - out[-1] + 180.0) % 360.0 - 180.0)
    return out


def crossing(ts, ys, level):
    """First time |y| reaches |level| (y, level of the same sign), None if never."""
    for t, y in zip(ts, ys):
        if (y >= level) if level >= 0 else (y <= level):
            return t
    return None


def step_metrics(ts, ys, step, dead_level, rates=None):
    """Dead time, t63, t90, overshoot (% of the step) and peak |rate| of a response ys (relative
    to its start) to a step; times from the setpoint."""
    m = {"dead_s": crossing(ts, ys, math.copysign(dead_level, step)), "t63_s": crossing(ts, ys, 0.632 * step),
         "t90_s": crossing(ts, ys, 0.9 * step),
         "overshoot_pct": 100.0 * (max(y * math.copysign(1, step) for y in ys) - abs(step)) / abs(step)}
    if rates is not None:
        m["peak_rate"] = max(abs(r) for r in rates)
    return m


def rec_series(win, t0, key):
    return [(r["t_boot"] - t0, r[key]) for r in win if r[key] != ""]


def fake_yaw_ned_deg(s: QuadState) -> float:
    return math.degrees(frames.yaw_enu_to_ned(s.yaw))


def note(kind, name, metric, fake, real):
    ERRORS[kind].setdefault(name, {})[metric] = (round(fake, 3), round(real, 3))


# --- the tests ------------------------------------------------------------------------------

YAW_STEPS = ["yaw_step_+45", "yaw_step_-45", "yaw_step_+90", "yaw_step_-90", "yaw_step_+180", "yaw_step_-180"]


@pytest.mark.parametrize("kind", ["ardupilot", "px4"])
@pytest.mark.parametrize("name", YAW_STEPS)
def test_yaw_steps(kind, name):
    t0, win, samples, _, _ = replay(kind, name)
    after = [(r, s) for r, s in zip(win, samples) if 0.0 <= s["t"] <= 4.0]
    ts = [s["t"] for _, s in after]
    rec = unwrap([r["yaw_deg"] for r, _ in after])
    fake = unwrap([fake_yaw_ned_deg(s["state"]) for _, s in after])
    rec = [y - rec[0] for y in rec]
    fake = [y - fake[0] for y in fake]
    final_rec = sum(rec[-25:]) / 25
    final_fake = sum(fake[-25:]) / 25
    half_turn = "180" in name
    if half_turn and kind == "ardupilot":
        assert final_fake < 0 and final_rec < 0  # ArduCopter turned negative 6 of 6; so does the fake
    if half_turn and kind == "px4" and (final_fake > 0) != (final_rec > 0):
        fake, final_fake = [-y for y in fake], -final_fake  # PX4's direction is not repeatable
    assert abs(final_fake - final_rec) < 2.0
    rms = math.sqrt(sum((a - b) ** 2 for a, b in zip(fake, rec)) / len(rec))
    note(kind, name, "yaw_rms_deg", rms, 0.0)
    dead = max(0.5, 0.01 * abs(final_rec))
    mr = step_metrics(ts, rec, final_rec, dead, [r["yaw_rate_dps"] for r, _ in after])
    mf = step_metrics(ts, fake, final_fake, dead, [math.degrees(s["state"].yaw_rate) for _, s in after])
    for k in ("dead_s", "t63_s", "t90_s", "overshoot_pct", "peak_rate"):
        note(kind, name, k, mf[k], mr[k])
    assert rms <= TOL["yaw_rms_deg"][kind]
    for k in ("dead_s", "t63_s", "t90_s"):
        assert abs(mf[k] - mr[k]) <= TOL["yaw_time_s"][kind], k
    assert abs(mf["overshoot_pct"] - mr["overshoot_pct"]) <= TOL["yaw_overshoot_pct"][kind]
    assert abs(mf["peak_rate"] / mr["peak_rate"] - 1.0) <= TOL["yaw_peak_rate_rel"][kind]


YAW_RATE = [f"yaw_rate_{v}_{r}" for v in ("ramp", "ff", "rate") for r in ("+30", "-30", "+60", "-60")]


@pytest.mark.parametrize("kind", ["ardupilot", "px4"])
@pytest.mark.parametrize("name", YAW_RATE)
def test_yaw_rate(kind, name):
    """The lag behind a perfect ramp at the end of the 2 s (the README's "yaw behind the ramp
    at the end"), and the mean rate over the last 0.8 s."""
    variant = name.split("_")[2]
    r_cmd = float(name.split("_")[3])  # deg/s, NED sense
    t0, win, samples, _, _ = replay(kind, name)
    dur = 2.0 * (recording(kind)[4] if variant != "rate" else 1.0)  # the host-integrated ramp ran on host time
    ramp_rate = r_cmd / (recording(kind)[4] if variant != "rate" else 1.0)
    pairs = [(r, s) for r, s in zip(win, samples) if 0.0 <= s["t"] <= dur]
    rec = unwrap([r["yaw_deg"] for r, _ in pairs])
    fake = unwrap([fake_yaw_ned_deg(s["state"]) for _, s in pairs])
    t_end = pairs[-1][1]["t"]
    lag_rec = (rec[0] + ramp_rate * t_end - rec[-1]) / ramp_rate
    lag_fake = (fake[0] + ramp_rate * t_end - fake[-1]) / ramp_rate
    note(kind, name, "lag_s", lag_fake, lag_rec)
    last = [(r, s) for r, s in pairs if s["t"] >= dur - 0.8]
    mean_rec = sum(r["yaw_rate_dps"] for r, _ in last) / len(last)
    mean_fake = sum(-math.degrees(s["state"].yaw_rate) for _, s in last) / len(last)
    note(kind, name, "mean_rate_dps", mean_fake, mean_rec)
    assert abs(lag_fake - lag_rec) <= TOL[f"{variant}_lag_s"][kind]
    if variant != "rate":  # PX4's rate-only reaches 90-92 % of r in 2 s; the fake overshoots after its switch
        assert abs(mean_fake - mean_rec) <= 0.15 * abs(r_cmd) + 2.0  # 15 %: PX4's ramp is still 15 % above r


TILTS = ["tilt_roll_+5", "tilt_roll_-5", "tilt_roll_+10", "tilt_pitch_+5", "tilt_pitch_-5", "tilt_pitch_+10"]


@pytest.mark.parametrize("kind", ["ardupilot", "px4"])
@pytest.mark.parametrize("name", TILTS)
def test_tilt(kind, name):
    axis, angle = name.split("_")[1], float(name.split("_")[2])
    hold = 1.2 if abs(angle) < 7 else 1.0
    t0, win, samples, _, _ = replay(kind, name)
    pairs = [(r, s) for r, s in zip(win, samples) if 0.0 <= s["t"] <= hold]
    ts = [s["t"] for _, s in pairs]
    rec = [r[f"{axis}_deg"] - pairs[0][0][f"{axis}_deg"] for r, _ in pairs]
    fake = [math.degrees(getattr(s["state"], axis)) for _, s in pairs]
    held_rec = sum(rec[-10:]) / 10
    t63_rec = crossing(ts, rec, 0.632 * held_rec)
    t63_fake = crossing(ts, fake, 0.632 * angle)
    note(kind, name, "t63_s", t63_fake, t63_rec)
    assert abs(t63_fake - t63_rec) <= TOL["tilt_t63_s"][kind]
    # acceleration per degree between 0.4 s and the end of the hold, along the tilt's direction
    yaw = math.radians(pairs[0][0]["yaw_deg"])
    d = (-math.sin(yaw), math.cos(yaw)) if axis == "roll" else (-math.cos(yaw), -math.sin(yaw))  # NED
    px4 = kind == "px4"
    vx, vy = ("gt_vx", "gt_vy") if px4 else ("vx", "vy")
    tilt_key = f"gt_{axis}_deg" if px4 else f"{axis}_deg"
    seg = [(r, s) for r, s in pairs if s["t"] >= 0.4 and r[vx] != "" and r[tilt_key] != ""]

    def slope(pts):
        n = len(pts)
        mt, mv = sum(p[0] for p in pts) / n, sum(p[1] for p in pts) / n
        return sum((p[0] - mt) * (p[1] - mv) for p in pts) / sum((p[0] - mt) ** 2 for p in pts)

    a_rec = slope([(s["t"], r[vx] * d[0] + r[vy] * d[1]) for r, s in seg])
    tilt_rec = sum(r[tilt_key] for r, _ in seg) / len(seg)
    fseg = [s for _, s in pairs if s["t"] >= 0.4]
    a_fake = slope([(s["t"], frames.enu_to_ned(s["state"].velocity)[0] * d[0]
                     + frames.enu_to_ned(s["state"].velocity)[1] * d[1]) for s in fseg])
    tilt_fake = sum(math.degrees(getattr(s["state"], axis)) for s in fseg) / len(fseg)
    note(kind, name, "accel_per_deg", a_fake / tilt_fake, a_rec / tilt_rec)
    assert abs((a_fake / tilt_fake) / (a_rec / tilt_rec) - 1.0) <= TOL["accel_per_deg_rel"][kind]


@pytest.mark.parametrize("name, rate", [("climb_+0.5", 0.5), ("climb_-0.3", -0.3)])
def test_ardupilot_climb(name, rate):
    t0, win, samples, _, _ = replay("ardupilot", name)
    pairs = [(r, s) for r, s in zip(win, samples) if 0.0 <= s["t"] <= 1.5]
    ts = [s["t"] for _, s in pairs]
    rec = [-r["vz"] for r, _ in pairs]
    fake = [s["state"].velocity[2] for _, s in pairs]
    t_rec, t_fake = crossing(ts, rec, 0.632 * rate), crossing(ts, fake, 0.632 * rate)
    note("ardupilot", name, "t63_s", t_fake, t_rec)
    note("ardupilot", name, "mean_last_0.5s", sum(fake[-25:]) / 25, sum(rec[-25:]) / 25)
    assert abs(t_fake - t_rec) <= TOL["climb_t63_s"]["ardupilot"]
    assert abs(sum(fake[-25:]) / 25 - sum(rec[-25:]) / 25) <= 0.15 * abs(rate)  # overshoot 10 %, fit 2 %


@pytest.mark.parametrize("name", ["thrust_+0.05", "thrust_-0.05"])
def test_px4_thrust(name):
    """Vertical speed change after 1 s of hover thrust +-0.05 (SIH truth)."""
    t0, win, samples, _, _ = replay("px4", name)
    pairs = [(r, s) for r, s in zip(win, samples) if -0.05 <= s["t"] <= 1.0 and r["gt_vz"] != ""]
    rec0, fake0 = -pairs[0][0]["gt_vz"], pairs[0][1]["state"].velocity[2]
    dv_rec, dv_fake = -pairs[-1][0]["gt_vz"] - rec0, pairs[-1][1]["state"].velocity[2] - fake0
    note("px4", name, "dv_1s_mps", dv_fake, dv_rec)
    assert abs(dv_fake - dv_rec) <= TOL["thrust_speed_mps"]["px4"]


def test_ardupilot_setpoint_loss():
    """Keeps the last setpoint GUID_TIMEOUT, then levels, zero climb; GUIDED_NOGPS, no text."""
    _, tests, fits, _, rate, _ = recording("ardupilot")
    test = tests["setpoint_loss"]
    to_ap = clock("ardupilot", test["t_start"])
    t0, win, samples, texts, ap = replay("ardupilot", "setpoint_loss")
    last = to_ap(test["commanded"]["last_setpoint"]["t"]) - t0
    assert not texts and all(s["mode"] == 20 and s["armed"] for s in samples)
    # when the fake levelled (its GUID_TIMEOUT) vs when the real ATTITUDE_TARGET went level
    t_level = next(s["t"] for s in samples if s["timed_out"]) - last
    rec_t = fits["setpoint_loss"]["attitude_target_changed_after_s"]
    note("ardupilot", "setpoint_loss", "timeout_s", t_level, rec_t)
    assert abs(t_level - rec_t) <= TOL["loss_timer_s"]
    # height change after 3 s (it kept climbing at the last setpoint's rate)
    z3 = next(s["state"].position[2] for s in samples if s["t"] >= last + 3.0) - \
        next(s["state"].position[2] for s in samples if s["t"] >= last)
    rec3 = -fits["setpoint_loss"]["track"][3]["dz"]
    note("ardupilot", "setpoint_loss", "dz_3s_m", z3, rec3)
    assert abs(z3 - rec3) <= 0.03


def test_px4_setpoint_loss():
    """"Failsafe activated" after COM_OF_LOSS_T, AUTO.LAND in place, touchdown, landing
    detected, disarmed by landing."""
    _, tests, fits, _, rate, events = recording("px4")
    test = tests["setpoint_loss"]
    t_last_host = test["commanded"]["last_setpoint"]["t"]
    to_ap = clock("px4", test["t_start"])
    t0, win, samples, texts, ap = replay("px4", "setpoint_loss")
    last = to_ap(t_last_host) - t0

    def rec_after(text):
        return next((e["t"] - t_last_host) * rate for e in events if e["type"] == "STATUSTEXT" and text in e["text"])

    def fake_after(text):
        return next(t for t, x in texts if text in x) - last

    for text in ("Failsafe activated", "Landing detected", "Disarmed by landing"):
        tol = TOL["loss_timer_s"] if text == "Failsafe activated" else TOL["loss_land_s"]
        note("px4", "setpoint_loss", text, fake_after(text), rec_after(text))
        assert abs(fake_after(text) - rec_after(text)) <= tol, text
    modes = [s["mode"] for s in samples if last + 1.4 <= s["t"] <= last + 7.0]
    assert modes and all(m == PX4_LAND for m in modes)  # LAND, not RTL
    z = [(s["t"] - last, s["state"].position[2]) for s in samples if s["t"] >= last]
    z_start = z[0][1]
    descent = next(t for t, h in z if h < z_start - 0.05)
    touchdown = next(t for t, h in z if h <= 0.01)
    rec_z = [((r["t_boot"] - t0) - last, -r["gt_z"]) for r in win if r["gt_z"] != "" and r["t_boot"] - t0 >= last]
    rec_descent = next(t for t, h in rec_z if h < rec_z[0][1] - 0.05)
    note("px4", "setpoint_loss", "descent_s", descent, rec_descent)
    note("px4", "setpoint_loss", "touchdown_s", touchdown, fits["setpoint_loss"]["touchdown_after_s"])
    assert abs(descent - rec_descent) <= TOL["loss_descent_s"]
    assert abs(touchdown - fits["setpoint_loss"]["touchdown_after_s"]) <= TOL["loss_descent_s"]


# ArduCopter's former one-stage yaw fit (README "One-stage fits", the first form)
ONE_STAGE = {"yaw_model": "shaped", "yaw_delay_s": 0.166, "yaw_kp": 5.24, "yaw_accel_max_dps2": 254.0,
             "yaw_tr_s": 0.051}


@pytest.mark.parametrize("kind, name, knob", [("ardupilot", "yaw_step_+90", {"yaw_lag_scale": 1.3}),
                                              ("px4", "yaw_step_+90", {"yaw_lag_scale": 1.3}),
                                              ("px4", "tilt_roll_+10", {"tilt_tau_scale": 1.5}),
                                              ("ardupilot", "yaw_rate_ramp_+30", ONE_STAGE),
                                              ("ardupilot", "yaw_rate_ff_+60", ONE_STAGE),
                                              ("ardupilot", "yaw_rate_ramp_-60", {"yaw_track_ff": 0.3})])
def test_a_perturbed_fake_fails(kind, name, knob):
    """The comparison can fail: 30 % slower yaw / 50 % slower tilt is outside the tolerances,
    and so are ArduCopter's one-stage yaw (its ramp lag L + 1/Kp) and a two-stage tracking
    with less of the target's rate fed forward."""
    t0, win, samples, _, _ = replay(kind, name, knob)
    if "yaw_rate" in name:
        variant, r_cmd = name.split("_")[2], float(name.split("_")[3])
        ramp_rate = r_cmd / recording(kind)[4]
        pairs = [(r, s) for r, s in zip(win, samples) if 0.0 <= s["t"] <= 2.0 * recording(kind)[4]]
        rec = unwrap([r["yaw_deg"] for r, _ in pairs])
        fake = unwrap([fake_yaw_ned_deg(s["state"]) for _, s in pairs])
        t_end = pairs[-1][1]["t"]
        lag_rec = (rec[0] + ramp_rate * t_end - rec[-1]) / ramp_rate
        lag_fake = (fake[0] + ramp_rate * t_end - fake[-1]) / ramp_rate
        assert abs(lag_fake - lag_rec) > TOL[f"{variant}_lag_s"][kind], (lag_fake, lag_rec)
    elif "yaw" in name:
        after = [(r, s) for r, s in zip(win, samples) if 0.0 <= s["t"] <= 4.0]
        rec = unwrap([r["yaw_deg"] for r, _ in after])
        fake = unwrap([fake_yaw_ned_deg(s["state"]) for _, s in after])
        ts = [s["t"] for _, s in after]
        t63 = crossing(ts, [y - fake[0] for y in fake], 0.632 * (rec[-1] - rec[0]))
        t63_rec = crossing(ts, [y - rec[0] for y in rec], 0.632 * (rec[-1] - rec[0]))
        assert abs(t63 - t63_rec) > TOL["yaw_time_s"][kind]
    else:
        pairs = [(r, s) for r, s in zip(win, samples) if 0.0 <= s["t"] <= 1.0]
        ts = [s["t"] for _, s in pairs]
        rec = [r["roll_deg"] - pairs[0][0]["roll_deg"] for r, _ in pairs]
        t63 = crossing(ts, [math.degrees(s["state"].roll) for _, s in pairs], 0.632 * 10.0)
        assert abs(t63 - crossing(ts, rec, 0.632 * sum(rec[-10:]) / 10)) > TOL["tilt_t63_s"][kind]


def test_zz_print_errors():
    """Prints ERRORS (run with -s); named to run last."""
    for kind, tests in ERRORS.items():
        print(f"\n{kind}: metric = (fake, real)")
        for name, metrics in tests.items():
            print(f"  {name}: " + ", ".join(f"{k} {v[0]}/{v[1]}" for k, v in metrics.items()))
