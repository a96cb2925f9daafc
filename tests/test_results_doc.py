"""Numbers in prose come from the run that made them (issue #33): the README's headline and
docs/results.md against fresh runs of the commands that produce them, and the writer of
docs/results.md on a summary it must render faithfully.

A fresh ``gaitopt design thesis-case4`` (the start-energy search, about 2 s) and ``gaitopt
optimize walk-0.4m`` (about 1 s with the compile cache warm) are run once for the module.
"""
from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from gaitopt.app.cli import main
from gaitopt.app.results_doc import HEADLINE_END, HEADLINE_START, headline, render

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    """The summaries of a fresh design of thesis-case4 and a fresh solve of walk-0.4m."""
    base = tmp_path_factory.mktemp("fresh")
    assert main(["design", "thesis-case4", "--out", str(base / "d"), "--quiet"]) == 0
    assert main(["optimize", "walk-0.4m", "--out", str(base / "w"), "--quiet"]) == 0
    return tuple(json.loads((base / k / "summary.json").read_text()) for k in ("d", "w"))


def test_the_readme_headline_is_what_a_fresh_run_gives(fresh):
    text = (ROOT / "README.md").read_text()
    assert HEADLINE_START in text and HEADLINE_END in text
    block = text.split(HEADLINE_START)[1].split(HEADLINE_END)[0].strip().splitlines()
    assert block == headline(*fresh)


def _row(doc: str, first_cell: str) -> list[str]:
    line = next(ln for ln in doc.splitlines() if ln.startswith(f"| {first_cell} |"))
    return [c.strip() for c in line.strip("|").split(" | ")]


def test_docs_results_agrees_with_a_fresh_run(fresh):
    """docs/results.md was written by the command (not by hand) and its case-4 design and
    walk-0.4m rows are what the fresh runs give, at the digits it shows."""
    doc = (ROOT / "docs" / "results.md").read_text()
    assert doc.startswith("# Results") and "Written by `gaitopt results-doc" in doc
    design, walk = fresh
    row = _row(doc, "thesis-case4")
    assert row[3] == f"{design['step_period']:.3f}" and row[6] == f"{design['energy_input']:.2f}"
    assert row[7] == str(design["injection_count"])
    row = _row(doc, "walk-0.4m")
    assert row[1] == walk["status"] and row[2] == f"{walk['step_period']:.3f}"
    assert row[6] == f"{walk['objective']:.4g}"


def test_the_writer_renders_what_the_summary_says():
    summary = {"quick": True, "wall_time_s": 12.0,
               "design": {"rows": [{"problem": "p1", "speed": 1.0, "status": "heel_strike",
                                    "step_period": 0.4567, "energy_input_start": 1.0,
                                    "energy_input_mid_step": 2.0, "energy_input": 3.0,
                                    "injection_count": 7, "repeatability_error": 0.0123}]},
               "stability": {"ctc_200": {"status": "no fixed point",
                                         "reason": "stance foot slipped (|F_t| / F_n = 2)"}}}
    doc = render(summary, {"rows": [{"benchmark": "b", "value": 2.0, "unit": "s",
                                     "reference": 6.0, "reference_name": "r", "ratio": 3.0}],
                           "machine": {"cores": 2, "date": "2026-12-18"}})
    assert "(--quick, 12 s)" in doc
    assert _row(doc, "p1")[3] == "0.457" and _row(doc, "p1")[8] == "0.012"
    assert r"\|F_t\| / F_n = 2" in doc                 # a | inside a cell is escaped
    assert _row(doc, "b") == ["b", "2 s", "6 s (r)", "3.0x"] and "on 2 cores (2026-12-18)" in doc
    for absent in ("Hybrid zero dynamics", "Passive limit cycles", "fair comparison"):
        assert absent not in doc                        # sections that did not run
    assert not re.search(r"\bnan\b", doc)


def test_results_doc_refuses_a_folder_that_is_not_a_report(tmp_path, capsys):
    out = tmp_path / "r.md"
    assert main(["results-doc", str(tmp_path), "--out", str(out)]) == 2
    assert "not a complete gaitopt reproduce folder" in capsys.readouterr().err
    assert not out.exists()
