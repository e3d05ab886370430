"""Identification of the control models (groundstation/control/identify.py, groundstation/identify.py).

The fitters against the recordings of the real autopilots (tests/data/autopilot/: the
values their READMEs report), against a synthetic flight log with known values (integrated
finely, noisy poses), the refusal of undetermined or badly fitting values, control.toml's
per-autopilot tables written keeping everything else, and the command's errors.
"""

from __future__ import annotations

import gzip
import math
import random
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from lockstep_pool import background, folder

from groundstation.config import ConfigError
from groundstation.control.identify import (Fit, Param, decide, fit_all, fit_climb, log_responses,
                                            update_toml, VerticalStep)
from groundstation.control.models import G, load_control_config
from groundstation.flightlog import FlightLog, encode_command, encode_pose, read_log
from groundstation.identify import read_recording, write_model
from groundstation.types import AttitudeCommand, Pose
from groundstation import frames

DATA = Path(__file__).parent / "data" / "autopilot"


@pytest.fixture(scope="module")
def ardupilot():
    resp = read_recording(DATA / "ardupilot-copter")
    return resp, fit_all(resp)


@pytest.fixture(scope="module")
def px4():
    resp = read_recording(DATA / "px4-sih")
    return resp, fit_all(resp)


def value(fits, key):
    for f in fits.values():
        for p in f.params:
            if p.key == key:
                return p
    raise KeyError(key)


def test_ardupilot_recording_gives_the_readme_values(ardupilot):
    resp, fits = ardupilot
    print("\n" + "\n".join(f.describe() for f in fits.values()))
    assert resp.autopilot == "ardupilot" and set(fits) == {"tilt", "translation", "yaw", "climb"}
    # README: dv/dt = 0.976 g tan - 0.244 v on the estimate (460 samples, RMS 0.031 m/s^2)
    assert 1.0 / value(fits, "tau").value == pytest.approx(0.244, abs=0.01)
    assert value(fits, "k").value == pytest.approx(0.976, abs=0.01)
    assert fits["translation"].samples == pytest.approx(460, abs=10) and fits["translation"].rms < 0.04
    # README: tilt FOPDT delay 0.03-0.05 s, tau 0.14 s, t63 0.18-0.195 s
    assert 0.03 <= value(fits, "tilt_delay").value <= 0.05
    assert fits["tilt"].extra["fopdt_tau"] == pytest.approx(0.14, abs=0.01)
    assert 0.17 <= value(fits, "tau_tilt").value <= 0.195
    # README: the yaw trails a quaternion ramp by 0.25-0.27 s
    assert 0.245 <= value(fits, "yaw_lag").value <= 0.28
    # README: climb steps t63 0.52 / 0.43 s, FOPDT gain 1.16 / 1.14
    assert 0.43 <= value(fits, "tau_climb").value <= 0.65
    assert 1.0 <= value(fits, "k_climb").value <= 1.25
    d = decide(fits)
    assert not d.refused and {"tau", "k", "tau_tilt", "tilt_delay", "yaw_lag", "tau_climb", "k_climb"} == set(d.values)


def test_px4_recording_gives_the_readme_values(px4):
    resp, fits = px4
    print("\n" + "\n".join(f.describe() for f in fits.values()))
    assert resp.autopilot == "px4" and set(fits) == {"tilt", "translation", "yaw", "thrust"}
    # README: on the SIH truth dv/dt = 0.981 g tan - 0.981 v (455 samples at 50 Hz; the truth is 25 Hz here)
    assert 1.0 / value(fits, "tau").value == pytest.approx(0.981, abs=0.03)
    assert value(fits, "k").value == pytest.approx(0.981, abs=0.015)
    # README: FOPDT on the estimate delay 0.09-0.13 s, tau 0.13-0.16 s, t63 0.25-0.265 s
    assert 0.085 <= value(fits, "tilt_delay").value <= 0.13
    assert 0.13 <= fits["tilt"].extra["fopdt_tau"] <= 0.16
    assert 0.235 <= value(fits, "tau_tilt").value <= 0.265
    # README: the yaw trails a quaternion ramp by 0.389-0.397 s at its end
    assert 0.37 <= value(fits, "yaw_lag").value <= 0.42
    # README: K 19.9-20.2 m/s^2 per unit thrust = g / hover thrust 0.490-0.493
    assert value(fits, "hover_thrust").value == pytest.approx(0.49, abs=0.005)
    assert fits["thrust"].extra["K"] == pytest.approx(20.0, abs=0.3)
    d = decide(fits)
    assert not d.refused and "hover_thrust" in d.values and "vertical_drag" not in d.values
    assert "tau_climb" not in d.values  # no climb-rate steps on a thrust autopilot


# --- a synthetic flight log with known values -------------------------------------


def synthetic_log(path, *, tau=2.5, k=0.95, lag=0.12, delay=0.04, yaw_lag=0.3, tau_z=0.35, k_z=1.05,
                  noise=0.002, seed=1, drone="d1", autopilot="ardupilot"):
    """Step tests (tilt 5 deg, yaw ramps 30 deg/s, climb 0.5 m/s) on the station's model
    forms with these values, integrated at 1 kHz, logged at 50 Hz with noisy poses."""
    rng = random.Random(seed)
    dt, period = 1e-3, 0.02
    x, v = [0.0, 0.0, 1.5], [0.0, 0.0, 0.0]
    tilt = [0.0, 0.0]  # achieved roll, pitch (rad)
    yaw0 = 0.4
    plan = [("roll", math.radians(5), 1.2), ("roll", -math.radians(5), 1.2), ("pitch", math.radians(5), 1.2),
            ("pitch", -math.radians(5), 1.2), ("yaw_ramp", math.radians(30), 2.0),
            ("yaw_ramp", -math.radians(30), 2.0), ("climb_rate", 0.5, 1.5), ("climb_rate", -0.4, 1.5)]
    sched, t = [], 1.0
    for axis, amp, dur in plan:
        sched.append((t, axis, amp, dur))
        t += dur + 3.0
    end = t
    history = []  # (t, roll cmd, pitch cmd, yaw cmd, climb cmd); the lookups are slow but exact

    def cmd_at(now):
        roll = pitch = climb = 0.0
        yaw = yaw0
        for t0, axis, amp, dur in sched:
            if axis == "yaw_ramp" and now >= t0 - 1e-9:
                yaw += amp * min(max(0.0, now - t0), dur)
            if t0 - 1e-9 <= now < t0 + dur - 1e-9:
                if axis == "roll":
                    roll = amp
                elif axis == "pitch":
                    pitch = amp
                elif axis == "climb_rate":
                    climb = amp
        return roll, pitch, yaw, climb

    with FlightLog(path, {"what": "synthetic", "autopilot": autopilot}) as log:
        for t0, axis, amp, dur in sched:
            log.append({"kind": "step", "t": t0, "drone": drone, "axis": axis, "amplitude": amp, "duration": dur,
                        "level": 0.5})
        now, n = 0.0, 0
        vz_state = 0.0
        while n * period < end:
            tick = n * period
            roll_c, pitch_c, yaw_c, climb_c = cmd_at(tick)
            history.append((tick, roll_c, pitch_c, yaw_c, climb_c))
            # the pose (sampled now): yaw is the commanded yaw yaw_lag earlier
            past = [h for h in history if h[0] <= tick - yaw_lag + 1e-9]
            yaw_m = past[-1][3] if past else yaw0
            q = frames.q_ned_frd_to_enu_flu(frames.q_from_euler(tilt[0] + rng.gauss(0, 0.002),
                                                                 tilt[1] + rng.gauss(0, 0.002),
                                                                 frames.yaw_enu_to_ned(yaw_m + rng.gauss(0, 0.002))))
            pose = Pose(tick, tuple(xi + rng.gauss(0, noise) for xi in x), q)
            cmd = AttitudeCommand(tick, roll_c, pitch_c, 0.0, climb_c, None, yaw_c)
            log.append({"kind": "tick", "t": tick, "drone": drone, "pose": encode_pose(pose),
                        "command": encode_command(cmd)})
            n += 1
            nxt = n * period
            while now < nxt - 1e-9:
                delayed = [h for h in history if h[0] <= now - delay + 1e-9]
                rc, pc = (delayed[-1][1], delayed[-1][2]) if delayed else (0.0, 0.0)
                tilt[0] += (rc - tilt[0]) / lag * dt
                tilt[1] += (pc - tilt[1]) / lag * dt
                # world ENU acceleration of the achieved tilt in the body of the measured yaw
                c = yaw_m
                fwd, left = -G * math.tan(tilt[1]), -G * math.tan(tilt[0])
                acc = (k * (math.cos(c) * fwd - math.sin(c) * left) - v[0] / tau,
                       k * (math.sin(c) * fwd + math.cos(c) * left) - v[1] / tau)
                vz_state += (k_z * climb_c - vz_state) / tau_z * dt
                for i in range(2):
                    x[i] += v[i] * dt
                    v[i] += acc[i] * dt
                x[2] += vz_state * dt
                now += dt


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    path = tmp_path_factory.mktemp("syn") / "steps.jsonl"
    synthetic_log(path)
    return path, read_log(path).records


def test_a_synthetic_log_gives_back_its_values(synthetic):
    _, records = synthetic
    fits = fit_all(log_responses(records))
    print("\n" + "\n".join(f.describe() for f in fits.values()))
    assert value(fits, "tau").value == pytest.approx(2.5, rel=0.1)
    assert value(fits, "k").value == pytest.approx(0.95, rel=0.03)
    assert value(fits, "tilt_delay").value == pytest.approx(0.04, abs=0.012)
    assert value(fits, "tau_tilt").value == pytest.approx(0.16, abs=0.02)  # delay + lag
    assert value(fits, "yaw_lag").value == pytest.approx(0.3, abs=0.02)
    assert value(fits, "tau_climb").value == pytest.approx(0.35, abs=0.04)
    assert value(fits, "k_climb").value == pytest.approx(1.05, rel=0.03)
    d = decide(fits)
    assert not d.refused
    # the 1-sigma covers the error
    assert abs(value(fits, "k").value - 0.95) < 5 * value(fits, "k").sigma + 0.01


def test_log_errors_say_what_is_missing(synthetic):
    _, records = synthetic
    other = [{**r, "drone": "d2"} for r in records if r.get("kind") in ("tick", "step")]
    with pytest.raises(ValueError, match="drones d1, d2: pick one with --drone"):
        log_responses(records + other)
    with pytest.raises(ValueError, match="no tick records of drone 'zz'"):
        log_responses(records, "zz")
    with pytest.raises(ValueError, match="no step records"):
        log_responses([r for r in records if r["kind"] != "step"])
    with pytest.raises(ValueError, match="unknown axis 'spin'"):
        log_responses(records + [{"kind": "step", "t": 1.0, "drone": "d1", "axis": "spin", "amplitude": 1.0,
                                  "duration": 1.0}])


# --- refusing -----------------------------------------------------------------------


def test_a_value_with_a_sigma_larger_than_itself_is_refused_with_its_fit_and_the_rest_written():
    fits = {"climb": Fit("climb", "f", (Param("tau_climb", 10.0, 35.0, "s"), Param("k_climb", 4.9, 1.0)),
                         0.01, "m/s", 0.05, 100, 2),
            "yaw": Fit("yaw", "f", (Param("yaw_lag", 0.27, 0.01, "s"),), 0.3, "deg", 0.02, 100, 4),
            "tilt": Fit("tilt", "f", (Param("tau_tilt", 0.18, 0.01, "s"),), 0.3, "of the step", 0.6, 100, 4)}
    d = decide(fits)
    # k_climb was fitted with the undetermined tau_climb: refused with it
    assert d.values == {"yaw_lag": 0.27}
    assert "1-sigma 35 is larger than the value 10" in d.refused["tau_climb"]
    assert "fitted together with tau_climb" in d.refused["k_climb"]
    assert "60 % of the response unexplained" in d.refused["tau_tilt"]


def test_steps_that_show_nothing_are_refused():
    """Climb steps the vehicle did not answer (the speed is noise): nothing determined."""
    import numpy as np

    rng = np.random.default_rng(3)
    steps = []
    for s in range(2):
        t = np.arange(0.0, 3.0, 0.02)
        steps.append(VerticalStep(f"s{s}", np.array([0.0, 0.3]), np.array([0.0, 0.5]), t, rng.normal(0, 0.05, len(t))))
    d = decide({"climb": fit_climb(steps)})
    assert "tau_climb" in d.refused and "k_climb" in d.refused and not d.values


# --- control.toml ---------------------------------------------------------------


TEXT = ("# mine\n[control]\ncontroller = \"pid\"   # I like it\n\n[model]\ntau = 2.0          # s, mine\n\n"
        "# fitted long ago\n[ardupilot]\ntau = 3.0          # s, old\nk = 0.9\n\n[px4]\ntau = 1.5\n\n[limits]\n"
        "max_tilt_deg = 15.0\n")


def test_update_touches_only_the_autopilot_table():
    out = update_toml(TEXT, {"tau": 4.0253, "yaw_lag": 0.2733}, table="ardupilot")
    assert "[model]\ntau = 2.0          # s, mine\n" in out
    assert "# fitted long ago\n[ardupilot]\ntau = 4.025        # s, old\nk = 0.9\nyaw_lag = 0.2733\n\n[px4]\ntau = 1.5\n" in out
    assert out.endswith("[limits]\nmax_tilt_deg = 15.0\n")
    made = update_toml("[control]\ndt = 0.02\n", {"hover_thrust": 0.49}, table="px4", comment=["from a recording"])
    assert made == "[control]\ndt = 0.02\n\n# from a recording\n[px4]\nhover_thrust = 0.49\n"
    with pytest.raises(ConfigError, match="here.toml"):
        update_toml("[model\n", {"tau": 1.0}, "here.toml")
    with pytest.raises(ConfigError, match="unknown key"):
        update_toml(TEXT, {"tau_course": 1.0}, table="px4")


def test_write_model_and_the_config_loads(tmp_path):
    (tmp_path / "control.toml").write_text(TEXT)
    write_model(tmp_path, {"tau": 4.0, "k": 0.98}, table="ardupilot")
    assert load_control_config(tmp_path).tau == 2.0  # the user's [model] wins
    # a folder not there yet is created (the help says control.toml is "created or updated")
    path = write_model(tmp_path / "new" / "drone", {"tau": 1.0})
    assert load_control_config(path.parent).tau == 1.0
    (tmp_path / "file").write_text("")
    with pytest.raises(ConfigError, match="not a folder"):
        write_model(tmp_path / "file", {"tau": 1.0})


# --- the command ----------------------------------------------------------------------


def gs(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "groundstation", "identify", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout)


def test_command_fits_a_recording_into_its_autopilots_table(tmp_path):
    (tmp_path / "control.toml").write_text("# mine\n[control]\ncontroller = \"pid\"\n")
    r = gs("--recording", DATA / "px4-sih", "--config", tmp_path)
    assert r.returncode == 0, r.stderr
    assert "translation: tau = 1.0" in r.stdout and "hover_thrust = 0.49" in r.stdout
    assert "wrote [px4]" in r.stdout
    text = (tmp_path / "control.toml").read_text()
    assert text.startswith("# mine\n[control]\ncontroller = \"pid\"\n\n# fitted from the recording")
    cfg = load_control_config(tmp_path, "px4")
    assert cfg.controller == "pid" and cfg.tau == pytest.approx(1.02, abs=0.03)
    assert cfg.yaw_lag == pytest.approx(0.39, abs=0.03) and cfg.hover_thrust == pytest.approx(0.49, abs=0.005)


def test_command_fits_a_log(synthetic, tmp_path):
    log, _ = synthetic
    out = tmp_path / "not-yet"
    r = gs(log, "--config", out)
    assert r.returncode == 0, r.stderr
    assert f"created {out}" in r.stdout and "wrote [model]" in r.stdout
    assert load_control_config(out).yaw_lag == pytest.approx(0.3, abs=0.02)


def test_a_bad_recording_cell_names_file_line_and_column(tmp_path):
    src = DATA / "ardupilot-copter"
    shutil.copy(src / "tests.json", tmp_path / "tests.json")
    with gzip.open(src / "steps.csv.gz", "rt") as f:
        lines = f.read().splitlines()
    cells = lines[4].split(",")
    cells[9] = "abc"  # roll_deg
    lines[4] = ",".join(cells)
    (tmp_path / "steps.csv").write_text("\n".join(lines) + "\n")
    r = gs("--recording", tmp_path)
    assert r.returncode == 2 and "steps.csv line 5: roll_deg: not a number: 'abc'" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("args, message", [
    (["missing.jsonl"], "cannot read the flight log"),
    ([], "give a LOG to fit, --recording DIR, or --fly URL --log FILE"),
    (["--fly", "tcp:127.0.0.1:1"], "--fly needs --log FILE"),
    (["--recording", "nowhere"], "--recording nowhere: not a folder"),
])
def test_command_errors_are_one_line(tmp_path, args, message):
    r = gs(*args)
    assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


# --- the step tests flown on the SITL fake --------------------------------------------


def step_flight(where: str) -> subprocess.CompletedProcess:
    """identify --fly on the fake, both in their own processes on real time (a background
    run of tests/lockstep_pool.py: it only waits on them, overlapping the suite)."""
    import socket

    tmp_path = Path(where)
    (tmp_path / "sitl.toml").write_text("[ardupilot]\nready_delay_s = 3.0\n")  # still booting when it connects
    (tmp_path / "control.toml").write_text("# mine\n[lqr]\nlqr_r = 0.5   # kept\n")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    fake = subprocess.Popen([sys.executable, "-m", "groundstation.fakes.sitl", "--port", str(port), "--config", str(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = fake.stdout.readline()
        if "listening on" not in line:
            return subprocess.CompletedProcess(fake.args, -1, "", f"the fake did not listen: {line!r}")
        return gs("--fly", f"tcp:127.0.0.1:{port}", "--log", tmp_path / "steps.jsonl", "--config", tmp_path,
                  "--slack", "8", timeout=150)
    finally:
        fake.terminate()
        fake.wait(10)


STEPS = [folder("identify-steps")]
BACKGROUND = [(step_flight, STEPS)]  # started at collection, overlapping the suite (tests/lockstep_pool.py)


def test_step_tests_fly_on_the_conservative_hold_and_fit():
    """identify --fly on the fake (its own process): the hold flies the steps whatever the
    model, the log fits, and the fit lands near what the fake answers (its tilt lag, the
    drag it is given) without any model of it in the hold."""
    tmp_path = Path(STEPS[0])
    r = background(step_flight, STEPS[0])
    print(r.stdout)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "on the conservative hold" in r.stdout and "wrote [model]" in r.stdout
    assert r.stdout.count("waiting for the autopilot's pre-arm checks") == 1, r.stdout  # said once, then waited
    text = (tmp_path / "control.toml").read_text()
    assert text.startswith("# mine\n[lqr]\nlqr_r = 0.5   # kept\n")
    got = load_control_config(tmp_path)
    assert 0.05 < got.tau_tilt < 0.5 and 0.0 <= got.tilt_delay < 0.2
    assert 0.5 < got.k < 1.5 and 0.0 < got.yaw_lag < 1.0 and 0.05 < got.tau_climb < 1.5
