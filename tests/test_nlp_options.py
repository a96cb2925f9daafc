"""Every NLP option is seen in the solution it produced (checked by other expressions where
the code has one): the speed target, no ankle torque, the clearance profile, both sides of
the friction cones of the stance force and of the impact impulse."""
import numpy as np
import pytest

from gaitopt.app.spec import parse_problem
from gaitopt.nlp.solve import solve_problem
from test_verifier import _broken

MU, MARGIN, CLEAR, SPEED = 0.18, 0.2, 0.03, 0.45      # a cone tight enough to bind on both sides


@pytest.fixture(scope="module")
def solved(model):
    spec = parse_problem({"problem": {"kind": "dynamic"},
                          "nlp": {"intervals": 12, "speed": SPEED, "period_min": 0.3,
                                  "period_max": 1.2, "knee_min": 0.02, "clearance": CLEAR,
                                  "ankle_torque": False, "friction": MU,
                                  "friction_margin": MARGIN, "verify_residual": 0.2,
                                  "ipopt": {"compile": "off"},
                                  "initial_guess": {"period": 0.6}}}, "options.toml")
    nlp, res = solve_problem(spec, model)
    assert res.success, (res.ipopt_status, res.verification.failures)
    return nlp, res


def test_the_average_speed_is_the_target(solved):
    _, res = solved
    g = res.gait
    assert g.step_length == pytest.approx(SPEED * g.step_period, rel=1e-8)


def test_no_ankle_torque_anywhere(solved):
    _, res = solved
    assert np.all(res.gait.tau[:, 0] == 0.0)
    assert np.all(np.asarray(res.gait.info["tau_fine"])[:, 0] == 0.0)
    assert np.abs(res.gait.tau[:, 1:]).max() > 1.0          # the other joints do work


def test_the_swing_foot_clears_the_profile(model, solved):
    """The foot from the joint positions (not the swing-foot Function the NLP used) stays
    above 4 c s (1 - s) at every inner mesh point."""
    nlp, res = solved
    s = nlp.layout.point_fractions()
    feet = np.array([np.array(model.joint_positions(q))[:, -1] for q in res.gait.q])
    inner = slice(1, len(s) - 1)
    assert np.all(feet[inner, 1] >= 4 * CLEAR * s[inner] * (1 - s[inner]) - 1e-8)
    assert feet[len(s) // 2, 1] > 0.5 * CLEAR


def test_both_sides_of_the_stance_force_cone(model, solved):
    """The stance force from the whole-body momentum balance F = m (a_com) + m g ŷ, with
    a_com by central differences of the COM along the fine interpolant: inside the cone
    μ (1 - margin) on both sides (to the difference's accuracy) at the mesh points."""
    nlp, res = solved
    g = res.gait
    mu = MU * (1 - MARGIN)
    F = np.array(model.stance_force(g.q.T, g.dq.T, g.ddq.T)).T
    ratio = F[:, 0] / F[:, 1]
    assert np.all(F[:, 1] > 0)
    assert ratio.max() <= mu + 1e-7 and ratio.min() >= -mu - 1e-7
    # the cone binds on both sides (so loosening either side would change the solution)
    assert ratio.max() == pytest.approx(mu, abs=1e-6) and ratio.min() == pytest.approx(-mu, abs=1e-6)
    t = np.asarray(g.info["t_fine"])
    com = np.array(model.com(np.asarray(g.info["q_fine"]).T)).T
    mass, grav = model.params.total_mass, model.params.g
    a = np.gradient(np.gradient(com, t, axis=0), t, axis=0)
    F_mom = mass * a + np.array([0.0, mass * grav])
    k = len(t) // 2
    np.testing.assert_allclose(F_mom[k], np.array(model.stance_force(
        np.asarray(g.info["q_fine"])[k], np.asarray(g.info["dq_fine"])[k],
        np.asarray(g.info["ddq_fine"])[k])).ravel(), rtol=0.05, atol=5.0)


def test_the_impact_impulse_is_inside_its_cone(solved):
    _, res = solved
    F = np.asarray(res.gait.heel_strike.impulse)
    assert F[1] > 0 and abs(F[0]) <= MU * (1 - MARGIN) * F[1] + 1e-7
    assert abs(F[0]) == pytest.approx(MU * (1 - MARGIN) * F[1], rel=1e-6)      # it binds


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_each_side_of_the_impulse_cone_is_a_constraint(solved, side):
    """An impulse 20 % outside the cone on either side violates impact_friction; 50 %
    inside violates nothing there (the other groups are not looked at)."""
    nlp, res = solved
    mu = nlp.targets()[2]

    def impulse(k):
        return lambda F: np.r_[side * k * mu * F[1], F[1]]
    assert nlp.violations(_broken(nlp, res.w, impulse=impulse(1.2)))["impact_friction"] > 1e-3
    assert nlp.violations(_broken(nlp, res.w, impulse=impulse(0.5)))["impact_friction"] == 0.0


def test_a_rising_swing_foot_at_heel_strike_is_rejected(model, solved):
    """The last point's rates reversed: the swing foot (by the Jacobian of the joint
    positions, not the NLP's swing-foot velocity) rises, and the guard group objects."""
    nlp, res = solved
    w = _broken(nlp, res.w, dq=lambda a: np.vstack([a[:-1], -a[-1:]]))
    dq_last = -np.asarray(res.gait.dq[-1])
    import casadi as ca
    qs = ca.SX.sym("q", 5)
    J = ca.Function("J", [qs], [ca.jacobian(model.joint_positions(qs)[:, -1], qs)])
    vy = float((np.array(J(res.gait.q[-1])) @ dq_last)[1])
    assert vy > 0
    assert nlp.violations(w)["heel_strike_descending"] == pytest.approx(vy, rel=1e-9)
    assert nlp.violations(res.w)["heel_strike_descending"] == 0.0
