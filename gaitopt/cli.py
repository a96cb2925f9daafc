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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gaitopt", description=__doc__.splitlines()[0])
    parser.add_argument("--verbose", "-v", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("model", help="print a summary of the biped model")
    p.add_argument("--params", default="thesis",
                   help="thesis | thesis-table-literal | FILE.toml (default: thesis)")
    p.set_defaults(func=cmd_model)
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
