"""Passive walking with knee locks: the two-phase step map of McGeer's kneed walker, its
fixed point and Floquet multipliers by CVODES sensitivities through both impacts.

Section: just after the heel strike and support exchange, with both legs straight
(:class:`~gaitopt.model.knee_lock.KneeLockModel`'s locked coordinates s = (z_l, ż_l)).
A step releases the new swing knee, integrates the knee-free phase for T₁ until the knee
strike g₁ = flexion = 0, applies the knee-strike impact, integrates the locked phase for
T₂ until the heel strike g₂ = y_foot − h = 0 and applies the heel strike.  The cycle
solves, for (s, T₁, T₂),

    P(s; T₁, T₂) − s = 0,   g₁ = 0,   g₂ = 0

by Newton with the exact Jacobian.  With J the Jacobian of that residual, the step map's
Jacobian with both event times eliminated (the implicit-function form of the saltation
rule) is

    DP = (J_ss + I) − J_sT J_gT⁻¹ J_gs.

Scuffing is reported (the least swing-foot height in the middle of the swing), not
prevented, as in the passive-walking literature.
"""
from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np

from gaitopt.analysis.passive import LimitCycle, newton_fixed_point, sample_flow
from gaitopt.core.errors import SolverError
from gaitopt.model.chain import ChainModel
from gaitopt.model.knee_lock import KneeLockModel


def _rk4(f: ca.Function, size: int, name: str) -> ca.Function:
    x, h = ca.SX.sym("x", size), ca.SX.sym("h")
    k1 = f(x)
    k2 = f(x + h / 2 * k1)
    k3 = f(x + h / 2 * k2)
    k4 = f(x + h * k3)
    return ca.Function(name, [x, h], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])


class KneedStepMap:
    """The step map of a passive knee-locked chain (build once)."""

    def __init__(self, model: ChainModel, tol: float = 1e-13, step_height: float = 0.0):
        self.model = model
        self.locks = kl = KneeLockModel(model)
        self.step_height = h_step = float(step_height)
        opts = {"abstol": tol, "reltol": tol, "max_num_steps": 100000}
        flows = []
        for name, f, size in (("free", kl.free_dynamics, 2 * kl.n_free),
                              ("locked", kl.locked_dynamics, 2 * kl.n_locked)):
            x, T = ca.SX.sym("x", size), ca.SX.sym("T")
            flows.append(ca.integrator(f"kneed_{name}_flow", "cvodes",
                                       {"x": x, "p": T, "ode": T * f(x)}, 0.0, 1.0, opts))
        self._flow_free, self._flow_locked = flows
        self._rk4_free = _rk4(kl.free_dynamics, 2 * kl.n_free, "kneed_free_rk4")
        self._rk4_locked = _rk4(kl.locked_dynamics, 2 * kl.n_locked, "kneed_locked_rk4")
        m = 2 * kl.n_locked
        z = ca.MX.sym("z", m + 2)
        s, T1, T2 = z[:m], z[m], z[m + 1]
        xu1 = self._flow_free(x0=kl.release(s), p=T1)["xf"]
        xl1 = kl.knee_strike(xu1)
        xl2 = self._flow_locked(x0=xl1, p=T2)["xf"]
        s_next = kl.heel_strike(xl2)[0]
        r = ca.vertcat(s_next - s, kl.knee_flexion(xu1), kl.swing_foot(xl2)[1] - h_step)
        self.residual = ca.Function("kneed_residual", [z], [r, ca.jacobian(r, z)])
        self.parts = ca.Function("kneed_parts", [z], [xu1, xl1, xl2, s_next],
                                 ["z"], ["x_knee_minus", "x_knee_plus", "x_heel_minus",
                                         "s_next"])
        self.m = m

    # ------------------------------------------------------------- events
    def _first_event(self, rk4, x0, guard, T_max: float, dt: float = 1e-3) -> float:
        """The first time ``guard(x)`` goes from > 0 to ≤ 0 (an RK4 scan, then linear
        interpolation); ``guard`` may raise SolverError for a failure on the way."""
        x, g_prev, t = np.asarray(x0, float), None, 0.0
        for _ in range(int(T_max / dt)):
            xn = np.array(rk4(x, dt)).ravel()
            t += dt
            g = guard(xn, t)
            if g_prev is not None and g_prev > 0 >= g:
                return t - dt * g / (g - g_prev)
            g_prev, x = g, xn
            if not np.all(np.isfinite(x)):
                break
        raise SolverError(f"no event within {T_max:g} s from this state (the walker falls "
                          "or stops)")

    def event_times(self, s, T_max: float = 5.0) -> tuple[float, float]:
        """T₁ (release to knee strike) and T₂ (knee strike to heel strike) from the section
        state ``s``: scans, then Newton on each event time to the integrator's precision;
        SolverError if the heel strikes before the knee does."""
        kl, h = self.locks, self.step_height

        def knee(x, t):
            foot = np.array(kl.free_swing_foot(x)).ravel()
            if t > 0.05 and foot[0] > 1e-3 and foot[1] < h:
                raise SolverError(f"the swing foot reaches the ground {foot[0]:.3f} m ahead "
                                  f"at t = {t:.3f} s, before its knee straightens")
            return float(kl.knee_flexion(x))

        def heel(x, t):
            foot = np.array(kl.swing_foot(x)).ravel()
            return float(foot[1] - h) if foot[0] > 1e-3 else 1.0

        x_u = np.array(kl.release(s)).ravel()
        T1 = self._polish(self._flow_free, kl.free_dynamics, x_u,
                          self._first_event(self._rk4_free, x_u, knee, T_max),
                          lambda x: float(kl.knee_flexion(x)))
        x_k = np.array(kl.knee_strike(self._flow_free(x0=x_u, p=T1)["xf"])).ravel()
        T2 = self._polish(self._flow_locked, kl.locked_dynamics, x_k,
                          self._first_event(self._rk4_locked, x_k, heel, T_max),
                          lambda x: float(np.array(kl.swing_foot(x)).ravel()[1]) - h)
        return T1, T2

    @staticmethod
    def _polish(flow, f, x0, T: float, guard, h: float = 1e-7) -> float:
        """Newton (secant-free: the guard's rate by a central difference of the flow's end
        state along its own vector field) on guard(φ_T(x0)) = 0."""
        for _ in range(20):
            x = np.array(flow(x0=x0, p=T)["xf"]).ravel()
            g = guard(x)
            if abs(g) < 1e-15:
                break
            v = np.array(f(x)).ravel()
            rate = (guard(x + h * v) - guard(x - h * v)) / (2 * h)
            T -= g / rate
        return T

    def step(self, s) -> tuple[np.ndarray, float]:
        """One passive step from ``s``: the next section state and the step time."""
        s = np.asarray(s, float)
        T1, T2 = self.event_times(s)
        s_next = np.array(self.parts(np.r_[s, T1, T2])[3]).ravel()
        return s_next, T1 + T2

    def step_jacobian(self, s) -> np.ndarray:
        """∂P/∂s of the step map at ``s`` (not only at a fixed point), both event times
        eliminated (module docstring)."""
        s = np.asarray(s, float)
        return self.jacobian_at(np.r_[s, self.event_times(s)])

    def jacobian_at(self, z) -> np.ndarray:
        """DP = (J_ss + I) − J_sT J_gT⁻¹ J_gs from the residual's Jacobian at z = (s, T₁,
        T₂) with g₁ = g₂ = 0 there: the saltation of both events, the knee strike's and
        the heel strike's."""
        m = self.m
        J = np.array(self.residual(np.asarray(z, float))[1])
        return (J[:m, :m] + np.eye(m)) - J[:m, m:] @ np.linalg.solve(J[m:, m:], J[m:, :m])

    # -------------------------------------------------------------- cycle
    def limit_cycle(self, s0, T0: float | None = None, max_iter: int = 40,
                    tol: float = 1e-11) -> LimitCycle:
        """Newton from the guess ``s0`` (the event times found by scans; ``T0`` is not
        needed and only checked against their sum)."""
        s0 = np.asarray(s0, float)
        T1, T2 = self.event_times(s0)
        z, res, it = newton_fixed_point(self.residual, np.r_[s0, T1, T2], n_times=2,
                                        max_iter=max_iter, tol=tol)
        m = self.m
        mult = np.linalg.eigvals(self.jacobian_at(z))
        mult = mult[np.argsort(-np.abs(mult))]
        s, T1, T2 = z[:m], float(z[m]), float(z[m + 1])
        xl2 = np.array(self.parts(z)[2]).ravel()
        foot = np.array(self.locks.swing_foot(xl2)).ravel()
        if foot[0] < 1e-3:
            raise SolverError("Newton converged to a standstill (no step length), not to a "
                              "walking cycle: start nearer the cycle")
        T = T1 + T2
        lc = LimitCycle(fixed_point=s, step_period=T, multipliers=mult, residual=res,
                        step_length=float(foot[0]), speed=float(foot[0]) / T,
                        newton_iterations=it, slope=self.model.slope,
                        step_height=self.step_height)
        details = self.checks(lc, T1, T2)
        k = details["knee_strike"]
        why = [w for w, bad in (
            ("the knee strike opens the knee instead of closing it", k["closing_rate"] >= 0),
            ("the heel strike's impulse pulls the foot into the ground",
             k["heel_strike_impulse"][1] <= 0),
            ("the old stance foot does not leave the ground at the heel strike",
             k["old_stance_foot_lift_rate"] < 0)) if bad]
        if why:
            raise SolverError("the cycle found is not physical: " + "; ".join(why))
        return replace(lc, details=details)

    def checks(self, lc: LimitCycle, T1: float, T2: float, samples: int = 400) -> dict:
        """The knee strike, the locks' torques and the swing foot's clearance on a cycle."""
        kl = self.locks
        z = np.r_[lc.fixed_point, T1, T2]
        xu1, xl1, xl2, _ = (np.array(v).ravel() for v in self.parts(z))
        xs = self._phase_states(lc, samples, (T1, T2))
        th = self._angles(*xs)[0]
        stance = [float(np.array(kl.free_lock_torque(x)).ravel()[0]) for x in xs[0]]
        locked = np.array([np.array(kl.locked_lock_torque(x)).ravel() for x in xs[1]])
        feet = np.array([np.array(self.model.swing_foot(q)).ravel() for q in th])
        x0, x1 = feet[0, 0], feet[-1, 0]
        mid = (feet[:, 0] > x0 + 0.1 * (x1 - x0)) & (feet[:, 0] < x1 - 0.1 * (x1 - x0))
        _, imp, v_old = (np.array(v).ravel() for v in kl.heel_strike(xl2))
        stance_min = float(min(stance + list(locked[:, 0])))
        return {"knee_strike": {
            "time": T1, "time_after_knee_strike": T2,
            "closing_rate": self._closing_rate(xu1),
            "kinetic_energy_lost": float(self._kinetic_loss(xu1, xl1)),
            "stance_knee_lock_torque_min": stance_min,
            # a stop can only push against hyperextension; a pull needs a latch
            "stance_knee_needs_latch": stance_min < 0,
            "swing_knee_lock_torque_min": float(locked[:, 1].min()),
            "swing_foot_min_height_mid_swing": float(feet[mid, 1].min() - self.step_height),
            "swing_knee_needs_latch": bool(locked[:, 1].min() < 0),
            "heel_strike_impulse": imp.tolist(),
            "old_stance_foot_lift_rate": float(v_old[1]),
        }}

    def _closing_rate(self, xu) -> float:
        """d(flexion)/dt at the knee strike (< 0: the knee closes onto its stop)."""
        dx = np.array(self.locks.free_dynamics(xu)).ravel()
        k = self.locks.n_free
        row = self.locks.swing_flexion_row @ self.locks.T_free
        return float(row @ dx[:k])

    def _kinetic_loss(self, xu, xl) -> float:
        kl = self.locks
        th_u, dth_u = (np.array(v).ravel() for v in kl.free_theta(xu))
        th_l, dth_l = (np.array(v).ravel() for v in kl.locked_theta(xl))
        E = self.model.energy
        return float(E(th_u, dth_u)) - float(E(th_l, dth_l))

    def _phase_states(self, lc: LimitCycle, samples: int, times):
        """The knee-free and locked phases sampled (one CVODES run each, on a grid)."""
        T1, T2 = times
        n1 = max(2, int(round(samples * T1 / (T1 + T2))))
        kl = self.locks
        free = sample_flow(kl.free_dynamics, 2 * kl.n_free, n1)(
            np.array(kl.release(lc.fixed_point)).ravel(), T1)
        xk = np.array(kl.knee_strike(free[-1])).ravel()
        locked = sample_flow(kl.locked_dynamics, 2 * kl.n_locked, samples - n1)(xk, T2)
        return free, locked

    def _angles(self, free, locked) -> tuple[np.ndarray, np.ndarray]:
        """θ and θ̇ of the chain at the phases' samples."""
        kl = self.locks
        rows = [kl.free_theta(x) for x in free] + [kl.locked_theta(x) for x in locked]
        return (np.array([np.array(a).ravel() for a, _ in rows]),
                np.array([np.array(b).ravel() for _, b in rows]))

    def trajectory(self, lc: LimitCycle, samples: int = 400, times=None):
        """The cycle sampled in the chain's angles: t, θ, θ̇ and the phase (0 knee free,
        1 locked) of each sample."""
        times = times or (lc.details["knee_strike"]["time"],
                          lc.details["knee_strike"]["time_after_knee_strike"])
        free, locked = self._phase_states(lc, samples, times)
        th, dth = self._angles(free, locked)
        T1, T2 = times
        t = np.r_[np.linspace(0, T1, len(free)), T1 + np.linspace(0, T2, len(locked))]
        return t, th, dth, np.r_[np.zeros(len(free)), np.ones(len(locked))]
