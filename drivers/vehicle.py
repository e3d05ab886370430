"""One asyncio ``Vehicle`` for every rotary-wing autopilot (ArduPilot and PX4 dialects).

Each capability is one awaitable method; every failure is a typed error from
:mod:`drivers.errors` that names the command, the result and the system.

Stream safety (``attitude_stream``): the producer pushes one :class:`AttitudeCommand` per
tick with ``stream.send(cmd)``, which encodes and sends it at once. A watchdog fires one
period plus ``slack`` of a period (default 1.0: the hold starts at most one period after
the setpoint that did not come) after the last setpoint; if nothing new
came, or the producer raised, or a setpoint was stale (``now - cmd.t`` above one period)
or repeated (``cmd.t`` not after the last one), the stream stops for good and puts the
vehicle in its hold: ArduPilot gets a level, current-yaw, climb-0 setpoint (repeated at
the stream rate while the stream's block is still open, fresh each time); PX4 is switched
to its hold mode (AUTO.LOITER). ``stream.fault`` says why, ``send`` then raises
:class:`StreamStopped`. A setpoint is sent once, never repeated.
"""

from __future__ import annotations

import asyncio
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, AsyncIterator, Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from groundstation import frames
from groundstation.types import AttitudeCommand, GimbalAttitude, Pose, Quat, VehicleStatus

from groundstation.drivers import ardupilot, px4
from groundstation.drivers.errors import (CommandError, CommandTimeout, ConnectError, DriverError, DuplicateSystemError,
                            LinkLostError, ModeError, ParamError, StreamStopped)
from groundstation.drivers.link import (CommandAck, DuplicateSystem, Event, Heartbeat, LinkBack, LinkLost,
                          Message, AUTOPILOT_NAMES)
from groundstation.drivers.settings import VehicleSettings, load_settings
from groundstation.drivers.transport import TlogSpec, Transport

log = logging.getLogger("groundstation.drivers.vehicle")

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_IN_PROGRESS = 5
MAV_TYPE_CAMERA = 30
MAV_CMD = mavlink  # constants: mavlink.MAV_CMD_*

#: Telemetry asked with SET_MESSAGE_INTERVAL: (message id, fast?)
STREAMS = (
    (mavlink.MAVLINK_MSG_ID_ATTITUDE, True),
    (mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET, True),
    (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, True),
    (mavlink.MAVLINK_MSG_ID_SYS_STATUS, False),
    (mavlink.MAVLINK_MSG_ID_BATTERY_STATUS, False),
    (mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, False),
)


@dataclass
class _Telemetry:
    armed: bool = False
    custom_mode: int = 0
    base_mode: int = 0
    system_status: int = 0
    mode: str = ""
    battery: float | None = None
    voltage: float | None = None
    attitude: Quat = (1.0, 0.0, 0.0, 0.0)
    attitude_t: float | None = None
    yaw_enu: float | None = None
    attitude_target: Quat | None = None
    landed: bool | None = None
    position_ned: tuple[float, float, float] | None = None
    last_t: float = 0.0
    # Confirmed flight state (transport clock, s): when the autopilot's last heartbeat
    # and EXTENDED_SYS_STATE came, and when our last arm/disarm and land commands were
    # acknowledged. A heartbeat older than a command may still show the state before it
    # (PX4 sends its heartbeat at 1 Hz: "disarmed" 4 ms after the arm ack).
    heartbeat_t: float | None = None
    heartbeat_armed: bool = False
    ext_state_t: float | None = None
    arm_command_t: float = -math.inf
    land_command_t: float = -math.inf
    gimbal: GimbalAttitude | None = None


class Vehicle:
    """One vehicle (one MAVLink system) on a :class:`Transport`."""

    def __init__(self, transport: Transport, sysid: int, compid: int, dialect: Any,
                 settings: VehicleSettings, owns_transport: bool, autopilot: int) -> None:
        self.transport = transport
        self.sysid = sysid
        self.compid = compid
        self.dialect = dialect
        self.settings = settings
        self.autopilot_id = autopilot
        self.camera_compid: int | None = None
        self.vehicle_type = 0  # MAV_TYPE of the autopilot's heartbeat
        self._owns = owns_transport
        self._clock = transport.clock
        self._t0 = self._clock()
        self.tel = _Telemetry()
        self.link_ok = True
        self.lost_silence: float | None = None
        self.duplicate: str | None = None
        self.closed = False
        self.rates: dict[str, int] = {}  # message counts by type, for the bench
        self.statustexts: list[tuple[float, int, str]] = []
        self.params: dict[str, tuple[float, int]] = {}
        self.messages: dict[str, Any] = {}  # the last message of each type
        self._ack_queues: dict[int, asyncio.Queue] = {}
        self._cmd_locks: dict[int, asyncio.Lock] = {}
        self._param_waiters: dict[str, list[asyncio.Future]] = {}
        self._msg_waiters: dict[str, list[asyncio.Future]] = {}
        self._hb_changed = asyncio.Event()
        self._status_queues: list[asyncio.Queue] = []
        self._stream: AttitudeStream | None = None
        self.impostors: list[str] = []  # the last 10 impostor sources' reports, newest last
        self.impostor_count = 0  # impostor sources reported since connect
        transport.pin(sysid)
        self._unsub = transport.subscribe(sysid, self._on_event)

    # ------------------------------------------------------------------ connect

    @classmethod
    async def connect(cls, url: "str | Transport", *, system_id: int | None = None, dialect: str | None = None,
                      config_dir: str | Path | None = None, timeout: float = 10.0, baud: int = 115200,
                      settings: VehicleSettings | None = None, setup: bool = True,
                      tlog: TlogSpec | None = None) -> "Vehicle":
        """Open ``url`` (or use a shared :class:`Transport`), wait for the first autopilot
        heartbeat (of ``system_id``, or the first heard), pick the dialect (``dialect``, the
        config's ``dialect.force``, else HEARTBEAT.autopilot), ask for telemetry and read the
        parameters the encoders need. ``tlog``: record the link an opened ``url`` (not a
        shared transport, which has its own) to a .tlog (vehicle.toml ``link.tlog``)."""
        settings = settings or load_settings(config_dir)
        if isinstance(url, Transport):
            transport, owns = url, False
        else:
            transport, owns = await Transport.open(url, baud=baud, settings=settings, tlog=tlog), True
        try:
            hb = await _first_heartbeat(transport, system_id, timeout)
            name = dialect or settings.dialect or AUTOPILOT_NAMES.get(hb.autopilot)
            if name not in ("ardupilot", "px4"):
                raise ConnectError(f"system {hb.sysid} on {transport.url}: autopilot {hb.autopilot} is "
                                   f"neither ArduPilot (3) nor PX4 (12); force one with dialect= or "
                                   f"vehicle.toml dialect.force")
            if name == "ardupilot":
                d: Any = ardupilot.ArduPilotDialect(mocap=settings.ardupilot_mocap,
                                                    hold_mode=settings.ardupilot_hold_mode)
            else:
                d = px4.PX4Dialect(mocap=settings.px4_mocap, hold_mode=settings.px4_hold_mode,
                                   warmup_s=settings.px4_offboard_warmup_s)
            vehicle = cls(transport, hb.sysid, hb.compid, d, settings, owns, hb.autopilot)
            vehicle._on_event(hb)
            dup = transport.link.systems.get(hb.sysid)
            if dup is not None and dup.refused_sources:
                # Heard before we were listening for it: the link's own message, as later.
                other = sorted(dup.refused_sources, key=str)[0]
                vehicle.duplicate = DuplicateSystem(hb.t, hb.sysid, other, dup.source).message
            if setup:
                await vehicle._setup()
            vehicle._check_usable()
            return vehicle
        except BaseException:
            if owns:
                await transport.close()
            raise

    async def _setup(self) -> None:
        fast = 1e6 / self.settings.telemetry_hz
        slow = 1e6 / self.settings.status_hz
        for msg_id, is_fast in STREAMS:
            try:
                await self.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, fast if is_fast else slow)
            except CommandError as exc:
                log.warning("telemetry %d not available: %s", msg_id, exc)
        if isinstance(self.dialect, ardupilot.ArduPilotDialect):
            d = self.dialect
            for name, attr, convert in (("GUID_OPTIONS", "thrust_is_thrust",
                                         lambda v: bool(int(v) & ardupilot.GUID_OPTIONS_THRUST_AS_THRUST)),
                                        ("GUID_TIMEOUT", "guid_timeout", float),
                                        ("WPNAV_SPEED_UP", "speed_up", ardupilot.speed_m_s),
                                        ("WPNAV_SPEED_DN", "speed_dn", ardupilot.speed_m_s),
                                        ("MOT_THST_HOVER", "hover_thrust", float),
                                        ("FS_GCS_ENABLE", "gcs_failsafe", lambda v: int(v))):
                try:
                    setattr(d, attr, convert(await self.get_param(name)))
                except ParamError as exc:
                    log.warning("system %d: %s; using %s = %r", self.sysid, exc, attr, getattr(d, attr))

    # ------------------------------------------------------------------ events

    def _on_event(self, event: Event) -> None:
        t = event.t
        tel = self.tel
        if isinstance(event, Heartbeat):
            self.rates["HEARTBEAT"] = self.rates.get("HEARTBEAT", 0) + 1
            if event.type == MAV_TYPE_CAMERA:
                self.camera_compid = event.compid
            if event.compid != self.compid or not event.is_autopilot:
                return
            tel.armed = tel.heartbeat_armed = event.armed
            tel.heartbeat_t = t
            self.vehicle_type = event.type
            tel.custom_mode = event.custom_mode
            tel.base_mode = event.base_mode
            tel.system_status = event.system_status
            tel.mode = self.dialect.mode_name(event.custom_mode) if hasattr(self, "dialect") else ""
            self._hb_changed.set()
        elif isinstance(event, CommandAck):
            self.rates["COMMAND_ACK"] = self.rates.get("COMMAND_ACK", 0) + 1
            queue = self._ack_queues.get(event.command)
            if queue is not None:
                queue.put_nowait(event)
            return
        elif isinstance(event, Message):
            self._on_message(event.msg, t)
        elif isinstance(event, LinkLost):
            self.link_ok = False
            self.lost_silence = event.silence
            err = LinkLostError(self.sysid, event.silence, self.settings.link_loss_s)
            log.error("%s", err)
            for queue in self._ack_queues.values():
                queue.put_nowait(err)
            for waiters in list(self._param_waiters.values()) + list(self._msg_waiters.values()):
                for fut in waiters:
                    if not fut.done():
                        fut.set_exception(err)
            if self._stream is not None:
                self._stream._stop(f"link lost: {err}")
        elif isinstance(event, LinkBack):
            self.link_ok = True
            log.warning("system %d: link back after %.1f s", self.sysid, event.silence)
        elif isinstance(event, DuplicateSystem):
            # Another source claims our system id after we pinned it (we only exist once the
            # vehicle is known): an impostor or a misconfigured twin. Counted and reported
            # (the link state says it once per source); the stream, the commands and land go
            # on to the pinned vehicle. Stopping here would let one spoofed packet take the
            # drone from its pilot. (Ambiguity at connect time refuses in connect().)
            self.impostors.append(event.message)
            del self.impostors[:-10]
            self.impostor_count += 1
            return
        else:
            return
        tel.last_t = t
        self._notify()

    def _on_message(self, msg: Any, t: float) -> None:
        mtype = msg.get_type()
        self.rates[mtype] = self.rates.get(mtype, 0) + 1
        self.messages[mtype] = msg
        tel = self.tel
        if mtype == "ATTITUDE":
            q_ned = frames.q_from_euler(msg.roll, msg.pitch, msg.yaw)
            tel.attitude = frames.q_ned_frd_to_enu_flu(q_ned)
            tel.yaw_enu = frames.yaw_ned_to_enu(msg.yaw)
            tel.attitude_t = t
        elif mtype == "ATTITUDE_TARGET":
            q = tuple(float(c) for c in msg.q)
            if abs(sum(c * c for c in q) - 1.0) < 1e-2:
                tel.attitude_target = frames.q_ned_frd_to_enu_flu(q)
        elif mtype == "SYS_STATUS":
            if msg.voltage_battery not in (0xFFFF,):
                tel.voltage = msg.voltage_battery / 1000.0
            if msg.battery_remaining >= 0 and "BATTERY_STATUS" not in self.messages:
                tel.battery = msg.battery_remaining / 100.0
        elif mtype == "BATTERY_STATUS":
            if msg.battery_remaining >= 0:
                tel.battery = msg.battery_remaining / 100.0
        elif mtype == "EXTENDED_SYS_STATE":
            tel.landed = {1: True, 2: False, 3: False, 4: False}.get(msg.landed_state)
            tel.ext_state_t = t
            if tel.landed is False:
                tel.armed = True  # in the air, taking off or landing: the motors run
        elif mtype == "GIMBAL_DEVICE_ATTITUDE_STATUS":
            q = tuple(float(c) for c in msg.q)
            if all(math.isfinite(c) for c in q) and abs(sum(c * c for c in q) - 1.0) < 1e-2:
                roll, pitch, yaw_frd = frames.euler_from_q(q)  # NED/FRD: pitch up +, yaw to the right
                flags = msg.flags
                earth = bool(flags & mavlink.GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME) or (
                    not flags & mavlink.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME
                    and bool(flags & mavlink.GIMBAL_DEVICE_FLAGS_YAW_LOCK))
                yaw = frames.yaw_ned_to_enu(yaw_frd) if earth else frames.wrap_pi(-yaw_frd)
                tel.gimbal = GimbalAttitude(t, pitch, roll, yaw, not earth)
        elif mtype == "LOCAL_POSITION_NED":
            tel.position_ned = (msg.x, msg.y, msg.z)
        elif mtype == "STATUSTEXT":
            self.statustexts.append((t, msg.severity, msg.text))
            del self.statustexts[:-50]
            log.info("system %d says: %s", self.sysid, msg.text)
        elif mtype == "PARAM_VALUE":
            name = msg.param_id
            value = msg.param_value
            if isinstance(self.dialect, px4.PX4Dialect):
                value = px4.decode_param(value, msg.param_type)
            self.params[name] = (float(value), msg.param_type)
            for fut in self._param_waiters.pop(name, []):
                if not fut.done():
                    fut.set_result(float(value))
        for fut in self._msg_waiters.pop(mtype, []):
            if not fut.done():
                fut.set_result(msg)

    def _notify(self) -> None:
        if not self._status_queues:
            return
        status = self.status
        for queue in self._status_queues:
            if queue.full():
                queue.get_nowait()
            queue.put_nowait(status)

    # ------------------------------------------------------------------ status

    @property
    def status(self) -> VehicleStatus:
        """The latest telemetry; ``t`` is the ground station's monotonic time now."""
        tel = self.tel
        return VehicleStatus(t=self._clock(), armed=tel.armed, mode=tel.mode, battery=tel.battery,
                             attitude=tel.attitude, link_ok=self.link_ok, voltage=tel.voltage,
                             autopilot=self.dialect.name, system_status=tel.system_status,
                             attitude_target=tel.attitude_target, landed=tel.landed,
                             landed_disarmed=self.landed_disarmed, gimbal=tel.gimbal)

    async def status_stream(self) -> AsyncIterator[VehicleStatus]:
        """Every telemetry update as a :class:`VehicleStatus` (the newest if the reader lags)."""
        queue: asyncio.Queue = asyncio.Queue(maxsize=1)
        self._status_queues.append(queue)
        try:
            while not self.closed:
                yield await queue.get()
        finally:
            self._status_queues.remove(queue)

    @property
    def mode(self) -> str:
        return self.tel.mode

    @property
    def armed(self) -> bool:
        """Armed as the vehicle last said so: its heartbeat, or EXTENDED_SYS_STATE in the
        air (newer than that heartbeat). After the arm command's ack it stays False until
        the vehicle confirms."""
        return self.tel.armed

    @property
    def landed_disarmed(self) -> bool:
        """On the ground and disarmed, confirmed by telemetry newer than our last command:
        a heartbeat newer than the last arm/disarm and land acks says disarmed; or an
        EXTENDED_SYS_STATE newer than the land ack says ON_GROUND while a heartbeat newer
        than the arm ack says disarmed. A heartbeat from before the command is not
        believed (it may be the state before the command)."""
        tel = self.tel
        if tel.armed or tel.heartbeat_armed or tel.heartbeat_t is None:
            return False
        if tel.heartbeat_t > max(tel.arm_command_t, tel.land_command_t):
            return True
        return (tel.landed is True and tel.ext_state_t is not None and tel.ext_state_t > tel.land_command_t
                and tel.heartbeat_t > tel.arm_command_t)

    def _commanded(self, ack: Any, attr: str) -> None:
        """Remember when an arm/disarm or land command was acknowledged (transport clock)."""
        t = getattr(ack, "t", None)
        setattr(self.tel, attr, max(t if isinstance(t, (int, float)) else -math.inf, self._clock()))

    @property
    def yaw(self) -> float | None:
        """The current heading (rad, ENU, CCW from east) from ATTITUDE, None before any."""
        return self.tel.yaw_enu

    def time_boot_ms(self) -> int:
        return int((self._clock() - self._t0) * 1000.0)

    # ------------------------------------------------------------------ helpers

    def _check_usable(self) -> None:
        if self.closed:
            raise DriverError(f"system {self.sysid}: the vehicle is closed")
        if self.duplicate:
            raise DuplicateSystemError(self.duplicate)
        if not self.link_ok:
            raise LinkLostError(self.sysid, self.lost_silence, self.settings.link_loss_s)

    @property
    def link_counters(self) -> dict[str, Any]:
        """The link's counters (:meth:`Transport.counters`): received, delivered, dropped by
        reason (impostor source, foreign sysid, bad CRC, garbage, ...)."""
        return self.transport.counters()

    def send_message(self, msg: Any) -> None:
        """Send any pymavlink message to this vehicle (for what the interface lacks)."""
        self.transport.send(msg, self.sysid)

    def _statustext_since(self, t: float) -> str | None:
        texts = [text for (tt, _sev, text) in self.statustexts if tt >= t - 0.2]
        return " | ".join(texts) if texts else None

    async def wait_heartbeat(self, timeout: float = 5.0) -> None:
        """Wait for the next heartbeat of this vehicle; LinkLostError if none within timeout."""
        self._hb_changed.clear()
        try:
            await asyncio.wait_for(self._hb_changed.wait(), timeout)
        except asyncio.TimeoutError:
            raise LinkLostError(self.sysid, timeout, self.settings.link_loss_s) from None

    async def wait_message(self, mtype: str, timeout: float = 2.0) -> Any:
        """The next message of type ``mtype`` from this vehicle."""
        fut = asyncio.get_running_loop().create_future()
        self._msg_waiters.setdefault(mtype, []).append(fut)
        try:
            return await asyncio.wait_for(fut, timeout)
        except asyncio.TimeoutError:
            raise DriverError(f"system {self.sysid}: no {mtype} within {timeout:g} s") from None
        finally:
            waiters = self._msg_waiters.get(mtype, [])
            if fut in waiters:
                waiters.remove(fut)

    # ------------------------------------------------------------------ commands

    async def command_long(self, command: int, p1: float = 0.0, p2: float = 0.0, p3: float = 0.0,
                           p4: float = 0.0, p5: float = 0.0, p6: float = 0.0, p7: float = 0.0, *,
                           target_component: int | None = None, timeout: float | None = None,
                           retries: int | None = None, _keep: Callable | None = None) -> CommandAck:
        """Send COMMAND_LONG, wait for its COMMAND_ACK; retry (confirmation 0, 1, 2 ...)
        after ``timeout`` s up to ``retries`` tries. Refusal -> :class:`CommandError`, no
        ack -> :class:`CommandTimeout`, link lost -> :class:`LinkLostError`."""
        self._check_usable()
        timeout = timeout or self.settings.command_timeout_s
        tries = retries or self.settings.command_retries
        comp = self.compid if target_component is None else target_component
        lock = self._cmd_locks.setdefault(command, asyncio.Lock())
        async with lock:
            queue: asyncio.Queue = asyncio.Queue()
            self._ack_queues[command] = queue
            t_start = self._clock()
            loop = asyncio.get_running_loop()
            try:
                for attempt in range(tries):
                    self.transport.send(mavlink.MAVLink_command_long_message(
                        self.sysid, comp, command, min(attempt, 255), p1, p2, p3, p4, p5, p6, p7), self.sysid)
                    deadline = loop.time() + timeout
                    while True:
                        remaining = deadline - loop.time()
                        if remaining <= 0:
                            break
                        try:
                            ack = await asyncio.wait_for(queue.get(), remaining)
                        except asyncio.TimeoutError:
                            break
                        if isinstance(ack, BaseException):
                            raise ack
                        if ack.result == MAV_RESULT_IN_PROGRESS:
                            deadline = loop.time() + timeout
                            continue
                        if ack.result == MAV_RESULT_ACCEPTED:
                            if _keep is not None:
                                await _keep(queue, t_start)
                            return ack
                        await asyncio.sleep(0.05)  # the STATUSTEXT often follows the ack
                        raise CommandError(command, ack.result, self.sysid, self._statustext_since(t_start))
                raise CommandTimeout(command, self.sysid, tries, timeout, self._statustext_since(t_start))
            finally:
                self._ack_queues.pop(command, None)

    async def arm(self) -> None:
        """Arm (COMPONENT_ARM_DISARM 1); CommandError with the vehicle's reason if refused.
        ``armed`` turns True only once the vehicle's telemetry says so."""
        ack = await self.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        self._commanded(ack, "arm_command_t")

    async def disarm(self, force: bool = False) -> None:
        """Disarm; ``force`` (param2 21196) also in flight - it drops the vehicle."""
        ack = await self.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 21196.0 if force else 0.0)
        self._commanded(ack, "arm_command_t")

    async def set_mode(self, name: str, timeout: float | None = None) -> None:
        """Switch to ``name`` (per dialect) with DO_SET_MODE and confirm it in the heartbeat.

        PX4 answers twice; any refusing ack raises, success needs the heartbeat. PX4
        OFFBOARD first needs the attitude stream running for ``offboard_warmup_s``."""
        p1, p2, p3 = self.dialect.mode_params(name)
        if isinstance(self.dialect, px4.PX4Dialect) and px4.mode_matches(name, 6 << 16):
            await self._offboard_warmup()
        confirm = timeout or self.settings.mode_confirm_s

        async def keep(queue: asyncio.Queue, t_start: float) -> None:
            loop = asyncio.get_running_loop()
            deadline = loop.time() + confirm
            while not self.dialect.mode_matches(name, self.tel.custom_mode):
                remaining = deadline - loop.time()
                if remaining <= 0:
                    raise ModeError(f"system {self.sysid}: DO_SET_MODE {name} acknowledged but the "
                                    f"heartbeat still shows {self.tel.mode} after {confirm:g} s")
                self._hb_changed.clear()
                getter = asyncio.ensure_future(queue.get())
                waiter = asyncio.ensure_future(self._hb_changed.wait())
                done, pending = await asyncio.wait({getter, waiter}, timeout=remaining,
                                                   return_when=asyncio.FIRST_COMPLETED)
                for p in pending:
                    p.cancel()
                if getter in done:
                    ack = getter.result()
                    if isinstance(ack, BaseException):
                        raise ack
                    if ack.result not in (MAV_RESULT_ACCEPTED, MAV_RESULT_IN_PROGRESS):
                        await asyncio.sleep(0.05)
                        raise CommandError(mavlink.MAV_CMD_DO_SET_MODE, ack.result, self.sysid,
                                           self._statustext_since(t_start))
            # PX4's second ack may still be on its way: give it a moment to refuse
            if isinstance(self.dialect, px4.PX4Dialect):
                try:
                    ack = await asyncio.wait_for(queue.get(), 0.05)
                    if not isinstance(ack, BaseException) and ack.result not in (0, 5):
                        raise CommandError(mavlink.MAV_CMD_DO_SET_MODE, ack.result, self.sysid,
                                           self._statustext_since(t_start))
                except asyncio.TimeoutError:
                    pass

        await self.command_long(mavlink.MAV_CMD_DO_SET_MODE, p1, p2, p3, _keep=keep)

    async def _offboard_warmup(self) -> None:
        stream = self._stream
        if stream is not None and stream.fault is None and stream.started is None:
            end = self._clock() + self.dialect.warmup_s
            while stream.started is None and stream.fault is None and self._clock() < end:
                await asyncio.sleep(0.005)  # the producer's first setpoint is on its way
        if stream is None or stream.fault is not None or stream.started is None:
            raise ModeError(f"system {self.sysid}: OFFBOARD needs setpoints streaming first (> 2 Hz for "
                            f"more than 1 s, TECHNICAL_NOTES 7.3a): open vehicle.attitude_stream(), "
                            f"send setpoints, then set_mode('OFFBOARD')")
        wait = stream.started + self.dialect.warmup_s - self._clock()
        if wait > 0:
            await asyncio.sleep(wait)
        if stream.fault is not None:
            raise StreamStopped(f"system {self.sysid}: stream stopped before OFFBOARD: {stream.fault}")

    async def takeoff(self, altitude_m: float) -> None:
        """NAV_TAKEOFF to ``altitude_m`` (m above home). ArduPilot switches to GUIDED first;
        PX4 gets MIS_TAKEOFF_ALT set and AUTO.TAKEOFF."""
        if isinstance(self.dialect, ardupilot.ArduPilotDialect):
            if not ardupilot.mode_matches("GUIDED", self.tel.custom_mode):
                await self.set_mode("GUIDED")
            await self.command_long(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, float(altitude_m))
        else:
            try:
                await self.set_param("MIS_TAKEOFF_ALT", float(altitude_m))
            except ParamError as exc:
                log.warning("%s", exc)
            await self.command_long(mavlink.MAV_CMD_NAV_TAKEOFF, math.nan, 0, 0, math.nan, math.nan,
                                    math.nan, math.nan)

    async def land(self) -> None:
        """Land here: ArduPilot LAND mode, PX4 NAV_LAND."""
        if self._stream is not None:
            self._stream._stop("land() asked", hold=False)
        if isinstance(self.dialect, ardupilot.ArduPilotDialect):
            await self.set_mode("LAND")
            self._commanded(None, "land_command_t")
        else:
            ack = await self.command_long(mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
            self._commanded(ack, "land_command_t")

    async def hold(self) -> None:
        """Hold: a running attitude stream stops into its hold; else the dialect's hold mode."""
        if self._stream is not None and self._stream.fault is None:
            self._stream._stop("hold() asked")
            await self._stream.wait_hold()
            return
        await self.set_mode(self.dialect.hold_mode)

    async def set_gimbal(self, pitch: float, yaw: float = 0.0) -> None:
        """Gimbal pitch (rad, up positive) and yaw (rad, CCW from the nose) via
        DO_GIMBAL_MANAGER_PITCHYAW (1000): degrees, yaw clockwise, vehicle frame."""
        await self.command_long(mavlink.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, math.degrees(pitch),
                                -math.degrees(yaw), math.nan, math.nan, 0, 0, 0)

    def point_gimbal(self, pitch: float, yaw: float = 0.0) -> None:
        """Stream one gimbal setpoint: pitch (rad, up positive) and yaw (rad, CCW from the
        nose, the vehicle frame) as GIMBAL_MANAGER_SET_PITCHYAW (287), which the gimbal
        manager takes as a stream, without an acknowledgement (ArduPilot 4.3+, PX4 1.13+)."""
        self._check_usable()
        self.send_message(mavlink.MAVLink_gimbal_manager_set_pitchyaw_message(
            self.sysid, self.compid, 0, 0, float(pitch), float(-yaw), math.nan, math.nan))

    async def request_gimbal_status(self, rate_hz: float) -> None:
        """Ask for GIMBAL_DEVICE_ATTITUDE_STATUS at ``rate_hz`` (best effort: a vehicle
        without a gimbal says no, and the camera is then judged by what was asked)."""
        try:
            await self.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                                    mavlink.MAVLINK_MSG_ID_GIMBAL_DEVICE_ATTITUDE_STATUS, 1e6 / rate_hz)
        except CommandError as exc:
            log.warning("system %d: no gimbal attitude telemetry: %s", self.sysid, exc)

    async def set_zoom(self, zoom: float, zoom_max: float) -> None:
        """A zoom lens to ``zoom`` (1..``zoom_max``: focal length over the widest) as
        MAV_CMD_SET_CAMERA_ZOOM (531), ZOOM_TYPE_RANGE: the percentage of the lens's range."""
        percent = 0.0 if zoom_max <= 1.0 else 100.0 * (zoom - 1.0) / (zoom_max - 1.0)
        await self.command_long(mavlink.MAV_CMD_SET_CAMERA_ZOOM, float(mavlink.ZOOM_TYPE_RANGE),
                                max(0.0, min(100.0, percent)), target_component=self.camera_compid or self.compid)

    async def start_recording(self) -> None:
        """VIDEO_START_CAPTURE (2500) on the camera component (or the autopilot)."""
        await self.command_long(mavlink.MAV_CMD_VIDEO_START_CAPTURE, 0, 0,
                                target_component=self.camera_compid or self.compid)

    async def stop_recording(self) -> None:
        await self.command_long(mavlink.MAV_CMD_VIDEO_STOP_CAPTURE, 0,
                                target_component=self.camera_compid or self.compid)

    async def request_message(self, msg_id: int, mtype: str, timeout: float = 2.0) -> Any:
        """MAV_CMD_REQUEST_MESSAGE (512) and the message it brings."""
        fut = asyncio.ensure_future(self.wait_message(mtype, timeout))
        try:
            await self.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, float(msg_id))
        except BaseException:
            fut.cancel()
            raise
        return await fut

    async def send_mocap(self, pose: Pose) -> None:
        """A mocap pose (ENU, q_ENU<-FLU) as ATT_POS_MOCAP or VISION_POSITION_ESTIMATE (NED)."""
        self._check_usable()
        x, y, z = frames.enu_to_ned(pose.position)
        q = frames.q_enu_flu_to_ned_frd(pose.orientation)
        usec = int(pose.t * 1e6)
        cov = [math.nan] + [0.0] * 20
        if self.dialect.mocap == "ATT_POS_MOCAP":
            msg = mavlink.MAVLink_att_pos_mocap_message(usec, q, x, y, z, cov)
        else:
            roll, pitch, yaw = frames.euler_from_q(q)
            msg = mavlink.MAVLink_vision_position_estimate_message(usec, x, y, z, roll, pitch, yaw, cov, 0)
        self.transport.send(msg, self.sysid)

    # ------------------------------------------------------------------ params

    async def _param_exchange(self, name: str, request: Any, timeout: float) -> float | None:
        """Send ``request`` (PARAM_REQUEST_READ or PARAM_SET) until a PARAM_VALUE for
        ``name`` answers, up to the configured retries; its value, or None."""
        loop = asyncio.get_running_loop()
        for _ in range(self.settings.command_retries):
            self._check_usable()
            fut = loop.create_future()
            self._param_waiters.setdefault(name, []).append(fut)
            self.transport.send(request, self.sysid)
            try:
                return await asyncio.wait_for(fut, timeout)
            except asyncio.TimeoutError:
                pass
            finally:
                waiters = self._param_waiters.get(name, [])
                if fut in waiters:
                    waiters.remove(fut)
        return None

    async def get_param(self, name: str, timeout: float | None = None) -> float:
        """A parameter's value (PX4 integers decoded from their bytewise encoding)."""
        self._check_usable()
        timeout = timeout or self.settings.command_timeout_s
        got = await self._param_exchange(name, mavlink.MAVLink_param_request_read_message(
            self.sysid, self.compid, name.encode(), -1), timeout)
        if got is None:
            raise ParamError(f"system {self.sysid}: parameter {name} did not answer after "
                             f"{self.settings.command_retries} tries of {timeout:g} s (does it exist?)")
        return got

    async def set_param(self, name: str, value: float, timeout: float | None = None) -> float:
        """Set a parameter and check the vehicle's PARAM_VALUE echo."""
        if name not in self.params:
            await self.get_param(name, timeout)
        ptype = self.params[name][1]
        wire = px4.encode_param(value, ptype) if isinstance(self.dialect, px4.PX4Dialect) else float(value)
        timeout = timeout or self.settings.command_timeout_s
        got = await self._param_exchange(name, mavlink.MAVLink_param_set_message(
            self.sysid, self.compid, name.encode(), wire, ptype), timeout)
        if got is None:
            raise ParamError(f"system {self.sysid}: PARAM_SET {name} = {value!r} got no PARAM_VALUE")
        if not math.isclose(got, float(value), rel_tol=1e-5, abs_tol=1e-6):
            raise ParamError(f"system {self.sysid}: PARAM_SET {name} = {value!r} refused, it stays {got!r}")
        return got

    # ------------------------------------------------------------------ stream

    def attitude_stream(self, rate_hz: float | None = None, *, slack: float | None = None,
                        on_stop: Callable[[str], None] | None = None) -> "AttitudeStream":
        """An ``async with`` block in which ``stream.send(cmd)`` streams setpoints (see module doc)."""
        return AttitudeStream(self, rate_hz or self.settings.stream_rate_hz,
                              self.settings.stream_slack if slack is None else slack, on_stop)

    # ------------------------------------------------------------------ close

    async def close(self) -> None:
        """Stop any stream (into its hold), release the system and close an owned transport."""
        if self.closed:
            return
        if self._stream is not None:
            self._stream._stop("vehicle closed")
            try:
                await asyncio.wait_for(self._stream.wait_hold(), 3.0)
            except Exception:  # noqa: BLE001
                pass
        self.closed = True
        self._unsub()
        self.transport.link.release(self.sysid)
        if self._owns:
            await self.transport.close()

    async def __aenter__(self) -> "Vehicle":
        return self

    async def __aexit__(self, *exc: Any) -> None:
        await self.close()


async def _first_heartbeat(transport: Transport, system_id: int | None, timeout: float) -> Heartbeat:
    loop = asyncio.get_running_loop()
    fut: asyncio.Future = loop.create_future()
    heard: set[int] = set()

    def on_event(event: Event) -> None:
        if isinstance(event, Heartbeat) and event.is_autopilot:
            heard.add(event.sysid)
            if (system_id is None or event.sysid == system_id) and not fut.done():
                fut.set_result(event)
        if isinstance(event, DuplicateSystem) and event.sysid == system_id and not fut.done():
            fut.set_exception(DuplicateSystemError(event.message))

    unsub = transport.subscribe(None, on_event)
    try:
        return await asyncio.wait_for(fut, timeout)
    except asyncio.TimeoutError:
        who = f"system {system_id}" if system_id is not None else "any autopilot"
        stats = transport.link.stats
        others = f"; heard other systems {sorted(heard)}" if heard else ""
        raise ConnectError(f"no heartbeat from {who} on {transport.url} within {timeout:g} s "
                           f"({stats.bytes} bytes, {stats.messages} messages, {stats.bad} bad packets "
                           f"received{others})") from None
    finally:
        unsub()


class AttitudeStream:
    """Setpoints from a producer, safe when it stops (see the module docstring)."""

    def __init__(self, vehicle: Vehicle, rate_hz: float, slack: float,
                 on_stop: Callable[[str], None] | None = None) -> None:
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be positive, got {rate_hz!r}")
        self.vehicle = vehicle
        self.period = 1.0 / rate_hz
        self.limit = self.period * (1.0 + slack)
        self.on_stop = on_stop
        self.fault: str | None = None
        self.started: float | None = None
        self.sent = 0
        self.rejected = 0
        self.hold_sent = 0
        self.hold_error: BaseException | None = None
        self._last_t: float | None = None
        self._last_send: float | None = None
        self._yaw: float = 0.0
        self._timer: asyncio.TimerHandle | None = None
        self._hold_task: asyncio.Task | None = None
        self._open = False
        self._clock = vehicle._clock

    async def __aenter__(self) -> "AttitudeStream":
        v = self.vehicle
        v._check_usable()
        if v._stream is not None:
            raise DriverError(f"system {v.sysid}: an attitude stream is already running")
        v.dialect.check_rate(self.limit)
        if v.tel.yaw_enu is None:
            try:
                await v.wait_message("ATTITUDE", 2.0)
            except DriverError:
                raise DriverError(f"system {v.sysid}: no ATTITUDE telemetry: the yaw to start from is unknown")
        self._yaw = v.tel.yaw_enu or 0.0
        v._stream = self
        self._open = True
        return self

    async def __aexit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc is not None and self.fault is None:
            self._stop(f"the producer raised {exc_type.__name__}: {exc}")
        elif self.fault is None:
            self._stop("the producer finished")
        self._open = False
        await self.wait_hold()
        if self.vehicle._stream is self:
            self.vehicle._stream = None

    # -- the producer's side --------------------------------------------------

    def send(self, cmd: AttitudeCommand) -> None:
        """Send this period's setpoint now. Raises StreamStopped once the stream stopped,
        and stops it for a stale (older than one period) or repeated setpoint."""
        if self.fault is not None:
            raise StreamStopped(f"system {self.vehicle.sysid}: the stream has stopped: {self.fault}")
        if not self._open:
            raise StreamStopped("the stream is not open (use it inside 'async with')")
        now = self._clock()
        if self._last_send is not None and now - self._last_send >= self.limit - 1e-4:
            # the watchdog's own rule, checked here too: a producer that wakes from a stall
            # before the watchdog's timer runs (asyncio runs I/O callbacks first) must not
            # hide the gap the autopilot already saw
            self._stop(f"no new setpoint for {(now - self._last_send) * 1000:.0f} ms "
                       f"(period {self.period * 1000:.0f} ms)")
            raise StreamStopped(self.fault)
        if self._last_t is not None and not cmd.t > self._last_t:
            self.rejected += 1
            self._stop(f"setpoint repeated: t = {cmd.t:.3f} s is not after the last one ({self._last_t:.3f} s)")
            raise StreamStopped(self.fault)
        if now - cmd.t > self.period:
            self.rejected += 1
            self._stop(f"stale setpoint: t = {cmd.t:.3f} s is {now - cmd.t:.3f} s old (period {self.period:.3f} s)")
            raise StreamStopped(self.fault)
        v = self.vehicle
        if cmd.yaw is not None:  # an absolute target, or the last one kept: never integrated
            if not math.isfinite(cmd.yaw):
                self.rejected += 1
                self._stop(f"setpoint yaw is not finite ({cmd.yaw!r})")
                raise StreamStopped(self.fault)
            self._yaw = frames.wrap_pi(cmd.yaw)
        msg = v.dialect.encode(cmd, self._yaw, v.time_boot_ms(), v.sysid, v.compid)
        v.transport.send(msg, v.sysid)
        self.sent += 1
        self._last_t = cmd.t
        self._last_send = now
        if self.started is None:
            self.started = now
        if self._timer is None:
            self._timer = asyncio.get_running_loop().call_later(self.limit, self._watchdog)

    @property
    def yaw(self) -> float:
        """The yaw target (rad, ENU) the stream sent last (or the vehicle's yaw at the start)."""
        return self._yaw

    @property
    def active_for(self) -> float:
        """Seconds since the first setpoint (0 before it)."""
        return 0.0 if self.started is None else self._clock() - self.started

    # -- safety ---------------------------------------------------------------

    def _watchdog(self) -> None:
        self._timer = None
        if self.fault is not None:
            return
        late = self._clock() - (self._last_send or 0.0)
        if late >= self.limit - 1e-4:
            self._stop(f"no new setpoint for {late * 1000:.0f} ms (period {self.period * 1000:.0f} ms)")
        else:
            self._timer = asyncio.get_running_loop().call_later(self.limit - late, self._watchdog)

    def _stop(self, reason: str, hold: bool = True) -> None:
        """Stop for good and start the hold; says why (log, ``fault``, ``on_stop``)."""
        if self.fault is not None:
            return
        self.fault = reason
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        v = self.vehicle
        finished = reason == "the producer finished"
        (log.info if finished else log.warning)("system %d: attitude stream stopped: %s; %s", v.sysid, reason,
                                                "holding" if hold else "no hold")
        if self.on_stop is not None:
            try:
                self.on_stop(reason)
            except Exception:  # noqa: BLE001
                log.exception("on_stop callback failed")
        if hold and v.link_ok and not v.duplicate and self.sent > 0:
            self._hold_task = asyncio.get_running_loop().create_task(self._hold())

    async def _hold(self) -> None:
        v = self.vehicle
        try:
            if isinstance(v.dialect, ardupilot.ArduPilotDialect):
                # level at the current yaw, climb 0; fresh each period while the block is open
                while True:
                    yaw = v.tel.yaw_enu if v.tel.yaw_enu is not None else self._yaw
                    v.transport.send(v.dialect.hold_message(yaw, v.time_boot_ms(), v.sysid, v.compid), v.sysid)
                    self.hold_sent += 1
                    if not self._open or not v.link_ok:
                        return
                    await asyncio.sleep(self.period)
            elif px4.mode_matches("OFFBOARD", v.tel.custom_mode):
                await v.set_mode(v.dialect.hold_mode)
        except Exception as exc:  # noqa: BLE001 - the hold's failure is reported, not raised here
            self.hold_error = exc
            log.error("system %d: hold after the stream stopped failed: %s", v.sysid, exc)

    async def wait_hold(self) -> None:
        """Wait for the hold to be in place (PX4: the mode confirmed; ArduPilot: sent)."""
        task = self._hold_task
        if task is None:
            return
        if isinstance(self.vehicle.dialect, ardupilot.ArduPilotDialect):
            if not self._open:
                await task
            else:
                await asyncio.sleep(0)  # the first hold setpoint goes out at once
            return
        await asyncio.shield(task)
