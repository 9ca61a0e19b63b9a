"""Figures of the study (matplotlib, Agg canvas; no global pyplot state).

* ``linearity_figure``: the paper-style two-panel linearity plot of one
  model (f/f_max against u/u_max above, u/u_max against p/p_max below), one
  column per force design, HB and time-domain curves overlaid, up/down
  sweeps told apart, every parameter-grid point as a thin line and the
  median over the grid in bold;
* ``confusion_figure``: a row-normalised confusion matrix, legible up to
  60 classes, family blocks separated;
* ``observability_trend``: recall per model against noise or n_levels
  (heat map per method) with the share of 'possible' verdicts above.

All writers create parent directories and write atomically (temporary file
in the target directory, then ``os.replace``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from .learn import features as fx
from .learn.classify import label_order
from .physics import models as M

METHOD_COLOURS = {"hb": "#1f77b4", "hb_paper": "#2ca02c", "time": "#d62728"}
SWEEP_STYLE = {
    "phase_resonance": dict(ls="-", marker="o"),
    "up": dict(ls="-", marker="^"),
    "down": dict(ls="--", marker="v"),
}


def _save(fig: Figure, path, dpi: int = 130) -> Path:
    """Render ``fig`` to ``path`` atomically (``io.atomic_path``: temporary file, os.replace)."""
    from .io import atomic_path

    path = Path(path)
    fmt = path.suffix.lstrip(".").lower() or "png"
    FigureCanvasAgg(fig)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=fmt, dpi=dpi)
    return path


# --------------------------------------------------------------------------
# linearity plot
# --------------------------------------------------------------------------


def linearity_figure(linearity_df: pd.DataFrame, model_id: str, path) -> Path:
    """Two-panel linearity plot of ``model_id`` (see module docstring)."""
    d = linearity_df[linearity_df["model"].astype(str) == model_id]
    if d.empty:
        raise ValueError(f"no linearity rows for model {model_id!r}")
    pts = fx.curve_points(d)
    # designs ordered by force range (low forces first)
    dd = fx.with_design(d).assign(design=lambda t: t["design"].astype(str))
    lp = np.log(pd.to_numeric(dd["p_amp"], errors="coerce").where(lambda v: v > 0))
    designs = list(lp.groupby(dd["design"]).median().sort_values(na_position="last").index)
    nc = len(designs)
    fig = Figure(figsize=(4.4 * nc + 0.6, 7.2), layout="constrained")
    axs = fig.subplots(2, nc, squeeze=False, sharex="col")
    n_sets = d["param_id"].nunique()
    for j, dname in enumerate(designs):
        axf, axu = axs[0, j], axs[1, j]
        sub = pts[pts["design"].astype(str) == dname]
        for (method, sweep), g in sub.groupby(["method", "sweep"], sort=True):
            col = METHOD_COLOURS.get(method, "k")
            st = SWEEP_STYLE.get(sweep, dict(ls=":", marker="s"))
            curves = []
            for _, c in g.groupby("param_id", sort=True):
                c = c.sort_values("level")
                x = c["p_amp"].to_numpy() / c["p_amp"].max()
                y = c["u_amp"].to_numpy() / c["u_amp"].max()
                f = c["f_res"].to_numpy() / c["f_res"].max()
                o = np.argsort(y, kind="stable")
                axf.plot(y[o], f[o], color=col, ls=st["ls"], lw=0.6, alpha=0.25)
                axu.plot(x, y, color=col, ls=st["ls"], lw=0.6, alpha=0.25)
                curves.append(pd.DataFrame({"level": c["level"].to_numpy(), "x": x, "y": y, "f": f}))
            if curves:
                med = pd.concat(curves).groupby("level").median().sort_index()
                # hb drawn wide with hollow markers so that time curves on top stay visible
                hb = method != "time"
                kw = dict(
                    color=col,
                    ls=st["ls"],
                    marker=st["marker"],
                    lw=2.8 if hb else 1.4,
                    ms=7 if hb else 4,
                    alpha=0.75 if hb else 1.0,
                    mfc="none" if hb else ("white" if sweep == "down" else col),
                )
                o = np.argsort(med["y"].to_numpy(), kind="stable")
                axf.plot(med["y"].to_numpy()[o], med["f"].to_numpy()[o], **kw)
                axu.plot(med["x"], med["y"], **kw)
        axu.plot([0, 1], [0, 1], color="0.5", ls=":", lw=1, zorder=0)
        axf.axhline(1.0, color="0.5", ls=":", lw=1, zorder=0)
        for ax in (axf, axu):
            ax.set_xlim(0, 1.03)
            ax.grid(True, lw=0.3, alpha=0.5)
        axu.set_ylim(0, 1.03)
        axf.set_title(f"design: {dname}", fontsize=10)
        axf.set_ylabel("f / f_max")
        axu.set_ylabel("u / u_max")
        axf.set_xlabel("u / u_max")
        axu.set_xlabel("p / p_max")
        axf.tick_params(labelbottom=True)
    handles = [
        Line2D([], [], color=c, lw=2, label=m) for m, c in METHOD_COLOURS.items() if m in set(pts["method"])
    ]
    handles += [
        Line2D(
            [],
            [],
            color="k",
            lw=1.5,
            ls=s["ls"],
            marker=s["marker"],
            mfc={"down": "white", "phase_resonance": "none"}.get(k, "k"),
            label=k.replace("_", " "),
        )
        for k, s in SWEEP_STYLE.items()
        if k in set(pts["sweep"])
    ]
    handles += [
        Line2D([], [], color="k", lw=0.6, alpha=0.4, label="one grid point"),
        Line2D([], [], color="k", lw=1.8, label="median over grid"),
    ]
    fig.legend(
        handles=handles, loc="outside lower center", ncol=min(len(handles), 7), fontsize=8, frameon=False
    )
    fig.suptitle(f"{model_id}  ({n_sets} parameter set{'s' if n_sets != 1 else ''})", fontsize=12)
    return _save(fig, path)


# --------------------------------------------------------------------------
# confusion matrix
# --------------------------------------------------------------------------


def _family_group(label: str) -> str:
    if label in (M.LINEAR_STIFFNESS, M.LINEAR_DAMPING):
        return "base"
    if label in M.STIFFNESS_IDS:
        return "stiffness"
    if label in M.DAMPING_IDS:
        return "damping"
    if "+" in label:
        return "combo:" + label.split("+")[0]
    return "other"


def _boundaries(labels) -> list[tuple[float, bool]]:
    """Positions between family blocks (major: family change; minor: combination host)."""
    out = []
    g = [_family_group(l) for l in labels]
    for i in range(1, len(g)):
        if g[i] != g[i - 1]:
            major = g[i].split(":")[0] != g[i - 1].split(":")[0]
            out.append((i - 0.5, major))
    return out


def confusion_figure(cm_df: pd.DataFrame, path, title: str = "") -> Path:
    """Heat map of a row-normalised confusion matrix (rows: true, columns: predicted)."""
    rows = [str(r) for r in cm_df.index]
    cols = [str(c) for c in cm_df.columns]
    n = max(len(rows), len(cols), 1)
    if n <= 12:
        fs, cell = 9, 0.55
    elif n <= 30:
        fs, cell = 7, 0.28
    else:
        fs, cell = 5.5, 0.19
    lab_w = 0.075 * fs * max(len(s) for s in rows + cols + ["x"]) / 7
    w = cell * len(cols) + lab_w + 1.6
    h = cell * len(rows) + lab_w + 0.9
    fig = Figure(figsize=(max(w, 4.5), max(h, 3.8)), layout="constrained")
    ax = fig.subplots()
    im = ax.imshow(
        cm_df.to_numpy(float), cmap="viridis", vmin=0, vmax=1, aspect="auto", interpolation="nearest"
    )
    ax.set_xticks(range(len(cols)), labels=cols, rotation=90, fontsize=fs)
    ax.set_yticks(range(len(rows)), labels=rows, fontsize=fs)
    ax.set_xlabel("predicted", fontsize=fs + 2)
    ax.set_ylabel("true", fontsize=fs + 2)
    ax.tick_params(length=2, pad=1)
    # diagonal cells outlined where the labels match
    cpos = {c: j for j, c in enumerate(cols)}
    for i, r in enumerate(rows):
        if r in cpos:
            ax.add_patch(_rect(cpos[r] - 0.5, i - 0.5))
    for pos, major in _boundaries(cols):
        ax.axvline(pos, color="w", lw=1.2 if major else 0.4, alpha=0.9)
    for pos, major in _boundaries(rows):
        ax.axhline(pos, color="w", lw=1.2 if major else 0.4, alpha=0.9)
    if n <= 20:
        vals = cm_df.to_numpy(float)
        for i in range(len(rows)):
            for j in range(len(cols)):
                v = vals[i, j]
                if v >= 0.005:
                    ax.text(
                        j,
                        i,
                        f"{v:.2f}",
                        ha="center",
                        va="center",
                        fontsize=fs - 1,
                        color="k" if v > 0.6 else "w",
                    )
    cb = fig.colorbar(im, ax=ax, shrink=0.6 if n > 12 else 0.9, pad=0.01)
    cb.set_label("share of the true class", fontsize=fs + 1)
    cb.ax.tick_params(labelsize=fs)
    if title:
        ax.set_title(title, fontsize=fs + 3)
    return _save(fig, path, dpi=150 if n > 30 else 130)


def _rect(x, y):
    from matplotlib.patches import Rectangle

    return Rectangle((x, y), 1, 1, fill=False, ec="white", lw=0.5, alpha=0.7)


# --------------------------------------------------------------------------
# trend
# --------------------------------------------------------------------------


def observability_trend(trend_df: pd.DataFrame, path, x: str = "noise") -> Path:
    """Recall per model against ``x`` ('noise' or 'n_levels'), one heat map per method.

    ``trend_df``: ``observability.trend_table(..., by=x)``. The top row shows
    the share of models with verdict 'possible' and the mean recall.
    """
    if x not in trend_df:
        raise KeyError(f"trend table has no column {x!r}")
    methods = sorted(trend_df["method"].astype(str).unique())
    models = label_order(trend_df["model"].astype(str).unique())
    xs = sorted(trend_df[x].unique())
    nm = len(models)
    fs = 8 if nm <= 20 else 6 if nm <= 40 else 5
    cell_h = 0.22 if nm <= 20 else 0.14
    lab_w = 0.06 * fs * max(len(m) for m in models) / 6
    width = max(3.2, 0.45 * len(xs) + 1.0) * len(methods) + lab_w + 1.2
    height = 2.2 + cell_h * nm + 0.8
    fig = Figure(figsize=(width, height), layout="constrained")
    gs = fig.add_gridspec(2, len(methods), height_ratios=[2.0, max(cell_h * nm, 1.5)])
    im = None
    for j, method in enumerate(methods):
        d = trend_df[trend_df["method"].astype(str) == method]
        top = fig.add_subplot(gs[0, j])
        agg = (
            d.groupby(x)
            .agg(possible=("verdict", lambda v: np.mean(v == "possible")), recall=("recall", "mean"))
            .reindex(xs)
        )
        top.plot(range(len(xs)), agg["possible"], "o-", label="share 'possible'")
        top.plot(range(len(xs)), agg["recall"], "s--", label="mean recall")
        top.set_ylim(-0.03, 1.03)
        top.set_xticks(range(len(xs)), labels=[f"{v:g}" for v in xs], fontsize=7)
        top.set_title(f"method: {method}", fontsize=10)
        top.grid(True, lw=0.3)
        top.tick_params(labelsize=7)
        if j == 0:
            top.legend(fontsize=7, loc="lower left")
        ax = fig.add_subplot(gs[1, j])
        pv = d.pivot_table(index="model", columns=x, values="recall", aggfunc="first")
        pv = pv.reindex(index=models, columns=xs)
        vd = d.pivot_table(index="model", columns=x, values="verdict", aggfunc="first")
        vd = vd.reindex(index=models, columns=xs)
        im = ax.imshow(
            pv.to_numpy(float), cmap="viridis", vmin=0, vmax=1, aspect="auto", interpolation="nearest"
        )
        for i in range(nm):
            for k in range(len(xs)):
                v = pv.iat[i, k]
                if np.isfinite(v):
                    mark = "" if vd.iat[i, k] == "possible" else "\u00d7"
                    ax.text(
                        k,
                        i,
                        f"{100 * v:.0f}{mark}",
                        ha="center",
                        va="center",
                        fontsize=fs - 0.5,
                        color="k" if v > 0.6 else "w",
                    )
        ax.set_xticks(range(len(xs)), labels=[f"{v:g}" for v in xs], fontsize=fs + 1)
        ax.set_yticks(range(nm), labels=models if j == 0 else [""] * nm, fontsize=fs)
        ax.set_xlabel(x.replace("_", " "), fontsize=fs + 2)
        ax.tick_params(length=2, pad=1)
        for pos, major in _boundaries(models):
            ax.axhline(pos, color="w", lw=1.0 if major else 0.3)
    if im is not None:
        cb = fig.colorbar(im, ax=fig.axes[1::2], shrink=0.5, pad=0.01)
        cb.set_label("recall (\u00d7: verdict 'not possible')", fontsize=fs + 1)
        cb.ax.tick_params(labelsize=fs)
    fig.suptitle(f"identifiability against {x.replace('_', ' ')}", fontsize=11)
    return _save(fig, path)
