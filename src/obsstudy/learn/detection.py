"""Calibrated detection of a nonlinearity: a test with a stated false-alarm rate.

The statistic is model-free and uses only the normalised plots of a trial:
per sweep, the spread (standard deviation over the selected force levels)
of ``ln(u/p)`` (the normalised amplitude-vs-force plot's departure from a
straight line through the origin) and of ``ln f_res`` (the normalised
frequency plot's departure from a constant), each divided by its median on
the linear calibration curves; the sweep statistic is the larger of the
two, the trial statistic (``hb``: one curve; ``time``: up and down sweep of
one experiment) the largest over its sweeps.

Calibration: per method and noise level, the threshold is the empirical
``1 - false_alarm`` quantile (``method='higher'``) of the statistic on
linear-system trials with the study's measurement model
(``features.apply_noise``); the linear curves get ``ceil(calibration_trials
/ n_linear_experiments)`` noise replicates drawn from their own stream
(seed key ``'calibration'``), so the quantile rests on at least
``calibration_trials`` trials. A trial is *detected* when its statistic is
strictly above the threshold.

With an independent test set (rows ``split`` = ``test``) the threshold
comes from the grid's linear curves and the power is measured on the test
set's curves only.

Power: every experiment of every model gets ``replicates`` noise draws from
the features' stream (replicate r < ``features.replicates`` is the feature
table's own draw); ``detect_power`` is the share of detected trials, per
(method, model) pooled over the force designs and per design. For
``linear`` it is the false-alarm rate on draws the calibration did not see.
At noise 0 every replicate is the same curve: the threshold is then the
largest numerical spread of the linear curves.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import pandas as pd

from ..study.config import defaults as study_defaults
from . import features as fx

#: false_alarm, calibration_trials, detection_replicates: the study schema's verdict defaults
DETECTION_KEYS = ("false_alarm", "calibration_trials", "detection_replicates")
DEFAULT_CFG = dict((k, study_defaults()["verdict"][k]) for k in DETECTION_KEYS)
#: floor of the calibration medians (noise 0: spreads are rounding-level)
_SCALE_FLOOR = 1e-15
_EXP_KEYS = ["model", "param_id", "design", "method"]


def sweep_spreads(P, U, F) -> np.ndarray:
    """Spreads (n_curves, 2): std over valid levels of ln(u/p) and of ln f (NaN: < MIN_LEVELS)."""
    P, U, F = (np.asarray(a, float) for a in (P, U, F))
    valid = fx._valid_levels(P, U, F)
    with np.errstate(invalid="ignore", divide="ignore"):
        a = np.where(valid, np.log(U / P), np.nan)
        b = np.where(valid, np.log(F), np.nan)
    ok = valid.sum(axis=1) >= fx.MIN_LEVELS
    out = np.full((len(P), 2), np.nan)
    if ok.any():
        out[ok, 0] = np.nanstd(a[ok], axis=1)
        out[ok, 1] = np.nanstd(b[ok], axis=1)
    return out


def trial_statistic(spreads: np.ndarray, scale: np.ndarray, exp_index: np.ndarray) -> np.ndarray:
    """Statistic per experiment: max over its sweeps of max(spread / scale); NaN if none valid.

    ``spreads`` (n_curves, 2), ``scale`` (2,), ``exp_index`` (n_curves,) in 0..n_exp-1.
    """
    t = np.max(spreads / scale[None, :], axis=1)
    n = int(exp_index.max()) + 1 if len(exp_index) else 0
    out = np.full(n, -np.inf)
    np.maximum.at(out, exp_index, np.where(np.isfinite(t), t, -np.inf))
    return np.where(np.isfinite(out), out, np.nan)


def calibrate(stat: np.ndarray, false_alarm: float) -> float:
    """Threshold: the empirical 1 - false_alarm quantile ('higher') of linear trials' statistics."""
    s = stat[np.isfinite(stat)]
    if not len(s):
        return np.nan
    return float(np.quantile(s, 1 - false_alarm, method="higher"))


def _cfg(cfg: Mapping | None) -> dict:
    c = dict(DEFAULT_CFG)
    c.update({k: v for k, v in (cfg or {}).items() if k in DEFAULT_CFG and v is not None})
    if not 0 < float(c["false_alarm"]) < 1:
        raise ValueError("verdict.false_alarm must be in (0, 1)")
    return c


def _spreads_at(cur, rows, sel_by_L, P, U, F):
    """Spreads of curve ``rows`` with noisy arrays P, U, F (len(rows), L_max) at the selected levels."""
    out = np.full((len(rows), 2), np.nan)
    L = cur.L[rows]
    for Lv, sel in sel_by_L.items():
        m = np.flatnonzero(L == Lv)
        if len(m):
            out[m] = sweep_spreads(P[m][:, sel], U[m][:, sel], F[m][:, sel])
    return out


def detection_table(
    linearity_df: pd.DataFrame,
    cfg_features: Mapping | None,
    seed: int,
    n_levels: int,
    cfg_verdict: Mapping | None = None,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Calibrated detection at ``n_levels`` levels, for every noise level of ``cfg_features``.

    Returns ``(power, calibration)``. ``power``: one row per (method, model,
    design, noise) with ``design`` = 'all' (pooled) or a design name;
    columns ``n_trials``, ``n_detected``, ``detect_power``. ``calibration``:
    per (method, noise) ``threshold``, ``n_calibration`` (linear trials
    behind it), ``calibration_false_alarm`` (share above it, <= the target),
    ``scale_gain``, ``scale_freq`` (the medians the spreads are divided by).
    """
    cf = fx._cfg(cfg_features)
    cv = _cfg(cfg_verdict)
    alpha = float(cv["false_alarm"])
    R = int(cv["detection_replicates"])
    cur = fx._Curves(linearity_df)
    keys = cur.keys
    use = np.flatnonzero(cur.L >= n_levels)
    sel_by_L = {int(L): fx.select_levels(int(L), n_levels) for L in np.unique(cur.L[use])}
    exp_id = keys.groupby(_EXP_KEYS, sort=True).ngroup().to_numpy()
    power_rows, cal_rows = [], []
    split = cur.carry.get(fx.SPLIT_COLUMN)
    split = np.asarray(split, dtype=object).astype(str) if split is not None else np.full(len(keys), "train")
    for method in sorted(keys["method"].unique()):
        rows = use[keys["method"].to_numpy()[use] == method]
        lin = rows[(keys["model"].to_numpy()[rows] == "linear") & (split[rows] != "test")]
        if (split[rows] == "test").any():
            rows = rows[split[rows] == "test"]  # power on the test set, threshold from the grid
        if not len(lin):
            continue
        _, lin_e = np.unique(exp_id[lin], return_inverse=True)
        n_lin_exp = int(lin_e.max()) + 1
        R_cal = max(1, math.ceil(int(cv["calibration_trials"]) / n_lin_exp))
        _, all_e = np.unique(exp_id[rows], return_inverse=True)
        n_exp = int(all_e.max()) + 1
        ek = keys.iloc[rows].assign(_e=all_e).drop_duplicates("_e").sort_values("_e")
        # the same draws for every noise level (common random numbers, as the features)
        noisy = any(s > 0 for s in cf["noise"])
        zc_all = cur.noise(seed, R_cal, rows=lin, salt=("calibration",)) if noisy else None
        zp_all = cur.noise(seed, R, rows=rows) if noisy else None
        for s in cf["noise"]:
            Rc, Rp = (R_cal, R) if s > 0 else (1, 1)
            zc, zp = (zc_all, zp_all) if s > 0 else (None, None)
            sp_cal = []
            for r in range(Rc):
                P, U, F = cur.P[lin], cur.U[lin], cur.F[lin]
                if s > 0:
                    P, U, F = fx.apply_noise(P, U, F, zc[:, r], s, cf["freq_noise_ratio"])
                sp_cal.append(_spreads_at(cur, lin, sel_by_L, P, U, F))
            allsp = np.concatenate(sp_cal)
            scale = np.maximum(np.nanmedian(allsp, axis=0), _SCALE_FLOOR)
            stat_cal = np.concatenate([trial_statistic(sp, scale, lin_e) for sp in sp_cal])
            thr = calibrate(stat_cal, alpha)
            cal_rows.append(
                {
                    "method": method,
                    "noise": float(s),
                    "n_levels": int(n_levels),
                    "threshold": thr,
                    "n_calibration": int(np.isfinite(stat_cal).sum()),
                    "calibration_false_alarm": float(np.mean(stat_cal[np.isfinite(stat_cal)] > thr)),
                    "scale_gain": float(scale[0]),
                    "scale_freq": float(scale[1]),
                }
            )
            det = np.zeros((Rp, n_exp), bool)
            valid = np.zeros((Rp, n_exp), bool)
            for r in range(Rp):
                P, U, F = cur.P[rows], cur.U[rows], cur.F[rows]
                if s > 0:
                    P, U, F = fx.apply_noise(P, U, F, zp[:, r], s, cf["freq_noise_ratio"])
                st = trial_statistic(_spreads_at(cur, rows, sel_by_L, P, U, F), scale, all_e)
                valid[r] = np.isfinite(st)
                det[r] = valid[r] & (st > thr)
            base = ek[["method", "model", "design"]].reset_index(drop=True)
            per = base.assign(n_trials=valid.sum(axis=0), n_detected=det.sum(axis=0))
            for design_col, g in (
                ("all", per.groupby(["method", "model"], sort=True)),
                (None, per.groupby(["method", "model", "design"], sort=True)),
            ):
                t = g[["n_trials", "n_detected"]].sum().reset_index()
                if design_col is not None:
                    t["design"] = design_col
                t["noise"] = float(s)
                t["n_levels"] = int(n_levels)
                power_rows.append(t)
    if not power_rows:
        return (
            pd.DataFrame(
                columns=[
                    "method",
                    "model",
                    "design",
                    "noise",
                    "n_levels",
                    "n_trials",
                    "n_detected",
                    "detect_power",
                ]
            ),
            pd.DataFrame(cal_rows),
        )
    power = pd.concat(power_rows, ignore_index=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        power["detect_power"] = power["n_detected"] / power["n_trials"].where(power["n_trials"] > 0)
    cols = ["method", "model", "design", "noise", "n_levels", "n_trials", "n_detected", "detect_power"]
    return power[cols], pd.DataFrame(cal_rows)
