"""Passive walking down a slope or down stairs: a walker's limit cycle as the fixed point
of the one closed loop's step map (:mod:`gaitopt.analysis.step_map`) under the zero-torque
law, and its Floquet multipliers by the map's sensitivities.

The walker is the :class:`~gaitopt.control.closed_loop.ClosedLoop` every controlled robot
walks, with τ = 0: the plant by fixed-step RK4 (h = 0.5 ms, in the model's time unit), the
phases of its step (:mod:`gaitopt.model.phases`: a knee-locked walker's knee strike, then
its heel strike of rigid legs), each event located and polished by Newton to machine
precision and checked physical where it happens, the impact and the support exchange.  A
cycle solves P(x) − x = 0 by Newton with the sensitivity Jacobian (:func:`~gaitopt.analysis
.stability.fixed_point`); its multipliers are those of DP on the post-impact manifold (the
swing foot on the ground; for rigid legs both knees straight and still), and the
structural zero of the heel strike's guard is listed last.

Conventions of the passive-walking literature: the stance foot is pinned (its contact
force is recorded, not enforced); a leg without a knee passes through the ground while the
legs pass each other (a heel strike is the foot coming down onto the ground ahead); on
stairs every step lands on the next tread (``step_height`` m above the last along the
slope's normal).

The section of a problem file (``[passive] guess``, the cycle's ``fixed_point``) is the
chain's angles and rates, or for rigid legs (knee locks) the legs' angles and rates
(stance leg, [torso,] swing leg): :meth:`PassiveWalker.to_full` and
:meth:`PassiveWalker.to_section` map between the two.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from gaitopt.analysis.stability import fixed_point, section_multipliers
from gaitopt.analysis.step_map import StepMap
from gaitopt.control.closed_loop import ClosedLoop
from gaitopt.control.result import SimResult
from gaitopt.control.settings import SimulationSettings
from gaitopt.control.spec import ControllerSpec
from gaitopt.control.stairs import Stairs
from gaitopt.core.errors import SolverError
from gaitopt.core.gait import Gait, HeelStrike
from gaitopt.model.chain import ChainModel
from gaitopt.model.phases import rigid_leg_map

#: Half the longest step a passive walk may take [s, or the model's time unit].
PERIOD_HALF = 10.0

#: The zero-torque law of every passive walk: RK4 steps of 0.5 ms (two a period).
ZERO_TORQUE = ControllerSpec(name="passive", kind="zero_torque", lam=1.0,
                             control_period=0.001)


@dataclass(frozen=True)
class LimitCycle:
    """A passive limit cycle.

    Attributes:
        fixed_point: the post-impact state of the cycle, on the problem's section.
        step_period: T [s, or √(l/g) units for a nondimensional model].
        multipliers: the Floquet multipliers (complex), largest first; the last is the
            structural zero of the heel strike's guard.
        residual: max |P(x*) − x*| at the fixed point.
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


class PassiveWalker:
    """An unactuated chain on a slope or stairs, walked by the one closed loop with zero
    torque; build once (one compiled loop and step map per robot and terrain, whatever
    the start state)."""

    def __init__(self, model: ChainModel, step_height: float = 0.0):
        self.model, self.step_height = model, float(step_height)
        # a heel strike must land 1 mm ahead at least, within 2 x PERIOD_HALF of the step's
        # start; on stairs on the next tread, which reaches from 1 mm ahead on and on
        L = model.leg_length
        settings = SimulationSettings(stance_foot="pinned", min_hip_height=0.35 * L,
                                      min_step_length_fraction=1e-3 / L)
        stairs = (Stairs(height=self.step_height, tread=1e6, first_edge=1e-3)
                  if self.step_height else None)
        self.loop = ClosedLoop(model, ZERO_TORQUE, self._reference(), settings=settings,
                               stairs=stairs)
        self.phases = self.loop.phases                # built once, by the loop
        self.rigid = len(self.phases) > 1              # legs rigid through the heel strike
        T = rigid_leg_map(model) if self.rigid else np.eye(model.n)
        self._full = np.kron(np.eye(2), T)                    # section -> (θ, θ̇)
        # its left inverse (TᵀT)⁻¹Tᵀ: halves of a leg's two angles, exact in floating point
        self._section = np.kron(np.eye(2), np.linalg.solve(T.T @ T, T.T))
        self.map = StepMap(self.loop)

    def _reference(self) -> Gait:
        """What the loop asks of a reference: a step time (a heel strike later than twice
        it is a fall) and a step length (a heel strike lands at least
        ``min_step_length_fraction`` of it ahead); zero torque follows none."""
        n, L = self.model.n, self.model.leg_length
        zeros = np.zeros((2, n))
        return Gait(t=np.array([0.0, PERIOD_HALF]), q=zeros, dq=zeros, ddq=zeros, tau=zeros,
                    K=np.zeros(2), P=np.zeros(2), V=np.zeros(2),
                    foot=np.array([[-L, 0.0], [L, 0.0]]), source="passive", status="start",
                    info={"robot_record": self.model.spec.as_dict(),
                          "slope": self.model.slope})

    def to_full(self, s) -> np.ndarray:
        """The chain's state (θ, θ̇) of a section state."""
        return self._full @ np.asarray(s, float)

    def to_section(self, x) -> np.ndarray:
        return self._section @ np.asarray(x, float)

    def step(self, s, jacobian: bool = False):
        """One passive step from the section state ``s``: the next section state, the step
        time and (``jacobian``) ∂P/∂s.  SolverError when the walker falls or scuffs."""
        st = self.map(self.to_full(s), jacobian)
        J = None if st.jacobian is None else self._section @ st.jacobian @ self._full
        return self.to_section(st.x_plus), st.period, J

    def limit_cycle(self, s0, tol: float = 1e-11, max_iter: int = 40) -> LimitCycle:
        """Newton from the section state ``s0``."""
        x, st, history = fixed_point(self.map, self.to_full(s0), tol=tol, max_iter=max_iter)
        if st.length < 1e-3:
            raise SolverError("Newton converged to a standstill (no step length), not to a "
                              "walking cycle: start nearer the cycle")
        mult, trivial = section_multipliers(st.jacobian, self.map.section_normals(x))
        lc = LimitCycle(fixed_point=self.to_section(x), step_period=st.period,
                        multipliers=np.r_[mult, trivial], residual=history[-1],
                        step_length=st.length, speed=st.length / st.period,
                        newton_iterations=len(history) - 1, slope=self.model.slope,
                        step_height=self.step_height)
        if not self.rigid:
            return lc
        return replace(lc, details=knee_strike_details(self, self.walk(lc)))

    def walk(self, lc: LimitCycle) -> SimResult:
        """One step of the loop from the cycle's fixed point: the cycle sampled every 0.5
        ms, each event's instant twice (before and after), the heel strike at the step
        map's time and state (polished to machine precision; the run locates it to 1e-9
        s)."""
        x = self.to_full(lc.fixed_point)
        sim = self.loop.run(1, start=x)
        if sim.fell:
            raise SolverError(f"the cycle does not walk: {sim.fall_reason}")
        st = self.map(x, False)
        n = self.model.n
        t, q, dq = sim.t.copy(), sim.q.copy(), sim.dq.copy()
        t[-1], q[-1], dq[-1] = st.period, st.x_minus[:n], st.x_minus[n:]
        strike = replace(sim.heel_strikes[0], t=st.period, x_minus=st.x_minus,
                         x_plus=st.x_plus)
        return replace(sim, t=t, q=q, dq=dq, step_times=np.array([st.period]),
                       heel_strike_states=st.x_minus[None, :], heel_strikes=(strike,))

    def trajectory(self, lc: LimitCycle, sim: SimResult | None = None):
        """One step of the cycle: t, θ, θ̇ and, for rigid legs, the phase of each sample
        (0 knee free, 1 locked)."""
        sim = self.walk(lc) if sim is None else sim
        if not self.rigid:
            return sim.t, sim.q, sim.dq
        return sim.t, sim.q, sim.dq, phase_of_samples(sim)


def phase_of_samples(sim: SimResult) -> np.ndarray:
    """The phase (0, 1, ...) of each sample of a one-step walk: an event's instant is
    sampled twice, the first sample before it, the second after."""
    phase = np.zeros(len(sim.t), int)
    for t_event, _ in sim.phase_events:
        first = int(np.searchsorted(sim.t, t_event, side="left"))
        phase[first + 1:] += 1
    return phase


def knee_strike_details(walker: PassiveWalker, sim: SimResult) -> dict:
    """The knee strike, the locks' torques and the swing foot's clearance of a knee-locked
    cycle, from one walked step (``details["knee_strike"]`` of its LimitCycle)."""
    model, (free, locked) = walker.model, walker.phases
    n = model.n
    phase = phase_of_samples(sim)
    k = int(np.flatnonzero(phase == 1)[0])              # the first sample after the strike
    xm, xp = np.r_[sim.q[k - 1], sim.dq[k - 1]], np.r_[sim.q[k], sim.dq[k]]
    zero = np.zeros(n)
    torque = [np.array((free, locked)[p].lock_torque(q, dq, zero)).ravel()
              for p, q, dq in zip(phase, sim.q, sim.dq)]
    stance = min(float(tq[0]) for tq in torque)
    swing = min(float(tq[1]) for tq, p in zip(torque, phase) if p == 1)
    feet = np.array(model.swing_foot(sim.q.T)).T
    x0, x1 = feet[0, 0], feet[-1, 0]
    mid = (feet[:, 0] > x0 + 0.1 * (x1 - x0)) & (feet[:, 0] < x1 - 0.1 * (x1 - x0))

    def energy(x) -> float:
        return float(model.energy(x[:n], x[n:]))

    hs = sim.heel_strikes[0]
    t_knee = sim.t[k]
    closing = float(locked.locks[1] @ sim.dq[k - 1])        # d(swing flexion)/dt
    return {"knee_strike": {
        "time": float(t_knee), "time_after_knee_strike": float(sim.step_times[0] - t_knee),
        "closing_rate": closing, "kinetic_energy_lost": energy(xm) - energy(xp),
        "stance_knee_lock_torque_min": stance, "stance_knee_needs_latch": stance < 0,
        "swing_knee_lock_torque_min": swing,
        "swing_foot_min_height_mid_swing": float(feet[mid, 1].min() - walker.step_height),
        "swing_knee_needs_latch": bool(swing < 0),
        "heel_strike_impulse": np.asarray(hs.impulse, float).tolist(),
        "old_stance_foot_lift_rate": float(hs.old_stance_foot_vy),
    }}


def cycle_gait(walker: PassiveWalker, lc: LimitCycle, sim: SimResult | None = None) -> Gait:
    """A passive cycle as the :class:`~gaitopt.core.gait.Gait` the closed loop walks with
    the zero-torque law (and the step map analyses): θ, θ̇, θ̈ of one walked step (every
    0.5 ms; an event's instant twice), zero torques, the energies, the swing foot and the
    heel strike, with the robot's record, the slope and the stairs."""
    model = walker.model
    n = model.n
    sim = walker.walk(lc) if sim is None else sim
    t, th, dth = sim.t, sim.q, sim.dq
    phase = phase_of_samples(sim)
    zero = np.zeros(n)
    ddth = np.array([np.array(walker.phases[p].forward_dynamics(a, b, zero)).ravel()
                     for p, a, b in zip(phase, th, dth)])
    K = np.array(model.kinetic_energy(th.T, dth.T)).ravel()
    P = np.array(model.potential_energy(th.T)).ravel()
    hs = sim.heel_strikes[0]
    q, dq = hs.x_minus[:n], hs.x_minus[n:]
    dq_plus = np.array(walker.phases[-1].impact(q, dq)[0]).ravel()
    return Gait(t=t, q=th, dq=dth, ddq=ddth, tau=np.zeros_like(th), K=K, P=P, V=K + P,
                foot=np.array(model.swing_foot(th.T)).T,
                heel_strike=HeelStrike(t=float(hs.t), q=q, dq_minus=dq, dq_plus=dq_plus,
                                       q_next=hs.x_plus[:n], dq_next=hs.x_plus[n:],
                                       impulse=np.asarray(hs.impulse, float),
                                       old_stance_foot_vy=float(hs.old_stance_foot_vy),
                                       physical=True, reason=""),
                source="passive_cycle", reason="a passive limit cycle (zero torque)",
                residual_max=lc.residual,
                info={"robot_record": model.spec.as_dict(), "slope": model.slope,
                      "step_height": lc.step_height})
