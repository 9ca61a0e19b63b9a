"""Observability table: measured verdicts from cross-validated predictions.

``build_table`` summarises, per method and true model id, how the
classifier's out-of-fold predictions (``classify.fit_evaluate``) treat its
curves at a reference measurement condition, and sets the measured verdict
next to the paper's Table 2. The rule (documented in docs/analysis.md):

    possible  iff  Wilson lower bound of recall >= recall_lower   (default 0.5)
              and  precision >= precision                        (default 0.5)
              and  detectability >= detectability                (default 0.9,
                                                                  nonlinear models only)

``recall`` is the share of the model's curves predicted as exactly its id,
``detectability`` the share predicted as anything but ``linear`` (for
``linear`` that column is the false-alarm rate and does not enter the
rule), ``precision`` the share of the curves predicted as the id that truly
are it: it keeps a "sink" class that absorbs curves indistinguishable from
it (HB: bilinear vs linear) from looking observable through recall alone.

Curves the classifier never saw are counted too (:func:`exclusion_table`):
a simulation that diverges or is flagged (``status`` != 'ok') is a missing
point of its curve, a curve with too few valid points has a feature row
with a non-empty ``exclude_reason`` and no prediction. The table reports,
per method and model, how many curves were excluded and the simulation flag
that made them so (``n_excluded``, ``excluded_reasons``, ...), and a model
all of whose curves were excluded still gets its row (verdict 'not
possible').
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import pandas as pd

from ..io import write_text
from ..study.config import defaults as study_defaults
from .classify import families, label_order
from .features import CURVE_KEYS, select_levels

DEFAULT_CFG = study_defaults()["verdict"]  # meaning of the keys: the study schema, verdict

_LEVEL_COLS = {
    "model": ("true", "pred"),
    "stiffness": ("stiffness", "pred_stiffness"),
    "damping": ("damping", "pred_damping"),
}


def _cfg(cfg: Mapping | None) -> dict:
    c = dict(DEFAULT_CFG)
    c.update({k: v for k, v in (cfg or {}).items()})
    if not 0 < float(c["confidence"]) < 1:
        raise ValueError("verdict.confidence must be in (0, 1)")
    return c


def _z(confidence: float) -> float:
    from scipy.stats import norm

    return float(norm.ppf(0.5 + confidence / 2))


def wilson(k, n, confidence: float = 0.95):
    """Wilson score interval (lo, hi) of a binomial proportion k/n (NaN if n == 0)."""
    k = np.asarray(k, float)
    n = np.asarray(n, float)
    z = _z(confidence)
    with np.errstate(invalid="ignore", divide="ignore"):
        p = k / n
        den = 1 + z * z / n
        centre = (p + z * z / (2 * n)) / den
        half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
        lo, hi = centre - half, centre + half
    lo = np.where(k <= 0, 0.0, lo)  # exact ends (no rounding at k = 0 or k = n)
    hi = np.where(k >= n, 1.0, hi)
    lo = np.where(n > 0, np.clip(lo, 0, 1), np.nan)
    hi = np.where(n > 0, np.clip(hi, 0, 1), np.nan)
    if lo.ndim == 0:
        return float(lo), float(hi)
    return lo, hi


def reference_condition(predictions_df: pd.DataFrame, cfg_verdict: Mapping | None = None) -> dict:
    """The (noise, n_levels, design) the headline table uses, resolved from the config."""
    c = _cfg(cfg_verdict)
    out = {}
    for key, pick in (("noise", min), ("n_levels", max)):
        v = c[key]
        if key not in predictions_df:
            out[key] = "all"
        elif v is None:
            out[key] = pick(predictions_df[key].unique())
        else:
            out[key] = v
        if hasattr(out[key], "item"):
            out[key] = out[key].item()  # plain Python scalar (logs, JSON, CSV)
    out["design"] = c["design"] if "design" in predictions_df else "all"
    return out


def _filter(pred: pd.DataFrame, cond: Mapping) -> pd.DataFrame:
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


def model_stats(pred: pd.DataFrame, confidence: float = 0.95) -> pd.DataFrame:
    """Per (method, true model): counts, detectability, recall (+ Wilson), precision, confusions."""
    rows = []
    for method, d in pred.groupby("method", sort=True):
        true = d["true"].astype(str).to_numpy()
        predl = d["pred"].astype(str).to_numpy()
        for m in label_order(np.unique(true)):
            sel = true == m
            n = int(sel.sum())
            pm = predl[sel]
            k = int((pm == m).sum())
            lo, hi = wilson(k, n, confidence)
            npred = int((predl == m).sum())
            wrong = pd.Series(pm[pm != m])
            if len(wrong):
                vc = wrong.value_counts()
                top = vc[vc == vc.max()].index
                cw = label_order(top)[0]
                cs = float(vc.max()) / n
            else:
                cw, cs = "", 0.0
            dd = d[sel]
            rows.append(
                {
                    "method": method,
                    "model": m,
                    "stiffness": dd["stiffness"].iloc[0] if "stiffness" in dd else "",
                    "damping": dd["damping"].iloc[0] if "damping" in dd else "",
                    "n_curves": n,
                    "n_param_sets": int(dd["param_id"].nunique()) if "param_id" in dd else n,
                    "detectability": float(np.mean(pm != "linear")),
                    "recall": k / n,
                    "recall_lo": lo,
                    "recall_hi": hi,
                    "precision": (
                        float(np.sum(predl[predl == m] == true[predl == m])) / npred if npred else np.nan
                    ),
                    "recall_stiffness": float(
                        np.mean(
                            dd["pred_stiffness"].astype(str).to_numpy()
                            == dd["stiffness"].astype(str).to_numpy()
                        )
                    )
                    if "pred_stiffness" in dd and "stiffness" in dd
                    else np.nan,
                    "recall_damping": float(
                        np.mean(
                            dd["pred_damping"].astype(str).to_numpy() == dd["damping"].astype(str).to_numpy()
                        )
                    )
                    if "pred_damping" in dd and "damping" in dd
                    else np.nan,
                    "confused_with": cw,
                    "confused_share": cs,
                }
            )
    return pd.DataFrame(rows)


def apply_rule(stats: pd.DataFrame, cfg_verdict: Mapping | None = None) -> pd.Series:
    """Measured verdict per row of ``model_stats``: 'possible' / 'not possible'."""
    c = _cfg(cfg_verdict)
    ok = stats["recall_lo"].to_numpy(float) >= float(c["recall_lower"]) - 1e-12
    prec = stats["precision"].to_numpy(float)
    ok &= np.isfinite(prec) & (prec >= float(c["precision"]) - 1e-12)
    nonlin = stats["model"].astype(str).to_numpy() != "linear"
    det = stats["detectability"].to_numpy(float) >= float(c["detectability"]) - 1e-12
    ok &= ~nonlin | det
    return pd.Series(np.where(ok, "possible", "not possible"), index=stats.index)


def read_paper(paper_csv) -> pd.DataFrame:
    if isinstance(paper_csv, pd.DataFrame):
        p = paper_csv.copy()
    else:
        p = pd.read_csv(paper_csv, dtype=str, keep_default_na=False)
    need = {"model", "paper_verdict"}
    if not need <= set(p):
        raise KeyError(f"paper table {paper_csv} needs columns {sorted(need)}")
    if "note" not in p:
        p["note"] = ""
    return p[["model", "paper_verdict", "note"]].rename(columns={"note": "paper_note"})


# --------------------------------------------------------------------------
# curves excluded from classification
# --------------------------------------------------------------------------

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
        from .features import DEFAULT_DESIGN

        df = df.assign(design=DEFAULT_DESIGN)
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
        from .features import DEFAULT_DESIGN

        ex = ex.assign(design=DEFAULT_DESIGN)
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

    summary(_filter(causes, cond) if cond else causes, "n_excluded", "excluded_reasons")
    summary(causes, "n_excluded_all", "excluded_reasons_all")
    if linearity_df is not None and len(linearity_df):
        pf = point_flags(linearity_df).rename(columns={"flag": "cause"})
        summary(pf, "n_flagged_points", "flagged_points")
    else:
        out["n_flagged_points"] = 0
        out["flagged_points"] = ""
    return out[keys + list(EXCLUSION_COLUMNS)]


def _excluded_only_rows(st: pd.DataFrame, features_df: pd.DataFrame, cond: Mapping) -> pd.DataFrame:
    """Rows for (method, model) pairs with feature rows at ``cond`` but no prediction."""
    sub = _filter(features_df, cond)
    pairs = sub[["method", "model"]].astype(str).drop_duplicates()
    have = set(zip(st["method"].astype(str), st["model"].astype(str))) if len(st) else set()
    rows = []
    for method, model in pairs.itertuples(index=False):
        if (method, model) in have:
            continue
        d = sub[(sub["method"].astype(str) == method) & (sub["model"].astype(str) == model)]
        s, dmp = families(model)
        rows.append(
            {
                "method": method,
                "model": model,
                "stiffness": str(d["stiffness"].iloc[0]) if "stiffness" in d else s,
                "damping": str(d["damping"].iloc[0]) if "damping" in d else dmp,
                "n_curves": 0,
                "n_param_sets": int(d["param_id"].nunique()) if "param_id" in d else 0,
                "detectability": np.nan,
                "recall": np.nan,
                "recall_lo": np.nan,
                "recall_hi": np.nan,
                "precision": np.nan,
                "recall_stiffness": np.nan,
                "recall_damping": np.nan,
                "confused_with": "",
                "confused_share": np.nan,
            }
        )
    return pd.DataFrame(rows)


def _sort_table(st: pd.DataFrame) -> pd.DataFrame:
    """Rows by method, then models in family order (``classify.label_order``)."""
    parts = []
    for _method, d in st.groupby("method", sort=True):
        order = {m: i for i, m in enumerate(label_order(d["model"].astype(str).unique()))}
        parts.append(
            d.assign(_o=d["model"].astype(str).map(order))
            .sort_values("_o", kind="mergesort")
            .drop(columns="_o")
        )
    return pd.concat(parts, ignore_index=True) if parts else st


def build_table(
    predictions_df: pd.DataFrame,
    paper_csv=None,
    cfg_verdict: Mapping | None = None,
    features_df: pd.DataFrame | None = None,
    linearity_df: pd.DataFrame | None = None,
) -> pd.DataFrame:
    """One row per (method, model id) at the reference condition.

    Columns: method, model, stiffness, damping, noise, n_levels, design (the
    reference condition), n_curves (classified curves), n_param_sets,
    n_excluded, excluded_reasons, n_excluded_all, excluded_reasons_all,
    n_flagged_points, flagged_points (curves excluded from classification
    and why, :func:`exclusion_table`; need ``features_df``, the flagged
    points ``linearity_df``; without ``features_df`` they are <NA> / ''),
    detectability, recall, recall_lo, recall_hi (Wilson), precision,
    recall_stiffness, recall_damping, confused_with, confused_share, verdict,
    verdict_by_design ('name: k/n verdict; ...' where there are several designs:
    k of the n curves of the design recognised, and the rule's verdict on them),
    paper_verdict, paper_note, agreement (nullable bool: verdict ==
    paper_verdict where the paper has one).

    ``features_df``: the feature table (``features.build_features``) the
    predictions come from; a (method, model) with feature rows at the
    reference condition but no prediction (every curve excluded) gets a row
    with ``n_curves`` 0, NaN rates and verdict 'not possible'.
    ``linearity_df``: the linearity rows (``study.read_linearity``), to name
    the simulation flag behind each excluded curve (else the
    ``exclude_reason``).
    """
    c = _cfg(cfg_verdict)
    if len(predictions_df) == 0 and features_df is not None and len(features_df):
        cond = reference_condition(features_df, c)
    else:
        cond = reference_condition(predictions_df, c)
    sub = _filter(predictions_df, cond) if len(predictions_df) else predictions_df
    st = model_stats(sub, float(c["confidence"])) if len(sub) else pd.DataFrame()
    if features_df is not None:
        extra = _excluded_only_rows(st, features_df, cond)
        if len(extra):
            st = _sort_table(pd.concat([st, extra], ignore_index=True) if len(st) else extra)
    if st.empty:
        raise ValueError(f"no predictions at the reference condition {cond}")
    st["verdict"] = apply_rule(st, c)
    # per-design verdicts (e.g. Coulomb friction: low vs high forces)
    st["verdict_by_design"] = ""
    if "design" in sub and sub["design"].nunique() > 1 and cond["design"] == "all":
        per = []
        for dname, dd in sub.groupby("design", sort=True):
            s2 = model_stats(dd, float(c["confidence"]))
            k = np.rint(s2["recall"] * s2["n_curves"]).astype(int)
            s2["v"] = [f"{a}/{b} {v}" for a, b, v in zip(k, s2["n_curves"], apply_rule(s2, c))]
            s2["design"] = dname
            per.append(s2[["method", "model", "design", "v"]])
        per = pd.concat(per)
        txt = per.groupby(["method", "model"]).apply(
            lambda g: "; ".join(f"{a}: {b}" for a, b in zip(g["design"], g["v"])), include_groups=False
        )
        st["verdict_by_design"] = [txt.get((a, b), "") for a, b in zip(st["method"], st["model"])]
    st["noise"] = cond["noise"]
    st["n_levels"] = cond["n_levels"]
    st["design"] = cond["design"]
    if features_df is not None:
        ex = exclusion_table(features_df, linearity_df, cond)
        st = st.merge(ex, on=["method", "model"], how="left")
        for col in EXCLUSION_COLUMNS:
            if col.startswith("n_"):
                st[col] = st[col].fillna(0).astype(np.int64)
            else:
                st[col] = st[col].fillna("").astype(str)
    else:
        for col in EXCLUSION_COLUMNS:
            st[col] = pd.array([pd.NA] * len(st), dtype="Int64") if col.startswith("n_") else ""
    if paper_csv is not None:
        paper = read_paper(paper_csv)
        st = st.merge(paper, on="model", how="left")
    else:
        st["paper_verdict"] = np.nan
        st["paper_note"] = np.nan
    st["paper_verdict"] = st["paper_verdict"].replace("", np.nan)
    agree = pd.array(
        [pd.NA if pd.isna(p) else (v == p) for v, p in zip(st["verdict"], st["paper_verdict"])],
        dtype="boolean",
    )
    st["agreement"] = agree
    cols = [
        "method",
        "model",
        "stiffness",
        "damping",
        "noise",
        "n_levels",
        "design",
        "n_curves",
        "n_param_sets",
        *EXCLUSION_COLUMNS,
        "detectability",
        "recall",
        "recall_lo",
        "recall_hi",
        "precision",
        "recall_stiffness",
        "recall_damping",
        "confused_with",
        "confused_share",
        "verdict",
        "verdict_by_design",
        "paper_verdict",
        "paper_note",
        "agreement",
    ]
    return st[cols].reset_index(drop=True)


def trend_table(
    predictions_df: pd.DataFrame, cfg_verdict: Mapping | None = None, by: str = "noise"
) -> pd.DataFrame:
    """Recall, detectability and verdict per (method, model, value of ``by``).

    ``by`` in {'noise', 'n_levels', 'design'}; the other conditions are held
    at the reference condition (``reference_condition``).
    """
    if by not in ("noise", "n_levels", "design"):
        raise ValueError(f"trend by must be 'noise', 'n_levels' or 'design', got {by!r}")
    c = _cfg(cfg_verdict)
    cond = reference_condition(predictions_df, c)
    cond[by] = "all"
    sub = _filter(predictions_df, cond)
    out = []
    for v, d in sub.groupby(by, sort=True):
        st = model_stats(d, float(c["confidence"]))
        st["verdict"] = apply_rule(st, c)
        st.insert(2, by, v)
        out.append(st)
    if not out:
        return pd.DataFrame()
    t = pd.concat(out, ignore_index=True)
    cols = [
        "method",
        "model",
        by,
        "n_curves",
        "detectability",
        "recall",
        "recall_lo",
        "recall_hi",
        "precision",
        "recall_stiffness",
        "recall_damping",
        "verdict",
    ]
    return t[cols]


def confusion(
    predictions_df: pd.DataFrame, level: str = "model", method: str | None = None, noise: float | None = None
) -> pd.DataFrame:
    """Row-normalised confusion matrix (index: true, columns: predicted).

    ``level``: 'model' (full id), 'stiffness' or 'damping' (family of the
    id). Classes are ordered by family (``classify.label_order``); rows are
    the true classes present (each sums to 1), columns all classes present
    as true or predicted. Optional ``method``/``noise`` filters.
    """
    if level not in _LEVEL_COLS:
        raise ValueError(f"level must be one of {sorted(_LEVEL_COLS)}, got {level!r}")
    d = predictions_df
    if method is not None:
        d = d[d["method"] == method]
    if noise is not None:
        d = d[np.isclose(d["noise"].to_numpy(float), float(noise), rtol=0, atol=1e-12)]
    tc, pc = _LEVEL_COLS[level]
    t = d[tc].astype(str)
    p = d[pc].astype(str)
    rows = label_order(t.unique(), level)
    cols = label_order(set(t.unique()) | set(p.unique()), level)
    ct = pd.crosstab(t, p).reindex(index=rows, columns=cols, fill_value=0)
    cm = ct.div(ct.sum(axis=1), axis=0).astype(float)
    cm.index.name = "true"
    cm.columns.name = "pred"
    return cm


# --------------------------------------------------------------------------
# writers
# --------------------------------------------------------------------------


def _pct(x):
    return "" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.0f} %"


def _excluded_cell(r) -> str:
    """'3 (diverged: 3)' at the reference condition; '' without exclusion data."""
    n = r.get("n_excluded", pd.NA)
    if pd.isna(n):
        return ""
    return f"{int(n)} ({r['excluded_reasons']})" if int(n) else "0"


def _exclusion_section(df: pd.DataFrame) -> list[str]:
    """Markdown lines: per method and model, the curves never classified and the flags."""
    if "n_excluded_all" not in df or df["n_excluded_all"].isna().all():
        return []
    lines = [
        "## Curves excluded from classification",
        "",
        "Feature rows (curve x noise x number of levels x replicate) with too few valid "
        "force levels get no prediction; the cause is the simulation flag of most of "
        "their unusable levels. Flagged points: simulation points (curve x force level) "
        "without a usable result, over all curves of the model.",
        "",
    ]
    d = df[(df["n_excluded_all"].fillna(0) > 0) | (df["n_flagged_points"].fillna(0) > 0)]
    if d.empty:
        return lines + ["None: every curve was classified and every simulation point is usable.", ""]
    header = [
        "method",
        "model",
        "classified at reference",
        "excluded at reference",
        "excluded (all conditions)",
        "flagged points",
    ]
    rows = [
        [
            r["method"],
            r["model"],
            r["n_curves"],
            _excluded_cell(r),
            f"{int(r['n_excluded_all'])} ({r['excluded_reasons_all']})" if r["n_excluded_all"] else "0",
            f"{int(r['n_flagged_points'])} ({r['flagged_points']})" if r["n_flagged_points"] else "0",
        ]
        for _, r in d.iterrows()
    ]
    return lines + [_md_table(header, rows), ""]


def _md_table(header, rows) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c).replace("|", "\\|") for c in r) + " |" for r in rows]
    return "\n".join(out)


def to_markdown(df: pd.DataFrame, trends: Mapping[str, pd.DataFrame] | None = None) -> str:
    """Markdown of an observability table, the paper's verdict beside the measured one."""
    lines = ["# Observability of nonlinearities in linearity plots", ""]
    if len(df):
        r0 = df.iloc[0]
        lines += [
            f"Reference condition: noise = {r0['noise']}, n_levels = {r0['n_levels']}, "
            f"design = {r0['design']}. Verdict rule: see docs/analysis.md.",
            "",
        ]
    for method, d in df.groupby("method", sort=True):
        agree = d["agreement"].dropna()
        lines += [
            f"## method: {method}",
            "",
            f"Agreement with the paper: {int(agree.sum())} of {len(agree)} rows that Table 2 covers.",
            "",
        ]
        header = [
            "model",
            "curves",
            "excluded",
            "detectability",
            "recall [95 % CI]",
            "precision",
            "most confused with",
            "measured",
            "by design",
            "paper",
            "agree",
        ]
        rows = []
        for _, r in d.iterrows():
            ag = "" if pd.isna(r["agreement"]) else ("yes" if r["agreement"] else "**no**")
            det = _pct(r["detectability"]) + (" (false alarm)" if r["model"] == "linear" else "")
            cw = f"{r['confused_with']} ({_pct(r['confused_share'])})" if r["confused_with"] else ""
            paper = "" if pd.isna(r["paper_verdict"]) else r["paper_verdict"]
            rows.append(
                [
                    r["model"],
                    r["n_curves"],
                    _excluded_cell(r),
                    det,
                    (
                        f"{_pct(r['recall'])} [{_pct(r['recall_lo'])}, {_pct(r['recall_hi'])}]"
                        if r["n_curves"]
                        else "(no curve classified)"
                    ),
                    _pct(r["precision"]),
                    cw,
                    r["verdict"],
                    r["verdict_by_design"],
                    paper,
                    ag,
                ]
            )
        lines += [_md_table(header, rows), ""]
    lines += _exclusion_section(df)
    for by, t in (trends or {}).items():
        if t is None or t.empty:
            continue
        lines += [f"## Recall against {by}", ""]
        for method, d in t.groupby("method", sort=True):
            pv = d.pivot_table(index="model", columns=by, values="recall", aggfunc="first")
            pv = pv.reindex(label_order(pv.index))
            header = ["model"] + [f"{by}={v}" for v in pv.columns]
            rows = [[m] + [_pct(x) for x in pv.loc[m]] for m in pv.index]
            lines += [f"### method: {method}", "", _md_table(header, rows), ""]
    return "\n".join(lines)


def write_table(
    df: pd.DataFrame, csv_path, md_path=None, trends: Mapping[str, pd.DataFrame] | None = None
) -> None:
    """Write the table as CSV (all columns) and markdown (paper column beside), atomically."""
    write_text(csv_path, df.to_csv(index=False))
    if md_path is not None:
        write_text(md_path, to_markdown(df, trends))
