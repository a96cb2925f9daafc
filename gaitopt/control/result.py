"""What a closed-loop run returns (:class:`SimResult`), for any robot of n coordinates."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gaitopt.control.events import Contact
from gaitopt.control.spec import Uncertainty
from gaitopt.control.stairs import Stairs


@dataclass(frozen=True)
class SimResult:
    """A closed-loop run.

    Attributes:
        t: sample times [s] (start of every control period, plus each touchdown), (n,).
        q, dq, tau, q_d: (samples, n) for a robot of n coordinates (the five-link robot:
            5); error: Σ|e_j| of eq. (5.1) [rad], (samples,).
        t_ref: the reference's clock at each sample [s].
        step_start: sample index where each step starts; step_times: heel-strike times.
        heel_strike_states: pre-impact (q, dq) of every heel strike, (k, 2n).
        heel_strikes: every accepted heel strike (:class:`~gaitopt.control.events.Contact`).
        contact: the touchdown that ended the run as a scuff, if it did.
        steps_completed, fell, fall_reason: outcome.
        metrics: the summary numbers (see :func:`metrics`).
        controller, uncertainty: what was simulated.
        eta: the SMC switching gains used [N m] (None for CTC).
        wall_time_s: wall time of the loop itself [s].
        stairs: the stairs walked (:class:`~gaitopt.control.stairs.Stairs`), or None;
        phase_events: (t, the phase it ended) of every event inside a step (a knee
            strike ends the ``knee free`` phase), in time order.
        stance_positions: the stance foot's x along the ground at the start of each step
            and after the last heel strike [m].
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    q_d: np.ndarray
    error: np.ndarray
    t_ref: np.ndarray
    step_start: np.ndarray
    step_times: np.ndarray
    heel_strike_states: np.ndarray
    steps_completed: int
    fell: bool
    fall_reason: str
    controller: str
    uncertainty: Uncertainty
    eta: np.ndarray | None
    wall_time_s: float
    compiled: bool
    heel_strikes: tuple = ()
    contact: Contact | None = None
    metrics: dict = field(default_factory=dict)
    stairs: Stairs | None = None
    stance_positions: np.ndarray = field(default_factory=lambda: np.zeros(1))
    phase_events: tuple = ()
