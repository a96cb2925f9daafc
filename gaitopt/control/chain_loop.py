"""Computed-torque walking of any fully actuated chain biped (thesis ch. 4's CTC on a model
from a file): the reference is a :class:`~gaitopt.nlp.chain_gait.ChainGait`, the plant a
:class:`~gaitopt.model.chain.ChainModel` (the true robot), the law works on an estimate.

    τ = D̂(θ) (θ̈_d - 2λ ė - λ² e) + ĥ(θ, θ̇) + Ĝ(θ)        (eqs. 4.4, 4.7, 4.9)

τ are generalised forces on θ; a fully actuated chain (ankle and every joint) realises
any of them by joint torques u = B⁻¹ τ.  The torque is held over each control period
(CVODES integrates the plant); a heel strike — the swing foot reaching the ground or the
stair ahead of the stance foot while descending, with a physical impact — is located
inside the period by bisection, the impact and relabelling are applied and the
reference restarts.  A touchdown that is not a heel strike, or none in twice the
reference's step time, ends the walk as a fall.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from typing import Protocol

from gaitopt.model.chain import ChainModel, joint_map
from gaitopt.model.impact import impact_is_physical


class ChainReference(Protocol):
    """What the loop needs of a reference (a :class:`gaitopt.nlp.chain_gait.ChainGait`)."""

    T: float
    t: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    ddtheta: np.ndarray
    step_length: float


@dataclass(frozen=True)
class ChainWalk:
    """A closed-loop walk: samples, heel strikes, how it ended.

    Attributes:
        t, theta, dtheta, u: samples at the control periods (u: joint torques [N m]).
        error: Σ_j |θ_j - θ_dj| at the samples (eq. 5.1) [rad].
        steps: heel strikes accepted; step_times: their times [s].
        fell: the walk ended before the steps asked for; reason: why it ended.
    """

    t: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    u: np.ndarray
    error: np.ndarray
    steps: int
    step_times: tuple[float, ...]
    fell: bool
    reason: str


class ChainCTCLoop:
    """Build once (the plant's integrator, the law), then :meth:`walk` from the gait's
    start."""

    def __init__(self, true_model: ChainModel, estimated: ChainModel, gait: ChainReference,
                 lam: float = 20.0, control_period: float = 0.002, step_height: float = 0.0,
                 actuated: tuple[bool, ...] | None = None):
        n = true_model.n
        _, B = joint_map(true_model)
        if actuated is not None and not (len(actuated) == n and all(actuated)):
            raise ValueError(f"CTC needs a fully actuated chain (the ankle and all {n - 1} "
                             f"joints); this one has motors {list(actuated)}")
        self.model, self.gait, self.Tf, self.h_step = true_model, gait, control_period, step_height
        self.B_inv = np.linalg.inv(B)
        x, tau, dt = ca.SX.sym("x", 2 * n), ca.SX.sym("tau", n), ca.SX.sym("dt")
        f = ca.vertcat(x[n:], true_model.forward_dynamics(x[:n], x[n:], tau))
        self._flow = ca.integrator("chain_plant", "cvodes", {"x": x, "p": ca.vertcat(tau, dt),
                                                             "ode": dt * f}, 0.0, 1.0,
                                   {"abstol": 1e-10, "reltol": 1e-10})
        q, dq, qd, dqd, ddqd = (ca.SX.sym(k, n) for k in ("q", "dq", "qd", "dqd", "ddqd"))
        e, de = q - qd, dq - dqd
        law = (ca.mtimes(estimated.mass_matrix(q), ddqd - 2 * lam * de - lam ** 2 * e)
               + estimated.bias(q, dq) + estimated.gravity(q))
        self._law = ca.Function("chain_ctc", [q, dq, qd, dqd, ddqd], [law])

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        g, tt = self.gait, np.clip(t, 0.0, self.gait.T)
        return tuple(np.array([np.interp(tt, g.t, a[:, j]) for j in range(a.shape[1])])
                     for a in (g.theta, g.dtheta, g.ddtheta))

    def _advance(self, x: np.ndarray, tau: np.ndarray, dt: float) -> np.ndarray:
        return np.array(self._flow(x0=x, p=np.r_[tau, dt])["xf"]).ravel()

    def _foot(self, x: np.ndarray) -> tuple[np.ndarray, float]:
        n = self.model.n
        p = np.array(self.model.swing_foot(x[:n])).ravel()
        vy = float(np.array(self.model.swing_foot_velocity(x[:n], x[n:])).ravel()[1])
        return p, vy

    def walk(self, steps: int) -> ChainWalk:
        n, g = self.model.n, self.gait
        x = np.r_[g.theta[0], g.dtheta[0]]
        t = t0 = 0.0
        T, TH, DTH, U, ERR, strikes = [], [], [], [], [], []
        lifted, reason = False, f"{steps} steps"
        while len(strikes) < steps:
            if t - t0 > 2 * g.T:
                reason = f"no heel strike within {2 * g.T:.3f} s of the step's start"
                break
            qd, dqd, ddqd = self.reference(t - t0)
            tau = np.array(self._law(x[:n], x[n:], qd, dqd, ddqd)).ravel()
            T.append(t), TH.append(x[:n]), DTH.append(x[n:]), U.append(self.B_inv @ tau)
            ERR.append(float(np.abs(x[:n] - qd).sum()))
            x1 = self._advance(x, tau, self.Tf)
            p1, vy1 = self._foot(x1)
            lifted = lifted or p1[1] > self.h_step + 1e-3
            if not (lifted and p1[1] <= self.h_step):
                x, t = x1, t + self.Tf
                continue
            lo, hi = 0.0, self.Tf                       # the touchdown inside the period
            for _ in range(50):
                mid = 0.5 * (lo + hi)
                if self._foot(self._advance(x, tau, mid))[0][1] > self.h_step:
                    lo = mid
                else:
                    hi = mid
            x_minus = self._advance(x, tau, hi)
            p, vy = self._foot(x_minus)
            _, F, v_old = (np.array(v).ravel() for v in self.model.impact(x_minus[:n],
                                                                           x_minus[n:]))
            ok, why = impact_is_physical(float(F[1]), float(v_old[1]))
            if vy >= 0 or p[0] < 0.5 * g.step_length or not ok:
                reason = (f"fell at t = {t + hi:.3f} s: touchdown at x = {p[0]:.3f} m "
                          f"(vy {vy:+.3f} m/s) is not a heel strike" + ("" if ok else f": {why}"))
                break
            q_plus, dq_plus = (np.array(v).ravel() for v in self.model.transition(
                x_minus[:n], x_minus[n:]))
            x, t = np.r_[q_plus, dq_plus], t + hi
            t0, lifted = t, False
            strikes.append(t)
        return ChainWalk(t=np.array(T), theta=np.array(TH), dtheta=np.array(DTH),
                         u=np.array(U), error=np.array(ERR), steps=len(strikes),
                         step_times=tuple(strikes), fell=len(strikes) < steps, reason=reason)
