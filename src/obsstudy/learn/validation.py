"""How a label's recall depends on what it is validated on (``results/validation.csv``).

Three validations of the same classifier candidate, at the reference
condition (``observability.reference_condition``), each from the rows of
``predictions.parquet`` with its ``split`` (``classify.PRED_SPLITS``):

* ``test``: the independent, off-grid test set (its own parameter and window
  draws, never used for training or selection): the headline;
* ``cv``: grouped cross-validation on the grid (duplicate curves in one
  group), the interpolation between neighbouring grid points;
* ``strength<j>``: leave-one-strength-out, the grid points of strength rank
  ``j`` (``grid.strength_rank``: 0 the weakest) predicted by a fit on the
  other ranks; ranks 0 and the highest are extrapolation.

Recall is that of the trials (both sweeps of an experiment agree,
``trials.trials``) at the study seed; with equivalence classes, a prediction
in the true label's class counts as right (as the table's class columns).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd

from . import features as fx
from .classify import label_order
from .trials import label_stats, trials


def _recalls(pred: pd.DataFrame, classes: dict | None, name: str, conf: float, n_boot: int) -> pd.DataFrame:
    st = label_stats(trials(pred, "pred"), classes, conf, n_boot)
    return st[["method", "model", "recall", "recall_lo", "recall_hi", "recall_n"]].rename(
        columns={c: f"{c}_{name}" for c in ("recall", "recall_lo", "recall_hi", "recall_n")}
    )


def validation_table(
    predictions_df: pd.DataFrame,
    cond: Mapping,
    classes: dict | None = None,
    confidence: float = 0.95,
    n_boot: int = 1000,
) -> pd.DataFrame:
    """Per (method, model): recall, interval and clusters of each validation present.

    Columns ``method``, ``model``, then per validation ``v`` in (test, cv,
    strength0, strength1, ...) ``recall_v``, ``recall_lo_v``, ``recall_hi_v``,
    ``recall_n_v``; ``recall_cv_at<j>``: the grouped-CV recall of the grid
    points of strength rank j (recall against strength: for a combination its
    damping element's, x 0.1, 0.3, 1 of the default in the default study);
    ``recall_extrapolation``: the lowest recall over the extreme strength
    ranks (NaN without leave-one-strength-out rows).
    """
    if "split" not in predictions_df:
        predictions_df = predictions_df.assign(split="train", held_strength=-1)
    sub = fx.at_condition(predictions_df, dict(cond))
    sp = sub["split"].astype(str)
    parts = []
    if (sp == "test").any():
        parts.append(_recalls(sub[sp == "test"], classes, "test", confidence, n_boot))
    if (sp == "train").any():
        cv = sub[sp == "train"]
        parts.append(_recalls(cv, classes, "cv", confidence, n_boot))
        if "grid_strength" in cv:  # the grid's recall against strength (a combination: its damping's)
            for j in sorted(int(x) for x in pd.unique(cv["grid_strength"]) if x >= 0):
                r = _recalls(cv[cv["grid_strength"] == j], classes, f"cv_at{j}", confidence, n_boot)
                parts.append(r[["method", "model", f"recall_cv_at{j}"]])
    so = sub[sp == "strength_out"]
    ranks = sorted(int(j) for j in pd.unique(so["held_strength"])) if len(so) else []
    for j in ranks:
        parts.append(_recalls(so[so["held_strength"] == j], classes, f"strength{j}", confidence, n_boot))
    if not parts:
        return pd.DataFrame(columns=["method", "model"])
    out = parts[0]
    for p in parts[1:]:
        out = out.merge(p, on=["method", "model"], how="outer")
    ext = [f"recall_strength{j}" for j in ranks if j in (ranks[0], ranks[-1])] if len(ranks) > 1 else []
    out["recall_extrapolation"] = out[ext].min(axis=1, skipna=False) if ext else np.nan
    order = {m: i for i, m in enumerate(label_order(out["model"].unique()))}
    out = out.sort_values(["method", "model"], key=lambda s: s.map(order) if s.name == "model" else s)
    return out.reset_index(drop=True)


def ranked_first(
    predictions_df: pd.DataFrame, table: pd.DataFrame, cond: Mapping, classes: dict | None = None
) -> pd.DataFrame:
    """Per method: how often the test set's curves of the labels the table calls identifiable
    (``verdict`` possible) get their own label (or one of its class) as the top prediction.

    One row per method: ``n_identifiable`` (labels), ``n_curves`` (their test curves at the
    reference condition), ``first`` (share ranked first: exact label), ``first_class``
    (a label of its equivalence class first).
    """
    if "split" not in predictions_df:
        return pd.DataFrame(columns=["method", "n_identifiable", "n_curves", "first", "first_class"])
    sub = fx.at_condition(predictions_df[predictions_df["split"].astype(str) == "test"], dict(cond))
    rows = []
    for method, t in table.groupby("method", sort=True):
        ok_labels = set(t.loc[t["verdict"] == "possible", "model"])
        d = sub[(sub["method"] == method) & sub["true"].isin(ok_labels)]
        cl = classes or {}
        same = [cl.get((method, a), a) == cl.get((method, b), b) for a, b in zip(d["true"], d["pred"])]
        rows.append(
            {
                "method": method,
                "n_identifiable": len(ok_labels),
                "n_curves": len(d),
                "first": float(np.mean(d["true"] == d["pred"])) if len(d) else np.nan,
                "first_class": float(np.mean(same)) if len(d) else np.nan,
            }
        )
    return pd.DataFrame(rows)
