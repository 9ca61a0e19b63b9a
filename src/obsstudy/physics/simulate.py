"""Linearity-plot rows for a batch of parameter sets: harmonic balance or time.

:func:`simulate_batch` is the one entry point used by the command line and
the workflow. It returns one row per (parameter set, force level, sweep
[, HB root]) with the columns documented in :data:`obsstudy.io.COLUMNS`.
A numerical failure of one simulation is a flagged row (``status``), never
an exception for the batch; invalid models or parameters raise
:class:`obsstudy.models.ModelError` before anything runs.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from ..errors import InputError
from ..io import HB_METHODS, METHODS, SWEEPS
from . import elements as el
from . import engine, hb
from .linearity import flag_jumps, time_status
from .models import DEFAULT_SCALING, HysteresisScaling, Model, get_model
from .sweep import SweepSettings, design, rising_branch

#: systems integrated per engine call (progress is reported between calls)
ENGINE_CHUNK = 256


def _forces_matrix(forces, n_sets: int) -> np.ndarray:
    f = np.asarray(forces, dtype=float)
    if f.ndim == 1:
        f = np.broadcast_to(f, (n_sets, f.size))
    if f.ndim != 2 or f.shape[0] != n_sets or f.shape[1] == 0:
        raise InputError(f"forces must have shape (n_levels,) or ({n_sets}, n_levels), got {f.shape}")
    if not np.all(np.isfinite(f)) or np.any(f <= 0):
        raise InputError("forces must be finite and > 0 [N]")
    return np.sort(f, axis=1)


#: the resonant-cycle columns of an HB row: first-order HB has no higher
#: harmonics and no time history ("not available")
NO_CYCLE = {
    "h2": np.nan,
    "h3": np.nan,
    "h2_phase": np.nan,
    "h3_phase": np.nan,
    "fs_u": None,
    "fs_v": None,
    "fs_r": None,
}


def _snapshot(x: np.ndarray) -> list[float] | None:
    """One force-state snapshot row (float64[32]) as a list cell; None (null) if not all finite."""
    return [float(a) for a in x] if np.isfinite(x).all() else None


def _base_row(model: Model, method: str) -> dict:
    return {
        "model": model.id,
        "stiffness": model.stiffness,
        "damping": model.damping,
        "params": model.params_json,
        "param_id": model.param_id,
        "method": method,
    }


def hb_rows(model: Model, p_amp: np.ndarray, settings: SweepSettings, method: str = "hb") -> list[dict]:
    """Phase-resonance HB rows for one model at forces p_amp [N]: all roots.

    method: 'hb' (the bias term as ``settings.hb_bias``) or 'hb_paper' (no bias term)."""
    rows = []
    base = _base_row(model, method)
    if not HB_METHODS[method]:
        settings = dataclasses.replace(settings, hb_bias=False)
    roots = hb.amplitudes_at_forces(model, p_amp, with_bias=settings.hb_bias)
    for level, (p, amps) in enumerate(zip(p_amp, roots)):
        common = dict(
            base,
            sweep="phase_resonance",
            level=level,
            p_amp=float(p),
            f_start=np.nan,
            f_end=np.nan,
            duration=np.nan,
            dt=np.nan,
            **NO_CYCLE,
        )
        if not amps:
            rows.append(
                dict(
                    common,
                    branch=0,
                    u_amp=np.nan,
                    f_res=np.nan,
                    zeta_eq=np.nan,
                    u_mean=np.nan,
                    jump=False,
                    status="no_hb_solution",
                )
            )
            continue
        a = np.asarray(amps, dtype=float)
        pr = hb.phase_resonance(model, a, with_bias=settings.hb_bias)
        rising = rising_branch(model, a, settings.hb_bias)
        for j in range(a.size):
            rows.append(
                dict(
                    common,
                    branch=j,
                    u_amp=float(a[j]),
                    f_res=float(pr["f_res"][j]),
                    zeta_eq=float(pr["zeta_eq"][j]),
                    u_mean=float(pr["u0"][j]),
                    jump=a.size > 1,
                    status="ok" if rising[j] else "falling_branch",
                )
            )
    return rows


def _z_init(model: Model, u0: np.ndarray) -> np.ndarray:
    """Stuck hysteretic element force [N] consistent with the initial displacement."""
    for kind, p in zip(model.kinds, model.pars):
        if kind == el.JENKINS:
            return np.clip(p[0] * u0, -p[1], p[1])
        if kind == el.VALANIS:
            # virgin loading from rest at 0 (E0 u0 lies beyond the slip lines
            # once |u0| exceeds a few relaxation lengths: eq. 30 is singular there)
            return np.array(
                [el.valanis_map(p[0], p[1], p[2], p[3], 0.0, 0.0, float(u)) for u in np.ravel(u0)]
            ).reshape(np.shape(u0))
    return np.zeros_like(u0)


def time_rows(
    models: Sequence[Model],
    forces: np.ndarray,
    sweeps: Sequence[str],
    settings: SweepSettings,
    progress: bool = False,
    duration_scale: Sequence[float] | None = None,
    levels: Sequence[Sequence[int]] | None = None,
) -> list[dict]:
    """Swept-sine rows for models sharing one element structure, all in batches.

    forces [N]: float64[n_models, n_levels]; sweeps: subset of ('up', 'down').
    levels: per model, the indices of the levels to simulate (default all): a ragged
    batch (the convergence gate's reruns) without simulating the padding of ``forces``.
    duration_scale [-]: per model, the designed sweep duration times this (default 1;
    the convergence gate's phase scan: a scale of 1 + O(1e-5) moves the excitation
    phase at a given frequency by a fraction of a cycle, the rate by O(1e-5)).
    """
    plans = []  # (model index, level, sweep, design, f_start, f_end, u0, v0)
    systems = {k: [] for k in ("pars", "m", "p", "f0", "f1", "T", "dt", "ts", "u0", "v0", "z0", "ul")}
    designs = []
    scale = np.ones(len(models)) if duration_scale is None else np.asarray(duration_scale, dtype=float)
    for mi, model in enumerate(models):
        d = design(model, forces[mi], settings)
        designs.append(d)
        for level in range(forces.shape[1]) if levels is None else levels[mi]:
            for sw in sweeps:
                f0, f1 = (d.f_lo[level], d.f_hi[level]) if sw == "up" else (d.f_hi[level], d.f_lo[level])
                u0, v0 = d.init[sw][0][level], d.init[sw][1][level]
                plans.append((mi, level, sw))
                systems["pars"].append(model.pars)
                systems["m"].append(model.m)
                systems["p"].append(forces[mi, level])
                systems["f0"].append(f0)
                systems["f1"].append(f1)
                systems["T"].append(d.duration[level] * scale[mi])
                systems["dt"].append(d.dt[level])
                systems["ts"].append(d.t_settle[level])
                systems["u0"].append(u0)
                systems["v0"].append(v0)
                systems["z0"].append(float(_z_init(model, np.array([u0]))[0]))
                systems["ul"].append(d.u_limit[level])
    arr = {k: np.asarray(v, dtype=float) for k, v in systems.items()}
    kinds = models[0].kinds
    n = len(plans)
    res = {k: np.empty(n) for k in ("u_amp", "u_mean", "f_res", "h2", "h3", "h2_phase", "h3_phase")}
    snap = {k: np.empty((n, engine.SNAPSHOT_POINTS)) for k in ("fs_u", "fs_v", "fs_r")}
    status = np.zeros(n, dtype=np.int64)
    t0 = time.perf_counter()
    for a in range(0, n, ENGINE_CHUNK):
        b = min(a + ENGINE_CHUNK, n)
        r = engine.run_sweeps(
            kinds,
            arr["pars"][a:b],
            arr["m"][a:b],
            arr["p"][a:b],
            arr["f0"][a:b],
            arr["f1"][a:b],
            arr["T"][a:b],
            arr["dt"][a:b],
            arr["ts"][a:b],
            u_init=arr["u0"][a:b],
            v_init=arr["v0"][a:b],
            z_init=arr["z0"][a:b],
            u_limit=arr["ul"][a:b],
            threads=settings.threads,
        )
        for key, x in res.items():
            x[a:b] = getattr(r, key)
        for key, x in snap.items():
            x[a:b] = getattr(r, key)
        status[a:b] = r.status
        if progress and time.perf_counter() - t0 > 2.0:
            print(
                f"obsstudy: time simulations {b}/{n} ({time.perf_counter() - t0:.1f} s)",
                file=sys.stderr,
                flush=True,
            )
    rows = []
    for k, (mi, level, sw) in enumerate(plans):
        d = designs[mi]
        st = time_status(
            int(status[k]),
            res["f_res"][k],
            res["u_amp"][k],
            d.f_lo[level],
            d.f_hi[level],
            d.margin[level],
            models[mi].u_ref,
            sw,
            d.t_settle[level],
            arr["T"][k],
        )
        f0, f1 = arr["f0"][k], arr["f1"][k]
        rows.append(
            dict(
                _base_row(models[mi], "time"),
                sweep=sw,
                branch=0,
                level=level,
                p_amp=float(forces[mi, level]),
                u_amp=float(res["u_amp"][k]),
                f_res=float(res["f_res"][k]),
                zeta_eq=np.nan,
                u_mean=float(res["u_mean"][k]),
                jump=False,
                status=st,
                f_start=float(f0),
                f_end=float(f1),
                duration=float(arr["T"][k]),
                dt=float(arr["dt"][k]),
                h2=float(res["h2"][k]),
                h3=float(res["h3"][k]),
                h2_phase=float(res["h2_phase"][k]),
                h3_phase=float(res["h3_phase"][k]),
                fs_u=_snapshot(snap["fs_u"][k]),
                fs_v=_snapshot(snap["fs_v"][k]),
                fs_r=_snapshot(snap["fs_r"][k]),
                _zeta=float(d.zeta[level]),
            )
        )
    return rows


def simulate_batch(
    model_id: str,
    param_sets: Iterable[Mapping[str, float]] | None,
    forces,
    method: str,
    sweeps: Sequence[str] = SWEEPS,
    settings: SweepSettings | None = None,
    scaling: HysteresisScaling = DEFAULT_SCALING,
    progress: bool = False,
    levels: Sequence[Sequence[int]] | None = None,
) -> pd.DataFrame:
    """Linearity-plot rows for ``model_id`` at each parameter set and force level.

    param_sets: parameter overrides, one mapping per set (None: defaults).
    forces [N]: shape (n_levels,) shared, or (n_sets, n_levels) per set.
    method: 'hb' (harmonic balance with the bias term), 'hb_paper' (without: the
    paper's first-order HB about zero) or 'time'; sweeps: subset of ('up', 'down') for time.
    levels (time only): per set, the indices of the sorted levels to simulate (default all).
    Returns a DataFrame with the columns of :data:`obsstudy.io.COLUMNS`.
    """
    if method not in METHODS:
        raise InputError(f"method must be one of {METHODS}, got {method!r}")
    sweeps = tuple(sweeps)
    if not sweeps or any(s not in SWEEPS for s in sweeps):
        raise InputError(f"sweeps must be a non-empty subset of {SWEEPS}, got {sweeps!r}")
    settings = settings or SweepSettings()
    sets = list(param_sets) if param_sets is not None else [{}]
    if not sets:
        raise InputError("param_sets is empty")
    models = [get_model(model_id, p, scaling) for p in sets]
    F = _forces_matrix(forces, len(models))
    if method in HB_METHODS:
        rows = [r for m, f in zip(models, F) for r in hb_rows(m, f, settings, method)]
        df = pd.DataFrame(rows)
    else:
        df = pd.DataFrame(time_rows(models, F, sweeps, settings, progress, levels=levels))
        df = flag_jumps(df, settings.jump_u_tol, settings.jump_f_tol).drop(columns="_zeta")
    from ..io import COLUMNS

    df = df[list(COLUMNS)]
    return df.astype({"branch": "int16", "level": "int32", "jump": "bool"}).reset_index(drop=True)
