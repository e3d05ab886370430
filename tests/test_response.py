"""The plant-response map (groundstation/control/response.py): what the drone really does
with a tilt command, learned online, so the brake works on a plant that is not the model."""

from __future__ import annotations

import math
import random

import pytest
from hypothesis import given, settings, strategies as st

from groundstation.control.response import ResponseMap


def fly(m, seconds=3.0, dt=0.02, delay=0.18, amplitude=1.5, seed=1, noise=0.05):
    """Random commands through the plant a = m u (delayed), noisy measurements."""
    rng = random.Random(seed)
    r = ResponseMap(dt, delay)
    queue = []
    lag = int(round(delay / dt))
    for _ in range(int(seconds / dt)):
        u = (rng.uniform(-amplitude, amplitude), rng.uniform(-amplitude, amplitude))
        queue.append(u)
        if len(queue) > lag:
            ux, uy = queue[-lag - 1]
            a = (m[0] * ux + m[1] * uy + rng.gauss(0, noise), m[2] * ux + m[3] * uy + rng.gauss(0, noise))
        else:
            a = (0.0, 0.0)
        r.update(u, a)
    return r


def test_a_healthy_plant_is_the_identity_and_no_fault():
    r = fly((0.98, 0.0, 0.0, 0.98))
    fit = r.trusted()
    assert fit is not None and fit.m == pytest.approx((0.98, 0.0, 0.0, 0.98), abs=0.03)
    assert r.fault() is None
    assert r.inverse((1.0, 0.0)) == (1.0, 0.0)  # healthy: the model's own command


def test_a_mirrored_plant_is_named_and_braked_through_its_mirror():
    r = fly((1.0, 0.0, 0.0, -1.0))
    assert "mirrored" in r.fault()
    assert r.inverse((0.0, -2.0)) == pytest.approx((0.0, 2.0), abs=0.1)


@given(angle=st.floats(-math.pi, math.pi))
@settings(max_examples=30, deadline=None)
def test_a_rotated_plant_is_inverted(angle):
    c, s = math.cos(angle), math.sin(angle)
    r = fly((c, -s, s, c), noise=0.0)
    want = (0.7, -1.1)
    u = r.inverse(want)
    got = (c * u[0] - s * u[1], s * u[0] + c * u[1])
    faulty = r.fault() is not None
    if abs(abs(angle) - math.radians(60)) > 1e-3:
        assert faulty == (abs(angle) > math.radians(60.0))
    if faulty:  # turned back onto the wanted direction
        assert got == pytest.approx(want, abs=1e-6)


def test_a_quiet_hover_is_not_trusted():
    r = fly((1.0, 0.0, 0.0, -1.0), amplitude=0.05)
    assert r.trusted() is None and r.fault() is None
    assert r.inverse((1.0, 2.0)) == (1.0, 2.0)


def test_one_way_flight_is_enough_to_see_a_reversed_axis():
    """A drone flying off one way excites one axis only: the response along it is still
    measured, and a reversed one is named and braked the other way."""
    rng = random.Random(2)
    r = ResponseMap(0.02, 0.18)
    for _ in range(100):
        u = (rng.uniform(0.5, 2.0), rng.gauss(0.0, 0.01))
        r.update(u, (-u[0], 0.0))  # a_x = -u_x, y never moved (no delay: constant-ish u)
    assert r.trusted() is None
    assert "180 deg" in r.fault() or "-180 deg" in r.fault()
    assert r.inverse((-1.0, 0.0))[0] > 0.5


def test_a_near_singular_map_is_no_fault():
    """Tilt steps one axis at a time through a lagging plant (the identification's open-loop
    steps on PX4 gave det -0.00): no evidence of a mirror, no fault."""
    r = fly((0.9, 0.0, 0.0, 0.02))
    fit = r.trusted()
    assert fit is not None and abs(fit.det) < 0.1
    assert r.fault() is None
