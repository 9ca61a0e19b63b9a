"""Do the trained classifiers' predictions depend on which response round-off picked?

The convergence gate's round-off check (``study.convergence.roundoff_check``)
reruns every swept-sine row with a jump with its force times 1 + e; a row is
*two-valued* where that moves it to another of coexisting responses. The
study keeps the response each sweep reached. This check measures what the
other one would have done to the measurement: per model, every experiment
of the test split (``model``, ``param_id``, ``design``) with a two-valued row
is rebuilt once per e, each level the check covers taking the rerun's values
(``u_amp``, ``f_res``, ``status``, and ``jump`` of the rerun's up/down pair:
the realisation of the sweep under that e; the other levels are the study's),
and the study's and every rebuilt version are classified noise-free at all
levels with the trained classifiers (as the missing-level check,
``learn.leakage``). One rule for every model; the classifier is not
retrained (the training split's two-valued rows stay as reached).

:func:`flips_table`, one row per model with two-valued rows on the test split:

==================  ==========================================================
column              meaning
==================  ==========================================================
model               model id
n_experiments       test experiments with a two-valued row
n_changed           those with a curve (sweep) whose predicted label differs
                    from the study's version's under some e (a curve the
                    rebuilt version cannot classify, too few levels: changed)
n_correct_before    experiments all of whose curves the classifier labels
                    correctly, as simulated
n_correct_min,      the same over the rebuilt versions: the fewest and the
n_correct_max       most under any single e
==================  ==========================================================
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd

from ..io import ROW_KEYS
from . import features as fx
from .classify import noise_free_predictions

#: an experiment: one parameter set and force design of a model (up and down sweeps)
EXPERIMENT = ["model", "param_id", "design"]

#: columns of :func:`flips_table`
COLUMNS = ("model", "n_experiments", "n_changed", "n_correct_before", "n_correct_min", "n_correct_max")

#: the linearity columns a rerun replaces, from the convergence rows' ``*_refined``
REPLACED = ("u_amp", "f_res", "status", "jump")

#: a study row of any model: the model and the row's keys within it
ROW = ["model", *ROW_KEYS]


def realisations(roundoff: pd.DataFrame) -> dict[float, pd.DataFrame]:
    """e -> the rerun's rows under e (:data:`ROW` and :data:`REPLACED`), from the round-off
    rows of ``results/convergence.csv``."""
    out = {}
    for e, g in roundoff.assign(model=roundoff["model"].astype(str)).groupby("force_perturbation", sort=True):
        r = g[ROW + [f"{c}_refined" for c in REPLACED]].rename(columns=lambda c: c.removesuffix("_refined"))
        out[float(e)] = r.assign(jump=r["jump"].astype("boolean").fillna(False).astype(bool))
    return out


def rebuilt(target: pd.DataFrame, realisation: pd.DataFrame) -> pd.DataFrame:
    """The linearity rows ``target`` with each row the realisation covers taking its values
    (:data:`REPLACED`; u_amp, f_res NaN where its status is not ``ok``), the others as given."""
    alt = target.merge(realisation, on=ROW, how="left", suffixes=("", "_e"), validate="one_to_one")
    hit = alt["status_e"].notna().to_numpy()
    for c in REPLACED:
        alt.loc[hit, c] = alt.loc[hit, f"{c}_e"]
    alt = alt.drop(columns=[f"{c}_e" for c in REPLACED])
    alt.loc[alt["status"].astype(str) != "ok", ["u_amp", "f_res"]] = np.nan
    return alt


def flips_table(
    linearity_df: pd.DataFrame, roundoff: pd.DataFrame, bundle, cfg_features: Mapping | None = None
) -> pd.DataFrame:
    """Per model (:data:`COLUMNS`): do the ``time`` classifier's predictions on the test
    experiments with a two-valued row depend on the response reached (module doc)?

    linearity_df: the study's rows (``jobs.read_linearity``); roundoff: the rows of
    ``results/convergence.csv`` with refinement ``roundoff``; bundle: the trained
    classifiers (``classify.ClassifierBundle``); cfg_features: the study's features
    configuration (noise and levels are set here: noise-free, all levels).
    """
    cols = list(COLUMNS)
    if "time" not in bundle.methods or roundoff.empty:
        return pd.DataFrame(columns=cols)
    lin = linearity_df[linearity_df["method"].astype(str) == "time"].copy()
    lin["model"] = lin["model"].astype(str)
    if fx.SPLIT_COLUMN in lin:
        lin = lin[lin[fx.SPLIT_COLUMN].astype(str) == "test"]
    ro = roundoff.assign(model=roundoff["model"].astype(str))
    two = ro[ro["two_valued"].astype("boolean").fillna(False).astype(bool)]
    exps = two[EXPERIMENT].drop_duplicates()
    target = lin.merge(exps, on=EXPERIMENT, how="inner")
    if target.empty:
        return pd.DataFrame(columns=cols)
    target["status"] = target["status"].astype(str)  # a rerun may bring another status
    n_lev = int(linearity_df.loc[linearity_df["method"].astype(str) == "time", "level"].max()) + 1

    def predict(d: pd.DataFrame) -> pd.DataFrame:
        return noise_free_predictions(bundle, d, cfg_features, n_lev)

    before = predict(target)
    versions = [predict(rebuilt(target, r)) for r in realisations(ro).values()]
    out = []
    for mid, b in before.groupby(level="model", sort=True):
        exp_b = b.groupby(level=["param_id", "design"])
        correct_b = exp_b.apply(lambda g: bool((g["pred"] == g["true"]).all()))
        changed = pd.Series(False, index=correct_b.index)
        n_correct = []
        for v in versions:  # a curve the version cannot classify (too few levels) has changed
            both = b.join(v, rsuffix="_e", how="left")
            diff = (both["pred_e"] != both["pred"]).groupby(level=["param_id", "design"]).any()
            changed |= diff.reindex(changed.index, fill_value=True)
            ok = (both["pred_e"] == both["true"]).groupby(level=["param_id", "design"]).all()
            n_correct.append(int(ok.sum()))
        out.append(
            dict(
                model=mid,
                n_experiments=len(correct_b),
                n_changed=int(changed.sum()),
                n_correct_before=int(correct_b.sum()),
                n_correct_min=min(n_correct),
                n_correct_max=max(n_correct),
            )
        )
    return pd.DataFrame(out, columns=cols)


def join(table: pd.DataFrame, flips: pd.DataFrame) -> pd.DataFrame:
    """The observability table with :func:`flips_table`'s figures (prefix ``roundoff_``) on
    its ``time`` rows (empty elsewhere and for models without two-valued test rows)."""
    cols = {c: f"roundoff_{c}" for c in COLUMNS[1:]}
    out = table.merge(flips.rename(columns=cols), on="model", how="left", validate="many_to_one")
    out.loc[out["method"] != "time", list(cols.values())] = np.nan
    return out
