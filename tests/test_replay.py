"""``groundstation replay``: a recorded take flown in lock-step on virtual time.

World (SITL fake, NatNet fake streaming the take) and station share one process and one
virtual clock, over loopback sockets: the same take, script and seed give the same
setpoint log, tick for tick, whatever the machine's load.
"""

from __future__ import annotations

import asyncio
import subprocess
import sys
from pathlib import Path

from groundstation.clock import VirtualTimeLoop, monotonic, run_virtual
from groundstation.flightlog import read_log
from groundstation.sim import run_lockstep

TAKE = Path(__file__).parent / "data" / "paper2_take.gsrec"
SCRIPT = "takeoff 1.6\nwait 3s\nMS on A 34left\nwait 5s\nland\nwait 2s\n"


def _setpoints(path):
    return [(r["t"], r["setpoint"], r["command"]) for r in read_log(path).records if r["kind"] == "tick"]


def test_virtual_time_jumps_to_the_next_timer():
    async def body():
        t0 = monotonic()
        await asyncio.sleep(3600.0)
        return monotonic() - t0

    assert run_virtual(body()) == 3600.0
    assert isinstance(VirtualTimeLoop(), asyncio.AbstractEventLoop)


def test_replaying_a_take_with_the_same_seed_gives_an_identical_setpoint_log(tmp_path):
    logs = []
    for i in range(2):
        log = tmp_path / f"run{i}.gslog"
        out = run_virtual(run_lockstep("paper-2", script=SCRIPT, seed=3, log_path=log, take=str(TAKE)))
        assert all(r["ok"] for r in out["replies"]), out["replies"]
        assert out["deadline_misses"] == 0
        logs.append(_setpoints(log))
    assert len(logs[0]) > 400
    assert logs[0] == logs[1]
    moving = [c for _, _, c in logs[0] if c is not None and abs(c["pitch"]) > 1e-3]
    assert moving, "the drone flew the shot"


def test_replay_command_line(tmp_path):
    log = tmp_path / "cli.gslog"
    out = subprocess.run([sys.executable, "-m", "groundstation", "replay", str(TAKE), "--log", str(log)],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "in frame" in out.stdout and log.exists()
    bad = subprocess.run([sys.executable, "-m", "groundstation", "replay", str(tmp_path / "none.gsrec")],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "no such file" in bad.stderr
