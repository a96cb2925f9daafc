"""Stairs under a walking closed loop: where the treads are, and how high the ground is
under the swing foot, relative to the stance foot.

The closed loop's state is relative to the stance foot, so the stairs, which stay put in
the world, move relative to it from step to step: they enter as the stance foot's position
along the ground, ``stance_x``, advanced by each step's actual landing point.  A gait
designed for stairs (``[terrain] step_height``, :func:`gaitopt.nlp.constraints.stair_edges`)
has one tread per step, its edges halfway between the feet; so the walk starts with the
stance foot in the middle of stair 0, edges at ±L/2 (L the gait's step length), and stair
j is j·h above stair 0.  A heel strike can land on any stair, and the ground the swing
foot meets is the tread under it: a foot that reaches a riser below the next tread's
height has hit the stair's front (a fall, not a heel strike).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Stairs:
    """A flight of equal stairs.

    Attributes:
        height: each stair's rise over the last [m] (negative: down).
        tread: each stair's length along the ground [m].
        first_edge: the world x of the edge between stair 0 (the first stance foot's)
            and stair 1 [m].
    """

    height: float
    tread: float
    first_edge: float

    @classmethod
    def for_gait(cls, gait) -> "Stairs | None":
        """The stairs a gait was designed for (its ``step_height``), or None."""
        h = float(gait.info.get("step_height", 0.0))
        if not h:
            return None
        return cls(height=h, tread=float(gait.step_length),
                   first_edge=0.5 * float(gait.step_length))

    def stair(self, x) -> np.ndarray:
        """The stair index under world position(s) ``x``."""
        return np.floor((np.asarray(x, float) - self.first_edge) / self.tread).astype(int) + 1

    def ground(self, stance_x: float, foot_x) -> np.ndarray:
        """The ground's height under the swing foot at ``foot_x`` (relative to the stance
        foot) above the stance foot's tread [m]."""
        return (self.stair(stance_x + np.asarray(foot_x, float)) - self.stair(stance_x)) \
            * self.height

    def edges_near(self, stance_x: float) -> tuple[float, float]:
        """The edges behind and ahead of the stance foot, relative to it [m]."""
        k = int(self.stair(stance_x))
        behind = self.first_edge + (k - 1) * self.tread - stance_x
        return float(behind), float(behind + self.tread)

    def as_dict(self) -> dict:
        return {"height": self.height, "tread": self.tread, "first_edge": self.first_edge}
