"""--drone-pose vehicle: where the autopilot's local frame is in the arena (issue 12: PX4's
local z origin was -0.42 to +0.70 m off the floor across boots, so the floor fell below
the arena)."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from groundstation.fakes.sitl.autopilot import make_autopilot
from groundstation.fakes.sitl.config import load_settings
from groundstation.config import ConfigError
from groundstation.flight import FloorReference
from groundstation.runtime import station_config_from_raw
from groundstation.types import Pose


def test_the_floor_is_the_pose_on_the_ground_frozen_at_arming():
    f = FloorReference()
    for i in range(30):  # on the ground the autopilot says z = +0.42 m (its origin is below the floor)
        p = f.apply(Pose.from_heading(i * 0.02, (1.0, 2.0, 0.42 + (0.001 if i % 2 else -0.001)), 0.0), True)
    assert p.position == pytest.approx((1.0, 2.0, 0.0), abs=2e-3) and f.found
    flying = f.apply(Pose.from_heading(1.0, (1.0, 2.0, 2.02), 0.0), False)  # armed: no more learning
    assert flying.position[2] == pytest.approx(1.6, abs=2e-3)
    assert "+0.42 m" in f.describe()


def test_a_configured_origin_wins_and_is_never_learned():
    f = FloorReference((0.5, -1.0, -0.3))
    p = f.apply(Pose.from_heading(0.0, (0.0, 0.0, 0.3), 0.0), True)
    assert p.position == pytest.approx((0.5, -1.0, 0.0))
    assert "vehicle_origin" in f.describe()


def test_station_toml_vehicle_origin():
    cfg = station_config_from_raw({"drones": {"D1": {"body": "d1", "vehicle_origin": [0.0, 0.5, -0.42]}}})
    assert cfg.drones[0].vehicle_origin == (0.0, 0.5, -0.42)
    assert station_config_from_raw({"drones": {"D1": {"body": "d1"}}}).drones[0].vehicle_origin is None
    with pytest.raises(ConfigError, match="vehicle_origin"):
        station_config_from_raw({"drones": {"D1": {"vehicle_origin": [1, 2]}}})


def test_the_fake_reports_from_its_own_local_origin():
    ap = make_autopilot("px4", load_settings("px4", overrides={"local_origin": [0.0, 0.0, -0.42],
                                                                "ready_delay_s": 0.0}).autopilot)
    ap.handle(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 32, 20000, 0, 0, 0, 0, 0),
              0.0)
    out = ap.advance(0.5)
    lp = [m for m in out if m.get_type() == "LOCAL_POSITION_NED"][-1]
    assert lp.z == pytest.approx(-0.42, abs=0.02)  # NED: the floor is 0.42 m above its origin
    assert ap.truth().position[2] == pytest.approx(0.0, abs=1e-9)
