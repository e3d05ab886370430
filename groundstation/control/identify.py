"""Identification of the control models from step tests (TECHNICAL_NOTES 6.2).

``groundstation identify LOG`` reads a flight log (:mod:`groundstation.flightlog`): its
``tick`` records of one drone (the pose the controller got, the command it sent) and its
``step`` records (which axis was stepped, when, by how much, for how long). For each
step it takes the window [t - LEAD, t + duration] (the step alone: what follows is the
controller braking through the autopilot's rate limits, not a step response) and fits,
by scipy least squares, the model's response to the commands that were really sent:

* translation (``pitch`` / ``roll`` steps): x' = v, v' = -v/tau + k R(c) u_b with
  u_b = (-g tan pitch, -g tan roll) and c the measured heading, both world axes; fitted
  as 1/tau (so no drag at all is a value, tau = inf, capped at :data:`TAU_MAX`) and k;
* course (``yaw_rate`` steps): c' = w, w' = (k_course u - w)/tau_course, on the
  unwrapped heading;
* vertical (``climb_rate`` steps): z' = vz, vz' = (k_climb u - vz)/tau_climb.

The state at each window's start (position and rate) is fitted with it, so the drone
need not be at rest. The residual is the RMS of measured minus modelled position (m)
or heading (rad). :func:`write_model` puts the fitted values into ``control.toml``.

``groundstation identify --fly URL --log FILE`` first flies the step tests
(:data:`DEFAULT_PLAN`) on a vehicle through MAVLink, holding position between them with
the present controller, the pose from the vehicle's own LOCAL_POSITION_NED/ATTITUDE.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import re
import sys
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
from scipy.optimize import least_squares

from groundstation.control.models import G, body_accel_from_attitude, control_config_from_raw, zoh_coefficients
from groundstation.types import AttitudeCommand

LEAD = 0.3  # s before each step fitted too: the hover there pins the initial rate down
TAU_MAX = 1000.0  # s, the tau written when no drag is measurable
AXES = {"pitch": "translation", "roll": "translation", "yaw_rate": "course", "climb_rate": "vertical"}
#: model -> the two control.toml keys it fits
KEYS = {"translation": ("tau", "k"), "course": ("tau_course", "k_course"), "vertical": ("tau_climb", "k_climb")}


# ---------------------------------------------------------------------------
# Log -> samples (pure)
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Window:
    """One step's response: command times ``tc`` (s) with the inputs ``u`` held from each
    until the next (translation: world (ax, ay) m/s^2; course: rad/s; vertical: m/s), and
    the measurements ``y`` (m or rad; translation: (x, y)) at times ``tm`` (s)."""

    axis: str
    tc: np.ndarray
    u: np.ndarray
    tm: np.ndarray
    y: np.ndarray


def _unwrap(angles: Sequence[float]) -> np.ndarray:
    return np.unwrap(np.asarray(angles, dtype=float))


def drones_in(records: Iterable[Mapping]) -> list[str]:
    """The drones of the log's ``tick`` records, sorted."""
    return sorted({str(r.get("drone")) for r in records if r.get("kind") == "tick"})


def windows(records: Sequence[Mapping], drone: str, g: float = G) -> list[Window]:
    """The step windows of ``drone`` in ``records`` (see the module doc); a ``step`` of an
    unknown axis is a ValueError naming it."""
    from groundstation.flightlog import decode_command, decode_pose

    ticks = sorted((r for r in records if r.get("kind") == "tick" and r.get("drone") == drone),
                   key=lambda r: r["t"])
    t_cmd = np.array([float(r["t"]) for r in ticks])
    cmds: list[AttitudeCommand | None] = [decode_command(r.get("command")) for r in ticks]
    poses = [decode_pose(r.get("pose")) for r in ticks]
    heading, last = [], 0.0  # the measured heading held over ticks without a pose
    for p in poses:
        if p is not None and math.isfinite(p.heading):
            last = p.heading
        heading.append(last)
    out = []
    for s in (r for r in records if r.get("kind") == "step" and r.get("drone") == drone):
        axis = str(s.get("axis"))
        if axis not in AXES:
            raise ValueError(f"step at t = {s.get('t')}: unknown axis {axis!r} (known: {', '.join(AXES)})")
        t0, t1 = float(s["t"]) - LEAD, float(s["t"]) + float(s.get("duration", 0.0))
        idx = [i for i in range(len(ticks)) if t0 <= t_cmd[i] <= t1 and cmds[i] is not None]
        meas = [i for i in idx if poses[i] is not None and all(math.isfinite(v) for v in poses[i].position)]
        if len(idx) < 5 or len(meas) < 5:
            continue
        tc = t_cmd[idx]
        model = AXES[axis]
        if model == "translation":
            u = []
            for i in idx:
                c = cmds[i]
                fwd, left = body_accel_from_attitude(c.roll, c.pitch, g)
                ch, sh = math.cos(heading[i]), math.sin(heading[i])
                u.append((ch * fwd - sh * left, sh * fwd + ch * left))
            y = np.array([poses[i].position[:2] for i in meas])
        elif model == "course":
            u = [cmds[i].yaw_rate for i in idx]
            y = _unwrap([poses[i].heading for i in meas])
        else:
            u = [cmds[i].climb_rate for i in idx]
            y = np.array([poses[i].position[2] for i in meas])
        tm = np.array([poses[i].t for i in meas])
        keep = tm >= tc[0]  # a pose older than the window's first command is before its start
        out.append(Window(axis, tc, np.asarray(u, dtype=float), tm[keep], y[keep]))
    return out


# ---------------------------------------------------------------------------
# The fit (pure)
# ---------------------------------------------------------------------------


def response(drag: float, gain: float, p0: float, v0: float, tc: np.ndarray, u: np.ndarray,
             tm: np.ndarray) -> np.ndarray:
    """Position (m or rad) at times ``tm`` of x' = v, v' = -drag v + gain u from (p0, v0)
    at ``tm[0]``, ``u[j]`` held on [tc[j], tc[j+1]) (exact ZOH, any spacing)."""
    out = np.empty(len(tm))
    p, v, t = p0, v0, float(tm[0])
    j = max(0, int(np.searchsorted(tc, t, side="right")) - 1)
    n = len(tc)
    for m, tmeas in enumerate(tm):
        while j + 1 < n and tc[j + 1] <= tmeas:
            dt = tc[j + 1] - t
            if dt > 0:
                a, e1, e2 = zoh_coefficients(dt, drag)
                p, v = p + e1 * v + gain * e2 * u[j], a * v + gain * e1 * u[j]
            t = tc[j + 1]
            j += 1
        dt = tmeas - t
        if dt > 0:
            a, e1, e2 = zoh_coefficients(dt, drag)
            p, v = p + e1 * v + gain * e2 * u[j], a * v + gain * e1 * u[j]
            t = tmeas
        out[m] = p
    return out


@dataclass(frozen=True)
class Fit:
    """A fitted model: ``tau`` (s), ``k`` (its gain), 1-sigma of each, the residual RMS (m
    or rad) over ``samples`` measurements in ``steps`` windows."""

    model: str
    tau: float
    k: float
    tau_sigma: float
    k_sigma: float
    rms: float
    samples: int
    steps: int

    def values(self) -> dict[str, float]:
        """The control.toml keys of this fit."""
        tau_key, k_key = KEYS[self.model]
        return {tau_key: self.tau, k_key: self.k}

    def describe(self) -> str:
        unit = "rad" if self.model == "course" else "m"
        tau_key, k_key = KEYS[self.model]
        tau = (f"{self.tau:.4g} s (+-{self.tau_sigma:.2g})" if self.tau < TAU_MAX
               else f"{TAU_MAX:g} s (no drag measurable)")
        scale = 1e3 if unit == "m" else math.degrees(1.0)
        runit = "mm" if unit == "m" else "deg"
        return (f"{self.model}: {tau_key} = {tau}, {k_key} = {self.k:.4g} "
                f"(+-{self.k_sigma:.2g}); residual RMS {self.rms * scale:.2f} {runit} over {self.samples} "
                f"samples in {self.steps} steps")


def fit(model: str, wins: Sequence[Window]) -> Fit:
    """Least-squares tau and k of ``model`` ("translation", "course", "vertical") over the
    windows (each with its own free initial position and rate). ValueError if none."""
    wins = [w for w in wins if AXES[w.axis] == model and len(w.tm) >= 3]
    if not wins:
        raise ValueError(f"no {model} step windows with poses")
    dims = 2 if model == "translation" else 1
    # parameters: translation [drag, k], others [tau, k]; then per window and dim (p0, v0)
    init: list[float] = [0.2, 1.0] if model == "translation" else [0.3, 1.0]
    lo: list[float] = [0.0, 0.05] if model == "translation" else [0.005, 0.05]
    hi: list[float] = [50.0, 20.0] if model == "translation" else [10.0, 20.0]
    for w in wins:
        ys = w.y.reshape(len(w.tm), dims)
        for d in range(dims):
            dt = max(1e-3, w.tm[min(3, len(w.tm) - 1)] - w.tm[0])
            init += [float(ys[0, d]), float((ys[min(3, len(w.tm) - 1), d] - ys[0, d]) / dt)]
            lo += [-np.inf, -np.inf]
            hi += [np.inf, np.inf]

    def residuals(x: np.ndarray) -> np.ndarray:
        if model == "translation":
            drag, gain = x[0], x[1]
        else:
            drag, gain = 1.0 / x[0], x[1] / x[0]  # w' = (k u - w)/tau
        out, n = [], 2
        for w in wins:
            ys = w.y.reshape(len(w.tm), dims)
            us = w.u.reshape(len(w.tc), dims)
            for d in range(dims):
                out.append(response(drag, gain, x[n], x[n + 1], w.tc, us[:, d], w.tm) - ys[:, d])
                n += 2
        return np.concatenate(out)

    sol = least_squares(residuals, np.clip(init, lo, hi), bounds=(lo, hi), x_scale="jac")
    r = sol.fun
    dof = max(1, len(r) - len(sol.x))
    try:
        cov = np.linalg.pinv(sol.jac.T @ sol.jac) * float(r @ r) / dof
        sig = np.sqrt(np.clip(np.diag(cov)[:2], 0.0, None))
    except np.linalg.LinAlgError:  # pragma: no cover - a singular Jacobian
        sig = np.array([math.inf, math.inf])
    a, k = float(sol.x[0]), float(sol.x[1])
    if model == "translation":
        tau = min(TAU_MAX, 1.0 / a) if a > 0 else TAU_MAX
        tau_sigma = min(TAU_MAX, sig[0] / (a * a)) if a > 0 else math.inf
    else:
        tau, tau_sigma = a, float(sig[0])
    return Fit(model, tau, k, float(tau_sigma), float(sig[1]), float(math.sqrt(r @ r / len(r))),
               len(r) // dims, len(wins))


def identify(records: Sequence[Mapping], drone: str | None = None, g: float = G) -> dict[str, Fit]:
    """Every model the log has steps for, fitted: {"translation" | "course" | "vertical": Fit}.
    ``drone`` may be None when the log has one. ValueError (a one-line reason) otherwise."""
    names = drones_in(records)
    if drone is None:
        if len(names) != 1:
            raise ValueError("the log has no tick records" if not names else
                             f"the log has drones {', '.join(names)}: pick one with --drone")
        drone = names[0]
    elif drone not in names:
        raise ValueError(f"no tick records of drone {drone!r} (the log has {', '.join(names) or 'none'})")
    wins = windows(records, drone, g)
    if not wins:
        raise ValueError(f"no step records with poses for drone {drone!r} (fly the step tests: --fly URL)")
    return {m: fit(m, wins) for m in KEYS if any(AXES[w.axis] == m for w in wins)}


# ---------------------------------------------------------------------------
# control.toml (pure text in, text out)
# ---------------------------------------------------------------------------


def _toml_number(v: float) -> str:
    return repr(float(f"{v:.4g}"))


def update_toml(text: str, values: Mapping[str, float], where: str = "control.toml") -> str:
    """``text`` with each key of ``values`` set: in place where the file already has it
    (its comment and the other keys kept), else added to the ``[model]`` table (made if
    missing). The result is checked as a control config (ConfigError naming ``where``)."""
    from groundstation.config import ConfigError

    try:
        tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    lines = text.splitlines()
    missing = []
    for key, value in values.items():
        pat = re.compile(rf"^(\s*{re.escape(key)}\s*=\s*)([^#]*?)(\s*)(#.*)?$")
        for i, line in enumerate(lines):
            m = pat.match(line)
            if m:
                old_width = len(m.group(2)) + len(m.group(3))
                new = _toml_number(value)
                pad = " " * max(1, old_width - len(new)) if m.group(4) else ""
                lines[i] = m.group(1) + new + pad + (m.group(4) or "")
                break
        else:
            missing.append(f"{key} = {_toml_number(value)}")
    if missing:
        header = next((i for i, line in enumerate(lines) if re.match(r"^\s*\[model\]", line)), None)
        if header is None:
            lines += (["", "[model]"] if lines else ["[model]"]) + missing
        else:
            end = header + 1
            while end < len(lines) and not re.match(r"^\s*\[", lines[end]):
                end += 1
            while end > header + 1 and not lines[end - 1].strip():
                end -= 1
            lines[end:end] = missing
    out = "\n".join(lines) + "\n"
    try:
        control_config_from_raw(tomllib.loads(out))
    except tomllib.TOMLDecodeError as exc:  # pragma: no cover - our own writing
        raise ConfigError(f"{where}: {exc}") from None
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    return out


def write_model(config_dir: str | Path, values: Mapping[str, float], note: str = "") -> Path:
    """Create or update ``config_dir/control.toml`` with ``values`` (see :func:`update_toml`)."""
    from groundstation.config import ConfigError

    folder = Path(config_dir)
    if not folder.is_dir():
        raise ConfigError(f"--config {folder}: not a folder")
    path = folder / "control.toml"
    text = path.read_text(encoding="utf-8") if path.exists() else (
        f"# Servo control of this vehicle (see the shipped control.toml for every key).\n"
        f"# [model] identified from step tests{': ' + note if note else ''}\n")
    path.write_text(update_toml(text, values, str(path)), encoding="utf-8")
    return path


# ---------------------------------------------------------------------------
# Flying the step tests (the shell)
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class StepTest:
    """One step: ``axis`` (a key of :data:`AXES`) held at ``amplitude`` (rad, rad/s or m/s)
    for ``duration`` s, then ``rest`` s of position hold."""

    axis: str
    amplitude: float
    duration: float
    rest: float


_TILT, _YAW, _CLIMB = math.radians(5.0), math.radians(60.0), 0.5
DEFAULT_PLAN = (
    StepTest("pitch", -_TILT, 1.2, 2.3), StepTest("pitch", _TILT, 1.2, 2.3),
    StepTest("roll", _TILT, 1.2, 2.3), StepTest("roll", -_TILT, 1.2, 2.3),
    StepTest("yaw_rate", _YAW, 1.0, 1.8), StepTest("yaw_rate", -_YAW, 1.0, 1.8),
    StepTest("climb_rate", _CLIMB, 1.2, 1.8), StepTest("climb_rate", -_CLIMB, 1.2, 1.8),
)


def step_override(test: StepTest):
    """The command override of one step test: the stepped control replaced; for a tilt
    step the other tilt is zero (horizontally open loop), the rest stays the controller's."""

    def override(t: float, cmd: AttitudeCommand) -> AttitudeCommand:
        if t > test.duration:
            return cmd
        if test.axis == "pitch":
            return replace(cmd, pitch=test.amplitude, roll=0.0)
        if test.axis == "roll":
            return replace(cmd, roll=test.amplitude, pitch=0.0)
        if test.axis == "yaw_rate":
            return replace(cmd, yaw_rate=test.amplitude)
        return replace(cmd, climb_rate=test.amplitude)

    return override


async def fly_step_tests(url: str, log_path: str | Path, *, config_dir: str | Path | None = None,
                         drone: str = "drone", altitude: float = 2.0,
                         plan: Sequence[StepTest] = DEFAULT_PLAN, slack: float | None = None,
                         out=sys.stdout) -> None:
    """Connect to ``url``, take off ``altitude`` m, fly ``plan`` with the present control
    config holding position between steps, log every tick and step to ``log_path``, land.
    ``slack``: the setpoint watchdog's (None: vehicle.toml's; tests on a loaded machine
    give more)."""
    from drivers.vehicle import Vehicle
    from groundstation.control.flight import ControlLoop, VehiclePoses, hold, take_off
    from groundstation.control.models import load_control_config
    from groundstation.flightlog import FlightLog

    vehicle = await Vehicle.connect(url, config_dir=config_dir, timeout=10.0)
    poses = VehiclePoses(vehicle)
    try:
        thrust = vehicle.dialect.name == "px4" or bool(getattr(vehicle.dialect, "thrust_is_thrust", False))
        cfg = replace(load_control_config(config_dir), thrust_mode=thrust)
        if thrust:  # our own thrust loop closes the vertical: no climb-rate model to identify
            plan = [s for s in plan if s.axis != "climb_rate"]
        clock = vehicle.transport.clock
        with FlightLog(log_path, {"what": "identification step tests", "url": url, "drone": drone,
                                  "autopilot": vehicle.dialect.name}, t=clock()) as log:
            await take_off(vehicle, poses, altitude)
            print(f"took off to {altitude:g} m; flying {len(plan)} step tests", file=out, flush=True)
            loop = ControlLoop(cfg, poses, clock, log=log, drone=drone)
            async with vehicle.attitude_stream(slack=slack) as stream:
                runner = asyncio.ensure_future(loop.run(stream))
                try:
                    await asyncio.sleep(0.1)  # the first ticks hold where the drone is
                    await vehicle.set_mode(vehicle.dialect.attitude_mode)
                    await asyncio.sleep(0.5)
                    position, course = loop.here()
                    home = hold(position, course)
                    await loop.follow(home, 1.0)
                    for test in plan:
                        log.append({"kind": "step", "t": clock(), "drone": drone, "axis": test.axis,
                                    "amplitude": test.amplitude, "duration": test.duration})
                        await loop.follow(home, test.duration + test.rest, override=step_override(test))
                        if loop.fault:
                            raise RuntimeError(f"the setpoint stream stopped: {loop.fault}")
                finally:
                    loop.stop()
                    await runner
            await vehicle.land()
    finally:
        poses.close()
        await vehicle.close()


# ---------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``groundstation identify``."""
    parser.add_argument("log", nargs="?", default=None, metavar="LOG", help="flight log with step tests (JSON lines)")
    parser.add_argument("--drone", default=None, help="whose ticks to fit (default: the log's only drone)")
    parser.add_argument("--config", default=None, metavar="DIR",
                        help="write the fitted [model] into DIR/control.toml (created or updated)")
    parser.add_argument("--fly", default=None, metavar="URL",
                        help="first fly the step tests on this MAVLink vehicle (e.g. tcp:127.0.0.1:5760)")
    parser.add_argument("--log", dest="log_out", default=None, metavar="FILE",
                        help="with --fly: the flight log to write (then fitted)")
    parser.add_argument("--altitude", type=float, default=2.0, help="with --fly: step-test height above takeoff, m")
    parser.add_argument("--slack", type=float, default=None, metavar="PERIODS",
                        help="with --fly: the setpoint watchdog's slack in periods (default vehicle.toml's; "
                             "more on a loaded computer flying a SITL)")


def run(args: argparse.Namespace) -> int:
    """0 when fitted (and written with --config), 2 on bad input, 1 when the flight failed."""
    from groundstation.config import ConfigError
    from groundstation.flightlog import FlightLogError, read_log

    log_path = args.log
    if args.fly:
        if not args.log_out:
            print("error: --fly needs --log FILE (where the step tests are logged)", file=sys.stderr)
            return 2
        if args.slack is not None and args.slack < 0:
            print(f"error: --slack must not be negative, got {args.slack}", file=sys.stderr)
            return 2
        if args.altitude <= 0.3:
            print(f"error: --altitude must be above 0.3 m, got {args.altitude}", file=sys.stderr)
            return 2
        try:
            asyncio.run(fly_step_tests(args.fly, args.log_out, config_dir=args.config, drone=args.drone or "drone",
                                       altitude=args.altitude, slack=args.slack))
        except ConfigError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        except Exception as exc:  # noqa: BLE001 - a failed flight is one line, not a traceback
            print(f"error: step tests on {args.fly} failed: {type(exc).__name__}: {exc}", file=sys.stderr)
            return 1
        log_path = args.log_out
    if log_path is None:
        print("error: give a LOG to fit, or --fly URL --log FILE", file=sys.stderr)
        return 2
    try:
        records = read_log(log_path).records
        fits = identify(records, args.drone if not args.fly else (args.drone or "drone"))
    except (FlightLogError, ValueError) as exc:
        print(f"error: {log_path}: {exc}", file=sys.stderr)
        return 2
    for f in fits.values():
        print(f.describe())
    values: dict[str, Any] = {}
    for f in fits.values():
        values.update(f.values())
    if args.config is None:
        print("not written (no --config DIR)")
        return 0
    try:
        path = write_model(args.config, values, note=f"groundstation identify {log_path}")
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote [model] {', '.join(f'{k} = {_toml_number(v)}' for k, v in values.items())} to {path}")
    return 0
