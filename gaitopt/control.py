"""Computed-torque and sliding-mode control (thesis ch. 4) as named CasADi Functions.

Both laws are built on the *estimated* model, ``params.scaled(e_m, e_I, e_l, e_d)``
(§4.3: the estimated D̂, ĥ, Ĝ are exactly the model with scaled parameters).

Computed torque (4.4), (4.7), (4.9)::

    tau = D̂(q) u + ĥ(q, dq) + Ĝ(q),   u = ddq_d - K_D ė - K_P e,   K_D = 2λ, K_P = λ²

Sliding mode with the integral surface (4.12), nominal term (4.17) and tanh boundary
layer (4.15)::

    r = ė + 2λ e + λ² z,   z' = e  (z = ∫ e dt, a controller state)
    tau = D̂ (ddq_d - 2λ ė - λ² e) + ĥ + Ĝ - η tanh(α r)

η is not given in the thesis.  gaitopt's ``eta = "auto"`` takes, joint by joint, the
largest model error the stated uncertainty implies along the reference,
|Δ_i| = |(D̂ - D) ddq_d + ĥ - h + Ĝ - G|_i, times ``eta_safety`` plus ``eta_floor``:
the size of the switching term that the Lyapunov argument of §4.5.1 needs
(μ_i = |Δ_i - T̂_i| / η_i <= 1).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import casadi as ca
import numpy as np

from .errors import SpecError
from .gait import Gait
from .model import BipedModel

#: The uncertainty cases of thesis §5.3.
UNCERTAINTY_CASES = {
    "none": (0.0, 0.0, 0.0, 0.0),
    "40": (0.4, 0.4, 0.1, 0.1),
    "200": (2.0, 2.0, 0.1, 0.1),
}
KINDS = ("ctc", "smc")


@dataclass(frozen=True)
class Uncertainty:
    """Relative parameter errors of the controller's model: m(1+e_m), I(1+e_I), l(1+e_l),
    d(1+e_d) (thesis §4.3).  ``name`` is the §5.3 case name or ``custom``."""

    name: str = "none"
    e_m: float = 0.0
    e_I: float = 0.0
    e_l: float = 0.0
    e_d: float = 0.0

    @classmethod
    def case(cls, name: str) -> "Uncertainty":
        if name not in UNCERTAINTY_CASES:
            raise SpecError(f"unknown uncertainty case '{name}'; expected one of "
                            f"{', '.join(UNCERTAINTY_CASES)}", key="uncertainty.case")
        return cls(name, *UNCERTAINTY_CASES[name])

    def __post_init__(self) -> None:
        for k in ("e_m", "e_I", "e_l", "e_d"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > -1):
                raise SpecError(f"{v} is not allowed; must be a number > -1", key=f"uncertainty.{k}")

    def as_dict(self) -> dict[str, Any]:
        return {"name": self.name, "e_m": self.e_m, "e_I": self.e_I, "e_l": self.e_l,
                "e_d": self.e_d}


@dataclass(frozen=True)
class ControllerSpec:
    """A controller file (schema: ``controllers/README.md``).

    Attributes:
        name: controller name.
        kind: ``ctc`` or ``smc``.
        lam: λ [1/s] (CTC natural frequency; SMC surface bandwidth), > 0.
        alpha: SMC boundary-layer steepness α in tanh(α r) [s/rad], > 0.
        eta: SMC switching gain η [N m]: ``"auto"`` or 5 numbers.
        eta_safety, eta_floor: for ``eta = "auto"``: η = safety · max|Δ| + floor [N m].
        control_period: T_f [s]: torques held over this period (the thesis's 0.002).
        torque_limit: saturation of each torque [N m] (inf: none).
        uncertainty: the default uncertainty case.
        source: file it came from.
    """

    name: str
    kind: str
    lam: float
    alpha: float = 0.2
    eta: Any = "auto"
    eta_safety: float = 1.2
    eta_floor: float = 1.0
    control_period: float = 0.002
    torque_limit: float = float("inf")
    uncertainty: Uncertainty = Uncertainty()
    source: str = ""

    @property
    def K_P(self) -> float:
        return self.lam ** 2

    @property
    def K_D(self) -> float:
        return 2 * self.lam


def parse_controller(data: Mapping[str, Any], source: str = "<controller>") -> ControllerSpec:
    from .spec import Table
    try:
        top = Table(data, "", ("controller", "uncertainty"))
        c = top.sub("controller", ("name", "kind", "lambda", "alpha", "eta", "eta_safety",
                                   "eta_floor", "control_period", "torque_limit", "description"))
        kind = c.string("kind", required=True, choices=KINDS)
        eta: Any = "auto"
        if c.has("eta"):
            raw = c.data["eta"]
            if raw == "auto":
                eta = "auto"
            elif isinstance(raw, (int, float)) and not isinstance(raw, bool):
                eta = (float(c.number("eta", minimum=0.0)),) * 5
            else:
                eta = c.vector("eta", 5)
                if min(eta) < 0:
                    raise SpecError("switching gains must be >= 0", key="controller.eta")
        u = top.sub("uncertainty", ("case", "e_m", "e_I", "e_l", "e_d"))
        if u.has("case"):
            unc = Uncertainty.case(u.string("case"))
        else:
            unc = Uncertainty("custom" if any(u.has(k) for k in ("e_m", "e_I", "e_l", "e_d"))
                              else "none", u.number("e_m", 0.0), u.number("e_I", 0.0),
                              u.number("e_l", 0.0), u.number("e_d", 0.0))
        return ControllerSpec(
            name=c.string("name", source.rsplit("/", 1)[-1].removesuffix(".toml")),
            kind=kind, lam=c.number("lambda", required=True, positive=True),
            alpha=c.number("alpha", 0.2, positive=True), eta=eta,
            eta_safety=c.number("eta_safety", 1.2, minimum=0.0),
            eta_floor=c.number("eta_floor", 1.0, minimum=0.0),
            control_period=c.number("control_period", 0.002, positive=True),
            torque_limit=c.number("torque_limit", float("inf"), positive=True)
            if c.has("torque_limit") else float("inf"),
            uncertainty=unc, source=source)
    except SpecError as exc:
        raise exc.with_source(source) from None


def load_controller(path) -> ControllerSpec:
    """Read and validate a controller file."""
    from .spec import read_toml
    return parse_controller(read_toml(path, "controller file"), str(path))


# ------------------------------------------------------------------ laws
def control_law(spec: ControllerSpec, estimated: BipedModel, eta: np.ndarray | None = None
                ) -> ca.Function:
    """The control law as a Function of the reference (a robot supplies its own):

    ``ctc(q, dq, q_d, dq_d, ddq_d) -> tau`` or
    ``smc(q, dq, z, q_d, dq_d, ddq_d) -> (tau, dz, r)`` (dz = e is the integral state's rate).
    """
    q, dq, z = ca.SX.sym("q", 5), ca.SX.sym("dq", 5), ca.SX.sym("z", 5)
    qd, dqd, ddqd = ca.SX.sym("q_d", 5), ca.SX.sym("dq_d", 5), ca.SX.sym("ddq_d", 5)
    e, de = q - qd, dq - dqd
    D, h, G = estimated.mass_matrix(q), estimated.bias(q, dq), estimated.gravity(q)
    lam = spec.lam
    lim = spec.torque_limit

    def sat(tau):
        return tau if not np.isfinite(lim) else ca.fmin(ca.fmax(tau, -lim), lim)

    if spec.kind == "ctc":
        u = ddqd - spec.K_D * de - spec.K_P * e                          # (4.7)
        tau = ca.mtimes(D, u) + h + G                                     # (4.4)/(4.10)
        return ca.Function("ctc", [q, dq, qd, dqd, ddqd], [sat(tau)],
                           ["q", "dq", "q_d", "dq_d", "ddq_d"], ["tau"])
    eta = np.zeros(5) if eta is None else np.asarray(eta, float)
    r = de + 2 * lam * e + lam ** 2 * z                                   # (4.12)
    tau_hat = ca.mtimes(D, ddqd - 2 * lam * de - lam ** 2 * e) + h + G    # (4.17)
    tau = tau_hat - ca.DM(eta) * ca.tanh(spec.alpha * r)                  # (4.15)
    return ca.Function("smc", [q, dq, z, qd, dqd, ddqd], [sat(tau), e, r],
                       ["q", "dq", "z", "q_d", "dq_d", "ddq_d"], ["tau", "dz", "r"])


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


def auto_eta(spec: ControllerSpec, true_model: BipedModel, estimated: BipedModel,
             gait: Gait) -> np.ndarray:
    """η_i = safety · max_t |Δ_i(t)| + floor, with Δ the model error along the reference."""
    _, idx = gait.unique_grid()
    q, dq, ddq = gait.q[idx].T, gait.dq[idx].T, gait.ddq[idx].T
    tau_hat = np.array(estimated.inverse_dynamics(q, dq, ddq))
    tau_true = np.array(true_model.inverse_dynamics(q, dq, ddq))
    delta = np.abs(tau_hat - tau_true).max(axis=1)
    return spec.eta_safety * delta + spec.eta_floor


def resolve_eta(spec: ControllerSpec, true_model: BipedModel, estimated: BipedModel,
                gait: Gait) -> np.ndarray | None:
    if spec.kind != "smc":
        return None
    if isinstance(spec.eta, str):
        return auto_eta(spec, true_model, estimated, gait)
    return np.asarray(spec.eta, float)
