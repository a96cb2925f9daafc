"""The hybrid closed loop over a cycle of domains (gaitopt.control.cycle_loop and its
modules), each piece checked by an expression of its own:

* the hot-path dynamics (pinned single support, LDLᵀ/Schur elsewhere) against the
  floating model's own KKT solve (``casadi.solve``), 1e-9;
* the law's affine form z̈ = F + G u against that KKT solve at random torques, 1e-9;
* the law linearises exactly: with the true model as the estimate, the outputs'
  accelerations are the commanded ones, 1e-7; on the reference, double support's torques
  are the reference's own, 1e-6;
* runs: every transition physical where it happens (the landing foot at the ground to
  1e-7 m, impulses pushing and inside the cone, the lifting foot's force zero), the run's
  speed the reference's.
"""
import json
import subprocess
import sys
from functools import lru_cache

import casadi as ca
import numpy as np
import pytest

from gaitopt.app.cycle import cycle_robot, load_cycle
from gaitopt.app.examples import resolve
from gaitopt.control import load_controller
from gaitopt.control.cycle_loop import CycleLoop
from gaitopt.control.domain_dynamics import affine_dynamics, plant_dynamics
from gaitopt.control.domain_law import domain_law, domain_outputs
from gaitopt.nlp.cycle_export import cycle_gait
from gaitopt.nlp.cycle_solve import solve_cycle

SETS = [(), ("stance_foot",), ("swing_foot",), ("stance_foot", "swing_foot")]


@lru_cache(maxsize=None)
def _solved(name: str):
    spec = load_cycle(resolve(name, "problems"))
    robot = cycle_robot(spec)
    nlp, res = solve_cycle(robot, spec)
    assert res.summary["status"] == "solved", res.summary["verification_failures"]
    return robot, nlp, cycle_gait(nlp, res.solution)


def _state(nlp, seed=0):
    rng = np.random.default_rng(seed)
    z = np.r_[rng.uniform(-0.4, 0.4, nlp.robot.n), 0.1, 0.0]
    return z, rng.normal(size=nlp.model.nf), rng.normal(size=nlp.m) * 10


@pytest.mark.parametrize("contacts", SETS)
def test_hot_path_dynamics_equal_the_kkt_solve(contacts):
    robot, nlp, _ = _solved("thesis-run-control")
    fm = nlp.model
    plant = plant_dynamics(robot, fm, contacts, ())
    kkt = fm.forward_dynamics(contacts)
    z, dz, u = _state(nlp)
    if contacts == ("stance_foot",):
        dz[-2:] = 0.0                            # the pinned foot does not move
    a, la = (np.array(v).ravel() for v in plant(z, dz, u))
    b, lb = (np.array(v).ravel() for v in kkt(z, dz, u))
    assert np.abs(a - b).max() < 1e-9 * max(1.0, np.abs(b).max())
    assert la.shape == lb.shape
    if lb.size:
        assert np.abs(la - lb).max() < 1e-9 * max(1.0, np.abs(lb).max())
    zs, dzs = ca.SX.sym("z", fm.nf), ca.SX.sym("dz", fm.nf)
    F, G = affine_dynamics(robot, fm, contacts, (), zs, dzs)
    affine = ca.Function("affine", [zs, dzs], [F, G])
    Fv, Gv = (np.array(v) for v in affine(z, dz))
    assert np.abs(Fv.ravel() + Gv @ u - b).max() < 1e-9 * max(1.0, np.abs(b).max())


def _law_and_plant(name, i):
    robot, nlp, gait = _solved(name)
    d = gait.domains[i]
    out = domain_outputs("ctc", robot, nlp.model, d)
    law = domain_law("ctc", robot, nlp.model, d, out)
    return robot, nlp, d, out, law, plant_dynamics(robot, nlp.model, d.contacts, d.locks)


@pytest.mark.parametrize("name, i", [
    ("thesis-run-control", 1), ("thesis-run-control", 0),
    pytest.param("thesis-walk-double-support-control", 1, marks=pytest.mark.slow)])
def test_the_law_linearises_the_outputs_exactly(name, i):
    robot, nlp, d, out, law, plant = _law_and_plant(name, i)
    k, n, lam = 10 * ((len(d.t) - 1) // 30), robot.n, 7.0   # a mesh node (refine 10)
    rng = np.random.default_rng(1)
    z = d.z[k] + np.r_[rng.normal(scale=0.02, size=n), 0, 0]
    dz = d.dz[k] + np.r_[rng.normal(scale=0.1, size=n), 0, 0]
    ref = (d.z[k], d.dz[k], d.ddz[k], d.u[k])
    gains = np.r_[lam, 0.2, np.zeros(n)]
    k2 = 2 * len(out.H) + 1
    u, _, y, _ = (np.array(v).ravel() for v in law(z, dz, np.zeros(len(out.H)), *ref, 0.0,
                                                   np.zeros(k2), gains))
    ddz, _ = plant(z, dz, u)
    H = out.H
    e, de = H @ (z[:n] - ref[0][:n]), H @ (dz[:n] - ref[1][:n])
    want = H @ ref[2][:n] - 2 * lam * de - lam ** 2 * e
    assert np.abs(H @ np.array(ddz).ravel()[:n] - want).max() < 1e-7 * max(1, np.abs(want).max())
    if len(d.contacts) == 2:        # on the reference: the reference's own torques
        u0 = np.array(law(d.z[k], d.dz[k], np.zeros(len(out.H)), *ref, 0.0, np.zeros(k2),
                          gains)[0]).ravel()
        assert np.abs(u0 - d.u[k]).max() < 1e-6 * max(1.0, np.abs(d.u[k]).max())


def _check_transitions(loop, run):
    fm = loop.plant
    mu = loop.settings.friction
    for tr in run.transitions:
        if tr["kind"] == "touchdown":
            for foot, imp in tr["impulse"].items():
                assert imp["normal"] >= -1e-6 * fm.total_mass
                if imp["normal"] > 1e-6 * fm.total_mass:
                    assert abs(imp["tangential"]) <= mu * imp["normal"]
            # located where the landing foot reaches the ground (it has tripped: ≤ 0)
            assert all(-1e-7 < h <= 0 for h in tr["height"].values()), tr["height"]
        else:   # the lifting foot's normal force: zero where it crossed inside a period;
            # at a sample instant the new torque's step may take it below zero at once
            assert tr["kind"] == "lift_off"
            weight = fm.total_mass * loop.robot.g
            for f in tr["force"].values():
                assert f < 1e-3 * weight and (abs(f) < 1e-3 * weight
                                              or tr["at_sample_instant"]), tr
    # after every edge the new base foot is on the ground (located to 1e-9 s)
    after = np.nonzero(np.r_[False, np.diff(run.domain) != 0])[0]
    assert len(after) == len(run.transitions)
    for k in after:
        P = np.array(fm.feet(run.z[k]))
        d = loop.gait.domains[int(run.domain[k])]
        for c, col in (("stance_foot", 0), ("swing_foot", 1)):
            if c in d.contacts:
                assert abs(P[1, col]) < 1e-7, (k, c, P[1, col])


def test_the_thesis_robot_runs_under_computed_torque():
    robot, nlp, gait = _solved("thesis-run-control")
    loop = CycleLoop(robot, load_controller(resolve("ctc-run", "controllers")), gait)
    run = loop.run(40)                          # 40 cycles = 40 steps = 20 strides
    assert not run.fell, run.fall_reason
    assert run.steps_completed == 40
    _check_transitions(loop, run)
    kinds = [tr["kind"] for tr in run.transitions]
    assert kinds == ["lift_off", "touchdown"] * 40
    x0 = run.cycle_starts[0][0][robot.n]
    speed = (run.cycle_starts[-1][0][robot.n] - x0) / run.transitions[-1]["t"]
    assert abs(speed - gait.speed) < 0.02 * gait.speed
    assert run.mean_tracking_error < 0.01


@pytest.mark.slow
def test_the_thesis_robot_runs_under_computed_torque_with_40_percent_model_errors():
    """§5.3's 40 % case (every parameter of the controller's model 40 % off): 20 strides,
    every transition physical; the error a reset leaves is blended out (without the blend
    this run lands into a pull at the first touchdown: checked, it falls)."""
    from gaitopt.control import Uncertainty
    robot, nlp, gait = _solved("thesis-run-control")
    spec = load_controller(resolve("ctc-run", "controllers"))
    loop = CycleLoop(robot, spec, gait, Uncertainty.case("40"))
    run = loop.run(40)
    assert not run.fell, run.fall_reason
    _check_transitions(loop, run)
    stiff = CycleLoop(robot, spec, gait, Uncertainty.case("40"), blend=0.0).run(3)
    assert stiff.fell and stiff.steps_completed < 3


@pytest.mark.slow
def test_the_thesis_robot_runs_under_sliding_mode_with_40_percent_model_errors():
    from gaitopt.control import Uncertainty
    robot, nlp, gait = _solved("thesis-run-control")
    spec = load_controller(resolve("smc-run", "controllers"))
    assert spec.uncertainty.name == "40"
    loop = CycleLoop(robot, spec, gait, Uncertainty.case("40"))
    assert np.all(loop.eta > 0)
    run = loop.run(40)
    assert not run.fell, run.fall_reason
    _check_transitions(loop, run)


@pytest.mark.slow
def test_rabbits_fully_actuated_variant_runs_under_computed_torque():
    robot, nlp, gait = _solved("rabbit-run-ankle")
    loop = CycleLoop(robot, load_controller(resolve("ctc-run", "controllers")), gait)
    run = loop.run(40)
    assert not run.fell, run.fall_reason
    _check_transitions(loop, run)


@pytest.mark.slow
def test_the_thesis_robot_walks_with_double_support_from_the_cli(tmp_path):
    out = tmp_path / "W"
    subprocess.run([sys.executable, "-m", "gaitopt", "simulate", "ctc", "--gait",
                    "thesis-walk-double-support-control", "--steps", "20", "--out", str(out), "-q",
                    "--gif"], check=True)
    s = json.loads((out / "summary.json").read_text())
    assert s["steps_completed"] == 20 and not s["fell"]
    assert [t["kind"] for t in s["transitions"]] == ["touchdown", "lift_off"] * 20
    assert {"t", "from", "to", "kind", "step"} <= set(s["transitions"][0])
    assert all((out / f).is_file() for f in ("run.png", "run.npz", "run.gif"))


@pytest.mark.slow
def test_stability_of_the_running_orbit_from_the_cli(tmp_path):
    out = tmp_path / "S"
    subprocess.run([sys.executable, "-m", "gaitopt", "stability", "ctc-run", "--gait",
                    "thesis-run-control", "--out", str(out), "-q"], check=True)
    s = json.loads((out / "summary.json").read_text())
    assert s["stable"] and s["spectral_radius"] < 1 and s["fixed_point_residual"] < 1e-10
    assert len(s["multipliers"]) == 10 and (out / "stability.npz").is_file()


def test_an_underactuated_robot_is_refused_computed_torque():
    from gaitopt.core.errors import SpecError
    robot, nlp, gait = _solved("rabbit-run")
    with pytest.raises(SpecError, match="underactuated"):
        CycleLoop(robot, load_controller(resolve("ctc-run", "controllers")), gait)


@pytest.mark.parametrize("blend", [0.0, pytest.param(0.3, marks=pytest.mark.slow)])
def test_the_running_orbits_multipliers_by_sensitivities_match_finite_differences(blend):
    """λ = 20 (not ctc-run's 80, whose DP ~ 1e-6 is below what differences resolve): the
    orbit is stable; Newton converges from the settled state; DP agrees with central
    differences of the compiled loop, with and without the post-reset blend (whose offset
    depends on the entry state).  Without the blend the multipliers are well above
    round-off (the time reference's error carried through the resets)."""
    from dataclasses import replace
    from gaitopt.analysis.cycle_map import analyse_cycle
    robot, nlp, gait = _solved("thesis-run-control")
    spec = replace(load_controller(resolve("ctc-run", "controllers")), lam=20.0)
    res = analyse_cycle(CycleLoop(robot, spec, gait, blend=blend))
    assert res.fixed_point_residual < 1e-10 and res.newton_iterations <= 4
    assert res.fd_check_relative_error < 1e-5
    assert res.stable and (blend > 0 or 0.05 < res.spectral_radius)
    assert abs(res.step_length - gait.stride_length) < 0.01 * gait.stride_length


def test_the_event_scan_and_the_located_checks_agree():
    """first_event (the loop's vectorised scan of a chunk) and locate's margins are two
    expressions of the same checks: every row tripped alone trips both; a NaN trips the
    scan and is reported as non-finite, not as a guard."""
    from gaitopt.control.cycle_events import _margins, first_event
    from gaitopt.control.settings import SimulationSettings
    settings = SimulationSettings()
    safe = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 0.0])
    trips = {0: 0.0, 1: -2e-5, 2: -1.0, 3: -1.0, 4: 0.1, 5: 1.5}
    for row, value in trips.items():
        ev = np.tile(safe[:, None], (1, 5))
        ev[row, 3] = value
        assert first_event(ev, np.zeros(5), settings, 1.0) == 3
        m = _margins(ev[:, 3:4], [0.0], settings, 1.0)
        assert [k for k, v in m.items() if v[0] <= 0] == [list(m)[row]]
    ev = np.tile(safe[:, None], (1, 5))
    assert first_event(ev, np.array([0, 0, 2.0, 0, 0]), settings, 1.0) == 2   # late
    ev[4, 1] = np.nan
    assert first_event(ev, np.zeros(5), settings, 1.0) == 1
