"""The five-panel web interface (paper, section 6), served inside the caller's event loop.

NiceGUI lays the page out and runs its event handlers on the runtime's own asyncio loop
(uvicorn's ``Server.serve``), its ``ui.scene`` is three.js for the two rendered camera
views (the preview: the selected drone's camera; the programme monitor: the camera of the
drone on air) and the scene panel; ``page.js`` applies one coalesced frame per display
tick. Every button (the cut buttons and the automatic editor's toggle too) and the
interpreter send a command line through ``station.execute``: the page has no logic of its
own beyond drawing.
"""

from __future__ import annotations

import argparse
import asyncio
import hmac
import json
import logging
import math
import socket
import threading
import tempfile
import time
from http.cookies import SimpleCookie
from importlib import resources
from pathlib import Path
from typing import Any, Callable, Sequence
from urllib.parse import parse_qs

from groundstation.telemetry import CameraView, Reply, Station
from groundstation.ui.view import (
    CONTROL_LINES,
    CREW_COLUMNS,
    CommandHistory,
    FramePump,
    UiError,
    check_binding,
    complete,
    frustum_local,
    is_loopback,
    preview_camera,
)

log = logging.getLogger("groundstation.ui")

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8080
DEFAULT_RATE_HZ = 15.0
PREVIEW_WIDTH = 640  # px
PROGRAMME_WIDTH = 384  # px: beside the preview, in the right column with the cut buttons
SCENE_WIDTH = 520  # px
SCENE_HEIGHT = 280  # px
PLOT_WIDTH = 220  # px, the monitor's rolling plots
TOKEN_COOKIE = "gs_ui_token"
_served = False


def ui_url(host: str, port: int, token: str | None = None) -> str:
    """The address to open (with the token, when there is one)."""
    h = f"[{host}]" if ":" in host else host
    return f"http://{h}:{port}/" + (f"?token={token}" if token else "")


def add_ui_arguments(parser: argparse.ArgumentParser) -> None:
    """--ui, --ui-host, --ui-port, --ui-token for ``groundstation fly`` and ``sim``."""
    g = parser.add_argument_group("web interface")
    g.add_argument("--ui", action="store_true", help=f"serve the five-panel web interface "
                   f"(default http://{DEFAULT_HOST}:{DEFAULT_PORT}/)")
    g.add_argument("--ui-host", default=DEFAULT_HOST, metavar="HOST",
                   help="address to bind (default loopback; any other needs --ui-token)")
    g.add_argument("--ui-port", type=int, default=DEFAULT_PORT, metavar="PORT", help="TCP port (default 8080)")
    g.add_argument("--ui-token", default=None, metavar="TOKEN",
                   help="secret every page and websocket must carry (?token=...), required off loopback")
    g.add_argument("--ui-video", default=None, metavar="URL",
                   help="the drone camera's video stream (MJPEG/image URL) for the preview panel")


def ui_options(args: argparse.Namespace) -> dict[str, Any]:
    """serve_ui keyword arguments from parsed :func:`add_ui_arguments` options (checked)."""
    check_binding(args.ui_host, args.ui_port, args.ui_token)
    return {"host": args.ui_host, "port": args.ui_port, "token": args.ui_token,
            "video_url": getattr(args, "ui_video", None)}


# --- the token gate -------------------------------------------------------------


class TokenGate:
    """ASGI middleware: every HTTP request and websocket must carry the token, as
    ``?token=`` (the first page load, which also sets a cookie) or as that cookie (the
    page's own assets and its socket.io connection)."""

    def __init__(self, app: Any, token: str):
        self.app = app
        self.token = token.encode()

    def _presented(self, scope: dict) -> tuple[bytes | None, bool]:
        q = parse_qs(scope.get("query_string", b"").decode("latin-1"))
        if "token" in q:
            return q["token"][0].encode(), True
        for k, v in scope.get("headers", ()):
            if k == b"cookie":
                c = SimpleCookie()
                try:
                    c.load(v.decode("latin-1"))
                except Exception:  # a malformed cookie header is simply no token
                    continue
                if TOKEN_COOKIE in c:
                    return c[TOKEN_COOKIE].value.encode(), False
        return None, False

    async def __call__(self, scope, receive, send):
        if scope["type"] not in ("http", "websocket"):
            return await self.app(scope, receive, send)
        given, in_query = self._presented(scope)
        if given is None or not hmac.compare_digest(given, self.token):
            if scope["type"] == "websocket":
                await send({"type": "websocket.close", "code": 1008})
                return
            body = b"ground station UI: missing or wrong token (open the address with ?token=...)\n"
            await send({"type": "http.response.start", "status": 403,
                        "headers": [(b"content-type", b"text/plain"), (b"content-length", str(len(body)).encode())]})
            await send({"type": "http.response.body", "body": body})
            return
        if not in_query or scope["type"] != "http":
            return await self.app(scope, receive, send)
        cookie = f"{TOKEN_COOKIE}={self.token.decode()}; HttpOnly; SameSite=Strict; Path=/".encode()

        async def send_with_cookie(message):
            if message["type"] == "http.response.start":
                message = dict(message, headers=list(message.get("headers", [])) + [(b"set-cookie", cookie)])
            await send(message)

        return await self.app(scope, receive, send_with_cookie)


# --- the page -----------------------------------------------------------------------


def _page_js() -> str:
    return resources.files("groundstation.ui").joinpath("page.js").read_text(encoding="utf-8")


def _default_cameras() -> list[str]:
    try:
        from groundstation.config import load_config

        return sorted(load_config().cameras)
    except Exception:  # a broken user config is reported by the runtime, not here
        return []


def _auto_text(on: bool) -> str:
    return f"auto {'on' if on else 'off'}"


def _build_page(station: Station, *, rate_hz: float, video_url: str | None, cameras: Sequence[str],
                shared: dict[str, Any]) -> None:
    from nicegui import events, ui

    ui.add_head_html(f"<script>{_page_js()}</script>")
    ui.add_css("""
      .gs-panel { border: 1px solid #ccc; border-radius: 6px; padding: 6px; background: #fafafa; }
      .gs-title { font-weight: 600; font-size: 0.85rem; color: #444; }
      .gs-kv td { padding: 0 6px; font-size: 0.78rem; line-height: 1.1rem; white-space: nowrap; max-width: 150px;
                   overflow: hidden; text-overflow: ellipsis; }
      .gs-plot { display: block; border: 1px solid #ddd; background: white; }
      .gs-crew { border-collapse: collapse; width: 100%; }
      .gs-crew th { font-size: 0.7rem; font-weight: 500; color: #666; text-align: left; padding: 0 3px;
                    border-bottom: 1px solid #ddd; white-space: nowrap; }
      .gs-crew td { font-size: 0.74rem; line-height: 1.05rem; padding: 0 3px; white-space: nowrap; max-width: 140px;
                    overflow: hidden; text-overflow: ellipsis; }
      .gs-crew tbody tr { cursor: pointer; }
      .gs-crew tbody tr:hover { background: #eceff1; }
      .gs-crew tbody tr.gs-crew-selected { background: #ffe0b2; font-weight: 600; }
      .gs-crew td.gs-warn { color: #c62828; font-weight: 600; }
      .gs-crew tbody tr.gs-crew-on-air td[data-col="drone"] { color: white; background: #d50000; font-weight: 700; }
      .gs-picture { border: 3px solid #607d8b; background: black; line-height: 0; }
      .gs-picture.gs-on-air { border-color: #d50000; }
      .gs-cuts { display: flex; flex-wrap: wrap; gap: 4px; }
      .gs-cut { min-width: 44px; padding: 3px 8px; font-size: 0.8rem; font-weight: 600; border-radius: 4px;
                border: 1px solid #90a4ae; background: #eceff1; color: #263238; cursor: pointer; }
      .gs-cut:hover { background: #cfd8dc; }
      .gs-cut.gs-on-air { background: #d50000; border-color: #b71c1c; color: white; }
    """)
    pump = FramePump(station)
    history = CommandHistory()
    drones = list(station.drones)
    actors = list(station.actors)
    scene0 = station.scene()
    arena = scene0.arena
    # the automatic editor as the last frame has it; "asking" while an auto line is answered
    # (the switch is not set back to the old state meanwhile)
    programme_state = {"auto": bool(scene0.programme.get("auto")), "asking": False}
    views = {v.drone: v for v in scene0.cameras}
    sel_view = views.get(station.selected)
    aspect = sel_view.aspect if sel_view else 16 / 9
    ids: dict[str, Any] = {"objects": {"preview": {}, "programme": {}, "overview": {}},
                           "crew_columns": [key for key, _ in CREW_COLUMNS]}

    def add_world(sc, which: str) -> None:
        objs = ids["objects"][which]
        objs.update({"drone": {}, "actor": {}, "frustum": {}, "path": {}, "setpoint": {}})
        sx, sy, sz = arena
        sc.box(sx, sy, sz, wireframe=True).move(0, 0, sz / 2).material("#546e7a")
        if which != "overview":  # a camera view: a floor and walls the camera can see
            sc.box(sx, sy, 0.02).move(0, 0, -0.011).material("#c8d6c0")
        for ob in scene0.obstacles:
            (cx, cy, cz), (ox, oy, oz) = ob.get("center", (0, 0, 0)), ob.get("size", (0.5, 0.5, 0.5))
            sc.box(ox, oy, oz).move(cx, cy, cz).material("#8d6e63", 0.8)
        for a in actors:
            eye = scene0.actors.get(a, (0.0, 0.0, 1.6))
            h = max(0.3, eye[2])
            with sc.group() as g:
                sc.cylinder(0.18, 0.22, h - 0.15).rotate(math.pi / 2, 0, 0).move(0, 0, (h - 0.15) / 2).material("#5c6bc0")
                sc.sphere(0.12).move(0, 0, h).material("#ffcc80")
                sc.box(0.06, 0.04, 0.04).move(0.12, 0, h - 0.01).material("#e0a060")  # the nose: where A faces
                if which == "overview":
                    r = scene0.actor_radius
                    sc.ring(r - 0.02, r, 48).move(0, 0, 0.01).material("#e53935", 0.6)
                    sc.text(a).move(0, 0, h + 0.35)
            g.move(eye[0], eye[1], 0)
            objs["actor"][a] = g.id
        for d in drones:
            add_drone(sc, which, d, views.get(d))

    def add_drone(sc, which: str, d: str, v) -> None:
        """The airframe of drone ``d`` (and in the overview its label, camera frustum, path
        and setpoint), drawn with the lens of its camera view ``v`` (a default one without)."""
        objs = ids["objects"][which]
        with sc.group() as g:
            sc.box(0.34, 0.34, 0.06).material("#263238")
            sc.box(0.12, 0.05, 0.05).move(0.2, 0, 0).material("#ff5722")  # the front
            if which == "overview":
                sc.text(d).move(0, 0, 0.3)
        objs["drone"][d] = g.id
        if which == "overview":
            with sc.group() as f:
                for a_, b_ in frustum_local(v.hfov if v else math.radians(84), v.aspect if v else 16 / 9):
                    sc.line(list(a_), list(b_)).material("#ff9800")
            objs["frustum"][d] = f.id
            objs["path"][d] = sc.point_cloud([[0, 0, -100]], point_size=0.05).material("#00897b").id
            objs["setpoint"][d] = sc.sphere(0.06).material("#00897b", 0.8).id

    def camera_view(which: str, width: int, view: CameraView | None) -> Any:
        """A rendered camera view (the preview, the programme): the world in a three.js scene
        whose camera page.js puts where a drone's camera is, with that camera's lens; sized
        for ``view``'s lens until the first frame (page.js follows the lens' aspect)."""
        cam = preview_camera(view) if view is not None else {"vfov_deg": 50.0, "aspect": 16 / 9}
        height = round(width / cam["aspect"])
        sc = ui.scene(width=width, height=height, grid=False,
                      camera=ui.scene.perspective_camera(fov=cam["vfov_deg"], near=0.05, far=200),
                      background_color="#b3cde0", fps=20).style(
            f"width:{width}px;height:{height}px;pointer-events:none")
        with sc:
            add_world(sc, which)
        return sc

    def adopt(names: Sequence[str]) -> None:
        """Drones the station names after the page was built (``remote --ui`` hears another
        station's later): their objects in every view and a place in the drone selector (their
        crew row and cut button are page.js's, from the frame)."""
        new = [d for d in names if d not in drones]
        if not new:
            return
        scene = station.scene()
        now = {v.drone: v for v in (scene.cameras if scene is not None else ())}
        for d in new:
            drones.append(d)
            for which, sc in (("preview", preview), ("programme", programme), ("overview", overview)):
                with sc:
                    add_drone(sc, which, d, now.get(d))
        drone_sel.set_options(list(names) + [d for d in drones if d not in names], value=drone_sel.value)
        ui.run_javascript(f"gs.init({json.dumps(ids)})")

    def log_reply(r: Reply) -> None:
        # the drone is named here, once: the station's messages leave it to Reply.drone
        shown = f"{r.drone}: {r.message}" if r.drone else r.message
        interp_log.push(f"{'ok' if r.ok else 'error'}: {shown}", classes="" if r.ok else "text-red-700")
        for w in r.warnings:
            interp_log.push(f"warning: {w}", classes="text-amber-800")
        last_message.text = shown
        last_message.classes(replace="text-green-800" if r.ok else "text-red-700")
        payload = {"ok": r.ok, "message": r.message, "drone": r.drone, "shown": shown,
                   "warnings": list(r.warnings), "line": r.line, "at": round(time.time() * 1000.0, 1)}
        shared["last_reply"] = payload
        log.debug("answered: %r", r.line)
        ui.run_javascript(f"gs.reply({json.dumps(payload)})")

    async def send(line: str) -> Reply:
        log.debug("line taken: %r", line)
        interp_log.push(f"> {line}", classes="text-grey-8")
        try:
            r = await station.execute(line)
        except Exception as e:  # the Station promises not to raise; say so if it does
            r = Reply(False, f"{type(e).__name__}: {e}", line=line)
        log_reply(r)
        return r

    # --- layout ---------------------------------------------------------------
    with ui.row().classes("w-full no-wrap items-start gap-2 p-1"):
        with ui.column().classes("gap-2"):
            with ui.column().classes("gs-panel gap-1").props('data-gs="preview-panel"'):
                with ui.row().classes("items-center gap-3"):
                    ui.label("Preview").classes("gs-title")
                    source = ui.label("live video" if video_url else "rendered from mocap poses").classes(
                        "text-xs text-grey-8").props('data-gs="preview-source"')
                with ui.element("div").style(f"position:relative;width:{PREVIEW_WIDTH}px"):
                    preview = camera_view("preview", PREVIEW_WIDTH, sel_view)
                    if video_url:
                        ui.html(f'<img src="{video_url}" style="position:absolute;inset:0;width:100%;height:100%;object-fit:cover">')
                    ui.html(f'<canvas id="gs-overlay" width="{PREVIEW_WIDTH}" height="{round(PREVIEW_WIDTH / aspect)}" '
                            'style="position:absolute;left:0;top:0;pointer-events:none"></canvas>')
                # Panel 5: the command interpreter
                with ui.column().classes("w-full gap-1").props('data-gs="interpreter"'):
                    ui.label("Command interpreter (PSL)").classes("gs-title")
                    interp_log = ui.log(max_lines=300).classes("w-full h-32 text-xs")
                    last_message = ui.label("").classes("text-xs").props('data-gs="last-message"')
                    suggestions = ui.label("").classes("text-xs text-grey-7").props('data-gs="suggestions"')
                    with ui.row().classes("w-full items-center no-wrap gap-1"):
                        line_in = ui.input(placeholder="MS on A 34left screencenter   (Tab completes, Up/Down history)") \
                            .classes("flex-grow").props('dense outlined for="gs-line" autocomplete=off')
                        ui.button("Send", on_click=lambda: submit()).props("dense")

                        async def on_upload(e: events.UploadEventArguments) -> None:
                            data = await e.file.read()
                            name = Path(e.file.name).name or "script.txt"
                            path = Path(tempfile.mkdtemp(prefix="gs-ui-script-")) / name
                            path.write_bytes(data)
                            await send(f"script {path}")

                        ui.upload(label="Load script", auto_upload=True, on_upload=on_upload, max_files=1) \
                            .props('dense flat hide-upload-btn accept=".txt,.psl,text/plain" data-gs="upload"') \
                            .classes("w-44").style("max-height:58px;overflow:hidden")
            # Panel 4: the basic controls (under the preview: the monitor needs the right column's width)
            with ui.column().classes("gs-panel gap-1 w-full").props('data-gs="controls"'):
                ui.label("Controls").classes("gs-title")
                with ui.row().classes("w-full no-wrap items-center gap-2"):
                    with ui.column().classes("gap-0 w-36"):
                        drone_sel = ui.select(list(drones), value=station.selected, label="drone") \
                            .props('dense data-gs="drone"').classes("w-full")
                        cam_sel = ui.select(list(cameras), value=None, label="camera") \
                            .props('dense data-gs="camera"').classes("w-full")
                    with ui.grid(columns=3).classes("gap-1 flex-grow"):
                        for key, label in (("arm", "Arm"), ("disarm", "Disarm"), ("takeoff", "Take off"),
                                           ("land", "Land"), ("hold", "Hold")):
                            ui.button(label, on_click=lambda k=key: send(CONTROL_LINES[k])).props(
                                f'dense data-gs="btn-{key}"')
                        rec = ui.button("Record", on_click=lambda: send(
                            CONTROL_LINES["record_stop" if recording["on"] else "record_start"])).props(
                            'dense data-gs="btn-record"')
                    with ui.dialog() as confirm, ui.card():
                        ui.label("Emergency stop: cut the motors now? The drone falls.").classes("text-red-800")
                        with ui.row():
                            async def kill() -> None:
                                confirm.close()
                                await send(CONTROL_LINES["kill"])

                            ui.button("Kill motors", color="red", on_click=kill).props('data-gs="kill-confirm"')
                            ui.button("Cancel", on_click=confirm.close).props('flat data-gs="kill-cancel"')
                    ui.button("EMERGENCY STOP", color="red", on_click=confirm.open).classes("w-40 self-stretch") \
                        .props('data-gs="btn-kill"')

        with ui.column().classes("gap-2"):
            # the programme monitor (issue 17), beside the preview: what the drone on air's camera
            # sees (a red tally while one is), the cut buttons (page.js draws one per crew row:
            # drones heard late get theirs) and the automatic editor's toggle
            with ui.column().classes("gs-panel gap-1").style(f"width:{SCENE_WIDTH + 14}px") \
                    .props('data-gs="programme-panel"'):
                with ui.row().classes("items-center no-wrap gap-3"):
                    ui.label("Programme").classes("gs-title")
                    ui.html("<span id='gs-programme-label' data-gs='programme-label' class='text-xs font-bold'>"
                            "</span>", sanitize=False)
                with ui.row().classes("no-wrap gap-2 items-start"):
                    with ui.element("div").classes("gs-picture").props('data-gs="programme-picture"'):
                        on_air0 = scene0.programme.get("on_air")
                        programme = camera_view("programme", PROGRAMME_WIDTH, views.get(on_air0) or sel_view)
                    with ui.column().classes("gap-1"):
                        auto_sw = ui.switch(_auto_text(programme_state["auto"]), value=programme_state["auto"]) \
                            .props('dense color=red data-gs="auto"').classes("text-xs")
                        ui.label("cut to").classes("text-xs text-grey-8")
                        cuts = ui.html("<div id='gs-cuts' class='gs-cuts'></div>", sanitize=False) \
                            .props('data-gs="cuts"')
            with ui.column().classes("gs-panel gap-1"):
                ui.label("Scene").classes("gs-title")
                overview = ui.scene(width=SCENE_WIDTH, height=SCENE_HEIGHT, grid=(20, 20),
                                    camera=ui.scene.perspective_camera(fov=50, near=0.05, far=200),
                                    background_color="#f4f4f4", fps=20) \
                    .style(f"width:{SCENE_WIDTH}px;height:{SCENE_HEIGHT}px")
                with overview:
                    add_world(overview, "overview")
                overview.move_camera(0.0, -0.95 * max(arena[0], arena[1]) - 1, 0.75 * max(arena[0], arena[1]),
                                     0, 0, 0.5, duration=0)
            # Panel 3: the monitor: the crew (a row per drone; a click selects it), then the selected drone
            with ui.column().classes("gs-panel gap-1").style(f"width:{SCENE_WIDTH + 14}px").props('data-gs="monitor"'):
                ui.label("Monitor").classes("gs-title")
                crew = ui.html("<table class='gs-crew'><thead><tr>" + "".join(
                    f"<th>{label}</th>" for _, label in CREW_COLUMNS) + "</tr></thead>"
                    "<tbody id='gs-crew-body'></tbody></table>", sanitize=False).props('data-gs="crew"') \
                    .classes("w-full")
                with ui.row().classes("no-wrap gap-2 items-start"):
                    rows = [("mode", "mode"), ("armed", "armed"), ("safety", "safety"), ("battery", "battery"),
                            ("distance_to_setpoint", "to setpoint"), ("orientation", "yaw/pitch/roll"),
                            ("framing_error", "framing error"), ("in_frame", "in frame"), ("jitter_ms", "jitter"),
                            ("deadline_misses", "deadline misses"), ("shot", "shot"), ("link", "links"),
                            ("camera", "camera"), ("recording", "recording"),
                            ("mavlink_dropped", "MAVLink dropped"), ("natnet_rejected", "NatNet rejected")]
                    ui.html("<table class='gs-kv'><tr><td class='text-grey-8'>drone</td>"
                            "<td id='gs-m-drone' class='font-bold'>-</td></tr>" + "".join(
                                f"<tr><td class='text-grey-8'>{label}</td><td id='gs-m-{key}'>-</td></tr>"
                                for key, label in rows) + "</table>")
                    plots = [("distance_to_setpoint", "distance to setpoint (m)"), ("battery", "battery (%)"),
                             ("orientation", "yaw / pitch / roll (°)"), ("framing_error", "framing error"),
                             ("jitter_ms", "jitter (ms)")]
                    ui.html("".join(f"<div class='text-xs text-grey-8'>{label}</div>"
                                    f"<canvas class='gs-plot' id='gs-plot-{key}' width='{PLOT_WIDTH}' height='30'></canvas>"
                                    for key, label in plots))

    recording = {"on": False}
    current = {"camera": None}

    async def on_drone(e) -> None:
        if e.value and e.value != station.selected:
            await send(f"drone {e.value}")

    async def on_camera(e) -> None:
        if e.value and e.value != current["camera"]:
            await send(f"camera {e.value}")

    async def on_crew(e) -> None:
        # a click on a crew row: the same line as the drone selector's
        name = e.args if isinstance(e.args, str) else None
        if name and name in drones and name != station.selected:
            await send(f"drone {name}")

    async def on_cut(e) -> None:
        # a cut button: the line an operator would type
        name = e.args if isinstance(e.args, str) else None
        if name and name in drones:
            await send(f"cut to {name}")

    async def on_auto(e) -> None:
        if bool(e.value) == programme_state["auto"]:
            return  # the tick set the switch to the station's state
        programme_state["asking"] = True
        try:
            await send(f"auto {'on' if e.value else 'off'}")
        finally:
            programme_state["asking"] = False

    drone_sel.on_value_change(on_drone)
    cuts.on("click", on_cut,
            js_handler="(e) => { const b = e.target.closest('button[data-cut]'); if (b) emit(b.dataset.cut) }")
    auto_sw.on_value_change(on_auto)
    crew.on("click", on_crew,
            js_handler="(e) => { const tr = e.target.closest('tr[data-drone]'); if (tr) emit(tr.dataset.drone) }")
    cam_sel.on_value_change(on_camera)

    async def submit(typed: str | None = None) -> None:
        line = ((line_in.value or "") if typed is None else typed).strip()
        if not line:
            return
        history.add(line)
        line_in.value = ""
        suggestions.text = ""
        await send(line)

    def on_tab() -> None:
        from groundstation.operator import completions

        text = line_in.value or ""
        new, matches = complete(text, completions(station, text))
        line_in.value = new
        suggestions.text = "  ".join(matches[:20]) if len(matches) > 1 else ""

    async def on_enter(e) -> None:
        # the value the browser had when Enter went down travels with the key event: the
        # input's own value update is a separate message that may land after it (it did
        # under load, and the line was lost)
        log.debug("Enter: %r", e.args)
        await submit(e.args if isinstance(e.args, str) else None)

    line_in.on("keydown", on_enter,
               js_handler="(e) => { if (e.key === 'Enter' && !e.isComposing) emit(e.target.value) }")
    line_in.on("keydown.tab.prevent", on_tab)
    line_in.on("keydown.up.prevent", lambda: line_in.set_value(history.back()))
    line_in.on("keydown.down.prevent", lambda: line_in.set_value(history.forward()))

    ids["preview"] = preview.id
    ids["programme"] = programme.id
    ids["overview"] = overview.id
    ui.run_javascript(f"gs.init({json.dumps(ids)})")
    if shared.get("last_reply"):  # a page (re)built after a reply: it shows that reply too
        last_message.text = shared["last_reply"]["shown"]
        ui.run_javascript(f"gs.reply({json.dumps(shared['last_reply'])})")

    def tick() -> None:
        frame = pump.next_frame()
        if frame is None:
            return
        shared["frames"] = shared.get("frames", 0) + 1
        adopt([r["drone"] for r in frame["crew"]])
        m = frame["monitor"]
        if m:
            recording["on"] = bool(m.get("recording"))
            rec.text = "Stop recording" if recording["on"] else "Record"
            current["camera"] = m.get("camera") or None
            if current["camera"] and cam_sel.value != current["camera"] and current["camera"] in (cam_sel.options or ()):
                cam_sel.set_value(current["camera"])
        if drone_sel.value != frame["selected"] and frame["selected"] in drones:
            drone_sel.set_value(frame["selected"])
        if not programme_state["asking"]:
            programme_state["auto"] = frame["programme"]["auto"]
            auto_sw.text = _auto_text(programme_state["auto"])
            auto_sw.set_value(programme_state["auto"])
        ui.run_javascript("gs.apply(" + json.dumps(frame, separators=(",", ":"), allow_nan=False) + ")")

    ui.timer(1.0 / rate_hz, tick)


# --- serving ----------------------------------------------------------------------


class _Server:
    """uvicorn.Server that leaves signal handling to the caller's loop."""

    def __new__(cls, config):
        import uvicorn

        class Server(uvicorn.Server):
            def capture_signals(self):  # type: ignore[override]
                import contextlib

                return contextlib.nullcontext()

        return Server(config)


async def serve_ui(station: Station, *, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                   token: str | None = None, preview_rate_hz: float = DEFAULT_RATE_HZ,
                   video_url: str | None = None, cameras: Sequence[str] | None = None,
                   on_ready: Callable[[str], None] | None = None) -> None:
    """Serve the interface for ``station`` on http://host:port/ until cancelled. The web
    server (NiceGUI, uvicorn) runs in a thread of its own, with its own event loop: building
    a page for a browser that connects takes 100-400 ms of Python, which in the station's
    loop held every drone's setpoints back past the stream's watchdog. Every call on the
    station goes back to the station's loop (:class:`StationProxy`). Loopback by default;
    any other address needs ``token`` (checked on every request and websocket).
    ``preview_rate_hz`` is the display rate: each page gets at most one frame per tick,
    however fast telemetry comes. ``on_ready(url)`` is called (in the station's loop) once
    the socket listens (with the real port when ``port`` is 0)."""
    global _served
    check_binding(host, port, token)
    if not 1.0 <= preview_rate_hz <= 60.0:
        raise UiError(f"preview_rate_hz {preview_rate_hz}: must be within 1..60 Hz")
    if _served:
        raise UiError("the web interface is already being served by this process")
    sock = _listen(host, port)
    _served = True
    import uvicorn
    from fastapi import FastAPI
    from fastapi.responses import JSONResponse
    from nicegui import ui

    cams = list(cameras) if cameras is not None else _default_cameras()
    shared: dict[str, Any] = {"frames": 0, "last_reply": None}
    station = StationProxy(station, asyncio.get_running_loop())
    app = FastAPI()

    @app.get("/api/state")
    def api_state() -> JSONResponse:
        """What the server side knows: drones, selection, frames sent, the last reply."""
        return JSONResponse({"drones": list(station.drones), "actors": list(station.actors),
                             "selected": station.selected, "frames_sent": shared["frames"],
                             "last_reply": shared["last_reply"], "rate_hz": preview_rate_hz})

    @ui.page("/")
    def index() -> None:
        _build_page(station, rate_hz=preview_rate_hz, video_url=video_url, cameras=cams, shared=shared)

    ui.run_with(app, title="Ground station", show_welcome_message=False, reconnect_timeout=5.0,
                message_history_length=200, favicon="🎥")
    asgi = TokenGate(app, token) if token is not None else app
    server = _Server(uvicorn.Config(asgi, log_level="warning", lifespan="on", access_log=False))
    failed: list[BaseException] = []

    def run() -> None:  # the web server's thread
        try:
            asyncio.run(server.serve(sockets=[sock]))
        except BaseException as exc:  # noqa: BLE001 - reported to the station's loop below
            failed.append(exc)

    thread = threading.Thread(target=run, name="web-ui", daemon=True)
    thread.start()
    try:
        while not server.started:
            if not thread.is_alive():
                if failed:
                    raise failed[0]
                raise UiError(f"web interface on {host}:{port} stopped while starting")
            await asyncio.sleep(0.05)
        if on_ready is not None:
            on_ready(ui_url(host, sock.getsockname()[1], token))
        while thread.is_alive():
            await asyncio.sleep(0.2)
        if failed:
            raise failed[0]
    finally:
        server.should_exit = True
        await asyncio.to_thread(thread.join, 10.0)
        sock.close()


class StationProxy:
    """A :class:`~groundstation.telemetry.Station` for the web server's thread: each call
    runs on the station's own loop (``home``), so the page reads the runtime's state
    between ticks, never in the middle of one."""

    def __init__(self, station: Station, home: asyncio.AbstractEventLoop, timeout: float = 5.0) -> None:
        self._station, self._home, self._timeout = station, home, timeout

    def _call(self, fn: Callable[[], Any]) -> Any:
        async def call() -> Any:
            return fn()
        return asyncio.run_coroutine_threadsafe(call(), self._home).result(self._timeout)

    @property
    def drones(self) -> Sequence[str]:
        return self._call(lambda: list(self._station.drones))

    @property
    def actors(self) -> Sequence[str]:
        return self._call(lambda: list(self._station.actors))

    @property
    def selected(self) -> str:
        return self._call(lambda: self._station.selected)

    def telemetry(self, drone: str) -> Any:
        return self._call(lambda: self._station.telemetry(drone))

    def scene(self) -> Any:
        return self._call(self._station.scene)

    async def execute(self, line: str, drone: str | None = None) -> Reply:
        future = asyncio.run_coroutine_threadsafe(self._station.execute(line, drone), self._home)
        return await asyncio.wrap_future(future)


def _listen(host: str, port: int) -> socket.socket:
    """The listening socket, bound here so a busy port is a one-line error, not uvicorn's exit."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host.strip("[]"), port))
    except OSError as e:
        sock.close()
        raise UiError(f"--ui-host {host} --ui-port {port}: cannot listen ({e.strerror or e})") from None
    sock.listen(128)
    sock.setblocking(False)
    return sock


__all__ = ["serve_ui", "add_ui_arguments", "ui_options", "ui_url", "TokenGate", "UiError", "is_loopback"]
