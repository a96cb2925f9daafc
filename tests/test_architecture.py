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


def test_the_python_api_comes_from_the_top_level():
    import gaitopt
    from gaitopt import (ClosedLoop, design_gait, load_controller, load_problem, load_robot,
                         solve_problem)
    from gaitopt.app.spec import load_problem as spec_load
    from gaitopt.control.closed_loop import ClosedLoop as loop
    from gaitopt.design.start_energy import design_gait as design
    from gaitopt.nlp.solve import solve_problem as solve
    assert (load_problem, ClosedLoop, design_gait, solve_problem) == (spec_load, loop, design,
                                                                      solve)
    assert callable(load_controller) and callable(load_robot)
    assert set(gaitopt.__all__) <= set(dir(gaitopt))
    with pytest.raises(AttributeError):
        gaitopt.no_such_name


def _module_graph() -> dict[str, set[str]]:
    """Every gaitopt module and the gaitopt modules it imports (at the top or inside
    functions; ``from package import module`` counts as the module)."""
    mods = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        mods[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    graph = {}
    for name, path in mods.items():
        edges = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                for a in node.names:
                    full = f"{node.module}.{a.name}"
                    edges.add(full if full in mods else node.module)
            elif isinstance(node, ast.Import):
                edges.update(a.name for a in node.names)
        graph[name] = {e for e in edges if e in mods and e != name}
    return graph


def test_no_module_imports_itself_through_others():
    """No import cycle anywhere, inside a subpackage included (depth-first search for a
    back edge)."""
    graph, state, cycles = _module_graph(), {}, []

    def visit(node, trail):
        state[node] = "open"
        for nxt in sorted(graph[node]):
            if state.get(nxt) == "open":
                cycles.append(" -> ".join(trail[trail.index(nxt):] + [nxt]))
            elif nxt not in state:
                visit(nxt, trail + [nxt])
        state[node] = "done"
    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    assert not cycles, "import cycles:\n" + "\n".join(cycles)


def test_no_module_reads_another_modules_private_names():
    """``obj._name`` only on ``self``/``cls``, and no ``from gaitopt.x import _name``: a
    module's private names are its own."""
    bad = []
    for path in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("gaitopt"):
                bad += [f"{path.relative_to(PACKAGE)}:{node.lineno} imports {a.name}"
                        for a in node.names if a.name.startswith("_")
                        and not a.name.startswith("__")]
            elif (isinstance(node, ast.Attribute) and node.attr.startswith("_")
                  and not node.attr.startswith("__")
                  and not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"))):
                bad.append(f"{path.relative_to(PACKAGE)}:{node.lineno} reads "
                           f"{ast.unparse(node)}")
    assert not bad, "private names read across modules:\n" + "\n".join(bad)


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
