"""The ``fewest`` injection policy (look-ahead) and the fast step integration.

Tolerances: the fast and the previous implementation agree to 1e-7 s in the step period and
1e-7 rad in the heel-strike posture (IDAS rtol = atol = 1e-10, restarted at different
points); energy jumps from the V samples to 1e-9 J.
"""
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gaitopt.app.spec import load_problem
from gaitopt.design import lookahead
from gaitopt.design.dae import GaitDesigner
from gaitopt.model.biped import BipedModel

PROBLEMS = Path(__file__).resolve().parent.parent / "problems"
# the start energies the start-energy search finds for restore_monitor (see
# gaitopt.app.reproduce.design.RESTORE_MONITOR_START)
RESTORE_MONITOR_START = {1: 3.633, 2: 8.289, 3: 8.289, 4: 10.542}


def _case(k: int):
    spec = load_problem(PROBLEMS / f"thesis-case{k}.toml")
    model = BipedModel(spec.params)
    return spec, model, GaitDesigner(model, spec.design, spec.integrator)


def _mid(gait) -> int:
    return sum(1 for i in gait.injections if i.kind == "impasse")


@pytest.fixture(scope="module")
def fast_case():
    spec, model, designer = _case(4)
    return spec, model, designer, designer.design(np.array(spec.initial.q), None, spec.injection)


def _check_admissible(gait, model) -> None:
    """The checks of an accepted step, by expressions other than the policy's: the impact
    impulse from the model's impact map, the knee and foot from the samples."""
    assert gait.status == "heel_strike"
    hs = gait.heel_strike
    _, F, v_old = (np.array(v).ravel() for v in model.impact_full(hs.q, hs.dq_minus))
    assert F[1] > 0 and v_old[1] > 0                  # pushes up; old stance foot lifts off
    assert gait.q[:, 4].min() >= 0                     # swing knee never bent backward
    assert gait.foot[1:-1, 1].min() > 0                # foot above the ground until the strike
    assert np.array(model.swing_foot(hs.q)).ravel()[0] > 0


def _both_policies(k: int):
    """Case k designed with its file's policy (fewest) and with restore_monitor."""
    spec, model, designer = _case(k)
    q0 = np.array(spec.initial.q)
    new = designer.design(q0, None, spec.injection)
    old = designer.design(q0, None, replace(spec.injection, policy="restore_monitor",
                                             start_energy=RESTORE_MONITOR_START[k]))
    assert spec.injection.policy == "fewest"
    assert old.completed and new.completed
    assert _mid(new) <= _mid(old)
    return model, new, old


@pytest.mark.parametrize("k", [1, 4])
def test_fewest_needs_no_more_mid_step_injections_than_restore_monitor(k):
    model, new, old = _both_policies(k)
    assert _mid(new) < 0.5 * _mid(old)                 # and far fewer (16 vs 46, 10 vs 39)
    _check_admissible(new, model)


@pytest.mark.slow
@pytest.mark.parametrize("k", [2, 3])
def test_fewest_medium_speeds(k):
    model, new, old = _both_policies(k)
    assert new.repeatability_error(model.R) < old.repeatability_error(model.R)
    _check_admissible(new, model)


def test_reported_input_is_the_sum_of_the_energy_jumps(fast_case):
    """The jumps read off the V samples (the two samples at each injection time), not the
    recorded dV; their sum is what the summary reports as energy_input."""
    _, _, _, gait = fast_case
    jumps = []
    for inj in gait.injections:
        k = np.nonzero(gait.t == inj.t)[0]
        jumps.append(gait.V[k[-1]] - gait.V[k[0]])
    assert all(j > 0 for j in jumps)
    assert sum(jumps) == pytest.approx(gait.energy_input, abs=1e-9)
    # and each by the quadratic form of the mass matrix (not the energy Function):
    # ΔK = Δq̇ᵀ D q̇⁻ + ½ Δq̇ᵀ D Δq̇, the posture (so P) unchanged
    model = fast_case[1]
    for inj, jump in zip(gait.injections, jumps):
        k = np.nonzero(gait.t == inj.t)[0]
        D = np.array(model.mass_matrix(gait.q[k[0]]))
        d = gait.dq[k[-1]] - gait.dq[k[0]]
        assert d @ D @ gait.dq[k[0]] + 0.5 * d @ D @ d == pytest.approx(jump, rel=1e-9, abs=1e-9)
    assert gait.V[-1] - gait.V[0] == pytest.approx(sum(jumps), abs=1e-6)   # none elsewhere


def test_fast_case_walks_like_the_thesis(fast_case):
    spec, model, _, gait = fast_case
    _check_admissible(gait, model)
    assert gait.step_period == pytest.approx(0.32, abs=0.02)
    assert gait.repeatability_error(model.R) < 0.02


def test_the_last_injection_is_the_least_that_finishes_the_step(fast_case):
    """Rule 2 at case 4's last impasse: shot again from the state before the jump, the
    design's energy ends the step in an acceptable heel strike with no further impasse,
    and an energy 2 REFINE_TOL smaller does not (the bisection keeps the least to
    REFINE_TOL)."""
    from gaitopt.design.step_run import StepRun
    spec, model, designer, gait = fast_case
    last = gait.injections[-1]
    k = np.nonzero(gait.t == last.t)[0][0]
    run = StepRun(designer, gait.q[k], gait.dq[k], spec.injection)
    run.lifted = True                        # mid-step: the swing foot is in the air
    shooter = lookahead.Shooter(run)
    done = shooter.shoot(last.dV)
    assert lookahead.acceptable(done)
    assert last.t + done.t == pytest.approx(gait.step_period, abs=1e-6)   # its own clock
    less = shooter.shoot(last.dV * (1 - 2 * lookahead.REFINE_TOL))
    assert not lookahead.acceptable(less)


def test_a_shot_with_a_horizon_stops_there_and_is_shot_again_in_full(fast_case):
    """Rule 3's horizon: the last injection of case 4 shot for 0.02 s of its 0.05+ s to
    the heel strike stops at the horizon (status "horizon", not admissible anywhere); asked
    again without one, the same energy is shot to its acceptable end."""
    from gaitopt.design.step_run import StepRun
    spec, model, designer, gait = fast_case
    last = gait.injections[-1]
    k = np.nonzero(gait.t == last.t)[0][0]
    run = StepRun(designer, gait.q[k], gait.dq[k], spec.injection)
    run.lifted = True
    shooter = lookahead.Shooter(run)
    cut = shooter.shoot(last.dV, 0.02)
    assert gait.step_period - last.t > 0.05
    assert cut.status == "horizon" and cut.t == pytest.approx(0.02, abs=1e-9)
    assert cut.horizon == spec.integrator.max_time         # a kept branch would go on
    done = shooter.shoot(last.dV)
    assert lookahead.acceptable(done)
    assert last.t + done.t == pytest.approx(gait.step_period, abs=1e-6)


def test_the_default_horizon_cuts_no_shot_rule_3_could_take():
    """Case 1 (the case with the most shots that fling the foot up) designs the same step,
    bit for bit, with rule 3's horizon at its default and at 10 s (no horizon)."""
    spec, model, designer = _case(1)
    q0 = np.array(spec.initial.q)
    default = designer.design(q0, None, spec.injection)
    endless = designer.design(q0, None, replace(spec.injection, lookahead_horizon=10.0))
    np.testing.assert_array_equal(default.t, endless.t)
    np.testing.assert_array_equal(default.q, endless.q)
    assert default.info["lookahead_shots"] == endless.info["lookahead_shots"]


def test_look_ahead_never_accepts_an_inadmissible_heel_strike(monkeypatch):
    """With every impact declared non-physical, no branch is acceptable: the step must end
    without a heel strike, saying why."""
    spec, model, designer = _case(4)
    real = designer.heel_strike

    def unphysical(t, x):
        return replace(real(t, x), physical=False, reason="test: declared non-physical")
    monkeypatch.setattr(designer, "heel_strike", unphysical)
    gait = designer.design(np.array(spec.initial.q), None, spec.injection)
    assert gait.status != "heel_strike" or not gait.heel_strike.physical
    assert gait.status == "injection_failed" and "look-ahead" in gait.reason


def test_acceptable_rejects_each_failed_check():
    class Branch:
        def __init__(self, status, physical):
            self.status = status
            self.heel = None if physical is None else type("H", (), {"physical": physical})()
    assert lookahead.acceptable(Branch("heel_strike", True))
    assert not lookahead.acceptable(Branch("heel_strike", False))
    for status in ("knee_hyperextension", "foot_scuff", "foot_too_high", "impasse", "max_time"):
        assert not lookahead.acceptable(Branch(status, True))


def test_the_designed_step_does_not_depend_on_the_integrators_tolerance():
    """The compiled DAE's design (IDAS runs over several outputs, events between them) at
    the file's tolerances against the same design with IDAS's tolerances 100 times tighter:
    the same 40 injections at the same times to 1e-6 s, the same step period and heel-strike
    posture to 1e-6."""
    spec, model, fast = _case(4)
    tight = GaitDesigner(model, spec.design, replace(
        spec.integrator, abstol=spec.integrator.abstol / 100,
        reltol=spec.integrator.reltol / 100))
    pol = replace(spec.injection, policy="restore_monitor", start_energy=10.456)
    q0 = np.array(spec.initial.q)
    a, b = fast.design(q0, None, pol), tight.design(q0, None, pol)
    assert len(a.injections) == len(b.injections) == 40
    assert a.step_period == pytest.approx(b.step_period, abs=1e-6)
    np.testing.assert_allclose(a.heel_strike.q, b.heel_strike.q, atol=1e-6)
    np.testing.assert_allclose([i.t for i in a.injections], [i.t for i in b.injections],
                               atol=1e-6)


def test_replay_of_a_schedule_follows_the_design(fast_case):
    """Replaying the designed injections (at their times, no policy) reaches the same heel
    strike; the constant-energy arcs near the singular set amplify differences (about 1.5x
    per arc), so the agreement is 1e-5 s, not the integrator's 1e-10."""
    spec, _, designer, gait = fast_case
    again = designer.replay(np.array(spec.initial.q), None, gait.injections)
    assert again.status == "heel_strike"
    assert again.step_period == pytest.approx(gait.step_period, abs=1e-5)
    assert len(again.injections) == len(gait.injections)


def test_the_look_ahead_gives_up_after_its_shot_budget():
    """A budget smaller than the step needs (case 4 needs 64 shots) ends the step as
    injection_failed, naming the key; the shots counted never exceed it."""
    spec, model, designer = _case(4)
    tight = replace(spec.injection, lookahead_max_shots=20)
    gait = designer.design(np.array(spec.initial.q), None, tight)
    assert gait.status == "injection_failed" and "lookahead_max_shots" in gait.reason
    assert gait.info["lookahead_shots"] == 20
    full = designer.design(np.array(spec.initial.q), None, spec.injection)
    assert (full.status == "heel_strike"
            and 20 < full.info["lookahead_shots"] <= spec.injection.lookahead_max_shots)


def test_ctrl_c_during_a_design_interrupts_it():
    """CasADi runs Python's signal check inside IDAS's callbacks and turns the
    KeyboardInterrupt into IDA_RES_FAIL, which the designer would take for a failed step;
    it must stop instead, and give SIGINT back its handler."""
    import os
    import signal
    import threading
    spec, model, designer = _case(2)
    before = signal.getsignal(signal.SIGINT)
    timer = threading.Timer(0.1, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        for _ in range(20):                  # far longer than the timer: it fires inside
            designer.design(np.array(spec.initial.q), None, spec.injection)
    timer.join()
    assert signal.getsignal(signal.SIGINT) is before


class _FakeShot:
    def __init__(self, status: str, energy: float):
        from types import SimpleNamespace
        self.status, self.energy = status, energy
        self.heel = SimpleNamespace(physical=True) if status == "heel_strike" else None


class _FakeShooter:
    """Rule 2's view of an impasse: below ``least`` a shot ends at another impasse, from it
    to ``fling`` in a heel strike, above ``fling`` with the foot flung up."""

    def __init__(self, least: float, fling: float = float("inf")):
        from types import SimpleNamespace
        from gaitopt.design.settings import InjectionPolicy
        self.run = SimpleNamespace(policy=InjectionPolicy(policy="fewest"))
        self.foot = np.array([0.1, 0.05])            # ahead of the stance foot
        self.least, self.fling, self.shot = least, fling, []

    def shoot(self, energy: float):
        self.shot.append(energy)
        return _FakeShot("foot_too_high" if energy > self.fling else
                         "impasse" if energy < self.least else "heel_strike", energy)


@pytest.mark.parametrize("least", [0.01, 0.3, 7.0])
def test_rule_2_finds_the_least_finishing_energy(least):
    """Shots below the least finishing energy end at impasses: rule 2 scans past them and
    returns the least energy that finishes, to REFINE_TOL (from above), whether it lies
    below the grid, inside it or between grid points."""
    done = lookahead._finish(_FakeShooter(least))
    assert done.status == "heel_strike"
    assert least <= done.energy <= least / (1 - lookahead.REFINE_TOL)


def test_rule_2_stops_at_a_flung_foot():
    """A grid shot that flings the foot up ends the scan: nothing above it is shot."""
    sh = _FakeShooter(least=5.0, fling=1.0)         # flung up before anything finishes
    assert lookahead._finish(sh) is None
    assert max(sh.shot) < 2.0
