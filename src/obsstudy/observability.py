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
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path
from typing import Mapping

import numpy as np
import pandas as pd

from .classify import label_order

DEFAULT_CFG = {
    "recall_lower": 0.5,     # Wilson lower bound of recall must reach this
    "precision": 0.5,        # share of predictions of the id that are right
    "detectability": 0.9,    # share of a nonlinear model's curves not called linear
    "confidence": 0.95,      # of the Wilson interval
    "noise": None,           # reference noise: None = lowest present, 'all' = pooled, or a value
    "n_levels": None,        # reference n_levels: None = largest present, 'all', or a value
    "design": "all",         # reference design: 'all' = pooled, or a design name
}

_LEVEL_COLS = {"model": ("true", "pred"), "stiffness": ("stiffness", "pred_stiffness"),
               "damping": ("damping", "pred_damping")}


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
    lo = np.where(k <= 0, 0.0, lo)      # exact ends (no rounding at k = 0 or k = n)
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
            out[key] = out[key].item()      # plain Python scalar (logs, JSON, CSV)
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
            m &= (pred[key].astype(type(v)) == v).to_numpy() if not isinstance(v, str) \
                else (pred[key].astype(str) == v).to_numpy()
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
            rows.append({
                "method": method, "model": m,
                "stiffness": dd["stiffness"].iloc[0] if "stiffness" in dd else "",
                "damping": dd["damping"].iloc[0] if "damping" in dd else "",
                "n_curves": n,
                "n_param_sets": int(dd["param_id"].nunique()) if "param_id" in dd else n,
                "detectability": float(np.mean(pm != "linear")),
                "recall": k / n, "recall_lo": lo, "recall_hi": hi,
                "precision": (float(np.sum(predl[predl == m] == true[predl == m])) / npred
                              if npred else np.nan),
                "recall_stiffness": float(np.mean(dd["pred_stiffness"].astype(str).to_numpy()
                                                  == dd["stiffness"].astype(str).to_numpy()))
                if "pred_stiffness" in dd and "stiffness" in dd else np.nan,
                "recall_damping": float(np.mean(dd["pred_damping"].astype(str).to_numpy()
                                                == dd["damping"].astype(str).to_numpy()))
                if "pred_damping" in dd and "damping" in dd else np.nan,
                "confused_with": cw, "confused_share": cs,
            })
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


def build_table(predictions_df: pd.DataFrame, paper_csv=None,
                cfg_verdict: Mapping | None = None) -> pd.DataFrame:
    """One row per (method, model id) at the reference condition.

    Columns: method, model, stiffness, damping, noise, n_levels, design (the
    reference condition), n_curves, n_param_sets, detectability, recall,
    recall_lo, recall_hi (Wilson), precision, recall_stiffness,
    recall_damping, confused_with, confused_share, verdict,
    verdict_by_design ('name: k/n verdict; ...' where there are several designs:
    k of the n curves of the design recognised, and the rule's verdict on them),
    paper_verdict, paper_note, agreement (nullable bool: verdict ==
    paper_verdict where the paper has one).
    """
    c = _cfg(cfg_verdict)
    cond = reference_condition(predictions_df, c)
    sub = _filter(predictions_df, cond)
    st = model_stats(sub, float(c["confidence"]))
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
            lambda g: "; ".join(f"{a}: {b}" for a, b in zip(g["design"], g["v"])),
            include_groups=False)
        st["verdict_by_design"] = [txt.get((a, b), "") for a, b in zip(st["method"], st["model"])]
    st["noise"] = cond["noise"]
    st["n_levels"] = cond["n_levels"]
    st["design"] = cond["design"]
    if paper_csv is not None:
        paper = read_paper(paper_csv)
        st = st.merge(paper, on="model", how="left")
    else:
        st["paper_verdict"] = np.nan
        st["paper_note"] = np.nan
    st["paper_verdict"] = st["paper_verdict"].replace("", np.nan)
    agree = pd.array([pd.NA if pd.isna(p) else (v == p)
                      for v, p in zip(st["verdict"], st["paper_verdict"])], dtype="boolean")
    st["agreement"] = agree
    cols = ["method", "model", "stiffness", "damping", "noise", "n_levels", "design",
            "n_curves", "n_param_sets", "detectability", "recall", "recall_lo", "recall_hi",
            "precision", "recall_stiffness", "recall_damping", "confused_with",
            "confused_share", "verdict", "verdict_by_design", "paper_verdict", "paper_note",
            "agreement"]
    return st[cols].reset_index(drop=True)


def trend_table(predictions_df: pd.DataFrame, cfg_verdict: Mapping | None = None,
                by: str = "noise") -> pd.DataFrame:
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
    cols = ["method", "model", by, "n_curves", "detectability", "recall", "recall_lo",
            "recall_hi", "precision", "recall_stiffness", "recall_damping", "verdict"]
    return t[cols]


def confusion(predictions_df: pd.DataFrame, level: str = "model",
              method: str | None = None, noise: float | None = None) -> pd.DataFrame:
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

def _atomic_text(path, text: str):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _pct(x):
    return "" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.0f} %"


def _md_table(header, rows) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c).replace("|", "\\|") for c in r) + " |" for r in rows]
    return "\n".join(out)


def to_markdown(df: pd.DataFrame, trends: Mapping[str, pd.DataFrame] | None = None) -> str:
    """Markdown of an observability table, the paper's verdict beside the measured one."""
    lines = ["# Observability of nonlinearities in linearity plots", ""]
    if len(df):
        r0 = df.iloc[0]
        lines += [f"Reference condition: noise = {r0['noise']}, n_levels = {r0['n_levels']}, "
                  f"design = {r0['design']}. Verdict rule: see docs/analysis.md.", ""]
    for method, d in df.groupby("method", sort=True):
        agree = d["agreement"].dropna()
        lines += [f"## method: {method}", "",
                  f"Agreement with the paper: {int(agree.sum())} of {len(agree)} rows "
                  "that Table 2 covers.", ""]
        header = ["model", "curves", "detectability", "recall [95 % CI]", "precision",
                  "most confused with", "measured", "by design", "paper", "agree"]
        rows = []
        for _, r in d.iterrows():
            ag = "" if pd.isna(r["agreement"]) else ("yes" if r["agreement"] else "**no**")
            det = _pct(r["detectability"]) + (" (false alarm)" if r["model"] == "linear" else "")
            cw = f"{r['confused_with']} ({_pct(r['confused_share'])})" if r["confused_with"] else ""
            paper = "" if pd.isna(r["paper_verdict"]) else r["paper_verdict"]
            rows.append([r["model"], r["n_curves"], det,
                         f"{_pct(r['recall'])} [{_pct(r['recall_lo'])}, {_pct(r['recall_hi'])}]",
                         _pct(r["precision"]), cw, r["verdict"], r["verdict_by_design"],
                         paper, ag])
        lines += [_md_table(header, rows), ""]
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


def write_table(df: pd.DataFrame, csv_path, md_path=None,
                trends: Mapping[str, pd.DataFrame] | None = None) -> None:
    """Write the table as CSV (all columns) and markdown (paper column beside), atomically."""
    _atomic_text(csv_path, df.to_csv(index=False))
    if md_path is not None:
        _atomic_text(md_path, to_markdown(df, trends))
