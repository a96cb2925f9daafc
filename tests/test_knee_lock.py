"""Knee locks (McGeer 1990; the passive kneed walker of Hsu Chen 2007): the two phases and
the two impacts checked by physics written out here, not by the code's formulas, and the
passive limit cycle.

Tolerances: energy over a phase 1e-10 J (CVODES at 1e-13), angular momenta through the
impacts 1e-12 (velocities by AD of the joint points), the lock torque against the unlocked chain 1e-9, fixed point 1e-10,
multipliers against central differences 1e-5 (differences of a located event, h = 1e-6).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import thesis_forms as tf

from gaitopt.analysis.kneed_passive import KneedStepMap
from gaitopt.core.errors import SpecError
from gaitopt.model.chain import ChainModel
from gaitopt.model.chain_spec import load_chain, parse_chain
from gaitopt.model.knee_lock import KneeLockModel

ROBOT = Path(__file__).resolve().parent.parent / "problems" / "robots" / "kneed-walker-passive.toml"
SLOPE = float(np.arcsin(7.25 / 144))
#: the start state listed with the model (R. Tedrake's kneedCompassGait.m for Hsu Chen's
#: walker), in this code's coordinates: angles from the slope's normal, stance leg pointing up
LISTED = np.array([-0.187700106303669 - SLOPE, -0.288437140111164 + SLOPE,
                   1.101439041094875, -0.039885255927632])


@pytest.fixture(scope="module")
def walker():
    return KneedStepMap(ChainModel(load_chain(ROBOT), SLOPE))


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
    kl = walker.locks
    for flow, theta, size in ((walker._flow_free, kl.free_theta, 3),
                              (walker._flow_locked, kl.locked_theta, 2)):
        x0 = np.r_[rng.normal(scale=0.2, size=size), rng.normal(scale=0.5, size=size)]
        xT = np.array(flow(x0=x0, p=0.3)["xf"]).ravel()
        E = [float(walker.model.energy(*theta(x))) for x in (x0, xT)]
        assert abs(E[1] - E[0]) < 1e-10


def test_knee_strike_conserves_the_right_momenta(walker, rng):
    """Plastic at the knee: the whole walker's angular momentum about the stance foot and
    the swing leg's about the hip are conserved, and the knee ends straight and still."""
    kl, chain = walker.locks, walker.model
    for _ in range(3):
        z = rng.normal(scale=0.3, size=3)
        z[2] = z[1]                                      # the knee is straight at the strike
        x = np.r_[z, rng.normal(size=3)]
        xl = np.array(kl.knee_strike(x)).ravel()
        before, after = (_links(chain, *(np.array(v).ravel() for v in th))
                         for th in (kl.free_theta(x), kl.locked_theta(xl)))
        assert abs(_momentum(before, np.zeros(2)) - _momentum(after, np.zeros(2))) < 1e-12
        hip = before[-1][2]
        assert abs(_momentum(before[2:4], hip) - _momentum(after[2:4], hip)) < 1e-12
        th, dth = (np.array(v).ravel() for v in kl.locked_theta(xl))
        assert abs(dth[2] - dth[3]) < 1e-14 and abs(th[2] - th[3]) < 1e-14


def test_heel_strike_with_locked_knees(walker, rng):
    """The whole walker's angular momentum about the new contact and the trailing leg's
    about the hip are conserved; the new stance foot stops; relabelling keeps legs straight."""
    kl, chain = walker.locks, walker.model
    for _ in range(3):
        x = np.r_[rng.normal(scale=0.3, size=2), rng.normal(size=2)]
        th, dth = (np.array(v).ravel() for v in kl.locked_theta(x))
        foot = np.array(chain.swing_foot(th)).ravel()
        xn, F, v_old = (np.array(v).ravel() for v in kl.heel_strike(x))
        before = _links(chain, th, dth)
        thn, dthn = (np.array(v).ravel() for v in kl.locked_theta(xn))
        after = _links(chain, thn, dthn)                 # relative to the new stance foot
        assert abs(_momentum(before, foot) - _momentum(after, np.zeros(2))) < 1e-12
        # the trailing leg (the old stance leg, now the swing leg) about the hip: its only
        # other impulse would be at the old stance foot, which the model lets go
        assert abs(_momentum(before[0:2], before[-1][2])
                   - _momentum(after[2:4], after[-1][2])) < 1e-12
        assert abs(thn[0] - thn[1]) < 1e-14 and abs(thn[2] - thn[3]) < 1e-14


def test_lock_torque_is_what_the_unlocked_chain_would_lack(walker, rng):
    """Without its locks (the chain's own forward dynamics) the knees accelerate as
    c̈ = -A D⁻¹ Aᵀ λ (with ċ = 0): the sign of λ says which way a knee would go."""
    kl, chain = walker.locks, walker.model
    A = np.array([kl.stance_flexion_row, kl.swing_flexion_row])
    for _ in range(3):
        x = np.r_[rng.normal(scale=0.3, size=2), rng.normal(size=2)]
        th, dth = (np.array(v).ravel() for v in kl.locked_theta(x))
        lam = np.array(kl.locked_lock_torque(x)).ravel()
        ddth = np.array(chain.forward_dynamics(th, dth, np.zeros(4))).ravel()
        Dinv = np.linalg.inv(np.array(chain.mass_matrix(th)))
        assert np.abs(A @ ddth + A @ Dinv @ A.T @ lam).max() < 1e-9


@pytest.mark.slow          # 4 s; CI runs the slow checks too
def test_passive_kneed_walker_limit_cycle(walker):
    lc = walker.limit_cycle(LISTED)
    assert lc.residual < 1e-10 and lc.stable
    s1, T = walker.step(lc.fixed_point)                  # by scans and located events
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
    with pytest.raises(SpecError):
        KneeLockModel(ChainModel(parse_chain({"robot": {"leg": [
            {"m": 1.0, "l": 0.5, "c": 0.2}, {"m": 1.0, "l": 0.5, "c": 0.2}]}})))


def test_a_heel_strike_before_the_knee_strike_is_refused(walker):
    """A short step (legs 0.2 rad apart): the foot comes down while the knee is still bent,
    which the two-phase model cannot take; the scan says so instead of walking on."""
    from gaitopt.core.errors import SolverError
    with pytest.raises(SolverError, match="before its knee straightens"):
        walker.event_times(np.array([-0.1, -0.1, 1.13, -0.11]))
    T1, T2 = walker.event_times(np.array([-0.24, -0.24, 1.13, -0.11]))
    assert 0.3 < T1 < 0.4 and 0.1 < T2 < 0.3


def test_the_step_maps_jacobian_is_its_central_differences(walker):
    """Off the cycle (at the listed state), ∂P/∂s with both event times eliminated against
    central differences of the step map itself, events located anew in each (h = 1e-6;
    agreement 1e-5 of the largest entry): dropping the knee strike's saltation term, or
    both, is caught here in the default suite."""
    s = LISTED + np.array([0.01, -0.01, 0.02, 0.01])
    DP = walker.step_jacobian(s)
    h, cols = 1e-6, []
    for k in range(len(s)):
        e = np.zeros(len(s))
        e[k] = h
        cols.append((walker.step(s + e)[0] - walker.step(s - e)[0]) / (2 * h))
    fd = np.array(cols).T
    assert np.abs(DP - fd).max() <= 1e-5 * np.abs(fd).max()
    assert np.abs(fd).max() > 0.1                       # a real map, not a vanishing one
