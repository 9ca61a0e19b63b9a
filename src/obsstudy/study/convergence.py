"""Convergence gate: re-run a sample of the study's swept sines with a finer step and a slower rate.

The study's linearity plots (method ``time``) come from swept sines whose
step (``points_per_cycle``) and rate (``lag``, ``lag_rel``, ``max_cycles``)
are chosen for speed (``config.sweep``). The gate measures, per model, how
far the study's own rows move when the sweep is refined, and marks a model
whose plots are not converged (``converged`` in ``results/observability.csv``).

Sample (``config.convergence``). Per model, ``points`` grid points: the most
nonlinear one (the "extreme strength") and the median one by the
*nonlinearity index* of the study's own time rows (status ``ok``)::

    index = max over (design, sweep) of [range of ln(u_amp / p_amp) + range of ln(f_res)]

(ranges over the force levels: a linear system has index ~ 0; the rule needs
no per-model choice of a "nonlinearity parameter" or of its direction). Ties
go to the lower grid point. At each sampled point: the ``top_levels`` largest
force levels of every force design, both sweeps; where each of them is a
fold (see below), also the largest level below them that is not, so that
the rate is checked wherever the plot has such a level.

Refinements, each compared with the study's rows read from the linearity
Parquet (so the base is what the study actually used):

* ``step``: ``points_per_cycle`` x ``step_factor`` (time step dt / 4);
* ``rate``: the sweep ``rate_factor`` times slower over the same band:
  ``lag`` and ``lag_rel`` / 3 (the rate is ``sigma f min(lag zeta, lag_rel) /
  slowdown``, ``physics.sweep``)
  and ``max_cycles`` x 3 (the duration cap), an explicit ``duration`` x 3:
  the duration of every level is exactly 3x (``duration_ratio``).

Each refinement is one ``simulate_batch`` call for all sampled points (they share lane groups).

Round-off check (``roundoff``, default e = +-1e-12; []: off). Every time row
with a jump that a plot uses (``jump``, status ``ok``; every grid point and
the test set, not the sample) is rerun with the study's settings and its
force times 1 + e, for each e; first the model's first grid point with such
rows is rerun at e = 0 and must give the study's rows bit for bit (else the
reruns are not the study's sweeps: the job fails). A row is *two-valued* where a
rerun moves u_amp or f_res by more than ``tol_step`` (the numerical error a
converged row may have) or changes its status: the sweep ends on one of two
coexisting responses and round-off picks which (measured: the down sweeps of
the clearance laws without stiffness inside the gap, docs/physics.md). Not
gated: it is the system's, not the integration's; the row stays in the plots
as reached, and the two-valued rows are counted per model and reported. A row
of the sample that is two-valued is recorded but not gated in either refinement
either (``two_valued`` True, ``gated`` False): where a force change of 1e-12
picks the response, a refined step or rate (far larger changes) compares
two draws of it, not two approximations of one sweep (measured: a down
sweep of the quick study's ``clearance`` ends at 41 m, or at under a third
of that, by the excitation phase at its jump).

Tolerances: ``tol_step`` (u: 0.5 %, f: 0.1 %) at every level, jumps
included; ``tol_rate`` (u: 1 %, f: 0.3 %) away from folds. A fold level is
one where the HB response at that force is multi-valued anywhere in the
swept band: it folds in its resonant region (``fold``,
``physics.sweep.SweepDesign``: a saddle-node, even when its hysteresis is
too narrow for the sweeps to disagree, or p(A) has several rising roots), or
on a skirt (``physics.sweep.multi_valued``: a clearance's grazing fold, at
an amplitude of the order of its gap). There a sweep passes a saddle-node
and may jump, where and whether by an amount that depends on the rate by
nature: the rate deviations are recorded (``gated`` False, ``converged``
empty) but not gated. Where the study's up and down sweeps disagree (its
``jump`` flag, ``physics.linearity.flag_jumps``) but the HB response is
single-valued in the band, the disagreement is no jump of the system: it
vanishes as the rate goes to zero (a lag of the sweeps), and the rate is
gated like anywhere else. A multi-valued response the HB scan misses (it
samples A_top x 10^-3 .. A_top) is gated too, and fails rather than passes.

Phase scan (``phases``, default 8; 0: off). Where a sweep passes a
saddle-node, the state it settles into after the jump can depend on the
excitation phase at which it leaves the fold: a sweep whose duration is
longer by a fraction of 1e-5 (the rate the same to that) reaches the jump at
another phase and can settle with another offset and amplitude (measured:
``saturation+coulomb_friction``, docs/physics.md). A 4x finer step then moves
the result within that phase dependence, and a single comparison measures
the experiment's sensitivity, not the step's error. So every gated step row
that fails its tolerance (both rows ``ok``) is rerun ``phases`` times, base
and refined, with the duration scaled by 1 + (k / phases) dT / T, k = 0 ..
phases - 1, where dT = 2 (f_end - f_start) / (f_res^2 - f_start^2) moves the
phase at f_res by one cycle (k = 0 is the study's own sweep); the row is
judged on the deviation of the phase means (``du_phase``, ``df_phase``), and
the base sweeps' spread is recorded (``spread_u``, ``spread_f``). One rule
for every model and row; a step error survives the averaging and fails.

``results/convergence.csv`` (one row per model, point, design, level, sweep
and refinement):

=================  ====  ==========================================================
column             unit  meaning
=================  ====  ==========================================================
model                    model id
method                   ``time`` (the swept sines; HB is not refined)
grid_point               index of the parameter set in the model's grid
param_id                 parameter-set hash (``models.param_id``)
sample                   ``extreme`` (most nonlinear grid point), ``median``, or ``jump``
                         (the round-off check: every jump row)
nl_index           -     nonlinearity index of the grid point (see above)
design                   force design name
level                    force level index within the design (0 = smallest)
force_factor       -     p_amp / p_ref
p_amp              N     force amplitude
sweep                    ``up`` or ``down``
refinement               ``step``, ``rate`` or ``roundoff``
u_amp              m     study's amplitude (base)
f_res              Hz    study's resonance frequency (base)
u_amp_refined      m     amplitude of the refined sweep
f_res_refined      Hz    resonance frequency of the refined sweep
status                   study's row status
status_refined           status of the refined row
dt_ratio           -     refined / base time step (step: 1/4, rate and roundoff: 1)
duration_ratio     -     refined / base sweep duration (step and roundoff: 1, rate: 3)
du                 -     u_amp_refined / u_amp - 1
df                 -     f_res_refined / f_res - 1
jump                     the study's jump flag of this point and level (up and down disagree)
jump_refined             the refined run's jump flag (its up and down sweeps)
fold                     the HB response at this force is multi-valued in the band (``sweep.multi_valued``)
gated                    the row counts for ``converged`` (False: rate at a fold, roundoff,
                         a row two-valued at round-off)
tol_u, tol_f       -     tolerances on abs(du), abs(df) (empty where not gated; roundoff:
                         the threshold of ``two_valued``, ``tol_step``)
phases                   sweeps of the phase scan at each of the two settings (0: none, see below)
du_phase, df_phase -     phase-averaged deviations (mean over the scan, refined / base - 1)
spread_u, spread_f -     the base sweeps' spread over the scan (max / min - 1): how much
                         the study's value depends on the excitation phase at the jump
force_perturbation -     roundoff: e, the rerun's force is p_amp x (1 + e); else 0
two_valued               roundoff: the rerun moved the row beyond tol_u or tol_f or changed
                         its status (two coexisting responses); step and rate rows: the
                         study's row is two-valued (then not gated); empty where
                         the round-off check did not check the row (no jump, not ok)
converged                gated row within tolerance and with the study's status
                         (phase-scanned rows: du_phase, df_phase within it); empty
                         where not gated; both rows ``no_motion`` or both
                         ``band_edge`` (left out of the plots): True
=================  ====  ==========================================================

``results/convergence_summary.csv`` (one row per model, :func:`summarize`):
``model``; ``n_rows``; ``step_n_gated``, ``step_n_failed``, ``rate_n_gated``,
``rate_n_failed`` (gated rows, and those not converged, per refinement: a
rate verdict over 0 gated rows is vacuous, all sampled levels are folds);
``step_du``, ``step_df`` (worst abs(du), abs(df) of the step refinement away
from folds, over the rows a plot uses: base or rerun ``ok``), ``step_du_jump``,
``step_df_jump`` (at folds: the system's jumps), ``rate_du``, ``rate_df``,
``rate_du_jump``, ``rate_df_jump`` (the same for the rate; the jump figures
are the delayed-jump dependence, not gated);
``step_n_phase``, ``phase_spread_u``, ``phase_spread_f`` (step rows judged
on a phase scan, and the largest spread of the study's value over it; NaN:
none); ``roundoff_n_rows``, ``roundoff_n_two_valued`` (jump rows checked, and those
that are two-valued under some e), ``roundoff_du``, ``roundoff_df`` (the largest
abs(du), abs(df) of the others: their reproducibility; NaN: none);
``converged_step``, ``converged_rate`` (empty: no gated row) and
``converged`` (False if a refinement failed, empty if one was not checked,
else True).
``observability.csv`` gets these per-model figures (prefix ``conv_``) and
``converged`` on its ``time`` rows (:func:`join`; empty on ``hb`` rows).
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Mapping

import numpy as np
import pandas as pd

from ..io import ROW_KEYS, SWEEPS
from ..physics.sweep import SweepSettings

log = logging.getLogger("obsstudy.study")

REFINEMENTS = ("step", "rate")

#: the refinement label of the round-off check (rows of every jump, not gated: module doc)
ROUNDOFF = "roundoff"

#: columns of results/convergence.csv, in order
ROW_COLUMNS = (
    "model",
    "method",
    "grid_point",
    "param_id",
    "sample",
    "nl_index",
    "design",
    "level",
    "force_factor",
    "p_amp",
    "sweep",
    "refinement",
    "u_amp",
    "f_res",
    "u_amp_refined",
    "f_res_refined",
    "status",
    "status_refined",
    "dt_ratio",
    "duration_ratio",
    "du",
    "df",
    "jump",
    "jump_refined",
    "fold",
    "gated",
    "tol_u",
    "tol_f",
    "phases",
    "du_phase",
    "df_phase",
    "spread_u",
    "spread_f",
    "force_perturbation",
    "two_valued",
    "converged",
)

#: statuses of rows the linearity plots leave out for a physical reason (at rest; the largest
#: response at an end of the observed band): a row and its rerun both with one of them converge
DROPPED_STATUSES = ("no_motion", "band_edge")

#: verdict columns of the summary (nullable booleans: empty = not checked)
VERDICTS = ("converged_step", "converged_rate", "converged")

#: per-model figures of the summary joined into observability.csv (with prefix ``conv_``)
FIGURES = (
    *(f"{r}_{q}{j}" for r in REFINEMENTS for j in ("", "_jump") for q in ("du", "df")),
    *(f"{ROUNDOFF}_{q}" for q in ("n_rows", "n_two_valued", "du", "df")),
)


# --------------------------------------------------------------------------
# settings and sample
# --------------------------------------------------------------------------


def refined_settings(base: SweepSettings, refinement: str, cfg: Mapping) -> SweepSettings:
    """The base sweep settings refined by ``cfg['step_factor']`` or ``cfg['rate_factor']``."""
    if refinement == "step":
        return base.with_(points_per_cycle=base.points_per_cycle * cfg["step_factor"])
    if refinement == "rate":
        k = float(cfg["rate_factor"])
        return base.with_(
            lag=base.lag / k,
            lag_rel=base.lag_rel / k,
            max_cycles=base.max_cycles * k,
            duration=None if base.duration is None else base.duration * k,
        )
    raise ValueError(f"refinement must be one of {REFINEMENTS}, got {refinement!r}")


def nonlinearity_index(rows: pd.DataFrame) -> pd.Series:
    """grid_point -> nonlinearity index of the time rows (see module doc), NaN if no ok rows."""
    ok = rows[(rows["status"] == "ok") & (rows["u_amp"] > 0) & (rows["f_res"] > 0)]
    ok = ok.assign(lr=np.log(ok["u_amp"] / ok["p_amp"]), lf=np.log(ok["f_res"]))
    g = ok.groupby(["grid_point", "design", "sweep"])
    span = (g["lr"].max() - g["lr"].min()) + (g["lf"].max() - g["lf"].min())
    idx = span.groupby(level="grid_point").max()
    return idx.reindex(sorted(rows["grid_point"].unique()))


def sample_points(rows: pd.DataFrame, n_points: int) -> dict[int, str]:
    """grid_point -> 'extreme' | 'median' | 'other': the sampled points (see module doc)."""
    idx = nonlinearity_index(rows).fillna(-np.inf)
    order = sorted(idx.index, key=lambda p: (-idx[p], p))
    if n_points <= 1 or len(order) == 1:
        return {int(order[0]): "extreme"}
    picks = {int(order[0]): "extreme"}
    rest = order[1:]
    med = rest[(len(order) - 1) // 2 - 1] if len(order) > 2 else rest[0]
    picks[int(med)] = "median"
    for p in rest:  # more points than two: the next most nonlinear
        if len(picks) >= n_points:
            break
        picks.setdefault(int(p), "other")
    return picks


def _study_time_rows(rows: pd.DataFrame) -> pd.DataFrame:
    """The study's grid time rows (the test set's points lie in the same parameter ranges)."""
    t = rows[rows["method"] == "time"]
    if "split" in t:
        t = t[t["split"].astype(str) != "test"]
    if t.empty:
        raise ValueError("no time rows: the convergence gate needs the swept-sine (time) method")
    return t


def sample_rows(rows: pd.DataFrame, cfg: Mapping, fold: Mapping | None = None) -> pd.DataFrame:
    """The study's time rows of the sample: sampled grid points, top levels of each design,
    both sweeps, with a ``fold`` column.

    fold: (param_id, design, level) -> the HB response is multi-valued there (default:
    no fold). Where none of a point's top levels of a design can be gated for the rate
    (each a fold), the largest level below them that can is added, so that the rate is
    checked wherever the plot has a level without a jump of the system.
    """
    t = _study_time_rows(rows)
    picks = sample_points(t, int(cfg["points"]))
    idx = nonlinearity_index(t)
    t = t[t["grid_point"].isin(list(picks))].copy()
    fold = fold or {}
    t["fold"] = [
        bool(fold.get((p, g, int(lv)), False)) for p, g, lv in zip(t["param_id"], t["design"], t["level"])
    ]
    top = t.groupby("design")["level"].transform("max")
    t["_top"] = t["level"] > top - int(cfg["top_levels"])
    t["_gateable"] = ~t["fold"]
    keep = t["_top"].copy()
    for _, g in t.groupby(["grid_point", "design"]):
        if g.loc[g["_top"], "_gateable"].any():
            continue
        below = g[~g["_top"] & g["_gateable"]]
        if len(below):
            keep |= (t.index.isin(g.index)) & (t["level"] == below["level"].max())
    sel = t[keep].drop(columns=["_top", "_gateable"])
    sel["sample"] = sel["grid_point"].map(picks)
    sel["nl_index"] = sel["grid_point"].map(idx)
    return sel.sort_values(["grid_point", "design", "level", "sweep"]).reset_index(drop=True)


# --------------------------------------------------------------------------
# comparison
# --------------------------------------------------------------------------


def compare(
    base: pd.DataFrame,
    refined: pd.DataFrame,
    refinement: str,
    tol: Mapping,
    roundoff: pd.DataFrame | None = None,
) -> pd.DataFrame:
    """Rows of results/convergence.csv for one refinement.

    base: the study's rows (``sample_rows``); refined: the rerun rows with
    columns param_id, design, level (the study's), sweep, u_amp, f_res,
    status, dt, duration. tol: {'u': ..., 'f': ...} relative tolerances.
    roundoff: the model's round-off rows (:func:`roundoff_check`): a row they
    check gets ``two_valued``, and is not gated where True.
    """
    keys = ROW_KEYS
    r = refined[keys + ["u_amp", "f_res", "status", "jump", "dt", "duration"]]
    m = base.merge(
        r, on=keys, how="left", suffixes=("", "_refined"), validate="one_to_one", indicator="_match"
    )
    if (m["_match"] != "both").any():
        raise ValueError("refined rows do not match the study's rows (param_id, design, level, sweep)")
    m = m.drop(columns="_match")  # a refined row may be NaN (diverged): not converged, recorded
    m["method"] = "time"
    m["refinement"] = refinement
    m["dt_ratio"] = m["dt_refined"] / m["dt"]
    m["duration_ratio"] = m["duration_refined"] / m["duration"]
    with np.errstate(invalid="ignore", divide="ignore"):
        m["du"] = m["u_amp_refined"] / m["u_amp"] - 1.0
        m["df"] = m["f_res_refined"] / m["f_res"] - 1.0
    m["jump"] = m["jump"].astype(bool)
    m["jump_refined"] = m["jump_refined"].astype("boolean")  # empty: no refined row
    m["fold"] = m["fold"].astype(bool) if "fold" in m else False  # sample_rows sets it
    m["gated"] = ~m["fold"] if refinement == "rate" else refinement != ROUNDOFF
    m["tol_u"] = np.where(m["gated"], float(tol["u"]), np.nan)
    m["tol_f"] = np.where(m["gated"], float(tol["f"]), np.nan)
    within = (m["du"].abs() <= m["tol_u"]) & (m["df"].abs() <= m["tol_f"])  # NaN -> False
    # both rows dropped from the plots for the same physical reason: nothing to converge
    dropped = (m["status"] == m["status_refined"]) & m["status"].isin(DROPPED_STATUSES)
    ok = (within & (m["status"] == m["status_refined"])) | dropped
    m["converged"] = pd.array(np.where(m["gated"], ok, False), dtype="boolean")
    m.loc[~m["gated"], "converged"] = pd.NA
    m["phases"] = 0
    for c in ("du_phase", "df_phase", "spread_u", "spread_f"):
        m[c] = np.nan
    m["force_perturbation"] = 0.0
    m["two_valued"] = pd.array([pd.NA] * len(m), dtype="boolean")
    if roundoff is not None and len(roundoff):
        two = two_valued(roundoff)
        k = pd.MultiIndex.from_frame(m[keys])
        checked = k.isin(two.index)
        m.loc[checked, "two_valued"] = two.reindex(k[checked]).to_numpy()
        off = m["two_valued"].fillna(False).to_numpy(dtype=bool)
        m.loc[off, "gated"] = False
        m.loc[off, ["tol_u", "tol_f"]] = np.nan
        m.loc[off, "converged"] = pd.NA
    return m[list(ROW_COLUMNS)]


def phase_scales(f_start: float, f_end: float, f_res: float, duration: float, phases: int) -> np.ndarray:
    """Duration scales [-] of a phase scan, float64[phases] (module doc): the k-th moves
    the excitation phase at f_res [Hz] by k / phases of a cycle on a sweep from f_start
    to f_end [Hz] over duration [s] (phase 2 pi T (f^2 - f_start^2) / (2 (f_end - f_start))).
    Empty where f_res is not strictly inside the sweep."""
    with np.errstate(divide="ignore", invalid="ignore"):
        d_t = np.float64(2.0 * (f_end - f_start)) / np.float64(f_res**2 - f_start**2)
    if not (np.isfinite(d_t) and d_t > 0 and np.isfinite(duration) and duration > 0):
        return np.empty(0)
    return 1.0 + np.arange(phases) / phases * d_t / duration


def phase_scan(
    rows: pd.DataFrame,
    base: pd.DataFrame,
    models: Mapping,
    settings: Mapping[str, SweepSettings],
    phases: int,
    tol: Mapping,
) -> pd.DataFrame:
    """The step rows (``compare``) with every failed gated row judged on a phase scan.

    base: the study's rows (``sample_rows``: f_start, f_end, duration); models:
    grid_point -> Model; settings: {'base': ..., 'refined': ...}; phases: sweeps per
    scan; tol: {'u': ..., 'f': ...}. A row is scanned where both its sweeps are ``ok``
    and it failed; it converges iff its phase means agree within tol and every sweep
    of the scan is ``ok`` (module doc).
    """
    from ..physics.simulate import time_rows

    keys = ROW_KEYS
    failed = rows["gated"] & (rows["converged"] == False)  # noqa: E712 (nullable)
    cand = failed & (rows["status"] == "ok") & (rows["status_refined"] == "ok")
    if phases < 1 or not cand.any():
        return rows
    rows = rows.copy()
    src = base.set_index(keys)
    for sweep, part in rows[cand].groupby("sweep"):
        plan = []  # (row index, grid point, duration scales)
        for i, r in part.iterrows():
            b = src.loc[tuple(r[k] for k in keys)]
            sc = phase_scales(b["f_start"], b["f_end"], r["f_res"], b["duration"], phases)
            if sc.size:
                plan.append((i, int(b["grid_point"]), sc))
        if not plan:
            continue
        mods = [models[gp] for _, gp, sc in plan for _ in sc]
        p = np.array([[rows.at[i, "p_amp"]] for i, _, sc in plan for _ in sc])
        scales = np.concatenate([sc for _, _, sc in plan])
        out = {
            which: pd.DataFrame(time_rows(mods, p, (sweep,), s, duration_scale=scales))
            for which, s in settings.items()
        }
        for j, (i, *_) in enumerate(plan):
            sl = slice(j * phases, (j + 1) * phases)
            b, f = out["base"].iloc[sl], out["refined"].iloc[sl]
            ok = bool((b["status"] == "ok").all() and (f["status"] == "ok").all())
            du = f["u_amp"].mean() / b["u_amp"].mean() - 1.0
            df = f["f_res"].mean() / b["f_res"].mean() - 1.0
            rows.loc[i, "phases"] = phases
            rows.loc[i, "du_phase"], rows.loc[i, "df_phase"] = du, df
            rows.loc[i, "spread_u"] = b["u_amp"].max() / b["u_amp"].min() - 1.0
            rows.loc[i, "spread_f"] = b["f_res"].max() / b["f_res"].min() - 1.0
            rows.loc[i, "converged"] = ok and abs(du) <= float(tol["u"]) and abs(df) <= float(tol["f"])
    return rows


def summarize(rows: pd.DataFrame) -> pd.DataFrame:
    """One row per model: worst deviations per refinement (jumps apart) and the verdict."""
    out = []
    for mid, g in rows.groupby("model", sort=False):
        rec = {"model": mid, "n_rows": len(g)}
        for ref in REFINEMENTS:
            s = g[g["refinement"] == ref]
            c = s.loc[s["gated"], "converged"].astype(bool)
            rec[f"{ref}_n_gated"], rec[f"{ref}_n_failed"] = len(c), int((~c).sum())
            used = (s["status"] == "ok") | (s["status_refined"] == "ok")  # in a plot
            for jump, tag in ((False, ""), (True, "_jump")):
                part = s[(s["fold"] == jump) & used]
                for q in ("du", "df"):
                    v = part[q].abs()
                    rec[f"{ref}_{q}{tag}"] = float(v.max()) if v.notna().any() else np.nan
            rec[f"converged_{ref}"] = bool(c.all()) if len(c) else pd.NA
        scanned = g[(g["refinement"] == "step") & (g["phases"] > 0)] if "phases" in g else g.iloc[:0]
        rec["step_n_phase"] = len(scanned)
        for q in ("u", "f"):
            rec[f"phase_spread_{q}"] = float(scanned[f"spread_{q}"].max()) if len(scanned) else np.nan
        rec.update(_roundoff_figures(g[g["refinement"] == ROUNDOFF]))
        verdicts = [rec[f"converged_{ref}"] for ref in REFINEMENTS]
        if any(v is False for v in verdicts):
            rec["converged"] = False
        else:
            rec["converged"] = pd.NA if any(v is pd.NA for v in verdicts) else True
        out.append(rec)
    df = pd.DataFrame(out)
    for c in VERDICTS:
        df[c] = df[c].astype("boolean")
    return df


def two_valued(roundoff: pd.DataFrame) -> pd.Series:
    """Per study row checked by the round-off rows of one model (index :data:`ROW_KEYS`):
    True where it is two-valued (moved to another response by some perturbation)."""
    two = roundoff["two_valued"].astype("boolean").fillna(False).astype(bool)
    return roundoff.assign(two_valued=two).groupby(ROW_KEYS)["two_valued"].any()


def _roundoff_figures(r: pd.DataFrame) -> dict:
    """Round-off figures of one model's roundoff rows: study rows checked, those two-valued
    (under any perturbation), and the largest abs(du), abs(df) of the others (NaN: none)."""
    if r.empty:
        none = (("n_rows", 0), ("n_two_valued", 0), ("du", np.nan), ("df", np.nan))
        return {f"{ROUNDOFF}_{k}": v for k, v in none}
    two = two_valued(r)
    others = r[~r.set_index(ROW_KEYS).index.isin(two[two].index)]
    rec = {f"{ROUNDOFF}_n_rows": len(two), f"{ROUNDOFF}_n_two_valued": int(two.sum())}
    for q in ("du", "df"):
        v = others[q].abs()
        rec[f"{ROUNDOFF}_{q}"] = float(v.max()) if v.notna().any() else np.nan
    return rec


def _pct(x) -> str:
    return "" if pd.isna(x) else f"{100 * float(x):.2g} %"


def to_markdown(summ: pd.DataFrame, tol_step: Mapping, tol_rate: Mapping) -> str:
    """``results/convergence.md``: per model the worst deviations and the verdict (markdown).

    ``summ``: :func:`summarize`; ``tol_step``, ``tol_rate``: ``{"u": .., "f": ..}`` (relative).
    """
    n = len(summ)
    conv = summ["converged"]
    n_ok, n_bad = int((conv == True).sum()), int((conv == False).sum())  # noqa: E712 (nullable)
    lines = [
        "Convergence gate of the swept sines (`results/convergence_summary.csv`): worst relative "
        f"deviation from the study's own rows when the step is refined 4x (tolerance "
        f"{_pct(tol_step['u'])} in u_amp, {_pct(tol_step['f'])} in f_res, jumps included) and when "
        f"the sweep is 3x slower (tolerance {_pct(tol_rate['u'])} / {_pct(tol_rate['f'])} away from "
        "folds; where the HB response is multi-valued, a jump of the system, the delayed-jump "
        "shift is reported, not gated).",
        "",
        f"Converged: {n_ok} of {n} models; not converged: {n_bad}; rate not checked (every sampled "
        f"level a fold): {n - n_ok - n_bad}.",
        "",
        "| model | step: du, df | step at jumps: du, df | rate: du, df | rate at jumps: du, df | converged "
        "| jump rows two-valued at round-off |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in summ.itertuples(index=False):
        cells = [
            f"{_pct(getattr(r, f'{ref}_du{tag}'))}, {_pct(getattr(r, f'{ref}_df{tag}'))}".strip(", ")
            for ref in REFINEMENTS
            for tag in ("", "_jump")
        ]
        v = "not checked" if pd.isna(r.converged) else ("yes" if r.converged else "**no**")
        n, k = int(r.roundoff_n_rows), int(r.roundoff_n_two_valued)
        ro = "" if n == 0 else (f"**{k} of {n}**" if k else f"0 of {n}")
        lines.append(f"| `{r.model}` | " + " | ".join(cells) + f" | {v} | {ro} |")
    scanned = summ[summ["step_n_phase"] > 0] if "step_n_phase" in summ else summ.iloc[:0]
    if len(scanned):
        lines += [
            "",
            "Judged on a phase scan (step rows that failed alone; the duration moved so that the "
            "excitation phase at the jump runs through one cycle, the deviation of the phase means "
            "gated): "
            + "; ".join(
                f"`{r.model}` {r.step_n_phase} rows, the study's value varies with the phase by up to "
                f"{_pct(r.phase_spread_u)} in u_amp, {_pct(r.phase_spread_f)} in f_res"
                for r in scanned.itertuples(index=False)
            )
            + ".",
        ]
    n_rows, n_two = int(summ["roundoff_n_rows"].sum()), int(summ["roundoff_n_two_valued"].sum())
    if n_rows:
        two = summ[summ["roundoff_n_two_valued"] > 0]
        names = ", ".join(f"`{r.model}` {r.roundoff_n_two_valued}" for r in two.itertuples(index=False))
        lines += [
            "",
            f"Round-off check: every swept-sine row with a jump that a plot uses ({n_rows} rows) rerun "
            "with its force changed in the 12th digit; a row is two-valued where that moves it by more than "
            "the step tolerance: the sweep ends on one of coexisting responses and round-off picks "
            f"which (docs/physics.md). {n_two} rows are two-valued"
            + (f" ({names}); the others" if n_two else "; they")
            + f" move by at most {_pct(summ['roundoff_du'].max())} in u_amp, "
            f"{_pct(summ['roundoff_df'].max())} in f_res.",
        ]
    return "\n".join(lines) + "\n"


def summary(path: str | os.PathLike) -> pd.DataFrame:
    """The per-model convergence summary (``results/convergence_summary.csv``)."""
    df = pd.read_csv(path)
    for c in VERDICTS:
        df[c] = df[c].astype("boolean")
    return df


def join(table: pd.DataFrame, summ: pd.DataFrame) -> pd.DataFrame:
    """The observability table with the per-model figures (``conv_*``) and ``converged``
    on its ``time`` rows (empty on ``hb`` rows and for models the gate did not check)."""
    cols = {f: f"conv_{f}" for f in FIGURES}
    s = summ[["model", *FIGURES, "converged"]].rename(columns=cols)
    s["converged"] = s["converged"].astype("boolean")
    out = table.merge(s, on="model", how="left", validate="many_to_one")
    hb = out["method"] != "time"
    out.loc[hb, list(cols.values())] = np.nan
    out["converged"] = out["converged"].astype("boolean")
    out.loc[hb, "converged"] = pd.NA
    return out


# --------------------------------------------------------------------------
# the reruns
# --------------------------------------------------------------------------


def _rerun(
    model_id: str, points: list, params: Mapping, settings: SweepSettings, scaling, sweeps=SWEEPS
) -> pd.DataFrame:
    """The sampled sweeps (``sweeps``) of every point, rerun with ``settings`` in one batch.

    points: (grid point, keys, p_amp) per point, keys[j] = (param_id, design,
    level) of its level j (ascending p_amp [N]); params: grid point -> its
    parameters. One batch, so that the points share the engine's lane groups
    (one group of 32 systems each would be mostly padding); a point with fewer
    levels than another repeats its last force in the force matrix, and those
    levels are not simulated (``simulate_batch``'s ``levels``: the jump rows of
    the round-off check are ragged, the padding had been half of its sweeps).
    Returns the rows with the study's (design, level).
    """
    from ..physics.simulate import simulate_batch

    n = max(len(p) for _, _, p in points)
    forces = np.array([np.pad(p, (0, n - len(p)), mode="edge") for _, _, p in points])
    df = simulate_batch(
        model_id,
        [params[gp] for gp, _, _ in points],
        forces,
        "time",
        sweeps=sweeps,
        settings=settings,
        scaling=scaling,
        levels=[range(len(p)) for _, _, p in points],
    )
    parts = []
    for _, keys, p in points:
        d = df[df["param_id"] == keys[0][0]].copy()
        if len(d) != len(sweeps) * len(p):
            raise ValueError(f"model {model_id}: rerun parameter sets do not match the study's grid")
        # rerun level j (ascending force) -> the study's (design, level)
        d["design"] = [keys[int(j)][1] for j in d["level"]]
        d["level"] = [int(keys[int(j)][2]) for j in d["level"]]
        parts.append(d)
    return pd.concat(parts, ignore_index=True)


def jump_rows(rows: pd.DataFrame) -> pd.DataFrame:
    """The study's time rows with a jump (``jump``, status ``ok``: the rows the plots use),
    grid and test set alike, in the layout of :func:`sample_rows` (``sample`` ``jump``)."""
    t = rows[(rows["method"] == "time") & (rows["status"] == "ok") & rows["jump"].astype(bool)].copy()
    t["fold"] = False
    t["sample"] = "jump"
    t["nl_index"] = np.nan
    return t.sort_values(["grid_point", "design", "level", "sweep"]).reset_index(drop=True)


def _points(base: pd.DataFrame, scale: float = 1.0) -> list:
    """``_rerun``'s points of ``base``: per grid point its levels (either sweep) by
    ascending force, the forces [N] times ``scale``."""
    out = []
    for gp, q in base.groupby("grid_point", sort=True):
        q = q.drop_duplicates(["param_id", "design", "level"]).sort_values("p_amp", kind="stable")
        out.append((gp, q[["param_id", "design", "level"]].to_numpy(), q["p_amp"].to_numpy() * scale))
    return out


def roundoff_check(
    model_id: str, rows: pd.DataFrame, params: Mapping, settings: SweepSettings, scaling, cfg: Mapping
) -> pd.DataFrame:
    """Rows of results/convergence.csv of the round-off check (module doc): every jump row
    (:func:`jump_rows`) rerun with its force times 1 + e for each e of ``cfg['roundoff']``.

    First the model's first grid point with jump rows is rerun at e = 0, which must give
    the study's rows bit for bit (else the reruns are not the study's sweeps: ValueError).
    A row is *two-valued* where the rerun moves u_amp or f_res by more than ``cfg['tol_step']``
    (the numerical error a converged row may have) or changes its status.
    params: grid point -> parameters; settings, scaling: the study's.
    """
    eps = [float(e) for e in cfg.get("roundoff") or ()]
    base = jump_rows(rows)
    if not eps or base.empty:
        return pd.DataFrame(columns=list(ROW_COLUMNS))
    tol = cfg["tol_step"]
    first = base[base["grid_point"] == base["grid_point"].min()]
    same = compare(first, _rerun(model_id, _points(first), params, settings, scaling), ROUNDOFF, tol)
    if not all((same[f"{q}_refined"] == same[q]).all() for q in ("u_amp", "f_res")):
        raise ValueError(
            f"model {model_id}: the round-off check's rerun at e = 0 does not reproduce the study's rows"
        )
    frames = []
    for e in eps:
        t0 = time.perf_counter()
        df = _rerun(model_id, _points(base, 1.0 + e), params, settings, scaling)
        m = compare(base, df, ROUNDOFF, tol)
        m["force_perturbation"] = e
        m["tol_u"], m["tol_f"] = float(tol["u"]), float(tol["f"])
        moved = (m["du"].abs() > m["tol_u"]) | (m["df"].abs() > m["tol_f"])
        m["two_valued"] = pd.array(moved | (m["status"] != m["status_refined"]), dtype="boolean")
        log.info(
            "%s round-off e = %g: %d of %d jump rows moved to another response in %.1f s",
            model_id,
            e,
            int(m["two_valued"].sum()),
            len(m),
            time.perf_counter() - t0,
        )
        frames.append(m)
    return pd.concat(frames, ignore_index=True)


def check_model(table: Mapping, rows: pd.DataFrame, cfg: Mapping, threads: int | None = None) -> pd.DataFrame:
    """Convergence rows of one model.

    table: the model's grid (``results/grid/ID.json``: config, points);
    rows: the study's linearity rows of the model (``jobs.read_linearity``);
    cfg: ``config.convergence`` (points, top_levels, step_factor,
    rate_factor, tol_step, tol_rate).
    """
    from ..physics.models import get_model
    from ..physics.sweep import design, multi_valued
    from . import grid

    model_id = table["model"]
    mc = table["config"]
    base_settings = grid.sweep_settings(mc, threads)
    sc = grid.scaling(mc)
    params = {p["grid_point"]: p["params"] for p in table["points"]}
    models = {}

    def forces_of(q: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
        q = q[q["sweep"] == q["sweep"].iloc[0]].sort_values("p_amp", kind="stable")
        return q[["param_id", "design", "level"]].to_numpy(), q["p_amp"].to_numpy()

    # the HB response is multi-valued at a force, in its resonant region or on a skirt
    # in the band: the rate is not gated there (a jump, delayed by the sweep by nature)
    t = _study_time_rows(rows)
    fold = {}
    for gp in sample_points(t, int(cfg["points"])):
        models[gp] = get_model(model_id, params[gp], sc)
        keys, p = forces_of(t[t["grid_point"] == gp])
        d = design(models[gp], p, base_settings)
        for j, k in enumerate(keys):
            band = (float(d.f_lo[j]), float(d.f_hi[j]))
            mv = bool(d.fold[j]) or multi_valued(
                models[gp], float(p[j]), float(d.A_top[j]), band, base_settings.hb_bias
            )
            fold[(k[0], k[1], int(k[2]))] = mv
    base = sample_rows(rows, cfg, fold)
    # the round-off check first: a sampled row that round-off decides is recorded, not gated
    roundoff = roundoff_check(model_id, rows, params, base_settings, sc, cfg)
    frames = [roundoff]
    for ref in REFINEMENTS:
        s = refined_settings(base_settings, ref, cfg)
        t0 = time.perf_counter()
        df = _rerun(model_id, _points(base), params, s, sc)
        log.info("%s convergence %s: %d sweeps in %.1f s", model_id, ref, len(df), time.perf_counter() - t0)
        tol = cfg["tol_step"] if ref == "step" else cfg["tol_rate"]
        rows_ref = compare(base, df, ref, tol, roundoff)
        if ref == "step":
            t0 = time.perf_counter()
            rows_ref = phase_scan(
                rows_ref, base, models, {"base": base_settings, "refined": s}, int(cfg["phases"]), tol
            )
            n = int((rows_ref["phases"] > 0).sum())
            if n:
                log.info(
                    "%s phase scan: %d rows x %d phases in %.1f s",
                    model_id,
                    n,
                    cfg["phases"],
                    time.perf_counter() - t0,
                )
        frames.append(rows_ref)
    out = pd.concat([f for f in frames[1:] + frames[:1] if len(f)], ignore_index=True)
    out["model"] = model_id
    return out
