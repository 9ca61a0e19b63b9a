"""The independent test set: off-grid draws of its own, never trained on (grid.test_points,
classify.fit_evaluate, learn.validation, detection)."""

import copy
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from obsstudy.learn import classify as C
from obsstudy.learn import features as F
from obsstudy.learn import validation
from obsstudy.study import config as study_config
from obsstudy.study import grid
from synthetic import synthetic_linearity

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def cfg():
    return study_config.with_defaults(yaml.safe_load((ROOT / "config.yaml").read_text()))


@pytest.mark.parametrize("mid", ["clearance", "saturation", "cubic_hardening+coulomb_friction"])
def test_test_points_are_off_the_grid_and_inside_its_ranges(cfg, mid):
    spec = grid.grid_spec(cfg, mid)
    train = grid.grid_points(cfg, mid)
    test = grid.test_points(cfg, mid)
    assert len(test) == cfg["test_set"]["sets"] == 9
    assert [p.index for p in test] == list(range(len(train), len(train) + 9))
    assert {p.split for p in test} == {"test"} and {p.split for p in train} == {"train"}
    assert not {p.param_id for p in test} & {p.param_id for p in train}
    for name, (_, axis) in spec.items():
        x = np.array([p.coords[name] for p in test])
        assert np.all((x >= min(axis)) & (x <= max(axis)))
        assert not np.isin(x, axis).any()  # off-grid: no test value is a grid value


def test_test_draws_are_paired_and_have_their_own_seed(cfg):
    """Test set k of every model maps the same uniform numbers; forces.seed does not move
    the test set, test_set.seed does."""

    def u(c, mid):
        spec = grid.grid_spec(c, mid)
        out = []
        for p in grid.test_points(c, mid):
            row = []
            for name, (_, axis) in spec.items():
                lo, hi = min(axis), max(axis)
                x = p.coords[name]
                row.append(math.log(x / lo) / math.log(hi / lo) if lo > 0 else (x - lo) / (hi - lo))
            out.append(row)
        return np.array(out)

    a, b = u(cfg, "clearance"), u(cfg, "cubic_softening")
    np.testing.assert_allclose(a, b, atol=1e-12)
    c2 = copy.deepcopy(cfg)
    c2["forces"]["seed"] = 99
    np.testing.assert_allclose(u(c2, "clearance"), a, atol=0)
    c3 = copy.deepcopy(cfg)
    c3["test_set"]["seed"] = 99
    assert np.abs(u(c3, "clearance") - a).max() > 0.05


def test_one_design_per_test_set_and_own_window_draws(cfg):
    t = grid.table(cfg, "cubic_hardening")
    names = list(t["designs"])
    n_grid = sum(p["split"] == "train" for p in t["points"])
    for i, p in enumerate(t["points"]):
        used = [n for n in names if np.isfinite(t["designs"][n]["p_amp"][i]).all()]
        if p["split"] == "train":
            assert used == names and p["strength"] in (0, 1, 2)
        else:
            k = i - n_grid
            assert used == [names[k % len(names)]] and p["strength"] == -1
            assert t["designs"][used[0]]["draw"][i] == k
    # the test windows are not the grid's: other departures drawn
    for n in names:
        d = np.array(t["designs"][n]["departure_target"])
        tr, te = d[:n_grid], d[n_grid:]
        assert not np.isin(te[np.isfinite(te)], tr).any()
    # 27 grid points and 9 test sets: one chunk of 36 per method (config.yaml's chunk_size)
    assert t["chunks"]["time"] == 1 and t["chunks"]["hb"] == 1


def test_no_test_set_leaves_the_grid_alone(cfg):
    c0 = copy.deepcopy(cfg)
    c0["test_set"]["sets"] = 0
    t0, t1 = grid.table(c0, "clearance"), grid.table(cfg, "clearance")
    assert len(t0["points"]) == 9 and t0["chunks"]["time"] == 1
    for n in t0["designs"]:
        np.testing.assert_array_equal(np.array(t1["designs"][n]["p_amp"])[:9], t0["designs"][n]["p_amp"])


# --------------------------------------------------------------------------
# learning side: the test rows are never trained on
# --------------------------------------------------------------------------

IDS = ["linear", "cubic_hardening", "cubic_softening", "quadratic_damping", "coulomb_friction"]
CFG = {"candidates": ["logreg", "extra_trees"], "folds": 3, "seeds": 3, "extra_trees": {"n_estimators": 20}}


@pytest.fixture(scope="module")
def feats():
    lin = synthetic_linearity(IDS, n_params=6, levels=8, seed=1)
    pid = lin[["model", "param_id"]].drop_duplicates()
    rank = pid.groupby("model").cumcount()
    test = set(zip(pid["model"][rank >= 4], pid["param_id"][rank >= 4]))
    lin["split"] = ["test" if (m, p) in test else "train" for m, p in zip(lin["model"], lin["param_id"])]
    key = dict(zip(zip(pid["model"], pid["param_id"]), rank))
    lin["grid_strength"] = [
        int(key[(m, p)] % 2) if s == "train" else -1
        for m, p, s in zip(lin["model"], lin["param_id"], lin["split"])
    ]
    f = F.build_features(lin, {"noise": [0.0, 0.02], "n_levels": [4, 8], "replicates": 1}, seed=2)
    return f.drop(columns=[F.GROUP_COLUMN])


def test_test_rows_are_predicted_never_trained_on(feats):
    pred, bundle = C.fit_evaluate(feats, CFG, seed=7)
    sp = pred["split"]
    assert set(sp) == {"train", "test", "strength_out"}
    n_test = int((F.usable(feats)["split"] == "test").sum())
    assert int((sp == "test").sum()) == n_test
    assert all(bundle.methods[m].cv_scores["n_test_rows"] > 0 for m in bundle.methods)
    # scrambling every test feature changes neither the CV predictions nor the model
    g = feats.copy()
    fc = F.feature_columns(g)
    rng = np.random.default_rng(0)
    te = g["split"] == "test"
    g.loc[te, fc] = rng.permutation(g.loc[te, fc].to_numpy())
    pred2, bundle2 = C.fit_evaluate(g, CFG, seed=7)
    a = pred[sp != "test"].reset_index(drop=True)
    b = pred2[pred2["split"] != "test"].reset_index(drop=True)
    pd.testing.assert_frame_equal(a, b)
    for m in bundle.methods:
        s1, s2 = bundle.methods[m].cv_scores, bundle2.methods[m].cv_scores
        assert s1["chosen"] == s2["chosen"]
        for name in s1["candidates"]:
            assert s1["candidates"][name]["balanced_accuracy"] == s2["candidates"][name]["balanced_accuracy"]
    # seeds on the test rows: one prediction column per seed
    assert {"pred_seed1", "pred_seed2"} <= set(pred.columns)
    assert pred.loc[sp == "test", "pred_seed1"].notna().all()
    ev = C.evaluation_rows(pred)
    assert (ev["split"] == "test").all() and len(ev) == n_test


def test_strength_out_predicts_each_rank_from_the_others(feats):
    pred, _ = C.fit_evaluate(feats, CFG, seed=7)
    so = pred[pred["split"] == "strength_out"]
    tr = feats[(feats["split"] == "train") & (feats["exclude_reason"] == "")]
    assert sorted(so["held_strength"].unique()) == [0, 1]
    assert len(so) == len(tr)


def test_validation_table_counts_each_split():
    rows = []
    for split, hs, right in (
        ("test", -1, 3),
        ("train", -1, 2),
        ("strength_out", 0, 1),
        ("strength_out", 1, 4),
    ):
        for i in range(4):
            rows.append(
                dict(
                    method="hb",
                    model="cubic_hardening",
                    param_id=f"{split}{hs}{i}",
                    design="onset",
                    noise=0.01,
                    n_levels=10,
                    replicate=0,
                    sweep="",
                    true="cubic_hardening",
                    pred="cubic_hardening" if i < right else "linear",
                    split=split,
                    held_strength=hs,
                    stiffness="cubic_hardening",
                    damping="viscous",
                )
            )
    v = validation.validation_table(pd.DataFrame(rows), {"noise": 0.01, "n_levels": 10, "design": "all"})
    r = v.iloc[0]
    assert (r["recall_test"], r["recall_cv"], r["recall_strength0"], r["recall_strength1"]) == (
        0.75,
        0.5,
        0.25,
        1.0,
    )
    assert r["recall_extrapolation"] == 0.25 and r["recall_n_test"] == 4


# --------------------------------------------------------------------------
# the quick study: the table is the test set's, and obsstudy classify agrees with it
# --------------------------------------------------------------------------


@pytest.mark.slow
def test_quick_study_measures_the_table_on_the_test_set(quick_results):
    pred = pd.read_parquet(quick_results / "predictions.parquet")
    lin = pd.read_parquet(quick_results / "linearity")
    assert set(lin["split"]) == {"train", "test"}
    assert (lin.loc[lin["split"] == "test", "grid_strength"] == -1).all()
    tab = pd.read_csv(quick_results / "observability.csv")
    val = pd.read_csv(quick_results / "validation.csv")
    # recall_n of the table = clusters of the test set (3 sets per model in the quick study)
    m = tab.merge(val, on=["method", "model"])
    np.testing.assert_array_equal(m["recall_n"], m["recall_n_test"])
    assert (m["recall_n_test"] <= 3).all() and (m["recall_n_test"] >= 1).all()
    np.testing.assert_allclose(m["recall_class_cv"], m["recall_cv"], equal_nan=True)
    assert set(pred["split"]) == {"train", "test", "strength_out"}
    # no test parameter set is a training one
    tr = set(pred.loc[pred["split"] == "train", "param_id"])
    assert not tr & set(pred.loc[pred["split"] == "test", "param_id"])


@pytest.mark.slow
def test_obsstudy_classify_ranks_test_curves_as_the_study(quick_results):
    """A test-set curve written as a measured CSV and classified with the study's saved
    classifier (what `obsstudy classify` does) gets the study's prediction for it."""
    from obsstudy.learn import measured as Mz

    pred = pd.read_parquet(quick_results / "predictions.parquet")
    lmax = int(pred["n_levels"].max())
    t = pred[
        (pred["split"] == "test")
        & (pred["noise"] == 0)
        & (pred["n_levels"] == lmax)
        & (pred["method"] == "hb")
    ]
    lin = pd.read_parquet(quick_results / "linearity")
    checked = 0
    for r in t.drop_duplicates(["model", "param_id"]).itertuples(index=False):
        rows = lin[(lin["model"] == r.model) & (lin["param_id"] == r.param_id) & (lin["method"] == "hb")]
        rows = rows[(rows["design"] == r.design) & (rows["status"] == "ok")]  # the curve a tester sees
        plot = rows.sort_values("level")[["p_amp", "u_amp", "f_res"]].reset_index(drop=True)
        res = Mz.classify_measured(plot, quick_results / "model", top=3)
        assert res["method"] == "hb"
        assert res["ranking"][0]["model"] == r.pred, (r.model, r.param_id)
        checked += 1
    assert checked >= 10
