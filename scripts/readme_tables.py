"""Generated blocks of README.md and docs/*.md: rendered from committed files, never retyped.

A generated block is the text between two marker lines::

    <!-- BEGIN generated: NAME -->              a block with a renderer (RENDERERS)
    <!-- BEGIN generated: NAME from PATH -->    any committed markdown file PATH, included verbatim
    ...
    <!-- END generated -->

PATH is relative to the repository root. A NAME of ``RENDERERS`` renders its own
committed source (or PATH, if given); any other NAME needs ``from PATH``. The text
between the markers is replaced; the markers stay.

Blocks now: ``observability`` (README "Results of the default study"): the paper's
Table 2 beside the measured verdicts, ``leakage``: the leakage check of the
force design, ``validation``: the test set against grouped CV and
leave-one-strength-out, ``paper_rows``: every paper row at its window, and
``disagreements`` (docs/analysis.md): every disagreement with the paper with
the study's evidence and its figure (copied by ``--update`` to
``docs/figures/linearity/``), all from the committed snapshot
``docs/results/observability.md`` of a default-study ``results/observability.md``.

Usage (from the repository root, in the project's virtual environment)::

    python scripts/readme_tables.py            # rewrite the stale blocks of README.md and docs/*.md
    python scripts/readme_tables.py --check    # exit 1 if a block is stale (tests/test_docs.py asserts it)
    python scripts/readme_tables.py --update   # after `make study`: copy results/observability.md to the
                                               # snapshot, then rewrite the blocks
"""

from __future__ import annotations

import argparse
import datetime as _dt
import re
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: committed snapshot of the default study's results/observability.md
OBSERVABILITY_SNAPSHOT = "docs/results/observability.md"
#: committed snapshot of the same run's results/convergence.md (README block "convergence")
CONVERGENCE_SNAPSHOT = "docs/results/convergence.md"
#: committed copy of results/techniques.md (the technique comparison of the same run)
TECHNIQUES_SNAPSHOT = "docs/results/techniques.md"
#: committed copy of results/figures/techniques.png (identifiability by technique)
TECHNIQUE_FIGURE_SNAPSHOT = "docs/figures/techniques.png"
#: committed copies of the study's linearity figures of the disagreeing models (docs/analysis.md)
FIGURES_SNAPSHOT = "docs/figures/linearity"
#: width of a committed figure copy [px]
FIGURE_WIDTH = 900
#: files whose blocks the CLI renders (besides docs/*.md)
TARGETS = ("README.md",)
#: display name of a method in the README
METHOD_NAMES = {"hb": "HB", "hb_paper": "paper HB (no bias)", "time": "swept sine"}

BEGIN = re.compile(r"^<!-- BEGIN generated: (?P<name>[\w.-]+)(?: from (?P<path>\S+))? -->$")
END = "<!-- END generated -->"


class BlockError(ValueError):
    """A malformed block, an unknown block name or a missing source file."""


@dataclass(frozen=True)
class Block:
    name: str
    path: str | None  #: the source given in the marker (None: the renderer's default)
    start: int  #: line index of the BEGIN marker
    end: int  #: line index of the END marker


# --------------------------------------------------------------------------
# observability: the study's markdown table -> the README's comparison table
# --------------------------------------------------------------------------


def _cells(line: str) -> list[str]:
    """Cells of one markdown table row (``\\|`` is a literal bar)."""
    return [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]


def parse_observability(md: str) -> dict[str, dict]:
    """The per-method tables of an observability.md (the format of ``observability.to_markdown``).

    Returns ``{method: {"agreement": (agree, covered), "rows": [{column header: cell}, ...]}}``
    in the file's order; sections other than ``## method: M`` are ignored.
    """
    out: dict[str, dict] = {}
    method = None
    header = None
    for line in md.splitlines():
        if line.startswith("## "):
            m = re.fullmatch(r"## method: (\S+)", line.strip())
            method = m.group(1) if m else None
            header = None
            if method:
                out[method] = {"agreement": None, "rows": []}
            continue
        if method is None:
            continue
        m = re.fullmatch(r"Agreement with the paper: (\d+) of (\d+) rows that Table 2 covers\.", line.strip())
        if m:
            out[method]["agreement"] = (int(m.group(1)), int(m.group(2)))
        elif line.startswith("|"):
            cells = _cells(line)
            if header is None:
                header = cells
            elif not all(set(c) <= set("-:") for c in cells):
                out[method]["rows"].append(dict(zip(header, cells)))
    for method, t in out.items():
        if t["agreement"] is None:
            raise BlockError(f"observability table: method {method} has no 'Agreement with the paper' line")
    return out


def render_observability(md: str) -> str:
    """README table of the paper's verdicts beside the measured ones (rows the paper covers).

    Cells ``verdict (recall [95 % interval]; seeds k/n; class: ...)`` as the study writes them
    (seeds and equivalence class where the table has them); the verdict is bold
    where it differs from the paper's; ``-`` where a method has no row for the model.
    """
    tables = parse_observability(md)
    methods = [m for m in METHOD_NAMES if m in tables] + [m for m in tables if m not in METHOD_NAMES]
    by_model: dict[str, dict[str, dict]] = {}
    for method in methods:
        for r in tables[method]["rows"]:
            if r.get("paper"):
                by_model.setdefault(r["model"], {})[method] = r
    names = [METHOD_NAMES.get(m, m) for m in methods]
    lines = [
        "| model | paper (by eye) | " + " | ".join(f"measured, {n}" for n in names) + " |",
        "|---|---|" + "---|" * len(methods),
    ]
    for model, rows in by_model.items():
        paper = next(iter(rows.values()))["paper"]
        cells = []
        for method in methods:
            r = rows.get(method)
            if r is None:
                cells.append("-")
                continue
            verdict = f"**{r['measured']}**" if r["agree"] == "**no**" else r["measured"]
            notes = [r["recall [95 % CI]"].replace(" %", "%")]
            if r.get("seeds possible"):
                notes.append(f"seeds {r['seeds possible']}")
            if r.get("class (merged recall, verdict)"):
                notes.append(f"class: {r['class (merged recall, verdict)'].replace(' %', '%')}")
            if r.get("by design"):
                notes.append(f"by window: {r['by design']}")
            cells.append(f"{verdict} ({'; '.join(notes)})")
        lines.append(f"| `{model}` | {paper} | " + " | ".join(cells) + " |")
    parts = []
    for i, (m, name) in enumerate(zip(methods, names)):
        a, n = tables[m]["agreement"]
        parts.append(f"{a} of its {n} verdicts by {name}" if i == 0 else f"{a} of {n} by {name}")
    ref = re.search(r"^Reference condition: (.*?)\. ", md, flags=re.M)
    lines += [
        "",
        "Agreement with the paper: "
        + ", ".join(parts)
        + (f" (reference condition: {ref.group(1)})." if ref else "."),
    ]
    return "\n".join(lines) + "\n"


def render_disagreements(md: str) -> str:
    """Every row where the measured verdict differs from the paper's, with the study's evidence.

    Per method: model, the paper's and the measured verdict, recall [95 % interval],
    calibrated detection power, the model it is most confused with, the verdict per
    force window, and the study's figure of its linearity plots.
    """
    tables = parse_observability(md)
    lines = []
    for method, t in tables.items():
        rows = [r for r in t["rows"] if r.get("agree") == "**no**"]
        name = METHOD_NAMES.get(method, method)
        lines += [f"**{name}**: {len(rows)} disagreements.", ""]
        if not rows:
            continue
        lines += [
            "| model | paper | measured | recall [95 % CI] | detection power "
            "| most confused with | by window |",
            "|---|---|---|---|---|---|---|",
        ]
        for r in rows:
            lines.append(
                f"| `{r['model']}` ([figure](figures/linearity/{r['model']}.png)) | {r['paper']} | "
                f"{r['measured']} | {r['recall [95 % CI]']} | {r.get('detection power', '')} | "
                f"{r.get('most confused with', '')} | {r.get('by design', '')} |"
            )
        lines.append("")
    return "\n".join(lines).rstrip("\n") + "\n"


def _section(md: str, heading: str) -> str:
    """The body of the ``## heading`` section of an observability.md (``report_md``)."""
    lines = md.splitlines()
    try:
        i = lines.index(f"## {heading}")
    except ValueError:
        raise BlockError(f"observability table: no '## {heading}' section") from None
    j = next((k for k in range(i + 1, len(lines)) if lines[k].startswith("## ")), len(lines))
    return "\n".join(lines[i + 1 : j]).strip("\n") + "\n"


def render_leakage(md: str) -> str:
    """The leakage-check section of an observability.md, without its heading."""
    return _section(md, "Leakage check of the force design")


def render_paper_rows(md: str) -> str:
    """Every paper row at its window, HB and paper HB and swept sine, 60 and 16 classes."""
    return _section(md, "The paper's rows at their windows")


def render_paper_rows_summary(md: str) -> str:
    """One line per method: agreement at the paper's windows, 60 and 16 classes."""
    body = render_paper_rows(md)
    out, method = [], None
    for line in body.splitlines():
        m = re.fullmatch(r"### method: (\S+)", line.strip())
        if m:
            method = m.group(1)
        elif method and line.startswith("Agreement at the paper's windows: "):
            text = line[len("Agreement at the paper's windows: ") :]
            out.append(f"- {METHOD_NAMES.get(method, method)}: {text}")
            method = None
    if not out:
        raise BlockError("observability table: no 'Agreement at the paper's windows' lines")
    return "\n".join(out) + "\n"


def render_validation(md: str) -> str:
    """The validation section (test set, grouped CV, leave-one-strength-out), without its heading."""
    return _section(md, "Validation: test set, grouped CV, leave-one-strength-out")


def include(md: str) -> str:
    """A committed markdown file, verbatim (ending with a newline)."""
    return md if md.endswith("\n") else md + "\n"


def render_techniques(md: str) -> str:
    """The models a measurement beyond the plot makes observable and the classes
    it splits, from a techniques.md (``learn.technique_tables.markdown``)."""
    from obsstudy.learn.technique_tables import BECOME_HEADING, SPLIT_HEADING

    return _section(md, BECOME_HEADING) + "\n" + f"{SPLIT_HEADING}:\n\n" + _section(md, SPLIT_HEADING)


def render_technique_tables(md: str) -> str:
    """Every method's table of a techniques.md, headings two levels down."""
    i = md.index("\n## method: ")
    return "\n".join(("##" + ln) if ln.startswith("## ") else ln for ln in md[i + 1 :].splitlines()) + "\n"


#: block name -> (renderer of the source text, default source path)
RENDERERS: dict[str, tuple[Callable[[str], str], str]] = {
    "observability": (render_observability, OBSERVABILITY_SNAPSHOT),
    "leakage": (render_leakage, OBSERVABILITY_SNAPSHOT),
    "validation": (render_validation, OBSERVABILITY_SNAPSHOT),
    "paper_rows": (render_paper_rows, OBSERVABILITY_SNAPSHOT),
    "paper_rows_summary": (render_paper_rows_summary, OBSERVABILITY_SNAPSHOT),
    "disagreements": (render_disagreements, OBSERVABILITY_SNAPSHOT),
    "techniques": (render_techniques, TECHNIQUES_SNAPSHOT),
    "technique_tables": (render_technique_tables, TECHNIQUES_SNAPSHOT),
}


# --------------------------------------------------------------------------
# blocks
# --------------------------------------------------------------------------


def blocks(text: str) -> list[Block]:
    """The generated blocks of ``text`` in order; raises BlockError for an unclosed or nested one."""
    lines = text.splitlines()
    out = []
    i = 0
    while i < len(lines):
        m = BEGIN.match(lines[i])
        if m is None:
            if lines[i].strip() == END:
                raise BlockError(f"line {i + 1}: '{END}' without a BEGIN marker")
            i += 1
            continue
        j = i + 1
        while j < len(lines) and lines[j].strip() != END:
            if BEGIN.match(lines[j]):
                raise BlockError(f"line {j + 1}: block '{m['name']}' (line {i + 1}) not closed before it")
            j += 1
        if j == len(lines):
            raise BlockError(f"line {i + 1}: block '{m['name']}' has no '{END}'")
        out.append(Block(m["name"], m["path"], i, j))
        i = j + 1
    return out


def render_block(block: Block, root: Path) -> str:
    """The content of one block, rendered from its committed source under ``root``."""
    if block.name in RENDERERS:
        renderer, default = RENDERERS[block.name]
        path = block.path or default
    elif block.path:
        renderer, path = include, block.path
    else:
        raise BlockError(
            f"unknown block '{block.name}': known {sorted(RENDERERS)}, or name a file: "
            f"'<!-- BEGIN generated: {block.name} from PATH -->'"
        )
    src = Path(root) / path
    if not src.is_file():
        raise BlockError(f"block '{block.name}': source {path} not found")
    return renderer(src.read_text(encoding="utf-8"))


def render_file(text: str, root: Path = ROOT) -> str:
    """``text`` with every generated block replaced by its rendering (pure: reads only the sources)."""
    lines = text.splitlines(keepends=True)
    out = []
    pos = 0
    for b in blocks(text):
        out += lines[pos : b.start + 1]
        out.append(render_block(b, root))
        pos = b.end
    out += lines[pos:]
    return "".join(out)


# --------------------------------------------------------------------------
# snapshot
# --------------------------------------------------------------------------


def snapshot_header(run_date: str) -> str:
    return (
        f"<!-- snapshot of results/observability.md from the default study of {run_date} "
        "(python scripts/readme_tables.py --update) -->\n"
    )


def update_snapshot(root: Path = ROOT, results: Path | None = None) -> Path:
    """Copy ``results/observability.md`` of a default-study run to the committed snapshot.

    Refuses (BlockError) a table that does not cover every model id, e.g. the quick study's.
    """
    from obsstudy.physics.models import ALL_IDS

    src = Path(results or Path(root) / "results") / "observability.md"
    if not src.is_file():
        raise BlockError(f"{src} not found: run the default study first (make study)")
    md = src.read_text(encoding="utf-8")
    for method, t in parse_observability(md).items():
        have = {r["model"] for r in t["rows"]}
        if set(ALL_IDS) - have:
            raise BlockError(
                f"{src}: method {method} covers {len(have & set(ALL_IDS))} of the {len(ALL_IDS)} model ids: "
                "not the default study (run make study first)"
            )
    run_date = _dt.datetime.fromtimestamp(src.stat().st_mtime, _dt.UTC).date().isoformat()
    dst = Path(root) / OBSERVABILITY_SNAPSHOT
    dst.parent.mkdir(parents=True, exist_ok=True)
    dst.write_text(snapshot_header(run_date) + md, encoding="utf-8")
    conv = src.with_name("convergence.md")
    if conv.is_file():  # the convergence gate's summary of the same run, verbatim
        (Path(root) / CONVERGENCE_SNAPSHOT).write_text(conv.read_text(encoding="utf-8"), encoding="utf-8")
    tech = src.with_name("techniques.md")
    if tech.is_file():  # the technique comparison of the same run, verbatim, and its figure
        (Path(root) / TECHNIQUES_SNAPSHOT).write_text(tech.read_text(encoding="utf-8"), encoding="utf-8")
        _small_png(src.parent / "figures" / "techniques.png", Path(root) / TECHNIQUE_FIGURE_SNAPSHOT)
    copy_figures(md, src.parent / "figures" / "linearity", Path(root) / FIGURES_SNAPSHOT)
    return dst


def disagreeing_models(md: str) -> list[str]:
    """Model ids with a disagreement with the paper in any method, in table order."""
    out: dict[str, None] = {}
    for t in parse_observability(md).values():
        for r in t["rows"]:
            if r.get("agree") == "**no**":
                out[r["model"]] = None
    return list(out)


def copy_figures(md: str, src_dir: Path, dst_dir: Path) -> list[Path]:
    """Copies (``FIGURE_WIDTH`` px wide) of the study's linearity figures of the disagreeing
    models into ``dst_dir`` (128 colours: line plots); figures of other models there are removed."""

    dst_dir.mkdir(parents=True, exist_ok=True)
    want = disagreeing_models(md)
    for old in dst_dir.glob("*.png"):
        if old.stem not in want:
            old.unlink()
    out = []
    for mid in want:
        src = src_dir / f"{mid}.png"
        if not src.is_file():
            raise BlockError(f"{src} not found: the study writes a figure per model")
        out.append(_small_png(src, dst_dir / f"{mid}.png"))
    return out


def _small_png(src: Path, dst: Path) -> Path:
    """A ``FIGURE_WIDTH`` px wide, 128-colour copy of the figure ``src`` at ``dst``."""
    from PIL import Image

    if not src.is_file():
        raise BlockError(f"{src} not found: the study writes it")
    dst.parent.mkdir(parents=True, exist_ok=True)
    with Image.open(src) as im:
        h = round(im.height * FIGURE_WIDTH / im.width)
        small = im.convert("RGB").resize((FIGURE_WIDTH, h), Image.LANCZOS)
        small = small.quantize(colors=128, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)
        small.save(dst, optimize=True)
    return dst


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("files", nargs="*", help="files to render (default: README.md and docs/*.md)")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--check", action="store_true", help="only report stale blocks (exit 1 if any)")
    g.add_argument("--update", action="store_true", help="first refresh the snapshot from results/")
    args = ap.parse_args(argv)
    default = [ROOT / t for t in TARGETS] + sorted((ROOT / "docs").glob("*.md"))
    files = [Path(f) for f in args.files] or default
    try:
        if args.update:
            print(f"wrote {update_snapshot().relative_to(ROOT)}")
        stale = []
        for f in files:
            text = f.read_text(encoding="utf-8")
            new = render_file(text)
            if new != text:
                stale.append(f)
                if not args.check:
                    f.write_text(new, encoding="utf-8")
    except BlockError as e:
        print(f"readme_tables: error: {e}", file=sys.stderr)
        return 2
    for f in stale:
        print(f"{'stale' if args.check else 'rewrote'}: {f}")
    return 1 if args.check and stale else 0


if __name__ == "__main__":
    sys.exit(main())
