"""``snakemake -j2`` runs at most two cores' worth of jobs at a time.

Snakemake 9.15-9.16 did not: when a single job was ready its cores were never taken from the
pool, yet they were given back when it finished, so the pool grew with every such job (the
``len(jobs) == 1`` shortcut of its job selector; fixed in 9.17, hence ``snakemake>=9.17`` in
pyproject.toml). In the default study of 2026-12-22 three jobs ran under ``-j2`` for 77 % of
the wall time (docs/workflow.md, Performance). The toy workflow below makes that happen
deterministically; the quick study's own log is checked too.

The scheduler must also stay idle while it waits: Snakemake's job rate limiter starts a timer
on every pass of its loop, each timer's wake-up starts another, and every finished job adds
such a chain (profiles/default/config.yaml says why and what the project sets against it).
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

from conftest import QUICK_ARGS, ROOT, run_snakemake

_START = re.compile(r"^(?:local)?rule \S+:$")
_JOBID = re.compile(r"^\s+jobid: (\d+)$")
_THREADS = re.compile(r"^\s+threads: (\d+)$")
_FINISHED = re.compile(r"^Finished jobid: (\d+)\b")

#: one long job beside a chain of short ones (each ready alone), then six jobs at once
TOY = """
rule all:
    input: "long.txt", expand("tail{i}.txt", i=range(6))
rule long:
    output: "long.txt"
    shell: "sleep 8; touch {output}"
rule head:
    output: "c0.txt"
    shell: "sleep 0.5; touch {output}"
rule chain:
    input: lambda w: f"c{int(w.i) - 1}.txt"
    output: "c{i,[1-4]}.txt"
    shell: "sleep 0.5; touch {output}"
rule tail:
    input: "c4.txt"
    output: "tail{i}.txt"
    shell: "sleep 1; touch {output}"
"""


#: twenty short jobs first (priority), then three long ones: while two long ones run the third
#: waits ready, and the scheduler has nothing to do until one ends
WAITING = """
rule all:
    input: expand("short{i}.txt", i=range(20)), expand("long{i}.txt", i=range(3))
rule short:
    output: "short{i}.txt"
    priority: 10
    shell: "sleep 0.2; touch {output}"
rule long:
    output: "long{i}.txt"
    shell: "sleep 4; touch {output}"
"""


def peak_cores(log: str) -> int:
    """The largest sum of the threads of jobs running at once, from a Snakemake log's job
    start blocks (``rule NAME:`` ... ``jobid: N`` ... ``threads: T``, T = 1 when absent) and
    ``Finished jobid: N`` lines, in the order Snakemake wrote them."""
    running: dict[str, int] = {}
    peak, block = 0, None
    for line in [*log.splitlines(), ""]:
        if block is not None and not line.startswith(" "):  # a job's block ends here
            if "id" in block:
                running[block["id"]] = block.get("threads", 1)
                peak = max(peak, sum(running.values()))
            block = None
        if _START.match(line):
            block = {}
        elif block is not None and (m := _JOBID.match(line)):
            block["id"] = m.group(1)
        elif block is not None and (m := _THREADS.match(line)):
            block["threads"] = int(m.group(1))
        elif m := _FINISHED.match(line):
            running.pop(m.group(1), None)
    return peak


def _log(d: Path) -> str:
    logs = sorted((d / ".snakemake" / "log").glob("*.snakemake.log"))
    assert logs, f"no Snakemake log in {d}"
    return logs[-1].read_text()


def test_peak_cores_reads_a_log():
    log = (
        "[Tue Dec 22 07:47:10 2026]\nrule a:\n    jobid: 1\n    threads: 2\n"
        "[Tue Dec 22 07:47:10 2026]\nlocalrule b:\n    output: b.txt\n    jobid: 2\n"
        "Finished jobid: 1 (Rule: a)\n"
        "localrule c:\n    jobid: 3\n"
        "Finished jobid: 2 (Rule: b)\nlocalrule d:\n    jobid: 4"
    )
    assert peak_cores(log) == 3


def test_j2_never_runs_more_than_two_jobs(tmp_path):
    (tmp_path / "Snakefile").write_text(TOY)
    r = run_snakemake(tmp_path, "-j2", timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    log = _log(tmp_path)
    assert log.count("Finished jobid") == 13
    assert peak_cores(log) == 2, "the installed Snakemake oversubscribes -j2 (needs >= 9.17)"


@pytest.mark.slow
def test_quick_study_kept_to_its_cores(quick_study):
    d = quick_study[0]
    cores = int(QUICK_ARGS[0].removeprefix("-j"))
    assert 1 <= peak_cores(_log(d)) <= cores


def scheduler_passes(workdir: Path) -> tuple[int, int]:
    """(passes of Snakemake's scheduler loop that looked at ready jobs, jobs finished) of a
    ``snakemake -j2 --verbose`` run of ``WAITING`` in ``workdir`` (each such pass logs
    ``Ready jobs: N`` at debug level)."""
    (workdir / "Snakefile").write_text(WAITING)
    r = run_snakemake(workdir, "-j2", "--verbose", timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    out = r.stdout + r.stderr
    return len(re.findall(r"^Ready jobs: \d+$", out, re.M)), out.count("Finished jobid")


def test_scheduler_sleeps_while_jobs_run(tmp_path):
    """With the project's default profile the loop runs about once per job event (23 passes
    for 24 jobs measured with Snakemake 9.27.2); under Snakemake's default 100/1s limiter each
    finished short job wakes it once per second during the 8 s of long jobs (117 passes)."""
    shutil.copytree(ROOT / "profiles" / "default", tmp_path / "profiles" / "default")
    passes, finished = scheduler_passes(tmp_path)
    assert finished == 24
    # a lower bound too: if Snakemake stopped logging its passes, the count would be 0
    assert 3 <= passes <= 2 * finished, f"{passes} scheduler passes for {finished} jobs"
