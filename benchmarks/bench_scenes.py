"""Benchmark: random scenes nobody tuned for, flown lock-step, and their verdicts.

    python benchmarks/bench_scenes.py [--seeds 0-199] [--autopilots ardupilot,px4]
        [--cameras fixed,gimbal3] [--workers 2] [--out benchmarks/results/scenes.json]
        [--logs DIR] [--markdown]

Every seed is the scene ``random:SEED`` (fakes/scenes.py: one to three actors standing or
walking at 0.3-1.5 m/s anywhere in the room, the drone at a random corner, two shots of the
PSL vocabulary), flown by the whole station against the SITL fake over loopback sockets on
virtual time (groundstation.sim.run_lockstep): the figures repeat on any machine. Each
scene on each autopilot personality and camera asked. A flight passes when
:func:`fakes.scenes.verdict` finds nothing: the station never landed the drone by itself,
never came inside the safety radius, never left the arena, kept the subjects in frame on at
least 98 % of the held ticks, and reported a steady figure for every shot flown.

Results: ``--out`` (``rows``: one per flight with its figures and failures; ``summary``:
pass rates and the distributions per autopilot and camera; ``classes``: the failures by
kind). ``--markdown`` prints the README's table.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import re
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FIELDS = ("in_frame_ratio", "in_frame_ratio_steady", "framing_error_rms", "framing_error_rms_steady",
          "plan_framing_error_rms", "min_actor_distance_m", "tracking_error_rms_m", "max_speed_mps")


def seeds_of(text: str) -> list[int]:
    """``0-199`` or ``3,7,12`` or a mix."""
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if "-" in part:
            a, b = part.split("-", 1)
            out += list(range(int(a), int(b) + 1))
        elif part:
            out.append(int(part))
    return out


def config_dir(folder: Path, autopilot: str, camera: str) -> str:
    """A folder of TOML files over the defaults: the random scenes' autopilot, the camera."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "scenarios.toml").write_text(f'[random]\nautopilot = "{autopilot}"\n')
    if camera != "fixed":
        (folder / "camera.toml").write_text(f'default = "{camera}"\n')
        (folder / "station.toml").write_text(f'[drones.D1]\ncamera = "{camera}"\n')
    return str(folder)


def fly(job: tuple[int, str, str, str]) -> dict:
    """One scene on one autopilot and camera: its row (run in a worker process)."""
    seed, autopilot, camera, logs = job
    import logging
    logging.disable(logging.CRITICAL)
    from groundstation.clock import run_virtual
    from groundstation.fakes.scenes import verdict
    from groundstation.sim import run_lockstep
    cdir = config_dir(Path(logs) / f"config-{autopilot}-{camera}", autopilot, camera)
    log = Path(logs) / f"random-{seed}-{autopilot}-{camera}.gslog"
    t0 = time.perf_counter()
    try:
        out = run_virtual(run_lockstep(f"random:{seed}", log_path=log, config_dir=cdir))
    except Exception as exc:  # noqa: BLE001 - a crash is a failure of its own class
        return {"seed": seed, "autopilot": autopilot, "camera": camera, "failures": [f"crashed: {exc!r}"],
                "passed": False, "wall_s": round(time.perf_counter() - t0, 1)}
    row = {"seed": seed, "autopilot": autopilot, "camera": camera, "scene": out.get("scene")}
    row.update({k: out.get(k) for k in FIELDS})
    row["shots"] = out.get("shots", [])
    row["interventions"] = out.get("interventions", [])
    row["events"] = out.get("events", [])[-12:]
    row["failures"] = verdict(out)
    row["passed"] = not row["failures"]
    row["wall_s"] = round(time.perf_counter() - t0, 1)
    row["flight_log"] = str(log)
    return row


def failure_class(text: str) -> str:
    """A failure's kind: its words before the first number or colon."""
    return re.split(r"[:(\d]", text, maxsplit=1)[0].strip()


def _quantiles(xs: list[float]) -> dict | None:
    xs = sorted(x for x in xs if x is not None and math.isfinite(x))
    if not xs:
        return None
    q = lambda p: xs[min(len(xs) - 1, int(round(p * (len(xs) - 1))))]  # noqa: E731
    return {"min": xs[0], "p05": q(0.05), "median": q(0.5), "p95": q(0.95), "max": xs[-1], "n": len(xs)}


def summarize(rows: list[dict]) -> dict:
    groups: dict[str, list[dict]] = {}
    for r in rows:
        groups.setdefault(f"{r['autopilot']}/{r['camera']}", []).append(r)
    groups["all"] = rows
    out = {}
    for key, rs in groups.items():
        steady = [s.get("framing_error_rms_steady") for r in rs for s in r.get("shots", [])]
        out[key] = {
            "flights": len(rs), "passed": sum(r["passed"] for r in rs),
            "pass_rate": sum(r["passed"] for r in rs) / len(rs) if rs else None,
            "in_frame_steady": _quantiles([r.get("in_frame_ratio_steady") for r in rs]),
            "framing_rms_steady_per_shot": _quantiles(steady),
            "plan_floor": _quantiles([r.get("plan_framing_error_rms") for r in rs]),
            "closest_m": _quantiles([r.get("min_actor_distance_m") for r in rs]),
        }
    return out


def classes(rows: list[dict]) -> dict:
    out: dict[str, list] = {}
    for r in rows:
        for f in r["failures"]:
            out.setdefault(failure_class(f), []).append(f"random:{r['seed']} {r['autopilot']}/{r['camera']}: {f}")
    return out


def markdown(summary: dict) -> str:
    def f(q, key, fmt):
        return "-" if q is None else format(q[key], fmt)
    lines = ["| autopilot / camera | scenes passed | in frame (held), p05 / median | framing RMS held per shot, "
             "median / p95 | plan floor, median / p95 | closest to an actor, min / p05 (m) |",
             "| --- | --- | --- | --- | --- | --- |"]
    for key, s in summary.items():
        lines.append(f"| {key} | {s['passed']} / {s['flights']} ({s['pass_rate']:.1%}) | "
                     f"{f(s['in_frame_steady'], 'p05', '.1%')} / {f(s['in_frame_steady'], 'median', '.1%')} | "
                     f"{f(s['framing_rms_steady_per_shot'], 'median', '.3f')} / "
                     f"{f(s['framing_rms_steady_per_shot'], 'p95', '.3f')} | "
                     f"{f(s['plan_floor'], 'median', '.3f')} / {f(s['plan_floor'], 'p95', '.3f')} | "
                     f"{f(s['closest_m'], 'min', '.2f')} / {f(s['closest_m'], 'p05', '.2f')} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", default="0-199")
    p.add_argument("--autopilots", default="ardupilot,px4")
    p.add_argument("--cameras", default="fixed,gimbal3")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "scenes.json"))
    p.add_argument("--logs", default=None)
    p.add_argument("--markdown", action="store_true")
    args = p.parse_args(argv)
    logs = args.logs or tempfile.mkdtemp(prefix="scenes-")
    Path(logs).mkdir(parents=True, exist_ok=True)
    jobs = [(s, a, c, logs) for s in seeds_of(args.seeds) for a in args.autopilots.split(",")
            for c in args.cameras.split(",")]
    t0 = time.perf_counter()
    rows = []
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        for row in pool.map(fly, jobs):
            rows.append(row)
            mark = "pass" if row["passed"] else "FAIL " + "; ".join(row["failures"])
            print(f"random:{row['seed']} {row['autopilot']}/{row['camera']} ({row['wall_s']:.0f} s): {mark}",
                  flush=True)
    summary = summarize(rows)
    result = {"machine": platform.node(), "python": sys.version.split()[0], "wall_s": time.perf_counter() - t0,
              "logs": logs, "summary": summary, "classes": classes(rows), "rows": rows}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1))
    print(markdown(summary))
    for kind, cases in result["classes"].items():
        print(f"{kind}: {len(cases)}")
    print(f"results: {args.out}; logs: {logs}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
