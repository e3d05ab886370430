"""Lock-step flights (groundstation.sim.run_lockstep) two at a time, each in its own
worker process: they are deterministic on virtual time, so flying them side by side on
this two-core machine changes no figure and halves the wall time of the test files that
fly many (the closed-loop and crew scenario tests). Workers are spawned, not forked: the
test process may hold threads (zenoh, asyncio) a fork would copy mid-lock."""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from typing import Any, Callable, Sequence

WORKERS = 2


def fly_all(fly: Callable[[Any], Any], jobs: Sequence[Any], workers: int = WORKERS) -> list:
    """``[fly(job) for job in jobs]``, ``workers`` at a time; ``fly`` must be a module-level
    function of an importable module (tests/ is on sys.path, see conftest.py)."""
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        return list(pool.map(fly, jobs))
