"""Linearity-plot rows: status flags and the up/down jump test.

The extraction itself (u_amp = 0.5(|max u| + |min u|) after the start-up
transient, f_res = excitation frequency at the largest response, the mean
offset) runs inside the engine's time loop (``engine.py``), so that no time
history is stored. This module turns engine results into row statuses:

* ``diverged`` / ``non_finite``: the engine stopped the system;
* ``no_motion``: the response stayed at rest (e.g. stuck Coulomb friction);
* ``band_edge``: the peak lies within a quarter of the band margin (the one
  realised beyond the backbone, ``SweepDesign.margin``), or one excitation
  cycle, of an end of the part of the band the sweep observes (the
  extraction starts after ``t_settle``: an up sweep is seen from f_lo +
  rate t_settle, a down sweep up to f_hi - rate t_settle), or on it, so the
  resonance may lie outside it (a response that falls across the whole band,
  e.g. an overdamped level whose largest response is quasi-static, peaks
  where the observation starts or ends);
* ``ok`` otherwise.

``jump``: the up and down sweeps at one force level disagree, by more than
``jump_u_tol`` (relative) in amplitude or ``jump_f_tol`` half-bandwidths
(zeta f) in resonance frequency: the signature of a multi-valued frequency
response.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from ..io import SWEEPS
from ..jumps import up_down_jump
from .engine import STATUS_NAMES


def time_status(
    code: int,
    f_res: float,
    u_amp: float,
    f_lo: float,
    f_hi: float,
    margin: float,
    u_ref: float,
    sweep: str = SWEEPS[0],
    t_settle: float = 0.0,
    duration: float = math.inf,
) -> str:
    """Status string of one swept-sine simulation (see module doc).

    f_res, f_lo, f_hi, margin [Hz]; u_amp, u_ref [m]; sweep ``up`` or ``down``; t_settle,
    duration [s] (the sweep's rate is (f_hi - f_lo) / duration).
    """
    if code != 0:
        return STATUS_NAMES.get(code, "non_finite")
    # stuck throughout (f_res is NaN): at rest, or held where the start-up
    # transient left it (u_amp is then that offset, far below u_ref)
    if math.isfinite(u_amp) and (u_amp < 1e-9 * u_ref or (not math.isfinite(f_res) and u_amp < 1e-6 * u_ref)):
        return "no_motion"
    if not (math.isfinite(f_res) and math.isfinite(u_amp)):
        return "non_finite"
    rate = (f_hi - f_lo) / duration
    seen_lo = f_lo + (rate * t_settle if sweep == SWEEPS[0] else 0.0)
    seen_hi = f_hi - (0.0 if sweep == SWEEPS[0] else rate * t_settle)
    edge = max(0.25 * margin, rate / f_res)  # one excitation cycle at least
    if f_res <= seen_lo + edge or f_res >= seen_hi - edge:
        return "band_edge"
    return "ok"


def flag_jumps(df: pd.DataFrame, jump_u_tol: float, jump_f_tol: float) -> pd.DataFrame:
    """Set ``jump`` on time rows whose up and down sweeps disagree.

    The criterion is ``jumps.up_down_jump``. Needs the helper column
    ``_zeta`` (HB damping ratio at the top amplitude, NaN where unknown).
    """
    df = df.copy()
    df["jump"] = False
    keys = ["param_id", "level"]
    up = df[df["sweep"] == SWEEPS[0]].set_index(keys)
    down = df[df["sweep"] == SWEEPS[1]].set_index(keys)
    both = up.index.intersection(down.index)
    if len(both) == 0:
        return df
    jump = up_down_jump(
        up.loc[both, "u_amp"].to_numpy(),
        down.loc[both, "u_amp"].to_numpy(),
        jump_u_tol,
        up.loc[both, "f_res"].to_numpy(),
        down.loc[both, "f_res"].to_numpy(),
        up.loc[both, "_zeta"].to_numpy(),
        jump_f_tol,
    )
    flagged = set(map(tuple, np.asarray(both.to_frame().to_numpy()[jump], dtype=object)))
    mask = [(p, lv) in flagged for p, lv in zip(df["param_id"], df["level"])]
    df.loc[mask, "jump"] = True
    return df
