import os
import sys

import pytest
from hypothesis import settings

# Let `from strategies import ...` work whichever way pytest is started.
sys.path.insert(0, os.path.dirname(__file__))

# CI (CI=true) replays the same examples every run, so a landing never depends on luck;
# a developer's run draws new ones each time (and keeps failures in .hypothesis/).
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")


@pytest.hookimpl(trylast=True)
def pytest_collection_modifyitems(session, config, items):
    """The lock-step flights of the modules that declare ``LOCKSTEP`` start in the
    background now (tests/lockstep_pool.py), and those modules' tests run late: the
    flights fill the idle time of the real-time tests before them. The tests marked
    ``quiet`` run after them, when the background is done (lockstep_pool.wait_quiet).
    After ``-k``/``-m`` deselection (trylast), so only the selected modules' flights are flown."""
    import lockstep_pool

    early, late, quiet, modules = [], [], [], []
    for item in items:
        module = getattr(item, "module", None)
        if item.get_closest_marker("quiet") is not None:
            quiet.append(item)
        elif module is not None and hasattr(module, "LOCKSTEP"):
            late.append(item)
            if module not in modules:
                modules.append(module)
        else:
            early.append(item)
    # the quiet tests last: by then every background flight has been waited for
    items[:] = early + late + quiet
    if config.option.collectonly:
        return
    for module in modules:
        for fly, jobs in module.LOCKSTEP:
            lockstep_pool.submit(fly, jobs)
    started = []
    for item in items:  # real-time runs of other processes: started now, overlapping the suite
        module = getattr(item, "module", None)
        if module is not None and hasattr(module, "BACKGROUND") and module not in started:
            started.append(module)
            for run, jobs in module.BACKGROUND:
                lockstep_pool.start(run, jobs)


def pytest_runtest_setup(item):
    if item.get_closest_marker("quiet") is not None:
        import lockstep_pool

        lockstep_pool.wait_quiet()


def pytest_sessionfinish(session, exitstatus):
    import lockstep_pool

    lockstep_pool.shutdown()
