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
