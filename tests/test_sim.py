"""End to end: ``groundstation sim`` over real MAVLink (TCP) and NatNet (UDP) sockets.

The world (SITL fake, NatNet fake, scripted actors) runs in its own process; this test's
process is the ground station, exactly as ``fly`` runs it. Faster than real time
(``SPEED``); every number is in scene time. Fault tests inject through the world's
stdin (fakes/world.py) or stall this process's own loop, and read the flight log.
"""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
import time

import pytest

from groundstation.flightlog import read_log
from groundstation.sim import Simulation, run_simulation

SPEED = 2.0
#: over real sockets in real time (x2), the crossing actors (the hardest to keep framed);
#: paper-1 flies the same way as the README's main job (tests/test_readme.py), and every
#: paper scenario flies lock-step on both personalities and cameras, also over loopback
#: sockets (tests/test_closed_loop_*.py)
SCENARIOS = ["paper-4"]
# RMS framing error bound (screen units), measured through the fixed camera as mounted (it
# tilts with the body): paper-4's actors walk through each other's line, so "A left of B"
# needs the camera on the far side within seconds (physical lag; the kinematic rehearsal
# with a perfect drone has 0.37 RMS there), and the actors leave the frame for a moment.
FRAMING_RMS = {"paper-1": 0.2, "paper-2": 0.25, "paper-3": 0.2, "paper-4": 0.4}
IN_FRAME = {"paper-4": 0.95}


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_the_papers_experiments_keep_the_actors_framed_and_safe(scenario, tmp_path):
    log = tmp_path / f"{scenario}.gslog"
    s = asyncio.run(run_simulation(scenario, script=None, speed=SPEED, log_path=log))
    print(json.dumps({k: v for k, v in s.items() if k not in ("replies", "events")}))
    assert all(r["ok"] for r in s["replies"]), s["replies"]
    assert s["in_frame_ratio"] >= IN_FRAME.get(scenario, 0.97), s
    assert s["framing_error_rms"] < FRAMING_RMS[scenario], s
    assert s["min_actor_distance_m"] >= 1.0 - 0.05, s  # the safety radius, with the tracking error
    assert not s["left_arena"], s
    assert s["tracking_error_rms_m"] < 0.3, s
    kinds = {r["kind"] for r in read_log(log).records}
    assert {"header", "tick", "operator"} <= kinds


async def _airborne(sim: Simulation, height: float = 1.5) -> None:
    rt = sim.runtime
    reply = await rt.execute(f"takeoff {height}")
    assert reply.ok, reply
    for _ in range(400):
        tel = rt.telemetry("D1")
        if tel is not None and tel.position is not None and tel.position[2] > height - 0.1:
            return
        await sim.clock.sleep(0.05)
    raise AssertionError(f"never reached {height} m: {rt.telemetry('D1')}; events {_events(sim)}")


def _events(sim: Simulation) -> list[str]:
    return [f"{lvl}: {msg}" for _, _, lvl, msg in sim.runtime.events]


def _fly_fault(tmp_path, inject, seconds: float = 3.0, config=None, speed: float = SPEED):
    """Take off, hover, run ``inject(sim)``, fly ``seconds`` more; events, phase, log records."""
    log = tmp_path / "fault.gslog"

    async def body():
        async with Simulation("paper-1", speed=speed, log_path=log,
                              config_dir=str(config) if config else None) as sim:
            await _airborne(sim)
            await sim.clock.sleep(1.0)
            await inject(sim)
            await sim.clock.sleep(seconds)
            d = sim.runtime.drone_loops["D1"]
            return _events(sim), d.phase, sim.runtime.telemetry("D1")

    events, phase, tel = asyncio.run(asyncio.wait_for(body(), 120))
    logged = [r["message"] for r in read_log(log).records if r["kind"] == "event"]
    return events, phase, tel, logged


def _occlude(ms: int):
    async def inject(sim):
        answer = await sim.world_control(f"occlude drone1 {ms / 1000 * 1:.3f}")
        assert answer.startswith("ok"), answer
    return inject


def test_a_50_ms_mocap_drop_keeps_flying_and_a_200_ms_one_holds_then_flies_on(tmp_path):
    """One flight: a 50 ms drop, 2 s of flight, then a 200 ms drop."""
    seen: dict = {}

    async def inject(sim):
        await _occlude(50)(sim)
        await sim.clock.sleep(2.0)
        seen["after_50"] = list(_events(sim)), sim.runtime.drone_loops["D1"].phase
        await _occlude(200)(sim)
    events, phase, tel, logged = _fly_fault(tmp_path, inject, 2.0)
    events_50, phase_50 = seen["after_50"]
    assert phase_50 == "flying"  # (a scheduling hiccup of this process may hold a tick or two: not asserted)
    assert not any("landing" in e for e in events_50), events_50
    assert any("mocap lost" in e and "holding" in e for e in events), events
    assert any("mocap back" in e for e in events), events
    assert phase == "flying" and not any("landing" in e for e in events), events
    assert any("mocap lost" in m for m in logged)


def test_a_1000_ms_mocap_drop_holds_then_lands(tmp_path):
    events, phase, tel, logged = _fly_fault(tmp_path, _occlude(1000), 4.0)
    assert any("holding" in e for e in events) and any("landing" in e for e in events), events
    assert phase in ("landing", "ground")
    assert any("landing" in m for m in logged)


@pytest.mark.parametrize("kind", ["nan", "freeze"])
def test_a_nan_or_frozen_drone_pose_holds_then_lands(tmp_path, kind):
    async def inject(sim):
        assert (await sim.world_control(f"{kind} drone1 2.0")).startswith("ok")
    events, phase, tel, logged = _fly_fault(tmp_path, inject, 4.0)
    assert any("landing" in e for e in events), events
    assert phase in ("landing", "ground")


def test_autopilot_link_loss_stops_streaming_and_says_what_the_autopilot_does(tmp_path):
    async def inject(sim):
        assert (await sim.world_control("link D1 down")).startswith("ok")
    events, phase, tel, logged = _fly_fault(tmp_path, inject, 8.0)  # the link-loss timeout is 3 wall s
    assert any("link lost" in e and "GUIDED_NOGPS" in e for e in events), events
    assert any("link lost" in m for m in logged)


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_an_event_loop_stall_of_100_ms_holds_then_resumes(tmp_path, autopilot):
    config = None
    if autopilot == "px4":  # the same scene with a PX4 drone: its hold is AUTO.LOITER, then OFFBOARD again
        config = tmp_path / "config"
        config.mkdir()
        (config / "scenarios.toml").write_text('[paper-1.drones.D1]\nbody = "drone1"\nautopilot = "px4"\n')

    async def inject(sim):
        time.sleep(0.1)  # the whole ground station stops for 100 ms
    # In real time, where the watchdog is flight's own (100 ms at 50 Hz); PX4 needs its
    # OFFBOARD warm-up (1.2 s) again before the mode comes back.
    events, phase, tel, logged = _fly_fault(tmp_path, inject, 2.0 if autopilot == "ardupilot" else 4.0,
                                            config=config, speed=1.0)
    assert any("stream stopped" in e for e in events), events
    assert any("resumed" in e for e in events), events
    assert phase == "flying" and tel.position[2] > 1.2
    assert tel.mode == ("OFFBOARD" if autopilot == "px4" else "GUIDED_NOGPS")
    assert any("stream stopped" in m for m in logged)


def test_low_battery_lands(tmp_path):
    async def inject(sim):
        assert (await sim.world_control("battery D1 0.1")).startswith("ok")
    events, phase, tel, logged = _fly_fault(tmp_path, inject, 3.0)
    assert any("battery" in e and "landing" in e for e in events), events
    assert phase in ("landing", "ground")


def test_a_bad_line_is_refused_and_the_shot_keeps_flying(tmp_path):
    async def body():
        async with Simulation("paper-1", speed=SPEED, log_path=tmp_path / "bad.gslog") as sim:
            rt = sim.runtime
            await _airborne(sim, 1.6)
            assert (await rt.execute("MS on A front")).ok
            await sim.clock.sleep(1.0)
            shot = rt.telemetry("D1").shot
            bad = [await rt.execute(line) for line in ("MS on Z", "XS on A", "D7: land", "takeoff -1", "kill")]
            await sim.clock.sleep(0.5)
            return shot, bad, rt.telemetry("D1")

    shot, bad, tel = asyncio.run(asyncio.wait_for(body(), 120))
    assert shot == "MS on A front" and tel.shot == shot and tel.armed
    assert [r.ok for r in bad] == [False] * 5
    assert "Z" in bad[0].message and "D7" in bad[2].message and "confirm" in bad[4].message


def test_sim_list_and_json_from_the_command_line():
    out = subprocess.run([sys.executable, "-m", "groundstation", "sim", "--list"], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0 and all(s in out.stdout for s in SCENARIOS)
    out = subprocess.run([sys.executable, "-m", "groundstation", "sim", "--scenario", "nope", "--json"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "nope" in out.stderr and "paper-1" in out.stderr


def test_sim_ui_without_a_terminal_is_operated_from_the_page_until_its_script_ends(tmp_path):
    """Issue 13: ``sim --ui`` with stdin not a terminal (a service, a container, ssh without
    a tty) ended at once ("Input is not a terminal"). Now the prompt is off, said once, the
    page is served while the scenario's script flies, and the run ends with its summary."""
    import socket
    import urllib.error
    import urllib.request
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    log = tmp_path / "ui.gslog"
    proc = subprocess.Popen([sys.executable, "-m", "groundstation", "sim", "--scenario", "paper-1", "--ui",
                             "--ui-port", str(port), "--speed", "2", "--log", str(log)],
                            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    page = None
    try:
        end = time.monotonic() + 60
        while page is None and proc.poll() is None and time.monotonic() < end:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=2) as r:
                    page = (r.status, r.read().decode("utf-8", "replace"))
            except (urllib.error.URLError, ConnectionError, TimeoutError):
                time.sleep(0.2)
        running_when_served = proc.poll() is None
        out, _ = proc.communicate(timeout=180)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert page is not None and page[0] == 200 and "Ground station" in page[1], out[-2000:]
    assert running_when_served, out[-2000:]
    assert proc.returncode == 0, out[-3000:]
    assert out.count("no terminal on stdin: the prompt is off; commands through the web page at "
                     f"http://127.0.0.1:{port}/") == 1, out
    assert "Input is not a terminal" not in out and "Traceback" not in out, out
    assert "scenario paper-1:" in out and "  refused: '" not in out, out  # the summary; every line taken
    ops = [r["line"] for r in read_log(log).records if r["kind"] == "operator"]
    assert ops[:2] == ["takeoff 1.6", "MS on A front"] and ops[-1] == "land", ops
