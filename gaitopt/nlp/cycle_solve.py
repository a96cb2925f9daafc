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
from gaitopt.nlp.cycle_verify import IMPULSE_FLOOR, verify_cycle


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
        c = 2 * len(d.contacts)
        forces = _force_numbers(v["lam"][:, :c])
        friction = max(friction, forces["friction_required"] or 0.0)
        locks = v["lam"][:, c:]
        domains.append({"name": d.name, "contacts": list(d.contacts), "locks": list(d.locks),
                        "duration": v["T"], "fraction": v["T"] / period,
                        "intervals": d.intervals, **forces,
                        "lock_torque_min": float(locks.min()) if locks.size else None,
                        "lock_torque_max": float(locks.max()) if locks.size else None})
        nxt = spec.domains[(i + 1) % len(spec.domains)]
        edge = {"from": d.name, "to": nxt.name, "guard": d.guard, "reset": d.reset,
                "relabel": d.relabel, "impulse": None}
        if e is not None:
            feet, knees = nlp.impact_set(i)
            imp = np.asarray(e["impulse"])[:2 * len(feet)].reshape(-1, 2)
            edge["impulse"] = {foot: {"tangential": float(a), "normal": float(b)}
                               for foot, (a, b) in zip(feet, imp)}
            edge["knee_impulse"] = {k: float(x) for k, x in
                                    zip(knees, np.asarray(e["impulse"])[2 * len(feet):])}
            for a, b in imp:
                if b > IMPULSE_FLOOR * nlp.model.total_mass:      # (a soft landing: none)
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


def cold_solve(nlp: CycleNLP, speed: float | None = None,
               progress: Callable[[str], None] | None = None) -> CycleSolution:
    """From the first guess: solved on a mesh of half the intervals first (cheaper, and
    more often convergent from a crude guess), that solution interpolated onto the
    problem's mesh and solved again; the half mesh's failure falls back to solving the
    full mesh from the guess.  Iterations and time are the two solves' sums."""
    from dataclasses import replace
    spec = nlp.spec
    half = replace(spec, domains=tuple(replace(d, intervals=max(4, d.intervals // 2))
                                       for d in spec.domains))
    coarse = nlp.coarse = nlp.coarse or CycleNLP(nlp.robot, half)    # built once per NLP
    first = coarse.solve(cycle_guess(coarse, speed), progress=progress, speed=speed)
    w0 = interpolated(nlp, coarse, first) if first.solved else cycle_guess(nlp, speed)
    sol = nlp.solve(w0, progress=progress, speed=speed)
    if not sol.solved and first.solved:
        sol = nlp.solve(cycle_guess(nlp, speed), progress=progress, speed=speed)
    return replace(sol, iterations=sol.iterations + first.iterations,
                   solve_time_s=sol.solve_time_s + first.solve_time_s)


def solve_cycle(robot, spec, progress: Callable[[str], None] | None = None
                ) -> tuple[CycleNLP, CycleResult]:
    """Build the NLP of ``spec`` for ``robot``, solve it cold (:func:`cold_solve`) and
    verify it."""
    nlp = CycleNLP(robot, spec)
    if progress:
        progress(f"{spec.name}: NLP built in {nlp.build_time_s:.2f} s "
                 f"({nlp.w.numel()} variables, {len(nlp.lbg)} constraints)")
    return nlp, finish(nlp, cold_solve(nlp, progress=progress))


def sweep_speeds(nlp: CycleNLP, speeds: Sequence[float], start: CycleSolution | None = None,
                 progress: Callable[[str], None] | None = None) -> list[CycleResult]:
    """Solve at each speed in turn on one built NLP, warm-started from the last solved
    neighbour's primal point (the first from ``start``, or cold); a speed whose warm
    start fails, or is not verified, is solved cold (:func:`cold_solve`) as well, and the
    better of the two kept (verified first, then the lower objective).  Primal only: with Ipopt's
    multipliers as well (``warm_start_init_point``) RABBIT's sweep from 1 m/s took 550 to
    1000 iterations a speed and ended in worse optima (objective 3160 against 2248 at
    1.5 m/s), the primal point alone 51 to 384."""
    def _better(a: CycleResult, b: CycleResult) -> bool:
        """Verified beats unverified beats failed; then the lower objective."""
        rank = {"solved": 0, "verification_failed": 1, "failed": 2}
        ka, kb = rank[a.summary["status"]], rank[b.summary["status"]]
        return ka < kb or (ka == kb and a.solution.objective < b.solution.objective)

    out, warm = [], start
    for v in speeds:
        t0 = time.perf_counter()
        res = None if warm is None else finish(nlp, nlp.solve(warm.w, speed=v))
        if res is None or res.summary["status"] != "solved":
            cold = finish(nlp, cold_solve(nlp, v))
            res = cold if res is None or _better(cold, res) else res
        sol = res.solution
        out.append(res)
        if sol.solved:
            warm = sol
        if progress:
            progress(f"{nlp.spec.name}: {v:.3g} m/s {res.summary['status']} "
                     f"({sol.iterations} iterations, {time.perf_counter() - t0:.2f} s)")
    return out
