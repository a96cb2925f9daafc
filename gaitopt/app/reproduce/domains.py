"""Stage ``domains``: gaits of several domains — RABBIT running across speeds (flight,
touchdown impacts, lift-off at zero normal force), the thesis robot running, and walking
with double support — from the multi-domain NLP, each solution checked by its own replay
and physics.  Quick mode: RABBIT at 1.5 m/s and the thesis robot's double support."""
from __future__ import annotations

from gaitopt.app.cycle import load_cycle, run_cycle, run_cycle_sweep
from gaitopt.app.reproduce.context import ReproduceContext
from gaitopt.core.errors import SolverError

#: The running requirements the issue quotes from Chevallereau, Westervelt and Grizzle
#: (IJRR 2005): speeds 0.5 to 2.75 m/s, flight at least 25 % of the stride, a required
#: friction coefficient below 2/3.  The paper's own per-speed table could not be read
#: here, so these are what the gaits are held to, not numbers compared digit by digit.
PAPER = {"speeds": (0.5, 2.75), "flight_fraction_min": 0.25, "friction_max": 2 / 3}


def _gait_row(name: str, s: dict) -> list:
    return [name, s["status"], f"{s['speed']:.3f}", f"{s['stride_length']:.4f}",
            f"{s['period']:.4f}", f"{s['flight_fraction']:.1%}",
            f"{s['double_support_fraction']:.1%}", f"{s['friction_required']:.3f}",
            f"{max(d['normal_force_max'] or 0 for d in s['domains']):.0f}",
            f"{s['solve_time_s']:.2f}"]


def domains_stage(ctx: ReproduceContext) -> None:
    rep = ctx.report
    rep.heading("Gaits with several domains: running with a flight phase, walking with "
                "double support")
    names = (["rabbit-run", "thesis-walk-double-support"] if ctx.quick else
             ["rabbit-run", "thesis-run", "thesis-walk-double-support",
              "rabbit-walk-double-support"])
    rows, result = [], {}
    for name in names:
        spec = load_cycle(ctx.problems / f"{name}.toml")
        folder = ctx.folder("domains", name)
        try:
            s = run_cycle(spec, folder)
        except SolverError as exc:
            rows.append([name, "failed", str(exc)[:80]] + [""] * 7)
            continue
        result[name] = {k: s[k] for k in ("status", "speed", "stride_length", "period",
                                          "flight_fraction", "double_support_fraction",
                                          "friction_required", "solve_time_s",
                                          "verification_failures")}
        rows.append(_gait_row(name, s))
    rep.para("Each gait is a cycle of domains (`problems/README.md`, kind `cycle`) on the "
             "floating-base model (the robot's coordinates and its stance foot's position; "
             "the thesis's 7-DOF flight model for the five-link robot): the contact forces "
             "are unilateral inside the friction cone, the lift-off happens when a foot's "
             "normal force reaches zero, every touchdown is a plastic impact with positive "
             "normal impulse, and periodicity runs through the last impact and the "
             "support exchange. *solved* means Ipopt converged and every independent check "
             "passed (each mesh interval replayed by DOP853 through the explicit "
             "constrained dynamics to 1e-3, the flight's centre of mass on a parabola, its "
             "angular momentum constant, the feet on the ground still, the impacts "
             "recomputed).")
    rep.table(["problem", "status", "speed [m/s]", "stride [m]", "period [s]", "flight",
               "double support", "friction needed", "peak normal force [N]", "solve [s]"],
              rows)
    if "rabbit-run" in result:
        rep.figure("domains/rabbit-run/phases.png",
                   "RABBIT running at 1.5 m/s: the domains, the ground reaction, the feet")
        rep.figure("domains/rabbit-run/stick.png", "One running cycle (stance, flight)")
        rep.para("The animation: `domains/rabbit-run/cycle.gif`.")
    if "thesis-walk-double-support" in result:
        rep.figure("domains/thesis-walk-double-support/phases.png",
                   "The thesis robot walking with double support")
    _closed_loop(ctx, result)
    if not ctx.quick:
        _kneed(ctx, result)
        _sweep(ctx, result)
    ctx.summary["domains"] = result


#: The closed loop over domains: (problem, controller, uncertainty case, steps); quick
#: mode runs the first two for 10 steps.
CLOSED_LOOP = (("thesis-run-control", "ctc-run", "none", 40),
               ("thesis-run-control", "smc-run", "40", 40),
               ("thesis-walk-double-support-control", "ctc", "none", 20),
               ("rabbit-run-ankle", "ctc-run", "none", 40))


def _closed_loop(ctx: ReproduceContext, result: dict) -> None:
    """The hybrid closed loop over domains on the control references, and the running
    orbit's multipliers (``gaitopt simulate`` / ``stability`` on kind cycle gaits)."""
    from gaitopt.analysis.cycle_map import analyse_cycle
    from gaitopt.app.cycle_sim import run_cycle_simulation, solve_reference
    from gaitopt.control import Uncertainty, load_controller
    from gaitopt.control.cycle_loop import CycleLoop
    from gaitopt.control.settings import SimulationSettings
    rep, rows, runs = ctx.report, [], {}
    cases = CLOSED_LOOP[:2] if ctx.quick else CLOSED_LOOP
    for name, ctl, case, steps in cases:
        steps = 10 if ctx.quick else steps
        spec = load_controller(ctx.controllers / f"{ctl}.toml")
        folder = ctx.folder("domains", f"loop-{name}-{ctl}-{case}")
        try:
            s = run_cycle_simulation(spec, str(ctx.problems / f"{name}.toml"),
                                     Uncertainty.case(case), folder, steps,
                                     SimulationSettings())
        except SolverError as exc:
            rows.append([name, ctl, case, "failed", str(exc)[:60], "", "", ""])
            continue
        key = f"{name}/{ctl}/{case}"
        runs[key] = {k: s[k] for k in ("steps_requested", "steps_completed", "fell",
                                       "fall_reason", "mean_tracking_error",
                                       "realtime_factor")}
        runs[key]["transitions"] = len(s["transitions"])
        mte = s["mean_tracking_error"]
        rows.append([name, ctl, case, f"{s['steps_completed']} of {s['steps_requested']}",
                     s["fall_reason"] or "–", "–" if mte is None else f"{mte:.4f}",
                     str(len(s["transitions"])), f"{s['realtime_factor']:.0f}"])
    rep.para("The hybrid closed loop over those domains (`gaitopt simulate` on a kind "
             "`cycle` gait): in every domain the controller linearises that domain's "
             "outputs through its constrained dynamics (the thesis's computed torque and "
             "sliding mode in single support, the joint angles in flight, double support's "
             "torques nearest the reference's), the true robot's floating-base model is "
             "integrated, every touchdown and lift-off is located where it happens and "
             "checked (impulses pushing, inside the friction cone), and the error a reset "
             "leaves is blended out. The references are the `-control` problems: the feet "
             "clear of the ground (and friction 0.5 for double support), since the optimal "
             "gaits above skim it by a millimetre. The error is the mean 1-norm of the "
             "outputs' errors over the completed steps.")
    rep.table(["gait", "controller", "uncertainty", "steps", "fall", "mean error [rad]",
               "transitions", "real-time factor"], rows)
    if (ctx.out / "domains" / "loop-thesis-run-control-ctc-run-none" / "run.png").is_file():
        rep.figure("domains/loop-thesis-run-control-ctc-run-none/run.png",
                   "The thesis robot running under computed torque: the domains, the feet, "
                   "the tracking error")
    robot, _, gait = solve_reference(str(ctx.problems / "thesis-run-control.toml"))
    loop = CycleLoop(robot, load_controller(ctx.controllers / "ctc-run.toml"), gait)
    try:
        st = analyse_cycle(loop)
        runs["stability"] = {"spectral_radius": st.spectral_radius, "stable": st.stable,
                             "newton_iterations": st.newton_iterations,
                             "fd_check_absolute_error": st.fd_check_absolute_error}
        rep.para(f"The running orbit under `ctc-run` (`gaitopt stability`): fixed point in "
                 f"{st.newton_iterations} Newton steps, spectral radius "
                 f"{st.spectral_radius:.2e} ({'stable' if st.stable else 'unstable'})"
                 + (": computed torque at λ = 80 forgets a disturbance within one stride"
                    if st.spectral_radius < 0.01 else "")
                 + ". The map's derivative comes from sensitivities through every period, "
                 f"guard and reset; central differences agree to "
                 f"{st.fd_check_absolute_error:.1e} (absolute).")
    except SolverError as exc:
        rep.para(f"The running orbit's stability: no fixed point ({exc}).")
    result["closed_loop"] = runs


def _kneed(ctx: ReproduceContext, result: dict) -> None:
    """The passive kneed walker as two domains (knee locks), its cycle started in the
    closed loop's step map (the knee-lock phases of `limit-cycle`)."""
    from gaitopt.app.passive import load_passive_problem, step_map
    import numpy as np
    spec = load_cycle(ctx.problems / "kneed-walker-cycle.toml")
    folder = ctx.folder("domains", "kneed-walker-cycle")
    try:
        s = run_cycle(spec, folder)
    except SolverError as exc:
        ctx.report.para(f"The kneed walker as two domains: no cycle ({exc}).")
        return
    data = np.load(folder / "cycle.npz")
    prob = load_passive_problem(ctx.problems / "kneed-walker-passive.toml")
    P = step_map(prob.robot, prob.slope, prob.step_height)
    n = prob.robot.n
    x = P.to_section(np.r_[data["d0_z"][0][:n], data["d0_dz"][0][:n]])
    try:
        x1, T, J = P.step(x, jacobian=True)
        rho = float(np.abs(np.linalg.eigvals(J)).max())
        check = (f"started in the closed loop's step map (its knee-lock phases, RK4 and "
                 f"located events), the walker returns to within {np.abs(x1 - x).max():.1e} "
                 f"of it after {T:.6f} s (the NLP's step: {s['period']:.6f} s); that map's "
                 f"multipliers give spectral radius {rho:.3f}, "
                 + ("a stable cycle." if rho < 1 else "an unstable cycle (the stable one is "
                    "`limit-cycle kneed-walker-passive`'s)."))
    except SolverError as exc:
        check = f"the step map from it fails: {exc}."
    result["kneed-walker-cycle"] = {"status": s["status"], "period": s["period"],
                                    "stride_length": s["stride_length"]}
    ctx.report.para(f"McGeer's kneed walker (passive, zero torque) as a cycle of two domains "
                    f"with knee locks — the swing knee free until its knee strike, both knees "
                    f"locked until the heel strike: {s['status']}, step {s['period']:.6f} s, "
                    f"{s['stride_length']:.5f} m; " + check)


def _sweep(ctx: ReproduceContext, result: dict) -> None:
    rep = ctx.report
    spec = load_cycle(ctx.problems / "rabbit-run-sweep.toml")
    folder = ctx.folder("domains", "rabbit-run-sweep")
    s = run_cycle_sweep(spec, folder)
    rows = []
    for r in s["rows"]:
        ok = r["status"] == "solved"
        rows.append([f"{r['speed_target']:.2f}", r["status"],
                     f"{r['stride_length']:.4f}" if ok else "", f"{r['period']:.4f}" if ok else "",
                     f"{r['flight_fraction']:.1%}" if ok else "",
                     f"{r['friction_required']:.3f}" if ok else "",
                     "yes" if ok and r["flight_fraction"] >= PAPER["flight_fraction_min"] - 1e-6
                     and r["friction_required"] < PAPER["friction_max"] else "no",
                     r["iterations"], f"{r['solve_time_s']:.2f}"])
    result["rabbit-run-sweep"] = {"solved": s["solved"], "speeds": s["speeds"],
                                  "rows": s["rows"]}
    rep.para(f"RABBIT (torso 17 kg) running from {PAPER['speeds'][0]} to "
             f"{PAPER['speeds'][1]} m/s, each speed warm-started from the one before (a "
             "speed whose warm start fails the checks is solved cold as well and the better "
             f"kept): {s['solved']} of {s['speeds']} speeds solved and verified. Chevallereau, "
             "Westervelt and Grizzle (IJRR 2005) ask for flight at least 25 % of the stride "
             "and a required friction coefficient below 2/3 over this range; the last "
             "columns hold every gait to that. Their table of gaits per speed could not be "
             "read here, so it is not compared number by number.")
    rep.table(["speed [m/s]", "status", "stride [m]", "period [s]", "flight",
               "friction needed", "meets 25 % / 2/3", "iterations", "solve [s]"], rows)
    rep.figure("domains/rabbit-run-sweep/sweep.png", "RABBIT's running gaits against speed")
