"""The quick study end to end: ``snakemake -j2 --configfile config/quick.yaml``.

Runs once per test session (the ``quick_study`` fixture of tests/conftest.py,
shared with the other test files) in a temporary copy of the workflow, then
checks the artifacts' contents: the Parquet dataset's schema and readers,
the grid files, features, predictions (grouped folds), the observability
table, the confusion matrices, the figures, the report and that a rerun has
nothing to do.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from conftest import run_snakemake
from obsstudy import io
from obsstudy.study import grid, jobs

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def run(quick_study):
    """The quick study (the session fixture of tests/conftest.py, run once per session):
    (directory, merged config, wall time [s])."""
    return quick_study


def test_rerun_has_nothing_to_do(run):
    d, _, _ = run
    r = run_snakemake(d, "-n", "--configfile", "config/quick.yaml")
    assert r.returncode == 0, r.stderr[-3000:]
    assert "Nothing to be done" in r.stdout + r.stderr, (r.stdout + r.stderr)[-3000:]


def test_every_rule_wrote_its_log(run):
    d, cfg, _ = run
    logs = d / "results" / "logs"
    for name in ("warmup.log", "features.log", "classify.log", "observability.log", "confusion.log"):
        assert (logs / name).is_file()
    for mid in grid.model_ids(cfg):
        assert (logs / "grid" / f"{mid}.log").is_file()
        assert (logs / "figures" / "linearity" / f"{mid}.log").is_file()
    for mid, meth, c in grid.jobs(cfg):
        text = (logs / "simulate" / mid / f"{meth}-chunk{c:03d}.log").read_text()
        assert "done in" in text


# --------------------------------------------------------------------------
# linearity dataset
# --------------------------------------------------------------------------

EXPECTED_TYPES = {
    "model": "string",
    "stiffness": "string",
    "damping": "string",
    "params": "string",
    "param_id": "string",
    "method": "string",
    "sweep": "string",
    "branch": "int16",
    "level": "int32",
    "p_amp": "double",
    "u_amp": "double",
    "f_res": "double",
    "zeta_eq": "double",
    "u_mean": "double",
    "jump": "bool",
    "status": "string",
    "f_start": "double",
    "f_end": "double",
    "duration": "double",
    "dt": "double",
    "h2": "double",
    "h3": "double",
    "h2_phase": "double",
    "h3_phase": "double",
    "fs_u": "list<element: double>",
    "fs_v": "list<element: double>",
    "fs_r": "list<element: double>",
    "design": "string",
    "grid_point": "int32",
    "grid_strength": "int32",
    "split": "string",
    "grid_coords": "string",
    "chunk": "int32",
    "p_ref": "double",
    "force_factor": "double",
    "window_draw": "double",
    "window_departure_target": "double",
    "window_span_target": "double",
    "window_departure": "double",
    "window_span": "double",
}


def test_linearity_dataset_schema_and_files(run):
    import pyarrow.dataset as ds
    import pyarrow.parquet as pq

    d, cfg, _ = run
    root = d / "results" / "linearity"
    files = sorted(root.rglob("*.parquet"))
    assert len(files) == len(grid.jobs(cfg))
    for mid, meth, c in grid.jobs(cfg):
        f = d / grid.linearity_path(mid, meth, c)
        assert f.is_file()
        md = io.read_metadata(f)
        assert md["model"] == mid and md["method"] == meth
        assert json.loads(md["study_config"]) == grid.model_config(cfg, mid)
        # the partition key lives in the path only
        assert "model" not in pq.read_schema(f).names
    dset = ds.dataset(root, format="parquet", partitioning="hive")
    schema = {f.name: str(f.type) for f in dset.schema}
    assert set(schema) == set(EXPECTED_TYPES) == set(io.COLUMNS) | set(jobs.GRID_COLUMNS)
    for name, typ in EXPECTED_TYPES.items():
        assert schema[name] == typ, (name, schema[name])
    # documented units travel with the files
    f0 = pq.read_schema(files[0])
    assert f0.field("p_amp").metadata[b"unit"] == b"N"
    assert f0.field("p_ref").metadata[b"unit"] == b"N"


def test_linearity_dataset_contents(run):
    d, cfg, _ = run
    df = jobs.read_linearity(d / grid.linearity_path(*j) for j in grid.jobs(cfg))
    ids = grid.model_ids(cfg)
    assert sorted(df["model"].unique()) == sorted(ids)
    levels = cfg["forces"]["levels"]
    for mid in ids:
        pts = grid.study_points(cfg, mid)  # the grid's and the test set's
        sub = df[df["model"] == mid]
        assert set(sub["param_id"]) == {p.param_id for p in pts}
        assert set(sub["grid_point"]) == {p.index for p in pts}
        for (pid, gp), g in sub.groupby(["param_id", "grid_point"]):
            assert pts[gp].param_id == pid
            assert json.loads(g["grid_coords"].iloc[0]) == pts[gp].coords
        t = sub[sub["method"] == "time"]
        # every grid point x design x level x sweep once; a test set in one design
        n_test = sum(p.split == "test" for p in pts)
        n_exp = (len(pts) - n_test) * len(grid.designs(cfg, mid)) + n_test
        assert len(t) == n_exp * levels * 2
        assert not t.duplicated(["param_id", "design", "level", "sweep"]).any()
        h = sub[sub["method"] == "hb"]
        assert set(h["sweep"]) == {"phase_resonance"}
        assert h.groupby(["param_id", "design"])["level"].nunique().eq(levels).all()
    np.testing.assert_allclose(df["p_amp"], df["p_ref"] * df["force_factor"], rtol=1e-9)
    assert set(df["design"]) == set(cfg["forces"]["designs"])
    # statuses: 'ok' or a flag (simulate.py); ok rows carry finite values
    assert df["status"].notna().all() and (df["status"] == "ok").mean() > 0.5
    ok = df[df["status"] == "ok"]
    assert np.isfinite(ok[["p_amp", "u_amp", "f_res"]].to_numpy()).all()


def test_linearity_dataset_is_one_dataset_for_every_reader(run):
    import duckdb
    import polars as pl
    import pyarrow.dataset as ds

    d, cfg, _ = run
    root = d / "results" / "linearity"
    ids = sorted(grid.model_ids(cfg))
    assert any("+" in m for m in ids)  # ids with '+' survive the hive path
    t = ds.dataset(root, format="parquet", partitioning="hive").to_table()
    n = t.num_rows
    assert sorted(set(t.column("model").to_pylist())) == ids
    pdf = pd.read_parquet(root)
    assert len(pdf) == n and sorted(pdf["model"].astype(str).unique()) == ids
    con = duckdb.connect()
    rows = con.execute(
        f"select model, count(*) from read_parquet('{root}/*/*.parquet', hive_partitioning=true) "
        "group by model order by model"
    ).fetchall()
    assert [r[0] for r in rows] == ids and sum(r[1] for r in rows) == n
    # duckdb detects the partition by itself
    auto = con.execute(f"select count(distinct model) from read_parquet('{root}/**/*.parquet')").fetchone()[0]
    assert auto == len(ids)
    for lf in (pl.scan_parquet(root), pl.scan_parquet(f"{root}/**/*.parquet", hive_partitioning=True)):
        out = lf.group_by("model").len().collect()
        assert sorted(out["model"].to_list()) == ids and out["len"].sum() == n
    # typed query on the partition and a file column
    q = con.execute(
        f"select count(*) from read_parquet('{root}/*/*.parquet') "
        "where model = 'cubic_hardening+quadratic_damping' and method = 'time'"
    ).fetchone()[0]
    assert q == len(pdf[(pdf["model"] == "cubic_hardening+quadratic_damping") & (pdf["method"] == "time")])


def test_grid_files(run):
    d, cfg, _ = run
    for mid in grid.model_ids(cfg):
        g = json.loads((d / "results" / "grid" / f"{mid}.json").read_text())
        assert g["model"] == mid
        assert g["config"] == grid.model_config(cfg, mid)
        assert [p["param_id"] for p in g["points"]] == [p.param_id for p in grid.study_points(cfg, mid)]
        assert all(p["p_ref"] > 0 for p in g["points"])
        n_grid = sum(p["split"] == "train" for p in g["points"])
        # every design with its forces per grid point
        assert set(g["designs"]) == set(grid.designs(cfg, mid))
        p_ref = np.array([p["p_ref"] for p in g["points"]])
        for des in g["designs"].values():
            pa = np.array(des["p_amp"])
            assert pa.shape == (len(g["points"]), cfg["forces"]["levels"])
            pa, fa = pa[:n_grid], np.array(des["factors"])[:n_grid]  # the grid's (tests/test_test_set.py)
            assert (np.diff(pa, axis=1) > 0).all()
            np.testing.assert_allclose(pa, p_ref[:n_grid, None] * fa, rtol=1e-14)
            # blind design: the paired draws and the windows as placed, per grid point
            assert des["draw"][:n_grid] == [i % cfg["forces"]["draws"] for i in range(n_grid)]
            np.testing.assert_allclose(np.log10(pa[:, -1] / pa[:, 0]), des["span"][:n_grid], rtol=1e-12)
        # the sweep settings as the simulation jobs use them (the job sets threads)
        assert grid.batch(g, "time", 0).sweep_settings(1) == grid.sweep_settings(cfg, 1)


# --------------------------------------------------------------------------
# features, predictions, model
# --------------------------------------------------------------------------


def test_features(run):
    d, cfg, _ = run
    f = pd.read_parquet(d / "results" / "features.parquet")
    keys = ["model", "param_id", "method", "sweep", "noise", "n_levels", "replicate", "design"]
    assert set(keys) <= set(f.columns)
    assert sorted(f["model"].unique()) == sorted(grid.model_ids(cfg))
    assert set(f["n_levels"]) == set(cfg["features"]["n_levels"])
    assert np.allclose(sorted(f["noise"].unique()), sorted(cfg["features"]["noise"]))
    assert any(c.startswith("feat_") for c in f.columns)
    assert not f.duplicated(keys).any()


def test_predictions_grouped_folds(run):
    d, cfg, _ = run
    p = pd.read_parquet(d / "results" / "predictions.parquet")
    for c in ("true", "pred", "fold", "method", "param_id", "noise", "n_levels"):
        assert c in p.columns
    assert set(p["split"]) == {"train", "test", "strength_out"}
    assert (p.loc[p["split"] != "train", "fold"] == -1).all()
    p = p[p["split"] == "train"]  # the grid's out-of-fold rows
    assert (p["fold"] >= 0).all()
    assert set(p["fold"]) <= set(range(cfg["classifier"]["folds"]))
    # no parameter set in a training and a test fold at once
    folds_per_set = p.groupby(["method", "param_id"])["fold"].nunique()
    assert folds_per_set.max() == 1, folds_per_set[folds_per_set > 1]
    assert set(p["true"]) <= set(grid.model_ids(cfg))
    proba = [c for c in p.columns if c.startswith("proba__")]
    assert proba and np.allclose(p[proba].sum(axis=1), 1.0, atol=1e-4)


def test_saved_classifier(run):
    from obsstudy.learn import classify

    d, _, _ = run
    mdir = d / "results" / "model"
    assert mdir.is_dir() and any(mdir.iterdir())
    bundle = classify.load_model(mdir)
    f = pd.read_parquet(d / "results" / "features.parquet")
    out = bundle.predict(f.head(20))
    assert len(out) == 20


# --------------------------------------------------------------------------
# observability and confusion
# --------------------------------------------------------------------------


def _train_only_labels(d) -> set[tuple[str, str]]:
    """(method, label) pairs never held out in the CV (model.json cv_scores.train_only_labels)."""
    meta = json.loads((d / "results" / "model" / "model.json").read_text())
    return {(m, x) for m, mm in meta["methods"].items() for x in mm["cv_scores"]["train_only_labels"]}


def test_observability_table_has_every_model(run):
    d, cfg, _ = run
    t = pd.read_csv(d / "results" / "observability.csv")
    for meth in cfg["methods"]:
        got = set(t.loc[t["method"] == meth, "model"])
        assert got == set(grid.model_ids(cfg)), (meth, set(grid.model_ids(cfg)) - got)
    # "not measured" exactly for the labels the classifier never held out (one duplicate group)
    train_only = _train_only_labels(d)
    measured = [(m, x) not in train_only for m, x in zip(t["method"], t["model"])]
    assert t.loc[measured, "verdict"].isin(["possible", "not possible"]).all()
    assert (t.loc[[not x for x in measured], "verdict"] == "not measured").all()
    for c in (
        "n_curves",
        "detectability",
        "recall",
        "recall_lo",
        "recall_hi",
        "precision",
        "confused_with",
        "confused_share",
        "paper_verdict",
        "agreement",
    ):
        assert c in t.columns
    tm = t[measured]
    assert ((tm["recall_lo"] <= tm["recall"] + 1e-12) & (tm["recall"] <= tm["recall_hi"] + 1e-12)).all()
    assert t.loc[[not x for x in measured], "recall"].isna().all()
    paper = pd.read_csv(ROOT / "workflow" / "resources" / "paper_table2.csv")
    has = t[t["model"].isin(paper["model"])]
    assert has["paper_verdict"].notna().all()
    md = (d / "results" / "observability.md").read_text()
    for meth in cfg["methods"]:
        assert f"method: {meth}" in md
    for x, col in (("noise", "noise"), ("levels", "n_levels")):
        tr = pd.read_csv(d / jobs.trend_path(x))
        assert col in tr.columns and set(tr["model"]) == set(grid.model_ids(cfg))


def test_confusion_matrices(run):
    d, cfg, _ = run
    csvs = jobs.confusion_files(
        str(d / "results" / "confusion"), cfg["methods"], cfg["features"]["noise"], "csv"
    )
    assert len(csvs) == 3 * len(cfg["methods"]) * len(cfg["features"]["noise"])
    for f in csvs:
        cm = pd.read_csv(f, index_col=0)
        assert len(cm) > 0
        np.testing.assert_allclose(cm.sum(axis=1).to_numpy(), 1.0, atol=1e-9, err_msg=f)
        assert ((cm.to_numpy() >= 0) & (cm.to_numpy() <= 1)).all()
        assert Path(f).with_suffix(".png").stat().st_size > 1000
        if os.path.basename(f).startswith("model-"):
            meth = os.path.basename(f).split("-")[1]
            tested = set(grid.model_ids(cfg)) - {x for m, x in _train_only_labels(d) if m == meth}
            assert set(cm.index) == tested


# --------------------------------------------------------------------------
# figures and report
# --------------------------------------------------------------------------


def test_figures(run):
    d, cfg, _ = run
    fig = d / "results" / "figures"
    for mid in grid.model_ids(cfg):
        assert (fig / "linearity" / f"{mid}.png").stat().st_size > 1000
    for x in ("noise", "levels"):
        assert (fig / f"observability_vs_{x}.png").stat().st_size > 1000


def test_report(run):
    d, _, _ = run
    r = run_snakemake(d, "--report", "results/report.html", "--configfile", "config/quick.yaml", timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    html = d / "results" / "report.html"
    assert html.stat().st_size > 100_000
    text = html.read_text(errors="replace")
    assert "observability" in text.lower()
