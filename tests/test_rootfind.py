"""Event location on one interval: Illinois false position and the Hermite-started Newton
that the gait design uses, on functions whose roots are known in closed form.

Tolerances: the roots to the requested time tolerance (1e-10), the Hermite start exact
for a cubic to 1e-12.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from gaitopt.core.rootfind import crossing_bracket, first_crossing, hermite_root, newton_crossing


def test_hermite_root_is_exact_for_a_cubic():
    p = lambda s: (s - 0.3) * (s + 1.0) * (s + 2.0)          # one root in [0, 1]
    dp = lambda s: 3 * s * s + 2 * (2.7) * s + (2 - 0.3 - 0.6)
    # the derivative by its expanded form: s³ + 2.7 s² + 1.1 s - 0.6
    assert dp(0.5) == pytest.approx((p(0.5 + 1e-6) - p(0.5 - 1e-6)) / 2e-6, rel=1e-8)
    assert hermite_root(p(0.0), dp(0.0), p(1.0), dp(1.0)) == pytest.approx(0.3, abs=1e-12)


def _problem(root: float, fail_after: float | None = None):
    """A state that is its own time, x(t) = t (None past ``fail_after``), an event function
    with a known root, g(x) = sin(3 (x - root)), and its rate."""
    state = lambda t: None if fail_after is not None and t > fail_after else np.array([t])
    g = lambda x: math.sin(3.0 * (float(x[0]) - root))
    rate = lambda x: 3.0 * math.cos(3.0 * (float(x[0]) - root))
    return state, g, rate


@pytest.mark.parametrize("root", [0.013, 0.5, 0.987])
def test_newton_crossing_finds_the_root_from_above(root):
    state, g, rate = _problem(root)
    calls = []
    counted = lambda t: calls.append(t) or state(t)
    h = newton_crossing(counted, g, rate, state(0.0), g(state(0.0)), 1.0, 1e-10)
    assert h is not None and 0 <= h - root <= 1e-10 and g(state(h)) >= 0
    assert len(calls) <= 6                                   # a few evaluations, not dozens
    assert first_crossing(lambda t: g(state(t)), 1.0, g(state(0.0)), 1e-10) == \
        pytest.approx(root, abs=1e-10)


def test_newton_crossing_where_the_interval_ends_in_a_failure():
    """Past a singular point the state cannot be computed (None): Newton starts from the
    interval's start and bisects away from the failures."""
    state, g, rate = _problem(0.4, fail_after=0.6)
    h = newton_crossing(state, g, rate, state(0.0), g(state(0.0)), 1.0, 1e-10)
    assert h is not None and 0 <= h - 0.4 <= 1e-10


def test_newton_crossing_stops_inside_a_monitor_band():
    """With g_tol > 0 a point counts once 0 <= g <= g_tol and the Newton step is below the
    time tolerance: the root itself, not any point of the band."""
    state, g, rate = _problem(0.25)
    h = newton_crossing(state, g, rate, state(0.0), g(state(0.0)), 1.0, 1e-10, g_tol=1e-3)
    assert 0 <= h - 0.25 <= 1e-10


def test_newton_crossing_declines_when_the_interval_has_no_crossing():
    state, g, rate = _problem(1.5)                           # root beyond the interval
    assert newton_crossing(state, g, rate, state(0.0), g(state(0.0)), 1.0, 1e-10) is None


@pytest.mark.parametrize("root", [1.013, 1.5, 1.987])
def test_crossing_bracket_closes_on_the_root_from_both_sides(root):
    """The bracket rule 3 uses (lo admissible, hi not): both ends end within the tolerance
    of the root, wherever it lies, and g keeps its signs at the ends."""
    g = lambda E: math.sin(3.0 * (E - root))
    lo, hi = crossing_bracket(g, 1.0, 2.0, g(1.0), 1e-6)
    assert g(lo) < 0 <= g(hi) and hi - lo <= 1e-6
    assert lo <= root <= hi


def test_crossing_bracket_bisects_where_g_cannot_be_evaluated():
    """None (no arc ending at an impasse ahead, for rule 3) counts as past the crossing."""
    root = 1.3
    g = lambda E: None if E > 1.6 else math.sin(3.0 * (E - root))
    lo, hi = crossing_bracket(g, 1.0, 2.0, g(1.0), 1e-8)
    assert lo <= root <= hi and hi - lo <= 1e-8
