"""Hybrid zero dynamics: Bezier virtual constraints, the IO law, the HZD NLP on RABBIT, the
restricted Poincaré map against the closed loop and the full multipliers.

Each property is checked by another expression than the code under test: Bernstein
polynomials and the phase angle written out in NumPy, finite differences for the
decoupling matrix, the model's forward and inverse dynamics for the laws.  Tolerances: exact
identities 1e-9, the NLP's manifold 1e-6 (the issue's), the step-to-step decay against the
restricted map's slope 3 %.
"""
from __future__ import annotations

from math import comb

import numpy as np
import pytest

from gaitopt.analysis.stability import analyse
from gaitopt.analysis.step_map import StepMap
from gaitopt.app.spec import load_problem
from gaitopt.control import ClosedLoop, ControllerSpec, SimulationSettings, Uncertainty
from gaitopt.hzd.restricted_map import restricted_map_of_gait
from gaitopt.hzd.virtual_constraints import (B_ACTUATED, bezier, fit_bezier,
                                             virtual_constraints)
from gaitopt.model.biped import BipedModel
from gaitopt.model.params import BipedParams
from gaitopt.nlp.solve import solve_problem
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
IO = ControllerSpec(name="hzd-io", kind="hzd_io", lam=1.0, kp=1.0, kd=2.0, epsilon=0.05,
                    control_period=0.001)


def bernstein(alpha, s):
    M = alpha.shape[1] - 1
    return np.array([sum(alpha[j, k] * comb(M, k) * s ** k * (1 - s) ** (M - k)
                         for k in range(M + 1)) for j in range(alpha.shape[0])])


def phase_by_hand(params, q):
    """The stance-foot-to-hip angle from the link geometry: θ1 = q0, θ2 = q0 - q1."""
    l1, l2 = params.l[0], params.l[1]
    x = l1 * np.sin(q[0]) + l2 * np.sin(q[0] - q[1])
    y = l1 * np.cos(q[0]) + l2 * np.cos(q[0] - q[1])
    return np.arctan2(x, y)


@pytest.fixture(scope="module")
def rabbit():
    return BipedModel(BipedParams.rabbit())


@pytest.fixture(scope="module")
def vc(rabbit):
    return virtual_constraints(rabbit, 5)


@pytest.fixture(scope="module")
def hzd_gait(rabbit):
    spec = load_problem(ROOT / "problems" / "hzd-rabbit.toml")
    _, res = solve_problem(spec, rabbit)
    assert res.success, res.verification.failures
    return res.gait


# ------------------------------------------------------------------ Bezier
def test_bezier_endpoints_and_derivative_identities(rng):
    alpha = rng.normal(size=(4, 6))
    assert np.allclose(bezier(alpha, 0.0), alpha[:, 0]) and np.allclose(bezier(alpha, 1.0),
                                                                         alpha[:, -1])
    for s in (0.0, 0.3, 1.0):
        h = 1e-6
        fd = (bernstein(alpha, min(s + h, 1)) - bernstein(alpha, max(s - h, 0))) / (
            min(s + h, 1) - max(s - h, 0))
        d_coef = 5 * (alpha[:, 1:] - alpha[:, :-1])
        assert np.allclose(bernstein(d_coef, s), fd, atol=1e-6)
    assert np.allclose(5 * (alpha[:, 1] - alpha[:, 0]), bernstein(5 * np.diff(alpha), 0.0))
    s = np.linspace(0, 1, 40)
    assert np.allclose(fit_bezier(s, bernstein(alpha, s).T, 5), alpha, atol=1e-9)


def test_outputs_phase_and_decoupling_by_other_expressions(rabbit, vc, rng):
    alpha, tr = rng.normal(scale=0.3, size=(4, 6)), np.array([-0.3, 0.3])
    for _ in range(3):
        q, dq = rng.normal(scale=0.3, size=5), rng.normal(size=5)
        th = phase_by_hand(rabbit.params, q)
        assert abs(float(vc.phase(q)) - th) < 1e-12
        s = (th - tr[0]) / (tr[1] - tr[0])
        y = np.array(vc.outputs(q, dq, alpha, tr)[0]).ravel()
        assert np.allclose(y, q[1:] - bernstein(alpha, s), atol=1e-12)
        # decoupling matrix = (∂y/∂q) D⁻¹ B, ∂y/∂q by central differences
        J = np.zeros((4, 5))
        for i in range(5):
            e = np.eye(5)[i] * 1e-6
            J[:, i] = (np.array(vc.outputs(q + e, dq, alpha, tr)[0]).ravel()
                       - np.array(vc.outputs(q - e, dq, alpha, tr)[0]).ravel()) / 2e-6
        D = np.array(rabbit.mass_matrix(q))
        A = np.array(vc.lie(q, dq, alpha, tr)[1])
        assert np.allclose(A, J @ np.linalg.solve(D, B_ACTUATED), atol=1e-7)


def test_io_law_gives_the_linear_output_dynamics_and_no_ankle_torque(rabbit, vc, rng):
    """With τ from the law in the model's forward dynamics, ÿ = -kp/ε² y - kd/ε ẏ."""
    alpha, tr = rng.normal(scale=0.3, size=(4, 6)), np.array([-0.3, 0.3])
    kp, kd, eps = 1.0, 2.0, 0.1
    for _ in range(3):
        q, dq = rng.normal(scale=0.3, size=5), rng.normal(size=5)
        tau = np.array(vc.io_law(q, dq, alpha, tr, [kp, kd, eps])).ravel()
        assert tau[0] == 0.0
        ddq = np.array(rabbit.forward_dynamics(q, dq, tau)).ravel()
        y, dy = (np.array(v).ravel() for v in vc.outputs(q, dq, alpha, tr)[:2])
        ddy = np.array(vc.output_acceleration(q, dq, ddq, alpha, tr)).ravel()
        assert np.allclose(ddy, -kp / eps ** 2 * y - kd / eps * dy, atol=1e-7)
        # the zero dynamics: ÿ = 0 and τ0 = 0 in the inverse dynamics
        ddz, u = (np.array(v).ravel() for v in vc.zero_dynamics(q, dq, alpha, tr))
        assert np.abs(np.array(vc.output_acceleration(q, dq, ddz, alpha, tr))).max() < 1e-8
        tau_z = np.array(rabbit.inverse_dynamics(q, dq, ddz)).ravel()
        assert abs(tau_z[0]) < 1e-8 and np.allclose(tau_z[1:], u, atol=1e-8)


# ------------------------------------------------------------------ the HZD NLP
@pytest.mark.slow          # 7 s with the HZD gait's solve; CI runs the slow checks too
def test_hzd_gait_lies_on_its_manifold_and_is_invariant_through_the_impact(rabbit, hzd_gait):
    h = hzd_gait.info["hzd"]
    alpha, q, dq = h["alpha"], hzd_gait.q, hzd_gait.dq
    th = np.array([phase_by_hand(rabbit.params, qk) for qk in q])
    assert abs(th[0] - h["theta_plus"]) < 1e-12 and abs(th[-1] - h["theta_minus"]) < 1e-12
    s = (th - th[0]) / (th[-1] - th[0])
    y = q[:, 1:] - bernstein(alpha, s).T
    assert np.abs(y).max() < 1e-6
    # ẏ = q̇_a - h'(s) ṡ, ṡ by central differences of the hand-written phase
    ds = np.array([(phase_by_hand(rabbit.params, qk + 1e-7 * dqk)
                    - phase_by_hand(rabbit.params, qk - 1e-7 * dqk)) / 2e-7
                   for qk, dqk in zip(q, dq)]) / (th[-1] - th[0])
    dy = dq[:, 1:] - (bernstein(5 * np.diff(alpha), s) * ds).T
    assert np.abs(dy).max() < 1e-6
    assert np.all(hzd_gait.tau[:, 0] == 0.0)
    # the impact: the post-impact state is the gait's start, and on the manifold
    q_p, dq_p = (np.array(v).ravel() for v in rabbit.transition(q[-1], dq[-1]))
    assert np.abs(q_p - q[0]).max() < 1e-8 and np.abs(dq_p - dq[0]).max() < 1e-8
    # Bezier invariance: the first coefficients follow from the last through relabelling
    assert np.allclose(alpha[:, -1], q[-1, 1:], atol=1e-6)
    assert np.allclose(alpha[:, 0], (rabbit.R @ q[-1])[1:], atol=1e-6)
    assert h["decoupling_condition_max"] < 1e3


@pytest.mark.slow          # the HZD gait's solve; CI runs the slow checks too
def test_a_solved_gait_knows_its_robot(rabbit, hzd_gait):
    """A closed loop built on the in-memory gait walks RABBIT, not the default preset."""
    from gaitopt.app.workflows import gait_model
    assert gait_model(hzd_gait).params == rabbit.params


@pytest.mark.slow          # the HZD gait's solve; CI runs the slow checks too
def test_restricted_map_is_affine_with_the_gait_as_its_fixed_point(rabbit, hzd_gait):
    r = restricted_map_of_gait(rabbit, hzd_gait)
    assert r.affinity_error < 1e-9 and r.manifold_error < 1e-6
    assert 0 < r.slope < 1 and r.stable
    assert abs(r.fixed_point - r.gait_zeta) < 1e-3 * r.gait_zeta
    assert abs(r.step_period - hzd_gait.step_period) < 1e-3


@pytest.mark.slow          # several seconds; CI runs the slow checks too
def test_io_controller_walks_50_steps_and_decays_at_the_restricted_slope(rabbit, hzd_gait):
    r = restricted_map_of_gait(rabbit, hzd_gait)
    cl = ClosedLoop(rabbit, IO, hzd_gait, Uncertainty.case("none"),
                    SimulationSettings(steps=50))
    sim = cl.run()
    assert sim.steps_completed == 50 and not sim.fell
    assert np.abs(sim.tau[:, 0]).max() == 0.0
    change = np.array(sim.metrics["heel_strike_state_change"])
    ratios = change[2:8] / change[1:7]
    assert np.all(np.abs(ratios - r.slope) < 0.03 * r.slope), (ratios, r.slope)
    # the full multipliers: the restricted slope and near-zero ones
    res = analyse(StepMap(cl, compile=False), fd_step=None)
    mags = np.sort(np.abs(res.multipliers))[::-1]
    assert abs(mags[0] - r.slope) < 0.01 and mags[1] < 1e-2


@pytest.mark.parametrize("text, key", [
    ('[controller]\nkind = "ctc"\nlambda = 5.0\nkp = 2.0\n', "controller.kp"),
    ('[controller]\nkind = "hzd_io"\nepsilon = -1.0\n', "controller.epsilon"),
])
def test_bad_hzd_controller_files_name_the_key(tmp_path, text, key, capsys):
    from gaitopt.app.cli import main
    f = tmp_path / "c.toml"
    f.write_text(text)
    rc = main(["simulate", str(f), "--gait", "walk-control", "--out", str(tmp_path / "o"), "-q"])
    assert rc == 2 and f"key '{key}'" in capsys.readouterr().err


def test_an_hzd_problem_with_ankle_torque_is_refused(tmp_path, capsys):
    from gaitopt.app.cli import main
    rc = main(["optimize", "hzd-rabbit", "--set", "nlp.ankle_torque=true", "--out",
               str(tmp_path / "o"), "-q"])
    assert rc == 2 and "key 'nlp.ankle_torque'" in capsys.readouterr().err


def test_hzd_io_needs_an_hzd_gait(model, capsys, tmp_path):
    from gaitopt.app.cli import main
    rc = main(["simulate", "hzd-io", "--gait", "walk-control", "--steps", "1", "--out",
               str(tmp_path / "o"), "-q"])
    assert rc == 2 and "needs an HZD gait" in capsys.readouterr().err
