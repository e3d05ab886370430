"""The pure half of the web interface: what the page shows, as plain values.

The page is a client of :class:`groundstation.telemetry.Station` only. Once per display
tick :class:`FramePump` reads the latest telemetry and scene and turns them into one JSON
frame (coalescing: however fast telemetry arrives, the browser gets at most one frame per
tick, and none when nothing changed), the monitor's crew table (a row per drone) and the
programme monitor's camera and label (the drone on air, issue 17) included.
Geometry here follows the project's camera model (``groundstation.framing.camera``: camera
space x right, y forward, z up; screen x right, y up, [-1, 1] at the frame's edges) so the
three.js views agree with the planner.
"""

from __future__ import annotations

import ipaddress
import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Sequence

from groundstation.framing.camera import Camera, Orientation, project
from groundstation.telemetry import CameraView, Scene, Station, Telemetry
from groundstation.types import Vec3

# The control panel's buttons as the command lines the runtime's prompt accepts (issue 7).
CONTROL_LINES: Mapping[str, str] = {
    "arm": "arm",
    "disarm": "disarm",
    "takeoff": "takeoff",
    "land": "land",
    "hold": "hold",
    "record_start": "record start",
    "record_stop": "record stop",
    "kill": "kill confirm",  # the page has asked already
}
FRUSTUM_DEPTH = 1.5  # m, how far the drawn camera frusta reach
PATH_SPACING = 0.05  # m between the dots that draw a planned path
# The monitor's crew table (issue 16): one row per drone, these columns (key, header).
CREW_COLUMNS: Sequence[tuple[str, str]] = (
    ("drone", "drone"),
    ("mode", "mode"),
    ("safety", "safety"),
    ("links", "link / mocap"),
    ("shot", "shot"),
    ("progress", "prog."),
    ("framing", "in frame, err"),
    ("battery", "bat."),
)
CREW_SHOT_CHARS = 20  # a longer shot sentence is cut to this many characters (with "…")
PROGRAMME_SHOT_CHARS = 32  # the programme label's sentence is cut to this many characters


class UiError(ValueError):
    """A bad web-interface setting (host, port, token): one line saying which and why."""


# --- binding -----------------------------------------------------------------


def is_loopback(host: str) -> bool:
    """True for 127.0.0.0/8, ::1 and ``localhost``."""
    if host.strip().lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def check_binding(host: str, port: int, token: str | None) -> None:
    """Refuse a bind that would expose the controls without a token (raise :class:`UiError`)."""
    if not 0 <= int(port) <= 65535:
        raise UiError(f"--ui-port {port}: not a TCP port (0..65535)")
    if token is not None and not token.strip():
        raise UiError("--ui-token: empty token")
    if not is_loopback(host) and token is None:
        raise UiError(f"--ui-host {host}: not a loopback address, so the interface needs --ui-token "
                      "(open it as http://HOST:PORT/?token=...)")


# --- camera geometry -----------------------------------------------------------


def camera_of(view: CameraView) -> Camera:
    return Camera(view.hfov, view.aspect)


def camera_euler(view: CameraView) -> tuple[float, float, float]:
    """three.js Euler angles (x, y, z; order 'ZXY', rad) of the rotation from camera space
    (x right, y forward, z up) to the world: R = Rz(yaw - pi/2) Rx(pitch) Ry(roll)."""
    return (view.pitch, view.roll, view.yaw - 0.5 * math.pi)


def rotation_from_euler_zxy(ex: float, ey: float, ez: float) -> tuple[Vec3, Vec3, Vec3]:
    """Rows of Rz(ez) Rx(ex) Ry(ey), as three.js builds an 'ZXY' Euler (for checking)."""
    cx, sx = math.cos(ex), math.sin(ex)
    cy, sy = math.cos(ey), math.sin(ey)
    cz, sz = math.cos(ez), math.sin(ez)
    rz = ((cz, -sz, 0.0), (sz, cz, 0.0), (0.0, 0.0, 1.0))
    rx = ((1.0, 0.0, 0.0), (0.0, cx, -sx), (0.0, sx, cx))
    ry = ((cy, 0.0, sy), (0.0, 1.0, 0.0), (-sy, 0.0, cy))

    def mul(a, b):
        return tuple(tuple(sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)) for i in range(3))

    return mul(mul(rz, rx), ry)


def frustum_local(hfov: float, aspect: float, depth: float = FRUSTUM_DEPTH) -> list[tuple[Vec3, Vec3]]:
    """Line segments (camera space, m) of a frustum ``depth`` deep: four edges from the lens
    and the image rectangle at ``depth``."""
    cam = Camera(hfov, aspect)
    hx, hz = depth / cam.sx, depth / cam.sy
    corners = [(-hx, depth, hz), (hx, depth, hz), (hx, depth, -hz), (-hx, depth, -hz)]
    apex = (0.0, 0.0, 0.0)
    return [(apex, c) for c in corners] + [(corners[i], corners[(i + 1) % 4]) for i in range(4)]


def frustum_world(view: CameraView, depth: float = FRUSTUM_DEPTH) -> list[Vec3]:
    """The four far corners (world, m) of a camera's frustum: top-left, top-right,
    bottom-right, bottom-left as seen in its image."""
    right, forward, up = Orientation(view.yaw, view.pitch, view.roll).basis()
    out = []
    for a, b in frustum_local(view.hfov, view.aspect, depth)[:4]:
        x, y, z = b
        out.append(tuple(view.position[i] + x * right[i] + y * forward[i] + z * up[i] for i in range(3)))
    return out


def preview_camera(view: CameraView) -> dict[str, Any]:
    """The three.js camera that renders what ``view`` sees (the preview's, and the programme
    monitor's): position, look-at point (1 m along the optical axis), up vector, vertical
    fov (deg) and aspect."""
    right, forward, up = Orientation(view.yaw, view.pitch, view.roll).basis()
    p = view.position
    return {
        "position": list(p),
        "look_at": [p[i] + forward[i] for i in range(3)],
        "up": list(up),
        "vfov_deg": math.degrees(camera_of(view).vfov),
        "hfov_deg": math.degrees(view.hfov),
        "aspect": view.aspect,
    }


def project_actors(view: CameraView, actors: Mapping[str, Vec3]) -> dict[str, list[float] | None]:
    """Where each actor's eye point lands on the camera's image (screen units), None
    when it is behind the camera."""
    cam = camera_of(view)
    o = Orientation(view.yaw, view.pitch, view.roll)
    out: dict[str, list[float] | None] = {}
    for name, p in actors.items():
        x, y, depth = project(cam, view.position, o, p)
        out[name] = [x, y] if depth > 0.0 and math.isfinite(x) and math.isfinite(y) else None
    return out


def resample_path(points: Sequence[Vec3], spacing: float = PATH_SPACING, limit: int = 2000) -> list[list[float]]:
    """Points every ``spacing`` m along a polyline (the dots that draw a planned path)."""
    if not points:
        return []
    out = [list(points[0])]
    for a, b in zip(points, points[1:]):
        d = math.dist(a, b)
        n = max(1, int(d / spacing))
        for k in range(1, n + 1):
            s = k / n
            out.append([a[i] + s * (b[i] - a[i]) for i in range(3)])
            if len(out) >= limit:
                return out
    return out


# --- the frame the page applies ---------------------------------------------------


def _num(v: Any) -> float | None:
    return float(v) if isinstance(v, (int, float)) and math.isfinite(v) else None


def monitor_values(tel: Telemetry | None) -> dict[str, Any]:
    """The monitor panel's live values for one drone (degrees for display)."""
    if tel is None:
        return {}
    deg = lambda a: None if _num(a) is None else math.degrees(a)  # noqa: E731
    return {
        "t": tel.t,
        "mode": tel.mode,
        "armed": tel.armed,
        "battery": _num(tel.battery),
        "distance_to_setpoint": _num(tel.distance_to_setpoint),
        "yaw_deg": deg(tel.yaw),
        "pitch_deg": deg(tel.pitch),
        "roll_deg": deg(tel.roll),
        "framing_error": _num(tel.framing_error),
        "in_frame": tel.in_frame,
        "jitter_ms": _num(tel.jitter_ms),
        "deadline_misses": tel.deadline_misses,
        "safety": tel.safety,
        "shot": tel.shot,
        "shot_progress": _num(tel.shot_progress),
        "link_ok": tel.link_ok,
        "mocap_ok": tel.mocap_ok,
        "camera": tel.camera,
        "recording": tel.recording,
        "warnings": list(tel.warnings),
        "mavlink_dropped": dict(tel.mavlink_dropped),
        "natnet_rejected": dict(tel.natnet_rejected),
    }


def shorten(text: str, limit: int = CREW_SHOT_CHARS) -> str:
    """``text`` cut to ``limit`` characters, the cut marked with "…"."""
    text = " ".join(text.split())
    return text if len(text) <= limit else text[:max(1, limit - 1)].rstrip() + "…"


def _pct(v: float | None) -> str:
    return "-" if v is None else f"{100.0 * v:.0f} %"


def crew_row(drone: str, tel: Telemetry | None, selected: bool, on_air: bool = False) -> dict[str, Any]:
    """The crew table's row of one drone from its latest telemetry: the figures (as the
    monitor has them) and ``cells``, the texts of :data:`CREW_COLUMNS` in order, with
    ``warn`` marking the cells to show as alarms (safety not ok, a link lost, out of frame).
    ``on_air``: the programme shows this drone (the page marks its name, the tally)."""
    if tel is None:
        return {"drone": drone, "selected": selected, "on_air": on_air, "heard": False, "mode": "", "armed": False,
                "safety": "", "link_ok": False, "mocap_ok": False, "shot": "", "shot_progress": None,
                "in_frame": None, "framing_error": None, "battery": None,
                "cells": [drone, "no telemetry"] + ["-"] * (len(CREW_COLUMNS) - 2),
                "warn": [False, True] + [False] * (len(CREW_COLUMNS) - 2)}
    progress, err, battery = _num(tel.shot_progress), _num(tel.framing_error), _num(tel.battery)
    links = f"{'ok' if tel.link_ok else 'LOST'} / {'ok' if tel.mocap_ok else 'LOST'}"
    in_frame = "-" if tel.in_frame is None else ("yes" if tel.in_frame else "OUT")
    framing = in_frame if err is None else f"{in_frame} {err:.3f}"
    return {
        "drone": drone,
        "selected": selected,
        "on_air": on_air,
        "heard": True,
        "mode": tel.mode,
        "armed": tel.armed,
        "safety": tel.safety,
        "link_ok": tel.link_ok,
        "mocap_ok": tel.mocap_ok,
        "shot": tel.shot,
        "shot_progress": progress,
        "in_frame": tel.in_frame,
        "framing_error": err,
        "battery": battery,
        "cells": [drone, f"{tel.mode or '?'} {'armed' if tel.armed else 'disarmed'}", tel.safety or "-", links,
                  shorten(tel.shot) if tel.shot else "-", _pct(progress) if tel.shot else "-", framing,
                  _pct(battery)],
        "warn": [False, False, (tel.safety or "ok") != "ok", not (tel.link_ok and tel.mocap_ok), False, False,
                 tel.in_frame is False, False],
    }


def crew_rows(selected: str, drones: Sequence[str], telemetry: Mapping[str, Telemetry | None],
              on_air: str | None = None) -> list[dict[str, Any]]:
    """The monitor's crew table: one row per drone of the station, in the station's order."""
    return [crew_row(d, telemetry.get(d), d == selected, d == on_air) for d in drones]


def programme_view(programme: Mapping[str, Any], t: float, views: Mapping[str, CameraView],
                   telemetry: Mapping[str, Telemetry | None]) -> dict[str, Any]:
    """The programme monitor (issue 17) from the scene's ``programme`` at station time ``t``:
    the drone on air (None: black), how long it has been, the shot it flies now (its
    telemetry's; the sentence of its cut while none is heard), the automatic editor's state,
    the ``label`` the page shows, and the ``camera`` to render it from (as the preview's,
    :func:`preview_camera`; None while nothing is on air or its camera is unknown)."""
    on_air = programme.get("on_air") or None
    auto = bool(programme.get("auto"))
    cuts = programme.get("cuts") or ()
    if on_air is None:
        label = "PROGRAMME: black" if cuts else "PROGRAMME: nothing on air"
        return {"on_air": None, "auto": auto, "for_s": None, "shot": "", "label": label, "camera": None}
    tel = telemetry.get(on_air)
    shot = tel.shot if tel is not None and tel.shot else next(
        (c.get("sentence") or "" for c in reversed(cuts) if c.get("drone") == on_air), "")
    for_s = max(0.0, t - float(programme.get("since") or 0.0))
    what = f"'{shorten(shot, PROGRAMME_SHOT_CHARS)}'" if shot else "(no shot)"
    view = views.get(on_air)
    return {"on_air": on_air, "auto": auto, "for_s": for_s, "shot": shot,
            "label": f"PROGRAMME: {on_air} {what} {for_s:.1f} s",
            "camera": preview_camera(view) if view is not None else None}


def _drone_pose(tel: Telemetry | None, view: CameraView | None) -> dict[str, Any] | None:
    pos = tel.position if tel is not None and tel.position is not None else (view.position if view else None)
    if pos is None:
        return None
    yaw = tel.yaw if tel is not None and tel.yaw is not None else (view.yaw if view else 0.0)
    return {
        "position": list(pos),
        "yaw": yaw,
        "pitch": (tel.pitch if tel is not None and tel.pitch is not None else 0.0),
        "roll": (tel.roll if tel is not None and tel.roll is not None else 0.0),
        "setpoint": list(tel.setpoint) if tel is not None and tel.setpoint is not None else None,
    }


def build_frame(selected: str, drones: Sequence[str], telemetry: Mapping[str, Telemetry | None],
                scene: Scene, paths: Mapping[str, list[list[float]]] | None = None) -> dict[str, Any]:
    """One display frame from the latest telemetry of every drone and the scene.

    ``paths`` are the planned paths to (re)send (only those that changed; see FramePump).
    """
    views = {v.drone: v for v in scene.cameras}
    sel_tel = telemetry.get(selected)
    sel_view = views.get(selected)
    actors = {n: list(p) for n, p in scene.actors.items()}
    programme = programme_view(scene.programme, scene.t, views, telemetry)
    frame: dict[str, Any] = {
        "t": scene.t,
        "selected": selected,
        "drones": {},
        "cameras": {},
        "actors": {n: {"position": p, "heading": scene.actor_headings.get(n, 0.0)} for n, p in actors.items()},
        "monitor": monitor_values(sel_tel),
        "crew": crew_rows(selected, drones, telemetry, programme["on_air"]),
        "programme": programme,
        "targets": {n: list(xy) for n, xy in (sel_tel.target_screen.items() if sel_tel else ())},
        "screen": {n: list(xy) for n, xy in (sel_tel.screen.items() if sel_tel else ())},
        "preview": None,
        "expected_screen": {},
        "paths": dict(paths or {}),
    }
    for d in drones:
        pose = _drone_pose(telemetry.get(d), views.get(d))
        if pose is not None:
            frame["drones"][d] = pose
    for d, v in views.items():
        frame["cameras"][d] = {"position": list(v.position), "euler": list(camera_euler(v)),
                               "hfov": v.hfov, "aspect": v.aspect}
    if sel_view is not None:
        frame["preview"] = preview_camera(sel_view)
        frame["expected_screen"] = project_actors(sel_view, scene.actors)
    return frame


@dataclass
class FramePump:
    """Coalesces telemetry to the display rate: :meth:`next_frame` is called once per
    display tick and returns the frame to send, or None when no drone ticked and the
    scene did not change since the last one. Paths are sent only when they change."""

    station: Station
    _last_key: tuple | None = None
    _paths: dict[str, tuple] = field(default_factory=dict)
    frames: int = 0

    def next_frame(self) -> dict[str, Any] | None:
        drones = list(self.station.drones)
        selected = self.station.selected
        telemetry = {d: self.station.telemetry(d) for d in drones}
        scene = self.station.scene()
        key = (selected, scene.t, tuple(None if telemetry[d] is None else telemetry[d].t for d in drones))
        if key == self._last_key:
            return None
        self._last_key = key
        changed = {}
        for d, pts in scene.paths.items():
            sig = tuple(tuple(p) for p in pts)
            if self._paths.get(d) != sig:
                self._paths[d] = sig
                changed[d] = resample_path(pts)
        for d in list(self._paths):
            if d not in scene.paths:
                del self._paths[d]
                changed[d] = []
        self.frames += 1
        return build_frame(selected, drones, telemetry, scene, changed)


# --- the interpreter's input helpers ----------------------------------------------


def complete(line: str, words: Iterable[str]) -> tuple[str, list[str]]:
    """Complete the last word of ``line`` from ``words`` (what the prompt offers there,
    ``groundstation.operator.completions``; case-insensitive prefix): the line extended by
    the longest common prefix of the matches, and the matches themselves."""
    head, _, last = line.rpartition(" ")
    prefix = f"{head} " if head or line.startswith(" ") else ""
    matches = [w for w in words if w.lower().startswith(last.lower())] if last else []
    if not matches:
        return line, []
    common = matches[0]
    for m in matches[1:]:
        n = 0
        while n < min(len(common), len(m)) and common[n].lower() == m[n].lower():
            n += 1
        common = common[:n]
    done = last + common[len(last):]  # what was typed keeps its case
    if len(matches) == 1:
        done += " "
    return prefix + done, matches


@dataclass
class CommandHistory:
    """The interpreter's history: :meth:`back` / :meth:`forward` walk it like a shell's."""

    lines: list[str] = field(default_factory=list)
    limit: int = 200
    _pos: int = 0

    def add(self, line: str) -> None:
        line = line.strip()
        if line and (not self.lines or self.lines[-1] != line):
            self.lines.append(line)
            del self.lines[:-self.limit]
        self._pos = len(self.lines)

    def back(self) -> str:
        if self.lines:
            self._pos = max(0, self._pos - 1)
            return self.lines[self._pos]
        return ""

    def forward(self) -> str:
        self._pos = min(len(self.lines), self._pos + 1)
        return self.lines[self._pos] if self._pos < len(self.lines) else ""
