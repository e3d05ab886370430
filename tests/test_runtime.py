"""The runtime's pure parts: the clock, station config, vehicle URLs, framing error."""

from __future__ import annotations

import asyncio
import math

import pytest

from groundstation.config import ConfigError, load_config
from groundstation.framing.camera import Orientation
from groundstation.runtime import (Clock, StationConfig, camera_pose, framing_of, load_station_config,
                                   station_config_from_raw, vehicle_urls)
from groundstation.types import Pose


def test_the_clock_runs_speed_station_seconds_per_wall_second():
    async def body():
        c = Clock(4.0)
        t0 = c.now()
        await c.sleep(0.4)  # 0.1 wall seconds
        return c.now() - t0

    elapsed = asyncio.run(body())
    assert 0.39 <= elapsed < 1.5
    c = Clock(2.0)
    assert c.from_monotonic(c.to_monotonic(12.5)) == pytest.approx(12.5)
    with pytest.raises(ValueError):
        Clock(0.0)


def test_station_config_defaults_and_errors_name_the_key():
    cfg = load_station_config()
    assert cfg.rate_hz == 50.0 and cfg.drones[0].name == "D1" and cfg.drones[0].body == "drone1"
    with pytest.raises(ConfigError, match="station: unknown key 'rate'"):
        station_config_from_raw({"station": {"rate": 5}})
    with pytest.raises(ConfigError, match=r"station\.rate_hz"):
        station_config_from_raw({"station": {"rate_hz": -1}})
    with pytest.raises(ConfigError, match="drones.D2: unknown key 'cam'"):
        station_config_from_raw({"drones": {"D2": {"cam": "x"}}})


def test_vehicle_urls_by_order_or_by_name():
    cfg = station_config_from_raw({"drones": {"D1": {"body": "a"}, "D2": {"body": "b", "vehicle": "udp:1.2.3.4:5"}}})
    assert vehicle_urls(cfg, ["tcp:127.0.0.1:5760"]) == {"D1": "tcp:127.0.0.1:5760", "D2": "udp:1.2.3.4:5"}
    assert vehicle_urls(cfg, ["D2=tcp:h:1", "tcp:h:2"]) == {"D1": "tcp:h:2", "D2": "tcp:h:1"}
    with pytest.raises(ConfigError, match="no vehicle URL for D1"):
        vehicle_urls(cfg, [])
    with pytest.raises(ConfigError, match="no drone 'D9'"):
        vehicle_urls(cfg, ["D9=tcp:h:1"])
    with pytest.raises(ConfigError, match="more vehicles than drones"):
        vehicle_urls(cfg, ["tcp:h:1", "tcp:h:2", "tcp:h:3"])


def test_framing_error_through_the_drones_real_camera():
    camera = load_config().camera("gimbal")
    drone = Pose.from_heading(0.0, (-2.0, 0.0, 1.6), 0.0)
    position, orientation = camera_pose(drone, camera, 0.0)
    assert orientation == Orientation(0.0, 0.0, 0.0)
    actor = Pose(0.0, (0.0, 0.0, 1.6))
    err, inside, screen = framing_of(camera, position, orientation, {"A": actor}, {"A": (0.0, 0.0)})
    assert err == pytest.approx(0.0, abs=1e-12) and inside and screen["A"] == pytest.approx((0.0, 0.0))
    err, inside, _ = framing_of(camera, position, orientation, {"A": actor}, {"A": (1 / 3, 0.0)})
    assert err == pytest.approx(1 / 3) and inside
    behind = Pose(0.0, (-4.0, 0.0, 1.6))
    err, inside, _ = framing_of(camera, position, orientation, {"A": behind}, {"A": (0.0, 0.0)})
    assert not inside and err == 2.0
    assert framing_of(camera, position, orientation, {}, {}) == (None, None, {})
