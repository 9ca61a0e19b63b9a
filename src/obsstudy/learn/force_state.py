"""Force-state (restoring-force) maps from one resonant cycle, as a tester draws them.

Masri and Caughey's restoring-force surface r(u, v) = p - m a is sampled, per
force level, by the swept sine's force-state snapshot (``fs_u``, ``fs_v``,
``fs_r``: 32 points of the resonant cycle, docs/data.md). This module cuts
the two classic sections of the map from one cycle:

* the **stiffness section** r_s(x) at x = (u - u_c) / A (u_c, A: centre and
  half-range of the cycle's u): the mean of the cycle's two branches v > 0
  and v < 0 at the same u, in which an odd damping force cancels (the
  section "at v ~ 0" of the surface, over the whole stroke);
* the **damping section** r_d(y) at y = v / V (V = max |v|): what remains of
  r after the stiffness section, r - r_s(x), as a function of v (the mean of
  the branches u > u_c and u < u_c; the section "at u ~ 0").

**Normalisation.** Both are divided by the secant stiffness force
R = (r_s(0.75) - r_s(-0.75)) / 1.5 (force per unit x): the sections are
dimensionless and do not depend on the scale of force or displacement. The
mass enters through r = p - m a; a tester takes it from the low-level linear
identification. With a mass m + dm the tester's restoring force is
r' = p - (m + dm) a = (1 + dm/m) r - (dm/m) p: R scales by 1 + dm/m, which the
normalisation removes, and the sections change only through the sections of
the excitation p, which are small at phase resonance (p is in phase with v,
so its stiffness section vanishes). The study's features are the stiffness
section's departures from its chord and the damping section's odd part
(``learn.techniques``); tests/test_force_state.py measures the mass effect.

All functions work on batches: arrays (n, P) are n cycles of P phase points.
"""

from __future__ import annotations

import numpy as np

#: points x = (u - u_c) / A (stiffness section) and y = v / V (damping section)
#: where the sections are evaluated
SECTION_X = (-0.75, -0.5, -0.25, 0.0, 0.25, 0.5, 0.75)
SECTION_Y = (-0.75, -0.5, -0.25, 0.0, 0.25, 0.5, 0.75)
#: end of the sections used for the secant normalisation
SECANT_END = 0.75
#: grid on which the stiffness section is tabulated before it is removed from r
_FINE_X = np.linspace(-1.0, 1.0, 41)


def _interp(x, y, mask, targets) -> np.ndarray:
    """Linear interpolation (extrapolation at the ends) of y(x) over the masked points of each row.

    ``x``, ``y``, ``mask``: (n, P); ``targets``: (T,) common to all rows or
    (n, T); returns (n, T), NaN where a row has fewer than 2 masked points.
    """
    if np.shape(x)[1] < 2:
        return np.full((len(x), np.shape(targets)[-1]), np.nan)
    xm = np.where(mask, x, np.inf)
    order = np.argsort(xm, axis=1, kind="stable")
    xs = np.take_along_axis(xm, order, axis=1)
    ys = np.take_along_axis(np.where(mask, y, np.nan), order, axis=1)
    k = mask.sum(axis=1)
    t = np.broadcast_to(np.asarray(targets, float), (len(xs), np.shape(targets)[-1]))
    below = (xs[:, :, None] < t[:, None, :]).sum(axis=1)  # (n, T)
    i1 = np.clip(below, 1, np.maximum(k - 1, 1)[:, None])
    i0 = i1 - 1
    x0 = np.take_along_axis(xs, i0, axis=1)
    x1 = np.take_along_axis(xs, i1, axis=1)
    y0 = np.take_along_axis(ys, i0, axis=1)
    y1 = np.take_along_axis(ys, i1, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        w = np.where(x1 > x0, (t - x0) / (x1 - x0), 0.5)
        out = y0 + w * (y1 - y0)
    return np.where((k >= 2)[:, None], out, np.nan)


def sections(u, v, r, x=SECTION_X, y=SECTION_Y):
    """Normalised stiffness and damping sections of cycles (n, P) of u [m], v [m/s], r [N].

    Returns ``(s, d, R)``: ``s`` (n, len(x)) = r_s(x) / R and ``d`` (n, len(y))
    = r_d(y) / R (dimensionless, module docstring), ``R`` (n,) the secant
    stiffness force [N]. For a linear spring k and damper c in harmonic
    motion u = u_c + A sin: s(x) = x + k u_c / R (R = k A) and d(y) = c V y / R.
    Rows with non-finite points or no motion give NaN.
    """
    u, v, r = (np.asarray(a, float) for a in (u, v, r))
    uc = 0.5 * (u.max(axis=1) + u.min(axis=1))
    A = 0.5 * (u.max(axis=1) - u.min(axis=1))
    V = np.abs(v).max(axis=1)
    bad = ~(np.isfinite(u).all(1) & np.isfinite(v).all(1) & np.isfinite(r).all(1) & (A > 0) & (V > 0))
    A1, V1 = np.where(bad, 1.0, A), np.where(bad, 1.0, V)
    xs = (u - uc[:, None]) / A1[:, None]
    ys = v / V1[:, None]
    grid = np.concatenate([np.asarray(x, float), [-SECANT_END, SECANT_END], _FINE_X])
    rs = 0.5 * (_interp(xs, r, v > 0, grid) + _interp(xs, r, v < 0, grid))
    nx = len(x)
    fine = rs[:, nx + 2 :]
    q = r - _interp(np.broadcast_to(_FINE_X, fine.shape), fine, np.isfinite(fine), xs)
    rd = 0.5 * (_interp(ys, q, xs > 0, y) + _interp(ys, q, xs < 0, y))
    with np.errstate(invalid="ignore", divide="ignore"):
        R = (rs[:, nx + 1] - rs[:, nx]) / (2 * SECANT_END)
        s = rs[:, :nx] / R[:, None]
        d = rd / R[:, None]
    bad |= ~(np.isfinite(R) & (np.abs(R) > 0))
    s[bad] = np.nan
    d[bad] = np.nan
    R = np.where(bad, np.nan, R)
    return s, d, R
