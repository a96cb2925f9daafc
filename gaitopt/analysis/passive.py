"""Passive walking down a slope or down stairs: the step map of an unactuated chain biped, its fixed
point (the passive limit cycle) and Floquet multipliers by CVODES sensitivities.

The state just after a heel strike x⁺ = (θ, θ̇) is integrated with τ = 0 for a time T
(the flow ẋ = T f(x) over [0, 1], CVODES with forward sensitivities), the swing foot then
touches the slope, g(x⁻) = y_foot = 0, and the impact and support exchange give the next
x⁺ = Δ(x⁻).  A limit cycle solves, for (x⁺, T),

    Δ(φ_T(x⁺)) - x⁺ = 0,     g(φ_T(x⁺)) = 0,

by Newton's method with the exact Jacobian (the integrator's sensitivities and AD of Δ).
The Floquet multipliers are the eigenvalues of the step map's Jacobian with the step time
eliminated (the event-time correction of the saltation rule):

    dP/dx = DΔ (Φ - f ∂g/∂x Φ / (∂g/∂x f)),   Φ = ∂φ_T/∂x,  f = ẋ at x⁻.

Foot scuffing while the legs pass each other is ignored, as in the passive-walking
literature: a heel strike needs the swing foot ahead of the stance foot.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from gaitopt.core.errors import SolverError
from gaitopt.core.gait import Gait, HeelStrike
from gaitopt.model.chain import ChainModel
from gaitopt.model.phases import step_phases


@dataclass(frozen=True)
class LimitCycle:
    """A passive limit cycle.

    Attributes:
        fixed_point: the post-impact state (θ, θ̇) of the cycle.
        step_period: T [s, or √(l/g) units for a nondimensional model].
        multipliers: eigenvalues of the step map's Jacobian (complex).
        residual: |P(x*) - x*| + |g| at the fixed point.
        step_length: the distance along the slope from the stance foot to the swing foot
            at heel strike [m].
        speed: step_length / step_period.
        newton_iterations: Newton steps taken.
        slope: γ [rad].
        step_height: height of each stair [m] (negative: down), 0 without stairs.
        details: more numbers of the cycle, written with it (the knee strike of a
            knee-locked walker).
    """

    fixed_point: np.ndarray
    step_period: float
    multipliers: np.ndarray
    residual: float
    step_length: float
    speed: float
    newton_iterations: int
    slope: float
    step_height: float = 0.0
    details: dict = field(default_factory=dict)

    @property
    def spectral_radius(self) -> float:
        return float(np.max(np.abs(self.multipliers)))

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1.0

    def as_dict(self) -> dict:
        return {"fixed_point": self.fixed_point.tolist(),
                "multipliers": [[float(m.real), float(m.imag)] for m in self.multipliers],
                "spectral_radius": self.spectral_radius, "stable": self.stable,
                "step_period": self.step_period, "step_length": self.step_length,
                "speed": self.speed, "slope": self.slope, "step_height": self.step_height,
                "residual": self.residual,
                "newton_iterations": self.newton_iterations, **self.details}


class PassiveStepMap:
    """The step map of an unactuated chain model (built once: the flow with sensitivities,
    the guard and the impact as CasADi Functions)."""

    def __init__(self, model: ChainModel, tol: float = 1e-14, step_height: float = 0.0):
        """``step_height``: stairs, each ``step_height`` m above the last along the slope's
        normal (negative: down); the heel strike is y_foot = step_height.  The dynamics,
        the impact and the relabelling do not change (coordinates are relative to the
        stance foot)."""
        self.model = model
        self.step_height = h_step = float(step_height)
        n = model.n
        x, T = ca.SX.sym("x", 2 * n), ca.SX.sym("T")
        f = ca.vertcat(x[n:], model.forward_dynamics(x[:n], x[n:], ca.DM.zeros(n)))
        self.vector_field = ca.Function("passive_f", [x], [f])
        flow = ca.integrator("passive_flow", "cvodes", {"x": x, "p": T, "ode": T * f}, 0.0, 1.0,
                             {"abstol": tol, "reltol": tol, "max_num_steps": 100000})
        xs, Ts = ca.MX.sym("x", 2 * n), ca.MX.sym("T")
        xT = flow(x0=xs, p=Ts)["xf"]
        self.flow = ca.Function("passive_phi", [xs, Ts], [xT])
        foot = model.swing_foot(xT[:n])
        q_next, dq_next = model.transition(xT[:n], xT[n:])
        x_next = ca.vertcat(q_next, dq_next)
        r = ca.vertcat(x_next - xs, foot[1] - h_step)
        z = ca.vertcat(xs, Ts)
        self.residual = ca.Function("passive_residual", [z], [r, ca.jacobian(r, z)])
        # step map Jacobian with the event time eliminated
        Phi = ca.jacobian(xT, xs)
        fT = self.vector_field(xT)
        gx = ca.jacobian(model.swing_foot(xs[:n])[1], xs)
        gx_T = ca.substitute(gx, xs, xT)
        DDelta = ca.jacobian(ca.vertcat(*model.transition(xs[:n], xs[n:])), xs)
        DDelta_T = ca.substitute(DDelta, xs, xT)
        J = ca.mtimes(DDelta_T, Phi - ca.mtimes(fT, ca.mtimes(gx_T, Phi))
                      / ca.mtimes(gx_T, fT))
        self.jacobian = ca.Function("passive_jacobian", [xs, Ts], [J, foot, x_next])
        self._scan = self._scan_function(model)

    @staticmethod
    def _scan_function(model: ChainModel):
        n = model.n
        x, h = ca.SX.sym("x", 2 * n), ca.SX.sym("h")
        f = lambda xx: ca.vertcat(xx[n:], model.forward_dynamics(xx[:n], xx[n:], ca.DM.zeros(n)))
        k1 = f(x)
        k2 = f(x + h / 2 * k1)
        k3 = f(x + h / 2 * k2)
        k4 = f(x + h * k3)
        xn = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return ca.Function("passive_rk4", [x, h], [xn, model.swing_foot(xn[:n])])

    def first_heel_strike_time(self, x0, T_max: float, dt: float = 1e-3,
                               min_ahead: float = 1e-3) -> float:
        """The first time the swing foot reaches the slope ahead of the stance foot, while
        descending (a scan with RK4, then the crossing by linear interpolation)."""
        x = np.asarray(x0, float)
        y_prev, t = None, 0.0
        for _ in range(int(T_max / dt)):
            xn, foot = self._scan(x, dt)
            foot = np.array(foot).ravel()
            t += dt
            y = foot[1] - self.step_height
            if y_prev is not None and y_prev > 0 >= y and foot[0] > min_ahead:
                return t - dt * y / (y - y_prev)
            y_prev, x = y, np.array(xn).ravel()
            if not np.all(np.isfinite(x)):
                break
        raise SolverError(f"no heel strike within {T_max:g} s from this state (the walker "
                          "falls or stops)")

    def step(self, x0, T_max: float = 20.0) -> tuple[np.ndarray, float]:
        """One passive step from the post-impact state x0: the next post-impact state and
        the step time (the heel strike located by the scan, then Newton on T)."""
        n = self.model.n
        T = self.first_heel_strike_time(x0, T_max)
        for _ in range(30):                     # Newton on T: one integration a step
            xT = np.array(self.flow(x0, T)).ravel()
            y = float(np.array(self.model.swing_foot(xT[:n])).ravel()[1]) - self.step_height
            if abs(y) < 1e-14:
                break
            vy = float(np.array(self.model.swing_foot_velocity(xT[:n], xT[n:])).ravel()[1])
            T -= y / vy
            xT = None
        if xT is None:
            xT = np.array(self.flow(x0, T)).ravel()
        q_next, dq_next = self.model.transition(xT[:n], xT[n:])
        return np.r_[np.array(q_next).ravel(), np.array(dq_next).ravel()], T

    def iterate(self, x0, steps: int) -> tuple[np.ndarray, float]:
        """Walk ``steps`` passive steps from x0 (towards a stable cycle)."""
        x, T = np.asarray(x0, float), float("nan")
        for _ in range(steps):
            x, T = self.step(x)
        return x, T

    def limit_cycle(self, x0, T0: float | None = None, max_iter: int = 40,
                    tol: float = 1e-12) -> LimitCycle:
        """Newton from the guess ``x0`` (post-impact state) and step time ``T0`` (found by a
        scan when None)."""
        x0 = np.asarray(x0, float)
        if T0 is None:
            T0 = self.first_heel_strike_time(x0, 20.0)
        z, res_norm, it = newton_fixed_point(lambda v: self.residual(v), np.r_[x0, T0],
                                             n_times=1, max_iter=max_iter, tol=tol)
        x_star, T = z[:-1], float(z[-1])
        Jm, foot, _ = (np.array(v) for v in self.jacobian(x_star, T))
        if float(foot.ravel()[0]) < 1e-3:
            raise SolverError("Newton converged to a standstill (no step length), not to a "
                              "walking cycle: start nearer the cycle")
        mult = np.linalg.eigvals(Jm)
        mult = mult[np.argsort(-np.abs(mult))]
        L = float(foot.ravel()[0])
        return LimitCycle(fixed_point=x_star, step_period=T, multipliers=mult,
                          residual=res_norm, step_length=L, speed=L / T,
                          newton_iterations=it, slope=self.model.slope,
                          step_height=self.step_height)

    def trajectory(self, lc: LimitCycle, samples: int = 400):
        """The cycle sampled: t, θ (samples+1, n), θ̇."""
        n = self.model.n
        t = np.linspace(0.0, lc.step_period, samples + 1)
        X = sample_flow(self.vector_field, 2 * n, samples)(lc.fixed_point, lc.step_period)
        return t, X[:, :n], X[:, n:]


def cycle_gait(step_map, lc: LimitCycle, samples: int = 400) -> Gait:
    """A passive cycle (of a :class:`PassiveStepMap` or a
    :class:`~gaitopt.analysis.kneed_passive.KneedStepMap`) as the
    :class:`~gaitopt.core.gait.Gait` the closed loop walks with the zero-torque law (and
    the step map analyses): θ, θ̇, θ̈ of one step on a grid of about ``samples`` instants
    (a knee strike repeats its time: before and after), zero torques, the energies, the
    swing foot and the heel strike, with the robot's record, the slope and the stairs."""
    model = step_map.model
    n = model.n
    t, th, dth, *phase = step_map.trajectory(lc, samples)
    phases = step_phases(model)
    which = (np.asarray(phase[0], int) if phase else np.zeros(len(t), int))
    ddth = np.array([np.array(phases[p].forward_dynamics(a, b, np.zeros(n))).ravel()
                     for p, a, b in zip(which, th, dth)])
    K = np.array(model.kinetic_energy(th.T, dth.T)).ravel()
    P = np.array(model.potential_energy(th.T)).ravel()
    foot = np.array(model.swing_foot(th.T)).T
    q, dq = th[-1], dth[-1]
    dq_plus, F, v_old = (np.array(v).ravel() for v in phases[-1].impact(q, dq))
    q_next, dq_next = (np.array(v).ravel() for v in model.relabel(q, dq_plus))
    hs = HeelStrike(t=float(t[-1]), q=q, dq_minus=dq, dq_plus=dq_plus, q_next=q_next,
                    dq_next=dq_next, impulse=F, old_stance_foot_vy=float(v_old[1]),
                    physical=bool(F[1] > 0 and v_old[1] >= 0), reason="")
    return Gait(t=t, q=th, dq=dth, ddq=ddth, tau=np.zeros_like(th), K=K, P=P, V=K + P,
                foot=foot, heel_strike=hs, source="passive_cycle",
                reason="a passive limit cycle (zero torque)",
                residual_max=lc.residual,
                info={"robot_record": model.spec.as_dict(), "slope": model.slope,
                      "step_height": lc.step_height})


def sample_flow(f: ca.Function, size: int, samples: int, tol: float = 1e-12):
    """``(x0, T) -> X`` (samples+1, size): the flow of ẋ = f(x) at samples+1 equally spaced
    times over [0, T], by one CVODES run with an output grid."""
    x, T = ca.SX.sym("x", size), ca.SX.sym("T")
    grid = list(np.linspace(0.0, 1.0, samples + 1)[1:])
    F = ca.integrator("sampled_flow", "cvodes", {"x": x, "p": T, "ode": T * f(x)}, 0.0, grid,
                      {"abstol": tol, "reltol": tol, "max_num_steps": 100000})

    def run(x0, T_end) -> np.ndarray:
        xf = np.array(F(x0=np.asarray(x0, float), p=float(T_end))["xf"])
        return np.vstack([np.asarray(x0, float), xf.T])
    return run


def newton_fixed_point(residual, z0: np.ndarray, n_times: int, max_iter: int = 40,
                       tol: float = 1e-12) -> tuple[np.ndarray, float, int]:
    """Damped Newton (never accepting a worse residual) on ``residual(z) -> (r, ∂r/∂z)``
    for z = (state, event times); the last ``n_times`` entries must stay positive.
    Returns z, |r| and the iterations; raises SolverError when it stalls."""
    z = np.asarray(z0, float).copy()
    res_norm = np.inf
    for it in range(1, max_iter + 1):
        r, J = (np.array(v) for v in residual(z))
        r = r.ravel()
        res_norm = float(np.linalg.norm(r))
        if res_norm < tol:
            return z, res_norm, it
        dz = np.linalg.lstsq(J, -r, rcond=None)[0]
        if np.linalg.norm(dz) < 1e-13 * (1 + np.linalg.norm(z)) and res_norm < 1e-9:
            return z, res_norm, it              # at the integrator's noise floor
        step = 1.0
        while step > 1e-4:                      # damped: never accept a worse residual
            cand = z + step * dz
            if np.all(cand[len(cand) - n_times:] > 0):
                rc = np.array(residual(cand)[0]).ravel()
                if np.all(np.isfinite(rc)) and np.linalg.norm(rc) < res_norm:
                    break
            step /= 2
        z = cand
    res_norm = float(np.linalg.norm(np.array(residual(z)[0]).ravel()))
    if res_norm > 1e-8:
        raise SolverError(f"no limit cycle near the guess: Newton stalled at residual "
                          f"{res_norm:.3g} after {max_iter} steps")
    return z, res_norm, max_iter
