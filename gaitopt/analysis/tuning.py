"""A fair comparison of controllers: every controller's gains chosen by the same procedure
on training samples, then all compared on held-out samples.

Why: a comparison of controllers with their files' gains answers a question about those
gains.  Computed torque's fall rate is U-shaped in λ (too soft: it cannot reject the model
error before the heel strike; too stiff: it amplifies noise and asks the stance foot for
more friction than it has), so "sliding mode falls less than CTC with λ = 80" says little
about the laws.  Here each controller walks a grid of candidate gains (computed torque: λ;
sliding mode: λ × η, α as its file's) on training samples drawn from the study's own
distribution with another seed, its gains are chosen by one criterion, and the chosen
controllers walk the study's samples, which played no part in the choice:

1. fewest falls on the training samples (slips and lifts of the stance foot count);
2. then the smallest median tracking error (eq. 5.1) of the walks that did not fall;
3. then the smallest λ, then the smallest η (a deterministic tie-break: the gentler gains).

The gains are a runtime input of the compiled study loop, so no candidate recompiles.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Callable, Sequence

import numpy as np

from gaitopt.analysis.robustness import (Candidate, LoopRecipe, controller_statistics,
                                         summarise)
from gaitopt.analysis.study_runner import StudyRun, run_study
from gaitopt.analysis.study_spec import StudySpec, TuningSpec, draw_samples
from gaitopt.control.spec import ControllerSpec
from gaitopt.core.errors import SpecError

#: The criterion, in words (the report and summary.json state it).
CRITERION = ("fewest falls on the training samples (slips and lifts count), then the "
             "smallest median tracking error (eq. 5.1) of the walks that did not fall, then "
             "the smaller λ and η")


def candidates(recipe: LoopRecipe, tuning: TuningSpec) -> list[Candidate]:
    """The gains one controller is tried with: computed torque over ``ctc_lambda``,
    sliding mode over ``smc_lambda`` × ``smc_eta`` (α its file's)."""
    spec, n = recipe.spec, recipe.groups[1]          # η per coordinate
    if spec.kind == "ctc":
        return [Candidate(recipe, (lam, spec.alpha, *(0.0,) * n), f"{spec.name} λ={lam:g}")
                for lam in tuning.ctc_lambda]
    if spec.kind == "smc":
        return [Candidate(recipe, (lam, spec.alpha, *(eta,) * n),
                          f"{spec.name} λ={lam:g} η={eta:g}")
                for lam in tuning.smc_lambda for eta in tuning.smc_eta]
    raise SpecError(f"a fair comparison tunes computed torque (ctc) and sliding mode (smc), "
                    f"not '{spec.kind}'; leave {spec.name} out or the [robustness.tuning] "
                    "table out of the study", key="robustness.tuning")


def _score(stats: dict, gains: Sequence[float]) -> tuple:
    """The criterion as a sort key (smaller is better)."""
    err = stats["error_median"]
    return (stats["falls"], math.inf if err is None else err, gains[0], gains[2])


@dataclass(frozen=True)
class Tuned:
    """One controller's gain selection.

    Attributes:
        name: the controller's.
        tried: per candidate: its label, λ, η (None for CTC) and its training statistics
            (:func:`~gaitopt.analysis.robustness.controller_statistics`).
        chosen: the index in ``tried`` the criterion picks.
        gains: the chosen gain vector (λ, α, η_0..η_4).
    """

    name: str
    tried: tuple
    chosen: int
    gains: tuple[float, ...]

    @property
    def on_grid_edge(self) -> bool:
        """The chosen λ is the smallest or the largest tried, or the chosen η the largest:
        the optimum may lie outside the grid."""
        lams = [t["lambda"] for t in self.tried]
        etas = [t["eta"] for t in self.tried if t["eta"] is not None]
        c = self.tried[self.chosen]
        return (c["lambda"] in (min(lams), max(lams)) and len(set(lams)) > 1) or (
            bool(etas) and c["eta"] == max(etas) and len(set(etas)) > 1)

    def spec(self, spec: ControllerSpec) -> ControllerSpec:
        """The controller file's spec with the chosen gains (a replay of a held-out walk)."""
        if spec.kind == "smc":
            return replace(spec, lam=self.gains[0], eta=tuple(self.gains[2:]),
                           allow_sampling_violation=True)
        return replace(spec, lam=self.gains[0])

    def as_dict(self) -> dict[str, Any]:
        return {"chosen": self.tried[self.chosen]["label"],
                "lambda": self.gains[0], "eta": None if self.tried[0]["eta"] is None
                else self.gains[2], "chosen_on_grid_edge": self.on_grid_edge,
                "candidates": list(self.tried)}


def choose(name: str, cands: Sequence[Candidate], rows: Sequence[dict]) -> Tuned:
    """Apply the criterion to one controller's candidates and their training rows."""
    by_label: dict[str, list] = {c.label: [] for c in cands}
    for r in rows:                            # one pass over the rows, not one a candidate
        if r["controller"] in by_label:
            by_label[r["controller"]].append(r)
    tried, keys = [], []
    for c in cands:
        st = controller_statistics(by_label[c.label])
        kind = c.recipe.spec.kind
        tried.append({"label": c.label, "lambda": c.gains[0],
                      "eta": c.gains[2] if kind == "smc" else None, **st})
        keys.append(_score(st, c.gains))
    best = min(range(len(cands)), key=lambda i: keys[i])
    return Tuned(name, tuple(tried), best, tuple(cands[best].gains))


@dataclass(frozen=True)
class FairComparison:
    """The fair comparison: each controller's selection, the held-out rows (named by
    controller), their statistics and the paired comparisons, and the two runs."""

    tuned: dict
    rows: list
    statistics: dict
    paired: dict
    training: StudyRun
    held_out: StudyRun

    def as_dict(self) -> dict[str, Any]:
        return {"criterion": CRITERION,
                "tuned": {n: t.as_dict() for n, t in self.tuned.items()},
                "held_out": self.statistics, "paired": self.paired,
                "training_walks": len(self.training.rows),
                "training_wall_time_s": self.training.wall_time_s,
                "held_out_walks": len(self.held_out.rows),
                "held_out_wall_time_s": self.held_out.wall_time_s}


def fair_comparison(recipes: Sequence[LoopRecipe], study: StudySpec, step_period: float, *,
                    workers: int | None = None, scheduler: str | None = None,
                    progress: Callable[[int, int], None] | None = None) -> FairComparison:
    """Choose every controller's gains on the study's training samples, then walk the
    study's own samples with them (see the module's docstring)."""
    if study.tuning is None:
        raise SpecError("the study has no [robustness.tuning] table", key="robustness.tuning")
    per = {r.spec.name: candidates(r, study.tuning) for r in recipes}
    every = [c for cs in per.values() for c in cs]
    groups = recipes[0].groups
    training = run_study(every, draw_samples(study.training(), step_period, groups), study.steps,
                         batch=study.batch, workers=workers, scheduler=scheduler,
                         progress=progress)
    tuned = {n: choose(n, cs, training.rows) for n, cs in per.items()}
    chosen = [Candidate(r, tuned[r.spec.name].gains, r.spec.name) for r in recipes]
    held = run_study(chosen, draw_samples(study, step_period, groups), study.steps,
                     batch=study.batch,
                     workers=workers, scheduler=scheduler, progress=progress)
    _, stats, pairs = summarise(held.rows, [r.spec.name for r in recipes])
    return FairComparison(tuned, held.rows, stats, pairs, training, held)


def gain_curves(tuned: Tuned) -> dict[Any, tuple[np.ndarray, np.ndarray]]:
    """A controller's training fall rate against λ: one curve for CTC (key None), one per
    η for sliding mode (key η): {key: (λ, fall rate)}."""
    curves: dict = {}
    for t in tuned.tried:
        curves.setdefault(t["eta"], []).append((t["lambda"], t["fall_rate"]))
    return {k: tuple(np.array(v, float).T) for k, v in curves.items()}
