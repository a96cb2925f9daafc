"""``gaitopt bench``: timings of the hot paths, most beside a reference implementation.

Measured in one run on this machine: model build; one evaluation of D, h, G together
(generated C vs the in-process CasADi VM); designed steps with both injection policies and
a replayed schedule (IDAS); walk-0.4m build and solve (compiled NLP vs in-process, and vs the same problem written plainly with
casadi.Opti, as MX and expanded to SX); ten steps of sliding-mode walking (compiled closed loop
vs a NumPy + scipy.integrate.solve_ivp loop); one controller evaluation in generated C;
a robustness study serially and on two Dask workers; a 13-speed sweep against one cold
solve; the closed loop over a cycle of domains (running, double support) and one stability
analysis of the running orbit.
"""
from __future__ import annotations

import time
from typing import Callable

import casadi as ca
import numpy as np

from gaitopt.core import codegen


def _median_time(fn: Callable[[], object], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def _per_call_us(fn: ca.Function, args: list[np.ndarray], n: int = 20000) -> float:
    call = codegen.BufferedCall(fn)
    call(*args)
    t0 = time.perf_counter()
    for _ in range(n):
        call.trigger()
    return (time.perf_counter() - t0) / n * 1e6


def _solve_ivp_loop(model, law, reference_gait, spec, steps: int) -> tuple[float, float, int]:
    """The same closed loop written plainly: NumPy state, scipy's solve_ivp (RK45) over each
    control period, torque from the in-process control law, heel strike by sign change."""
    from scipy.integrate import solve_ivp
    f = model.forward_dynamics
    Tf = spec.control_period
    T_ref = reference_gait.step_period
    q0, dq0, _ = reference_gait.sample(0.0)
    x, z = np.r_[q0, dq0], np.zeros(5)
    t, t0, done = 0.0, 0.0, 0
    wall0 = time.perf_counter()
    while done < steps and t - t0 < 2 * T_ref:
        qd, dqd, ddqd = reference_gait.sample(t - t0)
        if spec.kind == "smc":
            tau, e, _ = law(x[:5], x[5:], z, qd, dqd, ddqd)
            e = np.array(e).ravel()
        else:
            tau = law(x[:5], x[5:], qd, dqd, ddqd)
            e = x[:5] - qd
        tau = np.array(tau).ravel()
        sol = solve_ivp(lambda _t, xx: np.r_[xx[5:], np.array(f(xx[:5], xx[5:], tau)).ravel()],
                        (0.0, Tf), x, rtol=1e-8, atol=1e-10)
        x = sol.y[:, -1]
        z = z + Tf * e
        t += Tf
        foot = np.array(model.swing_foot(x[:5])).ravel()
        if t - t0 > 0.5 * T_ref and foot[1] <= 0 and foot[0] > 0:
            qp, dqp = model.transition(x[:5], x[5:])
            x = np.r_[np.array(qp).ravel(), np.array(dqp).ravel()]
            z = np.zeros(5)
            t0 = t
            done += 1
    return time.perf_counter() - wall0, t, done


def _plain_opti(model, guess: dict, step_length: float, N: int, expand: bool):
    """walk-0.4m written plainly with casadi.Opti, for reference: Hermite-Simpson
    (separated) on N intervals, explicit dynamics from ``forward_dynamics``, periodicity
    through ``transition``, step length, foot above ground, knees, torque, joint-speed and
    period bounds, ∫|τ|² dt; started from the same guess.  Returns a function that solves it
    and gives (wall time [s], iterations, Ipopt status)."""
    M = 2 * N + 1
    opti = ca.Opti()
    X, U, T = opti.variable(10, M), opti.variable(5, M), opti.variable()
    h = T / N
    F = [ca.vertcat(X[5:, i], model.forward_dynamics(X[:5, i], X[5:, i], U[:, i]))
         for i in range(M)]
    J = 0
    for k in range(N):
        a, m, b = 2 * k, 2 * k + 1, 2 * k + 2
        opti.subject_to(X[:, b] == X[:, a] + h / 6 * (F[a] + 4 * F[m] + F[b]))
        opti.subject_to(X[:, m] == (X[:, a] + X[:, b]) / 2 + h / 8 * (F[a] - F[b]))
        J += h / 6 * (ca.sumsqr(U[:, a]) + 4 * ca.sumsqr(U[:, m]) + ca.sumsqr(U[:, b]))
    q_plus, dq_plus = model.transition(X[:5, -1], X[5:, -1])
    opti.subject_to(X[:5, 0] == q_plus)
    opti.subject_to(X[5:, 0] == dq_plus)
    foot = model.swing_foot(X[:5, :])
    opti.subject_to(foot[0, -1] == step_length)
    opti.subject_to(foot[1, -1] == 0)
    opti.subject_to(foot[1, 1:-1] >= 0)
    opti.subject_to(opti.bounded(0, X[[1, 4], :], np.pi))
    opti.subject_to(opti.bounded(-10, X[5:, :], 10))
    opti.subject_to(opti.bounded(-100, U, 100))
    opti.subject_to(opti.bounded(0.2, T, 1.2))
    opti.minimize(J)
    opti.set_initial(X, np.vstack([guess["q"].T, guess["dq"].T]))
    opti.set_initial(U, guess["tau"].T)
    opti.set_initial(T, guess["T"])
    opti.solver("ipopt", {"print_time": False, "expand": expand},
                {"print_level": 0, "sb": "yes"})

    def solve():
        t0 = time.perf_counter()
        try:
            st = opti.solve().stats()
        except RuntimeError:
            st = opti.stats()
        return time.perf_counter() - t0, st["iter_count"], st["return_status"]
    return solve


class _Rows:
    """The benchmark table being built, each row reported as it lands."""

    def __init__(self, say: Callable[[str], None]):
        self.rows: list[dict] = []
        self.say = say

    def __call__(self, name, value, unit, reference=None, ref_name="") -> None:
        self.rows.append({"benchmark": name, "value": value, "unit": unit,
                          "reference": reference, "reference_name": ref_name,
                          "ratio": (reference / value) if reference and value else None})
        self.say(f"{name}: {value:.4g} {unit}" + (f" (reference {reference:.4g} {unit})"
                                                 if reference else ""))


def _bench_model(row: _Rows, model) -> None:
    from gaitopt.model.biped import BipedModel, THESIS_INITIAL_POSTURE
    row.say("model build")
    row("BipedModel build", _median_time(BipedModel, 5) * 1e3, "ms")
    q = np.array(THESIS_INITIAL_POSTURE)
    qs, dqs = ca.SX.sym("q", 5), ca.SX.sym("dq", 5)
    terms = ca.Function("dynamics_terms", [qs, dqs],
                        [model.mass_matrix(qs), model.bias(qs, dqs), model.gravity(qs)])
    compiled = codegen.compile_functions([terms], "bench_terms", flags=("-O2",))["dynamics_terms"]
    args = [q, np.full(5, 0.3)]
    row("D, h, G one evaluation (generated C)", _per_call_us(compiled, args), "µs",
        _per_call_us(terms, args), "in-process CasADi VM")


def _bench_design(row: _Rows, model, P) -> None:
    """Designed steps of thesis case 4 (and the medium speed) with both policies; a step's
    schedule replayed; the start-energy search with ``fewest``."""
    from dataclasses import replace
    from gaitopt.app.spec import load_problem
    from gaitopt.design.dae import GaitDesigner
    from gaitopt.design.start_energy import design_gait
    row.say("designed steps")
    spec4 = load_problem(P / "thesis-case4.toml")
    q0 = np.array(spec4.initial.q)
    fast = GaitDesigner(model, spec4.design, spec4.integrator)
    from gaitopt.app.reproduce.design import RESTORE_MONITOR_START
    old = replace(spec4.injection, policy="restore_monitor",
                  start_energy=RESTORE_MONITOR_START["thesis-case4"])
    gait = fast.design(q0, None, old)
    row(f"one designed step, restore_monitor (IDAS, case 4, {len(gait.injections)} injections)",
        _median_time(lambda: fast.design(q0, None, old), 5), "s")
    row("one designed step, fewest look-ahead (case 4)",
        _median_time(lambda: fast.design(q0, None, spec4.injection), 5), "s")
    spec2 = load_problem(P / "thesis-case2.toml")
    q2 = np.array(spec2.initial.q)
    fast2 = GaitDesigner(model, spec2.design, spec2.integrator)
    row("one designed step, fewest look-ahead (case 2)",
        _median_time(lambda: fast2.design(q2, None, spec2.injection), 5), "s")
    row(f"a step with given injections (replay, case 4, {len(gait.injections)} injections)",
        _median_time(lambda: fast.replay(q0, None, gait.injections), 5) * 1e3, "ms")
    from gaitopt.design.start_energy import default_workers
    for case in ("case4", "case2"):        # each file's own search settings
        auto = load_problem(P / f"thesis-{case}.toml", ["injection.start_energy=auto"])
        s = auto.start_search
        row(f"start-energy search, fewest ({case}, {s.count}-point scan + {s.rounds} halving "
            f"rounds on {default_workers()} processes)",
            _median_time(lambda: design_gait(auto, model), 1), "s",
            _median_time(lambda: design_gait(auto, model, workers=1), 1), "in one process")


def _bench_nlp(row: _Rows, model, P) -> None:
    """walk-0.4m: build, solve, beside the same NLP in process and as plain Opti."""
    from gaitopt.app.spec import load_problem
    from gaitopt.nlp.guess import initial_guess
    from gaitopt.nlp.solve import build_nlp
    row.say("walk-0.4m")
    spec = load_problem(P / "walk-0.4m.toml")
    t0 = time.perf_counter()
    nlp = build_nlp(spec, model)
    first_build = time.perf_counter() - t0
    build = _median_time(lambda: build_nlp(spec, model), 3)
    w0 = initial_guess(nlp, spec)
    res = nlp.solve(w0)
    solve = _median_time(lambda: nlp.solve(w0), 3)
    spec_ip = load_problem(P / "walk-0.4m.toml", ['nlp.ipopt.compile="off"'])
    nlp_ip = build_nlp(spec_ip, model)
    solve_ip = _median_time(lambda: nlp_ip.solve(w0), 1)
    row("walk-0.4m build, first in this run (compiles C unless cached)", first_build, "s")
    row("walk-0.4m build (compiled code cached)" if nlp.compiled else "walk-0.4m build",
        build, "s")
    row(f"walk-0.4m solve ({res.iterations} Ipopt iterations, compiled: {nlp.compiled})",
        solve, "s", solve_ip, "same NLP, in-process functions")
    row.say("walk-0.4m as a plain casadi.Opti problem")
    guess = nlp.layout.unpack(w0)
    for expand in (False, True):
        plain = _plain_opti(model, guess, spec.nlp.step_length, spec.nlp.intervals, expand)
        plain()                                     # the first solve also builds (expands)
        t_plain, it_plain, st_plain = plain()
        row(f"walk-0.4m solve, gaitopt vs plain Opti{' (expand)' if expand else ''} "
            f"({it_plain} it, {st_plain})", solve, "s", t_plain,
            f"plain Opti{', expand' if expand else ''}")


def _bench_walking(row: _Rows, model, P, C) -> None:
    """Ten steps of sliding mode on walk-control (case 40): the chunked loop beside the
    per-period loop and a NumPy + solve_ivp loop, and the fixed-step integrator's accuracy
    against DOP853 at rtol 1e-10."""
    from gaitopt.app.spec import load_problem
    from gaitopt.control import ClosedLoop, Uncertainty, control_law, load_controller
    from gaitopt.control.adaptive import adaptive_heel_strikes
    from gaitopt.model.biped import THESIS_INITIAL_POSTURE
    from gaitopt.nlp.solve import solve_problem
    row.say("walk-control (the control reference)")
    _, res = solve_problem(load_problem(P / "walk-control.toml"), model)
    walk_ref = res.gait
    row.say("ten steps of SMC walking")
    smc = load_controller(C / "smc-robust.toml")
    cl = ClosedLoop(model, smc, walk_ref, Uncertainty.case("40"))
    sim = cl.run(10)
    sim_time = sim.metrics["simulated_time_s"]
    chunked = float(np.median([cl.run(10).wall_time_s for _ in range(7)]))
    per_period = float(np.median([cl.run(10, chunked=False).wall_time_s for _ in range(3)]))
    law = control_law(smc, cl.estimated, cl.eta)
    ref_wall, ref_time, ref_done = _solve_ivp_loop(model, law, walk_ref, smc, 2)
    row(f"SMC walking on walk-control, real-time factor ({sim.steps_completed} steps, "
        f"{cl.settings.chunk} periods per call)", sim_time / chunked, "x")
    row("SMC walking, wall time per simulated second, chunked", chunked / sim_time, "s/s",
        per_period / sim_time, "one call of generated C per period")
    row("SMC walking, wall time per simulated second, chunked", chunked / sim_time, "s/s",
        ref_wall / ref_time, "NumPy + solve_ivp loop")
    row.say("the integrator against DOP853")
    ref = adaptive_heel_strikes(cl, 10)
    d = np.abs(sim.heel_strike_states - ref)
    row(f"RK4 x {cl.settings.substeps} per period vs DOP853 (rtol 1e-10): heel-strike angles, "
        "max over ten steps", float(d[:, :5].max()), "rad")
    row("  ... heel-strike rates, max over ten steps", float(d[:, 5:].max()), "rad/s")
    row.say("stability analysis")
    from gaitopt.analysis.stability import analyse
    from gaitopt.analysis.step_map import StepMap
    ctc = ClosedLoop(model, load_controller(C / "ctc.toml"), walk_ref, Uncertainty.case("40"))
    step_map = StepMap(ctc)                       # compiles once, then cached
    res = analyse(step_map, fd_step=None)
    times = [analyse(step_map, fd_step=None).wall_time_s for _ in range(3)]
    row(f"one stability analysis, CTC case 40 (fixed point in {res.newton_iterations} Newton "
        f"steps + multipliers, compiled code cached)", float(np.median(times)), "s")
    row.say("controller evaluation")
    law_c = codegen.compile_functions([law], "bench_law", flags=("-O2",))[law.name()]
    qd, dqd, ddqd = walk_ref.sample(0.1)
    largs = [np.array(THESIS_INITIAL_POSTURE), np.zeros(5), np.zeros(5), qd, dqd, ddqd]
    row("one SMC evaluation (generated C)", _per_call_us(law_c, largs), "µs",
        _per_call_us(law, largs), "in-process CasADi VM")
    return walk_ref


def _bench_robustness(row: _Rows, walk_ref, C, samples: int = 600) -> None:
    """A robustness study (study-push, CTC, ``samples`` ten-step walks) serially and on a
    two-worker LocalCluster: walks per second of the walking alone.  The stance foot is
    pinned (slips recorded, not falls), so that every walk is ten steps: with μ = 0.8 most
    of these walks slip at the push, and their rate would measure shorter walks."""
    from gaitopt.analysis.robustness import LoopRecipe
    from gaitopt.analysis.study_runner import dask_available, run_study
    from gaitopt.analysis.study_spec import draw_samples, load_study
    from gaitopt.app.workflows import gait_model
    from gaitopt.control import SimulationSettings, Uncertainty, load_controller
    study = load_study(C / "study-push.toml", [f"robustness.samples={samples}"])
    recipe = LoopRecipe(load_controller(C / "ctc.toml"), walk_ref, gait_model(walk_ref).params,
                        Uncertainty.case(study.design_case),
                        SimulationSettings(stance_foot="pinned"))
    drawn = draw_samples(study, walk_ref.step_period)
    row.say(f"robustness: {samples} walks, serial")
    one = run_study([recipe], drawn, study.steps, batch=study.batch, workers=1)
    row(f"robustness study, {samples} ten-step CTC walks (study-push, stance foot pinned), "
        "serial",
        one.walks_per_second, "walk/s")
    if not dask_available():
        row.say("robustness on Dask: skipped (dask.distributed not installed)")
        return
    row.say(f"robustness: {samples} walks, two Dask workers")
    two = run_study([recipe], drawn, study.steps, batch=study.batch, workers=2)
    row("robustness study, the same walks on a 2-worker LocalCluster", two.walks_per_second,
        "walk/s")
    row("  ... speed-up of two workers over one (target >= 1.7)",
        two.walks_per_second / one.walks_per_second, "x")
    row("  ... 10,000 walks at this rate (target < 300)", 10_000 / two.walks_per_second, "s")


def _bench_sweep(row: _Rows, model, P) -> None:
    from gaitopt.app.spec import load_problem
    from gaitopt.nlp.guess import initial_guess
    from gaitopt.nlp.solve import build_nlp, sweep
    row.say("13-speed sweep")
    sspec = load_problem(P / "sweep-speeds.toml")
    snlp = build_nlp(sspec, model)
    cold = _median_time(lambda: snlp.solve(initial_guess(snlp, sspec)), 1)
    t0 = time.perf_counter()
    _, results = sweep(sspec, model)
    total = time.perf_counter() - t0
    solved = sum(r.success for r in results)
    row(f"13-speed sweep ({solved}/13 verified), total", total, "s", 5 * cold,
        "5x one cold solve")
    row("13-speed sweep in cold solves (target < 5)", total / cold, "x")


def _bench_cycle(row: _Rows, P, C) -> None:
    """The hybrid loop over a cycle of domains: the thesis robot running (computed torque,
    T_f = 1 ms, 40 steps) and walking with double support (20 steps), medians of 7 runs of
    one built loop; one stability analysis of the running orbit."""
    from gaitopt.analysis.cycle_map import analyse_cycle
    from gaitopt.app.cycle_sim import solve_reference
    from gaitopt.control import load_controller
    from gaitopt.control.cycle_loop import CycleLoop
    for name, ctl, steps in (("thesis-run-control", "ctc-run", 40),
                             ("thesis-walk-double-support-control", "ctc", 20)):
        row.say(f"the closed loop over domains: {name}")
        robot, _, gait = solve_reference(str(P / f"{name}.toml"))
        loop = CycleLoop(robot, load_controller(C / f"{ctl}.toml"), gait)
        runs = [loop.run(steps) for _ in range(7)]
        row(f"{name} under {ctl}, real-time factor ({runs[0].steps_completed} steps, "
            f"T_f = {loop.spec.control_period * 1e3:g} ms)",
            float(np.median([r.realtime_factor for r in runs])), "x")
        if name == "thesis-run-control":
            times = [analyse_cycle(loop, fd_step=None).wall_time_s for _ in range(3)]
            row("one stability analysis of the running orbit (settle, Newton, multipliers)",
                float(np.median(times)), "s")


def run_bench(progress: Callable[[str], None] | None = None) -> dict:
    """Time the hot paths, each beside a reference implementation in the same run."""
    from gaitopt.app.reproduce import repo_dir
    from gaitopt.model.biped import BipedModel
    row = _Rows(progress or (lambda m: None))
    P, C = repo_dir("problems"), repo_dir("controllers")
    model = BipedModel()
    _bench_model(row, model)
    _bench_design(row, model, P)
    _bench_nlp(row, model, P)
    walk_ref = _bench_walking(row, model, P, C)
    _bench_robustness(row, walk_ref, C)
    _bench_sweep(row, model, P)
    _bench_cycle(row, P, C)
    import datetime
    import os
    return {"rows": row.rows, "machine": {"cores": os.cpu_count(),
                                          "date": datetime.date.today().isoformat()}}


def format_table(result: dict) -> str:
    lines = [f"{'benchmark':<66} {'value':>10} {'unit':<5} {'reference':>10}  ratio"]
    for r in result["rows"]:
        ref = "" if r["reference"] is None else f"{r['reference']:10.4g}"
        ratio = "" if r["ratio"] is None else f"{r['ratio']:.1f}x ({r['reference_name']})"
        lines.append(f"{r['benchmark']:<66} {r['value']:10.4g} {r['unit']:<5} {ref:>10}  {ratio}")
    return "\n".join(lines)
