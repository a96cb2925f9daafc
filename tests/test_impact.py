"""Impact map and support exchange: flight model closed forms, conservation laws, relabel.

Tolerances: exact identities 1e-12, conservation of angular momentum 1e-10 (kg m^2/s).
"""
import numpy as np
import pytest

import thesis_forms as tf
from gaitopt.model.impact import impact_is_physical


def heel_strike_state(model, rng):
    """A state with the swing foot on the ground ahead of the stance foot, moving down."""
    for _ in range(1000):
        q = np.array([0.25, 0.05, 0.25, 0.45, 0.05]) + rng.uniform(-0.1, 0.1, 5)
        dq = rng.uniform(-2, 2, 5)
        foot = np.array(model.swing_foot(q)).ravel()
        if foot[0] > 0.1:
            return q, dq
    raise AssertionError("no state found")


def test_flight_model_matches_eqs_2_29_and_2_44(model, params, rng):
    for _ in range(10):
        th = rng.uniform(-1, 1, 5)
        xa = np.r_[th, rng.uniform(-1, 1, 2)]
        np.testing.assert_allclose(np.array(model.flight_mass_matrix(xa)), tf.D_flight(th, params),
                                   atol=1e-12)
        np.testing.assert_allclose(np.array(model.flight_contact_jacobian(xa)),
                                   tf.J_flight(th, params), atol=1e-14)


def test_swing_foot_at_rest_after_impact(model, rng):
    for _ in range(10):
        q, dq = heel_strike_state(model, rng)
        dq_plus = np.array(model.impact(q, dq)).ravel()
        v = np.array(model.swing_foot_velocity(q, dq_plus)).ravel()
        # swing_foot_velocity assumes a pinned stance foot; add the old stance foot's motion
        dq_full, F, v_base = (np.array(x).ravel() for x in model.impact_full(q, dq))
        np.testing.assert_allclose(v + v_base, 0, atol=1e-12)


def test_angular_momentum_about_impact_point_conserved(model, params, rng):
    for _ in range(10):
        q, dq = heel_strike_state(model, rng)
        th = model.M @ q
        foot = np.array(model.swing_foot(q)).ravel()
        dq_plus, F, v_base = (np.array(x).ravel() for x in model.impact_full(q, dq))
        L_minus = tf.angular_momentum_about(foot, th, model.M @ dq, [0, 0], [0, 0], params)
        L_plus = tf.angular_momentum_about(foot, th, model.M @ dq_plus, [0, 0], v_base, params)
        assert L_plus == pytest.approx(L_minus, abs=1e-10)


def test_linear_momentum_jump_equals_impulse(model, params, rng):
    q, dq = heel_strike_state(model, rng)
    dq_plus, F, v_base = (np.array(x).ravel() for x in model.impact_full(q, dq))
    v_minus = np.array(model.com_velocity(q, dq)).ravel()
    v_plus = np.array(model.com_velocity(q, dq_plus)).ravel() + v_base
    np.testing.assert_allclose(params.total_mass * (v_plus - v_minus), F, atol=1e-10)


def test_kinetic_energy_never_increases(model, params, rng):
    for _ in range(50):
        q, dq = heel_strike_state(model, rng)
        dq_plus, F, v_base = (np.array(x).ravel() for x in model.impact_full(q, dq))
        K_minus = float(model.kinetic_energy(q, dq))
        Da = tf.D_flight(model.M @ q, params)
        va = np.r_[model.M @ dq_plus, v_base]
        K_plus = 0.5 * va @ Da @ va
        assert K_plus <= K_minus + 1e-12
        # Carnot: a plastic impact loses exactly the energy of the velocity jump
        jump = va - np.r_[model.M @ dq, 0.0, 0.0]
        assert K_minus - K_plus == pytest.approx(0.5 * jump @ Da @ jump, rel=1e-9, abs=1e-12)


def test_relabel_twice_is_identity(model, rng):
    q, dq = rng.uniform(-1, 1, 5), rng.uniform(-1, 1, 5)
    q1, dq1 = model.relabel(q, dq)
    q2, dq2 = model.relabel(q1, dq1)
    np.testing.assert_allclose(np.array(q2).ravel(), q, atol=1e-15)
    np.testing.assert_allclose(np.array(dq2).ravel(), dq, atol=1e-15)


def test_relabel_swaps_links(model, rng):
    """θ1' = -θ5, θ2' = -θ4, θ3' = θ3, θ4' = -θ2, θ5' = -θ1 (§2.4.3)."""
    q = rng.uniform(-1, 1, 5)
    th = model.M @ q
    qr, _ = model.relabel(q, np.zeros(5))
    thr = model.M @ np.array(qr).ravel()
    np.testing.assert_allclose(thr, [-th[4], -th[3], th[2], -th[1], -th[0]], atol=1e-14)


def test_new_swing_foot_sits_where_old_stance_foot_was(model, rng):
    q, dq = heel_strike_state(model, rng)
    foot = np.array(model.swing_foot(q)).ravel()
    q_plus, dq_plus = (np.array(x).ravel() for x in model.transition(q, dq))
    # The new stance foot is at the old swing foot; the new swing foot at the old origin.
    np.testing.assert_allclose(np.array(model.swing_foot(q_plus)).ravel(), -foot, atol=1e-14)


def test_transition_is_the_post_impact_motion_seen_from_the_new_stance_foot(model, rng):
    """Not against relabel(impact) (how it is built): after the transition the pinned
    model at (q⁺, q̇⁺) moves like the free body just after the impact.  Its swing foot (the
    old stance foot) has the impact's old-stance-foot velocity, and its kinetic energy is
    the flight model's ½ ẋᵀ D_a ẋ with ẋ = (M q̇⁺_old, v_old)."""
    for _ in range(3):
        q, dq = heel_strike_state(model, rng)
        q_plus, dq_plus = (np.array(x).ravel() for x in model.transition(q, dq))
        dq_imp, _, v_old = (np.array(x).ravel() for x in model.impact_full(q, dq))
        np.testing.assert_allclose(np.array(model.swing_foot_velocity(q_plus, dq_plus)).ravel(),
                                   v_old, atol=1e-10)
        xa = np.r_[model.M @ q, 0.0, 0.0]
        dxa = np.r_[model.M @ dq_imp, v_old]
        K_flight = 0.5 * dxa @ np.array(model.flight_mass_matrix(xa)) @ dxa
        assert float(model.kinetic_energy(q_plus, dq_plus)) == pytest.approx(K_flight, rel=1e-10)


def test_relabelled_potential_energy_is_measured_from_the_new_stance_foot(model, rng):
    """For the symmetric biped, P(Rq) = P(q) - m_total g y_e(q): the same body seen from the
    other foot (fails for the literal Table 5.1 assignment, whose legs differ)."""
    for _ in range(5):
        q = rng.uniform(-0.5, 0.5, 5)
        qr, _ = model.relabel(q, np.zeros(5))
        foot = np.array(model.swing_foot(q)).ravel()
        P, Pr = float(model.potential_energy(q)), float(model.potential_energy(qr))
        assert Pr == pytest.approx(P - model.params.total_mass * model.params.g * foot[1],
                                   abs=1e-9)


def test_impact_feasibility_check_reports_reasons(model, rng):
    q, dq = heel_strike_state(model, rng)
    Fn, vy, ratio = (float(x) for x in model.impact_check(q, dq))
    F = np.array(model.impact_impulse(q, dq)).ravel()
    assert Fn == pytest.approx(F[1])
    ok, reason = impact_is_physical(Fn, vy, ratio, mu=0.8)
    assert isinstance(ok, bool) and reason
    assert impact_is_physical(-1.0, 0.1)[0] is False
    assert "ground" in impact_is_physical(1.0, -0.1)[1]
    assert "friction" in impact_is_physical(1.0, 0.1, 2.0, mu=0.5)[1]
