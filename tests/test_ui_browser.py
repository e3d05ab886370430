"""The web interface in a real browser: Debian's chromium, headless, driven by Playwright.

Each test serves a station in its own process on a free loopback port (the small
``FakeStation`` of tests/test_ui.py, or ``groundstation sim --ui``), types into the page
and reads back the page's own state (``window.gs.state``: the last frame applied, the
actors' screen positions from the preview's three.js camera) and the three.js objects.
Screenshots go to tests/artifacts/.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.parse
import urllib.request
from contextlib import contextmanager
from pathlib import Path

import pytest
from playwright.sync_api import TimeoutError as PlaywrightTimeout

CHROMIUM = shutil.which("chromium")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed "
                                "(apt-get install -y chromium; .ci/run does this)")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
ROOT = Path(__file__).resolve().parent.parent
ARTIFACTS = ROOT / "tests" / "artifacts"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def served(cmd: list[str], port: int, log_name: str, token: str | None = None):
    """Run ``cmd`` (stdin kept open, for the prompt), wait until /api/state answers."""
    ARTIFACTS.mkdir(exist_ok=True)
    log = open(ARTIFACTS / log_name, "w")
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(cmd, cwd=ROOT, stdin=subprocess.PIPE, stdout=log, stderr=subprocess.STDOUT, env=env)
    url = f"http://127.0.0.1:{port}/api/state" + (f"?token={token}" if token else "")
    try:
        for _ in range(600):
            if proc.poll() is not None:
                raise AssertionError(f"{cmd} exited {proc.returncode}: {(ARTIFACTS / log_name).read_text()[-2000:]}")
            try:
                with urllib.request.urlopen(url, timeout=1) as r:
                    json.load(r)
                break
            except (urllib.error.URLError, ConnectionError, TimeoutError):
                time.sleep(0.1)
        else:
            raise AssertionError(f"{cmd}: no web interface on port {port}")
        yield proc
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        if proc.stdin:
            proc.stdin.close()
        log.close()


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield b
        b.close()


@contextmanager
def open_page(browser, url: str):
    page = browser.new_page(viewport={"width": 1280, "height": 860})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url)
    page.wait_for_function("window.gs && gs.state.applied > 2", timeout=30000)
    # three.js objects are created asynchronously: wait for every drone and actor of every view
    page.wait_for_function("""() => Object.keys(gs.ids.objects).every((w) => { const c = getElement(gs.ids[w]);
        const o = gs.ids.objects[w]; return [...Object.values(o.drone), ...Object.values(o.actor)].every(
          (id) => { const x = c.objects.get(id); return x && x.mesh && !x.ready_promise; }); })""", timeout=30000)
    try:
        yield page, errors
    finally:
        page.close()


def say(page, line: str) -> dict:
    """Type a line into the interpreter, press Enter, return the reply the page shows.

    The station clears the input when it takes a line: an input that still holds the line
    after 10 s means the key press itself never reached the page's server (seen once in
    about five full CI runs, right after Tab completions), and the operator's remedy is
    the test's: Enter again. A page that NiceGUI rebuilt meanwhile (its connection lost
    for longer than ``reconnect_timeout`` on a loaded machine) shows the server's last
    reply again: that counts. A line taken and not answered fails, with what the server
    says it answered last."""
    page.evaluate("window.__gs_same_page = true")
    before = page.evaluate("gs.state.lastReplyAt || 0")
    page.fill("#gs-line", line)
    page.press("#gs-line", "Enter")  # the typed value travels with the key event (no pause needed)
    answered = "(b) => gs.state.lastReply && (gs.state.lastReplyAt || 0) > b && gs.state.lastReply.line === %s" \
        % json.dumps(line)
    try:
        page.wait_for_function(answered, arg=before, timeout=10000)
    except PlaywrightTimeout:
        same = page.evaluate("window.__gs_same_page === true")
        value = page.evaluate("document.getElementById('gs-line').value")
        u = urllib.parse.urlsplit(page.url)
        try:
            with urllib.request.urlopen(f"{u.scheme}://{u.netloc}/api/state" + (f"?{u.query}" if u.query else ""),
                                        timeout=5) as r:
                server = json.load(r).get("last_reply")
        except (OSError, ValueError) as e:
            server = f"(/api/state: {e})"
        print(f"say({line!r}): no reply in 10 s; same page {same}, input {value!r}, server's last reply {server}")
        if same and value == line:
            print(f"say({line!r}): the Enter key press was lost before the page's server; pressing it again")
            page.press("#gs-line", "Enter")
        elif same:
            raise AssertionError(f"{line!r}: taken (the input was cleared) and not answered on the page; "
                                 f"the server's last reply: {server}")
        page.wait_for_function(answered, arg=before, timeout=30000)
    return page.evaluate("gs.state.lastReply")


def state(page) -> dict:
    return page.evaluate("({frame: gs.state.frame, projected: gs.state.projected, applied: gs.state.applied,"
                         " errors: gs.state.errors, camera: gs.state.previewCamera})")


def wait_for(page, predicate, timeout: float, what: str, every: float = 0.25) -> dict:
    """Poll the page's state until ``predicate(state)`` holds (a simulated flight takes seconds)."""
    deadline = time.monotonic() + timeout
    s = state(page)
    while not predicate(s):
        if time.monotonic() > deadline:
            raise AssertionError(f"{what}: not reached; page state {json.dumps(s)[:1500]}")
        time.sleep(every)
        s = state(page)
    return s


def drone_mesh_position(page, drone: str) -> list[float]:
    """Where the scene panel's three.js object of ``drone`` is (the page's own drawing)."""
    return page.evaluate("""(d) => { const c = getElement(gs.ids.overview);
        const m = c.objects.get(gs.ids.objects.overview.drone[d]).mesh; return m.position.toArray(); }""", drone)


def settled_on_target(s: dict, actor: str = "A", tol: float = 0.05) -> bool:
    f, p = s["frame"], s["projected"].get(actor)
    target = (f or {}).get("targets", {}).get(actor)
    return bool(p and target and math.dist(p, target) < tol)


# --- against the small in-test station ---------------------------------------------------


def test_panels_commands_and_the_shot_on_the_fake_station(browser):
    port = free_port()
    with served([sys.executable, "tests/test_ui.py", "serve", "--port", str(port)], port, "ui_fake.log"), \
            open_page(browser, f"http://127.0.0.1:{port}/") as (page, errors):
        for panel in ("preview-panel", "monitor", "controls", "interpreter"):
            assert page.locator(f'[data-gs="{panel}"]').count() == 1
        assert page.locator('[data-gs="preview-source"]').inner_text() == "rendered from mocap poses"
        start = drone_mesh_position(page, "D1")

        # completion and history in the interpreter
        page.fill("#gs-line", "MS on A 34l")
        page.press("#gs-line", "Tab")
        page.wait_for_function("document.getElementById('gs-line').value === 'MS on A 34left '", timeout=5000)
        page.fill("#gs-line", "MS on A 34left scr")
        page.press("#gs-line", "Tab")
        page.wait_for_function("document.getElementById('gs-line').value.endsWith('screen')", timeout=5000)
        assert "screencenter" in page.locator('[data-gs="suggestions"]').inner_text()

        r = say(page, "MS on A 34left screencenter")
        assert r["ok"], r
        s = wait_for(page, lambda s: settled_on_target(s, tol=0.02)
                     and s["frame"]["monitor"]["distance_to_setpoint"] < 0.02, 30, "A framed at screen centre")
        end = drone_mesh_position(page, "D1")
        assert math.dist(start, end) > 1.0 and end == pytest.approx(s["frame"]["drones"]["D1"]["position"], abs=0.05)
        # the preview's three.js camera sees what the project's camera model says it sees
        assert s["projected"]["A"] == pytest.approx(s["frame"]["expected_screen"]["A"], abs=2e-3)
        assert s["camera"]["aspect"] == pytest.approx(16 / 9, rel=1e-3)
        # the frustum drawn in the scene panel: its far corners where the camera's image corners are
        ends, cam = page.evaluate("""() => { const c = getElement(gs.ids.overview);
            const g = c.objects.get(gs.ids.objects.overview.frustum.D1).mesh; g.updateMatrixWorld(true);
            return [g.children.flatMap((l) => { const a = l.geometry.attributes.position;
              return [0, 1].map((i) => c.camera.position.clone().set(a.getX(i), a.getY(i), a.getZ(i))
                .applyMatrix4(l.matrixWorld).toArray()); }), gs.state.frame.cameras.D1]; }""")
        from groundstation.telemetry import CameraView
        from groundstation.ui.view import frustum_world
        yaw = cam["euler"][2] + math.pi / 2
        want = frustum_world(CameraView("D1", tuple(cam["position"]), yaw, cam["euler"][0], cam["euler"][1],
                                        cam["hfov"], cam["aspect"], "fixed"))
        assert len(ends) == 16
        for w in want:  # every far corner of the camera's image is an end of the drawn lines
            assert min(math.dist(e, w) for e in ends) < 1e-3, (w, ends)
        assert min(math.dist(e, cam["position"]) for e in ends) < 1e-3  # and so is the lens

        page.press("#gs-line", "ArrowUp")
        page.wait_for_function("document.getElementById('gs-line').value === 'MS on A 34left screencenter'",
                               timeout=5000)

        # a bad sentence: the director's error in the interpreter, the shot keeps flying
        bad = say(page, "MS on A 34left screencentre over")
        assert not bad["ok"]
        assert page.locator('[data-gs="last-message"]').inner_text() == bad["shown"] == f"{bad['drone']}: {bad['message']}"
        assert bad["message"] in page.locator(".nicegui-log").inner_text()
        time.sleep(1.0)
        s = state(page)
        assert s["frame"]["monitor"]["mode"] == "GUIDED" and settled_on_target(s, tol=0.02)

        # emergency stop asks first; cancel sends nothing
        page.click('[data-gs="btn-kill"]')
        page.click('[data-gs="kill-cancel"]')
        time.sleep(0.5)
        assert state(page)["frame"]["monitor"]["mode"] == "GUIDED"
        # record toggles through the command line
        page.click('[data-gs="btn-record"]')
        wait_for(page, lambda s: s["frame"]["monitor"]["recording"] is True, 10, "recording")
        page.click('[data-gs="btn-land"]')
        wait_for(page, lambda s: s["frame"]["monitor"]["mode"] in ("LAND", "LANDED"), 10, "mode LAND")
        page.click('[data-gs="btn-kill"]')
        page.click('[data-gs="kill-confirm"]')
        wait_for(page, lambda s: s["frame"]["monitor"]["mode"] == "KILLED", 10, "motors cut")
        assert page.evaluate("gs.state.lastReply.line") == "kill confirm"
        ARTIFACTS.mkdir(exist_ok=True)
        page.screenshot(path=str(ARTIFACTS / "ui_fake_station.png"))
        assert errors == [] and state(page)["errors"] == []


def test_five_drones_at_50_hz_stay_responsive(browser):
    """Telemetry of 5 drones at 50 Hz (250 snapshots/s) reaches the page coalesced to the
    display rate; commands still answer. The measured rate goes to tests/artifacts."""
    port = free_port()
    with served([sys.executable, "tests/test_ui.py", "serve", "--port", str(port), "--drones", "5",
                 "--rate", "50"], port, "ui_five.log"), \
            open_page(browser, f"http://127.0.0.1:{port}/") as (page, errors):
        assert say(page, "MS on A 34left screencenter")["ok"]
        t0_applied, t0 = state(page)["applied"], state(page)["frame"]["t"]
        time.sleep(4.0)
        s = state(page)
        sim_seconds = s["frame"]["t"] - t0
        frames = s["applied"] - t0_applied
        rate = page.evaluate("gs.rate(40)")
        page.fill("#gs-line", "D3: MS on B")
        asked = page.evaluate("Date.now()")
        page.press("#gs-line", "Enter")
        page.wait_for_function("gs.state.lastReply.line === 'D3: MS on B'", timeout=15000)
        round_trip = (page.evaluate("gs.state.lastReplyAt") - asked) / 1e3
        r = page.evaluate("gs.state.lastReply")
        assert r["ok"] and len(s["frame"]["drones"]) == 5
        # switch drone from the controls: the preview now renders from D3's camera
        page.click('[data-gs="drone"]')
        page.click('.q-menu .q-item:has-text("D3")')
        s3 = wait_for(page, lambda s: s["frame"]["selected"] == "D3", 10, "D3 selected")
        time.sleep(0.3)
        s3 = state(page)
        assert s3["camera"]["position"] == pytest.approx(s3["frame"]["cameras"]["D3"]["position"], abs=0.05)
        assert page.evaluate("gs.state.lastReply.line") == "drone D3"
        assert frames > 0 and frames < 50 * sim_seconds / 2  # coalesced: not one update per telemetry tick
        (ARTIFACTS / "ui_rate.json").write_text(json.dumps(
            {"drones": 5, "telemetry_hz": 50, "display_hz_set": 15, "page_frames_per_s": rate,
             "frames": frames, "telemetry_seconds": sim_seconds, "command_round_trip_s": round_trip}) + "\n")
        print(f"\n5 drones at 50 Hz: page applied {rate:.1f} frames/s; command round trip {1e3 * round_trip:.0f} ms")
        assert errors == [] and s["errors"] == []


def api_state(port: int) -> dict:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/state", timeout=5) as r:
        return json.load(r)


def crew_rows(page) -> list[dict]:
    """The crew table as the page shows it: each row's data-gs, cells and highlight."""
    return page.evaluate("""() => [...document.querySelectorAll('[data-gs="crew"] tbody tr')].map((tr) => ({
        gs: tr.dataset.gs, cells: [...tr.children].map((td) => td.textContent),
        selected: tr.classList.contains('gs-crew-selected')}))""")


def frusta(page) -> dict:
    """Where the scene panel draws each drone's frustum (position, visible)."""
    return page.evaluate("""() => { const c = getElement(gs.ids.overview); const out = {};
        for (const [d, id] of Object.entries(gs.ids.objects.overview.frustum)) { const o = c.objects.get(id);
          if (o && o.mesh && !o.ready_promise) out[d] = [o.mesh.position.toArray(), o.mesh.visible]; }
        return out; }""")


def test_the_crew_table_shows_every_drone_and_a_click_selects_one(browser):
    """Two drones, then a third heard after the page was built (as ``remote --ui`` hears
    another station's): a crew row and a frustum each; a click on D2's row selects D2 as the
    drone selector does, and the preview follows it."""
    port = free_port()
    with served([sys.executable, "tests/test_ui.py", "serve", "--port", str(port), "--drones", "3", "--late", "1"],
                port, "ui_crew.log"), open_page(browser, f"http://127.0.0.1:{port}/") as (page, errors):
        rows = crew_rows(page)
        assert [r["gs"] for r in rows] == ["crew-D1", "crew-D2"] and [r["selected"] for r in rows] == [True, False]
        assert rows[1]["cells"] == state(page)["frame"]["crew"][1]["cells"] and rows[1]["cells"][0] == "D2"
        page.click('[data-gs="crew-D2"]')
        wait_for(page, lambda s: s["frame"]["selected"] == "D2", 10, "D2 selected by its crew row")
        assert api_state(port)["selected"] == "D2" and page.evaluate("gs.state.lastReply.line") == "drone D2"
        time.sleep(0.3)
        s = state(page)
        assert s["camera"]["position"] == pytest.approx(s["frame"]["cameras"]["D2"]["position"], abs=0.05)
        assert [r["selected"] for r in crew_rows(page)] == [False, True]
        assert "D2" in page.locator('[data-gs="drone"]').inner_text()  # the selector follows too

        assert say(page, "enter")["ok"]  # D3 is heard now
        page.wait_for_function("document.querySelectorAll('[data-gs=\"crew\"] tbody tr').length === 3", timeout=5000)
        assert page.locator('[data-gs="cut-D3"]').count() == 1  # and it can be cut to
        s = wait_for(page, lambda s: len(frusta(page)) == 3 and "D3" in s["frame"]["cameras"], 10, "D3 drawn")
        for d, (pos, visible) in frusta(page).items():  # a frustum per drone, at its camera
            assert visible and pos == pytest.approx(s["frame"]["cameras"][d]["position"], abs=0.05), d
        page.click('[data-gs="drone"]')
        page.click('.q-menu .q-item:has-text("D3")')
        wait_for(page, lambda s: s["frame"]["selected"] == "D3", 10, "D3 selected from the controls")
        time.sleep(0.3)
        s = state(page)
        assert s["camera"]["position"] == pytest.approx(s["frame"]["cameras"]["D3"]["position"], abs=0.05)
        assert [r["selected"] for r in crew_rows(page)] == [False, False, True]
        page.screenshot(path=str(ARTIFACTS / "ui_crew.png"))
        assert errors == [] and s["errors"] == []


def programme(page) -> dict:
    """The programme monitor as the page shows it: label, tally, the cut buttons lit, the
    automatic editor's switch, the crew rows marked on air, and where its three.js camera is."""
    return page.evaluate("""() => ({
        label: document.querySelector('[data-gs="programme-label"]').textContent,
        tally: document.querySelector('[data-gs="programme-picture"]').classList.contains('gs-on-air'),
        lit: [...document.querySelectorAll('[data-gs="cuts"] button.gs-on-air')].map((b) => b.dataset.cut),
        auto: document.querySelector('[data-gs="auto"]').textContent.trim(),
        air: [...document.querySelectorAll('[data-gs="crew"] tr.gs-crew-on-air')].map((tr) => tr.dataset.drone),
        camera: gs.state.programmeCamera, frame: gs.state.frame})""")


def test_the_programme_monitor_cut_buttons_and_the_automatic_editor(browser):
    """Two drones, D1 selected: a cut button's click is the line ``cut to D2`` (refused while
    D2 is on its way, the rule shown where replies are), then D2 on air: the label, the tally,
    the lit button and the crew's mark follow, and the programme renders D2's camera while
    the preview stays on D1's. The auto switch sends ``auto on``."""
    port = free_port()
    with served([sys.executable, "tests/test_ui.py", "serve", "--port", str(port), "--drones", "2"],
                port, "ui_programme.log"), open_page(browser, f"http://127.0.0.1:{port}/") as (page, errors):
        p = programme(page)
        assert p["label"] == "PROGRAMME: nothing on air" and not p["tally"] and p["lit"] == []
        assert p["camera"] is None and p["auto"] == "auto off" and p["air"] == []
        assert say(page, "D2: MS on B")["ok"]

        def cut(drone: str) -> dict:
            before = page.evaluate("gs.state.lastReplyAt || 0")
            page.click(f'[data-gs="cut-{drone}"]')
            page.wait_for_function("(b) => (gs.state.lastReplyAt || 0) > b", arg=before, timeout=10000)
            return page.evaluate("gs.state.lastReply")

        r = cut("D2")  # at once: D2 is still flying to its shot
        assert not r["ok"] and r["line"] == "cut to D2" and api_state(port)["last_reply"]["line"] == "cut to D2"
        assert r["message"].startswith("settled rule: D2 is still on its way")
        assert page.locator('[data-gs="last-message"]').inner_text() == r["shown"]
        wait_for(page, lambda s: s["frame"]["crew"][1]["shot_progress"] > 0.99, 20, "D2 settled on its shot")
        r = cut("D2")
        assert r["ok"] and r["shown"] == "D2: on air: MS on B", r
        assert page.locator('[data-gs="last-message"]').inner_text() == r["shown"]
        page.wait_for_function("gs.state.frame.programme.on_air === 'D2' && gs.state.programmeCamera", timeout=5000)
        time.sleep(0.3)
        p = programme(page)
        assert p["label"].startswith("PROGRAMME: D2 'MS on B' ") and p["label"].endswith(" s")
        assert p["tally"] and p["lit"] == ["D2"] and p["air"] == ["D2"]
        cams = p["frame"]["cameras"]
        assert p["camera"]["position"] == pytest.approx(cams["D2"]["position"], abs=0.05)
        assert state(page)["camera"]["position"] == pytest.approx(cams["D1"]["position"], abs=0.05)
        assert p["frame"]["selected"] == "D1"

        page.click('[data-gs="auto"]')
        page.wait_for_function("gs.state.lastReply.line === 'auto on'", timeout=10000)
        assert api_state(port)["last_reply"]["line"] == "auto on"
        page.wait_for_function("""document.querySelector('[data-gs="auto"]').textContent.trim() === 'auto on'""",
                               timeout=5000)
        page.screenshot(path=str(ARTIFACTS / "ui_programme.png"))
        assert errors == [] and state(page)["errors"] == []


def test_a_token_guards_the_page_and_its_websocket(browser):
    port = free_port()
    with served([sys.executable, "tests/test_ui.py", "serve", "--port", str(port), "--token", "s3cret"], port,
                "ui_token.log", token="s3cret"):
        page = browser.new_page()
        try:
            resp = page.goto(f"http://127.0.0.1:{port}/")
            assert resp.status == 403 and "token" in page.inner_text("body")
        finally:
            page.close()
        with open_page(browser, f"http://127.0.0.1:{port}/?token=s3cret") as (page, errors):
            assert say(page, "arm")["ok"]  # the socket.io connection got through on the cookie
            assert errors == []


# --- end to end: groundstation sim --ui ---------------------------------------------------


def test_sim_ui_end_to_end(browser, tmp_path):
    port = free_port()
    # stdin is no terminal here, so the prompt is off and the run lasts as long as its
    # script: one that only waits leaves the drone to the page (served() ends it by SIGINT)
    script = tmp_path / "page.txt"
    script.write_text("wait 900s\n")
    cmd = [sys.executable, "-m", "groundstation", "sim", "--ui", "--ui-port", str(port), "--script", str(script)]
    with served(cmd, port, "ui_sim.log"), open_page(browser, f"http://127.0.0.1:{port}/") as (page, errors):
        drone = page.evaluate("gs.state.frame.selected")
        start = drone_mesh_position(page, drone)
        for line in ("arm", "takeoff"):
            r = say(page, line)
            assert r["ok"], r
        r = say(page, "MS on A 34left screencenter")
        assert r["ok"], r
        s = wait_for(page, lambda s: (s["frame"]["monitor"]["shot_progress"] or 0) >= 0.999
                     and settled_on_target(s, tol=0.05) and abs(s["projected"]["A"][0]) < 0.05
                     and (s["frame"]["monitor"]["distance_to_setpoint"] or 9) < 0.15, 90,
                     "A settled at the centre of the preview")
        end = drone_mesh_position(page, drone)
        assert math.dist(start, end) > 1.0  # it flew, as the scene panel draws it
        assert s["projected"]["A"] == pytest.approx(s["frame"]["expected_screen"]["A"], abs=5e-3)
        assert abs(s["projected"]["A"][0]) < 0.05  # horizontally centred
        ARTIFACTS.mkdir(exist_ok=True)
        page.screenshot(path=str(ARTIFACTS / "ui_sim_framed.png"))

        bad = say(page, "MS on Z 34left")
        assert not bad["ok"] and "Z" in bad["message"]
        assert page.locator('[data-gs="last-message"]').inner_text() == bad["shown"] == f"{bad['drone']}: {bad['message']}"
        time.sleep(1.5)
        s = state(page)
        assert settled_on_target(s, tol=0.05) and s["frame"]["monitor"]["shot"] == "MS on A 34left screencenter"

        mode_before = s["frame"]["monitor"]["mode"]
        page.click('[data-gs="btn-land"]')
        s = wait_for(page, lambda s: s["frame"]["monitor"]["mode"] != mode_before, 20, "the mode changed on land")
        page.screenshot(path=str(ARTIFACTS / "ui_sim_landing.png"))
        assert errors == [] and s["errors"] == []
