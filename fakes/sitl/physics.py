"""Quadrotor plant of the SITL fake: pure, deterministic, world ENU.

The attitude loops are those of the autopilot in front of the airframe, fitted to the
recorded real ones (tests/data/autopilot/*/README.md, checked by tests/test_sitl_fidelity.py):

* **Thrust vector first.** The world-frame thrust direction of the *target* attitude (its
  roll/pitch about the *target* yaw) is followed with a dead time and a first-order lag
  (FOPDT); the airframe's yaw turns about that thrust vector separately. So during a yaw
  transient the thrust points where the target says, not where the nose happens to be.
* **Yaw** follows the (unwrapped) commanded yaw through an input dead time and one of two
  fitted forms: ``"shaped"`` (ArduCopter's acceleration-limited input shaping:
  ``w_c = ff + sign(e)*min(R, Kp|e|, sqrt(2A|e|))``, ``w' = clamp((w_c - w)/tr, +-A)``) or
  ``"cascade"`` (PX4: ``w_c = clamp(ff + Kp e, +-R)``, a second-order rate loop
  ``w'' = wr^2 (w_c - w) - 2 zr wr w'`` with ``|w'| <= A``) or ``"two_stage"`` (ArduCopter's
  real structure, README "Two-stage fit"): an open-loop shaped *target* (ArduPilot's input
  shaping: desired rate = ff + sqrt-controller of the remaining error, linear gain 1/tc inside
  A tc^2, ``sqrt(2A(|e| - A tc^2/2))`` outside, limited to R; the target rate slewed at <= A),
  then the airframe following that target as a second-order tracking
  ``yaw'' = wr^2 (target - yaw) + 2 zr wr (kff target_rate - yaw')``: kff < 1 because the
  real rate loop needs a rate error to hold a turn, so a ramp is trailed by 2 zr (1 - kff)/wr.
* Collective thrust goes through a first-order motor lag; drag is linear plus quadratic on
  the air-relative velocity; the ground is a contact (no sinking, Coulomb friction, a
  landed flag); wind is a constant plus seeded Ornstein-Uhlenbeck gusts; what is *reported*
  carries noise.

Three knobs for robustness tests: ``yaw_lag_scale`` (the yaw response that many times
slower), ``tilt_tau_scale`` (the tilt time constant times this) and ``yaw_sign`` (-1: the
heading sense mirrored, see :meth:`Quad.step`).

No I/O and no clock: :meth:`Quad.step` takes the time step (s). Attitude angles are the
aviation ones of the MAVLink boundary (roll positive = right side down, pitch positive =
nose up) with the yaw in world ENU (rad, CCW from +x); the orientation quaternion is
q_ENU<-FLU, built with :mod:`groundstation.frames`.
"""

from __future__ import annotations

import math
import random
from collections import deque
from dataclasses import dataclass, replace

from groundstation import frames

G = 9.80665  # m/s^2
Vec3 = tuple[float, float, float]
YAW_MODELS = ("shaped", "cascade", "two_stage")
HALF_TURN_BAND = math.radians(0.5)  # a yaw step this close to 180 deg takes the tie direction


@dataclass(frozen=True)
class PhysicsParams:
    """Airframe, its autopilot's attitude loops and the environment (SI units; angles in rad).

    The defaults are ArduCopter's fitted loops (tests/data/autopilot/ardupilot-copter)."""

    mass: float = 1.5  # kg
    hover_throttle: float = 0.4  # throttle (0..1) whose thrust equals the weight
    max_tilt: float = math.radians(35.0)  # rad
    tilt_delay: float = 0.04  # s, dead time from the target to the thrust vector's first motion
    tilt_tau: float = 0.14  # s, first-order time constant of the thrust vector
    yaw_model: str = "two_stage"  # "two_stage" (ArduCopter), "shaped" or "cascade" (PX4), see the module docstring
    yaw_delay: float = 0.023  # s, input dead time of the yaw loop
    yaw_kp: float = 5.24  # 1/s, linear gain from yaw error to yaw-rate demand
    yaw_rate_max: float = 0.0  # rad/s, limit of the yaw-rate demand; 0 = none (ATC_RATE_Y_MAX 0)
    yaw_accel_max: float = math.radians(236.2)  # rad/s^2
    yaw_tr: float = 0.051  # s, "shaped": time constant of the rate following its demand
    yaw_wr: float = 4.46  # rad/s, "cascade": natural frequency of the rate loop; "two_stage": of the tracking
    yaw_zr: float = 0.62  # "cascade": damping ratio of the rate loop; "two_stage": of the tracking
    yaw_tc: float = 0.154  # s, "two_stage": input time constant of the shaped target (ATC_INPUT_TC)
    yaw_track_ff: float = 0.73  # "two_stage": share of the target's rate fed forward to the tracking
    yaw_tie: int = -1  # NED sense a 180 deg step turns: -1 yaw decreasing (ArduCopter 6 of 6)
    yaw_lag_scale: float = 1.0  # >1: the yaw response that many times slower (time-scaled)
    tilt_tau_scale: float = 1.0  # multiplies tilt_tau
    yaw_sign: int = 1  # -1: heading sense mirrored (turns to -yaw NED, target attitude mirrored)
    motor_tau: float = 0.04  # s, first-order motor lag
    drag_lin: float = 0.25  # N per m/s (air-relative)
    drag_quad: float = 0.06  # N per (m/s)^2
    ground_friction: float = 0.8  # Coulomb coefficient on the floor
    wind_mean: Vec3 = (0.0, 0.0, 0.0)  # m/s, world ENU
    gust_std: float = 0.0  # m/s, per axis
    gust_tau: float = 2.0  # s, gust correlation time
    noise_pos: float = 0.003  # m, 1-sigma on reported position
    noise_vel: float = 0.01  # m/s
    noise_att: float = 0.002  # rad
    battery_cells: int = 4
    battery_capacity_mah: float = 5000.0
    battery_resistance: float = 0.03  # ohm, pack internal resistance
    idle_current: float = 0.5  # A, avionics
    hover_current: float = 18.0  # A at hover thrust


@dataclass(frozen=True)
class QuadState:
    """Truth: position (m) and velocity (m/s) in world ENU, aviation angles (rad) and their
    rates (rad/s), motor throttle after the lag, battery state of charge (0..1)."""

    position: Vec3 = (0.0, 0.0, 0.0)
    velocity: Vec3 = (0.0, 0.0, 0.0)
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0  # ENU
    roll_rate: float = 0.0
    pitch_rate: float = 0.0
    yaw_rate: float = 0.0  # ENU (CCW positive)
    motor: float = 0.0
    acceleration: Vec3 = (0.0, 0.0, 0.0)  # last world acceleration, m/s^2
    landed: bool = True
    soc: float = 1.0
    current: float = 0.0  # A
    wind: Vec3 = (0.0, 0.0, 0.0)  # m/s, the air's velocity now

    @property
    def orientation(self) -> frames.Quat:
        """q_ENU<-FLU of the body."""
        return frames.q_ned_frd_to_enu_flu(frames.attitude_to_ned_q(self.roll, self.pitch, self.yaw))


@dataclass(frozen=True)
class Demand:
    """What the autopilot asks of the airframe: aviation roll and pitch (rad), ENU yaw (rad)
    with a yaw-rate feed-forward (rad/s, CCW), and collective throttle 0..1."""

    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    yaw_rate: float = 0.0
    throttle: float = 0.0
    #: the yaw is a body-rate command only (type_mask 128): the "two_stage" target integrates
    #: that rate, slewed at A, with no angle error to catch up (ArduCopter's rate input)
    yaw_rates_only: bool = False


def _clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


def thrust_direction(roll: float, pitch: float, yaw: float) -> tuple[float, float]:
    """Horizontal (east, north) components of the unit thrust vector (body up) of an attitude:
    aviation roll/pitch (rad) about an ENU yaw (rad). The vertical component is the rest."""
    fwd = -math.cos(roll) * math.sin(pitch)
    left = -math.sin(roll)
    c, s = math.cos(yaw), math.sin(yaw)
    return c * fwd - s * left, s * fwd + c * left


def roll_pitch_of(h: tuple[float, float], yaw: float) -> tuple[float, float]:
    """Aviation (roll, pitch) (rad) that point the thrust along horizontal components ``h``
    (east, north) at ENU ``yaw``: the inverse of :func:`thrust_direction`."""
    c, s = math.cos(yaw), math.sin(yaw)
    fwd, left = c * h[0] + s * h[1], -s * h[0] + c * h[1]
    up = math.sqrt(max(0.0, 1.0 - h[0] * h[0] - h[1] * h[1]))
    return math.asin(_clamp(-left, -1.0, 1.0)), math.atan2(-fwd, up)


def wrap_tie(angle: float, tie_ned: int) -> float:
    """An ENU angle difference (rad) in [-pi, pi), but within HALF_TURN_BAND of a half turn
    it is the half turn in the autopilot's tie direction (``tie_ned`` in the NED sense)."""
    a = frames.wrap_pi(angle)
    if abs(a) > math.pi - HALF_TURN_BAND:
        return math.copysign(abs(a), -tie_ned)  # NED decreasing = ENU increasing
    return a


class _Delay:
    """A pure dead time: values pushed with their time, read back ``delay`` s later (before
    anything is old enough, the oldest value)."""

    def __init__(self) -> None:
        self._q: deque = deque()

    def push(self, t: float, value) -> None:
        self._q.append((t, value))

    def get(self, t: float):
        q = self._q
        while len(q) > 1 and q[1][0] <= t + 1e-12:
            q.popleft()
        return q[0][1]

    def clear(self) -> None:
        self._q.clear()


class Quad:
    """One airframe. ``step(demand, dt)`` advances the truth; ``measure()`` reports it noisily.

    Two seeded random streams: one for the wind (part of the dynamics), one for the sensor
    noise, so how often telemetry is read never changes the flight. Besides :attr:`state`
    it keeps the loops' memory: the dead-time buffers, the unwrapped yaw and commanded yaw,
    the yaw acceleration and the thrust vector (re-synchronised if :attr:`state` is replaced).
    """

    def __init__(self, params: PhysicsParams, position: Vec3 = (0.0, 0.0, 0.0), yaw: float = 0.0,
                 seed: int = 0) -> None:
        if params.yaw_model not in YAW_MODELS:
            raise ValueError(f"yaw_model {params.yaw_model!r}: expected one of {', '.join(YAW_MODELS)}")
        self.p = params
        self.state = QuadState(position=tuple(float(v) for v in position), yaw=frames.wrap_pi(yaw),
                               wind=tuple(params.wind_mean))
        self._gust = [0.0, 0.0, 0.0]
        self._wind_rng = random.Random(seed * 2 + 1)
        self._noise_rng = random.Random(seed * 2 + 2)
        self._t = 0.0  # s, the sum of the steps (the dead-time buffers' clock)
        self._yaw_delay, self._tilt_delay = _Delay(), _Delay()
        self._sync: QuadState | None = None  # the state the loop memory belongs to

    def _resync(self) -> None:
        """Loop memory from :attr:`state` (at start, or after a test replaced the state)."""
        s = self.state
        self._yaw_u = s.yaw  # unwrapped yaw, rad ENU
        self._yaw_acc = 0.0  # rad/s^2
        self._yaw_rate = s.yaw_rate  # rad/s ENU
        self._tgt_u = s.yaw  # "two_stage": the shaped target, unwrapped, rad ENU
        self._tgt_rate = s.yaw_rate  # rad/s ENU
        self._cmd_u = s.yaw  # unwrapped commanded yaw, rad ENU
        self._cmd_last = s.yaw  # the last (wrapped) commanded yaw
        self._h = thrust_direction(s.roll, s.pitch, s.yaw)  # thrust vector, horizontal (east, north)
        self._yaw_delay.clear()
        self._tilt_delay.clear()
        self._yaw_delay.push(-math.inf, (self._cmd_u, 0.0, False))  # what was asked before: the present state
        self._tilt_delay.push(-math.inf, self._h)

    def _mirror(self, d: Demand) -> Demand:
        """yaw_sign -1: the autopilot's heading sense mirrored about north: asked NED yaw psi
        it turns to -psi, and the whole target attitude is the mirror image (roll -phi,
        pitch theta, NED yaw -psi: the reflection across the north-down plane), so the thrust
        points to the mirrored side too."""
        if self.p.yaw_sign >= 0:
            return d
        return replace(d, roll=-d.roll, yaw=frames.wrap_pi(math.pi - d.yaw), yaw_rate=-d.yaw_rate)

    def _yaw_step(self, yaw_cmd: float, ff: float, dt: float, rates_only: bool = False) -> None:
        """One step of the fitted yaw loop on the (already delayed) unwrapped command (rad)
        and rate feed-forward (rad/s); ``rates_only``: the command is that rate alone. yaw_lag_scale k time-scales it: gains and natural
        frequencies /k, limits on the rate /k and on the acceleration /k^2, time constants *k
        (the delay is scaled outside), so a step response is the same curve k times slower."""
        p, k = self.p, self.p.yaw_lag_scale
        w = self._yaw_rate
        r_max = p.yaw_rate_max / k if p.yaw_rate_max > 0.0 else math.inf
        a_max = p.yaw_accel_max / (k * k)
        if p.yaw_model == "two_stage":
            self._target_step(yaw_cmd, ff, dt, r_max, a_max, p.yaw_tc * k, rates_only)
            wr = p.yaw_wr / k
            acc = wr * wr * (self._tgt_u - self._yaw_u) + 2.0 * p.yaw_zr * wr * (p.yaw_track_ff * self._tgt_rate - w)
        elif p.yaw_model == "shaped":
            e = yaw_cmd - self._yaw_u
            mag = min(r_max, p.yaw_kp / k * abs(e), math.sqrt(2.0 * a_max * abs(e)))
            w_c = ff + math.copysign(mag, e)
            acc = _clamp((w_c - w) / (p.yaw_tr * k), -a_max, a_max)
        else:
            e = yaw_cmd - self._yaw_u
            wr = p.yaw_wr / k
            w_c = _clamp(ff + p.yaw_kp / k * e, -r_max, r_max)
            jerk = wr * wr * (w_c - w) - 2.0 * p.yaw_zr * wr * self._yaw_acc
            acc = _clamp(self._yaw_acc + jerk * dt, -a_max, a_max)
        self._yaw_acc = acc
        w += acc * dt
        self._yaw_u += w * dt
        self._yaw_rate = w

    def _target_step(self, yaw_cmd: float, ff: float, dt: float, r_max: float, a_max: float, tc: float,
                     rates_only: bool = False) -> None:
        """"two_stage": one step of ArduPilot's open-loop input shaping of the yaw target
        (rad, rad/s, s): the desired rate is the feed-forward ``ff`` (the command's own rate:
        a moving command is tracked without a standing error) plus the sqrt controller of the
        remaining error (gain 1/tc within A tc^2 of the command, sqrt(2A(|e| - A tc^2/2))
        beyond: it can always stop at A), never more than would cross the command in one step,
        limited to R; the target's rate moves towards it at most A dt per step. ``rates_only``
        (body rates alone): the desired rate is ``ff`` and nothing else, so a rate command
        ends r/(2A) behind a perfect ramp (the README's `rate` variant: 0.15-0.20 s in all)."""
        if rates_only:
            desired = _clamp(ff, -r_max, r_max)
        else:
            e = yaw_cmd - self._tgt_u
            lin = a_max * tc * tc
            mag = abs(e) / tc if abs(e) <= lin else math.sqrt(2.0 * a_max * (abs(e) - 0.5 * lin))
            mag = min(mag, abs(e) / dt)
            desired = _clamp(ff + math.copysign(mag, e), -r_max, r_max)
        self._tgt_rate += _clamp(desired - self._tgt_rate, -a_max * dt, a_max * dt)
        self._tgt_u += self._tgt_rate * dt

    def step(self, d: Demand, dt: float) -> QuadState:
        """Advance by ``dt`` seconds under demand ``d``; returns the new truth."""
        p, s = self.p, self.state
        if self._sync is not s:
            self._resync()
        self._t += dt
        d = self._mirror(d)
        # Motors: lag, saturation.
        u = _clamp(d.throttle, 0.0, 1.0)
        motor = s.motor + (u - s.motor) * min(1.0, dt / p.motor_tau)
        thrust = motor / p.hover_throttle * p.mass * G  # N along body up
        # The commanded yaw, unwrapped (a half turn goes the tie way), and the target's thrust
        # vector (roll/pitch about the *target* yaw), tilt-limited; both through dead times.
        self._cmd_u += wrap_tie(d.yaw - self._cmd_last, p.yaw_tie)
        self._cmd_last = d.yaw
        self._yaw_delay.push(self._t, (self._cmd_u, d.yaw_rate, d.yaw_rates_only))
        hx, hy = thrust_direction(d.roll, d.pitch, d.yaw)
        n, lim = math.hypot(hx, hy), math.sin(p.max_tilt)
        if n > lim:
            hx, hy = hx * lim / n, hy * lim / n
        self._tilt_delay.push(self._t, (hx, hy))
        # Attitude loops (the ground holds the airframe level while it rests on it).
        if s.landed:
            self._h = (0.0, 0.0)
            self._yaw_acc = self._yaw_rate = self._tgt_rate = 0.0
            self._yaw_delay.clear()
            self._cmd_u = self._yaw_u = self._tgt_u = s.yaw
            self._yaw_delay.push(self._t, (self._cmd_u, 0.0, False))
        else:
            yaw_cmd, ff, rates_only = self._yaw_delay.get(self._t - p.yaw_delay * p.yaw_lag_scale)
            self._yaw_step(yaw_cmd, ff, dt, rates_only)
            tx, ty = self._tilt_delay.get(self._t - p.tilt_delay)
            a = 1.0 - math.exp(-dt / (p.tilt_tau * p.tilt_tau_scale))
            self._h = (self._h[0] + (tx - self._h[0]) * a, self._h[1] + (ty - self._h[1]) * a)
        yaw = frames.wrap_pi(self._yaw_u)
        yaw_rate = self._yaw_rate
        roll, pitch = roll_pitch_of(self._h, yaw)
        roll_rate, pitch_rate = (roll - s.roll) / dt, (pitch - s.pitch) / dt
        # Wind: constant plus Ornstein-Uhlenbeck gusts.
        if p.gust_std > 0.0:
            a = math.exp(-dt / p.gust_tau)
            b = p.gust_std * math.sqrt(1.0 - a * a)
            self._gust = [g * a + b * self._wind_rng.gauss(0.0, 1.0) for g in self._gust]
        wind = tuple(m + g for m, g in zip(p.wind_mean, self._gust))
        # Forces, world ENU.
        up = (self._h[0], self._h[1], math.sqrt(max(0.0, 1.0 - self._h[0] ** 2 - self._h[1] ** 2)))
        vx, vy, vz = s.velocity
        ax_, ay_, az_ = vx - wind[0], vy - wind[1], vz - wind[2]
        speed = math.sqrt(ax_ * ax_ + ay_ * ay_ + az_ * az_)
        k = p.drag_lin + p.drag_quad * speed
        fx = thrust * up[0] - k * ax_
        fy = thrust * up[1] - k * ay_
        fz = thrust * up[2] - k * az_ - p.mass * G
        acc = [fx / p.mass, fy / p.mass, fz / p.mass]
        x, y, z = s.position
        on_ground = z <= 1e-6
        landed = on_ground and fz <= 0.0
        if landed:
            acc[2] = 0.0
            vz = 0.0
            # Coulomb friction stops horizontal sliding.
            h = math.hypot(vx, vy)
            if h > 0.0:
                dv = min(h, p.ground_friction * G * dt)
                vx -= vx / h * dv
                vy -= vy / h * dv
            acc[0] = acc[1] = 0.0
        vx += acc[0] * dt
        vy += acc[1] * dt
        vz += acc[2] * dt
        x += vx * dt
        y += vy * dt
        z += vz * dt
        if z < 0.0:
            z, vz = 0.0, max(vz, 0.0)
        # Battery: current rises with thrust to the 1.5 power (momentum theory).
        rel = motor / p.hover_throttle
        current = p.idle_current + (p.hover_current * rel ** 1.5 if motor > 0.0 else 0.0)
        soc = max(0.0, s.soc - current * dt / 3600.0 / (p.battery_capacity_mah / 1000.0))
        self.state = QuadState((x, y, z), (vx, vy, vz), roll, pitch, yaw, roll_rate, pitch_rate, yaw_rate,
                               motor, tuple(acc), landed, soc, current, wind)
        self._sync = self.state
        return self.state

    @property
    def voltage(self) -> float:
        """Pack voltage (V) under the present load: 3.5..4.2 V per cell, minus I*R."""
        s, p = self.state, self.p
        return p.battery_cells * (3.5 + 0.7 * s.soc) - s.current * p.battery_resistance

    def measure(self) -> QuadState:
        """The truth with sensor noise on position, velocity and attitude (what is reported)."""
        s, p, r = self.state, self.p, self._noise_rng
        n = r.gauss
        pos = tuple(v + n(0.0, p.noise_pos) for v in s.position) if p.noise_pos > 0 else s.position
        vel = tuple(v + n(0.0, p.noise_vel) for v in s.velocity) if p.noise_vel > 0 else s.velocity
        if p.noise_att > 0:
            return replace(s, position=pos, velocity=vel, roll=s.roll + n(0.0, p.noise_att),
                           pitch=s.pitch + n(0.0, p.noise_att), yaw=frames.wrap_pi(s.yaw + n(0.0, p.noise_att)))
        return replace(s, position=pos, velocity=vel)
