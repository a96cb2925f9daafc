"""Contact events of the closed loop and honest metrics (the walking you can trust).

A touchdown is a heel strike only if it is physically one; every other touchdown is a
``scuff`` fall, and an inadmissible impact is never applied.  A run that falls reports its
tracking error over the completed steps only.  The chunked loop (64 periods per call of
generated C) is the per-period loop, to the bit.
"""
from dataclasses import replace

import numpy as np
import pytest

from gaitopt.app.spec import parse_problem
from gaitopt.control import ClosedLoop, ControllerSpec, SimulationSettings, Uncertainty
from gaitopt.control import load_controller
from gaitopt.control.events import classify_contact
from gaitopt.control.laws import reference_ground_contact
from gaitopt.control.metrics import metrics
from gaitopt.nlp.solve import solve_problem
from gaitopt.nlp.verify import verify_solution
from test_control import SMOOTH

SETTINGS = SimulationSettings()


@pytest.fixture(scope="module")
def solved(model):
    nlp, res = solve_problem(parse_problem(SMOOTH, "smooth.toml"), model)
    assert res.success, res.verification.failures
    return nlp, res


def _dipped(gait, model, depth):
    """The gait with the swing knee extended by depth · sin²(π s) (s = t / T), with
    consistent rates: the swing foot dips towards the ground mid-step."""
    t = gait.info["t_fine"] - gait.info["t_fine"][0]
    T, s = t[-1], t / t[-1]
    q, dq, ddq = (np.array(gait.info[k], float) for k in ("q_fine", "dq_fine", "ddq_fine"))
    q[:, 4] -= depth * np.sin(np.pi * s) ** 2
    dq[:, 4] -= depth * np.pi / T * np.sin(2 * np.pi * s)
    ddq[:, 4] -= depth * 2 * (np.pi / T) ** 2 * np.cos(2 * np.pi * s)
    return replace(gait, info={**gait.info, "q_fine": q, "dq_fine": dq, "ddq_fine": ddq})


@pytest.mark.parametrize("kw,why", [
    (dict(lifted=False), "had not lifted"),
    (dict(foot_vy=+0.1), "not descending"),
    (dict(foot_x=0.05), "ahead of the stance foot"),
    (dict(impulse=np.array([1.0, -2.0])), "normal impulse"),
    (dict(impulse=np.array([9.0, 10.0])), "friction cone"),
    (dict(old_foot_vy=-0.01), "pushed into the ground"),
])
def test_each_failed_condition_makes_a_touchdown_a_scuff(kw, why):
    good = dict(lifted=True, foot_x=0.3, foot_vy=-0.2, impulse=np.array([1.0, 10.0]),
                old_foot_vy=0.05)
    ok = classify_contact(1.0, np.zeros(10), step_length=0.3, settings=SETTINGS, **good)
    assert ok.heel_strike and ok.why == "" and ok.friction_ratio == pytest.approx(0.1)
    bad = classify_contact(1.0, np.zeros(10), step_length=0.3, settings=SETTINGS,
                           **{**good, **kw})
    assert not bad.heel_strike and why in bad.why


def test_the_nlp_heel_strike_is_a_heel_strike_and_mid_swing_is_not(model, solved):
    """Through the compiled touchdown Function (impact by the 7-DOF flight model): the
    NLP's end state is admissible; the same posture check on the mid-swing state says
    the foot is not far enough ahead."""
    _, res = solved
    cl = ClosedLoop(model, load_controller("controllers/ctc.toml"), res.gait,
                    Uncertainty.case("none"), SimulationSettings(compile=False))
    for k, expect in ((-1, True), (len(res.gait.t) // 2, False)):
        x = np.r_[res.gait.q[k], res.gait.dq[k]]
        fx, fvy, F, v_old, x_plus, _ = (np.array(v).ravel() for v in cl.touchdown_fn(x, 0.0))
        c = classify_contact(0.0, x, True, res.gait.step_length, cl.settings, float(fx[0]),
                             float(fvy[0]) if k == -1 else -1.0, F, float(v_old[0]))
        assert c.heel_strike is expect, c.why
        if k == -1:       # the impact the NLP imposed: the next step starts where it does
            np.testing.assert_allclose(x_plus, np.r_[res.gait.q[0], res.gait.dq[0]],
                                       atol=1e-8)


def test_a_reference_that_touches_the_ground_mid_step_ends_in_a_scuff(model, solved):
    """The swing foot reaches the ground mid-swing: the walker that tracks it falls with
    reason scuff, counts no step and never applies that impact."""
    _, res = solved
    gait = _dipped(res.gait, model, 0.45)
    touch = reference_ground_contact(gait, model)
    assert touch is not None and touch["height"] < 0
    assert reference_ground_contact(res.gait, model) is None
    sim = ClosedLoop(model, load_controller("controllers/ctc.toml"), gait,
                     Uncertainty.case("none")).run(3)
    assert sim.fell and sim.fall_reason.startswith("scuff")
    assert sim.steps_completed == 0 and len(sim.heel_strike_states) == 0
    c = sim.contact
    assert c is not None and not c.heel_strike and c.foot_x < 0.5 * gait.step_length
    assert abs(float(model.swing_foot(c.x_minus[:5])[1])) < 1e-8     # located on the ground
    assert sim.t[-1] == pytest.approx(c.t) and np.all(np.diff(sim.t) >= 0)   # nothing after
    assert sim.metrics["metrics_valid"] is False and sim.metrics["mean_tracking_error"] is None
    assert sim.metrics["fell_in_step"] == 1


def test_a_fallen_run_reports_errors_of_completed_steps_only(model, solved):
    _, res = solved
    cl = ClosedLoop(model, load_controller("controllers/ctc.toml"), res.gait,
                    Uncertainty.case("40"))
    sim = cl.run(3)
    assert sim.steps_completed == 3 and sim.metrics["metrics_valid"] is True
    # the same samples, as if the walker had fallen in step 3
    fallen = replace(sim, fell=True, fall_reason="test", steps_completed=2)
    m = metrics(fallen, 0.002, 0.03)
    end = sim.step_start[2]
    idx = np.arange(len(sim.t))
    keep = (sim.t_ref >= 0.03) & (idx < end)
    assert m["metrics_valid"] is False and m["fell_in_step"] == 3
    assert m["mean_tracking_error"] == pytest.approx(sim.error[keep].mean(), rel=1e-12)
    assert len(m["mean_tracking_error_per_step"]) == 2
    assert m["mean_tracking_error"] != pytest.approx(sim.metrics["mean_tracking_error"])


@pytest.mark.parametrize("path,case", [("controllers/ctc.toml", "40"),
                                       ("controllers/smc-robust.toml", "200")])
def test_chunked_loop_equals_the_per_period_loop(model, solved, path, case):
    _, res = solved
    cl = ClosedLoop(model, load_controller(path), res.gait, Uncertainty.case(case))
    a, b = cl.run(3), cl.run(3, chunked=False)
    assert a.steps_completed == b.steps_completed == 3
    np.testing.assert_allclose(a.step_times, b.step_times, rtol=0, atol=1e-12)
    assert a.q.shape == b.q.shape
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.dq, b.dq, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.heel_strike_states, b.heel_strike_states, rtol=0, atol=1e-9)


def test_gains_are_a_runtime_input(model, solved):
    """One compiled loop walks other gains: η passed at run time equals η in the file."""
    _, res = solved
    spec = ControllerSpec(name="s", kind="smc", lam=18.0, alpha=0.2, eta=(30.0,) * 5)
    a = ClosedLoop(model, spec, res.gait, Uncertainty.case("40")).run(2)
    cl = ClosedLoop(model, replace(spec, eta=(5.0,) * 5), res.gait, Uncertainty.case("40"))
    b = cl.run(2, gains=np.r_[18.0, 0.2, np.full(5, 30.0)])
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-12)
    assert not np.allclose(cl.run(2).q[-1], b.q[-1])


def test_verifier_fails_a_gait_that_touches_the_ground_when_clearance_is_asked(model, solved):
    """Lower the swing foot at the middle mesh point to 0.2 mm below the ground (by leaning
    the stance ankle, found by bisection): the verification that passed now fails on it."""
    nlp, res = solved
    L = nlp.layout
    v = L.unpack(res.w)
    mid = L.n_points // 2
    height = lambda d: float(model.swing_foot(v["q"][mid] - np.r_[d, 0, 0, 0, 0])[1])
    lo, hi = 0.0, 0.8
    assert height(hi) < -2e-4
    for _ in range(60):
        lo, hi = ((lo + hi) / 2, hi) if height((lo + hi) / 2) > -2e-4 else (lo, (lo + hi) / 2)
    q = v["q"].copy()
    q[mid, 0] -= hi
    w_bad = L.pack(v["T"], q, v["dq"], v["ddq"], v["tau"], v["impact_velocity"], v["impulse"])
    _, ver = verify_solution(model, L, nlp.spec, w_bad)
    _, ver_ok = verify_solution(model, L, nlp.spec, res.w)
    assert ver_ok.passed and ver_ok.foot_height_min > 0
    assert not ver.passed and ver.foot_height_min < 0
    assert any("touches the ground" in f or "below ground" in f for f in ver.failures)


@pytest.mark.slow          # 3 s: ten steps by DOP853; CI runs the slow checks too
def test_fixed_step_loop_is_within_its_stated_accuracy_of_dop853(model, solved):
    """The default integrator (2 RK4 steps per 2 ms period) against the same sampled loop
    integrated by DOP853 at rtol 1e-10: heel-strike angles within 1e-6 rad (the stated
    accuracy; measured 5e-9 rad over ten steps of walk-control)."""
    from gaitopt.control.adaptive import adaptive_heel_strikes
    _, res = solved
    cl = ClosedLoop(model, load_controller("controllers/smc-robust.toml"), res.gait,
                    Uncertainty.case("40"))
    sim = cl.run(2)
    ref = adaptive_heel_strikes(cl, 2)
    d = np.abs(sim.heel_strike_states - ref)
    assert d[:, :5].max() < 1e-6 and d[:, 5:].max() < 1e-5
    coarse = ClosedLoop(model, load_controller("controllers/smc-robust.toml"), res.gait,
                        Uncertainty.case("40"), SimulationSettings(substeps=1)).run(2)
    # the comparison can tell integrators apart: one RK4 step per period is further off
    assert np.abs(coarse.heel_strike_states - ref).max() > 2 * d.max()


def test_tracking_error_and_energy_by_hand(model, solved):
    """Eq. (5.1)'s per-sample error is Σ_j |q_j - q_dj| of the stored states and
    references; the energy consumed ∫|τ·q̇| dt agrees with the trapezoid rule on the same
    samples (to 2 %: the loop integrates per control period) and exceeds the net work."""
    _, res = solved
    cl = ClosedLoop(model, load_controller("controllers/ctc.toml"), res.gait,
                    Uncertainty.case("40"))
    sim = cl.run(2)
    np.testing.assert_allclose(sim.error, np.abs(sim.q - sim.q_d).sum(axis=1), atol=1e-12)
    assert sim.error.max() > 1e-4                                  # there is an error
    power = np.sum(sim.tau * sim.dq, axis=1)
    t, p = sim.t, np.abs(power)
    by_hand = float(np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(t)))
    assert sim.metrics["energy_consumed"] == pytest.approx(by_hand, rel=0.02)
    net = abs(float(np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(t))))
    assert sim.metrics["energy_consumed"] > 1.2 * net
