"""``docs/results.md`` and the README's headline, written from the runs that made them.

:func:`render` turns a ``gaitopt reproduce`` folder's ``summary.json`` (and, optionally, a
``gaitopt bench --out`` file) into Markdown tables: every number in it is read from those
files, none is typed.  :func:`headline` is the README's short block of numbers, from the
summaries of ``gaitopt design thesis-case4`` and ``gaitopt optimize walk-0.4m``; a test
runs both afresh and checks that the README shows what they give
(``tests/test_results_doc.py``).
"""
from __future__ import annotations

import math
from typing import Any, Callable

from gaitopt.app.text import fixed

#: The README's headline block lies between these two lines.
HEADLINE_START = "<!-- headline: written by gaitopt.app.results_doc.headline -->"
HEADLINE_END = "<!-- end of headline -->"


def _f(value: Any, fmt: str = ".3g", unit: str = "") -> str:
    """A number as text ('–' for none or not finite)."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, float)):
        return f"{value:{fmt}}{unit}"
    return str(value)


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    """A Markdown table (a ``|`` inside a cell escaped)."""
    def cells(r):
        return "| " + " | ".join(str(c).replace("|", "\\|") for c in r) + " |"
    return [cells(header), "|" + "---|" * len(header)] + [cells(r) for r in rows] + [""]


def headline(design_case4: dict, walk: dict) -> list[str]:
    """The README's headline lines from the ``summary.json`` of ``gaitopt design
    thesis-case4`` and of ``gaitopt optimize walk-0.4m`` (digits a rerun on another machine
    reproduces: the periodicity error, at round-off level, is left to docs/results.md)."""
    return [
        f"- The thesis's fast gait (`thesis-case4`, Vp = 1.4502 m/s), designed from the "
        f"constraint functions: a step of {design_case4['step_period']:.3f} s (thesis about "
        f"0.32 s) with {design_case4['energy_input']:.2f} J of energy put in, returning to "
        f"its start posture within {design_case4['repeatability_error']:.4f} rad.",
        f"- The periodic-gait NLP `walk-0.4m` (0.4 m steps, periodic through the impact): "
        f"{walk['status']}, objective {walk['objective']:.4g}, step period "
        f"{walk['step_period']:.3f} s, least knee angle {fixed(walk['knee_min'], 4)} rad (no "
        f"hyperextension).",
    ]


def _design(s: dict) -> list[str]:
    rows = s["design"]["rows"]
    return ["## Designed gaits (thesis §5.2, Figs. 5.10–5.13)", ""] + _table(
        ["problem", "Vp [m/s]", "status", "T [s]", "input at start [J]", "mid-step [J]",
         "total [J]", "injections", "repeatability [rad]"],
        [[r["problem"], _f(r["speed"], ".4f"), r["status"], _f(r["step_period"], ".3f"),
          _f(r["energy_input_start"], ".2f"), _f(r["energy_input_mid_step"], ".2f"),
          _f(r["energy_input"], ".2f"), str(r["injection_count"]),
          _f(r["repeatability_error"], ".3f")] for r in rows])


def _constant_energy(s: dict) -> list[str]:
    c = s["constant_energy"]
    lines = ["## Can gravity carry the swing leg? (`constant-energy-case4`)", "",
             f"Ipopt {c.get('ipopt_status', '–')}: the least positive energy input is "
             f"{_f(c.get('positive_energy_input'), '.2f', ' J')} at T = "
             f"{_f(c.get('step_period'), '.3f', ' s')}.", ""]
    by = c.get("by_step_period") or []
    if by:
        lines += _table(["T [s]", "Ipopt", "verified", "least input [J]", "V(T) − V(0) [J]"],
                        [[_f(r["step_period"], ".3f"), r["ipopt_status"], _f(r["verified"]),
                          _f(r.get("positive_energy_input"), ".2f"),
                          _f(r.get("net_gain"), ".2f")] for r in by])
    return lines


def _periodic(s: dict) -> list[str]:
    rows = []
    for name in ("walk-0.4m", "walk-control"):
        w = s.get(name)
        if w is None:
            continue
        rows.append([name, w["status"], _f(w.get("step_period"), ".3f"),
                     _f(w.get("step_length"), ".3f"), _f(w.get("periodicity_error"), ".1e"),
                     fixed(w.get("knee_min"), 4), _f(w.get("objective"), ".4g"),
                     _f(w.get("cost_of_transport"), ".3f")])
    return ["## Periodic gaits through the impact", ""] + _table(
        ["problem", "status", "T [s]", "step [m]", "periodicity error", "least knee [rad]",
         "objective", "cost of transport"], rows)


def _control(s: dict) -> list[str]:
    lines = ["## Computed torque and sliding mode (thesis §5.3, Fig. 5.19)", "",
             "Mean tracking error of eq. (5.1) over the completed steps [rad], beside the "
             "thesis's; a walk that fell gives its reason instead.", ""]
    for key, title in (("control_periodic_reference", "on the periodic NLP reference "
                        "(`walk-control`), stance foot unilateral with friction"),
                       ("control_thesis_reference", "on the thesis-style designed reference, "
                        "stance foot pinned (the thesis's assumption)")):
        block = s.get(key)
        if not block:
            continue
        lines += [f"**{title[0].upper() + title[1:]}**", ""]
        lines += _table(["controller", "case", "steps", "tracking error", "thesis", "fall"],
                        [[r["controller"], r["uncertainty"], str(r["steps_completed"]),
                          _f(r.get("mean_tracking_error"), ".4f"),
                          _f(r.get("thesis_mean_tracking_error"), ".4f"),
                          r.get("fall_reason") or ""] for r in block["rows"]])
    return lines


def _fair(s: dict) -> list[str]:
    fair = (s.get("smc_vs_ctc") or {}).get("fair") or {}
    lines = ["## Is sliding mode more robust? (the fair comparison)", "",
             "Each controller's gains chosen on training samples by one criterion (fewest "
             "falls, then the least median tracking error), then both compared on the study's "
             "own held-out samples.", ""]
    rows = []
    for study, f in fair.items():
        if "held_out" not in f:
            continue
        for c in ("ctc", "smc"):
            t, h = f["tuned"][c], f["held_out"][c]
            lo, hi = h["fall_rate_ci"]
            rows.append([study, t["chosen"], f"{100 * h['fall_rate']:.1f} %",
                         f"[{100 * lo:.1f}, {100 * hi:.1f}] %"])
        lines_v = f.get("verdict", "")
        rows.append([study, "verdict", lines_v, ""])
    return lines + _table(["study", "controller (chosen gains)", "falls", "95 % interval"],
                          rows)


def _stability(s: dict) -> list[str]:
    st = s.get("stability") or {}
    rows = []
    for name, r in st.items():
        if name == "ctc_lambda_sweep":
            continue
        if "spectral_radius" in r:
            rows.append([name, _f(r["spectral_radius"], ".2g"), _f(r["stable"]),
                         _f(r.get("distance_from_reference"), ".2f"),
                         _f(r.get("step_period"), ".4f")])
        else:
            rows.append([name, "–", "no fixed point", "–", r.get("reason", "")])
    lines = ["## Will it walk? (`walk-control`: fixed points and Floquet multipliers)", ""]
    lines += _table(["controller_case", "spectral radius", "stable",
                     "distance from the reference", "T [s] (or why none)"], rows)
    sweep = st.get("ctc_lambda_sweep")
    if sweep:
        lines += ["Computed torque's spectral radius against λ (no value: no fixed point):", ""]
        lines += _table(["λ"] + [_f(v, "g") for v in sweep["lambda"]],
                        [["spectral radius"] + [_f(v, ".2g") for v in sweep["spectral_radius"]]])
    return lines


def _hzd(s: dict) -> list[str]:
    h = s.get("hzd") or {}
    rows = [[name, r.get("status", "–"), _f(r.get("speed"), ".3f"), _f(r.get("step_length"), ".3f"),
             _f(r.get("step_period"), ".4f"), _f(r.get("cost_of_transport"), ".3f"),
             _f(r.get("restricted_map_slope"), ".3f")]
            for name, r in h.items() if name in ("rabbit", "thesis")]
    lines = ["## Hybrid zero dynamics", ""]
    lines += _table(["robot", "status", "speed [m/s]", "step [m]", "T [s]",
                     "cost of transport", "restricted map slope"], rows)
    walk = h.get("walk")
    if walk:
        lines += [f"RABBIT under input-output linearisation: {walk['steps_completed']} steps, "
                  f"fell: {_f(walk['fell'])}.", ""]
    return lines


def _passive(s: dict) -> list[str]:
    p = s.get("passive") or {}
    return ["## Passive limit cycles", "", "In each model file's units (SI where g = 9.81; the "
            "simplest walker is nondimensional, g = 1).", ""] + _table(
        ["walker", "T", "step length", "spectral radius", "stable"],
        [[name, _f(r.get("step_period"), ".4f"), _f(r.get("step_length"), ".4f"),
          _f(r.get("spectral_radius"), ".3f"), _f(r.get("stable"))] for name, r in p.items()])


def _domains(s: dict) -> list[str]:
    d = s.get("domains") or {}
    gaits = [[name, r.get("status", "–"), _f(r.get("speed"), ".3f"),
              _f(r.get("stride_length"), ".4f"), _f(r.get("period"), ".4f"),
              _f(r.get("flight_fraction"), ".3f"), _f(r.get("double_support_fraction"), ".3f"),
              _f(r.get("friction_required"), ".3f"), _f(r.get("solve_time_s"), ".2f")]
             for name, r in d.items() if "flight_fraction" in r]
    lines = ["## Gaits with several domains", ""] + _table(
        ["problem", "status", "speed [m/s]", "stride [m]", "period [s]", "flight",
         "double support", "friction needed", "solve [s]"], gaits)
    sweep = d.get("rabbit-run-sweep")
    if sweep:
        lines += [f"RABBIT running sweep: {sweep['solved']} of {sweep['speeds']} speeds solved "
                  "and verified.", ""] + _table(
            ["speed [m/s]", "status", "stride [m]", "flight", "friction needed", "iterations"],
            [[_f(r["speed_target"], ".2f"), r["status"], _f(r["stride_length"], ".4f"),
              _f(r["flight_fraction"], ".3f"), _f(r["friction_required"], ".3f"),
              str(r["iterations"])] for r in sweep["rows"]])
    loop = d.get("closed_loop")
    if loop:
        lines += ["The hybrid closed loop over domains (`gaitopt simulate` on the `-control` "
                  "gaits):", ""] + _table(
            ["gait / controller / uncertainty", "steps", "fall", "mean error [rad]",
             "transitions", "real-time factor"],
            [[key, f"{r['steps_completed']} of {r['steps_requested']}", r["fall_reason"] or "–",
              _f(r["mean_tracking_error"], ".4f"), str(r["transitions"]),
              _f(r["realtime_factor"], ".0f")]
             for key, r in loop.items() if key != "stability"])
        st = loop.get("stability")
        if st:
            lines += [f"The running orbit under ctc-run: spectral radius "
                      f"{_f(st['spectral_radius'], '.2e')} "
                      f"({'stable' if st['stable'] else 'unstable'}), fixed point in "
                      f"{st['newton_iterations']} Newton steps.", ""]
    k = d.get("kneed-walker-cycle")
    if k:
        lines += [f"The passive kneed walker as two domains (knee locks): {k['status']}, step "
                  f"{_f(k['period'], '.6f')} s, {_f(k['stride_length'], '.5f')} m.", ""]
    return lines


def _speed(bench: dict) -> list[str]:
    m = bench.get("machine", {})
    lines = ["## Speed (`gaitopt bench`)", "",
             f"One run of `gaitopt bench --out` on {m.get('cores', '?')} cores"
             f"{' (' + m['date'] + ')' if m.get('date') else ''}; each row beside its "
             "reference in the same run.", ""]
    return lines + _table(["benchmark", "gaitopt", "reference", "ratio"], [
        [r["benchmark"], f"{r['value']:.4g} {r['unit']}",
         "" if r["reference"] is None else f"{r['reference']:.4g} {r['unit']} "
                                           f"({r['reference_name']})",
         "" if r["ratio"] is None else f"{r['ratio']:.1f}x"] for r in bench["rows"]])


#: The sections in report order: (summary key that must be present, renderer).
SECTIONS: list[tuple[str, Callable[[dict], list[str]]]] = [
    ("design", _design), ("constant_energy", _constant_energy), ("walk-0.4m", _periodic),
    ("control_periodic_reference", _control), ("smc_vs_ctc", _fair),
    ("stability", _stability), ("hzd", _hzd), ("passive", _passive), ("domains", _domains)]


def render(summary: dict, bench: dict | None = None, source: str = "results") -> str:
    """docs/results.md from a reproduce ``summary`` (and a bench result)."""
    kind = "--quick" if summary.get("quick") else "full"
    lines = ["# Results", "",
             f"Written by `gaitopt results-doc {source}` from the `summary.json` of one "
             f"`gaitopt reproduce` run ({kind}, {summary.get('wall_time_s', 0):.0f} s)"
             + (" and a `gaitopt bench --out` file" if bench else "") + "; regenerate it "
             "after a new run rather than editing it. The report (`REPORT.md` in the same "
             "folder) has the prose, the figures and a verdict beside every claim of the "
             "thesis.", ""]
    for key, fn in SECTIONS:
        if key in summary:
            lines += fn(summary)
    times = summary.get("stage_times_s")
    if times:
        lines += ["## How long the run took", "",
                  f"`gaitopt reproduce` section by section [s] (one run; "
                  f"{summary.get('wall_time_s', 0):.0f} s in all):", ""]
        lines += _table(list(times), [[f"{v:.0f}" for v in times.values()]])
    if bench:
        lines += _speed(bench)
    return "\n".join(lines).rstrip() + "\n"
