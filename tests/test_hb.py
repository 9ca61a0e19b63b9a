"""Harmonic balance (src/obsstudy/physics/hb.py) against the spec's closed forms.

The reference formulas below are written out per model from the closed-form
table of the physics reference (section 3; not via hb.closed_form), with the paper's
Table 1 parameters taken from the model's params dict.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy.integrate import IntegrationWarning, quad, solve_ivp
from scipy.optimize import brentq

from obsstudy.physics import elements as el
from obsstudy.physics import hb
from obsstudy.physics import models as M

RTOL = 1e-10  # numerical DF vs closed forms (achieved: ~1e-13)
W_TEST = 37.0  # [rad/s] frequency for ceq comparisons
FACTORS = (0.5, 0.99, 1.01, 2.0, 10.0)


@pytest.fixture(autouse=True)
def _no_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        yield


def H(r):
    """Spec section 3: one-sided engagement fraction."""
    r = np.asarray(r, dtype=float)
    out = np.where(r >= 1, 0.0, 1.0)
    inside = np.abs(r) < 1
    ri = np.where(inside, r, 0.0)
    val = (math.pi / 2 - np.arcsin(ri) - ri * np.sqrt(1 - ri**2)) / math.pi
    return np.where(inside, val, out)


def jenkins_spec(k1, fs, A, W):
    """Spec eqs. 27-28 (the elasto-slip row of the table, without k0 and c)."""
    A = np.asarray(A, dtype=float)
    keq = np.full(A.shape, float(k1))
    ceq = np.zeros(A.shape)
    s = A > fs / k1
    phi = np.arccos(1 - 2 * fs / (k1 * A[s]))
    keq[s] = k1 / math.pi * (phi - np.sin(2 * phi) / 2)
    ceq[s] = 4 * fs / (math.pi * W * A[s]) * (1 - fs / (k1 * A[s]))
    return keq, ceq


def spec_table(mid, P, A, W):
    """(keq, ceq) of the spec's table for single model ``mid``, parameters P."""
    A = np.asarray(A, dtype=float)
    one = np.ones_like(A)
    c = P["c"] * one
    if mid == "linear":
        return P["k"] * one, c
    if mid == "piecewise_linear":
        return P["k1"] + (P["k2"] - P["k1"]) * 2 * H(P["b"] / A), c
    if mid == "preloaded_piecewise_linear":
        return (P["k1"] + (P["k2"] - P["k1"]) * H(P["b"] / A) + (P["k3"] - P["k2"]) * H(P["g"] / A)), c
    if mid == "bilinear":
        return (P["k1"] + P["k2"]) / 2 * one, c
    if mid == "bilinear_offset":
        return P["k1"] + (P["k2"] - P["k1"]) * H(P["b"] / A), c
    if mid == "clearance":
        return P["k2"] * 2 * H(P["b"] / A), c
    if mid == "offcenter_clearance":
        return P["k2"] * (H(P["g"] / A) + H(P["b"] / A)), c
    if mid == "saturation":
        return P["k1"] + (P["k2"] - P["k1"]) * 2 * H(P["b"] / A), c
    if mid.startswith("cubic_"):
        return P["k"] + 0.75 * P["knl"] * A**2, c
    if mid.startswith("arctan_"):
        a, b = P["alpha"], P["beta"]
        return P["k"] + 2 * a / (b * A**2) * (np.sqrt(1 + b**2 * A**2) - 1), c
    if mid == "quadratic_damping":
        return P["k"] * one, c + 8 / (3 * math.pi) * P["cnl"] * W * A
    if mid == "coulomb_friction":
        return P["k"] * one, c + 4 * P["Fc"] / (math.pi * W * A)
    if mid == "elasto_slip":
        k, d = jenkins_spec(P["k1"], P["mu"] * P["Nf"], A, W)
        return P["k0"] + k, c + d
    raise KeyError(mid)


def thresholds(mid, P):
    """Amplitude thresholds [m] of the single models (where the DF has a kink)."""
    table = {
        "piecewise_linear": ("b",),
        "preloaded_piecewise_linear": ("b", "g"),
        "bilinear_offset": ("b",),
        "clearance": ("b",),
        "offcenter_clearance": ("g", "b"),
        "saturation": ("b",),
    }
    if mid in table:
        return [P[n] for n in table[mid]]
    if mid.startswith("cubic_"):
        return [math.sqrt(P["k"] / abs(P["knl"]))]
    if mid.startswith("arctan_"):
        return [1 / P["beta"]]
    if mid == "elasto_slip":
        return [P["mu"] * P["Nf"] / P["k1"]]
    return [0.01, 0.05]  # no threshold: linear, bilinear, quadratic, Coulomb


SPEC_MODELS = [mid for mid in M.SINGLE if mid != "valanis"]


def _amplitudes(ths):
    return np.array(sorted(f * t for t in ths for f in FACTORS))


# --------------------------------------------------------------------------
# describing function vs the spec table
# --------------------------------------------------------------------------


@pytest.mark.parametrize("mid", SPEC_MODELS)
def test_numerical_df_matches_spec_table(mid):
    m = M.get_model(mid)
    A = _amplitudes(thresholds(mid, m.params))
    k_ref, c_ref = spec_table(mid, m.params, A, W_TEST)
    k, c = hb.describing_function(m, A, W=W_TEST)
    kscale = max(abs(m.k_small()), 1.0) + np.max(np.abs(k_ref))
    np.testing.assert_allclose(k, k_ref, rtol=RTOL, atol=RTOL * kscale)
    np.testing.assert_allclose(c, c_ref, rtol=RTOL)


@pytest.mark.parametrize("mid", ["arctan_pos", "arctan_neg", "cubic_hardening", "piecewise_linear"])
def test_df_whole_amplitude_range(mid):
    """Accuracy holds over amplitude_range (arctan up to beta A = 1e3: graded panels).

    The spec's eq. 19 form (sqrt(1 + x^2) - 1)/x^2 cancels catastrophically
    for x = beta A << 1 (relative error ~1e-16/x^2); the test uses the
    identical 1/(sqrt(1 + x^2) + 1) there.
    """
    m = M.get_model(mid)
    A = np.geomspace(*hb.amplitude_range(m), 60)
    if mid.startswith("arctan_"):
        P = m.params
        k_ref = P["k"] + 2 * P["alpha"] * P["beta"] / (np.sqrt(1 + (P["beta"] * A) ** 2) + 1)
    else:
        k_ref, _ = spec_table(mid, m.params, A, W_TEST)
    k, _ = hb.describing_function(m, A, W=W_TEST)
    np.testing.assert_allclose(k, k_ref, rtol=1e-11)


def test_closed_form_per_element_matches_spec_and_numerical():
    for mid in SPEC_MODELS:
        m = M.get_model(mid)
        A = _amplitudes(thresholds(mid, m.params))
        k_ref, c_ref = spec_table(mid, m.params, A, W_TEST)
        k, c = hb.closed_form(m, A, W_TEST)
        np.testing.assert_allclose(k, k_ref, rtol=1e-12, atol=1e-9, err_msg=mid)
        np.testing.assert_allclose(c, c_ref, rtol=1e-12, err_msg=mid)


@pytest.mark.parametrize("mid", [i for i in M.COMBINATION_IDS if not i.endswith("valanis")])
def test_closed_form_vs_numerical_combinations(mid):
    m = M.get_model(mid)
    L = hb.length_scales(m)
    A = np.concatenate([f * L for f in (0.3, 0.99, 1.01, 3.0, 30.0)])
    for W in (5.0, W_TEST):
        k_cf, c_cf = hb.closed_form(m, A, W)
        k, c = hb.describing_function(m, A, W=W)
        kscale = np.max(np.abs(k_cf)) + max(m.k_small(), 1.0)
        np.testing.assert_allclose(k, k_cf, rtol=RTOL, atol=RTOL * kscale)
        np.testing.assert_allclose(c, c_cf, rtol=RTOL)


def test_closed_form_not_available():
    with pytest.raises(NotImplementedError):
        hb.closed_form(M.get_model("valanis"), [1e-4], 10.0)
    with pytest.raises(NotImplementedError):
        hb.closed_form(M.get_model("cubic_hardening+valanis"), [1e-3], 10.0)
    with pytest.raises(NotImplementedError):  # smoothed Jenkins
        hb.closed_form(M.get_model("elasto_slip", {"s": 10.0}), [0.5], 10.0)


def test_describing_function_shapes_and_defaults():
    m = M.get_model("cubic_softening")
    A = np.array([[1e-3, 1e-2], [3e-2, 1.0]])
    k, c = hb.describing_function(m, A)  # W = None: ceq at W_r
    assert k.shape == c.shape == (2, 2)
    assert np.isnan(c[1, 1]) and k[1, 1] < 0  # beyond the fold: keq < 0
    k2, c2 = hb.describing_function(m, A, W=np.sqrt(np.abs(k) / m.m))
    np.testing.assert_allclose(c[:, :1], c2[:, :1])
    k0, _ = hb.describing_function(m, [0.0, -1.0, np.nan], W=1.0)
    assert np.all(np.isnan(k0))
    # scalar input -> 0-d arrays
    k, c = hb.describing_function(M.get_model("linear"), 0.01, W=10.0)
    assert k.shape == () and float(k) == pytest.approx(6e3, rel=1e-14)


def test_ceq_of_hysteresis_scales_as_one_over_w():
    m = M.get_model("elasto_slip")
    A = np.array([0.3, 1.0])
    _, c1 = hb.describing_function(m, A, W=2.0)
    _, c2 = hb.describing_function(m, A, W=8.0)
    np.testing.assert_allclose((c1 - m.c) * 2.0, (c2 - m.c) * 8.0, rtol=1e-13)


# --------------------------------------------------------------------------
# hysteretic elements
# --------------------------------------------------------------------------


def test_jenkins_loop_energy():
    """Loop area of the exact Jenkins element, closed loop <R du> = 4 Fs (A - Fs/k1)."""
    m = M.get_model("elasto_slip")
    k1, fs = m.params["k1"], m.params["mu"] * m.params["Nf"]
    for A in (0.16, 0.3, 1.0, 20.0):
        th, w, z = hb.loop(m, A)
        energy = np.sum(w * z * A * np.cos(th))  # int R du, du = A cos th dth
        assert energy == pytest.approx(4 * fs * (A - fs / k1), rel=1e-12)
        assert np.max(np.abs(z)) == pytest.approx(fs, rel=1e-14)
    th, w, z = hb.loop(m, 0.1)  # stuck: no dissipation
    assert abs(np.sum(w * z * np.cos(th))) < 1e-13 * fs
    np.testing.assert_allclose(z, k1 * 0.1 * np.sin(th), rtol=1e-12, atol=1e-13)


def test_jenkins_translation_invariant_mean_zero():
    m = M.get_model("elasto_slip")
    mf = hb.mean_force(m, [0.1, 0.5, 2.0], [0.3, -0.2, 1.0])
    k0 = m.params["k0"]
    np.testing.assert_allclose(mf, k0 * np.array([0.3, -0.2, 1.0]), rtol=1e-12)


def _valanis_params(m):
    P = m.params
    return P["E0"], P["Et"], P["sigma0"], P["kappa"]


def test_valanis_first_loading_slope_and_slip_line():
    m = M.get_model("valanis")
    E0, Et, s0, kappa = _valanis_params(m)
    lam = E0 / (s0 * (1 - kappa * Et / E0))
    # slope E0 at first loading from rest
    du = 1e-6 / lam
    u = np.linspace(0.0, du, 11)
    F = el.hysteretic_path(m.kinds, m.pars, u, 0.0)
    assert F[1] / u[1] == pytest.approx(E0, rel=1e-6)
    assert F[-1] / du == pytest.approx(E0, rel=1e-5)
    # slip line after enough travel
    u = np.linspace(0.0, 60.0 / lam, 20001)
    F = el.hysteretic_path(m.kinds, m.pars, u, 0.0)
    line = Et * u + s0 * (1 - Et / E0)
    assert F[-1] == pytest.approx(line[-1], rel=1e-3)
    assert abs(F[-1] - line[-1]) < 1e-6 * s0
    # the converged loop of hb sits on the slip line at its reversal
    A = 100.0 / lam
    th, w, z = hb.loop(m, A)
    top = np.argmin(np.abs(th - math.pi / 2))
    assert z[top] == pytest.approx(Et * A + s0 * (1 - Et / E0), rel=1e-6)
    # small amplitude limit: keq -> k0 + E0; loop area ~ A^3, so W ceq_h ~ lambda A E0
    W = 100.0
    for x in (1e-6, 1e-4):
        k, c = hb.describing_function(m, [x / lam], W=W)
        assert k[0] == pytest.approx(m.params["k0"] + E0, rel=10 * x)
        assert 0 < (c[0] - m.c) * W < x * E0


@pytest.mark.parametrize(
    "u0, f0, du",
    [
        (0.0, 0.0, 1e-9),
        (0.0, 0.0, 1e-5),
        (0.0, 0.0, 1e-3),
        (1e-4, 20.0, -3e-4),
        (1e-4, -20.0, 5e-5),
        (2e-4, 40.0, -1e-2),
        (0.0, 49.0, 1e-6),
    ],
)
def test_valanis_exact_map_against_dop853_and_rk4(u0, f0, du):
    """elements.valanis_map (closed form + monotone root) vs eq. 30 integrated
    by DOP853 at rtol 1e-13 and by the engine's RK4 step, sub-stepped finely."""
    m = M.get_model("valanis")
    E0, Et, s0, kappa = _valanis_params(m)
    d = 1.0 if du > 0 else -1.0
    sol = solve_ivp(
        lambda u, f: [el.valanis_slope(E0, Et, s0, kappa, u, f[0], d)],
        (u0, u0 + du),
        [f0],
        method="DOP853",
        rtol=1e-13,
        atol=1e-13 * s0,
    )
    exact = el.valanis_map(E0, Et, s0, kappa, u0, f0, du)
    assert exact == pytest.approx(sol.y[0, -1], rel=1e-11, abs=1e-11 * s0)
    n = 20000
    f, h = f0, du / n
    for i in range(n):
        f = el.valanis_update(E0, Et, s0, kappa, u0 + i * h, f, h)
    assert exact == pytest.approx(f, rel=1e-10, abs=1e-10 * s0)


def test_valanis_step_exact_names_the_map_increments():
    """The engine's lanes hold the coefficients of valanis_coefficients, take one
    RK4 step (valanis_update_ab) in every system and redo those
    valanis_step_exact names with valanis_step_ab: that must be valanis_step
    itself, bit for bit, over increments from far below to far above the switch
    (VALANIS_RK4_MAX relaxation), both directions, states on and off the slip
    line, du = 0 included; and both kinds must occur."""
    m = M.get_model("valanis")
    E0, Et, s0, kappa = _valanis_params(m)
    lam = el.valanis_lambda(E0, Et, s0, kappa)
    a, b, Q, B = el.valanis_coefficients(E0, Et, s0, kappa)
    rng = np.random.default_rng(3)
    line = s0 * (1 - Et / E0)  # F_V - Et u on the slip line
    kinds = set()
    for _ in range(4000):
        u = rng.uniform(-5.0, 5.0) / lam
        y = rng.choice([rng.uniform(-1.0, 1.0) * line, line, -line])
        du = rng.choice([0.0, 1.0]) * rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(-4.0, 1.0) / lam
        fv = Et * u + y
        exact = el.valanis_step_exact(E0, Et, b, Q, B, u, fv, du)
        kinds.add(bool(exact))
        if exact:
            split = el.valanis_step_ab(E0, Et, a, b, Q, B, u, fv, du)
        else:
            split = el.valanis_update_ab(E0, Et, a, b, u, fv, du)
        assert split == el.valanis_step(E0, Et, s0, kappa, u, fv, du)
    assert kinds == {True, False}


def valanis_reference(E0, Et, s0, kappa, A):
    """Independent steady loop of eq. 30: y = F - Et u obeys dy/du = psi(+-y).

    Symmetric loop: the upward branch runs from y = -Y at u = -A to +Y at
    u = +A with int_{-Y}^{Y} dy / psi(y) = 2A. keq and W ceq from the up
    branch (the down branch is its mirror image), integrated with DOP853.
    """
    lam = E0 / (s0 * (1 - kappa * Et / E0))
    a = lam / E0

    def psi(y):
        return E0 * (1 - a * y) / (1 - kappa * a * y) - Et

    ystar = s0 * (1 - Et / E0)

    def travel(Y):
        with warnings.catch_warnings():  # log singularity of 1/psi at y* (top test)
            warnings.simplefilter("ignore", IntegrationWarning)
            return quad(lambda y: 1 / psi(y), -Y, Y, epsabs=0, epsrel=1e-13, limit=200)[0] - 2 * A

    top = ystar * (1 - 1e-12)
    # beyond ~9/lambda the reversal lies on the slip line to double precision
    Y = brentq(travel, 0.0, top, xtol=1e-15 * ystar) if travel(top) > 0 else ystar
    sol = solve_ivp(
        lambda u, y: psi(y), (-A, A), [-Y], method="DOP853", rtol=1e-13, atol=1e-13 * s0, dense_output=True
    )
    x, w = np.polynomial.legendre.leggauss(200)
    th = 0.5 * math.pi * x
    u = A * np.sin(th)
    F = Et * u + sol.sol(u)[0]
    s1 = 2 * np.sum(0.5 * math.pi * w * F * np.sin(th))
    c1 = 2 * np.sum(0.5 * math.pi * w * F * np.cos(th))
    return s1 / (math.pi * A), c1 / (math.pi * A)


def test_valanis_df_against_independent_integration():
    m = M.get_model("valanis")
    E0, Et, s0, kappa = _valanis_params(m)
    lam = E0 / (s0 * (1 - kappa * Et / E0))
    A = np.array([0.1, 1.0, 3.0, 10.0, 100.0, 1000.0]) / lam
    W = 50.0
    k, c = hb.describing_function(m, A, W=W)
    for i, a in enumerate(A):
        kh, wch = valanis_reference(E0, Et, s0, kappa, a)
        assert k[i] - m.params["k0"] == pytest.approx(kh, rel=1e-8)
        assert (c[i] - m.c) * W == pytest.approx(wch, rel=1e-8)


def test_loop_convergence_criterion():
    """Two consecutive cycles from the returned state differ by < CYCLE_TOL * scale."""
    for mid, A in (("valanis", 3e-6), ("valanis", 2e-4), ("elasto_slip", 0.4), ("bilinear+valanis", 1e-3)):
        m = M.get_model(mid)
        st = hb._state_element(m)
        c1 = hb._steady_loop(m, st, A, 0.1 * A)
        c2 = hb._cycle(m, st, A, 0.1 * A, c1.z_end, c1.layout)
        scale = min(st.f_ref, st.k_stick * A)
        assert np.max(np.abs(c2.z - c1.z)) < hb.CYCLE_TOL * scale


# --------------------------------------------------------------------------
# bias
# --------------------------------------------------------------------------


def test_bias_bilinear_closed_form():
    """Mean of k1 u + (k2-k1) max(u, 0) over u = u0 + A sin th vanishes for u0 = -r A,

    -k1 r + (k2-k1)/(2 pi) [2 sqrt(1-r^2) - r (pi - 2 asin r)] = 0 (r independent of A).
    """
    m = M.get_model("bilinear")
    k1, k2 = m.params["k1"], m.params["k2"]
    r = brentq(
        lambda r: (
            -k1 * r
            + (k2 - k1) / (2 * math.pi) * (2 * math.sqrt(1 - r * r) - r * (math.pi - 2 * math.asin(r)))
        ),
        -1,
        1,
        xtol=1e-16,
    )
    A = np.array([1e-4, 0.05, 3.0])
    np.testing.assert_allclose(hb.bias(m, A), -r * A, rtol=1e-11)
    assert r < 0  # the mean moves to the softer side (k2 < k1 for u > 0)
    assert np.all(np.abs(hb.mean_force(m, A, -r * A)) < 1e-11 * k1 * A)


def test_bias_symmetric_models_have_zero_mean():
    """For every model flagged symmetric the unbiased cycle has zero mean force."""
    for mid in M.ALL_IDS:
        m = M.get_model(mid)
        L = hb.length_scales(m)
        A = np.array([0.5, 2.0, 20.0]) * (L.max() if L.size else 0.01)
        mf = hb.mean_force(m, A, np.zeros_like(A))
        _, w, _ = hb.loop(m, A[0])
        scale = np.abs(hb.describing_function(m, A, W=1.0)[0]) * A + 1.0
        if m.symmetric:
            np.testing.assert_allclose(mf, 0.0, atol=1e-11 * scale.max(), err_msg=mid)
            np.testing.assert_array_equal(hb.bias(m, A), 0.0)
        else:
            assert np.max(np.abs(mf)) > 1e-4 * scale.min(), mid


def test_bias_offcenter_clearance():
    m = M.get_model("offcenter_clearance")
    g, b = m.params["g"], m.params["b"]
    A = np.array([0.1, 0.15, 0.21, 0.25, 0.29, 0.31, 0.5, 2.0, 50.0])
    u0 = hb.bias(m, A)
    expect = np.where(A <= g, 0.0, np.where(A < (g + b) / 2, g - A, (g - b) / 2))
    assert np.all(np.abs(u0 - expect) <= 1e-9 * A), (u0, expect)
    assert np.all(np.abs(hb.mean_force(m, A, u0)) <= 1e-10 * m.params["k2"] * A)


def test_bias_asymmetric_with_hysteresis():
    for mid in ("bilinear_offset+elasto_slip", "preloaded_piecewise_linear+valanis"):
        m = M.get_model(mid)
        L = hb.length_scales(m)
        A = np.array([1.5, 5.0]) * L.max()
        u0 = hb.bias(m, A)
        assert np.all(u0 != 0)
        scale = hb.describing_function(m, A, W=1.0)[0] * A
        np.testing.assert_allclose(hb.mean_force(m, A, u0), 0.0, atol=1e-11 * scale.max())


# --------------------------------------------------------------------------
# phase resonance and roots
# --------------------------------------------------------------------------


def test_phase_resonance_linear():
    m = M.get_model("linear")
    k, c, mass = m.params["k"], m.c, m.m
    A = np.geomspace(1e-6, 1.0, 7)
    pr = hb.phase_resonance(m, A)
    W = math.sqrt(k / mass)
    np.testing.assert_allclose(pr["f_res"], W / (2 * math.pi), rtol=1e-14)
    np.testing.assert_allclose(pr["zeta_eq"], c / (2 * math.sqrt(k * mass)), rtol=1e-13)
    np.testing.assert_allclose(pr["p_amp"], c * W * A, rtol=1e-13)
    np.testing.assert_array_equal(pr["u0"], 0.0)
    assert set(pr) >= {"A", "u0", "keq", "ceq", "f_res", "zeta_eq", "p_amp"}


def test_phase_resonance_nan_where_keq_not_positive():
    m = M.get_model("clearance")
    pr = hb.phase_resonance(m, [0.1, 0.3])
    assert pr["keq"][0] == 0.0 and np.isnan(pr["f_res"][0]) and np.isnan(pr["p_amp"][0])
    assert np.isfinite(pr["p_amp"][1])


def test_phase_resonance_coulomb_evaluates_ceq_at_wr():
    m = M.get_model("coulomb_friction")
    A = np.array([1e-3, 0.1])
    pr = hb.phase_resonance(m, A)
    W = math.sqrt(m.params["k"] / m.m)
    np.testing.assert_allclose(pr["p_amp"], m.c * W * A + 4 * m.params["Fc"] / math.pi, rtol=1e-13)


def _assert_root(m, x, p, with_bias):
    """x is a root of p_amp = p: p_amp(x) = p to 1e-9, or (ill-conditioned,
    e.g. next to the keq = 0 edge where dp/dA is infinite) p_amp - p changes
    sign within x (1 +- 1e-11) (NaN beyond the edge counts as a sign change)."""
    q = hb.phase_resonance(m, np.array([x * (1 - 1e-11), x, x * (1 + 1e-11)]), with_bias)["p_amp"]
    if abs(q[1] / p - 1) < 1e-9:
        return
    lo, hi = q[0] - p, q[2] - p
    assert np.isnan(hi) or np.isnan(lo) or lo * hi <= 0, (x, p, q)


ROUND_TRIP = [
    ("linear", False),
    ("piecewise_linear", False),
    ("bilinear", True),
    ("offcenter_clearance", True),
    ("cubic_hardening", False),
    ("arctan_pos", False),
    ("quadratic_damping", False),
    ("saturation+coulomb_friction", False),
    ("elasto_slip", False),
    ("bilinear_offset+elasto_slip", True),
    ("valanis", False),
    ("cubic_softening+quadratic_damping", False),
]


@pytest.mark.parametrize("mid,with_bias", ROUND_TRIP)
def test_amplitudes_at_force_inverts_phase_resonance(mid, with_bias):
    m = M.get_model(mid)
    lo, hi = hb.amplitude_range(m)
    rng = np.random.default_rng(7)
    A = np.exp(rng.uniform(math.log(lo) + 1, math.log(hi) - 1, 6))
    pr = hb.phase_resonance(m, A, with_bias)
    ok = np.isfinite(pr["p_amp"])
    A, P = A[ok], pr["p_amp"][ok]
    roots = hb.amplitudes_at_forces(m, P, with_bias)
    for a, p, r in zip(A, P, roots):
        assert r == sorted(r)
        assert min(abs(x / a - 1) for x in r) < 1e-9
        for x in r:
            _assert_root(m, x, p, with_bias)
    assert hb.amplitudes_at_force(m, P[0], with_bias) == roots[0]


def test_cubic_softening_two_roots_on_valid_part():
    m = M.get_model("cubic_softening")
    k, knl = m.params["k"], m.params["knl"]
    a_edge = math.sqrt(4 * k / (3 * abs(knl)))  # keq = 0
    bb = hb.backbone(m)
    pmax = np.nanmax(bb["p_amp"])
    assert bb["A"][np.nanargmax(bb["p_amp"])] < a_edge
    assert np.nanmax(bb["A"][np.isfinite(bb["p_amp"])]) == pytest.approx(a_edge, rel=1e-13)
    roots = hb.amplitudes_at_force(m, 0.5 * pmax)
    assert len(roots) == 2 and roots[0] < roots[1] < a_edge
    np.testing.assert_allclose(hb.phase_resonance(m, roots)["p_amp"], 0.5 * pmax, rtol=1e-10)
    assert hb.amplitudes_at_force(m, 1.01 * pmax) == []
    assert len(hb.amplitudes_at_force(m, 0.999999 * pmax)) == 2  # refined maximum


def test_coulomb_below_threshold_has_no_root():
    m = M.get_model("coulomb_friction")
    fc = m.params["Fc"]
    assert hb.amplitudes_at_force(m, 0.9 * 4 * fc / math.pi) == []
    W = math.sqrt(m.params["k"] / m.m)
    p = 3.0
    (a,) = hb.amplitudes_at_force(m, p)
    assert a == pytest.approx((p - 4 * fc / math.pi) / (m.c * W), rel=1e-12)


def test_amplitudes_at_forces_vectorised():
    m = M.get_model("piecewise_linear")
    forces = np.geomspace(1e-3, 1e3, 25)
    many = hb.amplitudes_at_forces(m, forces)
    assert len(many) == forces.size
    assert many[3] == hb.amplitudes_at_force(m, forces[3])
    assert all(len(r) == 1 for r in many)
    a = np.array([r[0] for r in many])
    assert np.all(np.diff(a) > 0)
    assert hb.amplitudes_at_forces(m, []) == []


def test_amplitude_range():
    lo, hi = hb.amplitude_range(M.get_model("piecewise_linear"))
    assert lo == pytest.approx(1e-6 * 0.04) and hi == pytest.approx(1e3 * 0.04)
    lo, hi = hb.amplitude_range(M.get_model("offcenter_clearance"))
    assert lo == pytest.approx(1e-6 * 0.2) and hi == pytest.approx(1e3 * 0.4)
    lo, hi = hb.amplitude_range(M.get_model("linear"))
    assert lo == pytest.approx(1e-8) and hi == pytest.approx(10.0)
    m = M.get_model("elasto_slip")
    # elasto-slip: the largest scale is where the viscous term takes over
    # from the slider, 4 Fs / (pi W0 c) with W0 = sqrt((k0 + k1) / m)
    assert hb.amplitude_range(m)[1] == pytest.approx(1e3 * 4 * 12.0 / (np.pi * np.sqrt(180.0) * 1.0))
