"""Flight state from confirmed vehicle state (issue 12): the driver believes "armed" only
from the vehicle's own telemetry, and "landed and disarmed" only from a heartbeat newer
than our last arm or land command (or EXTENDED_SYS_STATE ON_GROUND after the land command
with a disarmed heartbeat newer than the arm). A scripted link: a stub transport whose
clock the test sets, the autopilot's messages handed to the driver one by one, so the
order of heartbeat, ack and state is exactly PX4's 1 Hz heartbeat against a fast ack."""

from __future__ import annotations

import asyncio

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from groundstation.drivers import px4
from groundstation.drivers.link import CommandAck, Heartbeat, Message
from groundstation.drivers.settings import load_settings
from groundstation.drivers.vehicle import Vehicle

ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
DISARMED = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
OFFBOARD = 6 << 16


class ScriptedTransport:
    """What Vehicle needs of a transport; every COMMAND_LONG sent is acknowledged
    (accepted) at once, at the scripted clock's time."""

    def __init__(self) -> None:
        self.now = 100.0
        self.sent: list = []
        self.vehicle: Vehicle | None = None
        self.link = type("Link", (), {"claim": lambda self, sysid: None, "systems": {}})()
        self.url = "scripted"

    def clock(self) -> float:
        return self.now

    def subscribe(self, sysid, callback):
        return lambda: None

    def pin(self, sysid) -> None:  # the vehicle pins its system's source (drivers/transport.py)
        self.link.claim(sysid)

    def send(self, msg, sysid=None) -> None:
        self.sent.append(msg)
        if msg.get_type() == "COMMAND_LONG":
            self.vehicle._on_event(CommandAck(self.now, 1, 1, msg.command, 0))


def heartbeat(t: float, base_mode: int) -> Heartbeat:
    return Heartbeat(t, 1, 1, ("127.0.0.1", 1), mavlink.MAV_AUTOPILOT_PX4, mavlink.MAV_TYPE_QUADROTOR,
                     base_mode, OFFBOARD, mavlink.MAV_STATE_STANDBY, True)


def ext_state(t: float, landed_state: int) -> Message:
    return Message(t, 1, 1, mavlink.MAVLink_extended_sys_state_message(0, landed_state))


def scripted() -> tuple[Vehicle, ScriptedTransport]:
    tr = ScriptedTransport()
    v = Vehicle(tr, 1, 1, px4.PX4Dialect(), load_settings(), False, mavlink.MAV_AUTOPILOT_PX4)
    tr.vehicle = v
    v._on_event(heartbeat(tr.now, DISARMED))
    return v, tr


def test_armed_only_once_the_heartbeat_says_so_and_a_stale_disarmed_heartbeat_is_not_believed():
    async def body():
        v, tr = scripted()
        assert v.landed_disarmed and not v.status.armed  # on the ground, as the heartbeat says
        tr.now += 0.5
        await v.arm()  # acknowledged at 100.5; PX4's next heartbeat is up to a second away
        tr.now += 0.004
        s = v.status
        assert not s.armed and not s.landed_disarmed  # the 4 ms case: neither armed nor "landed"
        # a heartbeat that left before the ack, arriving late: still the old state
        v._on_event(heartbeat(100.3, DISARMED))
        assert not v.status.armed and not v.status.landed_disarmed
        # the next heartbeat says armed: now it is
        tr.now = 101.0
        v._on_event(heartbeat(tr.now, ARMED))
        assert v.status.armed and not v.status.landed_disarmed
        # land: until a heartbeat newer than the land ack says disarmed, it is not down
        tr.now = 105.0
        await v.land()
        v._on_event(heartbeat(104.9, DISARMED))  # older than the land ack
        assert not v.status.landed_disarmed
        tr.now = 108.0
        v._on_event(heartbeat(tr.now, DISARMED))
        assert v.status.landed_disarmed and not v.status.armed
    asyncio.run(body())


def test_extended_sys_state_in_the_air_is_armed_and_on_the_ground_after_the_land_counts():
    async def body():
        v, tr = scripted()
        tr.now += 0.5
        await v.arm()
        tr.now += 0.1
        v._on_event(ext_state(tr.now, mavlink.MAV_LANDED_STATE_IN_AIR))  # before the next heartbeat
        assert v.status.armed and not v.status.landed_disarmed
        tr.now = 101.0
        v._on_event(heartbeat(tr.now, ARMED))
        # PX4 disarmed by itself on the ground (its heartbeat, newer than the arm, says so) ...
        tr.now = 103.0
        v._on_event(heartbeat(tr.now, DISARMED))
        tr.now = 104.0
        await v.land()
        assert not v.status.landed_disarmed  # that heartbeat is older than the land command
        # ... and EXTENDED_SYS_STATE after the land command says ON_GROUND: down and disarmed
        tr.now = 104.2
        v._on_event(ext_state(tr.now, mavlink.MAV_LANDED_STATE_ON_GROUND))
        assert v.status.landed_disarmed
        # but ON_GROUND with an armed heartbeat is not "disarmed"
        v2, tr2 = scripted()
        tr2.now += 0.5
        await v2.arm()
        tr2.now += 0.5
        v2._on_event(heartbeat(tr2.now, ARMED))
        tr2.now += 1.0
        await v2.land()
        tr2.now += 0.2
        v2._on_event(ext_state(tr2.now, mavlink.MAV_LANDED_STATE_ON_GROUND))
        assert not v2.status.landed_disarmed
    asyncio.run(body())
