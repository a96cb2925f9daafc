"""The floating-base model of every robot (gaitopt.model.floating), checked by physics
written out here: energy and the centre of mass's parabola in flight (integrated by
SciPy's DOP853), feet held by the constrained dynamics, the impacts' momenta."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from gaitopt.model.floating import FloatingModel
from gaitopt.model.robot import load_robot

ROBOTS = ("thesis", "rabbit", "kneed-walker", "compass-gait")


@pytest.fixture(scope="module", params=ROBOTS)
def model(request):
    return FloatingModel(load_robot(request.param))


def _state(fm, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.normal(scale=0.3, size=fm.n)
    return np.r_[x, 0.1, 0.9], np.r_[rng.normal(size=fm.n), 0.4, 0.2]


def test_mass_matrix_spd_and_pinned_block(model):
    """D_f is symmetric positive definite and its coordinates' block is the robot's own
    pinned D (the stance foot at rest), to 1e-12."""
    z, _ = _state(model)
    D = np.array(model.mass_matrix(z))
    assert np.allclose(D, D.T, atol=1e-14)
    assert np.linalg.eigvalsh(D).min() > 0
    D_pinned = np.array(model.robot.mass_matrix(z[:model.n]))
    assert np.abs(D[:model.n, :model.n] - D_pinned).max() < 1e-12


def test_relabel_twice_is_identity(model):
    z, dz = _state(model, 1)
    z1, dz1 = model.relabel(z, dz)
    z2, dz2 = model.relabel(z1, dz1)
    assert np.abs(np.array(z2).ravel() - z).max() < 1e-12
    assert np.abs(np.array(dz2).ravel() - dz).max() < 1e-12


def test_flight_energy_parabola_and_momentum(model):
    """Zero torque in flight (DOP853, rtol 1e-11): energy constant to 1e-8 relative, the
    COM's ẍ = 0 and ÿ = −g (a quadratic fit's coefficients to 1e-6), the angular
    momentum about the COM constant to 1e-8 relative."""
    fd = model.forward_dynamics(())
    nf, m = model.nf, model.input_matrix.shape[1]
    z0, dz0 = _state(model, 2)
    rhs = lambda t, y: np.r_[y[nf:], np.array(fd(y[:nf], y[nf:], np.zeros(m))[0]).ravel()]
    t = np.linspace(0, 0.3, 31)
    sol = solve_ivp(rhs, (0, 0.3), np.r_[z0, dz0], method="DOP853", rtol=1e-11,
                    atol=1e-11, t_eval=t)
    assert sol.success
    E = np.array([float(model.energy(y[:nf], y[nf:])) for y in sol.y.T])
    assert np.ptp(E) < 1e-8 * np.abs(E).max()
    c = np.array([np.array(model.com(y[:nf])).ravel() for y in sol.y.T])
    ax = np.polyfit(t, c[:, 0], 2)[0] * 2
    ay = np.polyfit(t, c[:, 1], 2)[0] * 2
    assert abs(ax) < 1e-6 and abs(ay + model.robot.g) < 1e-6
    L = np.array([float(model.angular_momentum(y[:nf], y[nf:])) for y in sol.y.T])
    assert np.ptp(L) < 1e-8 * max(np.abs(L).max(), 1.0)


def test_double_support_holds_both_feet(model):
    """Both feet on the ground (the swing foot put there by a root solve), a velocity in
    the contacts' null space: DOP853 through the constrained dynamics keeps both feet within
    1e-7 m over 0.1 s, with energy conserved (zero torque) to 1e-7 relative."""
    from scipy.optimize import least_squares
    fm, nf = model, model.nf
    n = fm.n
    x0 = np.zeros(n)
    t_ = n % 2
    k = (n - t_) // 2
    x0[:k] = -0.2
    x0[k + t_:] = -0.2            # both legs straight, spread: the swing foot ahead
    base = np.zeros(2)

    def foot_y(x):
        return [float(np.array(fm.feet(np.r_[x, base]))[1, 1])] + list((x - x0) * 1e-3)
    x = least_squares(foot_y, x0 + 0.05).x
    z = np.r_[x, base]
    J = np.array(fm.contact_jacobian(z))
    rng = np.random.default_rng(3)
    N = np.linalg.svd(J)[2][4:].T
    dz = N @ rng.normal(size=N.shape[1])
    fd = fm.forward_dynamics(("stance_foot", "swing_foot"))
    m = fm.input_matrix.shape[1]
    rhs = lambda t, y: np.r_[y[nf:], np.array(fd(y[:nf], y[nf:], np.zeros(m))[0]).ravel()]
    sol = solve_ivp(rhs, (0, 0.1), np.r_[z, dz], method="DOP853", rtol=1e-11, atol=1e-12)
    P0 = np.array(fm.feet(z))
    drift = max(np.abs(np.array(fm.feet(y[:nf])) - P0).max() for y in sol.y.T)
    assert drift < 1e-7
    E = [float(fm.energy(y[:nf], y[nf:])) for y in sol.y.T]
    assert np.ptp(E) < 1e-7 * max(np.abs(E))


def test_impact_at_the_swing_foot_is_the_robots(model):
    """The impact with the swing foot alone, from the stance foot at rest, is the robot's
    own (eq. 2.46, built apart) to 1e-10, stops the swing foot and conserves the angular
    momentum about it (L_com + (c − p) × m v_c, before and after)."""
    z, dz = _state(model, 4)
    z[model.n:] = 0.0
    dz[model.n:] = 0.0
    dzp, Lam = (np.array(a).ravel() for a in model.impact(("swing_foot",))(z, dz))
    ref = np.array(model.robot.impact_full(z[:model.n], dz[:model.n])[0]).ravel()
    assert np.abs(dzp[:model.n] - ref).max() < 1e-10
    assert np.abs(np.array(model.feet_velocity(z, dzp))[:, 1]).max() < 1e-12
    p = np.array(model.feet(z))[:, 1]

    def about_foot(v):
        c = np.array(model.com(z)).ravel()
        vc = np.array(model.com_velocity(z, v)).ravel()
        r = c - p
        return float(model.angular_momentum(z, v)) + model.total_mass * (
            r[0] * vc[1] - r[1] * vc[0])
    assert abs(about_foot(dzp) - about_foot(dz)) < 1e-10 * max(abs(about_foot(dz)), 1.0)


def test_impact_into_double_support_stops_both_feet(model):
    z, dz = _state(model, 5)
    dzp, Lam = (np.array(a).ravel() for a in
                model.impact(("stance_foot", "swing_foot"))(z, dz))
    assert np.abs(np.array(model.feet_velocity(z, dzp))).max() < 1e-11
    D = np.array(model.mass_matrix(z))
    J = np.array(model.contact_jacobian(z))
    assert np.abs(D @ (dzp - dz) - J.T @ Lam).max() < 1e-9
