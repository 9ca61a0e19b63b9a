"""Model catalogue: ids, defaults, element packing and parameter validation."""

import json
import math

import numpy as np
import pytest

from obsstudy.physics import elements as el
from obsstudy.physics import models as M


def test_catalogue_counts():
    assert len(M.SINGLE) == 16
    assert len(M.STIFFNESS_IDS) == 11
    assert set(M.DAMPING_IDS) == {"quadratic_damping", "coulomb_friction", "elasto_slip", "valanis"}
    assert len(M.COMBINATION_IDS) == 44
    assert len(M.ALL_IDS) == 60 == len(set(M.ALL_IDS))


@pytest.mark.parametrize("mid", M.ALL_IDS)
def test_every_model_builds_with_defaults(mid):
    m = M.get_model(mid)
    assert m.kinds.dtype == np.int64 and m.pars.shape == (m.kinds.size, 4)
    assert m.m > 0 and m.u_ref > 0 and m.k_ref > 0
    assert np.sum(m.kinds == el.VISCOUS) == 1
    assert np.sum(np.isin(m.kinds, el.STATE_KINDS)) <= 1
    assert np.sum(m.kinds == el.COULOMB) <= 1
    assert json.loads(m.params_json) == m.params
    assert len(m.param_id) == 12


# paper Table 1 restoring forces, written out independently of the element packing
PAPER_FS = {
    "linear": lambda u: 6e3 * u,
    "piecewise_linear": lambda u: np.where(
        np.abs(u) < 0.04, 5e3 * u, 7e3 * u + (5e3 - 7e3) * 0.04 * np.sign(u)
    ),
    "preloaded_piecewise_linear": lambda u: np.where(
        u < 0.05,
        9e3 * u,
        np.where(u < 0.10, 5e3 * u + (9e3 - 5e3) * 0.05, 9e3 * u + (9e3 - 5e3) * 0.05 + (5e3 - 9e3) * 0.10),
    ),
    "bilinear": lambda u: np.where(u < 0, 9e3 * u, 6e3 * u),
    "bilinear_offset": lambda u: np.where(u < 0.05, 9e3 * u, 12e3 * u + (9e3 - 12e3) * 0.05),
    "clearance": lambda u: np.where(np.abs(u) < 0.2, 0.0, 6e3 * (u - 0.2 * np.sign(u))),
    "offcenter_clearance": lambda u: np.where(
        u > 0.2, 6e3 * (u - 0.2), np.where(u < -0.4, 6e3 * (u + 0.4), 0.0)
    ),
    "saturation": lambda u: np.where(np.abs(u) < 0.04, 5e3 * u, 5e3 * 0.04 * np.sign(u)),
    "cubic_softening": lambda u: 6e3 * u - 4e6 * u**3,
    "cubic_hardening": lambda u: 6e3 * u + 7e6 * u**3,
    "arctan_pos": lambda u: 6e3 * u + np.arctan(40 * u),
    "arctan_neg": lambda u: 6e3 * u - np.arctan(40 * u),
    "quadratic_damping": lambda u: 6e3 * u,
    "coulomb_friction": lambda u: 6e3 * u,
}


@pytest.mark.parametrize("mid", sorted(PAPER_FS))
def test_restoring_force_matches_paper_table(mid):
    u = np.linspace(-0.6, 0.6, 2401)
    np.testing.assert_allclose(M.get_model(mid).f_s(u), PAPER_FS[mid](u), rtol=1e-12, atol=1e-9)


def test_damping_forces():
    v = np.linspace(-2, 2, 101)
    np.testing.assert_allclose(M.get_model("quadratic_damping").f_d(v), 0.8 * v + 8 * v * np.abs(v))
    np.testing.assert_allclose(
        M.get_model("coulomb_friction").f_d(v[v != 0]), 0.8 * v[v != 0] + 0.85 * np.sign(v[v != 0])
    )


def test_paper_defaults():
    es = M.get_model("elasto_slip")
    assert es.m == 1.0 and es.c == 1.0
    jen = es.pars[es.kinds == el.JENKINS][0]
    assert jen[0] == 80.0 and jen[1] == pytest.approx(12.0)  # k1, Fs = mu Nf
    assert M.get_model("valanis").params["kappa"] == 0.7


def test_combination_takes_host_and_scaled_element():
    m = M.get_model("cubic_hardening+elasto_slip")
    assert m.m == 1.5 and m.c == 0.8 and m.stiffness == "cubic_hardening" and m.damping == "elasto_slip"
    u_ref = math.sqrt(6e3 / 7e6)
    jen = m.pars[m.kinds == el.JENKINS][0]
    s = M.DEFAULT_SCALING
    assert jen[0] == pytest.approx(s.jenkins_stiffness_ratio * 6e3)
    assert jen[1] / jen[0] == pytest.approx(s.slip_ratio * u_ref)  # slip displacement
    assert not np.any(m.kinds == el.SPRING) or m.pars[m.kinds == el.SPRING][0][0] == 6e3
    v = M.get_model("piecewise_linear+valanis")
    val = v.pars[v.kinds == el.VALANIS][0]
    assert val[0] == pytest.approx(s.valanis_E0_ratio * 5e3)
    assert val[2] / val[0] == pytest.approx(s.slip_ratio * 0.04)
    q = M.get_model("clearance+quadratic_damping")
    assert q.params["cnl"] == 8.0 and q.params["b"] == 0.2
    custom = M.get_model("cubic_hardening+elasto_slip", scaling=M.HysteresisScaling(slip_ratio=1.0))
    assert custom.pars[custom.kinds == el.JENKINS][0][1] == pytest.approx(2 * jen[1])


def test_param_id_stable_and_sensitive():
    a = M.get_model("linear").param_id
    assert a == M.get_model("linear", {"k": 6000}).param_id
    assert a != M.get_model("linear", {"k": 6001}).param_id
    assert a != M.param_id("cubic_hardening", M.get_model("linear").params)


@pytest.mark.parametrize(
    "mid, params, needle",
    [
        ("linear", {"m": 0}, "'m' = 0.0 [kg] is outside the allowed range (0, inf)"),
        ("linear", {"m": -1.5}, "parameter 'm'"),
        ("linear", {"kk": 1}, "unknown parameter 'kk'; allowed: m, c, k"),
        ("linear", {"c": -0.1}, "'c' = -0.1 [N s/m] is outside the allowed range [0, inf)"),
        ("linear", {"k": "stiff"}, "parameter 'k' must be a number"),
        ("linear", {"k": float("nan")}, "parameter 'k'"),
        ("linear", {"k": True}, "must be a number"),
        ("cubic_hardening", {"knl": -1.0}, "'knl'"),
        ("cubic_softening", {"knl": 1.0}, "'knl'"),
        ("preloaded_piecewise_linear", {"b": 0.1}, "needs b < g"),
        ("preloaded_piecewise_linear", {"b": 0.2, "g": 0.1}, "needs b < g"),
        ("piecewise_linear", {"k2": -5.0}, "'k2'"),
        ("valanis", {"kappa": 0.0}, "'kappa' = 0.0 [-] is outside the allowed range (0, 1)"),
        ("valanis", {"kappa": 1.0}, "'kappa'"),
        ("valanis", {"Et": 3e6}, "needs Et < E0"),
        ("saturation", {"k2": 6e3}, "needs k2 < k1"),
        ("arctan_neg", {"alpha": -200.0}, "needs k + alpha beta > 0"),
        ("elasto_slip", {"mu": 0}, "'mu'"),
        ("cubic_hardening+valanis", {"kappa": 2}, "'kappa'"),
        ("cubic_hardening+elasto_slip", {"k1": 5.0}, "unknown parameter 'k1'"),
    ],
)
def test_bad_parameters_are_named(mid, params, needle):
    with pytest.raises(M.ModelError) as exc:
        M.get_model(mid, params)
    assert f"model {mid!r}" in str(exc.value)
    assert needle in str(exc.value)


@pytest.mark.parametrize(
    "bad", ["cubic", "linear+valanis", "valanis+cubic_hardening", "cubic_hardening+linear", ""]
)
def test_unknown_model_id_lists_allowed(bad):
    with pytest.raises(M.ModelError, match="unknown model id") as exc:
        M.get_model(bad)
    assert "cubic_hardening" in str(exc.value) and "STIFFNESS+DAMPING" in str(exc.value)


def test_catalogue_records_units():
    cat = {r["id"]: r for r in M.catalogue()}
    assert len(cat) == 60
    knl = next(p for p in cat["cubic_hardening"]["params"] if p["name"] == "knl")
    assert knl["unit"] == "N/m^3" and knl["default"] == 7e6
