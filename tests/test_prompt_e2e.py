"""The director's prompt on the real runtime flying the simulated world, driven through
prompt_toolkit's pipe input: a session of sentences and commands, bad ones included."""

from __future__ import annotations

import asyncio

from prompt_toolkit.input import create_pipe_input
from prompt_toolkit.output import DummyOutput

from groundstation.flightlog import read_log
from groundstation.operator import run_prompt
from groundstation.sim import Simulation


def test_a_prompt_session_flies_a_shot_and_refuses_bad_lines(tmp_path):
    log = tmp_path / "prompt.gslog"

    async def body():
        async with Simulation("paper-1", speed=2.0, log_path=log) as sim:
            rt = sim.runtime
            printed: list[str] = []
            with create_pipe_input() as inp:
                prompt = asyncio.create_task(run_prompt(rt, input=inp, output=DummyOutput(),
                                                        history_file=tmp_path / "history", clock=sim.clock,
                                                        write=printed.append, refresh=0.05))

                async def say(text, cond, what, timeout=20.0):
                    inp.send_text(text)
                    end = asyncio.get_running_loop().time() + timeout
                    while not cond():
                        assert asyncio.get_running_loop().time() < end, f"{what}: {printed[-5:]}"
                        await asyncio.sleep(0.02)

                await say("takeoff 1.5\n", lambda: any("taking off" in p for p in printed), "takeoff")
                await sim.clock.sleep(3.0)
                await say("MS on A front\n", lambda: (rt.telemetry("D1").shot == "MS on A front"), "shot")
                await say("MS on A lfet\n", lambda: any("lfet" in p for p in printed), "bad PSL")
                await say("MS on Zed\n", lambda: any("Zed" in p for p in printed), "unknown actor")
                await say("D9: land\n", lambda: any("unknown drone" in p for p in printed), "unknown drone")
                await say("status\n", lambda: any("GUIDED_NOGPS" in p for p in printed), "status")
                await sim.clock.sleep(1.0)
                tel = rt.telemetry("D1")
                await say("land\n", lambda: rt.telemetry("D1").mode == "LAND", "land")
                inp.send_text("quit\n")
                replies = await asyncio.wait_for(prompt, 10)
            return printed, replies, tel

    printed, replies, tel = asyncio.run(asyncio.wait_for(body(), 120))
    assert tel.shot == "MS on A front" and tel.armed  # the bad lines left the shot flying
    assert [r.ok for r in replies if r.line.startswith("MS on")] == [True, False, False]
    ops = [r for r in read_log(log).records if r["kind"] == "operator"]
    assert [o["line"] for o in ops][:3] == ["takeoff 1.5", "MS on A front", "MS on A lfet"]
    assert (tmp_path / "history").read_text().count("MS on A front") == 1


def test_replies_name_their_drone_once(tmp_path):
    """The runtime's messages used to start with the drone's name and the prompt put it in
    front again (``D1: D1: landing``): the name's one home is ``Reply.drone``, and each
    display adds it once. Flown through take-off, a shot, hold, land and refused lines."""

    async def body():
        async with Simulation("paper-1", speed=2.0, log_path=tmp_path / "once.gslog") as sim:
            rt = sim.runtime
            printed: list[str] = []
            with create_pipe_input() as inp:
                prompt = asyncio.create_task(run_prompt(rt, input=inp, output=DummyOutput(), clock=sim.clock,
                                                        write=printed.append, refresh=0.05))

                async def say(text, what, timeout=20.0):
                    count = len(printed)
                    inp.send_text(text + "\n")
                    end = asyncio.get_running_loop().time() + timeout
                    while len(printed) == count:
                        assert asyncio.get_running_loop().time() < end, f"{what}: {printed[-5:]}"
                        await asyncio.sleep(0.02)

                await say("MS on A front", "refused before take-off")
                await say("takeoff 1.5", "takeoff")
                await sim.clock.sleep(3.0)
                await say("MS on A front", "shot")
                await say("MS on Zed", "unknown actor")
                await say("hold", "hold")
                await say("drone D1", "drone")
                await say("land", "land")
                inp.send_text("quit\n")
                replies = await asyncio.wait_for(prompt, 10)
            return printed, replies

    printed, replies = asyncio.run(asyncio.wait_for(body(), 120))
    by_line = {r.line: r for r in replies}
    assert by_line["takeoff 1.5"].ok and by_line["hold"].ok and by_line["land"].ok, replies
    assert [r.ok for r in replies if r.line.startswith("MS on")] == [False, True, False]
    for r in replies:  # the runtime's own messages leave the name to Reply.drone
        assert r.drone == "D1" and not r.message.startswith("D1"), r
    assert not [p for p in printed if "D1: D1:" in p], printed
    shown = {p for p in printed if p.startswith(("D1: ", "error: D1: "))}
    for want in ("D1: taking off to 1.50 m", "D1: MS on A front", "D1: selected",
                 "error: D1: not flying: take off first"):
        assert want in shown, (want, printed)
    # flown down to min_height first, giving way, then LAND
    assert any(p.startswith("D1: landing") for p in shown), printed
    assert any(p.startswith("D1: holding at (") for p in printed), printed
