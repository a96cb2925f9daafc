"""The compiled Functions of one closed loop, built once: for every phase of the robot's
step (:mod:`gaitopt.model.phases`) its control period and chunk of periods, the reset of a
phase a guard ends (the knee strike), and the heel strike's touchdown and a push.

A robot with one phase (every joint free) has the Functions the loop always had, under
the same names; a robot with knee locks has one period and one chunk per phase, named
``..._0``, ``..._1``.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from gaitopt.control.period import build_chunk, build_period, build_push, build_touchdown
from gaitopt.core import codegen
from gaitopt.model.phases import Phase, step_phases
from gaitopt.model.robot import Robot


@dataclass(frozen=True)
class LoopFunctions:
    """Attributes:
        phases: the robot's phases of a step.
        periods, chunks: per phase, the control period and the chunk as calls of NumPy
            arrays (compiled when ``compiled``).
        resets: per phase, ``reset(x_minus) -> (x_plus, closing_rate)`` (the knee strike and
            the guard's rate just before it, < 0 when the knee closes onto its stop), or
            None for the phase the heel strike ends.
        touchdown, push: the heel strike's touchdown and a push (calls).
        symbolic: the uncompiled ``periods`` (a list, a Function per phase),
            ``touchdown`` and ``resets``, for the step map's sensitivities.
        compiled: whether the calls run generated C.
    """

    phases: tuple[Phase, ...]
    periods: tuple
    chunks: tuple
    resets: tuple
    touchdown: codegen.BufferedCall
    push: codegen.BufferedCall
    symbolic: dict
    compiled: bool
    period_functions: tuple
    chunk_functions: tuple


def reset_function(model: Robot, phase: Phase, name: str) -> ca.Function:
    """``reset(x_minus) -> (x_plus, closing_rate)`` of a phase its guard ends: the plastic
    impact into the next phase's locks, and d(guard)/dt just before it."""
    n = model.n
    x, q = ca.MX.sym("x_minus", 2 * n), ca.SX.sym("q", n)
    gradient = ca.Function("guard_gradient", [q], [ca.jacobian(phase.guard(q), q)])
    q_plus, dq_plus = phase.reset(x[:n], x[n:])
    rate = ca.mtimes(gradient(x[:n]), x[n:])
    return ca.Function(name, [x], [ca.vertcat(q_plus, dq_plus), rate], ["x_minus"],
                       ["x_plus", "closing_rate"])


def build_loop_functions(model: Robot, kind: str, law: ca.Function, reference: ca.Function,
                         control_period: float, settings, study: bool) -> LoopFunctions:
    """Build (and, with ``settings.compile`` and a compiler, compile into one library)
    every Function of the loop."""
    s = settings
    phases = step_phases(model)
    several = len(phases) > 1
    periods = [build_period(model, kind, law, reference, s.substeps, s.hold, phase,
                            suffix=f"_{i}" if several else "")
               for i, phase in enumerate(phases)]
    chunks = [build_chunk(p, control_period, s.chunk) for p in periods]
    resets = [None if ph.guard is None else reset_function(model, ph, f"phase_reset_{i}")
              for i, ph in enumerate(phases)]
    touchdown = build_touchdown(model, reference, phases[-1].impact)
    push = build_push(model)
    symbolic = {"periods": list(periods), "period": periods[0], "touchdown": touchdown,
                "resets": list(resets)}
    fns = [*periods, *chunks, touchdown, push, *[r for r in resets if r is not None]]
    compiled = False
    if s.compile and codegen.find_compiler() is not None:
        lib = codegen.compile_functions(fns, "closed_loop_study" if study else "closed_loop")
        fns = [lib[f.name()] for f in fns]
        compiled = fns[0].class_name() == "External"
    k = len(phases)
    period_fns, chunk_fns = fns[:k], fns[k:2 * k]
    touch_fn, push_fn, reset_fns = fns[2 * k], fns[2 * k + 1], iter(fns[2 * k + 2:])
    calls = [None if r is None else codegen.BufferedCall(next(reset_fns)) for r in resets]
    return LoopFunctions(
        phases=phases, periods=tuple(codegen.BufferedCall(f) for f in period_fns),
        chunks=tuple(codegen.BufferedCall(f) for f in chunk_fns), resets=tuple(calls),
        touchdown=codegen.BufferedCall(touch_fn), push=codegen.BufferedCall(push_fn),
        symbolic=symbolic, compiled=compiled, period_functions=tuple(period_fns),
        chunk_functions=tuple(chunk_fns))
