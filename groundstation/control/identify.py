"""Identification of the control models from step tests (TECHNICAL_NOTES 6.2): the math.

Pure functions of data: responses in, fitted :class:`Fit` values with their 1-sigma and
residual out, and ``control.toml`` text in, text out. The responses come from either

* a **recording** of a real autopilot (``tests/data/autopilot/*``: ``steps.csv`` one row
  per ATTITUDE, ``tests.json`` what each test commanded, :func:`recording_responses`), or
* a **flight log** of ``groundstation identify --fly`` (its ``tick`` and ``step`` records,
  :func:`log_responses`).

The forms fitted are the station's models (groundstation/control/models.py):

* ``tilt`` (tilt steps, measured roll/pitch against the commanded one): first order with
  dead time, ``1 - exp(-(t - L)/tau)`` of the step; ``tilt_delay`` = L, and ``tau_tilt`` =
  L + tau, the FOPDT's t63 (the model lumps the dead time into one lag);
* ``translation`` (tilt steps, the velocity along the step): v' = k g tan(tilt) - v/tau with
  the *measured* tilt as input (output error on the velocity, or on the position when
  only positions are logged); ``tau`` (s, 1/drag) and ``k``;
* ``yaw`` (yaw ramps given only as a quaternion): the measured yaw is the commanded ramp
  delayed by ``yaw_lag`` s;
* ``climb`` (climb-rate steps, ArduPilot): vz' = (k_climb u - vz)/tau_climb;
* ``thrust`` (thrust steps, PX4): vz' = g (T cos(roll) cos(pitch)/hover_thrust - 1) - d vz,
  i.e. K = g/hover_thrust per unit thrust; ``hover_thrust`` (d, the vertical drag, is
  reported, not written).

Each fit is scipy least squares; the 1-sigma of a parameter is from the Jacobian at the
solution, cov = (J^T J)^-1 s^2 with s^2 the residual variance (the residuals of 50 Hz
samples are correlated, so it is a lower bound). :func:`decide` refuses a value whose
1-sigma is larger than itself or whose fit leaves more than :data:`MAX_UNEXPLAINED` of the
response unexplained, saying which and why.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
from scipy.optimize import least_squares

from groundstation.control.models import G

#: a fit whose residual RMS is more than this fraction of the response's RMS is poor
MAX_UNEXPLAINED = 0.3
#: the tilt steps' velocity samples: from this long after the step (s) ...
DRAG_SKIP = 0.1
#: the yaw ramps: the lag is fitted over the ramp's last this many seconds (past the start's transient)
RAMP_TAIL = 0.8
#: before a step the response is fitted over this long too (s): the hover pins its start down
LEAD = 0.3
#: a climb step is fitted until this long after it (s), on the commands the hover loop sent then
CLIMB_AFTER = 1.5
#: autopilot dialect names -> control.toml's per-autopilot table
AUTOPILOTS = ("ardupilot", "px4")


# ---------------------------------------------------------------------------
# Responses (what a fitter gets)
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class TiltStep:
    """One tilt step: the commanded tilt (rad) went from ``before`` to ``after`` at ``t0``
    (s) and was held until ``t1``; ``t``/``tilt`` the measured tilt about the same axis.
    ``tv``/``v`` (m/s) the velocity along the step's acceleration direction and ``u`` the
    tilt acceleration g tan(tilt) (m/s^2) of the *measured* attitude along it, from ``t0``
    to the end of the levelling after it; ``vel_is_position``: ``v`` is a position (m)."""

    name: str
    t0: float
    t1: float
    before: float
    after: float
    t: np.ndarray
    tilt: np.ndarray
    tv: np.ndarray
    v: np.ndarray
    u: np.ndarray
    vel_is_position: bool = False


@dataclass(frozen=True)
class Ramp:
    """One yaw ramp given as an absolute yaw: commanded yaw ``cmd`` (rad, unwrapped) at
    ``tc`` (s, linear in between), measured yaw ``y`` (rad, unwrapped) at ``t``; the ramp
    runs from ``t0`` to ``t1`` at ``rate`` (rad/s)."""

    name: str
    t0: float
    t1: float
    rate: float
    tc: np.ndarray
    cmd: np.ndarray
    t: np.ndarray
    y: np.ndarray


@dataclass(frozen=True)
class VerticalStep:
    """One vertical step: the command ``u`` (climb rate m/s, or normalized thrust times
    cos(roll) cos(pitch)) held from each ``tc`` (s) to the next; the measured vertical
    speed (m/s, up; or the height in m when ``is_position``) ``y`` at ``t``."""

    name: str
    tc: np.ndarray
    u: np.ndarray
    t: np.ndarray
    y: np.ndarray
    is_position: bool = False


@dataclass(frozen=True)
class Responses:
    """Everything one recording or log holds for the fitters; ``autopilot`` its dialect
    ("ardupilot" | "px4"), ``source`` where it came from (for messages)."""

    autopilot: str
    source: str
    tilt: tuple[TiltStep, ...] = ()
    ramps: tuple[Ramp, ...] = ()
    climb: tuple[VerticalStep, ...] = ()
    thrust: tuple[VerticalStep, ...] = ()
    notes: tuple[str, ...] = ()


# ---------------------------------------------------------------------------
# Fits
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Param:
    """One fitted value (SI: s, 1, 0..1) and its 1-sigma; ``write`` False for a value that
    is reported but is no control.toml key."""

    key: str
    value: float
    sigma: float
    unit: str = ""
    write: bool = True


@dataclass(frozen=True)
class Fit:
    """A fitted model: its ``params``, the residual RMS (in ``rms_unit``), the fraction of
    the response it leaves unexplained (residual RMS / RMS of the response about its
    mean), over ``samples`` samples in ``tests`` tests; ``form`` the equation."""

    model: str
    form: str
    params: tuple[Param, ...]
    rms: float
    rms_unit: str
    unexplained: float
    samples: int
    tests: int
    extra: Mapping[str, float] = field(default_factory=dict)

    def describe(self) -> str:
        vals = ", ".join(f"{p.key} = {p.value:.4g}{(' ' + p.unit) if p.unit else ''} (+-{p.sigma:.2g})"
                         for p in self.params)
        return (f"{self.model}: {vals}; residual RMS {self.rms:.3g} {self.rms_unit} "
                f"({100 * self.unexplained:.1f} % unexplained) over {self.samples} samples in {self.tests} tests"
                f"  [{self.form}]")


def _sigmas(sol: Any, nparams: int) -> np.ndarray:
    """1-sigma of the first ``nparams`` of a least_squares solution, from its Jacobian."""
    r = sol.fun
    dof = max(1, len(r) - len(sol.x))
    jtj = sol.jac.T @ sol.jac
    try:
        cov = np.linalg.inv(jtj) * float(r @ r) / dof
    except np.linalg.LinAlgError:
        cov = np.linalg.pinv(jtj) * float(r @ r) / dof
    d = np.diag(cov)[:nparams]
    return np.where(np.isfinite(d) & (d >= 0), np.sqrt(np.abs(d)), math.inf)


def _unexplained(residual: np.ndarray, data: np.ndarray) -> float:
    spread = float(np.sqrt(np.mean((data - np.mean(data)) ** 2))) if len(data) else 0.0
    rms = float(np.sqrt(np.mean(residual ** 2))) if len(residual) else math.inf
    return rms / spread if spread > 0 else math.inf


def fopdt(t: np.ndarray, delay: float, tau: float) -> np.ndarray:
    """Unit step response of a first-order lag ``tau`` (s) behind a dead time ``delay`` (s)."""
    s = np.maximum(0.0, t - delay)
    return -np.expm1(-s / max(tau, 1e-6))


def fit_tilt(steps: Sequence[TiltStep]) -> Fit:
    """The tilt's FOPDT over every step (one delay and lag for all): each step normalized
    by its commanded change from the measured tilt just before; the window is the hold."""
    ts, ys, names = [], [], []
    for s in steps:
        pre = (s.t >= s.t0 - 0.2) & (s.t < s.t0)
        hold = (s.t >= s.t0 - 0.1) & (s.t <= s.t1)
        if pre.sum() < 2 or hold.sum() < 10:
            continue
        start = float(np.mean(s.tilt[pre]))
        if abs(s.after - start) < math.radians(0.5):
            continue
        ts.append(s.t[hold] - s.t0)
        ys.append((s.tilt[hold] - start) / (s.after - start))
        names.append(s.name)
    if not ts:
        raise ValueError("no tilt steps with the tilt measured before and during the hold")
    t, y = np.concatenate(ts), np.concatenate(ys)
    sol = least_squares(lambda x: fopdt(t, x[0], x[1]) - y, [0.05, 0.15], bounds=([0.0, 0.005], [1.0, 2.0]),
                        x_scale=[0.05, 0.1])
    sig = _sigmas(sol, 2)
    delay, tau = (float(v) for v in sol.x)
    cov = _cov(sol)
    t63_sigma = float(math.sqrt(max(0.0, cov[0, 0] + cov[1, 1] + 2 * cov[0, 1])))
    return Fit("tilt", "tilt = before + step (1 - exp(-(t - tilt_delay)/tau)); tau_tilt = tilt_delay + tau",
               (Param("tau_tilt", delay + tau, t63_sigma, "s"), Param("tilt_delay", delay, float(sig[0]), "s")),
               float(np.sqrt(np.mean(sol.fun ** 2))), "of the step", _unexplained(sol.fun, y), len(y), len(ts),
               {"fopdt_tau": tau, "fopdt_tau_sigma": float(sig[1])})


def rate_response(drag: float, gain: float, x0: float, v0: float, tc: np.ndarray, u: np.ndarray,
                  t: np.ndarray, position: bool) -> np.ndarray:
    """x' = v, v' = gain u - drag v from (x0, v0) at ``t[0]`` with ``u[j]`` held on
    [tc[j], tc[j+1]) (exact ZOH, any spacing): v (or x when ``position``) at times ``t``."""
    from groundstation.control.models import zoh_coefficients

    out = np.empty(len(t))
    x, v, now = x0, v0, float(t[0])
    j = max(0, int(np.searchsorted(tc, now, side="right")) - 1)
    n = len(tc)
    for m, tm in enumerate(t):
        while j + 1 < n and tc[j + 1] <= tm:
            dt = tc[j + 1] - now
            if dt > 0:
                a, e1, e2 = zoh_coefficients(dt, drag)
                x, v = x + e1 * v + gain * e2 * u[j], a * v + gain * e1 * u[j]
            now = tc[j + 1]
            j += 1
        dt = tm - now
        if dt > 0:
            a, e1, e2 = zoh_coefficients(dt, drag)
            x, v = x + e1 * v + gain * e2 * u[j], a * v + gain * e1 * u[j]
            now = tm
        out[m] = x if position else v
    return out


def _initial(t: np.ndarray, y: np.ndarray, position: bool) -> list[float]:
    """The free start of a window: (x0, v0) of positions, (v0,) of velocities (from the first 0.1 s)."""
    near = t <= t[0] + 0.1
    if position:
        slope = np.polyfit(t[near], y[near], 1)[0] if near.sum() >= 3 else 0.0
        return [float(y[0]), float(slope)]
    return [float(np.mean(y[near]))]


def _fit_rate_model(windows: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]],
                    x0: Sequence[float], lo: Sequence[float], hi: Sequence[float], to_model):
    """Shared output-error fit of x' = v, v' = gain (u + offset) - drag v over windows
    (tc, u, t, y, position), each with its own free start (see :func:`_initial`);
    ``to_model(params)`` maps the model's parameters to (drag, gain, offset, delay): the
    input acts ``delay`` s after it was sent. (solution, 1-sigma of the model's
    parameters, the data the residual is compared with.)"""
    p = list(x0)
    lo_, hi_ = list(lo), list(hi)
    for tc, u, t, y, pos in windows:
        start = _initial(t, y, pos)
        p += start
        lo_ += [-np.inf] * len(start)
        hi_ += [np.inf] * len(start)
    npar = len(x0)

    def residuals(x: np.ndarray) -> np.ndarray:
        drag, gain, offset, delay = to_model(x[:npar])
        out, n = [], npar
        for tc, u, t, y, pos in windows:
            if pos:
                start, n = (x[n], x[n + 1]), n + 2
            else:
                start, n = (0.0, x[n]), n + 1
            out.append(rate_response(drag, gain, start[0], start[1], tc + delay, u + offset, t, pos) - y)
        return np.concatenate(out)

    sol = least_squares(residuals, np.clip(p, lo_, hi_), bounds=(lo_, hi_), x_scale="jac")
    data = np.concatenate([w[3] - (np.mean(w[3]) if w[4] else 0.0) for w in windows])
    return sol, _sigmas(sol, npar), data


def _cov(sol: Any) -> np.ndarray:
    r = sol.fun
    return np.linalg.pinv(sol.jac.T @ sol.jac) * float(r @ r) / max(1, len(r) - len(sol.x))


def fit_translation(steps: Sequence[TiltStep]) -> Fit:
    """tau and k of v' = k u - v/tau over the tilt steps, u = g tan of the measured tilt
    along the step, from :data:`DRAG_SKIP` after the step to the end of the levelling;
    fitted as the drag 1/tau (so that no drag at all is a value).

    On a measured velocity (a recording) it is the equation error, the velocity's central
    difference regressed on (u, -v) (linear least squares: the Jacobian is that design
    matrix), as the recordings' READMEs did; on positions alone (a flight log's poses, where
    a second difference would be noise) the output error of the integrated model."""
    if steps and not steps[0].vel_is_position:
        rows, target = [], []
        for s in steps:
            t, v, u = s.tv, s.v, s.u
            if len(t) < 12:
                continue
            dt = t[2:] - t[:-2]
            ok = (t[1:-1] >= s.t0 + DRAG_SKIP) & (dt > 0)
            rows.append(np.c_[u[1:-1][ok], -v[1:-1][ok]])
            target.append(((v[2:] - v[:-2])[ok] / dt[ok]))
        if not rows:
            raise ValueError("no tilt steps with velocity and attitude samples")
        A, b = np.vstack(rows), np.concatenate(target)
        x, *_ = np.linalg.lstsq(A, b, rcond=None)
        r = b - A @ x
        cov = np.linalg.pinv(A.T @ A) * float(r @ r) / max(1, len(b) - 2)
        k, drag = float(x[0]), float(x[1])
        sig = np.sqrt(np.abs(np.diag(cov)))
        rms, unit, unexplained, samples, tests = float(np.sqrt(np.mean(r ** 2))), "m/s^2", _unexplained(r, b), len(b), len(rows)
        k_sigma, drag_sigma = float(sig[0]), float(sig[1])
    else:
        wins = []
        for s in steps:
            keep = s.tv >= s.t0 + DRAG_SKIP
            if keep.sum() < 10:
                continue
            t = s.tv[keep]
            wins.append((t, s.u[keep], t, s.v[keep], True))
        if not wins:
            raise ValueError("no tilt steps with position and attitude samples")
        sol, sig, data = _fit_rate_model(wins, [0.3, 1.0], [0.0, 0.05], [20.0, 5.0],
                                         lambda x: (x[0], x[1], 0.0, 0.0))
        drag, k = float(sol.x[0]), float(sol.x[1])
        drag_sigma, k_sigma = float(sig[0]), float(sig[1])
        rms, unit, unexplained = float(np.sqrt(np.mean(sol.fun ** 2))), "m", _unexplained(sol.fun, data)
        samples, tests = len(sol.fun), len(wins)
    tau = 1.0 / drag if drag > 0 else math.inf
    tau_sigma = drag_sigma / drag ** 2 if drag > 0 else math.inf
    return Fit("translation", "v' = k g tan(tilt) - v/tau (measured tilt along the step)",
               (Param("tau", tau, tau_sigma, "s"), Param("k", k, k_sigma)),
               rms, unit, unexplained, samples, tests, {"drag": drag, "drag_sigma": drag_sigma})


def fit_yaw_lag(ramps: Sequence[Ramp]) -> Fit:
    """``yaw_lag`` (s): the measured yaw over each ramp's last :data:`RAMP_TAIL` s is the
    commanded yaw ``yaw_lag`` earlier (one lag for all ramps)."""
    wins = []
    for r in ramps:
        keep = (r.t >= max(r.t0 + 0.5, r.t1 - RAMP_TAIL)) & (r.t <= r.t1)
        if keep.sum() < 5 or len(r.tc) < 2:
            continue
        wins.append((r, r.t[keep], r.y[keep]))
    if not wins:
        raise ValueError("no yaw ramps with the yaw measured during them")

    def residuals(x: np.ndarray) -> np.ndarray:
        return np.concatenate([np.interp(t - x[0], r.tc, r.cmd) - y for r, t, y in wins])

    sol = least_squares(residuals, [0.2], bounds=([-1.0], [3.0]))
    sig = _sigmas(sol, 1)
    data = np.concatenate([y - np.interp(t, r.tc, r.cmd) for r, t, y in wins])  # the lag as an angle
    return Fit("yaw", "yaw(t) = commanded yaw(t - yaw_lag) on a quaternion ramp",
               (Param("yaw_lag", float(sol.x[0]), float(sig[0]), "s"),),
               math.degrees(float(np.sqrt(np.mean(sol.fun ** 2)))), "deg",
               _unexplained(sol.fun, data) if np.std(data) > 0 else 0.0, len(sol.fun), len(wins),
               {"lag_deg_per_ramp": float(np.mean([math.degrees(abs(r.rate)) for r, _, _ in wins]))})


def fit_climb(steps: Sequence[VerticalStep]) -> Fit:
    """tau_climb and k_climb of vz' = (k_climb u - vz)/tau_climb over the climb-rate steps.
    The autopilot answers a climb-rate step after a dead time L (~0.15 s, its vertical
    jerk and acceleration limits): the fit is the first-order lag tau behind L, and
    ``tau_climb`` = L + tau, the t63 the station's delay-free model lumps it into (as for
    the tilt)."""
    wins = [(s.tc, s.u, s.t, s.y, s.is_position) for s in steps if len(s.t) >= 10]
    if not wins:
        raise ValueError("no climb-rate steps with the vertical speed measured")
    sol, sig, data = _fit_rate_model(wins, [0.3, 1.0, 0.1], [0.005, 0.05, 0.0], [5.0, 5.0, 1.0],
                                     lambda x: (1.0 / x[0], x[1] / x[0], 0.0, x[2]))
    cov = _cov(sol)
    tau, k, delay = (float(v) for v in sol.x[:3])
    t63_sigma = float(math.sqrt(max(0.0, cov[0, 0] + cov[2, 2] + 2 * cov[0, 2])))
    return Fit("climb", "vz' = (k_climb u(t - L) - vz)/tau; tau_climb = L + tau",
               (Param("tau_climb", tau + delay, t63_sigma, "s"), Param("k_climb", k, float(sig[1])),
                Param("climb_delay", delay, float(sig[2]), "s", write=False)),
               float(np.sqrt(np.mean(sol.fun ** 2))), "m" if wins[0][4] else "m/s", _unexplained(sol.fun, data),
               len(sol.fun), len(wins), {"lag_tau": tau, "lag_tau_sigma": float(sig[0])})


def fit_thrust(steps: Sequence[VerticalStep], g: float = G) -> Fit:
    """hover_thrust (and the vertical drag d, 1/s) of vz' = g (T c / hover_thrust - 1) - d vz
    over the thrust steps (u = T c: the thrust times cos(roll) cos(pitch)); K = g/hover_thrust
    is the acceleration per unit thrust."""
    wins = [(s.tc, s.u, s.t, s.y, s.is_position) for s in steps if len(s.t) >= 10]
    if not wins:
        raise ValueError("no thrust steps with the vertical speed measured")
    # g (u/h - 1) = (g/h)(u - h): the gain g/h on the input offset by -h
    sol, sig, data = _fit_rate_model(wins, [0.5, 0.5], [0.05, 0.0], [1.0, 20.0],
                                     lambda x: (x[1], g / x[0], -x[0], 0.0))
    h = float(sol.x[0])
    return Fit("thrust", "vz' = g (T cos(roll) cos(pitch) / hover_thrust - 1) - d vz",
               (Param("hover_thrust", h, float(sig[0])),
                Param("vertical_drag", float(sol.x[1]), float(sig[1]), "1/s", write=False)),
               float(np.sqrt(np.mean(sol.fun ** 2))), "m" if wins[0][4] else "m/s", _unexplained(sol.fun, data),
               len(sol.fun), len(wins), {"K": g / h, "K_sigma": g * float(sig[0]) / h ** 2})


def fit_all(resp: Responses, g: float = G) -> dict[str, Fit]:
    """Every model ``resp`` has tests for: {"tilt", "translation", "yaw", "climb", "thrust": Fit}."""
    out: dict[str, Fit] = {}
    if resp.tilt:
        out["tilt"] = fit_tilt(resp.tilt)
        out["translation"] = fit_translation(resp.tilt)
    if resp.ramps:
        out["yaw"] = fit_yaw_lag(resp.ramps)
    if resp.climb:
        out["climb"] = fit_climb(resp.climb)
    if resp.thrust:
        out["thrust"] = fit_thrust(resp.thrust, g)
    if not out:
        raise ValueError(f"{resp.source}: no tilt steps, yaw ramps, climb or thrust steps to fit")
    return out


@dataclass(frozen=True)
class Decision:
    """What to write (``values``: control.toml key -> value) and what was refused and why."""

    values: dict[str, float]
    refused: dict[str, str]


def decide(fits: Mapping[str, Fit], max_unexplained: float = MAX_UNEXPLAINED) -> Decision:
    """Accept each writable value unless its 1-sigma exceeds its magnitude (the data do not
    determine it) or its fit leaves more than ``max_unexplained`` of the response
    unexplained (the model's form does not describe the vehicle).

    The values of one fit are written or refused together: a gain fitted jointly with a
    time constant the data do not determine is the other half of the same guess (a PX4
    SIH flight refused tau and still wrote k = 0.41 against the shipped 0.98)."""
    values, refused = {}, {}
    for f in fits.values():
        mine: dict[str, float] = {}
        bad: dict[str, str] = {}
        for p in f.params:
            if not p.write:
                continue
            if not math.isfinite(p.value) or not math.isfinite(p.sigma) or p.sigma > abs(p.value):
                bad[p.key] = (f"1-sigma {p.sigma:.3g} is larger than the value {p.value:.3g} "
                              f"({f.model} fit: the steps do not determine it)")
            elif f.unexplained > max_unexplained:
                bad[p.key] = (f"the {f.model} fit leaves {100 * f.unexplained:.0f} % of the response "
                              f"unexplained (more than {100 * max_unexplained:.0f} %: the form does not fit)")
            else:
                mine[p.key] = p.value
        if bad:
            why = ", ".join(bad) + (" which is refused" if len(bad) == 1 else " which are refused")
            for key in mine:
                bad[key] = f"fitted together with {why} (the {f.model} fit)"
            refused.update(bad)
        else:
            values.update(mine)
    return Decision(values, refused)


# ---------------------------------------------------------------------------
# A recording of a real autopilot -> Responses (pure: parsed rows and tests in)
# ---------------------------------------------------------------------------


def _cell(row: Mapping[str, str], key: str, where: str) -> float | None:
    """The number in ``row[key]`` (None when empty); ValueError naming ``where`` and the key."""
    text = row.get(key)
    if text is None or text == "":
        return None
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"{where}: {key}: not a number: {text!r}") from None


def _test_value(test: Mapping[str, Any], key: str, where: str) -> Any:
    commanded = test.get("commanded") or {}
    if key in test:
        value = test[key]
    elif key in commanded:
        value = commanded[key]
    else:
        raise ValueError(f"{where}: test {test.get('name')!r}: no {key!r}")
    return value


def _test_number(test: Mapping[str, Any], key: str, where: str) -> float:
    value = _test_value(test, key, where)
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: test {test.get('name')!r}: {key} must be a number, not {value!r}") from None
    if not math.isfinite(out):
        raise ValueError(f"{where}: test {test.get('name')!r}: {key} must be finite, not {value!r}")
    return out


def detect_autopilot(rows: Sequence[Mapping[str, str]], tests: Sequence[Mapping[str, Any]]) -> str:
    """"px4" or "ardupilot" from what the recording did: PX4 is flown in OFFBOARD with
    thrust steps, ArduPilot in GUIDED(_NOGPS) with climb-rate steps. ValueError if neither."""
    kinds = {str(t.get("kind")) for t in tests}
    modes = {r.get("mode", "") for r in rows}
    if "thrust_step" in kinds or "OFFBOARD" in modes:
        return "px4"
    if "climb_step" in kinds or modes & {"GUIDED_NOGPS", "GUIDED"}:
        return "ardupilot"
    raise ValueError("cannot tell the autopilot (no OFFBOARD/GUIDED mode, no thrust or climb steps): "
                     "give --autopilot ardupilot|px4")


def _horizontal_accel(roll: float, pitch: float, yaw: float, g: float) -> tuple[float, float]:
    """(north, east) acceleration (m/s^2) of an attitude (rad, NED/FRD Euler ZYX) whose
    thrust holds the weight: -g (z_body horizontal)/(z_body vertical)."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    zn, ze, zd = cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr
    return -g * zn / zd, -g * ze / zd


def climb_from_thrust(thrust: float, speed_up: float, speed_dn: float) -> float:
    """ArduCopter GUIDED's climb rate (m/s, up) of a SET_ATTITUDE_TARGET thrust (0..1, GUID_OPTIONS
    0): 0.5 is zero climb, 1 is WPNAV_SPEED_UP and 0 is -WPNAV_SPEED_DN (cm/s)."""
    if thrust >= 0.5:
        return (thrust - 0.5) * 2.0 * speed_up / 100.0
    return (thrust - 0.5) * 2.0 * speed_dn / 100.0


def recording_responses(rows: Sequence[Mapping[str, str]], tests: Sequence[Mapping[str, Any]],
                        autopilot: str | None = None, source: str = "recording", g: float = G,
                        params: Mapping[str, Any] | None = None) -> Responses:
    """The fitters' responses of a recording (``steps.csv`` rows as strings by column,
    ``tests.json``'s ``tests``), see tests/data/autopilot/*/README.md. Everything on the
    autopilot's clock (``t_boot``: the dynamics run on it, and a SITL's may run slower than
    real time); a command's host send time is mapped onto it through the smallest telemetry
    latency seen in the 0.9 s around the test's start. Where the rows carry a simulator's
    truth (``gt_*``), velocity and tilt for the translation and the thrust are the truth;
    the tilt lag and the yaw are the autopilot's estimate (what its attitude loop tracks).
    ``params`` (``params.json``'s ``named``): with WPNAV_SPEED_UP/DN the climb steps are
    fitted on every climb rate sent (the hover loop's too) until :data:`CLIMB_AFTER` s past
    the step, else on the step alone."""
    if not rows:
        raise ValueError(f"{source}: steps.csv has no rows")
    ap = autopilot or detect_autopilot(rows, tests)
    if ap not in AUTOPILOTS:
        raise ValueError(f"{source}: unknown autopilot {ap!r} (known: {', '.join(AUTOPILOTS)})")
    truth = "gt_vx" in rows[0]

    def where(i: int) -> str:
        return f"{source} steps.csv line {i + 2}"

    n = len(rows)
    t_host = np.empty(n)
    t_boot = np.empty(n)
    for i, r in enumerate(rows):
        th, tb = _cell(r, "t", where(i)), _cell(r, "t_boot", where(i))
        if th is None or tb is None:
            raise ValueError(f"{where(i)}: t and t_boot must be given")
        t_host[i], t_boot[i] = th, tb
    if np.any(np.diff(t_boot) < 0):
        i = int(np.argmax(np.diff(t_boot) < 0)) + 1
        raise ValueError(f"{where(i)}: t_boot goes back in time")
    slope = float(np.polyfit(t_boot - t_boot[0], t_host, 1)[0]) if n > 10 else 1.0  # host s per autopilot s

    def column(key: str) -> np.ndarray:
        out = np.full(n, np.nan)
        for i, r in enumerate(rows):
            v = _cell(r, key, where(i))
            if v is not None:
                out[i] = v
        return out

    rad = math.radians
    cmd_thrust = column("cmd_thrust")
    climb_speeds = None
    if params is not None and params.get("WPNAV_SPEED_UP") and params.get("WPNAV_SPEED_DN"):
        climb_speeds = (float(params["WPNAV_SPEED_UP"]), float(params["WPNAV_SPEED_DN"]))
    roll, pitch, yaw = (np.radians(column(k)) for k in ("roll_deg", "pitch_deg", "yaw_deg"))
    if truth:
        vx, vy, vz = column("gt_vx"), column("gt_vy"), column("gt_vz")
        troll, tpitch, tyaw = (np.radians(column(k)) for k in ("gt_roll_deg", "gt_pitch_deg", "gt_yaw_deg"))
    else:
        vx, vy, vz = column("vx"), column("vy"), column("vz")
        troll, tpitch, tyaw = roll, pitch, yaw

    def to_boot(test: Mapping[str, Any], t: float) -> float:
        near = np.abs(t_host - t) <= 0.45
        if not near.any():
            raise ValueError(f"{source}: test {test.get('name')!r}: no telemetry within 0.45 s of t = {t:g}")
        off = float(np.min(t_host[near] - slope * (t_boot[near] - t_boot[0])))
        return (t - off) / slope + t_boot[0]

    tilt, ramps, climb, thrust, notes = [], [], [], [], []
    for test in tests:
        kind, name = str(test.get("kind")), str(test.get("name"))
        if test.get("completed") is False:
            notes.append(f"{name}: not completed, left out")
            continue
        if kind == "tilt_step":
            axis = str(_test_value(test, "axis", source))
            if axis not in ("roll", "pitch"):
                raise ValueError(f"{source}: test {name!r}: axis must be roll or pitch, not {axis!r}")
            ts, te = _test_number(test, "t_start", source), _test_number(test, "t_end", source)
            t0, t_end = to_boot(test, ts), to_boot(test, te)
            t1 = t0 + _test_number(test, "hold_s", source) / slope
            psi = rad(_test_number(test, "yaw_deg", source))
            d = (-math.sin(psi), math.cos(psi)) if axis == "roll" else (math.cos(psi), math.sin(psi))
            win = (t_boot >= t0 - 0.5) & (t_boot <= t_end)
            meas = (roll if axis == "roll" else pitch)
            ok = win & np.isfinite(meas)
            vel = win & np.isfinite(vx) & np.isfinite(vy) & np.isfinite(troll) & np.isfinite(tpitch) & np.isfinite(tyaw)
            vel &= t_boot >= t0
            idx = np.flatnonzero(vel)
            u = np.empty(len(idx))
            for j, i in enumerate(idx):
                an, ae = _horizontal_accel(troll[i], tpitch[i], tyaw[i], g)
                u[j] = an * d[0] + ae * d[1]
            v = vx[idx] * d[0] + vy[idx] * d[1]
            tilt.append(TiltStep(name, t0, t1, 0.0, rad(_test_number(test, "angle_deg", source)),
                                 t_boot[ok], meas[ok], t_boot[idx], v, u))
        elif kind == "yaw_rate" and _test_value(test, "variant", source) == "ramp":
            ts = _test_number(test, "t_start", source)
            rate = rad(_test_number(test, "yaw_rate_dps", source))
            dur = _test_number(test, "duration_s", source)
            y0 = rad(_test_number(test, "yaw_from_deg", source))
            t0 = to_boot(test, ts)
            t1 = t0 + dur / slope
            tc = np.array([t0 - 5.0, t0, t1, t1 + 5.0])
            cmd = np.array([y0, y0, y0 + rate * dur, y0 + rate * dur])
            win = (t_boot >= t0 - 0.5) & (t_boot <= t1 + 0.5) & np.isfinite(yaw)
            y = np.unwrap(yaw[win])
            if len(y):
                y += 2 * math.pi * round((y0 - y[0]) / (2 * math.pi))
            ramps.append(Ramp(name, t0, t1, rate * slope, tc, cmd, t_boot[win], y))
        elif kind == "climb_step":
            ts = _test_number(test, "t_start", source)
            step = _test_number(test, "climb_rate_mps", source)
            t0 = to_boot(test, ts)
            t1 = t0 + _test_number(test, "duration_s", source) / slope
            speeds = climb_speeds
            if speeds is None:  # no mapping: the step alone, zero climb before it
                tc, u, t_last = np.array([t0 - LEAD - 1.0, t0]), np.array([0.0, step]), t1
            else:  # every command sent, through the hover loop's recovery after the step
                t_last = t1 + CLIMB_AFTER
                sent = (t_boot >= t0 - LEAD - 0.5) & (t_boot <= t_last) & np.isfinite(cmd_thrust)
                tc = np.array([to_boot(test, th) for th in t_host[sent]]) if sent.any() else np.array([t0])
                u = np.array([climb_from_thrust(th, *speeds) for th in cmd_thrust[sent]]) if sent.any() else np.array([step])
            win = (t_boot >= t0 - LEAD) & (t_boot <= t_last) & np.isfinite(vz)
            climb.append(VerticalStep(name, tc, u, t_boot[win], -vz[win]))
        elif kind == "thrust_step":
            ts = _test_number(test, "t_start", source)
            hover, level = _test_number(test, "thrust_hover", source), _test_number(test, "thrust", source)
            t0 = to_boot(test, ts)
            t1 = t0 + _test_number(test, "duration_s", source) / slope
            win = (t_boot >= t0 - LEAD) & (t_boot <= t1) & np.isfinite(vz) & np.isfinite(troll) & np.isfinite(tpitch)
            c = float(np.mean(np.cos(troll[win]) * np.cos(tpitch[win]))) if win.any() else 1.0
            thrust.append(VerticalStep(name, np.array([t0 - LEAD - 1.0, t0]), np.array([hover * c, level * c]),
                                       t_boot[win], -vz[win]))
    src = f"{source} ({'simulator truth' if truth else 'autopilot estimate'} for velocity)"
    return Responses(ap, src, tuple(tilt), tuple(ramps), tuple(climb), tuple(thrust), tuple(notes))


# ---------------------------------------------------------------------------
# control.toml (pure: text in, text out)
# ---------------------------------------------------------------------------


def toml_number(v: float) -> str:
    """``v`` to 4 significant digits, as TOML."""
    return repr(float(f"{v:.4g}"))


def _table_range(lines: Sequence[str], table: str) -> tuple[int, int] | None:
    """(header line, end) of ``[table]`` in ``lines`` (end: the next table's header or EOF)."""
    head = next((i for i, line in enumerate(lines) if re.match(rf"^\s*\[{re.escape(table)}\]\s*(#.*)?$", line)), None)
    if head is None:
        return None
    end = head + 1
    while end < len(lines) and not re.match(r"^\s*\[", lines[end]):
        end += 1
    return head, end


def update_toml(text: str, values: Mapping[str, float], where: str = "control.toml", table: str = "model",
                comment: Sequence[str] = ()) -> str:
    """``text`` with each key of ``values`` set in ``[table]`` ("model", or an autopilot's
    "ardupilot" / "px4"): in place where that table already has it (its comment and the
    other keys kept), else added at the table's end; the table is made (after ``comment``
    lines, "# " prepended) if missing. Only that table is touched. The result is checked as
    a control config (ConfigError naming ``where``)."""
    from groundstation.config import ConfigError
    from groundstation.control.models import control_config_from_raw

    try:
        tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    lines = text.splitlines()
    span = _table_range(lines, table)
    if span is None:
        while lines and not lines[-1].strip():
            lines.pop()
        lines += ([""] if lines else []) + [f"# {c}" if c else "#" for c in comment] + [f"[{table}]"]
        span = (len(lines) - 1, len(lines))
    head, end = span
    missing = []
    for key, value in values.items():
        pat = re.compile(rf"^(\s*{re.escape(key)}\s*=\s*)([^#]*?)(\s*)(#.*)?$")
        for i in range(head + 1, end):
            m = pat.match(lines[i])
            if m:
                old_width = len(m.group(2)) + len(m.group(3))
                new = toml_number(value)
                pad = " " * max(1, old_width - len(new)) if m.group(4) else ""
                lines[i] = m.group(1) + new + pad + (m.group(4) or "")
                break
        else:
            missing.append(f"{key} = {toml_number(value)}")
    if missing:
        at = end
        while at > head + 1 and not lines[at - 1].strip():
            at -= 1
        lines[at:at] = missing
    out = "\n".join(lines) + "\n"
    try:
        raw = tomllib.loads(out)
        control_config_from_raw(raw, table) if table in AUTOPILOTS else control_config_from_raw(raw)
    except tomllib.TOMLDecodeError as exc:  # pragma: no cover - our own writing
        raise ConfigError(f"{where}: {exc}") from None
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    return out


# ---------------------------------------------------------------------------
# A flight log of `identify --fly` -> Responses (pure: its records in)
# ---------------------------------------------------------------------------

#: the ``axis`` of a ``step`` record -> what it tests
STEP_AXES = ("roll", "pitch", "yaw_ramp", "climb_rate", "thrust")


def drones_in(records: Iterable[Mapping]) -> list[str]:
    """The drones of the log's ``tick`` records, sorted."""
    return sorted({str(r.get("drone")) for r in records if r.get("kind") == "tick"})


def log_responses(records: Sequence[Mapping], drone: str | None = None, source: str = "log",
                  g: float = G) -> Responses:
    """The fitters' responses of a flight log's ``tick`` records (the pose the controller
    got, the command sent) and ``step`` records (``axis`` one of :data:`STEP_AXES`, ``t``,
    ``amplitude`` rad, rad/s, m/s or normalized thrust, ``duration`` s, ``level`` s of
    levelling after a tilt step; the log header's ``autopilot``). Positions only: the
    translation and the climb are fitted on them (output error). ``drone`` may be None
    when the log has one; ValueError (one line) otherwise."""
    from groundstation import frames
    from groundstation.flightlog import decode_command, decode_pose

    names = drones_in(records)
    if drone is None:
        if len(names) != 1:
            raise ValueError("the log has no tick records" if not names else
                             f"the log has drones {', '.join(names)}: pick one with --drone")
        drone = names[0]
    elif drone not in names:
        raise ValueError(f"no tick records of drone {drone!r} (the log has {', '.join(names) or 'none'})")
    header = next((r for r in records if r.get("kind") == "header"), {})
    ap = str(header.get("autopilot") or dict(header.get("meta") or {}).get("autopilot") or "ardupilot")
    if ap not in AUTOPILOTS:
        ap = "ardupilot"
    ticks = sorted((r for r in records if r.get("kind") == "tick" and r.get("drone") == drone), key=lambda r: r["t"])
    tc = np.array([float(r["t"]) for r in ticks])
    cmds = [decode_command(r.get("command")) for r in ticks]
    poses = [decode_pose(r.get("pose")) for r in ticks]
    good = [i for i, p in enumerate(poses) if p is not None and all(math.isfinite(v) for v in p.position)
            and all(math.isfinite(v) for v in p.orientation)]
    tm = np.array([poses[i].t for i in good])
    pos = np.array([poses[i].position for i in good]).reshape(-1, 3)
    att = np.array([frames.euler_from_q(frames.q_enu_flu_to_ned_frd(poses[i].orientation)) for i in good]).reshape(-1, 3)
    heading = np.unwrap(np.array([poses[i].heading for i in good])) if good else np.zeros(0)
    tilt, ramps, climb, thrust = [], [], [], []
    steps = [r for r in records if r.get("kind") == "step" and r.get("drone") == drone]
    if not steps:
        raise ValueError(f"no step records for drone {drone!r} (fly the step tests: --fly URL)")
    for k, s in enumerate(steps):
        axis = str(s.get("axis"))
        if axis not in STEP_AXES:
            raise ValueError(f"step at t = {s.get('t')}: unknown axis {axis!r} (known: {', '.join(STEP_AXES)})")
        try:
            t0, amp, dur = float(s["t"]), float(s["amplitude"]), float(s["duration"])
            level = float(s.get("level", 0.5))
        except (KeyError, TypeError, ValueError):
            raise ValueError(f"step at t = {s.get('t')}: needs numbers t, amplitude, duration") from None
        name = f"{axis} {amp:+.3g} at {t0:.2f} s"
        sent = [i for i in range(len(ticks)) if t0 - 1.0 <= tc[i] <= t0 + dur + level + CLIMB_AFTER and cmds[i] is not None]
        if axis in ("roll", "pitch"):
            yaws = [cmds[i].yaw for i in sent if t0 <= tc[i] <= t0 + dur and cmds[i].yaw is not None]
            c = float(np.median(yaws)) if yaws else float(np.interp(t0, tm, heading)) if len(tm) else 0.0
            d = (math.sin(c), -math.cos(c)) if axis == "roll" else (math.cos(c), math.sin(c))  # ENU
            win = (tm >= t0 - 0.5) & (tm <= t0 + dur + level)
            meas = att[win, 0] if axis == "roll" else att[win, 1]
            vel = win & (tm >= t0)
            u = np.array([sum(a * b for a, b in zip(_enu(_horizontal_accel(*att[i], g)), d)) for i in np.flatnonzero(vel)])
            along = pos[vel, :2] @ np.array(d) if vel.any() else np.zeros(0)
            tilt.append(TiltStep(name, t0, t0 + dur, 0.0, amp, tm[win], meas, tm[vel], along, u, vel_is_position=True))
        elif axis == "yaw_ramp":
            cy = [(tc[i], cmds[i].yaw) for i in sent if cmds[i].yaw is not None]
            if len(cy) < 2:
                continue
            tcy = np.array([a for a, _ in cy])
            cmd = np.unwrap(np.array([b for _, b in cy]))
            win = (tm >= t0 - 0.5) & (tm <= t0 + dur + 0.5)
            y = heading[win]
            if len(y):
                y = y + 2 * math.pi * round((float(np.interp(t0, tcy, cmd)) - y[0]) / (2 * math.pi))
            ramps.append(Ramp(name, t0, t0 + dur, amp, tcy, cmd, tm[win], y))
        else:
            win = (tm >= t0 - LEAD) & (tm <= t0 + dur + (CLIMB_AFTER if axis == "climb_rate" else 0.0))
            if axis == "climb_rate":
                tcs = np.array([tc[i] for i in sent])
                u = np.array([cmds[i].climb_rate for i in sent])
            else:
                tcs = np.array([tc[i] for i in sent if cmds[i].thrust is not None])
                cosines = np.cos(att[:, 0]) * np.cos(att[:, 1]) if len(att) else np.ones(0)
                u = np.array([cmds[i].thrust * (float(np.interp(tc[i], tm, cosines)) if len(tm) else 1.0)
                              for i in sent if cmds[i].thrust is not None])
            if len(tcs) < 2:
                continue
            target = climb if axis == "climb_rate" else thrust
            target.append(VerticalStep(name, tcs, u, tm[win], pos[win, 2], is_position=True))
    return Responses(ap, source, tuple(tilt), tuple(ramps), tuple(climb), tuple(thrust))


def _enu(ne: tuple[float, float]) -> tuple[float, float]:
    """(north, east) -> (east, north)."""
    return ne[1], ne[0]
