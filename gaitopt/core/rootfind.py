"""Locating the first crossing of an event function inside one interval (used by the IDAS
gait design and the closed-loop simulation)."""
from __future__ import annotations

from typing import Callable

import numpy as np


def first_crossing(g: Callable[[float], float | None], h_hi: float, g_lo: float,
                   tol: float, g_tol: float = 0.0, max_iter: int = 200) -> float:
    """Smallest h in (0, h_hi] with g(h) >= 0, given g(0) = ``g_lo`` < 0 (the upper end of
    :func:`crossing_bracket` from 0)."""
    return crossing_bracket(g, 0.0, h_hi, g_lo, tol, g_tol, max_iter)[1]


def crossing_bracket(g: Callable[[float], float | None], lo: float, hi: float, g_lo: float,
                     tol: float, g_tol: float = 0.0,
                     max_iter: int = 200) -> tuple[float, float]:
    """A bracket (lo, hi) of the first crossing of g upwards in (lo, hi], given g(lo) =
    ``g_lo`` < 0: g(lo) < 0 <= g(hi) (or g(hi) cannot be evaluated).

    Illinois false position; ``g(h)`` may return None where it cannot be evaluated (an
    integrator that fails beyond an impasse), which counts as "past the crossing" and is
    bisected.  Stops when the bracket is shorter than ``tol`` or when 0 <= g <= ``g_tol``
    (``g_tol`` > 0).
    """
    g_hi = g(hi)
    side = 0
    for _ in range(max_iter):
        if hi - lo <= tol:
            break
        if g_hi is not None and g_hi > g_lo:
            mid = lo + (hi - lo) * (-g_lo) / (g_hi - g_lo)
            mid = min(max(mid, lo + 0.05 * (hi - lo)), hi - 0.05 * (hi - lo))
        else:
            mid = 0.5 * (lo + hi)
        g_mid = g(mid)
        if g_mid is None:
            hi, g_hi = mid, None
            continue
        if g_mid >= 0:
            hi, g_hi = mid, g_mid
            if g_tol > 0 and g_mid <= g_tol:
                break
            if side == 1:
                g_lo *= 0.5          # the same end kept twice: Illinois correction
            side = 1
        else:
            lo, g_lo = mid, g_mid
            if side == -1 and g_hi is not None:
                g_hi *= 0.5
            side = -1
    return lo, hi


def hermite_root(g0: float, d0: float, g1: float, d1: float) -> float:
    """The first root in [0, 1] of the cubic Hermite interpolant with values g0 < 0 <= g1
    and slopes d0, d1 (per unit interval) at 0 and 1; the secant root if it has none."""
    # p(s) = a s³ + b s² + d0 s + g0
    a = 2 * (g0 - g1) + d0 + d1
    b = 3 * (g1 - g0) - 2 * d0 - d1
    roots = np.roots([a, b, d0, g0]) if abs(a) + abs(b) > 0 else np.roots([d0, g0])
    real = sorted(r.real for r in roots if abs(r.imag) < 1e-12 and -1e-12 <= r.real <= 1 + 1e-12)
    return float(real[0]) if real else g0 / (g0 - g1)


def newton_crossing(state_at, g, rate, x0, g0: float, h_hi: float, tol: float,
                    g_tol: float = 0.0, max_iter: int = 12) -> float | None:
    """The first h in (0, h_hi] where g(state) crosses 0 upwards, by a cubic Hermite start
    (g and its rate at both ends) and Newton's method inside a kept bracket, to the root
    itself: the bracket shorter than ``tol``, or a Newton step below tol/2 from a point
    with 0 <= g <= ``g_tol``.  ``state_at(h)`` is the state at h (None where it cannot be
    computed: past a singular point), ``rate(x)`` dg/dt at a state; g(x0) = ``g0`` < 0.
    Returns None when it cannot say (the caller falls back to :func:`first_crossing`)."""
    r0 = rate(x0)
    x1 = state_at(h_hi)
    if x1 is None:                       # the interval ends past a singular point
        t = -g0 / r0 if r0 > 0 else 0.5 * h_hi
    else:
        g1 = g(x1)
        if not g1 >= 0:
            return None
        # aimed a quarter tolerance past the interpolant's root, so that an accurate start
        # closes from above at once
        t = hermite_root(g0, r0 * h_hi, g1, rate(x1) * h_hi) * h_hi + 0.25 * tol
    lo, hi = 0.0, h_hi
    for _ in range(max_iter):
        if not lo < t < hi:
            t = 0.5 * (lo + hi)          # Newton left the bracket: bisect
        xt = state_at(t)
        if xt is None:
            hi, t = t, 0.5 * (lo + t)
            continue
        gt = g(xt)
        step = -gt / rate(xt)
        if not np.isfinite(step):
            return None
        if gt >= 0:
            hi = t
            if abs(step) <= 0.5 * tol and (g_tol <= 0 or gt <= g_tol):
                return t                 # the root lies less than tol/2 below
        else:
            lo = t
        if hi - lo <= tol:
            return hi
        # from below, aim just past the root, so that the next point closes from above
        t = t + step + (0.25 * tol if gt < 0 else 0.0)
    return None
