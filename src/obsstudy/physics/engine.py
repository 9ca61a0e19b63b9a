"""Batched swept-sine time-domain engine: the project's only hot loop.

``run_sweeps`` integrates a batch of independent single-DOF oscillators that
share one element structure (``kinds``) but have their own parameters,
excitation and step:

    m u'' + sum(rate elements)(u') + sum(static elements)(u) + z = p(t),
    p(t) = p_amp sin(phi(t)),  phi(t) = 2 pi (f_start t + (f_end - f_start) t^2 / (2 duration)),

so the instantaneous excitation frequency is f(t) = f_start + (f_end -
f_start) t / duration (f_end < f_start is a down sweep). The element laws are
those of ``elements.py`` (the same Python functions, compiled into the
kernels); nothing here re-states a constitutive law.

Integration
-----------
* Classical fixed-step RK4 for (u, v = u'). The step actually used is
  ``duration / n_steps`` with ``n_steps = ceil(duration / dt)`` (equal to
  ``dt`` when ``duration / dt`` is an integer), so every sweep ends exactly at
  ``duration``; time is ``n * step`` (no accumulated drift).
* Excitation: phi is evaluated in closed form at every RK4 stage, never
  integrated: c = t (f_start + (f_end - f_start) t / (2 duration)) cycles,
  reduced exactly modulo 1, then sin(2 pi c) by ``sin2pi`` (reduction to
  [-pi/2, pi/2] and a degree-21 Taylor polynomial, max deviation from libm
  ~2e-16). A libm call costs ~10 ns here and cannot be vectorised (no SVML).
* State elements (at most one per model: JENKINS or VALANIS, force z). Inside
  the RK4 stages the element force is evaluated from the step-start state:
  ``z_stage = update(z_n, u_stage - u_n)`` (``elements.jenkins_update`` /
  ``elements.valanis_step``: one RK4 step in u for small increments, the
  exact map ``valanis_map`` where a time step moves u by about a relaxation
  length or more, as at large amplitudes, where one RK4 step is unstable);
  at the end of the step the state is committed
  with the accepted increment, ``z_{n+1} = update(z_n, u_{n+1} - u_n)``. If
  the velocity changes sign inside the step, the accepted increment is split
  at the turning point (the extremum of the cubic Hermite interpolant of the
  step, the one the peak tracker uses) and committed in two monotone parts;
  this makes the Jenkins results ~10x more accurate at 40 steps per period
  (the return map is exact only for a monotone increment). The Valanis update
  returns z unchanged for du = 0, so the direction of motion is never taken
  from sgn(0): the element keeps its last direction. The lane kernel holds the
  element's coefficients (``elements.valanis_coefficients``, once per system),
  takes the RK4 step in every lane (a loop that vectorises) and redoes the
  lanes whose increment ``elements.valanis_step_exact`` names: per lane the
  numbers of ``valanis_step``, bit for bit. The scalar sub-step paths (kink
  step, Coulomb automaton) take the coefficients once per call
  (``_state_params``), not per update.
* Coulomb friction (at most one COULOMB element, force Fc sgn(u'),
  set-valued at u' = 0) is handled explicitly, as a stick/slip automaton:

  - slip: the friction force is frozen at Fc * s with s the direction of
    motion at the start of the (sub-)step. If the RK4 step ends with a
    velocity of the opposite sign, the zero crossing is located by Newton
    iterations on the length of an RK4 sub-step started at the step start
    (initial guess: linear interpolation of v; converged to 1e-13 of the
    step), the system is advanced to it and v is set to 0 there;
  - stick test at v = 0 (also at t = 0 when v_init = 0): with F = p(t) -
    f_static(u) - f_rate(0) - z (all other forces at v = 0), |F| <= Fc =>
    stick, else the motion continues with s = sgn(F) (reversal);
  - stick: u and z are held and v = 0. At each step end the breakaway
    condition |p(t) - f_static(u) - f_rate(0) - z| > Fc is tested; if it
    holds, the breakaway time in the step is located by regula falsi
    (Illinois) on the closed-form p(t), and the rest of the step is
    integrated in slip with s = sgn(F). (An excursion of |F| beyond Fc that
    starts and ends inside one step is not seen; at >= 20 steps per
    excitation period this cannot happen for a harmonic p.)
  - the rest of a step after a crossing or a breakaway is integrated as
    further sub-steps (at most ``_MAX_SUB`` per step). Against an
    event-driven solve_ivp reference the error falls like h^5 (7e-5 in u_amp
    at 40 steps per period, 5e-8 at 160): the events cost no order.
* Kinks (STOP_UP / STOP_DOWN, force dk (u - a) beyond u = a: a slope
  discontinuity at u = a). A fixed RK4 step across a kink loses the fourth
  order, and near a fold, where the upper branch attracts weakly, that error
  decides where a sweep jumps (saturation down sweep at 40 steps per period:
  u_amp 0.134 m instead of 0.142 m). No step crosses a kink:

  - each (sub-)step is integrated with every stop frozen on the branch of
    its start (``elements.stop_branch_force``, fused with the other laws by
    ``_frozen_law``; the branch continued beyond
    the kink; at u exactly on a kink the branch v moves to), a smooth law;
  - a stop whose flag (``elements.stop_engaged``) differs at an RK4 stage
    point or at the end from its frozen branch was crossed. The crossing is
    the first root of H(s) = a for the cubic Hermite interpolant H of the
    sub-step (split at its turning points into monotone pieces, Newton in
    the first piece that leaves the branch, to ``_KINK_S_TOL``). The
    sub-step is redone by RK4 up to that root and the rest of the step
    restarts there with that stop's branch flipped (at most ``_MAX_SUB``
    crossings per step). The root misses the RK4 sub-step's own crossing by
    the interpolant's O(h^4), but the force is continuous at a kink: a
    branch switched a time dt early or late changes v by dk |v| dt^2 / m,
    O(h^8) per crossing, so the crossing is not refined further. A
    crossing seen only at stage points and not by the interpolant (a graze)
    is accepted as it is. The scalar sub-steps use the frozen law fused
    into one (``_frozen_law``: springs and engaged stops in ks u - fo) and
    inline their helpers: a scalar call that passes arrays costs more than
    the RK4 step itself, so the kink step gets the model's static elements
    as one tuple of floats (``_static_elements``, at most ``_NS_MAX``) and no
    array but the tracker;
  - the state element is committed per sub-step (split at a turning point
    as above); the tracker registers every sub-step;
  - in the Coulomb automaton each slip sub-step is also ended at a kink
    crossing (unless v reaches zero first, on the frozen branch);
  - the exact Jenkins element (s = 0) has a kink too: its force z(t) has a
    slope jump where it starts to slip (dz/dt = k1 v while stuck, 0 while
    slipping). A sub-step that starts stuck (|z| < Fs, or at a slip limit
    and moving back) is integrated on the stuck branch continued beyond
    the onset (z_n + k1 du, no clip; ``_ZK_STUCK``), and the onsets
    u = u_n + (+-Fs - z_n) / k1, known at its start, are kinks of that
    branch, located as above; the sub-step ends there with z = +-Fs
    exactly and the rest restarts slipping. (The other transition, slip to
    stick at a turning point, has a continuous dz/dt and is left to the
    commit split above.) In the vector path the lanes whose stuck element
    reached an onset at a stage point or the end redo the step
    (``_lanes_kinks``).

  The observed order is four again: clearance, 2 -> 5 Hz in 30 s at 20 N,
  u_amp errors 3.3e-6, 2.6e-7, 1.7e-8 (relative, against a 8x finer step)
  at dt = 1 / (N 7.5 Hz), N = 40, 80, 160 (ratios 13, 15); figures in
  docs/physics.md.

Kernels
-------
``_run_lanes`` advances ``_L`` = 32 systems with the same number of steps in
lock step, with one loop over the lanes per element and stage (the element
kind is a constant inside each loop; SPRING, VISCOUS and QUADRATIC, whose
laws are linear in their parameter, are evaluated with the summed parameter
in the fused per-stage loop), so that LLVM vectorises over the systems (SIMD;
numba has no SLP vectoriser by default). Every lane performs the same
operations on its own data (no cross-lane arithmetic, no FMA contraction
without fastmath), so a system's result is bitwise independent of its lane,
of the other systems and of the thread count. Systems are sorted by step
count and cut into groups of _L; a group runs to its largest count, and a lane
that reaches its own count is finalised and parked at rest (as are padding
lanes and stopped systems).

With a COULOMB element the lane step runs with each lane's friction frozen
at s Fc; lanes that are stuck, or whose velocity reached zero, then redo the
step from its start with the scalar automaton (``_coulomb_step``), so the
vector speed is kept in slip and the events cost scalar work only where they
happen. A model with both a COULOMB and a state element runs the automaton
alone (``_run_coulomb``, one system at a time).

With stops, the lane step records the range of u over its stage points;
lanes where a stop's flag changes within the step (``_lanes_kinks``) redo
the step from its start in scalar kink-aware sub-steps (``_kink_step``; with
Coulomb, the automaton). A lane whose step stays on one side of every kink
keeps the vector result unchanged: a stop model that never reaches its kinks
gives bit for bit the result of the same model without the stops, and
models without stops run the same code as before.

``threads > 1`` runs the groups in a ``parallel=True`` kernel (prange over
groups, ``numba.set_num_threads``), ``threads=1`` the serial one;
``threads=None`` means numba's current thread count (``NUMBA_NUM_THREADS``,
default all cores). All kernels are
``@njit(cache=True, error_model="numpy")``: a division by zero yields inf or
NaN, which the status check catches, instead of raising inside the batch.

Online extraction (nothing is stored)
-------------------------------------
After t >= t_settle every (sub-)step end is a sample: ``sample_update`` keeps
the largest u and the largest -u with their times. Where v changes sign
between two samples (v0 > 0 >= v1: maximum; v0 < 0 <= v1: minimum) the
extremum of the cubic Hermite interpolant through (u0, v0, u1, v1) gives the
peak value and time (O(dt^4)); per side (maxima; minima as -u) the tracker
keeps the largest peak with the preceding and the following peak of that
side. u_max / u_min = the larger of the largest peak and the largest sample
(ties go to the peak). f_res is taken on the side with the larger |extreme|
(|u_max| >= |u_min|: maxima): if that extreme is a peak with neighbours on
both sides, t_res is the vertex of the parabola through the three (t, peak)
points (clamped to within half a peak spacing), else the time of the extreme
itself; f_res = f(t_res). A constant response (u_max == u_min, e.g. a Coulomb
system that never breaks away) has u_amp = 0 and f_res = t_res = NaN (status
stays 0). u_amp = 0.5 (|u_max| + |u_min|), u_mean = 0.5 (u_max + u_min).

The resonant cycle. An excitation cycle n is n <= c(t) < n + 1, c(t) = t
(f_start + (f_end - f_start) t / (2 duration)) the phase in cycles. The
resonant cycle is the one that holds the largest peak of the side f_res is
taken from (the cycle nearest to the resonance point; none if that side's
extreme is a sample, not a peak, or if the peak lies in the last, unfinished
cycle). Each system keeps a ring of its last step ends (u, v, and z with a
state element; at least two cycles of the lowest frequency, at most 2^15
steps); a cycle that holds a side's largest peak and has stood for one more
complete cycle is copied out of the ring (a later larger peak replaces it),
and the resonant cycle is evaluated once when the system ends
(``_cycle_record``, scalar). In the lane loop only the two stores per step
run (about 7 % of the cubic benchmark's time). From the cycle:

* ``harmonics``: U_k = (1/pi) * integral of u e^{-i k phi} d phi, k = 1, 2, 3
  (u ~ Re sum_k U_k e^{i k phi}), by the trapezoid rule in t on the step
  ends with the Euler-Maclaurin end correction h^2/12 (G'_first - G'_last)
  (G = u f e^{-i k phi}, G' from v: the integral of the cubic Hermite
  interpolant of the integrand) and the partial steps at both cycle ends by
  the same rule on the Hermite-interpolated state: error O(h^4), 1e-12 for
  a linear system in steady state. The sweep itself is not periodic: a
  linear system shows h2 ~ 0.65 eps, h3 ~ 0.26 eps, eps = r / (2 pi zeta
  f^2) the phase drift of the response per cycle at sweep rate r [Hz/s].
  ``h2``, ``h3`` = |U_k| / |U_1|, ``h2_phase``, ``h3_phase`` = arg U_k - k
  arg U_1 in (-pi, pi] (``harmonic_distortion``).
* the force-state snapshot ``fs_u``, ``fs_v``, ``fs_r`` at phi = 2 pi (n + j /
  32), j = 0..31: u, v from the cubic Hermite interpolant of the step
  (O(h^4), O(h^3)), r = p - m a as the engine evaluates it at that state:
  static and rate element forces, the state element force updated from the
  step start (split at a turning point), Coulomb friction Fc sgn(v) (the
  stick force, clipped to +-Fc, at v = 0; the interpolant of a step with a
  velocity reversal or a breakaway is less accurate near v = 0).

``extract_series`` runs the same tracker functions (``tracker_sample``,
``tracker_peak``, ``tracker_result``) on a dense time series (e.g.
``solve_ivp`` output), so references and the engine are extracted alike.

Status: 0 ok; 1 diverged (|u| > u_limit); 2 non-finite state. A flagged
system stops integrating (its lane is parked at rest), its results are NaN,
and ``n_steps`` reports the steps it made; other systems are not affected.

Caching: numba's cache does not notice edits of ``elements.py`` (whose
functions are compiled into these kernels); this module keeps a hash of
``elements.py`` next to its cache and flushes its own cache index when the
hash changes.
"""

from __future__ import annotations

import hashlib
import math
import os
import types
from dataclasses import dataclass

import numba
import numpy as np
from numba import njit, prange
from numba.cpython.unsafe.tuple import tuple_setitem

from . import elements as el


def _inlined(dispatcher, **callees):
    """The Python function of an elements.py law, jitted with numba-level
    inlining; ``callees`` replace the element functions it calls by their
    inlined versions. Same code object, so the law is not restated here:
    inside the lane loops the call disappears, constant arguments (the kind,
    Jenkins s = 0) fold, and the loops vectorise."""
    py = dispatcher.py_func
    if callees:
        g = dict(py.__globals__)
        g.update(callees)
        py = types.FunctionType(py.__code__, g, py.__name__, py.__defaults__, py.__closure__)
    return njit(inline="always", error_model="numpy")(py)


stop_engaged = _inlined(el.stop_engaged)
stop_branch_force = _inlined(el.stop_branch_force)
static_force = _inlined(el.static_force, stop_engaged=stop_engaged, stop_branch_force=stop_branch_force)
rate_force = _inlined(el.rate_force)
jenkins_update = _inlined(el.jenkins_update, _jenkins_smooth_slope=_inlined(el._jenkins_smooth_slope))
# the engine's Valanis increment: one RK4 step in u for small relaxations,
# the exact map where a time step moves u by a relaxation length or more
# (large amplitudes), where one RK4 step is inaccurate or unstable
_valanis_coefficients = _inlined(el.valanis_coefficients, valanis_lambda=_inlined(el.valanis_lambda))
_valanis_terms = _inlined(el.valanis_map_terms)
_valanis_takes_rk4 = _inlined(el.valanis_takes_rk4)
_valanis_rk4_ab = _inlined(el.valanis_update_ab, valanis_slope_ab=_inlined(el.valanis_slope_ab))
_valanis_map_ab = _inlined(
    el.valanis_map_ab,
    valanis_map_terms=_valanis_terms,
    valanis_takes_rk4=_valanis_takes_rk4,
    valanis_update_ab=_valanis_rk4_ab,
)
valanis_update = _inlined(
    el.valanis_step,
    valanis_map=_inlined(
        el.valanis_map, valanis_coefficients=_valanis_coefficients, valanis_map_ab=_valanis_map_ab
    ),
)
# the lanes hold the element's coefficients (rows _VA.._VBB), take the RK4 step in
# every lane (branch-free: it vectorises) and redo the lanes where the step takes
# the exact map
_valanis_step_ab = _inlined(el.valanis_step_ab, valanis_map_ab=_valanis_map_ab)
_valanis_exact = _inlined(
    el.valanis_step_exact, valanis_map_terms=_valanis_terms, valanis_takes_rk4=_valanis_takes_rk4
)

__all__ = [
    "SweepResult",
    "run_sweeps",
    "extract_series",
    "STATUS_OK",
    "STATUS_DIVERGED",
    "STATUS_NON_FINITE",
    "STATUS_NAMES",
    "hermite_extremum",
    "envelope_vertex",
    "harmonic_distortion",
    "SNAPSHOT_POINTS",
]

STATUS_OK = 0
STATUS_DIVERGED = 1
STATUS_NON_FINITE = 2
STATUS_NAMES = {STATUS_OK: "ok", STATUS_DIVERGED: "diverged", STATUS_NON_FINITE: "non_finite"}

_TWO_PI = 2.0 * math.pi
_INF = math.inf
_NAN = math.nan
_MAX_SUB = 16  # sub-steps per step in the Coulomb automaton (crossings + breakaways)
# fraction of a sub-step to which the root of the Hermite interpolant at a kink crossing is
# solved (the interpolant itself is O(h^4) off the sub-step's RK4 solution)
_KINK_S_TOL = 1e-12

_L = 32  # lanes: systems integrated in lock step (SIMD over systems)
# static elements per model (springs, stops, cubic, arctan): the scalar sub-step paths carry
# them as one tuple of floats (``_static_elements``), so that their calls pass no array
_NS_MAX = 8
_STATIC_ZERO = (0.0,) * (3 * _NS_MAX)
_ZP_NONE = (0.0,) * 6  # no state element (``_state_params``)
_SPRING = el.SPRING
_STOP_UP = el.STOP_UP
_STOP_DOWN = el.STOP_DOWN
_CUBIC = el.CUBIC
_VISCOUS = el.VISCOUS
_QUADRATIC = el.QUADRATIC
_JENKINS = el.JENKINS
_VALANIS = el.VALANIS
# the stuck branch of an exact Jenkins element (s = 0) continued beyond its slip onset,
# z = z_n + k1 du (no clip): the law a sub-step integrates up to the onset (``_kink_step``)
_ZK_STUCK = -2

# --------------------------------------------------------------------------
# peak / envelope tracker (shared by the kernel and extract_series)
# --------------------------------------------------------------------------
# tr: float64[n, _NT], one row per system. Peaks, per side o = 0 (maxima,
# y = u) or 10 (minima, y = -u): o+0/o+1 largest peak y/t, o+2 unused,
# o+3/o+4 the peak before it, o+5/o+6 the peak after it, o+7 waiting for the
# peak after it (1/0), o+8/o+9 last peak y/t. Sample extremes: 20/21 largest
# u and its time, 22/23 largest -u and its time.
_NT = 24


@njit(cache=True, error_model="numpy")
def tracker_init(tr, j):
    """Reset tracker row j of tr (float64[n, _NT])."""
    for c in range(_NT):
        tr[j, c] = _NAN
    for o in (0, 10):
        tr[j, o] = -_INF
        tr[j, o + 7] = 0.0
    tr[j, 20] = -_INF
    tr[j, 22] = -_INF


@njit(cache=True, inline="always", error_model="numpy")
def sample_update(y_best, t_best, y, t):
    """Running extreme of samples: (y, t) if y > y_best (first occurrence wins)."""
    if y > y_best:
        return y, t
    return y_best, t_best


@njit(cache=True, inline="always", error_model="numpy")
def _side_peak(tr, j, o, y, t):
    if y >= tr[j, o]:
        tr[j, o] = y
        tr[j, o + 1] = t
        tr[j, o + 3] = tr[j, o + 8]
        tr[j, o + 4] = tr[j, o + 9]
        tr[j, o + 5] = _NAN
        tr[j, o + 6] = _NAN
        tr[j, o + 7] = 1.0
    elif tr[j, o + 7] != 0.0:
        tr[j, o + 5] = y
        tr[j, o + 6] = t
        tr[j, o + 7] = 0.0
    tr[j, o + 8] = y
    tr[j, o + 9] = t


@njit(inline="always", error_model="numpy")
def _hermite_cubic(h, u0, v0, u1, v1):
    """Coefficients (d0, b3, c3) of the cubic Hermite interpolant on [0, h]
    through (u0, v0), (u1, v1): u(s) = u0 + d0 s + b3 s^2 + c3 s^3, s in [0, 1]."""
    d0 = h * v0
    dd = u1 - u0
    return d0, 3.0 * dd - 2.0 * d0 - h * v1, d0 + h * v1 - 2.0 * dd


@njit(inline="always", error_model="numpy")
def _hermite_stationary(d0, b3, c3, tangent):
    """Stationary points (lo, hi) of u0 + d0 s + b3 s^2 + c3 s^3, the roots of
    d0 + 2 b3 s + 3 c3 s^2, sorted; 2.0 for a missing one. A negative or zero
    discriminant gives no root, or with ``tangent`` (the caller knows there
    is one: the velocity changes sign) the double root."""
    qa = 3.0 * c3
    qb = 2.0 * b3
    if qa == 0.0:
        return (-d0 / qb if qb != 0.0 else 2.0), 2.0
    disc = qb * qb - 4.0 * qa * d0
    if disc <= 0.0:
        if not tangent:
            return 2.0, 2.0
        disc = 0.0
    sq = math.sqrt(disc)
    qq = -0.5 * (qb + (sq if qb >= 0.0 else -sq))
    r1 = qq / qa
    r2 = d0 / qq if qq != 0.0 else 2.0
    return (r1, r2) if r1 < r2 else (r2, r1)


@njit(cache=True, error_model="numpy")
def hermite_extremum(h, u0, v0, u1, v1):
    """Extremum of the cubic Hermite interpolant on [0, h] through (u0, v0), (u1, v1).

    Requires v0 and v1 of opposite sign (or v1 == 0). Returns (s, u_peak) with
    s in [0, 1] the fraction of h at the first stationary point.
    """
    d0, b3, c3 = _hermite_cubic(h, u0, v0, u1, v1)
    lo, hi = _hermite_stationary(d0, b3, c3, True)
    s = -1.0
    tol = 1e-12
    if lo >= -tol and lo <= 1.0 + tol:
        s = lo
    elif hi >= -tol and hi <= 1.0 + tol:
        s = hi
    if not (s >= 0.0 and s <= 1.0):
        if s > 1.0 and s <= 1.0 + 1e-12:
            s = 1.0
        elif s < 0.0 and s >= -1e-12:
            s = 0.0
        else:  # fall back to linear interpolation of v
            den = d0 - h * v1
            s = d0 / den if den != 0.0 else 1.0
            s = min(max(s, 0.0), 1.0)
    return s, u0 + s * (d0 + s * (b3 + s * c3))


@njit(cache=True, error_model="numpy")
def tracker_sample(tr, j, t_settle, t, u):
    """Register a sample (t, u) in tracker row j (sample extremes only)."""
    if t >= t_settle:
        tr[j, 20], tr[j, 21] = sample_update(tr[j, 20], tr[j, 21], u, t)
        tr[j, 22], tr[j, 23] = sample_update(tr[j, 22], tr[j, 23], -u, t)


@njit(cache=True, error_model="numpy")
def tracker_peak(tr, j, t_settle, t0, u0, v0, t1, u1, v1):
    """If v changes sign over [t0, t1], register the Hermite-refined peak."""
    if t1 < t_settle:
        return
    if v0 > 0.0:
        if v1 <= 0.0:
            s, up = hermite_extremum(t1 - t0, u0, v0, u1, v1)
            tp = t0 + s * (t1 - t0)
            if tp >= t_settle:
                _side_peak(tr, j, 0, up, tp)
    elif v0 < 0.0:
        if v1 >= 0.0:
            s, up = hermite_extremum(t1 - t0, u0, v0, u1, v1)
            tp = t0 + s * (t1 - t0)
            if tp >= t_settle:
                _side_peak(tr, j, 10, -up, tp)


@njit(cache=True, error_model="numpy")
def tracker_step(tr, j, t_settle, t0, u0, v0, t1, u1, v1):
    """Register the interval [t0, t1]: the sample at t1 and a peak inside."""
    tracker_sample(tr, j, t_settle, t1, u1)
    tracker_peak(tr, j, t_settle, t0, u0, v0, t1, u1, v1)


@njit(cache=True, error_model="numpy")
def envelope_vertex(ta, ya, tb, yb, tc, yc):
    """Time of the vertex of the parabola through three peaks, clamped to
    [(ta+tb)/2, (tb+tc)/2]; tb if degenerate."""
    da = ta - tb
    dc = tc - tb
    ya = ya - yb
    yc = yc - yb
    det = da * dc * (da - dc)
    if det == 0.0:
        return tb
    a = (ya * dc - yc * da) / det
    b = (da * da * yc - dc * dc * ya) / det
    if not (a < 0.0):
        return tb
    d = -b / (2.0 * a)
    if d < 0.5 * da:
        d = 0.5 * da
    if d > 0.5 * dc:
        d = 0.5 * dc
    return tb + d


@njit(cache=True, error_model="numpy")
def tracker_result(tr, j):
    """(u_max, u_min, t_res) of tracker row j; NaN if it saw no sample.

    Per side the extreme is the larger of the largest peak and the largest
    sample (a tie goes to the peak); t_res comes from the side with the
    larger |extreme|: the envelope vertex if that extreme is a peak with
    neighbours on both sides, else its own time."""
    pmax = tr[j, 0]
    smax = tr[j, 20]
    pmin = tr[j, 10]
    smin = tr[j, 22]
    ymax = pmax if pmax >= smax else smax
    ymin = pmin if pmin >= smin else smin
    if not (ymax > -_INF and ymin > -_INF):
        return _NAN, _NAN, _NAN
    u_max = ymax
    u_min = -ymin
    if u_max == u_min:
        return u_max, u_min, _NAN
    o = 0 if abs(u_max) >= abs(u_min) else 10
    if tr[j, o] >= tr[j, 20 + o // 5]:  # a peak is the extreme of this side
        t_res = tr[j, o + 1]
        if tr[j, o + 4] == tr[j, o + 4] and tr[j, o + 6] == tr[j, o + 6]:
            t_res = envelope_vertex(
                tr[j, o + 4], tr[j, o + 3], tr[j, o + 1], tr[j, o], tr[j, o + 6], tr[j, o + 5]
            )
    else:
        t_res = tr[j, 21 + o // 5]
    return u_max, u_min, t_res


@njit(cache=True, error_model="numpy")
def _extract_kernel(t, u, v, t_settle):
    tr = np.empty((1, _NT))
    tracker_init(tr, 0)
    tracker_sample(tr, 0, t_settle, t[0], u[0])
    for k in range(1, t.shape[0]):
        tracker_step(tr, 0, t_settle, t[k - 1], u[k - 1], v[k - 1], t[k], u[k], v[k])
    return tracker_result(tr, 0)


# --------------------------------------------------------------------------
# right-hand side
# --------------------------------------------------------------------------

# odd polynomial x + x^3 (S3 + S5 x^2 + ... + S17 x^14) for sin on [-pi/2, pi/2]:
# interpolation of (sin x / x - 1) / x^2 at Chebyshev nodes in x^2 (near
# minimax); max deviation from libm sin 2.2e-16 (the degree-21 Taylor
# polynomial is no better)
_S3 = -0.16666666666666666
_S5 = 0.008333333333333045
_S7 = -0.00019841269841143987
_S9 = 2.755731920483878e-06
_S11 = -2.505210701084235e-08
_S13 = 1.6058986675738782e-10
_S15 = -7.645243338929208e-13
_S17 = 2.7550030856461523e-15


@njit(cache=True, inline="always", error_model="numpy")
def sin2pi(c):
    """sin(2 pi c) for c in cycles (c >= 0 or any real): exact reduction to
    r in [-1/4, 1/4] (c - round(c), then the symmetry sin(pi - x) = sin x) and
    a degree-17 odd polynomial in x = 2 pi r. Inlined and vectorisable, unlike
    a libm call."""
    r = c - math.floor(c + 0.5)
    if r > 0.25:
        r = 0.5 - r
    elif r < -0.25:
        r = -0.5 - r
    x = _TWO_PI * r
    x2 = x * x
    p = _S17
    p = p * x2 + _S15
    p = p * x2 + _S13
    p = p * x2 + _S11
    p = p * x2 + _S9
    p = p * x2 + _S7
    p = p * x2 + _S5
    p = p * x2 + _S3
    return x + x * x2 * p


@njit(cache=True, error_model="numpy")
def _excite(p_amp, f0, half_beta, t):
    """p(t) = p_amp sin(phi(t)), phi evaluated in closed form (in cycles)."""
    return p_amp * sin2pi(t * (f0 + half_beta * t))


@njit(cache=True, error_model="numpy")
def _elastic_rate(kinds, P, sidx, ridx, u, v):
    """Static element forces at u plus rate forces (without Coulomb) at v [N]
    (the element laws; the kink-free sub-steps use ``_frozen_law``)."""
    f = 0.0
    for j in range(sidx.shape[0]):
        e = sidx[j]
        f += static_force(kinds[e], P[e, 0], P[e, 1], u)
    for j in range(ridx.shape[0]):
        e = ridx[j]
        f += rate_force(kinds[e], P[e, 0], v)
    return f


@njit(cache=True, inline="always", error_model="numpy")
def _branches(T, ns, u, v):
    """Bit mask (bit j for static element j of the tuple T of ``_static_elements``,
    ns elements) of the stops engaged at (u, v): the law's flag, or at u
    exactly on a kink the side v moves to (a step restarts there after a
    crossing)."""
    rm = 0
    for j in range(ns):
        kd = T[3 * j]
        if kd == _STOP_UP or kd == _STOP_DOWN:
            a = T[3 * j + 2]
            if u == a:
                on = stop_engaged(kd, 0.0, v)  # the direction of motion
            else:
                on = stop_engaged(kd, a, u)
            if on:
                rm |= 1 << j
    return rm


@njit(cache=True, inline="always", error_model="numpy")
def _kink_cross(T, ns, rm, h, u0, v0, u1, v1, umin, umax):
    """First kink crossing of a sub-step integrated on the branches rm (T, ns:
    the static elements, ``_static_elements``).

    umin, umax: range of u over the RK4 stage points and the end. A stop
    whose flag differs at some stage point from its branch was crossed; its
    crossing is the first s in (0, 1] where the Hermite interpolant of the
    sub-step leaves the branch (a 16-point scan, then bisection to
    ``_KINK_S_TOL``). Returns
    (s, j) of the earliest crossing, (2.0, -1) if none (also when only a
    stage point left the branch but the interpolant does not: a graze)."""
    s_best = 2.0
    j_best = -1
    for j in range(ns):
        kd = T[3 * j]
        if not (kd == _STOP_UP or kd == _STOP_DOWN) or T[3 * j + 1] == 0.0:
            continue
        a = T[3 * j + 2]
        on = (rm >> j) & 1 != 0
        if on == stop_engaged(kd, a, umin) and on == stop_engaged(kd, a, umax):
            continue
        sx = _branch_exit(kd, a, on, h, u0, v0, u1, v1, s_best)
        if sx < s_best:
            s_best = sx
            j_best = j
    return s_best, j_best


@njit(cache=True, inline="always", error_model="numpy")
def _cubic_root_in(u0, d0, b3, c3, a, lo, hi, glo, ghi):
    """Root of g(s) = H(s) - a in [lo, hi] for the cubic H(s) = u0 + s (d0 +
    s (b3 + s c3)), monotone there with g(lo) = glo and g(hi) = ghi of the
    other sign:
    Newton from the secant point, kept inside the shrinking bracket (a
    bisection where it would leave it), to ``_KINK_S_TOL``."""
    up = ghi > glo
    s = lo - glo * (hi - lo) / (ghi - glo) if ghi != glo else 0.5 * (lo + hi)
    for _ in range(60):
        g = u0 + s * (d0 + s * (b3 + s * c3)) - a
        if (g > 0.0) == up:
            hi = s
        else:
            lo = s
        dg = d0 + s * (2.0 * b3 + 3.0 * s * c3)
        sn = s - g / dg if dg != 0.0 else 0.5 * (lo + hi)
        if not (lo <= sn <= hi):
            sn = 0.5 * (lo + hi)
        if abs(sn - s) <= _KINK_S_TOL or hi - lo <= _KINK_S_TOL:
            return sn
        s = sn
    return s


@njit(cache=True, inline="always", error_model="numpy")
def _branch_exit(kd, a, on, h, u0, v0, u1, v1, s_max):
    """First fraction s in [0, 1] of a sub-step at which its cubic Hermite
    interpolant H(s) leaves the branch on = stop_engaged(kd, a, u); 2.0 if
    it does not leave it or only after s_max.

    H is split at its turning points (the roots of the quadratic H') into at
    most three monotone pieces; the first piece that starts on the branch
    and ends off it holds the exit, solved by ``_cubic_root_in``. A piece
    that starts off the branch and ends off it (a sub-step started a
    root's error short of the kink it was restarted on, moving back) gives
    s = 0: the branch is left at once."""
    d0, b3, c3 = _hermite_cubic(h, u0, v0, u1, v1)
    r1, r2 = _hermite_stationary(d0, b3, c3, False)
    lo = 0.0
    glo = u0 - a
    off_lo = stop_engaged(kd, a, u0) != on
    for piece in range(3):
        hi = r1 if piece == 0 else (r2 if piece == 1 else 1.0)
        if hi <= lo or hi > 1.0:
            continue
        uh = u0 + hi * (d0 + hi * (b3 + hi * c3))
        ghi = uh - a
        off_hi = stop_engaged(kd, a, uh) != on
        if off_hi:
            if lo >= s_max:
                return 2.0
            if off_lo:
                if lo == 0.0:
                    return 0.0
            else:
                return _cubic_root_in(u0, d0, b3, c3, a, lo, hi, glo, ghi)
        lo = hi
        glo = ghi
        off_lo = off_hi
    return 2.0


@njit(cache=True, error_model="numpy")
def _state_update(zk, zp, z, u, du):
    """Force of the state element after an increment du from (u, z); 0 without one
    (zp: its parameters as ``_state_params`` holds them; zk = _ZK_STUCK: the
    stuck Jenkins branch z + k1 du, k1 = zp[0])."""
    if zk == _ZK_STUCK:
        return z + zp[0] * du
    if zk == _JENKINS:
        return jenkins_update(zp[0], zp[1], zp[2], z, du, 0.0)
    if zk == _VALANIS:
        return _valanis_step_ab(zp[0], zp[1], zp[2], zp[3], zp[4], zp[5], u, z, du)
    return 0.0


@njit(cache=True, inline="always", error_model="numpy")
def _state_params(zk, p0, p1, p2, p3):
    """The state element's parameters p0..p3 (kind zk) as the scalar sub-step
    paths pass them to ``_state_update``: one tuple of six floats, for Valanis
    (E0, Et, a, b, Q, B) with the coefficients of
    ``elements.valanis_coefficients`` computed here once, not per update;
    else (p0, p1, p2, p3, 0, 0)."""
    if zk == _VALANIS:
        a, b, q, bb = _valanis_coefficients(p0, p1, p2, p3)
        return (p0, p1, a, b, q, bb)
    return (p0, p1, p2, p3, 0.0, 0.0)


@njit(cache=True, inline="always", error_model="numpy")
def _static_elements(kinds, Q, sidx, l):
    """The static elements sidx (at most ``_NS_MAX``, ``_structure``) of lane l
    of the lane parameters Q[n_el, 4, nl] (a single system: P.reshape((n_el,
    4, 1)), l = 0) as one float64 tuple of 3 _NS_MAX entries: (kind, Q[e, 0,
    l], Q[e, 1, l]) per element in sidx order, zeros after. The scalar
    sub-step paths read the stops, the fused law and the stick test's force
    from it: a call that passes an array costs its reference counts (a fifth
    of the saturation benchmark's time, with the arrays)."""
    T = _STATIC_ZERO
    for j in range(sidx.shape[0]):
        e = sidx[j]
        T = tuple_setitem(T, 3 * j, float(kinds[e]))
        T = tuple_setitem(T, 3 * j + 1, Q[e, 0, l])
        T = tuple_setitem(T, 3 * j + 2, Q[e, 1, l])
    return T


@njit(cache=True, inline="always", error_model="numpy")
def _static_sum(T, ns, u):
    """Sum of the static element forces [N] at u [m] of the tuple T of
    ``_static_elements`` (ns elements), in its order (the stick test's
    elastic force: the rate forces vanish at v = 0)."""
    f = 0.0
    for j in range(ns):
        f += static_force(int(T[3 * j]), T[3 * j + 1], T[3 * j + 2], u)
    return f


@njit(cache=True, inline="always", error_model="numpy")
def _rate_law(kinds, Q, ridx, l):
    """Viscous and quadratic damping parameters of lane l of Q[n_el, 4, nl]
    summed: (cv [N s/m], cq [N s^2/m^2])."""
    cv = 0.0
    cq = 0.0
    for j in range(ridx.shape[0]):
        e = ridx[j]
        if kinds[e] == _VISCOUS:
            cv += Q[e, 0, l]
        elif kinds[e] == _QUADRATIC:
            cq += Q[e, 0, l]
    return cv, cq


@njit(cache=True, inline="always", error_model="numpy")
def _frozen_law(T, ns, cv, cq, rm):
    """The static and rate forces on the frozen stop branches rm as one law,
    ks u - fo + kc u^3 + ka atan(ba u) + cv v + cq v |v| [N] (u [m], v [m/s]):
    springs and the engaged stops' branches (``elements.stop_branch_force``,
    dk (u - a), linear in u) fused into ks, fo; cubic parameters summed; the
    ARCTAN element, at most one (``_structure``), as it is (T, ns: the static
    elements, ``_static_elements``; cv, cq: ``_rate_law``). Returns (ks, fo, kc,
    ka, ba, cv, cq)."""
    ks = 0.0
    fo = 0.0
    kc = 0.0
    ka = 0.0
    ba = 0.0
    for j in range(ns):
        kd = T[3 * j]
        if kd == _SPRING:
            ks += T[3 * j + 1]
        elif kd == _STOP_UP or kd == _STOP_DOWN:
            if (rm >> j) & 1 != 0:
                ks += T[3 * j + 1]
                fo += T[3 * j + 1] * T[3 * j + 2]
        elif kd == _CUBIC:
            kc += T[3 * j + 1]
        elif kd == el.ARCTAN:
            ka = T[3 * j + 1]
            ba = T[3 * j + 2]
    return ks, fo, kc, ka, ba, cv, cq


@njit(inline="always", error_model="numpy")
def _frozen_accel(law, minv, p, u, v, zs, ffric):
    """Acceleration [m/s^2] under the fused law of ``_frozen_law``: (p - law(u,
    v) - zs - ffric) / m."""
    ks, fo, kc, ka, ba, cv, cq = law
    f = static_force(_SPRING, ks, 0.0, u) - fo + static_force(_CUBIC, kc, 0.0, u)
    if ka != 0.0:
        f += static_force(el.ARCTAN, ka, ba, u)
    f += rate_force(_VISCOUS, cv, v) + rate_force(_QUADRATIC, cq, v)
    return (p - f - zs - ffric) * minv


@njit(cache=True, inline="always", error_model="numpy")
def _rk4(law, zk, zp, minv, ffric, u, v, z, h, pa, pb, pc):
    """One classical RK4 step of length h under the fused law ``law`` of
    ``_frozen_law`` (the stops frozen on their branches); pa, pb, pc = p(t),
    p(t+h/2), p(t+h); ffric = frozen Coulomb force; zk, zp: the state
    element (``_state_update``). Returns (u, v, z) at t+h and the range
    (umin, umax) of u over the stage points after the first and the end.
    Scalars only: a scalar call that passes arrays costs more than the step
    (their reference counts)."""
    hh = 0.5 * h
    a1 = _frozen_accel(law, minv, pa, u, v, z, ffric)
    u2 = u + hh * v
    v2 = v + hh * a1
    zs = _state_update(zk, zp, z, u, u2 - u)
    a2 = _frozen_accel(law, minv, pb, u2, v2, zs, ffric)
    u3 = u + hh * v2
    v3 = v + hh * a2
    zs = _state_update(zk, zp, z, u, u3 - u)
    a3 = _frozen_accel(law, minv, pb, u3, v3, zs, ffric)
    u4 = u + h * v3
    v4 = v + h * a3
    zs = _state_update(zk, zp, z, u, u4 - u)
    a4 = _frozen_accel(law, minv, pc, u4, v4, zs, ffric)
    h6 = h / 6.0
    un = u + h6 * (v + 2.0 * (v2 + v3) + v4)
    vn = v + h6 * (a1 + 2.0 * (a2 + a3) + a4)
    zn = _state_update(zk, zp, z, u, un - u)
    umin = min(min(u2, u3), min(u4, un))
    umax = max(max(u2, u3), max(u4, un))
    return un, vn, zn, umin, umax


@njit(cache=True, error_model="numpy")
def _kink_locate(
    law,
    zk,
    zp,
    minv,
    ffric,
    u,
    v,
    z,
    hs,
    hx,
    a,
    p_amp,
    f0,
    half_beta,
    ta,
    pa,
):
    """Sub-step length hx in (0, hs] at which the sub-step under the fused law
    ``law`` (``_frozen_law`` of its stop branches) reaches the kink u = a:
    root of g(hx) = u_RK4(hx) - a for an RK4 sub-step started at ta, from
    the Hermite estimate hx, to 1e-13 of hs. The first iteration is Newton's
    with d u / d hx = v; the later ones are secant steps through the last
    two iterates (dg/dhx differs from v by O(h^4), so Newton's with v would
    converge only linearly). Returns (hx, u, v, z) there
    (u = a exactly)."""
    ux = a
    vx = v
    zx = z
    hp = -1.0
    gp = 0.0
    for _ in range(8):
        pbx = _excite(p_amp, f0, half_beta, ta + 0.5 * hx)
        pcx = _excite(p_amp, f0, half_beta, ta + hx)
        ux, vx, zx, _, _ = _rk4(law, zk, zp, minv, ffric, u, v, z, hx, pa, pbx, pcx)
        g = ux - a
        slope = (g - gp) / (hx - hp) if hp >= 0.0 and hx != hp else vx
        if slope == 0.0:
            break
        hp = hx
        gp = g
        hn = hx - g / slope
        if hn > hs:
            hn = hs
        if hn <= 0.0:
            hn = 0.5 * hx
        if abs(hn - hx) <= 1e-13 * hs:
            break
        hx = hn
    return hx, a, vx, zx


@njit(cache=True, inline="always", error_model="numpy")
def _z_commit(zk, zp, z, h, u0, v0, u1, v1):
    """State element force after a (sub-)step of length h from (u0, v0, z) to
    (u1, v1): the increment u1 - u0, split at the turning point (Hermite
    extremum) if v changes sign, so that each part is monotone."""
    if zk < 0:
        return 0.0
    if v0 * v1 < 0.0:
        _, um = hermite_extremum(h, u0, v0, u1, v1)
        zm = _state_update(zk, zp, z, u0, um - u0)
        return _state_update(zk, zp, zm, um, u1 - um)
    return _state_update(zk, zp, z, u0, u1 - u0)


@njit(inline="always", error_model="numpy")
def _jenkins_stuck(fs, z, v):
    """True where a Jenkins element of slip force fs [N] at force z [N], the
    motion at velocity v [m/s], sticks: |z| < Fs, or at a slip limit and
    moving back from it."""
    return (abs(z) < fs) | ((z >= fs) & (v < 0.0)) | ((z <= -fs) & (v > 0.0))


@njit(inline="always", error_model="numpy")
def _slip_onsets(k1, fs, z, u):
    """Displacements (a_lo, a_hi) [m] at which a Jenkins element stuck at
    (u, z) starts to slip: u + (-Fs - z) / k1 and u + (Fs - z) / k1."""
    return u - (fs + z) / k1, u + (fs - z) / k1


@njit(cache=True, inline="always", error_model="numpy")
def _jenkins_branch(zk, k1, fs, s, z, v):
    """The state law of a sub-step starting at (z, v): ``_ZK_STUCK`` where an
    exact Jenkins element (s = 0) is stuck (``_jenkins_stuck``), else zk. Its
    force z(t) has a slope discontinuity where it starts to slip (dz/dt =
    k1 v, then 0): ``_kink_step`` ends the sub-step there like at a stop's
    kink."""
    if zk == _JENKINS and s == 0.0 and k1 > 0.0 and _jenkins_stuck(fs, z, v):
        return _ZK_STUCK
    return zk


# the tracker as the lane kernel and the scalar kink path inline it (no call with
# array arguments per peak or sub-step)
_tracker_peak_inline = _inlined(tracker_peak, hermite_extremum=_inlined(hermite_extremum))
_tracker_step_inline = _inlined(
    tracker_step, tracker_sample=_inlined(tracker_sample), tracker_peak=_tracker_peak_inline
)


@njit(cache=True, error_model="numpy")
def _kink_step(T, ns, cv, cq, zk, zp, minv, p_amp, f0, half_beta, n, h, t_settle, u, v, z, tr, j):
    """Step n (t = n h to (n+1) h) without crossing a kink: sub-steps on
    frozen stop branches (and a stuck exact Jenkins element on its stuck
    branch), each ended at the first kink crossing or slip onset and
    restarted there on the other branch; at most _MAX_SUB crossings per step.

    The crossing is the root s of the sub-step's Hermite interpolant
    (``_kink_cross`` / ``_branch_exit``); the sub-step is redone by RK4 to
    s hs, and the next one starts there with that stop's branch flipped (not
    re-read from u, which the root misses by the interpolant's O(h^4): the
    force is continuous at a kink, so switching the branch a time dt early
    or late costs O(dk v dt^2 / m) = O(h^8) per crossing). Registers every
    sub-step in tracker row j and commits the state element per sub-step.
    T, ns: the static elements (``_static_elements``); cv, cq: ``_rate_law``; no
    other array than tr, so that a call costs no more reference counts.
    Returns (u, v, z)."""
    ta = n * h
    tc = (n + 1.0) * h
    pa = _excite(p_amp, f0, half_beta, ta)
    pb = _excite(p_amp, f0, half_beta, (n + 0.5) * h)
    pc = _excite(p_amp, f0, half_beta, tc)
    rm = _branches(T, ns, u, v)
    law = _frozen_law(T, ns, cv, cq, rm)
    for nsub in range(_MAX_SUB + 1):
        hs = tc - ta
        zks = _jenkins_branch(zk, zp[0], zp[1], zp[2], z, v)
        un, vn, zn, umin, umax = _rk4(law, zks, zp, minv, 0.0, u, v, z, hs, pa, pb, pc)
        sx, jx = _kink_cross(T, ns, rm, hs, u, v, un, vn, umin, umax)
        onset = False
        z_on = 0.0
        if zks == _ZK_STUCK:  # the slip onsets u = u_n + (+-Fs - z_n) / k1, as kinks
            a_lo, a_hi = _slip_onsets(zp[0], zp[1], z, u)
            if umax > a_hi:
                sj = _branch_exit(_STOP_UP, a_hi, False, hs, u, v, un, vn, sx)
                if sj < sx:
                    sx, onset, z_on = sj, True, zp[1]
            if umin < a_lo:
                sj = _branch_exit(_STOP_DOWN, a_lo, False, hs, u, v, un, vn, sx)
                if sj < sx:
                    sx, onset, z_on = sj, True, -zp[1]
        if sx > 1.0 or nsub == _MAX_SUB:
            zn = _z_commit(zk, zp, z, hs, u, v, un, vn)
            _tracker_step_inline(tr, j, t_settle, ta, u, v, tc, un, vn)
            return un, vn, zn
        if sx == 0.0:  # the branch is left at the start: switch it, no sub-step
            if onset:
                z = z_on
            else:
                rm ^= 1 << jx
                law = _frozen_law(T, ns, cv, cq, rm)
            continue
        hx = sx * hs
        tx = ta + hx
        px = _excite(p_amp, f0, half_beta, tx)
        pbx = _excite(p_amp, f0, half_beta, ta + 0.5 * hx)
        ux, vx, _, _, _ = _rk4(law, zks, zp, minv, 0.0, u, v, z, hx, pa, pbx, px)
        # at a slip onset the element force is the slip force exactly (the next
        # sub-step starts slipping); at a stop's kink the stuck branch has not
        # reached it (the onset would have come first): the return map's force
        zx = z_on if onset else _z_commit(zk, zp, z, hx, u, v, ux, vx)
        if not onset:
            rm ^= 1 << jx
            law = _frozen_law(T, ns, cv, cq, rm)
        _tracker_step_inline(tr, j, t_settle, ta, u, v, tx, ux, vx)
        u = ux
        v = vx
        z = zx
        ta = tx
        pa = px
        pb = _excite(p_amp, f0, half_beta, ta + 0.5 * (tc - ta))
    return u, v, z


@njit(cache=True, error_model="numpy")
def _bad(u, v, ulim):
    """0 if the state is acceptable, else the status code."""
    a = abs(u)
    if a <= ulim and a < _INF and abs(v) < _INF:
        return 0
    if a < _INF and abs(v) < _INF:
        return STATUS_DIVERGED
    return STATUS_NON_FINITE


# --------------------------------------------------------------------------
# resonant cycle: Fourier projections and force-state snapshot
# --------------------------------------------------------------------------
# Every system keeps a ring of its last step ends (u, v and the state element
# force z) in RB[NB, nf, nl] (NB a power of two, at least two cycles of the
# sweep's lowest frequency). A cycle is an excitation cycle n <= c(t) < n + 1,
# c(t) = t (f0 + hb t) the phase in cycles. When the cycle b that holds the
# largest peak of a side (maxima, minima) has been followed by one complete
# cycle without a larger peak, its step ends are copied into a second ring of
# that side, SR[side, NB / 2, nf, nl] (``_cycle_save``); a later larger peak
# replaces them. The cycle the system reports is evaluated once, at its end
# (``_cycle_record``). So per step only the stores into the ring run, per
# standing maximum a copy of one cycle, per system one evaluation.

_NSNAP = 32  # force-state snapshot points per cycle
#: points of the force-state snapshot per resonant cycle (``SweepResult.fs_u`` etc.)
SNAPSHOT_POINTS = _NSNAP
_NREC = 6 + 3 * _NSNAP  # U_1..U_3 (re, im), then u, v, r at the snapshot points
_NB_MAX = 2**15  # ring length cap [steps]: longer cycles give NaN


@njit(cache=True, error_model="numpy")
def _time_at(x, f0, hb):
    """Time [s] at which the phase t (f0 + hb t) reaches x cycles (x >= 0)."""
    return 2.0 * x / (f0 + math.sqrt(f0 * f0 + 4.0 * hb * x))


@njit(cache=True, error_model="numpy")
def _hermite_uv(h, u0, v0, u1, v1, s):
    """Cubic Hermite interpolant on [0, h] through (u0, v0), (u1, v1) and its
    derivative at fraction s: (u, u') with errors O(h^4), O(h^3)."""
    d0 = h * v0
    dd = u1 - u0
    b3 = 3.0 * dd - 2.0 * d0 - h * v1
    c3 = d0 + h * v1 - 2.0 * dd
    return u0 + s * (d0 + s * (b3 + s * c3)), (d0 + s * (2.0 * b3 + 3.0 * s * c3)) / h


@njit(cache=True, error_model="numpy")
def _ring_state(RB, mask, l, lo, hi, h, t):
    """(u, v, node) at time t from the ring: the Hermite interpolant of the step
    from node j = floor(t / h), clamped to [lo, hi] (t may lie a rounding error
    outside the step)."""
    j = int(math.floor(t / h))
    if j < lo:
        j = lo
    if j > hi:
        j = hi
    a = j & mask
    b = (j + 1) & mask
    u, v = _hermite_uv(h, RB[a, 0, l], RB[a, 1, l], RB[b, 0, l], RB[b, 1, l], t / h - j)
    return u, v, j


@njit(cache=True, inline="always", error_model="numpy")
def _proj(t, u, v, b, f0, hb, g):
    """The integrands of the projections onto harmonics k = 1, 2, 3 at time t
    into g[12]: G_k = u f e^{-2 pi i k (c(t) - b)} (re, im at g[2k-2], g[2k-1])
    and their time derivatives G'_k (at g[6 + 2k-2], g[6 + 2k-1]; from u' = v),
    c the phase in cycles and f the instantaneous frequency; U_k = 2 *
    integral of G_k over the cycle. One sin/cos pair, the rest by the angle
    sum formulas."""
    f = f0 + 2.0 * hb * t
    x = _TWO_PI * (t * (f0 + hb * t) - b)
    c1 = math.cos(x)
    s1 = math.sin(x)
    c2 = c1 * c1 - s1 * s1
    s2 = 2.0 * s1 * c1
    a = v * f + u * 2.0 * hb
    uf = u * f
    for k in range(1, 4):
        if k == 1:
            cs, sn = c1, s1
        elif k == 2:
            cs, sn = c2, s2
        else:
            cs, sn = c2 * c1 - s2 * s1, s2 * c1 + c2 * s1
        bb = -_TWO_PI * k * f * uf
        g[2 * k - 2] = uf * cs
        g[2 * k - 1] = -uf * sn
        g[2 * k + 4] = a * cs + bb * sn
        g[2 * k + 5] = bb * cs - a * sn


@njit(cache=True, error_model="numpy")
def _cycle_nodes(b, h, f0, hb, knode):
    """Start and end time [s] of excitation cycle b and its step ends: (t_a,
    t_b, lo, p, q) with p..q the step ends inside the cycle (q at most knode
    - 1, the last step that starts at a stored step end) and lo = p - 1."""
    t_a = _time_at(float(b), f0, hb)
    t_b = _time_at(b + 1.0, f0, hb)
    p = int(math.floor(t_a / h)) + 1
    q = int(math.ceil(t_b / h)) - 1
    if q > knode - 1:
        q = knode - 1
    return t_a, t_b, p - 1, p, q


@njit(cache=True, error_model="numpy")
def _cycle_save(RB, mask, knode, l, b, h, f0, hb, SR, smask):
    """Copy the step ends lo..q + 1 of cycle b of ring lane l (ring RB up to
    step end knode) into the same positions (modulo smask + 1) of SR[:, :, l],
    a second ring that keeps it. Returns q + 1, the knode to evaluate it from
    SR with (``_cycle_record``), or -1 if the ring no longer holds it."""
    _, _, lo, p, q = _cycle_nodes(b, h, f0, hb, knode)
    if lo < knode - mask or lo < 0 or q < p or q + 1 - lo > smask:
        return -1
    for j in range(lo, q + 2):
        for c in range(RB.shape[1]):
            SR[j & smask, c, l] = RB[j & mask, c, l]
    return q + 1


@njit(cache=True, error_model="numpy")
def _cycle_record(RB, mask, knode, l, b, h, f0, hb, p_amp, kinds, P, sidx, ridx, iz, ic, row):
    """Evaluate excitation cycle b of ring lane l (nodes up to knode stored)
    into row[_NREC]; NaN if the ring no longer holds the cycle.

    row[0:6] = re, im of U_1, U_2, U_3 [m], the complex Fourier amplitudes of
    u over the cycle (u ~ Re sum_k U_k e^{i k phi}): U_k = (1/pi) * integral of
    u e^{-i k phi} d phi, by the composite trapezoid rule in t on the step ends
    with the Euler-Maclaurin end correction h^2/12 (G'_first - G'_last) (the
    integral of the cubic Hermite interpolant of the integrand; error O(h^4))
    and the partial steps at the two cycle ends by the same rule on the
    interpolated state (O(h^5)). row[6 + j], row[6 + 32 + j], row[6 + 64 + j]
    = u [m], v [m/s], r [N] at phi = 2 pi (b + j / 32): u, v the Hermite
    interpolant of the step (O(h^4), O(h^3)), r = p - m a the engine's force
    evaluation there: static and rate element forces, the state element force
    from the step start (split at a turning point) and the Coulomb force (Fc
    sgn(v); at v = 0 the stick force, so r = p)."""
    t_a, t_b, lo, p, q = _cycle_nodes(b, h, f0, hb, knode)
    hi = q
    if lo < knode - mask or lo < 0 or q < p:
        for c in range(_NREC):
            row[c] = _NAN
        return
    ua, va, _ = _ring_state(RB, mask, l, lo, hi, h, t_a)
    ub, vb, _ = _ring_state(RB, mask, l, lo, hi, h, t_b)
    g = np.empty(12)
    acc = np.zeros(6)
    for j in range(p, q + 1):
        _proj(j * h, RB[j & mask, 0, l], RB[j & mask, 1, l], b, f0, hb, g)
        for c in range(6):
            acc[c] += g[c]
    gp = np.empty(12)
    gq = np.empty(12)
    ga = np.empty(12)
    gb = np.empty(12)
    _proj(p * h, RB[p & mask, 0, l], RB[p & mask, 1, l], b, f0, hb, gp)
    _proj(q * h, RB[q & mask, 0, l], RB[q & mask, 1, l], b, f0, hb, gq)
    _proj(t_a, ua, va, b, f0, hb, ga)
    _proj(t_b, ub, vb, b, f0, hb, gb)
    ea = p * h - t_a  # partial steps at the two ends
    eb = t_b - q * h
    for c in range(6):
        # composite corrected trapezoid over [t_p, t_q], then the two end pieces
        x = h * (acc[c] - 0.5 * (gp[c] + gq[c])) + h * h / 12.0 * (gp[6 + c] - gq[6 + c])
        x += 0.5 * ea * (ga[c] + gp[c]) + ea * ea / 12.0 * (ga[6 + c] - gp[6 + c])
        x += 0.5 * eb * (gq[c] + gb[c]) + eb * eb / 12.0 * (gq[6 + c] - gb[6 + c])
        row[c] = 2.0 * x
    zk = kinds[iz] if iz >= 0 else -1
    ze = iz if iz >= 0 else 0
    zp = _state_params(zk, P[ze, 0], P[ze, 1], P[ze, 2], P[ze, 3])
    fc = P[ic, 0] if ic >= 0 else 0.0
    for s in range(_NSNAP):
        ts = _time_at(b + s / _NSNAP, f0, hb)
        us, vs, j = _ring_state(RB, mask, l, lo, hi, h, ts)
        zs = 0.0
        if zk >= 0:
            a = j & mask
            zs = _z_commit(
                zk,
                zp,
                RB[a, 2, l],
                ts - j * h,
                RB[a, 0, l],
                RB[a, 1, l],
                us,
                vs,
            )
        r = _elastic_rate(kinds, P, sidx, ridx, us, vs) + zs
        if ic >= 0:
            if vs > 0.0:
                r += fc
            elif vs < 0.0:
                r -= fc
            else:  # at rest: the stick force, limited to +-Fc
                fr = p_amp * sin2pi(s / _NSNAP) - r
                r += min(max(fr, -fc), fc)
        row[6 + s] = us
        row[6 + _NSNAP + s] = vs
        row[6 + 2 * _NSNAP + s] = r


@njit(cache=True, inline="always", error_model="numpy")
def _peak_cycle(tr, l, side, f0, hb):
    """Excitation cycle of the largest peak of a side (0 maxima, 1 minima) of
    tracker row l; -1 if it has none."""
    o = 10 * side
    tp = tr[l, o + 1]
    if not (tr[l, o] > -_INF) or tp != tp:
        return -1
    return int(math.floor(tp * (f0 + hb * tp)))


@njit(cache=True, error_model="numpy")
def _cycle_closed(RB, mask, knode, l, ncl, tr, SR, smask, SV, SK, h, f0, hb):
    """Cycle ncl of lane l ended at step end knode: a side whose largest peak
    lies in the cycle before it (which no later peak has beaten for a whole
    cycle) keeps that cycle's step ends in SR[side] (``_cycle_save``; SV[l,
    side] = its number, SK[l, side] = the step end to evaluate it from)."""
    for side in range(2):
        b = _peak_cycle(tr, l, side, f0, hb)
        if b >= 0 and b == ncl - 1 and SV[l, side] != b:
            SK[l, side] = _cycle_save(RB, mask, knode, l, b, h, f0, hb, SR[side], smask)
            SV[l, side] = b


@njit(cache=True, error_model="numpy")
def _cycle_result(
    RB, mask, knode, l, ncur, tr, SR, smask, SV, SK, h, f0, hb, p_amp, kinds, P, sidx, ridx, iz, ic, rec
):
    """Record of the resonant cycle of lane l at its end (step end knode, cycle
    ncur open) into rec[_NREC] (left NaN if none): the cycle of the largest
    peak on the side ``tracker_result`` takes f_res from, evaluated from the
    copy kept in SR or, if it has not stood for a cycle yet, from the ring;
    none if that side's extreme is a sample rather than a peak, if the
    response is constant, or if the cycle is still open (a peak in the last
    cycle)."""
    pmax = tr[l, 0]
    smax = tr[l, 20]
    pmin = tr[l, 10]
    smin = tr[l, 22]
    ymax = pmax if pmax >= smax else smax
    ymin = pmin if pmin >= smin else smin
    if not (ymax > -_INF and ymin > -_INF) or ymax == -ymin:
        return
    side = 0 if abs(ymax) >= abs(ymin) else 1
    if tr[l, 10 * side] < tr[l, 20 + 2 * side]:
        return
    b = _peak_cycle(tr, l, side, f0, hb)
    if b < 0 or b >= ncur:
        return
    if SV[l, side] == b:
        if SK[l, side] >= 0:
            _cycle_record(
                SR[side], smask, SK[l, side], l, b, h, f0, hb, p_amp, kinds, P, sidx, ridx, iz, ic, rec
            )
    else:
        _cycle_record(RB, mask, knode, l, b, h, f0, hb, p_amp, kinds, P, sidx, ridx, iz, ic, rec)


@njit(cache=True, error_model="numpy")
def _ring_length(idx, f_start, f_end, h):
    """Ring length (power of two, <= _NB_MAX) holding two cycles of the lowest
    frequency of every system idx[l] >= 0, plus a margin."""
    spc = 0.0
    for l in range(idx.shape[0]):
        i = idx[l]
        if i >= 0:
            spc = max(spc, 1.0 / (min(f_start[i], f_end[i]) * h[i]))
    nb = 64
    while nb < 2.0 * spc + 8.0 and nb < _NB_MAX:
        nb *= 2
    return nb


# --------------------------------------------------------------------------
# one system
# --------------------------------------------------------------------------

# rows of the lane work array W[_NW, nl] (A1..A4 and V2..V4 must stay contiguous)
(
    _U,
    _V,
    _Z,
    _UO,
    _VO,
    _US,
    _V2,
    _V3,
    _V4,
    _A1,
    _A2,
    _A3,
    _A4,
    _PA,
    _PB,
    _PC,
    _MINV,
    _AMP,
    _F0,
    _HB,
    _H,
    _TS,
    _ULIM,
    _EV,
    _SMAX,
    _TMAX,
    _SMIN,
    _TMIN,
    _ALIVE,
    _KS,
    _CV,
    _CQ,
    _ZN,
    _FF,
    _STK,
    _CS,
    _FX,
    _CST,
    _NS,
    _DONE,
    _UMN,
    _UMX,
    _KX,
    _ZK,
    _CN,
    _CYC,
    _VX,
    _VA,
    _VB,
    _VQ,
    _VBB,
    _NW,
) = range(52)


# state-element modes of the lane kernel (constants inside the lane loops)
_ZM_NONE = 0  # no state element: the stage force is p - frozen Coulomb force
_ZM_JENKINS_EXACT = 1  # Jenkins with s = 0 in every lane: the exact return map
_ZM_JENKINS = 2
_ZM_VALANIS = 3
_ZM_VALANIS_RK4 = 4  # the Valanis element's RK4 step only (lanes redo those that need the map)


@njit(cache=True, error_model="numpy")
def _lane_zforce(zmode, q0, q1, q2, q3, z, u, du):
    """Force of a lane's state element (parameters q0..q3) after an increment
    du from (u, z); zmode a constant (not _ZM_NONE)."""
    if zmode == _ZM_JENKINS_EXACT:
        return jenkins_update(q0, q1, 0.0, z, du, 0.0)
    if zmode == _ZM_JENKINS:
        return jenkins_update(q0, q1, q2, z, du, 0.0)
    if zmode == _ZM_VALANIS_RK4:  # q0..q3: E0, Et and the coefficients a, b
        return _valanis_rk4_ab(q0, q1, q2, q3, u, z, du)
    return valanis_update(q0, q1, q2, q3, u, z, du)


@njit(cache=True, error_model="numpy")
def _lanes_setup(
    idx,
    kinds,
    sidx,
    ridx,
    iz,
    ic,
    pars,
    m,
    p_amp,
    f_start,
    f_end,
    duration,
    n_steps,
    h,
    t_settle,
    u_init,
    v_init,
    z_init,
    u_limit,
    Q,
    W,
    tr,
    nl,
):
    """Fill the lane parameters Q[n_el, 4, nl], work rows W[_NW, nl] (zeros on
    entry) and tracker rows tr[nl, _NT] of a group; padding lanes copy the
    first system's parameters and stay at rest."""
    i0 = idx[0]
    n_el = kinds.shape[0]
    for l in range(nl):
        i = idx[l]
        src = i if i >= 0 else i0
        for e in range(n_el):
            for c in range(4):
                Q[e, c, l] = pars[src, e, c]
        W[_MINV, l] = 1.0 / m[src]
        W[_F0, l] = f_start[src]
        W[_HB, l] = 0.5 * (f_end[src] - f_start[src]) / duration[src]
        W[_H, l] = h[src]
        W[_TS, l] = t_settle[src]
        W[_ULIM, l] = _INF
        tracker_init(tr, l)
        if i >= 0:
            W[_ALIVE, l] = 1.0
            W[_NS, l] = n_steps[i]
            W[_AMP, l] = p_amp[i]
            W[_ULIM, l] = u_limit[i]
            W[_U, l] = u_init[i]
            W[_V, l] = v_init[i]
            W[_Z, l] = z_init[i] if iz >= 0 else 0.0
            tracker_sample(tr, l, W[_TS, l], 0.0, W[_U, l])
        W[_SMAX, l] = tr[l, 20]
        W[_TMAX, l] = tr[l, 21]
        W[_SMIN, l] = tr[l, 22]
        W[_TMIN, l] = tr[l, 23]
        W[_PA, l] = W[_AMP, l] * sin2pi(0.0)
        if ic >= 0 and i >= 0:
            T = _static_elements(kinds, Q, sidx, l)
            ns = sidx.shape[0]
            stk, cs = _coulomb_start(T, ns, Q[ic, 0, l], W[_PA, l], W[_U, l], W[_V, l], 0.0)
            W[_STK, l] = 1.0 if stk else 0.0
            W[_CS, l] = cs
            W[_FF, l] = cs * Q[ic, 0, l]
            W[_CST, l] = _static_sum(T, ns, W[_U, l]) + 0.0


@njit(cache=True, error_model="numpy")
def _lanes_fuse(W, Q, kinds, sidx, ridx, nl):
    """Sum the SPRING, VISCOUS and QUADRATIC parameters into W[_KS], W[_CV],
    W[_CQ] (their laws are linear in the parameter: several elements of a
    kind act as one with the summed parameter). Returns (oidx, no, e1, k1):
    the other static elements oidx[:no] (CUBIC, ARCTAN, stops), and the first
    of them, e1 of kind k1, if it is fused into the stage finish (a CUBIC or
    a stop; k1 = -1 otherwise)."""
    oidx = np.empty(sidx.shape[0], np.int64)
    no = 0
    for j in range(sidx.shape[0]):
        e = sidx[j]
        if kinds[e] == _SPRING:
            for l in range(nl):
                W[_KS, l] += Q[e, 0, l]
        else:
            oidx[no] = e
            no += 1
    for j in range(ridx.shape[0]):
        e = ridx[j]
        row = _CV if kinds[e] == _VISCOUS else _CQ
        for l in range(nl):
            W[row, l] += Q[e, 0, l]
    e1 = oidx[0] if no > 0 else 0
    k1 = kinds[e1] if no > 0 else -1
    if k1 != _CUBIC and k1 != _STOP_UP and k1 != _STOP_DOWN:
        k1 = -1
    return oidx, no, e1, k1


@njit(inline="always", error_model="numpy")
def _one_sweep(W, nl):
    """True if every lane has lane 0's f_start, rate and step (padding lanes
    copy the first system's)."""
    same = True
    for l in range(nl):
        same &= (W[_F0, l] == W[_F0, 0]) & (W[_HB, l] == W[_HB, 0]) & (W[_H, l] == W[_H, 0])
    return same


@njit(inline="always", error_model="numpy")
def _step_sines(W, k, l):
    """sin(phi) at t + h/2 and t + h of step k of lane l's sweep (closed-form
    phase, as ``_excite``)."""
    hl = W[_H, l]
    tb = (k + 0.5) * hl
    tc = (k + 1.0) * hl
    return sin2pi(tb * (W[_F0, l] + W[_HB, l] * tb)), sin2pi(tc * (W[_F0, l] + W[_HB, l] * tc))


@njit(inline="always", error_model="numpy")
def _lanes_excite(W, k, cpa, cpc, cz, one_sweep, nl):
    """Excitation at t + h/2 (W[_PB]) and t + h (W[cpc]) of step k (closed-form
    phase); stage 1 starts with W[_A1] = p(t) - z - frozen Coulomb force.
    one_sweep: the lanes share f_start, rate and step (``_one_sweep``), so
    they share the phase, and its sine is evaluated once for the group (the
    same operations on the same numbers: bit for bit the per-lane result)."""
    if one_sweep:
        sb, sc = _step_sines(W, k, 0)
        for l in range(nl):
            W[_PB, l] = W[_AMP, l] * sb
            W[cpc, l] = W[_AMP, l] * sc
            W[_A1, l] = W[cpa, l] - W[cz, l] - W[_FF, l]
        return
    for l in range(nl):
        sb, sc = _step_sines(W, k, l)
        W[_PB, l] = W[_AMP, l] * sb
        W[cpc, l] = W[_AMP, l] * sc
        W[_A1, l] = W[cpa, l] - W[cz, l] - W[_FF, l]


@njit(cache=True, error_model="numpy")
def _stage_accel(k1, q0, q1, ks, cv, cq, minv, f, u, v):
    """Acceleration of a stage at (u, v): (f - force of the fused element, kind
    k1 with parameters q0, q1 (k1 = -1: none; its force is then 0.0, and
    x - 0.0 is x) - summed springs ks u - rate forces) / m, f = p - z_stage -
    the other static forces. Called with k1 a constant, so that the law folds
    and the lane loop around it vectorises."""
    return (
        f
        - static_force(k1, q0, q1, u)
        - static_force(_SPRING, ks, 0.0, u)
        - rate_force(_VISCOUS, cv, v)
        - rate_force(_QUADRATIC, cq, v)
    ) * minv


@njit(inline="always", error_model="numpy")
def _lanes_valanis_exact(W, Q, jz, ru, rz, rs, rp, rd, nl):
    """After the Valanis element's RK4 step in every lane: redo with the
    engine's update (``valanis_step_ab``) the lanes whose increment W[rs] - W[ru]
    from (W[ru], W[rz]) takes the exact map, W[rd] = W[rp] - z (rp < 0:
    W[rd] = z). The flags go through row _VX, so that the first loop vectorises."""
    for l in range(nl):
        e0, et, b, q, bb = Q[jz, 0, l], Q[jz, 1, l], W[_VB, l], W[_VQ, l], W[_VBB, l]
        W[_VX, l] = _valanis_exact(e0, et, b, q, bb, W[ru, l], W[rz, l], W[rs, l] - W[ru, l])
    for l in range(nl):
        if W[_VX, l] != 0.0:
            e0, et, a, b, q, bb = Q[jz, 0, l], Q[jz, 1, l], W[_VA, l], W[_VB, l], W[_VQ, l], W[_VBB, l]
            z = _valanis_step_ab(e0, et, a, b, q, bb, W[ru, l], W[rz, l], W[rs, l] - W[ru, l])
            W[rd, l] = W[rp, l] - z if rp >= 0 else z


@njit(cache=True, error_model="numpy")
def _stage_next(zmode, q0, q1, q2, q3, hf, u, v, z, ff, p, vs, acc):
    """Start of the next stage from the step start (u, v, z) along the current
    stage's (vs, acc) over hf = frac h: (u_s, v_s, p - z_stage), z_stage from
    the step-start state (the frozen Coulomb force ff without a state
    element). Called with zmode a constant."""
    us = u + hf * vs
    vn = v + hf * acc
    if zmode == _ZM_NONE:
        return us, vn, p - ff
    return us, vn, p - _lane_zforce(zmode, q0, q1, q2, q3, z, u, us - u)


@njit(inline="always", error_model="numpy")
def _lanes_combine(W, cu, cv, ou, ov, nl):
    """RK4 combination: the new state goes into rows (ou, ov), the old one stays
    in (cu, cv); two loops, each touching few rows, so that each vectorises."""
    for l in range(nl):
        W[ov, l] = W[cv, l] + W[_H, l] / 6.0 * (W[_A1, l] + 2.0 * (W[_A2, l] + W[_A3, l]) + W[_A4, l])
    for l in range(nl):
        W[ou, l] = W[cu, l] + W[_H, l] / 6.0 * (W[cv, l] + 2.0 * (W[_V2, l] + W[_V3, l]) + W[_V4, l])


@njit(inline="always", error_model="numpy")
def _lanes_coulomb(W, Q, tr, kinds, sidx, ridx, ic, k, cu, cv, ou, ov, cpa, nl):
    """Coulomb lanes: the vectorised step froze the friction at s Fc. Lanes
    that are stuck or whose velocity reached zero redo the step from its
    start (ou, ov) with the scalar automaton (crossing, stick test,
    breakaway, kink crossings), which also registers their samples; W[_FX]
    flags them."""
    for l in range(nl):
        fix = W[_ALIVE, l] != 0.0 and (W[_STK, l] != 0.0 or W[_CS, l] * W[cv, l] <= 0.0 or W[_KX, l] != 0.0)
        W[_FX, l] = 1.0 if fix else 0.0
        if not fix:
            continue
        fc = Q[ic, 0, l]
        if W[_STK, l] != 0.0 and abs(W[cpa, l] - W[_CST, l]) <= fc:
            # stays stuck through the step: the automaton's own test with
            # p(t + h) and the held force (cached at the stick)
            W[cu, l] = W[ou, l]
            W[cv, l] = 0.0
            continue
        _lane_to_tracker(W, tr, l)
        T = _static_elements(kinds, Q, sidx, l)
        ns = sidx.shape[0]
        cvl, cql = _rate_law(kinds, Q, ridx, l)
        un, vn, _, stk, cs, st = _coulomb_step(
            T,
            ns,
            cvl,
            cql,
            np.int64(-1),  # no state element; not a literal: one specialisation with _run_coulomb's call
            _ZP_NONE,
            fc,
            W[_MINV, l],
            W[_AMP, l],
            W[_F0, l],
            W[_HB, l],
            k,
            W[_H, l],
            W[_TS, l],
            W[ou, l],
            W[ov, l],
            0.0,
            W[_STK, l] != 0.0,
            W[_CS, l],
            W[_ULIM, l],
            tr,
            l,
        )
        _tracker_to_lane(W, tr, l)
        W[cu, l] = un
        W[cv, l] = vn
        W[_STK, l] = 1.0 if stk else 0.0
        W[_CS, l] = cs
        W[_FF, l] = 0.0 if stk else cs * fc
        if stk:
            W[_CST, l] = _static_sum(T, ns, un) + 0.0
        # st != 0: the state (beyond u_limit or non-finite) is flagged by the checks


@njit(inline="always", error_model="numpy")
def _lane_to_tracker(W, tr, l):
    """Copy lane l's running sample extremes into its tracker row."""
    tr[l, 20] = W[_SMAX, l]
    tr[l, 21] = W[_TMAX, l]
    tr[l, 22] = W[_SMIN, l]
    tr[l, 23] = W[_TMIN, l]


@njit(inline="always", error_model="numpy")
def _tracker_to_lane(W, tr, l):
    """Copy tracker row l's sample extremes back into the lane rows."""
    W[_SMAX, l] = tr[l, 20]
    W[_TMAX, l] = tr[l, 21]
    W[_SMIN, l] = tr[l, 22]
    W[_TMIN, l] = tr[l, 23]


@njit(inline="always", error_model="numpy")
def _lanes_range(W, ru, first, nl):
    """Range of u over the stage points of a step in W[_UMN], W[_UMX]: reset
    to W[ru] if first, else widened by it (models with stops only)."""
    if first:
        for l in range(nl):
            W[_UMN, l] = W[ru, l]
            W[_UMX, l] = W[ru, l]
    else:
        for l in range(nl):
            W[_UMN, l] = min(W[_UMN, l], W[ru, l])
            W[_UMX, l] = max(W[_UMX, l], W[ru, l])


@njit(inline="always", error_model="numpy")
def _lanes_kinks(W, Q, kinds, sidx, ou, ov, cz, jz, jenkins, nl):
    """Flag in W[_KX] the lanes whose step evaluated a stop on both sides of
    its kink (its flag at a stage point or the end differs from the one at
    the step start W[ou]), and with ``jenkins`` (an exact Jenkins element in
    row jz of Q, force W[cz] at the step start) those whose stuck element
    would have slipped (a stage point or the end beyond a slip onset
    u + (+-Fs - z) / k1); returns their number. One loop per stop."""
    for l in range(nl):
        W[_KX, l] = 0.0
    if jenkins:
        for l in range(nl):
            fs = Q[jz, 1, l]
            z = W[cz, l]
            a_lo, a_hi = _slip_onsets(Q[jz, 0, l], fs, z, W[ou, l])
            x = _jenkins_stuck(fs, z, W[ov, l]) & ((W[_UMX, l] > a_hi) | (W[_UMN, l] < a_lo))
            W[_KX, l] = 1.0 if x else 0.0
    for j in range(sidx.shape[0]):
        e = sidx[j]
        kd = kinds[e]
        if kd == _STOP_UP:
            for l in range(nl):
                a = Q[e, 1, l]
                x = (W[_UMN, l] <= a) if W[ou, l] > a else (W[_UMX, l] > a)
                W[_KX, l] = 1.0 if (x and Q[e, 0, l] != 0.0) else W[_KX, l]
        elif kd == _STOP_DOWN:
            for l in range(nl):
                a = Q[e, 1, l]
                x = (W[_UMX, l] >= a) if W[ou, l] < a else (W[_UMN, l] < a)
                W[_KX, l] = 1.0 if (x and Q[e, 0, l] != 0.0) else W[_KX, l]
    nk = 0
    for l in range(nl):
        nk += 1 if W[_KX, l] != 0.0 and W[_ALIVE, l] != 0.0 else 0
    return nk


@njit(cache=True, error_model="numpy")
def _lanes_kink_fix(W, Q, tr, kinds, sidx, ridx, zk, jz, k, cu, cv, ou, ov, cz, nl):
    """Lanes flagged in W[_KX] (no Coulomb element) redo the step from its
    start with ``_kink_step`` (sub-steps ended at each kink crossing), which
    registers their samples and peaks (W[_FX] = 1) and leaves the committed
    state element force in W[_ZK]."""
    for l in range(nl):
        fix = W[_KX, l] != 0.0 and W[_ALIVE, l] != 0.0
        W[_FX, l] = 1.0 if fix else 0.0
        if not fix:
            continue
        _lane_to_tracker(W, tr, l)
        cvl, cql = _rate_law(kinds, Q, ridx, l)
        un, vn, zn = _kink_step(
            _static_elements(kinds, Q, sidx, l),
            sidx.shape[0],
            cvl,
            cql,
            zk,
            _state_params(zk, Q[jz, 0, l], Q[jz, 1, l], Q[jz, 2, l], Q[jz, 3, l]),
            W[_MINV, l],
            W[_AMP, l],
            W[_F0, l],
            W[_HB, l],
            k,
            W[_H, l],
            W[_TS, l],
            W[ou, l],
            W[ov, l],
            W[cz, l],
            tr,
            l,
        )
        _tracker_to_lane(W, tr, l)
        W[cu, l] = un
        W[cv, l] = vn
        W[_ZK, l] = zn


@njit(inline="always", error_model="numpy")
def _lanes_check(W, k, cu, cv, ov, nl):
    """After step k: count the lanes with a bad state (beyond u_limit or not
    finite), update the sample extremes, and flag in W[_EV] the lanes whose
    velocity changed sign (a peak to refine; not for lanes the scalar
    automaton registered itself). Several small branch-free loops, each
    touching few rows, so that each vectorises (LLVM limits the run-time alias
    checks per loop). Returns (n_bad, n_events)."""
    nbad = 0
    for l in range(nl):
        ax = abs(W[cu, l])
        ok = (ax <= W[_ULIM, l]) & (ax < _INF) & (abs(W[cv, l]) < _INF)
        nbad += 0 if ok else 1
    for l in range(nl):
        t1 = (k + 1.0) * W[_H, l]
        y = W[cu, l] if t1 >= W[_TS, l] else -_INF
        W[_SMAX, l], W[_TMAX, l] = sample_update(W[_SMAX, l], W[_TMAX, l], y, t1)
    for l in range(nl):
        t1 = (k + 1.0) * W[_H, l]
        y = -W[cu, l] if t1 >= W[_TS, l] else -_INF
        W[_SMIN, l], W[_TMIN, l] = sample_update(W[_SMIN, l], W[_TMIN, l], y, t1)
    nev = 0
    for l in range(nl):
        v = W[ov, l]
        y = W[cv, l]
        ev = (
            ((k + 1.0) * W[_H, l] >= W[_TS, l])
            & (W[_FX, l] == 0.0)
            & (((v > 0.0) & (y <= 0.0)) | ((v < 0.0) & (y >= 0.0)))
        )
        nev += 1 if ev else 0
        W[_EV, l] = 1.0 if ev else 0.0
    return nbad, nev


@njit(inline="always", error_model="numpy")
def _lanes_commit(W, Q, zmode, jz, cu, cv, ou, ov, cz, nz, kinky, nl):
    """Commit the state element with the accepted increment (vectorised) into
    W[nz]; across a turn of the motion the increment is then split at the
    turning point (the Hermite extremum of the step, as in the peak tracker)
    so that each part is monotone, as the return map and the Valanis update
    require; lanes redone by the kink step (kinky models) take its force.
    Call it with zmode a constant."""
    if zmode == _ZM_VALANIS:
        for l in range(nl):
            va, vb, du = W[_VA, l], W[_VB, l], W[cu, l] - W[ou, l]
            W[nz, l] = _lane_zforce(_ZM_VALANIS_RK4, Q[jz, 0, l], Q[jz, 1, l], va, vb, W[cz, l], W[ou, l], du)
        _lanes_valanis_exact(W, Q, jz, ou, cz, cu, -1, nz, nl)
    else:
        for l in range(nl):
            q0, q1, q2, q3 = Q[jz, 0, l], Q[jz, 1, l], Q[jz, 2, l], Q[jz, 3, l]
            W[nz, l] = _lane_zforce(zmode, q0, q1, q2, q3, W[cz, l], W[ou, l], W[cu, l] - W[ou, l])
    zgen = _ZM_VALANIS if zmode == _ZM_VALANIS else _ZM_JENKINS
    for l in range(nl):
        if W[ov, l] * W[cv, l] < 0.0:
            u0 = W[ou, l]
            _, um = hermite_extremum(W[_H, l], u0, W[ov, l], W[cu, l], W[cv, l])
            zm = _lane_zforce(zgen, Q[jz, 0, l], Q[jz, 1, l], Q[jz, 2, l], Q[jz, 3, l], W[cz, l], u0, um - u0)
            W[nz, l] = _lane_zforce(
                zgen, Q[jz, 0, l], Q[jz, 1, l], Q[jz, 2, l], Q[jz, 3, l], zm, um, W[cu, l] - um
            )
    if kinky:
        for l in range(nl):
            if W[_FX, l] != 0.0:  # redone by the kink step, which committed z itself
                W[nz, l] = W[_ZK, l]


@njit(cache=True, error_model="numpy")
def _lane_park(W, l, cu, cv, cz, cpa):
    """Take lane l out of the integration: at rest, no force, not alive."""
    W[_ALIVE, l] = 0.0
    W[_AMP, l] = 0.0
    W[cu, l] = 0.0
    W[cv, l] = 0.0
    W[cz, l] = 0.0
    W[_FF, l] = 0.0
    W[_STK, l] = 0.0
    W[cpa, l] = 0.0


@njit(cache=True, error_model="numpy")
def _lanes_stop_bad(W, idx, status, steps, k, cu, cv, cz, cpa, nl):
    """Flag and park the alive lanes with a bad state after step k; returns
    the number of lanes still alive."""
    nalive = 0
    for l in range(nl):
        if W[_ALIVE, l] != 0.0:
            st = _bad(W[cu, l], W[cv, l], W[_ULIM, l])
            if st != 0:
                i = idx[l]
                status[i] = st
                steps[i] = k + 1
                _lane_park(W, l, cu, cv, cz, cpa)
                W[_ULIM, l] = _INF
                W[_EV, l] = 0.0
            else:
                nalive += 1
    return nalive


@njit(cache=True, error_model="numpy")
def _lanes_finalise(
    W,
    tr,
    idx,
    out,
    status,
    steps,
    k,
    n,
    cu,
    cv,
    cz,
    cpa,
    nl,
    RB,
    mask,
    SR,
    smask,
    SV,
    SK,
    kinds,
    pars,
    sidx,
    ridx,
    iz,
    ic,
    rec,
):
    """Lanes at their last step k + 1: results out (the resonant cycle's record
    into rec), lane parked at rest. Returns the next step count at which a
    lane ends (n + 1: none alive)."""
    kend = n + 1
    for l in range(nl):
        if W[_ALIVE, l] == 0.0:
            continue
        if W[_NS, l] == k + 1:
            i = idx[l]
            status[i] = 0
            steps[i] = k + 1
            _lane_to_tracker(W, tr, l)
            a, b, c = tracker_result(tr, l)
            out[i, 0] = a
            out[i, 1] = b
            out[i, 2] = c
            _cycle_result(
                RB,
                mask,
                k + 1,
                l,
                int(W[_CYC, l]),
                tr,
                SR,
                smask,
                SV,
                SK,
                W[_H, l],
                W[_F0, l],
                W[_HB, l],
                W[_AMP, l],
                kinds,
                pars[i],
                sidx,
                ridx,
                iz,
                ic,
                rec[i],
            )
            W[_DONE, l] = 1.0
            _lane_park(W, l, cu, cv, cz, cpa)
        elif W[_NS, l] < kend:
            kend = int(W[_NS, l])
    return kend


@njit(cache=True, error_model="numpy")
def _run_lanes(
    idx,
    kinds,
    sidx,
    ridx,
    iz,
    ic,
    pars,
    m,
    p_amp,
    f_start,
    f_end,
    duration,
    n_steps,
    h,
    t_settle,
    u_init,
    v_init,
    z_init,
    u_limit,
    out,
    status,
    steps,
    rec,
):
    """nl = _L systems in lock step (same n_steps), SIMD over the systems.

    idx: int64[_L] system indices, -1 = padding lane (kept at rest, discarded).
    Each element loop is specialised by kind (the kind is a constant of the
    inlined element law of elements.py) around a lane loop of run-time length
    that LLVM vectorises. Every lane runs the same operations on its own data
    (no cross-lane arithmetic, no FMA contraction), so a system's result does
    not depend on its lane or on the other lanes. The pieces that run every
    step over the lanes (``_lanes_excite``, ``_lanes_range``,
    ``_lanes_combine``, ``_lanes_kinks``, ``_lanes_check``, ``_lanes_commit``,
    ``_lanes_coulomb``, ...) are ``inline="always"`` helpers, called with the
    element kind and the state mode as constants: numba inlines them into this
    one function (no calls, no reference counting in the loops) and the
    constant arguments fold as in one hand-written function. The per-lane
    stage laws (``_stage_accel``, ``_stage_next``, ``_lane_zforce``: scalars
    in, scalars out) and the pieces that run once per batch or per flagged
    lane (``_lanes_setup``, ``_lanes_fuse``, ``_lanes_finalise``,
    ``_lanes_kink_fix``, ``_lanes_stop_bad``, ``_lane_park``) are separate
    compiled functions: LLVM inlines the small scalar ones itself, and
    numba-level inlining of all of them had tripled the cold compile
    (docs/physics.md, "Where the cold compile goes")."""
    nl = _L  # a compile-time constant: the rows of W are at constant offsets
    # lanes may have different step counts: the group runs to the largest,
    # a lane is finalised and parked at its own end
    n = 0
    kend = n_steps[idx[0]]
    for l in range(nl):
        if idx[l] >= 0:
            n = max(n, n_steps[idx[l]])
            kend = min(kend, n_steps[idx[l]])
    Q = np.zeros((kinds.shape[0], 4, nl))
    W = np.zeros((_NW, nl))
    tr = np.empty((nl, _NT))
    _lanes_setup(
        idx,
        kinds,
        sidx,
        ridx,
        iz,
        ic,
        pars,
        m,
        p_amp,
        f_start,
        f_end,
        duration,
        n_steps,
        h,
        t_settle,
        u_init,
        v_init,
        z_init,
        u_limit,
        Q,
        W,
        tr,
        nl,
    )
    # ring of the last step ends (u, v, z) for the resonant cycle's record
    nb = _ring_length(idx, f_start, f_end, h)
    mask = nb - 1
    RB = np.empty((nb, 3 if iz >= 0 else 2, nl))
    # per side, the step ends of the cycle with the standing largest peak
    smask = nb // 2 - 1
    SR = np.empty((2, nb // 2, RB.shape[1], nl))
    SV = np.full((nl, 2), -1.0)
    SK = np.full((nl, 2), -1, dtype=np.int64)
    for l in range(nl):
        RB[0, 0, l] = W[_U, l]
        RB[0, 1, l] = W[_V, l]
        if iz >= 0:
            RB[0, 2, l] = W[_Z, l]
    oidx, no, e1, k1 = _lanes_fuse(W, Q, kinds, sidx, ridx, nl)
    j0 = 1 if k1 >= 0 else 0
    zk = kinds[iz] if iz >= 0 else -1
    jz = iz if iz >= 0 else 0
    zmode = _ZM_NONE
    if zk == _VALANIS:
        zmode = _ZM_VALANIS
        for l in range(nl):
            W[_VA, l], W[_VB, l], W[_VQ, l], W[_VBB, l] = _valanis_coefficients(
                Q[jz, 0, l], Q[jz, 1, l], Q[jz, 2, l], Q[jz, 3, l]
            )
    elif zk == _JENKINS:
        zmode = _ZM_JENKINS_EXACT
        for l in range(nl):
            if Q[jz, 2, l] != 0.0:
                zmode = _ZM_JENKINS
    # stops have a kink, an exact Jenkins element one at its slip onset: lanes whose
    # step crossed one redo it in scalar sub-steps
    kinky = zmode == _ZM_JENKINS_EXACT
    for j in range(sidx.shape[0]):
        if kinds[sidx[j]] == _STOP_UP or kinds[sidx[j]] == _STOP_DOWN:
            kinky = True
    nfix = 0
    one_sweep = _one_sweep(W, nl)
    # rows of the current / previous state and of p(t) / p(t + h) (rotated)
    cu, cv, ou, ov, cpa, cpc, cz, nz = _U, _V, _UO, _VO, _PA, _PC, _Z, _ZN
    for k in range(n):
        _lanes_excite(W, k, cpa, cpc, cz, one_sweep, nl)
        if kinky:
            _lanes_range(W, cu, True, nl)
        for s in range(4):
            # stage s at (W[ru], W[rv]); W[ra] holds p - z_stage
            ra = _A1 + s
            ru = cu if s == 0 else _US
            rv = cv if s == 0 else _V2 + s - 1
            # the static elements other than springs (each in its own lane loop
            # with the kind a constant), then the stage finish (fused element,
            # springs, rate forces, / m) and the start of the next stage. These
            # per-stage loops are written in this function around scalar
            # helpers: helpers taking the arrays cost ~10 % (reference counting
            # of the array arguments at every stage)
            for j in range(j0, no):
                e = oidx[j]
                kd = kinds[e]
                if kd == _CUBIC:
                    for l in range(nl):
                        W[ra, l] -= static_force(_CUBIC, Q[e, 0, l], Q[e, 1, l], W[ru, l])
                elif kd == _STOP_UP:
                    for l in range(nl):
                        W[ra, l] -= static_force(_STOP_UP, Q[e, 0, l], Q[e, 1, l], W[ru, l])
                elif kd == _STOP_DOWN:
                    for l in range(nl):
                        W[ra, l] -= static_force(_STOP_DOWN, Q[e, 0, l], Q[e, 1, l], W[ru, l])
                else:
                    for l in range(nl):
                        W[ra, l] -= static_force(kd, Q[e, 0, l], Q[e, 1, l], W[ru, l])
            if k1 == _CUBIC:
                for l in range(nl):
                    W[ra, l] = _stage_accel(
                        _CUBIC,
                        Q[e1, 0, l],
                        Q[e1, 1, l],
                        W[_KS, l],
                        W[_CV, l],
                        W[_CQ, l],
                        W[_MINV, l],
                        W[ra, l],
                        W[ru, l],
                        W[rv, l],
                    )
            elif k1 == _STOP_UP:
                for l in range(nl):
                    W[ra, l] = _stage_accel(
                        _STOP_UP,
                        Q[e1, 0, l],
                        Q[e1, 1, l],
                        W[_KS, l],
                        W[_CV, l],
                        W[_CQ, l],
                        W[_MINV, l],
                        W[ra, l],
                        W[ru, l],
                        W[rv, l],
                    )
            elif k1 == _STOP_DOWN:
                for l in range(nl):
                    W[ra, l] = _stage_accel(
                        _STOP_DOWN,
                        Q[e1, 0, l],
                        Q[e1, 1, l],
                        W[_KS, l],
                        W[_CV, l],
                        W[_CQ, l],
                        W[_MINV, l],
                        W[ra, l],
                        W[ru, l],
                        W[rv, l],
                    )
            else:
                for l in range(nl):
                    W[ra, l] = _stage_accel(
                        -1,
                        Q[e1, 0, l],
                        Q[e1, 1, l],
                        W[_KS, l],
                        W[_CV, l],
                        W[_CQ, l],
                        W[_MINV, l],
                        W[ra, l],
                        W[ru, l],
                        W[rv, l],
                    )
            if s == 3:
                break
            frac = 1.0 if s == 2 else 0.5
            rp = cpc if s == 2 else _PB
            rn = _V2 + s
            if zmode == _ZM_JENKINS_EXACT:
                for l in range(nl):
                    W[_US, l], W[rn, l], W[ra + 1, l] = _stage_next(
                        _ZM_JENKINS_EXACT,
                        Q[jz, 0, l],
                        Q[jz, 1, l],
                        Q[jz, 2, l],
                        Q[jz, 3, l],
                        frac * W[_H, l],
                        W[cu, l],
                        W[cv, l],
                        W[cz, l],
                        W[_FF, l],
                        W[rp, l],
                        W[rv, l],
                        W[ra, l],
                    )
            elif zmode == _ZM_JENKINS:
                for l in range(nl):
                    W[_US, l], W[rn, l], W[ra + 1, l] = _stage_next(
                        _ZM_JENKINS,
                        Q[jz, 0, l],
                        Q[jz, 1, l],
                        Q[jz, 2, l],
                        Q[jz, 3, l],
                        frac * W[_H, l],
                        W[cu, l],
                        W[cv, l],
                        W[cz, l],
                        W[_FF, l],
                        W[rp, l],
                        W[rv, l],
                        W[ra, l],
                    )
            elif zmode == _ZM_VALANIS:
                for l in range(nl):
                    W[_US, l], W[rn, l], W[ra + 1, l] = _stage_next(
                        _ZM_VALANIS_RK4,
                        Q[jz, 0, l],
                        Q[jz, 1, l],
                        W[_VA, l],
                        W[_VB, l],
                        frac * W[_H, l],
                        W[cu, l],
                        W[cv, l],
                        W[cz, l],
                        W[_FF, l],
                        W[rp, l],
                        W[rv, l],
                        W[ra, l],
                    )
                _lanes_valanis_exact(W, Q, jz, cu, cz, _US, rp, ra + 1, nl)
            else:
                for l in range(nl):
                    W[_US, l], W[rn, l], W[ra + 1, l] = _stage_next(
                        _ZM_NONE,
                        Q[jz, 0, l],
                        Q[jz, 1, l],
                        Q[jz, 2, l],
                        Q[jz, 3, l],
                        frac * W[_H, l],
                        W[cu, l],
                        W[cv, l],
                        W[cz, l],
                        W[_FF, l],
                        W[rp, l],
                        W[rv, l],
                        W[ra, l],
                    )
            if kinky:
                _lanes_range(W, _US, False, nl)
        _lanes_combine(W, cu, cv, ou, ov, nl)
        if kinky:
            _lanes_range(W, ou, False, nl)
        # the new state went into the rows of the previous one: swap the roles
        cu, ou = ou, cu
        cv, ov = ov, cv
        cpa, cpc = cpc, cpa
        nk = _lanes_kinks(W, Q, kinds, sidx, ou, ov, cz, jz, zmode == _ZM_JENKINS_EXACT, nl) if kinky else 0
        if ic >= 0:
            _lanes_coulomb(W, Q, tr, kinds, sidx, ridx, ic, k, cu, cv, ou, ov, cpa, nl)
        elif nk > 0 or nfix > 0:
            _lanes_kink_fix(W, Q, tr, kinds, sidx, ridx, zk, jz, k, cu, cv, ou, ov, cz, nl)
            nfix = nk
        nbad, nev = _lanes_check(W, k, cu, cv, ov, nl)
        if zmode != _ZM_NONE:
            if zmode == _ZM_JENKINS_EXACT:
                _lanes_commit(W, Q, _ZM_JENKINS_EXACT, jz, cu, cv, ou, ov, cz, nz, kinky, nl)
            elif zmode == _ZM_JENKINS:
                _lanes_commit(W, Q, _ZM_JENKINS, jz, cu, cv, ou, ov, cz, nz, kinky, nl)
            else:
                _lanes_commit(W, Q, _ZM_VALANIS, jz, cu, cv, ou, ov, cz, nz, kinky, nl)
            cz, nz = nz, cz
        if nbad > 0 and _lanes_stop_bad(W, idx, status, steps, k, cu, cv, cz, cpa, nl) == 0:
            break
        if nev > 0:
            for l in range(nl):
                if W[_EV, l] != 0.0 and W[_ALIVE, l] != 0.0:
                    hl = W[_H, l]
                    _tracker_peak_inline(
                        tr, l, W[_TS, l], k * hl, W[ou, l], W[ov, l], (k + 1.0) * hl, W[cu, l], W[cv, l]
                    )
        # the step end into the ring; lanes that entered a new excitation
        # cycle close the last one (scalar, once per cycle)
        kr = (k + 1) & mask  # (indexed, not a view: a view per step costs its reference count)
        for l in range(nl):
            RB[kr, 0, l] = W[cu, l]
            RB[kr, 1, l] = W[cv, l]
        if iz >= 0:
            for l in range(nl):
                RB[kr, 2, l] = W[cz, l]
        ncyc = 0
        for l in range(nl):
            tc = (k + 1.0) * W[_H, l]
            cn = math.floor(tc * (W[_F0, l] + W[_HB, l] * tc))
            W[_CN, l] = cn
            ncyc += 1 if cn != W[_CYC, l] else 0
        if ncyc > 0:
            for l in range(nl):
                if W[_CN, l] != W[_CYC, l]:
                    # _cycle_closed written out: a call with array
                    # arguments per cycle and lane costs ~20 %
                    ncl = int(W[_CYC, l])
                    W[_CYC, l] = W[_CN, l]
                    if W[_ALIVE, l] == 0.0:
                        continue
                    for side in range(2):
                        b = _peak_cycle(tr, l, side, W[_F0, l], W[_HB, l])
                        if b >= 0 and b == ncl - 1 and SV[l, side] != b:
                            SK[l, side] = _cycle_save(
                                RB, mask, k + 1, l, b, W[_H, l], W[_F0, l], W[_HB, l], SR[side], smask
                            )
                            SV[l, side] = b
        if k + 1 == kend:
            kend = _lanes_finalise(
                W,
                tr,
                idx,
                out,
                status,
                steps,
                k,
                n,
                cu,
                cv,
                cz,
                cpa,
                nl,
                RB,
                mask,
                SR,
                smask,
                SV,
                SK,
                kinds,
                pars,
                sidx,
                ridx,
                iz,
                ic,
                rec,
            )
            if kend == n + 1:
                break
    for l in range(nl):
        i = idx[l]
        if i >= 0 and W[_DONE, l] == 0.0:  # stopped (diverged / non-finite)
            out[i, 0] = _NAN
            out[i, 1] = _NAN
            out[i, 2] = _NAN


@njit(cache=True, error_model="numpy")
def _breakaway(p_amp, f0, half_beta, level, sgn, ta, tc):
    """Earliest t in (ta, tc] with sgn (p(t) - level) >= 0, given it is <= 0 at ta
    and > 0 at tc (regula falsi, Illinois). Returns the bracket end on the
    exceeded side."""
    lo = ta
    hi = tc
    glo = sgn * (_excite(p_amp, f0, half_beta, lo) - level)
    ghi = sgn * (_excite(p_amp, f0, half_beta, hi) - level)
    side = 0
    tol = 1e-14 * (tc - ta) + 1e-300
    for _ in range(100):
        if hi - lo <= tol:
            break
        den = ghi - glo
        tm = hi - ghi * (hi - lo) / den if den > 0.0 else 0.5 * (lo + hi)
        if not (tm > lo and tm < hi):
            tm = 0.5 * (lo + hi)
        gm = sgn * (_excite(p_amp, f0, half_beta, tm) - level)
        if gm > 0.0:
            hi = tm
            ghi = gm
            if side == 1:
                glo *= 0.5
            side = 1
        else:
            lo = tm
            glo = gm
            if side == -1:
                ghi *= 0.5
            side = -1
    return hi


@njit(cache=True, error_model="numpy")
def _coulomb_start(T, ns, fc, p0, u, v, z):
    """Initial automaton state (stuck, s): the direction of v, or the stick test
    |p(0) - f_static(u) - z| <= Fc when v = 0 (T, ns: ``_static_elements``)."""
    if v > 0.0:
        return False, 1.0
    if v < 0.0:
        return False, -1.0
    force = p0 - _static_sum(T, ns, u) - z
    if abs(force) <= fc:
        return True, 0.0
    return False, (1.0 if force > 0.0 else -1.0)


@njit(cache=True, error_model="numpy")
def _coulomb_step(
    T,
    ns,
    cvs,
    cqs,
    zk,
    zp,
    fc,
    minv,
    p_amp,
    f0,
    half_beta,
    n,
    h,
    t_settle,
    u,
    v,
    z,
    stuck,
    cs,
    ulim,
    tr,
    j,
):
    """Step n (from t = n h to (n+1) h) of the stick/slip automaton (module
    docstring) from (u, v, z, stuck, s); slip sub-steps run on frozen stop
    branches and end at kink crossings too. T, ns: the static elements
    (``_static_elements``); cvs, cqs: ``_rate_law``. Registers every sub-step
    in tracker row j. Returns (u, v, z, stuck, s, status)."""
    ta = n * h
    tc = (n + 1.0) * h
    p_ta = _excite(p_amp, f0, half_beta, ta)
    pc = _excite(p_amp, f0, half_beta, tc)
    nsub = 0
    while True:
        if stuck:
            rest = _static_sum(T, ns, u) + z
            force = pc - rest
            if abs(force) <= fc or nsub >= _MAX_SUB:
                _tracker_step_inline(tr, j, t_settle, ta, u, 0.0, tc, u, 0.0)
                break
            sb = 1.0 if force > 0.0 else -1.0
            tb = _breakaway(p_amp, f0, half_beta, rest + sb * fc, sb, ta, tc)
            if tb > ta:
                _tracker_step_inline(tr, j, t_settle, ta, u, 0.0, tb, u, 0.0)
            stuck = False
            cs = sb
            v = 0.0
            ta = tb
            p_ta = _excite(p_amp, f0, half_beta, ta)
            nsub += 1
        hs = tc - ta
        if hs <= 0.0:
            break
        if nsub == 0:
            pb = _excite(p_amp, f0, half_beta, (n + 0.5) * h)
        else:
            pb = _excite(p_amp, f0, half_beta, ta + 0.5 * hs)
        ffric = cs * fc
        rm = _branches(T, ns, u, v if v != 0.0 else cs)
        law = _frozen_law(T, ns, cvs, cqs, rm)
        un, vn, zn, umin, umax = _rk4(law, zk, zp, minv, ffric, u, v, z, hs, p_ta, pb, pc)
        st = _bad(un, vn, ulim)
        if st != 0:
            return un, vn, zn, stuck, cs, st
        if nsub < _MAX_SUB:
            sx, jx = _kink_cross(T, ns, rm, hs, u, v, un, vn, umin, umax)
            if jx >= 0 and sx > 0.0:  # (u starts on the kink here: sx = 0 only at v = 0)
                # a kink inside the sub-step: end it there (unless the
                # velocity reaches zero first, on this branch)
                hk, uk, vk, zq = _kink_locate(
                    law,
                    zk,
                    zp,
                    minv,
                    ffric,
                    u,
                    v,
                    z,
                    hs,
                    sx * hs,
                    T[3 * jx + 2],
                    p_amp,
                    f0,
                    half_beta,
                    ta,
                    p_ta,
                )
                if cs * vk > 0.0:
                    tx = ta + hk
                    _tracker_step_inline(tr, j, t_settle, ta, u, v, tx, uk, vk)
                    u = uk
                    v = vk
                    z = zq
                    ta = tx
                    p_ta = _excite(p_amp, f0, half_beta, ta)
                    nsub += 1
                    continue
                hs = hk
                un = uk
                vn = vk
                zn = zq
        if cs * vn > 0.0 or nsub >= _MAX_SUB:
            _tracker_step_inline(tr, j, t_settle, ta, u, v, tc, un, vn)
            u = un
            v = vn
            z = zn
            break
        # velocity reached zero inside the sub-step: locate the crossing
        hx = hs
        ux = un
        zx = zn
        if vn != 0.0:
            hx = hs * v / (v - vn) if v != vn else hs
            for _ in range(8):
                pbx = _excite(p_amp, f0, half_beta, ta + 0.5 * hx)
                pcx = _excite(p_amp, f0, half_beta, ta + hx)
                ux, vx, zx, _, _ = _rk4(law, zk, zp, minv, ffric, u, v, z, hx, p_ta, pbx, pcx)
                ax = _frozen_accel(law, minv, pcx, ux, vx, zx, ffric)
                if vx == 0.0 or ax == 0.0:
                    break
                dh = -vx / ax
                hn = hx + dh
                if hn > hs:
                    hn = hs
                if hn < 0.0:
                    hn = 0.0
                if abs(hn - hx) <= 1e-13 * hs:
                    break
                hx = hn
        tx = ta + hx
        if tx > tc:
            tx = tc
        _tracker_step_inline(tr, j, t_settle, ta, u, v, tx, ux, 0.0)
        u = ux
        z = zx
        v = 0.0
        ta = tx
        p_ta = _excite(p_amp, f0, half_beta, ta)
        force = p_ta - _static_sum(T, ns, u) - z
        if abs(force) <= fc:
            stuck = True
        else:
            cs = 1.0 if force > 0.0 else -1.0
        nsub += 1
    return u, v, z, stuck, cs, 0


@njit(cache=True, error_model="numpy")
def _run_coulomb(
    kinds, P, sidx, ridx, iz, ic, m, p_amp, f0, f1, dur, n_steps, h, t_settle, u, v, z, ulim, tr, rec
):
    """One system with a Coulomb element and a state element: the automaton
    step by step, scalar; the resonant cycle's record into rec[_NREC] (on
    success). Returns (status, steps done)."""
    zk = -1
    zp = _ZP_NONE
    if iz >= 0:
        zk = kinds[iz]
        zp = _state_params(zk, P[iz, 0], P[iz, 1], P[iz, 2], P[iz, 3])
    else:
        z = 0.0
    fc = P[ic, 0]
    minv = 1.0 / m
    half_beta = 0.5 * (f1 - f0) / dur
    tracker_sample(tr, 0, t_settle, 0.0, u)
    Q = P.reshape((P.shape[0], 4, 1))
    T = _static_elements(kinds, Q, sidx, 0)
    ns = sidx.shape[0]
    cvs, cqs = _rate_law(kinds, Q, ridx, 0)
    stuck, cs = _coulomb_start(T, ns, fc, _excite(p_amp, f0, half_beta, 0.0), u, v, z)
    one = np.array([0], dtype=np.int64)
    hh = np.array([h])
    nb = _ring_length(one, np.array([f0]), np.array([f1]), hh)
    mask = nb - 1
    RB = np.empty((nb, 3, 1))
    smask = nb // 2 - 1
    SR = np.empty((2, nb // 2, 3, 1))
    SV = np.full((1, 2), -1.0)
    SK = np.full((1, 2), -1, dtype=np.int64)
    RB[0, 0, 0] = u
    RB[0, 1, 0] = v
    RB[0, 2, 0] = z
    cyc = 0
    for n in range(n_steps):
        u, v, z, stuck, cs, st = _coulomb_step(
            T,
            ns,
            cvs,
            cqs,
            zk,
            zp,
            fc,
            minv,
            p_amp,
            f0,
            half_beta,
            n,
            h,
            t_settle,
            u,
            v,
            z,
            stuck,
            cs,
            ulim,
            tr,
            np.int64(0),  # not a literal 0: one specialisation with the lanes' call (a 40 s compile each)
        )
        if st != 0:
            return st, n + 1
        slot = (n + 1) & mask
        RB[slot, 0, 0] = u
        RB[slot, 1, 0] = v
        RB[slot, 2, 0] = z
        t1 = (n + 1.0) * h
        cn = int(math.floor(t1 * (f0 + half_beta * t1)))
        if cn != cyc:
            _cycle_closed(RB, mask, n + 1, 0, cyc, tr, SR, smask, SV, SK, h, f0, half_beta)
            cyc = cn
    _cycle_result(
        RB,
        mask,
        n_steps,
        0,
        cyc,
        tr,
        SR,
        smask,
        SV,
        SK,
        h,
        f0,
        half_beta,
        p_amp,
        kinds,
        P,
        sidx,
        ridx,
        iz,
        ic,
        rec,
    )
    return 0, n_steps


@njit(cache=True, error_model="numpy")
def _run_unit(
    g,
    groups,
    kinds,
    sidx,
    ridx,
    iz,
    ic,
    pars,
    m,
    p_amp,
    f_start,
    f_end,
    duration,
    n_steps,
    h,
    t_settle,
    u_init,
    v_init,
    z_init,
    u_limit,
    out,
    status,
    steps,
    rec,
):
    if ic < 0 or iz < 0:
        _run_lanes(
            groups[g],
            kinds,
            sidx,
            ridx,
            iz,
            ic,
            pars,
            m,
            p_amp,
            f_start,
            f_end,
            duration,
            n_steps,
            h,
            t_settle,
            u_init,
            v_init,
            z_init,
            u_limit,
            out,
            status,
            steps,
            rec,
        )
        return
    i = groups[g, 0]
    tr = np.empty((1, _NT))
    tracker_init(tr, 0)
    st, ns = _run_coulomb(
        kinds,
        pars[i],
        sidx,
        ridx,
        iz,
        ic,
        m[i],
        p_amp[i],
        f_start[i],
        f_end[i],
        duration[i],
        n_steps[i],
        h[i],
        t_settle[i],
        u_init[i],
        v_init[i],
        z_init[i],
        u_limit[i],
        tr,
        rec[i],
    )
    status[i] = st
    steps[i] = ns
    if st == 0:
        a, b, c = tracker_result(tr, 0)
        out[i, 0] = a
        out[i, 1] = b
        out[i, 2] = c
    else:
        out[i, 0] = _NAN
        out[i, 1] = _NAN
        out[i, 2] = _NAN


@njit(cache=True, error_model="numpy")
def _kernel_serial(
    groups,
    kinds,
    sidx,
    ridx,
    iz,
    ic,
    pars,
    m,
    p_amp,
    f_start,
    f_end,
    duration,
    n_steps,
    h,
    t_settle,
    u_init,
    v_init,
    z_init,
    u_limit,
    out,
    status,
    steps,
    rec,
):
    for g in range(groups.shape[0]):
        _run_unit(
            g,
            groups,
            kinds,
            sidx,
            ridx,
            iz,
            ic,
            pars,
            m,
            p_amp,
            f_start,
            f_end,
            duration,
            n_steps,
            h,
            t_settle,
            u_init,
            v_init,
            z_init,
            u_limit,
            out,
            status,
            steps,
            rec,
        )


@njit(cache=True, parallel=True, error_model="numpy")
def _kernel_parallel(
    groups,
    kinds,
    sidx,
    ridx,
    iz,
    ic,
    pars,
    m,
    p_amp,
    f_start,
    f_end,
    duration,
    n_steps,
    h,
    t_settle,
    u_init,
    v_init,
    z_init,
    u_limit,
    out,
    status,
    steps,
    rec,
):
    for g in prange(groups.shape[0]):
        _run_unit(
            g,
            groups,
            kinds,
            sidx,
            ridx,
            iz,
            ic,
            pars,
            m,
            p_amp,
            f_start,
            f_end,
            duration,
            n_steps,
            h,
            t_settle,
            u_init,
            v_init,
            z_init,
            u_limit,
            out,
            status,
            steps,
            rec,
        )


# --------------------------------------------------------------------------
# cache guard: flush this module's cache when elements.py changes
# --------------------------------------------------------------------------


def _cached_dispatchers():
    return [
        d
        for d in globals().values()
        if isinstance(d, numba.core.registry.CPUDispatcher)
        and d.py_func.__module__ == __name__
        and getattr(getattr(d, "_cache", None), "_cache_path", None)
    ]


def _guard_cache(stamp_name="engine.elements-hash"):
    """Flush this module's numba cache index if elements.py (compiled into
    the kernels) or numba changed since the cache was written. Returns True
    if it flushed. Never raises (read-only installs, races)."""
    try:
        with open(el.__file__, "rb") as fh:
            digest = hashlib.sha256(fh.read() + numba.__version__.encode()).hexdigest()
        disps = _cached_dispatchers()
        if not disps:
            return False
        path = disps[0]._cache._cache_path
        stamp = os.path.join(path, stamp_name)
        old = None
        if os.path.exists(stamp):
            with open(stamp) as fh:
                old = fh.read().strip()
        if old == digest:
            return False
        for d in disps:
            d._cache.flush()
        os.makedirs(path, exist_ok=True)
        tmp = f"{stamp}.{os.getpid()}.tmp"
        with open(tmp, "w") as fh:
            fh.write(digest)
        os.replace(tmp, stamp)
        return True
    except Exception:  # noqa: BLE001 - the guard must never break an import
        return False


_guard_cache()


# --------------------------------------------------------------------------
# Python API
# --------------------------------------------------------------------------


@dataclass
class SweepResult:
    """Per-system results of ``run_sweeps`` (all float64[n_sys] unless noted).

    u_max, u_min [m]: extremes after t_settle (peak-refined); u_amp =
    0.5 (|u_max| + |u_min|); u_mean = 0.5 (u_max + u_min) [m]; f_res [Hz]:
    excitation frequency at the largest |u| peak (envelope-refined); t_res [s]
    its time; status int8 (0 ok, 1 diverged, 2 non-finite; NaN results when
    != 0); n_steps int64: steps integrated (fewer than planned for a stopped
    system); dt [s]: the step actually used (duration / planned steps).

    The resonant cycle (the excitation cycle n <= c(t) < n + 1 that holds the
    largest peak on the side f_res is taken from; module docstring), NaN
    where there is none: harmonics complex128[n_sys, 3] [m]: U_1, U_2, U_3,
    the complex Fourier amplitudes of u over that cycle in the excitation
    phase phi (u ~ Re sum_k U_k e^{i k phi}); h2, h3 [-]: |U_k| / |U_1|;
    h2_phase, h3_phase [rad]: arg U_k - k arg U_1 in (-pi, pi] (the phase of
    harmonic k when the fundamental is a cosine); fs_u [m], fs_v [m/s], fs_r
    [N]: float64[n_sys, 32], the force-state snapshot, u, v and the restoring
    force r = p - m a at phi = 2 pi (n + j / 32), j = 0..31.
    """

    u_max: np.ndarray
    u_min: np.ndarray
    u_amp: np.ndarray
    u_mean: np.ndarray
    f_res: np.ndarray
    t_res: np.ndarray
    status: np.ndarray
    n_steps: np.ndarray
    dt: np.ndarray
    harmonics: np.ndarray
    h2: np.ndarray
    h3: np.ndarray
    h2_phase: np.ndarray
    h3_phase: np.ndarray
    fs_u: np.ndarray
    fs_v: np.ndarray
    fs_r: np.ndarray

    def __len__(self) -> int:
        return int(self.u_amp.shape[0])


def harmonic_distortion(harmonics):
    """Distortion of complex Fourier amplitudes harmonics[..., 3] = (U_1, U_2, U_3).

    Returns (ratio, phase), float64[..., 2] each: |U_k| / |U_1| [-] and
    arg U_k - k arg U_1 [rad] wrapped to (-pi, pi], for k = 2, 3 (NaN where
    U_1 = 0 or not finite)."""
    U = np.asarray(harmonics, dtype=np.complex128)
    u1 = U[..., 0:1]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.abs(U[..., 1:]) / np.abs(u1)
        rel = U[..., 1:] * np.conj(u1) ** np.array([2, 3])
        phase = np.angle(rel)
    phase = np.where(phase <= -math.pi, math.pi, phase)
    bad = ~(np.abs(u1) > 0) | ~np.isfinite(ratio)
    ratio = np.where(bad, np.nan, ratio)
    phase = np.where(bad, np.nan, phase)
    return ratio, phase


def _vec(name, x, n, *, positive=False, nonneg=False, allow_inf=False):
    a = np.asarray(x, dtype=np.float64)
    if a.ndim > 1:
        raise ValueError(f"{name} must be a scalar or a 1-D array of length {n}, got shape {a.shape}")
    if a.ndim == 1 and a.shape[0] != n:
        raise ValueError(f"{name} must have length n_sys = {n}, got {a.shape[0]}")
    # always a fresh writable C array: numba compiles one kernel per array
    # type, and read-only inputs (broadcasts, views) would be another type
    a = np.array(np.broadcast_to(a, (n,)), dtype=np.float64, order="C")
    bad = np.isnan(a) if allow_inf else ~np.isfinite(a)
    if bad.any():
        j = int(np.argmax(bad))
        what = "a number (inf allowed)" if allow_inf else "finite"
        raise ValueError(f"{name} must be {what}, got {a[j]!r} for system {j}")
    if positive and (a <= 0).any():
        j = int(np.argmax(a <= 0))
        raise ValueError(f"{name} must be > 0, got {a[j]!r} for system {j}")
    if nonneg and (a < 0).any():
        j = int(np.argmax(a < 0))
        raise ValueError(f"{name} must be >= 0, got {a[j]!r} for system {j}")
    return a


def _structure(kinds):
    k = np.asarray(kinds)
    if k.ndim != 1 or k.shape[0] == 0:
        raise ValueError(f"kinds must be a non-empty 1-D integer array, got shape {k.shape}")
    if not np.issubdtype(k.dtype, np.integer):
        raise ValueError(f"kinds must be integers (element codes), got dtype {k.dtype}")
    k = np.array(k, dtype=np.int64, order="C")
    known = set(el.KIND_NAMES)
    for e, kind in enumerate(k):
        if int(kind) not in known:
            raise ValueError(f"kinds[{e}] = {int(kind)} is not an element code; allowed: {sorted(known)}")
    sidx = np.array([e for e, kd in enumerate(k) if kd in el.STATIC_KINDS], dtype=np.int64)
    ridx = np.array([e for e, kd in enumerate(k) if kd in el.RATE_KINDS and kd != el.COULOMB], dtype=np.int64)
    cidx = [e for e, kd in enumerate(k) if kd == el.COULOMB]
    zidx = [e for e, kd in enumerate(k) if kd in el.STATE_KINDS]
    if len(cidx) > 1:
        raise ValueError(f"at most one COULOMB element per model, got {len(cidx)}")
    if len(zidx) > 1:
        raise ValueError(f"at most one state element (JENKINS or VALANIS) per model, got {len(zidx)}")
    if len(sidx) > _NS_MAX:  # the scalar sub-steps carry them as one tuple (_static_elements)
        raise ValueError(
            f"at most {_NS_MAX} static elements (spring, stops, cubic, arctan) per model, got {len(sidx)}"
        )
    narc = sum(1 for kd in k if kd == el.ARCTAN)
    if narc > 1:  # the scalar sub-steps fuse the static laws into one (_frozen_law)
        raise ValueError(f"at most one ARCTAN element per model, got {narc}")
    return k, sidx, ridx, (zidx[0] if zidx else -1), (cidx[0] if cidx else -1)


def _groups(n_steps):
    """Lane groups of _L systems (-1 = padding), sorted by n_steps so that the
    systems of a group need similar numbers of steps."""
    order = np.argsort(n_steps, kind="stable").astype(np.int64)
    n_groups = -(-order.shape[0] // _L)
    groups = np.full(n_groups * _L, -1, dtype=np.int64)
    groups[: order.shape[0]] = order
    return groups.reshape(n_groups, _L)


def run_sweeps(
    kinds,
    pars,
    m,
    p_amp,
    f_start,
    f_end,
    duration,
    dt,
    t_settle,
    u_init=None,
    v_init=None,
    z_init=None,
    u_limit=None,
    threads=None,
) -> SweepResult:
    """Integrate a batch of swept-sine simulations (see the module docstring).

    kinds: int64[n_el], one element structure for the batch; pars:
    float64[n_sys, n_el, 4] (a float64[n_el, 4] is shared by all systems);
    m [kg], p_amp [N], f_start, f_end [Hz], duration [s], dt [s] (maximum
    step; the step used is duration / ceil(duration / dt)), t_settle [s]
    (extraction starts there, 0 <= t_settle < duration), u_init [m], v_init
    [m/s], z_init [N] (state element force; default zeros), u_limit [m]
    (|u| beyond it => diverged; default inf): scalars or float64[n_sys].
    threads: 1 = serial kernel; n > 1 = parallel kernel on n threads (capped
    by numba's thread count); None = numba's current thread count
    (``numba.get_num_threads()``, i.e. NUMBA_NUM_THREADS or all cores).
    Results do not depend on it. Raises ValueError on bad input.
    """
    if threads is None:
        threads = numba.get_num_threads()
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
        raise ValueError(f"threads must be None or an integer >= 1, got {threads!r}")
    threads = int(threads)
    k, sidx, ridx, iz, ic = _structure(kinds)
    n_el = k.shape[0]
    P = np.asarray(pars, dtype=np.float64)
    if P.ndim == 2:
        if P.shape != (n_el, 4):
            raise ValueError(f"pars must have shape (n_sys, {n_el}, 4) or ({n_el}, 4), got {P.shape}")
        sizes = [
            np.size(x)
            for x in (m, p_amp, f_start, f_end, duration, dt, t_settle, u_init, v_init, z_init, u_limit)
            if x is not None
        ]
        n = max(sizes) if sizes else 1
        P = np.broadcast_to(P, (n, n_el, 4))
    elif P.ndim != 3 or P.shape[1:] != (n_el, 4):
        raise ValueError(
            f"pars must have shape (n_sys, {n_el}, 4) matching kinds (n_el = {n_el}), got {P.shape}"
        )
    n = P.shape[0]
    if n == 0:
        raise ValueError("empty batch: pars has n_sys = 0")
    P = np.array(P, dtype=np.float64, order="C")
    if not np.isfinite(P).all():
        j, e, c = (int(x[0]) for x in np.nonzero(~np.isfinite(P)))
        raise ValueError(
            f"pars must be finite, got {P[j, e, c]!r} at system {j}, "
            f"element {e} ({el.KIND_NAMES[int(k[e])]}), parameter {c}"
        )
    m = _vec("m", m, n, positive=True)
    p_amp = _vec("p_amp", p_amp, n)
    f_start = _vec("f_start", f_start, n, positive=True)
    f_end = _vec("f_end", f_end, n, positive=True)
    duration = _vec("duration", duration, n, positive=True)
    dt = _vec("dt", dt, n, positive=True)
    t_settle = _vec("t_settle", t_settle, n, nonneg=True)
    u_init = _vec("u_init", 0.0 if u_init is None else u_init, n)
    v_init = _vec("v_init", 0.0 if v_init is None else v_init, n)
    z_init = _vec("z_init", 0.0 if z_init is None else z_init, n)
    u_limit = _vec("u_limit", _INF if u_limit is None else u_limit, n, positive=True, allow_inf=True)
    if (dt > duration).any():
        j = int(np.argmax(dt > duration))
        raise ValueError(f"dt must be <= duration, got dt={dt[j]!r}, duration={duration[j]!r} for system {j}")
    if (t_settle >= duration).any():
        j = int(np.argmax(t_settle >= duration))
        raise ValueError(
            f"t_settle must be < duration, got t_settle={t_settle[j]!r}, "
            f"duration={duration[j]!r} for system {j}"
        )
    if ic >= 0 and (P[:, ic, 0] < 0).any():
        raise ValueError("COULOMB friction force Fc (pars[:, e, 0]) must be >= 0")
    if iz >= 0:
        if k[iz] == el.JENKINS:
            if (P[:, iz, 0] <= 0).any() or (P[:, iz, 1] <= 0).any():
                raise ValueError("JENKINS needs k1 > 0 and Fs > 0 (pars[:, e, 0:2])")
            if (np.abs(z_init) > P[:, iz, 1]).any():
                j = int(np.argmax(np.abs(z_init) > P[:, iz, 1]))
                raise ValueError(
                    f"z_init must satisfy |z_init| <= Fs for the JENKINS "
                    f"element, got {z_init[j]!r} for system {j}"
                )
    elif (z_init != 0).any():
        raise ValueError("z_init must be 0 for a model without a state element")
    ratio = duration / dt
    n_steps = np.ceil(ratio * (1.0 - 1e-12)).astype(np.int64)
    n_steps = np.maximum(n_steps, 1)
    if (n_steps > 2**40).any():
        raise ValueError("duration / dt is too large (> 2**40 steps)")
    h = duration / n_steps
    out = np.empty((n, 3))
    rec = np.full((n, _NREC), _NAN)
    status = np.zeros(n, dtype=np.int8)
    steps = np.zeros(n, dtype=np.int64)
    if ic >= 0 and iz >= 0:  # Coulomb with a state element: scalar, one system per unit
        groups = np.arange(n, dtype=np.int64).reshape(n, 1)
    else:
        groups = _groups(n_steps)
    args = (
        groups,
        k,
        sidx,
        ridx,
        iz,
        ic,
        P,
        m,
        p_amp,
        f_start,
        f_end,
        duration,
        n_steps,
        h,
        t_settle,
        u_init,
        v_init,
        z_init,
        u_limit,
        out,
        status,
        steps,
        rec,
    )
    if threads == 1 or groups.shape[0] == 1:
        _kernel_serial(*args)
    else:
        old = numba.get_num_threads()
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        try:
            _kernel_parallel(*args)
        finally:
            numba.set_num_threads(old)
    u_max = out[:, 0].copy()
    u_min = out[:, 1].copy()
    t_res = out[:, 2].copy()
    f_res = f_start + (f_end - f_start) * t_res / duration
    harm = rec[:, 0:6:2] + 1j * rec[:, 1:6:2]
    dist, dist_phase = harmonic_distortion(harm)
    snap = rec[:, 6:].reshape(n, 3, _NSNAP)
    return SweepResult(
        u_max=u_max,
        u_min=u_min,
        u_amp=0.5 * (np.abs(u_max) + np.abs(u_min)),
        u_mean=0.5 * (u_max + u_min),
        f_res=f_res,
        t_res=t_res,
        status=status,
        n_steps=steps,
        dt=h,
        harmonics=harm,
        h2=dist[:, 0],
        h3=dist[:, 1],
        h2_phase=dist_phase[:, 0],
        h3_phase=dist_phase[:, 1],
        fs_u=snap[:, 0].copy(),
        fs_v=snap[:, 1].copy(),
        fs_r=snap[:, 2].copy(),
    )


def extract_series(t, u, v, f_of_t, t_settle=0.0) -> dict:
    """The engine's extraction applied offline to a dense series.

    t [s] strictly increasing, u [m], v [m/s] (same length >= 2); f_of_t: the
    instantaneous excitation frequency, a callable f(t) [Hz] or an array over
    t (then interpolated linearly). Returns a dict of floats with keys u_max,
    u_min, u_amp, u_mean, f_res, t_res (same definitions as ``SweepResult``).
    Accuracy needs samples dense enough for cubic Hermite interpolation
    (>= 40 per period gives peaks to ~1e-6 relative).
    """
    t = np.array(t, dtype=np.float64, order="C")
    u = np.array(u, dtype=np.float64, order="C")
    v = np.array(v, dtype=np.float64, order="C")
    if t.ndim != 1 or u.shape != t.shape or v.shape != t.shape or t.shape[0] < 2:
        raise ValueError(
            f"t, u, v must be 1-D arrays of the same length >= 2, got shapes {t.shape}, {u.shape}, {v.shape}"
        )
    if not (np.isfinite(t).all() and np.isfinite(u).all() and np.isfinite(v).all()):
        raise ValueError("t, u, v must be finite")
    if not (np.diff(t) > 0).all():
        raise ValueError("t must be strictly increasing")
    t_settle = float(t_settle)
    if not t_settle <= t[-1]:
        raise ValueError(f"t_settle = {t_settle!r} is after the last sample t = {t[-1]!r}")
    u_max, u_min, t_res = _extract_kernel(t, u, v, t_settle)
    if np.isnan(t_res):
        f_res = math.nan
    elif callable(f_of_t):
        f_res = float(np.asarray(f_of_t(t_res), dtype=float))
    else:
        f = np.asarray(f_of_t, dtype=np.float64)
        if f.shape != t.shape:
            raise ValueError(f"f_of_t must be callable or an array like t, got shape {f.shape}")
        f_res = float(np.interp(t_res, t, f))
    return {
        "u_max": float(u_max),
        "u_min": float(u_min),
        "u_amp": 0.5 * (abs(u_max) + abs(u_min)),
        "u_mean": 0.5 * (u_max + u_min),
        "f_res": f_res,
        "t_res": float(t_res),
    }
