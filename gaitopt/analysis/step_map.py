"""The step-to-step (Poincaré) map of a closed loop and its Jacobian by sensitivities: one
map for every robot and law, controlled walking (``stability``) and passive walking with
zero torque (``limit-cycle``, :mod:`gaitopt.analysis.passive`) alike.

Section: just after impact and relabelling (eqs. 2.46-2.47).  There the reference clock
restarts (t_ref = 0) and the sliding-mode integral is reset to zero, so neither is a
state of the section: the map acts on x⁺ = (q, dq), R²ⁿ → R²ⁿ (n the robot's coordinates),

    P(x⁺_k) = Δ(φ(t_hs, x⁺_k)) = x⁺_{k+1},

φ the sampled closed loop (torque held over each control period, the plant by the same
fixed-step RK4 as :class:`~gaitopt.control.closed_loop.ClosedLoop`) through the phases of
the step (:mod:`gaitopt.model.phases`: a knee-locked walker's knee strike, then its heel
strike), t_hs the first physical heel strike (the same fall and contact checks as
``simulate``), Δ impact + relabel.  Every post-impact state has its swing foot on the
ground (and rigid legs their knees straight and still), so P maps into a manifold of
lower dimension: DP's structural zero multipliers (left eigenvectors the manifold's
normals, :meth:`StepMap.section_normals`) are removed by restricting DP to its tangent
space.  On stairs every step starts in the middle of its tread (the stance foot's place
on the tread is not a state of the section).

The Jacobian is assembled from sensitivities, not differences:

* the flow: ∂(x, z)_{k+1}/∂(x, z)_k of every control period, chained inside the chunked
  generated C (``mapaccum`` of the period with its Jacobian, 64 periods a call);
* each event inside its period (a phase's guard, the touchdown), located by false
  position and then polished by Newton on the guard g(x(dt)) = 0 to machine precision;
  the event-time correction dx⁻/dx = A − v (∇g·A)/(∇g·v), A = ∂x(dt*)/∂x,
  v = ∂x(dt*)/∂dt;
* the resets: ∂Δ/∂x⁻ of the knee strike, and of the impact and relabelling.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from gaitopt.control.events import (classify_contact, contact_loss, fall_reason,
                                    first_stop, ground_gap, guard_masks, locate_guard,
                                    locate_touchdown)
from gaitopt.control.period import EVENT_NAMES
from gaitopt.core import codegen
from gaitopt.core.errors import SolverError

_FOOT_Y, _GUARD = EVENT_NAMES.index("foot_y"), EVENT_NAMES.index("phase_guard")


@dataclass(frozen=True)
class Step:
    """One application of the step map.

    Attributes:
        x_plus: the next post-impact state (q, dq) [rad, rad/s], (2n,).
        x_minus: the pre-impact state at the heel strike, (2n,).
        period: the step's duration [s].
        length: the swing foot's x at the heel strike [m].
        jacobian: ∂x_plus/∂x (2n, 2n), or None.
        guard_residual: |y_swing(x_minus)| after the Newton polish [m].
    """

    x_plus: np.ndarray
    x_minus: np.ndarray
    period: float
    length: float
    jacobian: np.ndarray | None
    guard_residual: float


def _phase_functions(period: ca.Function, Tf: float, chunk: int, k: str,
                     reset: ca.Function | None, guard: ca.Function | None
                     ) -> list[ca.Function]:
    """The sensitivity Functions of one phase of the step (names ending in ``k``: ``_i``
    for phase i of a robot with several, '' for one): a period with its Jacobian (dt free), ``chunk``
    periods of T_f with Φ = ∂(x, z)/∂x⁺₀ carried along, and for a phase a guard ends the
    period's sensitivities to the guard and the reset's Jacobian."""
    n = period.size1_in(1)
    x, z = ca.MX.sym("x", 2 * n), ca.MX.sym("z", n)
    t_ref, dt = ca.MX.sym("t_ref"), ca.MX.sym("dt")
    gains = ca.MX.sym("gains", period.size1_in(4))
    xn, zn, _, _, _, ev = period(x, z, t_ref, dt, gains)
    xz, xzn = ca.vertcat(x, z), ca.vertcat(xn, zn)
    J = ca.densify(ca.jacobian(xzn, xz))
    flow = ca.Function(f"step_flow{k}", [x, z, t_ref, dt, gains], [xn, zn, ev, J])
    out = [ca.Function(f"step_sens{k}", [x, z, t_ref, dt, gains],
                       [xn, J, ca.densify(ca.jacobian(xn, dt)),
                        ca.densify(ca.jacobian(ev[_FOOT_Y], dt))],
                       ["x", "z", "t_ref", "dt", "gains"], ["x_next", "J", "dxdt", "dydt"])]
    acc, Phi = ca.MX.sym("acc", 3 * n + 1), ca.MX.sym("Phi", 3 * n, 2 * n)
    xn1, zn1, ev1, J1 = flow(acc[:2 * n], acc[2 * n:3 * n], acc[3 * n], Tf, gains)
    one = ca.Function(f"step_flow_period{k}", [acc, Phi, gains],
                      [ca.vertcat(xn1, zn1, acc[3 * n] + Tf), ca.densify(ca.mtimes(J1, Phi)),
                       ev1])
    chunk_fn = one.mapaccum(f"step_flow_chunk{k}", chunk, [0, 1], [0, 1])
    x0, P0 = ca.MX.sym("x0", 3 * n + 1), ca.MX.sym("P0", 3 * n, 2 * n)
    A, PH, EV = chunk_fn(x0, P0, gains)
    out.append(ca.Function(f"step_sens_chunk{k}", [x0, P0, gains], [A, PH, EV],
                           ["acc", "Phi", "gains"], ["ACC", "PHI", "EV"]))
    if reset is not None:
        out.append(ca.Function(
            f"step_guard_sens{k}", [x, z, t_ref, dt, gains],
            [xn, zn, J, ca.densify(ca.jacobian(xzn, dt)),
             ca.densify(ca.jacobian(ev[_GUARD], dt)), ev[_GUARD]],
            ["x", "z", "t_ref", "dt", "gains"], ["x_next", "z_next", "J", "dxzdt", "dgdt", "g"]))
        xm = ca.MX.sym("x_minus", 2 * n)
        x_p, rate = reset(xm)
        g = guard(xm[:n])
        out.append(ca.Function(
            f"step_phase_reset{k}", [xm],
            [x_p, ca.densify(ca.jacobian(x_p, xm)), ca.densify(ca.jacobian(g, xm)), rate],
            ["x_minus"], ["x_plus", "D_reset", "grad_g", "closing_rate"]))
    return out


def _polish(dt: float, Tf: float, guard) -> float:
    """Newton on an event's guard inside a period, to machine precision: ``guard(dt) ->
    (g, dg/dt)``; dt kept in [0, Tf]."""
    for _ in range(8):
        g, rate = guard(dt)
        if abs(g) < 1e-15 or rate == 0:
            break
        dt = min(max(dt - g / rate, 0.0), Tf)
    return dt


class StepMap:
    """P and DP of one :class:`~gaitopt.control.closed_loop.ClosedLoop`; build once.
    ``compile = False`` keeps the sensitivity Functions in process (no compile; about 4x
    slower to evaluate)."""

    def __init__(self, closed_loop, chunk: int = 64, compile: bool = True):
        self.cl = cl = closed_loop
        # stairs: every step starts in the middle of its tread (the stance foot's place on
        # the tread is not a state of the section)
        self.ground = (None if cl.stairs is None
                       else functools.partial(cl.stairs.ground, 0.0))
        self.n = n = cl.model.n               # coordinates: x has 2n rows, z n
        self.K = chunk
        fns = []
        suffixes = [""] if len(cl.phases) == 1 else [f"_{i}" for i in range(len(cl.phases))]
        for period, k, reset, phase in zip(cl.symbolic["periods"], suffixes,
                                           cl.symbolic["resets"], cl.phases):
            fns += _phase_functions(period, cl.spec.control_period, chunk, k, reset,
                                    phase.guard)
        xm = ca.MX.sym("x_minus", 2 * n)
        x_plus = cl.symbolic["touchdown"](xm, 0.0)[4]
        fns.append(ca.Function(
            "step_reset", [xm], [x_plus, ca.densify(ca.jacobian(x_plus, xm)),
                                 ca.densify(ca.jacobian(cl.model.swing_foot(xm[:n])[1], xm))],
            ["x_minus"], ["x_plus", "D_reset", "grad_y"]))
        if codegen.find_compiler() is not None and cl.settings.compile and compile:
            # -O0: a few seconds to compile (-O1 takes 18 s for the 2x faster Jacobian);
            # the same arithmetic as the loop's -O2 (no fast-math, no contraction)
            lib = codegen.compile_functions(fns, "step_map", flags=("-O0",))
            fns = [lib[f.name()] for f in fns]
        calls = {f.name(): codegen.BufferedCall(f) for f in fns}
        self._sens = [calls[f"step_sens{k}"] for k in suffixes]
        self._chunks = [calls[f"step_sens_chunk{k}"] for k in suffixes]
        self._guard_sens = [calls.get(f"step_guard_sens{k}") for k in suffixes]
        self._phase_reset = [calls.get(f"step_phase_reset{k}") for k in suffixes]
        self._reset = calls["step_reset"]
        locks = np.asarray(cl.phases[-1].locks, float)     # held through the heel strike
        zero = np.zeros_like(locks)
        self._lock_normals = np.vstack([np.hstack([locks, zero]), np.hstack([zero, locks])])

    def section_normal(self, x: np.ndarray) -> np.ndarray:
        """∇ y_swing at the post-impact state ``x``: the normal of the manifold P maps
        into."""
        return self._reset(np.asarray(x, float))[2].ravel()

    def section_normals(self, x: np.ndarray) -> np.ndarray:
        """The normals (rows) of the post-impact manifold at ``x``: ∇ y_swing, and for a
        robot whose legs are rigid through the heel strike (knee locks) the locks on the
        angles and on the rates."""
        return np.vstack([self.section_normal(x)[None, :], self._lock_normals])

    # ------------------------------------------------------------------ map
    def __call__(self, x_plus: np.ndarray, jacobian: bool = True) -> Step:
        """One step from the post-impact state ``x_plus`` (its Jacobian too, unless
        ``jacobian`` is false: then the closed loop's own compiled chunk runs it, the same
        arithmetic).  Raises SolverError (with the reason) when the walker falls or scuffs
        before the next heel strike.  A step of several phases (knee locks) goes through
        each phase's guard and reset, the event time eliminated at each."""
        cl, s = self.cl, self.cl.settings
        Tf, T_ref = cl.spec.control_period, cl.gait.step_period
        n = self.n
        x, z, t_ref = np.asarray(x_plus, float).copy(), np.zeros(n), 0.0
        Phi = np.vstack([np.eye(2 * n), np.zeros((n, 2 * n))]) if jacobian else None
        lifted, n_done, gap, phase, guard, t_events = False, 0, 0.0, 0, 0.0, 0.0
        while True:
            X, Z, TR, EV, PHI = self._advance(x, z, t_ref, Phi, phase)
            K = len(TR)
            g_before = guard if cl.phases[phase].guard is not None else None
            k, starts, late, fall = first_stop(t_ref, X, TR, EV, T_ref, s, self.ground,
                                               cl.through(gap), g_before)
            if k:
                lifted = lifted or bool((EV[:k, _FOOT_Y] > 0).any())
                gap, guard = ground_gap(EV[k - 1], self.ground), float(EV[k - 1, _GUARD])
                x, z = X[k - 1], Z[k - 1]
                if jacobian:
                    Phi = PHI[:, 2 * n * (k - 1):2 * n * k]
            t_ref = float(starts[k]) if k < K else float(TR[-1])
            n_done += k
            if k == K:
                continue
            if late[k]:
                raise SolverError(f"no heel strike within twice the reference period "
                                  f"({2 * T_ref:.3f} s)")
            if fall[k]:
                raise SolverError(fall_reason(X[k], EV[k], n_done * Tf + t_events, Tf, s))
            if g_before is not None and guard_masks(EV[k:k + 1], guard)[0]:
                x, z, t_ref, Phi, dt = self._phase_event(x, z, t_ref, Phi, phase,
                                                         n_done * Tf + t_events)
                t_events += dt
                phase, guard = phase + 1, 1.0
                continue
            if g_before is not None:
                raise SolverError(f"scuff: the swing foot reached the ground before its knee "
                                  f"straightened (in the {cl.phases[phase].name} phase)")
            return self._heel_strike(x, z, t_ref, Phi, n_done * Tf + t_events, lifted,
                                     jacobian, phase)

    def _advance(self, x, z, t_ref, Phi, phase: int = 0):
        """One chunk of periods in ``phase``, one row a period: X (K, 2n), Z (K, n), T_ref
        (K,), events (K, 8) and, with ``Phi``, the sensitivities after each period (3n, 2n
        K)."""
        gains, n = self.cl.gains, self.n
        if Phi is None:
            X, Z, TR, OUT = self.cl.chunk_call(0, phase)(x, z, t_ref, gains)
            K = len(TR)
            return (X.reshape(K, 2 * n), Z.reshape(K, n), TR, OUT.reshape(K, -1)[:, 3 * n:],
                    None)
        ACC, PHI, EV = self._chunks[phase](np.r_[x, z, t_ref], Phi.ravel(order="F"), gains)
        K = self.K
        ACC = ACC.reshape(K, 3 * n + 1)
        return (ACC[:, :2 * n], ACC[:, 2 * n:3 * n], ACC[:, 3 * n], EV.reshape(K, -1),
                PHI.reshape(3 * n, 2 * n * K, order="F"))

    def _phase_event(self, x, z, t_ref, Phi, phase: int, t0: float):
        """The guard of ``phase`` inside the period from (x, z): located, polished by
        Newton to machine precision, the contact checked up to it, the reset applied (it
        must close the knee onto its stop), and Φ carried through with the event time
        eliminated.  Returns (x⁺, z, t_ref, Φ, dt)."""
        cl, n = self.cl, self.n
        Tf, gains = cl.spec.control_period, cl.gains
        period = cl.period_call(0, phase)

        def guard(d):
            *_, dgdt, g = self._guard_sens[phase](x, z, t_ref, d, gains)
            return g[0], dgdt[0]
        dt = _polish(locate_guard(period, x, z, t_ref, Tf, gains), Tf, guard)
        x_m, z_m, J, dxzdt, dgdt, g = self._guard_sens[phase](x, z, t_ref, dt, gains)
        ev = period(x, z, t_ref, dt, gains)[5]
        if contact_loss(ev, cl.settings):
            raise SolverError(fall_reason(x_m, ev, t0, dt, cl.settings))
        x_p, D_reset, grad_g, rate = self._phase_reset[phase](x_m)
        if not rate[0] < 0:
            raise SolverError(f"knee opened at t = {t0 + dt:.4f} s: the swing knee reached "
                              f"its stop while bending (flexion rate {rate[0]:+.3g} rad/s)")
        if Phi is not None:
            A = J.reshape(3 * n, 3 * n, order="F") @ Phi             # ∂(x, z)(dt*)/∂x⁺₀
            gf = np.r_[grad_g.ravel(), np.zeros(n)]
            A = A - np.outer(dxzdt, gf @ A) / float(gf @ dxzdt)       # event-time correction
            Phi = np.vstack([D_reset.reshape(2 * n, 2 * n, order="F") @ A[:2 * n], A[2 * n:]])
        return x_p, z_m, t_ref + dt, Phi, dt

    def _heel_strike(self, x, z, t_ref, Phi, t0, lifted, jacobian, phase: int = 0) -> Step:
        cl = self.cl
        Tf, gains = cl.spec.control_period, cl.gains
        period = cl.period_call(0, phase)
        dt = locate_touchdown(period, x, z, t_ref, Tf, gains, self.ground)
        tread = 0.0 if self.ground is None else float(self.ground(
            float(period(x, z, t_ref, dt, gains)[5][0])))     # the tread's height there

        def guard(d):
            x_d, _, _, dydt = self._sens[phase](x, z, t_ref, d, gains)
            return float(np.array(cl.model.swing_foot(x_d[:self.n]))[1, 0]) - tread, dydt[0]
        dt = _polish(dt, Tf, guard)
        x_m, J, dxdt, dydt = self._sens[phase](x, z, t_ref, dt, gains)
        ev = period(x, z, t_ref, dt, gains)[5]    # the contact up to the touchdown
        if contact_loss(ev, cl.settings):
            raise SolverError(fall_reason(x_m, ev, t0, dt, cl.settings))
        foot_x, foot_vy, F, v_old, x_p, _ = cl.touchdown(x_m, min(t_ref + dt, cl.gait.step_period))
        c = classify_contact(t0 + dt, x_m, lifted, cl.gait.step_length, cl.settings,
                             float(foot_x[0]), float(foot_vy[0]), F, float(v_old[0]),
                             gap=0.0 if self.ground is None else ground_gap(ev, self.ground))
        if not c.heel_strike:
            raise SolverError(f"scuff at t = {c.t:.3f} s, x = {c.foot_x:.3f} m: {c.why}")
        x_plus, D_reset, grad_y = self._reset(x_m)
        jac = None
        if jacobian:
            n = self.n
            A = (J.reshape(3 * n, 3 * n, order="F") @ Phi)[:2 * n]      # ∂x(dt*)/∂x⁺₀
            g = grad_y.ravel()
            A = A - np.outer(dxdt, g @ A) / float(g @ dxdt)              # event-time correction
            jac = D_reset.reshape(2 * n, 2 * n, order="F") @ A
        y = float(np.array(cl.model.swing_foot(x_m[:self.n]))[1, 0]) - tread
        return Step(x_plus=x_plus, x_minus=x_m, period=t0 + dt, length=float(foot_x[0]),
                    jacobian=jac, guard_residual=abs(y))
