"""Walking on a slope (the model-files issue's terrain): the five-link model with the
ground tilted, a periodic gait down and up a slope, and computed torque walking it.

Tolerances: energy balance over a step 2 % of the gravity term (quadrature of the torque
power on the fine grid), static identities 1e-12.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gaitopt.app.spec import parse_problem
from gaitopt.control import ClosedLoop, ControllerSpec, Uncertainty
from gaitopt.model.biped import BipedModel
from gaitopt.nlp.solve import solve_problem
from test_control import SMOOTH

ROOT = Path(__file__).resolve().parent.parent


def slope_gait(slope: float):
    problem = {**SMOOTH, "nlp": {**SMOOTH["nlp"], "intervals": 24}, "terrain": {"slope": slope}}
    spec = parse_problem(problem, "slope.toml")
    nlp, res = solve_problem(spec)
    assert res.success, res.verification.failures
    return nlp.model, res.gait


@pytest.fixture(scope="module", params=[0.05, -0.05], ids=["down", "up"])
def on_slope(request):
    return request.param, *slope_gait(request.param)


def test_gravity_on_a_slope_is_the_tilted_vector(rng):
    """G(q) = -Σ m_i J_ci^T g_vec with g_vec = g (sin γ, -cos γ) in the slope's frame."""
    import casadi as ca
    gamma = 0.07
    m = BipedModel(slope=gamma)
    flat = BipedModel()
    q = ca.SX.sym("q", 5)
    th = ca.mtimes(ca.DM(m.M), q)
    from gaitopt.model.kinematics import body_geometry
    geo = body_geometry(th, m.params)
    gvec = m.params.g * ca.DM([np.sin(gamma), -np.cos(gamma)])
    G = -sum(m.params.m[i] * ca.mtimes(ca.jacobian(geo.coms[i], q).T, gvec) for i in range(5))
    Gf = ca.Function("G", [q], [G])
    for _ in range(3):
        qq = rng.normal(scale=0.4, size=5)
        assert np.abs(np.array(Gf(qq)) - np.array(m.gravity(qq))).max() < 1e-12
        assert np.abs(np.array(m.mass_matrix(qq)) - np.array(flat.mass_matrix(qq))).max() == 0


def test_a_step_on_a_slope_gains_m_g_L_sin_gamma(on_slope):
    """The energy balance of one periodic step: the torques' work, the impact's loss and
    gravity's M g L sin γ (the walker descends L sin γ per step) add up to zero."""
    slope, model, gait = on_slope
    t, q, dq = (gait.info[k] for k in ("t_fine", "q_fine", "dq_fine"))
    tau = gait.info["tau_fine"]
    power = np.sum(tau * dq, axis=1)
    work = float(np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(t)))
    q_m, dq_m = gait.q[-1], gait.dq[-1]
    q_p, dq_p = (np.array(v).ravel() for v in model.transition(q_m, dq_m))   # new stance
    loss = float(model.kinetic_energy(q_p, dq_p)) - float(model.kinetic_energy(q_m, dq_m))
    gravity = model.params.total_mass * model.params.g * gait.step_length * np.sin(slope)
    assert abs(work + loss + gravity) < 0.02 * abs(gravity), (work, loss, gravity)
    # the stance-foot force is measured in the slope's frame: normal along its normal
    assert gait.info["grf"][:, 1].min() > 0


def test_computed_torque_walks_down_and_up_the_slope(on_slope):
    slope, model, gait = on_slope
    cl = ClosedLoop(model, ControllerSpec(name="ctc", kind="ctc", lam=40.0), gait,
                    Uncertainty.case("none"))
    sim = cl.run(5)
    assert sim.steps_completed == 5 and not sim.fell
    assert cl.model.slope == slope and cl.estimated.slope == slope


def test_a_gait_file_keeps_its_slope(on_slope, tmp_path):
    from gaitopt.app.io import read_gait, write_gait
    from gaitopt.app.workflows import gait_model
    slope, model, gait = on_slope
    write_gait(tmp_path / "gait.npz", gait, model.params)
    back = read_gait(tmp_path / "gait.npz")
    assert back.info["slope"] == slope and gait_model(back).slope == slope


def test_compass_gait_walks_down_stairs(tmp_path):
    """Stairs on level ground (problems/compass-gait-stairs.toml): a fixed point to 1e-10
    whose heel strike is at the stair's height, and — by energy, not by the map — the
    kinetic energy the impact takes equals the potential energy one stair gives,
    M g |h| (passive: energy is conserved between impacts)."""
    import json
    from gaitopt.app.cli import main
    import thesis_forms as tf
    from gaitopt.model.chain import ChainModel
    from gaitopt.model.chain_spec import load_chain
    out = tmp_path / "stairs"
    assert main(["limit-cycle", str(ROOT / "problems/compass-gait-stairs.toml"), "--out",
                 str(out), "-q"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["stable"] and s["residual"] < 1e-10 and s["step_height"] == -0.028
    spec = load_chain(ROOT / "problems/robots/compass-gait.toml")
    model = ChainModel(spec, 0.0)
    x, T, n = np.array(s["fixed_point"]), s["step_period"], spec.n
    xT = tf.passive_flow(model, x, T)          # DOP853: apart from the loop's RK4
    foot = np.array(model.swing_foot(xT[:n])).ravel()
    assert foot[1] == pytest.approx(-0.028, abs=1e-10) and foot[0] == pytest.approx(
        s["step_length"], abs=1e-12)
    K_minus = float(model.energy(xT[:n], xT[n:]) - model.energy(xT[:n], 0 * xT[n:]))
    q_plus, dq_plus = (np.array(v).ravel() for v in model.transition(xT[:n], xT[n:]))
    K_plus = float(model.energy(q_plus, dq_plus) - model.energy(q_plus, 0 * dq_plus))
    mass = sum(link.m for link in spec.links) + spec.hip_mass + 2 * spec.foot_mass
    assert mass == pytest.approx(spec.total_mass)
    assert K_minus - K_plus == pytest.approx(mass * spec.g * 0.028, rel=1e-8)


def stairs_gait(model, height: float):
    import copy
    d = copy.deepcopy(SMOOTH)
    d["terrain"] = {"step_height": height}
    d["nlp"]["intervals"] = 30
    spec = parse_problem(d, "stairs.toml")
    assert spec.nlp.step_height == height
    nlp, res = solve_problem(spec, model)
    assert res.success, res.verification.failures
    return res.gait


@pytest.fixture(scope="module", params=[0.05, -0.05], ids=["up", "down"])
def on_stairs(request, model):
    return request.param, stairs_gait(model, request.param)


def test_five_link_gait_up_and_down_stairs(model, on_stairs):
    """[terrain] step_height for the NLP: the heel strike on the next stair (by the joint
    positions), the body's COM a stair higher (lower) at the end than at the start (by the
    COM Function: with q(0) = R q(T) that is the climb per step), the swing foot above the
    stair under it between the mesh points (the verifier)."""
    height, g = on_stairs
    foot = np.array(model.joint_positions(g.q[-1]))[:, -1]
    assert foot[1] == pytest.approx(height, abs=1e-8) and foot[0] == pytest.approx(0.3)
    start = np.array(model.joint_positions(g.q[0]))[:, -1]
    assert start[1] == pytest.approx(-height, abs=1e-8)       # it left the stair behind
    rise = float(np.array(model.com(g.q[-1])).ravel()[1] - np.array(model.com(g.q[0])).ravel()[1])
    assert rise == pytest.approx(height, abs=1e-7)
    assert g.info["step_height"] == height


def test_computed_torque_walks_up_and_down_stairs(model, on_stairs):
    """The closed loop on stairs: every heel strike on the next tread (the stance foot's
    stair by its position along the ground, which the loop carries), at that tread's height
    relative to the stance foot (the pre-impact state's swing foot, by the model), ten
    stairs in ten steps."""
    from gaitopt.control.stairs import Stairs
    height, g = on_stairs
    cl = ClosedLoop(model, ControllerSpec(name="c", kind="ctc", lam=20.0), g, Uncertainty.case("none"))
    r = cl.run(10)
    assert r.steps_completed == 10 and not r.fell, r.fall_reason
    stairs = Stairs.for_gait(g)
    assert list(stairs.stair(r.stance_positions)) == list(range(11))
    for x in r.heel_strike_states:
        assert float(np.array(model.swing_foot(x[:5]))[1, 0]) == pytest.approx(height, abs=1e-7)
    assert r.metrics["stairs_walked"] == 10
    assert r.metrics["height_change"] == pytest.approx(10 * height)
    assert r.metrics["mean_tracking_error"] < 0.01


def test_a_level_gait_on_stairs_hits_the_first_riser(model):
    """A level-ground gait (clearance 3 cm) walked up stairs of 5 cm: the swing foot meets
    the front of the next stair below its tread, which is a fall, not a heel strike; the
    step map (every step from the middle of its tread) meets the same riser."""
    from gaitopt.analysis.step_map import StepMap
    from gaitopt.control.stairs import Stairs
    from gaitopt.core.errors import SolverError
    problem = {**SMOOTH, "nlp": {**SMOOTH["nlp"], "intervals": 24}}
    nlp, res = solve_problem(parse_problem(problem, "level.toml"), model)
    assert res.success
    stairs = Stairs(height=0.05, tread=0.3, first_edge=0.15)
    ctc = ControllerSpec(name="c", kind="ctc", lam=20.0)
    r = ClosedLoop(model, ctc, res.gait, Uncertainty.case("none"), stairs=stairs).run(3)
    assert r.fell and r.steps_completed == 0 and "front of a stair" in r.fall_reason
    assert r.contact is not None and r.contact.foot_x == pytest.approx(0.15, abs=1e-6)
    step_map = StepMap(ClosedLoop(model, ctc, res.gait, Uncertainty.case("none"),
                                  stairs=stairs))
    with pytest.raises(SolverError, match="front of a stair"):
        step_map(np.r_[res.gait.q[0], res.gait.dq[0]], jacobian=False)
