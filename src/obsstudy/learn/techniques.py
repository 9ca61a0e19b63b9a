"""Measurements beyond the linearity plot: which one reveals which nonlinearity.

A *technique* is a set of measurements a ground vibration test records at
each force level's resonance point (docs/analysis.md, section 11):

* ``plot``: the two linearity plots (``features.FEATURES``; the paper);
* ``offset``: + the mean offset u_mean / u_amp of the response;
* ``harmonics``: + the 2nd and 3rd harmonics of the response, U2/U1 and U3/U1
  (amplitude and phase) over the resonant cycle;
* ``force_state``: + the force-state map of the largest level's resonant
  cycle, cut into its stiffness and damping sections
  (``learn.force_state``);
* ``all``: every measurement together (the swept sine: the one method that
  records them all).

Availability follows the method, never the label: first-order harmonic
balance has no higher harmonics and no time history (``harmonics`` and
``force_state`` need the swept sine), and the paper's HB has no bias term
(no ``offset``). Every feature is dimensionless and invariant to the scale of
force, displacement and mass (``learn.force_state``: the mass).

**Measurement noise** (the plots' relative noise ``noise``, times a ratio of
``features``): the offset ratio gets additive noise of std ``noise *
offset_noise_ratio``; each harmonic ratio a complex additive noise floor of
std ``noise * harmonic_noise_ratio`` (the amplitude and phase are those of
the noisy complex ratio); each point of the force-state snapshot additive
noise of std ``noise * force_state_noise_ratio`` times the cycle's max |u|,
|v| and |r|. The draws are a stream of their own per measurement (salted
seeds), so the plot features do not change when a technique is added.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..io import METHODS
from . import force_state

#: the techniques, in the order of the tables
TECHNIQUES = ("plot", "offset", "harmonics", "force_state", "all")
#: the measurement groups a technique adds to the plot
MEASUREMENTS = ("offset", "harmonics", "force_state")
#: methods that record each measurement group (first-order HB: no harmonics, no
#: time history; the paper's HB: no bias term, so no offset)
AVAILABLE = {
    "plot": METHODS,
    "offset": ("hb", "time"),
    "harmonics": ("time",),
    "force_state": ("time",),
}

OFFSET_FEATURES = (
    "feat_o_top",  # u_mean / u_amp at the largest amplitude
    "feat_o_maxabs",  # max |u_mean / u_amp| over the levels
    "feat_o_slope",  # LS slope of u_mean / u_amp against u / u_max
)
HARMONIC_FEATURES = (
    "feat_h2_top",  # |U2 / U1| at the largest amplitude
    "feat_h3_top",  # |U3 / U1| at the largest amplitude
    "feat_h2_max",  # max |U2 / U1| over the levels
    "feat_h3_max",  # max |U3 / U1| over the levels
    "feat_h2_slope",  # LS slope of |U2 / U1| against u / u_max
    "feat_h3_slope",  # LS slope of |U3 / U1| against u / u_max
    "feat_h2_cos",  # cos of arg U2 - 2 arg U1 at the largest amplitude
    "feat_h2_sin",
    "feat_h3_cos",  # cos of arg U3 - 3 arg U1 at the largest amplitude
    "feat_h3_sin",
)
#: stiffness section: departure of s(x) from its chord at these x (x = (u - u_c) / A)
CHORD_X = (-0.5, -0.25, 0.0, 0.25, 0.5)
#: damping section: odd part of d(y) at these y (y = v / V)
DAMPING_Y = (0.25, 0.5, 0.75)
#: the levels whose force-state maps are features: the lowest and the largest force
FS_LEVELS = ("lo", "hi")
#: the levels in words
FS_LEVEL_WORDS = {"lo": "lowest", "hi": "largest"}


def _chord_name(x: float) -> str:
    """Feature name (without the level) of the stiffness section's chord departure at x."""
    return f"s_{'m' if x < 0 else 'p'}{abs(round(100 * x))}"


def _damping_name(y: float) -> str:
    """Feature name (without the level) of the damping section's odd part at y."""
    return f"d_{round(100 * y)}"


FORCE_STATE_FEATURES = tuple(
    f"feat_fs_{at}_{name}"
    for at in FS_LEVELS
    for name in tuple(map(_chord_name, CHORD_X)) + tuple(map(_damping_name, DAMPING_Y))
)
_ORD = {2: "2nd", 3: "3rd"}
#: every measurement feature in words (``obsstudy classify``'s warnings)
FEATURE_WORDS = {
    "feat_o_top": "mean offset u_mean / u_amp at the largest amplitude",
    "feat_o_maxabs": "largest mean offset |u_mean / u_amp| over the levels",
    "feat_o_slope": "slope of the mean offset u_mean / u_amp against the amplitude",
    **{
        k: v
        for h in (2, 3)
        for k, v in (
            (f"feat_h{h}_top", f"{_ORD[h]} harmonic |U{h}/U1| at the largest amplitude"),
            (f"feat_h{h}_max", f"largest {_ORD[h]} harmonic |U{h}/U1| over the levels"),
            (f"feat_h{h}_slope", f"slope of the {_ORD[h]} harmonic |U{h}/U1| against the amplitude"),
            (f"feat_h{h}_cos", f"cosine of the {_ORD[h]} harmonic's phase at the largest amplitude"),
            (f"feat_h{h}_sin", f"sine of the {_ORD[h]} harmonic's phase at the largest amplitude"),
        )
    },
    **{
        f"feat_fs_{at}_{_chord_name(x)}": (
            f"departure of the stiffness section from its chord at x = {x:g} "
            f"(force-state map at the {FS_LEVEL_WORDS[at]} force)"
        )
        for at in FS_LEVELS
        for x in CHORD_X
    },
    **{
        f"feat_fs_{at}_{_damping_name(y)}": (
            f"odd part of the damping section at y = {y:g} "
            f"(force-state map at the {FS_LEVEL_WORDS[at]} force)"
        )
        for at in FS_LEVELS
        for y in DAMPING_Y
    },
}
#: the features of each measurement group
GROUP_FEATURES = {
    "offset": OFFSET_FEATURES,
    "harmonics": HARMONIC_FEATURES,
    "force_state": FORCE_STATE_FEATURES,
}
#: seed salts of the measurement noise (streams apart from the plots')
SALT = {"offset": ("offset",), "harmonics": ("harmonics",), "force_state": ("force_state",)}


def groups(technique: str, method: str) -> tuple[str, ...]:
    """Measurement groups (beyond the plot) of ``technique`` for ``method``.

    Raises ``ValueError`` naming the techniques for an unknown one; returns
    None where the method does not record a group the technique needs
    (``all``: every group, so the swept sine only).
    """
    if technique not in TECHNIQUES:
        raise ValueError(f"unknown technique {technique!r}; allowed: {', '.join(TECHNIQUES)}")
    if technique == "plot":
        return ()
    if technique == "all":
        return MEASUREMENTS if all(method in AVAILABLE[g] for g in MEASUREMENTS) else None
    return (technique,) if method in AVAILABLE[technique] else None


def methods_of(technique: str, methods=METHODS) -> tuple[str, ...]:
    """The methods of ``methods`` that have ``technique``."""
    return tuple(m for m in methods if groups(technique, m) is not None)


def feature_columns(technique: str, method: str, plot_features) -> list[str]:
    """Feature columns of ``technique`` for ``method``: the plot's, then each group's."""
    gs = groups(technique, method)
    if gs is None:
        raise ValueError(f"technique {technique!r} is not available for method {method!r}")
    cols = list(plot_features)
    for g in gs:
        cols += GROUP_FEATURES[g]
    return cols


def all_features() -> tuple[str, ...]:
    """Every feature column of the measurement groups."""
    return OFFSET_FEATURES + HARMONIC_FEATURES + FORCE_STATE_FEATURES


# --------------------------------------------------------------------------
# features of each measurement (arrays (n_curves, n_levels), NaN = missing level)
# --------------------------------------------------------------------------


def _top(a, y):
    """a at the level of largest y per row (NaN where y has no finite value)."""
    yy = np.where(np.isfinite(y), y, -np.inf)
    i = np.argmax(yy, axis=1)
    out = a[np.arange(len(a)), i]
    return np.where(np.isfinite(y).any(axis=1), out, np.nan)


def _slope(x, y):
    """LS slope of y on x per row over the levels where both are finite."""
    w = np.isfinite(x) & np.isfinite(y)
    n = np.maximum(w.sum(axis=1), 1)
    xb = np.where(w, x, 0).sum(axis=1) / n
    yb = np.where(w, y, 0).sum(axis=1) / n
    dx = np.where(w, x - xb[:, None], 0)
    dy = np.where(w, y - yb[:, None], 0)
    sxx = (dx * dx).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = (dx * dy).sum(axis=1) / sxx
    return np.where((w.sum(axis=1) >= 2) & (sxx > 1e-300), s, np.nan)


def _nanmax(a):
    with np.errstate(invalid="ignore"):
        m = np.where(np.isfinite(a), a, -np.inf).max(axis=1)
    return np.where(np.isfinite(m), m, np.nan)


def offset_features(o, y) -> dict[str, np.ndarray]:
    """``OFFSET_FEATURES`` of offset ratios o = u_mean / u_amp against y = u / u_max (n, L)."""
    o = np.where(np.isfinite(y), o, np.nan)
    return {
        "feat_o_top": _top(o, y),
        "feat_o_maxabs": _nanmax(np.abs(o)),
        "feat_o_slope": _slope(y, o),
    }


def harmonic_features(h2, h3, y) -> dict[str, np.ndarray]:
    """``HARMONIC_FEATURES`` of complex ratios h2 = U2/U1 e^{-2i arg U1}, h3 (n, L) against y."""
    out = {}
    for k, h in (("h2", h2), ("h3", h3)):
        h = np.where(np.isfinite(y), h, np.nan)
        a = np.abs(h)
        top = _top(h, y)
        ph = np.angle(top)
        out[f"feat_{k}_top"] = np.abs(top)
        out[f"feat_{k}_max"] = _nanmax(a)
        out[f"feat_{k}_slope"] = _slope(y, a)
        out[f"feat_{k}_cos"] = np.where(np.isfinite(top), np.cos(ph), np.nan)
        out[f"feat_{k}_sin"] = np.where(np.isfinite(top), np.sin(ph), np.nan)
    return {c: out[c] for c in HARMONIC_FEATURES}


def force_state_features(cycles) -> dict[str, np.ndarray]:
    """``FORCE_STATE_FEATURES`` of the resonant cycles (n, len(FS_LEVELS), 3, P):
    u [m], v [m/s], r [N] at the lowest and the largest level of each curve."""
    out = {}
    for i, at in enumerate(FS_LEVELS):
        vals = _cycle_features(*(cycles[:, i, j] for j in range(3)))
        out.update({f"feat_fs_{at}_{k}": v for k, v in vals.items()})
    return out


def _cycle_features(u, v, r) -> dict[str, np.ndarray]:
    """Features of cycles (n, P) of u [m], v [m/s], r [N] (names without the level).

    s_<x>: the normalised stiffness section's departure from its chord
    through x = -0.75 and 0.75, s(x) - (s(0.75) + s(-0.75)) / 2 - x / 0.75 * (s(0.75)
    - s(-0.75)) / 2 (0 for a linear spring; < 0 inside a dead zone, > 0 under a
    plateau); d_<y>: the odd part (d(y) - d(-y)) / 2 of the normalised
    damping section (c V y / R for a linear damper; a step for friction).
    """
    xs = tuple(sorted(set(CHORD_X) | {-force_state.SECANT_END, force_state.SECANT_END}))
    ys = tuple(sorted({-y for y in DAMPING_Y} | set(DAMPING_Y)))
    s, d, _ = force_state.sections(u, v, r, x=xs, y=ys)
    e = force_state.SECANT_END
    lo, hi = s[:, xs.index(-e)], s[:, xs.index(e)]
    out = {}
    for x in CHORD_X:
        out[_chord_name(x)] = s[:, xs.index(x)] - 0.5 * (hi + lo) - x / e * 0.5 * (hi - lo)
    for y in DAMPING_Y:
        out[_damping_name(y)] = 0.5 * (d[:, ys.index(y)] - d[:, ys.index(-y)])
    return out


# --------------------------------------------------------------------------
# measurement noise
# --------------------------------------------------------------------------


def noisy_offset(o, z, noise: float, cfg: Mapping):
    """o + noise * offset_noise_ratio * z (z: standard normal, the shape of o)."""
    return o + noise * float(cfg["offset_noise_ratio"]) * z


def noisy_harmonic(h, z_re, z_im, noise: float, cfg: Mapping):
    """h + noise * harmonic_noise_ratio * (z_re + i z_im) / sqrt(2) (complex noise floor)."""
    return h + noise * float(cfg["harmonic_noise_ratio"]) * (z_re + 1j * z_im) / np.sqrt(2.0)


def noisy_cycles(cycles, z, noise: float, cfg: Mapping):
    """Cycles (n, K, 3, P) of u, v, r with additive noise of std noise *
    force_state_noise_ratio * each cycle's max |u|, |v|, |r|; z: (n, K * 3, P)."""
    s = noise * float(cfg["force_state_noise_ratio"])
    amp = np.max(np.abs(cycles), axis=3, keepdims=True)  # NaN for a missing cycle
    return cycles + s * amp * z.reshape(cycles.shape)
