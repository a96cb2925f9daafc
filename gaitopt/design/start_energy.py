"""From a ``design`` problem to a ``Gait``: the constraint-function DAE, with the optional
start-energy search (thesis §5.2's trial and error, automated): a scan, then a
refinement by halving around the best, both on forked processes."""
from __future__ import annotations

import contextlib
import logging
import multiprocessing
import os
import signal
from dataclasses import replace
from typing import Any, Callable, Protocol

import numpy as np

from gaitopt.design.constraint_functions import GaitDesign
from gaitopt.design.dae import GaitDesigner
from gaitopt.design.settings import InjectionPolicy, IntegratorSettings
from gaitopt.core.gait import Gait
from gaitopt.model.biped import BipedModel

log = logging.getLogger(__name__)


class DesignProblem(Protocol):
    """What a design needs of a problem (a :class:`gaitopt.app.spec.ProblemSpec` has it)."""

    params: Any                      # BipedParams
    design: GaitDesign               # S1..S5 targets and gains
    integrator: IntegratorSettings
    injection: InjectionPolicy
    initial: Any                     # .q, .dq: the start posture [rad] and rates [rad/s]
    start_search: Any                # .low, .high [J], .count, .rounds, or None


def score(gait: Gait, relabel: np.ndarray) -> float:
    """Repeatability error of an acceptable step (heel strike, physical impact, knees >= 0),
    +inf otherwise."""
    if not gait.completed or gait.swing_knee_min < 0 or not gait.heel_strike.physical:
        return float("inf")
    return gait.repeatability_error(relabel)


REPEATABILITY_TIE = 1e-3    # rad: repeatability errors this close count as equal
START_ENERGY_TOL = 1e-3     # the refinement's tolerance, relative to the scanned range
REFINE_ROUNDS = 6           # rounds of the refinement, two designs each
MAX_WORKERS = 2             # processes of the start-energy search (the machines have 2 cores)


def default_workers() -> int:
    """Processes for the start-energy search: up to ``MAX_WORKERS``, one per core, and only
    where processes can be forked (a forked worker inherits the built model and the loaded
    compiled DAE, so it starts in milliseconds; elsewhere the search runs in this process)."""
    if "fork" not in multiprocessing.get_all_start_methods():
        return 1
    return max(1, min(MAX_WORKERS, os.cpu_count() or 1))


_SCAN: tuple | None = None      # (designer, q0, dq0, injection) of the search, for the workers


def _worker_ignores_ctrl_c() -> None:
    """A Ctrl-C reaches the whole process group: the parent stops the search (and the
    pool), the workers do not each report it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _design_at(E0: float) -> Gait:
    designer, q0, dq0, injection = _SCAN
    return designer.design(q0, dq0, replace(injection, start_energy=E0))


@contextlib.contextmanager
def _designs(designer, q0, dq0, injection, workers: int):
    """``designs(energies)``: the designs at those start energies, in order, on ``workers``
    processes forked once for the whole search (or here, with one)."""
    global _SCAN
    if workers <= 1:
        yield lambda energies: [designer.design(q0, dq0, replace(injection, start_energy=E0))
                                for E0 in energies]
        return
    _SCAN = (designer, q0, dq0, injection)
    try:
        with multiprocessing.get_context("fork").Pool(workers, _worker_ignores_ctrl_c) as pool:
            yield lambda energies: pool.map(_design_at, energies, chunksize=1)
    finally:
        _SCAN = None


def refinement_points(samples: dict[float, float], tol: float) -> list[float]:
    """One round of the refinement: the midpoints of the two intervals beside the best
    sample (start energy -> score, the least score; at an end of the samples, the one
    interval), each only where it is longer than ``tol``.  Each round halves the bracket
    of the best, so the refinement uses both cores: two designs per round, where Brent's
    method needs one after the other."""
    energies = sorted(samples)
    i = min(range(len(energies)), key=lambda k: (samples[energies[k]], k))
    return [0.5 * (energies[i] + energies[j]) for j in (i - 1, i + 1)
            if 0 <= j < len(energies) and abs(energies[j] - energies[i]) > tol]


def preferred(candidates: list[tuple[float, Gait]]) -> Gait:
    """The search's goal among (score, design) pairs: the best repeatability of the
    positions first, then the least total input among designs within
    ``REPEATABILITY_TIE`` rad of the best; with nothing acceptable, the longest attempt."""
    best_score = min(sc for sc, _ in candidates)
    if not np.isfinite(best_score):
        return max((g for _, g in candidates), key=lambda g: g.step_period)
    near = [g for sc, g in candidates if sc <= best_score + REPEATABILITY_TIE]
    return min(near, key=lambda g: sum(i.dV for i in g.injections))


def design_gait(spec: DesignProblem, model: BipedModel | None = None,
                progress: Callable[[str], None] | None = None,
                workers: int | None = None) -> Gait:
    """Design one step for a ``design`` problem.

    With ``injection.start_energy = "auto"`` the start energy is scanned over
    ``[start_energy_low, start_energy_high]``, then refined for up to
    ``start_energy_rounds`` (by default ``REFINE_ROUNDS``) rounds of
    :func:`refinement_points` around the best acceptable design (a bracket halved each
    round, to ``START_ENERGY_TOL`` of the range).  Fewer rounds are a faster search that
    stops on a coarser bracket (README.md's Speed section has the trade for the thesis
    cases).  The acceptable step (heel strike, physical impact, no knee hyperextension)
    with the smallest repeatability error is kept (among those within
    ``REPEATABILITY_TIE`` of the best, the one with the least total input); its
    ``info["start_energy_scan"]`` lists every candidate.  The designs run on ``workers``
    processes (by default :func:`default_workers`); they change only the time: the
    candidates and every design are the same as in one process.
    """
    model = model or BipedModel(spec.params)
    designer = GaitDesigner(model, spec.design, spec.integrator)
    q0, dq0 = np.array(spec.initial.q), np.array(spec.initial.dq)
    if spec.start_search is None:
        return designer.design(q0, dq0, spec.injection)
    s = spec.start_search
    scan: list[dict] = []
    cache: dict[float, tuple[float, Gait]] = {}

    def record(E0: float, gait: Gait) -> None:
        cache[E0] = (score(gait, model.R), gait)
        scan.append({"start_energy": E0, "status": gait.status,
                     "repeatability_error": gait.repeatability_error(model.R),
                     "step_period": gait.step_period,
                     "energy_input": sum(i.dV for i in gait.injections),
                     "mid_step_injections": sum(1 for i in gait.injections
                                                if i.kind == "impasse")})
        if progress:
            progress(f"start energy {E0:7.3f} J: {gait.status}, repeatability "
                     f"{scan[-1]['repeatability_error']:.3f} rad")

    energies = [float(E) for E in np.linspace(s.low, s.high, s.count)]
    with _designs(designer, q0, dq0, spec.injection,
                  default_workers() if workers is None else workers) as designs:
        for _ in range(1 + s.rounds):      # the scan, then the refinement's rounds
            for E0, gait in zip(energies, designs(energies)):
                record(E0, gait)
            scores = {E0: sc for E0, (sc, _) in cache.items()}
            if not np.isfinite(min(scores.values())):
                break                      # nothing acceptable to refine
            energies = refinement_points(scores, START_ENERGY_TOL * (s.high - s.low))
            if not energies:
                break
    best = preferred(list(cache.values()))
    info = {**best.info, "start_energy": best.injections[0].dV if best.injections else None,
            "start_energy_scan": sorted(scan, key=lambda r: r["start_energy"])}
    object.__setattr__(best, "info", info)
    return best
