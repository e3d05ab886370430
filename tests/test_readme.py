"""The README's quick start: exactly two commands, and CI runs the second one verbatim."""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

from lockstep_pool import background, folder

ROOT = Path(__file__).resolve().parent.parent


def quick_start_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    section = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    return [block.strip() for block in re.findall(r"```sh\n(.*?)```", section, re.S)]


def test_quick_start_is_two_commands():
    commands = quick_start_commands()
    assert len(commands) == 2
    assert all("\n" not in c for c in commands)
    assert "groundstation sim --scenario paper-1" in commands[0]
    assert "pytest" in commands[1]


def test_ci_runs_the_readme_test_command():
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert quick_start_commands()[1] in ci


def main_job(where: str) -> subprocess.CompletedProcess:
    """The README's first command's main job, in its own process on real time (a background
    run of tests/lockstep_pool.py: it only waits on it, overlapping the suite)."""
    words = shlex.split(quick_start_commands()[0].split("&&")[-1])
    return subprocess.run([sys.executable, "-m", "groundstation", *words[1:], "--log", f"{where}/main.gslog"],
                          capture_output=True, text=True, timeout=300, cwd=where)


MAIN = [folder("readme-main-job")]
BACKGROUND = [(main_job, MAIN)]  # started at collection (tests/conftest.py)


def test_the_main_job_flies_the_single_actor_scenario_and_prints_its_summary():
    words = shlex.split(quick_start_commands()[0].split("&&")[-1])
    assert words[0].endswith("groundstation")
    out = background(main_job, MAIN[0])
    assert out.returncode == 0, out.stderr[-2000:]
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    for key in ("in_frame_ratio", "framing_error_rms", "framing_error_max", "min_actor_distance_m", "left_arena",
                "tracking_error_rms_m", "max_speed_mps", "deadline_misses", "jitter_p99_ms", "duration_s"):
        assert key in summary, key
    assert all(r["ok"] for r in summary["replies"]) and summary["in_frame_ratio"] > 0.9
