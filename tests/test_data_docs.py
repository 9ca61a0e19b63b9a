"""docs/data.md names every column, type, unit and metadata key of the real outputs.

Runs on the session's quick study (tests/conftest.py): a column, a Parquet
metadata key or a model.json key that the code writes but the data
dictionary does not name fails here, as does a documented Arrow type or
unit of the linearity dataset that the files do not have.
"""

from __future__ import annotations

import json
import re

import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest

from conftest import ROOT

pytestmark = pytest.mark.slow

DOC = (ROOT / "docs" / "data.md").read_text()


def _section(title: str) -> str:
    """Text of the '## ...' section whose heading contains ``title``."""
    parts = re.split(r"^## ", DOC, flags=re.M)
    hits = [p for p in parts if p.splitlines()[0].find(title) >= 0]
    assert len(hits) == 1, f"docs/data.md: no single section '{title}'"
    return hits[0]


def _table(section: str) -> dict[str, list[str]]:
    """Documented names in the section's tables -> the other cells of their first row."""
    out = {}
    for line in section.splitlines():
        if not line.startswith("| `"):
            continue
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
        for name in re.findall(r"`([^`]+)`", cells[0]):
            out.setdefault(name, cells[1:])  # the first table (the columns) wins
    return out


def _named(section: str) -> set[str]:
    return set(re.findall(r"`([^`]+)`", section))


def _type(t) -> str:
    """Arrow type as documented: ``string`` for large_string, ``list<double>`` for a list of
    doubles (the list's field name, ``item`` in memory and ``element`` in Parquet, left out)."""
    s = re.sub(r"list<(item|element): ", "list<", str(t))
    return "string" if s == "large_string" else s


def _undocumented(names, section: str) -> list[str]:
    named = _named(section)
    return sorted(
        n for n in names if n not in named and not (n.startswith("proba__") and "proba__ID" in named)
    )


def test_linearity_columns_types_units(quick_results):
    sec = _section("results/linearity/")
    rows = _table(sec)
    dset = ds.dataset(quick_results / "linearity", format="parquet", partitioning="hive")
    f0 = sorted((quick_results / "linearity").rglob("*.parquet"))[0]
    fschema = pq.read_schema(f0)
    assert _undocumented(dset.schema.names, sec) == []
    for field in dset.schema:
        cells = rows[field.name]
        if field.name == "model":  # the partition: dictionary/str depending on the reader
            assert cells[0] == "string"
            continue
        assert cells[0] == _type(field.type), (field.name, cells[0], field.type)
        unit = fschema.field(field.name).metadata[b"unit"].decode()
        assert cells[1] == unit, (field.name, cells[1], unit)
    # the status table names every flag the files hold
    import pandas as pd

    statuses = set(pd.read_parquet(quick_results / "linearity", columns=["status"])["status"])
    assert statuses <= set(rows), statuses - set(rows)
    for f in sorted((quick_results / "linearity").rglob("*.parquet")):
        md = pq.read_schema(f).metadata or {}
        assert _undocumented([k.decode() for k in md], sec) == [], f


@pytest.mark.parametrize(
    "name, title",
    [
        ("features", "results/features.parquet"),
        ("predictions", "results/predictions.parquet"),
        ("predictions_singles", "results/predictions.parquet"),
    ],
)
def test_table_columns_and_metadata(quick_results, name, title):
    sec = _section(title)
    schema = pq.read_schema(quick_results / f"{name}.parquet")
    assert _undocumented(schema.names, sec) == []
    assert _undocumented([k.decode() for k in schema.metadata], sec) == []
    rows = _table(sec)
    for field in schema:  # a documented type must be the stored one
        cells = rows.get(field.name)
        if cells and cells[0]:
            assert cells[0] == _type(field.type), (field.name, cells[0], field.type)


def test_features_documents_p_span_and_reasons(quick_results):
    import pandas as pd

    sec = _section("results/features.parquet")
    f = pd.read_parquet(quick_results / "features.parquet")
    assert "p_span" in _named(sec)
    reasons = set(f["exclude_reason"]) - {""}
    assert reasons <= _named(sec), reasons


def test_csv_columns(quick_results):
    sec = _section("results/observability.csv")
    import pandas as pd

    for path in ["observability.csv", "observability_vs_noise.csv", "observability_vs_levels.csv"]:
        cols = pd.read_csv(quick_results / path, nrows=1).columns
        assert _undocumented(cols, sec) == [], path
    cols = pd.read_csv(quick_results / "paper_rows.csv", nrows=1).columns
    assert {"window", "verdict", "agreement", "verdict_singles"} <= set(cols)
    assert _undocumented(cols, _section("results/paper_rows.csv")) == []
    cols = pd.read_csv(quick_results / "validation.csv", nrows=1).columns
    assert {"recall_test", "recall_cv", "recall_extrapolation"} <= set(cols)
    assert _undocumented(cols, _section("results/validation.csv")) == []
    conf = sorted((quick_results / "confusion").glob("*.csv"))
    assert conf and all(p.read_text().startswith("true,") for p in conf)
    assert "`true`" in _section("results/confusion/")


def _keys(d: dict, prefix: str = "") -> list[str]:
    return [prefix + k for k in d]


def test_model_json_keys(quick_results):
    sec = _section("results/model/")
    meta = json.loads((quick_results / "model" / "model.json").read_text())
    assert _undocumented(meta, sec) == []
    assert _undocumented(meta["versions"], sec) == []
    assert _undocumented(meta["cfg"], sec) == []
    named = _named(sec)
    for mm in meta["methods"].values():
        assert (quick_results / "model" / mm["file"]).is_file()
        assert sorted(k for k in mm if f"methods.M.{k}" not in named) == []
        assert _undocumented(mm["cv_scores"], sec) == []
        for cand in mm["cv_scores"]["candidates"].values():
            assert _undocumented(cand, sec) == []
        tr = mm.get("training")
        if tr:
            assert _undocumented(tr, sec) == []
            for fs in tr["features"].values():
                assert _undocumented(fs, sec) == []
            if tr.get("p_span"):
                assert _undocumented(tr["p_span"], sec) == []


def test_grid_and_warmup_json_keys(quick_results):
    sec = _section("results/grid/ID.json")
    g = json.loads(next((quick_results / "grid").glob("*.json")).read_text())
    assert _undocumented(g, sec) == []
    assert _undocumented(g["points"][0], sec) == []
    assert _undocumented(next(iter(g["designs"].values())), sec) == []
    w = json.loads((quick_results / "warmup.json").read_text())
    assert _undocumented(w, sec) == []
