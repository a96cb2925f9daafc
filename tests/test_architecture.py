"""The house: imports flow one way between subpackages, the old paths still import, and
``gaitopt reproduce --only`` runs one section alone."""
import ast
import json
from pathlib import Path

import pytest

from gaitopt import SpecError
from gaitopt.app.cli import main

PACKAGE = Path(__file__).resolve().parent.parent / "gaitopt"
#: A subpackage may import those on a lower floor (and itself); nlp and control share one.
FLOORS = {"core": 0, "model": 1, "design": 2, "hzd": 2, "nlp": 3, "control": 3, "analysis": 4, "app": 5}


def _gaitopt_imports(path: Path):
    """Every gaitopt module a file imports, at the top or inside functions."""
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module.startswith("gaitopt"):
                yield node.module
        elif isinstance(node, ast.ImportFrom) and node.level > 0:
            yield "relative"
        elif isinstance(node, ast.Import):
            yield from (a.name for a in node.names if a.name.startswith("gaitopt"))


def test_imports_only_go_down_the_house():
    bad = []
    for sub, floor in FLOORS.items():
        for path in (PACKAGE / sub).rglob("*.py"):
            for mod in _gaitopt_imports(path):
                parts = mod.split(".")
                target = parts[1] if len(parts) > 1 else None
                if mod == "relative" or target not in FLOORS:
                    bad.append(f"{path.relative_to(PACKAGE)} imports {mod}")
                elif target != sub and FLOORS[target] >= floor:
                    bad.append(f"{path.relative_to(PACKAGE)} imports {mod}")
    assert not bad, "imports that do not go down the house:\n" + "\n".join(bad)


def test_old_and_new_import_paths_name_the_same_objects():
    from gaitopt.app.spec import load_problem
    from gaitopt.control import ClosedLoop
    from gaitopt.nlp import solve_problem
    from gaitopt.optimize import solve_problem as old_solve
    from gaitopt.simulate import ClosedLoop as old_loop
    from gaitopt.spec import load_problem as old_load
    assert (old_load, old_solve, old_loop) == (load_problem, solve_problem, ClosedLoop)


def test_reproduce_only_rejects_an_unknown_section_before_work(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["reproduce", "--only", "design,nonsense", "--out", str(out)]) == 2
    assert "nonsense" in capsys.readouterr().err
    assert not out.exists()
    from gaitopt.app.reproduce import select_stages
    with pytest.raises(SpecError):
        select_stages([""])
    assert select_stages(["walk", "design"]) == ["design", "walk"]     # report order


@pytest.mark.slow          # 9 s: four designs with each policy; CI runs the slow tests
def test_reproduce_only_design_runs_that_section_alone(tmp_path):
    out = tmp_path / "r"
    assert main(["reproduce", "--only", "design", "--quick", "--quiet", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["sections"] == ["design"]
    assert [r["problem"] for r in summary["design"]["rows"]] == [
        "thesis-case1", "thesis-case2", "thesis-case3", "thesis-case4"]
    assert "sweep" not in summary and "control_thesis_reference" not in summary
    assert (out / "design" / "energy_comparison.png").stat().st_size > 0
    assert not (out / "sweep").exists()
