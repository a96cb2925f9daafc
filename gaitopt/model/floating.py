"""The floating-base model of any robot: its coordinates x plus the position of the stance
foot, z = (x, x_b, y_b), the thesis's 7-DOF flight model (eqs. 2.28-2.32) for every robot
from a model file, and the constrained dynamics and impacts of every contact set.

The kinetic and potential energy of the free chain are written from the robot's bodies
(:meth:`Robot.body`: the joints, COMs, masses and inertias with the stance foot at the
base point), and D_f, h_f, G_f follow by CasADi's AD (eqs. 2.14, 2.15); nothing is typed
in.  A *contact* is one foot held on the ground: the stance foot (the base point itself)
or the swing foot (the chain's far end).  With the contact set C, its points' Jacobian
J_C (2 rows a foot) and forces λ (tangential, normal to the ground; in the slope's frame),

    D_f z̈ + h_f + G_f = B_f u + J_Cᵀ λ,     J_C z̈ + J̇_C ż = 0        (a domain's dynamics)

and the plastic impact with the new contact set C (eq. 2.46 for any C)

    D_f (ż⁺ − ż⁻) = J_Cᵀ Λ,                 J_C ż⁺ = 0.

In flight (C empty) the centre of mass is ballistic and the angular momentum about it is
constant; in single support on the stance foot the model is the robot's own pinned
dynamics (x-block of D_f = D; tested).  The support exchange moves the base to the swing
foot: z' = (R x, p_swing(z)), ż' = (R ẋ, v_swing(z, ż)); twice, it is the identity.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from gaitopt.model.kinematics import kinetic_energy, lagrangian_terms, potential_energy

#: The feet a contact set may hold on the ground, in the order of λ's pairs.
CONTACT_NAMES = ("stance_foot", "swing_foot")
#: The knees a domain may hold locked (the rows of the robot's knee matrix).
LOCK_NAMES = ("stance_knee", "swing_knee")


class _Masses:
    """Masses (one per COM), inertias (one per link) and g, as the energy functions take."""

    def __init__(self, m, I, g):
        self.m, self.I, self.g = tuple(m), tuple(I), float(g)


class FloatingModel:
    """Named CasADi Functions of a robot with a free base (n_f = n + 2 coordinates z):

    ``mass_matrix(z) -> D``, ``bias(z, dz) -> h``, ``gravity(z) -> G``,
    ``feet(z) -> P`` (2 x 2: stance foot, swing foot), ``feet_velocity(z, dz) -> V``,
    ``contact_jacobian(z) -> J`` (4 x n_f: the feet's rows), ``contact_bias(z, dz) -> a``
    (J̇ ż), ``dynamics_residual(z, dz, ddz, u, lam) -> r`` (lam: 4, both feet's forces;
    a domain fixes the absent ones to zero), ``contact_acceleration(z, dz, ddz) -> a``,
    ``com(z)``, ``com_velocity(z, dz)``, ``angular_momentum(z, dz) -> L`` (about the COM),
    ``energy(z, dz)``, ``relabel(z, dz) -> (z, dz)``, and per contact set
    :meth:`forward_dynamics` and :meth:`impact`.
    """

    def __init__(self, robot):
        self.robot, self._cache = robot, {}
        n = self.n = robot.n
        nf = self.nf = n + 2
        z, dz = ca.SX.sym("z", nf), ca.SX.sym("dz", nf)
        x, base = z[:n], z[n:]
        M = ca.DM(np.asarray(robot.M, float))
        pts, coms, masses, inert = robot.body(x, base)
        mass = _Masses(masses, inert, robot.g)
        K = kinetic_energy(coms, z, dz, ca.mtimes(M, dz[:n]), mass)
        P = potential_energy(coms, mass, robot.slope)
        D, h, G = lagrangian_terms(K, P, z, dz)
        self.mass_matrix = ca.Function("floating_mass_matrix", [z], [D], ["z"], ["D"])
        self.bias = ca.Function("floating_bias", [z, dz], [h], ["z", "dz"], ["h"])
        self.gravity = ca.Function("floating_gravity", [z], [G], ["z"], ["G"])
        self.energy = ca.Function("floating_energy", [z, dz], [K + P], ["z", "dz"], ["E"])
        feet = ca.horzcat(pts[0], pts[-1])
        J = ca.jacobian(ca.vertcat(pts[0], pts[-1]), z)
        Jdot_dz = ca.jtimes(ca.mtimes(J, dz), z, dz)
        self.feet = ca.Function("floating_feet", [z], [feet], ["z"], ["P"])
        self.feet_velocity = ca.Function("floating_feet_velocity", [z, dz],
                                         [ca.reshape(ca.mtimes(J, dz), 2, 2)], ["z", "dz"],
                                         ["V"])
        self.contact_jacobian = ca.Function("floating_contact_jacobian", [z], [J], ["z"],
                                            ["J"])
        self.contact_bias = ca.Function("floating_contact_bias", [z, dz], [Jdot_dz],
                                        ["z", "dz"], ["a"])
        ddz, lam = ca.SX.sym("ddz", nf), ca.SX.sym("lam", 4)
        u = ca.SX.sym("u", robot.input_matrix.shape[1])
        Bf = ca.DM(np.vstack([robot.input_matrix, np.zeros((2, robot.input_matrix.shape[1]))]))
        self.input_matrix = np.array(Bf)
        self.dynamics_residual = ca.Function(
            "floating_dynamics_residual", [z, dz, ddz, u, lam],
            [ca.mtimes(D, ddz) + h + G - ca.mtimes(Bf, u) - ca.mtimes(J.T, lam)],
            ["z", "dz", "ddz", "u", "lam"], ["r"])
        self.contact_acceleration = ca.Function(
            "floating_contact_acceleration", [z, dz, ddz], [ca.mtimes(J, ddz) + Jdot_dz],
            ["z", "dz", "ddz"], ["a"])
        total = sum(masses)
        com = sum(m * c for m, c in zip(masses, coms)) / total
        self.total_mass = float(total)
        self.com = ca.Function("floating_com", [z], [com], ["z"], ["c"])
        com_v = ca.jtimes(com, z, dz)
        self.com_velocity = ca.Function("floating_com_velocity", [z, dz], [com_v],
                                        ["z", "dz"], ["v"])
        self.angular_momentum = ca.Function("floating_angular_momentum", [z, dz],
                                            [self._momentum(z, dz, coms, masses, inert,
                                                            pts, com)], ["z", "dz"], ["L"])
        R = ca.DM(np.asarray(robot.R, float))
        zr = ca.vertcat(ca.mtimes(R, x), pts[-1])
        dzr = ca.vertcat(ca.mtimes(R, dz[:n]), ca.jtimes(pts[-1], z, dz))
        self.relabel = ca.Function("floating_relabel", [z, dz], [zr, dzr], ["z", "dz"],
                                   ["z_relabelled", "dz_relabelled"])

    @staticmethod
    def _momentum(z, dz, coms, masses, inert, pts, com):
        """Σ (c_i − c) × m_i v_i + I_i ω_i about the COM; a link's ω_i = u_i × u̇_i from
        its direction u_i (the unit vector between its joints), whatever its angle's sign
        convention.  Point masses beyond the links have no inertia."""
        L = 0
        for c, m in zip(coms, masses):
            v, r = ca.jtimes(c, z, dz), c - com
            L += m * (r[0] * v[1] - r[1] * v[0])
        for i, I in enumerate(inert):
            a, b = _link_ends(pts, i, len(inert))
            d = (b - a) / ca.norm_2(b - a)
            dd = ca.jtimes(d, z, dz)
            L += I * (d[0] * dd[1] - d[1] * dd[0])
        return L

    # ----------------------------------------------------- per contact set
    def contact_rows(self, contacts: tuple[str, ...]) -> list[int]:
        """The rows of J (and entries of λ) of the feet in ``contacts``."""
        bad = [c for c in contacts if c not in CONTACT_NAMES]
        if bad:
            raise ValueError(f"unknown contact {bad[0]!r}; expected {CONTACT_NAMES}")
        return [2 * CONTACT_NAMES.index(c) + k for c in CONTACT_NAMES if c in contacts
                for k in (0, 1)]

    def lock_rows(self, locks: tuple[str, ...]) -> np.ndarray:
        """A (k x n_f): the locked knees' flexion rates A ż (the robot's knee matrix rows,
        the stance knee's first), held at zero by a lock."""
        bad = [c for c in locks if c not in LOCK_NAMES]
        K = np.asarray(self.robot.knee_matrix, float)
        if bad or (locks and len(K) != 2):
            raise ValueError(f"locks {list(locks)}: expected knees from {LOCK_NAMES} of a "
                             f"robot with two knees (it has {len(K)})")
        rows = [K[LOCK_NAMES.index(c)] for c in LOCK_NAMES if c in locks]
        return np.hstack([np.array(rows).reshape(-1, self.n), np.zeros((len(rows), 2))])

    def forward_dynamics(self, contacts: tuple[str, ...],
                         locks: tuple[str, ...] = ()) -> ca.Function:
        """``(z, dz, u) -> (ddz, lam)`` of the domain with ``contacts`` on the ground and
        ``locks`` held: the KKT system of the constrained dynamics (lam: the contacts'
        forces, 2 a foot, then the locks' torques)."""
        key = ("forward", tuple(contacts), tuple(locks))
        if key not in self._cache:
            self._cache[key] = _forward(self, tuple(contacts), tuple(locks))
        return self._cache[key]

    def impact(self, contacts: tuple[str, ...], locks: tuple[str, ...] = ()) -> ca.Function:
        """``(z, dz_minus) -> (dz_plus, Lam)``: the plastic impact with the new contact set
        ``contacts`` and ``locks`` (every foot in it at rest after, every lock's knee
        still; Lam the impulses, 2 a foot, then one a lock)."""
        key = ("impact", tuple(contacts), tuple(locks))
        if key not in self._cache:
            self._cache[key] = _impact(self, tuple(contacts), tuple(locks))
        return self._cache[key]


def _link_ends(pts, i: int, n_links: int):
    """The two joint points of link i in the chain's order: points run stance foot, ...,
    hip, [torso top], ..., swing foot; the legs are alike, so a chain has a torso exactly
    when its number of links is odd; a torso and the first swing link start at the hip."""
    t = n_links % 2
    k = (n_links - t) // 2                  # links per leg
    if i < k:
        return pts[i], pts[i + 1]
    if t and i == k:
        return pts[k], pts[k + 1]
    j = i - k - t                           # the swing leg's j-th link from the hip
    return (pts[k] if j == 0 else pts[k + t + j]), pts[k + t + j + 1]


def constraint_terms(model: FloatingModel, z, dz, contacts, locks):
    """The constraint Jacobian of a set of contacts and locks and its J̇ ż."""
    rows = model.contact_rows(contacts)
    A = ca.DM(model.lock_rows(locks))
    J = ca.vertcat(model.contact_jacobian(z)[rows, :], A)
    a = ca.vertcat(model.contact_bias(z, dz)[rows], ca.SX.zeros(A.size1()))
    return J, a


def _forward(model: FloatingModel, contacts: tuple[str, ...],
             locks: tuple[str, ...] = ()) -> ca.Function:
    """The KKT solve of the constrained dynamics as one SX straight-line program (a
    symbolic solve of the small (n + 2 + c) system: fast to call, for replays)."""
    nf = model.nf
    z, dz = ca.SX.sym("z", nf), ca.SX.sym("dz", nf)
    u = ca.SX.sym("u", model.input_matrix.shape[1])
    D = model.mass_matrix(z)
    rhs = ca.mtimes(ca.DM(model.input_matrix), u) - model.bias(z, dz) - model.gravity(z)
    name = "_".join(("constrained_dynamics",) + contacts + locks)
    if not contacts and not locks:
        return ca.Function("flight_dynamics", [z, dz, u], [ca.solve(D, rhs), ca.SX(0, 1)],
                           ["z", "dz", "u"], ["ddz", "lam"])
    J, a = constraint_terms(model, z, dz, contacts, locks)
    c = J.size1()
    K = ca.blockcat([[D, -J.T], [J, ca.SX(c, c)]])
    sol = ca.solve(K, ca.vertcat(rhs, -a))
    return ca.Function(name, [z, dz, u], [sol[:nf], sol[nf:]], ["z", "dz", "u"],
                       ["ddz", "lam"], {"cse": True})


def _impact(model: FloatingModel, contacts: tuple[str, ...],
            locks: tuple[str, ...] = ()) -> ca.Function:
    nf, rows = model.nf, model.contact_rows(contacts)
    z, dzm = ca.MX.sym("z", nf), ca.MX.sym("dz_minus", nf)
    D = model.mass_matrix(z)
    J = ca.vertcat(model.contact_jacobian(z)[rows, :], ca.DM(model.lock_rows(locks)))
    c = J.size1()
    K = ca.blockcat([[D, -J.T], [J, ca.MX(c, c)]])
    sol = ca.solve(K, ca.vertcat(ca.mtimes(D, dzm), ca.MX(c, 1)))
    return ca.Function("_".join(("impact",) + contacts + locks), [z, dzm],
                       [sol[:nf], sol[nf:]], ["z", "dz_minus"], ["dz_plus", "Lam"])
