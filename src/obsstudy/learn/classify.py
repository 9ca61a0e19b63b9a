"""Classifier of the nonlinearity type from linearity-plot features.

Per method (hb, hb_paper, time) separately: each candidate model family is a
scikit-learn ``Pipeline`` evaluated by grouped, stratified cross-validation
(``StratifiedGroupKFold``, groups = ``cv_group`` of the feature table, the
parameter set joined with every parameter set whose noise-free curves
duplicate its own, across labels (``duplicates.cv_groups``; ``param_id``
where the table has no ``cv_group``): no parameter set and no copy of its
noise-free curves is in a training and a test fold at once); the candidate with the best pooled
balanced accuracy is kept, its out-of-fold predictions are the study's
predictions, and it is refitted on all data for later use
(``save_model``/``load_model``). Labels are full model ids; the stiffness
and damping family of the predicted id are derived columns.

Candidates (``cfg_classifier['candidates']``):

* ``hgb``: ``HistGradientBoostingClassifier`` (NaN-aware, no scaling);
* ``logreg``: ``SimpleImputer -> StandardScaler -> LogisticRegression``
  (multinomial, L2);
* ``extra_trees``: ``SimpleImputer -> ExtraTreesClassifier``.

Stability over seeds: with ``seeds`` = S > 1 the chosen candidate's
cross-validation is repeated for the seeds ``seed + 1 .. seed + S - 1``
(both the fold split and the estimator's random state change; model
selection stays at ``seed``); the out-of-fold labels of repeat ``s`` are the
prediction column ``pred_seed<s>`` (``SEED_PRED_PREFIX``). The cost is
S - 1 extra cross-validations of one candidate.

Training sets larger than ``max_train_rows`` are subsampled (deterministic,
seeded) to bound the run time; predictions are always made for every row.
"""

from __future__ import annotations

import json
import platform
import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from .. import __version__
from ..io import atomic_path, write_text
from ..physics import models as M
from ..physics.models import families
from ..study.config import defaults as study_defaults
from . import features as fx
from . import techniques

#: bump when the meaning of a saved bundle changes
#: (2: per-method training summary, ``MethodModel.training``)
FORMAT_VERSION = 2
PROBA_PREFIX = "proba__"
#: out-of-fold label of the repeated cross-validation with seed ``seed + s``: column ``pred_seed<s>``
SEED_PRED_PREFIX = "pred_seed"
#: training quantiles kept per feature (``training_summary``)
TRAINING_QUANTILES = (0.005, 0.995)

DEFAULT_CFG = study_defaults()["classifier"]  # meaning of the keys: the study schema, classifier


class ModelCompatibilityError(RuntimeError):
    """A saved classifier cannot be used with the installed packages."""


# --------------------------------------------------------------------------
# labels
# --------------------------------------------------------------------------


def label_order(labels, level: str = "model") -> list[str]:
    """Labels ordered by family: linear, stiffness ids, damping ids, combinations
    (by stiffness then damping); unknown labels last, sorted."""
    if level == "model":
        ref = list(M.ALL_IDS)
    elif level == "stiffness":
        ref = list(M.STIFFNESS_FAMILIES)
    elif level == "damping":
        ref = list(M.DAMPING_FAMILIES)
    else:
        raise ValueError(f"level must be 'model', 'stiffness' or 'damping', got {level!r}")
    pos = {k: i for i, k in enumerate(ref)}
    labels = {str(x) for x in labels}
    return sorted(labels, key=lambda s: (pos.get(s, len(ref)), s))


# --------------------------------------------------------------------------
# estimators
# --------------------------------------------------------------------------


def _cfg(cfg: Mapping | None) -> dict:
    c = {k: (dict(v) if isinstance(v, dict) else v) for k, v in DEFAULT_CFG.items()}
    for k, v in (cfg or {}).items():
        if v is None:
            continue
        if isinstance(v, Mapping) and isinstance(c.get(k), dict):
            c[k].update(v)
        else:
            c[k] = v
    cands = c["candidates"]
    if isinstance(cands, str):
        cands = [cands]
    c["candidates"] = list(cands)
    bad = [x for x in c["candidates"] if x not in _MAKERS]
    if bad or not c["candidates"]:
        raise ValueError(f"classifier.candidates: unknown {bad}; allowed: {sorted(_MAKERS)}")
    c["folds"] = int(c["folds"])
    if c["folds"] < 2:
        raise ValueError("classifier.folds must be >= 2")
    c["seeds"] = int(c["seeds"])
    if c["seeds"] < 1:
        raise ValueError("classifier.seeds must be >= 1")
    c["max_train_rows"] = int(c["max_train_rows"])
    c["threads"] = max(1, int(c["threads"]))
    c["extra_trees"].setdefault("n_jobs", c["threads"])
    return c


def _make_hgb(p, seed, y):
    from sklearn.ensemble import HistGradientBoostingClassifier
    from sklearn.pipeline import Pipeline

    p = dict(p)
    counts = pd.Series(y).value_counts()
    # early stopping holds out a stratified 10 %: only where every class can spare rows
    es = len(y) > 10000 and counts.min() >= 20
    return Pipeline(
        [
            (
                "clf",
                HistGradientBoostingClassifier(
                    early_stopping=es, validation_fraction=0.1, random_state=seed, **p
                ),
            )
        ]
    )


def _make_logreg(p, seed, y):
    from sklearn.impute import SimpleImputer
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import Pipeline
    from sklearn.preprocessing import StandardScaler

    return Pipeline(
        [
            ("impute", SimpleImputer(strategy="median")),
            ("scale", StandardScaler()),
            ("clf", LogisticRegression(random_state=seed, **p)),
        ]
    )


def _make_extra_trees(p, seed, y):
    from sklearn.ensemble import ExtraTreesClassifier
    from sklearn.impute import SimpleImputer
    from sklearn.pipeline import Pipeline

    return Pipeline(
        [("impute", SimpleImputer(strategy="median")), ("clf", ExtraTreesClassifier(random_state=seed, **p))]
    )


_MAKERS = {"hgb": _make_hgb, "logreg": _make_logreg, "extra_trees": _make_extra_trees}


# --------------------------------------------------------------------------
# cross-validation
# --------------------------------------------------------------------------


def train_only_groups(y, groups) -> set:
    """Groups that are never held out: those holding a label that has no other group.

    A label all of whose curves duplicate each other (one distinct noise-free
    normalised curve, e.g. every linear system) forms a single group; held
    out, it would be absent from training and could never be predicted, so
    its recall is not measurable by held-out data. Such a group stays in
    every training fold and gets no out-of-fold prediction (the observability
    table reports the label as 'not measured'). One rule for every label.
    """
    d = pd.DataFrame({"y": np.asarray(y).astype(str), "g": np.asarray(groups).astype(str)}).drop_duplicates()
    n_groups = d.groupby("y")["g"].nunique()
    single = set(n_groups.index[n_groups < 2])
    return set(d.loc[d["y"].isin(single), "g"])


def group_folds(y, groups, n_splits: int, seed: int) -> np.ndarray:
    """Fold index per row from ``StratifiedGroupKFold`` (shuffled, seeded).

    Every group lands in exactly one fold, except the groups of
    :func:`train_only_groups` (fold -1: always in training, never tested).
    ``n_splits`` is capped at the number of held-out groups.
    """
    from sklearn.model_selection import StratifiedGroupKFold

    y = np.asarray(y)
    groups = np.asarray(groups).astype(str)
    fold = np.full(len(y), -1, np.int64)
    held = ~np.isin(groups, list(train_only_groups(y, groups)))
    ng = len(np.unique(groups[held]))
    k = min(int(n_splits), ng)
    if k < 2:
        raise ValueError(f"need at least 2 parameter sets (groups) for cross-validation, got {ng}")
    idx = np.flatnonzero(held)
    cv = StratifiedGroupKFold(n_splits=k, shuffle=True, random_state=seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        for i, (_, test) in enumerate(cv.split(np.zeros(len(idx)), y[idx], groups[idx])):
            fold[idx[test]] = i
    return fold


def _subsample(idx: np.ndarray, max_rows: int, rng) -> np.ndarray:
    if max_rows <= 0 or len(idx) <= max_rows:
        return idx
    return np.sort(rng.choice(idx, size=max_rows, replace=False))


def _proba_full(est, X, labels) -> np.ndarray:
    """predict_proba mapped to the full label list (0 for classes unseen in training)."""
    out = np.zeros((len(X), len(labels)), np.float64)
    pr = est.predict_proba(X)
    pos = {l: i for i, l in enumerate(labels)}
    cols = [pos[str(c)] for c in est.classes_]
    out[:, cols] = pr
    return out


def _fit(est, X, y, threads: int):
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=threads), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est.fit(X, y)
    return est


def _predict_proba(est, X, labels, threads: int):
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=threads):
        return _proba_full(est, X, labels)


def _balanced_accuracy(y, pred) -> float:
    from sklearn.metrics import balanced_accuracy_score

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return float(balanced_accuracy_score(y, pred))


@dataclass
class MethodModel:
    """The fitted classifier of one method."""

    method: str
    estimator: object
    features: list[str]
    labels: list[str]
    chosen: str
    cv_scores: dict = field(default_factory=dict)
    #: what the classifier was trained on (``training_summary``)
    training: dict = field(default_factory=dict)

    def predict_proba(self, features_df: pd.DataFrame, threads: int = 1) -> pd.DataFrame:
        """Class probabilities of feature rows: one column per label (``labels`` order).

        Raises ``KeyError`` naming the missing feature columns.
        """
        missing = [c for c in self.features if c not in features_df]
        if missing:
            raise KeyError(f"feature columns missing for method {self.method!r}: {missing}")
        X = features_df[self.features].to_numpy(np.float64)
        proba = _predict_proba(self.estimator, X, self.labels, int(threads))
        return pd.DataFrame(proba, columns=list(self.labels), index=features_df.index)


@dataclass
class ClassifierBundle:
    """Fitted classifiers per method, with what is needed to use them later."""

    methods: dict[str, MethodModel]
    seed: int
    cfg: dict
    versions: dict = field(default_factory=dict)
    #: the measurements the classifiers see (``techniques.TECHNIQUES``)
    technique: str = "plot"

    def predict(self, features_df: pd.DataFrame) -> pd.DataFrame:
        """Predictions for new feature rows (any method in the bundle)."""
        out = []
        d = fx.usable(features_df)
        for method, mm in self.methods.items():
            part = d[d["method"] == method]
            if part.empty:
                continue
            proba = mm.predict_proba(part, int(self.cfg.get("threads", DEFAULT_CFG["threads"]))).to_numpy()
            out.append(_prediction_frame(part, mm.labels, proba, None, mm.chosen))
        if not out:
            return pd.DataFrame()
        return _concat_predictions(out)


def noise_free_predictions(bundle, linearity_df: pd.DataFrame, cfg_features: Mapping | None, n_levels: int):
    """``bundle.predict`` of every curve of the linearity rows, built noise-free from all
    n_levels levels (``cfg_features`` otherwise, e.g. the frequency noise ratio, as the
    study's): a DataFrame ``true``, ``pred`` indexed by ``features.CURVE_KEYS`` (empty if
    no curve has enough levels). The missing-level and round-off checks compare two
    versions of the same experiments with it."""
    cfg = {**dict(cfg_features or {}), "noise": [0.0], "n_levels": [int(n_levels)], "replicates": 1}
    p = bundle.predict(fx.build_features(linearity_df, cfg))
    return (
        p.set_index(list(fx.CURVE_KEYS))[["true", "pred"]]
        if len(p)
        else pd.DataFrame(columns=["true", "pred"])
    )


def _versions() -> dict:
    import sklearn

    return {
        "obsstudy": __version__,
        "scikit-learn": sklearn.__version__,
        "numpy": np.__version__,
        "pandas": pd.__version__,
        "python": platform.python_version(),
        "format": FORMAT_VERSION,
        "feature_version": fx.FEATURE_VERSION,
    }


def _finite_or_none(x) -> float | None:
    x = float(x)
    return x if np.isfinite(x) else None


def training_summary(d: pd.DataFrame, feats: list[str]) -> dict:
    """What a method's classifier was trained on, to judge new curves by.

    ``d``: the usable training feature rows of one method. Returns a
    JSON-serialisable dict: ``quantiles`` (``TRAINING_QUANTILES``),
    ``features`` (per feature ``q_lo``, ``q_hi`` (those quantiles), ``min``,
    ``max``), ``n_levels`` and ``noise`` (sorted distinct values of the
    rows), ``p_span`` (``{"min", "max"}`` of the force span [decades],
    ``None`` if the rows have no ``p_span`` column) and ``n_rows``.
    """
    X = d[feats].to_numpy(np.float64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN feature
        q = np.nanquantile(X, TRAINING_QUANTILES, axis=0) if len(X) else np.full((2, len(feats)), np.nan)
        lo, hi = (np.nanmin(X, axis=0), np.nanmax(X, axis=0)) if len(X) else q
    fsum = {
        f: {
            "q_lo": _finite_or_none(q[0, i]),
            "q_hi": _finite_or_none(q[1, i]),
            "min": _finite_or_none(lo[i]),
            "max": _finite_or_none(hi[i]),
        }
        for i, f in enumerate(feats)
    }
    span = None
    if "p_span" in d:
        ps = pd.to_numeric(d["p_span"], errors="coerce").to_numpy(np.float64)
        ps = ps[np.isfinite(ps)]
        if len(ps):
            span = {"min": float(ps.min()), "max": float(ps.max())}
    return {
        "quantiles": list(TRAINING_QUANTILES),
        "features": fsum,
        "n_levels": sorted(int(v) for v in pd.unique(d["n_levels"])) if "n_levels" in d else [],
        "noise": sorted(float(v) for v in pd.unique(d["noise"])) if "noise" in d else [],
        "p_span": span,
        "n_rows": int(len(d)),
    }


def _prediction_frame(part: pd.DataFrame, labels, proba, fold, chosen) -> pd.DataFrame:
    keys = [c for c in fx.KEY_COLUMNS + fx.CARRY_COLUMNS if c in part]
    pf = part[keys].reset_index(drop=True).copy()
    lab = np.asarray(labels, dtype=object)
    pred = lab[np.argmax(proba, axis=1)]
    pf["true"] = part["model"].astype(str).to_numpy()
    pf["pred"] = pred
    fam = {l: families(l) if l in M.ALL_IDS or "+" in l else ("?", "?") for l in labels}
    pf["pred_stiffness"] = [fam[p][0] for p in pred]
    pf["pred_damping"] = [fam[p][1] for p in pred]
    pf["fold"] = -1 if fold is None else fold
    pf["fold"] = pf["fold"].astype(np.int64)
    pf["classifier"] = chosen
    pcols = pd.DataFrame(proba.astype(np.float32), columns=[PROBA_PREFIX + l for l in labels])
    return pd.concat([pf, pcols], axis=1)


def _concat_predictions(parts) -> pd.DataFrame:
    out = pd.concat(parts, ignore_index=True)
    pcols = [c for c in out if c.startswith(PROBA_PREFIX)]
    order = label_order([c[len(PROBA_PREFIX) :] for c in pcols])
    pc = [PROBA_PREFIX + l for l in order]
    out[pc] = out[pc].fillna(0.0).astype(np.float32)
    other = [c for c in out if not c.startswith(PROBA_PREFIX)]
    return out[other + pc]


def _cross_val_proba(name, cfg, X, y, labels, fold, seed):
    """Out-of-fold class probabilities (n_rows, n_labels) of candidate ``name`` and per-fold BA."""
    proba = np.zeros((len(y), len(labels)))
    fold_ba = []
    for k in range(fold.max() + 1):
        test = np.flatnonzero(fold == k)
        train = np.flatnonzero(fold != k)
        rng = np.random.default_rng([seed, k, 7])
        train = _subsample(train, cfg["max_train_rows"], rng)
        seen = np.unique(y[train])
        if len(seen) < 2:
            # duplicate-merged groups can leave one class in a training fold: it is the prediction
            proba[test, list(labels).index(seen[0])] = 1.0
        else:
            est = _fit(_MAKERS[name](cfg[name], seed, y[train]), X[train], y[train], cfg["threads"])
            proba[test] = _predict_proba(est, X[test], labels, cfg["threads"])
        fold_ba.append(_balanced_accuracy(y[test], np.asarray(labels)[np.argmax(proba[test], axis=1)]))
    return proba, fold_ba


#: ``split`` of the prediction rows: out-of-fold (grouped CV on the grid), the
#: independent test set, and leave-one-strength-out (``held_strength`` held out)
PRED_SPLITS = ("train", "test", "strength_out")


def evaluation_rows(pred: pd.DataFrame) -> pd.DataFrame:
    """The predictions a verdict is measured on: the test set's if there is one, else the
    grid's out-of-fold predictions (a study without ``test_set``)."""
    if "split" not in pred:
        return pred
    sp = pred["split"].astype(str)
    which = "test" if (sp == "test").any() else "train"
    return pred[sp == which].reset_index(drop=True)


def _strength_out(name, cfg, X, y, labels, strength, seed):
    """Leave-one-strength-out probabilities: rows of strength j predicted by the candidate
    fitted on the other strengths (NaN rows: no strength, never predicted)."""
    proba = np.full((len(y), len(labels)), np.nan)
    for j in np.unique(strength[strength >= 0]):
        test = np.flatnonzero(strength == j)
        train = np.flatnonzero((strength >= 0) & (strength != j))
        train = _subsample(train, cfg["max_train_rows"], np.random.default_rng([seed, int(j), 11]))
        if len(np.unique(y[train])) < 2:
            continue
        est = _fit(_MAKERS[name](cfg[name], seed, y[train]), X[train], y[train], cfg["threads"])
        proba[test] = _predict_proba(est, X[test], labels, cfg["threads"])
    return proba


def fit_evaluate(
    features_df: pd.DataFrame,
    cfg_classifier: Mapping | None = None,
    seed: int = 0,
    technique: str = "plot",
) -> tuple[pd.DataFrame, ClassifierBundle]:
    """Grouped-CV model selection, out-of-fold predictions and final fit, per method;
    predictions of the independent test set and leave-one-strength-out.

    ``technique`` (``techniques.TECHNIQUES``): the measurements the classifier
    sees, the plot features and those of the technique's groups
    (``techniques.feature_columns``); methods without the technique are
    skipped, and so are rows with a non-finite feature of the technique.

    Rows with ``split`` = ``test`` (the test set) are never used for training
    or selection: the candidate is chosen by grouped CV on the other rows,
    fitted on all of them, then predicts the test rows (``pred``; seed s:
    ``pred_seed<s>`` from the fit with classifier seed ``seed + s``).
    Leave-one-strength-out (rows with ``grid_strength`` >= 0): per strength
    rank j, the chosen candidate fitted on the grid rows of the other ranks
    predicts those of rank j (``split`` = ``strength_out``, ``held_strength`` = j).

    Returns ``(predictions_df, bundle)``. ``predictions_df``: the key columns
    of the feature rows, ``split`` (:data:`PRED_SPLITS`), ``held_strength``,
    ``true`` (model id), ``pred``, ``pred_stiffness``,
    ``pred_damping``, ``fold`` (test fold of the row; -1 outside the CV), ``pred_seed1`` ..
    (out-of-fold labels of the repeated cross-validations, ``seeds`` > 1),
    ``classifier`` (chosen candidate) and ``proba__<label>`` (float32, labels in family order).
    Excluded feature rows (``exclude_reason != ''``) are skipped. The result
    does not depend on the row order of ``features_df``. The bundle keeps per
    method a ``training_summary`` of the rows (feature quantiles, n_levels,
    noise levels, force span) to judge new curves by.
    """
    cfg = _cfg(cfg_classifier)
    df = fx.usable(features_df)
    if df.empty:
        raise ValueError("no usable feature rows to classify")
    plot = [c for c in fx.FEATURES if c in df]
    sort_keys = [c for c in fx.KEY_COLUMNS if c in df]
    parts, mms = [], {}
    for method in sorted(techniques.methods_of(technique, df["method"].astype(str).unique())):
        feats = techniques.feature_columns(technique, method, plot)
        d_all = df[df["method"].astype(str) == method].sort_values(sort_keys, kind="mergesort")
        if technique != "plot":
            d_all = d_all[np.isfinite(d_all[feats].to_numpy(np.float64)).all(axis=1)]
            if d_all.empty:
                continue
        is_test = (
            d_all[fx.SPLIT_COLUMN].astype(str).to_numpy() == "test"
            if fx.SPLIT_COLUMN in d_all
            else np.zeros(len(d_all), bool)
        )
        d = d_all[~is_test].reset_index(drop=True)
        d_test = d_all[is_test].reset_index(drop=True)
        X = d[feats].to_numpy(np.float64)
        y = d["model"].astype(str).to_numpy()
        gcol = fx.GROUP_COLUMN if fx.GROUP_COLUMN in d else "param_id"
        groups = d[gcol].astype(str).to_numpy()
        labels = label_order(np.unique(y))
        fold = group_folds(y, groups, cfg["folds"], seed)
        held = fold >= 0  # rows with an out-of-fold prediction (train_only_groups: none)
        scores, probas = {}, {}
        for name in cfg["candidates"]:
            t0, c0 = time.perf_counter(), time.process_time()
            proba, fold_ba = _cross_val_proba(name, cfg, X, y, labels, fold, seed)
            pred = np.asarray(labels)[np.argmax(proba, axis=1)]
            scores[name] = {
                "balanced_accuracy": _balanced_accuracy(y[held], pred[held]),
                "accuracy": float(np.mean(pred[held] == y[held])),
                "fold_balanced_accuracy": fold_ba,
                "seconds": round(time.perf_counter() - t0, 3),
                "cpu_seconds": round(time.process_time() - c0, 3),
            }
            probas[name] = proba
        best = max(
            cfg["candidates"], key=lambda n: (scores[n]["balanced_accuracy"], -cfg["candidates"].index(n))
        )
        t0 = time.perf_counter()
        seed_preds = {}
        for s in range(1, cfg["seeds"]):
            fold_s = group_folds(y, groups, cfg["folds"], seed + s)
            proba_s, _ = _cross_val_proba(best, cfg, X, y, labels, fold_s, seed + s)
            seed_preds[f"{SEED_PRED_PREFIX}{s}"] = np.asarray(labels)[np.argmax(proba_s, axis=1)]
        seeds_seconds = round(time.perf_counter() - t0, 3)
        rng = np.random.default_rng([seed, 99, 7])
        allrows = _subsample(np.arange(len(y)), cfg["max_train_rows"], rng)
        est = _fit(_MAKERS[best](cfg[best], seed, y[allrows]), X[allrows], y[allrows], cfg["threads"])
        mms[method] = MethodModel(
            method,
            est,
            feats,
            labels,
            best,
            {
                "chosen": best,
                "folds": int(fold.max() + 1),
                "n_rows": int(len(y)),
                "n_groups": int(len(np.unique(groups))),
                "group_column": gcol,
                "train_only_labels": sorted(set(y[~held])),
                "n_test_rows": int(len(d_test)),
                "candidates": scores,
                "seeds": int(cfg["seeds"]),
                "seeds_seconds": seeds_seconds,
            },
            training_summary(d, feats),
        )
        pf = _prediction_frame(d, labels, probas[best], fold, best)
        for col, v in seed_preds.items():
            pf.insert(pf.columns.get_loc("classifier"), col, v)
        parts.append(pf[held].reset_index(drop=True).assign(split="train", held_strength=-1))
        if len(d_test):
            Xt = d_test[feats].to_numpy(np.float64)
            pt = _prediction_frame(
                d_test, labels, _predict_proba(est, Xt, labels, cfg["threads"]), None, best
            )
            for s in range(1, cfg["seeds"]):
                rows_s = _subsample(
                    np.arange(len(y)), cfg["max_train_rows"], np.random.default_rng([seed + s, 99, 7])
                )
                est_s = _fit(
                    _MAKERS[best](cfg[best], seed + s, y[rows_s]), X[rows_s], y[rows_s], cfg["threads"]
                )
                pr = _predict_proba(est_s, Xt, labels, cfg["threads"])
                pt.insert(
                    pt.columns.get_loc("classifier"),
                    f"{SEED_PRED_PREFIX}{s}",
                    np.asarray(labels)[np.argmax(pr, axis=1)],
                )
            parts.append(pt.assign(split="test", held_strength=-1))
        if "grid_strength" in d:
            strength = d["grid_strength"].fillna(-1).to_numpy(np.int64)
            proba_s = _strength_out(best, cfg, X, y, labels, strength, seed)
            ok = np.isfinite(proba_s).all(axis=1)
            if ok.any():
                po = _prediction_frame(d[ok].reset_index(drop=True), labels, proba_s[ok], None, best)
                parts.append(po.assign(split="strength_out", held_strength=strength[ok]))
    if not parts:
        raise ValueError(f"no usable feature rows for technique {technique!r}")
    bundle = ClassifierBundle(mms, int(seed), cfg, _versions(), technique)
    return _concat_predictions(parts), bundle


# --------------------------------------------------------------------------
# persistence
# --------------------------------------------------------------------------


def save_model(bundle: ClassifierBundle, directory) -> Path:
    """Write ``<dir>/<method>.joblib`` (fitted Pipeline) and ``<dir>/model.json``.

    The JSON holds per method the feature list, label set, chosen candidate,
    CV scores and training summary (``training_summary``), plus the seed,
    configuration and package versions.
    """
    import joblib

    d = Path(directory)
    meta = {
        "format": FORMAT_VERSION,
        "versions": bundle.versions,
        "seed": bundle.seed,
        "cfg": bundle.cfg,
        "technique": bundle.technique,
        "methods": {},
    }
    for method, mm in bundle.methods.items():
        fname = f"{method}.joblib"
        with atomic_path(d / fname) as tmp:
            joblib.dump(mm.estimator, tmp)
        meta["methods"][method] = {
            "file": fname,
            "features": mm.features,
            "labels": mm.labels,
            "chosen": mm.chosen,
            "cv_scores": mm.cv_scores,
            "training": mm.training,
        }
    write_text(d / "model.json", json.dumps(meta, indent=2, sort_keys=True))
    return d


def _minor(v: str) -> tuple:
    parts = str(v).split(".")
    return tuple(parts[:2])


def load_model(directory) -> ClassifierBundle:
    """Read a bundle written by ``save_model``.

    Raises ``ModelCompatibilityError`` if the bundle format, the feature
    definitions or the scikit-learn major.minor version differ from the
    installed ones (pickled estimators are not portable across them).
    """
    import joblib
    import sklearn

    d = Path(directory)
    mf = d / "model.json"
    if not mf.exists():
        raise FileNotFoundError(f"no classifier at {d}: {mf} is missing")
    meta = json.loads(mf.read_text())
    if not isinstance(meta, dict):
        raise ModelCompatibilityError(
            f"{mf} does not describe a classifier (a JSON object written by save_model); retrain it"
        )
    v = meta.get("versions", {})
    problems = []
    if meta.get("format") != FORMAT_VERSION:
        problems.append(f"bundle format {meta.get('format')} (this obsstudy reads {FORMAT_VERSION})")
    if v.get("feature_version") != fx.FEATURE_VERSION:
        problems.append(
            f"feature definitions version {v.get('feature_version')} (installed {fx.FEATURE_VERSION})"
        )
    if _minor(v.get("scikit-learn", "?")) != _minor(sklearn.__version__):
        problems.append(f"scikit-learn {v.get('scikit-learn')} (installed {sklearn.__version__})")
    if problems:
        raise ModelCompatibilityError(
            f"classifier in {d} was saved with "
            + "; ".join(problems)
            + ". Retrain it (rerun the classify step of the study) with the installed packages."
        )
    mms = {}
    for method, m in meta["methods"].items():
        est = joblib.load(d / m["file"])
        mms[method] = MethodModel(
            method,
            est,
            list(m["features"]),
            list(m["labels"]),
            m["chosen"],
            m.get("cv_scores", {}),
            m.get("training", {}),
        )
    return ClassifierBundle(
        mms, int(meta.get("seed", 0)), meta.get("cfg", {}), v, meta.get("technique", "plot")
    )
