"""Explicit discrete time-variant state-space models of the drone (TECHNICAL_NOTES 6.2).

Three decoupled models, each ZOH-discretised with sample time ``T`` (s):

* translation, per horizontal world axis, state (position m, velocity m/s), input the
  world "virtual acceleration" u~ = R(c) u_b (m/s^2) where u_b = (a_fwd, a_left) is the
  tilt acceleration in the body (FLU): v' = -v/tau + k u;
* course, state (c rad, omega rad/s), input the yaw-rate command (rad/s):
  c' = omega, omega' = (k_c u - omega)/tau_c;
* vertical, state (z m, vz m/s), input the climb-rate command (m/s), the same lag;
  plus an online hover-thrust estimate for thrust autopilots (:class:`HoverThrust`).

The translation input matrix B_k = B0 (x) R(c_k) rotates with the course: that is the
time-variant part (:func:`translation_model`).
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
    """Everything the servo control needs (SI units, angles in rad). Defaults mirror
    ``config/control.toml``; see :func:`load_control_config`."""

    controller: str = "lqr"  # "lqr" | "pid"
    dt: float = 0.02  # s, control period T
    thrust_mode: bool = False  # also fill AttitudeCommand.thrust (PX4, GUID_OPTIONS bit 3)
    # models: identified on the SITL fake (config/control.toml says how)
    tau: float = 1000.0  # s, velocity response to tilt (1000: no drag measurable)
    k: float = 0.9625  # gain of that response (1 when u_b is the tilt acceleration)
    tau_course: float = 0.02589  # s, yaw-rate lag
    k_course: float = 1.049
    tau_climb: float = 0.1171  # s, climb-rate lag
    k_climb: float = 1.034
    hover_thrust: float = 0.5  # initial hover-thrust estimate (0..1)
    hover_tau: float = 2.0  # s, time constant of the online hover-thrust estimate
    # vehicle limits
    max_tilt: float = math.radians(20.0)  # rad, on roll and on pitch
    max_yaw_rate: float = math.radians(90.0)  # rad/s
    max_climb_rate: float = 1.0  # m/s
    max_speed: float = 2.0  # m/s, the most the position error asks for (the reference's velocity adds)
    # LQR weights (per axis: position/angle error, rate error; input)
    lqr_q_pos: float = 10.0
    lqr_q_vel: float = 1.0
    lqr_r: float = 0.5
    lqr_q_course: float = 10.0
    lqr_q_course_rate: float = 0.1
    lqr_r_course: float = 0.5
    lqr_q_z: float = 10.0
    lqr_q_vz: float = 0.1
    lqr_r_z: float = 1.0
    # estimator (Kalman) noise
    sigma_pos: float = 0.003  # m, mocap position
    sigma_yaw: float = 0.005  # rad, mocap yaw
    accel_noise: float = 1.0  # m/s^2, white-acceleration process noise (1 sigma)
    yaw_accel_noise: float = 2.0  # rad/s^2
    max_age: float = 0.1  # s, a mocap frame older than this is late: predict only
    # cascaded PID (ArduPilot's position controller structure)
    pid_pos_p: float = 1.5  # 1/s, position error -> velocity
    pid_vel_p: float = 3.0  # 1/s, velocity error -> acceleration
    pid_vel_i: float = 0.5  # 1/s^2
    pid_vel_d: float = 0.1  # (1)
    pid_vel_imax: float = 1.0  # m/s^2, integrator limit
    pid_yaw_p: float = 3.0  # 1/s, course error -> yaw rate
    pid_z_p: float = 1.5  # 1/s, altitude error -> climb rate
    g: float = G


def _toml_to_fields(raw: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for table in raw.values():
        if not isinstance(table, Mapping):
            continue
        for key, value in table.items():
            if key.endswith("_deg"):
                out[key[:-4]] = math.radians(float(value))
            else:
                out[key] = value
    return out


def control_config_from_raw(raw: Mapping[str, Any]) -> ControlConfig:
    """A :class:`ControlConfig` from the tables of ``control.toml`` (keys ending ``_deg``
    are degrees, converted to rad). Unknown keys are an error naming the key."""
    from groundstation.config import ConfigError

    known = {f.name: f for f in fields(ControlConfig)}
    values = _toml_to_fields(raw)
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
    cfg = replace(ControlConfig(), **kwargs)
    if cfg.controller not in ("lqr", "pid"):
        raise ConfigError(f"control.toml: controller must be \"lqr\" or \"pid\", not {cfg.controller!r}")
    for name in ("dt", "tau", "k", "tau_course", "k_course", "tau_climb", "k_climb", "max_tilt",
                 "max_yaw_rate", "max_climb_rate", "max_speed"):
        if getattr(cfg, name) <= 0.0:
            raise ConfigError(f"control.toml: {name} must be positive")
    return cfg


def load_control_config(user_dir: str | Path | None = None) -> ControlConfig:
    """The defaults of ``control.toml`` with the user folder's keys on top."""
    from groundstation.config import load_raw

    return control_config_from_raw(load_raw(user_dir).get("control.toml", {}))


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


def translation_model(T: float, tau: float, k: float, course: float) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal model, state [x, vx, y, vy] (world ENU), input u_b = (a_fwd, a_left) in the
    body: (F 4x4, B_k 4x2) with B_k = B0 (x) R(course) (the time-variant input matrix)."""
    A, B0 = first_order_axis(T, tau, k)
    F = np.kron(np.eye(2), A)
    # state ordered by axis: rows (x, vx) use R row 0, rows (y, vy) use R row 1
    B = np.kron(rotation(course), B0)
    return F, B


def course_model(T: float, tau_c: float, k_c: float) -> tuple[np.ndarray, np.ndarray]:
    """Course model, state [c, omega], input the yaw-rate command (rad/s), ZOH-exact:
    omega' = (k_c u - omega)/tau_c, c' = omega (the same structure as one translation axis)."""
    return first_order_axis(T, tau_c, k_c / tau_c)


def vertical_model(T: float, tau_z: float, k_z: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertical model, state [z, vz], input the climb-rate command (m/s): vz lags k_z u."""
    return first_order_axis(T, tau_z, k_z / tau_z)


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
