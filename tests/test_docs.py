"""The documentation's own checks: no machine in the repository, generated blocks current.

* No tracked text file names an absolute path of a machine (a home or work
  directory, a temporary file, a Windows drive) or the physics spec outside
  the repository: the repository speaks of the project only. The few
  exceptions are listed in ``ALLOWED`` with the reason each is not a path of
  a particular machine.
* Every relative markdown link of a tracked ``.md`` file names an existing
  file and heading.
* The README's generated blocks (``<!-- BEGIN generated: NAME -->`` ...
  ``<!-- END generated -->``) equal what ``scripts/readme_tables.py``
  renders from the committed snapshots.
"""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from conftest import ROOT

#: an absolute path that starts with a machine-specific root (not preceded by a
#: character that would make it part of a URL or a longer path, e.g. /var/tmp/)
MACHINE_PATH = re.compile(
    r"(?<![\w.~/$-])/(?:work|home|root|tmp|Users|mnt|scratch)/"  # POSIX home, work, temp roots
    r"|(?<![\w])[A-Z]:\\\\?[A-Za-z]"  # C:\Users, C:\\temp (upper-case drive: not "a:\n")
    r"|shared/spec/"  # the physics spec outside the repository
)

#: (file, exact text) -> why it is not a path of a particular machine
ALLOWED = {
    (
        "tests/cluster/slurm-up.sh",
        "/tmp/$PROG-apt.log",
    ): "the apt-get log of the root-only SLURM set-up script: a scratch file in the "
    "system temporary directory of whatever machine runs it, named in its error message",
}


#: files not scanned -> why
EXEMPT_FILES = {"tests/test_docs.py": "this file: the patterns and the example paths they must catch"}


def _tracked_text_files():
    out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    for name in out.decode().split("\0"):
        path = ROOT / name
        if not name or not path.is_file():
            continue
        data = path.read_bytes()
        if b"\0" in data[:8192]:  # binary
            continue
        try:
            yield name, data.decode("utf-8")
        except UnicodeDecodeError:
            continue


def machine_paths(name: str, text: str) -> list[str]:
    """``file:line: excerpt`` of every machine path in ``text`` not in ``ALLOWED``."""
    hits = []
    for lineno, line in enumerate(text.splitlines(), 1):
        if MACHINE_PATH.search(line) and not any(f == name and a in line for f, a in ALLOWED):
            hits.append(f"{name}:{lineno}: {line.strip()[:120]}")
    return hits


def test_no_machine_paths_in_tracked_files():
    files = list(_tracked_text_files())
    assert len(files) > 50  # git ls-files worked
    hits = [h for name, text in files if name not in EXEMPT_FILES for h in machine_paths(name, text)]
    assert hits == [], "absolute machine paths:\n" + "\n".join(hits)


@pytest.mark.parametrize(
    "text, found",
    [
        ("python=/" + "work/venv/bin/python", True),
        ("see /" + "home/alice/obsstudy/results", True),
        ("cp x /tmp/baseline_results", True),
        ("/root/.cache/numba", True),
        (r"C:\Users\bob\obsstudy", True),
        ("the spec shared/spec/models.md", True),
        ("https://github.com/tmp/" + "work/x and https://example.org/" + "home/", False),
        ("default /var/tmp/obsstudy-slurm", False),
        ("results/" + "work/x, src/" + "home/y, $TMPDIR/tmp/z", False),
        ("a ratio 3:\\n", False),
        ('print("a:\\n")', False),
    ],
)
def test_machine_path_pattern(text, found):
    assert bool(machine_paths("x", text)) is found


def test_allowed_exceptions_still_exist():
    """An exception whose text is gone must be removed from ALLOWED (no stale allowances)."""
    for f, allowed in ALLOWED:
        assert allowed in (ROOT / f).read_text(), (f, allowed)


# --------------------------------------------------------------------------
# links between the docs
# --------------------------------------------------------------------------

LINK = re.compile(r"\]\((?!https?:|mailto:)([^)\s]+)\)")


def slug(heading: str) -> str:
    """GitHub's anchor of a markdown heading: lower case, punctuation dropped, spaces -> '-'."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def anchors(md: str) -> set[str]:
    text = re.sub(r"^```.*?^```", "", md, flags=re.M | re.S)  # no headings inside code blocks
    return {slug(h) for h in re.findall(r"^#{1,6} (.+)$", text, flags=re.M)}


def test_slug():
    assert slug("`results/linearity/` (the simulations)") == "resultslinearity-the-simulations"
    assert slug("`results/observability.csv` and `.md`") == "resultsobservabilitycsv-and-md"
    assert slug("Figures, report, logs") == "figures-report-logs"


def test_relative_links_resolve():
    """Every relative markdown link of a tracked .md file names an existing file and heading."""
    bad = []
    for name, text in _tracked_text_files():
        if not name.endswith(".md"):
            continue
        base = (ROOT / name).parent
        for target in LINK.findall(text):
            path, _, anchor = target.partition("#")
            dest = (base / path) if path else ROOT / name
            if not dest.exists():
                bad.append(f"{name}: {target}: no file {path}")
            elif anchor and dest.suffix == ".md" and anchor not in anchors(dest.read_text()):
                bad.append(f"{name}: {target}: no heading '{anchor}' in {path or name}")
    assert bad == [], "\n".join(bad)


# --------------------------------------------------------------------------
# generated blocks
# --------------------------------------------------------------------------


def _readme_tables():
    spec = importlib.util.spec_from_file_location("readme_tables", ROOT / "scripts" / "readme_tables.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["readme_tables"] = mod
    spec.loader.exec_module(mod)
    return mod


RT = _readme_tables()


def test_readme_blocks_are_current():
    text = (ROOT / "README.md").read_text()
    names = [b.name for b in RT.blocks(text)]
    assert "observability" in names
    assert RT.render_file(text, ROOT) == text, "README.md is stale: run python scripts/readme_tables.py"


def test_docs_blocks_are_current():
    for path in sorted((ROOT / "docs").glob("*.md")):
        text = path.read_text()
        assert RT.render_file(text, ROOT) == text, f"docs/{path.name} is stale: run scripts/readme_tables.py"


def test_every_disagreement_has_its_committed_figure():
    """docs/figures/linearity holds the study's figure of exactly the models that disagree
    with the paper in the committed snapshot (scripts/readme_tables.py --update copies them)."""
    md = (ROOT / RT.OBSERVABILITY_SNAPSHOT).read_text()
    want = set(RT.disagreeing_models(md))
    have = {p.stem for p in (ROOT / RT.FIGURES_SNAPSHOT).glob("*.png")}
    assert want and have == want
    text = (ROOT / "docs" / "analysis.md").read_text()
    for mid in want:
        assert f"(figures/linearity/{mid}.png)" in text, mid


def _obs_df():
    """A small observability table in the columns observability.build_table writes."""
    rows = [
        # method, model, n, recall, lo, hi, verdict, paper, agreement
        ("hb", "linear", 30, 1.0, 0.886, 1.0, "possible", None, None),
        ("hb", "cubic_hardening", 30, 0.9, 0.744, 0.97, "possible", "possible", True),
        ("hb", "clearance", 30, 0.633, 0.455, 0.781, "not possible", "possible", False),
        ("time", "linear", 60, 1.0, 0.94, 1.0, "possible", None, None),
        ("time", "cubic_hardening", 60, 0.933, 0.841, 0.974, "possible", "possible", True),
        ("time", "clearance", 60, 0.6, 0.474, 0.714, "not possible", "possible", False),
        ("time", "bilinear", 60, 0.267, 0.171, 0.391, "not possible", "not possible", True),
    ]
    df = pd.DataFrame(
        rows,
        columns=["method", "model", "n_curves", "recall", "recall_lo", "recall_hi", "verdict"]
        + ["paper_verdict", "agreement"],
    )
    df["agreement"] = df["agreement"].astype(object)
    return df.assign(
        noise=0.0,
        n_levels=10,
        design="all",
        n_excluded=0,
        detectability=0.9,
        precision=0.8,
        confused_with="",
        confused_share=0.0,
        verdict_by_design="high: 1/1 possible",
        n_seeds=5,
        n_seeds_possible=[5 if v == "possible" else 1 for v in df["verdict"]],
    )


def test_observability_block_reads_the_writer_format():
    """The renderer parses what observability.to_markdown writes (the format cannot drift apart)."""
    from obsstudy.learn.report_md import to_markdown

    md = to_markdown(_obs_df())
    tables = RT.parse_observability(md)
    assert sorted(tables) == ["hb", "time"]
    assert tables["hb"]["agreement"] == (1, 2)
    assert tables["time"]["agreement"] == (2, 3)
    out = RT.render_observability(md)
    lines = out.splitlines()
    assert lines[0] == "| model | paper (by eye) | measured, HB | measured, swept sine |"
    # paper rows only, in the table's order; bold where the measurement differs from the paper
    assert lines[2] == (
        "| `cubic_hardening` | possible | possible (90% [74%, 97%]; seeds 5/5; "
        "by window: high: 1/1 possible) "
        "| possible (93% [84%, 97%]; seeds 5/5; by window: high: 1/1 possible) |"
    )
    assert lines[3] == (
        "| `clearance` | possible | **not possible** (63% [46%, 78%]; seeds 1/5; "
        "by window: high: 1/1 possible) "
        "| **not possible** (60% [47%, 71%]; seeds 1/5; by window: high: 1/1 possible) |"
    )
    assert lines[4] == (
        "| `bilinear` | not possible | - | not possible (27% [17%, 39%]; seeds 1/5; "
        "by window: high: 1/1 possible) |"
    )
    assert len([x for x in lines if x.startswith("| `")]) == 3
    assert "Agreement with the paper: 1 of its 2 verdicts by HB, 2 of 3 by swept sine" in out


def test_include_block_is_verbatim(tmp_path):
    (tmp_path / "part.md").write_text("| a | b |\n|---|---|\n| 1 | 2 |\n")
    text = "x\n<!-- BEGIN generated: bench from part.md -->\nold\n<!-- END generated -->\ny\n"
    out = RT.render_file(text, tmp_path)
    assert out == (
        "x\n<!-- BEGIN generated: bench from part.md -->\n| a | b |\n|---|---|\n| 1 | 2 |\n"
        "<!-- END generated -->\ny\n"
    )
    assert RT.render_file(out, tmp_path) == out  # idempotent


@pytest.mark.parametrize(
    "text, message",
    [
        ("<!-- BEGIN generated: nosuch -->\n<!-- END generated -->\n", "unknown block 'nosuch'"),
        ("<!-- BEGIN generated: b from missing.md -->\n<!-- END generated -->\n", "missing.md"),
        ("<!-- BEGIN generated: b from x.md -->\nno end\n", "no '<!-- END generated -->'"),
    ],
)
def test_bad_blocks_fail_with_one_message(tmp_path, text, message):
    with pytest.raises(RT.BlockError, match=re.escape(message)):
        RT.render_file(text, tmp_path)


def test_cli_check_and_rewrite(tmp_path, capsys):
    f = tmp_path / "page.md"
    stale = "intro\n<!-- BEGIN generated: observability -->\nold table\n<!-- END generated -->\n"
    f.write_text(stale)
    assert RT.main(["--check", str(f)]) == 1
    assert f.read_text() == stale  # --check writes nothing
    assert RT.main([str(f)]) == 0
    assert "old table" not in f.read_text() and "| model | paper (by eye) |" in f.read_text()
    assert RT.main(["--check", str(f)]) == 0
    f.write_text("<!-- BEGIN generated: observability -->\n")
    assert RT.main([str(f)]) == 2
    assert capsys.readouterr().err.startswith("readme_tables: error: line 1: block 'observability' has no")


def test_technique_blocks_render_the_snapshot_of_a_study():
    """The README's technique block is the snapshot's list, and every model the snapshot
    calls observable by a measurement beyond the plot is 'possible' in its table."""
    from obsstudy.learn.techniques import TECHNIQUES

    md = (ROOT / RT.TECHNIQUES_SNAPSHOT).read_text(encoding="utf-8")
    block = RT.render_techniques(md)
    assert "Possible per technique" in block and "split by" in block
    tables = RT.render_technique_tables(md)
    lines = [
        m
        for m in (re.match(r"- (\w+): `([^`]+)` \(plot [0-9]+ %\): (.+)$", x) for x in block.splitlines())
        if m
    ]
    assert lines, "no model line in the technique block"
    for m in lines:
        method, model, by = m.groups()
        sec = tables.split(f"#### method: {method}\n")[1].split("#### method:")[0]
        row = next(r for r in sec.splitlines() if r.startswith(f"| `{model}` |"))
        for t in re.findall(r"(\w+): [0-9]+ %", by):
            assert "**possible**" in row.split(" | ")[1 + TECHNIQUES.index(t)]


def test_observability_markdown_states_the_gate_and_the_two_valued_jump_rows():
    """The swept-sine section says how many models the convergence gate passed, names those it
    did not, and the models with jump rows that round-off decides (``convergence.join``'s
    columns); HB sections and a table without the gate say nothing of it."""
    from obsstudy.learn.report_md import to_markdown

    df = _obs_df()
    assert "Convergence gate" not in to_markdown(df)
    t = df["method"] == "time"
    df["converged"] = pd.array([pd.NA] * len(df), dtype="boolean")
    df.loc[t, "converged"] = [True] * (int(t.sum()) - 1) + [False]
    df["conv_roundoff_n_rows"] = np.where(t, 130.0, np.nan)
    two = np.where(t & (df["model"] == "clearance"), 24.0, 0.0)
    df["conv_roundoff_n_two_valued"] = np.where(t, two, np.nan)
    md = to_markdown(df)
    hb, time = md.split("## method: time")
    assert "Convergence gate" not in hb
    last = df.loc[t, "model"].iloc[-1]
    n = int(t.sum())
    gate = f"Convergence gate (results/convergence.md): {n - 1} of {n} models converged; **not converged**"
    assert gate in time
    assert f"`{last}`." in time.split("\n\n")[2]
    assert "round-off picks which; the plots hold the one reached): `clearance` 24 of 130." in time
    assert "not checked" not in time
    df.loc[t & (df["model"] == "linear"), "converged"] = pd.NA
    assert f"{n - 2} of {n} models converged" in to_markdown(df)
    assert "; not checked: `linear`." in to_markdown(df).split("## method: time")[1].split("\n\n")[2]
    assert RT.render_observability(md) == RT.render_observability(to_markdown(_obs_df()))
