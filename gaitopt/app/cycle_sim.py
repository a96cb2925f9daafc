"""``gaitopt simulate CONTROLLER --gait CYCLE.toml``: the hybrid closed loop over a cycle
of domains (:mod:`gaitopt.control.cycle_loop`) from a kind "cycle" problem file.

The problem is solved first (as ``gaitopt optimize`` would; a failed or unverified solve
is refused), then run for ``--steps`` cycles.  Writes ``summary.json`` (the keys of the
walking ``simulate`` that apply: ``controller``, ``uncertainty``, ``steps_completed``,
``fell``, ``fell_in_step``, ``fall_reason``, ``mean_tracking_error``, ``metrics_valid``,
``realtime_factor``, ``simulated_time_s``; and ``transitions``: [{t, from, to, kind,
step, impulse or force, feet_velocity}]), ``run.npz`` (t, z, dz, u, domain, error) and
``run.png`` (the domains on the time axis, the feet's heights and the tracking error) and
with ``--gif`` ``run.gif`` (the first seconds in real time, the flight visible).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from gaitopt.app import io
from gaitopt.core.errors import SolverError

COLOURS = ("#4c72b0", "#dd8452", "#55a868", "#c44e52", "#8172b3")


def solve_reference(path: str, progress=None):
    """The robot, the cycle's NLP and its :class:`CycleGait` from a cycle problem file."""
    from gaitopt.app.cycle import cycle_robot, load_cycle
    from gaitopt.nlp.cycle_export import cycle_gait
    from gaitopt.nlp.cycle_solve import solve_cycle
    spec = load_cycle(path)
    robot = cycle_robot(spec)
    nlp, res = solve_cycle(robot, spec, progress)
    s = res.summary
    if s["status"] != "solved":
        why = ", ".join(s["verification_failures"]) or s["worst_constraint"]
        raise SolverError(f"{path}: the reference cycle is {s['status']} (Ipopt "
                          f"{s['ipopt_status']}; {why}); no closed loop on it")
    return robot, nlp, cycle_gait(nlp, res.solution)


def run_cycle_simulation(spec, gait_path: str, uncertainty, out: Path, steps, settings,
                         progress=None, gif: bool = False) -> dict:
    """Solve the cycle, run the loop, write the folder's files; the summary."""
    from gaitopt.control.cycle_loop import CycleLoop
    robot, nlp, gait = solve_reference(gait_path, progress)
    loop = CycleLoop(robot, spec, gait, uncertainty, settings)
    if progress:
        progress(f"closed loop built in {loop.build_time_s:.2f} s "
                 f"({'compiled C' if loop.compiled else 'in-process'})")
    run = loop.run(steps)
    s = {"kind": "cycle", "controller": spec.name, "controller_kind": spec.kind,
         "uncertainty": loop.uncertainty.as_dict(), "gait": str(gait_path),
         "robot": robot.name, "domains": [d.name for d in gait.domains],
         "steps_requested": steps if steps is not None else settings.steps,
         "steps_completed": run.steps_completed, "fell": run.fell,
         "fell_in_step": run.fall_step, "fall_reason": run.fall_reason,
         "metrics_valid": not run.fell, "mean_tracking_error": run.mean_tracking_error,
         "tracking_error_definition": "mean over the completed cycles' control periods "
                                      "of the 1-norm of the current domain's outputs' "
                                      "errors [rad] (eq. 5.1's norm)",
         "realtime_factor": run.realtime_factor, "simulated_time_s": run.simulated_time_s,
         "wall_time_s": run.wall_time_s, "build_time_s": loop.build_time_s,
         "control_period": spec.control_period, "substeps": loop.substeps,
         "friction": settings.friction, "reference_speed": gait.speed,
         "reference_period": gait.period,
         "eta": None if loop.eta is None else np.asarray(loop.eta).tolist(),
         "transitions": list(run.transitions)}
    if run.steps_completed:
        starts = np.array([z[loop.plant.n] for z, _ in run.cycle_starts])
        s["distance"] = float(starts[-1] - starts[0])
        s["mean_speed"] = float(s["distance"] / run.transitions[-1]["t"]) if \
            run.transitions else None
    io.write_npz(out / "run.npz", t=run.t, z=run.z, dz=run.dz, u=run.u, domain=run.domain,
                 error=run.error)
    io.save_figure(run_figure(loop, run, f"{spec.name} on {gait.name}"), out / "run.png")
    if gif:
        run_animation(loop, run, out / "run.gif", f"{spec.name} on {gait.name}")
    io.write_json(out / "summary.json", s)
    return s


def run_figure(loop, run, title: str):
    """Domains on the time axis (coloured bands), both feet's heights (by body: foot A is
    the first domain's stance foot) and the tracking error."""
    from matplotlib.figure import Figure
    fig = Figure(figsize=(9, 5.5))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    fm, names = loop.plant, [d.name for d in loop.gait.domains]
    if len(run.t):
        P = np.array(fm.feet.map(len(run.t))(run.z.T)).reshape(2, 2, -1, order="F")
        swaps = np.zeros(len(run.t), int)
        k = 0
        for tr in run.transitions:
            d = next(x for x in loop.gait.domains if x.name == tr["from"])
            if d.relabel:
                k += 1
            swaps[run.t >= tr["t"]] = k
        flip = swaps % 2 == 1
        a = np.where(flip, P[1, 1], P[1, 0])
        b = np.where(flip, P[1, 0], P[1, 1])
        ax1.plot(run.t, 100 * a, color="k", lw=1.2, label="foot A")
        ax1.plot(run.t, 100 * b, color="0.5", lw=1.2, label="foot B")
        edges = np.r_[0, np.nonzero(np.diff(run.domain))[0] + 1, len(run.t)]
        for lo, hi in zip(edges[:-1], edges[1:]):
            i = int(run.domain[lo])
            for ax in (ax1, ax2):
                ax.axvspan(run.t[lo], run.t[hi - 1], color=COLOURS[i % len(COLOURS)],
                           alpha=0.15, lw=0)
        ax2.plot(run.t, run.error, color="C3", lw=1)
    for i, nm in enumerate(names):
        ax1.plot([], [], color=COLOURS[i % len(COLOURS)], alpha=0.4, lw=6, label=nm)
    ax1.set_ylabel("foot height [cm]")
    ax1.legend(loc="upper right", fontsize=8, ncol=2)
    ax2.set_ylabel("Σ|output error| [rad]")
    ax2.set_xlabel("time [s]")
    fell = f" — FELL: {run.fall_reason}" if run.fell else ""
    ax1.set_title(f"{title}: {run.steps_completed} steps{fell}", fontsize=9)
    fig.tight_layout()
    return fig


def simulate_cycle(spec, gait_path, uncertainty, out: Path, steps, settings,
                   progress, gif: bool = False) -> bool:
    """``simulate``'s branch for a cycle problem (``gait_path``: ``--gait``, a file or a
    built-in name; False: the gait is not a cycle problem)."""
    from gaitopt.app.cycle import is_cycle_problem
    from gaitopt.app.examples import resolve
    gait_path = str(resolve(gait_path, "problems"))
    if not (gait_path.endswith(".toml") and is_cycle_problem(gait_path)):
        return False
    with io.result_folder(out) as tmp:
        s = run_cycle_simulation(spec, gait_path, uncertainty, tmp, steps, settings,
                                 progress, gif)
    progress.done()
    print_run(s, out)
    return True


def stability_cycle(spec, gait_path, uncertainty, out: Path, settings, progress) -> bool:
    """``stability``'s branch for a cycle problem: the fixed point and multipliers of the
    cycle's map (:mod:`gaitopt.analysis.cycle_map`) into ``summary.json`` and
    ``stability.npz`` (False: the gait is not a cycle problem)."""
    from gaitopt.analysis.cycle_map import analyse_cycle
    from gaitopt.app.cycle import is_cycle_problem
    from gaitopt.app.examples import resolve
    from gaitopt.control.cycle_loop import CycleLoop
    gait_path = str(resolve(gait_path, "problems"))
    if not (gait_path.endswith(".toml") and is_cycle_problem(gait_path)):
        return False
    robot, nlp, gait = solve_reference(gait_path, progress)
    loop = CycleLoop(robot, spec, gait, uncertainty, settings)
    res = analyse_cycle(loop)
    s = {"kind": "cycle", "controller": spec.name, "uncertainty": loop.uncertainty.as_dict(),
         "gait": gait_path, "robot": robot.name,
         "fixed_point": res.fixed_point.tolist(),
         "fixed_point_residual": res.fixed_point_residual,
         "multipliers": [[float(m.real), float(m.imag)] for m in res.multipliers],
         "multiplier_moduli": np.abs(res.multipliers).tolist(),
         "spectral_radius": res.spectral_radius, "stable": res.stable,
         "newton_iterations": res.newton_iterations,
         "newton_residuals": list(res.newton_residuals),
         "fd_check_relative_error": res.fd_check_relative_error,
         "fd_check_absolute_error": res.fd_check_absolute_error, "fd_step": res.fd_step,
         "cycle_period": res.cycle_period, "step_length": res.step_length,
         "section": "the first domain's start (after the cycle's last reset): the robot's "
                    "coordinates and rates, the base on the ground at rest",
         "wall_time_s": res.wall_time_s}
    with io.result_folder(out) as tmp:
        io.write_npz(tmp / "stability.npz", jacobian=res.jacobian,
                     fixed_point=res.fixed_point, multipliers=res.multipliers)
        io.write_json(tmp / "summary.json", s)
    progress.done()
    mods = ", ".join(f"{m:.3g}" for m in np.abs(res.multipliers)[:4])
    print(f"{spec.name} on {gait.name}: fixed point in {res.newton_iterations} Newton steps "
          f"(residual {res.fixed_point_residual:.1e}); "
          f"{'STABLE' if res.stable else 'UNSTABLE'}, spectral radius "
          f"{res.spectral_radius:.4g} (|multipliers| {mods}, ...)")
    print(f"  cycle {res.cycle_period:.4f} s, step {res.step_length:.4f} m; sensitivities "
          f"against central differences (step {res.fd_step:g}): error "
          f"{res.fd_check_absolute_error:.1e} (relative {res.fd_check_relative_error:.1e}); "
          f"{res.wall_time_s:.2f} s; results in {out}/")
    return True


def print_run(s: dict, out) -> None:
    """The run's lines on the terminal."""
    fell = f", FELL in step {s['fell_in_step']}: {s['fall_reason']}" if s["fell"] else ""
    print(f"{s['controller']} under uncertainty {s['uncertainty']['name']} on {s['gait']}: "
          f"{s['steps_completed']} of {s['steps_requested']} steps{fell}")
    mte = s["mean_tracking_error"]
    kinds = {}
    for tr in s["transitions"]:
        kinds[tr["kind"]] = kinds.get(tr["kind"], 0) + 1
    print(f"  mean tracking error {'-' if mte is None else f'{mte:.4f}'} rad"
          f"{' (of the completed steps)' if s['fell'] else ''}, transitions "
          + ", ".join(f"{v} {k}" for k, v in kinds.items())
          + f", real-time factor {s['realtime_factor']:.0f}; results in {out}/")


def run_animation(loop, run, path: Path, title: str, seconds: float = 3.0,
                  fps: int = 25) -> None:
    """The run's first ``seconds`` as an animated GIF in real time (Pillow writer): the
    robot in the world frame from the plant's own states, the domain's name on every frame
    (in flight both feet are off the ground)."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    from gaitopt.app.cycle_plots import animation_axes, leg_points
    robot, names = loop.robot, [d.name for d in loop.gait.domains]
    end = min(seconds, run.simulated_time_s)
    frames = [float(tt) for tt in np.arange(0.0, end, 1.0 / fps)] or [0.0]
    fig, ax, stance, swing, label = animation_axes(title)
    legs = leg_points(robot)

    def draw(tt):
        i = min(int(np.searchsorted(run.t, tt)), len(run.t) - 1) if len(run.t) else 0
        z = run.z[i] if len(run.t) else loop.gait.start_z
        P = np.array(robot.joint_positions(z[:robot.n])) + z[robot.n:, None]
        stance.set_data(P[0, legs[0]], P[1, legs[0]])
        swing.set_data(P[0, legs[1]], P[1, legs[1]])
        ax.set_xlim(P[0].mean() - 1.5, P[0].mean() + 1.5)
        dom = names[int(run.domain[i])] if len(run.t) else names[0]
        label.set_text(f"t = {tt:.2f} s, {dom}")
        return stance, swing, label

    FuncAnimation(fig, draw, frames=frames, blit=False).save(str(path),
                                                             writer=PillowWriter(fps=fps))
