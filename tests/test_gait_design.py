"""Constraint-function gait design (thesis ch. 3): the DAE, impasses, injections, heel strike.

Tolerances: stabilised residual rows 1e-8 (IDAS rtol = atol = 1e-10), energy between
injections 1e-6 J, heel-strike foot height 1e-9 m.
"""
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gaitopt import SpecError
from gaitopt.design.dae import GaitDesigner
from gaitopt.design.settings import InjectionPolicy, IntegratorSettings
from gaitopt.design.constraint_functions import GaitConstraints, GaitDesign
from gaitopt.model.biped import THESIS_INITIAL_POSTURE
from gaitopt.app.spec import load_problem

Q0 = np.array(THESIS_INITIAL_POSTURE)
PROBLEMS = Path(__file__).resolve().parent.parent / "problems"


def start_energy(case: int) -> float:
    """The start energy a thesis problem file carries (found by the start-energy search)."""
    return injection(case).start_energy


def injection(case: int) -> InjectionPolicy:
    """The injection policy of a thesis problem file (``fewest``, with its start energy)."""
    return load_problem(PROBLEMS / f"thesis-case{case}.toml").injection


@pytest.fixture(scope="module")
def fast_designer(model):
    return GaitDesigner(model, GaitDesign(speed=1.4502))


@pytest.fixture(scope="module")
def fast_gait(fast_designer):
    return fast_designer.design(Q0, policy=injection(4))


def test_constraint_functions_match_their_definitions(model, rng):
    """S1..S4 against eqs. (3.1)-(3.4) written out by hand."""
    gc = GaitConstraints(model, GaitDesign(speed=1.2, knee_bias=0.1))
    l, d = model.params.l, model.params.d
    for _ in range(5):
        q, dq = rng.uniform(-0.5, 0.5, 5), rng.uniform(-1, 1, 5)
        S = np.array(gc.constraints(q, dq)).ravel()
        th3 = q[0] - q[1] - q[2]
        xc3_dot = (l[0] * np.cos(q[0]) * dq[0] + l[1] * np.cos(q[0] - q[1]) * (dq[0] - dq[1])
                   + d[2] * np.cos(th3) * (dq[0] - dq[1] - dq[2]))
        th4 = -q[0] + q[1] + q[2] + q[3]
        S4 = (l[0] * np.sin(q[0]) + l[1] * np.sin(q[0] - q[1]) + 2 * d[2] * np.sin(th3)
              - l[3] * np.sin(th4) - l[4] * np.sin(th4 - q[4]))
        np.testing.assert_allclose(S, [th3, xc3_dot - 1.2, q[1] - 0.1, S4], atol=1e-12)


def test_energy_row_has_no_acceleration_at_rest(model):
    """dV/dt = dV/dq dq + (D dq) . ddq: at dq = 0 the S5 row of A vanishes (singular DAE)."""
    gc = GaitConstraints(model, GaitDesign(speed=1.0))
    A, _ = gc.linear_system(Q0, np.zeros(5))
    np.testing.assert_allclose(np.array(A)[4], 0, atol=1e-14)
    assert float(gc.swing_monitor(Q0, np.zeros(5))) == 0.0


def test_injection_direction_keeps_S1_to_S4_rates(model, rng):
    gc = GaitConstraints(model, GaitDesign(speed=1.0))
    q, dq = rng.uniform(-0.3, 0.3, 5), rng.uniform(-1, 1, 5)
    delta = np.array(gc.injection_direction(q)).ravel()
    z = np.zeros(5)
    r0 = np.array(gc.constraint_rates(q, dq, z)).ravel()
    r1 = np.array(gc.constraint_rates(q, dq + 3.0 * delta, z)).ravel()
    np.testing.assert_allclose(r1, r0, atol=1e-12)
    assert np.allclose(delta[:3], 0) and np.linalg.norm(delta) == pytest.approx(1.0)


def test_lambda_sign_decays_and_printed_sign_is_rejected():
    with pytest.raises(SpecError, match="must be < 0"):
        GaitDesign(speed=1.0, lam=5.99)


def test_stabilised_rows_hold_along_the_step(fast_gait):
    assert fast_gait.status == "heel_strike"
    assert fast_gait.residual_max < 1e-8


def test_torso_erect_and_knee_bias_held(fast_gait):
    S = fast_gait.info["S"]
    assert np.abs(S[:, 0]).max() < 1e-8          # S1: θ3 = 0 (starts satisfied)
    assert np.abs(S[:, 2]).max() < 1e-8          # S3: q1 = σ


def test_progression_speed_converges_as_exp_lambda_t(fast_gait):
    """S2 obeys S2' = λ S2 from S2(0) = -Vp (the thesis's intent: speed -> Vp)."""
    t, S2 = fast_gait.t, fast_gait.info["S"][:, 1]
    expected = -1.4502 * np.exp(-5.99 * t)
    np.testing.assert_allclose(S2[1:], expected[1:], atol=1e-7)


def test_stance_leg_matches_hand_solution(fast_gait, model):
    """With S1 = S3 = 0 the torso COM x is l1 sin q0 + l2 sin(q0 - σ) and, integrating
    S2' = λ S2 by hand, x_c3(t) = x_c3(0) + Vp (t - (1 - e^{λ t}) / (-λ)).  Solve that for q0
    by bisection and compare with the DAE's q0 (independent of the IDAS solution)."""
    from scipy.optimize import brentq
    l1, l2 = model.params.l[0], model.params.l[1]
    x0 = l1 * np.sin(Q0[0]) + l2 * np.sin(Q0[0] - 0.1)
    lam, vp = -5.99, 1.4502
    for k in range(0, len(fast_gait.t), 17):
        t = fast_gait.t[k]
        xc = x0 + vp * (t - (1 - np.exp(lam * t)) / (-lam))
        q0 = brentq(lambda a: l1 * np.sin(a) + l2 * np.sin(a - 0.1) - xc, -1.2, 1.2, xtol=1e-14)
        assert fast_gait.q[k, 0] == pytest.approx(q0, abs=1e-7)


def test_energy_constant_between_injections_and_jumps_by_recorded_amount(fast_gait):
    t, V = fast_gait.t, fast_gait.V
    inj_times = [i.t for i in fast_gait.injections]
    # between consecutive samples with no injection in between, V is constant
    for k in range(1, len(t)):
        if t[k] == t[k - 1]:
            continue
        if any(t[k - 1] < ti <= t[k] for ti in inj_times):
            continue
        assert abs(V[k] - V[k - 1]) < 1e-6
    for inj in fast_gait.injections:
        k = np.nonzero(t == inj.t)[0]
        assert len(k) >= 2          # the sample before and after the jump share the time
        assert V[k[-1]] - V[k[-2]] == pytest.approx(inj.dV, abs=1e-9)
        assert inj.dV > 0
    assert fast_gait.injections[0].kind == "start"
    assert fast_gait.injections[0].dV == pytest.approx(start_energy(4), abs=1e-9)


def test_heel_strike_where_foot_height_crosses_zero(fast_gait, model):
    hs = fast_gait.heel_strike
    foot = np.array(model.swing_foot(hs.q)).ravel()
    assert abs(foot[1]) < 1e-9
    assert foot[0] > 0
    assert float(model.swing_foot_velocity(hs.q, hs.dq_minus)[1]) < 0
    assert fast_gait.foot[1:-1, 1].min() > 0      # above the ground until the strike
    assert hs.physical


def test_fast_case_is_near_the_thesis(fast_gait, model):
    """Thesis §5.2: step ≈ 0.32 s, end posture [-0.114, 0.172, -0.286, -0.141, 0.100]."""
    assert fast_gait.step_period == pytest.approx(0.32, abs=0.02)
    q_end = fast_gait.q_end_relabelled(model.R)
    assert np.abs(q_end - [-0.114, 0.172, -0.286, -0.141, 0.100]).max() < 0.1
    assert fast_gait.repeatability_error(model.R) < 0.05
    assert fast_gait.swing_knee_min >= 0


def test_energy_input_needed_at_start_and_grows_with_speed(model):
    inputs = []
    for vp, case in ((0.5596, 1), (1.4502, 4)):
        g = GaitDesigner(model, GaitDesign(speed=vp)).design(Q0, policy=injection(case))
        assert g.completed
        inputs.append(g.energy_input)
    assert inputs[1] > inputs[0]


def test_policy_none_reports_the_impasse(fast_designer):
    g = fast_designer.design(Q0, policy=InjectionPolicy(policy="none", start_energy=10.0))
    assert g.status == "impasse"
    assert "impasse" in g.reason and not g.completed
    assert abs(g.info["monitor"][-1]) == pytest.approx(0.1, abs=1e-3)


def test_fixed_energy_policy_adds_the_given_energy(fast_designer):
    g = fast_designer.design(Q0, policy=InjectionPolicy(policy="fixed_energy", energy=0.5,
                                                        start_energy=10.0, max_injections=5))
    mids = [i for i in g.injections if i.kind == "impasse"]
    assert mids and all(i.dV == pytest.approx(0.5, abs=1e-9) for i in mids)


def test_step_that_cannot_complete_stops_with_reason(model):
    designer = GaitDesigner(model, GaitDesign(speed=1.4502),
                            IntegratorSettings(max_time=0.05))
    g = designer.design(Q0, policy=InjectionPolicy(start_energy=10.0))
    assert g.status == "max_time" and "no heel strike" in g.reason
    g = GaitDesigner(model, GaitDesign(speed=1.4502)).design(
        Q0, policy=InjectionPolicy(start_energy=2.0))
    assert not g.completed and g.reason


def test_a_flung_swing_foot_stops_the_step_at_the_first_output_above_the_limit(model):
    """Case 1 at 10 J flings the swing foot up in the start's run: the step stops there,
    its last sample the first above max_foot_height (the foot recomputed from q by the
    model, not read from the designer's event values)."""
    spec = load_problem(PROBLEMS / "thesis-case1.toml")
    designer = GaitDesigner(model, spec.design, spec.integrator)
    g = designer.design(Q0, policy=replace(spec.injection, start_energy=10.0))
    assert g.status == "foot_too_high" and "rose above" in g.reason
    y = np.array([float(model.swing_foot(q)[1]) for q in g.q])
    limit = spec.integrator.max_foot_height
    assert y[-1] > limit and np.all(y[:-1] <= limit)
    steps = np.diff(g.t[1:])        # g.t[0] = g.t[1] = 0: at rest, then the start injection
    assert np.all(steps > 0) and steps.max() <= spec.integrator.output_step + 1e-12


def test_gait_sample_interpolates(fast_gait):
    """Between samples: the midpoint value is the mean of its neighbours (linear
    interpolation), and it agrees with a Hermite cubic from the neighbours' q and dq to
    within the linear interpolant's error bound h²/8 max|q''| (the stored ddq, with 50 %
    margin for its change over the interval); at an injection the post-jump velocity is
    returned."""
    t, q, dq = fast_gait.t, fast_gait.q, fast_gait.dq
    ks = [k for k in range(1, len(t) - 1, 7) if t[k + 1] > t[k] > t[k - 1]]
    mid = 0.5 * (t[ks] + t[np.array(ks) + 1])
    qs, dqs, _ = fast_gait.sample(mid)
    for j, k in enumerate(ks):
        np.testing.assert_allclose(qs[j], 0.5 * (q[k] + q[k + 1]), atol=1e-12)
        h = t[k + 1] - t[k]
        hermite = 0.5 * (q[k] + q[k + 1]) + h / 8 * (dq[k] - dq[k + 1])
        bound = 1.5 * h ** 2 / 8 * np.maximum(np.abs(fast_gait.ddq[k]),
                                              np.abs(fast_gait.ddq[k + 1])) + 1e-9
        assert np.all(np.abs(qs[j] - hermite) <= bound)
    inj = fast_gait.injections[1]
    k = np.nonzero(t == inj.t)[0]
    np.testing.assert_allclose(fast_gait.sample(inj.t)[1], dq[k[-1]], atol=1e-12)
    assert np.abs(dq[k[-1]] - dq[k[0]]).max() > 0.1       # the jump is really there


def test_S4_started_off_its_manifold_decays_as_the_stabilisation_prescribes(model):
    """Start the fast case with the swing hip 0.02 rad off S4 = 0: along the designed step
    S4 = 2 x_c3 - x_T (from the torso COM and the swing foot, not from the constraint
    Function) follows S4'' + α S4' + β S4 = 0 from S4'(0) = 0 (injections leave S4'
    unchanged): S4(t) = S4(0) e^{-αt/2} (cos ωt + α/(2ω) sin ωt), ω² = β - α²/4."""
    from dataclasses import replace
    spec = load_problem("problems/thesis-case4.toml")
    q0 = np.array(spec.initial.q) + np.r_[0, 0, 0, 0.02, 0]
    d = spec.design
    gait = GaitDesigner(model, d, spec.integrator).design(
        q0, np.zeros(5), replace(spec.injection, policy="restore_monitor",
                                 start_energy=10.456))     # enough to lift the moved foot
    assert gait.t[-1] > 0.1
    xc3 = np.array(model.torso_com(gait.q.T))[0]
    xT = np.array(model.swing_foot(gait.q.T))[0]
    S4 = 2 * xc3 - xT
    assert abs(S4[0]) > 1e-3                                   # really off the manifold
    w = np.sqrt(d.beta - d.alpha ** 2 / 4)
    t = gait.t
    expected = S4[0] * np.exp(-d.alpha * t / 2) * (np.cos(w * t) + d.alpha / (2 * w) * np.sin(w * t))
    np.testing.assert_allclose(S4, expected, atol=1e-6 * abs(S4[0]) + 1e-9)


def test_S1_started_off_its_manifold_decays_as_the_stabilisation_prescribes(model):
    """Start with the torso tilted 0.02 rad (θ3 = q0 - q1 - q2 from the joint angles, not
    the constraint Function): S1'' + α S1' + β S1 = 0 from S1'(0) = 0 (the start jump moves
    only the swing leg), so θ3(t) = θ3(0) e^{-αt/2} (cos ωt + α/(2ω) sin ωt)."""
    from dataclasses import replace
    spec = load_problem("problems/thesis-case4.toml")
    q0 = np.array(spec.initial.q) + np.r_[0, 0, 0.02, 0, 0]
    d = spec.design
    gait = GaitDesigner(model, d, spec.integrator).design(
        q0, np.zeros(5), replace(spec.injection, policy="restore_monitor", start_energy=10.456))
    assert gait.t[-1] > 0.1
    th3 = gait.q[:, 0] - gait.q[:, 1] - gait.q[:, 2]
    assert abs(th3[0]) > 1e-2
    w = np.sqrt(d.beta - d.alpha ** 2 / 4)
    t = gait.t
    expected = th3[0] * np.exp(-d.alpha * t / 2) * (np.cos(w * t) + d.alpha / (2 * w) * np.sin(w * t))
    np.testing.assert_allclose(th3, expected, atol=1e-6 * abs(th3[0]) + 1e-9)


def test_start_search_score_rejects_each_failed_check(fast_gait, model):
    """The start-energy search's score: finite for the good step, inf once its swing knee
    bends backward, its impact is unphysical, or it has no heel strike."""
    from dataclasses import replace
    from gaitopt.design.start_energy import score
    assert np.isfinite(score(fast_gait, model.R))
    q = fast_gait.q.copy()
    q[len(q) // 2, 4] = -0.01
    assert score(replace(fast_gait, q=q), model.R) == float("inf")
    bad_hs = replace(fast_gait.heel_strike, physical=False)
    assert score(replace(fast_gait, heel_strike=bad_hs), model.R) == float("inf")
    assert score(replace(fast_gait, status="impasse", heel_strike=None), model.R) == float("inf")
