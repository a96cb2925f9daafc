"""The stance foot's contact force in the closed loop, between control samples.

The loop checks the stance foot's normal force and friction ratio at the ends of every RK4
step of every control period; a normal force reaching zero is a ``lift``, a ratio above μ
a ``slip``, both falls with a unilateral foot and recorded only with a pinned one.

References are independent of the code under test: each control period is integrated again
by DOP853 (rtol 1e-10) with the loop's held torque, and the ground reaction is computed on
its dense output from the 7-DOF flight model's base rows (F = D_a[5:7] θ̈_a + h_a[5:7] +
G_a[5:7], the generalised force on the stance foot's position), not from m (a_com + g).

Tolerances: the extremes 0.05 N and 1e-4 in the ratio (the RK4 state against DOP853 at
h = 1 ms, and the reference's 201 points a period); a located slip 1e-6 s.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from gaitopt.app.spec import parse_problem
from gaitopt.control import ClosedLoop, ControllerSpec, SimulationSettings, Uncertainty
from gaitopt.control.events import (FALL_KINDS, contact_loss, contact_loss_masks,
                                    fall_kind, fall_masks, locate_contact_loss)
from gaitopt.control.period import EVENT_NAMES
from gaitopt.nlp.solve import solve_problem
from test_control import SMOOTH

CTC40 = ControllerSpec(name="ctc", kind="ctc", lam=40.0)
PINNED = SimulationSettings(stance_foot="pinned", steps=2)
E = {k: i for i, k in enumerate(EVENT_NAMES)}


@pytest.fixture(scope="module")
def gait(model):
    _, res = solve_problem(parse_problem(SMOOTH, "smooth.toml"), model)
    assert res.success, res.verification.failures
    return res.gait


@pytest.fixture(scope="module")
def pinned_walk(model, gait):
    """CTC (λ = 40) under 200 % model error, foot pinned, two steps: the loop, its run and
    the run's periods integrated again densely."""
    cl = ClosedLoop(model, CTC40, gait, Uncertainty.case("200"), PINNED)
    sim = cl.run()
    assert sim.steps_completed == 2
    return cl, sim, dense_periods(cl, sim)


def reaction_7dof(model, q, dq, ddq):
    """The ground reaction on the stance foot from the flight model (eqs. 2.28-2.32) with
    the foot at rest at the origin, for columns of q, dq, ddq (5, n): (2, n)."""
    out = []
    for k in range(q.shape[1]):
        th, dth, ddth = model.M @ q[:, k], model.M @ dq[:, k], model.M @ ddq[:, k]
        xa, dxa, ddxa = np.r_[th, 0, 0], np.r_[dth, 0, 0], np.r_[ddth, 0, 0]
        D = np.array(model.flight_mass_matrix(xa))
        rhs = D @ ddxa + np.array(model.flight_bias(xa, dxa)).ravel() \
            + np.array(model.flight_gravity(xa)).ravel()
        out.append(rhs[5:7])
    return np.array(out).T


def dense_periods(cl, sim):
    """Every sampled period of the run integrated again by DOP853 with its held torque:
    (start time, held torque, dense solution on [0, its length]) each."""
    f = cl.model.forward_dynamics
    out = []
    for i in range(len(sim.t) - 1):
        dt = sim.t[i + 1] - sim.t[i]
        if dt <= 1e-12:                  # a heel strike: the next sample is after impact
            continue
        x0, tau = np.r_[sim.q[i], sim.dq[i]], sim.tau[i]
        sol = solve_ivp(lambda _t, x, u=tau: np.r_[x[5:], np.array(f(x[:5], x[5:], u)).ravel()],
                        (0.0, dt), x0, method="DOP853", rtol=1e-10, atol=1e-12,
                        dense_output=True)
        out.append((sim.t[i], dt, tau, sol))
    return out


def reaction_on(model, tau, sol, s, independent=False):
    """The ground reaction (2, n) at times ``s`` of a period's dense solution."""
    X = sol.sol(np.atleast_1d(s))
    n = X.shape[1]
    ddq = np.array(model.forward_dynamics(X[:5], X[5:], np.repeat(tau[:, None], n, axis=1)))
    if independent:
        return reaction_7dof(model, X[:5], X[5:], ddq)
    return np.array(model.stance_force(X[:5], X[5:], ddq))


def dense_contact(model, periods, points=201):
    """The least normal force and the largest friction ratio over the run, between its
    samples (every 50th period by the flight model's expression, the rest by the
    model's ground reaction, which the first test ties to it), and the same at the
    periods' starts only."""
    fn_min, ratio_max, starts_fn, starts_ratio = np.inf, 0.0, np.inf, 0.0
    for k, (_, dt, tau, sol) in enumerate(periods):
        F = reaction_on(model, tau, sol, np.linspace(0.0, dt, points), k % 50 == 0)
        ratio = np.abs(F[0]) / F[1]
        fn_min, ratio_max = min(fn_min, F[1].min()), max(ratio_max, ratio.max())
        starts_fn, starts_ratio = min(starts_fn, F[1, 0]), max(starts_ratio, ratio[0])
    return fn_min, ratio_max, starts_fn, starts_ratio


def test_the_ground_reaction_is_the_flight_models_force_on_the_stance_foot(model, rng):
    for _ in range(5):
        q, dq, ddq = rng.uniform(-0.5, 0.5, 5), rng.uniform(-2, 2, 5), rng.uniform(-20, 20, 5)
        a = np.array(model.stance_force(q, dq, ddq)).ravel()
        b = reaction_7dof(model, q[:, None], dq[:, None], ddq[:, None]).ravel()
        assert np.abs(a - b).max() < 1e-9 * max(1.0, np.abs(a).max())


@pytest.mark.slow          # 6 s: a DOP853 reference walk; CI runs the slow checks too
def test_the_walks_extremes_are_the_true_ones_between_samples(model, pinned_walk):
    """The summary's extremes against a dense reference; period-start samples alone miss
    the least normal force by far."""
    _, sim, periods = pinned_walk
    fn_min, ratio_max, starts_fn, starts_ratio = dense_contact(model, periods)
    m = sim.metrics
    assert abs(m["stance_normal_force_min"] - fn_min) < 0.05
    assert abs(m["stance_friction_ratio_max"] - ratio_max) < 1e-4
    assert m["stance_contact"]["friction_ratio_max"] == m["stance_friction_ratio_max"]
    # sampling at the periods' starts alone (the old check) is off by 20x the tolerance
    assert starts_fn - fn_min > 1.0


def _first_reach(model, periods, mu):
    """The first instant of the dense reference with a friction ratio >= mu."""
    from scipy.optimize import brentq
    for t0, dt, tau, sol in periods:
        def excess(s, tau=tau, sol=sol):
            F = reaction_on(model, tau, sol, s).ravel()
            return abs(F[0]) / F[1] - mu
        s = np.linspace(0, dt, 201)
        F = reaction_on(model, tau, sol, s)
        above = np.abs(F[0]) / F[1] >= mu
        if above.any():
            return t0 if above[0] else t0 + brentq(excess, 0.0, s[np.argmax(above)],
                                                    xtol=1e-13)
    return None


def test_a_slip_ends_the_walk_where_the_ratio_first_reaches_mu(model, gait, pinned_walk):
    """μ just below the pinned walk's largest ratio: the unilateral walk slips at the
    dense reference's first instant with that ratio, and walked the same until then."""
    _, ref, periods = pinned_walk
    mu = 0.99 * ref.metrics["stance_friction_ratio_max"]
    t_true = _first_reach(model, periods, mu)
    loop = ClosedLoop(model, CTC40, gait, Uncertainty.case("200"),
                      replace(PINNED, stance_foot="unilateral", friction=mu))
    sim = loop.run()
    assert sim.fell and fall_kind(sim.fall_reason) == "slip", sim.fall_reason
    loss = sim.metrics["stance_contact"]["loss"]
    assert loss["kind"] == "slip" and f"μ = {mu:g}" in sim.fall_reason
    assert loss["step"] == 1 + int(np.sum(ref.step_times <= t_true))
    assert abs(loss["t"] - t_true) < 1e-6
    # the same walk until the slip, and the extremes cover the walk up to it
    n = len(sim.t)
    assert np.abs(sim.q[:n] - ref.q[:n]).max() < 1e-12
    assert sim.metrics["stance_friction_ratio_max"] >= mu


def test_a_slip_inside_a_period_is_located_where_the_ratio_reaches_mu(model, pinned_walk):
    """A period whose friction ratio rises inside it, μ half-way: located to 1e-6 s."""
    from scipy.optimize import brentq
    cl, ref, periods = pinned_walk
    rising = []
    for k, (t0, dt, tau, sol) in enumerate(periods):
        F = reaction_on(model, tau, sol, np.array([0.0, dt]))
        r = np.abs(F[0]) / F[1]
        rising.append((r[1] - r[0], k, t0, dt, tau, sol, r))
    _, k, t0, dt, tau, sol, r = max(rising, key=lambda v: v[0])
    assert r[1] > r[0] and dt == pytest.approx(CTC40.control_period)
    mu = 0.5 * (r[0] + r[1])
    i = int(np.flatnonzero(np.isclose(ref.t, t0))[-1])
    x, t_ref = np.r_[ref.q[i], ref.dq[i]], ref.t_ref[i]

    def call(*a):
        return [np.array(v).ravel() for v in cl.period_fn(*a)]
    at = locate_contact_loss(call, x, np.zeros(5), t_ref, dt, cl.gains,
                             replace(PINNED, stance_foot="unilateral", friction=mu), "slip")

    def excess(s):
        Fs = reaction_on(model, tau, sol, s).ravel()
        return abs(Fs[0]) / Fs[1] - mu
    assert 0 < at < dt and abs(at - brentq(excess, 0.0, dt, xtol=1e-13)) < 1e-6


def test_a_pinned_foot_records_what_a_unilateral_one_falls_on(model, gait):
    cl = ClosedLoop(model, CTC40, gait, Uncertainty.case("200"),
                    replace(PINNED, friction=0.2))
    sim = cl.run()
    c = sim.metrics["stance_contact"]
    assert not sim.fell and c["slip_periods"] > 0 and c["first_slip_t"] is not None
    assert c["friction"] == 0.2 and c["checked_per_period"] == PINNED.substeps + 1


def _events(normal, ratio):
    ev = np.zeros((1, len(EVENT_NAMES)))
    ev[0, E["normal_force"]], ev[0, E["friction_ratio"]] = normal, ratio
    ev[0, E["hip_height"]] = 0.8
    return ev


@pytest.mark.parametrize("normal,ratio,kind", [
    (100.0, 0.79, ""), (100.0, 0.8, ""), (100.0, 0.81, "slip"),
    (1e-3, 0.0, ""), (0.0, 0.0, "lift"), (-50.0, 0.0, "lift"),
    (-50.0, 5.0, "lift"),                 # lifted: the ratio means nothing
])
def test_each_side_of_the_friction_cone_and_of_zero_normal_force(normal, ratio, kind):
    s = SimulationSettings(friction=0.8)
    ev = _events(normal, ratio)
    assert contact_loss(ev[0], s) == kind
    assert bool(fall_masks(np.zeros((1, 10)), ev, s)[0]) == bool(kind)
    lift, slip = contact_loss_masks(ev, replace(s, stance_foot="pinned"))
    assert not lift.any() and not slip.any()            # pinned: recorded, never a fall
    # a period whose swing foot touches down is judged up to the touchdown, not here
    assert not fall_masks(np.zeros((1, 10)), ev, s, touching=np.array([True]))[0]


def test_lift_and_slip_are_fall_kinds():
    assert set(FALL_KINDS.values()) >= {"lift", "slip"}
    assert fall_kind("stance foot slipped (|F_t| / F_n = 1.68 > μ = 0.8) at t = 1 s") == "slip"
    assert fall_kind("stance foot lifted off the ground (normal force -3.0 N) at t = 1 s") == "lift"


def test_the_friction_setting_is_checked():
    from gaitopt.core.errors import SpecError
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(SpecError):
            SimulationSettings(friction=bad)


# ------------------------------------------------------------ pushes
def test_a_push_asks_the_ground_for_the_flight_models_base_impulse(model, rng):
    """The impulse on the pinned stance foot during a push, from the 7-DOF model's base rows
    of the impulsive equation (D_a[5:7] Δθ̇_a = (P, 0) + I_ground: the push acts at the
    torso's COM, which moves one for one with the base)."""
    from gaitopt.control.period import build_push
    push = build_push(model)
    for _ in range(3):
        q, dq, P = rng.uniform(-0.4, 0.4, 5), rng.normal(size=5), float(rng.normal(scale=20))
        x_plus, ground = (np.array(v).ravel() for v in push(np.r_[q, dq], P))
        dth = model.M @ (x_plus[5:] - dq)
        D = np.array(model.flight_mass_matrix(np.r_[model.M @ q, 0, 0]))
        expected = D[5:7, :5] @ dth - np.array([P, 0.0])
        assert np.abs(ground - expected).max() < 1e-9 * max(1.0, abs(P))


def test_a_push_records_the_impulse_it_asks_of_the_ground(model, gait):
    """Recorded in stance_contact, equal to the push Function's at the state it met, and
    the same with a unilateral foot (an instantaneous push is not judged: its ground
    impulse is tiny beside the weight's over any real push's duration)."""
    from gaitopt.control.period import build_push
    from gaitopt.control.spec import Push
    push = Push(step=1, time=0.1, impulse=40.0)
    loop = ClosedLoop(model, CTC40, gait, Uncertainty.case("none"), PINNED, study=True)
    sim = loop.run(2, push=push)
    k = int(np.ceil(0.1 / CTC40.control_period))                    # the push's period
    x_then = np.r_[sim.q[k], sim.dq[k]]                               # the state it met
    expected = np.array(build_push(model)(x_then, 40.0)[1]).ravel()
    got = sim.metrics["stance_contact"]["push_ground_impulse"]
    assert np.abs(np.array(got) - expected).max() < 1e-9
    # what the docstring claims: less than the weight gives the foot over a 10 ms push
    assert abs(expected[1]) < model.params.total_mass * model.params.g * 0.01
    assert ClosedLoop(model, CTC40, gait, Uncertainty.case("none"), PINNED,
                      study=True).run(2).metrics["stance_contact"]["push_ground_impulse"] is None


def test_simulate_takes_the_grounds_friction_and_refuses_a_bad_one(model, gait, tmp_path,
                                                                   capsys):
    import json
    from gaitopt.app.cli import main
    from gaitopt.app.io import write_gait
    write_gait(tmp_path / "gait.npz", gait, model.params)
    args = ["simulate", "ctc", "--gait", str(tmp_path / "gait.npz"), "--steps", "2", "-q"]
    assert main(args + ["--friction", "0.05", "--out", str(tmp_path / "icy")]) == 0
    s = json.loads((tmp_path / "icy" / "summary.json").read_text())
    assert s["fell"] and s["stance_contact"]["friction"] == 0.05
    assert s["stance_contact"]["loss"]["kind"] == "slip" and "slipped" in s["fall_reason"]
    assert s["stance_friction_ratio_max"] > 0.05
    assert "largest |F_t| / F_n" in capsys.readouterr().out
    assert main(args + ["--friction", "0", "--out", str(tmp_path / "bad")]) == 2
    assert "--friction" in capsys.readouterr().err and not (tmp_path / "bad").exists()


def test_a_reference_that_needs_a_pinned_foot_is_said_before_walking(model, gait, capsys):
    """The reference's own ground reaction (the model along the gait's fine grid) against
    μ: a warning naming --pinned-stance when it leaves the cone, none when it does not or
    when the foot is pinned anyway."""
    from gaitopt.app.text import warn_reference_contact
    from gaitopt.control.laws import reference_stance_contact
    c = reference_stance_contact(gait, model)
    q, dq, ddq = (np.asarray(gait.info[k]) for k in ("q_fine", "dq_fine", "ddq_fine"))
    F = np.array(model.stance_force(q.T, dq.T, ddq.T))
    assert c["normal_force_min"] == pytest.approx(F[1].min())
    assert c["friction_ratio_max"] == pytest.approx((np.abs(F[0]) / F[1]).max())
    warn_reference_contact(gait, SimulationSettings())
    assert capsys.readouterr().err == ""                 # inside the cone at μ = 0.8
    low = 0.5 * c["friction_ratio_max"]
    warn_reference_contact(gait, SimulationSettings(friction=low))
    err = capsys.readouterr().err
    assert f"more than μ = {low:g}" in err and "--pinned-stance" in err
    warn_reference_contact(gait, SimulationSettings(friction=low, stance_foot="pinned"))
    assert capsys.readouterr().err == ""


def test_the_tracking_errors_are_what_their_documentation_says(pinned_walk):
    """error_mean / max: Σ_j |e_j| (eq. 5.1) averaged / maximised over the samples after the
    exclusion window; rms: √(mean Σ_j e_j²), so ‖e‖₂ ≤ ‖e‖₁ makes it at most the mean's
    1-norm counterpart sample by sample — recomputed here from the samples themselves."""
    cl, sim, _ = pinned_walk
    m = sim.metrics
    keep = sim.t_ref >= cl.settings.exclude_after_switch
    e = sim.q - sim.q_d
    l1 = np.abs(e).sum(axis=1)[keep]
    assert m["mean_tracking_error"] == pytest.approx(l1.mean(), rel=1e-12)
    assert m["max_tracking_error"] == pytest.approx(l1.max(), rel=1e-12)
    rms = np.sqrt(np.mean((e ** 2).sum(axis=1)[keep]))
    assert m["rms_tracking_error"] == pytest.approx(rms, rel=1e-12)
    assert np.all(np.sqrt((e ** 2).sum(axis=1)) <= np.abs(e).sum(axis=1) + 1e-15)
