"""Convergence gate (obsstudy.study.convergence): comparison logic, sample, refinements, a real rerun."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from obsstudy.physics import engine as E
from obsstudy.physics import models, sweep
from obsstudy.physics.simulate import simulate_batch, time_rows
from obsstudy.study import convergence, grid, jobs

TOL = {"step": {"u": 0.005, "f": 0.001}, "rate": {"u": 0.01, "f": 0.003}}
CFG = {
    "enabled": True,
    "points": 2,
    "top_levels": 3,
    "step_factor": 4,
    "rate_factor": 3,
    "tol_step": TOL["step"],
    "tol_rate": TOL["rate"],
    "phases": 8,
    "roundoff": [1e-12, -1e-12],
}


def test_cfg_matches_the_schema_defaults():
    """The tolerances of these tests are the schema's (written once, there)."""
    from snakemake.utils import validate

    from obsstudy.study import config as study_config

    c = {}
    validate(c, str(study_config.SCHEMA_PATH))
    assert c["convergence"] == CFG == study_config.defaults()["convergence"]


# --------------------------------------------------------------------------
# comparison logic on synthetic rows
# --------------------------------------------------------------------------


def _base(n_levels=3, jump_levels=(), fold_levels=()):
    rows = []
    for lv in range(n_levels):
        for sw in ("up", "down"):
            rows.append(
                dict(
                    model="m",
                    method="time",
                    grid_point=0,
                    param_id="p0",
                    sample="extreme",
                    nl_index=1.0,
                    design="low",
                    level=lv,
                    force_factor=0.5 + lv,
                    p_amp=1.0 + lv,
                    sweep=sw,
                    u_amp=0.01 * (lv + 1),
                    f_res=10.0,
                    status="ok",
                    jump=lv in jump_levels,
                    fold=lv in fold_levels,
                    dt=1e-3,
                    duration=100.0,
                )
            )
    return pd.DataFrame(rows)


def _refined(base, du, df, status="ok", dt=1e-3, duration=100.0):
    r = base[["param_id", "design", "level", "sweep"]].copy()
    r["u_amp"] = base["u_amp"] * (1 + np.asarray(du, dtype=float))
    r["f_res"] = base["f_res"] * (1 + np.asarray(df, dtype=float))
    r["status"] = status
    r["jump"] = base["jump"]
    r["dt"], r["duration"] = dt, duration
    return r


def test_compare_deviations_tolerances_and_verdicts():
    base = _base(jump_levels=(2,), fold_levels=(2,))
    #          level 0 up/down      level 1 up/down      level 2 (jump, fold) up/down
    du = [0.004, -0.0049, 0.006, 0.0, 0.02, -0.02]
    df = [0.0009, 0.0, 0.0, -0.0011, 0.002, 0.0]
    step = convergence.compare(base, _refined(base, du, df, dt=2.5e-4), "step", TOL["step"])
    assert list(step.columns) == list(convergence.ROW_COLUMNS)
    np.testing.assert_allclose(step["du"], du, atol=1e-12)
    np.testing.assert_allclose(step["df"], df, atol=1e-12)
    np.testing.assert_allclose(step["dt_ratio"], 0.25)
    np.testing.assert_allclose(step["duration_ratio"], 1.0)
    # step: gated everywhere, jumps included (0.5 % / 0.1 %)
    assert step["gated"].all() and (step["tol_u"] == 0.005).all() and (step["tol_f"] == 0.001).all()
    assert list(step["converged"]) == [True, True, False, False, False, False]

    rate = convergence.compare(base, _refined(base, du, df, duration=300.0), "rate", TOL["rate"])
    np.testing.assert_allclose(rate["duration_ratio"], 3.0)
    # rate: 1 % / 0.3 % away from folds; at the fold (a jump of the system) recorded, not gated
    assert list(rate["gated"]) == [True, True, True, True, False, False]
    assert list(rate["converged"].iloc[:4]) == [True, True, True, True]
    assert rate["converged"].iloc[4:].isna().all() and rate["tol_u"].iloc[4:].isna().all()
    assert rate["du"].iloc[4] == pytest.approx(0.02)


def test_a_row_that_round_off_decides_is_recorded_not_gated():
    """A sampled row whose study row is two-valued in the round-off check is recorded
    (``two_valued`` True) but not gated in either refinement; a checked row that is not is
    gated as before (False); a row the check does not cover has ``two_valued`` empty."""
    base = _base(jump_levels=(1, 2))
    du = [0.0, 0.0, 0.0, 0.0, 0.02, -0.02]  # level 2 off by 2 % (both sweeps)
    ro = base[base["level"] >= 1][["param_id", "design", "level", "sweep"]].copy()
    ro = pd.concat([ro.assign(two_valued=ro["level"] == 2), ro.assign(two_valued=False)], ignore_index=True)
    for ref in ("step", "rate"):
        tol = TOL[ref]
        out = convergence.compare(base, _refined(base, du, [0.0] * 6), ref, tol, ro)
        assert out["two_valued"].isna().tolist() == [True, True, False, False, False, False]
        assert out["two_valued"].iloc[2:].tolist() == [False, False, True, True]
        assert out["gated"].tolist() == [True, True, True, True, False, False]
        assert out["converged"].iloc[:4].all() and out["converged"].iloc[4:].isna().all()
        assert out["tol_u"].iloc[4:].isna().all() and out["du"].iloc[4] == pytest.approx(0.02)
        # without the check the same row fails
        assert not convergence.compare(base, _refined(base, du, [0.0] * 6), ref, tol)["converged"].iloc[4]


def test_sweeps_disagreeing_where_hb_is_single_valued_are_gated():
    """Up and down sweeps that disagree (the study's jump flag) where the HB response is
    single-valued lag the steady state; the lag vanishes as the rate goes to zero, so the rate
    is gated there (clearance+quadratic_damping: 24 such rows, all off by 6 to 60 %)."""
    base = _base(jump_levels=(1, 2), fold_levels=(2,))
    du = [0.0, 0.0, 0.3, -0.2, 0.3, -0.2]
    rate = convergence.compare(base, _refined(base, du, [0.0] * 6, duration=300.0), "rate", TOL["rate"])
    assert list(rate["gated"]) == [True, True, True, True, False, False]
    assert list(rate["converged"].iloc[:4]) == [True, True, False, False]
    s = convergence.summarize(rate.assign(model="m")).iloc[0]
    assert s["rate_n_failed"] == 2 and not s["converged_rate"]
    assert s["rate_du"] == pytest.approx(0.3) and s["rate_du_jump"] == pytest.approx(0.3)


def test_compare_status_change_nan_and_rest():
    base = _base(n_levels=2)
    base.loc[[2, 3], "status"] = "no_motion"
    ref = _refined(base, [0.0, np.nan, 0.5, 0.0], [0.0, 0.0, np.nan, np.nan])
    ref["status"] = ["band_edge", "ok", "no_motion", "no_motion"]
    out = convergence.compare(base, ref, "step", TOL["step"])
    # status changed by the refinement; NaN deviation; both at rest (converged whatever the figures)
    assert list(out["converged"]) == [False, False, True, True]
    # both left out of the plots at the band's edge: converged; diverged twice (NaN) is not
    base.loc[[0, 1], "status"] = ["band_edge", "diverged"]
    ref = _refined(base, [0.3, np.nan, 0.0, 0.0], [0.2, np.nan, 0.0, 0.0])
    ref["status"] = ["band_edge", "diverged", "no_motion", "no_motion"]
    out = convergence.compare(base, ref, "rate", TOL["rate"])
    assert list(out["converged"]) == [True, False, True, True]
    s = convergence.summarize(out.assign(model="m")).iloc[0]
    assert np.isnan(s["rate_du"])  # no row of a plot: no worst figure


def _rows(model, step_devs, rate_devs, jumps):
    """Convergence rows of one model: (du, df) per row, jump flag per row (a jump of the system:
    the HB response folds there too)."""
    frames = []
    for ref, devs in (("step", step_devs), ("rate", rate_devs)):
        at = [i // 2 for i, j in enumerate(jumps) if j]
        b = _base(n_levels=len(devs) // 2, jump_levels=at, fold_levels=at)
        frames.append(convergence.compare(b, _refined(b, *zip(*devs)), ref, TOL[ref]).assign(model=model))
    return pd.concat(frames, ignore_index=True)


def test_summarize_worst_figures_jumps_apart_and_verdicts():
    jumps = [False, False, True, True]
    a = _rows("a", [(0.001, 1e-4), (-0.003, 0.0), (0.004, -9e-4), (0.0, 0.0)],
              [(0.009, 0.002), (0.0, 0.0), (0.05, 0.02), (0.0, 0.0)], jumps)  # fmt: skip
    b = _rows("b", [(0.001, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0)],
              [(0.02, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0)], jumps)  # fmt: skip
    c = _rows("c", [(0.0, 0.0)] * 4, [(0.5, 0.5)] * 4, [True] * 4)  # every level a jump
    s = convergence.summarize(pd.concat([a, b, c], ignore_index=True)).set_index("model")
    assert s.loc["a", "step_du"] == pytest.approx(0.003) and s.loc["a", "step_df"] == pytest.approx(1e-4)
    assert s.loc["a", "step_du_jump"] == pytest.approx(0.004)
    assert s.loc["a", "step_df_jump"] == pytest.approx(9e-4)
    assert s.loc["a", "rate_du"] == pytest.approx(0.009) and s.loc["a", "rate_du_jump"] == pytest.approx(0.05)
    assert s.loc["a", "rate_n_gated"] == 2 and s.loc["a", "step_n_gated"] == 4
    assert bool(s.loc["a", "converged"]) is True
    assert bool(s.loc["b", "converged_step"]) is True and bool(s.loc["b", "converged_rate"]) is False
    assert bool(s.loc["b", "converged"]) is False and s.loc["b", "rate_n_failed"] == 1
    # no gated rate row: the rate verdict is "not checked", so is the model's
    assert s.loc["c", "rate_n_gated"] == 0 and pd.isna(s.loc["c", "converged_rate"])
    assert pd.isna(s.loc["c", "converged"])


def test_summary_file_roundtrip_and_join(tmp_path):
    jumps = [False, False, True, True]
    rows = pd.concat(
        [
            _rows("a", [(0.001, 0.0)] * 4, [(0.002, 0.0)] * 4, jumps),
            _rows("c", [(0.0, 0.0)] * 4, [(0.0, 0.0)] * 4, [True] * 4),
        ],
        ignore_index=True,
    )
    path = tmp_path / "convergence_summary.csv"
    convergence.summarize(rows).to_csv(path, index=False)
    s = convergence.summary(path)
    assert s["converged"].dtype == "boolean" and pd.isna(s.set_index("model").loc["c", "converged"])
    table = pd.DataFrame({"method": ["hb", "time", "time", "time"], "model": ["a", "a", "c", "z"]})
    out = convergence.join(table, s)
    assert len(out) == 4 and list(out["model"]) == ["a", "a", "c", "z"]
    assert out["converged"].tolist()[1] is True
    assert out["converged"].isna().tolist() == [True, False, True, True]  # hb, -, not checked, no gate
    assert out["conv_step_du"].tolist()[1] == pytest.approx(0.001) and np.isnan(out["conv_step_du"][0])
    assert {f"conv_{f}" for f in convergence.FIGURES} <= set(out.columns)


def test_sample_points_extreme_and_median():
    # receptance ln(u/p) spans s_i over the levels at grid point i
    spans = {0: 0.1, 1: 0.9, 2: 0.0, 3: 0.5, 4: 0.3}
    rows = []
    for gp, s in spans.items():
        for lv, x in enumerate((0.0, s)):
            for sw in ("up", "down"):
                rows.append(dict(grid_point=gp, design="low", sweep=sw, level=lv, status="ok",
                                 p_amp=1.0, u_amp=np.exp(x), f_res=10.0))  # fmt: skip
    df = pd.DataFrame(rows)
    idx = convergence.nonlinearity_index(df)
    np.testing.assert_allclose(idx.to_numpy(), [0.1, 0.9, 0.0, 0.5, 0.3], atol=1e-12)
    # descending 1, 3, 4, 0, 2: the extreme and the median (4)
    assert convergence.sample_points(df, 2) == {1: "extreme", 4: "median"}
    assert convergence.sample_points(df, 1) == {1: "extreme"}
    assert convergence.sample_points(df[df["grid_point"] < 2], 2) == {1: "extreme", 0: "median"}


def test_sample_adds_the_largest_level_without_fold():
    """Where every top level of a design is a fold, the rate is still checked: the largest
    level below them that is not joins the sample (both refinements). A jump flag without a
    fold does not count: the rate is gated there."""
    rows = []
    for gp, knl in ((0, 1.0), (1, 2.0)):
        for level in range(6):
            for sw in ("up", "down"):
                rows.append(
                    dict(
                        method="time",
                        grid_point=gp,
                        param_id=f"p{gp}",
                        design="d",
                        level=level,
                        sweep=sw,
                        p_amp=1.0 + level,
                        u_amp=(1.0 + level) * (1 + knl * level / 10),
                        f_res=10.0 + knl * level,
                        status="ok",
                        jump=(gp == 1 and level >= 4),
                    )
                )
    rows = pd.DataFrame(rows)
    fold = {("p1", "d", lv): True for lv in (3, 4, 5)}  # point 1: levels 3-5 fold -> level 2 added
    sel = convergence.sample_rows(rows, {"points": 2, "top_levels": 3}, fold)
    levels = {gp: sorted(g["level"].unique()) for gp, g in sel.groupby("grid_point")}
    assert levels == {0: [3, 4, 5], 1: [2, 3, 4, 5]}
    # levels 4, 5 jump but only 3 folds: level 4 and 5 are gated, nothing added
    sel = convergence.sample_rows(rows, {"points": 2, "top_levels": 3}, {("p1", "d", 3): True})
    assert sorted(sel.loc[sel["grid_point"] == 1, "level"].unique()) == [3, 4, 5]
    assert sel.loc[(sel["grid_point"] == 1) & (sel["level"] == 3), "fold"].all()
    assert not sel.loc[sel["grid_point"] == 0, "fold"].any()
    # no level without a fold at all: nothing to add (the rate is "not checked")
    every = {("p1", "d", lv): True for lv in range(6)}
    sel = convergence.sample_rows(rows, {"points": 2, "top_levels": 3}, every)
    assert sorted(sel.loc[sel["grid_point"] == 1, "level"].unique()) == [3, 4, 5]


@pytest.mark.parametrize("max_cycles", [4e5, 50.0])  # the cap inactive and binding
def test_refined_settings_scale_step_and_duration_exactly(max_cycles):
    model = models.get_model("cubic_hardening")
    p = np.array([0.5, 2.0, 8.0])
    base = sweep.SweepSettings(lag=0.3, lag_rel=0.002, points_per_cycle=20, max_cycles=max_cycles)
    d0 = sweep.design(model, p, base)
    ds = sweep.design(model, p, convergence.refined_settings(base, "step", CFG))
    dr = sweep.design(model, p, convergence.refined_settings(base, "rate", CFG))
    np.testing.assert_allclose(ds.dt / d0.dt, 0.25, rtol=1e-12)
    np.testing.assert_allclose(ds.duration, d0.duration, rtol=1e-12)
    np.testing.assert_allclose(dr.duration / d0.duration, 3.0, rtol=1e-12)  # 3x slower ...
    np.testing.assert_allclose(dr.f_lo, d0.f_lo, rtol=1e-12)  # ... over the same band
    np.testing.assert_allclose(dr.f_hi, d0.f_hi, rtol=1e-12)
    np.testing.assert_allclose(dr.dt, d0.dt, rtol=1e-12)
    fixed = base.with_(duration=40.0)
    assert convergence.refined_settings(fixed, "rate", CFG).duration == pytest.approx(120.0)


# --------------------------------------------------------------------------
# a real small case: the gate's figures against an independent rerun
# --------------------------------------------------------------------------

STUDY = {
    "models": ["cubic_hardening"],
    "grid": {"models": {"cubic_hardening": {"knl": [0.5, 1.0, 2.0]}}},
    # the same forces at every point: knl x 2 is the strongest
    "forces": {"rule": "reference", "levels": 4, "designs": {"low": [0.1, 0.6]}},
    "sweep": {"lag": 0.5, "lag_rel": 0.005, "points_per_cycle": 12, "max_cycles": 5000},
    "chunk_size": {"hb": 8, "time": 8},
}


@pytest.fixture(scope="module")
def small_gate():
    table = json.loads(json.dumps(grid.table(STUDY, "cubic_hardening")))
    rows = jobs.simulate_job(table, "time", 0, threads=1)
    return rows, convergence.check_model(table, rows, CFG, threads=1)


def test_small_case_sample(small_gate):
    rows, out = small_gate
    out = out[out["refinement"] != convergence.ROUNDOFF]  # every jump row: next test
    # knl x 2 is the most nonlinear point; top 3 of 4 levels, 2 sweeps, 2 points, 2 refinements
    assert out.loc[out["sample"] == "extreme", "grid_point"].unique().tolist() == [2]
    assert out.loc[out["sample"] == "median", "grid_point"].unique().tolist() == [1]
    # the top 3 of 4 levels at both points; level 0 only where all three are folds
    top = out[out["level"] >= 1]
    assert len(top) == 3 * 2 * 2 * 2
    for _gp, g in out.groupby("grid_point"):
        if (g["level"] == 0).any():
            assert g.loc[g["level"] >= 1, "fold"].all()
            assert not g.loc[g["level"] == 0, "fold"].any()
    # the base is the study's own rows
    key = ["grid_point", "level", "sweep"]
    m = out.merge(rows[key + ["u_amp", "f_res"]], on=key, suffixes=("", "_study"))
    np.testing.assert_array_equal(m["u_amp"], m["u_amp_study"])
    np.testing.assert_array_equal(m["f_res"], m["f_res_study"])


def test_small_case_against_independent_rerun(small_gate):
    rows, out = small_gate
    pt = grid.grid_points(STUDY, "cubic_hardening")[2]
    base_rows = rows[(rows["grid_point"] == 2) & (rows["level"] >= 1)]
    p = np.sort(base_rows["p_amp"].unique())
    s0 = sweep.SweepSettings(**STUDY["sweep"])
    # the base settings reproduce the study rows (nothing else enters the sweeps)
    again = simulate_batch("cubic_hardening", [pt.params], p, "time", settings=s0)
    for ref, s in (
        ("step", s0.with_(points_per_cycle=48)),
        ("rate", s0.with_(lag=0.5 / 3, lag_rel=0.005 / 3, max_cycles=15000)),
    ):
        fine = simulate_batch("cubic_hardening", [pt.params], p, "time", settings=s)
        for lv in range(3):
            for sw in ("up", "down"):
                b = again[(again["level"] == lv) & (again["sweep"] == sw)].iloc[0]
                f = fine[(fine["level"] == lv) & (fine["sweep"] == sw)].iloc[0]
                st = base_rows[(base_rows["level"] == lv + 1) & (base_rows["sweep"] == sw)].iloc[0]
                assert (b["u_amp"], b["f_res"]) == pytest.approx((st["u_amp"], st["f_res"]), rel=1e-12)
                g = out[
                    (out["grid_point"] == 2)
                    & (out["level"] == lv + 1)
                    & (out["sweep"] == sw)
                    & (out["refinement"] == ref)
                ].iloc[0]
                assert g["du"] == pytest.approx(f["u_amp"] / b["u_amp"] - 1, rel=1e-9, abs=1e-12)
                assert g["df"] == pytest.approx(f["f_res"] / b["f_res"] - 1, rel=1e-9, abs=1e-12)
                assert g["jump"] == st["jump"]
    # the coarse study (12 steps per cycle, lag 0.5) is measurably off on this smooth model
    step = out[out["refinement"] == "step"]
    assert step["du"].abs().max() > 1e-4


def test_small_case_roundoff_rows_are_every_jump_row_once_per_perturbation(small_gate):
    """The round-off check covers every jump row the plots use (grid and test set), once per
    e of the configuration, not gated; a smooth model (cubic_hardening) moves at round-off
    only: no row splits."""
    rows, out = small_gate
    r = out[out["refinement"] == convergence.ROUNDOFF]
    jumps = rows[(rows["status"] == "ok") & rows["jump"]]
    assert len(jumps) > 0 and len(r) == len(CFG["roundoff"]) * len(jumps)
    key = ["grid_point", "design", "level", "sweep"]
    for e in CFG["roundoff"]:
        got = r[r["force_perturbation"] == e].sort_values(key)
        want = jumps.sort_values(key)
        np.testing.assert_array_equal(got[key].to_numpy(), want[key].to_numpy())
        np.testing.assert_array_equal(got["u_amp"], want["u_amp"])
    assert not r["gated"].any() and r["converged"].isna().all() and not r["two_valued"].any()
    assert r["du"].abs().max() < 1e-8 and r["df"].abs().max() < 1e-8
    summ = convergence.summarize(out).iloc[0]
    assert (summ["roundoff_n_rows"], summ["roundoff_n_two_valued"]) == (len(jumps), 0)
    assert summ["roundoff_du"] == r["du"].abs().max()


def test_roundoff_check_splits_the_bistable_clearance_down_sweep():
    """The clearance case of docs/physics.md ("Round-off at the clearance jumps"): its down
    sweep ends at 2.26 m, and with the force changed in its 12th digit (here one of +-1e-12)
    at 7.2-7.5 m (another response): that row splits; the up sweep does not. At e = 0 the
    rerun is the row itself."""
    s0 = sweep.SweepSettings(lag=0.15, lag_rel=0.001, max_cycles=100000)
    params = {"b": 0.2, "c": 1.2000000000000002, "k2": 6000.0}
    rows = simulate_batch("clearance", [params], np.array([877.5667616318336]), "time", settings=s0)
    rows = rows.assign(model="clearance", grid_point=0, design="strong", force_factor=1.0)
    assert rows["jump"].all() and (rows["status"] == "ok").all()
    down = rows[rows["sweep"] == "down"].iloc[0]
    assert down["u_amp"] == pytest.approx(2.2609, abs=1e-4)
    cfg = {"roundoff": [1e-12, -1e-12], "tol_step": TOL["step"]}
    r = convergence.roundoff_check("clearance", rows, {0: params}, s0, None, cfg)
    assert len(r) == 4
    dn, up = r[r["sweep"] == "down"], r[r["sweep"] == "up"]
    assert dn["two_valued"].any() and dn["u_amp_refined"].max() > 7.0  # which e flips it: round-off
    assert not up["two_valued"].any() and up["du"].abs().max() < 1e-8
    summ = convergence.summarize(r.assign(model="clearance")).iloc[0]
    assert (summ["roundoff_n_rows"], summ["roundoff_n_two_valued"]) == (2, 1)


def test_roundoff_check_stops_where_the_rerun_is_not_the_studys_sweep():
    """A row the rerun at e = 0 does not reproduce (here: its u_amp altered in the last digit)
    is an error, not a two-valued row."""
    s0 = sweep.SweepSettings(lag=0.15, lag_rel=0.001, max_cycles=100000)
    params = {"b": 0.2, "c": 1.2000000000000002, "k2": 6000.0}
    rows = simulate_batch("clearance", [params], np.array([877.5667616318336]), "time", settings=s0)
    rows = rows.assign(model="clearance", grid_point=0, design="strong", force_factor=1.0)
    rows.loc[0, "u_amp"] = np.nextafter(rows.loc[0, "u_amp"], np.inf)
    cfg = {"roundoff": [1e-12], "tol_step": TOL["step"]}
    with pytest.raises(ValueError, match="does not reproduce the study's rows"):
        convergence.roundoff_check("clearance", rows, {0: params}, s0, None, cfg)


def test_rerun_batches_the_points_and_matches_one_batch_per_point(monkeypatch):
    """The gate reruns its sampled points in one batch (they share the engine's lane
    groups); a point with fewer levels repeats its last force in the force matrix, and
    that padding is not simulated. Every row equals the rerun of its point alone, bit
    for bit, under the study's keys."""
    from obsstudy.physics import engine

    pts = grid.grid_points(STUDY, "cubic_hardening")
    params = {1: pts[1].params, 2: pts[2].params}
    s0 = sweep.SweepSettings(**STUDY["sweep"])
    forces = {1: np.array([0.3, 0.45, 0.6]), 2: np.array([0.2, 0.5])}
    points = [(gp, [(pts[gp].param_id, "low", 7 + j) for j in range(len(f))], f) for gp, f in forces.items()]
    run_sweeps, systems = engine.run_sweeps, []

    def counted(kinds, pars, *args, **kw):
        systems.append(len(pars))
        return run_sweeps(kinds, pars, *args, **kw)

    monkeypatch.setattr(engine, "run_sweeps", counted)
    out = convergence._rerun("cubic_hardening", points, params, s0, None)
    monkeypatch.setattr(engine, "run_sweeps", run_sweeps)
    assert sum(systems) == len(out) == 2 * (3 + 2)
    for gp, keys, f in points:
        alone = simulate_batch("cubic_hardening", [params[gp]], f, "time", settings=s0)
        got = out[out["param_id"] == keys[0][0]]
        assert sorted(got["level"]) == sorted(2 * [7 + j for j in range(len(f))])
        for j in range(len(f)):
            for sw in ("up", "down"):
                a = alone[(alone["level"] == j) & (alone["sweep"] == sw)].iloc[0]
                g = got[(got["level"] == 7 + j) & (got["sweep"] == sw)].iloc[0]
                assert (g["u_amp"], g["f_res"], g["design"]) == (a["u_amp"], a["f_res"], "low")


def test_small_case_phase_scan_only_where_a_step_row_failed(small_gate):
    """The phase scan runs on exactly the failed step rows and judges them on its means; on
    a smooth model at 12 steps per cycle the step error survives the averaging."""
    rows, out = small_gate
    step = out[out["refinement"] == "step"]
    alone = (step["du"].abs() > TOL["step"]["u"]) | (step["df"].abs() > TOL["step"]["f"])
    scanned = step["phases"] > 0
    assert alone.any()  # the coarse study fails somewhere: the scan is exercised
    assert (scanned == (alone & (step["status"] == "ok") & (step["status_refined"] == "ok"))).all()
    assert (out.loc[out["refinement"] == "rate", "phases"] == 0).all()
    assert out.loc[out["phases"] == 0, ["du_phase", "spread_u"]].isna().all().all()
    # one scanned row against an independent rerun of its scan
    r = step[scanned].iloc[0]
    b = rows[(rows["grid_point"] == r["grid_point"]) & (rows["design"] == r["design"])]
    b = b[(b["level"] == r["level"]) & (b["sweep"] == r["sweep"])].iloc[0]
    sc = convergence.phase_scales(b["f_start"], b["f_end"], b["f_res"], b["duration"], 8)
    m = models.get_model(
        "cubic_hardening", grid.grid_points(STUDY, "cubic_hardening")[r["grid_point"]].params
    )
    s0 = sweep.SweepSettings(**STUDY["sweep"])
    u = {}
    for which, s in (("base", s0), ("refined", s0.with_(points_per_cycle=48))):
        got = time_rows([m] * 8, np.full((8, 1), r["p_amp"]), (r["sweep"],), s, duration_scale=sc)
        u[which] = np.array([g["u_amp"] for g in got])
    assert u["base"][0] == b["u_amp"]  # k = 0 is the study's own sweep
    assert r["du_phase"] == pytest.approx(u["refined"].mean() / u["base"].mean() - 1, rel=1e-9)
    assert r["spread_u"] == pytest.approx(u["base"].max() / u["base"].min() - 1, rel=1e-9)
    # a smooth model forgets the phase; its step error stays: still failed
    assert r["spread_u"] < 0.1 * abs(r["du"])
    assert abs(r["du_phase"]) > TOL["step"]["u"] or abs(r["df_phase"]) > TOL["step"]["f"]
    assert not r["converged"]


@pytest.mark.parametrize("sweep_dir", ["up", "down"])
def test_phase_scales_move_the_phase_at_f_res_by_equal_steps_of_a_cycle(sweep_dir):
    f0, f1 = (2.0, 9.0) if sweep_dir == "up" else (9.0, 2.0)
    f_res, T = 5.5, 4000.0
    sc = convergence.phase_scales(f0, f1, f_res, T, 8)

    def cycles_at_f_res(t_total):  # excitation cycles from the start until f = f_res
        t = t_total * (f_res - f0) / (f1 - f0)
        return f0 * t + (f1 - f0) * t**2 / (2 * t_total)

    n = np.array([cycles_at_f_res(T * x) for x in sc]) - cycles_at_f_res(T)
    np.testing.assert_allclose(n, np.arange(8) / 8, atol=1e-9)
    assert sc[0] == 1.0 and (sc - 1).max() < 2e-4  # the rate the same to 2e-4
    assert convergence.phase_scales(f0, f1, f0, T, 8).size == 0  # f_res at the start: no scan


def test_the_state_after_a_jump_depends_on_the_phase_not_on_the_step():
    """saturation+coulomb_friction (the study's extreme grid point; docs/physics.md): the up
    sweep's amplitude after its jump onto the upper branch moves by > 2 % with the excitation
    phase at the jump (the sweep 3e-6 of its duration longer), converged in the step at every
    phase (40 against 160 steps per cycle: < 2e-4); the phase mean agrees to 1e-5."""
    m = models.get_model(
        "saturation+coulomb_friction", {"Fc": 0.85, "b": 0.04, "c": 1.2, "k1": 5000.0, "m": 1.5}
    )
    f0, f1, T, p = 6.0, 9.0, 30.0, 37.84
    u = {}
    for ppc in (40, 160):
        r0 = E.run_sweeps(m.kinds, m.pars, m.m, p, f0, f1, T, 1.0 / (ppc * 13.5), 1.0, threads=1)
        sc = convergence.phase_scales(f0, f1, r0.f_res[0], T, 8)
        r = E.run_sweeps(m.kinds, m.pars, m.m, p, f0, f1, T * sc, 1.0 / (ppc * 13.5), 1.0, threads=1)
        assert (r.status == 0).all()
        u[ppc] = r.u_amp
    assert u[160].max() / u[160].min() - 1 > 0.02
    np.testing.assert_allclose(u[40], u[160], rtol=2e-4)
    assert u[40].mean() == pytest.approx(u[160].mean(), rel=1e-5)


def test_markdown_summary_states_each_models_worst_figures():
    """results/convergence.md: one row per model, figures as percentages, verdict words."""
    summ = pd.DataFrame(
        {
            "model": ["linear", "clearance", "cubic_hardening"],
            "step_du": [0.001, 0.0117, 0.0004],
            "step_df": [1e-5, 0.00085, 0.0002],
            "step_du_jump": [np.nan, 0.0176, 0.0039],
            "step_df_jump": [np.nan, 0.096, 0.0036],
            "rate_du": [0.0074, np.nan, np.nan],
            "rate_df": [0.0013, np.nan, np.nan],
            "rate_du_jump": [np.nan, 0.02, 0.01],
            "rate_df_jump": [np.nan, 0.05, 0.004],
            "converged": pd.array([True, False, pd.NA], dtype="boolean"),
            "roundoff_n_rows": [0, 130, 40],
            "roundoff_n_two_valued": [0, 24, 0],
            "roundoff_du": [np.nan, 0.0036, 2e-9],
            "roundoff_df": [np.nan, 0.00088, 1e-10],
        }
    )
    md = convergence.to_markdown(summ, {"u": 0.005, "f": 0.001}, {"u": 0.01, "f": 0.003})
    assert "Converged: 1 of 3 models; not converged: 1; rate not checked" in md
    assert "| `linear` | 0.1 %, 0.001 % |  | 0.74 %, 0.13 % |  | yes |  |" in md
    assert "| `clearance` | 1.2 %, 0.085 % | 1.8 %, 9.6 % |  | 2 %, 5 % | **no** | **24 of 130** |" in md
    assert "| not checked | 0 of 40 |" in md
    assert "(170 rows) rerun" in md
    assert "24 rows are two-valued (`clearance` 24); the others move by at most 0.36 % in u_amp" in md
    # a model judged on a phase scan is named with its spread
    summ["step_n_phase"] = [0, 3, 0]
    summ["phase_spread_u"], summ["phase_spread_f"] = [np.nan, 0.015, np.nan], [np.nan, 8e-7, np.nan]
    md = convergence.to_markdown(summ, {"u": 0.005, "f": 0.001}, {"u": 0.01, "f": 0.003})
    assert "`clearance` 3 rows, the study's value varies with the phase by up to 1.5 % in u_amp" in md
    assert "`linear` 0 rows" not in md


def test_a_fold_on_the_skirt_is_multi_valued():
    """The quick study's clearance (b 0.4 m, k2 6000 N/m, c 0.8 N s/m, m 1.5 kg) at
    2387 N: the response folds where it first grazes the stops (A of the order of
    the gap), far below the resonant region that ``tracking`` looks at; at 3x the
    study's sweep time its down sweep fell off there (u_amp 13 m against 42 m)."""
    m = models.get_model("clearance", {"b": 0.4, "k2": 6000.0, "c": 0.8, "m": 1.5})
    s = sweep.SweepSettings()
    p = 2386.882583
    d = sweep.design(m, np.array([p]), s)
    band = (float(d.f_lo[0]), float(d.f_hi[0]))
    assert not d.fold[0]  # the resonant region is single-valued
    assert sweep.multi_valued(m, p, float(d.A_top[0]), band, s.hb_bias)
    # saddle-nodes (det <= 0) on the high side, all below the resonant region: the
    # grazing one at amplitudes of the order of the gap
    A = float(d.A_top[0]) * np.geomspace(1e-3, 1.0, 97)[:-1]
    fr = sweep.hb.forced_response(m, p, A, with_bias=s.hb_bias)
    f_hi = fr["W_hi"] / (2 * np.pi)
    saddle = (fr["det_hi"] <= 0) & (f_hi >= band[0]) & (f_hi <= band[1])
    assert saddle.any() and A[saddle].max() < float(d.A_top[0]) / np.sqrt(2)
    assert A[saddle].min() < 2.0
    # the scan is confined to the band: one that ends below every saddle sees none
    assert not sweep.multi_valued(
        m, p, float(d.A_top[0]), (band[0], 0.99 * float(f_hi[saddle].min())), s.hb_bias
    )


@pytest.mark.parametrize(
    "model_id, p",
    [("linear", 1.0), ("quadratic_damping", 5.0), ("cubic_hardening", 0.05)],
)
def test_single_valued_responses_are_not_multi_valued(model_id, p):
    m = models.get_model(model_id)
    s = sweep.SweepSettings()
    d = sweep.design(m, np.array([p]), s)
    assert not d.fold[0]
    assert not sweep.multi_valued(m, p, float(d.A_top[0]), (float(d.f_lo[0]), float(d.f_hi[0])), s.hb_bias)


def test_the_quick_study_checks_every_jump_row_at_round_off(quick_results):
    """results/convergence.csv of the quick study: one round-off row per jump row the plots
    use (grid and test set, every model) and perturbation; the gate's reruns at e = 0 gave
    the study's rows bit for bit (else its job fails); the summary counts the rows and splits."""
    lin = pd.read_parquet(
        quick_results / "linearity",
        filters=[("method", "==", "time"), ("status", "==", "ok"), ("jump", "==", True)],
        columns=["model", "grid_point", "design", "level", "sweep", "u_amp"],
    )
    lin["model"] = lin["model"].astype(str)
    rows = pd.read_csv(quick_results / "convergence.csv")
    r = rows[rows["refinement"] == convergence.ROUNDOFF]
    assert len(lin) > 0 and len(r) == len(CFG["roundoff"]) * len(lin)
    key = ["model", "grid_point", "design", "level", "sweep"]
    m = r.merge(lin, on=key, suffixes=("", "_lin"), validate="many_to_one")
    assert len(m) == len(r) and (m["u_amp"] == m["u_amp_lin"]).all()
    assert sorted(r["force_perturbation"].unique()) == sorted(CFG["roundoff"])
    assert r["two_valued"].notna().all()
    # a sampled row carries its study row's two_valued (empty where no jump row), and is
    # gated only if False
    two = r.assign(two_valued=r["two_valued"].astype(bool)).groupby(key)["two_valued"].any()
    g = rows[rows["refinement"] != convergence.ROUNDOFF]
    k = pd.MultiIndex.from_frame(g[key])
    jump = (g["jump"].astype(bool) & (g["status"] == "ok")).to_numpy()
    assert (k.isin(two.index) == jump).all() and g.loc[~jump, "two_valued"].isna().all()
    sp = g.loc[jump, "two_valued"].astype(bool).to_numpy()
    np.testing.assert_array_equal(sp, two.reindex(k[jump]).to_numpy())
    assert not g.loc[jump, "gated"].to_numpy()[sp].any()
    assert sp.any()  # the quick study's clearance has such rows in its sample
    summ = convergence.summary(quick_results / "convergence_summary.csv").set_index("model")
    per = lin.groupby("model").size()
    for mid, n in per.items():
        assert summ.loc[mid, "roundoff_n_rows"] == n
        split = r[(r["model"] == mid) & r["two_valued"].astype(bool)]
        assert summ.loc[mid, "roundoff_n_two_valued"] == split.drop_duplicates(key).shape[0]
    assert (summ.drop(index=per.index)["roundoff_n_rows"] == 0).all()
