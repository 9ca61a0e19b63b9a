"""The round-off flip check of the classifiers (obsstudy.learn.roundoff) on the quick study."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from obsstudy.io import read_metadata
from obsstudy.learn import roundoff
from obsstudy.learn.classify import load_model


@pytest.fixture(scope="module")
def study(quick_results):
    lin = pd.read_parquet(quick_results / "linearity")
    lin["model"] = lin["model"].astype(str)
    rows = pd.read_csv(quick_results / "convergence.csv")
    ro = rows[rows["refinement"] == "roundoff"]
    fcfg = json.loads(read_metadata(quick_results / "features.parquet")["features_config"])
    return lin, ro, load_model(quick_results / "model"), fcfg


def _test_experiments_with_two_valued_rows(lin, ro):
    two = ro[ro["two_valued"].astype(bool)]
    test = lin[(lin["method"] == "time") & (lin["split"] == "test")]
    keys = ["model", "param_id", "design"]
    return test.merge(two[keys].drop_duplicates(), on=keys)[keys].drop_duplicates()


@pytest.mark.slow
def test_the_table_counts_the_test_experiments_with_a_two_valued_row(study, quick_results):
    """observability.csv's roundoff_* columns are flips_table's, on the time rows only; every
    test experiment with a two-valued row is counted once; the counts are consistent."""
    lin, ro, bundle, fcfg = study
    exps = _test_experiments_with_two_valued_rows(lin, ro)
    assert len(exps) > 0  # the quick study's clearance has some: the check is exercised
    flips = roundoff.flips_table(lin, ro, bundle, fcfg)
    assert flips.set_index("model")["n_experiments"].to_dict() == exps.groupby("model").size().to_dict()
    assert (flips["n_changed"] <= flips["n_experiments"]).all()
    for c in ("n_correct_before", "n_correct_min", "n_correct_max"):
        assert flips[c].between(0, flips["n_experiments"]).all()
    assert (flips["n_correct_min"] <= flips["n_correct_max"]).all()
    tab = pd.read_csv(quick_results / "observability.csv")
    t = tab[tab["method"] == "time"].set_index("model")
    for r in flips.itertuples(index=False):
        assert t.loc[r.model, "roundoff_n_experiments"] == r.n_experiments
        assert t.loc[r.model, "roundoff_n_changed"] == r.n_changed
    assert tab.loc[tab["method"] != "time", "roundoff_n_experiments"].isna().all()


@pytest.mark.slow
def test_a_rerun_equal_to_the_study_changes_nothing(study):
    """Fed the study's own values as the rerun's, no label changes and the counts of correct
    experiments stay."""
    lin, ro, bundle, fcfg = study
    same = ro.copy()
    for c in roundoff.REPLACED:  # the convergence rows carry the study's values beside the rerun's
        same[f"{c}_refined"] = same[c]
    flips = roundoff.flips_table(lin, same, bundle, fcfg)
    assert len(flips) and (flips["n_changed"] == 0).all()
    assert (flips["n_correct_min"] == flips["n_correct_before"]).all()
    assert (flips["n_correct_max"] == flips["n_correct_before"]).all()


@pytest.mark.slow
def test_a_realisation_replaces_exactly_the_rows_it_covers(study):
    """The rebuilt experiment takes the rerun's u_amp, f_res, status and jump on every row the
    round-off check covers (NaN u_amp, f_res where the rerun's status is not ok) and keeps the
    study's values elsewhere."""
    lin, ro, _bundle, _fcfg = study
    (e, r), *_ = roundoff.realisations(ro).items()
    key = roundoff.ROW
    exps = r[roundoff.EXPERIMENT].drop_duplicates()
    target = lin[lin["method"] == "time"].merge(exps, on=roundoff.EXPERIMENT)
    target = target.assign(status=target["status"].astype(str))
    r = r.copy()
    r.loc[r.index[0], "status"] = "band_edge"  # a rerun that ends at the band edge
    r["u_amp"] *= 1.5
    alt = roundoff.rebuilt(target, r)
    assert len(alt) == len(target)
    m = alt.merge(r, on=key, how="left", suffixes=("", "_r"), indicator=True)
    hit = m["_merge"] == "both"
    assert hit.sum() == len(r) and (~hit).sum() > 0
    ok = hit & (m["status_r"] == "ok")
    np.testing.assert_array_equal(m.loc[ok, "u_amp"], m.loc[ok, "u_amp_r"])
    np.testing.assert_array_equal(m.loc[hit, "jump"].astype(bool), m.loc[hit, "jump_r"])
    assert (m.loc[hit, "status"] == m.loc[hit, "status_r"]).all()
    assert m.loc[hit & ~ok, ["u_amp", "f_res"]].isna().all().all()
    kept = target.merge(m.loc[~hit, key + ["u_amp", "f_res"]], on=key, suffixes=("", "_alt"))
    np.testing.assert_array_equal(kept["u_amp"], kept["u_amp_alt"])
    assert e in (1e-12, -1e-12)
