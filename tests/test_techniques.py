"""Techniques beyond the linearity plot (obsstudy.learn.techniques, technique_tables).

The measurements' features are dimensionless and scale-invariant, zero for
a linear system, available by method (never by label), drawn from noise
streams of their own (the plot features do not change), and each technique's
classifier sees exactly the plot's features and its own.
"""

import numpy as np
import pandas as pd
import pytest

from obsstudy.learn import classify, technique_tables, techniques
from obsstudy.learn import features as fx
from obsstudy.study import config as study_config
from synthetic import synthetic_linearity

P = 32
PHI = 2 * np.pi * np.arange(P) / P


def _cycle(law, A=1.0, w=2 * np.pi * 5, c=0.02, uc=0.0, phase=0.3):
    """One harmonic cycle (u, v, r) of a restoring force r = law(u) + c v."""
    u = uc + A * np.sin(PHI - phase)
    v = A * w * np.cos(PHI - phase)
    return u, v, law(u) + c * v


def _cycles(*cyc):
    """(n, 2, 3, P) from (u, v, r) tuples: the same cycle at both levels."""
    a = np.stack([np.stack(x) for x in cyc])  # (n, 3, P)
    return np.stack([a, a], axis=1)


def test_schema_names_the_techniques():
    s = study_config.schema()["properties"]["techniques"]
    assert s["items"]["enum"] == list(techniques.TECHNIQUES)
    assert s["default"] == list(techniques.TECHNIQUES)


def test_availability_follows_the_method():
    assert techniques.groups("plot", "hb_paper") == ()
    assert techniques.groups("offset", "hb") == ("offset",)
    assert techniques.groups("offset", "hb_paper") is None
    assert techniques.groups("harmonics", "hb") is None
    assert techniques.groups("all", "hb") is None
    assert techniques.groups("all", "time") == techniques.MEASUREMENTS
    assert techniques.methods_of("force_state") == ("time",)
    cols = techniques.feature_columns("all", "time", fx.FEATURES)
    assert cols == list(fx.FEATURES) + list(techniques.all_features())
    with pytest.raises(ValueError, match="allowed: plot, offset"):
        techniques.groups("bispectrum", "time")


def test_force_state_features_linear_zero_and_scale_invariant():
    lin = _cycle(lambda u: 6000.0 * u)
    f0 = techniques.force_state_features(_cycles(lin))
    s_cols = [k for k in f0 if "_s_" in k]
    assert (
        max(abs(f0[k][0]) for k in s_cols) < 1e-6
    )  # measured 8e-8: the damper's c v interpolated along the branches
    # a viscous damper: the odd damping section c V y / R
    R = 6000.0 * 0.75 / 0.75
    V = 2 * np.pi * 5
    for y in techniques.DAMPING_Y:
        assert f0[f"feat_fs_hi_d_{round(100 * y)}"][0] == pytest.approx(0.02 * V * y / R, rel=2e-2)
    # cubic hardening: scale of u, of the force and the offset leave the features unchanged
    cub = _cycle(lambda u: 6000.0 * u + 3000.0 * u**3)
    f1 = techniques.force_state_features(_cycles(cub))
    k = 0.01
    cub_s = _cycle(lambda u: 1e3 * (6000.0 * (u / k) + 3000.0 * (u / k) ** 3), A=k, c=0.02 * 1e3 / k)
    f2 = techniques.force_state_features(_cycles(cub_s))
    for name in f1:
        assert f2[name][0] == pytest.approx(f1[name][0], abs=1e-9)
    # hardening: the section lies below its chord for x in (0, 0.75), above for x < 0
    assert f1["feat_fs_hi_s_p50"][0] < -0.01 and f1["feat_fs_hi_s_m50"][0] > 0.01


def test_offset_and_harmonic_features():
    y = np.array([[0.25, 0.5, 1.0]])
    o = np.array([[0.0, 0.01, 0.04]])
    f = techniques.offset_features(o, y)
    assert f["feat_o_top"][0] == pytest.approx(0.04)
    assert f["feat_o_maxabs"][0] == pytest.approx(0.04)
    assert f["feat_o_slope"][0] == pytest.approx(np.polyfit(y[0], o[0], 1)[0])
    h3 = np.array([[0.001, 0.004, 0.016]]) * np.exp(1j * np.pi)
    h = techniques.harmonic_features(np.zeros((1, 3), complex), h3, y)
    assert h["feat_h3_top"][0] == pytest.approx(0.016)
    assert h["feat_h3_cos"][0] == pytest.approx(-1.0)
    assert h["feat_h2_max"][0] == 0.0


@pytest.fixture(scope="module")
def linearity():
    lin = synthetic_linearity(["linear", "cubic_hardening", "cubic_softening"], n_params=4, seed=3)
    rng = np.random.default_rng(0)
    # measurements: a cubic's 3rd harmonic grows with u^2, its sign gives the phase
    t = lin["method"] == "time"
    knl = {"linear": 0.0, "cubic_hardening": 1.0, "cubic_softening": -1.0}
    s = lin["model"].map(knl).to_numpy(float)
    lin["h2"] = np.where(t, 1e-4 * rng.random(len(lin)), np.nan)
    lin["h3"] = np.where(t, 0.02 * np.abs(s) * (lin["level"] + 1) / 10 + 1e-4, np.nan)
    lin["h2_phase"] = np.where(t, 0.0, np.nan)
    lin["h3_phase"] = np.where(t, np.where(s < 0, np.pi, 0.0), np.nan)
    return lin


def test_plot_features_do_not_change_with_the_measurements(linearity):
    cfg = {"noise": [0.0, 0.01], "n_levels": [4]}
    with_m = fx.build_features(linearity, cfg, seed=5)
    without = fx.build_features(linearity.drop(columns=["h2", "h3", "h2_phase", "h3_phase"]), cfg, seed=5)
    for c in fx.FEATURES:
        np.testing.assert_array_equal(with_m[c].to_numpy(), without[c].to_numpy())
    # the harmonics exist for time rows only; HB rows have NaN there
    hbrows = with_m["method"] != "time"
    ok = fx.usable(with_m)["exclude_reason"] == ""
    assert with_m.loc[hbrows, "feat_h3_top"].isna().all()
    assert with_m.loc[~hbrows & ok.reindex(with_m.index, fill_value=False), "feat_h3_top"].notna().all()
    # noise on the harmonics: a floor of noise * harmonic_noise_ratio
    n1 = with_m[(with_m["noise"] == 0.01) & ~hbrows & (with_m["model"] == "linear")]
    assert 1e-4 < n1["feat_h2_top"].median() < 3e-3


def test_technique_classifier_sees_plot_and_its_own_features(linearity):
    feats = fx.build_features(linearity, {"noise": [0.01], "n_levels": [4]}, seed=5)
    # scale-only parameter sets duplicate each other's normalised plots: one CV group per set here
    feats[fx.GROUP_COLUMN] = feats["param_id"]
    cfg = {"candidates": ["logreg"], "folds": 2, "seeds": 1}
    pred, bundle = classify.fit_evaluate(feats, cfg, seed=1, technique="harmonics")
    assert bundle.technique == "harmonics"
    assert sorted(bundle.methods) == ["time"]
    assert bundle.methods["time"].features == list(fx.FEATURES) + list(techniques.HARMONIC_FEATURES)
    assert set(pred["method"]) == {"time"}
    _, plot = classify.fit_evaluate(feats, cfg, seed=1)
    assert plot.technique == "plot" and all(mm.features == list(fx.FEATURES) for mm in plot.methods.values())


def _summary_input():
    base = dict(
        stiffness="x", damping="none", n_trials=9, recall_n=9, recall=0.9, recall_lo=0.6, recall_hi=1.0
    )
    base.update(precision=0.9, detectability=1.0, confused_with="", confused_share=0.0)
    base.update(n_seeds=5, n_seeds_possible=5, verdict_flips=False)
    t_plot = pd.DataFrame(
        [
            dict(base, method="hb", model="clearance", verdict="not possible"),
            dict(base, method="hb", model="offcenter_clearance", verdict="not possible"),
        ]
    )
    t_off = t_plot.assign(verdict="possible")
    equiv = pd.DataFrame(
        {
            "method": ["hb", "hb"],
            "label": ["clearance", "offcenter_clearance"],
            "equivalence_class": ["clearance|offcenter_clearance"] * 2,
        }
    )
    return {"plot": t_plot, "offset": t_off, "harmonics": t_plot.iloc[:0]}, equiv


def test_summary_first_technique_and_split():
    tables, equiv = _summary_input()
    s = technique_tables.summary_table(tables, equiv)
    assert list(s.columns) == list(technique_tables.SUMMARY_COLUMNS)
    assert set(s.loc[s["technique"] == "harmonics", "verdict"]) == {technique_tables.NOT_AVAILABLE}
    first = technique_tables.first_technique(s)
    assert list(first["first_technique"]) == ["offset", "offset"]
    sp = technique_tables.split_table(s)
    assert sp.set_index("technique")["split"].to_dict() == {"offset": True, "plot": False}
