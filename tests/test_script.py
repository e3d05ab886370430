"""Scripts: parse_script's lines, prefixes and errors, and run_script on simulated time."""

from __future__ import annotations

import asyncio

import pytest

from groundstation.operator import ScriptError, ScriptLine, parse_script, read_script, run_script
from test_operator import RecordingStation

SCRIPT = """\
# paper experiment 1: one actor
arm
takeoff 1.2          # metres
at 2s: MS on A front
wait 3s
MS on A 34left screencenter in 4s
at 12.5 s: D2: land
"""


class SimClock:
    """Simulated time: sleeping advances it at once."""

    def __init__(self, t0: float = 100.0):
        self.t = t0
        self.sleeps: list[float] = []

    def now(self) -> float:
        return self.t

    async def sleep(self, dt: float) -> None:
        self.sleeps.append(dt)
        self.t += max(0.0, dt)
        await asyncio.sleep(0)


def test_parse_script_lines():
    assert parse_script(SCRIPT, "take.txt") == [
        ScriptLine(None, None, "arm", 2),
        ScriptLine(None, None, "takeoff 1.2", 3),
        ScriptLine(2.0, None, "MS on A front", 4),
        ScriptLine(None, 3.0, "wait 3s", 5),
        ScriptLine(None, None, "MS on A 34left screencenter in 4s", 6),
        ScriptLine(12.5, None, "D2: land", 7),
    ]


@pytest.mark.parametrize("text, message", [
    ("arm\nat soon: land\n", "s.txt:2: at: 'soon' is not a time in seconds"),
    ("at 5s: arm\nat 2s: land\n", "s.txt:2: at 2s comes before the earlier line's at 5s"),
    ("wait\n", "s.txt:1: wait: give a time"),
    ("wait 2 minutes\n", "s.txt:1: wait: '2 minutes' is not a time in seconds"),
    ("at 1s: wait 2s\n", "s.txt:1: 'at' and 'wait' on one line"),
    ("\n\nscript other.txt\n", "s.txt:3: 'script' cannot be used inside a script"),
    ("at 3s:   # nothing\n", "s.txt:1: nothing after 'at 3s:'"),
])
def test_parse_script_errors_name_file_and_line(text, message):
    with pytest.raises(ScriptError) as err:
        parse_script(text, "s.txt")
    assert str(err.value).startswith(message)


def test_read_script_missing_file(tmp_path):
    with pytest.raises(ScriptError, match=r"nope.txt: cannot read the script"):
        read_script(tmp_path / "nope.txt")


def test_run_script_keeps_time_and_order():
    st = RecordingStation()
    clock = SimClock()
    at: list[tuple[float, str]] = []

    async def go():
        orig = st.execute

        async def timed(line, drone=None):
            at.append((round(clock.now() - 100.0, 6), line))
            return await orig(line, drone)

        st.execute = timed
        return await run_script(st, parse_script(SCRIPT, "take.txt"), clock)

    replies = asyncio.run(go())
    assert at == [(0.0, "arm"), (0.0, "takeoff 1.2"), (2.0, "MS on A front"),
                  (5.0, "MS on A 34left screencenter in 4s"), (12.5, "land")]
    assert st.calls[-1] == ("D2", "land")
    assert len(replies) == 5 and all(r.ok for r in replies)


def test_run_script_late_at_runs_at_once_and_bad_lines_do_not_stop_it():
    st = RecordingStation()
    clock = SimClock()
    text = "wait 5s\nat 1s: MS on Zed\nlnad\nkill\nhelp\nMS on B\n"
    seen = []
    replies = asyncio.run(run_script(st, parse_script(text, "t.txt"), clock, lambda sl, r: seen.append(sl.lineno),
                                     source="t.txt"))
    assert clock.sleeps == [5.0]  # the late 'at' did not sleep
    assert [r.ok for r in replies] == [False, False, False, True, True]
    assert replies[0].message == "t.txt:2: unknown actor 'Zed'"
    assert replies[1].message.startswith("t.txt:3: unknown command 'lnad'")
    assert replies[2].message == "t.txt:4: kill in a script needs 'kill confirm'"
    assert "shot size:" in replies[3].message  # help answers locally
    assert st.calls == [("D1", "MS on Zed"), ("D1", "MS on B")]
    assert seen == [2, 3, 4, 5, 6]


def test_script_switching_drone_addresses_the_new_one():
    st = RecordingStation()
    asyncio.run(run_script(st, parse_script("drone D2\nland\n"), SimClock()))
    assert st.calls == [("D1", "drone D2"), ("D2", "land")]
