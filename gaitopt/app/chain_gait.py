"""``gaitopt chain-gait``: the periodic gait NLP of any planar chain biped from a problem
file of kind ``chain_gait`` (a model file in ``problems/robots/``, the terrain and the NLP's
targets); thin wiring over :mod:`gaitopt.nlp.chain_gait`."""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import matplotlib
import numpy as np

from gaitopt.app import io
from gaitopt.app.passive import stick_figure, robot_problem
from gaitopt.core.errors import SolverError, SpecError
from gaitopt.core.gait import Gait
from gaitopt.core.tables import blame_overrides
from gaitopt.nlp.collocation import SCHEMES
from gaitopt.model.biped import BipedModel
from gaitopt.model.chain import ChainModel
from gaitopt.model.chain_spec import ChainSpec
from gaitopt.core.gait_file import gait_arrays
from gaitopt.nlp.chain_gait import (ChainGait, ChainGaitSpec, as_reference_gait, motors,
                                    solve_chain_gait)

matplotlib.use("Agg")


@dataclass(frozen=True)
class ChainGaitProblem:
    """A chain-gait problem: the robot, the slope, the NLP, and the slopes solved first
    (each from the last: continuation) before the problem's own."""

    name: str
    robot: ChainSpec
    slope: float
    nlp: ChainGaitSpec
    continuation: tuple[float, ...]
    source: str


def load_chain_gait_problem(path, overrides=()) -> ChainGaitProblem:
    """A ``chain_gait`` problem file, validated (SpecError naming the file and key)."""
    path = Path(path)
    try:
        top, p, robot = robot_problem(path, overrides, "chain_gait", "chain-gait", "nlp")
        if robot.knee_lock:
            raise SpecError(f"{robot.source} has knee locks, which only passive walking "
                            "(gaitopt limit-cycle) models; the gait NLP treats every joint as "
                            "free: use a model file without knee_lock", key="robot.file")
        t = top.sub("terrain", ("slope", "step_height"))
        n = top.sub("nlp", ("intervals", "step_length", "speed", "period_min", "period_max",
                            "clearance", "ground", "actuated", "torque_max", "continuation",
                            "scheme", "hzd", "bezier_degree"))
        if not (n.has("step_length") or n.has("speed")):
            raise SpecError("give step_length [m], speed [m/s] or both (both: the period is "
                            "step_length / speed)", key="nlp.step_length")
        actuated = tuple(n.data.get("actuated", ()))
        if actuated and (len(actuated) != robot.n
                         or not all(isinstance(a, bool) for a in actuated)):
            raise SpecError(f"expected {robot.n} true/false values (the ankle, then the "
                            f"{robot.n - 1} joints between consecutive links)",
                            key="nlp.actuated")
        if actuated and not any(actuated):
            raise SpecError("no joint has a motor: a walker without motors is passive; find "
                            "its cycle with gaitopt limit-cycle (kind = \"passive\"), or set "
                            "at least one true", key="nlp.actuated")
        spec = ChainGaitSpec(
            intervals=n.integer("intervals", 30, minimum=4, large_above=400),
            step_length=n.number("step_length", None, positive=True) if n.has("step_length")
            else None,
            speed=n.number("speed", None, positive=True) if n.has("speed") else None,
            period_min=n.number("period_min", 0.3, positive=True),
            period_max=n.number("period_max", 1.5, positive=True),
            clearance=n.number("clearance", 0.02, minimum=0.0),
            ground=n.boolean("ground", True), actuated=actuated,
            torque_max=n.number("torque_max", 200.0, positive=True),
            scheme=n.string("scheme", "hermite_simpson", choices=SCHEMES),
            hzd=n.boolean("hzd", False),
            bezier_degree=n.integer("bezier_degree", 5, minimum=2, maximum=12),
            step_height=t.number("step_height", 0.0, minimum=-0.3, maximum=0.3))
        motors(spec, robot.actuated, robot.n)            # an HZD gait's, before any work
        if not spec.period_max > spec.period_min:
            raise SpecError("must be > period_min", key="nlp.period_max")
        if spec.step_length is not None and spec.speed is not None and not (
                spec.period_min <= spec.step_length / spec.speed <= spec.period_max):
            raise SpecError(f"step_length / speed = {spec.step_length / spec.speed:.3g} s is "
                            f"not in [period_min, period_max] = [{spec.period_min:g}, "
                            f"{spec.period_max:g}] s", key="nlp.speed")
        cont = n.numbers("continuation", (), minimum=-0.3, longest=20) \
            if n.data.get("continuation", []) != [] else ()     # [] or absent: none
        if any(abs(v) > 0.3 for v in cont):
            raise SpecError("slopes must lie in [-0.3, 0.3] rad", key="nlp.continuation")
        return ChainGaitProblem(name=p.string("name", path.stem), robot=robot,
                                slope=t.number("slope", 0.0, minimum=-0.3, maximum=0.3),
                                nlp=spec, continuation=cont, source=str(path))
    except SpecError as exc:
        exc = exc.with_source(str(path)) if exc.source is None else exc
        with blame_overrides(overrides, str(path)):
            raise exc from None


def solve_chain_problem(prob: ChainGaitProblem, progress=None) -> ChainGait:
    """The problem's gait, solved after its continuation slopes (each from the last);
    SolverError naming the slope that failed."""
    guess: ChainGait | None = None
    stages = prob.continuation + (prob.slope,)
    for k, slope in enumerate(stages):
        if progress:
            progress(f"{prob.name}: slope {slope:g} rad")
        try:
            gait = solve_chain_gait(ChainModel(prob.robot, slope), prob.nlp, guess=guess)
        except SolverError as exc:
            if k == len(stages) - 1 and not prob.continuation:
                raise
            where = (f"nlp.continuation[{k}] = {slope:g} rad" if k < len(prob.continuation)
                     else f"terrain.slope = {slope:g} rad, after the continuation")
            raise SolverError(f"{exc} (at {where}: try a smaller step between slopes)") \
                from None
        guess = gait
    return gait


def run_chain_gait(prob: ChainGaitProblem, out: Path, progress=None) -> dict:
    """Solve (after the continuation slopes), write gait.npz, summary.json and figures."""
    gait = solve_chain_problem(prob, progress)
    robot = replace(prob.robot, actuated=prob.nlp.actuated or prob.robot.actuated)
    model = ChainModel(robot, prob.slope)
    # the reference Gait every later command reads (q = θ, the robot's record), and the
    # NLP's own arrays (θ, its rates, the joint torques u)
    reference = as_reference_gait(model, gait, prob.nlp.step_height)
    io.write_npz(out / "gait.npz", **{**gait_arrays(reference), "theta": gait.theta,
                                      "dtheta": gait.dtheta, "ddtheta": gait.ddtheta,
                                      "u": gait.u})
    summary = {"status": "solved", "ipopt_status": gait.status, "step_period": gait.T,
               "step_length": gait.step_length, "speed": gait.step_length / gait.T,
               "objective": gait.objective, "peak_torque": np.abs(gait.u).max(axis=0).tolist(),
               "slope": prob.slope, "step_height": prob.nlp.step_height,
               "intervals": prob.nlp.intervals, "continuation": list(prob.continuation),
               "impulse": gait.impulse.tolist(), "robot": prob.robot.as_dict(),
               "problem": {"name": prob.name, "source": prob.source}}
    io.write_json(out / "summary.json", summary)
    title = f"{prob.name}: T = {gait.T:.4f} s, slope {prob.slope:g} rad"
    io.save_figure(stick_figure(model, gait.theta, f"One step, {title}"), out / "stick.png")
    io.save_figure(_torque_figure(gait, title), out / "torques.png")
    return summary


def _torque_figure(gait: ChainGait, title: str):
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for j in range(gait.u.shape[1]):
        ax.plot(gait.t, gait.u[:, j], label="ankle" if j == 0 else f"joint {j}")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("torque [N m]")
    ax.set_title(f"Joint torques, {title}", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def chain_reference_gait(path: Path, progress=None) -> Gait:
    """The reference Gait of a ``chain_gait`` problem file: its NLP solved (after its
    continuation slopes), the robot's motors as the NLP had them."""
    prob = load_chain_gait_problem(path)
    gait = solve_chain_problem(prob, progress)
    robot = replace(prob.robot, actuated=prob.nlp.actuated or prob.robot.actuated)
    return as_reference_gait(ChainModel(robot, prob.slope), gait, prob.nlp.step_height)


def legs_of(model) -> tuple[list[int], list[int]]:
    """The indices into ``model.joint_positions``' points of the stance leg with the torso
    and of the swing leg: the five-link robot's, or a chain's (stance foot to hip, the
    torso's top, hip to swing foot)."""
    if isinstance(model, BipedModel):
        return [0, 1, 2, 3], [2, 4, 5]
    k, top = len(model.spec.leg), 1 if model.spec.torso else 0
    return list(range(k + 1 + top)), [k] + list(range(k + 1 + top, model.n + 1 + top))
