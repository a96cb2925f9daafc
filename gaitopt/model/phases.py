"""The phases of one step of a robot: the domains of its hybrid model in single support,
each with the joints it holds locked, the event that ends it and the reset that follows.

Most robots have one phase: single support with every joint free, ended by the heel
strike (eq. 2.46) and the support exchange (eq. 2.47).  A chain with McGeer's knee locks
(``knee_lock = true``; McGeer 1990, Hsu Chen 2007) has two:

1. *knee free*: the stance knee held straight, the swing knee free; it ends at the knee
   strike, when the swing knee's flexion reaches 0 (closing), a plastic impact at the knee;
2. *knee locked*: both knees held; it ends at the heel strike, an impact of the rigid legs,
   and the support exchange, after which the new swing knee is released.

Every phase is written in the robot's full coordinates x (n), whatever it locks: a lock is
a row a of A with a·x = 0 held (the knee's flexion), and with T an orthonormal basis of
A's null space the phase's dynamics are the Lagrangian restricted to x = T z,

    ẍ = T (Tᵀ D T)⁻¹ Tᵀ (τ − h − G),

the locks' torques λ = (A Aᵀ)⁻¹ A (D ẍ + h + G − τ) (> 0: the stop pushes against
hyperextension; < 0: the knee would buckle unless latched), the knee strike conserves
the momenta of the locked phase's coordinates, ẋ⁺ = T (Tᵀ D T)⁻¹ Tᵀ D ẋ⁻, and the heel
strike of rigid legs is the chain's impact KKT system restricted to x = T z.  (The tests
check them by physics written out apart: energy in each phase, the momenta an impact
conserves, the ground's impulse.)
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.linalg import null_space

from gaitopt.model.chain import ChainModel


@dataclass(frozen=True)
class Phase:
    """One phase of a step, as named CasADi Functions of the full coordinates.

    Attributes:
        name: ``"single support"``, ``"knee free"`` or ``"knee locked"``.
        locks: A (k x n): the rows a with a·x = 0 held in this phase (k = 0: none).
        forward_dynamics: ``(x, dx, tau) -> ddx`` with the locks held.
        lock_torque: ``(x, dx, tau) -> lam`` (k) the locks' torques [N m], or None.
        guard: ``(x) -> g``: the phase ends when g falls to 0 (the swing knee's flexion),
            or None: the phase ends at the heel strike.
        reset: ``(x, dx) -> (x_plus, dx_plus)``: the impact into the next phase (the knee
            strike), or None (the heel strike: ``impact``).
        impact: ``(x, dx_minus) -> (dx_plus, impulse, old_stance_foot_v)``: the heel
            strike with this phase's locks held (the robot's ``impact_full`` without
            locks), or None for a phase a guard ends.
    """

    name: str
    locks: np.ndarray
    forward_dynamics: ca.Function
    lock_torque: ca.Function | None = None
    guard: ca.Function | None = None
    reset: ca.Function | None = None
    impact: ca.Function | None = None


def step_phases(robot) -> tuple[Phase, ...]:
    """The phases of one step of ``robot`` (module docstring)."""
    if not (isinstance(robot, ChainModel) and robot.spec.knee_lock):
        return (Phase("single support", np.zeros((0, robot.n)), robot.forward_dynamics,
                      impact=robot.impact_full),)
    n = robot.n
    stance = np.eye(n)[0] - np.eye(n)[1]          # θ_shank − θ_thigh of the stance leg
    swing = np.eye(n)[n - 2] - np.eye(n)[n - 1]   # θ_thigh − θ_shank of the swing leg
    free_locks, both = stance[None, :], np.vstack([stance, swing])
    x = ca.SX.sym("x", n)
    guard = ca.Function("knee_flexion", [x], [ca.dot(ca.DM(swing), x)], ["x"], ["g"])
    return (Phase("knee free", free_locks, *_locked_dynamics(robot, free_locks, "free"),
                  guard=guard, reset=_knee_strike(robot, both)),
            Phase("knee locked", both, *_locked_dynamics(robot, both, "locked"),
                  impact=_rigid_impact(robot, both)))


def rigid_leg_map(robot) -> np.ndarray:
    """T (n x n-2) with θ = T z for rigid legs, z = (stance leg, [torso,] swing leg): each
    leg's two links at one angle."""
    n = robot.n
    T = np.zeros((n, n - 2))
    T[0, 0] = T[1, 0] = 1.0
    for i in range(2, n - 2):
        T[i, i - 1] = 1.0                         # the torso
    T[n - 2, n - 3] = T[n - 1, n - 3] = 1.0
    return T


def _basis(A: np.ndarray) -> ca.DM:
    return ca.DM(null_space(A))


def _locked_dynamics(robot, A: np.ndarray, name: str) -> tuple[ca.Function, ca.Function]:
    """``forward_dynamics`` and ``lock_torque`` with the rows of A held."""
    n = robot.n
    x, dx, tau = ca.SX.sym("x", n), ca.SX.sym("dx", n), ca.SX.sym("tau", n)
    T = _basis(A)
    D, h, G = robot.mass_matrix(x), robot.bias(x, dx), robot.gravity(x)
    rhs = tau - h - G
    ddz = ca.solve(ca.mtimes(T.T, ca.mtimes(D, T)), ca.mtimes(T.T, rhs))
    ddx = ca.mtimes(T, ddz)
    Ad = ca.DM(A)
    lam = ca.solve(ca.mtimes(Ad, Ad.T), ca.mtimes(Ad, ca.mtimes(D, ddx) - rhs))
    return (ca.Function(f"{name}_forward_dynamics", [x, dx, tau], [ddx], ["x", "dx", "tau"],
                        ["ddx"]),
            ca.Function(f"{name}_lock_torque", [x, dx, tau], [lam], ["x", "dx", "tau"],
                        ["lam"]))


def _knee_strike(robot, A: np.ndarray) -> ca.Function:
    """The plastic impact that locks the rows of A: ẋ⁺ = T (TᵀDT)⁻¹ Tᵀ D ẋ⁻, x unchanged."""
    n = robot.n
    x, dx = ca.SX.sym("x", n), ca.SX.sym("dx", n)
    T = _basis(A)
    D = robot.mass_matrix(x)
    dz = ca.solve(ca.mtimes(T.T, ca.mtimes(D, T)), ca.mtimes(T.T, ca.mtimes(D, dx)))
    return ca.Function("knee_strike", [x, dx], [x, ca.mtimes(T, dz)], ["x", "dx_minus"],
                       ["x_plus", "dx_plus"])


def _rigid_impact(robot, A: np.ndarray) -> ca.Function:
    """The heel strike with the rows of A held (eq. 2.46's KKT system restricted to
    x = T z; QR, which generates C)."""
    n = robot.n
    x, dx = ca.MX.sym("x", n), ca.MX.sym("dx_minus", n)
    T = _basis(A)
    m = T.shape[1]
    K, rhs = robot.impact_kkt(x, dx)
    Ta = ca.diagcat(T, ca.DM.eye(2), ca.DM.eye(2))       # (x, base, F) from (z, base, F)
    sol = ca.solve(ca.mtimes(Ta.T, ca.mtimes(K, Ta)), ca.mtimes(Ta.T, rhs), "qr")
    dx_plus = ca.mtimes(T, sol[:m])
    return ca.Function("rigid_impact", [x, dx], [dx_plus, sol[m + 2:], sol[m:m + 2]],
                       ["x", "dx_minus"], ["dx_plus", "F", "old_stance_foot_v"])
