"""The director's prompt: command-line parsing, help, completion, the status line, and a
whole session driven through prompt_toolkit's pipe input against a small recording Station."""

from __future__ import annotations

import asyncio
import math

import pytest
from prompt_toolkit.input import create_pipe_input
from prompt_toolkit.output import DummyOutput

from groundstation.operator import (
    CONTROLS,
    Control,
    OperatorError,
    Psl,
    completions,
    format_command,
    format_status,
    help_text,
    parse_line,
    run_prompt,
)
from groundstation.psl import PSLError, parse
from groundstation.psl.parser import VOCABULARY
from groundstation.telemetry import Reply, Scene, Telemetry

DRONES = ("D1", "D2")


class RecordingStation:
    """A Station that records each executed line, answers PSL like a director would
    (parse errors and unknown actors fail), and ticks a fake control loop meanwhile."""

    def __init__(self, actors=("A", "B")):
        self._drones = list(DRONES)
        self._actors = list(actors)
        self._selected = "D1"
        self.calls: list[tuple[str, str]] = []
        self.ticks = 0
        self.safety = "ok"
        self.warnings: tuple[str, ...] = ()

    @property
    def drones(self):
        return self._drones

    @property
    def actors(self):
        return self._actors

    @property
    def selected(self):
        return self._selected

    async def execute(self, line: str, drone: str | None = None) -> Reply:
        drone = drone or self._selected
        self.calls.append((drone, line))
        cmd = parse_line(line, self._drones, drone)  # the runtime parses with the same function
        if isinstance(cmd, Psl):
            try:
                shot = parse(cmd.sentence)
            except PSLError as e:
                return Reply(False, str(e), drone, line)
            names = {s.name for c in shot.compositions for s in c.subjects}
            unknown = sorted(names - set(self._actors))
            if unknown:
                return Reply(False, f"unknown actor {unknown[0]!r}", drone, line)
            return Reply(True, f"shot: {cmd.sentence}", drone, line)
        if cmd.name == "drone":
            self._selected = cmd.args[0]
        if cmd.name == "takeoff" and drone == "D2":
            return Reply(False, "take-off refused: D2 is disarmed", drone, line)
        return Reply(True, f"{cmd.name} ok", drone, line)

    def telemetry(self, drone: str) -> Telemetry | None:
        return Telemetry(t=self.ticks * 0.02, drone=drone, mode="GUIDED_NOGPS", armed=True, link_ok=True,
                         mocap_ok=True, battery=0.8, safety=self.safety, warnings=self.warnings)

    def scene(self) -> Scene:
        return Scene(t=0.0, arena=(8.0, 6.0, 3.0))

    async def loop(self) -> None:
        while True:
            self.ticks += 1
            await asyncio.sleep(0.01)


# --- parse_line ------------------------------------------------------------


@pytest.mark.parametrize("line, expected", [
    ("MS on A 34left screencenter", Psl("D1", "MS on A 34left screencenter")),
    ("D2: MS on A", Psl("D2", "MS on A")),
    ("d2 : close up on B", Psl("D2", "close up on B")),
    ("hold to MS on B", Psl("D1", "hold to MS on B")),
    ("hold", Control("D1", "hold")),
    ("ARM", Control("D1", "arm")),
    ("D2: disarm", Control("D2", "disarm")),
    ("takeoff", Control("D1", "takeoff")),
    ("takeoff 1.2", Control("D1", "takeoff", (1.2,))),
    ("takeoff 1.5 m", Control("D1", "takeoff", (1.5,))),
    ("land", Control("D1", "land")),
    ("drone D2", Control("D1", "drone", ("D2",))),
    ("camera d2", Control("D1", "camera", ("D2",))),
    ("record start", Control("D1", "record", ("start",))),
    ("record STOP", Control("D1", "record", ("stop",))),
    ("kill", Control("D1", "kill")),
    ("D2: kill confirm", Control("D2", "kill", ("confirm",))),
    ("status", Control("D1", "status")),
    ("help", Control("D1", "help")),
    ("help takeoff", Control("D1", "help", ("takeoff",))),
    ("script shots/paper 1.txt", Control("D1", "script", ("shots/paper 1.txt",))),
    ("wait 3s", Control("D1", "wait", (3.0,))),
    ("wait 0.5 seconds", Control("D1", "wait", (0.5,))),
])
def test_parse_line(line, expected):
    assert parse_line(line, DRONES, "D1") == expected


@pytest.mark.parametrize("line, message", [
    ("D9: MS on A", "unknown drone 'D9' (known: D1, D2)"),
    ("drone D9", "drone: unknown drone 'D9' (known: D1, D2)"),
    ("lnad", "unknown command 'lnad' (type help); did you mean 'land'?"),
    ("fly me to the moon", "unknown command 'fly'"),
    ("takeoff high", "takeoff: 'high' is not a height in metres"),
    ("takeoff -2", "takeoff: the height must be positive"),
    ("takeoff nan", "is not a height"),
    ("wait soon", "wait: 'soon' is not a time in seconds"),
    ("arm now", "arm takes nothing after it"),
    ("record", "record: say 'record start' or 'record stop'"),
    ("kill now", "kill: only 'kill' (asks) or 'kill confirm'"),
    ("D1:", "nothing after 'D1:'"),
    ("   ", "empty line"),
    ("camera", "camera: give one drone name"),
])
def test_parse_line_errors_are_one_line(line, message):
    with pytest.raises(OperatorError) as err:
        parse_line(line, DRONES, "D1")
    assert message in str(err.value) and "\n" not in str(err.value)


def test_bad_psl_is_left_to_the_director():
    # a sentence that starts like PSL but is wrong further on is still PSL: the director
    # gives its column-precise error
    assert parse_line("MS on A lfet", DRONES, "D1") == Psl("D1", "MS on A lfet")


def test_format_command_round_trips():
    for line in ("takeoff 1.2", "wait 2.5s", "record start", "kill confirm", "drone D2", "MS on A", "land"):
        cmd = parse_line(line, DRONES, "D1")
        assert parse_line(format_command(cmd), DRONES, "D1") == cmd


def test_help_lists_every_command_and_the_grammar_vocabulary():
    text = help_text()
    for usage, _ in CONTROLS.values():
        assert usage in text
    for words in VOCABULARY.values():
        for w in words:
            assert w in text
    assert "OTS" in text and "over" in text and help_text("takeoff").startswith("takeoff [HEIGHT]")
    assert "no help on 'x'" in help_text("x")


def test_completion_words():
    st = RecordingStation()
    assert {"arm", "takeoff", "D1:", "D2:", "MS", "cut"} <= set(completions(st, ""))
    assert completions(st, "t") == ["takeoff", "traj", "then", "tilt", "to", "track"]
    assert completions(st, "traj ") == ["load", "fly", "list"]
    assert set(completions(st, "MS on ")) >= {"A", "B", "front", "screenleft"}
    assert completions(st, "MS on A 34") == ["34backleft", "34backright", "34left", "34right"]
    assert completions(st, "drone ") == ["D1", "D2"]
    assert completions(st, "record s") == ["start", "stop"]
    assert completions(st, "D2: la") == ["land"]
    assert completions(st, "land ") == []


def test_status_line_from_telemetry():
    tel = Telemetry(t=3.0, drone="D1", mode="GUIDED_NOGPS", armed=True, link_ok=True, mocap_ok=True,
                    battery=0.83, distance_to_setpoint=0.123, yaw=math.radians(30), pitch=math.radians(-4),
                    roll=0.0, framing_error=0.0412, in_frame=True, shot="MS on A", shot_progress=0.5,
                    safety="hold", deadline_misses=2)
    line = format_status(tel)
    for part in ("D1", "GUIDED_NOGPS armed", "bat 83%", "to setpoint 0.12 m", "yaw +30 pitch -4 roll +0 deg",
                 "framing err 0.041 in frame", "shot 'MS on A' 50%", "safety hold", "late ticks 2"):
        assert part in line
    assert "LINK LOST" in format_status(Telemetry(t=0, drone="D2"))
    assert format_status(None, "D2") == "D2: no telemetry yet"


# --- the prompt through prompt_toolkit's pipe input ---------------------------


async def until(cond, what: str, steps: int = 500) -> None:
    for _ in range(steps):
        if cond():
            return
        await asyncio.sleep(0.01)
    raise AssertionError(f"never happened: {what}")


def test_prompt_session_of_sentences_and_commands(tmp_path):
    script = tmp_path / "take.txt"
    script.write_text("# a tiny take\nMS on A\nwait 0.01s\nD2: land\n")
    history = tmp_path / "history"

    async def session():
        st = RecordingStation()
        loop = asyncio.create_task(st.loop())
        printed: list[str] = []
        with create_pipe_input() as inp:
            prompt = asyncio.create_task(run_prompt(st, input=inp, output=DummyOutput(), history_file=history,
                                                    write=printed.append, refresh=0.02))

            async def say(text: str, cond, what: str):
                inp.send_text(text)
                await until(cond, what)

            n = lambda: len(st.calls)  # noqa: E731
            await say("arm\n", lambda: n() == 1, "arm")
            await say("takeoff 1.2\n", lambda: n() == 2, "takeoff")
            await say("MS on A 34left screencenter\n", lambda: n() == 3, "a sentence")
            ticks = st.ticks
            await say("MS on A lfet\n", lambda: n() == 4, "bad PSL")            # the director's error
            await say("MS on Zed\n", lambda: n() == 5, "unknown actor")
            await say("D2: takeoff\n", lambda: n() == 6, "take-off refused")
            await say("D9: land\n", lambda: any("unknown drone" in p for p in printed), "unknown drone")
            await say("lnad\n", lambda: any("did you mean 'land'" in p for p in printed), "typo")
            await say("status\n", lambda: any("GUIDED_NOGPS armed" in p for p in printed), "status")
            await say("help\n", lambda: any("shot size:" in p for p in printed), "help")
            st.safety = "hold"
            st.warnings = ("battery 24%",)
            await until(lambda: any("safety ok -> hold" in p for p in printed), "the safety change shown")
            inp.send_text("kill\n")  # asks; the answer is the next line
            await say("no\n", lambda: any("kill cancelled" in p for p in printed), "kill cancelled")
            assert not any("kill" in line for _, line in st.calls)
            inp.send_text("kill\n")
            await say("yes\n", lambda: ("D1", "kill confirm") in st.calls, "kill confirmed")
            await say(f"script {script}\n", lambda: any("done: 2 lines" in p for p in printed), "script")
            await say("script nothere.txt\n", lambda: any("cannot read the script" in p for p in printed),
                      "missing script")
            await say("drone D2\n", lambda: st.selected == "D2", "drone switch")
            await say("hold\n", lambda: st.calls[-1] == ("D2", "hold"), "hold on D2")
            await say("quit\n", prompt.done, "quit")
        replies = prompt.result()
        loop.cancel()
        return st, printed, replies, ticks

    st, printed, replies, ticks = asyncio.run(session())
    assert st.calls[:6] == [("D1", "arm"), ("D1", "takeoff 1.2"), ("D1", "MS on A 34left screencenter"),
                            ("D1", "MS on A lfet"), ("D1", "MS on Zed"), ("D2", "takeoff")]
    assert ("D1", "MS on A") in st.calls and ("D2", "land") in st.calls  # the script's lines
    assert st.calls.count(("D1", "kill confirm")) == 1
    errors = [p for p in printed if p.startswith("error:")]
    assert all("\n" not in e for e in errors)
    assert any("'lfet'" in e for e in errors) and any("unknown actor 'Zed'" in e for e in errors)
    assert any("take-off refused" in e for e in errors)
    assert any("warning: D1: battery 24%" in p for p in printed)
    # the loop kept ticking through the bad lines
    assert st.ticks > ticks
    assert [r.ok for r in replies[:3]] == [True, True, True]
    assert "MS on A 34left screencenter" in history.read_text()


@pytest.mark.parametrize("case", ["unwritable from the start", "fails while typing"])
def test_a_history_that_cannot_be_written_never_breaks_the_prompt(tmp_path, case):
    """Issue 13: a history file that could not be opened raised from prompt_toolkit's key
    handler on every line. Here its folder cannot be made (its parent is a file), or is
    removed after the prompt started: the lines still run, the history is kept in memory
    (Up still recalls them), and that is said once."""
    import shutil
    if case == "unwritable from the start":
        (tmp_path / "afile").write_text("")
        history = tmp_path / "afile" / "logs" / ".history"
    else:
        history = tmp_path / "logs" / ".history"

    async def session():
        st = RecordingStation()
        printed: list[str] = []
        with create_pipe_input() as inp:
            prompt = asyncio.create_task(run_prompt(st, input=inp, output=DummyOutput(), history_file=history,
                                                    write=printed.append, refresh=0.02))
            if case == "fails while typing":
                await until(history.exists, "the history file made")
                shutil.rmtree(history.parent)
            inp.send_text("arm\n")
            await until(lambda: len(st.calls) == 1, "arm")
            inp.send_text("land\n")
            await until(lambda: len(st.calls) == 2, "land")
            inp.send_text("\x1b[A\x1b[A\r")  # Up twice recalls 'arm' from the in-memory history
            await until(lambda: len(st.calls) == 3, "recalled")
            inp.send_text("quit\n")
            await asyncio.wait_for(prompt, 5)
        return st, printed

    st, printed = asyncio.run(session())
    assert st.calls == [("D1", "arm"), ("D1", "land"), ("D1", "arm")]
    said = [p for p in printed if "kept in memory" in p]
    assert len(said) == 1 and str(history) in said[0] and "\n" not in said[0], printed


def test_prompt_ends_at_end_of_input():
    async def session():
        st = RecordingStation()
        with create_pipe_input() as inp:
            inp.send_text("land\n")
            task = asyncio.create_task(run_prompt(st, input=inp, output=DummyOutput(), write=lambda s: None))
            await until(lambda: st.calls, "land")
            inp.close()
            return await asyncio.wait_for(task, 5.0), st

    replies, st = asyncio.run(session())
    assert st.calls == [("D1", "land")] and replies[0].ok


def test_prompt_prints_the_runtimes_events_through_its_listeners():
    class EventStation(RecordingStation):
        def __init__(self):
            super().__init__()
            self.event_listeners = []

    async def session():
        st = EventStation()
        printed: list[str] = []
        with create_pipe_input() as inp:
            task = asyncio.create_task(run_prompt(st, input=inp, output=DummyOutput(), write=printed.append))
            await until(lambda: st.event_listeners, "listening")
            for fn in st.event_listeners:
                fn(1.0, "D1", "error", "drone mocap lost for 0.50 s: landing")
                fn(1.5, None, "info", "zenoh commands on")
            inp.send_text("quit\n")
            await asyncio.wait_for(task, 5.0)
        return st, printed

    st, printed = asyncio.run(session())
    assert printed == ["error: D1: drone mocap lost for 0.50 s: landing", "zenoh commands on"]
    assert st.event_listeners == []  # unsubscribed at the end
