"""Faults and reruns: atomic artifacts, a killed study, reproducibility, diverging simulations.

* Writers (``io.write_parquet``, ``io.atomic_path``, the study's JSON, the
  observability table, the figures, the saved classifier) that fail while
  writing leave no partial file and no temporary file, and keep an older
  version intact; a writer killed with SIGKILL mid-write leaves at most a
  hidden temporary file, which readers of the dataset skip and the rerun of
  the job removes.
* The quick study killed (SIGKILL to its process group) as soon as its first
  simulation output exists, then resumed up to the classifier
  (``results/predictions.parquet``), gives the same values as an
  uninterrupted run (results/linearity, features, predictions) and the same
  provenance: two runs from scratch in separate copies, one of them
  interrupted, agree. (The kill hits simulation jobs; what is downstream of
  the classifier, the gate, the tables and the figures, is a function of
  these outputs and is compared between two complete runs from scratch in
  tests/test_slurm.py.)
* A simulation that diverges is a flagged row, the feature row of its curve
  is excluded and the observability table counts it.

Cost: the shared quick study of tests/conftest.py plus the killed run's
simulations and classifier (about half a quick study: its gate, technique
classifiers and figures are not rerun).
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from conftest import QUICK_ARGS, ROOT, SNAKEMAKE, copy_workflow, failed_logs, local_env, run_snakemake
from obsstudy import io
from obsstudy.learn import features as F
from obsstudy.learn import observability
from obsstudy.study import grid, jobs
from synthetic import synthetic_linearity

PAPER = ROOT / "workflow" / "resources" / "paper_table2.csv"

#: sort keys of the linearity rows (a row: curve x level x hb root)
LINEARITY_KEYS = ["model", "param_id", "design", "method", "sweep", "level", "branch"]
#: what the killed run is resumed to: every simulation, the features and the classifier
#: (a target goes before ``--configfile``, which takes every word after it as a file)
RESUME_TARGET = "results/predictions.parquet"


# --------------------------------------------------------------------------
# (a) atomic writers
# --------------------------------------------------------------------------


def _disk_full(*_a, **_k):
    raise OSError(errno.ENOSPC, "No space left on device (injected)")


def _partial_then_fail(write_target_arg: int | str):
    """A replacement writer that writes half a file to its target and fails (disk full)."""

    def bad(*args, **kwargs):
        target = kwargs[write_target_arg] if isinstance(write_target_arg, str) else args[write_target_arg]
        if hasattr(target, "write"):
            target.write(b"PAR1 half a file")
            target.flush()
        else:
            Path(target).write_bytes(b"PAR1 half a file")
        _disk_full()

    return bad


def _files(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def _small_df():
    return pd.DataFrame(
        {
            "model": ["linear"] * 3,
            "level": np.arange(3, dtype=np.int32),
            "p_amp": [1.0, 2.0, 3.0],
            "status": ["ok"] * 3,
        }
    )


def _writer_cases():
    """(name, patch (obj, attr, replacement) list, write(path), file suffix)."""
    import matplotlib.figure
    import pyarrow.parquet as pq

    from obsstudy import plots

    def parquet(path):
        io.write_parquet(_small_df(), path, metadata={"k": "v"})

    def grid_json(path):
        io.write_text(path, json.dumps({"a": 1}))

    def obs_table(path):
        t = pd.DataFrame({"method": ["hb"], "model": ["linear"], "n_curves": [3]})
        observability.write_table(t, path)

    def figure(path):
        cm = pd.DataFrame(
            [[1.0, 0.0], [0.5, 0.5]],
            index=["linear", "cubic_hardening"],
            columns=["linear", "cubic_hardening"],
        )
        plots.confusion_figure(cm, path, "t")

    def csv_via_atomic_path(path):  # trend and confusion CSVs of the study
        with io.atomic_path(path) as tmp:
            _small_df().to_csv(tmp, index=False)

    return [
        ("write_parquet", [(pq, "write_table", _partial_then_fail(1))], parquet, ".parquet"),
        (
            "study_json",
            [(Path, "write_text", lambda self, *a, **k: (Path.write_bytes(self, b'{"a": '), _disk_full()))],
            grid_json,
            ".json",
        ),
        (
            "observability_csv",
            [
                (
                    Path,
                    "write_text",
                    lambda self, *a, **k: (Path.write_bytes(self, b"method,mo"), _disk_full()),
                )
            ],
            obs_table,
            ".csv",
        ),
        (
            "figure",
            [
                (
                    matplotlib.figure.Figure,
                    "savefig",
                    lambda self, fname, **k: (Path(fname).write_bytes(b"\x89PNG half"), _disk_full()),
                )
            ],
            figure,
            ".png",
        ),
        (
            "atomic_path_csv",
            [(pd.DataFrame, "to_csv", lambda self, p, **k: (Path(p).write_bytes(b"model,le"), _disk_full()))],
            csv_via_atomic_path,
            ".csv",
        ),
    ]


@pytest.mark.parametrize("case", _writer_cases(), ids=lambda c: c[0])
@pytest.mark.parametrize("existing", [False, True], ids=["new", "existing"])
def test_failing_writer_leaves_no_partial_file(tmp_path, monkeypatch, case, existing):
    name, patches, write, suffix = case
    target = tmp_path / "out" / f"artifact{suffix}"
    target.parent.mkdir()
    if existing:
        write(target)  # a complete older version
    before = _files(tmp_path)
    for obj, attr, repl in patches:
        monkeypatch.setattr(obj, attr, repl)
    with pytest.raises(OSError) as e:
        write(target)
    assert e.value.errno == errno.ENOSPC
    monkeypatch.undo()
    # nothing new, nothing changed: no partial target, no temporary file
    assert _files(tmp_path) == before
    assert target.exists() == existing


def test_failing_model_save_leaves_no_partial_file(tmp_path, monkeypatch):
    import joblib

    from obsstudy.learn import classify

    lin = synthetic_linearity(["linear", "cubic_hardening"], n_params=4, levels=6, seed=1)
    feats = F.build_features(lin, {"noise": [0.0], "n_levels": [6]}, seed=1)
    # the synthetic laws are scale-invariant (one distinct curve per label): group by
    # parameter set, as this test is about the writer, not the validation design
    feats = feats.drop(columns=F.GROUP_COLUMN)
    _, bundle = classify.fit_evaluate(feats, {"candidates": ["logreg"], "folds": 2}, seed=1)
    d = tmp_path / "model"
    classify.save_model(bundle, d)
    before = _files(tmp_path)
    monkeypatch.setattr(joblib, "dump", _partial_then_fail(1))
    with pytest.raises(OSError):
        classify.save_model(bundle, d)
    monkeypatch.undo()
    assert _files(tmp_path) == before
    classify.load_model(d)  # the older bundle is intact


KILLED_WRITER = textwrap.dedent("""
    import sys, time
    import pandas as pd
    from obsstudy import io
    real = io.pq.write_table
    def slow(table, where, **kw):
        real(table, where, **kw)
        with open(where, "r+b") as fh:       # keep it half written
            fh.truncate(max(1, fh.seek(0, 2) // 2))
        print("writing", flush=True)
        time.sleep(600)
    io.pq.write_table = slow
    df = pd.DataFrame({"stiffness": ["linear"] * 1000, "level": range(1000)})
    io.write_parquet(df, sys.argv[1])
""")


def test_writer_killed_mid_write(tmp_path):
    """SIGKILL while a partition file is written: no partial file under the real name;
    the hidden temporary file is skipped by the documented readers and removed by the rerun."""
    import duckdb
    import polars as pl
    import pyarrow.dataset as ds

    root = tmp_path / "results" / "linearity"
    done = root / "model=linear" / "hb-chunk000.parquet"
    io.write_parquet(pd.DataFrame({"stiffness": ["linear"] * 5, "level": range(5)}), done)
    target = root / "model=linear" / "time-chunk000.parquet"
    p = subprocess.Popen(
        [sys.executable, "-c", KILLED_WRITER, str(target)], stdout=subprocess.PIPE, text=True
    )
    assert p.stdout.readline().strip() == "writing"
    p.kill()
    p.wait(30)
    assert p.returncode == -signal.SIGKILL
    assert not target.exists()
    orphans = list(target.parent.glob(f".{target.name}.*.tmp"))
    assert len(orphans) == 1 and orphans[0].stat().st_size > 0
    # readers of the dataset see the complete file only
    assert ds.dataset(root, format="parquet", partitioning="hive").to_table().num_rows == 5
    assert len(pd.read_parquet(root)) == 5
    con = duckdb.connect()
    assert con.execute(f"select count(*) from read_parquet('{root}/*/*.parquet')").fetchone()[0] == 5
    assert pl.scan_parquet(f"{root}/**/*.parquet", hive_partitioning=True).collect().height == 5
    # ... except polars given the directory, which takes every file in it
    with pytest.raises(Exception, match="extension"):
        pl.scan_parquet(root).collect()
    # the rerun of the job clears the temporary file, then polars reads the directory
    assert jobs.clear_stale_temp(target) == orphans
    io.write_parquet(pd.DataFrame({"stiffness": ["linear"] * 3, "level": range(3)}), target)
    assert pl.scan_parquet(root).collect().height == 8


def test_simulation_job_removes_stale_temporary_file(tmp_path):
    """A rerun simulation job (cheap: linear, hb) clears what a killed run of it left."""
    cfg = _quick_config()
    out = tmp_path / grid.linearity_path("linear", "hb", 0)
    out.parent.mkdir(parents=True)
    orphan = out.parent / f".{out.name}.k1ll3d.tmp"
    orphan.write_bytes(b"PAR1 half")
    other = out.parent / ".time-chunk000.parquet.k1ll3d.tmp"  # another job's: kept
    other.write_bytes(b"PAR1")
    jobs.run_simulation_job(grid.table(cfg, "linear"), "hb", 0, out, log_path=tmp_path / "sim.log")
    assert not orphan.exists() and other.exists()
    assert "removed 1 temporary file" in (tmp_path / "sim.log").read_text()
    df = jobs.read_linearity([out])
    assert len(df) > 0 and set(df["model"]) == {"linear"}


def _quick_config() -> dict:
    from conftest import merged_config

    return merged_config(ROOT)


# --------------------------------------------------------------------------
# (b), (c) killed and rerun; two runs from scratch
# --------------------------------------------------------------------------


def _read_outputs(results: Path) -> dict:
    """The values of a run's Parquet outputs up to the classifier, in a canonical row order."""
    files = sorted(p for p in (results / "linearity").rglob("*.parquet") if not p.name.startswith("."))
    lin = jobs.read_linearity(files)
    out = {
        "linearity files": [str(p.relative_to(results)) for p in files],
        "linearity": lin.sort_values(LINEARITY_KEYS, kind="mergesort").reset_index(drop=True),
    }
    for name in ("features", "predictions"):
        df = pd.read_parquet(results / f"{name}.parquet")
        out[name] = df.sort_values(list(F.KEY_COLUMNS), kind="mergesort").reset_index(drop=True)
    return out


def _assert_same_values(ref: dict, other: dict) -> None:
    assert ref.keys() == other.keys()
    for name, a in ref.items():
        b = other[name]
        if isinstance(a, pd.DataFrame):
            assert list(a.columns) == list(b.columns), name
            pd.testing.assert_frame_equal(a, b, check_exact=True, obj=name)
        else:
            assert a == b, name


def _incomplete_markers(d: Path) -> list[str]:
    """Outputs Snakemake marked as incomplete (``.snakemake/incomplete/<base64 path>``)."""
    import base64

    inc = d / ".snakemake" / "incomplete"
    if not inc.is_dir():
        return []
    return sorted(base64.b64decode(p.name).decode() for p in inc.iterdir() if p.is_file())


def _live_group_members(pgid: int) -> list[str]:
    """Processes of process group ``pgid`` that are not zombies (``ps``: pid, state, command)."""
    ps = subprocess.run(["ps", "-eo", "pid=,pgid=,stat=,args="], capture_output=True, text=True)
    out = []
    for line in ps.stdout.splitlines():
        f = line.split(None, 3)
        if len(f) >= 3 and int(f[1]) == pgid and not f[2].startswith("Z"):
            out.append(line.strip())
    return out


def _locks(d: Path) -> list[str]:
    lk = d / ".snakemake" / "locks"
    return sorted(p.name for p in lk.iterdir()) if lk.is_dir() else []


@pytest.fixture(scope="module")
def killed_run(tmp_path_factory, code_snapshot):
    """The quick study killed after its first simulation output, then resumed up to
    ``RESUME_TARGET``.

    SIGKILL to the process group of ``snakemake -j2 --configfile
    config/quick.yaml`` as soon as a file appears in results/linearity/.
    Then the plain command again with ``RESUME_TARGET`` (expected to refuse),
    ``snakemake --unlock`` if a lock was left, and ``snakemake ...
    --rerun-incomplete`` with ``RESUME_TARGET``.
    Returns a dict with the directory, the files, Snakemake's 'incomplete'
    markers and locks found after the kill and the results of those commands.
    """
    d = copy_workflow(tmp_path_factory.mktemp("killed_study"))
    lin = d / "results" / "linearity"
    t0 = time.perf_counter()
    p = subprocess.Popen(
        [str(SNAKEMAKE), *QUICK_ARGS],
        cwd=d,
        env=local_env(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    first = []
    try:
        while not first:
            if p.poll() is not None:
                pytest.fail(f"the study ended (rc {p.returncode}) before the kill\n{failed_logs(d)}")
            if time.perf_counter() - t0 > 900:
                pytest.fail("no simulation output after 900 s")
            first = sorted(lin.rglob("*.parquet")) if lin.is_dir() else []
            time.sleep(0.05)
        os.killpg(p.pid, signal.SIGKILL)
    finally:
        if p.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGKILL)
        p.wait(60)
    t_kill = time.perf_counter() - t0
    time.sleep(0.5)
    alive = _live_group_members(p.pid)
    after = {
        str(q.relative_to(d)): q
        for q in (d / "results").rglob("*")
        if q.is_file() and "logs" not in q.parts and q.name != ".snakemake_timestamp"
    }
    markers, locks = _incomplete_markers(d), _locks(d)
    plain = run_snakemake(d, RESUME_TARGET, *QUICK_ARGS, timeout=600)
    unlock = run_snakemake(d, "--unlock", *QUICK_ARGS, timeout=600) if locks else None
    t1 = time.perf_counter()
    r = run_snakemake(d, RESUME_TARGET, *QUICK_ARGS, "--rerun-incomplete")
    if r.returncode != 0:
        pytest.fail(f"rerun after the kill failed:\n{r.stderr[-5000:]}\n{failed_logs(d)}")
    print(
        f"\nkilled after {t_kill:.1f} s (first output {first[0].name}); incomplete: {markers}; "
        f"locks: {locks}; resumed in {time.perf_counter() - t1:.1f} s"
    )
    return {
        "dir": d,
        "t_kill": t_kill,
        "first": first,
        "after": after,
        "markers": markers,
        "locks": locks,
        "group_alive": alive,
        "plain": plain,
        "unlock": unlock,
        "rerun": r,
    }


@pytest.mark.slow
def test_kill_left_only_complete_artifacts(killed_run):
    assert killed_run["group_alive"] == [], "jobs survived the kill of the process group"
    after = killed_run["after"]
    assert [str(f.relative_to(killed_run["dir"])) for f in killed_run["first"]][0] in after
    # killed early: the classifier and the tables do not exist yet
    assert not any(
        k.endswith(("features.parquet", "predictions.parquet", "observability.csv")) for k in after
    )
    import pyarrow.parquet as pq

    for name, path in after.items():
        if path.name.startswith("."):
            assert path.name.endswith(".tmp"), name  # a killed writer's temporary file
        elif path.suffix == ".parquet":
            t = pq.read_table(path)  # complete, readable, with metadata
            assert t.num_rows > 0 and "config_hash" in io.read_metadata(path)
        elif path.suffix == ".json":
            json.loads(path.read_text())


@pytest.mark.slow
def test_plain_rerun_after_kill_refuses_until_unlock_and_rerun_incomplete(killed_run):
    """After SIGKILL Snakemake's lock and 'incomplete' markers of the jobs that were running
    remain: the plain command refuses (IncompleteFilesException naming exactly the marked
    outputs that exist, else LockException); ``--unlock`` then ``--rerun-incomplete`` resume."""
    plain, markers, locks = killed_run["plain"], killed_run["markers"], killed_run["locks"]
    existing = [m for m in markers if m in killed_run["after"]]
    text = plain.stdout + plain.stderr
    if existing:
        assert plain.returncode != 0 and "IncompleteFilesException" in text, text[-3000:]
        tail = text.split("Incomplete files:")[1].splitlines()
        listed = [ln.strip() for ln in tail if ln.strip().startswith("results/")]
        assert sorted(listed) == sorted(existing)
        assert "--rerun-incomplete" in text
    elif locks:
        assert plain.returncode != 0 and "LockException" in text and "--unlock" in text
    else:  # nothing left behind: the plain command resumes by itself
        assert plain.returncode == 0, text[-3000:]
    if locks:
        assert killed_run["unlock"].returncode == 0
    assert killed_run["rerun"].returncode == 0 and not _locks(killed_run["dir"])


@pytest.mark.slow
def test_rerun_after_kill_gives_identical_values(killed_run, quick_study):
    d = quick_study[0]
    ref = _read_outputs(d / "results")
    _assert_same_values(ref, _read_outputs(killed_run["dir"] / "results"))
    r = run_snakemake(killed_run["dir"], "-n", RESUME_TARGET, *QUICK_ARGS, timeout=600)
    assert r.returncode == 0 and "Nothing to be done" in r.stdout + r.stderr
    assert not _incomplete_markers(killed_run["dir"])
    # the reruns of the killed jobs removed any temporary file
    assert not list((killed_run["dir"] / "results").rglob("*.tmp"))


@pytest.mark.slow
def test_second_run_from_scratch_gives_identical_provenance(killed_run, quick_study):
    """Two runs from scratch in separate copies (the session's quick study and the killed
    one, which started from an empty results/ too): besides the values (the test above),
    the provenance of every partition file and what the classifiers were trained with."""
    d, other = quick_study[0], killed_run["dir"]
    ref = _read_outputs(d / "results")
    # provenance: same configuration hash and version in every partition file
    for f in ref["linearity files"]:
        a = io.read_metadata(d / "results" / f)
        b = io.read_metadata(other / "results" / f)
        for k in ("config_hash", "study_config", "obsstudy_version", "model", "method", "chunk"):
            assert a[k] == b[k], (f, k)
    # the trained classifiers agree on what they were trained with
    ma = json.loads((d / "results" / "model" / "model.json").read_text())
    mb = json.loads((other / "results" / "model" / "model.json").read_text())
    for m in ma["methods"]:
        for k in ("features", "labels", "chosen"):
            assert ma["methods"][m][k] == mb["methods"][m][k]


# --------------------------------------------------------------------------
# (d) diverging simulations
# --------------------------------------------------------------------------

FORCES = np.array([0.2, 0.35, 0.5, 1.0, 2.0])  # [N]: cubic_hardening's resonance rises 10 -> 13 Hz


@pytest.fixture(scope="module")
def diverging():
    """cubic_hardening: one ok parameter set, one that diverges; linear: diverges.

    Divergence is forced by ``u_limit_factor`` = 1e-3 (|u| beyond 0.001 of
    the expected amplitude counts as divergence)."""
    from obsstudy.physics.simulate import simulate_batch
    from obsstudy.physics.sweep import SweepSettings

    fast = dict(points_per_cycle=20, lag=0.3, lag_rel=0.002, max_cycles=20000)
    ok = SweepSettings(**fast)
    bad = SweepSettings(u_limit_factor=1e-3, **fast)
    good = simulate_batch("cubic_hardening", [{}], FORCES, "time", settings=ok)
    from obsstudy.physics.models import get_model

    knl = 2 * get_model("cubic_hardening").params["knl"]  # a stiffer grid point
    div = simulate_batch("cubic_hardening", [{"knl": knl}], FORCES, "time", settings=bad)
    div_lin = simulate_batch("linear", [{}], FORCES, "time", settings=bad)
    return good, div, div_lin


def _perfect_predictions(feats):
    use = F.usable(feats)
    pred = use[list(F.KEY_COLUMNS)].copy()
    pred["true"] = pred["pred"] = pred["model"]
    pred["pred_stiffness"], pred["pred_damping"] = pred["stiffness"], pred["damping"]
    pred["fold"], pred["classifier"] = 0, "x"
    return pred


def test_diverging_simulation_is_a_flagged_row(diverging):
    good, div, div_lin = diverging
    for df in (div, div_lin):
        assert len(df) == FORCES.size * 2  # every level and sweep has its row
        assert (df["status"] == "diverged").all()
        # documented: a flagged system's results are NaN; the sweep design is recorded
        assert df[["u_amp", "u_mean", "f_res", "zeta_eq"]].isna().all().all()
        assert df[["h2", "h3", "h2_phase", "h3_phase", "fs_u", "fs_v", "fs_r"]].isna().all().all()
        np.testing.assert_array_equal(np.sort(df["p_amp"].unique()), FORCES)
        assert np.isfinite(df[["f_start", "f_end", "duration", "dt"]].to_numpy()).all()
        assert not df["jump"].any()
        assert list(df.columns) == list(io.COLUMNS)
    assert (good["status"] == "ok").all() and np.isfinite(good["u_amp"]).all()


def test_diverged_curves_are_excluded_and_counted(diverging):
    good, div, div_lin = diverging
    lin = pd.concat([good, div, div_lin], ignore_index=True)
    feats = F.build_features(lin, {"noise": [0.0, 0.02], "n_levels": [4]}, seed=3)
    bad = feats["param_id"].isin(set(div["param_id"]) | set(div_lin["param_id"]))
    assert bad.sum() == 8 and (~bad).sum() == 4  # 3 curves (up, down) x 2 noise levels
    assert (feats.loc[bad, "exclude_reason"] == "too_few_valid_levels").all()
    assert (feats.loc[bad, "n_valid"] == 0).all()
    assert feats.loc[bad, list(F.FEATURES)].isna().all().all()
    assert (feats.loc[~bad, "exclude_reason"] == "").all() and (feats.loc[~bad, "n_valid"] == 4).all()
    assert np.isfinite(feats.loc[~bad, list(F.FEATURES)].to_numpy()).all()
    t = observability.build_table(
        _perfect_predictions(feats), PAPER, {}, features_df=feats, linearity_df=lin
    ).set_index(["method", "model"])
    c = t.loc[("time", "cubic_hardening")]
    assert (c["n_curves"], c["n_excluded"], c["excluded_reasons"]) == (2, 2, "diverged: 2")
    assert (c["n_excluded_all"], c["excluded_reasons_all"]) == (4, "diverged: 4")
    assert (c["n_flagged_points"], c["flagged_points"]) == (10, "diverged: 10")
    assert c["recall"] == 1.0
    lr = t.loc[("time", "linear")]  # every curve diverged: still a row
    assert (lr["n_curves"], lr["n_excluded"], lr["excluded_reasons"]) == (0, 2, "diverged: 2")
    assert lr["verdict"] == "not possible" and np.isnan(lr["recall"])


def test_study_goes_on_with_diverged_jobs(tmp_path, diverging):
    """The rule functions (features, observability) on partition files with diverged rows."""
    good, div, div_lin = diverging
    res = tmp_path / "results"
    paths = []
    for mid, df in (("cubic_hardening", pd.concat([good, div])), ("linear", div_lin)):
        path = res / grid.linearity_path(mid, "time", 0)
        io.write_parquet(df.drop(columns="model"), path, metadata={"model": mid})
        paths.append(path)
    jobs.run_features(
        {"noise": [0.0, 0.02], "n_levels": [4]},
        3,
        paths,
        res / "features.parquet",
        log_path=res / "logs" / "features.log",
    )
    feats = pd.read_parquet(res / "features.parquet")
    assert (feats["exclude_reason"] != "").sum() == 8
    io.write_parquet(_perfect_predictions(feats), res / "predictions.parquet")
    jobs.run_observability(
        {},
        res / "predictions.parquet",
        PAPER,
        res / "observability.csv",
        res / "observability.md",
        {"noise": res / "observability_vs_noise.csv"},
        features_path=res / "features.parquet",
        linearity_paths=paths,
        log_path=res / "logs" / "observability.log",
    )
    t = pd.read_csv(res / "observability.csv", keep_default_na=False).set_index("model")
    assert t.loc["cubic_hardening", "n_excluded_all"] == 4
    assert t.loc["linear", "excluded_reasons"] == "diverged: 2"
    assert t.loc["linear", "n_curves"] == 0 and t.loc["linear", "verdict"] == "not possible"
    md = (res / "observability.md").read_text()
    assert "| time | linear | 0 | 2 (diverged: 2) | 4 (diverged: 4) | 10 (diverged: 10) |" in md
    log = (res / "logs" / "observability.log").read_text()
    assert "time linear: 4 feature rows excluded (diverged: 4)" in log
