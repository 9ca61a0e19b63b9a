"""``snakemake -j2`` runs at most two cores' worth of jobs at a time.

Snakemake 9.15-9.16 did not: when a single job was ready its cores were never taken from the
pool, yet they were given back when it finished, so the pool grew with every such job (the
``len(jobs) == 1`` shortcut of its job selector; fixed in 9.17, hence ``snakemake>=9.17`` in
pyproject.toml). In the default study of 2026-12-22 three jobs ran under ``-j2`` for 77 % of
the wall time (docs/workflow.md, Performance). The toy workflow below makes that happen
deterministically; the quick study's own log is checked too.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from conftest import QUICK_ARGS, SNAKEMAKE, local_env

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
    r = subprocess.run(
        [str(SNAKEMAKE), "-j2"], cwd=tmp_path, capture_output=True, text=True, timeout=300, env=local_env()
    )
    assert r.returncode == 0, r.stderr[-3000:]
    log = _log(tmp_path)
    assert log.count("Finished jobid") == 13
    assert peak_cores(log) == 2, "the installed Snakemake oversubscribes -j2 (needs >= 9.17)"


@pytest.mark.slow
def test_quick_study_kept_to_its_cores(quick_study):
    d = quick_study[0]
    cores = int(QUICK_ARGS[0].removeprefix("-j"))
    assert 1 <= peak_cores(_log(d)) <= cores
