"""The settings of a gait design: how energy is put in (the injection policy) and how the
DAE is integrated (IDAS tolerances, output step, event tolerances, stops); read from the
``[injection]`` and ``[integrator]`` tables of a design problem file (thesis ch. 3, 5.2)."""
from __future__ import annotations

from dataclasses import dataclass

from gaitopt.core.errors import SpecError

POLICIES = ("fewest", "restore_monitor", "fixed_energy", "none")


@dataclass(frozen=True)
class InjectionPolicy:
    """How energy is put in at the start of the step and at impasse points.

    Attributes:
        policy: ``restore_monitor`` | ``fixed_energy`` | ``none``.
        start_energy: energy given to the swing leg at the start from rest [J], > 0.
        monitor_threshold: |m| below which an impasse is declared, in (0, 1).
        monitor_target: |m| after a ``restore_monitor`` jump, in (threshold, 1).
        energy: energy of each ``fixed_energy`` jump [J], > 0.
        max_injections: stop after this many mid-step injections.
        lookahead_max_energy: ``fewest``: the largest single mid-step injection tried [J].
        lookahead_count: ``fewest``: energies shot per impasse (>= 2).
        lookahead_max_shots: ``fewest``: the look-ahead gives up (the step fails, saying
            so) after this many shots; of the designs the four thesis start-energy searches
            try, those that complete need at most 247, a start energy that cannot complete
            would otherwise search on for a thousand or more.
        lookahead_horizon: ``fewest``: rule 3 looks for the next impasse this long after
            the injection [s], > 0; a shot that has none by then is not admissible (in the
            104 designs of the four thesis cases and their searches the longest arc to an
            impasse is 0.12 s, the shortest that flings the foot up 0.32 s).
    """

    policy: str = "restore_monitor"
    start_energy: float = 8.0
    monitor_threshold: float = 0.1
    monitor_target: float = 0.15
    energy: float = 1.0
    max_injections: int = 200
    lookahead_max_energy: float = 20.0
    lookahead_count: int = 12
    lookahead_max_shots: int = 300
    lookahead_horizon: float = 0.15

    def __post_init__(self) -> None:
        if self.policy not in POLICIES:
            raise SpecError(f"unknown policy '{self.policy}'; expected one of "
                            f"{', '.join(POLICIES)}", key="injection.policy")
        if not self.start_energy > 0:
            raise SpecError(f"{self.start_energy} J is not allowed; must be > 0 (the DAE is "
                            "singular at rest)", key="injection.start_energy")
        if not 0 < self.monitor_threshold < 1:
            raise SpecError("must lie in (0, 1)", key="injection.monitor_threshold")
        if not self.monitor_threshold < self.monitor_target < 1:
            raise SpecError("must lie in (monitor_threshold, 1)", key="injection.monitor_target")
        if not self.energy > 0:
            raise SpecError(f"{self.energy} J is not allowed; must be > 0", key="injection.energy")
        if not self.lookahead_max_energy > 0:
            raise SpecError(f"{self.lookahead_max_energy} J is not allowed; must be > 0",
                            key="injection.lookahead_max_energy")
        if not (isinstance(self.lookahead_count, int) and self.lookahead_count >= 2):
            raise SpecError("must be a whole number >= 2", key="injection.lookahead_count")
        if not self.lookahead_horizon > 0:
            raise SpecError(f"{self.lookahead_horizon} s is not allowed; must be > 0",
                            key="injection.lookahead_horizon")
        if not (isinstance(self.lookahead_max_shots, int) and self.lookahead_max_shots >= 1):
            raise SpecError("must be a whole number >= 1", key="injection.lookahead_max_shots")
        if not (isinstance(self.max_injections, int) and self.max_injections >= 0):
            raise SpecError("must be a whole number >= 0", key="injection.max_injections")


@dataclass(frozen=True)
class IntegratorSettings:
    """IDAS settings and stopping limits.

    Attributes:
        abstol, reltol: IDAS tolerances (> 0).
        output_step: the longest interval between samples [s], > 0 (events are checked
            8 times per interval).
        max_time: stop without heel strike after this time [s], > output_step.
        event_tol: time tolerance of heel-strike and knee event location [s].
        impasse_tol: tolerance on the monitor at a located impasse (|m| - threshold).
        lift_height: the foot counts as lifted once this far above its start height [m].
        min_hip_height: stop ("collapse") when the hip drops below this height [m].
        max_foot_height: stop ("swing leg flung up") when the swing foot rises above [m].
        max_energy_input: stop when the injected energy exceeds this [J].
    """

    abstol: float = 1e-10
    reltol: float = 1e-10
    output_step: float = 0.002
    max_time: float = 1.5
    event_tol: float = 1e-10
    impasse_tol: float = 1e-3
    lift_height: float = 1e-4
    min_hip_height: float = 0.4
    max_foot_height: float = 0.3
    max_energy_input: float = 200.0

    def __post_init__(self) -> None:
        for k in ("abstol", "reltol", "output_step", "event_tol", "impasse_tol"):
            if not getattr(self, k) > 0:
                raise SpecError("must be > 0", key=f"integrator.{k}")
        if not self.max_time > self.output_step:
            raise SpecError("must be > output_step", key="integrator.max_time")
