"""Duplicate noise-free curves, cross-validation groups and labels indistinguishable by construction.

An *experiment* is one ``(model, param_id, design, method)``: its curves are
the sweeps of the method (``hb``: the phase-resonance curve; ``time``: up and
down) over the force levels, as ``features.curve_points`` records them. Its
*fingerprint* is the noise-free normalised plot the features are computed
from: ``ln(p/p_max)``, ``ln(u/u_max)`` and ``ln(f/f_max)`` of every sweep and
level (maxima over the experiment's sweeps, so the up/down disagreement is
part of it) and the swept-sine jump flags; a missing level is a sentinel.

Two experiments of a method with the same layout (sweeps and number of
levels) are **duplicates** when every fingerprint value agrees within
``DUP_TOL`` = 1e-6 (i.e. the normalised values agree to a relative 1e-6,
the jump flags exactly): a tolerance well above the numerical fingerprints
of noise-free data (solver tolerances, rounding) and well below any
measurement noise the study adds. Duplicate sets are the connected
components of that relation (single linkage).

* ``duplicate_table``: per (model, method, design) the number of
  experiments (``n_curves``) and of distinct ones (``n_distinct``).
* ``cv_groups``: parameter sets (model, param_id) joined, per method, when
  any of their experiments are duplicates (across designs and labels): the
  cross-validation groups, so no duplicate set is split between a training
  and a test fold.
* ``equivalence_table``: label A is *indistinguishable by construction*
  from label B (same method) when at least ``share`` (default 0.9) of A's
  experiments have a duplicate among B's; the equivalence classes are the
  connected components of that relation (made symmetric). The rule and its
  threshold are the same for every label.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..study.config import defaults as study_defaults
from .classify import label_order

#: experiment key columns
EXPERIMENT_KEYS = ("model", "stiffness", "damping", "param_id", "design", "method")
#: two fingerprints are duplicates when every value agrees within this (ln of normalised values)
DUP_TOL = 1e-6
#: value of a missing level in a fingerprint (ln of a normalised value is <= 0)
_MISSING = 10.0
#: default share of a label's experiments duplicated in another label for "indistinguishable"
EQUIVALENCE_SHARE = study_defaults()["verdict"]["equivalence_share"]


def fingerprints(linearity_df: pd.DataFrame) -> tuple[pd.DataFrame, list[np.ndarray]]:
    """Noise-free fingerprints of the experiments of a linearity table.

    Returns ``(keys, X)``: ``keys`` one row per experiment (``EXPERIMENT_KEYS``
    as strings, ``layout`` = sweeps and number of levels, ``cid`` = its
    index); ``X[i]`` the fingerprint vector of experiment ``i`` (see the
    module docstring), comparable between experiments of one ``layout``.
    """
    from .features import _Curves

    cur = _Curves(linearity_df)
    k = cur.keys.copy()
    k["_i"] = np.arange(len(k))
    rows, vecs = [], []
    for key, g in k.groupby(list(EXPERIMENT_KEYS), sort=True):
        g = g.sort_values("sweep")
        idx = g["_i"].to_numpy()
        L = int(g["L"].max())
        P, U, F, J = (a[idx, :L] for a in (cur.P, cur.U, cur.F, cur.J))
        with np.errstate(invalid="ignore", divide="ignore"):
            parts = [np.log(a / np.nanmax(a)) if np.isfinite(a).any() else a for a in (P, U, F)]
        v = np.concatenate([np.where(np.isfinite(a), a, _MISSING).ravel() for a in parts])
        v = np.concatenate([v, J.ravel().astype(float)])
        rows.append(dict(zip(EXPERIMENT_KEYS, key), layout=f"{'+'.join(g['sweep'])}/{L}"))
        vecs.append(v)
    keys = pd.DataFrame(rows, columns=list(EXPERIMENT_KEYS) + ["layout"])
    keys["cid"] = np.arange(len(keys))
    return keys, vecs


def duplicate_sets(keys: pd.DataFrame, X: list[np.ndarray], tol: float = DUP_TOL) -> np.ndarray:
    """Duplicate-set id per experiment (connected components, per method and layout)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = len(keys)
    src, dst = [], []
    for _, g in keys.groupby(["method", "layout"], sort=True):
        idx = g["cid"].to_numpy()
        A = np.stack([X[i] for i in idx])
        s = A.sum(axis=1)  # |s_i - s_j| <= d * tol for duplicates: a sorted window prefilter
        order = np.argsort(s, kind="stable")
        ss, As = s[order], A[order]
        hi = np.searchsorted(ss, ss + A.shape[1] * tol * (1 + 1e-9), side="right")
        for a in range(len(order)):
            if hi[a] <= a + 1:
                continue
            close = np.max(np.abs(As[a + 1 : hi[a]] - As[a]), axis=1) <= tol
            for b in np.flatnonzero(close) + a + 1:
                src.append(idx[order[a]])
                dst.append(idx[order[b]])
    g = coo_matrix((np.ones(len(src)), (src, dst)), shape=(n, n))
    _, lab = connected_components(g, directed=False)
    return lab.astype(np.int64)


def analyse(linearity_df: pd.DataFrame, tol: float = DUP_TOL) -> pd.DataFrame:
    """Experiments with their duplicate set: ``fingerprints`` keys plus ``dup_set``."""
    keys, X = fingerprints(linearity_df)
    keys["dup_set"] = duplicate_sets(keys, X, tol) if len(keys) else np.zeros(0, np.int64)
    return keys


def duplicate_table(exp: pd.DataFrame) -> pd.DataFrame:
    """Per (model, method, design): experiments ``n_curves`` and distinct noise-free ones ``n_distinct``."""
    t = (
        exp.groupby(["model", "method", "design"], sort=True)
        .agg(n_curves=("cid", "size"), n_distinct=("dup_set", "nunique"))
        .reset_index()
    )
    return _label_sorted(t)


def cv_groups(exp: pd.DataFrame) -> pd.DataFrame:
    """CV group per (method, model, param_id): parameter sets joined by duplicate experiments.

    Columns ``method``, ``model``, ``param_id``, ``cv_group`` (str
    ``'<method>:<n>'``, the smallest ``param_id`` key of the group for
    readability is not used: ``n`` is the component index).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    out = []
    for method, d in exp.groupby("method", sort=True):
        node = d["model"] + "/" + d["param_id"]
        nodes, ni = np.unique(node.to_numpy(), return_inverse=True)
        _, si = np.unique(d["dup_set"].to_numpy(), return_inverse=True)
        # bipartite graph param sets -- duplicate sets; components = groups
        n, m = len(nodes), si.max() + 1
        g = coo_matrix((np.ones(len(d)), (ni, n + si)), shape=(n + m, n + m))
        _, lab = connected_components(g, directed=False)
        first = d.drop_duplicates(["model", "param_id"]).assign(_n=lambda x: x["model"] + "/" + x["param_id"])
        pos = {v: i for i, v in enumerate(nodes)}
        comp = np.array([lab[pos[v]] for v in first["_n"]])
        _, comp = np.unique(comp, return_inverse=True)
        out.append(
            pd.DataFrame(
                {
                    "method": method,
                    "model": first["model"].to_numpy(),
                    "param_id": first["param_id"].to_numpy(),
                    "cv_group": [f"{method}:{c}" for c in comp],
                }
            )
        )
    if not out:
        return pd.DataFrame(columns=["method", "model", "param_id", "cv_group"])
    return pd.concat(out, ignore_index=True)


def duplicated_share(exp: pd.DataFrame, method: str) -> pd.DataFrame:
    """Matrix (index label A, columns label B): share of A's experiments with a duplicate among B's."""
    d = exp[exp["method"] == method]
    labels = label_order(d["model"].unique())
    has = {b: set(d.loc[d["model"] == b, "dup_set"]) for b in labels}
    M = pd.DataFrame(0.0, index=labels, columns=labels)
    for a in labels:
        sa = d.loc[d["model"] == a, "dup_set"].to_numpy()
        for b in labels:
            if b == a:
                # within A: share of A's experiments duplicated by another of A's
                cnt = pd.Series(sa).map(pd.Series(sa).value_counts())
                M.loc[a, b] = float(np.mean(cnt.to_numpy() > 1)) if len(sa) else np.nan
            else:
                M.loc[a, b] = float(np.mean([s in has[b] for s in sa])) if len(sa) else np.nan
    return M


def equivalence_table(exp: pd.DataFrame, share: float = EQUIVALENCE_SHARE) -> pd.DataFrame:
    """Equivalence classes of labels per method (see the module docstring).

    Columns: ``method``, ``label``, ``equivalence_class`` (the first member in
    family order, ``classify.label_order``), ``members`` (';'-separated),
    ``indistinguishable_from`` (labels B with share(A in B) >= ``share``,
    ';'-separated), ``evidence`` ('B: 100 %; ...' the share of A's
    experiments duplicated in each other member B), ``duplicated_share``
    (largest share of A's experiments duplicated in one other member; NaN
    for a class of one).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    rows = []
    for method in sorted(exp["method"].unique()):
        M = duplicated_share(exp, method)
        labels = list(M.index)
        n = len(labels)
        A = M.to_numpy() >= share - 1e-12
        np.fill_diagonal(A, False)
        _, lab = connected_components(coo_matrix(A.astype(float)), directed=False)
        for i, a in enumerate(labels):
            members = [labels[j] for j in range(n) if lab[j] == lab[i]]
            others = [b for b in members if b != a]
            rows.append(
                {
                    "method": method,
                    "label": a,
                    "equivalence_class": members[0],
                    "members": ";".join(members),
                    "indistinguishable_from": ";".join(labels[j] for j in np.flatnonzero(A[i])),
                    "evidence": "; ".join(f"{b}: {100 * M.loc[a, b]:.0f} %" for b in others),
                    "duplicated_share": max((M.loc[a, b] for b in others), default=np.nan),
                }
            )
    return pd.DataFrame(
        rows,
        columns=[
            "method",
            "label",
            "equivalence_class",
            "members",
            "indistinguishable_from",
            "evidence",
            "duplicated_share",
        ],
    )


def _label_sorted(t: pd.DataFrame, col: str = "model") -> pd.DataFrame:
    pos = {m: i for i, m in enumerate(label_order(t[col].unique()))}
    return (
        t.assign(_o=t[col].map(pos))
        .sort_values(["_o", "method", "design"], kind="mergesort")
        .drop(columns="_o")
        .reset_index(drop=True)
    )
