"""examples/noise_limit_duckdb.py on the quick study's results, checked against pandas."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from conftest import ROOT

SCRIPT = ROOT / "examples" / "noise_limit_duckdb.py"

pytestmark = pytest.mark.slow


def _expected(pred: pd.DataFrame, threshold: float, n_levels: int | None) -> pd.DataFrame:
    """The same answer with pandas: recall per (method, model, noise), lowest noise below."""
    pred = pred[pred["split"] == "test"]  # the examples read the independent test set
    nl = int(pred["n_levels"].max()) if n_levels is None else n_levels
    d = pred[pred["n_levels"] == nl].assign(hit=lambda x: x["pred"] == x["true"])
    rec = d.groupby(["method", "true", "noise"])["hit"].agg(["mean", "size"]).reset_index()
    rows = []
    for (method, model), g in rec.groupby(["method", "true"], sort=True):
        g = g.sort_values("noise")
        below = g.loc[g["mean"] < threshold, "noise"]
        row = {"method": method, "model": model, "n_levels": nl, "n_curves": int(g["size"].iloc[0])}
        row.update({f"recall_noise_{s:g}": m for s, m in zip(g["noise"], g["mean"])})
        row["noise_limit"] = "never" if below.empty else f"{below.min():g}"
        rows.append(row)
    return pd.DataFrame(rows)


def _run(results, *args):
    return subprocess.run(
        [sys.executable, str(SCRIPT), "--results", str(results), *args],
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.mark.parametrize("threshold, n_levels", [(0.5, None), (0.9, None), (0.9, 4)])
def test_noise_limit_matches_pandas(quick_results, tmp_path, threshold, n_levels):
    out = tmp_path / "limit.csv"
    args = ["--csv", str(out), "--threshold", str(threshold)]
    if n_levels is not None:
        args += ["--n-levels", str(n_levels)]
    r = _run(quick_results, *args)
    assert r.returncode == 0, r.stderr
    got = pd.read_csv(out, keep_default_na=False, dtype={"noise_limit": str})
    pred = pd.read_parquet(quick_results / "predictions.parquet")
    want = _expected(pred, threshold, n_levels)
    assert list(got.columns) == list(want.columns)
    test = pred[pred["split"] == "test"]
    assert len(got) == test[["method", "true"]].drop_duplicates().shape[0] == len(want)
    pd.testing.assert_frame_equal(
        got.drop(columns=[c for c in got if c.startswith("recall")]),
        want.drop(columns=[c for c in want if c.startswith("recall")]),
        check_dtype=False,
    )
    rc = [c for c in got if c.startswith("recall_noise_")]
    assert len(rc) == pred["noise"].nunique()
    np.testing.assert_allclose(got[rc].to_numpy(float), want[rc].to_numpy(float), rtol=0, atol=1e-12)
    # the printed table has the same limits
    lines = {tuple(ln.split()[:2]): ln.split()[-1] for ln in r.stdout.splitlines()[3:] if ln.strip()}
    assert {k: v for k, v in lines.items() if k[0] in set(want["method"])} == {
        (a, b): c for a, b, c in zip(want["method"], want["model"], want["noise_limit"])
    }
    if threshold == 0.9:
        # a strict threshold: some models are lost within the studied noise range
        assert (want["noise_limit"] != "never").any()


def test_noise_limit_errors(quick_results, tmp_path):
    r = _run(tmp_path)
    assert r.returncode == 2 and "predictions.parquet not found" in r.stderr
    r = _run(quick_results, "--n-levels", "5")
    assert r.returncode == 2 and "no predictions with n_levels = 5" in r.stderr
    r = _run(quick_results, "--threshold", "1.5")
    assert r.returncode == 2 and "--threshold" in r.stderr


POLARS_SCRIPT = ROOT / "examples" / "noise_limit_polars.py"


@pytest.mark.parametrize("threshold", [0.5, 0.9])
def test_polars_example_agrees(quick_results, tmp_path, threshold):
    out = tmp_path / "long.csv"
    r = subprocess.run(
        [
            sys.executable,
            str(POLARS_SCRIPT),
            "--results",
            str(quick_results),
            "--threshold",
            str(threshold),
            "--csv",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    got = pd.read_csv(out, keep_default_na=False, dtype={"noise_limit": str})
    want = _expected(pd.read_parquet(quick_results / "predictions.parquet"), threshold, None)
    lim = got.drop_duplicates(["method", "model"])[["method", "model", "noise_limit"]]
    pd.testing.assert_frame_equal(
        lim.reset_index(drop=True), want[["method", "model", "noise_limit"]].reset_index(drop=True)
    )
    for _, w in want.iterrows():
        g = got[(got["method"] == w["method"]) & (got["model"] == w["model"])]
        for _, row in g.iterrows():
            assert row["recall"] == pytest.approx(w[f"recall_noise_{row['noise']:g}"], abs=1e-12)
    assert "cubic_hardening+quadratic_damping" in r.stdout  # names printed in full
