"""Commands of the analyses that ask many questions of a walker: ``gaitopt robustness``
(Monte Carlo studies), ``gaitopt limit-cycle`` (passive walking) and ``gaitopt chain-gait``
(the gait NLP of any chain biped).  Thin wiring over
:mod:`gaitopt.app.robustness` and :mod:`gaitopt.app.passive`, like
:mod:`gaitopt.app.commands`."""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from gaitopt.app import io
from gaitopt.app.commands import Progress, requested_steps, simulation_settings
from gaitopt.app.text import warn_reference_contact
from gaitopt.app.examples import resolve
from gaitopt.core.errors import SpecError


def cmd_limit_cycle(args: argparse.Namespace) -> int:
    from gaitopt.app.passive import load_passive_problem, run_limit_cycle
    prob = load_passive_problem(resolve(args.file, "problems"), args.set)
    out = io.check_output_location(args.out)
    progress = Progress(args.quiet)
    progress(f"{prob.name}: the passive limit cycle on a slope of {prob.slope:g} rad"
             + (f", down stairs of {-prob.step_height:g} m" if prob.step_height else ""))
    with io.result_folder(out) as tmp:
        s = run_limit_cycle(prob, tmp)
    progress.done()
    mags = ", ".join(f"{abs(complex(*m)):.4g}" for m in s["multipliers"])
    print(f"{prob.name}: {'STABLE' if s['stable'] else 'UNSTABLE'} limit cycle, step period "
          f"{s['step_period']:.6f} {s['time_unit']}, step length {s['step_length']:.5f} "
          f"{'m' if s['time_unit'] == 's' else 'leg lengths'}, "
          f"|multipliers| {mags}; fixed point {np.round(s['fixed_point'], 8).tolist()} "
          f"(residual {s['residual']:.1e}); results in {out}/")
    for o in s["other_cycles"]:
        if "step_period" in o:
            print(f"  other cycle {o['name']}: {'stable' if o['stable'] else 'unstable'}, "
                  f"step period {o['step_period']:.6f} {s['time_unit']}, spectral radius "
                  f"{o['spectral_radius']:.4g}")
        else:
            print(f"  other cycle {o['name']}: {o['status']}")
    return 0


def cmd_optimize(args: argparse.Namespace) -> int:
    """``gaitopt optimize``: the periodic gait of a problem file, whichever robot it is on
    (a ``chain_gait`` file, a robot from a model file, goes to :func:`cmd_chain_gait`, of
    which ``gaitopt chain-gait`` is the older name)."""
    from gaitopt.app import commands
    from gaitopt.app.passive import problem_kind
    if problem_kind(Path(resolve(args.file, "problems"))) == "chain_gait":
        return cmd_chain_gait(args)
    return commands.cmd_optimize(args)


def cmd_chain_gait(args: argparse.Namespace) -> int:
    from gaitopt.app.chain_gait import load_chain_gait_problem, run_chain_gait
    prob = load_chain_gait_problem(resolve(args.file, "problems"), args.set)
    out = io.check_output_location(args.out)
    progress = Progress(args.quiet)
    with io.result_folder(out) as tmp:
        s = run_chain_gait(prob, tmp, progress)
    progress.done()
    print(f"{prob.name}: step period {s['step_period']:.4f} s, step length "
          f"{s['step_length']:.4f} m, effort {s['objective']:.4g} N² m s, peak torques "
          f"{np.round(s['peak_torque'], 2).tolist()} N m; results in {out}/")
    return 0


def cmd_robustness(args: argparse.Namespace) -> int:
    from gaitopt.analysis.study_spec import load_study
    from gaitopt.app.robustness import run_robustness
    from gaitopt.app.workflows import load_reference_gait
    from gaitopt.control import load_controller
    specs = [load_controller(resolve(c, "controllers")) for c in args.controllers]
    from gaitopt.control.laws import HZD_NOT_IN_STUDIES, ZERO_TORQUE_NOT_IN_STUDIES
    for spec in specs:
        why = {"hzd_io": HZD_NOT_IN_STUDIES,
               "zero_torque": ZERO_TORQUE_NOT_IN_STUDIES}.get(spec.kind)
        if why:
            raise SpecError(why, source=spec.source, key="controller.kind")
    study = load_study(resolve(args.study, "controllers"), args.set)
    if requested_steps(args) is not None:
        from dataclasses import replace
        study = replace(study, steps=args.steps)
        from gaitopt.analysis.study_spec import check_push_step
        check_push_step(study, "--steps")
    if args.workers is not None and not 1 <= args.workers <= 1024:
        raise SpecError("--workers must be a whole number in 1..1024", key="--workers")
    if args.workers is not None and args.scheduler:
        raise SpecError("give --workers (a local cluster) or --scheduler (an existing one), "
                        "not both", key="--workers")
    out = io.check_output_location(args.out)
    progress = Progress(args.quiet)
    _note_serial(args)
    gait = load_reference_gait(resolve(args.gait, "problems"), progress)
    n = study.samples * len(specs)
    if study.tuning is None:
        progress(f"robustness: {study.samples} samples x {len(specs)} controllers = {n} walks")
    else:
        progress(f"robustness, a fair comparison: each controller's gains chosen on "
                 f"{study.tuning.training_samples} training samples, then {n} held-out walks")
    bar = _bar(progress, "walking")
    with io.result_folder(out) as tmp:
        s = run_robustness(specs, gait, study, tmp, gait_arg=args.gait, workers=args.workers,
                           scheduler=args.scheduler, settings=simulation_settings(args),
                           progress=bar)
    progress.done()
    warn_reference_contact(gait, simulation_settings(args))   # after: every input was checked
    print(f"{s['samples']} samples x {len(specs)} controllers on {s['workers']} worker(s) "
          f"({s['executor']}): {s['walks_per_second']:.1f} walks/s; results in {out}/")
    for name, st in s["controllers"].items():
        lo, hi = st["fall_rate_ci"]
        med, p90 = (st[k] for k in ("error_median", "error_p90"))
        fmt = (lambda v: "-" if v is None else f"{v:.4f}")
        kinds = ", ".join(f"{k} {v}" for k, v in st["fall_reasons"].items())
        tuned = s.get("tuning", {}).get("tuned", {}).get(name)
        print(f"  {name:12s} fall rate {st['fall_rate']:.3f} [{lo:.3f}, {hi:.3f}]"
              + (f" ({kinds})" if kinds else "")
              + f"  tracking error median {fmt(med)} rad, p90 {fmt(p90)} rad"
              + (f"; gains chosen: {tuned['chosen']}"
                 + (" (on the grid's edge)" if tuned["chosen_on_grid_edge"] else "")
                 if tuned else ""))
    return 0


def _note_serial(args: argparse.Namespace) -> None:
    """Say once (on stderr, unless --quiet) when a study that could use Dask runs serially
    because dask.distributed is not installed."""
    import os
    import sys
    from gaitopt.analysis.study_runner import SCHEDULER_ENV, dask_available
    asked_for_one = args.workers == 1 or args.scheduler or os.environ.get(SCHEDULER_ENV)
    if not args.quiet and not asked_for_one and not dask_available():
        print("gaitopt: note: dask.distributed is not installed, so the study runs serially "
              "in this process (the same rows); for a local cluster: pip install "
              "'gaitopt[dask]'", file=sys.stderr)


def _bar(progress, what: str):
    """A progress callback (done, total) drawing a bar through ``progress``."""
    shown = [-1]

    def update(done: int, total: int) -> None:
        percent = 100 * done // max(total, 1)
        if percent == shown[0] and done < total:
            return                            # at most one line per percent (in logs)
        shown[0] = percent
        width = 30
        filled = int(width * done / max(total, 1))
        progress(f"{what} [{'#' * filled}{'.' * (width - filled)}] {done}/{total}")
    return update


def cmd_results_doc(args: argparse.Namespace) -> int:
    """``gaitopt results-doc DIR --out FILE``: docs/results.md from a reproduce folder's
    summary.json (and a bench file), every number read from them."""
    import json
    from gaitopt.app.results_doc import render
    io.check_output_file(args.out)
    folder = Path(args.folder)
    try:
        io.require_complete(folder, "REPORT.md")        # a finished reproduce folder
    except SpecError:
        raise SpecError("not a complete gaitopt reproduce folder (summary.json with a "
                        "manifest listing REPORT.md); run gaitopt reproduce --out DIR first",
                        source=str(folder)) from None
    summary = json.loads((folder / "summary.json").read_text())
    bench = None
    if args.bench:
        try:
            bench = json.loads(Path(args.bench).read_text())
        except (OSError, ValueError) as exc:
            raise SpecError(f"cannot read it as JSON ({exc}); write one with gaitopt bench "
                            "--out FILE.json", source=args.bench) from None
        if not isinstance(bench, dict) or not isinstance(bench.get("rows"), list):
            raise SpecError("not a gaitopt bench result (no 'rows' list); write one with "
                            "gaitopt bench --out FILE.json", source=args.bench)
    io.write_text(Path(args.out), render(summary, bench, source=str(args.folder)))
    print(f"wrote {args.out}")
    return 0
