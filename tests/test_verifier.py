"""The NLP's independent verification is shown bad gaits: each check it makes must reject a
solution broken in exactly the way it looks for (and the unbroken one must pass)."""
from dataclasses import replace

import numpy as np
import pytest

from gaitopt.app.spec import parse_problem
from gaitopt.nlp.solve import solve_problem
from gaitopt.nlp.verify import verify_solution
from test_control import SMOOTH


@pytest.fixture(scope="module")
def solved(model):
    nlp, res = solve_problem(parse_problem(SMOOTH, "smooth.toml"), model)
    assert res.success
    return nlp, res


def _broken(nlp, w, **changes):
    """w with some of the layout's blocks replaced (functions of the unpacked values)."""
    v = {k: (np.array(x, float).copy() if not np.isscalar(x) else x)
         for k, x in nlp.layout.unpack(w).items()}
    for k, f in changes.items():
        v[k] = f(v[k])
    return nlp.layout.pack(v["T"], v["q"], v["dq"], v["ddq"], v["tau"], v["impact_velocity"],
                           v["impulse"])


def _mid(a, value=None, add=None, col=None):
    a = a.copy()
    k = len(a) // 2
    if value is not None:
        a[k, col] = value
    else:
        a[k] = a[k] + add
    return a


def test_the_unbroken_solution_passes(model, solved):
    nlp, res = solved
    _, ver = verify_solution(model, nlp.layout, nlp.spec, res.w)
    assert ver.passed and not ver.failures


@pytest.mark.parametrize("what,change,expect", [
    ("torque off the dynamics", dict(tau=lambda a: _mid(a, add=np.full(5, 60.0))),
     "dynamics residual"),
    ("start not the relabelled end",
     dict(q=lambda a: np.vstack([a[:1] + 0.01, a[1:]])), "periodicity error"),
    ("swing knee bent backward", dict(q=lambda a: _mid(a, value=-0.05, col=4)),
     "knee hyperextended"),
    ("stance knee bent backward", dict(q=lambda a: _mid(a, value=-0.05, col=1)),
     "knee hyperextended"),
    ("foot through the ground", dict(q=lambda a: _mid(a, add=np.r_[-0.4, 0, 0, 0, 0])),
     "below ground"),
    ("foot lifting at heel strike", dict(dq=lambda a: np.vstack([a[:-1], -a[-1:]])),
     "impulse"),
])
def test_each_check_rejects_what_it_looks_for(model, solved, what, change, expect):
    nlp, res = solved
    _, ver = verify_solution(model, nlp.layout, nlp.spec, _broken(nlp, res.w, **change))
    assert not ver.passed, what
    assert any(expect in f for f in ver.failures), (what, ver.failures)


def test_friction_is_checked_against_the_problems_cone(model, solved):
    """The same gait under a ground with μ below its friction ratio fails on friction."""
    nlp, res = solved
    _, ver = verify_solution(model, nlp.layout, nlp.spec, res.w)
    tight = replace(nlp.spec, friction=0.5 * ver.friction_ratio_max)
    _, bad = verify_solution(model, nlp.layout, tight, res.w)
    assert not bad.passed and any("stance-foot friction ratio" in f for f in bad.failures)


def test_impulse_friction_is_checked_apart_from_the_stance_force(model, solved):
    """μ between the impulse's ratio and the stance force's: only the impact check fails."""
    nlp, res = solved
    _, ver = verify_solution(model, nlp.layout, nlp.spec, res.w)
    F = np.asarray(res.gait.heel_strike.impulse)
    ratio = abs(F[0]) / F[1]
    assert ratio < ver.friction_ratio_max     # the gait this test needs (not a skip)
    mid = replace(nlp.spec, friction=0.5 * (ratio + ver.friction_ratio_max))
    _, bad = verify_solution(model, nlp.layout, mid, res.w)
    assert any("stance-foot friction ratio" in f for f in bad.failures)
    low = replace(nlp.spec, friction=0.5 * ratio)
    _, worse = verify_solution(model, nlp.layout, low, res.w)
    assert any("impulse outside the friction cone" in f for f in worse.failures)


def test_the_verifier_uses_the_fine_grid_not_only_the_mesh_points(model, solved):
    """A knee bent backward only between mesh points: the mesh points themselves stay within
    the bounds, the verifier still finds it on the interpolant."""
    nlp, res = solved
    v = nlp.layout.unpack(res.w)
    k = len(v["q"]) // 2
    dq = np.array(v["dq"]).copy()
    dq[k, 1] -= 40.0                 # the stance knee's interpolant dips between points
    w = _broken(nlp, res.w, dq=lambda a: dq)
    assert np.array(v["q"])[:, [1, 4]].min() >= nlp.spec.knee_min - 1e-9
    _, ver = verify_solution(model, nlp.layout, nlp.spec, w)
    assert ver.knee_min < min(nlp.spec.knee_min, 0.0) - 1e-3
    assert not ver.passed and any("knee hyperextended" in f for f in ver.failures)
