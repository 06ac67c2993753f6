"""The distance bound of a spatial operator and every test the kernels make on it, written once.

``[lo, hi]`` with open ends where ``lo_open`` / ``hi_open``; ``hi`` may be inf.  The kernels ask
the bound, never its fields: which lengths it admits, whether the empty route is admissible,
which hop counts it admits, the largest finite end (the distance cap), and whether the reach
needs walks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from strelc.lower.smooth import HALF

Array = Any


@dataclass(frozen=True)
class Bound:
    """A distance range: lo <= f <= hi (open ends when ``lo_open``/``hi_open``); hi may be inf."""

    lo: float
    hi: float
    lo_open: bool = False
    hi_open: bool = False

    def admits(self, d: Array) -> Array:
        """Mask of the lengths in the range (``d`` >= HALF means "no route" and is never admitted)."""
        ok = self.admits_lower(d)
        if self.finite:
            ok = ok & ((d < self.hi) if self.hi_open else (d <= self.hi))
            if self.hi < HALF:
                return ok  # d <= hi < HALF: "no route" is already refused
        return ok & (d < HALF)

    def admits_lower(self, d: Array) -> Array:
        """Mask of the lengths that pass the lower end (the upper end untested)."""
        return (d > self.lo) if self.lo_open else (d >= self.lo)

    @property
    def finite(self) -> bool:
        """Is the upper end finite?"""
        return not math.isinf(self.hi)

    @property
    def zero_ok(self) -> bool:
        """Is the empty route (length 0, i = 0) admissible?  (``f < 0`` admits nothing.)"""
        return self.lo == 0 and not self.lo_open and (self.hi > 0 or not self.hi_open)

    @property
    def cap(self) -> float:
        """The largest finite end (hi, else lo; at least 0): lengths above it are all alike to the bound."""
        return max(float(self.hi if self.finite else self.lo), 0.0)

    def hop_range(self) -> tuple[int, float]:
        """The integer hop counts k admitted: [kmin, kmax] (kmax may be inf)."""
        kmin = math.floor(self.lo) + 1 if self.lo_open else math.ceil(self.lo)
        if not self.finite:
            return max(kmin, 0), math.inf
        kmax = math.ceil(self.hi) - 1 if self.hi_open else math.floor(self.hi)
        return max(kmin, 0), kmax

    def needs_walks(self, hops: bool) -> bool:
        """Does the reach need walks, not shortest routes?  Hops with a lower end >= 1 hop (real
        weights with lo > 0 are refused: :func:`strelc.lower.definitions.check_reach`)."""
        return hops and self.hop_range()[0] >= 1

    def reach_scale(self, hops: bool) -> float:
        """d in d_norm = f(l, l*) / d for reach: the upper end (0, "no sigma_dist", when unbounded or
        0).  On hops, the midpoint between the largest admitted hop count and the next, kmax + 1/2:
        a target at the bound keeps a margin and equivalent bounds (``<= 2``, ``< 3``) score alike."""
        if not self.finite:
            return 0.0
        if hops and self.hi > 0:
            return max(self.hop_range()[1], 0) + 0.5
        return float(self.hi)

    def escape_scale(self, hops: bool) -> float:
        """d in d_norm = f(l, l*) / d for escape: the lower end (0: no sigma_dist).  On hops, the
        midpoint between the smallest admitted hop count and the one before, kmin - 1/2."""
        if hops and self.lo > 0:
            return self.hop_range()[0] - 0.5
        return float(self.lo)
