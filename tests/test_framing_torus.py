"""The toric manifold (two subjects): exact composition, roll-free drone cameras, inverse."""

from __future__ import annotations

import math

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from strategies import cameras, finite, pairs, screen_pairs

from groundstation.framing.camera import Orientation, exact_two_target_orientation, project
from groundstation.framing.placement import RESIDUAL_WARNING, place, recover_framing
from groundstation.framing.toric import ToricCoords, screen_alpha, toric_coords, toric_position
from groundstation.types import ShotSize, ShotSpec, SubjectSpec


def two_shot(first, second, screen_first, screen_second, height=0.85, elevation=0.0, given_=False):
    return ShotSpec(size=ShotSize.MS, framed_height=height,
                    subjects=(SubjectSpec(first, screen_first), SubjectSpec(second, screen_second)),
                    elevation=elevation, elevation_given=given_)


@settings(max_examples=1000, deadline=None)
@given(camera=cameras("gimbal"), pair=pairs(), screens=screen_pairs(),
       ratio=st.floats(0.02, 0.98, **finite), phi=st.floats(math.radians(-70), math.radians(70), **finite))
def test_torus_position_is_exact_and_inverts(camera, pair, screens, ratio, phi):
    a, b = (p.position for p in pair)
    alpha = screen_alpha(camera.ray(screens[0]), camera.ray(screens[1]))
    coords = ToricCoords(alpha, ratio * 2 * (math.pi - alpha), phi)
    c = toric_position(a, b, coords)
    back = toric_coords(a, b, c)
    assert abs(back.alpha - coords.alpha) <= 1e-9
    assert abs(back.theta - coords.theta) <= 1e-9
    assert abs(back.phi - coords.phi) <= 1e-9
    o = exact_two_target_orientation(camera, c, a, b, *screens)
    for target, want in ((a, screens[0]), (b, screens[1])):
        x, y, depth = project(camera, c, o, target)
        assert depth > 0
        assert abs(x - want[0]) <= 1e-6 and abs(y - want[1]) <= 1e-6


@settings(max_examples=1000, deadline=None)
@given(camera=st.one_of(cameras("gimbal"), cameras("fixed")), pair=pairs(), screens=screen_pairs(),
       height=st.floats(0.3, 4.0, **finite), main_is_left=st.booleans())
def test_torus_placement_frames_the_spec(camera, pair, screens, height, main_is_left):
    poses = {"A": pair[0], "B": pair[1]}
    left, right = screens
    spec = (two_shot("A", "B", left, right, height) if main_is_left
            else two_shot("B", "A", right, left, height))
    p = place(spec, poses, camera)
    names = {s.name: s.screen for s in spec.subjects}
    # The exact (rolling) orientation lands both subjects exactly where the spec says.
    for name, want in names.items():
        x, y, _ = project(camera, p.position, p.exact_orientation, poses[name].position)
        assert abs(x - want[0]) <= 1e-6 and abs(y - want[1]) <= 1e-6
    # The size fixes theta through the main subject's distance, exactly, when the torus
    # reaches that far (otherwise a warning says it was framed wider).
    if not any("framed wider" in w for w in p.warnings):
        _, _, depth = project(camera, p.position, p.exact_orientation, poses[spec.main.name].position)
        assert abs(camera.framed_height(depth) / height - 1.0) <= 1e-6
    # The drone's camera: no roll, a pitch its mount allows; the reported screen positions
    # are where the subjects really land through it, and the residual is their error.
    assert p.orientation.roll == 0.0
    assert camera.mount.allows(p.orientation.pitch)
    worst = 0.0
    for name, want in names.items():
        x, y, _ = project(camera, p.position, p.orientation, poses[name].position)
        assert (x, y) == p.screen[name]
        worst = max(worst, math.hypot(x - want[0], y - want[1]))
    assert worst == p.residual or abs(worst - p.residual) <= 1e-12  # inf: a subject behind the camera
    assert (p.residual > RESIDUAL_WARNING) == any("no roll-free camera" in w for w in p.warnings)
    # Inverse: the camera pose gives back the same toric coordinates and screen positions.
    f = recover_framing(p.position, p.orientation, [s.name for s in spec.subjects], poses, camera)
    if p.residual < 0.05:  # the same left/right order as the spec
        assert f.toric_pair == p.toric_pair
        assert abs(f.toric.alpha - p.toric.alpha) <= 1e-9
        assert abs(f.toric.theta - p.toric.theta) <= 1e-9
        assert abs(f.toric.phi - p.toric.phi) <= 1e-9
    for name in names:
        assert f.screen[name] == p.screen[name]


@settings(max_examples=300, deadline=None)
@given(camera=cameras("gimbal"), pair=pairs(), y=st.floats(-0.5, 0.5, **finite),
       xs=screen_pairs(), height=st.floats(0.3, 4.0, **finite))
def test_level_pair_on_one_screen_line_is_framed_exactly_without_roll(camera, pair, y, xs, height):
    """Same eye height, same screen height: phi = 0 is roll-free, so the frame is exact."""
    a, b = pair
    b = type(b)(b.t, (b.position[0], b.position[1], a.position[2]), b.orientation)
    spec = two_shot("A", "B", (xs[0][0], y), (xs[1][0], y), height)
    p = place(spec, {"A": a, "B": b}, camera)
    assert p.residual <= 1e-9
    assert abs(p.toric.phi) <= 1e-9


@settings(max_examples=300, deadline=None)
@given(camera=st.one_of(cameras("gimbal"), cameras("fixed")), pair=pairs(), screens=screen_pairs(),
       elevation=st.floats(math.radians(-30), math.radians(40), **finite))
def test_residual_is_a_minimum_of_the_free_parameters(camera, pair, screens, elevation):
    """Where no exact roll-free framing exists, no nearby roll-free camera does better."""
    poses = {"A": pair[0], "B": pair[1]}
    spec = two_shot("A", "B", screens[0], screens[1], 0.85, elevation, given_=True)
    p = place(spec, poses, camera)
    # Where the spec forces a residual but the subjects are still framed (a residual
    # past 0.3 screen units is a shot the lens cannot give at all), and phi is not at its
    # +-90 degree limit.
    assume(1e-6 < p.residual < 0.3 and abs(p.toric.phi) < math.radians(89.0))

    def cost(position, o):
        total = 0.0
        for s in spec.subjects:
            x, y, depth = project(camera, position, o, poses[s.name].position)
            if depth <= 0:
                return math.inf
            total += (x - s.screen[0]) ** 2 + (y - s.screen[1]) ** 2
        return total

    base = cost(p.position, p.orientation)
    o = p.orientation
    for dyaw in (-1e-3, 1e-3):
        assert cost(p.position, Orientation(o.yaw + dyaw, o.pitch, 0.0)) >= base - 1e-12
    if not camera.mount.is_fixed:
        for dp in (-1e-3, 1e-3):
            pitch = camera.mount.clamp_pitch(o.pitch + dp)
            assert cost(p.position, Orientation(o.yaw, pitch, 0.0)) >= base - 1e-12
    else:
        a, b = (poses[n].position for n in p.toric_pair)
        for dphi in (-1e-3, 1e-3):
            moved = ToricCoords(p.toric.alpha, p.toric.theta, p.toric.phi + dphi)
            assert cost(toric_position(a, b, moved), o) >= base - 1e-12


@settings(max_examples=300, deadline=None)
@given(camera=st.one_of(cameras("gimbal"), cameras("fixed")), pair=pairs(), screens=screen_pairs(),
       step=st.tuples(st.floats(-0.01, 0.01, **finite), st.floats(-0.01, 0.01, **finite)))
def test_next_tick_from_a_hint_is_the_same_placement(camera, pair, screens, step):
    """The runtime re-solves from the last tick's placement: same answer, found faster."""
    poses = {"A": pair[0], "B": pair[1]}
    spec = two_shot("A", "B", screens[0], screens[1])
    before = place(spec, poses, camera)
    b = pair[1]
    later = {"A": pair[0], "B": type(b)(b.t, (b.position[0] + step[0], b.position[1] + step[1], b.position[2]),
                                        b.orientation)}
    cold = place(spec, later, camera)
    warm = place(spec, later, camera, hint=before)
    assume(cold.residual < 0.3)  # a shot the lens can give: one clear minimum
    assert warm.residual <= cold.residual * (1 + 1e-6) + 1e-9  # the fit stops at 1e-10 rad steps
    if abs(warm.residual - cold.residual) <= 1e-6 * cold.residual + 1e-9 and warm.residual > 1e-6:
        assert warm.position == pytest.approx(cold.position, abs=1e-5)


def test_a_hint_that_leads_to_another_root_falls_back_to_the_cold_solve():
    """The example hypothesis found in CI: the hinted solve settled 0.8 screen units off
    while the cold one is exact."""
    from groundstation.framing.camera import Camera, Mount
    from groundstation.types import Pose
    camera = Camera(hfov=2.076941809873252, aspect=1.625,
                    mount=Mount("gimbal", 0.0, -1.5533430342749532, 1.5533430342749532))
    a = Pose(0.0, (0.0, 0.0, 1.25), (1.0, 0.0, 0.0, 0.0))
    b = Pose(0.0, (0.5, 0.0, 1.09375), (1.0, 0.0, 0.0, 0.0))
    spec = two_shot("A", "B", (0.375, 0.5), (0.5, 0.125))
    before = place(spec, {"A": a, "B": b}, camera)
    later = {"A": a, "B": Pose(0.0, (0.5078125, 0.0, 1.09375), (1.0, 0.0, 0.0, 0.0))}
    cold = place(spec, later, camera)
    warm = place(spec, later, camera, hint=before)
    assert warm.residual <= cold.residual * (1 + 1e-6) + 1e-9


@pytest.mark.parametrize("between", [False, True])
def test_two_targets_on_one_line_through_the_camera_still_give_an_aim(between):
    # one actor hides the other (or the camera is between them): no plane of the rays,
    # an orientation all the same (a tick that raised here was a failed tick, issue 25)
    from groundstation.framing.camera import Camera, Mount
    camera = Camera(math.radians(84.0), 16 / 9, Mount("gimbal", 0.0, math.radians(-89.0), math.radians(89.0)))
    position = (0.0, 0.0, 1.6)
    a = (2.0, 0.0, 1.6)
    b = (-2.0, 0.0, 1.6) if between else (4.0, 0.0, 1.6)
    o = exact_two_target_orientation(camera, position, a, b, (-1 / 3, 0.0), (1 / 3, 0.0))
    right, forward, up = o.basis()
    assert all(math.isfinite(c) for row in (right, forward, up) for c in row)
    assert up[2] > 0.99  # no roll made up
    if not between:
        assert project(camera, position, o, a)[2] > 0.0  # looking at them
