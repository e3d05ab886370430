"""Draw the paper's four experiments, flown kinematically, as PNGs for the README.

    python benchmarks/plot_transitions.py [--out docs/img] [--camera fixed]

Per scenario one figure: top-down paths (actors, drone, camera direction every second)
with framing-space interpolation and with the linear-world baseline, and each actor's
screen x over time for both. Also writes the figures' numbers to
benchmarks/results/transitions.json.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Circle, Rectangle  # noqa: E402

from groundstation.config import load_config  # noqa: E402
from groundstation.safety import geofence_bounds  # noqa: E402
from kinematic import SCRIPTS, rehearse, summary  # noqa: E402

COLORS = {"A": "tab:red", "B": "tab:blue"}


def top_down(ax, ticks, arena, title):
    sx, sy, _ = arena.size
    lo, hi = geofence_bounds(arena)
    ax.add_patch(Rectangle((-sx / 2, -sy / 2), sx, sy, fill=False, lw=1.5, color="k"))
    ax.add_patch(Rectangle((lo[0], lo[1]), hi[0] - lo[0], hi[1] - lo[1], fill=False, ls="--", lw=0.8, color="grey"))
    names = sorted(ticks[0].actors)
    for n in names:
        xs = [k.actors[n][0] for k in ticks]
        ys = [k.actors[n][1] for k in ticks]
        c = COLORS.get(n, "tab:green")
        ax.plot(xs, ys, color=c, lw=1, alpha=0.6)
        ax.add_patch(Circle((xs[-1], ys[-1]), arena.actor_radius, color=c, alpha=0.12))
        ax.plot(xs[-1], ys[-1], "o", color=c)
        ax.annotate(n, (xs[-1], ys[-1]), textcoords="offset points", xytext=(5, 5), color=c)
    px = [k.position[0] for k in ticks]
    py = [k.position[1] for k in ticks]
    ax.plot(px, py, color="k", lw=1.5, label="drone")
    lost = [k for k in ticks[1:] if not k.in_frame]
    if lost:
        ax.plot([k.position[0] for k in lost], [k.position[1] for k in lost], ".", color="orange",
                ms=4, label="an actor out of frame")
    every = max(1, int(round(1.0 / (ticks[1].t - ticks[0].t))))
    for k in ticks[::every]:
        ax.arrow(k.position[0], k.position[1], 0.35 * math.cos(k.course), 0.35 * math.sin(k.course),
                 head_width=0.08, color="k", alpha=0.5, lw=0.5)
    ax.set_aspect("equal")
    ax.set_xlim(-sx / 2 - 0.2, sx / 2 + 0.2)
    ax.set_ylim(-sy / 2 - 0.2, sy / 2 + 0.2)
    ax.set_title(title, fontsize=9)
    ax.legend(loc="lower right", fontsize=7)


def screen_plot(ax, ticks, title):
    ts = [k.t for k in ticks[1:]]
    for n in sorted(ticks[0].seen):
        c = COLORS.get(n, "tab:green")
        xs = [max(-1.5, min(1.5, k.seen[n][0])) if k.seen[n][2] > 0 else math.nan for k in ticks[1:]]
        ax.plot(ts, xs, color=c, label=f"{n} seen")
        ax.plot(ts, [k.wanted[n][0] for k in ticks[1:]], color=c, ls=":", lw=1, label=f"{n} wanted")
    ax.axhspan(1.0, 1.5, color="grey", alpha=0.2)
    ax.axhspan(-1.5, -1.0, color="grey", alpha=0.2)
    ax.set_ylim(-1.5, 1.5)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("screen x")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=6, ncol=2, loc="lower right")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=str(ROOT / "docs" / "img"), help="folder for the PNGs")
    p.add_argument("--camera", default=None, help="camera of config/camera.toml (default: its default)")
    p.add_argument("--dt", type=float, default=0.05, help="kinematic step (s)")
    args = p.parse_args(argv)
    cfg = load_config()
    try:
        camera = cfg.camera(args.camera)
    except ValueError as exc:
        print(f"plot_transitions: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    numbers = {}
    for name in SCRIPTS:
        runs = {mode: rehearse(name, mode, camera, dt=args.dt) for mode in ("framing", "linear")}
        fig, axes = plt.subplots(2, 2, figsize=(11, 8.5))
        shots = " -> ".join(f"'{s}'" for _, s in SCRIPTS[name][0])
        fig.suptitle(f"{name}: {shots}", fontsize=9)
        for col, mode in enumerate(("framing", "linear")):
            s = summary(runs[mode])
            numbers[f"{name}/{mode}"] = s
            label = "framing-space interpolation" if mode == "framing" else "linear world interpolation"
            top_down(axes[0][col], runs[mode], cfg.arena,
                     f"{label}: in frame {100 * s['in_frame']:.1f}% of ticks, "
                     f"min clearance {s['clearance_min']:.2f} m")
            err = f"{s['error_max']:.3f}" if math.isfinite(s["error_max"]) else "lost"
            screen_plot(axes[1][col], runs[mode], f"screen x over time (max composition error {err})")
        fig.tight_layout()
        path = out / f"transitions-{name}.png"
        fig.savefig(path, dpi=80)
        plt.close(fig)
        print(f"{path}: framing in frame {numbers[f'{name}/framing']['in_frame']:.3f}, "
              f"linear {numbers[f'{name}/linear']['in_frame']:.3f}")
    results = ROOT / "benchmarks" / "results"
    results.mkdir(parents=True, exist_ok=True)
    clean = {k: {m: (v if math.isfinite(v) else None) for m, v in s.items()} for k, s in numbers.items()}
    (results / "transitions.json").write_text(json.dumps(clean, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
