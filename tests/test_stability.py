"""Orbital stability: the step map's fixed point and Floquet multipliers (thesis §5.3's
controllers on a periodic NLP reference).  The Jacobian comes from sensitivities through
the generated loop, the event time and the impact; it is checked against central
differences of P, and the multipliers against simulated perturbed starts."""
import numpy as np
import pytest

from gaitopt.analysis.stability import analyse, perturbed_convergence
from gaitopt.analysis.step_map import StepMap
from gaitopt.app.cli import main
from gaitopt.app.spec import parse_problem
from gaitopt.control import ClosedLoop, ControllerSpec, SimulationSettings, Uncertainty
from gaitopt.core.errors import SolverError
from gaitopt.nlp.solve import solve_problem
from test_control import SMOOTH


@pytest.fixture(scope="module")
def gait(model):
    """The smooth test gait on 24 intervals: its interpolated reference is consistent
    enough (dynamics residual between points 0.27 N m) for the exact-model checks."""
    problem = {**SMOOTH, "nlp": {**SMOOTH["nlp"], "intervals": 24}}
    _, res = solve_problem(parse_problem(problem, "smooth24.toml"), model)
    assert res.success
    return res.gait


def step_map(model, gait, lam=5.0, case="none", **settings):
    cl = ClosedLoop(model, ControllerSpec(name=f"ctc{lam:g}", kind="ctc", lam=lam), gait,
                    Uncertainty.case(case), SimulationSettings(**settings))
    return StepMap(cl, compile=False)


@pytest.fixture(scope="module")
def soft(model, gait):
    P = step_map(model, gait, 5.0)
    return P, analyse(P, fd_step=1e-5)


def test_sensitivity_jacobian_equals_central_differences(soft):
    _, res = soft
    assert res.fd_check_relative_error < 1e-4
    assert np.abs(res.jacobian).max() > 1e-3               # a Jacobian worth checking


def test_the_image_of_the_map_lies_on_the_post_impact_manifold(soft):
    """nᵀ DP = 0 for the manifold's normal n: one structural zero multiplier, removed."""
    P, res = soft
    n = P.section_normal(res.fixed_point)
    assert np.abs(n @ res.jacobian).max() < 1e-9 * np.abs(res.jacobian).max()
    assert abs(res.trivial_multiplier) < 1e-9 and len(res.multipliers) == 9
    full = np.sort(np.abs(np.linalg.eigvals(res.jacobian)))
    np.testing.assert_allclose(full[1:], np.sort(np.abs(res.multipliers)), rtol=1e-6,
                               atol=1e-12)


@pytest.mark.slow          # 6 s: six stability analyses; CI runs the slow checks too
def test_multipliers_shrink_as_lambda_grows_and_newton_finds_an_unstable_cycle(model, gait,
                                                                               soft):
    rho = {5.0: soft[1].spectral_radius}
    for lam in (2.0, 10.0):
        r = analyse(step_map(model, gait, lam), fd_step=None)
        assert r.fixed_point_residual < 1e-9
        rho[lam] = r.spectral_radius
    assert rho[2.0] > rho[5.0] > rho[10.0]
    assert rho[2.0] > 1                # soft: an unstable fixed point, found by Newton
    assert rho[5.0] < 1


def test_predicted_rate_matches_simulated_perturbed_starts(soft):
    """Small perturbations in the section's tangent space, walked step by step, shrink as
    DP^k δ predicts (the multipliers come in complex pairs of nearly equal modulus, so
    the prediction is compared vector by vector, not through one rate); over many steps
    the rate is the spectral radius."""
    from scipy.linalg import null_space
    P, res = soft
    B = null_space(P.section_normal(res.fixed_point)[None, :])
    rng = np.random.default_rng(3)
    for _ in range(2):
        d = B @ rng.normal(size=9)
        d *= 1e-5 / np.abs(d).max()
        x, pred = res.fixed_point + d, d
        for k in range(5):
            x, pred = P(x, jacobian=False).x_plus, res.jacobian @ pred
            err = x - res.fixed_point
            assert np.abs(err - pred).max() < 0.05 * np.abs(pred).max() + 1e-10
    walked = perturbed_convergence(P, res, size=1e-3, starts=1, steps=8)[0]
    assert len(walked) == 9 and walked[-1] < walked[0] * 1e-4       # it converges


@pytest.mark.slow          # several seconds; CI runs the slow checks too
def test_fixed_point_with_continuous_torque_is_near_the_reference_and_moves_with_T_f(model,
                                                                                      gait):
    """Exact model, λ = 80: applied continuously, the fixed point is the reference's start
    up to the reference interpolant's own inconsistency (1e-2 here, on 24 intervals); held
    over T_f it moves away from the continuous one by O(T_f): halving T_f halves it."""
    cont = analyse(step_map(model, gait, 80.0, hold=False), fd_step=None)
    assert cont.distance_from_reference < 2e-2
    moved = []
    for Tf in (0.002, 0.001):
        spec = ControllerSpec(name="ctc80", kind="ctc", lam=80.0, control_period=Tf)
        cl = ClosedLoop(model, spec, gait, Uncertainty.case("none"))
        held = analyse(StepMap(cl, compile=False), fd_step=None)
        moved.append(float(np.abs(held.fixed_point - cont.fixed_point).max()))
    assert 1.6 < moved[0] / moved[1] < 2.5
    assert moved[0] < 0.1


@pytest.mark.slow          # 7 s with an empty compile cache; CI runs the slow checks too
def test_a_controller_that_cannot_walk_has_no_fixed_point(model, gait, tmp_path, capsys):
    """λ → 0 with a wrong model (200 %): the feed-forward alone cannot walk."""
    with pytest.raises(SolverError, match="no fixed point"):
        analyse(step_map(model, gait, 1e-3, "200"), fd_step=None)
    bad = tmp_path / "weak.toml"
    bad.write_text('[controller]\nkind = "ctc"\nlambda = 0.001\n[uncertainty]\ncase = "200"\n')
    gait_file = tmp_path / "g"
    from gaitopt.app import io
    io.write_gait(gait_file / "gait.npz", gait)
    out = tmp_path / "out"
    rc = main(["stability", str(bad), "--gait", str(gait_file / "gait.npz"), "--out", str(out),
               "-q"])
    err = capsys.readouterr().err
    assert rc == 1 and "no fixed point" in err and "Traceback" not in err
    assert not out.exists()


@pytest.mark.slow          # 10 s with an empty compile cache; CI runs the slow checks too
def test_stability_cli_writes_the_contract_keys(model, gait, tmp_path):
    import json
    from gaitopt.app import io
    io.write_gait(tmp_path / "g" / "gait.npz", gait)
    out = tmp_path / "P"
    assert main(["stability", "controllers/smc-robust.toml", "--gait",
                 str(tmp_path / "g" / "gait.npz"),
                 "--uncertainty", "40", "--out", str(out), "-q"]) == 0
    s = json.loads((out / "summary.json").read_text())
    for key in ("fixed_point", "fixed_point_residual", "multipliers", "spectral_radius",
                "stable", "step_period", "step_length", "jacobian_method", "wall_time_s",
                "fd_check_relative_error"):
        assert key in s
    assert s["jacobian_method"] == "sensitivity" and len(s["fixed_point"]) == 10
    assert s["stable"] == (s["spectral_radius"] < 1)
    assert np.load(out / "stability.npz")["jacobian"].shape == (10, 10)
    assert (out / "multipliers.png").stat().st_size > 0


def test_the_difference_check_reads_sensibly_for_any_jacobian(soft):
    """A Jacobian far above the differences' disagreement is checked relative to its
    largest entry; one below their resolution (CTC's 1e-18) is said to be unresolved,
    not 'off by 4e9'."""
    from dataclasses import replace as _replace
    from gaitopt.app.results import fd_check_text
    _, res = soft
    assert res.fd_check_scale == pytest.approx(np.abs(res.jacobian).max())
    assert res.fd_check_resolved
    assert f"{res.fd_check_relative_error:.1e} of the largest entry" in fd_check_text(res)
    tiny = _replace(res, jacobian=res.jacobian * 1e-18, fd_check_scale=res.fd_check_scale * 1e-18,
                    fd_check_relative_error=res.fd_check_absolute_error / (res.fd_check_scale * 1e-18))
    assert tiny.fd_check_resolved is False
    text = fd_check_text(tiny)
    assert "below what differences of that step resolve" in text and "e+" not in text.split(";")[1]
    assert _replace(res, fd_check_absolute_error=None).fd_check_resolved is None
