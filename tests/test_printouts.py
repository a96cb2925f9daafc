"""What the commands print: units on every dimensional number, no "-0.0000" that reads as a
violation (issue #33's units points that this session fixed)."""
from __future__ import annotations

import numpy as np
import pytest

from gaitopt.app.cli import main
from gaitopt.app.text import fixed, model_units


@pytest.mark.parametrize("value,digits,shown", [
    (-1e-9, 4, "0.0000"), (-4.9e-5, 4, "0.0000"), (1e-9, 4, "0.0000"),
    (-2e-4, 4, "-0.0002"), (0.12345, 3, "0.123"), (-1.5, 1, "-1.5")])
def test_fixed_never_prints_a_negative_zero(value, digits, shown):
    assert fixed(value, digits) == shown


def test_a_model_files_summary_has_units_unless_it_is_nondimensional(capsys):
    assert model_units(9.81) == (" kg", " m", " J") and model_units(1.0) == ("", "", "")
    assert main(["model", "--params", "compass-gait"]) == 0
    out = capsys.readouterr().out
    assert "total mass         : 20 kg (hip 10 kg" in out and "leg length         : 1 m" in out
    assert "upright energy     : 147.15 J" in out
    assert main(["model", "--params", "simplest-walker"]) == 0
    out = capsys.readouterr().out
    assert "nondimensional (g = 1)" in out and " kg" not in out


def test_a_study_without_dask_says_once_that_it_runs_serially(monkeypatch, capsys):
    import argparse
    from gaitopt.analysis import study_runner
    from gaitopt.app.analysis_commands import _note_serial
    monkeypatch.delenv(study_runner.SCHEDULER_ENV, raising=False)
    args = argparse.Namespace(workers=None, scheduler=None, quiet=False)
    monkeypatch.setattr(study_runner, "dask_available", lambda: False)
    _note_serial(args)
    err = capsys.readouterr().err
    assert err.count("runs serially") == 1 and "pip install 'gaitopt[dask]'" in err
    for quiet_case in (argparse.Namespace(workers=1, scheduler=None, quiet=False),
                       argparse.Namespace(workers=None, scheduler=None, quiet=True)):
        _note_serial(quiet_case)
        assert capsys.readouterr().err == ""
    monkeypatch.setattr(study_runner, "dask_available", lambda: True)
    _note_serial(args)
    assert capsys.readouterr().err == ""


def test_the_html_report_shows_code_spans_not_backticks():
    from gaitopt.app.report import Report
    r = Report("t")
    r.para("run `gaitopt reproduce` & see `results/` <here>")
    r.table(["`key`"], [["a `b` c"]])
    r.figure("x.png", "the `eta` sweep")
    h = r.html()
    assert "`" not in h.split("<body>", 1)[1]
    assert "alt='the eta sweep'" in h                      # no markup inside an attribute
    assert "<code>gaitopt reproduce</code> &amp; see <code>results/</code> &lt;here&gt;" in h
    assert "<th><code>key</code></th>" in h and "the <code>eta</code> sweep" in h
    assert "`gaitopt reproduce`" in r.markdown()            # Markdown keeps its own syntax
    odd = Report("t")
    odd.para("a lone ` stays")
    assert "a lone ` stays" in odd.html()


@pytest.mark.parametrize("argv,hint", [(["simulat", "ctc"], "did you mean 'simulate'"),
                                       (["-v", "stabilty"], "did you mean 'stability'"),
                                       (["xyz"], "the commands are limit-cycle")])
def test_a_mistyped_command_gets_did_you_mean(argv, hint, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert hint in err and "Traceback" not in err and err.count("\n") == 1


@pytest.mark.parametrize("argv,blamed", [
    (["optimize", "walk-0.4m", "--set", "nlp.intervals=abc"], "--set nlp.intervals=abc (on "),
    (["design", "thesis-case4", "--set", "design.speed=-1"], "--set design.speed=-1 (on "),
    (["design", "thesis-case4", "--set", "design.nosuch=1"], "--set design.nosuch=1 (on "),
    (["limit-cycle", "compass-gait", "--set", "passive.other=5"], "--set passive.other=5 (on "),
    (["robustness", "ctc", "--gait", "walk-control", "--study", "study-thesis", "--set",
      "robustness.samples=0"], "--set robustness.samples=0 (on "),
])
def test_a_bad_override_is_blamed_on_the_override_not_the_file(argv, blamed, tmp_path, capsys):
    out = tmp_path / "o"
    assert main(argv + ["--out", str(out), "-q"]) == 2
    err = capsys.readouterr().err
    assert blamed in err and "Traceback" not in err and not out.exists()


def test_a_bad_value_in_the_file_itself_still_names_the_file(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[problem]\nkind = "design"\n[params]\npreset = "thesis"\n'
                   '[design]\nspeed = -1.0\n')
    assert main(["design", str(bad), "--set", "design.knee_bias=0.1", "--out",
                 str(tmp_path / "o"), "-q"]) == 2
    err = capsys.readouterr().err
    assert f"{bad}: key 'design.speed'" in err and "--set" not in err


def test_examples_show_whole_first_sentences_and_call_studies_studies(capsys):
    from gaitopt.app.examples import first_sentence, listing
    assert first_sentence("# One (eqs. 3.1-3.4) thing, e.g. this.\n# Two.\nx = 1\n# Not.") == \
        "One (eqs. 3.1-3.4) thing, e.g. this."
    assert first_sentence("# No period at all\n# on two lines\n") == "No period at all on two lines"
    rows = {name: (kind, what) for kind, name, what in listing()}
    assert rows["study-thesis"][0] == "study" and rows["ctc"][0] == "controller"
    assert rows["walk-0.4m"][0] == "problem"
    assert all(what.endswith(".") or ":" in what for _, what in rows.values()), rows
    assert main(["examples"]) == 0
    assert "study       study-push" in capsys.readouterr().out


def test_every_commands_help_says_what_it_does_writes_and_an_example_that_parses(capsys):
    import shlex
    from gaitopt.app.cli import COMMAND_HELP, build_parser
    from gaitopt.app.examples import resolve
    parser = build_parser()
    assert set(COMMAND_HELP) == set(parser.commands)
    for name in parser.commands:
        with pytest.raises(SystemExit):
            main([name, "--help"])
        text = capsys.readouterr().out
        assert "Writes:" in text and f"Example: gaitopt {name}" in text, name
        assert text.split("\n\n")[1].strip().endswith("."), name          # a description
        argv = shlex.split(COMMAND_HELP[name][1])[1:]
        args = parser.parse_args(argv)                                     # it parses
        for attr, kind in (("file", "problems"), ("files", "problems"),
                           ("controller", "controllers"), ("controllers", "controllers"),
                           ("study", "controllers"), ("gait", "problems")):
            for value in np.atleast_1d(getattr(args, attr, None) or []):
                resolve(str(value), kind)                                  # names that exist
    with pytest.raises(SystemExit):
        main(["--help"])
    top = capsys.readouterr().out
    assert "thin wiring" not in top and "gaitopt COMMAND --help" in top


def test_the_sweeps_energy_profiles_are_coloured_by_speed_with_units(smooth24_gait):
    from gaitopt.app.sweep_plots import energy_profiles
    g = smooth24_gait
    fig = energy_profiles([g, g, g], [0.4, 1.0, 1.6], [2.0, 9.0, 29.3], "speed [m/s]")
    ax, bar = fig.axes
    assert "[s]" in ax.get_xlabel() and "[J]" in ax.get_ylabel() and ax.get_title()
    assert bar.get_ylabel() == "speed [m/s]" and ax.get_legend() is None
    colours = {tuple(line.get_color()) for line in ax.get_lines()}
    assert len(ax.get_lines()) == 3 and len(colours) == 3            # one colour per speed
    assert [t.get_text() for t in ax.texts] == ["2.0 J", "9.0 J", "29.3 J"]   # not "0.0 J in"


def test_passive_figures_label_both_axes_with_the_models_units():
    from gaitopt.app.passive import _phase_figure, stick_figure
    from gaitopt.model.chain import ChainModel
    from gaitopt.model.chain_spec import load_chain
    from pathlib import Path
    th = np.zeros((5, 2))
    assert _phase_figure(None, th, th, "t", time_unit="s").axes[0].get_ylabel() == "rate [rad/s]"
    assert "sqrt(l/g)" in _phase_figure(None, th, th, "t", time_unit="sqrt(l/g)").axes[0] \
        .get_ylabel()
    robot = Path(__file__).resolve().parent.parent / "problems" / "robots" / "compass-gait.toml"
    ax = stick_figure(ChainModel(load_chain(robot)), th, "t").axes[0]
    assert ax.get_xlabel().endswith("[m]") and ax.get_ylabel().endswith("[m]")


def test_the_eta_figures_legend_covers_no_axes():
    import json
    from gaitopt.app.plots import eta_tradeoff
    sweep = [{"eta": e, "fell": e > 50, "mean_tracking_error": None if e > 50 else 0.01 + e / 1e4,
              "sampling_margin": 1.0 - e / 100} for e in (0.0, 20.0, 60.0)]
    case = {"eta_sweep": sweep, "lambda": 18.0, "ctc": {"mean_tracking_error": 0.02},
            "smc_bound": {"mean_tracking_error": 0.012, "eta": [20.0] * 5},
            "thesis": {"ctc": 0.03, "smc": 0.02}}
    fig = eta_tradeoff({"physical": {"none": json.loads(json.dumps(case))}}, [0, 20, 60],
                       ["none"])
    assert all(ax.get_legend() is None for ax in fig.axes) and len(fig.legends) == 1
    fig.canvas.draw()
    box = fig.legends[0].get_window_extent()
    assert not any(box.overlaps(ax.get_window_extent()) for ax in fig.axes)


def test_a_gait_on_its_period_bound_is_flagged(smooth24_gait):
    """active_bounds against the gait's own numbers: a bound placed at the solved period
    (or at its peak torque) is active, one a little away is not."""
    from dataclasses import replace
    from gaitopt.nlp.bounds import active_bounds
    from gaitopt.nlp.spec import NLPSpec
    g = smooth24_gait
    T, tau = g.step_period, float(np.abs(g.info["tau_fine"]).max())
    free = NLPSpec(step_length=0.3, speed=None, period_min=0.5 * T, period_max=2 * T,
                   torque_max=2 * tau)
    assert active_bounds(free, g) == []
    keys = lambda spec: [b["key"] for b in active_bounds(spec, g)]   # noqa: E731
    assert keys(replace(free, period_min=T)) == ["nlp.period_min"]
    assert keys(replace(free, period_max=T)) == ["nlp.period_max"]
    assert keys(replace(free, period_min=0.99 * T)) == []
    assert keys(replace(free, torque_max=tau)) == ["nlp.torque_max"]
    fixed = replace(free, period_min=T, speed=0.3 / T)               # T not free: not flagged
    assert keys(fixed) == []
