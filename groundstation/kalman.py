"""Small Kalman filters in plain floats: the predict and update of filterpy's
``KalmanFilter`` for 2- and 3-state models whose transition is upper triangular (chains
of integrators: constant velocity, constant acceleration, the tilt-lag and climb-rate
models of groundstation/control/models.py), each covariance kept as its upper triangle.

Why: the station runs these for every body of every mocap frame (the tracker,
groundstation/world.py), and three per drone per tick (the estimator) plus the aim's course
tracker (groundstation/control/feedback.py); numpy's and filterpy's per-call costs on 3x3
matrices were most of their time (issue 15). filterpy stays the reference: the tests run
its ``KalmanFilter`` beside these and ask for the same numbers to 1e-9
(tests/test_world_filter.py, tests/test_estimator_filter.py). The update is P - K S K',
which is filterpy's Joseph form for the optimal gain K.
"""

from __future__ import annotations

from typing import Sequence


def white_jerk_q(dt: float, q: float) -> tuple[float, float, float, float, float, float]:
    """The process noise of one axis of the constant-acceleration model over ``dt`` (s) for
    a white jerk of spectral density ``q`` (m^2/s^5): the upper triangle (00, 01, 02, 11, 12,
    22) of filterpy's ``Q_continuous_white_noise(dim=3)``, in closed form."""
    d2 = dt * dt
    d3 = d2 * dt
    return (q * d3 * d2 / 20.0, q * d2 * d2 / 8.0, q * d3 / 6.0, q * d3 / 3.0, q * d2 / 2.0, q * dt)


def constant_acceleration(dt: float) -> tuple[float, float, float, float, float, float]:
    """The upper triangle of F = [[1, dt, dt^2/2], [0, 1, dt], [0, 0, 1]]."""
    return 1.0, dt, 0.5 * dt * dt, 1.0, dt, 1.0


def upper_triangle(F, n: int, where: str) -> tuple[float, ...]:
    """The upper triangle of an upper-triangular n x n model matrix (row by row); the ZOH
    of these chains of integrators is one (expm keeps the zeros), checked here."""
    for i in range(n):
        for j in range(i):
            if abs(float(F[i][j])) > 1e-12:
                raise ValueError(f"{where}: not upper triangular at [{i}][{j}] ({float(F[i][j])!r})")
    return tuple(float(F[i][j]) for i in range(n) for j in range(i, n))


def predict3(P: tuple, f: tuple, Q: tuple) -> tuple:
    """F P F' + Q for a 3x3 upper-triangular F (f: f00 f01 f02 f11 f12 f22), P and Q
    symmetric (their upper triangles p00 p01 p02 p11 p12 p22)."""
    p00, p01, p02, p11, p12, p22 = P
    f00, f01, f02, f11, f12, f22 = f
    a00 = f00 * p00 + f01 * p01 + f02 * p02  # A = F P, rows by columns
    a01 = f00 * p01 + f01 * p11 + f02 * p12
    a02 = f00 * p02 + f01 * p12 + f02 * p22
    a11 = f11 * p11 + f12 * p12
    a12 = f11 * p12 + f12 * p22
    a22 = f22 * p22
    return (a00 * f00 + a01 * f01 + a02 * f02 + Q[0], a01 * f11 + a02 * f12 + Q[1], a02 * f22 + Q[2],
            a11 * f11 + a12 * f12 + Q[3], a12 * f22 + Q[4], a22 * f22 + Q[5])


def predict2(P: tuple, f: tuple, Q: tuple) -> tuple:
    """F P F' + Q for a 2x2 upper-triangular F (f00 f01 f11), P and Q symmetric (p00 p01 p11)."""
    p00, p01, p11 = P
    f00, f01, f11 = f
    a00, a01, a11 = f00 * p00 + f01 * p01, f00 * p01 + f01 * p11, f11 * p11
    return a00 * f00 + a01 * f01 + Q[0], a01 * f11 + Q[1], a11 * f11 + Q[2]


def update2(P: tuple, x: list[float], z: float, r: float) -> tuple:
    """The update of a 2-state ``x`` (in place; P symmetric, its upper triangle) by a
    measurement ``z`` of its first state with variance ``r``: K = P e0 / s, P - K s K'."""
    p00, p01, p11 = P
    s = p00 + r
    k0, k1 = p00 / s, p01 / s
    e = z - x[0]
    x[0] += k0 * e
    x[1] += k1 * e
    return p00 - k0 * p00, p01 - k0 * p01, p11 - k1 * p01


def update3(P: tuple, axes: Sequence[list[float]], zs: Sequence[Sequence[float]], R: Sequence[float]) -> tuple:
    """The update of every 3-state in ``axes`` (in place, sharing the symmetric P) by its
    measurements of state 0 (and of state 2 when R has two variances): K = P H' S^-1,
    x += K (z - H x), P - K S K'."""
    p00, p01, p02, p11, p12, p22 = P
    c0 = (p00, p01, p02)  # P H': the columns 0 (and 2) of P
    if len(R) == 1:
        s = p00 + R[0]
        k = (p00 / s, p01 / s, p02 / s)
        for x, z in zip(axes, zs):
            e = z[0] - x[0]
            x[0] += k[0] * e
            x[1] += k[1] * e
            x[2] += k[2] * e
        return (p00 - k[0] * p00, p01 - k[0] * p01, p02 - k[0] * p02, p11 - k[1] * p01, p12 - k[1] * p02,
                p22 - k[2] * p02)
    c2 = (p02, p12, p22)
    s00, s01, s11 = p00 + R[0], p02, p22 + R[1]
    det = s00 * s11 - s01 * s01
    i00, i01, i11 = s11 / det, -s01 / det, s00 / det
    k0 = [c0[i] * i00 + c2[i] * i01 for i in range(3)]
    k1 = [c0[i] * i01 + c2[i] * i11 for i in range(3)]
    for x, z in zip(axes, zs):
        e0, e2 = z[0] - x[0], z[1] - x[2]
        x[0] += k0[0] * e0 + k1[0] * e2
        x[1] += k0[1] * e0 + k1[1] * e2
        x[2] += k0[2] * e0 + k1[2] * e2

    def n(i: int, j: int) -> float:
        return k0[i] * c0[j] + k1[i] * c2[j]
    return (p00 - n(0, 0), p01 - n(0, 1), p02 - n(0, 2), p11 - n(1, 1), p12 - n(1, 2), p22 - n(2, 2))


def white_acceleration_q(T: float, var: float) -> tuple[float, float, float]:
    """filterpy's ``Q_discrete_white_noise(dim=2, dt=T, var=var)`` (upper triangle):
    [[T^4/4, T^3/2], [T^3/2, T^2]] var."""
    return 0.25 * T ** 4 * var, 0.5 * T ** 3 * var, T * T * var
