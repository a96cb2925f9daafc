"""The reference of the hybrid closed loop over a cycle of domains: a solved cycle
(:mod:`gaitopt.nlp.cycle`) as one reference per domain, in that domain's own time.

Each domain's reference is the collocation's own interpolant (states, accelerations and
torques between the points, :meth:`CollocationLayout.interpolate`) on a grid ten times
finer than its mesh, as linear CasADi interpolants of the time τ since the domain began.
Beyond the domain's duration T the reference continues with its last acceleration
(z_d = z(T) + ż(T)(τ − T) + ½ z̈(T)(τ − T)²): a walker that reaches its guard late keeps
moving the way the reference was going, so that a lift-off's normal force keeps falling
and a landing foot keeps coming down.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from gaitopt.core.cycle_gait import DomainGait, ident


def domain_reference_function(d: DomainGait) -> ca.Function:
    """``reference_<name>(tau) -> (z_d, dz_d, ddz_d, u_d)`` of one domain: linear
    interpolants on its fine grid for 0 ≤ τ ≤ T, its last acceleration (and torques)
    continued beyond T (module docstring); codegen-able."""
    tau = ca.MX.sym("tau")
    T = float(d.t[-1])
    tc = ca.fmin(ca.fmax(tau, 0.0), T)
    luts = [ca.interpolant(f"ref_{ident(d.name)}_{k}", "linear", [d.t.tolist()],
                           np.asarray(arr).ravel(order="C").tolist())
            for k, arr in (("z", d.z), ("dz", d.dz), ("ddz", d.ddz), ("u", d.u))]
    z, dz, ddz, u = (lut(tc) for lut in luts)
    s = ca.fmax(tau - T, 0.0)
    zT, dzT, ddzT = d.z[-1], d.dz[-1], d.ddz[-1]
    late = tau > T
    z = ca.if_else(late, zT + dzT * s + 0.5 * ddzT * s ** 2, z)
    dz = ca.if_else(late, dzT + ddzT * s, dz)
    return ca.Function(f"reference_{ident(d.name)}", [tau], [z, dz, ddz, u], ["tau"],
                       ["z_d", "dz_d", "ddz_d", "u_d"])
