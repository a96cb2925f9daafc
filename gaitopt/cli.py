"""The ``gaitopt`` command: thin wiring over the library API.

User mistakes (bad files, bad keys, bad values) end with one line on stderr and
exit code 2; a solver that fails on a well-formed problem ends with exit code 1.
No traceback is printed for either.
"""
from __future__ import annotations

import argparse
import logging
import sys
import tomllib
from pathlib import Path

import numpy as np

from .errors import SolverError, SpecError
from .params import BipedParams


def load_params(arg: str) -> BipedParams:
    """Parameters from a preset name or a TOML file with a ``[params]`` table (or bare keys)."""
    if arg in ("thesis", "thesis-table-literal"):
        return BipedParams.preset(arg)
    path = Path(arg)
    if not path.is_file():
        raise SpecError(f"not a preset (thesis, thesis-table-literal) and no such file",
                        source=arg)
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"not valid TOML: {exc}", source=arg) from None
    table = data.get("params", data)
    return BipedParams.from_mapping(table, source=arg)


def cmd_model(args: argparse.Namespace) -> int:
    from .model import BipedModel
    params = load_params(args.params)
    model = BipedModel(params)
    s = model.summary()
    print(f"gaitopt five-link biped model ({args.params})")
    print(f"  masses m1..m5      : {', '.join(f'{m:.3f}' for m in params.m)} kg")
    print(f"  total mass         : {s['total_mass_kg']:.3f} kg")
    print(f"  leg length l1 + l2 : {s['leg_length_m']:.3f} m")
    print(f"  initial posture q  : [{', '.join(f'{v:+.4f}' for v in s['q'])}] rad, dq = 0")
    print(f"  energy V = K + P   : {s['energy_J']:.4f} J (all potential)")
    x, y = s["swing_foot_m"]
    print(f"  swing foot (x, y)  : ({x:+.5f}, {y:+.6f}) m")
    print(f"  cond(D)            : {s['mass_matrix_condition_number']:.1f}")
    print(f"  model build time   : {s['build_time_s'] * 1e3:.1f} ms")
    return 0


class Progress:
    """One-line progress on stderr (rewritten in place on a terminal)."""

    def __init__(self, quiet: bool = False):
        self.quiet = quiet
        self.tty = sys.stderr.isatty()

    def __call__(self, message: str) -> None:
        if self.quiet:
            return
        if self.tty:
            sys.stderr.write("\r\033[K" + message[:150])
        else:
            sys.stderr.write(message + "\n")
        sys.stderr.flush()

    def done(self) -> None:
        if self.tty and not self.quiet:
            sys.stderr.write("\n")


def _check_out_dir(out: str) -> Path:
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise SpecError("output path exists and is not a folder", source=out)
    return path


def cmd_design(args: argparse.Namespace) -> int:
    from .spec import load_problem
    from .workflows import run_design
    spec = load_problem(args.file, args.set)
    out = _check_out_dir(args.out)
    progress = Progress(args.quiet)
    gait, summary = run_design(spec, out, progress)
    progress.done()
    print(f"{spec.name}: {gait.status} - {gait.reason}")
    print(f"  step period {summary['step_period']:.4f} s, repeatability error "
          f"{summary['repeatability_error']:.4f} rad, swing knee min "
          f"{summary['swing_knee_min']:.4f} rad")
    print(f"  energy input {summary['energy_input']:.3f} J in {summary['injection_count']} "
          f"injections (start {summary['energy_input_start']:.3f} J), "
          f"wall time {summary['wall_time_s']:.2f} s")
    print(f"  results in {out}/")
    return 0 if gait.completed else 1


def cmd_energy(args: argparse.Namespace) -> int:
    from .spec import load_problem
    from .workflows import run_energy_comparison
    specs = [load_problem(f, args.set) for f in args.files]
    out = _check_out_dir(args.out)
    progress = Progress(args.quiet)
    summary = run_energy_comparison(specs, out, progress)
    progress.done()
    print(f"{'problem':<16} {'Vp [m/s]':>9} {'status':<14} {'T [s]':>7} {'start [J]':>10} "
          f"{'mid-step [J]':>13} {'total [J]':>10}")
    for r in summary["rows"]:
        print(f"{r['problem']:<16} {r['speed']:9.4f} {r['status']:<14} {r['step_period']:7.4f} "
              f"{r['energy_input_start']:10.3f} {r['energy_input_mid_step']:13.3f} "
              f"{r['energy_input']:10.3f}")
    print(f"energy input grows with speed: {summary['energy_input_grows_with_speed']}")
    print(f"results in {out}/")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gaitopt", description=__doc__.splitlines()[0])
    parser.add_argument("--verbose", "-v", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("model", help="print a summary of the biped model")
    p.add_argument("--params", default="thesis",
                   help="thesis | thesis-table-literal | FILE.toml (default: thesis)")
    p.set_defaults(func=cmd_model)

    def common(p, files=False):
        if files:
            p.add_argument("files", nargs="+", metavar="FILE", help="problem files (TOML)")
        else:
            p.add_argument("file", metavar="FILE", help="problem file (TOML)")
        p.add_argument("--out", required=True, metavar="DIR", help="result folder")
        p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help="override one value, e.g. design.speed=1.2 (repeatable)")
        p.add_argument("--quiet", "-q", action="store_true", help="no progress output")

    p = sub.add_parser("design", help="design one step from the constraint functions (IDAS)")
    common(p)
    p.set_defaults(func=cmd_design)
    p = sub.add_parser("energy", help="compare energy profiles of several designed gaits")
    common(p, files=True)
    p.set_defaults(func=cmd_energy)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    np.set_printoptions(precision=5, suppress=True)
    try:
        return int(args.func(args) or 0)
    except SpecError as exc:
        print(f"gaitopt: error: {exc}", file=sys.stderr)
        return 2
    except SolverError as exc:
        print(f"gaitopt: solver failed: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("gaitopt: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
