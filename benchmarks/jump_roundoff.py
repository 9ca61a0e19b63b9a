"""Which swept-sine rows of a finished study are decided by round-off.

docs/physics.md ("Round-off at the clearance jumps"): a down sweep of
``clearance`` whose force is changed in its 12th digit ends on one of two
coexisting responses. This measures how many of a study's rows behave so:
every swept-sine row with a jump (``results/linearity``, method ``time``,
status ``ok``, ``jump``) is rerun with its force scaled by 1 + e for each e of
``--eps`` (default +-1e-12), with the study's own sweep settings and scaling
(``results/grid/ID.json``), and each row gets the spread of u_amp and of f_res
over the study's value and the perturbed ones (max / min - 1). A row *splits*
where a spread exceeds the convergence gate's step tolerance
(``convergence.tol_step`` of the configuration, default config.yaml: the
numerical error a converged row may have). One rule for every model.

Before the perturbed runs, the rerun at e = 0 of each model's first grid
point must give the study's rows bit for bit (else the rerun is not the study's
sweep and the script stops).

Run from the project root after ``make study``:
``python benchmarks/jump_roundoff.py --sweep down`` (all models; minutes on
two cores). Writes ``--out`` (CSV, one row per study row) and prints the
per-model counts.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from obsstudy.study import grid
from obsstudy.study.config import setting
from obsstudy.study.convergence import _rerun
from obsstudy.study.jobs import read_grid

#: the columns written per study row (spreads are max / min - 1 over the study's value and the reruns)
COLUMNS = (
    "model",
    "param_id",
    "grid_point",
    "design",
    "sweep",
    "level",
    "p_amp",
    "u_amp",
    "f_res",
    "u_amp_min",
    "u_amp_max",
    "f_res_min",
    "f_res_max",
    "spread_u",
    "spread_f",
    "splits",
)


def jump_rows(results: Path, models: list[str] | None, sweeps: tuple[str, ...]) -> pd.DataFrame:
    """The study's swept-sine rows with a jump (status ok), of ``models`` (None: all)."""
    cols = ["model", "param_id", "grid_point", "design", "sweep", "level", "p_amp", "u_amp", "f_res"]
    d = pd.read_parquet(
        results / "linearity",
        filters=[("method", "==", "time"), ("status", "==", "ok"), ("jump", "==", True)],
        columns=cols + ["params"],
    )
    d["model"] = d["model"].astype(str)
    d = d[d["sweep"].isin(sweeps)]
    if models:
        d = d[d["model"].isin(models)]
    return d.sort_values(["model", "param_id", "design", "sweep", "level"]).reset_index(drop=True)


def rerun(model_id: str, rows: pd.DataFrame, settings, scaling, eps: float, sweeps) -> pd.DataFrame:
    """u_amp [m], f_res [Hz] of the model's rows with the forces scaled by 1 + eps,
    indexed like ``rows``: the convergence gate's rerun (``convergence._rerun``, one
    ``simulate_batch`` call for all grid points, their levels by ascending force)."""
    points, params = [], {}
    levels = rows.drop_duplicates(["param_id", "design", "level"])  # a level of either sweep
    for gp, g in levels.groupby("grid_point", sort=True):
        g = g.sort_values("p_amp", kind="stable")
        points.append(
            (gp, g[["param_id", "design", "level"]].to_numpy(), g["p_amp"].to_numpy() * (1.0 + eps))
        )
        params[gp] = json.loads(g["params"].iloc[0])
    df = _rerun(model_id, points, params, settings, scaling, sweeps)
    keys = ["param_id", "design", "level", "sweep"]
    m = rows[keys].merge(
        df[keys + ["u_amp", "f_res"]], on=keys, how="left", validate="one_to_one", indicator=True
    )
    if (m["_merge"] != "both").any():
        raise RuntimeError(
            f"{model_id}: the rerun rows do not match the study's (param_id, design, level, sweep)"
        )
    return m.set_axis(rows.index)[["u_amp", "f_res"]]


def _spread(x: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.nanmax(x, axis=1) / np.nanmin(x, axis=1) - 1.0


def measure(results: Path, config: dict, models, sweeps, eps: list[float], threads: int) -> pd.DataFrame:
    """One row per study row (:data:`COLUMNS`); see the module doc."""
    tol = setting(config, "convergence", "tol_step")
    rows = jump_rows(results, models, sweeps)
    out = []
    for model_id, m in rows.groupby("model", sort=True):
        table = read_grid(results / "grid" / f"{model_id}.json")
        settings = grid.sweep_settings(table["config"], threads)
        scaling = grid.scaling(table["config"])
        t0 = time.perf_counter()
        first = m[m["grid_point"] == m["grid_point"].min()]
        same = rerun(model_id, first, settings, scaling, 0.0, sweeps)
        if not (
            np.array_equal(same["u_amp"], first["u_amp"]) and np.array_equal(same["f_res"], first["f_res"])
        ):
            raise RuntimeError(f"{model_id}: the rerun at e = 0 does not reproduce the study's rows")
        us, fs = [m["u_amp"].to_numpy()], [m["f_res"].to_numpy()]
        for e in eps:
            r = rerun(model_id, m, settings, scaling, e, sweeps)
            us.append(r["u_amp"].to_numpy())
            fs.append(r["f_res"].to_numpy())
        U, F = np.stack(us, axis=1), np.stack(fs, axis=1)
        o = m.drop(columns="params").copy()
        o["u_amp_min"], o["u_amp_max"] = U.min(axis=1), U.max(axis=1)
        o["f_res_min"], o["f_res_max"] = F.min(axis=1), F.max(axis=1)
        o["spread_u"], o["spread_f"] = _spread(U), _spread(F)
        o["splits"] = (o["spread_u"] > tol["u"]) | (o["spread_f"] > tol["f"])
        out.append(o[list(COLUMNS)])
        print(
            f"{model_id}: {int(o['splits'].sum())} of {len(o)} rows split "
            f"(largest spread u {np.nanmax(o['spread_u']):.2e}, f {np.nanmax(o['spread_f']):.2e}; "
            f"{time.perf_counter() - t0:.0f} s)",
            flush=True,
        )
    return pd.concat(out, ignore_index=True) if out else pd.DataFrame(columns=list(COLUMNS))


def main(argv=None) -> pd.DataFrame:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", type=Path, default=Path("results"), help="the study's results directory")
    ap.add_argument("--config", type=Path, default=Path("config.yaml"), help="the study's configuration")
    ap.add_argument("--models", nargs="*", help="model ids (default: every model with jump rows)")
    ap.add_argument("--sweep", choices=("up", "down", "both"), default="both")
    ap.add_argument("--eps", type=float, nargs="+", default=[1e-12, -1e-12], help="relative force changes")
    ap.add_argument("--threads", type=int, default=2, help="engine threads")
    ap.add_argument("--out", type=Path, default=Path("results/jump_roundoff.csv"))
    a = ap.parse_args(argv)
    for path in (a.results / "linearity", a.config):
        if not path.exists():
            sys.exit(f"jump_roundoff: {path} does not exist (run the study first: make study)")
    config = yaml.safe_load(a.config.read_text()) or {}
    sweeps = ("up", "down") if a.sweep == "both" else (a.sweep,)
    df = measure(a.results, config, a.models, sweeps, a.eps, a.threads)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = a.out.with_suffix(".tmp")
    df.to_csv(tmp, index=False)
    tmp.replace(a.out)
    n = int(df["splits"].sum()) if len(df) else 0
    print(f"{n} of {len(df)} jump rows split; written {a.out}")
    return df


if __name__ == "__main__":
    main()
