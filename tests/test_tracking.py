"""The HB response at a fixed force, its slow flow, and the sweep rate at steep resonances.

``hb.forced_response`` against closed forms (linear; first-order Duffing, whose
keq = k + 3/4 knl A^2 and ceq = c), ``sweep.tracking`` (slowdown 1 for a
linear resonance, growing towards the cusp of a hardening response, fold
flagged beyond it where an independent root count of the Duffing response
finds three amplitudes) and its use in ``sweep.design``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from obsstudy.physics import hb, models, sweep

M, C, K, KNL = 1.5, 0.8, 6e3, 7e6  # the catalogue's cubic_hardening defaults [kg, N s/m, N/m, N/m^3]


def _w_closed(keq, p, A, sign):
    """W [rad/s] of m W^2 on one side: (keq - m W^2)^2 + (W c)^2 = (p/A)^2 (a quadratic in W^2)."""
    a, b, c = M**2, C**2 - 2 * keq * M, keq**2 - (p / A) ** 2
    return np.sqrt((-b + sign * np.sqrt(b * b - 4 * a * c)) / (2 * a))


def _det_closed(A, W, knl):
    """det J = d(p^2)/dA at fixed W / (2 A (2 W m)^2), p^2 = A^2 [(keq - m W^2)^2 + (W c)^2]
    (central difference of the closed form, step 1e-6 A)."""
    h = 1e-6 * A

    def p2(a):
        return a**2 * ((K + 0.75 * knl * a**2 - M * W**2) ** 2 + (W * C) ** 2)

    return (p2(A + h) - p2(A - h)) / (2 * h) / (2 * A * (2 * W * M) ** 2)


@pytest.mark.parametrize("model_id, knl", [("linear", 0.0), ("cubic_hardening", KNL)])
def test_forced_response_matches_the_closed_form(model_id, knl):
    model = models.get_model(model_id)
    p = 0.3
    a_top = hb.amplitudes_at_force(model, p)[-1]
    errors = []
    for n in (sweep._TRACK_POINTS, 4 * sweep._TRACK_POINTS - 3):  # the design's grid, 4x finer
        A = a_top * np.linspace(1 / math.sqrt(2), 1, n)[:-1]
        fr = hb.forced_response(model, p, A)
        keq = K + 0.75 * knl * A**2
        err = 0.0
        for side, sign in (("lo", -1), ("hi", 1)):
            W = _w_closed(keq, p, A, sign)
            np.testing.assert_allclose(fr[f"W_{side}"], W, rtol=1e-10)
            det = _det_closed(A, W, knl)
            ok = np.isfinite(det)
            err = max(err, np.max(np.abs(fr[f"det_{side}"][ok] - det[ok])) / np.max(np.abs(det[ok])))
        errors.append(err)
        if knl == 0.0:  # linear: both decay rates c / 2m everywhere, (keq A)' exact
            np.testing.assert_allclose(fr["rate_lo"], C / (2 * M), rtol=1e-9)
            np.testing.assert_allclose(fr["rate_hi"], C / (2 * M), rtol=1e-9)
    # (keq A)' by second-order differences along the amplitude grid: 1.4e-4 of max |det J| on
    # the design's grid (cubic), about 16x less on a 4x finer one
    assert errors[0] < 3e-4
    if knl != 0.0:
        assert errors[0] / errors[1] > 10


def _duffing_multivalued(p):
    """Independent check: does the first-order Duffing response at force p have three amplitudes
    at some frequency? (roots y = A^2 of y [(K + 3/4 KNL y - M W^2)^2 + (W C)^2] = p^2)"""
    for W in np.linspace(60.0, 90.0, 3001):
        d = K - M * W**2
        poly = [(0.75 * KNL) ** 2, 1.5 * KNL * d, d * d + (W * C) ** 2, -(p**2)]
        r = np.roots(poly)
        if np.sum((np.abs(r.imag) < 1e-12 * np.abs(r)) & (r.real > 0)) == 3:
            return True
    return False


def test_tracking_slows_towards_the_cusp_and_flags_the_fold():
    model = models.get_model("cubic_hardening")
    s = sweep.SweepSettings()
    forces = np.geomspace(0.02, 0.3, 15)
    d = sweep.design(model, forces, s)
    multi = np.array([_duffing_multivalued(p) for p in forces])
    assert not multi[0] and multi[-1]
    onset = int(np.argmax(multi))
    # the fold flag switches on where the response becomes multi-valued (the resonant region
    # A >= A_top / sqrt(2) holds the fold from its onset on)
    np.testing.assert_array_equal(d.fold, multi)
    slow = d.slowdown[:onset]
    assert slow[0] == pytest.approx(1.0, abs=0.02)  # nearly linear: the linear rate
    assert np.all(np.diff(slow) > 0) and slow[-1] > 3  # steeper and slower towards the cusp
    assert np.all(d.slowdown[multi] == 1.0)  # a fold keeps the rate (a delayed jump by nature)
    # the rate is the rule's divided by the slowdown (the rule: slowdown_max = 1)
    d1 = sweep.design(model, forces, s.with_(slowdown_max=1.0))
    np.testing.assert_allclose(d1.rate / d.rate, d.slowdown, rtol=1e-12)
    assert np.all(d.slowdown <= s.slowdown_max)


@pytest.mark.parametrize("model_id", ["linear", "quadratic_damping"])
def test_tracking_keeps_the_rate_of_a_linear_like_resonance(model_id):
    """Models whose resonance stays nearly Lorentzian sweep at about the rule's rate (Coulomb
    friction and Valanis are not: near the breakaway force, and as the hysteresis softens the
    stiffness, their responses steepen)."""
    model = models.get_model(model_id)
    p = np.array([1.0, 5.0, 20.0]) * model.u_ref * model.k_ref * 0.01
    d = sweep.design(model, p, sweep.SweepSettings())
    ok = np.isfinite(d.A_top)
    assert ok.any()
    assert not d.fold[ok].any()
    np.testing.assert_array_less(d.slowdown[ok], 1.3)


def test_slowdown_max_is_validated():
    for bad in (0.5, math.inf, -1.0):
        with pytest.raises(sweep.SweepError, match="slowdown_max"):
            sweep.SweepSettings(slowdown_max=bad)
    assert sweep.SweepSettings(slowdown_max=1.0).slowdown_max == 1.0


@pytest.mark.parametrize("model_id", ["bilinear_offset", "offcenter_clearance", "bilinear+valanis"])
def test_forced_response_bias_spline_matches_the_solved_bias(model_id):
    """The bias of the asymmetric laws, solved at 9 amplitudes and splined between, is the
    solved bias on the resonant region to 1e-5 of the amplitude (and the response with it)."""
    model = models.get_model(model_id)
    for a_top in (0.5 * model.u_ref, 2 * model.u_ref, 10 * model.u_ref):
        A = a_top * np.linspace(1 / math.sqrt(2), 1, sweep._TRACK_POINTS)[:-1]
        exact = hb.bias(model, A)
        np.testing.assert_allclose(hb._bias_sampled(model, A), exact, rtol=0, atol=1e-5 * a_top)


def test_forced_response_solves_where_the_fixed_point_does_not_settle(monkeypatch):
    """clearance+quadratic_damping near its peak (a case of the default study's grid): the
    fixed-point map in W has slope about -1 there, its iterates still alternate by 1e-6
    after 60 steps. The bisection fallback must run and solve the response equation."""
    model = models.get_model("clearance+quadratic_damping", {"b": 0.2, "c": 1.2, "cnl": 0.8})
    p = 4911.240942008715
    A = np.linspace(0.9, 1.2, 49)
    calls = []
    bisect = hb._frf_bisect
    monkeypatch.setattr(hb, "_frf_bisect", lambda *a: calls.append(a[-1].sum()) or bisect(*a))
    fr = hb.forced_response(model, p, A, with_bias=True)
    assert calls and max(calls) >= 3  # the fallback ran on the unsettled lanes
    u0 = hb._bias_sampled(model, A)
    r = hb._restoring(model, A, u0)
    for side in ("lo", "hi"):
        W = fr[f"W_{side}"]
        ok = np.isfinite(W)
        assert ok.sum() >= 10
        res = ((r.keq - model.m * W**2) ** 2 + (W * hb._ceq(model, A, W, r)) ** 2) / (p / A) ** 2 - 1
        assert np.max(np.abs(res[ok])) < 1e-10
    w = fr["W_hi"][np.isfinite(fr["W_hi"])]
    assert np.all(np.diff(w) < 0)  # one branch: W_hi falls with A through the unsettled lanes
