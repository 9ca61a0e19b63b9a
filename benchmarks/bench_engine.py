"""Benchmark of the swept-sine engine: speed at equal accuracy, side by side.

Compares, on one core (numba threads 1), in one process and again in fresh ones (below):

* engine: ``obsstudy.physics.engine.run_sweeps`` (public API), the whole
  batch in one call, ``threads=1``;
* plain: a single-purpose batched RK4 kernel written here, the obvious
  compiled solution (numba ``@njit``, time loop outside, batch inside, one
  ``sin`` per stage time for the whole batch, the force law written out in
  plain arithmetic, no kink handling), with plain peak tracking (Hermite
  extremum at each velocity sign change after t_settle, the largest peak per
  side, f_res at the vertex of the parabola through the largest peak and its
  two neighbours);
* baseline ("what a user would write"): ``solve_ivp(method="RK45",
  rtol=1e-6, atol=1e-9)`` one simulation at a time, dense output at 40
  points per period of f_max, extracted with ``engine.extract_series``.

Excitation as in the engine: p(t) = p_amp sin(phi(t)), phi(t) = 2 pi
(f_start t + (f_end - f_start) t^2 / (2 duration)); zero initial conditions.

Cases
-----
(a) ``cubic``: cubic_hardening, m = 1.5 kg, c = 0.8 N s/m, k = 6e3 N/m,
    knl = 7e6 N/m^3; up-sweep 8 -> 13 Hz in 600 s; 64 force levels whose
    harmonic-balance phase-resonance amplitudes reach 2 cm; t_settle = 5 s.
    Reference: ``solve_ivp(method="DOP853", rtol=1e-10)`` on two levels.
(b) ``saturation``: the catalogue's saturation model (k1 = 5e3 N/m, k2 = 0,
    b = 0.04 m: a spring plus two stops, piecewise linear); down sweep
    9.4701 -> 5.0408 Hz in 6150 s (the full sweep, not shortened); 32 force
    levels 4.0128 N x (1 + 0.004 (j - 16)), level 16 = 4.0128 N, all of
    which jump down inside the sweep; t_settle = 5 s. Reference (nine
    levels): RK4 with every kink crossing located (regula falsi on the
    sub-step length, continued with the law of the new region), which keeps
    fourth order; an excursion that enters and leaves a region within one
    step is not resolved (grazing). Its own check (half the points per
    cycle) is reported.

In ``--quick`` mode the sweeps are 30 s (a) and 123 s (b), with 32 and 4
levels (the jump still happens in (b)).

Equal error: for each solver the step is refined along a ladder of points
per cycle of f_max (N, dt = 1 / (N f_max)) until two consecutive ladder
points give an error <= the target; the first of them is "the step needed".
Error = the largest relative error of u_amp or f_res over the reference
levels. At that step the run is timed again (best of a few) and reported as
wall time, steps per system and ns per system-step (wall / (systems x
steps)).

Output: a markdown table on stdout, and ``benchmarks/results/bench_engine.json``
(raw numbers) with ``benchmarks/results/bench_engine.md`` =
``render_markdown(json)`` (``--out DIR`` elsewhere). ``--quick``: a short
smoke version (shorter sweeps, fewer levels, < 60 s once compiled) that
writes nothing unless ``--out`` is given. ``--cold-compile``: also measure
the engine's JIT compile time in a fresh process with an empty cache.

Across processes: one process keeps one speed, and the next process may run
at another (the lane kernel up to 2x on the cubic case; the plain kernel
much less). The speed is set by where the process's allocations land
(PYTHONHASHSEED, which changes Python's own allocations before the kernel's,
reproduces it), so one run cannot place the engine / plain ratio. The chosen
steps are therefore timed again in ``--processes`` fresh processes, process i
with PYTHONHASHSEED = i (best of the same interleaved runs in each), and the
goals are judged on the median of their ratios as well.

Run from the project root: ``python benchmarks/bench_engine.py [--quick]``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np
from numba import njit
from scipy.integrate import solve_ivp

from obsstudy.physics import engine as E
from obsstudy.physics.elements import KIND_NAMES
from obsstudy.physics.models import get_model

RESULTS = Path(__file__).resolve().parent / "results"
JSON_NAME = "bench_engine.json"
MD_NAME = "bench_engine.md"

# ---------------------------------------------------------------------------
# the plain batched RK4 kernel ("the obvious compiled solution")
# ---------------------------------------------------------------------------

_TWO_PI = 2.0 * math.pi


@njit(inline="always")
def _force_cubic(u, k, knl, _a2, _a3):
    """k u + knl u^3 [N]."""
    return k * u + knl * u * u * u


@njit(inline="always")
def _force_pwl(u, k1, dk, a_up, a_dn):
    """k1 u plus two one-sided springs dk beyond a_up (u > a_up) and a_dn (u < a_dn) [N]."""
    f = k1 * u
    if u > a_up:
        f += dk * (u - a_up)
    if u < a_dn:
        f += dk * (u - a_dn)
    return f


@njit(inline="always")
def _sin_chirp(f0, half_beta, t):
    """sin(phi(t)), phi = 2 pi t (f0 + half_beta t), reduced to one cycle first."""
    c = t * (f0 + half_beta * t)
    return math.sin(_TWO_PI * (c - math.floor(c)))


@njit(inline="always")
def _hermite_peak(h, u0, v0, u1, v1):
    """Extremum (tau in [0, 1], value) of the cubic Hermite interpolant of one
    step of length h through (u0, v0) and (u1, v1), v0 and v1 of opposite sign."""
    a = 6.0 * (u0 - u1) + 3.0 * h * (v0 + v1)
    b = 6.0 * (u1 - u0) - 2.0 * h * (2.0 * v0 + v1)
    c = h * v0
    if abs(a) <= 1e-12 * (abs(b) + abs(c)):
        tau = -c / b if b != 0.0 else 0.5
    else:
        d = max(b * b - 4.0 * a * c, 0.0)
        q = -0.5 * (b + math.copysign(math.sqrt(d), b))
        tau = q / a
        if (tau < 0.0 or tau > 1.0) and q != 0.0:
            tau = c / q
    tau = min(max(tau, 0.0), 1.0)
    t2 = tau * tau
    t3 = t2 * tau
    y = (2.0 * t3 - 3.0 * t2 + 1.0) * u0 + (t3 - 2.0 * t2 + tau) * h * v0
    y += (3.0 * t2 - 2.0 * t3) * u1 + (t3 - t2) * h * v1
    return tau, y


@njit(inline="always")
def _peak_record(tr, j, s, t, y):
    """Side s (0: maxima of u, 1: maxima of -u) of system j gets a peak y at t.
    tr[j, s] = (t_last, y_last, t_a, y_a, t_b, y_b, t_c, y_c): the last peak,
    and the largest peak b with its predecessor a and successor c."""
    r = tr[j, s]
    if y > r[5]:
        r[2] = r[0]
        r[3] = r[1]
        r[4] = t
        r[5] = y
        r[6] = math.nan
        r[7] = math.nan
    elif math.isnan(r[7]) and r[0] == r[4]:
        r[6] = t
        r[7] = y
    r[0] = t
    r[1] = y


@njit(inline="always")
def _track(tr, j, t0, h, u0, v0, u1, v1):
    if v0 > 0.0 and v1 <= 0.0:
        tau, y = _hermite_peak(h, u0, v0, u1, v1)
        _peak_record(tr, j, 0, t0 + tau * h, y)
    elif v0 < 0.0 and v1 >= 0.0:
        tau, y = _hermite_peak(h, u0, v0, u1, v1)
        _peak_record(tr, j, 1, t0 + tau * h, -y)


def _tracker_new(n):
    tr = np.full((n, 2, 8), np.nan)
    tr[:, :, 5] = -np.inf
    return tr


def _tracker_result(tr, f_start, f_end, duration):
    """u_max, u_min, u_amp [m], f_res [Hz], t_res [s] (arrays) from the peak records:
    f_res at the parabola vertex through the largest peak and its neighbours
    (on the side of the larger |extreme|), clamped to half a peak spacing."""
    u_max = tr[:, 0, 5].copy()
    u_min = -tr[:, 1, 5]
    side = np.where(tr[:, 0, 5] >= tr[:, 1, 5], 0, 1)
    r = tr[np.arange(tr.shape[0]), side]
    ta, ya, tb, yb, tc, yc = (r[:, i] for i in range(2, 8))
    d1, d2, e1, e2 = tb - ta, tc - tb, yb - ya, yb - yc
    den = 2.0 * (d1 * e2 + d2 * e1)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(den > 0, (e1 * d2 * d2 - e2 * d1 * d1) / den, 0.0)
    s = np.clip(s, -0.5 * d1, 0.5 * d2)
    t_res = np.where(np.isfinite(s), tb + s, tb)
    return {
        "u_max": u_max,
        "u_min": u_min,
        "u_amp": 0.5 * (np.abs(u_max) + np.abs(u_min)),
        "f_res": f_start + (f_end - f_start) * t_res / duration,
        "t_res": t_res,
    }


def _make_plain_kernel(force):
    @njit(error_model="numpy")
    def kernel(minv, c, p_amp, q, f0, f1, duration, n_steps, t_settle, u, v, un, vn, tr):
        """Time loop outside, batch inside; one sin per stage time for the whole batch."""
        nb = p_amp.shape[0]
        h = duration / n_steps
        hh = 0.5 * h
        h6 = h / 6.0
        half_beta = 0.5 * (f1 - f0) / duration
        q0, q1, q2, q3 = q[0], q[1], q[2], q[3]
        sa = _sin_chirp(f0, half_beta, 0.0)
        for n in range(n_steps):
            t = n * h
            sb = _sin_chirp(f0, half_beta, t + hh)
            sc = _sin_chirp(f0, half_beta, (n + 1) * h)
            for j in range(nb):
                x = u[j]
                y = v[j]
                pa = p_amp[j] * sa
                pb = p_amp[j] * sb
                a1 = (pa - force(x, q0, q1, q2, q3) - c * y) * minv
                x2 = x + hh * y
                y2 = y + hh * a1
                a2 = (pb - force(x2, q0, q1, q2, q3) - c * y2) * minv
                x3 = x + hh * y2
                y3 = y + hh * a2
                a3 = (pb - force(x3, q0, q1, q2, q3) - c * y3) * minv
                x4 = x + h * y3
                y4 = y + h * a3
                a4 = (p_amp[j] * sc - force(x4, q0, q1, q2, q3) - c * y4) * minv
                un[j] = x + h6 * (y + 2.0 * (y2 + y3) + y4)
                vn[j] = y + h6 * (a1 + 2.0 * (a2 + a3) + a4)
            if t >= t_settle:
                for j in range(nb):
                    if (v[j] > 0.0) != (vn[j] > 0.0):
                        _track(tr, j, t, h, u[j], v[j], un[j], vn[j])
            for j in range(nb):
                u[j] = un[j]
                v[j] = vn[j]
            sa = sc

    return kernel


_plain_cubic = _make_plain_kernel(_force_cubic)
_plain_pwl = _make_plain_kernel(_force_pwl)


def plain_force_law(model):
    """(law, q) for the plain kernels from a catalogue model's elements
    (``.kinds``, ``.pars``, ``.m``): law "cubic" with q = (k, knl, 0, 0) for a
    spring [+ cubic] + viscous model, law "pwl" with q = (k1, dk, a_up, a_dn)
    for spring + stop_up + stop_down (equal dk) + viscous. Also returns c."""
    names = [KIND_NAMES[int(k)] for k in model.kinds]
    P = np.asarray(model.pars, dtype=float)
    by = {n: P[i] for i, n in enumerate(names)}
    if len(by) != len(names) or "viscous" not in by or "spring" not in by:
        raise ValueError(f"plain kernel: unsupported element list {names}")
    c = float(by["viscous"][0])
    rest = sorted(set(names) - {"spring", "viscous"})
    if rest in ([], ["cubic"]):
        knl = float(by["cubic"][0]) if rest else 0.0
        return "cubic", np.array([by["spring"][0], knl, 0.0, 0.0]), c
    if rest == ["stop_down", "stop_up"] and by["stop_up"][0] == by["stop_down"][0]:
        up, dn = by["stop_up"], by["stop_down"]
        return "pwl", np.array([by["spring"][0], up[0], up[1], dn[1]]), c
    raise ValueError(f"plain kernel: unsupported element list {names}")


def n_steps_for(duration, dt):
    """Steps of a sweep of ``duration`` at maximum step dt (the engine's rule)."""
    return max(int(math.ceil(duration / dt * (1.0 - 1e-12))), 1)


def plain_sweeps(model, p_amp, f_start, f_end, duration, dt, t_settle):
    """The plain batched RK4 kernel on one catalogue model at forces p_amp
    (float64[n_sys], N); f_start, f_end [Hz], duration, dt (maximum step),
    t_settle [s]. Returns a dict of float64[n_sys] (u_max, u_min, u_amp [m],
    f_res [Hz], t_res [s]) plus n_steps (int, steps per system)."""
    law, q, c = plain_force_law(model)
    p = np.array(p_amp, dtype=float, ndmin=1)
    n = n_steps_for(duration, dt)
    u, v, un, vn = (np.zeros(p.shape[0]) for _ in range(4))
    tr = _tracker_new(p.shape[0])
    kernel = _plain_cubic if law == "cubic" else _plain_pwl
    kernel(1.0 / model.m, c, p, q, f_start, f_end, duration, n, t_settle, u, v, un, vn, tr)
    out = _tracker_result(tr, f_start, f_end, duration)
    out["n_steps"] = n
    return out


# ---------------------------------------------------------------------------
# reference for the piecewise-linear case: RK4 with located kink crossings
# ---------------------------------------------------------------------------


@njit(inline="always")
def _region(u, v, a_up, a_dn):
    """1 beyond a_up, -1 beyond a_dn, 0 between; on a kink the side v points to."""
    if u > a_up or (u == a_up and v > 0.0):
        return 1
    if u < a_dn or (u == a_dn and v < 0.0):
        return -1
    return 0


@njit(inline="always")
def _rk4_frozen(reg, minv, c, pamp, q, f0, half_beta, t, u, v, h):
    """One RK4 step of length h with the linear law of region ``reg`` (extended)."""
    k1, dk, a_up, a_dn = q[0], q[1], q[2], q[3]
    kk = k1 + (dk if reg != 0 else 0.0)
    f_off = -dk * a_up if reg == 1 else (-dk * a_dn if reg == -1 else 0.0)
    pa = pamp * _sin_chirp(f0, half_beta, t)
    pb = pamp * _sin_chirp(f0, half_beta, t + 0.5 * h)
    pc = pamp * _sin_chirp(f0, half_beta, t + h)
    hh = 0.5 * h
    a1 = (pa - kk * u - f_off - c * v) * minv
    u2 = u + hh * v
    v2 = v + hh * a1
    a2 = (pb - kk * u2 - f_off - c * v2) * minv
    u3 = u + hh * v2
    v3 = v + hh * a2
    a3 = (pb - kk * u3 - f_off - c * v3) * minv
    u4 = u + h * v3
    v4 = v + h * a3
    a4 = (pc - kk * u4 - f_off - c * v4) * minv
    return u + h / 6.0 * (v + 2.0 * (v2 + v3) + v4), v + h / 6.0 * (a1 + 2.0 * (a2 + a3) + a4)


@njit(error_model="numpy")
def _reference_pwl(minv, c, p_amp, q, f0, f1, duration, n_steps, t_settle, tr):
    """Per system: RK4 at step duration / n_steps; a step whose end lies in
    another linear region is cut at the kink crossing (regula falsi, Illinois,
    on the sub-step length) and continued in the new region."""
    h = duration / n_steps
    half_beta = 0.5 * (f1 - f0) / duration
    a_up, a_dn = q[2], q[3]
    for j in range(p_amp.shape[0]):
        u = 0.0
        v = 0.0
        for n in range(n_steps):
            t = n * h
            t_end = (n + 1) * h
            for _sub in range(8):
                hs = t_end - t
                if hs <= 0.0:
                    break
                reg = _region(u, v, a_up, a_dn)
                u1, v1 = _rk4_frozen(reg, minv, c, p_amp[j], q, f0, half_beta, t, u, v, hs)
                reg1 = _region(u1, v1, a_up, a_dn)
                if reg == 1:
                    kink = a_up
                elif reg == -1:
                    kink = a_dn
                else:
                    kink = a_up if u1 > a_up else a_dn
                # same region, or an excursion that starts on the kink and
                # ends back within the step (grazing: not resolved)
                if reg1 == reg or u == kink:
                    if t >= t_settle:
                        _track(tr, j, t, hs, u, v, u1, v1)
                    u, v, t = u1, v1, t_end
                    break
                ta, ga, tb, gb = 0.0, u - kink, hs, u1 - kink
                side = 0
                tm = hs
                for _it in range(100):
                    tm = (ta * gb - tb * ga) / (gb - ga)
                    um, vm = _rk4_frozen(reg, minv, c, p_amp[j], q, f0, half_beta, t, u, v, tm)
                    gm = um - kink
                    if gm == 0.0 or tb - ta < 1e-14 * hs:
                        break
                    if (gm > 0.0) == (gb > 0.0):
                        tb, gb = tm, gm
                        if side == -1:
                            ga *= 0.5
                        side = -1
                    else:
                        ta, ga = tm, gm
                        if side == 1:
                            gb *= 0.5
                        side = 1
                    if abs(gm) < 1e-15 * abs(kink):
                        break
                um, vm = _rk4_frozen(reg, minv, c, p_amp[j], q, f0, half_beta, t, u, v, tm)
                if t >= t_settle:
                    _track(tr, j, t, tm, u, v, kink, vm)
                u, v, t = kink, vm, t + tm


def reference_pwl(model, p_amp, f_start, f_end, duration, dt, t_settle):
    """Kink-located RK4 reference for a piecewise-linear model (same output as ``plain_sweeps``)."""
    law, q, c = plain_force_law(model)
    if law != "pwl":
        raise ValueError("reference_pwl needs a piecewise-linear (spring + two stops) model")
    p = np.array(p_amp, dtype=float, ndmin=1)
    n = n_steps_for(duration, dt)
    tr = _tracker_new(p.shape[0])
    _reference_pwl(1.0 / model.m, c, p, q, f_start, f_end, duration, n, t_settle, tr)
    out = _tracker_result(tr, f_start, f_end, duration)
    out["n_steps"] = n
    return out


# ---------------------------------------------------------------------------
# cases, references, solvers
# ---------------------------------------------------------------------------

CUBIC_PARAMS = {"m": 1.5, "c": 0.8, "k": 6e3, "knl": 7e6}


def p_for_amplitude(A, m, c, k, knl):
    """HB phase resonance of the cubic oscillator: keq = k + 3/4 knl A^2,
    W = sqrt(keq / m), p = c W A [N] for amplitude A [m]."""
    keq = k + 0.75 * knl * A * A
    return c * math.sqrt(keq / m) * A


def make_cases(quick):
    """The two benchmark cases (full or --quick sizes)."""
    P = CUBIC_PARAMS
    n_cub = 32 if quick else 64
    p_top = p_for_amplitude(0.02, P["m"], P["c"], P["k"], P["knl"])
    sat_levels = 4.0128 * (1.0 + 0.004 * (np.arange(32) - 16))
    return [
        {
            "name": "cubic",
            "model": "cubic_hardening",
            "params": P,
            "p_amp": np.linspace(p_top / n_cub, p_top, n_cub),
            "f_start": 8.0,
            "f_end": 13.0,
            "duration": 30.0 if quick else 600.0,
            "t_settle": 5.0,
            "ref_levels": [n_cub - 1] if quick else [n_cub // 2 - 1, n_cub - 1],
            "rk45_levels": [n_cub - 1] if quick else [n_cub // 2 - 1, n_cub - 1],
            "reference": "DOP853",
        },
        {
            "name": "saturation",
            "model": "saturation",
            "params": {},
            "p_amp": sat_levels[8:24:4] if quick else sat_levels,
            "f_start": 9.4701,
            "f_end": 5.0408,
            "duration": 123.0 if quick else 6150.0,
            "t_settle": 5.0,
            "ref_levels": [2] if quick else [0, 4, 8, 12, 16, 20, 24, 28, 31],
            "rk45_levels": [2] if quick else [16],
            "reference": "kink-located RK4",
        },
    ]


def ivp_run(model, p_amp, case, method, rtol, atol, per_cycle):
    """One simulation with solve_ivp + the engine's offline extraction."""
    law, q, c = plain_force_law(model)
    f0, f1, T = case["f_start"], case["f_end"], case["duration"]
    half_beta = 0.5 * (f1 - f0) / T
    minv = 1.0 / model.m
    k, q1, q2, q3 = (float(x) for x in q)

    if law == "cubic":

        def rhs(t, y):
            u, v = y
            p = p_amp * math.sin(2.0 * math.pi * t * (f0 + half_beta * t))
            return [v, (p - k * u - q1 * u * u * u - c * v) * minv]

    else:

        def rhs(t, y):
            u, v = y
            p = p_amp * math.sin(2.0 * math.pi * t * (f0 + half_beta * t))
            f = k * u + (q1 * (u - q2) if u > q2 else 0.0) + (q1 * (u - q3) if u < q3 else 0.0)
            return [v, (p - f - c * v) * minv]

    sol = solve_ivp(rhs, (0.0, T), [0.0, 0.0], method=method, rtol=rtol, atol=atol, dense_output=True)
    if not sol.success:
        raise RuntimeError(sol.message)
    t = np.linspace(0.0, T, int(math.ceil(T * max(f0, f1) * per_cycle)) + 1)
    y = sol.sol(t)
    res = E.extract_series(t, y[0], y[1], lambda tt: f0 + (f1 - f0) * tt / T, case["t_settle"])
    return res, int(sol.nfev)


def run_solver(solver, model, case, p_amp, ppc):
    """u_amp, f_res (arrays) and steps per system of one solver at ppc points per cycle of f_max."""
    dt = 1.0 / (ppc * max(case["f_start"], case["f_end"]))
    args = (case["f_start"], case["f_end"], case["duration"], dt, case["t_settle"])
    if solver == "engine":
        r = E.run_sweeps(model.kinds, model.pars, model.m, p_amp, *args, threads=1)
        if (r.status != 0).any():
            raise RuntimeError(f"engine status {r.status.tolist()} at {ppc} points per cycle")
        return r.u_amp, r.f_res, int(r.n_steps.max())
    if solver == "plain":
        r = plain_sweeps(model, p_amp, *args)
    elif solver == "reference":
        r = reference_pwl(model, p_amp, *args)
    else:
        raise ValueError(solver)
    return r["u_amp"], r["f_res"], r["n_steps"]


def timed(fn):
    """(result, wall time [s], CPU time of this process [s]) of one call fn()."""
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - t0, time.process_time() - c0


def rel_errors(u_amp, f_res, ref):
    """Largest relative error of u_amp and of f_res over the reference levels."""
    lv = ref["levels"]
    eu = max(abs(u_amp[j] - a) / a for j, a in zip(lv, ref["u_amp"]))
    ef = max(abs(f_res[j] - f) / f for j, f in zip(lv, ref["f_res"]))
    return float(eu), float(ef)


def make_reference(model, case, quick):
    """Converged u_amp, f_res on the case's reference levels, with their own check."""
    lv = case["ref_levels"]
    p = case["p_amp"][lv]
    t0 = time.perf_counter()
    if case["reference"] == "DOP853":
        atol = [1e-13, 1e-13 * 2 * math.pi * max(case["f_start"], case["f_end"])]
        res = [ivp_run(model, pj, case, "DOP853", 1e-10, atol, 60)[0] for pj in p]
        u_amp = [r["u_amp"] for r in res]
        f_res = [r["f_res"] for r in res]
        how = "solve_ivp DOP853 rtol 1e-10 atol 1e-13 (scaled), dense output 60 points per cycle"
        check = None
    else:
        ppc = 100 if quick else 200
        u_amp, f_res, _ = run_solver("reference", model, case, p, ppc)
        u2, f2, _ = run_solver("reference", model, case, p, ppc // 2)
        how = f"RK4 with located kink crossings, {ppc} points per cycle of f_max"
        ref_h = {"levels": list(range(len(lv))), "u_amp": list(u_amp), "f_res": list(f_res)}
        eu, ef = rel_errors(u2, f2, ref_h)
        check = {"ppc": ppc // 2, "err_u_amp": eu, "err_f_res": ef}
    return {
        "how": how,
        "levels": lv,
        "p_amp": [float(x) for x in p],
        "u_amp": [float(x) for x in u_amp],
        "f_res": [float(x) for x in f_res],
        "self_check": check,
        "wall_s": time.perf_counter() - t0,
    }


def ladder(quick):
    """Points per cycle tried, coarse to fine (ratio 2^(1/4))."""
    top = 2000 if quick else 20000
    out, k = [], 0
    while True:
        n = int(round(20 * 2 ** (k / 4)))
        if n > top:
            return out
        out.append(n)
        k += 1


def equal_error(solver, model, case, ref, target, quick):
    """Walk the ladder until two consecutive points have error <= target."""
    rows, hit = [], None
    for ppc in ladder(quick):
        (u_amp, f_res, steps), wall, _ = timed(lambda: run_solver(solver, model, case, case["p_amp"], ppc))
        eu, ef = rel_errors(u_amp, f_res, ref)
        rows.append({"ppc": ppc, "steps": steps, "wall_s": wall, "err_u_amp": eu, "err_f_res": ef})
        ok = max(eu, ef) <= target
        if ok and hit is not None:
            break
        hit = ppc if ok else None
    return rows, hit


def best_times(model, case, chosen, repeat):
    """Best wall and CPU times [s] of interleaved runs at the chosen steps
    ({solver: points per cycle or None}) and the results of the last runs."""
    best = {s: math.inf for s in chosen}
    best_cpu = {s: math.inf for s in chosen}
    res = {}
    for _ in range(repeat):
        for s, ppc in chosen.items():
            if ppc is None:
                continue
            r, w, cpu = timed(lambda: run_solver(s, model, case, case["p_amp"], ppc))
            res[s] = r
            best[s] = min(best[s], w)
            best_cpu[s] = min(best_cpu[s], cpu)
    return best, best_cpu, res


def warm_up(model, case):
    """Compile or load both solvers' kernels on a 0.5 s sweep of the case (not timed)."""
    for s in ("engine", "plain"):
        run_solver(s, model, {**case, "duration": 0.5, "t_settle": 0.0}, case["p_amp"], 20)


def time_worker(name, quick, ppc_engine, ppc_plain, repeat):
    """One process of :func:`process_spread`: warm up, then the best interleaved
    wall times [s] of both solvers at the given steps (a JSON line on stdout)."""
    case = next(c for c in make_cases(quick) if c["name"] == name)
    model = get_model(case["model"], case["params"])
    chosen = {"engine": ppc_engine, "plain": ppc_plain}
    warm_up(model, case)
    best, _, res = best_times(model, case, chosen, repeat)
    print(
        json.dumps(
            {
                "engine_wall_s": best["engine"],
                "plain_wall_s": best["plain"],
                "steps": {s: int(res[s][2]) for s in chosen},
            }
        )
    )


def process_spread(case, chosen, quick, repeat, n_proc):
    """The chosen steps timed in n_proc fresh processes (process i with
    PYTHONHASHSEED = i, one numba thread): per process the engine's and the
    plain kernel's best wall time and ns per system-step."""
    n_sys = int(case["p_amp"].shape[0])
    runs = []
    for seed in range(n_proc):
        cmd = [
            sys.executable,
            str(Path(__file__).resolve()),
            "--time-worker",
            case["name"],
            str(chosen["engine"]),
            str(chosen["plain"]),
            "--repeat",
            str(repeat),
        ]
        env = {**os.environ, "PYTHONHASHSEED": str(seed), "NUMBA_NUM_THREADS": "1"}
        r = subprocess.run(
            cmd + (["--quick"] if quick else []), env=env, capture_output=True, text=True, check=True
        )
        d = json.loads(r.stdout.strip().splitlines()[-1])
        runs.append(
            {
                "seed": seed,
                "engine_wall_s": d["engine_wall_s"],
                "plain_wall_s": d["plain_wall_s"],
                "engine_ns_per_system_step": d["engine_wall_s"] / (n_sys * d["steps"]["engine"]) * 1e9,
                "plain_ns_per_system_step": d["plain_wall_s"] / (n_sys * d["steps"]["plain"]) * 1e9,
            }
        )
    return runs


def bench_case(case, target, quick, repeat, n_proc=0):
    model = get_model(case["model"], case["params"])
    p = case["p_amp"]
    n_sys = int(p.shape[0])
    warm_up(model, case)
    ref = make_reference(model, case, quick)
    out = {
        "name": case["name"],
        "model": case["model"],
        "params": model.params_json,
        "n_sys": n_sys,
        "p_amp_min": float(p.min()),
        "p_amp_max": float(p.max()),
        "f_start": case["f_start"],
        "f_end": case["f_end"],
        "duration": case["duration"],
        "t_settle": case["t_settle"],
        "reference": ref,
        "solvers": {},
    }
    chosen = {}
    for s in ("engine", "plain"):
        rows, hit = equal_error(s, model, case, ref, target, quick)
        out["solvers"][s] = {"ladder": rows, "ppc": hit}
        chosen[s] = hit
    # time the chosen steps again, interleaved (same machine state)
    best, best_cpu, res = best_times(model, case, chosen, repeat)
    if n_proc and None not in chosen.values():
        out["processes"] = process_spread(case, chosen, quick, repeat, n_proc)
    for s, ppc in chosen.items():
        d = out["solvers"][s]
        if ppc is None:
            for key in ("steps", "wall_s", "cpu_s", "ns_per_system_step", "cpu_ns_per_system_step"):
                d[key] = None
            d.update(err_u_amp=None, err_f_res=None)
            continue
        u_amp, f_res, steps = res[s]
        eu, ef = rel_errors(u_amp, f_res, ref)
        d.update(
            steps=steps,
            wall_s=best[s],
            cpu_s=best_cpu[s],
            ns_per_system_step=best[s] / (n_sys * steps) * 1e9,
            cpu_ns_per_system_step=best_cpu[s] / (n_sys * steps) * 1e9,
            err_u_amp=eu,
            err_f_res=ef,
        )
    # the user's baseline, one simulation at a time
    rk = []
    for j in case["rk45_levels"]:
        (r, nfev), w, cpu = timed(lambda: ivp_run(model, p[j], case, "RK45", 1e-6, 1e-9, 40))
        rk.append(
            {"level": j, "wall_s": w, "cpu_s": cpu, "nfev": nfev, "u_amp": r["u_amp"], "f_res": r["f_res"]}
        )
    rk_ref = [r for r in rk if r["level"] in ref["levels"]]
    errs = [
        rel_errors(
            {r["level"]: r["u_amp"]},
            {r["level"]: r["f_res"]},
            {
                "levels": [r["level"]],
                "u_amp": [ref["u_amp"][ref["levels"].index(r["level"])]],
                "f_res": [ref["f_res"][ref["levels"].index(r["level"])]],
            },
        )
        for r in rk_ref
    ]
    out["rk45"] = {
        "method": "solve_ivp RK45 rtol 1e-6 atol 1e-9, dense output 40 points per cycle",
        "runs": rk,
        "wall_s_per_sim": float(np.mean([r["wall_s"] for r in rk])),
        "cpu_s_per_sim": float(np.mean([r["cpu_s"] for r in rk])),
        "err_u_amp": max((e[0] for e in errs), default=None),
        "err_f_res": max((e[1] for e in errs), default=None),
    }
    return out


def cold_compile_seconds():
    """Engine JIT in a fresh process with an empty numba cache: [import, serial
    kernel] seconds, cold (compile) then warm (cache written)."""
    code = (
        "import time, numpy as np\n"
        "t0 = time.perf_counter()\n"
        "from obsstudy.physics import engine as E\n"
        "from obsstudy.physics.models import get_model\n"
        "t1 = time.perf_counter()\n"
        "M = get_model('cubic_hardening')\n"
        "E.run_sweeps(M.kinds, M.pars, M.m, np.full(40, 0.1), 9.0, 11.0, 0.2, 1e-3, 0.0, threads=1)\n"
        "t2 = time.perf_counter()\n"
        "print(t1 - t0, t2 - t1)\n"
    )
    out = []
    with tempfile.TemporaryDirectory() as d:
        env = {**os.environ, "NUMBA_CACHE_DIR": d}
        for _ in range(2):
            r = subprocess.run(
                [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
            )
            out.append([float(x) for x in r.stdout.split()])
    return {"cold": out[0], "warm": out[1]}


# ---------------------------------------------------------------------------
# output
# ---------------------------------------------------------------------------

SOLVER_LABELS = {"engine": "engine (run_sweeps)", "plain": "plain batched RK4"}


def _e(x):
    return "-" if x is None else f"{x:.1e}"


def _f(x, fmt):
    return "-" if x is None else format(x, fmt)


#: issue goals: (case, measure, comparison, bound); measures from :func:`goal_figures`
GOALS = (
    ("cubic", "engine / plain wall time at equal error", "<=", 1.5),
    ("saturation", "engine / plain wall time at equal error", "<", 1.0),
    ("cubic", "median over processes of engine / plain", "<=", 1.5),
    ("saturation", "median over processes of engine / plain", "<", 1.0),
    ("cubic", "solve_ivp RK45 / engine per simulation", ">=", 2000.0),
    ("saturation", "solve_ivp RK45 / engine per simulation", ">=", 2000.0),
)


def goal_figures(case: dict) -> dict:
    """The measures of :data:`GOALS` for one case of the JSON results (None if not timed)."""
    eng, plain, rk = case["solvers"]["engine"], case["solvers"]["plain"], case["rk45"]
    out = {k: None for _, k, _, _ in GOALS}
    if eng["wall_s"] is not None and plain["wall_s"] is not None:
        out["engine / plain wall time at equal error"] = eng["wall_s"] / plain["wall_s"]
    if case.get("processes"):
        out["median over processes of engine / plain"] = float(
            np.median([r["engine_wall_s"] / r["plain_wall_s"] for r in case["processes"]])
        )
    if eng["wall_s"] is not None:
        out["solve_ivp RK45 / engine per simulation"] = rk["wall_s_per_sim"] / (eng["wall_s"] / case["n_sys"])
    return out


def goals_markdown(results: dict) -> list[str]:
    """Lines of the goals table: each goal, the measured figure and whether it is met."""
    L = [
        "Goals (wall times of the tables above):",
        "",
        "| case | measure | goal | measured | met |",
        "|---|---|---|---:|---|",
    ]
    cases = {c["name"]: c for c in results["cases"]}
    test = {"<=": lambda x, b: x <= b, "<": lambda x, b: x < b, ">=": lambda x, b: x >= b}
    for name, measure, op, bound in GOALS:
        if name not in cases:
            continue
        x = goal_figures(cases[name])[measure]
        met = "-" if x is None else ("yes" if test[op](x, bound) else "**no**")
        L.append(f"| {name} | {measure} | {op} {bound:g} | {_f(x, ',.2f')} | {met} |")
    return L


def processes_markdown(results: dict) -> list[str]:
    """Lines of the across-processes table (none if no case was timed so)."""
    cases = [c for c in results["cases"] if c.get("processes")]
    if not cases:
        return []
    L = [
        "",
        "The same steps in fresh processes (process i with PYTHONHASHSEED = i; best of "
        f"{results['meta']['repeat']} interleaved runs in each; ns per system-step):",
        "",
        "| case | process | engine | plain | engine / plain |",
        "|---|---:|---:|---:|---:|",
    ]
    for c in cases:
        for r in c["processes"]:
            L.append(
                f"| {c['name']} | {r['seed']} | {r['engine_ns_per_system_step']:.2f} "
                f"| {r['plain_ns_per_system_step']:.2f} | {r['engine_wall_s'] / r['plain_wall_s']:.2f} |"
            )
    return L


def render_markdown(results: dict) -> str:
    """The benchmark's markdown report, a pure function of the JSON results."""
    meta = results["meta"]
    L = [
        "### Engine benchmark: speed at equal accuracy",
        "",
        f"Generated by `benchmarks/bench_engine.py` ({meta['mode']} mode) on {meta['date']}; "
        f"one core (numba threads {meta['numba_threads']}), load average {meta['load_average']:.1f} "
        f"on {meta['cpu_count']} cores. Target: largest relative error of u_amp or f_res "
        f"<= {meta['target']:.0e} against the reference; the step is the first of two consecutive "
        "ladder points (points per cycle of f_max, ratio 2^(1/4)) that meet it. Times: best of "
        f"{meta['repeat']} interleaved runs at that step; wall, and CPU time of the process "
        "(less sensitive to other load on the machine); time / engine is the wall-time ratio.",
        "",
        "| case | solver | points/cycle | steps/system | systems | wall [s] | ns/system-step "
        "| CPU ns/system-step | err u_amp | err f_res | time / engine |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for c in results["cases"]:
        eng = c["solvers"]["engine"]
        for s, d in c["solvers"].items():
            ratio = None
            if d["wall_s"] is not None and eng["wall_s"] is not None:
                ratio = d["wall_s"] / eng["wall_s"]
            L.append(
                f"| {c['name']} | {SOLVER_LABELS[s]} | {_f(d['ppc'], 'd')} | {_f(d['steps'], ',d')} "
                f"| {c['n_sys']} | {_f(d['wall_s'], '.3f')} | {_f(d['ns_per_system_step'], '.2f')} "
                f"| {_f(d['cpu_ns_per_system_step'], '.2f')} | {_e(d['err_u_amp'])} | {_e(d['err_f_res'])} "
                f"| {_f(ratio, '.2f')} |"
            )
    L += processes_markdown(results)
    L += [
        "",
        "Cases (zero initial conditions, t_settle as given):",
        "",
    ]
    for c in results["cases"]:
        sweep = "up" if c["f_end"] > c["f_start"] else "down"
        L.append(
            f"- {c['name']}: `{c['model']}` {c['params']}, {sweep}-sweep {c['f_start']:g} -> "
            f"{c['f_end']:g} Hz in {c['duration']:g} s, t_settle {c['t_settle']:g} s, {c['n_sys']} force "
            f"levels {c['p_amp_min']:.4f} .. {c['p_amp_max']:.4f} N."
        )
    L += ["", "References (errors above are measured on these levels):", ""]
    for c in results["cases"]:
        r = c["reference"]
        vals = "; ".join(
            f"p = {p:.4f} N: u_amp {a:.6g} m, f_res {f:.6g} Hz"
            for p, a, f in zip(r["p_amp"], r["u_amp"], r["f_res"])
        )
        chk = ""
        if r["self_check"] is not None:
            s = r["self_check"]
            chk = (
                f" Self-check at {s['ppc']} points per cycle: u_amp {_e(s['err_u_amp'])}, "
                f"f_res {_e(s['err_f_res'])}."
            )
        L.append(f"- {c['name']}: {r['how']} ({r['wall_s']:.1f} s).{chk} {vals}.")
    L += [
        "",
        "Against the baseline a user would write (solve_ivp RK45, one simulation at a time; "
        "engine at its equal-error step above):",
        "",
        "| case | baseline levels | baseline s / sim | engine s / sim | ratio (goal >= 2000x) "
        "| ratio by CPU time | baseline err u_amp | baseline err f_res |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for c in results["cases"]:
        rk, eng = c["rk45"], c["solvers"]["engine"]
        e_sim = None if eng["wall_s"] is None else eng["wall_s"] / c["n_sys"]
        ratio = None if e_sim is None else rk["wall_s_per_sim"] / e_sim
        r_cpu = None if e_sim is None else rk["cpu_s_per_sim"] / (eng["cpu_s"] / c["n_sys"])
        L.append(
            f"| {c['name']} | {len(rk['runs'])} | {rk['wall_s_per_sim']:.2f} | {_f(e_sim, '.2e')} "
            f"| {_f(ratio, ',.0f')}x | {_f(r_cpu, ',.0f')}x | {_e(rk['err_u_amp'])} | {_e(rk['err_f_res'])} |"
        )
    L += ["", *goals_markdown(results)]
    L += ["", "Error against points per cycle (max of u_amp and f_res; single runs):", ""]
    for c in results["cases"]:
        L += [f"| {c['name']}: points/cycle | engine err | engine wall [s] | plain err | plain wall [s] |"]
        L += ["|---:|---:|---:|---:|---:|"]
        rows = {s: {r["ppc"]: r for r in d["ladder"]} for s, d in c["solvers"].items()}
        for n in sorted(set(rows["engine"]) | set(rows["plain"])):
            cells = []
            for s in ("engine", "plain"):
                r = rows[s].get(n)
                cells += (
                    ["", ""] if r is None else [_e(max(r["err_u_amp"], r["err_f_res"])), f"{r['wall_s']:.3f}"]
                )
            L.append(f"| {n} | " + " | ".join(cells) + " |")
        L.append("")
    if results.get("cold_compile"):
        cc = results["cold_compile"]
        L.append(
            f"Engine JIT in a fresh process with an empty cache: import {cc['cold'][0]:.2f} s, "
            f"serial kernel {cc['cold'][1]:.1f} s; with the cache written: {cc['warm'][1]:.2f} s."
        )
        L.append("")
    return "\n".join(L)


def write_results(results, out_dir):
    """Write the JSON and its rendered markdown into out_dir (created)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / JSON_NAME).write_text(json.dumps(results, indent=1) + "\n")
    (out_dir / MD_NAME).write_text(render_markdown(results))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short smoke version (< 60 s once compiled)")
    ap.add_argument("--target", type=float, default=1e-4, help="target relative error (default 1e-4)")
    ap.add_argument("--cases", nargs="+", choices=("cubic", "saturation"), default=None)
    ap.add_argument(
        "--out",
        default=None,
        help=f"directory for {JSON_NAME} and {MD_NAME} (default: benchmarks/results in full mode, "
        "nothing in --quick mode)",
    )
    ap.add_argument(
        "--cold-compile", action="store_true", help="measure the engine JIT compile time, empty cache"
    )
    ap.add_argument(
        "--processes",
        type=int,
        default=None,
        help="fresh processes that time the chosen steps again (default 5, --quick 2; 0: none)",
    )
    ap.add_argument("--repeat", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--time-worker", nargs=3, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    numba.set_num_threads(1)
    # the machine is shared: best of several interleaved runs
    repeat = args.repeat if args.repeat is not None else (2 if args.quick else 7)
    if args.time_worker is not None:
        name, ppc_e, ppc_p = args.time_worker
        time_worker(name, args.quick, int(ppc_e), int(ppc_p), repeat)
        return 0
    n_proc = args.processes if args.processes is not None else (2 if args.quick else 5)
    cases = [c for c in make_cases(args.quick) if args.cases is None or c["name"] in args.cases]
    t0 = time.perf_counter()
    out_cases = []
    for case in cases:
        out_cases.append(bench_case(case, args.target, args.quick, repeat, n_proc))
        print(f"[{case['name']} done after {time.perf_counter() - t0:.0f} s]", file=sys.stderr)
    results = {
        "meta": {
            "mode": "quick" if args.quick else "full",
            "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
            "numba_threads": numba.get_num_threads(),
            "target": args.target,
            "repeat": repeat,
            "processes": n_proc,
            "load_average": os.getloadavg()[0],
            "cpu_count": os.cpu_count(),
            "python": platform.python_version(),
            "numba": numba.__version__,
            "numpy": np.__version__,
            "total_wall_s": time.perf_counter() - t0,
        },
        "cases": out_cases,
    }
    if args.cold_compile:
        results["cold_compile"] = cold_compile_seconds()
    print(render_markdown(results))
    out = args.out if args.out is not None else (None if args.quick else RESULTS)
    if out is not None:
        write_results(results, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
