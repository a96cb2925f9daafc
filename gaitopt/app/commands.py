"""The commands behind ``gaitopt``: each reads its inputs (checked before any work),
calls one function of :mod:`gaitopt.app.workflows` inside a whole-folder result
(:func:`gaitopt.app.io.result_folder`) and prints a short account.  The parser and the
error handling are in :mod:`gaitopt.app.cli`."""
from __future__ import annotations

import argparse
import math

import sys
from pathlib import Path

from gaitopt.app import cycle_sim, io
from gaitopt.app.examples import resolve
from gaitopt.app.text import fixed, warn_reference_contact, warn_reference_summary
from gaitopt.core.errors import SpecError
from gaitopt.core.tables import check_large
from gaitopt.model.params import BipedParams


def load_params(arg: str) -> BipedParams:
    """Parameters from a preset name or a TOML file with a ``[params]`` table (or bare keys)."""
    if arg in BipedParams.PRESETS:
        return BipedParams.preset(arg)
    from gaitopt.app.spec import read_toml
    data = read_toml(arg, f"parameter preset ({', '.join(BipedParams.PRESETS)}) or file")
    table = data.get("params", data)
    return BipedParams.from_mapping(table, source=arg)


def cmd_model(args: argparse.Namespace) -> int:
    """``gaitopt model``: one summary for any robot (a preset, a model file, or a
    ``[params]`` file of the five-link robot); the five-link robot's adds the thesis's
    posture."""
    from gaitopt.model.biped import BipedModel
    from gaitopt.model.robot import load_robot, resolve_robot_file, summarize
    from gaitopt.app.text import model_units
    if args.params in BipedParams.PRESETS or resolve_robot_file(args.params) is not None:
        robot = load_robot(args.params)
    else:
        robot = BipedModel(load_params(args.params), name=args.params, source=args.params)
    s = summarize(robot)
    kg, m, J = model_units(s.g)
    print(f"gaitopt robot {s.name} ({s.family}, from {s.source})"
          + ("" if kg else f"; nondimensional (g = {s.g:g}): masses, lengths and energies "
                          "in the model's own units"))
    print(f"  links              : {', '.join(s.links)} ({len(s.coordinates)} coordinates: "
          f"{', '.join(s.coordinates)})")
    print(f"  motors             : {', '.join(s.actuated) or 'none (passive)'}")
    print(f"  total mass         : {s.total_mass:.4g}{kg} (hip {s.hip_mass:g}{kg}, feet "
          f"{s.foot_mass:g}{kg} each)")
    print(f"  leg length         : {s.leg_length:.4g}{m}")
    print(f"  upright energy     : {s.upright_energy:.6g}{J}")
    print(f"  cond(D) upright    : {s.upright_condition:.4g} (absolute angles; symmetric "
          f"positive definite: {s.upright_spd})")
    if isinstance(robot, BipedModel):
        _print_thesis_posture(robot)
    return 0


def _print_thesis_posture(model) -> None:
    """The five-link robot at the thesis's initial posture (ch. 5), relative angles."""
    s, p = model.summary(), model.params
    print(f"  masses m1..m5      : {', '.join(f'{m:.3f}' for m in p.m)} kg")
    print(f"  initial posture q  : [{', '.join(f'{v:+.4f}' for v in s['q'])}] rad, dq = 0")
    print(f"  energy V = K + P   : {s['energy_J']:.4f} J (all potential)")
    x, y = s["swing_foot_m"]
    print(f"  swing foot (x, y)  : ({x:+.5f}, {y:+.6f}) m")
    print(f"  cond(D) there      : {s['mass_matrix_condition_number']:.1f} (relative angles)")
    print(f"  model build time   : {s['build_time_s'] * 1e3:.1f} ms")


class Progress:
    """One-line progress on stderr (rewritten in place on a terminal)."""

    def __init__(self, quiet: bool = False, interval: float = 2.0):
        import time
        self.quiet = quiet
        self.tty = sys.stderr.isatty()
        self.interval, self._clock, self._last = interval, time.monotonic, -1e9

    def __call__(self, message: str) -> None:
        if self.quiet:
            return
        now = self._clock()
        if not self.tty and now - self._last < self.interval and "Ipopt" in message:
            return                      # in logs, throttle the per-iteration line
        self._last = now
        if self.tty:
            sys.stderr.write("\r\033[K" + message[:150])
        else:
            sys.stderr.write(message + "\n")
        sys.stderr.flush()

    def done(self) -> None:
        if self.tty and not self.quiet:
            sys.stderr.write("\n")


def cmd_design(args: argparse.Namespace) -> int:
    from gaitopt.app.spec import load_problem
    from gaitopt.app.workflows import run_design
    spec = load_problem(resolve(args.file, "problems"), args.set)
    out = io.check_output_location(args.out)
    progress = Progress(args.quiet)
    with io.result_folder(out) as tmp:
        gait, summary = run_design(spec, tmp, progress)
    progress.done()
    print(f"{spec.name}: {gait.status} - {gait.reason}")
    print(f"  step period {summary['step_period']:.4f} s, repeatability error "
          f"{summary['repeatability_error']:.4f} rad, swing knee min "
          f"{fixed(summary['swing_knee_min'], 4)} rad")
    print(f"  energy input {summary['energy_input']:.3f} J in {summary['injection_count']} "
          f"injections (start {summary['energy_input_start']:.3f} J), "
          f"wall time {summary['wall_time_s']:.2f} s")
    print(f"  results in {out}/")
    return 0 if gait.completed else 1


def cmd_energy(args: argparse.Namespace) -> int:
    from gaitopt.app.spec import load_problem
    from gaitopt.app.workflows import run_energy_comparison
    specs = [load_problem(resolve(f, "problems"), args.set) for f in args.files]
    out = io.check_output_location(args.out)
    progress = Progress(args.quiet)
    with io.result_folder(out) as tmp:
        summary, _ = run_energy_comparison(specs, tmp, progress)
    progress.done()
    print(f"{'problem':<16} {'Vp [m/s]':>9} {'status':<14} {'T [s]':>7} {'start [J]':>10} "
          f"{'mid-step [J]':>13} {'total [J]':>10}")
    for r in summary["rows"]:
        print(f"{r['problem']:<16} {r['speed']:9.4f} {r['status']:<14} {r['step_period']:7.4f} "
              f"{r['energy_input_start']:10.3f} {r['energy_input_mid_step']:13.3f} "
              f"{r['energy_input']:10.3f}")
    print(f"energy input grows with speed: {summary['energy_input_grows_with_speed']}")
    print(f"results in {out}/")
    return 0


def cmd_optimize(args: argparse.Namespace) -> int:
    from gaitopt.app.spec import load_problem
    from gaitopt.app.workflows import run_optimize
    from gaitopt.app import cycle       # a kind = "cycle" file: its own solver
    done = cycle.command(resolve(args.file, "problems"), args, False, Progress(args.quiet))
    if done is not None:
        return done
    spec = load_problem(resolve(args.file, "problems"), args.set)
    out = io.check_output_location(args.out)
    progress = Progress(args.quiet or args.verbose)
    with io.result_folder(out) as tmp:
        nlp, res, s = run_optimize(spec, tmp, lambda k, f: progress(
            f"{spec.name}: Ipopt iteration {k:4d}, objective {f:.6g}"), verbose=args.verbose)
    progress.done()
    print(f"{spec.name}: {s['status']} (Ipopt {s['ipopt_status']}, {s['iterations']} iterations, "
          f"objective {s['objective']:.6g})")
    print(f"  T = {s['step_period']:.4f} s, L = {s['step_length']:.4f} m, "
          f"v = {s['speed']:.4f} m/s, cost of transport {s['cost_of_transport']:.4f}")
    print(f"  checks: periodicity {s['periodicity_error']:.2e}, dynamics residual "
          f"{s['dynamics_residual_max']:.3g} N m, knee min {fixed(s['knee_min'], 4)} rad, "
          f"foot min {s['foot_height_min'] * 1e3:.2f} mm, friction {s['friction_ratio_max']:.3f}, "
          f"impulse {s['impulse_normal']:.3f} N s")
    for f in s["verification_failures"]:
        print(f"  verification failed: {f}")
    print(f"  build {s['build_time_s']:.2f} s (compiled: {s['compiled']}), "
          f"solve {s['solve_time_s']:.3f} s; results in {out}/")
    return 0 if s["status"] == "solved" else 1


def cmd_sweep(args: argparse.Namespace) -> int:
    from gaitopt.app.spec import load_problem
    from gaitopt.app.workflows import run_sweep
    from gaitopt.app import cycle
    done = cycle.command(resolve(args.file, "problems"), args, True, Progress(args.quiet))
    if done is not None:
        return done
    spec = load_problem(resolve(args.file, "problems"), args.set)
    if spec.sweep is None:
        raise SpecError("no [sweep] section (parameter, values or start/stop/count)",
                        source=args.file, key="sweep")
    out = io.check_output_location(args.out)
    progress = Progress(args.quiet)
    with io.result_folder(out) as tmp:
        s = run_sweep(spec, tmp, progress)
    progress.done()
    par = s["parameter"]
    print(f"{par:>12} {'status':<20} {'T [s]':>7} {'L [m]':>7} {'CoT':>7} {'work [J]':>9} "
          f"{'it':>4} {'solve [s]':>9}")
    for r in s["rows"]:
        print(f"{r[par]:12.4f} {r['status']:<20} {r['step_period']:7.4f} {r['step_length']:7.4f} "
              f"{r['cost_of_transport']:7.4f} {r['energy_input']:9.3f} {r['iterations']:4d} "
              f"{r['solve_time_s']:9.3f}")
    print(f"{s['solved']}/{len(s['rows'])} solved; total solve {s['total_solve_time_s']:.2f} s; "
          f"results in {out}/")
    return 0 if s["solved"] == len(s["rows"]) else 1


def simulation_settings(args):
    from gaitopt.control.closed_loop import SimulationSettings
    kw = {}
    if getattr(args, "pinned_stance", False):
        kw["stance_foot"] = "pinned"
    if getattr(args, "continuous", False):
        kw["hold"] = False
    if getattr(args, "friction", None) is not None:
        if not (math.isfinite(args.friction) and args.friction > 0):
            raise SpecError(f"--friction must be a friction coefficient > 0, not "
                            f"{args.friction:g}", key="--friction")
        kw["friction"] = args.friction
    if getattr(args, "exclude", None) is not None:
        if not (math.isfinite(args.exclude) and args.exclude >= 0):
            raise SpecError(f"--exclude must be a time >= 0 s, not {args.exclude:g}",
                            key="--exclude")
        kw["exclude_after_switch"] = args.exclude
    return SimulationSettings(**kw)


def check_controller_gait(specs, gait, gait_arg: str) -> None:
    """An hzd_io controller walks only an HZD gait: SpecError naming the controller file
    before the loop is built."""
    from gaitopt.control.laws import HZD_NEEDS_GAIT
    for spec in specs:
        if spec.kind == "hzd_io" and gait.info.get("hzd") is None:
            raise SpecError(f"{HZD_NEEDS_GAIT}; {gait_arg} is not one", source=spec.source,
                            key="controller.kind")


def requested_uncertainty(args, spec):
    """``--uncertainty CASE`` (an empty one is refused, not ignored), else the controller
    file's own case."""
    from gaitopt.control import Uncertainty
    if args.uncertainty is None:
        return spec.uncertainty
    try:
        return Uncertainty.case(args.uncertainty)
    except SpecError as exc:
        raise SpecError(str(exc).split(": ", 1)[-1], key="--uncertainty") from None


def requested_steps(args) -> int | None:
    if args.steps is not None and args.steps < 1:
        raise SpecError("--steps must be a whole number >= 1", key="--steps")
    if args.steps is not None:
        check_large(args.steps, "--steps", above=1000)
    return args.steps


def cmd_simulate(args: argparse.Namespace) -> int:
    from gaitopt.control import load_controller
    from gaitopt.app.workflows import load_reference_gait, run_simulation
    spec = load_controller(resolve(args.controller, "controllers"))
    unc = requested_uncertainty(args, spec)
    settings, steps = simulation_settings(args), requested_steps(args)
    out = io.check_output_location(args.out)
    progress = Progress(args.quiet)
    if cycle_sim.simulate_cycle(spec, args.gait, unc, out, steps, settings, progress, args.gif):
        return 0
    gait = load_reference_gait(resolve(args.gait, "problems"), progress)
    check_controller_gait([spec], gait, args.gait)
    with io.result_folder(out) as tmp:
        sim, s = run_simulation(spec, gait, unc, tmp, steps, settings, gif=args.gif,
                                before_walk=lambda: warn_reference_contact(gait, settings))
    progress.done()
    warn_reference_summary(s)
    print(f"{spec.name} under uncertainty {unc.name}: {s['steps_completed']} steps"
          + (f", FELL in step {s['fell_in_step']}: {s['fall_reason']}" if s["fell"] else ""))
    mte = s["mean_tracking_error"]
    over = (f" over the {s['steps_completed']} completed steps (not comparable with the "
            "thesis: the run fell)" if s["fell"] else
            "" if s["thesis_mean_tracking_error"] is None else
            f" (thesis: {s['thesis_mean_tracking_error']})")
    print(f"  mean tracking error {mte if mte is None else f'{mte:.4f}'} rad{over}, "
          f"energy {s['energy_consumed']:.1f} J, real-time factor {s['realtime_factor']:.0f}; "
          f"results in {out}/")
    from gaitopt.app.results import stance_line
    print("  " + stance_line(s))
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    from gaitopt.control import Uncertainty, load_controller
    from gaitopt.app.workflows import load_reference_gait, run_compare
    specs = [load_controller(resolve(c, "controllers")) for c in args.controllers]
    cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    if not cases:
        raise SpecError(f"no uncertainty case in {args.cases!r}; expected e.g. none,40,200",
                        key="--cases")
    for c in cases:
        Uncertainty.case(c)
    settings, steps = simulation_settings(args), requested_steps(args)
    out = io.check_output_location(args.out)
    progress = Progress(args.quiet)
    gait = load_reference_gait(resolve(args.gait, "problems"), progress)
    check_controller_gait(specs, gait, args.gait)
    with io.result_folder(out) as tmp:
        s = run_compare(specs, gait, cases, tmp, steps, settings, progress)
    warn_reference_contact(gait, settings)          # after: every controller was checked
    progress.done()
    warn_reference_summary(s)
    print(f"{'controller':<12} {'case':<6} {'steps':>5} {'mean e [rad]':>13} {'thesis':>8}  fall")
    for r in s["rows"]:
        mte = r["mean_tracking_error"]
        shown = (f"fell in step {r['fell_in_step']}" if r["fell"] else
                 '-' if mte is None else f"{mte:.4f}")
        print(f"{r['controller']:<12} {r['uncertainty']:<6} {r['steps_completed']:5d} "
              f"{shown:>13} {r['thesis_mean_tracking_error'] or '-':>8}  {r['fall_reason']}")
    print(f"results in {out}/")
    return 0


def cmd_stability(args: argparse.Namespace) -> int:
    from gaitopt.control import load_controller
    from gaitopt.app.workflows import load_reference_gait, run_stability
    spec = load_controller(resolve(args.controller, "controllers"))
    unc = requested_uncertainty(args, spec)
    settings = simulation_settings(args)
    requested_steps(args)                          # checked, though the step map needs none
    out = io.check_output_location(args.out)
    progress = Progress(args.quiet)
    if cycle_sim.stability_cycle(spec, args.gait, unc, out, settings, progress):
        return 0
    gait = load_reference_gait(resolve(args.gait, "problems"), progress)
    check_controller_gait([spec], gait, args.gait)
    with io.result_folder(out) as tmp:
        res, s = run_stability(spec, gait, unc, tmp, settings,
                               before_walk=lambda: warn_reference_contact(gait, settings))
    progress.done()
    mult = ", ".join(f"{abs(m):.3g}" for m in res.multipliers[:4])
    print(f"{spec.name} under uncertainty {unc.name}: fixed point found in "
          f"{res.newton_iterations} Newton steps (residual {res.fixed_point_residual:.1e}); "
          f"{'STABLE' if res.stable else 'UNSTABLE'}, spectral radius "
          f"{res.spectral_radius:.4g} (|multipliers| {mult}, ...)")
    print(f"  step period {res.step_period:.4f} s, step length {res.step_length:.4f} m, "
          f"{res.distance_from_reference:.2e} from the reference's start; "
          f"{res.wall_time_s:.2f} s; results in {out}/")
    from gaitopt.app.results import fd_check_text
    print("  " + fd_check_text(res))
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from gaitopt.core.codegen import export_functions
    from gaitopt.control import control_law, load_controller
    from gaitopt.model.biped import BipedModel
    spec = load_controller(resolve(args.controller, "controllers"))
    out = io.check_output_location(args.out)
    u = spec.uncertainty
    est = BipedModel(BipedModel().params.scaled(u.e_m, u.e_I, u.e_l, u.e_d))
    eta = None
    if spec.kind == "smc":
        if isinstance(spec.eta, str):
            raise SpecError('eta = "auto" needs a reference gait; give numbers to export',
                            source=args.controller, key="controller.eta")
        eta = spec.eta
    law = control_law(spec, est, eta)
    with io.result_folder(out) as tmp:
        paths = [out / p.name for p in export_functions([law], f"gaitopt_{spec.kind}", tmp)]
    print(f"wrote {', '.join(str(p) for p in paths)}")
    print(f"  {law.name()}: {law}")
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    import time
    from gaitopt.app.reproduce import run_reproduce, select_stages
    only = None if args.only is None else args.only.split(",")
    select_stages(only)                       # an unknown section is refused before any work
    out = io.check_output_location(args.out)
    progress = Progress(args.quiet, interval=0.0)
    t0 = time.perf_counter()
    with io.result_folder(out) as tmp:
        run_reproduce(tmp, quick=args.quick, progress=progress, only=only)
    progress.done()
    print(f"report: {out}/index.html and {out}/REPORT.md ({time.perf_counter() - t0:.0f} s)")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from gaitopt.app.bench import format_table, run_bench
    from gaitopt.app import io
    if args.out:
        io.check_output_file(args.out)             # before the minutes of timing
    progress = Progress(args.quiet, interval=0.0)
    result = run_bench(progress)
    progress.done()
    print(format_table(result))
    if args.out:
        io.write_json(Path(args.out), result)
        print(f"wrote {args.out}")
    return 0
