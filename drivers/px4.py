"""The PX4 dialect (TECHNICAL_NOTES 7.3, 7.3a): modes, setpoint encoding, hold.

OFFBOARD attitude flight: SET_ATTITUDE_TARGET with the attitude quaternion (NED/FRD, yaw
absolute), roll and pitch rates ignored, the body yaw rate as feed-forward to the
quaternion's yaw when there is one (type_mask 3; else 7, all rates ignored), and
*normalized thrust* from
``AttitudeCommand.thrust`` (the ground station closes the altitude loop). Setpoints must
stream above 2 Hz for more than a second before OFFBOARD is asked; if they stop for
COM_OF_LOSS_T PX4 fails over (to RTL in the observed SITL), so the driver's hold is an
explicit switch to AUTO.LOITER instead. DO_SET_MODE gets two acks: the driver confirms
the mode in the heartbeat and fails on any refusing ack.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from groundstation import frames
from groundstation.types import AttitudeCommand

from groundstation.drivers.errors import ModeError

MAIN = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD", 7: "STABILIZED",
        8: "RATTITUDE"}
AUTO_SUB = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND", 8: "FOLLOW_TARGET",
            9: "PRECLAND"}
#: mode name -> (main mode, sub mode)
MODES: dict[str, tuple[int, int]] = {name: (num, 0) for num, name in MAIN.items() if num != 4}
MODES.update({f"AUTO.{name}": (4, num) for num, name in AUTO_SUB.items()})
ALIASES = {"HOLD": "AUTO.LOITER", "LOITER": "AUTO.LOITER", "RTL": "AUTO.RTL", "LAND": "AUTO.LAND",
           "TAKEOFF": "AUTO.TAKEOFF", "MISSION": "AUTO.MISSION", "POSITION": "POSCTL",
           "ALTITUDE": "ALTCTL"}

CHECKS = {
    "COM_OF_LOSS_T": (lambda v: 0.0 < v <= 1.0, "setpoint loss before the offboard failsafe (s); "
                      "the driver holds within one stream period itself, PX4 must not wait long"),
    "COM_OBL_RC_ACT": (lambda v: int(v) in (4, 5), "offboard-loss action: 5 Hold or 4 Land are "
                       "safe indoors; 0 Position / 3 Return fall back to RTL (climbs ~10 m, "
                       "into the ceiling)"),
    "EKF2_EV_CTRL": (lambda v: int(v) & 1 and int(v) & 8, "vision fusion bits: 1 horizontal "
                     "position, 2 vertical, 8 yaw (current PX4); 0 = mocap not fused"),
    "EKF2_HGT_REF": (lambda v: int(v) == 3, "3 = vision height reference for mocap flight"),
}


def _canonical(name: str) -> str:
    key = name.upper()
    return ALIASES.get(key, key)


def mode_name(custom_mode: int) -> str:
    main = (custom_mode >> 16) & 0xFF
    sub = (custom_mode >> 24) & 0xFF
    if main == 4:
        return f"AUTO.{AUTO_SUB.get(sub, sub)}"
    return MAIN.get(main, f"MODE_{main}")


def mode_params(name: str) -> tuple[float, float, float]:
    """DO_SET_MODE params (1 = custom mode, main mode, sub mode) for a PX4 mode name."""
    key = _canonical(name)
    if key not in MODES:
        raise ModeError(f"PX4 has no mode {name!r} (known: {', '.join(sorted(MODES))}, "
                        f"aliases {', '.join(sorted(ALIASES))})")
    main, sub = MODES[key]
    return 1.0, float(main), float(sub)


def mode_matches(name: str, custom_mode: int) -> bool:
    key = _canonical(name)
    if key not in MODES:
        return False
    main, sub = MODES[key]
    got_main, got_sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    return got_main == main and (main != 4 or got_sub == sub)


def decode_param(value: float, param_type: int) -> float:
    """PX4 sends integer parameters bytewise in the float (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)."""
    if param_type in (mavlink.MAV_PARAM_TYPE_INT32, mavlink.MAV_PARAM_TYPE_UINT32,
                      mavlink.MAV_PARAM_TYPE_INT16, mavlink.MAV_PARAM_TYPE_UINT16,
                      mavlink.MAV_PARAM_TYPE_INT8, mavlink.MAV_PARAM_TYPE_UINT8):
        raw = struct.pack("<f", value)
        fmt = "<i" if param_type == mavlink.MAV_PARAM_TYPE_INT32 else "<I"
        as_int = struct.unpack(fmt, raw)[0]
        if param_type != mavlink.MAV_PARAM_TYPE_INT32 and param_type != mavlink.MAV_PARAM_TYPE_UINT32:
            # small ints live in the low bytes
            size = {mavlink.MAV_PARAM_TYPE_INT16: 2, mavlink.MAV_PARAM_TYPE_UINT16: 2}.get(param_type, 1)
            as_int &= (1 << (8 * size)) - 1
            if param_type in (mavlink.MAV_PARAM_TYPE_INT16, mavlink.MAV_PARAM_TYPE_INT8) and as_int >> (8 * size - 1):
                as_int -= 1 << (8 * size)
        return float(as_int)
    return float(value)


def encode_param(value: float, param_type: int) -> float:
    if param_type in (mavlink.MAV_PARAM_TYPE_INT32, mavlink.MAV_PARAM_TYPE_UINT32,
                      mavlink.MAV_PARAM_TYPE_INT16, mavlink.MAV_PARAM_TYPE_UINT16,
                      mavlink.MAV_PARAM_TYPE_INT8, mavlink.MAV_PARAM_TYPE_UINT8):
        fmt = "<i" if int(value) < 0 else "<I"
        return struct.unpack("<f", struct.pack(fmt, int(value)))[0]
    return float(value)


@dataclass
class PX4Dialect:
    name: str = "px4"
    attitude_mode: str = "OFFBOARD"
    mocap: str = "VISION_POSITION_ESTIMATE"
    hold_mode: str = "AUTO.LOITER"
    warmup_s: float = 1.2

    mode_name = staticmethod(mode_name)
    mode_params = staticmethod(mode_params)
    mode_matches = staticmethod(mode_matches)

    def encode(self, cmd: AttitudeCommand, yaw_enu: float, time_boot_ms: int, sysid: int,
               compid: int) -> mavlink.MAVLink_set_attitude_target_message:
        """SET_ATTITUDE_TARGET: attitude + normalized thrust; the yaw-rate feed-forward with
        type_mask 3 when it is not zero, else every rate ignored (type_mask 7)."""
        if cmd.thrust is None:
            raise ValueError("PX4 takes normalized thrust: AttitudeCommand.thrust is needed")
        q = frames.attitude_to_ned_q(cmd.roll, cmd.pitch, yaw_enu)
        ff = frames.yaw_rate_enu_to_ned(cmd.yaw_rate)
        return mavlink.MAVLink_set_attitude_target_message(
            time_boot_ms & 0xFFFFFFFF, sysid, compid, 3 if ff != 0.0 else 7, q, 0.0, 0.0, ff,
            min(1.0, max(0.0, float(cmd.thrust))))

    def hold_message(self, *args, **kwargs) -> None:
        """PX4's hold is a mode (AUTO.LOITER), not a setpoint: nothing to stream."""
        return None

    def check_rate(self, period: float) -> None:
        if period >= 0.5:
            raise ValueError(f"stream period {period:g} s: PX4 needs setpoints above 2 Hz")
