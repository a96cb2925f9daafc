"""McGeer's knee locks for a chain biped with two-link legs (McGeer 1990; Hsu Chen 2007).

A step has two phases and two impacts:

1. *knee free*: the stance knee is held straight, the swing knee swings free. Coordinates
   z_u = (stance leg, [torso,] swing thigh, swing shank), θ = T_u z_u.
2. *knee locked*: from the knee strike, when the swing knee straightens (its flexion
   θ_thigh − θ_shank reaches 0 while closing), both legs are rigid: z_l = (stance leg,
   [torso,] swing leg), θ = T_l z_l.

The reduced dynamics follow from the chain's (:class:`~gaitopt.model.chain.ChainModel`)
by the constant maps: D_z = Tᵀ D(Tz) T, h_z = Tᵀ h(Tz, Tż), G_z = Tᵀ G(Tz) (the
Lagrangian restricted to the constraint manifold).  The knee strike is a plastic impact at
the knee: the momenta conjugate to the locked coordinates are conserved,

    ż_l⁺ = (T_luᵀ D_u T_lu)⁻¹ T_luᵀ D_u ż_u⁻,     z_u = T_lu z_l,

and the heel strike is the chain's plastic impact (eq. 2.46) with both knees held, solved
in the locked coordinates of the free chain.  After the support exchange the new swing knee
is released with the shank moving with the thigh.

A lock is a stop: it can only keep the knee from bending backward.  The torque it must
exert (``lock_torque``, positive when it pushes against hyperextension) tells whether the
walker really keeps its knee straight; a negative torque means the knee would buckle
unless latched.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from gaitopt.core.errors import SpecError
from gaitopt.model.chain import ChainModel


def _maps(model: ChainModel) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """T_u (n x n-1), T_l (n x n-2), T_lu (n-1 x n-2) and the swing thigh's index in θ."""
    n = model.n
    k = n - 2                                   # swing thigh; n - 1 is the swing shank
    Tu = np.zeros((n, n - 1))
    Tu[0, 0] = Tu[1, 0] = 1.0                   # the stance shank moves with its thigh
    for i in range(2, n):
        Tu[i, i - 1] = 1.0
    Tlu = np.zeros((n - 1, n - 2))
    for i in range(n - 2):
        Tlu[i, i] = 1.0
    Tlu[n - 2, n - 3] = 1.0                     # the swing shank moves with its thigh
    return Tu, Tu @ Tlu, Tlu, k


class KneeLockModel:
    """The two phases of a knee-locked chain as named CasADi Functions (states
    x = (z, ż) of each phase's coordinates):

    ``free_dynamics(x_u) -> dx``, ``locked_dynamics(x_l) -> dx``,
    ``knee_flexion(x_u) -> c`` (θ_thigh − θ_shank of the swing leg, > 0 bent),
    ``knee_strike(x_u) -> x_l``, ``heel_strike(x_l) -> (x_l_next, impulse,
    old_stance_foot_v)`` (impact and support exchange), ``release(x_l) -> x_u``,
    ``swing_foot(x_l) -> p``, ``free_swing_foot(x_u) -> p``,
    ``free_lock_torque(x_u) -> stance`` and ``locked_lock_torque(x_l) -> (stance, swing)``
    [N m], ``free_theta(x_u) -> (θ, θ̇)``, ``locked_theta(x_l) -> (θ, θ̇)``.
    """

    def __init__(self, model: ChainModel):
        if not model.spec.knee_lock or len(model.spec.leg) != 2:
            raise SpecError("knee locks need a model file with knee_lock = true and legs of "
                            "two links", key="robot.knee_lock")
        self.chain = model
        n = self.n = model.n
        self.T_free, self.T_locked, self.T_lock, k = _maps(model)
        self.n_free, self.n_locked = n - 1, n - 2
        # flexion of the stance knee (θ_shank − θ_thigh, links pointing up) and of the swing
        # knee (θ_thigh − θ_shank, links pointing down): both > 0 when the knee is bent forward
        self.stance_flexion_row = np.eye(n)[0] - np.eye(n)[1]
        self.swing_flexion_row = np.eye(n)[k] - np.eye(n)[k + 1]
        self.free_dynamics, self.free_theta, free_torque = self._phase(
            "free", self.T_free, [self.stance_flexion_row])
        self.locked_dynamics, self.locked_theta, locked_torque = self._phase(
            "locked", self.T_locked, [self.stance_flexion_row, self.swing_flexion_row])
        self.free_lock_torque, self.locked_lock_torque = free_torque, locked_torque
        xu = ca.SX.sym("x_u", 2 * (n - 1))
        th_u = ca.mtimes(ca.DM(self.T_free), xu[:n - 1])
        self.knee_flexion = ca.Function("knee_flexion", [xu],
                                        [ca.dot(ca.DM(self.swing_flexion_row), th_u)],
                                        ["x_u"], ["c"])
        self.free_swing_foot = ca.Function("free_swing_foot", [xu],
                                           [model.swing_foot(th_u)], ["x_u"], ["p"])
        self.knee_strike = self._knee_strike()
        self.heel_strike = self._heel_strike()
        xl = ca.SX.sym("x_l", 2 * (n - 2))
        Tlu = ca.DM(self.T_lock)
        self.release = ca.Function("knee_release", [xl], [ca.vertcat(
            ca.mtimes(Tlu, xl[:n - 2]), ca.mtimes(Tlu, xl[n - 2:]))], ["x_l"], ["x_u"])
        self.swing_foot = ca.Function("locked_swing_foot", [xl], [model.swing_foot(
            ca.mtimes(ca.DM(self.T_locked), xl[:n - 2]))], ["x_l"], ["p"])

    def _phase(self, name: str, T: np.ndarray, lock_rows: list[np.ndarray]):
        """The reduced dynamics of one phase, its (θ, θ̇) and the locks' torques: from
        D θ̈ + h + G = Aᵀ λ with θ̈ = T z̈ (A: the flexion rows of the held knees)."""
        c, m = self.chain, T.shape[1]
        x = ca.SX.sym(f"x_{name}", 2 * m)
        z, dz = x[:m], x[m:]
        Td = ca.DM(T)
        th, dth = ca.mtimes(Td, z), ca.mtimes(Td, dz)
        D, h, G = c.mass_matrix(th), c.bias(th, dth), c.gravity(th)
        Dz = ca.mtimes(Td.T, ca.mtimes(D, Td))
        ddz = ca.solve(Dz, -ca.mtimes(Td.T, h + G))
        dyn = ca.Function(f"{name}_dynamics", [x], [ca.vertcat(dz, ddz)], [f"x_{name}"],
                          ["dx"])
        theta = ca.Function(f"{name}_theta", [x], [th, dth], [f"x_{name}"],
                            ["theta", "dtheta"])
        A = ca.DM(np.array(lock_rows))
        r = ca.mtimes(D, ca.mtimes(Td, ddz)) + h + G              # = Aᵀ λ (exactly: Tᵀ r = 0)
        lam = ca.solve(ca.mtimes(A, A.T), ca.mtimes(A, r))
        # λ > 0 pushes the flexion up: the stop pushing against hyperextension
        torque = ca.Function(f"{name}_lock_torque", [x], [lam], [f"x_{name}"], ["torque"])
        return dyn, theta, torque

    def _knee_strike(self) -> ca.Function:
        n, c = self.n, self.chain
        xu = ca.SX.sym("x_u", 2 * (n - 1))
        Tu, Tlu = ca.DM(self.T_free), ca.DM(self.T_lock)
        th = ca.mtimes(Tu, xu[:n - 1])
        Du = ca.mtimes(Tu.T, ca.mtimes(c.mass_matrix(th), Tu))
        Dl = ca.mtimes(Tlu.T, ca.mtimes(Du, Tlu))
        dzl = ca.solve(Dl, ca.mtimes(Tlu.T, ca.mtimes(Du, xu[n - 1:])))
        zl = xu[:n - 2]                              # the shank's angle equals the thigh's
        return ca.Function("knee_strike", [xu], [ca.vertcat(zl, dzl)], ["x_u"], ["x_l"])

    def _heel_strike(self) -> ca.Function:
        """The chain's impact KKT system (eq. 2.46) restricted to locked legs, then the
        support exchange (legs swap, both rigid)."""
        m, c = self.n - 2, self.chain
        xl = ca.MX.sym("x_l", 2 * m)
        Tl = ca.DM(self.T_locked)
        th, dth = ca.mtimes(Tl, xl[:m]), ca.mtimes(Tl, xl[m:])
        K, rhs = c.impact_kkt(th, dth)
        Ta = ca.diagcat(Tl, ca.DM.eye(2), ca.DM.eye(2))          # (θ, base, F) from (z, base, F)
        Kl = ca.mtimes(Ta.T, ca.mtimes(K, Ta))
        # rows: Taᵀ (Da (ẋ⁺ - ẋ⁻) - Jᵀ F) = 0 and J ẋ⁺ = 0, the reduced rhs alike
        rl = ca.mtimes(Ta.T, rhs)
        sol = ca.solve(Kl, rl, "lapacklu")
        dzl_plus, v_old, F = sol[:m], sol[m:m + 2], sol[m + 2:]
        R = c.relabel_matrix()
        Tl_np = self.T_locked
        Rl = ca.DM(np.linalg.pinv(Tl_np) @ R @ Tl_np)            # exact: R keeps legs rigid
        x_next = ca.vertcat(ca.mtimes(Rl, xl[:m]), ca.mtimes(Rl, dzl_plus))
        return ca.Function("heel_strike", [xl], [x_next, F, v_old], ["x_l"],
                           ["x_l_next", "impulse", "old_stance_foot_v"])
