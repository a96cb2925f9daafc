"""Stage ``passive``: passive walking down a slope, the field's benchmark limit cycles —
the compass gait (Goswami et al. 1998) and the simplest walker (Garcia et al. 1998) —
from the general chain model, with multipliers by sensitivities."""
from __future__ import annotations

from gaitopt.app.passive import load_passive_problem, run_limit_cycle, step_map
from gaitopt.app.reproduce.context import ReproduceContext
from gaitopt.core.errors import SolverError

import numpy as np

#: Garcia et al. (1998), γ = 0.009, the stable gait's post-impact stance angle and rate.
GARCIA_1998 = {"theta": 0.20031090049, "theta_rate": -0.19983247291}
#: Goswami et al. (1998), 3°, the post-impact state (θ_ns, θ_s, θ̇_ns, θ̇_s) from the
#: vertical as commonly quoted (recalled; the paper could not be opened here).
GOSWAMI_1998 = (0.3234, -0.2187, -0.3772, -1.0918)


def passive_stage(ctx: ReproduceContext) -> None:
    rep = ctx.report
    rep.heading("Passive walking: the compass gait (on a slope and down stairs), the "
                "simplest walker and a kneed walker with knee locks")
    rows, result = [], {}
    for name in ("compass-gait", "compass-gait-stairs", "simplest-walker",
                 "kneed-walker-passive"):
        prob = load_passive_problem(ctx.problems / f"{name}.toml")
        folder = ctx.folder("passive", name)
        try:
            s = run_limit_cycle(prob, folder)
        except SolverError as exc:
            rows.append([name, "no cycle", str(exc)[:60], "", "", "", ""])
            continue
        result[name] = {k: s[k] for k in ("fixed_point", "step_period", "step_length",
                                          "spectral_radius", "stable", "multipliers",
                                          "knee_strike") if k in s}
        mult = ", ".join(f"{complex(*m):.4f}".strip("()") for m in s["multipliers"][:3])
        rows.append([name, f"{s['slope']:.4f}" + (f", stairs {s['step_height']:+.4f} m"
                                                   if s.get("step_height") else ""),
                     f"{s['step_period']:.6f} {s['time_unit']}",
                     f"{s['step_length']:.5f}", mult, f"{s['spectral_radius']:.4f}",
                     "yes" if s["stable"] else "no"])
        for o in s["other_cycles"]:
            if "step_period" in o:
                rows.append([f"{name} ({o['name']})", f"{o['slope']:.4f}",
                             f"{o['step_period']:.6f} {s['time_unit']}",
                             f"{o['step_length']:.5f}",
                             ", ".join(f"{complex(*m):.4f}".strip("()")
                                       for m in o["multipliers"][:2]),
                             f"{o['spectral_radius']:.4f}", "yes" if o["stable"] else "no"])
    ctx.summary["passive"] = result
    rep.para("The fixed points of the closed loop's step map with zero torque (post-impact "
             "state, Newton with the loop's sensitivities) and their Floquet multipliers, "
             "from the general planar chain "
             "model (robots from `problems/robots/`; the five-link thesis robot is one "
             "instance of it, equal to the built-in model to 1e-12).")
    rep.table(["walker", "slope [rad]", "step period", "step length", "multipliers",
               "spectral radius", "stable"], rows)
    sw = result.get("simplest-walker")
    if sw:
        th, _, w, _ = sw["fixed_point"]
        rep.para(f"The simplest walker's stable gait: θ* = {-th:.11f}, θ̇* = {-w:.11f} (in "
                 f"Garcia et al.'s signs); they print {GARCIA_1998['theta']:.11f} and "
                 f"{GARCIA_1998['theta_rate']:.11f}: agreement to "
                 f"{max(abs(-th - GARCIA_1998['theta']), abs(-w - GARCIA_1998['theta_rate'])):.1e} "
                 "(the limit β → 0 by extrapolation from β = 1e-6, 2e-6).")
    _compass_paragraph(rep, ctx)
    _kneed_paragraph(rep, result.get("kneed-walker-passive"),
                     load_passive_problem(ctx.problems / "kneed-walker-passive.toml"))
    rep.figure("passive/compass-gait/phase.png", "The compass gait's limit cycle")
    rep.figure("passive/kneed-walker-passive/stick.png",
               "One step of the kneed walker: the knee bends, straightens and locks")
    rep.figure("passive/simplest-walker/stick.png", "One step of the simplest walker")
    _chain_gaits(ctx)
    _slopes(ctx)


#: The start state listed with Hsu Chen's kneed walker in R. Tedrake's kneedCompassGait.m
#: (angles from the vertical, counter-clockwise; stance, swing thigh, swing shank, rates).
KNEED_LISTED = (0.187700106303669, -0.288437140111164, -0.288437140111164,
                -1.101439041094875, -0.039885255927632, -0.039885255927632)


def _compass_paragraph(rep, ctx: ReproduceContext) -> None:
    """The compass gait's cycle at g = 9.8 beside the commonly quoted one."""
    from dataclasses import replace
    prob = load_passive_problem(ctx.problems / "compass-gait.toml")
    P = step_map(replace(prob.robot, g=9.8), prob.slope, 0.0)
    try:
        lc = P.limit_cycle(np.array(prob.guess))
    except SolverError as exc:
        rep.para(f"The compass gait at g = 9.8: no cycle ({exc}).")
        return
    st, sw, w_st, w_sw = lc.fixed_point
    ours = np.abs([sw - prob.slope, st + prob.slope, w_sw, w_st])
    quoted = np.abs(GOSWAMI_1998)
    rep.para("The compass gait's 3° cycle is commonly quoted from Goswami et al. (1998) as "
             "(θ_ns, θ_s, θ̇_ns, θ̇_s) = (" + ", ".join(f"{v:+.4f}" for v in GOSWAMI_1998)
             + ") from the vertical, just after impact. With g = 9.8 (the preset has 9.81; "
             "rates scale as √g, angles and multipliers do not) gaitopt's cycle has the "
             "magnitudes (" + ", ".join(f"{v:.5f}" for v in ours) + f"): agreement to "
             f"{np.abs(ours - quoted).max():.1e}, "
             + ("within" if np.abs(ours - quoted).max() < 5e-5 else "outside")
             + f" the quoted digits; step period "
             f"{lc.step_period:.5f} s. (The quoted values are recalled, not checked against "
             "the paper, which could not be opened here.)")


def _kneed_paragraph(rep, k: dict | None, prob, steps: int = 30) -> None:
    """The kneed walker's knee strike and locks, and the listed start state walked."""
    if not k:
        return
    ks = k["knee_strike"]
    gamma = prob.slope
    q1, q2, _, w1, w2, _ = KNEED_LISTED
    listed = np.array([-q1 - gamma, q2 + gamma, -w1, w2])     # this code's coordinates
    x = np.array(k["fixed_point"])
    d = np.abs(x - listed)
    P, s = step_map(prob.robot, prob.slope, prob.step_height), listed
    try:
        for _ in range(steps):
            s = P.step(s)[0]
        walked = (f"walked {steps} steps from it, the walker comes within "
                  f"{np.abs(s - x).max():.1e} of this cycle.")
    except SolverError as exc:
        walked = f"walked from it, the walker fails: {exc}."
    rep.para(
        "The kneed walker (McGeer's knee locks, Hsu Chen's 2007 parameters): the swing "
        f"knee straightens and locks {ks['time']:.4f} s into the step (it closes at "
        f"{-ks['closing_rate']:.2f} rad/s and the knee strike takes {ks['kinetic_energy_lost']:.4f} J), "
        f"the heel strikes {ks['time_after_knee_strike']:.4f} s later. The bent knee "
        f"clears the ground by {ks['swing_foot_min_height_mid_swing'] * 1000:.1f} mm in mid-swing. "
        f"The swing knee presses on its stop while locked (least torque "
        f"{ks['swing_knee_lock_torque_min']:.4f} N m), but the stance knee "
        + ("needs a latch: its lock must pull with up to "
           f"{-ks['stance_knee_lock_torque_min']:.4f} N m early in the step, which a stop "
           "alone cannot. " if ks["stance_knee_needs_latch"] else "presses on its stop too. ")
        + "The start state listed with the model in R. Tedrake's kneedCompassGait.m (found "
        f"there by explicit Euler steps of 1 ms) differs from this cycle by {d[0]:.4f} rad "
        f"in the angles and {d[2]:.3f}, {d[3]:.3f} rad/s in the rates; " + walked)


#: The five-link walk-control gait on these terrains: (summary key, name, override, NLP
#: intervals; stairs up need a finer mesh for the verifier's between-point residual).
TERRAINS = (("slopes", "slope+0.05", "terrain.slope=0.05", 60),
            ("slopes", "slope-0.05", "terrain.slope=-0.05", 60),
            ("stairs", "stairs+0.05", "terrain.step_height=0.05", 80),
            ("stairs", "stairs-0.05", "terrain.step_height=-0.05", 60))


def _slopes(ctx: ReproduceContext) -> None:
    """walk-control down and up a slope of 0.05 rad and stairs of 5 cm, walked by computed
    torque."""
    from gaitopt.app.spec import load_problem
    from gaitopt.app.workflows import run_simulation, write_nlp_results
    from gaitopt.control import SimulationSettings, Uncertainty, load_controller
    from gaitopt.nlp.solve import solve_problem
    rep, rows, result = ctx.report, [], {"slopes": {}, "stairs": {}}
    if ctx.quick:
        rep.para("Walking on slopes and stairs: skipped in --quick.")
        return
    ctc = load_controller(ctx.controllers / "ctc.toml")
    for key, label, override, intervals in TERRAINS:
        name = f"walk-control-{label}"
        spec = load_problem(ctx.problems / "walk-control.toml",
                            [override, f"nlp.intervals={intervals}"])
        nlp, res = solve_problem(spec)
        folder = ctx.out / "slopes" / name
        folder.mkdir(parents=True)
        s = write_nlp_results(folder, spec, nlp, res)
        if not res.success:
            rows.append([label, s["status"], "", "", "", "", "", ""])
            continue
        sim, ss = run_simulation(ctc, res.gait, Uncertainty.case("none"), folder / "ctc",
                                 ctx.steps, SimulationSettings(steps=ctx.steps),
                                 model=nlp.model)
        g = res.gait
        rise = (spec.nlp.step_height if key == "stairs"
                else -g.step_length * np.sin(spec.slope))
        result[key][name] = {"step_period": g.step_period, "cost_of_transport":
                             s["cost_of_transport"], "steps_completed": ss["steps_completed"],
                             "mean_tracking_error": ss["mean_tracking_error"],
                             "height_change_per_step": rise,
                             "active_bounds": s["active_bounds"]}
        rows.append([label, s["status"], f"{g.step_period:.4f}",
                     f"{s['cost_of_transport']:.4f}", f"{rise:+.4f}", ss["steps_completed"],
                     "–" if ss["mean_tracking_error"] is None
                     else f"{ss['mean_tracking_error']:.5f}",
                     ", ".join(b["key"].removeprefix("nlp.") for b in s["active_bounds"]) or "–"])
    ctx.summary.update(result)
    rep.para("The five-link walk-control gait on slopes (`[terrain] slope`, positive "
             "downhill; the model in the slope's frame, gravity tilted) and stairs "
             "(`[terrain] step_height`; one tread per step, its edges halfway between the "
             "feet, the closed loop carrying the stance foot's place on the stairs), solved "
             f"and then walked {ctx.steps} steps by computed torque (λ = {ctc.lam:g}):")
    rep.table(["terrain", "NLP", "period [s]", "cost of transport",
               "height change per step [m]", "steps walked", "tracking error [rad]",
               "at a bound"], rows)


def _chain_gaits(ctx: ReproduceContext) -> None:
    """Powered gaits of other robots (gaitopt chain-gait), the compass gait's NLP against its
    passive cycle, and computed-torque walking of a fully actuated kneed walker."""
    from dataclasses import replace
    from gaitopt.analysis.passive import PassiveWalker
    from gaitopt.app.chain_gait import load_chain_gait_problem, run_chain_gait
    from gaitopt.control.closed_loop import ClosedLoop
    from gaitopt.control.settings import SimulationSettings
    from gaitopt.control.spec import ControllerSpec
    from gaitopt.model.chain import ChainModel
    from gaitopt.model.chain_spec import load_chain
    from gaitopt.nlp.chain_gait import ChainGaitSpec, as_reference_gait, solve_chain_gait
    rep, rows, result = ctx.report, [], {}
    # each robot on level ground and down 0.05 rad (the kneed walker's file goes down)
    runs = (("compass-gait-powered", "compass-gait-powered", ()),
            ("compass-gait-powered-slope", "compass-gait-powered", ("terrain.slope=0.05",)),
            ("kneed-walker-level", "kneed-walker-slope",
             ("terrain.slope=0.0", "nlp.continuation=[]")),
            ("kneed-walker-slope", "kneed-walker-slope", ()))
    for name, file, overrides in runs:
        prob = load_chain_gait_problem(ctx.problems / f"{file}.toml", overrides)
        folder = ctx.out / "chain" / name
        folder.mkdir(parents=True)
        s = run_chain_gait(prob, folder)
        result[name] = {k: s[k] for k in ("step_period", "step_length", "objective",
                                          "peak_torque")}
        rows.append([name, f"{prob.slope:g}", f"{s['step_period']:.4f}",
                     f"{s['step_length']:.3f}", f"{s['objective']:.4g}",
                     ", ".join(f"{u:.2f}" for u in s["peak_torque"])])
    robots = ctx.problems / "robots"
    cg = ChainModel(load_chain(robots / "compass-gait.toml"), 0.05235987755982989)
    lc = PassiveWalker(cg).limit_cycle(np.array([-0.27, -0.27, 1.09, -0.38]))
    g80 = solve_chain_gait(cg, ChainGaitSpec(intervals=80, step_length=lc.step_length,
                                             ground=False, period_min=0.5, period_max=1.0,
                                             scheme="trapezoidal"))
    kw_spec = replace(load_chain(robots / "kneed-walker.toml"), actuated=(True,) * 4)
    kw = ChainModel(kw_spec, 0.0)
    full = solve_chain_gait(kw, ChainGaitSpec(intervals=40, step_length=0.3,
                                              actuated=(True,) * 4, period_max=1.5))
    heavy = ChainModel(replace(kw_spec, hip_mass=1.2 * kw_spec.hip_mass), 0.0)
    ctc = ControllerSpec(name="ctc", kind="ctc", lam=20.0)
    reference = as_reference_gait(kw, full)
    walks = {k: ClosedLoop(m, ctc, reference, settings=SimulationSettings(steps=ctx.steps),
                           estimated=kw).run() for k, m in (("exact", kw), ("hip +20 %", heavy))}
    result["compass_nlp_vs_passive"] = {"nlp_step_period": g80.T, "passive_step_period":
                                        lc.step_period, "nlp_peak_torque": float(
                                            np.abs(g80.u).max())}
    result["kneed_walker_ctc"] = {k: {"steps": w.steps_completed, "fell": w.fell,
                                      "mean_tracking_error": w.metrics["mean_tracking_error"]}
                                  for k, w in walks.items()}
    ctx.summary["chain_gaits"] = result
    rep.para("Powered gaits of robots from model files (`gaitopt chain-gait`: collocation "
             "sized by the model, no ankle torque, the least ∫Σu² dt per metre):")
    rep.table(["problem", "slope [rad]", "period [s]", "step [m]", "effort [N² m s]",
               "peak torques [N m], ankle first"], rows)
    rep.para(f"A check of the NLP by another method: the compass gait on 3° at its passive "
             f"cycle's step length needs no torque, and the NLP (N = 80) finds the passive "
             f"cycle: step time {g80.T:.5f} s against {lc.step_period:.5f} s by Newton on the "
             f"step map, peak hip torque {np.abs(g80.u).max():.1e} N m (→ 0 as h²). "
             f"Computed torque on a fully actuated kneed walker's gait walks "
             + "; ".join(f"{k}: {w.steps_completed} steps"
                         + (" (fell)" if w.fell else
                            f", mean error {w.metrics['mean_tracking_error']:.4f} rad")
                         for k, w in walks.items())
             + " (the closed loop of the thesis robot: compiled RK4, physical heel strikes, "
             "the stance foot's contact checked).")
    rep.figure("chain/kneed-walker-slope/stick.png", "A kneed walker's step down 0.05 rad")
