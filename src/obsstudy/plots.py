"""Figures of the study (matplotlib, Agg canvas; no global pyplot state).

* ``linearity_figure``: the paper-style two-panel linearity plot of one
  model (f/f_max against u/u_max above, u/u_max against p/p_max below), one
  column per force design, HB and time-domain curves overlaid, up/down
  sweeps told apart, every parameter-grid point as a thin line and the
  median over the grid in bold; beside it, where the table has the swept
  sine's resonant-cycle columns, the force-state map (r/R_max against
  u/u_max, one closed loop per force level) and the harmonic distortion
  (h2, h3 against u/u_max) of one representative swept-sine curve;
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


#: force-state snapshot columns of a swept-sine row (docs/data.md)
FS_COLUMNS = ("fs_u", "fs_v", "fs_r")
#: harmonic distortion columns of a swept-sine row
H_COLUMNS = ("h2", "h3")
#: lower clip of the harmonic-distortion axis
H_FLOOR = 1e-5
#: scale of the force-state loops: "level" (each loop by its own max |u| and
#: max |r|: the shapes of all levels at one size) or "curve" (all by the
#: curve's largest, the law traced out over the amplitudes)
FORCE_STATE_SCALE = "level"


def _snapshot(row) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(u, v, r) of a row's force-state snapshot, None where it has none (HB, flagged, old tables)."""
    out = []
    for c in FS_COLUMNS:
        x = row.get(c) if hasattr(row, "get") else None
        if x is None or np.ndim(x) != 1 or len(x) < 2:
            return None
        x = np.asarray(x, float)
        if not np.isfinite(x).all():
            return None
        out.append(x)
    return out[0], out[1], out[2]


def representative_time_curve(pts: pd.DataFrame, designs) -> tuple[pd.DataFrame, str] | None:
    """The swept-sine curve whose resonant cycles the linearity figure shows.

    ``pts``: ``features.curve_points`` of one model; ``designs``: the
    figure's design order. The up sweep (else the down sweep) of the median
    grid point (``grid_point``, training points first; else the median
    ``param_id``) among those with a force-state snapshot or a finite h2/h3,
    in the first design of ``designs`` that has it. Returns (its rows sorted
    by level, a label), or None where the table has no such rows (HB only,
    tables older than the resonant-cycle columns).
    """
    if not any(c in pts for c in FS_COLUMNS + H_COLUMNS):
        return None
    t = pts[pts["method"].astype(str) == "time"]
    if t.empty:
        return None
    fs_cols = all(c in t for c in FS_COLUMNS)
    has_fs = pd.Series(
        [fs_cols and _snapshot(r) is not None for _, r in t.iterrows()], index=t.index, dtype=bool
    )
    has_h = pd.Series(False, index=t.index)
    if all(c in t for c in H_COLUMNS):
        h = t[list(H_COLUMNS)].apply(pd.to_numeric, errors="coerce")
        has_h = np.isfinite(h).any(axis=1)
    t = t[has_fs | has_h]
    if t.empty:
        return None
    sweeps = set(t["sweep"].astype(str))
    sweep = "up" if "up" in sweeps else sorted(sweeps)[0]
    t = t[t["sweep"].astype(str) == sweep]
    key = "grid_point" if "grid_point" in t and t["grid_point"].notna().all() else "param_id"
    pool = t
    if "split" in t and (t["split"].astype(str) == "train").any():
        pool = t[t["split"].astype(str) == "train"]
    keys = sorted(pool[key].unique())
    chosen = keys[(len(keys) - 1) // 2]
    c = t[t[key] == chosen]
    dname = next(n for n in designs if (c["design"].astype(str) == n).any())
    c = c[c["design"].astype(str) == dname].sort_values("level", kind="mergesort")
    c = c.drop_duplicates("level", keep="last")
    who = f"grid point {chosen}" if key == "grid_point" else f"parameter set {chosen}"
    return c, f"swept sine, {sweep} sweep: {who}, design {dname}"


def _force_state_panels(fig: Figure, ax_fs, ax_h, curve: pd.DataFrame, label: str) -> None:
    """Force-state map (closed loops r/R_max against u/u_max, coloured by level; the scale
    ``FORCE_STATE_SCALE``) on ``ax_fs`` and harmonic distortion h2, h3 (clipped at
    ``H_FLOOR``) against u/u_max (u_amp over the curve's largest) on ``ax_h`` of one
    swept-sine curve; one colour bar of the force level for both."""
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import BoundaryNorm
    from matplotlib.ticker import MaxNLocator

    levels = curve["level"].to_numpy(int)
    lo, hi = int(levels.min()), int(levels.max())
    cmap = colormaps["viridis"]
    norm = BoundaryNorm(np.arange(lo - 0.5, hi + 1.5), cmap.N)
    snaps = [_snapshot(r) for _, r in curve.iterrows()]
    have = [(lev, s) for lev, s in zip(levels, snaps) if s is not None]
    if have:
        u_all = max(np.abs(s[0]).max() for _, s in have)
        r_all = max(np.abs(s[2]).max() for _, s in have)
        for lev, (u, _, r) in have:
            u_max, r_max = (
                (np.abs(u).max(), np.abs(r).max()) if FORCE_STATE_SCALE == "level" else (u_all, r_all)
            )
            ax_fs.plot(np.append(u, u[0]) / u_max, np.append(r, r[0]) / r_max, color=cmap(norm(lev)), lw=1.1)
    else:
        ax_fs.text(0.5, 0.5, "no force-state snapshot", ha="center", va="center", transform=ax_fs.transAxes)
    ax_fs.set_xlim(-1.05, 1.05)
    ax_fs.set_ylim(-1.05, 1.05)
    ax_fs.axhline(0.0, color="0.5", ls=":", lw=1, zorder=0)
    ax_fs.axvline(0.0, color="0.5", ls=":", lw=1, zorder=0)
    each = " (each loop)" if FORCE_STATE_SCALE == "level" else ""
    ax_fs.set_xlabel(f"u / u_max{each}")
    ax_fs.set_ylabel(f"r / R_max{each},  r = p - m a")
    ax_fs.set_title(f"force-state map\n{label}", fontsize=9)
    u_amp = pd.to_numeric(curve["u_amp"], errors="coerce").to_numpy(float)
    x = u_amp / np.nanmax(u_amp)
    h_top = 0.0
    for col, marker, ls in (("h2", "o", "-"), ("h3", "s", "--")):
        if col not in curve:
            continue
        h = pd.to_numeric(curve[col], errors="coerce").to_numpy(float)
        ok = np.isfinite(h) & np.isfinite(x)
        if not ok.any():
            continue
        hc = np.clip(h[ok], H_FLOOR, None)
        o = np.argsort(x[ok], kind="stable")
        ax_h.plot(x[ok][o], hc[o], color="0.25", ls=ls, lw=1.2, zorder=1)
        ax_h.scatter(
            x[ok], hc, c=levels[ok], cmap=cmap, norm=norm, marker=marker, s=30, ec="0.2", lw=0.5, zorder=2
        )
        h_top = max(h_top, hc.max())
    ax_h.set_yscale("log")
    # a decade of headroom above the largest value for the legend
    ax_h.set_ylim(0.7 * H_FLOOR, 10.0 * max(h_top, 10 * H_FLOOR))
    ax_h.set_xlim(0, 1.03)
    ax_h.grid(True, which="major", lw=0.3, alpha=0.5)
    ax_h.set_xlabel("u / u_max")
    ax_h.set_ylabel("harmonic distortion")
    ax_h.set_title("harmonic distortion of the resonant cycle", fontsize=9)
    if h_top > 0:
        handles = [
            Line2D([], [], color="0.25", ls="-", marker="o", mfc="w", label="H2/H1 = |U2|/|U1|"),
            Line2D([], [], color="0.25", ls="--", marker="s", mfc="w", label="H3/H1 = |U3|/|U1|"),
        ]
        ax_h.legend(handles=handles, fontsize=8, loc="upper right", ncol=2, framealpha=0.8)
    else:
        ax_h.text(0.5, 0.5, "no harmonic distortion", ha="center", va="center", transform=ax_h.transAxes)
    cb = fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=[ax_fs, ax_h], shrink=0.6, pad=0.02, aspect=30)
    cb.set_label("force level (0 = smallest)", fontsize=8)
    cb.ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    cb.ax.tick_params(labelsize=7)
    cb.ax.minorticks_off()


def linearity_figure(linearity_df: pd.DataFrame, model_id: str, path) -> Path:
    """Linearity plot of ``model_id`` with its force-state map and harmonic distortion
    (see module docstring; the last two only where the table has them)."""
    d = linearity_df[linearity_df["model"].astype(str) == model_id]
    if d.empty:
        raise ValueError(f"no linearity rows for model {model_id!r}")
    pts = fx.curve_points(d)
    # designs ordered by force range (low forces first)
    dd = fx.with_design(d).assign(design=lambda t: t["design"].astype(str))
    lp = np.log(pd.to_numeric(dd["p_amp"], errors="coerce").where(lambda v: v > 0))
    designs = list(lp.groupby(dd["design"]).median().sort_values(na_position="last").index)
    nc = len(designs)
    rep = representative_time_curve(pts, designs)
    if rep is None:
        fig = Figure(figsize=(4.4 * nc + 0.6, 7.2), layout="constrained")
        axs = fig.subplots(2, nc, squeeze=False, sharex="col")
    else:
        fig = Figure(figsize=(3.8 * (nc + 1) + 1.2, 7.2), layout="constrained")
        gs = fig.add_gridspec(2, nc + 1)
        axs = np.empty((2, nc), dtype=object)
        for j in range(nc):
            axs[0, j] = fig.add_subplot(gs[0, j])
            axs[1, j] = fig.add_subplot(gs[1, j], sharex=axs[0, j])
        _force_state_panels(fig, fig.add_subplot(gs[0, nc]), fig.add_subplot(gs[1, nc]), *rep)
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


def technique_figure(summary_df: pd.DataFrame, path) -> Path:
    """Identifiability per model and technique (``results/figures/techniques.png``).

    ``summary_df``: ``technique_tables.summary_table``. One panel per method:
    rows the model ids (family order), columns the techniques; the colour is
    the lower bound of the label's recall interval, a dot marks 'possible',
    grey cells the techniques the method does not record.
    """
    from .learn import techniques
    from .learn.technique_tables import NOT_AVAILABLE

    methods = sorted(summary_df["method"].astype(str).unique())
    ts = [t for t in techniques.TECHNIQUES if t in set(summary_df["technique"])]
    labels = label_order(summary_df["model"].astype(str).unique())
    fig = Figure(
        figsize=(3.0 + 1.6 * len(methods) * len(ts) / 5 + 1.0, 1.6 + 0.16 * len(labels)), layout="constrained"
    )
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(methods), sharey=True, squeeze=False)[0]
    im = None
    for ax, m in zip(axes, methods, strict=True):
        d = summary_df[summary_df["method"].astype(str) == m].set_index(["model", "technique"])
        lo = np.full((len(labels), len(ts)), np.nan)
        na = np.zeros_like(lo, bool)
        ok = np.zeros_like(lo, bool)
        for i, lab in enumerate(labels):
            for j, t in enumerate(ts):
                if (lab, t) not in d.index:
                    continue
                r = d.loc[(lab, t)]
                na[i, j] = r["verdict"] == NOT_AVAILABLE
                ok[i, j] = r["verdict"] == "possible"
                lo[i, j] = float(r["recall_lo"]) if pd.notna(r["recall_lo"]) else np.nan
        ax.imshow(np.where(na, 1.0, np.nan), cmap="Greys", vmin=0, vmax=4, aspect="auto")
        im = ax.imshow(np.where(na, np.nan, lo), cmap="viridis", vmin=0, vmax=1, aspect="auto")
        yi, xi = np.nonzero(ok)
        ax.scatter(xi, yi, s=12, c="white", edgecolors="black", linewidths=0.5)
        ax.set_xticks(range(len(ts)))
        ax.set_xticklabels(ts, rotation=45, ha="right", fontsize=7)
        ax.set_title(m, fontsize=9)
    axes[0].set_yticks(range(len(labels)))
    axes[0].set_yticklabels(labels, fontsize=6)
    if im is not None:
        cb = fig.colorbar(im, ax=list(axes), fraction=0.04, pad=0.02)
        cb.set_label("recall lower bound", fontsize=7)
    fig.suptitle("Identifiability by technique (dot: possible; grey: not recorded)", fontsize=9)
    return _save(fig, path)
