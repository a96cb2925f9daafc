"""The five gait constraint functions of thesis §3.2.1 and Hurmuzlu's stabilisation (3.6).

    S1 = q0 - q1 - q2                       erect torso, θ3 = 0              (3.1)
    S2 = dx_c3/dt - Vp                      torso-COM progression speed      (3.2)
    S3 = q1 - σ                             stance-knee bias                  (3.3)
    S4 = 2 x_c3 - x_T                       swing foot twice as far as torso  (3.4)
    S5 = dV/dt                              constant mechanical energy        (3.5)

All time derivatives come from AD (not from Appendices IV-V, which have typos).
The stabilised residual, linear in ddq, is

    r1 = S1'' + α S1' + β S1,   r2 = S2' - λ S2,   r3 = S3'' + α S3' + β S3,
    r4 = S4'' + α S4' + β S4   (approach "stabilised", eq. 3.16)
         or S4''               (approach "second_derivative"),
    r5 = dV/dt.

**Sign of λ.** The thesis prints C3 = diag(β, λ, β) with λ = -5.99, which read
literally gives S2' - 5.99 S2 = 0 and an S2 that grows.  Its own formula for λ,
λ = -α/2 ± sqrt(β²/4 - αβ), is an *eigenvalue*, negative for a decaying mode.
gaitopt therefore takes λ as the eigenvalue of the S2 row, S2(t) = S2(0) e^{λt},
so λ = -5.99 makes the torso speed approach Vp (S2 → 0); λ must be < 0.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from gaitopt.core.errors import SpecError
from gaitopt.model.biped import BipedModel

APPROACHES = ("stabilised", "second_derivative")


@dataclass(frozen=True)
class GaitDesign:
    """Targets and stabilisation gains of the constraint-function gait design (ch. 3).

    Attributes:
        speed: progression speed Vp of the torso COM [m/s], > 0.
        knee_bias: stance-knee bias σ [rad].
        alpha: α of the second-order stabilisation, S'' + α S' + β S = 0 [1/s], > 0.
        beta: β [1/s^2], > 0.
        lam: eigenvalue λ of the first-order S2 row, S2' = λ S2 [1/s], < 0.
        approach: "stabilised" (eq. 3.16, the thesis's choice) or "second_derivative" (S4'' = 0).
    """

    speed: float
    knee_bias: float = 0.1
    alpha: float = 13.0
    beta: float = 52.02
    lam: float = -5.99
    approach: str = "stabilised"

    def __post_init__(self) -> None:
        if not self.speed > 0:
            raise SpecError(f"{self.speed} is not allowed; the progression speed must be > 0 m/s",
                            key="design.speed")
        if not self.alpha > 0:
            raise SpecError(f"{self.alpha} is not allowed; must be > 0", key="design.alpha")
        if not self.beta > 0:
            raise SpecError(f"{self.beta} is not allowed; must be > 0", key="design.beta")
        if not self.lam < 0:
            raise SpecError(f"{self.lam} is not allowed; λ is the eigenvalue of the S2 row "
                            "(S2' = λ S2) and must be < 0 for S2 -> 0 (the thesis uses -5.99)",
                            key="design.lambda")
        if self.approach not in APPROACHES:
            raise SpecError(f"unknown approach '{self.approach}'; expected one of "
                            f"{', '.join(APPROACHES)}", key="design.approach")


def constraint_expressions(model: BipedModel, q, dq, ddq, speed, knee_bias, alpha, beta, lam,
                           approach: str = "stabilised"):
    """S1..S4 (eqs. 3.1-3.4), their rates S1'..S4', S5 (3.5) and the stabilised residual r
    (3.6, 3.16) as expressions in q, dq, ddq; the targets and gains may be numbers or
    symbols (the compiled design DAE takes them at run time).  Returns
    ``(S1, S2, S3, S4, dS, S5, r)``."""
    x_c3 = model.torso_com(q)[0]
    x_T = model.swing_foot(q)[0]
    S1 = q[0] - q[1] - q[2]
    S2 = ca.jtimes(x_c3, q, dq) - speed
    S3 = q[1] - knee_bias
    S4 = 2 * x_c3 - x_T

    def d1(expr):      # time derivative of a function of q
        return ca.jtimes(expr, q, dq)

    def d2(expr):      # second time derivative of a function of q
        first = d1(expr)
        return ca.jtimes(first, q, dq) + ca.jtimes(first, dq, ddq)

    dS2 = ca.jtimes(S2, q, dq) + ca.jtimes(S2, dq, ddq)
    V = model.energy(q, dq)
    S5 = ca.jtimes(V, q, dq) + ca.jtimes(V, dq, ddq)
    r = ca.vertcat(
        d2(S1) + alpha * d1(S1) + beta * S1,
        dS2 - lam * S2,
        d2(S3) + alpha * d1(S3) + beta * S3,
        d2(S4) + alpha * d1(S4) + beta * S4 if approach == "stabilised" else d2(S4),
        S5,
    )
    return S1, S2, S3, S4, ca.vertcat(d1(S1), dS2, d1(S3), d1(S4)), S5, r


class GaitConstraints:
    """Named Functions of S1..S5, their AD time derivatives and the stabilised residual.

    Attributes (casadi.Functions):
        ``constraints(q, dq) -> S`` (S1..S4; S2 is velocity-level),
        ``constraint_rates(q, dq, ddq) -> dS`` (S1'..S4'),
        ``energy_rate(q, dq, ddq) -> S5``,
        ``residual(q, dq, ddq) -> r`` (the five stabilised rows, linear in ddq),
        ``linear_system(q, dq) -> (A, b)`` with residual = A ddq - b,
        ``swing_monitor(q, dq) -> m``: sine of the angle between the two swing-leg rows of A
        restricted to (ddq3, ddq4); m = 0 is an impasse (the DAE has no solution there),
        ``injection_direction(q) -> delta``: the unit swing-leg velocity direction that
        leaves S1'..S4' unchanged (used for energy injections).
    """

    def __init__(self, model: BipedModel, design: GaitDesign):
        self.model = model
        self.design = design
        q = ca.SX.sym("q", 5)
        dq = ca.SX.sym("dq", 5)
        ddq = ca.SX.sym("ddq", 5)
        S1, S2, S3, S4, dS, S5, r = constraint_expressions(
            model, q, dq, ddq, design.speed, design.knee_bias, design.alpha, design.beta,
            design.lam, design.approach)
        A = ca.jacobian(r, ddq)
        rhs = -ca.substitute(r, ddq, ca.SX.zeros(5))

        self.constraints = ca.Function("constraints", [q, dq], [ca.vertcat(S1, S2, S3, S4)],
                                       ["q", "dq"], ["S"])
        self.constraint_rates = ca.Function("constraint_rates", [q, dq, ddq], [dS],
                                            ["q", "dq", "ddq"], ["dS"])
        self.energy_rate = ca.Function("energy_rate", [q, dq, ddq], [S5], ["q", "dq", "ddq"],
                                       ["S5"])
        self.residual = ca.Function("gait_residual", [q, dq, ddq], [r], ["q", "dq", "ddq"], ["r"])
        self.linear_system = ca.Function("gait_linear_system", [q, dq], [A, rhs], ["q", "dq"],
                                         ["A", "b"])
        row4, row5 = A[3, 3:5], A[4, 3:5]
        det = row4[0] * row5[1] - row4[1] * row5[0]
        monitor = det / (ca.norm_2(row4) * ca.norm_2(row5) + 1e-300)
        self.swing_monitor = ca.Function("swing_monitor", [q, dq], [monitor], ["q", "dq"], ["m"])
        # Jump along n ⟂ dS4/d(q3, q4): S1'..S4' do not depend on dq3, dq4 except through S4'.
        g4 = ca.jacobian(S4, q)[3:5]
        n = ca.vertcat(-g4[1], g4[0]) / ca.norm_2(g4)
        self.injection_direction = ca.Function(
            "injection_direction", [q], [ca.vertcat(ca.SX.zeros(3), n)], ["q"], ["delta"])
