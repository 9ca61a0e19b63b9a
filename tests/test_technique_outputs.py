"""The quick study's technique comparison (workflow rules classify_technique, techniques).

One classifier and one observability table per technique; the plot's table
repeats the study's recalls; the measurements exist for every model alike
(no NaN pattern a classifier could read), and each saved classifier sees
exactly the plot's features and its technique's.
"""

import numpy as np
import pandas as pd
import pytest

from obsstudy.learn import classify, technique_tables, techniques
from obsstudy.learn import features as fx
from obsstudy.study import jobs

pytestmark = pytest.mark.slow


def _res(quick_results, path):
    return quick_results / path.removeprefix("results/")


def test_every_technique_wrote_its_outputs(quick_results, quick_study):
    _, cfg, _ = quick_study
    for t in cfg["techniques"]:
        assert _res(quick_results, jobs.technique_table_path(t)).is_file()
        for p in jobs.technique_confusion_paths(t, cfg["methods"]):
            cm = pd.read_csv(_res(quick_results, p), index_col=0)
            np.testing.assert_allclose(cm.sum(axis=1), 1.0, atol=1e-12)
    for p in jobs.TECHNIQUE_OUTPUTS.values():
        assert _res(quick_results, p).is_file()
    s = pd.read_csv(quick_results / "techniques.csv")
    assert list(s.columns) == list(technique_tables.SUMMARY_COLUMNS)
    # every (method, model) once per technique; not available exactly where the method lacks it
    n = s.groupby(["method", "model"]).size()
    assert (n == len(cfg["techniques"])).all()
    for r in s.itertuples(index=False):
        has = techniques.groups(r.technique, r.method) is not None
        assert (r.verdict == technique_tables.NOT_AVAILABLE) == (not has), r
    md = (quick_results / "techniques.md").read_text()
    assert technique_tables.BECOME_HEADING in md


def test_plot_table_repeats_the_study_recalls(quick_results):
    obs = pd.read_csv(quick_results / "observability.csv").set_index(["method", "model"])
    plot = pd.read_csv(quick_results / "techniques/plot/observability.csv").set_index(["method", "model"])
    common = obs.index.intersection(plot.index)
    assert len(common) == len(obs)
    for c in ("recall", "recall_lo", "recall_hi", "precision", "n_trials"):
        np.testing.assert_allclose(plot.loc[common, c].to_numpy(float), obs.loc[common, c].to_numpy(float))


def test_measurements_exist_for_every_model_alike(quick_results):
    f = fx.usable(pd.read_parquet(quick_results / "features.parquet"))
    for g, cols in techniques.GROUP_FEATURES.items():
        for method, d in f.groupby("method"):
            fin = np.isfinite(d[list(cols)].to_numpy(float)).all(axis=1)
            if method in techniques.AVAILABLE[g]:
                # the share with the measurement does not depend on the label
                share = pd.Series(fin, index=d.index).groupby(d["model"]).mean()
                assert (share == 1.0).all(), (g, method, share[share < 1])
            else:
                assert not fin.any(), (g, method)


def test_saved_technique_classifiers(quick_results, quick_study):
    _, cfg, _ = quick_study
    for t in cfg["techniques"]:
        if t == "plot":
            continue
        b = classify.load_model(quick_results / "techniques" / t / "model")
        assert b.technique == t
        assert sorted(b.methods) == sorted(techniques.methods_of(t, cfg["methods"]))
        for m, mm in b.methods.items():
            assert mm.features == techniques.feature_columns(t, m, fx.FEATURES)
