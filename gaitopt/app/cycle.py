"""``gaitopt optimize`` and ``gaitopt sweep`` for cycle-of-domains problems (kind =
"cycle": running with flight, walking with double support): read the problem, solve,
verify, write the result folder.

Result folder: ``summary.json`` (keys of :mod:`gaitopt.nlp.cycle_solve`), ``cycle.npz``
(per domain k: ``d{k}_t``, ``d{k}_z``, ``d{k}_dz``, ``d{k}_ddz``, ``d{k}_u``, ``d{k}_lam``
at the collocation points; z = (the robot's coordinates, the stance foot's x, y)),
``domains.csv``, ``phases.png`` (the domains on a time axis, ground reactions, feet),
``stick.png`` and ``cycle.gif`` (four cycles in real time, the flight seen).  A sweep
writes ``sweep.csv``, ``sweep.png`` and one such folder a speed.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable


from gaitopt.app import io
from gaitopt.app import cycle_plots
from gaitopt.core.errors import SolverError, SpecError
from gaitopt.core.tables import apply_overrides, blame_overrides, read_toml


def is_cycle_problem(path: str | Path) -> bool:
    """Whether the problem file says kind = "cycle" (read errors are left to the reader
    that follows)."""
    try:
        data = read_toml(path, "problem file")
    except SpecError:
        return False
    p = data.get("problem")
    return isinstance(p, dict) and p.get("kind") == "cycle"


def load_cycle(path: str | Path, overrides=()):
    """The :class:`~gaitopt.nlp.cycle_spec.CycleSpec` of a problem file, ``--set``
    overrides applied; the robot's model file resolved against the file's folder."""
    from gaitopt.nlp.cycle_spec import parse_cycle
    source = str(path)
    data = apply_overrides(read_toml(path, "problem file"), overrides, source)
    with blame_overrides(overrides, source):
        spec = parse_cycle(data, source)
    local = Path(path).parent / spec.robot
    if local.is_file():
        from dataclasses import replace
        spec = replace(spec, robot=str(local))
    return spec


def cycle_robot(spec):
    """The robot of a cycle problem (SpecError naming robot.file)."""
    from gaitopt.model.robot import load_robot
    try:
        return load_robot(spec.robot, spec.slope)
    except SpecError as exc:
        raise SpecError(f"{exc}", source=spec.source, key="robot.file") from None


def write_cycle(out: Path, nlp, result, gif: bool = True) -> dict:
    """The files of one solved cycle into ``out`` (a folder being written); ``gif``: the
    animation too (four cycles, real time)."""
    out.mkdir(parents=True, exist_ok=True)
    sol, s = result.solution, dict(result.summary)
    arrays = {}
    for k, (lay, v) in enumerate(zip(nlp.layouts, sol.values)):
        arrays[f"d{k}_t"] = v["T"] * lay.point_fractions()
        for key in ("z", "dz", "ddz", "u", "lam"):
            arrays[f"d{k}_{key}"] = v[key]
    io.write_npz(out / "cycle.npz", **arrays)
    header = ["domain", "contacts", "duration", "fraction", "normal_force_min",
              "normal_force_max", "tangential_force_max", "friction_required"]
    io.write_csv(out / "domains.csv", header,
                 [[d["name"], " ".join(d["contacts"]) or "none"] + [d[h] for h in header[2:]]
                  for d in s["domains"]])
    io.save_figure(cycle_plots.phases_figure(nlp, sol), out / "phases.png")
    io.save_figure(cycle_plots.stick_figure(nlp, sol), out / "stick.png")
    if gif:
        cycle_plots.cycle_animation(nlp, sol, out / "cycle.gif")
    s.update({"problem": nlp.spec.name, "source": nlp.spec.source, "robot": nlp.robot.name,
              "kind": "cycle"})
    io.write_json(out / "summary.json", s)
    return s


def run_cycle(spec, out: Path, progress: Callable[[str], None] | None = None) -> dict:
    """Solve and verify one cycle problem into ``out``.  SolverError (nothing written)
    when Ipopt fails; a result that Ipopt solved but the checks reject is written with
    status ``verification_failed``."""
    from gaitopt.nlp.cycle_solve import solve_cycle
    nlp, res = solve_cycle(cycle_robot(spec), spec, progress)
    sol = res.solution
    if not sol.solved:
        s = res.summary
        raise SolverError(f"{spec.source}: Ipopt {sol.status} after {sol.iterations} "
                          f"iterations; worst-violated constraint: {s['worst_constraint']} "
                          f"(violation {s['worst_violation']:.3g}); no result written")
    return write_cycle(Path(out), nlp, res)


def run_cycle_sweep(spec, out: Path, progress: Callable[[str], None] | None = None) -> dict:
    """Every speed of ``cycle.sweep_speeds``, warm-started in turn; a folder per solved
    speed, ``sweep.csv`` and ``sweep.png`` for all."""
    from gaitopt.nlp.cycle import CycleNLP
    from gaitopt.nlp.cycle_solve import sweep_speeds
    if not spec.sweep_speeds:
        raise SpecError("missing; a sweep needs the speeds, e.g. sweep_speeds = [0.5, 1.0]",
                        source=spec.source, key="cycle.sweep_speeds")
    nlp = CycleNLP(cycle_robot(spec), spec)
    results = sweep_speeds(nlp, spec.sweep_speeds, progress=progress)
    rows = []
    for v, res in zip(spec.sweep_speeds, results):
        s = res.summary
        rows.append({"speed_target": v, "status": s["status"], "ipopt_status": s["ipopt_status"],
                     "iterations": s["iterations"], "solve_time_s": s["solve_time_s"],
                     "speed": s["speed"], "stride_length": s["stride_length"],
                     "period": s["period"], "flight_fraction": s["flight_fraction"],
                     "double_support_fraction": s["double_support_fraction"],
                     "friction_required": s["friction_required"], "objective": s["objective"],
                     "failures": "; ".join(s["verification_failures"])})
        if res.solution.solved:
            write_cycle(Path(out) / f"speed_{v:.4g}", nlp, res, gif=False)
    header = list(rows[0])
    io.write_csv(Path(out) / "sweep.csv", header, [[r[h] for h in header] for r in rows])
    io.save_figure(cycle_plots.sweep_figure(rows, f"{spec.name}: speed sweep"),
                   Path(out) / "sweep.png")
    summary = {"problem": spec.name, "kind": "cycle_sweep", "build_time_s": nlp.build_time_s,
               "rows": rows, "solved": sum(r["status"] == "solved" for r in rows),
               "speeds": len(rows)}
    io.write_json(Path(out) / "summary.json", summary)
    return summary


def print_cycle(s: dict, out) -> None:
    """The lines ``gaitopt optimize`` prints for a cycle."""
    print(f"{s['problem']}: {s['status']} (Ipopt {s['ipopt_status']}, {s['iterations']} "
          f"iterations, objective {s['objective']:.6g})")
    print(f"  v = {s['speed']:.4f} m/s, stride {s['stride_length']:.4f} m, period "
          f"{s['period']:.4f} s, flight {s['flight_fraction']:.1%}, double support "
          f"{s['double_support_fraction']:.1%}, friction needed {s['friction_required']:.3f}")
    for d in s["domains"]:
        force = ("" if d["normal_force_min"] is None else
                 f", normal force {d['normal_force_min']:.1f}..{d['normal_force_max']:.1f} N")
        print(f"  {d['name']}: {d['duration']:.4f} s ({d['fraction']:.1%}){force}")
    for f in s["verification_failures"]:
        print(f"  verification failed: {f}")
    print(f"  build {s['build_time_s']:.2f} s, solve {s['solve_time_s']:.3f} s; "
          f"results in {out}/")





def command(path: str, args, sweep: bool, progress) -> int | None:
    """The CLI's ``optimize`` (``sweep``) of a kind = "cycle" file at ``path``: the result
    folder written atomically, the lines printed, the exit code; None when the file is
    another kind (the caller goes on)."""
    if not is_cycle_problem(path):
        return None
    spec = load_cycle(path, args.set)
    if sweep and not spec.sweep_speeds:       # (checked before any folder is made)
        raise SpecError("missing; a sweep needs the speeds, e.g. sweep_speeds = [0.5, 1.0]",
                        source=spec.source, key="cycle.sweep_speeds")
    out = io.check_output_location(args.out)
    with io.result_folder(out) as tmp:
        s = (run_cycle_sweep if sweep else run_cycle)(spec, tmp, progress)
    progress.done()
    if not sweep:
        print_cycle(s, out)
        return 0 if s["status"] == "solved" else 1
    print(f"{'speed':>6} {'status':<20} {'stride [m]':>10} {'flight':>7} {'friction':>8} "
          f"{'it':>4} {'solve [s]':>9}")
    for r in s["rows"]:
        print(f"{r['speed_target']:6.3f} {r['status']:<20} {r['stride_length']:10.4f} "
              f"{r['flight_fraction']:7.1%} {r['friction_required']:8.3f} {r['iterations']:4d} "
              f"{r['solve_time_s']:9.3f}")
    print(f"{s['solved']}/{s['speeds']} solved; results in {out}/")
    return 0 if s["solved"] == s["speeds"] else 1
