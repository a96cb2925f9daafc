"""Sliding mode designed from its own bound (thesis §4.5.1), and the sampling condition.

With r = ė + 2λe + λ²∫e (4.12) and v̇ = q̈_d − 2λė − λ²e (4.19), the true dynamics read
D ṙ + C r = T − Δ (4.20); with T = T̂ − η tanh(α r) and the nominal term T̂ (4.17), the
Lyapunov function V = ½ rᵀ D r decreases outside the boundary layer
|r_i| < β_i = (1/2α) ln((1 + μ_i)/(1 − μ_i)) as long as μ_i = |Δ_i − T̂_i| / η_i < 1 (4.23).

``eta = "auto"`` makes that hold with a margin, joint by joint:

    η_i = eta_safety · max |Δ_i − T̂_i| + eta_floor,

the maximum taken over

* the **uncertainty set**: every true robot whose parameters the estimate overstates by a
  relative error between 0 and the case's (e_m, e_I, e_l, e_d), per parameter group —
  its 16 corners (D, h, G are linear in the masses and inertias; the corners bound the
  lengths' effect on this biped as well);
* a **tube around the reference**: at each of up to ``EVAL_POINTS`` reference samples,
  the reference state and ``eta_tube_samples`` states with |δq_j| ≤ ``eta_tube_q``,
  |δq̇_j| ≤ ``eta_tube_dq`` (uniform, fixed seed), with v̇ = q̈_d − 2λ δq̇ − λ² δq.

Δ_i − T̂_i is the difference of the true and estimated inverse dynamics at (q, q̇, v̇);
the term C(q, q̇) r of (4.20), which vanishes on the surface, is left out.  v̇ holds the
feedback terms, so the model error grows with the tube: most of it is (D − D̂)(2λ δq̇ +
λ² δq), the inertia error acting on the feedback itself (Slotine and Li's bound).

The torques are held over T_f.  Linearising tanh, the switching term alone changes r over
one period by −T_f α D̂⁻¹ diag(η) r, so the sampled loop is stable only if every
eigenvalue of T_f α D̂⁻¹ diag(η) is below 2.  The **sampling margin** is the bound the
issue names, max over the reference and the joints of T_f α η_i λ_max(D̂⁻¹(q)) (which
must stay below 2); the sharper ``sampling_spectral_radius`` is the largest eigenvalue
itself, over the uncertainty set's robots (the plant's D acts on the switching torque,
not D̂: the estimate-based margin is optimistic by up to 1 + e_m).  A controller file whose
numeric η breaks the condition is refused unless it sets ``allow_sampling_violation =
true``.  With ``eta = "auto"`` a bound that asks for more than the sampling allows is
*capped* at 90 % of the limit of the worst robot in the uncertainty set (``capped``): the
Lyapunov guarantee then no longer holds (some μ_i > 1), and the design says so — unless
``alpha_from_sampling = true``, which lowers α instead (a thicker boundary layer) until the
whole bound fits under the limit.
"""
from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass

import numpy as np

from gaitopt.control.spec import ControllerSpec, Uncertainty
from gaitopt.core.errors import SpecError
from gaitopt.core.gait import Gait
from gaitopt.model.robot import Robot

#: Reference samples at which the bound and the sampling margin are evaluated.
EVAL_POINTS = 120


def _reference_samples(gait: Gait) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    _, idx = gait.unique_grid()
    idx = idx[np.unique(np.linspace(0, len(idx) - 1, min(EVAL_POINTS, len(idx))).astype(int))]
    return gait.q[idx], gait.dq[idx], gait.ddq[idx]


def uncertainty_corners(true_model: Robot, uncertainty: Uncertainty) -> list[Robot]:
    """The 16 corner robots of the uncertainty set: the estimate
    p(1 + e) over-states each group by (1 + e)/(1 + ε) − 1, ε ∈ {0, e} per group.  Built
    once per (parameters, errors) in a process: closed loops of the same case share them."""
    e = (uncertainty.e_m, uncertainty.e_I, uncertainty.e_l, uncertainty.e_d)
    if not any(e):
        return [true_model]
    return list(_corners(_Keyed(true_model), e))


class _Keyed:
    """A robot compared and hashed by its ``key`` (its dynamics), for the corners' cache."""

    def __init__(self, robot: Robot):
        self.robot = robot

    def __hash__(self) -> int:
        return hash(self.robot.key)

    def __eq__(self, other) -> bool:
        return isinstance(other, _Keyed) and self.robot.key == other.robot.key


@functools.lru_cache(maxsize=16)
def _corners(robot: _Keyed, e: tuple) -> tuple[Robot, ...]:
    e = np.array(e)
    return tuple(robot.robot.scaled(*((1 + e) / (1 + e * np.array(pick)) - 1))
                 for pick in itertools.product((0, 1), repeat=4))


def model_error_bound(spec: ControllerSpec, corners: list[Robot], estimated: Robot,
                      gait: Gait) -> np.ndarray:
    """max |Δ_i − T̂_i| over the uncertainty set and the tube [N m], per joint."""
    q_d, dq_d, ddq_d = _reference_samples(gait)
    n, S, dof = len(q_d), spec.eta_tube_samples, estimated.n
    rng = np.random.default_rng(20261215)
    dq_off = rng.uniform(-1, 1, (n, S, dof)) * spec.eta_tube_q
    ddq_off = rng.uniform(-1, 1, (n, S, dof)) * spec.eta_tube_dq
    dq_off[:, 0], ddq_off[:, 0] = 0.0, 0.0              # the reference itself
    lam = spec.lam
    Q = (q_d[:, None, :] + dq_off).reshape(-1, dof).T
    DQ = (dq_d[:, None, :] + ddq_off).reshape(-1, dof).T
    VDOT = (ddq_d[:, None, :] - 2 * lam * ddq_off - lam ** 2 * dq_off).reshape(-1, dof).T
    tau_hat = np.array(estimated.inverse_dynamics(Q, DQ, VDOT))
    worst = np.zeros(dof)
    for robot in corners:
        delta = np.array(robot.inverse_dynamics(Q, DQ, VDOT)) - tau_hat
        worst = np.maximum(worst, np.abs(delta).max(axis=1))
    return worst


@dataclass(frozen=True)
class SMCDesign:
    """η and what it was designed from.

    Attributes:
        eta: the switching gains used [N m], per joint.
        model_error_bound: max |Δ_i − T̂_i| over the uncertainty set and the tube [N m]
            (None for numbers given in the file).
        eta_bound: what the bound asks for, safety · bound + floor [N m] (None likewise).
        capped: η was lowered to the sampling limit (auto only).
        mu: μ_i = bound_i / η_i (the guarantee needs μ_i < 1).
        boundary_layer: β_i = ln((1 + μ_i)/(1 − μ_i)) / (2α), inf where μ_i >= 1.
        tube: (eta_tube_q, eta_tube_dq) of the bound [rad, rad/s].
        alpha: the boundary-layer steepness used [s/rad] (the file's, or with
            ``alpha_from_sampling`` the steepest the sampling condition allows for η).
    """

    eta: np.ndarray
    model_error_bound: np.ndarray | None
    eta_bound: np.ndarray | None
    capped: bool
    mu: np.ndarray | None
    boundary_layer: np.ndarray | None
    tube: tuple[float, float]
    alpha: float = 0.2

    def as_dict(self) -> dict:
        f = lambda a: None if a is None else [float(v) for v in a]
        return {"eta": f(self.eta), "model_error_bound": f(self.model_error_bound),
                "eta_bound": f(self.eta_bound), "capped": self.capped, "mu": f(self.mu),
                "boundary_layer": f(self.boundary_layer), "tube": list(self.tube),
                "alpha": self.alpha}


def boundary_layer(mu: np.ndarray, alpha: float) -> np.ndarray:
    """β_i = (1/2α) ln((1 + μ_i)/(1 − μ_i)) of §4.5.1 (inf where μ_i >= 1)."""
    mu = np.asarray(mu, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        beta = np.log((1 + mu) / (1 - mu)) / (2 * alpha)
    return np.where(mu < 1, beta, np.inf)


def design_smc(spec: ControllerSpec, true_model: Robot, estimated: Robot,
               gait: Gait, uncertainty: Uncertainty | None = None,
               corners: list[Robot] | None = None) -> SMCDesign | None:
    """η of a sliding-mode controller: the file's numbers, or for ``"auto"`` the bound
    design, capped at 90 % of the sampling limit of every robot in the uncertainty set
    (``corners``, default :func:`uncertainty_corners`); None for computed torque."""
    if spec.kind != "smc":
        return None
    tube = (spec.eta_tube_q, spec.eta_tube_dq)
    if not isinstance(spec.eta, str):
        return SMCDesign(spec.eta_vector(estimated.n), None, None, False, None, None, tube,
                         spec.alpha)
    corners = corners or uncertainty_corners(true_model, uncertainty or spec.uncertainty)
    bound = model_error_bound(spec, corners, estimated, gait)
    wanted = spec.eta_safety * bound + spec.eta_floor
    worst = max(_lambda_max_inv(robot, gait) for robot in [estimated, *corners])
    alpha = spec.alpha
    if spec.alpha_from_sampling:     # trade the layer's thickness for the whole bound
        alpha = min(alpha, 0.9 * 2 / (spec.control_period * float(wanted.max()) * worst))
    limit = 0.9 * 2 / (spec.control_period * alpha * worst)
    eta = np.minimum(wanted, limit)
    mu = bound / eta
    return SMCDesign(eta, bound, wanted, bool(np.any(wanted > limit * (1 + 1e-12))), mu,
                     boundary_layer(mu, alpha), tube, alpha)


def resolve_eta(spec: ControllerSpec, true_model: Robot, estimated: Robot,
                gait: Gait, uncertainty: Uncertainty | None = None) -> np.ndarray | None:
    """η [N m] per joint (see :func:`design_smc`); None for computed torque."""
    design = design_smc(spec, true_model, estimated, gait, uncertainty)
    return None if design is None else design.eta


def _lambda_max_inv(model: Robot, gait: Gait) -> float:
    """max over the reference of λ_max(D⁻¹(q))."""
    q_d, _, _ = _reference_samples(gait)
    return max(1.0 / float(np.linalg.eigvalsh(np.array(model.mass_matrix(q)))[0]) for q in q_d)


def sampling_margin(spec: ControllerSpec, estimated: Robot, gait: Gait,
                    eta: np.ndarray, plants: list[Robot] | None = None
                    ) -> dict[str, float]:
    """``margin`` = max_{t, i} T_f α η_i λ_max(D̂⁻¹(q_d(t))) and ``spectral_radius`` =
    max over t and the ``plants`` (default: the estimate) of λ_max(T_f α D⁻¹ diag(η));
    both must stay below 2."""
    q_d, _, _ = _reference_samples(gait)
    eta = np.asarray(eta, float)
    k = spec.control_period * spec.alpha
    margin = k * float(eta.max()) * _lambda_max_inv(estimated, gait)
    s = np.sqrt(eta)                        # D⁻¹ diag(η) ~ diag(√η) D⁻¹ diag(√η), SPD
    radius = 0.0
    for robot in plants or [estimated]:
        for q in q_d:
            Dinv = np.linalg.inv(np.array(robot.mass_matrix(q)))
            radius = max(radius, k * float(np.linalg.eigvalsh(s[:, None] * Dinv
                                                              * s[None, :])[-1]))
    return {"margin": margin, "spectral_radius": radius}


def check_sampling(spec: ControllerSpec, margin: dict | None) -> None:
    """Refuse a numeric η that breaks the sampling condition, unless the file allows it
    (an ``"auto"`` η is capped below it)."""
    if margin is None or margin["margin"] < 2 or spec.allow_sampling_violation:
        return
    raise SpecError(
        f"η breaks the sampling condition: T_f α η_i λ_max(D̂⁻¹) reaches "
        f"{margin['margin']:.2f} (must stay below 2; the sharper spectral radius is "
        f"{margin['spectral_radius']:.2f}); lower eta (or eta_safety), shorten "
        "control_period or lower alpha, or set allow_sampling_violation = true",
        source=spec.source, key="controller.eta")
