"""``gaitopt limit-cycle``: passive walking down a slope (problem files of kind
``passive``; schema: ``problems/README.md``), its limit cycles and multipliers, written as
summary.json, cycle.npz and figures."""
from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from gaitopt.analysis.passive import LimitCycle, PassiveWalker
from gaitopt.app import io, plots
from gaitopt.core.errors import SolverError, SpecError
from gaitopt.core.tables import Table, apply_overrides, blame_overrides, read_toml
from gaitopt.model.chain import ChainModel
from gaitopt.model.chain_spec import ChainSpec, load_chain


@dataclass(frozen=True)
class PassiveProblem:
    """A passive-walking problem: the robot, the slope and stairs (``step_height`` < 0:
    down), a guess of the post-impact state and step time of the cycle sought (the top
    level of the results) and of others."""

    name: str
    robot: ChainSpec
    slope: float
    guess: tuple[float, ...]
    period: float
    time_unit: str
    others: tuple[tuple[str, tuple[float, ...], float], ...]
    source: str
    foot_mass_limit: tuple[float, ...] = ()
    step_height: float = 0.0


def robot_problem(path: Path, overrides, kind: str, command: str, section: str
                  ) -> tuple[Table, Table, ChainSpec]:
    """Read a problem file on a robot model file (kinds ``passive``, ``chain_gait``), with
    its overrides: the top level, ``[problem]`` (of the right kind) and the robot."""
    data = apply_overrides(read_toml(path, "problem file"), overrides, str(path))
    check_kind(data, kind, command)                 # the kind first: the keys depend on it
    top = Table(data, "", ("problem", "robot", "terrain", section))
    p = top.sub("problem", ("name", "kind", "description"))
    p.string("description", "")                     # checked, though only people read it
    robot_file = path.parent / top.sub("robot", ("file",)).string("file", required=True)
    if not robot_file.is_file():
        raise SpecError(f"no such model file {robot_file}", key="robot.file")
    return top, p, load_chain(robot_file)


#: The longest step a guess may ask for, in the model's time unit (the passive walker
#: looks for the heel strike that long: PassiveWalker's 2 x PERIOD_HALF).
PERIOD_MAX = 20.0

#: The command for each problem kind (kinds checked first, so that a file of another kind
#: is named as such, not by the first key it does not know).
COMMAND_OF_KIND = {"design": "design", "dynamic": "optimize", "hzd": "optimize",
                   "constraint_functions": "optimize", "passive": "limit-cycle",
                   "chain_gait": "chain-gait"}


def problem_kind(path: Path) -> str | None:
    """The ``problem.kind`` a problem file declares (None when it names none: a five-link
    file's default, or a broken file, which the command's own reader then names)."""
    try:
        data = read_toml(path, "problem file")
    except SpecError:
        return None
    problem = data.get("problem") if isinstance(data, dict) else None
    kind = problem.get("kind") if isinstance(problem, dict) else None
    return kind if isinstance(kind, str) else None


def check_kind(data, kind: str, command: str) -> None:
    """SpecError (key problem.kind, the command to use) unless the file's kind is ``kind``."""
    problem = data.get("problem") if isinstance(data, dict) else None
    found = problem.get("kind") if isinstance(problem, dict) else None
    if found == kind:
        return
    if found is None and not (isinstance(data, dict) and "robot" in data):
        found = "design"                       # a five-link problem file's default kind
    if found is None:
        raise SpecError(f"missing; gaitopt {command} needs kind = \"{kind}\"",
                        key="problem.kind")
    use = COMMAND_OF_KIND.get(found) if isinstance(found, str) else None
    raise SpecError(f"gaitopt {command} needs kind = \"{kind}\", this file is {found!r}"
                    + (f": use gaitopt {use}" if use else ""), key="problem.kind")


def load_passive_problem(path, overrides=()) -> PassiveProblem:
    path = Path(path)
    try:
        top, p, robot = robot_problem(path, overrides, "passive", "limit-cycle", "passive")
        terrain = top.sub("terrain", ("slope", "step_height"))
        slope = terrain.number("slope", 0.0, minimum=-0.5, maximum=0.5)
        step_height = terrain.number("step_height", 0.0, minimum=-0.5, maximum=0.0)
        ps = top.sub("passive", ("guess", "period", "time_unit", "other", "foot_mass_limit"))
        n = 2 * (robot.n - 2 if robot.knee_lock else robot.n)   # knee locks: both legs straight
        guess = ps.vector("guess", n)
        period = ps.number("period", required=True, positive=True, maximum=PERIOD_MAX)
        others = []
        if not isinstance(ps.data.get("other", []), list):
            raise SpecError(f"expected a list of tables ([[passive.other]]: name, guess, "
                            f"period), got {ps.data['other']!r}", key="passive.other")
        for i, o in enumerate(ps.data.get("other", [])):
            t = Table(o, f"passive.other[{i}]", ("name", "guess", "period"))
            others.append((t.string("name", f"cycle{i + 2}"), t.vector("guess", n),
                           t.number("period", required=True, positive=True,
                                    maximum=PERIOD_MAX)))
        betas = ps.vector("foot_mass_limit", 2) if ps.has("foot_mass_limit") else ()
        if betas and not (min(betas) > 0 and betas[0] != betas[1]):
            raise SpecError(f"expected two different foot masses > 0 (the cycle at foot mass "
                            f"0 is extrapolated from the cycles at both), got {list(betas)}",
                            key="passive.foot_mass_limit")
        return PassiveProblem(name=p.string("name", path.stem), robot=robot, slope=slope,
                              step_height=step_height,
                              guess=guess, period=period,
                              time_unit=ps.string("time_unit", "s"), others=tuple(others),
                              source=str(path),
                              foot_mass_limit=betas)
    except SpecError as exc:
        exc = exc.with_source(str(path)) if exc.source is None else exc
        with blame_overrides(overrides, str(path)):
            raise exc from None


@functools.lru_cache(maxsize=8)
def step_map(robot: ChainSpec, slope: float, step_height: float) -> PassiveWalker:
    """The passive walker of a robot on its terrain (the one loop's step map, zero
    torque; two phases with knee locks, one without)."""
    return PassiveWalker(ChainModel(robot, slope), step_height=step_height)


def passive_reference_gait(path, progress=None):
    """The reference a closed loop walks with the zero-torque law for a passive problem
    file: its limit cycle as a Gait (:func:`~gaitopt.analysis.passive.cycle_gait`).  A
    problem that extrapolates to a foot mass of zero (``foot_mass_limit``) walks the robot
    with the first foot mass given (the loop cannot walk a massless foot)."""
    from dataclasses import replace
    from gaitopt.analysis.passive import cycle_gait
    prob = load_passive_problem(path)
    robot = (replace(prob.robot, foot_mass=prob.foot_mass_limit[0])
             if prob.foot_mass_limit else prob.robot)
    if progress:
        progress(f"finding the limit cycle of {prob.name}")
    P = step_map(robot, prob.slope, prob.step_height)
    gait = cycle_gait(P, P.limit_cycle(np.array(prob.guess)))
    return replace(gait, info={**gait.info, "file": str(path), "problem": prob.name,
                               "foot_mass": robot.foot_mass})


def _link_labels(robot: ChainSpec) -> list[str]:
    """θ1.. named by link: the stance leg from the foot, the torso, the swing leg from the
    hip."""
    k = len(robot.leg)
    return [f"θ{i + 1} " + ("stance " if i < k else "swing " if i >= robot.n - k else "")
            + link.name for i, link in enumerate(robot.links)]


def _phase_figure(t, th, dth, title: str, labels=None, time_unit: str = "s") -> Figure:
    fig = Figure(figsize=(6, 4.5))
    ax = fig.subplots()
    for i in range(th.shape[1]):
        ax.plot(th[:, i], dth[:, i], label=labels[i] if labels else f"θ{i + 1}")
    ax.set_xlabel("angle [rad]")
    ax.set_ylabel("rate [rad/s]" if time_unit == "s" else f"rate [rad per {time_unit}]")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    return fig


def stick_figure(model: ChainModel, th, title: str, frames: int = 10,
                  length_unit: str = "m") -> Figure:
    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    for k in np.linspace(0, len(th) - 1, frames).astype(int):
        P = np.array(model.joint_points(th[k]))
        ax.plot(P[0], P[1], "-o", ms=2, color=str(0.7 - 0.6 * k / len(th)))
    ax.axhline(0, color="k", lw=0.8)
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=10)
    ax.set_xlabel(f"along the ground [{length_unit}]")
    ax.set_ylabel(f"normal to the ground [{length_unit}]")
    fig.tight_layout()
    return fig


def _cycle(prob: PassiveProblem, guess) -> tuple[LimitCycle, dict, tuple]:
    """The cycle from a guess; with ``foot_mass_limit`` = (β1, β2), the cycles of the robot
    with foot masses β1, β2 (well conditioned) extrapolated linearly to β → 0 (Richardson:
    the error is O(β²)).  Also (walker, cycle) to sample: the cycle's own, or β1's."""
    if not prob.foot_mass_limit:
        P = step_map(prob.robot, prob.slope, prob.step_height)
        lc = P.limit_cycle(np.array(guess))
        return lc, {}, (P, lc)
    from dataclasses import replace
    cycles, walkers = [], []
    for beta in prob.foot_mass_limit:
        walkers.append(step_map(replace(prob.robot, foot_mass=beta), prob.slope,
                                prob.step_height))
        cycles.append(walkers[-1].limit_cycle(np.array(guess)))
        guess = cycles[-1].fixed_point
    (b1, b2), (c1, c2) = prob.foot_mass_limit, cycles
    w1, w2 = b2 / (b2 - b1), -b1 / (b2 - b1)          # value at β = 0 of the line through both
    ex = lambda a, b: w1 * a + w2 * b
    mult = ex(np.sort_complex(c1.multipliers), np.sort_complex(c2.multipliers))
    mult = mult[np.argsort(-np.abs(mult))]
    lc = LimitCycle(fixed_point=ex(c1.fixed_point, c2.fixed_point),
                    step_period=ex(c1.step_period, c2.step_period), multipliers=mult,
                    residual=max(c1.residual, c2.residual),
                    step_length=ex(c1.step_length, c2.step_length),
                    speed=ex(c1.speed, c2.speed), newton_iterations=c1.newton_iterations
                    + c2.newton_iterations, slope=prob.slope, step_height=prob.step_height)
    return lc, {"foot_mass_limit": {"method": "Richardson extrapolation to foot mass 0 from "
                                              "two cycles", "foot_masses": list(prob.foot_mass_limit),
                                    "cycles": [c1.as_dict(), c2.as_dict()],
                                    "sampled_foot_mass": b1}}, (walkers[0], c1)


def run_limit_cycle(prob: PassiveProblem, out: Path) -> dict:
    from gaitopt.analysis.passive import cycle_gait
    from gaitopt.core.gait_file import gait_arrays
    lc, extra, (P, sampled) = _cycle(prob, prob.guess)
    model = P.model
    # |P(x*) - x*| by a step of the map (for an extrapolated limit: of each cycle)
    if extra:
        check = max(c["residual"] for c in extra["foot_mass_limit"]["cycles"])
    else:
        check = float(np.abs(P.step(lc.fixed_point)[0] - lc.fixed_point).max())
    others = []
    for name, guess, _ in prob.others:
        try:
            o, _, _ = _cycle(prob, guess)
            if np.abs(o.fixed_point - lc.fixed_point).max() < 1e-6:
                others.append({"name": name, "status": "the same cycle as the top level"})
            else:
                others.append({"name": name, **o.as_dict()})
        except SolverError as exc:
            others.append({"name": name, "status": "not found", "reason": str(exc)})
    sim = P.walk(sampled)
    t, th, dth, *phase = P.trajectory(sampled, sim)
    io.write_npz(out / "cycle.npz", t=t, theta=th, dtheta=dth,
                 **({"knee_locked": phase[0]} if phase else {}))
    # the cycle as the reference the closed loop walks with the zero-torque law
    io.write_npz(out / "gait.npz", **gait_arrays(cycle_gait(P, sampled, sim)))
    title = (f"{prob.name}: T = {lc.step_period:.5f} {prob.time_unit}, slope {prob.slope:g} rad"
             + (f", stairs {prob.step_height:+g} m" if prob.step_height else ""))
    io.save_figure(_phase_figure(t, th, dth, f"Limit cycle\n{title}", _link_labels(prob.robot),
                                 prob.time_unit),
                   out / "phase.png")
    io.save_figure(stick_figure(model, th, f"One step\n{title}",
                                 length_unit="m" if prob.time_unit == "s" else "leg lengths"),
                   out / "stick.png")
    io.save_figure(plots.multipliers_figure(lc.multipliers, f"Floquet multipliers, {prob.name}"),
                   out / "multipliers.png")
    summary = {**lc.as_dict(), "fixed_point_check": check,
               "other_cycles": others, "time_unit": prob.time_unit,
               "multipliers_method": "sensitivities through the closed loop's step map "
                                     "(zero torque; RK4, h = 0.5 ms) and the impact"
                                     + ("s (knee strike, heel strike), event times"
                                        if prob.robot.knee_lock else ", event time")
                                     + " eliminated",
               "section": "after the heel strike and support exchange"
                          + (", both legs straight: (stance leg, swing leg) angles and rates"
                             if prob.robot.knee_lock else ": the chain's angles and rates"),
               "robot": prob.robot.as_dict(),
               "problem": {"name": prob.name, "source": prob.source}, **extra}
    io.write_json(out / "summary.json", summary)
    return summary
