"""Gait design by the constraint-function DAE (thesis ch. 3, §5.2), integrated with IDAS.

Semi-explicit DAE: differential states x = (q, dq), algebraic states z = ddq,

    q' = dq,   dq' = ddq,   0 = r(q, dq, ddq)      (r: the stabilised S1..S5 rows)

integrated by SUNDIALS IDAS through ``casadi.integrator('idas')``, one run between
events, with samples at most ``output_step`` (2 ms) apart and the event functions
checked 8 times per sample interval.  Along the solution gaitopt watches

* the swing-leg singularity measure m (``GaitConstraints.swing_monitor``): the
  constant-energy row S5 and the S4 row become parallel in (ddq3, ddq4) at an
  *impasse point*, where the solution ceases to exist.  At rest the S5 row is zero
  (∂V/∂dq = D dq), so the DAE is singular there as well.  The crossing of
  |m| = ``monitor_threshold`` is located between the two checks that bracket it
  (Hermite root, one IDAS run, Newton steps in time), then an **energy injection** is
  applied: a velocity jump of the swing leg along the
  one direction that leaves S1'..S4' unchanged, of a size set by the policy.
  IDAS is then restarted from the new, consistent state (z from the linear system);
* heel strike: swing-foot height y_e = 0 while descending, after the foot has lifted,
  with x_e > 0 — located to 1e-10 s;
* swing-knee hyperextension (q4 < 0), a foot that scuffs the ground behind the
  stance foot, and a time limit: the step stops cleanly with a reason.

Policies for injections (``InjectionPolicy.policy``): ``fewest`` (a look-ahead that
shoots the rest of the step to choose each mid-step injection; see
:mod:`gaitopt.design.lookahead`), ``restore_monitor`` (jump until |m| =
``monitor_target``: the least jump that buys a set distance from the singular set),
``fixed_energy`` (each jump adds ``energy`` J), ``none`` (stop at the first impasse and
report it).  The start from rest always
needs ``start_energy`` J: at dq = c·δ the monitor does not depend on c, so no
singularity measure can choose the amount.
"""
from __future__ import annotations

import logging
import math
import time
from typing import Sequence

import casadi as ca
import numpy as np

from gaitopt.core.errors import interrupted, interrupts_recorded
from gaitopt.core.quiet import stderr_silenced
from gaitopt.core.gait import Gait, HeelStrike, Injection
from gaitopt.core import codegen
from gaitopt.design.compiled import design_functions
from gaitopt.design.constraint_functions import GaitConstraints, GaitDesign
from gaitopt.model.impact import impact_is_physical
from gaitopt.model.biped import BipedModel
from gaitopt.core.rootfind import first_crossing, newton_crossing
from gaitopt.design.lookahead import choose_injections
from gaitopt.design.settings import InjectionPolicy, IntegratorSettings
from gaitopt.design.step_run import StepFailed, StepRun

log = logging.getLogger(__name__)

SUB_OUTPUTS = 8     # event checks per output interval

class GaitDesigner:
    """Designs one step from the constraint functions; build once, call :meth:`design` often."""

    def __init__(self, model: BipedModel, design: GaitDesign,
                 settings: IntegratorSettings | None = None):
        self.model = model
        #: the longest IDAS run, in output intervals (it is restarted after every event)
        self.max_run = 32
        # event checks between the outputs: each IDAS run reports SUB_OUTPUTS states per
        # output interval (IDAS interpolates them from its own polynomial, nearly free),
        # so an event is found on an interval 1/8 as long and located in one or two runs
        self.sub = SUB_OUTPUTS
        self.gait_design = design
        self.settings = settings or IntegratorSettings()
        self.gc = GaitConstraints(model, design)
        # To start each run from an exactly consistent point without IDACalcIC (whose line
        # search fails on near-singular but consistent states), integrate the deviation
        #     x(s) = x0 + s h f0 + y(s),   s in [0, 1],   f0 = (dq0, ddq0),
        # so y(0) = 0 and y'(0) = 0 are consistent by construction.
        fns = design_functions(self.gc)
        self._dae, self._design_values = fns.dae, fns.values
        self._grids: dict[int, codegen.BufferedCall] = {}
        self._zeros = np.zeros(10)
        self._events = fns.events
        self._event_maps: dict[int, codegen.BufferedCall] = {}
        self._ddq_fn = fns.ddq
        # single-state calls through buffers (0.3 µs of call overhead instead of ~25 µs)
        call = codegen.BufferedCall
        self._ddq_call = call(fns.ddq)
        self._events_one = call(fns.events)
        self._monitor = call(fns.monitor)       # (q, dq) -> [m]
        self._energy = call(fns.energy)         # (q, dq) -> [V]
        self._direction = call(fns.direction)   # q -> [δ]
        self._mass = call(fns.mass)             # q -> [D, by columns]
        self._memo: dict = {}
        # the runs' sizes (a power of two of output intervals, sub states each)
        for n in [1] + [self.sub << j for j in range(self.max_run.bit_length())]:
            self._grids[n] = call(self._integrator(n))
            if n > 1:
                self._event_maps[n] = call(self._events.map(n))

    def monitor_value(self, q: np.ndarray, dq: np.ndarray) -> float:
        """The swing-leg singularity measure m at (q, dq) (``GaitConstraints.swing_monitor``)."""
        return float(self._monitor(q, dq)[0][0])

    def energy_value(self, q: np.ndarray, dq: np.ndarray) -> float:
        """The total energy V = K + P at (q, dq) [J]."""
        return float(self._energy(q, dq)[0][0])

    def _ddq(self, x: np.ndarray) -> list[np.ndarray]:
        """[the consistent ddq at the state x] (the linear stabilised rows solved)."""
        return self._ddq_call(x, self._design_values)

    # ------------------------------------------------------------ primitives
    def _integrator(self, n: int) -> ca.Function:
        """IDAS over s in [0, 1] with n equal output intervals (one call, no restarts)."""
        s = self.settings
        grid = 1.0 if n == 1 else [k / n for k in range(1, n + 1)]
        return ca.integrator(f"gait_dae_step{n}", "idas", self._dae, 0.0,
                             grid, {"abstol": s.abstol, "reltol": s.reltol,
                                    "calc_ic": False, "suppress_algebraic": True,
                                    "max_num_steps": 20000, "disable_internal_warnings": True,
                                    "show_eval_warnings": False})

    def integrate_outputs(self, x: np.ndarray, h: float, n: int) -> np.ndarray:
        """The states after 1..n intervals of length h, by one IDAS run (columns).
        IDAS is not restarted at the outputs, which is what makes a step fast: a restart
        costs the order and step-size ramp-up of BDF (about 10x for 2 ms intervals)."""
        if n not in self._grids:
            self._grids[n] = codegen.BufferedCall(self._integrator(n))
        z0 = self._ddq(x)[0]
        if not np.all(np.isfinite(z0)):
            raise StepFailed("singular algebraic system")
        f0 = np.concatenate((x[5:], z0))
        try:
            xf = self._grids[n](self._zeros, z0,
                                np.concatenate(((n * h,), x, f0, self._design_values)))[0]
        except RuntimeError as exc:
            if interrupted(exc):
                raise KeyboardInterrupt from None
            raise StepFailed(str(exc).strip().splitlines()[-1]) from None
        frac = np.arange(1, n + 1) / n
        return x[:, None] + n * h * f0[:, None] * frac[None, :] + xf.reshape(n, 10).T

    def integrate(self, x: np.ndarray, h: float) -> np.ndarray:
        """The state after one interval of length h (a fresh IDAS run).  Memoised on (x, h):
        locating an event asks for the same runs again (the interval's end, the located
        point, a second candidate event on the same interval), and an IDAS run is
        deterministic, so a repeat is the same numbers without the run."""
        key = (x.tobytes(), float(h))
        hit = self._memo.get(key)
        if hit is None:
            if len(self._memo) > 256:
                self._memo.clear()
            try:
                hit = self.integrate_outputs(x, h, 1)[:, 0]
            except StepFailed as exc:
                hit = exc
            self._memo[key] = hit
        if isinstance(hit, StepFailed):
            raise hit
        return hit.copy()

    def seed(self, x: np.ndarray, h: float, x_end: np.ndarray) -> None:
        """Tell the memo of :meth:`integrate` that the run of length h from x ends at x_end
        (a state a longer run has already passed through)."""
        self._memo[(x.tobytes(), float(h))] = x_end.copy()

    def event_values(self, x: np.ndarray) -> np.ndarray:
        """x_e, y_e, q4, m, hip height (one state, or a row per column of states)."""
        if x.ndim == 1:
            return self._events_one(x)[0]
        n = x.shape[1]
        if n not in self._event_maps:                  # a buffered map per width
            self._event_maps[n] = codegen.BufferedCall(self._events.map(n))
        return self._event_maps[n](x.ravel(order="F"))[0].reshape(n, 5)

    def locate(self, x: np.ndarray, h_hi: float, g, g_tol: float = 0.0) -> float:
        """Smallest h in (0, h_hi] with g(state(h)) >= 0, given g(state(0)) < 0; an IDAS
        failure counts as "past the event" (the solution ceases to exist beyond an impasse).

        It starts from the root of the cubic Hermite interpolant of g on the interval (g and
        dg/dt at both ends) and polishes it by Newton's method on IDAS runs, inside a bracket
        that it keeps, to the root itself (time ``event_tol``; an impasse also within
        0 <= g <= ``g_tol``), so that where it stops does not depend on how it got there;
        Illinois false position is the fall-back.  Two or three runs instead of five to
        ten."""
        def g_at(h: float) -> float | None:
            try:
                return g(self.integrate(x, h))
            except StepFailed:
                return None
        tol = self.settings.event_tol
        g0 = g(x)
        h = self._newton_event(x, h_hi, g, g0, tol, g_tol)
        return h if h is not None else first_crossing(g_at, h_hi, g0, tol, g_tol)

    def hermite_state(self, xa: np.ndarray, xb: np.ndarray, fa: np.ndarray, fb: np.ndarray,
                       h: float, tau: float) -> np.ndarray:
        """The state at tau in [0, h] on the cubic Hermite interpolant between two states of
        one IDAS run h apart, with their rates fa, fb from the DAE."""
        u = tau / h
        h00, h10 = (1 + 2 * u) * (1 - u) ** 2, u * (1 - u) ** 2
        h01, h11 = u * u * (3 - 2 * u), u * u * (u - 1)
        return h00 * xa + h10 * h * fa + h01 * xb + h11 * h * fb

    def locate_between(self, xa: np.ndarray, xb: np.ndarray, h: float,
                        g) -> tuple[float, np.ndarray]:
        """The first crossing of g (g(xa) < 0 <= g(xb)) between two states of one IDAS run
        h apart (an eighth of an output step or less), and the state there, with one IDAS
        run.  The root of g on the cubic Hermite interpolant of the two states (rates from
        the DAE) is within about 1e-8 s of the true one; one IDAS run from xa gives the
        state there, and Newton steps in time along the solution's Taylor expansion
        x + δ f + δ² f'/2 (|δ| ~ 1e-8 s: the expansion's error is ~1e-24 times the third
        time derivative) move it onto the root, within ``event_tol`` on its far side
        (g >= 0).  None when IDAS fails: the caller locates by runs alone."""
        tol = self.settings.event_tol
        t, x_h = self.hermite_root(xa, xb, h, g)
        if t == 0.0:
            return t, x_h
        try:
            x = self.integrate(xa, t)
        except StepFailed:
            return None
        f, eps = self.flow(x), 1e-7
        df = (self.flow(x + eps * f) - self.flow(x - eps * f)) / (2 * eps)
        delta = 0.0
        for _ in range(4):
            xd = x + delta * f + 0.5 * delta * delta * df
            gd = g(xd)
            if gd >= 0 and abs(gd / self.rate(g, xd)) <= 0.5 * tol:
                return t + delta, xd
            delta += -gd / self.rate(g, xd) + 0.25 * tol
        return None

    def hermite_root(self, xa: np.ndarray, xb: np.ndarray, h: float,
                      g) -> tuple[float, np.ndarray]:
        """The first root of g (g(xa) < 0 <= g(xb); else 0) on the cubic Hermite
        interpolant of two states of one IDAS run h apart, and the interpolated state
        there: within about 1e-8 s and 1e-8 of the solution's (see :meth:`locate_between`)."""
        fa, fb = (self.flow(x) for x in (xa, xb))
        g_a = g(xa)
        if not g_a < 0:
            return 0.0, xa.copy()
        t = first_crossing(lambda tau: g(self.hermite_state(xa, xb, fa, fb, h, tau)), h, g_a,
                           self.settings.event_tol)
        return t, self.hermite_state(xa, xb, fa, fb, h, t)

    def flow(self, x: np.ndarray) -> np.ndarray:
        """dx/dt = (dq, ddq) of the DAE at a state."""
        return np.concatenate((x[5:], self._ddq(x)[0]))

    def rate(self, g, x: np.ndarray, eps: float = 1e-7) -> float:
        """dg/dt at the state x along the DAE's solution (central difference along ẋ)."""
        f = self.flow(x)
        return (g(x + eps * f) - g(x - eps * f)) / (2 * eps)

    def _newton_event(self, x, h_hi, g, g0, tol, g_tol) -> float | None:
        """The event by Hermite start and safeguarded Newton (see :meth:`locate`), or None
        to fall back."""
        def state_at(t: float):
            try:
                return self.integrate(x, t)
            except StepFailed:
                return None
        return newton_crossing(state_at, g, lambda xx: self.rate(g, xx), x, g0, h_hi, tol,
                               g_tol)

    def jump_for_energy(self, q: np.ndarray, dq: np.ndarray, energy: float,
                         sign: float) -> np.ndarray:
        """The jump sign·u·δ (u >= 0) along the injection direction that adds ``energy`` J:
        ΔV = u (δᵀD dq) sign + u² (δᵀD δ)/2, solved for u."""
        delta = self._direction(q)[0]
        D = self._mass(q)[0].reshape(5, 5)            # symmetric: rows = columns
        a, b = float(delta @ D @ dq), float(delta @ D @ delta)
        u = (-sign * a + math.sqrt(max(a * a + 2 * b * energy, 0.0))) / b
        return sign * u * delta

    def growth_sign(self, q: np.ndarray, dq: np.ndarray) -> float:
        """The sign of a jump along δ that makes |m| grow (away from the impasse)."""
        delta = self._direction(q)[0]
        eps = 1e-6 * max(1.0, float(np.linalg.norm(dq)))
        m_plus = abs(float(self._monitor(q, dq + eps * delta)[0][0]))
        return 1.0 if m_plus >= abs(float(self._monitor(q, dq - eps * delta)[0][0])) else -1.0

    def injection_jump(self, q: np.ndarray, dq: np.ndarray, policy: InjectionPolicy,
                   kind: str) -> np.ndarray:
        """The velocity jump c·δ for an injection of the given kind (not ``fewest``'s
        mid-step jumps, which :mod:`gaitopt.design.lookahead` chooses)."""
        m = self.model
        if kind == "start":
            delta = np.array(self.gc.injection_direction(q)).ravel()
            vy = float(m.swing_foot_velocity(q, delta)[1])
            return self.jump_for_energy(q, dq, policy.start_energy, 1.0 if vy >= 0 else -1.0)
        sign = self.growth_sign(q, dq)
        if policy.policy == "fixed_energy":
            return self.jump_for_energy(q, dq, policy.energy, sign)
        delta = self._direction(q)[0]

        def mon(c: float) -> float:
            return abs(float(self._monitor(q, dq + c * delta)[0][0]))

        target = policy.monitor_target
        c_hi = 0.1 * max(1.0, float(np.linalg.norm(dq)))
        while mon(sign * c_hi) < target:
            c_hi *= 2.0
            if c_hi > 1e4:
                raise StepFailed(f"no jump restores |m| to {target} "
                                  f"(|m| saturates at {mon(sign * c_hi):.3f})")
        from scipy.optimize import brentq
        c = brentq(lambda c: mon(sign * c) - target, 0.0, c_hi, xtol=1e-12)
        return sign * c * delta

    # ------------------------------------------------------------------ design
    def design(self, q0, dq0=None, policy: InjectionPolicy | None = None) -> Gait:
        """Integrate one step from (q0, dq0) until heel strike or a stop; never raises for
        a step that cannot be completed (the Gait's status and reason say why)."""
        with stderr_silenced(), interrupts_recorded():
            return self._design(q0, dq0, policy)

    def replay(self, q0, dq0, injections: Sequence[Injection]) -> Gait:
        """Integrate one step from (q0, dq0) with the given injections (each velocity jump
        applied at its time; no impasse is located, no policy chooses) until heel strike or
        a stop: a designed step's schedule run again, or one from elsewhere."""
        with stderr_silenced(), interrupts_recorded():
            return self._design(q0, dq0, InjectionPolicy(policy="none", monitor_threshold=1e-3,
                                                         monitor_target=2e-3),
                                schedule=sorted(injections, key=lambda i: i.t))

    def _design(self, q0, dq0, policy: InjectionPolicy | None, schedule=None) -> Gait:
        wall0 = time.perf_counter()
        self._memo.clear()            # repeats are reused within a step, never across calls
        q0 = np.asarray(q0, float)
        dq0 = np.zeros(5) if dq0 is None else np.asarray(dq0, float)
        run = StepRun(self, q0, dq0, policy or InjectionPolicy(), schedule,
                      look_ahead=choose_injections)
        run.run()
        gait = self._assemble(np.array(run.ts), np.array(run.xs), run.injections, run.heel,
                              run.status, run.reason)
        object.__setattr__(gait, "info", {**gait.info, "wall_time_s": time.perf_counter() - wall0,
                                          "impasse_points": run.n_impasse,
                                          "lookahead_shots": run.stats["shots"]})
        return gait

    # ---------------------------------------------------------------- results
    def heel_strike(self, t: float, x: np.ndarray) -> HeelStrike:
        m = self.model
        q, dq = x[:5], x[5:]
        dq_plus, F, v_old = (np.array(v).ravel() for v in m.impact_full(q, dq))
        q_next, dq_next = (np.array(v).ravel() for v in m.transition(q, dq))
        ok, why = impact_is_physical(float(F[1]), float(v_old[1]))
        return HeelStrike(t=t, q=q.copy(), dq_minus=dq.copy(), dq_plus=dq_plus, q_next=q_next,
                          dq_next=dq_next, impulse=F, old_stance_foot_vy=float(v_old[1]),
                          physical=ok, reason=why)

    def _assemble(self, t, xs, injections, heel, status, reason) -> Gait:
        m = self.model
        Q, DQ = xs[:, :5], xs[:, 5:]
        DDQ = np.array(self._ddq_fn(xs.T, self._design_values)).T
        K = np.array(m.kinetic_energy(Q.T, DQ.T)).ravel()
        # at rest (before the start injection) the DAE defines no ddq: use the right limit
        for k in range(len(t) - 2, -1, -1):
            if K[k] < 1e-12 and t[k + 1] == t[k]:
                DDQ[k] = DDQ[k + 1]
        qT, dqT, ddqT = Q.T, DQ.T, DDQ.T
        tau = np.array(m.inverse_dynamics(qT, dqT, ddqT)).T
        P = np.array(m.potential_energy(qT)).ravel()
        foot = np.array(m.swing_foot(qT)).T
        res = np.array(self.gc.residual(qT, dqT, ddqT)).T
        S = np.array(self.gc.constraints(qT, dqT)).T
        mon = np.array(self.gc.swing_monitor(qT, dqT)).ravel()
        # samples at rest (before the start injection) have no defined ddq: skip them
        finite = np.isfinite(res).all(axis=1) & (K > 1e-12)
        return Gait(t=t, q=Q, dq=DQ, ddq=DDQ, tau=tau, K=K, P=P, V=K + P, foot=foot,
                    injections=tuple(injections), heel_strike=heel, status=status,
                    reason=reason, source="dae",
                    residual_max=float(np.abs(res[finite]).max()) if finite.any() else math.nan,
                    info={"S": S, "monitor": mon, "residual": res,
                          "params": self.model.params.as_dict(), "slope": self.model.slope})
