"""First-order harmonic balance (describing functions) for every model.

The response is assumed harmonic about a mean position,

    u(th) = u0 + A sin th,    th = W t,    velocity v = A W cos th,

and every force element of the model (``Model.kinds``/``Model.pars``, laws
in ``elements.py``; none is re-written here) is replaced by an equivalent
linear spring and dashpot (spec section 3, eqs. 2-3 of the paper):

    keq(A)    = 1/(pi A)   int_0^2pi f_s(u0 + A sin th) sin th d th      [N/m]
    ceq(A, W) = 1/(pi A W) int_0^2pi f_d(A W cos th)    cos th d th      [N s/m]

Hysteretic elements (JENKINS, VALANIS) contribute the sin component of
their force over one converged steady loop to keq and its cos component,
divided by W, to ceq (the loop is rate independent, so that part of ceq
is proportional to 1/W).

Quadrature
----------
Composite Gauss-Legendre (``_N_GL`` nodes per panel) in th on sub-intervals
whose ends are every point where an integrand is not smooth: the reversals
th = -pi/2, pi/2, 3pi/2 (v = 0: Coulomb jump, kink of v|v|, hysteresis
reversal), the stop thresholds (u0 + A sin th = a), the slip onsets of the
exact Jenkins element, and the centre of every arctan (u = 0), where the
integrand is analytic but varies on the scale 1/(beta A). Panels are graded
geometrically (ratio 2) towards the sub-interval ends where needed (arctan,
smooth hysteresis transients), uniform (4 panels) otherwise. On each piece
the integrand is then smooth and the rule is accurate to ~1e-13 relative
(shown in ``tests/test_hb.py`` against the closed forms).

Converged hysteresis loop
-------------------------
The state element has a scalar state z (element force [N]); a cycle starts
at the lower reversal th = -pi/2 (u = u0 - A). The element starts from rest
(z = 0) at u0 (Jenkins) or from its virgin state at u = 0 (Valanis, whose
law is not translation invariant), is moved to u0 - A, and the cycle map
z -> g(z) (state after one full cycle) is iterated with secant acceleration
of g(z) - z = 0, the iterates kept between the element's slip limits (the
loop of Valanis elements contracts only slowly at small amplitude).
The loop is accepted when (a) the secant step or the residual g(z) - z is
below 1e-13 resp. 1e-14 of the loop force scale z_scale = min(F_ref,
k_stick A) (F_ref = Fs or sigma0) and (b) the documented criterion holds:
the maximum change of z over all nodes between two consecutive cycles is
below ``CYCLE_TOL`` = 1e-10 * z_scale (<= 1e-10 Fs); otherwise a
RuntimeWarning is issued and the amplitude gives NaN. The exact Jenkins
map is evaluated at the nodes and is exact (keq, ceq to ~1e-14). So is the
Valanis map (``elements.valanis_map``, eq. 30 integrated in closed form up
to a scalar monotone root): the loop is evaluated at its graded nodes only,
and keq, ceq agree with an independent DOP853 loop to 1e-14 .. 1.3e-9
relative for A = 0.1 .. 1000 relaxation lengths (test tolerance 1e-8). For the smoothed Jenkins law (one
midpoint step per sample) the path between nodes is sub-stepped with steps
graded from 0.005 l after each reversal up to 1 l, l = 0.1 Fs/(k1 s) its
relaxation length; keq, ceq are accurate to ~1e-6.
Below the slip amplitude the exact Jenkins element sticks for ever and
every state is periodic: the loop of the element started from rest at u0
is used (keq = k1, no dissipation).

Bias
----
Asymmetric restoring forces shift the mean position: :func:`bias` solves
``mean_force(A, u0) = 0`` for u0 at each A, see there.

Phase resonance and force roots
-------------------------------
W_r = sqrt(keq/m), f_res = W_r/(2 pi), zeta_eq = ceq(A, W_r)/(2 W_r m),
p_amp = W_r ceq(A, W_r) A (eq. 8 at -m W^2 + keq = 0); NaN where keq <= 0.
:func:`amplitudes_at_forces` finds all roots of p_amp(A) = p in
:func:`amplitude_range` from one cached scan per model.

Units: SI throughout (A, u0 [m]; W [rad/s]; forces [N]; keq [N/m];
ceq [N s/m]; f_res [Hz]).
"""

from __future__ import annotations

import functools
import math
import warnings
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.optimize import minimize_scalar

from . import elements as el
from .models import Model

__all__ = [
    "describing_function",
    "closed_form",
    "mean_force",
    "bias",
    "phase_resonance",
    "amplitudes_at_force",
    "amplitudes_at_forces",
    "amplitude_range",
    "backbone",
    "forced_response",
    "amplitude_peak",
    "loop",
    "length_scales",
    "engagement",
    "clear_cache",
    "CYCLE_TOL",
]

# --------------------------------------------------------------------------
# quadrature
# --------------------------------------------------------------------------

_N_GL = 10
_GL_X, _GL_W = np.polynomial.legendre.leggauss(_N_GL)
_LEVELS_UNIFORM = 2  # panels [0, 1/4, 1/2, 3/4, 1] of each smooth sub-interval
_LEVELS_GRADED = 30  # smallest panel 2^-30 of the sub-interval (arctan, smooth hysteresis)
_CHUNK_NODES = 2_000_000  # nodes evaluated per numba call (memory bound)

_TWO_PI = 2.0 * math.pi
_REVERSALS = (-0.5 * math.pi, 0.5 * math.pi, 1.5 * math.pi)


def _grading(levels: int) -> np.ndarray:
    """Panel edges in [0, 1], halving towards both ends ``levels`` times."""
    left = 0.5 ** np.arange(levels, 0, -1)
    return np.concatenate([[0.0], left, 1.0 - left[-2::-1], [1.0]])


def _rule(breaks: np.ndarray, levels: int) -> tuple[np.ndarray, np.ndarray]:
    """Composite Gauss-Legendre nodes and weights between consecutive ``breaks``.

    breaks: (..., M) sorted along the last axis (zero-length pieces allowed);
    returns nodes and weights of shape (..., (M-1) * panels * _N_GL).
    """
    t = _grading(levels)
    frac = t[:-1, None] + np.diff(t)[:, None] * (0.5 * (_GL_X + 1.0))
    wfrac = np.diff(t)[:, None] * (0.5 * _GL_W)
    a = breaks[..., :-1, None, None]
    length = np.diff(breaks, axis=-1)[..., None, None]
    shape = breaks.shape[:-1] + (-1,)
    return (a + length * frac).reshape(shape), (length * wfrac).reshape(shape)


def _broadcast(*arrays):
    """Broadcast to a common shape; returns (shape, flattened float arrays)."""
    arrs = np.broadcast_arrays(*[np.asarray(a, dtype=float) for a in arrays])
    return arrs[0].shape, [np.ascontiguousarray(a).ravel() for a in arrs]


# --------------------------------------------------------------------------
# static (elastic) elements: sin component and mean
# --------------------------------------------------------------------------


def _static_breakpoints(model: Model) -> tuple[np.ndarray, bool]:
    """Displacements [m] where a static law is not smooth / varies fastest.

    Stop thresholds a (kinks) and arctan centres u = 0; second value: True
    if graded panels are needed (arctan present).
    """
    pts, graded = [], False
    for kind, p in zip(model.kinds, model.pars):
        if kind in (el.STOP_UP, el.STOP_DOWN):
            pts.append(p[1])
        elif kind == el.ARCTAN:
            pts.append(0.0)
            graded = True
    return np.array(pts, dtype=float), graded


def _theta_breaks(u_pts: np.ndarray, A: np.ndarray, u0: np.ndarray) -> np.ndarray:
    """Sorted th-breakpoints in [-pi/2, 3pi/2] (n, 3 + 2 len(u_pts)).

    Each displacement u_pts crossed by u0 + A sin th adds th = asin r and
    pi - asin r, r = (u - u0)/A; points not crossed add a zero-length piece.
    """
    n = A.size
    base = np.broadcast_to(np.array(_REVERSALS), (n, 3))
    if u_pts.size == 0:
        return np.array(base)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = (u_pts[None, :] - u0[:, None]) / A[:, None]
    inside = np.abs(r) < 1.0
    s = np.arcsin(np.where(inside, r, -1.0))
    s2 = np.where(inside, math.pi - s, _REVERSALS[0])
    return np.sort(np.concatenate([base, s, s2], axis=1), axis=1)


class _Part(NamedTuple):
    """Fourier moments of one force over a cycle (arrays over rows)."""

    s1: np.ndarray  # (1/pi) int f sin th [N]  -> keq contribution s1 / A
    c1: np.ndarray  # (1/pi) int f cos th [N]  -> W ceq contribution c1 / A
    m0: np.ndarray  # (1/2pi) int f [N]        -> mean force
    mabs: np.ndarray  # (1/2pi) int |f| [N]      -> force scale (zero tests)


def _static_part(model: Model, A: np.ndarray, u0: np.ndarray) -> _Part:
    """Moments of the static restoring force along u = u0 + A sin th."""
    n = A.size
    s1, m0, mabs = np.zeros(n), np.zeros(n), np.zeros(n)
    if not np.any(np.isin(model.kinds, el.STATIC_KINDS)):
        return _Part(s1, np.zeros(n), m0, mabs)
    u_pts, graded = _static_breakpoints(model)
    levels = _LEVELS_GRADED if graded else _LEVELS_UNIFORM
    per_row = (2 + 2 * u_pts.size) * (len(_grading(levels)) - 1) * _N_GL
    step = max(1, _CHUNK_NODES // per_row)
    for i in range(0, n, step):
        sl = slice(i, i + step)
        th, w = _rule(_theta_breaks(u_pts, A[sl], u0[sl]), levels)
        u = u0[sl, None] + A[sl, None] * np.sin(th)
        f = el.static_force_array(model.kinds, model.pars, u.ravel()).reshape(u.shape)
        wf = w * f
        s1[sl] = (wf * np.sin(th)).sum(axis=1) / math.pi
        m0[sl] = wf.sum(axis=1) / _TWO_PI
        mabs[sl] = (w * np.abs(f)).sum(axis=1) / _TWO_PI
    return _Part(s1, np.zeros(n), m0, mabs)


# --------------------------------------------------------------------------
# rate (damping) elements
# --------------------------------------------------------------------------

_RATE_TH, _RATE_W = _rule(np.array(_REVERSALS), _LEVELS_UNIFORM)


def _rate_ceq(model: Model, A: np.ndarray, W: np.ndarray) -> np.ndarray:
    """ceq [N s/m] of the rate elements (viscous, quadratic, Coulomb).

    f_d depends on v = V cos th only, V = A W [m/s]; pieces end at v = 0.
    """
    V = A * W
    out = np.full(V.shape, np.nan)
    ok = np.isfinite(V) & (V > 0)
    if not np.any(np.isin(model.kinds, el.RATE_KINDS)):
        out[ok] = 0.0
        return out
    cos = np.cos(_RATE_TH)
    step = max(1, _CHUNK_NODES // _RATE_TH.size)
    idx = np.nonzero(ok)[0]
    for i in range(0, idx.size, step):
        j = idx[i : i + step]
        v = V[j, None] * cos[None, :]
        f = el.rate_force_array(model.kinds, model.pars, v.ravel()).reshape(v.shape)
        out[j] = (f * (_RATE_W * cos)).sum(axis=1) / (math.pi * V[j])
    return out


# --------------------------------------------------------------------------
# hysteretic (state) element: converged loop
# --------------------------------------------------------------------------

CYCLE_TOL = 1e-10  # max change between consecutive cycles / z_scale
_FIXED_POINT_TOL = 1e-14
_STEP_TOL = 1e-13
_PROBE = 1e-4
_MAX_CYCLES = 60
# sub-steps of smooth laws, in units of the relaxation length l
_H0, _H_GROWTH, _H_CAP = 0.005, 0.01, 1.0


@dataclass(frozen=True)
class _State:
    """The (at most one) state element of a model and its scales."""

    kind: int
    p: tuple[float, float, float, float]
    f_ref: float  # force scale [N]: Fs or sigma0
    k_stick: float  # initial (stick) stiffness [N/m]
    ell: float  # relaxation length for sub-stepping [m]; 0 = exact map

    @property
    def exact(self) -> bool:
        return self.ell == 0.0


def _state_element(model: Model) -> _State | None:
    for kind, p in zip(model.kinds, model.pars):
        p4 = tuple(float(x) for x in p)
        if kind == el.JENKINS:
            k1, fs, s = p4[0], p4[1], p4[2]
            # smoothed law: relaxation k1 s / Fs, midpoint rule (2nd order): 10x finer
            ell = 0.0 if s <= 0.0 else 0.1 * fs / (k1 * s)
            return _State(el.JENKINS, p4, fs, k1, ell)
        if kind == el.VALANIS:
            # exact map (elements.valanis_map): evaluated at the nodes only
            return _State(el.VALANIS, p4, p4[2], p4[0], 0.0)
    return None


@functools.lru_cache(maxsize=256)
def _substep_fractions(octave: int) -> np.ndarray:
    """Sub-step positions d/D in (0, 1) for a path of length D = 2^octave l.

    Steps d_{k+1} - d_k = l * min(_H_CAP, _H0 + _H_GROWTH d_k / l) from the
    reversal (geometric growth, then uniform), l the relaxation length. A
    path of length D in (2^(octave-1) l, 2^octave l] uses these fractions, so
    its steps are at most the above and the samples are fixed fractions of D
    within an octave: the path, and with it keq, ceq and the mean force, is a
    smooth function of A and u0 (at octave changes it jumps by the RK4 error,
    ~1e-10 relative).
    """
    total = 2.0**octave
    d_cap = (_H_CAP - _H0) / _H_GROWTH
    k = np.arange(int(math.log1p(_H_GROWTH * min(d_cap, total) / _H0) / math.log1p(_H_GROWTH)) + 2)
    d = _H0 / _H_GROWTH * np.expm1(k * math.log1p(_H_GROWTH))
    d = d[d < min(d_cap, total)]
    if total > d_cap:
        d = np.concatenate([d, np.arange(d_cap, total, _H_CAP)])
    return d[1:] / total


def _octave(length: float, ell: float) -> int:
    """ceil(log2(length / l)): sub-step layouts are fixed within an octave."""
    return max(int(math.ceil(math.log2(length / ell))), -60) if length > 0 else -60


def _merge(s: np.ndarray, frac: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Merge points s[0] + frac (s[-1] - s[0]) into the monotone samples s.

    Returns the fine samples (same direction as s) and the positions of the
    original samples in them.
    """
    fine = np.concatenate([s, s[0] + (s[-1] - s[0]) * frac])
    order = np.argsort(fine, kind="stable")
    if s[-1] < s[0]:
        order = order[::-1]
    pos = np.empty(fine.size, dtype=np.int64)
    pos[order] = np.arange(fine.size)
    return fine[order], pos[: s.size]


class _Layout(NamedTuple):
    """Quadrature nodes of one cycle and the displacement samples of its path."""

    th: np.ndarray  # nodes [rad] in (-pi/2, 3pi/2)
    w: np.ndarray  # weights [rad]
    samples: np.ndarray  # u [m] from u0 - A over u0 + A back to u0 - A
    pos: np.ndarray  # index of each node in samples


class _Cycle(NamedTuple):
    th: np.ndarray
    w: np.ndarray
    z: np.ndarray  # element force at the nodes [N]
    z_end: float  # state at the end of the cycle [N]
    layout: _Layout


def _jenkins_slip_theta(st: _State, A: float, u0: float, z: float, up: bool) -> list[float]:
    """th of slip onset of the exact Jenkins element on a half-cycle (or [])."""
    k1, fs = st.p[0], st.p[1]
    us = (u0 - A) + (fs - z) / k1 if up else (u0 + A) - (z + fs) / k1
    if not (u0 - A) < us < (u0 + A):
        return []
    r = (us - u0) / A
    return [math.asin(r) if up else math.pi - math.asin(r)]


@functools.lru_cache(maxsize=128)
def _smooth_pattern(octave: int | None) -> _Layout:
    """Cycle layout of a smooth law in xi = (u - u0)/A (independent of A, u0, z).

    Graded panels towards the reversals; the path samples are the nodes plus
    the sub-steps of a half-cycle of length 2^octave l (``_substep_fractions``),
    or the nodes only (octave None: exact map).
    """
    th_all, w_all, xi_all, pos_all = [], [], [np.array([-1.0])], []
    n = 1
    frac = np.empty(0) if octave is None else _substep_fractions(octave)
    for (a, b), xa, xb in ((_REVERSALS[:2], -1.0, 1.0), (_REVERSALS[1:], 1.0, -1.0)):
        th, w = _rule(np.array([a, b]), _LEVELS_GRADED)
        xi, pos = _merge(np.concatenate([[xa], np.sin(th), [xb]]), frac)
        th_all.append(th)
        w_all.append(w)
        xi_all.append(xi[1:])
        pos_all.append(n - 1 + pos[1:-1])
        n += xi.size - 1
    out = _Layout(
        np.concatenate(th_all), np.concatenate(w_all), np.concatenate(xi_all), np.concatenate(pos_all)
    )
    for x in out:
        x.flags.writeable = False
    return out


def _layout(model: Model, st: _State, A: float, u0: float, z_b: float) -> _Layout:
    """Nodes and path samples [m] of the cycle starting at the lower reversal in state z_b.

    Smooth laws: graded panels, sub-stepped path (independent of z_b, fixed
    fractions of A within an octave of A / l, so that results are smooth in
    A and u0). Exact Jenkins: the slip onsets (which depend on the reversal
    states) are extra breakpoints; its return map is exact at any samples.
    """
    if st.kind == el.VALANIS or not st.exact:
        pat = _smooth_pattern(None if st.exact else _octave(2.0 * A, st.ell))
        return pat._replace(samples=u0 + A * pat.samples)
    halves = ((True, _REVERSALS[:2], u0 - A, u0 + A), (False, _REVERSALS[1:], u0 + A, u0 - A))
    z = z_b
    th_all, w_all, s_all = [], [], [np.array([u0 - A])]
    for up, (a, b), u_a, u_b in halves:
        breaks = [a] + _jenkins_slip_theta(st, A, u0, z, up) + [b]
        th, w = _rule(np.array(breaks), _LEVELS_UNIFORM)
        th_all.append(th)
        w_all.append(w)
        s_all += [u0 + A * np.sin(th), [u_b]]
        z = float(el.hysteretic_path(model.kinds, model.pars, np.array([u_a, u_b]), z)[-1])
    n_half = th_all[0].size
    pos = np.concatenate([1 + np.arange(n_half), n_half + 2 + np.arange(th_all[1].size)])
    return _Layout(np.concatenate(th_all), np.concatenate(w_all), np.concatenate(s_all), pos)


def _path(model: Model, st: _State, s: np.ndarray, z0: float) -> float:
    """Element state [N] after the monotone displacement path s [m] from state z0."""
    if not st.exact:
        s, _ = _merge(s, _substep_fractions(_octave(abs(s[-1] - s[0]), st.ell)))
    return float(el.hysteretic_path(model.kinds, model.pars, s, z0)[-1])


def _cycle(
    model: Model, st: _State, A: float, u0: float, z_b: float, layout: _Layout | None = None
) -> _Cycle:
    """One cycle from the lower reversal (u0 - A, state z_b) back to it."""
    if layout is None:
        layout = _layout(model, st, A, u0, z_b)
    z = el.hysteretic_path(model.kinds, model.pars, layout.samples, z_b)
    return _Cycle(layout.th, layout.w, z[layout.pos], float(z[-1]), layout)


def loop(model: Model, A: float, u0: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Converged steady loop of the state element at u = u0 + A sin th.

    Returns (th [rad], quadrature weights [rad], element force z(th) [N])
    for th in (-pi/2, 3pi/2); zero force for models without a state element.
    See the module doc for the convergence criterion.
    """
    st = _state_element(model)
    if st is None:
        th, w = _rule(np.array(_REVERSALS), _LEVELS_UNIFORM)
        return th, w, np.zeros_like(th)
    c = _steady_loop(model, st, float(A), float(u0))
    return c.th, c.w, c.z


def _state_band(st: _State, u: float) -> tuple[float, float]:
    """Reachable element forces [N] at displacement u [m]: between the slip
    limits (Jenkins: +-Fs; Valanis: the slip lines Et u +- sigma0 (1 - Et/E0))."""
    if st.kind == el.JENKINS:
        return -st.f_ref, st.f_ref
    e0, et, sig0 = st.p[0], st.p[1], st.p[2]
    half = sig0 * (1.0 - et / e0)
    return et * u - half, et * u + half


def _steady_loop(model: Model, st: _State, A: float, u0: float) -> _Cycle:
    """Converged cycle (secant-accelerated fixed point of the cycle map)."""
    scale = min(st.f_ref, st.k_stick * A)
    lo, hi = _state_band(st, u0 - A)
    # Jenkins from rest at u0 (translation invariant); Valanis from its virgin
    # state at u = 0 (F_V = 0 at u0 != 0 can lie beyond its slip lines)
    start = u0 if st.kind == el.JENKINS else 0.0
    z0 = _path(model, st, np.array([start, u0 - A]), 0.0)
    c0 = _cycle(model, st, A, u0, z0)
    jenkins = st.exact and st.kind == el.JENKINS
    shared = None if jenkins else c0.layout  # layout independent of z
    f0 = c0.z_end - z0
    z1, c1, f1 = z0, c0, f0
    if abs(f0) > _FIXED_POINT_TOL * scale:
        z1 = z0 + (f0 if abs(f0) > _PROBE * scale else math.copysign(_PROBE * scale, f0))
        c1 = _cycle(model, st, A, u0, z1, shared)
        f1 = c1.z_end - z1
        for _ in range(_MAX_CYCLES):
            if abs(f1) <= _FIXED_POINT_TOL * scale:
                break
            df = f1 - f0
            step = -f1 * (z1 - z0) / df if df != 0.0 else f1
            if not math.isfinite(step):
                step = f1
            z0, f0 = z1, f1
            z1 = min(max(z1 + step, lo), hi)
            c1 = _cycle(model, st, A, u0, z1, shared)
            f1 = c1.z_end - z1
            if abs(step) <= _STEP_TOL * scale:
                break
    # documented criterion: two consecutive cycles on the same nodes
    nxt = _cycle(model, st, A, u0, c1.z_end, c1.layout)
    change = float(np.max(np.abs(nxt.z - c1.z)))
    if not change <= CYCLE_TOL * scale:
        warnings.warn(
            f"hb: hysteresis loop of {model.id} at A={A:.17g} m, u0={u0:.17g} m not converged "
            f"(cycle change {change:.3g} N > {CYCLE_TOL:g} * {scale:.3g} N)",
            RuntimeWarning,
            stacklevel=3,
        )
        return c1._replace(z=np.full_like(c1.z, np.nan), z_end=math.nan)
    return c1


def _hysteretic_part(model: Model, A: np.ndarray, u0: np.ndarray) -> _Part:
    n = A.size
    out = [np.zeros(n) for _ in range(4)]
    st = _state_element(model)
    if st is None:
        return _Part(*out)
    for i in range(n):
        if not (A[i] > 0 and np.isfinite(A[i]) and np.isfinite(u0[i])):
            for o in out:
                o[i] = np.nan
            continue
        c = _steady_loop(model, st, float(A[i]), float(u0[i]))
        wz = c.w * c.z
        out[0][i] = np.dot(wz, np.sin(c.th)) / math.pi
        out[1][i] = np.dot(wz, np.cos(c.th)) / math.pi
        out[2][i] = wz.sum() / _TWO_PI
        out[3][i] = np.dot(c.w, np.abs(c.z)) / _TWO_PI
    return _Part(*out)


# --------------------------------------------------------------------------
# describing function, mean force
# --------------------------------------------------------------------------


class _Restoring(NamedTuple):
    keq: np.ndarray  # [N/m] static + hysteretic sin component
    wc: np.ndarray  # [N/m] W * ceq of the hysteretic element
    mean: np.ndarray  # [N] cycle mean of the restoring force
    scale: np.ndarray  # [N] cycle mean of |static| + |hysteretic|


def _restoring(model: Model, A: np.ndarray, u0: np.ndarray) -> _Restoring:
    """Restoring-force moments on flat arrays A [m] (> 0) and u0 [m]."""
    bad = ~(np.isfinite(A) & (A > 0) & np.isfinite(u0))
    a = np.where(bad, 1.0, A)
    s, h = _static_part(model, a, u0), _hysteretic_part(model, a, u0)
    with np.errstate(invalid="ignore", divide="ignore"):
        keq = (s.s1 + h.s1) / a
        wc = h.c1 / a
    res = _Restoring(keq, wc, s.m0 + h.m0, s.mabs + h.mabs)
    for x in res:
        x[bad] = np.nan
    return res


def _ceq(model: Model, a: np.ndarray, w: np.ndarray, r: _Restoring) -> np.ndarray:
    """ceq [N s/m] at amplitudes a [m] and frequencies w [rad/s]: the rate elements' and the
    hysteretic element's (W ceq = r.wc, rate independent)."""
    return _rate_ceq(model, a, w) + r.wc / w


def _resonance_w(model: Model, keq: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        return np.where(keq > 0, np.sqrt(np.where(keq > 0, keq, 0.0) / model.m), np.nan)


def describing_function(model: Model, A, W=None, u0=None) -> tuple[np.ndarray, np.ndarray]:
    """Equivalent stiffness keq [N/m] and damping ceq [N s/m] (numerical).

    A: amplitude(s) [m] (> 0); W: circular frequency [rad/s] (broadcast with
    A); ``None`` evaluates ceq at the phase-resonance frequency
    W_r = sqrt(keq/m) of each amplitude (NaN where keq <= 0); u0: mean
    position(s) [m] (default 0; it enters the restoring force only).
    Hysteretic elements: keq from the sin component of the converged loop,
    ceq = cos component / W. Returns arrays of the broadcast shape; NaN for
    A <= 0 or non-finite input.
    """
    shape, (a, w, z) = _broadcast(A, np.nan if W is None else W, 0.0 if u0 is None else u0)
    r = _restoring(model, a, z)
    if W is None:
        w = _resonance_w(model, r.keq)
    with np.errstate(invalid="ignore", divide="ignore"):
        ceq = _ceq(model, a, w, r)
    return r.keq.reshape(shape), ceq.reshape(shape)


def mean_force(model: Model, A, u0) -> np.ndarray:
    """Cycle mean [N] of the restoring force (static + hysteretic) at u = u0 + A sin th.

    (1/2pi) int_0^2pi [f_s(u) + z(u)] d th on the converged loop; A, u0 [m]
    broadcast together.
    """
    shape, (a, z) = _broadcast(A, u0)
    return _restoring(model, a, z).mean.reshape(shape)


# --------------------------------------------------------------------------
# closed forms (per element, u0 = 0)
# --------------------------------------------------------------------------


def engagement(r):
    """One-sided engagement fraction H(r) [-] of the spec (section 3).

    (1/pi)[pi/2 - asin r - r sqrt(1 - r^2)] for |r| < 1, 0 for r >= 1,
    1 for r <= -1: keq of a unit one-sided spring engaged for u > r A.
    """
    r = np.asarray(r, dtype=float)
    rc = np.clip(r, -1.0, 1.0)
    return (0.5 * math.pi - np.arcsin(rc) - rc * np.sqrt(1.0 - rc * rc)) / math.pi


def _jenkins_closed(k1: float, fs: float, A: np.ndarray, W: np.ndarray):
    """Exact Jenkins element, spec eqs. 27-28: (keq [N/m], ceq [N s/m])."""
    x = fs / (k1 * A)
    slip = x < 1.0
    xs = np.where(slip, x, 1.0)
    phi = np.arccos(1.0 - 2.0 * xs)
    keq = np.where(slip, k1 / math.pi * (phi - 0.5 * np.sin(2.0 * phi)), k1)
    ceq = np.where(slip, 4.0 * fs / (math.pi * W * A) * (1.0 - xs), 0.0)
    return keq, ceq


def closed_form(model: Model, A, W) -> tuple[np.ndarray, np.ndarray]:
    """keq [N/m], ceq [N s/m] from per-element closed forms, summed (u0 = 0).

    SPRING k; STOP_UP(dk, a) dk H(a/A); STOP_DOWN(dk, a) dk H(-a/A);
    CUBIC 3/4 knl A^2; ARCTAN 2 alpha beta / (sqrt(1 + beta^2 A^2) + 1)
    (= 2 alpha (sqrt(1 + beta^2 A^2) - 1)/(beta A^2), eq. 19, written without
    cancellation); VISCOUS c; QUADRATIC 8/(3 pi) cnl W A; COULOMB
    4 Fc/(pi W A); exact JENKINS (s = 0) eqs. 27-28. Raises
    NotImplementedError for VALANIS and the smoothed Jenkins element (s > 0).
    A [m] and W [rad/s] broadcast.
    """
    shape, (a, w) = _broadcast(A, W)
    keq, ceq = np.zeros_like(a), np.zeros_like(a)
    with np.errstate(invalid="ignore", divide="ignore"):
        for kind, p in zip(model.kinds, model.pars):
            if kind == el.SPRING:
                keq += p[0]
            elif kind == el.STOP_UP:
                keq += p[0] * engagement(p[1] / a)
            elif kind == el.STOP_DOWN:
                keq += p[0] * engagement(-p[1] / a)
            elif kind == el.CUBIC:
                keq += 0.75 * p[0] * a**2
            elif kind == el.ARCTAN:
                keq += 2.0 * p[0] * p[1] / (np.sqrt(1.0 + (p[1] * a) ** 2) + 1.0)
            elif kind == el.VISCOUS:
                ceq += p[0]
            elif kind == el.QUADRATIC:
                ceq += 8.0 / (3.0 * math.pi) * p[0] * w * a
            elif kind == el.COULOMB:
                ceq += 4.0 * p[0] / (math.pi * w * a)
            elif kind == el.JENKINS and p[2] <= 0.0:
                k, c = _jenkins_closed(p[0], p[1], a, w)
                keq += k
                ceq += c
            else:
                raise NotImplementedError(
                    f"hb.closed_form: no closed form for element {el.KIND_NAMES[int(kind)]!r} "
                    f"(parameters {tuple(p)}) of model {model.id!r}"
                )
    return keq.reshape(shape), ceq.reshape(shape)


# --------------------------------------------------------------------------
# vectorised bracketed root finder (Chandrupatla 1997)
# --------------------------------------------------------------------------


def _bracketed_roots(
    f: Callable[[np.ndarray, np.ndarray], np.ndarray],
    a: np.ndarray,
    b: np.ndarray,
    fa: np.ndarray,
    fb: np.ndarray,
    xatol,
    xrtol: float,
    fatol=0.0,
    maxiter: int = 100,
) -> np.ndarray:
    """Roots of f in [a, b] for many problems at once (fa fb <= 0 required).

    ``f(x, idx)`` evaluates problem ``idx`` at ``x``. Chandrupatla's
    method (bisection safeguarded inverse quadratic interpolation), the same
    as scipy's elementwise ``find_root``; converged when the bracket is
    narrower than xatol + xrtol |x| or |f(x)| <= fatol (the noise floor of
    f; xatol and fatol scalars or per problem). NaN where fa fb > 0.
    """
    x1, f1 = np.array(a, float), np.array(fa, float)
    x2, f2 = np.array(b, float), np.array(fb, float)
    x3, f3 = x2.copy(), f2.copy()
    xatol = np.broadcast_to(np.asarray(xatol, float), x1.shape)
    fatol = np.broadcast_to(np.asarray(fatol, float), x1.shape)
    t = np.full(x1.shape, 0.5)
    out = np.full(x1.shape, np.nan)
    active = np.sign(f1) != np.sign(f2)
    for arr, fv in ((x1, f1), (x2, f2)):
        hit = (np.abs(fv) <= fatol) & np.isnan(out)
        out[hit] = arr[hit]
    active &= np.isnan(out)
    for _ in range(maxiter):
        i = np.nonzero(active)[0]
        if i.size == 0:
            break
        x = x1[i] + t[i] * (x2[i] - x1[i])
        fx = f(x, i)
        same = np.sign(fx) == np.sign(f1[i])
        x3[i] = np.where(same, x1[i], x2[i])
        f3[i] = np.where(same, f1[i], f2[i])
        x2[i] = np.where(same, x2[i], x1[i])
        f2[i] = np.where(same, f2[i], f1[i])
        x1[i], f1[i] = x, fx
        best1 = np.abs(f1[i]) < np.abs(f2[i])
        xm = np.where(best1, x1[i], x2[i])
        fm = np.where(best1, f1[i], f2[i])
        dx = np.abs(x2[i] - x1[i])
        tol = xatol[i] + xrtol * np.abs(xm)
        done = (np.abs(fm) <= fatol[i]) | (dx < tol) | ~np.isfinite(fm)
        out[i[done]] = np.where(np.isfinite(fm[done]), xm[done], np.nan)
        active[i[done]] = False
        k = i[~done]
        if k.size == 0:
            break
        with np.errstate(divide="ignore", invalid="ignore"):
            xi = (x1[k] - x2[k]) / (x3[k] - x2[k])
            ph = (f1[k] - f2[k]) / (f3[k] - f2[k])
            al = (x3[k] - x1[k]) / (x2[k] - x1[k])
            iqi = ((1.0 - np.sqrt(1.0 - xi)) < ph) & (ph < np.sqrt(xi))
            tk = np.where(
                iqi,
                f1[k] / (f1[k] - f2[k]) * f3[k] / (f3[k] - f2[k])
                - al * f1[k] / (f3[k] - f1[k]) * f2[k] / (f2[k] - f3[k]),
                0.5,
            )
        tl = 0.5 * tol[~done] / dx[~done]
        t[k] = np.clip(np.where(np.isfinite(tk), tk, 0.5), tl, 1.0 - tl)
    return out


# --------------------------------------------------------------------------
# bias (mean offset)
# --------------------------------------------------------------------------

_ZERO_TOL = 1e-13  # |mean force| <= _ZERO_TOL * mean|force| counts as zero
_BRACKET_GROWTH, _BRACKET_TRIES = 4.0, 5
_FLAT_PROBE = 1e-3
_BIAS_FTOL = 1e-12  # bias solved to |mean force| <= _BIAS_FTOL * mean|force|


def bias(model: Model, A) -> np.ndarray:
    """Mean position u0 [m] with zero cycle-mean restoring force, per A [m].

    Zeros for symmetric models. Otherwise ``mean_force(A, u0) = 0`` is solved
    per amplitude (vectorised Chandrupatla/Brent-type bracketed solver, to
    |mean force| <= 1e-12 mean|force| or a bracket < 1e-13 A). Bracket: the
    restoring forces of the catalogue are
    non-decreasing with f(u) u >= 0 (and the converged Jenkins loop has zero
    mean, the Valanis loop mean Et u0), so the mean force is non-decreasing
    in u0, <= 0 at u0 = -A (cycle in u <= 0) and >= 0 at u0 = +A: the root
    lies in [-A, 0] if mean_force(A, 0) > 0, else in [0, A] (the bracket is
    widened by x4 up to 5 times if a model violates this; NaN if no sign
    change is found). Where the zero set is an interval (the whole cycle in
    a force-free gap, e.g. off-centre clearance) the point closest to 0 is
    returned, so u0 = 0 whenever the unbiased cycle already has zero mean;
    this makes u0(A) continuous.
    """
    A = np.asarray(A, dtype=float)
    out = np.zeros(A.shape)
    if model.symmetric:
        out[~(np.isfinite(A) & (A > 0))] = np.nan
        return out
    a = A.ravel()
    u = np.zeros_like(a)
    r0 = _restoring(model, a, u)
    u[np.isnan(r0.mean)] = np.nan
    need = np.abs(r0.mean) > _ZERO_TOL * r0.scale
    idx = np.nonzero(need)[0]
    if idx.size:
        u[idx] = _solve_bias(model, a[idx], r0.mean[idx], r0.scale[idx])
    return u.reshape(A.shape)


def _solve_bias(model: Model, a: np.ndarray, m_at_0: np.ndarray, scale: np.ndarray) -> np.ndarray:
    side = -np.sign(m_at_0)  # the root lies on this side of 0
    far = side * a
    f_far = _restoring(model, a, far).mean
    for _ in range(_BRACKET_TRIES):
        bad = np.sign(f_far) == np.sign(m_at_0)
        if not bad.any():
            break
        far[bad] *= _BRACKET_GROWTH
        f_far[bad] = _restoring(model, a[bad], far[bad]).mean

    def fun(x, i):
        return _restoring(model, a[i], x).mean

    root = _bracketed_roots(
        fun, far, np.zeros_like(a), f_far, m_at_0, xatol=1e-13 * a, xrtol=0.0, fatol=_BIAS_FTOL * scale
    )
    if np.any(np.isnan(root)):
        warnings.warn(
            f"hb.bias: no mean-force root for {model.id} at {int(np.isnan(root).sum())} amplitude(s)",
            RuntimeWarning,
            stacklevel=3,
        )
    return _closest_zero(model, a, root)


def _closest_zero(model: Model, a: np.ndarray, root: np.ndarray) -> np.ndarray:
    """Move roots inside a flat zero interval to its end nearest u0 = 0 (bisection).

    A root is in a flat interval if the mean force also vanishes at a point
    1e-3 of the way from the root to 0. Impossible (and not tested) if a
    linear spring k > 0 or a Valanis element (loop mean Et u0) is present.
    """
    for kind, p in zip(model.kinds, model.pars):
        if (kind == el.SPRING and p[0] > 0) or (kind == el.VALANIS and p[1] > 0):
            return root
    probe = np.nan_to_num(root) * (1.0 - _FLAT_PROBE)
    r = _restoring(model, a, probe)
    flat = np.nonzero(np.isfinite(root) & (root != 0) & (np.abs(r.mean) <= _ZERO_TOL * r.scale))[0]
    if flat.size == 0:
        return root
    lo, hi = probe[flat], np.zeros(flat.size)  # lo: zero mean, hi = 0: not zero
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        rm = _restoring(model, a[flat], mid)
        z = np.abs(rm.mean) <= _ZERO_TOL * rm.scale
        lo = np.where(z, mid, lo)
        hi = np.where(z, hi, mid)
        if np.all(np.abs(hi - lo) <= 1e-13 * a[flat]):
            break
    out = root.copy()
    out[flat] = lo
    return out


# --------------------------------------------------------------------------
# phase resonance
# --------------------------------------------------------------------------


def phase_resonance(model: Model, A, with_bias: bool = False) -> dict:
    """HB backbone at amplitudes A [m] (spec section 3, eqs. 5, 6, 8).

    Returns a dict of arrays (shape of A): ``A`` [m], ``u0`` [m] (bias, zeros
    without ``with_bias``), ``keq`` [N/m], ``ceq`` [N s/m] at W_r, ``W_r``
    [rad/s] = sqrt(keq/m), ``f_res`` [Hz] = W_r/2pi, ``zeta_eq`` [-] =
    ceq/(2 W_r m), ``p_amp`` [N] = W_r ceq(A, W_r) A (force amplitude that
    holds phase resonance). All but A, u0, keq are NaN where keq <= 0.
    """
    A = np.asarray(A, dtype=float)
    a = A.ravel()
    u0 = bias(model, a) if with_bias else np.zeros_like(a)
    r = _restoring(model, a, u0)
    wr = _resonance_w(model, r.keq)
    with np.errstate(invalid="ignore", divide="ignore"):
        ceq = _ceq(model, a, wr, r)
        out = {
            "A": a,
            "u0": u0,
            "keq": r.keq,
            "ceq": ceq,
            "W_r": wr,
            "f_res": wr / _TWO_PI,
            "zeta_eq": ceq / (2.0 * wr * model.m),
            "p_amp": wr * ceq * a,
        }
    return {k: np.array(v).reshape(A.shape) for k, v in out.items()}


# --------------------------------------------------------------------------
# frequency response at a fixed force and its slow flow
# --------------------------------------------------------------------------

_FRF_ITERATIONS = 60
_FRF_RTOL = 1e-12
_FRF_BISECTIONS = 80  # fallback where the fixed point has not settled: bracket / 2^80
_DA = 1e-6  # relative amplitude step of the derivatives at fixed W


_BIAS_NODES = 9  # amplitudes at which forced_response solves the bias (a spline between)


def _bias_sampled(model: Model, a: np.ndarray) -> np.ndarray:
    """:func:`bias` at ascending amplitudes a [m]: solved at ``_BIAS_NODES`` of them and
    interpolated by a cubic spline in between (the bias varies slowly with A; each solve is a
    root search over full restoring-force cycles)."""
    if a.size <= _BIAS_NODES:
        return bias(model, a)
    idx = np.unique(np.linspace(0, a.size - 1, _BIAS_NODES).round().astype(int))
    return CubicSpline(a[idx], bias(model, a[idx]))(a)


def _frf_bisect(model: Model, p: float, a: np.ndarray, r: _Restoring, sign: float, lanes):
    """W [rad/s] of the response at amplitudes a [m] on one side of the backbone (sign -1:
    below, +1: above) by bisection, for the ``lanes`` (bool mask) where the fixed-point
    iteration did not settle (near the peak its map can have slope about -1).

    The root of h(W) = (keq - m W^2)^2 + (W ceq)^2 - (p/A)^2 in the side's bracket:
    [W_r, sqrt((keq + p/A)/m)] above, [sqrt(max(keq - p/A, 0)/m), W_r] below (W_r =
    sqrt(keq/m); h >= 0 at the outer end, h(W_r) < 0 where A is reachable). NaN where h has no
    sign change (A above the peak; below the backbone, A smaller than the static response)."""
    m = model.m
    w_r = _resonance_w(model, r.keq)
    with np.errstate(invalid="ignore", divide="ignore"):
        outer = np.sqrt(np.maximum(r.keq + sign * p / a, 0.0) / m)
        outer = np.where(outer > 0, outer, 1e-9 * w_r)  # W -> 0: ceq's hysteretic part is wc / W

        def h(w):
            return (r.keq - m * w**2) ** 2 + (w * _ceq(model, a, w, r)) ** 2 - (p / a) ** 2

        inner = np.where(lanes, w_r, np.nan)
        h_in, h_out = h(inner), h(np.where(lanes, outer, np.nan))
        ok = lanes & (h_in < 0) & (h_out >= 0)
        lo, hi = np.where(ok, inner, np.nan), np.where(ok, outer, np.nan)  # h(lo) < 0 <= h(hi)
        for _ in range(_FRF_BISECTIONS):
            mid = 0.5 * (lo + hi)
            neg = h(mid) < 0
            lo, hi = np.where(neg, mid, lo), np.where(neg, hi, mid)
            if not np.any(np.abs(hi - lo) > _FRF_RTOL * np.abs(hi)):
                break
    return 0.5 * (lo + hi)


def forced_response(model: Model, p: float, A, with_bias: bool = False) -> dict:
    """First-order HB frequency response at the force amplitude p [N], by amplitude.

    For every amplitude A [m] (1-d array, ascending) the two excitation
    frequencies at which the steady response has that amplitude,

        A^2 [(keq(A) - m W^2)^2 + (W ceq(A, W))^2] = p^2,

    below (``lo``) and above (``hi``) the backbone (fixed-point iteration in W,
    bisection in the side's bracket where it has not settled after
    ``_FRF_ITERATIONS``; NaN above the peak, where p is too small for A, or
    where W^2 <= 0), and
    the decay rates of the averaged (slow-flow) equations about each of
    these steady states. With the complex amplitude a of u = Re(a e^{iWt}),
    2 i W m da/dt = p - Z(|a|) a, Z = keq - m W^2 + i W ceq, linearised in
    the radial and tangential perturbation of a:

        J = 1 / (2 W m) [[-W (ceq A)',  -(keq - m W^2)],
                         [(keq A)' - m W^2,  -W ceq]]

    (derivatives in A at fixed W). trace J = -((ceq A)' + ceq) / (2 m),
    det J = d(p^2)/dA / (2 A (2 W m)^2): det J = 0 at a fold of the response
    (saddle-node), det J < 0 on its unstable middle branch. A linear system
    has both rates c / (2 m) = zeta W_n everywhere.

    With ``with_bias`` the mean position is :func:`bias` (solved at a few of the
    amplitudes, a cubic spline between). Returns a dict of arrays (shape of
    A): ``A``; ``W_lo``, ``W_hi`` [rad/s];
    ``rate_lo``, ``rate_hi`` [1/s]: the slowest decay rate -max Re(eig J)
    (negative: unstable); ``det_lo``, ``det_hi`` [1/s^2]: det J.
    """
    a = np.asarray(A, dtype=float).ravel()
    u0 = _bias_sampled(model, a) if with_bias else np.zeros_like(a)
    r = _restoring(model, a, u0)
    m = model.m
    ka, wca = r.keq * a, r.wc * a  # [N]: in-phase and quadrature restoring-force amplitudes
    with np.errstate(invalid="ignore", divide="ignore"):
        dka = np.gradient(ka, a, edge_order=2) if a.size > 2 else np.full_like(a, np.nan)
        dwca = np.gradient(wca, a, edge_order=2) if a.size > 2 else np.full_like(a, np.nan)
    out = {"A": a}
    for side, sign in (("lo", -1.0), ("hi", 1.0)):
        W = _resonance_w(model, r.keq)
        with np.errstate(invalid="ignore", divide="ignore"):
            for _ in range(_FRF_ITERATIONS):
                ceq = _ceq(model, a, W, r)
                disc = (p / a) ** 2 - (W * ceq) ** 2
                w2 = (r.keq + sign * np.sqrt(np.where(disc >= 0, disc, np.nan))) / m
                Wn = np.sqrt(np.where(w2 > 0, w2, np.nan))
                unsettled = np.isfinite(Wn) & ~(np.abs(Wn - W) <= _FRF_RTOL * Wn)
                W = Wn
                if not np.any(unsettled):
                    break
            if np.any(unsettled):
                W = np.where(unsettled, _frf_bisect(model, p, a, r, sign, unsettled), W)
            ceq = _ceq(model, a, W, r)
            ap, am = a * (1 + _DA), a * (1 - _DA)
            d_rate = (_rate_ceq(model, ap, W) * ap - _rate_ceq(model, am, W) * am) / (ap - am)
            dca = d_rate + dwca / W  # (ceq A)' at fixed W
            zr, zi = r.keq - m * W**2, W * ceq
            wr, wi = dka - m * W**2, W * dca
            s = 2.0 * W * m
            tr = -(wi + zi) / s
            det = (wi * zi + zr * wr) / s**2
            q = 0.25 * tr**2 - det
            rate = np.where(q > 0, -0.5 * tr - np.sqrt(np.abs(q)), -0.5 * tr)
        out[f"W_{side}"], out[f"rate_{side}"], out[f"det_{side}"] = W, rate, det
    return out


# --------------------------------------------------------------------------
# amplitude range and roots of p_amp(A) = p
# --------------------------------------------------------------------------

_RANGE_BELOW, _RANGE_ABOVE = 1e-6, 1e3
_DEFAULT_SCALE = 0.01  # [m] for models without a length scale (linear, bilinear)
_PTS_PER_DECADE = 40  # static and rate elements only (cheap)
_PTS_PER_DECADE_STATE = 24  # models with a hysteretic element (a loop per point)
_CACHE_SIZE = 128
_SCAN_CACHE: OrderedDict = OrderedDict()


def length_scales(model: Model) -> np.ndarray:
    """Characteristic amplitudes [m] of the model's elements.

    Stop thresholds |a| (a != 0), sqrt(k0/|knl|) (cubic, k0 = small-amplitude
    stiffness), 1/beta (arctan), Fs/k1 (Jenkins), sigma0/E0 (Valanis), and for
    rate elements the amplitude at which they equal the viscous term at the
    small-amplitude resonance W0 = sqrt(k0/m): 3 pi c/(8 cnl W0) (quadratic),
    4 Fc/(pi W0 c) (Coulomb; likewise 4 Fs/(pi W0 c) for Jenkins and
    4 sigma0/(pi W0 c) for Valanis, whose loops dissipate like a slider once
    they slip: beyond it the viscous term takes over). Empty if none applies.
    """
    k0 = model.k_small()
    w0 = math.sqrt(k0 / model.m) if k0 > 0 else math.nan
    c = float(sum(p[0] for kind, p in zip(model.kinds, model.pars) if kind == el.VISCOUS))
    out = []
    for kind, p in zip(model.kinds, model.pars):
        if kind in (el.STOP_UP, el.STOP_DOWN) and p[1] != 0.0:
            out.append(abs(p[1]))
        elif kind == el.CUBIC and k0 > 0:
            out.append(math.sqrt(k0 / abs(p[0])))
        elif kind == el.ARCTAN:
            out.append(1.0 / p[1])
        elif kind == el.JENKINS:
            out.append(p[1] / p[0])
            if c > 0 and k0 > 0:  # slip force balanced by the viscous term, as for Coulomb
                out.append(4.0 * p[1] / (math.pi * w0 * c))
        elif kind == el.VALANIS:
            out.append(p[2] / p[0])
            if c > 0 and k0 > 0:
                out.append(4.0 * p[2] / (math.pi * w0 * c))
        elif kind == el.QUADRATIC and c > 0 and k0 > 0:
            out.append(3.0 * math.pi * c / (8.0 * p[0] * w0))
        elif kind == el.COULOMB and c > 0 and k0 > 0:
            out.append(4.0 * p[0] / (math.pi * w0 * c))
    return np.array([x for x in out if math.isfinite(x) and x > 0])


def amplitude_range(model: Model) -> tuple[float, float]:
    """Amplitude search range (A_lo, A_hi) [m] for roots and scans.

    1e-6 x the smallest and 1e3 x the largest of :func:`length_scales`
    (0.01 m if there is none). Below A_lo every element is in its
    small-amplitude limit (relative nonlinear effect <~ 1e-6: stops not
    reached, cubic (A/l)^2 ~ 1e-12, Jenkins stuck, Valanis ~ lambda A), above
    A_hi in its large-amplitude asymptote (stops engaged to 1 - O(1e-3),
    Jenkins slipping, ...), where p_amp(A) is a power law, so all folds and
    multiple roots lie inside.
    """
    L = length_scales(model)
    if L.size == 0:
        L = np.array([_DEFAULT_SCALE])
    return float(_RANGE_BELOW * L.min()), float(_RANGE_ABOVE * L.max())


def _p_amp(model: Model, A: np.ndarray, with_bias: bool) -> np.ndarray:
    return phase_resonance(model, A, with_bias)["p_amp"]


def _cache_key(model: Model, with_bias: bool):
    return (model.id, model.kinds.tobytes(), model.pars.tobytes(), float(model.m), bool(with_bias))


def _scan(model: Model, with_bias: bool) -> dict:
    """Cached phase-resonance curve on a log grid, edges and extrema refined."""
    key = _cache_key(model, with_bias)
    if key in _SCAN_CACHE:
        _SCAN_CACHE.move_to_end(key)
        return _SCAN_CACHE[key]
    lo, hi = amplitude_range(model)
    per_decade = _PTS_PER_DECADE if _state_element(model) is None else _PTS_PER_DECADE_STATE
    n = int(math.ceil(math.log10(hi / lo) * per_decade)) + 1
    L = length_scales(model)
    grid = np.unique(np.concatenate([np.geomspace(lo, hi, n), L[(L > lo) & (L < hi)]]))
    curve = phase_resonance(model, grid, with_bias)
    curve = _insert(curve, _edges(model, curve, with_bias), model, with_bias)
    curve = _insert(curve, _extrema(model, curve, with_bias), model, with_bias)
    for v in curve.values():
        v.flags.writeable = False
    _SCAN_CACHE[key] = curve
    if len(_SCAN_CACHE) > _CACHE_SIZE:
        _SCAN_CACHE.popitem(last=False)
    return curve


def _insert(curve: dict, a_new: np.ndarray, model: Model, with_bias: bool) -> dict:
    """Curve with the phase resonance at the amplitudes a_new added (sorted by A)."""
    if a_new.size == 0:
        return curve
    new = phase_resonance(model, a_new, with_bias)
    order = np.argsort(np.concatenate([curve["A"], new["A"]]), kind="stable")
    return {k: np.concatenate([curve[k], new[k]])[order] for k in curve}


def _edges(model: Model, curve: dict, with_bias: bool) -> np.ndarray:
    """Last valid amplitude next to every keq > 0 / keq <= 0 transition (bisection in log A)."""
    grid, ok = curve["A"], np.isfinite(curve["p_amp"])
    i = np.nonzero(ok[:-1] != ok[1:])[0]
    if i.size == 0:
        return np.empty(0)
    good = np.log(np.where(ok[i], grid[i], grid[i + 1]))
    bad = np.log(np.where(ok[i], grid[i + 1], grid[i]))
    for _ in range(50):
        mid = 0.5 * (good + bad)
        valid = np.isfinite(_p_amp(model, np.exp(mid), with_bias))
        good, bad = np.where(valid, mid, good), np.where(valid, bad, mid)
    return np.exp(good)


def _extrema(model: Model, curve: dict, with_bias: bool) -> np.ndarray:
    """Amplitudes of the interior local maxima/minima of p_amp (bounded Brent on log A)."""
    grid, d = curve["A"], np.diff(curve["p_amp"])
    i = np.nonzero(np.isfinite(d[:-1]) & np.isfinite(d[1:]) & (d[:-1] * d[1:] < 0))[0] + 1
    out = []
    for j in i:
        sgn = -1.0 if d[j - 1] > 0 else 1.0  # maximise a maximum
        res = minimize_scalar(
            lambda x: sgn * float(_p_amp(model, np.array([math.exp(x)]), with_bias)[0]),
            bounds=(math.log(grid[j - 1]), math.log(grid[j + 1])),
            method="bounded",
            options={"xatol": 1e-11},
        )
        out.append(math.exp(res.x))
    return np.array(out)


def backbone(model: Model, with_bias: bool = False) -> dict:
    """The cached phase-resonance curve used for root finding (see :func:`phase_resonance`).

    Arrays over A in :func:`amplitude_range` (log grid, 40 points per decade,
    24 with a hysteretic element, plus the length scales, the last valid
    amplitude at every keq = 0 edge and every local extremum of p_amp).
    Read-only arrays; computing it once per model makes later calls free.
    """
    return _scan(model, with_bias)


def amplitudes_at_forces(model: Model, forces, with_bias: bool = False) -> list[list[float]]:
    """All HB amplitudes [m] for each force amplitude in ``forces`` [N].

    For every p: the sorted roots of p_amp(A) = p (see :func:`phase_resonance`)
    inside :func:`amplitude_range`, on the valid part keq > 0 only. The
    scan (log grid with ``_PTS_PER_DECADE`` points per decade, the length
    scales, the edges of the valid part and the local extrema of p_amp added)
    is cached per model; sign changes of p_amp - p bracket the roots, which
    are refined together (vectorised Chandrupatla, rtol 1e-12). ``[]`` for a
    p with no root (e.g. Coulomb friction below p = 4 Fc/pi).
    """
    forces = np.atleast_1d(np.asarray(forces, dtype=float)).ravel()
    curve = _scan(model, with_bias)
    grid, p = curve["A"], curve["p_amp"]
    out: list[list[float]] = [[] for _ in forces]
    if forces.size == 0 or grid.size < 2:
        return out
    D = p[None, :] - forces[:, None]
    for fi, gi in zip(*np.nonzero(D == 0.0)):
        out[fi].append(float(grid[gi]))
    left, right = D[:, :-1], D[:, 1:]
    fi, gi = np.nonzero(np.isfinite(left) & np.isfinite(right) & (left * right < 0))
    if fi.size:
        target = forces[fi]

        def fun(x, i):
            return _p_amp(model, x, with_bias) - target[i]

        roots = _bracketed_roots(
            fun, grid[gi], grid[gi + 1], left[fi, gi], right[fi, gi], xatol=0.0, xrtol=1e-12
        )
        for f, r in zip(fi, roots):
            if np.isfinite(r):
                out[f].append(float(r))
    return [sorted(set(r)) for r in out]


def amplitudes_at_force(model: Model, p: float, with_bias: bool = False) -> list[float]:
    """Sorted list of all amplitudes A [m] with p_amp(A) = p [N] (see above)."""
    return amplitudes_at_forces(model, [p], with_bias)[0]


_PEAK_SCAN = 64  # values of W^2 in (0, W_r^2] scanned per amplitude before the refinement
_PEAK_ITERATIONS = 60  # golden-section steps (bracket x 0.618^60, about 3e-13)
_PEAK_CACHE: OrderedDict = OrderedDict()


def _min_impedance(model: Model, curve: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, p_min, W_min) on the valid amplitudes of a backbone scan: p_min(A) = A min_W |Z(A, W)|
    [N], Z = keq - m W^2 + i W ceq(A, W), over 0 < W <= W_r (above W_r both parts of |Z| grow),
    and its minimiser W_min [rad/s]."""
    ok = np.isfinite(curve["W_r"]) & (curve["W_r"] > 0) & np.isfinite(curve["ceq"])
    a, keq, wr = curve["A"][ok], curve["keq"][ok], curve["W_r"][ok]
    m = model.m
    with np.errstate(invalid="ignore", divide="ignore"):
        wc = wr * curve["ceq"][ok] - wr * _rate_ceq(model, a, wr)  # hysteretic W ceq (rate independent)

        def g(x):  # |Z|^2 at W^2 = x (one x per amplitude)
            w = np.sqrt(x)
            return (keq - m * x) ** 2 + (wc + w * _rate_ceq(model, a, w)) ** 2

        x_r = wr**2
        xs = x_r[:, None] * (np.arange(1, _PEAK_SCAN + 1) / _PEAK_SCAN)[None, :]
        gs = np.stack([g(xs[:, j]) for j in range(_PEAK_SCAN)], axis=1)
        j = np.argmin(np.where(np.isfinite(gs), gs, np.inf), axis=1)
        lo = x_r * np.maximum(j, 1e-9) / _PEAK_SCAN  # the scan's neighbours bracket the minimum
        hi = x_r * np.minimum(j + 2, _PEAK_SCAN) / _PEAK_SCAN
        r = (math.sqrt(5.0) - 1.0) / 2.0
        for _ in range(_PEAK_ITERATIONS):
            x1, x2 = hi - r * (hi - lo), lo + r * (hi - lo)
            left = g(x1) < g(x2)  # the minimum lies in [lo, x2]
            lo, hi = np.where(left, lo, x1), np.where(left, x2, hi)
        x = 0.5 * (lo + hi)
        return a, a * np.sqrt(g(x)), np.sqrt(x)


def amplitude_peak(model: Model, forces, a_from, with_bias: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Largest amplitude A_amp [m] of the first-order HB response at each force amplitude in
    ``forces`` [N] on the branch through the amplitude ``a_from`` [m] (the phase-resonance
    amplitude the sweep rides, e.g. the largest root of :func:`amplitudes_at_forces`), and its
    frequency W_amp [rad/s]: the top of the frequency response (arrays of the shape of ``forces``).

    The steady response (A, W) needs the force p = A |Z(A, W)|, Z = keq(A) - m W^2 + i W
    ceq(A, W). On the amplitudes of the cached backbone scan (:func:`backbone`) the smallest
    such force p_min(A) = A min_W |Z| is found (W^2 scanned, then golden section); from a_from
    up, A_amp(p) is where p_min(A) first exceeds p (log-linear between scan amplitudes: about
    1e-4 relative), W_amp the minimiser there (a softening response beyond its potential
    barrier, where p_min falls again, is another branch). With rate-independent damping alone
    (hysteretic, Coulomb: W ceq does not depend on W) it is the phase resonance, A_amp =
    a_from; viscous damping puts it lower, at W_r sqrt(1 - 2 zeta^2) for a linear system, and
    heavy quadratic damping far lower, towards the quasi-static response. NaN where a_from is
    not finite or p_min(a_from) > p.
    """
    forces = np.asarray(forces, dtype=float)
    a_from = np.broadcast_to(np.asarray(a_from, dtype=float), forces.shape).ravel()
    key = _cache_key(model, with_bias)
    if key not in _PEAK_CACHE:
        _PEAK_CACHE[key] = _min_impedance(model, _scan(model, with_bias))
        if len(_PEAK_CACHE) > _CACHE_SIZE:
            _PEAK_CACHE.popitem(last=False)
    a, pm, wm = _PEAK_CACHE[key]
    a_out = np.full(forces.size, np.nan)
    w_out = np.full(forces.size, np.nan)
    for i, p in enumerate(forces.ravel()):
        js = int(np.searchsorted(a, a_from[i], side="right")) - 1  # scan amplitude <= a_from
        if not (np.isfinite(a_from[i]) and js >= 0 and pm[js] <= p):
            continue
        above = np.nonzero(~(pm[js:] <= p))[0]  # NaN (keq <= 0) ends the branch too
        if not above.size:  # reached at every larger amplitude of the scan
            a_out[i], w_out[i] = a[-1], wm[-1]
            continue
        j = js + int(above[0]) - 1
        if not np.isfinite(pm[j + 1]) or pm[j] <= 0:
            a_out[i], w_out[i] = a[j], wm[j]
            continue
        t = math.log(p / pm[j]) / math.log(pm[j + 1] / pm[j])
        a_out[i] = math.exp(math.log(a[j]) + t * math.log(a[j + 1] / a[j]))
        w_out[i] = wm[j] + t * (wm[j + 1] - wm[j])
    return a_out.reshape(forces.shape), w_out.reshape(forces.shape)


def clear_cache() -> None:
    """Forget the cached amplitude scans (e.g. after changing module constants)."""
    _SCAN_CACHE.clear()
    _PEAK_CACHE.clear()
