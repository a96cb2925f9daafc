"""Virtual constraints with Bezier polynomials (hybrid zero dynamics; Westervelt, Grizzle,
Koditschek 2003; Westervelt et al., "Feedback Control of Dynamic Bipedal Robot
Locomotion", 2007, ch. 5-6).

The phase variable is the absolute angle, from the vertical, of the line from the stance
foot to the hip, θ(q) = atan2(x_hip, y_hip) (positive with the hip ahead of the foot; it
grows monotonically over a step).  With θ⁺, θ⁻ its values at the start and end of the
step, s = (θ - θ⁺) / (θ⁻ - θ⁺) runs over [0, 1], and the outputs are the four actuated
relative joint angles minus their Bezier polynomials of degree M:

    y = (q1, q2, q3, q4) - h_d(s),   h_d(s) = Σ_k α_k C(M, k) s^k (1 - s)^(M-k),

α a 4 x (M+1) matrix (rows q1..q4).  With τ0 = 0 (no ankle torque; B = [0; I4]):

    ẏ = L_f y = ∂y/∂q q̇,
    ÿ = L_f² y + L_g L_f y u,   L_g L_f y = ∂y/∂q D⁻¹ B (the decoupling matrix),

and the input-output linearising law (Westervelt et al. 2007, eq. 6.11 with PD v):

    u = (L_g L_f y)⁻¹ (v - L_f² y),   v = -K_P/ε² y - K_D/ε ẏ.

Every quantity is a named ``casadi.Function`` of (q, dq, alpha, theta_range) with
``theta_range = (θ⁺, θ⁻)``, so one compiled copy serves every gait of a model.
"""
from __future__ import annotations

from dataclasses import dataclass
from math import comb

import casadi as ca
import numpy as np

from gaitopt.model.biped import BipedModel

#: The input matrix of the underactuated robot: torques on q1..q4, none at the ankle q0.
B_ACTUATED = np.vstack([np.zeros((1, 4)), np.eye(4)])


def bezier(alpha, s):
    """h(s) = Σ_k α[:, k] C(M, k) s^k (1 - s)^(M-k) for a (rows x (M+1)) α (numeric or
    symbolic s)."""
    M = alpha.shape[1] - 1
    return sum(alpha[:, k] * comb(M, k) * s ** k * (1 - s) ** (M - k) for k in range(M + 1))


def phase_expression(model: BipedModel, q):
    """θ(q): the angle from the vertical of the line from the stance foot to the hip."""
    hip = model.joint_positions(q)[:, 2]
    return ca.atan2(hip[0], hip[1])


@dataclass(frozen=True)
class VirtualConstraints:
    """The named Functions of the virtual constraints of one model and Bezier degree.

    Attributes:
        degree: M.
        phase: ``phase(q) -> theta``.
        outputs: ``outputs(q, dq, alpha, theta_range) -> (y, dy, s, ds)``.
        lie: ``lie(q, dq, alpha, theta_range) -> (Lf2y, LgLfy)``.
        io_law: ``io_law(q, dq, alpha, theta_range, gains) -> tau`` (5, τ0 = 0), gains =
            (K_P, K_D, ε).
        zero_dynamics: ``zero_dynamics(q, dq, alpha, theta_range) -> (ddq, u)``: the
            acceleration that keeps ÿ = 0 with τ0 = 0 (the dynamics on the zero-dynamics
            manifold, and the torque that does it).
        output_acceleration: ``output_acceleration(q, dq, ddq, alpha, theta_range) -> ddy``.
    """

    degree: int
    phase: ca.Function
    outputs: ca.Function
    lie: ca.Function
    io_law: ca.Function
    zero_dynamics: ca.Function
    output_acceleration: ca.Function

    @property
    def n_alpha(self) -> int:
        return 4 * (self.degree + 1)


def virtual_constraints(model: BipedModel, degree: int = 5) -> VirtualConstraints:
    """Build the Functions (in well under a second)."""
    if not (isinstance(degree, int) and 2 <= degree <= 12):
        raise ValueError("the Bezier degree must be a whole number in 2..12")
    q, dq = ca.SX.sym("q", 5), ca.SX.sym("dq", 5)
    alpha = ca.SX.sym("alpha", 4, degree + 1)
    tr = ca.SX.sym("theta_range", 2)
    theta = phase_expression(model, q)
    s = (theta - tr[0]) / (tr[1] - tr[0])
    y = q[1:5] - bezier(alpha, s)
    Jy = ca.jacobian(y, q)
    dy = ca.mtimes(Jy, dq)
    ddq = ca.SX.sym("ddq", 5)
    ds = ca.mtimes(ca.jacobian(s, q), dq)
    D, H = model.mass_matrix(q), model.bias(q, dq) + model.gravity(q)
    B = ca.DM(B_ACTUATED)
    Dinv_B = ca.solve(D, B)
    drift = ca.solve(D, -H)                       # q̈ with u = 0
    d_Jy_dq = ca.jacobian(dy, q)                  # ∂(∂y/∂q q̇)/∂q
    Lf2y = ca.mtimes(d_Jy_dq, dq) + ca.mtimes(Jy, drift)
    LgLfy = ca.mtimes(Jy, Dinv_B)
    gains = ca.SX.sym("gains", 3)                 # K_P, K_D, ε
    v = -gains[0] / gains[2] ** 2 * y - gains[1] / gains[2] * dy
    u = ca.solve(LgLfy, v - Lf2y)
    tau = ca.vertcat(0, u)
    # zero dynamics: ÿ = 0  <=>  [D -B; Jy 0] [q̈; u] = [-H; -(∂(Jy q̇)/∂q) q̇]
    K = ca.blockcat([[D, -B], [Jy, ca.SX.zeros(4, 4)]])
    rhs = ca.vertcat(-H, -ca.mtimes(d_Jy_dq, dq))
    sol = ca.solve(K, rhs)
    names = ["q", "dq", "alpha", "theta_range"]
    ddy = ca.mtimes(d_Jy_dq, dq) + ca.mtimes(Jy, ddq)
    return VirtualConstraints(
        degree=degree,
        output_acceleration=ca.Function("hzd_output_acceleration", [q, dq, ddq, alpha, tr],
                                        [ddy], ["q", "dq", "ddq", "alpha", "theta_range"],
                                        ["ddy"]),
        phase=ca.Function("hzd_phase", [q], [theta], ["q"], ["theta"]),
        outputs=ca.Function("hzd_outputs", [q, dq, alpha, tr], [y, dy, s, ds], names,
                            ["y", "dy", "s", "ds"]),
        lie=ca.Function("hzd_lie", [q, dq, alpha, tr], [Lf2y, LgLfy], names,
                        ["Lf2y", "LgLfy"]),
        io_law=ca.Function("hzd_io", [q, dq, alpha, tr, gains], [tau], names + ["gains"],
                           ["tau"]),
        zero_dynamics=ca.Function("hzd_zero_dynamics", [q, dq, alpha, tr],
                                  [sol[:5], sol[5:]], names, ["ddq", "u"]))


def fit_bezier(s: np.ndarray, values: np.ndarray, degree: int) -> np.ndarray:
    """Least-squares Bezier coefficients (rows x (M+1)) of ``values`` (n x rows) sampled
    at ``s`` (n) in [0, 1] (an initial guess for the HZD NLP)."""
    s = np.asarray(s, float)
    basis = np.stack([comb(degree, k) * s ** k * (1 - s) ** (degree - k)
                      for k in range(degree + 1)], axis=1)
    coef, *_ = np.linalg.lstsq(basis, np.asarray(values, float), rcond=None)
    return coef.T


def decoupling_condition(vc: VirtualConstraints, q, dq, alpha, theta_range) -> float:
    """The 2-norm condition number of the decoupling matrix L_g L_f y at (q, dq)."""
    A = np.array(vc.lie(q, dq, alpha, theta_range)[1])
    return float(np.linalg.cond(A))
