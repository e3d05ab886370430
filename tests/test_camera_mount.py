"""The camera's mount: which gimbal axes it has, and where the camera really looks.

``groundstation.framing.camera.camera_pose`` models a gimbal as yaw (outer, on the body)
-> roll -> pitch (inner); a fixed mount tilts with the body exactly as the runtime's
camera did before.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from groundstation import frames
from groundstation.config import ConfigError, load_config
from groundstation.framing.camera import Camera, Mount, Orientation, camera_pose, project
from groundstation.telemetry import CameraView
from groundstation.types import Pose
from groundstation.ui.view import camera_euler, frustum_world, preview_camera, project_actors, \
    rotation_from_euler_zxy

finite = dict(allow_nan=False, allow_infinity=False)
DEG = math.pi / 180.0
HFOV, ASPECT = math.radians(84.0), 16 / 9
FIXED = Camera(HFOV, ASPECT, Mount("fixed", pitch=-10 * DEG))
GIMBAL2 = Camera(HFOV, ASPECT, Mount("gimbal", 0.0, -90 * DEG, 30 * DEG))
PITCH_ONLY = Camera(HFOV, ASPECT, Mount("gimbal", 0.0, -90 * DEG, 30 * DEG, axes=("pitch",)))
GIMBAL3 = Camera(HFOV, ASPECT, Mount("gimbal", 0.0, -90 * DEG, 30 * DEG, axes=("roll", "pitch", "yaw"),
                                     roll_limit=45 * DEG, yaw_limit=30 * DEG))


def body(heading: float, nose_up: float = 0.0, roll: float = 0.0, position=(1.0, -2.0, 1.5)) -> Pose:
    """A pose from aviation angles on the FLU body: roll positive puts the right side down,
    pitch positive puts the nose up (q = Rz(heading) Ry(-nose_up) Rx(roll))."""
    def axis(angle, i):
        q = [math.cos(0.5 * angle), 0.0, 0.0, 0.0]
        q[i] = math.sin(0.5 * angle)
        return tuple(q)
    q = frames.q_mul(frames.q_mul(axis(heading, 3), axis(-nose_up, 2)), axis(roll, 1))
    return Pose(0.0, position, q)


def body_axes(q):
    return frames.q_rotate(q, (1.0, 0.0, 0.0)), frames.q_rotate(q, (0.0, 1.0, 0.0)), frames.q_rotate(q, (0.0, 0.0, 1.0))


def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def old_runtime_fixed(pose: Pose, camera: Camera):
    """The runtime's fixed-mount camera before this change, copied as the reference."""
    p = camera.mount.pitch
    q = pose.orientation
    cp, sp = math.cos(p), math.sin(p)
    forward = frames.q_rotate(q, (cp, 0.0, sp))
    up = frames.q_rotate(q, (-sp, 0.0, cp))
    right = frames.q_rotate(q, (0.0, -1.0, 0.0))
    return pose.position, Orientation.from_basis(right, forward, up)


quats = st.tuples(*[st.floats(-1.0, 1.0, **finite)] * 4).filter(
    lambda q: sum(c * c for c in q) > 1e-3).map(frames.q_normalize)
headings = st.floats(-math.pi, math.pi, **finite)


# --- a fixed mount: exactly the old result -------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(q=quats, mount_pitch=st.floats(-60 * DEG, 30 * DEG, **finite),
       pitch=st.one_of(st.none(), st.floats(-1.5, 1.5, **finite)), yaw=st.one_of(st.none(), headings))
def test_fixed_mount_is_the_old_runtime_camera(q, mount_pitch, pitch, yaw):
    from groundstation.runtime import camera_pose as runtime_camera_pose
    camera = Camera(HFOV, ASPECT, Mount("fixed", pitch=mount_pitch))
    pose = Pose(0.0, (0.5, 1.0, 2.0), q)
    position, got = camera_pose(pose, camera, pitch, yaw)
    for ref_position, ref in (runtime_camera_pose(pose, camera, pitch), old_runtime_fixed(pose, camera)):
        assert position == ref_position
        assert abs(wrap(got.yaw - ref.yaw)) <= 1e-12
        assert abs(got.pitch - ref.pitch) <= 1e-12
        assert abs(wrap(got.roll - ref.roll)) <= 1e-12


def test_level_gimbal_is_the_old_runtime_gimbal():
    from groundstation.runtime import camera_pose as runtime_camera_pose
    pose = Pose.from_heading(0.0, (-2.0, 0.0, 1.6), 0.7)
    for pitch in (None, 0.0, -0.4, -2.0, 1.0):
        _, got = camera_pose(pose, GIMBAL2, pitch)
        _, ref = runtime_camera_pose(pose, GIMBAL2, pitch)
        assert (got.yaw, got.pitch, got.roll) == pytest.approx((ref.yaw, ref.pitch, ref.roll), abs=1e-12)
    assert camera_pose(Pose.from_heading(0.0, (0, 0, 1), 0.0), GIMBAL2, 0.0)[1] == Orientation(0.0, 0.0, 0.0)


# --- a roll + pitch gimbal --------------------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(h=headings, nose=st.floats(-35 * DEG, 35 * DEG, **finite), roll=st.floats(-44 * DEG, 44 * DEG, **finite),
       pitch=st.floats(-85 * DEG, 60 * DEG, **finite))
def test_roll_pitch_gimbal_levels_a_tilted_body(h, nose, roll, pitch):
    _, o = camera_pose(body(h, nose, roll), GIMBAL2, pitch)
    assert abs(o.roll) <= 1e-9
    assert o.pitch == pytest.approx(min(pitch, 30 * DEG), abs=1e-9)
    assert abs(wrap(o.yaw - h)) <= 1e-8


@pytest.mark.parametrize("roll", [60.0, -60.0, 90.0])
def test_roll_beyond_the_limit_shows_as_the_excess(roll):
    excess = math.copysign(abs(roll) - 45.0, roll) * DEG
    _, o = camera_pose(body(0.4, 0.0, roll * DEG), GIMBAL2, 0.0)
    assert o.roll == pytest.approx(excess, abs=1e-12)  # right edge down for a right-down body
    assert o.pitch == pytest.approx(0.0, abs=1e-12) and o.yaw == pytest.approx(0.4, abs=1e-12)
    _, o = camera_pose(body(0.4, 0.1, roll * DEG), GIMBAL2, -0.5)  # looking down: at least the excess
    assert math.copysign(1.0, o.roll) == math.copysign(1.0, excess) and abs(o.roll) >= abs(excess) - 1e-12
    assert o.pitch == pytest.approx(-0.5, abs=1e-12)  # and the pitch joint still holds the pitch
    # a smaller limit shows more
    tight = Camera(HFOV, ASPECT, Mount("gimbal", 0.0, -1.5, 0.5, roll_limit=10 * DEG))
    _, o = camera_pose(body(0.4, 0.0, roll * DEG), tight, 0.0)
    assert o.roll == pytest.approx(math.copysign(abs(roll) - 10.0, roll) * DEG, abs=1e-12)


def test_gimbal_pitch_is_clamped_to_its_range():
    _, o = camera_pose(body(0.0, 0.2, 0.1), GIMBAL2, 1.2)
    assert o.pitch == pytest.approx(30 * DEG, abs=1e-12) and o.roll == pytest.approx(0.0, abs=1e-12)
    _, o = camera_pose(body(0.0, 0.2, 0.1), GIMBAL2, None)
    assert o.pitch == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("camera", [GIMBAL2, GIMBAL3, PITCH_ONLY])
def test_straight_down_on_a_tilted_body_keeps_the_image_up_along_the_heading(camera):
    pose = body(1.1, -0.2, 0.15)
    _, o = camera_pose(pose, camera, -math.pi / 2)
    right, forward, up = o.basis()
    if camera is PITCH_ONLY:  # right stays the body's, so the camera cannot reach the
        left = body_axes(pose.orientation)[1]  # vertical: the nearest it can
        assert right == pytest.approx(tuple(-c for c in left), abs=1e-9)
        assert o.pitch == pytest.approx(-(math.pi / 2 - abs(math.asin(left[2]))), abs=1e-9)
        return
    # level: the image's up is the heading, as the runtime's gimbal had it
    assert o.pitch == pytest.approx(-math.pi / 2, abs=1e-9)
    assert o.yaw == pytest.approx(1.1, abs=1e-9) and o.roll == 0.0
    assert up == pytest.approx((math.cos(1.1), math.sin(1.1), 0.0), abs=1e-9)


def test_from_basis_looking_straight_down_round_trips():
    for yaw in (-2.0, 0.0, 1.1, 3.0):
        for pitch in (-math.pi / 2, math.pi / 2):
            basis = Orientation(yaw, pitch, 0.0).basis()
            o = Orientation.from_basis(*basis)
            assert o.yaw == pytest.approx(yaw, abs=1e-12) and o.roll == 0.0
            for a, b in zip(o.basis(), basis):
                assert a == pytest.approx(b, abs=1e-12)


def test_a_gimbal_without_yaw_ignores_the_wanted_yaw():
    _, o = camera_pose(body(1.0, 0.1, 0.2), GIMBAL2, -0.3, yaw=1.5)
    assert o.yaw == pytest.approx(1.0, abs=1e-12) and o.roll == pytest.approx(0.0, abs=1e-12)


# --- a pitch-only gimbal ------------------------------------------------------------------


@settings(max_examples=100, deadline=None)
@given(h=headings, roll=st.floats(-70 * DEG, 70 * DEG, **finite), pitch=st.floats(-80 * DEG, 30 * DEG, **finite))
def test_pitch_only_gimbal_keeps_the_body_roll(h, roll, pitch):
    pose = body(h, 0.0, roll)
    _, o = camera_pose(pose, PITCH_ONLY, pitch)
    right, forward, up = o.basis()
    bx, by, bz = body_axes(pose.orientation)
    # the camera's right axis is the body's: the image rolls with the body
    assert right == pytest.approx(tuple(-c for c in by), abs=1e-9)
    if abs(pitch) <= math.pi / 2 - abs(roll) - 1e-6:  # within its reach: the wanted pitch
        assert o.pitch == pytest.approx(pitch, abs=1e-9)
    _, level = camera_pose(pose, PITCH_ONLY, 0.0)
    assert level.roll == pytest.approx(roll, abs=1e-9) and level.pitch == pytest.approx(0.0, abs=1e-9)


def test_pitch_only_gimbal_holds_the_pitch_of_a_pitched_body():
    _, o = camera_pose(body(0.3, -20 * DEG, 0.0), PITCH_ONLY, -30 * DEG)
    assert (o.yaw, o.pitch, o.roll) == pytest.approx((0.3, -30 * DEG, 0.0), abs=1e-12)
    pose = body(0.3, -20 * DEG, 25 * DEG)  # pitched and rolled: the pitch, the body's right axis
    _, o = camera_pose(pose, PITCH_ONLY, -30 * DEG)
    assert o.pitch == pytest.approx(-30 * DEG, abs=1e-12) and o.roll > 0.3
    assert o.basis()[0] == pytest.approx(tuple(-c for c in body_axes(pose.orientation)[1]), abs=1e-12)


# --- a yaw axis -----------------------------------------------------------------------------


@pytest.mark.parametrize("offset, want", [(20.0, 20.0), (-29.0, -29.0), (50.0, 30.0), (-100.0, -30.0),
                                          (179.0, 30.0)])
def test_yaw_gimbal_reaches_within_its_limit_and_saturates_beyond(offset, want):
    h = 2.9  # near the +-pi seam
    _, o = camera_pose(body(h), GIMBAL3, -0.2, yaw=h + offset * DEG)
    assert wrap(o.yaw - h) == pytest.approx(want * DEG, abs=1e-12)
    assert o.pitch == pytest.approx(-0.2, abs=1e-12) and o.roll == pytest.approx(0.0, abs=1e-12)
    _, none = camera_pose(body(h), GIMBAL3, -0.2)
    assert none.yaw == pytest.approx(h, abs=1e-12)


def test_yaw_gimbal_on_a_tilted_body_is_level_and_exact_within_limits():
    _, o = camera_pose(body(-0.5, 0.15, -0.25), GIMBAL3, -0.6, yaw=-0.5 + 25 * DEG)
    assert (o.yaw, o.pitch, o.roll) == pytest.approx((-0.5 + 25 * DEG, -0.6, 0.0), abs=1e-9)


# --- properties ------------------------------------------------------------------------------


def _joints(pose: Pose, o: Orientation):
    """The gimbal joint angles (psi, phi, beta) that give ``o`` on ``pose``'s body."""
    right, forward, up = o.basis()
    bx, by, bz = body_axes(pose.orientation)
    left = tuple(-c for c in right)
    m21, m01, m11 = dot(bz, left), dot(bx, left), dot(by, left)
    m20, m22 = dot(bz, forward), dot(bz, up)
    return math.atan2(-m01, m11), math.asin(max(-1.0, min(1.0, m21))), math.atan2(-m20, m22)


mounts = st.sampled_from([FIXED, GIMBAL2, PITCH_ONLY, GIMBAL3, Camera(HFOV, ASPECT, Mount(
    "gimbal", 0.0, -1.2, 0.4, axes=("yaw", "pitch"), yaw_limit=1.0))])


@settings(max_examples=300, deadline=None)
@given(q=quats, camera=mounts, pitch=st.one_of(st.none(), st.floats(-3.0, 3.0, **finite)),
       yaw=st.one_of(st.none(), st.floats(-10.0, 10.0, **finite)))
def test_the_camera_basis_is_orthonormal_right_handed_and_within_the_joints(q, camera, pitch, yaw):
    pose = Pose(0.0, (0.0, 1.0, 2.0), q)
    position, o = camera_pose(pose, camera, pitch, yaw)
    assert position == pose.position
    assert all(math.isfinite(a) for a in (o.yaw, o.pitch, o.roll))
    right, forward, up = o.basis()
    for a in (right, forward, up):
        assert dot(a, a) == pytest.approx(1.0, abs=1e-9)
    assert dot(right, forward) == pytest.approx(0.0, abs=1e-9)
    assert dot(right, up) == pytest.approx(0.0, abs=1e-9)
    assert dot(forward, up) == pytest.approx(0.0, abs=1e-9)
    assert cross(right, forward) == pytest.approx(up, abs=1e-9)  # right-handed: x right, y forward, z up
    m = camera.mount
    if m.is_fixed:
        return
    psi, phi, _ = _joints(pose, o)
    if abs(phi) > math.pi / 2 - 1e-3:
        return  # gimbal lock: psi is not defined
    assert abs(phi) <= (m.roll_limit if m.has("roll") else 0.0) + 1e-6
    assert abs(wrap(psi)) <= m.yaw_limit + 1e-6


def test_fast_enough_for_every_drone_every_tick():
    import time
    pose = body(0.3, 0.1, 0.2)
    t0 = time.perf_counter()
    for _ in range(2000):
        camera_pose(pose, GIMBAL3, -0.3, 0.5)
    assert (time.perf_counter() - t0) / 2000 < 1e-3  # ~10 us here; 1 ms leaves room for a slow CI


# --- the Mount ----------------------------------------------------------------------------------


def test_mount_defaults_and_hashing():
    assert Mount().axes == () and Mount("fixed", pitch=0.1).yaw_limit == 0.0
    g = Mount("gimbal", 0.0, -1.0, 0.5)
    assert g.axes == ("roll", "pitch") and g.roll_limit == pytest.approx(45 * DEG) and g.yaw_limit == 0.0
    assert g.has("roll") and not g.has("yaw")
    y = Mount("gimbal", 0.0, -1.0, 0.5, axes=["pitch", "yaw", "roll"])
    assert y.axes == ("yaw", "roll", "pitch") and y.yaw_limit == pytest.approx(30 * DEG)
    assert y == Mount("gimbal", 0.0, -1.0, 0.5, axes=("roll", "pitch", "yaw"))
    assert len({g, y, Mount("gimbal", 0.0, -1.0, 0.5), Mount("gimbal", 0.0, -1.0, 0.5, axes=("yaw", "roll", "pitch"))}) == 2
    with pytest.raises(AttributeError):
        g.axes = ()  # type: ignore[misc]
    hash(Camera(HFOV, ASPECT, y))


@pytest.mark.parametrize("kwargs, message", [
    (dict(kind="gimbal", axes=("roll", "tilt", "pitch")), "unknown gimbal axis 'tilt'"),
    (dict(kind="gimbal", axes="pitch"), "must be a sequence of axis names"),
    (dict(kind="gimbal", axes=("pitch", "pitch")), "repeat"),
    (dict(kind="gimbal", axes=("roll",)), "needs the 'pitch' axis"),
    (dict(kind="fixed", axes=("pitch",)), "a fixed mount has no gimbal axes"),
    (dict(kind="gimbal", roll_limit=-0.1), "roll_limit must be a non-negative angle"),
    (dict(kind="gimbal", axes=("yaw", "pitch"), yaw_limit=-0.1), "yaw_limit must be a non-negative angle"),
    (dict(kind="gimbal", roll_limit=float("nan")), "roll_limit must be a non-negative angle"),
    (dict(kind="gimbal", yaw_limit=0.3), "needs the 'yaw' axis"),
])
def test_bad_mounts_say_why(kwargs, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        Mount(pitch_min=-1.0, pitch_max=0.5, **kwargs)


# --- configuration ----------------------------------------------------------------------------


def test_shipped_cameras():
    c = load_config()
    assert c.default_camera == "fixed" and c.camera().mount.is_fixed and c.camera().mount.axes == ()
    g = c.camera("gimbal").mount
    assert g.axes == ("roll", "pitch") and g.roll_limit == pytest.approx(45 * DEG) and g.yaw_limit == 0.0
    g3 = c.camera("gimbal3").mount
    assert g3.kind == "gimbal" and g3.axes == ("yaw", "roll", "pitch")
    assert (g3.pitch_min, g3.pitch_max) == pytest.approx((-90 * DEG, 30 * DEG))
    assert g3.roll_limit == pytest.approx(45 * DEG) and g3.yaw_limit == pytest.approx(30 * DEG)


def test_user_gimbal_axes_and_limits(tmp_path):
    (tmp_path / "camera.toml").write_text(
        '[cameras.tilt]\nhfov_deg = 70\naspect = 1.5\nmount = "gimbal"\npitch_min_deg = -60\npitch_max_deg = 0\n'
        'axes = ["pitch"]\n\n'
        '[cameras.pan]\nhfov_deg = 70\naspect = 1.5\nmount = "gimbal"\npitch_min_deg = -60\npitch_max_deg = 0\n'
        'axes = ["yaw", "pitch", "roll"]\nroll_limit_deg = 20\nyaw_limit_deg = 90\n')
    c = load_config(tmp_path)
    assert c.camera("tilt").mount.axes == ("pitch",)
    pan = c.camera("pan").mount
    assert pan.roll_limit == pytest.approx(20 * DEG) and pan.yaw_limit == pytest.approx(90 * DEG)
    assert c.camera("gimbal3").mount.has("yaw")  # the defaults are still there


GIMBAL_TABLE = '[cameras.bad]\nhfov_deg = 70\naspect = 1.5\nmount = "gimbal"\npitch_min_deg = -60\npitch_max_deg = 0\n'


@pytest.mark.parametrize("extra, message", [
    ('axes = ["roll", "tilt", "pitch"]', "camera.toml: cameras.bad.axes: unknown axis 'tilt' (known: 'yaw', 'roll', 'pitch')"),
    ('axes = "pitch"', "camera.toml: cameras.bad.axes: must be a list of axis names"),
    ('axes = ["roll"]', 'camera.toml: cameras.bad.axes: a gimbal needs "pitch"'),
    ('axes = ["pitch", "pitch"]', "camera.toml: cameras.bad.axes: an axis is listed twice"),
    ("roll_limit_deg = -5", "camera.toml: cameras.bad.roll_limit_deg: must not be negative, got -5.0"),
    ('roll_limit_deg = "lots"', "camera.toml: cameras.bad.roll_limit_deg: must be a number, got 'lots'"),
    ('axes = ["yaw", "pitch"]\nyaw_limit_deg = -1', "camera.toml: cameras.bad.yaw_limit_deg: must not be negative"),
    ("yaw_limit_deg = 30", 'camera.toml: cameras.bad.yaw_limit_deg: needs "yaw" in axes'),
])
def test_bad_gimbal_config_names_file_and_key(tmp_path, extra, message):
    (tmp_path / "camera.toml").write_text(GIMBAL_TABLE + extra + "\n")
    with pytest.raises(ConfigError) as err:
        load_config(tmp_path)
    assert message in str(err.value)


def test_a_fixed_camera_with_axes_is_a_config_error(tmp_path):
    (tmp_path / "camera.toml").write_text('[cameras.fixed]\naxes = ["pitch"]\n')
    with pytest.raises(ConfigError, match=r"camera.toml: cameras.fixed.axes: a fixed mount has no gimbal axes"):
        load_config(tmp_path)


# --- the UI draws a camera's roll ------------------------------------------------------------------


def _view(o: Orientation, position=(1.0, -2.0, 1.5)) -> CameraView:
    return CameraView("D1", position, o.yaw, o.pitch, o.roll, HFOV, ASPECT, "gimbal")


def test_the_ui_draws_the_roll_of_a_camera_view():
    pose = body(0.4, 0.0, 60 * DEG)
    level_fixed = Camera(HFOV, ASPECT, Mount("fixed", pitch=0.0))
    _, o = camera_pose(pose, level_fixed)  # a fixed camera on a rolled body: the image rolls
    assert o.roll == pytest.approx(60 * DEG, abs=1e-9) and o.pitch == pytest.approx(0.0, abs=1e-9)
    v = _view(o, pose.position)
    right, forward, up = o.basis()
    # the overview's frustum rotation is the rolled basis
    r = rotation_from_euler_zxy(*camera_euler(v))
    for col, axis in enumerate((right, forward, up)):
        assert [r[i][col] for i in range(3)] == pytest.approx(list(axis), abs=1e-9)
    # the preview's three.js camera has the rolled up vector
    pc = preview_camera(v)
    assert pc["up"] == pytest.approx(list(up), abs=1e-12)
    assert pc["up"][2] == pytest.approx(math.cos(60 * DEG) * math.cos(o.pitch), abs=1e-9)
    # the frustum's far corners are the rolled image's corners
    cam = Camera(HFOV, ASPECT)
    got = [project(cam, v.position, o, c)[:2] for c in frustum_world(v, depth=2.0)]
    assert got == [pytest.approx(xy, abs=1e-9) for xy in [(-1, 1), (1, 1), (1, -1), (-1, -1)]]
    # a point beside the optical axis along the horizon shows the roll on screen: rolled
    # right side down, the world turns the other way in the image (the point rises)
    level_right = (math.sin(o.yaw), -math.cos(o.yaw), 0.0)
    p = tuple(v.position[i] + 3.0 * forward[i] + 1.0 * level_right[i] for i in range(3))
    x, y = project_actors(v, {"A": p})["A"]
    assert x > 0 and y > 0
    assert math.atan2(y / cam.sy, x / cam.sx) == pytest.approx(o.roll, abs=1e-9)
    _, y0 = project_actors(_view(Orientation(o.yaw, o.pitch, 0.0), pose.position), {"A": p})["A"]
    assert y0 == pytest.approx(0.0, abs=1e-9)
