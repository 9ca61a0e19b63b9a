"""Feature extraction from linearity plots (obsstudy.learn.features)."""

import numpy as np
import pandas as pd
import pytest

from obsstudy.learn import features as F
from obsstudy.learn import techniques
from synthetic import synthetic_linearity

CFG = {"noise": [0.0], "n_levels": [3, 4, 7, 10], "replicates": 1}


@pytest.fixture(scope="module")
def synth():
    ids = [
        "linear",
        "cubic_hardening",
        "cubic_softening",
        "coulomb_friction",
        "quadratic_damping",
        "piecewise_linear",
        "clearance",
    ]
    return synthetic_linearity(ids, n_params=3, levels=10, seed=3)


def _linear_table(k=6e3, m=1.5, c=0.8, levels=10, methods=("hb", "time")):
    """Closed form of the linear oscillator: f constant, u = p / (c W)."""
    W = np.sqrt(k / m)
    p = np.geomspace(0.1, 10.0, levels)
    rows = []
    for method in methods:
        for sweep in ("phase_resonance",) if method == "hb" else ("up", "down"):
            for lev, pa in enumerate(p):
                rows.append(
                    dict(
                        model="linear",
                        stiffness="linear",
                        damping="viscous",
                        param_id="lin0",
                        design="d",
                        method=method,
                        sweep=sweep,
                        branch=0,
                        level=lev,
                        p_amp=pa,
                        u_amp=pa / (c * W),
                        f_res=W / (2 * np.pi),
                        jump=False,
                        status="ok",
                    )
                )
    return pd.DataFrame(rows)


def test_select_levels():
    assert list(F.select_levels(10, 4)) == [0, 3, 6, 9]
    assert list(F.select_levels(10, 10)) == list(range(10))
    assert list(F.select_levels(7, 3)) == [0, 3, 6]
    for L in range(3, 15):
        for n in range(3, L + 1):
            s = F.select_levels(L, n)
            assert len(np.unique(s)) == n and s[0] == 0 and s[-1] == L - 1


def test_linear_system_has_reference_features():
    fe = F.build_features(_linear_table(), CFG, seed=0)
    assert (fe["exclude_reason"] == "").all()
    assert len(fe) == 3 * 4  # (hb + up + down) x n_levels
    for name, ref in F.LINEAR_REFERENCE.items():
        np.testing.assert_allclose(fe[name].to_numpy(), ref, atol=1e-12, err_msg=name)
    # flat f/f_max = 1 and u/u_max = p/p_max on the normalised plots
    pts = F.curve_points(_linear_table())
    for _, c in pts.groupby(["method", "sweep"]):
        np.testing.assert_allclose(c["f_res"] / c["f_res"].max(), 1.0, rtol=0, atol=1e-15)
        np.testing.assert_allclose(c["u_amp"] / c["u_amp"].max(), c["p_amp"] / c["p_amp"].max(), rtol=1e-14)


def test_synthetic_linear_model_matches_reference(synth):
    fe = F.usable(F.build_features(synth[synth.model == "linear"], CFG, seed=0))
    assert len(fe)
    for name, ref in F.LINEAR_REFERENCE.items():
        np.testing.assert_allclose(fe[name].to_numpy(), ref, atol=1e-9, err_msg=name)


@pytest.mark.parametrize("noise", [0.0, 0.02])
def test_invariant_to_force_and_amplitude_scale(synth, noise):
    cfg = {"noise": [noise], "n_levels": [4, 10], "replicates": 2}
    a = F.build_features(synth, cfg, seed=5)
    scaled = synth.assign(p_amp=synth.p_amp * 37.5, u_amp=synth.u_amp * 2.5e-4, f_res=synth.f_res * 3.0)
    b = F.build_features(scaled, cfg, seed=5)
    pd.testing.assert_frame_equal(a[list(F.KEY_COLUMNS)], b[list(F.KEY_COLUMNS)])
    for name in F.FEATURES:
        np.testing.assert_allclose(
            a[name].to_numpy(), b[name].to_numpy(), rtol=0, atol=1e-12, equal_nan=True, err_msg=name
        )


def test_row_order_does_not_matter(synth):
    cfg = {"noise": [0.0, 0.03], "n_levels": [4, 7], "replicates": 2}
    a = F.build_features(synth, cfg, seed=11)
    b = F.build_features(synth.sample(frac=1.0, random_state=1), cfg, seed=11)
    pd.testing.assert_frame_equal(a, b)
    c = F.build_features(synth, cfg, seed=12)
    noisy = a["noise"] > 0
    assert not np.allclose(a.loc[noisy, "feat_u_logslope"], c.loc[noisy, "feat_u_logslope"])


def test_output_schema_and_counts(synth):
    cfg = {"noise": [0.0, 0.01], "n_levels": [4, 7], "replicates": 3}
    fe = F.build_features(synth, cfg, seed=0)
    n_curves = synth.groupby(["model", "param_id", "design", "method", "sweep"]).ngroups
    # noise 0: one replicate; noise 0.01: three
    assert len(fe) == n_curves * 2 * (1 + 3)
    for c in F.KEY_COLUMNS + ("n_valid", "exclude_reason", "grid_point"):
        assert c in fe
    # the plot's features, then the measurements' (learn.techniques)
    assert [c for c in fe if c.startswith("feat_")] == list(F.FEATURES) + list(techniques.all_features())
    ok = F.usable(fe)
    assert np.isfinite(ok[list(F.FEATURES)].to_numpy()).all()
    assert (ok["n_valid"] >= F.MIN_LEVELS).all()


def test_physics_signs(synth):
    fe = F.usable(F.build_features(synth, {"noise": [0.0], "n_levels": [10]}, seed=0))
    hb = fe[fe.method == "hb"].groupby("model")[list(F.FEATURES)].mean()
    assert hb.loc["cubic_hardening", "feat_f_net"] > 0.05  # frequency rises with u
    assert hb.loc["cubic_softening", "feat_f_net"] < -0.01  # and falls
    assert hb.loc["cubic_hardening", "feat_u_logslope"] < 1  # amplitude lags the force
    assert hb.loc["quadratic_damping", "feat_u_logslope"] < 1
    assert hb.loc["coulomb_friction", "feat_u_logslope"] > 1  # friction: gains with force
    for m in ("quadratic_damping", "coulomb_friction"):  # damping: f stays flat
        assert hb.loc[m, "feat_f_range"] < 1e-9
    tm = fe[(fe.method == "time") & (fe.model == "cubic_hardening")]
    assert (tm["feat_ud_jump"] >= 0).all() and (fe[fe.method == "hb"]["feat_ud_jump"] == 0).all()


def test_hb_uses_largest_root_and_drops_flagged_rows():
    df = _linear_table(methods=("hb",))
    extra = df[df.level == 5].assign(branch=1, u_amp=df.loc[df.level == 5, "u_amp"] * 3)
    bad = df[df.level == 6].assign(branch=1, u_amp=np.nan, status="no_hb_solution")
    pts = F.curve_points(pd.concat([df, extra, bad]))
    assert len(pts) == 10
    assert pts.loc[pts.level == 5, "u_amp"].item() == pytest.approx(extra["u_amp"].item())


def test_too_few_levels_excluded_with_reason():
    df = _linear_table(levels=5, methods=("hb",))
    df.loc[df.level.isin([1, 2, 3]), "status"] = "no_hb_solution"
    df.loc[df.level.isin([1, 2, 3]), "u_amp"] = np.nan
    fe = F.build_features(df, {"noise": [0.0], "n_levels": [3, 4, 7]}, seed=0)
    r = dict(zip(fe["n_levels"], fe["exclude_reason"]))
    assert r == {3: "too_few_valid_levels", 4: "too_few_valid_levels", 7: "n_levels_gt_levels"}
    assert fe[list(F.FEATURES)].isna().all().all()
    assert F.usable(fe).empty


def test_nan_safe_on_all_flagged_curve():
    df = _linear_table(methods=("time",))
    df.loc[df.sweep == "down", ["u_amp", "f_res"]] = np.nan
    df.loc[df.sweep == "down", "status"] = "diverged"
    fe = F.build_features(df, {"noise": [0.0, 0.05], "n_levels": [4]}, seed=0)
    down = fe[fe.sweep == "down"]
    up = fe[fe.sweep == "up"]
    assert (down["exclude_reason"] == "too_few_valid_levels").all()
    assert (up["exclude_reason"] == "").all()
    assert (up["feat_ud_df"] == 0).all()  # no partner levels: no disagreement


def test_updown_disagreement():
    df = _linear_table(methods=("time",))
    down = df.sweep == "down"
    df.loc[down & (df.level >= 5), "f_res"] *= 0.9
    df.loc[down & (df.level >= 5), "jump"] = True
    fe = F.build_features(df, {"noise": [0.0], "n_levels": [10]}, seed=0)
    for _, r in fe.iterrows():
        assert r["feat_ud_df"] == pytest.approx(0.1)
        assert r["feat_ud_jump"] == pytest.approx(0.5)


def test_bad_config():
    with pytest.raises(ValueError, match="n_levels"):
        F.build_features(_linear_table(), {"n_levels": [2]})
    with pytest.raises(ValueError, match="noise"):
        F.build_features(_linear_table(), {"noise": [-0.1]})


def test_linearity_figure(tmp_path, synth):
    from obsstudy import plots

    out = plots.linearity_figure(synth, "cubic_hardening", tmp_path / "fig" / "c.png")
    assert out.exists() and out.stat().st_size > 10000
    assert not [p for p in out.parent.iterdir() if p.name.endswith(".tmp")]
    with pytest.raises(ValueError):
        plots.linearity_figure(synth, "valanis", tmp_path / "v.png")
