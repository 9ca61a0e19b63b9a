"""Features of linearity plots, as an engineer would see them.

A *curve* is the set of rows of one ``(model, param_id, design, method,
sweep)`` over the force levels ``0..L-1`` of a linearity table (the
``simulate_batch`` schema of docs/CONTRACTS.md plus the workflow's grid
columns). For ``method == 'hb'`` a level can have several roots; the curve
takes the largest-amplitude root with ``status == 'ok'`` (what a
phase-resonance test that follows the upper branch records).

``build_features`` turns every curve, for every measurement-noise level,
number of levels seen and replicate, into one row of dimensionless features
computed **only** from the normalised plots (u/u_max against p/p_max and
f/f_max against u/u_max) and from the disagreement of the up and down sweeps
of the same design. The features are documented in docs/analysis.md; the
list is ``FEATURES`` and their values for a linear system are
``LINEAR_REFERENCE``.
"""

from __future__ import annotations

import hashlib
import math
import warnings
from collections.abc import Iterable, Mapping

import numpy as np
import pandas as pd

from ..io import HB_METHODS
from ..study.config import defaults as study_defaults
from . import techniques

#: columns that identify a curve in the linearity table
CURVE_KEYS = ("model", "stiffness", "damping", "param_id", "design", "method", "sweep")
#: key columns of a feature row
KEY_COLUMNS = CURVE_KEYS + ("noise", "n_levels", "replicate")
#: cross-validation group of a row: its parameter set joined with every parameter set
#: whose noise-free curves duplicate its own (``duplicates.cv_groups``)
GROUP_COLUMN = "cv_group"
#: optional columns carried to the feature rows (and on to the predictions):
#: ``grid_point`` and ``SPLIT_COLUMN`` from the linearity table, ``GROUP_COLUMN`` from ``duplicates``
SPLIT_COLUMN = "split"
CARRY_COLUMNS = ("grid_point", "grid_strength", SPLIT_COLUMN, GROUP_COLUMN)
#: bump when a feature definition changes (saved classifiers check it)
FEATURE_VERSION = 1
#: fewest valid levels a curve needs to get features
MIN_LEVELS = 3
#: design name used when the linearity table has no ``design`` column
DEFAULT_DESIGN = "default"
#: lower clip of the multiplicative noise factor 1 + noise * z (keeps values > 0)
NOISE_FACTOR_MIN = 0.05
#: a normalised quantity that varies by less than this is "flat"
FLAT_TOL = 1e-9

FEATURES = (
    # frequency plot f/f_max against u/u_max
    "feat_f_range",  # 1 - min f/f_max
    "feat_f_net",  # f/f_max at largest u minus at smallest u
    "feat_f_slope",  # LS slope of f/f_max vs u/u_max
    "feat_f_curv",  # LS quadratic coefficient of f/f_max vs standardised u/u_max
    "feat_f_logslope",  # LS slope of f/f_max vs log10(u/u_max)
    "feat_f_monotone",  # |net| / total variation
    "feat_f_argmin_u",  # u/u_max where f is lowest
    "feat_f_argmax_u",  # u/u_max where f is highest
    "feat_f_onset",  # log-position along u where half of the f variation is reached
    # amplitude plot u/u_max against p/p_max
    "feat_u_logslope",  # LS slope of ln(u/u_max) vs ln(p/p_max)
    "feat_u_logcurv",  # LS quadratic coefficient of the same
    "feat_u_gain",  # ln((u/u_max)/(p/p_max)) at the smallest force
    "feat_u_dev_mean",  # mean of u/u_max - p/p_max
    "feat_u_dev_max",  # max |u/u_max - p/p_max|
    "feat_u_monotone",  # |net| / total variation of u/u_max sorted by p
    # up/down sweep disagreement (time method; 0 where one sweep only)
    "feat_ud_jump",  # share of levels flagged as a jump
    "feat_ud_df",  # max |f_up - f_down| / f_max over common levels
    "feat_ud_du",  # max |u_up - u_down| / u_max over common levels
)

#: noise ratios of the measurements beyond the plot (``learn.techniques``)
MEASUREMENT_NOISE_KEYS = ("offset_noise_ratio", "harmonic_noise_ratio", "force_state_noise_ratio")
#: the force-state snapshot columns of a linearity table (u, v, r)
FS_COLUMNS = ("fs_u", "fs_v", "fs_r")

#: feature values of a noise-free linear system
LINEAR_REFERENCE = {
    "feat_f_range": 0.0,
    "feat_f_net": 0.0,
    "feat_f_slope": 0.0,
    "feat_f_curv": 0.0,
    "feat_f_logslope": 0.0,
    "feat_f_monotone": 1.0,
    "feat_f_argmin_u": 1.0,
    "feat_f_argmax_u": 1.0,
    "feat_f_onset": 0.5,
    "feat_u_logslope": 1.0,
    "feat_u_logcurv": 0.0,
    "feat_u_gain": 0.0,
    "feat_u_dev_mean": 0.0,
    "feat_u_dev_max": 0.0,
    "feat_u_monotone": 1.0,
    "feat_ud_jump": 0.0,
    "feat_ud_df": 0.0,
    "feat_ud_du": 0.0,
}

DEFAULT_CFG = study_defaults()["features"]


# --------------------------------------------------------------------------
# curves
# --------------------------------------------------------------------------


def select_levels(n_total: int, n: int) -> np.ndarray:
    """Indices of ``n`` of ``n_total`` levels, evenly spaced, always 0 and the largest."""
    if n < 1 or n > n_total:
        raise ValueError(f"cannot select {n} of {n_total} levels")
    if n == 1:
        return np.array([n_total - 1])
    return np.round(np.linspace(0, n_total - 1, n)).astype(np.int64)


def curve_points(linearity_df: pd.DataFrame) -> pd.DataFrame:
    """One row per curve and level: the point an engineer would record.

    Keeps the ``status == 'ok'`` rows with finite positive p_amp, u_amp and
    f_res; per (curve, level) the largest-amplitude one (hb: upper branch).
    Adds ``design`` = ``DEFAULT_DESIGN`` if the table has none.
    """
    df = with_design(linearity_df)
    ok = df["status"].astype(str) == "ok"
    for c in ("p_amp", "u_amp", "f_res"):
        v = pd.to_numeric(df[c], errors="coerce")
        ok &= np.isfinite(v) & (v > 0)
    d = df.loc[ok]
    d = d.sort_values(list(CURVE_KEYS) + ["level", "u_amp"], kind="mergesort")
    return d.drop_duplicates(list(CURVE_KEYS) + ["level"], keep="last").reset_index(drop=True)


def with_design(df: pd.DataFrame) -> pd.DataFrame:
    """``df`` with a ``design`` column (``DEFAULT_DESIGN`` if it has none).

    Raises ``KeyError`` naming the columns of a linearity table that ``df`` lacks.
    """
    missing = [
        c
        for c in (
            "model",
            "stiffness",
            "damping",
            "param_id",
            "method",
            "sweep",
            "level",
            "p_amp",
            "u_amp",
            "f_res",
            "status",
        )
        if c not in df
    ]
    if missing:
        raise KeyError(f"linearity table lacks columns {missing}")
    if "design" not in df:
        df = df.assign(design=DEFAULT_DESIGN)
    return df


def _h64(s: str) -> int:
    return int.from_bytes(hashlib.sha256(str(s).encode()).digest()[:8], "little")


def curve_seed(seed: int, key: Iterable, replicate: int) -> np.random.SeedSequence:
    """Seed of the noise of one curve and replicate (independent of row order)."""
    return np.random.SeedSequence(
        [int(seed) & 0xFFFFFFFFFFFFFFFF] + [_h64(k) for k in key] + [int(replicate)]
    )


class _Curves:
    """Curves of a linearity table as padded arrays (n_curves, L_max)."""

    def __init__(self, linearity_df: pd.DataFrame):
        df = with_design(linearity_df)
        keys = list(CURVE_KEYS)
        allc = df[keys + ["level"]].copy()
        for k in keys:
            allc[k] = allc[k].astype(str)
        g = allc.groupby(keys, sort=True, observed=True)
        self.keys = g["level"].max().reset_index().rename(columns={"level": "L"})  # sorted
        self.keys["L"] = self.keys["L"].astype(np.int64) + 1
        n = len(self.keys)
        self.L = self.keys["L"].to_numpy()
        lmax = int(self.L.max()) if n else 0
        cid = pd.Series(np.arange(n), index=pd.MultiIndex.from_frame(self.keys[keys]))
        pts = curve_points(df)
        for k in keys:
            pts[k] = pts[k].astype(str)
        idx = cid.loc[pd.MultiIndex.from_frame(pts[keys])].to_numpy() if len(pts) else np.zeros(0, np.int64)
        lev = pts["level"].to_numpy(np.int64)
        self.P = np.full((n, lmax), np.nan)
        self.U = np.full((n, lmax), np.nan)
        self.F = np.full((n, lmax), np.nan)
        self.J = np.zeros((n, lmax), bool)
        self.P[idx, lev] = pts["p_amp"].to_numpy(float)
        self.U[idx, lev] = pts["u_amp"].to_numpy(float)
        self.F[idx, lev] = pts["f_res"].to_numpy(float)
        if "jump" in pts:
            # hb's flag means "several roots": a phase-resonance test on the
            # upper branch does not see it, so only swept-sine jumps count
            jmp = pts["jump"].fillna(False).to_numpy(bool) & ~pts["method"].isin(list(HB_METHODS)).to_numpy()
            self.J[idx, lev] = jmp
        self._measurements(pts, idx, lev, n, lmax)
        # carried columns (first value per curve)
        self.carry = {}
        for c in CARRY_COLUMNS:
            if c in df:
                first = df[keys + [c]].astype({k: str for k in keys}).drop_duplicates(keys)
                m = self.keys[keys].merge(first, on=keys, how="left")
                self.carry[c] = m[c].to_numpy()
        # up/down partner (same model, param_id, design, method)
        self.partner = np.full(n, -1, np.int64)
        sw = self.keys["sweep"].to_numpy()
        other = np.where(sw == "up", "down", np.where(sw == "down", "up", ""))
        pk = self.keys.assign(sweep=other)
        has = other != ""
        if has.any():
            mi = pd.MultiIndex.from_frame(pk.loc[has, keys])
            pos = cid.reindex(mi).to_numpy()
            ok = np.isfinite(pos)
            tgt = np.flatnonzero(has)
            self.partner[tgt[ok]] = pos[ok].astype(np.int64)
        # hb records a single curve per design: no up/down comparison
        self.partner[self.keys["method"].isin(list(HB_METHODS)).to_numpy()] = -1

    def _measurements(self, pts, idx, lev, n, lmax):
        """The measurements beyond the plot (``learn.techniques``): offset ratio
        ``O`` = u_mean / u_amp and complex harmonic ratios ``H2``, ``H3`` (n, L_max),
        and the force-state snapshots of each curve's lowest and largest level
        ``FS`` (n, 2, 3, P) (``techniques.FS_LEVELS``; u, v, r)."""
        self.O = np.full((n, lmax), np.nan)
        self.H2 = np.full((n, lmax), np.nan, complex)
        self.H3 = np.full((n, lmax), np.nan, complex)
        if "u_mean" in pts:
            self.O[idx, lev] = pts["u_mean"].to_numpy(float) / pts["u_amp"].to_numpy(float)
        for k, H in (("h2", self.H2), ("h3", self.H3)):
            if k in pts and f"{k}_phase" in pts:
                H[idx, lev] = pts[k].to_numpy(float) * np.exp(1j * pts[f"{k}_phase"].to_numpy(float))
        has_fs = all(c in pts for c in FS_COLUMNS) and len(pts) > 0
        # points per cycle: those of the table (32 from the engine, docs/data.md)
        npts = max((len(v) for v in pts["fs_u"] if v is not None), default=0) if has_fs else 0
        self.FS = np.full((n, len(techniques.FS_LEVELS), 3, max(npts, 1)), np.nan)
        for i, at in enumerate(techniques.FS_LEVELS):
            # the lowest and the largest level of the curve
            sel = (lev == 0) if at == "lo" else (lev == self.L[idx] - 1)
            for j, c in enumerate(FS_COLUMNS if npts else ()):
                vals = pts[c].to_numpy(object)[sel]
                ok = np.array([v is not None and len(v) == npts for v in vals], bool)
                if ok.any():
                    self.FS[idx[sel][ok], i, j] = np.stack([np.asarray(v, float) for v in vals[ok]])

    def __len__(self):
        return len(self.keys)

    def noise(self, seed: int, replicates: int, rows=None, salt: tuple = (), shape=None) -> np.ndarray:
        """Standard normal draws (n_rows, replicates, *shape), by default shape (3, L_max): p, u, f.

        ``rows``: curve indices (default all); ``salt``: extra seed keys (a
        different stream, e.g. the detection calibration's or a measurement's,
        ``techniques.SALT``); ``shape``: (k, P) draws per curve (default
        (3, the curve's levels), zero-padded to L_max).
        """
        rows = np.arange(len(self)) if rows is None else np.asarray(rows)
        lmax = self.P.shape[1]
        full = (3, lmax) if shape is None else tuple(shape)
        z = np.zeros((len(rows), replicates) + full)
        kv = self.keys[list(CURVE_KEYS)].to_numpy()
        # the HB variants are one phase-resonance test analysed two ways: the same draws
        im = CURVE_KEYS.index("method")
        kv[:, im] = ["hb" if m in HB_METHODS else m for m in kv[:, im]]
        for i, c in enumerate(rows):
            L = int(self.L[c]) if shape is None else full[1]
            for r in range(replicates):
                rng = np.random.default_rng(curve_seed(seed, tuple(kv[c]) + tuple(salt), r))
                z[i, r, :, :L] = rng.standard_normal((full[0], L))
        return z


# --------------------------------------------------------------------------
# vectorised features
# --------------------------------------------------------------------------


def _nanfill(a, v):
    return np.where(np.isfinite(a), a, v)


def _sorted_by(key, *arrs):
    """Sort each row by key (NaN last); returns sorted key, arrays, count valid."""
    order = np.argsort(_nanfill(key, np.inf), axis=1, kind="stable")
    out = [np.take_along_axis(a, order, axis=1) for a in (key,) + arrs]
    return out, np.isfinite(key).sum(axis=1)


def _last(a, nv):
    return a[np.arange(a.shape[0]), np.maximum(nv - 1, 0)]


def _lsq_slope(x, y, w):
    """Least-squares slope of y on x per row over the levels w (NaN where x does not vary)."""
    n = w.sum(axis=1)
    xb = np.where(w, x, 0).sum(axis=1) / n
    yb = np.where(w, y, 0).sum(axis=1) / n
    dx = np.where(w, x - xb[:, None], 0)
    dy = np.where(w, y - yb[:, None], 0)
    sxx = (dx * dx).sum(axis=1)
    sxy = (dx * dy).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = sxy / sxx
    return np.where(sxx > 1e-300, s, np.nan)


def _lsq_quad(x, y, w, standardise: bool):
    """Quadratic LS coefficient of y on x per row (x standardised or raw)."""
    n = w.sum(axis=1)
    xb = np.where(w, x, 0).sum(axis=1) / n
    xs = np.sqrt(np.where(w, (x - xb[:, None]) ** 2, 0).sum(axis=1) / n)
    good = xs > 1e-12
    xs1 = np.where(good, xs, 1.0)
    t = np.where(w, (x - xb[:, None]) / xs1[:, None], 0)
    yy = np.where(w, y, 0)
    wf = w.astype(float)
    S = [(wf * t**k).sum(axis=1) for k in range(5)]
    T = [(yy * t**k).sum(axis=1) for k in range(3)]
    M = np.stack(
        [
            np.stack([S[0], S[1], S[2]], -1),
            np.stack([S[1], S[2], S[3]], -1),
            np.stack([S[2], S[3], S[4]], -1),
        ],
        -2,
    )
    b = np.stack(T, -1)
    det = np.linalg.det(M)
    scale = np.maximum(S[0], 1.0) ** 3
    good &= np.abs(det) > 1e-10 * scale
    M[~good] = np.eye(3)
    b[~good] = 0.0
    c = np.linalg.solve(M, b[..., None])[..., 0]
    c2 = c[:, 2]
    if not standardise:
        c2 = c2 / xs1**2
    return np.where(good, c2, np.nan)


def _tv(a):
    d = np.abs(np.diff(a, axis=1))
    return np.nansum(d, axis=1)


def _freq_features(y, g):
    """Features of f/f_max (g) against u/u_max (y); rows valid-first after sort."""
    (ys, gs), nv = _sorted_by(y, g)
    w = np.isfinite(ys)
    out = {}
    gmin = np.nanmin(gs, axis=1)
    gmax = np.nanmax(gs, axis=1)
    flat = (gmax - gmin) <= FLAT_TOL
    out["feat_f_range"] = 1.0 - gmin
    net = _last(gs, nv) - gs[:, 0]
    out["feat_f_net"] = net
    s = _lsq_slope(ys, gs, w)
    out["feat_f_slope"] = _nanfill(s, 0.0)
    out["feat_f_curv"] = _nanfill(_lsq_quad(ys, gs, w, standardise=True), 0.0)
    ly = np.log10(np.where(w, ys, 1.0))
    s = _lsq_slope(ly, gs, w)
    out["feat_f_logslope"] = _nanfill(s, 0.0)
    tv = _tv(gs)
    with np.errstate(invalid="ignore", divide="ignore"):
        mono = np.abs(net) / tv
    out["feat_f_monotone"] = np.where(tv <= FLAT_TOL, 1.0, mono)
    rows = np.arange(len(ys))
    imin = np.argmin(_nanfill(gs, np.inf), axis=1)
    imax = np.argmax(_nanfill(gs, -np.inf), axis=1)
    out["feat_f_argmin_u"] = np.where(flat, 1.0, ys[rows, imin])
    out["feat_f_argmax_u"] = np.where(flat, 1.0, ys[rows, imax])
    # onset: log-position along u where the cumulative |df| reaches half of it
    d = np.nan_to_num(np.abs(np.diff(gs, axis=1)), nan=0.0)
    cum = np.concatenate([np.zeros((len(ys), 1)), np.cumsum(d, axis=1)], axis=1)
    tv1 = np.where(tv > FLAT_TOL, tv, 1.0)
    c = cum / tv1[:, None]
    lspan = np.log(_last(ys, nv) / ys[:, 0])
    lspan1 = np.where(lspan > 1e-12, lspan, 1.0)
    t = np.log(np.where(w, ys, 1.0) / ys[:, :1]) / lspan1[:, None]
    reach = (c >= 0.5 - 1e-12) & w
    k = np.argmax(reach, axis=1)
    k = np.maximum(k, 1)
    c0, c1 = c[rows, k - 1], c[rows, k]
    t0, t1 = t[rows, k - 1], t[rows, k]
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(c1 > c0, (0.5 - c0) / (c1 - c0), 0.0)
    onset = t0 + np.clip(frac, 0, 1) * (t1 - t0)
    out["feat_f_onset"] = np.where((tv <= FLAT_TOL) | (lspan <= 1e-12), 0.5, onset)
    return out


def _amp_features(x, y):
    """Features of u/u_max (y) against p/p_max (x)."""
    (xs, ys), nv = _sorted_by(x, y)
    w = np.isfinite(xs)
    out = {}
    lx = np.log(np.where(w, xs, 1.0))
    lyy = np.log(np.where(w, ys, 1.0))
    s = _lsq_slope(lx, lyy, w)
    out["feat_u_logslope"] = _nanfill(s, 1.0)
    out["feat_u_logcurv"] = _nanfill(_lsq_quad(lx, lyy, w, standardise=False), 0.0)
    out["feat_u_gain"] = np.log(ys[:, 0] / xs[:, 0])
    dev = ys - xs
    out["feat_u_dev_mean"] = np.nanmean(dev, axis=1)
    out["feat_u_dev_max"] = np.nanmax(np.abs(dev), axis=1)
    net = _last(ys, nv) - ys[:, 0]
    tv = _tv(ys)
    with np.errstate(invalid="ignore", divide="ignore"):
        mono = np.abs(net) / tv
    out["feat_u_monotone"] = np.where(tv <= FLAT_TOL, 1.0, mono)
    return out


def _updown_features(u, f, j, pu, pf, pj, has_partner):
    """Up/down disagreement on the common valid levels (raw arrays, selected levels)."""
    out = {}
    both = np.isfinite(u) & np.isfinite(f) & np.isfinite(pu) & np.isfinite(pf) & has_partner[:, None]
    own = np.isfinite(u) & np.isfinite(f)
    jj = j | (pj & has_partner[:, None])
    nown = own.sum(axis=1)
    out["feat_ud_jump"] = np.where(nown > 0, (jj & own).sum(axis=1) / np.maximum(nown, 1), 0.0)
    fmax = np.nanmax(np.where(both, np.maximum(f, pf), np.nan), axis=1, initial=-np.inf)
    umax = np.nanmax(np.where(both, np.maximum(u, pu), np.nan), axis=1, initial=-np.inf)
    anyb = both.any(axis=1)
    fmax1 = np.where(anyb, fmax, 1.0)
    umax1 = np.where(anyb, umax, 1.0)
    df = np.where(both, np.abs(f - pf), 0.0).max(axis=1, initial=0.0) / fmax1
    du = np.where(both, np.abs(u - pu), 0.0).max(axis=1, initial=0.0) / umax1
    out["feat_ud_df"] = np.where(anyb, df, 0.0)
    out["feat_ud_du"] = np.where(anyb, du, 0.0)
    return out


def _as_curves(p, u, f):
    """p, u, f as float arrays (n_curves, n_levels) (a 1-d input is one curve)."""
    p, u, f = (np.asarray(a, float) for a in (p, u, f))
    if p.ndim == 1:
        p, u, f = p[None], u[None], f[None]
    return p, u, f


def _valid_levels(p, u, f):
    """Levels with finite, positive p, u and f (the levels a curve uses)."""
    return np.isfinite(p) & np.isfinite(u) & np.isfinite(f) & (p > 0) & (u > 0) & (f > 0)


def force_span(p, u, f):
    """Force span [decades] of curves given as arrays (n_curves, n_levels).

    ``log10(p_max / p_min)`` over the valid levels (those the features use);
    NaN for a curve with fewer than ``MIN_LEVELS`` valid levels. Not a
    feature (the classifier does not see it; docs/measured.md); saved
    classifiers keep its training range to warn about a measured plot whose
    span lies outside it.
    """
    p, u, f = _as_curves(p, u, f)
    valid = _valid_levels(p, u, f)
    pm = np.where(valid, p, np.nan)
    with np.errstate(invalid="ignore", divide="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN rows
        span = np.log10(np.nanmax(pm, axis=1) / np.nanmin(pm, axis=1))
    return np.where(valid.sum(axis=1) >= MIN_LEVELS, span, np.nan)


def features_from_arrays(p, u, f, jump=None, partner_u=None, partner_f=None, partner_jump=None):
    """Features of curves given as arrays (n_curves, n_levels), NaN = missing level.

    Returns (dict feature -> array, n_valid). Rows with fewer than
    ``MIN_LEVELS`` valid levels get NaN features.
    """
    p, u, f = _as_curves(p, u, f)
    n = len(p)
    valid = _valid_levels(p, u, f)
    nv = valid.sum(axis=1)
    ok = nv >= MIN_LEVELS
    pm = np.where(valid, p, np.nan)
    um = np.where(valid, u, np.nan)
    fm = np.where(valid, f, np.nan)
    res = {k: np.full(n, np.nan) for k in FEATURES}
    if ok.any():
        P, U, F = pm[ok], um[ok], fm[ok]
        with np.errstate(invalid="ignore", divide="ignore"):
            x = P / np.nanmax(P, axis=1, keepdims=True)
            y = U / np.nanmax(U, axis=1, keepdims=True)
            g = F / np.nanmax(F, axis=1, keepdims=True)
            vals = _freq_features(y, g)
            vals.update(_amp_features(x, y))
            if jump is None:
                j = np.zeros_like(valid[ok])
            else:
                j = np.asarray(jump, bool).reshape(valid.shape)[ok]
            if partner_u is None:
                hp = np.zeros(ok.sum(), bool)
                pu = pf = np.full_like(U, np.nan)
                pj = np.zeros_like(j)
            else:
                pu = np.asarray(partner_u, float).reshape(valid.shape)[ok]
                pf = np.asarray(partner_f, float).reshape(valid.shape)[ok]
                pj = (
                    np.zeros_like(j)
                    if partner_jump is None
                    else np.asarray(partner_jump, bool).reshape(valid.shape)[ok]
                )
                pvalid = np.isfinite(pu) & np.isfinite(pf) & (pu > 0) & (pf > 0)
                pu = np.where(pvalid, pu, np.nan)
                pf = np.where(pvalid, pf, np.nan)
                hp = pvalid.any(axis=1)
            vals.update(_updown_features(U, F, j, pu, pf, pj, hp))
        for k in FEATURES:
            res[k][ok] = vals[k]
    return res, nv


# --------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------


def _cfg(cfg: Mapping | None) -> dict:
    c = dict(DEFAULT_CFG)
    c.update({k: v for k, v in (cfg or {}).items() if v is not None})
    noise = c["noise"]
    c["noise"] = [float(v) for v in (noise if isinstance(noise, (list, tuple)) else [noise])]
    nl = c["n_levels"]
    c["n_levels"] = [int(v) for v in (nl if isinstance(nl, (list, tuple)) else [nl])]
    c["replicates"] = int(c["replicates"])
    if any(v < 0 or not math.isfinite(v) for v in c["noise"]):
        raise ValueError(f"features.noise must be finite and >= 0, got {c['noise']}")
    if any(v < MIN_LEVELS for v in c["n_levels"]):
        raise ValueError(f"features.n_levels must be >= {MIN_LEVELS}, got {c['n_levels']}")
    if c["replicates"] < 1:
        raise ValueError("features.replicates must be >= 1")
    for k in ("freq_noise_ratio",) + MEASUREMENT_NOISE_KEYS:
        c[k] = float(c[k])
        if c[k] < 0 or not math.isfinite(c[k]):
            raise ValueError(f"features.{k} must be finite and >= 0, got {c[k]}")
    return c


def apply_noise(P, U, F, z, noise: float, freq_noise_ratio: float):
    """The measurement model: noisy copies of p, u, f arrays (n_curves, n_levels).

    ``z``: standard normal draws (n_curves, 3, n_levels) for p, u, f
    (``_Curves.noise``). Each value is multiplied by ``max(1 + sigma * z,
    NOISE_FACTOR_MIN)``, sigma = ``noise`` for p and u and ``noise *
    freq_noise_ratio`` for f.
    """
    fp = np.maximum(1 + noise * z[:, 0], NOISE_FACTOR_MIN)
    fu = np.maximum(1 + noise * z[:, 1], NOISE_FACTOR_MIN)
    ff = np.maximum(1 + noise * freq_noise_ratio * z[:, 2], NOISE_FACTOR_MIN)
    return P * fp, U * fu, F * ff


def measurements_from_arrays(P, U, F, O, H2, H3, fs) -> dict[str, np.ndarray]:
    """The features of the offset and harmonics over the valid levels of curves
    (n, L) (``techniques``), with the force-state features ``fs`` (per curve)."""
    valid = _valid_levels(P, U, F)
    with np.errstate(invalid="ignore", divide="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN rows
        um = np.where(valid, U, np.nan)
        y = um / np.nanmax(um, axis=1, keepdims=True)
    out = techniques.offset_features(np.where(valid, O, np.nan), y)
    out.update(techniques.harmonic_features(np.where(valid, H2, np.nan), np.where(valid, H3, np.nan), y))
    out.update(fs)
    return out


def build_features(
    linearity_df: pd.DataFrame, cfg_features: Mapping | None = None, seed: int = 0
) -> pd.DataFrame:
    """One row per curve x noise x n_levels x replicate (see module docstring).

    ``cfg_features``: ``noise`` (list of relative std of p_amp and u_amp),
    ``freq_noise_ratio`` (f_res gets ``noise * ratio``), ``n_levels`` (list,
    each >= 3), ``replicates`` (noise draws per curve; a noise level of 0 gets
    one replicate only). Noise is drawn per curve and replicate from
    ``SeedSequence(seed, model, param_id, design, method, sweep, replicate)``
    (the HB methods share ``hb``'s draws: common random numbers);
    the same draws are scaled by each noise level and subset for each
    n_levels (common random numbers), so results do not depend on row order.

    Columns: ``KEY_COLUMNS``, carried columns (``grid_point`` if the table has
    it; ``cv_group``, the cross-validation group of ``duplicates.cv_groups``), ``n_valid`` (levels used),
    ``p_span`` (force span [decades] of the levels used, ``force_span``; not a
    feature), ``exclude_reason`` ('' for a usable row; 'n_levels_gt_levels' or
    'too_few_valid_levels' otherwise, with NaN features), ``FEATURES`` and the
    features of the measurements beyond the plot (``techniques.all_features``:
    offset, harmonics, force state; NaN where the method does not record the
    measurement, ``techniques.AVAILABLE``, or the row lacks it).
    """
    from . import duplicates

    cfg = _cfg(cfg_features)
    cur = _Curves(linearity_df)
    n = len(cur)
    if n:
        groups = duplicates.cv_groups(duplicates.analyse(linearity_df))
        gk = groups.set_index(["method", "model", "param_id"])[GROUP_COLUMN]
        cur.carry[GROUP_COLUMN] = gk.reindex(
            pd.MultiIndex.from_frame(cur.keys[["method", "model", "param_id"]])
        ).to_numpy(dtype=object)
    noises = cfg["noise"]
    R = cfg["replicates"]
    ratio = cfg["freq_noise_ratio"]
    Z = cur.noise(seed, R) if (n and any(s > 0 for s in noises)) else None
    # the measurements beyond the plot: streams of their own (techniques.SALT)
    lmax = cur.P.shape[1]
    shapes = {
        "offset": (1, lmax),
        "harmonics": (4, lmax),
        "force_state": (cur.FS.shape[1] * 3, cur.FS.shape[3]),
    }
    Zm = {
        g: cur.noise(seed, R, salt=techniques.SALT[g], shape=shapes[g]) if Z is not None else None
        for g in techniques.MEASUREMENTS
    }
    methods = cur.keys["method"].astype(str).to_numpy()
    has = {g: np.isin(methods, techniques.AVAILABLE[g]) for g in techniques.MEASUREMENTS}
    blocks = []
    keydf = cur.keys
    partner = cur.partner
    hp = partner >= 0
    pidx = np.where(hp, partner, 0)
    for s in noises:
        reps = range(R) if s > 0 else range(1)
        for r in reps:
            if s > 0:
                Pn, Un, Fn = apply_noise(cur.P, cur.U, cur.F, Z[:, r], s, ratio)
                On = techniques.noisy_offset(cur.O, Zm["offset"][:, r, 0], s, cfg)
                zh = Zm["harmonics"][:, r]
                H2n = techniques.noisy_harmonic(cur.H2, zh[:, 0], zh[:, 1], s, cfg)
                H3n = techniques.noisy_harmonic(cur.H3, zh[:, 2], zh[:, 3], s, cfg)
                FSn = techniques.noisy_cycles(cur.FS, Zm["force_state"][:, r], s, cfg)
            else:
                Pn, Un, Fn = cur.P, cur.U, cur.F
                On, H2n, H3n, FSn = cur.O, cur.H2, cur.H3, cur.FS
            fsf = techniques.force_state_features(FSn)
            for nl in cfg["n_levels"]:
                feats = {k: np.full(n, np.nan) for k in FEATURES + techniques.all_features()}
                nvalid = np.zeros(n, np.int64)
                pspan = np.full(n, np.nan)
                reason = np.full(n, "", dtype=object)
                for L in np.unique(cur.L):
                    rows = np.flatnonzero(cur.L == L)
                    if nl > L:
                        reason[rows] = "n_levels_gt_levels"
                        continue
                    sel = select_levels(int(L), nl)
                    pr = pidx[rows]
                    # partner must have the same number of levels
                    hpr = hp[rows] & (cur.L[pr] == L)
                    pu = np.where(hpr[:, None], Un[pr][:, sel], np.nan)
                    pf = np.where(hpr[:, None], Fn[pr][:, sel], np.nan)
                    pj = cur.J[pr][:, sel] & hpr[:, None]
                    vals, nv = features_from_arrays(
                        Pn[rows][:, sel],
                        Un[rows][:, sel],
                        Fn[rows][:, sel],
                        jump=cur.J[rows][:, sel],
                        partner_u=pu,
                        partner_f=pf,
                        partner_jump=pj,
                    )
                    for k in FEATURES:
                        feats[k][rows] = vals[k]
                    vals = measurements_from_arrays(
                        Pn[rows][:, sel],
                        Un[rows][:, sel],
                        Fn[rows][:, sel],
                        On[rows][:, sel],
                        H2n[rows][:, sel],
                        H3n[rows][:, sel],
                        {k: v[rows] for k, v in fsf.items()},
                    )
                    for g, cols in techniques.GROUP_FEATURES.items():
                        ok = (nv >= MIN_LEVELS) & has[g][rows]
                        for k in cols:
                            feats[k][rows] = np.where(ok, vals[k], np.nan)
                    nvalid[rows] = nv
                    pspan[rows] = force_span(Pn[rows][:, sel], Un[rows][:, sel], Fn[rows][:, sel])
                    reason[rows[nv < MIN_LEVELS]] = "too_few_valid_levels"
                b = keydf[list(CURVE_KEYS)].copy()
                b["noise"] = s
                b["n_levels"] = np.int64(nl)
                b["replicate"] = np.int64(r)
                for c, v in cur.carry.items():
                    b[c] = v
                b["n_valid"] = nvalid
                b["p_span"] = pspan
                b["exclude_reason"] = reason.astype(str)
                for k in feats:
                    b[k] = feats[k]
                blocks.append(b)
    if not blocks:
        cols = (
            list(KEY_COLUMNS)
            + ["n_valid", "p_span", "exclude_reason"]
            + list(FEATURES + techniques.all_features())
        )
        return pd.DataFrame(
            {c: pd.Series(dtype=float if c.startswith("feat_") or c == "p_span" else object) for c in cols}
        )
    out = pd.concat(blocks, ignore_index=True)
    out["n_levels"] = out["n_levels"].astype(np.int64)
    out["replicate"] = out["replicate"].astype(np.int64)
    out["noise"] = out["noise"].astype(np.float64)
    return out


def usable(features_df: pd.DataFrame) -> pd.DataFrame:
    """Rows with features (``exclude_reason == ''``)."""
    if "exclude_reason" not in features_df:
        return features_df
    return features_df[features_df["exclude_reason"].fillna("") == ""]


def feature_columns(df: pd.DataFrame) -> list[str]:
    """Feature columns of a feature table, in ``FEATURES`` order then others."""
    cols = [c for c in FEATURES if c in df]
    return cols + sorted(c for c in df if c.startswith("feat_") and c not in cols)


def at_condition(pred: pd.DataFrame, cond: Mapping) -> pd.DataFrame:
    """Rows of a feature or prediction table at a measurement condition.

    ``cond``: column -> value (e.g. ``noise``, ``n_levels``, ``design``); a
    value of None or 'all', or a column the table lacks, does not filter;
    ``noise`` matches to 1e-12.
    """
    m = np.ones(len(pred), bool)
    for key, v in cond.items():
        if v is None or (isinstance(v, str) and v == "all") or key not in pred:
            continue
        if key == "noise":
            m &= np.isclose(pred[key].to_numpy(float), float(v), rtol=0, atol=1e-12)
        else:
            m &= (
                (pred[key].astype(type(v)) == v).to_numpy()
                if not isinstance(v, str)
                else (pred[key].astype(str) == v).to_numpy()
            )
    return pred[m]
