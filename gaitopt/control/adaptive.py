"""An adaptive-step reference for the closed loop's integrator: the same sampled controller
(torque computed at the start of each control period and held), the plant integrated by
scipy's DOP853 at a tight tolerance, heel strike located on the dense output.  Slow (a few
seconds for ten steps); used to state the fixed-step RK4 loop's accuracy, not to walk.
"""
from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq


def adaptive_heel_strikes(cl, steps: int, rtol: float = 1e-10, atol: float = 1e-12,
                          gains: np.ndarray | None = None) -> np.ndarray:
    """Pre-impact states (k, 10) of the first ``steps`` heel strikes of closed loop ``cl``
    (a :class:`~gaitopt.control.closed_loop.ClosedLoop`), integrated adaptively.  A contact
    is taken as a heel strike here (compare with a run that had only heel strikes)."""
    m, Tf = cl.model, cl.spec.control_period
    gains = cl.gains if gains is None else gains
    f = m.forward_dynamics
    q0, dq0, _ = cl.gait.sample(0.0)
    x, z, t_ref = np.r_[q0, dq0], np.zeros(5), 0.0
    lifted, out = False, []
    while len(out) < steps:
        if t_ref > 2 * cl.gait.step_period:
            raise RuntimeError(f"no heel strike in step {len(out) + 1} of the adaptive run")
        _, _, tau, e, _, _ = cl.period_call()(x, z, t_ref, 0.0, gains)        # the held torque
        sol = solve_ivp(lambda _t, xx: np.r_[xx[5:], np.array(f(xx[:5], xx[5:], tau)).ravel()],
                        (0.0, Tf), x, method="DOP853", rtol=rtol, atol=atol, dense_output=True)
        x1 = sol.y[:, -1]
        y1 = float(np.array(m.swing_foot(x1[:5]))[1, 0])
        if y1 <= 0 and lifted:
            foot_y = lambda s: float(np.array(m.swing_foot(sol.sol(s)[:5]))[1, 0])
            s = brentq(foot_y, 0.0, Tf, xtol=1e-14) if foot_y(0.0) > 0 else 0.0
            x_hs = sol.sol(s)
            out.append(x_hs)
            qp, dqp = (np.array(v).ravel() for v in m.transition(x_hs[:5], x_hs[5:]))
            x, z, t_ref, lifted = np.r_[qp, dqp], np.zeros(5), 0.0, False
            continue
        lifted = lifted or y1 > 0
        x, z, t_ref = x1, z + Tf * np.asarray(e), t_ref + Tf
    return np.array(out)
