"""Periodic gaits by direct collocation and Ipopt.

Two kinds of problem share one transcription (:mod:`gaitopt.nlp.collocation`, implicit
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
derivatives (:mod:`gaitopt.nlp.pointwise`), whose C is compiled once per model.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Callable

import casadi as ca
import numpy as np

from gaitopt.core import codegen
from gaitopt.nlp.collocation import T_INDEX, CollocationLayout
from gaitopt.nlp.constraints import (CONSTRAINT_GROUPS, Transcription, objective_terms,
                                     point_outputs, variable_bounds)
from gaitopt.core.gait import Gait
from gaitopt.design.constraint_functions import GaitDesign
from gaitopt.hzd.virtual_constraints import virtual_constraints
from gaitopt.model.robot import Robot
from gaitopt.nlp.spec import NLPSpec, OBJECTIVES
from gaitopt.nlp.verify import Verification, verify_solution
from gaitopt.nlp.pointwise import point_functions, pointwise_derivatives, solver_functions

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


#: Ipopt's return statuses that mean it converged (to its tolerances or its acceptable ones).
IPOPT_CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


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
        multipliers: Ipopt's (lam_g, lam_x) at the solution (for warm starts).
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
    multipliers: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)

    @property
    def ipopt_converged(self) -> bool:
        """Ipopt converged (:data:`IPOPT_CONVERGED`), whether or not the verification
        passed (``success`` needs both)."""
        return self.ipopt_status in IPOPT_CONVERGED


class GaitNLP:
    """Builds the periodic-gait NLP once; :meth:`solve` re-solves it for new targets."""

    _point_opts = {"cse": True}

    def __init__(self, model: Robot, spec: NLPSpec, kind: str = "dynamic",
                 design: GaitDesign | None = None, verbose: bool = False):
        t0 = time.perf_counter()
        self.model, self.spec, self.kind, self.design = model, spec, kind, design
        # only the problem's own terms (and torque_squared, the first stage of a
        # continuation) enter the graph; their weights are parameters
        active = {k for k, v in spec.objective.items() if v > 0} | {"torque_squared"}
        # positive parts enter through epigraph slacks s >= x, s >= 0 (exact and smooth):
        # one per point for the total power, one per joint for the joint powers
        self._slack_energy = "positive_energy" in active
        self._slack_joints = bool(active & {"positive_work", "cost_of_transport"})
        n_slack = int(self._slack_energy) + model.n * int(self._slack_joints)
        self.vc = virtual_constraints(model, spec.bezier_degree) if kind == "hzd" else None
        L = self.layout = CollocationLayout(spec.intervals, spec.scheme, spec.degree, n_slack,
                                            self.vc.n_alpha if self.vc else 0, model.n)
        point = ca.Function("gait_point", [zs := ca.SX.sym("z", L.nvar)],
                            [ca.vertcat(*point_outputs(model, zs).values())], ["z"], ["y"],
                            self._point_opts)
        point_fns = self._point_functions(point)
        w = ca.MX.sym("w", L.n_w)
        # parameters: step_length, speed, μ at the mesh points, then the objective weights
        p = ca.MX.sym("p", 3 + len(OBJECTIVES))
        tr = Transcription.build(model, spec, kind, design, L, point, w, p,
                                 self._slack_energy, self._slack_joints, self.vc)
        groups = [g for group in CONSTRAINT_GROUPS for g in group(tr)]
        G = self._constraint_rows(groups)
        optimised, exact = objective_terms(tr)
        J = sum(p[3 + k] * optimised[name] for k, name in enumerate(OBJECTIVES)
                if name in active)
        # Everything evaluated point by point is one SX Function of the point's variables;
        # the rest of the NLP sees its results through the symbol Y (one column per point)
        point_offset = 1 + L.nextra
        Y_of_w = point.map(L.n_points, "serial")(
            ca.reshape(w[point_offset:point_offset + L.nvar * L.n_points], L.nvar,
                       L.n_points))
        outer = ca.Function("outer", [w, p, tr.Y], [ca.vertcat(*exact.values()), G, J])
        terms_w, G_w, J_w = outer(w, p, Y_of_w)
        self._terms = ca.Function("objective_terms", [w, p], [terms_w], ["w", "p"], ["terms"])
        self.term_names = tuple(exact)
        self.lbx, self.ubx = variable_bounds(tr)
        self._g_fun = ca.Function("nlp_constraints", [w, p], [G_w], ["w", "p"], ["g"])
        self._make_solver(point_fns, w, p, tr.Y, J, G, J_w, G_w, point_offset, verbose)
        self.build_time_s = time.perf_counter() - t0

    def _point_functions(self, point: ca.Function) -> list[ca.Function]:
        """The point Function and its derivatives (:mod:`gaitopt.nlp.pointwise`), compiled
        at -O2 with ``compile = "fast"`` (seconds, once per model: they do not depend on
        the mesh); the thin outer layer, f and g run in process (nlpsol differentiates f
        and g itself once per solve, for the parameters' multipliers, which a compiled
        Function cannot do)."""
        ip = self.spec.ipopt
        fns = point_functions(point)
        self.compiled = False
        if (ip.derivatives == "pointwise" and ip.compile == "fast"
                and codegen.find_compiler() is not None):
            lib = codegen.compile_functions(fns, "gait_point", flags=("-O2",))
            fns = [lib[f.name()] for f in fns]
            self.compiled = fns[0] is not point      # (compile_functions falls back)
        return fns

    def _constraint_rows(self, groups: list) -> ca.MX:
        """Stack the groups into g, recording each group's rows and bounds."""
        self._groups: list[tuple[str, int, int]] = []
        g, lbg, ubg, start = [], [], [], 0
        for name, expr, lb, ub in groups:
            expr = ca.vec(expr)
            n = expr.numel()
            self._groups.append((name, start, n))
            start += n
            g.append(expr)
            lbg.append(np.broadcast_to(lb, (n,)).astype(float))
            ubg.append(np.broadcast_to(ub, (n,)).astype(float))
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        return ca.vertcat(*g)

    def _make_solver(self, point_fns, w, p, Y, J, G, J_w, G_w, point_offset, verbose) -> None:
        spec = self.spec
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
        nlp = {"x": w, "p": p, "f": J_w, "g": G_w}
        self._progress = _IterationProgress(self.layout.n_w, int(G_w.numel()),
                                            3 + len(OBJECTIVES))
        opts = {"ipopt": ipopt_opts, "print_time": False,
                "iteration_callback": self._progress}
        pointwise = spec.ipopt.derivatives == "pointwise"
        derivs = lambda: pointwise_derivatives(point_fns, w, p, Y, J, G, point_offset)
        source = nlp
        # "optimized": the whole NLP (outer layer included) as one library at -O1, cached by
        # a hash of the NLP; a minute to compile, about 15% faster to solve.  CasADi's own
        # derivatives ("automatic") would be 20 MB of C: they run in process.
        if pointwise and spec.ipopt.compile == "optimized" and codegen.find_compiler():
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
        gait, ver = verify_solution(self.model, self.layout, self.spec, w, self.vc)
        ok = bool(st.get("success", False)) and ver.passed
        res = NLPResult(gait=gait, success=ok, ipopt_status=str(st.get("return_status")),
                        iterations=int(st.get("iter_count", -1)), objective=float(sol["f"]),
                        verification=ver, worst_constraint=worst, w=w,
                        build_time_s=self.build_time_s, solve_time_s=solve_time,
                        targets={"step_length": float(p[0]), "speed": float(p[1])},
                        multipliers=(np.array(sol["lam_g"]).ravel(),
                                     np.array(sol["lam_x"]).ravel()))
        return res

    def with_slacks(self, w: np.ndarray) -> np.ndarray:
        """``w`` with every slack set to its least feasible value, the positive part of the
        power it bounds (the optimal slack for that profile)."""
        L = self.layout
        if L.n_slack == 0:
            return np.asarray(w, float)
        v = L.unpack(w)
        jp = v["tau"] * (v["dq"] @ np.asarray(self.model.joint_matrix))   # tau_j φ̇_j
        cols = ([jp.sum(axis=1, keepdims=True)] if self._slack_energy else []) + (
            [jp] if self._slack_joints else [])
        return L.pack(v["T"], v["q"], v["dq"], v["ddq"], v["tau"], v["impact_velocity"],
                      v["impulse"], np.maximum(np.hstack(cols), 0.0), v["params"])

    def violations(self, w: np.ndarray, p: np.ndarray | None = None) -> dict[str, float]:
        """The largest bound violation of each named constraint group at (w, p)."""
        p = self.targets() if p is None else p
        gv = np.array(self._g_fun(w, p)).ravel()
        viol = np.maximum(self.lbg - gv, 0) + np.maximum(gv - self.ubg, 0)
        return {name: float(viol[start:start + n].max()) if n else 0.0
                for name, start, n in self._groups}

    def worst_violation(self, w: np.ndarray, p: np.ndarray) -> tuple[str, float]:
        worst = ("none", 0.0)
        for name, v in self.violations(w, p).items():
            if v > worst[1]:
                worst = (name, v)
        return worst

    def objective_terms(self, w: np.ndarray, p: np.ndarray | None = None) -> dict[str, float]:
        p = self.targets() if p is None else p
        vals = np.array(self._terms(w, p)).ravel()
        return dict(zip(self.term_names, map(float, vals)))
