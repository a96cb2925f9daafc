"""Robustness as statistics: many walks of each controller over a study's samples.

Every controller walks the *same* samples (a paired comparison).  One walk is
:meth:`ClosedLoop.run_sample` on a study loop, whose estimated model, measurement noise
and push are runtime inputs of the compiled C: a worker builds (or loads from the compile
cache) each controller's loop once and then walks thousands of samples without
recompiling.  The statistics:

* the fall rate with its 95 % Wilson score interval (:func:`wilson_interval`);
* fall kinds counted (:data:`gaitopt.control.events.FALL_KINDS`);
* the tracking error of eq. (5.1) over the walks that did not fall (median, 90th
  percentile), peak torque, energy;
* between two controllers, the paired difference of fall rates with Newcombe's interval
  for paired proportions (:func:`paired_difference_interval`), and the median paired
  difference of tracking errors with its distribution-free interval.
"""
from __future__ import annotations

import functools
import hashlib
import math
import pickle
import threading
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from gaitopt.control.closed_loop import ClosedLoop, SimulationSettings
from gaitopt.control.events import FALL_KINDS, fall_kind
from gaitopt.control.spec import SAMPLE_QUANTITIES, ControllerSpec, Sample, Uncertainty
from gaitopt.core.gait import Gait
from gaitopt.model.biped import BipedModel
from gaitopt.model.chain import ChainModel
from gaitopt.model.chain_spec import ChainSpec
from gaitopt.model.params import BipedParams

Z95 = 1.959963984540054


# ----------------------------------------------------------------- the closed loops
@dataclass(frozen=True)
class LoopRecipe:
    """Everything a worker needs to build one controller's study loop (picklable)."""

    spec: ControllerSpec
    gait: Gait
    robot: "BipedParams | ChainSpec"    # the true robot: five-link parameters or a chain
    design: Uncertainty                 # what the controller (SMC's η) is designed for
    settings: SimulationSettings
    slope: float = 0.0                  # the ground's [rad]

    @functools.cached_property
    def key(self) -> str:
        """A digest of the recipe (computed once: it pickles the gait)."""
        return hashlib.sha256(pickle.dumps(self)).hexdigest()[:16]

    @property
    def groups(self) -> tuple[int, ...]:
        """The robot's entries per quantity of a sample's errors (m, I, l, d): five links,
        or a chain's n links (and for m its hip and feet)."""
        if isinstance(self.robot, BipedParams):
            return (5, 5, 5, 5)
        n = self.robot.n
        return (n + 2, n, n, n)

    def build(self) -> ClosedLoop:
        model = (BipedModel(self.robot, self.slope) if isinstance(self.robot, BipedParams)
                 else ChainModel(self.robot, self.slope))
        return ClosedLoop(model, self.spec, self.gait, self.design, self.settings, study=True)


_LOOPS: dict[tuple[str, int], ClosedLoop] = {}   # built once per process and thread


def loop_for(recipe: LoopRecipe) -> ClosedLoop:
    """The recipe's closed loop in this process and thread, built on first use (a loop
    keeps call buffers, so threads of one worker never share one)."""
    key = (recipe.key, threading.get_ident())
    if key not in _LOOPS:
        _LOOPS[key] = recipe.build()
    return _LOOPS[key]


def warm(recipes: Sequence["LoopRecipe | Candidate"]) -> dict[str, list | None]:
    """Build every loop in this process (a worker's warm-up); each controller's switching
    gains η as designed [N m] (None for CTC), by name."""
    etas = {}
    for r in recipes:
        r = getattr(r, "recipe", r)             # a candidate walks its recipe's loop
        eta = loop_for(r).eta
        etas[r.spec.name] = None if eta is None else [float(v) for v in eta]
    return etas


# ----------------------------------------------------------------- one walk
#: Columns of a walk's row after the sample's own (see :func:`sample_columns`).
OUTCOME_COLUMNS = ("fell", "reason", "steps", "error_mean", "error_rms", "error_max",
                   "peak_torque", "energy", "fall_reason")


def sample_columns(sample: Sample) -> dict[str, Any]:
    """The drawn quantities of a sample, as named columns."""
    cols: dict[str, Any] = {"sample": sample.index}
    for name, row in zip(SAMPLE_QUANTITIES, sample.errors):
        for link, e in enumerate(row):          # links 1..n (a chain's masses: hip, feet)
            cols[f"{name}_{link + 1}"] = float(e)
    cols["error_size"] = sample.error_size
    p = sample.push
    cols.update(push_step=p.step if p else 0, push_time=p.time if p else 0.0,
                push_impulse=p.impulse if p else 0.0, noise_q_std=sample.noise_q_std,
                noise_dq_std=sample.noise_dq_std, noise_seed=sample.noise_seed)
    return cols


def walk(loop: ClosedLoop, sample: Sample, steps: int, gains: np.ndarray | None = None,
         label: str | None = None) -> dict[str, Any]:
    """One walk of ``sample`` (with ``gains`` in place of the loop's, named ``label``): its
    columns and the outcome.  Errors are over completed steps and None when no step
    completed (never a number from nothing)."""
    res = loop.run_sample(sample, steps, gains)
    m = res.metrics
    valid = res.steps_completed > 0 and m.get("mean_tracking_error") is not None
    return {**sample_columns(sample), "controller": label or loop.spec.name, "fell": res.fell,
            "reason": fall_kind(res.fall_reason), "steps": res.steps_completed,
            "error_mean": m["mean_tracking_error"] if valid else None,
            "error_rms": m["rms_tracking_error"] if valid else None,
            "error_max": m["max_tracking_error"] if valid else None,
            "peak_torque": float(np.max(m["peak_torque"])) if valid else None,
            "energy": m["energy_consumed"] if valid else None,
            "fall_reason": res.fall_reason}


@dataclass(frozen=True)
class Candidate:
    """A controller with other gains than its file's (a fair comparison's candidates):
    ``gains`` the loop's runtime gain vector (λ, α, η_0..η_4), ``label`` its rows' name."""

    recipe: LoopRecipe
    gains: tuple[float, ...]
    label: str


def walk_batch(recipes: Sequence[LoopRecipe | Candidate], samples: Sequence[Sample],
               steps: int) -> list[dict[str, Any]]:
    """Every controller (or candidate) on every sample of a batch (a worker's task)."""
    runs = [(loop_for(r.recipe), np.asarray(r.gains, float), r.label)
            if isinstance(r, Candidate) else (loop_for(r), None, None) for r in recipes]
    return [walk(loop, s, steps, gains, label) for s in samples for loop, gains, label in runs]


# ----------------------------------------------------------------- statistics
def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a proportion k/n (no continuity correction)."""
    if n <= 0:
        return (0.0, 1.0)
    if k == 0 or k == n:                # the closed forms: [0, z²/(n+z²)] and its mirror
        edge = z * z / (n + z * z)
        return (0.0, edge) if k == 0 else (1 - edge, 1.0)
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


def paired_difference_interval(a: np.ndarray, b: np.ndarray, z: float = Z95
                               ) -> tuple[float, tuple[float, float]]:
    """The difference of two paired proportions (mean(a) - mean(b), a and b booleans on
    the same samples) and its interval by Newcombe's method 10 (Wilson intervals of each
    proportion combined with the correlation of the pairs; Newcombe 1998)."""
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    n = len(a)
    if n == 0:
        return 0.0, (-1.0, 1.0)
    both, only_a = int(np.sum(a & b)), int(np.sum(a & ~b))
    only_b, neither = int(np.sum(~a & b)), int(np.sum(~a & ~b))
    p1, p2 = (both + only_a) / n, (both + only_b) / n
    l1, u1 = wilson_interval(both + only_a, n, z)
    l2, u2 = wilson_interval(both + only_b, n, z)
    den = (both + only_a) * (only_b + neither) * (both + only_b) * (only_a + neither)
    phi = (both * neither - only_a * only_b) / math.sqrt(den) if den > 0 else 0.0
    d = p1 - p2
    lo = d - math.sqrt(max(0.0, (p1 - l1) ** 2 - 2 * phi * (p1 - l1) * (u2 - p2)
                           + (u2 - p2) ** 2))
    hi = d + math.sqrt(max(0.0, (u1 - p1) ** 2 - 2 * phi * (u1 - p1) * (p2 - l2)
                           + (p2 - l2) ** 2))
    return d, (max(-1.0, lo), min(1.0, hi))


def median_interval(x: np.ndarray, z: float = Z95) -> tuple[float | None, list | None]:
    """The median and its distribution-free interval from order statistics (the
    binomial(n, 1/2) normal approximation); None for no data, no interval below 6."""
    x = np.sort(np.asarray(x, float))
    n = len(x)
    if n == 0:
        return None, None
    med = float(np.median(x))
    k = int(math.floor((n - z * math.sqrt(n)) / 2))
    if k < 1:
        return med, None
    return med, [float(x[k - 1]), float(x[n - k])]


def _values(rows, key):
    return np.array([r[key] for r in rows if r[key] is not None], float)


def controller_statistics(rows: Sequence[dict]) -> dict[str, Any]:
    """One controller's walks summarised."""
    n = len(rows)
    falls = sum(bool(r["fell"]) for r in rows)
    ok = [r for r in rows if not r["fell"]]
    err = _values(ok, "error_mean")
    reasons = {kind: 0 for kind in FALL_KINDS.values()}
    for r in rows:
        if r["fell"]:
            reasons[r["reason"] or "other"] = reasons.get(r["reason"] or "other", 0) + 1
    lo, hi = wilson_interval(falls, n)

    def q(v, p):
        return float(np.percentile(v, p)) if len(v) else None
    return {"walks": n, "falls": falls, "fall_rate": falls / n if n else None,
            "fall_rate_ci": [lo, hi], "fall_reasons": {k: v for k, v in reasons.items() if v},
            "error_median": q(err, 50), "error_p90": q(err, 90),
            "error_max": q(_values(ok, "error_max"), 100),
            "peak_torque_median": q(_values(ok, "peak_torque"), 50),
            "peak_torque_max": q(_values(ok, "peak_torque"), 100),
            "energy_median": q(_values(ok, "energy"), 50),
            "steps_median": q(np.array([r["steps"] for r in rows], float), 50)}


def paired_comparison(rows_a: Sequence[dict], rows_b: Sequence[dict]) -> dict[str, Any]:
    """A against B on the same samples (rows in sample order)."""
    fa = np.array([r["fell"] for r in rows_a], bool)
    fb = np.array([r["fell"] for r in rows_b], bool)
    d, (lo, hi) = paired_difference_interval(fa, fb)
    both = [(ra["error_mean"], rb["error_mean"]) for ra, rb in zip(rows_a, rows_b)
            if not ra["fell"] and not rb["fell"] and ra["error_mean"] is not None
            and rb["error_mean"] is not None]
    diff = np.array([a - b for a, b in both], float)
    med, ci = median_interval(diff)
    return {"fall_rate_difference": d, "fall_rate_difference_ci": [lo, hi],
            "only_first_fell": int(np.sum(fa & ~fb)), "only_second_fell": int(np.sum(~fa & fb)),
            "error_difference_median": med, "error_difference_ci": ci,
            "pairs_both_walked": len(both),
            "first_tracks_better_fraction": float(np.mean(diff < 0)) if len(diff) else None}


def summarise(rows: Sequence[dict], names: Sequence[str]) -> tuple[dict, dict, dict]:
    """A study's rows by controller (in sample order), each controller's statistics and
    every pair's paired comparison (first named first)."""
    by = {n: [row for row in rows if row["controller"] == n] for n in names}
    stats = {n: controller_statistics(by[n]) for n in names}
    pairs = {f"{a} - {b}": paired_comparison(by[a], by[b])
             for i, a in enumerate(names) for b in names[i + 1:]}
    return by, stats, pairs


def worst_rows(rows: Sequence[dict], count: int) -> list[dict]:
    """The ``count`` worst walks: falls first (earliest first), then the largest error."""
    def badness(r):
        err = r["error_mean"] if r["error_mean"] is not None else math.inf
        return (0 if r["fell"] else 1, r["steps"] if r["fell"] else 0, -err, r["sample"])
    return sorted(rows, key=badness)[:count]
