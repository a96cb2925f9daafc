"""One closed loop and one step map for every robot (issue #27): the chain robots from model
files walk, and are analysed, by the same compiled loop as the thesis's five-link robot.

The checks use other expressions than the code under test: the thesis robot built as a
chain (absolute angles θ, derived from its own energies) against ``BipedModel`` (relative
angles q); computed torque's error dynamics ë + 2λė + λ²e = 0 are linear, so the two
robots' closed loops must walk the same motion, θ = M q, to round-off, model errors
included (§4.3's estimate maps through the same linear change of coordinates)."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gaitopt.control.closed_loop import ClosedLoop
from gaitopt.control.settings import SimulationSettings
from gaitopt.control.spec import ControllerSpec, Uncertainty
from gaitopt.core.errors import SpecError
from gaitopt.model.chain import ChainModel
from gaitopt.model.chain_spec import load_chain, thesis_chain
from gaitopt.nlp.chain_gait import ChainGaitSpec, as_reference_gait, solve_chain_gait

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def thesis_as_chain():
    return ChainModel(replace(thesis_chain(), actuated=(True,) * 5))


@pytest.fixture(scope="module")
def kneed_walker():
    """The kneed walker with a motor at every joint and its 0.3 m gait (N = 40)."""
    spec = replace(load_chain(ROOT / "problems/robots/kneed-walker.toml"),
                   actuated=(True,) * 4)
    model = ChainModel(spec, 0.0)
    gait = solve_chain_gait(model, ChainGaitSpec(intervals=40, step_length=0.3,
                                                 actuated=(True,) * 4, period_max=1.5))
    return model, gait, as_reference_gait(model, gait)


def _in_absolute_angles(gait, M):
    """The five-link gait with every angle array mapped θ = M q."""
    info = {k: (np.asarray(v) @ M.T if k in ("q_fine", "dq_fine", "ddq_fine") else v)
            for k, v in gait.info.items()}
    return replace(gait, q=gait.q @ M.T, dq=gait.dq @ M.T, ddq=gait.ddq @ M.T, info=info)


def test_the_chain_robots_new_functions_match_the_five_link_robot(model, thesis_as_chain,
                                                                  rng):
    """stance_force, com, hip, torso_angle, torso_com and inverse_dynamics of the thesis
    chain (absolute angles) equal BipedModel's (relative angles) at random states, 1e-10."""
    c, M = thesis_as_chain, model.M
    for _ in range(3):
        q, dq, ddq = (rng.uniform(-0.6, 0.6, 5) for _ in range(3))
        th, dth, ddth = M @ q, M @ dq, M @ ddq
        for name, a, b in (("stance_force", (q, dq, ddq), (th, dth, ddth)),
                           ("com", (q,), (th,)), ("hip", (q,), (th,)),
                           ("torso_angle", (q,), (th,)), ("torso_com", (q,), (th,))):
            np.testing.assert_allclose(np.array(getattr(c, name)(*b)).ravel(),
                                       np.array(getattr(model, name)(*a)).ravel(),
                                       atol=1e-10, err_msg=name)
        # generalised forces map by the transpose: tau_q = Mᵀ tau_θ
        np.testing.assert_allclose(M.T @ np.array(c.inverse_dynamics(th, dth, ddth)).ravel(),
                                   np.array(model.inverse_dynamics(q, dq, ddq)).ravel(),
                                   atol=1e-9)


def test_the_chain_stance_force_balances_the_robots_momentum(kneed_walker, rng):
    """F = Σ m_i a_i − m g written link by link from the joint points (a different
    expression from the code's centre of mass), for the kneed walker on a slope."""
    spec = kneed_walker[0].spec
    m = ChainModel(spec, 0.07)
    th, dth, ddth = (rng.uniform(-0.4, 0.4, m.n) for _ in range(3))
    h = 1e-4
    P = lambda t: np.array(m.joint_points(th + t * dth + 0.5 * t ** 2 * ddth))
    acc = (P(h) - 2 * P(0) + P(-h)) / h ** 2            # every joint point's acceleration
    k = len(spec.leg)
    a_com = np.zeros(2)
    links = list(spec.leg) + list(reversed(spec.leg))
    stance_pts = list(range(k + 1))
    swing_pts = list(range(k, m.n + 1))
    for i, lk in enumerate(links):                       # COM at c from the foot-side joint
        if i < k:
            lo, hi = stance_pts[i], stance_pts[i + 1]
            frac = lk.c / lk.l
        else:
            j = i - k
            lo, hi = swing_pts[j], swing_pts[j + 1]      # from the hip down: c from the foot
            frac = 1 - lk.c / lk.l
        a_com += lk.m * (acc[:, lo] + frac * (acc[:, hi] - acc[:, lo]))
    a_com += spec.hip_mass * acc[:, k] + spec.foot_mass * acc[:, -1]
    g = spec.g * np.array([np.sin(0.07), -np.cos(0.07)])
    want = a_com - spec.total_mass * g
    np.testing.assert_allclose(np.array(m.stance_force(th, dth, ddth)).ravel(), want,
                               rtol=1e-5, atol=1e-4)


@pytest.mark.parametrize("case", ["none", "40"])
def test_the_thesis_chain_walks_the_five_link_robots_motion(model, thesis_as_chain,
                                                            smooth24_gait, case):
    """Computed torque on the thesis robot built as a chain walks θ = M q of the
    five-link loop: the same samples, heel-strike times and torques (τ_q = Mᵀ τ_θ) to
    1e-9, with the exact model and with every parameter 40 % off."""
    spec = ControllerSpec(name="ctc", kind="ctc", lam=20.0)
    settings = SimulationSettings(steps=4)
    unc = Uncertainty.case(case)
    five = ClosedLoop(model, spec, smooth24_gait, unc, settings).run()
    chain = ClosedLoop(thesis_as_chain, spec, _in_absolute_angles(smooth24_gait, model.M),
                       unc, settings).run()
    assert five.steps_completed == chain.steps_completed == 4
    assert len(five.t) == len(chain.t)
    np.testing.assert_allclose(chain.t, five.t, atol=1e-9)
    np.testing.assert_allclose(chain.q, five.q @ model.M.T, atol=1e-9)
    np.testing.assert_allclose(chain.dq, five.dq @ model.M.T, atol=1e-8)
    np.testing.assert_allclose(chain.tau @ model.M, five.tau, atol=1e-6)
    np.testing.assert_allclose(chain.step_times, five.step_times, atol=1e-9)


@pytest.mark.parametrize("kind", ["ctc", "smc"])
def test_ctc_and_smc_walk_the_kneed_walker(kneed_walker, kind):
    """The kneed walker (a model file's robot) walks 5 steps under CTC and SMC in the
    compiled loop: every heel strike physical (the loop accepts no other) and at the
    reference's step time to 1 %; its stance foot pushes on the ground all along; with
    40 % model errors the tracking error grows but the walk holds."""
    model, gait, ref = kneed_walker
    spec = ControllerSpec(name=kind, kind=kind, lam=20.0)
    runs = {case: ClosedLoop(model, spec, ref, Uncertainty.case(case),
                             SimulationSettings(steps=5)).run() for case in ("none", "40")}
    for case, r in runs.items():
        assert not r.fell and r.steps_completed == 5, (case, r.fall_reason)
        np.testing.assert_allclose(np.diff(np.r_[0.0, r.step_times]), gait.T, rtol=0.01)
        assert r.metrics["stance_normal_force_min"] > 0
        assert all(c.impulse[1] > 0 for c in r.heel_strikes)
        assert r.q.shape[1] == model.n and r.heel_strike_states.shape == (5, 2 * model.n)
    assert runs["none"].metrics["mean_tracking_error"] < 5e-3
    assert (runs["40"].metrics["mean_tracking_error"]
            > 2 * runs["none"].metrics["mean_tracking_error"])


def test_a_given_estimate_replaces_the_uncertainty(kneed_walker):
    """``estimated=``: the controller's model is the one given.  A true robot whose hip is
    20 % heavier than the controller believes still walks, with a larger error than the
    exact model's."""
    model, _, ref = kneed_walker
    heavy = ChainModel(replace(model.spec, hip_mass=1.2 * model.spec.hip_mass), 0.0)
    spec = ControllerSpec(name="ctc", kind="ctc", lam=20.0)
    exact = ClosedLoop(model, spec, ref, settings=SimulationSettings(steps=5)).run()
    off = ClosedLoop(heavy, spec, ref, settings=SimulationSettings(steps=5),
                     estimated=model).run()
    assert not off.fell and off.steps_completed == 5
    assert off.metrics["mean_tracking_error"] > 2 * exact.metrics["mean_tracking_error"]


def test_motors_the_law_needs_are_checked(kneed_walker):
    """CTC on a robot without an ankle motor, hzd_io without an HZD gait or without a knee
    motor, and SMC gains for another number of joints are refused, naming the key."""
    model, _, ref = kneed_walker
    no_ankle = ChainModel(replace(model.spec, actuated=(False, True, True, True)), 0.0)
    with pytest.raises(SpecError, match="no motor at stance ankle") as exc:
        ClosedLoop(no_ankle, ControllerSpec(name="c", kind="ctc", lam=20.0), ref)
    assert exc.value.key == "controller.kind"
    with pytest.raises(SpecError, match="needs an HZD gait"):     # a gait without outputs
        ClosedLoop(model, ControllerSpec(name="h", kind="hzd_io", lam=20.0), ref)
    idle_knee = ChainModel(replace(model.spec, actuated=(False, False, True, True)), 0.0)
    with pytest.raises(SpecError, match="no[ne]* at stance shank/stance thigh"):
        ClosedLoop(idle_knee, ControllerSpec(name="h", kind="hzd_io", lam=20.0), ref)
    bad = ControllerSpec(name="s", kind="smc", lam=20.0, eta=(1.0, 2.0, 3.0, 4.0, 5.0))
    with pytest.raises(SpecError, match="5 switching gains for a robot of 4") as exc:
        ClosedLoop(model, bad, ref)
    assert exc.value.key == "controller.eta"
    one = ControllerSpec(name="s", kind="smc", lam=20.0, eta=(3.0,) * 5)
    np.testing.assert_array_equal(ClosedLoop(model, one, ref).eta, np.full(4, 3.0))


def test_the_step_map_of_a_chain_robot_agrees_with_differences(kneed_walker):
    """The one step map on the kneed walker under SMC with 40 % errors: a fixed point to
    1e-10, a stable orbit, and the Jacobian by sensitivities equal to central differences
    of the walked map (which the check resolves: its largest entry is 1000x their
    disagreement)."""
    from gaitopt.analysis.stability import analyse
    from gaitopt.analysis.step_map import StepMap
    model, _, ref = kneed_walker
    cl = ClosedLoop(model, ControllerSpec(name="smc", kind="smc", lam=20.0), ref,
                    Uncertainty.case("40"))
    res = analyse(StepMap(cl))
    assert res.fixed_point.shape == (2 * model.n,) and res.jacobian.shape == (8, 8)
    assert res.fixed_point_residual < 1e-10 and res.stable
    assert res.fd_check_resolved and res.fd_check_relative_error < 1e-5


def test_a_chain_gait_file_round_trips_as_the_reference_gait(kneed_walker, tmp_path):
    """gait.npz of a chain robot keeps q = θ and the robot's record (motors included): read
    back, it is the same reference and builds the same robot; a broken record is named."""
    from gaitopt.app import io
    from gaitopt.app.workflows import gait_model
    from gaitopt.core.gait_file import gait_arrays, read_gait
    model, _, ref = kneed_walker
    io.write_npz(tmp_path / "gait.npz", **gait_arrays(ref))
    back = read_gait(tmp_path)
    for k in ("t", "q", "dq", "ddq", "tau", "V", "foot"):
        np.testing.assert_array_equal(getattr(back, k), getattr(ref, k))
    robot = gait_model(back)
    assert robot.spec == replace(model.spec, source=robot.spec.source)
    assert robot.actuated == (True,) * 4
    arrays = gait_arrays(ref)
    arrays["robot_json"] = np.array("[1, 2]")
    del arrays["checksums_json"]
    io.write_npz(tmp_path / "bad.npz", **arrays)
    with pytest.raises(SpecError) as exc:
        read_gait(tmp_path / "bad.npz")
    assert exc.value.key == "robot_json"


@pytest.mark.slow          # ~15 s with an empty compile cache: an NLP, a loop, a step map
def test_optimize_simulate_and_stability_of_a_model_files_robot(tmp_path, capsys):
    """The commands a user types for a robot from a model file: ``optimize`` (the chain
    problem), then ``simulate`` and ``stability`` of its result folder, each with a
    summary.json naming the robot."""
    import json
    from gaitopt.app.cli import main
    g, s, f = tmp_path / "g", tmp_path / "s", tmp_path / "f"
    assert main(["optimize", "kneed-walker-actuated", "--out", str(g), "--quiet"]) == 0
    assert main(["simulate", "smc", "--gait", str(g), "--steps", "4", "--uncertainty", "40",
                 "--out", str(s), "--quiet"]) == 0
    sim = json.loads((s / "summary.json").read_text())
    assert sim["steps_completed"] == 4 and not sim["fell"]
    assert sim["robot"]["name"] == "kneed-walker" and sim["robot"]["n"] == 4
    assert sim["thesis_mean_tracking_error"] is None
    assert main(["stability", "ctc", "--gait", str(g), "--out", str(f), "--quiet"]) == 0
    st = json.loads((f / "summary.json").read_text())
    assert st["stable"] and len(st["fixed_point"]) == 8 and "stance shank" in st["section"]
    capsys.readouterr()


def test_the_chains_parametric_terms_are_its_model(kneed_walker, rng):
    """dynamics_terms(θ, θ̇, p) at the robot's own parameters is its D, h, G, and at
    uniformly scaled ones the scaled robot's (a second derivation against the first), on
    a slope, to 1e-12."""
    spec = kneed_walker[0].spec
    m = ChainModel(spec, 0.05)
    f, p = m.dynamics_terms_function(), m.parameter_vector()
    n = m.n
    assert len(p) == sum(m.parameter_groups) == 4 * n + 2
    est = m.scaled(0.3, -0.2, 0.05, 0.1)
    scale = np.r_[[1.3] * (n + 2), [0.8] * n, [1.05] * n, [1.1] * n]
    th, dth = rng.uniform(-0.5, 0.5, n), rng.uniform(-1, 1, n)
    for robot, params in ((m, p), (est, p * scale)):
        D, h, G = (np.array(v) for v in f(th, dth, params))
        np.testing.assert_allclose(D, np.array(robot.mass_matrix(th)), atol=1e-12)
        np.testing.assert_allclose(h.ravel(), np.array(robot.bias(th, dth)).ravel(), atol=1e-12)
        np.testing.assert_allclose(G.ravel(), np.array(robot.gravity(th)).ravel(), atol=1e-12)


def test_a_study_walk_of_a_chain_robot_is_the_loop_with_that_estimate(kneed_walker):
    """A robustness study's loop (the estimate a run-time input) walking a sample with
    global errors e walks exactly what the ordinary loop with the robot scaled by e walks
    (the estimate folded into its C); the sample's rows are sized by the robot."""
    from gaitopt.control.spec import Sample
    model, _, ref = kneed_walker
    e = (0.2, 0.4, 0.05, 0.05)
    spec = ControllerSpec(name="ctc", kind="ctc", lam=20.0)
    settings = SimulationSettings(steps=3)
    sample = Sample(errors=tuple((v,) * k for v, k in zip(e, model.parameter_groups)))
    study = ClosedLoop(model, spec, ref, settings=settings, study=True).run_sample(sample)
    plain = ClosedLoop(model, spec, ref, settings=settings, estimated=model.scaled(*e)).run()
    assert study.steps_completed == plain.steps_completed == 3
    np.testing.assert_allclose(study.q, plain.q, atol=1e-10)
    five_link = Sample()                           # 5 errors a quantity: refused, named
    with pytest.raises(SpecError, match="has \\[6, 4, 4, 4\\]") as exc:
        ClosedLoop(model, spec, ref, settings=settings, study=True).run_sample(five_link)
    assert exc.value.key == "sample.e_m"


@pytest.mark.slow          # ~20 s with an empty compile cache: two study loops
def test_robustness_of_a_model_files_robot(tmp_path, capsys):
    """``gaitopt robustness`` on the kneed walker's gait (its problem file): the rows carry
    one error per link and point mass (6 masses, 4 of the rest), every walk has an
    outcome, and a worst walk's replay file walks to the same end under simulate."""
    import csv
    import json
    from gaitopt.app.cli import main
    out = tmp_path / "r"
    assert main(["robustness", "ctc", "smc", "--gait", "kneed-walker-actuated", "--study",
                 "study-thesis", "--set", "robustness.samples=6", "--workers", "1",
                 "--out", str(out), "--quiet"]) == 0
    rows = list(csv.DictReader((out / "samples.csv").open()))
    assert len(rows) == 12 and "e_m_6" in rows[0] and "e_I_4" in rows[0]
    assert "e_m_7" not in rows[0] and "e_I_5" not in rows[0]
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["controllers"]) == {"ctc", "smc"} and summary["walks"] == 12
    replay = sorted((out / "worst").glob("ctc-*.toml"))[0]
    index = int(replay.stem.split("sample")[1])
    row = next(r for r in rows if r["controller"] == "ctc" and int(r["sample"]) == index)
    assert main(["simulate", str(replay), "--gait", "kneed-walker-actuated", "--steps",
                 "10", "--out", str(tmp_path / "s"), "--quiet"]) == 0
    sim = json.loads((tmp_path / "s" / "summary.json").read_text())
    assert sim["steps_completed"] == int(row["steps"])
    assert sim["fell"] == (row["fell"] == "True")
    capsys.readouterr()


@pytest.mark.slow          # ~15 s: RABBIT's HZD gait solved, two closed loops compiled
def test_rabbit_as_a_chain_walks_its_hzd_gait_like_the_five_link_robot(tmp_path):
    """The HZD input-output law on any robot: RABBIT built as a chain (absolute angles,
    outputs the joint map's angles φ = P q_a, P = diag(1, 1, 1, −1)) walks its five-link HZD
    gait as the five-link robot does.  ÿ = v is equivariant under a constant linear change
    of outputs, so the two walks are θ = M q of each other, to 1e-8 over 8 steps."""
    from gaitopt.app.spec import load_problem
    from gaitopt.control.spec import load_controller
    from gaitopt.model.biped import BipedModel
    from gaitopt.nlp.solve import solve_problem
    from gaitopt.model.robot import robots_dir
    spec = load_problem(ROOT / "problems" / "hzd-rabbit.toml")
    five = BipedModel(spec.params)
    _, res = solve_problem(spec, five)
    assert res.success
    chain = ChainModel(load_chain(robots_dir() / "rabbit.toml"))
    P = np.diag([1.0, 1.0, 1.0, -1.0])
    hzd = dict(res.gait.info["hzd"], alpha=P @ np.asarray(res.gait.info["hzd"]["alpha"]))
    gait = _in_absolute_angles(res.gait, five.M)
    gait = replace(gait, info={**gait.info, "hzd": hzd})
    io = load_controller(ROOT / "controllers" / "hzd-io.toml")
    settings = SimulationSettings(steps=8)
    a = ClosedLoop(five, io, res.gait, settings=settings).run()
    b = ClosedLoop(chain, io, gait, settings=settings).run()
    assert a.steps_completed == b.steps_completed == 8
    np.testing.assert_allclose(b.t, a.t, atol=1e-9)
    np.testing.assert_allclose(b.q, a.q @ five.M.T, atol=1e-8)
    u = np.linalg.solve(chain.joint_matrix, b.tau.T).T      # the joints' torques
    assert np.abs(u[:, 0]).max() < 1e-9                      # none at the ankle
    # the one gait NLP's HZD kind on the chain: the same optimum (the virtual constraints'
    # family is the same under φ = P q_a), from the five-link gait as its first iterate
    from gaitopt.nlp.guess import pack_with_dynamics
    from gaitopt.nlp.problem import GaitNLP
    nlp = GaitNLP(chain, spec.nlp, "hzd")
    g = res.gait
    again = nlp.solve(pack_with_dynamics(nlp, g.step_period, g.q @ five.M.T, g.dq @ five.M.T,
                                         g.ddq @ five.M.T))
    assert again.success, (again.ipopt_status, again.verification.failures)
    assert again.objective == pytest.approx(res.objective, rel=1e-6)
    np.testing.assert_allclose(again.gait.q, g.q @ five.M.T, atol=1e-4)
    assert again.gait.info["hzd"]["y_plus_max"] < 1e-6
