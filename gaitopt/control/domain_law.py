"""The control law of one domain of a cycle: input-output linearisation of the domain's
outputs through its constrained dynamics, on the controller's (estimated) model.

In a domain with contact set C the constrained dynamics are affine in the motors' torques
u (:meth:`FloatingModel.forward_dynamics`, one KKT solve with two right-hand sides)::

    z̈ = F(z, ż) + G(z) u

and so are any outputs' second derivatives, ÿ = a + A u.  The law asks for ÿ = v and solves
for u over the domain's motors:

* **computed torque** (``ctc``, thesis 4.4-4.9 in every domain): y = H x − H x_d(τ), the
  reference of the domain in its own time τ; v = −2λ ẏ − λ² y.  In single support on the
  stance foot H = I and A = D̂⁻¹B, so u = B⁻¹(D̂(ẍ_d − 2λė − λ²e) + ĥ + Ĝ): the thesis's
  law exactly;
* **sliding mode** (``smc``, 4.12-4.17): the same nominal term, r = ẏ + 2λ y + λ² ∫y, and
  the switching torque −η tanh(α r) on the outputs' coordinates (Hᵀ, through B⁺);
* **HZD** (``hzd_io``): y = H_a x − h_d(θ(z)), virtual constraints of a phase variable
  that grows through the domain (in contact: the hip's horizontal distance from the
  contact foot; in flight: the centre of mass's horizontal position, which is ballistic),
  h_d a polynomial fit of the reference's joint angles over θ; v = −(K_D/ε) ẏ −
  (K_P/ε²) y (Chevallereau, Westervelt and Grizzle's running controller: in flight the
  virtual constraints bring the legs to the landing posture).

Which outputs (:func:`domain_outputs`): in flight the joint angles of the motors there (an
ankle motor has nothing to push on); in a contact domain as many coordinates as the
domain has degrees of freedom, chosen by QR with column pivoting of the contacts' null
space at the domain's middle (single support on one foot: every coordinate; double
support: three of five for a five-link robot).

**Double support's redundancy**: more motors than degrees of freedom, and the torques
that differ by an element of A's null space give the same motion and different contact
forces.  The law takes the torques nearest the reference's (which the NLP chose inside the
friction cones), u = u_d + Aᵀ(AAᵀ)⁻¹(v − a − A u_d): on the reference it reproduces the
reference's split of the weight between the feet; off it, the least change of torque
that gives the outputs' accelerations.  The contact forces that follow are checked
against the cones by the loop, not optimised.  (Where A is square — single support,
flight — u is the same with or without u_d.)
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.linalg

from gaitopt.core.cycle_gait import DomainGait, ident
from gaitopt.core.errors import SpecError
from gaitopt.control.domain_dynamics import affine_dynamics, is_pinned
from gaitopt.model.floating import FloatingModel

#: Degree of an HZD domain's virtual-constraint polynomials.
HZD_DEGREE = 10


@dataclass(frozen=True)
class DomainOutputs:
    """What one domain's law controls.

    Attributes:
        H: (k, n) the outputs' rows on the robot's coordinates x.
        motors: the motors (columns of B) the law uses in the domain.
        phase: "time" (a time reference), "hip" or "com" (an HZD phase variable).
        theta: (θ at the domain's start, at its end) of the phase variable.
        coefficients: (k, degree + 1) the virtual constraints' polynomial in
            s = (θ − θ_start)/(θ_end − θ_start), highest power first (HZD only).
        fit_error: the largest |H x_d − h_d(θ_d)| over the reference [rad] (HZD only).
    """

    H: np.ndarray
    motors: tuple[int, ...]
    phase: str
    theta: tuple[float, float] = (0.0, 1.0)
    coefficients: np.ndarray | None = None
    fit_error: float = 0.0


def active_motors(robot, contacts: tuple[str, ...]) -> tuple[int, ...]:
    """The motors that can act in a domain: all, but an ankle motor only while the stance
    foot is on the ground (the cycle NLP's rule)."""
    m = robot.input_matrix.shape[1]
    if robot.actuated[0] and "stance_foot" not in contacts:
        return tuple(range(1, m))
    return tuple(range(m))


def _joint_rows(robot, motors: tuple[int, ...]) -> np.ndarray:
    """The joint angles the motors drive, as rows on x (φ = Bᵀ-rows: ∂φ/∂x)."""
    joints = [j for j, on in enumerate(robot.actuated) if on]
    return np.asarray(robot.joint_matrix, float).T[[joints[k] for k in motors]]


def _dof_rows(fm: FloatingModel, d: DomainGait) -> np.ndarray:
    """Rows of x that parameterise the domain's motion best (module docstring)."""
    n, nf = fm.n, fm.nf
    mid = len(d.t) // 2
    rows = fm.contact_rows(d.contacts)
    J = np.vstack([np.array(fm.contact_jacobian(d.z[mid]))[rows].reshape(-1, nf),
                   fm.lock_rows(d.locks)])
    N = scipy.linalg.null_space(J) if len(J) else np.eye(nf)
    Nx = N[:n]
    k = np.linalg.matrix_rank(Nx)
    _, _, piv = scipy.linalg.qr(Nx.T, pivoting=True)
    return np.eye(n)[np.sort(piv[:k])]


def _phase_value(fm: FloatingModel, robot, phase: str, z, contacts):
    """θ(z): the hip's horizontal distance from the contact foot, or the COM's x."""
    if phase == "com":
        return fm.com(z)[0]
    foot = fm.feet(z)[:, 0 if "stance_foot" in contacts else 1]
    x = z[:fm.n]
    hip = robot.hip(x)[0] + z[fm.n]
    return hip - foot[0]


def domain_outputs(kind: str, robot, fm: FloatingModel, d: DomainGait) -> DomainOutputs:
    """The outputs of one domain for a law ``kind`` (module docstring); SpecError when the
    robot's motors there are too few for them."""
    motors = active_motors(robot, d.contacts)
    if kind == "hzd_io" or not d.contacts:
        H = _joint_rows(robot, tuple(k for k in motors
                                     if not (robot.actuated[0] and k == 0)))
    else:
        H = _dof_rows(fm, d)
    if len(H) > len(motors):
        raise SpecError(f"{kind} in domain {d.name!r} controls {len(H)} coordinates with "
                        f"{len(motors)} motors: {robot.name} is underactuated there; use "
                        "an hzd_io controller, or a model file with every joint actuated",
                        key="controller.kind")
    if kind != "hzd_io":
        return DomainOutputs(H, motors, "time")
    phase = "com" if not d.contacts else "hip"
    zs = ca.SX.sym("z", fm.nf)
    theta_fn = ca.Function("theta", [zs], [_phase_value(fm, robot, phase, zs, d.contacts)])
    theta = np.array(theta_fn(d.z.T)).ravel()
    if not np.all(np.diff(theta) > 0):
        raise SpecError(f"hzd_io: domain {d.name!r}'s phase variable ({phase}) does not grow "
                        "through the reference; no virtual constraints of it",
                        key="controller.kind")
    s = (theta - theta[0]) / (theta[-1] - theta[0])
    Y = d.z[:, :fm.n] @ H.T
    coef = np.array([np.polyfit(s, Y[:, j], HZD_DEGREE) for j in range(len(H))])
    fit = np.array([np.polyval(c, s) for c in coef]).T
    return DomainOutputs(H, motors, phase, (float(theta[0]), float(theta[-1])), coef,
                         float(np.abs(fit - Y).max()))


def _outputs(fm, robot, d, out: DomainOutputs, ref, z, dz, F, G, theta_entry=None):
    """y, ẏ, a, A of the domain's outputs (ÿ = a + A u); ``ref`` = (z_d, ż_d, z̈_d).
    A flight's phase variable (the COM's x) is measured from its value at the domain's
    entry, ``theta_entry`` (the hip's, in contact, from the contact foot: shift-free)."""
    n = fm.n
    H = ca.DM(out.H)
    if out.phase == "time":
        zd, dzd, ddzd = ref[:3]
        y = ca.mtimes(H, z[:n] - zd[:n])
        dy = ca.mtimes(H, dz[:n] - dzd[:n])
        return y, dy, ca.mtimes(H, F[:n] - ddzd[:n]), ca.mtimes(H, G[:n, :])
    th0, th1 = out.theta
    theta = _phase_value(fm, robot, out.phase, z, d.contacts)
    if out.phase == "com":
        theta = theta - theta_entry + th0
    s = (theta - th0) / (th1 - th0)
    hd = ca.vertcat(*[sum(float(c) * s ** (len(row) - 1 - p) for p, c in enumerate(row))
                      for row in out.coefficients])
    y = ca.mtimes(H, z[:n]) - hd
    Jy = ca.jacobian(y, z)
    dy = ca.mtimes(Jy, dz)
    a = ca.mtimes(Jy, F) + ca.jtimes(dy, z, dz)
    return y, dy, a, ca.mtimes(Jy, G)


def _blend(tau, T_b: float, e0, de0):
    """b, ḃ, b̈ of the post-reset correction b(τ) = (e0 + ė0 τ) w(τ/T_b), w the quintic
    from 1 to 0 with w' = w'' = 0 at both ends (zero from T_b on; none if T_b = 0)."""
    if T_b <= 0:
        zero = ca.SX.zeros(e0.shape[0])
        return zero, zero, zero
    sg = ca.fmin(tau / T_b, 1.0)
    w = 1 - 10 * sg ** 3 + 15 * sg ** 4 - 6 * sg ** 5
    w1 = (-30 * sg ** 2 + 60 * sg ** 3 - 30 * sg ** 4) / T_b
    w2 = (-60 * sg + 180 * sg ** 2 - 120 * sg ** 3) / T_b ** 2
    p = e0 + de0 * tau
    return p * w, de0 * w + p * w1, 2 * de0 * w1 + p * w2


def domain_law(kind: str, robot_est, fm_est: FloatingModel, d: DomainGait,
               out: DomainOutputs, torque_limit: float = float("inf"),
               blend: float = 0.0) -> ca.Function:
    """``law_<domain>(z, dz, s, z_d, dz_d, ddz_d, u_d, tau, offset, gains) -> (u, ds, y,
    dy)`` on the estimated model (the reference's sample at the period's start; hzd_io
    reads u_d only): the torques of every motor (zero where the domain has none), the SMC
    integral's rate, the outputs' errors y and ẏ; ``gains`` as
    :func:`gaitopt.control.laws.gain_vector` (λ, α, η_0..; hzd_io: K_P, K_D, ε, ...).

    ``offset`` = (y, ẏ, θ) at the domain's start (θ: the COM's x, a flight's phase origin):
    with ``blend`` > 0 the law drives y to the
    correction b(τ) (:func:`_blend`, over the first ``blend`` seconds) instead of to 0, so
    that the error a reset leaves is removed smoothly rather than by a torque step (Morris
    and Grizzle's correction of the virtual constraints after an impact); y itself is the
    true error, and the tracking metric is of it."""
    nf, m = fm_est.nf, fm_est.input_matrix.shape[1]
    k = len(out.H)
    z, dz = ca.SX.sym("z", nf), ca.SX.sym("dz", nf)
    s_int, tau = ca.SX.sym("s", k), ca.SX.sym("tau")
    offset = ca.SX.sym("offset", 2 * k + 1)
    ref = [ca.SX.sym(name, nf) for name in ("z_d", "dz_d", "ddz_d")] + [ca.SX.sym("u_d", m)]
    gains = ca.SX.sym("gains", 2 + robot_est.n)
    b, db, ddb = _blend(tau, blend, offset[:k], offset[k:2 * k])
    n = robot_est.n
    B = np.asarray(robot_est.input_matrix, float)[:, list(out.motors)]
    thesis = (out.phase == "time" and is_pinned(d.contacts, d.locks) and k == n
              and np.allclose(out.H, np.eye(n)) and B.shape == (n, n))
    if thesis:                               # the thesis's law itself (4.4, 4.9)
        x, dx = z[:n], dz[:n]
        y, dy = x - ref[0][:n], dx - ref[1][:n]
        lam = gains[0]
        tau_hat = (ca.mtimes(robot_est.mass_matrix(x),
                             ref[2][:n] + ddb - 2 * lam * (dy - db) - lam ** 2 * (y - b))
                   + robot_est.bias(x, dx) + robot_est.gravity(x))
        ua = ca.mtimes(ca.DM(np.linalg.inv(B)), tau_hat)
    else:
        F, G = affine_dynamics(robot_est, fm_est, d.contacts, d.locks, z, dz)
        y, dy, a, A = _outputs(fm_est, robot_est, d, out, ref, z, dz, F, G, offset[2 * k])
        A = A[:, list(out.motors)]
        if kind == "hzd_io":
            kp, kd, eps = gains[0], gains[1], gains[2]
            v = ddb - kd / eps * (dy - db) - kp / eps ** 2 * (y - b)
        else:
            lam = gains[0]
            v = ddb - 2 * lam * (dy - db) - lam ** 2 * (y - b)
        u_ref = ref[3][list(out.motors)]
        rhs = v - a - ca.mtimes(A, u_ref)
        ua = u_ref + (ca.solve(A, rhs) if k == len(out.motors) else ca.mtimes(
            A.T, ca.solve(ca.mtimes(A, A.T), rhs)))
    if kind == "smc":
        alpha, eta = gains[1], gains[2:]
        Habs = np.abs(out.H)
        eta_out = ca.mtimes(ca.DM(Habs / Habs.sum(axis=1, keepdims=True)), eta)
        r = (dy - db) + 2 * gains[0] * (y - b) + gains[0] ** 2 * s_int
        ua = ua - ca.mtimes(ca.DM(np.linalg.pinv(B) @ out.H.T), eta_out * ca.tanh(alpha * r))
    if np.isfinite(torque_limit):
        ua = ca.fmin(ca.fmax(ua, -torque_limit), torque_limit)
    u = ca.SX.zeros(m)
    for j, mot in enumerate(out.motors):
        u[mot] = ua[j]
    return ca.Function(f"law_{ident(d.name)}",
                       [z, dz, s_int, *ref, tau, offset, gains], [u, y - b, y, dy],
                       ["z", "dz", "s", "z_d", "dz_d", "ddz_d", "u_d", "tau", "offset",
                        "gains"], ["u", "ds", "y", "dy"], {"cse": True})
