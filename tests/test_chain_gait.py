"""Periodic gaits of chain bipeds by collocation (gaitopt.nlp.chain_gait), checked by other
methods: the compass gait's NLP against its passive limit cycle (CVODES shooting), and the
solved gaits' periodicity through the chain model's own impact map (not the NLP's KKT rows).

Tolerances: the trapezoidal gait converges to the passive cycle as O(h²): at N = 80 the
step time within 2e-4 s and the hip torque below 5e-3 N m of the passive (zero) torque.
The chain gaits are solved by the one gait NLP (Hermite-Simpson by default).
"""
from pathlib import Path

import numpy as np
import pytest

from gaitopt.analysis.passive import PassiveWalker
from gaitopt.model.chain import ChainModel, joint_map
from gaitopt.model.chain_spec import load_chain
from gaitopt.nlp.chain_gait import ChainGaitSpec, solve_chain_gait

ROOT = Path(__file__).resolve().parent.parent
SLOPE3 = 0.05235987755982989


def _robot(name: str, slope: float) -> ChainModel:
    return ChainModel(load_chain(ROOT / "problems" / "robots" / f"{name}.toml"), slope)


def _periodic_by_the_impact_map(model: ChainModel, g) -> None:
    tp, dtp = (np.array(v).ravel() for v in model.transition(g.theta[-1], g.dtheta[-1]))
    np.testing.assert_allclose(g.theta[0], tp, atol=1e-8)
    np.testing.assert_allclose(g.dtheta[0], dtp, atol=1e-7)
    _, F, v_old = (np.array(v).ravel() for v in model.impact(g.theta[-1], g.dtheta[-1]))
    assert F[1] > 0 and v_old[1] >= -1e-9


def test_compass_gait_nlp_converges_to_the_passive_limit_cycle():
    """On the 3° slope at the passive cycle's step length the least-effort gait is the
    passive one: the NLP's torque goes to zero at the trapezoid's second order and its
    step time and rates to those of the limit cycle found by Newton on the step map."""
    model = _robot("compass-gait", SLOPE3)
    lc = PassiveWalker(model).limit_cycle(np.array([-0.27, -0.27, 1.09, -0.38]))
    spec = dict(step_length=lc.step_length, ground=False, period_min=0.5, period_max=1.0,
                scheme="trapezoidal")
    g40 = solve_chain_gait(model, ChainGaitSpec(intervals=40, **spec))
    g80 = solve_chain_gait(model, ChainGaitSpec(intervals=80, **spec))
    assert g80.success
    u40, u80 = np.abs(g40.u).max(), np.abs(g80.u).max()
    assert u80 < 5e-3 and 3.0 < u40 / u80 < 5.0
    assert abs(g80.T - lc.step_period) < 2e-4
    np.testing.assert_allclose(np.r_[g80.theta[0], g80.dtheta[0]], lc.fixed_point, atol=2e-3)
    _periodic_by_the_impact_map(model, g80)


def _work_equals_energy_change(model: ChainModel, g) -> None:
    """Work-energy theorem over single support: ∫ (B u)·θ̇ dt (trapezoid, the joint power)
    equals E(end) - E(start) by the model's energy Function, to the trapezoid's accuracy."""
    _, B = joint_map(model)
    P = np.einsum("ij,kj,ki->k", B, g.u, g.dtheta)
    W = float(np.sum(0.5 * (P[1:] + P[:-1]) * np.diff(g.t)))
    dE = float(model.energy(g.theta[-1], g.dtheta[-1]) - model.energy(g.theta[0], g.dtheta[0]))
    assert W == pytest.approx(dE, rel=0.05, abs=0.01)


@pytest.mark.parametrize("robot,length", [
    ("compass-gait", 0.4),
    pytest.param("kneed-walker", 0.3, marks=pytest.mark.slow)])      # 4 s; CI runs it
def test_powered_gaits_on_flat_ground_and_a_slope(robot, length):
    """Hip (and knee) torque, no ankle torque; level ground, then slopes up to 0.05 rad,
    each from the last (continuation; a cold start on the slope finds a poor local
    optimum whose torques the mesh does not resolve): periodic through the chain model's impact map, the work of
    the joint torques equal to the energy change, the kneed walker's knees never bent
    backward and its foot above the clearance profile."""
    guess = None
    for slope in (0.0, 0.025, 0.05):
        model = _robot(robot, slope)
        spec = ChainGaitSpec(intervals=40, step_length=length, ground=robot != "compass-gait",
                             clearance=0.02, period_max=1.5)
        g = solve_chain_gait(model, spec, guess=guess)
        guess = g
        assert g.success and g.step_length == pytest.approx(length, abs=1e-8)
        assert np.abs(g.u[:, 0]).max() < 1e-9                   # no ankle torque
        assert np.abs(g.u[:, 1:]).max() > 1e-3                   # but the others work
        _periodic_by_the_impact_map(model, g)
        _work_equals_energy_change(model, g)
        if robot == "kneed-walker":
            k = len(model.spec.leg)                # knees in front of the foot-hip line
            for th in g.theta:
                P = np.array(model.joint_points(th))
                for b, kn, t in ((0, 1, k), (model.n, model.n - 1, k)):
                    a, c = P[:, t] - P[:, b], P[:, kn] - P[:, b]
                    assert a[0] * c[1] - a[1] * c[0] <= 1e-7
            feet = np.array([np.array(model.joint_points(th))[1, -1] for th in g.theta])
            s = np.linspace(0, 1, len(feet))
            assert np.all(feet[1:-1] >= 0.08 * s[1:-1] * (1 - s[1:-1]) - 1e-8)


@pytest.mark.slow          # several seconds; CI runs the slow checks too
def test_chain_gait_command_and_its_errors(tmp_path):
    """The problem files through the CLI (summary keys, a walking step), and bad input
    answered with exit 2, the file and the key."""
    import json
    import subprocess
    import sys
    from gaitopt.app.cli import main
    out = tmp_path / "k"
    assert main(["chain-gait", str(ROOT / "problems/kneed-walker-slope.toml"), "--out",
                 str(out), "-q"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["step_length"] == pytest.approx(0.3) and s["slope"] == 0.05
    assert s["peak_torque"][0] == 0.0 and max(s["peak_torque"][1:]) > 0
    assert {p.name for p in out.iterdir()} >= {"gait.npz", "summary.json", "stick.png",
                                                "torques.png"}
    bad = tmp_path / "bad.toml"
    bad.write_text((ROOT / "problems/kneed-walker-slope.toml").read_text().replace(
        "actuated = [false, true, true, true]", "actuated = [false, true]").replace(
        'file = "robots/kneed-walker.toml"',
        f'file = "{ROOT / "problems/robots/kneed-walker.toml"}"'))
    r = subprocess.run([sys.executable, "-m", "gaitopt", "chain-gait", str(bad), "--out",
                        str(tmp_path / "b")], capture_output=True, text=True)
    assert r.returncode == 2 and "nlp.actuated" in r.stderr and "bad.toml" in r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "b").exists()


def test_an_impossible_gait_reports_ipopt_and_the_violation():
    """A 3 m step for a 1 m compass gait: SolverError naming Ipopt's status and how far
    its last iterate is from feasible, not a gait."""
    from gaitopt.core.errors import SolverError
    model = _robot("compass-gait", 0.0)
    with pytest.raises(SolverError, match=r"Ipopt: \w+.*largest constraint violation"):
        solve_chain_gait(model, ChainGaitSpec(intervals=10, step_length=3.0, period_max=0.4,
                                              ground=False))
