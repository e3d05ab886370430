"""Benchmark: how well the closed loop frames each scenario, as one table.

    python benchmarks/bench_framing.py [--scenarios paper-1,walk-circle] [--quick]
        [--no-baseline] [--realtime 1,2] [--markdown] [--out benchmarks/results/framing.json]
        [--logs DIR] [--figures docs/img --before-logs /tmp/before-logs] [--replot]

Every scenario (paper-1..4 and walk-circle by default) is flown by the real runtime
(tracker, planner, navigator, controller) against the SITL fake over loopback MAVLink and
NatNet, lock-step on virtual time (groundstation.sim.run_lockstep): the numbers are the
same on any machine. Each one on both autopilot personalities of the fake (ardupilot, px4)
and the cameras of config/camera.toml (fixed, gimbal: roll and pitch, gimbal3: with yaw), with framing-space interpolation;
the paper's linear-world interpolation as the baseline only on ardupilot with the fixed
camera (the shipped defaults). ``--quick``: ardupilot and the fixed camera only.

The personality and the camera are picked by a temporary config folder laid over the
defaults (config files merge key by key): ``scenarios.toml`` with ``[NAME.drones.D1]
autopilot = "px4"``, and for the gimbal ``camera.toml`` with ``default = "gimbal"`` plus
``station.toml`` with ``[drones.D1] camera = "gimbal"`` (the shipped station.toml names
the fixed camera for D1, which would win over camera.toml's default); the camera the
runtime will really use is read back and checked.

``--realtime 1,2`` also runs ``groundstation sim --scenario NAME --speed S --json`` as a
subprocess (wall-clock time, ardupilot; the fixed camera and the 3-axis gimbal3, only the
fixed one with ``--quick``) per speed.

Results: benchmarks/results/framing.json (``rows``: one per flight, the summary's numbers;
a number the summary does not have, e.g. from an older runtime, is null). Flight logs go
to ``--logs`` (default: a new temporary folder): ``NAME.gslog`` for the defaults (ardupilot,
fixed, framing), ``NAME-AUTOPILOT-CAMERA-INTERPOLATION.gslog`` for the others.

``--figures DIR``: per scenario one PNG, DIR/framing-NAME.png: the framing error over time
"before" (the flight log ``--before-logs``/NAME.gslog, if there is one) and "after" (this
run's NAME.gslog), time counted from each flight's first framed tick, the RMS of each in
the legend; the ticks the summary counts (in flight, with a shot), so the RMS is the table's.
``--replot --logs DIR --figures docs/img``: only the figures, from a previous run's logs.

The script only imports ``groundstation``: run with another checkout first on PYTHONPATH
it measures that checkout (the results say which code was imported, and its commit).
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import groundstation
from groundstation.clock import run_virtual
from groundstation.sim import run_lockstep

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ("paper-1", "paper-2", "paper-3", "paper-4", "walk-circle")
AUTOPILOTS = ("ardupilot", "px4")
CAMERAS = ("fixed", "gimbal", "gimbal3")
# The summary's numbers in the table (out.get: an older runtime may not have them all).
FIELDS = ("framing_error_rms", "framing_error_rms_steady", "aim_error_deg_rms", "plan_framing_error_rms",
          "framing_error_max", "in_frame_ratio", "min_actor_distance_m", "tracking_error_rms_m")
KEYS = ("scenario", "autopilot", "camera", "interpolation", "mode")
SHORT = {"framing_error_rms": "framing rms", "framing_error_rms_steady": "steady rms",
         "aim_error_deg_rms": "aim rms (deg)", "plan_framing_error_rms": "plan floor",
         "framing_error_max": "framing max",
         "in_frame_ratio": "in frame", "min_actor_distance_m": "closest (m)",
         "tracking_error_rms_m": "tracking rms (m)"}


def code_info() -> dict:
    """Which groundstation this measures: its folder and, if it is a git checkout, the commit."""
    where = Path(groundstation.__file__).resolve().parent.parent
    try:
        commit = subprocess.run(["git", "-C", str(where), "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(where), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10).stdout.strip() != ""
    except (OSError, subprocess.SubprocessError):
        commit, dirty = "", False
    return {"code": str(where), "commit": commit or None, "dirty": dirty}


def log_name(name: str, autopilot: str = "ardupilot", camera: str = "fixed", interpolation: str = "framing") -> str:
    if (autopilot, camera, interpolation) == ("ardupilot", "fixed", "framing"):
        return f"{name}.gslog"
    return f"{name}-{autopilot}-{camera}-{interpolation}.gslog"


def config_dir(folder: Path, name: str, autopilot: str, camera: str) -> str | None:
    """A folder of TOML files over the defaults for this personality and camera (None: the defaults)."""
    if autopilot == "ardupilot" and camera == "fixed":
        return None
    folder.mkdir(parents=True, exist_ok=True)
    if autopilot != "ardupilot":
        (folder / "scenarios.toml").write_text(f'[{name}.drones.D1]\nautopilot = "{autopilot}"\n')
    if camera != "fixed":
        (folder / "camera.toml").write_text(f'default = "{camera}"\n')
        (folder / "station.toml").write_text(f'[drones.D1]\ncamera = "{camera}"\n')
    return str(folder)


def camera_used(cdir: str | None) -> str:
    """The camera run_lockstep gives the drone: station.toml's D1 camera, else camera.toml's default."""
    from groundstation.config import load_raw
    from groundstation.runtime import load_station_config
    drones = load_station_config(cdir).drones
    name = drones[0].camera if drones else ""
    return name or str(load_raw(cdir)["camera.toml"].get("default", ""))


def _clean(v):
    return v if not isinstance(v, float) or math.isfinite(v) else None


def row_of(out: dict, **keys) -> dict:
    row = dict(keys)
    row.update({k: _clean(out.get(k)) for k in FIELDS})
    row["ok"] = all(r.get("ok") for r in out.get("replies", [])) if "replies" in out else None
    row["left_arena"] = out.get("left_arena")
    row["duration_s"] = _clean(out.get("duration_s"))
    row["events"] = list(out.get("events", []))
    return row


def fly(name: str, autopilot: str, camera: str, interpolation: str, logs: Path) -> dict:
    cdir = config_dir(logs / f"config-{name}-{autopilot}-{camera}", name, autopilot, camera)
    used = camera_used(cdir)
    if used != camera:
        raise SystemExit(f"bench_framing: {name}: the drone would fly the {used!r} camera, not {camera!r}")
    log = logs / log_name(name, autopilot, camera, interpolation)
    t0 = time.perf_counter()
    out = run_virtual(run_lockstep(name, log_path=log, config_dir=cdir, interpolation=interpolation))
    row = row_of(out, scenario=name, autopilot=autopilot, camera=camera, interpolation=interpolation,
                 mode="lockstep")
    row["wall_s"] = round(time.perf_counter() - t0, 2)
    row["flight_log"] = str(log)
    return row


def groundstation_command() -> list[str]:
    exe = Path(sys.executable).parent / "groundstation"
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "groundstation"]


def fly_realtime(name: str, speed: float, logs: Path, camera: str = "fixed") -> dict:
    log = logs / f"{name}-{camera}-realtime-x{speed:g}.gslog"
    cdir = config_dir(logs / f"config-{name}-ardupilot-{camera}", name, "ardupilot", camera)
    t0 = time.perf_counter()
    proc = subprocess.run(groundstation_command() + ["sim", "--scenario", name, "--speed", f"{speed:g}", "--json",
                                                     "--log", str(log)] + (["--config", cdir] if cdir else []),
                          capture_output=True, text=True, timeout=600, cwd=str(logs))
    if proc.returncode != 0:
        print(f"bench_framing: {name} at speed {speed:g}: exit {proc.returncode}: {proc.stderr.strip()[-500:]}",
              file=sys.stderr)
        out = {}
    else:
        out = json.loads(proc.stdout)
    row = row_of(out, scenario=name, autopilot="ardupilot", camera=camera_used(cdir), interpolation="framing",
                 mode=f"realtime x{speed:g}")
    row["wall_s"] = round(time.perf_counter() - t0, 2)
    row["flight_log"] = str(log)
    for k in ("kept_up", "deadline_misses", "jitter_p99_ms"):
        row[k] = _clean(out.get(k))
    return row


def plan(scenarios, quick: bool, baseline: bool) -> list[tuple[str, str, str, str]]:
    runs = []
    for name in scenarios:
        for autopilot in (("ardupilot",) if quick else AUTOPILOTS):
            for camera in (("fixed",) if quick else CAMERAS):
                runs.append((name, autopilot, camera, "framing"))
                if baseline and autopilot == "ardupilot" and camera == "fixed":
                    runs.append((name, autopilot, camera, "linear"))
    return runs


# --------------------------------------------------------------------------- tables


def _fmt(k: str, v) -> str:
    if v is None:
        return "-"
    if k == "in_frame_ratio":
        return f"{100 * v:.1f}%"
    if k == "aim_error_deg_rms":
        return f"{v:.2f}"
    return f"{v:.3f}" if isinstance(v, float) else str(v)


def text_table(rows) -> str:
    head = list(KEYS) + [SHORT[k] for k in FIELDS]
    body = [[str(r[k]) for k in KEYS] + [_fmt(k, r.get(k)) for k in FIELDS] for r in rows]
    widths = [max(len(h), *(len(b[i]) for b in body)) if body else len(h) for i, h in enumerate(head)]
    line = lambda cells: "  ".join(c.ljust(w) if i < len(KEYS) else c.rjust(w)  # noqa: E731
                                   for i, (c, w) in enumerate(zip(cells, widths)))
    return "\n".join([line(head), line(["-" * w for w in widths])] + [line(b) for b in body])


def markdown_table(rows) -> str:
    head = list(KEYS) + [SHORT[k] for k in FIELDS]
    out = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] * len(KEYS) + ["---:"] * len(FIELDS)) + "|"]
    for r in rows:
        out.append("| " + " | ".join([str(r[k]) for k in KEYS] + [_fmt(k, r.get(k)) for k in FIELDS]) + " |")
    return "\n".join(out)


# --------------------------------------------------------------------------- figures


def framing_series(path: Path) -> tuple[list[float], list[float], float]:
    """(t since the first framed tick, framing error, its RMS) of the log's first drone.

    The ticks the summary counts (groundstation.sim.Collector): flying, above 0.3 m, with
    a shot and a framing error; NaN at the others (the lines break there). So the RMS is
    the table's framing_error_rms, give or take a tick."""
    from groundstation.flightlog import read_log
    ts, fe = [], []
    drone = None
    for rec in read_log(path).records:
        if rec.get("kind") != "tick":
            continue
        drone = drone or rec.get("drone")
        if rec.get("drone") != drone:
            continue
        pose = rec.get("pose") or {}
        z = (pose.get("p") or [0.0, 0.0, 0.0])[2]
        e = rec.get("framing_error")
        counted = (rec.get("phase", "flying") == "flying" and isinstance(z, (int, float)) and z > 0.3
                   and rec.get("shot", True) and rec.get("in_frame") is not None and isinstance(e, (int, float)))
        ts.append(float(rec["t"]))
        fe.append(float(e) if counted else math.nan)
    framed = [t for t, e in zip(ts, fe) if math.isfinite(e)]
    if not framed:
        return [], [], math.nan
    vals = [e for e in fe if math.isfinite(e)]
    return [t - framed[0] for t in ts], fe, math.sqrt(sum(e * e for e in vals) / len(vals))


def draw_figures(scenarios, logs: Path, before: Path | None, out_dir: Path) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name in scenarios:
        fig, ax = plt.subplots(figsize=(8, 3.2))
        drew = False
        for label, path, color in (("before, fixed", before / f"{name}.gslog" if before else None, "tab:grey"),
                                   ("after, fixed", logs / f"{name}.gslog", "tab:blue"),
                                   ("after, 3-axis gimbal", logs / log_name(name, camera="gimbal3"), "tab:orange")):
            if path is None or not path.exists():
                if label.startswith("before"):
                    ax.plot([], [], color=color, label="before: no flight log")
                continue
            ts, fe, rms = framing_series(path)
            after = label.startswith("after")  # drawn thin over a wide pale "before": both show where they agree
            ax.plot(ts, fe, color=color, lw=1.0 if after else 2.4, alpha=1.0 if after else 0.5,
                    label=f"{label}: rms {rms:.3f}" if math.isfinite(rms) else f"{label}: no framed ticks")
            drew = True
        if not drew:
            plt.close(fig)
            continue
        ax.set_xlim(left=-0.5)
        ax.set_ylim(bottom=0.0)
        ax.set_xlabel("t since the first framed tick (s)")
        ax.set_ylabel("framing error (screen units)")
        ax.set_title(f"{name}: framing error over time (ardupilot, lock-step; before = 95f9118)", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
        fig.tight_layout()
        path = out_dir / f"framing-{name}.png"
        fig.savefig(path, dpi=80)
        plt.close(fig)
        written.append(path)
    return written


# --------------------------------------------------------------------------- main


def _names(text: str) -> list[str]:
    return [s.strip() for s in text.split(",") if s.strip()]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenarios", default=",".join(SCENARIOS), help="comma-separated (default: %(default)s)")
    p.add_argument("--quick", action="store_true", help="ardupilot and the fixed camera only")
    p.add_argument("--no-baseline", action="store_true", help="skip the linear-interpolation baseline")
    p.add_argument("--realtime", default="", metavar="SPEEDS",
                   help="also `groundstation sim --speed S --json` per speed, e.g. 1,2 (defaults only)")
    p.add_argument("--realtime-cameras", default="fixed,gimbal3", metavar="CAMERAS",
                   help="the cameras of the --realtime runs (default: %(default)s; --quick: fixed)")
    p.add_argument("--no-lockstep", action="store_true", help="only the --realtime runs")
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "framing.json"), help="results JSON")
    p.add_argument("--markdown", action="store_true", help="also print the table as README-ready markdown")
    p.add_argument("--logs", default=None, metavar="DIR", help="flight logs here (default: a new temporary folder)")
    p.add_argument("--figures", default=None, metavar="DIR", help="draw DIR/framing-NAME.png per scenario")
    p.add_argument("--before-logs", default=None, metavar="DIR", help="the 'before' flight logs: DIR/NAME.gslog")
    p.add_argument("--replot", action="store_true",
                   help="fly nothing: draw --figures from the flight logs already in --logs")
    args = p.parse_args(argv)
    if args.replot and not (args.logs and args.figures):
        print("bench_framing: --replot needs --logs DIR (a previous run's) and --figures DIR", file=sys.stderr)
        return 2
    scenarios = _names(args.scenarios)
    from groundstation.fakes.actors import load_scenarios
    known = load_scenarios()
    unknown = [s for s in scenarios if s not in known]
    if unknown:
        print(f"bench_framing: no scenario {', '.join(unknown)} (known: {', '.join(sorted(known))})", file=sys.stderr)
        return 2
    try:
        speeds = [float(s) for s in _names(args.realtime)]
    except ValueError:
        print(f"bench_framing: --realtime: expected speeds like 1,2, got {args.realtime!r}", file=sys.stderr)
        return 2
    logs = Path(args.logs) if args.logs else Path(tempfile.mkdtemp(prefix="bench_framing-"))
    logs.mkdir(parents=True, exist_ok=True)
    before = Path(args.before_logs) if args.before_logs else None
    if args.replot:
        for path in draw_figures(scenarios, logs, before, Path(args.figures)):
            print(path)
        return 0
    info = code_info()
    print(f"groundstation from {info['code']} (commit {info['commit']}{', modified' if info['dirty'] else ''}); "
          f"flight logs in {logs}", file=sys.stderr)
    rows = []
    t_start = time.perf_counter()
    for (name, autopilot, camera, interpolation) in ([] if args.no_lockstep else
                                                     plan(scenarios, args.quick, not args.no_baseline)):
        row = fly(name, autopilot, camera, interpolation, logs)
        print(f"  {name} {autopilot} {camera} {interpolation}: framing rms "
              f"{_fmt('framing_error_rms', row['framing_error_rms'])} in {row['wall_s']:.1f} s", file=sys.stderr)
        rows.append(row)
    for name in scenarios:
        for speed in speeds:
            for camera in (("fixed",) if args.quick else _names(args.realtime_cameras)):
                row = fly_realtime(name, speed, logs, camera)
                print(f"  {name} {camera} realtime x{speed:g}: framing rms "
                      f"{_fmt('framing_error_rms', row['framing_error_rms'])} in {row['wall_s']:.1f} s", file=sys.stderr)
                rows.append(row)
    print(text_table(rows))
    if args.markdown:
        print()
        print(markdown_table(rows))
    results = {"machine": platform.machine(), "python": platform.python_version(), **info,
               "quick": args.quick, "seconds": round(time.perf_counter() - t_start, 1), "rows": rows}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"results: {out}", file=sys.stderr)
    if args.figures:
        for path in draw_figures(scenarios, logs, before, Path(args.figures)):
            print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
