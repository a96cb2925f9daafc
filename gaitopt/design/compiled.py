"""The Functions a gait design evaluates on its hot path (thesis ch. 3's DAE and what is
watched along it), built once per robot and approach with the targets and gains (Vp, σ,
α, β, λ) as inputs, compiled to C together and cached: one library serves every design
of a robot.

* ``dae``: the constraint-function DAE of the deviation y(s) (see
  :class:`~gaitopt.design.dae.GaitDesigner`), with its Jacobian (IDAS loads it as
  ``jac_gait_dae``);
* ``events(x) -> (x_e, y_e, q4, m, hip height)``: swing-foot position, swing knee, the
  swing-leg singularity measure m (the sine of the angle between the S4 and S5 rows of
  ∂r/∂ddq restricted to (ddq3, ddq4), eq. 3.16), and the hip height;
* ``ddq(x, design) -> ddq``: the consistent accelerations, the solution of the linear
  stabilised rows r(q, dq, ddq) = 0;
* ``monitor(q, dq) -> m``, ``energy(q, dq) -> V``, ``direction(q) -> δ`` (the injection
  direction), ``mass(q) -> D``.

Without a compiler they are the in-process Functions (the same arithmetic, slower).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from gaitopt.core import codegen
from gaitopt.design.constraint_functions import GaitConstraints, constraint_expressions


@dataclass(frozen=True)
class DesignFunctions:
    """The hot-path Functions of a design (see the module docstring) and the design's
    values of the targets and gains, in the order the Functions take them."""

    dae: ca.Function
    events: ca.Function
    ddq: ca.Function
    monitor: ca.Function
    energy: ca.Function
    direction: ca.Function
    mass: ca.Function
    values: np.ndarray


def _symbolic(gc: GaitConstraints) -> list[ca.Function]:
    """dae, its Jacobian, events, ddq with the targets and gains symbolic (m, from the
    rows' ddq coefficients, does not depend on them)."""
    model, approach = gc.model, gc.design.approach
    y, z = ca.SX.sym("y", 10), ca.SX.sym("z", 5)
    s, h = ca.SX.sym("s"), ca.SX.sym("h")
    x0, f0 = ca.SX.sym("x0", 10), ca.SX.sym("f0", 10)
    g = ca.SX.sym("design", 5)                       # Vp, sigma, alpha, beta, lambda
    q, dq, ddq = ca.SX.sym("q", 5), ca.SX.sym("dq", 5), ca.SX.sym("ddq", 5)
    r_q = constraint_expressions(model, q, dq, ddq, g[0], g[1], g[2], g[3], g[4], approach)[-1]
    residual = ca.Function("r", [q, dq, ddq, g], [r_q])
    x = x0 + s * h * f0 + y
    empty = ca.SX(0, 1)
    dae = ca.Function(f"gait_dae_{approach}", [s, y, z, ca.vertcat(h, x0, f0, g),
                                               ca.SX.sym("u", 0)],
                      [h * (ca.vertcat(x[5:], z) - f0), residual(x[:5], x[5:], z, g),
                       empty, empty],
                      ["t", "x", "z", "p", "u"], ["ode", "alg", "quad", "zero"])
    xs = ca.SX.sym("x", 10)
    A = ca.jacobian(r_q, ddq)                        # r is linear in ddq
    b = -ca.substitute(r_q, ddq, ca.SX.zeros(5))
    A, b = (ca.substitute(e, ca.vertcat(q, dq), xs) for e in (A, b))
    events = ca.Function("gait_events", [xs],
                         [ca.vertcat(model.swing_foot(xs[:5]), xs[4],
                                     gc.swing_monitor(xs[:5], xs[5:]),
                                     model.joint_positions(xs[:5])[1, 2])], ["x"], ["e"])
    ddq_fn = ca.Function("gait_consistent_ddq", [xs, g], [ca.solve(A, b)], ["x", "design"],
                         ["ddq"])
    return [dae, dae.jacobian(), events, ddq_fn]


def design_functions(gc: GaitConstraints) -> DesignFunctions:
    """The hot-path Functions of the design of ``gc`` (compiled and cached when a compiler
    is found)."""
    model, design = gc.model, gc.design
    functions = _symbolic(gc) + [
        gc.swing_monitor, model.energy, gc.injection_direction, model.mass_matrix]
    if codegen.find_compiler() is not None:
        built = codegen.compile_functions(functions, "gait_design", flags=("-O1",))
        functions = [built[f.name()] for f in functions]
    dae, _, events, ddq, monitor, energy, direction, mass = functions
    values = np.array([design.speed, design.knee_bias, design.alpha, design.beta, design.lam])
    return DesignFunctions(dae, events, ddq, monitor, energy, direction, mass, values)
