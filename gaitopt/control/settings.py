"""The settings of a closed-loop run (:class:`SimulationSettings`), checked on creation."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gaitopt.core.errors import SpecError


#: How the closed loop treats the swing foot below the ground (``SimulationSettings.swing_foot``).
SWING_FOOT_CONVENTIONS = ("auto", "clears", "passes_through")


@dataclass(frozen=True)
class SimulationSettings:
    """Attributes:
        steps: number of steps to walk.
        substeps: RK4 steps per control period.
        hold: torques held over the control period (else recomputed at each RK4 stage).
        exclude_after_switch: tracking-error window excluded after each heel strike [s].
        min_step_length_fraction: a touchdown closer to the stance foot than this fraction
            of the reference's step length is a scuff, not a heel strike.
        friction: friction coefficient μ of the ground: for the impact's admissibility and
            for the stance foot's contact force at every RK4 step.
        stance_foot: ``"unilateral"`` (a normal force reaching zero is a ``lift``, a force
            outside the friction cone a ``slip``: both falls) or ``"pinned"`` (the thesis's
            assumption: the foot never leaves nor slides; lifts and slips are recorded
            only, in the metrics' ``stance_contact``).
        min_hip_height: fall below this hip height [m].
        max_torso_tilt: fall beyond this |θ3| [rad].
        compile: generate and compile C for the control period.
        chunk: control periods per call of generated C (1: one call per period).
        swing_foot: ``"clears"`` (every touch of the ground by the swing foot is a contact:
            a heel strike or a scuff), ``"passes_through"`` (the passive-walking
            literature's convention for legs without knees, which cannot lift the foot:
            the swing foot may pass through the ground while the legs pass each other; a
            contact is the foot coming down onto the ground from above at least
            ``min_step_length_fraction`` of the step ahead), or ``"auto"`` (passes through
            for a robot without knees, clears otherwise).
    """

    steps: int = 10
    substeps: int = 2
    hold: bool = True
    exclude_after_switch: float = 0.03
    min_step_length_fraction: float = 0.5
    friction: float = 0.8
    stance_foot: str = "unilateral"
    min_hip_height: float = 0.35
    max_torso_tilt: float = 1.0
    compile: bool = True
    chunk: int = 64
    swing_foot: str = "auto"

    def __post_init__(self) -> None:
        if self.stance_foot not in ("unilateral", "pinned"):
            raise SpecError(f"unknown stance foot '{self.stance_foot}'; expected unilateral "
                            "or pinned", key="stance_foot")
        if self.swing_foot not in SWING_FOOT_CONVENTIONS:
            raise SpecError(f"unknown swing-foot convention '{self.swing_foot}'; expected "
                            f"{', '.join(SWING_FOOT_CONVENTIONS)}", key="swing_foot")
        if not (isinstance(self.chunk, int) and 1 <= self.chunk <= 4096):
            raise SpecError(f"{self.chunk} is not allowed; expected 1 to 4096", key="chunk")
        if not (isinstance(self.substeps, int) and 1 <= self.substeps <= 64):
            raise SpecError(f"{self.substeps} is not allowed; expected 1 to 64", key="substeps")
        if not 0 <= self.min_step_length_fraction <= 1:
            raise SpecError("must be in [0, 1]", key="min_step_length_fraction")
        if not (np.isfinite(self.friction) and self.friction > 0):
            raise SpecError(f"{self.friction} is not allowed; expected a friction coefficient "
                            "> 0", key="friction")


def passes_through(settings: SimulationSettings, robot) -> bool:
    """Whether the swing foot of ``robot`` may pass through the ground mid-step under
    ``settings`` (``auto``: when its legs have no knee, ``robot.knee_matrix`` empty)."""
    if settings.swing_foot == "auto":
        return np.asarray(robot.knee_matrix).shape[0] == 0
    return settings.swing_foot == "passes_through"
