"""The tracker: PoseFrames in, WorldState out (pure: time comes from the frames).

Why: the planner needs each body's latest pose, its velocity and acceleration, its
heading, and to know when a body has gone stale, and it must never see a NaN, a broken
quaternion or a marker swap that throws a body across the room.

Per body, a constant-acceleration Kalman filter (state [x, vx, ax, y, vy, ay, z, vz, az],
continuous white-jerk process noise of spectral density ``jerk_psd`` (m^2/s^5),
measurement noise ``position_sigma`` (m) per axis) estimates velocity (m/s) and
acceleration (m/s^2): filterpy's ``KalmanFilter`` to 1e-9, factorised per axis (:class:`_Track`). A missing or late frame is a prediction without
an update: the next accepted pose predicts over the whole gap (exact for this model), and
:meth:`Tracker.state` extrapolates the estimate to the asked time without changing it.

A pose is rejected, and counted per reason (:data:`REASONS`), when: any value is NaN/Inf
(``nonfinite``); its quaternion's norm is below 1e-6 (``zero_quaternion``) or differs
from 1 by more than ``quaternion_tolerance`` (``non_unit_quaternion``; within tolerance it
is normalised); it is not newer than the body's last accepted pose (``out_of_order``); or
it is farther from that pose than ``max_speed`` (m/s) allows (``teleport``). After
``reset_after`` (s) without an accepted pose the next pose is accepted whatever its
jump, and restarts the body's filter (the body was carried while occluded). A body is
stale once its last accepted pose is older than ``timeout`` (s).

Config: ``[tracker]`` of ``config/mocap.toml`` (keys ``timeout_s``, ``max_speed_mps``,
``quaternion_tolerance``, ``position_sigma_m``, ``jerk_psd``, ``reset_after_s``).
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

from groundstation.config import ConfigError, load_raw
from groundstation.frames import heading_of_enu_q
from groundstation.kalman import constant_acceleration, predict3, update3, white_jerk_q
from groundstation.types import Pose, PoseFrame, Vec3, WorldState

REASONS = ("nonfinite", "zero_quaternion", "non_unit_quaternion", "out_of_order", "teleport")
_ZERO_NORM = 1e-6


@dataclass(frozen=True)
class TrackerConfig:
    """Tracker settings (units in the names of the TOML keys)."""

    timeout: float = 0.25  # s without an accepted pose before a body is stale
    max_speed: float = 15.0  # m/s, a faster jump is a teleport
    quaternion_tolerance: float = 0.05  # |norm - 1| allowed (then normalised)
    position_sigma: float = 0.002  # m, 1 sigma per axis
    jerk_psd: float = 50.0  # m^2/s^5
    reset_after: float = 1.0  # s

    _KEYS = {"timeout_s": "timeout", "max_speed_mps": "max_speed",
             "quaternion_tolerance": "quaternion_tolerance", "position_sigma_m": "position_sigma",
             "jerk_psd": "jerk_psd", "reset_after_s": "reset_after"}

    @staticmethod
    def from_table(table: Mapping, where: str = "mocap.toml: tracker") -> "TrackerConfig":
        """Validate a ``[tracker]`` table; missing keys keep the defaults; unknown keys are errors."""
        values = {}
        for key, value in table.items():
            if key not in TrackerConfig._KEYS:
                raise ConfigError(f"{where}: unknown key {key!r} (known: {', '.join(TrackerConfig._KEYS)})")
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value <= 0:
                raise ConfigError(f"{where}.{key}: must be a positive number, got {value!r}")
            values[TrackerConfig._KEYS[key]] = float(value)
        return TrackerConfig(**values)


def load_tracker_config(user_dir: str | Path | None = None) -> TrackerConfig:
    """``[tracker]`` of the shipped mocap.toml with the user folder's keys on top."""
    return TrackerConfig.from_table(load_raw(user_dir).get("mocap.toml", {}).get("tracker", {}))


class _Track:
    """One body's constant-acceleration Kalman filter and its last accepted pose.

    The 9-state filter ([x, vx, ax, y, vy, ay, z, vz, az]) factorises: the axes share the
    transition, the process noise, the measurement noise and the initial covariance, so they
    share one 3x3 covariance for all time, and each position is a scalar update (module
    docstring). So one covariance ``P`` (its upper triangle) and three [p, v, a] states, in
    plain floats (groundstation/kalman.py): the same numbers as filterpy's 9-state filter
    (tests/test_world_filter.py, to 1e-9), without rebuilding F and Q as matrices on every
    frame (issue 15: 0.44 ms a body update before, a few microseconds now)."""

    __slots__ = ("x", "P", "r", "q", "t_filter", "pose")

    def __init__(self, pose: Pose, cfg: TrackerConfig):
        self.x = [[float(p), 0.0, 0.0] for p in pose.position]
        # P00, P01, P02, P11, P12, P22 of every axis (diagonal at the start)
        self.P = (cfg.position_sigma ** 2, 0.0, 0.0, (0.5 * cfg.max_speed) ** 2, 0.0, 10.0 ** 2)
        self.r = cfg.position_sigma ** 2
        self.q = cfg.jerk_psd
        self.t_filter = pose.t
        self.pose = pose

    def add(self, pose: Pose) -> None:
        dt = pose.t - self.t_filter
        if dt > 0:
            h = 0.5 * dt * dt
            for x in self.x:  # x' = F x
                x[0] += dt * x[1] + h * x[2]
                x[1] += dt * x[2]
            self.P = predict3(self.P, constant_acceleration(dt), white_jerk_q(dt, self.q))
        # each axis' position, a scalar update of the shared covariance (groundstation/kalman.py)
        self.P = update3(self.P, self.x, [(z,) for z in pose.position], (self.r,))
        self.t_filter = pose.t
        self.pose = pose

    def estimate(self, t: float) -> tuple[Vec3, Vec3]:
        """(velocity, acceleration) at ``t``, extrapolated from the filter without changing it."""
        dt = t - self.t_filter
        if dt <= 0:
            return (self.x[0][1], self.x[1][1], self.x[2][1]), (self.x[0][2], self.x[1][2], self.x[2][2])
        return ((self.x[0][1] + dt * self.x[0][2], self.x[1][1] + dt * self.x[1][2], self.x[2][1] + dt * self.x[2][2]),
                (self.x[0][2], self.x[1][2], self.x[2][2]))


class Tracker:
    """Latest pose, velocity, acceleration, heading and staleness of every body."""

    def __init__(self, config: TrackerConfig = TrackerConfig()):
        self.config = config
        self._tracks: dict[str, _Track] = {}
        self.rejections: Counter = Counter()  # reason -> count
        self.rejections_by_body: dict[str, Counter] = {}
        self.accepted = 0
        self.t: float | None = None

    def _reject(self, name: str, reason: str) -> None:
        self.rejections[reason] += 1
        self.rejections_by_body.setdefault(name, Counter())[reason] += 1

    def _check(self, name: str, pose: Pose) -> Pose | None:
        """The pose, normalised, or None after counting why it was rejected."""
        cfg = self.config
        try:  # numpy scalars (float32 from a NatNet decoder) are fine, strings and None are not
            t = float(pose.t)
            position = tuple(float(v) for v in pose.position)
            q = tuple(float(c) for c in pose.orientation)
        except (TypeError, ValueError):
            position, q, t = (), (), math.nan
        if len(position) != 3 or len(q) != 4 or not all(math.isfinite(v) for v in (t, *position, *q)):
            self._reject(name, "nonfinite")
            return None
        norm = math.sqrt(sum(c * c for c in q))
        if norm < _ZERO_NORM:
            self._reject(name, "zero_quaternion")
            return None
        if abs(norm - 1.0) > cfg.quaternion_tolerance:
            self._reject(name, "non_unit_quaternion")
            return None
        pose = Pose(t, position, tuple(c / norm for c in q))
        track = self._tracks.get(name)
        if track is not None:
            dt = pose.t - track.pose.t
            if dt <= 0.0:
                self._reject(name, "out_of_order")
                return None
            if dt <= cfg.reset_after and math.dist(pose.position, track.pose.position) > cfg.max_speed * dt:
                self._reject(name, "teleport")
                return None
        return pose

    def add(self, name: str, pose: Pose) -> bool:
        """Offer one body's pose; True if accepted."""
        pose = self._check(name, pose)
        if pose is None:
            return False
        track = self._tracks.get(name)
        if track is None or pose.t - track.pose.t > self.config.reset_after:
            self._tracks[name] = _Track(pose, self.config)
        else:
            track.add(pose)
        self.accepted += 1
        return True

    def update(self, frame: PoseFrame) -> WorldState:
        """Take one frame's poses and return the world at the frame's time ``frame.t`` (s)."""
        for name, pose in frame.bodies.items():
            self.add(name, pose)
        t = frame.t if math.isfinite(frame.t) else (self.t if self.t is not None else 0.0)
        if self.t is None or t > self.t:
            self.t = t
        return self.state(t)

    def state(self, t: float) -> WorldState:
        """The world at ``t`` (s): latest poses, estimates extrapolated to ``t``, stale bodies."""
        bodies, vel, acc, head, stale = {}, {}, {}, {}, set()
        for name, track in self._tracks.items():
            bodies[name] = track.pose
            head[name] = heading_of_enu_q(track.pose.orientation)
            if t - track.pose.t > self.config.timeout:
                stale.add(name)
                v, a = track.estimate(track.t_filter)  # no extrapolation past the last pose
            else:
                v, a = track.estimate(t)
            vel[name], acc[name] = v, a
        return WorldState(t, bodies, vel, frozenset(stale), acc, head)
