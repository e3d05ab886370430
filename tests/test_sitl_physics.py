"""The SITL fake's airframe (fakes/sitl/physics.py): pure, world ENU, seeded."""

import math
from dataclasses import replace

import pytest

from groundstation.fakes.sitl.physics import G, Demand, PhysicsParams, Quad, QuadState
from groundstation import frames

DT = 0.004
QUIET = PhysicsParams(noise_pos=0.0, noise_vel=0.0, noise_att=0.0)


def airborne(params=QUIET, z=5.0, yaw=0.0, seed=0) -> Quad:
    q = Quad(params, (0.0, 0.0, z), yaw, seed)
    q.state = replace(q.state, landed=False, motor=params.hover_throttle)
    return q


def fly(q: Quad, d: Demand, seconds: float) -> list[QuadState]:
    return [q.step(d, DT) for _ in range(int(round(seconds / DT)))]


def test_hover_throttle_holds_altitude():
    q = airborne()
    fly(q, Demand(throttle=QUIET.hover_throttle), 10.0)
    assert q.state.position[2] == pytest.approx(5.0, abs=1e-6)
    assert not q.state.landed


@pytest.mark.parametrize("yaw, roll, pitch, axis, sign", [
    (0.0, 0.0, -10.0, 0, +1),          # nose down facing east: east
    (math.pi / 2, 0.0, -10.0, 1, +1),  # nose down facing north: north
    (0.0, 10.0, 0.0, 1, -1),           # right side down facing east: south (its right)
    (math.pi / 2, 10.0, 0.0, 0, +1),   # right side down facing north: east
    (0.0, 0.0, 10.0, 0, -1),           # nose up: backwards
])
def test_tilt_accelerates_in_the_right_enu_direction(yaw, roll, pitch, axis, sign):
    q = airborne(yaw=yaw)
    r, p = math.radians(roll), math.radians(pitch)
    thr = QUIET.hover_throttle / (math.cos(r) * math.cos(p))
    fly(q, Demand(roll=r, pitch=p, yaw=yaw, throttle=thr), 2.0)
    v = q.state.velocity
    assert sign * v[axis] > 1.0
    assert abs(v[1 - axis]) < 1e-6
    assert abs(v[2]) < 0.05


def test_drag_limits_speed():
    p = math.radians(-20.0)
    thr = QUIET.hover_throttle / math.cos(p)
    q = airborne()
    states = fly(q, Demand(pitch=p, throttle=thr), 40.0)
    v30, v40 = states[int(30 / DT) - 1].velocity[0], states[-1].velocity[0]
    assert abs(v40 - v30) < 0.02  # settled
    # terminal speed: drag balances m g tan(20 deg)
    f = QUIET.mass * G * math.tan(-p)
    k1, k2 = QUIET.drag_lin, QUIET.drag_quad
    v_term = (-k1 + math.sqrt(k1 * k1 + 4 * k2 * f)) / (2 * k2)
    assert v40 == pytest.approx(v_term, rel=0.03)
    # without drag it keeps accelerating
    q2 = airborne(replace(QUIET, drag_lin=0.0, drag_quad=0.0))
    fly(q2, Demand(pitch=p, throttle=thr), 10.0)
    assert q2.state.velocity[0] == pytest.approx(G * math.tan(-p) * 10.0, rel=0.02)


def test_ground_contact_no_sinking_friction_landed_flag():
    q = airborne(z=2.0)
    q.state = replace(q.state, velocity=(3.0, 0.0, 0.0))
    zs = [s.position[2] for s in fly(q, Demand(throttle=0.0), 5.0)]
    assert min(zs) >= 0.0
    assert q.state.landed
    assert q.state.position[2] == 0.0
    assert q.state.velocity == (0.0, 0.0, 0.0)  # friction stopped the slide
    # on the floor at idle it stays put and level, even asked to tilt
    fly(q, Demand(roll=0.3, throttle=0.1), 2.0)
    assert q.state.landed and q.state.roll == 0.0 and q.state.position[2] == 0.0
    # above hover throttle it leaves the ground
    fly(q, Demand(throttle=0.6), 1.0)
    assert not q.state.landed and q.state.position[2] > 0.3


def test_motor_lag_and_saturation():
    q = airborne()
    fly(q, Demand(throttle=5.0), QUIET.motor_tau)
    # first order: about 63 % of the step after one time constant
    frac = (q.state.motor - QUIET.hover_throttle) / (1.0 - QUIET.hover_throttle)
    assert 0.55 < frac < 0.7
    fly(q, Demand(throttle=5.0), 1.0)
    assert q.state.motor == pytest.approx(1.0, abs=1e-6)  # saturated at full throttle


def test_deterministic_with_a_seed():
    p = replace(PhysicsParams(), gust_std=0.8, wind_mean=(1.0, 0.0, 0.0))

    def run(seed):
        q = airborne(p, seed=seed)
        fly(q, Demand(throttle=p.hover_throttle), 3.0)
        return q.state, q.measure()

    assert run(3) == run(3)
    assert run(3) != run(4)


def test_wind_pushes_downwind():
    q = airborne(replace(QUIET, wind_mean=(0.0, 2.0, 0.0)))
    fly(q, Demand(throttle=QUIET.hover_throttle), 20.0)
    assert q.state.velocity[1] > 1.5


def t_cross(values, frac, target):
    """Time (s) the series first reaches ``frac`` of ``target``."""
    return next(i + 1 for i, v in enumerate(values) if v >= frac * target) * DT


def test_tilt_is_first_order_plus_dead_time():
    """The thrust vector follows the target FOPDT (recorded ArduCopter: delay 0.03-0.05 s, tau 0.14 s)."""
    p = replace(QUIET, tilt_delay=0.04, tilt_tau=0.14)
    q = airborne(p)
    target = math.radians(10.0)
    rolls = [s.roll for s in fly(q, Demand(roll=target, throttle=p.hover_throttle), 2.0)]
    assert max(abs(r) for r in rolls[:int(0.04 / DT) - 1]) == 0.0  # nothing within the dead time
    assert t_cross(rolls, 0.632, target) == pytest.approx(0.04 + 0.14, abs=2 * DT)
    assert max(rolls) <= target + 1e-9  # first order: no overshoot
    # the knob multiplies the time constant
    q2 = airborne(replace(p, tilt_tau_scale=2.0))
    rolls2 = [s.roll for s in fly(q2, Demand(roll=target, throttle=p.hover_throttle), 2.0)]
    assert t_cross(rolls2, 0.632, target) == pytest.approx(0.04 + 0.28, abs=2 * DT)


def test_thrust_follows_the_target_yaw_not_the_actual_one():
    """Roll/pitch are about the *target* yaw: asked to face north rolled right, the thrust
    points east at once (with the tilt lag) although the nose is still turning."""
    q = airborne(yaw=0.0)
    d = Demand(roll=math.radians(10.0), yaw=math.pi / 2, throttle=QUIET.hover_throttle / math.cos(math.radians(10)))
    states = fly(q, d, 0.6)
    s = states[-1]
    assert abs(frames.wrap_pi(s.yaw - math.pi / 2)) > math.radians(20)  # still turning
    up = frames.q_rotate(s.orientation, (0.0, 0.0, 1.0))
    assert up[0] > 0.9 * math.sin(math.radians(10.0)) and abs(up[1]) < 0.02 * up[0]  # east, as the target
    assert s.velocity[0] > 0.0 and abs(s.velocity[1]) < 0.05 * s.velocity[0]


def test_yaw_lag_scale_slows_the_yaw_response():
    def t63(scale):
        q = airborne(replace(QUIET, yaw_lag_scale=scale))
        yaws = [s.yaw for s in fly(q, Demand(yaw=math.radians(45.0), throttle=QUIET.hover_throttle), 4.0 * scale)]
        return t_cross(yaws, 0.632, math.radians(45.0))

    assert t63(2.0) == pytest.approx(2.0 * t63(1.0), rel=0.03)


def test_yaw_sign_mirrors_heading_and_thrust():
    p = replace(QUIET, yaw_sign=-1)
    q = airborne(p, yaw=math.pi / 2)  # facing north (NED yaw 0): the mirror of north is north
    # asked NED yaw +30 deg (ENU 60 deg), it turns to NED -30 (ENU 120 deg)
    fly(q, Demand(yaw=math.radians(60.0), throttle=p.hover_throttle), 4.0)
    assert math.degrees(q.state.yaw) == pytest.approx(120.0, abs=1.0)
    # asked to roll right facing north (thrust east) it rolls left: thrust west
    q = airborne(p, yaw=math.pi / 2)
    fly(q, Demand(roll=math.radians(10.0), yaw=math.pi / 2, throttle=p.hover_throttle), 1.0)
    assert q.state.velocity[0] < -0.5


def test_tilt_limit_and_half_turn_direction():
    p = replace(QUIET, max_tilt=math.radians(20.0))
    q = airborne(p)
    states = fly(q, Demand(roll=1.0, throttle=p.hover_throttle), 2.0)
    assert max(abs(s.roll) for s in states) <= math.radians(20.0) + 1e-9
    for tie, sign in ((-1, +1), (1, -1)):  # NED decreasing = ENU increasing
        q = airborne(replace(QUIET, yaw_tie=tie), yaw=0.0)
        states = fly(q, Demand(yaw=math.pi, throttle=QUIET.hover_throttle), 0.6)
        assert sign * states[-1].yaw_rate > 0.5


def test_reported_state_is_noisy_truth_is_not():
    p = replace(PhysicsParams(), noise_pos=0.01)
    q = airborne(p)
    xs = [q.measure().position[0] for _ in range(2000)]
    mean = sum(xs) / len(xs)
    std = math.sqrt(sum((x - mean) ** 2 for x in xs) / len(xs))
    assert std == pytest.approx(0.01, rel=0.1)
    assert q.state.position[0] == 0.0


def test_battery_drains_with_thrust():
    q = airborne()
    fly(q, Demand(throttle=QUIET.hover_throttle), 60.0)
    hover_used = 1.0 - q.state.soc
    q2 = airborne()
    fly(q2, Demand(throttle=0.0), 60.0)  # falls, lands, motors idle
    assert hover_used > 2 * (1.0 - q2.state.soc) > 0
    assert q.voltage < q2.voltage


@pytest.mark.parametrize("scale", [1.0, 2.0])
@pytest.mark.parametrize("form", ["ramp", "ff", "rates_only"])
def test_two_stage_yaw_trails_a_ramp_as_its_structure_says(form, scale):
    """ArduCopter's two-stage yaw on a 30 deg/s ramp, steady lag (s) behind the command:
    quaternion only, the target trails by tc (its sqrt controller is linear there) and the
    tracking by 2 zr (1 - kff)/wr; with the rate fed forward the target trails by nothing;
    body rate alone, the target's rate is slewed at A so it ends r/(2A) behind. All after the
    start delay L, and all times yaw_lag_scale (the knob time-scales the whole loop)."""
    p = replace(QUIET, yaw_model="two_stage", yaw_lag_scale=scale)
    assert p.yaw_model == PhysicsParams().yaw_model  # the default is ArduCopter's fitted model
    q = airborne(p)
    r = math.radians(30.0) / scale  # the same ramp, time-scaled
    t = 0.0
    for _ in range(int(round(4.0 * scale / DT))):
        t += DT
        q.step(Demand(yaw=frames.wrap_pi(r * t), yaw_rate=0.0 if form == "ramp" else r,
                      yaw_rates_only=form == "rates_only", throttle=p.hover_throttle), DT)
    lag = frames.wrap_pi(r * t - q.state.yaw) / r
    track = 2.0 * p.yaw_zr * (1.0 - p.yaw_track_ff) / p.yaw_wr
    target = {"ramp": p.yaw_tc, "ff": 0.0, "rates_only": r * scale / (2.0 * p.yaw_accel_max)}[form]
    # the semi-implicit Euler steps (rate first, then angle; target, then airframe) lead by 2 dt
    assert lag == pytest.approx(scale * (p.yaw_delay + target + track) - 2 * DT, abs=0.005)
