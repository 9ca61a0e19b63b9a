"""Parquet writer: declared schema, unit metadata, provenance, atomicity."""

import json
import os

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from obsstudy import __version__, io


def _rows(n=3):
    return pd.DataFrame(
        {
            "model": ["linear"] * n,
            "stiffness": ["linear"] * n,
            "damping": ["viscous"] * n,
            "params": ['{"c": 0.8, "k": 6000.0, "m": 1.5}'] * n,
            "param_id": ["abc"] * n,
            "method": ["hb"] * n,
            "sweep": ["phase_resonance"] * n,
            "branch": np.zeros(n, dtype="int16"),
            "level": np.arange(n, dtype="int32"),
            "p_amp": np.linspace(1, 2, n),
            "u_amp": np.linspace(0.01, 0.02, n),
            "f_res": np.full(n, 10.0),
            "zeta_eq": np.full(n, 0.004),
            "u_mean": np.zeros(n),
            "jump": np.zeros(n, dtype=bool),
            "status": ["ok"] * n,
            "f_start": np.full(n, np.nan),
            "f_end": np.full(n, np.nan),
            "duration": np.full(n, np.nan),
            "dt": np.full(n, np.nan),
        }
    )


def test_schema_units_and_provenance(tmp_path):
    path = tmp_path / "x.parquet"
    io.write_parquet(_rows(), path, io.provenance({"a": 1}))
    schema = pq.read_schema(path)
    assert schema.field("u_amp").metadata[b"unit"] == b"m"
    assert schema.field("f_res").metadata[b"unit"] == b"Hz"
    assert str(schema.field("level").type) == "int32"
    meta = io.read_metadata(path)
    assert meta["obsstudy_version"] == __version__
    assert meta["config_hash"] == io.config_hash({"a": 1})
    assert json.loads(meta["units"])["p_amp"] == "N"
    back = pd.read_parquet(path)
    pd.testing.assert_frame_equal(back, _rows(), check_dtype=False)


def test_config_hash_ignores_key_order():
    assert io.config_hash({"a": 1, "b": [1, 2]}) == io.config_hash({"b": [1, 2], "a": 1})
    assert io.config_hash({"a": 1}) != io.config_hash({"a": 2})


def test_failed_write_leaves_old_file_and_no_temp(tmp_path):
    path = tmp_path / "x.parquet"
    io.write_parquet(_rows(2), path)
    before = path.read_bytes()
    bad = _rows(2)
    bad["p_amp"] = ["not", "float"]  # cannot be cast to the declared float64 column
    with pytest.raises(ValueError, match="float"):
        io.write_parquet(bad, path)
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["x.parquet"]


def test_atomic_path_interrupted(tmp_path):
    target = tmp_path / "sub" / "t.csv"
    with pytest.raises(KeyboardInterrupt):
        with io.atomic_path(target) as tmp:
            tmp.write_text("half")
            raise KeyboardInterrupt
    assert not target.exists() and os.listdir(target.parent) == []


def test_write_text_is_the_one_atomic_text_writer(tmp_path, monkeypatch):
    from pathlib import Path

    target = tmp_path / "sub" / "t.md"
    assert io.write_text(target, "p_ref ≥ 0.5 N\n") == target
    assert target.read_bytes() == "p_ref ≥ 0.5 N\n".encode()  # UTF-8
    # a writer failing half-way (disk full) leaves the old file and no temporary file
    real = Path.write_text

    def half(self, text, *a, **k):
        real(self, text[:3], *a, **k)
        raise OSError(28, "No space left on device (injected)")

    monkeypatch.setattr(Path, "write_text", half)
    with pytest.raises(OSError, match="No space"):
        io.write_text(target, "new content\n")
    assert target.read_bytes() == "p_ref ≥ 0.5 N\n".encode()
    assert os.listdir(target.parent) == ["t.md"]
    # the study's other wrappers are gone: one writer
    from obsstudy.learn import classify, observability
    from obsstudy.study import jobs

    for mod in (jobs, classify, observability):
        assert not [n for n in vars(mod) if n.startswith(("_write_text", "_atomic"))], mod.__name__
