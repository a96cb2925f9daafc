"""Model files of planar serial-chain bipeds: the ``[robot]`` table (schema:
``problems/robots/README.md``) read and validated into a :class:`ChainSpec` (links from the
stance foot to the swing foot, point masses, motors, knee locks).  The dynamics built from
it are :class:`gaitopt.model.chain.ChainModel`'s."""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Mapping

from gaitopt.core.errors import SpecError
from gaitopt.core.tables import Table, read_toml


@dataclass(frozen=True)
class Link:
    """One rigid link: mass [kg], inertia about its COM [kg m²], length [m] and the COM's
    distance from its foot-side joint (torso: from the hip) [m]."""

    name: str
    m: float
    I: float
    l: float
    c: float


@dataclass(frozen=True)
class ChainSpec:
    """A planar biped with point feet (schema: ``problems/robots/README.md``).

    Attributes:
        name: robot name.
        leg: the links of one leg from the foot to the hip.
        torso: the link on the hip, or None.
        hip_mass, foot_mass: point masses at the hip and at each foot [kg].
        g: gravity [m/s²].
        source: the model file it came from.
        actuated: which joints have a motor, the stance ankle first, then each joint
            between consecutive links (empty: every joint but the ankle).
        knee_lock: McGeer's knee locks (legs of two links): the stance knee is held
            straight, the swing knee swings free until it straightens (the knee strike, a
            plastic impact) and is then held until the heel strike
            (:mod:`gaitopt.model.phases`).
    """

    name: str
    leg: tuple[Link, ...]
    torso: Link | None = None
    hip_mass: float = 0.0
    foot_mass: float = 0.0
    g: float = 9.81
    source: str = ""
    actuated: tuple[bool, ...] = ()
    knee_lock: bool = False

    @property
    def links(self) -> tuple[Link, ...]:
        """Stance leg (foot to hip), torso, swing leg (hip to foot)."""
        return self.leg + ((self.torso,) if self.torso else ()) + tuple(reversed(self.leg))

    @property
    def n(self) -> int:
        return len(self.links)

    @property
    def total_mass(self) -> float:
        return (2 * sum(k.m for k in self.leg) + (self.torso.m if self.torso else 0.0)
                + self.hip_mass + 2 * self.foot_mass)

    @property
    def leg_length(self) -> float:
        return sum(k.l for k in self.leg)

    def as_dict(self) -> dict[str, Any]:
        d = {"name": self.name, "g": self.g, "hip_mass": self.hip_mass,
             "foot_mass": self.foot_mass,
             "leg": [vars(k).copy() for k in self.leg]}
        if self.torso:
            d["torso"] = vars(self.torso).copy()
        if self.knee_lock:
            d["knee_lock"] = True
        if self.actuated:
            d["actuated"] = list(self.actuated)
        return d


def _link(t: Table, name: str, torso: bool = False) -> Link:
    lk = Link(name=t.string("name", name), m=t.number("m", required=True, minimum=0.0),
              I=t.number("I", 0.0, minimum=0.0), l=t.number("l", required=True, positive=True),
              c=t.number("c", required=True, minimum=0.0))
    if lk.c > lk.l:
        raise SpecError(f"the COM distance c = {lk.c} m lies beyond the link (l = {lk.l} m)",
                        key=f"{t.path}.c")
    return lk


def parse_chain(data: Mapping[str, Any], source: str = "<robot>") -> ChainSpec:
    """A model file's ``[robot]`` table, validated."""
    try:
        top = Table(data, "", ("robot",))
        if not top.has("robot"):
            raise SpecError("missing; a model file needs a [robot] table", key="robot")
        r = top.sub("robot", ("name", "description", "g", "leg", "torso", "hip_mass",
                              "foot_mass", "reference", "actuated", "knee_lock"))
        legs = r.data.get("leg")
        if not isinstance(legs, list) or not 1 <= len(legs) <= 4:
            raise SpecError("expected 1 to 4 [[robot.leg]] tables (links from the foot to "
                            "the hip)", key="robot.leg")
        keys = ("name", "m", "I", "l", "c")
        leg = tuple(_link(Table(x, f"robot.leg[{i}]", keys), f"leg{i + 1}")
                    for i, x in enumerate(legs))
        torso = _link(r.sub("torso", keys), "torso", True) if r.has("torso") else None
        spec = ChainSpec(name=r.string("name", Path(source).stem), leg=leg, torso=torso,
                         hip_mass=r.number("hip_mass", 0.0, minimum=0.0),
                         foot_mass=r.number("foot_mass", 0.0, minimum=0.0),
                         g=r.number("g", 9.81, positive=True), source=source)
        act = r.data.get("actuated", [])
        if act and (not isinstance(act, list) or len(act) != spec.n
                    or not all(isinstance(a, bool) for a in act)):
            raise SpecError(f"expected {spec.n} true/false values: the stance ankle, then "
                            f"the {spec.n - 1} joints between consecutive links (stance leg "
                            "from the foot, [torso,] swing leg from the hip)",
                            key="robot.actuated")
        spec = replace(spec, actuated=tuple(act), knee_lock=r.boolean("knee_lock", False))
        if spec.knee_lock and len(spec.leg) != 2:
            raise SpecError(f"knee locks need legs of two links (shank, thigh); this leg has "
                            f"{len(spec.leg)}", key="robot.knee_lock")
        if spec.total_mass <= 0:
            raise SpecError("the robot has no mass", key="robot.leg")
        return spec
    except SpecError as exc:
        raise exc.with_source(source) from None


def load_chain(path) -> ChainSpec:
    """Read and validate a model file (``problems/robots/NAME.toml``)."""
    return parse_chain(read_toml(path, "model file"), str(path))


def thesis_chain() -> ChainSpec:
    """The thesis's five-link biped as a chain (Table 5.1, links 1, 5 shank; 2, 4 thigh)."""
    from gaitopt.model.params import BipedParams
    p = BipedParams.thesis()
    leg = (Link("shank", p.m[0], p.I[0], p.l[0], p.d[0]),
           Link("thigh", p.m[1], p.I[1], p.l[1], p.d[1]))
    return ChainSpec("thesis", leg, Link("torso", p.m[2], p.I[2], p.l[2], p.d[2]), g=p.g)
