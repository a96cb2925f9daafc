"""Nothing breaks the newer commands either (issue #35): limit-cycle, chain-gait, robustness,
stairs and examples.  Every user mistake: exit 2, one line naming the source and the key,
no traceback, nothing written, found before any work; the schema keys of the passive and
chain-gait problem kinds (read from the code's own "unknown key" messages) each have a bad
value in the corpus."""
from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from gaitopt.app.cli import main
from test_bad_input_corpus import _check     # exit 2, one line, names, nothing written

ROOT = Path(__file__).resolve().parent.parent
P = ROOT / "problems"


#: (command, problem, --set, what the error must name): a bad value of every key.
PASSIVE = [
    ("passive.period=1e6", "passive.period"), ("passive.period=-1", "passive.period"),
    ("passive.guess=[1, 2]", "passive.guess"), ("passive.time_unit=3", "passive.time_unit"),
    ("passive.other=5", "passive.other"),
    ("passive.other=[{guess = [0, 0, 0, 0]}]", "passive.other[0].period"),
    ("passive.foot_mass_limit=[2e-6, 2e-6]", "passive.foot_mass_limit"),
    ("passive.foot_mass_limit=[-1e-6, 1e-6]", "passive.foot_mass_limit"),
    ("terrain.slope=0.9", "terrain.slope"), ("terrain.step_height=0.1", "terrain.step_height"),
    ("robot.file=\"nowhere.toml\"", "robot.file"), ("problem.kind=\"design\"", "problem.kind"),
    ("problem.name=3", "problem.name"), ("problem.description=3", "problem.description"),
]
CHAIN = [
    ("nlp.actuated=[false, false]", "nlp.actuated"), ("nlp.actuated=[true]", "nlp.actuated"),
    ("nlp.continuation=abc", "nlp.continuation"), ("nlp.continuation=[0.5]", "nlp.continuation"),
    ("nlp.ground=\"false\"", "nlp.ground"), ("nlp.intervals=2", "nlp.intervals"),
    ("nlp.step_length=-1", "nlp.step_length"), ("nlp.speed=0.01", "nlp.speed"),
    ("nlp.period_min=0", "nlp.period_min"), ("nlp.period_max=0.1", "nlp.period_max"),
    ("nlp.clearance=-1", "nlp.clearance"), ("nlp.torque_max=0", "nlp.torque_max"),
    ("terrain.slope=0.4", "terrain.slope"), ("terrain.step_height=0.5", "terrain.step_height"),
    ("robot.file=3", "robot.file"), ("problem.kind=\"passive\"", "problem.kind"),
    ("problem.name=[1]", "problem.name"), ("problem.description=1", "problem.description"),
    ("nlp.scheme=\"euler\"", "nlp.scheme"), ("nlp.hzd=1", "nlp.hzd"),
    ("nlp.bezier_degree=1", "nlp.bezier_degree"),
]


D, N, S = ("design", "thesis-case4"), ("optimize", "walk-0.4m"), ("sweep", "sweep-speeds")
#: The problem keys the older corpus (tests/test_bad_input_corpus.py) leaves out.
MORE_SETS = [
    (D, "design.beta=\"x\"", "design.beta"), (D, "design.knee_bias=true", "design.knee_bias"),
    (D, "design.lambda=nan", "design.lambda"),
    (D, "injection.lookahead_count=1", "injection.lookahead_count"),
    (D, "injection.lookahead_max_energy=0", "injection.lookahead_max_energy"),
    (D, "injection.lookahead_max_shots=0", "injection.lookahead_max_shots"),
    (D, "integrator.event_tol=0", "integrator.event_tol"),
    (D, "integrator.impasse_tol=-1", "integrator.impasse_tol"),
    (D, "integrator.max_energy_input=-1", "integrator.max_energy_input"),
    (D, "integrator.min_hip_height=-1", "integrator.min_hip_height"),
    (D, "params.I=[1, 2]", "params.I"), (D, "params.l=[0, 1, 1, 1, 1]", "params.l"),
    (N, "nlp.bezier_degree=1", "nlp.bezier_degree"), (N, "nlp.erect_torso=\"yes\"", "nlp.erect_torso"),
    (N, "nlp.ground_constraints=\"maybe\"", "nlp.ground_constraints"),
    (N, "nlp.impact_constraints=3", "nlp.impact_constraints"),
    (N, "nlp.initial_guess.allow_other_params=1", "nlp.initial_guess.allow_other_params"),
    (N, "nlp.initial_guess.file=3", "nlp.initial_guess.file"),
    (N, "nlp.initial_guess.problem=3", "nlp.initial_guess.problem"),
    (N, "nlp.ipopt.acceptable_constr_viol_tol=0", "nlp.ipopt.acceptable_constr_viol_tol"),
    (N, "nlp.ipopt.acceptable_tol=-1", "nlp.ipopt.acceptable_tol"),
    (N, "nlp.ipopt.constr_viol_tol=0", "nlp.ipopt.constr_viol_tol"),
    (N, "nlp.ipopt.jacobian_regularization=-1", "nlp.ipopt.jacobian_regularization"),
    (N, "nlp.knee_bias=\"x\"", "nlp.knee_bias"), (N, "nlp.knee_min=\"x\"", "nlp.knee_min"),
    (N, "nlp.objective.cost_of_transport=-1", "nlp.objective.cost_of_transport"),
    (N, "nlp.objective.energy_rate_squared=-1", "nlp.objective.energy_rate_squared"),
    (N, "nlp.objective.positive_energy=-1", "nlp.objective.positive_energy"),
    (N, "nlp.objective.positive_work=\"x\"", "nlp.objective.positive_work"),
    (N, "nlp.regularize_first=2", "nlp.regularize_first"),
    (N, "nlp.start_from_rest=2", "nlp.start_from_rest"), (S, "sweep.stop=\"x\"", "sweep.stop"),
    (D, "problem.description=3", "problem.description"), (D, "problem.name=3", "problem.name"),
    (D, "terrain.slope=0.5", "terrain.slope"), (D, "terrain.step_height=1", "terrain.step_height"),
    (N, "terrain.slope=-0.5", "terrain.slope"), (N, "terrain.step_height=-1", "terrain.step_height"),
]
#: A bad value of every key of a study file (robustness --set).
STUDY_SETS = [
    ("robustness.batch=0", "robustness.batch"), ("robustness.description=3", "robustness.description"),
    ("robustness.design_case=\"x\"", "robustness.design_case"),
    ("robustness.e_m.dist=\"cauchy\"", "robustness.e_m.dist"),
    ("robustness.e_I.high=\"x\"", "robustness.e_I.high"), ("robustness.e_l.low=-2", "robustness.e_l.low"),
    ("robustness.e_d={dist = \"normal\", mean = \"x\", std = 0.1}", "robustness.e_d.mean"),
    ("robustness.e_m={dist = \"lognormal\", mu = \"x\", sigma = 0.1}", "robustness.e_m.mu"),
    ("robustness.e_m={dist = \"lognormal\", sigma = -1}", "robustness.e_m.sigma"),
    ("robustness.e_m={dist = \"normal\", mean = 0, std = -1}", "robustness.e_m.std"),
    ("robustness.e_m={dist = \"fixed\", value = -1}", "robustness.e_m.value"),
    ("robustness.model_errors=\"each\"", "robustness.model_errors"),
    ("robustness.noise.dq_std=-1", "robustness.noise.dq_std"),
    ("robustness.noise.q_std=2", "robustness.noise.q_std"),
    ("robustness.push.magnitude.dist=3", "robustness.push.magnitude.dist"),
    ("robustness.push.magnitude={dist = \"uniform\", low = 1, high = \"x\"}",
     "robustness.push.magnitude.high"),
    ("robustness.push.probability=2", "robustness.push.probability"),
    ("robustness.push.step=0", "robustness.push.step"), ("robustness.samples=0", "robustness.samples"),
    ("robustness.seed=-1", "robustness.seed"), ("robustness.steps=0", "robustness.steps"),
    ("robustness.tuning.ctc_lambda=[]", "robustness.tuning.ctc_lambda"),
    ("robustness.tuning.smc_eta=[-1]", "robustness.tuning.smc_eta"),
    ("robustness.tuning.smc_lambda=\"x\"", "robustness.tuning.smc_lambda"),
    ("robustness.tuning.training_samples=0", "robustness.tuning.training_samples"),
    ("robustness.tuning.training_seed=-1", "robustness.tuning.training_seed"),
    ("robustness.worst=-1", "robustness.worst"),
]
SMC = "[controller]\nkind = \"smc\"\nlambda = 15\n"
CTC = "[controller]\nkind = \"ctc\"\nlambda = 80\n"
#: Controller-file keys the older corpus leaves out: (file text, key).
CONTROLLER_FILES = [
    (SMC + "alpha_from_sampling = \"yes\"", "controller.alpha_from_sampling"),
    (SMC + "description = 3", "controller.description"), (SMC + "epsilon = -1", "controller.epsilon"),
    (SMC + "eta_floor = -1", "controller.eta_floor"), (SMC + "eta_tube_dq = -1", "controller.eta_tube_dq"),
    (CTC + "kd = -1", "controller.kd"), (CTC + "kp = \"x\"", "controller.kp"),
    (SMC + "name = 3", "controller.name"),
    (SMC + "[uncertainty]\ne_I = -2", "uncertainty.e_I"), (SMC + "[uncertainty]\ne_d = \"x\"", "uncertainty.e_d"),
    (SMC + "[uncertainty]\ne_l = nan", "uncertainty.e_l"),
    (SMC + "[sample]\ne_I = [-2, 0, 0, 0, 0]", "sample.e_I"), (SMC + "[sample]\ne_d = [0, 0]", "sample.e_d"),
    (SMC + "[sample]\ne_l = \"x\"", "sample.e_l"), (SMC + "[sample]\ne_m = [0, 0, 0, 0, -1]", "sample.e_m"),
    (SMC + "[sample]\nindex = -2", "sample.index"), (SMC + "[sample]\nnoise_dq_std = -1", "sample.noise_dq_std"),
    (SMC + "[sample]\nnoise_q_std = \"x\"", "sample.noise_q_std"),
    (SMC + "[sample]\nnoise_seed = -1", "sample.noise_seed"),
    (SMC + "[sample]\npush_step = 1\npush_impulse = \"x\"", "sample.push_impulse"),
    (SMC + "[sample]\npush_step = 0\npush_impulse = 1", "sample.push_step"),
    (SMC + "[sample]\npush_time = -1\npush_impulse = 1", "sample.push_time"),
]
STUDY_BASE = ["robustness", "ctc", "--gait", "walk-control", "--study", "study-thesis"]


@pytest.mark.parametrize("base,setting,key", MORE_SETS, ids=[k for _, _, k in MORE_SETS])
def test_more_problem_keys_refuse_a_bad_value(base, setting, key, tmp_path, capsys):
    _check([*base, "--set", setting, "--out", str(tmp_path / "o")], tmp_path / "o", capsys,
           key, "--set")


@pytest.mark.parametrize("setting,key", STUDY_SETS, ids=[k for _, k in STUDY_SETS])
def test_study_keys_refuse_a_bad_value(setting, key, tmp_path, capsys):
    _check([*STUDY_BASE, "--set", setting, "--out", str(tmp_path / "o")], tmp_path / "o",
           capsys, key, "study-thesis.toml")


@pytest.mark.parametrize("text,key", CONTROLLER_FILES, ids=[k for _, k in CONTROLLER_FILES])
def test_controller_keys_refuse_a_bad_value(text, key, tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(text + "\n")
    _check(["simulate", str(path), "--gait", "walk-control", "--out", str(tmp_path / "o")],
           tmp_path / "o", capsys, key, path)


@pytest.mark.parametrize("setting,key", PASSIVE)
def test_limit_cycle_refuses_a_bad_value(setting, key, tmp_path, capsys):
    _check(["limit-cycle", str(P / ("simplest-walker.toml" if "foot_mass" in setting
                                    else "compass-gait.toml")),
            "--set", setting, "--out", str(tmp_path / "o")], tmp_path / "o", capsys, key,
           "--set")


@pytest.mark.parametrize("setting,key", CHAIN)
def test_chain_gait_refuses_a_bad_value(setting, key, tmp_path, capsys):
    _check(["chain-gait", str(P / "compass-gait-powered.toml"), "--set", setting, "--out",
            str(tmp_path / "o")], tmp_path / "o", capsys, key)


def test_an_hzd_chain_gait_needs_its_motors_at_the_joints_only(tmp_path, capsys):
    _check(["optimize", str(P / "compass-gait-powered.toml"), "--set", "nlp.hzd=true",
            "--set", "nlp.actuated=[true, true]", "--out", str(tmp_path / "o")],
           tmp_path / "o", capsys, "nlp.actuated")


NOWHERE = "/proc/gaitopt-never/x"          # an --out that is refused: nothing ever runs


def _allowed(argv, capsys) -> list[str] | None:
    """The keys the table an unknown key was put in allows, from the command's error, or
    None when the error is not an unknown key (the key is a leaf)."""
    main([*argv, "--out", NOWHERE])
    listed = re.search(r"unknown key; expected one of ([\w, ]+)", capsys.readouterr().err)
    return None if listed is None else [k.strip() for k in listed.group(1).split(",")]


def _problem_keys(base, table, capsys, depth=0) -> set[str]:
    """Every leaf key under ``table`` of the problem file ``base`` reads (sub-tables
    followed), from the code's own unknown-key messages."""
    keys = _allowed([*base, "--set", f"{table}.zz_unknown=1"], capsys)
    out = set()
    for k in keys or []:
        sub = _problem_keys(base, f"{table}.{k}", capsys, depth + 1) if depth < 3 else set()
        out |= sub or {f"{table}.{k}"}
    return out


def _normalised(key: str) -> str:
    """A distribution's fields are one schema wherever it sits (e_m, e_I, ..., a push)."""
    return re.sub(r"^robustness\.(e_m|e_I|e_l|e_d|push\.magnitude)\.", "distribution.", key)


@pytest.mark.slow          # ~15 s: one refused command per key of every schema
def test_the_corpus_has_a_bad_value_of_every_schema_key(tmp_path, capsys):
    import test_bad_input_corpus as old
    schema = set()
    for base, tables in [(D, ("problem", "params", "design", "initial", "injection",
                              "integrator", "terrain")), (N, ("nlp", "terrain")), (S, ("sweep",)),
                         (("limit-cycle", "compass-gait"), ("passive", "terrain", "problem",
                                                            "robot")),
                         (("chain-gait", "compass-gait-powered"), ("nlp", "terrain", "problem",
                                                                   "robot")),
                         (STUDY_BASE, ("robustness",))]:
        for t in tables:
            found = _problem_keys(list(base), t, capsys)
            assert found, (base, t)
            schema |= {f"{base[0]}:{k}" for k in found}
    for table, head in (("controller", SMC), ("uncertainty", SMC + "[uncertainty]\n"),
                        ("sample", SMC + "[sample]\n")):
        path = tmp_path / f"{table}.toml"
        path.write_text(head + "zz_unknown = 1\n")
        keys = _allowed(["simulate", str(path), "--gait", "walk-control"], capsys)
        assert keys, table
        schema |= {f"controller:{table}.{k}" for k in keys}
    problem = ([(b[0], s.split("=", 1)[0]) for b, s, _ in MORE_SETS]
               + [("design", s.split("=", 1)[0]) for s, _ in old.DESIGN_SETS if isinstance(s, str)]
               + [("design", s[-1].split("=", 1)[0]) for s, _ in old.DESIGN_SETS
                  if isinstance(s, tuple)]
               + [("optimize", s.split("=", 1)[0]) for s, _ in old.NLP_SETS]
               + [("sweep", s.split("=", 1)[0]) for s, _ in old.SWEEP_SETS]
               + [("limit-cycle", s.split("=", 1)[0]) for s, _ in PASSIVE]
               + [("chain-gait", s.split("=", 1)[0]) for s, _ in CHAIN]
               + [("robustness", k) for _, k in STUDY_SETS]
               + [("controller", k) for _, k in CONTROLLER_FILES + old.CONTROLLERS])
    covered = {f"{c}:{_normalised(k)}" for c, k in problem}
    missing = {k for k in schema if f"{k.split(':')[0]}:{_normalised(k.split(':')[1])}"
               not in covered}
    assert not missing, f"schema keys without a bad-input case: {sorted(missing)}"


@pytest.mark.parametrize("command,problem,use", [
    ("limit-cycle", "walk-0.4m.toml", "gaitopt optimize"),
    ("limit-cycle", "thesis-case4.toml", "gaitopt design"),
    ("chain-gait", "compass-gait.toml", "gaitopt limit-cycle"),
    ("chain-gait", "walk-0.4m.toml", "gaitopt optimize")])
def test_a_file_of_another_kind_is_named_by_its_kind(command, problem, use, tmp_path, capsys):
    _check([command, str(P / problem), "--out", str(tmp_path / "o")], tmp_path / "o", capsys,
           "problem.kind", use)


@pytest.mark.parametrize("argv,key", [
    (["simulate", "ctc", "--gait", "walk-control", "--exclude", "nan"], "--exclude"),
    (["simulate", "ctc", "--gait", "walk-control", "--uncertainty", ""], "--uncertainty"),
    (["stability", "ctc", "--gait", "walk-control", "--steps", "-1"], "--steps"),
    (["robustness", "ctc", "--gait", "walk-control", "--study", "study-push", "--steps", "2"],
     "robustness.push.step"),
    (["robustness", "ctc", "--gait", "walk-control", "--study", "study-push", "--set",
      "robustness.push.step=11"], "robustness.push.step"),
    (["robustness", "ctc", "--gait", "walk-control", "--study", "study-thesis", "--set",
      "robustness.e_m={dist = \"normal\", mean = 0.0, std = 0.1, low = 5.0, high = 6.0}"],
     "robustness.e_m.low"),
    (["simulate", "hzd-io", "--gait", "{gait}"], "hzd-io.toml"),
    (["robustness", "hzd-io", "--gait", "hzd-rabbit", "--study", "study-thesis"],
     "hzd-io.toml"),
    (["optimize", "walk-0.4m", "--set", "nlp..intervals=10"], "nlp..intervals"),
])
def test_command_line_values_are_checked_before_work(argv, key, tmp_path, capsys,
                                                     monkeypatch, smooth24_gait):
    """Refused before the reference gait is even loaded (no solve, no walk), except the
    HZD controller's refusal, which needs to know whether the gait is an HZD gait (here a
    gait file that is not one)."""
    from gaitopt.app import workflows
    from gaitopt.app.io import write_gait
    if "{gait}" in argv:
        argv = [str(write_gait(tmp_path / "gait.npz", smooth24_gait)) if a == "{gait}" else a
                for a in argv]
    if "hzd-io" not in argv:
        def no_work(*a, **k):
            raise AssertionError("the reference gait was loaded before the refusal")
        monkeypatch.setattr(workflows, "load_reference_gait", no_work)
    _check(argv + ["--out", str(tmp_path / "o")], tmp_path / "o", capsys, key)


def test_a_push_past_the_walk_is_never_moved(tmp_path):
    """The sample's push keeps the step the study asks for (it was moved to the last step)."""
    from gaitopt.analysis.study_spec import draw_sample, load_study
    study = load_study(ROOT / "controllers" / "study-push.toml",
                       ["robustness.push.step=4", "robustness.steps=4"])
    assert draw_sample(study, 0, 1.0).push.step == 4


def test_a_gait_file_with_a_constant_fine_grid_is_refused(tmp_path, capsys, smooth24_gait):
    from gaitopt.core.gait_file import gait_arrays
    d = gait_arrays(smooth24_gait)
    assert "t_fine" in d and d["t_fine"][-1] > d["t_fine"][0]       # the file it came from
    d["t_fine"] = np.full_like(d["t_fine"], 0.5)
    bad = tmp_path / "bad.npz"
    np.savez(bad, **d)
    _check(["simulate", "ctc", "--gait", str(bad), "--out", str(tmp_path / "o")],
           tmp_path / "o", capsys, "t_fine", "bad.npz")


def test_a_stairs_gait_file_carries_its_stairs(tmp_path, smooth24_gait):
    """gait.npz records step_height, so a result folder walks the stairs it was made for;
    a bad value is refused naming the array."""
    from dataclasses import replace
    from gaitopt.app.io import write_gait
    from gaitopt.control.stairs import Stairs
    from gaitopt.core.gait_file import gait_arrays, read_gait
    from gaitopt.core.errors import SpecError
    stairs = replace(smooth24_gait, info={**smooth24_gait.info, "step_height": 0.05})
    write_gait(tmp_path / "gait.npz", stairs)
    g = read_gait(tmp_path / "gait.npz")
    assert g.info["step_height"] == 0.05 and Stairs.for_gait(g).height == 0.05
    assert "step_height" not in read_gait(_level(tmp_path, smooth24_gait)).info
    d = gait_arrays(stairs)
    d["step_height"] = np.array(2.0)
    np.savez(tmp_path / "bad.npz", **d)
    with pytest.raises(SpecError, match="step_height"):
        read_gait(tmp_path / "bad.npz")


def _level(tmp_path, gait) -> Path:
    from gaitopt.app.io import write_gait
    return write_gait(tmp_path / "level.npz", gait)


def test_a_problem_file_with_a_byte_order_mark_reads_as_without(tmp_path):
    from gaitopt.app.spec import load_problem
    text = (P / "thesis-case4.toml").read_bytes()
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + text)
    assert load_problem(bom).design == load_problem(P / "thesis-case4.toml").design


def test_an_output_folder_that_holds_other_files_is_refused_before_the_solve(tmp_path, capsys,
                                                                            monkeypatch):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    from gaitopt.app import workflows

    def no_solve(*a, **k):
        raise AssertionError("solved before the output folder was checked")
    monkeypatch.setattr(workflows, "run_optimize", no_solve)
    assert main(["optimize", "walk-0.4m", "--out", str(out)]) == 2
    assert "notes.txt" in capsys.readouterr().err
    assert (out / "notes.txt").read_text() == "keep me"


@pytest.mark.parametrize("where", ["", "file", "file/under"])
def test_examples_copy_refuses_a_bad_place_and_writes_nothing(where, tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    dest = "" if not where else str(tmp_path / where)
    assert main(["examples", "--copy", dest]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gaitopt: error:") and len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_examples_copy_is_all_or_nothing(tmp_path, monkeypatch, capsys):
    """A copy that fails half-way removes what it had moved into place."""
    from gaitopt.app import examples
    real, calls = os.replace, []

    def failing(src, dst):
        calls.append(dst)
        if len(calls) == 5:
            raise OSError(28, "No space left on device")
        return real(src, dst)
    monkeypatch.setattr(examples.os, "replace", failing)
    assert main(["examples", "--copy", str(tmp_path / "ex")]) == 2
    assert "nothing was copied" in capsys.readouterr().err
    left = [p for p in tmp_path.rglob("*") if p.is_file()]
    assert left == [] and len(calls) == 5


def test_ctrl_c_while_the_command_line_starts_is_an_interrupt_not_a_traceback(monkeypatch,
                                                                             capsys):
    """A Ctrl-C while gaitopt imports NumPy and CasADi (before main runs) ends as an
    interrupt, exit 130 (the interpreter's own start-up, before any gaitopt code, is
    Python's)."""
    import builtins
    import gaitopt.__main__ as entry
    real = builtins.__import__

    def interrupted(name, *args, **kwargs):
        if name == "gaitopt.app.cli":
            raise KeyboardInterrupt
        return real(name, *args, **kwargs)
    monkeypatch.delitem(sys.modules, "gaitopt.app.cli", raising=False)
    monkeypatch.setattr(builtins, "__import__", interrupted)
    assert entry.run() == 130
    assert capsys.readouterr().err.strip() == "gaitopt: interrupted"


@pytest.mark.skipif(sys.platform != "linux", reason="reads /proc")
def test_a_killed_runs_compiler_passes_are_stopped_by_the_next_build(tmp_path):
    """A process whose command line names a temporary library of a run that is gone is
    killed, and the temporary file removed; one of a live run is left alone."""
    from gaitopt.core.codegen import _clean_dead_temporaries
    dead = next(p for p in range(4_000_000, 4_100_000) if not Path(f"/proc/{p}").exists())
    live = os.getpid()
    procs = {}
    for pid in (dead, live):
        name = str(tmp_path / f".lib.so.{pid}.tmp")
        Path(name).write_bytes(b"")
        procs[pid] = subprocess.Popen(["bash", "-c", f'exec -a "{name}-" sleep 30'])
    time.sleep(0.3)
    try:
        _clean_dead_temporaries(tmp_path)
        procs[dead].wait(timeout=5)                          # killed
        assert procs[live].poll() is None                    # left alone
        assert not (tmp_path / f".lib.so.{dead}.tmp").exists()
        assert (tmp_path / f".lib.so.{live}.tmp").exists()
    finally:
        for p in procs.values():
            p.kill()


#: One user mistake per command (with those of tests/test_bad_input_corpus.py, every
#: command of the parser has at least one).
EVERY_COMMAND = [
    (["model", "--params", "no-such-robot"], "no-such-robot"),
    (["energy", "thesis-case4", "walk-0.4m"], "problem.kind"),
    (["sweep", "walk-0.4m"], "sweep"),
    (["optimize", "thesis-case4"], "problem.kind"),
    (["export", "ctc", "--out", ""], "empty output path"),
    (["bench", "--out", "{tmp}"], "is a folder"),
    (["results-doc", "{tmp}", "--out", "{tmp}/r.md"], "reproduce folder"),
    (["examples", "--copy", ""], "--copy"),
    (["limit-cycle", "compass-gait", "--set", "passive.period=0"], "passive.period"),
    (["chain-gait", "compass-gait-powered", "--set", "nlp.intervals=1"], "nlp.intervals"),
    (["robustness", "ctc", "--gait", "walk-control", "--study", "study-thesis", "--workers",
      "0"], "--workers"),
]


@pytest.mark.parametrize("argv,name", EVERY_COMMAND, ids=[a[0] for a, _ in EVERY_COMMAND])
def test_every_command_refuses_a_mistake_cleanly(argv, name, tmp_path, capsys):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    out = tmp_path / "o"
    if "--out" not in argv and argv[0] not in ("model", "examples"):
        argv = argv + ["--out", str(out)]
    _check(argv, out, capsys, name)


def test_every_command_has_a_case_in_the_corpus():
    import test_bad_input_corpus as old
    from gaitopt.app.cli import build_parser
    seen = {a[0] for a, _ in EVERY_COMMAND + old.COMMAND_LINES}
    seen |= {"design", "optimize", "sweep", "simulate", "limit-cycle", "chain-gait",
             "robustness"}                   # the --set and file corpora above and there
    assert set(build_parser().commands) - seen == set()


def test_an_empty_continuation_means_none():
    """``nlp.continuation = []`` (the report's level-ground variant of a slope file) is no
    continuation, not a mistake."""
    from gaitopt.app.chain_gait import load_chain_gait_problem
    prob = load_chain_gait_problem(P / "kneed-walker-slope.toml",
                                   ["terrain.slope=0.0", "nlp.continuation=[]"])
    assert prob.continuation == () and prob.slope == 0.0
