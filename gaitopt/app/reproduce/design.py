"""Stage ``design``: the four thesis gaits from the constraint functions (§5.2) and the
thesis's claims about them."""
from __future__ import annotations

import json

import numpy as np

from gaitopt.app.report import verdict
from gaitopt.app.reproduce.context import ReproduceContext
from gaitopt.app.spec import load_problem
from gaitopt.app.workflows import run_energy_comparison
from gaitopt.design.start_energy import REPEATABILITY_TIE, design_gait, preferred, score

THESIS_END_POSTURE = [-0.114, 0.172, -0.286, -0.141, 0.100]


def design_stage(ctx: ReproduceContext) -> None:
    """Design the four thesis cases, tabulate their energy input, set ``ctx.designed`` and
    ``ctx.fast``."""
    rep, summary, out = ctx.report, ctx.summary, ctx.out
    specs = [load_problem(ctx.problems / f"thesis-case{k}.toml") for k in (1, 2, 3, 4)]
    energy, designed = run_energy_comparison(specs, out / "design")
    rows = energy["rows"]
    summary["design"] = energy
    fast = rows[-1]
    case4 = (out / "design" / "thesis-case4" / "summary.json")
    s4 = json.loads(case4.read_text())
    q_end = s4["q_end_relabelled"]
    posture_diff = float(np.max(np.abs(np.array(q_end) - THESIS_END_POSTURE)))
    rep.heading("Gait design from the constraint functions (§5.2)")
    rep.para("The constant-energy DAE (S1..S5 with Hurmuzlu's stabilisation) is integrated with "
             "SUNDIALS IDAS. It is singular at rest and runs into impasse points; gaitopt locates "
             "each one and injects energy into the swing leg there. Policy fewest chooses each "
             "mid-step injection by shooting the rest of the step (rules in "
             "gaitopt.design.lookahead); restore_monitor, the policy before, jumps just far "
             "enough from the singular set each time. The start energy of each case was found "
             "by gaitopt's start-energy search for its policy (repeatability first, then the "
             "least total input).")
    policies = _policy_table(specs, designed)
    rep.table(["case", "Vp [m/s]", "policy", "mid-step injections", "start input [J]",
               "mid-step input [J]", "repeatability [rad]", "step period [s]", "wall time [s]"],
              policies)
    summary["design_policies"] = [dict(zip(
        ["case", "speed", "policy", "mid_step_injections", "energy_input_start",
         "energy_input_mid_step", "repeatability_error", "step_period", "wall_time_s"], r))
        for r in policies]
    _report_search(ctx, designed)
    rep.table(["case", "Vp [m/s]", "status", "step period [s]", "start input [J]",
               "mid-step input [J]", "total input [J]", "repeatability error [rad]"],
              [[r["problem"], r["speed"], r["status"], r["step_period"], r["energy_input_start"],
                r["energy_input_mid_step"], r["energy_input"], r["repeatability_error"]]
               for r in rows])
    mids = [r["energy_input_mid_step"] for r in rows]
    counts = [p[3] for p in policies if p[2] == "fewest"]
    claims = [
        ["step period at Vp = 1.4502 m/s", "≈ 0.32 s", f"{fast['step_period']:.3f} s",
         verdict(abs(fast["step_period"] - 0.32) < 0.02, "")],
        ["end posture (after relabel), fast case", str(THESIS_END_POSTURE), q_end,
         verdict(posture_diff < 0.03, f"largest difference {posture_diff:.3f} rad; the thesis's "
                 "injections are unknown, gaitopt's are chosen by its policy")],
        ["repeatability (fast case)", "end posture close to the start",
         f"{fast['repeatability_error']:.3f} rad",
         verdict(fast["repeatability_error"] < 0.05, "")],
        ["energy input at the start, every speed", "yes",
         "yes" if all(r["energy_input_start"] > 0 for r in rows) else "no",
         verdict(all(r["energy_input_start"] > 0 for r in rows),
                 "the DAE is singular at rest (∂V/∂q̇ = D q̇ = 0), so it must be")],
        ["second, mid-step input only for fast walking", "yes",
         ", ".join(f"{r['speed']}: {n} injections, {m:.1f} J" for r, m, n in zip(
             rows, mids, counts)),
         verdict(mids[0] < 0.1 * mids[-1], "gaitopt needs mid-step input at every speed: with "
                 "S1-S4 held exactly, impasse points appear at all four speeds. No start "
                 "energy alone completes a step (a larger one flings the swing leg up), no "
                 "single mid-step jump completes one, and a constant-energy arc from an "
                 "impasse lifts the swing foot, so the look-ahead still needs "
                 f"{min(counts)}-{max(counts)} injections (the fewest it finds, an upper "
                 "bound)")],
        ["energy input grows with speed", "yes",
         ", ".join(f"{r['energy_input']:.1f}" for r in rows) + " J",
         verdict(energy["energy_input_grows_with_speed"], "")],
    ]
    rep.table(["thesis claim", "thesis", "gaitopt", "verdict"], claims)
    summary["claims"] = {"design": claims}
    rep.figure("design/energy_comparison.png", "Energy profiles of the four cases (Figs. 5.10-5.13)")
    rep.figure("design/thesis-case4/angles.png", "Joint angles, fast case (Fig. 5.7)")
    rep.figure("design/thesis-case4/velocities.png", "Joint velocities, fast case (Fig. 5.8)")
    rep.figure("design/thesis-case4/stick.png", "Stick figure, fast case (Fig. 5.9)")
    ctx.designed, ctx.fast = designed, fast


# start energies the start-energy search finds for restore_monitor (gaitopt design
# problems/thesis-caseK.toml --set injection.policy=restore_monitor --set
# injection.start_energy=auto)
RESTORE_MONITOR_START = {"thesis-case1": 3.633, "thesis-case2": 8.289,
                         "thesis-case3": 8.289, "thesis-case4": 10.542}


def _policy_table(specs, designed) -> list[list]:
    """Per case: the file's policy (fewest) beside restore_monitor with its own start energy."""
    from dataclasses import replace
    from gaitopt.design.dae import GaitDesigner
    from gaitopt.model.biped import BipedModel
    rows = []
    for spec, gait in zip(sorted(specs, key=lambda s: s.design.speed), designed):
        model = BipedModel(spec.params)
        old = GaitDesigner(model, spec.design, spec.integrator).design(
            spec.initial.q, spec.initial.dq, replace(
                spec.injection, policy="restore_monitor",
                start_energy=RESTORE_MONITOR_START.get(spec.name, spec.injection.start_energy)))
        for policy, g in ((spec.injection.policy, gait), ("restore_monitor", old)):
            mids = [i for i in g.injections if i.kind == "impasse"]
            rows.append([spec.name, spec.design.speed, policy, len(mids),
                         g.injections[0].dV if g.injections else 0.0,
                         sum(i.dV for i in mids),
                         g.repeatability_error(model.R) if g.completed else None,
                         g.step_period if g.completed else None, g.info["wall_time_s"]])
    return rows


def _search_table(paths, designed) -> tuple[list[list], list[dict]]:
    """Per case: the start-energy search with the file's policy over the file's range (its
    ``start_energy = "auto"``) — how many designs, which start energies complete a step at
    all, the best and its repeatability, and where that step's swing foot lands against
    the start posture's step (the repeatability's limit: a step that lands short cannot
    repeat the posture); beside it the file's own design (``designed``, in order of speed,
    as the design stage made them) weighed by the search's goal."""
    import time
    from gaitopt.model.biped import BipedModel
    rows, records = [], []
    specs = [(load_problem(p, ["injection.start_energy=auto"]), load_problem(p)) for p in paths]
    for (spec, in_file), filed in zip(sorted(specs, key=lambda s: s[0].design.speed), designed):
        model = BipedModel(spec.params)
        t0 = time.perf_counter()
        best = design_gait(spec, model)
        wall = time.perf_counter() - t0
        kept = preferred([(score(best, model.R), best), (score(filed, model.R), filed)])
        scan = best.info["start_energy_scan"]
        done = [r["start_energy"] for r in scan if r["status"] == "heel_strike"]
        land = (float(np.array(model.swing_foot(best.heel_strike.q)).ravel()[0])
                if best.completed else None)
        start_step = -float(np.array(model.swing_foot(np.array(spec.initial.q))).ravel()[0])
        rows.append([spec.name, spec.design.speed, len(scan),
                     f"{min(done):.2f}-{max(done):.2f}" if done else "none",
                     best.info["start_energy"],
                     best.repeatability_error(model.R) if best.completed else None,
                     land, start_step, wall, in_file.injection.start_energy,
                     score(filed, model.R), "the file's" if kept is filed else "the search's"])
        records.append({**dict(zip(["case", "speed", "designs", "completing_start_energies",
                                    "best_start_energy", "repeatability_error",
                                    "landing_x", "start_step", "wall_time_s",
                                    "file_start_energy", "file_repeatability_error",
                                    "preferred_by_the_goal"], rows[-1])),
                        "refinement_rounds": spec.start_search.rounds, "scan": scan})
    return rows, records


def _report_search(ctx: ReproduceContext, designed) -> None:
    """The start-energy search of each thesis case, and why the slow case repeats worst."""
    rep = ctx.report
    paths = [ctx.problems / f"thesis-case{k}.toml" for k in (1, 2, 3, 4)]
    search_rows, ctx.summary["design_start_search"] = _search_table(paths, designed)
    slow = search_rows[0]
    rounds = "/".join(sorted({str(r["refinement_rounds"])
                              for r in ctx.summary["design_start_search"]}))
    rep.para("The start-energy search of each case (its file's range and grid, then up to "
             f"{rounds} rounds (`start_energy_rounds`) that halve the bracket of the "
             "best design, two designs a round; all on two processes): the "
             "start energies that complete a step at all, the best, and where its swing "
             "foot lands beside the start posture's step. At the slowest speed the best "
             f"design repeats its posture only to {slow[5]:.3f} rad because its step lands "
             f"short, at x_e = {slow[6]:.3f} m against the start posture's {slow[7]:.3f} m: "
             f"only start energies in {slow[3]} J complete a step there, and in that window "
             "the swing foot, tied to the torso by S4, comes down early; more start energy "
             "flings the swing leg up or leaves the look-ahead without an admissible "
             "injection (the scan in the summary lists each candidate's outcome). The "
             "problem files' start energies came from an earlier run of the search; the last "
             "columns weigh each against this run's best by the search's own goal "
             f"(repeatability, then the least input within {REPEATABILITY_TIE} rad).")
    rep.table(["case", "Vp [m/s]", "designs", "completing start energies [J]",
               "best start energy [J]", "repeatability [rad]", "landing x_e [m]",
               "start posture's step [m]", "search wall time [s]",
               "file's start energy [J]", "its repeatability [rad]", "preferred by the goal"],
              search_rows)
