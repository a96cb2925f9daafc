"""Whole jobs behind the CLI commands: problem in, result folder out.

Each function validates everything before it writes anything, writes every file
atomically through :mod:`gaitopt.io`, and returns the summary it wrote.
"""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Callable, Sequence

from . import io, plots
from .design import design_gait
from .errors import SpecError
from .gait import Gait
from .model import BipedModel
from .results import gait_summary, injection_table
from .spec import ProblemSpec

log = logging.getLogger(__name__)
Progress = Callable[[str], None] | None


def write_design_results(out: Path, spec: ProblemSpec, gait: Gait, model: BipedModel) -> dict:
    """gait.npz, summary.json, injections.csv and the figures of one designed step."""
    summary = gait_summary(gait, model)
    summary["problem"] = {"name": spec.name, "source": spec.source, "resolved": spec.raw}
    io.write_gait(out / "gait.npz", gait)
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
                          progress: Progress = None) -> dict:
    """Design every problem, overlay the energy profiles, tabulate energy input per speed."""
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
        write_design_results(out / spec.name, spec, gait, model)
        gaits.append(gait)
        rows.append({"problem": spec.name, "speed": spec.design.speed, "status": gait.status,
                     "step_period": gait.step_period,
                     "energy_input_start": sum(i.dV for i in gait.injections if i.kind == "start"),
                     "energy_input_mid_step": sum(i.dV for i in gait.injections
                                                  if i.kind != "start"),
                     "energy_input": gait.energy_input, "injection_count": len(gait.injections),
                     "repeatability_error": gait.repeatability_error(model.R)})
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
    return summary


def write_nlp_results(out: Path, spec: ProblemSpec, nlp, res) -> dict:
    """gait.npz (mesh points and fine grid), summary.json and figures of one solved NLP."""
    from .results import nlp_summary
    summary = nlp_summary(res, nlp, spec)
    summary["problem"] = {"name": spec.name, "source": spec.source, "resolved": spec.raw}
    gait = res.gait
    io.write_gait(out / "gait.npz", gait)
    title = f"{spec.name}: T = {gait.step_period:.3f} s, L = {gait.step_length:.3f} m"
    io.save_figure(plots.joint_profiles(gait, "q", f"Joint angles, {title}"), out / "angles.png")
    io.save_figure(plots.joint_profiles(gait, "dq", f"Joint velocities, {title}"),
                   out / "velocities.png")
    io.save_figure(plots.joint_profiles(gait, "tau", f"Torques, {title}"), out / "torques.png")
    io.save_figure(plots.ground_reaction(gait), out / "ground_reaction.png")
    io.save_figure(plots.energy_profile(gait, f"Mechanical energy, {title}"), out / "energy.png")
    io.save_figure(plots.stick_figure(gait, nlp.model.joint_positions, title=f"Stick figure, {title}"),
                   out / "stick.png")
    io.write_json(out / "summary.json", summary)
    return summary


def run_optimize(spec: ProblemSpec, out: Path, progress=None, verbose: bool = False):
    """Solve one NLP problem.  Raises SolverError (nothing written) when Ipopt fails;
    writes the results flagged ``verification_failed`` when Ipopt succeeds but the
    independent checks do not pass."""
    from .errors import SolverError
    from .optimize import solve_problem
    nlp, res = solve_problem(spec, progress=progress, verbose=verbose)
    if res.ipopt_status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
        name, viol = res.worst_constraint
        raise SolverError(f"{spec.source}: Ipopt {res.ipopt_status} after {res.iterations} "
                          f"iterations; worst-violated constraint: {name} "
                          f"(violation {viol:.3g}); no result written")
    return nlp, res, write_nlp_results(Path(out), spec, nlp, res)


def run_sweep(spec: ProblemSpec, out: Path, progress=None) -> dict:
    from .optimize import sweep
    from .results import nlp_summary
    out = Path(out)
    nlp, results = sweep(spec, progress=progress)
    par = spec.sweep.parameter
    rows, gaits, labels = [], [], []
    for value, res in zip(spec.sweep.values, results):
        s = nlp_summary(res, nlp, spec)
        rows.append({par: value, "status": s["status"], "ipopt_status": s["ipopt_status"],
                     "iterations": s["iterations"], "step_period": s["step_period"],
                     "step_length": s["step_length"], "speed": s["speed"],
                     "cost_of_transport": s["cost_of_transport"],
                     "energy_input": s["energy_input"], "objective": s["objective"],
                     "periodicity_error": s["periodicity_error"],
                     "solve_time_s": s["solve_time_s"]})
        if s["status"] == "solved":
            gaits.append(res.gait)
            labels.append(f"{par} = {value:.3g}")
            sub = out / f"{par}_{value:.4g}"
            write_nlp_results(sub, spec, nlp, res)
    header = list(rows[0].keys())
    io.write_csv(out / "sweep.csv", header, [[r[h] for h in header] for r in rows])
    xlabel = "speed [m/s]" if par == "speed" else "step length [m]"
    io.save_figure(plots.sweep_figure(rows, par, xlabel), out / "sweep.png")
    if gaits:
        io.save_figure(plots.energy_comparison(gaits, labels, "Energy profiles across the sweep"),
                       out / "energy_profiles.png")
    total_solve = sum(r["solve_time_s"] for r in rows)
    summary = {"parameter": par, "rows": rows, "solved": sum(r["status"] == "solved" for r in rows),
               "total_solve_time_s": total_solve, "build_time_s": nlp.build_time_s,
               "compiled": nlp.compiled}
    io.write_json(out / "summary.json", summary)
    return summary
