"""Robust by test: the shipped models fly plants they were not fitted to.

Issue 12: a yaw loop tuned on our own fake was unstable on the real autopilots. With the
shipped per-autopilot defaults (config/control.toml [ardupilot] / [px4]) the station must
stay stable, with bounded yaw and position error and no limit cycle, when the plant's yaw
lag is anywhere from 0.02 to 1.0 s and its tilt time constant anywhere from half to three
times the model's. Each flight (tests/inprocess.py, the fake personality in-process, the
mocap 10 ms late): take-off to 1.5 m, a hover, a 90 deg course step held 12 s, then an
orbit of an actor at 2 m and 0.5 m/s (the course turning at 14 deg/s the whole time).

Bounds, and why: in the last 3 s of the 12 s after the course step (a plant lagging 1.0 s
turns 90 deg in about 4 s) the hold must have settled (yaw within 3 deg, position
within 0.10 m, peak-to-peak yaw over the last 2 s under 2 deg: a limit cycle shows as a
steady oscillation, as the old loop's 115 deg peak to peak on PX4). On the orbit the aim
leads by the model's yaw lag, so with a plant lagging a ramp by L (measured on the same
fake, tests/inprocess.ramp_lag) the yaw error is about |L - yaw_lag| x 14.3 deg/s: the
bound is 1.2 times that plus 4 deg (the orbit's start and the course filter). Position: 0.35 m on the orbit, where
the tilt lag at 3x costs phase (the position loop must still converge, not diverge).
"""

from __future__ import annotations

import math

import pytest

from inprocess import InProcessFlight, hover, orbit, position_error, ramp_lag, yaw_error

YAW_LAGS = (0.02, None, 1.0)  # s, the plant's lag behind a yaw ramp; None = the fake as fitted
TILT_SCALES = (0.5, 1.0, 3.0)
RESULTS: dict = {}


def fly(personality: str, yaw_lag: float | None, tilt_scale: float) -> dict:
    key = (personality, yaw_lag, tilt_scale)
    if key in RESULTS:
        return RESULTS[key]
    over = {"yaw_lag_scale": 1.0, "tilt_tau_scale": tilt_scale}
    plant_lag = ramp_lag(personality, over)
    if yaw_lag is not None:  # the knob is not linear in the lag: from the linear guess, bisect onto it
        guess = yaw_lag / plant_lag
        over = {"yaw_lag_scale": guess, "tilt_tau_scale": tilt_scale}
        plant_lag = ramp_lag(personality, over)
        lo, hi = (guess, 3.0 * guess) if plant_lag < yaw_lag else (guess / 3.0, guess)
        best = (abs(plant_lag - yaw_lag), over, plant_lag)
        for _ in range(10):
            if abs(plant_lag - yaw_lag) <= max(0.06 * yaw_lag, 0.008):
                break
            mid = math.sqrt(lo * hi)
            trial = {"yaw_lag_scale": mid, "tilt_tau_scale": tilt_scale}
            lag = ramp_lag(personality, trial)
            if not math.isfinite(lag) or lag <= 0.0:  # too fast for the fake's 250 Hz physics
                lo = mid
                continue
            plant_lag, over = lag, trial
            best = min(best, (abs(lag - yaw_lag), trial, lag), key=lambda b: b[0])
            lo, hi = (mid, hi) if lag < yaw_lag else (lo, mid)
        _, over, plant_lag = best
    f = InProcessFlight(personality, overrides=over)
    f.arm()
    here = (0.0, 0.0, 1.5)
    f.fly(hover(here, 0.0), 5.0)
    step = f.fly(hover(here, math.pi / 2), 12.0)
    circle = f.fly(orbit((0.0, 2.0, 1.5), 2.0, 0.5, f.t + 0.0), 12.0)
    settled = [s for s in step if s.t >= step[-1].t - 3.0]
    late = [s for s in step if s.t >= step[-1].t - 2.0]
    on_orbit = [s for s in circle if s.t >= circle[0].t + 4.0]
    heads = [math.degrees(s.heading) for s in late]
    out = {
        "plant_ramp_lag_s": plant_lag,
        "model_yaw_lag_s": f.cfg.yaw_lag,
        "step_yaw_err_deg": max(math.degrees(yaw_error(s)) for s in settled),
        "step_pos_err_m": max(position_error(s) for s in settled),
        "hold_yaw_p2p_deg": max(heads) - min(heads),
        "orbit_yaw_err_deg": max(math.degrees(yaw_error(s)) for s in on_orbit),
        "orbit_pos_err_m": max(position_error(s) for s in on_orbit),
        "max_tilt_deg": max(math.degrees(max(abs(s.roll), abs(s.pitch))) for s in f.samples[100:]),
    }
    RESULTS[key] = out
    return out


@pytest.mark.parametrize("personality", ["ardupilot", "px4"])
@pytest.mark.parametrize("yaw_lag", YAW_LAGS)
@pytest.mark.parametrize("tilt_scale", TILT_SCALES)
def test_stable_over_the_plant_range(personality, yaw_lag, tilt_scale):
    r = fly(personality, yaw_lag, tilt_scale)
    if yaw_lag is not None:  # the sweep really covers the asked lag
        assert r["plant_ramp_lag_s"] == pytest.approx(yaw_lag, rel=0.1, abs=0.01), r
    print(f"{personality} yaw lag {yaw_lag or 'recorded'} tilt x{tilt_scale}: "
          + ", ".join(f"{k} {v:.3f}" for k, v in r.items()))
    assert r["step_yaw_err_deg"] < 3.0, r
    assert r["step_pos_err_m"] < 0.10, r
    assert r["hold_yaw_p2p_deg"] < 2.0, r
    # the aim leads by the model's lag: what the plant lags more (or less) shows at the orbit's rate
    mismatch = abs(r["plant_ramp_lag_s"] - r["model_yaw_lag_s"]) * math.degrees(0.5 / 2.0)
    assert r["orbit_yaw_err_deg"] < 1.2 * mismatch + 4.0, r
    assert r["orbit_pos_err_m"] < 0.35, r
    assert r["max_tilt_deg"] < 20.0 + 0.5, r
