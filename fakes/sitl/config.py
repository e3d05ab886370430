"""``sitl.toml``: read through :func:`groundstation.config.load_raw`, validated key by key.

Every error is a :class:`groundstation.config.ConfigError` naming the file and the key.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Mapping

from groundstation.config import ConfigError, load_raw

from .autopilot import AutopilotConfig
from .physics import YAW_MODELS, PhysicsParams

FILE = "sitl.toml"
PERSONALITIES = ("ardupilot", "px4")

# kind: "num" any finite, "pos" > 0, "nonneg" >= 0, "prob" in [0, 1), "bool", "vec3", "int", "sign" (+1 or -1),
# "yaw_model" (one of physics.YAW_MODELS)
SCHEMA: dict[str, dict[str, str]] = {
    "sitl": {"home": "vec3", "home_heading_deg": "num", "origin_lat_lon_alt": "vec3", "local_origin": "vec3",
             "physics_rate_hz": "pos",
             "gimbal": "bool", "camera": "bool", "gimbal_rate_dps": "pos", "land_detect_s": "nonneg"},
    "physics": {"mass_kg": "pos", "hover_throttle": "unit", "max_tilt_deg": "pos", "tilt_delay_s": "nonneg",
                "tilt_tau_s": "pos", "tilt_tau_scale": "pos", "yaw_model": "yaw_model", "yaw_delay_s": "nonneg",
                "yaw_kp": "pos", "yaw_rate_max_dps": "nonneg", "yaw_accel_max_dps2": "pos", "yaw_tr_s": "pos",
                "yaw_wr": "pos", "yaw_zr": "pos", "yaw_tc_s": "pos", "yaw_track_ff": "nonneg", "yaw_tie": "sign",
                "yaw_lag_scale": "pos", "yaw_sign": "sign",
                "motor_tau_s": "pos", "drag_lin": "nonneg", "drag_quad": "nonneg", "ground_friction": "nonneg"},
    "noise": {"position_m": "nonneg", "velocity_mps": "nonneg", "attitude_deg": "nonneg"},
    "wind": {"mean_mps": "vec3", "gust_std_mps": "nonneg", "gust_tau_s": "pos"},
    "link": {"latency_s": "nonneg", "loss": "prob"},
    "battery": {"cells": "int", "capacity_mah": "pos", "resistance_ohm": "nonneg", "idle_current_a": "nonneg",
                "hover_current_a": "nonneg"},
}
PERSONALITY_KEYS = {"ready_delay_s": "nonneg", "wait_for_client": "bool", "extnav_settle_s": "nonneg",
                    "extnav_requires_origin": "bool", "commander_delay_s": "nonneg", "land_detect_s": "nonneg"}
PARAM_NAME = re.compile(r"^[A-Z][A-Z0-9_]{0,15}$")


@dataclass(frozen=True)
class SitlSettings:
    """What the server needs: the autopilot's config plus the link and clock options."""

    autopilot: AutopilotConfig
    latency_s: float = 0.0
    loss: float = 0.0
    wait_for_client: bool = True


def _check(value: Any, kind: str, where: str) -> Any:
    if kind == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: must be true or false, got {value!r}")
        return value
    if kind == "vec3":
        if not isinstance(value, list) or len(value) != 3:
            raise ConfigError(f"{where}: must be [x, y, z], got {value!r}")
        return tuple(_check(v, "num", where) for v in value)
    if kind == "sign":
        if isinstance(value, bool) or value not in (1, -1):
            raise ConfigError(f"{where}: must be 1 or -1, got {value!r}")
        return int(value)
    if kind == "yaw_model":
        if value not in YAW_MODELS:
            raise ConfigError(f"{where}: must be one of {', '.join(map(repr, YAW_MODELS))}, got {value!r}")
        return value
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
            raise ConfigError(f"{where}: must be a positive whole number, got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{where}: must be a number, got {value!r}")
    if kind == "pos" and value <= 0:
        raise ConfigError(f"{where}: must be positive, got {value!r}")
    if kind == "nonneg" and value < 0:
        raise ConfigError(f"{where}: must not be negative, got {value!r}")
    if kind == "prob" and not 0 <= value < 1:
        raise ConfigError(f"{where}: must be in [0, 1), got {value!r}")
    if kind == "unit" and not 0 < value <= 1:
        raise ConfigError(f"{where}: must be in (0, 1], got {value!r}")
    return float(value)


def _table(raw: Mapping, name: str, where: str) -> Mapping:
    t = raw.get(name)
    if not isinstance(t, Mapping):
        raise ConfigError(f"{where}: missing table [{name}]")
    return t


def _validate(raw: Mapping) -> dict:
    """Every key checked; returns {table: {key: value}} with personalities nested."""
    out: dict = {}
    for key in raw:
        if key not in SCHEMA and key not in PERSONALITIES:
            raise ConfigError(f"{FILE}: unknown table [{key}] (known: {', '.join(list(SCHEMA) + list(PERSONALITIES))})")
    for name, keys in SCHEMA.items():
        t = _table(raw, name, FILE)
        for key in t:
            if key not in keys:
                raise ConfigError(f"{FILE}: {name}.{key}: unknown key (known: {', '.join(keys)})")
        out[name] = {}
        for key, kind in keys.items():
            if key not in t:
                raise ConfigError(f"{FILE}: {name}: missing key {key!r}")
            out[name][key] = _check(t[key], kind, f"{FILE}: {name}.{key}")
    for pers in PERSONALITIES:
        t = _table(raw, pers, FILE)
        o: dict = {"physics": {}, "params": {}}
        for key, value in t.items():
            where = f"{FILE}: {pers}.{key}"
            if key == "physics":
                if not isinstance(value, Mapping):
                    raise ConfigError(f"{where}: must be a table")
                for k, v in value.items():
                    if k not in SCHEMA["physics"]:
                        raise ConfigError(f"{where}.{k}: unknown key (known: {', '.join(SCHEMA['physics'])})")
                    o["physics"][k] = _check(v, SCHEMA["physics"][k], f"{where}.{k}")
            elif key == "params":
                if not isinstance(value, Mapping):
                    raise ConfigError(f"{where}: must be a table")
                for k, v in value.items():
                    if not PARAM_NAME.match(k):
                        raise ConfigError(f"{where}.{k}: not a parameter name (A-Z, 0-9, _; at most 16)")
                    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                        raise ConfigError(f"{where}.{k}: must be a number, got {v!r}")
                    o["params"][k] = v
            elif key in PERSONALITY_KEYS:
                o[key] = _check(value, PERSONALITY_KEYS[key], where)
            else:
                raise ConfigError(f"{where}: unknown key (known: {', '.join(PERSONALITY_KEYS)}, physics, params)")
        if "ready_delay_s" not in o:
            raise ConfigError(f"{FILE}: {pers}: missing key 'ready_delay_s'")
        out[pers] = o
    return out


def apply_overrides(raw: dict, overrides: Mapping[str, Any] | None, personality: str) -> dict:
    """Put in-process overrides over the raw file: ``"a.b.c"`` is a path; a bare key is
    looked up in the personality's table, then [sitl], [physics], [noise], [wind], [link],
    [battery]; an upper-case bare key is a parameter of the personality."""
    if not overrides:
        return raw
    raw = {k: (dict(v) if isinstance(v, Mapping) else v) for k, v in raw.items()}
    pers = raw.setdefault(personality, {})
    pers["physics"] = dict(pers.get("physics", {}))
    pers["params"] = dict(pers.get("params", {}))
    for key, value in overrides.items():
        if "." in key:
            parts = key.split(".")
            t = raw
            for part in parts[:-1]:
                nxt = t.get(part)
                if not isinstance(nxt, dict):
                    nxt = dict(nxt) if isinstance(nxt, Mapping) else {}
                    t[part] = nxt
                t = nxt
            t[parts[-1]] = value
            continue
        if key in PERSONALITY_KEYS:
            pers[key] = value
            continue
        for table in SCHEMA:
            if key in SCHEMA[table]:
                raw[table][key] = value
                break
        else:
            if PARAM_NAME.match(key):
                pers["params"][key] = value
            else:
                raise ConfigError(f"overrides: {key!r}: not a key of {FILE}")
    return raw


def load_settings(personality: str, config_dir: str | Path | None = None, overrides: Mapping | None = None,
                  seed: int = 0, sysid: int = 1) -> SitlSettings:
    """The validated settings of one personality."""
    if personality not in PERSONALITIES:
        raise ConfigError(f"--autopilot {personality!r}: expected one of {', '.join(PERSONALITIES)}")
    raw = load_raw(config_dir).get(FILE)
    if raw is None:
        raise ConfigError(f"{FILE}: missing from the default configuration")
    v = _validate(apply_overrides(raw, overrides, personality))
    phys = dict(v["physics"])
    phys.update(v[personality]["physics"])
    noise, wind, bat = v["noise"], v["wind"], v["battery"]
    pp = PhysicsParams(
        mass=phys["mass_kg"], hover_throttle=phys["hover_throttle"], max_tilt=math.radians(phys["max_tilt_deg"]),
        tilt_delay=phys["tilt_delay_s"], tilt_tau=phys["tilt_tau_s"], tilt_tau_scale=phys["tilt_tau_scale"],
        yaw_model=phys["yaw_model"], yaw_delay=phys["yaw_delay_s"], yaw_kp=phys["yaw_kp"],
        yaw_rate_max=math.radians(phys["yaw_rate_max_dps"]), yaw_accel_max=math.radians(phys["yaw_accel_max_dps2"]),
        yaw_tr=phys["yaw_tr_s"], yaw_wr=phys["yaw_wr"], yaw_zr=phys["yaw_zr"], yaw_tc=phys["yaw_tc_s"],
        yaw_track_ff=phys["yaw_track_ff"], yaw_tie=phys["yaw_tie"],
        yaw_lag_scale=phys["yaw_lag_scale"], yaw_sign=phys["yaw_sign"],
        motor_tau=phys["motor_tau_s"], drag_lin=phys["drag_lin"],
        drag_quad=phys["drag_quad"], ground_friction=phys["ground_friction"], wind_mean=wind["mean_mps"],
        gust_std=wind["gust_std_mps"], gust_tau=wind["gust_tau_s"], noise_pos=noise["position_m"],
        noise_vel=noise["velocity_mps"], noise_att=math.radians(noise["attitude_deg"]),
        battery_cells=bat["cells"], battery_capacity_mah=bat["capacity_mah"],
        battery_resistance=bat["resistance_ohm"], idle_current=bat["idle_current_a"],
        hover_current=bat["hover_current_a"])
    s, p = v["sitl"], v[personality]
    base = AutopilotConfig()
    ap = AutopilotConfig(
        physics=pp, params=dict(p["params"]), ready_delay_s=p["ready_delay_s"], home=s["home"],
        home_yaw=math.radians(s["home_heading_deg"]), origin_lat_lon_alt=s["origin_lat_lon_alt"],
        local_origin=s["local_origin"],
        physics_rate_hz=s["physics_rate_hz"], seed=seed, sysid=sysid, gimbal=s["gimbal"], camera=s["camera"],
        gimbal_rate=math.radians(s["gimbal_rate_dps"]), land_detect_s=p.get("land_detect_s", s["land_detect_s"]),
        extnav_settle_s=p.get("extnav_settle_s", base.extnav_settle_s),
        extnav_requires_origin=p.get("extnav_requires_origin", base.extnav_requires_origin),
        commander_delay_s=p.get("commander_delay_s", base.commander_delay_s))
    return SitlSettings(ap, v["link"]["latency_s"], v["link"]["loss"],
                        p.get("wait_for_client", personality == "ardupilot"))


__all__ = ["SitlSettings", "load_settings", "apply_overrides", "replace"]
