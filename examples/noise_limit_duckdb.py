#!/usr/bin/env python
"""At which measurement-noise level does each model stop being identifiable?

Reads the study's predictions of its independent test set
(``RESULTS/predictions.parquet``, rows with ``split = 'test'``: one row per
classified curve x noise level x number of levels x replicate; columns in
docs/data.md) with DuckDB and, at the largest number of force
levels in the file (or ``--n-levels``), computes per method and true model id
the **recall** (share of the model's curves predicted as exactly its id) at
every noise level, pooled over force designs and replicates, and the
**noise limit**: the lowest noise level (relative standard deviation of the
measured force and amplitude, ``features.noise``) at which the recall falls
below ``--threshold`` (default 0.5), or ``never`` if it stays at or above it
over the studied noise range. A limit equal to the lowest noise level means
the model is not identifiable even with the least noise studied.

Recall here is over the classified curves; curves excluded from
classification (too few valid force levels; ``n_excluded`` in
observability.csv) are not in the predictions and not counted.

    python examples/noise_limit_duckdb.py                       # results/ of the study
    python examples/noise_limit_duckdb.py --results DIR --csv noise_limit.csv

Output: a table on stdout with one row per (method, model): ``n_curves``
(classified curves at the lowest noise level), ``recall@NOISE`` for each
noise level and ``noise_limit``; ``--csv PATH`` writes the same table (recall
columns ``recall_noise_NOISE``). Needs only duckdb.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path

import duckdb

#: recall (share of curves predicted as their own id) below which a model counts as lost
DEFAULT_THRESHOLD = 0.5

#: recall per (method, model, noise) at one number of levels, with each model's noise limit
QUERY = """
with p as (select * from read_parquet($path) where split = 'test'),
nl as (select coalesce($n_levels, max(n_levels)) as n from p),
r as (
    select method, "true" as model, noise, count(*) as n_curves,
           avg(case when pred = "true" then 1.0 else 0.0 end) as recall
    from p, nl
    where p.n_levels = nl.n
    group by method, "true", noise
),
lim as (
    select method, model, min(noise) filter (where recall < $threshold) as noise_limit
    from r
    group by method, model
)
select r.method, r.model, r.noise, r.n_curves, r.recall, lim.noise_limit, nl.n as n_levels
from r join lim using (method, model), nl
order by r.method, r.model, r.noise
"""


def noise_limits(
    predictions: Path, threshold: float = DEFAULT_THRESHOLD, n_levels: int | None = None
) -> dict:
    """The answer as a dict: ``n_levels``, ``noise`` (levels studied), ``threshold``, ``rows``.

    ``rows``: one dict per (method, model), ordered by method and model, with
    ``method``, ``model``, ``n_curves`` (classified curves at the lowest noise
    level), ``recall`` ({noise: recall}) and ``noise_limit`` (float, or None
    for 'never'). Raises ValueError if no prediction has ``n_levels``.
    """
    con = duckdb.connect()
    rec = con.execute(
        QUERY, {"path": str(predictions), "n_levels": n_levels, "threshold": float(threshold)}
    ).fetchall()
    if not rec:
        have = [
            r[0]
            for r in con.execute(
                "select distinct n_levels from read_parquet($path) order by 1", {"path": str(predictions)}
            ).fetchall()
        ]
        raise ValueError(f"{predictions}: no predictions with n_levels = {n_levels}; present: {have}")
    rows = {}
    for method, model, noise, n, recall, lim, _ in rec:
        r = rows.setdefault(
            (method, model),
            {"method": method, "model": model, "n_curves": n, "recall": {}, "noise_limit": lim},
        )
        r["recall"][noise] = recall
    return {
        "n_levels": int(rec[0][6]),
        "noise": sorted({r[2] for r in rec}),
        "threshold": float(threshold),
        "rows": list(rows.values()),
    }


def _fmt_noise(x: float) -> str:
    return f"{x:g}"


def _fmt_limit(x) -> str:
    return "never" if x is None else _fmt_noise(x)


def format_table(ans: dict) -> str:
    """Fixed-width text table of :func:`noise_limits`' answer."""
    head = (
        ["method", "model", "n_curves"] + [f"recall@{_fmt_noise(s)}" for s in ans["noise"]] + ["noise_limit"]
    )
    body = []
    for r in ans["rows"]:
        rec = [("" if s not in r["recall"] else f"{r['recall'][s]:.3f}") for s in ans["noise"]]
        body.append([r["method"], r["model"], str(r["n_curves"])] + rec + [_fmt_limit(r["noise_limit"])])
    w = [max(len(h), *(len(b[i]) for b in body)) for i, h in enumerate(head)]

    def line(cells):
        return "  ".join(c.ljust(w[i]) if i < 2 else c.rjust(w[i]) for i, c in enumerate(cells))

    out = [
        f"noise limit: lowest noise level with recall < {ans['threshold']:g} "
        f"(n_levels = {ans['n_levels']}; 'never' = identifiable over the studied range)",
        line(head),
        line(["-" * x for x in w]),
    ]
    return "\n".join(out + [line(b) for b in body])


def write_csv(ans: dict, path: Path) -> None:
    """The table as CSV (``recall_noise_NOISE`` columns; ``noise_limit`` 'never' or a number)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            ["method", "model", "n_levels", "n_curves"]
            + [f"recall_noise_{_fmt_noise(s)}" for s in ans["noise"]]
            + ["noise_limit"]
        )
        for r in ans["rows"]:
            w.writerow(
                [r["method"], r["model"], ans["n_levels"], r["n_curves"]]
                + [repr(r["recall"][s]) if s in r["recall"] else "" for s in ans["noise"]]
                + [_fmt_limit(r["noise_limit"])]
            )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--results",
        type=Path,
        default=Path("results"),
        help="the study's results directory (default: results)",
    )
    ap.add_argument(
        "--threshold",
        type=float,
        default=DEFAULT_THRESHOLD,
        help="recall below which a model is lost (default: 0.5)",
    )
    ap.add_argument(
        "--n-levels",
        type=int,
        default=None,
        help="number of force levels seen (default: the largest in the file)",
    )
    ap.add_argument("--csv", type=Path, default=None, help="also write the table to this CSV file")
    a = ap.parse_args(argv)
    pred = a.results / "predictions.parquet"
    if not pred.is_file():
        print(
            f"noise_limit: error: {pred} not found (--results: the study's results directory, "
            "holding predictions.parquet)",
            file=sys.stderr,
        )
        return 2
    if not (0 < a.threshold <= 1 and math.isfinite(a.threshold)):
        print(f"noise_limit: error: --threshold must be in (0, 1], got {a.threshold}", file=sys.stderr)
        return 2
    try:
        ans = noise_limits(pred, a.threshold, a.n_levels)
    except ValueError as e:
        print(f"noise_limit: error: {e}", file=sys.stderr)
        return 2
    print(format_table(ans))
    if a.csv is not None:
        write_csv(ans, a.csv)
        print(f"\nwritten: {a.csv}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
