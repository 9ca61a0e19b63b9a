"""Classify a measured linearity plot with a classifier trained by the study.

A measured linearity plot is a CSV file (docs/measured.md) with one row per
force level and the columns

* ``p_amp`` [N]: force amplitude,
* ``u_amp`` [m]: vibration amplitude at resonance,
* ``f_res`` [Hz]: resonance frequency,
* ``sweep`` (optional): ``up`` or ``down`` (swept-sine test). Without it, or
  with one direction only, the plot is a single curve (e.g. a
  phase-resonance / force-appropriation test),

and optionally the measurements beyond the plot (``learn.techniques``):
``u_mean`` [m] (offset), ``h2``, ``h3`` [-], ``h2_phase``, ``h3_phase`` [rad]
(harmonics), ``fs_u`` [m], ``fs_v`` [m/s], ``fs_r`` [N] (force-state
snapshots; ``measured_csv``).

``measured_csv.read_measured`` validates it (``MeasuredInputError`` naming
the file, column, row and the allowed values); ``measured_features`` computes the
study's features of every curve (``features.features_from_arrays`` and, for
the measurements, ``features.measurements_from_arrays``, as ``build_features``;
noise free: the measurement has its own noise); ``choose_technique`` picks
the technique from the measurement columns present and ``technique_model_dir``
finds its classifier; ``classify_measured`` applies the saved classifier
(``classify.load_model``) and returns the ranking of model ids, the
stiffness and damping family verdicts and warnings where the plot lies
outside what the classifier was trained on.
"""

from __future__ import annotations

import json
import math
import numbers
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from ..io import METHODS as SIM_METHODS
from ..jumps import JUMP_U_TOL, up_down_jump
from ..physics.models import families
from . import classify as C
from . import features as fx
from . import techniques
from .measured_csv import (
    FS_COLUMNS,
    GROUP_COLUMNS,
    SWEEP_COLUMN,
    SWEEPS,
    MeasuredInputError,
    measurement_groups,
    read_measured,
    validate_measured,
)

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
    """Jump flags (up, down) of the paired up/down levels: ``jumps.up_down_jump``
    with the default amplitude tolerance ``JUMP_U_TOL`` and without the
    frequency criterion (it needs the damping ratio, unknown for a measured plot)."""
    iu = np.flatnonzero(pair >= 0)
    jump = up_down_jump(up["u_amp"].to_numpy()[iu], down["u_amp"].to_numpy()[pair[iu]], JUMP_U_TOL)
    ju = np.zeros(len(up), bool)
    jd = np.zeros(len(down), bool)
    ju[iu] = jump
    jd[pair[iu]] = jump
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
        partner level, 0 without), ``p_span`` [decades], the
        ``features.FEATURES`` and the features of each measurement group
        the plot has (``techniques.GROUP_FEATURES``; ``measurement_features``).
        Noise free: no noise is added.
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
    groups = measurement_groups(df.columns)
    if groups:
        meas = measurement_features(cur, groups)
        for g in groups:
            for k in techniques.GROUP_FEATURES[g]:
                bad = np.flatnonzero(np.isinf(meas[k]))
                if len(bad):
                    raise MeasuredInputError(
                        f"the {_curve_name(names[bad[0]])} gives an infinite {k} from the columns "
                        f"{', '.join(GROUP_COLUMNS[g])}: their values are out of range (overflow)"
                    )
                out[k] = meas[k]
    return out


def _snapshot_features(g: pd.DataFrame, at: str) -> dict[str, float]:
    """The force-state features ``feat_fs_<at>_*`` of one curve (rows sorted by force):
    the snapshot of its lowest (``at`` = 'lo') or largest ('hi') force level."""
    row = 0 if at == "lo" else len(g) - 1
    cyc = np.stack([np.asarray(g[c].iloc[row], np.float64) for c in FS_COLUMNS])  # (3, P)
    # the same cycle in every slot (n = 1, len(FS_LEVELS), 3, P): the snapshots of a
    # curve's two levels may have different P
    arr = np.broadcast_to(cyc, (1, len(techniques.FS_LEVELS), *cyc.shape))
    vals = techniques.force_state_features(arr)
    return {k: float(v[0]) for k, v in vals.items() if k.startswith(f"feat_fs_{at}_")}


def measurement_features(curves: Mapping[str, pd.DataFrame], groups) -> dict[str, np.ndarray]:
    """Features of the measurements beyond the plot, as ``features.build_features`` (noise free).

    Parameters
    ----------
    curves : mapping curve name -> DataFrame
        Each curve's validated rows sorted by force (``_curves``), with the
        columns of the measurement ``groups`` (``measured_csv.GROUP_COLUMNS``).
    groups : iterable of str
        Measurement groups (``techniques.MEASUREMENTS``) to compute.

    Returns
    -------
    dict
        Feature name -> array (n_curves,) for the ``techniques.GROUP_FEATURES``
        of ``groups``: the offset ratio o = u_mean / u_amp and the complex
        harmonic ratios h = |U_k/U_1| exp(i phase_k) against y = u / u_max
        over the curve's levels (``features.measurements_from_arrays``), the
        force-state features of the snapshots at the curve's lowest and
        largest force (``techniques.force_state_features``).
    """
    groups = tuple(groups)
    cur = list(curves.values())
    n, L = len(cur), max(len(g) for g in cur)

    def rows(fn, fill, dtype=np.float64):
        return np.vstack([_pad(np.asarray(fn(g), dtype), L, fill) for g in cur])

    P, U, F = (rows(lambda g, c=c: g[c], np.nan) for c in ("p_amp", "u_amp", "f_res"))
    nan = np.full((n, L), np.nan)
    O = rows(lambda g: g["u_mean"] / g["u_amp"], np.nan) if "offset" in groups else nan
    H2, H3 = (
        (
            rows(lambda g, k=k: g[k] * np.exp(1j * g[f"{k}_phase"]), np.nan, complex)
            if "harmonics" in groups
            else nan.astype(complex)
        )
        for k in ("h2", "h3")
    )
    fs = {k: np.full(n, np.nan) for k in techniques.FORCE_STATE_FEATURES}
    if "force_state" in groups:
        for i, g in enumerate(cur):
            for at in techniques.FS_LEVELS:
                for k, v in _snapshot_features(g, at).items():
                    fs[k][i] = v
    vals = fx.measurements_from_arrays(P, U, F, O, H2, H3, fs)
    return {k: vals[k] for g in groups for k in techniques.GROUP_FEATURES[g]}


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


#: the measurement groups in words (messages)
GROUP_WORDS = {g: f"{g.replace('_', '-')} columns ({', '.join(c)})" for g, c in GROUP_COLUMNS.items()}


def technique_model_dir(model_dir, technique: str) -> Path:
    """Directory of the classifier of ``technique`` that belongs to the plot classifier ``model_dir``.

    ``plot``: ``model_dir`` itself (the study's ``results/model``); any other
    technique: ``<model_dir>/../techniques/<technique>/model``, where the study
    saves it beside the plot classifier (``results/techniques/<technique>/model``,
    ``study.jobs.technique_dir``).
    """
    d = Path(model_dir)
    return d if technique == "plot" else d.parent / "techniques" / technique / "model"


def found_classifiers(model_dir) -> dict[str, Path]:
    """Technique -> directory of the classifiers that exist for ``model_dir`` (with a model.json)."""
    out = {}
    for t in techniques.TECHNIQUES:
        d = technique_model_dir(model_dir, t)
        if (d / "model.json").is_file():
            out[t] = d
    return out


def technique_measurements(technique: str, method: str) -> list[str]:
    """What the classifier of ``technique`` for ``method`` sees: 'plot' and its measurement groups."""
    return ["plot", *(techniques.groups(technique, method) or ())]


def _recorded(method: str) -> tuple[str, ...]:
    """The measurement groups ``method`` records (``techniques.AVAILABLE``)."""
    return tuple(g for g in techniques.MEASUREMENTS if techniques.groups(g, method) is not None)


def _method_has(method: str) -> str:
    """What ``method`` records (the plot and its measurement groups), in words."""
    have = ["plot", *_recorded(method)]
    return ", ".join(have) + (" only" if len(have) <= len(techniques.MEASUREMENTS) else "")


def _technique_columns(technique: str) -> list[str]:
    """The CSV columns of the measurements of ``technique`` (``all``: every group)."""
    gs = () if technique == "plot" else techniques.MEASUREMENTS if technique == "all" else (technique,)
    return [c for g in gs for c in GROUP_COLUMNS[g]]


def choose_technique(groups, method: str, how: str = "") -> str:
    """The technique of a plot with the measurement groups ``groups`` for ``method``.

    No group: ``plot``; one group: that group; several: ``all`` if the method's
    ``all`` classifier sees exactly those groups. ``how``: why the method was
    chosen (messages). Raises ``MeasuredInputError`` naming the methods and
    what they record where the method does not record a group of the plot,
    or no technique sees exactly ``groups``.
    """
    groups = tuple(g for g in techniques.MEASUREMENTS if g in set(groups))
    lacking = [g for g in groups if g not in _recorded(method)]
    if lacking:
        cols = [c for g in lacking for c in GROUP_COLUMNS[g]]
        others = [m for m in SIM_METHODS if set(groups) <= set(_recorded(m))]
        raise MeasuredInputError(
            f"the measured plot has {' and '.join(GROUP_WORDS[g] for g in lacking)}, which the "
            f"{method!r} classifier{how} does not use: {method} has {_method_has(method)}; "
            + (f"choose --method {' or '.join(others)}, or " if others else "")
            + f"leave out the column{'s' if len(cols) > 1 else ''} {', '.join(cols)}"
        )
    if len(groups) <= 1:
        return groups[0] if groups else "plot"
    full = techniques.groups("all", method)
    if full is not None and groups == tuple(full):
        return "all"
    rec = _recorded(method)
    extra = [c for g in (full or ()) if g not in groups for c in GROUP_COLUMNS[g]]
    raise MeasuredInputError(
        f"the measured plot has {' and '.join(GROUP_WORDS[g] for g in groups)}; the {method!r} "
        f"classifiers see one measurement each ({', '.join(rec)})"
        + (
            f" or all of them (all: {' + '.join(full)}): add the columns {', '.join(extra)} or"
            if full
            else ":"
        )
        + " leave out the columns of all but one measurement"
    )


def load_technique_classifier(model_dir, technique: str) -> tuple[C.ClassifierBundle, Path]:
    """The classifier of ``technique`` for the plot classifier ``model_dir`` and its directory
    (``technique_model_dir``); ``MeasuredInputError`` naming the classifiers found if it is
    missing, or if the directory holds another technique's classifier."""
    d = technique_model_dir(model_dir, technique)
    if technique != "plot" and not (d / "model.json").is_file():
        found = found_classifiers(model_dir)
        have = ", ".join(f"{t} ({p})" for t, p in found.items()) or "none"
        cols = _technique_columns(technique)
        raise MeasuredInputError(
            f"no classifier for technique {technique!r}: {d} "
            f"{'has no model.json' if d.is_dir() else 'does not exist'} (technique classifiers are "
            f"taken from DIR/../techniques/<technique>/model beside the plot classifier DIR = "
            f"{model_dir}); classifiers found: {have}; train it with the study "
            f"(snakemake -j2 results/techniques/{technique}/model) or leave out the columns "
            f"{', '.join(cols)}"
        )
    bundle = load_classifier(d)
    if bundle.technique != technique:
        raise MeasuredInputError(
            f"classifier in {d} is the {bundle.technique!r} technique's, the measured plot needs the "
            f"{technique!r} one; pass --model-dir the plot classifier (the study's results/model): the "
            f"technique classifiers are found beside it"
        )
    return bundle, d


def family_probabilities(proba: Mapping[str, float]) -> tuple[dict, dict]:
    """(stiffness, damping) family -> summed label probability, most probable first."""
    fams = ({}, {})
    for label, p in proba.items():
        for k, fam in enumerate(families(label)):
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
    miss = [f for f in mm.features if f in feats and not np.isfinite(feats[f].to_numpy(float)).all()]
    if miss:
        out.append(
            f"The plot gives no value of {', '.join(miss)}: the classifier fills "
            f"{'them' if len(miss) > 1 else 'it'} in (its imputation or missing-value handling)."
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
        words = FEATURE_WORDS.get(f) or techniques.FEATURE_WORDS.get(f, f)
        out.append(
            f"The {words} ({vals}) is outside the training "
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
        The plot classifier, a directory written by ``classify.save_model``
        (the study's ``results/model``). A plot with measurement columns is
        classified by the technique's classifier beside it
        (``technique_model_dir``: ``results/techniques/<technique>/model``).
    top : int
        Number of model ids in the ranking (>= 1; all if fewer).
    method : {'auto', 'hb', 'hb_paper', 'time'}
        Classifier: ``time`` (swept sine), ``hb`` or ``hb_paper`` (phase resonance);
        ``auto`` = ``time`` if the plot has up and down sweeps or a measurement
        only a swept sine records (harmonics, force state), else ``hb``. With
        both sweeps each sweep curve is classified and the two probability
        vectors are averaged. The technique follows from the
        measurement columns (``choose_technique``): none -> ``plot``, one
        group -> that one, several -> ``all``.

    Returns
    -------
    dict
        JSON-serialisable: ``ranking`` (list of ``{"model", "probability"}``,
        most probable first), ``stiffness`` and ``damping`` (``verdict``:
        most probable family, ``probabilities``: family -> summed label
        probability), ``method``, ``n_levels`` (levels of the shortest
        curve), ``warnings`` (sentences), ``technique`` (``techniques.TECHNIQUES``),
        ``measurements`` (what its classifier sees: 'plot' and the measurement
        groups), ``model_dir`` (the directory of the classifier used),
        ``classifier`` (chosen candidate).

    Raises
    ------
    MeasuredInputError
        Bad plot, option or classifier directory, the method does not
        record the plot's measurements, the technique's classifier is
        missing, or the classifier lacks the method.
    """
    top = _check_options(top, method)
    df = _as_measured(data)
    sweeps = set(df[SWEEP_COLUMN]) if SWEEP_COLUMN in df else set()
    both = sweeps == set(SWEEPS)
    groups = measurement_groups(df.columns)
    # measurements only a swept sine records (harmonics, force state) mean a swept sine
    sweep_only = [g for g in groups if "hb" not in techniques.AVAILABLE[g]]
    m = ("time" if both or sweep_only else "hb") if method == "auto" else method
    why = (
        "the plot has up and down sweeps"
        if both
        else f"the plot has {', '.join(sweep_only)}, which only a swept sine records"
        if sweep_only
        else "the plot is a single curve"
    )
    how = f" (--method auto: {why})" if method == "auto" else ""
    technique = choose_technique(groups, m, how)
    bundle, d = load_technique_classifier(model_dir, technique)
    if m not in bundle.methods:
        have = ", ".join(sorted(bundle.methods)) or "none"
        raise MeasuredInputError(
            f"classifier in {d} has no {m!r} method (it has: {have}); "
            f"choose --method {' or '.join(sorted(bundle.methods))} or retrain it with "
            f"methods [{m}]"
        )
    mm = bundle.methods[m]
    feats = measured_features(df, with_partner=(m == "time"))
    missing = [c for c in mm.features if c not in feats]
    if missing:
        raise MeasuredInputError(
            f"classifier in {d} needs the features {', '.join(missing)}, which the measured plot "
            f"does not give (technique {technique!r})"
        )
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
        "technique": technique,
        "measurements": technique_measurements(technique, m),
        "model_dir": str(d),
        "classifier": str(mm.chosen),
    }


def format_result(res: Mapping) -> str:
    """The readable report of ``classify_measured``'s result (the CLI's output)."""
    technique = res.get("technique", "plot")
    meas = " + ".join(res.get("measurements", ["plot"])) + (" only" if technique == "plot" else "")
    lines = [
        f"technique: {technique} ({meas}), classifier {res['model_dir']}",
        f"method: {res['method']} ({res['classifier']}); {res['n_levels']} force levels",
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
