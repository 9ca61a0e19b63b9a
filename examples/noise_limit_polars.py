#!/usr/bin/env python
"""At which measurement-noise level does each model stop being identifiable? (polars)

The same question and answer as ``noise_limit_duckdb.py``, with polars: from
``RESULTS/predictions.parquet`` (the independent test set's rows, ``split`` =
``test``), at the largest number of force levels (or
``--n-levels``), the recall (share of a model's classified curves predicted
as exactly its id) per method, true model id and noise level (relative
standard deviation of the measured force and amplitude), and the lowest
noise level at which it falls below ``--threshold`` (default 0.5), or
``never``.

    python examples/noise_limit_polars.py [--results DIR] [--threshold 0.5] [--csv PATH]

Prints one row per (method, model): ``n_curves`` (at the lowest noise),
``recall@NOISE`` per noise level and ``noise_limit``; ``--csv`` writes the
long table (method, model, n_levels, noise, n_curves, recall, noise_limit).
Needs only polars.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import polars as pl


def noise_limits(predictions: Path, threshold: float = 0.5, n_levels: int | None = None) -> pl.DataFrame:
    """Long table: method, model, n_levels, noise, n_curves, recall, noise_limit (str)."""
    lf = pl.scan_parquet(predictions).filter(pl.col("split") == "test")  # the independent test set
    nl = n_levels if n_levels is not None else lf.select(pl.col("n_levels").max()).collect().item()
    rec = (
        lf.filter(pl.col("n_levels") == nl)
        .group_by("method", pl.col("true").alias("model"), "noise")
        .agg(
            pl.len().alias("n_curves"),
            (pl.col("pred") == pl.col("true")).cast(pl.Float64).mean().alias("recall"),
        )
        .collect()
    )
    if rec.is_empty():
        raise ValueError(f"{predictions}: no predictions with n_levels = {nl}")
    lim = (
        rec.filter(pl.col("recall") < threshold)
        .group_by("method", "model")
        .agg(pl.col("noise").min().alias("limit"))
    )
    return (
        rec.join(lim, on=["method", "model"], how="left")
        .with_columns(
            pl.lit(int(nl)).alias("n_levels"),
            pl.when(pl.col("limit").is_null())
            .then(pl.lit("never"))
            .otherwise(pl.col("limit").map_elements(lambda x: f"{x:g}", return_dtype=pl.String))
            .alias("noise_limit"),
        )
        .select("method", "model", "n_levels", "noise", "n_curves", "recall", "noise_limit")
        .sort("method", "model", "noise")
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--results", type=Path, default=Path("results"))
    ap.add_argument("--threshold", type=float, default=0.5)
    ap.add_argument("--n-levels", type=int, default=None)
    ap.add_argument("--csv", type=Path, default=None)
    a = ap.parse_args(argv)
    pred = a.results / "predictions.parquet"
    if not pred.is_file():
        print(
            f"noise_limit: error: {pred} not found (--results: the study's results directory)",
            file=sys.stderr,
        )
        return 2
    try:
        long = noise_limits(pred, a.threshold, a.n_levels)
    except ValueError as e:
        print(f"noise_limit: error: {e}", file=sys.stderr)
        return 2
    wide = long.with_columns(
        pl.format(
            "recall@{}", pl.col("noise").map_elements(lambda x: f"{x:g}", return_dtype=pl.String)
        ).alias("col")
    ).pivot(on="col", index=["method", "model", "noise_limit"], values="recall")
    first = long.sort("noise").group_by("method", "model").agg(pl.col("n_curves").first())
    wide = wide.join(first, on=["method", "model"]).sort("method", "model")
    cols = (
        ["method", "model", "n_curves"]
        + [c for c in wide.columns if c.startswith("recall@")]
        + ["noise_limit"]
    )
    with pl.Config(
        tbl_rows=-1,
        tbl_cols=-1,
        float_precision=3,
        tbl_hide_dataframe_shape=True,
        fmt_str_lengths=80,
        tbl_width_chars=250,
        tbl_hide_column_data_types=True,
    ):
        print(
            f"noise limit: lowest noise level with recall < {a.threshold:g} "
            f"(n_levels = {long['n_levels'][0]})"
        )
        print(wide.select(cols))
    if a.csv is not None:
        long.write_csv(a.csv)
        print(f"written: {a.csv}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
