"""The study's jobs: one function per workflow rule (``workflow/scripts/*.py``).

Each ``run_*`` function is what one Snakemake job does: read its inputs,
call the package (grid, simulate, features, classify, observability,
plots) and write its outputs atomically. ``log`` (a path) receives the
job's log messages, warnings and anything printed.

Outputs (columns and units: docs/workflow.md):

* ``results/grid/ID.json`` (:func:`run_grid`): the model's resolved grid,
  force designs, reference forces and sweep settings, the only input of its
  simulation jobs (:func:`obsstudy.study.grid.table`);
* ``results/linearity/model=ID/METHOD-chunkNNN.parquet``
  (:func:`run_simulation_job`): linearity-plot rows (``obsstudy.io.COLUMNS``)
  plus the grid coordinates :data:`GRID_COLUMNS`; the directory is one
  hive-partitioned dataset (partition key ``model``);
* ``results/features.parquet``, ``results/predictions.parquet``,
  ``results/model/``, ``results/observability.{csv,md}``,
  ``results/confusion/*.{csv,png}`` and the figures.

Every output is written atomically (temporary file in the target directory,
then ``os.replace``): a job that fails or is killed leaves no partial file;
a temporary file left by a killed job is removed when the job reruns
(:func:`clear_stale_temp`). Column dictionary of every output: docs/data.md.
"""

from __future__ import annotations

import contextlib
import functools
import json
import logging
import os
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from ..io import METHODS, write_text
from . import grid

log = logging.getLogger("obsstudy.study")

#: grid columns added to the linearity rows: name -> (arrow type name, unit, meaning)
GRID_COLUMNS: dict[str, tuple[str, str, str]] = {
    "design": ("string", "", "force design name (config forces.designs)"),
    "grid_point": (
        "int32",
        "",
        "index of the parameter set in the model's grid (product order; the test set's continue it)",
    ),
    "grid_strength": (
        "int32",
        "",
        "rank of the grid point on the model's strength axis (grid.strength_rank; -1: test set)",
    ),
    "split": (
        "string",
        "",
        "train: a grid point (training and model selection); test: the independent test set",
    ),
    "grid_coords": (
        "string",
        "",
        "grid coordinates, JSON {parameter: scale factor of the default "
        "(or the value for {values: [...]} entries)}",
    ),
    "chunk": ("int32", "", "simulation job (chunk of the model's grid) that produced the row"),
    "p_ref": ("float64", "N", "reference force: HB phase-resonance force at the model's u_ref"),
    "force_factor": ("float64", "-", "p_amp / p_ref"),
    "window_draw": ("float64", "-", "blind design: index of the window draw (grid point mod forces.draws)"),
    "window_departure_target": (
        "float64",
        "-",
        "blind design: drawn departure of the window's HB plots from linear (NaN: rule reference)",
    ),
    "window_span_target": ("float64", "-", "blind design: drawn window span, decades of force"),
    "window_departure": (
        "float64",
        "-",
        "blind design: departure of the window's HB plots as placed",
    ),
    "window_span": ("float64", "-", "blind design: window span as placed (after a fold clip), decades"),
}

#: label levels of the confusion matrices
CONFUSION_LEVELS = ("model", "stiffness", "damping")


# --------------------------------------------------------------------------
# job plumbing
# --------------------------------------------------------------------------


@contextlib.contextmanager
def job_log(path: str | os.PathLike | None) -> Iterator[None]:
    """Send logging, warnings, stdout and stderr of a job to ``path`` (None: leave as is)."""
    if path is None:
        yield
        return
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a", buffering=1) as fh:
        handler = logging.StreamHandler(fh)
        handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
        root = logging.getLogger()
        old_level = root.level
        root.addHandler(handler)
        root.setLevel(logging.INFO)
        logging.captureWarnings(True)
        t0 = time.perf_counter()
        try:
            with contextlib.redirect_stdout(fh), contextlib.redirect_stderr(fh):
                yield
        except BaseException:
            log.exception("job failed after %.1f s", time.perf_counter() - t0)
            raise
        else:
            log.info("done in %.1f s", time.perf_counter() - t0)
        finally:
            logging.captureWarnings(False)
            root.removeHandler(handler)
            root.setLevel(old_level)


def clear_stale_temp(*paths) -> list[Path]:
    """Remove temporary files a killed writer of these outputs left behind.

    Every artifact is written to a temporary file next to it and renamed
    into place (``io.atomic_path``: ``.NAME.XXXXXXXX.tmp``; the classifier's
    files ``NAME.XXXXXXXX.tmp``), so a job killed while writing (SIGKILL,
    power loss) leaves no partial output but may leave such a temporary
    file. Inside ``results/linearity/`` that would break readers that take
    every file of the directory (``polars.scan_parquet(dir)``); the rerun of
    the job removes it before writing. A directory in ``paths`` is cleared of
    the temporary files directly in it. Returns the removed paths.
    """
    removed = []
    for path in paths:
        target = Path(path)
        if target.is_dir():
            cands = [q for q in target.glob("*.tmp") if q.is_file()]
        else:
            d = target.parent
            if not d.is_dir():
                continue
            cands = list(d.glob(f".{target.name}.*.tmp")) + list(d.glob(f"{target.name}.*.tmp"))
        for q in cands:
            with contextlib.suppress(FileNotFoundError):
                q.unlink()
                removed.append(q)
    if removed:
        log.warning(
            "removed %d temporary file(s) of an interrupted earlier run: %s",
            len(removed),
            ", ".join(str(q) for q in removed),
        )
    return removed


# --------------------------------------------------------------------------
# grid and simulation
# --------------------------------------------------------------------------

#: one model per compiled engine kernel family (smooth elements, Coulomb, hysteretic state)
WARMUP_MODELS = ("linear", "coulomb_friction", "elasto_slip")


def run_warmup(out_path, *, log_path=None) -> None:
    """Compile (or load from numba's cache) the HB and engine kernels once.

    Runs a tiny simulation of each of ``WARMUP_MODELS`` by both methods, so
    that the simulation jobs that start in parallel load the compiled
    kernels instead of each compiling them. Writes the timings as JSON.
    """
    from .. import __version__
    from ..physics.simulate import simulate_batch
    from ..physics.sweep import SweepSettings

    with job_log(log_path):
        clear_stale_temp(out_path)
        settings = SweepSettings(duration=0.5, band=(1.0, 2.0))
        times = {}
        for mid in WARMUP_MODELS:
            t0 = time.perf_counter()
            for method in METHODS:
                simulate_batch(mid, [{}], np.array([1.0]), method, settings=settings)
            times[mid] = round(time.perf_counter() - t0, 3)
            log.info("warm-up %s: %.1f s", mid, times[mid])
        write_text(
            out_path,
            json.dumps({"obsstudy_version": __version__, "seconds": times}, indent=1, sort_keys=True) + "\n",
        )


def run_grid(config: Mapping, model_id: str, out_path, *, log_path=None) -> None:
    """Write ``results/grid/ID.json`` (:func:`obsstudy.study.grid.table`): points,
    forces and sweep settings of the model's simulation jobs."""

    with job_log(log_path):
        clear_stale_temp(out_path)
        table = grid.table(config, model_id)
        log.info(
            "model %s: %d grid points, designs %s, jobs %s",
            model_id,
            len(table["points"]),
            list(table["designs"]),
            table["chunks"],
        )
        write_text(out_path, json.dumps(table, indent=1, sort_keys=True) + "\n")


def read_grid(path: str | os.PathLike) -> dict:
    """The grid table of one model (``results/grid/ID.json``, :func:`run_grid`)."""
    with open(path) as fh:
        return json.load(fh)


def simulate_job(grid_table: Mapping, method: str, chunk: int, threads: int | None = None) -> pd.DataFrame:
    """Linearity rows of one simulation job (all designs, levels and sweeps of a chunk),
    from the model's grid table (:func:`obsstudy.study.grid.table`)."""
    from ..physics.simulate import simulate_batch

    b = grid.batch(grid_table, method, chunk)
    settings = b.sweep_settings(threads)
    sc = grid.scaling(b.config)
    row_of = {p.param_id: i for i, p in enumerate(b.points)}
    strength = b.strength
    frames = []
    for d in b.designs:
        use = np.flatnonzero(np.isfinite(d.p_amp).all(axis=1))  # a test set has one design
        if not len(use):
            continue
        t0 = time.perf_counter()
        sets = [b.param_sets[i] for i in use]
        df = simulate_batch(b.model_id, sets, d.p_amp[use], method, settings=settings, scaling=sc)
        log.info(
            "%s %s chunk %d design %s: %d points x %d levels -> %d rows in %.1f s",
            b.model_id,
            method,
            chunk,
            d.name,
            len(use),
            d.factors.shape[1],
            len(df),
            time.perf_counter() - t0,
        )
        ii = np.array([row_of[pid] for pid in df["param_id"]], dtype=np.int64)
        pts = [b.points[i] for i in ii]
        lev = df["level"].to_numpy(np.int64)
        df["design"] = pd.Series([d.name] * len(df), dtype=object)
        df["grid_point"] = np.array([p.index for p in pts], dtype=np.int32)
        df["split"] = pd.Series([p.split for p in pts], dtype=object)
        df["grid_strength"] = np.array([strength[i] for i in ii], dtype=np.int32)
        df["grid_coords"] = pd.Series([p.coords_json for p in pts], dtype=object)
        df["chunk"] = np.int32(chunk)
        df["p_ref"] = d.p_ref[ii]
        df["force_factor"] = d.factors[ii, lev]
        for k, v in d.window.items():
            df[f"window_{k}"] = v[ii]
        frames.append(df)
    out = pd.concat(frames, ignore_index=True)
    out["chunk"] = out["chunk"].astype(np.int32)
    return out


#: the hive partition key of the linearity dataset (stored in the path, not in the files)
PARTITION_KEY = "model"


def run_simulation_job(
    grid_file: Mapping | str | os.PathLike,
    method: str,
    chunk: int,
    out_path,
    *,
    log_path=None,
    threads: int | None = None,
    fail_job: str | None = None,
) -> None:
    """One simulation job -> ``results/linearity/model=ID/METHOD-chunkNNN.parquet``.

    ``grid_file``: the model's grid table (``results/grid/ID.json``, or the
    dict :func:`obsstudy.study.grid.table` returns), the job's only input.
    ``fail_job``: config key ``debug.fail_job``; when it names this job
    (``MODEL/METHOD/CHUNK``) the job fails on purpose (tests of failure
    reporting), before anything is written.
    """
    from ..io import config_hash, write_parquet

    with job_log(log_path):
        table = grid_file if isinstance(grid_file, Mapping) else read_grid(grid_file)
        model_id = table["model"]
        if fail_job == f"{model_id}/{method}/{int(chunk)}":
            log.error("debug.fail_job: injected failure of simulation job %s", fail_job)
            raise RuntimeError(f"debug.fail_job: injected failure of simulation job {fail_job}")
        clear_stale_temp(out_path)
        df = simulate_job(table, method, int(chunk), threads)
        bad = df["status"] != "ok"
        log.info(
            "%d rows, %d flagged: %s", len(df), int(bad.sum()), df.loc[bad, "status"].value_counts().to_dict()
        )
        mc = table["config"]
        meta = {
            "model": model_id,
            "method": method,
            "chunk": str(int(chunk)),
            "study_config": json.dumps(mc, sort_keys=True),
            "config_hash": config_hash(mc),
        }
        # the model id is the hive partition (directory model=ID): not stored in
        # the file, so that every reader sees one 'model' column
        df = df.drop(columns=[PARTITION_KEY])
        write_parquet(
            df, out_path, metadata=meta, extra_docs={k: (u, d) for k, (_, u, d) in GRID_COLUMNS.items()}
        )


def partition_model(path: str | os.PathLike) -> str:
    """Model id of a linearity partition file from its ``model=ID`` directory."""
    parent = Path(path).parent.name
    key, sep, value = parent.partition("=")
    if key != PARTITION_KEY or not sep:
        raise ValueError(f"{path}: not in a '{PARTITION_KEY}=ID' partition directory")
    return value


def read_linearity(paths: Iterable[str | os.PathLike]) -> pd.DataFrame:
    """The linearity rows of the given partition files as one DataFrame.

    Reads exactly these files (not the whole directory, which may hold
    partitions of another configuration) and restores the ``model`` column
    from the partition directory, in first position as in ``io.COLUMNS``.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    tables = []
    for p in paths:
        t = pq.read_table(p)
        mid = partition_model(p)
        if PARTITION_KEY in t.column_names:
            t = t.drop([PARTITION_KEY])
        tables.append(t.add_column(0, PARTITION_KEY, pa.array([mid] * t.num_rows, pa.string())))
    if not tables:
        raise ValueError("no linearity files")
    return pa.concat_tables(tables, promote_options="default").to_pandas()


# --------------------------------------------------------------------------
# convergence gate
# --------------------------------------------------------------------------


def run_convergence(
    cfg_convergence: Mapping, grid_path, linearity_paths: Sequence, out_csv, *, log_path=None, threads=None
) -> None:
    """``results/convergence/ID.csv``: the model's sample rerun with a finer step and a slower
    rate, and its jump rows with round-off changes of the force, compared with its study rows
    (``obsstudy.study.convergence``)."""
    from . import convergence

    with job_log(log_path):
        clear_stale_temp(out_csv)
        table = json.loads(Path(grid_path).read_text())
        rows = read_linearity(linearity_paths)
        t0 = time.perf_counter()
        out = convergence.check_model(table, rows, dict(cfg_convergence), threads)
        s = convergence.summarize(out).iloc[0]
        log.info(
            "%s: %d rows; step: %d of %d gated rows failed; rate: %d of %d; converged %s; "
            "round-off: %d of %d jump rows two-valued; in %.1f s",
            table["model"],
            s["n_rows"],
            s["step_n_failed"],
            s["step_n_gated"],
            s["rate_n_failed"],
            s["rate_n_gated"],
            s["converged"],
            s["roundoff_n_two_valued"],
            s["roundoff_n_rows"],
            time.perf_counter() - t0,
        )
        write_text(out_csv, out.to_csv(index=False))


def run_convergence_summary(
    cfg_convergence: Mapping, model_csvs: Sequence, out_csv, out_summary, out_md, *, log_path=None
) -> None:
    """``results/convergence.csv`` (all models' rows), ``results/convergence_summary.csv`` and
    its markdown ``results/convergence.md`` (``convergence.to_markdown``)."""
    from . import convergence

    with job_log(log_path):
        clear_stale_temp(out_csv, out_summary, out_md)
        rows = pd.concat([pd.read_csv(p) for p in model_csvs], ignore_index=True)
        summ = convergence.summarize(rows)
        for r in summ.itertuples(index=False):
            log.info(
                "%s: converged %s (failed: step %d of %d, rate %d of %d)",
                r.model,
                r.converged,
                r.step_n_failed,
                r.step_n_gated,
                r.rate_n_failed,
                r.rate_n_gated,
            )
        write_text(out_csv, rows.to_csv(index=False))
        write_text(out_summary, summ.to_csv(index=False))
        c = dict(cfg_convergence)
        write_text(out_md, convergence.to_markdown(summ, c["tol_step"], c["tol_rate"]))


# --------------------------------------------------------------------------
# features and classifier
# --------------------------------------------------------------------------


def run_features(
    cfg_features: Mapping, seed: int, linearity_paths: Sequence, out_path, *, log_path=None
) -> None:
    """``results/features.parquet``: one row per curve, noise level, n_levels, replicate."""
    from ..io import write_parquet
    from ..learn import features

    with job_log(log_path):
        clear_stale_temp(out_path)
        lin = read_linearity(linearity_paths)
        log.info("%d linearity rows from %d files", len(lin), len(linearity_paths))
        feats = features.build_features(lin, dict(cfg_features), int(seed))
        log.info("%d feature rows (%d usable)", len(feats), len(features.usable(feats)))
        write_parquet(
            feats,
            out_path,
            metadata={"features_config": json.dumps(cfg_features, sort_keys=True), "seed": str(seed)},
        )


def run_classify(
    cfg_classifier: Mapping,
    seed: int,
    features_path,
    predictions_path,
    model_dir,
    *,
    singles_path=None,
    log_path=None,
) -> None:
    """``results/predictions.parquet`` and the trained classifier in ``results/model/``;
    ``singles_path`` (``results/predictions_singles.parquet``): the same evaluation with
    the single laws only (linear and the 15 nonlinearities, the paper's comparison set)."""
    from ..io import write_parquet
    from ..learn import classify

    with job_log(log_path):
        clear_stale_temp(predictions_path, model_dir, *([singles_path] if singles_path else []))
        feats = pd.read_parquet(features_path)
        meta = {"classifier_config": json.dumps(cfg_classifier, sort_keys=True), "seed": str(seed)}
        pred, bundle = classify.fit_evaluate(feats, dict(cfg_classifier), int(seed))
        log.info("%d predictions", len(pred))
        write_parquet(pred, predictions_path, metadata=meta)
        classify.save_model(bundle, model_dir)
        if singles_path is not None:
            single = feats[~feats["model"].astype(str).str.contains("+", regex=False)]
            ps, _ = classify.fit_evaluate(single, dict(cfg_classifier), int(seed))
            log.info("%d predictions of the %d single laws", len(ps), single["model"].nunique())
            write_parquet(ps, singles_path, metadata={**meta, "labels": "single laws only"})


# --------------------------------------------------------------------------
# observability, confusion matrices, figures
# --------------------------------------------------------------------------


def noise_tag(x: float) -> str:
    return f"{float(x):g}"


def confusion_files(out_dir: str, methods: Sequence[str], noise: Sequence[float], ext: str) -> list[str]:
    """Paths of the confusion matrices: ``{out_dir}/{level}-{method}-noise{noise}.{ext}``."""
    return [
        f"{out_dir}/{lv}-{m}-noise{noise_tag(s)}.{ext}"
        for lv in CONFUSION_LEVELS
        for m in methods
        for s in noise
    ]


#: trend tables and figures: their name (file names, wildcard ``x``) -> the column they run over
TREND_BY = {"noise": "noise", "levels": "n_levels"}


def trend_path(x: str) -> str:
    """Trend table of the observability against ``x`` (a key of ``TREND_BY``)."""
    return f"results/observability_vs_{x}.csv"


def run_observability(
    cfg_verdict: Mapping,
    predictions_path,
    paper_csv,
    out_csv,
    out_md,
    trend_csv: Mapping[str, str],
    *,
    features_path=None,
    linearity_paths: Sequence | None = None,
    convergence_path=None,
    convergence_rows_path=None,
    duplicates_csv=None,
    equivalence_csv=None,
    leakage_csv=None,
    missing_csv=None,
    model_dir=None,
    validation_csv=None,
    paper_rows_csv=None,
    singles_path=None,
    seed: int = 0,
    log_path=None,
) -> None:
    """``results/observability.{csv,md}`` (reference condition, per method and model)
    and the trend tables (``trend_csv``: x -> path, x in ``TREND_BY``).

    The verdicts are measured on the independent test set's predictions
    (``classify.evaluation_rows``). ``validation_csv``
    (``results/validation.csv``, ``learn.validation``): recall per label on the
    test set, in grouped CV and leave-one-strength-out (class recall, with the
    equivalence classes); the table gains ``recall_class_cv`` and
    ``recall_class_extrapolation`` from it. ``paper_rows_csv``
    (``results/paper_rows.csv``, ``observability.paper_rows``): every row of
    the paper's table at the window it speaks of (the table rebuilt per design),
    with ``singles_path`` (``results/predictions_singles.parquet``) beside the
    verdicts of the singles-only classifier.

    With ``linearity_paths`` and ``leakage_csv``: the leakage check of the force
    design (``learn.leakage``, ``seed``), a file and a section of the markdown;
    with ``missing_csv``, ``model_dir`` (the trained classifiers,
    ``results/model``) and ``features_path`` (its features configuration) also
    the missing-level check of the classifiers (``leakage.missing_levels_table``)
    in that section.

    With ``linearity_paths``: ``duplicates_csv`` / ``equivalence_csv``
    (``results/duplicates.csv``, ``results/equivalence.csv``: duplicate
    noise-free curves and labels indistinguishable by construction,
    ``learn.duplicates``) and the calibrated detection test
    (``learn.detection``, noise model and seed from the features file's
    metadata).

    ``features_path`` (``results/features.parquet``) and ``linearity_paths``
    (the partition files) give the table its counts of curves excluded from
    classification and the simulation flags behind them
    (``observability.exclusion_table``). ``convergence_path``
    (``results/convergence_summary.csv``) adds the convergence gate's
    per-model figures and ``converged`` (``convergence.join``); with
    ``convergence_rows_path`` (``results/convergence.csv``), ``linearity_paths``,
    ``model_dir`` and ``features_path`` also the round-off flip check of the
    classifiers (``learn.roundoff``: columns ``roundoff_*`` on the time rows)."""
    from ..io import atomic_path
    from ..learn import observability

    with job_log(log_path):
        clear_stale_temp(
            out_csv,
            out_md,
            *trend_csv.values(),
            *(
                p
                for p in (
                    duplicates_csv,
                    equivalence_csv,
                    leakage_csv,
                    missing_csv,
                    validation_csv,
                    paper_rows_csv,
                )
                if p
            ),
        )
        from ..learn.classify import evaluation_rows

        pred_all = pd.read_parquet(predictions_path)
        pred = evaluation_rows(pred_all)
        feats = pd.read_parquet(features_path) if features_path is not None else None
        lin = read_linearity(linearity_paths) if linearity_paths else None
        cfg = dict(cfg_verdict)
        cond = observability.reference_condition(pred, cfg)
        log.info("reference condition %s", cond)
        equiv = detect = leak = None
        # the features' configuration and the trained classifiers: read once for the
        # missing-level, detection and round-off checks
        md = fcfg = None
        if lin is not None and features_path is not None:
            from ..io import read_metadata

            md = read_metadata(features_path)
            fcfg = json.loads(md["features_config"])
        classifiers = None
        if lin is not None and model_dir is not None:
            from ..learn.classify import load_model

            classifiers = functools.cache(lambda: load_model(model_dir))
        if lin is not None:
            from ..learn import detection, duplicates, leakage

            if leakage_csv is not None:
                leak = leakage.leakage_table(lin, seed)
                with atomic_path(leakage_csv) as tmp:
                    leak.to_csv(tmp, index=False)
                log.info("leakage check of the force design: passed = %s", leakage.passed(leak))
            if missing_csv is not None and classifiers is not None and fcfg is not None:
                miss = leakage.missing_levels_table(lin, classifiers(), fcfg, seed)
                with atomic_path(missing_csv) as tmp:
                    miss.to_csv(tmp, index=False)
                log.info("missing-level check of the classifiers: passed = %s", bool(miss["passed"].all()))
                leak = (leak, miss)

            exp = duplicates.analyse(lin)
            equiv = duplicates.equivalence_table(exp, float(observability._cfg(cfg)["equivalence_share"]))
            for path, t in ((duplicates_csv, duplicates.duplicate_table(exp)), (equivalence_csv, equiv)):
                if path is not None:
                    with atomic_path(path) as tmp:
                        t.to_csv(tmp, index=False)
            if md is not None and cond["n_levels"] != "all":
                detect = detection.detection_table(lin, fcfg, int(md["seed"]), int(cond["n_levels"]), cfg)
                nocal = sorted(set(pred["method"].astype(str)) - set(detect[1].get("method", [])))
                if nocal:
                    log.warning(
                        "no linear curves for method(s) %s: no calibrated detection, verdicts 'not possible'",
                        nocal,
                    )
                for r in detect[1].itertuples(index=False):
                    log.info(
                        "detection %s noise %g: threshold %.4g on %d linear trials (%.1f %% above)",
                        r.method,
                        r.noise,
                        r.threshold,
                        r.n_calibration,
                        100 * r.calibration_false_alarm,
                    )
        table = observability.build_table(
            pred, paper_csv, cfg, features_df=feats, linearity_df=lin, equivalence=equiv, detection=detect
        )
        val = None
        if validation_csv is not None:
            from ..learn import validation

            classes = None
            if equiv is not None and len(equiv):
                classes = {(r.method, r.label): r.equivalence_class for r in equiv.itertuples(index=False)}
            c = observability._cfg(cfg)
            val = validation.validation_table(
                pred_all, cond, classes, float(c["confidence"]), int(c["bootstrap"])
            )
            with atomic_path(validation_csv) as tmp:
                val.to_csv(tmp, index=False)
            keep = {k: k.replace("recall_", "recall_class_") for k in ("recall_cv", "recall_extrapolation")}
            keep = {k: v for k, v in keep.items() if k in val}
            table = table.merge(
                val[["method", "model", *keep]].rename(columns=keep), on=["method", "model"], how="left"
            )
            val = (val, validation.ranked_first(pred_all, table, cond, classes))
        if convergence_path is not None:
            from . import convergence

            table = convergence.join(table, convergence.summary(convergence_path))
            if convergence_rows_path is not None and classifiers is not None and fcfg is not None:
                from ..learn import roundoff

                rows = pd.read_csv(convergence_rows_path)
                flips = roundoff.flips_table(
                    lin, rows[rows["refinement"] == convergence.ROUNDOFF], classifiers(), fcfg
                )
                for r in flips.itertuples(index=False):
                    log.info(
                        "round-off flip check %s: %d of %d test experiments with a two-valued row "
                        "change their predicted label; correct %d as simulated, %d-%d otherwise",
                        r.model,
                        r.n_changed,
                        r.n_experiments,
                        r.n_correct_before,
                        r.n_correct_min,
                        r.n_correct_max,
                    )
                table = roundoff.join(table, flips)
        if feats is not None:
            for r in table[table["n_excluded_all"] > 0].itertuples(index=False):
                log.info(
                    "%s %s: %d feature rows excluded (%s); %d at the reference condition",
                    r.method,
                    r.model,
                    r.n_excluded_all,
                    r.excluded_reasons_all,
                    r.n_excluded,
                )
        trends = {}
        for x, path in trend_csv.items():
            by = TREND_BY[x]
            trends[by] = observability.trend_table(pred, cfg, by=by)
            with atomic_path(path) as tmp:
                trends[by].to_csv(tmp, index=False)
        prow = None
        if paper_rows_csv is not None:
            windows = ["all", *(sorted(pred["design"].astype(str).unique()) if "design" in pred else [])]

            def by_window(p, known):
                """window -> the table of ``p`` at that window (``known``: tables already built)."""
                kw = dict(features_df=feats, linearity_df=lin, equivalence=equiv, detection=detect)
                return {
                    w: known[w]
                    if w in known
                    else observability.build_table(p, paper_csv, {**cfg, "design": w}, **kw)
                    for w in windows
                }

            singles = None
            if singles_path is not None:
                singles = by_window(evaluation_rows(pd.read_parquet(singles_path)), {})
            prow = observability.paper_rows(by_window(pred, {cond["design"]: table}), paper_csv, singles)
            with atomic_path(paper_rows_csv) as tmp:
                prow.to_csv(tmp, index=False)
        observability.write_table(table, out_csv, out_md, trends, detect, leak, val, prow)
        log.info("observability table: %d rows", len(table))


def run_confusion(
    cfg_verdict: Mapping,
    methods: Sequence[str],
    noise: Sequence[float],
    predictions_path,
    out_csv: Sequence[str],
    out_png: Sequence[str],
    *,
    log_path=None,
) -> None:
    """Row-normalised confusion matrices per label level, method and noise level,
    at the reference number of levels and design of the observability table."""
    from .. import plots
    from ..io import atomic_path
    from ..learn import observability

    with job_log(log_path):
        clear_stale_temp(*out_csv, *out_png)
        from ..learn.classify import evaluation_rows

        pred = evaluation_rows(pd.read_parquet(predictions_path))
        cond = observability.reference_condition(pred, dict(cfg_verdict))
        for key in ("n_levels", "design"):
            v = cond.get(key, "all")
            if key in pred and not (isinstance(v, str) and v == "all"):
                pred = pred[pred[key].astype(type(v)) == v]
        want_csv = confusion_files(os.path.dirname(out_csv[0]), methods, noise, "csv")
        want_png = confusion_files(os.path.dirname(out_png[0]), methods, noise, "png")
        if sorted(map(str, out_csv)) != sorted(want_csv) or sorted(map(str, out_png)) != sorted(want_png):
            raise ValueError("confusion outputs do not match obsstudy.study.confusion_files")
        k = 0
        for lv in CONFUSION_LEVELS:
            for m in methods:
                for s in noise:
                    cm = observability.confusion(pred, lv, method=m, noise=float(s))
                    with atomic_path(want_csv[k]) as tmp:
                        cm.to_csv(tmp)
                    n = int(((pred["method"] == m) & np.isclose(pred["noise"], float(s))).sum())
                    title = (
                        f"{lv} labels, method {m}, noise {noise_tag(s)}, "
                        f"{cond.get('n_levels')} levels ({n} curves)"
                    )
                    plots.confusion_figure(cm, want_png[k], title)
                    k += 1
        log.info("%d confusion matrices at %s", k, cond)


def run_linearity_figure(model_id: str, linearity_paths: Sequence, out_png, *, log_path=None) -> None:
    """``results/figures/linearity/ID.png``: the paper-style two-panel linearity plot."""
    from .. import plots

    with job_log(log_path):
        clear_stale_temp(out_png)
        df = read_linearity(linearity_paths)
        plots.linearity_figure(df, model_id, out_png)


def run_trend_figure(table_csv, x: str, out_png, *, log_path=None) -> None:
    """``results/figures/observability_vs_{noise,levels}.png`` from a trend table
    (``x``: its column, 'noise' or 'n_levels')."""
    from .. import plots

    with job_log(log_path):
        clear_stale_temp(out_png)
        table = pd.read_csv(table_csv)
        plots.observability_trend(table, out_png, x)


# --------------------------------------------------------------------------
# techniques beyond the linearity plot (learn.techniques)
# --------------------------------------------------------------------------


#: the study-wide outputs of the technique comparison (``run_techniques``)
TECHNIQUE_OUTPUTS = {
    "summary": "results/techniques.csv",
    "md": "results/techniques.md",
    "first": "results/techniques_first.csv",
    "split": "results/techniques_split.csv",
    "figure": "results/figures/techniques.png",
}


def technique_dir(technique: str) -> str:
    """Directory of one technique's classifier, predictions and table (``results/techniques/<t>``)."""
    return f"results/techniques/{technique}"


def technique_predictions(technique: str) -> str:
    """Predictions of a technique (the plot's are the study's ``results/predictions.parquet``)."""
    return (
        "results/predictions.parquet"
        if technique == "plot"
        else f"{technique_dir(technique)}/predictions.parquet"
    )


def technique_confusion_paths(technique: str, methods: Sequence[str]) -> list[str]:
    """Confusion matrices (model labels, reference condition) of a technique, one per method that has it."""
    from ..learn.techniques import methods_of

    return [f"{technique_dir(technique)}/confusion-{m}.csv" for m in methods_of(technique, methods)]


def technique_table_path(technique: str) -> str:
    """Observability table of a technique (``learn.technique_tables.technique_table``)."""
    return f"{technique_dir(technique)}/observability.csv"


def run_classify_technique(
    cfg_classifier: Mapping,
    seed: int,
    technique: str,
    features_path,
    predictions_path,
    model_dir,
    *,
    log_path=None,
) -> None:
    """Predictions and the saved classifier of one technique (``classify.fit_evaluate``)."""
    from ..io import write_parquet
    from ..learn import classify

    with job_log(log_path):
        clear_stale_temp(predictions_path, model_dir)
        feats = pd.read_parquet(features_path)
        pred, bundle = classify.fit_evaluate(feats, dict(cfg_classifier), int(seed), technique)
        log.info("technique %s: %d predictions, methods %s", technique, len(pred), sorted(bundle.methods))
        meta = {
            "classifier_config": json.dumps(cfg_classifier, sort_keys=True),
            "seed": str(seed),
            "technique": technique,
        }
        write_parquet(pred, predictions_path, metadata=meta)
        classify.save_model(bundle, model_dir)


def run_techniques(
    cfg_verdict: Mapping,
    predictions: Mapping[str, str],
    features_path,
    equivalence_csv,
    out_tables: Mapping[str, str],
    out_summary,
    out_first,
    out_split,
    out_md,
    out_figure,
    out_confusion: Sequence[str] = (),
    *,
    log_path=None,
) -> None:
    """Per technique its observability table (``out_tables``: technique -> csv), the
    long summary (``out_md``: its markdown; ``out_figure``: ``plots.technique_figure``),
    the wide table with the first technique that makes each model observable and
    the equivalence classes each technique splits (``learn.technique_tables``);
    ``out_confusion``: the confusion matrices of ``technique_confusion_paths`` (model
    labels, test set at the reference condition)."""
    from ..io import atomic_path
    from ..learn import observability
    from ..learn import technique_tables as tt
    from ..learn.classify import evaluation_rows
    from ..learn.features import at_condition

    with job_log(log_path):
        clear_stale_temp(
            *out_tables.values(), out_summary, out_first, out_split, out_md, out_figure, *out_confusion
        )
        feats = pd.read_parquet(features_path)
        equiv = pd.read_csv(equivalence_csv)
        tables, conf = {}, {}
        for t, path in predictions.items():
            pred = pd.read_parquet(path)
            tables[t] = tt.technique_table(pred, t, cfg_verdict, feats)
            ev = evaluation_rows(pred)
            ev = at_condition(ev, observability.reference_condition(ev, dict(cfg_verdict)))
            for m in sorted(ev["method"].astype(str).unique()):
                conf[f"{technique_dir(t)}/confusion-{m}.csv"] = observability.confusion(ev, "model", method=m)
            log.info("technique %s: %d possible", t, int((tables[t]["verdict"] == "possible").sum()))
        summary = tt.summary_table(tables, equiv)
        outs = [(out_tables[t], tables[t]) for t in tables]
        outs += [
            (out_summary, summary),
            (out_first, tt.first_technique(summary)),
            (out_split, tt.split_table(summary)),
        ]
        if sorted(conf) != sorted(map(str, out_confusion)):
            raise ValueError("technique confusion outputs do not match jobs.technique_confusion_paths")
        for path, df in outs:
            with atomic_path(path) as tmp:
                df.to_csv(tmp, index=False)
        for path, cm in conf.items():
            with atomic_path(path) as tmp:
                cm.to_csv(tmp)
        t0 = next(iter(tables.values()))
        cond = f"noise {t0['noise'].iloc[0]}, {t0['n_levels'].iloc[0]} levels, design {t0['design'].iloc[0]}"
        write_text(out_md, tt.markdown(summary, tt.split_table(summary), cond))
        from .. import plots

        plots.technique_figure(summary, out_figure)
