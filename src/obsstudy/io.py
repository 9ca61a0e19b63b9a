"""Parquet output: documented schema, provenance metadata, atomic writes.

Every table the project writes goes through :func:`write_parquet`,
:func:`write_text` (JSON, CSV, markdown) or, for writers that take a file
name, :func:`atomic_path`: data is written to a temporary file
in the target directory and moved into place with ``os.replace``, so a
reader (or a later Snakemake run) never sees a half-written file.

Column documentation (meaning and unit) lives in :data:`COLUMNS` and is
stored in the Parquet schema metadata of every file (per-field metadata
``unit`` and ``doc``), together with the package version, the command line
and, where given, the configuration hash.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import sys
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from . import __version__

#: simulation methods (values of column ``method``): harmonic balance (first order, with the
#: bias term), the paper's harmonic balance (first order about zero, no bias term) and
#: swept-sine time integration
METHODS = ("hb", "hb_paper", "time")
#: the harmonic-balance methods (phase-resonance rows) -> with the bias (mean offset) term
HB_METHODS = {"hb": True, "hb_paper": False}
#: sweep directions of the time method (values of column ``sweep``)
SWEEPS = ("up", "down")
#: the columns that identify a swept-sine row of the study within one model (parameter
#: set, force design, level, sweep): the convergence gate's reruns, the round-off flip check
ROW_KEYS = ["param_id", "design", "level", "sweep"]

#: column -> (arrow type, unit, meaning) of the linearity-plot rows
COLUMNS: dict[str, tuple[pa.DataType, str, str]] = {
    "model": (pa.string(), "", "model id (models.ALL_IDS)"),
    "stiffness": (pa.string(), "", "stiffness family: 'linear' or the stiffness model id"),
    "damping": (pa.string(), "", "damping family: 'viscous' or the damping model id"),
    "params": (pa.string(), "", "model parameters, JSON object with sorted keys, SI units"),
    "param_id": (pa.string(), "", "stable hash of model id and params (models.param_id)"),
    "method": (
        pa.string(),
        "",
        "'hb' (harmonic balance with the bias term), 'hb_paper' (the paper's: no bias term) "
        "or 'time' (swept-sine integration)",
    ),
    "sweep": (pa.string(), "", "'up', 'down' (time) or 'phase_resonance' (hb)"),
    "branch": (pa.int16(), "", "hb: index of the amplitude root at this force, 0 = smallest; time: 0"),
    "level": (pa.int32(), "", "force level index, 0 = smallest force"),
    "p_amp": (pa.float64(), "N", "excitation force amplitude"),
    "u_amp": (pa.float64(), "m", "response amplitude 0.5(|max u| + |min u|) (hb: A)"),
    "f_res": (
        pa.float64(),
        "Hz",
        "resonance frequency: excitation frequency at the largest response (hb: phase-resonance frequency)",
    ),
    "zeta_eq": (pa.float64(), "-", "equivalent viscous damping ratio at resonance (hb; null for time)"),
    "u_mean": (pa.float64(), "m", "mean offset 0.5(max u + min u) (hb: bias u0, 0 without bias term)"),
    "jump": (pa.bool_(), "", "time: up and down sweeps disagree beyond tolerance; hb: several roots"),
    "status": (
        pa.string(),
        "",
        "'ok' or the flag: no_hb_solution, falling_branch (hb root where "
        "dp/dA < 0), band_edge, no_motion, diverged, non_finite (time)",
    ),
    "f_start": (pa.float64(), "Hz", "sweep start frequency (time; null for hb)"),
    "f_end": (pa.float64(), "Hz", "sweep end frequency (time; null for hb)"),
    "duration": (pa.float64(), "s", "sweep duration (time; null for hb)"),
    "dt": (pa.float64(), "s", "integration time step (time; null for hb)"),
    # the resonant cycle: the excitation cycle holding the peak f_res is taken from (time only)
    "h2": (
        pa.float64(),
        "-",
        "2nd harmonic distortion |U2|/|U1| of u over the resonant excitation cycle "
        "(time; NaN for hb: first-order HB has no higher harmonics)",
    ),
    "h3": (
        pa.float64(),
        "-",
        "3rd harmonic distortion |U3|/|U1| of u over the resonant excitation cycle (time; NaN for hb)",
    ),
    "h2_phase": (
        pa.float64(),
        "rad",
        "phase of the 2nd harmonic relative to the fundamental, arg U2 - 2 arg U1 in (-pi, pi] "
        "(time; NaN for hb)",
    ),
    "h3_phase": (
        pa.float64(),
        "rad",
        "phase of the 3rd harmonic relative to the fundamental, arg U3 - 3 arg U1 in (-pi, pi] "
        "(time; NaN for hb)",
    ),
    "fs_u": (
        pa.list_(pa.float64()),
        "m",
        "force-state snapshot: u at the 32 excitation phases 2 pi j/32 (j = 0..31) of the "
        "resonant cycle (time; null for hb)",
    ),
    "fs_v": (pa.list_(pa.float64()), "m/s", "force-state snapshot: velocity v at the same 32 phases"),
    "fs_r": (
        pa.list_(pa.float64()),
        "N",
        "force-state snapshot: restoring force r = p - m a (element forces + c v) at the same 32 phases",
    ),
}


def config_hash(config: Mapping) -> str:
    """SHA-256 (first 16 hex digits) of a configuration, key order independent."""
    blob = json.dumps(config, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def schema_for(df: pd.DataFrame, extra_docs: Mapping[str, tuple[str, str]] | None = None) -> pa.Schema:
    """Arrow schema of ``df`` with per-field ``unit``/``doc`` metadata.

    Columns in :data:`COLUMNS` get their declared type; other columns keep
    the type pandas infers and take their documentation from ``extra_docs``
    (column -> (unit, meaning)) when given.
    """
    inferred = pa.Schema.from_pandas(df, preserve_index=False)
    fields = []
    for f in inferred:
        if f.name in COLUMNS:
            typ, unit, doc = COLUMNS[f.name]
        else:
            typ = f.type
            unit, doc = (extra_docs or {}).get(f.name, ("", ""))
        fields.append(pa.field(f.name, typ, nullable=True, metadata={"unit": unit, "doc": doc}))
    return pa.schema(fields)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success move it into place.

    The temporary file (``.NAME.XXXXXXXX.tmp`` in the target's directory) is
    flushed to disk (fsync) before the rename, so that after a crash or power
    loss ``path`` is either the old or the complete new file. On an exception
    the temporary file is removed and ``path`` is untouched; a writer killed
    outright leaves the temporary file, which the rerun of its job removes
    (``study.clear_stale_temp``).
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    try:
        yield Path(tmp)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the usual mode
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (:func:`atomic_path`)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def provenance(config: Mapping | None = None, command: str | None = None, **extra) -> dict[str, str]:
    """Provenance metadata: package version, command line, config hash."""
    meta = {
        "obsstudy_version": __version__,
        "command": command if command is not None else " ".join(sys.argv),
    }
    if config is not None:
        meta["config_hash"] = config_hash(config)
    meta.update(
        {
            k: (v if isinstance(v, str) else json.dumps(v, sort_keys=True, default=str))
            for k, v in extra.items()
        }
    )
    return meta


def write_parquet(
    df: pd.DataFrame,
    path: str | os.PathLike,
    metadata: Mapping[str, str] | None = None,
    extra_docs: Mapping[str, tuple[str, str]] | None = None,
) -> Path:
    """Write ``df`` atomically as Parquet with documented schema and metadata.

    ``metadata`` (str -> str) is stored in the schema metadata next to the
    provenance (see :func:`provenance`) and the column units as JSON under
    ``units``.
    """
    schema = schema_for(df, extra_docs)
    table = pa.Table.from_pandas(df, schema=schema, preserve_index=False)
    meta = dict(provenance())
    meta.update(metadata or {})
    meta["units"] = json.dumps({f.name: f.metadata[b"unit"].decode() for f in schema}, sort_keys=True)
    table = table.replace_schema_metadata(
        {**(table.schema.metadata or {}), **{k: str(v) for k, v in meta.items()}}
    )
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, compression="zstd")
    return Path(path)


def read_metadata(path: str | os.PathLike) -> dict[str, str]:
    """Schema metadata of a Parquet file as str -> str (pandas' entry dropped)."""
    md = pq.read_schema(path).metadata or {}
    return {k.decode(): v.decode() for k, v in md.items() if k != b"pandas"}
