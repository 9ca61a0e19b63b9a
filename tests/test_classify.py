"""Classifier: grouped CV, determinism, persistence (obsstudy.learn.classify)."""

import json

import numpy as np
import pandas as pd
import pytest

from obsstudy.learn import classify as C
from obsstudy.learn import features as F
from synthetic import synthetic_linearity

IDS = [
    "linear",
    "cubic_hardening",
    "cubic_softening",
    "quadratic_damping",
    "coulomb_friction",
    "clearance",
    "cubic_hardening+quadratic_damping",
]
CFG = {
    "candidates": ["hgb", "logreg", "extra_trees"],
    "folds": 3,
    "hgb": {"max_iter": 15},
    "logreg": {"max_iter": 100},
    "extra_trees": {"n_estimators": 20},
}


@pytest.fixture(scope="module")
def feats():
    lin = synthetic_linearity(IDS, n_params=5, levels=8, seed=1)
    f = F.build_features(lin, {"noise": [0.0, 0.02], "n_levels": [4, 8], "replicates": 2}, seed=2)
    # the synthetic single laws are scale-invariant (one distinct noise-free curve each):
    # duplicate-merged groups would leave every such class out of its training folds; these
    # tests are about the mechanics, grouped by parameter set (test_verdict tests the groups)
    return f.drop(columns=[F.GROUP_COLUMN])


@pytest.fixture(scope="module")
def fitted(feats):
    return C.fit_evaluate(feats, CFG, seed=7)


def test_predictions_schema(fitted, feats):
    pred, bundle = fitted
    usable = F.usable(feats)
    assert len(pred) == len(usable)
    for c in F.KEY_COLUMNS + ("true", "pred", "pred_stiffness", "pred_damping", "fold", "classifier"):
        assert c in pred, c
    pcols = [c for c in pred if c.startswith(C.PROBA_PREFIX)]
    assert [c[len(C.PROBA_PREFIX) :] for c in pcols] == C.label_order(IDS)
    np.testing.assert_allclose(pred[pcols].sum(axis=1), 1.0, atol=1e-5)
    assert (pred["true"] == pred["model"]).all()
    # predicted label is the most probable class; families derived from it
    arg = np.asarray([c[len(C.PROBA_PREFIX) :] for c in pcols])[pred[pcols].to_numpy().argmax(1)]
    assert (arg == pred["pred"]).all()
    fam = pred["pred"].map(C.families)
    assert (fam.str[0] == pred["pred_stiffness"]).all()
    assert (fam.str[1] == pred["pred_damping"]).all()
    assert set(bundle.methods) == {"hb", "time"}
    for mm in bundle.methods.values():
        sc = mm.cv_scores["candidates"]
        assert set(sc) == set(CFG["candidates"])
        assert mm.chosen == max(sc, key=lambda k: sc[k]["balanced_accuracy"])
        assert (pred.loc[pred.method == mm.method, "classifier"] == mm.chosen).all()
        assert sc[mm.chosen]["balanced_accuracy"] > 0.5  # well above chance (1/7)


def test_no_param_set_in_two_folds(fitted):
    pred, _ = fitted
    for _, d in pred.groupby("method"):
        assert (d.groupby("param_id")["fold"].nunique() == 1).all()
        assert d["fold"].nunique() == CFG["folds"]


def test_group_folds_direct():
    rng = np.random.default_rng(0)
    groups = np.repeat([f"g{i}" for i in range(40)], rng.integers(1, 9, 40))
    y = np.array([f"c{int(g[1:]) % 4}" for g in groups])
    fold = C.group_folds(y, groups, 5, seed=3)
    assert (fold >= 0).all()
    assert pd.Series(fold).groupby(groups).nunique().max() == 1
    np.testing.assert_array_equal(fold, C.group_folds(y, groups, 5, seed=3))
    with pytest.raises(ValueError):
        C.group_folds(y[:1], groups[:1], 5, seed=0)


def test_deterministic_for_a_seed(feats, fitted):
    pred, bundle = fitted
    again, b2 = C.fit_evaluate(feats, CFG, seed=7)
    pd.testing.assert_frame_equal(pred, again)
    # and independent of the input row order
    shuffled, _ = C.fit_evaluate(feats.sample(frac=1.0, random_state=4), CFG, seed=7)
    pd.testing.assert_frame_equal(pred, shuffled)
    for m in bundle.methods:
        a = bundle.methods[m].cv_scores["candidates"]
        b = b2.methods[m].cv_scores["candidates"]
        assert {k: v["balanced_accuracy"] for k, v in a.items()} == {
            k: v["balanced_accuracy"] for k, v in b.items()
        }


def test_save_load_roundtrip(tmp_path, fitted, feats):
    pred, bundle = fitted
    d = C.save_model(bundle, tmp_path / "model")
    meta = json.loads((d / "model.json").read_text())
    assert set(meta["methods"]) == {"hb", "time"}
    for m in meta["methods"].values():
        assert m["features"] == list(F.FEATURES)
        assert m["labels"] == C.label_order(IDS)
        assert m["chosen"] in CFG["candidates"]
        assert "balanced_accuracy" in m["cv_scores"]["candidates"][m["chosen"]]
    assert meta["versions"]["scikit-learn"]
    loaded = C.load_model(d)
    new = loaded.predict(feats)
    ref = bundle.predict(feats)
    pd.testing.assert_frame_equal(new, ref)
    assert len(new) == len(F.usable(feats))
    # a bundle from another scikit-learn minor version is refused with a clear message
    meta["versions"]["scikit-learn"] = "0.1.0"
    (d / "model.json").write_text(json.dumps(meta))
    with pytest.raises(C.ModelCompatibilityError, match="scikit-learn 0.1.0"):
        C.load_model(d)
    with pytest.raises(FileNotFoundError):
        C.load_model(tmp_path / "nothing")


def test_label_order_and_families():
    labs = [
        "valanis",
        "cubic_hardening+coulomb_friction",
        "linear",
        "clearance",
        "clearance+valanis",
        "quadratic_damping",
    ]
    assert C.label_order(labs) == [
        "linear",
        "clearance",
        "quadratic_damping",
        "valanis",
        "clearance+valanis",
        "cubic_hardening+coulomb_friction",
    ]
    assert C.families("linear") == ("linear", "viscous")
    assert C.families("clearance") == ("clearance", "viscous")
    assert C.families("valanis") == ("linear", "valanis")
    assert C.families("clearance+valanis") == ("clearance", "valanis")


def test_bad_config(feats):
    with pytest.raises(ValueError, match="candidates"):
        C.fit_evaluate(feats, {"candidates": ["svm"]})
    with pytest.raises(ValueError, match="usable"):
        C.fit_evaluate(feats.assign(exclude_reason="x"), CFG)
