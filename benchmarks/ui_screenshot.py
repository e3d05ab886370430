"""The README's screenshot of the web interface, and its display rate, from a real session.

Not a test. Starts ``groundstation sim --ui`` on a free loopback port, opens the page in
headless Debian chromium (Playwright), types ``arm``, ``takeoff`` and
``MS on A 34left screencenter`` into the interpreter, waits until the actor sits on its
target in the preview, then writes docs/img/ui.png and benchmarks/results/ui.json (the
page's measured frame rate and how well A is framed).

    python benchmarks/ui_screenshot.py [--out docs/img/ui.png]
    python benchmarks/ui_screenshot.py --scenario dialogue-edit   # the README's: two drones, one on air
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "img" / "ui.png"))
    ap.add_argument("--timeout", type=float, default=90.0, help="s to wait for the shot to settle")
    ap.add_argument("--scenario", default=None,
                    help="a scenario whose own script flies several drones with the automatic editor on "
                         "(dialogue-edit, the README's screenshot): shot once the editor has cut, the drone "
                         "off air selected, so the preview and the programme show two cameras")
    a = ap.parse_args()
    chromium = shutil.which("chromium")
    if chromium is None:
        print("error: Debian's chromium is not installed (apt-get install -y chromium)", file=sys.stderr)
        return 2
    from playwright.sync_api import sync_playwright

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    # no terminal on stdin: sim would fly the scenario's own script; one that only waits
    # leaves the drone to the page
    import tempfile
    script = Path(tempfile.mkdtemp(prefix="gs-shot-")) / "page.txt"
    script.write_text("wait 900s\n")
    how = ["--scenario", a.scenario] if a.scenario else ["--script", str(script)]
    proc = subprocess.Popen([sys.executable, "-m", "groundstation", "sim", "--ui", "--ui-port", str(port), *how],
                            cwd=ROOT, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        for _ in range(600):
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{port}/api/state", timeout=1).close()
                break
            except OSError:
                time.sleep(0.1)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=chromium, args=ARGS)
            page = browser.new_page(viewport={"width": 1240, "height": 830})
            if a.scenario:
                # the page's build holds the station's loop (README, web interface): after take-off
                time.sleep(8.0)
            page.goto(f"http://127.0.0.1:{port}/")
            page.wait_for_function("window.gs && gs.state.applied > 2", timeout=30000)
            if a.scenario:
                return _programme_shot(page, Path(a.out))
            for line in ("arm", "takeoff", "MS on A 34left screencenter"):
                page.fill("#gs-line", line)
                page.press("#gs-line", "Enter")
                page.wait_for_function(f"gs.state.lastReply && gs.state.lastReply.line === {json.dumps(line)}",
                                       timeout=15000)
            deadline = time.monotonic() + a.timeout
            while True:
                st = page.evaluate("({p: gs.state.projected.A, t: gs.state.frame.targets.A, "
                                   "d: gs.state.frame.monitor.distance_to_setpoint})")
                if st["p"] and st["t"] and math.dist(st["p"], st["t"]) < 0.03 and (st["d"] or 9) < 0.1:
                    break
                if time.monotonic() > deadline:
                    print(f"warning: the shot did not settle in {a.timeout:g} s: {st}", file=sys.stderr)
                    break
                time.sleep(0.5)
            time.sleep(2.0)  # a few seconds of rolling plots
            out = Path(a.out)
            out.parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(out), full_page=True)
            result = {"display_frames_per_s": page.evaluate("gs.rate(60)"), "A_screen": st["p"],
                      "A_target": st["t"], "distance_to_setpoint_m": st["d"], "screenshot": str(out)}
            browser.close()
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
    res = ROOT / "benchmarks" / "results"
    res.mkdir(parents=True, exist_ok=True)
    (res / "ui.json").write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result))
    return 0


def _programme_shot(page, out: Path) -> int:
    """The programme monitor's screenshot: a fresh automatic cut, the drone off air selected."""
    page.wait_for_function("gs.state.frame.programme.on_air && gs.state.programmeCamera"
                           " && gs.state.frame.crew.every((r) => r.shot)", timeout=60000, polling=500)
    first = page.evaluate("gs.state.frame.programme.on_air")
    page.wait_for_function(f"gs.state.frame.programme.on_air && gs.state.frame.programme.on_air !== '{first}'",
                           timeout=30000, polling=200)  # a fresh cut: seconds before the next
    on_air = page.evaluate("gs.state.frame.programme.on_air")
    other = next(r["drone"] for r in page.evaluate("gs.state.frame.crew") if r["drone"] != on_air)
    page.click(f'[data-gs="crew-{other}"]')
    page.wait_for_function(f"gs.state.frame.selected === '{other}'", timeout=10000)
    time.sleep(2.5)  # a few seconds of rolling plots, the shot on air running
    out.parent.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(out), full_page=True)
    print(json.dumps({"programme": page.evaluate("gs.state.frame.programme.label"), "selected": other,
                      "display_frames_per_s": page.evaluate("gs.rate(60)"), "screenshot": str(out)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
