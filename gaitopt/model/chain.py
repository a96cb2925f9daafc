"""Planar serial-chain bipeds from model files: the compass gait, the simplest walker, kneed
walkers and any symmetric planar biped with point feet, on a slope.

The chain runs from the stance foot through the hip to the swing foot: the stance leg's
links (foot to hip), an optional torso on the hip, and the swing leg's links (hip to
foot), both legs alike.  Every link has a mass, an inertia about its centre of mass, a
length and its COM's distance ``c`` from the link's foot-side joint (for the torso: from
the hip); point masses may sit at the hip and at the feet.  The coordinates are the links'
absolute angles θ from the slope's normal, as in the thesis (eq. 2.15): a stance-leg link
and the torso point "up" from their lower joint, (sin θ, cos θ); a swing-leg link points
"down" from its upper joint, (sin θ, -cos θ).  Positions are in the slope's frame (x down
the slope, y along its normal); gravity has the components g (sin γ, -cos γ) there.

From the kinetic and potential energy everything is derived by CasADi's AD, as for the
five-link model (:mod:`gaitopt.model.biped`): D, h, G, the plastic impact at the swing foot
with the 2 extra coordinates of a free stance foot (eqs. 2.41-2.46), and the support
exchange, which reverses the legs' order and negates their angles (the torso keeps its).
The five-link thesis chain gives the same absolute-angle matrices as ``BipedModel``
(tested to 1e-12).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from gaitopt.model.chain_spec import ChainSpec
from gaitopt.model.kinematics import (chain_geometry, chain_relabel_matrix, kinetic_energy,
                                      lagrangian_terms, potential_energy)


def _knee_matrix(spec: ChainSpec) -> np.ndarray:
    """Rows K with K θ the knees' flexion angles (joints inside a leg), ≥ 0 when the knee is
    bent forward: θ_i − θ_(i+1) for consecutive links of one leg in the chain's order (a
    stance link leans forward more than the one above it; a swing link less than the one
    below it, hip first).  The thesis chain's rows are q1 and q4 (eq. 2.16's N)."""
    k, n = len(spec.leg), spec.n
    rows = []
    for i in list(range(k - 1)) + list(range(n - k, n - 1)):
        r = np.zeros(n)
        r[i], r[i + 1] = 1.0, -1.0
        rows.append(r)
    return np.array(rows).reshape(-1, n)


def joint_map(model: ChainModel) -> tuple[ca.Function, np.ndarray]:
    """The joints' relative angles φ(θ) (ankle: the stance link's absolute ccw angle; then
    link k+1's minus link k's) and B = (∂φ/∂θ)ᵀ, which maps joint torques to generalised
    forces on θ (constant: the angles are linear in θ)."""
    n = model.n
    th = ca.SX.sym("theta", n)
    alpha = [model.omega_sign(i) * th[i] for i in range(n)]
    phi = ca.vertcat(alpha[0], *[alpha[k + 1] - alpha[k] for k in range(n - 1)])
    B = np.array(ca.DM(ca.jacobian(phi, th))).T
    return ca.Function("chain_joint_angles", [th], [phi]), B


@dataclass(frozen=True)
class _Masses:
    """A chain's masses (one per COM: links, then the point masses), inertias (one per
    link) and gravity, as the five-link energy functions take them."""

    m: tuple
    I: tuple
    g: float


def _scaled_solve(A, b, n_scaled: int | None = None):
    """A⁻¹ b with the first ``n_scaled`` rows and columns equilibrated by 1/√|A_ii|: a
    walker with nearly massless parts (the simplest walker's feet, β ≤ 1e-5) has entries
    of very different sizes, which an unscaled symbolic solve loses digits on."""
    n = A.size1() if n_scaled is None else n_scaled
    d = ca.vertcat(*[1 / ca.sqrt(ca.fabs(A[i, i])) for i in range(n)],
                   ca.SX.ones(A.size1() - n))
    S = ca.diag(d)
    return ca.mtimes(S, ca.solve(ca.mtimes(S, ca.mtimes(A, S)), ca.mtimes(S, b)))


class ChainModel:
    """Named CasADi Functions of a chain biped on a slope of ``slope`` rad (positive
    downhill), in absolute angles θ (n) from the slope's normal:

    ``mass_matrix(theta) -> D``, ``bias(theta, dtheta) -> h``, ``gravity(theta) -> G``,
    ``forward_dynamics(theta, dtheta, tau) -> ddtheta`` (tau: generalised forces on θ),
    ``energy(theta, dtheta) -> E`` (kinetic + potential), ``swing_foot(theta) -> p``,
    ``swing_foot_velocity(theta, dtheta) -> v``, ``hip(theta) -> p``,
    ``joint_points(theta) -> P`` (2 x joints: stance foot ... swing foot),
    ``impact(theta, dtheta_minus) -> (dtheta_plus, impulse, old_stance_foot_v)``,
    ``impact_kkt(theta, dtheta_minus) -> (K, rhs)``: the impact as K (θ̇⁺, base rate, F) =
    rhs (eq. 2.46, for optimisation),
    ``relabel(theta, dtheta) -> (theta, dtheta)``, ``transition(theta, dtheta_minus) ->
    (theta_plus, dtheta_plus)``, ``angular_momentum(theta, dtheta, point) -> L``.
    """

    def __init__(self, spec: ChainSpec, slope: float = 0.0):
        self.spec, self.slope = spec, float(slope)
        n = self.n = spec.n
        th, dth = ca.SX.sym("theta", n), ca.SX.sym("dtheta", n)
        base = ca.SX.sym("base", 2)
        pts, coms, masses, inert = self._geometry(th, base)
        mass = _Masses(tuple(masses), tuple(inert), spec.g)

        def energies(x, dx, dtheta):
            """K and P of the five-link model's derivation (eqs. 2.7, 2.8), for this chain."""
            return (kinetic_energy(coms, x, dx, dtheta, mass),
                    potential_energy(coms, mass, self.slope))
        at_origin = lambda e: ca.substitute(e, base, ca.DM.zeros(2))   # the stance foot
        # single support: stance foot pinned at the origin; D, h, G by AD (eqs. 2.14, 2.15)
        K, P = (at_origin(e) for e in energies(th, dth, dth))
        self._single_support(th, dth, K, P)
        self._body_points(th, dth, [at_origin(v) for v in pts], [at_origin(c) for c in coms],
                          masses, inert)
        self._impact(th, dth, base, pts[-1], energies)
        self._robot_interface()

    def _single_support(self, th, dth, K, P) -> None:
        """D, h, G and the dynamics' Functions from the energies (eqs. 2.14, 2.15, 2.19)."""
        n = self.n
        D, h, G = lagrangian_terms(K, P, th, dth)
        tau, ddth = ca.SX.sym("tau", n), ca.SX.sym("ddtheta", n)
        self.mass_matrix = ca.Function("chain_mass_matrix", [th], [D], ["theta"], ["D"])
        self.bias = ca.Function("chain_bias", [th, dth], [h], ["theta", "dtheta"], ["h"])
        self.gravity = ca.Function("chain_gravity", [th], [G], ["theta"], ["G"])
        self.forward_dynamics = ca.Function(
            "chain_forward_dynamics", [th, dth, tau], [_scaled_solve(D, tau - h - G)],
            ["theta", "dtheta", "tau"], ["ddtheta"])
        self.inverse_dynamics = ca.Function("chain_inverse_dynamics", [th, dth, ddth],
                                            [ca.mtimes(D, ddth) + h + G],
                                            ["theta", "dtheta", "ddtheta"], ["tau"])
        self.energy = ca.Function("chain_energy", [th, dth], [K + P], ["theta", "dtheta"], ["E"])
        self.kinetic_energy = ca.Function("chain_kinetic_energy", [th, dth], [K],
                                          ["theta", "dtheta"], ["K"])
        self.potential_energy = ca.Function("chain_potential_energy", [th], [P], ["theta"],
                                            ["P"])

    def _body_points(self, th, dth, pts, coms, masses, inert) -> None:
        """The feet, hip and joints, the centre of mass, the stance foot's ground reaction
        (Newton for the body: F = m (a_com - g), gravity g (sin γ, -cos γ) in the slope's
        frame), the torso's angle (0 without one), where a push acts (the torso's COM, else
        the hip) and the angular momentum about a point (Σ r × m v + I ω)."""
        spec, n, k = self.spec, self.n, len(self.spec.leg)
        foot, hip = pts[-1], pts[k]
        self.swing_foot = ca.Function("chain_swing_foot", [th], [foot], ["theta"], ["p"])
        self.swing_foot_velocity = ca.Function("chain_swing_foot_velocity", [th, dth],
                                               [ca.jtimes(foot, th, dth)], ["theta", "dtheta"],
                                               ["v"])
        self.hip = ca.Function("chain_hip", [th], [hip], ["theta"], ["p"])
        self.joint_points = ca.Function("chain_joint_points", [th], [ca.horzcat(*pts)],
                                        ["theta"], ["P"])
        ddth, total = ca.SX.sym("ddtheta", n), sum(masses)
        com = sum(m * c for c, m in zip(coms, masses)) / total
        com_a = ca.jtimes(ca.jtimes(com, th, dth), th, dth) + ca.jtimes(
            ca.jtimes(com, th, dth), dth, ddth)
        grav = spec.g * ca.vertcat(np.sin(self.slope), -np.cos(self.slope))
        self.com = ca.Function("chain_com", [th], [com], ["theta"], ["c"])
        self.stance_force = ca.Function("chain_stance_force", [th, dth, ddth],
                                        [total * (com_a - grav)],
                                        ["theta", "dtheta", "ddtheta"], ["F"])
        self.torso_angle = ca.Function("chain_torso_angle", [th],
                                       [th[k] if spec.torso else ca.SX(0)], ["theta"],
                                       ["angle"])
        self.torso_com = ca.Function("chain_torso_com", [th],
                                     [coms[k] if spec.torso else pts[k]], ["theta"], ["c"])
        point = ca.SX.sym("point", 2)
        L = 0
        for c, m in zip(coms, masses):
            v, r = ca.jtimes(c, th, dth), c - point
            L += m * (r[0] * v[1] - r[1] * v[0])
        for i, I in enumerate(inert):
            L += I * self.omega_sign(i) * dth[i]
        self.angular_momentum = ca.Function("chain_angular_momentum", [th, dth, point], [L],
                                            ["theta", "dtheta", "point"], ["L"])

    def _impact(self, th, dth, base, swing_foot, energies) -> None:
        """The plastic impact of the free chain (θ, base) at the swing foot (eq. 2.46), its
        KKT equations, and the support exchange (eq. 2.47)."""
        n = self.n
        dbase = ca.SX.sym("dbase", 2)
        xa, dxa = ca.vertcat(th, base), ca.vertcat(dth, dbase)
        Ka, _ = energies(xa, dxa, dth)
        Da, _ = ca.hessian(Ka, dxa)
        Da = ca.substitute(0.5 * (Da + Da.T), base, ca.DM.zeros(2))
        Ja = ca.substitute(ca.jacobian(swing_foot, xa), base, ca.DM.zeros(2))
        kkt = ca.blockcat([[Da, -Ja.T], [Ja, ca.SX.zeros(2, 2)]])
        rhs = ca.vertcat(ca.mtimes(Da, ca.vertcat(dth, 0, 0)), ca.SX.zeros(2))
        # the KKT system is solved numerically (LU with partial pivoting, differentiable):
        # a symbolic solve loses digits when parts are nearly massless (the simplest walker)
        kkt_f = self.impact_kkt = ca.Function("chain_impact_kkt", [th, dth], [kkt, rhs])
        thm, dthm = ca.MX.sym("theta", n), ca.MX.sym("dtheta", n)
        K_m, r_m = kkt_f(thm, dthm)
        for name, solver in (("impact_full", "qr"), ("impact", "lapacklu")):
            # Householder QR, which generates C, for the compiled closed loop; LAPACK's LU
            # in process (the step maps of passive walkers): the same impact to round-off
            sol = ca.solve(K_m, r_m, solver)
            dth_plus, F, v_old = sol[:n], sol[n + 2:], sol[n:n + 2]
            setattr(self, name, ca.Function(f"chain_{name}", [thm, dthm],
                                            [dth_plus, F, v_old], ["theta", "dtheta_minus"],
                                            ["dtheta_plus", "F", "old_stance_foot_v"]))
        # the same impact as equations, for the gait NLP: K (θ̇⁺, base rate, F) = rhs
        dxa_p, Fv = ca.SX.sym("dtheta_a_plus", n + 2), ca.SX.sym("F", 2)
        K_s, r_s = kkt_f(th, dth)
        self.impact_residual = ca.Function(
            "chain_impact_residual", [th, dth, dxa_p, Fv],
            [ca.mtimes(K_s, ca.vertcat(dxa_p, Fv)) - r_s],
            ["theta", "dtheta_minus", "dtheta_a_plus", "F"], ["r"])
        R = ca.DM(self.relabel_matrix())
        self.relabel = ca.Function("chain_relabel", [th, dth],
                                   [ca.mtimes(R, th), ca.mtimes(R, dth)], ["theta", "dtheta"],
                                   ["theta_relabelled", "dtheta_relabelled"])
        self.transition = ca.Function("chain_transition", [thm, dthm],
                                      [ca.mtimes(R, thm), ca.mtimes(R, dth_plus)],
                                      ["theta", "dtheta_minus"], ["theta_plus", "dtheta_plus"])

    def _robot_interface(self) -> None:
        """The names of :class:`gaitopt.model.robot.Robot`, as BipedModel has them: the
        coordinates named by link, the joints by the links they join, the motors of the
        model file (every joint but the ankle when it does not say) and B."""
        spec = self.spec
        self.joint_positions = self.joint_points
        self.name, self.source = spec.name, spec.source
        side = (["stance "] * len(spec.leg) + ([""] if spec.torso else [])
                + ["swing "] * len(spec.leg))
        self.coordinate_names = tuple(f"{w}{k.name}" for w, k in zip(side, spec.links))
        self.joint_names = ("stance ankle",) + tuple(
            f"{a}/{b}" for a, b in zip(self.coordinate_names, self.coordinate_names[1:]))
        self.actuated = spec.actuated or (False,) + (True,) * (self.n - 1)
        _, B = joint_map(self)
        self.input_matrix = B[:, [k for k, on in enumerate(self.actuated) if on]]
        self.joint_matrix = B                      # every joint's torque (motor or not)
        self.joint_angles, _ = joint_map(self)     # φ(θ): the ankle's, then each joint's
        # the coordinates are the links' absolute angles: θ = M x, x = N θ, both I
        self.M = self.N = np.eye(self.n)
        self.R = self.relabel_matrix()
        self.g = spec.g
        self.leg_length, self.total_mass = self.spec.leg_length, self.spec.total_mass
        self.knee_matrix = _knee_matrix(spec)
        x, dx, ddx, u = (ca.SX.sym(k, self.n) for k in ("theta", "dtheta", "ddtheta", "u"))
        Bd = ca.DM(B)
        self.dynamics_residual = ca.Function(
            "chain_dynamics_residual", [x, dx, ddx, u],
            [ca.mtimes(self.mass_matrix(x), ddx) + self.bias(x, dx) + self.gravity(x)
             - ca.mtimes(Bd, u)], ["theta", "dtheta", "ddtheta", "u"], ["r"])
        self.joint_velocity = ca.Function("chain_joint_velocity", [x, dx],
                                          [ca.mtimes(Bd.T, dx)], ["theta", "dtheta"], ["dphi"])

    def scaled(self, e_m: float = 0.0, e_I: float = 0.0, e_l: float = 0.0,
               e_d: float = 0.0) -> "ChainModel":
        """The estimated robot of thesis §4.3 for this chain: every link's m(1+e_m),
        I(1+e_I), l(1+e_l) and COM distance c(1+e_d), the point masses' m(1+e_m)."""
        s = self.spec
        link = lambda k: replace(k, m=k.m * (1 + e_m), I=k.I * (1 + e_I), l=k.l * (1 + e_l),
                                 c=k.c * (1 + e_d))
        est = replace(s, leg=tuple(link(k) for k in s.leg),
                      torso=link(s.torso) if s.torso else None,
                      hip_mass=s.hip_mass * (1 + e_m), foot_mass=s.foot_mass * (1 + e_m))
        return ChainModel(est, self.slope)

    @property
    def key(self) -> tuple:
        """What identifies this robot's dynamics (for caches of estimates)."""
        return ("chain", self.spec, self.slope)

    @property
    def parameter_groups(self) -> tuple[int, int, int, int]:
        """How many entries each quantity of :meth:`parameter_vector` has: masses (the n
        links, the hip's point mass, the feet's), inertias, lengths and COM distances (the
        n links each)."""
        return (self.n + 2, self.n, self.n, self.n)

    def parameter_vector(self) -> np.ndarray:
        """The link parameters a robustness study perturbs: m of the n links (stance foot
        to swing foot), the hip's and the feet's point masses, then I, l and c of the n
        links."""
        links = self.spec.links
        return np.r_[[k.m for k in links], self.spec.hip_mass, self.spec.foot_mass,
                     [k.I for k in links], [k.l for k in links], [k.c for k in links]
                     ].astype(float)

    def dynamics_terms_function(self) -> ca.Function:
        """``dynamics_terms(theta, dtheta, params) -> (D, h, G)`` with
        :meth:`parameter_vector` as an input (g and the slope this robot's): the same
        derivation as the model's own D, h, G, for numeric ``params`` equal to them
        (tested); one compiled law then serves every estimate of a study."""
        n, k = self.n, len(self.spec.leg)
        th, dth, pv = ca.SX.sym("theta", n), ca.SX.sym("dtheta", n), ca.SX.sym("params",
                                                                               4 * n + 2)
        m, I = pv[:n + 2], pv[n + 2:2 * n + 2]
        lc = [(pv[2 * n + 2 + i], pv[3 * n + 2 + i]) for i in range(n)]
        torso = lc[k] if self.spec.torso else None
        swing = lc[n - k:]
        pts, coms = chain_geometry(th, lc[:k], torso, swing)
        coms = list(coms) + [pts[k], pts[-1], ca.SX.zeros(2)]   # hip, swing foot, stance foot
        masses = _Masses(tuple(m[i] for i in range(n + 1)) + (m[n + 1], m[n + 1]),
                         tuple(I[i] for i in range(n)), self.spec.g)
        K = kinetic_energy(coms, th, dth, dth, masses)
        P = potential_energy(coms, masses, self.slope)
        D, h, G = lagrangian_terms(K, P, th, dth)
        return ca.Function("chain_dynamics_terms", [th, dth, pv], [D, h, G],
                           ["theta", "dtheta", "params"], ["D", "h", "G"])

    # ----------------------------------------------------------- geometry
    def omega_sign(self, i: int) -> float:
        """Counter-clockwise angular velocity of link i is -dθ_i for links pointing up
        (stance leg, torso) and +dθ_i for links pointing down (swing leg)."""
        return -1.0 if i < self._n_up else 1.0

    @property
    def _n_up(self) -> int:
        return len(self.spec.leg) + (1 if self.spec.torso else 0)

    def _geometry(self, th, base):
        """Joint points (stance foot, ..., hip, [torso top], ..., swing foot), COM points
        with their masses (links, then point masses), and the links' inertias: the links
        placed by :func:`~gaitopt.model.kinematics.chain_geometry`, as the five-link
        model's are."""
        s = self.spec
        pts, coms = chain_geometry(th, [(k.l, k.c) for k in s.leg],
                                   (s.torso.l, s.torso.c) if s.torso else None,
                                   [(k.l, k.c) for k in reversed(s.leg)], base)
        masses = [lk.m for lk in s.links]
        inert = [lk.I for lk in s.links]
        # point masses: the hip, the swing foot, the stance foot
        coms += [pts[len(s.leg)], pts[-1], base]
        masses += [s.hip_mass, s.foot_mass, s.foot_mass]
        return pts, coms, masses, inert

    def body(self, x, base) -> tuple[list, list, list, list]:
        """The robot as bodies for the floating-base model: joint points (stance foot =
        ``base``, ..., swing foot), the COMs (links, then the hip's and feet's point
        masses), their masses and the links' inertias, at angles ``x`` — symbolic SX."""
        pts, coms, masses, inert = self._geometry(x, base)
        return list(pts), list(coms), list(masses), list(inert)

    def relabel_matrix(self) -> np.ndarray:
        """θ_new = R θ: the legs swap (order reversed) with their angles negated (a link
        pointing down from the hip now points up from the foot); the torso keeps its."""
        return chain_relabel_matrix(self.n, len(self.spec.leg) if self.spec.torso else None)
