"""The web interface's pure parts: camera geometry as the page draws it, coalescing to
the display rate, completion and history, binding rules, and the token gate over real
loopback HTTP. Also home of ``FakeStation``, the small Station the browser tests fly
(``python tests/test_ui.py serve --port N``) until and besides ``groundstation sim --ui``.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import sys
from dataclasses import replace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from groundstation.config import load_config
from groundstation.director import DirectorError, direct
from groundstation.framing.camera import Camera, Orientation, project
from groundstation.framing.placement import PlacementError, place
from groundstation.psl import PSLError, parse
from groundstation.telemetry import CameraView, Reply, Scene, Telemetry
from groundstation.types import Pose
from groundstation.ui.view import (
    CREW_COLUMNS,
    CREW_SHOT_CHARS,
    PROGRAMME_SHOT_CHARS,
    CommandHistory,
    FramePump,
    UiError,
    build_frame,
    camera_euler,
    check_binding,
    complete,
    frustum_local,
    frustum_world,
    is_loopback,
    preview_camera,
    programme_view,
    project_actors,
    resample_path,
    rotation_from_euler_zxy,
    shorten,
)

# --- a small simulated station ----------------------------------------------------------


class FakeStation:
    """A Station whose drones fly first-order kinematics (speed and yaw-rate limited) to the
    real placement of the PSL sentence they were given. Not the runtime: a plant for UI tests."""

    def __init__(self, n_drones: int = 1, telemetry_hz: float = 50.0, actors=("A", "B"), late: int = 0):
        self.cfg = load_config()
        self.cam = self.cfg.camera()
        self._drones = [f"D{i + 1}" for i in range(n_drones)]
        # the last ``late`` drones are not heard until the line "enter" (as ``remote --ui``
        # hears another station's drones after its page was built)
        self._late = self._drones[n_drones - late:] if late else []
        self._selected = self._drones[0]
        self.rate = telemetry_hz
        self.t = 0.0
        self.actor_poses = {"A": Pose.from_heading(0.0, (0.0, 0.0, 1.6), 0.0),
                            "B": Pose.from_heading(0.0, (1.2, 0.8, 1.7), math.pi)}
        self.actor_poses = {k: v for k, v in self.actor_poses.items() if k in actors}
        self.state = {}
        for i, d in enumerate(self._drones):
            a = 2 * math.pi * i / max(1, n_drones)
            self.state[d] = {"p": [-2.5 * math.cos(a), -2.5 * math.sin(a), 0.0], "yaw": a, "armed": False,
                             "mode": "LANDED", "goal": None, "goal_yaw": None, "pitch": self.cam.mount.pitch,
                             "spec": None, "path": (), "battery": 1.0, "recording": False, "camera": "fixed",
                             "target": {}}
        self.latest: dict[str, Telemetry] = {}
        self.executed: list[str] = []
        # live editing (issue 17) as the runtime's scene has it: cut to, auto on|off
        self.programme = {"on_air": None, "since": 0.0, "auto": False, "cuts": []}
        self._tick_all()

    # Station protocol
    @property
    def drones(self):
        return tuple(d for d in self._drones if d not in self._late)

    @property
    def actors(self):
        return tuple(self.actor_poses)

    @property
    def selected(self):
        return self._selected

    def telemetry(self, drone):
        return None if drone in self._late else self.latest.get(drone)

    def view(self, d) -> CameraView:
        s = self.state[d]
        return CameraView(d, tuple(s["p"]), s["yaw"], s["pitch"], 0.0, self.cam.hfov, self.cam.aspect, "fixed")

    def scene(self) -> Scene:
        return Scene(t=self.t, arena=tuple(self.cfg.arena.size),
                     obstacles=({"center": (2.8, 2.0, 0.5), "size": (0.6, 0.6, 1.0)},),
                     actors={n: p.position for n, p in self.actor_poses.items()},
                     actor_headings={n: p.heading for n, p in self.actor_poses.items()},
                     actor_radius=self.cfg.arena.actor_radius,
                     cameras=tuple(self.view(d) for d in self.drones),
                     paths={d: s["path"] for d, s in self.state.items() if s["path"] and d not in self._late},
                     programme={**self.programme, "cuts": list(self.programme["cuts"][-50:])})

    async def execute(self, line, drone=None):
        self.executed.append(line)
        text = line.strip()
        if ":" in text.split(" ")[0]:
            head, _, text = text.partition(":")
            drone, text = head.strip(), text.strip()
        if text == "enter":
            heard, self._late = self._late, []
            return Reply(True, f"heard {', '.join(heard) or 'nobody new'}", line=line)
        d = drone or self._selected
        if d not in self.state or d in self._late:
            return Reply(False, f"unknown drone {d!r} (known: {', '.join(self._drones)})", line=line)
        if text.startswith("cut to ") and text[7:].strip() in self.drones:
            return self._cut(text[7:].strip(), d, line)
        if text in ("auto on", "auto off"):
            self.programme["auto"] = text == "auto on"
            return Reply(True, text, d, line)
        s = self.state[d]
        word, _, rest = text.partition(" ")
        if word == "arm":
            s["armed"] = True
            return Reply(True, "armed", d, line)
        if word == "disarm":
            if s["p"][2] > 0.05:
                return Reply(False, "flying: land first", d, line)
            s["armed"] = False
            return Reply(True, "disarmed", d, line)
        if word == "takeoff":
            if not s["armed"]:
                return Reply(False, "take-off refused: not armed", d, line)
            s.update(mode="GUIDED", goal=[s["p"][0], s["p"][1], float(rest or 1.5)], goal_yaw=s["yaw"])
            return Reply(True, "taking off", d, line)
        if word == "land":
            s.update(mode="LAND", goal=[s["p"][0], s["p"][1], 0.0], spec=None, target={}, path=())
            return Reply(True, "landing", d, line)
        if word == "hold":
            s.update(mode="HOLD", goal=list(s["p"]), spec=None, path=())
            return Reply(True, "holding", d, line)
        if word == "kill":
            s.update(armed=False, mode="KILLED", goal=None, spec=None)
            return Reply(True, "motors cut", d, line)
        if word == "drone":
            if rest not in self.drones:
                return Reply(False, f"unknown drone {rest!r} (known: {', '.join(self._drones)})", line=line)
            self._selected = rest
            return Reply(True, "selected", rest, line)
        if word == "camera":
            if rest not in self.cfg.cameras:
                return Reply(False, f"unknown camera {rest!r}", d, line)
            s["camera"] = rest
            return Reply(True, f"camera {rest}", d, line)
        if word == "record":
            s["recording"] = rest == "start"
            return Reply(True, f"recording {'started' if s['recording'] else 'stopped'}", d, line)
        try:
            spec = direct(parse(text), self.cfg.framing, self.actors)
            pl = place(spec, {n: self.actor_poses[n] for n in self.actors}, self.cam)
        except (PSLError, DirectorError, PlacementError) as e:
            return Reply(False, str(e), d, line)
        if not s["armed"]:
            s["armed"] = True
        s.update(mode="GUIDED", goal=list(pl.position), goal_yaw=pl.orientation.yaw, spec=spec,
                 target={sub.name: tuple(sub.screen) for sub in spec.subjects},
                 path=(tuple(s["p"]), tuple(pl.position)))
        return Reply(True, f"{spec.size.value} on {', '.join(x.name for x in spec.subjects)}",
                     d, line, spec.warnings + pl.warnings)

    def _cut(self, name: str, d: str, line: str) -> Reply:
        """``cut to NAME``: the runtime's editor reduced to its settled rule (a shot still
        on its way is refused, the reply naming the rule)."""
        s = self.state[name]
        if s["spec"] is None:
            return Reply(False, f"{name} shoots nothing (give it a shot first)", d, line)
        dist = math.dist(s["goal"], s["p"])
        if dist > 0.05:
            return Reply(False, f"settled rule: {name} is still on its way to its shot "
                         f"({100 * max(0.0, 1.0 - dist / 3.0):.0f}% of the transition)", d, line)
        self.programme.update(on_air=name, since=self.t)
        self.programme["cuts"].append({"t": self.t, "drone": name, "sentence": s["spec"].text,
                                       "reason": "the director"})
        return Reply(True, f"on air: {s['spec'].text}", name, line)

    # the plant
    def step(self, dt: float) -> None:
        self.t += dt
        for d, s in self.state.items():
            if s["goal"] is not None and s["armed"]:
                err = [g - p for g, p in zip(s["goal"], s["p"])]
                dist = math.sqrt(sum(e * e for e in err))
                v = min(1.2, 1.5 * dist)
                if dist > 1e-9:
                    s["p"] = [p + e / dist * min(dist, v * dt) for p, e in zip(s["p"], err)]
                if s["goal_yaw"] is not None:
                    dy = (s["goal_yaw"] - s["yaw"] + math.pi) % (2 * math.pi) - math.pi
                    s["yaw"] += max(-1.5 * dt, min(1.5 * dt, dy))
                if s["mode"] == "LAND" and s["p"][2] < 0.02:
                    s.update(mode="LANDED", armed=False, goal=None)
            if s["mode"] == "KILLED":
                s["p"][2] = max(0.0, s["p"][2] - 3.0 * dt)
            if s["armed"]:
                s["battery"] = max(0.0, s["battery"] - 0.0005 * dt)
        self._tick_all()

    def _tick_all(self) -> None:
        for d, s in self.state.items():
            v = self.view(d)
            o = Orientation(v.yaw, v.pitch)
            screen = {}
            for n, p in self.actor_poses.items():
                x, y, depth = project(self.cam, v.position, o, p.position)
                if depth > 0:
                    screen[n] = (x, y)
            errs = [math.dist(screen[n], xy) for n, xy in s["target"].items() if n in screen]
            dist = math.dist(s["goal"], s["p"]) if s["goal"] is not None else None
            self.latest[d] = Telemetry(
                t=self.t, drone=d, mode=s["mode"], armed=s["armed"], link_ok=True, mocap_ok=True,
                battery=s["battery"], position=tuple(s["p"]), velocity=(0.0, 0.0, 0.0), yaw=s["yaw"],
                pitch=0.0, roll=0.0, setpoint=tuple(s["goal"]) if s["goal"] else None,
                distance_to_setpoint=dist,
                framing_error=math.sqrt(sum(e * e for e in errs) / len(errs)) if errs else None,
                in_frame=all(abs(x) <= 1 and abs(y) <= 1 for x, y in screen.values()) if s["target"] else None,
                screen=screen, target_screen=dict(s["target"]), shot=s["spec"].text if s["spec"] else "",
                shot_progress=None if dist is None else max(0.0, 1.0 - dist / 3.0), camera=s["camera"],
                recording=s["recording"], jitter_ms=0.3 + 0.2 * math.sin(7 * self.t))

    async def run(self) -> None:
        """Tick in real time at the telemetry rate, forever."""
        loop = asyncio.get_running_loop()
        last = loop.time()
        while True:
            await asyncio.sleep(1.0 / self.rate)
            now = loop.time()
            self.step(min(0.1, now - last))
            last = now


# --- geometry ---------------------------------------------------------------------------

angles = st.floats(-math.pi, math.pi)
pitches = st.floats(-1.4, 1.4)


def _view(yaw=0.3, pitch=-0.2, roll=0.0, pos=(1.0, -2.0, 1.5), hfov=math.radians(84), aspect=16 / 9):
    return CameraView("D1", pos, yaw, pitch, roll, hfov, aspect, "fixed")


@settings(max_examples=60, deadline=None)
@given(angles, pitches, st.floats(-0.5, 0.5))
def test_the_frustum_rotation_the_page_applies_is_the_camera_basis(yaw, pitch, roll):
    r = rotation_from_euler_zxy(*camera_euler(_view(yaw, pitch, roll)))
    right, forward, up = Orientation(yaw, pitch, roll).basis()
    for col, axis in enumerate((right, forward, up)):
        for i in range(3):
            assert r[i][col] == pytest.approx(axis[i], abs=1e-9)


@settings(max_examples=40, deadline=None)
@given(angles, pitches, st.floats(math.radians(30), math.radians(120)), st.floats(1.0, 2.5))
def test_frustum_corners_land_on_the_image_corners(yaw, pitch, hfov, aspect):
    v = _view(yaw, pitch, 0.0, hfov=hfov, aspect=aspect)
    corners = frustum_world(v, depth=2.0)
    cam, o = Camera(hfov, aspect), Orientation(yaw, pitch)
    got = [project(cam, v.position, o, c) for c in corners]
    want = [(-1, 1), (1, 1), (1, -1), (-1, -1)]
    for (x, y, depth), (wx, wy) in zip(got, want):
        assert (x, y) == pytest.approx((wx, wy), abs=1e-9)
        assert depth == pytest.approx(2.0)
    assert len(frustum_local(hfov, aspect)) == 8


def test_preview_camera_matches_the_lens():
    v = _view(hfov=math.radians(84), aspect=16 / 9)
    pc = preview_camera(v)
    # three.js fov is vertical: tan(vfov/2) = tan(hfov/2) / aspect
    assert math.tan(math.radians(pc["vfov_deg"]) / 2) == pytest.approx(math.tan(math.radians(42)) / (16 / 9))
    d = [pc["look_at"][i] - pc["position"][i] for i in range(3)]
    assert math.hypot(*d) == pytest.approx(1.0)
    assert math.atan2(d[1], d[0]) == pytest.approx(v.yaw)
    assert math.degrees(math.asin(d[2])) == pytest.approx(math.degrees(v.pitch))


def test_actors_project_where_the_placement_put_them():
    st_ = FakeStation()
    cfg = st_.cfg
    spec = direct(parse("MS on A 34left screencenter"), cfg.framing, st_.actors)
    pl = place(spec, st_.actor_poses, st_.cam)
    v = CameraView("D1", pl.position, pl.orientation.yaw, pl.orientation.pitch, 0.0, st_.cam.hfov,
                   st_.cam.aspect, "fixed")
    got = project_actors(v, {"A": st_.actor_poses["A"].position, "behind": tuple(
        pl.position[i] - 3 * Orientation(pl.orientation.yaw, pl.orientation.pitch).basis()[1][i] for i in range(3))})
    assert got["A"] == pytest.approx(list(pl.screen["A"]), abs=1e-9)
    assert got["A"] == pytest.approx(list(spec.subjects[0].screen), abs=0.05)
    assert got["behind"] is None


def test_resample_path_spacing_and_ends():
    pts = resample_path([(0, 0, 1), (1, 0, 1), (1, 2, 1)], spacing=0.1)
    assert pts[0] == [0, 0, 1] and pts[-1] == pytest.approx([1, 2, 1])
    gaps = [math.dist(a, b) for a, b in zip(pts, pts[1:])]
    assert max(gaps) <= 0.1 + 1e-9 and len(pts) == 31
    assert resample_path([]) == []


# --- coalescing -------------------------------------------------------------------------


def test_frames_are_coalesced_to_the_display_rate():
    """50 Hz telemetry read at 15 Hz: one frame per display tick, each with the newest
    telemetry; no frame when nothing ticked; a path is sent only when it changes."""
    st_ = FakeStation(n_drones=5)
    pump = FramePump(st_)
    first = pump.next_frame()
    assert set(first["drones"]) == set(st_.drones) and first["preview"] is not None
    assert pump.next_frame() is None  # nothing ticked
    asyncio.run(st_.execute("MS on A 34left screencenter"))
    sent_paths, frames, telemetry_ticks = [], [], 0
    for k in range(1, 401):  # 8 s of 50 Hz telemetry
        st_.step(0.02)
        telemetry_ticks += 1
        if k % 3 == 0 or k % 10 == 0:  # display ticks at about 15-20 Hz
            f = pump.next_frame()
            frames.append(f)
            assert f["monitor"]["t"] == pytest.approx(st_.t)
            if f["paths"]:
                sent_paths.append(f["paths"])
    assert len(frames) < telemetry_ticks / 2
    assert len(sent_paths) == 1 and "D1" in sent_paths[0]  # the path went once
    f = frames[-1]
    assert f["targets"] == {"A": [0.0, pytest.approx(f["targets"]["A"][1])]}
    assert f["monitor"]["distance_to_setpoint"] < 0.01  # the drone flew there
    assert f["expected_screen"]["A"] == pytest.approx(f["targets"]["A"], abs=0.02)
    asyncio.run(st_.execute("land"))
    st_.step(0.02)
    assert pump.next_frame()["paths"] == {"D1": []}  # the path is cleared on the page too


def test_build_frame_without_telemetry_or_camera():
    sc = Scene(t=0.0, arena=(8.0, 6.0, 3.0), actors={"A": (0.0, 0.0, 1.6)})
    f = build_frame("D1", ["D1"], {"D1": None}, sc)
    assert f["drones"] == {} and f["preview"] is None and f["monitor"] == {} and f["targets"] == {}
    tel = Telemetry(t=1.0, drone="D1", battery=float("nan"), yaw=math.pi / 2, position=(1.0, 2.0, 3.0))
    f = build_frame("D1", ["D1"], {"D1": tel}, sc)
    assert f["monitor"]["battery"] is None and f["monitor"]["yaw_deg"] == pytest.approx(90.0)
    assert f["drones"]["D1"]["position"] == [1.0, 2.0, 3.0]


# --- several drones: the crew table (issue 16) ----------------------------------------------


def _crew_figures_match(row, tel):
    assert row["heard"] and row["drone"] == tel.drone
    for k in ("mode", "armed", "safety", "link_ok", "mocap_ok", "shot", "in_frame"):
        assert row[k] == getattr(tel, k), k
    for k in ("shot_progress", "framing_error", "battery"):
        want = getattr(tel, k)
        assert (row[k] is None) if want is None else row[k] == pytest.approx(want), k


def test_the_crew_table_has_a_row_per_drone_with_its_own_figures():
    """Two drones on two shots: a row each, from each drone's own telemetry, the selected
    one marked; selecting D2 moves the mark, the preview and the monitor to D2, and every
    drone keeps its frustum in the scene."""
    st_ = FakeStation(n_drones=2)
    asyncio.run(st_.execute("MS on A 34left screencenter"))
    asyncio.run(st_.execute("D2: CU on B screenleft"))
    for _ in range(150):  # 3 s: both nearly there, their actors in frame
        st_.step(0.02)
    st_.state["D2"]["battery"] = 0.42
    st_.step(0.0)
    pump = FramePump(st_)
    f = pump.next_frame()
    crew = f["crew"]
    assert [r["drone"] for r in crew] == ["D1", "D2"] and [r["selected"] for r in crew] == [True, False]
    for row in crew:
        _crew_figures_match(row, st_.telemetry(row["drone"]))
    d1, d2 = crew
    assert d1["shot"] == "MS on A 34left screencenter" and d2["shot"] == "CU on B screenleft"
    assert 0.0 < d2["shot_progress"] < 1.0 and d2["battery"] == pytest.approx(0.42)
    assert d1["in_frame"] is d2["in_frame"] is True and 0.0 < d2["framing_error"] < d1["framing_error"]
    assert d1["shot_progress"] < d2["shot_progress"]
    # the texts the page shows, made here (the page only draws them)
    assert len(d1["cells"]) == len(d1["warn"]) == len(CREW_COLUMNS)
    cell = {k: dict(zip((c for c, _ in CREW_COLUMNS), r["cells"])) for k, r in (("D1", d1), ("D2", d2))}
    assert cell["D1"]["drone"] == "D1" and cell["D1"]["mode"] == "GUIDED armed"
    assert cell["D1"]["shot"] == "MS on A 34left scre…" and len(cell["D1"]["shot"]) == CREW_SHOT_CHARS
    assert cell["D2"]["shot"] == "CU on B screenleft" and cell["D2"]["battery"] == "42 %"
    assert cell["D2"]["progress"] == f"{100 * d2['shot_progress']:.0f} %"
    assert cell["D1"]["framing"] == f"yes {d1['framing_error']:.3f}" and cell["D1"]["links"] == "ok / ok"
    assert not any(d1["warn"]) and not any(d2["warn"])
    assert set(f["cameras"]) == {"D1", "D2"}  # a frustum per drone, not only the selected one's
    assert f["monitor"]["shot"] == d1["shot"]

    r = asyncio.run(st_.execute("drone D2"))
    assert r.ok
    st_.step(0.02)
    f = pump.next_frame()
    assert f["selected"] == "D2" and [r["selected"] for r in f["crew"]] == [False, True]
    assert f["preview"] == preview_camera(st_.view("D2")) and f["monitor"]["shot"] == "CU on B screenleft"
    assert set(f["cameras"]) == {"D1", "D2"}


def test_a_crew_row_flags_what_needs_the_operator_and_a_drone_not_heard_yet():
    sc = Scene(t=0.0, arena=(8.0, 6.0, 3.0))
    bad = Telemetry(t=1.0, drone="D1", mode="HOLD", armed=True, link_ok=False, mocap_ok=True, safety="link-lost",
                    in_frame=False, framing_error=0.61, battery=float("nan"), shot="MS on A", shot_progress=1.0)
    f = build_frame("D2", ["D1", "D2"], {"D1": bad, "D2": None}, sc)
    d1, d2 = f["crew"]
    cell = dict(zip((c for c, _ in CREW_COLUMNS), d1["cells"]))
    warn = {c for (c, _), w in zip(CREW_COLUMNS, d1["warn"]) if w}
    assert warn == {"safety", "links", "framing"}
    assert cell["links"] == "LOST / ok" and cell["framing"] == "OUT 0.610" and cell["battery"] == "-"
    assert cell["progress"] == "100 %" and d1["battery"] is None
    assert d2 == {**d2, "drone": "D2", "selected": True, "heard": False, "on_air": False}
    assert d2["cells"][1] == "no telemetry"
    assert shorten("MS  on A\n34left") == "MS on A 34left" and shorten("abcdef", 4) == "abc…"


# --- live editing: the programme monitor (issue 17) -----------------------------------------


def test_the_programme_shows_the_drone_on_air_not_the_selected_one():
    """Nothing on air, then a refused cut (D2 on its way: the settled rule), then D2 on air
    while D1 stays selected: the programme's camera is D2's, the preview's D1's; the label,
    the crew's on-air mark and the automatic editor's state follow the station's programme."""
    st_ = FakeStation(n_drones=2)
    pump = FramePump(st_)
    f = pump.next_frame()
    assert f["programme"] == {"on_air": None, "auto": False, "for_s": None, "shot": "",
                              "label": "PROGRAMME: nothing on air", "camera": None}
    assert [r["on_air"] for r in f["crew"]] == [False, False]
    assert asyncio.run(st_.execute("cut to D1")).message == "D1 shoots nothing (give it a shot first)"
    asyncio.run(st_.execute("D2: MS on B"))
    refused = asyncio.run(st_.execute("cut to D2"))
    assert not refused.ok and refused.message.startswith("settled rule: D2 is still on its way")
    for _ in range(300):
        st_.step(0.02)
    r = asyncio.run(st_.execute("cut to D2"))
    assert r.ok and r.drone == "D2" and st_.selected == "D1"
    for _ in range(21):
        st_.step(0.02)
    f = pump.next_frame()
    p = f["programme"]
    assert p["on_air"] == "D2" and p["for_s"] == pytest.approx(0.42) and p["shot"] == "MS on B"
    assert p["label"] == "PROGRAMME: D2 'MS on B' 0.4 s" and not p["auto"]
    assert p["camera"] == preview_camera(st_.view("D2")) and f["preview"] == preview_camera(st_.view("D1"))
    assert [row["on_air"] for row in f["crew"]] == [False, True]
    assert asyncio.run(st_.execute("auto on")).ok
    st_.step(0.02)
    assert pump.next_frame()["programme"]["auto"] is True


def test_the_programme_label_black_a_shot_not_heard_and_a_long_one():
    view = _view()
    cut = lambda d, s: {"t": 1.0, "drone": d, "sentence": s, "reason": "the director"}  # noqa: E731
    black = programme_view({"on_air": None, "since": 5.0, "auto": True, "cuts": [cut("D1", "MS on A"), cut("", "")]},
                           9.0, {"D1": view}, {})
    assert black["label"] == "PROGRAMME: black" and black["camera"] is None and black["auto"] is True
    long = "MS on B screenright and A screenleft"
    p = programme_view({"on_air": "D1", "since": 5.0, "cuts": [cut("D1", long)]}, 9.25, {"D1": view}, {"D1": None})
    assert p["shot"] == long and p["for_s"] == pytest.approx(4.25) and p["camera"] == preview_camera(view)
    shown = p["label"].split("'")[1]
    assert len(shown) == PROGRAMME_SHOT_CHARS and shown.endswith("…") and p["label"].endswith("' 4.2 s")
    # the shot it flies now beats the sentence it was cut on; a camera not in the scene: no picture
    tel = Telemetry(t=9.0, drone="D1", shot="CU on A")
    p = programme_view({"on_air": "D1", "since": 9.0, "cuts": [cut("D1", "MS on A")]}, 9.0, {}, {"D1": tel})
    assert p["label"] == "PROGRAMME: D1 'CU on A' 0.0 s" and p["camera"] is None
    assert programme_view({"on_air": "D1", "since": 9.0}, 9.0, {}, {})["label"] == "PROGRAMME: D1 (no shot) 0.0 s"


class _Bus:
    """Enough of a zenoh session for RemoteStation: subscriptions and samples, no network."""

    def __init__(self):
        self.subs = []

    def declare_subscriber(self, key, callback):
        self.subs.append((key, callback))
        return type("Sub", (), {"undeclare": lambda self: None})()

    def deliver(self, key, payload: bytes):
        sample = type("Sample", (), {"key_expr": key, "payload": type("P", (), {"to_bytes": lambda self: payload})()})()
        for pattern, cb in self.subs:
            head, _, tail = pattern.partition("*")
            if key.startswith(head) and key.endswith(tail):
                cb(sample)


def test_the_crew_of_two_stations_heard_by_remote_ui():
    """``remote --ui``: the page's frames from the RemoteStation that merges what two station
    processes publish (a drone each): a crew row and a frustum per drone, and selecting the
    other station's drone points the preview at its camera."""
    import json

    from groundstation.remote import RemoteStation

    home = FakeStation(n_drones=2)
    asyncio.run(home.execute("D2: MS on B"))
    for _ in range(20):
        home.step(0.02)

    async def body():
        bus = _Bus()
        remote = RemoteStation(bus, timeout=1.0)
        remote.start()
        scene = home.scene()
        for station, drone in (("hostA", "D1"), ("hostB", "D2")):
            bus.deliver(f"gs/{drone}/telemetry", home.telemetry(drone).to_json())
            part = replace(scene, cameras=tuple(c for c in scene.cameras if c.drone == drone),
                           paths={k: v for k, v in scene.paths.items() if k == drone})
            bus.deliver(f"gs/scene/{station}", json.dumps(part.to_dict()).encode())
        await asyncio.sleep(0.01)  # the callbacks are handed to the loop
        pump = FramePump(remote)
        first = pump.next_frame()
        r = await remote.execute("drone D2")
        return first, r, pump.next_frame()

    first, r, second = asyncio.run(body())
    assert [row["drone"] for row in first["crew"]] == ["D1", "D2"] and first["selected"] == "D1"
    for row in first["crew"]:
        _crew_figures_match(row, home.telemetry(row["drone"]))
    assert first["crew"][1]["shot"] == "MS on B" and set(first["cameras"]) == {"D1", "D2"}
    assert r.ok and second["selected"] == "D2" and [row["selected"] for row in second["crew"]] == [False, True]
    assert second["preview"]["position"] == pytest.approx(list(home.view("D2").position))


# --- interpreter helpers ------------------------------------------------------------------


def test_completion_extends_the_line_with_what_the_prompt_offers():
    from groundstation.operator import completions

    station = FakeStation(2)
    offer = lambda text: complete(text, completions(station, text))  # noqa: E731
    assert offer("MS on A 34l") == ("MS on A 34left ", ["34left"])
    line, options = offer("MS on A screen")
    assert line == "MS on A screen" and "screencenter" in options and "screenleft" in options
    assert offer("MS on A screenc")[0] == "MS on A screencenter "
    assert offer("ta") == ("takeoff ", ["takeoff"])
    assert offer("drone D")[0] == "drone D" and set(offer("drone D")[1]) == {"D1", "D2"}
    assert complete("MS on Al", ["Alice", "and"]) == ("MS on Alice ", ["Alice"])
    assert complete("zzz", ["arm"]) == ("zzz", [])
    assert complete("", ["arm"]) == ("", [])


def test_history_walks_back_and_forward():
    h = CommandHistory()
    for line in ("arm", "takeoff", "takeoff", "MS on A"):
        h.add(line)
    assert h.lines == ["arm", "takeoff", "MS on A"]
    assert [h.back(), h.back(), h.back(), h.back()] == ["MS on A", "takeoff", "arm", "arm"]
    assert [h.forward(), h.forward(), h.forward()] == ["takeoff", "MS on A", ""]


# --- binding and the token gate -----------------------------------------------------------


def test_only_loopback_goes_without_a_token():
    for host in ("127.0.0.1", "127.1.2.3", "::1", "[::1]", "localhost"):
        assert is_loopback(host)
        check_binding(host, 8080, None)
    for host in ("0.0.0.0", "192.168.1.10", "::", "example.org"):
        assert not is_loopback(host)
        with pytest.raises(UiError, match="needs --ui-token"):
            check_binding(host, 8080, None)
        check_binding(host, 8080, "s3cret")
    with pytest.raises(UiError, match="not a TCP port"):
        check_binding("127.0.0.1", 70000, None)
    with pytest.raises(UiError, match="empty token"):
        check_binding("127.0.0.1", 8080, " ")


def test_ui_arguments_and_their_checks():
    from groundstation.ui import add_ui_arguments, ui_options

    p = argparse.ArgumentParser()
    add_ui_arguments(p)
    a = p.parse_args(["--ui"])
    assert a.ui and ui_options(a) == {"host": "127.0.0.1", "port": 8080, "token": None, "video_url": None}
    with pytest.raises(UiError, match="0.0.0.0"):
        ui_options(p.parse_args(["--ui", "--ui-host", "0.0.0.0"]))
    assert ui_options(p.parse_args(["--ui", "--ui-host", "0.0.0.0", "--ui-token", "t"]))["token"] == "t"


def test_serve_ui_refuses_before_serving_anything():
    import socket

    from groundstation.ui import serve_ui

    station = FakeStation()
    with pytest.raises(UiError, match="needs --ui-token"):
        asyncio.run(serve_ui(station, host="0.0.0.0", port=0))
    with pytest.raises(UiError, match="1..60 Hz"):
        asyncio.run(serve_ui(station, port=0, preview_rate_hz=500))
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        with pytest.raises(UiError, match=f"--ui-port {port}: cannot listen"):
            asyncio.run(serve_ui(station, port=port))


def test_token_gate_over_loopback_http():
    """The gate in front of a real app: 403 without the token, the page with it (and a
    cookie that then suffices), websockets closed without it."""
    import socket

    import uvicorn
    from starlette.applications import Starlette
    from starlette.responses import PlainTextResponse
    from starlette.routing import Route, WebSocketRoute

    from groundstation.ui.app import TokenGate

    async def hello(request):
        return PlainTextResponse("hello")

    async def ws(websocket):
        await websocket.accept()
        await websocket.send_text("hi")
        await websocket.close()

    app = TokenGate(Starlette(routes=[Route("/", hello), WebSocketRoute("/ws", ws)]), "s3cret")

    async def http_get(port, path, cookie=None):
        r, w = await asyncio.open_connection("127.0.0.1", port)
        extra = f"Cookie: {cookie}\r\n" if cookie else ""
        w.write(f"GET {path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n{extra}\r\n".encode())
        data = await r.read()
        w.close()
        return data.decode()

    async def ws_status(port, path):
        r, w = await asyncio.open_connection("127.0.0.1", port)
        w.write(f"GET {path} HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n".encode())
        line = await r.readline()
        w.close()
        return line.decode()

    async def main():
        sock = socket.socket()
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
        server = uvicorn.Server(uvicorn.Config(app, log_level="warning", lifespan="off"))
        task = asyncio.ensure_future(server.serve(sockets=[sock]))
        while not server.started:
            await asyncio.sleep(0.01)
        try:
            assert " 403 " in (await http_get(port, "/")).splitlines()[0]
            assert " 403 " in (await http_get(port, "/?token=wrong")).splitlines()[0]
            ok = await http_get(port, "/?token=s3cret")
            assert " 200 " in ok.splitlines()[0] and ok.endswith("hello")
            cookie = next(l for l in ok.splitlines() if l.lower().startswith("set-cookie:")).split(":", 1)[1]
            cookie = cookie.split(";")[0].strip()
            assert (await http_get(port, "/other-asset", cookie)).splitlines()[0].split()[1] == "404"
            assert " 403 " in (await http_get(port, "/", "gs_ui_token=nope")).splitlines()[0]
            assert " 101 " in await ws_status(port, "/ws?token=s3cret")
            assert " 101 " not in await ws_status(port, "/ws")
        finally:
            server.should_exit = True
            await task

    asyncio.run(main())


# --- serve the fake station (used by tests/test_ui_browser.py) -----------------------------


def _serve_main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="tests/test_ui.py serve")
    p.add_argument("--port", type=int, required=True)
    p.add_argument("--drones", type=int, default=1)
    p.add_argument("--late", type=int, default=0, help="of them, not heard until the line 'enter'")
    p.add_argument("--rate", type=float, default=50.0)
    p.add_argument("--token", default=None)
    p.add_argument("--host", default="127.0.0.1")
    a = p.parse_args(argv)
    import logging
    logging.basicConfig(format="%(asctime)s %(name)s %(message)s")
    logging.getLogger("groundstation.ui").setLevel(logging.DEBUG)  # what the page's server took and answered
    from groundstation.ui import serve_ui

    async def main():
        station = FakeStation(a.drones, a.rate, late=a.late)
        runner = asyncio.ensure_future(station.run())
        try:
            await serve_ui(station, host=a.host, port=a.port, token=a.token,
                           on_ready=lambda url: print(f"ui: {url}", flush=True))
        finally:
            runner.cancel()

    try:
        asyncio.run(main())
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    if sys.argv[1:2] == ["serve"]:
        sys.exit(_serve_main(sys.argv[2:]))
