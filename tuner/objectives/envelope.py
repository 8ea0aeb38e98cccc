"""Response envelopes: piecewise-linear upper and lower bounds of a signal in time.

An envelope bounds one response of one scenario. Each side (``upper``, ``lower``) is
optional and is a polyline of points ``(time, value)``: times in s from the start of the
signal's metric window (the reference's move, or the scenario's start where the
reference does not move), values in the signal's unit (absolute, not relative to the
move). Times never decrease; a time given twice is a vertical step, and at that very
time the tighter of its values applies. Outside a side's time range that side bounds
nothing.

A side is read as pieces: every point on its own, and the segment between each pair
of consecutive points with increasing times. Its bound at time ``tau`` is the tightest
value over the pieces that cover ``tau`` (the least for ``upper``, the greatest for
``lower``), linear interpolation along a segment. The excess of a sample is
``max(y - upper(tau), lower(tau) - y)``: at most 0 inside the envelope, in units of
the signal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["Envelope", "Points"]

#: One side of an envelope: its ``(time, value)`` points (s, units of the signal).
Points = tuple[tuple[float, float], ...]

Array = NDArray[np.float64]


def _pieces(points: Points) -> list[tuple[float, float, float, float]]:
    """``(t0, t1, v0, v1)`` of every point (``t0 == t1``) and every rising segment."""
    out = [(t, t, v, v) for t, v in points]
    out += [(a[0], b[0], a[1], b[1]) for a, b in zip(points, points[1:]) if b[0] > a[0]]
    return out


def _side(points: Points, tau: Array, tighter: np.ufunc, absent: float) -> Array:
    """A side's bound at the times ``tau`` (``absent`` where no piece covers them)."""
    bound = np.full(tau.shape, absent)
    for t0, t1, v0, v1 in _pieces(points):
        covered = (tau >= t0) & (tau <= t1)
        value = v0 if t1 == t0 else v0 + (v1 - v0) * (tau - t0) / (t1 - t0)
        bound = np.where(covered, tighter(bound, value), bound)
    return bound


def _check(points: Points, side: str) -> None:
    """A side has at least two finite points, times that never decrease and a span."""
    if len(points) < 2:
        raise ValueError(f"{side}: expected at least two [time, value] points")
    if not np.all(np.isfinite(np.asarray(points, dtype=float))):
        raise ValueError(f"{side}: expected finite numbers")
    for i, (a, b) in enumerate(zip(points, points[1:]), start=1):
        if b[0] < a[0]:
            raise ValueError(f"{side}[{i}]: time {b[0]:g} s comes before {a[0]:g} s")
    if not points[-1][0] > points[0][0]:
        raise ValueError(f"{side}: the last time must come after the first")


@dataclass(frozen=True)
class Envelope:
    """Upper and lower bounds of one response, each a polyline in time (see the module).

    Attributes
    ----------
    upper, lower
        The sides' ``(time, value)`` points, s from the window's start and units of
        the signal; empty where that side is absent.
    size
        What the loss divides the excess by, units of the signal (positive): the
        signal's ``scale`` where the spec gives one, else the spread of its values
        (`for_signal`).

    Raises
    ------
    ValueError
        If neither side is given, a side has fewer than two points, a number that is
        not finite, a time before the one it follows or no span in time; if ``lower``
        exceeds ``upper`` where both apply; or if ``size`` is not positive.
    """

    upper: Points = ()
    lower: Points = ()
    size: float = 1.0

    def __post_init__(self) -> None:
        if not self.upper and not self.lower:
            raise ValueError("expected 'upper', 'lower' or both")
        for side in ("upper", "lower"):
            if getattr(self, side):
                _check(getattr(self, side), side)
        crossing = self.crossing()
        if crossing is not None:
            raise ValueError(f"lower is above upper at {crossing:g} s")
        if not (np.isfinite(self.size) and self.size > 0):
            raise ValueError(f"size must be positive, got {self.size:g}")

    @classmethod
    def for_signal(cls, upper: Points, lower: Points, scale: float | None) -> Envelope:
        """The envelope of a signal whose spec gives ``scale`` (signal units, or None):
        its ``size`` is ``scale``, else the largest minus the least value of its
        points, else the largest ``|value|``, else 1."""
        magnitude = max(abs(v) for _, v in upper + lower) if upper or lower else 0.0
        spread = cls._spread(upper + lower)
        size = scale if scale is not None else spread if spread > 0 else magnitude or 1.0
        return cls(tuple(upper), tuple(lower), size)

    @staticmethod
    def _spread(points: Points) -> float:
        """Largest minus least value of ``points``, units of the signal (0 if none)."""
        values = [v for _, v in points]
        return max(values) - min(values) if values else 0.0

    def limits(self, tau: Array) -> tuple[Array, Array]:
        """``(upper, lower)`` at the times ``tau`` (s from the window's start); ``inf``
        and ``-inf`` where a side bounds nothing."""
        tau = np.asarray(tau, dtype=np.float64)
        return (_side(self.upper, tau, np.minimum, np.inf),
                _side(self.lower, tau, np.maximum, -np.inf))

    def excess(self, tau: Array, y: Array) -> Array:
        """``(R, N)`` excess ``max(y - upper, lower - y)`` of each sample of ``y`` at
        ``tau``, units of the signal; ``-inf`` where no side bounds the sample."""
        upper, lower = self.limits(tau)
        return np.maximum(y - upper, lower - y)

    def crossing(self) -> float | None:
        """A time at which ``lower`` exceeds ``upper``, s (the earliest end of an overlap of
        two pieces where it does); None if it never does.

        Both sides are linear along each piece, so ``lower`` exceeds ``upper`` somewhere
        only if it does at an end of the overlap of a piece of each.
        """
        times = []
        for u0, u1, a0, a1 in _pieces(self.upper):
            for l0, l1, b0, b1 in _pieces(self.lower):
                start, stop = max(u0, l0), min(u1, l1)
                for t in (start, stop) if start <= stop else ():
                    up = a0 if u1 == u0 else a0 + (a1 - a0) * (t - u0) / (u1 - u0)
                    low = b0 if l1 == l0 else b0 + (b1 - b0) * (t - l0) / (l1 - l0)
                    if low > up:
                        times.append(t)
        return min(times) if times else None
