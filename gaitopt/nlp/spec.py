"""The ``[nlp]`` and ``[sweep]`` sections of a problem file (schema: ``problems/README.md``)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from gaitopt.nlp.collocation import SCHEMES
from gaitopt.core.errors import SpecError
from gaitopt.core.tables import Table, check_large

OBJECTIVES = ("torque_squared", "positive_work", "cost_of_transport", "energy_rate_squared",
              "positive_energy")
GUESSES = ("interpolate", "design", "file")


@dataclass(frozen=True)
class InitialGuessSpec:
    """Where the NLP's first iterate comes from.

    Attributes:
        source: ``interpolate`` (built-in: a posture and its relabelled mirror, linear in
            time), ``design`` (a designed gait of the problem file ``problem``) or ``file``
            (a saved ``gait.npz`` or result folder ``file``).
        problem: problem file for ``design``.
        file: gait file for ``file``.
        period: guess of the step period for ``interpolate`` [s].
        design_problem: the validated problem of ``problem`` (resolved when the problem
            file is read, so a bad guess problem is reported before any work starts).
        allow_other_params: accept a ``file`` gait made with other model parameters.
    """

    source: str = "interpolate"
    problem: str | None = None
    file: str | None = None
    period: float = 0.5
    design_problem: Any = None
    allow_other_params: bool = False


@dataclass(frozen=True)
class IpoptSpec:
    max_iter: int = 1000
    tol: float = 1e-8
    constr_viol_tol: float = 1e-9
    acceptable_tol: float = 1e-6
    acceptable_constr_viol_tol: float = 1e-2
    linear_solver: str = "mumps"
    compile: str = "fast"   # "off" | "fast" (point functions at -O2) | "optimized" (NLP at -O1)
    mu_strategy: str = "adaptive"   # Ipopt's barrier update: "adaptive" | "monotone"
    jacobian_regularization: bool = False   # Ipopt's perturb_always_cd
    derivatives: str = "pointwise"  # "pointwise" (gaitopt.nlp.pointwise) | "automatic" (CasADi)


@dataclass(frozen=True)
class NLPSpec:
    """Periodic-gait NLP settings (SI units).

    Attributes:
        intervals: mesh intervals N (>= 2).
        scheme: ``hermite_simpson`` | ``trapezoidal`` | ``legendre`` | ``radau``.
        degree: collocation degree for legendre / radau.
        step_length: swing-foot x at heel strike [m], or None.
        speed: average speed step_length / T [m/s], or None (at least one of the two, or
            the constraint_functions kind, which takes Vp from [design]).
        period_min, period_max: bounds on the step period T [s].
        torque_max: |tau_j| bound [N m].
        joint_speed_max: |dq_j| bound [rad/s].
        knee_min: lower bound of both knee angles q1, q4 [rad] (0: no hyperextension).
        ankle_torque: false removes the ankle torque (an underactuated walker).
        bezier_degree: M of the HZD kind's Bezier virtual constraints.
        friction: friction coefficient μ for the stance foot and the impact impulse.
        friction_margin: the cone is imposed at the mesh points as |F_x| <= (1 - margin) μ F_y,
            so that it also holds between them (verified against μ on the fine grid).
        normal_force_min: least stance-foot normal force at the mesh points, as a fraction of
            the body weight (a margin against lifting off between them).
        impulse_min: least normal impulse at heel strike [N s].
        step_height: stairs (``[terrain] step_height``): the heel strike is this high [m]
            (negative: down); the stairs' edges lie halfway between the feet, the swing foot
            passes them at a quarter and three quarters of the step, and the clearance
            profile sits on the stair under it (:func:`gaitopt.nlp.constraints.stair_ground`).
        clearance: swing-foot height at mid-step of the minimum clearance profile
            4 c s (1 - s), s = t / T [m].
        foot_above_ground: keep the swing foot above that profile (false: the compass
            gait's convention, its straight swing leg passing through the ground).
        erect_torso: impose θ3 = 0 (S1) along the step.
        torso_tilt_max: impose |θ3| <= this along the step [rad] (an erect torso within a band).
        knee_bias: impose q1 = σ (S3) along the step [rad], or None.
        periodic_velocity: impose dq(0) = relabel(impact(q(T), dq(T))) (else positions only).
        impact_constraints: impose a physical heel strike (normal impulse, friction cone,
            old stance foot lifting off); always verified and reported.
        ground_constraints: impose a unilateral stance-foot reaction inside the friction
            cone; always verified and reported.
        start_from_rest: (constraint_functions) start at dq = 0 as the thesis does, with S2
            following its stabilised form S2(t) = -Vp e^{λt}; the energy input then counts
            everything put in during the step.
        regularize_first: for objectives other than torque_squared alone, first solve the
            well-posed torque-squared problem and continue from its solution (primal and
            dual) to the requested weights (the same compiled NLP: weights are parameters).
        verify_residual: the verification accepts a dynamics residual between mesh points
            up to this fraction of ``torque_max``.
        objective: weights of the named objective terms.
        guess: the initial guess.
        ipopt: solver settings.
    """

    intervals: int = 40
    scheme: str = "hermite_simpson"
    degree: int = 3
    step_length: float | None = None
    speed: float | None = None
    period_min: float = 0.2
    period_max: float = 1.2
    torque_max: float = 100.0
    joint_speed_max: float = 10.0
    knee_min: float = 0.0
    ankle_torque: bool = True
    bezier_degree: int = 5
    friction: float = 0.8
    friction_margin: float = 0.2
    normal_force_min: float = 0.0
    impulse_min: float = 1e-3
    clearance: float = 0.0
    foot_above_ground: bool = True
    step_height: float = 0.0
    erect_torso: bool = False
    torso_tilt_max: float | None = None
    knee_bias: float | None = None
    periodic_velocity: bool = True
    verify_residual: float = 0.05
    impact_constraints: bool = True
    ground_constraints: bool = True
    start_from_rest: bool = False
    regularize_first: bool = True
    objective: dict = field(default_factory=lambda: {"torque_squared": 1.0})
    guess: InitialGuessSpec = field(default_factory=InitialGuessSpec)
    ipopt: IpoptSpec = field(default_factory=IpoptSpec)


@dataclass(frozen=True)
class SweepSpec:
    """A sweep over ``parameter`` (``speed`` or ``step_length``) with warm starts."""

    parameter: str
    values: tuple[float, ...]


def parse_nlp_section(data, kind: str) -> NLPSpec:
    t = Table(data, "nlp", ("intervals", "scheme", "degree", "step_length", "speed",
                            "period_min", "period_max", "torque_max", "joint_speed_max",
                            "knee_min", "ankle_torque", "friction", "friction_margin",
                            "normal_force_min",
                            "impulse_min", "clearance",
                            "erect_torso", "torso_tilt_max", "knee_bias", "periodic_velocity",
                            "verify_residual",
                            "impact_constraints", "ground_constraints", "start_from_rest",
                            "regularize_first", "bezier_degree",
                            "objective",
                            "initial_guess", "ipopt"))
    objective = _objective(t, kind)
    guess = _initial_guess(t)
    ipopt = _ipopt(t)
    spec = NLPSpec(
        intervals=t.integer("intervals", 40, minimum=2, large_above=400),
        scheme=t.string("scheme", "hermite_simpson", choices=SCHEMES),
        degree=t.integer("degree", 3, minimum=1, maximum=9),
        step_length=t.number("step_length", positive=True),
        speed=t.number("speed", positive=True),
        period_min=t.number("period_min", 0.2, positive=True),
        period_max=t.number("period_max", 1.2, positive=True),
        torque_max=t.number("torque_max", 100.0, positive=True),
        joint_speed_max=t.number("joint_speed_max", 10.0, positive=True),
        knee_min=t.number("knee_min", 0.0),
        ankle_torque=t.boolean("ankle_torque", kind != "hzd"),
        bezier_degree=t.integer("bezier_degree", 5, minimum=2, maximum=12),
        friction=t.number("friction", 0.8, positive=True),
        friction_margin=t.number("friction_margin", 0.2, minimum=0.0, maximum=0.9),
        normal_force_min=t.number("normal_force_min", 0.0, minimum=0.0, maximum=1.0),
        impulse_min=t.number("impulse_min", 1e-3, minimum=0.0),
        clearance=t.number("clearance", 0.0, minimum=0.0),
        erect_torso=t.boolean("erect_torso", False),
        torso_tilt_max=t.number("torso_tilt_max", positive=True),
        knee_bias=t.number("knee_bias"),
        periodic_velocity=t.boolean("periodic_velocity", True),
        verify_residual=t.number("verify_residual", 0.05, positive=True),
        impact_constraints=t.boolean("impact_constraints", True),
        ground_constraints=t.boolean("ground_constraints", True),
        start_from_rest=t.boolean("start_from_rest", False),
        regularize_first=t.boolean("regularize_first", True),
        objective=objective, guess=guess, ipopt=ipopt)
    if not spec.period_max > spec.period_min:
        raise SpecError("must be > nlp.period_min", key="nlp.period_max")
    if spec.start_from_rest and spec.periodic_velocity:
        raise SpecError("a step that starts from rest cannot also be periodic in velocity; "
                        "set periodic_velocity = false", key="nlp.start_from_rest")
    if kind in ("dynamic", "hzd") and spec.step_length is None and spec.speed is None:
        raise SpecError(f"a {kind} gait needs step_length [m] and/or speed [m/s]",
                        key="nlp.step_length")
    if kind == "hzd" and spec.ankle_torque:
        raise SpecError("an HZD gait has no ankle torque (point feet); leave out "
                        "ankle_torque or set it to false", key="nlp.ankle_torque")
    return spec



def _objective(t: Table, kind: str) -> dict[str, float]:
    """``[nlp.objective]``: weights >= 0, at least one > 0 (default: the kind's own)."""
    obj_t = t.sub("objective", OBJECTIVES)
    default_obj = "torque_squared" if kind in ("dynamic", "hzd") else "energy_rate_squared"
    objective = {k: obj_t.number(k, minimum=0.0) for k in OBJECTIVES if obj_t.has(k)}
    if not objective:
        objective = {default_obj: 1.0}
    if not any(v > 0 for v in objective.values()):
        raise SpecError("at least one objective weight must be > 0", key="nlp.objective")
    return objective


def _initial_guess(t: Table) -> InitialGuessSpec:
    """``[nlp.initial_guess]``: the source and what it needs."""
    g = t.sub("initial_guess", ("source", "problem", "file", "period", "allow_other_params"))
    guess = InitialGuessSpec(source=g.string("source", "interpolate", choices=GUESSES),
                             problem=g.string("problem"), file=g.string("file"),
                             period=g.number("period", 0.5, positive=True),
                             allow_other_params=g.boolean("allow_other_params", False))
    if guess.source == "design" and not guess.problem:
        raise SpecError("source \"design\" needs problem = \"FILE.toml\"",
                        key="nlp.initial_guess.problem")
    if guess.source == "file" and not guess.file:
        raise SpecError("source \"file\" needs file = \"gait.npz\"", key="nlp.initial_guess.file")
    return guess


#: Ipopt's linear solvers; the HSL ones need a licensed library at run time.
LINEAR_SOLVERS = ("mumps", "spral", "ma27", "ma57", "ma77", "ma86", "ma97")
_AVAILABLE: dict[str, bool] = {}


def linear_solver_available(name: str) -> bool:
    """Whether the bundled Ipopt can load linear solver ``name`` (a tiny NLP is solved
    with it once per process)."""
    if name not in _AVAILABLE:
        import casadi as ca
        x = ca.SX.sym("x")
        try:
            solver = ca.nlpsol("probe", "ipopt", {"x": x, "f": (x - 1) ** 2},
                               {"ipopt": {"linear_solver": name, "print_level": 0, "sb": "yes"},
                                "print_time": False})
            solver(x0=0.0)
            _AVAILABLE[name] = bool(solver.stats().get("success", False))
        except RuntimeError:
            _AVAILABLE[name] = False
    return _AVAILABLE[name]


def _linear_solver(ip: Table) -> str:
    name = ip.string("linear_solver", "mumps", choices=LINEAR_SOLVERS)
    if name != "mumps" and not linear_solver_available(name):
        raise SpecError(f"linear solver '{name}' is not available in this Ipopt (the HSL "
                        "solvers need a licensed library); use mumps or spral",
                        key="nlp.ipopt.linear_solver")
    return name


def _ipopt(t: Table) -> IpoptSpec:
    """``[nlp.ipopt]``: Ipopt's options and how the NLP's functions are evaluated."""
    ip = t.sub("ipopt", ("max_iter", "tol", "constr_viol_tol", "acceptable_tol",
                         "acceptable_constr_viol_tol", "linear_solver", "compile",
                         "mu_strategy", "jacobian_regularization", "derivatives"))
    ipopt = IpoptSpec(max_iter=ip.integer("max_iter", 1000, minimum=1, maximum=10 ** 6,
                                              large_above=20000),
                      tol=ip.number("tol", 1e-8, positive=True),
                      constr_viol_tol=ip.number("constr_viol_tol", 1e-9, positive=True),
                      acceptable_tol=ip.number("acceptable_tol", 1e-6, positive=True),
                      acceptable_constr_viol_tol=ip.number("acceptable_constr_viol_tol", 1e-2,
                                                           positive=True),
                      linear_solver=_linear_solver(ip),
                      compile=ip.string("compile", "fast", choices=("off", "fast", "optimized")),
                      mu_strategy=ip.string("mu_strategy", "adaptive",
                                            choices=("adaptive", "monotone")),
                      jacobian_regularization=ip.boolean("jacobian_regularization", False),
                      derivatives=ip.string("derivatives", "pointwise",
                                            choices=("pointwise", "automatic")))
    return ipopt

def parse_sweep_section(data) -> SweepSpec:
    t = Table(data, "sweep", ("parameter", "values", "start", "stop", "count"))
    parameter = t.string("parameter", required=True, choices=("speed", "step_length"))
    if t.has("values"):
        vals = t.data["values"]
        if not isinstance(vals, list) or not vals or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0 for v in vals):
            raise SpecError("expected a non-empty list of positive numbers", key="sweep.values")
        values = tuple(float(v) for v in vals)
        check_large(len(values), "sweep.values", above=200)
    else:
        start = t.number("start", required=True, positive=True)
        stop = t.number("stop", required=True, positive=True)
        count = t.integer("count", 13, minimum=2, large_above=200)
        values = tuple(round(float(v), 10) for v in np.linspace(start, stop, count))
    return SweepSpec(parameter=parameter, values=values)


class NLPProblem(Protocol):
    """What the NLP needs of a problem (a :class:`gaitopt.app.spec.ProblemSpec` has it)."""

    name: str
    kind: str          # "dynamic", "hzd" or "constraint_functions"
    params: Any        # BipedParams
    design: Any        # GaitDesign (S1..S4 targets and gains) or None
    nlp: NLPSpec
    sweep: SweepSpec | None
    source: str
    slope: float       # rad, positive downhill (0: level ground)
