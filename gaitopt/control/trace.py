"""The samples of a closed-loop run as it is walked: blocks of samples (one per chunk of
control periods or per event) appended, then joined once into arrays."""
from __future__ import annotations

import numpy as np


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
