"""``groundstation fly`` as a pilot runs it: an autopilot's own SITL (here the fake's PX4
personality, in its own process), the actors from a NatNet server (the NatNet fake, in
another), the drone's pose from its autopilot's estimate (``--drone-pose vehicle``), a
script, then the prompt at end of input."""

from __future__ import annotations

import re
import subprocess
import sys
import time
from pathlib import Path

from lockstep_pool import background, folder

from groundstation.flightlog import read_log


def _start(args: list[str], pattern: str) -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen([sys.executable, "-m", "groundstation", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    end = time.monotonic() + 20
    while time.monotonic() < end:
        line = proc.stdout.readline()
        m = re.search(pattern, line)
        if m:
            return proc, m.group(1)
    proc.kill()
    raise AssertionError(f"{args[0]} did not start")


def px4_flight(where: str) -> subprocess.CompletedProcess:
    """``fly`` against a PX4 SITL fake and the NatNet fake, each its own process on real
    time (a background run of tests/lockstep_pool.py: it only waits on them)."""
    tmp_path = Path(where)
    script = tmp_path / "take.txt"
    script.write_text("# a short take\ntakeoff 1.5\nwait 3s\nMS on A front\nwait 4s\nMS on Q\nland\nwait 3s\n")
    log = tmp_path / "fly.gslog"
    sitl, url = _start(["sitl", "--autopilot", "px4", "--port", "0"], r"listening on (tcp:\S+)")
    natnet, port = _start(["mocap", "serve", "--scenario", "paper-1", "--command-port", "0", "--data-port", "0"],
                          r"command port (\d+)")
    try:
        return subprocess.run([sys.executable, "-m", "groundstation", "fly", "--vehicle", url, "--mocap",
                               f"natnet://127.0.0.1:{port}", "--drone-pose", "vehicle", "--script", str(script),
                               "--log", str(log)], stdin=subprocess.DEVNULL, capture_output=True, text=True,
                              timeout=120)
    finally:
        for p in (sitl, natnet):
            p.terminate()
            p.wait(10)


PX4 = [folder("fly-px4")]
BACKGROUND = [(px4_flight, PX4)]  # started at collection (tests/conftest.py)


def test_fly_a_px4_sitl_with_actors_from_natnet_and_the_autopilots_own_pose():
    out = background(px4_flight, PX4[0])
    log = Path(PX4[0]) / "fly.gslog"
    assert out.returncode == 0, out.stderr[-2000:]
    records = read_log(log).records
    ops = {r["line"]: r for r in records if r["kind"] == "operator"}
    assert ops["takeoff 1.5"]["ok"] and ops["MS on A front"]["ok"] and ops["land"]["ok"], ops
    assert not ops["MS on Q"]["ok"] and "Q" in ops["MS on Q"]["reply"]
    ticks = [r for r in records if r["kind"] == "tick" and r["pose"]]
    events = [(round(r["t"], 2), r["message"]) for r in records if r["kind"] == "event"]
    assert max(r["pose"]["p"][2] for r in ticks) > 1.3, events  # it flew
    assert any(r["mode"] == "OFFBOARD" and r["armed"] for r in ticks)
    framed = [r["framing_error"] for r in ticks if r["framing_error"] is not None]
    assert framed and max(framed) < 0.3


ANSI = re.compile(r"\x1b\[[0-?]*[ -/]*[@-~]|\x1b[()][0-9A-Za-z]|\x1b[=>]|\r")


class _Terminal:
    """A pseudo-terminal for a child: everything it writes is read (so it never blocks on a
    full buffer) into ``text``, with the terminal's escape sequences taken out."""

    def __init__(self) -> None:
        import os
        import threading
        self.master, self.slave = os.openpty()
        self.raw = bytearray()
        self._thread = threading.Thread(target=self._read, daemon=True)

    def start(self) -> None:
        import os
        os.close(self.slave)
        self._thread.start()

    def _read(self) -> None:
        import os
        while True:
            try:
                data = os.read(self.master, 4096)
            except OSError:  # EIO: the child closed its side
                return
            if not data:
                return
            self.raw += data

    def drained(self) -> str:
        """Everything the child wrote: the reader ends once no process holds the terminal."""
        self._thread.join(10)
        return self.text

    @property
    def text(self) -> str:
        return ANSI.sub("", self.raw.decode("utf-8", "replace"))

    def type(self, line: str) -> None:
        import os
        os.write(self.master, line.encode() + b"\r")

    def wait_for(self, needle: str, proc: subprocess.Popen, timeout: float = 30.0) -> None:
        end = time.monotonic() + timeout
        while needle not in self.text:
            if proc.poll() is not None or time.monotonic() > end:
                raise AssertionError(f"never saw {needle!r}; the screen: {self.text[-2000:]}")
            time.sleep(0.05)


def test_fly_prompt_on_a_terminal_with_the_log_elsewhere(tmp_path):
    """Issue 13: from a folder without flightlogs/ and ``--log`` elsewhere, every line typed
    raised FileNotFoundError from the prompt's history (a traceback, then "Press ENTER to
    continue..." ate the next Enter, so ``quit`` did nothing). On a real pseudo-terminal the
    prompt takes a line, a bad sentence and quit: no traceback, exit 0, the history beside
    the log."""
    import os
    here, logs = tmp_path / "cwd", tmp_path / "logs"
    here.mkdir()
    logs.mkdir()
    log = logs / "take.gslog"
    sitl, url = _start(["sitl", "--autopilot", "px4", "--port", "0"], r"listening on (tcp:\S+)")
    natnet, port = _start(["mocap", "serve", "--scenario", "paper-1", "--command-port", "0", "--data-port", "0"],
                          r"command port (\d+)")
    term = _Terminal()
    root = str(Path(__file__).resolve().parent.parent)
    env = dict(os.environ, TERM="xterm", PROMPT_TOOLKIT_NO_CPR="1", PYTHONUNBUFFERED="1",
               PYTHONPATH=root + os.pathsep + os.environ.get("PYTHONPATH", ""))
    try:
        proc = subprocess.Popen([sys.executable, "-m", "groundstation", "fly", "--vehicle", url, "--mocap",
                                 f"natnet://127.0.0.1:{port}", "--drone-pose", "vehicle", "--log", str(log)],
                                cwd=here, stdin=term.slave, stdout=term.slave, stderr=term.slave, env=env,
                                start_new_session=True)
        term.start()
        try:
            term.wait_for("D1>", proc)
            term.type("status")
            term.type("MS on A lfet")
            term.wait_for("error: D1:", proc)
            term.type("quit")
            rc = proc.wait(60)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    finally:
        for p in (sitl, natnet):
            p.terminate()
            p.wait(10)
    screen = term.drained()
    assert rc == 0, screen[-3000:]
    assert "Traceback" not in screen and "Press ENTER" not in screen and "Unhandled exception" not in screen, screen
    assert "flight log: " in screen
    history = (logs / ".history").read_text()
    assert "status" in history and "MS on A lfet" in history
    assert not (here / "flightlogs").exists()


def test_fly_without_a_terminal_needs_a_script_or_the_web_page():
    """No terminal and neither --script, --ui nor --zenoh: nothing could command the drone,
    so say what to give, in one line, before connecting to anything."""
    out = subprocess.run([sys.executable, "-m", "groundstation", "fly", "--vehicle", "tcp:127.0.0.1:9"],
                         stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out
    assert out.stderr.strip() == ("error: no terminal on stdin for the prompt: give --script FILE (runs it, then "
                                  "stops), --ui (commands through the web page) or --zenoh (commands on "
                                  "gs/<drone>/command)"), out.stderr
    assert out.stdout == ""


def test_fly_ui_without_a_terminal_runs_until_sigterm(tmp_path):
    """Issue 13: ``fly --ui`` under a service manager (stdin not a terminal) ended at once.
    Now the prompt is off, said once, the page and its commands work, and SIGTERM stops the
    station cleanly (exit 0, the flight log closed)."""
    import json
    import signal
    import socket
    import urllib.error
    import urllib.request
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        ui_port = s.getsockname()[1]
    log = tmp_path / "ui.gslog"
    sitl, url = _start(["sitl", "--autopilot", "px4", "--port", "0"], r"listening on (tcp:\S+)")
    natnet, port = _start(["mocap", "serve", "--scenario", "paper-1", "--command-port", "0", "--data-port", "0"],
                          r"command port (\d+)")
    try:
        proc = subprocess.Popen([sys.executable, "-m", "groundstation", "fly", "--vehicle", url, "--mocap",
                                 f"natnet://127.0.0.1:{port}", "--drone-pose", "vehicle", "--ui", "--ui-port",
                                 str(ui_port), "--log", str(log)],
                                stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            seen = []  # up to the note, which is said once the page listens
            while not (seen and seen[-1].startswith("no terminal on stdin")) and (line := proc.stdout.readline()):
                seen.append(line)
            state = None
            end = time.monotonic() + 60
            while state is None and proc.poll() is None and time.monotonic() < end:
                try:
                    with urllib.request.urlopen(f"http://127.0.0.1:{ui_port}/api/state", timeout=2) as r:
                        state = json.load(r)
                except (urllib.error.URLError, ConnectionError, TimeoutError):
                    time.sleep(0.2)
            alive = proc.poll() is None
            proc.send_signal(signal.SIGTERM)
            out, _ = proc.communicate(timeout=60)
            out = "".join(seen) + out
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    finally:
        for p in (sitl, natnet):
            p.terminate()
            p.wait(10)
    assert state is not None and state["drones"] == ["D1"] and alive, out[-2000:]
    assert proc.returncode == 0, out[-3000:]
    assert out.count("no terminal on stdin: the prompt is off; commands through the web page at "
                     f"http://127.0.0.1:{ui_port}/") == 1, out
    assert "SIGTERM: stopping" in out and f"flight log: {log}" in out, out
    assert "Input is not a terminal" not in out and "Traceback" not in out, out
    assert read_log(log).records  # written and closed


def test_sigterm_at_the_prompt_stops_fly_cleanly(tmp_path):
    """A service manager's SIGTERM while the director's prompt is open (on a terminal):
    the station stops as after ``quit`` (the log closed, exit 0), no traceback."""
    import os
    import signal
    log = tmp_path / "term.gslog"
    sitl, url = _start(["sitl", "--autopilot", "px4", "--port", "0"], r"listening on (tcp:\S+)")
    natnet, port = _start(["mocap", "serve", "--scenario", "paper-1", "--command-port", "0", "--data-port", "0"],
                          r"command port (\d+)")
    term = _Terminal()
    env = dict(os.environ, TERM="xterm", PROMPT_TOOLKIT_NO_CPR="1", PYTHONUNBUFFERED="1")
    try:
        proc = subprocess.Popen([sys.executable, "-m", "groundstation", "fly", "--vehicle", url, "--mocap",
                                 f"natnet://127.0.0.1:{port}", "--drone-pose", "vehicle", "--log", str(log)],
                                stdin=term.slave, stdout=term.slave, stderr=term.slave, env=env,
                                start_new_session=True)
        term.start()
        try:
            term.wait_for("D1>", proc)
            proc.send_signal(signal.SIGTERM)
            rc = proc.wait(60)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    finally:
        for p in (sitl, natnet):
            p.terminate()
            p.wait(10)
    screen = term.drained()
    assert rc == 0, screen[-3000:]
    assert "SIGTERM: stopping" in screen and "flight log: " in screen, screen[-3000:]
    assert "Traceback" not in screen and "Unhandled exception" not in screen, screen
    assert read_log(log).records
