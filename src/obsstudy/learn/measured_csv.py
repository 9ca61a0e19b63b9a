"""Reading and validating a measured linearity plot (CSV or DataFrame, docs/measured.md).

One row per force level with the columns ``COLUMNS`` (``p_amp`` [N],
``u_amp`` [m], ``f_res`` [Hz], finite and > 0) and optionally
``SWEEP_COLUMN`` (``up`` or ``down``); at least ``features.MIN_LEVELS``
levels per sweep, distinct ``p_amp`` per sweep. Every problem is one
``MeasuredInputError`` line naming the file, the column, the data row (and
CSV line) and the allowed values.
"""

from __future__ import annotations

import csv
import difflib
import io
import math
import numbers
import os
import re
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import InputError
from ..io import SWEEPS
from . import features as fx


class MeasuredInputError(InputError):
    """A measured plot, an option or a classifier directory cannot be used."""


#: required columns: name -> (unit, meaning)
COLUMNS = {
    "p_amp": ("N", "force amplitude"),
    "u_amp": ("m", "vibration amplitude"),
    "f_res": ("Hz", "resonance frequency"),
}
#: the optional column and its allowed values
SWEEP_COLUMN = "sweep"
_NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_NONFINITE = {"nan", "inf", "infinity"}


def _allowed_columns() -> str:
    req = ", ".join(f"{c} [{u}]" for c, (u, _) in COLUMNS.items())
    return f"{req}, {SWEEP_COLUMN} (optional: {'|'.join(SWEEPS)})"


def _read_text(source) -> tuple[str, str]:
    """(name for messages, text) of a path or an open text/binary buffer."""
    if hasattr(source, "read"):
        name = str(getattr(source, "name", "<buffer>"))
        raw = source.read()
    else:
        path = Path(os.fspath(source))
        name = str(path)
        try:
            raw = path.read_bytes()
        except FileNotFoundError:
            raise MeasuredInputError(f"measured plot {name}: no such file") from None
        except IsADirectoryError:
            raise MeasuredInputError(f"measured plot {name}: is a directory, expected a CSV file") from None
        except OSError as exc:
            raise MeasuredInputError(f"measured plot {name}: cannot be read ({exc.strerror})") from None
    if isinstance(raw, bytes):
        if not raw:
            raise MeasuredInputError(
                f"measured plot {name}: the file is empty (0 bytes); expected a header line "
                f"'p_amp,u_amp,f_res[,sweep]' and one row per force level"
            )
        try:
            raw = raw.decode("utf-8-sig")
        except UnicodeDecodeError as exc:
            raise MeasuredInputError(
                f"measured plot {name}: not UTF-8 text (byte {exc.start}); save the CSV as UTF-8"
            ) from None
    return name, raw.lstrip("\ufeff")


def _parse_csv(name: str, text: str) -> tuple[list[str], list[list[str]], list[int]]:
    """Header, data rows and their CSV line numbers; blank lines are skipped."""
    reader = csv.reader(io.StringIO(text, newline=""), skipinitialspace=False, strict=True)
    header, rows, lines = None, [], []
    try:
        for rec in reader:
            if not rec or (len(rec) == 1 and not rec[0].strip()):  # blank line
                continue
            if header is None:
                header = [x.strip() for x in rec]
                continue
            if len(rec) != len(header):
                raise MeasuredInputError(
                    f"measured plot {name}: line {reader.line_num} (data row {len(rows) + 1}) "
                    f"has {len(rec)} fields, the header has {len(header)} "
                    f"({','.join(header)!r})"
                )
            rows.append(rec)
            lines.append(reader.line_num)
    except csv.Error as exc:
        raise MeasuredInputError(
            f"measured plot {name}: line {reader.line_num}: not valid CSV ({exc})"
        ) from None
    if header is None:
        raise MeasuredInputError(
            f"measured plot {name}: no header line (the file holds only blank lines); expected "
            f"'p_amp,u_amp,f_res[,sweep]' and one row per force level"
        )
    return header, rows, lines


def _check_columns(name: str, columns) -> list[str]:
    cols = [str(c).strip() for c in columns]
    allowed = list(COLUMNS) + [SWEEP_COLUMN]
    for i, c in enumerate(cols):
        if c == "":
            raise MeasuredInputError(
                f"measured plot {name}: column {i + 1} of the header has no name; "
                f"allowed columns: {_allowed_columns()}"
            )
    seen = set()
    for c in cols:
        if c in seen:
            raise MeasuredInputError(
                f"measured plot {name}: column {c!r} appears twice in the header; "
                f"allowed columns: {_allowed_columns()}"
            )
        seen.add(c)
    unknown = [c for c in cols if c not in allowed]
    if unknown:
        missing = [a for a in allowed if a not in cols] or allowed
        parts = []
        for c in unknown:
            close = difflib.get_close_matches(c.lower(), missing, n=1, cutoff=0.6)
            parts.append(f"{c!r}" + (f" (did you mean {close[0]!r}?)" if close else ""))
        raise MeasuredInputError(
            f"measured plot {name}: unknown column{'s' if len(parts) > 1 else ''} "
            f"{', '.join(parts)}; allowed columns: {_allowed_columns()}"
        )
    missing = [c for c in COLUMNS if c not in cols]
    if missing:
        c = missing[0]
        unit, meaning = COLUMNS[c]
        raise MeasuredInputError(
            f"measured plot {name}: missing column {c!r} ({meaning} [{unit}]); "
            f"allowed columns: {_allowed_columns()}"
        )
    return cols


def _where(row: int, lines) -> str:
    return f"data row {row + 1}" + (f" (line {lines[row]})" if lines is not None else "")


def _number(name: str, col: str, where: str, cell) -> float:
    unit = COLUMNS[col][0]
    head = f"measured plot {name}: column {col!r}, {where}:"
    allowed = f"allowed: a finite number > 0 [{unit}]"
    if isinstance(cell, str):
        t = cell.strip()
        if not t:
            raise MeasuredInputError(f"{head} empty value; {allowed}")
        if not _NUMBER.fullmatch(t):
            kind = (
                "is not finite (NaN or infinite)"
                if t.lower().lstrip("+-") in _NONFINITE
                else "is not a number"
            )
            raise MeasuredInputError(f"{head} {t!r} {kind}; {allowed}")
        x = float(t)
    elif isinstance(cell, numbers.Real) and not isinstance(cell, (bool, np.bool_)):
        x = float(cell)
    else:
        what = "empty value" if cell is None or cell is pd.NA else f"{cell!r} is not a number"
        raise MeasuredInputError(f"{head} {what}; {allowed}")
    if not math.isfinite(x):
        raise MeasuredInputError(f"{head} {cell!r} is not finite (NaN or infinite); {allowed}")
    if x <= 0:
        raise MeasuredInputError(f"{head} {x:g} is not > 0; {allowed}")
    return x


def _sweep_value(name: str, where: str, cell) -> str:
    t = cell.strip() if isinstance(cell, str) else cell
    if t not in SWEEPS:
        raise MeasuredInputError(
            f"measured plot {name}: column {SWEEP_COLUMN!r}, {where}: {t!r} is not a sweep "
            f"direction; allowed: {', '.join(repr(s) for s in SWEEPS)} (or no {SWEEP_COLUMN} "
            f"column for a single curve)"
        )
    return t


def _check_levels(name: str, out: pd.DataFrame, lines) -> None:
    groups = out.groupby(SWEEP_COLUMN, sort=False) if SWEEP_COLUMN in out else [(None, out)]
    for sw, g in groups:
        what = f"sweep {sw!r}" if sw is not None else "the plot"
        if len(g) < fx.MIN_LEVELS:
            raise MeasuredInputError(
                f"measured plot {name}: {what} has {len(g)} force level"
                f"{'s' if len(g) != 1 else ''}; at least {fx.MIN_LEVELS} are needed "
                f"(one row per force level)"
            )
        dup = g["p_amp"].duplicated(keep=False)
        if dup.any():
            rows = list(g.index[dup])[:2]
            rows_s = " and ".join(_where(r, lines) for r in rows)
            raise MeasuredInputError(
                f"measured plot {name}: column 'p_amp': {rows_s} of {what} have the same force "
                f"{g.loc[rows[0], 'p_amp']:g} N; allowed: one row per force level "
                f"(distinct p_amp per sweep)"
            )


def _validate(name: str, columns, cells, lines=None) -> pd.DataFrame:
    """The validated frame of a table given as column names and row cells."""
    cols = _check_columns(name, columns)
    if not len(cells):
        raise MeasuredInputError(
            f"measured plot {name}: no data rows after the header; expected one row per "
            f"force level (at least {fx.MIN_LEVELS})"
        )
    pos = {c: i for i, c in enumerate(cols)}
    data = {
        c: [_number(name, c, _where(r, lines), row[pos[c]]) for r, row in enumerate(cells)] for c in COLUMNS
    }
    out = pd.DataFrame({c: np.asarray(v, np.float64) for c, v in data.items()})
    if SWEEP_COLUMN in pos:
        out[SWEEP_COLUMN] = [
            _sweep_value(name, _where(r, lines), row[pos[SWEEP_COLUMN]]) for r, row in enumerate(cells)
        ]
    _check_levels(name, out, lines)
    return out


def read_measured(path_or_buffer) -> pd.DataFrame:
    """Read and validate a measured linearity plot CSV (docs/measured.md).

    Parameters
    ----------
    path_or_buffer : str, os.PathLike or file-like
        The CSV: header ``p_amp,u_amp,f_res`` [N, m, Hz] and optionally
        ``sweep`` (``up``/``down``), one row per force level, at least 3
        levels per sweep, distinct ``p_amp`` per sweep; UTF-8, blank lines
        ignored.

    Returns
    -------
    pandas.DataFrame
        Columns ``p_amp`` [N], ``u_amp`` [m], ``f_res`` [Hz] (float64) and
        ``sweep`` (str) if the file has it, rows in file order.

    Raises
    ------
    MeasuredInputError
        One line naming the file, the column, the data row (and CSV line)
        and the allowed values.
    """
    name, text = _read_text(path_or_buffer)
    if not text.strip():
        raise MeasuredInputError(
            f"measured plot {name}: the file holds no header line (only blank space); expected "
            f"'p_amp,u_amp,f_res[,sweep]' and one row per force level"
        )
    header, rows, lines = _parse_csv(name, text)
    return _validate(name, header, rows, lines)


def validate_measured(df: pd.DataFrame, name: str = "<DataFrame>") -> pd.DataFrame:
    """The checks of ``read_measured`` on a DataFrame (rows = data rows, 1-based in messages)."""
    if not isinstance(df, pd.DataFrame):
        raise MeasuredInputError(
            f"measured plot {name}: expected a pandas DataFrame or a CSV path, got {type(df).__name__}"
        )
    cells = df.astype(object).to_numpy().tolist()
    return _validate(name, list(df.columns), cells)
