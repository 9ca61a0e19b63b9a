"""Force-state sections (learn.force_state) of simulated resonant cycles.

One swept sine per model (``simulate_batch``, method 'time', the force that
holds the HB phase resonance at the amplitude named below), its 32-point
snapshot ``fs_u``, ``fs_v``, ``fs_r`` of the resonant cycle, cut into the
normalised stiffness section s(x) and damping section d(y). Each
nonlinearity is strong, and each shows the shape of a textbook
restoring-force surface:

* linear: s(x) = x, d(y) = c V y / R (to 1e-3 [7e-5, 2e-5]);
* clearance (A = 2.55 b): a dead zone, s = 0 for |x| < b / A, then the
  straight line k2 (u - b) / R (the law to 2e-3 [1e-5]; points within one
  sample spacing of a kink are not compared);
* saturation (k2 = 0, A = 1.9 b, down sweep): the slope k1 A / R inside
  (1 % [7e-5]), a plateau beyond b / A (slope < 1e-2 [7e-5]);
* cubic hardening (resonance 20 % above the linear one): the departure of
  s from its chord is that of the law k u + knl u^3 normalised the same
  way, within 6 % [4 %: linear interpolation between the 16 points of a
  branch], below the chord inside |x| < 0.75 and above it beyond;
* Coulomb friction (Fc = 3 % of k A): d(y) is a step, Fc / R sgn(y) plus
  the viscous part c V y / R (1 % [2e-4]), s stays linear.

Measured values in brackets. The simulations take about 15 s.

And the mass statement of the module docstring: an error dm in the mass
(r' = p - (m + dm) a = r - dm a) leaves the damping section and the
stiffness section's departure from its chord unchanged up to the factor
R / (R + dm w^2 A). With a = -w^2 u (harmonic motion) that holds to
rounding (and r_d is unchanged, so d scales by the same factor). With the
cycle's own acceleration a = (p - r) / m, not harmonic (it carries the
restoring force's harmonics), r' = (1 + dm / m) r - (dm / m) p: R scales by
1 + dm / m and the departure is unchanged [4e-7], p being in phase with v at
resonance; the factor is then a bound.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
import pytest

from obsstudy.learn import force_state as FS
from obsstudy.physics import hb
from obsstudy.physics.models import defaults, get_model
from obsstudy.physics.simulate import simulate_batch

#: the phases of the snapshot points in cycles (docs/data.md: phi = 2 pi (n + j / 32))
PHASES = np.arange(32) / 32


@dataclass(frozen=True)
class Cycle:
    """The resonant cycle of one swept sine: rows (1, 32) u [m], v [m/s], r [N]."""

    params: dict
    m: float
    p_amp: float
    f_res: float
    u: np.ndarray
    v: np.ndarray
    r: np.ndarray

    @property
    def uc(self) -> float:
        return 0.5 * (self.u.max() + self.u.min())

    @property
    def A(self) -> float:
        return 0.5 * (self.u.max() - self.u.min())

    @property
    def V(self) -> float:
        return float(np.abs(self.v).max())

    def sections(self, x=FS.SECTION_X, y=FS.SECTION_Y, r=None):
        s, d, R = FS.sections(self.u, self.v, self.r if r is None else r, x=x, y=y)
        return s[0], d[0], float(R[0])

    def law_section(self, force, x):
        """The closed form ``force(u)`` cut and normalised as ``sections`` does: at
        u = u_c + x A, divided by its own secant force."""
        R = (force(self.uc + FS.SECANT_END * self.A) - force(self.uc - FS.SECANT_END * self.A)) / (
            2 * FS.SECANT_END
        )
        return force(self.uc + np.asarray(x) * self.A) / R, R


def resonant_cycle(model_id: str, params: dict, amplitude: float, sweep: str = "up") -> Cycle:
    """The snapshot of one swept sine at the force of the phase resonance at ``amplitude``."""
    model = get_model(model_id, params)
    p = float(hb.phase_resonance(model, np.array([amplitude]))["p_amp"][0])
    row = simulate_batch(model_id, [params], [p], "time", sweeps=(sweep,)).iloc[0]
    assert row["status"] == "ok", row["status"]
    u, v, r = (np.asarray(row[f"fs_{c}"], float)[None, :] for c in "uvr")
    assert u.shape == (1, 32) and np.isfinite(np.r_[u, v, r]).all()
    assert abs(row["u_amp"] - amplitude) < 0.1 * amplitude  # the sweep reached the resonance
    return Cycle(dict(defaults(model_id), **params), model.m, p, float(row["f_res"]), u, v, r)


def departure(s, x=FS.SECTION_X):
    """s(x) minus its chord, the line through s(-0.75) and s(0.75) (slope 1: the normalisation)."""
    x = np.asarray(x, float)
    ends = [int(np.flatnonzero(np.isclose(x, e))[0]) for e in (-FS.SECANT_END, FS.SECANT_END)]
    return s - x - 0.5 * (s[ends[0]] + s[ends[1]])


def _away_from(x, kinks, gap):
    """The points of ``x`` farther than ``gap`` from every kink."""
    x = np.asarray(x, float)
    return np.all(np.abs(x[:, None] - np.asarray(kinks)[None, :]) > gap, axis=1)


#: section points over the stroke
FINE = np.round(np.linspace(-0.95, 0.95, 39), 10)
#: largest spacing of the snapshot's points along x near the kinks (16 per branch)
SPACING = 0.2


# --------------------------------------------------------------------------
# the simulated cycles (one swept sine each, module scope)
# --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def linear():
    return resonant_cycle("linear", {}, 0.01)


@pytest.fixture(scope="module")
def clearance():
    P = defaults("clearance")
    return resonant_cycle("clearance", {"k2": P["k2"], "b": P["b"]}, 2.5 * P["b"])


@pytest.fixture(scope="module")
def saturation():
    # softening: the down sweep follows the resonant branch (the up sweep jumps early)
    P = defaults("saturation")
    return resonant_cycle("saturation", {"k1": P["k1"], "k2": 0.0, "b": P["b"]}, 2.0 * P["b"], sweep="down")


@pytest.fixture(scope="module")
def cubic():
    # k + 0.75 knl A^2 = 1.44 k: the HB resonance 20 % above the linear one
    P = defaults("cubic_hardening")
    amplitude = math.sqrt(0.44 * P["k"] / (0.75 * P["knl"]))
    return resonant_cycle("cubic_hardening", {"k": P["k"], "knl": P["knl"]}, amplitude)


@pytest.fixture(scope="module")
def coulomb():
    P = defaults("coulomb_friction")
    return resonant_cycle("coulomb_friction", {"k": P["k"], "Fc": P["Fc"]}, P["Fc"] / (0.03 * P["k"]))


# --------------------------------------------------------------------------
# shapes of the sections
# --------------------------------------------------------------------------


def test_linear_sections(linear):
    """Linear spring and damper: s(x) = x (R = k A), d(y) = c V y / R."""
    P = linear.params
    s, d, R = linear.sections(x=FINE, y=FINE)
    assert R == pytest.approx(P["k"] * linear.A, rel=1e-3)
    np.testing.assert_allclose(s, FINE, rtol=0, atol=1e-3)
    np.testing.assert_allclose(d, P["c"] * linear.V * FINE / R, rtol=0, atol=1e-3)
    assert np.abs(d).max() > 0.005  # the damping section is not trivially zero


def test_clearance_dead_zone(clearance):
    """Dead zone: s = 0 for |x| < b / A, outside the straight line k2 (x A - b) / R."""
    P = clearance.params
    bA = P["b"] / clearance.A
    assert 2.0 < 1 / bA < 3.0  # amplitude 2-3 times the gap
    s, _, R = clearance.sections(x=FINE)
    law, R_law = clearance.law_section(
        lambda u: P["k2"] * np.sign(u) * np.maximum(np.abs(u) - P["b"], 0.0), FINE
    )
    assert R == pytest.approx(R_law, rel=1e-3)
    far = _away_from(FINE, [-bA, bA], SPACING)
    np.testing.assert_allclose(s[far], law[far], rtol=0, atol=2e-3)
    inside = far & (np.abs(FINE) < bA)
    outside = far & (np.abs(FINE) > bA)
    assert inside.sum() >= 7 and outside.sum() >= 10
    assert np.abs(s[inside]).max() < 2e-3  # flat: no force in the gap
    # outside: the stiffness k2, slope k2 A / R in x, on both sides
    for side in (FINE > 0, FINE < 0):
        sel = outside & side
        slope = np.polyfit(FINE[sel], s[sel], 1)[0]
        assert slope == pytest.approx(P["k2"] * clearance.A / R, rel=1e-2)
    assert P["k2"] * clearance.A / R > 1.5  # steeper than the chord: the stops


def test_saturation_plateau(saturation):
    """Plateau: slope k1 A / R inside |x| < b / A, k2 A / R = 0 beyond."""
    P = saturation.params
    bA = P["b"] / saturation.A
    assert bA < 0.6  # well beyond the threshold
    x = np.array([-0.25, 0.0, 0.25, 0.75, 0.8, 0.85, 0.9, 0.95])
    s, _, R = saturation.sections(x=x)
    slope0 = (s[2] - s[0]) / 0.5
    slope_end = (s[-1] - s[3]) / 0.2
    assert slope0 == pytest.approx(P["k1"] * saturation.A / R, rel=1e-2)
    assert slope0 == pytest.approx(FS.SECANT_END / bA, rel=1e-2)  # R = k1 b / 0.75
    assert abs(slope_end) < 1e-2 and slope0 > 1.2
    assert s[3:] == pytest.approx(FS.SECANT_END, abs=2e-3)
    law, _ = saturation.law_section(lambda u: P["k1"] * np.clip(u, -P["b"], P["b"]), FINE)
    far = _away_from(FINE, [-bA, bA], SPACING)
    np.testing.assert_allclose(saturation.sections(x=FINE)[0][far], law[far], rtol=0, atol=2e-3)


def test_cubic_departure_from_chord(cubic):
    """Cubic hardening: s(x) - x (the chord through s(+-0.75) = +-0.75) is the
    law's knl A^3 (x^3 - 0.5625 x) / R: below the chord inside, above beyond."""
    P = cubic.params
    f_lin = math.sqrt(P["k"] / cubic.m) / (2 * math.pi)
    assert 1.1 < cubic.f_res / f_lin < 1.3
    x = np.array([-0.95, -0.9, -0.5, -0.25, 0.25, 0.5, 0.9, 0.95])
    s, _, R = cubic.sections(x=x)
    law, R_law = cubic.law_section(lambda u: P["k"] * u + P["knl"] * u**3, x)
    assert R == pytest.approx(R_law, rel=1e-2)
    dep, dep_law = s - x, law - x
    np.testing.assert_allclose(dep, dep_law, rtol=0.06)
    inner = np.abs(x) < FS.SECANT_END
    assert np.all(np.sign(dep[inner]) == -np.sign(x[inner]))
    assert np.all(np.sign(dep[~inner]) == np.sign(x[~inner]))
    assert np.abs(dep).max() > 0.05  # a strong departure
    # the closed form of the normalised departure (about u_c = 0: the cycle's |u_c| / A ~ 1e-5)
    A3 = P["knl"] * cubic.A**3
    np.testing.assert_allclose(dep_law, A3 * (x**3 - FS.SECANT_END**2 * x) / R_law, rtol=1e-3)


def test_coulomb_friction_step(coulomb):
    """Coulomb friction: d(y) = Fc / R sgn(y) + c V y / R, a step at y = 0."""
    P = coulomb.params
    s, d, R = coulomb.sections(y=(-0.75, -0.25, 0.25, 0.75))
    assert R == pytest.approx(P["k"] * coulomb.A, rel=1e-3)
    assert 0.01 < P["Fc"] / R < 0.1
    expected = (
        P["Fc"] / R * np.sign([-0.75, -0.25, 0.25, 0.75])
        + P["c"] * coulomb.V * np.array([-0.75, -0.25, 0.25, 0.75]) / R
    )
    np.testing.assert_allclose(d, expected, rtol=0.01)
    np.testing.assert_allclose(s, FS.SECTION_X, rtol=0, atol=1e-3)  # friction leaves s linear
    # the step: the friction part is flat on either side and changes sign across y = 0
    friction = d - P["c"] * coulomb.V * np.array([-0.75, -0.25, 0.25, 0.75]) / R
    assert friction[2] == pytest.approx(friction[3], rel=0.03)
    assert friction[0] == pytest.approx(friction[1], rel=0.03)
    assert friction[0] < 0 < friction[3]
    assert d[1] < 0 < d[2]
    assert d[2] - d[1] > 0.8 * 2 * P["Fc"] / R  # a jump of 2 Fc / R over 0.5 in y


# --------------------------------------------------------------------------
# the mass statement (module docstring)
# --------------------------------------------------------------------------


@pytest.mark.parametrize("rel_dm", [-0.05, 0.02, 0.05])
def test_mass_error_leaves_the_departures(cubic, rel_dm):
    """r' = r - dm a (a tester's mass m + dm): the damping section changes by
    < 1e-3, the departure of the stiffness section from its chord by the
    factor R / (R + dm w^2 A) (harmonic a) or less (the cycle's own a)."""
    s, d, R = cubic.sections()
    dm = rel_dm * cubic.m
    w = 2 * math.pi * cubic.f_res
    factor = R / (R + dm * w**2 * cubic.A)
    # harmonic motion, a = -w^2 u: a straight line in u added to r
    s1, d1, R1 = cubic.sections(r=cubic.r + dm * w**2 * cubic.u)
    assert R1 == pytest.approx(R + dm * w**2 * cubic.A, rel=1e-9)
    # r_d is unchanged (r_s absorbs the line): d, divided by R, scales as the departure
    np.testing.assert_allclose(d1, factor * d, rtol=0, atol=1e-9)
    assert np.abs(d1 - d).max() < 1e-3
    np.testing.assert_allclose(departure(s1), factor * departure(s), rtol=0, atol=1e-9)
    # the cycle's own acceleration, a = (p - r) / m (p = p_amp sin phi at the snapshot phases)
    a = (cubic.p_amp * np.sin(2 * math.pi * PHASES) - cubic.r) / cubic.m
    s2, d2, R2 = cubic.sections(r=cubic.r - dm * a)
    assert R2 == pytest.approx(R * (1 + rel_dm), rel=1e-4)  # r' = (1 + dm / m) r - (dm / m) p
    assert np.abs(d2 - d).max() < 1e-3
    dep, dep2 = departure(s), departure(s2)
    lo, hi = sorted((1.0, factor))
    assert np.all(np.abs(dep2) <= hi * np.abs(dep) + 1e-5)
    assert np.all(np.abs(dep2) >= lo * np.abs(dep) - 1e-5)
    # in fact unchanged: p, in phase with v at resonance, has no stiffness section [4e-7]
    np.testing.assert_allclose(dep2, dep, rtol=0, atol=1e-5)


# --------------------------------------------------------------------------
# the linearity figure's force-state and distortion panels
# --------------------------------------------------------------------------


def test_linearity_figure_force_state_panels(tmp_path):
    """plots.linearity_figure draws the force-state map and the harmonic
    distortion beside the linearity plots where the time rows have them, and
    the linearity plots alone where they do not (HB only, older tables)."""
    from PIL import Image

    from obsstudy import plots
    from obsstudy.learn import features as fx

    model = get_model("linear")
    p = hb.phase_resonance(model, np.array([0.002, 0.005, 0.01]))["p_amp"]
    df = pd.concat(
        [simulate_batch("linear", [{}], p, m).assign(design="d", grid_point=0) for m in ("hb", "time")],
        ignore_index=True,
    )
    curve, label = plots.representative_time_curve(fx.curve_points(df), ["d"])
    assert list(curve["level"]) == [0, 1, 2] and set(curve["sweep"]) == {"up"}
    assert "grid point 0" in label
    new = plots.linearity_figure(df, "linear", tmp_path / "new.png")
    old = plots.linearity_figure(
        df.drop(columns=["fs_u", "fs_v", "fs_r", "h2", "h3"]), "linear", tmp_path / "o.png"
    )
    hb_only = plots.linearity_figure(df[df["method"] == "hb"], "linear", tmp_path / "hb.png")
    widths = [Image.open(f).size[0] for f in (new, old, hb_only)]
    assert widths[0] > 1.5 * widths[1] and widths[1] == widths[2]
    assert plots.representative_time_curve(fx.curve_points(df[df["method"] == "hb"]), ["d"]) is None
