"""Identification of the control models (groundstation/control/identify.py).

The fitter against synthetic step responses with known tau/k (integrated finely, apart
from the ZOH the fitter uses, with mocap noise, latency and tick jitter); control.toml
written keeping what the user had; the command's errors; and the step tests flown again
on the SITL fake (its own process) landing on the committed [model] (~40 s).
"""

from __future__ import annotations

import math
import random
import socket
import subprocess
import sys

import pytest

from groundstation.config import ConfigError
from groundstation.control.identify import TAU_MAX, identify, update_toml, write_model
from groundstation.control.models import ControlConfig, G, load_control_config
from groundstation.flightlog import FlightLog, encode_command, encode_pose, read_log
from groundstation.types import AttitudeCommand, Pose


def synthetic_log(path, *, tau=0.8, k=0.9, tau_c=0.2, k_c=1.1, tau_z=0.3, k_z=0.95, heading0=0.7,
                  noise=0.003, yaw_noise=0.005, seed=1, drone="d1") -> None:
    """Step tests on a model with these parameters, integrated at 10 kHz (not the fitter's
    ZOH), logged at 50 Hz +-3 ms; each tick's pose was sampled 0-10 ms before it, noisy."""
    rng = random.Random(seed)
    x, v = [1.0, -2.0, 1.5], [0.02, -0.01, 0.0]  # m, m/s
    c, w = heading0, 0.0  # rad, rad/s
    steps = [("pitch", -math.radians(5)), ("pitch", math.radians(5)), ("roll", math.radians(5)),
             ("roll", -math.radians(4)), ("yaw_rate", math.radians(60)), ("yaw_rate", -math.radians(45)),
             ("climb_rate", 0.5), ("climb_rate", -0.4)]
    schedule = [(0.5 + 3.0 * i, 1.7 + 3.0 * i, axis, amp) for i, (axis, amp) in enumerate(steps)]
    end = 0.5 + 3.0 * len(steps)

    def sample(t):
        return Pose.from_heading(t, tuple(xi + rng.gauss(0, noise) for xi in x), c + rng.gauss(0, yaw_noise))

    with FlightLog(path, {"what": "synthetic"}) as log:
        for start, stop, axis, amp in schedule:
            log.append({"kind": "step", "t": start, "drone": drone, "axis": axis, "amplitude": amp,
                        "duration": stop - start})
        t = tick = 0.0
        pose = sample(0.0)
        dt = 1e-4
        while tick < end:
            u = {"roll": rng.gauss(0, 0.003), "pitch": rng.gauss(0, 0.003), "yaw_rate": 0.0, "climb_rate": 0.0}
            for s0, s1, axis, amp in schedule:
                if s0 <= tick < s1:
                    if axis in ("roll", "pitch"):
                        u["roll"] = u["pitch"] = 0.0
                    u[axis] = amp
            cmd = AttitudeCommand(tick, u["roll"], u["pitch"], u["yaw_rate"], u["climb_rate"])
            log.append({"kind": "tick", "t": tick, "drone": drone, "pose": encode_pose(pose),
                        "command": encode_command(cmd)})
            nxt = tick + 0.02 + rng.uniform(-0.003, 0.003)
            sample_at, pose = nxt - rng.uniform(0.0, 0.01), None
            fwd, left = -G * math.tan(cmd.pitch), -G * math.tan(cmd.roll)
            while t < nxt:
                cc, sc = math.cos(c), math.sin(c)
                acc = (k * (cc * fwd - sc * left) - v[0] / tau, k * (sc * fwd + cc * left) - v[1] / tau,
                       (k_z * cmd.climb_rate - v[2]) / tau_z)
                for i in range(3):
                    x[i] += v[i] * dt
                    v[i] += acc[i] * dt
                c, w = c + w * dt, w + (k_c * cmd.yaw_rate - w) / tau_c * dt
                t += dt
                if pose is None and t >= sample_at:
                    pose = sample(t)
            tick = nxt


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    path = tmp_path_factory.mktemp("syn") / "steps.jsonl"
    synthetic_log(path)
    return path, read_log(path).records


def test_fitter_recovers_known_tau_and_k_from_noisy_steps(synthetic):
    _, records = synthetic
    fits = identify(records)
    tr, co, ve = fits["translation"], fits["course"], fits["vertical"]
    print("\n" + "\n".join(f.describe() for f in fits.values()))
    assert tr.tau == pytest.approx(0.8, rel=0.05) and tr.k == pytest.approx(0.9, rel=0.03)
    assert co.tau == pytest.approx(0.2, rel=0.10) and co.k == pytest.approx(1.1, rel=0.03)
    assert ve.tau == pytest.approx(0.3, rel=0.10) and ve.k == pytest.approx(0.95, rel=0.03)
    # the residual is the mocap noise, not a model error
    assert tr.rms < 0.006 and ve.rms < 0.006 and co.rms < 0.01
    assert tr.steps == 4 and co.steps == 2 and ve.steps == 2
    # the reported 1-sigma covers the error
    assert abs(tr.k - 0.9) < 4 * tr.k_sigma + 0.005


def test_no_drag_fits_as_the_cap(tmp_path):
    synthetic_log(tmp_path / "a.jsonl", tau=1e9, seed=2)
    fits = identify(read_log(tmp_path / "a.jsonl").records)
    assert fits["translation"].tau >= 100.0 and fits["translation"].tau <= TAU_MAX
    assert fits["translation"].k == pytest.approx(0.9, rel=0.03)


def test_identify_picks_the_drone_and_says_what_is_missing(synthetic, tmp_path):
    _, records = synthetic
    other = [{**r, "drone": "d2"} for r in records]
    with pytest.raises(ValueError, match="drones d1, d2: pick one with --drone"):
        identify(records + other)
    assert set(identify(records + other, "d2")) == {"translation", "course", "vertical"}
    with pytest.raises(ValueError, match="no tick records of drone 'zz'"):
        identify(records, "zz")
    with pytest.raises(ValueError, match="no step records"):
        identify([r for r in records if r["kind"] != "step"])
    with pytest.raises(ValueError, match="unknown axis 'spin'"):
        identify(records + [{"kind": "step", "t": 1.0, "drone": "d1", "axis": "spin", "amplitude": 1.0}])


# --- control.toml ---------------------------------------------------------------


def test_update_keeps_comments_and_the_users_other_keys():
    text = ("# my drone\n[control]\ncontroller = \"pid\"   # I like it\n\n[model]\n"
            "tau = 2.0          # s, old\nhover_thrust = 0.45\n\n[limits]\nmax_tilt_deg = 15.0\n")
    out = update_toml(text, {"tau": 0.81234, "k": 0.9, "tau_course": 0.2})
    assert out.startswith("# my drone\n[control]\ncontroller = \"pid\"   # I like it\n")
    assert "tau = 0.8123       # s, old\n" in out  # the comment stays in its column
    assert "hover_thrust = 0.45\nk = 0.9\ntau_course = 0.2\n\n[limits]\nmax_tilt_deg = 15.0\n" in out


def test_write_model_creates_or_updates_and_the_config_loads(tmp_path):
    path = write_model(tmp_path, {"tau": 1.5, "k": 0.95}, note="test")
    cfg = load_control_config(tmp_path)
    assert (cfg.tau, cfg.k) == (1.5, 0.95)
    assert cfg.tau_course == ControlConfig().tau_course  # the rest: the shipped defaults
    path.write_text(path.read_text() + "[lqr]\nlqr_r = 0.7\n")
    write_model(tmp_path, {"tau": 1.25})
    cfg = load_control_config(tmp_path)
    assert (cfg.tau, cfg.k, cfg.lqr_r) == (1.25, 0.95, 0.7)
    (tmp_path / "control.toml").write_text("[model\ntau = 1\n")
    with pytest.raises(ConfigError, match="control.toml"):
        write_model(tmp_path, {"tau": 1.0})
    with pytest.raises(ConfigError, match="not a folder"):
        write_model(tmp_path / "nope", {"tau": 1.0})


# --- the command ----------------------------------------------------------------------


def gs(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "groundstation", "identify", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout)


def test_command_fits_a_log_and_writes_the_config(synthetic, tmp_path):
    log, _ = synthetic
    (tmp_path / "control.toml").write_text("[control]\ncontroller = \"pid\"\n")
    r = gs(log, "--config", tmp_path)
    assert r.returncode == 0, r.stderr
    assert "translation: tau = 0.7" in r.stdout and "residual RMS 2." in r.stdout
    assert "wrote [model]" in r.stdout
    cfg = load_control_config(tmp_path)
    assert cfg.controller == "pid" and cfg.tau == pytest.approx(0.8, rel=0.05)
    assert cfg.k_climb == pytest.approx(0.95, rel=0.03)


@pytest.mark.parametrize("args, message", [
    (["missing.jsonl"], "cannot read the flight log"),
    ([], "give a LOG to fit, or --fly URL --log FILE"),
    (["--fly", "tcp:127.0.0.1:1"], "--fly needs --log FILE"),
])
def test_command_errors_are_one_line(tmp_path, args, message):
    r = gs(*args)
    assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_command_with_a_log_without_steps(tmp_path):
    log = tmp_path / "l.jsonl"
    with FlightLog(log) as f:
        f.append({"kind": "tick", "t": 0.0, "drone": "a", "pose": None, "command": None})
    r = gs(log)
    assert r.returncode == 2 and "no step records" in r.stderr


# --- the step tests flown again on the SITL fake ----------------------------------------


def test_step_tests_on_the_fake_land_on_the_committed_model(tmp_path):
    """What config/control.toml says it came from, run again: within tolerance of it."""
    (tmp_path / "sitl.toml").write_text("[ardupilot]\nready_delay_s = 0.2\n")
    (tmp_path / "control.toml").write_text("# mine\n[lqr]\nlqr_r = 0.5   # kept\n")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    fake = subprocess.Popen([sys.executable, "-m", "fakes.sitl", "--port", str(port), "--config", str(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert "listening on" in fake.stdout.readline()
        r = gs("--fly", f"tcp:127.0.0.1:{port}", "--log", tmp_path / "steps.jsonl", "--config", tmp_path,
               "--slack", "8", timeout=120)
    finally:
        fake.terminate()
        fake.wait(10)
    print(r.stdout)
    assert r.returncode == 0, r.stdout + r.stderr
    text = (tmp_path / "control.toml").read_text()
    assert text.startswith("# mine\n[lqr]\nlqr_r = 0.5   # kept\n")
    got, ref = load_control_config(tmp_path), ControlConfig()
    # what the controller feels: drag rate 1/tau (1/s) and the gains, not tau near infinity
    assert abs(1.0 / got.tau - 1.0 / ref.tau) < 0.05
    assert got.k == pytest.approx(ref.k, rel=0.05)
    assert got.tau_course == pytest.approx(ref.tau_course, abs=0.02)
    assert got.k_course == pytest.approx(ref.k_course, rel=0.05)
    assert got.tau_climb == pytest.approx(ref.tau_climb, abs=0.05)
    assert got.k_climb == pytest.approx(ref.k_climb, rel=0.05)
