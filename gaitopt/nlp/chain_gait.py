"""Periodic gaits of any planar chain biped (:class:`~gaitopt.model.chain.ChainModel`) by
direct collocation with Ipopt: the compass gait with hip torque, the kneed walker, the
five-link robot from its model file, on level ground or a slope.

The same formulation as the five-link NLP (thesis ch. 2's hybrid model), sized by the
model: for N trapezoidal intervals the variables are the step time T, the link angles θ,
their rates and accelerations and the joint torques u at N + 1 points, and the impact's
post-impact rates of the free chain (θ̇⁺, base) and impulse F.  Constraints:

* dynamics D(θ) θ̈ + h + G = B u at every point (eq. 2.19), B the map from joint torques
  to generalised forces (a joint's torque acts on the relative angle of its two links);
  unactuated joints have u = 0;
* trapezoidal collocation of (θ, θ̇)' = (θ̇, θ̈);
* heel strike at T: the swing foot on the ground (or the stair) and descending;
* the plastic impact as its KKT equations (eq. 2.46) with a positive normal impulse and
  the old stance foot lifting off; periodicity through it and the relabelling (eq. 2.47);
* the swing foot above 4 c s (1 - s) (s = t / T) at the inner points; knees (joints
  between two links of one leg) flexed forward, never hyperextended;
* a step length, or an average speed (step length = speed · T).

Objective: the integral of Σ u² over the step divided by the step length.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from gaitopt.core.errors import SolverError, interrupted, interrupts_recorded
from gaitopt.core.gait import Gait, HeelStrike
from gaitopt.model.chain import ChainModel, joint_map
from gaitopt.model.impact import impact_is_physical


@dataclass(frozen=True)
class ChainGaitSpec:
    """What a chain gait NLP asks for.

    Attributes:
        intervals: trapezoidal intervals N.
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


@dataclass(frozen=True)
class ChainGait:
    """A solved chain gait: T, θ, θ̇, θ̈, u at the points, the impact, Ipopt's status."""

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


def knee_points(model: ChainModel) -> list[tuple[int, int, int]]:
    """(bottom, knee, top) indices into ``joint_points`` of every knee: the joints between
    two links of one leg (stance leg: foot up to the hip; swing leg: hip down to the
    foot, listed foot first)."""
    k = len(model.spec.leg)
    n_pts = model.n + 1
    stance = [(0, j, k) for j in range(1, k)]
    swing = [(n_pts - 1, n_pts - 1 - j, k) for j in range(1, k)]
    return stance + swing


def _cross(a, b):
    return a[0] * b[1] - a[1] * b[0]


def solve_chain_gait(model: ChainModel, spec: ChainGaitSpec,
                     guess: "ChainGait | dict | None" = None, verbose: bool = False) -> ChainGait:
    """The periodic gait of ``model`` that ``spec`` asks for (see the module docstring),
    from ``guess`` (a gait of the same mesh, e.g. on a nearby slope: continuation) or a
    straight-legged scissor swing.  Raises SolverError with Ipopt's status on failure."""
    n, N = model.n, spec.intervals
    M = N + 1
    actuated = spec.actuated or model.spec.actuated or (False,) + (True,) * (n - 1)
    if len(actuated) != n:
        raise ValueError(f"actuated needs {n} entries (ankle, then {n - 1} joints)")
    _, B = joint_map(model)
    R = ca.DM(model.relabel_matrix())
    opti = ca.Opti()
    T = opti.variable()
    th, dth, ddth = (opti.variable(n, M) for _ in range(3))
    act = [j for j in range(n) if actuated[j]]
    u_act = opti.variable(len(act), M)             # unactuated joints: structurally zero
    u = ca.vertcat(*[u_act[act.index(j), :] if actuated[j] else ca.MX.zeros(1, M)
                     for j in range(n)])
    dxa = opti.variable(n + 2)
    F = opti.variable(2)
    h = T / N
    for k in range(M):
        D = model.mass_matrix(th[:, k])
        opti.subject_to(ca.mtimes(D, ddth[:, k]) + model.bias(th[:, k], dth[:, k])
                        + model.gravity(th[:, k]) == ca.mtimes(ca.DM(B), u[:, k]))
    for k in range(N):
        opti.subject_to(th[:, k + 1] - th[:, k] == h / 2 * (dth[:, k] + dth[:, k + 1]))
        opti.subject_to(dth[:, k + 1] - dth[:, k] == h / 2 * (ddth[:, k] + ddth[:, k + 1]))
    foot_end = model.swing_foot(th[:, -1])
    opti.subject_to(foot_end[1] == spec.step_height)
    opti.subject_to(model.swing_foot_velocity(th[:, -1], dth[:, -1])[1] <= 0)
    K, rhs = model.impact_kkt(th[:, -1], dth[:, -1])
    opti.subject_to(ca.mtimes(K, ca.vertcat(dxa, F)) == rhs)
    opti.subject_to(F[1] >= 1e-3)
    opti.subject_to(dxa[n + 1] >= 0)                  # the old stance foot lifts off
    opti.subject_to(th[:, 0] == ca.mtimes(R, th[:, -1]))
    opti.subject_to(dth[:, 0] == ca.mtimes(R, dxa[:n]))
    s = np.linspace(0, 1, M)
    knees = knee_points(model)
    for k in range(M):
        P = model.joint_points(th[:, k])
        if spec.ground and 0 < k < M - 1:
            opti.subject_to(P[1, -1] >= 4 * spec.clearance * s[k] * (1 - s[k]))
        for b, kn, tp in knees:
            opti.subject_to(_cross(P[:, tp] - P[:, b], P[:, kn] - P[:, b]) <= 0)
    if spec.speed is not None:
        opti.subject_to(foot_end[0] == spec.speed * T)
    else:
        opti.subject_to(foot_end[0] == spec.step_length)
    opti.subject_to(opti.bounded(spec.period_min, T, spec.period_max))
    opti.subject_to(opti.bounded(-spec.torque_max, ca.vec(u_act), spec.torque_max))
    effort = h * (ca.sumsqr(u[:, 1:-1]) + 0.5 * ca.sumsqr(u[:, 0]) + 0.5 * ca.sumsqr(u[:, -1]))
    opti.minimize(effort / ca.fmax(foot_end[0], 1e-3))
    _initial_guess(opti, model, spec, guess, T, th, dth, ddth, (u_act, act), dxa, F)
    opti.solver("ipopt", {"expand": True, "print_time": False},
                {"print_level": 5 if verbose else 0, "sb": "yes", "max_iter": 3000,
                 "tol": 1e-9})
    try:
        with interrupts_recorded():
            val = opti.solve().value
    except RuntimeError as exc:
        if interrupted(exc):
            raise KeyboardInterrupt from None
        g = np.array(opti.debug.value(opti.g)).ravel()
        lb, ub = (np.array(opti.debug.value(b)).ravel() for b in (opti.lbg, opti.ubg))
        worst = float(np.max(np.maximum(lb - g, 0) + np.maximum(g - ub, 0), initial=0.0))
        raise SolverError(f"Ipopt: {opti.stats()['return_status']} (the chain gait NLP of "
                          f"{model.spec.name}; largest constraint violation {worst:.3g} at "
                          "its last iterate)") from None
    status, ok = opti.stats()["return_status"], True
    Tv = float(val(T))
    return ChainGait(T=Tv, t=np.linspace(0, Tv, M), theta=np.array(val(th)).T,
                     dtheta=np.array(val(dth)).T, ddtheta=np.array(val(ddth)).T,
                     u=np.array(val(u)).T.reshape(M, n), dtheta_plus=np.array(val(dxa)).ravel(),
                     impulse=np.array(val(F)).ravel(), status=status, success=ok,
                     objective=float(val(opti.f)),
                     step_length=float(np.array(val(foot_end)).ravel()[0]))


def _initial_guess(opti, model, spec, guess, T, th, dth, ddth, u, dxa, F) -> None:
    """A guess: the given one (a :class:`ChainGait`, or a dict of its fields), else a
    symmetric scissor swing of straight legs over a period in the middle of its bounds.
    ``u`` is (the actuated joints' torque variables, their joint indices)."""
    M = spec.intervals + 1
    if guess is not None:
        get = (lambda k: getattr(guess, k)) if isinstance(guess, ChainGait) else guess.__getitem__
        for var, key in ((T, "T"), (th, "theta"), (dth, "dtheta"), (ddth, "ddtheta")):
            v = np.asarray(get(key), float)
            opti.set_initial(var, v.T if v.ndim == 2 else v)
        opti.set_initial(u[0], np.asarray(get("u"), float)[:, u[1]].T)
        if isinstance(guess, ChainGait):
            opti.set_initial(dxa, guess.dtheta_plus)
            opti.set_initial(F, guess.impulse)
        return
    T0 = 0.5 * (spec.period_min + spec.period_max)
    L = spec.step_length if spec.step_length is not None else spec.speed * T0
    a = float(np.arcsin(min(0.9, 0.5 * L / model.spec.leg_length)))
    s = np.linspace(0, 1, M)
    R = model.relabel_matrix()
    theta_end = _straight_legs(model, a)
    theta_start = R @ theta_end
    thg = theta_start[:, None] + (theta_end - theta_start)[:, None] * s[None, :]
    opti.set_initial(T, T0)
    opti.set_initial(th, thg)
    opti.set_initial(dth, np.repeat(((theta_end - theta_start) / T0)[:, None], M, axis=1))
    opti.set_initial(ddth, 0)
    opti.set_initial(u[0], 0)
    opti.set_initial(dxa, np.r_[(theta_end - theta_start) / T0, 0.0, 0.1])
    opti.set_initial(F, [0.0, 10.0])


def _straight_legs(model: ChainModel, a: float) -> np.ndarray:
    """θ at heel strike with both legs straight, spread ±a about the vertical (the torso
    upright): found numerically from the joint points, whatever the angle conventions."""
    n = model.n
    k = len(model.spec.leg)
    from scipy.optimize import least_squares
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
    closed loop, the step map): q = θ (the chain's absolute angles), tau = B u (the
    generalised forces of the joint torques), the energies, the swing foot and the heel
    strike through the model's impact (eq. 2.46) and relabelling (eq. 2.47).  ``info``
    carries the robot (``robot_record``: its model-file record,
    :meth:`~gaitopt.model.chain.ChainSpec.as_dict`, motors as the NLP had them; ``gait.npz``
    keeps it), ``slope`` and ``step_height``."""
    _, B = joint_map(model)
    q, dq, ddq = gait.theta, gait.dtheta, gait.ddtheta
    V = np.array(model.energy(q.T, dq.T)).ravel()
    K = np.array([0.5 * d @ np.array(model.mass_matrix(x)) @ d for x, d in zip(q, dq)])
    foot = np.array(model.swing_foot(q.T)).T
    dq_plus, F, v_old = (np.array(v).ravel() for v in model.impact(q[-1], dq[-1]))
    q_next, dq_next = (np.array(v).ravel() for v in model.transition(q[-1], dq[-1]))
    ok, why = impact_is_physical(float(F[1]), float(v_old[1]))
    heel = HeelStrike(t=gait.T, q=q[-1], dq_minus=dq[-1], dq_plus=dq_plus, q_next=q_next,
                      dq_next=dq_next, impulse=F, old_stance_foot_vy=float(v_old[1]),
                      physical=ok, reason=why)
    return Gait(t=gait.t, q=q, dq=dq, ddq=ddq, tau=gait.u @ B.T, K=K, P=V - K, V=V,
                foot=foot, heel_strike=heel, source="chain_nlp",
                info={"robot_record": model.spec.as_dict(), "slope": model.slope,
                      "step_height": step_height,
                      "ipopt_status": gait.status, "objective": gait.objective})
