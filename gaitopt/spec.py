"""Problem files: TOML in, validated frozen dataclasses out (schema: ``problems/README.md``).

Validation happens once, here; every error names the file, the key and what was
expected.  ``overrides`` ("section.key=value", values in TOML syntax) are applied to
the raw table before validation, so a ``--set`` on the command line is checked like
the file itself.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping

from .dae import InjectionPolicy, IntegratorSettings
from .errors import SpecError
from .gaitfuncs import GaitDesign
from .model import THESIS_INITIAL_POSTURE
from .params import BipedParams

KINDS = ("design", "dynamic", "constraint_functions")


# ----------------------------------------------------------------- raw access
class Table:
    """A TOML table with typed, path-aware accessors that raise :class:`SpecError`."""

    def __init__(self, data: Mapping[str, Any], path: str, allowed: Iterable[str]):
        if not isinstance(data, Mapping):
            raise SpecError("expected a table", key=path)
        self.data, self.path = data, path
        allowed = set(allowed)
        for k in data:
            if k not in allowed:
                raise SpecError(f"unknown key; expected one of {', '.join(sorted(allowed))}",
                                key=self._key(k))

    def _key(self, k: str) -> str:
        return f"{self.path}.{k}" if self.path else k

    def has(self, k: str) -> bool:
        return k in self.data

    def number(self, k: str, default: float | None = None, *, required: bool = False,
               positive: bool = False, minimum: float | None = None,
               maximum: float | None = None) -> float | None:
        if k not in self.data:
            if required:
                raise SpecError("missing; expected a number", key=self._key(k))
            return default
        v = self.data[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise SpecError(f"expected a number, got {type(v).__name__} {v!r}", key=self._key(k))
        v = float(v)
        if not math.isfinite(v):
            raise SpecError(f"{v} is not finite", key=self._key(k))
        if positive and not v > 0:
            raise SpecError(f"{v} is not allowed; must be > 0", key=self._key(k))
        if minimum is not None and v < minimum:
            raise SpecError(f"{v} is not allowed; must be >= {minimum}", key=self._key(k))
        if maximum is not None and v > maximum:
            raise SpecError(f"{v} is not allowed; must be <= {maximum}", key=self._key(k))
        return v

    def integer(self, k: str, default: int, *, minimum: int = 0) -> int:
        if k not in self.data:
            return default
        v = self.data[k]
        if isinstance(v, bool) or not isinstance(v, int):
            raise SpecError(f"expected a whole number, got {v!r}", key=self._key(k))
        if v < minimum:
            raise SpecError(f"{v} is not allowed; must be >= {minimum}", key=self._key(k))
        return v

    def string(self, k: str, default: str | None = None, *, choices: Iterable[str] | None = None,
               required: bool = False) -> str | None:
        if k not in self.data:
            if required:
                raise SpecError("missing; expected a string", key=self._key(k))
            return default
        v = self.data[k]
        if not isinstance(v, str):
            raise SpecError(f"expected a string, got {type(v).__name__} {v!r}", key=self._key(k))
        if choices is not None and v not in choices:
            raise SpecError(f"unknown value '{v}'; expected one of {', '.join(choices)}",
                            key=self._key(k))
        return v

    def boolean(self, k: str, default: bool) -> bool:
        if k not in self.data:
            return default
        v = self.data[k]
        if not isinstance(v, bool):
            raise SpecError(f"expected true or false, got {v!r}", key=self._key(k))
        return v

    def vector(self, k: str, n: int, default: Iterable[float] | None = None) -> tuple[float, ...]:
        if k not in self.data:
            if default is None:
                raise SpecError(f"missing; expected a list of {n} numbers", key=self._key(k))
            return tuple(float(v) for v in default)
        v = self.data[k]
        if not isinstance(v, list) or len(v) != n:
            raise SpecError(f"expected a list of {n} numbers", key=self._key(k))
        out = []
        for i, e in enumerate(v):
            if isinstance(e, bool) or not isinstance(e, (int, float)) or not math.isfinite(e):
                raise SpecError(f"element {i}: expected a finite number, got {e!r}",
                                key=self._key(k))
            out.append(float(e))
        return tuple(out)

    def sub(self, k: str, allowed: Iterable[str]) -> "Table":
        return Table(self.data.get(k, {}), self._key(k), allowed)


# ------------------------------------------------------------------ sections
@dataclass(frozen=True)
class InitialState:
    """Initial state of the step: posture q [rad] and velocities dq [rad/s]."""

    q: tuple[float, ...] = THESIS_INITIAL_POSTURE
    dq: tuple[float, ...] = (0.0,) * 5


@dataclass(frozen=True)
class StartEnergySearch:
    """``start_energy = "auto"``: scan start energies [J] and keep the heel-strike design
    with the smallest repeatability error (the thesis's trial and error, automated)."""

    low: float = 2.0
    high: float = 16.0
    count: int = 15


@dataclass(frozen=True)
class ProblemSpec:
    """A validated problem file.

    Attributes:
        name: problem name (defaults to the file stem).
        kind: ``design`` (constraint-function DAE), ``dynamic`` or ``constraint_functions``
            (periodic-gait NLPs).
        params: biped parameters.
        design: targets and gains of the constraint functions (kinds design and
            constraint_functions).
        initial: initial state (kind design).
        injection: energy-injection policy (kind design).
        start_search: the start-energy scan when ``injection.start_energy = "auto"``.
        integrator: IDAS settings (kind design).
        nlp: the NLP section (kinds dynamic, constraint_functions), validated by
            :mod:`gaitopt.gait_nlp`.
        sweep: the sweep section, if any.
        source: the file it came from.
        raw: the resolved table (echoed into results).
    """

    name: str
    kind: str
    params: BipedParams
    design: GaitDesign | None = None
    initial: InitialState = field(default_factory=InitialState)
    injection: InjectionPolicy = field(default_factory=InjectionPolicy)
    start_search: StartEnergySearch | None = None
    integrator: IntegratorSettings = field(default_factory=IntegratorSettings)
    nlp: Any = None
    sweep: Any = None
    source: str = ""
    raw: Mapping[str, Any] = field(default_factory=dict)


def _wrap(fn, *args, **kwargs):
    """Call a dataclass constructor and re-key its SpecError."""
    try:
        return fn(*args, **kwargs)
    except SpecError:
        raise
    except (TypeError, ValueError) as exc:
        raise SpecError(str(exc)) from None


def parse_problem(data: Mapping[str, Any], source: str = "<problem>") -> ProblemSpec:
    """Validate a problem table (already parsed from TOML)."""
    try:
        top = Table(data, "", ("problem", "params", "design", "initial", "injection",
                               "integrator", "nlp", "sweep"))
        prob = top.sub("problem", ("name", "kind", "description"))
        kind = prob.string("kind", "design", choices=KINDS)
        name = prob.string("name", Path(source).stem)
        params = BipedParams.from_mapping(data.get("params", {"preset": "thesis"}))
        design = None
        if kind in ("design", "constraint_functions") or top.has("design"):
            d = top.sub("design", ("speed", "knee_bias", "alpha", "beta", "lambda", "approach"))
            design = GaitDesign(speed=d.number("speed", required=kind != "dynamic",
                                               default=1.0, positive=True),
                                knee_bias=d.number("knee_bias", 0.1),
                                alpha=d.number("alpha", 13.0), beta=d.number("beta", 52.02),
                                lam=d.number("lambda", -5.99),
                                approach=d.string("approach", "stabilised"))
        ini = top.sub("initial", ("q", "dq"))
        initial = InitialState(q=ini.vector("q", 5, THESIS_INITIAL_POSTURE),
                               dq=ini.vector("dq", 5, (0.0,) * 5))
        inj = top.sub("injection", ("policy", "start_energy", "monitor_threshold",
                                    "monitor_target", "energy", "max_injections",
                                    "start_energy_low", "start_energy_high",
                                    "start_energy_count"))
        search = None
        start_energy = 8.0
        if inj.has("start_energy") and inj.data["start_energy"] == "auto":
            search = StartEnergySearch(
                low=inj.number("start_energy_low", 2.0, positive=True),
                high=inj.number("start_energy_high", 16.0, positive=True),
                count=inj.integer("start_energy_count", 15, minimum=2))
            if not search.high > search.low:
                raise SpecError("must be > start_energy_low", key="injection.start_energy_high")
        else:
            if inj.has("start_energy") and isinstance(inj.data["start_energy"], str):
                raise SpecError(f"expected a number [J] or \"auto\", got "
                                f"{inj.data['start_energy']!r}", key="injection.start_energy")
            start_energy = inj.number("start_energy", 8.0)
        injection = InjectionPolicy(
            policy=inj.string("policy", "restore_monitor"),
            start_energy=start_energy,
            monitor_threshold=inj.number("monitor_threshold", 0.1),
            monitor_target=inj.number("monitor_target", 0.15),
            energy=inj.number("energy", 1.0),
            max_injections=inj.integer("max_injections", 200))
        it = top.sub("integrator", ("abstol", "reltol", "output_step", "max_time", "event_tol",
                                    "impasse_tol", "lift_height", "min_hip_height",
                                    "max_foot_height", "max_energy_input"))
        defaults = IntegratorSettings()
        integrator = IntegratorSettings(
            abstol=it.number("abstol", defaults.abstol), reltol=it.number("reltol", defaults.reltol),
            output_step=it.number("output_step", defaults.output_step),
            max_time=it.number("max_time", defaults.max_time),
            event_tol=it.number("event_tol", defaults.event_tol),
            impasse_tol=it.number("impasse_tol", defaults.impasse_tol),
            lift_height=it.number("lift_height", defaults.lift_height, minimum=0.0),
            min_hip_height=it.number("min_hip_height", defaults.min_hip_height, minimum=0.0),
            max_foot_height=it.number("max_foot_height", defaults.max_foot_height, positive=True),
            max_energy_input=it.number("max_energy_input", defaults.max_energy_input,
                                       positive=True))
        nlp = sweep = None
        if kind in ("dynamic", "constraint_functions") or top.has("nlp"):
            from .nlp_spec import parse_nlp_section
            nlp = parse_nlp_section(data.get("nlp", {}), kind)
        if top.has("sweep"):
            from .nlp_spec import parse_sweep_section
            sweep = parse_sweep_section(data["sweep"])
        return ProblemSpec(name=name, kind=kind, params=params, design=design, initial=initial,
                           injection=injection, start_search=search, integrator=integrator,
                           nlp=nlp, sweep=sweep, source=source, raw=dict(data))
    except SpecError as exc:
        raise exc.with_source(source) from None


def apply_overrides(data: dict, overrides: Iterable[str], source: str) -> dict:
    """Apply ``section.key=value`` overrides (value in TOML syntax) to a raw table."""
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
    for item in overrides:
        if "=" not in item:
            raise SpecError(f"--set expects section.key=value, got {item!r}", source=source)
        key, value = item.split("=", 1)
        key = key.strip()
        try:
            parsed = tomllib.loads(f"v = {value.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            parsed = value.strip()          # a bare word: treat as a string
        parts = key.split(".")
        node = data
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise SpecError(f"--set {key}: '{p}' is not a table", source=source, key=key)
        node[parts[-1]] = parsed
    return data


def read_toml(path: str | Path, what: str = "file") -> dict:
    """A TOML file as a dict; SpecError naming the file if it is missing or not TOML."""
    path = Path(path)
    if not path.is_file():
        raise SpecError(f"no such {what}", source=str(path))
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"not valid TOML: {exc}", source=str(path)) from None
    except UnicodeDecodeError:
        raise SpecError("not a text (UTF-8) TOML file", source=str(path)) from None


def load_problem(path: str | Path, overrides: Iterable[str] = ()) -> ProblemSpec:
    """Read, override and validate a problem file."""
    source = str(path)
    data = apply_overrides(read_toml(path, "problem file"), overrides, source)
    return parse_problem(data, source)
