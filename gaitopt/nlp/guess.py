"""Initial guesses for the periodic-gait NLP: the one place that builds first iterates.

Three sources, named by ``[nlp.initial_guess] source`` (schema: ``problems/README.md``):

``interpolate``
    a heel-strike posture for the step length and its relabelled mirror (eq. 2.47),
    linear in time, with a swing-knee bump that lifts the foot;
``design``
    the step designed from the constraint functions (ch. 3) of another problem file,
    resampled onto the mesh;
``file``
    a saved ``gait.npz`` or result folder, resampled onto the mesh.

In every case the torques come from inverse dynamics (eq. 2.19) and the impact
variables from the impact map (eq. 2.46) at the last point, so the first iterate
satisfies the dynamics and the impact equations.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import brentq, fsolve

from gaitopt.core.errors import SolverError, SpecError
from gaitopt.core.gait import Gait
from gaitopt.core.gait_file import read_gait
from gaitopt.design import design_gait
from gaitopt.hzd.virtual_constraints import fit_bezier
from gaitopt.model.biped import BipedModel


def heel_strike_posture(model: BipedModel, step_length: float, knee: float = 0.1) -> np.ndarray:
    """A posture with the swing foot on the ground ``step_length`` ahead, torso erect, stance
    knee ``knee``, hip midway between the feet."""
    l1, l2 = model.params.l[0], model.params.l[1]
    half = 0.5 * step_length
    if half >= 0.98 * (l1 + l2):
        raise SolverError(f"step length {step_length} m is longer than the legs can reach")
    q0 = brentq(lambda a: l1 * np.sin(a) + l2 * np.sin(a - knee) - half, -1.5, 1.5)
    q = np.array([q0, knee, q0 - knee, 0.0, knee])

    def foot_err(v):
        qq = q.copy()
        qq[3], qq[4] = v
        return np.array(model.swing_foot(qq)).ravel() - [step_length, 0.0]
    q34, info, ier, _ = fsolve(foot_err, [2 * q0 - knee, knee], full_output=True)
    q[3], q[4] = q34
    if ier != 1 or np.abs(foot_err(q34)).max() > 1e-8:
        raise SolverError(f"no posture reaches a step length of {step_length} m")
    return q


def pack_with_dynamics(nlp, period: float, q: np.ndarray, dq: np.ndarray,
                       ddq: np.ndarray, tau: np.ndarray | None = None) -> np.ndarray:
    """Decision vector from a sampled motion: the joint torques given, or by inverse
    dynamics (eq. 2.19; u = B⁻¹ τ for a chain's joints), clipped to the problem's limits,
    none at a joint without a motor (nor at the ankle if the problem has none); impact
    variables from the impact map at the last point."""
    m, spec = nlp.model, nlp.spec
    if tau is None:
        tau = np.array(m.inverse_dynamics(q.T, dq.T, ddq.T)).T
        B = np.asarray(m.joint_matrix)
        if not np.array_equal(B, np.eye(m.n)):
            tau = np.linalg.solve(B, tau.T).T
    tau = np.clip(np.array(tau, float), -spec.torque_max, spec.torque_max)
    idle = [j for j, on in enumerate(m.actuated) if not on] + ([0] if not spec.ankle_torque
                                                               else [])
    tau[:, idle] = 0.0
    dq_plus, F, v_old = (np.array(v).ravel() for v in m.impact_full(q[-1], dq[-1]))
    params = None
    if getattr(nlp, "vc", None) is not None:         # HZD: Bezier fitted to the motion
        theta = np.array(nlp.vc.phase(q.T)).ravel()
        s = (theta - theta[0]) / (theta[-1] - theta[0])
        phi = np.array(m.joint_angles(q.T)).T          # the joints' angles (five-link: q)
        params = fit_bezier(s, phi[:, 1:], nlp.vc.degree).ravel(order="F")
    return nlp.layout.pack(period, q, dq, ddq, tau, np.r_[m.M @ dq_plus, v_old], F,
                           params=params)


def interpolated_guess(nlp, step_length: float, period: float) -> np.ndarray:
    """A posture for the step length and its relabelled mirror, linear in time, with a
    swing-knee bump that lifts the foot."""
    m = nlp.model
    reach = 1.6 * m.params.leg_length          # an unreachable target still gets a guess
    q_T = heel_strike_posture(m, min(step_length, reach))
    q_0 = m.R @ q_T
    s = nlp.layout.point_fractions()[:, None]
    bump = np.array([0, 0, 0, 0.2, 0.5])          # lift the swing foot mid-step
    w = np.pi / period
    q = q_0 + s * (q_T - q_0) + np.sin(np.pi * s) * bump
    dq = (q_T - q_0) / period + w * np.cos(np.pi * s) * bump
    ddq = -w * w * np.sin(np.pi * s) * bump
    return pack_with_dynamics(nlp, period, q, dq, ddq)


def guess_from_gait(nlp, gait: Gait, period: float | None = None) -> np.ndarray:
    """Resample a Gait (DAE design or saved file) onto the mesh, time-scaled to ``period``."""
    T = period or gait.step_period
    t = nlp.layout.point_fractions() * gait.step_period
    q, dq, ddq = gait.sample(t)
    scale = gait.step_period / T
    return pack_with_dynamics(nlp, T, q, dq * scale, ddq * scale ** 2)


def nominal_targets(spec) -> tuple[float, float]:
    """(step length, period) of a problem's interpolated initial guess."""
    n = spec.nlp
    T = n.guess.period
    speed = n.speed if n.speed is not None else (spec.design.speed if spec.design else None)
    if n.step_length is not None:
        L = n.step_length
        if speed is not None:
            T = L / speed
    else:
        L = speed * T
    return L, T


def initial_guess(nlp, spec) -> np.ndarray:
    """The first iterate named by the problem's ``[nlp.initial_guess]``."""
    g = spec.nlp.guess
    if g.source == "interpolate":
        return interpolated_guess(nlp, *nominal_targets(spec))
    if g.source == "file":
        try:
            gait = read_gait(g.file)
        except SpecError as exc:
            raise SpecError(f"initial-guess gait {g.file}: {exc.detail}", source=spec.source,
                            key="nlp.initial_guess.file") from None
        made_with = gait.info.get("params")
        if made_with is not None and made_with != nlp.model.params.as_dict() \
                and not g.allow_other_params:
            raise SpecError(f"the gait {g.file} was made with other model parameters than "
                            "this problem's; set nlp.initial_guess.allow_other_params = true "
                            "to use it anyway", source=spec.source,
                            key="nlp.initial_guess.file")
        return guess_from_gait(nlp, gait)
    dspec = g.design_problem                    # resolved when the problem file was read
    gait = design_gait(dspec, BipedModel(dspec.params))
    if not gait.completed:
        raise SpecError(f"the designed gait of {g.problem} did not complete a step "
                        f"({gait.reason})", source=spec.source, key="nlp.initial_guess.problem")
    return guess_from_gait(nlp, gait)
