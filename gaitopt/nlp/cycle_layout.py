"""The decision vector of the multi-domain NLP (:mod:`gaitopt.nlp.cycle`): the one place
that knows its order.

    w = [ T_0 .. T_{D-1},  (ż⁺, Λ) of every impact edge in order,
          domain 0's points (z, ż, z̈, u, λ each, contiguous), domain 1's points, ... ]

λ of a point: the domain's contacts' forces (tangential, normal: 2 a foot), then its locked
knees' torques; Λ of an impact: the same for the impact's contacts and locks.  Each domain
has its own mesh (:class:`~gaitopt.nlp.collocation.CollocationLayout` on the floating
coordinates: its schemes, point times and quadrature).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from gaitopt.nlp.collocation import CollocationLayout

#: A domain's blocks, in a point's order after T.
DOMAIN_KEYS = ("T", "z", "dz", "ddz", "u", "lam")


class CycleLayout:
    """Where every block of w is, for a cycle of ``spec.domains`` with ``nf`` floating
    coordinates, ``m`` motors, ``impulses[i]`` multipliers at edge i's impact (None: an
    identity edge) and ``multipliers[i]`` a point in domain i."""

    def __init__(self, spec, nf: int, m: int, impulses: list, multipliers: list):
        self.spec, self.nf, self.m = spec, nf, m
        self.meshes = tuple(CollocationLayout(d.intervals, spec.scheme, n_coordinates=nf)
                            for d in spec.domains)
        self.impulses = list(impulses)
        self.n_point = [3 * nf + m + c for c in multipliers]
        pos = len(spec.domains) + sum(nf + c for c in impulses if c is not None)
        self.offsets = []
        for k, mesh in zip(self.n_point, self.meshes):
            self.offsets.append(pos)
            pos += k * mesh.n_points
        self.n_w = pos

    def edge_blocks(self, w: ca.MX) -> list[dict | None]:
        """Per edge: dz_plus and impulse as slices of the symbol w (None: identity)."""
        out, pos = [], len(self.spec.domains)
        for c in self.impulses:
            if c is None:
                out.append(None)
                continue
            out.append({"dz_plus": w[pos:pos + self.nf],
                        "impulse": w[pos + self.nf:pos + self.nf + c]})
            pos += self.nf + c
        return out

    def domain_blocks(self, w: ca.MX) -> list[dict]:
        """Per domain: T and the points' z, dz, ddz, u, lam (rows x points) of w."""
        nf, m, out = self.nf, self.m, []
        for i, (o, k, mesh) in enumerate(zip(self.offsets, self.n_point, self.meshes)):
            V = ca.reshape(w[o:o + k * mesh.n_points], k, mesh.n_points)
            out.append({"T": w[i], "z": V[:nf, :], "dz": V[nf:2 * nf, :],
                        "ddz": V[2 * nf:3 * nf, :], "u": V[3 * nf:3 * nf + m, :],
                        "lam": V[3 * nf + m:, :]})
        return out

    def pack(self, domains: list[dict], edges: list[dict | None]) -> np.ndarray:
        """w from per-domain dicts (T, and z, dz, ddz, u, lam as (M, k) arrays) and per-edge
        dicts (dz_plus, impulse; None for identity edges)."""
        parts = [np.array([float(v["T"]) for v in domains])]
        for e in edges:
            if e is not None:
                parts += [np.asarray(e["dz_plus"], float), np.asarray(e["impulse"], float)]
        for v in domains:
            pts = np.concatenate([np.asarray(v[k], float).reshape(len(v["z"]), -1)
                                  for k in DOMAIN_KEYS[1:]], axis=1)
            parts.append(pts.ravel())
        return np.concatenate(parts)

    def unpack(self, w: np.ndarray) -> tuple[list[dict], list[dict | None]]:
        """The inverse of :meth:`pack`."""
        w, nf, m = np.asarray(w, float).ravel(), self.nf, self.m
        edges, pos = [], len(self.spec.domains)
        for c in self.impulses:
            if c is None:
                edges.append(None)
                continue
            edges.append({"dz_plus": w[pos:pos + nf], "impulse": w[pos + nf:pos + nf + c]})
            pos += nf + c
        domains = []
        for i, (o, k, mesh) in enumerate(zip(self.offsets, self.n_point, self.meshes)):
            P = w[o:o + k * mesh.n_points].reshape(-1, k)
            domains.append({"T": float(w[i]), "z": P[:, :nf], "dz": P[:, nf:2 * nf],
                            "ddz": P[:, 2 * nf:3 * nf], "u": P[:, 3 * nf:3 * nf + m],
                            "lam": P[:, 3 * nf + m:]})
        return domains, edges

    def bounds(self, robot) -> tuple[np.ndarray, np.ndarray]:
        """Boxes of w: the durations, the edges' velocities and impulses, and per point
        z, ż, z̈, u (|u| ≤ u_max; an ankle motor zero while the stance foot is in the air)
        and λ."""
        s, n, nf = self.spec, robot.n, self.nf
        lo = [np.array([d.duration[0] for d in s.domains])]
        hi = [np.array([d.duration[1] for d in s.domains])]
        for c in self.impulses:
            if c is not None:
                lo += [np.full(nf, -30.0), np.full(c, -1e3)]
                hi += [np.full(nf, 30.0), np.full(c, 1e3)]
        for d, k, mesh in zip(s.domains, self.n_point, self.meshes):
            umax = np.full(self.m, s.torque_max)
            umin = -umax
            if robot.actuated[0] and "stance_foot" not in d.contacts:
                umin[0] = umax[0] = 0.0             # the ankle pushes on nothing in the air
            c = k - 3 * nf - self.m
            plo = np.r_[np.full(n, -np.pi), -10.0, -1.0, np.full(nf, -30.0),
                        np.full(nf, -1e3), umin, np.full(c, -1e4)]
            phi = np.r_[np.full(n, np.pi), 10.0, 3.0, np.full(nf, 30.0), np.full(nf, 1e3),
                        umax, np.full(c, 1e4)]
            lo.append(np.tile(plo, mesh.n_points))
            hi.append(np.tile(phi, mesh.n_points))
        return np.concatenate(lo), np.concatenate(hi)
