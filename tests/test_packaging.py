"""Clean packaging (issue 13): the wheel installs only the project's own namespace.

The checkout keeps the design card's top-level folders (drivers/, mocap/, fakes/, config/),
but a wheel that put `drivers`, `mocap` and `fakes` at the top of site-packages would
collide with any other project of those generic names: they install as
`groundstation.drivers`, `groundstation.mocap`, `groundstation.fakes` (and the config as
`groundstation.defaults`). This builds the wheel from the checkout, installs it without
its dependencies into a fresh venv (which borrows the test run's own packages through a
.pth line, so no network is needed), checks what landed in site-packages, and flies the
README's simulated scenario from that install, outside the checkout.
"""

from __future__ import annotations

import json
import site
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("wheel")
    dist = tmp / "dist"
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                        "-w", str(dist), str(ROOT)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    wheel = next(dist.glob("groundstation-*.whl"))
    env = tmp / "venv"
    venv.EnvBuilder(with_pip=True).create(env)
    py = env / "bin" / "python"
    fresh = Path(subprocess.run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                capture_output=True, text=True, check=True).stdout.strip())
    before = set(p.name for p in fresh.iterdir())
    r = subprocess.run([py, "-m", "pip", "install", "--no-deps", "--no-index", "-q", str(wheel)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    landed = set(p.name for p in fresh.iterdir()) - before
    # the dependencies: this run's own site-packages, after the fresh venv's (a .pth line)
    ours = [sysconfig.get_paths()["purelib"]] + site.getsitepackages()
    (fresh / "zz_test_dependencies.pth").write_text("\n".join(dict.fromkeys(ours)) + "\n")
    return env, landed


def test_only_the_project_namespace_lands_in_site_packages(installed):
    env, landed = installed
    names = {n for n in landed if not n.endswith(".dist-info") and n != "__pycache__"}
    assert names == {"groundstation"}, landed
    assert any(n.startswith("groundstation-") and n.endswith(".dist-info") for n in landed), landed
    assert (env / "bin" / "groundstation").is_file()
    pkg = next(p for p in (env / "lib").glob("python*/site-packages/groundstation"))
    for sub in ("drivers", "mocap", "fakes", "fakes/sitl", "defaults", "ui", "psl"):
        assert (pkg / sub / "__init__.py").is_file(), sub


def test_the_readme_scenario_runs_from_the_install(installed, tmp_path):
    env, _ = installed
    # outside the checkout, so nothing of the source tree is importable
    r = subprocess.run([env / "bin" / "groundstation", "sim", "--scenario", "paper-1", "--json", "--speed", "4"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["in_frame_ratio"] > 0.9 and not summary["left_arena"], summary
    where = subprocess.run([env / "bin" / "python", "-c",
                            "import groundstation.drivers, groundstation.fakes.world as w; print(w.__file__)"],
                           cwd=tmp_path, capture_output=True, text=True)
    assert str(env) in where.stdout, where.stdout + where.stderr
