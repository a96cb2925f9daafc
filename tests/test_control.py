"""Controllers and the hybrid closed loop (thesis ch. 4, §5.3).

Tolerances: CTC error against the analytic critically damped solution 1e-6 rad (RK4,
torque recomputed at every stage); generated C against in-process 1e-10.
"""
import numpy as np
import pytest

from gaitopt.core import codegen
from gaitopt.control import ControllerSpec, Uncertainty, load_controller, parse_controller
from gaitopt.nlp.solve import solve_problem
from gaitopt.control.closed_loop import ClosedLoop, SimulationSettings
from gaitopt.app.spec import parse_problem

SMOOTH = {"problem": {"kind": "dynamic"},
          "nlp": {"intervals": 12, "step_length": 0.3, "period_min": 0.3, "period_max": 1.2,
                  "knee_min": 0.02, "clearance": 0.03, "verify_residual": 0.2,
                  "ipopt": {"compile": "off"}, "initial_guess": {"period": 0.6}}}


@pytest.fixture(scope="module")
def smooth_gait(model):
    nlp, res = solve_problem(parse_problem(SMOOTH, "smooth.toml"), model)
    assert res.success, res.verification.failures
    return res.gait


def run_phase(cl: ClosedLoop, x0, duration, Tf):
    """Step the control period Function by hand (no heel strike) and return samples."""
    xs, zs, ts = [np.asarray(x0, float)], [np.zeros(5)], [0.0]
    x, z = xs[0], zs[0]
    for k in range(int(round(duration / Tf))):
        out = cl.period_fn(x, z, k * Tf, Tf, cl.gains)
        x, z = np.array(out[0]).ravel(), np.array(out[1]).ravel()
        xs.append(x)
        zs.append(z)
        ts.append((k + 1) * Tf)
    return np.array(ts), np.array(xs), np.array(zs)


def test_computed_torque_error_follows_the_linear_error_dynamics(model, smooth_gait):
    """Exact model, torque recomputed at every RK4 stage: the closed loop is
    q'' = ddq_d - 2λ (q' - dq_d) - λ² (q - q_d), linear in q, so the difference δ between a
    perturbed and an unperturbed run obeys δ'' + 2λ δ' + λ² δ = 0 exactly:
    δ(t) = (δ0 + (δ'0 + λ δ0) t) e^{-λt}.  (Comparing with q_d directly would also measure
    the interpolated reference's own inconsistency between q_d, dq_d and ddq_d.)"""
    spec = ControllerSpec(name="ctc", kind="ctc", lam=20.0, control_period=0.001)
    cl = ClosedLoop(model, spec, smooth_gait, Uncertainty.case("none"),
                    SimulationSettings(hold=False, substeps=4, compile=False))
    q0, dq0, _ = smooth_gait.sample(0.0)
    e0 = np.array([0.02, -0.01, 0.015, -0.02, 0.01])
    de0 = np.array([0.1, 0.0, -0.1, 0.05, 0.0])
    ts, xs, _ = run_phase(cl, np.r_[q0 + e0, dq0 + de0], 0.3, spec.control_period)
    _, xs_ref, _ = run_phase(cl, np.r_[q0, dq0], 0.3, spec.control_period)
    lam = spec.lam
    analytic = (e0 + np.outer(ts, de0 + lam * e0)) * np.exp(-lam * ts)[:, None]
    np.testing.assert_allclose(xs[:, :5] - xs_ref[:, :5], analytic, atol=1e-6)
    assert np.abs(analytic[-1]).max() < 0.05 * np.abs(e0).max()      # it really decayed


def _bound_design(model, gait, case, **kw):
    spec = ControllerSpec(name="smc", kind="smc", lam=15.0, alpha=0.2, eta_tube_q=0.002,
                          eta_tube_dq=0.02, eta_safety=2.0, **kw)
    return spec, ClosedLoop(model, spec, gait, Uncertainty.case(case),
                            SimulationSettings(compile=False))


def test_eta_from_the_bound_keeps_r_in_the_boundary_layer_under_40(model, smooth_gait):
    """Under the 40 % case, η designed from the bound (§4.5.1) over a tube the sampling
    condition admits is not capped, so μ_i = bound_i / η_i < 1; started at the tube's edge,
    |r_i| stays inside the boundary layer β_i = ln((1 + μ_i) / (1 - μ_i)) / (2α) (the
    thesis: trajectories started inside stay inside).  β is recomputed here from the bound."""
    from dataclasses import replace
    from gaitopt.control import control_law
    spec, cl = _bound_design(model, smooth_gait, "40")
    d = cl.smc_design
    assert not d.capped
    np.testing.assert_allclose(d.eta, spec.eta_safety * d.model_error_bound + spec.eta_floor)
    mu = d.model_error_bound / d.eta
    assert np.all(mu < 1)
    beta = np.arctanh(mu) / spec.alpha                 # = ln((1+μ)/(1-μ)) / (2α)
    np.testing.assert_allclose(d.boundary_layer, beta, rtol=1e-12)
    q0, dq0, _ = smooth_gait.sample(0.0)
    ts, xs, zs = run_phase(cl, np.r_[q0 + 0.002, dq0 + 0.02], 0.7 * smooth_gait.step_period,
                           spec.control_period)
    fixed = control_law(replace(spec, eta=tuple(d.eta)), cl.estimated)
    r = np.abs(np.array([np.array(fixed(x[:5], x[5:], z, *cl.reference(t))[2]).ravel()
                         for t, x, z in zip(ts, xs, zs)]))
    assert r.max() > 0.05 * beta.min()             # r really moves
    assert np.all(r <= beta[None, :])


@pytest.mark.parametrize("case", ["40", "200"])
def test_with_alpha_from_sampling_the_whole_bound_holds_and_r_stays_in_the_layer(
        model, smooth_gait, case):
    """alpha_from_sampling lowers α until the bound's whole η fits under the sampling limit
    of every robot in the uncertainty set: not capped, μ_i < 1 on every joint, and |r_i|
    stays inside β_i (recomputed here) from the tube's edge — under 200 % as well."""
    from dataclasses import replace
    from gaitopt.control import control_law
    spec, cl = _bound_design(model, smooth_gait, case, alpha_from_sampling=True)
    d = cl.smc_design
    assert not d.capped and d.alpha <= spec.alpha and cl.spec.alpha == d.alpha
    mu = d.model_error_bound / d.eta
    assert np.all(mu < 1)
    assert cl.sampling_margin["spectral_radius"] < 2 and cl.sampling_margin["margin"] < 2
    beta = np.log((1 + mu) / (1 - mu)) / (2 * d.alpha)
    q0, dq0, _ = smooth_gait.sample(0.0)
    ts, xs, zs = run_phase(cl, np.r_[q0 + 0.002, dq0 + 0.02], 0.7 * smooth_gait.step_period,
                           spec.control_period)
    fixed = control_law(replace(cl.spec, eta=tuple(d.eta)), cl.estimated)
    r = np.abs(np.array([np.array(fixed(x[:5], x[5:], z, *cl.reference(t))[2]).ravel()
                         for t, x, z in zip(ts, xs, zs)]))
    assert r.max() > 0.01 * beta.min() and np.all(r <= beta[None, :])
    assert cl.run(2).steps_completed == 2


def test_eta_bound_under_200_is_capped_at_the_sampling_limit_and_says_so(model, smooth_gait):
    """Under the 200 % case the bound asks for more than T_f = 2 ms admits: η is capped so
    that T_f α η_i λ_max(D⁻¹) stays below 1.8 for every robot of the uncertainty set, and
    the design reports that the guarantee is lost (some μ_i >= 1)."""
    spec, cl = _bound_design(model, smooth_gait, "200")
    d = cl.smc_design
    assert d.capped and np.any(d.eta_bound > d.eta) and np.any(d.mu >= 1)
    assert cl.sampling_margin["margin"] < 2 and cl.sampling_margin["spectral_radius"] < 2
    sim = cl.run(2)
    assert sim.steps_completed == 2


def test_eta_that_breaks_the_sampling_condition_is_refused(model, smooth_gait):
    from gaitopt import SpecError
    spec = ControllerSpec(name="smc", kind="smc", lam=15.0, alpha=0.2, eta=(400.0,) * 5,
                          source="hot.toml")
    with pytest.raises(SpecError) as err:
        ClosedLoop(model, spec, smooth_gait, Uncertainty.case("none"),
                   SimulationSettings(compile=False))
    assert "controller.eta" in str(err.value) and "hot.toml" in str(err.value)
    from dataclasses import replace
    cl = ClosedLoop(model, replace(spec, allow_sampling_violation=True), smooth_gait,
                    Uncertainty.case("none"), SimulationSettings(compile=False))
    assert cl.sampling_margin["margin"] >= 2
    # the bound by a different expression: T_f α max(η) / λ_min(D̂) at the reference samples
    lam_min = min(np.linalg.eigvalsh(np.array(cl.estimated.mass_matrix(q)))[0]
                  for q in smooth_gait.q)
    assert cl.sampling_margin["margin"] == pytest.approx(0.002 * 0.2 * 400 / lam_min, rel=0.05)


def test_generated_closed_loop_matches_in_process(model, smooth_gait, rng):
    if codegen.find_compiler() is None:
        pytest.skip("no C compiler")
    spec = load_controller("controllers/smc.toml")
    a = ClosedLoop(model, spec, smooth_gait, Uncertainty.case("40"),
                   SimulationSettings(compile=False))
    b = ClosedLoop(model, spec, smooth_gait, Uncertainty.case("40"),
                   SimulationSettings(compile=True))
    assert b.compiled and not a.compiled
    q0, dq0, _ = smooth_gait.sample(0.0)
    for _ in range(5):
        x = np.r_[q0, dq0] + rng.normal(scale=0.05, size=10)
        z = rng.normal(scale=0.01, size=5)
        t = rng.uniform(0, smooth_gait.step_period)
        for oa, ob in zip(a.period_fn(x, z, t, 0.002, a.gains), b.period_fn(x, z, t, 0.002, b.gains)):
            np.testing.assert_allclose(np.array(ob), np.array(oa), rtol=1e-10, atol=1e-10)


def test_heel_strike_impact_and_relabel_happen_in_the_loop(model, smooth_gait):
    spec = load_controller("controllers/ctc.toml")
    sim = ClosedLoop(model, spec, smooth_gait, Uncertainty.case("none")).run(3)
    assert sim.steps_completed == 3 and not sim.fell
    for k, x_hs in enumerate(sim.heel_strike_states[:-1]):   # the last step has no successor
        q_hs, dq_hs = x_hs[:5], x_hs[5:]
        assert abs(float(model.swing_foot(q_hs)[1])) < 1e-8          # on the ground
        dq_plus, F, v_base = (np.array(v).ravel() for v in model.impact_full(q_hs, dq_hs))
        v_foot = np.array(model.swing_foot_velocity(q_hs, dq_plus)).ravel() + v_base
        np.testing.assert_allclose(v_foot, 0, atol=1e-10)             # plastic impact
        start = sim.step_start[k + 1]
        np.testing.assert_allclose(sim.q[start], model.R @ q_hs, atol=1e-12)   # legs swapped
        np.testing.assert_allclose(sim.dq[start], model.R @ dq_plus, atol=1e-10)


def test_periodic_reference_with_exact_model_tracks_closely(model, smooth_gait):
    """With a truly periodic reference and the exact model, computed torque's error is small
    (unlike the thesis's 0.0331 rad with its non-repeatable reference)."""
    sim = ClosedLoop(model, load_controller("controllers/ctc.toml"), smooth_gait,
                     Uncertainty.case("none")).run(5)
    assert sim.steps_completed == 5
    assert sim.metrics["mean_tracking_error"] < 0.01


def test_zero_gain_controller_is_reported_as_a_fall(model, smooth_gait):
    spec = ControllerSpec(name="weak", kind="ctc", lam=1e-3)
    sim = ClosedLoop(model, spec, smooth_gait, Uncertainty.case("200")).run(10)
    assert sim.fell and sim.fall_reason
    assert sim.steps_completed < 10
    # not a loop that always falls: with its gains the same controller walks
    good = ClosedLoop(model, load_controller("controllers/ctc.toml"), smooth_gait,
                      Uncertainty.case("200")).run(10)
    assert not good.fell and good.steps_completed == 10


def test_estimated_model_is_the_scaled_model(model, smooth_gait):
    unc = Uncertainty.case("200")
    cl = ClosedLoop(model, load_controller("controllers/ctc.toml"), smooth_gait, unc,
                    SimulationSettings(compile=False))
    p, e = model.params, cl.estimated.params
    np.testing.assert_allclose(e.m, np.array(p.m) * 3.0)
    np.testing.assert_allclose(e.I, np.array(p.I) * 3.0)
    np.testing.assert_allclose(e.l, np.array(p.l) * 1.1)
    np.testing.assert_allclose(e.d, np.array(p.d) * 1.1)
    q = smooth_gait.q[3]
    assert not np.allclose(np.array(cl.estimated.mass_matrix(q)), np.array(model.mass_matrix(q)))


@pytest.mark.parametrize("path", ["controllers/ctc.toml", "controllers/smc.toml",
                                  "controllers/smc-robust.toml"])
def test_controller_files_validate(path):
    spec = load_controller(path)
    assert spec.kind in ("ctc", "smc") and spec.lam > 0


@pytest.mark.parametrize("data,key", [
    ({"controller": {"kind": "pid", "lambda": 1.0}}, "controller.kind"),
    ({"controller": {"kind": "ctc"}}, "controller.lambda"),
    ({"controller": {"kind": "ctc", "lambda": -3.0}}, "controller.lambda"),
    ({"controller": {"kind": "smc", "lambda": 1.0, "eta": [1, 2]}}, "controller.eta"),
    ({"controller": {"kind": "smc", "lambda": 1.0}, "uncertainty": {"case": "huge"}},
     "uncertainty.case"),
    ({"controller": {"kind": "ctc", "lambda": 1.0, "gain": 2}}, "controller.gain"),
])
def test_bad_controller_tables(data, key):
    from gaitopt import SpecError
    with pytest.raises(SpecError) as err:
        parse_controller(data, "bad.toml")
    assert key in str(err.value) and "bad.toml" in str(err.value)


def test_each_parameter_group_is_scaled_by_its_own_error(model, smooth_gait):
    """Distinct e_m, e_I, e_l, e_d: a swap of any two (inertias scaled by e_m, say) fails."""
    unc = Uncertainty("custom", e_m=0.1, e_I=0.3, e_l=0.05, e_d=-0.02)
    cl = ClosedLoop(model, load_controller("controllers/ctc.toml"), smooth_gait, unc,
                    SimulationSettings(compile=False))
    p, e = model.params, cl.estimated.params
    np.testing.assert_allclose(e.m, np.array(p.m) * 1.1, rtol=1e-15)
    np.testing.assert_allclose(e.I, np.array(p.I) * 1.3, rtol=1e-15)
    np.testing.assert_allclose(e.l, np.array(p.l) * 1.05, rtol=1e-15)
    np.testing.assert_allclose(e.d, np.array(p.d) * 0.98, rtol=1e-15)
    # and the estimated mass matrix is the model built from them (§4.3's ΔD11 by hand:
    # D11 = I1 + m1 d1² + (m2..m5) l1² + ... is linear in I1, so ∂D11/∂I1 = 1)
    q = smooth_gait.q[3]
    bumped = _with_first_inertia(p, p.I[0] * 1.3)
    d11 = float(np.array(bumped.mass_matrix(q))[0, 0] - np.array(model.mass_matrix(q))[0, 0])
    assert d11 == pytest.approx(0.3 * p.I[0], rel=1e-9)


def _with_first_inertia(params, I0):
    from dataclasses import replace
    from gaitopt import BipedModel
    return BipedModel(replace(params, I=(I0, *params.I[1:])))


def test_sliding_surface_and_torque_by_hand(model, rng):
    """The SMC law's r and τ against eq. (4.12) and (4.17) written out in NumPy, with a
    nonzero integral state z and an estimate that differs from the true model."""
    from gaitopt.control import control_law
    spec = parse_controller({"controller": {"kind": "smc", "lambda": 7.0, "alpha": 0.3,
                                            "eta": [11.0, 12.0, 13.0, 14.0, 15.0]}}, "smc.toml")
    law = control_law(spec, model)
    q, dq, z = rng.uniform(-0.3, 0.3, 5), rng.uniform(-1, 1, 5), rng.uniform(-0.05, 0.05, 5)
    qd, dqd, ddqd = rng.uniform(-0.3, 0.3, 5), rng.uniform(-1, 1, 5), rng.uniform(-3, 3, 5)
    tau, dz, r = (np.array(v).ravel() for v in law(q, dq, z, qd, dqd, ddqd))
    lam, e, de = 7.0, q - qd, dq - dqd
    r_hand = de + 2 * lam * e + lam ** 2 * z
    np.testing.assert_allclose(r, r_hand, atol=1e-12)
    np.testing.assert_allclose(dz, e, atol=1e-14)
    D = np.array(model.mass_matrix(q))
    hG = np.array(model.inverse_dynamics(q, dq, np.zeros(5))).ravel()     # h + G
    tau_hand = D @ (ddqd - 2 * lam * de - lam ** 2 * e) + hG - np.r_[11:16] * np.tanh(0.3 * r_hand)
    np.testing.assert_allclose(tau, tau_hand, rtol=1e-10, atol=1e-9)
