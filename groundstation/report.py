"""``groundstation report LOG``: a flight log drawn to PNG, like the paper's figures.

Three figures: the top-down paths of the drones (with their heading every second) and of
the actors inside the arena outline and geofence; the framing error over time; and the
setpoint tracking error (distance from the drone to its navigation setpoint) over time.
Safety changes and events are marked on the time plots.

Reads the ``tick`` records the runtime writes (see :mod:`groundstation.flightlog`):
``drone``, ``t``, ``pose`` (encode_pose), ``actors`` ({name: [x, y, z]}), ``setpoint``
(encode_setpoint), ``goal`` (encode_goal), ``command`` (encode_command), ``framing_error``
(float | null), ``in_frame`` (bool | null), ``safety`` (str); and ``event`` records. The
arena size comes from the header's ``meta.arena`` ([x, y, z] m) when the runtime wrote
it, otherwise from the configuration.

Extraction (:func:`log_series`) and the numbers (:func:`series_stats`) are pure; only
:func:`draw` and :func:`run` touch matplotlib and files.

It also says where the run's MAVLink recordings are (:func:`tlogs_of`): the ``tlog``
records the runtime writes, else the ``<stem>.<drone>.tlog`` files beside the log.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

from groundstation.config import ArenaConfig, ConfigError, load_config
from groundstation.flightlog import FlightLogError, read_log, tlog_path
from groundstation.frames import heading_of_enu_q

EXIT_USAGE = 2


@dataclass
class DroneSeries:
    """One drone's ticks as columns (s, m, rad; NaN where a tick had no value)."""

    t: list[float] = field(default_factory=list)
    position: list[tuple[float, float, float]] = field(default_factory=list)
    heading: list[float] = field(default_factory=list)
    setpoint: list[tuple[float, float, float]] = field(default_factory=list)
    goal: list[tuple[float, float, float]] = field(default_factory=list)
    framing_error: list[float] = field(default_factory=list)
    in_frame: list[bool | None] = field(default_factory=list)
    safety: list[str] = field(default_factory=list)

    def tracking_error(self) -> list[float]:
        """Distance from the drone to its navigation setpoint at each tick (m; NaN without one)."""
        return [math.dist(p, s) if _finite3(p) and _finite3(s) else math.nan
                for p, s in zip(self.position, self.setpoint)]


@dataclass
class LogSeries:
    """Everything the figures draw: per-drone series, actor paths, events, the arena."""

    drones: dict[str, DroneSeries]
    actors: dict[str, tuple[list[float], list[tuple[float, float, float]]]]
    events: list[dict]
    arena: tuple[float, float, float] | None
    truncated: bool = False


_NAN3 = (math.nan, math.nan, math.nan)


def _finite3(v: Sequence[float]) -> bool:
    return all(math.isfinite(x) for x in v)


def _vec(v: Any) -> tuple[float, float, float]:
    if not isinstance(v, (list, tuple)) or len(v) != 3:
        return _NAN3
    return tuple(math.nan if x is None else float(x) for x in v)  # type: ignore[return-value]


def _point(d: Any) -> tuple[float, float, float]:
    return _vec(d.get("p")) if isinstance(d, Mapping) else _NAN3


def _num(x: Any) -> float:
    return float(x) if isinstance(x, (int, float)) and not isinstance(x, bool) else math.nan


def log_series(records: Sequence[Mapping[str, Any]], where: str = "flight log") -> LogSeries:
    """The tick and event records as columns. A tick record that is not what the runtime
    writes (no ``drone`` or ``t``) is a FlightLogError naming its position."""
    drones: dict[str, DroneSeries] = {}
    actors: dict[str, tuple[list[float], list[tuple[float, float, float]]]] = {}
    events: list[dict] = []
    arena = None
    for n, rec in enumerate(records, start=1):
        kind = rec.get("kind")
        if kind == "header":
            a = (rec.get("meta") or {}).get("arena")
            if isinstance(a, (list, tuple)) and len(a) == 3:
                arena = _vec(a)
        elif kind == "event":
            events.append(dict(rec))
        elif kind == "tick":
            name, t = rec.get("drone"), rec.get("t")
            if not isinstance(name, str) or not isinstance(t, (int, float)):
                raise FlightLogError(f"{where}: record {n}: a tick needs 'drone' (str) and 't' (s)")
            s = drones.setdefault(name, DroneSeries())
            s.t.append(float(t))
            pose = rec.get("pose")
            s.position.append(_point(pose))
            q = pose.get("q") if isinstance(pose, Mapping) else None
            if isinstance(q, list) and len(q) == 4 and all(isinstance(v, (int, float)) for v in q):
                s.heading.append(heading_of_enu_q(tuple(float(v) for v in q)))  # type: ignore[arg-type]
            else:
                s.heading.append(math.nan)
            s.setpoint.append(_point(rec.get("setpoint")))
            s.goal.append(_point(rec.get("goal")))
            s.framing_error.append(_num(rec.get("framing_error")))
            f = rec.get("in_frame")
            s.in_frame.append(f if isinstance(f, bool) else None)
            s.safety.append(str(rec.get("safety", "")))
            for actor, p in (rec.get("actors") or {}).items():
                ts, ps = actors.setdefault(actor, ([], []))
                if not ts or ts[-1] != float(t):  # several drones log the same actors each tick
                    ts.append(float(t))
                    ps.append(_vec(p))
    return LogSeries(drones, actors, events, arena)


def _rms(xs: Sequence[float]) -> float:
    v = [x for x in xs if math.isfinite(x)]
    return math.sqrt(sum(x * x for x in v) / len(v)) if v else math.nan


def series_stats(s: DroneSeries) -> dict[str, float]:
    """A drone's numbers: duration (s), framing error RMS and max (screen units),
    in-frame ratio (of the ticks that judged it), tracking error RMS and max (m)."""
    fe = [x for x in s.framing_error if math.isfinite(x)]
    judged = [f for f in s.in_frame if f is not None]
    te = [x for x in s.tracking_error() if math.isfinite(x)]
    return {
        "duration_s": (s.t[-1] - s.t[0]) if s.t else 0.0,
        "ticks": float(len(s.t)),
        "framing_error_rms": _rms(fe),
        "framing_error_max": max(fe) if fe else math.nan,
        "in_frame_ratio": (sum(judged) / len(judged)) if judged else math.nan,
        "tracking_error_rms_m": _rms(te),
        "tracking_error_max_m": max(te) if te else math.nan,
    }


def _safety_changes(s: DroneSeries) -> list[tuple[float, str]]:
    out = []
    prev = None
    for t, state in zip(s.t, s.safety):
        if state != prev:
            if prev is not None:
                out.append((t, state))
            prev = state
    return out


def draw(series: LogSeries, arena: ArenaConfig, out_dir: Path, stem: str) -> list[Path]:
    """Write ``<stem>-paths.png``, ``<stem>-framing.png`` and ``<stem>-tracking.png`` into
    ``out_dir``; returns the paths written."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt
    from matplotlib.patches import Circle, Rectangle

    out_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    sx, sy, _ = series.arena or arena.size
    m = arena.geofence_margin
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]

    # --- top-down paths ---------------------------------------------------------
    fig, ax = plt.subplots(figsize=(8, 8 * sy / sx if sx > 0 else 8))
    ax.add_patch(Rectangle((-sx / 2, -sy / 2), sx, sy, fill=False, lw=2, ec="black", label="arena"))
    ax.add_patch(Rectangle((-sx / 2 + m, -sy / 2 + m), sx - 2 * m, sy - 2 * m, fill=False, lw=1, ls="--",
                           ec="grey", label="geofence"))
    for k, (name, (_, ps)) in enumerate(sorted(series.actors.items())):
        xy = [(p[0], p[1]) for p in ps if _finite3(p)]
        if not xy:
            continue
        c = colours[(k + 3) % len(colours)]
        ax.plot([p[0] for p in xy], [p[1] for p in xy], color=c, lw=2, label=f"actor {name}")
        ax.plot(*xy[0], "o", color=c)
        ax.plot(*xy[-1], "s", color=c)
        ax.add_patch(Circle(xy[-1], arena.actor_radius, fill=False, ls=":", ec=c))
        ax.annotate(name, xy[-1], textcoords="offset points", xytext=(6, 6), color=c)
    for k, (name, s) in enumerate(sorted(series.drones.items())):
        c = colours[k % len(colours)]
        pts = [(p[0], p[1]) for p in s.position if _finite3(p)]
        if pts:
            ax.plot([p[0] for p in pts], [p[1] for p in pts], color=c, lw=1.5, label=f"drone {name}")
            ax.plot(*pts[0], "^", color=c)
        sp = [(p[0], p[1]) for p in s.setpoint if _finite3(p)]
        if sp:
            ax.plot([p[0] for p in sp], [p[1] for p in sp], color=c, lw=0.8, ls="--", label=f"{name} setpoint")
        # heading arrows once a second: where the camera looked
        last = -math.inf
        for t, p, h in zip(s.t, s.position, s.heading):
            if t - last >= 1.0 and _finite3(p) and math.isfinite(h):
                ax.arrow(p[0], p[1], 0.35 * math.cos(h), 0.35 * math.sin(h), width=0.01, head_width=0.08,
                         color=c, length_includes_head=True)
                last = t
    ax.set_xlim(-sx / 2 - 0.3, sx / 2 + 0.3)
    ax.set_ylim(-sy / 2 - 0.3, sy / 2 + 0.3)
    ax.set_aspect("equal")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_title("top-down paths (drone heading every 1 s; circle: actor safety radius)")
    ax.legend(loc="upper right", fontsize="small")
    ax.grid(True, alpha=0.3)
    written.append(_save(fig, out_dir / f"{stem}-paths.png", plt))

    # --- framing error and tracking over time -------------------------------------
    for what, ylabel, title, column in (
        ("framing", "framing error (screen units)", "framing error over time",
         lambda s: s.framing_error),
        ("tracking", "distance to setpoint (m)", "setpoint tracking: drone to navigation setpoint",
         lambda s: s.tracking_error()),
    ):
        fig, ax = plt.subplots(figsize=(10, 4))
        for k, (name, s) in enumerate(sorted(series.drones.items())):
            c = colours[k % len(colours)]
            ax.plot(s.t, column(s), color=c, lw=1.2, label=name)
            if what == "framing":
                out = [t for t, f in zip(s.t, s.in_frame) if f is False]
                if out:
                    ax.plot(out, [0.0] * len(out), "|", color="red", ms=10,
                            label=f"{name} out of frame")
            for t, state in _safety_changes(s):
                ax.axvline(t, color=c, ls=":", lw=1)
                ax.annotate(f"{name} {state}", (t, 1.0), xycoords=("data", "axes fraction"), rotation=90,
                            va="top", ha="right", fontsize="x-small", color=c)
        for e in series.events:
            if e.get("level") in ("warning", "error") and isinstance(e.get("t"), (int, float)):
                ax.axvline(e["t"], color="red" if e["level"] == "error" else "orange", lw=0.6, alpha=0.6)
        ax.set_xlabel("t (s)")
        ax.set_ylabel(ylabel)
        ax.set_title(title + " (dotted: safety changes; red/orange: error/warning events)")
        ax.set_ylim(bottom=0.0)
        ax.grid(True, alpha=0.3)
        if series.drones:
            ax.legend(loc="upper right", fontsize="small")
        written.append(_save(fig, out_dir / f"{stem}-{what}.png", plt))
    return written


def _save(fig, path: Path, plt) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


@dataclass(frozen=True)
class TlogInfo:
    """One drone's .tlog as the log names it: ``path`` (resolved beside the log),
    ``exists``, and the flight log's error event if the recording stopped (else None)."""

    drone: str
    path: Path
    exists: bool
    error: str | None = None


def tlogs_of(records: Sequence[Mapping[str, Any]], log_path: str | Path) -> list[TlogInfo]:
    """The .tlog files of the run(s) in ``records``: from its ``tlog`` records (a bare name
    is beside ``log_path``), or, for a log without them, the ``<stem>.<drone>.tlog`` files
    found beside it for each drone that ticked. Reads only the file system's ``exists``."""
    log_path = Path(log_path)
    found: dict[Path, TlogInfo] = {}
    errors: dict[str, str] = {}
    for rec in records:
        kind = rec.get("kind")
        if kind == "event" and rec.get("level") == "error" and str(rec.get("message", "")).startswith("tlog "):
            errors.setdefault(str(rec.get("drone")), str(rec["message"]))
        elif kind == "tlog" and isinstance(rec.get("path"), str) and isinstance(rec.get("drone"), str):
            p = Path(rec["path"])
            p = p if p.is_absolute() or p.parent != Path(".") else log_path.parent / p
            found.setdefault(p, TlogInfo(rec["drone"], p, p.is_file()))
    if not found:
        drones = sorted({str(r["drone"]) for r in records if r.get("kind") == "tick" and isinstance(r.get("drone"), str)})
        for name in drones:
            p = tlog_path(log_path, name)
            if p.is_file():
                found[p] = TlogInfo(name, p, True)
    return [TlogInfo(i.drone, i.path, i.exists, errors.get(i.drone)) for i in found.values()]


def tlog_lines(tlogs: Sequence[TlogInfo]) -> list[str]:
    """What ``report`` prints about the recordings (one line each, or that there is none)."""
    if not tlogs:
        return ["no MAVLink recording (.tlog) for this log (vehicle.toml link.tlog = false, or an older run)"]
    lines = []
    for i in tlogs:
        if not i.exists:
            lines.append(f"{i.drone}: MAVLink recording {i.path}: not written ({i.error or 'the file is missing'})")
            continue
        note = f"; recording stopped early: {i.error}" if i.error else ""
        lines.append(f"{i.drone}: MAVLink recording {i.path} (opens in MAVExplorer, QGroundControl, "
                     f"mavlogdump.py){note}")
    return lines


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", metavar="LOG", help="a flight log (JSON lines) written by fly or sim")
    parser.add_argument("--out", metavar="DIR", help="folder for the PNG files (default: beside the log)")
    parser.add_argument("--config", metavar="DIR", help="configuration folder (for the arena when the log "
                        "does not say it)")


def run(args: argparse.Namespace) -> int:
    """Draw the log; print the files written and each drone's numbers. Errors: one line, exit 2."""
    path = Path(args.log)
    try:
        contents = read_log(path)
        series = log_series(contents.records, str(path))
        arena = load_config(getattr(args, "config", None)).arena
    except (FlightLogError, ConfigError) as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    tlogs = tlog_lines(tlogs_of(contents.records, path))
    if not series.drones:
        print(f"error: {path}: no tick records to draw", file=sys.stderr)
        for line in tlogs:
            print(line)
        return EXIT_USAGE
    if contents.truncated:
        print(f"warning: {path}: the last record was cut (a crash?); drawing up to it", file=sys.stderr)
    out_dir = Path(args.out) if args.out else path.parent
    stem = path.stem
    try:
        written = draw(series, arena, out_dir, stem)
    except OSError as e:
        print(f"error: {out_dir}: cannot write the figures ({e.strerror or e})", file=sys.stderr)
        return EXIT_USAGE
    for p in written:
        print(p)
    for name, s in sorted(series.drones.items()):
        st = series_stats(s)
        print(f"{name}: {st['duration_s']:.1f} s, {int(st['ticks'])} ticks, framing error rms "
              f"{st['framing_error_rms']:.3f} max {st['framing_error_max']:.3f}, in frame "
              f"{st['in_frame_ratio']:.0%}, tracking rms {st['tracking_error_rms_m']:.3f} m "
              f"max {st['tracking_error_max_m']:.3f} m")
    for line in tlogs:
        print(line)
    return 0
