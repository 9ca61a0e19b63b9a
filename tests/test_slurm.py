"""The quick study through SLURM (snakemake-executor-plugin-slurm) on a real single-node cluster.

The cluster is set up by ``tests/cluster/slurm-up.sh`` (root, Debian/Ubuntu) and stopped by
``tests/cluster/slurm-down.sh`` at the end.  Where that cannot work (not root, no apt-get, no
plugin) the cluster tests are skipped with the reason -- unless ``OBSSTUDY_REQUIRE_SLURM=1``
(set in CI), which turns every such skip into a failure.

Environment:
    OBSSTUDY_SLURM_TESTS=1     run the cluster tests (opt-in for now; otherwise skipped)
    OBSSTUDY_REQUIRE_SLURM=1   run them and never skip: CI must really run these tests
    OBSSTUDY_SLURM_KEEP=1      leave the cluster running afterwards (no slurm-down.sh)
    OBSSTUDY_SLURM_TEST_TMP    keep the run directories here instead of pytest's tmp dir
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from obsstudy.study import config as study_config

ROOT = Path(__file__).resolve().parents[1]
CLUSTER = ROOT / "tests" / "cluster"
QUICK = "config/quick.yaml"
REQUIRE = os.environ.get("OBSSTUDY_REQUIRE_SLURM") == "1"
SNAKEMAKE = [sys.executable, "-m", "snakemake"]
RUN_TIMEOUT = 45 * 60
# the workflow's fault-injection key (docs/cluster.md, "Failure reporting")
FAIL_KEY = "fail_job"

SUBMITTED = re.compile(r"has been submitted with SLURM jobid (\d+) \(log: (\S+?)\)\.?$", re.M)


def _skip_or_fail(reason: str):
    if REQUIRE:
        pytest.fail(f"{reason} (OBSSTUDY_REQUIRE_SLURM=1: the SLURM tests must run here)")
    pytest.skip(reason)


# ----------------------------------------------------------------------------- profiles
# (no cluster needed)


def _profile(name: str, env: dict | None = None) -> dict:
    import yte

    old = dict(os.environ)
    try:
        for k in list(os.environ):
            if k.startswith("OBSSTUDY_SLURM_"):
                del os.environ[k]
        os.environ.update(env or {})
        with open(ROOT / "profiles" / name / "config.yaml") as fh:
            return yte.process_yaml(fh, require_use_yte=True)
    finally:
        os.environ.clear()
        os.environ.update(old)


def test_profiles_parse_and_differ_only_in_accounting_keys():
    plain, sacct = _profile("slurm"), _profile("slurm-sacct")
    assert plain["executor"] == sacct["executor"] == "slurm"
    assert plain["slurm-status-command"] == "squeue" and plain["slurm-no-account"] is True
    assert sacct["slurm-status-command"] == "sacct" and "slurm-no-account" not in sacct
    assert plain["restart-times"] == 0 and plain["cores"] >= 1
    for key in plain["default-resources"]:
        assert key not in ("slurm_partition", "slurm_account")
    accounting = {
        "slurm-status-command",
        "slurm-no-account",
        "slurm-efficiency-report",
        "slurm-efficiency-report-path",
    }
    common = (set(plain) | set(sacct)) - accounting
    assert {k: plain.get(k) for k in common} == {k: sacct.get(k) for k in common}


def test_profile_partition_account_and_batch_size_from_environment():
    p = _profile(
        "slurm",
        {
            "OBSSTUDY_SLURM_PARTITION": "compute",
            "OBSSTUDY_SLURM_ACCOUNT": "proj1",
            "OBSSTUDY_SLURM_GROUP_SIZE": "20",
        },
    )
    # resource values are Python expressions for Snakemake: strings must stay quoted
    assert p["default-resources"]["slurm_partition"] == "'compute'"
    assert p["default-resources"]["slurm_account"] == "'proj1'"
    assert p["slurm-no-account"] is False
    # batches run their jobs one after another (plugin 2.8, --jobs 1 inside): size them for 1 CPU
    assert p["cores"] == 1
    assert set(p["group-components"].values()) == {20}


# ----------------------------------------------------------------------------- cluster


@pytest.fixture(scope="module")
def slurm_cluster():
    """Run slurm-up.sh; yield facts about the cluster; slurm-down.sh afterwards."""
    if os.environ.get("OBSSTUDY_SLURM_TESTS") != "1" and not REQUIRE:
        pytest.skip(
            "SLURM cluster tests are opt-in for now: set OBSSTUDY_SLURM_TESTS=1 "
            "(root on Debian/Ubuntu; tests/cluster/slurm-up.sh installs and starts "
            "a single-node cluster)"
        )
    if os.geteuid() != 0:
        _skip_or_fail(
            "SLURM test cluster needs root (tests/cluster/slurm-up.sh installs and "
            "starts slurmctld/slurmd/munged)"
        )
    try:
        import snakemake_executor_plugin_slurm  # noqa: F401
    except ImportError:
        _skip_or_fail("snakemake-executor-plugin-slurm is not installed (pip install '.[slurm]')")
    if not shutil.which("apt-get") and not shutil.which("slurmctld"):
        _skip_or_fail("no apt-get and no SLURM installed: slurm-up.sh needs Debian/Ubuntu")
    t0 = time.perf_counter()
    up = subprocess.run(["bash", str(CLUSTER / "slurm-up.sh")], capture_output=True, text=True, timeout=900)
    setup_s = time.perf_counter() - t0
    print(up.stdout)
    if up.returncode in (2, 3):  # not root / cannot install: this host cannot run a cluster
        _skip_or_fail(
            f"slurm-up.sh cannot work here (exit {up.returncode}): "
            f"{up.stderr.strip().splitlines()[-1] if up.stderr.strip() else up.stdout[-500:]}"
        )
    assert up.returncode == 0, f"slurm-up.sh failed (exit {up.returncode}):\n{up.stdout}\n{up.stderr}"
    if not shutil.which("sbatch"):
        _skip_or_fail("no sbatch on PATH after slurm-up.sh")
    # test_jobs_really_went_through_slurm asks squeue for every job of a run that may take
    # up to RUN_TIMEOUT: slurmctld must keep the first one's record that long
    conf = subprocess.run(["scontrol", "show", "config"], capture_output=True, text=True, timeout=60)
    age = re.search(r"^MinJobAge\s*=\s*(\d+)", conf.stdout, re.M)
    assert age and int(age.group(1)) >= RUN_TIMEOUT, (
        f"MinJobAge {age.group(1) if age else '?'} s < RUN_TIMEOUT {RUN_TIMEOUT} s: squeue would "
        "forget a run's first jobs before the run ends (tests/cluster/slurm-up.sh, SLURM_MIN_JOB_AGE)"
    )
    info = {"setup_s": round(setup_s, 1), "min_job_age_s": int(age.group(1))}
    yield info
    if os.environ.get("OBSSTUDY_SLURM_KEEP") != "1":
        down = subprocess.run(
            ["bash", str(CLUSTER / "slurm-down.sh")], capture_output=True, text=True, timeout=300
        )
        print(down.stdout, down.stderr)
        assert down.returncode == 0, down.stdout + down.stderr


@pytest.fixture(scope="module")
def run_root(tmp_path_factory):
    base = os.environ.get("OBSSTUDY_SLURM_TEST_TMP")
    if base:
        p = Path(base)
        shutil.rmtree(p, ignore_errors=True)
        p.mkdir(parents=True)
        return p
    return tmp_path_factory.mktemp("slurm-study")


def _workdir(root: Path, name: str) -> Path:
    """A copy of the workflow (Snakefile, configs, rules, profiles) to run in."""
    d = root / name
    d.mkdir()
    for item in ["Snakefile", "config.yaml", "config", "workflow", "profiles"]:
        src = ROOT / item
        if src.is_dir():
            shutil.copytree(src, d / item, ignore=shutil.ignore_patterns("__pycache__"))
        elif src.exists():
            shutil.copy2(src, d / item)
    return d


def _snakemake(workdir: Path, *args: str, env_extra: dict | None = None, log_name="snakemake.out"):
    # the profile's knobs come only from env_extra, never from the caller's environment
    env = {k: v for k, v in os.environ.items() if not k.startswith("OBSSTUDY_SLURM_")}
    env.update(env_extra or {})
    t0 = time.perf_counter()
    with open(workdir / log_name, "w") as fh:
        r = subprocess.run(
            [*SNAKEMAKE, *args],
            cwd=workdir,
            stdout=fh,
            stderr=subprocess.STDOUT,
            text=True,
            env=env,
            timeout=RUN_TIMEOUT,
        )
    wall = time.perf_counter() - t0
    out = (workdir / log_name).read_text()
    return r.returncode, out, wall


def _squeue(job_ids) -> dict[str, tuple[str, str]]:
    """job id -> (state, comment) from squeue (finished jobs stay listed for MinJobAge)."""
    r = subprocess.run(
        ["squeue", "-h", "-t", "all", "-j", ",".join(job_ids), "-o", "%i|%T|%k"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    rows = [line.split("|", 2) for line in r.stdout.splitlines() if line.strip()]
    return {jid: (state, comment) for jid, state, comment in rows}


def _slurm_env() -> dict:
    # no OBSSTUDY_SLURM_* knobs: the test cluster's default partition, no account, the
    # profile's default batch size
    return {}


@pytest.fixture(scope="module")
def study_runs(slurm_cluster, run_root, quick_study):
    """The quick study run locally (-j2: the session's ``quick_study``, the same code and
    configuration) and through SLURM, in two directories."""
    if not (ROOT / QUICK).exists():
        pytest.fail(f"{QUICK} missing: the workflow is not complete")
    dry = subprocess.run(
        [*SNAKEMAKE, "-n", "--configfile", QUICK], cwd=ROOT, capture_output=True, text=True, timeout=600
    )
    assert dry.returncode == 0, (
        f"dry run of the quick study fails:\n{dry.stdout[-3000:]}\n{dry.stderr[-3000:]}"
    )

    local, _, local_wall = quick_study

    slurm = _workdir(run_root, "slurm")
    rc, out, slurm_wall = _snakemake(
        slurm,
        "--workflow-profile",
        "profiles/slurm",
        "--configfile",
        QUICK,
        "--slurm-keep-successful-logs",
        env_extra=_slurm_env(),
    )
    assert rc == 0, f"SLURM run failed:\n{out[-8000:]}"
    submitted = SUBMITTED.findall(out)
    summary = {
        "setup_s": slurm_cluster["setup_s"],
        "local_wall_s": round(local_wall, 1),
        "slurm_wall_s": round(slurm_wall, 1),
        "slurm_jobs": len(submitted),
    }
    print("SLURM quick study:", json.dumps(summary))
    (run_root / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    return {"local": local, "slurm": slurm, "slurm_out": out, "submitted": submitted, "summary": summary}


@pytest.mark.slurm
def test_jobs_really_went_through_slurm(study_runs):
    submitted = study_runs["submitted"]
    assert submitted, "no 'submitted with SLURM jobid' lines in the snakemake output"
    ids = [jid for jid, _ in submitted]
    assert len(set(ids)) == len(ids)
    # every job id is known to slurmctld and completed (squeue keeps finished jobs for MinJobAge)
    known = _squeue(ids)
    assert set(known) == set(ids), f"squeue does not know jobs {set(ids) - set(known)}"
    assert {state for state, _ in known.values()} == {"COMPLETED"}, known
    # the per-job SLURM logs exist (kept by --slurm-keep-successful-logs) and are named by job id
    for jid, log in submitted:
        p = Path(log)
        assert p.exists() and p.name == f"{jid}.log", log
        assert str(p).startswith(str(study_runs["slurm"] / ".snakemake" / "slurm_logs"))
    # simulations ran on the cluster, in groups (fewer cluster jobs than simulation jobs)
    comments = [c for _, c in known.values()]
    sim_groups = [c for c in comments if "simulate" in c]
    assert sim_groups, f"no simulation job went to SLURM: {comments}"
    # one batch per GROUP_SIZE models (profile default), each asking for one CPU
    models = [p for p in (study_runs["slurm"] / "results" / "linearity").iterdir() if p.is_dir()]
    group_size = _profile("slurm")["group-components"]["sim"]
    assert len(sim_groups) == -(-len(models) // group_size), (len(sim_groups), len(models))
    cpus = subprocess.run(
        ["squeue", "-h", "-t", "all", "-j", ",".join(ids), "-o", "%k|%C"],
        capture_output=True,
        text=True,
        timeout=60,
    ).stdout.split()
    assert all(c.endswith("|1") for c in cpus if "simulate" in c), cpus
    # the local run did not touch SLURM
    assert not (study_runs["local"] / ".snakemake" / "slurm_logs").exists()


def _parquets(d: Path) -> dict[str, Path]:
    return {str(p.relative_to(d)): p for p in sorted((d / "results" / "linearity").rglob("*.parquet"))}


@pytest.mark.slurm
def test_slurm_artifacts_equal_local_ones(study_runs):
    local, slurm = study_runs["local"], study_runs["slurm"]
    lp, sp = _parquets(local), _parquets(slurm)
    assert lp and lp.keys() == sp.keys()
    for rel in lp:
        pd.testing.assert_frame_equal(
            pd.read_parquet(lp[rel]), pd.read_parquet(sp[rel]), check_exact=True, obj=rel
        )
    for rel in ["results/features.parquet", "results/predictions.parquet"]:
        pd.testing.assert_frame_equal(
            pd.read_parquet(local / rel), pd.read_parquet(slurm / rel), check_exact=True, obj=rel
        )
    # the tables downstream of the classifiers and the gate (tests/test_faults.py compares a
    # killed and resumed run only up to the classifier)
    tables = ["results/observability.csv", "results/convergence.csv"]
    tables += [f"results/observability_vs_{x}.csv" for x in ("noise", "levels")]
    tables += sorted(str(p.relative_to(local)) for p in (local / "results" / "confusion").glob("*.csv"))
    assert len(tables) > 4, tables
    for rel in tables:
        pd.testing.assert_frame_equal(
            pd.read_csv(local / rel), pd.read_csv(slurm / rel), check_exact=True, obj=rel
        )
    # figures: same set of files (bytes may differ)
    lf = {str(p.relative_to(local)) for p in (local / "results" / "figures").rglob("*.png")}
    sf = {str(p.relative_to(slurm)) for p in (slurm / "results" / "figures").rglob("*.png")}
    assert lf and lf == sf


@pytest.mark.slurm
def test_failing_cluster_job_is_reported(slurm_cluster, run_root):
    """A simulation job forced to fail: non-zero exit and the job's SLURM log path shown."""
    schema = Path(study_config.SCHEMA_PATH).read_text()
    if "debug" not in schema or FAIL_KEY not in schema:
        pytest.fail(
            "the workflow has no fault-injection key debug.fail_job yet "
            "(docs/cluster.md, 'Failure reporting')"
        )
    d = _workdir(run_root, "failing")
    # the first simulation job of the quick study, from a dry run
    dry = subprocess.run(
        [*SNAKEMAKE, "-n", "--configfile", QUICK], cwd=d, capture_output=True, text=True, timeout=600
    )
    assert dry.returncode == 0, dry.stdout[-3000:] + dry.stderr[-3000:]
    targets = sorted(
        set(re.findall(r"results/linearity/model=[^/\s]+/(?:hb|time)-chunk\d+\.parquet", dry.stdout))
    )
    assert targets, "no simulation job in the dry run"
    target = targets[0]
    m = re.search(r"model=([^/]+)/(hb|time)-chunk(\d+)\.parquet$", target)
    fail_job = f"{m.group(1)}/{m.group(2)}/{int(m.group(3))}"

    rc, out, _ = _snakemake(
        d,
        target,
        "--workflow-profile",
        "profiles/slurm",
        "--configfile",
        QUICK,
        "--config",
        f"debug={{{FAIL_KEY!r}: {fail_job!r}}}",
        env_extra=_slurm_env(),
        log_name="failing.out",
    )
    assert rc != 0, f"the run with debug.fail_job={fail_job} succeeded:\n{out[-3000:]}"
    submitted = SUBMITTED.findall(out)
    assert submitted, f"the failing job never went to SLURM:\n{out[-3000:]}"
    jid, log = submitted[-1]
    # the job's SLURM log path is shown in the error report, exists and holds the error
    # the failed job's log is named in the error report: the SLURM log, or (for a
    # job group) the failed rule's own log under results/logs/
    shown = re.search(rf"log: {re.escape(log)}", out) or re.search(
        r"log: results/logs/simulate/\S+ \(check log file", out
    )
    assert shown, out[-3000:]
    assert Path(log).exists(), log
    assert fail_job in Path(log).read_text() or fail_job in out
    assert _squeue([jid])[jid][0] == "FAILED"
    assert not (d / target).exists()
