"""Legs without knees (the compass gait): the swing foot cannot clear the ground while the
legs pass each other, and the closed loop takes the passive-walking literature's
convention for it (``SimulationSettings.swing_foot``): only the foot coming down onto the
ground ahead is a contact.  The compass gait with ankle and hip motors then walks under
computed torque and sliding mode, and with a hip motor alone under HZD."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gaitopt.analysis.stability import analyse
from gaitopt.analysis.step_map import StepMap
from gaitopt.control.closed_loop import ClosedLoop
from gaitopt.control.events import EVENT_NAMES, contact_masks
from gaitopt.control.settings import SimulationSettings, passes_through
from gaitopt.control.spec import ControllerSpec
from gaitopt.core.errors import SpecError
from gaitopt.model.chain import ChainModel
from gaitopt.model.chain_spec import load_chain
from gaitopt.nlp.chain_gait import ChainGaitSpec, as_reference_gait, solve_chain_gait

ROOT = Path(__file__).resolve().parents[1]
_X, _Y = EVENT_NAMES.index("foot_x"), EVENT_NAMES.index("foot_y")


@pytest.fixture(scope="module")
def compass_gait():
    """The compass gait with ankle and hip motors and its 0.4 m gait (N = 40, the swing
    foot free to pass through the ground: ground = false)."""
    spec = replace(load_chain(ROOT / "problems/robots/compass-gait.toml"),
                   actuated=(True, True))
    model = ChainModel(spec, 0.0)
    gait = solve_chain_gait(model, ChainGaitSpec(intervals=40, step_length=0.4,
                                                 actuated=(True, True), period_min=0.3,
                                                 period_max=1.5, ground=False))
    return model, as_reference_gait(model, gait)


def _events(foot):
    ev = np.zeros((len(foot), len(EVENT_NAMES)))
    ev[:, [_X, _Y]] = foot
    return ev


def test_only_a_foot_coming_down_ahead_is_a_contact():
    """Through the ground behind and under the stance foot: no contact; out above the
    ground ahead and back down: a contact in that period only.  A foot still under the
    ground when it gets ahead has not come down onto it: no contact."""
    foot = [(-0.2, -0.01), (0.0, -0.02), (0.15, 0.01), (0.3, 0.02), (0.38, -0.001),
            (0.4, -0.01)]
    touching = contact_masks(_events(foot), through=(0.2, 0.0))
    assert touching.tolist() == [False, False, False, False, True, False]
    assert contact_masks(_events(foot)).tolist() == [True, True, False, False, True, True]
    under = [(0.25, -0.01), (0.3, -0.005)]
    assert not contact_masks(_events(under), through=(0.2, 0.0)).any()
    assert contact_masks(_events(under), through=(0.2, 0.001)).tolist() == [True, False]


def test_the_convention_follows_the_knees(compass_gait, model):
    cg, _ = compass_gait
    auto = SimulationSettings()
    assert passes_through(auto, cg) and not passes_through(auto, model)
    assert not passes_through(SimulationSettings(swing_foot="clears"), cg)
    assert passes_through(SimulationSettings(swing_foot="passes_through"), model)
    with pytest.raises(SpecError, match="swing_foot|swing-foot"):
        SimulationSettings(swing_foot="lifts")


@pytest.mark.parametrize("kind", ["ctc", "smc"])
def test_ctc_and_smc_walk_the_compass_gait(compass_gait, kind):
    """The reference's swing foot is under the ground mid-step; with the convention the
    walker takes 10 steps, every heel strike at least half a step ahead and descending, and
    tracks to 1e-3 rad; made to clear the ground, the same loop scuffs in step 1."""
    model, ref = compass_gait
    foot = np.array(model.swing_foot(ref.q.T))
    assert foot[1, 1:-1].min() < -1e-4          # the reference passes through the ground
    spec = ControllerSpec(name=kind, kind=kind, lam=20.0)
    sim = ClosedLoop(model, spec, ref).run(10)
    assert not sim.fell and sim.steps_completed == 10, sim.fall_reason
    for c in sim.heel_strikes:
        assert c.foot_x >= 0.5 * ref.step_length and c.foot_vy < 0
    assert sim.metrics["mean_tracking_error"] < 1e-3
    clears = ClosedLoop(model, spec, ref, settings=SimulationSettings(swing_foot="clears"))
    fell = clears.run(10)
    assert fell.fell and fell.steps_completed == 0 and fell.fall_reason.startswith("scuff")


def test_the_compass_gaits_step_map_agrees_with_differences(compass_gait):
    """SMC on the compass gait: a fixed point, and the sensitivity Jacobian confirmed by
    central differences (resolved: its largest entry 1000x their disagreement)."""
    model, ref = compass_gait
    cl = ClosedLoop(model, ControllerSpec(name="smc", kind="smc", lam=20.0), ref)
    res = analyse(StepMap(cl))
    assert res.stable and res.fixed_point_residual < 1e-10
    assert res.fd_check_resolved and res.fd_check_relative_error < 1e-5


@pytest.mark.slow          # ~10 s: an HZD NLP and a closed loop compiled
def test_the_compass_gait_with_a_hip_motor_walks_its_hzd_gait():
    """A hip motor only: the HZD gait walks 20 steps under hzd_io and its fixed point is
    stable.  The sampled loop's step map has kinks where a heel strike crosses a
    control-period boundary (the held torque jumps there): differences of 1e-5 straddle
    them, those of 1e-7 agree with the sensitivities."""
    spec = load_chain(ROOT / "problems/robots/compass-gait.toml")
    model = ChainModel(replace(spec, actuated=(False, True)), 0.0)
    gait = solve_chain_gait(model, ChainGaitSpec(intervals=30, step_length=0.4,
                                                 actuated=(False, True), period_min=0.3,
                                                 period_max=1.5, ground=False, hzd=True,
                                                 bezier_degree=4))
    ref = as_reference_gait(model, gait)
    hzd = ControllerSpec(name="hzd", kind="hzd_io", lam=1.0, kp=1.0, kd=2.0, epsilon=0.05,
                         control_period=0.001)
    cl = ClosedLoop(model, hzd, ref)
    sim = cl.run(20)
    assert not sim.fell, sim.fall_reason
    res = analyse(StepMap(cl))
    assert res.stable and res.spectral_radius > 0.1     # the unactuated ankle's dynamics
    if not res.fd_check_resolved:
        assert res.extra["fd_recheck_relative_error"] < 1e-4


@pytest.mark.slow          # ~45 s: the kneed walker's HZD NLP (problems/kneed-walker-hzd.toml)
def test_the_kneed_walker_with_hip_and_knee_motors_walks_its_hzd_gait(tmp_path):
    """No ankle torque, hip and knee motors: the HZD gait of kneed-walker-hzd.toml (0.4 m
    at 0.6 m/s) walks 20 steps under hzd_io, and the loop settles on a stable cycle."""
    import json
    from gaitopt.app.cli import main
    problem = ROOT / "problems/kneed-walker-hzd.toml"
    assert main(["optimize", str(problem), "--out", str(tmp_path / "H"), "-q"]) == 0
    assert main(["simulate", "hzd-io", "--gait", str(tmp_path / "H"), "--steps", "20",
                 "--out", str(tmp_path / "S"), "-q"]) == 0
    s = json.loads((tmp_path / "S" / "summary.json").read_text())
    assert not s["fell"] and s["steps_completed"] == 20
    assert main(["stability", "hzd-io", "--gait", str(tmp_path / "H"), "--out",
                 str(tmp_path / "F"), "-q"]) == 0
    f = json.loads((tmp_path / "F" / "summary.json").read_text())
    assert f["stable"] and f["fixed_point_residual"] < 1e-10
