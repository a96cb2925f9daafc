"""A passive cycle is the fixed point of the one closed loop's step map under the
zero-torque law (issue #27): ``limit-cycle`` finds it so, ``simulate passive`` walks it and
``stability passive`` finds it again.  The cycles are checked by another integrator and
other event location than the loop's: SciPy's DOP853 (rtol = atol = 1e-12) with its own
root finding of the knee strike and the heel strike, the impacts applied between."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from gaitopt.analysis.passive import PassiveWalker, cycle_gait
from gaitopt.analysis.stability import analyse
from gaitopt.analysis.step_map import StepMap
from gaitopt.app.passive import load_passive_problem
from gaitopt.control.closed_loop import ClosedLoop
from gaitopt.control.laws import parametric_law
from gaitopt.control.spec import load_controller
from gaitopt.core.errors import SpecError
from gaitopt.model.chain import ChainModel

ROOT = Path(__file__).resolve().parents[1]
PASSIVE = load_controller(ROOT / "controllers/passive.toml")


def _walker(problem: str):
    prob = load_passive_problem(ROOT / "problems" / f"{problem}.toml")
    walker = PassiveWalker(ChainModel(prob.robot, prob.slope), prob.step_height)
    return walker, walker.limit_cycle(np.array(prob.guess))


@pytest.fixture(scope="module")
def compass():
    return _walker("compass-gait")


@pytest.fixture(scope="module")
def kneed():
    return _walker("kneed-walker-passive")


def _phase_flow(walker, phase, x0, guard, direction=-1.0):
    """DOP853 in one phase from x0 until ``guard(x)`` crosses 0 going down (after 50 ms)."""
    n, zero = walker.model.n, np.zeros(walker.model.n)

    def f(t, x):
        return np.r_[x[n:], np.array(phase.forward_dynamics(x[:n], x[n:], zero)).ravel()]

    def event(t, x):
        return guard(x) if t > 0.05 else 1.0
    event.terminal, event.direction = True, direction
    sol = solve_ivp(f, (0.0, 5.0), x0, method="DOP853", rtol=1e-12, atol=1e-12,
                    events=event)
    return sol.t_events[0][0], sol.y_events[0][0]


def _heel_strike_guard(walker):
    def g(x):
        foot = np.array(walker.model.swing_foot(x[:walker.model.n])).ravel()
        return foot[1] - walker.step_height if foot[0] > 0.1 else 1.0
    return g


def _one_step(walker, x):
    """One step by DOP853: the phases, their events and resets, the heel strike's impact
    and the support exchange."""
    n, t_total = walker.model.n, 0.0
    for phase in walker.phases[:-1]:
        t, x = _phase_flow(walker, phase, x, lambda y: float(phase.guard(y[:n])))
        q, dq = (np.array(v).ravel() for v in phase.reset(x[:n], x[n:]))
        x, t_total = np.r_[q, dq], t_total + t
    last = walker.phases[-1]
    t, x = _phase_flow(walker, last, x, _heel_strike_guard(walker))
    dq_plus = np.array(last.impact(x[:n], x[n:])[0]).ravel()
    q, dq = (np.array(v).ravel() for v in walker.model.relabel(x[:n], dq_plus))
    return np.r_[q, dq], t_total + t


@pytest.mark.parametrize("name", ["compass", "kneed"])
def test_the_cycle_is_one_by_another_integrator(name, request):
    """From the cycle's post-impact state, one step by DOP853 comes back to it (the loop's
    RK4 at 0.5 ms and DOP853 at 1e-12 agree to 1e-9 over a step)."""
    walker, lc = request.getfixturevalue(name)
    x = walker.to_full(lc.fixed_point)
    x_next, T = _one_step(walker, x)
    assert np.abs(x_next - x).max() < 1e-9 and abs(T - lc.step_period) < 1e-9


@pytest.mark.parametrize("name", ["compass", "kneed"])
def test_simulate_and_stability_meet_the_limit_cycle(name, request):
    """The cycle as simulate's reference (its gait.npz): 20 steps with no torque land every
    heel strike where the cycle's is (5e-8: the run locates a heel strike to 1e-9 s, at
    rates of about 2 rad/s, and the cycle contracts), a knee strike in every step of the
    kneed walker; stability's fixed point and multipliers are limit-cycle's (1e-9, 1e-8)."""
    walker, lc = request.getfixturevalue(name)
    gait = cycle_gait(walker, lc)
    loop = ClosedLoop(walker.model, PASSIVE, gait)
    sim = loop.run(20)
    assert not sim.fell and sim.steps_completed == 20, sim.fall_reason
    x_minus = np.r_[gait.heel_strike.q, gait.heel_strike.dq_minus]
    assert np.abs(sim.heel_strike_states - x_minus).max() < 5e-8
    assert np.abs(sim.tau).max() == 0.0
    assert len(sim.phase_events) == (20 if walker.rigid else 0)
    res = analyse(StepMap(loop), fd_step=None)
    assert np.abs(walker.to_section(res.fixed_point) - lc.fixed_point).max() < 1e-9
    assert abs(res.step_period - lc.step_period) < 1e-9
    assert np.abs(np.sort_complex(res.multipliers)
                  - np.sort_complex(lc.multipliers[:-1])).max() < 1e-8


def test_the_kneed_cycles_knee_strike(kneed):
    """The knee strike of the cycle: at the DOP853 flow's knee-strike time (1e-9 s)."""
    walker, lc = kneed
    x = walker.to_full(lc.fixed_point)
    n = walker.model.n
    free = walker.phases[0]
    T1, _ = _phase_flow(walker, free, x, lambda y: float(free.guard(y[:n])))
    assert abs(lc.details["knee_strike"]["time"] - T1) < 1e-9


def test_zero_torque_is_refused_in_studies():
    compass = ChainModel(load_passive_problem(ROOT / "problems/compass-gait.toml").robot, 0.05)
    with pytest.raises(SpecError, match="robustness studies"):
        parametric_law("zero_torque", compass, runtime_model=True)


def test_the_built_in_passive_controller_is_the_walkers_law():
    """controllers/passive.toml (what simulate and stability walk) and the law
    limit-cycle's walker uses (analysis.passive.ZERO_TORQUE) are one law on one grid."""
    from gaitopt.analysis.passive import ZERO_TORQUE
    assert (PASSIVE.kind, PASSIVE.control_period) == (ZERO_TORQUE.kind,
                                                       ZERO_TORQUE.control_period)
