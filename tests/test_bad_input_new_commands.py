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
    ("nlp.step_length=-1", "nlp.step_length"), ("nlp.speed=0.5", "nlp.step_length"),
    ("nlp.period_min=0", "nlp.period_min"), ("nlp.period_max=0.1", "nlp.period_max"),
    ("nlp.clearance=-1", "nlp.clearance"), ("nlp.torque_max=0", "nlp.torque_max"),
    ("terrain.slope=0.4", "terrain.slope"), ("terrain.step_height=0.5", "terrain.step_height"),
    ("robot.file=3", "robot.file"), ("problem.kind=\"passive\"", "problem.kind"),
    ("problem.name=[1]", "problem.name"), ("problem.description=1", "problem.description"),
]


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


def _schema_keys(command: str, problem: str, table: str, capsys) -> set[str]:
    """The keys a table of a problem kind allows, from the command's own unknown-key
    error."""
    assert main([command, str(P / problem), "--set", f"{table}.zz_unknown=1", "--out",
                 "/nonexistent/never"]) == 2
    err = capsys.readouterr().err
    listed = re.search(r"expected one of ([\w, ]+)", err)
    assert listed, err
    return {f"{table}.{k.strip()}" for k in listed.group(1).split(",")}


@pytest.mark.parametrize("command,problem,corpus,tables", [
    ("limit-cycle", "compass-gait.toml", PASSIVE, ("passive", "terrain", "problem", "robot")),
    ("chain-gait", "compass-gait-powered.toml", CHAIN, ("nlp", "terrain", "problem", "robot"))])
def test_the_corpus_has_a_bad_value_of_every_schema_key(command, problem, corpus, tables,
                                                        capsys):
    keys = set().union(*(_schema_keys(command, problem, t, capsys) for t in tables))
    covered = {s.split("=", 1)[0] for s, _ in corpus}
    assert keys - covered == set(), f"keys without a bad-input case: {keys - covered}"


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
    (["simulate", "hzd-io", "--gait", "walk-control"], "hzd-io.toml"),
    (["robustness", "hzd-io", "--gait", "hzd-rabbit", "--study", "study-thesis"],
     "hzd-io.toml"),
    (["optimize", "walk-0.4m", "--set", "nlp..intervals=10"], "nlp..intervals"),
])
def test_command_line_values_are_checked_before_work(argv, key, tmp_path, capsys):
    t0 = time.perf_counter()
    _check(argv + ["--out", str(tmp_path / "o")], tmp_path / "o", capsys, key)
    assert time.perf_counter() - t0 < 5.0             # refused before any solve or walk


def test_a_push_past_the_walk_is_never_moved(tmp_path):
    """The sample's push keeps the step the study asks for (it was moved to the last step)."""
    from gaitopt.analysis.study_spec import draw_sample, load_study
    study = load_study(ROOT / "controllers" / "study-push.toml",
                       ["robustness.push.step=4", "robustness.steps=4"])
    assert draw_sample(study, 0, 1.0).push.step == 4


def test_a_gait_file_with_a_constant_fine_grid_is_refused(tmp_path, capsys):
    from gaitopt.app.io import read_gait
    src = tmp_path / "src"
    assert main(["optimize", "walk-0.4m", "--out", str(src), "-q"]) == 0
    d = dict(np.load(src / "gait.npz"))
    d["t_fine"] = np.full_like(d["t_fine"], 0.5)
    bad = tmp_path / "bad.npz"
    np.savez(bad, **d)
    _check(["simulate", "ctc", "--gait", str(bad), "--out", str(tmp_path / "o")],
           tmp_path / "o", capsys, "t_fine", "bad.npz")
    g = read_gait(src / "gait.npz")                     # the file it came from is fine
    assert g.info["t_fine"][-1] > g.info["t_fine"][0]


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


def test_an_output_folder_that_holds_other_files_is_refused_before_the_solve(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    t0 = time.perf_counter()
    assert main(["optimize", "walk-0.4m", "--out", str(out)]) == 2
    assert "notes.txt" in capsys.readouterr().err and time.perf_counter() - t0 < 2.0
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
