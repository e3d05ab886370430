"""The runtime: one asyncio loop, one fixed-rate task per drone, from mocap to setpoints.

Each tick of a drone (default 50 Hz): the tracker's WorldState at ``t`` -> the safety
supervisor -> the planner's CameraGoal (the transition in framing space, re-solved on the
actors' live poses) -> the navigator's NavSetpoint -> the state estimator and the
controller's AttitudeCommand -> the vehicle driver's setpoint stream. Then a Telemetry
snapshot (groundstation/telemetry.py) for the prompt, the flight log, zenoh and the web UI.

Everything in the tick is pure (planner, navigator, control, safety); this module owns the
clock, the sockets and the tasks. Deadline misses and lateness are counted and shown.

Time: one :class:`Clock` for the whole station. In ``fly`` it is the monotonic clock; in
``sim --speed N`` it runs N scene seconds per wall second, the world process runs on the
same rate, and the drivers (which keep wall time for their own timeouts) get setpoints N
times as often in wall time, so the autopilot sees the configured rate in scene time.
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import logging
import math
import os
import socket
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Collection, Mapping, Sequence

from groundstation import frames
from groundstation.clock import Clock, ClockOffset, monotonic
from groundstation.config import Config, ConfigError, load_config, load_raw, number
from groundstation.control import make_controller
from groundstation.control.estimator import StateEstimator
from groundstation.control.models import ControlConfig, load_control_config
from groundstation.director import DirectorError, direct
from groundstation.flightlog import FlightLog, encode_command, encode_goal, encode_pose, encode_setpoint, tlog_path
from groundstation.framing.camera import (Camera, Orientation, camera_pose, exact_two_target_orientation, in_frame,
                                         project, rollfree_aim)
from groundstation.framing.placement import PlacementError, eye_point
from groundstation.moves import MoveError
from groundstation.trajectory import TrajectoryError
from groundstation.psl import PSLError, parse
from groundstation.telemetry import CameraView, Reply, Scene, Telemetry
from groundstation.casting import (Candidate, CastingError, CrewMember, Request, assign, conflicts, load_crew_config,
                                   plan_crew, subject_points)
from groundstation.crew import CrewBoard, CrewLink, CrewState, others
from groundstation.editor import (Programme, ShotView, auto_cut, cut_legal, load_editor_config, may_cut,
                                  overdue)
from groundstation.types import AttitudeCommand, NavSetpoint, Pose, PoseFrame, ShotSpec, Vec3, WorldState
from groundstation.world import Tracker, load_tracker_config

log = logging.getLogger("groundstation.runtime")

TAKEOFF_PATIENCE_S = 0.5  # s: take-off looks this long for fresh mocap before it refuses
ARM_CONFIRM_S = 3.0  # s: after the arm ack, the heartbeat (1 Hz on PX4) must say armed within this


# --------------------------------------------------------------------------- config


@dataclass(frozen=True)
class DroneConfig:
    """One drone: its mocap ``body``, its ``camera`` (camera.toml) and autopilot ``vehicle`` URL."""

    name: str
    body: str
    camera: str = ""
    vehicle: str = ""
    #: world ENU (m) of the autopilot's local origin, for ``--drone-pose vehicle``; None:
    #: x, y taken as the arena's and the floor found from the pose on the ground
    vehicle_origin: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class StationConfig:
    """``config/station.toml`` (rates Hz, heights m)."""

    rate_hz: float = 50.0
    takeoff_height: float = 1.6
    land_height: float = 0.15
    arm_wait: float = 60.0
    log_dir: str = "flightlogs"
    telemetry_zenoh: bool = False
    #: a tick waits (at most ``mocap_wait`` of a period after its slot) for the next mocap
    #: frame, so the setpoint leaves right after the pose it is computed from arrives
    tick_on_mocap: bool = True
    mocap_wait: float = 0.8
    drones: tuple[DroneConfig, ...] = (DroneConfig("D1", "drone1", "fixed", "tcp:127.0.0.1:5760"),)
    actors: tuple[str, ...] = ()


def station_config_from_raw(raw: Mapping[str, Any], where: str = "station.toml") -> StationConfig:
    st = dict(raw.get("station", {}))
    known = {"rate_hz", "takeoff_height", "land_height", "arm_wait", "log_dir", "telemetry_zenoh", "tick_on_mocap",
             "mocap_wait"}
    for key in st:
        if key not in known:
            raise ConfigError(f"{where}: station: unknown key {key!r} (known: {', '.join(sorted(known))})")
    kw: dict[str, Any] = {}
    for key in ("rate_hz", "takeoff_height", "land_height", "arm_wait"):
        if key in st:
            kw[key] = number(st[key], f"{where}: station.{key}", positive=True)
    if "log_dir" in st:
        kw["log_dir"] = str(st["log_dir"])
    for key in ("telemetry_zenoh", "tick_on_mocap"):
        if key in st:
            if not isinstance(st[key], bool):
                raise ConfigError(f"{where}: station.{key}: must be true or false, got {st[key]!r}")
            kw[key] = st[key]
    if "mocap_wait" in st:
        kw["mocap_wait"] = number(st["mocap_wait"], f"{where}: station.mocap_wait")
        if not 0.0 <= kw["mocap_wait"] < 1.0:
            raise ConfigError(f"{where}: station.mocap_wait: must be a fraction of the period in [0, 1), "
                              f"got {st['mocap_wait']!r}")
    drones = []
    for name, t in dict(raw.get("drones", {})).items():
        if not isinstance(t, Mapping):
            raise ConfigError(f"{where}: drones.{name}: expected a table")
        bad = set(t) - {"body", "camera", "vehicle", "vehicle_origin"}
        if bad:
            raise ConfigError(f"{where}: drones.{name}: unknown key {sorted(bad)[0]!r} "
                              "(known: body, camera, vehicle, vehicle_origin)")
        origin = t.get("vehicle_origin")
        if origin is not None:
            if not isinstance(origin, list) or len(origin) != 3:
                raise ConfigError(f"{where}: drones.{name}.vehicle_origin: expected [x, y, z] in metres, got {origin!r}")
            origin = tuple(number(v, f"{where}: drones.{name}.vehicle_origin") for v in origin)
        drones.append(DroneConfig(str(name), str(t.get("body", name)), str(t.get("camera", "")),
                                  str(t.get("vehicle", "")), origin))
    if drones:
        kw["drones"] = tuple(drones)
    names = dict(raw.get("actors", {})).get("names", [])
    if not isinstance(names, list):
        raise ConfigError(f"{where}: actors.names: expected a list of body names")
    kw["actors"] = tuple(str(n) for n in names)
    return StationConfig(**kw)


def load_station_config(user_dir: str | Path | None = None) -> StationConfig:
    return station_config_from_raw(load_raw(user_dir).get("station.toml", {}))


# --------------------------------------------------------------------------- pure helpers


def framing_of(camera: Camera, position: Vec3, orientation: Orientation, subjects: Mapping[str, Pose],
               targets: Mapping[str, tuple[float, float]]) -> tuple[float | None, bool | None, dict]:
    """RMS screen error (normalized units) of the subjects from their targets through the
    drone's real camera, whether all are in frame, and where each is on screen."""
    if not targets:
        return None, None, {}
    err2, inside, screen = 0.0, True, {}
    for name, (tx, ty) in targets.items():
        pose = subjects.get(name)
        if pose is None:
            return None, False, screen
        sx, sy, depth = project(camera, position, orientation, eye_point(pose))
        inside = inside and in_frame((sx, sy), depth)
        if depth <= 0 or not math.isfinite(sx) or not math.isfinite(sy):
            return 2.0, False, screen
        screen[name] = (sx, sy)
        # off the image the distance saturates: 2 (a frame's width) per axis at most
        err2 += min(2.0, abs(sx - tx)) ** 2 + min(2.0, abs(sy - ty)) ** 2
    return math.sqrt(err2 / len(targets)), inside, screen


def look_at(camera: Camera, position: Vec3, subjects: Mapping[str, Pose],
            targets: Mapping[str, tuple[float, float]]) -> Orientation | None:
    """The roll-free orientation that puts the shot's subjects on their ``targets`` from
    ``position``, any pitch allowed: one subject, the aim through its target; several, the
    mean of each one's roll-free aim (no drone camera rolls, and the two-target solution
    with roll is wild when the subjects line up with the camera, as paper-4's crossing
    does); None without them."""
    names = [n for n in targets if n in subjects]
    if not names or len(names) != len(targets):
        return None
    aims = [rollfree_aim(camera, position, eye_point(subjects[n]), targets[n]) for n in names]
    if any(a is None for a in aims):
        if len(names) < 2:
            return None
        points = [eye_point(subjects[n]) for n in names]
        o = exact_two_target_orientation(camera, position, points[0], points[1],
                                         targets[names[0]], targets[names[1]])
        return Orientation(o.yaw, o.pitch)
    yaw = math.atan2(sum(math.sin(a[0]) for a in aims), sum(math.cos(a[0]) for a in aims))
    return Orientation(yaw, sum(a[1] for a in aims) / len(aims))


def aim_error(camera: Camera, position: Vec3, orientation: Orientation, subjects: Mapping[str, Pose],
              targets: Mapping[str, tuple[float, float]]) -> float | None:
    """The angle (deg) between the camera's optical axis and the :func:`look_at` from
    ``position``: what the aim misses, whatever the cause (yaw lag, a body tilt the fixed
    mount passes on, a pitch the mount cannot take)."""
    want = look_at(camera, position, subjects, targets)
    return None if want is None else axis_angle_deg(want, orientation)


def axis_angle_deg(a: Orientation, b: Orientation) -> float:
    """The angle (deg) between two orientations' optical axes."""
    dot = sum(x * y for x, y in zip(a.basis()[1], b.basis()[1]))
    return math.degrees(math.acos(max(-1.0, min(1.0, dot))))


#: s a navigator warning must be gone before it is said again (groundstation/navigator.py)
NAV_WARNING_QUIET = 1.0
#: the operator's land: the navigator's descent counts as down this close above
#: [arena] min_height (m), and hands over to LAND after DESCENT_TIMEOUT_S (s) at most
DESCENT_DONE_M = 0.1
DESCENT_TIMEOUT_S = 15.0


def hover_setpoint(t: float, position: Vec3, course: float) -> NavSetpoint:
    """Stay at ``position`` (m) facing ``course`` (rad)."""
    return NavSetpoint(t, position, (0.0, 0.0, 0.0), course)


# --------------------------------------------------------------------------- drones


@dataclass
class Stats:
    ticks: int = 0
    deadline_misses: int = 0
    late_max: float = 0.0
    lateness: list = field(default_factory=list)  # s, station time, last 10 000 ticks


class DroneLoop:
    """One drone: its vehicle, its shot, its estimator and controller, its tick."""

    def __init__(self, station: "Runtime", cfg: DroneConfig, vehicle: Any, camera: Camera) -> None:
        self.station = station
        self.cfg = cfg
        self.name = cfg.name
        self.vehicle = vehicle
        self.camera = camera
        self.camera_name = cfg.camera
        ccfg = station.control_config
        dialect = getattr(getattr(vehicle, "dialect", None), "name", None)
        if dialect in ("ardupilot", "px4"):
            # the model of this autopilot (config/control.toml [ardupilot] / [px4], fitted to
            # its recordings), the user's own [model] on top
            ccfg = replace(load_control_config(station.config_dir, dialect), controller=ccfg.controller)
        if dialect == "px4":
            ccfg = replace(ccfg, thrust_mode=True)  # OFFBOARD attitude takes thrust, not climb rate
        self.control_config = replace(ccfg, dt=1.0 / station.cfg.rate_hz)
        self.controller = make_controller(self.control_config)
        self.response = self._new_response()
        #: a command program that flies instead of planner, navigator and controller (the
        #: identification's step tests on their model-free hold: identify_flight.py);
        #: (t s, pose, velocity m/s) -> AttitudeCommand. Supervisor, stream, log: the same.
        self.program: Callable[[float, Pose, Vec3], AttitudeCommand] | None = None
        #: a reference that flies instead of planner and navigator (bench tests of the
        #: controller through MAVLink): t (s) -> (NavSetpoint, reference acceleration m/s^2)
        self.reference: Callable[[float], tuple[NavSetpoint, Vec3]] | None = None
        #: what the estimator is given of the drone's pose (latency, noise, loss tests):
        #: (t s, pose or None) -> pose or None; the supervisor still sees the real mocap
        self.pose_filter: Callable[[float, Pose | None], Pose | None] | None = None
        #: since when (station s) our setpoints fly the drone (take-off, a resumed stream)
        self.in_control_since: float | None = None
        self.estimator: StateEstimator | None = None
        self.stream: Any = None
        self.phase = "ground"  # ground | flying | landing
        self.sentence = ""
        self.spec: ShotSpec | None = None
        #: the director's spec of the sentence; ``spec`` is the member of its family flown
        #: among the other drones (groundstation/casting.py), the same when flying alone
        self.spec_asked: ShotSpec | None = None
        #: the legs of a moving shot still to fly after the present transition (moves.Segment)
        self.legs: tuple = ()
        #: a zoom lens: when and what it was last asked (MAV_CMD_SET_CAMERA_ZOOM); refused once
        self._zoom_sent: tuple[float, float] | None = None
        self._zoom_refused = False
        self.transition: Any = None
        self.nav_state: Any = None
        #: the navigator's warnings, when each was last seen (s): said once an episode
        self._nav_said: dict[str, float] = {}
        #: the supervisor's brake slows the drone to this (m/s, navigator.give_way)
        self.brake_target: Vec3 | None = None
        self.hold_at: NavSetpoint | None = None
        self.last_command: AttitudeCommand | None = None
        self.last_setpoint: NavSetpoint | None = None
        self.last_goal: Any = None
        self.progress: float | None = None
        self.yaw_target: float | None = None
        self.safety_state: Any = None
        self.safety_label = "ok"
        self.safety_action = "fly"
        #: the supervisor's landings and brakes while flying: (t s, "land" | "brake", reason)
        self.interventions: list[tuple[float, str, str]] = []
        self.recording = False
        self.warnings: tuple[str, ...] = ()
        self.stats = Stats()
        self.telemetry: Telemetry | None = None
        self.stream_fault: str | None = None
        self.hint: Any = None
        self._searched = -math.inf  # when the planner last searched the room (s)
        self.followed: dict[str, Any] = {}  # subject -> planner.FollowedHeading
        self.gimbal_command: tuple[float, float] | None = None  # (pitch, yaw offset) rad, last asked
        self.gimbal_reported = False  # the camera judged by the gimbal's own report
        self.camera_seen: Orientation | None = None  # the camera as mounted, last judged
        self._gimbal_sent: tuple[float, float, float] | None = None
        self.failure: str | None = None
        self._restarting = False
        self._landing = False
        #: the operator's land: the hold point of its descent (:attr:`descending`)
        self._descent: NavSetpoint | None = None
        #: an optional timing hook (benchmarks/bench_station.py): when a dict, each tick adds
        #: the nanoseconds (time.perf_counter_ns) of its phases under "supervisor", "planner",
        #: "navigator", "estimator_controller", "encode_send" and "publish"; None (the
        #: default): not timed, nothing is done
        self.profile: dict[str, int] | None = None

    # -- commands -----------------------------------------------------------------

    def drone_pose(self, world: WorldState) -> Pose | None:
        pose = world.bodies.get(self.cfg.body)
        if pose is None or self.cfg.body in world.stale:
            return None
        return pose

    async def takeoff(self, height: float) -> str:
        st = self.station
        t = st.clock.now()
        world = st.world(t)
        pose = self.drone_pose(world)
        if pose is None:
            raise RuntimeError(f"no fresh mocap of body {self.cfg.body!r}: refusing to take off")
        if self.phase == "flying":
            target = (pose.position[0], pose.position[1], height)
            self.hold_at = hover_setpoint(t, target, pose.heading)
            return f"climbing to {height:.2f} m"
        v = self.vehicle
        self.estimator = StateEstimator(self.control_config, pose)
        self.yaw_target = pose.heading
        self.hold_at = hover_setpoint(t, (pose.position[0], pose.position[1], height), pose.heading)
        self.spec, self.transition, self.sentence, self.legs = None, None, "", ()
        px4 = v.dialect.name == "px4"
        if not px4:
            await v.set_mode("GUIDED_NOGPS")
            await self._arm()
        self.stream_fault = None
        self.stream = v.attitude_stream(st.cfg.rate_hz * st.clock.speed, slack=st.stream_slack,
                                        on_stop=self._on_stream_stop)
        await self.stream.__aenter__()
        self.phase = "arming"  # the stream idles (level, no thrust) until the motors are armed
        try:
            if px4:  # OFFBOARD needs the stream first (TECHNICAL_NOTES 7.3a)
                await v.set_mode("OFFBOARD")
                await self._arm()
            await self._armed_confirmed()
        except BaseException:
            self.phase = "ground"
            await self.close_stream()
            raise
        self.controller = make_controller(self.control_config)  # fresh hover-thrust estimate
        self.response = self._new_response()
        self.estimator = StateEstimator(self.control_config, self.drone_pose(st.world(st.clock.now())) or pose)
        self.last_command = self.last_setpoint = None
        if not self.camera.mount.is_fixed and hasattr(v, "request_gimbal_status"):
            await v.request_gimbal_status(st.cfg.rate_hz)  # judge the camera by the gimbal's report
        self.phase = "flying"
        self.in_control_since = st.clock.now()
        return f"taking off to {height:.2f} m"

    async def _arm(self) -> None:
        """Arm; while the autopilot's pre-arm checks still fail (it is booting: GPS lock,
        EKF), say so once and retry every second for up to ``arm_wait`` station seconds."""
        from groundstation.drivers.errors import CommandError
        st = self.station
        end = st.clock.now() + st.cfg.arm_wait
        said = False
        while True:
            try:
                await self.vehicle.arm()
                return
            except CommandError as exc:
                text = str(exc)
                booting = exc.result in (1, 4) or any(w in text.lower() for w in ("prearm", "pre-arm", "arming denied"))
                if not booting or st.clock.now() > end:  # 1 TEMPORARILY_REJECTED, 4 FAILED
                    raise
                if not said:
                    st.event(self.name, "info", f"waiting for the autopilot's pre-arm checks: {text}")
                    said = True
                await st.clock.sleep(1.0)

    async def _armed_confirmed(self) -> None:
        """After the arm ack, wait (the stream idling) until the vehicle's own telemetry
        says armed (a heartbeat, or EXTENDED_SYS_STATE in the air): flight state comes from
        confirmed vehicle state, not from the ack. Not within ARM_CONFIRM_S station
        seconds: disarm (best effort) and raise."""
        st = self.station
        end = st.clock.now() + ARM_CONFIRM_S
        while not self.vehicle.status.armed:
            if st.clock.now() > end:
                try:
                    await self.vehicle.disarm()
                except Exception:  # noqa: BLE001 - the refusal below says what matters
                    pass
                raise RuntimeError("arming acknowledged but the vehicle's heartbeat did not say "
                                   f"armed within {ARM_CONFIRM_S:g} s: not taking off")
            await st.clock.sleep(1.0 / st.cfg.rate_hz)

    def _on_stream_stop(self, reason: str) -> None:
        if self.phase == "flying":
            self.stream_fault = reason
            self.station.event(self.name, "warning", f"setpoint stream stopped: {reason}")

    async def close_stream(self) -> None:
        s, self.stream = self.stream, None
        if s is not None:
            try:
                await s.__aexit__(None, None, None)
            except Exception as exc:  # noqa: BLE001
                self.station.event(self.name, "warning", f"closing the stream: {exc}")

    async def land(self) -> str:
        """LAND now (the supervisor's landings, a drone not in control)."""
        self.phase = "landing"
        await self.close_stream()
        await self.vehicle.land()
        self.spec, self.transition, self.legs = None, None, ()
        return "landing"

    def land_gently(self, t: float, world: WorldState) -> str | None:
        """The operator's ``land``: flown down by the navigator to ``[arena] min_height``
        where the drone is, giving way to every actor on the way (the hold's barriers),
        then the autopilot's LAND. The autopilot's LAND gives way to no one: a walker
        walked into a drone landing from 1.6 m (random scenes, 0.60-0.88 m from an eye);
        from min_height (0.5 m) an eye at 1.6 m is 1.1 m above the drone, beyond any
        safety radius. None when the drone is not flying under the station's control
        (then LAND at once)."""
        if self.phase != "flying" or self.stream is None or self.estimator is None or self.descending:
            return None
        est = self.estimator.state()
        floor = self.station.config.arena.min_height
        if est.position[2] <= floor + DESCENT_DONE_M:
            return None
        self.hold_at = self._descent = hover_setpoint(t, (est.position[0], est.position[1], floor), est.course)
        # the shot is over (the programme and the crew see no shot; the last one stays said)
        self.spec, self.transition, self.spec_asked, self.legs = None, None, None, ()
        asyncio.get_running_loop().create_task(self._descend_then_land())
        return f"landing: down to {floor:.2f} m first, giving way, then LAND"

    @property
    def descending(self) -> bool:
        """Whether the operator's land is flying its descent: its hold point is still the
        one flown (any shot, ``hold`` or ``takeoff`` replaces it, and ends the descent)."""
        return (self.phase == "flying" and self._descent is not None and self.hold_at is self._descent
                and self.transition is None)

    async def _descend_then_land(self) -> None:
        """Waits for the navigator's descent (:meth:`land_gently`) to reach the floor of
        the flight volume, at most DESCENT_TIMEOUT_S, then LAND (said when it timed out)."""
        st = self.station
        assert self._descent is not None
        start = self._descent.t
        floor = st.config.arena.min_height
        try:
            while self.descending:
                now = st.clock.now()
                est = self.estimator.state() if self.estimator is not None else None
                if est is not None and est.position[2] <= floor + DESCENT_DONE_M:
                    break
                if now - start > DESCENT_TIMEOUT_S:
                    st.event(self.name, "warning", f"the descent did not reach {floor:.2f} m within "
                                                   f"{DESCENT_TIMEOUT_S:g} s: LAND from here")
                    break
                await st.clock.sleep(1.0 / st.cfg.rate_hz)
            if self.descending:
                await self.land()
        except Exception as exc:  # noqa: BLE001
            st.event(self.name, "error", f"land failed: {exc}")

    def hold(self, t: float, world: WorldState) -> str:
        est = self.estimator.state() if self.estimator is not None else None
        pose = self.drone_pose(world)
        where = est.position if est is not None else (pose.position if pose else None)
        if where is None:
            raise RuntimeError("position unknown")
        course = est.course if est is not None else pose.heading  # type: ignore[union-attr]
        self.hold_at = hover_setpoint(t, where, course)
        self.spec, self.transition, self.sentence, self.spec_asked, self.legs = None, None, "", None, ()
        return f"holding at ({where[0]:.2f}, {where[1]:.2f}, {where[2]:.2f})"

    async def direct(self, sentence: str, t: float, world: WorldState) -> tuple[str, tuple[str, ...]]:
        """Parse and direct ``sentence``; start its transition. Raises on a bad sentence
        (and then nothing changes: the current shot keeps flying). Among other drones the
        crew's search runs off the event loop (:meth:`Runtime.place_crew`): the transition
        then starts from where the drone is when it is done."""
        from groundstation.director import direct_all
        from groundstation.moves import plan_legs, segments_of
        st = self.station
        shot = parse(sentence)
        specs = direct_all(shot, st.config.framing, list(st.actor_names(world)))
        spec = specs[-1]
        pose = self.drone_pose(world)
        if pose is None:
            raise RuntimeError("no fresh mocap of the drone")
        missing = sorted({s.name for sp in specs for s in sp.subjects if s.name not in world.bodies or s.name in world.stale})
        if missing:
            raise RuntimeError(f"no fresh mocap of {', '.join(missing)}")
        legs = segments_of(shot, specs)
        if len(legs) > 1 or legs[0].move is not None:
            # a moving shot (groundstation/moves.py): every leg checked now, the first flown;
            # flown as written (the crew planner does not move a camera move round its family)
            planned = self._planned(t, world, *specs)
            flights = plan_legs(legs, planned, pose, self.camera, t, st.planner_config, st.config.arena,
                                mode=st.interpolation, camera_pitch=self._gimbal_pitch_now(),
                                actors=tuple(st.actor_names(world)),
                                framing=tuple(s.name for s in self.spec.subjects) if self.spec is not None else ())
            self.spec, self.transition, self.hold_at, self.hint = flights[0].spec, flights[0], None, None
            self.legs = legs[1:]
            self.spec_asked, self.sentence = spec, sentence
            notes = tuple(dict.fromkeys(tuple(spec.warnings) + tuple(w for f in flights for w in f.warnings)))
            self.warnings = notes
            return sentence, notes
        planned = self._planned(t, world, spec)
        choice = await st.place_crew(t, world, self, spec, planned)
        if choice is not None and st.clock.now() != t:
            t = st.clock.now()
            world = st.world(t)
            pose = self.drone_pose(world) or pose
            planned = self._planned(t, world, spec)
        flown = choice.spec if choice is not None else spec
        notes = tuple(spec.warnings) + ((choice.message,) if choice is not None and choice.message else ())
        self._fly(flown, t, world, pose, planned)
        self.legs = ()
        self.spec_asked, self.sentence = spec, sentence
        self.warnings = notes
        return sentence, notes

    def fly_trajectory(self, name: str, traj: Any, t: float, world: WorldState) -> tuple[str, tuple[str, ...]]:
        """Fly a predefined trajectory (groundstation/trajectory.py): its keyframes' clock from
        now, the drone joining them from where it is, each re-solved on the actors, the last
        one held. Raises (the current shot flies on) when a subject has no fresh mocap."""
        from groundstation.trajectory import base_spec, plan_flight
        st = self.station
        pose = self.drone_pose(world)
        if pose is None:
            raise RuntimeError("no fresh mocap of the drone")
        spec = base_spec(traj)
        tr = plan_flight(traj, self._planned(t, world, spec), pose, self.camera, t, st.planner_config, st.config.arena,
                         camera_pitch=self._gimbal_pitch_now(), actors=tuple(st.actor_names(world)))
        self.spec, self.transition, self.hold_at, self.hint, self.legs = tr.spec, tr, None, None, ()
        self.spec_asked, self.sentence = tr.spec, f"traj fly {name}"
        self.warnings = tr.warnings
        joins = f", joining them over {tr.approach_s:.1f} s" if tr.approach_s > 0 else ""
        return f"flying {name}: {traj.duration:g} s of keyframes{joins}", tr.warnings

    def _fly(self, spec: ShotSpec, t: float, world: WorldState, pose: Pose, planned: WorldState) -> None:
        """Plan the transition from where the drone is to ``spec`` and fly it."""
        from groundstation.planner import plan_transition
        st = self.station
        tr = plan_transition(spec, planned, pose, self.camera, t, st.planner_config, st.config.arena,
                             mode=st.interpolation, actors=st.actor_names(world),
                             camera_pitch=self._gimbal_pitch_now())
        self.spec, self.transition = spec, tr
        self.hold_at = None
        st.event(self.name, "info", f"the transition: {tr.length:.1f} m in {tr.tf - tr.t0:.1f} s")

    def in_command(self) -> bool:
        """Whether this station flies the drone now: in the air, streaming, the link up, the
        supervisor letting it fly (a drone whose link or mocap failed is the autopilot's or
        the supervisor's: the crew plans round it, never for it)."""
        status = getattr(self.vehicle, "status", None)
        return (self.phase == "flying" and self.stream is not None and self.stream_fault is None
                and bool(getattr(status, "link_ok", False)) and not self._landing
                and self.safety_label in ("ok", ""))

    def refly(self, t: float, world: WorldState, spec: ShotSpec, why: str, message: str, free: bool) -> None:
        """Fly another member of the sentence's family (the crew planner moved this drone)."""
        pose = self.drone_pose(world)
        tr = self.transition
        if pose is None or self.spec_asked is None or self.legs or (tr is not None and (tr.move or tr.trajectory)):
            return  # a camera move, a trajectory, is flown as written
        self._fly(spec, t, world, pose, self._planned(t, world, self.spec_asked))
        self.warnings = tuple(self.spec_asked.warnings) + ((message,) if message else ())
        said = message or "back to the sentence's own placement"
        self.station.event(self.name, "info" if free else "warning", f"re-planned ({why}): {said}")

    # -- the tick -----------------------------------------------------------------

    def tick(self, t: float, world: WorldState) -> None:
        """One control period at station time ``t`` (s): supervise, plan, navigate, control, send."""
        st = self.station
        prof = self.profile
        if prof is not None:
            t0 = time.perf_counter_ns()
        pose = self.drone_pose(world)
        status = self.vehicle.status
        decision = st.supervise(self, t, world, pose, status)
        if prof is not None:
            t0 = _lap(prof, "supervisor", t0)
        command = setpoint = goal = None
        if self.phase == "flying" and decision == "land":
            if not self._landing:
                self._landing = True
                asyncio.get_running_loop().create_task(self._safe_land())
        elif self.phase == "flying" and decision == "stop-streaming":
            if self.stream is not None:
                asyncio.get_running_loop().create_task(self.close_stream())
        elif self.phase == "flying" and self.stream is not None and self.stream_fault is None:
            if self.estimator is None and pose is not None:
                self.estimator = StateEstimator(self.control_config, pose)
            if decision == "fly" and self.estimator is not None:
                try:
                    seen = self.pose_filter(t, pose) if self.pose_filter is not None else pose
                    if self.program is not None and pose is not None:
                        self.estimator.step(t, self.last_command, seen)
                        command = self.program(t, pose, world.velocities.get(self.cfg.body, (0.0, 0.0, 0.0)))
                    else:
                        if self.spec_asked is not None and len(st.drone_loops) + len(st.crew.states) > 1:
                            st.watch_crew(t, world)
                        setpoint, accel, goal = self._navigate(t, world)
                        self._zoom_lens(t, goal)
                        if prof is not None:
                            t0 = time.perf_counter_ns()  # _navigate timed its own phases
                        est = self.estimator.step(t, self.last_command, seen)
                        if goal is not None:
                            # the aim from where the drone is (and will be when the command
                            # acts), not from its setpoint (issue 14)
                            from groundstation.navigator import course_from
                            ahead = self.control_config.dt
                            here = tuple(est.position[i] + est.velocity[i] * ahead for i in range(3))
                            setpoint = replace(setpoint, course=course_from(goal, here, world))
                        command = self.controller.command(t, est, setpoint, accel)
                    self.failure = None
                except Exception as exc:  # noqa: BLE001 - the supervisor holds, then lands
                    self.failure = f"{type(exc).__name__}: {exc}"
                    command = setpoint = goal = None
            if decision != "fly":
                # the supervisor flies this tick, not the navigator: its reference starts
                # again from the drone's estimate when flying resumes
                self.nav_state = None
            if command is None and decision == "brake" and pose is not None:
                command = self._brake_command(t, world, pose)
                if self.estimator is not None:
                    self.estimator.step(t, command, pose)
            if command is None:  # hold: level, zero climb (never a repeated stale setpoint)
                command = AttitudeCommand(t, 0.0, 0.0, 0.0, 0.0, self._hover_thrust())
                if self.estimator is not None:
                    self.estimator.step(t, command, pose)
            command = self._with_yaw(command)
            if prof is not None:
                t0 = _lap(prof, "estimator_controller", t0)
            try:
                self.stream.send(self._wall_stamped(command))
            except Exception as exc:  # noqa: BLE001 - StreamStopped: the driver holds
                if self.stream_fault is None:
                    self.stream_fault = str(exc)
                command = None
            if prof is not None:
                t0 = _lap(prof, "encode_send", t0)
            self.last_command = command
            self._learn_response(command, pose)
            if setpoint is not None:
                self.last_setpoint = setpoint
            if goal is not None:
                self.last_goal = goal
        elif self.phase == "arming" and self.stream is not None and self.stream_fault is None:
            command = AttitudeCommand(t, 0.0, 0.0, 0.0, 0.0, 0.0 if self.control_config.thrust_mode else None)
            try:
                self.stream.send(self._wall_stamped(self._with_yaw(command)))
            except Exception as exc:  # noqa: BLE001
                self.stream_fault = str(exc)
        elif self.phase == "flying" and self.stream_fault is not None and decision == "fly" \
                and status.link_ok and not self._restarting:
            self._restarting = True
            asyncio.get_running_loop().create_task(self._restart_stream())
        elif self.phase == "landing" and not status.armed and getattr(status, "landed_disarmed", True):
            # only a heartbeat newer than the land command says so (a 1 Hz heartbeat from
            # before the arm still says "disarmed")
            self.phase = "ground"
            self.estimator, self.nav_state, self.last_command = None, None, None
            st.event(self.name, "info", "landed and disarmed")
        if st.programme.auto:
            st.edit(t, world)
        if prof is not None:
            t0 = time.perf_counter_ns()
        self._publish(t, world, pose, status, setpoint, goal, command)
        if prof is not None:
            _lap(prof, "publish", t0)

    async def _restart_stream(self) -> None:
        """After the driver stopped the stream (a stall: it is holding), open a new one and
        fly on from the present estimate; the autopilot held level meanwhile."""
        st = self.station
        try:
            fault = self.stream_fault
            await self.close_stream()
            await st.clock.sleep(3.0 / st.cfg.rate_hz)
            if self.phase != "flying":
                return
            self.stream = self.vehicle.attitude_stream(st.cfg.rate_hz * st.clock.speed, slack=st.stream_slack,
                                                       on_stop=self._on_stream_stop)
            await self.stream.__aenter__()
            self.stream_fault = None
            self.last_command = None
            if self.vehicle.dialect.name == "px4":
                # PX4's hold was AUTO.LOITER: back to OFFBOARD once setpoints flow again
                await self.vehicle.set_mode("OFFBOARD")
            self.in_control_since = st.clock.now()
            st.event(self.name, "warning", f"setpoint stream resumed after: {fault}")
        except Exception as exc:  # noqa: BLE001
            st.event(self.name, "error", f"could not resume the setpoint stream: {exc}: landing")
            await self._safe_land()
        finally:
            self._restarting = False

    def _new_response(self) -> Any:
        """A fresh plant-response map (groundstation/control/response.py): commands paired
        with the tilt they produce one tilt lag later."""
        from groundstation.control.response import ResponseMap
        c = self.control_config
        return ResponseMap(c.dt, c.tau_tilt)

    def _learn_response(self, command: AttitudeCommand | None, pose: Pose | None) -> None:
        """Feed the response map this tick's commanded world tilt acceleration (the tilt
        about the yaw sent) and the one the mocap attitude shows."""
        from groundstation.control.estimator import tilt_acceleration
        from groundstation.control.models import body_accel_from_attitude
        g = self.control_config.g
        if command is None or command.yaw is None:
            u = (0.0, 0.0)
        else:
            fwd, left = body_accel_from_attitude(command.roll, command.pitch, g)
            c, s_ = math.cos(command.yaw), math.sin(command.yaw)
            u = (c * fwd - s_ * left, s_ * fwd + c * left)
        self.response.update(u, tilt_acceleration(pose.orientation, g) if pose is not None else None)

    def _brake_command(self, t: float, world: WorldState, pose: Pose) -> AttitudeCommand:
        """The supervisor's brake (safety.brake_attitude): a deceleration against the
        drone's tracked velocity, the tilt meant about the drone's measured heading, which
        is also the yaw sent (no turn while braking: the yaw loop may be what diverged);
        zero climb (or the hover thrust over the tilt's cosine); level once it stands.
        Not a dead stop in a walker's path: it slows to the least motion the navigator's
        barriers allow (navigator.give_way), so an actor, a drone or a wall closing in
        is given way to while braking."""
        from groundstation.navigator import barriers, give_way
        from groundstation.safety import brake_attitude
        st = self.station
        v = world.velocities.get(self.cfg.body, (0.0, 0.0, 0.0))
        cfg = st.navigator_config
        found = barriers(pose.position, world, st.actor_names(world), st.actor_radius, st.config.arena, cfg,
                         self.control_config.dt, None, st.other_drones(self.name, world, t))
        target = give_way(found, cfg.escape_speed)
        self.brake_target = target
        heading = pose.heading
        roll, pitch = brake_attitude(v, heading, st.safety_config, self.control_config.g,
                                     through=self.response.inverse, target=target)
        thrust = self._hover_thrust()
        if thrust is not None:
            thrust = min(1.0, thrust / max(0.5, math.cos(roll) * math.cos(pitch)))
        return AttitudeCommand(t, roll, pitch, 0.0, 0.0, thrust, heading)

    def _hover_thrust(self) -> float | None:
        if not self.control_config.thrust_mode:
            return None
        loop = getattr(self.controller, "thrust_loop", None)
        return loop.hover.value if loop is not None else self.control_config.hover_thrust

    async def _safe_land(self) -> None:
        try:
            if self.phase == "flying":
                await self.land()
        except Exception as exc:  # noqa: BLE001
            self.station.event(self.name, "error", f"land failed: {exc}")
        finally:
            self._landing = False

    def _with_yaw(self, cmd: AttitudeCommand) -> AttitudeCommand:
        """The command with an absolute yaw: the controller's aim, else (a hold, the idle
        stream while arming) the last yaw sent, or the vehicle's own at the start. Never
        integrated from a rate: an integrated target drifts from the real yaw."""
        if cmd.yaw is not None:
            self.yaw_target = frames.wrap_pi(cmd.yaw)
            return cmd
        if self.yaw_target is None:
            self.yaw_target = self.vehicle.yaw or 0.0
        return replace(cmd, yaw=self.yaw_target, yaw_rate=0.0)

    def _wall_stamped(self, cmd: AttitudeCommand) -> AttitudeCommand:
        """The driver checks staleness on its own (wall, monotonic) clock."""
        return replace(cmd, t=self.vehicle.transport.clock())

    def _navigate(self, t: float, world: WorldState) -> tuple[NavSetpoint, Vec3, Any]:
        st = self.station
        if self.reference is not None:
            sp, accel = self.reference(t)
            self.progress = None
            return replace(sp, t=t), accel, None
        from groundstation.navigator import hold, initial_state, navigate
        if self.nav_state is None:
            est = self.estimator.state()
            self.nav_state = initial_state(est.position, est.velocity, t)
        if self.transition is None:
            # a hold (or the take-off climb) is flown by the navigator too: its barriers
            # keep the drone out of a walker's way and inside the flight volume
            if self.hold_at is None:
                est = self.estimator.state()
                self.hold_at = hover_setpoint(t, est.position, est.course)
            self.progress = None
            nav = hold(self.nav_state, self.hold_at.position, self.hold_at.course, world, t, st.navigator_config,
                       st.config.arena, st.actor_radius, actors=st.actor_names(world),
                       drones=st.other_drones(self.name, world, t))
            self.nav_state = nav.state
            self._say_navigator(t, nav.warnings)
            return nav.setpoint, nav.accel, None
        from groundstation.planner import goal_at
        from groundstation.navigator import walking_reserve
        prof = self.profile
        if prof is not None:
            t0 = time.perf_counter_ns()
        walking = walking_reserve(world, st.actor_names(world), st.navigator_config)
        # the room's search (2-6 ms) at most every search_period s
        search = t - self._searched >= st.planner_config.search_period
        if search:
            self._searched = t
        out = goal_at(self.transition, self._planned(t, world, self.transition.spec), t, self.camera,
                      st.planner_config, st.config.arena, hint=self.hint, walking=walking, search=search)
        if prof is not None:
            t0 = _lap(prof, "planner", t0)
        self.hint = getattr(out, "placement", None)
        self.progress = out.progress
        if out.warnings:
            self.warnings = tuple(out.warnings)
        if self.legs and out.progress >= 1.0:
            self._next_leg(t, world)
        nav = navigate(self.nav_state, out.goal, world, t, st.navigator_config, st.config.arena, st.actor_radius,
                       actors=st.actor_names(world), drones=st.other_drones(self.name, world, t))
        if prof is not None:
            _lap(prof, "navigator", t0)
        self.nav_state = nav.state
        self._say_navigator(t, nav.warnings)
        return nav.setpoint, nav.accel, out.goal

    def _say_navigator(self, t: float, warnings: tuple[str, ...]) -> None:
        """The navigator's warnings as the drone's events: "cannot keep clear of 'A'" comes
        the tick its barrier cannot be met, before the radius is crossed (an actor setting
        off at the drone faster than the navigator plans for). Each said once, and again
        only after it was gone for NAV_WARNING_QUIET s."""
        said = self._nav_said
        for w in warnings:
            if t - said.get(w, -math.inf) > NAV_WARNING_QUIET:
                self.station.event(self.name, "warning", w)
            said[w] = t
        if len(said) > 32:
            for w in [w for w, at in said.items() if t - at > NAV_WARNING_QUIET]:
                del said[w]

    def _zoom_lens(self, t: float, goal: Any) -> None:
        """A zoom move's lens (goal.framing.zoom): the camera's field of view from now on,
        every framing computation and the preview with it, and the vehicle's camera asked
        (MAV_CMD_SET_CAMERA_ZOOM) when it changed by 1 % or every 0.2 s; a vehicle that
        cannot is said once (the framing is then judged with the zoom asked)."""
        zoom = getattr(getattr(goal, "framing", None), "zoom", None)
        if zoom is None or self.camera.zoom_max <= 1.0:
            return
        if abs(zoom - self.camera.zoom) > 1e-12:
            self.camera = self.camera.at_zoom(zoom)
        last = self._zoom_sent
        if last is not None and (abs(last[1] / zoom - 1.0) < 0.01 and t - last[0] < 0.2 or last[1] == zoom):
            return
        self._zoom_sent = (t, zoom)
        send = getattr(self.vehicle, "set_zoom", None)
        if send is None or self._zoom_refused:
            return

        async def ask() -> None:
            try:
                await send(zoom, self.camera.zoom_max)
            except Exception as exc:  # noqa: BLE001 - CommandError, a closed link
                if not self._zoom_refused:
                    self._zoom_refused = True
                    self.station.event(self.name, "warning", f"the camera's zoom is not the vehicle's to set ({exc}): "
                                       "the framing is judged with the zoom asked")
        asyncio.get_running_loop().create_task(ask())

    def _next_leg(self, t: float, world: WorldState) -> None:
        """The next leg of a moving shot, from where the last one holds its shot; a move
        the actors' poses no longer allow is refused now, said, and the last composition held."""
        from groundstation.moves import plan_leg, said
        st = self.station
        leg, self.legs = self.legs[0], self.legs[1:]
        prev = self.transition
        pose = self.drone_pose(world)
        try:
            tr = plan_leg(prev, leg, self._planned(t, world, prev.spec, leg.spec), pose, self.camera, t,
                          st.planner_config, st.config.arena, mode=st.interpolation,
                          actors=tuple(st.actor_names(world)))
        except Exception as exc:  # noqa: BLE001 - MoveError, PlannerError: the last composition holds
            self.legs = ()
            words = said(leg.move) if leg.move is not None else "the next composition"
            st.event(self.name, "warning", f"{words}: refused now ({exc}); holding the last composition")
            return
        self.transition, self.spec, self.hint = tr, tr.spec, None
        self.progress = tr.progress(t)
        if tr.warnings:
            self.warnings = tuple(tr.warnings)
        st.event(self.name, "info", f"{tr.move_said or 'on'} to {tr.spec.size.value} on "
                 f"{' and '.join(s.name for s in tr.spec.subjects)} ({tr.tf - tr.t0:.1f} s)")

    def _planned(self, t: float, world: WorldState, spec: ShotSpec, *more: ShotSpec) -> WorldState:
        """The world the planner frames (planner.as_planned): the shot's subjects (and
        ``more`` shots') facing the heading the camera follows (rate-limited, planner.toml
        profile_rate_deg), every actor predicted over the mocap's age, the control period
        and ``lead_s``."""
        from groundstation.planner import as_planned, follow_heading
        cfg = self.station.planner_config
        heads = {}
        # where the camera is (its goal, else the drone): a profile turns it round the subject
        here = self.last_goal.position if self.last_goal is not None else \
            (self.estimator.state().position if self.estimator is not None else None)
        for s in {x.name: x for sp in (spec, *more) for x in sp.subjects}.values():
            pose = world.bodies.get(s.name)
            if pose is not None:
                far = None if here is None else math.hypot(here[0] - pose.position[0], here[1] - pose.position[1])
                self.followed[s.name] = follow_heading(self.followed.get(s.name), t, pose.heading, cfg, far)
                heads[s.name] = self.followed[s.name].heading
        return as_planned(world, heads, cfg.lead_s + self.control_config.dt)

    def _planned_view(self, t: float, world: WorldState, spec: ShotSpec) -> WorldState:
        """The world as this drone's planner frames it (:meth:`_planned`), read without
        advancing its followed headings (another drone's planning asks)."""
        from groundstation.planner import as_planned
        heads = {s.name: self.followed[s.name].heading for s in spec.subjects if s.name in self.followed}
        return as_planned(world, heads, self.station.planner_config.lead_s + self.control_config.dt)

    def _gimbal_pitch_now(self) -> float | None:
        """The camera's pitch a new transition starts from: the gimbal's report, else what
        it was asked, else the last goal's (a fixed mount has its own)."""
        g = getattr(self.vehicle.status, "gimbal", None) if not self.camera.mount.is_fixed else None
        if g is not None:
            return g.pitch
        if self.gimbal_command is not None:
            return self.gimbal_command[0]
        return self.last_goal.camera_pitch if self.last_goal is not None else None

    def _point_gimbal(self, t: float, pose: Pose, want: Orientation | None, goal: Any) -> None:
        """Aim the gimbal at ``want``, the :func:`look_at` of the shot's subjects from where the
        drone and the subjects are now (not the goal's pitch: the drone is rarely exactly at
        its goal; not a tick ahead: a gimbal turns within the tick, and a lead of one tick
        made paper-2's 3-axis framing 0.004 -> 0.012): the pitch
        within the mount's range and, with a yaw axis, the yaw offset from the body's
        heading within its limit (it takes out the autopilot's yaw lag). Streamed
        (Vehicle.point_gimbal) while flying, when it changes by 0.05 deg or every 0.2 s."""
        mount = self.camera.mount
        if want is None:
            pitch = goal.camera_pitch if goal is not None else mount.clamp_pitch(0.0)
            yaw = 0.0
        else:
            pitch = mount.clamp_pitch(want.pitch)
            yaw = 0.0
            if "yaw" in mount.axes:
                yaw = max(-mount.yaw_limit, min(mount.yaw_limit, frames.wrap_pi(want.yaw - pose.heading)))
        self.gimbal_command = (pitch, yaw)
        send = getattr(self.vehicle, "point_gimbal", None)
        if send is None or self.phase != "flying":
            return
        last = self._gimbal_sent
        if last is not None and t - last[0] < 0.2 and abs(last[1] - pitch) < math.radians(0.05) \
                and abs(last[2] - yaw) < math.radians(0.05):
            return
        try:
            send(pitch, yaw)
            self._gimbal_sent = (t, pitch, yaw)
        except Exception as exc:  # noqa: BLE001 - a closed link: the supervisor sees it
            log.debug("gimbal setpoint not sent: %s", exc)

    def _camera_now(self, pose: Pose, status: Any, goal: Any) -> tuple[Vec3, Orientation]:
        """Where the camera is and looks now, as mounted: a fixed camera with the body;
        a gimbal by its own report (GIMBAL_DEVICE_ATTITUDE_STATUS, at most 0.3 s old),
        else by what it was last asked (``gimbal_reported`` says which)."""
        if self.camera.mount.is_fixed:
            return camera_pose(pose, self.camera)
        g = getattr(status, "gimbal", None)
        if g is not None and status.t - g.t <= 0.3:
            self.gimbal_reported = True
            yaw = pose.heading + g.yaw if g.yaw_in_vehicle_frame else g.yaw
            return camera_pose(pose, self.camera, g.pitch, yaw)
        self.gimbal_reported = False
        if self.gimbal_command is not None:
            pitch, yaw = self.gimbal_command
            return camera_pose(pose, self.camera, pitch, pose.heading + yaw)
        return camera_pose(pose, self.camera, goal.camera_pitch if goal is not None else None)

    def _publish(self, t: float, world: WorldState, pose: Pose | None, status: Any, setpoint: NavSetpoint | None,
                 goal: Any, command: AttitudeCommand | None) -> None:
        st = self.station
        err, inside, screen, targets, aim_err, plan_err = None, None, {}, {}, None, None
        goal_now = goal if goal is not None else self.last_goal
        if self.spec is not None and pose is not None:
            # where the shot wants each subject now: the transition's blend, else the shot
            point = getattr(goal_now, "framing", None)
            if point is not None and hasattr(point, "screen_of"):
                targets = {n: tuple(point.screen_of(n)) for n in point.subjects}
            else:
                targets = {s.name: tuple(s.screen) for s in self.spec.subjects}
            # once: gimbal and aim error (none without subjects: a world-space trajectory's own pitch)
            want = look_at(self.camera, pose.position, world.bodies, targets) if targets else None
            if not self.camera.mount.is_fixed:
                self._point_gimbal(t, pose, want, goal_now)
            position, orientation = self._camera_now(pose, status, goal_now)
            self.camera_seen = orientation
            err, inside, screen = framing_of(self.camera, position, orientation, world.bodies, targets)
            aim_err = None if want is None else axis_angle_deg(want, orientation)
            if goal_now is not None:
                plan_err = framing_of(self.camera, goal_now.position, Orientation(goal_now.yaw, goal_now.camera_pitch),
                                      world.bodies, targets)[0]
        sp = self.last_setpoint
        dist = math.dist(pose.position, sp.position) if (pose is not None and sp is not None) else None
        yaw = pitch = roll = None
        if status.attitude is not None:
            roll, pitch, yaw = _euler_enu(status.attitude)
        lateness = self.stats.lateness[-1] if self.stats.lateness else 0.0
        tel = Telemetry(
            t=t, drone=self.name, mode=status.mode, armed=status.armed, link_ok=status.link_ok,
            mocap_ok=pose is not None, battery=status.battery,
            position=pose.position if pose else None, velocity=world.velocities.get(self.cfg.body),
            yaw=yaw, pitch=pitch, roll=roll, setpoint=sp.position if sp else None,
            goal=goal.position if goal is not None else None, distance_to_setpoint=dist,
            framing_error=err, in_frame=inside, aim_error_deg=aim_err, plan_framing_error=plan_err, screen=screen,
            target_screen=targets, shot=self.sentence,
            shot_progress=self.progress, safety=self.safety_label, deadline_misses=self.stats.deadline_misses,
            jitter_ms=lateness * 1000.0, camera=self.camera_name, recording=self.recording,
            warnings=self.warnings, mavlink_dropped=self._mavlink_dropped(t),
            natnet_rejected=getattr(st, "natnet_rejected", dict)())
        self.telemetry = tel
        st.on_tick(self, tel, world, pose, setpoint, goal, command)

    def _mavlink_dropped(self, t: float) -> dict[str, int]:
        """The vehicle link's drops by reason, for the telemetry; into the flight log when
        they changed (at most once a second, so a flood is a few lines, not one per
        packet), with every new impostor source the link reported."""
        counters = getattr(self.vehicle, "link_counters", None)
        if not counters:
            return {}
        dropped = dict(counters["dropped"])
        if not hasattr(self, "_mav_logged"):
            self._mav_logged, self._mav_log_t, self._mav_impostors = {}, -math.inf, 0
        count = getattr(self.vehicle, "impostor_count", 0)
        new, self._mav_impostors = count - self._mav_impostors, count
        if new > 0:
            for message in self.vehicle.impostors[-new:]:
                self.station.event(self.name, "warning", message)
        if dropped != self._mav_logged and t - self._mav_log_t >= 1.0:
            self._mav_logged, self._mav_log_t = dropped, t
            self.station.event(self.name, "info", "MAVLink dropped: " + ", ".join(
                f"{k} {v}" for k, v in sorted(dropped.items())) + f" ({counters['received']} received)")
        return dropped


def _lap(prof: dict[str, int], key: str, t0: int) -> int:
    """The timing hook's step: the nanoseconds since ``t0`` added under ``key``; now."""
    t1 = time.perf_counter_ns()
    prof[key] = prof.get(key, 0) + t1 - t0
    return t1


def _euler_enu(q: tuple[float, float, float, float]) -> tuple[float, float, float]:
    """Roll, pitch (nose up +), yaw (CCW from +x) of q_ENU<-FLU, rad."""
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, -pitch, yaw


# --------------------------------------------------------------------------- the station


class Runtime:
    """The ground station: drones, mocap, the tick tasks, commands, telemetry, the log.

    Implements :class:`groundstation.telemetry.Station` for the prompt, zenoh and the UI."""

    def __init__(self, cfg: StationConfig, config: Config, clock: Clock, *, config_dir: str | None = None,
                 log_path: str | Path | None = None, interpolation: str = "framing",
                 stream_slack: float = 4.0, meta: Mapping[str, Any] | None = None) -> None:
        from groundstation.navigator import load_navigator_config
        from groundstation.planner import load_planner_config
        from groundstation.safety import SafetyConfig, load_safety_config
        self.cfg = cfg
        self.config = config
        self.clock = clock
        self.config_dir = config_dir
        self.control_config: ControlConfig = load_control_config(config_dir)
        self.planner_config = load_planner_config(config_dir)
        self.navigator_config = load_navigator_config(config_dir)
        self.crew_config = load_crew_config(config_dir)
        self._crew_watched = -math.inf  # station s: the crew's placements last looked at
        self._crew_backoff = self.crew_config.replan_period_s  # s until the next look
        self._crew_stuck: tuple = ()  # the drones (and shots) the last look could not place better
        self._cast_to = ""  # the drone an any: line went to (its reply's drone)
        self.editor_config = load_editor_config(config_dir)
        #: the programme: the drone on air, the cuts (groundstation/editor.py)
        self.programme = Programme()
        #: predefined camera trajectories by name (``traj load NAME FILE``)
        self.trajectories: dict[str, Any] = {}
        self._edited_at = -math.inf  # station s: the automatic editor last looked
        self._overdue_said = -math.inf  # the on-air shot (its since) said to be overdue
        self.log_path = Path(log_path) if log_path else None
        self.safety_config: SafetyConfig = load_safety_config(config_dir)
        self.actor_radius = config.arena.actor_radius
        self.interpolation = interpolation
        self.stream_slack = stream_slack
        self.tracker = Tracker(load_tracker_config(config_dir))
        self.drone_loops: dict[str, DroneLoop] = {}
        self._selected = ""
        self.events: list[tuple[float, str | None, str, str]] = []
        self.listeners: list[Callable[[Telemetry], None]] = []
        self.event_listeners: list[Callable[[float, str | None, str, str], None]] = []
        self.flightlog = FlightLog(log_path, meta or {}, t=clock.now()) if log_path else None
        self.tasks: list[asyncio.Task] = []
        self.mocap_frames = 0
        #: station time (s) the newest mocap frame was fed at; the ticks waiting for it
        self.mocap_fed_at = -math.inf
        self._frame_waiters: list[asyncio.Future] = []
        self._tick_cost = 0.0  # s (station time), a drone tick's duration, averaged
        self._mocap_period = 0.0  # s (station time) between mocap frames, averaged
        #: an optional timing hook (benchmarks/bench_station.py): when a dict, the tracker's
        #: nanoseconds are added under "tracker_update" (feed) and "tracker_state" (the
        #: WorldState of each tick); None (the default): not timed
        self.profile: dict[str, int] | None = None
        self.natnet: Any = None  # the NatNet client run_mocap reads (its counters: status, UI, flight log)
        self.vehicle_pose: set[str] = set()  # drones whose pose comes from their autopilot
        self._stopping = False
        self._zenoh: Any = None
        self._bridges: list[Any] = []
        #: the other station processes' drones, heard over zenoh (groundstation/crew.py)
        self.crew = CrewBoard()
        self.crew_link: Any = None
        #: this process's name among the crew's stations (fly --station-name)
        self.station_name = "station"
        #: station.toml's drones: name -> mocap body (the config never changes in flight)
        self._drone_bodies = {d.name: d.body for d in cfg.drones}

    # -- Station ------------------------------------------------------------------

    @property
    def drones(self) -> Sequence[str]:
        return list(self.drone_loops)

    @property
    def actors(self) -> Sequence[str]:
        return list(self.actor_names(self.world(self.clock.now())))

    @property
    def selected(self) -> str:
        return self._selected

    def telemetry(self, drone: str) -> Telemetry | None:
        loop = self.drone_loops.get(drone)
        return loop.telemetry if loop else None

    def actor_names(self, world: WorldState) -> list[str]:
        """The actors: station.toml's list, else every body that is no drone's (of this
        process, of station.toml, or heard from another station's crew)."""
        if self.cfg.actors:
            return list(self.cfg.actors)
        bodies = {d.cfg.body for d in self.drone_loops.values()} | set(self._drone_bodies.values())
        if self.crew.states:
            bodies |= self.crew.bodies()
        return sorted(n for n in world.bodies if n not in bodies)

    def other_drones(self, me: str, world: WorldState, t: float) -> dict[str, tuple[Vec3, Vec3]]:
        """Every drone but ``me`` as the navigator keeps ``min_separation`` from it: name ->
        (position m, velocity m/s): this process's drones where the mocap (or their
        estimator) has them, moving at their navigator's planned velocity; every other
        drone of station.toml or of the crew (another station's) as
        groundstation/crew.py :func:`~groundstation.crew.others` has it."""
        own: dict[str, tuple[Vec3, Vec3]] = {}
        for name, d in self.drone_loops.items():
            if name == me:
                continue
            pose = world.bodies.get(d.cfg.body)
            if pose is None:
                if d.estimator is None:
                    continue
                est = d.estimator.state()
                own[name] = (est.position, est.velocity)
                continue
            v = d.nav_state.velocity if d.nav_state is not None else world.velocities.get(d.cfg.body, (0.0, 0.0, 0.0))
            own[name] = (pose.position, v)
        known = {n: b for n, b in self._drone_bodies.items() if n not in self.drone_loops}
        known.update({n: s.body for n, (_, s) in self.crew.states.items() if n not in self.drone_loops})
        if not known:
            return own
        wanted = set(known.values())
        bodies = {b: (p.position, world.velocities.get(b, (0.0, 0.0, 0.0))) for b, p in world.bodies.items()
                  if b in wanted and b not in world.stale}
        return others(me, own, bodies, self.crew.fresh(t, exclude=self.drone_loops), known)

    def crew_fixed(self, world: WorldState, t: float, exclude: Collection[str]) -> list[CrewMember]:
        """The drones the crew planner does not move (groundstation/casting.py), each where
        it is: this process's drones in the air but not shooting (hovering, landing: at
        their hold point, else where the mocap or their estimator has them) and another
        station's drones where the crew says they are; none in ``exclude``."""
        out = []
        for name, d in self.drone_loops.items():
            if name in exclude or d.phase == "ground":
                continue
            pose = d.drone_pose(world)
            where = pose.position if pose is not None else (
                d.estimator.state().position if d.estimator is not None else None)
            if d.hold_at is not None and d.phase == "flying":
                where = d.hold_at.position
            if where is not None:
                out.append(CrewMember(name, where))
        if self.drone_loops:
            me = next(iter(self.drone_loops))
            for name, (p, _) in self.other_drones(me, world, t).items():
                if name not in self.drone_loops and name not in exclude:
                    out.append(CrewMember(name, p))
        return out

    def _crew_views(self, t: float, world: WorldState, skip: DroneLoop | None = None) -> dict[str, tuple]:
        """Every drone of this process this station flies on a shot (but ``skip``): name ->
        (its Request for the crew planner, a CrewMember where its shot holds it now, with
        its camera and subjects)."""
        from groundstation.planner import final_placement
        out = {}
        for d in self.drone_loops.values():
            if d is skip or d.spec_asked is None or d.spec is None or not d.in_command() \
                    or d.drone_pose(world) is None:
                continue
            if any(s.name not in world.bodies or s.name in world.stale for s in d.spec_asked.subjects):
                continue
            view = d._planned_view(t, world, d.spec_asked)
            try:
                pl = final_placement(d.spec, view.bodies, d.camera, self.planner_config, self.config.arena,
                                     self.actor_names(world))
            except PlacementError:
                continue
            out[d.name] = (Request(d.name, d.spec_asked, d.camera, view.bodies, d.spec, self._editorial(d, world)),
                           CrewMember(d.name, pl.position, pl.position, pl.orientation, d.camera,
                                      subject_points(d.spec, view.bodies)))
        return out

    async def _plan_crew_off_loop(self, requests: list, fixed: list, world: WorldState) -> dict:
        """:meth:`_plan_crew` in a worker thread (its search takes tens of ms: on the loop
        it held back every drone's setpoints past the stream's watchdog), on the loop
        itself on virtual time (lock-step: a thread would make the run depend on the
        machine's speed)."""
        if getattr(asyncio.get_running_loop(), "virtual_time", False):
            return self._plan_crew(requests, fixed, world)
        actors = self.actor_names(world)
        return await asyncio.to_thread(self._plan_crew, requests, fixed, world, actors)

    async def place_crew(self, t: float, world: WorldState, d: DroneLoop, spec: ShotSpec, planned: WorldState) -> Any:
        """Place ``d``'s new shot among the crew (groundstation/casting.py): first with every
        other drone where it is (its shot's placement, its camera); when no member of the
        family is free, together with this process's drones in its way, which may move
        within their own families to make room (each is re-planned and says so). ``d``'s
        CrewChoice, or None when it flies alone."""
        views = self._crew_views(t, world, skip=d)
        fixed = self.crew_fixed(world, t, set(views) | {d.name})
        if not views and not fixed:
            return None
        mine = Request(d.name, spec, d.camera, planned.bodies, extra=self._editorial(d, world))
        choice = (await self._plan_crew_off_loop([mine], fixed + [m for _, m in views.values()], world))[d.name]
        self._crew_watched = t
        c = choice.conflicts
        # the drone on air is never moved to make room: the programme would show it
        involved = [n for n in views if n in set(c.in_image + c.occluding + c.seen_by + c.blocking + c.too_close)
                    and n != self.programme.on_air]
        if choice.free or not involved:
            return choice
        requests = [mine] + [views[n][0] for n in involved]
        choices = await self._plan_crew_off_loop(
            requests, fixed + [m for n, (_, m) in views.items() if n not in involved], world)
        if self.clock.now() != t:
            t = self.clock.now()
            world = self.world(t)
        for r in requests[1:]:
            other, c = self.drone_loops[r.name], choices[r.name]
            if c.spec != other.spec and other.spec_asked is r.spec:  # still the shot it was planned for
                other.refly(t, world, c.spec, f"making room for {d.name}", c.message, c.free)
        return choices[d.name]

    def _plan_crew(self, requests: list, fixed: list, world: WorldState, actors: Sequence[str] | None = None) -> dict:
        """The crew planner (pure; ``actors`` given when called off the loop)."""
        # the search's cost grows with the drones placed together: fewer members each then
        # (24 for one or two drones, 6 for eight or more)
        limit = max(6, 48 // max(2, len(requests)))
        return plan_crew(requests, fixed, self.crew_config, self.config.arena, self.planner_config,
                         separation=self.navigator_config.min_separation,
                         actors=self.actor_names(world) if actors is None else actors,
                         limit=limit, budget=max(100, 800 // len(requests)))

    def watch_crew(self, t: float, world: WorldState) -> None:
        """Every ``replan_period_s`` (crew.toml) while drones of this process hold shots
        among others: when placements held are no longer free (a drone came into an image,
        or too close, as the actors moved or a drone landed), place the drones in each
        other's way again (the rest where they are), and move those whose member changed,
        only if that leaves fewer of them in the way. A free placement stays: no camera
        wanders back when a drone lands."""
        if t - self._crew_watched < self._crew_backoff:
            return
        self._crew_watched = t
        views = self._crew_views(t, world)
        if not views:
            return
        if any(self.drone_loops[n].progress is not None and self.drone_loops[n].progress < 1.0 for n in views):
            return  # a drone on its way: its transition was planned among the others already
        fixed = self.crew_fixed(world, t, set(views))
        radius = self.crew_config.drone_radius + self.crew_config.image_margin
        bad, illegal, why = [], 0, {}
        for n, (r, m) in views.items():
            if n == self.programme.on_air:
                continue  # the drone on air stays: the others make room
            others = [o for k, (_, o) in views.items() if k != n] + fixed
            unfree = not conflicts(m.eye, m.orientation, m.camera, m.subjects, others, radius,
                                   self.navigator_config.min_separation).free
            # a shot the programme could not cut to (the line, the jump rule) is asked again
            wrong = r.extra is not None and r.extra(r.current or r.spec, m.position) > 0.0
            if unfree or wrong:
                bad.append(n)
                illegal += unfree + wrong
                why[n] = "a drone in the way" if unfree else f"a cut from {self.programme.on_air} on air"
        period = self.crew_config.replan_period_s
        if not bad:
            self._crew_backoff, self._crew_stuck = period, ()
            return
        shots = tuple((n, self.drone_loops[n].sentence) for n in sorted(bad))
        if shots == self._crew_stuck:
            # the same drones on the same shots could not be placed better last time: look
            # again less and less often (up to 8 periods), the search costs a tick
            self._crew_backoff = min(8.0 * period, 2.0 * self._crew_backoff)
        requests = [views[n][0] for n in bad]
        others = fixed + [m for n, (_, m) in views.items() if n not in bad]
        # on the loop, at most once a replan_period_s (backing off while stuck): in a worker
        # thread the search, CPU-bound, held the GIL against the loop's every I/O call (the
        # convoy effect) and four drones in each other's way lost their mocap for 0.15-0.4 s
        # each second (the multi-host test); a direction's one search goes off the loop
        self._replace_crew(t, world, requests, self._plan_crew(requests, others, world), illegal, shots, why)

    def _replace_crew(self, t: float, world: WorldState, requests: list, choices: dict, illegal: int, shots: tuple,
                      why: dict) -> None:
        """Move the drones :meth:`watch_crew` placed again, if that leaves fewer in each
        other's way (or on shots the programme could not cut to) than before, and only those
        still flying the shot they were placed for."""
        after = sum((not c.free) + (r.extra is not None and r.extra(c.spec, c.placement.position) > 0.0)
                    for r, c in ((r, choices[r.name]) for r in requests))
        if after >= illegal:
            self._crew_stuck = shots
            return
        self._crew_backoff, self._crew_stuck = self.crew_config.replan_period_s, ()
        for r in requests:
            d, c = self.drone_loops[r.name], choices[r.name]
            if c.spec != d.spec and d.spec_asked is r.spec and d.in_command():
                d.refly(t, world, c.spec, why[r.name], c.message, c.free)

    # -- the programme (live editing, groundstation/editor.py) -----------------------

    def shot_view(self, d: DroneLoop, world: WorldState) -> ShotView | None:
        """What ``d`` offers the programme now: its shot, where its camera is, the actors,
        whether its subjects are in frame and its framing error (its last telemetry,
        measured through the camera as mounted); None when it shoots nothing."""
        spec = d.spec_asked
        pose = d.drone_pose(world)
        if spec is None or pose is None or not d.in_command():
            return None
        tel = d.telemetry
        actors = {n: eye_point(world.bodies[n]) for n in self.actor_names(world) if n in world.bodies}
        return ShotView(d.name, d.sentence, spec.size, tuple(x.name for x in spec.subjects), pose.position, actors,
                        bool(tel is not None and tel.in_frame),
                        None if tel is None else tel.framing_error, d.progress)

    def _views(self, world: WorldState) -> dict[str, ShotView]:
        out = {}
        for d in self.drone_loops.values():
            v = self.shot_view(d, world)
            if v is not None:
                out[d.name] = v
        return out

    def edit(self, t: float, world: WorldState) -> None:
        """The automatic editor, once per station tick time: cut when
        :func:`groundstation.editor.auto_cut` says so."""
        if t <= self._edited_at:
            return
        self._edited_at = t
        choice = auto_cut(self.programme, t, self._views(world), self.editor_config)
        if choice is not None:
            self.cut(t, choice[0], choice[1])
        elif self.programme.on_air is not None and overdue(self.programme.on_air_for(t), self.editor_config) \
                and self._overdue_said != self.programme.since:
            self._overdue_said = self.programme.since  # once a shot
            self.event(self.programme.on_air, "warning",
                       f"on air {self.programme.on_air_for(t):.0f} s (max_shot_s {self.editor_config.max_shot_s:g}): "
                       "no other drone offers a legal, settled shot to cut to")

    def cut(self, t: float, drone: str, reason: str) -> None:
        """Put ``drone`` on air at ``t`` (editor.BLACK: nothing): the programme, an event,
        the flight log's ``cut``."""
        sentence = self.drone_loops[drone].sentence if drone else ""
        self.programme = self.programme.cut(t, drone, sentence, reason)
        self.event(drone or None, "info", f"on air ({reason})" if drone else f"programme to black ({reason})",
                   log_it=False)
        if self.flightlog is not None:
            self.flightlog.append({"kind": "cut", "t": t, "drone": drone, "sentence": sentence, "reason": reason})

    def _cut_command(self, name: str, t: float, world: WorldState) -> str:
        """``cut to NAME``: the editor's rules say whether; a one-line refusal names the rule."""
        d = self.drone_loops[name]
        if d.phase != "flying":
            raise RuntimeError(f"{name} is not flying ({d.phase})")
        view = self.shot_view(d, world)
        if view is None:
            raise RuntimeError(f"{name} shoots nothing (give it a shot first)" if d.in_command()
                               else f"the station does not fly {name} now (safety {d.safety_label})")
        prog = self.programme
        here = None if prog.on_air is None else self.shot_view(self.drone_loops[prog.on_air], world)
        if prog.on_air is not None and here is None:
            decision = may_cut(None, 0.0, view, self.editor_config)  # the shot on air is gone
        else:
            decision = may_cut(here, prog.on_air_for(t), view, self.editor_config)
        if not decision.ok:
            raise RuntimeError(str(decision))  # "settled rule: D2 is still on its way ..."
        self.cut(t, name, "the director")
        return f"on air: {view.sentence}"

    def _air(self, t: float) -> str:
        p = self.programme
        auto = f"auto {'on' if p.auto else 'off'}, {len(p.cuts)} cut{'s' if len(p.cuts) != 1 else ''}"
        if p.on_air is None:
            return f"nothing on air ({auto})"
        d = self.drone_loops.get(p.on_air)
        shot = d.sentence if d is not None and d.sentence else "no shot"
        return f"on air: {p.on_air} {shot!r} for {p.on_air_for(t):.1f} s ({auto})"

    def _editorial(self, d: DroneLoop, world: WorldState) -> Callable | None:
        """The cost the crew planner adds to a member of ``d``'s shot a cut from the drone on
        air could not go to (the line or jump rule): so the drones off air prepare shots a
        cut may go to. None while nothing (or ``d`` itself) is on air."""
        from groundstation.casting import EDIT_COST
        on = self.programme.on_air
        if on is None or on == d.name or on not in self.drone_loops:
            return None
        here = self.shot_view(self.drone_loops[on], world)
        if here is None:
            return None
        actors = here.actors
        cfg = self.editor_config

        def cost(spec: ShotSpec, position: Vec3) -> float:
            view = ShotView(d.name, "", spec.size, tuple(x.name for x in spec.subjects), position, actors)
            return 0.0 if cut_legal(here, view, cfg).ok else EDIT_COST
        return cost

    def _write_cut_list(self) -> None:
        """``sim`` and ``fly``: the programme's cut list beside the flight log (LOG.otio,
        LOG.edl), when there were cuts; a failure is said, never raised."""
        if self.log_path is None or not self.programme.cuts:
            return
        from groundstation.cutlist import CutListError, clips, timeline, write
        otio_path, edl_path = self.log_path.with_suffix(".otio"), self.log_path.with_suffix(".edl")
        try:
            tl = timeline(self.programme.cuts, self.clock.now(), name=self.log_path.stem)
            write(tl, otio_path, edl_path)
            self.event(None, "info", f"cut list: {len(clips(tl))} clips -> {otio_path}, {edl_path}")
        except (CutListError, OSError, ImportError) as exc:
            self.event(None, "warning", f"cut list not written: {exc}")

    def scene(self) -> Scene:
        t = self.clock.now()
        world = self.world(t)
        actors = {n: eye_point(world.bodies[n]) for n in self.actor_names(world) if n in world.bodies}
        heads = {n: world.bodies[n].heading for n in actors}
        cams, paths = [], {}
        for d in self.drone_loops.values():
            pose = world.bodies.get(d.cfg.body)
            if pose is None:
                continue
            position, o = d._camera_now(pose, d.vehicle.status, d.last_goal)
            cams.append(CameraView(d.name, position, o.yaw, o.pitch, o.roll, d.camera.hfov, d.camera.aspect,
                                   "fixed" if d.camera.mount.is_fixed else "gimbal"))
            path = getattr(d.transition, "path_preview", None)
            if callable(path):
                try:
                    paths[d.name] = path(world, d.camera, self.planner_config, self.config.arena)
                except Exception:  # noqa: BLE001 - a preview is only a drawing
                    pass
        a = self.config.arena
        p = self.programme
        programme = {"on_air": p.on_air, "since": p.since, "auto": p.auto,
                     "cuts": [{"t": c.t, "drone": c.drone, "sentence": c.sentence, "reason": c.reason}
                              for c in p.cuts[-50:]]}
        return Scene(t, tuple(a.size), tuple(getattr(self.navigator_config, "obstacles", ()) or ()),
                     actors, heads, self.actor_radius, tuple(cams), paths, programme)

    async def execute(self, line: str, drone: str | None = None) -> Reply:
        """One operator line: a control word or a PSL sentence (see groundstation/operator.py).

        The reply's message never names its drone: ``Reply.drone`` carries it, and every
        display (the prompt, the remote prompt, the web page) puts it in front once, so a
        message that embedded it read ``D1: D1: landing``. ``drone D2`` replies for D2."""
        from groundstation.operator import Control, OperatorError, parse_line
        text = line.strip()
        target = drone or self._selected
        try:
            cmd = parse_line(text, list(self.drone_loops), target)
        except OperatorError as exc:
            return self._reply(False, str(exc), target, text)
        try:
            message, warnings = await self._run_command(cmd)
        except (PSLError, DirectorError, PlacementError, ConfigError, CastingError, MoveError, TrajectoryError) as exc:
            return self._reply(False, str(exc), getattr(cmd, "drone", target), text)
        except Exception as exc:  # noqa: BLE001 - a refused command is a reply, never a crash
            return self._reply(False, f"{type(exc).__name__}: {exc}" if not isinstance(exc, RuntimeError)
                               else str(exc), getattr(cmd, "drone", target), text)
        who = cmd.args[0] if isinstance(cmd, Control) and cmd.name == "drone" else getattr(cmd, "drone", target)
        if self._cast_to:
            who, self._cast_to = self._cast_to, ""
        return self._reply(True, message, who, text, warnings)

    def _reply(self, ok: bool, message: str, drone: str, line: str, warnings: Sequence[str] = ()) -> Reply:
        r = Reply(ok, message, drone, line, tuple(warnings))
        t = self.clock.now()
        if self.flightlog is not None:
            self.flightlog.append({"kind": "operator", "t": t, "drone": drone, "line": line, "ok": ok,
                                   "reply": message, "warnings": list(warnings)})
        if not ok:
            self.event(drone, "warning", f"refused: {line!r}: {message}", log_it=False)
        return r

    async def _traj(self, cmd: Any, t: float, world: WorldState) -> tuple[str, tuple[str, ...]]:
        """``traj load NAME FILE``, ``traj fly NAME``, ``traj list`` (groundstation/trajectory.py)."""
        from groundstation.trajectory import load_trajectory
        verb, *rest = cmd.args
        if verb == "list":
            if not self.trajectories:
                return "no trajectory loaded (traj load NAME FILE)", ()
            return "; ".join(f"{n}: {len(tr.keyframes)} keyframes, {tr.duration:g} s, {tr.space} space"
                             + (f" on {', '.join(tr.subjects)}" if tr.subjects else "")
                             for n, tr in sorted(self.trajectories.items())), ()
        if verb == "load":
            name, path = rest
            traj = load_trajectory(path, self.config.framing, self.actor_names(world))
            self.trajectories[name] = traj
            return (f"trajectory {name}: {len(traj.keyframes)} keyframes over {traj.duration:g} s in {traj.space} "
                    f"space" + (f" on {', '.join(traj.subjects)}" if traj.subjects else "")), ()
        (name,) = rest
        if name not in self.trajectories:
            raise RuntimeError(f"traj fly: no trajectory {name!r} (loaded: {', '.join(sorted(self.trajectories)) or 'none'}; "
                               "traj load NAME FILE)")
        d = self.drone_loops[cmd.drone]
        if d.phase != "flying":
            raise RuntimeError("not flying: take off first")
        return d.fly_trajectory(name, self.trajectories[name], t, world)

    async def _run_command(self, cmd: Any) -> tuple[str, tuple[str, ...]]:
        from groundstation.operator import Cast, Control, Psl
        t = self.clock.now()
        world = self.world(t)
        if isinstance(cmd, Cast):
            return await self._cast(cmd, t, world)
        if isinstance(cmd, Psl):
            d = self.drone_loops[cmd.drone]
            if d.phase != "flying":
                raise RuntimeError("not flying: take off first")
            return await d.direct(cmd.sentence, t, world)
        assert isinstance(cmd, Control)
        name, args = cmd.name, cmd.args
        if name == "drone":
            self._selected = args[0]
            return "selected", ()
        if name in ("status", "help", "wait", "script"):
            return self._describe(cmd), ()
        if name == "air":
            return self._air(t), ()
        if name == "auto":
            on = args[0] == "on"
            if on and len(self.drone_loops) < 2:
                raise RuntimeError(f"auto on: the editor cuts between two drones or more; this station flies "
                                   f"only {', '.join(self.drone_loops) or 'none'}")
            self.programme = replace(self.programme, auto=on)
            self._edited_at = -math.inf
            self.event(None, "info", f"automatic editor {'on' if on else 'off'}")
            return f"auto {'on' if on else 'off'}: " + self._air(t), ()
        if name == "traj":
            return await self._traj(cmd, t, world)
        if name == "cut":
            message = self._cut_command(args[0], t, world)
            self._cast_to = args[0]  # the reply is the drone put on air's
            return message, ()
        d = self.drone_loops[cmd.drone]
        if name == "arm":
            await d.vehicle.set_mode("GUIDED_NOGPS" if d.vehicle.dialect.name == "ardupilot" else "POSCTL")
            await d.vehicle.arm()
            return "armed", ()
        if name == "disarm":
            if d.phase == "flying":
                raise RuntimeError("flying: land first (or kill)")
            await d.vehicle.disarm()
            return "disarmed", ()
        if name == "takeoff":
            from groundstation.safety import SupervisorState, may_take_off
            if d.phase != "flying":
                # a frame late by a hiccup is not a lost body: look again for TAKEOFF_PATIENCE_S
                end = t + TAKEOFF_PATIENCE_S
                while True:
                    reason = may_take_off(d.safety_state or SupervisorState(),
                                          self.safety_inputs(d, t, world, d.vehicle.status), t, self.safety_config,
                                          self.config.arena)
                    if not reason or t >= end:
                        break
                    await self.clock.sleep(1.0 / self.cfg.rate_hz)
                    t = self.clock.now()
                    world = self.world(t)
                if reason:
                    raise RuntimeError(reason)
            height = float(args[0]) if args else self.cfg.takeoff_height
            return await d.takeoff(height), ()
        if name == "land":
            gently = d.land_gently(t, world)
            return (gently if gently is not None else await d.land()), ()
        if name == "hold":
            return d.hold(t, world), ()
        if name == "camera":
            d.camera = self.config.camera(args[0])
            d.camera_name = args[0]
            return f"camera {args[0]}", ()
        if name == "record":
            if args[0] == "start":
                await d.vehicle.start_recording()
                d.recording = True
            else:
                await d.vehicle.stop_recording()
                d.recording = False
            self.event(d.name, "info", f"record {args[0]}")
            return f"recording {'started' if d.recording else 'stopped'}", ()
        if name == "kill":
            if args != ("confirm",):
                raise RuntimeError("kill stops the motors in the air: type 'kill confirm' to do it")
            await d.close_stream()
            await d.vehicle.disarm(force=True)
            d.phase = "ground"
            self.event(d.name, "error", "KILLED: motors stopped by the operator")
            return "motors stopped", ()
        raise RuntimeError(f"{name}: not a runtime command")

    async def _cast(self, cmd: Any, t: float, world: WorldState) -> tuple[str, tuple[str, ...]]:
        """``any:`` / ``cast:``: each sentence to a free drone of this process (flying, no
        shot), least total travel to the shots' placements, a path across another
        camera's line of sight costing more (groundstation/casting.py :func:`assign`);
        then each is directed as if typed for that drone. Every sentence is checked (its
        PSL, its subjects' mocap, a drone for it) before any is flown."""
        free = [d for d in self.drone_loops.values()
                if d.phase == "flying" and d.spec_asked is None and d.drone_pose(world) is not None]
        busy = {d.name: d.sentence for d in self.drone_loops.values() if d.spec_asked is not None}
        if len(free) < len(cmd.sentences):
            why = "; ".join(f"{n} flies {s!r}" for n, s in busy.items()) or "none is flying"
            raise CastingError(f"{cmd.word}: {len(cmd.sentences)} sentence{'s' if len(cmd.sentences) > 1 else ''} "
                               f"for {len(free)} free drone{'s' if len(free) != 1 else ''} "
                               f"({', '.join(d.name for d in free) or 'none'}; {why}): land, hold or name one")
        specs = []
        for i, sentence in enumerate(cmd.sentences, start=1):
            spec = direct(parse(sentence), self.config.framing, list(self.actor_names(world)))
            missing = [s.name for s in spec.subjects if s.name not in world.bodies or s.name in world.stale]
            if missing:
                raise RuntimeError(f"{cmd.word}: sentence {i}: no fresh mocap of {', '.join(missing)}")
            specs.append(spec)
        shooting = [m for _, m in self._crew_views(t, world).values()]
        names = assign(specs, [Candidate(d.name, d.drone_pose(world).position, d.camera) for d in free],
                       world.bodies, shooting, self.crew_config)
        parts, notes = [], []
        for sentence, name in zip(cmd.sentences, names):
            _, warnings = await self.drone_loops[name].direct(sentence, t, world)
            parts.append(f"{name}: {sentence}")
            notes += [f"{name}: {w}" for w in warnings]
            self.event(name, "info", f"{cmd.word}: {sentence!r} given to {name}")
        if len(names) == 1:
            self._cast_to = names[0]
            return f"{cmd.sentences[0]} (the free drone best placed for it)", \
                tuple(w.split(": ", 1)[1] for w in notes)
        return "; ".join(parts), tuple(notes)

    def _describe(self, cmd: Any) -> str:
        tel = self.telemetry(cmd.drone) if getattr(cmd, "drone", None) else None
        if cmd.name == "status" and tel is not None:
            pos = "?" if tel.position is None else "({:.2f}, {:.2f}, {:.2f})".format(*tel.position)
            fe = "-" if tel.framing_error is None else f"{tel.framing_error:.3f}"
            natnet = f"; natnet: {self.natnet.counters.summary()}" if self.natnet is not None else ""
            return (f"{tel.drone}: {tel.mode} {'armed' if tel.armed else 'disarmed'} at {pos}, "
                    f"framing error {fe}, safety {tel.safety}, shot {tel.shot or '-'}{natnet}")
        return cmd.name

    # -- safety -------------------------------------------------------------------

    def safety_inputs(self, d: DroneLoop, t: float, world: WorldState, status: Any) -> Any:
        """What the supervisor is told of drone ``d`` this tick: its mocap, link, battery,
        its tracked velocity, the actors' eye points and velocities, and the setpoint the
        controller was last given (None unless flying one). ``armed`` stays True until the
        vehicle confirmed it is down and disarmed (a heartbeat older than the last arm or
        land command is not believed)."""
        from groundstation.safety import SupervisorInputs
        raw = world.bodies.get(d.cfg.body)
        actors = {n: eye_point(world.bodies[n]) for n in self.actor_names(world) if n in world.bodies}
        sp = d.last_setpoint if d.phase == "flying" else None
        armed = bool(status.armed) or not getattr(status, "landed_disarmed", not status.armed)
        return SupervisorInputs(
            mocap_age=(t - raw.t) if raw is not None else None, pose=raw,
            link_ok=bool(status.link_ok), battery=status.battery, failure=d.failure,
            armed=armed, airborne=d.phase == "flying",
            autopilot=getattr(getattr(d.vehicle, "dialect", None), "name", ""),
            autopilot_params={k: v[0] for k, v in getattr(d.vehicle, "params", {}).items()},
            position=raw.position if raw is not None else None,
            # the braking and divergence rules act through our setpoints: not while the
            # autopilot flies its own hold (a stopped stream, PX4 in AUTO.LOITER) nor in
            # the first second after our stream took over again (its hold's motion is not
            # ours to judge, and a brake it would ignore cannot "fail to slow" the drone)
            velocity=world.velocities.get(d.cfg.body) if self._in_control(d, t) else None, actors=actors,
            actor_velocities={n: world.velocities[n] for n in actors if n in world.velocities},
            setpoint=sp.position if sp is not None else None, course=sp.course if sp is not None else None,
            response_fault=d.response.fault() if d.phase == "flying" else None,
            give_way=d.brake_target if d.safety_action == "brake" else None)

    @staticmethod
    def _in_control(d: DroneLoop, t: float, settle: float = 1.0) -> bool:
        """Our setpoint stream has been flying ``d`` for at least ``settle`` s (station)."""
        return (d.stream_fault is None and not d._restarting and d.in_control_since is not None
                and t - d.in_control_since >= settle)

    def supervise(self, d: DroneLoop, t: float, world: WorldState, pose: Pose | None, status: Any) -> str:
        """The supervisor's decision for this tick: "fly" | "hold" | "brake" | "land" |
        "stop-streaming"."""
        from groundstation.safety import SupervisorState, supervise
        if d.safety_state is None:
            d.safety_state = SupervisorState()
        d.safety_state, decision = supervise(d.safety_state, self.safety_inputs(d, t, world, status), t,
                                             self.safety_config, self.config.arena)
        for ev in decision.events:
            self.event(d.name, ev.level, ev.message)
        if decision.action in ("land", "brake") and decision.action != d.safety_action and d.phase == "flying":
            # the station's own interventions, for the summary (a scene passes only without a landing)
            d.interventions.append((t, decision.action, decision.reason))
        d.safety_action = decision.action
        d.safety_label = decision.state
        return decision.action

    # -- events, telemetry, log -----------------------------------------------------

    def event(self, drone: str | None, level: str, message: str, log_it: bool = True) -> None:
        t = self.clock.now()
        self.events.append((t, drone, level, message))
        del self.events[:-500]
        if self.flightlog is not None and log_it:
            self.flightlog.event(t, drone, level, message)
        for fn in self.event_listeners:
            fn(t, drone, level, message)
        getattr(log, {"error": "error", "warning": "warning"}.get(level, "info"))("%s: %s", drone or "station", message)

    def on_tick(self, d: DroneLoop, tel: Telemetry, world: WorldState, pose: Pose | None,
                setpoint: NavSetpoint | None, goal: Any, command: AttitudeCommand | None) -> None:
        if self.flightlog is not None:
            actors = {n: list(eye_point(world.bodies[n])) for n in self.actor_names(world) if n in world.bodies}
            headings = {n: world.bodies[n].heading for n in actors}
            self.flightlog.append({
                "kind": "tick", "t": tel.t, "drone": d.name, "phase": d.phase, "pose": encode_pose(pose),
                "actors": actors, "headings": headings,
                # the headings this drone's planner frames its subjects by (planner.follow_heading)
                "followed": {x.name: d.followed[x.name].heading for x in (d.spec.subjects if d.spec else ())
                             if x.name in d.followed},
                "setpoint": encode_setpoint(setpoint), "goal": encode_goal(goal),
                "command": encode_command(command), "framing_error": tel.framing_error, "in_frame": tel.in_frame,
                "aim_error_deg": tel.aim_error_deg, "plan_framing_error": tel.plan_framing_error,
                "camera": None if d.camera_seen is None or tel.framing_error is None else {
                    "yaw": d.camera_seen.yaw, "pitch": d.camera_seen.pitch, "roll": d.camera_seen.roll,
                    "gimbal": None if d.camera.mount.is_fixed else ("reported" if d.gimbal_reported else "asked")},
                "screen": {k: list(v) for k, v in tel.screen.items()},
                "target_screen": {k: list(v) for k, v in tel.target_screen.items()}, "safety": tel.safety, "mode": tel.mode,
                "armed": tel.armed, "battery": tel.battery, "shot": tel.shot, "progress": tel.shot_progress,
                "move": d.transition.move_said if d.transition is not None and d.transition.move else None,
                "zoom": d.camera.zoom if d.camera.zoom_max > 1.0 else None,
                "lateness": d.stats.lateness[-1] if d.stats.lateness else 0.0})
        if self.crew_link is not None:
            self.publish_crew(d, tel.t, world, pose, setpoint)
        for fn in self.listeners:
            fn(tel)

    def publish_crew(self, d: DroneLoop, t: float, world: WorldState, pose: Pose | None,
                     setpoint: NavSetpoint | None) -> None:
        """``d``'s :class:`~groundstation.crew.CrewState` for the other station processes."""
        if pose is not None:
            position = pose.position
        elif d.estimator is not None:
            position = d.estimator.state().position
        else:
            return  # nowhere known: nothing to say
        velocity = d.nav_state.velocity if d.nav_state is not None else \
            world.velocities.get(d.cfg.body, (0.0, 0.0, 0.0))
        self.crew_link.publish(CrewState(d.name, self.station_name, d.cfg.body, tuple(position), tuple(velocity),
                                         tuple(setpoint.position) if setpoint is not None else None, d.phase,
                                         time.time()))

    # -- mocap --------------------------------------------------------------------

    def world(self, t: float) -> WorldState:
        return self.tracker.state(t)

    def station_frame(self, frame: PoseFrame) -> PoseFrame:
        """A frame stamped on the monotonic clock (NatNet receive time, zenoh's local time)
        restamped in station time, frame and poses alike."""
        f = self.clock.from_monotonic
        return PoseFrame(f(frame.t), {n: replace(p, t=f(p.t)) for n, p in frame.bodies.items()})

    def feed(self, frame: PoseFrame) -> None:
        """A mocap frame whose ``t`` is already station time."""
        prof = self.profile
        if prof is None:
            self.tracker.update(frame)
        else:
            t0 = time.perf_counter_ns()
            self.tracker.update(frame)
            _lap(prof, "tracker_update", t0)
        self.mocap_frames += 1
        now = self.clock.now()
        gap = now - self.mocap_fed_at
        if 0.0 < gap < 0.5:  # the mocap's period, averaged (a gap of a lost stream is not one)
            self._mocap_period += 0.05 * (gap - self._mocap_period) if self._mocap_period else gap
        self.mocap_fed_at = now
        if self._frame_waiters:
            waiters, self._frame_waiters = self._frame_waiters, []
            for f in waiters:
                if not f.done():
                    f.set_result(None)

    async def run_mocap(self, url: str) -> None:
        """Read ``natnet://HOST[:PORT]``, ``zenoh`` or ``replay:FILE`` into the tracker."""
        if url.startswith("natnet://"):
            from groundstation.mocap.natnet import NatNetClient, load_natnet_config
            host, _, port = url[len("natnet://"):].partition(":")
            offset = ClockOffset(reset_s=1.0, window_s=10.0)
            cfg = replace(load_natnet_config(self.config_dir), server=host or "127.0.0.1",
                          command_port=int(port) if port else 1510, timeout_s=5.0)
            async with NatNetClient.from_config(cfg, arena_size=self.config.arena.size) as client:
                self.natnet = client
                self.tasks.append(asyncio.get_running_loop().create_task(self._log_natnet(client)))
                async for frame in client.frames():
                    # Motive's own frame time, mapped onto ours: the exposure spacing without
                    # this process's receive jitter (a velocity from jittered stamps is noise)
                    received = self.clock.from_monotonic(frame.t)
                    timing = getattr(frame, "timing", None)
                    stamp = timing.timestamp if timing is not None and timing.timestamp else None
                    t = offset.local(stamp, received) if stamp is not None else received
                    self.feed(PoseFrame(t, {n: replace(p, t=t) for n, p in frame.bodies.items()}))
                    await asyncio.sleep(0)  # a backlog of frames must not starve the ticks
        elif url == "zenoh":
            from groundstation.mocap.zenoh import PoseSubscriber, load_zenoh_config
            cfg = load_zenoh_config(self.config_dir)
            async with PoseSubscriber(self.zenoh_session(), prefix=cfg.key_prefix, clock=monotonic) as sub:
                async for frame in sub.frames():
                    self.feed(self.station_frame(frame))
                    await asyncio.sleep(0)
        elif url.startswith("replay:"):
            from groundstation.mocap.recording import open_frames
            frames_ = open_frames(url[len("replay:"):])
            t0 = self.clock.now()
            first = frames_[0].t if frames_ else 0.0
            for frame in frames_:
                t = t0 + frame.t - first
                await self.clock.sleep_until(t)
                self.feed(PoseFrame(t, {n: replace(p, t=t) for n, p in frame.bodies.items()}))
        else:
            raise ConfigError(f"--mocap {url!r}: expected natnet://HOST[:PORT], zenoh or replay:FILE")

    def natnet_rejected(self) -> dict[str, int]:
        """The NatNet edge's non-zero rejection counters by reason ({} without a NatNet source)."""
        if self.natnet is None:
            return {}
        from groundstation.mocap.natnet_guard import REASONS
        k = self.natnet.counters
        return {r: getattr(k, r) for r in REASONS if getattr(k, r)}

    async def _log_natnet(self, client: Any, period_s: float = 1.0) -> None:
        """The NatNet edge's counters in the flight log, every ``period_s`` s when they changed
        (a flood of stray datagrams shows even when no frame gets through)."""
        last = None
        while True:
            await asyncio.sleep(period_s)
            k = client.counters
            if k != last and self.flightlog is not None:
                self.flightlog.append({"kind": "natnet", "t": self.clock.now(), **k.as_dict()})
            last = k

    def zenoh_session(self) -> Any:
        """The process's one zenoh session (mocap.toml [zenoh]), opened on first use."""
        if self._zenoh is None:
            from groundstation.mocap.zenoh import load_zenoh_config, open_session
            self._zenoh = open_session(load_zenoh_config(self.config_dir))
        return self._zenoh

    def serve_zenoh(self, session: Any = None) -> Any:
        """Publish telemetry and the scene, and take commands, on zenoh (groundstation/remote.py)."""
        from groundstation.remote import StationBridge
        bridge = StationBridge(self, session if session is not None else self.zenoh_session())
        bridge.start()
        self._bridges.append(bridge)
        self.event(None, "info", "telemetry on zenoh gs/<drone>/telemetry; commands on gs/<drone>/command")
        return bridge

    def serve_crew(self, session: Any = None) -> Any:
        """Share this process's drones with the other stations on zenoh, and keep clear of
        theirs (``gs/<drone>/crew``, groundstation/crew.py)."""
        link = CrewLink(session if session is not None else self.zenoh_session(), self.crew, self.drone_loops,
                        self.clock.now)
        link.start()
        self.crew_link = link
        self._bridges.append(link)
        return link

    async def run_vehicle_poses(self, d: DroneLoop) -> None:
        """``--drone-pose vehicle``: the drone's pose from its autopilot's own estimate
        (groundstation/flight.py VehiclePoses: LOCAL_POSITION_NED + ATTITUDE)."""
        from groundstation.flight import FloorReference, VehiclePoses
        poses = VehiclePoses(d.vehicle)
        floor = FloorReference(d.cfg.vehicle_origin)
        seen = 0
        try:
            while not self._stopping:
                if poses.count != seen and poses.pose is not None:
                    seen = poses.count
                    p = floor.apply(poses.pose, on_ground=d.phase == "ground" and not d.vehicle.armed)
                    if floor.found_now:
                        self.event(d.name, "info", floor.describe())
                    self.tracker.add(d.cfg.body, replace(p, t=self.clock.from_monotonic(p.t)))
                await self.clock.sleep(0.25 / self.cfg.rate_hz)
        finally:
            poses.close()

    # -- the loop -----------------------------------------------------------------

    def add_drone(self, cfg: DroneConfig, vehicle: Any) -> DroneLoop:
        d = DroneLoop(self, cfg, vehicle, self.config.camera(cfg.camera or None))
        self.drone_loops[cfg.name] = d
        if not self._selected:
            self._selected = cfg.name
        return d

    async def _mocap_after(self, t: float, until: float) -> None:
        """Until a mocap frame is fed after station time ``t``, at most until ``until``."""
        fut = asyncio.get_running_loop().create_future()
        self._frame_waiters.append(fut)
        try:
            await asyncio.wait_for(fut, max(0.0, until - self.clock.now()) / self.clock.speed)
        except asyncio.TimeoutError:
            pass

    async def run_drone(self, d: DroneLoop) -> None:
        """The fixed-rate task: tick at k * T on the station clock; a late tick is counted
        and the schedule skips ahead (never a burst of stale ticks). With ``tick_on_mocap``
        the tick of slot k * T starts when the first mocap frame after k * T is fed (within
        ``mocap_wait`` of a period, and never so long that this process's ticks of the slot,
        at their measured duration, would run past it; at once while the mocap is silent or
        when the next frame is not due within that wait),
        so the setpoint leaves right after the pose it is computed from: the wait is not
        lateness."""
        period = 1.0 / self.cfg.rate_hz
        wait = self.cfg.mocap_wait * period if self.cfg.tick_on_mocap else 0.0
        next_t = math.ceil(self.clock.now() / period) * period
        while not self._stopping:
            await self.clock.sleep_until(next_t)
            now = self.clock.now()
            late = now - next_t
            # wait no longer than leaves this process's ticks of the slot time to run in it
            budget = min(wait, period - 1.5 * len(self.drone_loops) * self._tick_cost)
            # ... and only for a frame due within it (the newest one may be as fresh as it gets)
            due = self.mocap_fed_at + self._mocap_period
            if budget > 0.0 and self.mocap_fed_at < next_t and now - self.mocap_fed_at < 2.0 * period \
                    and late < budget and due - next_t <= budget:
                await self._mocap_after(next_t, next_t + budget)
            started = self.clock.now()
            s = d.stats
            s.ticks += 1
            s.lateness.append(late)
            del s.lateness[:-10000]
            s.late_max = max(s.late_max, late)
            if late > period:
                s.deadline_misses += 1
                missed = int(late // period)
                next_t += missed * period
            try:
                prof = self.profile
                if prof is None:
                    d.tick(next_t, self.world(next_t))
                else:
                    t0 = time.perf_counter_ns()
                    world = self.world(next_t)
                    _lap(prof, "tracker_state", t0)
                    d.tick(next_t, world)
            except Exception as exc:  # noqa: BLE001 - a failing tick holds, it never kills the loop
                self.event(d.name, "error", f"tick failed: {type(exc).__name__}: {exc}")
                log.exception("tick failed")
            self._tick_cost += 0.05 * (self.clock.now() - started - self._tick_cost)
            next_t += period

    def warm_up(self) -> None:
        """Build the PSL parser and touch the planner once, so the first sentence typed in
        flight does not stall the loop (lark builds its tables on first use)."""
        try:
            parse("MS on A")
        except PSLError:  # pragma: no cover - the grammar's own test covers this
            pass

    async def start(self) -> None:
        self.warm_up()
        gc.collect()
        gc.freeze()  # the loop's objects are long-lived; keep GC pauses out of the ticks
        # a CPU-bound thread (a direction's crew search, the web page's build) holds the GIL
        # up to the switch interval each time the loop's thread gives it up for a system call:
        # 1 ms instead of Python's 5 ms keeps the ticks near their slots meanwhile
        sys.setswitchinterval(min(sys.getswitchinterval(), 0.001))
        for d in self.drone_loops.values():
            self.tasks.append(asyncio.get_running_loop().create_task(self.run_drone(d), name=f"tick-{d.name}"))
            if d.name in self.vehicle_pose:
                self.tasks.append(asyncio.get_running_loop().create_task(self.run_vehicle_poses(d)))

    async def stop(self) -> None:
        self._stopping = True
        for d in self.drone_loops.values():
            if d.phase == "flying":
                self.event(d.name, "warning", "station stopping while flying: landing")
                try:
                    await asyncio.wait_for(d.land(), 5.0)
                except Exception as exc:  # noqa: BLE001
                    self.event(d.name, "error", f"land at stop failed: {exc}")
            await d.close_stream()
        for task in self.tasks:
            task.cancel()
        await asyncio.gather(*self.tasks, return_exceptions=True)
        self.tasks.clear()
        for d in self.drone_loops.values():
            try:
                await d.vehicle.close()
            except Exception:  # noqa: BLE001
                pass
        for bridge in self._bridges:
            bridge.close()
        if self._zenoh is not None:
            self._zenoh.close()
            self._zenoh = None
        self._write_cut_list()
        if self.flightlog is not None:
            self.flightlog.close()


# --------------------------------------------------------------------------- fly


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--vehicle", action="append", default=[], metavar="[NAME=]URL",
                        help="an autopilot, as pymavlink writes it: tcp:HOST:PORT (the SITL fake, ArduPilot's "
                             "SITL), udpin:0.0.0.0:14550 (PX4's SITL), udpout:HOST:PORT, /dev/ttyUSB0; repeat per "
                             "drone (in station.toml order, or NAME=URL)")
    parser.add_argument("--mocap", default="natnet://127.0.0.1", help="natnet://HOST[:PORT] | zenoh | replay:FILE")
    parser.add_argument("--drone-pose", choices=("mocap", "vehicle"), default="mocap",
                        help="where each drone's own pose comes from (vehicle: LOCAL_POSITION_NED + ATTITUDE)")
    parser.add_argument("--config", default=None, metavar="DIR", help="a folder of TOML files over the defaults")
    parser.add_argument("--log", default=None, metavar="FILE", help="flight log (default: log_dir/fly-<time>.gslog)")
    parser.add_argument("--script", default=None, metavar="FILE",
                        help="run this script, then stay at the prompt (without a terminal: then stop, or with "
                             "--ui stay until SIGINT/SIGTERM)")
    parser.add_argument("--zenoh", action="store_true",
                        help="also publish telemetry and take commands on zenoh (station.toml telemetry_zenoh), "
                             "and share the drones' positions with other station processes (gs/<drone>/crew)")
    parser.add_argument("--drones", default=None, metavar="D1,D2",
                        help="fly only these drones of station.toml; the others are another station process's "
                             "(their bodies are not actors; with --zenoh this process keeps clear of them)")
    parser.add_argument("--station-name", default=None, metavar="NAME",
                        help="this process's name among the stations on zenoh (default: HOST-PID)")
    try:
        from groundstation.ui import add_ui_arguments
        add_ui_arguments(parser)
    except ImportError:  # pragma: no cover - the UI is optional
        pass


def owned_drones(cfg: StationConfig, drones: str | None) -> tuple[str, ...]:
    """The drones this process flies: ``--drones D1,D2`` (names of station.toml), else all."""
    known = [d.name for d in cfg.drones]
    if drones is None:
        return tuple(known)
    names = tuple(n.strip() for n in drones.split(",") if n.strip())
    if not names:
        raise ConfigError(f"--drones {drones!r}: no drone named (e.g. --drones D1,D2)")
    for n in names:
        if n not in known:
            raise ConfigError(f"--drones {drones!r}: no drone {n!r} in station.toml (known: {', '.join(known)})")
    if len(set(names)) != len(names):
        raise ConfigError(f"--drones {drones!r}: a drone named twice")
    return names


def vehicle_urls(cfg: StationConfig, given: Sequence[str], owned: Sequence[str] | None = None) -> dict[str, str]:
    """Drone name -> URL from ``--vehicle`` (``NAME=URL`` or in order) over station.toml,
    for the ``owned`` drones (default all; in order means in the order of the owned ones)."""
    keep = set(owned) if owned is not None else {d.name for d in cfg.drones}
    urls = {d.name: d.vehicle for d in cfg.drones if d.name in keep}
    order = [d.name for d in cfg.drones if d.name in keep]
    i = 0
    for g in given:
        name, eq, url = g.partition("=")
        if eq and ":" not in name:
            if name not in urls:
                raise ConfigError(f"--vehicle {g!r}: no drone {name!r} in station.toml" + (
                    " flown by this process (--drones)" if owned is not None else "") + f" (known: {', '.join(order)})")
            urls[name] = url
        else:
            if i >= len(order):
                raise ConfigError(f"--vehicle {g!r}: more vehicles than drones in station.toml ({len(order)})")
            urls[order[i]] = g
            i += 1
    missing = [n for n, u in urls.items() if not u]
    if missing:
        raise ConfigError(f"no vehicle URL for {', '.join(missing)}: give --vehicle or station.toml drones.NAME.vehicle")
    return urls


async def connect_station(cfg: StationConfig, config: Config, clock: Clock, urls: Mapping[str, str], *,
                          config_dir: str | None, log_path: Path | None, meta: Mapping[str, Any],
                          stream_slack: float = 4.0, interpolation: str = "framing") -> Runtime:
    from groundstation.drivers.vehicle import Vehicle
    rt = Runtime(cfg, config, clock, config_dir=config_dir, log_path=log_path, meta=meta,
                 stream_slack=stream_slack, interpolation=interpolation)
    for d in cfg.drones:
        if d.name not in urls:
            continue
        vehicle = await Vehicle.connect(urls[d.name], config_dir=config_dir, timeout=10.0,
                                        tlog=_tlog_spec(rt, d.name))
        rt.add_drone(d, vehicle)
        rt.event(d.name, "info", f"connected to {vehicle.dialect.name} system {vehicle.sysid} on {urls[d.name]}")
        if getattr(vehicle.dialect, "gcs_failsafe", None) == 0:
            rt.event(d.name, "warning", "FS_GCS_ENABLE is 0: if this station stops (a crash, power, the network) "
                                        "the drone only levels and drifts at its height; set FS_GCS_ENABLE 5 "
                                        "(land) for indoor flight")
        recorder = getattr(vehicle.transport, "tlog", None)
        if recorder is not None and rt.flightlog is not None:  # where, and on what time (flightlog.py)
            rt.flightlog.append({"kind": "tlog", "t": clock.now(), "drone": d.name, "path": recorder.path.name,
                                 "wall0": rt.flightlog.created_wall, "t0": rt.flightlog.t0, "speed": clock.speed})
    return rt


def _tlog_spec(rt: Runtime, drone: str) -> Any:
    """``drone``'s link recorded beside the flight log (none without a log), stamped on the
    log's own anchor (its header's ``created`` at its ``t``) so the two map exactly; a
    failing disk is an error event of the drone, the flight goes on."""
    from groundstation.drivers.transport import TlogSpec
    flog = rt.flightlog
    if flog is None:
        return None
    return TlogSpec(tlog_path(flog.path, drone), wall0=flog.created_wall, mono0=rt.clock.to_monotonic(flog.t0),
                    on_error=lambda message: rt.event(drone, "error", message))


def default_log_path(cfg: StationConfig, kind: str) -> Path:
    return Path(cfg.log_dir) / f"{kind}-{time.strftime('%Y%m%d-%H%M%S')}.gslog"


def checked_ui_options(args: argparse.Namespace) -> dict | None:
    """``serve_ui`` options for ``--ui`` (None without it); a bad host, port or token raises
    ValueError before anything starts."""
    if not getattr(args, "ui", False):
        return None
    from groundstation.ui import ui_options
    return ui_options(args)


def cancel_on_signals(task: asyncio.Future, signals: Sequence[Any]) -> Callable[[], str | None]:
    """Let ``signals`` (SIGINT, SIGTERM) cancel ``task`` for a clean stop (the drones landed,
    the log closed), said once on stderr: a station without a terminal is stopped by its
    service manager's SIGTERM or a Ctrl-C, not by ``quit``. Returns a function that removes
    the handlers and gives the name of the signal that came (None if none did)."""
    loop = asyncio.get_running_loop()
    came: list[str] = []

    def stop(name: str) -> None:
        if not came:
            came.append(name)
            print(f"{name}: stopping", file=sys.stderr, flush=True)
        task.cancel()

    for sig in signals:
        loop.add_signal_handler(sig, stop, sig.name)

    def restore() -> str | None:
        for sig in signals:
            loop.remove_signal_handler(sig)
        return came[0] if came else None

    return restore


def headless_note(url: str | None, zenoh: bool, then: str) -> str:
    """The one line said when standard input is no terminal and the prompt is off."""
    ways = [f"the web page at {url}"] if url else []
    if zenoh:
        ways.append("zenoh (gs/<drone>/command)")
    how = f"commands through {' and '.join(ways)}" if ways else "no commands but the script's"
    return f"no terminal on stdin: the prompt is off; {how}; {then}"


def run(args: argparse.Namespace) -> int:
    try:
        cfg = load_station_config(args.config)
        config = load_config(args.config)
        owned = owned_drones(cfg, getattr(args, "drones", None))
        urls = vehicle_urls(cfg, args.vehicle, owned)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        ui_opts = checked_ui_options(args)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from groundstation.operator import stdin_is_terminal
    tty = stdin_is_terminal()
    zenoh_on = bool(args.zenoh or cfg.telemetry_zenoh)
    if not tty and ui_opts is None and not args.script and not zenoh_on:
        print("error: no terminal on stdin for the prompt: give --script FILE (runs it, then stops), --ui "
              "(commands through the web page) or --zenoh (commands on gs/<drone>/command)", file=sys.stderr)
        return 2
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    log_path = Path(args.log) if args.log else default_log_path(cfg, "fly")

    async def main() -> int:
        import signal
        from groundstation.operator import parse_script, run_prompt, run_script
        clock = Clock(1.0)
        rt = await connect_station(cfg, config, clock, urls, config_dir=args.config, log_path=log_path,
                                   meta={"command": "fly", "vehicles": urls, "mocap": args.mocap})
        if args.drone_pose == "vehicle":
            rt.vehicle_pose = set(rt.drone_loops)
        rt.station_name = args.station_name or f"{socket.gethostname()}-{os.getpid()}"
        mocap = asyncio.get_running_loop().create_task(rt.run_mocap(args.mocap))
        if zenoh_on:
            rt.serve_zenoh()
            rt.serve_crew()
        await rt.start()
        ui = None
        if ui_opts is not None:
            from groundstation.ui import serve_ui

            def ready(url: str) -> None:
                print(f"web interface: {url}", flush=True)
                if not tty:
                    print(headless_note(url, zenoh_on, "until SIGINT or SIGTERM"), flush=True)
            ui = asyncio.get_running_loop().create_task(serve_ui(rt, **ui_opts, on_ready=ready))
        elif not tty:
            then = "until SIGINT or SIGTERM" if zenoh_on else f"running {args.script}, then stopping"
            print(headless_note(None, zenoh_on, then), flush=True)

        async def session() -> None:
            if args.script:
                text = Path(args.script).read_text(encoding="utf-8")
                await run_script(rt, parse_script(text, args.script), clock)
            if tty:
                # beside the flight log (whose folder exists: the log made it), not log_dir,
                # which need not exist when --log points elsewhere (issue 13)
                await run_prompt(rt, history_file=log_path.parent / ".history", clock=clock)
            elif ui is not None:
                await ui  # the web page is the operator's: until a signal (or the UI fails)
            elif zenoh_on:
                await asyncio.Event().wait()  # a remote prompt's (zenoh): until a signal

        work = asyncio.get_running_loop().create_task(session())
        # on a terminal Ctrl-C is the prompt's (a key); without one it stops the station too
        restore = cancel_on_signals(work, (signal.SIGTERM,) if tty else (signal.SIGINT, signal.SIGTERM))
        try:
            try:
                await work
            except asyncio.CancelledError:
                if restore() is None:  # not a signal of ours: the run itself is being cancelled
                    raise
        finally:
            restore()
            for task in (mocap, ui):
                if task is not None:
                    task.cancel()
            await rt.stop()
            print(f"flight log: {log_path}")
        return 0

    try:
        return asyncio.run(main())
    except KeyboardInterrupt:
        return 130
    except (ConfigError, OSError, ValueError) as exc:  # ValueError: the UI's (a busy --ui-port)
        print(f"error: {exc}", file=sys.stderr)
        return 1
