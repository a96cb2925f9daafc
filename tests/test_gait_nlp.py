"""The periodic-gait NLP: a small gait converges and passes independent checks; a toy problem
with a known optimum; infeasible problems fail loudly.

Tolerances: periodicity through impact + relabel 1e-8 (Ipopt tol 1e-8); re-simulation of the
optimised torques with CVODES to 2e-2 rad over one step (N = 12 Hermite-Simpson).
"""
import casadi as ca
import numpy as np
import pytest

from gaitopt.app.cli import main
from gaitopt.nlp.collocation import CollocationLayout
from gaitopt.app.spec import parse_problem
from gaitopt.nlp.guess import interpolated_guess
from gaitopt.nlp.solve import solve_problem

SMALL = {"problem": {"kind": "dynamic", "name": "small"},
         "nlp": {"intervals": 12, "scheme": "hermite_simpson", "step_length": 0.3,
                 "period_min": 0.3, "period_max": 1.2, "knee_min": 0.02,
                 "ipopt": {"compile": "off"}, "verify_residual": 0.2,
                 "initial_guess": {"period": 0.6}}}


@pytest.fixture(scope="module")
def small(model):
    spec = parse_problem(SMALL, "small.toml")
    return solve_problem(spec, model)


def test_small_gait_converges_and_passes_checks(small, model):
    nlp, res = small
    assert res.ipopt_status == "Solve_Succeeded"
    assert res.verification.passed, res.verification.failures
    assert res.verification.periodicity_error < 1e-8
    g = res.gait
    assert g.step_length == pytest.approx(0.3, abs=1e-8)
    assert abs(g.foot[-1, 1]) < 1e-8
    assert g.q[:, [1, 4]].min() >= 0.02 - 1e-8
    assert res.verification.impulse_normal > 0 and res.verification.old_stance_foot_vy >= -1e-9


def test_periodic_through_impact_by_the_model_functions(small, model):
    """Independent of the NLP's constraints: transition() of the final state is the start."""
    g = small[1].gait
    q_next, dq_next = (np.array(v).ravel() for v in model.transition(g.q[-1], g.dq[-1]))
    np.testing.assert_allclose(q_next, g.q[0], atol=1e-8)
    np.testing.assert_allclose(dq_next, g.dq[0], atol=1e-7)


def interval_defect(nlp, res, model):
    """Multiple-shooting check with CVODES: from the collocation state at the start of each
    mesh interval, integrate the forward dynamics under the scheme's torque interpolant and
    compare with the next mesh node; the largest angle error [rad]."""
    fine, g = res.gait.info, res.gait
    t_f, tau_f = fine["t_fine"], fine["tau_fine"]
    x = ca.SX.sym("x", 10)
    u = ca.SX.sym("u", 5)
    dt = ca.SX.sym("dt")
    ode = dt * ca.vertcat(x[5:], model.forward_dynamics(x[:5], x[5:], u))
    step = ca.integrator("resim", "cvodes", {"x": x, "p": ca.vertcat(u, dt), "ode": ode},
                         0.0, 1.0, {"abstol": 1e-11, "reltol": 1e-11})
    N, refine = nlp.layout.n_intervals, 10
    worst = 0.0
    for k in range(N):
        i0 = nlp.layout.node_index(k)
        xk = np.r_[g.q[i0], g.dq[i0]]
        for j in range(k * refine, (k + 1) * refine):
            tau_mid = 0.5 * (tau_f[j] + tau_f[j + 1])
            xk = np.array(step(x0=xk, p=np.r_[tau_mid, t_f[j + 1] - t_f[j]])["xf"]).ravel()
        worst = max(worst, np.abs(xk[:5] - g.q[nlp.layout.node_index(k + 1)]).max())
    return worst


def test_resimulated_dynamics_converge_with_the_mesh(small, model):
    """Re-simulating the optimised torques interval by interval reproduces the gait, with an
    error that falls at second order when the mesh is refined from 12 to 24 intervals
    (observed 4.0x; asserted > 3x: the replay holds the torque piecewise constant on the
    fine grid, which limits it to O(h^2)).  Replaying the torques open loop over the whole step would be
    meaningless: the walker is unstable and any error grows."""
    d12 = interval_defect(*small, model)
    spec = parse_problem({**SMALL, "nlp": {**SMALL["nlp"], "intervals": 24}}, "small24.toml")
    d24 = interval_defect(*solve_problem(spec, model), model)
    assert d24 < d12 / 3
    assert d24 < 1e-2


def test_toy_minimum_energy_double_integrator():
    """min ∫u² dt, x'' = u, x(0) = 0, x(1) = 1, x'(0) = x'(1) = 0: u* = 6 - 12 t, J* = 12.
    Solved with the same layout (q0 as position, ddq0 as u) and checked against the closed form."""
    L = CollocationLayout(10, "hermite_simpson")
    w = ca.MX.sym("w", L.n_w)
    V = L.unpack(w)
    T = 1.0
    X = ca.vertcat(V["q"], V["dq"])
    F = ca.vertcat(V["dq"], V["ddq"])
    g = [ca.vec(e) for e in L.collocation_equations(T, X, F)]
    g += [V["q"][0, 0], V["q"][0, -1] - 1, V["dq"][0, 0], V["dq"][0, -1]]
    c = ca.DM(L.quadrature_weights())
    J = T * ca.mtimes(V["ddq"][0, :] ** 2, c)
    S = ca.nlpsol("toy", "ipopt", {"x": w, "f": J, "g": ca.vertcat(*g)},
                  {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes"}})
    r = S(x0=np.zeros(L.n_w), lbg=0, ubg=0)
    assert float(r["f"]) == pytest.approx(12.0, rel=1e-9)
    vals = L.unpack(np.array(r["x"]).ravel())
    t = L.point_fractions()
    np.testing.assert_allclose(vals["ddq"][:, 0], 6 - 12 * t, atol=1e-7)


@pytest.mark.parametrize("extra", [
    "step_length = 2.0\n",                      # longer than the legs reach
    "step_length = 0.5\ntorque_max = 0.5\n",    # reachable, but not with 0.5 N m
], ids=["step_2m", "weak_torques"])
def test_infeasible_problem_reports_ipopt_status_and_worst_constraint(extra, tmp_path, capsys):
    """Ipopt's status and the worst-violated constraint are reported in one line, exit code
    1, no traceback, nothing written as if it were a solution."""
    prob = tmp_path / "bad.toml"
    prob.write_text('[problem]\nkind = "dynamic"\n[nlp]\nintervals = 8\n' + extra +
                    '[nlp.ipopt]\ncompile = "off"\nmax_iter = 200\n')
    out = tmp_path / "out"
    rc = main(["optimize", str(prob), "--out", str(out), "-q"])
    err = capsys.readouterr().err
    assert rc == 1
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "Ipopt" in err and "worst-violated constraint" in err
    assert not (out / "summary.json").exists()


@pytest.mark.slow          # 3 s: three solves; CI runs the slow checks too
def test_objective_weights_are_parameters_and_continuation_lowers_the_work(model):
    """One built NLP serves other objective weights: solve_problem's torque-squared first
    stage, continued to positive work, ends with no more positive work than that first
    stage (same NLP, same constraints), and still passes the independent checks."""
    from gaitopt.nlp.guess import initial_guess
    spec = parse_problem({**SMALL, "nlp": {**SMALL["nlp"], "friction_margin": 0.4,
                                           "objective": {"positive_work": 1.0,
                                                         "torque_squared": 0.05}}}, "work.toml")
    nlp, res = solve_problem(spec, model)
    assert res.verification.passed, res.verification.failures
    assert res.ipopt_status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    first = nlp.solve(initial_guess(nlp, spec), weights={"torque_squared": 1.0})
    work_first = nlp.objective_terms(first.w)["positive_work"]
    assert nlp.objective_terms(res.w)["positive_work"] <= work_first + 1e-6
    assert nlp.targets()[3:].tolist() == [0.05, 1.0, 0.0, 0.0, 0.0]


def test_constant_energy_nlp_converges_with_exact_positive_energy(model):
    """The constraint-function kind at the fast thesis speed, on a small mesh: converges; S1-S4
    hold at every point; every epigraph slack equals the positive part of the power it bounds
    (1e-6 W relative to the peak power), so the optimised objective is the exact input; the
    input lies between the net energy gain (no dissipation can lower it) and the torque-squared
    stage's input; the energy windows account for all of it."""
    from gaitopt.app.results import energy_input_windows
    spec = parse_problem({"problem": {"kind": "constraint_functions", "name": "ce"},
                          "design": {"speed": 1.4502, "knee_bias": 0.1, "lambda": -5.99},
                          "nlp": {"intervals": 12, "period_min": 0.30, "period_max": 0.34,
                                  "torque_max": 3000.0, "joint_speed_max": 40.0,
                                  "friction": 2.0, "start_from_rest": True,
                                  "periodic_velocity": False,
                                  "objective": {"positive_energy": 1.0, "torque_squared": 0.01,
                                                "energy_rate_squared": 0.001},
                                  "ipopt": {"compile": "off", "jacobian_regularization": True},
                                  "initial_guess": {"source": "design",
                                                    "problem": "problems/thesis-case4.toml"}}},
                         "ce.toml")
    nlp, res = solve_problem(spec, model)
    assert res.ipopt_status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert res.verification.passed, res.verification.failures
    v = nlp.layout.unpack(res.w)
    power = np.sum(v["tau"] * v["dq"], axis=1)
    assert np.abs(v["slack"][:, 0] - np.maximum(power, 0)).max() < 1e-6 * np.abs(power).max()
    g = res.gait
    theta3 = g.q[:, 0] - g.q[:, 1] - g.q[:, 2]
    assert np.abs(theta3).max() < 1e-8 and np.abs(g.q[:, 1] - 0.1).max() < 1e-8
    xc3 = np.array(model.torso_com(g.q.T))[0]
    assert np.abs(2 * xc3 - g.foot[:, 0]).max() < 1e-8
    # S2 from rest: the torso's speed (its COM's Jacobian times dq, not the NLP's row)
    # is Vp (1 - e^{λt}) at every mesh point
    import casadi as ca
    qs = ca.SX.sym("q", 5)
    J = ca.Function("J", [qs], [ca.jacobian(model.torso_com(qs)[0], qs)])
    vc3 = np.array([float(J(q) @ dq) for q, dq in zip(g.q, g.dq)])
    np.testing.assert_allclose(vc3, 1.4502 * (1 - np.exp(-5.99 * g.t)), atol=1e-6)
    terms = nlp.objective_terms(res.w)
    first = res.first_stage
    assert terms["positive_energy"] < nlp.objective_terms(first.w)["positive_energy"] - 1.0
    assert terms["positive_energy"] >= g.V[-1] - g.V[0] - 1e-6
    win = energy_input_windows(g.info["t_fine"], g.info["tau_fine"], g.info["dq_fine"])
    assert win["positive_input"] == pytest.approx(terms["positive_energy"], rel=2e-3)
    assert win["in_listed_windows"] == pytest.approx(win["positive_input"], rel=2e-2)
    for w in win["windows"]:
        assert sum(w["joint_work"]) == pytest.approx(w["energy"], rel=1e-2, abs=1e-3)


def test_energy_input_windows_of_a_known_power_profile():
    """dV/dt = sin(2πt) on [0, 2]: 2/π in (two windows of 1/π), 2/π out."""
    from gaitopt.app.results import energy_input_windows
    t = np.linspace(0, 2, 4001)
    tau = np.zeros((t.size, 5))
    tau[:, 3] = np.sin(2 * np.pi * t)
    win = energy_input_windows(t, tau, np.ones_like(tau))
    assert win["positive_input"] == pytest.approx(2 / np.pi, rel=1e-6)
    assert win["removed"] == pytest.approx(2 / np.pi, rel=1e-6)
    assert len(win["windows"]) == 2
    for w, start in zip(win["windows"], (0.0, 1.0)):
        assert w["energy"] == pytest.approx(1 / np.pi, rel=1e-5)
        assert w["t_start"] == pytest.approx(start, abs=1e-3)
        assert w["t_end"] == pytest.approx(start + 0.5, abs=1e-3)
        assert w["joint_work"][3] == pytest.approx(w["energy"], rel=1e-5)


@pytest.mark.parametrize("objective", [{"torque_squared": 1.0},
                                       {"positive_energy": 1.0, "energy_rate_squared": 0.1,
                                        "positive_work": 0.5}])
def test_pointwise_derivatives_equal_casadis(model, rng, objective):
    """The derivatives assembled from per-point SX derivatives (gaitopt.pointwise) equal
    CasADi's own derivatives of the same NLP at a random point with random multipliers:
    objective gradient, constraint Jacobian and the upper triangle of the Lagrangian
    Hessian, to 1e-9 relative to the largest entry; in process and with the point
    functions compiled."""
    from gaitopt.nlp.problem import GaitNLP
    spec = parse_problem({**SMALL, "nlp": {**SMALL["nlp"], "intervals": 4,
                                           "objective": objective}}, "d.toml")
    nlps = {}
    for mode, compile_ in (("pointwise", "fast"), ("pointwise", "off"), ("automatic", "off")):
        s = parse_problem({**SMALL, "nlp": {**SMALL["nlp"], "intervals": 4,
                                            "objective": objective,
                                            "ipopt": {"compile": compile_,
                                                      "derivatives": mode}}}, "d.toml")
        nlps[mode, compile_] = GaitNLP(model, s.nlp, s.kind)
    b = nlps["automatic", "off"]
    for a in (nlps["pointwise", "off"], nlps["pointwise", "fast"]):
        _assert_same_derivatives(a, b, rng)
    assert spec.nlp.ipopt.derivatives == "pointwise"


def _assert_same_derivatives(a, b, rng):
    w = interpolated_guess(a, 0.3, 0.6) + 0.05 * rng.normal(size=a.layout.n_w)
    p = a.targets()
    lam_g = rng.normal(size=a.lbg.size)
    for name, args in (("nlp_grad_f", (w, p)), ("nlp_jac_g", (w, p)),
                       ("nlp_hess_l", (w, p, 0.7, lam_g))):
        fa, fb = a.solver.get_function(name), b.solver.get_function(name)
        outa, outb = fa(*args), fb(*args)
        outa = outa if isinstance(outa, (list, tuple)) else [outa]
        outb = outb if isinstance(outb, (list, tuple)) else [outb]
        for xa, xb in zip(outa, outb):
            xa, xb = np.array(ca.DM(xa)), np.array(ca.DM(xb))
            scale = max(np.abs(xb).max(), 1.0)
            assert np.abs(xa - xb).max() <= 1e-9 * scale, name


@pytest.mark.slow
def test_benchmark_walk_04m_is_periodic_and_never_hyperextends(model):
    """The full benchmark problem (N = 40, as shipped): periodic through impact + relabel to
    1e-8, knees >= 0 at the points and >= -1e-5 rad between them (fine grid), 0.4 m steps,
    verified.  Run with ``python -m pytest -m slow``."""
    from gaitopt.app.spec import load_problem
    spec = load_problem("problems/walk-0.4m.toml")
    nlp, res = solve_problem(spec, model)
    assert res.ipopt_status == "Solve_Succeeded" and res.success
    assert res.verification.periodicity_error < 1e-8
    assert res.gait.q[:, [1, 4]].min() >= -1e-9
    assert res.verification.knee_min >= -1e-5
    assert res.gait.step_length == pytest.approx(0.4, abs=1e-8)


def test_period_bounds_per_solve_leave_the_built_problem_alone(small):
    """``solve(period=...)`` pins T for that solve only: the pinned solve ends inside the
    new bounds, verified, and the problem's own bounds are unchanged afterwards."""
    nlp, res = small
    lbx0, ubx0 = nlp.lbx.copy(), nlp.ubx.copy()
    T = res.gait.step_period + 0.05
    pinned = nlp.solve(res.w, period=(T - 1e-4, T + 1e-4))
    assert pinned.ipopt_status == "Solve_Succeeded" and pinned.success
    assert abs(pinned.gait.step_period - T) <= 1e-4 + 1e-9
    np.testing.assert_array_equal(nlp.lbx, lbx0)
    np.testing.assert_array_equal(nlp.ubx, ubx0)


def test_benchmark_on_a_coarse_mesh_keeps_knees_and_foot_between_points(model):
    """walk-0.4m on 16 intervals (the default suite's cheap version of the slow benchmark):
    verified, knees never bent backward by more than 1 mrad and the swing foot never more
    than 1 mm below ground on the 10x interpolant (between the mesh points).  The dynamics
    residual between points falls 4x per mesh doubling (tested above): 2 N m on 40
    intervals is about 12 N m on 16, so this coarse mesh is verified at 15 N m."""
    from gaitopt.app.spec import load_problem
    spec = load_problem("problems/walk-0.4m.toml", ["nlp.intervals=16", 'nlp.ipopt.compile="off"',
                                                    "nlp.verify_residual=0.15"])
    _, res = solve_problem(spec, model)
    assert res.success, res.verification.failures
    q = np.asarray(res.gait.info["q_fine"])
    assert min(q[:, 1].min(), q[:, 4].min()) > -1e-3
    feet = np.array(model.swing_foot(q.T))[1]
    n = len(feet) // (10 * 16)
    assert feet[max(2, n):-max(2, n)].min() > -1e-3
    assert res.verification.periodicity_error < 1e-8
