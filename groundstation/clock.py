"""The one time helper: every I/O edge reads time through the running event loop.

Why: the same code must run on the wall clock (``fly``), faster than it (``sim --speed N``)
and on virtual time (``replay``: lock-step, deterministic, as fast as the CPU goes). The
asyncio loop's ``time()`` is ``time.monotonic()`` on a normal loop; on a
:class:`VirtualTimeLoop` it is virtual. Drivers, fakes and mocap clients stamp with
:func:`monotonic`, the runtime's :class:`Clock` scales it, so one switch (the loop)
changes the time of everything at once.
"""

from __future__ import annotations

import asyncio
import selectors
import time


def monotonic() -> float:
    """Seconds on the running loop's clock (``time.monotonic()`` outside a loop)."""
    try:
        return asyncio.get_running_loop().time()
    except RuntimeError:
        return time.monotonic()


class Clock:
    """Station time: ``now()`` in station seconds, ``speed`` station seconds per loop
    second (1 in flight), sleeps in station seconds. Created inside the running loop."""

    def __init__(self, speed: float = 1.0) -> None:
        if not speed > 0:
            raise ValueError(f"speed must be positive, got {speed}")
        self.speed = float(speed)
        self._m0 = monotonic()

    def now(self) -> float:
        return (monotonic() - self._m0) * self.speed

    def from_monotonic(self, t_mono: float) -> float:
        """A stamp of an I/O edge (loop seconds) in station seconds."""
        return (t_mono - self._m0) * self.speed

    def to_monotonic(self, t: float) -> float:
        return self._m0 + t / self.speed

    async def sleep(self, dt: float) -> None:
        await asyncio.sleep(max(0.0, dt) / self.speed)

    async def sleep_until(self, t: float) -> None:
        await asyncio.sleep(max(0.0, self.to_monotonic(t) - monotonic()))


class ClockOffset:
    """Maps a remote clock (Motive's frame timestamp, a zenoh publisher's monotonic time)
    onto ours (sans-IO; one per source).

    Two clocks share no origin. The offset is the smallest ``receipt - t_remote`` seen (the
    least-delayed sample bounds the true offset), so stamps keep the source's spacing free
    of network and scheduling jitter. A jump of more than ``reset_s`` (s) above that
    minimum (the source restarted) starts afresh; with ``window_s`` the minimum is taken
    over that many seconds of receipts only, so slow drift between the clocks is followed.
    """

    def __init__(self, reset_s: float = 1.0, window_s: float | None = None):
        self.reset_s = reset_s
        self.window_s = window_s
        self.offset: float | None = None
        self._since = 0.0

    def local(self, t_remote: float, receipt: float) -> float:
        """The local time (s) of a remote time ``t_remote`` received at ``receipt``."""
        d = receipt - t_remote
        stale = self.window_s is not None and receipt - self._since > self.window_s
        if self.offset is None or d < self.offset or d - self.offset > self.reset_s or stale:
            self.offset = d
            self._since = receipt
        return t_remote + self.offset


class _VirtualSelector(selectors.DefaultSelector):  # type: ignore[misc, valid-type]
    """Polls without blocking and lets the loop jump its clock to the next timer."""

    def __init__(self, loop: "VirtualTimeLoop") -> None:
        super().__init__()
        self._vloop = loop

    def select(self, timeout: float | None = None):  # type: ignore[override]
        events = super().select(0)
        if events:
            return events
        if timeout is not None and timeout <= 0:
            return events
        # What this process sent on loopback is readable when send() returns; yield the CPU
        # once and look again before moving the virtual clock.
        time.sleep(0)
        events = super().select(0)
        if events or timeout is None:
            return events
        self._vloop._advance(timeout)
        return []


class VirtualTimeLoop(asyncio.SelectorEventLoop):
    """An event loop whose clock only moves when nothing is ready: it jumps to the next
    timer. Sockets are real (loopback); time is virtual, so a run is repeatable and takes
    only the CPU time it needs. Everything in the process must share this loop."""

    virtual_time = True  # I/O edges that run threads do their I/O on the loop instead

    def __init__(self, start: float = 1000.0) -> None:
        self._virtual = float(start)
        super().__init__(_VirtualSelector(self))

    def time(self) -> float:  # noqa: D401 - asyncio's API
        return self._virtual

    def _advance(self, dt: float) -> None:
        self._virtual += dt


def run_virtual(coro, start: float = 1000.0):
    """``asyncio.run`` on a :class:`VirtualTimeLoop`."""
    loop = VirtualTimeLoop(start)
    try:
        asyncio.set_event_loop(loop)
        return loop.run_until_complete(coro)
    finally:
        try:
            loop.run_until_complete(loop.shutdown_asyncgens())
        finally:
            asyncio.set_event_loop(None)
            loop.close()


__all__ = ["Clock", "ClockOffset", "VirtualTimeLoop", "monotonic", "run_virtual"]
