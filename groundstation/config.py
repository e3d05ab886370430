"""Configuration: the shipped TOML defaults, overridden by a user folder.

The defaults live in the checkout's top-level ``config/`` folder, which is installed as
the package ``groundstation.defaults``: they are found the same way from a source tree,
an editable install or a wheel. A user folder (``--config DIR``) holds files of the same
names; each key it gives replaces the default's, table by table. Every bad value is a
:class:`ConfigError` that names the file and the key.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from groundstation.framing.camera import GIMBAL_AXES, Camera, Mount
from groundstation.types import Profile, ScreenX, ScreenY, ShotSize, VerticalAngle

FILES = ("framing.toml", "camera.toml", "arena.toml")
#: Files other parts of the project own (the SITL fake, the vehicle drivers): read by
#: :func:`load_raw` like the others, parsed and validated by their owners.
OTHER_FILES = ("sitl.toml", "vehicle.toml", "mocap.toml", "scenarios.toml", "control.toml", "planner.toml",
               "station.toml", "crew.toml", "editor.toml")


class ConfigError(ValueError):
    """A configuration value that is missing or wrong; the message names file and key."""


def _merge(base: dict, over: Mapping) -> dict:
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def _read_toml(text: str, where: str) -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def defaults_dir():
    """Where the shipped defaults are: the installed package, or the source tree's config/.

    Running from a checkout (``python -m pytest`` in it) imports ``groundstation`` from the
    tree, where ``groundstation.defaults`` is not a folder, so fall back to ``config/``.
    """
    try:
        return resources.files("groundstation.defaults")
    except ModuleNotFoundError:
        tree = Path(__file__).resolve().parent.parent / "config"
        if (tree / "framing.toml").is_file():
            return tree
        raise ConfigError("the default configuration is missing: neither the package "
                          "groundstation.defaults nor a config/ folder beside groundstation/") from None


def load_raw(user_dir: str | Path | None = None) -> dict[str, dict]:
    """Every config file as a dict: the defaults, with the user folder's keys on top."""
    defaults = defaults_dir()
    raw: dict[str, dict] = {}
    for name in FILES + OTHER_FILES:
        entry = defaults.joinpath(name)
        if name in FILES or entry.is_file():
            raw[name] = _read_toml(entry.read_text(encoding="utf-8"), f"defaults/{name}")
    if user_dir is not None:
        folder = Path(user_dir)
        if not folder.is_dir():
            raise ConfigError(f"--config {folder}: not a folder")
        for name in FILES + OTHER_FILES:
            path = folder / name
            if path.exists():
                raw[name] = _merge(raw.get(name, {}), _read_toml(path.read_text(encoding="utf-8"), str(path)))
    return raw


def _get(table: Mapping, key: str, where: str) -> Any:
    if key not in table:
        raise ConfigError(f"{where}: missing key {key!r}")
    return table[key]


def number(value: Any, where: str, positive: bool = False) -> float:
    """A finite config number (and positive if asked), or a ConfigError naming ``where``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{where}: must be a number, got {value!r}")
    if positive and value <= 0:
        raise ConfigError(f"{where}: must be positive, got {value!r}")
    return float(value)


_number = number


@dataclass(frozen=True)
class SizeEntry:
    framed_height: float  # m
    eye_line: float  # normalized screen y


@dataclass(frozen=True)
class FramingConfig:
    """The director's tables (radians and metres)."""

    sizes: Mapping[ShotSize, SizeEntry]
    profiles: Mapping[Profile, float]
    vertical_angles: Mapping[VerticalAngle, float]
    screen_x: Mapping[ScreenX, float]
    screen_y: Mapping[ScreenY, float]
    default_profile: Profile
    default_vertical_angle: VerticalAngle
    first_screen: ScreenX
    second_screen: ScreenX
    shoulder_distance: float


@dataclass(frozen=True)
class ArenaConfig:
    size: tuple[float, float, float]  # m
    geofence_margin: float  # m
    actor_radius: float  # m
    #: m above the floor a drone flies its shots and holds at: the navigator's floor
    #: (take-off and landing cross it; nothing else flies below it)
    min_height: float = 0.5


@dataclass(frozen=True)
class Config:
    framing: FramingConfig
    cameras: Mapping[str, Camera]
    default_camera: str
    arena: ArenaConfig

    def camera(self, name: str | None = None) -> Camera:
        key = name or self.default_camera
        if key not in self.cameras:
            raise ConfigError(f"camera.toml: no camera {key!r} (known: {', '.join(sorted(self.cameras))})")
        return self.cameras[key]


def _enum_table(enum_cls, table: Mapping, where: str, convert) -> dict:
    out = {}
    for member in enum_cls:
        out[member] = convert(_get(table, member.value, where), f"{where}.{member.value}")
    return out


def _enum_value(enum_cls, value: Any, where: str):
    try:
        return enum_cls(value)
    except ValueError:
        allowed = ", ".join(m.value for m in enum_cls)
        raise ConfigError(f"{where}: {value!r} is not one of {allowed}") from None


def _framing(raw: Mapping) -> FramingConfig:
    f = "framing.toml"
    sizes_t = _get(raw, "shot_sizes", f)
    sizes = {}
    for size in ShotSize:
        entry = _get(sizes_t, size.value, f"{f}: shot_sizes")
        w = f"{f}: shot_sizes.{size.value}"
        if not isinstance(entry, Mapping):
            raise ConfigError(f"{w}: must be a table with framed_height and eye_line")
        eye = _number(_get(entry, "eye_line", w), f"{w}.eye_line")
        if not -1.0 < eye < 1.0:
            raise ConfigError(f"{w}.eye_line: must be inside the frame (-1, 1), got {eye}")
        sizes[size] = SizeEntry(_number(_get(entry, "framed_height", w), f"{w}.framed_height", positive=True), eye)
    deg = lambda v, w: math.radians(_number(v, w))  # noqa: E731
    profiles = _enum_table(Profile, _get(raw, "profiles", f), f"{f}: profiles", deg)
    vangles = _enum_table(VerticalAngle, _get(raw, "vertical_angles", f), f"{f}: vertical_angles", deg)
    for member, value in vangles.items():
        if abs(value) >= math.pi / 2:
            raise ConfigError(f"{f}: vertical_angles.{member.value}: must be within (-90, 90) degrees")
    screen = _get(raw, "screen", f)
    sx = _enum_table(ScreenX, screen, f"{f}: screen", _number)
    sy = _enum_table(ScreenY, screen, f"{f}: screen", _number)
    for key, value in list(sx.items()) + list(sy.items()):
        if not -1.0 < value < 1.0:
            raise ConfigError(f"{f}: screen.{key.value}: must be inside the frame (-1, 1), got {value}")
    d = _get(raw, "defaults", f)
    two = _get(raw, "two_shot", f)
    return FramingConfig(
        sizes=sizes,
        profiles=profiles,
        vertical_angles=vangles,
        screen_x=sx,
        screen_y=sy,
        default_profile=_enum_value(Profile, _get(d, "profile", f"{f}: defaults"), f"{f}: defaults.profile"),
        default_vertical_angle=_enum_value(VerticalAngle, _get(d, "vertical_angle", f"{f}: defaults"),
                                           f"{f}: defaults.vertical_angle"),
        first_screen=_enum_value(ScreenX, _get(d, "first_screen", f"{f}: defaults"), f"{f}: defaults.first_screen"),
        second_screen=_enum_value(ScreenX, _get(d, "second_screen", f"{f}: defaults"), f"{f}: defaults.second_screen"),
        shoulder_distance=_number(_get(two, "shoulder_distance", f"{f}: two_shot"),
                                  f"{f}: two_shot.shoulder_distance", positive=True),
    )


def _axes(value: Any, where: str) -> tuple[str, ...]:
    """A gimbal's ``axes`` list: known names, no repeats, with "pitch" among them."""
    allowed = ", ".join(repr(a) for a in GIMBAL_AXES)
    if not isinstance(value, list) or not all(isinstance(a, str) for a in value):
        raise ConfigError(f"{where}: must be a list of axis names ({allowed}), got {value!r}")
    for a in value:
        if a not in GIMBAL_AXES:
            raise ConfigError(f"{where}: unknown axis {a!r} (known: {allowed})")
    if len(set(value)) != len(value):
        raise ConfigError(f"{where}: an axis is listed twice: {value!r}")
    if "pitch" not in value:
        raise ConfigError(f"{where}: a gimbal needs \"pitch\" (use mount = \"fixed\" for none), got {value!r}")
    return tuple(value)


def camera_from_table(table: Mapping, where: str) -> Camera:
    """A :class:`Camera` from one ``[cameras.NAME]`` table (degrees in, radians out)."""
    hfov = _number(_get(table, "hfov_deg", where), f"{where}.hfov_deg", positive=True)
    if hfov >= 180.0:
        raise ConfigError(f"{where}.hfov_deg: must be below 180, got {hfov}")
    aspect = _number(_get(table, "aspect", where), f"{where}.aspect", positive=True)
    kind = _get(table, "mount", where)
    if kind == "fixed":
        for key in ("axes", "roll_limit_deg", "yaw_limit_deg"):
            if key in table and table[key] != []:
                raise ConfigError(f"{where}.{key}: a fixed mount has no gimbal axes (use mount = \"gimbal\")")
        mount = Mount("fixed", pitch=math.radians(_number(_get(table, "pitch_deg", where), f"{where}.pitch_deg")))
    elif kind == "gimbal":
        lo = _number(_get(table, "pitch_min_deg", where), f"{where}.pitch_min_deg")
        hi = _number(_get(table, "pitch_max_deg", where), f"{where}.pitch_max_deg")
        if lo > hi:
            raise ConfigError(f"{where}: pitch_min_deg {lo} is above pitch_max_deg {hi}")
        axes = _axes(table.get("axes", ["roll", "pitch"]), f"{where}.axes")
        limits = {}
        for key, field_name in (("roll_limit_deg", "roll_limit"), ("yaw_limit_deg", "yaw_limit")):
            if key in table:
                value = _number(table[key], f"{where}.{key}")
                if value < 0.0:
                    raise ConfigError(f"{where}.{key}: must not be negative, got {value}")
                limits[field_name] = math.radians(value)
        if "yaw_limit" in limits and limits["yaw_limit"] > 0.0 and "yaw" not in axes:
            raise ConfigError(f"{where}.yaw_limit_deg: needs \"yaw\" in axes, got axes = {list(axes)!r}")
        mount = Mount("gimbal", pitch=0.0, pitch_min=math.radians(lo), pitch_max=math.radians(hi), axes=axes,
                      **limits)
    else:
        raise ConfigError(f"{where}.mount: must be 'fixed' or 'gimbal', got {kind!r}")
    zoom_max = _number(table.get("zoom_max", 1.0), f"{where}.zoom_max")
    if zoom_max < 1.0:
        raise ConfigError(f"{where}.zoom_max: a lens's longest focal length over its widest, at least 1, got {zoom_max}")
    return Camera(math.radians(hfov), aspect, mount, zoom_max)


def _cameras(raw: Mapping) -> tuple[dict[str, Camera], str]:
    f = "camera.toml"
    tables = _get(raw, "cameras", f)
    cams = {name: camera_from_table(t, f"{f}: cameras.{name}") for name, t in tables.items()}
    default = _get(raw, "default", f)
    if default not in cams:
        raise ConfigError(f"{f}: default camera {default!r} is not among {', '.join(sorted(cams))}")
    return cams, default


def _arena(raw: Mapping) -> ArenaConfig:
    f = "arena.toml"
    a = _get(raw, "arena", f)
    size = _get(a, "size", f"{f}: arena")
    if not isinstance(size, list) or len(size) != 3:
        raise ConfigError(f"{f}: arena.size: must be [x, y, z] in metres, got {size!r}")
    s = _get(raw, "safety", f)
    return ArenaConfig(
        size=tuple(_number(v, f"{f}: arena.size", positive=True) for v in size),
        geofence_margin=_number(_get(a, "geofence_margin", f"{f}: arena"), f"{f}: arena.geofence_margin"),
        actor_radius=_number(_get(s, "actor_radius", f"{f}: safety"), f"{f}: safety.actor_radius", positive=True),
        min_height=_number(a.get("min_height", 0.5), f"{f}: arena.min_height"),
    )


def load_config(user_dir: str | Path | None = None) -> Config:
    """The whole configuration, validated."""
    raw = load_raw(user_dir)
    cams, default = _cameras(raw["camera.toml"])
    return Config(framing=_framing(raw["framing.toml"]), cameras=cams, default_camera=default,
                  arena=_arena(raw["arena.toml"]))
