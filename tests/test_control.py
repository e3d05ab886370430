"""Servo control (groundstation/control/, TECHNICAL_NOTES 6): models, estimator, feedback, aim.

Pure and fast. The closed-loop tests fly the SITL fake's own airframe
(fakes/sitl/physics.py), which is deliberately not the controller's model, in-process at
250 Hz with the control at 50 Hz: the airframe of the fake's ArduPilot personality
(tests/test_control_mavlink.py flies the same through MAVLink). The absolute yaw the
controller sends is the airframe's yaw demand, as the autopilot's attitude loop takes it.
"""

from __future__ import annotations

import math
import random
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from groundstation.fakes.sitl.config import load_settings
from groundstation.fakes.sitl.physics import Demand, PhysicsParams, Quad
from groundstation.config import ConfigError
from groundstation.control import make_controller
from groundstation.control.estimator import StateEstimator
from groundstation.control.feedback import (CourseRate, LqrController, aim, attitude_from_world_accel,
                                            course_error, dlqr, saturate_body_accel)
from groundstation.control.models import (G, ControlConfig, HoverThrust, body_accel_from_attitude,
                                          control_config_from_raw, first_order_axis, first_order_axis_expm,
                                          load_control_config, tilt_axis, translation_model)
from groundstation.control.pid import PidController
from groundstation.frames import wrap_pi
from groundstation.types import AttitudeCommand, NavSetpoint, Pose

CONTROLLERS = ["lqr", "pid"]


# --- models ------------------------------------------------------------------


def test_translation_model_sanity_numbers():
    A, B = first_order_axis(0.02, 0.4, 1.0)
    assert A == pytest.approx(np.array([[1.0, 0.019508], [0.0, 0.951229]]), abs=1e-6)
    assert B.ravel() == pytest.approx([0.000197, 0.019508], abs=1e-6)


@given(T=st.floats(0.001, 0.2), tau=st.floats(0.05, 20.0), k=st.floats(0.1, 5.0))
@settings(max_examples=60, deadline=None)
def test_closed_form_zoh_equals_expm_of_the_augmented_matrix(T, tau, k):
    A, B = first_order_axis(T, tau, k)
    A2, B2 = first_order_axis_expm(T, tau, k)
    assert A == pytest.approx(A2, rel=1e-7, abs=1e-12)
    assert B == pytest.approx(B2, rel=1e-6, abs=1e-12)


def test_translation_input_matrix_rotates_with_the_course():
    F, B = translation_model(0.02, 0.4, 1.0, math.pi / 2, tau_tilt=0.18)
    # facing +y, a forward acceleration moves +y, a leftward one moves -x
    x_next = B @ np.array([1.0, 0.0])
    assert x_next[3] > 0 and abs(x_next[0]) < 1e-12
    x_next = B @ np.array([0.0, 1.0])
    assert x_next[0] < 0 and abs(x_next[3]) < 1e-12
    assert F.shape == (6, 6)


def test_tilt_axis_lags_the_command_and_drags_the_velocity():
    A, B = tilt_axis(0.02, 4.1, 0.976, 0.18)
    x = np.zeros((3, 1))
    for _ in range(9):  # 0.18 s: the tilt acceleration reaches 63 % of k u
        x = A @ x + B * 1.0
    assert x[2, 0] == pytest.approx(0.976 * (1 - math.exp(-1)), rel=1e-3)
    for _ in range(5000):  # 100 s: v -> k u tau
        x = A @ x + B * 1.0
    assert x[1, 0] == pytest.approx(0.976 * 4.1, rel=1e-3)
    # a long tilt lag is the same model slower, never a different gain
    A2, B2 = tilt_axis(0.02, 4.1, 0.976, 1.0)
    y = np.zeros((3, 1))
    for _ in range(5000):
        y = A2 @ y + B2 * 1.0
    assert y[1, 0] == pytest.approx(x[1, 0], rel=1e-3)


def test_per_autopilot_models_come_from_the_recordings(tmp_path):
    ap, px4 = load_control_config(autopilot="ardupilot"), load_control_config(autopilot="px4")
    assert ap.tau == pytest.approx(4.1, rel=0.1) and px4.tau == pytest.approx(1.02, rel=0.1)
    assert 0.2 < ap.yaw_lag < 0.3 and 0.35 < px4.yaw_lag < 0.45
    assert ap.tau_tilt < px4.tau_tilt
    # the user's [model] wins over the shipped per-autopilot one; their [px4] replaces keys of it
    (tmp_path / "control.toml").write_text("[model]\nyaw_lag = 0.5\n[px4]\ntau = 2.0\n")
    assert load_control_config(tmp_path, "ardupilot").yaw_lag == 0.5
    assert load_control_config(tmp_path, "px4").tau == 2.0 and load_control_config(tmp_path, "px4").yaw_lag == 0.5
    with pytest.raises(ConfigError, match="bogus"):
        control_config_from_raw({"px4": {"bogus": 1}}, "px4")
    with pytest.raises(ConfigError, match="autopilot"):
        control_config_from_raw({}, "inav")


def test_body_accel_signs():
    fwd, left = body_accel_from_attitude(0.0, math.radians(-10))
    assert fwd > 0 and left == 0.0
    fwd, left = body_accel_from_attitude(math.radians(-10), 0.0)
    assert left > 0


def test_hover_thrust_estimate_converges():
    h = HoverThrust(0.5, tau=1.0)
    true_hover = 0.4
    for _ in range(500):
        thrust = h.thrust_for(0.0, 1.0)
        az = G * (thrust / true_hover - 1.0)  # the airframe's response
        h = h.update(thrust, 1.0, az, 0.02)
    assert h.value == pytest.approx(true_hover, abs=1e-3)


def test_config_defaults_match_the_toml_and_errors_name_the_key():
    assert load_control_config() == ControlConfig()
    cfg = control_config_from_raw({"limits": {"max_tilt_deg": 30}, "control": {"controller": "pid"}})
    assert cfg.max_tilt == pytest.approx(math.radians(30)) and cfg.controller == "pid"
    assert isinstance(make_controller(cfg), PidController)
    assert isinstance(make_controller(ControlConfig()), LqrController)
    with pytest.raises(ConfigError, match="bogus"):
        control_config_from_raw({"model": {"bogus": 1}})
    with pytest.raises(ConfigError, match="controller"):
        control_config_from_raw({"control": {"controller": "mpc"}})


# --- feedback ----------------------------------------------------------------


def test_lqr_sanity_numbers():
    A, B = first_order_axis(0.02, 0.4, 1.0)
    L = dlqr(A, B, np.diag([10.0, 1.0]), np.array([[0.5]]))
    assert L.ravel() == pytest.approx([4.399, 1.623], abs=1e-3)
    assert np.abs(np.linalg.eigvals(A - B @ L)) == pytest.approx([0.959, 0.959], abs=1e-3)


@given(T=st.floats(0.005, 0.1), tau=st.floats(0.1, 20.0), q=st.floats(0.1, 100.0), r=st.floats(0.01, 10.0))
@settings(max_examples=60, deadline=None)
def test_lqr_closed_loop_is_stable(T, tau, q, r):
    A, B = first_order_axis(T, tau, 1.0)
    L = dlqr(A, B, np.diag([q, 1.0]), np.array([[r]]))
    assert max(abs(np.linalg.eigvals(A - B @ L))) < 1.0


def test_course_error_wraps_the_short_way():
    assert course_error(math.radians(-179), math.radians(179)) == pytest.approx(math.radians(2))
    assert course_error(math.radians(179), math.radians(-179)) == pytest.approx(math.radians(-2))
    assert -math.pi <= course_error(math.pi, -math.pi) < math.pi


@pytest.mark.parametrize("name", CONTROLLERS)
def test_the_aim_is_the_absolute_course_whatever_the_drone_yaw(name):
    """No station yaw loop: the yaw sent is the setpoint's course (led by yaw_lag times its
    rate), independent of the estimated yaw, so no lagging or mirrored autopilot can make
    the station's yaw target run away; the tilt is meant about that yaw."""
    cfg = ControlConfig(controller=name)
    for est_course in (0.0, 1.0, -2.5, math.pi):
        ctrl = make_controller(cfg)
        cmd = ctrl.command(0.0, estimate(course=est_course), NavSetpoint(0.0, (1.0, 0.0, 0.0), (0, 0, 0), 0.5))
        assert cmd.yaw == pytest.approx(0.5) and cmd.yaw_rate == 0.0
        # +x from a drone facing 0.5 rad: forward and to the right (roll right, nose down)
        assert cmd.pitch < 0 and cmd.roll > 0
        fwd, left = body_accel_from_attitude(cmd.roll, cmd.pitch)
        world = (math.cos(0.5) * fwd - math.sin(0.5) * left, math.sin(0.5) * fwd + math.cos(0.5) * left)
        assert math.atan2(world[1], world[0]) == pytest.approx(0.0, abs=1e-9)


def test_the_aim_leads_a_turning_course_by_the_autopilot_lag():
    cfg = ControlConfig(yaw_lag=0.3)
    ctrl = LqrController(cfg)
    rate = math.radians(30)
    for i in range(100):  # 2 s of a 30 deg/s course ramp
        t = i * cfg.dt
        cmd = ctrl.command(t, estimate(), NavSetpoint(t, (0.0, 0.0, 0.0), (0, 0, 0), wrap_pi(rate * t)))
    assert wrap_pi(cmd.yaw - rate * t) == pytest.approx(0.3 * rate, rel=0.02)
    assert aim(0.0, 10.0, cfg)[0] == pytest.approx(0.3 * cfg.max_yaw_rate)  # the lead is limited
    assert aim(0.0, 0.2, replace(cfg, yaw_rate_ff=True))[1] == pytest.approx(0.2)
    # a course step is not a turn: the rate estimate sees at most max_yaw_rate per tick
    cr = CourseRate(limit=cfg.max_yaw_rate)
    cr.update(0.0, 0.0)
    assert cr.update(0.02, 3.0) <= cfg.max_yaw_rate


def estimate(position=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0), course=0.0):
    from groundstation.control.estimator import EstimatedState

    return EstimatedState(0.0, position, velocity, course, 0.0)


@pytest.mark.parametrize("name", CONTROLLERS)
@pytest.mark.parametrize("course, target, attr", [
    (0.0, (1.0, 0.0), "pitch"),              # +x facing +x: forward, nose down
    (0.0, (0.0, 1.0), "roll"),               # +y facing +x: to the left, left side down
    (math.pi / 2, (0.0, 1.0), "pitch"),      # +y facing +y: forward
    (math.pi / 2, (-1.0, 0.0), "roll"),      # -x facing +y: to the left
])
def test_signs(name, course, target, attr):
    ctrl = make_controller(ControlConfig(controller=name))
    cmd = ctrl.command(0.0, estimate(course=course), NavSetpoint(0.0, (*target, 0.0), (0, 0, 0), course))
    assert getattr(cmd, attr) < -0.01
    other = "roll" if attr == "pitch" else "pitch"
    assert abs(getattr(cmd, other)) < 1e-9


def test_attitude_conversion_saturates_keeping_the_direction():
    cfg = ControlConfig()
    roll, pitch, (fwd, left) = attitude_from_world_accel((100.0, 50.0), 0.0, G, cfg.max_tilt)
    assert abs(pitch) == pytest.approx(cfg.max_tilt) and abs(roll) < cfg.max_tilt
    assert fwd / left == pytest.approx(2.0)
    assert saturate_body_accel((0.1, 0.2), G, cfg.max_tilt) == (0.1, 0.2)


@pytest.mark.parametrize("name", CONTROLLERS)
def test_commands_respect_the_vehicle_limits(name):
    cfg = ControlConfig(controller=name)
    ctrl = make_controller(cfg)
    cmd = ctrl.command(0.0, estimate(), NavSetpoint(0.0, (50.0, -40.0, 30.0), (0, 0, 0), 3.0))
    assert abs(cmd.roll) <= cfg.max_tilt + 1e-12 and abs(cmd.pitch) <= cfg.max_tilt + 1e-12
    assert abs(cmd.yaw_rate) <= cfg.max_yaw_rate + 1e-12
    assert abs(cmd.climb_rate) <= cfg.max_climb_rate + 1e-12
    assert cmd.thrust is None
    thrust_cmd = make_controller(replace(cfg, thrust_mode=True)).command(0.0, estimate(), NavSetpoint(0.0, (0, 0, 1.0), (0, 0, 0), 0.0))
    assert cfg.hover_thrust < thrust_cmd.thrust <= 1.0


# --- estimator ---------------------------------------------------------------


def test_estimator_converges_on_noisy_positions_and_survives_dropped_frames():
    cfg = ControlConfig()
    rng = random.Random(3)
    v = (0.5, -0.3, 0.2)

    def truth(t):
        return tuple(p0 + vi * t for p0, vi in zip((1.0, 2.0, 1.5), v))

    def pose(t):
        x, y, z = truth(t)
        n = lambda: rng.gauss(0.0, 0.003)  # noqa: E731
        return Pose.from_heading(t, (x + n(), y + n(), z + n()), 2.0 + rng.gauss(0.0, 0.005))

    est = StateEstimator(cfg, pose(0.0))
    s = est.state()
    climbing = AttitudeCommand(0.0, 0.0, 0.0, 0.0, v[2])  # level, at the climb rate it flies
    for i in range(1, 300):
        t = i * cfg.dt
        frame = None if (120 <= i < 145 or rng.random() < 0.2) else pose(t)
        s = est.step(t, climbing, frame)
        if i == 144:  # half a second without mocap: predicted on the model (drag decays v)
            assert math.dist(s.position, truth(t)) < 0.05
            assert not s.updated
    assert math.dist(s.position, truth(s.t)) < 0.01
    assert s.velocity == pytest.approx(v, abs=0.05)
    assert s.course == pytest.approx(2.0, abs=0.02)  # 4 sigma of the mocap yaw noise


@given(c=st.floats(-math.pi, math.pi), pitch=st.floats(-0.3, 0.3), roll=st.floats(-0.3, 0.3),
       v=st.tuples(st.floats(-2, 2), st.floats(-2, 2)))
@settings(max_examples=40, deadline=None)
def test_estimator_prediction_is_the_time_variant_model(c, pitch, roll, v):
    """The estimator rotates u_b into the world by the yaw sent with it and uses B0 (x) I:
    the same as F x + B_k u_b with B_k = B0 (x) R(c_k) of translation_model."""
    cfg = ControlConfig(tau=0.7, k=0.9, tau_tilt=0.2)
    est = StateEstimator(cfg, Pose.from_heading(0.0, (1.0, 2.0, 1.0), 0.3))
    est.axes = [[1.0, v[0], 0.1], [2.0, v[1], -0.2]]
    x0 = np.array(est.axes[0] + est.axes[1])
    est.predict(AttitudeCommand(0.0, roll, pitch, 0.0, 0.0, yaw=c))  # about the yaw SENT
    F, B = translation_model(cfg.dt, cfg.tau, cfg.k, c, cfg.tau_tilt)
    u_b = np.array(body_accel_from_attitude(roll, pitch))
    assert est.axes[0] + est.axes[1] == pytest.approx(F @ x0 + B @ u_b, abs=1e-12)


def test_estimator_ignores_late_frames_and_wraps_the_course():
    cfg = ControlConfig()
    est = StateEstimator(cfg, Pose.from_heading(0.0, (0, 0, 1), math.radians(179)))
    t = 0.0
    for i in range(1, 100):
        t = i * cfg.dt
        heading = math.radians(179 + 2 * min(i, 50) / 50)  # across +-180
        est.step(t, None, Pose.from_heading(t, (0, 0, 1), heading))
    s = est.state()
    assert -math.pi <= s.course < math.pi
    assert wrap_pi(s.course - math.radians(181)) == pytest.approx(0.0, abs=0.01)
    late = est.step(t + cfg.dt, None, Pose.from_heading(t - 1.0, (5.0, 5.0, 5.0), 0.0))
    assert not late.updated and math.dist(late.position, (0, 0, 1)) < 0.01


def test_estimator_predicts_with_the_command():
    cfg = ControlConfig()
    est = StateEstimator(cfg, Pose.from_heading(0.0, (0, 0, 1), math.pi / 2))
    cmd = AttitudeCommand(0.0, 0.0, math.radians(-10), 0.0, 0.5)
    for i in range(1, 50):
        s = est.step(i * cfg.dt, cmd, None)
    assert s.velocity[1] > 0.5 and abs(s.velocity[0]) < 1e-9  # facing +y, nose down: +y
    assert s.velocity[2] > 0.3


# --- closed loop against the SITL fake's airframe ------------------------------

PHYS_DT = 0.004
AIRFRAME = load_settings("ardupilot").autopilot.physics  # the default model was identified on it


def simulate(cfg: ControlConfig, ref, seconds: float, yaw0: float = 0.0, start=(0.0, 0.0, 2.0), seed: int = 0,
             drop: float = 0.0, params: PhysicsParams = AIRFRAME):
    """Fly Quad under the controller; returns ([(t, truth, setpoint)], controller). The
    autopilot side (the absolute yaw the controller sends, a PI climb-rate loop, or the
    command's thrust as throttle) is the harness's; ``drop`` is the mocap frame loss rate."""
    p = params
    rng = random.Random(seed)
    q = Quad(p, start, yaw0, seed)
    q.state = replace(q.state, landed=False, motor=p.hover_throttle)
    ctrl = make_controller(cfg)
    m = q.measure()
    est = StateEstimator(cfg, Pose(0.0, m.position, m.orientation))
    cmd, yaw_target, vz_int = None, q.state.yaw, 0.0
    n_sub = int(round(cfg.dt / PHYS_DT))
    out = []
    for i in range(int(round(seconds / cfg.dt))):
        t = i * cfg.dt
        m = q.measure()
        frame = None if rng.random() < drop else Pose(t, m.position, m.orientation)
        e = est.step(t, cmd, frame) if i else est.state()
        sp, acc, crate = ref(t)
        cmd = ctrl.command(t, e, sp, acc, crate)
        yaw_target = cmd.yaw if cmd.yaw is not None else yaw_target
        s = q.state
        err = cmd.climb_rate - s.velocity[2]
        vz_int = max(-0.3, min(0.3, vz_int + 0.12 * err * cfg.dt))
        thr = (p.hover_throttle + 0.16 * err + vz_int) / max(0.5, math.cos(s.roll) * math.cos(s.pitch))
        if cmd.thrust is not None:
            thr = cmd.thrust
        d = Demand(roll=cmd.roll, pitch=cmd.pitch, yaw=yaw_target, yaw_rate=cmd.yaw_rate, throttle=thr)
        for _ in range(n_sub):
            q.step(d, PHYS_DT)
        out.append((t + cfg.dt, q.state, sp))
    return out, ctrl


def step_ref(t, target=2.0):
    return NavSetpoint(t, (target, 0.0, 2.0), (0.0, 0.0, 0.0), 0.0), (0.0, 0.0, 0.0), 0.0


def circle_ref(t, r=2.0, v=1.0):
    w = v / r
    sp = NavSetpoint(t, (r * math.cos(w * t), r * math.sin(w * t), 2.0),
                     (-v * math.sin(w * t), v * math.cos(w * t), 0.0), 0.0)
    return sp, (-v * w * math.cos(w * t), -v * w * math.sin(w * t), 0.0), 0.0


def course_ref(t):
    return NavSetpoint(t, (0.0, 0.0, 2.0), (0.0, 0.0, 0.0), math.pi / 2), (0.0, 0.0, 0.0), 0.0


def settling(out, value, band, get):
    """Overshoot past ``value`` (same units) and the last time (s) outside ``value +- band``."""
    last = 0.0
    for t, s, _ in out:
        if abs(get(s) - value) > band:
            last = t
    return last


@pytest.mark.parametrize("name", CONTROLLERS)
def test_closed_loop_2m_step(name):
    out, _ = simulate(ControlConfig(controller=name), step_ref, 6.0)
    overshoot = max(s.position[0] for _, s, _ in out) - 2.0
    settle = settling(out, 2.0, 0.1, lambda s: s.position[0])
    print(f"{name}: 2 m step overshoot {100 * overshoot / 2.0:.1f} %, settles (5 %) in {settle:.2f} s")
    assert overshoot < 0.2
    assert settle < 3.0
    assert max(abs(s.position[1]) for _, s, _ in out) < 0.05
    assert max(abs(s.position[2] - 2.0) for _, s, _ in out) < 0.05


@pytest.mark.parametrize("name", CONTROLLERS)
def test_closed_loop_circle(name):
    out, _ = simulate(ControlConfig(controller=name), circle_ref, 20.0)
    errs = [math.dist(s.position[:2], sp.position[:2]) for t, s, sp in out if t > 6.0]
    rms = math.sqrt(sum(e * e for e in errs) / len(errs))
    print(f"{name}: 1 m/s circle of 2 m radius, RMS error {100 * rms:.1f} cm")
    assert rms < 0.10


@pytest.mark.parametrize("name", CONTROLLERS)
def test_closed_loop_90_degree_course_step(name):
    out, _ = simulate(ControlConfig(controller=name), course_ref, 4.0)
    settle = settling(out, math.pi / 2, math.radians(4.5), lambda s: wrap_pi(s.yaw - math.pi / 2) + math.pi / 2)
    overshoot = max(s.yaw for _, s, _ in out) - math.pi / 2
    print(f"{name}: 90 deg course step settles (5 %) in {settle:.2f} s, overshoot {math.degrees(overshoot):.1f} deg")
    assert settle < 2.0
    assert max(math.dist(s.position, (0.0, 0.0, 2.0)) for _, s, _ in out) < 0.05


@pytest.mark.parametrize("name", CONTROLLERS)
def test_saturation_without_wind_up(name):
    # 15 m away: tilt-saturated for seconds, then released; overshoot stays bounded
    out, _ = simulate(ControlConfig(controller=name), lambda t: step_ref(t, 15.0), 14.0)
    overshoot = max(s.position[0] for _, s, _ in out) - 15.0
    tilts = [abs(s.pitch) for _, s, _ in out]
    print(f"{name}: 15 m saturated step overshoot {overshoot:.3f} m")
    assert max(tilts) > math.radians(17.0)  # it really was saturated (the 20 deg command, through the tilt lag)
    assert overshoot < 0.3
    assert abs(out[-1][1].position[0] - 15.0) < 0.1


@pytest.mark.parametrize("name", CONTROLLERS)
def test_closed_loop_thrust_mode_learns_the_hover_thrust(name):
    # the controller starts believing 0.5 and flies the 2 m step on thrust; the airframe hovers at 0.369
    # tau_climb 0.3 s: the thrust loop's own design constant, as config/control.toml [px4]
    cfg = ControlConfig(controller=name, thrust_mode=True, hover_thrust=0.5, tau_climb=0.3)
    out, ctrl = simulate(cfg, step_ref, 12.0)
    hover = ctrl.thrust_loop.hover.value
    z_err = max(abs(s.position[2] - 2.0) for t, s, _ in out if t > 8.0)
    z_peak = max(abs(s.position[2] - 2.0) for t, s, _ in out)
    print(f"{name}: thrust mode, hover estimate {hover:.3f} (true {AIRFRAME.hover_throttle}), altitude error peak "
          f"{100 * z_peak:.1f} cm while learning, after 8 s {100 * z_err:.1f} cm")
    assert hover == pytest.approx(AIRFRAME.hover_throttle, abs=0.02)
    assert z_peak < 0.5
    assert z_err < 0.035
    assert abs(out[-1][1].position[0] - 2.0) < 0.05


@pytest.mark.parametrize("name", CONTROLLERS)
def test_closed_loop_circle_with_lost_frames_and_noise(name):
    params = replace(AIRFRAME, noise_pos=0.01, noise_att=0.01)
    out, _ = simulate(ControlConfig(controller=name, sigma_pos=0.01, sigma_yaw=0.01), circle_ref, 20.0,
                      drop=0.3, params=params, seed=5)
    errs = [math.dist(s.position[:2], sp.position[:2]) for t, s, sp in out if t > 6.0]
    rms = math.sqrt(sum(e * e for e in errs) / len(errs))
    print(f"{name}: circle with 30 % frames lost and 1 cm noise, RMS error {100 * rms:.1f} cm")
    assert rms < 0.10
