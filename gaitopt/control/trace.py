"""A closed-loop run as it is walked: where it is (:class:`Walk`) and its samples
(:class:`Trace`: blocks of samples, one per chunk of control periods or per event,
appended, then joined once into arrays)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gaitopt.control.events import Contact
from gaitopt.control.spec import Push
from gaitopt.control.stance import StanceContactLog


class Trace:
    """The samples of a run, appended in blocks (one per chunk or event)."""

    def __init__(self):
        self.blocks: list[tuple] = []
        self.n = 0

    def add(self, t, x, tau, q_d, error, t_ref) -> None:
        """One block: t (k,), x (k, 2n), tau (k, n), q_d (k, n), error (k,), t_ref (k,), or
        a single sample of each (n coordinates)."""
        self.blocks.append((t, x, tau, q_d, error, t_ref))
        self.n += np.size(t)

    def arrays(self, n: int = 5) -> list[np.ndarray]:
        """The blocks joined: t, x (samples, 2n), tau, q_d (samples, n), error, t_ref."""
        widths = (1, 2 * n, n, n, 1, 1)
        cols = [[np.reshape(b[i], (-1, w)) for b in self.blocks] for i, w in enumerate(widths)]
        out = [np.concatenate(c) if c else np.zeros((0, w)) for c, w in zip(cols, widths)]
        return [a.ravel() if w == 1 else a for a, w in zip(out, widths)]


@dataclass
class Walk:
    """Where a run is (mutable, the run's own): the state, controller state, reference
    clock and time, the periods so far (``j``, the study noise's row), the phase of the
    step and its guard's last value, whether the swing foot has lifted, its last height
    above the ground, a pending push, and what has been recorded."""

    x: np.ndarray
    z: np.ndarray
    forces: StanceContactLog
    push: Push | None = None
    t_ref: float = 0.0
    t: float = 0.0
    j: int = 0
    phase: int = 0
    guard: float = 0.0
    lifted: bool = False
    gap: float = 0.0
    contact: Contact | None = None
    trace: Trace = field(default_factory=Trace)
    step_start: list = field(default_factory=lambda: [0])
    strikes: list = field(default_factory=list)
    stance_x: list = field(default_factory=lambda: [0.0])      # along the ground (stairs)
    phase_events: list = field(default_factory=list)
