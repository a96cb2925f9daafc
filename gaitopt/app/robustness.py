"""The ``gaitopt robustness`` workflow: a study's walks → samples.csv, summary.json,
figures, and the worst walks as replayable controller files.

The library does the walking (:mod:`gaitopt.analysis.study_runner`) and the statistics
(:mod:`gaitopt.analysis.robustness`); this module writes them.
"""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Callable, Sequence

from gaitopt.analysis.robustness import OUTCOME_COLUMNS, LoopRecipe, summarise, worst_rows
from gaitopt.analysis.study_runner import run_study
from gaitopt.analysis.study_spec import StudySpec, draw_samples
from gaitopt.analysis.tuning import candidates, fair_comparison
from gaitopt.app import io, robustness_plots
from gaitopt.control.closed_loop import SimulationSettings
from gaitopt.control.spec import ControllerSpec, Uncertainty
from gaitopt.core.errors import SpecError
from gaitopt.core.gait import Gait
from gaitopt.model.biped import BipedModel


def recipes_for(specs: Sequence[ControllerSpec], gait: Gait, study: StudySpec,
                settings: SimulationSettings | None = None) -> list[LoopRecipe]:
    """One loop recipe per controller, on the gait's own robot, each designed for the
    study's ``design_case`` (or its file's uncertainty)."""
    from gaitopt.app.workflows import gait_model
    names = [s.name for s in specs]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise SpecError(f"two controllers are named {dup[0]!r}; give each file its own "
                        "[controller] name", key="controller.name")
    model = gait_model(gait)
    settings = settings or SimulationSettings()
    robot = model.params if isinstance(model, BipedModel) else model.spec
    return [LoopRecipe(s, gait, robot, s.uncertainty if study.design_case == "controller"
                       else Uncertainty.case(study.design_case), settings, model.slope)
            for s in specs]


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("inf" if v > 0 else "-inf")
    return str(v)


def replay_file(spec: ControllerSpec, design: Uncertainty, sample_table: dict,
                gait_arg: str, row: dict) -> str:
    """A controller file that replays one walk: the controller, the uncertainty it was
    designed for, and the sample (``gaitopt simulate FILE --gait GAIT``)."""
    c = {"name": spec.name, "kind": spec.kind, "lambda": spec.lam, "alpha": spec.alpha,
         "control_period": spec.control_period}
    if spec.kind == "smc":
        c["eta"] = "auto" if spec.eta == "auto" else list(spec.eta)
        c.update(eta_safety=spec.eta_safety, eta_floor=spec.eta_floor,
                 eta_tube_q=spec.eta_tube_q, eta_tube_dq=spec.eta_tube_dq,
                 eta_tube_samples=spec.eta_tube_samples,
                 allow_sampling_violation=spec.allow_sampling_violation,
                 alpha_from_sampling=spec.alpha_from_sampling)
    if math.isfinite(spec.torque_limit):
        c["torque_limit"] = spec.torque_limit
    outcome = (f"fell in step {row['steps'] + 1}: {row['fall_reason']}" if row["fell"]
               else f"walked {row['steps']} steps, mean tracking error {row['error_mean']:.4g} rad")
    lines = [f"# Replay of robustness sample {row['sample']} ({outcome}).",
             f"# gaitopt simulate THIS_FILE --gait {gait_arg} --steps <the study's steps>",
             "[controller]"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in c.items()]
    lines += ["", "[uncertainty]     # what the controller was designed for (SMC's eta)"]
    lines += [f"{k} = {_toml_value(getattr(design, k))}" for k in ("e_m", "e_I", "e_l", "e_d")]
    lines += ["", "[sample]          # the walk: per-link estimate errors, push, noise"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in sample_table.items()]
    return "\n".join(lines) + "\n"


def _write_tuning(out: Path, fair, study: StudySpec) -> dict:
    """A fair comparison's gain selection: ``tuning.csv`` (every candidate's training
    statistics), ``gain_curves.png``, and its summary."""
    cols = ("controller", "candidate", "lambda", "eta", "walks", "falls", "fall_rate",
            "fall_rate_ci_low", "fall_rate_ci_high", "error_median", "chosen")
    rows = [[name, c["label"], c["lambda"], c["eta"], c["walks"], c["falls"], c["fall_rate"],
             *c["fall_rate_ci"], c["error_median"], i == t.chosen]
            for name, t in fair.tuned.items() for i, c in enumerate(t.tried)]
    io.write_csv(out / "tuning.csv", list(cols), rows)
    io.save_figure(robustness_plots.gain_curves(fair.tuned, study.tuning.training_samples),
                   out / "gain_curves.png")
    # the held-out statistics are the summary's controllers and paired
    keep = {k: v for k, v in fair.as_dict().items() if k not in ("held_out", "paired")}
    return {**keep, "spec": study.tuning.as_dict()}


def run_robustness(specs: Sequence[ControllerSpec], gait: Gait, study: StudySpec, out: Path,
                   *, gait_arg: str = "GAIT", workers: int | None = None,
                   scheduler: str | None = None, settings: SimulationSettings | None = None,
                   progress: Callable[[int, int], None] | None = None) -> dict:
    """The study, written into ``out`` (a temporary folder the caller renames).  A study
    with a ``[robustness.tuning]`` table is a fair comparison
    (:func:`~gaitopt.analysis.tuning.fair_comparison`): the rows, statistics and worst
    walks are then the held-out samples' with each controller's chosen gains, and
    ``tuning.csv``, ``gain_curves.png`` and the summary's ``tuning`` say how they were
    chosen."""
    out = Path(out)
    recipes = recipes_for(specs, gait, study, settings)
    samples = draw_samples(study, gait.step_period, recipes[0].groups)
    names = [r.spec.name for r in recipes]
    extra: dict = {}
    if study.tuning is not None:
        try:                                   # every controller tunable, before any walk
            for r in recipes:
                candidates(r, study.tuning)
        except SpecError as exc:
            raise exc.with_source(study.source) from None
        fair = fair_comparison(recipes, study, gait.step_period, workers=workers,
                               scheduler=scheduler, progress=progress)
        run = fair.held_out
        recipes = [replace(r, spec=fair.tuned[r.spec.name].spec(r.spec)) for r in recipes]
        extra["tuning"] = _write_tuning(out, fair, study)
    else:
        run = run_study(recipes, samples, study.steps, batch=study.batch, workers=workers,
                        scheduler=scheduler, progress=progress)
    by, stats, pairs = summarise(run.rows, names)
    header = list(run.rows[0].keys())
    io.write_csv(out / "samples.csv", header, [[row[h] for h in header] for row in run.rows])
    worst = {}
    (out / "worst").mkdir()
    by_index = {s.index: s for s in samples}
    for rec in recipes:
        n = rec.spec.name
        worst[n] = []
        for row in worst_rows(by[n], study.worst):
            path = out / "worst" / f"{n}-sample{row['sample']}.toml"
            io.write_text(path, replay_file(rec.spec, rec.design,
                                            by_index[row["sample"]].as_table(), gait_arg, row))
            worst[n].append({"sample": row["sample"], "fell": row["fell"],
                             "steps": row["steps"], "error_mean": row["error_mean"],
                             "fall_reason": row["fall_reason"], "file": f"worst/{path.name}"})
    figures = robustness_plots.write_figures(out, by, study)
    if "tuning" in extra:
        figures.append("gain_curves.png")
    summary = {
        "samples": len(samples), "controllers": stats, "paired": pairs,
        "workers": run.workers, "executor": run.executor, "wall_time_s": run.wall_time_s,
        "setup_time_s": run.setup_time_s, "walks": len(run.rows),
        "walks_per_second": run.walks_per_second, "steps": study.steps,
        "study": study.as_dict(), "study_file": study.source,
        "design_uncertainty": {n: r.design.as_dict() for n, r in zip(names, recipes)},
        "eta": run.eta,
        "reference_period": gait.step_period, "worst": worst, "figures": figures,
        "columns": {"sample": header[:header.index("controller")],
                    "outcome": list(OUTCOME_COLUMNS)},
        **extra,
    }
    io.write_json(out / "summary.json", summary)
    return summary
