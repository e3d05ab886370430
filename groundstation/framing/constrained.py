"""Constrained placement: the best composition a camera can hold from the space it may fly in.

The framing core (:mod:`.placement`) gives the exact placement of a shot: where the camera
frames the subjects exactly as the sentence asks. Where that position is not allowed (past
the geofence, inside an actor's safety radius and a walker's reserve, in the way a walker is
about to walk), clamping it to the nearest allowed point keeps the position and loses the
composition: a two-shot pushed against a wall lost one of its subjects (random scenes, issue
25). Instead this module searches the allowed space (:class:`Space`: a box minus balls) for
the position whose composition is nearest the asked one, the orientation solved at every
candidate position from the camera as mounted (:func:`aim`), in this order of importance:

1. every subject in the frame (``EDGE`` of the half-width, as mounted);
2. the subjects' screen positions;
3. the size (the main subject's distance, in log);
4. the direction the camera sees the main subject from (its profile and vertical angle).

The solver is a small purpose-built one, not scipy.optimize: the problem has three unknowns
and a dozen residuals, a constrained Levenberg-Marquardt step on them (forward-difference
Jacobian, the step's component into an active wall or ball removed, the result projected
back into the space) follows the last tick's answer in a few steps (at most 8): 0.2 ms for
one subject, 2.5-6 ms for a two-shot measured on a loaded machine (README), where one call
of scipy's SLSQP or trust-constr costs more than a millisecond in overhead alone and
handles the non-convex keep-out balls no better. Warm-started from the previous tick's position the answer moves continuously; a
cold start (a new shot, or a held shot whose subjects nothing near frames) searches the room
(:func:`search`: a ring of starts round the main subject at three distances, the best two
refined; 2.2 ms for one subject, 5.6 ms for a two-shot) and keeps the best.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from groundstation.framing import vec
from groundstation.framing.camera import Camera, Orientation, rollfree_aim
from groundstation.framing.vec import Vec

#: the subjects are held this far in from the frame's edge (a fraction of the half-width)
EDGE = 0.9
#: m: how far past ``reach`` the projection back out of a ball may leave an answer
REACH_SLACK = 0.05
#: residual weights: in frame first, then the screen positions, the size, the direction
W_FRAME = 20.0
W_SCREEN = 1.0
W_SIZE = 0.1  # per unit of log distance: 10 % of size weighs as 0.01 screen units
W_DIR = 0.05  # per radian: 30 degrees weigh as 0.026 screen units, as 30 % of size
#: an orbit round the main subject (a start that sees the pair in the other order): its
#: bearing and elevation are the move, they weigh most; the size follows
W_ORBIT_DIR = 1.0
W_ORBIT_SIZE = 0.1


@dataclass(frozen=True)
class Space:
    """Where a camera may be: the box ``lo``..``hi`` (m) minus the ``balls`` (centre m,
    radius m) round every actor (and anything else to keep clear of)."""

    lo: Vec
    hi: Vec
    balls: tuple[tuple[Vec, float], ...] = ()

    def allows(self, p: Vec, tol: float = 1e-9) -> bool:
        if not all(self.lo[i] - tol <= p[i] <= self.hi[i] + tol for i in range(3)):
            return False
        return all(math.dist(p, c) >= r - tol for c, r in self.balls)

    def inside(self, p: Vec) -> list[int]:
        """The balls ``p`` is inside (indices)."""
        return [k for k, (c, r) in enumerate(self.balls) if math.dist(p, c) < r - 1e-9]

    def clamp(self, p: Vec) -> Vec:
        return (min(self.hi[0], max(self.lo[0], p[0])), min(self.hi[1], max(self.lo[1], p[1])),
                min(self.hi[2], max(self.lo[2], p[2])))

    def project(self, p: Vec) -> Vec:
        """The allowed point nearest ``p`` (to a few millimetres where walls and balls
        meet): clamped into the box, then pushed out of every ball radially; where a wall
        stops the push, along the wall (the coordinates the wall fixed are kept). A few
        rounds, for balls that overlap; jammed (a corner), the nearest of a few hundred
        points on the balls in the way."""
        q = self.clamp(p)
        for _ in range(8):
            close = self.inside(q)
            if not close:
                return q
            for k in close:
                c, r = self.balls[k]
                q = self._push(q, c, r + 1e-6)
        if not self.inside(q):
            return q
        best = None
        for k in self.inside(q):
            c, r = self.balls[k]
            for u in _SPHERE:
                cand = (c[0] + u[0] * (r + 1e-6), c[1] + u[1] * (r + 1e-6), c[2] + u[2] * (r + 1e-6))
                if self.allows(cand, 0.0) and (best is None or math.dist(cand, p) < math.dist(best, p)):
                    best = cand
        return best if best is not None else q

    def _push(self, q: Vec, c: Vec, r: float) -> Vec:
        d = vec.sub(q, c)
        if vec.norm(d) < 1e-9:
            d = (1e-9, 0.0, 0.0)
        pushed = self.clamp(vec.add(c, vec.scale(d, r / vec.norm(d))))
        if math.dist(pushed, c) >= r - 1e-9:
            return pushed
        fixed = [i for i in range(3) if pushed[i] in (self.lo[i], self.hi[i])]
        free = [i for i in range(3) if i not in fixed]
        dd = list(vec.sub(pushed, c))
        left = r * r - sum(dd[i] ** 2 for i in fixed)
        norm_free = math.sqrt(sum(dd[i] ** 2 for i in free))
        if left > 0.0 and free:
            if norm_free < 1e-9:
                dd[free[0]], norm_free = 1e-9, 1e-9
            for i in free:
                dd[i] *= math.sqrt(left) / norm_free
        return self.clamp(vec.add(c, tuple(dd)))  # type: ignore[arg-type]

    def active(self, p: Vec, tol: float = 1e-3) -> list[tuple[Vec, int]]:
        """The walls and balls ``p`` is on: (inward normal, the ball's index or -1)."""
        out: list[tuple[Vec, int]] = []
        for i in range(3):
            if p[i] <= self.lo[i] + tol:
                out.append((tuple(1.0 if j == i else 0.0 for j in range(3)), -1))  # type: ignore[arg-type]
            elif p[i] >= self.hi[i] - tol:
                out.append((tuple(-1.0 if j == i else 0.0 for j in range(3)), -1))  # type: ignore[arg-type]
        for k, (c, r) in enumerate(self.balls):
            d = vec.sub(p, c)
            n = vec.norm(d)
            if n < r + tol and n > 1e-9:
                out.append((vec.scale(d, 1.0 / n), k))
        return out


def _fibonacci_sphere(n: int) -> tuple[Vec, ...]:
    golden = math.pi * (3.0 - math.sqrt(5.0))
    out = []
    for i in range(n):
        z = 1.0 - 2.0 * (i + 0.5) / n
        r = math.sqrt(1.0 - z * z)
        out.append((r * math.cos(golden * i), r * math.sin(golden * i), z))
    return tuple(out)


_SPHERE = _fibonacci_sphere(400)


@dataclass(frozen=True)
class Composition:
    """What the camera should see: the ``subjects`` (eye points, m; the main one first) at
    the ``screen`` positions (normalized), seen from where ``exact`` (m) is (the exact
    placement's position: the size is its distance to the main subject, the direction its
    bearing and elevation from it). ``orbit``: ``exact`` is an orbit's point round the main
    subject, whose direction is the move and weighs more than its distance."""

    subjects: tuple[Vec, ...]
    screen: tuple[tuple[float, float], ...]
    exact: Vec
    orbit: bool = False


@dataclass(frozen=True)
class Held:
    """A solved placement: ``position`` (m), ``orientation`` (the camera as mounted), the
    ``cost`` (sum of squared weighted residuals) and how far it is from the composition:
    ``in_frame`` (every subject within the frame), ``screen_error`` (the largest subject's
    distance from its screen position), ``size_ratio`` (distance over the asked distance:
    above 1 the shot is wider), ``turned_deg`` (the angle between the asked and the held
    direction from the main subject)."""

    position: Vec
    orientation: Orientation
    cost: float
    in_frame: bool
    screen_error: float
    size_ratio: float
    turned_deg: float
    iterations: int = 0
    #: the largest of the subjects' |x| and |y| on the screen (inf: one behind the camera)
    edge: float = math.inf


def aim(camera: Camera, position: Vec, points: Sequence[Vec], screens: Sequence[tuple[float, float]]) -> Orientation:
    """The roll-free orientation, as the camera is mounted, that puts the points' mean
    at their screens' mean from ``position`` (a fixed mount: its own pitch, the yaw only)."""
    n = len(points)
    target = (sum(p[0] for p in points) / n, sum(p[1] for p in points) / n, sum(p[2] for p in points) / n)
    screen = (sum(s[0] for s in screens) / n, sum(s[1] for s in screens) / n)
    mount = camera.mount
    a = None if mount.is_fixed else rollfree_aim(camera, position, target, screen)
    if a is None or not mount.allows(a[1]):
        wanted = a[1] if a is not None else (-0.5 * math.pi if target[2] < position[2] else 0.5 * math.pi)
        a = rollfree_aim(camera, position, target, screen, pitch=mount.clamp_pitch(wanted))
    assert a is not None
    return Orientation(a[0], a[1], 0.0)


def _residuals(camera: Camera, comp: Composition, p: Vec) -> tuple[list[float], Orientation]:
    o = aim(camera, p, comp.subjects, comp.screen)
    right, forward, up = o.basis()
    sx, sy = camera.sx, camera.sy
    out: list[float] = []
    for s, (tx, ty) in zip(comp.subjects, comp.screen):
        d = (s[0] - p[0], s[1] - p[1], s[2] - p[2])
        n = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) or 1e-9
        dr = d[0] * right[0] + d[1] * right[1] + d[2] * right[2]
        df = d[0] * forward[0] + d[1] * forward[1] + d[2] * forward[2]
        du = d[0] * up[0] + d[1] * up[1] + d[2] * up[2]
        # in the frame: sx |dr| <= EDGE df, continuous behind the camera too
        out.append(W_FRAME * max(0.0, sx * abs(dr) - EDGE * df) / n)
        out.append(W_FRAME * max(0.0, sy * abs(du) - EDGE * df) / n)
        depth = max(df, 0.1 * n)
        out.append(W_SCREEN * (sx * dr / depth - tx))
        out.append(W_SCREEN * (sy * du / depth - ty))
    m = comp.subjects[0]
    want = (comp.exact[0] - m[0], comp.exact[1] - m[1], comp.exact[2] - m[2])
    got = (p[0] - m[0], p[1] - m[1], p[2] - m[2])
    wn, gn = vec.norm(want) or 1e-9, vec.norm(got) or 1e-9
    w_size, w_dir = (W_ORBIT_SIZE, W_ORBIT_DIR) if comp.orbit else (W_SIZE, W_DIR)
    out.append(w_size * math.log(gn / wn))
    for i in range(3):
        out.append(w_dir * (got[i] / gn - want[i] / wn))
    return out, o


def _cost(r: Sequence[float]) -> float:
    return sum(x * x for x in r)


def held(camera: Camera, comp: Composition, p: Vec, iterations: int = 0) -> Held:
    """How a camera at ``p``, aimed by :func:`aim`, holds the composition."""
    r, o = _residuals(camera, comp, p)
    right, forward, up = o.basis()
    inside, worst, edge = True, 0.0, 0.0
    for s, (tx, ty) in zip(comp.subjects, comp.screen):
        d = vec.sub(s, p)
        df = vec.dot(d, forward)
        if df <= 0.0:
            inside, worst, edge = False, math.inf, math.inf
            continue
        x, y = camera.sx * vec.dot(d, right) / df, camera.sy * vec.dot(d, up) / df
        inside = inside and abs(x) <= 1.0 and abs(y) <= 1.0
        worst = max(worst, math.hypot(x - tx, y - ty))
        edge = max(edge, abs(x), abs(y))
    m = comp.subjects[0]
    want, got = vec.sub(comp.exact, m), vec.sub(p, m)
    wn, gn = vec.norm(want) or 1e-9, vec.norm(got) or 1e-9
    cos = max(-1.0, min(1.0, vec.dot(want, got) / (wn * gn)))
    return Held(p, o, _cost(r), inside, worst, gn / wn, math.degrees(math.acos(cos)), iterations, edge)


def _solve(a: list[list[float]], b: list[float]) -> list[float] | None:
    """x with a x = b for a small square ``a`` (Gaussian elimination, partial pivoting);
    None when singular."""
    n = len(b)
    m = [row[:] + [b[i]] for i, row in enumerate(a)]
    for c in range(n):
        k = max(range(c, n), key=lambda r: abs(m[r][c]))
        if abs(m[k][c]) < 1e-15:
            return None
        m[c], m[k] = m[k], m[c]
        for r in range(c + 1, n):
            f = m[r][c] / m[c][c]
            for j in range(c, n + 1):
                m[r][j] -= f * m[c][j]
    x = [0.0] * n
    for c in range(n - 1, -1, -1):
        x[c] = (m[c][n] - sum(m[c][j] * x[j] for j in range(c + 1, n))) / m[c][c]
    return x


def _complement(normals: list[Vec]) -> list[Vec]:
    """An orthonormal basis of the directions perpendicular to every one of ``normals``."""
    if not normals:
        return [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)]
    n0 = normals[0]
    if len(normals) >= 2:
        c = vec.cross(n0, normals[1])
        if vec.norm(c) > 1e-6:
            if len(normals) >= 3:
                return []
            return [vec.unit(c)]
    helper = (1.0, 0.0, 0.0) if abs(n0[0]) < 0.9 else (0.0, 1.0, 0.0)
    t1 = vec.unit(vec.cross(n0, helper))
    return [t1, vec.cross(n0, t1)]


def _step(jtj: list[list[float]], jtr: list[float], lam: float,
          active: list[tuple[Vec, int]]) -> tuple[list[float], list[int]]:
    """The damped Gauss-Newton step, in the subspace that leaves every active wall and ball
    it would run into (an active set grown one constraint at a time), and the balls it
    slides along (their indices)."""
    working: list[Vec] = []
    along: list[int] = []
    scale = (jtj[0][0] + jtj[1][1] + jtj[2][2]) / 3.0 + 1e-9
    step = [0.0, 0.0, 0.0]
    for _ in range(4):
        basis = _complement(working)
        if not basis:
            return [0.0, 0.0, 0.0], along
        k = len(basis)
        h = [[sum(basis[i][a] * jtj[a][b] * basis[j][b] for a in range(3) for b in range(3))
              + (lam * scale if i == j else 0.0) for j in range(k)] for i in range(k)]
        g = [-sum(basis[i][a] * jtr[a] for a in range(3)) for i in range(k)]
        x = _solve(h, g)
        if x is None:
            return [0.0, 0.0, 0.0], along
        step = [sum(x[i] * basis[i][c] for i in range(k)) for c in range(3)]
        into = [(step[0] * n[0] + step[1] * n[1] + step[2] * n[2], n, b) for n, b in active if n not in working]
        into = [t for t in into if t[0] < -1e-12]
        if not into:
            return step, along
        _, n, b = min(into, key=lambda t: t[0])
        working.append(n)
        if b >= 0:
            along.append(b)
    return step, along


def refine(camera: Camera, comp: Composition, space: Space, start: Vec, iterations: int = 8,
           max_step: float = 0.5, reach: float | None = None, centre: Vec | None = None,
           travel: float | None = None, ease_back: bool = False) -> Held:
    """Constrained Levenberg-Marquardt from ``start`` (projected into ``space``): the
    local best placement (module docstring), within ``reach`` (m) of ``centre`` (default
    the start) and ``travel`` (m) of where it starts. A start beyond the reach is put back
    into it at once, or with ``ease_back`` at most ``travel`` a call (a held goal that
    followed its subjects beyond the reach never jumps back)."""
    origin = space.project(centre if centre is not None else start)
    p = space.project(start)
    held_at = p
    if reach is not None and math.dist(p, origin) > reach:
        q = space.project(vec.add(origin, vec.scale(vec.sub(p, origin), reach / math.dist(p, origin))))
        if ease_back and travel is not None and math.dist(q, p) > travel:  # a tick's move at a time
            q = space.project(vec.add(p, vec.scale(vec.sub(q, p), travel / math.dist(q, p))))
        p = q
    first = held_at if ease_back else p
    r, _ = _residuals(camera, comp, p)
    cost = _cost(r)
    lam = 1e-3
    h = 1e-5
    done = 0
    for it in range(iterations):
        done = it + 1
        cols = []
        for i in range(3):
            q = list(p)
            q[i] += h
            rq, _ = _residuals(camera, comp, (q[0], q[1], q[2]))
            cols.append([(a - b) / h for a, b in zip(rq, r)])
        jtj = [[sum(x * y for x, y in zip(cols[i], cols[j])) for j in range(3)] for i in range(3)]
        jtr = [sum(x * y for x, y in zip(cols[i], r)) for i in range(3)]
        active = space.active(p)
        improved, moved = False, 0.0
        for _ in range(8):
            step, along = _step(jtj, jtr, lam, active)
            length = math.sqrt(sum(x * x for x in step))
            if length < 1e-9:
                break
            if length > max_step:
                step = [x * max_step / length for x in step]
            q = (p[0] + step[0], p[1] + step[1], p[2] + step[2])
            for b in along:  # slide along the ball: back onto its surface
                c, rb = space.balls[b]
                d = vec.sub(q, c)
                q = vec.add(c, vec.scale(d, (rb + 1e-6) / (vec.norm(d) or 1e-9)))
            if reach is not None and math.dist(q, origin) > reach:  # the trust region
                q = vec.add(origin, vec.scale(vec.sub(q, origin), reach / math.dist(q, origin)))
            if travel is not None and math.dist(q, first) > travel:  # a tick's move
                q = vec.add(first, vec.scale(vec.sub(q, first), travel / math.dist(q, first)))
            q = space.project(q)
            slack = reach + REACH_SLACK if reach is not None else math.inf
            if math.dist(q, origin) > slack >= math.dist(p, origin):
                lam *= 10.0  # projected back out of a ball beyond the reach: a shorter step
                continue
            rq, _ = _residuals(camera, comp, q)
            cq = _cost(rq)
            if cq < cost:
                moved = math.dist(p, q)
                p, r, cost = q, rq, cq
                lam = max(1e-7, lam * 0.3)
                improved = True
                break
            lam *= 10.0
        if not improved or moved < 1e-5:
            break
    return held(camera, comp, p, done)


def _ring(comp: Composition, space: Space, scales: Sequence[float] = (1.0,)) -> list[Vec]:
    """Cold starts: the exact placement and the same distance round the main subject every
    45 degrees of bearing, level and raised, each projected into the space; with
    ``scales``, at those multiples of the distance too (a wider shot from where there is
    room)."""
    m = comp.subjects[0]
    d = vec.sub(comp.exact, m)
    horizontal = math.hypot(d[0], d[1])
    bearing = math.atan2(d[1], d[0]) if horizontal > 1e-9 else 0.0
    dist = vec.norm(d)
    out = [space.project(comp.exact)]
    for f in scales:
        for k in range(0 if f != 1.0 else 1, 8):
            b = bearing + k * math.pi / 4.0
            out.append(space.project((m[0] + f * horizontal * math.cos(b), m[1] + f * horizontal * math.sin(b),
                                      m[2] + f * (comp.exact[2] - m[2]))))
        for k in range(0, 8, 2):
            b = bearing + k * math.pi / 4.0
            h = f * dist * math.cos(math.radians(35.0))
            out.append(space.project((m[0] + h * math.cos(b), m[1] + h * math.sin(b),
                                      m[2] + f * dist * math.sin(math.radians(35.0)))))
    return out


#: the room's search (:func:`search`): cold starts at these multiples of the exact distance
SEARCH_SCALES = (1.0, 1.5, 2.2)


def search(camera: Camera, comp: Composition, space: Space, keep: int = 2) -> Held:
    """The best placement of the whole room, whatever the start: a ring of cold starts
    (:func:`_ring`, at ``SEARCH_SCALES`` of the distance) ranked by cost, the ``keep``
    best refined."""
    starts = sorted(_ring(comp, space, SEARCH_SCALES), key=lambda s: _cost(_residuals(camera, comp, s)[0]))
    tries = [refine(camera, comp, space, s) for s in starts[:keep]]
    return min(tries, key=lambda x: x.cost)


def solve(camera: Camera, comp: Composition, space: Space, start: Vec | None = None,
          reach: float | None = None, warm: Vec | None = None, travel: float | None = None,
          room: bool = True, free: bool = True) -> Held:
    """The best placement for ``comp`` in ``space``: the exact one when allowed, else the
    constrained optimum within ``reach`` (m) of ``start`` (the exact placement projected
    into the space: the answer follows it continuously, as a clamp would, and holds the
    best composition round it instead of the clamp's), searched from ``warm`` (the last
    tick's answer: of two near-equal placements within reach, the one held stays; and at
    most ``travel`` m from it: no jumps) or, without a start, the room's best
    (:func:`search`).

    The subjects in the frame come first, before the reach: where nothing within reach
    holds every subject in the frame (the exact placement past a wall with another
    actor's radius beside it: random:17's camera was held against the wall looking at
    nothing for 25 s), the answer followed from ``warm`` without the reach is kept when it
    does better, and with ``room`` the room's best (:func:`search`) is taken when it holds
    them well inside the frame (``EDGE``) and costs less than half: the goal jumps only to
    bring lost subjects back, and is followed continuously from there. The navigator flies
    the drone to a goal that jumps at its own speed, round the actors. ``room`` false (a
    tick between two searches) never jumps; ``free`` false (a transition's goals, which
    follow the transition's path: a goal held 3 m from it jumped back when the path came
    out of the walls, paper-3) never leaves the reach."""
    if space.allows(comp.exact):
        return held(camera, comp, comp.exact)
    if start is None:
        return search(camera, comp, space)
    away = (free and warm is not None and reach is not None
            and math.dist(space.project(warm), space.project(start)) > reach)
    if away:
        # held outside the reach (a search's answer): followed from there while it frames
        # the subjects, never pulled back across the room to the reach in one tick
        assert warm is not None
        best = refine(camera, comp, space, warm, travel=travel)
        if best.in_frame:
            return best
        local = refine(camera, comp, space, warm, reach=reach, centre=start, travel=travel, ease_back=True)
        best = local if local.cost < best.cost else best
    else:
        best = refine(camera, comp, space, warm if warm is not None else start, reach=reach, centre=start,
                      travel=travel if warm is not None else None, ease_back=free)
        if best.in_frame or reach is None:
            return best
        if free and warm is not None:
            followed = refine(camera, comp, space, warm, travel=travel)
            best = followed if followed.cost < best.cost else best
    if best.in_frame or not room:
        return best
    found = search(camera, comp, space)
    return found if found.edge <= EDGE and found.cost < 0.5 * best.cost else best
