"""Robustness studies: the study loop's runtime inputs, samples, statistics, Dask.

Tolerances: the study loop against the fixed-model loop 1e-9 rad (CTC; the same
arithmetic reordered), the push's angular momentum 1e-9 kg m²/s, Wilson intervals to
the 4 digits the references print.
"""
from __future__ import annotations

import csv
import json
import math
from dataclasses import replace

import numpy as np
import pytest

import thesis_forms as tf
from gaitopt.analysis.robustness import (LoopRecipe, controller_statistics, loop_for,
                                         median_interval, paired_difference_interval, walk,
                                         wilson_interval)
from gaitopt.analysis.study_spec import draw_sample, draw_samples, parse_study
from gaitopt.app.cli import main
from gaitopt.app.io import write_gait
from gaitopt.control.closed_loop import ClosedLoop, SimulationSettings
from gaitopt.control.spec import ControllerSpec, Push, Sample, Uncertainty
from gaitopt.core.errors import SpecError
from gaitopt.model.biped import BipedModel, dynamics_terms_function, parameter_vector

CTC = ControllerSpec(name="ctc", kind="ctc", lam=40.0)
SMC = ControllerSpec(name="smc", kind="smc", lam=15.0, eta=(20.0,) * 5)
THESIS_BOX = {"e_m": {"dist": "uniform", "low": 0.0, "high": 2.0},
              "e_I": {"dist": "uniform", "low": 0.0, "high": 2.0},
              "e_l": {"dist": "uniform", "low": 0.0, "high": 0.1},
              "e_d": {"dist": "uniform", "low": 0.0, "high": 0.1}}


@pytest.fixture(scope="module")
def gait(smooth24_gait):
    return smooth24_gait


@pytest.fixture(scope="module")
def gait_file(gait, model, tmp_path_factory):
    path = tmp_path_factory.mktemp("gait") / "gait.npz"
    write_gait(path, gait, model.params)
    return path


def recipe(spec, gait, model, design="none"):
    return LoopRecipe(spec, gait, model.params, Uncertainty.case(design), SimulationSettings())


# ------------------------------------------------------------ the study loop's inputs
def test_dynamics_terms_with_parameters_as_input_equal_the_model(rng):
    p = BipedModel().params.scaled(0.3, -0.2, 0.05, 0.1)
    ref = BipedModel(p)
    terms = dynamics_terms_function(p.g)
    for _ in range(3):
        q, dq = rng.normal(size=5), rng.normal(size=5)
        D, h, G = (np.array(v) for v in terms(q, dq, parameter_vector(p)))
        assert np.abs(D - np.array(ref.mass_matrix(q))).max() < 1e-12
        assert np.abs(h - np.array(ref.bias(q, dq))).max() < 1e-12
        assert np.abs(G - np.array(ref.gravity(q))).max() < 1e-12


def test_study_loop_with_the_controllers_own_estimate_walks_as_the_fixed_loop(model, gait):
    unc = Uncertainty.case("40")
    a = ClosedLoop(model, CTC, gait, unc).run(4)
    b = ClosedLoop(model, CTC, gait, unc, study=True).run(4)
    assert a.steps_completed == b.steps_completed == 4
    assert a.q.shape == b.q.shape and np.abs(a.q - b.q).max() < 1e-9


#: The stance foot pinned (its lifts and slips recorded, not falls): for the tests of the
#: study inputs' mechanics, which walk on after a push or a large estimate error.
PINNED = SimulationSettings(stance_foot="pinned")


def test_estimate_input_is_the_estimate_the_fixed_loop_builds(model, gait):
    """A per-link estimate given at run time = the loop built with that uncertainty."""
    fixed = ClosedLoop(model, CTC, gait, Uncertainty("custom", 0.7, 0.3, 0.05, -0.05),
                       PINNED).run(3)
    loop = ClosedLoop(model, CTC, gait, Uncertainty.case("none"), PINNED, study=True)
    errors = ((0.7,) * 5, (0.3,) * 5, (0.05,) * 5, (-0.05,) * 5)
    other = loop.run_sample(Sample(errors=errors), 3)
    assert np.abs(fixed.q - other.q).max() < 1e-9
    default = loop.run(3)
    assert np.abs(default.q - other.q).max() > 1e-4       # the input is really used


def test_push_changes_angular_momentum_about_the_stance_foot_by_its_moment(model, params, rng):
    """Δ of the angular momentum about the pinned stance foot = (torso COM) × (P, 0), by
    rigid-body mechanics written independently of the model (thesis_forms)."""
    from gaitopt.control.period import build_push
    push = build_push(model)
    for _ in range(3):
        q, dq = rng.normal(scale=0.3, size=5), rng.normal(size=5)
        P = float(rng.normal(scale=20))
        x_plus = np.array(push(np.r_[q, dq], P)[0]).ravel()
        assert np.allclose(x_plus[:5], q)
        th = model.M @ q
        L0 = tf.angular_momentum_about([0, 0], th, model.M @ dq, [0, 0], [0, 0], params)
        L1 = tf.angular_momentum_about([0, 0], th, model.M @ x_plus[5:], [0, 0], [0, 0], params)
        c = np.array(model.torso_com(q)).ravel()
        assert abs((L1 - L0) - (-c[1] * P)) < 1e-9


def test_noise_is_the_same_chunked_or_not_and_changes_the_walk(model, gait):
    loop = ClosedLoop(model, SMC, gait, Uncertainty.case("none"), study=True)
    s = Sample(noise_seed=7, noise_q_std=0.002, noise_dq_std=0.02)
    a = loop.run(3, noise=s.noise(loop.max_periods(3)))
    b = loop.run(3, noise=s.noise(loop.max_periods(3)), chunked=False)
    assert a.q.shape == b.q.shape and np.abs(a.q - b.q).max() < 1e-12
    clean = loop.run(3)
    assert np.abs(clean.q[:200] - a.q[:200]).max() > 1e-5
    with pytest.raises(ValueError):
        ClosedLoop(model, SMC, gait).run(1, noise=np.zeros((10, 10)))


def test_push_is_applied_once_in_its_step_at_its_time(model, gait):
    loop = ClosedLoop(model, CTC, gait, Uncertainty.case("none"), PINNED, study=True)
    clean = loop.run(3)
    pushed = loop.run(3, push=Push(step=2, time=0.1, impulse=15.0))
    start = clean.step_start[1]
    k = start + int(np.ceil(0.1 / CTC.control_period))        # first period at t_ref >= 0.1
    assert np.allclose(clean.q[:k + 1], pushed.q[:k + 1], atol=1e-12)
    assert np.abs(clean.dq[k + 1] - pushed.dq[k + 1]).max() > 0.1


# ------------------------------------------------------------ samples
def test_samples_are_reproducible_bounded_and_independent_of_the_count():
    study = parse_study({"robustness": {"samples": 50, "seed": 3, **THESIS_BOX,
                                        "model_errors": "per_link"}})
    a, b = draw_samples(study, 0.6), draw_samples(study, 0.6)
    assert a == b
    more = draw_samples(replace(study, samples=80), 0.6)
    assert more[:50] == a
    other = draw_samples(replace(study, seed=4), 0.6)
    assert other[0].errors != a[0].errors
    e = np.array([s.errors for s in a])                 # (50, 4, 5)
    assert e[:, :2].min() >= 0 and e[:, :2].max() <= 2 and e[:, 2:].max() <= 0.1
    assert e[:, :2].max() > 1.8 and e[:, :2].min() < 0.2  # the range is really covered
    assert np.ptp(e[0, 0]) > 0                          # per link: links differ


def test_truncated_normal_and_lognormal_respect_their_bounds():
    study = parse_study({"robustness": {"samples": 300, "seed": 1, "e_m": {
        "dist": "normal", "mean": 0.0, "std": 0.5, "low": -0.3, "high": 0.4}, "e_I": {
        "dist": "lognormal", "sigma": 0.4, "high": 1.0}}})
    e = np.array([s.errors for s in draw_samples(study, 0.5)])
    assert e[:, 0].min() >= -0.3 and e[:, 0].max() <= 0.4
    assert e[:, 1].min() > -1 and e[:, 1].max() <= 1.0
    assert abs(np.median(np.log1p(e[:, 1, 0]))) < 0.1     # log(1 + e) centred on mu = 0


def test_pushes_and_noise_follow_the_study():
    study = parse_study({"robustness": {"samples": 40, "seed": 1, "push": {
        "probability": 0.5, "step": 2, "magnitude": {"dist": "uniform", "low": -5,
                                                     "high": 5}},
        "noise": {"q_std": 0.001}}})
    s = draw_samples(study, 0.7)
    pushed = [x.push for x in s if x.push is not None]
    assert 10 < len(pushed) < 30
    assert all(p.step == 2 and 0 <= p.time <= 0.7 and abs(p.impulse) <= 5 for p in pushed)
    assert len({x.noise_seed for x in s}) == 40 and s[0].noise_q_std == 0.001


@pytest.mark.parametrize("table, key", [
    ({"samples": 0}, "robustness.samples"),
    ({"e_m": {"dist": "uniform", "low": -1.5, "high": 1}}, "robustness.e_m.low"),
    ({"e_m": {"dist": "gamma"}}, "robustness.e_m.dist"),
    ({"e_I": {"dist": "normal", "mean": 0}}, "robustness.e_I.std"),
    ({"push": {"probability": 0.5}}, "robustness.push.magnitude"),
    ({"noise": {"q_std": -1}}, "robustness.noise.q_std"),
    ({"design_case": "300"}, "robustness.design_case"),
    ({"sample": 3}, "robustness.sample"),
])
def test_bad_study_tables_name_the_key(table, key):
    with pytest.raises(SpecError) as err:
        parse_study({"robustness": table}, "study.toml")
    assert err.value.key == key and str(err.value).startswith("study.toml")


# ------------------------------------------------------------ statistics
@pytest.mark.parametrize("k, n, lo, hi", [(0, 10, 0.0, 0.2775), (1, 10, 0.0179, 0.4042),
                                          (5, 10, 0.2366, 0.7634), (10, 10, 0.7225, 1.0),
                                          (81, 263, 0.2553, 0.3662)])
def test_wilson_interval_against_published_values(k, n, lo, hi):
    """Wilson (1927) score intervals as tabulated (e.g. Newcombe 1998, Brown, Cai &
    DasGupta 2001; 81/263 is Newcombe's example)."""
    a, b = wilson_interval(k, n)
    assert abs(a - lo) < 1e-4 and abs(b - hi) < 1e-4


def test_paired_difference_interval():
    rng = np.random.default_rng(0)
    a = rng.uniform(size=200) < 0.3
    d, (lo, hi) = paired_difference_interval(a, a)
    assert d == 0 and lo < 0 < hi and abs(lo + hi) < 1e-12
    b = a | (rng.uniform(size=200) < 0.4)               # b falls whenever a does, and more
    d, (lo, hi) = paired_difference_interval(b, a)
    assert d > 0 and lo > 0 and lo < d < hi
    d2, (lo2, hi2) = paired_difference_interval(a, b)   # antisymmetric
    assert abs(d2 + d) < 1e-12 and abs(lo2 + hi) < 1e-12 and abs(hi2 + lo) < 1e-12


def test_median_interval_covers_the_median():
    x = np.arange(1, 101, dtype=float)
    med, (lo, hi) = median_interval(x)
    assert med == 50.5 and (lo, hi) == (40, 61)      # the ranks tabulated for n = 100
    assert median_interval([]) == (None, None)


# ------------------------------------------------------------ outcomes
def test_a_controller_with_zero_gains_always_falls(model, gait):
    zero = replace(CTC, name="zero", lam=0.0)
    study = parse_study({"robustness": {"samples": 6, "seed": 2, "steps": 10, **THESIS_BOX}})
    loop = loop_for(recipe(zero, gait, model))
    rows = [walk(loop, s, 10) for s in draw_samples(study, gait.step_period)]
    stats = controller_statistics(rows)
    assert stats["fall_rate"] == 1.0 and stats["error_median"] is None
    assert sum(stats["fall_reasons"].values()) == 6
    good = [walk(loop_for(recipe(CTC, gait, model)), s, 10)
            for s in draw_samples(study, gait.step_period)]
    assert controller_statistics(good)["fall_rate"] == 0.0       # the same samples walk


def test_pushes_and_noise_make_things_worse(model, gait):
    loop = loop_for(recipe(CTC, gait, model))
    base = {"samples": 12, "seed": 5, "steps": 5, **THESIS_BOX}
    calm = parse_study({"robustness": base})
    pushed = parse_study({"robustness": {**base, "push": {"step": 2, "magnitude": {
        "dist": "uniform", "low": 25.0, "high": 40.0}}}})
    noisy = parse_study({"robustness": {**base, "noise": {"q_std": 2e-3, "dq_std": 2e-2}}})
    rows = {name: [walk(loop, s, 5) for s in draw_samples(st, gait.step_period)]
            for name, st in (("calm", calm), ("pushed", pushed), ("noisy", noisy))}
    assert [r["e_m_1"] for r in rows["calm"]] == [r["e_m_1"] for r in rows["pushed"]]
    falls = {k: sum(r["fell"] for r in v) for k, v in rows.items()}
    assert falls["pushed"] > falls["calm"]
    # without a push, what ends a walk is the stance foot leaving its friction cone right
    # after a heel strike (the estimate's error in the first torques), never a scuff
    assert {r["reason"] for r in rows["calm"] if r["fell"]} <= {"slip", "lift"}
    # noise: the controller chatters (K_P = 1600 on 2 mrad of noise), and the chattering
    # torques push the stance foot out of its cone: more falls than without noise
    assert falls["noisy"] > falls["calm"]
    # with the foot pinned (the same walks, slips recorded only): higher peak torque and more
    # energy in every walk; the mean error is dominated by the reference here
    pinned = loop_for(replace(recipe(CTC, gait, model), settings=PINNED))
    calm_p, noisy_p = ([walk(pinned, s, 5) for s in draw_samples(st, gait.step_period)]
                       for st in (calm, noisy))
    both = [(a, b) for a, b in zip(calm_p, noisy_p) if not a["fell"] and not b["fell"]]
    assert len(both) >= 6
    assert all(b["peak_torque"] > a["peak_torque"] for a, b in both)
    assert all(b["energy"] > a["energy"] for a, b in both)


# ------------------------------------------------------------ the command, on Dask
def write_study(path, **extra):
    lines = ["[robustness]", "samples = 8", "seed = 11", "steps = 3", "batch = 3",
             'design_case = "40"', "worst = 2"]
    lines += [f"{k} = {v}" for k, v in extra.items()]
    for k, d in THESIS_BOX.items():
        lines += [f"[robustness.{k}]", f'dist = "uniform"', f"low = {d['low']}",
                  f"high = {d['high']}"]
    lines += ["[robustness.push]", "step = 2",
              'magnitude = { dist = "uniform", low = -30.0, high = 30.0 }',
              "[robustness.noise]", "q_std = 0.0002", "dq_std = 0.002"]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.slow          # several seconds; CI runs the slow checks too
def test_robustness_command_same_rows_with_one_and_two_dask_workers(tmp_path, gait_file,
                                                                     capsys):
    pytest.importorskip("distributed")
    study = write_study(tmp_path / "study.toml")
    ctrl = tmp_path / "smc.toml"
    ctrl.write_text('[controller]\nname = "smc"\nkind = "smc"\nlambda = 15.0\n')
    outs = {}
    for w in (1, 2):
        out = tmp_path / f"R{w}"
        rc = main(["robustness", "ctc", str(ctrl), "--gait", str(gait_file), "--study",
                   str(study), "--out", str(out), "--workers", str(w), "-q"])
        assert rc == 0
        outs[w] = out
    a, b = ((o / "samples.csv").read_text() for o in outs.values())
    assert a == b
    rows = list(csv.DictReader(a.splitlines()))
    assert len(rows) == 16 and [r["controller"] for r in rows[:2]] == ["ctc", "smc"]
    s = json.loads((outs[2] / "summary.json").read_text())
    assert s["samples"] == 8 and s["workers"] == 2 and s["executor"] == "local-cluster"
    assert s["walks_per_second"] > 0 and s["wall_time_s"] > 0
    for name in ("ctc", "smc"):
        c = s["controllers"][name]
        falls = sum(r["fell"] == "True" for r in rows if r["controller"] == name)
        assert c["fall_rate"] == falls / 8
        assert c["fall_rate_ci"] == list(wilson_interval(falls, 8))
    assert "ctc - smc" in s["paired"]
    for f in s["figures"]:
        assert (outs[2] / f).stat().st_size > 1000
    # the worst walk, replayed from its controller file, is the same walk
    worst = s["worst"]["smc"][0]
    rc = main(["simulate", str(outs[2] / worst["file"]), "--gait", str(gait_file),
               "--steps", "3", "--out", str(tmp_path / "replay"), "-q"])
    assert rc == 0
    r = json.loads((tmp_path / "replay" / "summary.json").read_text())
    assert r["steps_completed"] == worst["steps"] and r["fall_reason"] == worst["fall_reason"]
    if worst["error_mean"] is not None:
        assert abs(r["mean_tracking_error"] - worst["error_mean"]) < 1e-12


@pytest.mark.slow          # several seconds; CI runs the slow checks too
def test_unreachable_scheduler_is_a_clear_error(tmp_path, gait_file, capsys):
    pytest.importorskip("distributed")
    study = write_study(tmp_path / "study.toml")
    rc = main(["robustness", "ctc", "--gait", str(gait_file), "--study", str(study),
               "--out", str(tmp_path / "R"), "--scheduler", "tcp://127.0.0.1:9", "-q"])
    err = capsys.readouterr().err
    assert rc == 2 and "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in err
    assert "Traceback" not in err and not (tmp_path / "R").exists()


def test_bad_study_file_and_overrides_exit_2(tmp_path, gait_file, capsys):
    study = write_study(tmp_path / "study.toml")
    rc = main(["robustness", "ctc", "--gait", str(gait_file), "--study", str(study),
               "--set", "robustness.samples=-3", "--out", str(tmp_path / "R"), "-q"])
    err = capsys.readouterr().err
    assert rc == 2 and "--set robustness.samples=-3 (on " in err
    assert "study.toml): key 'robustness.samples'" in err
    rc = main(["robustness", "ctc", "ctc", "--gait", str(gait_file), "--study", str(study),
               "--out", str(tmp_path / "R"), "--workers", "1", "-q"])
    assert rc == 2 and "named 'ctc'" in capsys.readouterr().err
    assert not (tmp_path / "R").exists()


@pytest.mark.slow
def test_ctrl_c_cancels_a_dask_study_and_leaves_no_folder(tmp_path, gait_file):
    """Ctrl-C while two workers walk (SIGINT to the whole process group, as a terminal
    sends it): exit 130, no traceback from any process, no result folder, no partial one."""
    pytest.importorskip("distributed")
    import os
    import signal
    import subprocess
    import sys
    import time
    study = write_study(tmp_path / "study.toml")
    out = tmp_path / "R"
    env = {**os.environ, "MPLBACKEND": "Agg"}
    log = tmp_path / "stderr.txt"
    with open(log, "w") as fh:
        proc = subprocess.Popen(
            [sys.executable, "-m", "gaitopt", "robustness", "ctc", "--gait", str(gait_file),
             "--study", str(study), "--set", "robustness.samples=100000", "--allow-large",
             "--set", "robustness.steps=10", "--workers", "2", "--out", str(out)],
            env=env, stdout=subprocess.DEVNULL, stderr=fh, text=True,
            start_new_session=True)
    deadline = time.time() + 90
    while "walking [" not in log.read_text():      # the workers are walking
        assert time.time() < deadline and proc.poll() is None, log.read_text()
        time.sleep(0.1)
    t_walk = time.time()
    deadline = time.time() + 60
    while proc.poll() is None and time.time() < deadline:
        os.killpg(proc.pid, signal.SIGINT)     # repeated only if CasADi's C swallowed it
        try:
            proc.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            pass
    proc.wait(timeout=60)
    err = log.read_text()
    elapsed = time.time() - t_walk
    assert elapsed < 30, (elapsed, err[-2000:])     # cancelled, not walked to the end
    assert proc.returncode in (130, -signal.SIGINT), err
    assert "Traceback" not in err, err[-4000:]
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith((".partial", ".old"))] == []


def test_the_upstream_sync_cancel_traceback_is_dropped_and_nothing_else():
    """distributed's sync() cancels a call it had not started with a NameError when a
    Ctrl-C lands in the wrong instant (tornado logs it with a traceback); the filter drops
    exactly that record: the same NameError from elsewhere, other errors and plain records
    pass."""
    import logging
    import sys
    from gaitopt.analysis.study_runner import _SyncCancelBugFilter

    def raised(filename: str):
        src = ("def outer():\n    future: int\n    def cancel():\n        return future\n"
               "    return cancel\n")
        ns: dict = {}
        exec(compile(src, filename, "exec"), ns)
        try:
            ns["outer"]()()
        except NameError:
            return sys.exc_info()

    def record(exc_info):
        return logging.LogRecord("tornado.application", logging.ERROR, "x", 1,
                                 "Exception in callback", (), exc_info)
    f = _SyncCancelBugFilter()
    assert not f.filter(record(raised("/site-packages/distributed/utils.py")))
    assert f.filter(record(raised("/site-packages/gaitopt/analysis/x.py")))
    try:
        raise ValueError("'future'")
    except ValueError:
        assert f.filter(record(sys.exc_info()))
    assert f.filter(record(None))
