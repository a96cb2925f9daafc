"""Gaits as cycles of domains: the ``[cycle]`` table of a problem file (kind = "cycle").

A gait is a cycle of *domains* (FROST's word): each has its contact set (the feet on the
ground: none in flight, the stance foot, or both), its own mesh and free duration; the
*edge* that leaves it is written with it, as its ``guard`` and ``reset``, and leads to the
next domain (the last one's to the first).  Writing an edge with the domain it leaves
makes a cycle's edges one to one with its domains, so no edge can dangle, repeat or name a
domain that is not there, which separate ``[[edge]]`` tables with ``from``/``to`` allow.

Guards: ``touchdown`` (a foot that is off the ground reaches it) and ``lift_off`` (a foot's
normal force reaches zero).  Resets: ``impact`` (plastic, with the next domain's contact
set; eq. 2.46 for any contact set) and ``identity``; ``relabel = true`` adds the support
exchange (eq. 2.47) after the reset.  Exactly one edge relabels: a cycle is one step.
Which feet land or lift on an edge follows from the two contact sets, and the guard and
reset are checked against it (a touchdown needs a foot that lands, an impact too; a
lift-off a foot that lifts and no impact).

Example (running)::

    [[cycle.domain]]
    name = "stance"
    contacts = ["stance_foot"]
    guard = "lift_off"
    reset = "identity"
    [[cycle.domain]]
    name = "flight"
    contacts = []
    guard = "touchdown"
    reset = "impact"
    relabel = true
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

from gaitopt.core.errors import SpecError
from gaitopt.core.tables import Table
from gaitopt.model.floating import CONTACT_NAMES

GUARDS = ("touchdown", "lift_off", "knee_lock")
#: The knees a domain may hold locked (McGeer's knee locks), stance knee first.
LOCK_NAMES = ("stance_knee", "swing_knee")
#: The support exchange on the names of feet and knees.
SWAP = {"stance_foot": "swing_foot", "swing_foot": "stance_foot",
         "stance_knee": "swing_knee", "swing_knee": "stance_knee"}
RESETS = ("impact", "identity")
SCHEMES = ("hermite_simpson", "trapezoidal")


@dataclass(frozen=True)
class DomainSpec:
    """One domain of the cycle and the edge that leaves it.

    Attributes:
        name: shown in results.
        contacts: the feet on the ground (names of :data:`CONTACT_NAMES`).
        locks: the knees held straight (names of :data:`LOCK_NAMES`; McGeer's locks).
        intervals: mesh intervals of its collocation.
        duration: (min, max) of its free duration [s].
        min_fraction: its least share of the cycle's time (flight ≥ 0.25 of the stride).
        clearance: the free swing foot's least height over the middle half [m].
        trailing_clearance: the least height of the foot that left the ground at the
            domain's start, over the domain's second half [m] (a running flight's rear
            foot: without it the optimum skims the ground).
        guard, reset, relabel: the edge to the next domain.
    """

    name: str
    contacts: tuple[str, ...]
    locks: tuple[str, ...]
    intervals: int
    duration: tuple[float, float]
    min_fraction: float
    clearance: float
    guard: str
    reset: str
    relabel: bool
    trailing_clearance: float = 0.0


@dataclass(frozen=True)
class CycleSpec:
    """A cycle-of-domains gait problem.

    Attributes:
        name, description, source: the problem and its file.
        robot: a preset name or model file (resolved against the file's folder).
        domains: the cycle, in order.
        speed: average forward speed [m/s], or None (free: a passive walker's);
            step_length: its step length [m] or None (free).
        slope: the ground's slope [rad], positive downhill.
        friction: the friction coefficient the forces must stay inside (|F_t| ≤ μ F_n).
        torque_max: |u| of every motor [N m] (0: a passive walker); joint_speed_max
            [rad/s].
        knee_min: least knee flexion [rad] (0: no hyperextension).
        touchdown_speed_min: a landing foot's least downward speed [m/s].
        scheme: collocation scheme of every domain.
        max_iter, tol: Ipopt's.
        guess_swing: the first guess's leg spread [rad] either side of the vertical;
            guess_period: its cycle time [s] (None: the stride over the speed).
        acceleration_weight: w_a of the objective's ∫ w_a |ẍ|² dt [N² m² s⁴].
        sweep_speeds: the speeds ``gaitopt sweep`` solves at, in order, each warm-started
            from the one before [m/s].
    """

    name: str
    description: str
    source: str
    robot: str
    domains: tuple[DomainSpec, ...]
    speed: float | None
    step_length: float | None
    friction: float
    torque_max: float
    joint_speed_max: float
    knee_min: float
    touchdown_speed_min: float
    scheme: str = "hermite_simpson"
    slope: float = 0.0
    max_iter: int = 1000
    tol: float = 1e-8
    guess_swing: float = 0.25
    guess_period: float | None = None
    sweep_speeds: tuple[float, ...] = ()
    acceleration_weight: float = 0.01
    extra: dict = field(default_factory=dict, compare=False)


def edge_feet(a: DomainSpec, b: DomainSpec) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The feet that land and that lift on the edge from ``a`` to ``b``, in ``a``'s labels
    (a relabelling edge swaps the names of ``b``'s contacts back)."""
    after = {SWAP[c] if a.relabel else c for c in b.contacts}
    landed = tuple(c for c in CONTACT_NAMES if c in after and c not in a.contacts)
    lifted = tuple(c for c in CONTACT_NAMES if c in a.contacts and c not in after)
    return landed, lifted


def edge_locks(a: DomainSpec, b: DomainSpec) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The knees that lock and that are released on the edge from ``a`` to ``b``, in
    ``a``'s labels."""
    after = {SWAP[c] if a.relabel else c for c in b.locks}
    engaged = tuple(c for c in LOCK_NAMES if c in after and c not in a.locks)
    released = tuple(c for c in LOCK_NAMES if c in a.locks and c not in after)
    return engaged, released


def impact_set(a: DomainSpec, b: DomainSpec) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The contacts and locks that hold during the impact on the edge from ``a`` to ``b``,
    in ``a``'s labels: the next domain's contacts, and every knee locked before or after
    (legs are rigid through the impact; a knee released by the edge frees after it)."""
    contacts = {SWAP[c] if a.relabel else c for c in b.contacts}
    locks = {SWAP[c] if a.relabel else c for c in b.locks} | set(a.locks)
    return (tuple(c for c in CONTACT_NAMES if c in contacts),
            tuple(c for c in LOCK_NAMES if c in locks))


def _domain(t: Table) -> DomainSpec:
    contacts = t.data.get("contacts", None)
    if not isinstance(contacts, list) or any(c not in CONTACT_NAMES for c in contacts) \
            or len(set(contacts)) != len(contacts):
        raise SpecError(f"expected a list of distinct feet from {list(CONTACT_NAMES)} "
                        "([] for flight)", key=t.key("contacts"))
    dur = t.numbers("duration", (0.02, 1.0), minimum=0.0)
    if len(dur) != 2 or not 0 < dur[0] < dur[1]:
        raise SpecError("expected [min, max] with 0 < min < max, in seconds",
                        key=t.key("duration"))
    locks = t.data.get("locks", [])
    if not isinstance(locks, list) or any(c not in LOCK_NAMES for c in locks) \
            or len(set(locks)) != len(locks):
        raise SpecError(f"expected a list of distinct knees from {list(LOCK_NAMES)}",
                        key=t.key("locks"))
    return DomainSpec(
        name=t.string("name", required=True), contacts=tuple(contacts),
        locks=tuple(c for c in LOCK_NAMES if c in locks),
        intervals=t.integer("intervals", 10, minimum=2, maximum=200),
        duration=(float(dur[0]), float(dur[1])),
        min_fraction=t.number("min_fraction", 0.0, minimum=0.0, maximum=0.9),
        clearance=t.number("clearance", 0.0, minimum=0.0, maximum=0.5),
        guard=t.string("guard", required=True, choices=GUARDS),
        reset=t.string("reset", required=True, choices=RESETS),
        relabel=t.boolean("relabel", False),
        trailing_clearance=t.number("trailing_clearance", 0.0, minimum=0.0, maximum=0.5))


def _check_edges(domains: tuple[DomainSpec, ...], path: str) -> None:
    if sum(d.relabel for d in domains) != 1:
        raise SpecError("exactly one domain's edge must relabel (relabel = true): a cycle "
                        "is one step, and the support changes once in it", key=path)
    for i, a in enumerate(domains):
        b = domains[(i + 1) % len(domains)]
        landed, lifted = edge_feet(a, b)
        engaged, released = edge_locks(a, b)
        key = f"{path}[{i}]"
        what = (f"from {a.name!r} {list(a.contacts)} to {b.name!r} {list(b.contacts)}"
                f"{' (relabelled)' if a.relabel else ''}: lands {list(landed)}, lifts "
                f"{list(lifted)}, locks {list(engaged)}")
        if a.guard == "touchdown" and not landed:
            raise SpecError(f"guard 'touchdown' needs a foot that lands; {what}",
                            key=key + ".guard")
        if a.guard == "lift_off" and (not lifted or landed or engaged):
            raise SpecError(f"guard 'lift_off' needs a foot that lifts and none that "
                            f"lands or locks; {what}", key=key + ".guard")
        if a.guard == "knee_lock" and (not engaged or landed or lifted):
            raise SpecError(f"guard 'knee_lock' needs a knee that locks and no foot that "
                            f"lands or lifts; {what}", key=key + ".guard")
        if (a.reset == "impact") != bool(landed or engaged):
            raise SpecError(f"reset must be 'impact' exactly when a foot lands or a knee "
                            f"locks; {what}", key=key + ".reset")
        if not a.contacts and not b.contacts:
            raise SpecError(f"two flight domains in a row; {what}", key=key + ".contacts")


def parse_cycle(data: Mapping[str, Any], source: str) -> CycleSpec:
    """Validate a cycle problem (already parsed TOML); SpecError names the file's key."""
    top = Table(data, "", ("problem", "robot", "cycle"))
    prob = top.sub("problem", ("name", "kind", "description"))
    prob.string("kind", required=True, choices=("cycle",))
    rob = top.sub("robot", ("file", "preset"))
    robot = rob.string("file", None) or rob.string("preset", None)
    if robot is None:
        raise SpecError("missing; expected file = MODEL FILE or preset = NAME", key="robot")
    c = top.sub("cycle", ("domain", "speed", "step_length", "friction", "torque_max",
                          "joint_speed_max", "knee_min", "touchdown_speed_min", "scheme",
                          "max_iter", "tol", "guess_swing", "sweep_speeds",
                          "acceleration_weight", "slope", "guess_period"))
    raw = c.data.get("domain")
    if not isinstance(raw, list) or len(raw) < 2:
        raise SpecError("expected two or more [[cycle.domain]] tables", key="cycle.domain")
    keys = ("name", "contacts", "locks", "intervals", "duration", "min_fraction", "clearance",
            "trailing_clearance", "guard", "reset", "relabel")
    domains = tuple(_domain(Table(d, f"cycle.domain[{i}]", keys)) for i, d in enumerate(raw))
    _check_edges(domains, "cycle.domain")
    names = [d.name for d in domains]
    if len(set(names)) != len(names):
        raise SpecError(f"domain names must differ, got {names}", key="cycle.domain")
    return CycleSpec(
        name=prob.string("name", required=True), description=prob.string("description", ""),
        source=source, robot=robot, domains=domains,
        speed=c.number("speed", None, positive=True, maximum=10.0),
        slope=c.number("slope", 0.0, minimum=-0.3, maximum=0.3),
        step_length=c.number("step_length", None, positive=True, maximum=3.0),
        friction=c.number("friction", 0.8, positive=True, maximum=5.0),
        torque_max=c.number("torque_max", 150.0, minimum=0.0),
        joint_speed_max=c.number("joint_speed_max", 20.0, positive=True),
        knee_min=c.number("knee_min", 0.0, minimum=-0.5, maximum=1.0),
        touchdown_speed_min=c.number("touchdown_speed_min", 0.05, minimum=0.0),
        scheme=c.string("scheme", "hermite_simpson", choices=SCHEMES),
        max_iter=c.integer("max_iter", 1000, minimum=1, maximum=100000),
        tol=c.number("tol", 1e-8, positive=True, maximum=1e-2),
        guess_swing=c.number("guess_swing", 0.25, positive=True, maximum=1.0),
        guess_period=c.number("guess_period", None, positive=True, maximum=10.0),
        acceleration_weight=c.number("acceleration_weight", 0.01, minimum=0.0),
        sweep_speeds=c.numbers("sweep_speeds", (), positive=True) if c.has("sweep_speeds")
        else ())
