"""The tracker: velocity through jitter and drops, staleness, rejections, headings, config."""

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from groundstation.config import ConfigError
from groundstation.frames import motive_q_to_enu
from groundstation.types import Pose, PoseFrame
from groundstation.world import REASONS, Tracker, TrackerConfig, load_tracker_config

ROOT = Path(__file__).resolve().parent.parent


def frame(t, **bodies):
    return PoseFrame(t, bodies)


@settings(max_examples=40, deadline=None)
@given(vel=st.tuples(*[st.floats(-4.0, 4.0)] * 3),
       start=st.tuples(*[st.floats(-5.0, 5.0)] * 3),
       seed=st.integers(0, 2 ** 32 - 1),
       rate=st.sampled_from([60.0, 100.0, 120.0]))
def test_constant_velocity_converges_through_jitter_and_drops(vel, start, seed, rate):
    rng = np.random.default_rng(seed)
    tracker = Tracker(TrackerConfig(position_sigma=0.002))
    v, p0 = np.array(vel), np.array(start)
    dt = 1.0 / rate
    n = int(3.0 * rate)
    ws = None
    for k in range(n):
        t = k * dt + rng.uniform(-0.1, 0.1) * dt  # timestamp jitter, poses carry their own time
        if k > 0 and rng.random() < 0.3:  # 30 % dropped frames
            continue
        p = p0 + v * t + rng.normal(0.0, 0.002, 3)  # 2 mm position jitter
        ws = tracker.update(frame(t, body=Pose(t, tuple(p))))
    err = np.linalg.norm(np.array(ws.velocities["body"]) - v)
    assert err < 0.3, err
    assert np.linalg.norm(ws.accelerations["body"]) < 3.0
    assert not ws.stale


def test_constant_acceleration_is_estimated():
    tracker = Tracker()
    a = np.array([1.0, -0.5, 0.2])
    for k in range(400):
        t = k / 100
        tracker.update(frame(t, d=Pose(t, tuple(0.5 * a * t * t))))
    ws = tracker.state(3.99)
    assert np.allclose(ws.accelerations["d"], a, atol=0.2)
    assert np.allclose(ws.velocities["d"], a * 3.99, atol=0.05)


def test_missing_frames_are_predictions():
    tracker = Tracker()
    for k in range(100):
        t = k / 100
        tracker.update(frame(t, b=Pose(t, (t, 0.0, 0.0))))
    before = tracker.state(0.99).velocities["b"]
    later = tracker.state(1.05)  # no frame for 60 ms: extrapolated, not changed
    assert later.velocities["b"] == pytest.approx(before, abs=0.05)
    assert tracker.state(0.99).velocities["b"] == before
    ws = tracker.update(frame(1.2, b=Pose(1.2, (1.2, 0.0, 0.0))))  # back after a gap
    assert ws.velocities["b"][0] == pytest.approx(1.0, abs=0.05)
    assert tracker.rejections == {}


def test_staleness_per_body_with_timeout():
    tracker = Tracker(TrackerConfig(timeout=0.2))
    tracker.update(frame(0.0, a=Pose(0.0, (0, 0, 0)), b=Pose(0.0, (1, 0, 0))))
    ws = tracker.update(frame(0.15, a=Pose(0.15, (0, 0, 0))))
    assert ws.stale == frozenset()
    ws = tracker.update(frame(0.3, a=Pose(0.3, (0, 0, 0))))
    assert ws.stale == {"b"}
    assert set(ws.bodies) == {"a", "b"} and ws.bodies["b"].t == 0.0
    assert tracker.state(0.6).stale == {"a", "b"}
    ws = tracker.update(frame(0.65, b=Pose(0.65, (1, 0, 0))))
    assert ws.stale == {"a"}


def test_config_file_and_defaults_agree():
    table = tomllib.loads((ROOT / "config" / "mocap.toml").read_text())["tracker"]
    assert TrackerConfig.from_table(table) == TrackerConfig()
    assert load_tracker_config() == TrackerConfig()


def test_config_errors_name_the_key():
    with pytest.raises(ConfigError, match="tracker.timeout_s"):
        TrackerConfig.from_table({"timeout_s": -1})
    with pytest.raises(ConfigError, match="unknown key 'speed'"):
        TrackerConfig.from_table({"speed": 3})
    with pytest.raises(ConfigError, match="max_speed_mps"):
        TrackerConfig.from_table({"max_speed_mps": True})


def test_every_rejection_reason_is_counted():
    tracker = Tracker(TrackerConfig(max_speed=10.0, quaternion_tolerance=0.05))
    tracker.update(frame(0.0, a=Pose(0.0, (0, 0, 0))))
    bad = [
        ("nonfinite", Pose(0.01, (math.nan, 0, 0))),
        ("nonfinite", Pose(0.01, (0, math.inf, 0))),
        ("nonfinite", Pose(0.01, (0, 0, 0), (1.0, math.nan, 0, 0))),
        ("nonfinite", Pose(math.nan, (0, 0, 0))),
        ("nonfinite", Pose(0.01, (0, None, 0))),
        ("nonfinite", Pose(0.01, (0, 0))),
        ("zero_quaternion", Pose(0.01, (0, 0, 0), (0.0, 0.0, 0.0, 0.0))),
        ("non_unit_quaternion", Pose(0.01, (0, 0, 0), (2.0, 0.0, 0.0, 0.0))),
        ("non_unit_quaternion", Pose(0.01, (0, 0, 0), (0.5, 0.0, 0.0, 0.0))),
        ("out_of_order", Pose(0.0, (0, 0, 0))),
        ("out_of_order", Pose(-1.0, (0, 0, 0))),
        ("teleport", Pose(0.01, (0.5, 0, 0))),  # 50 m/s
    ]
    for reason, pose in bad:
        before = tracker.rejections[reason]
        ws = tracker.update(frame(0.01, a=pose))
        assert tracker.rejections[reason] == before + 1, reason
        assert ws.bodies["a"].t == 0.0  # the last good pose stands
    assert set(tracker.rejections) == set(REASONS)
    assert sum(tracker.rejections.values()) == len(bad)
    assert tracker.rejections_by_body["a"] == tracker.rejections
    assert tracker.accepted == 1
    # within tolerance: normalised and accepted
    assert tracker.add("a", Pose(0.02, (0.01, 0, 0), (1.03, 0.0, 0.0, 0.0)))
    assert tracker.state(0.02).bodies["a"].orientation == pytest.approx((1.0, 0.0, 0.0, 0.0))
    # numpy float32 values (a NatNet decoder's) are accepted as plain floats
    p32 = Pose(np.float32(0.03), tuple(np.float32([0.02, 0, 0])), tuple(np.float32([1, 0, 0, 0])))
    assert tracker.add("a", p32)
    assert type(tracker.state(0.03).bodies["a"].position[0]) is float


def test_teleport_is_accepted_after_reset_window():
    tracker = Tracker(TrackerConfig(max_speed=5.0, reset_after=1.0))
    tracker.update(frame(0.0, a=Pose(0.0, (0, 0, 0))))
    assert not tracker.add("a", Pose(0.5, (4.0, 0, 0)))  # 8 m/s
    assert tracker.add("a", Pose(1.6, (10.0, 0, 0)))  # carried while occluded: restart
    ws = tracker.state(1.6)
    assert ws.bodies["a"].position == (10.0, 0.0, 0.0)
    assert ws.velocities["a"] == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("deg", [-170, -90, -30, 0, 45, 120, 179])
def test_heading_from_orientation(deg):
    tracker = Tracker()
    ws = tracker.update(frame(0.0, actor=Pose.from_heading(0.0, (1, 2, 0), math.radians(deg))))
    assert ws.headings["actor"] == pytest.approx(math.radians(deg))
    # a Motive yaw about +y is the same ENU heading (TECHNICAL_NOTES 7.4)
    h = math.radians(deg) / 2
    q = motive_q_to_enu((math.cos(h), 0.0, math.sin(h), 0.0))
    ws = tracker.update(frame(0.1, actor=Pose(0.1, (1, 2, 0), q)))
    assert ws.headings["actor"] == pytest.approx(math.radians(deg))


def test_heading_of_a_tilted_body_is_its_yaw():
    tracker = Tracker()
    # yaw 60 deg then pitch 20 deg (ZYX): heading is still 60 deg
    from groundstation.frames import q_from_euler
    q = q_from_euler(0.0, math.radians(20), math.radians(60))
    ws = tracker.update(frame(0.0, d=Pose(0.0, (0, 0, 1), q)))
    assert ws.headings["d"] == pytest.approx(math.radians(60))
