"""Autopilot personalities of the SITL fake: pure state machines, time as an argument.

Two personalities reproduce what the real ArduCopter and PX4 SITLs did on this machine
(TECHNICAL_NOTES 7.2a and 7.3a): heartbeat identity and modes, readiness, arming refusals
and their texts, acks (PX4's double ack for DO_SET_MODE), how thrust is read, what happens
when setpoints stop, landing and disarming. Each owns its airframe (:class:`~.physics.Quad`)
and its own small flight controller for the modes it flies itself.

Interface, used by the server and the tests alike:

* ``handle(msg, now) -> list`` : one decoded pymavlink message in, replies out;
* ``advance(now) -> list``     : run control + physics in fixed steps up to ``now`` (s of
  simulated time) and return the telemetry due on the way.

Messages in and out are pymavlink MAVLink 2 message objects (``pymavlink.dialects.v20``);
no bytes, sockets or clocks here. All MAVLink frames are NED/FRD, converted with
:mod:`groundstation.frames`; the truth stays in world ENU.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav

from groundstation import frames
from groundstation.types import Pose

from .physics import G, Demand, PhysicsParams, Quad, QuadState

ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4
PREARM_BIT = mav.MAV_SYS_STATUS_PREARM_CHECK
SENSORS = (mav.MAV_SYS_STATUS_SENSOR_3D_GYRO | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | mav.MAV_SYS_STATUS_SENSOR_3D_MAG | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
           | mav.MAV_SYS_STATUS_SENSOR_GPS | mav.MAV_SYS_STATUS_AHRS | mav.MAV_SYS_STATUS_SENSOR_BATTERY)
FORCE = 21196
EARTH_RADIUS = 6378137.0  # m

# Message ids the fakes can stream or send on request.
HEARTBEAT, SYS_STATUS, GPS_RAW_INT, ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT = 0, 1, 24, 30, 32, 33
ATTITUDE_TARGET, SIM_STATE, BATTERY_STATUS, AUTOPILOT_VERSION, EKF_STATUS_REPORT = 83, 108, 147, 148, 193
HOME_POSITION, EXTENDED_SYS_STATE, CAMERA_CAPTURE_STATUS, GIMBAL_STATUS = 242, 245, 262, 285
GPS_GLOBAL_ORIGIN = 49


@dataclass(frozen=True)
class AutopilotConfig:
    """Everything a personality needs (validated by :mod:`.config`). Units: s, m, rad."""

    physics: PhysicsParams = PhysicsParams()
    params: dict = field(default_factory=dict)  # name -> int | float, over the built-in defaults
    ready_delay_s: float = 5.0
    home: tuple[float, float, float] = (-3.0, -2.0, 0.0)  # world ENU, m
    home_yaw: float = 0.0  # ENU, rad
    origin_lat_lon_alt: tuple[float, float, float] = (-35.363261, 149.165230, 584.0)
    #: world ENU (m) of the autopilot's own local frame origin: LOCAL_POSITION_NED is the
    #: position from there (a GPS/baro origin is not the arena's: PX4's z origin was -0.42 to
    #: +0.70 m off the floor across boots)
    local_origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    physics_rate_hz: float = 250.0
    seed: int = 0
    sysid: int = 1
    gimbal: bool = False
    camera: bool = False
    gimbal_rate: float = math.radians(90.0)  # rad/s
    land_detect_s: float = 0.5  # s on the ground before touch-down is declared
    extnav_settle_s: float = 5.0  # s of steady mocap before ArduPilot fuses it
    extnav_requires_origin: bool = True
    commander_delay_s: float = 0.01  # PX4: the commander's ack comes this long after the first


@dataclass
class Setpoint:
    """The last accepted SET_ATTITUDE_TARGET, in our terms: aviation roll/pitch (rad), ENU yaw."""

    t: float
    roll: float
    pitch: float
    yaw: float
    yaw_rate: float  # ENU, rad/s (feed-forward)
    thrust: float
    q_ned: tuple
    rates_used: bool
    attitude_used: bool
    body_rates: tuple = (0.0, 0.0, 0.0)  # FRD rad/s


def _text(severity: int, text: str):
    return mav.MAVLink_statustext_message(severity, text.encode()[:50])


def _clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


class Autopilot:
    """What both personalities share: params, streams, commands, the flight controller."""

    kind = ""
    autopilot_id = 0
    default_params: dict[str, float] = {}
    default_streams: dict[int, float] = {}  # msg id -> Hz
    capabilities = 0
    version = 0
    float_params: frozenset = frozenset()

    def __init__(self, cfg: AutopilotConfig) -> None:
        self.cfg = cfg
        self.sysid = cfg.sysid
        self.compid = 1
        self.dt = 1.0 / cfg.physics_rate_hz
        self.quad = Quad(cfg.physics, cfg.home, cfg.home_yaw, cfg.seed)
        self.t = 0.0  # s, the autopilot's time: the last step's or the last message's
        self.physics_t = 0.0  # s, how far the airframe has been stepped
        self.params: dict[str, float] = dict(self.default_params)
        for k, v in cfg.params.items():
            self.params[k] = v
        self.param_names = list(self.params)
        self.armed = False
        self.custom_mode = 0
        self.sp: Setpoint | None = None
        self.flying = False  # the autopilot's land detector: False = landed
        self._ground_since = 0.0
        self._took_off_since_arm = False
        self.arm_time = 0.0
        self.vz_int = 0.0
        self.vz_cmd = 0.0
        self.hold_pos = tuple(cfg.home)
        self.hold_yaw = cfg.home_yaw
        self.hold_alt = cfg.home[2]
        self.streams: dict[int, list[float]] = {HEARTBEAT: [1.0, 0.0]}
        for mid, hz in self.default_streams.items():
            self.streams[mid] = [1.0 / hz, 0.0]
        # the gimbal's attitude status streams only when asked (SET_MESSAGE_INTERVAL 285)
        if cfg.camera:
            self.streams[CAMERA_CAPTURE_STATUS] = [1.0, 0.0]
        self.pending: list[tuple[float, Any]] = []
        self.counters = {"ignored_other_system": 0, "setpoints_accepted": 0, "setpoints_rejected": 0,
                         "att_pos_mocap": 0, "vision_position_estimate": 0, "commands": 0}
        self.mocap_last: Pose | None = None
        self._mocap_times: list[float] = []
        self._mocap_steady_since: float | None = None
        self.gimbal_pitch = self.gimbal_yaw = 0.0
        self.gimbal_target = (0.0, 0.0)
        self.recording_since: float | None = None
        self.zoom_percent = 0.0  # the camera's zoom lens, ZOOM_TYPE_RANGE (MAV_CMD_SET_CAMERA_ZOOM)
        self.statustexts: list[str] = []  # every text sent, for tests and logs
        self._text_id = 0
        self.last_gcs_heartbeat = 0.0
        self.throttle_out = 0.0
        self.demand = Demand(yaw=cfg.home_yaw)

    # --- helpers -------------------------------------------------------

    @property
    def state(self) -> QuadState:
        return self.quad.state

    @property
    def ready(self) -> bool:
        return self.t >= self.cfg.ready_delay_s

    def truth(self) -> Pose:
        s = self.quad.state
        return Pose(self.t, s.position, s.orientation)

    def say(self, text: str, severity: int = mav.MAV_SEVERITY_INFO):
        """A STATUSTEXT; over 50 bytes it is split in MAVLink 2 chunks (same id, chunk_seq
        0, 1, ...), the first returned and the rest queued right behind it."""
        self.statustexts.append(text)
        raw = text.encode()
        if len(raw) <= 50:
            return _text(severity, text)
        self._text_id = self._text_id % 65535 + 1
        chunks = [raw[i:i + 50] for i in range(0, len(raw), 50)]
        if len(chunks[-1]) == 50:
            chunks.append(b"")  # a short chunk says where the text ends
        for seq, chunk in enumerate(chunks[1:], 1):
            self.pending.append((self.t, mav.MAVLink_statustext_message(severity, chunk, self._text_id, seq)))
        return mav.MAVLink_statustext_message(severity, chunks[0], self._text_id, 0)

    def ack(self, command: int, result: int, src=(0, 0)):
        return mav.MAVLink_command_ack_message(command, result, 0, 0, src[0], src[1])

    def _is_int_param(self, name: str) -> bool:
        return name not in self.float_params and float(self.params[name]).is_integer() and \
            isinstance(self.params[name], int)

    def param_msg(self, name: str):
        value = self.params[name]
        index = self.param_names.index(name)
        if self._is_int_param(name):
            ptype = mav.MAV_PARAM_TYPE_INT32
            wire = self._encode_int(int(value))
        else:
            ptype, wire = mav.MAV_PARAM_TYPE_REAL32, float(value)
        return mav.MAVLink_param_value_message(name.encode(), wire, ptype, len(self.param_names), index)

    def _encode_int(self, value: int) -> float:
        return float(value)  # ArduPilot: C cast

    def _decode_int(self, wire: float, ptype: int) -> int:
        return int(round(wire))

    def p(self, name: str) -> float:
        return float(self.params[name])

    # --- inbound -------------------------------------------------------

    def handle(self, msg, now: float) -> list:
        """One decoded message from a ground station; returns the immediate replies."""
        self.t = max(self.t, now)
        name = msg.get_type()
        target = getattr(msg, "target_system", None)
        if target is not None and target not in (0, self.sysid):
            self.counters["ignored_other_system"] += 1
            return []
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if name == "HEARTBEAT":
            if msg.type == mav.MAV_TYPE_GCS:
                self.last_gcs_heartbeat = now
            return []
        if name in ("COMMAND_LONG", "COMMAND_INT"):
            if msg.target_component not in (0, self.compid):
                return []
            self.counters["commands"] += 1
            if name == "COMMAND_LONG":
                params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
            else:
                params = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
            return self.command(msg.command, params, src)
        if name == "SET_MODE":
            return self.set_mode_legacy(msg.base_mode, msg.custom_mode, src)
        if name == "SET_ATTITUDE_TARGET":
            return self.attitude_target(msg, now)
        if name == "PARAM_REQUEST_LIST":
            return [self.param_msg(n) for n in self.param_names]
        if name == "PARAM_REQUEST_READ":
            pid = msg.param_id.decode() if isinstance(msg.param_id, bytes) else msg.param_id
            pid = pid.rstrip("\x00")
            if msg.param_index >= 0:
                if msg.param_index < len(self.param_names):
                    return [self.param_msg(self.param_names[msg.param_index])]
                return []
            return [self.param_msg(pid)] if pid in self.params else []
        if name == "PARAM_SET":
            pid = msg.param_id.decode() if isinstance(msg.param_id, bytes) else msg.param_id
            pid = pid.rstrip("\x00")
            if pid not in self.params:
                return []
            if self._is_int_param(pid):
                self.params[pid] = self._decode_int(msg.param_value, msg.param_type)
            else:
                self.params[pid] = float(msg.param_value)
            return [self.param_msg(pid)]
        if name in ("ATT_POS_MOCAP", "VISION_POSITION_ESTIMATE"):
            return self.mocap(msg, now)
        if name == "GIMBAL_MANAGER_SET_PITCHYAW":
            # the streaming form of DO_GIMBAL_MANAGER_PITCHYAW: rad, yaw to the right, in
            # the vehicle frame (no YAW_LOCK), NaN keeps an axis; no reply
            if self.cfg.gimbal and msg.target_component in (0, self.compid):
                self.counters["gimbal_setpoints"] = self.counters.get("gimbal_setpoints", 0) + 1
                self._aim_gimbal(msg.pitch, msg.yaw)
            return []
        if name == "SET_GPS_GLOBAL_ORIGIN":
            return self.origin(msg)
        return []

    def _aim_gimbal(self, pitch: float, yaw: float) -> None:
        """The gimbal's new target (rad; yaw to the right, vehicle frame); NaN keeps an axis."""
        pitch = pitch if math.isfinite(pitch) else self.gimbal_target[0]
        yaw = yaw if math.isfinite(yaw) else self.gimbal_target[1]
        self.gimbal_target = (_clamp(pitch, -math.pi / 2, math.radians(30.0)), frames.wrap_pi(yaw))

    def mocap(self, msg, now: float) -> list:
        """External position (NED): counted, the last kept as a world ENU pose."""
        pos = frames.ned_to_enu((msg.x, msg.y, msg.z))
        if msg.get_type() == "ATT_POS_MOCAP":
            self.counters["att_pos_mocap"] += 1
            q = frames.q_ned_frd_to_enu_flu(tuple(msg.q))
        else:
            self.counters["vision_position_estimate"] += 1
            q = frames.q_ned_frd_to_enu_flu(frames.q_from_euler(msg.roll, msg.pitch, msg.yaw))
        self.mocap_last = Pose(now, pos, q)
        self._mocap_times = [t for t in self._mocap_times if now - t <= 1.0] + [now]
        if len(self._mocap_times) >= 4:
            if self._mocap_steady_since is None:
                self._mocap_steady_since = now
        else:
            self._mocap_steady_since = None
        return []

    def mocap_steady(self) -> bool:
        return bool(self._mocap_times) and self.t - self._mocap_times[-1] < 0.5 and \
            self._mocap_steady_since is not None

    def origin(self, msg) -> list:
        return []

    def attitude_target(self, msg, now: float) -> list:
        raise NotImplementedError

    yaw_rate_only_ok = False  # PX4 takes type_mask 3 (yaw rate as feed-forward); ArduCopter all or none

    def _parse_setpoint(self, msg, now: float) -> Setpoint | None:
        """Mask rules shared by both: None if rejected."""
        mask = msg.type_mask
        rate_bits = mask & 7
        partial = rate_bits == 3 and self.yaw_rate_only_ok
        if rate_bits not in (0, 7) and not partial:
            return None
        att_used = not mask & 128
        q = tuple(float(c) for c in msg.q)
        if att_used:
            n = math.sqrt(sum(c * c for c in q))
            if abs(n - 1.0) > 1e-3:
                return None
            roll, pitch, yaw = frames.attitude_from_ned_q(q)
        else:
            base = self.sp if self.sp is not None else None
            roll, pitch, yaw = (base.roll, base.pitch, base.yaw) if base else (0.0, 0.0, self.belief_yaw())
        rates = (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate) if rate_bits == 0 else (
            (0.0, 0.0, msg.body_yaw_rate) if partial else (0.0, 0.0, 0.0))
        return Setpoint(now, roll, pitch, yaw, frames.yaw_rate_enu_to_ned(rates[2]), float(msg.thrust), q,
                        rate_bits == 0 or partial, att_used, rates)

    # --- commands ------------------------------------------------------

    def command(self, cmd: int, p: tuple, src) -> list:
        if cmd == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            force = abs(p[1] - FORCE) < 0.5
            return self.arm(src, force) if p[0] > 0.5 else self.disarm(src, force)
        if cmd == mav.MAV_CMD_DO_SET_MODE:
            return self.set_mode(p, src)
        if cmd == mav.MAV_CMD_NAV_TAKEOFF:
            return self.takeoff(p, src)
        if cmd == mav.MAV_CMD_NAV_LAND:
            return self.land(p, src)
        if cmd == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self.set_interval(int(p[0]), p[1], src)
        if cmd == mav.MAV_CMD_REQUEST_MESSAGE:
            m = self.build(int(p[0]))
            if m is None:
                return [self.ack(cmd, FAILED, src)]
            return [self.ack(cmd, ACCEPTED, src), m]
        if cmd == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return [self.ack(cmd, ACCEPTED, src), self.build(AUTOPILOT_VERSION)]
        if cmd == mav.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW and self.cfg.gimbal:
            self._aim_gimbal(math.radians(p[0]), math.radians(p[1]))
            return [self.ack(cmd, ACCEPTED, src), self.build(GIMBAL_STATUS)]
        if cmd == mav.MAV_CMD_SET_CAMERA_ZOOM and self.cfg.camera:
            if int(p[0]) != mav.ZOOM_TYPE_RANGE or not 0.0 <= p[1] <= 100.0:
                return [self.ack(cmd, DENIED, src)]
            self.zoom_percent = float(p[1])
            return [self.ack(cmd, ACCEPTED, src)]
        if cmd in (mav.MAV_CMD_VIDEO_START_CAPTURE, mav.MAV_CMD_VIDEO_STOP_CAPTURE) and self.cfg.camera:
            if cmd == mav.MAV_CMD_VIDEO_START_CAPTURE:
                if self.recording_since is None:
                    self.recording_since = self.t
            else:
                self.recording_since = None
            return [self.ack(cmd, ACCEPTED, src), self.build(CAMERA_CAPTURE_STATUS)]
        return [self.ack(cmd, UNSUPPORTED, src)]

    def set_interval(self, mid: int, interval_us: float, src) -> list:
        cmd = mav.MAV_CMD_SET_MESSAGE_INTERVAL
        if mid == HEARTBEAT:
            return [self.ack(cmd, ACCEPTED, src)]  # always 1 Hz
        if self.build(mid) is None or mid == AUTOPILOT_VERSION:
            return [self.ack(cmd, FAILED, src)]
        if interval_us < 0:
            self.streams.pop(mid, None)
        elif interval_us == 0:
            hz = self.default_streams.get(mid)
            if hz:
                self.streams[mid] = [1.0 / hz, self.t]
            else:
                self.streams.pop(mid, None)
        else:
            self.streams[mid] = [interval_us / 1e6, self.t]
        return [self.ack(cmd, ACCEPTED, src)]

    def arm(self, src, force: bool) -> list:
        raise NotImplementedError

    def disarm(self, src, force: bool) -> list:
        raise NotImplementedError

    def set_mode(self, p: tuple, src) -> list:
        raise NotImplementedError

    def set_mode_legacy(self, base_mode: int, custom_mode: int, src) -> list:
        raise NotImplementedError

    def takeoff(self, p: tuple, src) -> list:
        raise NotImplementedError

    def land(self, p: tuple, src) -> list:
        raise NotImplementedError

    def _do_arm(self) -> None:
        self.armed = True
        self.arm_time = self.t
        self._took_off_since_arm = False
        self.vz_int = 0.0
        self.sp = None

    def _do_disarm(self) -> None:
        self.armed = False

    # --- the flight controller the autopilot flies its own modes with ---

    def hover_estimate(self) -> float:
        raise NotImplementedError

    def climb(self, vz_des: float, dt: float) -> float:
        """Throttle (0..1) for a climb rate (m/s, up): PI on vertical speed, tilt compensated.
        On the ground with no climb asked, the motors stay at ground idle."""
        s = self.state
        if not self.flying and vz_des <= 0.0:
            self.vz_int = 0.0
            self.vz_cmd = 0.0
            return 0.08
        # The demand slews at 2.5 m/s^2 (ArduPilot's PILOT_ACCEL_Z default), then PI.
        step = 2.5 * dt
        dv = _clamp(vz_des - self.vz_cmd, -step, step)
        self.vz_cmd += dv
        hover = self.hover_estimate()
        k = hover / G
        err = self.vz_cmd - s.velocity[2]
        self.vz_int = _clamp(self.vz_int + 3.0 * k * err * dt, -0.3, 0.3)
        tilt = max(0.5, math.cos(s.roll) * math.cos(s.pitch))
        return _clamp((hover + k * dv / dt + 4.0 * k * err + self.vz_int) / tilt, 0.0, 1.0)

    def alt_rate(self, z_target: float, up: float, down: float) -> float:
        return _clamp(1.2 * (z_target - self.state.position[2]), -down, up)

    def goto(self, target_xy: tuple, vmax: float) -> tuple[float, float]:
        """Aviation (roll, pitch) that fly towards a world ENU point and hold it there."""
        s = self.state
        ex, ey = target_xy[0] - s.position[0], target_xy[1] - s.position[1]
        vx, vy = 1.0 * ex, 1.0 * ey
        n = math.hypot(vx, vy)
        if n > vmax:
            vx, vy = vx * vmax / n, vy * vmax / n
        ax, ay = 2.0 * (vx - s.velocity[0]), 2.0 * (vy - s.velocity[1])
        n = math.hypot(ax, ay)
        if n > 4.0:
            ax, ay = ax * 4.0 / n, ay * 4.0 / n
        yaw = self.belief_yaw()
        c, sn = math.cos(yaw), math.sin(yaw)
        a_fwd, a_left = c * ax + sn * ay, -sn * ax + c * ay
        return math.atan(-a_left / G), math.atan(-a_fwd / G)

    def belief_yaw(self) -> float:
        """The autopilot's own heading (ENU rad): the truth, or its mirror image about north
        with the physics knob ``yaw_sign`` -1 (what a mirrored heading sense believes)."""
        yaw = self.state.yaw
        return frames.wrap_pi(math.pi - yaw) if self.cfg.physics.yaw_sign < 0 else yaw

    def capture_hold(self) -> None:
        s = self.state
        self.hold_pos = s.position
        self.hold_alt = s.position[2]
        self.hold_yaw = self.belief_yaw()

    # --- time ----------------------------------------------------------

    def advance(self, now: float) -> list:
        """Run the fixed-step loop up to ``now`` (simulated s); return what is due to send."""
        out: list = []
        while self.physics_t + self.dt <= now + 1e-9:
            # The physics keeps its own clock: handle() moves self.t to a message's time,
            # and stepping from there would skip up to a step per message received.
            self.physics_t += self.dt
            self.t = max(self.t, self.physics_t)
            dt = self.dt
            if self.armed:
                self.demand = self.control(dt, out)
            else:
                self.demand = Demand(yaw=self.belief_yaw())
            if not self.armed:
                self.demand = Demand(yaw=self.belief_yaw(), throttle=0.0)
            self.throttle_out = self.demand.throttle
            self.quad.step(self.demand, dt)
            self._land_detector(out)
            self.supervise(out)
            self._gimbal(dt)
            self._emit(out)
        return out

    def _land_detector(self, out: list) -> None:
        s = self.state
        if s.landed:
            if self.flying and self.t - self._ground_since >= self.cfg.land_detect_s:
                self.flying = False
                self.on_touchdown(out)
        else:
            self._ground_since = self.t
            if not self.flying and s.position[2] > 0.05:
                self.flying = True
                self._took_off_since_arm = True
                self.on_takeoff(out)
        if not s.landed:
            self._ground_since = self.t

    def _gimbal(self, dt: float) -> None:
        if not self.cfg.gimbal:
            return
        step = self.cfg.gimbal_rate * dt
        self.gimbal_pitch += _clamp(self.gimbal_target[0] - self.gimbal_pitch, -step, step)
        self.gimbal_yaw += _clamp(frames.wrap_pi(self.gimbal_target[1] - self.gimbal_yaw), -step, step)

    def _emit(self, out: list) -> None:
        while self.pending and self.pending[0][0] <= self.t + 1e-12:
            out.append(self.pending.pop(0)[1])
        for mid, slot in self.streams.items():
            interval, due = slot
            if self.t + 1e-9 >= due:
                m = self.build(mid)
                if m is not None:
                    out.append(m)
                slot[1] = due + interval if self.t - due < interval else self.t + interval

    def control(self, dt: float, out: list) -> Demand:
        raise NotImplementedError

    def supervise(self, out: list) -> None:
        """Timers and failsafes after each step."""

    def on_touchdown(self, out: list) -> None:
        pass

    def on_takeoff(self, out: list) -> None:
        pass

    # --- telemetry -----------------------------------------------------

    def heartbeat(self):
        raise NotImplementedError

    def landed_state(self) -> int:
        if not self.flying:
            return mav.MAV_LANDED_STATE_ON_GROUND
        return mav.MAV_LANDED_STATE_IN_AIR

    def health_ok(self) -> bool:
        return self.ready

    def build(self, mid: int):
        """One telemetry message from the present state, or None if not provided."""
        t_ms = int(self.t * 1000) & 0xFFFFFFFF
        if mid == HEARTBEAT:
            return self.heartbeat()
        m = self.quad.measure() if mid in (ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT, GPS_RAW_INT) \
            else self.quad.state
        if mid == ATTITUDE:
            roll, pitch, yaw = frames.euler_from_q(frames.attitude_to_ned_q(m.roll, m.pitch, m.yaw))
            return mav.MAVLink_attitude_message(t_ms, roll, pitch, yaw, m.roll_rate, m.pitch_rate,
                                                frames.yaw_rate_enu_to_ned(m.yaw_rate))
        if mid == LOCAL_POSITION_NED:
            o = self.cfg.local_origin
            x, y, z = frames.enu_to_ned((m.position[0] - o[0], m.position[1] - o[1], m.position[2] - o[2]))
            vx, vy, vz = frames.enu_to_ned(m.velocity)
            return mav.MAVLink_local_position_ned_message(t_ms, x, y, z, vx, vy, vz)
        if mid == ATTITUDE_TARGET:
            d = self.demand
            q = frames.attitude_to_ned_q(d.roll, d.pitch, d.yaw)
            rates = self.sp.body_rates if self.sp is not None else (0.0, 0.0, 0.0)
            thrust = self.sp.thrust if (self.sp is not None and self.armed) else self.throttle_out
            return mav.MAVLink_attitude_target_message(t_ms, 0, q, rates[0], rates[1], rates[2], thrust)
        if mid == SYS_STATUS:
            health = SENSORS if self.ready else SENSORS & ~mav.MAV_SYS_STATUS_AHRS & ~mav.MAV_SYS_STATUS_SENSOR_GPS
            if self.health_ok():
                health |= PREARM_BIT
            mv = int(self.quad.voltage * 1000)
            return mav.MAVLink_sys_status_message(SENSORS | PREARM_BIT, SENSORS | PREARM_BIT, health, 250, mv,
                                                  int(m.current * 100), int(round(m.soc * 100)), 0, 0, 0, 0, 0, 0)
        if mid == BATTERY_STATUS:
            volts = [int(self.quad.voltage * 1000)] + [65535] * 9
            used = (1.0 - m.soc) * self.cfg.physics.battery_capacity_mah
            return mav.MAVLink_battery_status_message(0, mav.MAV_BATTERY_FUNCTION_ALL, mav.MAV_BATTERY_TYPE_LIPO,
                                                      32767, volts, int(m.current * 100), int(used), -1,
                                                      int(round(m.soc * 100)))
        if mid == EXTENDED_SYS_STATE:
            return mav.MAVLink_extended_sys_state_message(mav.MAV_VTOL_STATE_UNDEFINED, self.landed_state())
        if mid == SIM_STATE:
            q = frames.attitude_to_ned_q(m.roll, m.pitch, m.yaw)
            roll, pitch, yaw = frames.euler_from_q(q)
            lat, lon, alt = self.geodetic(m.position)
            vn, ve, vd = frames.enu_to_ned(m.velocity)
            a = frames.q_rotate(frames.q_conj(m.orientation), (m.acceleration[0], m.acceleration[1],
                                                                 m.acceleration[2] + G))
            af = frames.flu_to_frd(a)
            return mav.MAVLink_sim_state_message(q[0], q[1], q[2], q[3], roll, pitch, yaw, af[0], af[1], af[2],
                                                 m.roll_rate, m.pitch_rate, frames.yaw_rate_enu_to_ned(m.yaw_rate),
                                                 lat, lon, alt, 0.0, 0.0, vn, ve, vd, int(lat * 1e7), int(lon * 1e7))
        if mid == HOME_POSITION:
            lat, lon, alt = self.geodetic(self.cfg.home)
            x, y, z = frames.enu_to_ned(self.cfg.home)
            q = frames.attitude_to_ned_q(0.0, 0.0, self.cfg.home_yaw)
            return mav.MAVLink_home_position_message(int(lat * 1e7), int(lon * 1e7), int(alt * 1000), x, y, z,
                                                     q, 0.0, 0.0, 0.0, int(self.t * 1e6))
        if mid == GLOBAL_POSITION_INT:
            lat, lon, alt = self.geodetic(m.position)
            vn, ve, vd = frames.enu_to_ned(m.velocity)
            hdg = int(math.degrees(frames.yaw_enu_to_ned(m.yaw)) % 360.0 * 100)
            return mav.MAVLink_global_position_int_message(t_ms, int(lat * 1e7), int(lon * 1e7), int(alt * 1000),
                                                           int((m.position[2] - self.cfg.home[2]) * 1000),
                                                           int(vn * 100), int(ve * 100), int(vd * 100), hdg)
        if mid == AUTOPILOT_VERSION:
            return mav.MAVLink_autopilot_version_message(self.capabilities, self.version, 0, 0, 0, [0] * 8, [0] * 8,
                                                         [0] * 8, 0, 0, self.sysid)
        if mid == GIMBAL_STATUS and self.cfg.gimbal:
            q = frames.q_from_euler(0.0, self.gimbal_pitch, self.gimbal_yaw)
            flags = (mav.GIMBAL_DEVICE_FLAGS_ROLL_LOCK | mav.GIMBAL_DEVICE_FLAGS_PITCH_LOCK
                     | mav.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME)
            return mav.MAVLink_gimbal_device_attitude_status_message(0, 0, t_ms, flags, q, 0.0, 0.0, 0.0, 0)
        if mid == CAMERA_CAPTURE_STATUS and self.cfg.camera:
            rec = self.recording_since is not None
            ms = int((self.t - self.recording_since) * 1000) if rec else 0
            return mav.MAVLink_camera_capture_status_message(t_ms, 0, 1 if rec else 0, 0.0, ms, 32000.0)
        return self.build_extra(mid, m, t_ms)

    def build_extra(self, mid: int, m: QuadState, t_ms: int):
        return None

    def geodetic(self, enu) -> tuple[float, float, float]:
        """World ENU (m) to latitude, longitude (deg) and altitude (m AMSL), flat earth."""
        lat0, lon0, alt0 = self.cfg.origin_lat_lon_alt
        lat = lat0 + math.degrees(enu[1] / EARTH_RADIUS)
        lon = lon0 + math.degrees(enu[0] / (EARTH_RADIUS * math.cos(math.radians(lat0))))
        return lat, lon, alt0 + enu[2]


# ===========================================================================
# ArduPilot Copter
# ===========================================================================


class ArduCopter(Autopilot):
    """ArduCopter as observed (TECHNICAL_NOTES 7.2, 7.2a)."""

    kind = "ardupilot"
    autopilot_id = mav.MAV_AUTOPILOT_ARDUPILOTMEGA
    version = (4 << 24) | (7 << 16) | (0 << 8) | mav.FIRMWARE_VERSION_TYPE_DEV
    capabilities = (mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mav.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                    | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                    | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                    | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
                    | mav.MAV_PROTOCOL_CAPABILITY_COMPONENT_IMPLEMENTS_GIMBAL_MANAGER)
    # Units as on the real one: WPNAV_* and LAND_SPEED cm/s, RTL_ALT cm, ANGLE_MAX cdeg.
    default_params = {
        "SYSID_THISMAV": 1, "GUID_OPTIONS": 0, "GUID_TIMEOUT": 3.0, "FS_GCS_ENABLE": 0, "FS_GCS_TIMEOUT": 5.0,
        "WPNAV_SPEED": 500.0, "WPNAV_SPEED_UP": 250.0, "WPNAV_SPEED_DN": 150.0, "LAND_SPEED": 50.0,
        "RTL_ALT": 1500.0, "MOT_THST_HOVER": 0.39, "ANGLE_MAX": 3000, "DISARM_DELAY": 10, "WPNAV_ACCEL_Z": 100.0,
        "EK3_SRC1_POSXY": 3, "EK3_SRC1_VELXY": 3, "EK3_SRC1_POSZ": 1, "EK3_SRC1_VELZ": 3, "EK3_SRC1_YAW": 1,
        "VISO_TYPE": 0, "GPS1_TYPE": 1,
    }
    float_params = frozenset({"GUID_TIMEOUT", "FS_GCS_TIMEOUT", "WPNAV_SPEED", "WPNAV_SPEED_UP", "WPNAV_SPEED_DN",
                              "LAND_SPEED", "RTL_ALT", "MOT_THST_HOVER", "WPNAV_ACCEL_Z"})
    # The climb-rate demand's response, fitted to the recorded climb steps (ardupilot-copter
    # README, "Climb-rate steps"): unit-gain second order with dead time, its acceleration
    # limited to WPNAV_ACCEL_Z. The dead time here is the fitted 0.075 s less the motor lag
    # the throttle then goes through.
    VZ_DELAY_S, VZ_WN, VZ_ZETA = 0.035, 3.6, 0.59
    MODES = {0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL", 9: "LAND",
             16: "POSHOLD", 17: "BRAKE", 20: "GUIDED_NOGPS", 21: "SMART_RTL"}
    GUIDED_MODES = (4, 20)
    NEEDS_POSITION = (3, 4, 5, 6, 16, 17, 21)
    NOT_ARMABLE = (3, 6, 9, 21)
    default_streams: dict[int, float] = {}

    def __init__(self, cfg: AutopilotConfig) -> None:
        super().__init__(cfg)
        self.params["SYSID_THISMAV"] = cfg.sysid
        self.custom_mode = 0  # STABILIZE
        self.origin_set = False
        self.extnav_fused = False
        self.guided_timed_out = False
        self.takeoff_alt: float | None = None
        self.rtl_phase = ""
        self._landed_since_arm: float | None = None
        self.gcs_failsafe = False
        self._az_ref = 0.0  # m/s^2, the climb reference's acceleration
        self._vz_hist: list[tuple[float, float]] = []  # (t, climb demand): its dead time

    @property
    def mode_name(self) -> str:
        return self.MODES.get(self.custom_mode, str(self.custom_mode))

    def hover_estimate(self) -> float:
        return self.p("MOT_THST_HOVER")

    def climb(self, vz_des: float, dt: float) -> float:
        """Throttle (0..1) for a climb rate (m/s, up), as ArduCopter's position controller
        answers one: the demand through a dead time and a second-order reference (VZ_*),
        acceleration-limited to WPNAV_ACCEL_Z (cm/s^2); the throttle follows the reference with
        its acceleration as feed-forward plus a PI on the speed error (tilt compensated)."""
        s = self.state
        if not self.flying and vz_des <= 0.0:
            self.vz_int = self.vz_cmd = self._az_ref = 0.0
            self._vz_hist.clear()
            return 0.08
        self._vz_hist.append((self.t, vz_des))
        while len(self._vz_hist) > 1 and self._vz_hist[1][0] <= self.t - self.VZ_DELAY_S + 1e-12:
            self._vz_hist.pop(0)
        vz_in = self._vz_hist[0][1]
        a_max = self.p("WPNAV_ACCEL_Z") / 100.0
        jerk = self.VZ_WN ** 2 * (vz_in - self.vz_cmd) - 2.0 * self.VZ_ZETA * self.VZ_WN * self._az_ref
        self._az_ref = _clamp(self._az_ref + jerk * dt, -a_max, a_max)
        self.vz_cmd += self._az_ref * dt
        hover = self.hover_estimate()
        k = hover / G
        err = self.vz_cmd - s.velocity[2]
        self.vz_int = _clamp(self.vz_int + 3.0 * k * err * dt, -0.3, 0.3)
        tilt = max(0.5, math.cos(s.roll) * math.cos(s.pitch))
        return _clamp((hover + k * (self._az_ref + 5.0 * err) + self.vz_int) / tilt, 0.0, 1.0)

    def position_ok(self) -> bool:
        if not self.ready:
            return False
        src = int(self.p("EK3_SRC1_POSXY"))
        if src == 6:
            return self.extnav_fused
        return src == 3 and int(self.p("GPS1_TYPE")) != 0

    def heartbeat(self):
        base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.custom_mode in self.GUIDED_MODES or self.custom_mode in (3, 6, 21):
            base |= mav.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.armed:
            base |= mav.MAV_MODE_FLAG_SAFETY_ARMED
        status = mav.MAV_STATE_CRITICAL if self.gcs_failsafe else (
            mav.MAV_STATE_ACTIVE if self.armed else mav.MAV_STATE_STANDBY)
        return mav.MAVLink_heartbeat_message(mav.MAV_TYPE_QUADROTOR, self.autopilot_id, base, self.custom_mode,
                                             status, 3)

    def health_ok(self) -> bool:
        return self.ready

    # --- inbound -------------------------------------------------------

    def origin(self, msg) -> list:
        if self.origin_set:
            return []
        self.origin_set = True
        return [self.say("EKF3 IMU0 origin set"),
                mav.MAVLink_gps_global_origin_message(msg.latitude, msg.longitude, msg.altitude, int(self.t * 1e6))]

    def attitude_target(self, msg, now: float) -> list:
        if self.custom_mode not in self.GUIDED_MODES:
            self.counters["setpoints_rejected"] += 1
            return []
        if msg.type_mask & 64:  # THROTTLE_IGNORE: guided re-initialises (hold)
            self.counters["setpoints_rejected"] += 1
            self._enter_mode(self.custom_mode)
            return []
        sp = self._parse_setpoint(msg, now)
        if sp is None:
            self.counters["setpoints_rejected"] += 1
            return []
        if not sp.attitude_used and not sp.rates_used:
            self.counters["setpoints_rejected"] += 1
            return []
        self.counters["setpoints_accepted"] += 1
        self.sp = sp
        self.guided_timed_out = False
        self.takeoff_alt = None
        return []

    # --- commands ------------------------------------------------------

    def arm(self, src, force: bool) -> list:
        cmd = mav.MAV_CMD_COMPONENT_ARM_DISARM
        if self.armed:
            return [self.ack(cmd, ACCEPTED, src)]
        if not force:
            if not self.ready:
                return [self.say("PreArm: AHRS: waiting for home", mav.MAV_SEVERITY_CRITICAL),
                        self.ack(cmd, FAILED, src)]
            if self.custom_mode in self.NOT_ARMABLE:
                return [self.say("Arm: Mode not armable", mav.MAV_SEVERITY_CRITICAL), self.ack(cmd, FAILED, src)]
            if self.custom_mode in self.NEEDS_POSITION and not self.position_ok():
                return [self.say("PreArm: Need Position Estimate", mav.MAV_SEVERITY_CRITICAL),
                        self.ack(cmd, FAILED, src)]
        self._do_arm()
        self._landed_since_arm = self.t
        self._enter_mode(self.custom_mode)
        return [self.ack(cmd, ACCEPTED, src)]

    def disarm(self, src, force: bool) -> list:
        cmd = mav.MAV_CMD_COMPONENT_ARM_DISARM
        if self.armed and self.flying and not force:
            return [self.ack(cmd, FAILED, src)]
        self._do_disarm()
        return [self.ack(cmd, ACCEPTED, src)]

    def _change_mode(self, mode: int) -> int:
        if mode not in self.MODES:
            return UNSUPPORTED
        if self.armed and mode in self.NEEDS_POSITION and not self.position_ok():
            self.pending.append((self.t, self.say(f"Mode change to {self.MODES[mode]} failed: requires position",
                                                  mav.MAV_SEVERITY_WARNING)))
            return FAILED
        self._enter_mode(mode)
        return ACCEPTED

    def _enter_mode(self, mode: int) -> None:
        self.custom_mode = mode
        self.sp = None
        self.guided_timed_out = False
        self.takeoff_alt = None
        self.rtl_phase = "climb"
        self.capture_hold()

    def set_mode(self, p: tuple, src) -> list:
        result = self._change_mode(int(p[1])) if int(p[0]) & 1 else UNSUPPORTED
        return [self.ack(mav.MAV_CMD_DO_SET_MODE, result, src)]

    def set_mode_legacy(self, base_mode: int, custom_mode: int, src) -> list:
        result = self._change_mode(custom_mode) if base_mode & 1 else UNSUPPORTED
        return [self.ack(11, result, src)]

    def takeoff(self, p: tuple, src) -> list:
        """GUIDED only, armed, landed, with a position estimate: climb to param7 m above home."""
        cmd = mav.MAV_CMD_NAV_TAKEOFF
        if self.custom_mode != 4 or not self.armed or self.flying or not self.position_ok():
            return [self.ack(cmd, FAILED, src)]
        self.sp = None
        self.takeoff_alt = self.cfg.home[2] + max(0.5, p[6] if math.isfinite(p[6]) else 1.0)
        self.capture_hold()
        return [self.ack(cmd, ACCEPTED, src)]

    def land(self, p: tuple, src) -> list:
        self._enter_mode(9)
        return [self.ack(mav.MAV_CMD_NAV_LAND, ACCEPTED, src)]

    # --- control -------------------------------------------------------

    def control(self, dt: float, out: list) -> Demand:
        mode = self.custom_mode
        up, dn = self.p("WPNAV_SPEED_UP") / 100.0, self.p("WPNAV_SPEED_DN") / 100.0
        tilt = math.radians(self.p("ANGLE_MAX") / 100.0)
        if mode in self.GUIDED_MODES:
            sp = self.sp
            if sp is not None and self.t - sp.t > self.p("GUID_TIMEOUT"):
                # Timeout: level at the present yaw, climb rate zero.
                self.sp = sp = None
                self.guided_timed_out = True
                self.capture_hold()
            if sp is not None:
                if sp.rates_used and not sp.attitude_used:
                    sp.roll += sp.body_rates[0] * dt
                    sp.pitch += sp.body_rates[1] * dt
                    sp.yaw = frames.wrap_pi(sp.yaw + sp.yaw_rate * dt)
                roll, pitch = _clamp(sp.roll, -tilt, tilt), _clamp(sp.pitch, -tilt, tilt)
                if int(self.p("GUID_OPTIONS")) & 8:
                    throttle = _clamp(sp.thrust, 0.0, 1.0)
                    if not self.flying and throttle < 0.1:
                        throttle = 0.08
                else:
                    t = _clamp(sp.thrust, 0.0, 1.0)
                    vz = (t - 0.5) * 2.0 * up if t >= 0.5 else -(0.5 - t) * 2.0 * dn
                    throttle = self.climb(vz, dt)
                return Demand(roll, pitch, sp.yaw, sp.yaw_rate if sp.rates_used else 0.0, throttle,
                              yaw_rates_only=sp.rates_used and not sp.attitude_used)
            if self.takeoff_alt is not None:
                roll, pitch = self.goto(self.hold_pos, 1.0)
                if not self.flying:
                    roll = pitch = 0.0
                return Demand(roll, pitch, self.hold_yaw, 0.0, self.climb(self.alt_rate(self.takeoff_alt, up, dn), dt))
            if mode == 4 and self.position_ok() and self.flying:
                roll, pitch = self.goto(self.hold_pos, 1.0)
                return Demand(roll, pitch, self.hold_yaw, 0.0, self.climb(self.alt_rate(self.hold_alt, up, dn), dt))
            return Demand(0.0, 0.0, self.hold_yaw, 0.0, self.climb(0.0, dt))
        if mode in (3, 5, 16, 17):  # hold position and altitude
            roll, pitch = self.goto(self.hold_pos, 1.0) if self.flying else (0.0, 0.0)
            return Demand(roll, pitch, self.hold_yaw, 0.0, self.climb(self.alt_rate(self.hold_alt, up, dn), dt))
        if mode == 2:  # ALT_HOLD without sticks: level, climb zero
            return Demand(0.0, 0.0, self.hold_yaw, 0.0, self.climb(0.0, dt))
        land_speed = self.p("LAND_SPEED") / 100.0
        if mode == 9:
            roll, pitch = self.goto(self.hold_pos, 1.0) if self.flying else (0.0, 0.0)
            return Demand(roll, pitch, self.hold_yaw, 0.0, self.climb(-land_speed if self.flying else 0.0, dt))
        if mode in (6, 21):
            return self._rtl(dt, up, dn, land_speed)
        # STABILIZE / ACRO with no pilot: level, throttle stick at zero.
        return Demand(0.0, 0.0, self.hold_yaw, 0.0, 0.0 if self.flying else 0.08)

    def _rtl(self, dt: float, up: float, dn: float, land_speed: float) -> Demand:
        s, home = self.state, self.cfg.home
        rtl_alt = max(home[2] + self.p("RTL_ALT") / 100.0, self.hold_alt)
        if not self.flying and self.rtl_phase != "land":
            self.rtl_phase = "land"
        if self.rtl_phase == "climb":
            if s.position[2] >= rtl_alt - 0.2:
                self.rtl_phase = "return"
            return Demand(0.0, 0.0, self.hold_yaw, 0.0, self.climb(self.alt_rate(rtl_alt, up, dn), dt))
        if self.rtl_phase == "return":
            roll, pitch = self.goto(home, self.p("WPNAV_SPEED") / 100.0)
            if math.hypot(home[0] - s.position[0], home[1] - s.position[1]) < 0.3 and math.hypot(*s.velocity[:2]) < 0.3:
                self.rtl_phase = "land"
            return Demand(roll, pitch, self.hold_yaw, 0.0, self.climb(self.alt_rate(rtl_alt, up, dn), dt))
        roll, pitch = self.goto(home, 1.0) if self.flying else (0.0, 0.0)
        return Demand(roll, pitch, self.hold_yaw, 0.0, self.climb(-land_speed if self.flying else 0.0, dt))

    def on_touchdown(self, out: list) -> None:
        self._landed_since_arm = self.t
        if self.armed and self.custom_mode in (6, 9, 21):
            self._do_disarm()
            self.gcs_failsafe = False

    def on_takeoff(self, out: list) -> None:
        self._landed_since_arm = None

    def supervise(self, out: list) -> None:
        # External navigation becomes "used" after steady mocap.
        if (not self.extnav_fused and int(self.p("EK3_SRC1_POSXY")) == 6 and int(self.p("VISO_TYPE")) > 0
                and self.ready and self.mocap_steady()
                and (self.origin_set or not self.cfg.extnav_requires_origin)
                and self.t - self._mocap_steady_since >= self.cfg.extnav_settle_s):
            self.extnav_fused = True
            out.append(self.say("EKF3 IMU0 is using external nav data"))
        # Auto-disarm on the ground.
        delay = self.p("DISARM_DELAY")
        if self.armed and not self.flying and delay > 0 and self._landed_since_arm is not None:
            if self.t - self._landed_since_arm >= delay and (self.sp is None or self.sp.thrust <= 0.5):
                self._do_disarm()
        # GCS failsafe (only if enabled, as on the real one).
        if (self.armed and self.flying and int(self.p("FS_GCS_ENABLE")) and not self.gcs_failsafe
                and self.t - self.last_gcs_heartbeat > self.p("FS_GCS_TIMEOUT")):
            self.gcs_failsafe = True
            out.append(self.say("GCS Failsafe On", mav.MAV_SEVERITY_CRITICAL))
            # FS_GCS_ENABLE 5 (and 4 without SmartRTL's path) lands; the RTL ones need a
            # position estimate, else they land too (as on the real one)
            rtl = int(self.p("FS_GCS_ENABLE")) in (1, 2, 3, 6) and self.position_ok()
            self._enter_mode(6 if rtl else 9)

    def build_extra(self, mid: int, m: QuadState, t_ms: int):
        if mid == EKF_STATUS_REPORT:
            flags = 0x1 | 0x2 | 0x4 | 0x20 if self.ready else 0x80
            if self.position_ok():
                flags |= 0x8 | 0x10 | 0x100 | 0x200
            return mav.MAVLink_ekf_status_report_message(flags, 0.01, 0.01, 0.01, 0.01, 0.0)
        if mid == GPS_RAW_INT:
            gps = int(self.p("GPS1_TYPE")) != 0
            fix = 3 if (gps and self.ready) else (1 if gps else 0)
            lat, lon, alt = self.geodetic(m.position)
            return mav.MAVLink_gps_raw_int_message(int(self.t * 1e6), fix, int(lat * 1e7), int(lon * 1e7),
                                                   int(alt * 1000), 70, 90, 0, 0, 12 if fix == 3 else 0)
        return None


# ===========================================================================
# PX4
# ===========================================================================


def px4_mode(main: int, sub: int = 0) -> int:
    """PX4 custom_mode: main mode in byte 2, sub mode in byte 3."""
    return (main << 16) | (sub << 24)


PX4_LOITER, PX4_RTL, PX4_LAND, PX4_TAKEOFF = px4_mode(4, 3), px4_mode(4, 5), px4_mode(4, 6), px4_mode(4, 2)
PX4_MISSION, PX4_OFFBOARD = px4_mode(4, 4), px4_mode(6)
PX4_NAMES = {px4_mode(1): "MANUAL", px4_mode(2): "ALTCTL", px4_mode(3): "POSCTL", PX4_TAKEOFF: "AUTO.TAKEOFF",
             PX4_LOITER: "AUTO.LOITER", PX4_MISSION: "AUTO.MISSION", PX4_RTL: "AUTO.RTL", PX4_LAND: "AUTO.LAND",
             px4_mode(5): "ACRO", PX4_OFFBOARD: "OFFBOARD", px4_mode(7): "STABILIZED"}
PX4_MANUAL_NAMES = {1: "Manual", 2: "Altitude", 3: "Position", 5: "Acro", 7: "Stabilized", 8: "Rattitude"}


class PX4(Autopilot):
    """PX4 with SIH as observed (TECHNICAL_NOTES 7.3, 7.3a)."""

    kind = "px4"
    autopilot_id = mav.MAV_AUTOPILOT_PX4
    version = (1 << 24) | (16 << 16) | (0 << 8) | mav.FIRMWARE_VERSION_TYPE_OFFICIAL
    capabilities = (mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mav.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                    | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                    | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                    | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)
    default_params = {
        "MAV_SYS_ID": 1, "COM_OF_LOSS_T": 1.0, "COM_OBL_RC_ACT": 0, "NAV_RCL_ACT": 2, "COM_DISARM_PRFLT": 10.0,
        "COM_DISARM_LAND": 2.0, "COM_DL_LOSS_T": 10, "MPC_THR_HOVER": 0.5, "RTL_RETURN_ALT": 10.0,
        "RTL_DESCEND_ALT": 10.0, "MPC_LAND_SPEED": 0.7, "MPC_Z_VEL_MAX_UP": 3.0, "MPC_Z_VEL_MAX_DN": 1.5,
        "MPC_XY_CRUISE": 5.0, "MIS_TAKEOFF_ALT": 2.5, "MPC_TILTMAX_AIR": 45.0,
    }
    float_params = frozenset({"COM_OF_LOSS_T", "COM_DISARM_PRFLT", "COM_DISARM_LAND", "MPC_THR_HOVER",
                              "RTL_RETURN_ALT", "RTL_DESCEND_ALT", "MPC_LAND_SPEED", "MPC_Z_VEL_MAX_UP",
                              "MPC_Z_VEL_MAX_DN", "MPC_XY_CRUISE", "MIS_TAKEOFF_ALT", "MPC_TILTMAX_AIR"})
    default_streams = {SYS_STATUS: 1.0, EXTENDED_SYS_STATE: 1.0, BATTERY_STATUS: 0.5, ATTITUDE: 20.0,
                       LOCAL_POSITION_NED: 30.0, ATTITUDE_TARGET: 10.0, HOME_POSITION: 0.5,
                       GLOBAL_POSITION_INT: 5.0}
    yaw_rate_only_ok = True  # type_mask 3: quaternion + body yaw rate as feed-forward
    # Switching the setpoint type takes time on the real one (px4-sih README, yaw-rate `rate`):
    # attitude -> body rates only: the rate setpoint reaches the commanded rate 0.48-0.50 s
    # after the first rate message; back to attitude it keeps the rates another 0.15-0.46 s.
    TO_RATES_S, TO_ATTITUDE_S = 0.5, 0.3

    def __init__(self, cfg: AutopilotConfig) -> None:
        super().__init__(cfg)
        self.params["MAV_SYS_ID"] = cfg.sysid
        self.custom_mode = PX4_LOITER
        self.failsafe = False
        self._sp_last: float | None = None
        self._sp_run_start = 0.0
        self.takeoff_alt = 0.0
        self.rtl_phase = ""
        self._disarm_at: float | None = None
        self._switch: list | None = None  # [effective at (s), rates only?, latest Setpoint of the new type]
        self._fs_return: int | None = None  # the mode the heartbeat shows again after a failsafe disarm

    @property
    def mode_name(self) -> str:
        return PX4_NAMES.get(self.custom_mode, hex(self.custom_mode))

    def _encode_int(self, value: int) -> float:
        return struct.unpack("<f", struct.pack("<i", value))[0]  # PX4: bytewise

    def _decode_int(self, wire: float, ptype: int) -> int:
        if ptype == mav.MAV_PARAM_TYPE_REAL32:
            return int(round(wire))
        return struct.unpack("<i", struct.pack("<f", wire))[0]

    def hover_estimate(self) -> float:
        return self.p("MPC_THR_HOVER")

    def stream_ok(self) -> bool:
        """Offboard proof of life: setpoints > 2 Hz for more than 1 s."""
        return (self._sp_last is not None and self.t - self._sp_last < 0.5
                and self.t - self._sp_run_start > 1.0)

    def health_failure(self) -> bool:
        return self.custom_mode == PX4_OFFBOARD and not self.armed and not self.stream_ok()

    def health_ok(self) -> bool:
        return self.ready and not self.health_failure()

    def heartbeat(self):
        main = (self.custom_mode >> 16) & 0xFF
        base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        base |= (4 | 8 | 16) if main in (4, 6) else (16 | 64) if main in (1, 2, 3, 7) else 64
        if self.armed:
            base |= mav.MAV_MODE_FLAG_SAFETY_ARMED
        if self.failsafe:
            status = mav.MAV_STATE_CRITICAL
        elif self.health_failure():
            status = mav.MAV_STATE_UNINIT
        else:
            status = mav.MAV_STATE_ACTIVE if self.armed else mav.MAV_STATE_STANDBY
        return mav.MAVLink_heartbeat_message(mav.MAV_TYPE_QUADROTOR, self.autopilot_id, base, self.custom_mode,
                                             status, 3)

    def landed_state(self) -> int:
        if not self.flying:
            return mav.MAV_LANDED_STATE_ON_GROUND
        if self.custom_mode == PX4_LAND or (self.custom_mode == PX4_RTL and self.rtl_phase == "land"):
            return mav.MAV_LANDED_STATE_LANDING
        if self.custom_mode == PX4_TAKEOFF:
            return mav.MAV_LANDED_STATE_TAKEOFF
        return mav.MAV_LANDED_STATE_IN_AIR

    def attitude_target(self, msg, now: float) -> list:
        sp = self._parse_setpoint(msg, now)
        if sp is None or (not sp.attitude_used and not sp.rates_used):
            self.counters["setpoints_rejected"] += 1
            return []
        self.counters["setpoints_accepted"] += 1
        if self._sp_last is None or now - self._sp_last >= 0.5:
            self._sp_run_start = now
        self._sp_last = now
        rates_only = sp.rates_used and not sp.attitude_used
        cur = self.sp
        if cur is not None and self.armed and rates_only != (cur.rates_used and not cur.attitude_used):
            # The other setpoint type: effective only after the switch time (see TO_RATES_S).
            if self._switch is None or self._switch[1] != rates_only:
                self._switch = [now + (self.TO_RATES_S if rates_only else self.TO_ATTITUDE_S), rates_only, sp]
            else:
                self._switch[2] = sp
            return []
        self._switch = None
        self.sp = sp
        return []

    # --- commands ------------------------------------------------------

    def arm(self, src, force: bool) -> list:
        cmd = mav.MAV_CMD_COMPONENT_ARM_DISARM
        if self.armed:
            return [self.ack(cmd, ACCEPTED, src)]
        if not force and (not self.ready or self.health_failure()):
            return [self.say("Arming denied: Resolve system health failures first", mav.MAV_SEVERITY_CRITICAL),
                    self.ack(cmd, TEMPORARILY_REJECTED, src)]
        live = self.sp  # arming in OFFBOARD keeps the live setpoint stream (PX4 does)
        self._do_arm()
        self.sp = live
        self._disarm_at = None
        self.capture_hold()
        return [self.ack(cmd, ACCEPTED, src), self.say("Armed by external command")]

    def disarm(self, src, force: bool) -> list:
        cmd = mav.MAV_CMD_COMPONENT_ARM_DISARM
        if self.armed and self.flying and not force:
            return [self.say("Disarming denied: not landed", mav.MAV_SEVERITY_CRITICAL), self.ack(cmd, DENIED, src)]
        was = self.armed
        self._do_disarm()
        return [self.ack(cmd, ACCEPTED, src)] + ([self.say("Disarmed by external command")] if was else [])

    def _commander(self, result: int, src, texts=()) -> None:
        """The commander's (second) ack, a moment after the mavlink module's."""
        due = self.t + self.cfg.commander_delay_s
        for text in texts:
            self.pending.append((due, self.say(text, mav.MAV_SEVERITY_CRITICAL)))
        self.pending.append((due, self.ack(mav.MAV_CMD_DO_SET_MODE, result, src)))

    def _request_mode(self, main: int, sub: int, src) -> None:
        if main == 6:
            if self.stream_ok() or not self.armed:
                self._enter(PX4_OFFBOARD)
                self._commander(ACCEPTED, src)
            else:
                self._commander(TEMPORARILY_REJECTED, src, ["Switching to Offboard is currently not available"])
            return
        if main == 4 and sub in (2, 3, 4, 5, 6):
            mode = px4_mode(4, sub)
            if sub == 2:
                self.takeoff_alt = self.cfg.home[2] + self.p("MIS_TAKEOFF_ALT")
            self._enter(mode)
            self._commander(ACCEPTED, src)
            return
        if main in PX4_MANUAL_NAMES:  # no manual control input on a SITL link
            self._commander(TEMPORARILY_REJECTED, src,
                            [f"Switching to {PX4_MANUAL_NAMES[main]} is currently not available"])
            return
        self._commander(DENIED, src)

    def _enter(self, mode: int) -> None:
        if mode != self.custom_mode:
            self.capture_hold()
            self.rtl_phase = "climb"
        self.custom_mode = mode

    def set_mode(self, p: tuple, src) -> list:
        self._request_mode(int(p[1]), int(p[2]), src)
        return [self.ack(mav.MAV_CMD_DO_SET_MODE, ACCEPTED, src)]

    def set_mode_legacy(self, base_mode: int, custom_mode: int, src) -> list:
        self._request_mode((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF, src)
        return []

    def takeoff(self, p: tuple, src) -> list:
        """Armed only: AUTO.TAKEOFF to param7 m above home (NaN: MIS_TAKEOFF_ALT), then loiter."""
        cmd = mav.MAV_CMD_NAV_TAKEOFF
        if not self.armed:
            return [self.ack(cmd, TEMPORARILY_REJECTED, src)]
        alt = p[6] - self.cfg.origin_lat_lon_alt[2] if math.isfinite(p[6]) and p[6] > 100.0 else (
            p[6] if math.isfinite(p[6]) else self.p("MIS_TAKEOFF_ALT"))
        self._enter(PX4_TAKEOFF)
        self.takeoff_alt = self.cfg.home[2] + max(0.5, alt)
        return [self.ack(cmd, ACCEPTED, src)]

    def land(self, p: tuple, src) -> list:
        self._enter(PX4_LAND)
        return [self.ack(mav.MAV_CMD_NAV_LAND, ACCEPTED, src)]

    # --- control -------------------------------------------------------

    def control(self, dt: float, out: list) -> Demand:
        s, mode = self.state, self.custom_mode
        up, dn = self.p("MPC_Z_VEL_MAX_UP"), self.p("MPC_Z_VEL_MAX_DN")
        if mode == PX4_OFFBOARD:
            if self._switch is not None and self.t >= self._switch[0]:
                self.sp, self._switch = self._switch[2], None
            sp = self.sp
            if sp is None or self._sp_last is None or self.t - self._sp_last > self.p("COM_OF_LOSS_T"):
                self._failsafe(out)
                return self.control(dt, out)
            if sp.rates_used and not sp.attitude_used:
                sp.roll += sp.body_rates[0] * dt
                sp.pitch += sp.body_rates[1] * dt
                sp.yaw = frames.wrap_pi(sp.yaw + sp.yaw_rate * dt)
            tilt = math.radians(self.p("MPC_TILTMAX_AIR"))
            return Demand(_clamp(sp.roll, -tilt, tilt), _clamp(sp.pitch, -tilt, tilt), sp.yaw,
                          sp.yaw_rate if sp.rates_used else 0.0, _clamp(sp.thrust, 0.0, 1.0))
        if mode == PX4_TAKEOFF:
            if s.position[2] >= self.takeoff_alt - 0.1:
                self._enter(PX4_LOITER)
                self.hold_alt = self.takeoff_alt
            return self._hold(self.takeoff_alt, dt, up, dn)
        if mode == PX4_LAND:
            return self._descend(self.hold_pos, dt)
        if mode == PX4_RTL:
            home = self.cfg.home
            rtl_alt = max(home[2] + self.p("RTL_RETURN_ALT"), self.hold_alt)
            if not self.flying:
                self.rtl_phase = "land"
            if self.rtl_phase == "climb":
                if s.position[2] >= rtl_alt - 0.2:
                    self.rtl_phase = "return"
                return Demand(0.0, 0.0, self.hold_yaw, 0.0, self.climb(self.alt_rate(rtl_alt, up, dn), dt))
            if self.rtl_phase == "return":
                roll, pitch = self.goto(home, self.p("MPC_XY_CRUISE"))
                if math.hypot(home[0] - s.position[0], home[1] - s.position[1]) < 0.3 and \
                        math.hypot(*s.velocity[:2]) < 0.3:
                    self.rtl_phase = "land"
                return Demand(roll, pitch, self.hold_yaw, 0.0, self.climb(self.alt_rate(rtl_alt, up, dn), dt))
            return self._descend(home, dt)
        # AUTO.LOITER / MISSION (no mission): hold; on the ground stay there.
        if not self.flying:
            return Demand(0.0, 0.0, self.hold_yaw, 0.0, self.climb(0.0, dt))
        return self._hold(self.hold_alt, dt, up, dn)

    def _hold(self, alt: float, dt: float, up: float, dn: float) -> Demand:
        roll, pitch = self.goto(self.hold_pos, 2.0) if self.flying else (0.0, 0.0)
        return Demand(roll, pitch, self.hold_yaw, 0.0, self.climb(self.alt_rate(alt, up, dn), dt))

    def _descend(self, xy, dt: float) -> Demand:
        roll, pitch = self.goto(xy, 1.0) if self.flying else (0.0, 0.0)
        return Demand(roll, pitch, self.hold_yaw, 0.0, self.climb(-self.p("MPC_LAND_SPEED") if self.flying else 0.0, dt))

    def _failsafe(self, out: list) -> None:
        """Offboard setpoints lost for COM_OF_LOSS_T: with no RC (COM_OBL_RC_ACT 0) the real one
        lands in place (AUTO.LAND, px4-sih README "Setpoint loss"; no RTL, no climb)."""
        self.failsafe = True
        out.append(self.say("Failsafe activated", mav.MAV_SEVERITY_CRITICAL))
        self._fs_return = self.custom_mode
        self._enter(PX4_LAND)
        self.sp = None
        self._switch = None

    def on_takeoff(self, out: list) -> None:
        out.append(self.say("Takeoff detected"))

    def on_touchdown(self, out: list) -> None:
        out.append(self.say("Landing detected"))
        if self.armed and self.p("COM_DISARM_LAND") > 0:
            self._disarm_at = self.t + self.p("COM_DISARM_LAND")

    def supervise(self, out: list) -> None:
        if self.armed and self._disarm_at is not None and self.t >= self._disarm_at:
            self._disarm_at = None
            if not self.flying:
                self._do_disarm()
                out.append(self.say("Disarmed by landing"))
        if (self.armed and not self._took_off_since_arm and self.p("COM_DISARM_PRFLT") > 0
                and self.t - self.arm_time >= self.p("COM_DISARM_PRFLT")):
            self._do_disarm()
            out.append(self.say("Disarmed by auto preflight disarming"))

    def _do_disarm(self) -> None:
        super()._do_disarm()
        self._disarm_at = None
        if self.failsafe and self._fs_return is not None:
            self.custom_mode = self._fs_return  # the heartbeat shows OFFBOARD again after the landing
        self._fs_return = None
        self.failsafe = False


def make_autopilot(kind: str, cfg: AutopilotConfig) -> Autopilot:
    """The personality called ``kind`` ("ardupilot" or "px4")."""
    if kind == "ardupilot":
        return ArduCopter(cfg)
    if kind == "px4":
        return PX4(cfg)
    raise ValueError(f"unknown autopilot {kind!r}: expected 'ardupilot' or 'px4'")
