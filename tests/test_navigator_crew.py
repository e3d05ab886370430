"""The navigator with several drones (issue 16): reciprocal avoidance. The barriers only
brake, so two drones swapping places exactly head-on stopped face to face and waited for
ever; now each passes the other on its own right (navigator.sidestep) and they slide round
each other. Every scene steps the drones' navigators in lock step at 50 Hz, each seeing the
others' last setpoints (position and velocity), as the runtime and the crew do; separations
are between the setpoints the navigators produce, centre to centre."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from hypothesis import assume, given, settings, strategies as st

from groundstation.config import ConfigError, load_config
from groundstation.navigator import (
    NavigatorConfig, initial_state, load_navigator_config, nav_bounds, navigate, navigator_config_from_table,
    sidestep,
)
from groundstation.types import CameraGoal, WorldState

ARENA = load_config().arena
NC = load_navigator_config()
LO, HI = nav_bounds(ARENA, NC)  # where the setpoints fly: the geofence less the tracking margin
EMPTY = WorldState(0.0, {})
DT = 0.02  # s: 50 Hz
SEPARATION = NC.min_separation  # 1.5 m, never less between two drones
SPHERE = NC.min_separation + NC.tracking_margin  # 1.75 m: the barrier about another drone
ARRIVED = 0.1  # m


def crew(starts, goals, t_end, cfg=NC, stop=True):
    """Fly drones from ``starts`` to fixed ``goals`` (m) in lock step, at most ``t_end`` s.

    Returns (arrival, closest, paths): per drone the time (s) from which its setpoint stays
    within ARRIVED of its goal (None: not there at the end), the closest two setpoints came
    (m), and each drone's setpoints. With ``stop``, ends once all are there and slow."""
    n = len(starts)
    states = [initial_state(s, (0.0, 0.0, 0.0), 0.0) for s in starts]
    seen = [(tuple(map(float, s)), (0.0, 0.0, 0.0)) for s in starts]
    arrival: list[float | None] = [None] * n
    closest = math.inf
    paths: list[list] = [[] for _ in range(n)]
    t, k = 0.0, 0
    while t < t_end - 1e-9:
        k += 1
        t = k * DT
        outs = [navigate(states[i], CameraGoal(t, goals[i], 0.0, 0.0), EMPTY, t, cfg, ARENA,
                         drones={f"D{j}": seen[j] for j in range(n) if j != i}) for i in range(n)]
        states = [o.state for o in outs]
        seen = [(o.setpoint.position, o.setpoint.velocity) for o in outs]
        for i, o in enumerate(outs):
            paths[i].append(o.setpoint)
            there = math.dist(o.setpoint.position, goals[i]) < ARRIVED
            arrival[i] = (arrival[i] if arrival[i] is not None else t) if there else None
            for j in range(i + 1, n):
                closest = min(closest, math.dist(o.setpoint.position, outs[j].setpoint.position))
        if stop and all(a is not None for a in arrival) and all(math.hypot(*v) < 0.02 for _, v in seen):
            break
    return arrival, closest, paths


def alone(start, goal, t_end):
    _, _, paths = crew([start], [goal], t_end, stop=False)
    return paths[0]


# ---------------------------------------------------------------------------
# Configuration and the sidestep itself
# ---------------------------------------------------------------------------


def test_config_sidestep_keys():
    assert NC.sidestep_speed == NavigatorConfig().sidestep_speed == 0.5
    assert NC.sidestep_range == NavigatorConfig().sidestep_range == 1.5
    assert navigator_config_from_table({"sidestep_speed": 0}).sidestep_speed == 0.0  # off
    with pytest.raises(ConfigError, match="sidestep_speed"):
        navigator_config_from_table({"sidestep_speed": -0.1})
    with pytest.raises(ConfigError, match="sidestep_range"):
        navigator_config_from_table({"sidestep_range": 0})


def test_sidestep_is_reciprocal_to_the_right_and_only_for_a_drone_in_the_way():
    a, b = (-1.0, 0.0, 1.5), (1.0, 0.0, 1.5)
    va, vb = (0.5, 0.0, 0.0), (-0.5, 0.0, 0.0)
    sa = sidestep(a, va, (1.0, 0.0, 0.0), (3.0, 0.0, 1.5), {"B": (b, vb)}, [], ARENA, NC)
    sb = sidestep(b, vb, (-1.0, 0.0, 0.0), (-3.0, 0.0, 1.5), {"A": (a, va)}, [], ARENA, NC)
    assert sa[1] < -0.1 and sa[0] == sa[2] == 0.0  # A flies east: its right is south
    assert sb == pytest.approx(tuple(-x for x in sa))  # B to its right, as much: half each
    assert math.hypot(*sa) <= NC.sidestep_speed + 1e-12
    # nothing without another drone, for one behind, one beside the way, one moving off
    # ahead, or a goal before the other drone
    goal = (3.0, 0.0, 1.5)
    assert sidestep(a, va, (1.0, 0.0, 0.0), goal, {}, [], ARENA, NC) == (0.0, 0.0, 0.0)
    assert sidestep(a, va, (1.0, 0.0, 0.0), goal, {"B": ((-3.0, 0.0, 1.5), va)}, [], ARENA, NC) == (0.0, 0.0, 0.0)
    assert sidestep(a, va, (1.0, 0.0, 0.0), goal, {"B": ((1.0, 1.8, 1.5), vb)}, [], ARENA, NC) == (0.0, 0.0, 0.0)
    assert sidestep(a, va, (1.0, 0.0, 0.0), goal, {"B": (b, (1.0, 0.0, 0.0))}, [], ARENA, NC) == (0.0, 0.0, 0.0)
    assert sidestep(a, va, (1.0, 0.0, 0.0), (0.5, 0.0, 1.5), {"B": (b, vb)}, [], ARENA, NC) == (0.0, 0.0, 0.0)
    off = replace(NC, sidestep_speed=0.0)
    assert sidestep(a, va, (1.0, 0.0, 0.0), goal, {"B": (b, vb)}, [], ARENA, off) == (0.0, 0.0, 0.0)


# ---------------------------------------------------------------------------
# Swapping places
# ---------------------------------------------------------------------------

SWAP = ((-2.5, 0.0, 1.5), (2.5, 0.0, 1.5))  # 5 m apart on one line, one height


@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.0, 1e-6), (0.0, -1e-6), (1e-6, 1e-6), (0.0, 0.0, 1e-6)],
                         ids=["exact", "y+1e-6", "y-1e-6", "xy+1e-6", "z+1e-6"])
def test_two_drones_swapping_head_on_pass_each_other(offset):
    off = tuple(offset) + (0.0,) * (3 - len(offset))
    b = tuple(SWAP[1][i] + off[i] for i in range(3))
    starts, goals = [SWAP[0], b], [b, SWAP[0]]
    arrival, closest, paths = crew(starts, goals, 20.0)
    assert all(a is not None and a < 10.0 for a in arrival), arrival  # 7.8 s (alone: 6.6 s)
    assert closest >= SEPARATION, closest  # 1.75 m: the barriers hold
    # Both to their right: where they cross (same x), A (flying east) is south of B.
    k = min(range(len(paths[0])), key=lambda k: abs(paths[0][k].position[0] - paths[1][k].position[0]))
    assert paths[0][k].position[1] < paths[1][k].position[1] - 1.5


def test_without_the_sidestep_they_wait_face_to_face():
    """The defect of issue 16, kept as the reason for the sidestep."""
    arrival, closest, paths = crew(list(SWAP), [SWAP[1], SWAP[0]], 15.0, cfg=replace(NC, sidestep_speed=0.0))
    assert arrival == [None, None] and closest >= SEPARATION
    assert math.dist(paths[0][-1].position, paths[1][-1].position) == pytest.approx(SPHERE, abs=0.01)


@pytest.mark.parametrize("n", [3, 4])
def test_drones_swapping_across_a_circle_all_arrive(n):
    r = 2.2  # m: the flight volume is 2.25 m either side of the room's middle in y
    starts = [(r * math.cos(2 * math.pi * k / n), r * math.sin(2 * math.pi * k / n), 1.5) for k in range(n)]
    goals = [(-x, -y, z) for x, y, z in starts]
    arrival, closest, _ = crew(starts, goals, 25.0)
    assert all(a is not None and a < 14.0 for a in arrival), arrival  # 3: 7.9-8.2 s, 4: 9.3-9.6 s
    assert closest >= SEPARATION, closest


# ---------------------------------------------------------------------------
# Random pairs
# ---------------------------------------------------------------------------

point = st.tuples(st.floats(LO[0], HI[0]), st.floats(LO[1], HI[1]), st.floats(LO[2], HI[2]))


# Always the CI profile's fixed examples (conftest.py): a developer's run flies the same 40.
@settings(settings.get_profile("ci"), max_examples=40, deadline=None)
@given(a0=point, b0=point, a1=point, b1=point)
def test_random_pairs_keep_apart_and_arrive(a0, b0, a1, b1):
    """Two drones anywhere in the arena (starts clear of each other's barrier, goals more than
    that apart so both can be held), flying to their goals at once: never closer than
    min_separation, both arrive."""
    assume(math.dist(a0, b0) >= SPHERE + 0.05 and math.dist(a1, b1) >= SPHERE + 0.25)
    arrival, closest, _ = crew([a0, b0], [a1, b1], 30.0)
    assert closest >= SEPARATION, closest
    assert all(a is not None and a < 25.0 for a in arrival), arrival


# ---------------------------------------------------------------------------
# Drones not in each other's way, and a goal on another drone
# ---------------------------------------------------------------------------


def test_drones_not_in_each_others_way_fly_as_if_alone():
    # opposite lanes 3 m apart (they close in at 2 m/s, but neither is in the other's way)
    a0, a1 = (-3.0, -1.5, 1.5), (3.0, -1.5, 1.5)
    b0, b1 = (3.0, 1.5, 1.5), (-3.0, 1.5, 1.5)
    _, closest, paths = crew([a0, b0], [a1, b1], 8.0, stop=False)
    assert paths[0] == alone(a0, a1, 8.0) and paths[1] == alone(b0, b1, 8.0)
    assert closest == pytest.approx(3.0, abs=0.01)
    # behind a drone hovering on its goal, 2.5 m from the way
    h = (0.0, 1.0, 1.5)
    _, _, paths = crew([a0, h], [a1, h], 8.0, stop=False)
    assert paths[0] == alone(a0, a1, 8.0)
    assert all(sp.position == h for sp in paths[1])
    # one 3 m ahead flying the same way as fast: followed, not overtaken
    c0, c1 = (-3.5, 0.0, 1.0), (3.0, 0.0, 1.0)
    d0, d1 = (-0.5, 0.0, 1.0), (3.5, 0.0, 1.0)
    _, _, paths = crew([c0, d0], [c1, d1], 3.0, stop=False)
    assert paths[0] == alone(c0, c1, 3.0) and paths[1] == alone(d0, d1, 3.0)


def test_a_goal_on_another_drone_is_waited_for_and_one_behind_it_not_circled():
    b = (0.5, 0.0, 1.5)  # hovers on its goal
    arrival, closest, paths = crew([(-2.5, 0.0, 1.5), b], [b, b], 15.0, stop=False)
    assert arrival[0] is None and closest >= SEPARATION
    end = paths[0][-1]
    assert math.dist(end.position, b) == pytest.approx(SPHERE, abs=0.01) and math.hypot(*end.velocity) < 1e-3
    assert max(abs(sp.position[1]) for sp in paths[0]) < 1e-9  # straight in, no sidestep
    # a goal 0.5 m behind it: round it once, to the side of the sphere nearest the goal
    goal = (1.0, 0.0, 1.5)
    _, closest, paths = crew([(-2.5, 0.0, 1.5), b], [goal, b], 20.0, stop=False)
    assert closest >= SEPARATION
    turn = [math.atan2(sp.position[1] - b[1], sp.position[0] - b[0]) for sp in paths[0]]
    unwrapped = [turn[0]]
    for x in turn[1:]:
        unwrapped.append(unwrapped[-1] + (x - unwrapped[-1] + math.pi) % (2 * math.pi) - math.pi)
    assert all(y >= x - 1e-9 for x, y in zip(unwrapped, unwrapped[1:]))  # one way round (by the south)
    assert unwrapped[-1] - unwrapped[0] < math.pi  # not past the nearest point
    assert math.dist(paths[0][-1].position, (b[0] + SPHERE, 0.0, 1.5)) < 0.8
