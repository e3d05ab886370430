"""``config/vehicle.toml``, validated: every bad key is a ConfigError naming file and key."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from groundstation.config import ConfigError, load_raw

FILE = "vehicle.toml"
MOCAP_MESSAGES = ("ATT_POS_MOCAP", "VISION_POSITION_ESTIMATE")


@dataclass(frozen=True)
class VehicleSettings:
    link_loss_s: float = 3.0
    #: record every MAVLink frame of the link to a .tlog beside the flight log
    tlog: bool = True
    gcs_system_id: int = 255
    gcs_component_id: int = 190
    heartbeat_hz: float = 1.0
    command_timeout_s: float = 1.0
    command_retries: int = 3
    mode_confirm_s: float = 3.0
    stream_rate_hz: float = 50.0
    stream_slack: float = 1.0
    telemetry_hz: float = 50.0
    status_hz: float = 2.0
    dialect: str | None = None
    ardupilot_mocap: str = "ATT_POS_MOCAP"
    ardupilot_hold_mode: str = "LOITER"
    px4_mocap: str = "VISION_POSITION_ESTIMATE"
    px4_hold_mode: str = "AUTO.LOITER"
    px4_offboard_warmup_s: float = 1.2


_SCHEMA: dict[str, dict[str, tuple[str, str]]] = {
    # table -> key -> (field, kind)
    "link": {"link_loss_s": ("link_loss_s", "pos"), "gcs_system_id": ("gcs_system_id", "id"),
             "gcs_component_id": ("gcs_component_id", "id"), "heartbeat_hz": ("heartbeat_hz", "pos"),
             "tlog": ("tlog", "bool")},
    "commands": {"timeout_s": ("command_timeout_s", "pos"), "retries": ("command_retries", "count"),
                 "mode_confirm_s": ("mode_confirm_s", "pos")},
    "stream": {"rate_hz": ("stream_rate_hz", "pos"), "slack": ("stream_slack", "frac"),
               "telemetry_hz": ("telemetry_hz", "pos"), "status_hz": ("status_hz", "pos")},
    "dialect": {"force": ("dialect", "dialect")},
    "ardupilot": {"mocap": ("ardupilot_mocap", "mocap"), "hold_mode": ("ardupilot_hold_mode", "str")},
    "px4": {"mocap": ("px4_mocap", "mocap"), "hold_mode": ("px4_hold_mode", "str"),
            "offboard_warmup_s": ("px4_offboard_warmup_s", "pos")},
}


def _value(kind: str, value: Any, where: str) -> Any:
    if kind == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: must be true or false, got {value!r}")
        return value
    if kind in ("pos", "frac"):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ConfigError(f"{where}: must be a number, got {value!r}")
        if kind == "pos" and value <= 0:
            raise ConfigError(f"{where}: must be positive, got {value!r}")
        if kind == "frac" and not 0 <= value <= 1:
            raise ConfigError(f"{where}: must be within [0, 1], got {value!r}")
        return float(value)
    if kind in ("id", "count"):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: must be an integer, got {value!r}")
        lo, hi = (1, 255) if kind == "id" else (1, 100)
        if not lo <= value <= hi:
            raise ConfigError(f"{where}: must be within {lo}..{hi}, got {value!r}")
        return value
    if not isinstance(value, str):
        raise ConfigError(f"{where}: must be a string, got {value!r}")
    if kind == "dialect":
        if value not in ("", "ardupilot", "px4"):
            raise ConfigError(f"{where}: must be \"\", \"ardupilot\" or \"px4\", got {value!r}")
        return value or None
    if kind == "mocap" and value not in MOCAP_MESSAGES:
        raise ConfigError(f"{where}: must be one of {', '.join(MOCAP_MESSAGES)}, got {value!r}")
    if kind == "str" and not value:
        raise ConfigError(f"{where}: must not be empty")
    return value


def parse_settings(raw: Mapping[str, Any], where: str = FILE) -> VehicleSettings:
    """Validate the ``vehicle.toml`` table; unknown tables and keys are errors too."""
    fields: dict[str, Any] = {}
    for table, value in raw.items():
        if table not in _SCHEMA:
            raise ConfigError(f"{where}: unknown table [{table}] (known: {', '.join(_SCHEMA)})")
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where}: {table} must be a table")
        for key, item in value.items():
            if key not in _SCHEMA[table]:
                raise ConfigError(f"{where}: unknown key {table}.{key} "
                                  f"(known: {', '.join(_SCHEMA[table])})")
            name, kind = _SCHEMA[table][key]
            fields[name] = _value(kind, item, f"{where}: {table}.{key}")
    return VehicleSettings(**fields)


def load_settings(config_dir: str | Path | None = None) -> VehicleSettings:
    """The shipped ``vehicle.toml`` with the user folder's keys on top."""
    return parse_settings(load_raw(config_dir).get(FILE, {}))
