"""The servo control closed through MAVLink on the SITL fake, for both controllers.

The fake runs as its own process (``python -m groundstation.fakes.sitl``: in this process its physics
would stall our event loop 100-240 ms through the GIL), in real time. The station flies it
through its one per-drone loop (groundstation/runtime.py DroneLoop: the same take-off,
arming, supervisor, setpoint stream as ``fly``), with a bench reference
(``DroneLoop.reference``) in place of planner and navigator. Mocap is the vehicle's own
LOCAL_POSITION_NED + ATTITUDE (``--drone-pose vehicle``), which on the fake is the
airframe's truth plus its noise; latency, noise and loss are put on the pose the estimator
gets (``DroneLoop.pose_filter``), and errors are scored on the pose as it came. The
airframe is the fake's, fitted to the recorded real autopilots, not the controller's
model; the model is the one the runtime picks for the autopilot.

Each controller flies one flight with every manoeuvre in turn on ArduPilot, and the step
and the circle on PX4's thrust (the PX4 model of config/control.toml): the four flights at
the same time, each on its own fake. About 60 s in all.
"""

from __future__ import annotations

import asyncio
import math
import random
import socket
import subprocess
import sys
from collections import deque
from dataclasses import dataclass, replace

import pytest

from groundstation.drivers.vehicle import Vehicle
from groundstation.clock import Clock
from groundstation.config import load_config
from groundstation.control import make_controller
from groundstation.control.models import ControlConfig, load_control_config
from groundstation.frames import wrap_pi
from groundstation.runtime import DroneConfig, Runtime, StationConfig
from groundstation.types import NavSetpoint, Pose

CONTROLLERS = ("lqr", "pid")
SLACK = 8.0  # watchdog slack (periods): this 2-core machine is shared; the tests are of the loop, not the watchdog
R, V = 2.0, 1.0  # circle radius (m) and speed (m/s)
W = V / R
LAP = 2 * math.pi / W  # s


# --- the fake as a process ----------------------------------------------------


class FakeProcess:
    """``python -m groundstation.fakes.sitl`` on a free port, ready to arm at once."""

    def __init__(self, autopilot: str, config_dir) -> None:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        self.proc = subprocess.Popen([sys.executable, "-m", "groundstation.fakes.sitl", "--autopilot", autopilot,
                                      "--port", str(self.port), "--config", str(config_dir)],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        line = self.proc.stdout.readline()
        assert "listening on" in line, line + self.proc.stderr.read()
        self.url = f"tcp:127.0.0.1:{self.port}"

    def close(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:  # pragma: no cover
            self.proc.kill()


# --- references and mocap disturbances ------------------------------------------


def circle(center, z: float, course: float, phase0: float = 0.0):
    """A 1 m/s circle of 2 m radius about ``center``, starting at angle ``phase0``."""

    def ref(t: float):
        a = phase0 + W * t
        sp = NavSetpoint(t, (center[0] + R * math.cos(a), center[1] + R * math.sin(a), z),
                         (-V * math.sin(a), V * math.cos(a), 0.0), course)
        return sp, (-V * W * math.cos(a), -V * W * math.sin(a), 0.0), 0.0
    return ref


class Latency:
    """The pose ``delay`` s late, with ``noise`` m of Gaussian noise per axis (seeded)."""

    def __init__(self, delay: float, noise: float, seed: int = 1) -> None:
        self.delay, self.noise = delay, noise
        self.queue: deque[tuple[float, Pose]] = deque()
        self.rng = random.Random(seed)

    def __call__(self, t: float, pose: Pose | None) -> Pose | None:
        if pose is not None:
            n = self.rng.gauss
            self.queue.append((pose.t + self.delay, Pose(pose.t, tuple(p + n(0.0, self.noise) for p in pose.position),
                                                         pose.orientation)))
        out = None
        while self.queue and self.queue[0][0] <= t:
            out = self.queue.popleft()[1]  # the newest one due
        return out


class Loss:
    """No pose from ``start`` to ``start + seconds`` (tick time, s)."""

    def __init__(self, start: float, seconds: float) -> None:
        self.start, self.end = start, start + seconds

    def __call__(self, t: float, pose: Pose | None) -> Pose | None:
        return None if self.start <= t < self.end else pose


# --- scoring ------------------------------------------------------------------------


@dataclass(frozen=True)
class Tick:
    """One tick as the station logged it: time (s), the drone's pose as it came (position
    m, heading rad), the setpoint's position, and whether the estimator got a pose."""

    t: float
    position: tuple
    heading: float
    setpoint: tuple
    seen: bool


def rms(values) -> float:
    values = list(values)
    return math.sqrt(sum(v * v for v in values) / len(values))


def track_error(tk: Tick) -> float:
    return math.dist(tk.position[:2], tk.setpoint[:2])


def step_score(ticks: list[Tick], target: float, axis: int = 0):
    """(overshoot fraction of the 2 m, last time outside +-5 %) of a position step."""
    t0 = ticks[0].t
    x0 = ticks[0].position[axis]
    size = target - x0
    along = [(tk.t - t0, (tk.position[axis] - x0) / size) for tk in ticks]
    overshoot = max(a for _, a in along) - 1.0
    settle = max([t for t, a in along if abs(a - 1.0) > 0.05] + [0.0])
    return overshoot, settle


def course_score(ticks: list[Tick], start: float, target: float):
    """(last time outside +-5 % of the step, min and max of the path relative to start, rad)."""
    t0 = ticks[0].t
    size = wrap_pi(target - start)
    rel, last = [], 0.0
    prev = 0.0
    for tk in ticks:  # unwrapped heading relative to the start
        d = wrap_pi(tk.heading - start)
        d = prev + wrap_pi(d - prev)
        prev = d
        rel.append(d)
        if abs(d - size) > 0.05 * abs(size):
            last = tk.t - t0
    return last, min(rel), max(rel)


def hold(position, course: float):
    sp = NavSetpoint(0.0, tuple(position), (0.0, 0.0, 0.0), course)
    return lambda t: (sp, (0.0, 0.0, 0.0), 0.0)


# --- one flight with every manoeuvre, through the station's own loop ------------------


class Bench:
    """One drone of a :class:`Runtime` on ``url``, flying bench references."""

    def __init__(self, rt: Runtime, drone) -> None:
        self.rt, self.d = rt, drone
        self.ticks: list[Tick] = []
        self._seen = True
        rt.listeners.append(self._on_tick)

    def _on_tick(self, tel) -> None:
        if tel.drone == self.d.name and tel.position is not None and tel.setpoint is not None \
                and self.d.phase == "flying" and self.d.reference is not None:
            self.ticks.append(Tick(tel.t, tuple(tel.position), tel.yaw if tel.yaw is not None else math.nan,
                                   tuple(tel.setpoint), self._seen))

    async def follow(self, reference, seconds: float, pose_filter=None) -> list[Tick]:
        """Fly ``reference`` (its time from now) for ``seconds`` s; the ticks of that phase."""
        clock = self.rt.clock
        t0 = clock.now()
        n0 = len(self.ticks)

        def seen(t, pose):
            out = pose_filter(t, pose) if pose_filter is not None else pose
            self._seen = out is not None
            return out
        self.d.pose_filter = seen
        self.d.reference = lambda t: reference(t - t0)[:2]
        await clock.sleep(seconds)
        return self.ticks[n0:]

    def here(self):
        p = self.d.drone_pose(self.rt.world(self.rt.clock.now()))
        return p.position, p.heading


async def station_on(url: str, cfg: ControlConfig, drone: str = "D1") -> Bench:
    """A runtime with one drone on ``url`` flown with ``cfg``, its pose from the vehicle."""
    clock = Clock(1.0)
    vehicle = await Vehicle.connect(url, timeout=10.0)
    dc = DroneConfig(drone, drone, "", url)
    rt = Runtime(StationConfig(drones=(dc,), actors=()), load_config(), clock, stream_slack=SLACK)
    d = rt.add_drone(dc, vehicle)
    thrust = d.control_config.thrust_mode
    d.control_config = replace(cfg, dt=d.control_config.dt, thrust_mode=thrust or cfg.thrust_mode)
    d.controller = make_controller(d.control_config)
    rt.vehicle_pose = {drone}
    await rt.start()
    for _ in range(100):
        if drone in rt.world(clock.now()).bodies:
            break
        await clock.sleep(0.05)
    return Bench(rt, d)


async def fly_everything(url: str, cfg: ControlConfig, short: bool = False) -> dict:
    """Take off, then: 2 m step, circle, circle with latency + noise, circle with 0.5 s of
    mocap loss, 90 deg course step, a step across +-180 deg. ``short``: the step and the
    circle only. Returns the scores."""
    out: dict = {}
    bench = await station_on(url, cfg)
    rt, d = bench.rt, bench.d
    try:
        reply = await rt.execute("takeoff 2.0", d.name)
        assert reply.ok, reply.message
        n_events = len(rt.events)  # what comes after take-off counts
        for _ in range(200):
            if bench.here()[0][2] > 1.85:
                break
            await rt.clock.sleep(0.05)
        # to where the manoeuvres fit inside the geofence (the supervisor watches them too)
        (x0, y0, z), c0 = (-1.0, 0.0, 2.0), bench.here()[1]
        await bench.follow(hold((x0, y0, z), c0), 5.0)
        ticks = await bench.follow(hold((x0 + 2.0, y0, z), c0), 4.0)
        out["step"] = step_score(ticks, x0 + 2.0)
        out["step_cross_axis"] = max(abs(tk.position[1] - y0) for tk in ticks)
        center = (x0, y0)
        ticks = await bench.follow(circle(center, z, c0), 3.0 + LAP)
        out["circle"] = rms(track_error(tk) for tk in ticks if tk.t - ticks[0].t > 3.0)
        if not short:
            phase = W * (3.0 + LAP)
            ticks = await bench.follow(circle(center, z, c0, phase), LAP, pose_filter=Latency(0.020, 0.01))
            out["latency"] = rms(track_error(tk) for tk in ticks if tk.t - ticks[0].t > 1.0)
            out["latency_max"] = max(track_error(tk) for tk in ticks)
            phase += W * LAP
            start = rt.clock.now() + 3.0
            ticks = await bench.follow(circle(center, z, c0, phase), 8.0, pose_filter=Loss(start, 0.5))
            lost = [tk for tk in ticks if start + 0.03 <= tk.t < start + 0.5]
            out["loss_frames_used"] = sum(tk.seen for tk in lost)
            out["loss_max"] = max(track_error(tk) for tk in ticks if tk.t >= start)
            out["loss_after"] = rms(track_error(tk) for tk in ticks if tk.t >= start + 3.5)
            out["loss_before"] = rms(track_error(tk) for tk in ticks if tk.t < start)
            here = ticks[-1].setpoint
            await bench.follow(hold(here, c0), 1.5)
            ticks = await bench.follow(hold(here, wrap_pi(c0 + math.pi / 2)), 3.0)
            out["course"] = course_score(ticks, c0, c0 + math.pi / 2)
            out["course_drift"] = max(math.dist(tk.position, here) for tk in ticks)
            before = wrap_pi(c0 + math.radians(150))
            await bench.follow(hold(here, before), 2.5)
            after = wrap_pi(before + math.radians(60))  # across +-180 when c0 ~ 0
            ticks = await bench.follow(hold(here, after), 3.0)
            out["across"] = course_score(ticks, before, after)
            out["across_crosses"] = (abs(before) > math.pi / 2 and abs(after) > math.pi / 2
                                     and before * after < 0)
        out["fault"] = d.stream_fault
        out["events"] = [e[3] for e in rt.events[n_events:] if e[2] in ("warning", "error")]
        out["late"], out["ticks"] = d.stats.deadline_misses, d.stats.ticks
        d.reference = None
        await rt.execute("land", d.name)
    finally:
        await rt.stop()
    return out


@pytest.fixture(scope="module")
def sitl_config(tmp_path_factory):
    d = tmp_path_factory.mktemp("sitl")
    (d / "sitl.toml").write_text("[ardupilot]\nready_delay_s = 0.2\n[px4]\nready_delay_s = 0.2\n")
    return d


@pytest.fixture(scope="module")
def all_flights(sitl_config):
    """Every flight at once, each on its own fake: both controllers on ArduPilot (every
    manoeuvre), and both on PX4's thrust (the step and the circle) on the model the runtime
    picks for PX4 (config/control.toml [px4], fitted to the recorded PX4; the
    identification flight itself is tests/test_identify.py's). {(autopilot, name): scores}."""
    px4 = load_control_config(None, "px4")
    model = {"tau": px4.tau, "k": px4.k, "tau_tilt": px4.tau_tilt}
    flights = [(a, n) for a in ("ardupilot", "px4") for n in CONTROLLERS]
    fakes = {f: FakeProcess(f[0], sitl_config) for f in flights}
    try:
        async def every():
            cfgs = {("ardupilot", n): replace(load_control_config(), controller=n) for n in CONTROLLERS}
            cfgs.update({("px4", n): replace(load_control_config(), controller=n, thrust_mode=True, hover_thrust=0.5,
                                             **model, **(PX4_PID if n == "pid" else {}))
                         for n in CONTROLLERS})
            results = await asyncio.gather(*(fly_everything(fakes[f].url, cfgs[f], short=f[0] == "px4")
                                             for f in flights))
            return dict(zip(flights, results))
        results = asyncio.run(asyncio.wait_for(every(), 150))
    finally:
        for f in fakes.values():
            f.close()
    for (a, name), r in results.items():
        print(f"\n{a} {name}: {r}")
    return model, results


@pytest.fixture(scope="module")
def ardupilot_flights(all_flights):
    """Both controllers' flights on ArduPilot fakes: {name: scores}."""
    return {n: all_flights[1]["ardupilot", n] for n in CONTROLLERS}


def check_flight(r: dict) -> None:
    assert r["fault"] is None, r["fault"]
    # no brake, divergence, landing or stream stop on the way (a mocap hold of a tick or two,
    # when this shared machine delays the vehicle's pose past 0.15 s, is the supervisor doing
    # its job, not the controller's fault)
    bad = [e for e in r["events"] if any(w in e for w in ("diverging", "braking", "landing", "stream stopped",
                                                          "response"))]
    assert not bad, r["events"]
    assert r["late"] < 0.10 * r["ticks"], r  # the loop really ran at 50 Hz


@pytest.mark.parametrize("name", CONTROLLERS)
def test_2m_step_settles_within_5_percent_in_3_s_under_10_percent_overshoot(ardupilot_flights, name):
    r = ardupilot_flights[name]
    check_flight(r)
    overshoot, settle = r["step"]
    assert overshoot < 0.10 and settle < 3.0, (overshoot, settle)
    assert r["step_cross_axis"] < 0.10


@pytest.mark.parametrize("name", CONTROLLERS)
def test_circle_rms_under_10_cm(ardupilot_flights, name):
    assert ardupilot_flights[name]["circle"] < 0.10


@pytest.mark.parametrize("name", CONTROLLERS)
def test_circle_with_20_ms_latency_and_1_cm_noise_under_15_cm(ardupilot_flights, name):
    r = ardupilot_flights[name]
    assert r["latency"] < 0.15 and r["latency_max"] < 0.30, r


@pytest.mark.parametrize("name", CONTROLLERS)
def test_half_a_second_of_mocap_loss_stays_within_30_cm_and_recovers(ardupilot_flights, name):
    r = ardupilot_flights[name]
    assert r["loss_frames_used"] == 0  # it really flew blind
    assert r["loss_max"] < 0.30, r
    assert r["loss_after"] < max(0.10, 1.5 * r["loss_before"]), r


@pytest.mark.parametrize("name", CONTROLLERS)
def test_90_degree_course_step_settles_under_2_s(ardupilot_flights, name):
    r = ardupilot_flights[name]
    settle, lo, hi = r["course"]
    assert settle < 2.0, r["course"]
    assert lo > -0.05 and hi < math.pi / 2 * 1.10  # one way, under 10 % overshoot
    assert r["course_drift"] < 0.15


@pytest.mark.parametrize("name", CONTROLLERS)
def test_course_step_across_180_degrees_goes_the_short_way(ardupilot_flights, name):
    r = ardupilot_flights[name]
    assert r["across_crosses"]
    settle, lo, hi = r["across"]
    # +60 deg through +-180: never turned the long way (-300 deg), settled
    assert lo > -math.radians(5) and hi < math.radians(66), r["across"]
    assert settle < 2.0, r["across"]


# --- PX4: thrust, on the PX4 airframe (strong drag) identified first ---------------------


#: The PID tuned for the PX4 airframe (in config, as a user would for this vehicle): its drag
#: (tau ~1 s) must come from the velocity loop; gentler than a drag-free tuning for its 0.25 s tilt lag.
PX4_PID = dict(pid_pos_p=2.0, pid_vel_p=4.0, pid_vel_i=2.0, pid_vel_imax=2.0)


@pytest.fixture(scope="module")
def px4_flights(all_flights):
    """The 2 m step and the circle on PX4's thrust: (model, {name: scores})."""
    model, results = all_flights
    return model, {n: results["px4", n] for n in CONTROLLERS}


@pytest.mark.parametrize("name", CONTROLLERS)
def test_px4_thrust_step_and_circle(px4_flights, name):
    model, results = px4_flights
    assert 0.5 < model["tau"] < 1.5  # SIH-like drag: 1.6 N s/m on 1.5 kg (plus the quadratic part)
    r = results[name]
    check_flight(r)
    overshoot, settle = r["step"]
    assert overshoot < 0.10 and settle < 3.0, (overshoot, settle)
    assert r["circle"] < 0.10, r["circle"]
