"""The ``Gait`` result: one step of single support, however it was made (DAE or NLP).

A gait is sampled on a time grid from the start of the step (first row) to just
before heel strike (last row).  It carries its energy profile, the energy
injections that made it possible (for constraint-function designs), the heel-strike
state and the checks of the thesis (repeatability, swing knee, foot clearance).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Injection:
    """An energy injection: a velocity jump of the swing leg at time ``t``.

    Attributes:
        t: time [s] from the start of the step.
        dV: mechanical energy added [J] (V after minus V before).
        dq_jump: the velocity jump [rad/s] (5-vector; only q3, q4 change).
        kind: ``"start"`` (from rest) or ``"impasse"`` (mid-step singular point).
        monitor_before: swing-leg singularity measure just before the jump.
        monitor_after: the same just after.
    """

    t: float
    dV: float
    dq_jump: tuple[float, ...]
    kind: str
    monitor_before: float
    monitor_after: float

    def as_dict(self) -> dict[str, Any]:
        return {"t": self.t, "dV": self.dV, "dq_jump": list(self.dq_jump), "kind": self.kind,
                "monitor_before": self.monitor_before, "monitor_after": self.monitor_after}


@dataclass(frozen=True)
class HeelStrike:
    """The state at heel strike and what the impact does to it.

    Attributes:
        t: heel-strike time [s].
        q, dq_minus: posture [rad] and velocities [rad/s] just before impact.
        dq_plus: velocities just after impact, before relabelling [rad/s].
        q_next, dq_next: initial state of the next step (after impact and relabel).
        impulse: impulse at the new stance foot (F_x, F_y) [N s].
        old_stance_foot_vy: vertical velocity of the old stance foot after impact [m/s].
        physical: whether the impact can happen (F_y > 0 and the old foot lifts off).
        reason: why not, if it cannot.
    """

    t: float
    q: np.ndarray
    dq_minus: np.ndarray
    dq_plus: np.ndarray
    q_next: np.ndarray
    dq_next: np.ndarray
    impulse: np.ndarray
    old_stance_foot_vy: float
    physical: bool
    reason: str


@dataclass(frozen=True)
class Gait:
    """One step of walking in relative angles (thesis ch. 2 convention).

    Attributes:
        t: sample times [s], shape (n,), non-decreasing (an injection repeats its time).
        q, dq, ddq, tau: angles [rad], rates [rad/s], accelerations [rad/s^2] and the
            generalised forces [N m] that realise them (inverse dynamics), shape (n, 5).
        K, P, V: kinetic, potential and total mechanical energy [J], shape (n,).
        foot: swing-foot position (x_e, y_e) [m], shape (n, 2).
        injections: energy injections, in time order.
        heel_strike: heel-strike state, or None if the step did not end on the ground.
        status: ``"heel_strike"`` when the step completed, else a short failure code.
        reason: a human-readable sentence on how the step ended.
        source: ``"dae"`` (constraint-function design) or ``"nlp"`` (periodic-gait NLP).
        residual_max: largest absolute constraint residual along the gait.
        info: further solver figures (wall time, counts, problem echo).
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    tau: np.ndarray
    K: np.ndarray
    P: np.ndarray
    V: np.ndarray
    foot: np.ndarray
    injections: tuple[Injection, ...] = ()
    heel_strike: HeelStrike | None = None
    status: str = "heel_strike"
    reason: str = ""
    source: str = "dae"
    residual_max: float = 0.0
    info: dict = field(default_factory=dict)

    # ------------------------------------------------------------- checks
    @property
    def completed(self) -> bool:
        """True if the step ended with a heel strike."""
        return self.heel_strike is not None

    @property
    def step_period(self) -> float:
        """Duration of the step [s]."""
        return float(self.t[-1] - self.t[0])

    @property
    def q_start(self) -> np.ndarray:
        return self.q[0]

    @property
    def q_end(self) -> np.ndarray:
        return self.q[-1]

    def q_end_relabelled(self, relabel_matrix: np.ndarray) -> np.ndarray:
        """Posture at the end of the step seen with the legs swapped (eq. 2.47)."""
        return relabel_matrix @ self.q[-1]

    def repeatability_error(self, relabel_matrix: np.ndarray) -> float:
        """2-norm of relabel(q(T)) - q(0) [rad]."""
        return float(np.linalg.norm(self.q_end_relabelled(relabel_matrix) - self.q[0]))

    def velocity_repeatability_error(self) -> float | None:
        """2-norm of (impact + relabel of dq(T)) - dq(0) [rad/s], if the step completed."""
        if self.heel_strike is None:
            return None
        return float(np.linalg.norm(self.heel_strike.dq_next - self.dq[0]))

    @property
    def swing_knee_min(self) -> float:
        """Smallest swing-knee angle q4 [rad]; q4 < 0 is hyperextension."""
        return float(self.q[:, 4].min())

    @property
    def stance_knee_min(self) -> float:
        return float(self.q[:, 1].min())

    @property
    def foot_clearance_max(self) -> float:
        """Largest swing-foot height [m]."""
        return float(self.foot[:, 1].max())

    @property
    def step_length(self) -> float:
        """Swing-foot x at the end of the step [m]."""
        return float(self.foot[-1, 0])

    @property
    def energy_input(self) -> float:
        """Total energy injected [J] (sum of the injections)."""
        return float(sum(inj.dV for inj in self.injections))

    # ------------------------------------------------------------- sampling
    def sample(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, dq, ddq) at time(s) ``t``, linearly interpolated and right-continuous at
        injections (the post-jump value); clipped to the step."""
        t = np.asarray(t, float)
        tt, idx = self.unique_grid()
        out = []
        for arr in (self.q, self.dq, self.ddq):
            a = arr[idx]
            out.append(np.stack([np.interp(t, tt, a[:, j]) for j in range(a.shape[1])],
                                axis=-1))
        return out[0], out[1], out[2]

    def unique_grid(self) -> tuple[np.ndarray, np.ndarray]:
        """(times, sample indices) with each repeated time (an injection) kept once, as the
        state after the jump."""
        t = self.t
        keep = np.r_[t[1:] > t[:-1], True]
        return t[keep], np.nonzero(keep)[0]
