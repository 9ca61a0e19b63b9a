"""Writers of the observability table: CSV (all columns) and markdown (paper verdict beside).

:func:`to_markdown` renders the table of ``observability.build_table`` (per
method: the measured verdict, its evidence and the paper's Table 2), the
curves excluded from classification (``exclusions``) and the trend tables;
:func:`write_table` writes both files atomically (``io.write_text``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import pandas as pd

from ..io import write_text
from .classify import label_order


def _pct(x):
    return "" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.0f} %"


def _thr(df: pd.DataFrame) -> str:
    """'hb: 1.23, time: 4.56' (detection thresholds per method) or 'not computed'."""
    if "detect_threshold" not in df or df["detect_threshold"].isna().all():
        return "not computed"
    t = df.groupby("method")["detect_threshold"].first()
    return ", ".join(f"{m}: {v:.3g}" for m, v in t.items())


def _excluded_cell(r) -> str:
    """'3 (diverged: 3)' at the reference condition; '' without exclusion data."""
    n = r.get("n_excluded", pd.NA)
    if pd.isna(n):
        return ""
    return f"{int(n)} ({r['excluded_reasons']})" if int(n) else "0"


def _exclusion_section(df: pd.DataFrame) -> list[str]:
    """Markdown lines: per method and model, the curves never classified and the flags."""
    if "n_excluded_all" not in df or df["n_excluded_all"].isna().all():
        return []
    lines = [
        "## Curves excluded from classification",
        "",
        "Feature rows (curve x noise x number of levels x replicate) with too few valid "
        "force levels get no prediction; the cause is the simulation flag of most of "
        "their unusable levels. Flagged points: simulation points (curve x force level) "
        "without a usable result, over all curves of the model.",
        "",
    ]
    d = df[(df["n_excluded_all"].fillna(0) > 0) | (df["n_flagged_points"].fillna(0) > 0)]
    if d.empty:
        return lines + ["None: every curve was classified and every simulation point is usable.", ""]
    header = [
        "method",
        "model",
        "classified at reference",
        "excluded at reference",
        "excluded (all conditions)",
        "flagged points",
    ]
    rows = [
        [
            r["method"],
            r["model"],
            r["n_curves"],
            _excluded_cell(r),
            f"{int(r['n_excluded_all'])} ({r['excluded_reasons_all']})" if r["n_excluded_all"] else "0",
            f"{int(r['n_flagged_points'])} ({r['flagged_points']})" if r["n_flagged_points"] else "0",
        ]
        for _, r in d.iterrows()
    ]
    return lines + [_md_table(header, rows), ""]


def _md_table(header, rows) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c).replace("|", "\\|") for c in r) + " |" for r in rows]
    return "\n".join(out)


def _detection_section(detection) -> list[str]:
    """Markdown lines: thresholds per (method, noise) and power per model, design and noise."""
    if detection is None or detection[0] is None or detection[0].empty:
        return []
    power, cal = detection
    lines = [
        "## Calibrated detection",
        "",
        "Statistic: the largest spread over the levels of ln(u/p) and ln f_res (each divided by "
        "its median on linear curves) over the sweeps of a trial; threshold: its 95 % quantile on "
        "linear trials (false alarm 5 %); power: share of trials above it.",
        "",
        _md_table(
            [
                "method",
                "noise",
                "n_levels",
                "threshold",
                "linear calibration trials",
                "calibration false alarm",
            ],
            [
                [
                    r.method,
                    r.noise,
                    r.n_levels,
                    f"{r.threshold:.4g}",
                    r.n_calibration,
                    _pct(r.calibration_false_alarm),
                ]
                for r in cal.itertuples(index=False)
            ],
        ),
        "",
    ]
    for method, d in power.groupby("method", sort=True):
        pv = d.pivot_table(index="model", columns=["design", "noise"], values="detect_power", aggfunc="first")
        pv = pv.reindex(label_order(pv.index))
        header = ["model"] + [f"{a}, noise={b}" for a, b in pv.columns]
        rows = [[m] + [_pct(x) for x in pv.loc[m]] for m in pv.index]
        lines += [f"### detection power, method: {method}", "", _md_table(header, rows), ""]
    return lines


def _missing_lines(missing) -> list[str]:
    """The missing-level check (``learn.leakage.missing_levels_table``): a paragraph and a table."""
    if missing is None or len(missing) == 0:
        return []
    ok = bool(missing["passed"].astype(bool).all())
    lines = [
        f"Missing levels: {'passed' if ok else '**failed**'}. The levels the labels below lose "
        "(a status other than ok), imposed on the complete test curves of every other label, "
        f"{'do not move' if ok else 'move'} them into those labels more often than out of them "
        "(one-sided exact McNemar test; `results/missing_levels.csv`, docs/analysis.md). The "
        "accuracy shows what the lost levels take away from the plot.",
        "",
    ]
    rows = []
    for r in missing.itertuples(index=False):
        src = r.sources.replace(";", ", ") if isinstance(r.sources, str) and r.sources else "none"
        rows.append(
            [
                r.method,
                src,
                str(int(r.n_patterns)),
                str(int(r.n_curves)),
                f"{_pct(r.share_before)} -> {_pct(r.share_after)}" if r.n_curves else "",
                f"{int(r.n_into)} / {int(r.n_out)}",
                f"{_pct(r.accuracy_before)} -> {_pct(r.accuracy_after)}" if r.n_curves else "",
                f"{r.p_value:.3g}",
                "yes" if r.passed else "**no**",
            ]
        )
    header = [
        "method",
        "labels that lose levels",
        "patterns",
        "curves",
        "predicted as those labels",
        "into / out of them",
        "accuracy",
        "p",
        "passed",
    ]
    return lines + [_md_table(header, rows), ""]


def _leakage_section(leakage) -> list[str]:
    """The leakage check of the force design (``learn.leakage.leakage_table``), or of the
    design and of the missing levels (a pair, with ``learn.leakage.missing_levels_table``)."""
    missing = None
    if isinstance(leakage, tuple):
        leakage, missing = leakage
    if leakage is None or len(leakage) == 0:
        return []
    from .leakage import passed

    ok = passed(leakage)
    r0 = leakage.iloc[0]
    lines = [
        "## Leakage check of the force design",
        "",
        f"{'Passed' if ok else '**Failed**'}: over {r0['n_experiments']} experiments of "
        f"{r0['n_labels']} labels, the drawn window variables have the same distribution for "
        "every label, and a classifier of the label from the design alone does no better than "
        "the permutation null (gated rows; `results/leakage.csv`, docs/analysis.md).",
        "",
    ]
    rows = []
    for r in leakage.itertuples(index=False):
        stat = f"H = {r.statistic:.3g}" if r.test == "variable" else f"accuracy {_pct(r.statistic)}"
        extra = "" if r.test == "variable" else f"chance {_pct(r.chance)}, null q99 {_pct(r.null_q99)}"
        rows.append(
            [
                r.test,
                r.variable,
                stat,
                extra,
                f"{r.p_value:.3g}",
                "yes" if r.gated else "no",
                "yes" if r.passed else "**no**",
            ]
        )
    lines += [_md_table(["test", "variable", "statistic", "reference", "p", "gated", "passed"], rows), ""]
    return lines + _missing_lines(missing)


def _interval(r, suffix: str = "") -> str:
    rec = getattr(r, f"recall{suffix}")
    if pd.isna(rec):
        return ""
    return f"{_pct(rec)} [{_pct(getattr(r, f'recall_lo{suffix}'))}, {_pct(getattr(r, f'recall_hi{suffix}'))}]"


def _paper_rows_section(paper_rows) -> list[str]:
    """Every paper row at the window it speaks of (``observability.paper_rows``)."""
    if paper_rows is None or len(paper_rows) == 0:
        return []
    lines = [
        "## The paper's rows at their windows",
        "",
        "Each row of the paper's Table 2 compared at the force window it speaks of (`all`: the "
        "designs pooled; Coulomb friction's low forces = `onset`, high forces = `strong`; the "
        "clearance 'only if excitation forces are low enough' = `onset`): the measured verdict "
        "on the test set at that window, its clustered recall interval, the seeds that pass and "
        "the equivalence class (`results/paper_rows.csv`); beside it, the verdict of the same "
        "evaluation with a classifier of the 16 single laws only (the paper's comparison set; "
        "combinations are not among its classes).",
        "",
    ]
    for method, d in paper_rows.groupby("method", sort=True):
        ag = d["agreement"].dropna()
        single = "agreement_singles" in d
        text = f"Agreement at the paper's windows: {int(ag.sum())} of {len(ag)} paper rows"
        if single:
            ags = d["agreement_singles"].dropna()
            text += f"; 16-class singles-only: {int(ags.sum())} of {len(ags)} rows of single laws"
        lines += [f"### method: {method}", "", text + ".", ""]
        header = [
            "paper row",
            "model",
            "window",
            "paper",
            "measured",
            "recall [95 % CI]",
            "seeds possible",
            "class verdict",
            "indistinguishable from",
            "agrees",
        ] + (["16 classes: measured", "16 classes: recall [95 % CI]"] if single else [])
        rows = []
        for r in d.itertuples(index=False):
            seeds = f"{int(r.n_seeds_possible)}/{int(r.n_seeds)}" if pd.notna(r.n_seeds) else ""
            agree = "" if pd.isna(r.agreement) else ("yes" if r.agreement else "**no**")
            row = [
                r.paper_row,
                r.model,
                r.window,
                r.paper_verdict,
                r.verdict,
                _interval(r),
                seeds,
                "" if pd.isna(r.verdict_class) else str(r.verdict_class),
                "" if pd.isna(r.indistinguishable_from) else str(r.indistinguishable_from),
                agree,
            ]
            if single:
                row += [
                    "" if pd.isna(r.verdict_singles) else str(r.verdict_singles),
                    _interval(r, "_singles"),
                ]
            rows.append(row)
        lines += [_md_table(header, rows), ""]
    return lines


def _validation_section(validation) -> list[str]:
    """Test set against grouped CV and leave-one-strength-out (``learn.validation``):
    ``(validation_table, ranked_first)``."""
    if validation is None or len(validation[0]) == 0:
        return []
    val, first = validation
    lines = [
        "## Validation: test set, grouped CV, leave-one-strength-out",
        "",
        "Class recall of the trials at the reference condition (study seed): on the independent "
        "off-grid test set (the table above), in grouped cross-validation on the grid, and with "
        "the weakest or the strongest grid strength held out (extrapolation; "
        "`results/validation.csv`, docs/analysis.md section 5.9).",
        "",
    ]
    header = [
        "method",
        "labels",
        "mean recall: test set",
        "grouped CV",
        "extrapolation (worst end)",
        "labels with test recall >= 0.9",
        "identifiable labels",
        "their test curves ranked first",
    ]
    rows = []
    for method, v in val.groupby("method", sort=True):
        f = first[first["method"] == method]
        f0 = f.iloc[0] if len(f) else None
        rows.append(
            [
                method,
                str(len(v)),
                _pct(v["recall_test"].mean()) if "recall_test" in v else "",
                _pct(v["recall_cv"].mean()) if "recall_cv" in v else "",
                _pct(v["recall_extrapolation"].mean()),
                str(int((v["recall_test"] >= 0.9).sum())) if "recall_test" in v else "",
                str(int(f0["n_identifiable"])) if f0 is not None else "",
                (
                    f"{_pct(f0['first_class'])} of {int(f0['n_curves'])}"
                    if f0 is not None and f0["n_curves"]
                    else "-"
                ),
            ]
        )
    lines += [_md_table(header, rows), ""]
    at = sorted(c for c in val if c.startswith("recall_cv_at"))
    comb = val[val["model"].astype(str).str.contains("+", regex=False)]
    if at and len(comb):
        lines += [
            "Recall against the damping element's strength in the combinations (grouped CV on "
            "the grid, mean over the combinations with that damping element; strength ranks of "
            "the grid, weakest first: x 0.1, 0.3, 1 of the element's default value in the "
            "default study):",
            "",
        ]
        g = comb.assign(element=comb["model"].astype(str).str.split("+").str[1])
        header = ["method", "damping element", *[f"rank {c[len('recall_cv_at') :]}" for c in at]]
        rows = [
            [m, e, *[_pct(d[c].mean()) for c in at]]
            for (m, e), d in g.groupby(["method", "element"], sort=True)
        ]
        lines += [_md_table(header, rows), ""]
    return lines


def _gate_lines(d: pd.DataFrame) -> list[str]:
    """The convergence gate's verdicts on one method's rows (``converged`` and the round-off
    counts of ``study.convergence.join``): a paragraph, empty where the gate did not run."""
    if "converged" not in d or not d["converged"].notna().any():
        return []
    g = d.drop_duplicates("model")
    bad = g.loc[g["converged"] == False, "model"].tolist()  # noqa: E712 (nullable)
    unchecked = g.loc[g["converged"].isna(), "model"].tolist()
    n_ok = int((g["converged"] == True).sum())  # noqa: E712 (nullable)
    text = (
        f"Convergence gate (results/convergence.md): {n_ok} of {len(g)} models converged"
        + (f"; **not converged** (their verdicts are not measurements): {_names(bad)}" if bad else "")
        + (f"; not checked: {_names(unchecked)}" if unchecked else "")
        + "."
    )
    if "conv_roundoff_n_two_valued" in g:
        two = g[g["conv_roundoff_n_two_valued"].fillna(0) > 0]
        counts = "; ".join(
            f"`{r.model}` {int(r.conv_roundoff_n_two_valued)} of {int(r.conv_roundoff_n_rows)}" + _flips(r)
            for r in two.itertuples(index=False)
        )
        if counts:
            text += (
                " Jump rows two-valued at round-off (the sweep ends on one of coexisting responses, "
                f"round-off picks which; the plots hold the one reached): {counts}."
            )
    return [text, ""]


def _flips(r) -> str:
    """The round-off flip check of one model's row (``learn.roundoff``), or nothing."""
    n = getattr(r, "roundoff_n_experiments", np.nan)
    if pd.isna(n):
        return ""
    lo, hi = int(r.roundoff_n_correct_min), int(r.roundoff_n_correct_max)
    return (
        f" (in {int(n)} test experiments; with the other response the noise-free label changes "
        f"in {int(r.roundoff_n_changed)}, correct {int(r.roundoff_n_correct_before)} as simulated, "
        f"{lo if lo == hi else f'{lo}-{hi}'} otherwise)"
    )


def _names(models) -> str:
    return ", ".join(f"`{m}`" for m in models)


def to_markdown(
    df: pd.DataFrame,
    trends: Mapping[str, pd.DataFrame] | None = None,
    detection=None,
    leakage=None,
    validation=None,
    paper_rows=None,
) -> str:
    """Markdown of an observability table, the paper's verdict beside the measured one.

    ``detection``: ``(power, calibration)`` of ``detection.detection_table`` (a section);
    ``leakage``: ``learn.leakage.leakage_table``, or the pair (it,
    ``learn.leakage.missing_levels_table``) (a section); ``validation``:
    ``(validation_table, ranked_first)`` of ``learn.validation`` (a section);
    ``paper_rows``: ``observability.paper_rows`` (a section).
    """
    lines = ["# Observability of nonlinearities in linearity plots", ""]
    if len(df):
        r0 = df.iloc[0]
        lines += [
            f"Reference condition: noise = {r0['noise']}, n_levels = {r0['n_levels']}, "
            f"design = {r0['design']}. Verdict rule: see docs/analysis.md.",
            "",
            "A trial is one experiment (parameter set x design x noise replicate; up and down "
            "sweep together, identified when both are). Recall interval: cluster bootstrap over "
            "the independent clusters (parameter sets joined by duplicate noise-free curves), "
            "widened to Wilson with n = clusters. Detection power: calibrated test "
            f"(threshold {_thr(df)}) at 5 % false alarms on linear curves. "
            "Measured: majority over the classifier seeds.",
            "",
        ]
    for method, d in df.groupby("method", sort=True):
        agree = d["agreement"].dropna()
        lines += [
            f"## method: {method}",
            "",
            f"Agreement with the paper: {int(agree.sum())} of {len(agree)} rows that Table 2 covers.",
            "",
            *_gate_lines(d),
        ]
        header = [
            "model",
            "curves",
            "excluded",
            "trials",
            "clusters",
            "classifier not-linear",
            "detection power",
            "recall [95 % CI]",
            "precision",
            "most confused with",
            "seeds possible",
            "measured",
            "class (merged recall, verdict)",
            "by design",
            "paper",
            "agree",
        ]
        rows = []
        for _, r in d.iterrows():
            ag = "" if pd.isna(r["agreement"]) else ("yes" if r["agreement"] else "**no**")
            lin = r["model"] == "linear"
            det = _pct(r["detectability"]) + (" (false alarm)" if lin else "")
            dp = _pct(r.get("detect_power", math.nan)) + (" (false alarm)" if lin else "")
            cw = f"{r['confused_with']} ({_pct(r['confused_share'])})" if r["confused_with"] else ""
            paper = "" if pd.isna(r["paper_verdict"]) else r["paper_verdict"]
            measured = r["verdict"] + (" (flips)" if r.get("verdict_flips", False) else "")
            ind = r.get("indistinguishable_from", "")
            if ind:
                measured += f"; indistinguishable by construction from {ind.replace(';', ', ')}"
            cls = ""
            if r.get("equivalence_class", r["model"]) != r["model"] or ind:
                cls = (
                    f"{r['equivalence_class']}: {_pct(r['recall_class'])} "
                    f"[{_pct(r['recall_class_lo'])}, {_pct(r['recall_class_hi'])}], {r['verdict_class']}"
                )
            rows.append(
                [
                    r["model"],
                    r["n_curves"],
                    _excluded_cell(r),
                    r.get("n_trials", ""),
                    r.get("recall_n", ""),
                    det,
                    dp,
                    (
                        f"{_pct(r['recall'])} [{_pct(r['recall_lo'])}, {_pct(r['recall_hi'])}]"
                        if r["n_curves"]
                        else "(no curve classified)"
                    ),
                    _pct(r["precision"]),
                    cw,
                    f"{r.get('n_seeds_possible', '')}/{r.get('n_seeds', '')}",
                    measured,
                    cls,
                    r["verdict_by_design"],
                    paper,
                    ag,
                ]
            )
        lines += [_md_table(header, rows), ""]
    lines += _exclusion_section(df)
    lines += _detection_section(detection)
    lines += _paper_rows_section(paper_rows)
    lines += _leakage_section(leakage)
    lines += _validation_section(validation)
    for by, t in (trends or {}).items():
        if t is None or t.empty:
            continue
        lines += [f"## Recall against {by}", ""]
        for method, d in t.groupby("method", sort=True):
            pv = d.pivot_table(index="model", columns=by, values="recall", aggfunc="first")
            pv = pv.reindex(label_order(pv.index))
            header = ["model"] + [f"{by}={v}" for v in pv.columns]
            rows = [[m] + [_pct(x) for x in pv.loc[m]] for m in pv.index]
            lines += [f"### method: {method}", "", _md_table(header, rows), ""]
    return "\n".join(lines)


def write_table(
    df: pd.DataFrame,
    csv_path,
    md_path=None,
    trends: Mapping[str, pd.DataFrame] | None = None,
    detection=None,
    leakage=None,
    validation=None,
    paper_rows=None,
) -> None:
    """Write the table as CSV (all columns) and markdown (paper column beside), atomically."""
    write_text(csv_path, df.to_csv(index=False))
    if md_path is not None:
        write_text(md_path, to_markdown(df, trends, detection, leakage, validation, paper_rows))
