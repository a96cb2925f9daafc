"""``gaitopt reproduce``: thesis chapter 5 in one command, as a report.

One function per report section, in order (:data:`STAGES`), sharing a
:class:`~.context.ReproduceContext`: the four designed gaits (§5.2) and their energy
comparison; the constant-energy NLP at the fast speed; a speed sweep of periodic gaits;
the benchmark and control-reference periodic gaits; both controllers x the three
uncertainty cases on the thesis-style and on the periodic reference (§5.3); whether sliding
mode is more robust than computed torque; the closed loops' orbital stability; robustness as statistics (Monte Carlo); hybrid zero dynamics (RABBIT, no ankle
torque); passive walkers; gaits of several domains (running, double support); an animated
walk.  Any subset runs alone (``--only``): a stage that needs another's result computes
just that result.  Every stage's failure is recorded in the report, never raised.
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Callable, Iterable

from gaitopt.app import io
from gaitopt.app.report import Report
from gaitopt.app.reproduce.constant_energy import constant_energy_stage
from gaitopt.app.reproduce.context import ReproduceContext, repo_dir
from gaitopt.app.reproduce.control import control_stage, walk_stage
from gaitopt.app.reproduce.design import design_stage
from gaitopt.app.reproduce.domains import domains_stage
from gaitopt.app.reproduce.periodic import periodic_stage, sweep_stage
from gaitopt.app.reproduce.hzd import hzd_stage
from gaitopt.app.reproduce.passive import passive_stage
from gaitopt.app.reproduce.robustness import robustness_stage
from gaitopt.app.reproduce.smc_vs_ctc import smc_vs_ctc_stage
from gaitopt.app.reproduce.stability import stability_stage
from gaitopt.core.errors import SpecError

#: The report's sections in order: (name for --only, progress message, stage).
STAGES: tuple[tuple[str, str, Callable[[ReproduceContext], None]], ...] = (
    ("design", "designing the four thesis gaits (IDAS) and comparing energy", design_stage),
    ("constant-energy", "constant-energy NLP at the fast speed", constant_energy_stage),
    ("sweep", "speed sweep of periodic gaits", sweep_stage),
    ("periodic", "periodic gaits through impact (walk-0.4m, walk-control)", periodic_stage),
    ("control", "controllers x uncertainty cases", control_stage),
    ("smc-vs-ctc", "is sliding mode more robust than computed torque?", smc_vs_ctc_stage),
    ("stability", "orbital stability: fixed points and Floquet multipliers", stability_stage),
    ("robustness", "Monte Carlo robustness studies (fall rates, paired)", robustness_stage),
    ("hzd", "hybrid zero dynamics: RABBIT and the thesis robot without ankle torque",
     hzd_stage),
    ("passive", "passive limit cycles: compass gait, simplest walker, kneed walker", passive_stage),
    ("domains", "gaits of several domains: running, double support", domains_stage),
    ("walk", "animating the controlled walk", walk_stage),
)
SECTIONS = tuple(name for name, _, _ in STAGES)

__all__ = ["run_reproduce", "STAGES", "SECTIONS", "ReproduceContext", "repo_dir",
           "select_stages"]


def select_stages(only: Iterable[str] | None) -> list[str]:
    """The sections to run, in report order; SpecError naming ``--only`` for unknown ones."""
    if only is None:
        return list(SECTIONS)
    wanted = [s.strip() for s in only if s.strip()]
    unknown = [s for s in wanted if s not in SECTIONS]
    if unknown or not wanted:
        raise SpecError(f"unknown section {', '.join(unknown) or '(none given)'}; expected a "
                        f"comma-separated list of {', '.join(SECTIONS)}", key="--only")
    return [s for s in SECTIONS if s in wanted]


def run_reproduce(out: Path, quick: bool = False,
                  progress: Callable[[str], None] | None = None,
                  only: Iterable[str] | None = None) -> dict:
    """Run the report's sections (all, or ``only`` those named) into ``out``; returns the
    summary written to ``summary.json``."""
    names = select_stages(only)
    t_start = time.perf_counter()
    rep = Report("gaitopt reproduces thesis chapter 5" + (" (quick run)" if quick else ""))
    rep.para("Every number below was computed by this run of gaitopt "
             f"({'coarse meshes, fewer steps' if quick else 'full resolution'}). "
             "Where gaitopt and the thesis differ, the verdict says why.")
    summary: dict = {"quick": quick}
    if only is not None:
        summary["sections"] = names
    ctx = ReproduceContext(out=Path(out), quick=quick, report=rep, summary=summary,
                           say=progress or (lambda m: None))
    chosen = [(name, msg, stage) for name, msg, stage in STAGES if name in names]
    times: dict[str, float] = {}
    for k, (name, msg, stage) in enumerate(chosen):
        ctx.say(f"[{k + 1}/{len(chosen)}] {msg}")
        t0 = time.perf_counter()
        stage(ctx)
        times[name] = time.perf_counter() - t0
    summary["wall_time_s"] = time.perf_counter() - t_start
    summary["stage_times_s"] = times
    slowest = sorted(times, key=times.get, reverse=True)[:3]
    rep.para(f"Total wall time {summary['wall_time_s']:.1f} s; the longest sections: "
             + ", ".join(f"{n} {times[n]:.0f} s" for n in slowest) + ".")
    io.write_text(ctx.out / "REPORT.md", rep.markdown())
    io.write_text(ctx.out / "index.html", rep.html())
    io.write_json(ctx.out / "summary.json", summary)
    return summary
