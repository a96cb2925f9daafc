"""General planar chain bipeds (groundwork of the model-files issue): the five-link thesis
chain equals BipedModel, physics invariants of the compass gait, and its passive limit
cycle with Floquet multipliers by sensitivities against finite differences.

Tolerances: identities 1e-12 (matrices), 1e-9 (transition: a linear solve), energy over a
passive step 1e-9 J (SciPy's DOP853 at 1e-12), angular momentum through the impact 1e-10.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import thesis_forms as tf

from gaitopt.analysis.passive import PassiveWalker
from gaitopt.model.biped import BipedModel
from gaitopt.model.chain import ChainModel
from gaitopt.model.chain_spec import ChainSpec, Link, parse_chain, thesis_chain
from gaitopt.core.errors import SpecError

COMPASS = ChainSpec("compass-gait", (Link("leg", 5.0, 0.0, 1.0, 0.5),), hip_mass=10.0)
#: The compass gait's passive cycle on 3°, found by this code (θ⁺ of both legs, rates).
COMPASS_GUESS = np.array([-0.27, -0.27, 1.09, -0.38])


@pytest.fixture(scope="module")
def compass():
    return ChainModel(COMPASS, np.radians(3.0))


@pytest.mark.parametrize("slope", [0.0, 0.05])
def test_the_thesis_chain_is_the_five_link_model(rng, slope):
    """Every Function the two share, from the general chain (absolute angles θ) and from
    BipedModel (relative angles q = N θ, torques on q: generalised forces Nᵀ τ on θ), to
    1e-12; both are built on the same geometry and energies, the chain's impact by its KKT
    system, the five-link one by the thesis's flight model (eq. 2.46)."""
    from gaitopt.model.kinematics import RELABEL
    c, b = ChainModel(thesis_chain(), slope), BipedModel(slope=slope)
    A = lambda v: np.array(v)
    for _ in range(3):
        th, dth, tau = rng.normal(size=5), rng.normal(size=5), rng.normal(size=5)
        q, dq = b.N @ th, b.N @ dth
        pairs = [(c.mass_matrix(th), b.mass_matrix_theta(th)), (c.bias(th, dth), b.bias_theta(th, dth)),
                 (c.gravity(th), b.gravity_theta(th)), (c.energy(th, dth), b.energy(q, dq)),
                 (c.swing_foot(th), b.swing_foot(q)), (c.joint_points(th), b.joint_positions(q)),
                 (c.swing_foot_velocity(th, dth), b.swing_foot_velocity(q, dq)),
                 (b.N @ A(c.forward_dynamics(th, dth, b.N.T @ tau)), b.forward_dynamics(q, dq, tau)),
                 (b.N @ A(c.impact(th, dth)[0]), b.impact(q, dq)),
                 (c.impact(th, dth)[1], b.impact_impulse(q, dq)),
                 (b.N @ A(c.transition(th, dth)[0]), b.transition(q, dq)[0]),
                 (b.N @ A(c.transition(th, dth)[1]), b.transition(q, dq)[1])]
        # (the impacts by two different solves: LAPACK's LU of the chain's KKT system, the
        # five-link model's Schur complement on L diag Lᵀ; a symbolic solve of the KKT
        # system, as before, differed by up to 4e-11)
        for i, (x, y) in enumerate(pairs):
            assert np.abs(A(x).ravel() - A(y).ravel()).max() < 1e-12, i
    assert np.allclose(c.relabel_matrix() @ c.relabel_matrix(), np.eye(5))
    assert np.array_equal(b.R, RELABEL)      # the derived exchange is eq. 2.47 as printed


def test_compass_gait_physics(compass, rng):
    for _ in range(3):
        th, dth = rng.normal(scale=0.4, size=2), rng.normal(size=2)
        D = np.array(compass.mass_matrix(th))
        assert np.allclose(D, D.T) and np.linalg.eigvalsh(D).min() > 0
        # impact: angular momentum about the new contact point is conserved, and the new
        # stance foot is at rest
        foot = np.array(compass.swing_foot(th)).ravel()
        L0 = float(compass.angular_momentum(th, dth, foot))
        tp, dtp = (np.array(v).ravel() for v in compass.transition(th, dth))
        L1 = float(compass.angular_momentum(tp, dtp, [0.0, 0.0]))
        assert abs(L1 - L0) < 1e-10
        dth_plus, _, v_base = (np.array(v).ravel() for v in compass.impact(th, dth))
        v_new = np.array(compass.swing_foot_velocity(th, dth_plus)).ravel() + v_base
        assert np.abs(v_new).max() < 1e-12          # (the old stance foot lifts: v_base)


def test_passive_energy_is_conserved_over_a_step(compass):
    x0 = COMPASS_GUESS
    xT = tf.passive_flow(compass, x0, 0.7)
    E0, E1 = (float(compass.energy(x[:2], x[2:])) for x in (x0, xT))
    assert abs(E1 - E0) < 1e-9


def test_compass_gait_limit_cycle_and_multipliers(compass):
    P = PassiveWalker(compass)
    lc = P.limit_cycle(COMPASS_GUESS)
    assert lc.residual < 1e-10 and lc.stable
    # a fixed point of the step map, walked by the event-located step
    x1, T, _ = P.step(lc.fixed_point)
    assert np.abs(x1 - lc.fixed_point).max() < 1e-9 and abs(T - lc.step_period) < 1e-9
    # the step descends the slope: heel strike on the slope, symmetric posture
    assert abs(lc.fixed_point[0] - lc.fixed_point[1]) < 1e-9 and lc.step_length > 0.3
    # multipliers by sensitivities against central differences of the step map
    fd = tf.step_map_multipliers_by_differences(P.step, lc.fixed_point)
    assert np.allclose(np.sort(np.abs(lc.multipliers))[::-1], fd, atol=1e-5)


def test_model_files_are_validated():
    with pytest.raises(SpecError) as err:
        parse_chain({"robot": {"leg": [{"m": 1.0, "l": 1.0, "c": 2.0}]}}, "r.toml")
    assert err.value.key == "robot.leg[0].c"
    with pytest.raises(SpecError) as err:
        parse_chain({"robot": {"leg": []}}, "r.toml")
    assert err.value.key == "robot.leg"
    spec = parse_chain({"robot": {"name": "cg", "hip_mass": 10.0,
                                  "leg": [{"m": 5.0, "l": 1.0, "c": 0.5}]}}, "cg.toml")
    assert spec.total_mass == 20.0 and spec.leg_length == 1.0
    with pytest.raises(SpecError) as err:
        parse_chain({"robot": {"actuated": [True], "leg": [{"m": 5.0, "l": 1.0, "c": 0.5}]}},
                    "cg.toml")
    assert err.value.key == "robot.actuated" and "2 true/false" in str(err.value)


@pytest.mark.slow          # several seconds; CI runs the slow checks too
def test_simplest_walker_reproduces_garcia_1998(tmp_path):
    """gaitopt limit-cycle problems/simplest-walker.toml: the stable long-period gait at
    γ = 0.009 as Garcia, Chatterjee, Ruina and Coleman (1998) print it, θ* = 0.20031090049,
    θ̇* = -0.19983247291 (their signs: θ of the stance leg, rates negative), from cycles at
    foot masses 1e-6 and 2e-6 extrapolated to 0; and the unstable short-period gait."""
    import json
    from gaitopt.app.cli import main
    out = tmp_path / "S"
    assert main(["limit-cycle", "simplest-walker", "--out", str(out), "-q"]) == 0
    s = json.loads((out / "summary.json").read_text())
    th, th2, w, _ = s["fixed_point"]
    assert abs(-th - 0.20031090049) < 1e-9 and abs(w - 0.19983247291) < 1e-9
    assert abs(th - th2) < 1e-12                      # the legs symmetric at heel strike
    assert s["stable"] and 0.5 < s["spectral_radius"] < 0.7
    for c in s["foot_mass_limit"]["cycles"]:
        assert c["residual"] < 1e-10
    short = s["other_cycles"][0]
    assert not short["stable"] and short["step_period"] < s["step_period"]
    assert abs(-short["fixed_point"][0] - 0.193937) < 1e-6
    for f in ("phase.png", "stick.png", "multipliers.png", "cycle.npz"):
        assert (out / f).stat().st_size > 1000


def test_compass_gait_command(tmp_path, capsys):
    import json
    from gaitopt.app.cli import main
    out = tmp_path / "C"
    assert main(["limit-cycle", "compass-gait", "--out", str(out), "-q"]) == 0
    printed = capsys.readouterr().out
    s = json.loads((out / "summary.json").read_text())
    assert f"step length {s['step_length']:.5f} m," in printed          # with its unit
    assert s["stable"] and s["fixed_point_check"] < 1e-10 and s["residual"] < 1e-10
    assert abs(s["slope"] - np.radians(3.0)) < 1e-15
    assert set(s) >= {"fixed_point", "multipliers", "spectral_radius", "stable", "step_period",
                      "step_length", "speed", "slope", "other_cycles"}


ROBOTS = sorted((Path(__file__).resolve().parent.parent / "problems" / "robots").glob("*.toml"))


@pytest.mark.parametrize("path", ROBOTS, ids=lambda p: p.stem)
def test_every_robot_file_is_physical(path, rng):
    """SPD mass matrix, energy conserved without torque (CVODES), angular momentum about the
    new contact conserved through the impact, for every shipped model file."""
    from gaitopt.model.chain_spec import load_chain
    spec = load_chain(path)
    m = ChainModel(spec, 0.02)
    n = spec.n
    for _ in range(2):
        th, dth = rng.normal(scale=0.3, size=n), rng.normal(scale=0.5, size=n)
        D = np.array(m.mass_matrix(th))
        assert np.linalg.eigvalsh(D).min() > 0
        xT = tf.passive_flow(m, np.r_[th, dth], 0.05)
        E0, E1 = float(m.energy(th, dth)), float(m.energy(xT[:n], xT[n:]))
        assert abs(E1 - E0) < 1e-9 * max(1.0, abs(E0))
        foot = np.array(m.swing_foot(th)).ravel()
        L0 = float(m.angular_momentum(th, dth, foot))
        tp, dtp = (np.array(v).ravel() for v in m.transition(th, dth))
        assert abs(float(m.angular_momentum(tp, dtp, [0.0, 0.0])) - L0) < 1e-9 * max(1, abs(L0))
        # plastic: the new stance foot is at rest after the impact (the old stance foot's
        # velocity plus the pinned chain's swing-foot velocity, not the impact's Jacobian)
        dth_plus, _, v_old = (np.array(v).ravel() for v in m.impact(th, dth))
        v_new = v_old + np.array(m.swing_foot_velocity(th, dth_plus)).ravel()
        assert np.abs(v_new).max() < 1e-9 * max(1.0, np.abs(dth).max())


def test_the_thesis_robot_file_is_the_builtin_model(rng):
    from gaitopt.model.chain_spec import load_chain
    c = ChainModel(load_chain([p for p in ROBOTS if p.stem == "thesis"][0]))
    b = BipedModel()
    th = rng.normal(size=5)
    assert np.abs(np.array(c.mass_matrix(th)) - np.array(b.mass_matrix_theta(th))).max() < 1e-12
    assert np.abs(np.array(c.gravity(th)) - np.array(b.gravity_theta(th))).max() < 1e-12


def test_compass_gait_cycle_as_commonly_quoted_from_goswami_1998():
    """The 3° cycle of Goswami, Thuilot and Espiau (1998) is commonly quoted as the
    post-impact state (θ_ns, θ_s, θ̇_ns, θ̇_s) = (0.3234, -0.2187, -0.3772, -1.0918), angles
    from the vertical.  Those four numbers are reproduced at g = 9.8 (not the preset's
    9.81: the rates scale as √g, the angles and multipliers not at all), compared in
    magnitude since the rates' sign convention differs between authors.  (Recalled, not
    checked against the paper, which could not be opened here.)"""
    from dataclasses import replace
    gamma = np.radians(3.0)
    lc = PassiveWalker(ChainModel(replace(COMPASS, g=9.8), gamma)).limit_cycle(COMPASS_GUESS)
    st, sw, w_st, w_sw = lc.fixed_point
    ours = np.abs([sw - gamma, st + gamma, w_sw, w_st])
    assert np.abs(ours - [0.3234, 0.2187, 0.3772, 1.0918]).max() < 5e-5
