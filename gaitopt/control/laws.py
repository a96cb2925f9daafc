"""Computed-torque and sliding-mode control (thesis ch. 4) as named CasADi Functions.

Both laws are built on the *estimated* model, ``params.scaled(e_m, e_I, e_l, e_d)``
(§4.3: the estimated D̂, ĥ, Ĝ are exactly the model with scaled parameters).

Computed torque (4.4), (4.7), (4.9)::

    tau = D̂(q) u + ĥ(q, dq) + Ĝ(q),   u = ddq_d - K_D ė - K_P e,   K_D = 2λ, K_P = λ²

Sliding mode with the integral surface (4.12), nominal term (4.17) and tanh boundary
layer (4.15)::

    r = ė + 2λ e + λ² z,   z' = e  (z = ∫ e dt, a controller state)
    tau = D̂ (ddq_d - 2λ ė - λ² e) + ĥ + Ĝ - η tanh(α r)

Without the switching term (η = 0) the sliding-mode law *is* computed torque with gain λ:
the nominal term makes ṙ = 0, i.e. ë + 2λė + λ²e = 0.  η is not given in the thesis;
:mod:`gaitopt.control.smc_design` designs it from the bound of §4.5.1.  The gains (λ, α,
η) are an input of the compiled laws (:func:`parametric_law`).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from gaitopt.control.spec import ControllerSpec
from gaitopt.core.gait import Gait
from gaitopt.core.errors import SpecError
from gaitopt.hzd.virtual_constraints import virtual_constraints
from gaitopt.model.robot import Robot

# ------------------------------------------------------------------ laws


def gain_names(n: int) -> tuple[str, ...]:
    """The runtime gains every compiled law of a robot with ``n`` coordinates takes: λ, α,
    η_0..η_{n-1} (CTC reads λ only)."""
    return ("lambda", "alpha") + tuple(f"eta_{i}" for i in range(n))


#: The five-link robot's gains: λ, α, η_0..η_4.
GAIN_NAMES = gain_names(5)


def gain_vector(spec: ControllerSpec, eta: np.ndarray | None = None, n: int = 5
                ) -> np.ndarray:
    """The ``gains`` input of :func:`parametric_law` for a controller and its η [N m]
    (by default the file's η when it gives numbers; ``hzd_io``: K_P, K_D, ε, then zeros)
    on a robot of ``n`` coordinates.  Raises SpecError when the file gives η for another
    number of joints."""
    if spec.kind == "hzd_io":
        return np.r_[spec.kp, spec.kd, spec.epsilon, np.zeros(n - 1)]
    if eta is None:          # the file's numbers; none (auto, or CTC): zeros
        given = spec.eta_vector(n)
        eta = np.zeros(n) if given is None else given
    return np.r_[spec.lam, spec.alpha, np.asarray(eta, float)]


#: Why an hzd_io controller is refused (the commands check it before any work).
HZD_NEEDS_GAIT = ("an hzd_io controller needs an HZD gait (gaitopt optimize of a kind = "
                  "\"hzd\" problem, e.g. hzd-rabbit)")
ZERO_TORQUE_NOT_IN_STUDIES = (
    "a zero_torque controller does not run in robustness studies (a study's samples are "
    "errors of the controller's model, and zero torque uses none); study ctc or smc "
    "controllers")
HZD_NOT_IN_STUDIES = ("an hzd_io controller does not run in robustness studies (a study's "
                      "estimates enter a computed-torque or sliding-mode law at run time); "
                      "study ctc or smc controllers")


def check_actuation(robot: Robot, spec: ControllerSpec) -> None:
    """Refuse a controller the robot's motors cannot realise: computed torque and sliding
    mode command every coordinate (the stance ankle included), ``hzd_io`` every joint but
    the ankle (it applies none there); ``zero_torque`` any robot."""
    if spec.kind == "zero_torque":
        return
    if spec.kind == "hzd_io":
        if not all(robot.actuated[1:]):
            idle = [j for j, on in zip(robot.joint_names[1:], robot.actuated[1:]) if not on]
            raise SpecError(f"hzd_io needs a motor at every joint but the ankle; "
                            f"{robot.name} has none at {', '.join(idle)}",
                            source=spec.source, key="controller.kind")
        return
    if not all(robot.actuated):
        idle = [j for j, on in zip(robot.joint_names, robot.actuated) if not on]
        raise SpecError(f"{spec.kind} commands every coordinate, but {robot.name} has no "
                        f"motor at {', '.join(idle)}: solve its gait with every joint "
                        "actuated (nlp.actuated = all true) or give the model file "
                        "actuated = all true", source=spec.source, key="controller.kind")


def parametric_law(kind: str, estimated: Robot, torque_limit: float = float("inf"),
                   runtime_model: bool = False, hzd: dict | None = None) -> ca.Function:
    """The control law on the estimated model with its gains as an input (so that one
    compiled closed loop serves every λ, α and η):

    ``ctc(q, dq, q_d, dq_d, ddq_d, gains) -> tau``:
        tau = D̂ (ddq_d - 2λ ė - λ² e) + ĥ + Ĝ  (4.4), (4.7), (4.9);
    ``smc(q, dq, z, q_d, dq_d, ddq_d, gains) -> (tau, dz, r)``:
        r = ė + 2λ e + λ² z (4.12), tau = D̂ (ddq_d - 2λ ė - λ² e) + ĥ + Ĝ - η tanh(α r)
        (4.17), (4.15); dz = e is the integral state's rate.

    ``zero_torque(q, dq, gains) -> tau``: τ = 0 (a passive walker).

    ``hzd_io(q, dq, gains) -> tau``: the input-output linearising law of an HZD gait's
        virtual constraints (``hzd``: its alpha, theta_plus, theta_minus, degree) on the
        estimated model, τ0 = 0 (:mod:`gaitopt.hzd.virtual_constraints`).

    With ``runtime_model`` the estimated robot's link parameters are a last input
    ``model`` as well (its ``parameter_vector()`` order: the five-link robot's 20; g stays
    the estimated model's): one compiled law then serves every estimate of a robustness
    study.

    Any robot of n coordinates (``estimated.n``) takes CTC and SMC: q, dq, z, the
    reference and tau have n rows, the gains 2 + n.
    """
    n = estimated.n
    q, dq, z = ca.SX.sym("q", n), ca.SX.sym("dq", n), ca.SX.sym("z", n)
    qd, dqd, ddqd = ca.SX.sym("q_d", n), ca.SX.sym("dq_d", n), ca.SX.sym("ddq_d", n)
    gains = ca.SX.sym("gains", len(gain_names(n)))
    if kind == "zero_torque":
        if runtime_model:
            raise SpecError(ZERO_TORQUE_NOT_IN_STUDIES, key="controller.kind")
        return ca.Function("zero_torque", [q, dq, gains], [ca.SX.zeros(n)],
                           ["q", "dq", "gains"], ["tau"])
    if kind == "hzd_io":
        if runtime_model:
            raise SpecError(HZD_NOT_IN_STUDIES, key="controller.kind")
        if hzd is None:
            raise SpecError(HZD_NEEDS_GAIT, key="controller.kind")
        vc = virtual_constraints(estimated, int(hzd["degree"]))
        tau = vc.io_law(q, dq, ca.DM(np.asarray(hzd["alpha"], float)),
                        ca.DM([hzd["theta_plus"], hzd["theta_minus"]]), gains[:3])
        lim = torque_limit
        tau = tau if not np.isfinite(lim) else ca.fmin(ca.fmax(tau, -lim), lim)
        return ca.Function("hzd_io", [q, dq, gains], [tau], ["q", "dq", "gains"], ["tau"])
    lam, alpha, eta = gains[0], gains[1], gains[2:]
    e, de = q - qd, dq - dqd
    extra, extra_names = [], []
    if runtime_model:
        pv = ca.SX.sym("model", len(estimated.parameter_vector()))
        D, h, G = estimated.dynamics_terms_function()(q, dq, pv)
        extra, extra_names = [pv], ["model"]
    else:
        D, h, G = estimated.mass_matrix(q), estimated.bias(q, dq), estimated.gravity(q)
    tau_hat = ca.mtimes(D, ddqd - 2 * lam * de - lam ** 2 * e) + h + G

    def sat(tau):
        lim = torque_limit
        return tau if not np.isfinite(lim) else ca.fmin(ca.fmax(tau, -lim), lim)

    if kind == "ctc":
        return ca.Function("ctc", [q, dq, qd, dqd, ddqd, gains, *extra], [sat(tau_hat)],
                           ["q", "dq", "q_d", "dq_d", "ddq_d", "gains", *extra_names],
                           ["tau"])
    r = de + 2 * lam * e + lam ** 2 * z
    tau = tau_hat - eta * ca.tanh(alpha * r)
    return ca.Function("smc", [q, dq, z, qd, dqd, ddqd, gains, *extra], [sat(tau), e, r],
                       ["q", "dq", "z", "q_d", "dq_d", "ddq_d", "gains", *extra_names],
                       ["tau", "dz", "r"])


def control_law(spec: ControllerSpec, estimated: Robot, eta: np.ndarray | None = None
                ) -> ca.Function:
    """The control law with the controller's gains fixed, as a Function of the reference
    (a robot supplies its own):

    ``ctc(q, dq, q_d, dq_d, ddq_d) -> tau`` or
    ``smc(q, dq, z, q_d, dq_d, ddq_d) -> (tau, dz, r)``.
    """
    law = parametric_law(spec.kind, estimated, spec.torque_limit)
    ins = [ca.SX.sym(law.name_in(i), law.size_in(i)) for i in range(law.n_in() - 1)]
    outs = law(*ins, ca.DM(gain_vector(spec, eta, estimated.n)))
    outs = outs if isinstance(outs, (list, tuple)) else [outs]
    return ca.Function(spec.kind, ins, list(outs), law.name_in()[:-1], law.name_out())


def reference_function(gait: Gait) -> ca.Function:
    """``reference(t) -> (q_d, dq_d, ddq_d)`` from a Gait, a linear CasADi interpolant on
    the gait's time grid (held constant after the end of the step); codegen-able.  An NLP
    gait carries its collocation interpolants on a 10x finer grid, which is used instead."""
    if "t_fine" in gait.info:
        tt = np.asarray(gait.info["t_fine"], float)
        arrays = [gait.info[k] for k in ("q_fine", "dq_fine", "ddq_fine")]
        idx = np.nonzero(np.r_[tt[1:] > tt[:-1], True])[0]
        tt = tt[idx]
    else:
        tt, idx = gait.unique_grid()
        arrays = [gait.q, gait.dq, gait.ddq]
    tt = tt - tt[0]
    t = ca.MX.sym("t")
    tc = ca.fmin(ca.fmax(t, 0.0), tt[-1])
    outs = []
    for name, arr in zip(("q_d", "dq_d", "ddq_d"), arrays):
        data = np.asarray(arr)[idx]
        lut = ca.interpolant(f"ref_{name}", "linear", [tt], data.ravel(order="C").tolist())
        outs.append(lut(tc))
    return ca.Function("reference", [t], outs, ["t"], ["q_d", "dq_d", "ddq_d"])


def reference_ground_contact(gait: Gait, model: Robot, end_fraction: float = 0.02,
                             stairs=None) -> dict | None:
    """Where the reference's swing foot comes back to the ground before the step's end
    (after it has lifted, and before the last ``end_fraction`` of the step), on the finest
    grid the gait carries: ``{"t", "height"}`` of its lowest such point, or None.  A walker
    that tracks such a reference touches the ground mid-swing: a scuff.  With ``stairs``
    (:class:`~gaitopt.control.stairs.Stairs`) heights are above the tread under the foot."""
    fine = "q_fine" in gait.info and "t_fine" in gait.info
    t = np.asarray(gait.info["t_fine"] if fine else gait.t, float)
    q = np.asarray(gait.info["q_fine"] if fine else gait.q, float)
    foot = np.array(model.swing_foot(q.T))
    y = foot[1] - (0.0 if stairs is None else stairs.ground(0.0, foot[0]))
    lifted = np.nonzero(y > 0)[0]
    if not len(lifted):
        return {"t": float(t[0]), "height": float(y.max())}
    t_end = t[0] + (1 - end_fraction) * (t[-1] - t[0])
    sel = np.arange(len(t)) > lifted[0]
    sel &= t < t_end
    if not sel.any() or y[sel].min() > 0:
        return None
    i = np.nonzero(sel)[0][np.argmin(y[sel])]
    return {"t": float(t[i] - t[0]), "height": float(y[i])}


def reference_stance_contact(gait: Gait, model: Robot) -> dict:
    """What the reference motion itself asks of the stance foot (the ground reaction of
    ``model`` along the gait, on the finest grid it carries): the least normal force [N]
    and the largest |F_t| / F_n (over the instants with F_n > 0), each with its time [s].
    A reference whose normal force reaches zero needs a pinned stance foot: a walker that
    tracks it lifts the foot (the thesis-style designs, which start every step from rest,
    ask for a pull right after the impact)."""
    fine = all(k in gait.info for k in ("t_fine", "q_fine", "dq_fine", "ddq_fine"))
    t, q, dq, ddq = (np.asarray(gait.info[k] if fine else getattr(gait, k.removesuffix("_fine")),
                                float) for k in ("t_fine", "q_fine", "dq_fine", "ddq_fine"))
    F = np.array(model.stance_force(q.T, dq.T, ddq.T))
    ratio = np.where(F[1] > 0, np.abs(F[0]) / np.where(F[1] > 0, F[1], 1.0), 0.0)
    i, j = int(np.argmin(F[1])), int(np.argmax(ratio))
    return {"normal_force_min": float(F[1, i]), "normal_force_min_t": float(t[i] - t[0]),
            "friction_ratio_max": float(ratio[j]), "friction_ratio_max_t": float(t[j] - t[0])}
