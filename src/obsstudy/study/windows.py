"""Blind force design: every model's force windows from one rule and one distribution.

A tester does not know the nonlinearity in advance; the study must not
either. With ``forces.rule: blind`` (the default) no force window is chosen
per label: every window of every model id (combinations included) is placed
by one rule, from draws of one distribution, and its position is recorded.

Strength and departure of a linearity plot. Along the model's HB
phase-resonance curve (:func:`obsstudy.physics.hb.backbone`: amplitude A
[m], resonance frequency f_res [Hz] and force p [N]) the *strength* at force
p is the sum of the log-log slopes of the two linearity plots::

    s(p) = |d ln f_res / d ln p| + |d ln (A / p) / d ln p|        [-]

A linear system has s = 0 at every force (its resonance frequency and its
receptance A/p do not move); a cubic spring tends to 1 far above its onset;
near a fold (a softening spring's largest resonance force) or a stick limit
(Coulomb friction, at its smallest moving force p = 4 Fc/pi) s grows without
bound. What a tester sees across a window [p_lo, p_hi] is how much the two
plots move over it, the window's *departure* from a linear plot::

    D = |ln f_res(p_hi) - ln f_res(p_lo)| + |ln (A/p)(p_hi) - ln (A/p)(p_lo)|

(0 for a linear system, whatever the window; 0.05: f_res and the receptance
change by 5 % together). Both are defined for every model by the same
formula, without a per-element onset. Only the branch a force-controlled
test can ride counts: from the smallest force with a phase resonance up to
the first maximum of p(A) (a fold).

Rule (:func:`window`). A window is ``span`` decades of force with departure
``d_target``, the one nearest the model's linear regime:

* if the plot starts linear (s < ``STARTS_LINEAR`` at the branch's first
  force: the stops, cubic and arctan springs, the Jenkins and Valanis
  elements, quadratic damping), the window's top slides up from there and
  stops at the first force where the departure reaches d_target (the window
  starts in the linear regime, as a test does);
* if it starts strong (a friction element's stick limit, a clearance's
  first contact), the window's bottom slides down from the most linear
  window inside the branch and stops where the departure reaches d_target;
  a model whose most linear window departs by more (friction on a stiffness
  nonlinearity: both ends are nonlinear) gets that most linear window
  (the lowest within ``NEAR_EXTREME`` of the least departure);
* a model whose departure never reaches d_target gets its strongest
  window (the lowest within ``NEAR_EXTREME`` of the largest departure);
  a plot with D = 0 everywhere (linear; bilinear, which is positively
  homogeneous) the window ending at p_ref (the HB force at u_ref): its
  place does not matter;
* a window is clipped at the fold (x (1 - ``FOLD_MARGIN``) of the branch's
  largest resonance force) and keeps at least a tenth of a decade:
  physics, the same rule for every model.

The end of a window is refined on the HB curve itself (Brent on the exact
departure, amplitudes solved from HB at both ends), so that two models
with the same normalised curve get the same window to round-off whatever
their HB sampling (tested: a shifted clearance, 1e-13).

Draws (:func:`draw`). Per design and draw index: ``d_target`` log-uniform
in the design's departure range (``forces.designs``, e.g. ``onset: [0.02,
0.08]``) and ``span`` uniform in ``forces.span`` decades, from a generator
seeded by (``forces.seed``, CRC32 of the design name, draw index) and by
nothing of the model: grid point i of every model uses draw i mod
``forces.draws``. The design is *paired*: every label sees exactly the same
windows (the same multiset of draws, in the same proportion), so a
difference between two labels' plots is physics, and two labels that are
the same system (a shifted clearance; the homogeneous bilinear spring and
the linear one) give duplicate noise-free plots, which the study finds
(:mod:`obsstudy.learn.duplicates`). The rows record the draws and what the
window became (``window_*`` columns, docs/data.md), and the study's leakage
check tests that these cannot tell the labels apart
(:mod:`obsstudy.learn.leakage`).
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass

import numpy as np

from ..physics import hb
from ..physics.models import Model

#: departure [-] below which a plot counts as exactly linear (round-off of the HB curve)
STRENGTH_LINEAR = 1e-9

#: strength [-] at the branch's first force below which the plot starts linear
STARTS_LINEAR = 1e-3

#: grid step in ln p [-] of the strength (40 points per decade of force)
STEP = math.log(10.0) / 40

#: windows within this fraction of the least (most) departure count as the most linear
#: (strongest); the lowest of them is taken
NEAR_EXTREME = 0.1

#: a window ends this fraction below the fold's force (the branch's largest resonance force)
FOLD_MARGIN = 0.02


@dataclass(frozen=True)
class Strength:
    """The reachable HB branch of a model on a uniform grid in ln p: force p [N] ascending,
    strength s [-], amplitude A [m], lf = ln f_res and lr = ln(A/p) (same shape);
    ``model``/``with_bias`` let :func:`window` refine a window on the HB curve itself."""

    p: np.ndarray
    s: np.ndarray
    folds: bool = False
    A: np.ndarray | None = None
    lf: np.ndarray | None = None
    lr: np.ndarray | None = None
    model: Model | None = None
    with_bias: bool = True

    @property
    def p_fold(self) -> float:
        """Largest resonance force of the branch [N] (inf if the branch ends without a fold)."""
        return float(self.p[-1]) if self.folds else math.inf


def strength(model: Model, with_bias: bool = True) -> Strength:
    """The strength s(p) of the model's linearity plots along its reachable HB branch."""
    bb = hb.backbone(model, with_bias=with_bias)
    A, p, f = (np.asarray(bb[k], dtype=float) for k in ("A", "p_amp", "f_res"))
    keep = np.concatenate([[True], np.diff(A) > 1e-12 * A[1:]])  # a length scale inserted twice
    A, p, f = A[keep], p[keep], f[keep]
    ok = np.isfinite(p) & np.isfinite(f) & (p > 0) & (f > 0)
    idx = np.flatnonzero(ok)
    if idx.size < 3:
        return Strength(np.empty(0), np.empty(0))
    # first run of valid points from the first valid one, while p rises
    start = idx[0]
    stop = start + 1
    folds = False
    while stop < p.size and ok[stop]:
        if not p[stop] > p[stop - 1]:
            folds = True
            break
        stop += 1
    sel = slice(start, stop)
    A, p, f = A[sel], p[sel], f[sel]
    if p.size < 3:
        return Strength(np.empty(0), np.empty(0))
    # slopes on a uniform grid in ln p (the backbone's own points crowd at its
    # length scales and extrema, where one-sided differences would be noise)
    x = np.log(p)
    n = max(int(math.ceil((x[-1] - x[0]) / STEP)) + 1, 3)
    xs = np.linspace(x[0], x[-1], n)
    lf, lr = np.interp(xs, x, np.log(f)), np.interp(xs, x, np.log(A / p))
    s = np.abs(np.gradient(lf, xs)) + np.abs(np.gradient(lr, xs))
    a_grid = np.exp(np.interp(xs, x, np.log(A)))
    a_grid[0], a_grid[-1] = A[0], A[-1]  # the branch's own end points
    return Strength(np.exp(xs), s, folds, a_grid, lf, lr, model, with_bias)


@dataclass(frozen=True)
class Window:
    """One force window: p_lo, p_hi [N]; departure [-]: how much its plots change across it."""

    p_lo: float
    p_hi: float
    departure: float

    @property
    def span(self) -> float:
        """Decades of force the window covers [-]."""
        return math.log10(self.p_hi / self.p_lo)


def _plot_at(st: Strength, ln_p: float) -> tuple[float, float]:
    """(ln f_res, ln(A/p)) of the HB branch at force exp(ln_p) [N], from HB itself.

    Below the branch's first force: its first point (a linear start, or a
    stick limit / first contact below which the plot does not move); above
    its last: its last point.
    """
    p = math.exp(ln_p)
    if p <= st.p[0] or p >= st.p[-1]:
        a = float(st.A[0] if p <= st.p[0] else st.A[-1])
    else:
        roots = [r for r in hb.amplitudes_at_force(st.model, p, st.with_bias) if st.A[0] <= r <= st.A[-1]]
        if not roots:
            return float(np.interp(ln_p, np.log(st.p), st.lf)), float(np.interp(ln_p, np.log(st.p), st.lr))
        a = roots[0]
    r = hb.phase_resonance(st.model, np.array([a]), with_bias=st.with_bias)
    return float(np.log(r["f_res"][0])), float(np.log(a / r["p_amp"][0]))


def _departure_exact(st: Strength, ln_lo: float, ln_hi: float) -> float:
    f0, r0 = _plot_at(st, ln_lo)
    f1, r1 = _plot_at(st, ln_hi)
    return abs(f1 - f0) + abs(r1 - r0)


def departure(st: Strength, p_lo, p_hi) -> np.ndarray:
    """Departure [-] of the plots across windows [p_lo, p_hi] [N] (arrays), on the strength grid:
    D = |ln f_res(p_hi) - ln f_res(p_lo)| + |ln (A/p)(p_hi) - ln (A/p)(p_lo)|."""
    x = np.log(st.p)
    lo, hi = np.log(np.asarray(p_lo, float)), np.log(np.asarray(p_hi, float))
    return np.abs(np.interp(hi, x, st.lf) - np.interp(lo, x, st.lf)) + np.abs(
        np.interp(hi, x, st.lr) - np.interp(lo, x, st.lr)
    )


def _refine(st: Strength, x0: float, x1: float, target: float, width: float, top: bool) -> float:
    """ln p in [x0, x1] of the window end (``top``: its upper end) whose exact departure over
    ``width`` (ln p) equals ``target`` (Brent); the bracket's midpoint if it does not bracket."""
    from scipy.optimize import brentq

    def g(x):
        lo, hi = (x - width, x) if top else (x, x + width)
        return _departure_exact(st, lo, hi) - target

    try:
        g0, g1 = g(x0), g(x1)
        if np.isfinite(g0) and np.isfinite(g1) and g0 * g1 <= 0:
            return float(brentq(g, x0, x1, xtol=1e-12, rtol=1e-13))
    except (ValueError, FloatingPointError):
        pass
    return 0.5 * (x0 + x1)


def window(st: Strength, d_target: float, span: float, p_ref: float) -> Window:
    """The window of ``span`` decades nearest the linear regime across which the plots
    depart by ``d_target`` (see module doc)."""
    width = span * math.log(10.0)
    if st.p.size == 0:
        x_hi = math.log(p_ref)
        x_lo = x_hi - width
    else:
        x = np.log(st.p)
        if st.s[0] < STARTS_LINEAR:  # rising: slide the window's top up from the start
            d = departure(st, np.exp(x - width), st.p)
            hit = np.flatnonzero(d >= d_target)
            if hit.size:
                i = int(hit[0])
                x_hi = _refine(st, x[max(i - 1, 0)], x[i], d_target, width, top=True) if i else x[0]
            elif d.max() > STRENGTH_LINEAR:  # never that strong: its (first) strongest window
                x_hi = float(x[int(np.argmax(d >= (1 - NEAR_EXTREME) * d.max()))])
            else:  # exactly linear plots: the place does not matter
                x_hi = math.log(p_ref)
            x_lo = x_hi - width
        else:  # starts strong: windows inside the branch, down from the most linear one
            n_fit = int(np.searchsorted(x, x[-1] - width, side="right"))
            if n_fit == 0:  # the branch is shorter than the window
                x_lo = float(x[0])
            else:
                d = departure(st, st.p[:n_fit], np.exp(x[:n_fit] + width))
                # the most linear window; of nearly equal ones the lowest (a plot that never
                # turns linear, e.g. a clearance with quadratic damping, would drift to the
                # end of the HB range)
                k = int(np.argmax(d <= (1 + NEAR_EXTREME) * d.min()))
                hit = np.flatnonzero(d[: k + 1] >= d_target)
                if d[k] >= d_target or not hit.size:  # never that linear (or never that strong)
                    x_lo = float(x[k] if d[k] >= d_target else x[0])
                else:
                    i = int(hit[-1])
                    x_lo = _refine(st, x[i], x[i + 1], d_target, width, top=False)
            x_hi = x_lo + width
        if math.isfinite(st.p_fold):
            cap = math.log(st.p_fold * (1.0 - FOLD_MARGIN))
            if x_hi > cap:
                x_hi = cap
                x_lo = min(x_lo, x_hi - 0.1 * math.log(10.0))  # at least a tenth of a decade
    p_lo, p_hi = math.exp(x_lo), math.exp(x_hi)
    dep = float(departure(st, p_lo, p_hi)) if st.p.size else 0.0
    return Window(p_lo, p_hi, dep)


def rng(seed: int, design: str, draw_index: int) -> np.random.Generator:
    """The generator of one window draw; it knows nothing of the model (a paired design)."""
    return np.random.default_rng([int(seed), zlib.crc32(design.encode()), int(draw_index)])


def draw(
    gen: np.random.Generator, departure_range: tuple[float, float], span_range: tuple[float, float]
) -> tuple[float, float]:
    """(d_target log-uniform in departure_range [-], span uniform in span_range [decades])."""
    a, b = np.log(departure_range)
    s = float(np.exp(gen.uniform(a, b)))
    return s, float(gen.uniform(*span_range))
