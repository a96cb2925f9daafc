"""A passive cycle is the fixed point of the closed loop's step map under the zero-torque
law (issue #27).  Two different computations: ``limit-cycle``'s map integrates with
adaptive CVODES (tolerance 1e-14) and solves the impact by LU; the closed loop is the
sampled, compiled RK4 loop of every controlled walker (h = 0.5 ms) with the QR impact and
the contact checks.  Tolerances are the RK4 loop's accuracy at that step."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gaitopt.analysis.kneed_passive import KneedStepMap
from gaitopt.analysis.passive import PassiveStepMap, cycle_gait
from gaitopt.app.passive import load_passive_problem
from gaitopt.analysis.stability import analyse
from gaitopt.analysis.step_map import StepMap
from gaitopt.control.closed_loop import ClosedLoop
from gaitopt.control.laws import parametric_law
from gaitopt.control.spec import load_controller
from gaitopt.core.errors import SpecError
from gaitopt.model.chain import ChainModel
from gaitopt.model.chain_spec import load_chain
from gaitopt.model.knee_lock import KneeLockModel
from gaitopt.model.phases import step_phases

ROOT = Path(__file__).resolve().parents[1]
PASSIVE = load_controller(ROOT / "controllers/passive.toml")
KNEED = ROOT / "problems/kneed-walker-passive.toml"


@pytest.fixture(scope="module")
def compass_cycle():
    """The compass gait's passive cycle down 3° (Goswami et al. 1998) by CVODES."""
    model = ChainModel(load_chain(ROOT / "problems/robots/compass-gait.toml"),
                       0.05235987755982989)
    P = PassiveStepMap(model)
    lc = P.limit_cycle(np.array([-0.27, -0.27, 1.09, -0.38]), 0.73)
    return model, lc, cycle_gait(P, lc)


def test_the_passive_cycle_is_the_loops_fixed_point(compass_cycle):
    model, lc, gait = compass_cycle
    res = analyse(StepMap(ClosedLoop(model, PASSIVE, gait)), fd_step=None)
    assert np.abs(res.fixed_point - lc.fixed_point).max() < 1e-9
    assert abs(res.step_period - lc.step_period) < 1e-9
    # the CVODES map's 2n eigenvalues hold the section's structural zero; the loop's
    # 2n - 1 are those on the section
    cvodes = np.sort_complex(lc.multipliers[np.abs(lc.multipliers) > 1e-8])
    assert np.abs(np.sort_complex(res.multipliers) - cvodes).max() < 1e-8
    assert res.stable == lc.stable


def test_the_loop_walks_the_passive_cycle(compass_cycle):
    """20 steps with no torque: every heel strike lands where the cycle's does, to 5e-8
    (the run locates a heel strike to 1e-9 s, at rates of about 2 rad/s, and the cycle
    contracts by 0.58 a step)."""
    model, lc, gait = compass_cycle
    sim = ClosedLoop(model, PASSIVE, gait).run(20)
    assert not sim.fell and sim.steps_completed == 20, sim.fall_reason
    x_minus = np.r_[gait.heel_strike.q, gait.heel_strike.dq_minus]
    assert np.abs(sim.heel_strike_states - x_minus).max() < 5e-8
    assert np.abs(sim.tau).max() == 0.0


def test_zero_torque_is_refused_in_studies():
    compass = ChainModel(load_chain(ROOT / "problems/robots/compass-gait.toml"), 0.05)
    with pytest.raises(SpecError, match="robustness studies"):
        parametric_law("zero_torque", compass, runtime_model=True)


@pytest.fixture(scope="module")
def kneed_cycle():
    """The kneed walker with knee locks (Hsu Chen 2007) down asin(7.25/144): its passive
    cycle by the two-phase CVODES map in reduced coordinates."""
    prob = load_passive_problem(KNEED)
    model = ChainModel(prob.robot, prob.slope)
    P = KneedStepMap(model)
    lc = P.limit_cycle(np.array(prob.guess))
    return model, lc, cycle_gait(P, lc)


def test_the_phases_are_the_knee_lock_models_mechanics(kneed_cycle, rng):
    """Full coordinates with an orthonormal null-space basis (model.phases) against the
    reduced coordinates of knee_lock (its explicit maps): dynamics, the locks' torques,
    the knee strike and the rigid legs' heel strike, at random states, 1e-12."""
    model = kneed_cycle[0]
    kl = KneeLockModel(model)
    free, locked = step_phases(model)
    zero = np.zeros(model.n)
    for _ in range(3):
        zu = rng.uniform(-0.4, 0.4, 2 * kl.n_free)
        th, dth = (np.array(v).ravel() for v in kl.free_theta(zu))
        ddz = np.array(kl.free_dynamics(zu)).ravel()[kl.n_free:]
        assert np.allclose(np.array(free.forward_dynamics(th, dth, zero)).ravel(),
                           kl.T_free @ ddz, rtol=0, atol=1e-12)
        assert np.allclose(np.array(free.lock_torque(th, dth, zero)).ravel(),
                           np.array(kl.free_lock_torque(zu)).ravel(), rtol=0, atol=1e-12)
        xl = np.array(kl.knee_strike(zu)).ravel()
        _, dth_plus = (np.array(v).ravel() for v in free.reset(th, dth))
        assert np.allclose(dth_plus, np.array(kl.locked_theta(xl)[1]).ravel(), rtol=0,
                           atol=1e-12)
        zl = rng.uniform(-0.4, 0.4, 2 * kl.n_locked)
        th, dth = (np.array(v).ravel() for v in kl.locked_theta(zl))
        x_next, F, _ = (np.array(v).ravel() for v in kl.heel_strike(zl))
        dq_plus, F2, _ = (np.array(v).ravel() for v in locked.impact(th, dth))
        assert np.allclose(np.array(model.relabel(th, dq_plus)[1]).ravel(),
                           np.array(kl.locked_theta(x_next)[1]).ravel(), rtol=0, atol=1e-12)
        assert np.allclose(F, F2, rtol=0, atol=1e-12)


def test_the_loop_walks_the_knee_locked_cycle(kneed_cycle):
    """Knee locks as phases of the one loop: 10 steps with zero torque, one knee strike in
    each at the cycle's time (1e-7 s) and every heel strike where the cycle's is (5e-8)."""
    model, lc, gait = kneed_cycle
    sim = ClosedLoop(model, PASSIVE, gait).run(10)
    assert not sim.fell and sim.steps_completed == 10, sim.fall_reason
    T1 = lc.details["knee_strike"]["time"]
    starts = np.r_[0.0, sim.step_times[:-1]]
    knee = np.array([t for t, name in sim.phase_events])
    assert len(knee) == 10 and all(name == "knee free" for _, name in sim.phase_events)
    assert np.abs(knee - starts - T1).max() < 1e-7
    x_minus = np.r_[gait.heel_strike.q, gait.heel_strike.dq_minus]
    assert np.abs(sim.heel_strike_states - x_minus).max() < 5e-8


def test_the_knee_locked_cycle_is_the_loops_fixed_point(kneed_cycle):
    """Through both events (knee strike, heel strike) with the event times eliminated:
    the fixed point, the period and the multipliers of the CVODES map (its four in reduced
    coordinates hold the heel strike's structural zero), the Jacobian confirmed by
    differences."""
    model, lc, gait = kneed_cycle
    res = analyse(StepMap(ClosedLoop(model, PASSIVE, gait)))
    x_star = np.r_[gait.q[0], gait.dq[0]]
    assert np.abs(res.fixed_point - x_star).max() < 1e-9
    assert abs(res.step_period - lc.step_period) < 1e-9
    cvodes = np.sort_complex(lc.multipliers[np.abs(lc.multipliers) > 1e-8])
    assert len(res.multipliers) == len(cvodes) == 3
    assert np.abs(np.sort_complex(res.multipliers) - cvodes).max() < 1e-8
    assert res.fd_check_resolved and res.fd_check_relative_error < 1e-6
