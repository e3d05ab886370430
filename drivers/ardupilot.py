"""The ArduPilot Copter dialect (TECHNICAL_NOTES 7.2, 7.2a): modes, setpoint encoding, hold.

Attitude flight is GUIDED_NOGPS with SET_ATTITUDE_TARGET: an absolute NED/FRD attitude
quaternion (the absolute yaw of ``AttitudeCommand.yaw``), the body rates as a full triple
(0, 0, yaw-rate feed-forward: ArduPilot takes all three or none; all zero is the same as
none), and thrust
read as a climb-rate demand (0.5 holds; (t - 0.5) * 2 * WPNAV_SPEED_UP up, (0.5 - t) * 2 *
WPNAV_SPEED_DN down) unless GUID_OPTIONS bit 3 makes thrust raw throttle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from groundstation import frames
from groundstation.types import AttitudeCommand

from groundstation.drivers.errors import ModeError

MODES: dict[int, str] = dict(mavutil.mode_mapping_acm)
MODE_NUMBERS: dict[str, int] = {name: num for num, name in MODES.items()}
GUID_OPTIONS_THRUST_AS_THRUST = 8

#: Parameters the bench checks: name -> (is it right?, why it matters)
CHECKS = {
    "GUID_OPTIONS": (lambda v: True, "bit 3 (8) makes SET_ATTITUDE_TARGET thrust raw throttle; "
                     "the driver reads it and encodes accordingly"),
    "GUID_TIMEOUT": (lambda v: 0.1 < v <= 5.0, "how long a stopped stream keeps its last attitude "
                     "target before levelling (s); shorter is safer, above the stream period"),
    "FS_GCS_TIMEOUT": (lambda v: 1.0 <= v <= 5.0, "GCS heartbeat loss before the GCS failsafe (s); "
                       "long values leave a lost vehicle flying"),
    "FS_GCS_ENABLE": (lambda v: int(v) != 0, "the GCS failsafe: 0 leaves a drone whose station died levelled "
                      "and drifting at its height (GUID_TIMEOUT only levels it); 5 (always land) indoors"),
    "EK3_SRC1_POSXY": (lambda v: int(v) == 6, "6 = ExternalNav: the mocap gives position"),
    "EK3_SRC1_POSZ": (lambda v: int(v) in (1, 6), "1 baro or 6 ExternalNav"),
    "EK3_SRC1_YAW": (lambda v: int(v) in (1, 6), "6 = ExternalNav (mocap yaw; the compass is "
                     "useless indoors), 1 compass"),
    "EK3_SRC1_VELXY": (lambda v: int(v) in (0, 6), "0 none or 6 ExternalNav"),
    "EK3_SRC1_VELZ": (lambda v: int(v) in (0, 6), "0 none or 6 ExternalNav"),
    "VISO_TYPE": (lambda v: int(v) != 0, "must be set (1 MAVLink) for the EKF to use "
                  "ATT_POS_MOCAP / VISION_POSITION_ESTIMATE (reboot after setting)"),
}


def mode_name(custom_mode: int) -> str:
    return MODES.get(custom_mode, f"MODE_{custom_mode}")


def mode_params(name: str) -> tuple[float, float, float]:
    """DO_SET_MODE params for an ArduCopter mode name (``GUIDED_NOGPS``, ``LAND``, ...)."""
    key = name.upper()
    if key not in MODE_NUMBERS:
        raise ModeError(f"ArduPilot has no mode {name!r} (known: {', '.join(sorted(MODE_NUMBERS))})")
    return 1.0, float(MODE_NUMBERS[key]), 0.0


def mode_matches(name: str, custom_mode: int) -> bool:
    return MODE_NUMBERS.get(name.upper()) == custom_mode


#: FS_GCS_ENABLE -> what ArduCopter does when the GCS heartbeat stops (Copter 4.x)
GCS_FAILSAFE_ACTIONS = {0: "nothing (disabled)", 1: "RTL", 2: "RTL (continue a mission)", 3: "SmartRTL or RTL",
                        4: "SmartRTL or Land", 5: "Land", 6: "Auto DO_LAND_START or RTL"}


def speed_m_s(value: float) -> float:
    """WPNAV_SPEED_UP/DN are cm/s on ArduCopter; a value below 20 is taken as m/s already."""
    return value / 100.0 if value > 20.0 else value


@dataclass
class ArduPilotDialect:
    """What the encoders need to know of the vehicle (read from its parameters)."""

    name: str = "ardupilot"
    speed_up: float = 2.5  # m/s, WPNAV_SPEED_UP
    speed_dn: float = 1.5  # m/s, WPNAV_SPEED_DN
    thrust_is_thrust: bool = False  # GUID_OPTIONS bit 3
    guid_timeout: float = 3.0  # s
    hover_thrust: float = 0.5  # MOT_THST_HOVER, for the hold when thrust is thrust
    gcs_failsafe: int | None = None  # FS_GCS_ENABLE as read (None: not read)
    attitude_mode: str = "GUIDED_NOGPS"
    mocap: str = "ATT_POS_MOCAP"
    hold_mode: str = "LOITER"

    mode_name = staticmethod(mode_name)
    mode_params = staticmethod(mode_params)
    mode_matches = staticmethod(mode_matches)

    def climb_to_thrust(self, climb_rate: float) -> float:
        """Climb rate (m/s, up positive) to ArduPilot's thrust-as-climb-rate, clamped 0..1."""
        if climb_rate >= 0.0:
            t = 0.5 + climb_rate / (2.0 * self.speed_up)
        else:
            t = 0.5 + climb_rate / (2.0 * self.speed_dn)
        return min(1.0, max(0.0, t))

    def thrust_of(self, cmd: AttitudeCommand) -> float:
        if self.thrust_is_thrust:
            if cmd.thrust is None:
                raise ValueError("GUID_OPTIONS bit 3 is set (thrust is thrust): AttitudeCommand.thrust is needed")
            return min(1.0, max(-1.0, float(cmd.thrust)))
        return self.climb_to_thrust(cmd.climb_rate)

    def encode(self, cmd: AttitudeCommand, yaw_enu: float, time_boot_ms: int, sysid: int,
               compid: int) -> mavlink.MAVLink_set_attitude_target_message:
        """SET_ATTITUDE_TARGET: attitude + full body-rate triple (0, 0, yaw rate) + thrust."""
        q = frames.attitude_to_ned_q(cmd.roll, cmd.pitch, yaw_enu)
        return mavlink.MAVLink_set_attitude_target_message(
            time_boot_ms & 0xFFFFFFFF, sysid, compid, 0, q, 0.0, 0.0,
            frames.yaw_rate_enu_to_ned(cmd.yaw_rate), self.thrust_of(cmd))

    def hold_message(self, yaw_enu: float, time_boot_ms: int, sysid: int,
                     compid: int) -> mavlink.MAVLink_set_attitude_target_message:
        """Level at the current yaw, climb 0 (thrust 0.5, or hover thrust if thrust is thrust)."""
        thrust = self.hover_thrust if self.thrust_is_thrust else 0.5
        q = frames.attitude_to_ned_q(0.0, 0.0, yaw_enu)
        return mavlink.MAVLink_set_attitude_target_message(
            time_boot_ms & 0xFFFFFFFF, sysid, compid, 0, q, 0.0, 0.0, 0.0, thrust)

    def check_rate(self, period: float) -> None:
        if period >= self.guid_timeout:
            raise ValueError(f"stream period {period:g} s is not below GUID_TIMEOUT {self.guid_timeout:g} s")


def nan() -> float:
    return math.nan
