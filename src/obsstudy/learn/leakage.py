"""Leakage check of the force design: could the design itself tell the labels apart?

A verdict must come from the plots' physics, not from where the study put
the force windows. Under the blind design (``forces.rule: blind``,
:mod:`obsstudy.study.windows`) every label gets the same window draws;
this module measures, on the study's own experiments, that nothing about the
design carries the label:

* **same distribution per label**: for each window variable, a
  Kruskal-Wallis test of "all labels have the same distribution" over the
  experiments of every label (``variable`` rows);
* **label from the design alone**: a classifier that sees only the design
  metadata of an experiment (design name, drawn departure and span, number
  of levels; a decision tree, which can use any threshold or interaction
  of them) predicts its model label under grouped cross-validation
  (groups: parameter sets); its accuracy is compared with a label
  permutation null (``classifier`` rows). A design that leaks does better
  than the null.

The *drawn* variables (``window_departure_target``, ``window_span_target``)
must pass both tests: that is the design's promise. The variables *as
placed* (``window_departure``, ``window_span``) are reported too: physics may
change them for some labels by one generic rule (a fold clips a softening
spring's window; a linear or bilinear plot has departure 0), and the table
says how much.

``results/leakage.csv`` columns: ``test`` (``variable`` or ``classifier``),
``variable`` (the window variable, or the feature set of the classifier:
``drawn`` or ``placed``), ``n_experiments``, ``n_labels``, ``statistic``
(Kruskal-Wallis H [-], or the grouped-CV accuracy [-]), ``p_value`` (the
test's, or the permutation p-value), ``chance`` (largest label share, the
accuracy of always guessing the commonest label; empty for variable rows),
``null_q99`` (99th percentile of the permutation accuracies), ``alpha``,
``passed`` (p_value >= alpha), ``gated`` (a drawn variable: the check the
design must pass).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd

#: window variables of the linearity rows, drawn and as placed
DRAWN = ("window_departure_target", "window_span_target")
PLACED = ("window_departure", "window_span")

#: significance level of the leakage tests
ALPHA = 0.01

#: label permutations of the classifier null (the smallest p-value is 1 / (N + 1) < ALPHA)
N_PERMUTATIONS = 199

COLUMNS = (
    "test",
    "variable",
    "n_experiments",
    "n_labels",
    "statistic",
    "p_value",
    "chance",
    "null_q99",
    "alpha",
    "passed",
    "gated",
)


def experiments(linearity_df: pd.DataFrame) -> pd.DataFrame:
    """One row per (model, param_id, design) with its window variables (first level's row).

    Empty if the rows carry no window variables (``forces.rule: reference``)."""
    need = {"model", "param_id", "design", *DRAWN, *PLACED}
    if not need <= set(linearity_df.columns):
        return pd.DataFrame(columns=sorted(need))
    df = linearity_df[list(need) + (["level"] if "level" in linearity_df else [])]
    exp = df.drop_duplicates(["model", "param_id", "design"]).drop(columns="level", errors="ignore")
    exp = exp[np.isfinite(exp["window_departure_target"].astype(float))]
    n_levels = linearity_df.groupby(["model", "param_id", "design"], observed=True)["level"].nunique()
    exp = exp.join(n_levels.rename("n_levels"), on=["model", "param_id", "design"])
    return exp.sort_values(["model", "param_id", "design"], kind="mergesort").reset_index(drop=True)


def _kruskal(exp: pd.DataFrame, var: str) -> tuple[float, float]:
    from scipy.stats import kruskal

    groups = [g[var].to_numpy(float) for _, g in exp.groupby("model", sort=True, observed=True)]
    groups = [g[np.isfinite(g)] for g in groups]
    groups = [g for g in groups if g.size]
    if len(groups) < 2 or np.ptp(np.concatenate(groups)) == 0:
        return 0.0, 1.0
    h, p = kruskal(*groups)
    return float(h), float(p)


def _design_matrix(exp: pd.DataFrame, cols) -> np.ndarray:
    design = pd.get_dummies(exp["design"].astype(str)).to_numpy(float)
    num = exp[list(cols)].to_numpy(float)
    return np.column_stack([design, np.nan_to_num(num, nan=-1.0), exp["n_levels"].to_numpy(float)])


def _grouped_accuracy(X, y, groups, seed: int) -> float:
    from sklearn.model_selection import GroupKFold
    from sklearn.tree import DecisionTreeClassifier

    n_groups = len(set(groups))
    folds = min(5, n_groups)
    if folds < 2:
        return float("nan")
    correct = 0
    for tr, te in GroupKFold(n_splits=folds).split(X, y, groups):
        clf = DecisionTreeClassifier(min_samples_leaf=2, random_state=seed)
        clf.fit(X[tr], y[tr])
        correct += int((clf.predict(X[te]) == y[te]).sum())
    return correct / len(y)


def leakage_table(linearity_df: pd.DataFrame, seed: int = 0, method: str | None = "hb") -> pd.DataFrame:
    """The leakage checks (see module doc) on the experiments of one method's rows.

    ``method``: the rows used (``hb``: one row set per experiment; the
    designs are the same for both methods). Empty table if the rows carry no
    window variables."""
    df = linearity_df
    if method is not None and "method" in df:
        df = df[df["method"].astype(str) == method]
    exp = experiments(df)
    if exp.empty:
        return pd.DataFrame(columns=list(COLUMNS))
    n_exp, n_lab = len(exp), exp["model"].nunique()
    rows = []
    for var in (*DRAWN, *PLACED):
        h, p = _kruskal(exp, var)
        rows.append(
            dict(
                test="variable",
                variable=var,
                statistic=h,
                p_value=p,
                chance=np.nan,
                null_q99=np.nan,
                gated=var in DRAWN,
            )
        )
    y = exp["model"].astype(str).to_numpy()
    groups = (exp["model"].astype(str) + "/" + exp["param_id"].astype(str)).to_numpy()
    chance = float(pd.Series(y).value_counts(normalize=True).iloc[0])
    rng = np.random.default_rng(seed)
    for name, cols in (("drawn", DRAWN), ("placed", DRAWN + PLACED)):
        X = _design_matrix(exp, cols)
        acc = _grouped_accuracy(X, y, groups, seed)
        # permute labels between parameter sets (a whole set keeps one label)
        uniq, inv = np.unique(groups, return_inverse=True)
        lab_of = pd.Series(y).groupby(inv).first().to_numpy()
        null = np.array(
            [_grouped_accuracy(X, rng.permutation(lab_of)[inv], groups, seed) for _ in range(N_PERMUTATIONS)]
        )
        p = (1 + int((null >= acc).sum())) / (1 + null.size)
        rows.append(
            dict(
                test="classifier",
                variable=name,
                statistic=acc,
                p_value=p,
                chance=chance,
                null_q99=float(np.quantile(null, 0.99)),
                gated=name == "drawn",
            )
        )
    out = pd.DataFrame(rows)
    out.insert(2, "n_experiments", n_exp)
    out.insert(3, "n_labels", n_lab)
    out["alpha"] = ALPHA
    out["passed"] = out["p_value"] >= ALPHA
    return out[list(COLUMNS)]


def passed(table: pd.DataFrame) -> bool | None:
    """True if every gated check passed (None: no check, e.g. rule reference)."""
    g = table[table["gated"].astype(bool)] if len(table) else table
    return None if g.empty else bool(g["passed"].astype(bool).all())


# --------------------------------------------------------------------------
# missing levels: can the classifier read which levels a curve lost?
# --------------------------------------------------------------------------
#: columns of ``results/missing_levels.csv`` (``missing_levels_table``)
MISSING_COLUMNS = (
    "method",
    "sources",
    "n_patterns",
    "n_curves",
    "share_before",
    "share_after",
    "n_into",
    "n_out",
    "accuracy_before",
    "accuracy_after",
    "p_value",
    "alpha",
    "passed",
)


def _lost_levels(df: pd.DataFrame) -> pd.Series:
    """Per experiment (model, param_id, design): {sweep: ((level, status), ...)} of its
    rows whose status is not ``ok`` (an empty dict for a complete experiment)."""
    bad = df[df["status"].astype(str) != "ok"]
    keys = ["model", "param_id", "design"]
    lost = {
        k: {
            sw: tuple(zip(s["level"].astype(int), s["status"].astype(str)))
            for sw, s in g.groupby("sweep", sort=True)
        }
        for k, g in bad.groupby(keys, sort=True, observed=True)
    }
    exps = df[keys].drop_duplicates()
    return pd.Series(
        [lost.get(tuple(r), {}) for r in exps.itertuples(index=False)], index=pd.MultiIndex.from_frame(exps)
    )


def missing_levels_table(
    linearity_df: pd.DataFrame, bundle, cfg_features: Mapping | None = None, seed: int = 0
) -> pd.DataFrame:
    """The missing-level check of a trained classifier (``classify.ClassifierBundle``).

    A level a simulation leaves out of the plot (a status other than ``ok``:
    ``band_edge``, ``no_motion``, ...) is physics, but *which* levels a curve
    lost is also a pattern the classifier might read instead of the plot. Per
    method of the bundle: the **sources** are the labels with an experiment
    that lost a level while keeping at least ``features.MIN_LEVELS`` on some
    sweep; their patterns (the lost levels of each sweep, with their status)
    are imposed, one pattern per experiment drawn with ``seed``, on every
    complete experiment of the other labels on the test split (all rows
    without one). Both versions are classified noise-free at all levels
    (``cfg_features`` otherwise, e.g. the frequency noise ratio, as the
    study's). A classifier that reads the pattern moves curves *into* the
    source labels: ``n_into`` curves are predicted as a source after and not
    before, ``n_out`` the reverse; ``p_value`` is the one-sided exact
    McNemar (sign) test of n_into against n_out, ``passed`` = p >= ``ALPHA``.
    ``accuracy_*``: share of the curves predicted as their own label (the
    lost levels take part of the plot away; that may cost accuracy without
    leaking). One row per method; no source: n_patterns 0 and passed True
    (nothing to read)."""
    from scipy.stats import binomtest

    from . import features as fx
    from .classify import noise_free_predictions

    rows = []
    rng = np.random.default_rng(seed)
    for method in sorted(bundle.methods):
        df = linearity_df[linearity_df["method"].astype(str) == method]
        if df.empty:
            continue
        n_lev = int(df["level"].max()) + 1
        lost = _lost_levels(df)
        # experiments that lost levels and still give a curve (>= MIN_LEVELS) on some sweep
        sources = {
            k: p for k, p in lost.items() if p and any(n_lev - len(v) >= fx.MIN_LEVELS for v in p.values())
        }
        keep = list(sources.values())
        src_models = sorted({k[0] for k in sources})
        row = dict(method=method, sources=";".join(src_models), n_patterns=len(keep))
        split = df[fx.SPLIT_COLUMN].astype(str) if fx.SPLIT_COLUMN in df else pd.Series("", index=df.index)
        target = df[~df["model"].isin(src_models)]
        if (split == "test").any():
            target = target[split.loc[target.index] == "test"]
        complete = {k for k, p in lost.items() if not p}
        target = target[[k in complete for k in zip(target["model"], target["param_id"], target["design"])]]
        if not keep or target.empty:
            rows.append(dict(row, n_curves=0, n_into=0, n_out=0, p_value=1.0))
            continue
        imposed = target.copy()
        exps = imposed.groupby(["model", "param_id", "design"], sort=True, observed=True).ngroup().to_numpy()
        draw = rng.integers(0, len(keep), exps.max() + 1)
        status = imposed["status"].astype(str).to_numpy().copy()
        lev = imposed["level"].to_numpy(int)
        sweeps = imposed["sweep"].astype(str).to_numpy()
        for i in range(len(imposed)):
            for lv, st in keep[draw[exps[i]]].get(sweeps[i], ()):
                if lv == lev[i]:
                    status[i] = st
        imposed["status"] = status
        imposed.loc[status != "ok", ["u_amp", "f_res"]] = np.nan
        pred = {
            name: noise_free_predictions(bundle, d, cfg_features, n_lev)
            for name, d in (("before", target), ("after", imposed))
        }
        both = pred["before"].add_suffix("_before").join(pred["after"].add_suffix("_after"), how="inner")
        src = set(src_models)
        b_in = both["pred_before"].isin(src).to_numpy()
        a_in = both["pred_after"].isin(src).to_numpy()
        n_into, n_out = int((a_in & ~b_in).sum()), int((b_in & ~a_in).sum())
        p_val = (
            binomtest(n_into, n_into + n_out, 0.5, alternative="greater").pvalue if n_into + n_out else 1.0
        )
        rows.append(
            dict(
                row,
                n_curves=len(both),
                share_before=float(b_in.mean()) if len(both) else np.nan,
                share_after=float(a_in.mean()) if len(both) else np.nan,
                n_into=n_into,
                n_out=n_out,
                accuracy_before=float((both["pred_before"] == both["true_before"]).mean()),
                accuracy_after=float((both["pred_after"] == both["true_after"]).mean()),
                p_value=float(p_val),
            )
        )
    out = pd.DataFrame(rows, columns=[c for c in MISSING_COLUMNS if c not in ("alpha", "passed")])
    out["alpha"] = ALPHA
    out["passed"] = out["p_value"].astype(float) >= ALPHA
    return out[list(MISSING_COLUMNS)]
