"""The SITL fake's autopilot personalities as pure state machines (no sockets, no clock).

Each behaviour asserted here is one recorded from the real SITLs in TECHNICAL_NOTES 7.2a/7.3a.
"""

import math
import struct

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from groundstation.fakes.sitl.autopilot import PX4_LAND, PX4_LOITER, PX4_OFFBOARD, PX4_RTL, make_autopilot
from groundstation.fakes.sitl.config import load_settings
from groundstation import frames
from groundstation.config import ConfigError

HOME = (-3.0, -2.0, 0.0)


class Rig:
    """An autopilot driven in simulated time, keeping everything it sent."""

    def __init__(self, kind, **overrides):
        overrides.setdefault("ready_delay_s", 1.0)
        overrides.setdefault("noise.position_m", 0.0)
        self.ap = make_autopilot(kind, load_settings(kind, overrides=overrides).autopilot)
        self.sent = []

    @property
    def t(self):
        return self.ap.t

    def send(self, msg):
        out = self.ap.handle(msg, self.ap.t)
        self.sent += out
        return out

    def cmd(self, command, *p, target=1):
        p = list(p) + [0.0] * (7 - len(p))
        return self.send(mav.MAVLink_command_long_message(target, 1, command, 0, *p))

    def ack(self, command, *p):
        acks = [m for m in self.cmd(command, *p) if m.get_type() == "COMMAND_ACK"]
        assert len(acks) == 1
        return acks[0].result

    def run(self, seconds, each=None, every=0.04):
        end = self.ap.t + seconds
        while self.ap.t + self.ap.dt <= end + 1e-12:
            if each is not None:
                each()
            self.sent += self.ap.advance(min(end, self.ap.t + max(every, self.ap.dt)))

    def setpoint(self, thrust=0.5, roll=0.0, pitch=0.0, yaw=None, mask=7, q=None):
        yaw = self.ap.state.yaw if yaw is None else yaw
        q = frames.attitude_to_ned_q(roll, pitch, yaw) if q is None else q
        return self.send(mav.MAVLink_set_attitude_target_message(0, 1, 1, mask, q, 0, 0, 0, thrust))

    def texts(self):
        """Every STATUSTEXT, MAVLink 2 chunks joined."""
        out, open_id = [], None
        for m in self.of("STATUSTEXT"):
            if m.id and m.id == open_id and m.chunk_seq > 0:
                out[-1] += m.text
            else:
                out.append(m.text)
            open_id = m.id
        return out

    def of(self, kind):
        return [m for m in self.sent if m.get_type() == kind]

    @property
    def z(self):
        return self.ap.state.position[2]

    @property
    def vz(self):
        return self.ap.state.velocity[2]


def ap_flying(alt=3.0, **kw):
    r = Rig("ardupilot", **kw)
    r.run(1.2)
    assert r.ack(176, 1, 20) == 0
    assert r.ack(400, 1) == 0
    # climb rate proportional to the height error: the climb is acceleration-limited (WPNAV_ACCEL_Z
    # 1 m/s^2 as recorded), so full climb until the height is reached would overshoot it by metres
    r.run(10.0, lambda: r.setpoint(0.5 + max(-0.2, min(0.5, 0.4 * (alt - r.z)))))
    r.run(2.0, lambda: r.setpoint(0.5))
    assert r.ap.flying
    return r


# --- ArduPilot -------------------------------------------------------------


def test_ardupilot_heartbeat_identity_and_arm_bit():
    r = Rig("ardupilot")
    hb = r.ap.heartbeat()
    assert (hb.type, hb.autopilot, hb.custom_mode) == (2, 3, 0)
    assert hb.base_mode & 1 and not hb.base_mode & 128
    r.run(1.1)
    assert r.ack(400, 1) == 0
    assert r.ap.heartbeat().base_mode & 128


def test_ardupilot_streams_only_heartbeat_until_requested():
    r = Rig("ardupilot")
    r.run(3.0)
    assert {m.get_type() for m in r.sent} == {"HEARTBEAT"}
    assert len(r.of("HEARTBEAT")) in (3, 4)  # 1 Hz over 3 s
    assert r.ack(511, 30, 100000) == 0  # ATTITUDE at 10 Hz
    r.sent.clear()
    r.run(2.0)
    assert len(r.of("ATTITUDE")) in (20, 21)
    assert r.ack(511, 30, -1) == 0
    r.sent.clear()
    r.run(1.0)
    assert not r.of("ATTITUDE")
    assert r.ack(511, 9999, 100000) == 4


def test_ardupilot_refuses_arming_before_ready_with_prearm_text():
    r = Rig("ardupilot", ready_delay_s=5.0)
    r.run(1.0)
    assert not r.ap.build(1).onboard_control_sensors_health & mav.MAV_SYS_STATUS_PREARM_CHECK
    assert r.ack(400, 1) in (mav.MAV_RESULT_FAILED, mav.MAV_RESULT_TEMPORARILY_REJECTED)
    assert any(t.startswith("PreArm:") for t in r.texts())
    assert not r.ap.armed
    r.run(4.5)
    assert r.ap.build(1).onboard_control_sensors_health & mav.MAV_SYS_STATUS_PREARM_CHECK
    assert r.ack(400, 1) == 0


def test_ardupilot_force_arm_before_ready():
    r = Rig("ardupilot", ready_delay_s=50.0)
    assert r.ack(400, 1, 21196) == 0 and r.ap.armed


@pytest.mark.parametrize("mode", [0, 2, 3, 4, 5, 6, 9, 16, 17, 20, 21])
def test_ardupilot_every_mode_by_do_set_mode(mode):
    r = Rig("ardupilot")
    assert r.ack(176, 1, mode) == 0
    assert r.ap.heartbeat().custom_mode == mode


def test_ardupilot_unknown_mode_and_legacy_set_mode():
    r = Rig("ardupilot")
    assert r.ack(176, 1, 99) != 0
    out = r.send(mav.MAVLink_set_mode_message(1, 1, 20))
    assert out[0].command == 11 and out[0].result == 0
    assert r.ap.custom_mode == 20


def test_ardupilot_arming_refused_in_rtl_and_land():
    r = Rig("ardupilot")
    r.run(1.1)
    for mode in (6, 9):
        r.ack(176, 1, mode)
        assert r.ack(400, 1) == 4
    assert "Arm: Mode not armable" in r.texts()


def test_ardupilot_attitude_target_rules():
    r = Rig("ardupilot")
    r.run(1.1)
    r.setpoint(0.6)  # STABILIZE: not guided
    assert r.ap.counters["setpoints_rejected"] == 1
    r.ack(176, 1, 20)
    r.setpoint(0.6, mask=7 | 64)  # THROTTLE_IGNORE
    r.setpoint(0.6, q=(1.01, 0.0, 0.0, 0.0))  # not unit within 1e-3
    r.setpoint(0.6, mask=1)  # rates half ignored
    assert r.ap.counters["setpoints_rejected"] == 4
    r.setpoint(0.6, q=(1.0005, 0.0, 0.0, 0.0))
    r.setpoint(0.6, mask=0)
    assert r.ap.counters["setpoints_accepted"] == 2


@pytest.mark.parametrize("thrust, rate", [(0.5, 0.0), (0.8, 1.5), (1.0, 2.5), (0.1, -1.2), (0.0, -1.5)])
def test_ardupilot_thrust_is_climb_rate(thrust, rate):
    r = ap_flying(alt=15.0 if rate < 0 else 3.0)
    r.run(3.0, lambda: r.setpoint(thrust))
    assert r.vz == pytest.approx(rate, abs=0.1)


def test_ardupilot_guid_options_8_thrust_is_throttle():
    r = Rig("ardupilot", GUID_OPTIONS=8)
    r.run(1.1)
    r.ack(176, 1, 20)
    r.ack(400, 1)
    r.run(2.0, lambda: r.setpoint(0.5))  # above the airframe's 0.369 hover
    assert r.z > 0.5 and r.vz > 1.0
    hover = r.ap.quad.p.hover_throttle
    r.run(2.0, lambda: r.setpoint(hover))  # raw throttle: no altitude loop, speed keeps (drag only)
    assert r.vz > 0.5


def test_ardupilot_takes_off_above_half_thrust_and_lands():
    r = Rig("ardupilot")
    r.run(1.1)
    r.ack(176, 1, 20)
    r.ack(400, 1)
    r.run(2.0, lambda: r.setpoint(0.5))
    assert not r.ap.flying and r.z == 0.0
    assert r.ap.build(245).landed_state == 1
    r.run(2.0, lambda: r.setpoint(0.7))
    assert r.ap.flying and r.z > 1.0
    assert r.ap.build(245).landed_state == 2
    assert r.ack(400, 0) == 4  # no disarm in flight
    r.run(6.0, lambda: r.setpoint(0.0))
    assert not r.ap.flying and r.ap.build(245).landed_state == 1
    assert r.ack(400, 0) == 0 and not r.ap.armed


def test_ardupilot_guid_timeout_levels_and_holds_altitude():
    r = ap_flying()
    yaw = r.ap.state.yaw
    r.run(2.0, lambda: r.setpoint(0.5, pitch=math.radians(-10)))
    z0 = r.z
    r.run(2.5)  # under GUID_TIMEOUT (3 s): still tilted
    assert r.ap.state.pitch == pytest.approx(math.radians(-10), abs=0.01)
    r.run(3.0)
    assert abs(r.ap.state.pitch) < 0.01 and abs(r.ap.state.roll) < 0.01
    assert r.ap.state.yaw == pytest.approx(yaw, abs=0.01)
    assert r.z == pytest.approx(z0, abs=0.5) and abs(r.vz) < 0.1
    assert r.ap.armed and r.ap.custom_mode == 20


def test_ardupilot_guid_timeout_param():
    r = ap_flying(GUID_TIMEOUT=1.0)
    r.run(1.0, lambda: r.setpoint(0.5, roll=math.radians(10)))
    r.run(1.5)
    assert abs(r.ap.state.roll) < 0.01


def test_ardupilot_land_mode_descends_and_disarms():
    r = ap_flying()
    assert r.ack(176, 1, 9) == 0
    r.run(3.0)
    assert r.vz == pytest.approx(-0.5, abs=0.1)  # LAND_SPEED 50 cm/s
    r.run(10.0)
    assert not r.ap.flying and not r.ap.armed and r.z == 0.0


def test_ardupilot_nav_land_switches_to_land():
    r = ap_flying()
    assert r.ack(21) == 0 and r.ap.custom_mode == 9
    r.run(12.0)
    assert not r.ap.armed


def test_ardupilot_nav_takeoff_in_guided_only():
    r = Rig("ardupilot")
    r.run(1.1)
    r.ack(176, 1, 20)
    r.ack(400, 1)
    assert r.ack(22, 0, 0, 0, 0, 0, 0, 2.0) == 4  # GUIDED_NOGPS: refused
    r.ack(176, 1, 4)
    assert r.ack(22, 0, 0, 0, 0, 0, 0, 2.0) == 0
    r.run(6.0)
    assert r.z == pytest.approx(2.0, abs=0.15)
    x, y, _ = r.ap.state.position
    assert math.hypot(x - HOME[0], y - HOME[1]) < 0.1


def test_ardupilot_rtl_returns_lands_disarms():
    r = ap_flying(RTL_ALT=400.0)
    r.run(3.0, lambda: r.setpoint(0.5, pitch=math.radians(-10)))
    assert r.ap.state.position[0] > HOME[0] + 3
    r.ack(176, 1, 6)
    r.run(40.0)
    x, y, z = r.ap.state.position
    assert not r.ap.armed and z == 0.0
    assert math.hypot(x - HOME[0], y - HOME[1]) < 0.5


def test_ardupilot_auto_disarm_after_disarm_delay():
    r = Rig("ardupilot")
    r.run(1.1)
    r.ack(176, 1, 20)
    r.ack(400, 1)
    r.run(9.0)
    assert r.ap.armed
    r.run(1.5)
    assert not r.ap.armed


def test_ardupilot_params_read_list_set():
    r = Rig("ardupilot")
    pv = r.send(mav.MAVLink_param_request_read_message(1, 1, b"GUID_TIMEOUT", -1))[0]
    assert pv.param_id == "GUID_TIMEOUT" and pv.param_value == pytest.approx(3.0)
    names = {m.param_id for m in r.send(mav.MAVLink_param_request_list_message(1, 1))}
    for n in ("GUID_OPTIONS", "GUID_TIMEOUT", "FS_GCS_TIMEOUT", "WPNAV_SPEED_UP", "WPNAV_SPEED_DN",
              "MOT_THST_HOVER", "EK3_SRC1_POSXY", "EK3_SRC1_POSZ", "EK3_SRC1_YAW", "VISO_TYPE", "SYSID_THISMAV"):
        assert n in names
    pv = r.send(mav.MAVLink_param_set_message(1, 1, b"GUID_OPTIONS", 8.0, mav.MAV_PARAM_TYPE_INT32))[0]
    assert pv.param_value == 8.0 and r.ap.params["GUID_OPTIONS"] == 8
    assert r.send(mav.MAVLink_param_request_read_message(1, 1, b"NO_SUCH", -1)) == []


def test_ardupilot_external_nav_after_steady_mocap():
    r = Rig("ardupilot", EK3_SRC1_POSXY=6, VISO_TYPE=1, extnav_settle_s=2.0)

    def mocap():
        x, y, z = frames.enu_to_ned(r.ap.state.position)
        r.send(mav.MAVLink_att_pos_mocap_message(int(r.t * 1e6), [1, 0, 0, 0], x, y, z))

    r.run(4.0, mocap, every=1 / 30)
    assert "EKF3 IMU0 is using external nav data" not in r.texts()  # no origin yet
    assert not r.ap.position_ok()
    r.send(mav.MAVLink_set_gps_global_origin_message(1, -353632610, 1491652300, 584000))
    r.run(3.0, mocap, every=1 / 30)
    assert "EKF3 IMU0 is using external nav data" in r.texts()
    assert r.ap.position_ok()
    assert r.ap.counters["att_pos_mocap"] > 150
    assert r.ap.mocap_last.position == pytest.approx(HOME, abs=1e-6)
    r.send(mav.MAVLink_vision_position_estimate_message(0, 1.0, 2.0, -3.0, 0.0, 0.0, 0.0))
    assert r.ap.counters["vision_position_estimate"] == 1
    assert r.ap.mocap_last.position == pytest.approx((2.0, 1.0, 3.0))


def test_ardupilot_guided_needs_position_when_armed():
    r = Rig("ardupilot", EK3_SRC1_POSXY=6, VISO_TYPE=1)
    r.run(1.1)
    r.ack(176, 1, 20)
    r.ack(400, 1)
    assert r.ack(176, 1, 4) == 4 and r.ap.custom_mode == 20


# --- both ------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["ardupilot", "px4"])
def test_autopilot_version_request_and_unknown_command(kind):
    r = Rig(kind)
    for out in (r.cmd(520, 1), r.cmd(512, 148)):
        assert out[0].get_type() == "COMMAND_ACK" and out[0].result == 0
        av = out[1]
        assert av.get_type() == "AUTOPILOT_VERSION"
        assert av.capabilities & mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        assert av.flight_sw_version >> 24 in (1, 4)
    assert r.ack(31337) == 3


@pytest.mark.parametrize("kind", ["ardupilot", "px4"])
def test_gimbal_and_camera_only_when_configured(kind):
    r = Rig(kind, gimbal=False)
    assert r.ack(1000, -30, 0) == 3
    assert r.ack(2500) == 3 and r.ack(2501) == 3
    r = Rig(kind, gimbal=True, camera=True)
    assert r.ack(1000, -30, 20) == 0
    r.sent.clear()
    r.run(1.0)
    assert not r.of("GIMBAL_DEVICE_ATTITUDE_STATUS")  # only when asked, as every stream
    assert r.ack(511, 285, 50000) == 0
    r.run(1.0)
    q = r.of("GIMBAL_DEVICE_ATTITUDE_STATUS")[-1].q
    roll, pitch, yaw = frames.euler_from_q(tuple(q))
    assert (math.degrees(pitch), math.degrees(yaw)) == pytest.approx((-30.0, 20.0), abs=0.1)
    out = r.cmd(2500)
    assert out[0].result == 0 and out[1].video_status == 1
    r.run(2.0)
    assert r.of("CAMERA_CAPTURE_STATUS")[-1].recording_time_ms >= 1900
    assert r.cmd(2501)[1].video_status == 0


@pytest.mark.parametrize("kind", ["ardupilot", "px4"])
def test_another_system_id_is_ignored(kind):
    r = Rig(kind)
    r.run(1.1)
    assert r.cmd(400, 1, target=7) == []
    assert not r.ap.armed and r.ap.counters["ignored_other_system"] == 1
    assert r.cmd(400, 1, target=0)[0].result == 0  # broadcast is ours


@pytest.mark.parametrize("kind", ["ardupilot", "px4"])
def test_telemetry_frames_are_ned(kind):
    r = Rig(kind, **{"noise.attitude_deg": 0.0, "noise.velocity_mps": 0.0})
    lp = r.ap.build(32)
    assert (lp.x, lp.y, lp.z) == pytest.approx((HOME[1], HOME[0], -HOME[2]))
    att = r.ap.build(30)
    assert att.yaw == pytest.approx(math.pi / 2)  # facing +x (east) = NED yaw 90 deg
    ss = r.ap.build(108)
    assert ss.yaw == pytest.approx(math.pi / 2) and ss.zacc == pytest.approx(-9.80665, abs=1e-3)
    sys = r.ap.build(1)
    assert 16000 < sys.voltage_battery < 17000 and sys.battery_remaining == 100


def test_battery_drains_in_flight():
    r = ap_flying()
    first = r.ap.build(1)
    r.run(30.0, lambda: r.setpoint(0.5))
    later = r.ap.build(1)
    assert later.voltage_battery < first.voltage_battery
    assert r.ap.state.soc < 0.99


def test_config_errors_name_file_and_key():
    with pytest.raises(ConfigError, match=r"sitl.toml: physics.mass_kg: must be positive"):
        load_settings("ardupilot", overrides={"mass_kg": 0})
    with pytest.raises(ConfigError, match=r"sitl.toml: ardupilot.physics.nope: unknown key"):
        load_settings("ardupilot", overrides={"ardupilot.physics.nope": 1})
    with pytest.raises(ConfigError, match=r"sitl.toml: link.loss: must be in"):
        load_settings("px4", overrides={"loss": 1.5})
    with pytest.raises(ConfigError, match=r"sitl.toml: sitl.gimbal: must be true or false"):
        load_settings("px4", overrides={"gimbal": "yes"})


def test_config_user_folder(tmp_path):
    (tmp_path / "sitl.toml").write_text("[px4]\nready_delay_s = 2.5\n[sitl]\nhome = [1.0, 2.0, 0.0]\n")
    s = load_settings("px4", config_dir=tmp_path)
    assert s.autopilot.ready_delay_s == 2.5 and s.autopilot.home == (1.0, 2.0, 0.0)
    (tmp_path / "sitl.toml").write_text("[wind]\nspeed = 3\n")
    with pytest.raises(ConfigError, match=r"sitl.toml: wind.speed: unknown key"):
        load_settings("px4", config_dir=tmp_path)


# --- PX4 -------------------------------------------------------------------


def px4_stream(r, thrust=0.3):
    return lambda: r.setpoint(thrust)


def px4_offboard_armed(**kw):
    r = Rig("px4", **kw)
    r.run(1.1)
    r.run(1.5, px4_stream(r), every=0.02)
    r.cmd(176, 1, 6, 0)
    r.run(0.1, px4_stream(r), every=0.02)
    assert r.ap.custom_mode == PX4_OFFBOARD
    assert r.ack(400, 1) == 0
    return r


def test_px4_boots_in_loiter_with_px4_identity():
    r = Rig("px4")
    hb = r.ap.heartbeat()
    assert (hb.type, hb.autopilot, hb.custom_mode) == (2, 12, 0x03040000)
    r.run(0.5)
    assert r.of("ATTITUDE") and r.of("LOCAL_POSITION_NED")  # PX4 streams by default


def test_px4_every_do_set_mode_gets_two_acks():
    r = Rig("px4")
    r.run(1.1)
    first = r.cmd(176, 1, 4, 5)  # AUTO.RTL
    assert [m.result for m in first] == [0]
    r.run(0.05)
    acks = [m for m in r.sent if m.get_type() == "COMMAND_ACK"]
    assert [a.result for a in acks] == [0, 0] and r.ap.custom_mode == PX4_RTL
    r.sent.clear()
    r.cmd(176, 1, 3, 0)  # POSCTL: no manual control on this link
    r.run(0.05)
    assert [a.result for a in r.of("COMMAND_ACK")] == [0, 1]
    assert r.ap.custom_mode == PX4_RTL


def test_px4_offboard_disarmed_without_stream_breaks_health():
    r = Rig("px4")
    r.run(1.1)
    r.cmd(176, 1, 6, 0)
    r.run(0.05)
    assert [a.result for a in r.of("COMMAND_ACK")] == [0, 0]
    hb = r.ap.heartbeat()
    assert (hb.custom_mode >> 16) & 0xFF == 6 and hb.system_status == 0
    assert not r.ap.build(1).onboard_control_sensors_health & mav.MAV_SYS_STATUS_PREARM_CHECK
    assert r.ack(400, 1) == 1
    r.run(0.01)  # the text is 51 bytes: its second chunk follows
    assert "Arming denied: Resolve system health failures first" in r.texts()


def test_px4_offboard_armed_without_stream_is_refused():
    r = Rig("px4")
    r.run(1.1)
    assert r.ack(400, 1) == 0  # armed in AUTO.LOITER
    r.sent.clear()
    r.cmd(176, 1, 6, 0)
    r.run(0.05)
    assert [a.result for a in r.of("COMMAND_ACK")] == [0, 1]
    assert "Switching to Offboard is currently not available" in r.texts()
    assert r.ap.custom_mode == PX4_LOITER


def test_px4_offboard_needs_a_stream_longer_than_a_second():
    r = Rig("px4")
    r.run(1.1)
    assert r.ack(400, 1) == 0
    r.run(0.6, px4_stream(r), every=0.02)  # only 0.6 s of stream
    r.sent.clear()
    r.cmd(176, 1, 6, 0)
    r.run(0.05, px4_stream(r), every=0.02)
    assert [a.result for a in r.of("COMMAND_ACK")] == [0, 1]
    r.run(0.6, px4_stream(r), every=0.02)
    r.sent.clear()
    r.cmd(176, 1, 6, 0)
    r.run(0.05, px4_stream(r), every=0.02)
    assert [a.result for a in r.of("COMMAND_ACK")] == [0, 0]


def test_px4_offboard_sequence_and_real_thrust():
    r = px4_offboard_armed()
    r.run(2.0, px4_stream(r, 0.7), every=0.02)
    assert "Takeoff detected" in r.texts() and r.z > 1.0
    r.run(2.0, px4_stream(r, 0.6), every=0.02)
    assert r.vz > 0.3  # 0.6 > hover: real thrust keeps climbing, no altitude loop
    r.run(2.0, px4_stream(r, 0.4), every=0.02)
    assert r.vz < -0.5


def test_px4_setpoint_loss_failsafe_lands_in_place_and_disarms():
    """As recorded on PX4 SIH (tests/data/autopilot/px4-sih, "Setpoint loss"): with no RC
    (COM_OBL_RC_ACT 0) the offboard loss lands in place (AUTO.LAND), no RTL climb; after
    "Disarmed by landing" the heartbeat shows OFFBOARD again."""
    r = px4_offboard_armed()
    r.run(2.0, px4_stream(r, 0.7), every=0.02)
    r.run(2.0, lambda: r.setpoint(0.52, pitch=math.radians(-10)), every=0.02)
    r.sent.clear()
    r.run(0.9)
    assert r.ap.custom_mode == PX4_OFFBOARD  # within COM_OF_LOSS_T
    r.run(0.3)
    assert "Failsafe activated" in r.texts()
    hb = r.ap.heartbeat()
    assert hb.custom_mode == PX4_LAND and hb.system_status == 5
    z0, xy0 = r.z, r.ap.state.position[:2]
    r.run(1.0)
    assert r.z < z0  # descends at once, never climbs
    r.run(30.0)
    x, y, z = r.ap.state.position
    assert z == 0.0 and math.hypot(x - xy0[0], y - xy0[1]) < 3.0  # in place (it was still moving)
    assert "Landing detected" in r.texts() and "Disarmed by landing" in r.texts()
    assert not r.ap.armed and r.ap.custom_mode == PX4_OFFBOARD


def test_px4_nav_land():
    r = px4_offboard_armed()
    r.run(2.0, px4_stream(r, 0.7), every=0.02)
    assert r.ack(21) == 0 and r.ap.custom_mode == PX4_LAND
    r.run(15.0)
    assert r.texts()[-2:] == ["Landing detected", "Disarmed by landing"]
    assert not r.ap.armed


def test_px4_preflight_disarm():
    r = Rig("px4")
    r.run(1.1)
    assert r.ack(400, 1) == 0
    r.run(9.5)
    assert r.ap.armed
    r.run(1.0)
    assert not r.ap.armed and "Disarmed by auto preflight disarming" in r.texts()


def test_px4_arming_before_ready_refused():
    r = Rig("px4", ready_delay_s=10.0)
    r.run(2.0)
    assert r.ack(400, 1) == 1 and not r.ap.armed


def test_px4_int_params_are_bytewise():
    r = Rig("px4")
    pv = r.send(mav.MAVLink_param_request_read_message(1, 1, b"NAV_RCL_ACT", -1))[0]
    assert pv.param_type == mav.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 2
    wire = struct.unpack("<f", struct.pack("<i", 3))[0]
    r.send(mav.MAVLink_param_set_message(1, 1, b"NAV_RCL_ACT", wire, mav.MAV_PARAM_TYPE_INT32))
    assert r.ap.params["NAV_RCL_ACT"] == 3
    pv = r.send(mav.MAVLink_param_request_read_message(1, 1, b"COM_OF_LOSS_T", -1))[0]
    assert pv.param_value == pytest.approx(1.0)


def test_px4_arming_in_offboard_keeps_the_live_stream():
    """Regression: arming must not drop the setpoint the stream gave a moment ago, or the
    very next control step would see no setpoint and fail safe to RTL (it does not on PX4)."""
    r = px4_offboard_armed()
    r.run(0.02)  # one physics step before the next setpoint arrives
    assert r.ap.custom_mode == PX4_OFFBOARD and not r.ap.failsafe
    assert "Failsafe activated" not in r.texts()


def _px4_land_timeline(r, seconds):
    """Seconds from now to the first touch-down (truth on the floor), each STATUSTEXT and
    the disarm, stepping 20 ms."""
    t_ref, ev = r.t, {}
    while r.t < t_ref + seconds:
        n0 = len(r.sent)
        r.run(0.02)
        for m in r.sent[n0:]:
            if m.get_type() == "STATUSTEXT":
                ev.setdefault(m.text, r.t - t_ref)
        if r.ap.state.landed:
            ev.setdefault("touchdown", r.t - t_ref)
        if not r.ap.armed:
            ev.setdefault("disarmed", r.t - t_ref)
    return ev


@pytest.mark.parametrize("path", ["setpoint_loss", "nav_land"])
def test_px4_disarms_com_disarm_land_after_the_land_detector(path):
    """AUTO.LAND from a 1.5 m OFFBOARD hover, by the offboard-loss failsafe or by a NAV_LAND
    (with NaN params, as the station sends it): "Landing detected" land_detect_s after the
    touch-down, then "Disarmed by landing" COM_DISARM_LAND (2 s) after that, and disarmed.
    Recorded (px4-sih README "Setpoint loss", times after the last setpoint): touch-down
    3.66 s, "Landing detected" 8.00 s (4.34 s later), "Disarmed by landing" 10.03 s (2.03 s
    later); the NAV_LAND path is the same land detector and the same delay."""
    r = px4_offboard_armed()
    r.run(1.0, px4_stream(r, 0.7), every=0.02)  # real thrust: a PD on height holds 1.5 m
    r.run(6.0, lambda: r.setpoint(0.491 + max(-0.1, min(0.1, 0.05 * (1.5 - r.z) - 0.08 * r.vz))), every=0.02)
    assert abs(r.z - 1.5) < 0.1 and abs(r.vz) < 0.1
    if path == "nav_land":
        r.run(0.02, px4_stream(r, 0.5), every=0.02)
        assert r.ack(mav.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, math.nan) == 0
    ev = _px4_land_timeline(r, 14.0)
    assert ("Failsafe activated" in ev) == (path == "setpoint_loss")
    assert ev["Landing detected"] - ev["touchdown"] == pytest.approx(r.ap.cfg.land_detect_s, abs=0.05)
    assert ev["Disarmed by landing"] - ev["Landing detected"] == pytest.approx(r.ap.p("COM_DISARM_LAND"), abs=0.05)
    assert ev["disarmed"] == pytest.approx(ev["Disarmed by landing"], abs=0.02)
    assert not r.ap.armed
    if path == "setpoint_loss":  # the recorded times, within the fidelity test's tolerances
        assert ev["touchdown"] == pytest.approx(3.66, abs=0.3)
        assert ev["Landing detected"] == pytest.approx(8.00, abs=0.5)
        assert ev["Disarmed by landing"] == pytest.approx(10.03, abs=0.5)
    else:  # no offboard loss first: the descent starts at once, so earlier by ~1.2 s
        assert ev["Disarmed by landing"] == pytest.approx(10.03 - 1.2, abs=0.5)
    r.run(3.0)
    assert r.texts().count("Disarmed by landing") == 1 and not r.ap.armed
