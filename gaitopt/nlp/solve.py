"""From an NLP problem to solved gaits: build, one solve (in stages), continuations, sweeps
with warm starts.  Initial guesses come from :mod:`gaitopt.nlp.guess`."""
from __future__ import annotations

import logging
from typing import Callable, Sequence

import numpy as np

from gaitopt.core.errors import SpecError
from gaitopt.nlp.problem import GaitNLP, NLPResult
from gaitopt.model.biped import BipedModel
from gaitopt.nlp.guess import initial_guess, interpolated_guess, nominal_targets
from gaitopt.nlp.spec import NLPProblem

log = logging.getLogger(__name__)


def build_nlp(spec: NLPProblem, model: BipedModel | None = None,
              verbose: bool = False) -> GaitNLP:
    if spec.kind not in ("dynamic", "hzd", "constraint_functions"):
        raise SpecError(f"kind '{spec.kind}' is not an NLP; use 'gaitopt design'",
                        source=spec.source, key="problem.kind")
    model = model or BipedModel(spec.params, getattr(spec, "slope", 0.0))
    return GaitNLP(model, spec.nlp, spec.kind, spec.design, verbose=verbose)


def continuation(nlp: GaitNLP, start: NLPResult, weight_sets: Sequence[dict[str, float]],
                 progress: Callable[[int, float], None] | None = None,
                 **solve_kw) -> list[NLPResult]:
    """Re-solve the built NLP for each set of objective weights in turn, each warm-started
    (primal and dual) from the last converged solution, the first from ``start``: from a
    regularising first stage to the problem's objective, or along a shrinking
    regularisation weight.  ``solve_kw`` go to every :meth:`GaitNLP.solve`."""
    results, w, lam = [], start.w, start.multipliers
    for weights in weight_sets:
        res = nlp.solve(w, lam_g0=lam[0], lam_x0=lam[1], weights=weights, progress=progress,
                        **solve_kw)
        results.append(res)
        if res.ipopt_converged:
            w, lam = res.w, res.multipliers
    return results


def solve_stages(nlp: GaitNLP, spec: NLPProblem, w0: np.ndarray,
                 progress: Callable[[int, float], None] | None = None,
                 **solve_kw) -> NLPResult:
    """Solve the built NLP of ``spec`` from ``w0``: with ``nlp.regularize_first`` and an
    objective other than torque² alone, torque² first, then continued to the problem's
    objective (the first stage is kept as ``first_stage``).  ``solve_kw`` go to every
    :meth:`GaitNLP.solve` (e.g. ``period`` bounds)."""
    weights = spec.nlp.objective
    if spec.nlp.regularize_first and set(k for k, v in weights.items() if v > 0) != {
            "torque_squared"}:
        first = nlp.solve(w0, progress=progress, weights={"torque_squared": 1.0}, **solve_kw)
        if first.ipopt_converged:
            res, = continuation(nlp, first, [weights], progress, **solve_kw)
            object.__setattr__(res, "iterations", res.iterations + first.iterations)
            object.__setattr__(res, "solve_time_s", res.solve_time_s + first.solve_time_s)
            object.__setattr__(res, "first_stage", first)      # a feasible profile to report
            return res
    return nlp.solve(w0, progress=progress, **solve_kw)


def solve_problem(spec: NLPProblem, model: BipedModel | None = None,
                  progress: Callable[[int, float], None] | None = None,
                  verbose: bool = False) -> tuple[GaitNLP, NLPResult]:
    """Build the NLP of ``spec``, make its initial guess and :func:`solve_stages`."""
    nlp = build_nlp(spec, model, verbose)
    return nlp, solve_stages(nlp, spec, initial_guess(nlp, spec), progress)


def sweep(spec: NLPProblem, model: BipedModel | None = None,
          progress: Callable[[str], None] | None = None) -> tuple[GaitNLP, list[NLPResult]]:
    """Solve for every sweep value, each warm-started from the last successful neighbour
    (primal and dual), the first one from the problem's initial guess."""
    if spec.sweep is None:
        raise SpecError("no [sweep] section", source=spec.source, key="sweep")
    nlp = build_nlp(spec, model)
    par = spec.sweep.parameter
    if par == "speed" and spec.nlp.speed is None and spec.kind in ("dynamic", "hzd"):
        raise SpecError("a speed sweep needs nlp.speed (the constraint is built on it)",
                        source=spec.source, key="nlp.speed")
    if par == "step_length" and spec.nlp.step_length is None:
        raise SpecError("a step-length sweep needs nlp.step_length", source=spec.source,
                        key="nlp.step_length")
    results: list[NLPResult] = []
    w, lam = initial_guess(nlp, spec), None
    L0, T0 = nominal_targets(spec)
    for k, value in enumerate(spec.sweep.values):
        kw = {par: value}
        if k > 0 and lam is None:          # the neighbour failed: start afresh
            if par == "speed":
                w = interpolated_guess(nlp, value * T0, T0)
            else:
                w = interpolated_guess(nlp, value, T0)
        res = nlp.solve(w, lam_g0=None if lam is None else lam[0],
                        lam_x0=None if lam is None else lam[1], **kw)
        results.append(res)
        if progress:
            progress(f"[{k + 1}/{len(spec.sweep.values)}] {par} = {value:.4g}: "
                     f"{res.ipopt_status}, {res.iterations} it, {res.solve_time_s:.2f} s")
        if res.ipopt_converged:
            w, lam = res.w, res.multipliers
        else:
            lam = None
    return nlp, results
