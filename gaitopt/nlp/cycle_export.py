"""A solved cycle of domains as a :class:`~gaitopt.core.cycle_gait.CycleGait`: each
domain's collocation interpolant on a grid finer than its mesh, and its edge's feet."""
from __future__ import annotations

import numpy as np

from gaitopt.core.cycle_gait import CycleGait, DomainGait
from gaitopt.nlp.cycle_spec import edge_feet, impact_set


def cycle_gait(nlp, solution, refine: int = 10) -> CycleGait:
    """The :class:`CycleGait` of a solved cycle (``nlp``: its
    :class:`~gaitopt.nlp.cycle.CycleNLP`, ``solution`` its CycleSolution)."""
    spec, doms = nlp.spec, []
    for i, (d, lay, v) in enumerate(zip(spec.domains, nlp.layouts, solution.values)):
        nxt = spec.domains[(i + 1) % len(spec.domains)]
        f = lay.interpolate(v["T"], {"q": v["z"], "dq": v["dz"], "ddq": v["ddz"],
                                     "tau": v["u"]}, refine)
        t = np.asarray(f["t"])
        keep = np.r_[np.diff(t) > 0, True]
        landing, lifting = edge_feet(d, nxt)
        doms.append(DomainGait(
            name=d.name, contacts=d.contacts, locks=d.locks, guard=d.guard, reset=d.reset,
            relabel=d.relabel, duration=float(v["T"]), t=t[keep],
            z=np.asarray(f["q"])[keep], dz=np.asarray(f["dq"])[keep],
            ddz=np.asarray(f["ddq"])[keep], u=np.asarray(f["tau"])[keep],
            landing=tuple(landing), lifting=tuple(lifting),
            impact_contacts=tuple(impact_set(d, nxt)[0]) if d.reset == "impact" else ()))
    period = float(sum(v["T"] for v in solution.values))
    stride = float(nlp.stride_of(solution.w))
    first = solution.values[0]
    return CycleGait(spec.name, tuple(doms), stride / period, stride, period,
                          spec.friction, np.asarray(first["z"][0], float),
                          np.asarray(first["dz"][0], float))
