"""`gaitopt design` and `gaitopt energy` end to end on the thesis problem files."""
import json
from pathlib import Path

import numpy as np
import pytest

from gaitopt.app.cli import main

ROOT = Path(__file__).resolve().parent.parent


def test_design_writes_gait_summary_and_figures(tmp_path):
    out = tmp_path / "case4"
    assert main(["design", str(ROOT / "problems/thesis-case4.toml"), "--out", str(out), "-q"]) == 0
    s = json.loads((out / "summary.json").read_text())
    for key in ("step_period", "q_start", "q_end", "q_end_relabelled", "repeatability_error",
                "swing_knee_min", "foot_clearance_max", "energy_start", "energy_end",
                "injections", "constraint_residual_max", "wall_time_s", "status"):
        assert key in s
    assert s["status"] == "heel_strike"
    with np.load(out / "gait.npz") as z:
        n = z["t"].shape[0]
        assert z["q"].shape == (n, 5) and z["dq"].shape == (n, 5) and z["ddq"].shape == (n, 5)
        assert z["V"].shape == (n,)
        assert len(z["inj_t"]) == len(s["injections"])
    for fig in ("angles.png", "velocities.png", "energy.png", "stick.png"):
        assert (out / fig).stat().st_size > 5000
    assert not list(out.glob(".*tmp"))


@pytest.mark.slow          # 3 s: four designs; CI runs the slow checks too
def test_energy_comparison_table(tmp_path):
    out = tmp_path / "energy"
    files = [str(ROOT / f"problems/thesis-case{k}.toml") for k in (1, 4)]
    assert main(["energy", *files, "--out", str(out), "-q"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert [r["speed"] for r in s["rows"]] == [0.5596, 1.4502]
    assert s["energy_input_grows_with_speed"] is True
    assert (out / "energy_comparison.png").exists() and (out / "energy_table.csv").exists()
