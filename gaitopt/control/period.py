"""The closed loop's control period as CasADi Functions (compiled to C)::

    period(x, z, t_ref, dt, gains) -> (x_next, z_next, tau, e, q_d, events)
    chunk(x, z, t_ref, gains) -> (X, Z, T_ref, OUT)            (K periods of T_f)

``period`` samples the reference at the start of the period, computes the torque (held
over the period, the thesis's T_f = 0.002 s; or recomputed at every integrator stage with
``hold = False``), and integrates single support (eq. 2.19 with the *true* model) with
``substeps`` fixed RK4 steps.  ``events`` (rows :data:`EVENT_NAMES`) are the swing foot's
x, height and vertical velocity, the hip height, the torso angle θ3 and the phase's guard
(:class:`~gaitopt.model.phases.Phase`: the swing knee's flexion of a knee-free phase, 1
for a phase the heel strike ends) at the end of the period, and the stance foot's contact
force over the period: the least normal force and
the largest friction ratio |F_t| / F_n at the ends of every RK4 step (``substeps + 1``
instants from the period's start to its end, each with the torque applied there), so a
force that dips between two control samples is seen (a dense DOP853 reference agrees to
the integrator's accuracy: ``tests/test_stance_contact.py``).

``chunk`` is ``period`` with dt = T_f applied K times in one call of generated C
(``mapaccum``): column k of X, Z, T_ref is the state *after* period k, column k of OUT
stacks (tau, e, q_d, events) of period k.  Python then touches only chunk ends and the
periods where something happens (:mod:`gaitopt.control.events`).
"""
from __future__ import annotations

import casadi as ca

from gaitopt.model.phases import Phase
from gaitopt.model.robot import Robot

#: Rows of the ``events`` output.
EVENT_NAMES = ("foot_x", "foot_y", "foot_vy", "hip_height", "torso_angle", "normal_force",
               "friction_ratio", "phase_guard")


def out_rows(n: int) -> dict[str, slice]:
    """Rows of the chunk's OUT for a robot of ``n`` coordinates: tau (n), e (n), q_d (n),
    events."""
    return {"tau": slice(0, n), "e": slice(n, 2 * n), "q_d": slice(2 * n, 3 * n),
            "events": slice(3 * n, 3 * n + len(EVENT_NAMES))}


#: Rows of the five-link robot's OUT.
OUT_ROWS = out_rows(5)


def build_period(model: Robot, kind: str, law: ca.Function, reference: ca.Function,
                 substeps: int, hold: bool, phase: Phase | None = None,
                 suffix: str = "") -> ca.Function:
    """The period Function of a parametric ``kind`` law (see
    :func:`gaitopt.control.laws.parametric_law`) on the true ``model`` (any robot of n
    coordinates: x has 2n rows, z and tau n), in one ``phase`` of its step (its locks held;
    default: every joint free); ``suffix`` ends the Function's name.

    A law with a runtime ``model`` input (a robustness study's) gives a period with two
    more inputs, ``model`` (the estimate's link parameters) and ``noise`` (2n: added to
    the state the controller measures, not to the plant's); ``e`` stays the true tracking
    error, and the SMC integral state integrates the measured one."""
    n = model.n
    x, z = ca.MX.sym("x", 2 * n), ca.MX.sym("z", n)
    t_ref, dt = ca.MX.sym("t_ref"), ca.MX.sym("dt")
    gains = ca.MX.sym("gains", law.size1_in(law.index_in("gains")))
    smc = kind == "smc"
    study = "model" in law.name_in()
    extra = ([ca.MX.sym("model", law.size1_in(law.index_in("model"))),
              ca.MX.sym("noise", 2 * n)] if study else [])
    law_extra = extra[:1]

    def torque(xx, tt):
        qd, dqd, ddqd = reference(tt)
        xm = xx + extra[1] if study else xx
        if kind in ("hzd_io", "zero_torque"):
            return law(xm[:n], xm[n:], gains), xm[:n] - qd, qd
        if smc:
            tau, e, _ = law(xm[:n], xm[n:], z, qd, dqd, ddqd, gains, *law_extra)
        else:
            tau = law(xm[:n], xm[n:], qd, dqd, ddqd, gains, *law_extra)
            e = xm[:n] - qd
        return tau, e, qd

    xs, us = ca.SX.sym("x", 2 * n), ca.SX.sym("u", n)
    dynamics = model.forward_dynamics if phase is None else phase.forward_dynamics
    f = ca.Function("plant_ode", [xs, us],
                    [ca.vertcat(xs[n:], dynamics(xs[:n], xs[n:], us))])
    tau0, dz0, qd0 = torque(x, t_ref)
    e0 = x[:n] - qd0
    contact = stance_contact_function(model)
    h = dt / substeps
    xk, tk = x, t_ref
    forces = []                                   # (F_n, ratio) at each RK4 step's start
    for _ in range(substeps):
        if hold:
            k1 = f(xk, tau0)
            k2 = f(xk + h / 2 * k1, tau0)
            k3 = f(xk + h / 2 * k2, tau0)
            k4 = f(xk + h * k3, tau0)
        else:
            k1 = f(xk, torque(xk, tk)[0])
            k2 = f(xk + h / 2 * k1, torque(xk + h / 2 * k1, tk + h / 2)[0])
            k3 = f(xk + h / 2 * k2, torque(xk + h / 2 * k2, tk + h / 2)[0])
            k4 = f(xk + h * k3, torque(xk + h * k3, tk + h)[0])
        forces.append(contact(xk[:n], xk[n:], k1[n:]))
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        tk = tk + h
    # and at the period's end, with the torque still applied there (the next period's first
    # sample has the next torque: the force jumps at a period boundary)
    forces.append(contact(xk[:n], xk[n:], f(xk, tau0 if hold else torque(xk, tk)[0])[n:]))
    z_next = z + dt * dz0
    qn, dqn = xk[:n], xk[n:]
    foot = model.swing_foot(qn)
    foot_vy = model.swing_foot_velocity(qn, dqn)[1]
    hip = model.hip(qn)[1]
    normal = ca.mmin(ca.vertcat(*[fn for fn, _ in forces]))
    ratio = ca.mmax(ca.vertcat(*[r for _, r in forces]))
    guard = 1.0 if phase is None or phase.guard is None else phase.guard(qn)
    events = ca.vertcat(foot[0], foot[1], foot_vy, hip, model.torso_angle(qn), normal, ratio,
                        guard)
    suffix = ("_study" if study else "") + suffix
    return ca.Function(f"closed_loop_{kind}{suffix}", [x, z, t_ref, dt, gains, *extra],
                       [xk, z_next, tau0, e0, qd0, events],
                       ["x", "z", "t_ref", "dt", "gains", *(["model", "noise"] if study else [])],
                       ["x_next", "z_next", "tau", "e", "q_d", "events"])


def stance_contact_function(model: Robot) -> ca.Function:
    """``stance_contact(q, dq, ddq) -> (normal, ratio)``: the stance foot's normal force
    F_n [N] and friction ratio |F_t| / F_n (0 where F_n <= 0: there the foot lifts, and a
    ratio means nothing), from the ground reaction of
    the robot's ``stance_force`` (in the ground's frame on a slope)."""
    q, dq, ddq = (ca.SX.sym(k, model.n) for k in ("q", "dq", "ddq"))
    F = model.stance_force(q, dq, ddq)
    ratio = ca.if_else(F[1] > 0, ca.fabs(F[0]) / ca.fmax(F[1], 1e-300), 0.0)
    return ca.Function("stance_contact", [q, dq, ddq], [F[1], ratio], ["q", "dq", "ddq"],
                       ["normal", "ratio"])


def build_chunk(period: ca.Function, control_period: float, periods: int) -> ca.Function:
    """``periods`` control periods of length ``control_period`` in one Function; a study
    period's chunk takes ``model`` (the link parameters) and ``NOISE`` (2n x periods:
    column k for period k) as well."""
    n = period.size1_in(1)
    acc = ca.MX.sym("acc", 3 * n + 1)              # (x, z, t_ref)
    gains = ca.MX.sym("gains", period.size1_in(4))
    study = period.n_in() > 5
    extra = ([ca.MX.sym("model", period.size1_in(5)), ca.MX.sym("noise", 2 * n)]
             if study else [])
    xn, zn, tau, e, qd, ev = period(acc[:2 * n], acc[2 * n:3 * n], acc[3 * n],
                                    control_period, gains, *extra)
    one = ca.Function("closed_loop_period", [acc, gains, *extra],
                      [ca.vertcat(xn, zn, acc[3 * n] + control_period),
                       ca.vertcat(tau, e, qd, ev)])
    many = one.mapaccum("closed_loop_chunk", periods)
    x, z, t_ref = ca.MX.sym("x", 2 * n), ca.MX.sym("z", n), ca.MX.sym("t_ref")
    ins, names = [x, z, t_ref, gains], ["x", "z", "t_ref", "gains"]
    if study:
        model = ca.MX.sym("model", period.size1_in(5))
        noise = ca.MX.sym("NOISE", 2 * n, periods)
        ins, names = ins + [model, noise], names + ["model", "NOISE"]
        acc_all, out = many(ca.vertcat(x, z, t_ref), gains, model, noise)
    else:
        acc_all, out = many(ca.vertcat(x, z, t_ref), gains)
    return ca.Function(f"{period.name()}_chunk", ins,
                       [acc_all[:2 * n, :], acc_all[2 * n:3 * n, :], acc_all[3 * n, :], out],
                       names, ["X", "Z", "T_ref", "OUT"])


def build_push(model: Robot) -> ca.Function:
    """``push(x, impulse) -> (x_plus, ground_impulse)``: a horizontal impulse [N s] on the
    torso's centre of mass while the stance foot stays on the ground: Δq̇ = D(q)⁻¹ J_c(q)ᵀ
    (P, 0), J_c the torso COM's Jacobian (the impulsive form of eq. 2.19 with a point
    force; the hip's for a robot without a torso), and the impulse the ground must give
    the stance foot for that (tangential, normal) [N s]: m Δv_com − (P, 0), the whole
    robot's momentum balance."""
    q, dq, P = ca.SX.sym("q", model.n), ca.SX.sym("dq", model.n), ca.SX.sym("impulse")
    J = ca.jacobian(model.torso_com(q), q)
    jump = ca.solve(model.mass_matrix(q), ca.mtimes(J.T, ca.vertcat(P, 0)))
    ground = (model.total_mass * ca.mtimes(ca.jacobian(model.com(q), q), jump)
              - ca.vertcat(P, 0))
    x = ca.vertcat(q, dq)
    return ca.Function("push", [x, P], [ca.vertcat(q, dq + jump), ground], ["x", "impulse"],
                       ["x_plus", "ground_impulse"])


def build_touchdown(model: Robot, reference: ca.Function,
                    impact: ca.Function | None = None) -> ca.Function:
    """What a touchdown needs, in one call of generated C::

        touchdown(x_minus, t_ref) -> (foot_x, foot_vy, impulse, old_foot_vy, x_plus, q_d)

    the swing foot's x and vertical velocity, the impact impulse (tangential, normal) and
    the old stance foot's vertical velocity after impact (eq. 2.46, 7-DOF flight model),
    the state after impact and relabelling (eq. 2.47), and the reference at t_ref.
    ``impact``: the heel strike of the phase it ends (its locks held; default the robot's
    ``impact_full``)."""
    n = model.n
    x, t = ca.MX.sym("x_minus", 2 * n), ca.MX.sym("t_ref")
    q, dq = x[:n], x[n:]
    dq_plus, F, v_old = (impact or model.impact_full)(q, dq)
    q_next, dq_next = model.relabel(q, dq_plus)           # the transition, eq. 2.47
    return ca.Function("touchdown", [x, t],
                       [model.swing_foot(q)[0], model.swing_foot_velocity(q, dq)[1], F,
                        v_old[1], ca.vertcat(q_next, dq_next), reference(t)[0]],
                       ["x_minus", "t_ref"],
                       ["foot_x", "foot_vy", "impulse", "old_foot_vy", "x_plus", "q_d"])
