"""Tests of the swept-sine engine (src/obsstudy/physics/engine.py).

References are independent of the engine: scipy's DOP853 on the smooth ODE,
event-driven solve_ivp integrations of the exact stick/slip dynamics for the
Jenkins and Coulomb elements, and closed-form linear results. The extraction
of the references is ``engine.extract_series`` (the same tracker code as the
kernel), so the comparisons measure the integration only.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from obsstudy.physics import elements as el
from obsstudy.physics import engine as E
from obsstudy.physics.models import get_model

# --------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------


def sweep_f(f0, f1, T):
    return lambda t: f0 + (f1 - f0) * np.asarray(t) / T


def excitation(p_amp, f0, f1, T):
    beta = (f1 - f0) / T
    two_pi = 2.0 * math.pi
    return lambda t: p_amp * math.sin(two_pi * (f0 * t + 0.5 * beta * t * t))


def run_one(model, p_amp, f0, f1, T, dt, t_settle, **kw):
    r = E.run_sweeps(model.kinds, model.pars[None], model.m, p_amp, f0, f1, T, dt, t_settle, **kw)
    return r


def dense_grid(T, fmax, per_cycle):
    return np.linspace(0.0, T, int(math.ceil(T * fmax * per_cycle)) + 1)


def smooth_reference(force, m, p_amp, f0, f1, T, t_settle, w_scale):
    """DOP853 (rtol 1e-10, atol 1e-13 scaled) + extract_series on dense output."""
    p = excitation(p_amp, f0, f1, T)

    def rhs(t, y):
        return [y[1], (p(t) - force(y[0], y[1])) / m]

    sol = solve_ivp(
        rhs,
        (0.0, T),
        [0.0, 0.0],
        method="DOP853",
        rtol=1e-10,
        atol=[1e-13, 1e-13 * w_scale],
        dense_output=True,
    )
    assert sol.success
    t = dense_grid(T, max(f0, f1), 60)
    y = sol.sol(t)
    return E.extract_series(t, y[0], y[1], sweep_f(f0, f1, T), t_settle)


def _collect(samples, t, u, v):
    samples.append((np.atleast_1d(t), np.atleast_1d(u), np.atleast_1d(v)))


def _series(samples):
    t = np.concatenate([s[0] for s in samples])
    u = np.concatenate([s[1] for s in samples])
    v = np.concatenate([s[2] for s in samples])
    order = np.argsort(t, kind="stable")
    t, u, v = t[order], u[order], v[order]
    keep = np.concatenate([[True], np.diff(t) > 1e-12])
    return t[keep], u[keep], v[keep]


def _collect_phase(samples, grid, t, sol):
    """Collect the dense output of one phase on the grid points inside it; its end time."""
    t_end = sol.t[-1]
    inside = grid[(grid > t) & (grid < t_end)]
    if inside.size:
        y = sol.sol(inside)
        _collect(samples, inside, y[0], y[1])
    return t_end


def _slip_phase(p, m, c, k, f_slip, direction, t, T, u, v):
    """One slip phase of m u'' + c u' + k u + f_slip = p(t) from (t, u, v),
    DOP853 up to the velocity zero crossing in ``direction`` (terminal event)."""

    def rhs(tt, y):
        return [y[1], (p(tt) - c * y[1] - k * y[0] - f_slip) / m]

    def ev(tt, y):
        return y[1]

    ev.terminal = True
    ev.direction = direction
    return solve_ivp(
        rhs, (t, T), [u, v], method="DOP853", rtol=1e-11, atol=[1e-14, 1e-12], dense_output=True, events=ev
    )


def coulomb_reference(m, c, k, fc, p_amp, f0, f1, T, per_cycle=80):
    """Exact stick/slip dynamics of m u'' + c u' + k u + Fc sgn(u') = p(t) from
    rest: solve_ivp (DOP853) per slip phase with a v = 0 event, breakaway
    times from a fine scan of the closed-form stick force plus brentq."""
    p = excitation(p_amp, f0, f1, T)
    grid = dense_grid(T, max(f0, f1), per_cycle)
    scan = 1.0 / (400.0 * max(f0, f1))
    samples = []
    t, u, v = 0.0, 0.0, 0.0
    stuck = abs(p(0.0) - k * u) <= fc
    s = 0.0
    while t < T:
        if stuck:
            g = lambda tt: abs(p(tt) - k * u) - fc  # noqa: E731
            ta = t
            tb = None
            while ta < T:
                tn = min(ta + scan, T)
                if g(tn) > 0.0:
                    tb = brentq(g, ta, tn, xtol=1e-15)
                    break
                ta = tn
            inside = grid[(grid > t) & (grid < (tb if tb is not None else T + 1))]
            _collect(samples, inside, np.full(inside.shape, u), np.zeros(inside.shape))
            if tb is None:
                break
            t = tb
            s = 1.0 if p(t) - k * u > 0 else -1.0
            v = 0.0
            _collect(samples, t, u, 0.0)
            stuck = False
            continue

        sol = _slip_phase(p, m, c, k, s * fc, -s, t, T, u, v)
        t_end = _collect_phase(samples, grid, t, sol)
        if sol.status != 1:
            _collect(samples, t_end, sol.y[0, -1], sol.y[1, -1])
            break
        t = sol.t_events[0][0]
        u = sol.y_events[0][0][0]
        v = 0.0
        _collect(samples, t, u, 0.0)
        force = p(t) - k * u
        if abs(force) <= fc:
            stuck = True
        else:
            s = 1.0 if force > 0 else -1.0
    return _series(samples)


def jenkins_reference(m, c, k0, k1, fs, p_amp, f0, f1, T, per_cycle=80):
    """Exact elasto-slip (Jenkins) dynamics from rest: stick phases integrate
    (u, v, R) with R' = k1 v and stop when |R| reaches Fs; slip phases hold
    R = +-Fs and stop when v returns to zero (solve_ivp DOP853 with events)."""
    p = excitation(p_amp, f0, f1, T)
    grid = dense_grid(T, max(f0, f1), per_cycle)
    samples = []
    t, u, v, r = 0.0, 0.0, 0.0, 0.0
    stuck = True
    s = 0.0
    guard = 0
    while t < T and guard < 100000:
        guard += 1
        if stuck:

            def rhs(tt, y):
                return [y[1], (p(tt) - c * y[1] - k0 * y[0] - y[2]) / m, k1 * y[1]]

            def up(tt, y):
                return y[2] - fs

            def dn(tt, y):
                return y[2] + fs

            up.terminal = dn.terminal = True
            up.direction = 1
            dn.direction = -1
            sol = solve_ivp(
                rhs,
                (t, T),
                [u, v, r],
                method="DOP853",
                rtol=1e-11,
                atol=[1e-14, 1e-12, 1e-11],
                dense_output=True,
                events=(up, dn),
            )
        else:
            sol = _slip_phase(p, m, c, k0, s * fs, -s, t, T, u, v)
        t_end = _collect_phase(samples, grid, t, sol)
        _collect(samples, t_end, sol.y[0, -1], sol.y[1, -1])
        if sol.status != 1:
            break
        t = t_end
        u, v = sol.y[0, -1], sol.y[1, -1]
        if stuck:
            s = 1.0 if sol.y[2, -1] > 0 else -1.0
            stuck = False
        else:
            v = 0.0
            r = s * fs
            stuck = True
    return _series(samples)


def rel(a, b):
    return abs(a - b) / abs(b)


# --------------------------------------------------------------------------
# building blocks
# --------------------------------------------------------------------------


def test_sin2pi_matches_libm():
    c = np.concatenate([np.linspace(-3.0, 3.0, 20001), np.random.default_rng(0).uniform(0, 8000, 20000)])
    got = np.array([E.sin2pi(x) for x in c[::7]])
    want = np.sin(2 * np.pi * (c[::7] - np.round(c[::7])))
    assert np.max(np.abs(got - want)) < 1e-15


def test_hermite_extremum_exact_for_cubic():
    # u(t) = -(t - 0.3)^2 (t + 2) has a maximum at t = 0.3 with u = 0
    def u(t):
        return -((t - 0.3) ** 2) * (t + 2.0)

    def v(t):
        return -2.0 * (t - 0.3) * (t + 2.0) - (t - 0.3) ** 2

    s, up = E.hermite_extremum(1.0, u(0.0), v(0.0), u(1.0), v(1.0))
    assert abs(s - 0.3) < 1e-12 and abs(up) < 1e-14


def test_extract_series_sine_and_envelope():
    f = 5.0
    t = np.arange(0, 20.0, 1.0 / (40 * f))
    tc, width = 11.3, 3.0
    env = 0.01 * np.exp(-(((t - tc) / width) ** 2))
    denv = env * (-2 * (t - tc) / width**2)
    w = 2 * np.pi * f
    u = env * np.sin(w * t) + 1e-4
    v = denv * np.sin(w * t) + env * w * np.cos(w * t)
    res = E.extract_series(t, u, v, lambda tt: 100.0 + tt, t_settle=1.0)
    # true extremes from a 100x finer sampling of the same signal
    tf = np.arange(1.0, 20.0, 1.0 / (4000 * f))
    uf = 0.01 * np.exp(-(((tf - tc) / width) ** 2)) * np.sin(w * tf) + 1e-4
    assert res["u_max"] == pytest.approx(uf.max(), rel=1e-7)
    assert res["u_min"] == pytest.approx(uf.min(), rel=1e-7)
    assert res["u_mean"] == pytest.approx(1e-4, rel=2e-2)
    assert abs(res["t_res"] - tc) < 0.02  # << a period (0.2 s)
    assert res["f_res"] == pytest.approx(100.0 + res["t_res"], rel=1e-12)
    # pure sine, no drift: amplitude to ~(w h)^4 / 384
    u2 = 0.02 * np.sin(w * t)
    v2 = 0.02 * w * np.cos(w * t)
    r2 = E.extract_series(t, u2, v2, np.full(t.shape, 7.0), 0.0)
    assert r2["u_amp"] == pytest.approx(0.02, rel=2e-6)
    assert r2["f_res"] == 7.0


def test_extract_series_validation():
    t = np.linspace(0, 1, 10)
    with pytest.raises(ValueError, match="same length"):
        E.extract_series(t, t[:-1], t, lambda x: x, 0.0)
    with pytest.raises(ValueError, match="increasing"):
        E.extract_series(t[::-1], t, t, lambda x: x, 0.0)
    with pytest.raises(ValueError, match="finite"):
        E.extract_series(t, np.full(10, np.nan), t, lambda x: x, 0.0)


# --------------------------------------------------------------------------
# engine vs DOP853 on smooth models
# --------------------------------------------------------------------------

SMOOTH_CASES = [
    # model, p_amp [N], f_start, f_end [Hz], duration [s]
    ("linear", 0.5, 9.7, 10.4, 80.0),
    ("cubic_hardening", 0.3, 9.8, 10.8, 100.0),
    ("cubic_softening", 0.25, 10.4, 9.4, 100.0),  # down sweep
    ("arctan_pos", 0.5, 9.7, 10.5, 80.0),
]


def _force_of(model):
    P = model.params
    c = P["c"]
    if model.id == "linear":
        return lambda u, v: P["k"] * u + c * v
    if model.id.startswith("cubic"):
        return lambda u, v: P["k"] * u + P["knl"] * u**3 + c * v
    if model.id.startswith("arctan"):
        return lambda u, v: P["k"] * u + P["alpha"] * math.atan(P["beta"] * u) + c * v
    raise KeyError(model.id)


@pytest.mark.parametrize("mid,p_amp,f0,f1,T", SMOOTH_CASES)
def test_engine_vs_dop853_smooth(mid, p_amp, f0, f1, T):
    M = get_model(mid)
    dt = 1.0 / (40.0 * max(f0, f1))
    res = run_one(M, p_amp, f0, f1, T, dt, 5.0)
    ref = smooth_reference(_force_of(M), M.m, p_amp, f0, f1, T, 5.0, 2 * np.pi * f1)
    assert res.status[0] == 0
    # spec: f_res within 0.05 %, u_amp within 0.2 %. Observed at 40 steps per
    # period: f_res 3e-6..8e-6, u_amp 1.0e-4..1.1e-4 (RK4's numerical damping
    # against zeta ~ 0.4 %; 1.3e-5 at 60 and 3e-6 at 80 steps per period)
    assert rel(res.f_res[0], ref["f_res"]) < 2e-5
    assert rel(res.u_amp[0], ref["u_amp"]) < 2e-4
    assert abs(res.u_mean[0] - ref["u_mean"]) < 2e-5 * ref["u_amp"]
    # the resonance is inside the band, not at an end
    assert min(f0, f1) + 0.05 < res.f_res[0] < max(f0, f1) - 0.05


def test_linear_slow_sweep_tends_to_steady_state():
    """At 5e-4 Hz/s (0.4 Hz band in 800 s, about 0.0036 Hz per time constant
    1/(zeta w_n)) the sweep is quasi-static: u_amp = p/(c w_n) within 0.2 %
    (1 % required), f_res = the damped peak f_n sqrt(1 - 2 zeta^2) within the
    sweep delay (3.6e-4 here, shrinking ~ linearly with the rate), and the
    delay cancels in the mean of the up and down sweeps."""
    M = get_model("linear")
    k, m, c = M.params["k"], M.m, M.params["c"]
    wn = math.sqrt(k / m)
    fn = wn / (2 * math.pi)
    zeta = c / (2 * m * wn)
    f_peak = fn * math.sqrt(1 - 2 * zeta**2)
    p = 0.5
    f0 = np.array([fn - 0.2, fn + 0.2])
    f1 = np.array([fn + 0.2, fn - 0.2])
    r = E.run_sweeps(M.kinds, M.pars[None].repeat(2, 0), m, p, f0, f1, 800.0, 1 / (40 * (fn + 0.2)), 10.0)
    A = p / (c * wn)
    assert np.all(np.abs(r.u_amp / A - 1) < 2e-3)
    assert np.all(np.abs(r.f_res / f_peak - 1) < 5e-4)
    assert r.f_res[0] > f_peak > r.f_res[1]  # delay: later in either direction
    assert abs(0.5 * (r.f_res[0] + r.f_res[1]) / f_peak - 1) < 2e-5


# --------------------------------------------------------------------------
# hysteretic elements
# --------------------------------------------------------------------------


def test_jenkins_vs_event_reference():
    M = get_model("elasto_slip")  # m=1, c=1, k0=100, k1=80, Fs=12
    P = M.params
    fs = P["mu"] * P["Nf"]
    p_amp, f0, f1, T = 6.0, 1.3, 2.6, 100.0
    dt = 1.0 / (40.0 * f1)
    res = run_one(M, p_amp, f0, f1, T, dt, 5.0)
    t, u, v = jenkins_reference(M.m, P["c"], P["k0"], P["k1"], fs, p_amp, f0, f1, T)
    ref = E.extract_series(t, u, v, sweep_f(f0, f1, T), 5.0)
    assert ref["u_amp"] > 1.2 * fs / P["k1"]  # slips every cycle
    # spec 0.5 %; observed 8e-5 (u_amp) and 1.7e-4 (f_res) at 40 steps per period
    assert rel(res.u_amp[0], ref["u_amp"]) < 5e-4
    assert rel(res.f_res[0], ref["f_res"]) < 5e-4
    # 4x finer step: the engine converges to the reference
    fine = run_one(M, p_amp, f0, f1, T, dt / 4, 5.0)
    assert rel(fine.u_amp[0], ref["u_amp"]) < 2e-5


def test_valanis_runs_and_converges():
    M = get_model("valanis")
    f0, f1, T = 180.0, 240.0, 4.0
    dt = 1.0 / (40.0 * f1)
    a = run_one(M, 200.0, f0, f1, T, dt, 0.5)
    b = run_one(M, 200.0, f0, f1, T, dt / 8, 0.5)
    assert a.status[0] == 0
    assert rel(a.u_amp[0], b.u_amp[0]) < 2e-3
    assert rel(a.f_res[0], b.f_res[0]) < 2e-3


# --------------------------------------------------------------------------
# Coulomb friction
# --------------------------------------------------------------------------

COULOMB = get_model("coulomb_friction")  # m=1.5, c=0.8, k=6e3, Fc=0.85


@pytest.mark.parametrize(
    "p_amp,f0,f1,T",
    [
        (5.0, 9.6, 10.6, 40.0),  # p >> 4 Fc / pi: slips all the time (after the start)
        (1.2, 8.0, 9.0, 10.0),  # below resonance: sticks twice per cycle
        (2.0, 9.5, 10.7, 30.0),  # breakaway from rest, then mostly slip
    ],
)
def test_coulomb_vs_event_reference(p_amp, f0, f1, T):
    P = COULOMB.params
    dt = 1.0 / (40.0 * max(f0, f1))
    res = run_one(COULOMB, p_amp, f0, f1, T, dt, 1.0)
    t, u, v = coulomb_reference(COULOMB.m, P["c"], P["k"], P["Fc"], p_amp, f0, f1, T)
    ref = E.extract_series(t, u, v, sweep_f(f0, f1, T), 1.0)
    assert res.status[0] == 0
    # observed at 40 steps per period: u_amp 2e-6..7e-5, f_res <= 4e-6; the
    # error falls ~h^5 (5e-8 at 160 steps per period): the stick/slip events
    # are located to the accuracy of the RK4 steps themselves
    assert rel(res.u_amp[0], ref["u_amp"]) < 2e-4
    assert rel(res.f_res[0], ref["f_res"]) < 2e-5
    assert abs(res.u_mean[0] - ref["u_mean"]) < 2e-5 * ref["u_amp"]
    fine = run_one(COULOMB, p_amp, f0, f1, T, dt / 4, 1.0)
    assert rel(fine.u_amp[0], ref["u_amp"]) < 1e-6


def test_coulomb_step_convergence_high_force():
    p_amp, f0, f1, T = 5.0, 9.4, 10.8, 60.0
    dt = 1.0 / (40.0 * f1)
    a = run_one(COULOMB, p_amp, f0, f1, T, dt, 2.0)
    b = run_one(COULOMB, p_amp, f0, f1, T, dt / 16, 2.0)
    # the 40-step run differs from the 16x finer one by RK4's numerical damping
    # (~7e-5 here, as for the smooth models), not by the stick/slip logic
    assert rel(a.u_amp[0], b.u_amp[0]) < 2e-4
    assert rel(a.f_res[0], b.f_res[0]) < 2e-5
    assert a.u_amp[0] > 0.05  # far above the stick range


def test_coulomb_stick_when_force_below_friction():
    r = E.run_sweeps(
        COULOMB.kinds, COULOMB.pars[None].repeat(2, 0), COULOMB.m, [0.8, 0.849], 9.0, 11.0, 20.0, 1 / 440, 0.0
    )
    assert np.all(r.status == 0)
    assert np.all(np.abs(r.u_amp) <= 1e-12)
    assert np.all(r.u_max == 0.0) and np.all(r.u_min == 0.0)
    assert np.all(np.isnan(r.f_res))  # no motion: no resonance frequency


def test_coulomb_free_decay_ends_stuck():
    """Released with a velocity and no force, the Coulomb oscillator decays by
    about 2 Fc/k per half cycle and then sticks for good at |u| <= Fc/k."""
    k, fc = COULOMB.params["k"], COULOMB.params["Fc"]
    early = E.run_sweeps(
        COULOMB.kinds, COULOMB.pars[None], COULOMB.m, 0.0, 9.0, 11.0, 5.0, 1 / 440, 0.0, v_init=0.05
    )
    late = E.run_sweeps(
        COULOMB.kinds, COULOMB.pars[None], COULOMB.m, 0.0, 9.0, 11.0, 5.0, 1 / 440, 3.0, v_init=0.05
    )
    a0 = 0.05 / math.sqrt(k / COULOMB.m)
    assert a0 - 2 * fc / k < early.u_max[0] < a0
    assert late.u_max[0] == late.u_min[0]  # at rest
    assert abs(late.u_max[0]) <= fc / k
    assert np.isnan(late.f_res[0])


@pytest.mark.parametrize(
    "state,row",
    [(el.JENKINS, [3e3, 2.0, 0, 0]), (el.VALANIS, [3e3, 300.0, 2.0, 0.7])],
    ids=["jenkins", "valanis"],
)
def test_coulomb_with_state_element_scalar_path(state, row):
    """COULOMB together with a state element (not in the catalogue) runs the
    scalar automaton; it converges with the step and is batch invariant."""
    kinds = np.array([el.SPRING, state, el.COULOMB, el.VISCOUS])
    pars = np.array([[6e3, 0, 0, 0], row, [0.5, 0, 0, 0], [0.8, 0, 0, 0]], float)
    P = np.repeat(pars[None], 3, 0)
    kw = dict(kinds=kinds, m=1.5, f_start=9.0, f_end=14.0, duration=20.0, t_settle=2.0)
    a = E.run_sweeps(pars=P, p_amp=[0.3, 3.0, 8.0], dt=1 / 560, **kw)
    b = E.run_sweeps(pars=P, p_amp=[0.3, 3.0, 8.0], dt=1 / 560 / 8, **kw)
    assert np.all(a.status == 0)
    assert np.all(np.abs(a.u_amp - b.u_amp) <= 2e-3 * b.u_amp)
    one = E.run_sweeps(pars=P[1:2], p_amp=[3.0], dt=1 / 560, **kw)
    assert one.u_amp[0] == a.u_amp[1] and one.f_res[0] == a.f_res[1]


@pytest.mark.parametrize("p_amp,f0,f1,T", [(1.2, 8.0, 9.0, 10.0), (5.0, 9.6, 10.6, 40.0)])
def test_coulomb_scalar_path_vs_event_reference(p_amp, f0, f1, T):
    """The scalar automaton (COULOMB with a state element) against the exact
    stick/slip reference: a Jenkins element whose slider never slips (Fs far
    above any force) is a spring k1 in parallel, so k0 + k1 is the Coulomb
    oscillator of COULOMB. Same tolerances as the lane path's reference test."""
    P = COULOMB.params
    k1 = P["k"] / 3.0
    kinds = np.array([el.SPRING, el.JENKINS, el.COULOMB, el.VISCOUS])
    pars = np.array([[P["k"] - k1, 0, 0, 0], [k1, 1e9, 0, 0], [P["Fc"], 0, 0, 0], [P["c"], 0, 0, 0]])
    t, u, v = coulomb_reference(COULOMB.m, P["c"], P["k"], P["Fc"], p_amp, f0, f1, T)
    ref = E.extract_series(t, u, v, sweep_f(f0, f1, T), 1.0)
    dt = 1.0 / (40.0 * max(f0, f1))
    res = E.run_sweeps(kinds, pars[None], COULOMB.m, p_amp, f0, f1, T, dt, 1.0)
    assert res.status[0] == 0
    # observed at 40 steps per period: u_amp 2e-6 and 7e-5, f_res 6e-9 and 4e-6
    assert rel(res.u_amp[0], ref["u_amp"]) < 2e-4
    assert rel(res.f_res[0], ref["f_res"]) < 2e-5
    assert abs(res.u_mean[0] - ref["u_mean"]) < 2e-5 * ref["u_amp"]
    fine = E.run_sweeps(kinds, pars[None], COULOMB.m, p_amp, f0, f1, T, dt / 4, 1.0)
    assert rel(fine.u_amp[0], ref["u_amp"]) < 1e-6  # observed 5.5e-8


# --------------------------------------------------------------------------
# divergence, batching, threads
# --------------------------------------------------------------------------


def _batch(model, p, f0, f1, T, dt):
    n = len(p)
    return dict(
        kinds=model.kinds,
        pars=np.repeat(model.pars[None], n, 0),
        m=model.m,
        p_amp=np.asarray(p, float),
        f_start=f0,
        f_end=f1,
        duration=T,
        dt=dt,
        t_settle=1.0,
    )


def test_divergence_flagged_and_isolated():
    M = get_model("cubic_softening")
    kw = _batch(M, [0.1, 20.0, 0.3], 9.0, 11.0, 10.0, 1 / 440)
    for u_limit, code in ((1.0, E.STATUS_DIVERGED), (None, E.STATUS_NON_FINITE)):
        r = E.run_sweeps(**kw, u_limit=u_limit)
        assert list(r.status) == [0, code, 0]
        assert np.isnan([r.u_amp[1], r.u_max[1], r.u_min[1], r.f_res[1], r.t_res[1], r.u_mean[1]]).all()
        assert r.n_steps[1] < r.n_steps[0] == 4400
        for j in (0, 2):
            alone = E.run_sweeps(
                **{**kw, "pars": kw["pars"][j : j + 1], "p_amp": kw["p_amp"][j : j + 1]}, u_limit=u_limit
            )
            for f in ("u_max", "u_min", "u_amp", "f_res", "t_res"):
                assert getattr(r, f)[j] == getattr(alone, f)[0]


@pytest.mark.parametrize("mid", ["cubic_hardening", "coulomb_friction", "piecewise_linear+elasto_slip"])
def test_batch_invariance_and_threads(mid):
    M = get_model(mid)
    rng = np.random.default_rng(1)
    n = 37  # more than one lane group, ragged
    pars = np.repeat(M.pars[None], n, 0)
    pars[:, 0, 0] *= rng.uniform(0.9, 1.1, n)  # host stiffness varies per system
    p = rng.uniform(0.05, 2.0, n)
    dt = np.where(np.arange(n) % 3 == 0, 1 / 500, 1 / 450)
    T = rng.uniform(5.0, 7.0, n)  # step counts differ within a lane group
    kw = dict(
        kinds=M.kinds, pars=pars, m=M.m, p_amp=p, f_start=9.0, f_end=11.0, duration=T, dt=dt, t_settle=1.0
    )
    r1 = E.run_sweeps(**kw, threads=1)
    r2 = E.run_sweeps(**kw, threads=2)
    fields = ("u_max", "u_min", "u_amp", "u_mean", "f_res", "t_res", "status", "n_steps")
    fields += ("h2", "h3", "h2_phase", "h3_phase")
    for f in fields + ("harmonics", "fs_u", "fs_v", "fs_r"):
        np.testing.assert_array_equal(getattr(r1, f), getattr(r2, f))
    assert np.all(r1.n_steps == np.ceil(T / dt - 1e-9))
    # alone, a system's group shares one sweep (its excitation is evaluated once per
    # step for the group); in the batch, sweeps differ per lane: same numbers
    for j in (0, 5, 36):
        alone = E.run_sweeps(
            **{
                **kw,
                "pars": pars[j : j + 1],
                "p_amp": p[j : j + 1],
                "dt": dt[j : j + 1],
                "duration": T[j : j + 1],
            }
        )
        for f in fields:
            assert getattr(alone, f)[0] == getattr(r1, f)[j] or (
                np.isnan(getattr(alone, f)[0]) and np.isnan(getattr(r1, f)[j])
            )
        for f in ("fs_u", "fs_v", "fs_r"):
            np.testing.assert_array_equal(getattr(alone, f)[0], getattr(r1, f)[j])
    # reversing the batch order changes nothing
    rev = E.run_sweeps(**{**kw, "pars": pars[::-1], "p_amp": p[::-1], "dt": dt[::-1], "duration": T[::-1]})
    np.testing.assert_array_equal(rev.u_amp[::-1], r1.u_amp)


def test_initial_conditions_free_decay():
    M = get_model("linear")
    r = E.run_sweeps(M.kinds, M.pars[None], M.m, 0.0, 9.0, 11.0, 3.0, 1 / 440, 0.0, u_init=0.01)
    assert r.u_max[0] == pytest.approx(0.01, rel=1e-12)  # the first sample
    assert r.t_res[0] == 0.0
    assert -0.01 < r.u_min[0] < -0.009  # half a period of decay


def test_step_is_duration_over_ceil():
    M = get_model("linear")
    r = run_one(M, 0.1, 9.0, 11.0, 1.0, 0.3, 0.0)
    assert r.n_steps[0] == 4 and r.dt[0] == 0.25
    r = run_one(M, 0.1, 9.0, 11.0, 1.0, 0.25, 0.0)
    assert r.n_steps[0] == 4


# --------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------


def test_validation_messages():
    M = get_model("cubic_hardening")
    good = dict(
        kinds=M.kinds,
        pars=M.pars[None],
        m=M.m,
        p_amp=0.1,
        f_start=9.0,
        f_end=11.0,
        duration=1.0,
        dt=1e-3,
        t_settle=0.0,
    )
    E.run_sweeps(**good)
    bad = [
        (dict(pars=np.zeros((1, 2, 4))), "pars must have shape"),
        (dict(kinds=M.kinds.astype(float)), "kinds must be integers"),
        (dict(kinds=np.array([0, 3, 42])), "not an element code"),
        (dict(m=-1.0), "m must be > 0"),
        (dict(p_amp=np.nan), "p_amp must be finite"),
        (dict(p_amp=[0.1, 0.2]), "length n_sys"),
        (dict(dt=0.0), "dt must be > 0"),
        (dict(dt=2.0), "dt must be <= duration"),
        (dict(t_settle=1.0), "t_settle must be < duration"),
        (dict(f_end=-1.0), "f_end must be > 0"),
        (dict(u_limit=np.nan), r"u_limit must be a number \(inf allowed\)"),
        (dict(u_limit=0.0), "u_limit must be > 0"),
        (dict(duration=np.inf), "duration must be finite"),
        (dict(z_init=1.0), "z_init must be 0"),
        (dict(pars=np.full((1, 3, 4), np.inf)), "pars must be finite"),
    ]
    for change, msg in bad:
        with pytest.raises(ValueError, match=msg):
            E.run_sweeps(**{**good, **change})
    two_coulomb = np.array([el.SPRING, el.COULOMB, el.COULOMB])
    with pytest.raises(ValueError, match="at most one COULOMB"):
        E.run_sweeps(**{**good, "kinds": two_coulomb})
    two_arctan = np.array([el.SPRING, el.ARCTAN, el.ARCTAN])  # the scalar path fuses one
    with pytest.raises(ValueError, match="at most one ARCTAN element per model, got 2"):
        E.run_sweeps(**{**good, "kinds": two_arctan})
    nine_springs = np.array([el.SPRING] * 9)  # the scalar paths carry 8 as one tuple
    with pytest.raises(
        ValueError, match=r"at most 8 static elements \(spring, stops, cubic, arctan\) per model, got 9"
    ):
        E.run_sweeps(**{**good, "kinds": nine_springs, "pars": np.ones((1, 9, 4))})
    J = get_model("elasto_slip")
    with pytest.raises(ValueError, match="z_init must satisfy"):
        E.run_sweeps(J.kinds, J.pars[None], J.m, 1.0, 1.0, 3.0, 1.0, 1e-3, 0.0, z_init=20.0)
    with pytest.raises(ValueError, match="threads"):
        E.run_sweeps(**good, threads=0)


def test_cache_second_process_does_not_compile():
    """The kernels are cached on disk: a fresh process loads them instead of
    compiling."""
    M = get_model("cubic_hardening")  # make sure the cache is written
    E.run_sweeps(M.kinds, M.pars[None], M.m, 0.1, 9.0, 11.0, 0.5, 1e-3, 0.0)
    code = (
        "import time, numpy as np\n"
        "t0 = time.perf_counter()\n"
        "from obsstudy.physics import engine as E\n"
        "from obsstudy.physics.models import get_model\n"
        "M = get_model('cubic_hardening')\n"
        "E.run_sweeps(M.kinds, M.pars[None], M.m, 0.1, 9.0, 11.0, 0.5, 1e-3, 0.0)\n"
        "s = E._kernel_serial.stats\n"
        "print(len(s.cache_hits), len(s.cache_misses), time.perf_counter() - t0)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env={**os.environ}
    )
    assert out.returncode == 0, out.stderr
    hits, misses, secs = out.stdout.split()
    assert int(hits) >= 1 and int(misses) == 0
    assert float(secs) < 15.0


def test_cache_guard_flushes_on_elements_change(monkeypatch):
    """A changed elements.py (new hash) flushes the engine's cache index once."""
    disps = E._cached_dispatchers()
    assert E._run_lanes in disps and E._kernel_parallel in disps
    flushed = []
    for d in disps:
        monkeypatch.setattr(d._cache, "flush", lambda d=d: flushed.append(d))
    name = f"test-elements-hash-{os.getpid()}"
    path = os.path.join(disps[0]._cache._cache_path, name)
    try:
        assert E._guard_cache(name) is True  # no stamp yet: flush
        assert len(flushed) == len(disps)
        assert E._guard_cache(name) is False  # same hash: nothing to do
        with open(path, "w") as fh:
            fh.write("stale")
        assert E._guard_cache(name) is True
    finally:
        if os.path.exists(path):
            os.remove(path)
