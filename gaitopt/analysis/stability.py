"""Orbital stability of a walking closed loop: the fixed point of the step map and its
Floquet multipliers (see :mod:`gaitopt.analysis.step_map` for the section and the
sensitivities).

The fixed point is found by Newton on P(x) − x = 0 with the sensitivity Jacobian, from
the reference gait's start state; Newton finds unstable fixed points as well (iterating
the map would not).  The multipliers are the eigenvalues of DP restricted to the tangent
space of the post-impact manifold {y_swing(q) = 0} (the 10th, structural one is zero:
P maps into that manifold); all inside the unit circle means the gait is locally
orbitally stable, and a disturbance shrinks by about the spectral radius every step.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import null_space

from gaitopt.analysis.step_map import StepMap
from gaitopt.core.errors import SolverError


@dataclass(frozen=True)
class StabilityResult:
    """Attributes:
        fixed_point: the post-impact state (q0..q4, dq0..dq4) of the limit cycle.
        fixed_point_residual: max |P(x*) − x*|.
        multipliers: the 9 Floquet multipliers on the section (complex).
        trivial_multiplier: the structural one removed (≈ 0), nᵀ DP n / |n|².
        spectral_radius, stable: max |multiplier| and whether it is < 1.
        steps_to_shrink_10x: ln 0.1 / ln ρ (inf if ρ >= 1).
        step_period, step_length: of the limit cycle [s, m].
        distance_from_reference: |x* − reference start| (max norm).
        jacobian: DP at x* (2n, 2n), n the robot's coordinates.
        newton_iterations, newton_residuals: Newton's history.
        fd_check_relative_error: max |DP − central differences of P| / max |DP| (None if
            not checked); fd_check_absolute_error likewise without the scale, and
            fd_check_scale = max |DP|.  The relative figure means something only where DP
            is larger than the differences can resolve (:attr:`fd_check_resolved`); a
            Jacobian of 1e-18 (computed torque shrinks a disturbance that fast) is below
            the rounding of P divided by the step.
        wall_time_s: Newton + multipliers [s] (no code generation or compilation).
        extra: ``fd_recheck_step``, ``fd_recheck_absolute_error`` and
            ``fd_recheck_relative_error`` when differences of ``fd_step`` did not confirm a
            Jacobian of some size (max |DP| >= 1e-3) and were repeated with a 100x smaller
            step (P can have a kink within the first step).
    """

    fixed_point: np.ndarray
    fixed_point_residual: float
    multipliers: np.ndarray
    trivial_multiplier: complex
    spectral_radius: float
    stable: bool
    steps_to_shrink_10x: float
    step_period: float
    step_length: float
    distance_from_reference: float
    jacobian: np.ndarray
    newton_iterations: int
    newton_residuals: tuple
    wall_time_s: float
    fd_check_relative_error: float | None = None
    fd_check_absolute_error: float | None = None
    fd_step: float | None = None
    fd_check_scale: float | None = None

    @property
    def fd_check_resolved(self) -> bool | None:
        """Is DP's largest entry at least 1000 times the differences' disagreement with it,
        so that their relative agreement is a check of DP?  (None if not checked.)"""
        if self.fd_check_absolute_error is None:
            return None
        return self.fd_check_scale >= 1e3 * self.fd_check_absolute_error
    extra: dict = field(default_factory=dict)


def section_multipliers(DP: np.ndarray, normal: np.ndarray) -> tuple[np.ndarray, complex]:
    """The multipliers of DP on the tangent space of {x: normal · δx = 0} (``normal`` one
    row, or several: the post-impact manifold of a robot with knee locks) and the
    structural one (Rayleigh quotient along the first normal)."""
    rows = np.atleast_2d(normal)
    n = rows[0] / np.linalg.norm(rows[0])
    B = null_space(n[None, :] if len(rows) == 1 else rows)     # orthonormal
    mult = np.linalg.eigvals(B.T @ DP @ B)
    return mult[np.argsort(-np.abs(mult))], complex(n @ DP @ n)


def fixed_point(step_map: StepMap, x0: np.ndarray, tol: float = 1e-10, max_iter: int = 25):
    """Newton on P(x) − x = 0 (damped by halving when a trial step falls); returns
    (x*, the last Step at x*, residual history).  SolverError when it does not converge
    or the walker falls."""
    x = np.asarray(x0, float).copy()
    history = []
    try:
        st = step_map(x)
    except SolverError as exc:
        raise SolverError(f"no fixed point: the walker does not complete a step from the "
                          f"reference's start state ({exc})") from None
    for it in range(max_iter):
        r = st.x_plus - x
        history.append(float(np.abs(r).max()))
        if history[-1] < tol:
            return x, st, history
        dx = np.linalg.solve(st.jacobian - np.eye(len(x)), -r)
        for _ in range(6):
            try:
                st_new = step_map(x + dx)
                break
            except SolverError:
                dx = dx / 2
        else:
            raise SolverError(f"no fixed point nearby: Newton's step {it + 1} falls even "
                              f"when halved six times (residual {history[-1]:.3g})")
        x = x + dx
        st = st_new
    raise SolverError(f"no fixed point nearby: Newton did not converge in {max_iter} "
                      f"iterations (residual {history[-1]:.3g})")


def analyse(step_map: StepMap, x0: np.ndarray | None = None, tol: float = 1e-10,
            fd_step: float | None = 1e-5) -> StabilityResult:
    """Fixed point, multipliers and (with ``fd_step``) the check of DP against central
    differences of P at that step."""
    cl = step_map.cl
    ref0 = np.r_[cl.gait.q[0], cl.gait.dq[0]]
    x0 = ref0 if x0 is None else np.asarray(x0, float)
    t0 = time.perf_counter()
    x, st, history = fixed_point(step_map, x0, tol)
    mult, trivial = section_multipliers(st.jacobian, step_map.section_normals(x))
    wall = time.perf_counter() - t0
    rho = float(np.abs(mult).max())
    fd_rel = fd_abs = scale = None
    recheck = {}
    if fd_step:
        fd_abs, scale = _fd_check(step_map, x, st.jacobian, fd_step)
        fd_rel = fd_abs / max(scale, 1e-300)
        if scale >= 1e-3 and scale < 1e3 * fd_abs:
            # a Jacobian of some size that differences of fd_step do not confirm: P may
            # have a kink within fd_step (the heel strike moving across a control-period
            # boundary, where the held torque jumps); differences of a 100x smaller step
            # stay on one side of it
            small = fd_step / 100
            err, _ = _fd_check(step_map, x, st.jacobian, small)
            recheck = {"fd_recheck_step": small, "fd_recheck_absolute_error": err,
                       "fd_recheck_relative_error": err / scale}
    return StabilityResult(
        fixed_point=x, fixed_point_residual=history[-1], multipliers=mult,
        trivial_multiplier=trivial, spectral_radius=rho, stable=rho < 1,
        steps_to_shrink_10x=float(np.log(0.1) / np.log(rho)) if 0 < rho < 1 else (
            0.0 if rho == 0 else float("inf")),
        step_period=st.period, step_length=st.length,
        distance_from_reference=float(np.abs(x - ref0).max()), jacobian=st.jacobian,
        newton_iterations=len(history) - 1, newton_residuals=tuple(history),
        wall_time_s=wall, fd_check_relative_error=fd_rel, fd_check_absolute_error=fd_abs,
        fd_step=fd_step, fd_check_scale=scale, extra=recheck)


def _fd_check(step_map: StepMap, x: np.ndarray, J: np.ndarray, h: float
              ) -> tuple[float, float]:
    """max |J − central differences of P at step h| and max |J|."""
    m = len(x)
    J_fd = np.zeros((m, m))
    for i in range(m):
        e = np.zeros(m)
        e[i] = h
        J_fd[:, i] = (step_map(x + e, False).x_plus - step_map(x - e, False).x_plus) / (2 * h)
    return float(np.abs(J_fd - J).max()), float(np.abs(J).max())


def perturbed_convergence(step_map: StepMap, result: StabilityResult, size: float = 1e-3,
                          starts: int = 3, steps: int = 8, seed: int = 7) -> list[list[float]]:
    """|x_k − x*| (max norm) over ``steps`` simulated steps from ``starts`` perturbed
    post-impact states (random directions in the section's tangent space, of max norm
    ``size``); a start that falls ends its list early."""
    rng = np.random.default_rng(seed)
    B = null_space(step_map.section_normals(result.fixed_point))
    out = []
    for _ in range(starts):
        d = B @ rng.normal(size=B.shape[1])
        x = result.fixed_point + size * d / np.abs(d).max()
        dist = [float(np.abs(x - result.fixed_point).max())]
        for _ in range(steps):
            try:
                x = step_map(x, jacobian=False).x_plus
            except SolverError:
                break
            dist.append(float(np.abs(x - result.fixed_point).max()))
        out.append(dist)
    return out
