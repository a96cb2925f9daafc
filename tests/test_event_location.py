"""Events found between the outputs of one IDAS run (the fast design) and the start-energy
search on forked processes (its scan and its refinement rounds).

Tolerances: the located impasse against the same crossing located by Newton's method on
IDAS runs at rtol = atol = 1e-13 (the reference): time 2e-9 s, state 1e-6 (measured:
2.3e-10 s and 4e-8; the IDAS runs themselves are good to rtol = 1e-10 over the step, so
the states differ at the 1e-8 level); the fast and the previous implementation: the same
shots, injection times to 1e-7 s and energies to 1e-6 (relative), the last one excepted
where the previous implementation misses an impasse between its outputs.
"""
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gaitopt.app.spec import load_problem
from gaitopt.design.dae import GaitDesigner
from gaitopt.design.start_energy import (REFINE_ROUNDS, REPEATABILITY_TIE, default_workers,
                                         design_gait, preferred, refinement_points)
from gaitopt.model.biped import BipedModel

PROBLEMS = Path(__file__).resolve().parent.parent / "problems"


@pytest.fixture(scope="module")
def case4():
    spec = load_problem(PROBLEMS / "thesis-case4.toml")
    model = BipedModel(spec.params)
    designer = GaitDesigner(model, spec.design, spec.integrator)
    gait = designer.design(np.array(spec.initial.q), None, spec.injection)
    return spec, model, designer, gait


def _before_impasse(gait, k: int) -> tuple[np.ndarray, float]:
    """The last sample at least 2 ms before the k-th injection (at an impasse), and the
    time from it to the injection."""
    t = gait.injections[k].t
    i = int(np.nonzero(gait.t <= t - 0.002)[0][-1])
    return np.r_[gait.q[i], gait.dq[i]], t - gait.t[i]


@pytest.mark.parametrize("k", [1, 5, 10])
def test_an_impasse_between_outputs_is_located_as_well_as_by_runs(case4, k):
    """A run with 8 states per output interval from 2 ms or more before the k-th impasse to
    just past it (further on, IDAS would fail at m = 0); the first state past |m| =
    threshold and the one before it; the crossing located between them
    (Hermite root, one IDAS run, Newton steps in time) against Newton's method on IDAS
    runs at a 1000 times tighter tolerance, from the same state."""
    spec, model, d, gait = case4
    thr = spec.injection.monitor_threshold
    x0, to_impasse = _before_impasse(gait, k)
    hs = spec.integrator.output_step / d.sub
    xs = d.integrate_outputs(x0, hs, int(to_impasse / hs) + 1)
    m = np.abs(d.event_values(xs)[:, 3])
    j = int(np.nonzero(m < thr)[0][0])
    assert j > 0
    xa, xb = xs[:, j - 1], xs[:, j]
    g = lambda xx: thr - abs(d.event_values(xx)[3])       # noqa: E731
    t, x = d.locate_between(xa, xb, hs, g)
    assert 0 < t < hs and 0 <= g(x) <= 1e-6 * thr          # on the far side, at the root
    tight = GaitDesigner(model, spec.design, replace(spec.integrator, abstol=1e-13,
                                                     reltol=1e-13))
    t_ref = tight.locate(xa, hs, g, 0.0)
    x_ref = tight.integrate(xa, t_ref)
    assert abs(t - t_ref) <= 2e-9
    assert np.abs(x - x_ref).max() <= 1e-6


@pytest.mark.slow          # 7 s: a start-energy search twice; CI runs the slow checks too
@pytest.mark.skipif(default_workers() < 2, reason="needs two cores and fork")
def test_the_scan_on_two_processes_designs_what_one_process_designs():
    """A short start-energy search of case 4 (three grid points and the halving rounds) on
    two forked processes and in this one: the same candidates, with the same outcomes."""
    spec = load_problem(PROBLEMS / "thesis-case4.toml",
                        ["injection.start_energy=auto", "injection.start_energy_low=8.0",
                         "injection.start_energy_high=9.0", "injection.start_energy_count=3"])
    model = BipedModel(spec.params)
    two = design_gait(spec, model, workers=2)
    one = design_gait(spec, model, workers=1)
    energies = [r["start_energy"] for r in one.info["start_energy_scan"]]
    assert 3 < len(energies) <= 3 + 2 * REFINE_ROUNDS      # the grid, then the rounds
    assert all(8.0 <= E <= 9.0 for E in energies)
    assert two.info["start_energy_scan"] == one.info["start_energy_scan"]
    assert two.info["start_energy"] == one.info["start_energy"]
    np.testing.assert_array_equal(two.q, one.q)


def test_start_energy_rounds_sets_how_far_the_search_refines():
    """``start_energy_rounds = 0`` keeps the best of the scan (its designs only); one round
    adds at most two designs, the midpoints beside the scan's best, and the scan's
    designs are the same either way."""
    sets = ["injection.start_energy=auto", "injection.start_energy_low=8.0",
            "injection.start_energy_high=9.0", "injection.start_energy_count=3"]
    spec0 = load_problem(PROBLEMS / "thesis-case4.toml", sets + ["injection.start_energy_rounds=0"])
    spec1 = load_problem(PROBLEMS / "thesis-case4.toml", sets + ["injection.start_energy_rounds=1"])
    assert load_problem(PROBLEMS / "thesis-case4.toml", sets).start_search.rounds == REFINE_ROUNDS
    model = BipedModel(spec0.params)
    scan = design_gait(spec0, model, workers=1).info["start_energy_scan"]
    assert [r["start_energy"] for r in scan] == [8.0, 8.5, 9.0]
    one = design_gait(spec1, model, workers=1).info["start_energy_scan"]
    added = [r for r in one if r["start_energy"] not in (8.0, 8.5, 9.0)]
    assert 1 <= len(added) <= 2 and len(one) == 3 + len(added)
    best = min(scan, key=lambda r: (r["repeatability_error"] if r["status"] == "heel_strike"
                                    else float("inf")))["start_energy"]
    assert all(abs(r["start_energy"] - best) == pytest.approx(0.25) for r in added)
    assert [r for r in one if r["start_energy"] in (8.0, 8.5, 9.0)] == scan


def test_a_refinement_round_halves_the_intervals_beside_the_best():
    """Midpoints of the intervals next to the least score; one at an end of the samples;
    none where the interval is already within the tolerance; a tie goes to the lower
    energy (so a round does not depend on the order the designs finished in)."""
    inf = float("inf")
    assert refinement_points({2.0: 0.3, 3.0: 0.1, 4.0: 0.2, 5.0: inf}, 0.01) == [2.5, 3.5]
    assert refinement_points({3.0: 0.2, 2.0: 0.1}, 0.01) == [2.5]
    assert refinement_points({5.0: 0.1, 4.0: 0.2, 3.0: inf}, 0.01) == [4.5]
    assert refinement_points({2.0: 0.3, 3.0: 0.1, 3.005: 0.2}, 0.01) == [2.5]
    assert refinement_points({2.0: 0.1, 2.005: 0.2}, 0.01) == []
    assert refinement_points({2.0: 0.3, 3.0: 0.1, 4.0: 0.1, 5.0: 0.3}, 0.01) == [2.5, 3.5]


def test_the_rounds_close_in_on_a_single_minimum():
    """On a score with one minimum inside the scanned range, REFINE_ROUNDS rounds leave a
    sample within 1/2**REFINE_ROUNDS of the grid spacing of it (the bracket halves each
    round), and the search stops at the tolerance on a minimum at a grid point."""
    for best in (8.3, 2.0 + 12 * 0.618, 14.0):
        samples = {float(E): abs(E - best) for E in np.linspace(2.0, 14.0, 13)}
        for _ in range(REFINE_ROUNDS):
            for E in refinement_points(samples, 1e-3 * 12):
                samples[E] = abs(E - best)
        assert min(samples, key=samples.get) == pytest.approx(best, abs=0.5 ** REFINE_ROUNDS)
    samples = {float(E): abs(E - 8.0) for E in np.linspace(2.0, 14.0, 13)}
    for _ in range(20):
        for E in refinement_points(samples, 0.012):
            samples[E] = abs(E - 8.0)
    assert len(samples) <= 13 + 2 * 7          # 1 J halved to 0.012 J: seven rounds at most


def test_the_goal_prefers_less_input_within_the_tie_and_better_repeatability_beyond_it():
    """The search's goal (also the report's comparison of a file's start energy with the
    search's best): repeatability first; within REPEATABILITY_TIE the least total input;
    with nothing acceptable the longest attempt."""
    from types import SimpleNamespace as NS

    def design(total_input: float, period: float = 0.4):
        return NS(injections=[NS(dV=total_input)], step_period=period)

    a, b, c = design(15.0), design(14.0), design(16.0)
    assert preferred([(0.010, a), (0.010 + 0.5 * REPEATABILITY_TIE, b)]) is b
    assert preferred([(0.010, a), (0.010 + 2 * REPEATABILITY_TIE, b)]) is a
    assert preferred([(0.010, a), (0.0085, c), (float("inf"), b)]) is c
    long, short = design(1.0, 0.5), design(1.0, 0.2)
    assert preferred([(float("inf"), short), (float("inf"), long)]) is long


def test_a_pending_impasse_settles_where_the_precise_location_puts_it(case4):
    """A look-ahead shot (lazy) that ends at an impasse leaves it at the Hermite root,
    within 1e-7 s and 1e-6 of the solution's; settled (as when it is kept), it is the
    same point, to the last bit, as the same shot located precisely from the start."""
    from gaitopt.design import lookahead
    from gaitopt.design.step_run import StepRun
    spec, model, designer, gait = case4
    first = next(i for i in gait.injections if i.kind == "impasse")
    k = np.nonzero(gait.t == first.t)[0][0]
    run = StepRun(designer, gait.q[k], gait.dq[k], spec.injection)
    shooter = lookahead.Shooter(run)
    lazy = shooter.shoot(first.dV)
    assert lazy.status == "impasse" and lazy.pending is not None
    precise = run.branch(shooter.none)                 # the same shot, located at once
    precise.apply_jump(designer.jump_for_energy(shooter.q, shooter.dq, first.dV,
                                                 shooter.sign), "impasse")
    precise.advance_to_end()
    assert precise.status == "impasse" and precise.pending is None
    assert lazy.t == pytest.approx(precise.t, abs=1e-7)
    np.testing.assert_allclose(lazy.x, precise.x, atol=1e-6)
    child = lazy.branch(shooter.none)                  # branching from it settles it
    assert lazy.pending is None and (lazy.t, lazy.ts[-1]) == (precise.t, precise.t)
    np.testing.assert_array_equal(lazy.x, precise.x)
    np.testing.assert_array_equal(child.xs[-1], precise.xs[-1])
