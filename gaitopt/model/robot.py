"""One robot interface: what every layer may ask of a robot, whichever model file or preset
it came from.

A :class:`Robot` is a planar biped in single support (stance foot pinned at the origin)
with ``n`` generalised coordinates, described by named ``casadi.Function`` attributes that
share their names and signatures across the robot families:

    ``mass_matrix(x) -> D``, ``bias(x, dx) -> h``, ``gravity(x) -> G`` (eq. 2.19:
    D ẍ + h + G = Bu), ``forward_dynamics(x, dx, tau) -> ddx`` (tau: generalised forces),
    ``energy(x, dx) -> E``, ``swing_foot(x) -> p``, ``swing_foot_velocity(x, dx) -> v``,
    ``impact_full(x, dx_minus) -> (dx_plus, impulse, old_stance_foot_v)`` (the plastic
    impact of eq. 2.46), ``relabel(x, dx) -> (x, dx)`` (eq. 2.47), ``transition(x,
    dx_minus) -> (x_plus, dx_plus)``, ``inverse_dynamics(x, dx, ddx) -> tau``,
    ``stance_force(x, dx, ddx) -> F`` (the stance foot's ground reaction, tangential and
    normal to the ground), ``com(x) -> c``, ``hip(x) -> p``, ``torso_angle(x) -> angle``
    (from the ground's normal; 0 without a torso), ``torso_com(x) -> c`` (where a push
    acts: the torso's COM, or the hip),

plus ``name``, ``source``, ``slope`` [rad], ``n``, ``coordinate_names``, ``joint_names``
(the stance ankle, then each joint between consecutive links), ``actuated`` (one flag a
joint), ``input_matrix`` B (n x motors: the motors' joint torques to generalised
forces), ``leg_length``, ``total_mass``, ``key`` (what identifies its dynamics) and
``scaled(e_m, e_I, e_l, e_d)``, the estimated robot of thesis §4.3.  Two classes implement it:
:class:`~gaitopt.model.biped.BipedModel` (the thesis's five-link robot in relative angles
q, its torques the joint torques, B = I) and :class:`~gaitopt.model.chain.ChainModel`
(any chain from a model file, in absolute angles θ).  :func:`load_robot` builds the right
one from a preset name or a model file: a file that describes a five-link robot (legs of
two links, a torso, no point masses, no knee locks) is a ``BipedModel``, so the thesis's
file and the ``thesis`` preset are the same robot; every other file is a ``ChainModel``.

Names: "robot" for what a model file describes (the word the field uses: FROST's
``RobotLinks``, Drake's ``MultibodyPlant`` of a robot), "coordinates" for its generalised
coordinates (q or θ), "input matrix" for B (the term of the underactuated-control
literature, B in D q̈ + C q̇ + G = B u).
"""
from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Protocol, Union, runtime_checkable

import casadi as ca
import numpy as np

from gaitopt.core.errors import SpecError
from gaitopt.core.tables import read_toml
from gaitopt.model.biped import BipedModel
from gaitopt.model.chain import ChainModel
from gaitopt.model.chain_spec import ChainSpec, parse_chain
from gaitopt.model.params import BipedParams


@runtime_checkable
class Robot(Protocol):
    """What every layer may ask of a robot (module docstring)."""

    name: str
    source: str
    slope: float
    n: int
    coordinate_names: tuple[str, ...]
    joint_names: tuple[str, ...]
    actuated: tuple[bool, ...]
    input_matrix: np.ndarray
    mass_matrix: ca.Function
    bias: ca.Function
    gravity: ca.Function
    forward_dynamics: ca.Function
    energy: ca.Function
    swing_foot: ca.Function
    swing_foot_velocity: ca.Function
    impact_full: ca.Function
    relabel: ca.Function
    transition: ca.Function
    inverse_dynamics: ca.Function
    stance_force: ca.Function
    com: ca.Function
    hip: ca.Function
    torso_angle: ca.Function
    torso_com: ca.Function
    leg_length: float
    total_mass: float
    key: tuple

    def scaled(self, e_m: float = 0.0, e_I: float = 0.0, e_l: float = 0.0,
               e_d: float = 0.0) -> "Robot":
        """The estimated robot of thesis §4.3 (every link's m, I, l, d scaled)."""


@dataclass(frozen=True)
class RobotSummary:
    """The numbers ``gaitopt model`` prints for any robot, in the robot's units.

    Attributes:
        name, source: the robot and where it came from (a preset name or a file).
        family: ``five-link`` (:class:`BipedModel`) or ``chain`` (:class:`ChainModel`).
        links: the links' names, stance foot to swing foot.
        coordinates: the generalised coordinates' names.
        actuated: the names of the joints with a motor.
        total_mass, hip_mass, foot_mass: [kg]; leg_length [m]; g [m/s²].
        upright_energy: V with every link upright or hanging, at rest [J].
        upright_condition: cond(D) of the absolute-angle mass matrix there (the same
            number for both families: it does not depend on the coordinates' labels).
        upright_spd: that D is symmetric positive definite.
    """

    name: str
    source: str
    family: str
    links: tuple[str, ...]
    coordinates: tuple[str, ...]
    actuated: tuple[str, ...]
    total_mass: float
    hip_mass: float
    foot_mass: float
    leg_length: float
    g: float
    upright_energy: float
    upright_condition: float
    upright_spd: bool


#: Names of the thesis robot's links, stance foot to swing foot.
FIVE_LINK_NAMES = ("shank", "thigh", "torso", "thigh", "shank")


def robots_dir() -> Path:
    """The installed folder of the shipped model files (``problems/robots``)."""
    return Path(str(resources.files("gaitopt.examples") / "problems" / "robots"))


def resolve_robot_file(name: str | Path) -> Path | None:
    """A model file (a ``[robot]`` table): a path, or the name of one shipped in
    ``problems/robots/``; None when ``name`` is neither."""
    path = Path(name)
    if not path.is_file():
        path = robots_dir() / f"{name}.toml"
    if not path.is_file():
        return None
    return path if "robot" in read_toml(path, "model file") else None


def five_link_params(spec: ChainSpec) -> BipedParams | None:
    """The five-link parameters of a chain that is the thesis's kind of robot (legs of two
    links, a torso, no point masses, no knee locks), else None."""
    if (len(spec.leg) != 2 or spec.torso is None or spec.hip_mass or spec.foot_mass
            or spec.knee_lock):
        return None
    links = spec.links
    return BipedParams(m=tuple(k.m for k in links), I=tuple(k.I for k in links),
                       l=tuple(k.l for k in links), d=tuple(k.c for k in links), g=spec.g)


def load_robot(source: Union[str, Path], slope: float = 0.0) -> Robot:
    """The robot of a preset name (``thesis``, ``rabbit``, ... of
    :attr:`BipedParams.PRESETS`) or of a model file (a path, or the name of a shipped one:
    ``kneed-walker``), on a slope of ``slope`` rad; see the module docstring for which
    class it is.  Raises SpecError naming the file and key for a bad file, or the source
    for an unknown name."""
    name = str(source)
    if name in BipedParams.PRESETS:
        # RABBIT has no ankle motor (point feet)
        motors = (False,) + (True,) * 4 if name.startswith("rabbit") else None
        return BipedModel(BipedParams.preset(name), slope, name=name, source=name,
                          actuated=motors)
    path = resolve_robot_file(source)
    if path is None:
        raise SpecError(f"not a robot preset ({', '.join(BipedParams.PRESETS)}) nor a model "
                        f"file with a [robot] table (shipped: "
                        f"{', '.join(sorted(p.stem for p in robots_dir().glob('*.toml')))})",
                        source=name)
    spec = parse_chain(read_toml(path, "model file"), str(path))
    params = five_link_params(spec)
    if params is not None:          # the motors a five-link file does not state: all
        return BipedModel(params, slope, name=spec.name, source=str(path),
                          actuated=spec.actuated or None)
    return ChainModel(spec, slope)


def summarize(robot: Robot) -> RobotSummary:
    """The :class:`RobotSummary` of any robot."""
    if isinstance(robot, BipedModel):
        p = robot.params
        th = np.zeros(5)
        D = np.array(robot.mass_matrix_theta(th))
        links, hip, foot = FIVE_LINK_NAMES, 0.0, 0.0
        total, leg, g, family = p.total_mass, p.leg_length, p.g, "five-link"
        energy = float(robot.energy(np.zeros(5), np.zeros(5)))
    else:
        s = robot.spec
        th = np.zeros(robot.n)
        D = np.array(robot.mass_matrix(th))
        links, hip, foot = tuple(k.name for k in s.links), s.hip_mass, s.foot_mass
        total, leg, g, family = s.total_mass, s.leg_length, s.g, "chain"
        energy = float(robot.energy(th, th))
    actuated = tuple(j for j, on in zip(robot.joint_names, robot.actuated) if on)
    spd = bool(np.allclose(D, D.T) and np.linalg.eigvalsh(0.5 * (D + D.T)).min() > 0)
    return RobotSummary(name=robot.name, source=robot.source, family=family, links=links,
                        coordinates=tuple(robot.coordinate_names), actuated=actuated,
                        total_mass=float(total), hip_mass=float(hip), foot_mass=float(foot),
                        leg_length=float(leg), g=float(g), upright_energy=energy,
                        upright_condition=float(np.linalg.cond(D)), upright_spd=spd)
