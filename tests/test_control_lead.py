"""The aim's second-order lead: the inverse series of the yaw loop (models.lead_series), the
course tracker that gives it the course's rate and acceleration (feedback.CourseTracker),
and the shipped yaw_lag2 values against the recorded autopilots' fits."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from groundstation.control.estimator import EstimatedState
from groundstation.control.feedback import CourseRate, CourseTracker, LqrController, aim
from groundstation.control.models import (ControlConfig, cascade_yaw_loop, lead_series, load_control_config,
                                          two_stage_yaw_loop)
from groundstation.frames import wrap_pi
from groundstation.types import NavSetpoint

DATA = Path(__file__).parent / "data" / "autopilot"


def simulate_loop(num, den, delay, cmd, T, dt=1e-3):
    """The output of exp(-delay s) num/den (ascending powers, den monic at the top) to the
    command function ``cmd(t)`` over [0, T] s, controllable canonical form, explicit Euler."""
    n = len(den) - 1
    a = [c / den[-1] for c in den]
    b = [c / den[-1] for c in num] + [0.0] * (n - len(num))
    x = [0.0] * n
    y, t = [], 0.0
    for _ in range(int(round(T / dt))):
        u = cmd(t - delay)
        dx = x[1:] + [u - sum(a[i] * x[i] for i in range(n))]
        x = [x[i] + dt * dx[i] for i in range(n)]
        t += dt
        y.append(sum(b[i] * x[i] for i in range(n)))
    return y


def test_lead_series_of_simple_loops():
    # a pure delay: exp(L s) = 1 + L s + L^2 s^2 / 2
    assert lead_series((1.0,), (1.0,), 0.2) == pytest.approx((0.2, 0.02))
    # a first-order lag 1/(1 + tau s): exactly 1 + tau s
    assert lead_series((1.0,), (1.0, 0.5)) == pytest.approx((0.5, 0.0))
    # PX4's cascade: 1/Kp + L and 2 zr/(wr Kp) + L/Kp + L^2/2
    kp, wr, zr, L = 2.77, 5.28, 0.86, 0.046
    a1, a2 = lead_series(*cascade_yaw_loop(kp, wr, zr), L)
    assert a1 == pytest.approx(1.0 / kp + L)
    assert a2 == pytest.approx(2.0 * zr / (wr * kp) + L / kp + L * L / 2.0)
    with pytest.raises(ValueError):
        lead_series((2.0,), (1.0, 1.0))  # not unit gain


@pytest.mark.parametrize("loop, delay", [
    (cascade_yaw_loop(2.7652, 5.2824, 0.8643), 0.0456),
    (two_stage_yaw_loop(0.154, 4.46, 0.62, 0.73), 0.023),
])
def test_the_second_order_lead_follows_a_turn_onset(loop, delay):
    """A course that starts turning at constant acceleration (a turn's onset): led by the
    ramp lag alone, the yaw falls behind by ~a2 x the acceleration; with a2 too, it follows."""
    a1, a2 = lead_series(*loop, delay)
    alpha = 1.0  # rad/s^2
    course = lambda t: 0.5 * alpha * max(t, 0.0) ** 2  # noqa: E731
    T = 4.0  # settled: the cascade's slowest pole is ~0.4 s
    first = simulate_loop(*loop, delay, lambda t: course(t) + a1 * alpha * max(t, 0.0), T)
    second = simulate_loop(*loop, delay, lambda t: course(t) + a1 * alpha * max(t, 0.0)
                           + (a2 * alpha if t >= 0.0 else 0.0), T)
    miss1 = abs(first[-1] - course(T))
    miss2 = abs(second[-1] - course(T))
    assert miss1 == pytest.approx(a2 * alpha, rel=0.05)
    assert miss2 < 0.05 * miss1


def test_shipped_yaw_lag2_is_the_recorded_loops_series():
    px4 = load_control_config(None, "px4")
    fit = json.loads((DATA / "px4-sih" / "fits.json").read_text())["yaw_steps"]["joint_cascade"]
    a1, a2 = lead_series(*cascade_yaw_loop(fit["Kp_per_s"], fit["rate_loop_wn_rad_s"], fit["rate_loop_zeta"]),
                         fit["delay_s"])
    assert px4.yaw_lag2 == pytest.approx(a2, rel=0.01)
    assert px4.yaw_lag == pytest.approx(a1, abs=0.02)  # the step fit's ramp lag is the recorded one
    # ArduCopter: the two-stage yaw fitted to the recorded steps and ramps (FIDELITY.md)
    ap = load_control_config(None, "ardupilot")
    a1, a2 = lead_series(*two_stage_yaw_loop(0.154, 4.46, 0.62, 0.73), 0.023)
    assert ap.yaw_lag2 == pytest.approx(a2, rel=0.01)
    assert ap.yaw_lag == pytest.approx(a1, abs=0.03)


def feed(tracker, course, T, dt=0.02, t0=0.0):
    out = None
    t = t0
    while t <= t0 + T + 1e-9:
        out = tracker.update(t, wrap_pi(course(t)))
        t += dt
    return out


def test_course_tracker_rate_and_acceleration():
    rate, acc = feed(CourseTracker(), lambda t: 0.3 + 0.5 * t, 2.0)
    assert rate == pytest.approx(0.5, abs=1e-3) and acc == pytest.approx(0.0, abs=0.02)
    rate, acc = feed(CourseTracker(), lambda t: 0.8 * t * t / 2.0, 2.0)  # accelerating turn
    assert rate == pytest.approx(1.6, abs=0.01) and acc == pytest.approx(0.8, abs=0.02)
    # across +-pi: the wrap is no turn
    rate, _ = feed(CourseTracker(), lambda t: math.pi - 0.2 + 0.5 * t, 2.0)
    assert rate == pytest.approx(0.5, abs=1e-3)


def test_course_tracker_lags_less_than_the_low_pass():
    """On a turn's onset the low-passed difference trails the rate by its time constant;
    the tracker, which models the acceleration, does not."""
    course = lambda t: 0.5 * 1.0 * t * t  # noqa: E731
    cr, tr = CourseRate(), CourseTracker()
    for i in range(51):
        t = i * 0.02
        r_lp = cr.update(t, course(t))
        r_kf, _ = tr.update(t, course(t))
    assert abs(r_kf - 1.0) < 0.2 * abs(r_lp - 1.0)


def test_a_course_step_is_not_a_turn():
    tr = CourseTracker()
    feed(tr, lambda t: 0.2 * t, 1.0)
    rate, acc = tr.update(1.02, wrap_pi(0.2 * 1.02 + 1.5))  # a 1.5 rad step
    assert rate == pytest.approx(0.2, abs=1e-3) and acc == pytest.approx(0.0, abs=0.01)
    rate, acc = feed(tr, lambda t: 0.2 * t + 1.5, 0.5, t0=1.04)
    assert rate == pytest.approx(0.2, abs=0.01) and abs(acc) < 0.1
    # a long gap starts over
    rate, acc = tr.update(10.0, 0.0)
    assert (rate, acc) == (0.0, 0.0)
    assert tr.update(10.0, 0.1) == (0.0, 0.0)  # no time passed: nothing learnt


def test_aim_leads_by_the_acceleration_limited():
    cfg = ControlConfig(yaw_lag=0.3, yaw_lag2=0.1, max_yaw_accel=math.radians(200))
    assert aim(0.0, 0.5, cfg, 1.0)[0] == pytest.approx(0.3 * 0.5 + 0.1 * 1.0)
    assert aim(0.0, 0.0, cfg, 100.0)[0] == pytest.approx(0.1 * math.radians(200))
    assert aim(0.0, 0.5, cfg)[0] == pytest.approx(0.15)  # no acceleration given: the ramp lead


def test_controller_leads_a_turning_course_to_second_order():
    cfg = ControlConfig(yaw_lag=0.4, yaw_lag2=0.13, max_yaw_rate=10.0)  # no rate limit in the way
    ctrl = LqrController(cfg)
    alpha = 0.6  # rad/s^2: 1.2 rad/s after 2 s
    est = EstimatedState(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0)
    for i in range(101):
        t = i * cfg.dt
        course = wrap_pi(0.5 * alpha * t * t)
        cmd = ctrl.command(t, est, NavSetpoint(t, (0.0, 0.0, 0.0), (0, 0, 0), course))
    assert wrap_pi(cmd.yaw - course) == pytest.approx(0.4 * alpha * t + 0.13 * alpha, rel=0.02)
    # a rate given from outside: no acceleration unless given too
    cmd = ctrl.command(t + 0.02, est, NavSetpoint(t + 0.02, (0, 0, 0), (0, 0, 0), 0.0), course_rate=0.5)
    assert cmd.yaw == pytest.approx(0.2)
    cmd = ctrl.command(t + 0.04, est, NavSetpoint(t + 0.04, (0, 0, 0), (0, 0, 0), 0.0), course_rate=0.5,
                       course_accel=1.0)
    assert cmd.yaw == pytest.approx(0.2 + 0.13)
