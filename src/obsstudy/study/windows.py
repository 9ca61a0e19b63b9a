"""Blind force design: every model's force windows from one rule and one distribution.

A tester does not know the nonlinearity in advance; the study must not
either. With ``forces.rule: blind`` (the default) no force window is chosen
per label: every window of every model id (combinations included) is placed
by one rule, from draws of one distribution, and its position is recorded.

Strength of a linearity plot. Along the model's HB phase-resonance curve
(:func:`obsstudy.physics.hb.backbone`: amplitude A [m], resonance frequency
f_res [Hz] and force p [N]), the *strength* at force p is the sum of the
log-log slopes of the two linearity plots::

    s(p) = |d ln f_res / d ln p| + |d ln (A / p) / d ln p|        [-]

A linear system has s = 0 at every force (its resonance frequency and its
receptance A/p do not move); a cubic spring far above its onset tends to
1/3 + 2/3 = 1; near a fold (a softening spring's largest resonance force) or
a stick limit (Coulomb friction, at its smallest moving force p = 4 Fc/pi)
s grows without bound. The strength is what an engineer reads from the
curvature of the plots, and it is defined for every model without a
per-element formula. The *onset* of a nonlinearity is where s first
reaches the smallest strength a design asks for. Only the branch a
force-controlled test can ride counts: from the smallest force with a
phase resonance up to the first maximum of p(A) (a fold).

Rule (:func:`window`). A window is ``span`` decades of force, and its most
nonlinear end has strength ``s_target``:

* if the plot starts linear (s < s_target at the smallest force), the
  window *ends* at the first force p* where s reaches s_target:
  [p* 10^-span, p*] (the stops, cubic and arctan springs, the slipping
  Jenkins element: the window starts in the linear regime, as a test does);
* if it starts stronger (s >= s_target at the smallest force: a stick limit,
  a clearance's first contact), the window *starts* at the first force p*
  where s falls below s_target: [p*, p* 10^span] (if it never does before
  its weakest point, e.g. friction on a hardening spring, p* is that point);
* a window is clipped at the fold (the largest resonance force of the
  branch, x (1 - ``FOLD_MARGIN``)): physics, not a choice per label;
* if s never reaches s_target, the window ends at the model's strongest
  point (e.g. piecewise linear stops, whose strength peaks just above
  contact), and if s is zero everywhere (linear; bilinear, whose plots are
  exactly linear) at the reference force p_ref (the HB force at the model's
  characteristic amplitude u_ref): the window's place does not matter then.

Draws (:func:`draw`). Per design and draw index: ``s_target`` log-uniform
in the design's strength range (``forces.designs``, e.g. ``onset: [0.02,
0.15]``) and ``span`` uniform in ``forces.span`` decades, from a generator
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

#: strength [-] below which a plot counts as exactly linear (round-off of the HB curve)
STRENGTH_LINEAR = 1e-9

#: grid step in ln p [-] of the strength (40 points per decade of force)
STEP = math.log(10.0) / 40

#: a window ends this fraction below the fold's force (the branch's largest resonance force)
FOLD_MARGIN = 0.02


#: half-step in ln A [-] of the central differences of the exact strength
_H = 1e-5


@dataclass(frozen=True)
class Strength:
    """The reachable HB branch of a model: force p [N] ascending, strength s [-] (same shape)
    on a uniform grid in ln p, with the amplitude A [m] there; ``model``/``with_bias`` let
    :func:`window` refine a crossing on the HB curve itself."""

    p: np.ndarray
    s: np.ndarray
    folds: bool = False
    A: np.ndarray | None = None
    model: Model | None = None
    with_bias: bool = True

    @property
    def p_fold(self) -> float:
        """Largest resonance force of the branch [N] (inf if the branch ends without a fold)."""
        return float(self.p[-1]) if self.folds else math.inf

    def exact(self, ln_a: float) -> tuple[float, float]:
        """(s, p) at amplitude exp(ln_a) [m] from HB directly (central differences in ln A)."""
        a = np.exp(np.array([ln_a - _H, ln_a, ln_a + _H]))
        r = hb.phase_resonance(self.model, a, with_bias=self.with_bias)
        lf, lp = np.log(r["f_res"]), np.log(r["p_amp"])
        dlf, dlp = (lf[2] - lf[0]) / (2 * _H), (lp[2] - lp[0]) / (2 * _H)
        return float(abs(dlf / dlp) + abs((1.0 - dlp) / dlp)), float(r["p_amp"][1])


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
    return Strength(np.exp(xs), s, folds, a_grid, model, with_bias)


@dataclass(frozen=True)
class Window:
    """One force window: p_lo, p_hi [N]; s_max [-]: HB strength at its most nonlinear end."""

    p_lo: float
    p_hi: float
    s_max: float

    @property
    def span(self) -> float:
        """Decades of force the window covers [-]."""
        return math.log10(self.p_hi / self.p_lo)


def _crossing(st: Strength, i: int, level: float) -> float:
    """Force [N] between grid points i-1 and i where s crosses ``level``.

    Refined on the HB curve itself (Brent in ln A, the exact strength of
    :meth:`Strength.exact`), so that two models with the same normalised
    curve get the same window to round-off, whatever their HB sampling;
    interpolated in ln p where the exact strength does not bracket the level.
    """
    p, s = st.p, st.s
    s0, s1 = s[i - 1], s[i]
    t = 0.0 if s1 == s0 else min(max((level - s0) / (s1 - s0), 0.0), 1.0)
    guess = float(math.exp((1 - t) * math.log(p[i - 1]) + t * math.log(p[i])))
    if st.model is None or st.A is None:
        return guess
    from scipy.optimize import brentq

    lo, hi = max(i - 2, 0), min(i + 1, p.size - 1)
    a, b = math.log(st.A[lo]), math.log(st.A[hi])

    def g(x):
        return st.exact(x)[0] - level

    try:
        ga, gb = g(a), g(b)
        if not (np.isfinite(ga) and np.isfinite(gb)) or ga * gb > 0:
            return guess
        x = brentq(g, a, b, xtol=1e-13, rtol=1e-13)
    except (ValueError, FloatingPointError):
        return guess
    return st.exact(x)[1]


def _s_at(st: Strength, lo: float, hi: float) -> float:
    inside = (st.p >= lo) & (st.p <= hi)
    ends = np.interp(np.log([lo, hi]), np.log(st.p), st.s)
    return float(max(np.max(st.s[inside], initial=0.0), ends.max()))


def window(st: Strength, s_target: float, span: float, p_ref: float) -> Window:
    """The window of ``span`` decades whose most nonlinear end has strength ``s_target``."""
    if st.p.size == 0:
        hi = p_ref
        lo = hi * 10.0**-span
    elif not np.max(st.s) >= s_target:  # never that strong: end at its strongest point
        hi = float(st.p[int(np.argmax(st.s))]) if np.max(st.s) > STRENGTH_LINEAR else p_ref
        lo = hi * 10.0**-span
    elif st.s[0] < s_target:
        i = int(np.argmax(st.s >= s_target))
        hi = _crossing(st, i, s_target)
        lo = hi * 10.0**-span
    else:
        # falling strength: first force below s_target before the weakest point
        weakest = int(np.argmin(st.s))
        below = st.s[: weakest + 1] < s_target
        if below.any():
            lo = _crossing(st, int(np.argmax(below)), s_target)
        else:
            lo = float(st.p[weakest])
        hi = lo * 10.0**span
    if math.isfinite(st.p_fold):
        cap = st.p_fold * (1.0 - FOLD_MARGIN)
        hi = min(hi, cap)
        lo = min(lo, hi * 10.0**-0.1)  # never less than a tenth of a decade
    s_max = _s_at(st, lo, hi) if st.p.size else 0.0
    return Window(float(lo), float(hi), s_max)


def rng(seed: int, design: str, draw_index: int) -> np.random.Generator:
    """The generator of one window draw; it knows nothing of the model (a paired design)."""
    return np.random.default_rng([int(seed), zlib.crc32(design.encode()), int(draw_index)])


def draw(
    gen: np.random.Generator, strength_range: tuple[float, float], span_range: tuple[float, float]
) -> tuple[float, float]:
    """(s_target log-uniform in strength_range [-], span uniform in span_range [decades])."""
    a, b = np.log(strength_range)
    s = float(np.exp(gen.uniform(a, b)))
    return s, float(gen.uniform(*span_range))
