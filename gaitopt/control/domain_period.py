"""One domain's control period and a chunk of periods, as CasADi Functions (compiled to C)::

    period(x, s, tau, dt, gains, offset) -> (x_next, s_next, u, y, events, dy)
    chunk(x, s, tau, gains, offset) -> (X, S, TAU, OUT)         (K periods of T_f)

x = (z, ż) in floating coordinates (:mod:`gaitopt.model.floating`), s the sliding-mode
integral of the outputs, τ the time since the domain began.  ``period`` samples the
domain's reference at its start, computes the torques (:mod:`.domain_law`, held over the
period) and integrates the domain's constrained dynamics with the *true* model by
``substeps`` RK4 steps.  ``events`` (rows :data:`EVENT_NAMES`, at the period's end, forces
as their extremes over the RK4 steps' ends):

* ``guard``: the planned guard's value, which crosses zero from above where the domain
  ends: the landing foot's height (touchdown), the lifting foot's normal force (lift-off);
* ``free_foot``: the lowest height of the other feet off the ground (a foot below the
  ground that the reference does not land: a scuff);
* ``normal``: the least normal force of the other contacts (one that pulls would lift);
* ``friction``: the least margin μ F_n − |F_t| of every contact while F_n is above
  :data:`FORCE_FLOOR` of the robot's weight (a foot being unloaded for its lift-off has
  no meaningful ratio);
* ``hip_height``, ``torso_angle``: the fall checks (the torso's angle from the
  reference's mean angle over the cycle).
"""
from __future__ import annotations

import casadi as ca

from gaitopt.control.cycle_reference import domain_reference_function
from gaitopt.control.domain_dynamics import plant_dynamics
from gaitopt.control.domain_law import DomainOutputs
from gaitopt.core.cycle_gait import DomainGait, ident
from gaitopt.model.floating import CONTACT_NAMES, FloatingModel

#: Rows of a domain period's ``events``.
EVENT_NAMES = ("guard", "free_foot", "normal", "friction", "hip_height", "torso_angle")
#: Normal forces below this fraction of the robot's weight carry no friction check.
FORCE_FLOOR = 0.01
_BIG = 1e6


def domain_period(robot, fm: FloatingModel, d: DomainGait, law: ca.Function,
                  out: DomainOutputs, substeps: int, friction: float,
                  torso_reference: float = 0.0) -> ca.Function:
    """The period Function of domain ``d`` on the true robot (module docstring);
    ``torso_angle`` is the torso's angle less ``torso_reference`` (the reference's mean)."""
    nf, n = fm.nf, fm.n
    # the period's arithmetic as one SX graph (the law, the plant's RK4 stages and the
    # checks share their common subexpressions); only the reference's lookup is MX
    x, tau, dt = ca.SX.sym("x", 2 * nf), ca.SX.sym("tau"), ca.SX.sym("dt")
    s, offset = ca.SX.sym("s", len(out.H)), ca.SX.sym("offset", 2 * len(out.H) + 1)
    gains = ca.SX.sym("gains", law.size1_in(law.n_in() - 1))
    m = fm.input_matrix.shape[1]
    zd, dzd, ddzd = (ca.SX.sym(k, nf) for k in ("z_d", "dz_d", "ddz_d"))
    ud = ca.SX.sym("u_d", m)
    u, ds, y, dy = law(x[:nf], x[nf:], s, zd, dzd, ddzd, ud, tau, offset, gains)
    fd = plant_dynamics(robot, fm, d.contacts, d.locks)
    weight = fm.total_mass * robot.g

    def rhs(xx):
        ddz, lam = fd(xx[:nf], xx[nf:], u)
        return ca.vertcat(xx[nf:], ddz), lam

    h = dt / substeps
    xk, lams = x, []
    for _ in range(substeps):
        k1, lam = rhs(xk)
        lams.append(lam)
        k2, _ = rhs(xk + h / 2 * k1)
        k3, _ = rhs(xk + h / 2 * k2)
        k4, _ = rhs(xk + h * k3)
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    lam_end = rhs(xk)[1]
    lams.append(lam_end)
    feet = fm.feet(xk[:nf])
    contacts = list(d.contacts)
    guard, free, normal, margin = ca.SX(_BIG), [ca.SX(_BIG)], [ca.SX(_BIG)], [ca.SX(_BIG)]
    for c in CONTACT_NAMES:
        col = CONTACT_NAMES.index(c)
        if c not in contacts:
            if c in d.landing:
                guard = feet[1, col]
            else:
                free.append(feet[1, col])
            continue
        j = contacts.index(c)
        fn = [lam[2 * j + 1] for lam in lams]
        ft = [lam[2 * j] for lam in lams]
        if c in d.lifting:
            guard = lam_end[2 * j + 1]
        else:
            normal.append(ca.mmin(ca.vertcat(*fn)))
        for a, b in zip(ft, fn):
            margin.append(ca.if_else(b > FORCE_FLOOR * weight, friction * b - ca.fabs(a), _BIG))
    xn = xk[:n]
    hip = robot.hip(xn)[1] + xk[n + 1]
    events = ca.vertcat(guard, ca.mmin(ca.vertcat(*free)), ca.mmin(ca.vertcat(*normal)),
                        ca.mmin(ca.vertcat(*margin)), hip,
                        robot.torso_angle(xn) - torso_reference)
    name = ident(d.name)
    core = ca.Function(f"domain_core_{name}", [x, s, zd, dzd, ddzd, ud, tau, dt, gains, offset],
                       [xk, s + dt * ds, u, y, events, dy], {"cse": True})
    xm, taum, dtm = ca.MX.sym("x", 2 * nf), ca.MX.sym("tau"), ca.MX.sym("dt")
    sm, offm = ca.MX.sym("s", len(out.H)), ca.MX.sym("offset", 2 * len(out.H) + 1)
    gm = ca.MX.sym("gains", law.size1_in(law.n_in() - 1))
    outs = core(xm, sm, *domain_reference_function(d)(taum), taum, dtm, gm, offm)
    return ca.Function(f"domain_period_{name}", [xm, sm, taum, dtm, gm, offm], list(outs),
                       ["x", "s", "tau", "dt", "gains", "offset"],
                       ["x_next", "s_next", "u", "y", "events", "dy"])


def domain_chunk(period: ca.Function, control_period: float, periods: int,
                 suffix: str = "") -> ca.Function:
    """``periods`` control periods in one Function: column k of X, S, TAU is the state
    after period k, column k of OUT stacks (u, y, events) of period k."""
    nx, ns = period.size1_in(0), period.size1_in(1)
    acc = ca.MX.sym("acc", nx + ns + 1)
    gains = ca.MX.sym("gains", period.size1_in(4))
    offset = ca.MX.sym("offset", period.size1_in(5))
    xn, sn, u, y, ev, _ = period(acc[:nx], acc[nx:nx + ns], acc[-1], control_period, gains,
                                 offset)
    one = ca.Function(f"{period.name()}_one{suffix}", [acc, gains, offset],
                      [ca.vertcat(xn, sn, acc[-1] + control_period), ca.vertcat(u, y, ev)])
    many = one.mapaccum(f"{period.name()}_many{suffix}", periods)
    x, s, tau = ca.MX.sym("x", nx), ca.MX.sym("s", ns), ca.MX.sym("tau")
    acc_all, out = many(ca.vertcat(x, s, tau), gains, offset)
    return ca.Function(f"{period.name()}_chunk{suffix}", [x, s, tau, gains, offset],
                       [acc_all[:nx, :], acc_all[nx:nx + ns, :], acc_all[-1, :], out],
                       ["x", "s", "tau", "gains", "offset"], ["X", "S", "TAU", "OUT"])
