"""Synthetic linearity tables for tests of the learning side (no time integration).

``synthetic_linearity`` builds a table in the ``simulate_batch`` schema plus
the workflow's grid columns (``design``, ``grid_point``) from the harmonic
balance of record, ``obsstudy.physics``: the ``hb`` rows are
``simulate.hb_rows`` (every root of p_amp(A) = p found by
``hb.amplitudes_at_forces``, f_res from ``hb.phase_resonance``, status
``falling_branch`` off the rising part of the backbone), so no describing
function is written here. The ``time`` rows are an idealisation of a swept
sine on the same roots (see ``synthetic_linearity``), in seconds instead of
the minutes a simulated study takes.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

import numpy as np
import pandas as pd

from obsstudy.physics import hb
from obsstudy.physics import models as M
from obsstudy.physics.simulate import hb_rows
from obsstudy.physics.sweep import SweepSettings

#: force designs (lo, hi) as multiples of p_ref = p_amp(u_ref) of the phase-resonance backbone
DESIGNS = {"low": (0.2, 2.0), "high": (1.0, 20.0)}


def _parameter_sets(model_id: str, n_params: int, spread: float, rng) -> list[dict]:
    """The defaults (first set, no overrides) and random log-uniform factors within 1 +/- spread."""
    base = M.defaults(model_id)
    names = [k for k in base if k not in ("m", "c", "s") and base[k] != 0]
    sets, tries = [{}], 0
    while len(sets) < n_params and tries < 50 * n_params:
        tries += 1
        ov = {k: base[k] * math.exp(rng.uniform(-1, 1) * math.log1p(spread)) for k in names}
        try:
            M.get_model(model_id, ov)
        except M.ModelError:
            continue
        sets.append(ov)
    return sets


def _time_rows(hb_level: list[dict]) -> list[dict]:
    """Idealised up and down sweep rows of one force level from its HB rows (all roots).

    The up sweep records the largest root for a hardening backbone (f_res
    rises from the smallest to the largest root), the smallest for a
    softening one; the down sweep the other end; ``jump`` where several
    roots exist. No root: both sweeps ``band_edge`` with NaN values.
    """
    common = {k: v for k, v in hb_level[0].items() if k not in ("u_amp", "f_res", "branch", "jump", "status")}
    common.update(method="time", branch=0, zeta_eq=np.nan, u_mean=0.0)
    roots = [(r["u_amp"], r["f_res"]) for r in hb_level if np.isfinite(r["u_amp"])]
    if not roots:
        return [
            dict(common, sweep=sw, u_amp=np.nan, f_res=np.nan, jump=False, status="band_edge")
            for sw in ("up", "down")
        ]
    small, big = roots[0], roots[-1]
    up, down = (big, small) if big[1] >= small[1] else (small, big)
    return [
        dict(common, sweep=sw, u_amp=a, f_res=f, jump=len(roots) > 1, status="ok")
        for sw, (a, f) in (("up", up), ("down", down))
    ]


def synthetic_linearity(
    model_ids: Iterable[str],
    n_params: int = 3,
    levels: int = 10,
    designs: Mapping[str, tuple[float, float]] | None = None,
    spread: float = 0.3,
    seed: int = 0,
    methods: Iterable[str] = ("hb", "time"),
) -> pd.DataFrame:
    """A linearity table (rows as ``simulate_batch``, plus ``design`` and ``grid_point``).

    Parameter sets per model: the defaults, then ``n_params - 1`` random
    log-uniform scalings within ``1 +/- spread`` of every non-zero parameter
    but m, c and s (``seed``). Forces: ``levels`` log-spaced multiples
    ``designs[name] = (lo, hi)`` (default ``DESIGNS``) of p_ref, the
    phase-resonance force at the model's u_ref. ``hb`` rows: every root,
    branch 0 the smallest (``simulate.hb_rows`` with the default
    ``SweepSettings``); ``time`` rows: ``_time_rows``.
    """
    settings = SweepSettings()
    designs = dict(designs or DESIGNS)
    methods = tuple(methods)
    rng = np.random.default_rng(seed)
    rows = []
    for mid in model_ids:
        for gp, ov in enumerate(_parameter_sets(mid, n_params, spread, rng)):
            model = M.get_model(mid, ov)
            p_ref = float(hb.phase_resonance(model, model.u_ref, with_bias=settings.hb_bias)["p_amp"])
            for dname, (lo, hi) in designs.items():
                forces = p_ref * np.geomspace(lo, hi, levels)
                by_level: dict[int, list[dict]] = {}
                for r in hb_rows(model, forces, settings):
                    by_level.setdefault(r["level"], []).append(dict(r, design=dname, grid_point=gp))
                for lev in range(levels):
                    if "hb" in methods:
                        rows += by_level[lev]
                    if "time" in methods:
                        rows += _time_rows(by_level[lev])
    df = pd.DataFrame(rows)
    df["level"] = df["level"].astype(np.int32)
    df["branch"] = df["branch"].astype(np.int16)
    return df
