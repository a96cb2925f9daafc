"""Solving cycles of domains: one gait from the first guess, speed sweeps warm-started from
the neighbour, and the numbers a cycle is judged by (per domain and for the cycle).

``summary`` keys (the public ones of ``summary.json``): ``status`` (``solved``,
``verification_failed``), ``speed``, ``stride_length`` (the distance the cycle advances:
one step), ``period``, ``flight_fraction``, ``double_support_fraction``,
``friction_required`` (the largest |F_t|/F_n of every force and impulse), and per domain
``domains[k]``: ``name``, ``contacts``, ``duration``, ``fraction``, ``normal_force_min``,
``normal_force_max``, ``tangential_force_max`` [N], ``friction_required``; per edge
``edges[k]``: ``from``, ``to``, ``guard``, ``reset``, ``relabel``, ``impulse`` [N s] per
landing foot.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from gaitopt.nlp.cycle import CycleNLP, CycleSolution
from gaitopt.nlp.cycle_guess import cycle_guess
from gaitopt.nlp.cycle_verify import verify_cycle


@dataclass(frozen=True)
class CycleResult:
    """A solved cycle with its checks and summary."""

    solution: CycleSolution
    checks: dict
    failures: tuple[str, ...]
    summary: dict


def _force_numbers(lam: np.ndarray) -> dict:
    if not lam.size:
        return {"normal_force_min": None, "normal_force_max": None,
                "tangential_force_max": None, "friction_required": None}
    n, t = lam[:, 1::2], lam[:, 0::2]
    ok = n > 1e-6 * max(float(n.max()), 1.0)
    ratio = float(np.max(np.abs(t[ok]) / n[ok])) if ok.any() else 0.0
    return {"normal_force_min": float(n.min()), "normal_force_max": float(n.max()),
            "tangential_force_max": float(np.abs(t).max()), "friction_required": ratio}


def summarize(nlp: CycleNLP, sol: CycleSolution, checks: dict, failures) -> dict:
    """The summary of the module docstring."""
    spec = nlp.spec
    period = sum(v["T"] for v in sol.values)
    stride = nlp.stride_of(sol.w)
    domains, edges, friction = [], [], 0.0
    for i, (d, v, e) in enumerate(zip(spec.domains, sol.values, sol.edges)):
        forces = _force_numbers(v["lam"])
        friction = max(friction, forces["friction_required"] or 0.0)
        domains.append({"name": d.name, "contacts": list(d.contacts), "duration": v["T"],
                        "fraction": v["T"] / period, "intervals": d.intervals, **forces})
        nxt = spec.domains[(i + 1) % len(spec.domains)]
        edge = {"from": d.name, "to": nxt.name, "guard": d.guard, "reset": d.reset,
                "relabel": d.relabel, "impulse": None}
        if e is not None:
            imp = np.asarray(e["impulse"]).reshape(-1, 2)
            edge["impulse"] = {foot: {"tangential": float(a), "normal": float(b)}
                               for foot, (a, b) in zip(nlp.impact_contacts(i), imp)}
            for a, b in imp:
                if b > 0:
                    friction = max(friction, abs(a) / b)
        edges.append(edge)
    frac = lambda k: sum(x["fraction"] for x in domains if len(x["contacts"]) == k)
    status = ("solved" if sol.solved and not failures else
              "verification_failed" if sol.solved else "failed")
    return {"status": status, "ipopt_status": sol.status, "iterations": sol.iterations,
            "solve_time_s": sol.solve_time_s, "build_time_s": sol.build_time_s,
            "objective": sol.objective, "speed": stride / period, "speed_target": sol.speed,
            "stride_length": stride, "period": period, "flight_fraction": frac(0),
            "double_support_fraction": frac(2), "friction_required": friction,
            "friction_limit": spec.friction, "domains": domains, "edges": edges,
            "verification": checks, "verification_failures": list(failures),
            "worst_constraint": max(sol.violations.items(), key=lambda kv: kv[1])[0],
            "worst_violation": max(sol.violations.values())}


def finish(nlp: CycleNLP, sol: CycleSolution) -> CycleResult:
    """Verify a solution (only a converged one) and summarise it."""
    checks, failures = verify_cycle(nlp, sol) if sol.solved else ({}, [])
    return CycleResult(sol, checks, tuple(failures), summarize(nlp, sol, checks, failures))


def interpolated(fine: CycleNLP, coarse: CycleNLP, sol: CycleSolution) -> np.ndarray:
    """``sol`` of the coarse mesh on the fine one: states, accelerations and torques from
    the coarse scheme's interpolants, forces linear between its points."""
    domains = []
    for lf, lc, v in zip(fine.layouts, coarse.layouts, sol.values):
        f = lc.interpolate(v["T"], {"q": v["z"], "dq": v["dz"], "ddq": v["ddz"],
                                    "tau": v["u"]}, refine=20)
        t_new, t_pts = v["T"] * lf.point_fractions(), v["T"] * lc.point_fractions()
        at = lambda t, A: np.column_stack([np.interp(t_new, t, A[:, j])
                                           for j in range(A.shape[1])]) if A.shape[1] else \
            np.zeros((len(t_new), 0))
        domains.append({"T": v["T"], "z": at(f["t"], f["q"]), "dz": at(f["t"], f["dq"]),
                        "ddz": at(f["t"], f["ddq"]), "u": at(f["t"], f["tau"]),
                        "lam": at(t_pts, v["lam"])})
    return fine.pack(domains, list(sol.edges))


def solve_cycle(robot, spec, progress: Callable[[str], None] | None = None
                ) -> tuple[CycleNLP, CycleResult]:
    """Build the NLP of ``spec`` for ``robot``, solve it, verify it.  The first guess is
    solved on a mesh of half the intervals first (cheaper, and more often convergent from
    a crude guess), that solution interpolated onto the problem's mesh and solved again;
    the half mesh's failure falls back to solving the full mesh from the guess."""
    from dataclasses import replace
    nlp = CycleNLP(robot, spec)
    if progress:
        progress(f"{spec.name}: NLP built in {nlp.build_time_s:.2f} s "
                 f"({nlp.w.numel()} variables, {len(nlp.lbg)} constraints)")
    half = replace(spec, domains=tuple(replace(d, intervals=max(4, d.intervals // 2))
                                       for d in spec.domains))
    coarse = CycleNLP(robot, half)
    first = coarse.solve(cycle_guess(coarse), progress=progress)
    w0 = interpolated(nlp, coarse, first) if first.solved else cycle_guess(nlp)
    sol = nlp.solve(w0, progress=progress)
    if not sol.solved and first.solved:
        sol = nlp.solve(cycle_guess(nlp), progress=progress)
    object.__setattr__(sol, "iterations", sol.iterations + first.iterations)
    object.__setattr__(sol, "solve_time_s", sol.solve_time_s + first.solve_time_s)
    return nlp, finish(nlp, sol)


def sweep_speeds(nlp: CycleNLP, speeds: Sequence[float], start: CycleSolution | None = None,
                 progress: Callable[[str], None] | None = None) -> list[CycleResult]:
    """Solve at each speed in turn, warm-started (primal and dual) from the last solved
    neighbour (the first from ``start`` or the first guess); one built NLP throughout."""
    out, warm = [], start
    for v in speeds:
        t0 = time.perf_counter()
        if warm is None:
            sol = nlp.solve(cycle_guess(nlp, v), speed=v)
        else:
            sol = nlp.solve(warm.w, warm.multipliers, speed=v)
            if not sol.solved:                  # a cold start before giving the speed up
                sol = nlp.solve(cycle_guess(nlp, v), speed=v)
        res = finish(nlp, sol)
        out.append(res)
        if sol.solved:
            warm = sol
        if progress:
            progress(f"{nlp.spec.name}: {v:.3g} m/s {res.summary['status']} "
                     f"({sol.iterations} iterations, {time.perf_counter() - t0:.2f} s)")
    return out
