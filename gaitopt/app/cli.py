"""gaitopt: dynamic modelling, gait design and robust control of planar bipedal walkers.

The ``gaitopt`` command's parser; the commands themselves are in
:mod:`gaitopt.app.commands` and :mod:`gaitopt.app.analysis_commands`, each a thin layer over
the library API.

User mistakes (bad files, bad keys, bad values) end with one line on stderr and
exit code 2; a solver that fails on a well-formed problem ends with exit code 1.
No traceback is printed for either.
"""
from __future__ import annotations

import argparse
import logging
import sys

import numpy as np

from gaitopt.app import analysis_commands as ac
from gaitopt.app import commands as c
from gaitopt.app import examples
from gaitopt.core.errors import SolverError, SpecError, interrupted, interrupts_recorded
from gaitopt.core.tables import allowing_large


#: What each command writes and an example that runs as typed (shown in its --help).
COMMAND_HELP = {
    "limit-cycle": ("summary.json (fixed point, multipliers, other cycles), cycle.npz, "
                    "gait.npz (a walker without knee locks: the reference of simulate's and "
                    "stability's zero-torque law), figures",
                    "gaitopt limit-cycle compass-gait --out C"),
    "chain-gait": ("gait.npz, summary.json, figures", "gaitopt chain-gait compass-gait-powered --out G"),
    "model": ("nothing: it prints the summary", "gaitopt model --params compass-gait"),
    "design": ("gait.npz, summary.json, figures", "gaitopt design thesis-case4 --out D"),
    "energy": ("summary.json and the energy profiles of every file",
               "gaitopt energy thesis-case1 thesis-case4 --out E"),
    "optimize": ("gait.npz, summary.json, figures", "gaitopt optimize walk-0.4m --out W"),
    "sweep": ("one gait per value, summary.json, figures", "gaitopt sweep sweep-speeds --out S"),
    "simulate": ("sim.npz, summary.json (steps, falls, tracking, stance contact), figures",
                 "gaitopt simulate ctc --gait walk-control --uncertainty 40 --out R"),
    "stability": ("summary.json (fixed point, Floquet multipliers, the Jacobian's check)",
                  "gaitopt stability smc --gait walk-control --out F"),
    "compare": ("compare.csv, summary.json, one folder per run",
                "gaitopt compare ctc smc --gait walk-control --cases none,40 --out C"),
    "robustness": ("samples.csv, summary.json, figures, the worst walks as replay files",
                   "gaitopt robustness ctc smc --gait walk-control --study study-thesis "
                   "--set robustness.samples=50 --out M"),
    "export": ("the control law as C source and header", "gaitopt export ctc --out X"),
    "reproduce": ("the report (index.html, REPORT.md), summary.json, every section's files",
                  "gaitopt reproduce --quick --out results"),
    "bench": ("a table on stdout (and JSON with --out)", "gaitopt bench --out bench.json"),
    "results-doc": ("one Markdown file of tables, every number from the run's files",
                    "gaitopt results-doc results --bench bench.json --out docs/results.md"),
    "examples": ("nothing, or copies with --copy", "gaitopt examples --copy my-files"),
}
#: A --set example that applies to each problem command.
SET_EXAMPLE = {"design": "design.speed=1.2", "energy": "design.speed=1.2",
               "optimize": "nlp.intervals=30", "sweep": "nlp.intervals=30",
               "limit-cycle": "passive.period=1.2", "chain-gait": "nlp.intervals=30"}


def _add(sub, name: str, help: str) -> argparse.ArgumentParser:
    """A command's parser: ``help`` in the command list, and in its own --help that line
    as a description, what it writes and an example (:data:`COMMAND_HELP`)."""
    writes, example = COMMAND_HELP[name]
    return sub.add_parser(name, help=help, description=f"{help[0].upper()}{help[1:]}.",
                          epilog=f"Writes: {writes}.\nExample: {example}",
                          formatter_class=argparse.RawDescriptionHelpFormatter)


def _problem_args(p, files=False, command=""):
    if files:
        p.add_argument("files", nargs="+", metavar="FILE",
                       help="problem files (TOML) or built-in names (gaitopt examples lists "
                            "them)")
    else:
        p.add_argument("file", metavar="FILE",
                       help="problem file (TOML) or built-in name (gaitopt examples lists them)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="result folder (written whole or not at all)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help=f"override one value of the file, e.g. "
                        f"{SET_EXAMPLE.get(command, 'nlp.intervals=30')} (repeatable)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress output")


def _walk_args(p):
    p.add_argument("--gait", required=True, metavar="GAIT",
                   help="the reference: a problem file (.toml) or built-in name (e.g. "
                        "walk-control), a gait.npz or a result folder")
    p.add_argument("--steps", type=int, default=None, help="steps to walk (default 10)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="result folder (written whole or not at all)")
    p.add_argument("--pinned-stance", action="store_true",
                   help="the thesis's assumption: the stance foot never lifts or slides (its "
                        "lifts and slips are recorded in summary.json, not falls)")
    p.add_argument("--friction", type=float, default=None, metavar="MU",
                   help="the ground's friction coefficient for the stance foot and the heel "
                        "strikes (default 0.8)")
    p.add_argument("--continuous", action="store_true",
                   help="recompute the torque at every integrator stage (no hold over T_f)")
    p.add_argument("--exclude", type=float, default=None, metavar="S",
                   help="seconds after each heel strike left out of the mean error")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress output")


def _gait_commands(sub) -> None:
    p = _add(sub, "limit-cycle", help="the passive limit cycle of a walker on a slope "
                       "(kind = \"passive\" problems) and its Floquet multipliers")
    _problem_args(p, command="limit-cycle")
    p.set_defaults(func=ac.cmd_limit_cycle)
    p = _add(sub, "chain-gait", help="the periodic gait NLP of any planar chain biped "
                       "from a model file (kind = \"chain_gait\" problems)")
    _problem_args(p, command="chain-gait")
    p.set_defaults(func=ac.cmd_chain_gait)
    p = _add(sub, "model", help="print a summary of the biped model")
    p.add_argument("--params", default="thesis",
                   help="thesis | thesis-table-literal | rabbit | rabbit-wgk2003 | a model "
                        "file or its name in problems/robots (compass-gait, simplest-walker, "
                        "kneed-walker) | FILE.toml with [params] (default: thesis)")
    p.set_defaults(func=c.cmd_model)
    for name, func, files, what in (
            ("design", c.cmd_design, False, "design one step from the constraint functions (IDAS)"),
            ("energy", c.cmd_energy, True, "compare energy profiles of several designed gaits"),
            ("optimize", ac.cmd_optimize, False, "solve a periodic-gait NLP (collocation + Ipopt)"),
            ("sweep", c.cmd_sweep, False, "solve a sweep of periodic gaits with warm starts")):
        p = _add(sub, name, help=what)
        _problem_args(p, files, name)
        p.set_defaults(func=func)


_CONTROLLER_HELP = ("a controller file (TOML) or built-in name (ctc, smc, smc-robust, hzd-io, "
                    "passive; "
                    "gaitopt examples lists them)")


def _control_commands(sub) -> None:
    p = _add(sub, "simulate", help="walk N steps under a controller")
    p.add_argument("controller", metavar="CONTROLLER.toml", help=_CONTROLLER_HELP)
    p.add_argument("--uncertainty", default=None, help="none | 40 | 200 (default: the file's)")
    p.add_argument("--gif", action="store_true", help="also write an animated walk.gif")
    _walk_args(p)
    p.set_defaults(func=c.cmd_simulate)
    p = _add(sub, "stability", help="fixed point of the step map and Floquet multipliers")
    p.add_argument("controller", metavar="CONTROLLER.toml", help=_CONTROLLER_HELP)
    p.add_argument("--uncertainty", default=None, help="none | 40 | 200 (default: the file's)")
    _walk_args(p)
    p.set_defaults(func=c.cmd_stability)
    p = _add(sub, "compare", help="controllers x uncertainty cases, with the thesis's table")
    p.add_argument("controllers", nargs="+", metavar="CONTROLLER.toml", help=_CONTROLLER_HELP)
    p.add_argument("--cases", default="none,40,200",
                   help="comma-separated uncertainty cases (default: none,40,200)")
    _walk_args(p)
    p.set_defaults(func=c.cmd_compare)
    p = _add(sub, "robustness", help="Monte Carlo study: fall rates and tracking "
                       "statistics over a study's samples (Dask)")
    p.add_argument("controllers", nargs="+", metavar="CONTROLLER.toml", help=_CONTROLLER_HELP)
    p.add_argument("--study", required=True, metavar="STUDY.toml",
                   help="a robustness study file or built-in name (study-thesis, study-push, "
                        "study-fair)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a study value, e.g. robustness.samples=100 (repeatable)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes of a local Dask cluster (default: one per core; "
                        "1: serial, no Dask)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="an existing Dask scheduler, e.g. tcp://host:8786 (default: "
                        "$GAITOPT_DASK_SCHEDULER, else a local cluster)")
    _walk_args(p)
    p.set_defaults(func=ac.cmd_robustness)
    p = _add(sub, "export", help="write the control law as standalone C + header")
    p.add_argument("controller", metavar="CONTROLLER.toml", help=_CONTROLLER_HELP)
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the C files")
    p.set_defaults(func=c.cmd_export)


def _report_commands(sub) -> None:
    p = _add(sub, "reproduce", help="thesis chapter 5 in one command, as a report")
    p.add_argument("--out", default="results", metavar="DIR", help="default: results/")
    p.add_argument("--quick", action="store_true", help="coarse meshes, fewer steps (CI)")
    p.add_argument("--only", default=None, metavar="SECTION[,SECTION]",
                   help="run only these report sections: design, constant-energy, sweep, "
                        "periodic, control, smc-vs-ctc, stability, robustness, hzd, passive, domains, walk")
    p.add_argument("--quiet", "-q", action="store_true")
    p.set_defaults(func=c.cmd_reproduce)
    p = _add(sub, "bench", help="time the hot paths beside reference implementations")
    p.add_argument("--out", default=None, metavar="FILE.json")
    p.add_argument("--quiet", "-q", action="store_true")
    p.set_defaults(func=c.cmd_bench)
    p = _add(sub, "results-doc", help="docs/results.md from a reproduce folder (and a bench "
                                      "file)")
    p.add_argument("folder", metavar="DIR", help="a gaitopt reproduce result folder")
    p.add_argument("--bench", default=None, metavar="FILE.json",
                   help="a gaitopt bench --out file: adds the speed table")
    p.add_argument("--out", default="docs/results.md", metavar="FILE",
                   help="default: docs/results.md")
    p.set_defaults(func=ac.cmd_results_doc)
    p = _add(sub, "examples", help="list the built-in problem and controller files")
    p.add_argument("--copy", default=None, metavar="DIR",
                   help="copy them (with their schema READMEs) into DIR for editing")
    p.set_defaults(func=examples.cmd_examples)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gaitopt", description=__doc__.splitlines()[0],
        epilog="gaitopt COMMAND --help says what a command does, what it writes and one "
               "example; gaitopt examples lists the built-in files.")
    parser.add_argument("--verbose", "-v", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True)
    _gait_commands(sub)
    _control_commands(sub)
    _report_commands(sub)
    for name, sp in sub.choices.items():
        if name not in ("model", "examples"):
            sp.add_argument("--allow-large", action="store_true",
                            help="accept values past the resource limits (mesh intervals, "
                                 "sweep counts, steps, control periods)")
    parser.commands = list(sub.choices)          # for "did you mean" (main)
    return parser


def _unknown_command(parser: argparse.ArgumentParser, argv: list[str]) -> str | None:
    """The error for a first word that is not a command (with the closest commands), or
    None."""
    import difflib
    commands = parser.commands
    words = [w for w in argv if not w.startswith("-")]
    if not words or words[0] in commands:
        return None
    close = difflib.get_close_matches(words[0], commands, n=3, cutoff=0.6)
    hint = (f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else
            f"; the commands are {', '.join(commands)}")
    return f"unknown command {words[0]!r}{hint} (gaitopt --help lists what each does)"


def main(argv: list[str] | None = None) -> int:
    try:
        return _main(argv)
    except KeyboardInterrupt:                  # while the parser is built or parses
        print("gaitopt: interrupted", file=sys.stderr)
        return 130


def _main(argv: list[str] | None) -> int:
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    unknown = _unknown_command(parser, argv)
    if unknown:
        print(f"gaitopt: error: {unknown}", file=sys.stderr)
        return 2
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    np.set_printoptions(precision=5, suppress=True)
    try:
        with allowing_large(getattr(args, "allow_large", False)), interrupts_recorded():
            return int(args.func(args) or 0)
    except SpecError as exc:
        print(f"gaitopt: error: {exc}", file=sys.stderr)
        return 2
    except SolverError as exc:
        if interrupted(exc):
            print("gaitopt: interrupted", file=sys.stderr)
            return 130
        print(f"gaitopt: solver failed: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("gaitopt: interrupted", file=sys.stderr)
        return 130
    except RuntimeError as exc:
        if not interrupted(exc):        # CasADi's form of a Ctrl-C inside a numerical call
            raise
        print("gaitopt: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:              # a full disk, a vanished folder: nothing was kept
        print(f"gaitopt: error: cannot complete the run ({exc}); nothing was written",
              file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
