"""The curated mutants: plausible bugs, one at a time, each with the tests that should catch it.

A mutant replaces one exact piece of code (it must occur once in its file) by a wrong one.
The classes follow issue #18: the verifier shown a bad gait, NLP options checked in the
result, parameter scaling swaps, checks that re-derive the code's own formula, constraint
functions along the designed gait, loose or vacuous checks; plus the physics core (model,
impact, relabelling), the control laws and the closed loop's contact events, the
look-ahead, stability, HZD and the passive walkers.

Why a curated list and not mutmut: mutmut's operator mutants are mostly of one kind
(a number ± 1, an operator flipped), land overwhelmingly in plotting and I/O code, and a
run over the core would take hours here because almost every mutant of the model code
forces a new C compilation; a curated list of named, realistic bugs runs in minutes and
each survivor is a sentence someone can act on.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Mutant:
    name: str
    path: str
    old: str
    new: str
    tests: tuple[str, ...]
    why: str = ""


MODEL = ("tests/test_model.py", "tests/test_impact.py")
PARAMS = ("tests/test_params.py", "tests/test_control.py")
DESIGN = ("tests/test_gait_design.py", "tests/test_lookahead.py")
NLP = ("tests/test_verifier.py", "tests/test_nlp_options.py", "tests/test_collocation.py",
       "tests/test_gait_nlp.py")
CONTROL = ("tests/test_control.py", "tests/test_contact_events.py")

MUTANTS: tuple[Mutant, ...] = (
    # ---------------------------------------------------------------- model and impact
    Mutant("kinetic_energy_no_rotation", "gaitopt/model/kinematics.py",
           "+ 0.5 * params.I[i] * dtheta[i] ** 2", "+ 0.0 * params.I[i] * dtheta[i] ** 2",
           MODEL, "link inertias left out of K (eq. 2.8)"),
    Mutant("kinetic_energy_half_mass", "gaitopt/model/kinematics.py",
           "K += 0.5 * params.m[i] * ca.dot(v, v)", "K += 0.25 * params.m[i] * ca.dot(v, v)",
           MODEL),
    Mutant("potential_energy_sign", "gaitopt/model/kinematics.py",
           "return sum(params.m[i] * params.g * coms[i][1] for i in range(5))",
           "return sum(-params.m[i] * params.g * coms[i][1] for i in range(5))", MODEL),
    Mutant("com_wrong_mass", "gaitopt/model/kinematics.py",
           "return sum(params.m[i] * coms[i] for i in range(5)) / params.total_mass",
           "return sum(params.m[0] * coms[i] for i in range(5)) / params.total_mass", MODEL),
    Mutant("relabel_wrong_row", "gaitopt/model/kinematics.py",
           "                    [0, 0, 0, -1, 0],\n                    [0, 0, -1, 0, 0],",
           "                    [0, 0, 0, 1, 0],\n                    [0, 0, -1, 0, 0],",
           MODEL, "relabel twice is no longer the identity"),
    Mutant("impact_no_contact_constraint", "gaitopt/model/impact.py",
           "kkt = ca.blockcat([[Da, -Ja.T], [Ja, ca.SX.zeros(2, 2)]])",
           "kkt = ca.blockcat([[Da, -Ja.T], [Ja, ca.SX.eye(2)]])", MODEL,
           "post-impact foot velocity no longer zero"),
    Mutant("impact_physical_sign", "gaitopt/model/impact.py",
           "if old_stance_foot_vy < -tol:", "if old_stance_foot_vy > tol:", MODEL + CONTROL),
    Mutant("impact_friction_unchecked", "gaitopt/model/impact.py",
           "friction_ratio > mu + tol:", "friction_ratio > 10 * mu + tol:",
           MODEL + ("tests/test_verifier.py",)),
    # ------------------------------------------------------------ parameter scaling
    Mutant("scaled_inertia_by_e_m", "gaitopt/model/params.py",
           "I=tuple(v * (1 + e_I) for v in self.I),", "I=tuple(v * (1 + e_m) for v in self.I),",
           PARAMS, "inertias scaled by the mass error"),
    Mutant("scaled_com_by_e_l", "gaitopt/model/params.py",
           "d=tuple(v * (1 + e_d) for v in self.d))", "d=tuple(v * (1 + e_l) for v in self.d))",
           PARAMS),
    # ------------------------------------------------------ constraint functions, DAE
    Mutant("S4_no_beta_term", "gaitopt/design/constraint_functions.py",
           "d2(S4) + alpha * d1(S4) + beta * S4 if approach", "d2(S4) + alpha * d1(S4) if approach",
           DESIGN, "issue #18: dropping β·S4 from the stabilised swing-leg row"),
    Mutant("S2_lambda_sign", "gaitopt/design/constraint_functions.py",
           "dS2 - lam * S2,", "dS2 + lam * S2,", DESIGN),
    Mutant("S1_no_alpha_term", "gaitopt/design/constraint_functions.py",
           "d2(S1) + alpha * d1(S1) + beta * S1,", "d2(S1) + beta * S1,", DESIGN),
    Mutant("S4_foot_factor", "gaitopt/design/constraint_functions.py",
           "S4 = 2 * x_c3 - x_T", "S4 = 1.9 * x_c3 - x_T", DESIGN),
    Mutant("injection_direction_not_orthogonal", "gaitopt/design/constraint_functions.py",
           "n = ca.vertcat(-g4[1], g4[0]) / ca.norm_2(g4)",
           "n = ca.vertcat(g4[1], g4[0]) / ca.norm_2(g4)", DESIGN),
    Mutant("injection_energy_formula", "gaitopt/design/dae.py",
           "u = (-sign * a + math.sqrt(max(a * a + 2 * b * energy, 0.0))) / b",
           "u = (-sign * a + math.sqrt(max(a * a + b * energy, 0.0))) / b", DESIGN,
           "issue #18: ΔV checked with the same energy function that made it"),
    Mutant("heel_strike_behind_accepted", "gaitopt/design/step_run.py",
           "        if e[0] <= 0:\n", "        if e[0] <= -1.0:\n", DESIGN),
    Mutant("lookahead_accepts_unphysical", "gaitopt/design/lookahead.py",
           'return run.status == "heel_strike" and run.heel is not None and run.heel.physical',
           'return run.status == "heel_strike" and run.heel is not None', DESIGN),
    Mutant("lookahead_finish_not_least", "gaitopt/design/lookahead.py",
           "    i = done[0]\n    if i == 0:", "    i = done[-1]\n    if i == 0:", DESIGN),
    Mutant("start_search_ignores_knee", "gaitopt/design/start_energy.py",
           "if not gait.completed or gait.swing_knee_min < 0 or not gait.heel_strike.physical:",
           "if not gait.completed or not gait.heel_strike.physical:",
           DESIGN + ("tests/test_cli_design.py",)),
    # -------------------------------------------------------------- NLP and verifier
    Mutant("verifier_knee_disabled", "gaitopt/nlp/verify.py",
           "if knee_min < min(spec.knee_min, 0.0) - 1e-3:", "if knee_min < -1e3:", NLP,
           "issue #18: the verifier is never shown a bad gait"),
    Mutant("verifier_foot_disabled", "gaitopt/nlp/verify.py",
           "if foot_min < -1e-3:", "if foot_min < -1e3:", NLP),
    Mutant("verifier_friction_disabled", "gaitopt/nlp/verify.py",
           "if fr_max > spec.friction + 1e-6 or grff[1].min() < -1e-6:",
           "if fr_max > 10 * spec.friction or grff[1].min() < -1e3:", NLP),
    Mutant("verifier_periodicity_loose", "gaitopt/nlp/verify.py",
           "if per > 1e-6:", "if per > 1e-1:", NLP),
    Mutant("verifier_impact_disabled", "gaitopt/nlp/verify.py",
           "    if not phys:\n        failures.append(why)", "    if False:\n        failures.append(why)",
           NLP),
    Mutant("verifier_residual_disabled", "gaitopt/nlp/verify.py",
           "if dyn_max > spec.verify_residual * spec.torque_max:",
           "if dyn_max > 1e3 * spec.verify_residual * spec.torque_max:", NLP),
    Mutant("nlp_speed_target_dropped", "gaitopt/nlp/constraints.py",
           'out.append(("speed", foot_x - t.p[1] * t.v["T"], 0, 0))',
           'out.append(("speed", foot_x - 0 * t.p[1] * t.v["T"], -np.inf, np.inf))', NLP),
    Mutant("nlp_step_length_offset", "gaitopt/nlp/constraints.py",
           'out.append(("step_length", foot_x - t.p[0], 0, 0))',
           'out.append(("step_length", foot_x - t.p[0], -0.01, 0.01))', NLP),
    Mutant("nlp_clearance_halved", "gaitopt/nlp/constraints.py",
           "profile = 4 * t.spec.clearance * frac * (1 - frac)",
           "profile = 2 * t.spec.clearance * frac * (1 - frac)", NLP),
    Mutant("nlp_impact_friction_one_side_loose", "gaitopt/nlp/constraints.py",
           '("impact_friction", ca.vertcat(F[0] - mu * F[1], -F[0] - mu * F[1]), -np.inf, 0)',
           '("impact_friction", ca.vertcat(F[0] - 10 * mu * F[1], -F[0] - mu * F[1]), -np.inf, 0)',
           NLP, "issue #18: loosening one side of a friction cone tenfold passes"),
    Mutant("nlp_ground_friction_one_side_loose", "gaitopt/nlp/constraints.py",
           "-grf[0, :] - mu * grf[1, :]), -np.inf, 0)]",
           "-grf[0, :] - 10 * mu * grf[1, :]), -np.inf, 0)]", NLP),
    Mutant("nlp_old_foot_may_sink", "gaitopt/nlp/constraints.py",
           '("impact_old_foot_lifts", v_old[1], 0, np.inf)',
           '("impact_old_foot_lifts", v_old[1], -1.0, np.inf)', NLP),
    Mutant("nlp_heel_strike_not_descending", "gaitopt/nlp/constraints.py",
           '("heel_strike_descending", t.model.swing_foot_velocity(q, dq)[1], -np.inf, 0)',
           '("heel_strike_descending", t.model.swing_foot_velocity(q, dq)[1], -np.inf, np.inf)',
           NLP),
    Mutant("nlp_knee_between_points_dropped", "gaitopt/nlp/constraints.py",
           "    for s in (0.25, 0.75):\n", "    for s in ():\n", NLP),
    Mutant("collocation_simpson_weight", "gaitopt/nlp/collocation.py",
           "h / 6 * (F[:, a] + 4 * F[:, m] + F[:, b])", "h / 6 * (F[:, a] + 3 * F[:, m] + F[:, b])",
           NLP),
    # ----------------------------------------------------------- control and events
    Mutant("ctc_derivative_gain", "gaitopt/control/laws.py",
           "tau_hat = ca.mtimes(D, ddqd - 2 * lam * de - lam ** 2 * e) + h + G",
           "tau_hat = ca.mtimes(D, ddqd - lam * de - lam ** 2 * e) + h + G", CONTROL),
    Mutant("ctc_no_gravity", "gaitopt/control/laws.py",
           "tau_hat = ca.mtimes(D, ddqd - 2 * lam * de - lam ** 2 * e) + h + G",
           "tau_hat = ca.mtimes(D, ddqd - 2 * lam * de - lam ** 2 * e) + h", CONTROL),
    Mutant("smc_surface_no_integral", "gaitopt/control/laws.py",
           "r = de + 2 * lam * e + lam ** 2 * z", "r = de + 2 * lam * e", CONTROL),
    Mutant("smc_switching_sign", "gaitopt/control/laws.py",
           "tau = tau_hat - eta * ca.tanh(alpha * r)", "tau = tau_hat + eta * ca.tanh(alpha * r)",
           CONTROL),
    Mutant("contact_friction_unchecked", "gaitopt/control/events.py",
           "elif ratio > settings.friction:", "elif ratio > 10 * settings.friction:", CONTROL),
    Mutant("contact_not_descending_accepted", "gaitopt/control/events.py",
           "elif foot_vy >= 0:", "elif foot_vy >= 10:", CONTROL),
    Mutant("contact_old_foot_sinks_accepted", "gaitopt/control/events.py",
           "elif old_foot_vy < 0:", "elif old_foot_vy < -10:", CONTROL),
    Mutant("metric_hides_fall", "gaitopt/control/metrics.py",
           '"metrics_valid": not res.fell,', '"metrics_valid": True,', CONTROL,
           "a number from a failed run shown as valid"),
    Mutant("smc_bound_ignores_corners", "gaitopt/control/smc_design.py",
           "worst = np.maximum(worst, np.abs(delta).max(axis=1))",
           "worst = np.maximum(worst, 0.1 * np.abs(delta).max(axis=1))", CONTROL),
    Mutant("boundary_layer_factor", "gaitopt/control/smc_design.py",
           "beta = np.log((1 + mu) / (1 - mu)) / (2 * alpha)",
           "beta = np.log((1 + mu) / (1 - mu)) / alpha", CONTROL),
    # -------------------------------------------------------- stability, HZD, passive
    Mutant("bezier_binomial", "gaitopt/hzd/virtual_constraints.py",
           "return sum(alpha[:, k] * comb(M, k) * s ** k * (1 - s) ** (M - k) for k in range(M + 1))",
           "return sum(alpha[:, k] * s ** k * (1 - s) ** (M - k) for k in range(M + 1))",
           ("tests/test_hzd.py",)),
    Mutant("slope_potential_sign", "gaitopt/model/kinematics.py",
           "(c * coms[i][1] - s * coms[i][0])", "(c * coms[i][1] + s * coms[i][0])",
           ("tests/test_terrain.py", "tests/test_chain.py")),
    Mutant("impact_normal_sign", "gaitopt/model/impact.py",
           "    if impulse_normal <= tol:", "    if impulse_normal <= -1e3:", MODEL + CONTROL),
    Mutant("contact_short_step_accepted", "gaitopt/control/events.py",
           "elif foot_x < least:", "elif foot_x < 0 * least:", CONTROL),
    Mutant("tracking_error_metric_max_not_sum", "gaitopt/control/closed_loop.py",
           "trace.add(t, x, o[_TAU], o[_QD], np.abs(o[_ERR]).sum(), t_ref)",
           "trace.add(t, x, o[_TAU], o[_QD], np.abs(o[_ERR]).max(), t_ref)", CONTROL),
    Mutant("metric_window_ignored", "gaitopt/control/metrics.py",
           "keep = (res.t_ref >= exclude) & (np.arange(len(res.t)) < end)",
           "keep = (res.t_ref >= 0) & (np.arange(len(res.t)) < end)", CONTROL),
    Mutant("energy_consumed_signed", "gaitopt/control/metrics.py",
           "power = np.abs(np.sum(res.tau * res.dq, axis=1))",
           "power = np.sum(res.tau * res.dq, axis=1)", CONTROL),
    Mutant("wilson_centre", "gaitopt/analysis/robustness.py",
           "centre = (p + z * z / (2 * n)) / den", "centre = p", ("tests/test_robustness.py",)),
    Mutant("wilson_half_width", "gaitopt/analysis/robustness.py",
           "half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den",
           "half = z * math.sqrt(p * (1 - p) / n) / den", ("tests/test_robustness.py",)),
    Mutant("lookahead_descend_ignores_height", "gaitopt/design/lookahead.py",
           "return x >= x_land or y <= y_now * (x_land - x) / max(x_land - x_now, 1e-9)",
           "return True", DESIGN),
    Mutant("restore_monitor_target", "gaitopt/design/dae.py",
           "c = brentq(lambda c: mon(sign * c) - target, 0.0, c_hi, xtol=1e-12)",
           "c = brentq(lambda c: mon(sign * c) - 0.5 * (target + policy.monitor_threshold), "
           "0.0, c_hi, xtol=1e-12)", DESIGN),
    Mutant("chain_impact_not_plastic", "gaitopt/model/chain.py",
           "        kkt = ca.blockcat([[Da, -Ja.T], [Ja, ca.SX.zeros(2, 2)]])",
           "        kkt = ca.blockcat([[Da, -Ja.T], [Ja, 1e-2 * ca.SX.eye(2)]])",
           ("tests/test_chain.py",)),
    Mutant("multipliers_of_full_map", "gaitopt/analysis/stability.py",
           "mult = np.linalg.eigvals(B.T @ DP @ B)", "mult = np.linalg.eigvals(DP)[:B.shape[1]]",
           ("tests/test_stability.py",)),
    Mutant("knee_strike_keeps_unlocked_velocity", "gaitopt/model/knee_lock.py",
           "dzl = ca.solve(Dl, ca.mtimes(Tlu.T, ca.mtimes(Du, xu[n - 1:])))",
           "dzl = xu[n - 1:n - 1 + n - 2]", ("tests/test_knee_lock.py",),
           "the knee strike as a velocity truncation instead of a plastic impact"),
    Mutant("lock_torque_sign", "gaitopt/model/knee_lock.py",
           "lam = ca.solve(ca.mtimes(A, A.T), ca.mtimes(A, r))",
           "lam = -ca.solve(ca.mtimes(A, A.T), ca.mtimes(A, r))", ("tests/test_knee_lock.py",),
           "the locks' torque with the wrong sign: a buckling knee reported as held"),
    Mutant("kneed_heel_strike_before_knee_ignored", "gaitopt/analysis/kneed_passive.py",
           "if t > 0.05 and foot[0] > 1e-3 and foot[1] < h:",
           "if False:", ("tests/test_knee_lock.py",),
           "a heel strike before the knee strike accepted"),
)
