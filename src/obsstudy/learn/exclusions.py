"""Curves the classifier never saw, and why (the observability table's exclusion columns).

A simulation that diverges or is flagged (``status`` != 'ok') is a missing
point of its curve (:func:`point_flags`); a curve with too few valid points
has a feature row with a non-empty ``exclude_reason`` and no prediction
(:func:`exclusion_causes` names the simulation flag behind it). Per method
and model, :func:`exclusion_table` counts the excluded curves and flagged
points (``EXCLUSION_COLUMNS``).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd

from . import features as fx
from .features import CURVE_KEYS, select_levels

#: simulation flags (linearity ``status``), most severe first: the order that
#: breaks ties when several flags made a curve's points unusable
FLAG_ORDER = ("diverged", "non_finite", "no_hb_solution", "band_edge", "no_motion", "falling_branch")
#: cause of a point with a row of status 'ok' but a non-finite or non-positive value
BAD_VALUE_FLAG = "non_finite"
#: cause of a level of a curve that has no row at all
MISSING_FLAG = "missing"
#: columns added to the observability table (see :func:`exclusion_table`)
EXCLUSION_COLUMNS = (
    "n_excluded",
    "excluded_reasons",
    "n_excluded_all",
    "excluded_reasons_all",
    "n_flagged_points",
    "flagged_points",
)


def _flag_rank(flag: str) -> int:
    return FLAG_ORDER.index(flag) if flag in FLAG_ORDER else len(FLAG_ORDER)


def _count_text(values) -> str:
    """'a: 3; b: 2' (most frequent first, ties in ``FLAG_ORDER`` then name order)."""
    vc = pd.Series(list(values), dtype=object).value_counts()
    items = sorted(vc.items(), key=lambda kv: (-int(kv[1]), _flag_rank(kv[0]), kv[0]))
    return "; ".join(f"{k}: {int(n)}" for k, n in items)


def _str_keys(df: pd.DataFrame, keys) -> pd.DataFrame:
    df = df.copy()
    for k in keys:
        df[k] = df[k].astype(str)
    return df


def point_flags(linearity_df: pd.DataFrame) -> pd.DataFrame:
    """The unusable points of every curve: one row per (curve, level) without a usable row.

    A point (curve ``features.CURVE_KEYS`` x ``level``) is usable when one of
    its rows has ``status == 'ok'`` and finite, positive ``p_amp``, ``u_amp``
    and ``f_res`` (what ``features.curve_points`` keeps). An unusable point's
    ``flag`` is the most severe status among its rows (``FLAG_ORDER``;
    ``'non_finite'`` for an 'ok' row with a non-finite or non-positive
    value); a level below the curve's highest one with no row at all is
    ``'missing'``. Returns columns ``CURVE_KEYS``, ``level`` (int), ``flag``
    and ``L`` (levels of the curve); key columns as str.
    """
    need = {
        "model",
        "stiffness",
        "damping",
        "param_id",
        "method",
        "sweep",
        "level",
        "status",
        "p_amp",
        "u_amp",
        "f_res",
    }
    missing = sorted(need - set(linearity_df))
    if missing:
        raise KeyError(f"linearity table lacks columns {missing}")
    df = linearity_df
    if "design" not in df:
        df = df.assign(design=fx.DEFAULT_DESIGN)
    keys = list(CURVE_KEYS)
    d = _str_keys(df[keys + ["level", "status", "p_amp", "u_amp", "f_res"]], keys)
    d["level"] = d["level"].astype(np.int64)
    status = d["status"].astype(str).to_numpy(dtype=object)
    good_val = np.ones(len(d), bool)
    for c in ("p_amp", "u_amp", "f_res"):
        v = pd.to_numeric(d[c], errors="coerce").to_numpy(float)
        good_val &= np.isfinite(v) & (v > 0)
    usable = (status == "ok") & good_val
    flag = np.where(status == "ok", BAD_VALUE_FLAG, status)
    d["_usable"] = usable
    d["_rank"] = [_flag_rank(f) for f in flag]
    d["flag"] = flag
    L = d.groupby(keys, sort=False)["level"].transform("max") + 1
    d["L"] = L.astype(np.int64)
    # per point: usable if any row is; else the most severe flag
    d = d.sort_values(
        keys + ["level", "_usable", "_rank"],
        ascending=[True] * (len(keys) + 1) + [False, True],
        kind="mergesort",
    )
    first = d.drop_duplicates(keys + ["level"], keep="first")
    bad = first[~first["_usable"]][keys + ["level", "flag", "L"]]
    # levels without any row
    have = first.groupby(keys, sort=False).agg(L=("L", "first"), n=("level", "nunique"))
    gaps = have[have["n"] < have["L"]]
    extra = []
    if len(gaps):
        present = set(map(tuple, first[keys + ["level"]].to_numpy(dtype=object)))
        for key, row in gaps.iterrows():
            for lv in range(int(row["L"])):
                if tuple(key) + (lv,) not in present:
                    extra.append(dict(zip(keys, key), level=lv, flag=MISSING_FLAG, L=int(row["L"])))
    out = (
        pd.concat([bad, pd.DataFrame(extra, columns=keys + ["level", "flag", "L"])], ignore_index=True)
        if extra
        else bad.reset_index(drop=True)
    )
    out["level"] = out["level"].astype(np.int64)
    out["L"] = out["L"].astype(np.int64)
    return out


def exclusion_causes(features_df: pd.DataFrame, linearity_df: pd.DataFrame | None = None) -> pd.DataFrame:
    """The excluded feature rows (``exclude_reason`` != '') with the ``cause`` of each.

    ``cause``: for ``exclude_reason == 'too_few_valid_levels'`` the most
    frequent flag (:func:`point_flags`) among the curve's unusable selected
    levels (``features.select_levels(L, n_levels)``; ties: ``FLAG_ORDER``),
    e.g. 'diverged'; otherwise, or without ``linearity_df``, the
    ``exclude_reason`` itself (e.g. 'n_levels_gt_levels').
    """
    if "exclude_reason" not in features_df:
        raise KeyError("features table lacks column 'exclude_reason'")
    reason = features_df["exclude_reason"].fillna("").astype(str)
    ex = features_df[reason != ""].copy()
    ex["exclude_reason"] = reason[reason != ""]
    ex["cause"] = ex["exclude_reason"].to_numpy(dtype=object)
    if linearity_df is None or ex.empty:
        return ex
    keys = list(CURVE_KEYS)
    if "design" not in ex:
        ex = ex.assign(design=fx.DEFAULT_DESIGN)
    flags = point_flags(linearity_df)
    if flags.empty:
        return ex
    ex["_row"] = np.arange(len(ex))
    few = _str_keys(ex[ex["exclude_reason"] == "too_few_valid_levels"][keys + ["n_levels", "_row"]], keys)
    Ls = flags.drop_duplicates(keys)[keys + ["L"]]
    few = few.merge(Ls, on=keys, how="inner")
    if few.empty:
        return ex.drop(columns="_row")
    # selected levels of each (L, n_levels), exploded
    sel = {
        (L, n): select_levels(int(L), int(n)) if 0 < int(n) <= int(L) else np.zeros(0, np.int64)
        for L, n in set(zip(few["L"], few["n_levels"]))
    }
    few["level"] = [sel[(L, n)].tolist() for L, n in zip(few["L"], few["n_levels"])]
    pts = few.explode("level").dropna(subset=["level"])
    pts["level"] = pts["level"].astype(np.int64)
    pts = pts.merge(flags[keys + ["level", "flag"]], on=keys + ["level"], how="inner")
    if pts.empty:
        return ex.drop(columns="_row")
    pts["_rank"] = [_flag_rank(f) for f in pts["flag"]]
    cnt = pts.groupby(["_row", "flag"], sort=False).agg(n=("level", "size"), r=("_rank", "first"))
    cnt = cnt.reset_index().sort_values(
        ["_row", "n", "r", "flag"], ascending=[True, False, True, True], kind="mergesort"
    )
    top = cnt.drop_duplicates("_row").set_index("_row")["flag"]
    cause = ex["cause"].to_numpy(dtype=object)
    cause[top.index.to_numpy(np.int64)] = top.to_numpy(dtype=object)
    ex["cause"] = cause
    return ex.drop(columns="_row")


def exclusion_table(
    features_df: pd.DataFrame, linearity_df: pd.DataFrame | None = None, cond: Mapping | None = None
) -> pd.DataFrame:
    """Curves excluded from classification, per (method, model).

    Columns (``EXCLUSION_COLUMNS``):

    * ``n_excluded``, ``excluded_reasons``: excluded feature rows (curves x
      replicates) at the condition ``cond`` (the observability table's
      reference condition; None: all) and their causes
      (:func:`exclusion_causes`) as 'diverged: 3; band_edge: 2' (counts sum
      to ``n_excluded``);
    * ``n_excluded_all``, ``excluded_reasons_all``: the same over every
      noise level, number of levels, design and replicate (all the rows the
      classifier never saw);
    * ``n_flagged_points``, ``flagged_points``: unusable simulation points
      (curve x force level, :func:`point_flags`) of the model and method over
      all its curves and levels, by flag (also points of curves that kept
      enough levels to be classified); 0 and '' without ``linearity_df``.

    Rows: every (method, model) of ``features_df`` (and of ``linearity_df``).
    """
    keys = ["method", "model"]
    allrows = features_df[keys].astype(str).drop_duplicates()
    if linearity_df is not None and len(linearity_df):
        allrows = pd.concat([allrows, linearity_df[keys].astype(str).drop_duplicates()])
    out = allrows.drop_duplicates().reset_index(drop=True)
    causes = exclusion_causes(features_df, linearity_df)
    causes = causes.assign(method=causes["method"].astype(str), model=causes["model"].astype(str))

    def summary(ex: pd.DataFrame, n_col: str, txt_col: str) -> None:
        g = ex.groupby(keys, sort=False)["cause"]
        n = g.size()
        txt = g.agg(_count_text)
        idx = pd.MultiIndex.from_frame(out[keys])
        out[n_col] = n.reindex(idx).fillna(0).astype(np.int64).to_numpy()
        out[txt_col] = txt.reindex(idx).fillna("").astype(str).to_numpy()

    summary(fx.at_condition(causes, cond) if cond else causes, "n_excluded", "excluded_reasons")
    summary(causes, "n_excluded_all", "excluded_reasons_all")
    if linearity_df is not None and len(linearity_df):
        pf = point_flags(linearity_df).rename(columns={"flag": "cause"})
        summary(pf, "n_flagged_points", "flagged_points")
    else:
        out["n_flagged_points"] = 0
        out["flagged_points"] = ""
    return out[keys + list(EXCLUSION_COLUMNS)]
