"""Classify a measured linearity plot with a classifier trained by the study.

A measured linearity plot is a CSV file (docs/measured.md) with one row per
force level and the columns

* ``p_amp`` [N]: force amplitude,
* ``u_amp`` [m]: vibration amplitude at resonance,
* ``f_res`` [Hz]: resonance frequency,
* ``sweep`` (optional): ``up`` or ``down`` (swept-sine test). Without it, or
  with one direction only, the plot is a single curve (e.g. a
  phase-resonance / force-appropriation test).

``read_measured`` validates it (``MeasuredInputError`` naming the file,
column, row and the allowed values); ``measured_features`` computes the
study's features of every curve (``features.features_from_arrays``, noise
free: the measurement has its own noise); ``classify_measured`` applies the
saved classifier (``classify.load_model``) and returns the ranking of model
ids, the stiffness and damping family verdicts and warnings where the plot
lies outside what the classifier was trained on.
"""

from __future__ import annotations

import csv
import difflib
import io
import json
import math
import numbers
import os
import re
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import InputError
from ..physics.linearity import METHODS as SIM_METHODS
from ..physics.linearity import SWEEPS, flag_jumps
from ..physics.sweep import SweepSettings
from . import classify as C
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
#: ``method`` values of ``classify_measured``
METHODS = ("auto", *SIM_METHODS)
#: up and down levels pair if their forces differ by at most this (relative)
PAIR_TOL = 0.1
#: default classifier directory (the study's output)
DEFAULT_MODEL_DIR = "results/model"

#: the features in words (warnings)
FEATURE_WORDS = {
    "feat_f_range": "total relative change of the resonance frequency",
    "feat_f_net": "frequency change from the smallest to the largest amplitude",
    "feat_f_slope": "slope of the frequency against the amplitude",
    "feat_f_curv": "curvature of the frequency against the amplitude",
    "feat_f_logslope": "frequency change per decade of amplitude",
    "feat_f_monotone": "monotonicity of the frequency against the amplitude",
    "feat_f_argmin_u": "relative amplitude where the frequency is lowest",
    "feat_f_argmax_u": "relative amplitude where the frequency is highest",
    "feat_f_onset": "amplitude at which half of the frequency change is reached",
    "feat_u_logslope": "log-log slope of the amplitude against the force",
    "feat_u_logcurv": "log-log curvature of the amplitude against the force",
    "feat_u_gain": "relative gain of the smallest against the largest force level",
    "feat_u_dev_mean": "mean deviation of the amplitude plot from a straight line",
    "feat_u_dev_max": "largest deviation of the amplitude plot from a straight line",
    "feat_u_monotone": "monotonicity of the amplitude against the force",
    "feat_ud_jump": "share of force levels with an up/down jump",
    "feat_ud_df": "largest up/down difference of the resonance frequency",
    "feat_ud_du": "largest up/down difference of the amplitude",
}

_NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_NONFINITE = {"nan", "inf", "infinity"}


# --------------------------------------------------------------------------
# reading and validation
# --------------------------------------------------------------------------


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


def _as_measured(data) -> pd.DataFrame:
    if isinstance(data, pd.DataFrame):
        return validate_measured(data)
    return read_measured(data)


# --------------------------------------------------------------------------
# curves and features
# --------------------------------------------------------------------------


def _curves(df: pd.DataFrame) -> dict[str, pd.DataFrame]:
    """Curve name ('up', 'down' or 'curve') -> its rows sorted by force."""
    if SWEEP_COLUMN not in df:
        return {"curve": df.sort_values("p_amp").reset_index(drop=True)}
    return {
        sw: g.sort_values("p_amp").reset_index(drop=True) for sw, g in df.groupby(SWEEP_COLUMN, sort=False)
    }


def pair_levels(p_a, p_b, tol: float = PAIR_TOL) -> np.ndarray:
    """Level of ``p_b`` paired with each level of ``p_a`` [N] (-1: none).

    One-to-one, nearest force (in log) first, within a relative force
    difference ``tol``. Up and down sweeps of a test at the same nominal
    forces pair level by level.
    """
    la, lb = np.log(np.asarray(p_a, float)), np.log(np.asarray(p_b, float))
    d = np.abs(la[:, None] - lb[None, :])
    out = np.full(len(la), -1, np.int64)
    used = np.zeros(len(lb), bool)
    for k in np.argsort(d, axis=None, kind="stable"):
        i, j = divmod(int(k), len(lb))
        if d[i, j] > math.log1p(tol):
            break
        if out[i] < 0 and not used[j]:
            out[i], used[j] = j, True
    return out


def _jumps(up: pd.DataFrame, down: pd.DataFrame, pair: np.ndarray):
    """Jump flags of the paired up/down levels: relative amplitude difference
    > ``SweepSettings().jump_u_tol`` (``linearity.flag_jumps`` without the
    frequency criterion: it needs the damping ratio, unknown for a measured plot)."""
    iu = np.flatnonzero(pair >= 0)
    tbl = pd.concat(
        [
            pd.DataFrame(
                {
                    "sweep": "up",
                    "level": iu,
                    "u_amp": up["u_amp"].to_numpy()[iu],
                    "f_res": up["f_res"].to_numpy()[iu],
                }
            ),
            pd.DataFrame(
                {
                    "sweep": "down",
                    "level": iu,
                    "u_amp": down["u_amp"].to_numpy()[pair[iu]],
                    "f_res": down["f_res"].to_numpy()[pair[iu]],
                }
            ),
        ],
        ignore_index=True,
    )
    tbl["param_id"], tbl["_zeta"] = "measured", np.nan
    flagged = flag_jumps(tbl, SweepSettings().jump_u_tol, math.inf)
    ju = np.zeros(len(up), bool)
    jd = np.zeros(len(down), bool)
    ju[iu] = flagged.loc[flagged["sweep"] == "up", "jump"].to_numpy(bool)
    jd[pair[iu]] = flagged.loc[flagged["sweep"] == "down", "jump"].to_numpy(bool)
    return ju, jd


def _pad(a, n: int, fill):
    a = np.asarray(a)
    return np.concatenate([a, np.full(n - len(a), fill, dtype=a.dtype)])


def measured_features(data, with_partner: bool = True) -> pd.DataFrame:
    """Features of every curve of a measured plot, as the study computes them.

    Parameters
    ----------
    data : path, file-like or pandas.DataFrame
        The measured plot (validated as by ``read_measured``).
    with_partner : bool
        With both sweeps: give each sweep its partner (the up/down features
        ``feat_ud_*`` and jump flags, as for the study's swept-sine curves).
        False: every curve alone (as the study's phase-resonance curves:
        ``feat_ud_*`` = 0).

    Returns
    -------
    pandas.DataFrame
        One row per curve (``sweep`` = 'up', 'down' or 'curve'):
        ``n_levels`` (levels of the curve), ``n_paired`` (levels with a
        partner level, 0 without), ``p_span`` [decades] and the
        ``features.FEATURES``. Noise free: no noise is added.
    """
    df = _as_measured(data)
    cur = _curves(df)
    names = list(cur)
    partner = with_partner and set(names) == set(SWEEPS)
    L = max(len(g) for g in cur.values())
    P, U, F = ([_pad(g[c].to_numpy(), L, np.nan) for g in cur.values()] for c in ("p_amp", "u_amp", "f_res"))
    P, U, F = np.vstack(P), np.vstack(U), np.vstack(F)
    kw, n_paired = {}, np.zeros(len(names), np.int64)
    if partner:
        up, down = cur["up"], cur["down"]
        pair = pair_levels(up["p_amp"], down["p_amp"])
        inv = np.full(len(down), -1, np.int64)
        inv[pair[pair >= 0]] = np.flatnonzero(pair >= 0)
        ju, jd = _jumps(up, down, pair)
        jump = {"up": ju, "down": jd}
        pidx = {"up": (pair, down, jd), "down": (inv, up, ju)}
        J, PU, PF, PJ = [], [], [], []
        for k, sw in enumerate(names):
            idx, other, oj = pidx[sw]
            ok = idx >= 0
            n_paired[k] = int(ok.sum())
            J.append(_pad(jump[sw], L, False))
            PU.append(_pad(np.where(ok, other["u_amp"].to_numpy()[np.maximum(idx, 0)], np.nan), L, np.nan))
            PF.append(_pad(np.where(ok, other["f_res"].to_numpy()[np.maximum(idx, 0)], np.nan), L, np.nan))
            PJ.append(_pad(ok & oj[np.maximum(idx, 0)], L, False))
        kw = dict(
            jump=np.vstack(J), partner_u=np.vstack(PU), partner_f=np.vstack(PF), partner_jump=np.vstack(PJ)
        )
    vals, _ = fx.features_from_arrays(P, U, F, **kw)
    out = pd.DataFrame(
        {
            "sweep": names,
            "n_levels": np.array([len(g) for g in cur.values()], np.int64),
            "n_paired": n_paired,
            "p_span": fx.force_span(P, U, F),
        }
    )
    for k in fx.FEATURES:
        out[k] = vals[k]
    return out


# --------------------------------------------------------------------------
# classifier
# --------------------------------------------------------------------------


def load_classifier(model_dir=DEFAULT_MODEL_DIR) -> C.ClassifierBundle:
    """``classify.load_model`` with every unusable directory as a ``MeasuredInputError``."""
    d = Path(model_dir)
    todo = (
        "train one with the study (snakemake -j2 results/model) "
        "or pass --model-dir DIR of a trained classifier"
    )
    if not d.exists():
        raise MeasuredInputError(f"classifier directory {d} does not exist; {todo}")
    if not d.is_dir():
        raise MeasuredInputError(f"classifier directory {d} is not a directory; {todo}")
    mf = d / "model.json"
    if not mf.is_file():
        raise MeasuredInputError(f"classifier directory {d} has no model.json; {todo}")
    try:
        return C.load_model(d)
    except C.ModelCompatibilityError as exc:
        raise MeasuredInputError(str(exc)) from None
    except json.JSONDecodeError as exc:
        raise MeasuredInputError(
            f"classifier directory {d}: model.json is not valid JSON ({exc.msg}, line {exc.lineno}); {todo}"
        ) from None
    except FileNotFoundError as exc:
        raise MeasuredInputError(
            f"classifier directory {d} is incomplete: {exc.filename} is missing; {todo}"
        ) from None


def family_probabilities(proba: Mapping[str, float]) -> tuple[dict, dict]:
    """(stiffness, damping) family -> summed label probability, most probable first."""
    fams = ({}, {})
    for label, p in proba.items():
        for k, fam in enumerate(C.families(label)):
            fams[k][fam] = fams[k].get(fam, 0.0) + float(p)
    out = []
    for k, level in enumerate(("stiffness", "damping")):
        order = {f: i for i, f in enumerate(C.label_order(fams[k], level))}
        out.append(dict(sorted(fams[k].items(), key=lambda kv: (-kv[1], order[kv[0]]))))
    return out[0], out[1]


def _verdict(probs: dict) -> dict:
    return {"verdict": next(iter(probs)), "probabilities": probs}


def _curve_name(sw: str) -> str:
    return "plot" if sw == "curve" else f"{sw} sweep"


def _warnings(feats: pd.DataFrame, mm: C.MethodModel, method: str, single: bool) -> list[str]:
    """Plain-sentence warnings where the plot lies outside the training data."""
    tr = mm.training or {}
    out = []
    levels = tr.get("n_levels") or []
    n = int(feats["n_levels"].min())
    if levels and n < min(levels):
        out.append(
            f"The plot has {n} force levels, fewer than the classifier was trained on "
            f"(at least {min(levels)}; trained on {', '.join(map(str, levels))} levels): "
            f"the probabilities are less reliable."
        )
    span = tr.get("p_span")
    if span:
        bad = [(r.sweep, r.p_span) for r in feats.itertuples() if not span["min"] <= r.p_span <= span["max"]]
        if bad:
            vals = (
                ", ".join(f"{_curve_name(s)} {v:.2f}" for s, v in bad)
                if len(feats) > 1
                else f"{bad[0][1]:.2f}"
            )
            out.append(
                f"The force span log10(p_max/p_min) of the plot ({vals} decades) is "
                f"outside the training range {span['min']:.2f} to {span['max']:.2f} "
                f"decades: test over a force range like the training designs."
            )
    q = tr.get("quantiles") or C.TRAINING_QUANTILES
    for f, st in (tr.get("features") or {}).items():
        if f not in feats or st.get("q_lo") is None or st.get("q_hi") is None:
            continue
        v = feats[f].to_numpy(float)
        bad = np.flatnonzero((v < st["q_lo"]) | (v > st["q_hi"]))
        if not len(bad):
            continue
        vals = (
            (f"{f}: " + ", ".join(f"{_curve_name(feats['sweep'].iloc[i])} {v[i]:.3g}" for i in bad))
            if len(feats) > 1
            else f"{f} = {v[bad[0]]:.3g}"
        )
        out.append(
            f"The {FEATURE_WORDS.get(f, f)} ({vals}) is outside the training "
            f"range {st['q_lo']:.3g} to {st['q_hi']:.3g} (the {100 * q[0]:g} % and "
            f"{100 * q[1]:g} % quantiles): the classifier extrapolates."
        )
    if method == "time" and single:
        out.append(
            "The plot has one sweep only; the swept-sine classifier was trained on up "
            "and down sweeps, so the up/down features are 0 here."
        )
    paired = int(feats["n_paired"].min())
    if method == "time" and not single and paired < int(feats["n_levels"].max()):
        what = (
            f"only {paired} force levels of the up and down sweeps pair up"
            if paired
            else "no force level of the up sweep pairs with one of the down sweep"
        )
        out.append(
            f"{what[0].upper()}{what[1:]} (forces within {100 * PAIR_TOL:g} %): the "
            f"up/down comparison (jumps, up/down differences) uses "
            f"{'those levels only' if paired else 'no level and is 0'}."
        )
    return out


def _check_options(top, method) -> int:
    if method not in METHODS:
        raise MeasuredInputError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if isinstance(top, (bool, np.bool_)) or not isinstance(top, numbers.Integral) or top < 1:
        raise MeasuredInputError(f"top must be an integer >= 1, got {top!r}")
    return int(top)


def classify_measured(data, model_dir=DEFAULT_MODEL_DIR, top: int = 5, method: str = "auto") -> dict:
    """Classify a measured linearity plot with a classifier saved by the study.

    Parameters
    ----------
    data : path, file-like or pandas.DataFrame
        The measured plot (checked as by ``read_measured``).
    model_dir : path
        Directory written by ``classify.save_model`` (the study's
        ``results/model``).
    top : int
        Number of model ids in the ranking (>= 1; all if fewer).
    method : {'auto', 'hb', 'time'}
        Classifier: ``time`` (swept sine) or ``hb`` (phase resonance);
        ``auto`` = ``time`` if the plot has up and down sweeps, else ``hb``.
        With both sweeps each sweep curve is classified and the two
        probability vectors are averaged.

    Returns
    -------
    dict
        JSON-serialisable: ``ranking`` (list of ``{"model", "probability"}``,
        most probable first), ``stiffness`` and ``damping`` (``verdict``:
        most probable family, ``probabilities``: family -> summed label
        probability), ``method``, ``n_levels`` (levels of the shortest
        curve), ``warnings`` (sentences), ``model_dir``, ``classifier``
        (chosen candidate).

    Raises
    ------
    MeasuredInputError
        Bad plot, option or classifier directory, or the classifier lacks
        the method.
    """
    top = _check_options(top, method)
    df = _as_measured(data)
    bundle = load_classifier(model_dir)
    sweeps = set(df[SWEEP_COLUMN]) if SWEEP_COLUMN in df else set()
    both = sweeps == set(SWEEPS)
    m = ("time" if both else "hb") if method == "auto" else method
    if m not in bundle.methods:
        have = ", ".join(sorted(bundle.methods)) or "none"
        raise MeasuredInputError(
            f"classifier in {model_dir} has no {m!r} method (it has: {have}); "
            f"choose --method {' or '.join(sorted(bundle.methods))} or retrain it with "
            f"methods [{m}]"
        )
    mm = bundle.methods[m]
    feats = measured_features(df, with_partner=(m == "time"))
    proba = mm.predict_proba(feats, int(bundle.cfg.get("threads", C.DEFAULT_CFG["threads"]))).mean(axis=0)
    order = {l: i for i, l in enumerate(C.label_order(mm.labels))}
    ranked = sorted(proba.items(), key=lambda kv: (-kv[1], order[kv[0]]))
    stiff, damp = family_probabilities(proba)
    return {
        "ranking": [{"model": l, "probability": float(p)} for l, p in ranked[:top]],
        "stiffness": _verdict(stiff),
        "damping": _verdict(damp),
        "method": m,
        "n_levels": int(feats["n_levels"].min()),
        "warnings": _warnings(feats, mm, m, single=not both),
        "model_dir": str(model_dir),
        "classifier": str(mm.chosen),
    }


def format_result(res: Mapping) -> str:
    """The readable report of ``classify_measured``'s result (the CLI's output)."""
    lines = [
        f"classifier: {res['model_dir']} (method {res['method']}, {res['classifier']}); "
        f"{res['n_levels']} force levels",
        "",
        f"{'rank':>4}  {'model':<40} probability",
    ]
    for i, r in enumerate(res["ranking"], 1):
        lines.append(f"{i:>4}  {r['model']:<40} {r['probability']:.3f}")
    lines.append("")
    for level in ("stiffness", "damping"):
        v, probs = res[level], res[level]["probabilities"]
        others = [f"{k} {p:.3f}" for k, p in probs.items() if k != v["verdict"] and p >= 5e-4][:3]
        lines.append(
            f"{level + ' family:':<18} {v['verdict']} ({probs[v['verdict']]:.3f})"
            + (f"; next: {', '.join(others)}" if others else "")
        )
    lines.append("")
    if res["warnings"]:
        lines.append("warnings:")
        lines += [f"  - {w}" for w in res["warnings"]]
    else:
        lines.append("warnings: none")
    return "\n".join(lines)
