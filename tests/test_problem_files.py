"""Every shipped problem file validates; bad files give one-line errors through the CLI.

The CLI contract for user mistakes: exit code 2, one line on stderr naming the file and
the key, no traceback, nothing written to the output folder.
"""
import subprocess
import sys
from pathlib import Path

import pytest

from gaitopt import SpecError
from gaitopt.app.cli import main
from gaitopt.app.spec import load_problem

ROOT = Path(__file__).resolve().parent.parent
PROBLEMS = sorted((ROOT / "problems").glob("*.toml"))
BAD = sorted((Path(__file__).parent / "bad_problems").glob("*.toml"))


@pytest.mark.parametrize("path", PROBLEMS, ids=lambda p: p.name)
def test_shipped_problem_files_validate(path):
    import tomllib
    if tomllib.loads(path.read_text())["problem"].get("kind") == "passive":
        from gaitopt.app.passive import load_passive_problem
        prob = load_passive_problem(path)
        n = prob.robot.n - 2 if prob.robot.knee_lock else prob.robot.n   # knee locks: legs straight
        assert prob.name and len(prob.guess) == 2 * n
        with pytest.raises(SpecError, match="limit-cycle"):
            load_problem(path)
        return
    if tomllib.loads(path.read_text())["problem"].get("kind") == "chain_gait":
        from gaitopt.app.chain_gait import load_chain_gait_problem
        prob = load_chain_gait_problem(path)
        assert prob.name and prob.nlp.intervals >= 4
        with pytest.raises(SpecError, match="chain-gait"):
            load_problem(path)
        return
    if tomllib.loads(path.read_text())["problem"].get("kind") == "cycle":
        from gaitopt.app.cycle import load_cycle
        spec = load_cycle(path)
        assert spec.name and len(spec.domains) >= 2
        with pytest.raises(SpecError, match="gaitopt optimize"):
            load_problem(path)
        return
    spec = load_problem(path)
    assert spec.name and spec.kind


@pytest.mark.parametrize("path", BAD, ids=lambda p: p.stem)
def test_bad_problem_file_is_a_one_line_error(path, tmp_path, capsys):
    out = tmp_path / "out"
    rc = main(["design", str(path), "--out", str(out), "-q"])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1, err
    assert str(path) in err
    assert "Traceback" not in err
    assert not out.exists()


@pytest.mark.parametrize("name,key", [("missing_speed", "design.speed"),
                                      ("wrong_type_speed", "design.speed"),
                                      ("unknown_policy", "injection.policy"),
                                      ("negative_speed", "design.speed"),
                                      ("negative_mass", "params.m"),
                                      ("unknown_key", "design.spead")])
def test_errors_name_the_key(name, key):
    with pytest.raises(SpecError) as err:
        load_problem(Path(__file__).parent / "bad_problems" / f"{name}.toml")
    assert err.value.key == key
    assert key in str(err.value)


def test_missing_file_is_exit_2(tmp_path, capsys):
    rc = main(["design", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")])
    assert rc == 2 and "no such problem file" in capsys.readouterr().err


def test_set_override_is_validated(tmp_path, capsys):
    case1 = ROOT / "problems" / "thesis-case1.toml"
    rc = main(["design", str(case1), "--out", str(tmp_path / "o"),
               "--set", "design.speed=-2"])
    assert rc == 2 and "design.speed" in capsys.readouterr().err
    spec = load_problem(case1, ["design.speed=0.9", "injection.start_energy=auto"])
    assert spec.design.speed == 0.9 and spec.start_search is not None


def test_cli_without_traceback_as_a_process(tmp_path):
    bad = Path(__file__).parent / "bad_problems" / "negative_mass.toml"
    r = subprocess.run([sys.executable, "-m", "gaitopt", "design", str(bad), "--out",
                        str(tmp_path / "o")], capture_output=True, text=True)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and "params.m" in r.stderr
