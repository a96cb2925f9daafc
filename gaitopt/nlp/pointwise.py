"""NLP derivatives assembled from per-point derivatives (the collocation NLP's hot path).

A collocation NLP evaluates one small function y = φ(z) at every mesh point (z: that point's
variables, contiguous in the decision vector w) and combines the results Y = [y_0 .. y_{M-1}]
with w in a cheap outer layer: f = F(w, Y), g = G(w, Y).  With the chain rule

    ∂g/∂w   = G_w + G_Y Φ',                    Φ' = blockdiag(∂φ/∂z (z_i))
    ∇²L     = [I; Φ']ᵀ ∇²_(w,Y) L̃ [I; Φ'] + blockdiag(∇²_z (μ_iᵀ φ)(z_i)),
    L̃       = λ_f F + λ_gᵀ G,   μ = ∂L̃/∂Y,

the point-wise parts are SX Functions (∂φ/∂z and the μ-weighted Hessian of φ, each a small
straight-line program with common subexpressions shared) mapped over the mesh, and the outer
parts are sparse MX products.  CasADi's own derivatives of a mapped function instead colour
the whole NLP and sweep 11 (Jacobian) and 19 (Hessian) directions through every point; the
assembled ones give the same numbers (tested to 1e-9) from a fraction of the code.
"""
from __future__ import annotations

import casadi as ca


def point_functions(point: ca.Function) -> list[ca.Function]:
    """[φ, ∂φ/∂z, (z, μ) -> triu ∇²_z(μᵀφ)] for an SX Function z -> y = φ(z): everything the
    NLP evaluates point by point.  They do not depend on the mesh, so one compiled copy
    serves every problem with the same model."""
    z = ca.SX.sym("z", point.size1_in(0))
    y = point(z)
    mu = ca.SX.sym("mu", point.size1_out(0))
    return [point,
            ca.Function(f"{point.name()}_jacobian", [z], [ca.jacobian(y, z)], {"cse": True}),
            ca.Function(f"{point.name()}_hessian", [z, mu],
                        [ca.triu(ca.hessian(ca.dot(mu, y), z)[0])], {"cse": True})]


def pointwise_derivatives(point_fns: list[ca.Function], w: ca.MX, p: ca.MX, Y: ca.MX,
                          f: ca.MX, g: ca.MX, offset: int) -> dict[str, ca.Function]:
    """``grad_f``, ``jac_g`` and ``hess_lag`` Functions in the signatures ``nlpsol`` expects.

    Args:
        point_fns: :func:`point_functions` of the point Function z (nz) -> y (ny), in
            process or compiled.
        w, p: the NLP's decision and parameter symbols (MX).
        Y: MX symbol (ny x M) standing for the point results in ``f`` and ``g``.
        f, g: objective and constraints as MX expressions of (w, p, Y).
        offset: index in w of the first point's z; the points' z follow contiguously.
    """
    return blockwise_derivatives([(point_fns, Y, offset)], w, p, f, g)


def blockwise_derivatives(blocks: list[tuple[list[ca.Function], ca.MX, int]], w: ca.MX,
                          p: ca.MX, f: ca.MX, g: ca.MX) -> dict[str, ca.Function]:
    """:func:`pointwise_derivatives` for several blocks of points, each with its own point
    Function (the domains of a multi-domain NLP): ``blocks`` holds (point_fns, Y, offset)
    per block, the blocks' points contiguous in w and not overlapping."""
    n_w = w.numel()
    dYs, Zs = [], []
    for (point, jac_point, _), Y, offset in blocks:
        nz, ny, M = point.size1_in(0), point.size1_out(0), Y.size2()
        Z = ca.reshape(w[offset:offset + nz * M], nz, M)
        # dY/dw: block diagonal in the points' columns, zero elsewhere
        jb = ca.horzsplit(jac_point.map(M, "serial")(Z), nz)
        dYs.append(ca.horzcat(ca.MX(ny * M, offset), ca.diagcat(*jb),
                              ca.MX(ny * M, n_w - offset - nz * M)))
        Zs.append(Z)
    dY = ca.vertcat(*dYs)
    Ys = [Y for _, Y, _ in blocks]
    Yv = ca.vertcat(*[ca.vec(Y) for Y in Ys])

    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.numel())
    grad_f = ca.gradient(f, w) + ca.mtimes(dY.T, ca.gradient(f, Yv))
    jac_g = ca.jacobian(g, w) + ca.mtimes(ca.jacobian(g, Yv), dY)
    L = lam_f * f + ca.dot(lam_g, g)
    H_outer, _ = ca.hessian(L, ca.vertcat(w, Yv))
    H_ww, H_wY, H_YY = H_outer[:n_w, :n_w], H_outer[:n_w, n_w:], H_outer[n_w:, n_w:]
    mu_all, pos = ca.gradient(L, Yv), 0
    cross = ca.mtimes(H_wY, dY)
    H = H_ww + cross + cross.T + ca.mtimes(dY.T, ca.mtimes(H_YY, dY))
    H = ca.triu(H)
    for ((point, _, hess_point), Y, offset), Z in zip(blocks, Zs):
        nz, ny, M = point.size1_in(0), point.size1_out(0), Y.size2()
        mu = ca.reshape(mu_all[pos:pos + ny * M], ny, M)
        pos += ny * M
        hblocks = ca.horzsplit(hess_point.map(M, "serial")(Z, mu), nz)
        H = H + ca.diagcat(ca.MX(offset, offset), *hblocks,
                           ca.MX(n_w - offset - nz * M, n_w - offset - nz * M))

    Y_of_w = [point.map(Y.size2(), "serial")(Z) for ((point, _, _), Y, _), Z in zip(blocks, Zs)]
    sub = lambda exprs, extra: ca.Function("tmp", [w, p, *Ys] + extra, exprs)
    fns = {}
    out = sub([f, grad_f], [])(w, p, *Y_of_w)
    fns["grad_f"] = ca.Function("nlp_grad_f", [w, p], out, ["x", "p"], ["f", "grad_f_x"])
    out = sub([g, jac_g], [])(w, p, *Y_of_w)
    fns["jac_g"] = ca.Function("nlp_jac_g", [w, p], out, ["x", "p"], ["g", "jac_g_x"])
    out = sub([H], [lam_f, lam_g])(w, p, *Y_of_w, lam_f, lam_g)
    fns["hess_lag"] = ca.Function("nlp_hess_l", [w, p, lam_f, lam_g], [out],
                                  ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    return fns


def solver_functions(derivs: dict[str, ca.Function], w: ca.MX, p: ca.MX, f: ca.MX,
                     g: ca.MX) -> list[ca.Function]:
    """Every Function an Ipopt ``nlpsol`` loads from a compiled library, by the names it
    looks for: the NLP itself, f, g, the custom derivatives, and ``nlp_grad`` (gradient of
    the Lagrangian in x from the custom Jacobian; in p by CasADi, used once per solve)."""
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.numel())
    _, grad_f = derivs["grad_f"](w, p)
    _, jac_g = derivs["jac_g"](w, p)
    grad_x = lam_f * grad_f + ca.mtimes(jac_g.T, lam_g)
    grad_p = ca.gradient(lam_f * f + ca.dot(lam_g, g), p)
    # the derivatives first: a Function the code generator has already met as a dependency
    # of another is not exported again
    return [*derivs.values(),
            ca.Function("nlp", [w, p], [f, g], ["x", "p"], ["f", "g"]),
            ca.Function("nlp_f", [w, p], [f], ["x", "p"], ["f"]),
            ca.Function("nlp_g", [w, p], [g], ["x", "p"], ["g"]),
            ca.Function("nlp_grad", [w, p, lam_f, lam_g], [f, g, grad_x, grad_p],
                        ["x", "p", "lam_f", "lam_g"],
                        ["f", "g", "grad_gamma_x", "grad_gamma_p"])]
