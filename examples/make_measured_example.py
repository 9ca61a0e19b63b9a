"""Generate ``examples/measured_cubic_hardening.csv``: a realistic measured plot.

A swept-sine test (up and down sweeps, time integration by
``obsstudy.physics.simulate.simulate_batch``) of a cubic hardening oscillator with
``knl`` 1.3 x its default, at 7 log-spaced force levels from 0.05 to 1 times
the study's reference force p_ref (the ``low`` design of config.yaml), with
1 % multiplicative Gaussian noise (seeded) on the recorded force and
vibration amplitudes. Columns: p_amp [N], u_amp [m], f_res [Hz], sweep
(docs/measured.md). The noise-free up sweep is checked against the
harmonic-balance upper branch (within 3 %) before the file is written.

Run from the repository root::

    python examples/make_measured_example.py [OUT.csv]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from obsstudy.physics import models
from obsstudy.physics.simulate import simulate_batch
from obsstudy.study import grid

MODEL = "cubic_hardening"
KNL_FACTOR = 1.3
# multiples of p_ref (config.yaml forces.designs.low); not the high design: above about
# 3 p_ref the automatic sweep band starts above the small-amplitude resonance and the
# up sweep misses the upper branch (checked by _check_against_hb)
DESIGN = (0.05, 1.0)
LEVELS = 7
NOISE = 0.01  # relative std of p_amp and u_amp
SEED = 2024


def _check_against_hb(df, params, forces, rtol=0.03) -> None:
    """The up sweep of a hardening system follows the HB upper branch."""
    hb = simulate_batch(MODEL, [params], forces, "hb")
    top = hb[hb["status"] == "ok"].groupby("level")["u_amp"].max()
    up = df[df["sweep"] == "up"].set_index("level")["u_amp"]
    err = (up / top - 1).abs()
    if not (err <= rtol).all():
        raise SystemExit(
            f"up sweep departs from the HB upper branch by {err.max():.1%}:\n"
            f"{up.to_frame('time').join(top.rename('hb'))}"
        )


def make(out: Path) -> Path:
    params = {"knl": KNL_FACTOR * models.defaults(MODEL)["knl"]}
    p_ref = grid.reference_force({}, MODEL)  # default parameters, as the study
    forces = p_ref * np.geomspace(*DESIGN, LEVELS)
    df = simulate_batch(MODEL, [params], forces, "time")
    bad = df[df["status"] != "ok"]
    if len(bad):
        raise SystemExit(f"simulation flagged rows:\n{bad[['sweep', 'level', 'status']]}")
    _check_against_hb(df, params, forces)
    rng = np.random.default_rng(SEED)
    d = df.sort_values(["sweep", "level"], ascending=[False, True])  # up first
    d = d[["p_amp", "u_amp", "f_res", "sweep"]].reset_index(drop=True)
    d["p_amp"] *= 1 + NOISE * rng.standard_normal(len(d))
    d["u_amp"] *= 1 + NOISE * rng.standard_normal(len(d))
    out.parent.mkdir(parents=True, exist_ok=True)
    d.to_csv(out, index=False, float_format="%.6g")
    return out


if __name__ == "__main__":
    target = (
        Path(sys.argv[1])
        if len(sys.argv) > 1
        else Path(__file__).resolve().parent / "measured_cubic_hardening.csv"
    )
    print(f"wrote {make(target)}")
