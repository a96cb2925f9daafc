"""The periodic-gait NLP as a list: named constraint groups and objective terms.

Every group is a small function of the unpacked variables (:class:`Transcription`) that
returns ``[(name, expression, lower, upper), ...]`` (empty when the problem does not ask
for it).  :data:`CONSTRAINT_GROUPS` is the whole NLP in order; a new constraint (terrain,
virtual constraints) is one new function appended there.  The order is part of the
contract: it fixes the row order of g, and so Ipopt's iterates bit for bit.

Point-wise quantities (``dyn``, ``foot``, ...) are rows of the point Function's result
``Y`` (one column per mesh point), see :func:`point_outputs`; everything else is built
from the layout's unpacked variables (:class:`~gaitopt.nlp.collocation.CollocationLayout`).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import casadi as ca
import numpy as np

from gaitopt.model.biped import BipedModel
from gaitopt.model.robot import Robot
from gaitopt.nlp.collocation import CollocationLayout
from gaitopt.nlp.spec import NLPSpec

#: (name, expression, lower bound, upper bound) of one constraint group.
Group = tuple[str, Any, Any, Any]


def point_outputs(model: Robot, z: ca.SX) -> dict[str, ca.SX]:
    """What is evaluated at every mesh point from z = (q, dq, ddq, tau), tau the joint
    torques (the five-link robot's are its generalised forces): the dynamics residual
    D ddq + h + G - B tau (eq. 2.19), the swing foot (eq. 2.1), the stance-foot force, the
    joint powers tau_j φ̇_j (φ̇ the joints' rates), |tau|², and the torso COM's x and its
    rate (S2, S4 of eqs. 3.2, 3.4)."""
    n = model.n
    q, dq, ddq, tau = z[0:n], z[n:2 * n], z[2 * n:3 * n], z[3 * n:4 * n]
    xc3 = model.torso_com(q)[0]
    return {"dyn": model.dynamics_residual(q, dq, ddq, tau), "foot": model.swing_foot(q),
            "grf": model.stance_force(q, dq, ddq),
            "joint_power": tau * model.joint_velocity(q, dq),
            "tau_sq": ca.sumsqr(tau), "xc3": xc3, "vc3": ca.jtimes(xc3, q, dq)}


@dataclass(frozen=True)
class Transcription:
    """The NLP's symbols, unpacked, for the constraint groups and objective terms.

    Attributes:
        model, spec, kind, design, layout: what is being transcribed.
        w, p: the decision vector and the parameters (step_length, speed, μ, weights).
        Y: the point results, one column per mesh point (rows named in ``rows``).
        v: the layout's unpacked variables (T, q, dq, ddq, tau, impact_velocity,
            impulse, slack).
        rows: the rows of Y by name (see :func:`point_outputs`), and ``power``, their
            total power Σ tau_j dq_j.
        slack_energy, slack_joints: which epigraph slacks the layout holds.
        X, F: the states (q, dq) and their rates (dq, ddq), one column per point.
        vc: the HZD kind's virtual constraints (None otherwise); their Bezier coefficients
            are the layout's step parameters.
    """

    model: Robot
    spec: NLPSpec
    kind: str
    design: Any
    layout: CollocationLayout
    w: ca.MX
    p: ca.MX
    Y: ca.MX
    v: dict
    rows: dict
    slack_energy: bool
    slack_joints: bool
    X: ca.MX
    F: ca.MX
    vc: Any = None

    @classmethod
    def build(cls, model, spec, kind, design, layout, point: ca.Function, w, p,
              slack_energy: bool, slack_joints: bool, vc=None) -> "Transcription":
        names = point_outputs(model, ca.SX.sym("z", layout.nvar))
        Y = ca.MX.sym("Y", point.size1_out(0), layout.n_points)
        rows, r0 = {}, 0
        for name, e in names.items():
            rows[name] = Y[r0:r0 + e.numel(), :]
            r0 += e.numel()
        rows["power"] = ca.sum1(rows["joint_power"])
        v = layout.unpack(w)
        return cls(model, spec, kind, design, layout, w, p, Y, v, rows, slack_energy,
                   slack_joints, ca.vertcat(v["q"], v["dq"]), ca.vertcat(v["dq"], v["ddq"]),
                   vc)

    @property
    def alpha(self):
        """The Bezier coefficients ((n − 1) x (M+1)) of the HZD kind."""
        return ca.reshape(self.v["params"], self.vc.n_outputs, self.vc.degree + 1)

    @property
    def theta_range(self):
        """(θ⁺, θ⁻): the phase variable at the first and the last point."""
        return ca.vertcat(self.vc.phase(self.v["q"][:, 0]), self.vc.phase(self.v["q"][:, -1]))

    @property
    def dq_plus(self):
        """Post-impact rates, q̇⁺ = N θ̇⁺ (eq. 2.46's first n rows; a chain's N = I)."""
        return ca.mtimes(ca.DM(self.model.N), self.v["impact_velocity"][:self.model.n])


# ------------------------------------------------------------------- groups
def dynamics(t: Transcription) -> list[Group]:
    """D(q) ddq + h(q, dq) + G(q) = tau at every point (eq. 2.19, implicit form)."""
    return [("dynamics", t.rows["dyn"], 0, 0)]


def collocation(t: Transcription) -> list[Group]:
    """The scheme's collocation equations for (q, dq)' = (dq, ddq)."""
    eqs = t.layout.collocation_equations(t.v["T"], t.X, t.F)
    if t.kind == "hzd":            # the zero dynamics only: q0 and its rate
        n = t.model.n
        eqs = [e[[0, n], :] if e.size1() == 2 * n else e[[0], :] for e in eqs]
    return [("collocation", ca.vertcat(*[ca.vec(e) for e in eqs]), 0, 0)]


def impact(t: Transcription) -> list[Group]:
    """The plastic impact at the last point as linear equations (eq. 2.46)."""
    q, dq = t.v["q"][:, -1], t.v["dq"][:, -1]
    return [("impact", t.model.impact_residual(q, dq, t.v["impact_velocity"], t.v["impulse"]),
             0, 0)]


def periodicity(t: Transcription) -> list[Group]:
    """q(0) = R q(T) and, if asked, dq(0) = R dq⁺ (eq. 2.47: periodic through the impact)."""
    R = ca.DM(t.model.R)
    out = [("periodicity_q", t.v["q"][:, 0] - ca.mtimes(R, t.v["q"][:, -1]), 0, 0)]
    if t.spec.periodic_velocity:
        out.append(("periodicity_dq", t.v["dq"][:, 0] - ca.mtimes(R, t.dq_plus), 0, 0))
    return out


def heel_strike(t: Transcription) -> list[Group]:
    """The swing foot on the ground at T, descending (the guard)."""
    q, dq = t.v["q"][:, -1], t.v["dq"][:, -1]
    h = t.spec.step_height
    return [("heel_strike_height", t.rows["foot"][1, -1], h, h),
            ("heel_strike_descending", t.model.swing_foot_velocity(q, dq)[1], -np.inf, 0)]


def targets(t: Transcription) -> list[Group]:
    """Step length (foot x at T = p[0]) and average speed (= p[1] T), as asked."""
    foot_x, out = t.rows["foot"][0, -1], []
    if t.spec.step_length is not None:
        out.append(("step_length", foot_x - t.p[0], 0, 0))
    if t.spec.speed is not None and t.kind in ("dynamic", "hzd"):
        out.append(("speed", foot_x - t.p[1] * t.v["T"], 0, 0))
    return out


def clearance(t: Transcription) -> list[Group]:
    """Swing foot above 4 c s (1 - s) at the inner points (through the bounds, so one
    compiled NLP serves every profile); none with ``foot_above_ground`` false."""
    if not t.spec.foot_above_ground:
        return []
    frac = t.layout.point_fractions()
    profile = 4 * t.spec.clearance * frac * (1 - frac) + stair_ground(frac, t.spec.step_height)
    inner = slice(1, t.layout.n_points - 1)
    return [("foot_clearance", t.rows["foot"][1, inner], profile[inner], np.inf)]


def stair_ground(frac: np.ndarray, height: float) -> np.ndarray:
    """The stair under the swing foot at step fractions ``frac``: the stance foot's stair is
    0, the one it left -height, the one it lands on +height; the swing foot is over the
    first until a quarter of the step, over the last from three quarters (see
    :func:`stair_edges`)."""
    frac = np.asarray(frac, float)
    return height * (np.where(frac < 0.25, -1.0, 0.0) + np.where(frac >= 0.75, 1.0, 0.0))


def stair_edges(t: Transcription) -> list[Group]:
    """Stairs: the edges lie halfway between the feet, at ±x_T/2 (x_T the landing point);
    the swing foot is behind the first edge until a quarter of the step, between the edges
    until three quarters, beyond the second after, so that :func:`stair_ground` is the
    stair under it."""
    if not t.spec.step_height:
        return []
    frac = t.layout.point_fractions()
    inner = np.arange(1, t.layout.n_points - 1)
    x, x_T = t.rows["foot"][0, inner], t.rows["foot"][0, -1]
    s = frac[inner]
    first, second = x + 0.5 * x_T, x - 0.5 * x_T       # ahead of the first / second edge
    inf = np.inf
    return [("stair_first_edge", first, np.where(s < 0.25, -inf, 0.0),
             np.where(s < 0.25, 0.0, inf)),
            ("stair_second_edge", second, np.where(s >= 0.75, 0.0, -inf),
             np.where(s >= 0.75, inf, 0.0))]


def impact_admissible(t: Transcription) -> list[Group]:
    """Normal impulse above impulse_min, inside the friction cone μ = p[2], old stance foot
    lifting off."""
    if not t.spec.impact_constraints:
        return []
    n = t.model.n
    F, mu, v_old = t.v["impulse"], t.p[2], t.v["impact_velocity"][n:n + 2]
    return [("impact_impulse_normal", F[1], t.spec.impulse_min, np.inf),
            ("impact_friction", ca.vertcat(F[0] - mu * F[1], -F[0] - mu * F[1]), -np.inf, 0),
            ("impact_old_foot_lifts", v_old[1], 0, np.inf)]


def contact_forces(t: Transcription) -> list[Group]:
    """Stance-foot reaction unilateral (above normal_force_min · m g) and inside the cone."""
    if not t.spec.ground_constraints:
        return []
    grf, mu, m = t.rows["grf"], t.p[2], t.model
    return [("ground_reaction_normal", grf[1, :], t.spec.normal_force_min * m.total_mass * m.g,
             np.inf),
            ("ground_reaction_friction", ca.vertcat(grf[0, :] - mu * grf[1, :],
                                                    -grf[0, :] - mu * grf[1, :]), -np.inf, 0)]


def knee_coordinates(model: Robot) -> list[int] | None:
    """The coordinates that are the knees' angles (the five-link robot's q1, q4), or None
    when the knees are combinations of coordinates (a chain's θ_i − θ_(i+1))."""
    K = np.asarray(model.knee_matrix)
    unit = (np.abs(K).sum(axis=1) == 1) & (K.max(axis=1) == 1)
    return [int(np.argmax(r)) for r in K] if unit.all() else None


def knees(t: Transcription) -> list[Group]:
    """Knees K q >= knee_min (K the robot's knee matrix) on the scheme's interpolant
    between the points; at the points through the bounds when the knees are coordinates,
    else as constraints there too."""
    if not len(t.model.knee_matrix):
        return []
    n, idx, out = t.model.n, knee_coordinates(t.model), []
    K = ca.DM(np.asarray(t.model.knee_matrix))
    if idx is None:
        out.append(("knee_at_points", ca.mtimes(K, t.v["q"]), t.spec.knee_min, np.inf))
    for s in (0.25, 0.75):
        state = t.layout.state_between(t.v["T"], t.X, t.F, s)
        between = state[idx, :] if idx is not None else ca.mtimes(K, state[:n, :])
        out.append((f"knee_between_points_{s}", between, t.spec.knee_min, np.inf))
    return out


def joint_speeds(t: Transcription) -> list[Group]:
    """|φ̇_j| <= joint_speed_max at the points when the joints' rates φ̇ = Bᵀ q̇ are not the
    coordinates' rates (a chain's absolute angles; the five-link robot's are bounds)."""
    B = np.asarray(t.model.joint_matrix)
    if np.array_equal(B, np.eye(t.model.n)):
        return []
    v = t.spec.joint_speed_max
    return [("joint_speed", ca.mtimes(ca.DM(B.T), t.v["dq"]), -v, v)]


def _theta3(t: Transcription):
    """The torso's angle at the points (the five-link robot's θ3 = q0 − q1 − q2)."""
    q = t.v["q"]
    if isinstance(t.model, BipedModel):
        return q[0, :] - q[1, :] - q[2, :]
    return t.model.torso_angle.map(t.layout.n_points)(q)


# Equalities implied by others are left out: redundant equations make the constraint
# Jacobian rank deficient and stall Ipopt.  Relabelling keeps the torso angle and mirrors
# the feet about the torso, so with q(0) = R q(T) imposed, S1 and S4 at the first point
# repeat S1 and S4 at the last; S2 at a start from rest reads 0 = 0.
def torso(t: Transcription) -> list[Group]:
    """The erect torso S1 = θ3 = 0 (eq. 3.1) after the first point, or a tilt band."""
    after_start = slice(1, t.layout.n_points)
    if t.spec.erect_torso or t.kind == "constraint_functions":
        return [("erect_torso_S1", _theta3(t)[after_start], 0, 0)]
    if t.spec.torso_tilt_max is not None:
        return [("torso_tilt", _theta3(t), -t.spec.torso_tilt_max, t.spec.torso_tilt_max)]
    return []


def knee_bias(t: Transcription) -> list[Group]:
    """The stance-knee bias S3 = q1 - σ = 0 (eq. 3.3)."""
    sigma = t.spec.knee_bias if t.spec.knee_bias is not None else (
        t.design.knee_bias if t.kind == "constraint_functions" and t.design else None)
    return [] if sigma is None else [("knee_bias_S3", t.v["q"][1, :] - sigma, 0, 0)]


def constraint_function_rows(t: Transcription) -> list[Group]:
    """S2 (torso COM speed, eq. 3.2: from rest S2' = λ S2, v = Vp (1 - e^{λt})) and S4
    (the torso COM midway between the feet, eq. 3.4) of the constraint_functions kind."""
    if t.kind != "constraint_functions":
        return []
    after_start = slice(1, t.layout.n_points)
    vc3, xc3, foot = t.rows["vc3"], t.rows["xc3"], t.rows["foot"]
    if t.spec.start_from_rest:
        tp = ca.DM(t.layout.point_fractions()[1:]).T * t.v["T"]
        s2 = ("speed_S2", vc3[after_start] - t.p[1] * (1 - ca.exp(t.design.lam * tp)), 0, 0)
    else:
        s2 = ("speed_S2", vc3 - t.p[1], 0, 0)
    return [s2, ("coordination_S4", (2 * xc3 - foot[0, :])[after_start], 0, 0)]


def virtual_constraint_rows(t: Transcription) -> list[Group]:
    """HZD kind: the motion lies on the zero-dynamics manifold at every point, y = 0, ẏ = 0
    and ÿ = 0 (y = q_a - h_d(s)); at the first point, which periodicity makes the
    post-impact state, y = ẏ = 0 is the impact invariance.  The actuated coordinates are
    not collocated (:func:`collocation` keeps q0's equations only): they follow h_d
    exactly, and only the unactuated zero dynamics are integrated by the scheme.  The
    phase variable increases, ṡ > 0, by at least 0.05 rad over the step."""
    if t.kind != "hzd":
        return []
    M = t.layout.n_points
    A, TR = ca.repmat(t.alpha, 1, M), ca.repmat(t.theta_range, 1, M)
    y, dy, _, ds = t.vc.outputs.map(M, "serial")(t.v["q"], t.v["dq"], A, TR)
    ddy = t.vc.output_acceleration.map(M, "serial")(t.v["q"], t.v["dq"], t.v["ddq"], A, TR)
    tr = t.theta_range
    return [("virtual_constraints", y, 0, 0), ("virtual_constraint_rates", dy, 0, 0),
            ("virtual_constraint_accelerations", ddy, 0, 0),
            ("phase_increasing", ds, 1e-3, np.inf),
            ("phase_range", tr[1] - tr[0], 0.05, np.inf)]


def slacks(t: Transcription) -> list[Group]:
    """Epigraph slacks s >= x (s >= 0 through the bounds) for the positive parts: one per
    point for the total power, five for the joint powers."""
    S, jp, out = t.v["slack"], t.rows["joint_power"], []
    if t.slack_energy:
        out.append(("positive_energy_slack", S[0, :] - t.rows["power"], 0, np.inf))
    if t.slack_joints:
        out.append(("positive_work_slack", S[-t.model.n:, :] - jp, 0, np.inf))
    return out


#: The whole NLP, in row order.
CONSTRAINT_GROUPS: tuple[Callable[[Transcription], list[Group]], ...] = (
    dynamics, collocation, impact, periodicity, heel_strike, targets, clearance,
    impact_admissible, contact_forces, knees, torso, knee_bias, constraint_function_rows,
    slacks, virtual_constraint_rows, stair_edges, joint_speeds)


# --------------------------------------------------------------- objective
def objective_terms(t: Transcription) -> tuple[dict, dict]:
    """The objective terms as optimised (positive parts through the slacks, which equal
    them at an optimum) and as reported (exact positive parts of the profile itself):
    ∫|tau|² dt, positive work ∫Σ max(tau_j dq_j, 0) dt, cost of transport (positive work
    / m g L), ∫(dV/dt)² dt and the positive energy input ∫max(dV/dt, 0) dt."""
    m, v = t.model, t.v
    c = ca.DM(t.layout.quadrature_weights())
    T, S, jp, power = v["T"], v["slack"], t.rows["joint_power"], t.rows["power"]
    mgL = m.total_mass * m.g * ca.fmax(t.rows["foot"][0, -1], 1e-3)
    integral = lambda row: T * ca.mtimes(row, c)
    pos_work_exact = integral(ca.sum1(ca.fmax(jp, 0)))
    pos_work = integral(ca.sum1(S[-m.n:, :])) if t.slack_joints else pos_work_exact
    optimised = {
        "torque_squared": integral(t.rows["tau_sq"]),
        "positive_work": pos_work,
        "cost_of_transport": pos_work / mgL,
        "energy_rate_squared": integral(power ** 2),
        "positive_energy": integral(S[0, :]) if t.slack_energy else None,
    }
    exact = dict(optimised, positive_work=pos_work_exact,
                 cost_of_transport=pos_work_exact / mgL,
                 positive_energy=integral(ca.fmax(power, 0)))
    return optimised, exact


def variable_bounds(t: Transcription) -> tuple[np.ndarray, np.ndarray]:
    """Bounds on w: T in [period_min, period_max]; |q| <= π with knees >= knee_min (the
    knees that are coordinates); joint-speed and torque limits (no torque at a joint
    without a motor, nor at the ankle if asked); dq(0) = 0 for a start from rest; slacks
    >= 0."""
    spec, L, n = t.spec, t.layout, t.model.n
    M, n_slack, big = L.n_points, L.n_slack, 1e3
    lo = {"q": np.full(n, -np.pi), "dq": np.full(n, -spec.joint_speed_max),
          "ddq": np.full(n, -big), "tau": np.full(n, -spec.torque_max)}
    hi = {"q": np.full(n, np.pi), "dq": np.full(n, spec.joint_speed_max),
          "ddq": np.full(n, big), "tau": np.full(n, spec.torque_max)}
    if not np.array_equal(np.asarray(t.model.joint_matrix), np.eye(n)):
        # the joints' speeds are combinations of the coordinates' rates: constrained by
        # :func:`joint_speeds`, the rates themselves bounded loosely
        lo["dq"], hi["dq"] = 10 * lo["dq"], 10 * hi["dq"]
    knee_idx = knee_coordinates(t.model)
    if knee_idx is not None:
        lo["q"][knee_idx] = spec.knee_min
    idle = [j for j, on in enumerate(t.model.actuated) if not on]
    if not spec.ankle_torque:
        idle = sorted(set(idle) | {0})
    lo["tau"][idle] = hi["tau"][idle] = 0.0
    rep = lambda d: [np.tile(d[k], (M, 1)) for k in ("q", "dq", "ddq", "tau")]
    lows, highs = rep(lo), rep(hi)
    if spec.start_from_rest:
        lows[1][0] = highs[1][0] = 0.0          # dq(0) = 0
    lbx = L.pack(spec.period_min, *lows, np.full(n + 2, -np.inf), np.full(2, -np.inf),
                 np.zeros((M, n_slack)), np.full(L.n_params, -2 * np.pi))
    ubx = L.pack(spec.period_max, *highs, np.full(n + 2, np.inf), np.full(2, np.inf),
                 np.full((M, n_slack), np.inf), np.full(L.n_params, 2 * np.pi))
    return lbx, ubx
