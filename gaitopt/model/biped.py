"""The symbolic single-support model of the five-link biped (thesis §2.4.1, eqs. 2.6-2.19).

Everything is derived with CasADi's algorithmic differentiation from the kinetic
and potential energy (eqs. 2.7-2.13); no matrix of the thesis is typed in.  The
model is exposed as named ``casadi.Function`` attributes, in relative angles
q = (q0..q4) unless the name says ``theta``:

    D(q) ddq + h(q, dq) + G(q) = tau                                   (2.19)

where ``h`` is the vector h_q(q, dq) dq and ``tau`` the generalised forces conjugate
to q (tau0 ankle, tau1 stance knee, tau2 stance hip, tau3 swing hip, tau4 swing
knee).  In absolute angles the same torques are T_theta = N^T tau (q = N theta).
"""
from __future__ import annotations

import time

import casadi as ca
import numpy as np

from gaitopt.core.linalg import ldl_solve
from gaitopt.model.impact import build_impact_functions
from gaitopt.model.kinematics import (M_REL, N_REL, POINT_NAMES, body_geometry, centre_of_mass,
                                      chain_relabel_matrix, kinetic_energy, lagrangian_terms,
                                      potential_energy)
from gaitopt.model.params import BipedParams

#: Thesis initial posture of ch. 5 (rad), zero velocity.
THESIS_INITIAL_POSTURE = (-0.1642, 0.1, -0.2642, -0.1642, 0.1)


#: The order of a parameter vector (:func:`parameter_vector`): m, I, l, d of links 1..5.
PARAMETER_NAMES = tuple(f"{k}_{i}" for k in ("m", "I", "l", "d") for i in range(1, 6))


def _relative_terms(q, dq, p, slope: float = 0.0):
    """Geometry, K, P and (D, h, G) in relative angles (eqs. 2.7-2.19) for parameters
    ``p`` (a :class:`BipedParams`, or anything with m, I, l, d, g and total_mass, such as
    :class:`SymbolicParams`)."""
    Mdm = ca.DM(M_REL)
    theta_q, dtheta_q = ca.mtimes(Mdm, q), ca.mtimes(Mdm, dq)
    geo = body_geometry(theta_q, p)
    K = kinetic_energy(geo.coms, q, dq, dtheta_q, p)
    P = potential_energy(geo.coms, p, slope)
    return geo, K, P, lagrangian_terms(K, P, q, dq)


class SymbolicParams:
    """Link parameters as CasADi symbols (a 20-vector in :data:`PARAMETER_NAMES` order) with
    a numeric g: the same AD derivation then gives D, h, G as functions of the parameters,
    so that one compiled controller serves every estimated model."""

    def __init__(self, vector: ca.SX, g: float):
        self.m, self.I, self.l, self.d = (tuple(vector[5 * k + i] for i in range(5))
                                          for k in range(4))
        self.g = float(g)
        self.total_mass = sum(self.m)


def parameter_vector(params: BipedParams) -> np.ndarray:
    """m, I, l, d of links 1..5 as one vector (:data:`PARAMETER_NAMES`)."""
    return np.r_[params.m, params.I, params.l, params.d].astype(float)


def dynamics_terms_function(g: float, slope: float = 0.0) -> ca.Function:
    """``dynamics_terms(q, dq, params) -> (D, h, G)`` of eq. (2.19) with the 20 link
    parameters as an input (:data:`PARAMETER_NAMES`); equal to ``BipedModel(p)``'s
    mass_matrix, bias and gravity for numeric ``p`` (tested)."""
    q, dq, pv = ca.SX.sym("q", 5), ca.SX.sym("dq", 5), ca.SX.sym("params", 20)
    _, _, _, (D, h, G) = _relative_terms(q, dq, SymbolicParams(pv, g), slope)
    return ca.Function("dynamics_terms", [q, dq, pv], [D, h, G], ["q", "dq", "params"],
                       ["D", "h", "G"])


class BipedModel:
    """Named CasADi Functions of the five-link biped for one set of parameters.

    Built once (in well under a second); every attribute below is a
    ``casadi.Function`` with named inputs and outputs:

    single support, relative angles
        ``mass_matrix(q) -> D``, ``bias(q, dq) -> h``, ``gravity(q) -> G``,
        ``forward_dynamics(q, dq, tau) -> ddq``, ``inverse_dynamics(q, dq, ddq) -> tau``,
        ``dynamics_residual(q, dq, ddq, tau) -> r`` (D ddq + h + G - tau),
        ``energy(q, dq) -> V``, ``kinetic_energy(q, dq) -> K``, ``potential_energy(q) -> P``,
        ``swing_foot(q) -> p``, ``swing_foot_velocity(q, dq) -> v``,
        ``joint_positions(q) -> P`` (2 x 6: stance foot, stance knee, hip, torso top,
        swing knee, swing foot), ``com(q) -> c``, ``com_velocity(q, dq) -> v``,
        ``torso_com(q) -> c``, ``stance_force(q, dq, ddq) -> F``;
    absolute angles (eq. 2.15)
        ``mass_matrix_theta(theta) -> D``, ``bias_theta(theta, dtheta) -> h``,
        ``gravity_theta(theta) -> G``, ``q_to_theta(q) -> theta``, ``theta_to_q(theta) -> q``;
    impact and support exchange (:mod:`gaitopt.model.impact`)
        ``impact(q, dq_minus) -> dq_plus``, ``impact_impulse(q, dq_minus) -> F``,
        ``impact_check(q, dq_minus) -> (impulse_normal, old_stance_foot_vy, friction_ratio)``,
        ``relabel(q, dq) -> (q, dq)``, ``transition(q, dq_minus) -> (q_plus, dq_plus)``,
        ``flight_mass_matrix(theta_a) -> D_a``, ``flight_contact_jacobian(theta_a) -> J_a``.
    """

    def __init__(self, params: BipedParams | None = None, slope: float = 0.0, *,
                 name: str = "five-link", source: str = "",
                 actuated: tuple[bool, ...] | None = None):
        t0 = time.perf_counter()
        self.name, self.source = name, source
        self.actuated = tuple(actuated) if actuated else (True,) * 5
        self.params = params if params is not None else BipedParams.thesis()
        self.slope = float(slope)
        p = self.params
        self.M = M_REL.copy()       # theta = M q
        self.N = N_REL.copy()       # q = N theta
        # the chain's support exchange (legs swapped, torso kept) in relative angles: eq. 2.47
        self.R = N_REL @ chain_relabel_matrix(5, torso_index=2) @ M_REL

        self._absolute_angle_terms()

        # ---- relative angles (eq. 2.19): the energies in q, differentiated again
        q = ca.SX.sym("q", 5)
        dq = ca.SX.sym("dq", 5)
        ddq = ca.SX.sym("ddq", 5)
        tau = ca.SX.sym("tau", 5)
        Mdm = ca.DM(self.M)
        theta_q = ca.mtimes(Mdm, q)
        dtheta_q = ca.mtimes(Mdm, dq)
        geo, K, P, (D, h, G) = _relative_terms(q, dq, p, self.slope)
        self.q_to_theta = ca.Function("q_to_theta", [q], [theta_q], ["q"], ["theta"])
        self.mass_matrix = ca.Function("mass_matrix", [q], [D], ["q"], ["D"])
        self.bias = ca.Function("bias", [q, dq], [h], ["q", "dq"], ["h"])
        self.gravity = ca.Function("gravity", [q], [G], ["q"], ["G"])
        # via the sparser absolute-angle form (q = N theta, T_theta = N^T tau) and LDL^T:
        # the same ddq as D^-1 (tau - h - G) (tested), 40% fewer operations
        Ndm = ca.DM(self.N)
        ddq_fd = ca.mtimes(Ndm, ldl_solve(
            self.mass_matrix_theta(theta_q),
            ca.mtimes(Ndm.T, tau) - self.bias_theta(theta_q, dtheta_q)
            - self.gravity_theta(theta_q)))
        self.forward_dynamics = ca.Function("forward_dynamics", [q, dq, tau], [ddq_fd],
                                            ["q", "dq", "tau"], ["ddq"])
        tau_id = ca.mtimes(D, ddq) + h + G
        self.inverse_dynamics = ca.Function("inverse_dynamics", [q, dq, ddq], [tau_id],
                                            ["q", "dq", "ddq"], ["tau"])
        self.dynamics_residual = ca.Function("dynamics_residual", [q, dq, ddq, tau],
                                             [tau_id - tau], ["q", "dq", "ddq", "tau"], ["r"])
        self.kinetic_energy = ca.Function("kinetic_energy", [q, dq], [K], ["q", "dq"], ["K"])
        self.potential_energy = ca.Function("potential_energy", [q], [P], ["q"], ["P"])
        self.energy = ca.Function("energy", [q, dq], [K + P], ["q", "dq"], ["V"])

        self._body_points(q, dq, ddq, geo)

        # ---- impact and support exchange (eqs. 2.28-2.47)
        for name, fn in build_impact_functions(p, self.M, self.R).items():
            setattr(self, name, fn)
        self.point_names = POINT_NAMES
        self._robot_interface()
        self.build_time_s = time.perf_counter() - t0

    def _absolute_angle_terms(self) -> None:
        """D, h, G in absolute angles θ (eq. 2.15)."""
        p = self.params
        th = ca.SX.sym("theta", 5)
        dth = ca.SX.sym("dtheta", 5)
        geo_t = body_geometry(th, p)
        K_t = kinetic_energy(geo_t.coms, th, dth, dth, p)
        P_t = potential_energy(geo_t.coms, p, self.slope)
        D_t, h_t, G_t = lagrangian_terms(K_t, P_t, th, dth)
        self.mass_matrix_theta = ca.Function("mass_matrix_theta", [th], [D_t], ["theta"], ["D"])
        self.bias_theta = ca.Function("bias_theta", [th, dth], [h_t], ["theta", "dtheta"], ["h"])
        self.gravity_theta = ca.Function("gravity_theta", [th], [G_t], ["theta"], ["G"])
        self.theta_to_q = ca.Function("theta_to_q", [th], [ca.mtimes(ca.DM(self.N), th)],
                                      ["theta"], ["q"])

    def _body_points(self, q, dq, ddq, geo) -> None:
        """The swing foot, the joints, the centre of mass, the torso's COM, the stance
        foot's ground reaction, the hip and the torso's angle."""
        p = self.params
        foot = geo.points[5]
        self.swing_foot = ca.Function("swing_foot", [q], [foot], ["q"], ["p"])
        self.swing_foot_velocity = ca.Function("swing_foot_velocity", [q, dq],
                                               [ca.jtimes(foot, q, dq)], ["q", "dq"], ["v"])
        self.joint_positions = ca.Function("joint_positions", [q], [ca.horzcat(*geo.points)],
                                           ["q"], ["P"])
        com = centre_of_mass(geo.coms, p)
        com_v = ca.jtimes(com, q, dq)
        com_a = ca.jtimes(com_v, q, dq) + ca.jtimes(com_v, dq, ddq)
        self.com = ca.Function("com", [q], [com], ["q"], ["c"])
        self.com_velocity = ca.Function("com_velocity", [q, dq], [com_v], ["q", "dq"], ["v"])
        self.torso_com = ca.Function("torso_com", [q], [geo.coms[2]], ["q"], ["c"])
        # Ground reaction at the stance foot: F = m_total (a_com + g e_y) (Newton for the body).
        # (on a slope: in its frame, gravity is g (sin γ, -cos γ))
        grf = p.total_mass * (com_a + ca.vertcat(-p.g * np.sin(self.slope),
                                                 p.g * np.cos(self.slope))
                              if self.slope else com_a + ca.vertcat(0, p.g))
        self.stance_force = ca.Function("stance_force", [q, dq, ddq], [grf],
                                        ["q", "dq", "ddq"], ["F"])
        self.hip = ca.Function("hip", [q], [geo.points[2]], ["q"], ["p"])
        # the torso's absolute angle θ3 = q0 - q1 - q2 from the slope's normal (eq. 2.15)
        self.torso_angle = ca.Function("torso_angle", [q], [q[0] - q[1] - q[2]], ["q"],
                                       ["angle"])

    def _robot_interface(self) -> None:
        """The names of :class:`gaitopt.model.robot.Robot`: q are the joint angles, tau the
        joint torques, the motors as given (by default every joint, the thesis's ankle
        included; RABBIT has none at the ankle); B the columns of I of the motors."""
        self.n = 5
        self.coordinate_names = ("q0", "q1", "q2", "q3", "q4")
        self.joint_names = ("stance ankle", "stance knee", "stance hip", "swing hip",
                            "swing knee")
        self.input_matrix = np.eye(5)[:, [j for j, on in enumerate(self.actuated) if on]]
        self.joint_matrix = np.eye(5)              # joint torques are the generalised forces
        self.g = self.params.g
        self.leg_length, self.total_mass = self.params.leg_length, self.params.total_mass
        self.knee_matrix = np.eye(5)[[1, 4]]       # the knees q1, q4
        x, dx = ca.SX.sym("q", 5), ca.SX.sym("dq", 5)
        self.joint_velocity = ca.Function("joint_velocity", [x, dx], [dx], ["q", "dq"],
                                          ["dphi"])
        self.joint_angles = ca.Function("joint_angles", [x], [x], ["q"], ["phi"])

    def scaled(self, e_m: float = 0.0, e_I: float = 0.0, e_l: float = 0.0,
               e_d: float = 0.0) -> "BipedModel":
        """The estimated robot of thesis §4.3: every link's m(1+e_m), I(1+e_I), l(1+e_l),
        d(1+e_d), on the same slope."""
        return BipedModel(self.params.scaled(e_m, e_I, e_l, e_d), self.slope,
                          name=self.name, source=self.source, actuated=self.actuated)

    @property
    def key(self) -> tuple:
        """What identifies this robot's dynamics (for caches of estimates)."""
        return ("five-link", self.params, self.slope)

    #: How many entries each quantity (m, I, l, d) of :meth:`parameter_vector` has.
    parameter_groups = (5, 5, 5, 5)

    def parameter_vector(self) -> np.ndarray:
        """m, I, l, d of links 1..5 (:func:`parameter_vector`)."""
        return parameter_vector(self.params)

    def dynamics_terms_function(self) -> ca.Function:
        """``dynamics_terms(q, dq, params) -> (D, h, G)`` with :meth:`parameter_vector` as
        an input (:func:`dynamics_terms_function`)."""
        return dynamics_terms_function(self.params.g, self.slope)

    def body(self, x, base) -> tuple[list, list, list, list]:
        """The robot as bodies for the floating-base model (eqs. 2.20, 2.28): joint points
        (stance foot = ``base``, ..., swing foot), the links' COMs, their masses and
        inertias, at coordinates ``x`` (q; θ = M q) — symbolic SX."""
        geo = body_geometry(ca.mtimes(ca.DM(self.M), x), self.params, base)
        return list(geo.points), list(geo.coms), list(self.params.m), list(self.params.I)

    # -------------------------------------------------------------- numerics
    def functions(self) -> dict[str, ca.Function]:
        """All named Functions of the model, by name."""
        return {k: v for k, v in vars(self).items() if isinstance(v, ca.Function)}

    def swing_foot_height(self, q) -> float:
        """Swing-foot height y_e [m] at posture ``q`` (numeric convenience)."""
        return float(self.swing_foot(np.asarray(q, float))[1])

    def summary(self, q=THESIS_INITIAL_POSTURE, dq=None) -> dict:
        """The numbers ``gaitopt model`` prints, as a dictionary."""
        q = np.asarray(q, float)
        dq = np.zeros(5) if dq is None else np.asarray(dq, float)
        D = np.array(self.mass_matrix(q))
        p = self.params
        foot = np.array(self.swing_foot(q)).ravel()
        return {
            "masses_kg": list(p.m),
            "total_mass_kg": p.total_mass,
            "leg_length_m": p.leg_length,
            "q": q.tolist(),
            "energy_J": float(self.energy(q, dq)),
            "potential_energy_J": float(self.potential_energy(q)),
            "swing_foot_m": foot.tolist(),
            "mass_matrix_condition_number": float(np.linalg.cond(D)),
            "build_time_s": self.build_time_s,
        }
