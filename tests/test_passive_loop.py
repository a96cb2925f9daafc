"""A passive cycle is the fixed point of the closed loop's step map under the zero-torque
law (issue #27).  Two different computations: ``limit-cycle``'s map integrates with
adaptive CVODES (tolerance 1e-14) and solves the impact by LU; the closed loop is the
sampled, compiled RK4 loop of every controlled walker (h = 0.5 ms) with the QR impact and
the contact checks.  Tolerances are the RK4 loop's accuracy at that step."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gaitopt.analysis.passive import PassiveStepMap, cycle_gait
from gaitopt.analysis.stability import analyse
from gaitopt.analysis.step_map import StepMap
from gaitopt.control.closed_loop import ClosedLoop
from gaitopt.control.laws import parametric_law
from gaitopt.control.spec import load_controller
from gaitopt.core.errors import SpecError
from gaitopt.model.chain import ChainModel
from gaitopt.model.chain_spec import load_chain

ROOT = Path(__file__).resolve().parents[1]
PASSIVE = load_controller(ROOT / "controllers/passive.toml")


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


def test_zero_torque_refuses_knee_locks_and_studies():
    kneed = ChainModel(load_chain(ROOT / "problems/robots/kneed-walker-passive.toml"), 0.05)
    gait = None                      # refused before the reference is read
    with pytest.raises(SpecError, match="knee locks") as exc:
        ClosedLoop(kneed, PASSIVE, gait)
    assert exc.value.key == "controller.kind"
    compass = ChainModel(load_chain(ROOT / "problems/robots/compass-gait.toml"), 0.05)
    with pytest.raises(SpecError, match="robustness studies"):
        parametric_law("zero_torque", compass, runtime_model=True)
