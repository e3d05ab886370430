"""The navigator against an actor walking at the drone faster than its max_speed: the
barrier is met by fleeing up to escape_speed, so the setpoint keeps the safety radius plus
the keep-out (walk-circle's 1.5 m/s walker against a 1.0 m/s navigator)."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from groundstation.config import ConfigError, load_config
from groundstation.navigator import NavigatorConfig, initial_state, load_navigator_config, navigate
from groundstation.types import CameraGoal, Pose, WorldState

ARENA = load_config().arena
NC = load_navigator_config()
WALK = 1.5  # m/s, faster than NC.max_speed


def _flee(cfg: NavigatorConfig, direction=(-1.0, 0.0), offset=0.0, t_end=2.0, dt=0.02):
    """The drone hovers on its goal at (0.8, offset); actor A starts 3 m away on +x and walks
    along ``direction`` at WALK. Returns (min distance setpoint-actor, max speed, max accel)."""
    start = (0.8, offset, 1.5)
    a0 = (3.8, 0.0, 1.5)
    va = (WALK * direction[0], WALK * direction[1], 0.0)
    state = initial_state(start, (0.0, 0.0, 0.0), 0.0)
    t, closest, fastest, accel = 0.0, math.inf, 0.0, 0.0
    while t < t_end - 1e-9:
        t += dt
        a = tuple(a0[i] + va[i] * t for i in range(3))
        world = WorldState(t, {"A": Pose.from_heading(t, a, math.atan2(va[1], va[0]))}, velocities={"A": va})
        out = navigate(state, CameraGoal(t, start, 0.0, 0.0), world, t, cfg, ARENA, actors=("A",))
        state = out.state
        closest = min(closest, math.dist(out.setpoint.position, a))  # both at t
        fastest = max(fastest, math.hypot(*out.setpoint.velocity))
        accel = max(accel, math.hypot(*out.accel))
    return closest, fastest, accel


def test_config_escape_speed():
    assert NC.escape_speed >= NC.max_speed and NC.escape_speed > WALK
    assert NavigatorConfig().escape_speed == NC.escape_speed
    with pytest.raises(ConfigError, match="escape_speed: must be at least max_speed"):
        from groundstation.navigator import navigator_config_from_table
        navigator_config_from_table({"max_speed": 2.0, "escape_speed": 1.5})


@pytest.mark.parametrize("direction,offset", [((-1.0, 0.0), 0.0),    # head on
                                              ((-1.0, 0.0), 0.6),    # past the drone's side
                                              ((-0.94, 0.34), -0.3)])  # at an angle
def test_a_walker_faster_than_max_speed_never_gets_within_the_keep_out(direction, offset):
    closest, fastest, accel = _flee(NC, direction, offset)
    assert closest >= ARENA.actor_radius + NC.keep_out - 1e-6
    assert fastest <= NC.escape_speed + 1e-9
    # max_accel, or escape_accel on the ticks where that cannot keep clear of the walker
    assert accel <= NC.escape_accel + 1e-6


def test_fleeing_uses_more_than_max_speed_only_when_the_walker_needs_it():
    _, fastest, _ = _flee(NC)
    assert fastest > NC.max_speed + 0.2  # it had to outrun a 1.5 m/s walker
    slow = replace(NC, escape_speed=NC.max_speed)
    closest, fastest, _ = _flee(slow, t_end=3.5)
    # without the escape speed the walker closes in: the defect walk-circle showed
    assert fastest <= NC.max_speed + 1e-9
    assert closest < ARENA.actor_radius + NC.keep_out - 0.1
    # a walker no faster than max_speed never needs it
    cfg = replace(NC, max_speed=WALK + 0.1, escape_speed=WALK + 0.1)
    closest, fastest, _ = _flee(cfg)
    assert closest >= ARENA.actor_radius + NC.keep_out - 1e-6 and fastest <= WALK + 0.1 + 1e-9


def test_a_walker_slower_than_max_speed_never_raises_the_speed():
    cfg = NC
    start = (0.8, 0.0, 1.5)
    state = initial_state(start, (0.0, 0.0, 0.0), 0.0)
    va = (-0.8, 0.0, 0.0)
    t = 0.0
    for _ in range(150):
        t += 0.02
        a = (3.8 + va[0] * t, 0.0, 1.5)
        world = WorldState(t, {"A": Pose.from_heading(t, a, math.pi)}, velocities={"A": va})
        out = navigate(state, CameraGoal(t, start, 0.0, 0.0), world, t, cfg, ARENA, actors=("A",))
        state = out.state
        assert math.hypot(*out.setpoint.velocity) <= cfg.max_speed + 1e-9
        assert math.dist(out.setpoint.position, a) >= ARENA.actor_radius + cfg.keep_out - 1e-6
