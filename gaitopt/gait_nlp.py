"""Periodic gaits by direct collocation and Ipopt.

Two kinds of problem share one transcription (:mod:`gaitopt.collocation`, implicit
dynamics D(q) ddq + h + G = tau at every mesh point, T free):

``dynamic``
    states q, dq and torques tau; periodic *through the impact*: q(0) = R q(T) and
    dq(0) = R impact(q(T), dq(T)) (eqs. 2.46-2.47); swing foot on the ground at T with a
    step length and/or an average speed, descending; foot height above a clearance
    profile; knees q1, q4 >= knee_min; impact physically possible (normal impulse > 0
    inside the friction cone, old stance foot lifting off); stance-foot reaction
    unilateral inside the friction cone; torque and joint-speed bounds; optionally the
    thesis's erect torso (S1) and knee bias (S3).
``constraint_functions``
    the thesis's design (ch. 3) as an optimisation: S1..S4 (3.1)-(3.4) hold along the
    whole step, the profile is repeatable (positions, and velocities through impact if
    asked) and the swing knee never hyperextends; the objective makes the mechanical
    energy as constant as possible (∫(dV/dt)² dt or the positive energy input).

Targets (step length, speed) and the objective weights are NLP parameters, so one built
solver serves a whole sweep with warm starts and every stage of a continuation; the step
period's bounds can be changed per solve.  Positive parts (positive work, positive energy
input) are exact, through epigraph slacks in the layout.  Everything evaluated point by
point is one SX Function; the NLP's Jacobian and Hessian are assembled from its per-point
derivatives (:mod:`gaitopt.pointwise`), whose C is compiled once per model.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Callable

import casadi as ca
import numpy as np
from scipy.optimize import brentq, fsolve

from . import codegen
from .collocation import NEXTRA, NVAR, T_INDEX, CollocationLayout
from .errors import SolverError
from .gait import Gait, HeelStrike
from .gaitfuncs import GaitDesign
from .impact import impact_is_physical
from .model import BipedModel
from .nlp_spec import NLPSpec, OBJECTIVES
from .pointwise import point_functions, pointwise_derivatives, solver_functions

log = logging.getLogger(__name__)


class _IterationProgress(ca.Callback):
    """Ipopt iteration callback that forwards (iteration, objective) to a reporter."""

    def __init__(self, nx: int, ng: int, np_: int):
        ca.Callback.__init__(self)
        self.nx, self.ng, self.np_ = nx, ng, np_
        self.report: Callable[[int, float], None] | None = None
        self.k = 0
        self.construct("gait_nlp_progress", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        if name == "lam_p":
            return ca.Sparsity.dense(self.np_)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        self.k += 1
        if self.report is not None:
            self.report(self.k, float(arg[1]))
        return [0]


@dataclass(frozen=True)
class Verification:
    """Independent checks of a solved gait (other expressions than the NLP's constraints).

    Attributes:
        dynamics_residual_max: max |D ddq + h + G - tau| on a 10x finer grid, from the
            scheme's interpolating polynomials [N m].
        periodicity_error: ||q(0) - R q(T)|| + ||dq(0) - R impact(q(T), dq(T))|| [rad, rad/s].
        knee_min: smallest of q1, q4 on the fine grid [rad].
        foot_height_min: lowest swing foot on the fine grid away from both ends [m].
        friction_ratio_max: worst |F_x| / F_y of the stance foot on the fine grid.
        impulse_normal: normal impulse at heel strike [N s].
        old_stance_foot_vy: old stance foot's vertical velocity after impact [m/s].
        passed: all of the above within tolerance.
        failures: what did not pass.
    """

    dynamics_residual_max: float
    periodicity_error: float
    knee_min: float
    foot_height_min: float
    friction_ratio_max: float
    impulse_normal: float
    old_stance_foot_vy: float
    passed: bool
    failures: tuple[str, ...]


@dataclass(frozen=True)
class NLPResult:
    """What one solve returns.

    Attributes:
        gait: the solved step (mesh points; fine grid in ``gait.info``).
        success: Ipopt reported success *and* the verification passed.
        ipopt_status: Ipopt's return status string.
        iterations: Ipopt iterations.
        objective: final objective value.
        verification: the independent checks.
        worst_constraint: name and violation of the worst-violated constraint group.
        w: the solution vector (for warm starts).
        build_time_s, solve_time_s: wall times [s].
        targets: the parameter values solved for (step_length, speed).
    """

    gait: Gait
    success: bool
    ipopt_status: str
    iterations: int
    objective: float
    verification: Verification
    worst_constraint: tuple[str, float]
    w: np.ndarray
    build_time_s: float
    solve_time_s: float
    targets: dict = field(default_factory=dict)


class GaitNLP:
    """Builds the periodic-gait NLP once; :meth:`solve` re-solves it for new targets."""

    _point_opts = {"cse": True}

    def __init__(self, model: BipedModel, spec: NLPSpec, kind: str = "dynamic",
                 design: GaitDesign | None = None, verbose: bool = False):
        t0 = time.perf_counter()
        self.model, self.spec, self.kind, self.design = model, spec, kind, design
        # only the problem's own terms (and torque_squared, the first stage of a
        # continuation) enter the graph; their weights are parameters
        active = {k for k, v in spec.objective.items() if v > 0} | {"torque_squared"}
        # positive parts enter through epigraph slacks s >= x, s >= 0 (exact and smooth):
        # one per point for the total power, five for the joint powers
        self._slack_energy = "positive_energy" in active
        self._slack_joints = bool(active & {"positive_work", "cost_of_transport"})
        n_slack = int(self._slack_energy) + 5 * int(self._slack_joints)
        L = self.layout = CollocationLayout(spec.intervals, spec.scheme, spec.degree, n_slack)
        M, m = L.n_points, model
        # Everything evaluated point by point is one SX Function of the point's variables
        # z = (q, dq, ddq, tau); the rest of the NLP sees its results through the symbol Y
        # (one column per point) and is cheap.  Derivatives are assembled from per-point
        # derivatives (gaitopt.pointwise) or left to CasADi.
        zs = ca.SX.sym("z", NVAR)
        qs, dqs, ddqs, taus = zs[0:5], zs[5:10], zs[10:15], zs[15:20]
        xc3_s = m.torso_com(qs)[0]
        outputs = {"dyn": m.dynamics_residual(qs, dqs, ddqs, taus), "foot": m.swing_foot(qs),
                   "grf": m.stance_force(qs, dqs, ddqs), "joint_power": taus * dqs,
                   "tau_sq": ca.sumsqr(taus), "xc3": xc3_s, "vc3": ca.jtimes(xc3_s, qs, dqs)}
        point = ca.Function("gait_point", [zs], [ca.vertcat(*outputs.values())], ["z"], ["y"],
                            self._point_opts)
        pointwise = spec.ipopt.derivatives == "pointwise"
        compiler = codegen.find_compiler() is not None
        point_fns = point_functions(point)
        self.compiled = False
        if pointwise and spec.ipopt.compile == "fast" and compiler:
            # the point functions, compiled at -O2 (seconds, once per model: they do not
            # depend on the mesh) for the derivatives, which are most of the work; the thin
            # outer layer, f and g run in process (nlpsol differentiates f and g itself once
            # per solve, for the parameters' multipliers, which a compiled Function cannot do)
            lib = codegen.compile_functions(point_fns, "gait_point", flags=("-O2",))
            point_fns = [lib[f.name()] for f in point_fns]
            self.compiled = point_fns[0] is not point      # (compile_functions falls back)
        w = ca.MX.sym("w", L.n_w)
        # parameters: step_length, speed, μ at the mesh points, then the objective weights
        p = ca.MX.sym("p", 3 + len(OBJECTIVES))
        V = L.unpack(w)
        T, Q, DQ, DDQ = V["T"], V["q"], V["dq"], V["ddq"]
        Y = ca.MX.sym("Y", point.size1_out(0), M)
        rows, r0 = {}, 0
        for name, e in outputs.items():
            rows[name] = Y[r0:r0 + e.numel(), :]
            r0 += e.numel()
        dyn, foot, grf, joint_power, tau_sq, xc3, vc3 = rows.values()
        power = ca.sum1(joint_power)
        self._groups: list[tuple[str, int, int]] = []
        g, lbg, ubg = [], [], []

        def add(name, expr, lb, ub):
            expr = ca.vec(expr)
            n = expr.numel()
            self._groups.append((name, sum(e.numel() for e in g), n))
            g.append(expr)
            lbg.append(np.broadcast_to(lb, (n,)).astype(float))
            ubg.append(np.broadcast_to(ub, (n,)).astype(float))

        add("dynamics", dyn, 0, 0)
        X, F = ca.vertcat(Q, DQ), ca.vertcat(DQ, DDQ)
        add("collocation", ca.vertcat(*[ca.vec(e) for e in L.collocation_equations(T, X, F)]),
            0, 0)
        qT, dqT = Q[:, -1], DQ[:, -1]
        dxa_plus, impulse = V["impact_velocity"], V["impulse"]
        add("impact", m.impact_residual(qT, dqT, dxa_plus, impulse), 0, 0)
        dq_plus = ca.mtimes(ca.DM(m.N), dxa_plus[:5])
        v_old = dxa_plus[5:7]
        R = ca.DM(m.R)
        add("periodicity_q", Q[:, 0] - ca.mtimes(R, qT), 0, 0)
        if spec.periodic_velocity:
            add("periodicity_dq", DQ[:, 0] - ca.mtimes(R, dq_plus), 0, 0)
        add("heel_strike_height", foot[1, -1], 0, 0)
        add("heel_strike_descending", m.swing_foot_velocity(qT, dqT)[1], -np.inf, 0)
        if spec.step_length is not None:
            add("step_length", foot[0, -1] - p[0], 0, 0)
        if spec.speed is not None and kind == "dynamic":
            add("speed", foot[0, -1] - p[1] * T, 0, 0)
        frac = L.point_fractions()
        profile = 4 * spec.clearance * frac * (1 - frac)
        inner = slice(1, M - 1)
        # the clearance profile enters through the bounds: one compiled NLP serves all
        add("foot_clearance", foot[1, inner], profile[inner], np.inf)
        mu = p[2]    # the cone, tightened by friction_margin, is imposed at the mesh points
        if spec.impact_constraints:
            add("impact_impulse_normal", impulse[1], spec.impulse_min, np.inf)
            add("impact_friction", ca.vertcat(impulse[0] - mu * impulse[1],
                                              -impulse[0] - mu * impulse[1]), -np.inf, 0)
            add("impact_old_foot_lifts", v_old[1], 0, np.inf)
        if spec.ground_constraints:
            add("ground_reaction_normal", grf[1, :],
                spec.normal_force_min * m.params.total_mass * m.params.g, np.inf)
            add("ground_reaction_friction", ca.vertcat(grf[0, :] - mu * grf[1, :],
                                                       -grf[0, :] - mu * grf[1, :]), -np.inf, 0)
        # knees on the scheme's interpolant between the points (linear in w)
        for s_loc in (0.25, 0.75):
            knees = L.state_between(T, X, F, s_loc)[[1, 4], :]
            add(f"knee_between_points_{s_loc}", knees, spec.knee_min, np.inf)
        theta3 = Q[0, :] - Q[1, :] - Q[2, :]
        # Equalities implied by others are left out: redundant equations make the constraint
        # Jacobian rank deficient and stall Ipopt.  Relabelling keeps the torso angle and
        # mirrors the feet about the torso, so with q(0) = R q(T) imposed, S1 and S4 at the
        # first point repeat S1 and S4 at the last; S2 at a start from rest reads 0 = 0.
        after_start = slice(1, M)
        if spec.erect_torso or kind == "constraint_functions":
            add("erect_torso_S1", theta3[after_start], 0, 0)
        elif spec.torso_tilt_max is not None:
            add("torso_tilt", theta3, -spec.torso_tilt_max, spec.torso_tilt_max)
        sigma = spec.knee_bias if spec.knee_bias is not None else (
            design.knee_bias if kind == "constraint_functions" and design else None)
        if sigma is not None:
            add("knee_bias_S3", Q[1, :] - sigma, 0, 0)
        if kind == "constraint_functions":
            if spec.start_from_rest:       # the thesis's S2' = λ S2 from S2(0) = -Vp
                tp = ca.DM(frac[1:]).T * T
                add("speed_S2", vc3[after_start] - p[1] * (1 - ca.exp(design.lam * tp)), 0, 0)
            else:
                add("speed_S2", vc3 - p[1], 0, 0)
            add("coordination_S4", (2 * xc3 - foot[0, :])[after_start], 0, 0)

        # ---- objective
        c = ca.DM(L.quadrature_weights())
        mgL = m.params.total_mass * m.params.g * ca.fmax(foot[0, -1], 1e-3)
        integral = lambda row: T * ca.mtimes(row, c)
        S = V["slack"]
        if self._slack_energy:
            add("positive_energy_slack", S[0, :] - power, 0, np.inf)
        if self._slack_joints:
            add("positive_work_slack", S[-5:, :] - joint_power, 0, np.inf)
        pos_work_exact = integral(ca.sum1(ca.fmax(joint_power, 0)))
        pos_work = integral(ca.sum1(S[-5:, :])) if self._slack_joints else pos_work_exact
        terms = {        # as optimised (slacks equal the positive parts at an optimum)
            "torque_squared": integral(tau_sq),
            "positive_work": pos_work,
            "cost_of_transport": pos_work / mgL,
            "energy_rate_squared": integral(power ** 2),
            "positive_energy": integral(S[0, :]) if self._slack_energy else None,
        }
        J = sum(p[3 + k] * terms[name] for k, name in enumerate(OBJECTIVES) if name in active)
        # reported: the exact positive parts, evaluated from the profile itself
        exact = dict(terms, positive_work=pos_work_exact, cost_of_transport=pos_work_exact / mgL,
                     positive_energy=integral(ca.fmax(power, 0)))
        point_offset = 1 + NEXTRA
        Y_of_w = point.map(M, "serial")(ca.reshape(w[point_offset:point_offset + NVAR * M],
                                                   NVAR, M))
        def of_w(*exprs):
            """The expressions of (w, p, Y) as expressions of (w, p)."""
            out = ca.Function("outer", [w, p, Y], list(exprs))(w, p, Y_of_w)
            return out if len(exprs) > 1 else (out[0] if isinstance(out, (list, tuple)) else out)
        self._terms = ca.Function("objective_terms", [w, p], [of_w(ca.vertcat(*exact.values()))],
                                  ["w", "p"], ["terms"])
        self.term_names = tuple(exact)

        # ---- bounds
        lbx = np.full(L.n_w, -np.inf)
        ubx = np.full(L.n_w, np.inf)
        big = 1e3
        lo = {"q": np.full(5, -np.pi), "dq": np.full(5, -spec.joint_speed_max),
              "ddq": np.full(5, -big), "tau": np.full(5, -spec.torque_max)}
        hi = {"q": np.full(5, np.pi), "dq": np.full(5, spec.joint_speed_max),
              "ddq": np.full(5, big), "tau": np.full(5, spec.torque_max)}
        lo["q"][[1, 4]] = spec.knee_min
        if not spec.ankle_torque:
            lo["tau"][0] = hi["tau"][0] = 0.0
        rep = lambda d: [np.tile(d[k], (M, 1)) for k in ("q", "dq", "ddq", "tau")]
        lows, highs = rep(lo), rep(hi)
        if spec.start_from_rest:
            lows[1][0] = highs[1][0] = 0.0          # dq(0) = 0
        lbx = L.pack(spec.period_min, *lows, np.full(7, -np.inf), np.full(2, -np.inf),
                     np.zeros((M, n_slack)))
        ubx = L.pack(spec.period_max, *highs, np.full(7, np.inf), np.full(2, np.inf),
                     np.full((M, n_slack), np.inf))
        self.lbx, self.ubx = lbx, ubx
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        G = ca.vertcat(*g)
        self._g_fun = ca.Function("nlp_constraints", [w, p], [of_w(G)], ["w", "p"], ["g"])

        ipopt_opts = {"max_iter": spec.ipopt.max_iter, "tol": spec.ipopt.tol,
                      "constr_viol_tol": spec.ipopt.constr_viol_tol,
                      "acceptable_tol": spec.ipopt.acceptable_tol,
                      "acceptable_constr_viol_tol": spec.ipopt.acceptable_constr_viol_tol,
                      "linear_solver": spec.ipopt.linear_solver,
                      "print_level": 5 if verbose else 0, "sb": "yes",
                      "mu_strategy": spec.ipopt.mu_strategy,
                      # regularise the constraint Jacobian at every iteration, not only after
                      # Ipopt has detected it to be rank deficient
                      "perturb_always_cd": "yes" if spec.ipopt.jacobian_regularization else "no"}
        J_w, G_w = of_w(J, G)
        nlp = {"x": w, "p": p, "f": J_w, "g": G_w}
        self._progress = _IterationProgress(L.n_w, int(nlp["g"].numel()), 3 + len(OBJECTIVES))
        opts = {"ipopt": ipopt_opts, "print_time": False,
                "iteration_callback": self._progress}
        derivs = lambda: pointwise_derivatives(point_fns, w, p, Y, J, G, point_offset)
        source = nlp
        # "optimized": the whole NLP (outer layer included) as one library at -O1, cached by
        # a hash of the NLP; a minute to compile, about 15% faster to solve.  CasADi's own
        # derivatives ("automatic") would be 20 MB of C: they run in process.
        if pointwise and spec.ipopt.compile == "optimized" and compiler:
            key = (ca.Function("gait_nlp_fg", [w, p], [J_w, G_w]).serialize()
                   + f"|derivatives={spec.ipopt.derivatives}")
            # (the derivatives are built only when the library is not cached)
            lib = codegen.compile_nlp(lambda: solver_functions(derivs(), w, p, J_w, G_w),
                                      "gait_nlp", key, ("-O1",))
            if lib is not None:
                source, self.compiled = str(lib), True
        if source is nlp and pointwise:
            opts = {**opts, **derivs()}
        self.solver = ca.nlpsol("gait_nlp", "ipopt", source, opts)
        self._solver_source, self._solver_opts = source, opts
        self._warm_solver = None
        self.build_time_s = time.perf_counter() - t0

    # Ipopt's warm start: start from the given multipliers as well as the primal point
    # (measured on the 13-speed sweep: smaller mu_init and bound pushes make Ipopt's
    # adaptive barrier update stall, 3-50x more iterations on some speeds)
    WARM_START = {"warm_start_init_point": "yes"}

    def _warm(self) -> ca.Function:
        """The same NLP (same compiled library) with Ipopt's warm-start options."""
        if self._warm_solver is None:
            opts = dict(self._solver_opts)
            opts["ipopt"] = {**opts["ipopt"], **self.WARM_START}
            self._warm_solver = ca.nlpsol("gait_nlp_warm", "ipopt", self._solver_source, opts)
        return self._warm_solver

    # ------------------------------------------------------------- guesses
    def initial_guess(self, step_length: float, period: float) -> np.ndarray:
        """A posture for the step length and its relabelled mirror, linear in time, with a
        swing-knee bump that lifts the foot; tau from inverse dynamics."""
        m, L = self.model, self.layout
        reach = 1.6 * m.params.leg_length          # an unreachable target still gets a guess
        q_T = heel_strike_posture(m, min(step_length, reach))
        q_0 = m.R @ q_T
        s = L.point_fractions()[:, None]
        bump = np.array([0, 0, 0, 0.2, 0.5])          # lift the swing foot mid-step
        w = np.pi / period
        q = q_0 + s * (q_T - q_0) + np.sin(np.pi * s) * bump
        dq = (q_T - q_0) / period + w * np.cos(np.pi * s) * bump
        ddq = -w * w * np.sin(np.pi * s) * bump
        tau = np.array(m.inverse_dynamics(q.T, dq.T, ddq.T)).T
        tau = np.clip(tau, -self.spec.torque_max, self.spec.torque_max)
        if not self.spec.ankle_torque:
            tau[:, 0] = 0.0
        return L.pack(period, q, dq, ddq, tau, *self._impact_guess(q[-1], dq[-1]))

    def _impact_guess(self, q, dq):
        dq_plus, F, v_old = (np.array(v).ravel() for v in self.model.impact_full(q, dq))
        return np.r_[self.model.M @ dq_plus, v_old], F

    def guess_from_gait(self, gait: Gait, period: float | None = None) -> np.ndarray:
        """Resample a Gait (DAE design or saved file) onto the mesh."""
        T = period or gait.step_period
        t = self.layout.point_fractions() * gait.step_period
        q, dq, ddq = gait.sample(t)
        scale = gait.step_period / T
        dq, ddq = dq * scale, ddq * scale ** 2
        tau = np.array(self.model.inverse_dynamics(q.T, dq.T, ddq.T)).T
        tau = np.clip(tau, -self.spec.torque_max, self.spec.torque_max)
        if not self.spec.ankle_torque:
            tau[:, 0] = 0.0
        return self.layout.pack(T, q, dq, ddq, tau, *self._impact_guess(q[-1], dq[-1]))

    # --------------------------------------------------------------- solve
    def targets(self, step_length: float | None = None, speed: float | None = None,
                weights: dict | None = None) -> np.ndarray:
        sl = step_length if step_length is not None else (self.spec.step_length or 0.0)
        sp = speed if speed is not None else (
            self.spec.speed if self.spec.speed is not None else
            (self.design.speed if self.design else 0.0))
        mu = self.spec.friction * (1.0 - self.spec.friction_margin)
        weights = dict(weights if weights is not None else self.spec.objective)
        # slacks whose terms all have zero weight would be pushed to infinity by Ipopt's
        # barrier (their optimum under it is s ≈ 2 μ / price): they get a small price
        groups = {"positive_energy": ("positive_energy",) if self._slack_energy else (),
                  "positive_work": ("positive_work", "cost_of_transport")
                  if self._slack_joints else ()}
        for term, users in groups.items():
            if users and not any(weights.get(k, 0.0) > 0 for k in users):
                weights[term] = 1e-2
        return np.r_[sl, sp, mu, [float(weights.get(k, 0.0)) for k in OBJECTIVES]]

    def solve(self, w0: np.ndarray, step_length: float | None = None,
              speed: float | None = None, lam_g0=None, lam_x0=None,
              progress: Callable[[int, float], None] | None = None,
              weights: dict | None = None,
              period: tuple[float, float] | None = None) -> NLPResult:
        """Solve from ``w0`` for the given targets (objective weights and step-period bounds
        ``period``, default the problem's); ``progress(iteration, objective)`` is called at
        every Ipopt iteration."""
        p = self.targets(step_length, speed, weights)
        w0 = self.with_slacks(w0)
        self._progress.report, self._progress.k = progress, 0
        lbx, ubx = self.lbx, self.ubx
        if period is not None:
            lbx, ubx, w0 = lbx.copy(), ubx.copy(), w0.copy()
            lbx[T_INDEX], ubx[T_INDEX] = period
            w0[T_INDEX] = min(max(w0[T_INDEX], period[0]), period[1])
        args = dict(x0=w0, p=p, lbx=lbx, ubx=ubx, lbg=self.lbg, ubg=self.ubg)
        solver = self.solver
        if lam_g0 is not None:
            args.update(lam_g0=lam_g0, lam_x0=lam_x0)
            solver = self._warm()
        t0 = time.perf_counter()
        sol = solver(**args)
        solve_time = time.perf_counter() - t0
        st = solver.stats()
        w = np.array(sol["x"]).ravel()
        worst = self.worst_violation(w, p)
        gait, ver = self._gait_and_verification(w)
        ok = bool(st.get("success", False)) and ver.passed
        res = NLPResult(gait=gait, success=ok, ipopt_status=str(st.get("return_status")),
                        iterations=int(st.get("iter_count", -1)), objective=float(sol["f"]),
                        verification=ver, worst_constraint=worst, w=w,
                        build_time_s=self.build_time_s, solve_time_s=solve_time,
                        targets={"step_length": float(p[0]), "speed": float(p[1])})
        object.__setattr__(res, "_lam", (np.array(sol["lam_g"]).ravel(),
                                         np.array(sol["lam_x"]).ravel()))
        return res

    def with_slacks(self, w: np.ndarray) -> np.ndarray:
        """``w`` with every slack set to its least feasible value, the positive part of the
        power it bounds (the optimal slack for that profile)."""
        L = self.layout
        if L.n_slack == 0:
            return np.asarray(w, float)
        v = L.unpack(w)
        jp = v["tau"] * v["dq"]
        cols = ([jp.sum(axis=1, keepdims=True)] if self._slack_energy else []) + (
            [jp] if self._slack_joints else [])
        return L.pack(v["T"], v["q"], v["dq"], v["ddq"], v["tau"], v["impact_velocity"],
                      v["impulse"], np.maximum(np.hstack(cols), 0.0))

    def worst_violation(self, w: np.ndarray, p: np.ndarray) -> tuple[str, float]:
        gv = np.array(self._g_fun(w, p)).ravel()
        viol = np.maximum(self.lbg - gv, 0) + np.maximum(gv - self.ubg, 0)
        worst = ("none", 0.0)
        for name, start, n in self._groups:
            v = float(viol[start:start + n].max()) if n else 0.0
            if v > worst[1]:
                worst = (name, v)
        return worst

    def objective_terms(self, w: np.ndarray, p: np.ndarray | None = None) -> dict[str, float]:
        p = self.targets() if p is None else p
        vals = np.array(self._terms(w, p)).ravel()
        return dict(zip(self.term_names, map(float, vals)))

    # -------------------------------------------------------- verification
    def _gait_and_verification(self, w: np.ndarray) -> tuple[Gait, Verification]:
        m, L, spec = self.model, self.layout, self.spec
        vals = L.unpack(w)
        T = vals["T"]
        t = L.point_fractions() * T
        q, dq, ddq, tau = vals["q"], vals["dq"], vals["ddq"], vals["tau"]
        fine = L.interpolate(T, vals, refine=10)
        qf, dqf, ddqf, tauf = (fine[k].T for k in ("q", "dq", "ddq", "tau"))
        # residual of the dynamics between the points, from the interpolants
        res = np.array(m.dynamics_residual(qf, dqf, ddqf, tauf))
        dyn_max = float(np.abs(res).max())
        footf = np.array(m.swing_foot(qf))
        grff = np.array(m.stance_force(qf, dqf, ddqf))
        n_f = footf.shape[1]
        edge = max(2, n_f // (10 * spec.intervals))
        foot_min = float(footf[1, edge:-edge].min())
        fy = np.maximum(grff[1], 1e-9)
        fr_max = float(np.max(np.abs(grff[0]) / fy))
        knee_min = float(min(qf[1].min(), qf[4].min()))
        dq_plus, F, v_old = (np.array(v).ravel() for v in m.impact_full(q[-1], dq[-1]))
        q_next, dq_next = m.R @ q[-1], m.R @ dq_plus
        per = float(np.linalg.norm(q[0] - q_next))
        if spec.periodic_velocity:
            per += float(np.linalg.norm(dq[0] - dq_next))
        failures = []
        if dyn_max > spec.verify_residual * spec.torque_max:
            failures.append(f"dynamics residual {dyn_max:.3g} N m between mesh points "
                            f"(> {spec.verify_residual:g} x torque_max)")
        if per > 1e-6:
            failures.append(f"periodicity error {per:.3g}")
        # the physical check: no hyperextension anywhere (knee_min itself is a design margin)
        if knee_min < min(spec.knee_min, 0.0) - 1e-3:
            failures.append(f"knee hyperextended: {knee_min:.4f} rad between mesh points")
        if foot_min < -1e-3:
            failures.append(f"swing foot {foot_min * 1e3:.2f} mm below ground between points")
        if fr_max > spec.friction + 1e-6 or grff[1].min() < -1e-6:
            failures.append(f"stance-foot friction ratio {fr_max:.3g} (μ = {spec.friction})")
        phys, why = impact_is_physical(float(F[1]), float(v_old[1]),
                                       abs(float(F[0])) / max(float(F[1]), 1e-12),
                                       spec.friction, tol=1e-6)
        if not phys:
            failures.append(why)
        ver = Verification(dynamics_residual_max=dyn_max, periodicity_error=per,
                           knee_min=knee_min, foot_height_min=foot_min,
                           friction_ratio_max=fr_max, impulse_normal=float(F[1]),
                           old_stance_foot_vy=float(v_old[1]), passed=not failures,
                           failures=tuple(failures))
        K = np.array(m.kinetic_energy(q.T, dq.T)).ravel()
        P = np.array(m.potential_energy(q.T)).ravel()
        foot = np.array(m.swing_foot(q.T)).T
        grf = np.array(m.stance_force(q.T, dq.T, ddq.T)).T
        hs = HeelStrike(t=T, q=q[-1], dq_minus=dq[-1], dq_plus=dq_plus, q_next=q_next,
                        dq_next=dq_next, impulse=F, old_stance_foot_vy=float(v_old[1]),
                        physical=phys, reason=why)
        Vf = np.array(m.energy(qf, dqf)).ravel()
        info = {"grf": grf, "t_fine": fine["t"], "q_fine": fine["q"], "dq_fine": fine["dq"],
                "ddq_fine": fine["ddq"], "tau_fine": fine["tau"], "V_fine": Vf,
                "grf_fine": grff.T}
        gait = Gait(t=t, q=q, dq=dq, ddq=ddq, tau=tau, K=K, P=P, V=K + P, foot=foot,
                    heel_strike=hs, status="solved", reason="", source="nlp",
                    residual_max=dyn_max, info=info)
        return gait, ver


def heel_strike_posture(model: BipedModel, step_length: float, knee: float = 0.1) -> np.ndarray:
    """A posture with the swing foot on the ground ``step_length`` ahead, torso erect, stance
    knee ``knee``, hip midway between the feet."""
    l1, l2 = model.params.l[0], model.params.l[1]
    half = 0.5 * step_length
    if half >= 0.98 * (l1 + l2):
        raise SolverError(f"step length {step_length} m is longer than the legs can reach")
    q0 = brentq(lambda a: l1 * np.sin(a) + l2 * np.sin(a - knee) - half, -1.5, 1.5)
    q = np.array([q0, knee, q0 - knee, 0.0, knee])

    def foot_err(v):
        qq = q.copy()
        qq[3], qq[4] = v
        return np.array(model.swing_foot(qq)).ravel() - [step_length, 0.0]
    q34, info, ier, _ = fsolve(foot_err, [2 * q0 - knee, knee], full_output=True)
    q[3], q[4] = q34
    if ier != 1 or np.abs(foot_err(q34)).max() > 1e-8:
        raise SolverError(f"no posture reaches a step length of {step_length} m")
    return q
