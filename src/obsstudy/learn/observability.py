"""Observability table: measured verdicts from cross-validated predictions.

``build_table`` summarises, per method and true model id, how the
classifier's out-of-fold predictions (``classify.fit_evaluate``) treat its
trials at a reference measurement condition, and sets the measured verdict
next to the paper's Table 2. The rule (documented in docs/analysis.md), the
same for every label:

    possible  iff  lower bound of recall >= recall_lower            (default 0.5)
              and  precision >= precision                          (default 0.5)
              and  detect_power >= detectability                   (default 0.9,
                                                                    nonlinear models only)

* Trials, not curves (``trials``): the up and down sweep of one experiment
  are one trial, identified as X when both are predicted X. ``recall`` is
  the share of the model's trials identified as its id, ``precision`` the
  share of the trials identified as the id that truly are it (it keeps a
  "sink" class from looking observable through recall alone).
* Clustered interval (``trials.recall_interval``): clusters are the
  cross-validation groups (parameter sets joined by duplicate noise-free
  curves); ``recall_n`` clusters, cluster bootstrap enveloped by Wilson
  with n = ``recall_n``.
* Calibrated detection (``detection``): ``detect_power`` is the power of a
  model-free nonlinearity test whose threshold gives ``false_alarm`` (5 %)
  false alarms on linear curves at the reference noise. ``detectability``
  (share of trials the classifier does not call ``linear``) is reported
  beside it; without a linearity table (no detection) the rule uses it.
* Seeds (``classify`` ``seeds``): the rule is applied to the out-of-fold
  predictions of every seed; the headline ``verdict`` is the majority
  (``n_seeds_possible`` > ``n_seeds`` / 2; a tie is 'not possible'),
  ``verdict_flips`` says whether the seeds disagree. The rate columns are
  those of the study seed.
* Equivalence classes (``duplicates.equivalence_table``): the same rule
  with predictions merged within the class of labels indistinguishable by
  construction (``recall_class`` ..., ``verdict_class``).

Curves the classifier never saw are counted too (``exclusions.exclusion_table``):
a simulation that diverges or is flagged (``status`` != 'ok') is a missing
point of its curve, a curve with too few valid points has a feature row
with a non-empty ``exclude_reason`` and no prediction. The table reports,
per method and model, how many curves were excluded and the simulation flag
that made them so (``n_excluded``, ``excluded_reasons``, ...), and a model
all of whose curves were excluded still gets its row (verdict 'not
possible'). The writers (CSV, markdown) are in ``report_md``.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd

from ..physics.models import families
from ..study.config import defaults as study_defaults
from . import features as fx
from .classify import label_order
from .exclusions import (
    EXCLUSION_COLUMNS,
    exclusion_table,
    point_flags,  # noqa: F401  (docs/CONTRACTS.md names observability.point_flags)
)
from .report_md import write_table  # noqa: F401  (the study's writer, kept as observability.write_table)
from .trials import label_stats, seed_columns, trials

#: verdict of a label whose usable curves were never held out (classify.train_only_groups)
NOT_MEASURED = "not measured"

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


def apply_rule(stats: pd.DataFrame, cfg_verdict: Mapping | None = None, prefix: str = "") -> pd.Series:
    """Measured verdict per row of ``trials.label_stats``: 'possible' / 'not possible'.

    Detection: ``detect_power`` where the table has that column (calibrated
    test), else the classifier's ``detectability``. ``prefix``: '' for the
    label columns, 'class' for ``recall_class``/``precision_class`` (the
    equivalence class; the detection term then applies to rows whose
    class is not linear's, column ``linear_class``).
    """
    c = _cfg(cfg_verdict)
    sfx = f"_{prefix}" if prefix else ""
    ok = stats[f"recall{sfx}_lo"].to_numpy(float) >= float(c["recall_lower"]) - 1e-12
    prec = stats[f"precision{sfx}"].to_numpy(float)
    ok &= np.isfinite(prec) & (prec >= float(c["precision"]) - 1e-12)
    if prefix and "linear_class" in stats:
        nonlin = ~stats["linear_class"].to_numpy(bool)
    else:
        nonlin = stats["model"].astype(str).to_numpy() != "linear"
    dcol = "detect_power" if "detect_power" in stats else "detectability"
    det = stats[dcol].to_numpy(float) >= float(c["detectability"]) - 1e-12
    ok &= ~nonlin | det
    return pd.Series(np.where(ok, "possible", "not possible"), index=stats.index)


def _stats_over_seeds(sub: pd.DataFrame, c: dict, classes: dict | None, det: pd.DataFrame | None):
    """Label stats of the study seed and the per-seed verdicts (label and, with ``classes``, class).

    Returns (stats of the study seed with ``detect_power`` merged, list of
    verdict Series per seed, list of class verdict Series per seed or None,
    class stats of the study seed or None).
    """
    conf, nb = float(c["confidence"]), int(c["bootstrap"])
    base, vs, vcs, cbase = None, [], [], None
    for col in seed_columns(sub):
        tr = trials(sub, col)
        st = label_stats(tr, None, conf, nb)
        if det is not None:
            st = st.merge(det, on=["method", "model"], how="left")
        vs.append(apply_rule(st, c))
        if classes is not None:
            cs = label_stats(tr, classes, conf, nb)
            cs = cs.rename(
                columns={
                    "recall": "recall_class",
                    "recall_lo": "recall_class_lo",
                    "recall_hi": "recall_class_hi",
                    "precision": "precision_class",
                }
            )
            cs = st[
                ["method", "model", *(["detect_power"] if det is not None else []), "detectability"]
            ].merge(
                cs[
                    [
                        "method",
                        "model",
                        "recall_class",
                        "recall_class_lo",
                        "recall_class_hi",
                        "precision_class",
                    ]
                ],
                on=["method", "model"],
            )
            cs["linear_class"] = [
                classes.get((m, x), x) == classes.get((m, "linear"), "linear")
                for m, x in zip(cs["method"], cs["model"])
            ]
            vcs.append(apply_rule(cs, c, "class"))
            if cbase is None:
                cbase = cs
        if base is None:
            base = st
    return base, vs, (vcs if classes is not None else None), cbase


def _majority(verdicts: list[pd.Series]) -> tuple[np.ndarray, np.ndarray, int]:
    """(majority verdict, number of seeds 'possible', number of seeds); a tie is 'not possible'."""
    k = np.sum([v.to_numpy() == "possible" for v in verdicts], axis=0)
    n = len(verdicts)
    return np.where(k > n / 2, "possible", "not possible"), k.astype(np.int64), n


def paper_rows_of(paper_csv) -> pd.DataFrame:
    """Every row of the paper's table (``paper_table``): ``model``, ``paper_verdict``,
    ``paper_row`` (the paper's wording), ``paper_note``, ``window`` (the force window the
    row speaks of: ``all`` or a force design name, e.g. Coulomb friction's low forces =
    ``onset``, its high forces = ``strong``), in the file's order."""
    if isinstance(paper_csv, pd.DataFrame):
        p = paper_csv.copy()
    else:
        p = pd.read_csv(paper_csv, dtype=str, keep_default_na=False)
    need = {"model", "paper_verdict"}
    if not need <= set(p):
        raise KeyError(f"paper table {paper_csv} needs columns {sorted(need)}")
    for col, default in (("note", ""), ("paper_row", ""), ("window", "all")):
        if col not in p:
            p[col] = default
    p["window"] = p["window"].replace("", "all")
    return p[["model", "paper_verdict", "paper_row", "note", "window"]].rename(columns={"note": "paper_note"})


def read_paper(paper_csv) -> pd.DataFrame:
    """One paper verdict per model for the pooled table: the model's first row."""
    p = paper_rows_of(paper_csv).drop_duplicates("model", keep="first")
    return p[["model", "paper_verdict", "paper_note"]]


#: columns of the paper-rows table (``paper_rows``)
PAPER_ROW_COLUMNS = (
    "paper_row",
    "model",
    "window",
    "method",
    "paper_verdict",
    "paper_note",
    "verdict",
    "recall",
    "recall_lo",
    "recall_hi",
    "recall_n",
    "detect_power",
    "n_seeds_possible",
    "n_seeds",
    "verdict_flips",
    "equivalence_class",
    "indistinguishable_from",
    "verdict_class",
    "agreement",
)
#: columns of the singles-only analysis in the paper-rows table (``paper_rows``)
SINGLES_COLUMNS = ("verdict", "recall", "recall_lo", "recall_hi", "n_seeds_possible")


def paper_rows(
    tables: Mapping[str, pd.DataFrame], paper_csv, singles: Mapping[str, pd.DataFrame] | None = None
) -> pd.DataFrame:
    """Every row of the paper's table compared at the window it speaks of.

    ``tables``: window (``all`` or a design name) -> :func:`build_table` at that design.
    One row per paper row and method (``PAPER_ROW_COLUMNS``); a window the study does not
    have gives verdict ``not measured`` and no agreement. ``singles``: the same tables of
    the singles-only analysis (16 classes, the paper's comparison set): columns
    ``SINGLES_COLUMNS`` + ``_singles`` and ``agreement_singles`` on the single laws' rows.
    """
    out = []
    methods = sorted({m for t in tables.values() for m in t["method"].astype(str)})
    for r in paper_rows_of(paper_csv).itertuples(index=False):
        t = tables.get(r.window)
        for method in methods:
            row = {
                "paper_row": r.paper_row,
                "model": r.model,
                "window": r.window,
                "method": method,
                "paper_verdict": r.paper_verdict,
                "paper_note": r.paper_note,
            }
            hit = t[(t["method"] == method) & (t["model"] == r.model)] if t is not None else t
            if hit is None or hit.empty:
                row["verdict"] = NOT_MEASURED
            else:
                h = hit.iloc[0]
                for c in PAPER_ROW_COLUMNS[6:-1]:
                    row[c] = h.get(c, np.nan)
            v = row["verdict"]
            row["agreement"] = pd.NA if v == NOT_MEASURED or not r.paper_verdict else v == r.paper_verdict
            out.append(row)
    df = pd.DataFrame(out).reindex(columns=list(PAPER_ROW_COLUMNS))
    df["agreement"] = df["agreement"].astype("boolean")
    if singles is not None:
        for c in SINGLES_COLUMNS:
            df[f"{c}_singles"] = pd.Series([pd.NA] * len(df), dtype=object)
        for i, r in df.iterrows():
            t = singles.get(r["window"])
            hit = t[(t["method"] == r["method"]) & (t["model"] == r["model"])] if t is not None else None
            if hit is not None and len(hit):
                for c in SINGLES_COLUMNS:
                    df.at[i, f"{c}_singles"] = hit.iloc[0][c]
        v = df["verdict_singles"]
        ok = v.notna() & (v != NOT_MEASURED) & df["paper_verdict"].astype(str).ne("")
        df["agreement_singles"] = pd.array(
            [bool(a == b) if k else pd.NA for a, b, k in zip(v, df["paper_verdict"], ok)], dtype="boolean"
        )
    return df


def _excluded_only_rows(st: pd.DataFrame, features_df: pd.DataFrame, cond: Mapping) -> pd.DataFrame:
    """Rows for (method, model) pairs with feature rows at ``cond`` but no prediction."""
    sub = fx.at_condition(features_df, cond)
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


#: columns of the equivalence-class and seed verdicts (after ``verdict``)
#: the label's confusion and its verdict over the seeds (columns of ``build_table``)
VERDICT_COLUMNS = (
    "confused_with",
    "confused_share",
    "n_seeds",
    "n_seeds_possible",
    "verdict_flips",
    "verdict",
)
CLASS_COLUMNS = (
    "equivalence_class",
    "indistinguishable_from",
    "recall_class",
    "recall_class_lo",
    "recall_class_hi",
    "precision_class",
    "n_seeds_possible_class",
    "verdict_class",
)


def _detect_at(detection: pd.DataFrame | None, cond: Mapping, design="all") -> pd.DataFrame | None:
    """``detect_power`` per (method, model) at ``cond``'s noise (pooled noises for 'all') and ``design``."""
    if detection is None or detection.empty:
        return None
    d = detection[detection["design"].astype(str) == str(design)]
    d = fx.at_condition(d, {"noise": cond.get("noise"), "n_levels": cond.get("n_levels")})
    t = d.groupby(["method", "model"], sort=True)[["n_trials", "n_detected"]].sum().reset_index()
    with np.errstate(invalid="ignore", divide="ignore"):
        t["detect_power"] = t["n_detected"] / t["n_trials"].where(t["n_trials"] > 0)
    return t.rename(columns={"n_trials": "detect_trials"})[
        ["method", "model", "detect_trials", "detect_power"]
    ]


def build_table(
    predictions_df: pd.DataFrame,
    paper_csv=None,
    cfg_verdict: Mapping | None = None,
    features_df: pd.DataFrame | None = None,
    linearity_df: pd.DataFrame | None = None,
    equivalence: pd.DataFrame | None = None,
    detection: tuple[pd.DataFrame, pd.DataFrame] | None = None,
) -> pd.DataFrame:
    """One row per (method, model id) at the reference condition.

    Columns: method, model, stiffness, damping, noise, n_levels, design (the
    reference condition), n_curves (classified curves), n_param_sets,
    n_excluded, excluded_reasons, n_excluded_all,
    excluded_reasons_all, n_flagged_points, flagged_points (curves excluded
    from classification and why, :func:`exclusion_table`; need
    ``features_df``, the flagged points ``linearity_df``; without
    ``features_df`` they are <NA> / ''), n_trials (classified trials: up
    and down sweep of one experiment count once), recall_n (independent clusters
    behind the recall interval), detectability (classifier),
    detect_power, detect_trials, detect_threshold, detect_false_alarm
    (calibrated test, NaN without ``detection``), recall, recall_lo,
    recall_hi, precision, recall_stiffness, recall_damping, confused_with,
    confused_share, n_seeds, n_seeds_possible, verdict_flips, verdict
    (majority over seeds), ``CLASS_COLUMNS`` (equivalence class; without
    ``equivalence`` every label is its own class), verdict_by_design ('name:
    k/n verdict; ...' where there are several designs: k of the n trials of
    the design identified, and the rule's verdict on them at the study
    seed), paper_verdict, paper_note, agreement (nullable bool: verdict ==
    paper_verdict where the paper has one).

    ``features_df``: the feature table (``features.build_features``) the
    predictions come from; a (method, model) with feature rows at the
    reference condition but no prediction (every curve excluded) gets a row
    with ``n_curves`` 0, NaN rates and verdict 'not possible'.
    ``linearity_df``: the linearity rows (``study.read_linearity``), to name
    the simulation flag behind each excluded curve (else the
    ``exclude_reason``). ``equivalence``: ``duplicates.equivalence_table``.
    ``detection``: ``(power, calibration)`` of ``detection.detection_table``.
    """
    c = _cfg(cfg_verdict)
    if len(predictions_df) == 0 and features_df is not None and len(features_df):
        cond = reference_condition(features_df, c)
    else:
        cond = reference_condition(predictions_df, c)
    sub = fx.at_condition(predictions_df, cond) if len(predictions_df) else predictions_df
    power, calib = detection if detection is not None else (None, None)
    det = _detect_at(power, cond, cond["design"])
    classes = None
    if equivalence is not None and len(equivalence):
        classes = {(r.method, r.label): r.equivalence_class for r in equivalence.itertuples(index=False)}
    elif len(sub):
        classes = {}
    if len(sub):
        st, vs, vcs, cs = _stats_over_seeds(sub, c, classes, det)
        st["verdict"], st["n_seeds_possible"], n_seeds = _majority(vs)
        st["n_seeds"] = n_seeds
        st["verdict_flips"] = (st["n_seeds_possible"] > 0) & (st["n_seeds_possible"] < n_seeds)
        for col in ("recall_class", "recall_class_lo", "recall_class_hi", "precision_class"):
            st[col] = cs[col].to_numpy()
        st["verdict_class"], st["n_seeds_possible_class"], _ = _majority(vcs)
    else:
        st = pd.DataFrame()
    if features_df is not None:
        extra = _excluded_only_rows(st, features_df, cond)
        if len(extra):
            st = _sort_table(pd.concat([st, extra], ignore_index=True) if len(st) else extra)
    if st.empty:
        raise ValueError(f"no predictions at the reference condition {cond}")
    if det is None:
        st["detect_power"], st["detect_trials"] = np.nan, pd.array([pd.NA] * len(st), dtype="Int64")
    else:
        st = st.drop(columns=[x for x in ("detect_power", "detect_trials") if x in st]).merge(
            det, on=["method", "model"], how="left"
        )
        st["detect_trials"] = st["detect_trials"].astype("Int64")
    st["detect_threshold"], st["detect_false_alarm"] = np.nan, np.nan
    if calib is not None and len(calib) and power is not None:
        cal = fx.at_condition(calib, {"noise": cond["noise"], "n_levels": cond["n_levels"]})
        fa = det[det["model"] == "linear"].set_index("method")["detect_power"] if det is not None else {}
        if cond["noise"] != "all":
            thr = cal.set_index("method")["threshold"]
            st["detect_threshold"] = st["method"].map(thr).astype(float)
        st["detect_false_alarm"] = st["method"].map(fa).astype(float)
    # rows without predictions: usable curves that were never held out (a label
    # with one distinct curve, classify.train_only_groups): not measured;
    # every curve excluded: not possible; no seeds either way
    if features_df is not None:
        tested = set(zip(sub["method"].astype(str), sub["true"].astype(str))) if len(sub) else set()
        usable = fx.at_condition(fx.usable(features_df), cond)
        untested = set(zip(usable["method"].astype(str), usable["model"].astype(str))) - tested
        key = list(zip(st["method"].astype(str), st["model"].astype(str)))
        nm = np.array([k in untested for k in key], dtype=bool)
        for col in ("verdict", "verdict_class"):
            if col not in st:
                st[col] = np.nan
            st[col] = st[col].astype(object)
            st.loc[nm, col] = NOT_MEASURED
    for col, v in (("verdict", "not possible"), ("verdict_class", "not possible")):
        st[col] = st[col].fillna(v) if col in st else v
    for col in ("n_seeds", "n_seeds_possible", "n_seeds_possible_class"):
        st[col] = (st[col] if col in st else pd.Series(0, index=st.index)).fillna(0).astype(np.int64)
    st["verdict_flips"] = (st["verdict_flips"] if "verdict_flips" in st else False).fillna(False).astype(bool)
    for col in ("n_trials", "recall_n"):
        st[col] = (st[col] if col in st else pd.Series(0, index=st.index)).fillna(0).astype(np.int64)
    # equivalence class names and "indistinguishable by construction from"
    st["equivalence_class"] = st["model"].astype(str)
    st["indistinguishable_from"] = ""
    if equivalence is not None and len(equivalence):
        eq = equivalence.set_index(["method", "label"])
        key = list(zip(st["method"].astype(str), st["model"].astype(str)))
        st["equivalence_class"] = [eq["equivalence_class"].get(k, k[1]) for k in key]
        st["indistinguishable_from"] = [str(eq["indistinguishable_from"].get(k, "") or "") for k in key]
    # per-design verdicts (e.g. Coulomb friction: low vs high forces), study seed
    st["verdict_by_design"] = ""
    if "design" in sub and sub["design"].nunique() > 1 and cond["design"] == "all":
        per = []
        for dname, dd in sub.groupby("design", sort=True):
            s2 = label_stats(trials(dd, "pred"), None, float(c["confidence"]), int(c["bootstrap"]))
            d2 = _detect_at(power, cond, dname)
            if d2 is not None:
                s2 = s2.merge(d2, on=["method", "model"], how="left")
            k = np.rint(s2["recall"] * s2["n_trials"]).astype(int)
            s2["v"] = [f"{a}/{b} {v}" for a, b, v in zip(k, s2["n_trials"], apply_rule(s2, c))]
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
        [
            pd.NA if pd.isna(p) or v == NOT_MEASURED else (v == p)
            for v, p in zip(st["verdict"], st["paper_verdict"])
        ],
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
        "n_trials",
        "recall_n",
        "detectability",
        "detect_power",
        "detect_trials",
        "detect_threshold",
        "detect_false_alarm",
        "recall",
        "recall_lo",
        "recall_hi",
        "precision",
        "recall_stiffness",
        "recall_damping",
        *VERDICT_COLUMNS,
        *CLASS_COLUMNS,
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
    at the reference condition (``reference_condition``). Trials and
    intervals as in ``build_table``, the study seed only; the rule's
    detection term is the classifier's ``detectability`` (the calibrated
    test is computed at the reference condition only).
    """
    if by not in ("noise", "n_levels", "design"):
        raise ValueError(f"trend by must be 'noise', 'n_levels' or 'design', got {by!r}")
    c = _cfg(cfg_verdict)
    cond = reference_condition(predictions_df, c)
    cond[by] = "all"
    sub = fx.at_condition(predictions_df, cond)
    out = []
    for v, d in sub.groupby(by, sort=True):
        st = label_stats(trials(d, "pred"), None, float(c["confidence"]), int(c["bootstrap"]))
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
