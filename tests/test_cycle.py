"""Cycles of domains (gaitopt.nlp.cycle*): the problem files' schema and its errors, and
solved gaits checked here by expressions of their own: the contact forces against the
explicit KKT solve, the flight's centre of mass against a parabola, the cycle's closure
through the impact and the support exchange recomputed, the CLI's result folder."""
import json
import subprocess
import sys

import numpy as np
import pytest

from gaitopt.app.cycle import load_cycle
from gaitopt.app.examples import resolve
from gaitopt.core.errors import SpecError
from gaitopt.core.tables import read_toml
from gaitopt.model.robot import load_robot
from gaitopt.nlp.cycle_solve import solve_cycle
from gaitopt.nlp.cycle_spec import parse_cycle


def _running(**changes):
    data = read_toml(resolve("rabbit-run", "problems"), "problem")
    for i, d in changes.get("domains", {}).items():
        data["cycle"]["domain"][i].update(d)
    return data


@pytest.mark.parametrize("change, key", [
    ({0: {"guard": "touchdown"}}, "cycle.domain[0].guard"),
    ({0: {"reset": "impact"}}, "cycle.domain[0].reset"),
    ({1: {"relabel": False}}, "cycle.domain"),
    ({0: {"contacts": ["left_foot"]}}, "cycle.domain[0].contacts"),
    ({1: {"duration": [0.3, 0.1]}}, "cycle.domain[1].duration"),
])
def test_bad_cycles_name_the_key(change, key):
    with pytest.raises(SpecError) as exc:
        parse_cycle(_running(domains=change), "rabbit-run.toml")
    assert exc.value.key == key


@pytest.fixture(scope="module")
def running():
    spec = load_cycle(resolve("rabbit-run", "problems"))
    robot = load_robot(spec.robot)
    nlp, res = solve_cycle(robot, spec)
    return nlp, res


def test_rabbit_runs(running):
    """Solved and verified at 1.5 m/s, flight ≥ 25 % of the stride, friction ≤ 2/3."""
    nlp, res = running
    s = res.summary
    assert s["status"] == "solved", s["verification_failures"]
    assert abs(s["speed"] - 1.5) < 1e-6
    assert s["flight_fraction"] >= 0.25 - 1e-6
    assert s["friction_required"] <= 0.6667 + 1e-6


def test_contact_forces_are_the_kkt_solves(running):
    """At every stance point the NLP's force equals the explicit constrained dynamics'
    multiplier (a KKT solve, not the NLP's residual) under the same torques, to 1e-5 N."""
    nlp, res = running
    v = res.solution.values[0]
    fd = nlp.model.forward_dynamics(nlp.spec.domains[0].contacts)
    err = max(np.abs(np.array(fd(z, dz, u)[1]).ravel() - lam).max()
              for z, dz, u, lam in zip(v["z"], v["dz"], v["u"], v["lam"]))
    assert err < 1e-5


def test_flight_is_ballistic(running):
    """The COM at the flight's points: ẍ = 0 and ÿ = −g (quadratic fit, to 1e-4 m/s²)."""
    nlp, res = running
    v = res.solution.values[1]
    t = v["T"] * nlp.layouts[1].point_fractions()
    c = np.array([np.array(nlp.model.com(z)).ravel() for z in v["z"]])
    assert abs(2 * np.polyfit(t, c[:, 0], 2)[0]) < 1e-4
    assert abs(2 * np.polyfit(t, c[:, 1], 2)[0] + 9.81) < 1e-4


def test_cycle_closes_through_impact_and_relabel(running):
    """The flight's end state, through the impact (its own KKT solve) and the support
    exchange, is the stance's start but for the forward position, which is the stride."""
    nlp, res = running
    st, fl = res.solution.values
    dzp, Lam = (np.array(a).ravel() for a in nlp.model.impact(("swing_foot",))(
        fl["z"][-1], fl["dz"][-1]))
    assert Lam[1] > 0 and abs(Lam[0]) <= 0.6667 * Lam[1] + 1e-9
    z, dz = (np.array(a).ravel() for a in nlp.model.relabel(fl["z"][-1], dzp))
    n = nlp.robot.n
    keep = [k for k in range(n + 2) if k != n]
    assert np.abs(z[keep] - st["z"][0][keep]).max() < 1e-6
    assert np.abs(dz - st["dz"][0]).max() < 1e-5
    assert abs(z[n] - res.summary["stride_length"]) < 1e-9
    # the landing foot came down, the lifted one had left: lift-off force zero
    assert np.array(nlp.model.feet_velocity(fl["z"][-1], fl["dz"][-1]))[1, 1] < 0
    assert abs(st["lam"][-1, 1]) < 1e-6


@pytest.mark.slow
def test_warm_start_from_the_neighbour(running):
    """Re-solving the built NLP at 1.6 m/s (the speed is a parameter: nothing rebuilt)
    from the 1.5 m/s solution's primal point gives a verified gait at 1.6 m/s."""
    from gaitopt.nlp.cycle_solve import finish
    nlp, res = running
    warm = finish(nlp, nlp.solve(res.solution.w, speed=1.6))
    assert warm.summary["status"] == "solved", warm.summary["verification_failures"]
    assert abs(warm.summary["speed"] - 1.6) < 1e-6


@pytest.mark.slow
def test_thesis_walks_with_double_support(tmp_path):
    """The CLI's result folder: summary.json with the domains, double support ≥ 10 %, both
    normal forces positive inside it, figures and arrays written."""
    out = tmp_path / "W"
    r = subprocess.run([sys.executable, "-m", "gaitopt", "optimize",
                        "thesis-walk-double-support", "--out", str(out), "--quiet"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "solved"
    assert s["double_support_fraction"] >= 0.1 - 1e-6
    ds = s["domains"][1]
    assert ds["contacts"] == ["stance_foot", "swing_foot"] and ds["normal_force_min"] >= -1e-6
    assert s["verification"]["contact_height"] < 1e-4
    for f in ("cycle.npz", "phases.png", "stick.png", "domains.csv"):
        assert (out / f).stat().st_size > 0
    data = np.load(out / "cycle.npz")
    assert data["d1_lam"].shape[1] == 4


@pytest.mark.slow
@pytest.mark.parametrize("name", ["thesis-run", "rabbit-walk-double-support"])
def test_other_cycles_solve_and_verify(name):
    spec = load_cycle(resolve(name, "problems"))
    _, res = solve_cycle(load_robot(spec.robot), spec)
    assert res.summary["status"] == "solved", res.summary["verification_failures"]


def test_knee_locks_as_domains_find_a_passive_cycle_of_the_step_map():
    """The passive kneed walker as two domains (the swing knee free until its knee strike,
    then both locked until the heel strike): the NLP's cycle, started in the closed loop's
    step map (the knee-lock phases, a different integrator and event location), returns
    to itself within 1e-5 with the same step time to 1e-6."""
    from gaitopt.app.passive import load_passive_problem, step_map
    spec = load_cycle(resolve("kneed-walker-cycle", "problems"))
    nlp, res = solve_cycle(load_robot(spec.robot, spec.slope), spec)
    assert res.summary["status"] == "solved", res.summary["verification_failures"]
    v = res.solution.values
    period = v[0]["T"] + v[1]["T"]
    prob = load_passive_problem(resolve("kneed-walker-passive", "problems"))
    assert abs(prob.slope - spec.slope) < 1e-15
    P = step_map(prob.robot, prob.slope, prob.step_height)
    n = nlp.robot.n
    s = P.to_section(np.r_[v[0]["z"][0][:n], v[0]["dz"][0][:n]])
    s1, T, _ = P.step(s)
    assert np.abs(s1 - s).max() < 1e-5
    assert abs(T - period) < 1e-6


def test_a_knee_lock_needs_a_knee_that_locks():
    data = read_toml(resolve("kneed-walker-cycle", "problems"), "problem")
    data["cycle"]["domain"][1]["locks"] = ["stance_knee"]
    with pytest.raises(SpecError) as exc:
        parse_cycle(data, "kneed-walker-cycle.toml")
    assert exc.value.key.startswith("cycle.domain[")
