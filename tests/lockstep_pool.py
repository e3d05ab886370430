"""Lock-step flights (groundstation.sim.run_lockstep) in the background, two worker
processes at the lowest CPU priority, while the rest of the suite runs.

They are deterministic on virtual time: neither the machine's load nor their priority
changes a figure. Most of the suite runs in real time and leaves this two-core machine's
cores idle much of the time (sleeping on a 50 Hz loop); the lock-step flights fill that
idle time instead of adding their own. A test module declares its flights in
``LOCKSTEP`` (a list of ``(fly, jobs)``); tests/conftest.py submits them all once
collection is done and runs those modules' tests last, by when their flights are flown.
A module's fixture asks for its results with :func:`fly_all`, which waits for them (or
flies them now when they were not submitted: the module was run some other way).

Workers are spawned, not forked: the test process may hold threads (zenoh, asyncio) a fork
would copy mid-lock; ``fly`` must be a module-level function of an importable module
(tests/ is on sys.path, see conftest.py). Logs go to :func:`folder`, one session folder.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import pickle
import shutil
import tempfile
from concurrent.futures import Future, ProcessPoolExecutor, ThreadPoolExecutor
from pathlib import Path
from typing import Any, Callable, Sequence

WORKERS = 2

_pool: ProcessPoolExecutor | None = None
_futures: dict[tuple, Future] = {}
_folder: Path | None = None


def _low_priority() -> None:
    os.nice(19)  # the real-time tests come first; these only fill the idle time
    # the flights' warnings and errors are the tests' to read (in the summaries), not the run's output
    logging.disable(logging.CRITICAL)


def folder(name: str) -> str:
    """A folder for one flight's files, the same for the whole session (made once)."""
    global _folder
    if _folder is None:
        _folder = Path(tempfile.mkdtemp(prefix="lockstep-"))
    path = _folder / name
    path.mkdir(parents=True, exist_ok=True)
    return str(path)


def _packed(fly: Callable[[Any], Any], job: Any) -> bytes:
    """``fly(job)`` pickled in the worker: the pool's result thread in the test process then
    only receives bytes. Unpickling a flight's tick records there (megabytes of dicts) held
    the GIL for a quarter of a second, and stalled the real-time tests running meanwhile."""
    return pickle.dumps(fly(job), protocol=pickle.HIGHEST_PROTOCOL)


def _key(fly: Callable, job: Any) -> tuple:
    return (fly.__module__, fly.__qualname__, job)


def submit(fly: Callable[[Any], Any], jobs: Sequence[Any]) -> None:
    """Start flying ``jobs`` in the background (those not already started)."""
    global _pool
    if _pool is None:
        _pool = ProcessPoolExecutor(max_workers=WORKERS, mp_context=multiprocessing.get_context("spawn"),
                                    initializer=_low_priority)
    for job in jobs:
        if _key(fly, job) not in _futures:
            _futures[_key(fly, job)] = _pool.submit(_packed, fly, job)


def fly_all(fly: Callable[[Any], Any], jobs: Sequence[Any]) -> list:
    """``[fly(job) for job in jobs]``, from the background flights (started now if they
    were not)."""
    submit(fly, jobs)
    return [pickle.loads(_futures[_key(fly, job)].result()) for job in jobs]


# ---------------------------------------------------------------------------
# Real-time runs of other processes, in the background too
# ---------------------------------------------------------------------------
#
# A test that only starts processes and waits for them (a flight of its own on real time,
# in its own processes) spends its wall time sleeping: a module declares such runs in
# ``BACKGROUND`` (a list of ``(run, jobs)``, as LOCKSTEP), and conftest.py starts them at
# collection in threads of the test process (they wait on pipes, holding no GIL), so they
# overlap the rest of the suite. A run is a module-level function returning what its test
# asserts on; :func:`background` waits for it (or runs it now when it was not started).

_threads: ThreadPoolExecutor | None = None
_runs: dict[tuple, Future] = {}


def start(run: Callable[[Any], Any], jobs: Sequence[Any]) -> None:
    """Start ``run(job)`` for every job in a background thread (those not started yet)."""
    global _threads
    if _threads is None:
        _threads = ThreadPoolExecutor(max_workers=2, thread_name_prefix="background-run")
    for job in jobs:
        if _key(run, job) not in _runs:
            _runs[_key(run, job)] = _threads.submit(run, job)


def background(run: Callable[[Any], Any], job: Any) -> Any:
    """``run(job)``, from the background (started now if it was not)."""
    start(run, [job])
    return _runs[_key(run, job)].result()


def wait_quiet() -> None:
    """Until every flight and run started in the background is done (whatever its outcome:
    the test that asked for it reports that)."""
    from concurrent.futures import wait
    wait(list(_futures.values()) + list(_runs.values()))


def shutdown() -> None:
    """Stop the workers (a flight nobody waited for is not finished) and remove the folder."""
    global _pool, _folder, _threads
    pool, _pool = _pool, None
    if pool is not None:
        for f in _futures.values():
            f.cancel()
        processes = list(getattr(pool, "_processes", {}).values())  # running flights: stopped, not waited for
        pool.shutdown(wait=False, cancel_futures=True)
        for p in processes:
            p.terminate()
        for p in processes:
            p.join(5)
    _futures.clear()
    threads, _threads = _threads, None
    if threads is not None:
        threads.shutdown(wait=True, cancel_futures=True)  # a run owns processes: let it reap them
    _runs.clear()
    if _folder is not None:
        shutil.rmtree(_folder, ignore_errors=True)
        _folder = None
