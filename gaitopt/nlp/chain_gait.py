"""Periodic gaits of any planar chain biped (:class:`~gaitopt.model.chain.ChainModel`): the
compass gait with hip torque, the kneed walker, the five-link robot from its model file, on
level ground or a slope — solved by the one gait NLP (:class:`~gaitopt.nlp.problem.GaitNLP`,
direct collocation and Ipopt) that the five-link robot's problems use, sized by the robot.

This module holds what a ``chain_gait`` problem asks (:class:`ChainGaitSpec`) and how it maps
onto the NLP's settings, the chain's first guess (a symmetric scissor swing of straight
legs) and the solved gait in the chain's terms (:class:`ChainGait`).  The NLP (thesis ch. 2's
hybrid model, sized by the robot):

* dynamics D(θ) θ̈ + h + G = B u at every point (eq. 2.19), B the map from joint torques
  to generalised forces (a joint's torque acts on the relative angle of its two links);
  joints without a motor have u = 0;
* collocation of (θ, θ̇)' = (θ̇, θ̈) (Hermite-Simpson by default, any scheme of the NLP);
* heel strike at T: the swing foot on the ground (or the stair) and descending;
* the plastic impact as its KKT equations (eq. 2.46) with a positive normal impulse inside
  the friction cone and the old stance foot lifting off; periodicity through it and the
  relabelling (eq. 2.47);
* the stance foot's reaction unilateral and inside the friction cone;
* the swing foot above 4 c s (1 - s) (s = t / T) at the inner points; knees (joints
  between two links of one leg) flexed forward, never hyperextended;
* a step length, or an average speed (step length = speed · T).

Objective: ∫ Σ u² dt; the reported ``objective`` is that over the step length (the effort
per metre, the same optimum for a given step length).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import least_squares

from gaitopt.core.errors import SolverError, SpecError
from gaitopt.core.gait import Gait
from gaitopt.model.chain import ChainModel
from gaitopt.nlp.guess import guess_from_gait, pack_with_dynamics
from gaitopt.nlp.problem import GaitNLP, NLPResult
from gaitopt.nlp.spec import IpoptSpec, NLPSpec


@dataclass(frozen=True)
class ChainGaitSpec:
    """What a chain gait NLP asks for.

    Attributes:
        intervals: mesh intervals N.
        step_length: swing-foot distance at heel strike [m] (or None with ``speed``).
        speed: average speed, step length / T [m/s] (or None).
        period_min, period_max: bounds on T [s].
        clearance: the swing foot's height at mid-step, at least [m].
        actuated: per joint (ankle, then between consecutive links), whether it has a motor
            (empty: the model file's ``actuated``, else every joint but the ankle).
        torque_max: |u| bound [N m].
        step_height: heel strike at this height (stairs; 0: the ground) [m].
        ground: keep the swing foot above the ground between the ends (False: the compass
            gait's convention, whose straight swing leg passes through the ground mid-step).
        scheme: the NLP's collocation scheme (trapezoidal, hermite_simpson, ...).
        hzd: a hybrid-zero-dynamics gait (Westervelt et al. 2007): the joints follow Bezier
            virtual constraints of degree ``bezier_degree`` in the stance leg's angle, the
            motion is invariant through the impact, no ankle torque (every other joint
            needs a motor); the hzd_io controller then tracks it.
    """

    intervals: int = 30
    step_length: float | None = 0.4
    speed: float | None = None
    period_min: float = 0.3
    period_max: float = 1.5
    clearance: float = 0.02
    actuated: tuple[bool, ...] = field(default_factory=tuple)
    torque_max: float = 200.0
    step_height: float = 0.0
    ground: bool = True
    scheme: str = "hermite_simpson"
    hzd: bool = False
    bezier_degree: int = 5


@dataclass(frozen=True)
class ChainGait:
    """A solved chain gait: T, θ, θ̇, θ̈, u at the points, the impact, Ipopt's status, and
    the NLP's own :class:`~gaitopt.core.gait.Gait` (``reference``: its fine grid, its
    verification), which the closed loop walks."""

    T: float
    t: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    ddtheta: np.ndarray
    u: np.ndarray
    dtheta_plus: np.ndarray
    impulse: np.ndarray
    status: str
    success: bool
    objective: float
    step_length: float
    reference: Gait = field(repr=False, compare=False)


def motors(spec: ChainGaitSpec, robot_motors: tuple[bool, ...], n: int) -> tuple[bool, ...]:
    """The motors a chain problem solves with: its own, else the model file's, else every
    joint but the ankle; checked against the problem (n entries; an HZD gait has none at
    the ankle and one at every other joint: SpecError naming ``nlp.actuated``)."""
    actuated = tuple(spec.actuated or robot_motors or (False,) + (True,) * (n - 1))
    if len(actuated) != n:
        raise ValueError(f"actuated needs {n} entries (ankle, then {n - 1} joints)")
    if spec.hzd and actuated != (False,) + (True,) * (n - 1):
        raise SpecError("an HZD gait has no ankle motor and a motor at every other joint: "
                        f"actuated = [false{', true' * (n - 1)}] (or leave it out)",
                        key="nlp.actuated")
    return actuated


def nlp_spec(model: ChainModel, spec: ChainGaitSpec) -> NLPSpec:
    """The gait NLP's settings for a chain problem: its targets, bounds and scheme; knees
    never hyperextended; the physical contact of the five-link problems (friction 0.8)."""
    actuated = motors(spec, model.spec.actuated, model.n)
    return NLPSpec(intervals=spec.intervals, scheme=spec.scheme, step_length=spec.step_length,
                   speed=spec.speed, period_min=spec.period_min, period_max=spec.period_max,
                   torque_max=spec.torque_max, joint_speed_max=50.0, knee_min=0.0,
                   ankle_torque=bool(actuated[0]), clearance=spec.clearance,
                   foot_above_ground=spec.ground, step_height=spec.step_height,
                   regularize_first=False, verify_residual=0.05,
                   bezier_degree=spec.bezier_degree,
                   ipopt=IpoptSpec(max_iter=3000, tol=1e-9))


def build_chain_nlp(model: ChainModel, spec: ChainGaitSpec, verbose: bool = False
                    ) -> GaitNLP:
    """The gait NLP of ``model`` (its motors those of ``spec``, else its file's)."""
    actuated = motors(spec, model.spec.actuated, model.n)
    if actuated != tuple(model.actuated):
        model = ChainModel(replace(model.spec, actuated=actuated), model.slope)
    return GaitNLP(model, nlp_spec(model, spec), "hzd" if spec.hzd else "dynamic",
                   verbose=verbose)


def scissor_guess(nlp: GaitNLP, spec: ChainGaitSpec) -> np.ndarray:
    """A symmetric scissor swing of straight legs over a period in the middle of its bounds:
    the heel-strike posture for the step length, its relabelled mirror, linear in time."""
    model = nlp.model
    T0 = 0.5 * (spec.period_min + spec.period_max)
    L = spec.step_length if spec.step_length is not None else spec.speed * T0
    a = float(np.arcsin(min(0.9, 0.5 * L / model.spec.leg_length)))
    s = nlp.layout.point_fractions()[:, None]
    theta_end = _straight_legs(model, a)
    theta_start = model.R @ theta_end
    q = theta_start + s * (theta_end - theta_start)
    dq = np.repeat(((theta_end - theta_start) / T0)[None, :], len(s), axis=0)
    return pack_with_dynamics(nlp, T0, q, dq, np.zeros_like(q))


def gait_guess(nlp: GaitNLP, gait: ChainGait) -> np.ndarray:
    """A solved gait of the same robot (e.g. on a nearby slope: continuation) as the first
    iterate: its mesh values on the same mesh (torques included), else resampled."""
    ref = gait.reference
    if len(ref.t) == nlp.layout.n_points:
        return pack_with_dynamics(nlp, ref.step_period, ref.q, ref.dq, ref.ddq, tau=ref.tau)
    return guess_from_gait(nlp, ref)


def solve_chain_gait(model: ChainModel, spec: ChainGaitSpec,
                     guess: "ChainGait | None" = None, verbose: bool = False) -> ChainGait:
    """The periodic gait of ``model`` that ``spec`` asks for (see the module docstring),
    from ``guess`` (a gait of the same robot, e.g. on a nearby slope: continuation) or a
    straight-legged scissor swing.  Raises SolverError with Ipopt's status and the worst
    violated constraint group, or the verification's failures, when it does not solve."""
    nlp = build_chain_nlp(model, spec, verbose)
    w0 = gait_guess(nlp, guess) if guess is not None else scissor_guess(nlp, spec)
    res = nlp.solve(w0)
    if not res.success:
        what = (f"largest constraint violation {res.worst_constraint[1]:.3g} in "
                f"{res.worst_constraint[0]}" if not res.ipopt_converged else
                "verification: " + "; ".join(res.verification.failures))
        raise SolverError(f"Ipopt: {res.ipopt_status} (the gait NLP of {model.spec.name}; "
                          f"{what})")
    return as_chain_gait(nlp, res)


def as_chain_gait(nlp: GaitNLP, res: NLPResult) -> ChainGait:
    """The NLP's solution in the chain's terms (θ, u, the impact, the effort per metre)."""
    g, v = res.gait, nlp.layout.unpack(res.w)
    L = float(g.foot[-1, 0])
    effort = nlp.objective_terms(res.w)["torque_squared"]
    return ChainGait(T=g.step_period, t=g.t, theta=g.q, dtheta=g.dq, ddtheta=g.ddq, u=g.tau,
                     dtheta_plus=np.asarray(v["impact_velocity"], float),
                     impulse=np.asarray(v["impulse"], float), status=res.ipopt_status,
                     success=res.success, objective=effort / max(L, 1e-3), step_length=L,
                     reference=g)


def _cross(a, b):
    return a[0] * b[1] - a[1] * b[0]


def _straight_legs(model: ChainModel, a: float) -> np.ndarray:
    """θ at heel strike with both legs straight, spread ±a about the vertical (the torso
    upright): found numerically from the joint points, whatever the angle conventions."""
    n = model.n
    k = len(model.spec.leg)
    target_foot = np.array([2 * model.spec.leg_length * np.sin(a), 0.0])

    def resid(x):
        P = np.array(model.joint_points(x))
        r = [P[:, -1] - target_foot]
        hip = P[:, k]
        r.append([hip[0] - model.spec.leg_length * np.sin(a)])
        for j in range(1, k):                      # knees straight
            r.append([_cross(P[:, k] - P[:, 0], P[:, j] - P[:, 0])])
            r.append([_cross(P[:, k] - P[:, -1], P[:, n - j] - P[:, -1])])
        if model.spec.torso:
            top = np.array(model.joint_points(x))[:, k + 1]
            r.append([top[0] - hip[0]])
        return np.concatenate([np.atleast_1d(v) for v in r])
    x0 = np.zeros(n)
    return least_squares(resid, x0).x


def as_reference_gait(model: ChainModel, gait: ChainGait, step_height: float = 0.0) -> Gait:
    """The chain gait as the :class:`~gaitopt.core.gait.Gait` every later layer walks (the
    closed loop, the step map): the NLP's own (q = θ, the chain's absolute angles; tau the
    joint torques; its fine grid), carrying the robot (``robot_record``: its model-file
    record, :meth:`~gaitopt.model.chain_spec.ChainSpec.as_dict`, motors as the NLP had them;
    ``gait.npz`` keeps it), ``slope`` and ``step_height``."""
    return replace(gait.reference, source="chain_nlp",
                   info={**gait.reference.info, "robot_record": model.spec.as_dict(),
                         "slope": model.slope, "step_height": step_height,
                         "ipopt_status": gait.status, "objective": gait.objective})
