"""Tracking control and the hybrid closed loop (thesis ch. 4, §5.3).

Lives here: controller files and uncertainty cases (:mod:`.spec`), the control laws —
computed torque (4.4)-(4.9) and sliding mode (4.12)-(4.17), gains as a runtime input,
HZD input-output linearisation and zero torque — and the reference as CasADi Functions
(:mod:`.laws`), sliding mode designed from its
bound and the sampling condition (:mod:`.smc_design`), the compiled control period, a
chunk of periods and the touchdown (:mod:`.period`), those of every phase of a step in
one library (:mod:`.loop_functions`), falls, contacts and which contacts
are heel strikes, and the stance foot's lifts and slips (:mod:`.events`), its contact
over a run (:mod:`.stance`), the run's settings (:mod:`.settings`), the tracking metrics
of eq. (5.1) over completed steps (:mod:`.metrics`), the multi-step run that ties them
together (:mod:`.closed_loop`; where it is and its samples: :mod:`.trace`), what it
returns (:mod:`.result`) and
an adaptive-step reference for its integrator (:mod:`.adaptive`).  Over a cycle of
domains (running, double support): a domain's reference (:mod:`.cycle_reference`), its
dynamics for generated C (:mod:`.domain_dynamics`), its law (:mod:`.domain_law`), period
and chunk (:mod:`.domain_period`), its guards and resets (:mod:`.cycle_events`) and the
loop (:mod:`.cycle_loop`).

May import: ``gaitopt.core``, ``gaitopt.model``.
"""
from gaitopt.control.closed_loop import ClosedLoop, SimulationSettings
from gaitopt.control.result import SimResult
from gaitopt.control.laws import control_law, gain_vector, parametric_law, reference_function
from gaitopt.control.smc_design import resolve_eta, sampling_margin
from gaitopt.control.spec import ControllerSpec, Uncertainty, load_controller, parse_controller

__all__ = ["ClosedLoop", "SimResult", "SimulationSettings", "ControllerSpec", "Uncertainty",
           "control_law", "load_controller", "parse_controller", "reference_function",
           "resolve_eta", "gain_vector", "parametric_law", "sampling_margin"]
