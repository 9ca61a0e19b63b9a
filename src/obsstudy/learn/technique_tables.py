"""One observability table per technique, their summary and the equivalence classes they split.

Every technique (``techniques.TECHNIQUES``) gets the observability table of
the plots (``observability.build_table``: same test set, reference condition,
clustered intervals, seeds and verdict rule) with one difference applied to
every technique alike, the plot included: the detection term of the rule is
the classifier's *detectability* (share of a label's test trials not called
``linear``), because the calibrated detection test (``learn.detection``) reads
the plots only. The plot column of these tables can therefore differ from
``results/observability.csv``; both are reported.

The verdicts are per exact label. ``split_table`` says, for every equivalence
class of the plots (``duplicates.equivalence_table``: labels whose plots are
the same), which technique tells its members apart (every member 'possible').
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd

from . import features as fx
from . import observability, techniques
from .classify import evaluation_rows

#: columns of the per-technique rows of ``summary_table``
SUMMARY_COLUMNS = (
    "technique",
    "method",
    "model",
    "stiffness",
    "damping",
    "plot_class",
    "n_trials",
    "recall_n",
    "recall",
    "recall_lo",
    "recall_hi",
    "precision",
    "detectability",
    *observability.VERDICT_COLUMNS,
)
#: verdict of a (method, model) whose method does not record the technique
NOT_AVAILABLE = "not available"


def technique_table(
    predictions_df: pd.DataFrame,
    technique: str,
    cfg_verdict: Mapping | None,
    features_df: pd.DataFrame | None = None,
) -> pd.DataFrame:
    """The observability table of one technique (``observability.build_table`` columns).

    ``predictions_df``: the technique's predictions (``classify.fit_evaluate``
    with ``technique``); ``features_df``: the feature table, restricted here to
    the technique's methods (for the counts of excluded curves).
    """
    pred = evaluation_rows(predictions_df)
    feats = None
    if features_df is not None:
        meths = techniques.methods_of(technique, sorted(features_df["method"].astype(str).unique()))
        feats = features_df[features_df["method"].astype(str).isin(meths)]
        if technique != "plot":
            # a curve without the technique's measurement is an excluded curve
            own = np.ones(len(feats), bool)
            mcol = feats["method"].astype(str).to_numpy()
            for m in meths:
                rows = mcol == m
                cols = techniques.feature_columns(technique, m, fx.FEATURES)
                own[rows] = np.isfinite(feats.loc[rows, cols].to_numpy(np.float64)).all(axis=1)
            reason = feats["exclude_reason"].astype(str)
            feats = feats.assign(exclude_reason=reason.where(~((reason == "") & ~own), "no_measurement"))
    t = observability.build_table(pred, None, cfg_verdict, features_df=feats)
    return t.drop(columns=["paper_verdict", "paper_note", "agreement"])


def summary_table(tables: Mapping[str, pd.DataFrame], equivalence: pd.DataFrame | None) -> pd.DataFrame:
    """Long table: one row per (technique, method, model) of ``SUMMARY_COLUMNS``.

    ``tables``: technique -> ``technique_table``. Methods that do not record a
    technique get a row with verdict ``NOT_AVAILABLE``. ``plot_class``: the
    label's equivalence class of the plots (itself without ``equivalence``).
    """
    rows = [t.assign(technique=k) for k, t in tables.items()]
    st = pd.concat(rows, ignore_index=True)
    labels = st[["method", "model", "stiffness", "damping"]].drop_duplicates(["method", "model"])
    full = pd.concat([labels.assign(technique=k) for k in tables], ignore_index=True)
    st = full.merge(
        st.drop(columns=["stiffness", "damping"]), on=["technique", "method", "model"], how="left"
    )
    st["verdict"] = st["verdict"].fillna(NOT_AVAILABLE)
    cls = {}
    if equivalence is not None and len(equivalence):
        cls = {(r.method, r.label): r.equivalence_class for r in equivalence.itertuples(index=False)}
    st["plot_class"] = [cls.get((m, x), x) for m, x in zip(st["method"], st["model"])]
    order = {k: i for i, k in enumerate(techniques.TECHNIQUES)}
    st = st.sort_values(
        ["method", "model", "technique"], key=lambda s: s.map(order) if s.name == "technique" else s
    )
    for c in ("n_trials", "recall_n", "n_seeds", "n_seeds_possible"):
        st[c] = st[c].astype("Int64")
    st["verdict_flips"] = st["verdict_flips"].astype("boolean")
    return st[list(SUMMARY_COLUMNS)].reset_index(drop=True)


def first_technique(summary: pd.DataFrame) -> pd.DataFrame:
    """Wide table: per (method, model) the verdict of each technique and
    ``first_technique``, the first of ``TECHNIQUES`` with verdict 'possible' ('' if none)."""
    w = summary.pivot_table(
        index=["method", "model"], columns="technique", values="verdict", aggfunc="first"
    ).reset_index()
    ts = [t for t in techniques.TECHNIQUES if t in w]
    w["first_technique"] = [next((t for t in ts if r[t] == "possible"), "") for _, r in w[ts].iterrows()]
    w.columns.name = None
    return w[["method", "model", *ts, "first_technique"]]


def split_table(summary: pd.DataFrame) -> pd.DataFrame:
    """Per (method, equivalence class of the plots with several labels, technique):
    ``members`` ('a|b'), ``n_possible`` (members 'possible') and ``split`` (every
    member 'possible': the technique tells them apart)."""
    out = []
    s = summary[summary["verdict"] != NOT_AVAILABLE]
    for (method, cls, tech), g in s.groupby(["method", "plot_class", "technique"], sort=True):
        if g["model"].nunique() < 2:
            continue
        k = int((g["verdict"] == "possible").sum())
        out.append(
            {
                "method": method,
                "plot_class": cls,
                "technique": tech,
                "members": "|".join(sorted(g["model"].astype(str))),
                "n_possible": k,
                "split": k == g["model"].nunique(),
            }
        )
    cols = ["method", "plot_class", "technique", "members", "n_possible", "split"]
    return pd.DataFrame(out, columns=cols)


# --------------------------------------------------------------------------
# markdown (results/techniques.md)
# --------------------------------------------------------------------------

#: heading of the list of models a measurement beyond the plot makes observable
BECOME_HEADING = "Models a measurement beyond the plot makes observable"
#: heading of the list of the plots' equivalence classes and the techniques that split them
SPLIT_HEADING = "Equivalence classes of the plots split by a technique"


def _pct(x) -> str:
    return "" if pd.isna(x) else f"{100 * float(x):.0f}"


def _cell(r) -> str:
    if r["verdict"] == NOT_AVAILABLE:
        return "n/a"
    txt = f"{_pct(r['recall'])} % [{_pct(r['recall_lo'])}, {_pct(r['recall_hi'])}]"
    if r["verdict"] == "possible":
        txt = f"**possible** {txt}"
    if bool(r["verdict_flips"]) if pd.notna(r["verdict_flips"]) else False:
        txt += " (flips)"
    return txt


def markdown(summary: pd.DataFrame, split: pd.DataFrame, condition: str = "") -> str:
    """``results/techniques.md``: per method the label recall [95 % clustered interval]
    and verdict of each technique, the models a technique beyond the plot makes
    observable, and the equivalence classes of the plots each technique splits."""
    ts = [t for t in techniques.TECHNIQUES if t in set(summary["technique"])]
    first = first_technique(summary)
    out = [
        "# Observability by technique",
        "",
        "Recall of the exact label on the independent test set [95 % interval, trials clustered by "
        "parameter set], **possible** where the verdict rule holds (the rule of the observability "
        "table, with the classifier's detectability as its detection term for every technique; "
        "`learn.technique_tables`)." + (f" Condition: {condition}." if condition else ""),
        "",
        f"## {BECOME_HEADING}",
        "",
    ]
    lines = []
    for r in first.itertuples(index=False):
        if r.first_technique in ("", "plot"):
            continue
        s = summary[(summary["method"] == r.method) & (summary["model"] == r.model)]
        ok = s[(s["verdict"] == "possible") & (s["technique"] != "plot")]
        by = "; ".join(
            f"{t}: {_pct(a)} % [{_pct(b)}, {_pct(c)}]{' (flips)' if pd.notna(f) and bool(f) else ''}"
            for t, a, b, c, f in zip(
                ok["technique"],
                ok["recall"],
                ok["recall_lo"],
                ok["recall_hi"],
                ok["verdict_flips"],
                strict=True,
            )
        )
        plot = _pct(s.loc[s["technique"] == "plot", "recall"].iloc[0])
        lines.append(f"- {r.method}: `{r.model}` (plot {plot} %): {by}")
    out += lines or ["- none"]
    out += ["", "Possible per technique (models):", ""]
    out += ["| method | " + " | ".join(ts) + " |", "|---|" + "---|" * len(ts)]
    for method, g in summary.groupby("method", sort=True):
        cnt = []
        for t in ts:
            gt = g[g["technique"] == t]
            avail = gt["verdict"] != NOT_AVAILABLE
            cnt.append(
                f"{int((gt['verdict'] == 'possible').sum())} of {int(avail.sum())}" if avail.any() else "n/a"
            )
        out.append(f"| {method} | " + " | ".join(cnt) + " |")
    out += ["", f"## {SPLIT_HEADING}", ""]
    if len(split):
        for (method, _), g in split.groupby(["method", "plot_class"], sort=True):
            sp = [t for t in ts if bool(g.loc[g["technique"] == t, "split"].any())]
            names = g["members"].iloc[0].split("|")
            members = " ~ ".join(f"`{m}`" for m in names)
            k = ", ".join(f"{t} {int(n)}" for t, n in zip(g["technique"], g["n_possible"], strict=True))
            out.append(
                f"- {method}: {members}: "
                + (f"split by {', '.join(sp)}" if sp else "split by none")
                + f" (members possible of {len(names)}: {k})"
            )
    else:
        out.append("- none (no label shares its plots with another)")
    for method, g in summary.groupby("method", sort=True):
        out += ["", f"## method: {method}", "", "| model | " + " | ".join(ts) + " | first |"]
        out.append("|---|" + "---|" * (len(ts) + 1))
        for model, gm in g.groupby("model", sort=False):
            cells = {r["technique"]: _cell(r) for _, r in gm.iterrows()}
            ft = first.loc[(first["method"] == method) & (first["model"] == model), "first_technique"]
            out.append(
                f"| `{model}` | "
                + " | ".join(cells.get(t, "") for t in ts)
                + f" | {ft.iloc[0] if len(ft) else ''} |"
            )
    return "\n".join(out) + "\n"
