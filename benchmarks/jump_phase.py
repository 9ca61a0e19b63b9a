"""How far a swept sine's value after a jump depends on the excitation phase, and on the step.

The case of docs/physics.md (convergence gate, ``saturation+coulomb_friction``):
the default study's extreme grid point of that model (k1 = 5e3 N/m, k2 = 0,
b = 0.04 m, Fc = 0.85 N, c = 1.2 N s/m, m = 1.5 kg), an up sweep designed by
the study's rule (``sweep.design`` with config.yaml's sweep settings) at one
force level. Each sweep is rerun with its duration scaled by the gate's
phase scan (``study.convergence.phase_scales``: the excitation phase at the
jump moves by k / phases of a cycle, the rate by about 1e-5) at several
steps per cycle; the table gives u_amp per phase, its spread (max / min - 1)
and its phase mean. ``--short`` runs the 30 s sweep 6 -> 9 Hz of
tests/test_convergence.py instead (seconds, not minutes); ``--step REL``
scales the k-th duration by 1 + k REL instead (docs/physics.md's table:
``--step 2e-6``, about 1/7 of a cycle at the jump per k).

Run from the project root: ``python benchmarks/jump_phase.py`` (the 37.84 N
level at 40 and 160 steps per cycle, two threads: a few minutes).
"""

from __future__ import annotations

import argparse

import numpy as np

from obsstudy.physics import engine as E
from obsstudy.physics.models import get_model
from obsstudy.physics.simulate import _z_init
from obsstudy.physics.sweep import SweepSettings, design
from obsstudy.study.convergence import phase_scales

#: the default study's extreme grid point of saturation+coulomb_friction (its c as the grid writes it)
PARAMS = {"Fc": 0.85, "b": 0.04, "c": 1.2000000000000002, "k1": 5000.0, "k2": 0.0, "m": 1.5}
#: config.yaml's sweep settings but the step
STUDY_SWEEP = {"lag": 0.15, "lag_rel": 0.001, "max_cycles": 100000}


def scan(p: float, ppc: int, phases: int, short: bool, threads: int, step: float | None = None) -> np.ndarray:
    """u_amp [m], float64[phases], of the up sweep at force p [N] over the phase scan."""
    m = get_model("saturation+coulomb_friction", PARAMS)
    if short:
        f0, f1, T, dt, ts, init = 6.0, 9.0, 30.0, 1.0 / (ppc * 13.5), 1.0, {}
    else:
        d = design(m, np.array([p]), SweepSettings(points_per_cycle=ppc, **STUDY_SWEEP))
        f0, f1, T, dt, ts = d.f_lo[0], d.f_hi[0], d.duration[0], d.dt[0], d.t_settle[0]
        u0, v0 = d.init["up"][0][0], d.init["up"][1][0]
        init = dict(u_init=u0, v_init=v0, z_init=float(_z_init(m, np.array([u0]))[0]), u_limit=d.u_limit[0])
    r0 = E.run_sweeps(m.kinds, m.pars, m.m, p, f0, f1, T, dt, ts, threads=1, **init)
    sc = (
        phase_scales(f0, f1, float(r0.f_res[0]), T, phases)
        if step is None
        else 1.0 + np.arange(phases) * step
    )
    r = E.run_sweeps(m.kinds, m.pars, m.m, p, f0, f1, T * sc, dt, ts, threads=threads, **init)
    if (r.status != 0).any():
        raise RuntimeError(f"a sweep of the scan did not finish: status {r.status.tolist()}")
    return r.u_amp


def main(argv=None) -> dict[int, np.ndarray]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--force", type=float, default=37.839632, help="force amplitude [N]")
    ap.add_argument("--ppc", default="40,160", help="steps per cycle, comma-separated")
    ap.add_argument("--phases", type=int, default=8)
    ap.add_argument("--short", action="store_true", help="the 30 s sweep 6 -> 9 Hz")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument(
        "--step", type=float, default=None, help="the k-th duration x (1 + k STEP) instead of the phase scan"
    )
    a = ap.parse_args(argv)
    ppcs = (int(x) for x in a.ppc.split(","))
    out = {n: scan(a.force, n, a.phases, a.short, a.threads, a.step) for n in ppcs}
    print(f"| steps per cycle | u_amp over k = 0..{a.phases - 1} [m] | spread | mean [m] |")
    print("|---|---|---|---|")
    for n, u in out.items():
        vals = ", ".join(f"{x:.6f}" for x in u)
        print(f"| {n} | {vals} | {100 * (u.max() / u.min() - 1):.2g} % | {u.mean():.6f} |")
    return out


if __name__ == "__main__":
    main()
