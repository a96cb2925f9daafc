"""Problem files: TOML in, validated frozen dataclasses out (schema: ``problems/README.md``).

Validation happens once, here; every error names the file, the key and what was
expected.  ``overrides`` ("section.key=value", values in TOML syntax) are applied to
the raw table before validation, so a ``--set`` on the command line is checked like
the file itself.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Iterable, Mapping

from gaitopt.design.settings import InjectionPolicy, IntegratorSettings
from gaitopt.app import io
from gaitopt.core.errors import SpecError
from gaitopt.core.tables import Table, apply_overrides, blame_overrides, read_toml
from gaitopt.design.constraint_functions import GaitDesign
from gaitopt.design.start_energy import REFINE_ROUNDS
from gaitopt.model.biped import THESIS_INITIAL_POSTURE
from gaitopt.model.params import BipedParams
from gaitopt.nlp.spec import NLPSpec, parse_nlp_section, parse_sweep_section

KINDS = ("design", "dynamic", "hzd", "constraint_functions")


# ------------------------------------------------------------------ sections
@dataclass(frozen=True)
class InitialState:
    """Initial state of the step: posture q [rad] and velocities dq [rad/s]."""

    q: tuple[float, ...] = THESIS_INITIAL_POSTURE
    dq: tuple[float, ...] = (0.0,) * 5


@dataclass(frozen=True)
class StartEnergySearch:
    """``start_energy = "auto"``: scan ``count`` start energies in [``low``, ``high``] [J],
    refine for up to ``rounds`` rounds around the best, and keep the heel-strike design
    the goal prefers (the thesis's trial and error, automated; see
    :func:`gaitopt.design.start_energy.design_gait`)."""

    low: float = 2.0
    high: float = 16.0
    count: int = 15
    rounds: int = REFINE_ROUNDS     # refinement rounds after the scan (two designs each)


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
            :mod:`gaitopt.nlp.spec`.
        sweep: the sweep section, if any.
        source: the file it came from.
        slope: the ground's slope [rad], positive downhill (``[terrain] slope``; NLP kinds).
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
    slope: float = 0.0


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
        p = data.get("problem")
        if isinstance(p, Mapping) and p.get("kind") == "chain_gait":
            raise SpecError("a gait of a chain biped from a model file: run it with "
                            "`gaitopt chain-gait FILE --out DIR`", key="problem.kind")
        if isinstance(p, Mapping) and p.get("kind") == "cycle":
            raise SpecError("a gait of several domains (kind = \"cycle\"): solve it with "
                            "`gaitopt optimize FILE --out DIR` or `gaitopt sweep FILE --out "
                            "DIR`; the closed loop does not walk domains yet",
                            key="problem.kind")
        if isinstance(p, Mapping) and p.get("kind") == "passive":
            raise SpecError("a passive-walking problem: run it with `gaitopt limit-cycle "
                            "FILE --out DIR`", key="problem.kind")
        top = Table(data, "", ("problem", "params", "robot", "design", "initial",
                               "injection", "integrator", "nlp", "sweep", "terrain"))
        prob = top.sub("problem", ("name", "kind", "description"))
        prob.string("description", "")              # checked, though only people read it
        kind = prob.string("kind", "design", choices=KINDS)
        name = prob.string("name", Path(source).stem)
        params, ankle_motor = _robot_params(top, data, source)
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
        injection, search = _parse_injection(top)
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
        if kind in ("dynamic", "hzd", "constraint_functions") or top.has("nlp"):
            nlp = _with_guess_problem(parse_nlp_section(data.get("nlp", {}), kind), source)
        if top.has("sweep"):
            sweep = parse_sweep_section(data["sweep"])
        slope, nlp = _parse_terrain(top, kind, nlp)
        if nlp is not None and not ankle_motor and nlp.ankle_torque:
            if "ankle_torque" in data.get("nlp", {}):
                raise SpecError("the robot's model file has no ankle motor: set "
                                "nlp.ankle_torque = false or use a model file with one",
                                key="nlp.ankle_torque")
            nlp = replace(nlp, ankle_torque=False)
        return ProblemSpec(name=name, kind=kind, params=params, design=design, initial=initial,
                           injection=injection, start_search=search, integrator=integrator,
                           nlp=nlp, sweep=sweep, source=source, raw=dict(data), slope=slope)
    except SpecError as exc:
        raise exc.with_source(source) from None


def _robot_params(top: Table, data: Mapping[str, Any], source: str
                  ) -> tuple[BipedParams, bool]:
    """The five-link robot of a problem file and whether it has an ankle motor: ``[params]``
    (a preset or numbers, the thesis's by default) or ``[robot] file``, a model file
    (``problems/robots/``, relative to the problem file) of a five-link robot."""
    if not top.has("robot"):
        return BipedParams.from_mapping(data.get("params", {"preset": "thesis"})), True
    if top.has("params"):
        raise SpecError("give the robot once: [params] or [robot] file, not both",
                        key="robot.file")
    from gaitopt.model.chain_spec import load_chain
    from gaitopt.model.robot import five_link_params
    name = top.sub("robot", ("file",)).string("file", required=True)
    path = Path(source).parent / name
    if not path.is_file():
        raise SpecError(f"no such model file {path}", key="robot.file")
    chain = load_chain(path)
    params = five_link_params(chain)
    if params is None:
        raise SpecError(f"{path} is not a five-link robot (legs of two links, a torso, no "
                        "point masses or knee locks): its periodic gait is a chain_gait "
                        "problem (gaitopt chain-gait)", key="robot.file")
    motors = chain.actuated or (True,) * 5
    if not all(motors[1:]):
        raise SpecError(f"{path}: the five-link robot's gaits need motors at both knees and "
                        "hips (the ankle may have none)", key="robot.file")
    return params, bool(motors[0])


def _parse_terrain(top: Table, kind: str, nlp):
    """``[terrain]``: the slope [rad] and the stairs' height [m] (NLP kinds; the height
    goes into the NLP's spec)."""
    terrain = top.sub("terrain", ("slope", "step_height"))
    slope = terrain.number("slope", 0.0, minimum=-0.3, maximum=0.3)
    height = terrain.number("step_height", 0.0, minimum=-0.2, maximum=0.2)
    for key, value in (("slope", slope), ("step_height", height)):
        if value and kind == "design":
            raise SpecError("the constraint-function design (ch. 3) is for level ground; "
                            "slopes and stairs need an NLP kind (dynamic, hzd)",
                            key=f"terrain.{key}")
    if height and nlp is not None:
        if kind == "constraint_functions":
            raise SpecError("the constraint-function NLP is for level ground",
                            key="terrain.step_height")
        nlp = replace(nlp, step_height=height)
    return slope, nlp


def _parse_injection(top: Table) -> tuple[InjectionPolicy, StartEnergySearch | None]:
    """The ``[injection]`` table: the policy and, for ``start_energy = "auto"``, the search."""
    inj = top.sub("injection", ("policy", "start_energy", "monitor_threshold",
                                "monitor_target", "energy", "max_injections",
                                "lookahead_max_energy", "lookahead_count",
                                "lookahead_max_shots", "lookahead_horizon",
                                "start_energy_low", "start_energy_high",
                                "start_energy_count", "start_energy_rounds"))
    search = None
    d = InjectionPolicy()                  # the defaults live in the dataclass, once
    start_energy = d.start_energy
    if inj.has("start_energy") and inj.data["start_energy"] == "auto":
        e = StartEnergySearch()
        search = StartEnergySearch(
            low=inj.number("start_energy_low", e.low, positive=True),
            high=inj.number("start_energy_high", e.high, positive=True),
            count=inj.integer("start_energy_count", e.count, minimum=2),
            rounds=inj.integer("start_energy_rounds", e.rounds, minimum=0))
        if not search.high > search.low:
            raise SpecError("must be > start_energy_low", key="injection.start_energy_high")
    else:
        if inj.has("start_energy") and isinstance(inj.data["start_energy"], str):
            raise SpecError(f"expected a number [J] or \"auto\", got "
                            f"{inj.data['start_energy']!r}", key="injection.start_energy")
        start_energy = inj.number("start_energy", d.start_energy)
    injection = InjectionPolicy(
        policy=inj.string("policy", d.policy),
        start_energy=start_energy,
        monitor_threshold=inj.number("monitor_threshold", d.monitor_threshold),
        monitor_target=inj.number("monitor_target", d.monitor_target),
        energy=inj.number("energy", d.energy),
        max_injections=inj.integer("max_injections", d.max_injections),
        lookahead_max_energy=inj.number("lookahead_max_energy", d.lookahead_max_energy),
        lookahead_count=inj.integer("lookahead_count", d.lookahead_count, minimum=2),
        lookahead_max_shots=inj.integer("lookahead_max_shots", d.lookahead_max_shots,
                                        minimum=1),
        lookahead_horizon=inj.number("lookahead_horizon", d.lookahead_horizon, positive=True))
    return injection, search


def _with_guess_problem(nlp: NLPSpec, source: str) -> NLPSpec:
    """Read and validate the design problem a ``source = "design"`` guess names (a relative
    path is looked up beside the problem file first, then in the current folder)."""
    g = nlp.guess
    if g.source == "file" and Path(g.file).is_dir():
        try:
            io.require_complete(Path(g.file), "gait.npz")
        except SpecError as exc:
            raise SpecError(f"initial-guess gait: {exc}", key="nlp.initial_guess.file") from None
    if g.source != "design":
        return nlp
    beside = Path(source).parent / g.problem
    path = str(beside) if not Path(g.problem).is_absolute() and beside.is_file() else g.problem
    try:
        dspec = load_problem(path)
    except SpecError as exc:
        raise SpecError(f"initial-guess problem: {exc}", key="nlp.initial_guess.problem") from None
    if dspec.kind != "design":
        raise SpecError(f"{g.problem} is a '{dspec.kind}' problem; a designed guess needs a "
                        "'design' problem", key="nlp.initial_guess.problem")
    return replace(nlp, guess=replace(g, design_problem=dspec))


def load_problem(path: str | Path, overrides: Iterable[str] = ()) -> ProblemSpec:
    """Read, override and validate a problem file."""
    source = str(path)
    data = apply_overrides(read_toml(path, "problem file"), overrides, source)
    with blame_overrides(overrides, source):
        return parse_problem(data, source)
