"""Independent trials and clustered intervals for the observability verdicts.

A *trial* is one experiment at one measurement condition: ``(method,
model, param_id, design, noise, n_levels, replicate)``. The up and down
sweep of a swept-sine experiment are one trial, not two: the trial is
identified as label X when **both** sweeps are predicted X (every curve of
the trial; ``hb`` has one), otherwise its label is ``AMBIGUOUS`` (counted as
wrong for recall and as no prediction for precision).

Trials of one parameter set, and of parameter sets whose noise-free curves
duplicate each other, are not independent: they are clustered by the
cross-validation group (``cv_group``; ``param_id`` where predictions lack
it). The recall interval (``recall_interval``) is the envelope of

* the cluster-bootstrap percentile interval (``n_boot`` resamples of the
  label's clusters with replacement, fixed seed), and
* the Wilson interval at the pooled recall with n = the number of clusters
  (the bootstrap collapses to a point when every cluster agrees, e.g. 3 of
  3 parameter sets recognised gives [1, 1]; Wilson with n = 3 does not),

and ``recall_n`` is that number of clusters.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..physics.models import families
from ..study.config import defaults as study_defaults
from . import features as fx
from .classify import SEED_PRED_PREFIX, label_order

TRIAL_KEYS = ("method", "model", "param_id", "design", "noise", "n_levels", "replicate")
#: label of a trial whose sweeps are predicted differently
AMBIGUOUS = "(ambiguous)"
N_BOOT = study_defaults()["verdict"]["bootstrap"]
BOOT_SEED = 20051


def seed_columns(pred: pd.DataFrame) -> list[str]:
    """Prediction columns of the seeds: ``pred`` then ``pred_seed1``, ... (numeric order)."""
    extra = [c for c in pred if c.startswith(SEED_PRED_PREFIX) and c[len(SEED_PRED_PREFIX) :].isdigit()]
    return ["pred"] + sorted(extra, key=lambda c: int(c[len(SEED_PRED_PREFIX) :]))


def trials(pred: pd.DataFrame, col: str = "pred") -> pd.DataFrame:
    """One row per trial: trial keys, ``true``, ``pred`` (label of ``col`` or ``AMBIGUOUS``),
    ``cluster``, ``stiffness``, ``damping`` and ``n_sweeps``."""
    keys = [k for k in TRIAL_KEYS if k in pred]
    ccol = fx.GROUP_COLUMN if fx.GROUP_COLUMN in pred else ("param_id" if "param_id" in pred else None)
    d = pred.assign(_p=pred[col].astype(str), _t=pred["true"].astype(str))
    d["_c"] = d[ccol].astype(str) if ccol else np.arange(len(d)).astype(str)
    g = d.groupby(keys, sort=True, observed=True)
    out = g.agg(
        true=("_t", "first"),
        _p=("_p", "first"),
        _np=("_p", "nunique"),
        cluster=("_c", "first"),
        n_sweeps=("_p", "size"),
    ).reset_index()
    out["pred"] = np.where(out["_np"] == 1, out["_p"], AMBIGUOUS)
    for c in ("stiffness", "damping"):
        if c in pred:
            out[c] = g[c].first().astype(str).to_numpy()
    return out.drop(columns=["_p", "_np"])


def cluster_bootstrap(k, n, confidence: float = 0.95, n_boot: int = N_BOOT, seed: int = BOOT_SEED):
    """Percentile interval (lo, hi) of sum(k) / sum(n) resampling clusters with replacement.

    ``k``, ``n``: successes and trials per cluster. NaN for no cluster.
    """
    k = np.asarray(k, float)
    n = np.asarray(n, float)
    m = len(k)
    if m == 0 or n.sum() <= 0:
        return np.nan, np.nan
    rng = np.random.default_rng(seed)
    W = rng.multinomial(m, np.full(m, 1.0 / m), size=int(n_boot)).astype(float)
    r = (W @ k) / (W @ n)
    a = (1 - confidence) / 2
    lo, hi = np.quantile(r, [a, 1 - a])
    return float(lo), float(hi)


def recall_interval(k, n, confidence: float = 0.95, n_boot: int = N_BOOT, seed: int = BOOT_SEED):
    """(lo, hi, n_clusters): envelope of ``cluster_bootstrap`` and Wilson with n = n_clusters."""
    from .observability import wilson

    k = np.asarray(k, float)
    n = np.asarray(n, float)
    m = len(k)
    if m == 0 or n.sum() <= 0:
        return np.nan, np.nan, m
    p = k.sum() / n.sum()
    wlo, whi = wilson(p * m, m, confidence)
    blo, bhi = cluster_bootstrap(k, n, confidence, n_boot, seed)
    return min(wlo, blo), max(whi, bhi), m


def label_stats(
    tr: pd.DataFrame,
    classes: dict | None = None,
    confidence: float = 0.95,
    n_boot: int = N_BOOT,
) -> pd.DataFrame:
    """Per (method, true label) from trials: counts (``n_curves`` classified curves,
    ``n_trials``, ``n_param_sets``, ``recall_n`` clusters), detectability, recall + interval, precision,
    family recalls, confusions.

    ``classes``: {(method, label): class name}; when given, a prediction is
    right when it is in the true label's class (recall and precision of the
    class), and ``recall_stiffness``/``recall_damping``/confusions are not
    computed.
    """
    rows = []
    for method, d in tr.groupby("method", sort=True):
        true = d["true"].to_numpy(str)
        pl = d["pred"].to_numpy(str)
        if classes is not None:
            cmap = {lab: classes.get((method, lab), lab) for lab in set(true) | set(pl)}
            tc = np.array([cmap[x] for x in true])
            pc = np.array([cmap[x] if x != AMBIGUOUS else AMBIGUOUS for x in pl])
        else:
            tc, pc = true, pl
        for m in label_order(np.unique(true)):
            sel = true == m
            cm = tc[sel][0]
            ok = pc[sel] == cm
            dd = d[sel]
            per = (
                pd.DataFrame({"c": dd["cluster"].to_numpy(), "k": ok}).groupby("c")["k"].agg(["sum", "size"])
            )
            lo, hi, nc = recall_interval(per["sum"], per["size"], confidence, n_boot)
            npred = int((pc == cm).sum())
            row = {
                "method": method,
                "model": m,
                "stiffness": dd["stiffness"].iloc[0] if "stiffness" in dd else "",
                "damping": dd["damping"].iloc[0] if "damping" in dd else "",
                "n_curves": int(dd["n_sweeps"].sum()),
                "n_trials": int(sel.sum()),
                "n_param_sets": int(dd["param_id"].nunique()) if "param_id" in dd else int(sel.sum()),
                "recall_n": int(nc),
                "detectability": float(np.mean(pl[sel] != "linear")),
                "recall": float(np.mean(ok)),
                "recall_lo": lo,
                "recall_hi": hi,
                "precision": float(np.mean(tc[pc == cm] == cm)) if npred else np.nan,
            }
            if classes is None:
                fam = [families(x) if x != AMBIGUOUS else ("", "") for x in pl[sel]]
                for i, c in ((0, "stiffness"), (1, "damping")):
                    row[f"recall_{c}"] = (
                        float(np.mean([f[i] == t for f, t in zip(fam, dd[c].astype(str))]))
                        if c in dd
                        else np.nan
                    )
                wrong = pd.Series(pl[sel][~ok])
                if len(wrong):
                    vc = wrong.value_counts()
                    top = vc[vc == vc.max()].index
                    row["confused_with"] = label_order(top)[0]
                    row["confused_share"] = float(vc.max()) / int(sel.sum())
                else:
                    row["confused_with"], row["confused_share"] = "", 0.0
            rows.append(row)
    return pd.DataFrame(rows)
