"""A gait of several domains (running, walking with double support): the multi-domain
counterpart of :class:`~gaitopt.core.gait.Gait`, what the cycle NLP hands the closed loop.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DomainGait:
    """One domain of a solved cycle and the edge that leaves it.

    Attributes:
        name, contacts, locks, guard, reset, relabel: as the problem file's domain.
        duration: T [s]; t: the fine grid (k,) from 0 to T; z, dz, ddz: (k, n + 2) floating
            coordinates, rates, accelerations; u: (k, motors) the reference's torques.
        landing, lifting: the feet its edge puts down and lifts (before relabelling).
        impact_contacts: the contact set of its edge's impact (the next domain's).
    """

    name: str
    duration: float
    contacts: tuple[str, ...]
    locks: tuple[str, ...]
    guard: str
    reset: str
    relabel: bool
    t: np.ndarray
    z: np.ndarray
    dz: np.ndarray
    ddz: np.ndarray
    u: np.ndarray
    landing: tuple[str, ...]
    lifting: tuple[str, ...]
    impact_contacts: tuple[str, ...]


@dataclass(frozen=True)
class CycleGait:
    """A solved cycle as a closed loop's reference: its domains in order, the speed,
    stride and period it was solved for, the friction coefficient it was held inside, and
    the state at the first domain's start (just after the cycle's last reset)."""

    name: str
    domains: tuple[DomainGait, ...]
    speed: float
    stride_length: float
    period: float
    friction: float
    start_z: np.ndarray
    start_dz: np.ndarray


def ident(name: str) -> str:
    """A domain's name as part of a C identifier (letters, digits, single underscores)."""
    return re.sub("_+", "_", "".join(c if c.isalnum() else "_" for c in name)).strip("_")
