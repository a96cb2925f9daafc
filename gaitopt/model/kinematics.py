"""Planar kinematics of chain bipeds in absolute angles, and the five-link biped as one of
them (thesis eqs. 2.1, 2.4, 2.20).

:func:`chain_geometry` places the joints and centres of mass of any planar chain (the
stance leg from the foot, an optional torso, the swing leg from the hip); the five-link
biped's :func:`body_geometry` and every model file's chain
(:class:`~gaitopt.model.chain.ChainModel`) are built by it.

Conventions (the thesis's): x forward, y up.  θ1, θ2, θ3 are measured clockwise
from the upward vertical, so link i points along (sin θi, cos θi); θ4, θ5
counter-clockwise from the downward vertical, so they point along
(sin θi, -cos θi).  Everything here is plain symbolic arithmetic on CasADi SX and
is used by :mod:`gaitopt.model.biped` and :mod:`gaitopt.model.impact`.

Relative angles (eq. 2.19): q0 = θ1, q1 = θ1 - θ2, q2 = θ2 - θ3, q3 = θ3 + θ4,
q4 = θ4 - θ5, i.e. q = N θ and θ = M q with M = N^-1.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from gaitopt.model.params import BipedParams

#: q = N_REL @ theta (eq. 2.19).
N_REL = np.array([[1, 0, 0, 0, 0],
                  [1, -1, 0, 0, 0],
                  [0, 1, -1, 0, 0],
                  [0, 0, 1, 1, 0],
                  [0, 0, 0, 1, -1]], dtype=float)
#: theta = M_REL @ q.
M_REL = np.linalg.inv(N_REL)
M_REL[np.abs(M_REL) < 1e-14] = 0.0

def chain_relabel_matrix(n: int, torso_index: int | None) -> np.ndarray:
    """The support exchange on a chain's absolute angles, θ_new = R θ: the legs swap
    (the order reversed) with their angles negated, since a link pointing down from the hip
    now points up from the foot; the torso (at ``torso_index``) keeps its angle."""
    R = np.zeros((n, n))
    for i in range(n):
        R[i, n - 1 - i] = -1.0
    if torso_index is not None:
        R[torso_index, torso_index] = 1.0
    return R


#: Relabelling matrix of eq. (2.47) acting on q (and, identically, on dq), as printed;
#: the model derives it, N R_θ M, from :func:`chain_relabel_matrix` (equal, tested).
RELABEL = np.array([[1, -1, -1, -1, 1],
                    [0, 0, 0, 0, 1],
                    [0, 0, 0, -1, 0],
                    [0, 0, -1, 0, 0],
                    [0, 1, 0, 0, 0]], dtype=float)

#: Names of the points returned by :func:`points`, in order.
POINT_NAMES = ("stance_foot", "stance_knee", "hip", "torso_top", "swing_knee", "swing_foot")


def _up(a):
    return ca.vertcat(ca.sin(a), ca.cos(a))


def _down(a):
    return ca.vertcat(ca.sin(a), -ca.cos(a))


def link_directions(theta: ca.SX) -> list[ca.SX]:
    """Unit vectors of links 1..5 from their lower (1-3) or upper (4-5) joint."""
    return [_up(theta[i]) for i in range(3)] + [_down(theta[i]) for i in (3, 4)]


def chain_geometry(theta, stance, torso, swing, base=None) -> tuple[list, list]:
    """Joint points and link COMs of a planar chain in absolute angles ``theta`` (stance
    links, [torso,] swing links): ``stance`` the (length, COM distance) of each stance-leg
    link from the foot to the hip, ``torso`` that of the link on the hip or None,
    ``swing`` the swing leg's from the hip to the foot.  Every COM distance is from the
    link's foot-side joint (the torso's from the hip); lengths and distances may be
    symbols.  Stance links and the torso point up from their lower joint, swing links
    down from their upper joint (eq. 2.1).

    Returns the points (stance foot = ``base`` or the origin, ..., hip, [torso top], ...,
    swing foot) and the links' COMs in ``theta``'s order."""
    p = ca.SX.zeros(2) if base is None else base
    points, coms, i = [p], [], 0
    for length, c in stance:
        u = _up(theta[i])
        coms.append(p + c * u)
        p = p + length * u
        points.append(p)
        i += 1
    hip = p
    if torso is not None:
        u = _up(theta[i])
        coms.append(hip + torso[1] * u)
        points.append(hip + torso[0] * u)
        i += 1
    p = hip
    for length, c in swing:
        u = _down(theta[i])
        coms.append(p + (length - c) * u)
        p = p + length * u
        points.append(p)
        i += 1
    return points, coms


@dataclass(frozen=True)
class BodyGeometry:
    """Symbolic joint points and link centres of mass for one configuration."""

    points: tuple[ca.SX, ...]   # stance foot, stance knee, hip, torso top, swing knee, swing foot
    coms: tuple[ca.SX, ...]     # centres of mass of links 1..5 (eq. 2.4 / 2.20)


def body_geometry(theta: ca.SX, params: BipedParams, base: ca.SX | None = None) -> BodyGeometry:
    """Joint points and COM positions (eq. 2.4; with ``base`` = (x_b, y_b), eq. 2.20): the
    five-link chain (shank, thigh; torso; thigh, shank), link i's COM d_i from its
    foot-side joint (the torso's from the hip)."""
    l, d = params.l, params.d
    points, coms = chain_geometry(theta, ((l[0], d[0]), (l[1], d[1])), (l[2], d[2]),
                                  ((l[3], d[3]), (l[4], d[4])), base)
    return BodyGeometry(points=tuple(points), coms=tuple(coms))


def kinetic_energy(coms: tuple[ca.SX, ...], x: ca.SX, dx: ca.SX, dtheta: ca.SX,
                   params) -> ca.SX:
    """K = sum_i 1/2 m_i |v_ci|^2 + 1/2 I_i dθ_i^2 (eq. 2.8), with v_ci = d(c_i)/dx dx.

    ``params`` has a mass per COM (``m``) and an inertia per link (``I``); COMs past the
    links are point masses (a chain's hip and feet)."""
    K = 0
    for i, c in enumerate(coms):
        v = ca.jtimes(c, x, dx)
        if i < len(params.I):
            K += 0.5 * params.m[i] * ca.dot(v, v) + 0.5 * params.I[i] * dtheta[i] ** 2
        else:
            K += 0.5 * params.m[i] * ca.dot(v, v)
    return K


def potential_energy(coms: tuple[ca.SX, ...], params, slope: float = 0.0) -> ca.SX:
    """P = sum_i m_i g y_ci (eq. 2.7), zero at ground level; on a slope of ``slope`` rad
    (positive downhill; positions in the slope's frame, x down the slope, y along its
    normal) P = sum_i m_i g (y_ci cos γ - x_ci sin γ).  ``params``: ``m`` (one per COM)
    and ``g``."""
    if slope == 0.0:
        return sum(params.m[i] * params.g * coms[i][1] for i in range(len(coms)))
    c, s = float(np.cos(slope)), float(np.sin(slope))
    return sum(params.m[i] * params.g * (c * coms[i][1] - s * coms[i][0])
               for i in range(len(coms)))


def centre_of_mass(coms: tuple[ca.SX, ...], params: BipedParams) -> ca.SX:
    """Whole-body centre of mass (eq. 2.3)."""
    return sum(params.m[i] * coms[i] for i in range(5)) / params.total_mass


def lagrangian_terms(K: ca.SX, P: ca.SX, x: ca.SX, dx: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    """D, h(x, dx) dx and G of d/dt(dK/d dx) - dK/dx + dP/dx (eqs. 2.14, 2.15), by AD.

    Returns D = d^2K/d dx^2, the bias vector h = (d(D dx)/dx) dx - dK/dx, and G = dP/dx.
    """
    D, _ = ca.hessian(K, dx)
    D = 0.5 * (D + D.T)
    momentum = ca.mtimes(D, dx)
    h = ca.jtimes(momentum, x, dx) - ca.gradient(K, x)
    G = ca.gradient(P, x)
    return D, h, G
