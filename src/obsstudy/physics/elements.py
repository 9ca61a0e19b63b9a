"""Force elements: the only place where a constitutive law is written down.

Every model of the catalogue (``models.py``) is a mass plus a list of
elements; harmonic balance (``hb.py``) and the swept-sine engine
(``engine.py``) both evaluate the laws below, so a model is defined once.

An element is packed as ``(kind, p0, p1, p2, p3)``; the meaning of the four
numbers depends on ``kind``. SI units: displacement u [m], velocity v [m/s],
force [N].

=========== ============================ ===================================
kind        parameters (p0, p1, p2, p3)   force
=========== ============================ ===================================
SPRING      k [N/m]                      k u
STOP_UP     dk [N/m], a [m]              dk (u - a)   for u > a, else 0
STOP_DOWN   dk [N/m], a [m]              dk (u - a)   for u < a, else 0
CUBIC       knl [N/m^3]                  knl u^3
ARCTAN      alpha [N], beta [1/m]        alpha atan(beta u)
VISCOUS     c [N s/m]                    c v
QUADRATIC   cnl [N s^2/m^2]              cnl v |v|
COULOMB     Fc [N]                       Fc sgn(v) (set-valued at v = 0)
JENKINS     k1 [N/m], Fs [N], s [-]      state R: spring k1 in series with
                                         a slider of limit Fs; s = 0 exact
                                         return map, s > 0 smoothed law
VALANIS     E0, Et [N/m], sigma0 [N],    state F_V, eq. 30-31 of the paper
            kappa [-]
=========== ============================ ===================================

STOP_UP / STOP_DOWN are one-sided springs ("stops"): every piecewise-linear
stiffness of the catalogue is a SPRING plus one or two stops.

The functions are compiled with numba (``cache=True``: the machine code is
kept on disk, so a new process does not compile again) and are plain Python
when numba is disabled (``NUMBA_DISABLE_JIT=1``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

SPRING = 0
STOP_UP = 1
STOP_DOWN = 2
CUBIC = 3
ARCTAN = 4
VISCOUS = 5
QUADRATIC = 6
COULOMB = 7
JENKINS = 8
VALANIS = 9

#: kind name -> (code, parameter names) ; the docs and ``obsstudy models`` use it
KINDS = {
    "spring": (SPRING, ("k",)),
    "stop_up": (STOP_UP, ("dk", "a")),
    "stop_down": (STOP_DOWN, ("dk", "a")),
    "cubic": (CUBIC, ("knl",)),
    "arctan": (ARCTAN, ("alpha", "beta")),
    "viscous": (VISCOUS, ("c",)),
    "quadratic": (QUADRATIC, ("cnl",)),
    "coulomb": (COULOMB, ("Fc",)),
    "jenkins": (JENKINS, ("k1", "Fs", "s")),
    "valanis": (VALANIS, ("E0", "Et", "sigma0", "kappa")),
}
KIND_NAMES = {code: name for name, (code, _) in KINDS.items()}

STATIC_KINDS = (SPRING, STOP_UP, STOP_DOWN, CUBIC, ARCTAN)
RATE_KINDS = (VISCOUS, QUADRATIC, COULOMB)
STATE_KINDS = (JENKINS, VALANIS)


@njit(cache=True)
def static_force(kind, p0, p1, u):
    """Force [N] of a static (elastic) element at displacement u [m]."""
    if kind == SPRING:
        return p0 * u
    if kind == STOP_UP or kind == STOP_DOWN:
        return stop_branch_force(p0, p1, u, stop_engaged(kind, p1, u))
    if kind == CUBIC:
        return p0 * u * u * u
    if kind == ARCTAN:
        return p0 * math.atan(p1 * u)
    return 0.0


@njit(cache=True)
def stop_engaged(kind, a, u):
    """True where the stop at a [m] acts: u > a (STOP_UP), u < a (STOP_DOWN).

    The force of a stop has a slope discontinuity (kink) at u = a, where this
    flag changes; the engine integrates each side as a smooth law of its own
    (``stop_branch_force`` with the flag frozen) and stops a time step at
    the crossing."""
    if kind == STOP_UP:
        return u > a
    return u < a


@njit(cache=True)
def stop_branch_force(dk, a, u, engaged):
    """Force [N] of a stop (dk [N/m], a [m]) at u [m] on one branch of its law:
    dk (u - a) if engaged, else 0, continued smoothly beyond the kink at u = a."""
    return dk * (u - a) if engaged else 0.0


@njit(cache=True)
def static_tangent(kind, p0, p1, u):
    """Tangent stiffness d f / d u [N/m] of a static element at u [m]."""
    if kind == SPRING:
        return p0
    if kind == STOP_UP:
        return p0 if u > p1 else 0.0
    if kind == STOP_DOWN:
        return p0 if u < p1 else 0.0
    if kind == CUBIC:
        return 3.0 * p0 * u * u
    if kind == ARCTAN:
        x = p1 * u
        return p0 * p1 / (1.0 + x * x)
    return 0.0


@njit(cache=True)
def rate_force(kind, p0, v):
    """Force [N] of a rate element at velocity v [m/s].

    COULOMB returns Fc sgn(v) with sgn(0) = 0: the engine handles sticking
    itself (see ``engine.py``); harmonic balance only needs v != 0 almost
    everywhere.
    """
    if kind == VISCOUS:
        return p0 * v
    if kind == QUADRATIC:
        return p0 * v * abs(v)
    if kind == COULOMB:
        if v > 0.0:
            return p0
        if v < 0.0:
            return -p0
        return 0.0
    return 0.0


@njit(cache=True)
def jenkins_update(k1, fs, s, r, du, direction):
    """New Jenkins element force R [N] after a displacement increment du [m].

    ``s == 0``: exact, rate-independent return map
    ``R <- clip(R + k1 du, -Fs, Fs)`` (exact for monotone du).
    ``s > 0``: smoothed law dR/du = k1 (1 - [sgn du = sgn R] |R/Fs|^s),
    integrated with one midpoint step; it tends to the exact element as
    s grows (the paper's time integration used s = 10).
    ``direction`` is unused by the exact map and kept for a uniform call.
    """
    if s <= 0.0:
        r_new = r + k1 * du
        if r_new > fs:
            return fs
        if r_new < -fs:
            return -fs
        return r_new
    r_mid = r + 0.5 * du * _jenkins_smooth_slope(k1, fs, s, r, du)
    r_new = r + du * _jenkins_smooth_slope(k1, fs, s, r_mid, du)
    if r_new > fs:
        return fs
    if r_new < -fs:
        return -fs
    return r_new


@njit(cache=True)
def _jenkins_smooth_slope(k1, fs, s, r, du):
    if du * r > 0.0:
        return k1 * (1.0 - abs(r / fs) ** s)
    return k1


@njit(cache=True)
def valanis_lambda(E0, Et, sigma0, kappa):
    """lambda of eq. 31 [1/m]: E0 / (sigma0 (1 - kappa Et / E0))."""
    return E0 / (sigma0 * (1.0 - kappa * Et / E0))


@njit(cache=True)
def valanis_coefficients(E0, Et, sigma0, kappa):
    """The constants of eq. 30 that the Valanis laws below use, from the
    element's parameters (E0, Et [N/m], sigma0 [N], kappa [-]):
    (a = lambda / E0 [1/N], b = kappa lambda / E0 [1/N], Q = lambda (E0 -
    kappa Et) / E0 [1/m], B = lambda (1 - kappa) [1/m]). The slope is
    E0 (1 + a d) / (1 + b d); Q and B (and C = b) are those of the exact map.
    Constant per element: a batch computes them once per system."""
    lam = valanis_lambda(E0, Et, sigma0, kappa)
    return lam / E0, kappa * lam / E0, lam * (E0 - kappa * Et) / E0, lam * (1.0 - kappa)


@njit(cache=True)
def valanis_slope(E0, Et, sigma0, kappa, u, fv, direction):
    """dF_V/du [N/m] of the Valanis element (eq. 30), rate-independent form.

    ``direction`` is sgn(u') with the caller keeping the last direction of
    motion when u' = 0 (so sgn(0) never occurs here).
    """
    a, b, _, _ = valanis_coefficients(E0, Et, sigma0, kappa)
    return valanis_slope_ab(E0, Et, a, b, u, fv, direction)


@njit(cache=True)
def valanis_slope_ab(E0, Et, a, b, u, fv, direction):
    """``valanis_slope`` from the coefficients a, b of ``valanis_coefficients``."""
    d = direction * (Et * u - fv)
    return E0 * (1.0 + a * d) / (1.0 + b * d)


@njit(cache=True)
def valanis_update(E0, Et, sigma0, kappa, u, fv, du):
    """F_V [N] after an increment du [m] from (u, F_V): one RK4 step in u."""
    a, b, _, _ = valanis_coefficients(E0, Et, sigma0, kappa)
    return valanis_update_ab(E0, Et, a, b, u, fv, du)


@njit(cache=True)
def valanis_update_ab(E0, Et, a, b, u, fv, du):
    """``valanis_update`` from the coefficients a, b of ``valanis_coefficients``."""
    if du == 0.0:
        return fv
    direction = 1.0 if du > 0.0 else -1.0
    h = du
    k1 = valanis_slope_ab(E0, Et, a, b, u, fv, direction)
    k2 = valanis_slope_ab(E0, Et, a, b, u + 0.5 * h, fv + 0.5 * h * k1, direction)
    k3 = valanis_slope_ab(E0, Et, a, b, u + 0.5 * h, fv + 0.5 * h * k2, direction)
    k4 = valanis_slope_ab(E0, Et, a, b, u + h, fv + h * k3, direction)
    return fv + h * (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0


@njit(cache=True)
def valanis_map_terms(E0, Et, b, Q, u, fv, du):
    """The terms of the exact map for an increment du != 0 [m] from (u, F_V),
    with b, Q of ``valanis_coefficients``: (s, w0 [N], v0 [N/m], c = C v0 [1/m],
    g = Q^2 |du| [1/m])."""
    s = 1.0 if du > 0.0 else -1.0
    w0 = s * (Et * u - fv)
    v0 = E0 - Et + Q * w0
    return s, w0, v0, b * v0, Q * Q * abs(du)


@njit(cache=True)
def valanis_takes_rk4(B, c, g, rk4_max):
    """The exact map's switch (``valanis_map``, terms of ``valanis_map_terms``):
    one RK4 step instead where the state lies outside the law's domain
    (B + c <= 0) or the increment relaxes ln v by at most ``rk4_max``."""
    return B + c <= 0.0 or g <= rk4_max * (B + c)


@njit(cache=True)
def valanis_map(E0, Et, sigma0, kappa, u, fv, du, rk4_max=0.0):
    """F_V [N] after an increment du [m] from (u, F_V): exact solution of eq. 30.

    With s = sgn(du), w = s (Et u - F_V), P = E0 - Et, Q = lambda (E0 - kappa
    Et) / E0 and v = P + Q w, eq. 30 becomes dv/du = -s Q^2 v / (B + C v)
    (B = lambda (1 - kappa), C = kappa lambda / E0), which integrates to

        B ln(v1 / v0) + C (v1 - v0) = -Q^2 |du|.

    t = ln(v1/v0) is the root of a monotone function, convex for C v0 > 0
    and concave otherwise; Newton from its linearisation at t = 0, which lies
    on the side where Newton converges monotonically (bracketed, to 1e-15
    relative in t, so that tiny steps keep their relative accuracy; 2-3
    iterations for the steps of a time integration), gives it. v relaxes towards
    0, the slip line F_V = Et u + s P/Q. The map is exact for any size of du,
    so harmonic balance evaluates the loop at its quadrature nodes only.
    States outside the law's domain (B + C v0 <= 0, where the slope of eq.
    30 is singular) fall back to one RK4 step (``valanis_update``), and so
    do increments that relax ln v by at most ``rk4_max`` (0: never; the
    engine's ``valanis_step``), where RK4 is accurate and needs no
    transcendental calls.
    """
    a, b, Q, B = valanis_coefficients(E0, Et, sigma0, kappa)
    return valanis_map_ab(E0, Et, a, b, Q, B, u, fv, du, rk4_max)


@njit(cache=True)
def valanis_map_ab(E0, Et, a, b, Q, B, u, fv, du, rk4_max):
    """``valanis_map`` from the coefficients of ``valanis_coefficients``."""
    if du == 0.0:
        return fv
    s, w0, v0, c, g = valanis_map_terms(E0, Et, b, Q, u, fv, du)
    if v0 == 0.0:
        return Et * (u + du) - s * w0
    if valanis_takes_rk4(B, c, g, rk4_max):
        return valanis_update_ab(E0, Et, a, b, u, fv, du)
    if c == 0.0:
        t = -g / B
    else:
        # bracket of the root; Newton from the linearisation at t = 0,
        # t0 = -g / (B + c), which lies on the side of the root from which
        # Newton converges monotonically (h(t0) = c (e^t0 - 1 - t0): >= 0 for
        # the convex case c > 0, <= 0 for the concave one), error O(t0^2)
        if c > 0.0:
            lo = -g / B
            hi = min(0.0, (c - g) / B)
        else:
            lo = -(g - c) / B
            hi = -g / B
        t = min(max(-g / (B + c), lo), hi)
        for _ in range(60):
            h = B * t + c * math.expm1(t) + g
            if h == 0.0:
                break
            if h > 0.0:
                hi = min(hi, t)
            else:
                lo = max(lo, t)
            tn = t - h / (B + c * math.exp(t))
            if not lo <= tn <= hi:
                tn = 0.5 * (lo + hi)
            if abs(tn - t) <= 1e-15 * abs(t):
                t = tn
                break
            t = tn
    w1 = w0 + v0 * math.expm1(t) / Q
    return Et * (u + du) - s * w1


#: |ln(v1/v0)| (relaxation per increment) below which ``valanis_step`` takes
#: one RK4 step (local error ~ x^5/120 < 1e-7 relative, far below the sweep
#: errors; RK4 is stable up to x ~ 2.8) instead of the map
VALANIS_RK4_MAX = 0.1


@njit(cache=True)
def valanis_step(E0, Et, sigma0, kappa, u, fv, du):
    """F_V [N] after an increment du [m]: the engine's Valanis update.

    One RK4 step (``valanis_update``, no transcendental calls) where the
    increment relaxes the state by less than ``VALANIS_RK4_MAX`` in
    ln v (see ``valanis_map``), the exact map otherwise: unconditionally
    stable where a time step moves u by many relaxation lengths.
    """
    return valanis_map(E0, Et, sigma0, kappa, u, fv, du, VALANIS_RK4_MAX)


@njit(cache=True)
def valanis_step_ab(E0, Et, a, b, Q, B, u, fv, du):
    """``valanis_step`` from the coefficients of ``valanis_coefficients``."""
    return valanis_map_ab(E0, Et, a, b, Q, B, u, fv, du, VALANIS_RK4_MAX)


@njit(cache=True)
def valanis_step_exact(E0, Et, b, Q, B, u, fv, du):
    """True where ``valanis_step`` takes the exact map (or its closed form on
    the slip line) for the increment du [m] from (u, F_V), False where it takes
    one RK4 step (``valanis_update``) or returns F_V (du = 0); b, Q, B of
    ``valanis_coefficients``. Lets a batch take the RK4 step in every system
    at once and redo only these."""
    if du == 0.0:
        return False
    _, _, v0, c, g = valanis_map_terms(E0, Et, b, Q, u, fv, du)
    return v0 == 0.0 or not valanis_takes_rk4(B, c, g, VALANIS_RK4_MAX)


@njit(cache=True)
def static_force_sum(kinds, pars, u):
    """Sum of the static element forces [N] at u [m] for one system.

    kinds: int64[n_el]; pars: float64[n_el, 4].
    """
    f = 0.0
    for e in range(kinds.shape[0]):
        k = kinds[e]
        if k <= ARCTAN:
            f += static_force(k, pars[e, 0], pars[e, 1], u)
    return f


@njit(cache=True)
def rate_force_sum(kinds, pars, v):
    """Sum of the rate element forces [N] at v [m/s] (Coulomb included)."""
    f = 0.0
    for e in range(kinds.shape[0]):
        k = kinds[e]
        if k >= VISCOUS and k <= COULOMB:
            f += rate_force(k, pars[e, 0], v)
    return f


@njit(cache=True)
def static_force_array(kinds, pars, u):
    """Vectorised ``static_force_sum`` over an array of displacements [m]."""
    out = np.empty(u.shape[0])
    for i in range(u.shape[0]):
        out[i] = static_force_sum(kinds, pars, u[i])
    return out


@njit(cache=True)
def rate_force_array(kinds, pars, v):
    """Vectorised ``rate_force_sum`` over an array of velocities [m/s]."""
    out = np.empty(v.shape[0])
    for i in range(v.shape[0]):
        out[i] = rate_force_sum(kinds, pars, v[i])
    return out


@njit(cache=True)
def hysteretic_path(kinds, pars, u, z0):
    """Force [N] of the (at most one) state element along a displacement path.

    u: float64[n] displacement samples [m] (monotone between samples);
    z0: initial element force [N]. Returns float64[n]; zeros if the model
    has no state element. Used by harmonic balance for converged loops and
    by the tests. Valanis: the exact map ``valanis_map`` (any sample
    spacing); the engine steps the same law with ``valanis_update`` (one RK4
    step in u per time step, ~1e-12 relative at its step sizes).
    """
    n = u.shape[0]
    out = np.zeros(n)
    for e in range(kinds.shape[0]):
        k = kinds[e]
        if k == JENKINS or k == VALANIS:
            z = z0
            out[0] = z
            for i in range(1, n):
                du = u[i] - u[i - 1]
                if k == JENKINS:
                    z = jenkins_update(pars[e, 0], pars[e, 1], pars[e, 2], z, du, 0.0)
                else:
                    z = valanis_map(pars[e, 0], pars[e, 1], pars[e, 2], pars[e, 3], u[i - 1], z, du)
                out[i] = z
            return out
    return out
