"""Exact camera placement for a ShotSpec, and its inverse (paper, section 4.1).

One subject: the sphere (:mod:`groundstation.framing.sphere`). Two subjects: the toric
manifold (:mod:`groundstation.framing.toric`). Both return a :class:`Placement`: the
camera position, the orientation the drone's camera can really have (no roll; pitch only
as the mount allows), where each subject really lands through it, and how far that is
from the spec.

Two-subject rules (documented in the README):

* alpha comes from the two screen positions (exact).
* theta comes from, in this order: an over-the-shoulder partner (the camera
  ``shoulder_distance`` behind that subject); the main subject's profile; the other
  subject's profile; else the main subject's shot size, read as a distance (on the branch
  that sees more of the main subject's face).
* phi is the vertical angle when one was given. Otherwise it is chosen where an exact
  roll-free framing exists (the roll-free curve of the torus) nearest eye level; with a
  fixed mount it is fitted together with the yaw, the pitch being the mount's ("the
  vertical screen position is reached with altitude").
* When no exact roll-free framing exists for the spec, the remaining free parameters
  (yaw, and pitch or phi) are fitted to minimise the squared screen error, and the
  residual is reported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

from groundstation.framing import vec
from groundstation.framing.camera import (
    Camera,
    Orientation,
    elevation_for_pitch,
    project,
    rollfree_aim,
    two_target_frame,
)
from groundstation.framing.sphere import SphereCoords, sphere_coords, sphere_position
from groundstation.framing.toric import (
    ToricCoords,
    betas_for_distance,
    distance_to_a,
    screen_alpha,
    toric_coords,
    toric_frame,
)
from groundstation.framing.vec import Vec
from groundstation.types import Pose, ShotSpec

#: A residual (screen units, normalized) above this is worth a warning: about 3 pixels
#: of a 1080-line frame. Every residual, however small, is reported in the Placement.
RESIDUAL_WARNING = 0.005
_BETA_MARGIN = 1e-3  # rad: TORIC keeps theta this far from the two subjects


class PlacementError(ValueError):
    """A shot that has no placement at all (missing subject, coincident subjects)."""


@dataclass(frozen=True)
class Placement:
    """Where the camera must be and look for a shot, and what that really frames.

    ``orientation`` is what the drone's camera can have (roll 0, pitch as the mount
    allows); ``screen`` and ``depth`` (m) are where each subject lands through it;
    ``residual`` is the largest screen distance (normalized units) between where a
    subject lands and where the spec puts it. ``exact_orientation`` is the ideal one
    (for two subjects it may roll) that frames the spec exactly from ``position``.
    ``framed_height`` (m) is the frame's height at the main subject; ``elevation`` (rad)
    the vertical angle reached (sphere: seen from the subject; torus: phi).
    """

    position: Vec
    orientation: Orientation
    exact_orientation: Orientation
    screen: Mapping[str, tuple[float, float]]
    depth: Mapping[str, float]
    residual: float
    framed_height: float
    elevation: float
    sphere: SphereCoords | None = None
    toric: ToricCoords | None = None
    toric_pair: tuple[str, str] | None = None  # (screen-left subject, screen-right subject)
    warnings: tuple[str, ...] = ()
    distances: Mapping[str, float] = field(default_factory=dict)

    @property
    def exact(self) -> bool:
        return self.residual <= 1e-6

    @property
    def manifold(self) -> str:
        return "sphere" if self.sphere is not None else "torus"


def eye_point(pose: Pose) -> Vec:
    return pose.position


def place(spec: ShotSpec, subjects: Mapping[str, Pose], camera: Camera,
          hint: "Placement | None" = None) -> Placement:
    """The placement of ``spec`` against the subjects' current poses.

    ``hint`` is the placement of the same spec a tick ago: where the torus needs a
    numerical fit, it starts from there (a few microseconds instead of a cold solve).
    The answer is the same minimum either way, as long as the subjects moved little.
    """
    for s in spec.subjects:
        if s.name not in subjects:
            known = ", ".join(sorted(subjects)) or "none"
            raise PlacementError(f"no pose for subject {s.name!r} (poses known: {known})")
    if len(spec.subjects) == 1:
        return place_sphere(spec, subjects[spec.main.name], camera)
    if len(spec.subjects) == 2:
        return place_torus(spec, subjects, camera, hint)
    raise PlacementError(f"a shot frames one or two subjects, not {len(spec.subjects)}")


# ---------------------------------------------------------------------------
# One subject: the sphere
# ---------------------------------------------------------------------------


def sphere_distance(camera: Camera, framed_height: float, screen: tuple[float, float]) -> float:
    """Sphere radius (m) that frames ``framed_height`` (m) at the subject's depth.

    The subject's depth along the optical axis is d / |ray|, so an off-centre subject
    needs a slightly larger radius for the same framing.
    """
    return camera.depth_for_height(framed_height) * vec.norm(camera.ray(screen))


def place_sphere(spec: ShotSpec, subject: Pose, camera: Camera) -> Placement:
    main = spec.main
    target = eye_point(subject)
    heading = subject.heading
    profile = main.profile if main.profile is not None else 0.0
    distance = sphere_distance(camera, spec.framed_height, main.screen)
    warnings: list[str] = []

    elevation = spec.elevation
    position = sphere_position(target, heading, SphereCoords(distance, profile, elevation))
    aim = None if camera.mount.is_fixed else rollfree_aim(camera, position, target, main.screen)
    if aim is None or not camera.mount.allows(aim[1]):
        # The mount cannot give that pitch: keep the screen position and the size, and
        # move the camera along the sphere to the elevation the mount's pitch needs.
        wanted = aim[1] if aim is not None else (-math.pi / 2 if elevation > 0 else math.pi / 2)
        pitch = camera.mount.clamp_pitch(wanted)
        elevation = -elevation_for_pitch(camera, main.screen, pitch)
        position = sphere_position(target, heading, SphereCoords(distance, profile, elevation))
        aim = rollfree_aim(camera, position, target, main.screen, pitch=pitch)
        assert aim is not None
        if abs(sphere_coords(target, heading, position).elevation - spec.elevation) > math.radians(1.0):
            warnings.append(_elevation_warning(spec, elevation, camera))
    else:
        aim = (aim[0], camera.mount.clamp_pitch(aim[1]))
    orientation = Orientation(aim[0], aim[1], 0.0)
    coords = sphere_coords(target, heading, position)
    x, y, depth = project(camera, position, orientation, target)
    residual = math.hypot(x - main.screen[0], y - main.screen[1])
    return Placement(
        position=position,
        orientation=orientation,
        exact_orientation=orientation,
        screen={main.name: (x, y)},
        depth={main.name: depth},
        residual=residual,
        framed_height=camera.framed_height(depth),
        elevation=coords.elevation,
        sphere=coords,
        warnings=tuple(warnings),
        distances={main.name: coords.distance},
    )


def _elevation_warning(spec: ShotSpec, reached: float, camera: Camera) -> str:
    mount = camera.mount
    if mount.is_fixed:
        why = f"the fixed camera pitch is {math.degrees(mount.pitch):.1f} deg"
    else:
        why = (f"the gimbal pitch range is {math.degrees(mount.pitch_min):.1f} to "
               f"{math.degrees(mount.pitch_max):.1f} deg")
    return (f"vertical angle {math.degrees(spec.elevation):.1f} deg cannot be met with "
            f"the subject at screen y {spec.main.screen[1]:+.3f}: {why}; "
            f"camera placed at {math.degrees(reached):.1f} deg instead")


# ---------------------------------------------------------------------------
# Two subjects: the torus
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class _Pair:
    """The torus problem: subjects ordered left (A) and right (B) on screen."""

    a: Vec
    b: Vec
    screen_a: tuple[float, float]
    screen_b: tuple[float, float]
    names: tuple[str, str]
    headings: tuple[float, float]
    alpha: float
    length: float
    frame: tuple[Vec, Vec, Vec]
    camera_frame: tuple[Vec, Vec, Vec]  # F(a', b') of the two screen rays


def _make_pair(spec: ShotSpec, subjects: Mapping[str, Pose], camera: Camera) -> _Pair:
    s0, s1 = spec.subjects
    if s0.screen[0] == s1.screen[0]:
        raise PlacementError(
            f"subjects {s0.name!r} and {s1.name!r} share the screen x {s0.screen[0]:+.3f}; "
            "a two-subject shot needs one left of the other")
    left, right = (s0, s1) if s0.screen[0] < s1.screen[0] else (s1, s0)
    pa, pb = subjects[left.name], subjects[right.name]
    a, b = eye_point(pa), eye_point(pb)
    if vec.norm(vec.sub(b, a)) < 1e-6:
        raise PlacementError(f"subjects {left.name!r} and {right.name!r} are at the same point")
    u, s, w, length = toric_frame(a, b)
    ray_a, ray_b = camera.ray(left.screen), camera.ray(right.screen)
    alpha = screen_alpha(ray_a, ray_b)
    return _Pair(a, b, left.screen, right.screen, (left.name, right.name),
                 (pa.heading, pb.heading), alpha, length, (u, s, w),
                 two_target_frame(vec.unit(ray_a), vec.unit(ray_b)))


def _vantage_beta(pair: _Pair, phi: float, bearing: float, from_a: bool) -> float | None:
    """The beta whose camera is seen from A (or B) at the world ``bearing`` (rad), if any."""
    u, s, w = pair.frame
    cphi, sphi = math.cos(phi), math.sin(phi)
    n = (cphi * s[0] + sphi * w[0], cphi * s[1] + sphi * w[1])
    ux, uy = (u[0], u[1]) if from_a else (-u[0], -u[1])
    dx, dy = math.cos(bearing), math.sin(bearing)
    cu = ux * dy - uy * dx
    cn = n[0] * dy - n[1] * dx
    g = math.atan2(-cu, cn)  # solves cos g * cu + sin g * cn = 0 (mod pi)
    if g <= 0.0:
        g += math.pi
    # Of g and g - pi pick the one whose horizontal direction points along the bearing.
    if math.cos(g) * (ux * dx + uy * dy) + math.sin(g) * (n[0] * dx + n[1] * dy) < 0.0:
        g -= math.pi
    limit = math.pi - pair.alpha
    if not 0.0 < g < limit:
        return None
    return g if from_a else limit - g


def _clamp_beta(pair: _Pair, beta: float) -> float:
    return min(max(beta, _BETA_MARGIN), math.pi - pair.alpha - _BETA_MARGIN)


def _position(pair: _Pair, beta: float, phi: float) -> Vec:
    """toric_position with the pair's frame already built (the solver's inner loop)."""
    (u, s, w), a = pair.frame, pair.a
    d_a = pair.length * math.sin(pair.alpha + beta) / math.sin(pair.alpha)
    cb, sb = math.cos(beta), math.sin(beta)
    cphi, sphi = math.cos(phi), math.sin(phi)
    return (a[0] + d_a * (cb * u[0] + sb * (cphi * s[0] + sphi * w[0])),
            a[1] + d_a * (cb * u[1] + sb * (cphi * s[1] + sphi * w[1])),
            a[2] + d_a * (cb * u[2] + sb * (cphi * s[2] + sphi * w[2])))


def _exact(pair: _Pair, camera: Camera, beta: float, phi: float) -> tuple[Vec, Orientation]:
    c = _position(pair, beta, phi)
    wa = vec.unit(vec.sub(pair.a, c))
    wb = vec.unit(vec.sub(pair.b, c))
    cr, cf, cu = pair.camera_frame
    wr, wf, wu = two_target_frame(wa, wb, up_sign=cu[2])
    cols = [(wr[0] * cr[j] + wf[0] * cf[j] + wu[0] * cu[j],
             wr[1] * cr[j] + wf[1] * cf[j] + wu[1] * cu[j],
             wr[2] * cr[j] + wf[2] * cf[j] + wu[2] * cu[j]) for j in range(3)]
    return c, Orientation.from_basis(cols[0], cols[1], cols[2])


def _root(g: Callable[[float], float], x0: float, lo: float, hi: float) -> float | None:
    """A root of g nearest x0 in [lo, hi]: secant first, then a scanned bracket.

    |g| below 1e-12 counts as zero (g is a roll or a pitch gap in radians).
    """
    g0 = g(x0)
    if abs(g0) < 1e-12:
        return x0
    start = x0
    x1 = x0 + 1e-3
    g1 = g(x1)
    for _ in range(30):
        if abs(g1) < 1e-12:
            return x1
        if g1 == g0:
            break
        x2 = x1 - g1 * (x1 - x0) / (g1 - g0)
        if not lo <= x2 <= hi or abs(x2 - start) > 0.5:
            break
        x0, g0 = x1, g1
        x1, g1 = x2, g(x2)
        if abs(x1 - x0) < 1e-15:
            return x1
    x0 = start
    # Fallback: brackets on a grid, the one nearest x0, then bisection.
    n = 72
    xs = [lo + (hi - lo) * i / n for i in range(n + 1)]
    gs = [g(x) for x in xs]
    brackets = [(xs[i], xs[i + 1], gs[i], gs[i + 1]) for i in range(n)
                if gs[i] == 0.0 or gs[i] * gs[i + 1] < 0.0]
    if not brackets:
        return None
    lo_x, hi_x, lo_g, _ = min(brackets, key=lambda br: abs(0.5 * (br[0] + br[1]) - x0))
    for _ in range(80):
        mid = 0.5 * (lo_x + hi_x)
        gm = g(mid)
        if (gm < 0.0) == (lo_g < 0.0):
            lo_x, lo_g = mid, gm
        else:
            hi_x = mid
    return 0.5 * (lo_x + hi_x)


def _gauss_newton(res_jac: Callable[[float, float], tuple[list[float], list[tuple[float, float]]]],
                  x0: Sequence[float], iterations: int = 20) -> tuple[list[float], bool]:
    """Levenberg-Marquardt with an analytic Jacobian over two parameters.

    Fast when the residual is small (the usual case: one residual evaluation per
    iteration). Returns (x, converged); when it has not converged the caller finishes
    with the Newton fit :func:`_least_squares`, which copes with large residuals.
    """
    x, y = float(x0[0]), float(x0[1])
    r, jac = res_jac(x, y)
    cost = sum(v * v for v in r)
    lam = 1e-9
    for _ in range(iterations):
        a = b = d = gx = gy = 0.0
        for (j0, j1), v in zip(jac, r):
            a += j0 * j0
            b += j0 * j1
            d += j1 * j1
            gx += j0 * v
            gy += j1 * v
        accepted = False
        for _ in range(10):
            aa, dd = a * (1.0 + lam) + 1e-300, d * (1.0 + lam) + 1e-300
            det = aa * dd - b * b
            if det <= 0.0:
                lam = max(lam * 10.0, 1e-6)
                continue
            sx = (-gx * dd + gy * b) / det
            sy = (-gy * aa + gx * b) / det
            rn, jn = res_jac(x + sx, y + sy)
            cn = sum(v * v for v in rn)
            if cn <= cost:
                x, y, r, jac, accepted = x + sx, y + sy, rn, jn, True
                gain, cost = cost - cn, cn
                lam = max(lam * 0.1, 1e-12)
                break
            lam = max(lam * 10.0, 1e-6)
        if not accepted:
            return [x, y], False
        if max(abs(sx), abs(sy)) < 1e-10 or gain <= 1e-14 * cost + 1e-32:
            return [x, y], True
    return [x, y], False


def _rollfree_errors_jacobian(sx: float, sy: float, pair: _Pair, c: Vec, yaw: float, pitch: float,
                              dc: Vec | None) -> tuple[list[float], list[tuple[float, float]]]:
    """Screen errors and their derivatives for a roll-free camera.

    Columns: (d/dphi, d/dyaw) when ``dc`` = dC/dphi is given (the camera moves on the
    torus), else (d/dyaw, d/dpitch) at a fixed position. With g and R the forward and
    right components of the subject's offset in the horizontal plane, F the depth and U
    the up component: x = sx R/F, y = sy U/F; dg/dyaw = -R, dR/dyaw = g, dF/dyaw =
    -cos(p) R, dU/dyaw = sin(p) R, dF/dp = U, dU/dp = -F.
    """
    cy, syaw = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    r: list[float] = []
    jac: list[tuple[float, float]] = []
    for target, want in ((pair.a, pair.screen_a), (pair.b, pair.screen_b)):
        dx, dy, dz = target[0] - c[0], target[1] - c[1], target[2] - c[2]
        g = cy * dx + syaw * dy
        rr = syaw * dx - cy * dy
        f = cp * g + sp * dz
        if f <= 0.0:
            r += [10.0, 10.0]
            jac += [(0.0, 0.0), (0.0, 0.0)]
            continue
        u = -sp * g + cp * dz
        f2 = f * f
        r += [sx * rr / f - want[0], sy * u / f - want[1]]
        x_yaw = sx * (g * f + cp * rr * rr) / f2
        y_yaw = sy * rr * dz / f2
        if dc is None:
            jac += [(x_yaw, -sx * rr * u / f2), (y_yaw, -sy * (1.0 + u * u / f2))]
        else:
            g_phi = -(cy * dc[0] + syaw * dc[1])
            r_phi = -(syaw * dc[0] - cy * dc[1])
            z_phi = -dc[2]
            f_phi = cp * g_phi + sp * z_phi
            u_phi = -sp * g_phi + cp * z_phi
            jac += [(sx * (r_phi * f - rr * f_phi) / f2, x_yaw), (sy * (u_phi * f - u * f_phi) / f2, y_yaw)]
    return r, jac


def _least_squares(residuals: Callable[[Sequence[float]], list[float]], x0: Sequence[float],
                   iterations: int = 60) -> list[float]:
    """Minimise the sum of squared residuals over two parameters.

    Damped Newton on the cost with a finite-difference gradient and Hessian. Not
    Gauss-Newton: a residual that the spec forces can be large, and then the second
    derivatives of the residuals matter (Gauss-Newton crawls along the valley). Stops
    when a step no longer moves the parameters (1e-11), or when the predicted gain is
    below rounding. Written out for two parameters: it runs in every placement tick.
    """
    def cost(x0_: float, x1_: float) -> float:
        total = 0.0
        for v in residuals((x0_, x1_)):
            total += v * v
        return total

    x, y = float(x0[0]), float(x0[1])
    fx = cost(x, y)
    for _ in range(iterations):
        hx, hy = 1e-5 * max(1.0, abs(x)), 1e-5 * max(1.0, abs(y))
        fpx, fmx = cost(x + hx, y), cost(x - hx, y)
        fpy, fmy = cost(x, y + hy), cost(x, y - hy)
        fpp = cost(x + hx, y + hy)
        gx, gy = (fpx - fmx) / (2.0 * hx), (fpy - fmy) / (2.0 * hy)
        hxx = (fpx - 2.0 * fx + fmx) / (hx * hx)
        hyy = (fpy - 2.0 * fx + fmy) / (hy * hy)
        hxy = (fpp - fpx - fpy + fx) / (hx * hy)
        mu, moved = 0.0, False
        sx = sy = 0.0
        scale_h = max(1.0, abs(hxx), abs(hyy))
        for _ in range(16):
            a, d = hxx + mu, hyy + mu
            det = a * d - hxy * hxy
            if det > 0.0 and a > 0.0:
                sx = (-gx * d + gy * hxy) / det
                sy = (-gy * a + gx * hxy) / det
                slope = sx * gx + sy * gy
                if -slope <= 1e-15 * fx + 1e-30:
                    return [x, y]  # nothing left to gain: converged to rounding
                fn = cost(x + sx, y + sy)
                if fn < fx:
                    x, y, fx, moved = x + sx, y + sy, fn, True
                    break
            mu = max(10.0 * mu, 1e-6 * scale_h)
        if not moved or max(abs(sx), abs(sy)) < 1e-11:
            break
    return [x, y]


def _rollfree_errors(sx: float, sy: float, pair: _Pair, c: Vec, yaw: float, pitch: float) -> list[float]:
    """:func:`camera.project` of both subjects, inlined: the solvers call it thousands of
    times a second, and a roll-free basis needs only four trigonometric values."""
    cy, syaw = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    out = []
    for target, want in ((pair.a, pair.screen_a), (pair.b, pair.screen_b)):
        dx, dy, dz = target[0] - c[0], target[1] - c[1], target[2] - c[2]
        depth = cp * (cy * dx + syaw * dy) + sp * dz
        if depth <= 0.0:
            out += [10.0, 10.0]
            continue
        right = syaw * dx - cy * dy
        up = -sp * (cy * dx + syaw * dy) + cp * dz
        out += [sx * right / depth - want[0], sy * up / depth - want[1]]
    return out


def _choose_beta(spec: ShotSpec, pair: _Pair, camera: Camera, phi: float,
                 warnings: list[str]) -> float:
    """theta/2 from OTS, a profile, or the main subject's size (module docstring)."""
    main = spec.main
    main_is_a = pair.names[0] == main.name
    other = spec.subjects[1]

    if spec.over_shoulder is not None:
        shoulder_is_a = pair.names[0] == spec.over_shoulder
        betas = betas_for_distance(pair.length, pair.alpha, spec.shoulder_distance, to_a=shoulder_is_a)
        if betas:
            # Over the shoulder: the shoulder subject stands between the camera and the
            # other one, so the camera is the farther of the two from the other subject.
            def far_from_other(beta: float) -> float:
                return (distance_to_a(pair.length, pair.alpha, beta) if not shoulder_is_a
                        else pair.length * math.sin(beta) / math.sin(pair.alpha))
            inside = [b for b in betas if _clamp_beta(pair, b) == b]
            return _clamp_beta(pair, max(inside or betas, key=far_from_other))
        warnings.append(
            f"over-the-shoulder of {spec.over_shoulder!r} at {spec.shoulder_distance:.2f} m is "
            "not on this torus (the subjects are too close for these screen positions); "
            "camera at the torus' farthest point instead")
        return _clamp_beta(pair, 0.5 * math.pi - pair.alpha if shoulder_is_a else 0.5 * math.pi)

    for subject in (main, other):
        if subject.profile is None:
            continue
        is_a = pair.names[0] == subject.name
        heading = pair.headings[0] if is_a else pair.headings[1]
        beta = _vantage_beta(pair, phi, heading + subject.profile, from_a=is_a)
        if beta is not None:
            return _clamp_beta(pair, beta)
        label = subject.profile_label or f"{math.degrees(subject.profile):+.0f} deg"
        warnings.append(
            f"profile {label} of {subject.name!r} is not reachable with {pair.names[0]!r} "
            f"screen-left of {pair.names[1]!r}: the camera would cross the line between them; "
            "profile ignored")

    distance = sphere_distance(camera, spec.framed_height, main.screen)
    betas = betas_for_distance(pair.length, pair.alpha, distance, to_a=main_is_a)
    if not betas:
        warnings.append(
            f"{spec.size.value} of {main.name!r} needs the camera {distance:.2f} m away, but with "
            f"these screen positions the subjects {pair.length:.2f} m apart are framed from at most "
            f"{pair.length / math.sin(pair.alpha):.2f} m; framed wider instead")
        return _clamp_beta(pair, (0.5 * math.pi - pair.alpha) if main_is_a else 0.5 * math.pi)
    main_pos = pair.a if main_is_a else pair.b
    heading = pair.headings[0] if main_is_a else pair.headings[1]
    facing = (math.cos(heading), math.sin(heading), 0.0)

    def sees_face(beta: float) -> float:
        c = _position(pair, beta, phi)
        return vec.dot(vec.unit(vec.sub(c, main_pos)), facing)

    inside = [b for b in betas if _clamp_beta(pair, b) == b]
    beta = max(inside or betas, key=sees_face)
    clamped = _clamp_beta(pair, beta)
    if clamped != beta:
        warnings.append(
            f"{spec.size.value} of {main.name!r} needs the camera {distance:.3f} m away, at the very "
            "end of the torus where the subjects line up; framed wider instead")
    return clamped


def place_torus(spec: ShotSpec, subjects: Mapping[str, Pose], camera: Camera,
                hint: Placement | None = None) -> Placement:
    """The two-subject placement on the toric manifold; ``hint`` (last tick's) starts the
    solve where it was. A warm start can settle on another root than the cold solve
    (hypothesis found a gimbal case whose hinted phi led to a roll-free root with the
    subjects 0.8 screen units off): a hinted fit that is not exact is checked against
    the cold one, and the better is kept."""
    warm = _place_torus(spec, subjects, camera, hint)
    if hint is not None and warm.residual > RESIDUAL_WARNING:
        cold = _place_torus(spec, subjects, camera, None)
        if cold.residual < warm.residual:
            return cold
    return warm


def _place_torus(spec: ShotSpec, subjects: Mapping[str, Pose], camera: Camera,
                 hint: Placement | None = None) -> Placement:
    pair = _make_pair(spec, subjects, camera)
    if hint is not None and (hint.toric is None or hint.toric_pair != pair.names):
        hint = None
    mount = camera.mount
    warnings: list[str] = []
    phi_wanted = spec.elevation
    phi_limit = 0.5 * math.pi - 1e-3

    def roll_of(beta: float) -> Callable[[float], float]:
        return lambda phi: _exact(pair, camera, beta, phi)[1].roll

    beta = _choose_beta(spec, pair, camera, phi_wanted, warnings)
    # A fixed mount fits phi below, starting here (the last tick's phi when given a hint).
    # A gimbal with phi free takes the roll-free root nearest eye level; only a profile's
    # vantage makes theta depend on phi, so then alternate to a fixed point.
    phi = hint.toric.phi if hint is not None and mount.is_fixed else phi_wanted
    if not mount.is_fixed and not spec.elevation_given:
        vantage = spec.over_shoulder is None and any(s.profile is not None for s in spec.subjects)
        start = hint.toric.phi if hint is not None else phi_wanted
        for _ in range(6 if vantage else 1):
            root = _root(roll_of(beta), start, -phi_limit, phi_limit)
            new_phi = root if root is not None else phi_wanted
            new_beta = _choose_beta(spec, pair, camera, new_phi, []) if vantage else beta
            converged = abs(new_phi - phi) < 1e-13 and abs(new_beta - beta) < 1e-13
            phi, beta, start = new_phi, new_beta, new_phi
            if converged:
                break

    c, exact = _exact(pair, camera, beta, phi)
    if abs(exact.roll) <= 1e-12 and mount.allows(exact.pitch):
        orientation = Orientation(exact.yaw, exact.pitch, 0.0)
    elif not mount.is_fixed and spec.elevation_given:
        # The spec fixes the position: fit the roll-free (yaw, pitch) to the screen.
        sx, sy = camera.sx, camera.sy

        def res_yp(p: Sequence[float]) -> list[float]:
            return _rollfree_errors(sx, sy, pair, c, p[0], mount.clamp_pitch(p[1]))
        o0 = hint.orientation if hint is not None else exact

        def rj_yp(yaw_: float, pitch_: float):
            return _rollfree_errors_jacobian(sx, sy, pair, c, yaw_, mount.clamp_pitch(pitch_), None)
        (yaw, pitch), done = _gauss_newton(rj_yp, (o0.yaw, mount.clamp_pitch(o0.pitch)))
        if not done:
            yaw, pitch = _least_squares(res_yp, (yaw, mount.clamp_pitch(pitch)))
        orientation = Orientation(vec.wrap(yaw), mount.clamp_pitch(pitch), 0.0)
    else:
        # Pitch pinned (fixed mount, or a gimbal at its limit): fit (phi, yaw) on the torus.
        pitch = mount.clamp_pitch(exact.pitch)

        sx, sy = camera.sx, camera.sy
        # beta is fixed: the camera moves on one circle about the AB axis as phi turns.
        (u, side, w), a = pair.frame, pair.a
        d_a = pair.length * math.sin(pair.alpha + beta) / math.sin(pair.alpha)
        along, across = d_a * math.cos(beta), d_a * math.sin(beta)
        hub = (a[0] + along * u[0], a[1] + along * u[1], a[2] + along * u[2])
        rs = (across * side[0], across * side[1], across * side[2])
        rw = (across * w[0], across * w[1], across * w[2])

        def res_fy(p: Sequence[float]) -> list[float]:
            cf, sf = math.cos(p[0]), math.sin(p[0])
            cp = (hub[0] + cf * rs[0] + sf * rw[0], hub[1] + cf * rs[1] + sf * rw[1],
                  hub[2] + cf * rs[2] + sf * rw[2])
            return _rollfree_errors(sx, sy, pair, cp, p[1], pitch)
        yaw0 = hint.orientation.yaw if hint is not None else exact.yaw

        def rj_fy(phi_: float, yaw_: float):
            cf, sf = math.cos(phi_), math.sin(phi_)
            cp = (hub[0] + cf * rs[0] + sf * rw[0], hub[1] + cf * rs[1] + sf * rw[1],
                  hub[2] + cf * rs[2] + sf * rw[2])
            dc = (-sf * rs[0] + cf * rw[0], -sf * rs[1] + cf * rw[1], -sf * rs[2] + cf * rw[2])
            return _rollfree_errors_jacobian(sx, sy, pair, cp, yaw_, pitch, dc)
        (phi, yaw), done = _gauss_newton(rj_fy, (phi, yaw0))
        if not done:
            phi, yaw = _least_squares(res_fy, (phi, yaw))
        phi = max(-phi_limit, min(phi_limit, phi))
        c, exact = _exact(pair, camera, beta, phi)
        orientation = Orientation(vec.wrap(yaw), pitch, 0.0)

    # c lies on the torus by construction: its coordinates are the solver's own.
    coords = ToricCoords(pair.alpha, 2.0 * beta, phi)
    if spec.elevation_given and abs(coords.phi - spec.elevation) > math.radians(1.0):
        warnings.append(
            f"vertical angle {math.degrees(spec.elevation):.1f} deg cannot be kept with "
            f"this camera mount: the pair is framed from {math.degrees(coords.phi):.1f} deg")
    screen, depth = {}, {}
    residual = 0.0
    for name, target, want in ((pair.names[0], pair.a, pair.screen_a), (pair.names[1], pair.b, pair.screen_b)):
        x, y, d = project(camera, c, orientation, target)
        screen[name], depth[name] = (x, y), d
        residual = max(residual, math.hypot(x - want[0], y - want[1]))
    if residual > RESIDUAL_WARNING:
        warnings.append(
            f"no roll-free camera frames this spec exactly: subjects land up to {residual:.4f} "
            "screen units from their positions (the exact orientation would roll "
            f"{math.degrees(exact.roll):+.2f} deg)")
    main_depth = depth[spec.main.name]
    distances = {n: vec.norm(vec.sub(p, c)) for n, p in zip(pair.names, (pair.a, pair.b))}
    return Placement(
        position=c,
        orientation=orientation,
        exact_orientation=exact,
        screen=screen,
        depth=depth,
        residual=residual,
        framed_height=camera.framed_height(main_depth) if main_depth > 0 else math.inf,
        elevation=coords.phi,
        toric=coords,
        toric_pair=pair.names,
        warnings=tuple(warnings),
        distances=distances,
    )


# ---------------------------------------------------------------------------
# The inverse: from a camera pose back to the visual properties
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Framing:
    """The visual properties a camera pose realises (the start of every transition).

    ``screen`` per subject (normalized), ``profiles`` (rad) per subject (camera bearing
    from the subject relative to its heading), ``elevation`` (rad; sphere: seen from the
    main subject; torus: phi), ``framed_height`` (m) at the main subject, and the
    manifold coordinates.
    """

    subjects: tuple[str, ...]
    screen: Mapping[str, tuple[float, float]]
    profiles: Mapping[str, float]
    elevation: float
    framed_height: float
    sphere: SphereCoords | None = None
    toric: ToricCoords | None = None
    toric_pair: tuple[str, str] | None = None


def recover_framing(position: Vec, orientation: Orientation, subjects: Sequence[str],
                    poses: Mapping[str, Pose], camera: Camera) -> Framing:
    """Inverse placement: the framing seen from ``position`` with ``orientation``.

    For two subjects the torus pair is ordered by where they appear on screen (left
    first), as :func:`place_torus` orders them.
    """
    if not 1 <= len(subjects) <= 2:
        raise PlacementError(f"a framing has one or two subjects, not {len(subjects)}")
    screen, depth, profiles = {}, {}, {}
    for name in subjects:
        pose = poses[name]
        x, y, d = project(camera, position, orientation, eye_point(pose))
        screen[name], depth[name] = (x, y), d
        rel = vec.sub(position, eye_point(pose))
        profiles[name] = vec.wrap(math.atan2(rel[1], rel[0]) - pose.heading)
    main = subjects[0]
    height = camera.framed_height(depth[main]) if depth[main] > 0 else math.inf
    if len(subjects) == 1:
        pose = poses[main]
        coords = sphere_coords(eye_point(pose), pose.heading, position)
        return Framing(tuple(subjects), screen, profiles, coords.elevation, height, sphere=coords)
    n0, n1 = subjects
    left, right = (n0, n1) if screen[n0][0] <= screen[n1][0] else (n1, n0)
    coords = toric_coords(eye_point(poses[left]), eye_point(poses[right]), position)
    return Framing(tuple(subjects), screen, profiles, coords.phi, height, toric=coords,
                   toric_pair=(left, right))


def project_subjects(camera: Camera, placement: Placement, poses: Mapping[str, Pose]) -> dict[str, tuple[float, float, float]]:
    """Screen x, y and depth of every posed body through the placement's real camera."""
    return {name: project(camera, placement.position, placement.orientation, eye_point(p))
            for name, p in poses.items()}
