"""Robustness study files (schema: ``controllers/README.md``, section *Robustness studies*).

A study describes a distribution of walks: how wrong the controller's model is (the
thesis's global e_m, e_I, e_l, e_d of §4.3, or per-link errors), pushes on the torso and
measurement noise.  :func:`draw_samples` turns it into :class:`~gaitopt.control.spec.Sample`
objects, each from its own seed (``SeedSequence([seed, index])``), so that a sample does
not depend on how many were drawn or on which worker walks it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Mapping

import numpy as np

from gaitopt.control.spec import SAMPLE_QUANTITIES, UNCERTAINTY_CASES, Push, Sample
from gaitopt.core.errors import SpecError
from gaitopt.core.tables import Table, apply_overrides, blame_overrides, read_toml

DISTRIBUTIONS = ("fixed", "uniform", "normal", "lognormal")
_DIST_KEYS = ("dist", "value", "low", "high", "mean", "std", "mu", "sigma")


@dataclass(frozen=True)
class Distribution:
    """A scalar distribution with optional bounds (normal and log-normal are truncated to
    [low, high] by redrawing).

    ``fixed``: value; ``uniform``: on [low, high]; ``normal``: mean, std; ``lognormal``:
    exp(N(mu, sigma)) - 1 for a relative error (so that 1 + e is log-normal) or exp(N(mu,
    sigma)) for a magnitude (``shift = 0``).
    """

    dist: str = "fixed"
    value: float = 0.0
    low: float = -math.inf
    high: float = math.inf
    mean: float = 0.0
    std: float = 0.0
    mu: float = 0.0
    sigma: float = 0.0
    shift: float = 1.0

    def draw(self, rng: np.random.Generator) -> float:
        if self.dist == "fixed":
            return self.value
        if self.dist == "uniform":
            return float(rng.uniform(self.low, self.high))
        for _ in range(10_000):
            if self.dist == "normal":
                v = rng.normal(self.mean, self.std)
            else:
                v = math.exp(rng.normal(self.mu, self.sigma)) - self.shift
            if self.low <= v <= self.high:
                return float(v)
        raise SpecError("the bounds exclude almost all of the distribution")

    @property
    def bounds(self) -> tuple[float, float]:
        """The interval every draw lies in."""
        if self.dist == "fixed":
            return self.value, self.value
        return self.low, self.high


def _mass_within(d: Distribution) -> float:
    """The probability that one draw of a normal or lognormal distribution lies in [low,
    high] (the rejection sampler's acceptance rate)."""
    def cdf(x: float) -> float:
        if d.dist == "normal":
            z, mu, sd = x, d.mean, d.std
        else:                                   # v = exp(N(mu, sigma)) - shift
            if x + d.shift <= 0:
                return 0.0
            z, mu, sd = (math.log(x + d.shift) if math.isfinite(x) else x), d.mu, d.sigma
        if sd == 0:
            return 1.0 if z >= mu else 0.0
        return 0.5 * (1 + math.erf((z - mu) / (sd * math.sqrt(2)))) if math.isfinite(z) \
            else (1.0 if z > 0 else 0.0)
    return cdf(d.high) - cdf(d.low)


def parse_distribution(raw: Any, key: str, *, error: bool, shift: float = 1.0) -> Distribution:
    """A distribution table (or a bare number: fixed).  ``error``: a relative error of the
    estimate, which must stay > -1."""
    if isinstance(raw, (int, float)) and not isinstance(raw, bool):
        raw = {"dist": "fixed", "value": raw}
    t = Table(raw, key, _DIST_KEYS)
    dist = t.string("dist", required=True, choices=DISTRIBUTIONS)
    need = {"fixed": ("value",), "uniform": ("low", "high"), "normal": ("mean", "std"),
            "lognormal": ("sigma",)}[dist]
    for k in need:
        if not t.has(k):
            raise SpecError(f"missing; a {dist} distribution needs {', '.join(need)}",
                            key=f"{key}.{k}")
    d = Distribution(dist=dist, value=t.number("value", 0.0),
                     low=t.number("low", -math.inf), high=t.number("high", math.inf),
                     mean=t.number("mean", 0.0), std=t.number("std", 0.0, minimum=0.0),
                     mu=t.number("mu", 0.0), sigma=t.number("sigma", 0.0, minimum=0.0),
                     shift=shift)
    if d.low > d.high:
        raise SpecError(f"low = {d.low} is above high = {d.high}", key=f"{key}.low")
    if dist == "uniform" and not (math.isfinite(d.low) and math.isfinite(d.high)):
        raise SpecError("a uniform distribution needs finite low and high", key=f"{key}.low")
    if dist == "normal" and d.std == 0 and not d.low <= d.mean <= d.high:
        raise SpecError("std = 0 and the mean outside [low, high]", key=f"{key}.mean")
    if dist in ("normal", "lognormal") and _mass_within(d) < 1e-3:
        raise SpecError(f"the bounds [{d.low:g}, {d.high:g}] exclude all but "
                        f"{100 * _mass_within(d):.2g} % of the {dist} distribution (draws "
                        "are rejected until one lies inside): widen them or move the "
                        "distribution", key=f"{key}.low")
    if error and dist != "lognormal":          # exp(.) - 1 > -1 always
        lo, where = (d.value, "value") if dist == "fixed" else (d.low, "low")
        if not lo > -1:
            raise SpecError(f"a relative error of the estimate must stay > -1: give {where} "
                            "> -1", key=f"{key}.{where}")
    return d


@dataclass(frozen=True)
class TuningSpec:
    """The fair comparison's gain selection (``[robustness.tuning]``): every controller's
    gains are chosen by the same procedure on training samples drawn from the study's own
    distribution with another seed, then the controllers are compared on the study's
    (held-out) samples.  The criterion: fewest falls on the training samples (slips and
    lifts count), then the smallest median tracking error (eq. 5.1) of the walks that did
    not fall.

    Attributes:
        training_samples: walks per candidate.
        training_seed: the training samples' seed (never the study's).
        ctc_lambda: the λ [1/s] tried for computed torque (K_P = λ², K_D = 2λ).
        smc_lambda, smc_eta: the λ [1/s] and η [N m, the same on every joint] tried for
            sliding mode, every pair (α stays the file's).
    """

    training_samples: int = 100
    training_seed: int = 1
    ctc_lambda: tuple[float, ...] = (10.0, 15.0, 20.0, 30.0, 40.0, 50.0, 60.0, 80.0)
    smc_lambda: tuple[float, ...] = ctc_lambda        # the same λ for both laws: fair
    smc_eta: tuple[float, ...] = (0.0, 10.0, 20.0, 40.0, 60.0)

    def as_dict(self) -> dict[str, Any]:
        return {"training_samples": self.training_samples, "training_seed": self.training_seed,
                "ctc_lambda": list(self.ctc_lambda), "smc_lambda": list(self.smc_lambda),
                "smc_eta": list(self.smc_eta)}


def parse_tuning(r: Table, seed: int) -> TuningSpec | None:
    """``[robustness.tuning]`` of a study table (None when absent)."""
    if not r.has("tuning"):
        return None
    t = r.sub("tuning", ("training_samples", "training_seed", "ctc_lambda", "smc_lambda",
                         "smc_eta"))
    d = TuningSpec()
    spec = TuningSpec(
        training_samples=t.integer("training_samples", d.training_samples, minimum=1,
                                   large_above=100_000),
        training_seed=t.integer("training_seed", seed + 1, minimum=0),
        ctc_lambda=t.numbers("ctc_lambda", d.ctc_lambda, positive=True),
        smc_lambda=t.numbers("smc_lambda", d.smc_lambda, positive=True),
        smc_eta=t.numbers("smc_eta", d.smc_eta, minimum=0.0))
    if spec.training_seed == seed:
        raise SpecError(f"{seed} is the study's own seed: the training samples would be the "
                        "held-out ones; give another seed (default: seed + 1)",
                        key="robustness.tuning.training_seed")
    return spec


@dataclass(frozen=True)
class StudySpec:
    """A robustness study.

    Attributes:
        samples: walks per controller (every controller walks the same ones).
        seed: the study's seed; sample i draws from ``SeedSequence([seed, i])``.
        steps: steps per walk.
        model_errors: ``global`` (one draw of each of e_m, e_I, e_l, e_d for all links, the
            thesis's form) or ``per_link`` (each link's error drawn on its own).
        errors: the distribution of each of e_m, e_I, e_l, e_d.
        push_probability: the fraction of walks that are pushed.
        push_step: the step (1-based) a push happens in; its time is uniform over the
            reference's step period.
        push_magnitude: the impulse's distribution [N s] (signed: positive forward).
        noise_q_std, noise_dq_std: measurement noise on q [rad] and dq [rad/s].
        design_case: the uncertainty each controller is designed for (SMC's η):
            ``controller`` (the file's ``[uncertainty]``) or a §5.3 case name.
        batch: samples per task sent to a worker.
        worst: how many of each controller's worst walks are written as controller files.
        tuning: a fair comparison's gain selection (:class:`TuningSpec`), or None: the
            controllers walk with their files' gains.
        source: the file it came from.
    """

    samples: int = 100
    seed: int = 0
    steps: int = 10
    model_errors: str = "global"
    errors: tuple[Distribution, ...] = (Distribution(),) * 4
    push_probability: float = 0.0
    push_step: int = 3
    push_magnitude: Distribution = Distribution()
    noise_q_std: float = 0.0
    noise_dq_std: float = 0.0
    design_case: str = "controller"
    batch: int = 50
    worst: int = 3
    tuning: TuningSpec | None = None
    source: str = ""

    def as_dict(self) -> dict[str, Any]:
        def dist(d: Distribution) -> dict:
            keep = {"fixed": ("value",), "uniform": ("low", "high"),
                    "normal": ("mean", "std", "low", "high"),
                    "lognormal": ("mu", "sigma", "low", "high")}[d.dist]
            return {"dist": d.dist, **{k: getattr(d, k) for k in keep
                                       if math.isfinite(getattr(d, k))}}
        return {"samples": self.samples, "seed": self.seed, "steps": self.steps,
                "model_errors": self.model_errors,
                **{k: dist(d) for k, d in zip(SAMPLE_QUANTITIES, self.errors)},
                "push": {"probability": self.push_probability, "step": self.push_step,
                         "magnitude": dist(self.push_magnitude)},
                "noise": {"q_std": self.noise_q_std, "dq_std": self.noise_dq_std},
                "design_case": self.design_case, "batch": self.batch, "worst": self.worst,
                **({} if self.tuning is None else {"tuning": self.tuning.as_dict()})}

    def training(self) -> "StudySpec":
        """The same study with the training samples' count and seed (a fair comparison's
        gain selection walks these)."""
        return replace(self, samples=self.tuning.training_samples,
                       seed=self.tuning.training_seed)


def parse_study(data: Mapping[str, Any], source: str = "<study>") -> StudySpec:
    """A study file's ``[robustness]`` table, validated (file, key, what was expected)."""
    try:
        top = Table(data, "", ("robustness",))
        if not top.has("robustness"):
            raise SpecError("missing; a study file needs a [robustness] table",
                            key="robustness")
        r = top.sub("robustness", ("samples", "seed", "steps", "model_errors",
                                   *SAMPLE_QUANTITIES, "push", "noise", "design_case",
                                   "batch", "worst", "description", "tuning"))
        r.string("description", "")                 # checked, though only people read it
        errors = tuple(parse_distribution(r.data[k], f"robustness.{k}", error=True)
                       if r.has(k) else Distribution() for k in SAMPLE_QUANTITIES)
        p = r.sub("push", ("probability", "step", "magnitude"))
        magnitude = (parse_distribution(p.data["magnitude"], "robustness.push.magnitude",
                                        error=False, shift=0.0)
                     if p.has("magnitude") else Distribution())
        probability = p.number("probability", 1.0 if p.has("magnitude") else 0.0,
                               minimum=0.0, maximum=1.0)
        if probability > 0 and not p.has("magnitude"):
            raise SpecError("missing; pushes need a magnitude distribution [N s]",
                            key="robustness.push.magnitude")
        n = r.sub("noise", ("q_std", "dq_std"))
        design = r.string("design_case", "controller")
        if design != "controller" and design not in UNCERTAINTY_CASES:
            raise SpecError(f"unknown value '{design}'; expected controller or one of "
                            f"{', '.join(UNCERTAINTY_CASES)}", key="robustness.design_case")
        study = StudySpec(
            samples=r.integer("samples", 100, minimum=1, large_above=1_000_000),
            seed=r.integer("seed", 0, minimum=0),
            steps=r.integer("steps", 10, minimum=1, maximum=1000),
            model_errors=r.string("model_errors", "global", choices=("global", "per_link")),
            errors=errors, push_probability=probability,
            push_step=p.integer("step", 3, minimum=1, maximum=1000),
            push_magnitude=magnitude,
            noise_q_std=n.number("q_std", 0.0, minimum=0.0, maximum=1.0),
            noise_dq_std=n.number("dq_std", 0.0, minimum=0.0, maximum=100.0),
            design_case=design, batch=r.integer("batch", 50, minimum=1, maximum=100_000),
            worst=r.integer("worst", 3, minimum=0, maximum=100),
            tuning=parse_tuning(r, r.integer("seed", 0, minimum=0)), source=source)
        check_push_step(study)
        return study
    except SpecError as exc:
        raise exc.with_source(source) from None


def check_push_step(study: StudySpec, steps_key: str = "robustness.steps") -> None:
    """A push must fall inside the walk: SpecError naming ``robustness.push.step`` (and the
    key or flag that set the walk's length) when it is past the last step."""
    if study.push_probability > 0 and study.push_step > study.steps:
        raise SpecError(f"step {study.push_step} is past the walk's {study.steps} steps "
                        f"({steps_key}); push in a step 1..{study.steps}",
                        key="robustness.push.step", source=study.source or None)


def load_study(path, overrides=()) -> StudySpec:
    """Read and validate a study file, with ``--set robustness.KEY=VALUE`` overrides."""
    data = read_toml(path, "study file")
    with blame_overrides(overrides, str(path)):
        return parse_study(apply_overrides(data, overrides, str(path)), str(path))


def sample_seed(seed: int, index: int) -> np.random.SeedSequence:
    return np.random.SeedSequence([seed, index])


#: The five-link robot's entries per quantity (m, I, l, d of links 1..5).
FIVE_LINK_GROUPS = (5, 5, 5, 5)


def draw_sample(study: StudySpec, index: int, step_period: float,
                groups: tuple[int, ...] = FIVE_LINK_GROUPS) -> Sample:
    """Sample ``index`` of the study; ``step_period`` is the reference's (push times);
    ``groups`` the robot's entries per quantity (its ``parameter_groups``: a chain's
    masses count its hip and feet)."""
    ss = sample_seed(study.seed, index)
    rng = np.random.default_rng(ss)
    if study.model_errors == "global":
        errors = tuple((d.draw(rng),) * size for d, size in zip(study.errors, groups))
    else:
        errors = tuple(tuple(d.draw(rng) for _ in range(size))
                       for d, size in zip(study.errors, groups))
    push = None
    pushed = rng.uniform() < study.push_probability
    when, size = rng.uniform(0.0, step_period), study.push_magnitude.draw(rng)
    if pushed:
        push = Push(step=study.push_step, time=float(when),
                    impulse=float(size))
    noise_seed = int(ss.generate_state(1, np.uint32)[0])
    return Sample(errors=errors, push=push, noise_seed=noise_seed,
                  noise_q_std=study.noise_q_std, noise_dq_std=study.noise_dq_std,
                  index=index)


def draw_samples(study: StudySpec, step_period: float,
                 groups: tuple[int, ...] = FIVE_LINK_GROUPS) -> list[Sample]:
    """Every sample of the study, in order (``groups``: see :func:`draw_sample`)."""
    return [draw_sample(study, i, step_period, groups) for i in range(study.samples)]
