"""Tests that bite, part two (issue #37): each figure checked by an expression other than the
one under test, on a case where a plausible one-token bug changes the answer.

Classes covered here: the sampling condition of the sliding-mode design (3), per-step
metrics with their first and last steps (4), the study's statistics against hand
computation (7), the stance foot's contact checks from each side (8).  Each has mutants in
tests/mutation/mutants.py that these tests kill.

Tolerances: 1e-12 relative for closed forms evaluated two ways; 1e-9 for eigenvalues by a
general (non-symmetric) solver against the symmetric one.
"""
from __future__ import annotations

import math
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from gaitopt.control.smc_design import _reference_samples, sampling_margin

ROOT = __import__("pathlib").Path(__file__).resolve().parent.parent


# ---------------------------------------------------------------- 3. sampling condition
def test_the_sampling_margin_and_radius_against_their_definitions(model, smooth24_gait):
    """margin = T_f α max_i η_i max_t λ_max(D̂⁻¹), radius = max_t ρ(T_f α D̂⁻¹ diag η): with η
    different on every joint, written out with a general eigen-solver on D⁻¹ itself and on
    the non-symmetric product (the code uses 1/λ_min(D) and a symmetric similarity)."""
    from gaitopt.control.spec import load_controller
    spec = replace(load_controller(ROOT / "controllers" / "smc.toml"), alpha=0.3)
    eta = np.array([3.0, 7.0, 20.0, 45.0, 90.0])
    got = sampling_margin(spec, model, smooth24_gait, eta)
    k = spec.control_period * spec.alpha
    q_d = _reference_samples(smooth24_gait)[0]
    inv_max = max(max(np.linalg.eigvals(np.linalg.inv(np.array(model.mass_matrix(q)))).real)
                  for q in q_d)
    radius = max(max(abs(np.linalg.eigvals(k * np.linalg.inv(np.array(model.mass_matrix(q)))
                                           @ np.diag(eta)))) for q in q_d)
    assert got["margin"] == pytest.approx(k * eta.max() * inv_max, rel=1e-9)
    assert got["spectral_radius"] == pytest.approx(radius, rel=1e-9)
    assert got["spectral_radius"] <= got["margin"] * (1 + 1e-12)     # the sharper one
    smallest = k * eta.min() * inv_max                               # what a min would give
    assert got["margin"] > 10 * smallest


# ---------------------------------------------------------------- 4. per-step metrics
def _run(fell: bool):
    """Three steps of made-up samples (dt = 0.01 s), 10, 12 and 8 samples; the walker
    falls in the third when ``fell``."""
    lengths = [10, 12, 8]
    t = np.arange(sum(lengths)) * 0.01
    starts = np.cumsum([0] + lengths[:-1])
    t_ref = np.concatenate([np.arange(n) * 0.01 for n in lengths])
    rng = np.random.default_rng(5)
    q_d = rng.normal(size=(len(t), 5))
    q = q_d + rng.normal(scale=0.01, size=(len(t), 5))
    err = np.abs(q - q_d).sum(axis=1)
    tau, dq = rng.normal(size=(len(t), 5)), rng.normal(size=(len(t), 5))
    strikes = t[starts[1:]] if fell else np.r_[t[starts[1:]], t[-1] + 0.01]
    hs = rng.normal(size=(len(strikes), 10))
    return SimpleNamespace(t=t, q=q, q_d=q_d, dq=dq, tau=tau, error=err, t_ref=t_ref,
                           step_start=starts, step_times=strikes, heel_strike_states=hs,
                           steps_completed=len(strikes), fell=fell, wall_time_s=0.5), lengths


@pytest.mark.parametrize("fell", [False, True])
def test_per_step_metrics_by_hand_first_and_last_step_included(fell):
    from gaitopt.control.metrics import metrics
    res, lengths = _run(fell)
    exclude = 0.025                     # the first 3 samples of every step are left out
    m = metrics(res, 0.01, exclude)
    done = res.steps_completed
    per_step, kept = [], []
    a = 0
    for n in lengths[:done]:
        e = res.error[a + 3:a + n]      # t_ref = 0, 0.01, 0.02 excluded; 0.03 on kept
        per_step.append(e.mean())
        kept.append(e)
        a += n
    assert m["mean_tracking_error_per_step"] == pytest.approx(per_step, rel=1e-12)
    assert len(m["mean_tracking_error_per_step"]) == done
    assert m["mean_tracking_error"] == pytest.approx(np.concatenate(kept).mean(), rel=1e-12)
    assert m["max_tracking_error"] == pytest.approx(np.concatenate(kept).max(), rel=1e-12)
    assert m["step_periods"] == pytest.approx([res.step_times[0]]
                                              + list(np.diff(res.step_times)), rel=1e-12)
    assert m["step_periods"][0] == pytest.approx(0.1)          # the first step, from t = 0
    hs = res.heel_strike_states
    assert m["heel_strike_state_change"] == pytest.approx(
        [math.dist(hs[i + 1], hs[i]) for i in range(len(hs) - 1)], rel=1e-12)
    assert m["fell_in_step"] == (3 if fell else None)
    assert m["metrics_valid"] is (not fell)
    power = [abs(sum(a * b for a, b in zip(res.tau[i], res.dq[i]))) for i in range(len(res.t))]
    dts = [res.t[i + 1] - res.t[i] for i in range(len(res.t) - 1)] + [0.0]
    assert m["energy_consumed"] == pytest.approx(sum(p * d for p, d in zip(power, dts)),
                                                 rel=1e-12)


# ---------------------------------------------------------------- 7. study statistics
def _wilson_by_hand(k, n, z):
    """The Wilson score interval written as the roots of (p̂ − p)² = z² p (1 − p) / n."""
    p_hat = k / n
    a, b, c = 1 + z * z / n, -(2 * p_hat + z * z / n), p_hat * p_hat
    disc = math.sqrt(b * b - 4 * a * c)
    return (-b - disc) / (2 * a), (-b + disc) / (2 * a)


@pytest.mark.parametrize("k,n", [(3, 10), (1, 40), (17, 20), (0, 12), (12, 12), (50, 300)])
def test_wilson_intervals_are_the_roots_of_the_score_equation(k, n):
    from gaitopt.analysis.robustness import Z95, wilson_interval
    lo, hi = wilson_interval(k, n)
    want = _wilson_by_hand(k, n, Z95)
    assert (lo, hi) == pytest.approx(want, abs=1e-12)
    assert lo <= k / n <= hi


def test_wilson_3_of_10_matches_the_published_value():
    """Newcombe (1998a), Table I, example 3/10 by the score method: 0.1078 to 0.6032."""
    from gaitopt.analysis.robustness import wilson_interval
    lo, hi = wilson_interval(3, 10)
    assert round(lo, 4) == 0.1078 and round(hi, 4) == 0.6032


def test_the_paired_difference_by_newcombes_method_10_written_out():
    """Newcombe (1998b), method 10, for a 2 x 2 table of paired outcomes: the sign is
    first minus second, and the interval is written out from its definition (φ from the
    table's cells, the Wilson limits of each margin)."""
    from gaitopt.analysis.robustness import Z95, paired_difference_interval
    e, f, g, h = 12, 9, 2, 27                       # both, only first, only second, neither
    a = np.array([1] * e + [1] * f + [0] * g + [0] * h, bool)
    b = np.array([1] * e + [0] * f + [1] * g + [0] * h, bool)
    n = e + f + g + h
    d, (lo, hi) = paired_difference_interval(a, b)
    assert d == pytest.approx((f - g) / n, abs=1e-15) and d > 0
    p1, p2 = (e + f) / n, (e + g) / n
    l1, u1 = _wilson_by_hand(e + f, n, Z95)
    l2, u2 = _wilson_by_hand(e + g, n, Z95)
    phi = (e * h - f * g) / math.sqrt((e + f) * (g + h) * (e + g) * (f + h))
    dl = math.sqrt((p1 - l1) ** 2 - 2 * phi * (p1 - l1) * (u2 - p2) + (u2 - p2) ** 2)
    du = math.sqrt((u1 - p1) ** 2 - 2 * phi * (u1 - p1) * (p2 - l2) + (p2 - l2) ** 2)
    assert (lo, hi) == pytest.approx((d - dl, d + du), abs=1e-12)
    d_rev, (lo_rev, hi_rev) = paired_difference_interval(b, a)    # swapped: mirrored
    assert d_rev == pytest.approx(-d) and (lo_rev, hi_rev) == pytest.approx((-hi, -lo))


def test_a_controllers_statistics_leave_fallen_walks_out_of_the_errors():
    from gaitopt.analysis.robustness import controller_statistics
    rows = [{"fell": False, "reason": "", "error_mean": v, "error_max": 2 * v,
             "peak_torque": 10 * v, "energy": v, "steps": 10} for v in (0.01, 0.02, 0.03)]
    rows += [{"fell": True, "reason": "slip", "error_mean": 5.0, "error_max": 9.0,
              "peak_torque": 900.0, "energy": 50.0, "steps": 2}]
    s = controller_statistics(rows)
    assert s["falls"] == 1 and s["fall_rate"] == 0.25 and s["fall_reasons"] == {"slip": 1}
    assert s["error_median"] == pytest.approx(0.02) and s["error_max"] == pytest.approx(0.06)
    assert s["peak_torque_max"] == pytest.approx(0.3)
    assert s["steps_median"] == pytest.approx(10.0)          # every walk's steps


def test_every_sample_has_its_own_seed():
    from gaitopt.analysis.study_spec import draw_sample, load_study
    study = load_study(ROOT / "controllers" / "study-push.toml", ["robustness.samples=200"])
    samples = [draw_sample(study, i, 0.9) for i in range(200)]
    assert len({s.noise_seed for s in samples}) == 200
    assert len({s.errors for s in samples}) == 200
    again = draw_sample(study, 137, 0.9)                     # reproducible by index alone
    assert again.errors == samples[137].errors and again.noise_seed == samples[137].noise_seed


# ---------------------------------------------------------------- 8. contact checks
def test_the_friction_ratio_is_of_the_tangential_forces_size_on_both_sides(model, rng):
    """|F_t| / F_n from the stance contact Function against the ground reaction itself,
    at states whose tangential force points backwards and forwards."""
    from gaitopt.control.period import stance_contact_function
    contact = stance_contact_function(model)
    signs = set()
    for _ in range(40):
        q, dq = rng.uniform(-0.3, 0.3, 5), rng.uniform(-2, 2, 5)
        ddq = np.array(model.forward_dynamics(q, dq, rng.uniform(-30, 30, 5))).ravel()
        F = np.array(model.stance_force(q, dq, ddq)).ravel()
        normal, ratio = (float(v) for v in contact(q, dq, ddq))
        assert normal == pytest.approx(F[1], rel=1e-12)
        if F[1] > 0:
            assert ratio == pytest.approx(abs(F[0]) / F[1], rel=1e-12) and ratio >= 0
            signs.add(np.sign(F[0]))
        else:
            assert ratio == 0.0
    assert signs == {-1.0, 1.0}                               # both sides were tried


@pytest.mark.parametrize("normal,ratio,want", [
    (100.0, 0.79, ""), (100.0, 0.81, "slip"), (100.0, 0.8, ""), (1e-9, 0.1, ""),
    (0.0, 0.0, "lift"), (-5.0, 0.0, "lift"), (-5.0, 3.0, "lift")])
def test_lift_and_slip_from_each_side_and_the_near_misses(normal, ratio, want):
    from gaitopt.control.events import EVENT_NAMES, contact_loss
    from gaitopt.control.settings import SimulationSettings
    ev = np.zeros(len(EVENT_NAMES))
    ev[EVENT_NAMES.index("normal_force")] = normal
    ev[EVENT_NAMES.index("friction_ratio")] = ratio
    assert contact_loss(ev, SimulationSettings(friction=0.8)) == want
    assert contact_loss(ev, SimulationSettings(friction=0.8, stance_foot="pinned")) == ""


# ---------------------------------------------------------------- 2. falls, both sides
def _events(**values):
    from gaitopt.control.events import EVENT_NAMES
    ev = np.zeros(len(EVENT_NAMES))
    base = {"foot_y": 0.05, "hip_height": 0.6, "torso_angle": 0.0, "normal_force": 250.0,
            "friction_ratio": 0.2}
    for k, v in {**base, **values}.items():
        ev[EVENT_NAMES.index(k)] = v
    return ev


@pytest.mark.parametrize("values,falls,says", [
    ({"torso_angle": 1.01}, True, "torso tilted +1.01"), ({"torso_angle": -1.01}, True,
                                                          "torso tilted -1.01"),
    ({"torso_angle": 0.99}, False, ""), ({"torso_angle": -0.99}, False, ""),
    ({"hip_height": 0.349}, True, "hip too low"), ({"hip_height": 0.351}, False, ""),
    ({"normal_force": -1.0}, True, "lifted"), ({"friction_ratio": 0.81}, True, "slipped"),
    ({"friction_ratio": 0.79}, False, ""), ({"foot_y": np.nan}, True, "non-finite")])
def test_each_fall_from_each_side_and_its_near_miss(values, falls, says):
    """The defaults: |θ3| > 1 rad, hip below 0.35 m, μ = 0.8; forwards and backwards."""
    from gaitopt.control.events import fall_masks, fall_reason
    from gaitopt.control.settings import SimulationSettings
    s = SimulationSettings()
    ev, x = _events(**values), np.zeros(10)
    assert bool(fall_masks(x[None, :], ev[None, :], s)[0]) is falls
    reason = fall_reason(x, ev, 1.0, 0.002, s)
    assert (says in reason) if falls else reason == ""


@pytest.mark.parametrize("start,late", [(1.999, False), (2.0, False), (2.001, True)])
def test_a_step_is_late_only_past_twice_the_reference_period(start, late):
    from gaitopt.control.events import first_stop
    from gaitopt.control.settings import SimulationSettings
    ev = _events()[None, :]
    k, starts, late_mask, fall = first_stop(start, np.zeros((1, 10)), np.array([start + 0.002]),
                                            ev, 1.0, SimulationSettings())
    assert bool(late_mask[0]) is late and (k == 0) is late and not fall[0]


@pytest.mark.parametrize("foot_x,foot_vy,impulse,old_vy,ok,says", [
    (0.21, -0.3, (10.0, 100.0), 0.1, True, ""),
    (0.19, -0.3, (10.0, 100.0), 0.1, False, "ahead of the stance foot"),     # too short
    (-0.3, -0.3, (10.0, 100.0), 0.1, False, "ahead of the stance foot"),     # behind it
    (0.3, 0.01, (10.0, 100.0), 0.1, False, "not descending"),
    (0.3, -0.3, (-79.0, 100.0), 0.1, True, ""), (0.3, -0.3, (-81.0, 100.0), 0.1, False,
                                                  "friction cone"),
    (0.3, -0.3, (81.0, 100.0), 0.1, False, "friction cone"),
    (0.3, -0.3, (1.0, -1.0), 0.1, False, "normal impulse"),
    (0.3, -0.3, (1.0, 100.0), -0.01, False, "pushed into the ground")])
def test_a_touchdown_is_a_heel_strike_only_when_every_condition_holds(foot_x, foot_vy, impulse,
                                                                     old_vy, ok, says):
    """Reference step 0.4 m (half of it needed), μ = 0.8: each condition from each side."""
    from gaitopt.control.events import classify_contact
    from gaitopt.control.settings import SimulationSettings
    c = classify_contact(1.0, np.zeros(10), True, 0.4, SimulationSettings(), foot_x, foot_vy,
                         np.array(impulse), old_vy)
    assert c.heel_strike is ok and (says in c.why)


# ---------------------------------------------------------------- 5. between mesh points
#: (scheme, degree, the degree of q the interpolant reproduces exactly, the error order of q)
EXACT = [("trapezoidal", 3, 2, 3), ("hermite_simpson", 3, 3, 4), ("legendre", 3, 3, 4),
         ("radau", 3, 3, 4), ("legendre", 5, 5, 6)]


def _values_of(L, T, f):
    """vals as unpack gives them, from a trajectory f(t) -> (q, dq, ddq) in every joint
    (joint j scaled by j + 1); tau = q."""
    t = L.point_fractions() * T
    q, dq, ddq = f(t)
    scale = np.arange(1, 6)[None, :]
    return {"q": q[:, None] * scale, "dq": dq[:, None] * scale, "ddq": ddq[:, None] * scale,
            "tau": q[:, None] * scale}


@pytest.mark.parametrize("scheme,degree,exact,order", EXACT)
def test_the_interpolant_reproduces_polynomials_of_its_degree(scheme, degree, exact, order):
    """q of the scheme's degree and its derivatives are reproduced between the points to
    round-off, by the numeric interpolant and by the symbolic state_between the knee and
    clearance constraints use."""
    import casadi as ca
    from gaitopt.nlp.collocation import CollocationLayout
    L, T = CollocationLayout(4, scheme, degree), 0.8
    p = np.polynomial.Polynomial(np.linspace(0.4, -0.3, exact + 1) * 3 ** np.arange(exact + 1))

    def f(t):
        return p(t), p.deriv()(t), p.deriv(2)(t)
    vals = _values_of(L, T, f)
    fine = L.interpolate(T, vals, refine=7)
    q, dq, _ = f(fine["t"])
    np.testing.assert_allclose(fine["q"][:, 2], 3 * q, atol=1e-11)
    if scheme in ("trapezoidal", "hermite_simpson"):   # dq from (dq, ddq): exact too
        np.testing.assert_allclose(fine["dq"][:, 2], 3 * dq, atol=1e-10)
    X = ca.DM(np.vstack([vals["q"].T, vals["dq"].T]))
    F = ca.DM(np.vstack([vals["dq"].T, vals["ddq"].T]))
    for s in (0.2, 0.5, 0.9):
        mid = np.array(L.state_between(T, X, F, s))
        t_mid = (np.arange(4) + s) * T / 4
        np.testing.assert_allclose(mid[0], f(t_mid)[0], atol=1e-11)


@pytest.mark.parametrize("scheme,degree,exact,order", EXACT)
def test_the_interpolants_error_falls_at_its_order(scheme, degree, exact, order):
    """On q = sin(3t) the largest error between the points falls by about 2^order when
    the mesh is halved (at least 2^(order - 0.5))."""
    from gaitopt.nlp.collocation import CollocationLayout

    def f(t):
        return np.sin(3 * t), 3 * np.cos(3 * t), -9 * np.sin(3 * t)
    errs = []
    for n in (8, 16):
        L = CollocationLayout(n, scheme, degree)
        fine = L.interpolate(1.0, _values_of(L, 1.0, f), refine=9)
        errs.append(np.abs(fine["q"][:, 0] - f(fine["t"])[0]).max())
    assert errs[0] / errs[1] >= 2 ** (order - 0.5), errs


# ---------------------------------------------------------------- 6. gait files
ARRAY_FIELDS = ("t", "q", "dq", "ddq", "tau", "K", "P", "V", "foot")
FINE = ("t_fine", "q_fine", "dq_fine", "ddq_fine", "tau_fine", "grf")


def _designed_gait(model):
    from gaitopt.app.spec import load_problem
    from gaitopt.design.dae import GaitDesigner
    spec = load_problem(ROOT / "problems" / "thesis-case4.toml")
    pol = replace(spec.injection, policy="restore_monitor", start_energy=10.456)
    return GaitDesigner(model, spec.design, spec.integrator).design(
        np.array(spec.initial.q), None, pol)


def _hzd_like(gait):
    """An NLP gait carrying an HZD record and terrain (the fields an HZD or a slope or a
    stairs gait adds)."""
    hzd = {"alpha": np.arange(24.0).reshape(4, 6) / 10, "theta_plus": -0.25,
           "theta_minus": 0.3, "degree": 5}
    return replace(gait, info={**gait.info, "hzd": hzd, "slope": 0.04, "step_height": 0.03})


@pytest.mark.parametrize("kind", ["design", "nlp", "hzd"])
def test_a_gait_file_round_trip_keeps_every_field(kind, model, smooth24_gait, tmp_path):
    from gaitopt.app.io import write_gait
    from gaitopt.core.gait_file import read_gait
    gait = {"design": lambda: _designed_gait(model), "nlp": lambda: smooth24_gait,
            "hzd": lambda: _hzd_like(smooth24_gait)}[kind]()
    write_gait(tmp_path / "gait.npz", gait, model.params)
    back = read_gait(tmp_path / "gait.npz")
    for f in ARRAY_FIELDS:
        np.testing.assert_array_equal(getattr(back, f), getattr(gait, f), err_msg=f)
    for f in FINE:
        if f in gait.info:
            np.testing.assert_array_equal(back.info[f], gait.info[f], err_msg=f)
    assert (back.status, back.source) == (gait.status, gait.source)
    assert [(i.t, i.dV, i.dq_jump) for i in back.injections] == \
        [(i.t, i.dV, tuple(i.dq_jump)) for i in gait.injections]
    if kind == "design":
        assert len(gait.injections) == 40
    hs, hb = gait.heel_strike, back.heel_strike
    for f in ("q", "dq_minus", "dq_plus", "q_next", "dq_next", "impulse"):
        np.testing.assert_array_equal(getattr(hb, f), getattr(hs, f), err_msg=f)
    assert back.info["params"] == model.params.as_dict()
    for f in ("slope", "step_height"):
        assert back.info.get(f, 0.0) == gait.info.get(f, 0.0)
    if kind == "hzd":
        h, hb2 = gait.info["hzd"], back.info["hzd"]
        np.testing.assert_array_equal(hb2["alpha"], h["alpha"])
        assert (hb2["theta_plus"], hb2["theta_minus"], hb2["degree"]) == (-0.25, 0.3, 5)


@pytest.mark.parametrize("a,b", [("q", "dq"), ("dq", "ddq"), ("tau", "ddq"), ("K", "P"),
                                 ("hs_q", "hs_q_next"), ("q_fine", "dq_fine")])
def test_a_gait_file_with_two_arrays_swapped_is_refused(a, b, smooth24_gait, model, tmp_path,
                                                        capsys):
    from gaitopt.app.cli import main
    from gaitopt.core.gait_file import gait_arrays
    d = gait_arrays(smooth24_gait)
    d[a], d[b] = d[b].copy(), d[a].copy()
    bad = tmp_path / "swapped.npz"
    np.savez(bad, **d)
    out = tmp_path / "o"
    assert main(["simulate", "ctc", "--gait", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "swapped or edited" in err and (f"'{a}'" in err or f"'{b}'" in err)
    assert not out.exists()


@pytest.mark.slow          # 3 s: a passive cycle and a chain gait through their commands
def test_passive_and_chain_result_files_hold_what_their_summaries_say(tmp_path):
    import json
    from gaitopt.app.cli import main
    assert main(["limit-cycle", "compass-gait", "--out", str(tmp_path / "p"), "-q"]) == 0
    s = json.loads((tmp_path / "p" / "summary.json").read_text())
    z = np.load(tmp_path / "p" / "cycle.npz")
    x0 = np.array(s["fixed_point"])
    n = len(x0) // 2
    np.testing.assert_allclose(z["theta"][0], x0[:n], atol=1e-12)
    np.testing.assert_allclose(z["dtheta"][0], x0[n:], atol=1e-12)
    assert z["t"][0] == 0 and z["t"][-1] == pytest.approx(s["step_period"], abs=1e-12)
    assert main(["chain-gait", "compass-gait-powered", "--out", str(tmp_path / "c"), "-q"]) == 0
    s = json.loads((tmp_path / "c" / "summary.json").read_text())
    z = np.load(tmp_path / "c" / "gait.npz")
    assert z["t"][-1] == pytest.approx(s["step_period"], abs=1e-12)
    np.testing.assert_allclose(np.abs(z["u"]).max(axis=0), s["peak_torque"], atol=1e-12)
    # dtheta is the rate of theta (and not ddtheta): trapezoidal differences to 2 %
    dt = np.diff(z["t"])[:, None]
    mid = (z["dtheta"][1:] + z["dtheta"][:-1]) / 2
    assert np.abs(np.diff(z["theta"], axis=0) / dt - mid).max() <= 0.02 * np.abs(mid).max()


# ---------------------------------------------------------------- 9. derivatives, gains
def test_the_hzd_outputs_rates_are_their_time_derivatives(model, rng):
    """dy and ddy of the virtual constraints (Bezier outputs through the phase) against
    central differences of y along a motion (q + t dq + t² ddq / 2), h = 1e-5."""
    from gaitopt.hzd.virtual_constraints import virtual_constraints
    vc = virtual_constraints(model, 5)
    alpha = rng.uniform(-0.5, 0.5, (4, 6))
    tr = np.array([-0.3, 0.35])
    for _ in range(3):
        q, dq, ddq = (rng.uniform(-0.3, 0.3, 5), rng.uniform(-1, 1, 5),
                      rng.uniform(-3, 3, 5))

        def y(t):
            return np.array(vc.outputs(q + t * dq + t * t / 2 * ddq, dq + t * ddq, alpha,
                                       tr)[0]).ravel()
        h = 1e-5
        dy = np.array(vc.outputs(q, dq, alpha, tr)[1]).ravel()
        ddy = np.array(vc.output_acceleration(q, dq, ddq, alpha, tr)).ravel()
        np.testing.assert_allclose(dy, (y(h) - y(-h)) / (2 * h), rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(ddy, (y(h) - 2 * y(0) + y(-h)) / h ** 2, rtol=1e-4,
                                   atol=1e-4)


def test_computed_torques_gains_are_their_definition(model, rng):
    """τ = D(q̈_d − 2λ ė − λ² e) + h + G (eqs. 4.4-4.9), written out with NumPy from the
    model's D, h, G, against the compiled law's Function, for two λ."""
    from gaitopt.control.laws import parametric_law
    law = parametric_law("ctc", model)
    for lam in (7.0, 40.0):
        q, dq, qd, dqd, ddqd = (rng.uniform(-0.3, 0.3, 5) for _ in range(5))
        e, de = q - qd, dq - dqd
        want = (np.array(model.mass_matrix(q)) @ (ddqd - 2 * lam * de - lam ** 2 * e)
                + np.array(model.bias(q, dq)).ravel() + np.array(model.gravity(q)).ravel())
        gains = np.r_[lam, 0.2, np.zeros(5)]
        got = np.array(law(q, dq, qd, dqd, ddqd, gains)).ravel()
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-9)


def test_the_chain_robots_computed_torque_is_its_definition(rng):
    """The chain robots' CTC (thesis ch. 4 on a model file's robot) against D(θ̈_d − 2λ ė −
    λ² e) + h + G written out with NumPy."""
    from gaitopt.control.laws import parametric_law
    from gaitopt.model.robot import load_robot
    robot = load_robot("kneed-walker")
    lam = 13.0
    law = parametric_law("ctc", robot)
    th, dth, thd, dthd, ddthd = (rng.uniform(-0.3, 0.3, robot.n) for _ in range(5))
    e, de = th - thd, dth - dthd
    want = (np.array(robot.mass_matrix(th)) @ (ddthd - 2 * lam * de - lam ** 2 * e)
            + np.array(robot.bias(th, dth)).ravel() + np.array(robot.gravity(th)).ravel())
    got = np.array(law(th, dth, thd, dthd, ddthd, np.r_[lam, 0.2, np.zeros(robot.n)])).ravel()
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-9)


@pytest.mark.slow          # 6 s with an empty compile cache: a closed loop and its step map
def test_the_step_maps_heel_strike_lies_on_the_guard(model, smooth24_gait):
    """The step map's Newton on the guard (the swing foot's height) ends on it to 1e-12 m;
    a step in the wrong direction would leave it a control period's travel away."""
    from gaitopt.analysis.step_map import StepMap
    from gaitopt.control.closed_loop import ClosedLoop
    from gaitopt.control.spec import load_controller
    cl = ClosedLoop(model, load_controller(ROOT / "controllers" / "ctc.toml"), smooth24_gait)
    q0, dq0, _ = smooth24_gait.sample(0.0)
    step = StepMap(cl)(np.r_[q0, dq0], jacobian=False)
    assert step.guard_residual < 1e-12
    assert abs(float(np.array(model.swing_foot(step.x_minus[:5]))[1, 0])) < 1e-12


def test_a_studys_rows_are_a_plain_loop_over_its_samples(model, smooth24_gait):
    """run_serial in batches of 3 over 7 samples (the last batch short) gives exactly the
    rows of a plain loop, sample by sample: none dropped, none repeated, each the walk of
    its own sample, fallen walks without tracking errors."""
    from gaitopt.analysis.robustness import LoopRecipe, walk
    from gaitopt.analysis.study_runner import run_serial
    from gaitopt.analysis.study_spec import draw_samples, load_study
    from gaitopt.control.settings import SimulationSettings
    from gaitopt.control.spec import Uncertainty, load_controller
    study = load_study(ROOT / "controllers" / "study-push.toml",
                       ["robustness.samples=7", "robustness.steps=3", "robustness.push.step=2"])
    samples = draw_samples(study, smooth24_gait.step_period)
    recipe = LoopRecipe(load_controller(ROOT / "controllers" / "ctc.toml"), smooth24_gait,
                        model.params, Uncertainty.case("none"), SimulationSettings(steps=3))
    rows = run_serial([recipe], samples, 3, batch=3).rows
    plain = [walk(recipe.build(), s, 3) for s in samples]
    assert [r["sample"] for r in rows] == list(range(7))
    assert len(rows) == len(plain) == 7
    for r, p in zip(rows, plain):
        assert r == p
        assert (r["error_mean"] is None) == (r["steps"] == 0)
