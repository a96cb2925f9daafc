"""Parameter presets, validation and the §4.3 scaling."""
import math

import numpy as np
import pytest

from gaitopt import BipedModel, BipedParams, SpecError


def test_thesis_preset_is_symmetric():
    p = BipedParams.thesis()
    assert p.m[0] == p.m[4] and p.m[1] == p.m[3]
    assert p.l[0] == p.l[4] and p.d[1] == p.d[3]
    assert p.total_mass == pytest.approx(29.81)


def test_literal_table_puts_initial_swing_foot_on_the_ground():
    """The SPEC note: only under the literal Table 5.1 is the thesis posture's foot at y = 0."""
    q = [-0.1642, 0.1, -0.2642, -0.1642, 0.1]
    lit = BipedModel(BipedParams.thesis_table_literal()).swing_foot_height(q)
    cons = BipedModel(BipedParams.thesis()).swing_foot_height(q)
    assert abs(lit) < 1e-5
    assert cons == pytest.approx(0.000637, abs=2e-6)


@pytest.mark.parametrize("field,value,needle", [
    ("m", (1, 1, -1, 1, 1), "must be > 0"),
    ("I", (1, 1, 0, 1, 1), "must be > 0"),
    ("l", (1, 1, 1, 1, 0.0), "must be > 0"),
    ("d", (0.5, 0.2, 0.2, 0.2, 0.2), "must lie in [0, l"),
    ("d", (-0.1, 0.2, 0.2, 0.2, 0.2), "must lie in [0, l"),
    ("m", (1, 1, math.nan, 1, 1), "not finite"),
    ("m", (1, 1, 1), "list of 5"),
    ("g", -9.81, "must be a finite number > 0"),
    ("g", "earth", "expected a number"),
])
def test_bad_values_name_field_and_range(field, value, needle):
    kw = dict(m=(1,) * 5, I=(0.1,) * 5, l=(0.4,) * 5, d=(0.2,) * 5, g=9.81)
    kw[field] = value
    with pytest.raises(SpecError) as err:
        BipedParams(**kw)
    assert err.value.key == field
    assert needle in str(err.value)


def test_from_mapping_preset_override_and_errors():
    p = BipedParams.from_mapping({"preset": "thesis", "g": 1.62})
    assert p.g == 1.62 and p.m == BipedParams.thesis().m
    with pytest.raises(SpecError, match="params.mass"):
        BipedParams.from_mapping({"preset": "thesis", "mass": 3}, source="x.toml")
    with pytest.raises(SpecError, match=r"x.toml: key 'params.d'"):
        BipedParams.from_mapping({"preset": "thesis", "d": [1, 1, 1, 1, 1]}, source="x.toml")
    with pytest.raises(SpecError, match="missing"):
        BipedParams.from_mapping({"m": [1] * 5})
    with pytest.raises(SpecError, match="unknown parameter preset"):
        BipedParams.from_mapping({"preset": "moon"})


def test_scaled_parameters_follow_section_4_3():
    p = BipedParams.thesis()
    s = p.scaled(e_m=0.4, e_I=0.4, e_l=0.1, e_d=0.1)
    np.testing.assert_allclose(s.m, np.array(p.m) * 1.4)
    np.testing.assert_allclose(s.I, np.array(p.I) * 1.4)
    np.testing.assert_allclose(s.l, np.array(p.l) * 1.1)
    np.testing.assert_allclose(s.d, np.array(p.d) * 1.1)


def test_scaled_model_matches_section_4_3_delta_D11():
    """ΔD11 of §4.3 (with e_I I1 for the printed e_l I1) equals D11(scaled) - D11(true)."""
    p = BipedParams.thesis()
    e_m, e_I, e_l, e_d = 0.4, 0.4, 0.1, 0.1
    est = BipedModel(p.scaled(e_m, e_I, e_l, e_d))
    true = BipedModel(p)
    th = np.array([0.1, -0.2, 0.05, 0.3, 0.2])
    dD = np.array(est.mass_matrix_theta(th)) - np.array(true.mass_matrix_theta(th))
    m, I, l, d = p.m, p.I, p.l, p.d
    dD11 = (e_I * I[0] + m[0] * d[0] ** 2 * ((1 + e_m) * (1 + e_d) ** 2 - 1)
            + sum(m[1:]) * l[0] ** 2 * ((1 + e_m) * (1 + e_l) ** 2 - 1))
    assert dD[0, 0] == pytest.approx(dD11, abs=1e-12)
    # ΔD14 with e_ld4 = (l4 e_l - d4 e_d) / (l4 - d4)
    e_ld4 = (l[3] * e_l - d[3] * e_d) / (l[3] - d[3])
    dD14 = (m[3] * l[0] * (l[3] - d[3]) * ((1 + e_m) * (1 + e_l) * (1 + e_ld4) - 1)
            + m[4] * l[0] * l[3] * ((1 + e_m) * (1 + e_l) ** 2 - 1)) * np.cos(th[0] + th[3])
    assert dD[0, 3] == pytest.approx(dD14, abs=1e-12)
