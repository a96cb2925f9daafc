"""Independent checks of a solved cycle of domains (:mod:`gaitopt.nlp.cycle`).

None of them reuses the NLP's constraint expressions:

* **replay**: each mesh interval integrated by SciPy's DOP853 (rtol 1e-9) through the
  domain's *explicit* constrained dynamics (the KKT solve of
  :meth:`FloatingModel.forward_dynamics`, not the NLP's implicit residual) under the
  collocated torques, from its start node; the end node's distance from the collocated
  one (and, reported only, the same over the whole domain, open loop);
* **flight**: the centre of mass on a parabola (ẍ = 0, ÿ = −g: the least-squares fit's
  residual) and the angular momentum about it constant (Σ r × m v + I ω, from the links'
  directions);
* **contact**: the feet on the ground staying there (height and slip between the points,
  on the scheme's interpolant), the normal forces positive (before a lift-off's last
  point), |F_t| ≤ μ F_n;
* **impacts**: the impact recomputed by its own KKT solve, the impulses positive and
  inside the cone, the new contacts at rest after it;
* **guards**: a landing foot on the ground and moving down at the end of its domain, a
  lifting foot's force zero there;
* the feet off the ground above it between the points, the free knees not
  hyperextended, the locked ones held (their flexion's drift), a knee strike's impulse
  pushing against hyperextension and the knee closing onto its stop.

Tolerances (module constants) are stated with each number in ``summary.json``.
"""
from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from gaitopt.model.floating import CONTACT_NAMES
from gaitopt.nlp.cycle_spec import LOCK_NAMES, edge_feet, edge_locks

#: |contact height| and slip allowed between the points [m].
CONTACT_TOL = 1e-4
#: a free foot's depth below ground allowed between the points [m].
GROUND_TOL = 1e-3
#: the replay's error over one mesh interval allowed (max over z and ż: rad, m, per s).
REPLAY_TOL = 1e-3
#: the flight parabola's residual [m] and the momentum's spread (relative to
#: :func:`momentum_scale`) allowed.
FLIGHT_TOL = 1e-4
#: an impulse below this many N s per kg of the robot is no impact (a soft touchdown): its
#: tangential-to-normal ratio is not a friction the ground must supply.
IMPULSE_FLOOR = 1e-6
#: the guards' residuals [m, N] and the impact's recomputation error allowed.
GUARD_TOL = 1e-5


def _interp(lay, v: dict, refine: int = 10) -> dict:
    vals = {"q": v["z"], "dq": v["dz"], "ddq": v["ddz"], "tau": v["u"]}
    out = lay.interpolate(v["T"], vals, refine)
    return {"t": out["t"], "z": out["q"], "dz": out["dq"], "u": out["tau"]}


def _replay(nlp, i: int, v: dict) -> tuple[float, float]:
    """DOP853 through domain i under the collocated torques (the scheme's interpolant: a
    polynomial through the interval's points, so the integrator meets no kinks inside an
    interval): from every mesh node to the next (the scheme's local error: the largest
    gap, the check) and from the domain's start to its end (open loop, an unstable
    walker's error grows: reported, not checked)."""
    d, lay, fm = nlp.spec.domains[i], nlp.layouts[i], nlp.model
    fd = fm.forward_dynamics(d.contacts, d.locks)
    t_pts = v["T"] * lay.point_fractions()
    nf = fm.nf
    nodes = [lay.node_index(k) for k in range(lay.n_intervals + 1)]
    polys = []
    for k in range(lay.n_intervals):
        idx = lay.interval_points(k)
        tk = t_pts[idx]
        polys.append(np.polyfit(tk - tk[0], v["u"][idx], len(idx) - 1))

    def rhs_of(k):
        P, t0 = polys[k], t_pts[nodes[k]]

        def rhs(t, y):
            s = t - t0
            u = sum(P[j] * s ** (len(P) - 1 - j) for j in range(len(P)))
            ddz, _ = fd(y[:nf], y[nf:], u)
            return np.r_[y[nf:], np.array(ddz).ravel()]
        return rhs

    def run(k, y0):
        sol = solve_ivp(rhs_of(k), (t_pts[nodes[k]], t_pts[nodes[k + 1]]), y0,
                        method="DOP853", rtol=1e-9, atol=1e-9)
        return sol.y[:, -1] if sol.success else np.full_like(y0, np.inf)
    state = lambda p: np.r_[v["z"][p], v["dz"][p]]
    local, y = 0.0, state(0)
    for k in range(lay.n_intervals):
        end = state(nodes[k + 1])
        local = max(local, float(np.max(np.abs(run(k, state(nodes[k])) - end))))
        y = run(k, y)
    return local, float(np.max(np.abs(y - state(nodes[-1]))))


def _flight(fm, f: dict, g: float) -> tuple[float, float]:
    """The COM's distance from its best parabola with ÿ = −g, ẍ = 0 [m], and the angular
    momentum's spread about it."""
    t = f["t"]
    c = np.array([np.array(fm.com(z)).ravel() for z in f["z"]])
    A = np.c_[np.ones_like(t), t]
    rx = c[:, 0] - A @ np.linalg.lstsq(A, c[:, 0], rcond=None)[0]
    yb = c[:, 1] + 0.5 * g * t ** 2
    ry = yb - A @ np.linalg.lstsq(A, yb, rcond=None)[0]
    L = np.array([float(fm.angular_momentum(z, dz)) for z, dz in zip(f["z"], f["dz"])])
    return float(max(np.abs(rx).max(), np.abs(ry).max())), float(L.max() - L.min())


def momentum_scale(robot) -> float:
    """M l √(g l): the angular momentum a walker of mass M and leg l has at the speed
    √(g l), the scale the flight's momentum spread is measured on."""
    return float(robot.total_mass * robot.leg_length * np.sqrt(robot.g * robot.leg_length))


def _contacts(nlp, i: int, v: dict, f: dict, out: dict) -> None:
    d, fm = nlp.spec.domains[i], nlp.model
    feet = np.array([np.array(fm.feet(z)) for z in f["z"]])      # (k, 2, 2): xy, foot
    nxt = nlp.spec.domains[(i + 1) % len(nlp.spec.domains)]
    _, lifted = edge_feet(d, nxt)
    for k, foot in enumerate(CONTACT_NAMES):
        if foot in d.contacts:
            c = d.contacts.index(foot)
            lt, ln = v["lam"][:, 2 * c], v["lam"][:, 2 * c + 1]
            inner = ln[:-1] if foot in lifted else ln
            out["contact_height"] = max(out["contact_height"], float(np.abs(feet[:, 1, k]).max()))
            out["contact_slip"] = max(out["contact_slip"],
                                      float(np.ptp(feet[:, 0, k])))
            out["normal_force_min"] = min(out["normal_force_min"], float(inner.min()))
            ok = ln > 1e-6 * max(ln.max(), 1.0)
            ratio = float(np.max(np.abs(lt[ok]) / ln[ok])) if ok.any() else 0.0
            out["friction_ratio_max"] = max(out["friction_ratio_max"], ratio)
        else:
            out["free_foot_min_height"] = min(out["free_foot_min_height"],
                                              float(feet[:, 1, k].min()))


def _edge(nlp, i: int, v: dict, e: dict | None, out: dict) -> None:
    d, fm = nlp.spec.domains[i], nlp.model
    nxt = nlp.spec.domains[(i + 1) % len(nlp.spec.domains)]
    landed, lifted = edge_feet(d, nxt)
    z, dz = v["z"][-1], v["dz"][-1]
    feet = np.array(fm.feet(z))
    vel = np.array(fm.feet_velocity(z, dz))
    for foot in landed:
        k = CONTACT_NAMES.index(foot)
        out["guard_error"] = max(out["guard_error"], abs(float(feet[1, k])))
        out["touchdown_speed_min"] = min(out["touchdown_speed_min"], -float(vel[1, k]))
    for foot in lifted if d.guard == "lift_off" else ():     # (an impact lifts the rest)
        c = d.contacts.index(foot)
        out["guard_error"] = max(out["guard_error"], abs(float(v["lam"][-1, 2 * c + 1])))
    if d.guard == "knee_lock":
        A = fm.lock_rows(edge_locks(d, nxt)[0])
        out["guard_error"] = max(out["guard_error"], float(np.abs(A @ z).max()))
        out["knee_closing_rate_min"] = min(out["knee_closing_rate_min"],
                                           -float((A @ dz).max()))
    if e is None:
        return
    contacts, locks = nlp.impact_set(i)
    dzp, Lam = (np.array(a).ravel() for a in fm.impact(contacts, locks)(z, dz))
    engaged, _ = edge_locks(d, nxt)
    for knee in engaged:                      # the knee's stop pushes: impulse ≥ 0
        out["knee_strike_impulse_min"] = min(out["knee_strike_impulse_min"],
                                             float(Lam[2 * len(contacts) + locks.index(knee)]))
    if locks:
        A = fm.lock_rows(locks)
        out["impact_contact_speed"] = max(out["impact_contact_speed"],
                                          float(np.abs(A @ dzp).max()))
    out["impact_error"] = max(out["impact_error"], float(np.abs(dzp - e["dz_plus"]).max()))
    after = np.array(fm.feet_velocity(z, dzp))
    for c, foot in enumerate(contacts):
        k = CONTACT_NAMES.index(foot)
        out["impact_contact_speed"] = max(out["impact_contact_speed"],
                                          float(np.abs(after[:, k]).max()))
        out["impulse_normal_min"] = min(out["impulse_normal_min"], float(Lam[2 * c + 1]))
        if Lam[2 * c + 1] > IMPULSE_FLOOR * fm.total_mass:     # (a soft landing: none)
            out["impulse_friction_ratio"] = max(out["impulse_friction_ratio"],
                                                abs(float(Lam[2 * c])) / float(Lam[2 * c + 1]))
    for foot in CONTACT_NAMES:                # a foot left on the ground must lift
        k = CONTACT_NAMES.index(foot)
        if foot not in contacts and abs(feet[1, k]) < 1e-6 and after[1, k] < 0:
            out["impact_failures"].append(f"{d.name}: {foot} on the ground pushed down by "
                                          f"the impact ({after[1, k]:.3g} m/s)")


def verify_cycle(nlp, sol) -> tuple[dict, list[str]]:
    """The checks of the module docstring: numbers, and what failed (empty: verified)."""
    fm, g = nlp.model, nlp.robot.g
    out = {"replay_error": 0.0, "open_loop_replay_error": 0.0, "flight_parabola_error": 0.0,
           "flight_momentum_spread": 0.0,
           "contact_height": 0.0, "contact_slip": 0.0, "normal_force_min": np.inf,
           "friction_ratio_max": 0.0, "free_foot_min_height": np.inf, "guard_error": 0.0,
           "touchdown_speed_min": np.inf, "impact_error": 0.0, "impact_contact_speed": 0.0,
           "impulse_normal_min": np.inf, "impulse_friction_ratio": 0.0, "knee_min": np.inf,
           "locked_knee_drift": 0.0, "knee_strike_impulse_min": np.inf,
           "knee_closing_rate_min": np.inf,
           "impact_failures": []}
    K = np.asarray(nlp.robot.knee_matrix)
    for i, (d, v, e) in enumerate(zip(nlp.spec.domains, sol.values, sol.edges)):
        f = _interp(nlp.layouts[i], v)
        local, whole = _replay(nlp, i, v)
        out["replay_error"] = max(out["replay_error"], local)
        out["open_loop_replay_error"] = max(out["open_loop_replay_error"], whole)
        if not d.contacts:
            par, mom = _flight(fm, f, g)
            out["flight_parabola_error"] = max(out["flight_parabola_error"], par)
            out["flight_momentum_spread"] = max(out["flight_momentum_spread"],
                                                mom / momentum_scale(nlp.robot))
        _contacts(nlp, i, v, f, out)
        _edge(nlp, i, v, e, out)
        if len(K):
            flex = f["z"][:, :nlp.robot.n] @ K.T
            free = [r for r, knee in enumerate(LOCK_NAMES[:len(K)])
                    if knee not in d.locks] if len(K) == 2 else list(range(len(K)))
            if free:
                out["knee_min"] = min(out["knee_min"], float(flex[:, free].min()))
            if d.locks:
                A = nlp.model.lock_rows(d.locks)
                out["locked_knee_drift"] = max(out["locked_knee_drift"],
                                               float(np.abs(f["z"] @ A.T).max()))
    fails = list(out.pop("impact_failures"))
    s, mu = nlp.spec, nlp.spec.friction
    # a landing foot moves down at least as fast as the problem asks; a problem that lets
    # it land at rest (a soft touchdown: no impact) has zero impulses, > 0 otherwise
    soft = s.touchdown_speed_min - 1e-6 if s.touchdown_speed_min > 0 else -1e-6
    checks = [("replay_error", out["replay_error"] <= REPLAY_TOL, REPLAY_TOL),
              ("flight_parabola_error", out["flight_parabola_error"] <= FLIGHT_TOL, FLIGHT_TOL),
              ("flight_momentum_spread", out["flight_momentum_spread"] <= FLIGHT_TOL,
               FLIGHT_TOL),
              ("contact_height", out["contact_height"] <= CONTACT_TOL, CONTACT_TOL),
              ("contact_slip", out["contact_slip"] <= CONTACT_TOL, CONTACT_TOL),
              ("normal_force_min", out["normal_force_min"] > 0, 0.0),
              ("friction_ratio_max", out["friction_ratio_max"] <= mu + 1e-6, mu),
              ("free_foot_min_height", out["free_foot_min_height"] >= -GROUND_TOL,
               -GROUND_TOL),
              ("guard_error", out["guard_error"] <= GUARD_TOL, GUARD_TOL),
              ("touchdown_speed_min", out["touchdown_speed_min"] >= soft, soft),
              ("impact_error", out["impact_error"] <= GUARD_TOL, GUARD_TOL),
              ("impact_contact_speed", out["impact_contact_speed"] <= GUARD_TOL, GUARD_TOL),
              ("impulse_normal_min", out["impulse_normal_min"] > 0
               if s.touchdown_speed_min > 0 else out["impulse_normal_min"] >= -GUARD_TOL,
               0.0 if s.touchdown_speed_min > 0 else -GUARD_TOL),
              ("impulse_friction_ratio", out["impulse_friction_ratio"] <= mu + 1e-6, mu),
              ("knee_min", out["knee_min"] >= s.knee_min - 1e-3, s.knee_min - 1e-3),
              ("locked_knee_drift", out["locked_knee_drift"] <= CONTACT_TOL, CONTACT_TOL),
              ("knee_strike_impulse_min", out["knee_strike_impulse_min"] >= -GUARD_TOL,
               -GUARD_TOL),
              ("knee_closing_rate_min", out["knee_closing_rate_min"] >= -1e-9, 0.0)]
    for key, ok, tol in checks:
        if not ok:
            fails.append(f"{key} = {out[key]:.3g} (allowed: {tol:g})")
    clean = {k: (None if not np.isfinite(x) else float(x)) for k, x in out.items()}
    return clean, fails
