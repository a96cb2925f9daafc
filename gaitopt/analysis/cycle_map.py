"""The Poincaré map of the hybrid closed loop over a cycle of domains, its sensitivities,
fixed point and Floquet multipliers (``gaitopt stability`` on a kind "cycle" gait).

Section: the first domain's start, just after the cycle's last reset — single support on
the stance foot, its base on the ground and at rest.  The map's state is the robot's
coordinates and rates ξ = (x, ẋ) (2n): the base's place is shift-invariant (x_b) or fixed
by the section (y_b = 0, ż_b = 0).  P(ξ) runs one cycle of :class:`CycleLoop`.

DP by sensitivities through every period, guard and reset, the way the loop steps:

* a period (x, s) → (x', s') (torque held; RK4): its Jacobian in (x, s) from CasADi's AD of
  the period Function;
* the period that ends the domain, cut at the guard's instant δ (g(Φ(x, s, δ)) = 0): the
  instant moves with the state, dδ = −(∂g/∂(x, s) M)/(∂g/∂δ), and the state at the guard
  varies by ∂Φ/∂(x, s) M + ∂Φ/∂δ dδ — unless the guard trips at a sample instant (the
  held torque's step moves a normal force through zero: a lift-off under sampled control
  usually does), where the instant stays put and δ = 0;
* the reset (impact, support exchange): the Jacobian of the edge Function;
* the sliding-mode integral and τ restart at zero in every domain (no dependence); the
  blended correction's offset is the outputs' (y, ẏ) at the domain's entry, a function of
  the entry state (its Jacobian by AD too).

Checked against central differences of P (the compiled loop itself).  The fixed point by
Newton on P(ξ) − ξ from the state the loop reaches after a few cycles; the multipliers are
the eigenvalues of DP there.  A cycle with double support has structural zero multipliers:
its lift-off states lie on the double-support manifold (both feet down, the guard).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from gaitopt.control.cycle_events import first_event, locate
from gaitopt.control.cycle_loop import CycleLoop
from gaitopt.core.errors import SolverError, SpecError


@dataclass(frozen=True)
class CycleStability:
    """Attributes:
        fixed_point: ξ* = (x, ẋ) at the section; fixed_point_residual: max |P(ξ*) − ξ*|.
        multipliers: the eigenvalues of DP(ξ*) (complex, by decreasing modulus);
        spectral_radius, stable: max |multiplier| and whether it is below 1.
        jacobian: DP(ξ*) (2n x 2n) by sensitivities; fd_check_relative_error: max |DP −
            central differences| / max |DP| (step ``fd_step``), and the same unscaled: a
            loop that forgets a disturbance within a cycle (computed torque at λ = 80: DP ~
            1e-6) has a DP below what the differences resolve, and only the absolute
            figure means something.
        newton_iterations, newton_residuals; cycle_period [s], step_length [m] of the
        orbit; wall_time_s.
    """

    fixed_point: np.ndarray
    fixed_point_residual: float
    multipliers: np.ndarray
    spectral_radius: float
    stable: bool
    jacobian: np.ndarray
    fd_check_relative_error: float | None
    fd_check_absolute_error: float | None
    fd_step: float
    newton_iterations: int
    newton_residuals: tuple
    cycle_period: float
    step_length: float
    wall_time_s: float


class CycleMap:
    """P and DP of one closed loop over a cycle (module docstring); build once."""

    def __init__(self, loop: CycleLoop):
        first = loop.gait.domains[0]
        if tuple(first.contacts) != ("stance_foot",) or first.locks:
            raise SpecError("stability over a cycle needs its first domain to be single "
                            f"support on the stance foot; {first.name!r} is not",
                            key="cycle.domain[0].contacts")
        self.loop, self.n, self.nf = loop, loop.robot.n, loop.plant.nf
        self.index = np.r_[np.arange(self.n), self.nf + np.arange(self.n)]
        self._period_jac = [self._jacobian_of_period(p) for p in loop.symbolic_periods]
        self._edge_jac = [self._jacobian_of_edge(e) for e in loop.edges]
        xs = ca.MX.sym("x", 2 * self.nf)
        self._com_x_jac = ca.Function("com_x_jac", [xs], [ca.jacobian(loop.com_x(xs), xs)])

    @staticmethod
    def _jacobian_of_edge(edge: ca.Function) -> ca.Function:
        x = ca.MX.sym("x", edge.size1_in(0))
        return ca.Function(f"{edge.name()}_sens", [x], [ca.jacobian(edge(x)[0], x)])

    @staticmethod
    def _jacobian_of_period(period: ca.Function) -> ca.Function:
        x, s = ca.MX.sym("x", period.size1_in(0)), ca.MX.sym("s", period.size1_in(1))
        tau, dt = ca.MX.sym("tau"), ca.MX.sym("dt")
        gains = ca.MX.sym("gains", period.size1_in(4))
        off = ca.MX.sym("offset", period.size1_in(5))
        xn, sn, _, y, ev, dy = period(x, s, tau, dt, gains, off)
        out, inp = ca.vertcat(xn, sn, off), ca.vertcat(x, s, off)
        return ca.Function(f"{period.name()}_sens", [x, s, tau, dt, gains, off],
                           [ca.jacobian(out, inp), ca.jacobian(out, dt),
                            ca.jacobian(ev[0], inp), ca.jacobian(ev[0], dt),
                            ca.jacobian(ca.vertcat(y, dy), x),
                            ca.jacobian(ca.vertcat(y, dy), off)[:, -1]])

    def full_state(self, xi: np.ndarray) -> np.ndarray:
        """The section's floating state of ξ: the base at the origin, at rest."""
        X = np.zeros(2 * self.nf)
        X[self.index] = xi
        return X

    def __call__(self, xi: np.ndarray, derivatives: bool = True
                 ) -> tuple[np.ndarray, np.ndarray | None, dict]:
        """P(ξ), DP(ξ) (None without ``derivatives``) and the cycle's period and step."""
        loop, g = self.loop, self.loop.gait
        Tf, nf = loop.spec.control_period, self.nf
        x = self.full_state(np.asarray(xi, float))
        M = np.eye(2 * nf)[:, self.index] if derivatives else None
        t = 0.0
        for i, d in enumerate(g.domains):
            k = len(loop.outputs[i].H)
            s, tau = np.zeros(k), 0.0
            off = loop.entry_offset(i, x)
            period = loop.period_call(i, off)
            jac = lambda *a: [np.array(v) for v in self._period_jac[i](*a, off)]
            if derivatives:         # (x, s, offset): the offset is (y, ẏ, θ) at the entry
                J0 = jac(x, s, 0.0, 0.0, loop.gains)
                dth = (np.array(self._com_x_jac(x)) if loop.outputs[i].phase == "com"
                       else np.zeros((1, 2 * nf)))
                dO = J0[4] + J0[5] @ dth if loop.blend > 0 else np.zeros((2 * k, 2 * nf))
                Ms = np.vstack([M, np.zeros((k, M.shape[1])), dO @ M, dth @ M])
            late_at = 10 * d.duration + 1.0
            while True:
                xn, sn, _, _, ev, _ = period(x, s, tau, Tf, loop.gains)
                kind = None
                if first_event(ev[:, None], [tau + Tf], loop.settings, late_at) is not None:
                    kind, dt = locate(period, x, s, tau, loop.gains, Tf, loop.settings,
                                      late_at, time_tol=1e-13)
                if kind is None:
                    if derivatives:
                        Ms = jac(x, s, tau, Tf, loop.gains)[0] @ Ms
                    x, s, tau, t = xn, sn, tau + Tf, t + Tf
                    if tau > late_at:
                        raise SolverError(f"the cycle map: the {d.guard} of {d.name!r} did "
                                          "not come")
                    continue
                if kind != "guard":
                    raise SolverError(f"the cycle map: the orbit falls in {d.name!r} "
                                      f"({kind}) at t = {t + dt:.4f} s")
                if dt > 0.0:            # polish the instant: Newton on g(δ) = 0
                    for _ in range(2):
                        g_dt = period(x, s, tau, dt, loop.gains)[4][0]
                        slope = float(np.ravel(jac(x, s, tau, dt, loop.gains)[3])[0])
                        if slope != 0.0:
                            dt = min(max(dt - g_dt / slope, 0.0), Tf)
                xe = period(x, s, tau, dt, loop.gains)[0]
                if derivatives and dt == 0.0:
                    # the guard tripped at the sample instant itself (the held torque's step
                    # moved the force through zero): the instant does not move with the state
                    M = np.array(self._edge_jac[i](xe)) @ Ms[:2 * nf]
                elif derivatives:
                    Jx, Jt, gx, gt = jac(x, s, tau, dt, loop.gains)[:4]
                    ddt = -(gx @ Ms) / float(np.ravel(gt)[0])
                    M = (Jx @ Ms + Jt @ ddt)[:2 * nf]
                    M = np.array(self._edge_jac[i](xe)) @ M
                x = loop.edge_calls[i](xe)[0]
                t += dt
                break
        step = float(x[self.n])                   # the base moved to the new stance foot
        return x[self.index], (M[self.index] if derivatives else None), \
            {"period": t, "step_length": step}


def _damped_step(cmap: CycleMap, xi: np.ndarray, step: np.ndarray, residual: float,
                 halvings: int = 8) -> np.ndarray:
    """ξ − α step with α = 1, 1/2, ...: the first whose cycle completes and lowers the
    residual (the full step if none does: Newton's failure is then reported by its
    residual or by the fall)."""
    for k in range(halvings):
        trial = xi - step / 2 ** k
        try:
            P = cmap(trial, False)[0]
        except SolverError:
            continue
        if np.abs(P - trial).max() < residual:
            return trial
    return xi - step


def analyse_cycle(loop: CycleLoop, settle: int = 5, tol: float = 1e-10, max_iter: int = 20,
                  fd_step: float | None = 1e-5) -> CycleStability:
    """The fixed point of the cycle's map and its multipliers (module docstring); the
    Newton start is the state after ``settle`` cycles of the loop, or after the last cycle
    it completed if it falls sooner (SolverError if Newton does not converge, or if a
    Newton step leaves the orbit: a fall inside the map).  ``fd_step``: the central differences' step
    (1e-5: the event instants are located to 1e-13 s, so smaller steps see round-off)."""
    t0 = time.perf_counter()
    cmap = CycleMap(loop)
    run = loop.run(settle)
    # an unstable orbit does not settle: Newton then starts from the last cycle the loop
    # completed (the reference's start if none), and finds the orbit all the same
    z, dz = run.cycle_starts[-1]
    xi = np.r_[z, dz][cmap.index]
    residuals = []
    for it in range(max_iter):
        P, J, _ = cmap(xi)
        F = P - xi
        residuals.append(float(np.abs(F).max()))
        if residuals[-1] < tol:
            break
        xi = _damped_step(cmap, xi, np.linalg.solve(J - np.eye(len(xi)), F), residuals[-1])
    else:
        raise SolverError(f"no fixed point of the cycle map: Newton's residual "
                          f"{residuals[-1]:.2e} after {max_iter} steps")
    P, J, info = cmap(xi)
    fd = fd_abs = None
    if fd_step:
        D = np.zeros_like(J)
        for j in range(len(xi)):
            e = np.zeros(len(xi))
            e[j] = fd_step
            D[:, j] = (cmap(xi + e, False)[0] - cmap(xi - e, False)[0]) / (2 * fd_step)
        fd_abs = float(np.abs(D - J).max())
        fd = fd_abs / max(float(np.abs(J).max()), 1e-300)
    mult = np.linalg.eigvals(J)
    mult = mult[np.argsort(-np.abs(mult))]
    rho = float(np.abs(mult).max())
    return CycleStability(xi, float(np.abs(P - xi).max()), mult, rho, rho < 1, J, fd, fd_abs,
                          fd_step or 0.0, len(residuals) - 1, tuple(residuals),
                          info["period"], info["step_length"], time.perf_counter() - t0)
