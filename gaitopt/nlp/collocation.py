"""Direct collocation of one single-support step: mesh, decision-vector layout, schemes.

The step [0, T] (T free) is split into N equal intervals of length h = T / N.  Every
*point* of the mesh carries the variables (q, dq, ddq, tau); the points are, in time
order, node 0, the interior points of interval 0, node 1, ..., node N.  Interior points
per interval: none (``trapezoidal``), the midpoint (``hermite_simpson``, separated
form), or the ``degree`` Legendre / Radau roots of ``casadi.collocation_points``
(for Radau the last one is at the interval end and duplicates the next node; a
continuity constraint ties them).

Decision vector (the only place that defines it), for a robot of n coordinates (the
five-link robot: n = 5)::

    w = [ T,  dθ_a+ (n + 2),  F (2),  q(p0), dq(p0), ddq(p0), tau(p0),  q(p1), ...,
          tau(p_{M-1}),  s(p0), ..., s(p_{M-1}),  c (n_params) ]

i.e. ``w[0] = T``; then the heel-strike impact variables — the n + 2 flight-model
velocities just after impact (θ̇1..θ̇n, ẋ_b, ẏ_b) and the impulse F at the new stance
foot; then 4 n numbers per point in time order (tau: the joint torques); then, only if ``n_slack`` > 0, ``n_slack`` slack
variables per point in time order (epigraph variables s >= max(x, 0) that make objectives
such as the positive energy input smooth and exact); then ``n_params`` parameters of the
whole step (the Bezier coefficients of the HZD kind).  Use :meth:`pack` and
:meth:`unpack`; nobody else slices ``w`` by index.

The dynamics are imposed in implicit form elsewhere (D(q) ddq + h + G = tau at every
point); this module supplies the kinematic collocation equations relating (q, dq) to
(dq, ddq), the quadrature weights for integral objectives, and the interpolating
polynomials used to verify a solution between the points.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from gaitopt.core.errors import SpecError

SCHEMES = ("hermite_simpson", "trapezoidal", "legendre", "radau")
NVAR = 20      # q, dq, ddq, tau of the five-link robot (4 n for n coordinates)
NEXTRA = 9     # its impact: dθ_a+ (7 = n + 2), F (2)
T_INDEX = 0    # the step period's place in w


def _lagrange_basis(tau: np.ndarray):
    """C[j, r] = L_j'(tau_r), Lend[j] = L_j(1), Dend[j] = L_j'(1), B[j] = ∫_0^1 L_j."""
    d = len(tau) - 1
    C = np.zeros((d + 1, d + 1))
    Lend, Dend, B = np.zeros(d + 1), np.zeros(d + 1), np.zeros(d + 1)
    polys = []
    for j in range(d + 1):
        p = np.poly1d([1.0])
        for r in range(d + 1):
            if r != j:
                p *= np.poly1d([1.0, -tau[r]]) / (tau[j] - tau[r])
        polys.append(p)
        dp = np.polyder(p)
        C[j] = dp(tau)
        Lend[j], Dend[j] = p(1.0), dp(1.0)
        B[j] = np.polyint(p)(1.0)
    return C, Lend, Dend, B, polys


@dataclass(frozen=True)
class CollocationLayout:
    """Mesh and decision-vector layout of one step (see the module docstring for ``w``).

    Attributes:
        n_intervals: N.
        scheme: one of ``SCHEMES``.
        degree: collocation degree (Legendre / Radau only).
        n_slack: slack variables per point (0: none).
        n_params: parameters of the whole step at the end of w (0: none).
        n_coordinates: the robot's coordinates n (the five-link robot's 5): every point
            has 4 n variables, the impact n + 2 velocities and 2 impulses.
    """

    n_intervals: int
    scheme: str = "hermite_simpson"
    degree: int = 3
    n_slack: int = 0
    n_params: int = 0
    n_coordinates: int = 5

    @property
    def nvar(self) -> int:
        """Variables per point: q, dq, ddq, tau (n each)."""
        return 4 * self.n_coordinates

    @property
    def nextra(self) -> int:
        """The impact's variables after T: n + 2 velocities, 2 impulses."""
        return self.n_coordinates + 4

    def __post_init__(self) -> None:
        if self.scheme not in SCHEMES:
            raise SpecError(f"unknown scheme '{self.scheme}'; expected one of "
                            f"{', '.join(SCHEMES)}", key="nlp.scheme")
        if not (isinstance(self.n_intervals, int) and self.n_intervals >= 2):
            raise SpecError("must be a whole number >= 2", key="nlp.intervals")
        if self.scheme in ("legendre", "radau") and not 1 <= self.degree <= 9:
            raise SpecError("must lie in 1..9", key="nlp.degree")

    # ------------------------------------------------------------ geometry
    @property
    def local_points(self) -> np.ndarray:
        """Local times in (0, 1] of the interior points of one interval."""
        if self.scheme == "trapezoidal":
            return np.zeros(0)
        if self.scheme == "hermite_simpson":
            return np.array([0.5])
        return np.array(ca.collocation_points(self.degree, self.scheme))

    @property
    def points_per_interval(self) -> int:
        return 1 + len(self.local_points)

    @property
    def n_points(self) -> int:
        return self.n_intervals * self.points_per_interval + 1

    @property
    def n_w(self) -> int:
        return 1 + self.nextra + (self.nvar + self.n_slack) * self.n_points + self.n_params

    def node_index(self, k: int) -> int:
        """Point index of node k (0..N)."""
        return k * self.points_per_interval

    def interval_points(self, k: int) -> list[int]:
        """Point indices of interval k: its start node, interior points, end node."""
        start = self.node_index(k)
        return list(range(start, start + self.points_per_interval + 1))

    def point_fractions(self) -> np.ndarray:
        """Time of every point as a fraction of T."""
        loc = np.r_[0.0, self.local_points]
        fr = [(k + loc) / self.n_intervals for k in range(self.n_intervals)]
        return np.r_[np.concatenate(fr), 1.0]

    # ----------------------------------------------------------- pack / unpack
    def pack(self, T, q, dq, ddq, tau, impact_velocity=None, impulse=None,
             slack=None, params=None) -> np.ndarray:
        """w from T, (M, n) arrays in point order, the impact variables, the (M, n_slack)
        slacks and the step's parameters (zeros if None)."""
        n = self.n_coordinates
        blocks = np.concatenate([np.asarray(a, float).reshape(self.n_points, n)
                                 for a in (q, dq, ddq, tau)], axis=1)
        iv = (np.zeros(n + 2) if impact_velocity is None
              else np.asarray(impact_velocity, float))
        F = np.zeros(2) if impulse is None else np.asarray(impulse, float)
        S = (np.zeros(self.n_slack * self.n_points) if slack is None
             else np.asarray(slack, float).reshape(self.n_points, self.n_slack).ravel())
        c = (np.zeros(self.n_params) if params is None
             else np.asarray(params, float).ravel())
        if c.size != self.n_params:
            raise ValueError(f"expected {self.n_params} step parameters, got {c.size}")
        return np.r_[float(T), iv, F, blocks.ravel(), S, c]

    def unpack(self, w):
        """Numeric w -> dict(T, impact_velocity, impulse, q, dq, ddq, tau, slack) with (M, n)
        and (M, n_slack) arrays; symbolic w (SX/MX) -> the same, transposed (n x M)."""
        M, e, n = self.n_points, 1 + self.nextra, self.n_coordinates
        e2 = e + self.nvar * M
        e3 = e2 + self.n_slack * M
        iv, F = slice(1, n + 3), slice(n + 3, n + 5)
        if isinstance(w, (ca.SX, ca.MX)):
            V = ca.reshape(w[e:e2], self.nvar, M)
            return {"T": w[0], "impact_velocity": w[iv], "impulse": w[F],
                    "q": V[0:n, :], "dq": V[n:2 * n, :], "ddq": V[2 * n:3 * n, :],
                    "tau": V[3 * n:4 * n, :],
                    "slack": ca.reshape(w[e2:e3], self.n_slack, M),
                    "params": w[e3:e3 + self.n_params]}
        w = np.asarray(w, float).ravel()
        V = w[e:e2].reshape(M, self.nvar)
        return {"T": float(w[0]), "impact_velocity": w[iv], "impulse": w[F],
                "q": V[:, 0:n], "dq": V[:, n:2 * n], "ddq": V[:, 2 * n:3 * n],
                "tau": V[:, 3 * n:4 * n],
                "slack": w[e2:e3].reshape(M, self.n_slack),
                "params": w[e3:e3 + self.n_params]}

    # ------------------------------------------------------------- equations
    def collocation_equations(self, T, X, F) -> list:
        """Kinematic collocation equations: X = (q; dq) and F = (dq; ddq), 2n x M symbolic.

        Returns a list of expressions that must vanish."""
        N = self.n_intervals
        h = T / N
        eqs = []
        if self.scheme in ("trapezoidal", "hermite_simpson"):
            for k in range(N):
                idx = self.interval_points(k)
                a, b = idx[0], idx[-1]
                if self.scheme == "trapezoidal":
                    eqs.append(X[:, b] - X[:, a] - h / 2 * (F[:, a] + F[:, b]))
                else:
                    m = idx[1]
                    eqs.append(X[:, b] - X[:, a] - h / 6 * (F[:, a] + 4 * F[:, m] + F[:, b]))
                    eqs.append(X[:, m] - (X[:, a] + X[:, b]) / 2 - h / 8 * (F[:, a] - F[:, b]))
            return eqs
        tau = np.r_[0.0, self.local_points]
        C, Lend, Dend, _, _ = _lagrange_basis(tau)
        d = len(tau) - 1
        for k in range(N):
            idx = self.interval_points(k)          # start, d interior, next node
            pts = idx[:-1]
            for r in range(1, d + 1):
                deriv = sum(C[j, r] * X[:, pts[j]] for j in range(d + 1))
                eqs.append(deriv - h * F[:, pts[r]])
            eqs.append(X[:, idx[-1]] - sum(Lend[j] * X[:, pts[j]] for j in range(d + 1)))
            # ddq at the start node: derivative of the dq polynomial (node is not a root)
            n = self.n_coordinates
            eqs.append(sum(C[j, 0] * X[n:2 * n, pts[j]] for j in range(d + 1))
                       - h * F[n:2 * n, pts[0]])
            if k == N - 1:
                eqs.append(sum(Dend[j] * X[n:2 * n, pts[j]] for j in range(d + 1))
                           - h * F[n:2 * n, idx[-1]])
        return eqs

    def state_between(self, T, X, F, s: float):
        """Symbolic state (2n x N) at local time ``s`` in (0, 1) of every interval, from the
        scheme's interpolating polynomial (linear in the variables)."""
        N = self.n_intervals
        h = T / N
        cols = []
        for k in range(N):
            idx = self.interval_points(k)
            a, b = idx[0], idx[-1]
            if self.scheme == "trapezoidal":
                cols.append(X[:, a] + s * h * F[:, a] + s * s * h / 2 * (F[:, b] - F[:, a]))
            elif self.scheme == "hermite_simpson":
                m = idx[1]
                fa, fm, fb = F[:, a], F[:, m], F[:, b]
                cols.append(X[:, a] + s * h * fa + s * s * h / 2 * (-3 * fa + 4 * fm - fb)
                            + s ** 3 * h / 3 * (2 * fa - 4 * fm + 2 * fb))
            else:
                _, _, _, _, polys = _lagrange_basis(np.r_[0.0, self.local_points])
                pts = idx[:-1]
                cols.append(sum(float(p(s)) * X[:, pts[j]] for j, p in enumerate(polys)))
        return ca.horzcat(*cols)

    def quadrature_weights(self) -> np.ndarray:
        """Weights c_p with ∫_0^T L dt ≈ T Σ_p c_p L(p)."""
        N = self.n_intervals
        c = np.zeros(self.n_points)
        for k in range(N):
            idx = self.interval_points(k)
            if self.scheme == "trapezoidal":
                c[idx[0]] += 0.5 / N
                c[idx[-1]] += 0.5 / N
            elif self.scheme == "hermite_simpson":
                c[idx[0]] += 1 / (6 * N)
                c[idx[1]] += 4 / (6 * N)
                c[idx[-1]] += 1 / (6 * N)
            else:
                _, _, _, B, _ = _lagrange_basis(np.r_[0.0, self.local_points])
                for j, p in enumerate(idx[:-1]):
                    c[p] += B[j] / N
        return c

    # ---------------------------------------------------------- interpolation
    def interpolate(self, T: float, vals: dict, refine: int = 10) -> dict:
        """States, accelerations and torques between the points, from the scheme's own
        interpolating polynomials, on a grid ``refine`` times finer than the mesh.

        ``vals`` is :meth:`unpack`'s numeric output.  Returns t (k,), q, dq, ddq, tau
        (k, n); ddq is the time derivative of the dq interpolant."""
        N = self.n_intervals
        h = T / N
        q, dq, ddq, tau = vals["q"], vals["dq"], vals["ddq"], vals["tau"]
        ts, out = [], {k: [] for k in ("q", "dq", "ddq", "tau")}
        s = np.linspace(0, 1, refine + 1)[:-1]
        for k in range(N):
            idx = self.interval_points(k)
            a, b = idx[0], idx[-1]
            if self.scheme == "trapezoidal":
                for key, x, f in (("q", q, dq), ("dq", dq, ddq)):
                    out[key].append(x[a] + np.outer(s * h, f[a])
                                    + np.outer(s ** 2 * h / 2, f[b] - f[a]))
                out["ddq"].append(ddq[a] + np.outer(s, ddq[b] - ddq[a]))
                out["tau"].append(tau[a] + np.outer(s, tau[b] - tau[a]))
            elif self.scheme == "hermite_simpson":
                m = idx[1]
                for key, x, f in (("q", q, dq), ("dq", dq, ddq)):
                    fa, fm, fb = f[a], f[m], f[b]
                    out[key].append(x[a] + np.outer(s * h, fa)
                                    + np.outer(s ** 2 * h / 2, -3 * fa + 4 * fm - fb)
                                    + np.outer(s ** 3 * h / 3, 2 * fa - 4 * fm + 2 * fb))
                for key, f in (("ddq", ddq), ("tau", tau)):
                    fa, fm, fb = f[a], f[m], f[b]
                    out[key].append(np.outer(2 * (s - 0.5) * (s - 1), fa)
                                    - np.outer(4 * s * (s - 1), fm)
                                    + np.outer(2 * s * (s - 0.5), fb))
            else:
                tau_loc = np.r_[0.0, self.local_points]
                _, _, _, _, polys = _lagrange_basis(tau_loc)
                pts = idx[:-1]
                Lv = np.array([p(s) for p in polys])                  # (d+1, n)
                Ld = np.array([np.polyder(p)(s) for p in polys]) / h
                out["q"].append(Lv.T @ q[pts])
                out["dq"].append(Lv.T @ dq[pts])
                out["ddq"].append(Ld.T @ dq[pts])
                out["tau"].append(Lv.T @ tau[pts])
            ts.append((k + s) * h)
        t = np.r_[np.concatenate(ts), T]
        res = {key: np.vstack(out[key] + [vals[key][-1:]]) for key in out}
        res["t"] = t
        return res
