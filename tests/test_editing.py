"""Live editing on the simulated set (issue 17's "Must show"): ``dialogue-edit`` flown
lock-step with the automatic editor on, its cuts checked by a checker written here from
the rules' definitions (numpy geometry on the flight log's own records; none of
groundstation/editor.py), the on-air drone's subjects in frame every on-air tick (the
camera as mounted), the cut list read back from the ``.otio`` and the EDL written beside
the log; the commands' refusals (``cut to`` a drone on its way, landed or unknown; ``auto``
with one drone; a bad EDL rate) are one line each and the shoot goes on.
"""

from __future__ import annotations

import asyncio
import math
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from lockstep_pool import fly_all, folder

from groundstation.clock import Clock, run_virtual
from groundstation.config import load_config
from groundstation.cutlist import CutListError, parse_rate
from groundstation.fakes.actors import load_scenario
from groundstation.flightlog import read_log
from groundstation.runtime import Runtime, Stats, load_station_config
from groundstation.sim import run_lockstep

RATE = 25  # the cut list's frames per second (the default)
#: the sizes, tightest first (PSL), for the checker's own count of size steps
SIZE_ORDER = ["ECU", "BCU", "CU", "MCU", "MS", "MLS", "FS", "LS", "ELS"]
#: the rules' numbers as config/editor.toml has them
MIN_SHOT, MAX_SHOT, MIN_ANGLE, MIN_STEPS, NEUTRAL, SETTLED = 2.0, 12.0, 30.0, 2, 10.0, 0.05

#: the scenario's own script, with the director trying the commands: a cut to a drone
#: still on its way (refused), what is on air, and after the landing a cut to a drone down
EXTRA = """
at 11s: cut to D1
at 11s: air
at 40s: air
at 75s: cut to D2
"""


def fly(job: tuple[str, str]) -> dict:
    """The scenario's shoot with the extra lines, its log in ``where`` (a worker of
    tests/lockstep_pool.py): the summary."""
    scenario, where = job
    script = _with_extras(load_scenario(scenario).script, EXTRA)
    return run_virtual(run_lockstep(scenario, script=script, log_path=f"{where}/edit.gslog"))


JOBS = [("dialogue-edit", folder("dialogue-edit"))]
LOCKSTEP = [(fly, JOBS)]  # flown in the background while the suite runs


@pytest.fixture(scope="module")
def shoot():
    (summary,) = fly_all(fly, JOBS)
    log = Path(JOBS[0][1]) / "edit.gslog"
    return summary, list(read_log(log).records), log


def _with_extras(script: str, extra: str) -> str:
    """The script with the ``at`` lines of ``extra`` merged in time order (the lines before
    the first ``at`` first, the closing ``wait`` last)."""
    def at(line: str) -> float | None:
        m = re.match(r"\s*at\s+([\d.]+)s\s*:", line)
        return float(m.group(1)) if m else None
    lines = [ln for ln in script.strip().splitlines() if ln.strip()]
    head = [ln for ln in lines if at(ln) is None and not ln.startswith("wait")]
    tail = [ln for ln in lines if ln.startswith("wait")]
    timed = sorted((ln for ln in lines + extra.strip().splitlines() if at(ln) is not None), key=at)
    return "\n".join(head + timed + tail) + "\n"


def _subjects(sentence: str, actors) -> list[str]:
    """The actors a sentence names, in order (the main subject first)."""
    return [w for w in re.findall(r"[A-Za-z]\w*", sentence.split(" on ", 1)[1]) if w in actors]


def _at(ticks: list[dict], t: float) -> dict:
    """The drone's tick record at ``t`` (the last at or before it)."""
    before = [r for r in ticks if r["t"] <= t + 1e-9]
    assert before, t
    return before[-1]


def _horizontal_angle_deg(u, v) -> float:
    u, v = np.asarray(u[:2], float), np.asarray(v[:2], float)
    c = float(np.dot(u, v) / (np.linalg.norm(u) * np.linalg.norm(v)))
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def check_cut(prev: dict, nxt: dict) -> list[str]:
    """The continuity rules between two tick records (the shot on air, the shot cut to),
    from their definitions: what each breaks."""
    broken = []
    actors = nxt["actors"]
    s0, s1 = _subjects(prev["shot"], actors), _subjects(nxt["shot"], actors)
    cam0, cam1 = np.array(prev["pose"]["p"]), np.array(nxt["pose"]["p"])
    pair = sorted(set(s0) | set(s1))
    if len(pair) == 2:
        a, b = np.array(actors[pair[0]]), np.array(actors[pair[1]])
        mid, line = (a + b) / 2, b - a
        normal = np.array([-line[1], line[0], 0.0])
        neutral = [min(_horizontal_angle_deg(c - mid, line), 180 - _horizontal_angle_deg(c - mid, line)) <= NEUTRAL
                   for c in (cam0, cam1)]
        if not any(neutral) and np.dot(cam0 - mid, normal) * np.dot(cam1 - mid, normal) < 0:
            broken.append("line")
    if s0 and s1 and s0[0] == s1[0]:
        subject = np.array(actors[s0[0]])
        angle = _horizontal_angle_deg(cam0 - subject, cam1 - subject)
        steps = abs(SIZE_ORDER.index(prev["shot"].split()[0]) - SIZE_ORDER.index(nxt["shot"].split()[0]))
        if angle < MIN_ANGLE and steps < MIN_STEPS:
            broken.append("jump")
    return broken


def test_the_automatic_editor_cuts_by_the_rules(shoot):
    summary, records, _ = shoot
    cuts = [r for r in records if r["kind"] == "cut"]
    on_air = [c for c in cuts if c["drone"]]
    assert len(on_air) >= 4, cuts
    ticks: dict[str, list[dict]] = {}
    for r in records:
        if r["kind"] == "tick":
            ticks.setdefault(r["drone"], []).append(r)
    # every cut to a drone: its shot settled (arrived, in frame, error small) at the cut
    for c in on_air:
        r = _at(ticks[c["drone"]], c["t"])
        assert r["shot"] and (r.get("progress") is None or r["progress"] >= 1.0), (c, r.get("progress"))
        assert r["in_frame"] and r["framing_error"] <= SETTLED, (c, r["framing_error"])
    # between consecutive shots: the line and jump rules, and the lengths (the last shot
    # ends with the take: its drone landed, the programme went to black)
    for prev, nxt in zip(on_air, on_air[1:]):
        assert MIN_SHOT - 1e-6 <= nxt["t"] - prev["t"] <= MAX_SHOT + 1e-6 or "no longer shoots" in nxt["reason"], \
            (prev, nxt)
        broken = check_cut(_at(ticks[prev["drone"]], nxt["t"]), _at(ticks[nxt["drone"]], nxt["t"]))
        assert not broken, (prev, nxt, broken)
    # the on-air drone's subjects in frame every tick it was on air, as its camera saw them
    ends = [c["t"] for c in cuts[1:]] + [math.inf]
    on_air_ticks = 0
    for c, end in zip(cuts, ends):
        if not c["drone"]:
            continue
        mine = [r for r in ticks[c["drone"]] if c["t"] <= r["t"] < end]
        on_air_ticks += len(mine)
        assert all(r["in_frame"] for r in mine), (c, [r["t"] for r in mine if not r["in_frame"]][:5])
    assert on_air_ticks > 50 * 50  # most of the minute on air
    p = summary["programme"]
    assert p["cuts"] == len(cuts) and p["on_air_in_frame_ratio"] == 1.0 and p["on_air_drone_in_frame_ratio"] == 0.0
    for d in summary["drones"].values():
        assert d["min_actor_distance_m"] >= 1.0 and not d["left_arena"]
    assert summary["min_drone_distance_m"] >= 1.5


def test_the_checker_sees_a_broken_rule():
    """The checker above is no rubber stamp: a cut across the line, a jump cut, are seen."""
    actors = {"A": [-1.0, 0.0, 1.6], "B": [1.0, 0.0, 1.6]}

    def rec(shot, p):
        return {"shot": shot, "pose": {"p": p}, "actors": actors}
    south = rec("MS on A screenleft and B screenright", [-1.8, -1.5, 1.6])
    assert check_cut(south, rec("MS on B screenright and A screenleft", [1.8, -1.5, 1.6])) == []
    assert check_cut(south, rec("MS on B screenright and A screenleft", [1.8, 1.5, 1.6])) == ["line"]
    assert check_cut(south, rec("MS on A screenleft and B screenright", [-1.6, -1.6, 1.6])) == ["jump"]
    assert check_cut(south, rec("FS on A screenleft and B screenright", [-1.6, -1.6, 1.6])) == []  # 3 sizes
    assert check_cut(south, rec("MS on B", [3.0, 0.1, 1.6])) == []  # a neutral shot on the line


def test_the_commands_answer_in_one_line_and_the_shoot_goes_on(shoot):
    summary, records, _ = shoot
    ops: dict[str, list[dict]] = {}
    for r in records:
        if r["kind"] == "operator":
            ops.setdefault(r["line"], []).append(r)
    (early,), (late,), (air_11, air_40) = ops["cut to D1"], ops["cut to D2"], ops["air"]
    assert not early["ok"] and "settled rule" in early["reply"] and "on its way" in early["reply"], early
    assert air_11["ok"] and "nothing on air" in air_11["reply"]
    assert air_40["ok"] and air_40["reply"].startswith("on air: D"), air_40
    assert not late["ok"] and "not flying" in late["reply"] and "\n" not in late["reply"], late
    assert summary["programme"]["cuts"] >= 5


def test_the_cut_list_reads_back_to_the_frame(shoot):
    import opentimelineio as otio
    _, records, log = shoot
    cuts = [r for r in records if r["kind"] == "cut"]
    tl = otio.adapters.read_from_file(str(log.with_suffix(".otio")))
    clips = [x for x in tl.tracks[0] if isinstance(x, otio.schema.Clip)]
    shots = [c for c in cuts if c["drone"]]
    assert len(clips) == len(shots)
    start = round(cuts[0]["t"] * RATE)
    assert tl.global_start_time.value == start and tl.global_start_time.rate == RATE
    for clip, c, nxt in zip(clips, shots, cuts[1:]):
        rec = clip.range_in_parent()
        assert clip.metadata["groundstation"]["drone"] == c["drone"] and c["drone"] in clip.name
        assert start + rec.start_time.value == round(c["t"] * RATE)  # the record in, to the frame
        assert start + rec.end_time_exclusive().value == round(nxt["t"] * RATE)  # and out
        assert clip.source_range.start_time.value == round(c["t"] * RATE)  # the drone's recording from t = 0
        assert clip.media_reference.target_url == f"{c['drone']}.mp4"
    edl = otio.adapters.read_from_file(str(log.with_suffix(".edl")), rate=RATE)
    events = [x for x in edl.tracks[0] if isinstance(x, otio.schema.Clip)]
    assert [(e.source_range.start_time.value, e.source_range.duration.value) for e in events] == \
        [(c.source_range.start_time.value, c.source_range.duration.value) for c in clips]
    assert [e.range_in_parent().start_time.value for e in events] == \
        [c.range_in_parent().start_time.value for c in clips]


class _Loop:
    """What the runtime's commands need of a drone on the ground."""

    def __init__(self) -> None:
        self.name, self.stats, self.phase, self.sentence = "D1", Stats(), "ground", ""


def test_auto_with_one_drone_and_a_bad_rate_are_one_line_refusals():
    async def body():
        rt = Runtime(replace(load_station_config()), load_config(), Clock(1.0))
        rt.drone_loops["D1"] = _Loop()  # type: ignore[assignment]
        return [await rt.execute(line, "D1") for line in ("auto on", "cut to D7", "air", "auto off")]
    auto, unknown, air, off = asyncio.run(body())
    assert not auto.ok and "two drones or more" in auto.message and "only D1" in auto.message
    assert not unknown.ok and "unknown drone 'D7'" in unknown.message
    assert air.ok and air.message == "nothing on air (auto off, 0 cuts)"
    assert off.ok
    with pytest.raises(CutListError, match="not a number"):
        parse_rate("twenty-five")


def test_an_overdue_shot_with_nothing_legal_to_cut_to_is_said_once():
    from groundstation.editor import Programme, ShotView
    from groundstation.types import ShotSize
    actors = {"A": (-1.0, 0.0, 1.6), "B": (1.0, 0.0, 1.6)}
    views = {"D1": ShotView("D1", "MS on A and B", ShotSize.MS, ("A", "B"), (0.0, -3.0, 1.6), actors, True, 0.01),
             "D2": ShotView("D2", "MS on B and A", ShotSize.MS, ("B", "A"), (0.5, 3.0, 1.6), actors, True, 0.01)}
    rt = Runtime(replace(load_station_config()), load_config(), Clock(1.0))
    rt._views = lambda world: views  # D2 stands across the line from D1: never a legal cut
    rt.programme = Programme("D1", 0.0, True)
    for t in (6.0, 11.9, 12.0, 12.5, 20.0):
        rt.edit(t, None)
    said = [m for _, _, lvl, m in rt.events if lvl == "warning"]
    assert rt.programme.on_air == "D1" and len(said) == 1 and "max_shot_s 12" in said[0], said
