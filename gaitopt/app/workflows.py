"""Whole jobs behind the CLI commands: problem in, result folder out.

Each function validates everything before it writes anything, writes every file
atomically through :mod:`gaitopt.app.io`, and returns the summary it wrote.
"""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from gaitopt.app import io

from gaitopt.app import plots, sweep_plots
from gaitopt.design.start_energy import design_gait
from gaitopt.core.errors import SpecError
from gaitopt.core.gait import Gait
from gaitopt.model.biped import BipedModel
from gaitopt.model.robot import Robot
from gaitopt.app.results import gait_summary, injection_table, sim_summary
from gaitopt.control.laws import reference_ground_contact
from gaitopt.app.spec import ProblemSpec

log = logging.getLogger(__name__)
Progress = Callable[[str], None] | None


def write_design_results(out: Path, spec: ProblemSpec, gait: Gait, model: BipedModel) -> dict:
    """gait.npz, summary.json, injections.csv and the figures of one designed step."""
    summary = gait_summary(gait, model)
    summary["problem"] = {"name": spec.name, "source": spec.source, "resolved": spec.raw}
    summary["model_params"] = spec.params.as_dict()
    summary["slope"] = model.slope
    io.write_gait(out / "gait.npz", gait, spec.params)
    rows = injection_table(gait)
    io.write_csv(out / "injections.csv", ["t", "dV", "kind", "monitor_before", "monitor_after"],
                 [[r["t"], r["dV"], r["kind"], r["monitor_before"], r["monitor_after"]]
                  for r in rows])
    title = f"{spec.name}: Vp = {spec.design.speed} m/s"
    io.save_figure(plots.joint_profiles(gait, "q", f"Joint angles, {title}"), out / "angles.png")
    io.save_figure(plots.joint_profiles(gait, "dq", f"Joint velocities, {title}"),
                   out / "velocities.png")
    io.save_figure(plots.energy_profile(gait, f"Mechanical energy, {title} "
                                        f"({gait.energy_input:.2f} J in)"), out / "energy.png")
    io.save_figure(plots.stick_figure(gait, model.joint_positions, title=f"Stick figure, {title}"),
                   out / "stick.png")
    io.save_figure(plots.foot_path(gait), out / "foot.png")
    io.write_json(out / "summary.json", summary)     # last: its presence means "complete"
    return summary


def run_design(spec: ProblemSpec, out: Path, progress: Progress = None) -> tuple[Gait, dict]:
    if spec.kind != "design":
        raise SpecError(f"kind '{spec.kind}' is an NLP problem; use 'gaitopt optimize'",
                        source=spec.source, key="problem.kind")
    model = BipedModel(spec.params)
    gait = design_gait(spec, model, progress=progress)
    return gait, write_design_results(Path(out), spec, gait, model)


def run_energy_comparison(specs: Sequence[ProblemSpec], out: Path,
                          progress: Progress = None) -> tuple[dict, list[Gait]]:
    """Design every problem, overlay the energy profiles, tabulate energy input per speed.
    Returns the summary and the gaits, both in order of speed."""
    for spec in specs:
        if spec.kind != "design":
            raise SpecError("gaitopt energy compares designed gaits (kind = \"design\")",
                            source=spec.source, key="problem.kind")
    out = Path(out)
    gaits, rows = [], []
    for k, spec in enumerate(specs):
        if progress:
            progress(f"[{k + 1}/{len(specs)}] designing {spec.name} (Vp = {spec.design.speed} m/s)")
        model = BipedModel(spec.params)
        gait = design_gait(spec, model)
        s = write_design_results(out / spec.name, spec, gait, model)
        gaits.append(gait)
        rows.append({"problem": spec.name, "speed": spec.design.speed,
                     **{k: s[k] for k in ("status", "step_period", "energy_input_start",
                                          "energy_input_mid_step", "energy_input",
                                          "injection_count", "repeatability_error")}})
    order = sorted(range(len(rows)), key=lambda i: rows[i]["speed"])
    rows = [rows[i] for i in order]
    gaits = [gaits[i] for i in order]
    speeds = [r["speed"] for r in rows]
    inputs = [r["energy_input"] for r in rows]
    monotone = all(b >= a for a, b in zip(inputs, inputs[1:]))
    fig = plots.energy_comparison(gaits, [f"Vp = {r['speed']} m/s" for r in rows])
    io.save_figure(fig, out / "energy_comparison.png")
    header = list(rows[0].keys())
    io.write_csv(out / "energy_table.csv", header, [[r[h] for h in header] for r in rows])
    summary = {"rows": rows, "energy_input_grows_with_speed": monotone,
               "speeds": speeds, "energy_input": inputs}
    io.write_json(out / "summary.json", summary)
    return summary, gaits


def write_nlp_results(out: Path, spec: ProblemSpec, nlp, res) -> dict:
    """gait.npz (mesh points and fine grid), summary.json and figures of one solved NLP."""
    from gaitopt.app.results import nlp_summary
    summary = nlp_summary(res, nlp, spec)
    summary["problem"] = {"name": spec.name, "source": spec.source, "resolved": spec.raw}
    summary["model_params"] = spec.params.as_dict()
    summary["slope"] = nlp.model.slope
    gait = res.gait
    io.write_gait(out / "gait.npz", gait, spec.params)
    title = f"{spec.name}: T = {gait.step_period:.3f} s, L = {gait.step_length:.3f} m"
    io.save_figure(plots.joint_profiles(gait, "q", f"Joint angles, {title}"), out / "angles.png")
    io.save_figure(plots.joint_profiles(gait, "dq", f"Joint velocities, {title}"),
                   out / "velocities.png")
    io.save_figure(plots.joint_profiles(gait, "tau", f"Torques, {title}"), out / "torques.png")
    io.save_figure(plots.ground_reaction(gait), out / "ground_reaction.png")
    io.save_figure(plots.energy_profile(gait, f"Mechanical energy, {title}"), out / "energy.png")
    win = summary["energy_input_windows"]
    io.save_figure(plots.power_profile(
        gait.info["t_fine"], gait.info["tau_fine"], gait.info["dq_fine"], win,
        f"Energy flow, {spec.name}: {win['positive_input']:.2f} J in, "
        f"{win['removed']:.2f} J out"), out / "power.png")
    io.save_figure(plots.stick_figure(gait, nlp.model.joint_positions, title=f"Stick figure, {title}"),
                   out / "stick.png")
    io.write_json(out / "summary.json", summary)
    return summary


def run_optimize(spec: ProblemSpec, out: Path, progress=None, verbose: bool = False):
    """Solve one NLP problem.  Raises SolverError (nothing written) when Ipopt fails;
    writes the results flagged ``verification_failed`` when Ipopt succeeds but the
    independent checks do not pass."""
    from gaitopt.core.errors import SolverError
    from gaitopt.nlp.solve import solve_problem
    nlp, res = solve_problem(spec, progress=progress, verbose=verbose)
    if not res.ipopt_converged:
        name, viol = res.worst_constraint
        raise SolverError(f"{spec.source}: Ipopt {res.ipopt_status} after {res.iterations} "
                          f"iterations; worst-violated constraint: {name} "
                          f"(violation {viol:.3g}); no result written")
    return nlp, res, write_nlp_results(Path(out), spec, nlp, res)


def run_sweep(spec: ProblemSpec, out: Path, progress=None) -> dict:
    from gaitopt.nlp.solve import sweep
    from gaitopt.app.results import nlp_summary
    out = Path(out)
    nlp, results = sweep(spec, progress=progress)
    par = spec.sweep.parameter
    rows, gaits = [], []
    for value, res in zip(spec.sweep.values, results):
        s = nlp_summary(res, nlp, spec)
        rows.append({par: value, "status": s["status"], "ipopt_status": s["ipopt_status"],
                     "iterations": s["iterations"], "step_period": s["step_period"],
                     "step_length": s["step_length"], "speed": s["speed"],
                     "cost_of_transport": s["cost_of_transport"],
                     "energy_input": s["energy_input"], "objective": s["objective"],
                     "periodicity_error": s["periodicity_error"],
                     "solve_time_s": s["solve_time_s"],
                     "active_bounds": ",".join(b["key"] for b in s["active_bounds"])})
        if s["status"] == "solved":
            gaits.append(res.gait)
            sub = out / f"{par}_{value:.4g}"
            write_nlp_results(sub, spec, nlp, res)
    header = list(rows[0].keys())
    io.write_csv(out / "sweep.csv", header, [[r[h] for h in header] for r in rows])
    xlabel = "speed [m/s]" if par == "speed" else "step length [m]"
    io.save_figure(sweep_plots.sweep_figure(rows, par, xlabel), out / "sweep.png")
    if gaits:
        solved = [r for r in rows if r["status"] == "solved"]
        io.save_figure(sweep_plots.energy_profiles(gaits, [r[par] for r in solved],
                                                   [r["energy_input"] for r in solved], xlabel),
                       out / "energy_profiles.png")
    total_solve = sum(r["solve_time_s"] for r in rows)
    summary = {"parameter": par, "rows": rows, "solved": sum(r["status"] == "solved" for r in rows),
               "total_solve_time_s": total_solve, "build_time_s": nlp.build_time_s,
               "compiled": nlp.compiled}
    io.write_json(out / "summary.json", summary)
    return summary


# ---------------------------------------------------------------- control
def gait_model(gait: Gait) -> Robot:
    """The true robot of a closed loop: the model the reference gait was made with (a
    chain robot's spec, or the five-link robot's recorded parameters), else the thesis
    preset."""
    from gaitopt.model.params import BipedParams
    if "robot_record" in gait.info:
        from gaitopt.model.chain import ChainModel
        from gaitopt.model.chain_spec import parse_chain
        spec = parse_chain({"robot": gait.info["robot_record"]},
                           str(gait.info.get("file", "the gait's robot record")))
        return ChainModel(spec, float(gait.info.get("slope", 0.0)))
    params = gait.info.get("params")
    return BipedModel(BipedParams.from_mapping(params) if params else None,
                      float(gait.info.get("slope", 0.0)))


def load_reference_gait(arg: str, progress=None) -> Gait:
    """A reference Gait from a result folder / gait.npz, or from a problem file (designed
    with IDAS or solved as an NLP)."""
    from gaitopt.core.errors import SolverError
    from gaitopt.app.io import read_gait
    from gaitopt.app.spec import load_problem
    path = Path(arg)
    if path.is_dir():
        io.require_complete(path, "gait.npz")
    if path.is_dir() or path.suffix == ".npz":
        return read_gait(path)
    if path.suffix != ".toml":
        raise SpecError("expected a problem file (.toml), a gait.npz or a result folder",
                        source=arg)
    from gaitopt.app.passive import passive_reference_gait, problem_kind
    if problem_kind(path) == "passive":
        return passive_reference_gait(path, progress)
    if problem_kind(path) == "chain_gait":
        from gaitopt.app.chain_gait import chain_reference_gait
        return chain_reference_gait(path, progress)
    spec = load_problem(path)
    if spec.kind == "design":
        gait = design_gait(spec, BipedModel(spec.params), progress=progress)
        if not gait.completed:
            raise SolverError(f"{arg}: the designed step did not complete ({gait.reason})")
        return gait
    from gaitopt.nlp.solve import solve_problem
    nlp, res = solve_problem(spec)
    if not res.success:
        raise SolverError(f"{arg}: Ipopt {res.ipopt_status}; worst-violated constraint "
                          f"{res.worst_constraint[0]} ({res.worst_constraint[1]:.3g})")
    return res.gait


def write_sim_results(out: Path, sim, spec, closed_loop, gif: bool = False) -> dict:
    summary = sim_summary(sim, spec, closed_loop)
    io.write_npz(out / "sim.npz", t=sim.t, q=sim.q, dq=sim.dq, tau=sim.tau, q_d=sim.q_d,
                 error=sim.error, t_ref=sim.t_ref, step_start=sim.step_start,
                 step_times=sim.step_times, heel_strike_states=sim.heel_strike_states)
    label = f"{spec.name}, uncertainty {sim.uncertainty.name}"
    names = closed_loop.model.coordinate_names
    five = isinstance(closed_loop.model, BipedModel)
    for j in range(closed_loop.model.n):
        io.save_figure(plots.tracking_joint(sim, j, f"{label}: {names[j]}",
                                            None if five else names[j]), out / f"q{j}.png")
    io.save_figure(plots.tracking_error([sim], [label]), out / "tracking_error.png")
    io.save_figure(plots.torques(sim, f"Control torques, {label}"), out / "torques.png")
    io.save_figure(plots.torques_one_step(sim, min(5, max(1, sim.steps_completed))),
                   out / "torques_one_step.png")
    if gif:
        from gaitopt.app import chain_gait
        tmp = out / ".walk.gif.tmp.gif"
        plots.walk_animation(sim, closed_loop.model.joint_positions, tmp,
                             label=f"{spec.name}, uncertainty {sim.uncertainty.name}",
                             legs=chain_gait.legs_of(closed_loop.model))
        import os
        os.replace(tmp, out / "walk.gif")
    io.write_json(out / "summary.json", summary)
    return summary


def run_simulation(spec, gait: Gait, uncertainty, out: Path, steps: int | None = None,
                   settings=None, gif: bool = False, model: Robot | None = None,
                   before_walk=None):
    """Walk ``spec`` on ``gait`` and write the results into ``out``; ``before_walk()`` is
    called once the closed loop is built (every input checked), before it walks."""
    from gaitopt.control.closed_loop import ClosedLoop
    model = model or gait_model(gait)
    study = spec.sample is not None      # a robustness study's walk, replayed
    cl = ClosedLoop(model, spec, gait, uncertainty, settings, study=study)
    if before_walk is not None:
        before_walk()
    sim = cl.run_sample(spec.sample, steps) if study else cl.run(steps)
    return sim, write_sim_results(Path(out), sim, spec, cl, gif=gif)


def run_compare(specs, gait: Gait, cases, out: Path, steps: int | None = None,
                settings=None, progress=None) -> dict:
    from gaitopt.control import Uncertainty
    from gaitopt.control.closed_loop import ClosedLoop
    from gaitopt.control.stairs import Stairs
    out = Path(out)
    model = gait_model(gait)
    rows, sims, labels = [], [], []
    for spec in specs:
        for case in cases:
            if progress:
                progress(f"simulating {spec.name} under uncertainty {case}")
            cl = ClosedLoop(model, spec, gait, Uncertainty.case(case), settings)
            sim = cl.run(steps)
            s = write_sim_results(out / f"{spec.name}_{case}", sim, spec, cl)
            rows.append({"controller": spec.name, "kind": spec.kind, "uncertainty": case,
                         "steps_completed": s["steps_completed"], "fell": s["fell"],
                         "fall_reason": s["fall_reason"], "metrics_valid": s["metrics_valid"],
                         "fell_in_step": s["fell_in_step"],
                         "mean_tracking_error": s["mean_tracking_error"],
                         "thesis_mean_tracking_error": s["thesis_mean_tracking_error"],
                         "rms_tracking_error": s["rms_tracking_error"],
                         "energy_consumed": s["energy_consumed"],
                         "stance_normal_force_min": s["stance_normal_force_min"],
                         "realtime_factor": s["realtime_factor"],
                         "stance_friction_ratio_max": s["stance_friction_ratio_max"]})
            sims.append(sim)
            labels.append(f"{spec.name} / {case}")
    io.save_figure(plots.tracking_error(sims, labels, "Tracking error, all runs"),
                   out / "tracking_error.png")
    header = list(rows[0].keys())
    io.write_csv(out / "compare.csv", header, [[r[h] for h in header] for r in rows])
    summary = {"rows": rows, "reference_period": gait.step_period,
               "reference_ground_contact": reference_ground_contact(
                   gait, model, stairs=Stairs.for_gait(gait)),
               "swing_foot": "passes_through" if cl.through_least is not None else "clears"}
    io.write_json(out / "summary.json", summary)
    return summary


def section_text(model) -> str:
    """What the Poincaré section of ``gaitopt stability`` is, in the robot's coordinates."""
    five = isinstance(model, BipedModel)
    coords = ("(q0..q4, dq0..dq4) in relative angles" if five else
              f"({', '.join(model.coordinate_names)} and their rates) in absolute angles")
    return (f"just after impact and relabelling; state {coords}; the reference clock "
            "restarts and the SMC integral is reset there, so neither is a state of the "
            "section; the structural zero multiplier of the post-impact manifold "
            "{y_swing = 0} is removed")


def stability_summary(res, spec, closed_loop) -> dict:
    """``summary.json`` of ``gaitopt stability`` (issue contract keys first)."""
    return {
        "fixed_point": list(res.fixed_point),
        "fixed_point_residual": res.fixed_point_residual,
        "multipliers": [[float(m.real), float(m.imag)] for m in res.multipliers],
        "spectral_radius": res.spectral_radius,
        "stable": res.stable,
        "step_period": res.step_period,
        "step_length": res.step_length,
        "jacobian_method": "sensitivity",
        "fd_check_relative_error": res.fd_check_relative_error,
        "wall_time_s": res.wall_time_s,
        # further figures
        "fd_check_absolute_error": res.fd_check_absolute_error,
        "fd_check_scale": res.fd_check_scale,
        "fd_check_resolved": res.fd_check_resolved,
        "fd_step": res.fd_step,
        **res.extra,
        "trivial_multiplier": [res.trivial_multiplier.real, res.trivial_multiplier.imag],
        "steps_to_shrink_10x": res.steps_to_shrink_10x,
        "distance_from_reference": res.distance_from_reference,
        "newton_iterations": res.newton_iterations,
        "newton_residuals": list(res.newton_residuals),
        "section": section_text(closed_loop.model),
        "controller": spec.name, "kind": spec.kind, "lambda": spec.lam,
        "uncertainty": closed_loop.uncertainty.as_dict(),
        "eta": None if closed_loop.eta is None else list(closed_loop.eta),
        "hold": closed_loop.settings.hold, "stance_foot": closed_loop.settings.stance_foot,
        "control_period": spec.control_period,
        "reference_period": closed_loop.gait.step_period,
    }


def run_stability(spec, gait: Gait, uncertainty, out: Path | None, settings=None,
                  model: Robot | None = None, fd_step: float | None = 1e-5,
                  compile: bool = True, before_walk=None) -> tuple[object, dict]:
    """Fixed point, multipliers, the finite-difference check and (with ``out``) the result
    folder: summary.json, stability.npz, multipliers.png, convergence.png.  SolverError
    (nothing written) when there is no fixed point nearby.  ``before_walk()`` is called
    once the step map is built (every input checked), before it walks."""
    from gaitopt.analysis.stability import analyse, perturbed_convergence
    from gaitopt.analysis.step_map import StepMap
    from gaitopt.control.closed_loop import ClosedLoop
    model = model or gait_model(gait)
    cl = ClosedLoop(model, spec, gait, uncertainty, settings)
    step_map = StepMap(cl, compile=compile)
    if before_walk is not None:
        before_walk()
    res = analyse(step_map, fd_step=fd_step)
    summary = stability_summary(res, spec, cl)
    if out is None:
        return res, summary
    out = Path(out)
    conv = perturbed_convergence(step_map, res)
    summary["perturbed_starts"] = conv
    io.write_npz(out / "stability.npz", jacobian=res.jacobian, fixed_point=res.fixed_point,
                 multipliers=res.multipliers, newton_residuals=np.array(res.newton_residuals))
    label = f"{spec.name}, uncertainty {cl.uncertainty.name}"
    io.save_figure(plots.multipliers_figure(res.multipliers, f"Floquet multipliers, {label} "
                                            f"(ρ = {res.spectral_radius:.3g})"),
                   out / "multipliers.png")
    io.save_figure(plots.convergence_figure(conv, res.spectral_radius,
                                            f"Perturbed starts, {label}"),
                   out / "convergence.png")
    io.write_json(out / "summary.json", summary)
    return res, summary
