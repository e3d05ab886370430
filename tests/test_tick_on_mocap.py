"""The runtime's tick schedule against the mocap (``station.toml tick_on_mocap``), on
virtual time: a tick of slot k*T starts when the first frame after k*T is fed, if one is
due within the wait budget; at the slot while the mocap is silent; one tick per slot."""

from __future__ import annotations

import asyncio
from dataclasses import replace

import pytest

from groundstation.clock import Clock, run_virtual
from groundstation.config import load_config
from groundstation.runtime import Runtime, Stats, load_station_config
from groundstation.types import Pose, PoseFrame


class _Loop:
    """What ``Runtime.run_drone`` needs of a DroneLoop: a name, stats, a tick (records when)."""

    def __init__(self, clock: Clock, cost: float = 0.0) -> None:
        self.name, self.stats, self.clock, self.cost = "D1", Stats(), clock, cost
        self.ticks: list[tuple[float, float]] = []  # (slot t, station time it ran)

    def tick(self, t, world) -> None:
        self.ticks.append((t, self.clock.now()))


def _fly(tick_on_mocap: bool, frame_times, seconds: float = 1.0, rate_hz: float = 50.0):
    async def body():
        clock = Clock(1.0)
        cfg = replace(load_station_config(), rate_hz=rate_hz, tick_on_mocap=tick_on_mocap)
        rt = Runtime(cfg, load_config(), clock)
        d = _Loop(clock)
        rt.drone_loops["D1"] = d  # type: ignore[assignment]

        async def mocap():
            for t in frame_times:
                await clock.sleep_until(t)
                rt.feed(PoseFrame(t, {"A": Pose.from_heading(t, (0.0, 0.0, 1.6), 0.0)}))
        task = asyncio.get_running_loop().create_task(rt.run_drone(d))
        feeder = asyncio.get_running_loop().create_task(mocap())
        await clock.sleep(seconds)
        rt._stopping = True
        feeder.cancel()
        await asyncio.gather(task, feeder, return_exceptions=True)
        return d.ticks, d.stats
    return run_virtual(body())


def test_a_tick_starts_on_the_first_frame_after_its_slot():
    T = 0.02
    frames = [0.007 + k * 0.01 for k in range(100)]  # 100 Hz, 7 ms after every 20 ms slot
    ticks, stats = _fly(True, frames)
    # once the mocap period is known, and while frames come (the last slot waits for one due)
    late = [(slot, ran) for slot, ran in ticks if 0.1 < slot < 0.95]
    assert late and all(ran - slot == pytest.approx(0.007, abs=1e-6) for slot, ran in late), late[:5]
    assert len({slot for slot, _ in ticks}) == len(ticks)  # one tick a slot
    assert stats.deadline_misses == 0 and max(stats.lateness) < 1e-6  # the wait is not lateness
    slots = [slot for slot, _ in ticks]
    assert all(b - a == pytest.approx(T) for a, b in zip(slots, slots[1:]))


def test_no_wait_without_the_option_or_while_the_mocap_is_silent():
    frames = [0.007 + k * 0.01 for k in range(100)]
    ticks, _ = _fly(False, frames)
    assert all(ran - slot == pytest.approx(0.0, abs=1e-9) for slot, ran in ticks)
    ticks, _ = _fly(True, [0.007 + k * 0.01 for k in range(20)])  # the mocap stops at 0.2 s
    assert all(ran - slot == pytest.approx(0.0, abs=1e-9) for slot, ran in ticks if slot > 0.3)


def test_a_frame_not_due_within_the_budget_is_not_waited_for():
    # 25 Hz mocap, frames 2 ms after every other slot: the next frame is 38 ms off for the
    # slots between, more than the 16 ms budget (0.8 of 20 ms): those ticks run at once
    frames = [0.002 + k * 0.04 for k in range(30)]
    ticks, _ = _fly(True, frames)
    waits = [round(ran - slot, 6) for slot, ran in ticks if 0.2 < slot < 0.95]
    assert set(waits) <= {0.0, -0.0, 0.002}, waits
    assert waits.count(0.0) > 5 and waits.count(0.002) > 5
