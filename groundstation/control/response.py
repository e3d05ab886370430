"""How the drone really answers a tilt command: the plant's response map, learned online.

Both the controller and the supervisor's brake turn a wanted world acceleration into a tilt
about the yaw they send, trusting that the autopilot produces that acceleration. A plant
that does not (a mirrored heading, a yaw estimate off by a large angle, swapped axes) makes
every correction push the wrong way, the brake included. :class:`ResponseMap` fits, by
exponentially weighted least squares, the 2x2 matrix M with a_measured ~ M u_commanded:
u the commanded world tilt acceleration (m/s^2) ``delay`` s earlier (the autopilot's tilt
lag), a the tilt acceleration the mocap attitude shows now. A healthy plant gives
M ~ k I; a mirrored one M ~ diag(1, -1). Only once both axes were excited enough is M
trusted (:meth:`ResponseMap.inverse`), so a drone hovering quietly keeps M = I.
Pure arithmetic over small state; time enters only as the sample period.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass


@dataclass(frozen=True)
class ResponseFit:
    """The fitted map ``m`` (row-major 2x2), the excitation (the smaller eigenvalue of the
    weighted mean of u u', (m/s^2)^2), and the fit's residual RMS (m/s^2)."""

    m: tuple[float, float, float, float]
    excitation: float
    residual: float

    @property
    def det(self) -> float:
        a, b, c, d = self.m
        return a * d - b * c

    @property
    def rotation(self) -> float:
        """The rotation (rad) of M's rotation part (mirror removed): how far a healthy-
        looking plant turns the acceleration from where it was asked."""
        a, b, c, d = self.m
        if self.det < 0.0:
            a, b = a, -b  # right-multiply by diag(1, -1)
            c, d = c, -d
        return math.atan2(c - b, a + d)


class ResponseMap:
    """Online fit of a_measured = M u_commanded (see the module docstring).

    ``delay`` (s) the lag to pair a command with its effect; ``window`` (s) the forgetting
    time constant; ``dt`` (s) the sample period; ``min_excitation`` ((m/s^2)^2) the smaller
    eigenvalue of the mean u u' below which M is not trusted; ``min_det`` the |det M| below
    which the full map says nothing of the plant's sense (a healthy one has det ~ k^2 ~ 1,
    a mirrored one ~ -1; near zero is a lag or one weak axis); ``persist`` (s) how long the
    evidence must hold before :meth:`fault` says so; ``min_gain``, ``max_rotation`` and
    ``max_reversal`` (rad) what counts as evidence (:meth:`_evidence`)."""

    def __init__(self, dt: float, delay: float, window: float = 1.0, min_excitation: float = 0.25,
                 min_det: float = 0.25, persist: float = 0.1, min_gain: float = 0.6,
                 max_rotation: float = math.radians(60.0), max_reversal: float = math.radians(120.0)) -> None:
        self.dt = dt
        self.min_det = min_det  # |det M| below this is no evidence of a mirror or a turn
        self.persist_ticks = max(1, int(round(persist / dt)))
        self.min_gain, self.max_rotation, self.max_reversal = min_gain, max_rotation, max_reversal
        self._fault_ticks = 0
        self._latched: str | None = None
        self._correction: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 1.0)
        self.lag = max(0, int(round(delay / dt)))
        self.forget = math.exp(-dt / window)
        self.min_excitation = min_excitation
        self._u: deque[tuple[float, float]] = deque(maxlen=self.lag + 1)
        self._w = 0.0
        self._uu = [0.0, 0.0, 0.0]  # sum u u': xx, xy, yy
        self._au = [0.0, 0.0, 0.0, 0.0]  # sum a u': ax ux, ax uy, ay ux, ay uy
        self._aa = 0.0

    def update(self, commanded: tuple[float, float], measured: tuple[float, float] | None) -> None:
        """One tick: the world tilt acceleration commanded now (m/s^2), and the one measured
        now (None: no fresh pose; the command is still remembered)."""
        self._u.append(commanded)
        if measured is None or len(self._u) <= self.lag:
            return
        ux, uy = self._u[0]
        ax, ay = measured
        if not all(math.isfinite(v) for v in (ux, uy, ax, ay)):
            return
        f = self.forget
        self._w = f * self._w + 1.0
        uu, au = self._uu, self._au
        uu[0], uu[1], uu[2] = f * uu[0] + ux * ux, f * uu[1] + ux * uy, f * uu[2] + uy * uy
        au[0], au[1] = f * au[0] + ax * ux, f * au[1] + ax * uy
        au[2], au[3] = f * au[2] + ay * ux, f * au[3] + ay * uy
        self._aa = f * self._aa + ax * ax + ay * ay
        if self._latched is None:
            evidence = self._evidence()
            self._fault_ticks = self._fault_ticks + 1 if evidence is not None else 0
            if evidence is not None and self._fault_ticks >= self.persist_ticks:
                self._latched, self._correction = evidence, self._correction_now()

    def fit(self) -> ResponseFit | None:
        """The present fit, or None before any sample."""
        if self._w <= 0.0:
            return None
        w = self._w
        xx, xy, yy = (v / w for v in self._uu)
        tr, det = xx + yy, xx * yy - xy * xy
        excitation = tr / 2.0 - math.sqrt(max(0.0, tr * tr / 4.0 - det))
        if det <= 1e-12:
            return ResponseFit((1.0, 0.0, 0.0, 1.0), excitation, math.inf)
        ix, ixy, iy = yy / det, -xy / det, xx / det  # (mean u u')^-1
        a0, a1, a2, a3 = (v / w for v in self._au)
        m = (a0 * ix + a1 * ixy, a0 * ixy + a1 * iy, a2 * ix + a3 * ixy, a2 * ixy + a3 * iy)
        # residual: mean |a|^2 - trace(M mean(u a')) for the least-squares M
        explained = m[0] * a0 + m[1] * a1 + m[2] * a2 + m[3] * a3
        residual = math.sqrt(max(0.0, self._aa / w - explained))
        return ResponseFit(m, excitation, residual)

    def trusted(self) -> ResponseFit | None:
        """The fit once both axes were excited enough, else None."""
        fit = self.fit()
        if fit is None or fit.excitation < self.min_excitation:
            return None
        return fit

    def directional(self) -> tuple[tuple[float, float], tuple[float, float]] | None:
        """When the commands went mostly one way (a drone flying off in one direction):
        (d, r), d the unit direction most commanded and r the measured acceleration per
        unit of command along it (the regression of a on u.d, determined even when the
        other axis never moved), once that direction was excited enough; else None."""
        if self._w <= 0.0:
            return None
        w = self._w
        xx, xy, yy = (v / w for v in self._uu)
        tr, det = xx + yy, xx * yy - xy * xy
        big = tr / 2.0 + math.sqrt(max(0.0, tr * tr / 4.0 - det))
        if big < self.min_excitation:
            return None
        if abs(xy) > 1e-12:
            d = (big - yy, xy)
        else:
            d = (1.0, 0.0) if xx >= yy else (0.0, 1.0)
        n = math.hypot(*d)
        d = (d[0] / n, d[1] / n)
        a0, a1, a2, a3 = (v / w for v in self._au)  # mean a u'
        r = ((a0 * d[0] + a1 * d[1]) / big, (a2 * d[0] + a3 * d[1]) / big)
        return d, r

    def inverse(self, wanted: tuple[float, float]) -> tuple[float, float]:
        """The command (m/s^2, world) that gives the ``wanted`` acceleration on this plant.
        Only the direction is corrected, and only once the plant is at fault (:meth:`fault`:
        mirrored or turned), by the correction taken when it was found: the trusted map's
        inverse scaled to unit gain, or with only one direction excited, that direction
        reversed. A healthy plant gets ``wanted`` itself: the model's gain is the model's
        business, and a brake amplified by a lagging fit would ring."""
        if self._latched is None:
            return wanted
        a, b, c, d = self._correction
        return (a * wanted[0] + b * wanted[1], c * wanted[0] + d * wanted[1])

    def _correction_now(self) -> tuple[float, float, float, float]:
        """The 2x2 correction (row-major) :meth:`inverse` applies, from the present evidence."""
        fit = self.trusted()
        if fit is not None and abs(fit.det) >= 0.05:
            a, b, c, d = fit.m
            det = fit.det
            k = math.sqrt(abs(det)) / det
            return (k * d, -k * b, -k * c, k * a)
        one = self.directional()
        if one is None:
            return (1.0, 0.0, 0.0, 1.0)
        (dx, dy), r = one
        if r[0] * dx + r[1] * dy >= 0.0:
            return (1.0, 0.0, 0.0, 1.0)
        # reflect the component along d: I - 2 d d'
        return (1.0 - 2.0 * dx * dx, -2.0 * dx * dy, -2.0 * dx * dy, 1.0 - 2.0 * dy * dy)

    def fault(self) -> str | None:
        """Why the plant does not answer as the model says, once that has held for
        ``persist`` s of updates (a lag the pairing does not match can fake one for a tick
        or two), or None. Latched: a plant found wrong in flight stays wrong (the runtime
        starts a fresh map at each take-off), and so does the correction :meth:`inverse`
        took from the evidence then, whatever the braking does to the fit afterwards."""
        return self._latched

    def _evidence(self) -> str | None:
        """This tick's evidence of a wrong plant (see :meth:`fault`): the trusted map
        mirrored or turned more than ``max_rotation``; or, with one direction excited, the
        drone accelerating against it (more than ``max_reversal`` off) at a gain of at
        least ``min_gain`` (a healthy plant answers at ~k ~ 1; a weak answer is a lag)."""
        fit = self.trusted()
        if fit is None:
            one = self.directional()
            if one is None:
                return None
            d, r = one
            turned = math.atan2(d[0] * r[1] - d[1] * r[0], d[0] * r[0] + d[1] * r[1])
            if math.hypot(*r) >= self.min_gain and abs(turned) > self.max_reversal:
                return (f"the drone accelerates {math.degrees(turned):.0f} deg from where it is asked "
                        f"(gain {math.hypot(*r):.2f} along the commanded direction)")
            return None
        max_rotation = self.max_rotation
        if abs(fit.det) < self.min_det:
            return None  # near singular: a lag or a weak axis, not a turned or mirrored plant
        if fit.det < 0.0:
            return (f"the drone answers tilt commands mirrored (response map det {fit.det:.2f}: "
                    f"its heading sense is flipped)")
        if abs(fit.rotation) > max_rotation:
            return (f"the drone accelerates {math.degrees(fit.rotation):.0f} deg from where it is asked "
                    f"(its yaw is not the one sent)")
        return None
