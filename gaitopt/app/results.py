"""Summaries of results as plain dictionaries (the keys of ``summary.json`` are a public
contract: add keys, never rename them)."""
from __future__ import annotations

from typing import Any

import numpy as np

from gaitopt.nlp.bounds import active_bounds

from gaitopt.control.laws import reference_ground_contact
from gaitopt.core.gait import Gait
from gaitopt.model.biped import BipedModel


def gait_summary(gait: Gait, model: BipedModel) -> dict[str, Any]:
    """``summary.json`` of ``gaitopt design`` (issue contract keys first)."""
    R = model.R
    hs = gait.heel_strike
    out: dict[str, Any] = {
        "status": gait.status,
        "step_period": gait.step_period,
        "q_start": gait.q_start,
        "q_end": gait.q_end,
        "q_end_relabelled": gait.q_end_relabelled(R),
        "repeatability_error": gait.repeatability_error(R),
        "swing_knee_min": gait.swing_knee_min,
        "foot_clearance_max": gait.foot_clearance_max,
        "energy_start": float(gait.V[0]),
        "energy_end": float(gait.V[-1]),
        "injections": [{"t": i.t, "dV": i.dV} for i in gait.injections],
        "constraint_residual_max": gait.residual_max,
        "wall_time_s": gait.info.get("wall_time_s"),
        # further figures
        "reason": gait.reason,
        "completed": gait.completed,
        "energy_input": gait.energy_input,
        "energy_input_start": sum(i.dV for i in gait.injections if i.kind == "start"),
        "energy_input_mid_step": sum(i.dV for i in gait.injections if i.kind != "start"),
        "injection_count": len(gait.injections),
        "velocity_repeatability_error": gait.velocity_repeatability_error(),
        "stance_knee_min": gait.stance_knee_min,
        "step_length": gait.step_length,
        "average_speed": (gait.step_length / gait.step_period) if gait.step_period > 0 else None,
    }
    if hs is not None:
        out["heel_strike"] = {"t": hs.t, "q": hs.q, "dq_minus": hs.dq_minus,
                              "dq_plus": hs.dq_plus, "q_next": hs.q_next,
                              "dq_next": hs.dq_next, "impulse": hs.impulse,
                              "old_stance_foot_vy": hs.old_stance_foot_vy,
                              "impact_physical": hs.physical, "impact_reason": hs.reason}
    if "start_energy_scan" in gait.info:
        out["start_energy"] = gait.info.get("start_energy")
        out["start_energy_scan"] = gait.info["start_energy_scan"]
    if "monitor" in gait.info:
        mon = np.abs(np.asarray(gait.info["monitor"]))
        out["monitor_min"] = float(np.nanmin(mon[1:])) if mon.size > 1 else None
    return out


def injection_table(gait: Gait) -> list[dict[str, Any]]:
    """Every injection, for the CSV next to the gait."""
    return [inj.as_dict() for inj in gait.injections]


def energy_input_windows(t: np.ndarray, tau: np.ndarray, dq: np.ndarray,
                         min_share: float = 0.01) -> dict[str, Any]:
    """Where the mechanical energy V goes in: the windows of positive power dV/dt = τ·dq.

    ``t`` (n,), ``tau`` and ``dq`` (n, 5) on a fine grid.  Returns the total positive input
    ∫max(dV/dt, 0) dt (trapezoidal), the removed energy, and every window carrying at least
    ``min_share`` of the input, with its times, energy, peak power and the net work of each
    joint in it (which sums to the window's energy).
    """
    jp = np.asarray(tau) * np.asarray(dq)
    P = jp.sum(axis=1)
    pos = np.maximum(P, 0.0)
    trap = lambda y, x: float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x)))
    total_in = trap(pos, t)
    removed = trap(np.maximum(-P, 0.0), t)
    windows, k, n = [], 0, len(t)
    while k < n:
        if P[k] <= 0:
            k += 1
            continue
        a = k
        while k < n and P[k] > 0:
            k += 1
        i0, i1 = max(a - 1, 0), min(k, n - 1)       # include the zero crossings' neighbours
        e = trap(pos[i0:i1 + 1], t[i0:i1 + 1])
        if total_in > 0 and e >= min_share * total_in:
            windows.append({"t_start": float(t[a]), "t_end": float(t[k - 1]), "energy": e,
                            "peak_power": float(P[a:k].max()),
                            "joint_work": [trap(jp[i0:i1 + 1, j], t[i0:i1 + 1])
                                           for j in range(jp.shape[1])]})
    return {"positive_input": total_in, "removed": removed, "windows": windows,
            "in_listed_windows": float(sum(w["energy"] for w in windows))}


def nlp_summary(res, nlp, spec) -> dict[str, Any]:
    """``summary.json`` of ``gaitopt optimize`` (issue contract keys first)."""
    g, v = res.gait, res.verification
    m = nlp.model
    terms = nlp.objective_terms(res.w)
    L = g.step_length
    pos_work = terms["positive_work"]
    ipopt_ok = res.ipopt_converged
    status = "solved" if res.success else ("verification_failed" if ipopt_ok else "failed")
    power = np.sum(g.tau * g.dq, axis=1)
    return {
        "status": status,
        "ipopt_status": res.ipopt_status,
        "iterations": res.iterations,
        "objective": res.objective,
        "step_period": g.step_period,
        "step_length": L,
        "speed": L / g.step_period,
        "periodicity_error": v.periodicity_error,
        "dynamics_residual_max": v.dynamics_residual_max,
        "knee_min": v.knee_min,
        "foot_height_min": v.foot_height_min,
        "friction_ratio_max": v.friction_ratio_max,
        "impulse_normal": v.impulse_normal,
        "cost_of_transport": pos_work / (m.params.total_mass * m.params.g * max(L, 1e-9)),
        "build_time_s": res.build_time_s,
        "solve_time_s": res.solve_time_s,
        # further figures
        "kind": nlp.kind,
        "verification_failures": list(v.failures),
        "worst_constraint": {"name": res.worst_constraint[0],
                             "violation": res.worst_constraint[1]},
        "objective_terms": terms,
        "positive_work": pos_work,
        "energy_input": pos_work,
        "peak_power": float(power.max()),
        "old_stance_foot_vy": v.old_stance_foot_vy,
        "compiled": nlp.compiled,
        "mesh": {"intervals": nlp.layout.n_intervals, "scheme": nlp.layout.scheme,
                 "points": nlp.layout.n_points},
        "targets": res.targets,
        "q_start": g.q[0], "dq_start": g.dq[0], "q_end": g.q[-1], "dq_end": g.dq[-1],
        "energy_rate_abs_max": float(np.abs(power).max()),
        "energy_input_windows": energy_input_windows(
            g.info["t_fine"], g.info["tau_fine"], g.info["dq_fine"]),
        "active_bounds": active_bounds(nlp.spec, g),
        **hzd_summary(g, m),
    }


def hzd_summary(gait: Gait, model: BipedModel) -> dict[str, Any]:
    """An HZD gait's keys of ``summary.json``: the Bezier coefficients (rows q1..q4), the
    phase range, the restricted Poincaré map's slope and fixed point (ζ = ½ θ̇² just after
    impact), and the checks on the virtual constraints ({} for other gaits)."""
    h = gait.info.get("hzd")
    if h is None:
        return {}
    from gaitopt.core.errors import SolverError
    from gaitopt.hzd.restricted_map import restricted_map_of_gait
    try:
        r = restricted_map_of_gait(model, gait).as_dict()
    except SolverError as exc:
        r = {"slope": None, "fixed_point": None, "failure": str(exc)}
    return {"bezier_coefficients": np.asarray(h["alpha"]).tolist(),
            "theta_plus": h["theta_plus"], "theta_minus": h["theta_minus"],
            "restricted_map_slope": r["slope"], "restricted_map_fixed_point": r["fixed_point"],
            "restricted_map": r,
            "hzd_checks": {k: h[k] for k in ("y_max", "dy_max", "y_plus_max", "dy_plus_max",
                                              "tau0_max", "decoupling_condition_max")
                           if k in h},
            "bezier_degree": h["degree"]}


# ---------------------------------------------------------------- control
THESIS_TRACKING = {"ctc": {"none": 0.0331, "40": 0.0386, "200": 0.049},
                   "smc": {"none": 0.018, "40": 0.0195, "200": 0.037}}


def robot_record(model) -> dict:
    """The robot a run walked, as plain data: the five-link robot's parameters (m, I, l, d,
    g), or a chain's model-file record."""
    return model.params.as_dict() if isinstance(model, BipedModel) else model.spec.as_dict()


def sim_summary(sim, spec, closed_loop) -> dict:
    m = sim.metrics
    thesis = (THESIS_TRACKING.get(spec.kind, {}).get(sim.uncertainty.name)
              if isinstance(closed_loop.model, BipedModel) else None)   # the thesis robot only
    return {
        "controller": spec.name,
        "uncertainty": sim.uncertainty.as_dict(),
        "steps_completed": sim.steps_completed,
        "fell": sim.fell,
        "fall_reason": sim.fall_reason,
        "metrics_valid": m["metrics_valid"],
        "fell_in_step": m["fell_in_step"],
        "mean_tracking_error": m["mean_tracking_error"],
        "rms_tracking_error": m["rms_tracking_error"],
        "peak_torque": m["peak_torque"],
        "energy_consumed": m["energy_consumed"],
        "step_periods": m["step_periods"],
        "wall_time_s": sim.wall_time_s,
        "realtime_factor": m["realtime_factor"],
        # further figures
        "kind": spec.kind,
        "lambda": spec.lam,
        "alpha": closed_loop.spec.alpha if spec.kind == "smc" else None,
        "eta": None if sim.eta is None else list(sim.eta),
        "sampling_margin": None if closed_loop.sampling_margin is None
        else closed_loop.sampling_margin["margin"],
        "sampling_spectral_radius": None if closed_loop.sampling_margin is None
        else closed_loop.sampling_margin["spectral_radius"],
        "smc_design": None if closed_loop.smc_design is None
        else closed_loop.smc_design.as_dict(),
        "heel_strikes": [{"t": c.t, "x": c.foot_x, "impulse": list(c.impulse),
                          "friction_ratio": c.friction_ratio} for c in sim.heel_strikes],
        "scuff": None if sim.contact is None else {
            "t": sim.contact.t, "x": sim.contact.foot_x, "why": sim.contact.why,
            "impulse": list(sim.contact.impulse)},
        "control_period": spec.control_period,
        "mean_tracking_error_per_step": m["mean_tracking_error_per_step"],
        "max_tracking_error": m["max_tracking_error"],
        "heel_strike_state_change": m["heel_strike_state_change"],
        "stance_normal_force_min": m["stance_normal_force_min"],
        "stance_friction_ratio_max": m["stance_friction_ratio_max"],
        "stance_contact": m["stance_contact"],
        "stance_foot": m["stance_foot"],
        "swing_foot": ("passes_through" if closed_loop.through_least is not None
                       else "clears"),
        "exclude_after_switch_s": m["exclude_after_switch_s"],
        "compiled": sim.compiled,
        "reference_period": closed_loop.gait.step_period,
        "thesis_mean_tracking_error": thesis,
        "reference_ground_contact": reference_ground_contact(
            closed_loop.gait, closed_loop.model, stairs=closed_loop.stairs),
        "model_params": robot_record(closed_loop.model),
        "robot": {"name": closed_loop.model.name, "n": closed_loop.model.n,
                  "coordinates": list(closed_loop.model.coordinate_names)},
        "sample": None if spec.sample is None else spec.sample.as_table(),
        "slope": closed_loop.model.slope,
        "stairs": None if sim.stairs is None else {
            **sim.stairs.as_dict(), "stairs_walked": m["stairs_walked"],
            "height_change": m["height_change"],
            "stance_positions": sim.stance_positions.tolist()},
    }


def stance_line(summary: dict) -> str:
    """The stance foot's contact over the walk, in one line (every RK4 step checked)."""
    c = summary["stance_contact"]
    line = (f"stance foot: least normal force {summary['stance_normal_force_min']:.1f} N, "
            f"largest |F_t| / F_n {summary['stance_friction_ratio_max']:.2f} (μ = "
            f"{c['friction']:g})")
    if summary["stance_foot"] == "pinned" and (c["slip_periods"] or c["lift_periods"]):
        line += (f"; pinned, it would have slipped in {c['slip_periods']} and lifted in "
                 f"{c['lift_periods']} control periods (first at t = "
                 f"{min(v for v in (c['first_slip_t'], c['first_lift_t']) if v is not None):.3f} s)")
    return line


def fd_check_text(res) -> str:
    """The sensitivity Jacobian against central differences, in words that mean something
    for any Jacobian: the disagreement beside the Jacobian's scale."""
    if res.fd_check_absolute_error is None:
        return "Jacobian by sensitivities (not checked against differences)"
    head = (f"Jacobian by sensitivities, largest entry {res.fd_check_scale:.2g}; central "
            f"differences (step {res.fd_step:g}) differ by at most "
            f"{res.fd_check_absolute_error:.1e}")
    if res.fd_check_resolved:
        return head + f" ({res.fd_check_relative_error:.1e} of the largest entry)"
    if "fd_recheck_step" in res.extra:
        ex = res.extra
        return head + (f": P has a kink within that step (a heel strike crossing a "
                       f"control-period boundary, where the held torque jumps); at step "
                       f"{ex['fd_recheck_step']:g} they differ by "
                       f"{ex['fd_recheck_absolute_error']:.1e} "
                       f"({ex['fd_recheck_relative_error']:.1e} of the largest entry)")
    return head + (": the Jacobian is below what differences of that step resolve, so "
                   "they neither confirm nor contradict it")
