"""Controller files and uncertainty cases (schema: ``controllers/README.md``).

The estimated model of §4.3 is the model with scaled parameters m(1+e_m), I(1+e_I),
l(1+e_l), d(1+e_d); :class:`Uncertainty` holds those four errors and the §5.3 cases.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from gaitopt.core.errors import SpecError
from gaitopt.core.tables import Table, read_toml

#: The uncertainty cases of thesis §5.3.
UNCERTAINTY_CASES = {
    "none": (0.0, 0.0, 0.0, 0.0),
    "40": (0.4, 0.4, 0.1, 0.1),
    "200": (2.0, 2.0, 0.1, 0.1),
}
KINDS = ("ctc", "smc", "hzd_io", "zero_torque")
#: The estimated-model quantities a sample perturbs, each per link 1..5.
SAMPLE_QUANTITIES = ("e_m", "e_I", "e_l", "e_d")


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
class Push:
    """A horizontal impulse on the torso's centre of mass.

    Attributes:
        step: the step (1-based) in which it happens.
        time: when, on the reference's clock of that step [s]; applied at the start of the
            first control period that begins at or after it.
        impulse: [N s], positive forward.
    """

    step: int
    time: float
    impulse: float


@dataclass(frozen=True)
class Sample:
    """One walk of a robustness study: what the controller gets wrong and what happens to
    the robot (a controller file's ``[sample]`` table replays it).

    Attributes:
        errors: per-link relative errors of the estimated model, rows e_m, e_I, e_l, e_d,
            one entry per link (the five-link robot: links 1..5; a chain: its links
            stance foot to swing foot, and for m also its hip and feet point masses):
            m̂ = m (1 + e_m), ... (the per-link form of §4.3).
        push: a push on the torso, or None.
        noise_seed: seed of the measurement noise (NumPy's default generator).
        noise_q_std, noise_dq_std: standard deviation of the white noise added to the
            measured q [rad] and dq [rad/s] at every control period (0: none).
        index: the sample's number in its study (-1 outside a study).
    """

    errors: tuple[tuple[float, ...], ...] = ((0.0,) * 5,) * 4
    push: Push | None = None
    noise_seed: int = 0
    noise_q_std: float = 0.0
    noise_dq_std: float = 0.0
    index: int = -1

    def estimate(self, true_vector: np.ndarray) -> np.ndarray:
        """The estimated robot's link parameters from the true ones (its
        ``parameter_vector()``: m, I, l, d, row by row)."""
        flat = np.concatenate([np.asarray(row, float) for row in self.errors])
        return np.asarray(true_vector, float) * (1.0 + flat)

    def noise(self, rows: int, n: int = 5) -> np.ndarray | None:
        """``rows`` rows of measurement noise (q: n, dq: n, for a robot of n coordinates),
        the same prefix for any ``rows``; None without noise."""
        if self.noise_q_std == 0 and self.noise_dq_std == 0:
            return None
        white = np.random.default_rng(self.noise_seed).standard_normal((rows, 2 * n))
        return white * np.r_[[self.noise_q_std] * n, [self.noise_dq_std] * n]

    @property
    def error_size(self) -> float:
        """The largest |relative error| of the estimate."""
        return float(max(np.abs(np.asarray(row, float)).max() for row in self.errors))

    def as_table(self) -> dict[str, Any]:
        """The ``[sample]`` table of a controller file."""
        t: dict[str, Any] = {k: list(row) for k, row in zip(SAMPLE_QUANTITIES, self.errors)}
        if self.push is not None:
            t.update(push_step=self.push.step, push_time=self.push.time,
                     push_impulse=self.push.impulse)
        if self.noise_q_std or self.noise_dq_std:
            t.update(noise_seed=self.noise_seed, noise_q_std=self.noise_q_std,
                     noise_dq_std=self.noise_dq_std)
        if self.index >= 0:
            t["index"] = self.index
        return t


def parse_sample(t: Table) -> Sample:
    """A controller file's ``[sample]`` table (see controllers/README.md)."""
    errors = []
    for k in SAMPLE_QUANTITIES:
        row = t.numbers(k, (0.0,) * 5, longest=40)   # the loop checks them per robot
        if min(row) <= -1:
            raise SpecError("relative errors must be > -1 (the estimate stays positive)",
                            key=t.key(k))
        errors.append(row)
    links = len(errors[1])
    if len(errors[2]) != links or len(errors[3]) != links or len(errors[0]) not in (
            links, links + 2):
        bad = next(k for k, row in zip(SAMPLE_QUANTITIES, errors)
                   if len(row) != (len(errors[0]) if k == "e_m" else links)) \
            if len(errors[0]) in (links, links + 2) else "e_m"
        raise SpecError("one error per link in every row (the five-link robot: 5 each; a "
                        "chain of n links: n each, and n + 2 masses with its hip and feet)",
                        key=t.key(bad))
    push = None
    if any(t.has(k) for k in ("push_step", "push_time", "push_impulse")):
        push = Push(step=t.integer("push_step", 1, minimum=1),
                    time=t.number("push_time", 0.0, minimum=0.0),
                    impulse=t.number("push_impulse", required=True))
    return Sample(errors=tuple(errors), push=push,
                  noise_seed=t.integer("noise_seed", 0, minimum=0),
                  noise_q_std=t.number("noise_q_std", 0.0, minimum=0.0, maximum=1.0),
                  noise_dq_std=t.number("noise_dq_std", 0.0, minimum=0.0, maximum=100.0),
                  index=t.integer("index", -1, minimum=-1))


@dataclass(frozen=True)
class ControllerSpec:
    """A controller file (schema: ``controllers/README.md``).

    Attributes:
        name: controller name.
        kind: ``ctc``, ``smc``, ``hzd_io`` (input-output linearisation of an HZD gait's
            virtual constraints, no ankle torque) or ``zero_torque`` (no torque at any joint:
            a passive walker, whose reference is its limit cycle).
        lam: λ [1/s] (CTC natural frequency; SMC surface bandwidth), > 0.
        kp, kd, epsilon: ``hzd_io``'s output PD, v = -kp/ε² y - kd/ε ẏ.
        alpha: SMC boundary-layer steepness α in tanh(α r) [s/rad], > 0.
        eta: SMC switching gain η [N m]: ``"auto"`` or 5 numbers.
        eta_safety, eta_floor: for ``eta = "auto"``: η = safety · max|Δ| + floor [N m].
        eta_tube_q, eta_tube_dq: for ``eta = "auto"``: half-widths of the tube around the
            reference over which the model error is bounded [rad, rad/s].
        eta_tube_samples: states drawn in the tube per reference sample.
        allow_sampling_violation: accept an η that breaks T_f α η_i λ_max(D̂⁻¹) < 2.
        alpha_from_sampling: for ``eta = "auto"``: lower α (never raise it) so that the
            whole bound fits under the sampling limit, instead of capping η.
        control_period: T_f [s]: torques held over this period (the thesis's 0.002).
        torque_limit: saturation of each torque [N m] (inf: none).
        uncertainty: the default uncertainty case.
        sample: a robustness study's walk to replay (per-link estimate, push, noise), or
            None; the SMC's η is still designed from ``uncertainty``.
        source: file it came from.
    """

    name: str
    kind: str
    lam: float
    alpha: float = 0.2
    eta: Any = "auto"
    eta_safety: float = 1.2
    eta_floor: float = 1.0
    eta_tube_q: float = 0.05
    eta_tube_dq: float = 0.5
    eta_tube_samples: int = 16
    allow_sampling_violation: bool = False
    alpha_from_sampling: bool = False
    control_period: float = 0.002
    torque_limit: float = float("inf")
    uncertainty: Uncertainty = Uncertainty()
    sample: Sample | None = None
    kp: float = 1.0
    kd: float = 2.0
    epsilon: float = 0.1
    source: str = ""

    def eta_vector(self, n: int) -> np.ndarray | None:
        """The file's switching gains for a robot of ``n`` coordinates [N m] (one number
        applies to every joint), or None when η is ``"auto"``.  Raises SpecError when the
        file gives another number of different gains."""
        if isinstance(self.eta, str):
            return None
        given = np.asarray(self.eta, float).ravel()
        if len(given) == n:
            return given
        if len(set(given.tolist())) == 1:
            return np.full(n, given[0])
        raise SpecError(f"{len(given)} switching gains for a robot of {n} coordinates: give "
                        f"{n} numbers, one number, or \"auto\"", source=self.source,
                        key="controller.eta")

    @property
    def K_P(self) -> float:
        return self.lam ** 2

    @property
    def K_D(self) -> float:
        return 2 * self.lam


def parse_controller(data: Mapping[str, Any], source: str = "<controller>") -> ControllerSpec:
    try:
        top = Table(data, "", ("controller", "uncertainty", "sample"))
        c = top.sub("controller", ("name", "kind", "lambda", "alpha", "eta", "eta_safety",
                                   "eta_floor", "eta_tube_q", "eta_tube_dq", "eta_tube_samples",
                                   "allow_sampling_violation", "alpha_from_sampling",
                                   "control_period", "kp", "kd", "epsilon",
                                   "torque_limit", "description"))
        kind = c.string("kind", required=True, choices=KINDS)
        hzd = kind == "hzd_io"
        free = hzd or kind == "zero_torque"          # kinds without a λ
        for k in ("kp", "kd", "epsilon"):
            if c.has(k) and not hzd:
                raise SpecError(f"only for kind = \"hzd_io\" (this controller is {kind})",
                                key=f"controller.{k}")
        eta: Any = "auto"
        if c.has("eta"):
            raw = c.data["eta"]
            if raw == "auto":
                eta = "auto"
            elif isinstance(raw, (int, float)) and not isinstance(raw, bool):
                eta = (float(c.number("eta", minimum=0.0, maximum=1e5)),) * 5
            else:
                eta = c.vector("eta", 5)
                if min(eta) < 0 or max(eta) > 1e5:
                    raise SpecError("switching gains must lie in [0, 1e5] N m",
                                    key="controller.eta")
        u = top.sub("uncertainty", ("case", "e_m", "e_I", "e_l", "e_d"))
        if u.has("case"):
            unc = Uncertainty.case(u.string("case"))
        else:
            unc = Uncertainty("custom" if any(u.has(k) for k in ("e_m", "e_I", "e_l", "e_d"))
                              else "none", u.number("e_m", 0.0), u.number("e_I", 0.0),
                              u.number("e_l", 0.0), u.number("e_d", 0.0))
        c.string("description", "")                  # checked, though only people read it
        return ControllerSpec(
            name=c.string("name", source.rsplit("/", 1)[-1].removesuffix(".toml")),
            kind=kind, lam=c.number("lambda", 1.0 if free else None, required=not free,
                                    positive=True, maximum=1e4),
            kp=c.number("kp", 1.0, positive=True, maximum=1e6),
            kd=c.number("kd", 2.0, positive=True, maximum=1e6),
            epsilon=c.number("epsilon", 0.1, positive=True, maximum=10.0),
            alpha=c.number("alpha", 0.2, positive=True, maximum=1e3), eta=eta,
            eta_safety=c.number("eta_safety", 1.2, minimum=0.0),
            eta_floor=c.number("eta_floor", 1.0, minimum=0.0),
            eta_tube_q=c.number("eta_tube_q", 0.05, minimum=0.0, maximum=1.0),
            eta_tube_dq=c.number("eta_tube_dq", 0.5, minimum=0.0, maximum=20.0),
            eta_tube_samples=c.integer("eta_tube_samples", 16, minimum=1),
            allow_sampling_violation=c.boolean("allow_sampling_violation", False),
            alpha_from_sampling=c.boolean("alpha_from_sampling", False),
            control_period=c.number("control_period", 0.002, positive=True, maximum=0.05,
                                    large_below=1e-4),
            torque_limit=c.number("torque_limit", float("inf"), positive=True)
            if c.has("torque_limit") else float("inf"),
            uncertainty=unc, source=source,
            sample=parse_sample(top.sub("sample", (*SAMPLE_QUANTITIES, "push_step", "push_time",
                                                   "push_impulse", "noise_seed", "noise_q_std",
                                                   "noise_dq_std", "index")))
            if top.has("sample") else None)
    except SpecError as exc:
        raise exc.with_source(source) from None


def load_controller(path) -> ControllerSpec:
    """Read and validate a controller file."""
    return parse_controller(read_toml(path, "controller file"), str(path))
