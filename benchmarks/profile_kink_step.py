"""Where a swept sine of a piecewise-linear model spends its time: the scalar kink step.

The engine advances lanes of 32 systems in lock step; a lane whose step
crosses a stop's kink redoes the step in scalar, kink-aware sub-steps
(``engine._kink_step``: the step on frozen branches, the crossing at the
root of the step's Hermite interpolant, the sub-step redone up to it, the
rest of the step on the other branch). This script times those pieces, in
one process on one core, on the saturation case of ``bench_engine.py``
(k1 = 5e3 N/m, k2 = 0, b = 0.04 m, c = 0.8 N s/m, m = 1.5 kg; a step of
1 / (34 x 9.47 Hz), the engine's equal-error step of that benchmark; the
state at 7 Hz and 0.14 m amplitude, just before the kink at u = b):

* ``_kink_step`` on a step that crosses the kink half-way, and on one that
  does not (a lane near the kink whose stage points stay on one side);
* its parts: ``_kink_cross`` (the first root of the Hermite cubic) and one
  RK4 step of the fused frozen-branch law (``engine._rk4`` with
  ``engine._frozen_law``);
* ``_kink_locate``, which the Coulomb automaton still uses to put u on the
  kink exactly (Newton, then secant iterations, each a full RK4 sub-step);
* the same step written out for this one law (spring + two frozen stops +
  viscous damper) as the baseline, and the force of the generic element
  loop (``engine._elastic_rate``; an RK4 step through it, as before the
  fused law, calls it four times): the cost of the element dispatch;
* the closed-form excitation (``engine._excite``).

All figures are ns per call, best of ``--repeat`` runs of ``--calls``
calls; ratios are against the specialised RK4 step of the same run. Run
from the project root: ``python benchmarks/profile_kink_step.py``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from numba import njit

from obsstudy.physics import engine as E
from obsstudy.physics.models import get_model


@njit(error_model="numpy")
def _law(kinds, Q, sidx, ridx, rm):
    """The fused law of the stop branches rm, as the engine's scalar paths build it."""
    cv, cq = E._rate_law(kinds, Q, ridx, 0)
    return E._frozen_law(E._static_elements(kinds, Q, sidx, 0), sidx.shape[0], cv, cq, rm)


@njit(error_model="numpy")
def _loop_kink_step(kinds, Q, sidx, ridx, minv, p_amp, f0, hb, h, u, v, n):
    tr = np.empty((1, E._NT))
    E.tracker_init(tr, 0)
    T = E._static_elements(kinds, Q, sidx, 0)
    cv, cq = E._rate_law(kinds, Q, ridx, 0)
    s = 0.0
    for i in range(n):
        un, _, _ = E._kink_step(
            T, sidx.shape[0], cv, cq, -1, E._ZP_NONE, minv, p_amp, f0, hb, 1000, h, 0.0,
            u + i * 1e-16, v, 0.0, tr, 0
        )  # fmt: skip
        s += un
    return s


@njit(error_model="numpy")
def _loop_kink_cross(kinds, Q, sidx, rm, h, u, v, un, vn, umin, umax, n):
    T = E._static_elements(kinds, Q, sidx, 0)
    s = 0.0
    for i in range(n):
        sx, _ = E._kink_cross(T, sidx.shape[0], rm, h, u + i * 1e-16, v, un, vn, umin, umax)
        s += sx
    return s


@njit(error_model="numpy")
def _loop_kink_locate(kinds, Q, sidx, ridx, minv, u, v, h, hx, a, p_amp, f0, hb, ta, pa, rm, n):
    law = _law(kinds, Q, sidx, ridx, rm)
    s = 0.0
    for i in range(n):
        r = E._kink_locate(
            law, -1, E._ZP_NONE, minv, 0.0, u + i * 1e-16, v, 0.0, h, hx, a, p_amp, f0, hb,
            ta, pa
        )  # fmt: skip
        s += r[0]
    return s


@njit(error_model="numpy")
def _loop_rk4(kinds, Q, sidx, ridx, minv, h, u, v, rm, n):
    law = _law(kinds, Q, sidx, ridx, rm)
    s = 0.0
    for i in range(n):
        un, _, _, _, _ = E._rk4(
            law, -1, E._ZP_NONE, minv, 0.0, u + i * 1e-12, v, 0.0, h, 1.0, 2.0, 3.0
        )  # fmt: skip
        s += un
    return s


@njit(error_model="numpy")
def _loop_elastic_rate(kinds, P, sidx, ridx, u, v, n):
    s = 0.0
    for i in range(n):
        s += E._elastic_rate(kinds, P, sidx, ridx, u + i * 1e-12, v)
    return s


@njit(error_model="numpy")
def _rk4_written_out(kl, fo, c, minv, u, v, h, pa, pb, pc):
    """One RK4 step of m u'' + c u' + kl u + fo = p (the saturation law on frozen branches)."""
    hh = 0.5 * h
    a1 = (pa - (kl * u + fo + c * v)) * minv
    u2 = u + hh * v
    v2 = v + hh * a1
    a2 = (pb - (kl * u2 + fo + c * v2)) * minv
    u3 = u + hh * v2
    v3 = v + hh * a2
    a3 = (pb - (kl * u3 + fo + c * v3)) * minv
    u4 = u + h * v3
    v4 = v + h * a3
    a4 = (pc - (kl * u4 + fo + c * v4)) * minv
    h6 = h / 6.0
    return u + h6 * (v + 2.0 * (v2 + v3) + v4), v + h6 * (a1 + 2.0 * (a2 + a3) + a4)


@njit(error_model="numpy")
def _loop_rk4_written_out(kl, fo, c, minv, h, u, v, n):
    s = 0.0
    for i in range(n):
        un, _ = _rk4_written_out(kl, fo, c, minv, u + i * 1e-12, v, h, 1.0, 2.0, 3.0)
        s += un
    return s


@njit(error_model="numpy")
def _loop_excite(p_amp, f0, hb, h, n):
    s = 0.0
    for i in range(n):
        s += E._excite(p_amp, f0, hb, 1000.0 + i * h)
    return s


def _best_ns(fn, args, calls: int, repeat: int) -> float:
    fn(*args, 10)  # compile or load
    best = np.inf
    for _ in range(repeat):
        t0 = time.process_time()
        fn(*args, calls)
        best = min(best, time.process_time() - t0)
    return 1e9 * best / calls


def main(argv=None) -> list[tuple[str, float]]:
    """Time the pieces, print the table; returns (piece, ns per call) in table order."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=200_000, help="calls per timed run")
    ap.add_argument("--repeat", type=int, default=5, help="timed runs (best is reported)")
    a = ap.parse_args(argv)
    model = get_model("saturation", {"b": 0.04, "c": 0.8, "k1": 5000.0, "k2": 0.0, "m": 1.5})
    kinds, sidx, ridx, _, _ = E._structure(model.kinds)
    P = np.ascontiguousarray(model.pars, dtype=np.float64)
    minv = 1.0 / model.m
    f0, f1, duration = 9.4701, 5.0408, 6150.0
    hb = 0.5 * (f1 - f0) / duration
    h = 1.0 / (34 * f0)
    p_amp, b = 4.0, 0.04
    v = 0.14 * 2 * np.pi * 7.0
    u_cross, u_near = b - 0.5 * h * v, b - 3.0 * h * v
    ta = 1000 * h
    pa, pb, pc = (E._excite(p_amp, f0, hb, t) for t in (ta, ta + 0.5 * h, ta + h))
    Q = P.reshape((P.shape[0], 4, 1))  # the lane rows of one system, as the scalar paths read them
    T = E._static_elements(kinds, Q, sidx, 0)
    rm = E._branches(T, sidx.shape[0], u_cross, v)
    law = _law(kinds, Q, sidx, ridx, rm)
    un, vn, _, umin, umax = E._rk4(law, -1, E._ZP_NONE, minv, 0.0, u_cross, v, 0.0, h, pa, pb, pc)
    sx, _ = E._kink_cross(T, sidx.shape[0], rm, h, u_cross, v, un, vn, umin, umax)
    k1 = float(P[0, 0])
    step = (kinds, Q, sidx, ridx, minv, p_amp, f0, hb, h)
    rows = [
        ("_kink_step, crossing the kink", _loop_kink_step, (*step, u_cross, v)),
        ("_kink_step, not crossing", _loop_kink_step, (*step, u_near, v)),
        (
            "  _kink_cross (root of the Hermite cubic)",
            _loop_kink_cross,
            (kinds, Q, sidx, rm, h, u_cross, v, un, vn, umin, umax),
        ),
        ("  _rk4 (fused frozen-branch law)", _loop_rk4, (kinds, Q, sidx, ridx, minv, h, 0.02, v, 0)),
        (
            "_kink_locate (Coulomb path; RK4 sub-steps)",
            _loop_kink_locate,
            (kinds, Q, sidx, ridx, minv, u_cross, v, h, sx * h, b, p_amp, f0, hb, ta, pa, rm),
        ),
        (
            "_elastic_rate (generic element loop, one force)",
            _loop_elastic_rate,
            (kinds, P, sidx, ridx, 0.02, v),
        ),
        (
            "RK4 written out for this law (baseline)",
            _loop_rk4_written_out,
            (k1, 0.0, float(P[3, 0]), minv, h, 0.02, v),
        ),
        ("_excite (closed-form p(t))", _loop_excite, (p_amp, f0, hb, h)),
    ]
    res = [(name, _best_ns(fn, args, a.calls, a.repeat)) for name, fn, args in rows]
    base = dict(res)["RK4 written out for this law (baseline)"]
    print(f"saturation case, step 1/(34 x {f0} Hz), crossing at {sx:.3f} of the step")
    print(f"best of {a.repeat} runs of {a.calls} calls, one core")
    print("| piece | ns per call | / written-out RK4 step |")
    print("|---|---:|---:|")
    for name, ns in res:
        print(f"| {name} | {ns:.1f} | {ns / base:.1f} |")
    return res


if __name__ == "__main__":
    main()
