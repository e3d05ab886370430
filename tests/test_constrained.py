"""Constrained placement (groundstation/framing/constrained.py): the best composition a
camera can hold from the space it may fly in, instead of the exact placement clamped."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings, strategies as st

from groundstation.framing.camera import Camera, Mount
from groundstation.framing.constrained import REACH_SLACK, Composition, Space, held, solve

FIXED = Camera(math.radians(84.0), 16 / 9, Mount("fixed", math.radians(-10.0)))
GIMBAL = Camera(math.radians(84.0), 16 / 9, Mount("gimbal", 0.0, math.radians(-89.0), math.radians(89.0)))
ROOM = ((-3.45, -2.45, 0.55), (3.45, 2.45, 2.45))  # a flight volume, m


def test_the_exact_placement_is_kept_where_it_is_allowed():
    comp = Composition(((0.0, 0.0, 1.6),), ((0.0, 0.33),), (-1.6, 0.0, 1.6))
    space = Space(*ROOM, balls=(((0.0, 0.0, 1.6), 1.3),))
    h = solve(FIXED, comp, space, comp.exact)
    assert h.position == comp.exact and h.in_frame


def test_a_two_shot_past_a_wall_is_held_nearer_its_composition_than_the_clamp_holds_it():
    # the exact two-shot is 1.55 m past the east wall; clamping it to the wall keeps the
    # position and whatever composition is seen from there
    a, b = (1.5, -1.2, 1.6), (2.3, 0.9, 1.6)
    exact = (5.0, -0.5, 1.9)
    comp = Composition((a, b), ((-0.33, 0.2), (0.33, 0.2)), exact)
    space = Space(*ROOM, balls=((a, 1.3), (b, 1.3)))
    clamp = space.project(exact)
    at_wall = held(FIXED, comp, clamp)
    h = solve(FIXED, comp, space, clamp, reach=1.0)
    assert space.allows(h.position) and h.in_frame
    assert h.cost < 0.5 * at_wall.cost and h.screen_error < at_wall.screen_error - 0.1


def _random_space(draw):
    balls = []
    for _ in range(draw(st.integers(0, 3))):
        c = (draw(st.floats(-3.0, 3.0)), draw(st.floats(-2.0, 2.0)), draw(st.floats(1.0, 1.8)))
        balls.append((c, draw(st.floats(0.8, 1.8))))
    return Space(*ROOM, balls=tuple(balls))


@settings(max_examples=150, deadline=None)
@given(data=st.data())
def test_the_answer_is_always_allowed_and_never_worse_than_where_it_starts(data):
    space = _random_space(data.draw)
    m = (data.draw(st.floats(-3.0, 3.0)), data.draw(st.floats(-2.0, 2.0)), data.draw(st.floats(1.0, 1.8)))
    bearing = data.draw(st.floats(-math.pi, math.pi))
    dist = data.draw(st.floats(0.8, 6.0))
    exact = (m[0] + dist * math.cos(bearing), m[1] + dist * math.sin(bearing), m[2] + data.draw(st.floats(-0.5, 0.8)))
    camera = data.draw(st.sampled_from((FIXED, GIMBAL)))
    comp = Composition((m,), ((data.draw(st.floats(-0.5, 0.5)), data.draw(st.floats(-0.4, 0.4))),), exact)
    start = space.project(exact)
    if not space.allows(start, 1e-6):
        return  # jammed in a corner of balls: no allowed point near (the planner says so)
    h = solve(camera, comp, space, start, reach=1.0)
    assert space.allows(h.position, 1e-6)
    # within reach of the projected exact placement, to the few centimetres the projection
    # back out of a ball may add after the trust region (refine: reach, then project);
    # beyond it only for the room's best, when nothing within reach frames the subjects
    local = solve(camera, comp, space, start, reach=1.0, room=False)
    assert math.dist(local.position, start) <= 1.0 + REACH_SLACK
    if math.dist(h.position, start) > 1.0 + REACH_SLACK:
        assert not local.in_frame and h.edge <= 0.9 and h.cost < 0.5 * local.cost
    assert h.cost <= held(camera, comp, start).cost + 1e-12


def test_the_subjects_in_frame_come_before_the_reach():
    # random:17: an actor facing a wall 0.42 m away, another 2.3 m along it; the exact
    # 34right medium shot lies inside the first's radius against the wall, and within
    # reach of it the fixed camera sees nothing (held at the wall looking at the floor)
    a, c = (-3.08, 0.28, 1.6), (-2.90, 2.57, 1.6)
    space = Space((-3.45, -2.45, 0.5), (3.45, 2.45, 2.45), balls=((a, 1.55), (c, 1.55), ((0.3, -0.58, 1.6), 1.55)))
    comp = Composition((a,), ((-0.33, 0.33),), (-3.19, 1.16, 1.61))
    # the planner's start: moved on the shot's sphere out of A's radius, into the space
    start = space.project((-3.27, 1.82, 1.61))
    assert math.dist(start, (-3.09, 1.46, 0.53)) < 0.01
    local = solve(FIXED, comp, space, start, reach=1.0, room=False)
    assert not local.in_frame
    h = solve(FIXED, comp, space, start, reach=1.0)
    assert space.allows(h.position) and h.in_frame and h.screen_error < 0.05
    # followed from there tick after tick, never pulled back across the room to the reach
    prev = h
    for k in range(20):
        m = (a[0], a[1] + 0.002 * k, a[2])
        comp_k = Composition((m,), comp.screen, comp.exact)
        nxt = solve(FIXED, comp_k, space, start, reach=1.0, warm=prev.position, travel=0.05, room=False)
        assert nxt.in_frame and math.dist(nxt.position, prev.position) <= 0.05 + 1e-9
        prev = nxt


def test_warm_started_it_moves_continuously_as_the_exact_placement_moves():
    # a walker beyond the wall: the exact placement slides along outside it, 2 cm a tick
    space = Space(*ROOM)
    prev = None
    for k in range(100):
        m = (1.8, -1.0 + 0.02 * k, 1.6)
        exact = (4.6, m[1], 1.6)
        comp = Composition((m,), ((0.0, 0.33),), exact)
        h = solve(GIMBAL, comp, space, space.project(exact), reach=1.0,
                  warm=prev.position if prev else None, travel=0.05)
        if prev is not None:
            assert math.dist(h.position, prev.position) <= 0.05 + 1e-9
        assert h.in_frame
        prev = h


def test_a_cold_start_finds_a_placement_without_a_start():
    a = (2.9, 0.0, 1.6)
    comp = Composition((a,), ((0.0, 0.33),), (4.5, 0.0, 1.6))
    space = Space(*ROOM, balls=((a, 1.3),))
    h = solve(GIMBAL, comp, space)
    assert space.allows(h.position) and h.in_frame
    assert h.size_ratio == pytest.approx(math.dist(h.position, a) / 1.6, rel=1e-6)
