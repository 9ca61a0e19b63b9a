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


# --------------------------------------------------------------------------
# the top of the frequency response, where the sweep holds its lag
# --------------------------------------------------------------------------


def _rising_top(model, p):
    """The largest phase-resonance amplitude on a rising branch at each force (the design's A_top)."""
    out = []
    for r in hb.amplitudes_at_forces(model, p):
        r = np.asarray(r)
        out.append(r[sweep.rising_branch(model, r, False)].max())
    return np.array(out)


def test_amplitude_peak_matches_the_closed_forms():
    """Linear (zeta 0.32): A_max = p / (2 k zeta sqrt(1 - zeta^2)) at W_n sqrt(1 - 2 zeta^2).
    Quadratic damping alone (ceq = 8/(3 pi) cnl W A): |Z|^2 = (k - m x)^2 + (kappa A x)^2
    in x = W^2 is least at x = k m / (m^2 + kappa^2 A^2), where p = k kappa A^2 /
    sqrt(m^2 + kappa^2 A^2) (log-linear between the scan's amplitudes: 1e-4)."""
    p = np.array([1.0, 10.0, 100.0])
    lin = models.get_model("linear", {"c": 60.0})
    z, wn = 60.0 / (2 * math.sqrt(K * M)), math.sqrt(K / M)
    a, w = hb.amplitude_peak(lin, p, _rising_top(lin, p))
    np.testing.assert_allclose(a, p / (2 * K * z * math.sqrt(1 - z**2)), rtol=1e-12)
    np.testing.assert_allclose(w, wn * math.sqrt(1 - 2 * z**2), rtol=1e-8)
    quad = models.get_model("quadratic_damping", {"c": 0.0, "cnl": 8.0})
    kap = 8 * 8.0 / (3 * math.pi)
    a, w = hb.amplitude_peak(quad, p, _rising_top(quad, p))
    np.testing.assert_allclose(K * kap * a**2 / np.sqrt(M**2 + kap**2 * a**2), p, rtol=1e-4)
    np.testing.assert_allclose(w**2, K * M / (M**2 + kap**2 * a**2), rtol=2e-4)
    assert w[-1] < 0.97 * wn  # below the phase resonance, more so the larger the amplitude


def test_amplitude_peak_stays_on_the_bounded_branch_of_a_softening_response():
    """cubic_softening: the top of the response the sweep rides, just above the phase-resonance
    amplitude (viscous damping), not the escape branch beyond the potential barrier."""
    model = models.get_model("cubic_softening")
    p = np.array([0.05, 0.2, 0.5])
    top = _rising_top(model, p)
    a, w = hb.amplitude_peak(model, p, top)
    f_pr = hb.phase_resonance(model, top)["f_res"]
    assert np.all(a >= top) and np.all(a <= top * (1 + 1e-3))
    assert np.all(w / (2 * math.pi) < f_pr) and np.all(w / (2 * math.pi) > 0.999 * f_pr)


def test_rate_is_held_at_the_amplitude_peak():
    """clearance+quadratic_damping at a default-study grid point (c 3.2, cnl 2.4): the phase
    resonance (9.15 Hz) has a damping ratio of 1.01, the response peaks at about 2.4 Hz; the
    rate holds the lag there (sigma and f at the peak: about 15x slower) or, where the peak lies
    below the band, at the band's low end. A lightly damped linear resonance keeps its rate
    (f_amp = f_r sqrt(1 - 2 zeta^2))."""
    model = models.get_model("clearance+quadratic_damping", {"c": 3.2, "cnl": 2.4})
    p = np.array([14723.924014, 195639.640882])
    s = sweep.SweepSettings(lag=0.15, lag_rel=0.001, max_cycles=1e5)
    d = sweep.design(model, p, s)
    a, w = hb.amplitude_peak(model, p, d.A_top, with_bias=True)
    f_amp = w / (2 * math.pi)
    assert f_amp[0] == pytest.approx(2.39, rel=0.01) and d.f_peak[0] == pytest.approx(9.15, rel=0.01)
    assert f_amp[1] < d.f_lo[1]  # the second level peaks below the band (quasi-static)
    f_r = np.maximum(f_amp, d.f_lo)
    sig = np.array([sweep.amplitude_relaxation(model, a[i], 2 * math.pi * f_r[i]) for i in range(2)])
    sig = np.minimum(sig, 2 * math.pi * f_r * d.zeta)
    np.testing.assert_allclose(d.rate, sig * f_r * s.lag_rel / d.slowdown, rtol=1e-9)
    old = d.sigma * d.f_peak * s.lag_rel / d.slowdown  # at the phase resonance
    assert np.all(d.rate < old / 10)
    lin = models.get_model("linear")
    q = np.array([0.1, 1.0]) * lin.u_ref * lin.k_ref
    dl = sweep.design(lin, q, sweep.SweepSettings())
    z = dl.zeta
    np.testing.assert_allclose(
        dl.rate * dl.slowdown, dl.sigma * dl.f_peak * np.minimum(0.05 * z, 2e-4) * (1 - 2 * z**2), rtol=1e-6
    )


def test_band_edge_is_judged_on_the_observed_part_of_the_band():
    """The extraction starts after t_settle: an up sweep over 1 -> 11 Hz in 100 s (0.1 Hz/s)
    with t_settle 20 s is observed from 3 Hz. A largest response there (a response falling
    across the band) is at the band's edge, as at the end; inside, it is a resonance."""
    from obsstudy.physics.linearity import time_status

    args = (1.0, 1.0, 11.0, 0.0, 1.0)  # u_amp, f_lo, f_hi, margin, u_ref
    assert time_status(0, 3.0 + 0.01, *args, "up", 20.0, 100.0) == "band_edge"  # within a cycle
    assert time_status(0, 3.5, *args, "up", 20.0, 100.0) == "ok"
    assert time_status(0, 1.02, *args, "down", 20.0, 100.0) == "band_edge"  # the end of the band
    assert time_status(0, 3.0 + 0.01, *args, "down", 20.0, 100.0) == "ok"  # seen from 11 to 1 Hz
    assert time_status(0, 8.995, *args, "down", 20.0, 100.0) == "band_edge"  # seen from 9 Hz
    assert time_status(0, 3.0 + 0.01, *args) == "ok"  # defaults: up sweep, no settle, from 1 Hz
