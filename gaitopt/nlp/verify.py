"""Independent verification of a solved gait: other expressions than the NLP's constraints.

The dynamics residual and the knee, foot and friction checks are evaluated on the
scheme's interpolating polynomials on a 10x finer grid; periodicity through the impact is
recomputed with the impact map (eqs. 2.46-2.47) rather than the NLP's impact equations.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gaitopt.core.gait import Gait, HeelStrike
from gaitopt.model.biped import BipedModel
from gaitopt.model.robot import Robot
from gaitopt.model.impact import impact_is_physical
from gaitopt.nlp.collocation import CollocationLayout
from gaitopt.nlp.constraints import stair_ground
from gaitopt.nlp.spec import NLPSpec


@dataclass(frozen=True)
class Verification:
    """Independent checks of a solved gait (other expressions than the NLP's constraints).

    Attributes:
        dynamics_residual_max: max |D ddq + h + G - tau| on a 10x finer grid, from the
            scheme's interpolating polynomials [N m].
        periodicity_error: ||q(0) - R q(T)|| + ||dq(0) - R impact(q(T), dq(T))|| [rad, rad/s].
        knee_min: smallest knee angle (the five-link robot's q1, q4) on the fine grid [rad].
        foot_height_min: lowest swing foot on the fine grid (between the mesh points too),
            away from both ends [m]; with a clearance profile it must stay above ground.
        friction_ratio_max: worst |F_x| / F_y of the stance foot on the fine grid.
        impulse_normal: normal impulse at heel strike [N s].
        old_stance_foot_vy: old stance foot's vertical velocity after impact [m/s].
        passed: all of the above within tolerance.
        failures: what did not pass.
    """

    dynamics_residual_max: float
    periodicity_error: float
    knee_min: float
    foot_height_min: float
    friction_ratio_max: float
    impulse_normal: float
    old_stance_foot_vy: float
    passed: bool
    failures: tuple[str, ...]



def hzd_checks(m: Robot, vc, q: np.ndarray, dq: np.ndarray, alpha: np.ndarray,
               tau0: np.ndarray) -> tuple[dict, list[str]]:
    """An HZD gait's outputs: max |y|, |ẏ| at the mesh points and just after the impact
    (the impact map and relabelling applied to the last point: invariance), and τ0."""
    tr = np.array([float(vc.phase(q[0])), float(vc.phase(q[-1]))])
    y, dy = (np.array(v) for v in vc.outputs(q.T, dq.T, alpha, tr)[:2])
    q_plus, dq_plus = (np.array(v).ravel() for v in m.transition(q[-1], dq[-1]))
    yp, dyp = (np.array(v).ravel() for v in vc.outputs(q_plus, dq_plus, alpha, tr)[:2])
    A = [np.array(vc.lie(q[k], dq[k], alpha, tr)[1]) for k in range(len(q))]
    cond = max(float(np.linalg.cond(a)) for a in A)
    info = {"alpha": alpha, "theta_plus": tr[0], "theta_minus": tr[1], "degree": vc.degree,
            "y_max": float(np.abs(y).max()), "dy_max": float(np.abs(dy).max()),
            "y_plus_max": float(np.abs(yp).max()), "dy_plus_max": float(np.abs(dyp).max()),
            "tau0_max": float(np.abs(tau0).max()), "decoupling_condition_max": cond}
    failures = []
    if max(info["y_max"], info["dy_max"]) > 1e-6:
        failures.append(f"virtual constraints violated along the gait (|y| {info['y_max']:.2g}"
                        f" rad, |dy| {info['dy_max']:.2g} rad/s)")
    if max(info["y_plus_max"], info["dy_plus_max"]) > 1e-6:
        failures.append(f"the impact leaves the zero-dynamics manifold (|y+| "
                        f"{info['y_plus_max']:.2g}, |dy+| {info['dy_plus_max']:.2g})")
    if info["tau0_max"] != 0.0:
        failures.append(f"ankle torque {info['tau0_max']:.3g} N m in an HZD gait")
    if not np.isfinite(cond) or cond > 1e8:
        failures.append(f"decoupling matrix singular along the gait (cond {cond:.3g})")
    return info, failures


def verify_solution(m: Robot, L: CollocationLayout, spec: NLPSpec,
                    w: np.ndarray, vc=None) -> tuple[Gait, Verification]:
    """The solved step as a Gait, and its independent checks (by other expressions than
    the NLP's constraints: the interpolants on a 10x finer grid, the impact map); for the
    HZD kind (``vc``) also the virtual constraints along the gait and after the impact."""
    vals = L.unpack(w)
    q, dq = vals["q"], vals["dq"]
    fine = L.interpolate(vals["T"], vals, refine=10)
    qf, dqf, ddqf, tauf = (fine[k].T for k in ("q", "dq", "ddq", "tau"))
    # residual of the dynamics between the points, from the interpolants
    dyn_max = float(np.abs(np.array(m.dynamics_residual(qf, dqf, ddqf, tauf))).max())
    footf = np.array(m.swing_foot(qf))
    grff = np.array(m.stance_force(qf, dqf, ddqf))
    edge = max(2, footf.shape[1] // (10 * spec.intervals))
    ground = stair_ground(np.asarray(fine["t"]) / vals["T"], spec.step_height)  # under the foot
    foot_min = float((footf[1] - ground)[edge:-edge].min())
    fr_max = float(np.max(np.abs(grff[0]) / np.maximum(grff[1], 1e-9)))
    K = np.asarray(m.knee_matrix)
    knee_min = float((K @ qf).min()) if len(K) else float("inf")
    dq_plus, F, v_old = (np.array(v).ravel() for v in m.impact_full(q[-1], dq[-1]))
    q_next, dq_next = m.R @ q[-1], m.R @ dq_plus
    per = float(np.linalg.norm(q[0] - q_next))
    if spec.periodic_velocity:
        per += float(np.linalg.norm(dq[0] - dq_next))
    failures = []
    if dyn_max > spec.verify_residual * spec.torque_max:
        failures.append(f"dynamics residual {dyn_max:.3g} N m between mesh points "
                        f"(> {spec.verify_residual:g} x torque_max)")
    if per > 1e-6:
        failures.append(f"periodicity error {per:.3g}")
    # the physical check: no hyperextension anywhere (knee_min itself is a design margin)
    if knee_min < min(spec.knee_min, 0.0) - 1e-3:
        failures.append(f"knee hyperextended: {knee_min:.4f} rad between mesh points")
    if not spec.foot_above_ground:
        pass                       # the compass gait's convention: the foot passes through
    elif foot_min < -1e-3:
        failures.append(f"swing foot {foot_min * 1e3:.2f} mm below ground between points")
    elif spec.clearance > 0 and foot_min <= 0:
        failures.append(f"swing foot touches the ground mid-step ({foot_min * 1e3:+.3f} mm "
                        f"between mesh points) although the problem asks for "
                        f"{spec.clearance * 1e3:g} mm of clearance")
    if fr_max > spec.friction + 1e-6 or grff[1].min() < -1e-6:
        failures.append(f"stance-foot friction ratio {fr_max:.3g} (μ = {spec.friction})")
    phys, why = impact_is_physical(float(F[1]), float(v_old[1]),
                                   abs(float(F[0])) / max(float(F[1]), 1e-12),
                                   spec.friction, tol=1e-6)
    if not phys:
        failures.append(why)
    hzd = None
    if vc is not None:
        alpha = np.asarray(vals["params"], float).reshape(vc.n_outputs, vc.degree + 1,
                                                          order="F")
        hzd, more = hzd_checks(m, vc, q, dq, alpha, vals["tau"][:, 0])
        failures += more
    ver = Verification(dynamics_residual_max=dyn_max, periodicity_error=per,
                       knee_min=knee_min, foot_height_min=foot_min,
                       friction_ratio_max=fr_max, impulse_normal=float(F[1]),
                       old_stance_foot_vy=float(v_old[1]), passed=not failures,
                       failures=tuple(failures))
    hs = HeelStrike(t=vals["T"], q=q[-1], dq_minus=dq[-1], dq_plus=dq_plus, q_next=q_next,
                    dq_next=dq_next, impulse=F, old_stance_foot_vy=float(v_old[1]),
                    physical=phys, reason=why)
    info = {"t_fine": fine["t"], "q_fine": fine["q"], "dq_fine": fine["dq"],
            "ddq_fine": fine["ddq"], "tau_fine": fine["tau"],
            "V_fine": np.array(m.energy(qf, dqf)).ravel(), "grf_fine": grff.T}
    if hzd is not None:
        info["hzd"] = hzd
    if spec.step_height:
        info["step_height"] = spec.step_height
    return _as_gait(m, L, vals, hs, dyn_max, info), ver


def _as_gait(m: Robot, L: CollocationLayout, vals: dict, hs: HeelStrike,
             residual_max: float, info: dict) -> Gait:
    """The mesh-point values as a Gait (energies, foot and stance force by the model)."""
    q, dq, ddq = vals["q"], vals["dq"], vals["ddq"]
    K = np.array(m.kinetic_energy(q.T, dq.T)).ravel()
    P = np.array(m.potential_energy(q.T)).ravel()
    # the model it was made with: a closed loop on this gait then walks the same robot
    robot = ({"params": m.params.as_dict()} if isinstance(m, BipedModel)
             else {"robot_record": m.spec.as_dict()})
    info = {"grf": np.array(m.stance_force(q.T, dq.T, ddq.T)).T, **info, **robot,
            "slope": m.slope}
    return Gait(t=L.point_fractions() * vals["T"], q=q, dq=dq, ddq=ddq, tau=vals["tau"], K=K,
                P=P, V=K + P, foot=np.array(m.swing_foot(q.T)).T, heel_strike=hs,
                status="solved", reason="", source="nlp", residual_max=residual_max, info=info)
