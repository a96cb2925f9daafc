"""Knee locks (McGeer 1990; the passive kneed walker of Hsu Chen 2007) as two phases of
the one closed loop (:mod:`gaitopt.model.phases`): the phases and the two impacts checked
by physics written out here, not by the code's formulas, and the passive limit cycle as
the loop's step-map fixed point under zero torque.

Tolerances: energy over a phase 1e-9 J (SciPy's DOP853 at rtol 1e-12, another integrator
than the loop's), angular momenta through the impacts 1e-12 (velocities by AD of the joint
points), the lock torque against the unlocked chain 1e-9, fixed point 1e-10, multipliers
against central differences 1e-5 (differences of a located event, h = 1e-6).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import thesis_forms as tf

from scipy.integrate import solve_ivp

from gaitopt.analysis.passive import PassiveWalker
from gaitopt.core.errors import SolverError, SpecError
from gaitopt.model.chain import ChainModel
from gaitopt.model.chain_spec import load_chain, parse_chain
from gaitopt.model.phases import rigid_leg_map, step_phases

ROBOT = Path(__file__).resolve().parent.parent / "problems" / "robots" / "kneed-walker-passive.toml"
SLOPE = float(np.arcsin(7.25 / 144))
#: the start state listed with the model (R. Tedrake's kneedCompassGait.m for Hsu Chen's
#: walker), in this code's coordinates: angles from the slope's normal, stance leg pointing up
LISTED = np.array([-0.187700106303669 - SLOPE, -0.288437140111164 + SLOPE,
                   1.101439041094875, -0.039885255927632])


@pytest.fixture(scope="module")
def walker():
    return PassiveWalker(ChainModel(load_chain(ROBOT), SLOPE))


def _straight(rng, bent_swing: bool):
    """A random state with the stance knee straight and still, and the swing knee too
    unless ``bent_swing``: θ = (stance shank, stance thigh, swing thigh, swing shank)."""
    th, dth = rng.normal(scale=0.3, size=4), rng.normal(scale=0.5, size=4)
    th[1], dth[1] = th[0], dth[0]
    if not bent_swing:
        th[3], dth[3] = th[2], dth[2]
    return th, dth


def _cross(a, b) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def _links(chain: ChainModel, th, dth):
    """Each part's mass, inertia, COM position and velocity and ccw angular velocity, from
    the joint points and their velocities (CasADi's directional derivative of the joint
    points), a route apart from the chain's energy."""
    import casadi as ca
    s = chain.spec
    t = ca.SX.sym("t", chain.n)
    Pf = ca.Function("P", [t], [chain.joint_points(t)])
    dt = ca.SX.sym("dt", chain.n)
    Vf = ca.Function("V", [t, dt], [ca.jtimes(chain.joint_points(t), t, dt)])
    P, V = np.array(Pf(th)), np.array(Vf(th, dth))
    n_up = len(s.leg) + (1 if s.torso else 0)
    out = []
    for i, lk in enumerate(s.links):
        lo, hi = (i, i + 1) if i < n_up else (i + 1, i)    # foot-side joint first
        f = lk.c / lk.l
        r = P[:, lo] + f * (P[:, hi] - P[:, lo])
        v = V[:, lo] + f * (V[:, hi] - V[:, lo])
        d, dd = P[:, i + 1] - P[:, i], V[:, i + 1] - V[:, i]
        out.append((lk.m, lk.I, r, v, _cross(d, dd) / lk.l ** 2))
    k = len(s.leg)
    out.append((s.hip_mass, 0.0, P[:, k], V[:, k], 0.0))
    return out


def _momentum(parts, about) -> float:
    """Angular momentum about the fixed point ``about``: Σ (r - a) × m v + I ω."""
    return sum(m * _cross(r - about, v) + I * w for m, I, r, v, w in parts)


def test_phases_conserve_energy(walker, rng):
    """Zero torque, each phase's locks held: the chain's energy is constant along DOP853
    solutions of the phase's dynamics, and the held knees stay straight."""
    chain = walker.model
    for phase, bent in zip(walker.phases, (True, False)):
        th, dth = _straight(rng, bent)
        f = lambda t, x: np.r_[x[4:], np.array(phase.forward_dynamics(x[:4], x[4:],
                                                                     np.zeros(4))).ravel()]
        sol = solve_ivp(f, (0.0, 0.3), np.r_[th, dth], method="DOP853", rtol=1e-12,
                        atol=1e-12)
        xT = sol.y[:, -1]
        E = [float(chain.energy(x[:4], x[4:])) for x in (np.r_[th, dth], xT)]
        assert abs(E[1] - E[0]) < 1e-9
        assert np.abs(phase.locks @ xT[:4]).max() < 1e-9


def test_knee_strike_conserves_the_right_momenta(walker, rng):
    """Plastic at the knee: the whole walker's angular momentum about the stance foot and
    the swing leg's about the hip are conserved, and the knee ends straight and still."""
    chain, free = walker.model, walker.phases[0]
    for _ in range(3):
        th, dth = _straight(rng, True)
        th[3] = th[2]                                    # the knee is straight at the strike
        thp, dthp = (np.array(v).ravel() for v in free.reset(th, dth))
        before, after = _links(chain, th, dth), _links(chain, thp, dthp)
        assert abs(_momentum(before, np.zeros(2)) - _momentum(after, np.zeros(2))) < 1e-12
        hip = before[-1][2]
        assert abs(_momentum(before[2:4], hip) - _momentum(after[2:4], hip)) < 1e-12
        assert abs(dthp[2] - dthp[3]) < 1e-14 and abs(thp[2] - thp[3]) < 1e-14


def test_heel_strike_with_locked_knees(walker, rng):
    """The whole walker's angular momentum about the new contact and the trailing leg's
    about the hip are conserved; the new stance foot stops; relabelling keeps legs straight."""
    chain, locked = walker.model, walker.phases[1]
    for _ in range(3):
        th, dth = _straight(rng, False)
        foot = np.array(chain.swing_foot(th)).ravel()
        dth_plus, F, v_old = (np.array(v).ravel() for v in locked.impact(th, dth))
        thn, dthn = (np.array(v).ravel() for v in chain.relabel(th, dth_plus))
        before = _links(chain, th, dth)
        after = _links(chain, thn, dthn)                 # relative to the new stance foot
        assert abs(_momentum(before, foot) - _momentum(after, np.zeros(2))) < 1e-12
        # the trailing leg (the old stance leg, now the swing leg) about the hip: its only
        # other impulse would be at the old stance foot, which the model lets go
        assert abs(_momentum(before[0:2], before[-1][2])
                   - _momentum(after[2:4], after[-1][2])) < 1e-12
        assert abs(thn[0] - thn[1]) < 1e-14 and abs(thn[2] - thn[3]) < 1e-14
        v_new = v_old + np.array(chain.swing_foot_velocity(th, dth_plus)).ravel()
        assert np.abs(v_new).max() < 1e-12              # the new stance foot stops


def test_lock_torque_is_what_the_unlocked_chain_would_lack(walker, rng):
    """Without its locks (the chain's own forward dynamics) the knees accelerate as
    c̈ = -A D⁻¹ Aᵀ λ (with ċ = 0): the sign of λ says which way a knee would go."""
    chain, locked = walker.model, walker.phases[1]
    A = locked.locks
    for _ in range(3):
        th, dth = _straight(rng, False)
        lam = np.array(locked.lock_torque(th, dth, np.zeros(4))).ravel()
        ddth = np.array(chain.forward_dynamics(th, dth, np.zeros(4))).ravel()
        Dinv = np.linalg.inv(np.array(chain.mass_matrix(th)))
        assert np.abs(A @ ddth + A @ Dinv @ A.T @ lam).max() < 1e-9


def test_rigid_legs_map_the_section(walker):
    T = rigid_leg_map(walker.model)
    assert T.tolist() == [[1, 0], [1, 0], [0, 1], [0, 1]]
    s = np.array([-0.2, -0.3, 1.1, -0.04])
    assert np.array_equal(walker.to_section(walker.to_full(s)), s)


@pytest.mark.slow          # 4 s; CI runs the slow checks too
def test_passive_kneed_walker_limit_cycle(walker):
    lc = walker.limit_cycle(LISTED)
    assert lc.residual < 1e-10 and lc.stable
    s1, T, _ = walker.step(lc.fixed_point)               # the map walked once more
    assert np.abs(s1 - lc.fixed_point).max() < 1e-10 and abs(T - lc.step_period) < 1e-10
    k = lc.details["knee_strike"]
    assert k["closing_rate"] < 0 and k["kinetic_energy_lost"] > 0
    assert k["heel_strike_impulse"][1] > 0 and k["old_stance_foot_lift_rate"] > 0
    assert k["swing_knee_lock_torque_min"] > 0           # the swing knee presses on its stop
    assert k["swing_foot_min_height_mid_swing"] > 0      # the bent knee clears the ground
    # one structural zero multiplier: every post-impact state has its foot on the ground
    assert abs(lc.multipliers[-1]) < 1e-10
    fd = tf.step_map_multipliers_by_differences(walker.step, lc.fixed_point)
    assert np.allclose(np.sort(np.abs(lc.multipliers))[::-1], fd, atol=1e-5)


def test_knee_lock_needs_two_link_legs():
    with pytest.raises(SpecError) as err:
        parse_chain({"robot": {"knee_lock": True, "leg": [{"m": 5.0, "l": 1.0, "c": 0.5}]}},
                    "cg.toml")
    assert err.value.key == "robot.knee_lock" and "two links" in str(err.value)
    plain = ChainModel(parse_chain({"robot": {"leg": [
        {"m": 1.0, "l": 0.5, "c": 0.2}, {"m": 1.0, "l": 0.5, "c": 0.2}]}}))
    assert [p.name for p in step_phases(plain)] == ["single support"]


def test_a_heel_strike_before_the_knee_strike_is_refused(walker):
    """A short step (legs 0.2 rad apart): the foot comes down while the knee is still bent,
    which the two-phase model cannot take; the loop says so instead of walking on."""
    short = np.array([-0.1, -0.1, 1.13, -0.11])
    with pytest.raises(SolverError, match="before its knee straightened"):
        walker.step(short)                                  # the step map
    fell = walker.loop.run(1, start=walker.to_full(short))  # and the run
    assert fell.fell and "before its knee straightened" in fell.fall_reason
    sim = walker.loop.run(1, start=walker.to_full([-0.24, -0.24, 1.13, -0.11]))
    (T1, phase), = sim.phase_events
    assert phase == "knee free" and 0.3 < T1 < 0.4 and 0.1 < sim.step_times[0] - T1 < 0.3


def test_the_step_maps_jacobian_is_its_central_differences(walker):
    """Off the cycle (at the listed state), ∂P/∂s with both event times eliminated against
    central differences of the step map itself, events located anew in each (h = 1e-6;
    agreement 1e-5 of the largest entry): dropping the knee strike's saltation term, or
    both, is caught here in the default suite."""
    s = LISTED + np.array([0.01, -0.01, 0.02, 0.01])
    DP = walker.step(s, jacobian=True)[2]
    h, cols = 1e-6, []
    for k in range(len(s)):
        e = np.zeros(len(s))
        e[k] = h
        cols.append((walker.step(s + e)[0] - walker.step(s - e)[0]) / (2 * h))
    fd = np.array(cols).T
    assert np.abs(DP - fd).max() <= 1e-5 * np.abs(fd).max()
    assert np.abs(fd).max() > 0.1                       # a real map, not a vanishing one
