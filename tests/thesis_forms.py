"""The thesis's printed closed forms that are correct (test references, typed from ch. 2),
and independent numerical checks the tests share.

Used only by the tests: the library derives everything by AD instead.
"""
from __future__ import annotations

import numpy as np


def D_theta(th, p):
    """Eq. (2.16)."""
    m, I, l, d = p.m, p.I, p.l, p.d
    t1, t2, t3, t4, t5 = th
    m1, m2, m3, m4, m5 = m
    l1, l2, l3, l4, l5 = l
    d1, d2, d3, d4, d5 = d
    D = np.zeros((5, 5))
    D[0, 0] = I[0] + m1 * d1**2 + (m2 + m3 + m4 + m5) * l1**2
    D[0, 1] = (m2 * l1 * d2 + (m3 + m4 + m5) * l1 * l2) * np.cos(t1 - t2)
    D[0, 2] = m3 * l1 * d3 * np.cos(t1 - t3)
    D[0, 3] = (m4 * l1 * (l4 - d4) + m5 * l1 * l4) * np.cos(t1 + t4)
    D[0, 4] = m5 * l1 * (l5 - d5) * np.cos(t1 + t5)
    D[1, 1] = I[1] + m2 * d2**2 + (m3 + m4 + m5) * l2**2
    D[1, 2] = m3 * l2 * d3 * np.cos(t2 - t3)
    D[1, 3] = (m4 * l2 * (l4 - d4) + m5 * l2 * l4) * np.cos(t2 + t4)
    D[1, 4] = m5 * l2 * (l5 - d5) * np.cos(t2 + t5)
    D[2, 2] = I[2] + m3 * d3**2
    D[3, 3] = I[3] + m4 * (l4 - d4)**2 + m5 * l4**2
    D[3, 4] = m5 * l4 * (l5 - d5) * np.cos(t4 - t5)
    D[4, 4] = I[4] + m5 * (l5 - d5)**2
    return np.triu(D) + np.triu(D, 1).T


def h_theta(th, dth, p):
    """Eq. (2.17) with h322 = -h233 (printed +h233 is wrong, see SPEC_NOTES)."""
    m1, m2, m3, m4, m5 = p.m
    l1, l2, l3, l4, l5 = p.l
    d1, d2, d3, d4, d5 = p.d
    t1, t2, t3, t4, t5 = th
    H = np.zeros((5, 5))     # H[i, j] = h_{i jj}
    H[0, 1] = (m2 * l1 * d2 + (m3 + m4 + m5) * l1 * l2) * np.sin(t1 - t2)
    H[0, 2] = m3 * l1 * d3 * np.sin(t1 - t3)
    H[0, 3] = -(m4 * l1 * (l4 - d4) + m5 * l1 * l4) * np.sin(t1 + t4)
    H[0, 4] = -m5 * l1 * (l5 - d5) * np.sin(t1 + t5)
    H[1, 0] = -H[0, 1]
    H[1, 2] = m3 * l2 * d3 * np.sin(t2 - t3)
    H[1, 3] = -(m4 * l2 * (l4 - d4) + m5 * l2 * l4) * np.sin(t2 + t4)
    H[1, 4] = -m5 * l2 * (l5 - d5) * np.sin(t2 + t5)
    H[2, 0] = -H[0, 2]
    H[2, 1] = -H[1, 2]
    H[3, 0] = H[0, 3]
    H[3, 1] = H[1, 3]
    H[3, 4] = m5 * l4 * (l5 - d5) * np.sin(t4 - t5)
    H[4, 0] = H[0, 4]
    H[4, 1] = H[1, 4]
    H[4, 3] = -H[3, 4]
    return H @ (np.asarray(dth) ** 2)


def G_theta(th, p):
    """Eq. (2.18)."""
    m1, m2, m3, m4, m5 = p.m
    l1, l2, l3, l4, l5 = p.l
    d1, d2, d3, d4, d5 = p.d
    g = p.g
    t1, t2, t3, t4, t5 = th
    return np.array([
        -(m1 * d1 + (m2 + m3 + m4 + m5) * l1) * g * np.sin(t1),
        -(m2 * d2 + (m3 + m4 + m5) * l2) * g * np.sin(t2),
        -(m3 * d3) * g * np.sin(t3),
        (m4 * (l4 - d4) + m5 * l4) * g * np.sin(t4),
        (m5 * (l5 - d5)) * g * np.sin(t5),
    ])


def D_flight(th, p):
    """Eq. (2.29): the 7x7 flight-model inertia matrix."""
    m1, m2, m3, m4, m5 = p.m
    l1, l2, l3, l4, l5 = p.l
    d1, d2, d3, d4, d5 = p.d
    t1, t2, t3, t4, t5 = th
    Da = np.zeros((7, 7))
    Da[:5, :5] = D_theta(th, p)
    c = [m1 * d1 + (m2 + m3 + m4 + m5) * l1, m2 * d2 + (m3 + m4 + m5) * l2, m3 * d3,
         m4 * (l4 - d4) + m5 * l4, m5 * (l5 - d5)]
    for i in range(3):
        Da[i, 5] = c[i] * np.cos(th[i])
        Da[i, 6] = -c[i] * np.sin(th[i])
    for i in (3, 4):
        Da[i, 5] = c[i] * np.cos(th[i])
        Da[i, 6] = c[i] * np.sin(th[i])
    Da[5, :5] = Da[:5, 5]
    Da[6, :5] = Da[:5, 6]
    Da[5, 5] = Da[6, 6] = sum(p.m)
    return Da


def J_flight(th, p):
    """Eq. (2.44): swing-foot Jacobian of the flight model."""
    l1, l2, l3, l4, l5 = p.l
    t1, t2, t3, t4, t5 = th
    return np.array([
        [l1 * np.cos(t1), l2 * np.cos(t2), 0, l4 * np.cos(t4), l5 * np.cos(t5), 1, 0],
        [-l1 * np.sin(t1), -l2 * np.sin(t2), 0, l4 * np.sin(t4), l5 * np.sin(t5), 0, 1],
    ])


def angular_momentum_about(point, th, dth, base, dbase, p):
    """Angular momentum (counter-clockwise positive) of the five links about ``point``.

    Written directly from rigid-body mechanics: sum of r x m v + I ω, with ω = -dθ for
    links 1-3 (clockwise angles) and ω = +dθ for links 4, 5 (counter-clockwise).
    """
    l, d, m, I = p.l, p.d, p.m, p.I
    u = [np.array([np.sin(th[i]), np.cos(th[i])]) for i in range(3)] + \
        [np.array([np.sin(th[i]), -np.cos(th[i])]) for i in (3, 4)]
    du = [np.array([np.cos(th[i]), -np.sin(th[i])]) * dth[i] for i in range(3)] + \
         [np.array([np.cos(th[i]), np.sin(th[i])]) * dth[i] for i in (3, 4)]
    p0, v0 = np.asarray(base, float), np.asarray(dbase, float)
    p1, v1 = p0 + l[0] * u[0], v0 + l[0] * du[0]
    p2, v2 = p1 + l[1] * u[1], v1 + l[1] * du[1]
    p4, v4 = p2 + l[3] * u[3], v2 + l[3] * du[3]
    coms = [(p0 + d[0] * u[0], v0 + d[0] * du[0]), (p1 + d[1] * u[1], v1 + d[1] * du[1]),
            (p2 + d[2] * u[2], v2 + d[2] * du[2]),
            (p2 + (l[3] - d[3]) * u[3], v2 + (l[3] - d[3]) * du[3]),
            (p4 + (l[4] - d[4]) * u[4], v4 + (l[4] - d[4]) * du[4])]
    omega = [-dth[0], -dth[1], -dth[2], dth[3], dth[4]]
    L = 0.0
    for i, (c, v) in enumerate(coms):
        r = c - np.asarray(point, float)
        L += m[i] * (r[0] * v[1] - r[1] * v[0]) + I[i] * omega[i]
    return L


def step_map_multipliers_by_differences(step, x, h: float = 1e-6) -> np.ndarray:
    """|eigenvalues| (descending) of the step map's Jacobian by central differences of
    ``step(x) -> (x_next, ...)``: the independent check of multipliers by sensitivities."""
    n = len(x)
    J = np.zeros((n, n))
    for i in range(n):
        e = np.eye(n)[i] * h
        J[:, i] = (step(x + e)[0] - step(x - e)[0]) / (2 * h)
    return np.sort(np.abs(np.linalg.eigvals(J)))[::-1]


def passive_flow(model, x0, T: float) -> np.ndarray:
    """The unactuated chain's state after T from x0 by SciPy's DOP853 (rtol = atol =
    1e-12): an integrator apart from the closed loop's fixed-step RK4."""
    from scipy.integrate import solve_ivp
    n = model.n

    def f(t, x):
        return np.r_[x[n:], np.array(model.forward_dynamics(x[:n], x[n:],
                                                             np.zeros(n))).ravel()]
    return solve_ivp(f, (0.0, T), np.asarray(x0, float), method="DOP853", rtol=1e-12,
                     atol=1e-12).y[:, -1]
