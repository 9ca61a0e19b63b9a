"""Reading and validating a measured linearity plot (CSV or DataFrame, docs/measured.md).

One row per force level with the columns ``COLUMNS`` (``p_amp`` [N],
``u_amp`` [m], ``f_res`` [Hz], finite and > 0) and optionally
``SWEEP_COLUMN`` (``up`` or ``down``); at least ``features.MIN_LEVELS``
levels per sweep, distinct ``p_amp`` per sweep.

Optional measurements beyond the plot (``learn.techniques``), one group of
columns each (``GROUP_COLUMNS``; a group needs all its columns):

* ``offset``: ``u_mean`` [m], the mean offset of the response (finite, any sign);
* ``harmonics``: ``h2``, ``h3`` [-] (|U2|/|U1|, |U3|/|U1|, finite and >= 0) and
  ``h2_phase``, ``h3_phase`` [rad] (arg U2 - 2 arg U1, arg U3 - 3 arg U1, finite);
* ``force_state``: ``fs_u`` [m], ``fs_v`` [m/s], ``fs_r`` [N], the force-state
  snapshot of the level's resonant cycle (displacement, velocity, restoring
  force p - m a at P equally spaced excitation phases) written in one cell as
  space-separated numbers; needed on the rows of the lowest and the largest
  force of each sweep, may be empty on the others; the three lists of a row
  have the same length P >= ``FS_MIN_POINTS``.

Every row has a value in each of ``u_mean``, ``h2``, ``h3``, ``h2_phase``,
``h3_phase`` the file has. Every problem is one ``MeasuredInputError`` line
naming the file, the column, the data row (and CSV line) and the allowed
values.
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
from . import force_state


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
#: optional measurement columns with one number per row: name -> (unit, meaning, allowed values)
MEASUREMENT_COLUMNS = {
    "u_mean": ("m", "mean offset of the response", "a finite number"),
    "h2": ("-", "2nd harmonic |U2|/|U1|", "a finite number >= 0"),
    "h3": ("-", "3rd harmonic |U3|/|U1|", "a finite number >= 0"),
    "h2_phase": ("rad", "phase arg U2 - 2 arg U1", "a finite number"),
    "h3_phase": ("rad", "phase arg U3 - 3 arg U1", "a finite number"),
}
#: optional force-state snapshot columns (lists of P numbers per row): name -> (unit, meaning)
FS_COLUMNS = dict(
    zip(fx.FS_COLUMNS, (("m", "displacement"), ("m/s", "velocity"), ("N", "restoring force p - m a")))
)
#: fewest points of a force-state snapshot
FS_MIN_POINTS = 8
#: the measurement groups (``techniques.MEASUREMENTS``) and the columns each needs (all of them)
GROUP_COLUMNS = {
    "offset": ("u_mean",),
    "harmonics": ("h2", "h3", "h2_phase", "h3_phase"),
    "force_state": tuple(FS_COLUMNS),
}
#: every optional measurement column
OPTIONAL_COLUMNS = tuple(c for cols in GROUP_COLUMNS.values() for c in cols)
_NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_NONFINITE = {"nan", "inf", "infinity"}


def _unit(col: str) -> str:
    return (COLUMNS.get(col) or MEASUREMENT_COLUMNS.get(col) or FS_COLUMNS[col])[0]


def _allowed_columns() -> str:
    req = ", ".join(f"{c} [{u}]" for c, (u, _) in COLUMNS.items())
    opt = "; ".join(", ".join(f"{c} [{_unit(c)}]" for c in cols) for cols in GROUP_COLUMNS.values())
    return (
        f"{req}, {SWEEP_COLUMN} (optional: {'|'.join(SWEEPS)}); optional measurements (each group "
        f"complete): {opt} (space-separated lists)"
    )


def measurement_groups(columns) -> tuple[str, ...]:
    """The measurement groups (``GROUP_COLUMNS``, in that order) whose columns are all in ``columns``."""
    cols = set(columns)
    return tuple(g for g, need in GROUP_COLUMNS.items() if set(need) <= cols)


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
    allowed = list(COLUMNS) + [SWEEP_COLUMN] + list(OPTIONAL_COLUMNS)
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
    for g, need in GROUP_COLUMNS.items():
        have = [c for c in need if c in cols]
        lack = [c for c in need if c not in cols]
        if have and lack:
            raise MeasuredInputError(
                f"measured plot {name}: column {have[0]!r} without {', '.join(map(repr, lack))}: "
                f"the {g.replace('_', '-')} measurement needs all of the columns {', '.join(need)}; "
                f"allowed columns: {_allowed_columns()}"
            )
    return cols


def _where(row: int, lines) -> str:
    return f"data row {row + 1}" + (f" (line {lines[row]})" if lines is not None else "")


def _finite(head: str, allowed: str, cell, what: str = "") -> float:
    """The finite number of one cell (text or a number), else a ``MeasuredInputError``
    ``"{head} {what}<problem>; {allowed}"`` (``what``: e.g. the item of a list)."""
    if isinstance(cell, str):
        t = cell.strip()
        if not t:
            raise MeasuredInputError(f"{head} {what}empty value; {allowed}")
        if not _NUMBER.fullmatch(t):
            kind = (
                "is not finite (NaN or infinite)"
                if t.lower().lstrip("+-") in _NONFINITE
                else "is not a number"
            )
            raise MeasuredInputError(f"{head} {what}{t!r} {kind}; {allowed}")
        x = float(t)
    elif isinstance(cell, numbers.Real) and not isinstance(cell, (bool, np.bool_)):
        x = float(cell)
    else:
        bad = "empty value" if cell is None or cell is pd.NA else f"{cell!r} is not a number"
        raise MeasuredInputError(f"{head} {what}{bad}; {allowed}")
    if not math.isfinite(x):
        raise MeasuredInputError(f"{head} {what}{cell!r} is not finite (NaN or infinite); {allowed}")
    return x


def _number(name: str, col: str, where: str, cell) -> float:
    """A cell of a required column: a finite number > 0."""
    head = f"measured plot {name}: column {col!r}, {where}:"
    allowed = f"allowed: a finite number > 0 [{COLUMNS[col][0]}]"
    x = _finite(head, allowed, cell)
    if x <= 0:
        raise MeasuredInputError(f"{head} {x:g} is not > 0; {allowed}")
    return x


def _measurement(name: str, col: str, where: str, cell) -> float:
    """A cell of a ``MEASUREMENT_COLUMNS`` column: finite (``h2``, ``h3``: and >= 0)."""
    unit, meaning, rule = MEASUREMENT_COLUMNS[col]
    head = f"measured plot {name}: column {col!r}, {where}:"
    allowed = f"allowed: {rule} [{unit}] ({meaning}) on every row"
    x = _finite(head, allowed, cell)
    if rule.endswith(">= 0") and x < 0:
        raise MeasuredInputError(f"{head} {x:g} is not >= 0; {allowed}")
    return x


def _fs_allowed(col: str) -> str:
    unit, meaning = FS_COLUMNS[col]
    return (
        f"allowed: {FS_MIN_POINTS} or more finite numbers separated by spaces [{unit}] ({meaning} "
        f"at equally spaced phases of the resonant cycle), as many as in "
        f"{' and '.join(c for c in FS_COLUMNS if c != col)} of the row; needed at the lowest and "
        f"the largest force of each sweep, may be empty on the other rows"
    )


def _is_empty(cell) -> bool:
    if cell is None or cell is pd.NA:
        return True
    if isinstance(cell, str):
        return not cell.strip()
    return isinstance(cell, float) and math.isnan(cell)  # a missing cell of a DataFrame


def _snapshot(name: str, col: str, where: str, cell) -> np.ndarray | None:
    """A cell of an ``FS_COLUMNS`` column: its numbers (float64, >= ``FS_MIN_POINTS``), None if empty.

    Text: numbers separated by white space; a DataFrame cell may also hold a
    list, tuple or 1-d array of numbers.
    """
    if _is_empty(cell):
        return None
    head = f"measured plot {name}: column {col!r}, {where}:"
    allowed = _fs_allowed(col)
    if isinstance(cell, str):
        items = cell.split()
    elif isinstance(cell, (list, tuple, np.ndarray)) and np.ndim(cell) == 1:
        items = list(cell)
    else:
        raise MeasuredInputError(f"{head} {cell!r} is not a list of numbers; {allowed}")
    vals = np.array([_finite(head, allowed, x, f"value {i + 1} ") for i, x in enumerate(items)], np.float64)
    if len(vals) < FS_MIN_POINTS:
        raise MeasuredInputError(
            f"{head} {len(vals)} value{'s' if len(vals) != 1 else ''}, fewer than {FS_MIN_POINTS}; {allowed}"
        )
    return vals


def _check_cycle(name: str, where: str, cyc: dict) -> None:
    """A complete snapshot (``FS_COLUMNS`` -> arrays) of one row: same length, a force-state map."""
    (cu, u), (cv, v), (cr, r) = cyc.items()

    def head(c):
        return f"measured plot {name}: column {c!r}, {where}:"

    for c, a in ((cv, v), (cr, r)):
        if len(a) != len(u):
            raise MeasuredInputError(f"{head(c)} {len(a)} values, {cu} has {len(u)}; {_fs_allowed(c)}")
    if not u.max() > u.min():
        raise MeasuredInputError(
            f"{head(cu)} the displacement does not vary over the cycle; {_fs_allowed(cu)}"
        )
    if (v > 0).sum() < 2 or (v < 0).sum() < 2:
        raise MeasuredInputError(
            f"{head(cv)} the velocity is not positive at 2 points and negative at 2 points "
            f"of the cycle (both halves of a cycle are needed); {_fs_allowed(cv)}"
        )
    s, d, R = force_state.sections(u[None], v[None], r[None])
    if not (np.isfinite(s).all() and np.isfinite(d).all() and np.isfinite(R).all()):
        raise MeasuredInputError(
            f"{head(cr)} the snapshot gives no force-state map (the restoring force does "
            f"not change with the displacement, or a half of the cycle has too few points); "
            f"{_fs_allowed(cr)}"
        )


def _sweep_value(name: str, where: str, cell) -> str:
    t = cell.strip() if isinstance(cell, str) else cell
    if t not in SWEEPS:
        raise MeasuredInputError(
            f"measured plot {name}: column {SWEEP_COLUMN!r}, {where}: {t!r} is not a sweep "
            f"direction; allowed: {', '.join(repr(s) for s in SWEEPS)} (or no {SWEEP_COLUMN} "
            f"column for a single curve)"
        )
    return t


def _sweeps(out: pd.DataFrame):
    """(sweep or None, its rows) of a validated frame; words for messages: ``_what``."""
    return out.groupby(SWEEP_COLUMN, sort=False) if SWEEP_COLUMN in out else [(None, out)]


def _what(sw) -> str:
    return f"sweep {sw!r}" if sw is not None else "the plot"


def _check_levels(name: str, out: pd.DataFrame, lines) -> None:
    for sw, g in _sweeps(out):
        what = _what(sw)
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


def _check_snapshots_at_ends(name: str, out: pd.DataFrame, lines) -> None:
    """Each sweep's lowest- and largest-force rows hold a force-state snapshot."""
    for sw, g in _sweeps(out):
        for at, row in (("lowest", g["p_amp"].idxmin()), ("largest", g["p_amp"].idxmax())):
            for c in FS_COLUMNS:
                if out.at[row, c] is None:
                    raise MeasuredInputError(
                        f"measured plot {name}: column {c!r}, {_where(row, lines)}: empty value at "
                        f"the {at} force of {_what(sw)} ({out.at[row, 'p_amp']:g} N); {_fs_allowed(c)}"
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
    for c in MEASUREMENT_COLUMNS:
        if c in pos:
            out[c] = np.array(
                [_measurement(name, c, _where(r, lines), row[pos[c]]) for r, row in enumerate(cells)],
                np.float64,
            )
    if "u_mean" in out:
        with np.errstate(over="ignore"):
            bad = np.flatnonzero(~np.isfinite(out["u_mean"].to_numpy() / out["u_amp"].to_numpy()))
        if len(bad):
            r = int(bad[0])
            raise MeasuredInputError(
                f"measured plot {name}: column 'u_mean', {_where(r, lines)}: the offset ratio u_mean / "
                f"u_amp = {out.at[r, 'u_mean']:g} / {out.at[r, 'u_amp']:g} overflows; allowed: "
                f"{MEASUREMENT_COLUMNS['u_mean'][2]} [m] with a finite ratio to u_amp"
            )
    if "force_state" in measurement_groups(cols):
        snaps = {c: [] for c in FS_COLUMNS}
        for r, row in enumerate(cells):
            where = _where(r, lines)
            cyc = {c: _snapshot(name, c, where, row[pos[c]]) for c in FS_COLUMNS}
            given = [c for c, a in cyc.items() if a is not None]
            if given and len(given) < len(cyc):
                c = next(c for c, a in cyc.items() if a is None)
                raise MeasuredInputError(
                    f"measured plot {name}: column {c!r}, {where}: empty value while {given[0]} holds "
                    f"a snapshot; {_fs_allowed(c)}"
                )
            if given:
                _check_cycle(name, where, cyc)
            for c, a in cyc.items():
                snaps[c].append(a)
        for c, v in snaps.items():
            col = np.empty(len(v), object)
            col[:] = v
            out[c] = col
    _check_levels(name, out, lines)
    if "force_state" in measurement_groups(cols):
        _check_snapshots_at_ends(name, out, lines)
    return out


def read_measured(path_or_buffer) -> pd.DataFrame:
    """Read and validate a measured linearity plot CSV (docs/measured.md).

    Parameters
    ----------
    path_or_buffer : str, os.PathLike or file-like
        The CSV: header ``p_amp,u_amp,f_res`` [N, m, Hz] and optionally
        ``sweep`` (``up``/``down``) and the measurement columns
        ``OPTIONAL_COLUMNS`` (module docstring), one row per force level, at
        least 3 levels per sweep, distinct ``p_amp`` per sweep; UTF-8, blank
        lines ignored.

    Returns
    -------
    pandas.DataFrame
        Columns ``p_amp`` [N], ``u_amp`` [m], ``f_res`` [Hz] (float64),
        ``sweep`` (str) if the file has it, the ``MEASUREMENT_COLUMNS`` it
        has (float64: ``u_mean`` [m], ``h2``, ``h3`` [-], ``h2_phase``,
        ``h3_phase`` [rad]) and, with the force-state columns, ``fs_u`` [m],
        ``fs_v`` [m/s], ``fs_r`` [N] (object: a float64 array (P,) per row,
        None where the row has no snapshot); rows in file order.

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
