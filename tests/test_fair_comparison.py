"""The fair comparison: gains chosen by one criterion on training samples, controllers
compared on held-out samples.

Checked by other expressions than the code's: the criterion on hand-made rows, the
bookkeeping against a serial loop walking each sample by hand, the training samples
against the study's (disjoint seeds), sliding mode with η = 0 against computed torque with
the same λ (the same law: identical walks), and the verdict's wording on each side.
"""
from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from gaitopt.analysis.robustness import Candidate, LoopRecipe, loop_for, walk
from gaitopt.analysis.study_spec import draw_samples, parse_study
from gaitopt.analysis.tuning import CRITERION, candidates, choose, fair_comparison
from gaitopt.app.cli import main
from gaitopt.app.io import write_gait
from gaitopt.app.reproduce.fair import gain_dependence, verdict
from gaitopt.control.closed_loop import SimulationSettings
from gaitopt.control.spec import ControllerSpec, Uncertainty
from gaitopt.core.errors import SpecError

CTC = ControllerSpec(name="ctc", kind="ctc", lam=40.0)
SMC = ControllerSpec(name="smc", kind="smc", lam=15.0, eta=(20.0,) * 5)
STUDY = {"samples": 6, "seed": 9, "steps": 3, "batch": 4, "design_case": "none",
         "e_m": {"dist": "uniform", "low": 0.0, "high": 2.0},
         "e_I": {"dist": "uniform", "low": 0.0, "high": 2.0},
         "tuning": {"training_samples": 5, "ctc_lambda": [20.0, 50.0],
                    "smc_lambda": [20.0, 50.0], "smc_eta": [0.0, 30.0]}}


@pytest.fixture(scope="module")
def gait(smooth24_gait):
    return smooth24_gait


def recipes(gait, model):
    return [LoopRecipe(s, gait, model.params, Uncertainty.case("none"), SimulationSettings())
            for s in (CTC, SMC)]


# ------------------------------------------------------------ the criterion
def _rows(label, fell, errors):
    return [{"controller": label, "fell": f, "reason": "slip" if f else "", "steps": 3,
             "error_mean": None if f else e, "error_max": None if f else e,
             "peak_torque": None if f else 1.0, "energy": None if f else 1.0}
            for f, e in zip(fell, errors)]


def test_the_criterion_is_fewest_falls_then_median_error_then_gentler_gains(gait, model):
    rec = recipes(gait, model)[0]
    cands = [Candidate(rec, (lam, 0.2, 0, 0, 0, 0, 0), f"c{lam:g}") for lam in (10, 20, 30, 40)]
    rows = (_rows("c10", [1, 1, 0, 0], [0, 0, .01, .01])     # 2 falls, least error
            + _rows("c20", [1, 0, 0, 0], [0, .05, .04, .06])  # 1 fall, median .05
            + _rows("c30", [0, 0, 1, 0], [.03, .09, 0, .02])  # 1 fall, median .03: chosen
            + _rows("c40", [0, 1, 0, 0], [.03, 0, .09, .02]))  # 1 fall, median .03, λ larger
    t = choose("ctc", cands, rows)
    assert t.tried[t.chosen]["label"] == "c30" and t.gains[0] == 30
    assert [c["falls"] for c in t.tried] == [2, 1, 1, 1]
    assert t.tried[2]["error_median"] == pytest.approx(0.03)
    assert t.on_grid_edge is False
    assert "fewest falls" in CRITERION and "median tracking error" in CRITERION


def test_candidates_are_the_grids_and_other_laws_are_refused(gait, model):
    study = parse_study({"robustness": STUDY})
    ctc, smc = recipes(gait, model)
    c = candidates(ctc, study.tuning)
    assert [x.gains[0] for x in c] == [20.0, 50.0] and all(x.gains[2:] == (0.0,) * 5 for x in c)
    s = candidates(smc, study.tuning)
    assert [(x.gains[0], x.gains[2]) for x in s] == [(20, 0), (20, 30), (50, 0), (50, 30)]
    assert all(x.gains[1] == SMC.alpha for x in s)
    hzd = replace(ctc, spec=replace(CTC, kind="hzd_io"))
    with pytest.raises(SpecError, match="robustness.tuning"):
        candidates(hzd, study.tuning)


def test_training_samples_are_drawn_apart_from_the_held_out_ones():
    study = parse_study({"robustness": STUDY})
    train, held = draw_samples(study.training(), 0.6), draw_samples(study, 0.6)
    assert study.tuning.training_seed == study.seed + 1 and len(train) == 5
    assert not {s.errors for s in train} & {s.errors for s in held}
    with pytest.raises(SpecError, match="training_seed"):
        parse_study({"robustness": {**STUDY, "tuning": {"training_seed": 9}}})


# ------------------------------------------------------------ the procedure
def test_sliding_mode_without_switching_walks_as_computed_torque(gait, model):
    """SMC's nominal term with η = 0 is computed torque's law (K_D = 2λ, K_P = λ² on the
    same estimate; the integral term enters through r only): the same walks."""
    ctc, smc = (loop_for(r) for r in recipes(gait, model))
    study = parse_study({"robustness": STUDY})
    walked = 0
    for s in draw_samples(study, gait.step_period)[:3]:
        a = walk(ctc, s, 3, np.r_[30.0, 0.2, np.zeros(5)])
        b = walk(smc, s, 3, np.r_[30.0, 0.2, np.zeros(5)])
        assert a["fell"] == b["fell"] and a["steps"] == b["steps"]
        assert a["fall_reason"] == b["fall_reason"]
        if a["error_mean"] is None:
            assert b["error_mean"] is None
        else:
            walked += 1
            assert a["error_mean"] == pytest.approx(b["error_mean"], rel=1e-9, abs=1e-12)
    assert walked >= 1                                 # a comparison of numbers, not of falls


def test_the_comparison_is_its_bookkeeping_done_by_hand(gait, model):
    """The training rows are every candidate on every training sample; the choice is the
    criterion's on them; the held-out rows are each controller with its chosen gains on
    each of the study's samples, walked here one by one."""
    study = parse_study({"robustness": STUDY})
    recs = recipes(gait, model)
    fc = fair_comparison(recs, study, gait.step_period, workers=1)
    train = draw_samples(study.training(), gait.step_period)
    assert len(fc.training.rows) == 6 * len(train)          # 2 CTC + 4 SMC candidates
    for rec in recs:
        cands = candidates(rec, study.tuning)
        again = choose(rec.spec.name, cands, fc.training.rows)
        assert again.gains == fc.tuned[rec.spec.name].gains
        loop = loop_for(rec)
        mine = [walk(loop, s, study.steps, np.asarray(again.gains), rec.spec.name)
                for s in draw_samples(study, gait.step_period)]
        theirs = [r for r in fc.rows if r["controller"] == rec.spec.name]
        assert [r["sample"] for r in theirs] == list(range(study.samples))
        assert mine == theirs
        st = fc.statistics[rec.spec.name]
        assert st["falls"] == sum(r["fell"] for r in mine) and st["walks"] == study.samples
    p = fc.paired["ctc - smc"]
    fa = np.array([r["fell"] for r in fc.rows if r["controller"] == "ctc"])
    fb = np.array([r["fell"] for r in fc.rows if r["controller"] == "smc"])
    assert p["fall_rate_difference"] == pytest.approx(fa.mean() - fb.mean())


# ------------------------------------------------------------ the verdict's words
def _pair(d, lo, hi, eci=None, both=10):
    return {"fall_rate_difference": d, "fall_rate_difference_ci": [lo, hi],
            "error_difference_ci": eci, "pairs_both_walked": both}


@pytest.mark.parametrize("pair,words", [
    (_pair(0.2, 0.1, 0.3), "sliding mode falls less"),
    (_pair(-0.2, -0.3, -0.1), "computed torque falls less"),
    (_pair(0.02, -0.03, 0.07), "do not differ significantly"),
    (_pair(0.02, -0.03, 0.07, [0.01, 0.02]), "sliding mode tracks better"),
    (_pair(0.02, -0.03, 0.07, [-0.02, -0.01]), "computed torque tracks better"),
    (_pair(0.02, -0.03, 0.07, [-0.01, 0.01]), "neither tracks significantly better"),
])
def test_the_verdict_says_what_the_intervals_support(pair, words):
    stats = {"ctc": {"error_median": 0.02}, "smc": {"error_median": 0.005}}
    assert words in verdict(stats, pair)


def test_gain_dependence_says_when_a_fixed_gain_could_reverse_it():
    def tuned(rates):
        return {"candidates": [{"fall_rate": r} for r in rates]}
    assert "overlap" in gain_dependence({"ctc": tuned([0.2, 0.6]), "smc": tuned([0.1, 0.4])})
    assert "do not overlap" in gain_dependence({"ctc": tuned([0.5, 0.6]),
                                                "smc": tuned([0.0, 0.1])})


# ------------------------------------------------------------ the command
def test_robustness_with_a_tuning_table_writes_the_fair_comparison(gait, model, tmp_path):
    write_gait(tmp_path / "gait.npz", gait, model.params)
    lines = ["[robustness]", "samples = 4", "seed = 3", "steps = 2", "batch = 4",
             'design_case = "none"', "[robustness.e_m]", 'dist = "uniform"', "low = 0.0",
             "high = 1.0", "[robustness.tuning]", "training_samples = 3",
             "ctc_lambda = [20.0, 40.0]", "smc_lambda = [20.0]", "smc_eta = [0.0, 20.0]"]
    (tmp_path / "fair.toml").write_text("\n".join(lines) + "\n")
    out = tmp_path / "out"
    assert main(["robustness", "ctc", "smc", "--gait", str(tmp_path / "gait.npz"), "--study",
                 str(tmp_path / "fair.toml"), "--out", str(out), "--workers", "1",
                 "--quiet"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert set(s["tuning"]["tuned"]) == {"ctc", "smc"} and s["tuning"]["criterion"] == CRITERION
    assert s["tuning"]["training_walks"] == 3 * (2 + 2) and s["walks"] == 4 * 2
    assert "gain_curves.png" in s["figures"] and (out / "gain_curves.png").stat().st_size > 0
    csv = (out / "tuning.csv").read_text().splitlines()
    assert len(csv) == 1 + 4 and sum(line.endswith(",True") for line in csv) == 2
    chosen = s["tuning"]["tuned"]["ctc"]["lambda"]
    replay = next((out / "worst").glob("ctc-*.toml")).read_text()
    assert f"lambda = {chosen!r}" in replay                  # the replay walks the chosen gains


@pytest.mark.parametrize("tuning,key", [("training_seed = 3", "training_seed"),
                                        ('ctc_lambda = [20, "x"]', "ctc_lambda"),
                                        ("smc_eta = [-1.0]", "smc_eta"),
                                        ("ctc_lambda = []", "ctc_lambda"),
                                        ("nonsense = 1", "nonsense")])
def test_a_bad_tuning_table_names_its_file_and_key(tuning, key, tmp_path, capsys):
    study = tmp_path / "study.toml"
    study.write_text(f"[robustness]\nsamples = 4\nseed = 3\n[robustness.tuning]\n{tuning}\n")
    out = tmp_path / "out"
    assert main(["robustness", "ctc", "--gait", "walk-control", "--study", str(study),
                 "--out", str(out), "-q"]) == 2
    err = capsys.readouterr().err
    assert str(study) in err and f"robustness.tuning.{key}" in err and not out.exists()
    assert "Traceback" not in err


def test_a_controller_that_cannot_be_tuned_is_refused_before_walking(gait, model, tmp_path,
                                                                   capsys):
    write_gait(tmp_path / "gait.npz", gait, model.params)
    study = tmp_path / "study.toml"
    study.write_text("[robustness]\nsamples = 4\nseed = 3\n[robustness.tuning]\n")
    out = tmp_path / "out"
    assert main(["robustness", "hzd-io", "--gait", str(tmp_path / "gait.npz"), "--study",
                 str(study), "--out", str(out), "-q"]) == 2
    err = capsys.readouterr().err
    # refused as a controller no study can walk (before the study file is read), naming it
    assert "hzd-io.toml" in err and "controller.kind" in err and "robustness" in err
    assert not out.exists()
