"""Explicit discrete state-space models of the drone under a real autopilot (TECHNICAL_NOTES 6.2).

Fitted to recordings of the real ArduCopter SITL and PX4 SIH (tests/data/autopilot/), not
to our own fake. Each ZOH-discretised with sample time ``T`` (s):

* translation, per horizontal world axis, state (position m, velocity m/s, tilt
  acceleration m/s^2), input the commanded world "virtual acceleration" u~ = R(psi) u_b
  (m/s^2), u_b = (a_fwd, a_left) the tilt acceleration in the body of the yaw psi that is
  SENT (both autopilots turn the thrust vector to the target's first, the yaw after):
  v' = a - v/tau, a' = (k u - a)/tau_tilt (the autopilot's tilt lag, its dead time lumped in);
* course: not a feedback model any more. The station sends the absolute course the camera
  needs and the autopilot's own attitude loop tracks it; what the aim needs of that loop
  is how far it trails a ramp, ``yaw_lag`` (s), to lead the course by, and the second-order
  term of that lag, ``yaw_lag2`` (s^2, times the course acceleration): the first two terms
  of the inverse of the fitted yaw loop, :func:`lead_series` (feedback.aim);
* vertical, state (z m, vz m/s), input the climb-rate command (m/s): vz lags k_climb u
  by tau_climb; plus an online hover-thrust estimate for thrust autopilots (:class:`HoverThrust`).

``config/control.toml`` holds one ``[ardupilot]`` and one ``[px4]`` model (selected by the
vehicle's dialect, :func:`load_control_config`); a user's ``[model]`` goes on top.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any, Mapping

import numpy as np
from scipy.linalg import expm

G = 9.80665  # m/s^2


# ---------------------------------------------------------------------------
# Parameters and configuration
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class ControlConfig:
    """Everything the servo control needs (SI units, angles in rad). The model defaults are
    ArduCopter's, fitted to its recordings; ``config/control.toml`` carries both autopilots'
    (:func:`load_control_config` picks one by the vehicle's dialect)."""

    controller: str = "lqr"  # "lqr" | "pid"
    dt: float = 0.02  # s, control period T
    thrust_mode: bool = False  # also fill AttitudeCommand.thrust (PX4, GUID_OPTIONS bit 3)
    # models (fitted to the recordings of the real autopilot; config/control.toml says how)
    tau: float = 4.1  # s, velocity time constant of the drag (v' = a - v/tau)
    k: float = 0.976  # tilt acceleration per g tan(tilt) commanded (1: exactly g tan)
    tau_tilt: float = 0.18  # s, the tilt's lag behind the command (its dead time lumped in)
    tilt_delay: float = 0.04  # s, the dead time alone (informational: the fit's L)
    yaw_lag: float = 0.26  # s, how far the yaw trails a quaternion yaw ramp (the aim leads by it)
    yaw_lag2: float = 0.0  # s^2, the lag's second-order term: the aim leads by yaw_lag2 x the course acceleration
    yaw_rate_ff: bool = False  # also send the course rate as body yaw-rate feed-forward
    tau_climb: float = 0.45  # s, climb-rate lag (t63 of the recorded climb steps)
    k_climb: float = 1.0
    hover_thrust: float = 0.5  # initial hover-thrust estimate (0..1)
    hover_tau: float = 2.0  # s, time constant of the online hover-thrust estimate
    # vehicle limits
    max_tilt: float = math.radians(20.0)  # rad, on roll and on pitch
    max_yaw_rate: float = math.radians(90.0)  # rad/s, the most the aim's lead and feed-forward assume
    max_yaw_accel: float = math.radians(250.0)  # rad/s^2, the most course acceleration the aim leads
    max_climb_rate: float = 1.0  # m/s
    max_speed: float = 2.0  # m/s, the most the position error asks for (the reference's velocity adds)
    # LQR weights (per axis: position error, velocity error, tilt-acceleration error; input)
    lqr_q_pos: float = 10.0
    lqr_q_vel: float = 1.0
    lqr_q_acc: float = 0.05
    lqr_r: float = 0.5
    lqr_q_z: float = 10.0
    lqr_q_vz: float = 0.1
    lqr_r_z: float = 1.0
    # estimator (Kalman) noise
    sigma_pos: float = 0.003  # m, mocap position
    sigma_yaw: float = 0.005  # rad, mocap yaw
    sigma_tilt: float = 0.01  # rad, mocap roll/pitch (the tilt acceleration is measured from it)
    measure_tilt: bool = True  # correct the tilt acceleration from the pose's roll/pitch
    accel_noise: float = 1.0  # m/s^2, white-acceleration process noise (1 sigma)
    tilt_noise: float = 3.0  # m/s^3, process noise of the tilt acceleration (its lag is a model)
    yaw_accel_noise: float = 5.0  # rad/s^2, the course filter's process noise (autopilots reach ~5)
    max_age: float = 0.1  # s, a mocap frame older than this is late: predict only
    # the course reference's tracker (feedback.CourseTracker: the aim's rate and acceleration)
    course_jerk_noise: float = 20.0  # rad/s^3, white-jerk process noise of the navigator's course
    sigma_course: float = math.radians(0.3)  # rad, the course's jitter (1 sigma)
    course_step: float = math.radians(15.0)  # rad, an innovation this big is a course step, not a turn
    # cascaded PID (ArduPilot's position controller structure)
    pid_pos_p: float = 1.5  # 1/s, position error -> velocity
    pid_vel_p: float = 3.0  # 1/s, velocity error -> acceleration
    pid_vel_i: float = 0.5  # 1/s^2
    pid_vel_d: float = 0.1  # (1)
    pid_vel_imax: float = 1.0  # m/s^2, integrator limit
    pid_z_p: float = 1.5  # 1/s, altitude error -> climb rate
    g: float = G


#: control.toml's per-autopilot tables: the vehicle's dialect name -> its table
AUTOPILOT_TABLES = ("ardupilot", "px4")


def _toml_to_fields(raw: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name, table in raw.items():
        if not isinstance(table, Mapping) or name in AUTOPILOT_TABLES:
            continue
        for key, value in table.items():
            if key.endswith("_deg"):
                out[key[:-4]] = math.radians(float(value))
            else:
                out[key] = value
    return out


def control_config_from_raw(raw: Mapping[str, Any], autopilot: str | None = None,
                            user: Mapping[str, Any] | None = None) -> ControlConfig:
    """A :class:`ControlConfig` from the tables of ``control.toml`` (keys ending ``_deg``
    are degrees, converted to rad): the general tables, then the ``[<autopilot>]`` table
    ("ardupilot" | "px4", the vehicle's dialect) over them, then ``user`` (the user's own
    general tables, e.g. a ``[model]`` identified on their vehicle) on top. Unknown keys
    are an error naming the key."""
    from groundstation.config import ConfigError

    known = {f.name: f for f in fields(ControlConfig)}
    values = _toml_to_fields(raw)
    if autopilot is not None:
        if autopilot not in AUTOPILOT_TABLES:
            raise ConfigError(f"control.toml: no model for autopilot {autopilot!r} "
                              f"(known: {', '.join(AUTOPILOT_TABLES)})")
        values.update(_toml_to_fields({"model": raw.get(autopilot, {})}))
    for name in AUTOPILOT_TABLES:
        table = raw.get(name, {})
        if not isinstance(table, Mapping):
            raise ConfigError(f"control.toml: [{name}] must be a table")
        for key in _toml_to_fields({"model": table}):
            if key not in known:
                raise ConfigError(f"control.toml: {name}.{key}: unknown key")
    if user:
        values.update(_toml_to_fields(user))
    kwargs: dict[str, Any] = {}
    for key, value in values.items():
        if key not in known:
            raise ConfigError(f"control.toml: unknown key {key!r}")
        default = getattr(ControlConfig, key)
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise ConfigError(f"control.toml: {key} must be true or false")
            kwargs[key] = value
        elif isinstance(default, str):
            kwargs[key] = str(value)
        else:
            try:
                kwargs[key] = float(value)
            except (TypeError, ValueError):
                raise ConfigError(f"control.toml: {key} must be a number, not {value!r}") from None
            if not math.isfinite(kwargs[key]):
                raise ConfigError(f"control.toml: {key} must be finite, not {value!r}")
    cfg = replace(ControlConfig(), **kwargs)
    if cfg.controller not in ("lqr", "pid"):
        raise ConfigError(f"control.toml: controller must be \"lqr\" or \"pid\", not {cfg.controller!r}")
    for name in ("dt", "tau", "k", "tau_tilt", "tau_climb", "k_climb", "max_tilt",
                 "max_yaw_rate", "max_yaw_accel", "max_climb_rate", "max_speed",
                 "course_jerk_noise", "sigma_course", "course_step"):
        if getattr(cfg, name) <= 0.0:
            raise ConfigError(f"control.toml: {name} must be positive")
    for name in ("yaw_lag", "yaw_lag2", "tilt_delay"):
        if getattr(cfg, name) < 0.0:
            raise ConfigError(f"control.toml: {name} must not be negative")
    return cfg


def load_control_config(user_dir: str | Path | None = None, autopilot: str | None = None) -> ControlConfig:
    """The defaults of ``control.toml``, the ``autopilot``'s model ("ardupilot" | "px4";
    None: the general tables alone) over them, and the user folder's general tables on
    top (so a ``[model]`` identified on one's own vehicle wins over the shipped one)."""
    from groundstation.config import load_raw

    merged = load_raw(user_dir).get("control.toml", {})
    user = None
    if user_dir is not None:
        import tomllib
        path = Path(user_dir) / "control.toml"
        if path.is_file():
            user = {k: v for k, v in tomllib.loads(path.read_text(encoding="utf-8")).items()
                    if k not in AUTOPILOT_TABLES}
    return control_config_from_raw(merged, autopilot, user)


# ---------------------------------------------------------------------------
# Models
# ---------------------------------------------------------------------------


def rotation(c: float) -> np.ndarray:
    """R(c): body (forward, left) to world (x, y) for course ``c`` (rad, CCW from +x)."""
    cc, sc = math.cos(c), math.sin(c)
    return np.array([[cc, -sc], [sc, cc]])


def zoh_coefficients(T: float, drag: float) -> tuple[float, float, float]:
    """(a, e1, e2) of the ZOH of x' = v, v' = -drag v + k u over T (s), ``drag`` = 1/tau (1/s,
    0 allowed: a double integrator): v+ = a v + k e1 u, x+ = x + e1 v + k e2 u, with
    a = exp(-T drag), e1 = (1 - a)/drag, e2 = (T - e1)/drag, computed without cancellation."""
    x = T * drag
    a = math.exp(-x)
    if x < 1e-4:  # series of (1 - e^-x)/x and (x - 1 + e^-x)/x^2
        phi1 = 1.0 - x / 2.0 + x * x / 6.0
        phi2 = 0.5 - x / 6.0 + x * x / 24.0
    else:
        phi1 = -math.expm1(-x) / x
        phi2 = (1.0 - phi1) / x
    return a, T * phi1, T * T * phi2


def first_order_axis(T: float, tau: float, k: float) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form ZOH of x' = v, v' = -v/tau + k u: (A 2x2, B 2x1) for sample time T (s)."""
    a, e1, e2 = zoh_coefficients(T, 1.0 / tau)
    A = np.array([[1.0, e1], [0.0, a]])
    B = np.array([[k * e2], [k * e1]])
    return A, B


def first_order_axis_expm(T: float, tau: float, k: float) -> tuple[np.ndarray, np.ndarray]:
    """The same model discretised numerically: expm of the augmented [[Ac, Bc], [0, 0]] T."""
    M = np.zeros((3, 3))
    M[0, 1] = 1.0
    M[1, 1] = -1.0 / tau
    M[1, 2] = k
    E = expm(M * T)
    return E[:2, :2], E[:2, 2:]


def tilt_axis(T: float, tau: float, k: float, tau_tilt: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH of one horizontal axis with the autopilot's tilt lag, state (x m, v m/s, a m/s^2),
    input u (the commanded tilt acceleration, m/s^2): x' = v, v' = a - v/tau,
    a' = (k u - a)/tau_tilt. (A 3x3, B 3x1), by expm of the augmented matrix."""
    M = np.zeros((4, 4))
    M[0, 1] = 1.0
    M[1, 1] = -1.0 / tau
    M[1, 2] = 1.0
    M[2, 2] = -1.0 / tau_tilt
    M[2, 3] = k / tau_tilt
    E = expm(M * T)
    return E[:3, :3], E[:3, 3:]


def translation_model(T: float, tau: float, k: float, course: float,
                      tau_tilt: float = 0.18) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal model, state [x, vx, ax, y, vy, ay] (world ENU), input u_b = (a_fwd,
    a_left) in the body of the sent yaw ``course`` (rad): (F 6x6, B_k 6x2) with
    B_k = B0 (x) R(course) (the time-variant input matrix)."""
    A, B0 = tilt_axis(T, tau, k, tau_tilt)
    F = np.kron(np.eye(2), A)
    # state ordered by axis: rows (x, vx, ax) use R row 0, rows (y, vy, ay) use R row 1
    B = np.kron(rotation(course), B0)
    return F, B


def vertical_model(T: float, tau_z: float, k_z: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertical model, state [z, vz], input the climb-rate command (m/s): vz lags k_z u."""
    return first_order_axis(T, tau_z, k_z / tau_z)


def lead_series(num: tuple[float, ...], den: tuple[float, ...], delay: float = 0.0) -> tuple[float, float]:
    """(a1 s, a2 s^2): the first two terms of the inverse of a unity-gain yaw loop
    Y/C = exp(-delay s) num(s)/den(s) (coefficients in ascending powers of s), as a series
    C/Y = 1 + a1 s + a2 s^2 + ...: a command c + a1 c' + a2 c'' makes the yaw follow a
    course c without the lag a1 (a ramp's) and the second-order one a2 (a turn's onset or
    end), up to the third derivative. a1 is the ramp lag (``yaw_lag``), a2 ``yaw_lag2``."""
    n = list(num) + [0.0] * 3
    d = list(den) + [0.0] * 3
    if n[0] == 0.0 or abs(d[0] / n[0] - 1.0) > 1e-9:
        raise ValueError("lead_series: the loop must have unit gain at s = 0")
    q0 = 1.0
    q1 = (d[1] - n[1] * q0) / n[0]
    q2 = (d[2] - n[1] * q1 - n[2] * q0) / n[0]
    return q1 + delay * q0, q2 + delay * q1 + 0.5 * delay * delay * q0


def cascade_yaw_loop(kp: float, wr: float, zr: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(num, den) of PX4's yaw cascade without rate feed-forward, linear part of the form the
    recording is fitted with (tests/data/autopilot/px4-sih fits.json ``joint_cascade``):
    w_c = Kp (c - y), w'' = wr^2 (w_c - w) - 2 zr wr w', y' = w:
    Y/C = Kp wr^2 / (s^3 + 2 zr wr s^2 + wr^2 s + Kp wr^2)."""
    return (kp * wr * wr,), (kp * wr * wr, wr * wr, 2.0 * zr * wr, 1.0)


def two_stage_yaw_loop(tc: float, wr: float, zr: float, kff: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(num, den) of ArduCopter's two-stage yaw (tests/data/autopilot/FIDELITY.md), linear
    part: the shaped target T/C = 1/(1 + tc s), then y'' = wr^2 (T - y) + 2 zr wr (kff T' - y'):
    Y/C = (wr^2 + 2 zr wr kff s) / ((1 + tc s)(s^2 + 2 zr wr s + wr^2))."""
    w2, b = wr * wr, 2.0 * zr * wr
    return (w2, b * kff), (w2, b + tc * w2, 1.0 + tc * b, tc)


def body_accel_from_attitude(roll: float, pitch: float, g: float = G) -> tuple[float, float]:
    """u_b = (a_fwd, a_left) (m/s^2) of aviation roll/pitch (rad): (-g tan pitch, -g tan roll)."""
    return -g * math.tan(pitch), -g * math.tan(roll)


# ---------------------------------------------------------------------------
# Hover thrust (thrust autopilots)
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class HoverThrust:
    """Online estimate of the normalized collective thrust (0..1) that holds the weight.

    Thrust model: a_z = g (thrust cos(roll) cos(pitch) / hover - 1).
    """

    value: float = 0.5
    tau: float = 2.0  # s, time constant of the estimate

    def thrust_for(self, az: float, tilt_cos: float, g: float = G) -> float:
        """Thrust (0..1) for a vertical acceleration ``az`` (m/s^2, up) at tilt cosine ``tilt_cos``."""
        return min(1.0, max(0.0, self.value * (1.0 + az / g) / max(0.5, tilt_cos)))

    def update(self, thrust: float, tilt_cos: float, az_measured: float, dt: float, g: float = G) -> "HoverThrust":
        """The estimate after ``dt`` (s) of flight at ``thrust`` with measured vertical
        acceleration ``az_measured`` (m/s^2): low-pass towards the implied hover thrust."""
        implied = thrust * tilt_cos / max(0.1, 1.0 + az_measured / g)
        alpha = min(1.0, dt / self.tau)
        return replace(self, value=min(1.0, max(0.05, self.value + alpha * (implied - self.value))))
