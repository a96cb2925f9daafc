"""Virtual constraints with Bezier polynomials (hybrid zero dynamics; Westervelt, Grizzle,
Koditschek 2003; Westervelt et al., "Feedback Control of Dynamic Bipedal Robot
Locomotion", 2007, ch. 5-6).

For any robot with one unactuated coordinate, the stance ankle (RABBIT, the thesis robot
without ankle torque, the compass gait with a hip motor, the kneed walker with hip and knee
motors).  The phase variable is the absolute angle, from the vertical, of the line from the
stance foot to the hip, θ(q) = atan2(x_hip, y_hip) (positive with the hip ahead of the
foot; it grows monotonically over a step).  With θ⁺, θ⁻ its values at the start and end
of the step, s = (θ - θ⁺) / (θ⁻ - θ⁺) runs over [0, 1], and the outputs are the n − 1
actuated joints' angles φ (the five-link robot's relative angles q1..q4) minus their
Bezier polynomials of degree M:

    y = (φ_1, ..., φ_(n-1)) - h_d(s),   h_d(s) = Σ_k α_k C(M, k) s^k (1 - s)^(M-k),

α an (n − 1) x (M+1) matrix.  With no ankle torque (B = the joint map's columns of the
motors; the five-link robot's [0; I4]):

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

from gaitopt.model.robot import Robot

#: The five-link robot's input matrix without ankle torque: torques on q1..q4.
B_ACTUATED = np.vstack([np.zeros((1, 4)), np.eye(4)])


def bezier(alpha, s):
    """h(s) = Σ_k α[:, k] C(M, k) s^k (1 - s)^(M-k) for a (rows x (M+1)) α (numeric or
    symbolic s)."""
    M = alpha.shape[1] - 1
    return sum(alpha[:, k] * comb(M, k) * s ** k * (1 - s) ** (M - k) for k in range(M + 1))


def phase_expression(model: Robot, q):
    """θ(q): the angle from the vertical of the line from the stance foot to the hip."""
    hip = model.hip(q)
    return ca.atan2(hip[0], hip[1])


@dataclass(frozen=True)
class VirtualConstraints:
    """The named Functions of the virtual constraints of one model and Bezier degree.

    Attributes:
        degree: M.
        phase: ``phase(q) -> theta``.
        outputs: ``outputs(q, dq, alpha, theta_range) -> (y, dy, s, ds)``.
        lie: ``lie(q, dq, alpha, theta_range) -> (Lf2y, LgLfy)``.
        io_law: ``io_law(q, dq, alpha, theta_range, gains) -> tau`` (the generalised forces
            of the joint torques, none at the ankle), gains = (K_P, K_D, ε).
        zero_dynamics: ``zero_dynamics(q, dq, alpha, theta_range) -> (ddq, u)``: the
            acceleration that keeps ÿ = 0 with τ0 = 0 (the dynamics on the zero-dynamics
            manifold, and the torque that does it).
        output_acceleration: ``output_acceleration(q, dq, ddq, alpha, theta_range) -> ddy``.
    """

    degree: int
    n_outputs: int
    phase: ca.Function
    outputs: ca.Function
    lie: ca.Function
    io_law: ca.Function
    zero_dynamics: ca.Function
    output_acceleration: ca.Function

    @property
    def n_alpha(self) -> int:
        return self.n_outputs * (self.degree + 1)


def virtual_constraints(model: Robot, degree: int = 5) -> VirtualConstraints:
    """Build the Functions (in well under a second) for a robot of n coordinates whose
    joints but the ankle have motors."""
    if not (isinstance(degree, int) and 2 <= degree <= 12):
        raise ValueError("the Bezier degree must be a whole number in 2..12")
    n = model.n
    q, dq = ca.SX.sym("q", n), ca.SX.sym("dq", n)
    alpha = ca.SX.sym("alpha", n - 1, degree + 1)
    tr = ca.SX.sym("theta_range", 2)
    theta = phase_expression(model, q)
    s = (theta - tr[0]) / (tr[1] - tr[0])
    joints = np.asarray(model.joint_matrix)
    five = np.array_equal(joints, np.eye(n))      # the joints' angles are the coordinates
    phi = q if five else model.joint_angles(q)
    y = phi[1:n] - bezier(alpha, s)
    Jy = ca.jacobian(y, q)
    dy = ca.mtimes(Jy, dq)
    ddq = ca.SX.sym("ddq", n)
    ds = ca.mtimes(ca.jacobian(s, q), dq)
    D, H = model.mass_matrix(q), model.bias(q, dq) + model.gravity(q)
    B = ca.DM(B_ACTUATED) if five else ca.DM(joints[:, 1:])
    Dinv_B = ca.solve(D, B)
    drift = ca.solve(D, -H)                       # q̈ with u = 0
    d_Jy_dq = ca.jacobian(dy, q)                  # ∂(∂y/∂q q̇)/∂q
    Lf2y = ca.mtimes(d_Jy_dq, dq) + ca.mtimes(Jy, drift)
    LgLfy = ca.mtimes(Jy, Dinv_B)
    gains = ca.SX.sym("gains", 3)                 # K_P, K_D, ε
    v = -gains[0] / gains[2] ** 2 * y - gains[1] / gains[2] * dy
    u = ca.solve(LgLfy, v - Lf2y)
    tau = ca.vertcat(0, u) if five else ca.mtimes(B, u)
    # zero dynamics: ÿ = 0  <=>  [D -B; Jy 0] [q̈; u] = [-H; -(∂(Jy q̇)/∂q) q̇]
    K = ca.blockcat([[D, -B], [Jy, ca.SX.zeros(n - 1, n - 1)]])
    rhs = ca.vertcat(-H, -ca.mtimes(d_Jy_dq, dq))
    sol = ca.solve(K, rhs)
    names = ["q", "dq", "alpha", "theta_range"]
    ddy = ca.mtimes(d_Jy_dq, dq) + ca.mtimes(Jy, ddq)
    return VirtualConstraints(
        degree=degree, n_outputs=n - 1,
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
                                  [sol[:n], sol[n:]], names, ["ddq", "u"]))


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
