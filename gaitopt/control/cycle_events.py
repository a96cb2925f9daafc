"""Where a domain of the hybrid loop ends, and whether its edge is physical.

* :func:`first_event`: the first control period of a chunk in which a guard or a fall
  check crosses its threshold (:data:`~gaitopt.control.domain_period.EVENT_NAMES`);
* :func:`locate`: the instant inside that period, by the Illinois method on the period's
  length (the torque is held over the period, so every signal is smooth in it);
* :func:`apply_edge`: the edge's reset at that instant — the plastic impact with the next
  contact set, or none at a lift-off — and the support exchange, with its checks: a landing
  foot moving down, every foot of the impact pushed (Λ_n > 0, at most a round-off pull on a
  foot already down) and inside the friction cone (|Λ_t| ≤ μ Λ_n), the feet that leave the
  ground moving up.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from gaitopt.core.cycle_gait import ident
from gaitopt.model.floating import CONTACT_NAMES

#: A foot off the ground may be this far below it before it is a contact [m].
GROUND_TOL = 1e-5
#: Impulses below this many N s per kg of the robot are round-off (a soft touchdown).
IMPULSE_FLOOR = 1e-6
#: The located instant's accuracy [s].
TIME_TOL = 1e-9


def _margins(ev: np.ndarray, tau, settings, late_at: float) -> dict[str, np.ndarray]:
    """Every check as a margin that is negative where it has tripped."""
    return {"guard": ev[0], "free_foot": ev[1] + GROUND_TOL, "normal": ev[2],
            "friction": ev[3], "hip_height": ev[4] - settings.min_hip_height,
            "torso_angle": settings.max_torso_tilt - np.abs(ev[5]),
            "late": late_at - np.asarray(tau)}


def first_event(ev: np.ndarray, tau: np.ndarray, settings, late_at: float) -> int | None:
    """The index of the first period (columns of ``ev``, τ after each) in which any check
    trips, or None."""
    low = np.array([0.0, -GROUND_TOL, 0.0, 0.0, settings.min_hip_height])[:, None]
    tripped = ((ev[:5] <= low).any(axis=0) | (np.abs(ev[5]) >= settings.max_torso_tilt)
               | (np.asarray(tau) >= late_at)           # = any margin of _margins <= 0
               | ~np.isfinite(ev).all(axis=0))          # or a state gone non-finite
    hits = np.flatnonzero(tripped)
    return int(hits[0]) if len(hits) else None


def locate(period, x, s, tau: float, gains, Tf: float, settings, late_at: float,
           time_tol: float = TIME_TOL) -> tuple[str, float]:
    """Which check trips first inside the period that starts at (x, s, τ), and after how
    long (Illinois on dt ∈ (0, T_f]; the guard wins a tie with no other; ``non_finite``
    at T_f if the period ends in a non-finite state)."""
    def margins(dt: float) -> dict[str, float]:
        ev = np.asarray(period(x, s, tau, dt, gains)[4]).ravel()
        return {k: float(np.ravel(v)[0]) for k, v in _margins(ev[:, None], [tau + dt], settings,
                                                 late_at).items()}
    end = margins(Tf)
    if not all(np.isfinite(v) for v in end.values()):
        return "non_finite", Tf
    best = ("", Tf + 1.0)
    for kind, value in end.items():
        if value > 0:
            continue
        if kind == "late":
            dt = max(late_at - tau, 0.0)
        else:
            dt = _illinois(lambda h: margins(h)[kind], 0.0, Tf, value, time_tol)
        if dt < best[1] or (dt == best[1] and kind == "guard"):
            best = (kind, dt)
    return best


def _illinois(f, a: float, b: float, fb: float, tol: float = TIME_TOL) -> float:
    """The root of f in [a, b] with f(b) ≤ 0 < f(a) (a = 0 is the period's start, where
    the check held), to :data:`TIME_TOL` (the last two estimates that close); the end of
    the bracket where f ≤ 0, so the state returned has tripped the check."""
    fa = f(a) if a > 0 else f(1e-14)
    if fa <= 0:
        return a
    side, last = 0, None
    for _ in range(60):
        c = b - fb * (b - a) / (fb - fa)
        fc = f(c)
        if fc <= 0:
            b, fb = c, fc
            if side == -1:
                fa /= 2
            side = -1
        else:
            a, fa = c, fc
            if side == 1:
                fb /= 2
            side = 1
        if b - a < tol:
            break
        if last is not None and abs(c - last) < tol:
            if fc <= 0:
                return c
            nudge = min(c + 2 * tol, b)          # just past the root: a tripped state
            if f(nudge) <= 0:
                return nudge
        last = c
    return b


@dataclass(frozen=True)
class EdgeOutcome:
    """An edge's reset: the state after it, whether it is physical (and if not, why), its
    kind (touchdown, lift_off) and what ``transitions`` records of it."""

    ok: bool
    reason: str
    kind: str
    x: np.ndarray
    record: dict


def edge_function(fm, d) -> ca.Function:
    """``edge_<domain>(x) -> (x_plus, Lam, V_minus, V_plus, P)`` of domain ``d``'s edge:
    the state after the reset and the support exchange, the impact's impulses (none at a
    lift-off), both feet's velocities (2 x 2) before and after the reset and their places
    (for :func:`apply_edge`, and differentiable for the cycle's map)."""
    nf = fm.nf
    x = ca.MX.sym("x", 2 * nf)
    z, dz = x[:nf], x[nf:]
    if d.reset == "impact":
        dz_plus, Lam = fm.impact(d.impact_contacts)(z, dz)
    else:
        dz_plus, Lam = dz, ca.MX(0, 1)
    zr, dzr = fm.relabel(z, dz_plus) if d.relabel else (z, dz_plus)
    return ca.Function(f"edge_{ident(d.name)}", [x],
                       [ca.vertcat(zr, dzr), Lam, fm.feet_velocity(z, dz),
                        fm.feet_velocity(z, dz_plus), fm.feet(z)],
                       ["x"], ["x_plus", "Lam", "V_minus", "V_plus", "P"])


def apply_edge(edge, d, x: np.ndarray, friction: float, total_mass: float,
               guard: float = 0.0) -> EdgeOutcome:
    """The reset of domain ``d``'s edge at state ``x`` (module docstring), by its
    :func:`edge_function` ``edge`` (any callable returning its outputs, flattened);
    ``guard``: the guard's value there as the period computed it (the lifting foot's
    normal force [N], or the landing foot's height [m]), recorded: ≈ 0 where the guard
    crossed inside a period, below 0 where the held torque's step at a sample instant
    moved the force through zero at once."""
    x_plus, Lam, V, Vp, P = edge(x)
    V, Vp, P = (np.asarray(a).reshape(2, 2, order="F") for a in (V, Vp, P))
    Lam = np.asarray(Lam).ravel()
    col = {c: CONTACT_NAMES.index(c) for c in CONTACT_NAMES}
    floor = IMPULSE_FLOOR * total_mass
    problems, record = [], {}
    if d.reset == "impact":
        for c in d.landing:
            if V[1, col[c]] >= 0:
                problems.append(f"the {c.replace('_', ' ')} touched down moving up "
                                f"({V[1, col[c]]:.3g} m/s)")
        record["impulse"] = {}
        for j, c in enumerate(d.impact_contacts):
            lt, ln = float(Lam[2 * j]), float(Lam[2 * j + 1])
            record["impulse"][c] = {"tangential": lt, "normal": ln}
            if ln < -floor or (c in d.landing and ln <= 0):
                problems.append(f"the impact's normal impulse on the {c.replace('_', ' ')} "
                                f"would pull ({ln:.3g} N s)")
            elif ln > floor and abs(lt) > friction * ln:
                problems.append(f"the {c.replace('_', ' ')} slipped at the impact "
                                f"(|Λ_t|/Λ_n = {abs(lt) / ln:.3g} > μ = {friction:g})")
        record["height"] = {c: float(guard) for c in d.landing}
        kind = "touchdown"
    else:
        kind = "lift_off" if d.guard == "lift_off" else d.guard
        record["force"] = {c: float(guard) for c in d.lifting}
    for c in CONTACT_NAMES:
        if c in d.impact_contacts or (c in d.contacts and c not in d.lifting):
            continue
        if P[1, col[c]] < GROUND_TOL and Vp[1, col[c]] < -1e-6:
            problems.append(f"the {c.replace('_', ' ')} leaves the ground moving down "
                            f"({Vp[1, col[c]]:.3g} m/s)")
    record["feet_velocity"] = {c: Vp[:, col[c]].tolist() for c in CONTACT_NAMES}
    return EdgeOutcome(not problems, "; ".join(problems), kind, np.asarray(x_plus).ravel(),
                       record)
