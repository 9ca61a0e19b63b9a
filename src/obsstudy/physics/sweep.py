"""Automatic swept-sine design from the harmonic-balance prediction.

For every force level the design answers: which band, how fast, which time
step, how long to wait for the start-up transient, and where to start.

Band. HB gives the largest response amplitude A_top at this force (the
largest root of the phase-resonance curve p(A) = p, i.e. the upper branch a
sweep can ride) and the backbone f_r(A). The band covers the backbone over
0 < A <= A_top (so it contains the resonance of both sweep directions,
including the jump-up point of a down sweep of a hardening system, which
lies between the small-amplitude and the top frequency), widened on both
sides by ``margin_bandwidths`` half-power bandwidths 2 zeta f (at least
``margin_min`` relative).

Rate (the convergence criterion). Near resonance the response amplitude
relaxes to its steady value at a rate sigma (``amplitude_relaxation``:
d(ceq A)/dA / (2 m), i.e. zeta omega for viscous damping, capped at the
resonance's own zeta omega), so a sweep at rate r [Hz/s] makes the observed
peak lag by about r / sigma. The rate keeps this lag below ``lag``
half-bandwidths zeta f and below ``lag_rel`` f:

    r = sigma * f * min(lag * zeta, lag_rel)       (zeta at A_top; sigma, f at the peak)

sigma and f are taken where the sweep finds its largest response: the top of
the HB frequency response on the branch through A_top (``hb.amplitude_peak``).
With rate-independent damping that is the phase resonance; viscous damping
puts it lower by a factor sqrt(1 - 2 zeta^2); heavy rate-dependent damping
far lower (clearance+quadratic_damping: zeta 1.01 at a phase resonance of
9.15 Hz, its response peaks at 2.4 Hz, where the phase-resonance rate made
the up sweep lag by 18 %). A peak below the band (an overdamped level whose
largest response tends to the quasi-static one) is held at the band's low
end, where the sweep then finds its maximum (status ``band_edge``).

For viscous damping and light damping this is r = lag * 2 pi zeta^2 f^2:
``lag`` is the classical dimensionless sweep rate eta = alpha / (zeta
omega)^2 (alpha = 2 pi r). Friction-type damping (Coulomb, slipping Jenkins)
widens the resonance (zeta) but hardly speeds up the amplitude relaxation
(sigma); heavy damping flattens the peak, so its frequency needs the
relative bound. A resonance that is steeper than a linear one, or relaxes
more slowly (the cusp of a hardening or softening response, just below the
force at which it folds), needs a slower sweep for the same lag: the rate is
divided by the ``slowdown`` of :func:`tracking` (1 for a linear resonance,
at most ``slowdown_max``), from the HB response at this force and its
slow-flow decay rates (``hb.forced_response``). A level whose response
folds keeps the rate (its jump is delayed by nature, see below).
The defaults (lag = 0.05, lag_rel = 2e-4) are measured, not
assumed (tests/test_time_vs_hb.py; figures in docs/physics.md): halving the
rate moves f_res and u_amp by less than 0.2 % / 0.5 % on the resonant
branch. A passage through a jump (saddle-node) converges more slowly: its
position depends on the rate by nature. A simulation is capped at
``max_cycles`` excitation cycles; the rows record band and duration.

The band always holds the backbone [lo, hi] between the small-amplitude
resonance and the top amplitude's (an up sweep of a hardening system starts
below the former, or it would stay on the lower branch); its margin beyond
is at most down to band_ratio x lo and up to hi / band_ratio. A model with no
stiffness at rest (clearance) has a backbone starting at 0 Hz; its up sweep
starts at rest, at band_ratio/5 x f_peak, low enough for the free mass to
reach the stops and ride the resonant branch.

Time step: ``points_per_cycle`` steps per period of the highest frequency
of the band or of the stiffest tangent stiffness the motion can reach
(engaged stops, stuck friction elements), whichever is higher, and at least
as many per 2 pi / (damping rate) (viscous and quadratic damping's tangent
per mass at the largest velocity: quadratic damping at large amplitudes). The
largest velocity is 1.5 x the smaller of 2 pi f_fast A_top and the velocity at
which the damping would dissipate all the power the force can put in
(:func:`power_velocity`): near critical damping (the clearance laws with
quadratic damping at the strong design's forces) the first overstates it ~2x.

Start: the steady state of the equivalent linear system (HB keq, ceq at
small amplitude) at the start frequency, so that the start-up transient is
small; extraction ignores the first ``settle_tau`` time constants.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import InputError
from ..jumps import JUMP_F_TOL, JUMP_U_TOL
from . import elements as el
from . import hb
from .models import Model


class SweepError(InputError):
    """Invalid sweep settings (names the setting and the allowed values)."""


@dataclass(frozen=True)
class SweepSettings:
    """Sweep design settings (all optional; defaults give converged results).

    points_per_cycle: time steps per period of the fastest motion [-]
    lag: peak lag per sweep in half-power half-bandwidths zeta f [-] (sets the rate)
    lag_rel: largest peak lag relative to the resonance frequency [-]
    margin_bandwidths: band margin beyond the backbone, in bandwidths 2 zeta f [-]
    margin_min: minimum band margin relative to the resonance frequency [-]
    band_ratio: the band stays within [band_ratio, 1/band_ratio] x f_peak [-]
    settle_tau: start-up time ignored by the extraction, in viscous time constants 2m/c [-]
    max_cycles: cap on excitation cycles of one simulation [-]
    band: (f_lo, f_hi) [Hz] overriding the automatic band
    duration: sweep duration [s] overriding the automatic rate
    zeta_floor: smallest damping ratio used for the rate [-]
    jump_u_tol: relative up/down amplitude difference that flags a jump [-]
    jump_f_tol: up/down frequency difference that flags a jump, in zeta f [-]
    hb_bias: harmonic balance with the bias (mean offset) term
    u_limit_factor: |u| beyond this many times max(A_top, u_ref) is divergence
    slowdown_max: largest reduction of the rate at a steep resonance (``tracking``) [-]
    threads: threads for the engine (None: numba's default)
    """

    points_per_cycle: float = 40.0
    lag: float = 0.05
    lag_rel: float = 2e-4
    margin_bandwidths: float = 6.0
    margin_min: float = 0.01
    band_ratio: float = 0.5
    settle_tau: float = 5.0
    max_cycles: float = 4e5
    band: tuple[float, float] | None = None
    duration: float | None = None
    zeta_floor: float = 1e-4
    jump_u_tol: float = JUMP_U_TOL
    jump_f_tol: float = JUMP_F_TOL
    hb_bias: bool = True
    u_limit_factor: float = 50.0
    slowdown_max: float = 10.0
    threads: int | None = None

    def __post_init__(self):
        positive = (
            "points_per_cycle",
            "lag",
            "lag_rel",
            "margin_bandwidths",
            "settle_tau",
            "max_cycles",
            "zeta_floor",
            "jump_u_tol",
            "jump_f_tol",
            "u_limit_factor",
            "slowdown_max",
        )
        for name in positive:
            x = getattr(self, name)
            if not (isinstance(x, (int, float)) and math.isfinite(x) and x > 0):
                raise SweepError(f"sweep setting {name!r} must be a positive number, got {x!r}")
        if not (0 < self.band_ratio < 1):
            raise SweepError(f"sweep setting 'band_ratio' must be in (0, 1), got {self.band_ratio!r}")
        if not (0 <= self.margin_min < 1):
            raise SweepError(f"sweep setting 'margin_min' must be in [0, 1), got {self.margin_min!r}")
        if self.slowdown_max < 1:
            raise SweepError(f"sweep setting 'slowdown_max' must be >= 1, got {self.slowdown_max!r}")
        if self.points_per_cycle < 8:
            raise SweepError(
                f"sweep setting 'points_per_cycle' must be >= 8 (RK4 accuracy), got {self.points_per_cycle!r}"
            )
        if self.band is not None:
            lo, hi = self.band
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
                raise SweepError(
                    f"sweep setting 'band' must be F_LO F_HI with 0 < F_LO < F_HI [Hz], got {self.band!r}"
                )
        if self.duration is not None and not (math.isfinite(self.duration) and self.duration > 0):
            raise SweepError(f"sweep setting 'duration' must be > 0 [s], got {self.duration!r}")
        if self.threads is not None and (not isinstance(self.threads, int) or self.threads < 1):
            raise SweepError(f"sweep setting 'threads' must be a positive integer, got {self.threads!r}")

    def with_(self, **kw) -> SweepSettings:
        return replace(self, **kw)


@dataclass
class SweepDesign:
    """Per-level design arrays (length n_levels) for one model and its forces.

    f_lo, f_hi [Hz]: band; f_peak [Hz], zeta [-], A_top [m]: HB prediction
    (NaN where HB has no solution); sigma [1/s]: amplitude relaxation rate
    (see :func:`amplitude_relaxation`); rate [Hz/s]; duration [s]; dt [s];
    t_settle [s]; u_init [m] / v_init [m/s] at f_lo (up sweep) and f_hi
    (down sweep) as ``u_init_up`` etc.; u_limit [m]; margin [Hz]: band margin
    beyond the backbone actually realised (smaller side); slowdown [-]: the
    rate's reduction at a steep resonance (:func:`tracking`); fold (bool): the
    HB response at this force is multi-valued, i.e. it folds in its resonant
    region (:func:`tracking`) or the phase-resonance force p(A) has more than
    one root on rising branches.
    """

    f_lo: np.ndarray
    f_hi: np.ndarray
    f_peak: np.ndarray
    zeta: np.ndarray
    sigma: np.ndarray
    A_top: np.ndarray
    rate: np.ndarray
    duration: np.ndarray
    dt: np.ndarray
    t_settle: np.ndarray
    u_limit: np.ndarray
    margin: np.ndarray
    slowdown: np.ndarray
    fold: np.ndarray
    init: dict = field(default_factory=dict)  # sweep -> (u_init, v_init)


def _fastest_stiffness(model: Model, a_max: float) -> float:
    """Stiffness [N/m] that sets the fastest motion for |u| <= a_max.

    Springs and stops count with their tangent (a stop in contact is a
    stiffer linear oscillator, however short the contact); smooth cubic and
    arctan terms with their largest secant (their tangent overstates the
    frequency content); stuck hysteretic elements with their stick stiffness
    (Valanis: the unloading slope stays below E0 / kappa).
    """
    k_lin = np.zeros(3)  # tangent of springs and stops at -a_max, 0, a_max
    k = 0.0
    for kind, p in zip(model.kinds, model.pars):
        kind = int(kind)
        if kind in (el.SPRING, el.STOP_UP, el.STOP_DOWN):
            k_lin += [el.static_tangent(kind, p[0], p[1], x) for x in (-a_max, 0.0, a_max)]
        elif kind == el.CUBIC:
            k += max(p[0], 0.0) * a_max**2
        elif kind == el.ARCTAN:
            k += max(p[0] * p[1], 0.0)
        elif kind == el.JENKINS:
            k += p[0]
        elif kind == el.VALANIS:
            k += p[0] / p[3]
    return float(max(k + k_lin.max(), 0.0))


def _damping_coefficients(model: Model) -> tuple[float, float]:
    """(c [N s/m], cnl [N s^2/m^2]): the model's viscous and quadratic damping coefficients."""
    c = cnl = 0.0
    for kind, p in zip(model.kinds, model.pars):
        kind = int(kind)
        if kind == el.VISCOUS:
            c += max(p[0], 0.0)
        elif kind == el.QUADRATIC:
            cnl += max(p[0], 0.0)
    return c, cnl


def _damping_rate(model: Model, v_max: float) -> float:
    """Fastest decay rate [1/s] of the damping forces for |v| <= v_max [m/s]:
    (c + 2 cnl v_max) / m, the tangent of viscous and quadratic damping per mass.

    An explicit step must resolve it like a frequency (RK4 is unstable for
    rate x dt > 2.8): quadratic damping at large amplitudes is stiff."""
    c, cnl = _damping_coefficients(model)
    return (c + 2.0 * cnl * v_max) / model.m


def power_velocity(model: Model, p_amp: float) -> float:
    """Velocity amplitude V [m/s] at which viscous and quadratic damping dissipate all the
    power a force p_amp [N] can put in: c V + 8 cnl V^2 / (3 pi) = p_amp (the power balance
    of a periodic motion v = V cos, the input at most p_amp V / 2); inf without them.

    Every other element dissipates or stores, so a steady response moves slower than V,
    whatever its stiffness: it bounds the damping rate where the amplitude would not
    (a motion near critical damping)."""
    c, cnl = _damping_coefficients(model)
    a = 8.0 * cnl / (3.0 * math.pi)
    if a > 0.0:
        return (math.sqrt(c * c + 4.0 * a * p_amp) - c) / (2.0 * a)
    return p_amp / c if c > 0.0 else math.inf


def _steady_state(model: Model, p_amp, f, keq, ceq):
    """u(0), v(0) of the linear steady state u = p|H| sin(W t - theta) at f [Hz]."""
    w = 2 * np.pi * f
    re = keq - model.m * w**2
    im = w * ceq
    mag = p_amp / np.hypot(re, im)
    theta = np.arctan2(im, re)
    return -mag * np.sin(theta), mag * w * np.cos(theta)


def amplitude_relaxation(model: Model, a: float, w: float) -> float:
    """Rate sigma [1/s] at which the resonant amplitude relaxes to its steady value.

    Energy balance at phase resonance, m w^2 A dA/dt = p w A / 2 - w^2 ceq(A) A^2 / 2,
    linearised about the steady amplitude a [m] at w [rad/s]:
    sigma = d(ceq A)/dA / (2 m). Viscous damping gives zeta w; Coulomb
    friction and a slipping Jenkins element add (almost) nothing, because
    the energy they dissipate per cycle grows only linearly with A, like the
    power the force feeds in; quadratic damping adds more than its ceq.
    """
    h = 1e-4
    aa = np.array([a * (1 - h), a * (1 + h)])
    _, ceq = hb.describing_function(model, aa, W=np.full(2, w))
    return float((ceq[1] * aa[1] - ceq[0] * aa[0]) / (aa[1] - aa[0]) / (2 * model.m))


def _bounded_relaxation(sigma: float, f: float, zeta: float, zeta_floor: float) -> float:
    """The amplitude relaxation rate sigma [1/s] at f [Hz], at least zeta_floor 2 pi f and never
    faster than the resonance's own zeta omega (zeta [-]: the damping ratio at A_top)."""
    return min(max(sigma, zeta_floor * 2 * math.pi * f), 2 * math.pi * f * zeta)


def rising_branch(model: Model, a: np.ndarray, with_bias: bool) -> np.ndarray:
    """True where the phase-resonance force grows with amplitude, dp/dA > 0.

    A root on a falling part of p(A) (e.g. cubic softening beyond its
    potential barrier, where f_res -> 0) is not reached by a force-controlled
    test; its row is kept with status ``falling_branch``.
    """
    h = 1e-6
    lo = hb.phase_resonance(model, a * (1 - h), with_bias=with_bias)["p_amp"]
    hi = hb.phase_resonance(model, a * (1 + h), with_bias=with_bias)["p_amp"]
    return ~(hi < lo)


#: amplitudes of the resonant region: A_top / sqrt(2) .. A_top (the half-power points)
_TRACK_POINTS = 49


def _side_folds(a: np.ndarray, f: np.ndarray, det: np.ndarray) -> bool:
    """True where one side of an HB frequency response folds: over its points a [m]
    (ascending), f [Hz], d f / d A changes sign (needs >= 3 points) or the slow-flow
    determinant det (``hb.forced_response``) is <= 0 (a saddle-node)."""
    turns = a.size >= 3 and bool(np.any(np.diff(np.sign(np.gradient(f, a, edge_order=2))) != 0))
    return turns or bool(np.any(det <= 0))


def tracking(
    model: Model, p: float, a_top: float, q_ref: float, settings: SweepSettings
) -> tuple[float, bool]:
    """(slowdown, fold) of the rate at one force level p [N] with top amplitude a_top [m].

    A swept response lags its steady state by about e = (r / lambda) dA/df
    (rate r [Hz/s], slow-flow decay rate lambda [1/s], slope of the response
    dA/df [m/Hz]), relative to A: e / A = r / q with the *tracking rate*
    q = lambda A |df/dA| [Hz/s]. On the resonant region of the HB response at
    this force (A_top / sqrt(2) <= A < A_top, both sides of the peak,
    ``hb.forced_response``) its smallest value q_min is compared with q_ref =
    sigma 2 zeta f_peak [Hz/s], the linear system's (decay zeta omega,
    A |df/dA| = 2 zeta f at the half-power points): the design's rate rule
    holds e / A for a linear resonance, and the rate is divided by
    slowdown = clip(q_ref / q_min, 1, ``slowdown_max``) where the resonance
    is steeper or relaxes more slowly (near a fold: the cusp of a hardening
    or softening response). ``fold``: the response folds in the resonant
    region (det J <= 0, or f(A) turns on one side): the peak of one sweep is
    then a passage through a saddle-node, delayed by the sweep by nature; its
    rate is not reduced (slowdown 1).
    """
    if not (np.isfinite(a_top) and a_top > 0 and np.isfinite(q_ref) and q_ref > 0):
        return 1.0, False
    A = a_top * np.linspace(1.0 / math.sqrt(2.0), 1.0, _TRACK_POINTS)[:-1]
    fr = hb.forced_response(model, p, A, with_bias=settings.hb_bias)
    q_min, fold = math.inf, False
    for side in ("lo", "hi"):
        f = fr[f"W_{side}"] / (2 * math.pi)
        ok = np.isfinite(f)
        if ok.sum() < 3:
            continue
        a, f, lam, det = A[ok], f[ok], fr[f"rate_{side}"][ok], fr[f"det_{side}"][ok]
        if _side_folds(a, f, det) or np.any(lam <= 0):
            fold = True
            continue
        dfda = np.gradient(f, a, edge_order=2)
        q_min = min(q_min, float(np.min(lam * a * np.abs(dfda))))
    if fold or not math.isfinite(q_min):
        return 1.0, fold
    return float(min(max(q_ref / q_min, 1.0), settings.slowdown_max)), False


#: amplitudes scanned by :func:`multi_valued`: A_top x 10^-3 .. A_top, geometric
_SCAN_POINTS = 97
_SCAN_DECADES = 3.0


def multi_valued(model: Model, p: float, a_top: float, band: tuple[float, float], with_bias: bool) -> bool:
    """True where the HB frequency response at force p [N] is multi-valued
    anywhere in the swept band [Hz], not only in its resonant region.

    ``tracking``'s fold looks at A_top / sqrt(2) .. A_top. A saddle-node can
    also sit on a skirt: a clearance's grazing fold, where the response
    first touches the stops, lies at an amplitude of the order of its gap
    (quick study, clearance b = 0.4 m at 2387 N: A_top 47 m, fold near 0.7 m),
    and a sweep that passes it may jump there, by an amount that depends on
    its rate by nature. Scans ``hb.forced_response`` over A_top x 10^-3 ..
    A_top (``_SCAN_POINTS``, geometric) on both sides of the peak; True if a
    side folds (``_side_folds``, the test ``tracking`` applies to the resonant
    region) over its points whose frequency lies in the band."""
    if not (np.isfinite(a_top) and a_top > 0):
        return False
    A = a_top * np.geomspace(10.0**-_SCAN_DECADES, 1.0, _SCAN_POINTS)[:-1]
    fr = hb.forced_response(model, p, A, with_bias=with_bias)
    for side in ("lo", "hi"):
        f = fr[f"W_{side}"] / (2 * math.pi)
        inb = np.isfinite(f) & (f >= band[0]) & (f <= band[1])
        if _side_folds(A[inb], f[inb], fr[f"det_{side}"][inb]):
            return True
    return False


def design(model: Model, p_amp: np.ndarray, settings: SweepSettings) -> SweepDesign:
    """Sweep design for each force level p_amp [N] of one model (see module doc)."""
    p_amp = np.asarray(p_amp, dtype=float)
    n = p_amp.size
    s = settings
    a_lo, _ = hb.amplitude_range(model)
    bb = hb.backbone(model, with_bias=s.hb_bias)  # cached: shared with the root finder
    grid = bb["A"]
    roots = hb.amplitudes_at_forces(model, p_amp, with_bias=s.hb_bias)

    k0 = model.k_small()
    if k0 > 0:
        f_small = math.sqrt(k0 / model.m) / (2 * math.pi)
        zeta_small = model.c / (2 * math.sqrt(k0 * model.m))
    else:  # no stiffness at rest (clearance): smallest amplitude of the backbone
        ok = np.isfinite(bb["f_res"])
        f_small = float(bb["f_res"][ok][0]) if ok.any() else 1.0
        zeta_small = float(bb["zeta_eq"][ok][0]) if ok.any() else s.zeta_floor

    out = {
        k: np.full(n, np.nan)
        for k in (
            "f_lo",
            "f_hi",
            "f_peak",
            "zeta",
            "sigma",
            "A_top",
            "rate",
            "duration",
            "dt",
            "t_settle",
            "u_limit",
            "margin",
            "slowdown",
        )
    }
    fold = np.zeros(n, dtype=bool)
    sigma_visc = model.c / (2 * model.m)
    for i in range(n):
        up = (
            [a for a, ok in zip(roots[i], rising_branch(model, np.asarray(roots[i]), s.hb_bias)) if ok]
            if roots[i]
            else []
        )
        if up:
            a_top = max(up)
            top = hb.phase_resonance(model, np.array([a_top]), with_bias=s.hb_bias)
            f_pk, z_pk = float(top["f_res"][0]), float(top["zeta_eq"][0])
            sigma = amplitude_relaxation(model, a_top, 2 * math.pi * f_pk)
            sel = (grid <= a_top) & np.isfinite(bb["f_res"])
            fb = np.concatenate([bb["f_res"][sel], [f_pk]])
            if k0 > 0:
                fb = np.append(fb, f_small)
            lo, hi = float(fb.min()), float(fb.max())
            out["A_top"][i], out["f_peak"][i], out["zeta"][i] = a_top, f_pk, z_pk
        else:
            f_pk, z_pk, sigma = f_small, zeta_small, sigma_visc
            lo = hi = f_small
        z = max(z_pk, s.zeta_floor)
        sigma = _bounded_relaxation(sigma, f_pk, z, s.zeta_floor)
        margin = max(s.margin_bandwidths * 2 * z * f_pk, s.margin_min * f_pk)
        if k0 > 0:
            # the band always holds the backbone [lo, hi] (an up sweep of a
            # hardening system must start below its small-amplitude resonance
            # to climb the upper branch); the margin is at most the ratio
            band_lo = max(lo - margin, s.band_ratio * lo)
            band_hi = min(hi + margin, hi / s.band_ratio)
        else:
            band_lo = max(lo - margin, s.band_ratio / 5 * f_pk)
            band_hi = min(hi + margin, f_pk / s.band_ratio)
        if s.band is not None:
            band_lo, band_hi = s.band
        slowdown, fold[i] = tracking(model, float(p_amp[i]), out["A_top"][i], sigma * 2 * z * f_pk, s)
        fold[i] |= len(up) > 1  # several amplitudes on rising branches: multi-valued too
        # the lag is held where the sweep finds its largest response: the amplitude peak
        # (below the phase resonance with rate-dependent damping), at most down to the band
        f_r, sigma_r = f_pk, sigma
        if up:
            a_amp, w_amp = hb.amplitude_peak(model, p_amp[i], out["A_top"][i], with_bias=s.hb_bias)
            f_amp = float(w_amp) / (2 * math.pi)
            if f_amp < f_pk:
                f_r = max(f_amp, band_lo)
                sigma_r = amplitude_relaxation(model, float(a_amp), 2 * math.pi * f_r)
                sigma_r = _bounded_relaxation(sigma_r, f_r, z, s.zeta_floor)
        rate = sigma_r * f_r * min(s.lag * z, s.lag_rel) / slowdown
        duration = (band_hi - band_lo) / rate
        f_mean = 0.5 * (band_lo + band_hi)
        duration = min(duration, s.max_cycles / f_mean)
        if s.duration is not None:
            duration = s.duration
        a_scale = max(out["A_top"][i] if np.isfinite(out["A_top"][i]) else 0.0, model.u_ref)
        kt = _fastest_stiffness(model, 1.5 * a_scale)
        f_fast = max(band_hi, math.sqrt(kt / model.m) / (2 * math.pi))
        v_max = 1.5 * min(2 * math.pi * f_fast * a_scale, power_velocity(model, float(p_amp[i])))
        f_fast = max(f_fast, _damping_rate(model, v_max) / (2 * math.pi))
        tau = 1.0 / max(sigma_visc, s.zeta_floor * 2 * math.pi * band_lo)
        out["f_lo"][i], out["f_hi"][i], out["sigma"][i] = band_lo, band_hi, sigma
        out["rate"][i] = (band_hi - band_lo) / duration
        out["duration"][i] = duration
        out["dt"][i] = 1.0 / (s.points_per_cycle * f_fast)
        out["t_settle"][i] = min(s.settle_tau * tau, 0.25 * duration)
        out["u_limit"][i] = s.u_limit_factor * a_scale
        # margin realised on the tighter side (the band may be clipped by
        # band_ratio or an explicit band): the band-edge test uses it
        out["margin"][i] = max(min(margin, lo - band_lo, band_hi - hi), 0.0)
        out["slowdown"][i] = slowdown

    # equivalent linear system at small amplitude for the initial state
    keq0, ceq0 = hb.describing_function(model, np.array([a_lo]), W=2 * math.pi * np.array([f_small]))
    init = {}
    for sweep, f0 in (("up", out["f_lo"]), ("down", out["f_hi"])):
        if k0 > 0:
            init[sweep] = _steady_state(model, p_amp, f0, float(keq0[0]), float(ceq0[0]))
        else:  # no stiffness at rest: start at rest in the gap
            init[sweep] = (np.zeros(n), np.zeros(n))
    return SweepDesign(init=init, fold=fold, **out)
