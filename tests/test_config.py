"""Configuration: defaults found however the package is installed; clear errors."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from groundstation.config import ConfigError, load_config
from groundstation.types import ShotSize

ROOT = Path(__file__).resolve().parent.parent


def test_defaults_load():
    c = load_config()
    assert c.framing.sizes[ShotSize.MS].framed_height == 0.85
    cam = c.camera()
    assert cam.mount.is_fixed and math.degrees(cam.hfov) == pytest.approx(84.0)
    assert c.arena.size == (8.0, 6.0, 3.0) and c.arena.actor_radius == 1.0


def test_user_folder_overrides_key_by_key(tmp_path):
    (tmp_path / "framing.toml").write_text("[shot_sizes]\nMS = { framed_height = 1.2, eye_line = 0.3 }\n")
    (tmp_path / "camera.toml").write_text('default = "gimbal"\n')
    c = load_config(tmp_path)
    assert c.framing.sizes[ShotSize.MS].framed_height == 1.2
    assert c.framing.sizes[ShotSize.CU].framed_height == 0.35  # untouched default
    assert c.camera().mount.kind == "gimbal"


@pytest.mark.parametrize("name, text, message", [
    ("framing.toml", "[shot_sizes\n", "framing.toml"),
    ("framing.toml", '[profiles]\nfront = "ahead"\n', "framing.toml: profiles.front: must be a number, got 'ahead'"),
    ("framing.toml", "[screen]\nscreenleft = -1.5\n",
     "framing.toml: screen.screenleft: must be inside the frame (-1, 1), got -1.5"),
    ("framing.toml", '[defaults]\nprofile = "sideways"\n',
     "framing.toml: defaults.profile: 'sideways' is not one of front, 34left, left, 34backleft, back, "
     "34backright, right, 34right"),
    ("camera.toml", "[cameras.fixed]\nhfov_deg = 190\n", "camera.toml: cameras.fixed.hfov_deg: must be below 180, got 190"),
    ("camera.toml", '[cameras.fixed]\nmount = "tripod"\n',
     "camera.toml: cameras.fixed.mount: must be 'fixed' or 'gimbal', got 'tripod'"),
    ("arena.toml", "[arena]\nsize = [8, 6]\n", "arena.toml: arena.size: must be [x, y, z] in metres, got [8, 6]"),
])
def test_bad_values_name_file_and_key(tmp_path, name, text, message):
    (tmp_path / name).write_text(text)
    with pytest.raises(ConfigError) as err:
        load_config(tmp_path)
    assert message in str(err.value)


def test_missing_folder(tmp_path):
    with pytest.raises(ConfigError, match="not a folder"):
        load_config(tmp_path / "nope")


def test_defaults_ship_inside_the_wheel(tmp_path):
    """A non-editable install finds config/ too: build the wheel, import from it alone."""
    # Build from a clean copy: a build/ folder left in the tree would hide a missing package.
    src = tmp_path / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        ".git", ".venv", "build", "dist", "*.egg-info", "__pycache__", ".hypothesis", ".pytest_cache"))
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                        "-w", str(tmp_path), str(src)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    (wheel,) = tmp_path.glob("groundstation-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "groundstation/defaults/framing.toml" in names
    assert "groundstation/psl/psl.lark" in names
    # Every package of the tree is in the wheel (pyproject lists them one by one), the
    # checkout's drivers/, mocap/, fakes/ under the project's namespace.
    for top, inside in (("groundstation", "groundstation"), ("drivers", "groundstation/drivers"),
                        ("mocap", "groundstation/mocap"), ("fakes", "groundstation/fakes")):
        for init in (ROOT / top).rglob("__init__.py"):
            if "__pycache__" in init.parts:
                continue
            want = f"{inside}/{init.relative_to(ROOT / top)}"
            assert want in names, f"{init.relative_to(ROOT)} missing as {want}: add it to pyproject"
    for toml in (ROOT / "config").glob("*.toml"):
        assert f"groundstation/defaults/{toml.name}" in names
    code = ("from groundstation.config import load_config, defaults_dir; import groundstation; "
            "assert str(groundstation.__file__).startswith(%r), groundstation.__file__; "
            "print(load_config().camera().hfov); "
            "from groundstation.psl import parse; print(parse('MS on A').final.size)") % str(wheel)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                       env={"PYTHONPATH": str(wheel), "PATH": "/usr/bin:/bin"}, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "ShotSize.MS" in r.stdout
