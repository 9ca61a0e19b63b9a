"""Shared fixtures: the quick study, run once per test session.

``quick_study`` runs ``snakemake -j2 --configfile config/quick.yaml`` in a
temporary copy of the workflow the first time a test asks for it and hands
the same finished run to every test module (tests/test_workflow.py,
tests/test_faults.py, tests/test_examples.py, tests/test_data_docs.py), so
that a session pays for one reference run. Tests must not modify its
directory (copy what they change).

``copy_workflow(dst)`` makes such a copy; ``run_snakemake(cwd, *args)`` runs
the session's Snakemake in it, with ``local_env()``: the environment of the
suite's local (non-SLURM) runs.

``code_snapshot``: every study run of the session uses one copy of the
package source and of the workflow files taken when the first run starts
(the package first on ``PYTHONPATH`` of the session's subprocesses), so that
runs compared with each other (tests/test_faults.py) run the same code and
configuration even while the working tree is being edited. The copy keeps
numba's cache (``__pycache__``, mtimes preserved): no recompilation.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SNAKEMAKE = Path(sys.executable).with_name("snakemake")
#: the command line of the quick study (after ``snakemake``)
QUICK_ARGS = ("-j2", "--configfile", "config/quick.yaml")
#: where copy_workflow takes the workflow from (the session's snapshot once taken)
_WORKFLOW_SOURCE = {"root": ROOT}
#: a stand-in ``scontrol`` that fails at once, first on PATH of the local Snakemake runs.
#: snakemake-executor-plugin-slurm 2.8 runs ``scontrol show config`` whenever Snakemake
#: starts (to word a help text). Where SLURM is installed but its controller is down (this
#: suite's test cluster outside tests/test_slurm.py), that call waits out SLURM's
#: MessageTimeout: 9 s per Snakemake start, measured. The cluster tests use the real one.
LOCAL_BIN = ROOT / "tests" / "cluster" / "local-bin"


def local_env() -> dict[str, str]:
    """The environment of a local (non-SLURM) Snakemake run: ``LOCAL_BIN`` first on PATH."""
    env = dict(os.environ)
    env["PATH"] = os.pathsep.join([str(LOCAL_BIN), env.get("PATH", "")])
    return env


def copy_workflow(dst: Path, src: Path | None = None) -> Path:
    """Copy what a study run needs (Snakefile, config files, workflow/, the default
    Snakemake profile) into ``dst``
    (from ``src``; default: the session's snapshot, else the repository)."""
    src = Path(src) if src is not None else _WORKFLOW_SOURCE["root"]
    dst.mkdir(parents=True, exist_ok=True)
    shutil.copy(src / "Snakefile", dst)
    shutil.copy(src / "config.yaml", dst)
    shutil.copytree(src / "config", dst / "config")
    shutil.copytree(src / "workflow", dst / "workflow")
    shutil.copytree(src / "profiles" / "default", dst / "profiles" / "default")
    return dst


def run_snakemake(cwd: Path, *args: str, timeout: float = 1800) -> subprocess.CompletedProcess:
    """``snakemake ARGS`` in ``cwd`` (output captured)."""
    return subprocess.run(
        [str(SNAKEMAKE), *args], cwd=cwd, capture_output=True, text=True, timeout=timeout, env=local_env()
    )


def failed_logs(d: Path) -> str:
    """The tails of the job logs of ``d`` that hold a traceback (for failure messages)."""
    logs = d / "results" / "logs"
    if not logs.is_dir():
        return ""
    return "\n".join(
        f"--- {p}\n{p.read_text()[-2000:]}"
        for p in sorted(logs.rglob("*.log"))
        if "Traceback" in p.read_text()
    )


def merged_config(d: Path) -> dict:
    """config.yaml with config/quick.yaml merged over it, validated (schema defaults filled)."""
    import yaml
    from snakemake.utils import update_config, validate

    from obsstudy.study.config import SCHEMA_PATH

    cfg = yaml.safe_load((d / "config.yaml").read_text())
    update_config(cfg, yaml.safe_load((d / "config" / "quick.yaml").read_text()))
    validate(cfg, SCHEMA_PATH)
    return cfg


def quick_run(d: Path) -> float:
    """Run the quick study in the workflow copy ``d``; wall time [s]. Fails the test on error."""
    t0 = time.perf_counter()
    r = run_snakemake(d, *QUICK_ARGS)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        pytest.fail(f"quick study in {d} failed:\n{r.stderr[-5000:]}\n{failed_logs(d)}")
    return wall


@pytest.fixture(scope="session")
def code_snapshot(tmp_path_factory):
    """Copies of ``src/obsstudy`` (put first on ``PYTHONPATH``) and of the workflow files
    (the source of ``copy_workflow``) for the rest of the session."""
    snap = tmp_path_factory.mktemp("snapshot")
    shutil.copytree(ROOT / "src" / "obsstudy", snap / "obsstudy")  # copy2: mtimes kept
    copy_workflow(snap / "workflow_root", ROOT)
    old = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = os.pathsep.join([str(snap)] + ([old] if old else []))
    _WORKFLOW_SOURCE["root"] = snap / "workflow_root"
    yield snap
    _WORKFLOW_SOURCE["root"] = ROOT
    if old is None:
        os.environ.pop("PYTHONPATH", None)
    else:
        os.environ["PYTHONPATH"] = old


@pytest.fixture(scope="session")
def quick_study(tmp_path_factory, code_snapshot):
    """The quick study, run once per session: (directory, merged config, wall time [s])."""
    d = copy_workflow(tmp_path_factory.mktemp("quick_study"))
    wall = quick_run(d)
    (d / "wall_time.txt").write_text(f"{wall:.1f}\n")
    print(f"\nquick study: {wall:.1f} s wall with -j2")
    return d, merged_config(d), wall


@pytest.fixture(scope="session")
def quick_results(quick_study) -> Path:
    """``results/`` of the session's quick study (read only)."""
    return quick_study[0] / "results"
