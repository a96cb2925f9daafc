"""The multi-domain gait NLP: a cycle of domains by direct collocation, solved by Ipopt.

Every domain d has its own mesh (:class:`~gaitopt.nlp.collocation.CollocationLayout`,
the one-domain NLP's schemes on the floating coordinates z) and its own free duration
T_d; every point carries z, ż, z̈ (n + 2 each), the motors' torques u and the forces λ of
the domain's contacts (tangential, normal: 2 a foot).  Per domain:

* the floating-base dynamics D z̈ + h + G = B u + J_Cᵀ λ and the contacts' acceleration
  J_C z̈ + J̇_C ż = 0 at every point (:mod:`gaitopt.model.floating`), the collocation
  equations between points;
* unilateral forces inside the friction cone, λ_n ≥ 0 and |λ_t| ≤ μ λ_n;
* the feet off the ground above it, the free swing foot above ``clearance`` over the
  domain's middle half, a foot that lifted at the domain's start above
  ``trailing_clearance`` over its second half, the knees not hyperextended, |u| ≤ u_max,
  |φ̇| ≤ φ̇_max; an ankle
  motor only while the stance foot is on the ground (in flight it has nothing to push on);
* the guard at the domain's end: a landing foot on the ground and moving down
  (touchdown), a lifting foot's normal force zero (lift-off);

and per edge the reset: the identity, or the plastic impact with the next contact set
(D (ż⁺ − ż⁻) = J_Cᵀ Λ, J_C ż⁺ = 0, Λ_n ≥ 0 inside the cone), then the support exchange if
the edge relabels.  The last edge closes the cycle onto the first domain's start, except
for the base's forward position: the stride is what that moved.  The average speed is
fixed (stride / Σ T_d), each domain's share of the cycle bounded below.  The contacts hold
by the edges: a foot is put on the ground by its touchdown and stopped by its impact, so a
domain's start has no contact equations of its own (they would repeat the edge's).

Objective: ∫ (|u|² + w_a |ẍ|²) dt / stride, the squared torque per metre with a small weight
on the joints' accelerations.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import casadi as ca
import numpy as np

from gaitopt.model.floating import CONTACT_NAMES, FloatingModel
from gaitopt.nlp.cycle_layout import CycleLayout
from gaitopt.nlp.cycle_spec import (LOCK_NAMES, SWAP, CycleSpec, DomainSpec, edge_feet,
                                    edge_locks, impact_set)
from gaitopt.nlp.pointwise import blockwise_derivatives, point_functions

#: Ipopt statuses taken as solved.
SOLVED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


def _impulses(contacts: tuple[str, ...], locks: tuple[str, ...]) -> int:
    """Multipliers of a constraint set: 2 a foot (tangential, normal), 1 a locked knee."""
    return 2 * len(contacts) + len(locks)


@dataclass(frozen=True)
class CycleSolution:
    """A solved (or failed) cycle: the decision vector, unpacked, and the solver's word.

    Attributes:
        values: per domain a dict T, z, dz, ddz, u, lam ((M, k) arrays, points in time
            order); per edge a dict dz_plus, impulse (None for an identity edge).
        w: the decision vector; multipliers: Ipopt's (lam_g, lam_x) for warm starts.
        status: Ipopt's return status; iterations; solve_time_s; build_time_s.
        objective: ∫|u|² dt / stride [N² m s / m]; speed: the speed solved for [m/s].
        violations: each constraint group's largest violation at the solution.
    """

    values: tuple
    edges: tuple
    w: np.ndarray
    multipliers: tuple
    status: str
    iterations: int
    solve_time_s: float
    build_time_s: float
    objective: float
    speed: float
    violations: dict

    @property
    def solved(self) -> bool:
        return self.status in SOLVED


class CycleNLP:
    """The NLP of a :class:`CycleSpec` for one robot, built once (solve it many times).

    Decision vector: :mod:`gaitopt.nlp.cycle_layout`; the nonlinear functions of
    one point (the dynamics' residual, the contacts' acceleration, the feet) are one SX
    Function per domain, whose derivatives are assembled point by point
    (:func:`~gaitopt.nlp.pointwise.blockwise_derivatives`)."""

    def __init__(self, robot, spec: CycleSpec):
        t0 = time.perf_counter()
        self.robot, self.spec = robot, spec
        self.model = fm = FloatingModel(robot)
        self.nf, self.m = fm.nf, robot.input_matrix.shape[1]
        self.layout = lay = CycleLayout(spec, fm.nf, self.m, [
            _impulses(*self.impact_set(i)) if d.reset == "impact" else None
            for i, d in enumerate(spec.domains)], [_impulses(d.contacts, d.locks)
                                                   for d in spec.domains])
        self.layouts, self.n_point, self.offsets = lay.meshes, lay.n_point, lay.offsets
        self.w = w = ca.MX.sym("w", lay.n_w)
        self.edge_sym, self.sym = lay.edge_blocks(w), lay.domain_blocks(w)
        self.point_fns, self.Y = [], []
        for i, d in enumerate(spec.domains):
            point = self._point_function(i, d)
            self.point_fns.append(point_functions(point))
            self.Y.append(ca.MX.sym(f"Y{i}", point.size1_out(0), lay.meshes[i].n_points))
        self.groups: list[tuple[str, ca.MX, np.ndarray, np.ndarray]] = []
        self.p = ca.MX.sym("speed")            # a parameter: a sweep re-solves, never rebuilds
        self.lbw, self.ubw = lay.bounds(robot)
        for i in range(len(spec.domains)):
            self._domain_constraints(i)
            self._edge_constraints(i)
        self._cycle_constraints()
        g = ca.vertcat(*[e for _, e, _, _ in self.groups])
        self.lbg = np.concatenate([lb for *_, lb, _ in self.groups])
        self.ubg = np.concatenate([ub for *_, ub in self.groups])
        f = self._objective()
        p = self.p
        blocks = list(zip(self.point_fns, self.Y, self.offsets))
        derivs = blockwise_derivatives(blocks, w, p, f, g)
        Y_of_w = [fns[0].map(Y.size2(), "serial")(ca.reshape(
            w[o:o + fns[0].size1_in(0) * Y.size2()], fns[0].size1_in(0), Y.size2()))
            for fns, Y, o in blocks]
        fg = ca.Function("fg", [w, p, *self.Y], [f, g])(w, p, *Y_of_w)
        self._g = ca.Function("cycle_constraints", [w, p], [fg[1]])
        self._stride = ca.Function("cycle_stride", [w], [ca.Function(
            "s", [w, *self.Y], [self.stride])(w, *Y_of_w)])
        opts = {"ipopt": {"print_level": 0, "sb": "yes", "max_iter": spec.max_iter,
                          "tol": spec.tol, "acceptable_tol": 1e-6, "acceptable_iter": 10,
                          "linear_solver": "mumps", "mu_strategy": "adaptive"},
                "print_time": False, **derivs}
        self._problem, self._opts = {"x": w, "p": p, "f": fg[0], "g": fg[1]}, opts
        self.solver = ca.nlpsol("cycle", "ipopt", self._problem, opts)
        self._warm_solver = None
        self.coarse = None          # the half mesh of a cold solve (cycle_solve), once built
        self.build_time_s = time.perf_counter() - t0

    def _point_function(self, i: int, d: DomainSpec) -> ca.Function:
        """φ(v) of one point of domain i: [the dynamics' residual (n + 2); the contacts'
        acceleration (2 a contact); the feet (stance x, y, swing x, y)]."""
        fm, nf = self.model, self.nf
        v = ca.SX.sym("v", self.n_point[i])
        z, dz, ddz = v[:nf], v[nf:2 * nf], v[2 * nf:3 * nf]
        u, lam = v[3 * nf:3 * nf + self.m], v[3 * nf + self.m:]
        rows = fm.contact_rows(d.contacts)
        full = ca.SX.zeros(4)
        for j, r in enumerate(rows):
            full[r] = lam[j]
        acc = fm.contact_acceleration(z, dz, ddz)
        A = ca.DM(fm.lock_rows(d.locks))              # the locks' torques act through Aᵀ
        residual = fm.dynamics_residual(z, dz, ddz, u, full) - ca.mtimes(A.T, lam[len(rows):])
        y = ca.vertcat(residual, acc[rows] if rows else ca.SX(0, 1), ca.vec(fm.feet(z)))
        return ca.Function(f"cycle_point_{i}", [v], [y], {"cse": True})

    def impact_set(self, i: int) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """The contacts and locks of edge i's impact, in its domain's labels (before
        relabelling): :func:`~gaitopt.nlp.cycle_spec.impact_set`."""
        a, b = self.spec.domains[i], self.spec.domains[(i + 1) % len(self.spec.domains)]
        return impact_set(a, b)

    def pack(self, domains: list[dict], edges: list[dict | None]) -> np.ndarray:
        """w from per-domain and per-edge dicts (:meth:`CycleLayout.pack`)."""
        return self.layout.pack(domains, edges)

    def unpack(self, w: np.ndarray) -> tuple[list[dict], list[dict | None]]:
        """The inverse of :meth:`pack`."""
        return self.layout.unpack(w)

    # ---------------------------------------------------------- constraints
    def _add(self, name: str, expr, lb, ub) -> None:
        expr = ca.vec(expr if isinstance(expr, ca.MX) else ca.MX(expr))
        k = expr.numel()
        if k:
            self.groups.append((name, expr, np.broadcast_to(np.asarray(lb, float), k).copy(),
                                np.broadcast_to(np.asarray(ub, float), k).copy()))

    def _friction(self, name: str, lam, mu: float) -> None:
        for j in range(0, lam.shape[0], 2):
            t_, n_ = lam[j, :], lam[j + 1, :]
            self._add(f"{name}_normal", n_, 0.0, np.inf)
            self._add(f"{name}_cone", ca.vertcat(t_ - mu * n_, -t_ - mu * n_), -np.inf, 0.0)

    def _domain_constraints(self, i: int) -> None:
        s, d, v, lay = self.spec, self.spec.domains[i], self.sym[i], self.layouts[i]
        fm, name = self.model, d.name
        n = self.robot.n
        M, Y, nf = lay.n_points, self.Y[i], self.nf
        self._add(f"{name}: dynamics", Y[:nf, :], 0.0, 0.0)
        X, F = ca.vertcat(v["z"], v["dz"]), ca.vertcat(v["dz"], v["ddz"])
        self._add(f"{name}: collocation", ca.vertcat(*lay.collocation_equations(v["T"], X, F)),
                  0.0, 0.0)
        rows = fm.contact_rows(d.contacts)
        if rows:
            self._add(f"{name}: contact acceleration", Y[nf:nf + len(rows), :], 0.0, 0.0)
            self._friction(f"{name}: contact force", v["lam"][:len(rows), :], s.friction)
        if d.locks:
            A = ca.DM(fm.lock_rows(d.locks))
            self._add(f"{name}: locked knees", ca.mtimes(A, v["ddz"]), 0.0, 0.0)
        feet = Y[nf + len(rows):, :]              # stance x, y, swing x, y per point
        nxt = s.domains[(i + 1) % len(s.domains)]
        landed, _ = edge_feet(d, nxt)
        prev = s.domains[i - 1]
        lifted_before = [SWAP[f] if prev.relabel else f for f in edge_feet(prev, d)[1]]
        frac = lay.point_fractions()
        for k, foot in enumerate(CONTACT_NAMES):
            if foot in d.contacts:
                continue
            y = feet[2 * k + 1, :]
            keep = np.ones(M, bool)
            if foot in landed:
                keep[-1] = False                       # = 0 by the guard
            if foot in lifted_before:
                keep[0] = False                        # = 0: it has just left the ground
            self._add(f"{name}: {foot} above ground", y[np.flatnonzero(keep)], 0.0, np.inf)
            if foot == "swing_foot" and d.clearance > 0:
                mid = np.flatnonzero((frac >= 0.25) & (frac <= 0.75))
                self._add(f"{name}: clearance", y[mid], d.clearance, np.inf)
            if foot in lifted_before and d.trailing_clearance > 0:
                late = np.flatnonzero(frac >= 0.5)
                self._add(f"{name}: trailing clearance", y[late], d.trailing_clearance,
                          np.inf)
        self._knees(i, d, v, nxt)
        B = ca.DM(np.asarray(self.robot.joint_matrix))
        self._add(f"{name}: joint speeds", ca.mtimes(B.T, v["dz"][:n, :]),
                  -s.joint_speed_max, s.joint_speed_max)
        self._add(f"{name}: share of the cycle", v["T"] - d.min_fraction * self.period, 0.0,
                  np.inf)
        # the guard at the domain's end
        if d.guard == "touchdown":
            for foot in landed:
                k = CONTACT_NAMES.index(foot)
                self._add(f"{name}: touchdown guard", feet[2 * k + 1, M - 1], 0.0, 0.0)
                vel = fm.feet_velocity(v["z"][:, -1], v["dz"][:, -1])
                self._add(f"{name}: touchdown moving down", vel[1, k], -np.inf,
                          -s.touchdown_speed_min)
        elif d.guard == "knee_lock":
            engaged, _ = edge_locks(d, nxt)
            A = self.model.lock_rows(engaged)
            self._add(f"{name}: knee-lock guard", ca.mtimes(ca.DM(A), v["z"][:, -1]), 0.0, 0.0)
            self._add(f"{name}: knee closing", ca.mtimes(ca.DM(A), v["dz"][:, -1]), -np.inf,
                      0.0)
        else:
            _, lifted = edge_feet(d, nxt)
            for foot in lifted:
                j = d.contacts.index(foot)
                self._add(f"{name}: lift-off guard", v["lam"][2 * j + 1, -1], 0.0, 0.0)

    def _knees(self, i: int, d: DomainSpec, v: dict, nxt: DomainSpec) -> None:
        """Free knees flexed at least knee_min at every point (a knee that locks at the
        domain's end: but its last point, where the guard holds it at 0)."""
        K = np.asarray(self.robot.knee_matrix)
        if not len(K):
            return
        engaged, _ = edge_locks(d, nxt) if d.guard == "knee_lock" else ((), ())
        names = LOCK_NAMES if len(K) == 2 else ()
        for r in range(len(K)):
            knee = names[r] if names else None
            if knee in d.locks:
                continue                                  # held at 0 by its lock
            flex = ca.mtimes(ca.DM(K[r:r + 1]), v["z"][:self.robot.n, :])
            if knee in engaged:
                flex = flex[:, :-1]
            self._add(f"{d.name}: knees", flex, self.spec.knee_min, np.inf)

    @property
    def period(self):
        return sum(v["T"] for v in self.sym)

    def _reset(self, i: int):
        """z⁺ and ż⁺ after edge i (impact and relabelling), symbolic."""
        d, v, e = self.spec.domains[i], self.sym[i], self.edge_sym[i]
        z, dz = v["z"][:, -1], v["dz"][:, -1]
        if e is not None:
            contacts, locks = self.impact_set(i)
            rows = self.model.contact_rows(contacts)
            D = self.model.mass_matrix(z)
            J = ca.vertcat(self.model.contact_jacobian(z)[rows, :],
                           ca.DM(self.model.lock_rows(locks)))
            name = f"{d.name}: impact"
            self._add(name, ca.mtimes(D, e["dz_plus"] - dz) - ca.mtimes(J.T, e["impulse"]),
                      0.0, 0.0)
            self._add(f"{name} stops the feet and locked knees", ca.mtimes(J, e["dz_plus"]),
                      0.0, 0.0)
            self._friction(f"{name} impulse", ca.reshape(e["impulse"][:len(rows)], -1, 1),
                           self.spec.friction)
            engaged, _ = edge_locks(d, self.spec.domains[(i + 1) % len(self.spec.domains)])
            for knee in engaged:             # a stop pushes against hyperextension
                self._add(f"{name}: knee strike impulse",
                          e["impulse"][len(rows) + locks.index(knee)], 0.0, np.inf)
            dz = e["dz_plus"]
        if d.relabel:
            z, dz = self.model.relabel(z, dz)
        return z, dz

    def _edge_constraints(self, i: int) -> None:
        z, dz = self._reset(i)
        if i == len(self.spec.domains) - 1:
            self._closing = (z, dz)
            return
        nxt = self.sym[i + 1]
        self._add(f"{self.spec.domains[i].name}: reset", ca.vertcat(
            z - nxt["z"][:, 0], dz - nxt["dz"][:, 0]), 0.0, 0.0)

    def _cycle_constraints(self) -> None:
        n, s = self.robot.n, self.spec
        z, dz = self._closing
        z0, dz0 = self.sym[0]["z"][:, 0], self.sym[0]["dz"][:, 0]
        keep = [k for k in range(self.nf) if k != n]
        self._add("periodicity", ca.vertcat(z[keep] - z0[keep], dz - dz0), 0.0, 0.0)
        self._add("start at the origin", z0[n], 0.0, 0.0)
        self.stride = z[n] - z0[n]
        if s.speed is not None:
            self._add("speed", self.stride - self.p * self.period, 0.0, 0.0)
        if s.step_length is not None:
            self._add("step length", self.stride, s.step_length, s.step_length)
        else:
            self._add("forward", self.stride, 0.01, np.inf)

    def _objective(self):
        """∫ (|u|² + w_a |ẍ|²) dt / stride: the squared torque per metre, plus a small weight
        on the joints' angular accelerations (``acceleration_weight``; with light links a
        torque-only cost lets them whip at the acceleration bounds)."""
        f, wa, n = 0, self.spec.acceleration_weight, self.robot.n
        for v, lay in zip(self.sym, self.layouts):
            wq = ca.DM(lay.quadrature_weights()).T
            f += v["T"] * ca.mtimes(wq, (ca.sum1(v["u"] ** 2)
                                         + wa * ca.sum1(v["ddz"][:n, :] ** 2)).T)
        return f / self.stride

    # ---------------------------------------------------------------- solve
    def solve(self, w0: np.ndarray, multipliers: tuple | None = None,
              progress: Callable[[str], None] | None = None,
              speed: float | None = None) -> CycleSolution:
        """Ipopt from ``w0`` (and, warm, from multipliers) at ``speed`` (the problem's if
        None); the result, solved or not, with every constraint group's largest
        violation."""
        speed = self.spec.speed if speed is None else float(speed)
        speed = 0.0 if speed is None else speed      # a free speed: the parameter is unused
        args = dict(x0=w0, p=speed, lbx=self.lbw, ubx=self.ubw, lbg=self.lbg, ubg=self.ubg)
        solver = self.solver
        if multipliers is not None:
            args.update(lam_g0=multipliers[0], lam_x0=multipliers[1])
            if self._warm_solver is None:      # the same NLP, Ipopt told to use them
                opts = dict(self._opts)
                opts["ipopt"] = {**opts["ipopt"], "warm_start_init_point": "yes"}
                self._warm_solver = ca.nlpsol("cycle_warm", "ipopt", self._problem, opts)
            solver = self._warm_solver
        t0 = time.perf_counter()
        sol = solver(**args)
        dt = time.perf_counter() - t0
        st = solver.stats()
        w = np.array(sol["x"]).ravel()
        domains, edges = self.unpack(w)
        if progress:
            progress(f"Ipopt {st['return_status']} after {st['iter_count']} iterations")
        return CycleSolution(values=tuple(domains), edges=tuple(edges), w=w,
                             multipliers=(np.array(sol["lam_g"]).ravel(),
                                          np.array(sol["lam_x"]).ravel()),
                             status=st["return_status"], iterations=int(st["iter_count"]),
                             solve_time_s=dt, build_time_s=self.build_time_s,
                             objective=float(sol["f"]), speed=speed,
                             violations=self.violations(w, speed))

    def violations(self, w: np.ndarray, speed: float) -> dict[str, float]:
        """Each constraint group's largest violation at ``w`` (bounds of w as 'bounds')."""
        g = np.array(self._g(w, speed)).ravel()
        out, pos = {}, 0
        for name, e, lb, ub in self.groups:
            k = e.numel()
            gi = g[pos:pos + k]
            pos += k
            v = float(np.max(np.r_[lb - gi, gi - ub, 0.0]))
            out[name] = max(out.get(name, 0.0), v)
        out["bounds"] = float(np.max(np.r_[self.lbw - w, w - self.ubw, 0.0]))
        return out

    def stride_of(self, w: np.ndarray) -> float:
        return float(self._stride(w))
