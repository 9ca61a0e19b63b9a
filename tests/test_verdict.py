"""Honest verdicts: duplicates, CV groups, equivalence classes, trials, clustered
intervals, calibrated detection, seed majority (obsstudy.learn.duplicates,
trials, detection, observability)."""

import itertools

import numpy as np
import pandas as pd
import pytest

from obsstudy.learn import classify as C
from obsstudy.learn import detection as DT
from obsstudy.learn import duplicates as D
from obsstudy.learn import features as F
from obsstudy.learn import observability as O
from obsstudy.learn import techniques
from obsstudy.learn import trials as T
from synthetic import synthetic_linearity

CQ = "cubic_hardening+quadratic_damping"


@pytest.fixture(scope="module")
def lin():
    # linear and bilinear: positively homogeneous laws, one normalised curve each and the same
    # one (bilinear's normalised plots are exactly linear); the combination CQ: 3 distinct
    # (synthetic force designs follow u_ref: a single cubic law is scale-invariant there too)
    return synthetic_linearity(["linear", "bilinear", CQ], n_params=3, levels=6, seed=3)


@pytest.fixture(scope="module")
def exp(lin):
    return D.analyse(lin)


def test_duplicate_counts(exp):
    t = D.duplicate_table(exp).set_index(["model", "method", "design"]).sort_index()
    assert (t["n_curves"] == 3).all()
    assert (t.loc["linear", "n_distinct"] == 1).all()
    assert (t.loc["bilinear", "n_distinct"] == 1).all()
    assert (t.loc[CQ, "n_distinct"] == 3).all()
    # linear and bilinear experiments of a method and design are one duplicate set (the
    # synthetic designs span 10x and 20x in force: two different normalised curves)
    for _, d in exp[exp["model"].isin(["linear", "bilinear"])].groupby(["method", "design"]):
        assert d["dup_set"].nunique() == 1
    assert exp[exp["model"] == "linear"].groupby("method")["dup_set"].nunique().eq(2).all()


def test_duplicate_tolerance(lin):
    # a copy of one linear parameter set, perturbed: 1e-9 relative is a numerical
    # fingerprint (duplicate), 1e-4 relative a different curve
    one = lin[(lin["model"] == CQ) & (lin["grid_point"] == 0)]
    parts = [one]
    for i, eps in enumerate((1e-9, 1e-4)):
        c = one.copy()
        c["param_id"] = f"copy{i}"
        c["u_amp"] = c["u_amp"] * (1 + eps * np.sin(np.arange(len(c))))
        parts.append(c)
    e = D.analyse(pd.concat(parts, ignore_index=True))
    for _, d in e.groupby(["method", "design"]):
        s = d.set_index("param_id")["dup_set"]
        orig = s.drop(["copy0", "copy1"]).item()
        assert s["copy0"] == orig
        assert s["copy1"] != orig


def test_equivalence_found_for_constructed_pair(exp):
    eq = D.equivalence_table(exp).set_index(["method", "label"])
    for m in ("hb", "time"):
        assert eq.loc[(m, "bilinear"), "equivalence_class"] == "linear"
        assert eq.loc[(m, "linear"), "members"] == "linear;bilinear"
        assert eq.loc[(m, "bilinear"), "indistinguishable_from"] == "linear"
        assert eq.loc[(m, "bilinear"), "duplicated_share"] == 1.0
        assert eq.loc[(m, CQ), "members"] == CQ
        assert eq.loc[(m, CQ), "indistinguishable_from"] == ""
    # share: 2 of 3 bilinear experiments duplicated -> not at 0.9, yes at 0.6
    e2 = exp.copy()
    m = (e2["model"] == "bilinear") & (
        e2["param_id"] == e2.loc[e2["model"] == "bilinear", "param_id"].iloc[0]
    )
    e2.loc[m, "dup_set"] = -1  # make one bilinear parameter set distinct
    assert D.duplicated_share(e2, "hb").loc["bilinear", "linear"] == pytest.approx(2 / 3)
    eq9 = D.equivalence_table(e2, 0.9).set_index(["method", "label"])
    # linear -> bilinear still 100 %: the relation is made symmetric
    assert eq9.loc[("hb", "bilinear"), "equivalence_class"] == "linear"
    assert eq9.loc[("hb", "bilinear"), "indistinguishable_from"] == ""
    assert eq9.loc[("hb", "linear"), "indistinguishable_from"] == "bilinear"


def test_cv_groups_never_split_a_duplicate_set(lin, exp):
    feats = F.build_features(lin, {"noise": [0.0, 0.02], "n_levels": [4, 6]}, seed=1)
    g = D.cv_groups(exp)
    # linear and bilinear parameter sets (all duplicates) form one group per method
    for _, d in g[g["model"].isin(["linear", "bilinear"])].groupby("method"):
        assert d["cv_group"].nunique() == 1
    assert g[g["model"] == CQ].groupby("method")["cv_group"].nunique().eq(3).all()
    # leakage: the folds of the classifier's CV keep every duplicate set in one fold
    use = F.usable(feats)
    for _, d in use.groupby("method"):
        fold = C.group_folds(d["model"], d[F.GROUP_COLUMN], 2, seed=5)
        m = d.assign(fold=fold).merge(exp[["model", "param_id", "design", "method", "dup_set"]])
        assert len(m) == len(d)
        assert m.groupby("dup_set")["fold"].nunique().max() == 1
        assert m.groupby(F.GROUP_COLUMN)["fold"].nunique().max() == 1


def test_fit_evaluate_uses_cv_groups_and_repeats_seeds(lin):
    feats = F.build_features(lin, {"noise": [0.0, 0.02], "n_levels": [4, 6], "replicates": 2}, seed=1)
    cfg = {"candidates": ["logreg"], "folds": 2, "seeds": 3, "logreg": {"max_iter": 50}}
    pred, bundle = C.fit_evaluate(feats, cfg, seed=4)
    assert [c for c in pred if c.startswith(C.SEED_PRED_PREFIX)] == ["pred_seed1", "pred_seed2"]
    assert pred.groupby(["method", F.GROUP_COLUMN])["fold"].nunique().max() == 1
    for mm in bundle.methods.values():
        assert mm.cv_scores["group_column"] == F.GROUP_COLUMN and mm.cv_scores["seeds"] == 3
        # groups: linear+bilinear (one per design) and CQ's 3 parameter sets
        assert mm.cv_scores["n_groups"] == 4
    again, _ = C.fit_evaluate(feats.sample(frac=1.0, random_state=0), cfg, seed=4)
    pd.testing.assert_frame_equal(pred, again)  # independent of row order, seeds included


def test_u_mean_is_not_a_plot_feature(lin):
    """The offset is a measurement of its own (technique 'offset'), not a feature of the plots."""
    assert not any("mean" in f and "dev" not in f for f in F.FEATURES)
    a = F.build_features(lin, {"noise": [0.02], "n_levels": [6]}, seed=1)
    b = F.build_features(lin.assign(u_mean=123.0), {"noise": [0.02], "n_levels": [6]}, seed=1)
    plot = [c for c in a if c not in techniques.OFFSET_FEATURES]
    pd.testing.assert_frame_equal(a[plot], b[plot])
    hb = (a["method"] == "hb") & (a["exclude_reason"] == "")
    assert not np.allclose(a.loc[hb, "feat_o_top"], b.loc[hb, "feat_o_top"])


def test_cluster_bootstrap_against_enumeration():
    # clusters with k/n = 1/2, 2/2, 2/2: the 27 equally likely ordered resamples give
    # recall 0.5 (1/27), 2/3 (6/27), 5/6 (12/27), 1 (8/27); CDF 0.037, 0.259, 0.704, 1
    k, n = np.array([1, 2, 2]), np.array([2, 2, 2])
    vals = [sum(k[list(c)]) / sum(n[list(c)]) for c in itertools.product(range(3), repeat=3)]
    assert np.mean(np.isclose(vals, 0.5)) == pytest.approx(1 / 27)
    lo, hi = T.cluster_bootstrap(k, n, 0.95, 2000, seed=1)
    assert (lo, hi) == (0.5, 1.0)  # the 2.5 % / 97.5 % quantiles of the enumeration
    lo80, hi80 = T.cluster_bootstrap(k, n, 0.60, 2000, seed=1)
    assert (lo80, hi80) == (pytest.approx(2 / 3), 1.0)  # 20 % quantile: CDF(0.5) < 0.2 < CDF(2/3)
    # envelope with Wilson at n = 3 clusters, p = 5/6
    wlo, whi = O.wilson(2.5, 3)
    assert T.recall_interval(k, n) == (pytest.approx(min(wlo, 0.5)), 1.0, 3)
    # every cluster right: bootstrap collapses to [1, 1], Wilson(3, 3) does not
    blo, bhi = T.cluster_bootstrap([2, 2, 2], [2, 2, 2])
    assert (blo, bhi) == (1.0, 1.0)
    lo, hi, m = T.recall_interval([2, 2, 2], [2, 2, 2])
    assert lo == pytest.approx(O.wilson(3, 3)[0]) == pytest.approx(0.43850, abs=1e-5) and m == 3


def _pred_rows(model, param_id, sweeps, preds, method="time", design="d", replicate=0, cv_group=None):
    s, d = C.families(model)
    return [
        dict(
            model=model,
            stiffness=s,
            damping=d,
            param_id=param_id,
            design=design,
            method=method,
            sweep=sw,
            noise=0.0,
            n_levels=5,
            replicate=replicate,
            cv_group=cv_group or param_id,
            true=model,
            pred=p,
            pred_stiffness=C.families(p)[0],
            pred_damping=C.families(p)[1],
        )
        for sw, p in zip(sweeps, preds)
    ]


def test_up_and_down_count_once_both_must_be_right():
    rows = []
    rows += _pred_rows("cubic_hardening", "a", ["up", "down"], ["cubic_hardening"] * 2)
    rows += _pred_rows("cubic_hardening", "b", ["up", "down"], ["cubic_hardening", "linear"])
    rows += _pred_rows("linear", "c", ["up", "down"], ["linear"] * 2)
    tr = T.trials(pd.DataFrame(rows))
    assert len(tr) == 3 and (tr["n_sweeps"] == 2).all()
    st = T.label_stats(tr).set_index("model")
    assert st.loc["cubic_hardening", "n_trials"] == 2 and st.loc["cubic_hardening", "n_curves"] == 4
    assert st.loc["cubic_hardening", "recall"] == 0.5  # b: down sweep wrong -> ambiguous
    assert st.loc["linear", "precision"] == 1.0  # the ambiguous trial is no 'linear' prediction
    assert st.loc["cubic_hardening", "recall_n"] == 2


def test_clusters_follow_cv_groups():
    # 4 parameter sets of one duplicate group: one cluster, Wilson with n = 1
    rows = []
    for i in range(4):
        rows += _pred_rows(
            "clearance", f"p{i}", ["phase_resonance"], ["clearance"], method="hb", cv_group="g"
        )
    st = T.label_stats(T.trials(pd.DataFrame(rows))).iloc[0]
    assert (st["n_trials"], st["recall_n"]) == (4, 1)
    assert st["recall_lo"] == pytest.approx(O.wilson(1, 1)[0])  # 0.2065
    assert O.apply_rule(pd.DataFrame([st]), {}).item() == "not possible"


def test_seed_majority_and_flips():
    rows = []
    for i in range(12):
        rows += _pred_rows("cubic_hardening", f"h{i}", ["phase_resonance"], ["cubic_hardening"], method="hb")
        rows += _pred_rows("linear", f"l{i}", ["phase_resonance"], ["linear"], method="hb")
    p = pd.DataFrame(rows)
    h = (p["model"] == "cubic_hardening").to_numpy()
    # seeds 1, 2: half the cubic trials called linear (not possible); seeds 3, 4: all right
    for s in (1, 2, 3, 4):
        p[f"pred_seed{s}"] = p["pred"]
        if s <= 2:
            p.loc[h & (np.arange(len(p)) % 4 == 0), f"pred_seed{s}"] = "linear"
    assert T.seed_columns(p) == ["pred", "pred_seed1", "pred_seed2", "pred_seed3", "pred_seed4"]
    t = O.build_table(p, None, {}).set_index("model")
    r = t.loc["cubic_hardening"]
    assert (r["n_seeds"], r["n_seeds_possible"], bool(r["verdict_flips"])) == (5, 3, True)
    assert r["verdict"] == "possible"  # 3 of 5
    p.loc[h & (np.arange(len(p)) % 4 == 0), "pred_seed3"] = "linear"
    r = O.build_table(p, None, {}).set_index("model").loc["cubic_hardening"]
    assert (r["n_seeds_possible"], r["verdict"]) == (2, "not possible")


def test_class_verdict_merges_predictions_within_class():
    rows = []
    for i in range(12):
        pl = "linear" if i % 2 else "bilinear"
        rows += _pred_rows("bilinear", f"b{i}", ["phase_resonance"], [pl], method="hb")
        rows += _pred_rows("linear", f"l{i}", ["phase_resonance"], [pl], method="hb")
        rows += _pred_rows("cubic_hardening", f"h{i}", ["phase_resonance"], ["cubic_hardening"], method="hb")
    eq = pd.DataFrame(
        [
            dict(method="hb", label=a, equivalence_class=c, members=m, indistinguishable_from=i)
            for a, c, m, i in (
                ("linear", "linear", "linear;bilinear", "bilinear"),
                ("bilinear", "linear", "linear;bilinear", "linear"),
                ("cubic_hardening", "cubic_hardening", "cubic_hardening", ""),
            )
        ]
    )
    t = O.build_table(pd.DataFrame(rows), None, {}, equivalence=eq).set_index("model")
    b = t.loc["bilinear"]
    assert b["recall"] == 0.5 and b["verdict"] == "not possible"
    assert (b["recall_class"], b["precision_class"]) == (1.0, 1.0)
    assert b["recall_class_lo"] == pytest.approx(O.wilson(12, 12)[0])
    assert (b["equivalence_class"], b["indistinguishable_from"]) == ("linear", "linear")
    # the class of linear needs no detection (as linear itself): its recall and precision decide
    assert b["verdict_class"] == "possible"
    assert t.loc["cubic_hardening", "verdict_class"] == t.loc["cubic_hardening", "verdict"] == "possible"


def test_calibrated_detection_false_alarm_on_fresh_linear_curves():
    lin2 = synthetic_linearity(["linear", "cubic_hardening"], n_params=2, levels=7, seed=4, methods=("hb",))
    cfg_f = {"noise": [0.02], "n_levels": [7], "freq_noise_ratio": 0.1}
    power, cal = DT.detection_table(
        lin2, cfg_f, seed=9, n_levels=7, cfg_verdict={"calibration_trials": 2000, "detection_replicates": 600}
    )
    c = cal.iloc[0]
    assert c["n_calibration"] >= 2000 and c["calibration_false_alarm"] <= 0.05
    p = power[power["design"] == "all"].set_index("model")
    n = p.loc["linear", "n_trials"]
    assert n == 2 * 2 * 600  # parameter sets x designs x replicates
    fa = p.loc["linear", "detect_power"]  # false alarms on draws the calibration did not see
    sd = np.sqrt(0.05 * 0.95 / n + 0.05 * 0.95 / c["n_calibration"])
    assert abs(fa - 0.05) < 4 * sd, (fa, sd)
    assert p.loc["cubic_hardening", "detect_power"] >= 0.99  # a strong nonlinearity
    # per design rows sum to the pooled one
    per = power[power["design"] != "all"].groupby("model")["n_detected"].sum()
    assert (per == p["n_detected"]).all()


def test_detection_statistic_by_hand():
    # ln(u/p) = [0, 0, ln 2]: std sqrt(2/9) ln 2; ln f constant -> 0
    sp = DT.sweep_spreads([[1.0, 2.0, 4.0]], [[1.0, 2.0, 8.0]], [[3.0, 3.0, 3.0]])
    np.testing.assert_allclose(sp, [[np.sqrt(2 / 9) * np.log(2), 0.0]], atol=1e-15)
    st = DT.trial_statistic(
        np.array([[1.0, 2.0], [3.0, 0.5], [0.2, 0.1]]), np.array([1.0, 1.0]), np.array([0, 0, 1])
    )
    np.testing.assert_allclose(st, [3.0, 0.2])
    assert DT.calibrate(np.arange(1.0, 101.0), 0.05) == 96.0  # 95 % quantile, 'higher'


def test_single_group_label_is_trained_never_tested():
    """A label with one duplicate group (e.g. linear: one distinct normalised curve)
    stays in every training fold and gets no held-out prediction; others are split."""
    from obsstudy.learn.classify import group_folds, train_only_groups

    y = np.array(["linear"] * 6 + ["cubic"] * 6 + ["coulomb"] * 6)
    groups = np.array(["g0"] * 6 + [f"c{i // 2}" for i in range(6)] + [f"f{i // 2}" for i in range(6)])
    assert train_only_groups(y, groups) == {"g0"}
    fold = group_folds(y, groups, 3, seed=1)
    assert np.all(fold[:6] == -1)
    assert set(fold[6:]) == {0, 1, 2}
    # a group shared with a single-group label is never held out either
    y2 = np.array(["linear", "linear", "bilinear", "cubic", "cubic", "cubic", "cubic"])
    g2 = np.array(["a", "a", "a", "b", "b", "c", "d"])
    assert train_only_groups(y2, g2) == {"a"}
