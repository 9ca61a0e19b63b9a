"""Verdict rule, Wilson interval, confusion matrices, writers and figures."""

import numpy as np
import pandas as pd
import pytest

from conftest import ROOT
from obsstudy import plots
from obsstudy.learn import classify as C
from obsstudy.learn import exclusions as X
from obsstudy.learn import observability as O
from obsstudy.learn import report_md

PAPER = ROOT / "workflow" / "resources" / "paper_table2.csv"


def _pred(spec, method="hb", noise=0.0, n_levels=10, design="d"):
    """Predictions from {true: [(pred, count), ...]}; one parameter set (one trial) per curve."""
    rows = []
    for true, outs in spec.items():
        s, d = C.families(true)
        i = 0
        for pred, n in outs:
            ps, pd_ = C.families(pred)
            for _ in range(n):
                rows.append(
                    dict(
                        model=true,
                        stiffness=s,
                        damping=d,
                        param_id=f"{true}-{i}",
                        design=design,
                        method=method,
                        sweep="phase_resonance",
                        noise=noise,
                        n_levels=n_levels,
                        replicate=0,
                        true=true,
                        pred=pred,
                        pred_stiffness=ps,
                        pred_damping=pd_,
                        fold=0,
                        classifier="x",
                    )
                )
                i += 1
    return pd.DataFrame(rows)


SPEC = {
    "linear": [("linear", 9), ("cubic_hardening", 1)],
    "cubic_hardening": [("cubic_hardening", 20)],
    "bilinear": [("bilinear", 8), ("linear", 2)],  # 80 %, not detected enough
    "clearance": [("clearance", 6), ("offcenter_clearance", 4)],  # recall 0.6 -> lo < 0.5
    "offcenter_clearance": [("offcenter_clearance", 30)],
    "cubic_hardening+quadratic_damping": [
        ("cubic_hardening", 7),
        ("linear", 1),
        ("cubic_hardening+quadratic_damping", 2),
    ],
}


def test_wilson_hand_computed():
    # k = 8, n = 10, z = 1.959964: centre (0.8 + z^2/20)/(1 + z^2/10) = 0.71674,
    # half z sqrt(0.016 + z^2/400)/(1 + z^2/10) = 0.22658
    lo, hi = O.wilson(8, 10)
    assert lo == pytest.approx(0.49016, abs=1e-5)
    assert hi == pytest.approx(0.94332, abs=1e-5)
    lo, hi = O.wilson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.27753, abs=1e-5)
    lo, hi = O.wilson(10, 10)
    assert hi == 1.0 and lo == pytest.approx(0.72247, abs=1e-5)
    assert np.isnan(O.wilson(0, 0)[0])
    lo99, hi99 = O.wilson(8, 10, confidence=0.99)
    assert lo99 < 0.49016 and hi99 > 0.94332


def test_verdict_rule():
    t = O.build_table(_pred(SPEC), PAPER, {}).set_index("model")
    assert list(t.index) == C.label_order(SPEC)
    # linear: recall 0.9, false alarm 0.1
    assert t.loc["linear", "recall"] == pytest.approx(0.9)
    assert t.loc["linear", "detectability"] == pytest.approx(0.1)
    assert t.loc["linear", "verdict"] == "possible"  # Wilson lo(9/10) = 0.596
    assert t.loc["cubic_hardening", "verdict"] == "possible"
    assert t.loc["cubic_hardening", "recall_lo"] == pytest.approx(O.wilson(20, 20)[0])
    # bilinear: recall 0.8 (lo 0.49 < 0.5) and detectability 0.8 < 0.9
    b = t.loc["bilinear"]
    assert (b["recall"], b["detectability"]) == (pytest.approx(0.8), pytest.approx(0.8))
    assert b["recall_lo"] == pytest.approx(0.49016, abs=1e-5)
    assert b["verdict"] == "not possible"
    assert b["confused_with"] == "linear" and b["confused_share"] == pytest.approx(0.2)
    assert b["paper_verdict"] == "not possible" and bool(b["agreement"])
    c = t.loc["clearance"]
    assert c["verdict"] == "not possible" and c["confused_with"] == "offcenter_clearance"
    assert c["paper_verdict"] == "possible" and not bool(c["agreement"])
    o = t.loc["offcenter_clearance"]
    assert o["precision"] == pytest.approx(30 / 34)
    assert o["verdict"] == "possible" and not bool(o["agreement"])
    cq = t.loc["cubic_hardening+quadratic_damping"]
    assert cq["verdict"] == "not possible" and bool(cq["agreement"])
    assert cq["recall_stiffness"] == pytest.approx(0.9)  # 9 of 10 have the cubic host
    assert cq["recall_damping"] == pytest.approx(0.2)
    assert t.loc["cubic_hardening", "precision"] == pytest.approx(20 / 28)
    assert pd.isna(t.loc["linear", "paper_verdict"]) and pd.isna(t.loc["linear", "agreement"])


def test_sink_class_is_not_observable():
    # HB cannot tell bilinear from linear: a classifier that calls every flat
    # curve "bilinear" has perfect bilinear recall but precision 1/3
    spec = {"linear": [("bilinear", 10)], "bilinear": [("bilinear", 5)]}
    t = O.build_table(_pred(spec), PAPER, {}).set_index("model")
    assert t.loc["bilinear", "recall"] == 1.0
    assert t.loc["bilinear", "recall_lo"] >= 0.5
    assert t.loc["bilinear", "precision"] == pytest.approx(1 / 3)
    assert t.loc["bilinear", "verdict"] == "not possible"
    assert t.loc["linear", "verdict"] == "not possible"
    assert np.isnan(t.loc["linear", "precision"])  # never predicted
    t = O.build_table(_pred(spec), PAPER, {"precision": 0.3}).set_index("model")
    assert t.loc["bilinear", "verdict"] == "possible"


def test_thresholds_are_configurable():
    t = O.build_table(_pred(SPEC), PAPER, {"recall_lower": 0.4, "detectability": 0.75})
    t = t.set_index("model")
    assert t.loc["bilinear", "verdict"] == "possible"  # lo 0.49 >= 0.4, det 0.8 >= 0.75
    assert t.loc["clearance", "verdict"] == "not possible"  # lo(6/10) = 0.31


def test_reference_condition_and_trends():
    p = pd.concat(
        [
            _pred(SPEC, noise=0.0, n_levels=10),
            _pred(SPEC, noise=0.0, n_levels=4),
            _pred({k: [(k, sum(n for _, n in v))] for k, v in SPEC.items()}, noise=0.05, n_levels=10),
            _pred(SPEC, method="time"),
        ],
        ignore_index=True,
    )
    cond = O.reference_condition(p, {})
    assert cond["noise"] == 0.0 and cond["n_levels"] == 10 and cond["design"] == "all"
    t = O.build_table(p, PAPER, {})
    assert set(t["method"]) == {"hb", "time"}
    assert (t.groupby("method").size() == len(SPEC)).all()
    assert (t["n_curves"] > 0).all()
    t5 = O.build_table(p, PAPER, {"noise": 0.05}).set_index("model")
    assert (t5.loc[t5.method == "hb", "recall"] == 1.0).all()
    tr = O.trend_table(p, {}, by="noise")
    hb = tr[tr.method == "hb"].set_index(["model", "noise"])
    assert hb.loc[("clearance", 0.0), "recall"] == pytest.approx(0.6)
    assert hb.loc[("clearance", 0.05), "recall"] == 1.0
    tl = O.trend_table(p, {}, by="n_levels")
    assert set(tl["n_levels"]) == {4, 10}
    with pytest.raises(ValueError):
        O.trend_table(p, {}, by="colour")


def test_verdict_by_design():
    p = pd.concat(
        [
            _pred({"coulomb_friction": [("coulomb_friction", 20)]}, design="low"),
            _pred({"coulomb_friction": [("linear", 20)]}, design="high"),
        ]
    )
    p["param_id"] = p["param_id"] + p["design"]
    t = O.build_table(p, PAPER, {})
    assert t["verdict_by_design"].item() == "high: 0/20 not possible; low: 20/20 possible"
    assert t["verdict"].item() == "not possible"  # pooled recall 0.5


@pytest.mark.parametrize("level", ["model", "stiffness", "damping"])
def test_confusion_rows_sum_to_one(level):
    p = _pred(SPEC)
    cm = O.confusion(p, level)
    np.testing.assert_allclose(cm.sum(axis=1).to_numpy(), 1.0)
    assert list(cm.columns) == C.label_order(cm.columns, level)
    assert list(cm.index) == C.label_order(cm.index, level)
    if level == "model":
        assert cm.loc["bilinear", "linear"] == pytest.approx(0.2)
        assert cm.loc["bilinear", "bilinear"] == pytest.approx(0.8)
    if level == "damping":
        assert list(cm.index) == ["viscous", "quadratic_damping"]
        assert cm.loc["quadratic_damping", "viscous"] == pytest.approx(0.8)
    with pytest.raises(ValueError):
        O.confusion(p, "colour")


def test_confusion_filters():
    p = pd.concat([_pred(SPEC), _pred({"linear": [("bilinear", 5)]}, method="time")])
    cm = O.confusion(p, "model", method="time")
    assert list(cm.index) == ["linear"] and cm.loc["linear", "bilinear"] == 1.0


def test_write_table_and_figures(tmp_path):
    p = pd.concat([_pred(SPEC, noise=0.0), _pred(SPEC, noise=0.02)], ignore_index=True)
    t = O.build_table(p, PAPER, {})
    trends = {"noise": O.trend_table(p, {}, "noise")}
    report_md.write_table(t, tmp_path / "a" / "obs.csv", tmp_path / "a" / "obs.md", trends)
    back = pd.read_csv(tmp_path / "a" / "obs.csv")
    assert len(back) == len(t) and "paper_verdict" in back
    md = (tmp_path / "a" / "obs.md").read_text()
    assert "| model |" in md and "paper" in md and "bilinear" in md and "Recall against noise" in md
    assert "**no**" in md  # a disagreement is highlighted
    cm = O.confusion(p, "model")
    f1 = plots.confusion_figure(cm, tmp_path / "f" / "cm.png", "test")
    f2 = plots.observability_trend(trends["noise"], tmp_path / "f" / "trend.png", "noise")
    for f in (f1, f2):
        assert f.exists() and f.stat().st_size > 5000
    assert not [q for q in (tmp_path / "f").iterdir() if q.name.endswith(".tmp")]


def test_confusion_figure_60_classes(tmp_path):
    from obsstudy.physics import models as M

    ids = list(M.ALL_IDS)
    rng = np.random.default_rng(0)
    a = rng.random((len(ids), len(ids))) ** 8 + 3 * np.eye(len(ids))
    cm = pd.DataFrame(a / a.sum(1, keepdims=True), index=ids, columns=ids)
    f = plots.confusion_figure(cm, tmp_path / "cm60.png", "60 classes")
    from matplotlib.image import imread

    h, w = imread(f).shape[:2]
    assert w > 1500 and h > 1500  # about 5.5 pt labels at 150 dpi


# --------------------------------------------------------------------------
# curves excluded from classification
# --------------------------------------------------------------------------


def _lin_rows(model, method, pid, statuses, sweep=None, extra_ok_root=False):
    """Linearity rows of one curve: level i has status statuses[i] (NaN values unless 'ok';
    'ok_nan' = status 'ok' with a NaN amplitude); p = u = 10^(i/4) [N, m], f = 1 Hz."""
    s, d = C.families(model)
    rows = []
    sweeps = [sweep] if sweep else (["phase_resonance"] if method == "hb" else ["up", "down"])
    for sw in sweeps:
        for lv, st in enumerate(statuses[sw] if isinstance(statuses, dict) else statuses):
            p = 10 ** (lv / 4)
            good = st == "ok"
            base = dict(
                model=model,
                stiffness=s,
                damping=d,
                param_id=pid,
                design="d",
                method=method,
                sweep=sw,
                level=lv,
                p_amp=p,
                jump=False,
            )
            if extra_ok_root:  # hb: a falling middle root next to the ok upper one
                rows.append(dict(base, branch=0, u_amp=0.5 * p, f_res=1.0, status="falling_branch"))
            rows.append(
                dict(
                    base,
                    branch=1 if extra_ok_root else 0,
                    u_amp=p if good else np.nan,
                    f_res=1.0 if good else np.nan,
                    status="ok" if st == "ok_nan" else st,
                )
            )
    return rows


def _excl_case():
    """Linearity, features and (perfect) predictions with excluded curves.

    time linear: 2 param sets, all ok. time coulomb_friction: C0 all ok; C1 up:
    levels 0-2 diverged, 3 band_edge; C1 down: 0-1 band_edge, 2 non_finite.
    hb cubic_hardening: levels 0-3 no_hb_solution, level 4 'ok' with NaN
    amplitude: every curve excluded. hb linear: a falling root beside the ok one.
    """
    from obsstudy.learn import features as F

    ok5 = ["ok"] * 5
    rows = (
        _lin_rows("linear", "time", "L0", ok5)
        + _lin_rows("linear", "time", "L1", ok5)
        + _lin_rows("coulomb_friction", "time", "C0", ok5)
        + _lin_rows(
            "coulomb_friction",
            "time",
            "C1",
            {
                "up": ["diverged"] * 3 + ["band_edge", "ok"],
                "down": ["band_edge"] * 2 + ["non_finite", "ok", "ok"],
            },
        )
        + _lin_rows("cubic_hardening", "hb", "H0", ["no_hb_solution"] * 4 + ["ok_nan"])
        + _lin_rows("linear", "hb", "L0", ok5, extra_ok_root=True)
    )
    lin = pd.DataFrame(rows)
    feats = F.build_features(lin, {"noise": [0.0], "n_levels": [3, 5, 7]}, seed=1)
    use = F.usable(feats)
    pred = use[list(F.KEY_COLUMNS)].copy()
    pred["true"] = pred["model"]
    pred["pred"] = pred["model"]
    pred["pred_stiffness"] = pred["stiffness"]
    pred["pred_damping"] = pred["damping"]
    pred["fold"] = 0
    pred["classifier"] = "x"
    return lin, feats, pred


def test_point_flags_and_causes():
    lin, feats, _ = _excl_case()
    pf = X.point_flags(lin)
    got = pf.groupby(["method", "model", "param_id", "sweep"])["flag"].apply(list).to_dict()
    assert got == {
        ("time", "coulomb_friction", "C1", "up"): ["diverged"] * 3 + ["band_edge"],
        ("time", "coulomb_friction", "C1", "down"): ["band_edge", "band_edge", "non_finite"],
        ("hb", "cubic_hardening", "H0", "phase_resonance"): ["no_hb_solution"] * 4 + ["non_finite"],
    }  # hb linear: the falling root does not flag a level that has an ok root
    assert (pf["L"] == 5).all()
    ex = X.exclusion_causes(feats, lin).set_index(["model", "param_id", "sweep", "n_levels"])
    assert ex.loc[("coulomb_friction", "C1", "up", 5), "cause"] == "diverged"  # 3 of 4
    assert ex.loc[("coulomb_friction", "C1", "down", 5), "cause"] == "band_edge"  # 2 of 3
    # 3 levels [0, 2, 4]: up 0, 2 diverged; down band_edge vs non_finite 1:1 -> more severe
    assert ex.loc[("coulomb_friction", "C1", "up", 3), "cause"] == "diverged"
    assert ex.loc[("coulomb_friction", "C1", "down", 3), "cause"] == "non_finite"
    assert ex.loc[("cubic_hardening", "H0", "phase_resonance", 5), "cause"] == "no_hb_solution"
    assert (ex.xs(7, level="n_levels")["cause"] == "n_levels_gt_levels").all()
    # without the linearity table the cause is the feature table's reason
    assert set(X.exclusion_causes(feats)["cause"]) == {"too_few_valid_levels", "n_levels_gt_levels"}


def test_table_counts_excluded_curves():
    lin, feats, pred = _excl_case()
    t = O.build_table(pred, PAPER, {}, features_df=feats, linearity_df=lin)
    t = t.set_index(["method", "model"])
    assert list(t.columns[7:13]) == list(X.EXCLUSION_COLUMNS)
    assert t["n_levels"].unique().tolist() == [5]  # largest n_levels with predictions
    c = t.loc[("time", "coulomb_friction")]
    assert (c["n_curves"], c["n_excluded"]) == (2, 2)
    assert c["excluded_reasons"] == "diverged: 1; band_edge: 1"
    # n_levels 3: 2 (diverged, non_finite), 5: 2 (diverged, band_edge), 7: 4 curves
    assert c["n_excluded_all"] == 8
    assert c["excluded_reasons_all"] == ("n_levels_gt_levels: 4; diverged: 2; non_finite: 1; band_edge: 1")
    assert c["n_flagged_points"] == 7
    assert c["flagged_points"] == "diverged: 3; band_edge: 3; non_finite: 1"
    lt = t.loc[("time", "linear")]
    assert (lt["n_curves"], lt["n_excluded"], lt["excluded_reasons"]) == (4, 0, "")
    assert (lt["n_excluded_all"], lt["n_flagged_points"]) == (4, 0)
    assert t.loc[("hb", "linear"), "n_flagged_points"] == 0
    # a model every curve of which was excluded still has its row
    h = t.loc[("hb", "cubic_hardening")]
    assert h["n_curves"] == 0 and h["n_param_sets"] == 1
    assert (h["n_excluded"], h["excluded_reasons"]) == (1, "no_hb_solution: 1")
    assert h["excluded_reasons_all"] == "no_hb_solution: 2; n_levels_gt_levels: 1"
    assert h["flagged_points"] == "no_hb_solution: 4; non_finite: 1"
    assert np.isnan(h["recall"]) and h["verdict"] == "not possible"
    assert h["stiffness"] == "cubic_hardening" and h["damping"] == "viscous"
    assert list(t.loc["hb"].index) == C.label_order(["linear", "cubic_hardening"])
    # without the feature table: unknown (<NA>), not 0
    t0 = O.build_table(pred, PAPER, {})
    assert t0["n_excluded"].isna().all() and (t0["excluded_reasons"] == "").all()
    # without the linearity table: the feature table's reasons
    t1 = O.build_table(pred, PAPER, {}, features_df=feats).set_index(["method", "model"])
    assert t1.loc[("time", "coulomb_friction"), "excluded_reasons"] == "too_few_valid_levels: 2"
    assert t1.loc[("time", "coulomb_friction"), "n_flagged_points"] == 0


def test_excluded_curves_in_csv_and_markdown(tmp_path):
    lin, feats, pred = _excl_case()
    t = O.build_table(pred, PAPER, {}, features_df=feats, linearity_df=lin)
    report_md.write_table(t, tmp_path / "obs.csv", tmp_path / "obs.md")
    back = pd.read_csv(tmp_path / "obs.csv", keep_default_na=False)
    assert list(back.columns) == list(t.columns)
    r = back[(back["method"] == "time") & (back["model"] == "coulomb_friction")].iloc[0]
    assert int(r["n_excluded"]) == 2 and r["excluded_reasons"] == "diverged: 1; band_edge: 1"
    md = (tmp_path / "obs.md").read_text()
    assert "| coulomb_friction | 2 | 2 (diverged: 1; band_edge: 1) |" in md
    sec = md[md.index("## Curves excluded from classification") :]
    assert (
        "| hb | cubic_hardening | 0 | 1 (no_hb_solution: 1) | "
        "3 (no_hb_solution: 2; n_levels_gt_levels: 1) | "
        "5 (no_hb_solution: 4; non_finite: 1) |"
    ) in sec
    # n_levels 7 > 5 levels: excluded at that condition only, no flagged point
    assert "| time | linear | 4 | 0 | 4 (n_levels_gt_levels: 4) | 0 |" in sec
    t2 = O.build_table(pred, PAPER, {}, features_df=feats[feats["n_levels"] < 7], linearity_df=lin)
    sec2 = report_md.to_markdown(t2).split("## Curves excluded from classification")[1]
    assert "| linear |" not in sec2 and "| coulomb_friction |" in sec2
    assert "(no curve classified)" in md
