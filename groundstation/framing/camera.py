"""Pinhole camera, its mount on the drone, and camera orientations.

Camera space: x right, y forward (the optical axis), z up. A world point P seen from a
camera at C with basis (right, forward, up) has camera coordinates X = (P-C).right,
Y = (P-C).forward, Z = (P-C).up and lands on screen at (Sx X / Y, Sy Z / Y) with
Sx = 1 / tan(hfov / 2) and Sy = aspect * Sx: normalized coordinates, x right, y up,
[-1, 1] at the frame's edges (ARCHITECTURE.md).

Orientation: yaw (rad, CCW from +x, of the optical axis), pitch (rad, elevation of the
optical axis, positive looks up) and roll (rad, about the optical axis, positive puts
the right edge of the frame down). The planner aims roll-free; the real camera rolls
with the body as far as its mount does not level it (:func:`camera_pose`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property

from groundstation import frames
from groundstation.framing import vec
from groundstation.framing.vec import Vec
from groundstation.types import Pose, Vec3


#: The gimbal axes a :class:`Mount` may have, outer to inner: yaw on the body, then roll,
#: then pitch (the camera itself).
GIMBAL_AXES = ("yaw", "roll", "pitch")
DEFAULT_ROLL_LIMIT = math.radians(45.0)
DEFAULT_YAW_LIMIT = math.radians(30.0)


@dataclass(frozen=True)
class Mount:
    """How the camera sits on the drone.

    ``fixed``: the camera pitch is always ``pitch`` (rad), as on the paper's AR.Drone; the
    camera tilts with the body (no ``axes``).
    ``gimbal``: the camera pitch can be anywhere in [``pitch_min``, ``pitch_max``] (rad,
    relative to the horizon). ``axes`` says which gimbal joints exist (a subset of
    "yaw", "roll", "pitch"; default ("roll", "pitch"), which levels the horizon); each one
    removes that part of the body's attitude from the image:

    * "pitch": the camera holds its pitch whatever the body's pitch (always present);
    * "roll": the image stays level while the body rolls by at most ``roll_limit`` (rad,
      default 45 deg, relative to the body); beyond it the image rolls by the excess;
    * "yaw": the camera can look up to ``yaw_limit`` (rad, relative to the body's heading;
      default 30 deg with the axis, 0 without) away from where the drone faces.

    See :func:`camera_pose` for the joint model.
    """

    kind: str = "fixed"
    pitch: float = 0.0
    pitch_min: float = 0.0
    pitch_max: float = 0.0
    axes: tuple[str, ...] | None = None  # None: () for fixed, ("roll", "pitch") for gimbal
    roll_limit: float = DEFAULT_ROLL_LIMIT
    yaw_limit: float | None = None  # None: DEFAULT_YAW_LIMIT with a yaw axis, else 0

    def __post_init__(self) -> None:
        if self.kind not in ("fixed", "gimbal"):
            raise ValueError(f"mount kind must be 'fixed' or 'gimbal', not {self.kind!r}")
        if self.kind == "gimbal" and not self.pitch_min <= self.pitch_max:
            raise ValueError("gimbal pitch_min must not exceed pitch_max")
        axes = self.axes
        if axes is None:
            axes = () if self.kind == "fixed" else ("roll", "pitch")
        elif isinstance(axes, str) or not all(isinstance(a, str) for a in axes):
            raise ValueError(f"mount axes must be a sequence of axis names ({', '.join(GIMBAL_AXES)}), "
                             f"got {axes!r}")
        axes = tuple(axes)
        unknown = [a for a in axes if a not in GIMBAL_AXES]
        if unknown:
            raise ValueError(f"unknown gimbal axis {unknown[0]!r} (known: {', '.join(GIMBAL_AXES)})")
        if len(set(axes)) != len(axes):
            raise ValueError(f"gimbal axes repeat a name: {axes!r}")
        if self.kind == "fixed" and axes:
            raise ValueError(f"a fixed mount has no gimbal axes, got {axes!r}")
        if self.kind == "gimbal" and "pitch" not in axes:
            raise ValueError(f"a gimbal needs the 'pitch' axis (its pitch range), got {axes!r}")
        # canonical order, outer to inner, so equal mounts compare and hash equal
        object.__setattr__(self, "axes", tuple(a for a in GIMBAL_AXES if a in axes))
        yaw_limit = self.yaw_limit
        if yaw_limit is None:
            yaw_limit = DEFAULT_YAW_LIMIT if "yaw" in axes else 0.0
        for name, value in (("roll_limit", self.roll_limit), ("yaw_limit", yaw_limit)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0.0:
                raise ValueError(f"mount {name} must be a non-negative angle (rad), got {value!r}")
        if yaw_limit > 0.0 and "yaw" not in axes:
            raise ValueError(f"mount yaw_limit {yaw_limit!r} needs the 'yaw' axis")
        object.__setattr__(self, "roll_limit", float(self.roll_limit))
        object.__setattr__(self, "yaw_limit", float(yaw_limit))

    @property
    def is_fixed(self) -> bool:
        return self.kind == "fixed"

    def has(self, axis: str) -> bool:
        """Whether the mount has the gimbal axis ``axis`` ("yaw", "roll" or "pitch")."""
        return axis in self.axes

    def clamp_pitch(self, pitch: float) -> float:
        """The nearest pitch (rad) this mount can have."""
        if self.is_fixed:
            return self.pitch
        return min(max(pitch, self.pitch_min), self.pitch_max)

    def allows(self, pitch: float, tol: float = 1e-9) -> bool:
        if self.is_fixed:
            return abs(pitch - self.pitch) <= tol
        return self.pitch_min - tol <= pitch <= self.pitch_max + tol


@dataclass(frozen=True)
class Camera:
    """A pinhole camera: horizontal field of view (rad), aspect ratio (width/height), mount.

    A zoom lens (``zoom_max`` > 1: its longest focal length over its widest) is at ``zoom``
    (1 = widest) and ``hfov`` is its field of view there: :meth:`at_zoom` gives the same
    lens zoomed elsewhere, so every framing computation, the preview and the measurement
    see the field of view the lens has now.
    """

    hfov: float
    aspect: float
    mount: Mount = Mount()
    zoom_max: float = 1.0
    zoom: float = 1.0

    def __post_init__(self) -> None:
        if not 0.0 < self.hfov < math.pi:
            raise ValueError(f"hfov must be in (0, 180) degrees, got {math.degrees(self.hfov):.3f}")
        if not self.aspect > 0.0:
            raise ValueError(f"aspect must be positive, got {self.aspect}")
        if not (self.zoom_max >= 1.0 and 1.0 <= self.zoom <= self.zoom_max * (1.0 + 1e-9)):
            raise ValueError(f"zoom {self.zoom:g} must be within 1..zoom_max {self.zoom_max:g} (zoom_max >= 1)")

    def at_zoom(self, zoom: float) -> "Camera":
        """This lens at ``zoom`` (clamped to 1..zoom_max): the focal length scaled, the
        field of view narrowed about the optical axis."""
        z = min(self.zoom_max, max(1.0, zoom))
        wide = math.atan(math.tan(0.5 * self.hfov) * self.zoom)
        return replace(self, hfov=2.0 * math.atan(math.tan(wide) / z), zoom=z)

    @cached_property
    def sx(self) -> float:
        """Horizontal focal scale 1 / tan(hfov / 2) (screen units per unit of X / Y)."""
        return 1.0 / math.tan(0.5 * self.hfov)

    @cached_property
    def sy(self) -> float:
        """Vertical focal scale aspect / tan(hfov / 2)."""
        return self.aspect / math.tan(0.5 * self.hfov)

    @property
    def vfov(self) -> float:
        """Vertical field of view (rad)."""
        return 2.0 * math.atan(math.tan(0.5 * self.hfov) / self.aspect)

    def ray(self, screen: tuple[float, float]) -> Vec:
        """Camera-space direction (not unit) through a screen point."""
        return (screen[0] / self.sx, 1.0, screen[1] / self.sy)

    def framed_height(self, depth: float) -> float:
        """Vertical extent (m) the frame covers at ``depth`` (m) along the optical axis."""
        return 2.0 * depth / self.sy

    def depth_for_height(self, framed_height: float) -> float:
        """Depth (m) along the optical axis at which the frame is ``framed_height`` (m) tall."""
        return 0.5 * framed_height * self.sy


@dataclass(frozen=True)
class Orientation:
    """Camera orientation in the world (rad): yaw, pitch, roll as in the module docstring."""

    yaw: float
    pitch: float
    roll: float = 0.0

    def basis(self) -> tuple[Vec, Vec, Vec]:
        """World directions of the camera's right, forward and up axes."""
        cy, sy = math.cos(self.yaw), math.sin(self.yaw)
        cp, sp = math.cos(self.pitch), math.sin(self.pitch)
        forward = (cp * cy, cp * sy, sp)
        right0 = (sy, -cy, 0.0)
        up0 = (-sp * cy, -sp * sy, cp)
        if self.roll == 0.0:
            return right0, forward, up0
        cr, sr = math.cos(self.roll), math.sin(self.roll)
        right = (cr * right0[0] - sr * up0[0], cr * right0[1] - sr * up0[1], cr * right0[2] - sr * up0[2])
        up = (sr * right0[0] + cr * up0[0], sr * right0[1] + cr * up0[1], sr * right0[2] + cr * up0[2])
        return right, forward, up

    @staticmethod
    def from_basis(right: Vec, forward: Vec, up: Vec) -> "Orientation":
        """Yaw, pitch and roll of an orthonormal right-handed camera basis.

        Looking straight up or down (the optical axis within 1e-9 rad of vertical) yaw and
        roll turn the image about the same axis and neither is defined by itself: the
        roll is then 0 and the yaw the one that puts ``right`` where it is."""
        horizontal = math.hypot(forward[0], forward[1])
        pitch = math.atan2(forward[2], horizontal)
        if horizontal < 1e-9:
            return Orientation(math.atan2(right[0], -right[1]), pitch, 0.0)
        yaw = math.atan2(forward[1], forward[0])
        roll = math.atan2(-right[2], up[2])
        return Orientation(yaw, pitch, roll)


def camera_pose(pose: Pose, camera: Camera, pitch: float | None = None,
                yaw: float | None = None) -> tuple[Vec3, Orientation]:
    """Where a drone's camera is (m, ENU) and really looks, as mounted on its body.

    Why: the planner aims a roll-free camera (yaw, pitch), but the image the drone takes
    depends on the body's attitude and on what the mount can take out of it; the framing
    error, the telemetry and the UI preview must use what the camera really sees.

    ``pose.orientation`` is the body attitude q_ENU<-FLU (body x forward, y left, z up);
    ``pitch`` (rad, relative to the horizon, positive looks up) is the camera pitch asked
    for, None for the mount's default (a fixed mount's pitch; 0 for a gimbal), clamped to
    [pitch_min, pitch_max]; ``yaw`` (rad, ENU, CCW from east) the camera yaw asked for,
    None for the body's heading, clamped to heading +- ``yaw_limit``. Returns the camera's
    position (the body's) and its :class:`Orientation` (rad).

    * A fixed mount tilts with the body: the mount's pitch about the body's left axis,
      then the body attitude.
    * A gimbal's joints, outer to inner: yaw (about the body's z), then roll (about the
      yawed x), then pitch (about the rolled y, the camera). The wanted camera frame
      Rz(yaw) Ry(-pitch) is expressed in the body frame, R_body^T Rz(yaw) Ry(-pitch), and
      decomposed into those joint angles (Z-X-Y); a joint the mount lacks is set to 0, the
      roll joint is clamped to +- ``roll_limit`` and the yaw joint to +- ``yaw_limit``
      (both relative to the body); the pitch joint, innermost, then takes the angle that
      gives the wanted pitch to the horizon with the outer joints where they are (the
      decomposition's own angle when nothing was clamped; the nearest reachable pitch when
      the wanted one is out of reach), and the camera is R_body Rz(psi) Rx(phi) Ry(beta).
      So a roll+pitch gimbal levels the image while the body's roll is within the limit
      (beyond it the image rolls by the excess), a pitch-only gimbal keeps the body's roll
      (its right axis is the body's), and a yaw gimbal looks toward ``yaw`` within
      ``yaw_limit`` of the heading.

    Plain floats (it runs for every drone on every tick).
    """
    mount = camera.mount
    q = pose.orientation
    if mount.is_fixed:
        p = mount.pitch
        cp, sp = math.cos(p), math.sin(p)
        forward = frames.q_rotate(q, (cp, 0.0, sp))  # body FLU: x forward, y left, z up
        up = frames.q_rotate(q, (-sp, 0.0, cp))
        right = frames.q_rotate(q, (0.0, -1.0, 0.0))
        return pose.position, Orientation.from_basis(right, forward, up)
    p = mount.clamp_pitch(0.0 if pitch is None else pitch)
    w, x, y, z = q
    # the body's axes in the world: the columns of R_ENU<-FLU
    xx, xy, xz = 1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)
    yx, yy, yz = 2.0 * (x * y - w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z + w * x)
    zx, zy, zz = 2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)
    heading = math.atan2(xy, xx)
    lim = mount.yaw_limit
    dyaw = 0.0 if yaw is None or lim == 0.0 else min(max(frames.wrap_pi(yaw - heading), -lim), lim)
    cy, sy = math.cos(heading + dyaw), math.sin(heading + dyaw)
    cp, sp = math.cos(p), math.sin(p)
    # the wanted camera frame (FLU-like: forward, left, up) in the world ...
    fx, fy, fz = cp * cy, cp * sy, sp
    lx, ly = -sy, cy
    ux, uy, uz = -sp * cy, -sp * sy, cp
    # ... in the body frame, M = R_body^T W: the entries the Z-X-Y decomposition needs
    m21 = zx * lx + zy * ly
    m01 = xx * lx + xy * ly
    m11 = yx * lx + yy * ly
    m20 = zx * fx + zy * fy + zz * fz
    m22 = zx * ux + zy * uy + zz * uz
    phi = math.asin(max(-1.0, min(1.0, m21)))
    if math.hypot(m01, m11) > 1e-9:
        psi = math.atan2(-m01, m11)
        beta = math.atan2(-m20, m22)
    else:  # the camera's left axis along the body's z (body rolled 90 deg): only psi + beta
        psi = 0.0  # is defined, give it all to the pitch joint
        beta = math.atan2(xx * ux + xy * uy + xz * uz, xx * fx + xy * fy + xz * fz)
    if "roll" in mount.axes:
        phi = min(max(phi, -mount.roll_limit), mount.roll_limit)
    else:
        phi = 0.0
    psi = min(max(psi, -lim), lim) if lim > 0.0 else 0.0
    cs, ss = math.cos(psi), math.sin(psi)
    cf, sf = math.cos(phi), math.sin(phi)
    # The pitch joint holds the camera's pitch to the horizon: with the outer joints where
    # they are, the optical axis cb A - sb B (A, B: the rolled frame's x and z axes) must
    # rise by sin(p), R cos(beta + delta) = sin(p). Of the two solutions take the one
    # nearest the decomposition's (the same one when no outer joint was clamped or zeroed);
    # out of reach (the body rolled too far for a pitch-only gimbal) the nearest elevation.
    az = cs * xz + ss * yz
    bz = ss * sf * xz - cs * sf * yz + cf * zz
    r = math.hypot(az, bz)
    if r > 1e-12:
        delta = math.atan2(bz, az)
        spread = math.acos(max(-1.0, min(1.0, sp / r)))
        b1, b2 = spread - delta, -spread - delta
        beta = b1 if abs(frames.wrap_pi(b1 - beta)) <= abs(frames.wrap_pi(b2 - beta)) else b2
    # the camera frame in the body: Rz(psi) Rx(phi) Ry(beta), then the body attitude
    cb, sb = math.cos(beta), math.sin(beta)
    a, b, c = cb, sf * sb, -cf * sb
    f0, f1, f2 = cs * a - ss * b, ss * a + cs * b, c
    l0, l1, l2 = -ss * cf, cs * cf, sf
    a, b, c = sb, -sf * cb, cf * cb
    u0, u1, u2 = cs * a - ss * b, ss * a + cs * b, c
    forward = (f0 * xx + f1 * yx + f2 * zx, f0 * xy + f1 * yy + f2 * zy, f0 * xz + f1 * yz + f2 * zz)
    right = (-(l0 * xx + l1 * yx + l2 * zx), -(l0 * xy + l1 * yy + l2 * zy), -(l0 * xz + l1 * yz + l2 * zz))
    up = (u0 * xx + u1 * yx + u2 * zx, u0 * xy + u1 * yy + u2 * zy, u0 * xz + u1 * yz + u2 * zz)
    return pose.position, Orientation.from_basis(right, forward, up)


def project(camera: Camera, position: Vec, orientation: Orientation, point: Vec) -> tuple[float, float, float]:
    """Screen x, screen y and depth (m) of a world point; depth <= 0 means behind the camera."""
    right, forward, up = orientation.basis()
    d = vec.sub(point, position)
    depth = vec.dot(d, forward)
    if depth <= 0.0:
        return (math.copysign(math.inf, vec.dot(d, right) or 1.0), math.inf, depth)
    return (camera.sx * vec.dot(d, right) / depth, camera.sy * vec.dot(d, up) / depth, depth)


def in_frame(screen_xy: tuple[float, float], depth: float, margin: float = 0.0) -> bool:
    """Whether a projected point is inside the frame (with a margin in screen units)."""
    return depth > 0.0 and abs(screen_xy[0]) <= 1.0 - margin and abs(screen_xy[1]) <= 1.0 - margin


def sphere_in_image(camera: Camera, position: Vec, orientation: Orientation, centre: Vec, radius: float) -> bool:
    """Whether any of a ball (``centre``, ``radius`` m: another drone's airframe) shows in
    the image of a camera at ``position`` looking along ``orientation``.

    Why: a drone in another drone's shot spoils the take, whether its centre or only a
    propeller is inside. The ball is tested against the four side planes of the view
    pyramid and the image plane through the camera (conservative at the pyramid's
    edges, by at most the radius).
    """
    right, forward, up = orientation.basis()
    d = vec.sub(centre, position)
    depth = vec.dot(d, forward)
    if depth <= -radius:
        return False
    dr, du = vec.dot(d, right), vec.dot(d, up)
    sx, sy = camera.sx, camera.sy
    kx, ky = math.sqrt(1.0 + sx * sx), math.sqrt(1.0 + sy * sy)
    return (depth - sx * abs(dr)) / kx > -radius and (depth - sy * abs(du)) / ky > -radius


def blocks_sight(eye: Vec, target: Vec, centre: Vec, radius: float) -> bool:
    """Whether a ball (``centre``, ``radius`` m) cuts the line of sight from ``eye`` to
    ``target`` (both m): the segment between them, not the line beyond the target."""
    seg = vec.sub(target, eye)
    length2 = vec.dot(seg, seg)
    rel = vec.sub(centre, eye)
    s = 0.0 if length2 == 0.0 else min(1.0, max(0.0, vec.dot(rel, seg) / length2))
    closest = vec.add(eye, vec.scale(seg, s))
    return math.dist(closest, centre) < radius


def rollfree_aim(camera: Camera, position: Vec, target: Vec, screen: tuple[float, float],
                 pitch: float | None = None) -> tuple[float, float] | None:
    """Roll-free (yaw, pitch) that puts ``target`` exactly at ``screen``.

    With ``pitch`` given (a fixed mount or a clamped gimbal) only the yaw is solved and
    the screen y is not honoured. Returns None when no roll-free pitch can reach that
    screen point (the target is too far above or below the horizon for the ray).
    """
    rx, _, rz = camera.ray(screen)
    d = vec.sub(target, position)
    dist = vec.norm(d)
    el_t = math.asin(max(-1.0, min(1.0, d[2] / dist)))
    az_t = math.atan2(d[1], d[0])
    r_len = math.sqrt(rx * rx + 1.0 + rz * rz)
    if pitch is None:
        k = r_len * math.sin(el_t) / math.sqrt(1.0 + rz * rz)
        if abs(k) > 1.0:
            return None
        pitch = math.asin(k) - math.atan(rz)
    # Horizontal part of the ray in the camera's yawed frame: forward a, right rx.
    a = math.cos(pitch) - rz * math.sin(pitch)
    return (vec.wrap(az_t + math.atan2(rx, a)), pitch)


def elevation_for_pitch(camera: Camera, screen: tuple[float, float], pitch: float) -> float:
    """Elevation (rad) of the world ray through ``screen`` for a roll-free camera at ``pitch``."""
    rx, _, rz = camera.ray(screen)
    r_len = math.sqrt(rx * rx + 1.0 + rz * rz)
    return math.asin(max(-1.0, min(1.0, (math.sin(pitch) + rz * math.cos(pitch)) / r_len)))


def two_target_frame(a: Vec, b: Vec, up_sign: float = 1.0) -> tuple[Vec, Vec, Vec]:
    """TORIC's frame F(a, b) = [r f u] of two unit directions (a seen left of b).

    Two parallel directions (the camera on the line through both targets: one hides the
    other) leave the plane of the rays undefined; then u is the vertical across f, up or
    down by ``up_sign`` (the camera frame's own u, so no roll is made up), and two
    opposite directions (the camera between them) look along the horizontal across them.
    """
    s = vec.add(a, b)
    if vec.norm(s) < 1e-9:  # between the targets: any bisector; the level one across them
        s = vec.cross(a, (0.0, 0.0, 1.0)) if abs(a[2]) < 0.9 else vec.cross(a, (1.0, 0.0, 0.0))
    f = vec.unit(s)
    n = vec.cross(b, a)
    if vec.norm(n) < 1e-9:
        up = (0.0, 0.0, 1.0) if abs(f[2]) < 0.9 else (1.0, 0.0, 0.0)
        n = vec.scale(vec.sub(up, vec.scale(f, vec.dot(up, f))), 1.0 if up_sign >= 0.0 else -1.0)
    u = vec.unit(vec.sub(n, vec.scale(f, vec.dot(n, f))))
    r = vec.cross(f, u)
    return r, f, u


def exact_two_target_orientation(camera: Camera, position: Vec, target_a: Vec, target_b: Vec,
                                 screen_a: tuple[float, float], screen_b: tuple[float, float]) -> Orientation:
    """The orientation (with roll) that maps the two screen rays onto the two targets.

    R_world<-camera = F(a, b) F(a', b')^T (TORIC ``computeOrientation``). It is exact when
    the camera lies on the toric manifold of the two screen points; off it, the bisector
    and the plane of the two rays are still matched.
    """
    wa, wb = vec.sub(target_a, position), vec.sub(target_b, position)
    if vec.norm(wa) < 1e-9 or vec.norm(wb) < 1e-9:
        raise ValueError(f"the camera at {tuple(round(c, 3) for c in position)} is on a target point: no aim")
    wa, wb = vec.unit(wa), vec.unit(wb)
    ca = vec.unit(camera.ray(screen_a))
    cb = vec.unit(camera.ray(screen_b))
    cr, cf, cu = two_target_frame(ca, cb)
    wr, wf, wu = two_target_frame(wa, wb, up_sign=cu[2])
    # Column j of R is R e_j = F_w (F_c^T e_j) = F_w (row j of F_c).
    cols = []
    for j in range(3):
        c0, c1, c2 = cr[j], cf[j], cu[j]
        cols.append((wr[0] * c0 + wf[0] * c1 + wu[0] * c2,
                     wr[1] * c0 + wf[1] * c1 + wu[1] * c2,
                     wr[2] * c0 + wf[2] * c1 + wu[2] * c2))
    return Orientation.from_basis(cols[0], cols[1], cols[2])
