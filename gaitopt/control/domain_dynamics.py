"""A domain's constrained dynamics written for generated C on the closed loop's hot path.

The same equations as :meth:`FloatingModel.forward_dynamics` (tested against it), by a
cheaper route:

* single support on the stance foot with no lock is the robot's own pinned dynamics
  (eq. 2.19: the base does not move, and its x-block of D_f is D), the ground's force
  from the robot's ``stance_force``;
* any other contact set by the Schur complement of the KKT system, every solve with D_f
  by one LDLᵀ factorisation (:func:`gaitopt.core.linalg.ldl_solve`)::

      X = D⁻¹ [r, Jᵀ],  (J D⁻¹ Jᵀ) λ = −(J̇ż + J X_r),  z̈ = X_r + X_J λ

and the law's affine form z̈ = F + G u the same way, with B's columns as more right-hand
sides.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from gaitopt.core.linalg import ldl_solve
from gaitopt.model.floating import FloatingModel, constraint_terms


def is_pinned(contacts: tuple[str, ...], locks: tuple[str, ...]) -> bool:
    """Whether a domain is single support on the stance foot with every knee free."""
    return tuple(contacts) == ("stance_foot",) and not locks


def solve_constrained(fm: FloatingModel, contacts, locks, z, dz, R):
    """(Z, Λ) with D Z − Jᵀ Λ = R and J Z = −J̇ż (first column) or 0 (the others), for the
    right-hand sides R (n_f x k): the KKT system by its Schur complement."""
    D = fm.mass_matrix(z)
    J, a = constraint_terms(fm, z, dz, contacts, locks)
    c = J.size1()
    if not c:
        return ldl_solve(D, R), ca.SX(0, R.shape[1])
    X = ldl_solve(D, ca.horzcat(R, J.T))
    k = R.shape[1]
    XR, XJ = X[:, :k], X[:, k:]
    S = ca.mtimes(J, XJ)
    rhs = -ca.mtimes(J, XR)
    rhs[:, 0] = rhs[:, 0] - a
    lam = ldl_solve(S, rhs)
    return XR + ca.mtimes(XJ, lam), lam


def plant_dynamics(robot, fm: FloatingModel, contacts, locks) -> ca.Function:
    """``plant(z, dz, u) -> (ddz, lam)``: the domain's accelerations and its contacts'
    forces (2 a foot: tangential, normal; then the locks' torques)."""
    nf, n = fm.nf, fm.n
    z, dz = ca.SX.sym("z", nf), ca.SX.sym("dz", nf)
    u = ca.SX.sym("u", fm.input_matrix.shape[1])
    Bu = ca.mtimes(ca.DM(np.asarray(robot.input_matrix, float)), u)
    if is_pinned(contacts, locks):
        ddx = robot.forward_dynamics(z[:n], dz[:n], Bu)
        ddz = ca.vertcat(ddx, 0, 0)
        lam = robot.stance_force(z[:n], dz[:n], ddx)
    else:
        r = ca.vertcat(Bu, 0, 0) - fm.bias(z, dz) - fm.gravity(z)
        ddz, lam = solve_constrained(fm, contacts, locks, z, dz, r)
    return ca.Function("plant", [z, dz, u], [ddz, lam], ["z", "dz", "u"], ["ddz", "lam"],
                       {"cse": True})


def affine_dynamics(robot, fm: FloatingModel, contacts, locks, z, dz):
    """F (n_f) and G (n_f x motors) of z̈ = F + G u in the domain, as SX of z, ż."""
    n = fm.n
    B = np.asarray(robot.input_matrix, float)
    if is_pinned(contacts, locks):
        x, dx = z[:n], dz[:n]
        D = robot.mass_matrix(x)
        X = ldl_solve(D, ca.horzcat(-robot.bias(x, dx) - robot.gravity(x), ca.DM(B)))
        X = ca.vertcat(X, ca.SX.zeros(2, X.shape[1]))
        return X[:, 0], X[:, 1:]
    Bf = ca.DM(fm.input_matrix)
    R = ca.horzcat(-fm.bias(z, dz) - fm.gravity(z), Bf)
    Z, _ = solve_constrained(fm, contacts, locks, z, dz, R)
    return Z[:, 0], Z[:, 1:]
