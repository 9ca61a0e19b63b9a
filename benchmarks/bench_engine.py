"""Benchmark of the swept-sine engine against what a user would write.

Standard case (paper parameters): cubic_hardening, m = 1.5 kg, c = 0.8 N s/m,
k = 6e3 N/m, knl = 7e6 N/m^3; up-sweep 8 -> 13 Hz in 600 s; 64 force levels
whose phase-resonance amplitudes reach about 2 cm; zero initial conditions;
t_settle = 5 s.

* engine: ``run_sweeps`` on all 64 levels in one call, dt = 1/(N f_max);
  1 thread and 2 threads; JIT warm-up excluded and reported separately.
* baseline ("what a user would write"): ``solve_ivp(method="RK45",
  rtol=1e-6, atol=1e-9)`` one simulation at a time, dense output evaluated at
  40 points per period of f_max, extraction with ``extract_series``; timed as
  a whole, on a few levels.
* tight reference: ``solve_ivp(method="DOP853", rtol=1e-10, atol=1e-13
  scaled)`` on the same levels, dense output at 60 points per period.

Prints a table and exits 0. ``--quick``: a short smoke version (60 s sweep,
8 levels, 1 baseline level). ``--cold-compile``: also measure the JIT compile
time in a fresh process with an empty numba cache directory.

Run: .venv/bin/python benchmarks/bench_engine.py [--quick] [--cold-compile]
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy.integrate import solve_ivp

from obsstudy.physics import engine as E
from obsstudy.physics.models import get_model

M_, C_, K_, KNL_ = 1.5, 0.8, 6e3, 7e6


def p_for_amplitude(A):
    """HB phase resonance of the cubic oscillator: keq = k + 3/4 knl A^2,
    W = sqrt(keq/m), p = c W A."""
    keq = K_ + 0.75 * KNL_ * A * A
    return C_ * math.sqrt(keq / M_) * A


def make_rhs(p_amp, f0, f1, T):
    beta = 0.5 * (f1 - f0) / T
    two_pi = 2.0 * math.pi

    def rhs(t, y):
        u, v = y
        p = p_amp * math.sin(two_pi * t * (f0 + beta * t))
        return [v, (p - K_ * u - KNL_ * u * u * u - C_ * v) / M_]

    return rhs


def ivp_run(p_amp, f0, f1, T, t_settle, method, rtol, atol, per_cycle):
    """One simulation + extraction, the way a user would do it."""
    sol = solve_ivp(
        make_rhs(p_amp, f0, f1, T),
        (0.0, T),
        [0.0, 0.0],
        method=method,
        rtol=rtol,
        atol=atol,
        dense_output=True,
    )
    if not sol.success:
        raise RuntimeError(sol.message)
    t = np.linspace(0.0, T, int(math.ceil(T * max(f0, f1) * per_cycle)) + 1)
    y = sol.sol(t)
    res = E.extract_series(t, y[0], y[1], lambda tt: f0 + (f1 - f0) * tt / T, t_settle)
    return res, sol.nfev


def best_of(fn, repeat):
    best = math.inf
    cpu = math.inf
    out = None
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        best = min(best, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    return out, best, cpu


def cold_compile_seconds():
    code = (
        "import time, numpy as np\n"
        "t0 = time.perf_counter()\n"
        "from obsstudy.physics import engine as E\n"
        "from obsstudy.physics.models import get_model\n"
        "t1 = time.perf_counter()\n"
        "M = get_model('cubic_hardening')\n"
        "P = np.repeat(M.pars[None], 40, 0)\n"
        "E.run_sweeps(M.kinds, P, M.m, 0.1, 9.0, 11.0, 0.2, 1e-3, 0.0)\n"
        "t2 = time.perf_counter()\n"
        "E.run_sweeps(M.kinds, P, M.m, 0.1, 9.0, 11.0, 0.2, 1e-3, 0.0, threads=2)\n"
        "t3 = time.perf_counter()\n"
        "print(t1 - t0, t2 - t1, t3 - t2)\n"
    )
    out = []
    with tempfile.TemporaryDirectory() as d:
        env = {**os.environ, "NUMBA_CACHE_DIR": d}
        for _ in range(2):  # cold (compile + write cache), then warm (load cache)
            r = subprocess.run(
                [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
            )
            out.append([float(x) for x in r.stdout.split()])
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short smoke version")
    ap.add_argument(
        "--cold-compile", action="store_true", help="measure the JIT compile time with an empty cache (slow)"
    )
    ap.add_argument(
        "--points-per-period", type=int, default=70, help="engine steps per period of f_max (default 70)"
    )
    args = ap.parse_args(argv)

    f0, f1 = 8.0, 13.0
    if args.quick:
        T, n_lev, t_settle, base_levels = 60.0, 32, 5.0, [-1]
        ref_levels = [-1]
    else:
        T, n_lev, t_settle, base_levels = 600.0, 64, 5.0, [31, -1]
        ref_levels = [0, 31, -1]
    A_max = 0.02
    p_levels = np.linspace(p_for_amplitude(A_max) / n_lev, p_for_amplitude(A_max), n_lev)
    N = args.points_per_period
    dt = 1.0 / (N * max(f0, f1))

    M = get_model("cubic_hardening", {"m": M_, "c": C_, "k": K_, "knl": KNL_})
    pars = np.repeat(M.pars[None], n_lev, 0)

    def engine(threads):
        return E.run_sweeps(M.kinds, pars, M.m, p_levels, f0, f1, T, dt, t_settle, threads=threads)

    # warm-up: compile or load from the on-disk cache (reported, not timed below)
    t0 = time.perf_counter()
    E.run_sweeps(M.kinds, pars[:1], M.m, p_levels[:1], f0, f1, 0.2, dt, 0.0)
    warm1 = time.perf_counter() - t0
    t0 = time.perf_counter()
    E.run_sweeps(M.kinds, pars, M.m, p_levels, f0, f1, 0.2, dt, 0.0, threads=2)
    warm2 = time.perf_counter() - t0
    st = E._kernel_serial.stats
    cache_state = "loaded from cache" if st.cache_hits and not st.cache_misses else "compiled"

    repeat = 3 if args.quick else 5
    r1, wall1, cpu1 = best_of(lambda: engine(1), repeat)
    r2, wall2, _ = best_of(lambda: engine(2), repeat)
    assert np.array_equal(r1.u_amp, r2.u_amp) and np.array_equal(r1.f_res, r2.f_res)
    n_steps = int(r1.n_steps[0])
    ns1 = wall1 / (n_lev * n_steps) * 1e9
    ns1_cpu = cpu1 / (n_lev * n_steps) * 1e9

    # tight reference and baseline on a few levels (indices into p_levels)
    ref_levels = sorted({j % n_lev for j in ref_levels} | {j % n_lev for j in base_levels})
    base_levels = sorted({j % n_lev for j in base_levels})
    atol_ref = [1e-13, 1e-13 * 2 * math.pi * f1]
    ref = {}
    t_ref = 0.0
    for j in ref_levels:
        t0 = time.perf_counter()
        ref[j], _ = ivp_run(p_levels[j], f0, f1, T, t_settle, "DOP853", 1e-10, atol_ref, 60)
        t_ref += time.perf_counter() - t0
    base = {}
    t_base = 0.0
    c_base = 0.0
    nfev = 0
    for j in base_levels:
        t0, c0 = time.perf_counter(), time.process_time()
        base[j], nf = ivp_run(p_levels[j], f0, f1, T, t_settle, "RK45", 1e-6, 1e-9, 40)
        t_base += time.perf_counter() - t0
        c_base += time.process_time() - c0
        nfev += nf

    def errs(get, levels):
        ef = max(abs(get(j)["f_res"] - ref[j]["f_res"]) / ref[j]["f_res"] for j in levels)
        ea = max(abs(get(j)["u_amp"] - ref[j]["u_amp"]) / ref[j]["u_amp"] for j in levels)
        return ef, ea

    ef_eng, ea_eng = errs(lambda j: {"f_res": r1.f_res[j], "u_amp": r1.u_amp[j]}, ref_levels)
    ef_base, ea_base = errs(lambda j: base[j], base_levels)

    sims_eng1 = n_lev / wall1
    sims_eng2 = n_lev / wall2
    sims_base = len(base) / t_base
    ratio = sims_eng1 / sims_base

    # accuracy of the engine against the reference for a few step choices
    conv = []
    for Nc in (40, 50, 60, 70, 80):
        rc = E.run_sweeps(
            M.kinds,
            pars[ref_levels],
            M.m,
            p_levels[ref_levels],
            f0,
            f1,
            T,
            1.0 / (Nc * max(f0, f1)),
            t_settle,
        )
        conv.append(
            (Nc,)
            + errs(
                lambda j: {"f_res": rc.f_res[ref_levels.index(j)], "u_amp": rc.u_amp[ref_levels.index(j)]},
                ref_levels,
            )
        )

    print()
    print("obsstudy engine benchmark" + ("  [--quick]" if args.quick else ""))
    print(
        f"case: cubic_hardening m={M_} c={C_} k={K_:g} knl={KNL_:g}; up-sweep "
        f"{f0:g}->{f1:g} Hz in {T:g} s; {n_lev} levels p = {p_levels[0]:.4f}.."
        f"{p_levels[-1]:.4f} N (HB phase resonance up to A = {A_max * 100:g} cm); "
        f"t_settle = {t_settle:g} s"
    )
    print(
        f"engine dt = 1/({N} f_max) = {dt * 1e3:.4f} ms, {n_steps} steps per sweep; "
        f"reached u_amp = {r1.u_amp.min() * 1e3:.3f}..{r1.u_amp.max() * 1e3:.2f} mm, "
        f"f_res = {r1.f_res.min():.3f}..{r1.f_res.max():.3f} Hz"
    )
    print(f"JIT warm-up (excluded below): serial {warm1:.2f} s, parallel {warm2:.2f} s ({cache_state})")
    print()
    w = 44
    print(f"{'':{w}s} {'sims/s':>12s} {'ns/sys-step':>12s} {'max rel err':>24s}")
    print(f"{'':{w}s} {'':>12s} {'':>12s} {'f_res':>11s} {'u_amp':>12s}")
    print(f"{'engine, 1 thread':{w}s} {sims_eng1:12.2f} {ns1:12.2f} {ef_eng:11.2e} {ea_eng:12.2e}")
    print(
        f"{'engine, 2 threads':{w}s} {sims_eng2:12.2f} "
        f"{wall2 / (n_lev * n_steps) * 1e9 * 2:12.2f} {'(identical results)':>24s}"
    )
    print(
        f"{'baseline solve_ivp RK45 rtol 1e-6 (' + str(len(base)) + ' levels)':{w}s} "
        f"{sims_base:12.5f} {'':>12s} {ef_base:11.2e} {ea_base:12.2e}"
    )
    print(f"{'reference DOP853 rtol 1e-10 (' + str(len(ref)) + ' levels)':{w}s} {len(ref) / t_ref:12.5f}")
    print()
    print(
        f"engine 1 thread: wall {wall1:.3f} s for {n_lev} sims (best of {repeat}), "
        f"CPU {cpu1:.3f} s = {ns1_cpu:.2f} ns/system-step; 2 threads: wall {wall2:.3f} s "
        f"(2-thread column: 2 x wall / system-steps)"
    )
    print(
        f"baseline: {t_base / len(base):.2f} s wall, {c_base / len(base):.2f} s CPU per "
        f"simulation ({nfev / len(base):.0f} RHS evaluations each)"
    )
    print(
        f"speed ratio engine (1 thread) / baseline: {ratio:,.0f}x by wall time "
        f"(2 threads: {sims_eng2 / sims_base:,.0f}x); by CPU time (1 thread): "
        f"{(c_base / len(base)) / (cpu1 / n_lev):,.0f}x"
    )
    print(
        f"engine accuracy vs reference: f_res {ef_eng:.1e}, u_amp {ea_eng:.1e} "
        f"(target 1e-4); baseline: f_res {ef_base:.1e}, u_amp {ea_base:.1e}"
    )
    print("engine error vs steps per period of f_max (same reference levels):")
    for Nc, ef, ea in conv:
        print(f"  N = {Nc:3d}: f_res {ef:.1e}  u_amp {ea:.1e}")
    ok_acc = (
        ef_eng <= 1e-4 and ea_eng <= 1e-4 and ef_eng <= max(ef_base, 1e-4) and ea_eng <= max(ea_base, 1e-4)
    )
    print(
        f"targets: >= 2000x baseline: {'yes' if ratio >= 2000 else 'NO'}; "
        f"<= 20 ns/system-step (1 core, wall): {'yes' if ns1 <= 20 else 'NO'}; "
        f"accuracy within 1e-4 and not worse than the baseline: "
        f"{'yes' if ok_acc else 'NO'}"
    )
    if args.cold_compile:
        cold, warm = cold_compile_seconds()
        print(
            f"JIT in a fresh process, empty cache: import {cold[0]:.2f} s, serial kernel "
            f"{cold[1]:.1f} s, parallel kernel {cold[2]:.1f} s; second process (cache "
            f"written): import {warm[0]:.2f} s, serial {warm[1]:.2f} s, parallel "
            f"{warm[2]:.2f} s"
        )
    try:
        load = os.getloadavg()[0]
        print(f"(load average {load:.1f} on {os.cpu_count()} cores during the run)")
    except OSError:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
