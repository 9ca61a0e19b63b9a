"""The blind force design (study.windows) and its leakage check (learn.leakage)."""

import math

import numpy as np
import pandas as pd
import pytest
from scipy.stats import ks_2samp

from obsstudy.learn import leakage
from obsstudy.physics import hb, models
from obsstudy.study import windows


def _p_ref(m):
    return float(hb.phase_resonance(m, np.array([m.u_ref]), with_bias=True)["p_amp"][0])


@pytest.mark.parametrize("mid", ["linear", "bilinear"])
def test_linear_and_homogeneous_plots_have_zero_strength(mid):
    """A linear system and the positively homogeneous bilinear spring: s = 0 at every force,
    so every window departs by 0 and the window ends at p_ref whatever is asked for."""
    m = models.get_model(mid)
    st = windows.strength(m)
    assert st.p.size > 100 and st.s.max() < windows.STRENGTH_LINEAR
    w = windows.window(st, 0.3, 1.2, _p_ref(m))
    assert w.p_hi == pytest.approx(_p_ref(m), rel=1e-12) and w.span == pytest.approx(1.2)
    assert w.departure < windows.STRENGTH_LINEAR


def test_cubic_strength_matches_its_closed_form():
    """Cubic spring, viscous damping: q = d ln f/d ln A = (3/4 knl A^2)/keq, p = W c A, so
    s = q/(1+q) + q/(1+q) = 2q/(1+q) (-> 1 far above onset)."""
    m = models.get_model("cubic_hardening")
    P = models.defaults("cubic_hardening")
    st = windows.strength(m)
    A = np.geomspace(1e-3, 30, 40) * m.u_ref
    keq = P["k"] + 0.75 * P["knl"] * A**2
    q = 0.75 * P["knl"] * A**2 / keq
    p = np.sqrt(keq / P["m"]) * P["c"] * A
    s_exact = 2 * q / (1 + q)
    s_num = np.interp(np.log(p), np.log(st.p), st.s)
    assert np.all(np.abs(s_num - s_exact) <= 2e-3 + 2e-3 * s_exact), np.abs(s_num - s_exact).max()
    assert st.s[-1] == pytest.approx(1.0, abs=0.01)


def test_rising_window_is_the_first_with_the_departure():
    """Cubic spring: p = W c A, so ln(A/p) moves with ln W and the departure across a window
    is D = ln(keq(A_hi) / keq(A_lo)), keq = k + 3/4 knl A^2; the window is the lowest one
    (nearest the linear regime) that departs by d_target."""
    m = models.get_model("cubic_hardening")
    P = models.defaults("cubic_hardening")
    st = windows.strength(m)

    def keq(p):
        (a,) = hb.amplitudes_at_force(m, p, with_bias=True)
        return P["k"] + 0.75 * P["knl"] * a**2

    for d_t, span in ((0.02, 1.0), (0.08, 1.3), (0.4, 1.5)):
        w = windows.window(st, d_t, span, _p_ref(m))
        assert math.log(keq(w.p_hi) / keq(w.p_lo)) == pytest.approx(d_t, rel=1e-7)
        assert w.departure == pytest.approx(d_t, rel=1e-2)
        assert w.span == pytest.approx(span, rel=1e-12)
        # a window 5 % lower departs less: this is the first one
        lower = math.log(keq(0.95 * w.p_hi) / keq(0.95 * w.p_lo))
        assert lower < d_t


def test_falling_window_starts_above_the_stick_limit():
    """Coulomb friction is strongest at its stick limit p_s = 4 Fc/pi: f_res is constant and
    A/p = (p - p_s) / (W c p), so D = |ln((p_hi - p_s) p_lo / ((p_lo - p_s) p_hi))|; the
    window is the highest one (nearest the linear regime) that departs by d_target."""
    m = models.get_model("coulomb_friction")
    fc = models.defaults("coulomb_friction")["Fc"]
    st = windows.strength(m)
    p_s = 4 * fc / math.pi
    assert st.s[0] > 10 and st.p[0] == pytest.approx(p_s, rel=1e-3)

    def dep(lo, hi):
        return abs(math.log((hi - p_s) * lo / ((lo - p_s) * hi)))

    for d_t in (0.05, 0.3):
        w = windows.window(st, d_t, 1.2, _p_ref(m))
        assert w.p_lo > p_s and w.span == pytest.approx(1.2)
        assert dep(w.p_lo, w.p_hi) == pytest.approx(d_t, rel=1e-6)
        assert dep(1.05 * w.p_lo, 1.05 * w.p_hi) < d_t  # higher windows depart less


def test_softening_window_is_clipped_below_the_fold():
    m = models.get_model("cubic_softening")
    st = windows.strength(m)
    assert st.folds and math.isfinite(st.p_fold)
    A = np.geomspace(1e-3, 1.2, 4000) * m.u_ref
    p_max = np.nanmax(hb.phase_resonance(m, A, with_bias=True)["p_amp"])
    assert st.p_fold == pytest.approx(p_max, rel=1e-3)
    # the strength grows without bound towards the fold: every window ends below it
    for d_t in (0.02, 0.4, 5.0):
        w = windows.window(st, d_t, 1.5, _p_ref(m))
        assert w.p_hi <= (1 - windows.FOLD_MARGIN) * st.p_fold * (1 + 1e-12)


def test_draws_are_log_uniform_and_reproducible():
    rng_s, rng_span = (0.02, 0.08), (1.0, 1.5)

    def sample(design):
        return np.array([windows.draw(windows.rng(1, design, i), rng_s, rng_span) for i in range(1500)])

    a = sample("onset")
    np.testing.assert_array_equal(a, sample("onset"))
    assert not np.array_equal(a, sample("strong"))  # designs draw independently
    assert a[:, 0].min() >= 0.02 and a[:, 0].max() <= 0.08
    assert a[:, 1].min() >= 1.0 and a[:, 1].max() <= 1.5
    # log-uniform departure: the median is the geometric mean of the range
    assert np.median(a[:, 0]) == pytest.approx(math.sqrt(0.02 * 0.08), rel=0.08)
    ref = np.random.default_rng(0).uniform(np.log(0.02), np.log(0.08), 1500)
    assert ks_2samp(np.log(a[:, 0]), ref).pvalue > 1e-3


def test_every_model_gets_the_same_draws():
    """Paired design: grid point i of every model takes draw i mod forces.draws, whatever
    the model (the test set's draws: tests/test_test_set.py)."""
    import yaml

    from obsstudy.study import config as study_config
    from obsstudy.study import grid

    root = __import__("pathlib").Path(__file__).resolve().parents[1]
    c = study_config.with_defaults(yaml.safe_load((root / "config.yaml").read_text()))
    n = c["forces"]["draws"]
    seen = {}
    for mid in ("linear", "clearance", "offcenter_clearance", "cubic_hardening+coulomb_friction"):
        t = grid.table(c, mid)
        n_grid = sum(p["split"] == "train" for p in t["points"])
        for name, d in t["designs"].items():
            rows = zip(d["draw"][:n_grid], d["departure_target"][:n_grid], d["span_target"][:n_grid])
            for i, (k, d_t, span) in enumerate(rows):
                assert k == i % n
                assert seen.setdefault((name, k), (d_t, span)) == (d_t, span)
    assert len(seen) == n * len(c["forces"]["designs"])


def _rows(n_labels=6, n_points=6, leak=False, seed=3):
    """Synthetic linearity rows (hb, 2 designs, 3 levels) with blind-design window variables
    (independent draws per label: the check must also pass those);
    ``leak``: the drawn departure grows with the label index (a design tuned per label)."""
    rng = np.random.default_rng(seed)
    out = []
    for li in range(n_labels):
        for pi in range(n_points):
            for d, (lo, hi) in (("onset", (0.02, 0.08)), ("strong", (0.08, 0.4))):
                s = math.exp(rng.uniform(math.log(lo), math.log(hi)))
                if leak:
                    s = lo * (hi / lo) ** ((li + 0.5) / n_labels)
                span = rng.uniform(1.0, 1.5)
                for lv in range(3):
                    out.append(
                        dict(
                            model=f"m{li}",
                            method="hb",
                            param_id=f"p{li}_{pi}",
                            design=d,
                            level=lv,
                            window_departure_target=s,
                            window_span_target=span,
                            window_departure=s,
                            window_span=span,
                        )
                    )
    return pd.DataFrame(out)


def test_leakage_check_passes_a_blind_design_and_fails_a_tuned_one():
    blind = leakage.leakage_table(_rows())
    assert set(blind["test"]) == {"variable", "classifier"} and blind["gated"].sum() == 3
    assert leakage.passed(blind) is True
    assert (blind["n_experiments"] == 6 * 6 * 2).all()
    tuned = leakage.leakage_table(_rows(leak=True))
    assert leakage.passed(tuned) is False
    bad = tuned.set_index(["test", "variable"])
    assert not bad.loc[("variable", "window_departure_target"), "passed"]
    assert not bad.loc[("classifier", "drawn"), "passed"]
    # accuracy far above chance and above the permutation null
    assert bad.loc[("classifier", "drawn"), "statistic"] > 2 * bad.loc[("classifier", "drawn"), "chance"]


def test_twins_get_the_same_window():
    """offcenter_clearance(g, b) is the clearance of half-width (g+b)/2, shifted: the rule
    places their windows at the same forces to round-off (refined on HB itself)."""
    a = windows.strength(models.get_model("clearance", {"b": 0.3}))
    b = windows.strength(models.get_model("offcenter_clearance", {"g": 0.2, "b": 0.4}))
    for d_t in (0.03, 0.3):
        wa, wb = windows.window(a, d_t, 1.2, 1.0), windows.window(b, d_t, 1.2, 1.0)
        assert wb.p_lo == pytest.approx(wa.p_lo, rel=1e-10) and wb.p_hi == pytest.approx(wa.p_hi, rel=1e-10)


def test_leakage_check_is_empty_without_window_variables():
    rows = _rows().drop(columns=list(leakage.DRAWN + leakage.PLACED))
    t = leakage.leakage_table(rows)
    assert t.empty and leakage.passed(t) is None


class _GapReader:
    """A stand-in for a trained ``classify.ClassifierBundle``: names every usable
    feature row by its own label, or, if ``reads_gaps``, by ``source`` wherever
    the curve lost levels (n_valid < n_levels): a classifier that reads the gaps."""

    methods = {"time": None}

    def __init__(self, source: str, reads_gaps: bool):
        self.source, self.reads_gaps = source, reads_gaps

    def predict(self, fe: pd.DataFrame) -> pd.DataFrame:
        from obsstudy.learn import features as fx

        fe = fx.usable(fe)
        out = fe[list(fx.CURVE_KEYS)].reset_index(drop=True)
        out["true"] = out["model"].astype(str)
        gaps = (fe["n_valid"] < fe["n_levels"]).to_numpy()
        out["pred"] = np.where(gaps & self.reads_gaps, self.source, out["true"])
        return out


def _rows_with_gaps():
    """Synthetic swept-sine rows of four labels; cubic_hardening loses its top three
    levels (band_edge) on every sweep of its first parameter set."""
    from synthetic import synthetic_linearity

    lin = synthetic_linearity(
        ["linear", "arctan_pos", "quadratic_damping", "cubic_hardening"], n_params=3, methods=("time",)
    )
    lin["split"] = np.where(lin["grid_point"] >= 1, "test", "train")
    gap = (lin["model"] == "cubic_hardening") & (lin["grid_point"] == 0) & (lin["level"] >= 7)
    lin.loc[gap, "status"] = "band_edge"
    lin.loc[gap, ["u_amp", "f_res"]] = np.nan
    return lin


def test_missing_level_check_fails_a_classifier_that_reads_the_gaps():
    lin = _rows_with_gaps()
    cheat = leakage.missing_levels_table(lin, _GapReader("cubic_hardening", True)).iloc[0]
    assert cheat["sources"] == "cubic_hardening" and cheat["n_patterns"] == 2  # its two designs
    # the complete test curves of the three other labels (2 parameter sets x 2 designs x 2 sweeps)
    assert cheat["n_curves"] == 24
    assert cheat["share_before"] == 0 and cheat["share_after"] == 1
    assert (cheat["n_into"], cheat["n_out"]) == (24, 0)
    assert cheat["p_value"] == pytest.approx(0.5**24) and not cheat["passed"]
    honest = leakage.missing_levels_table(lin, _GapReader("cubic_hardening", False)).iloc[0]
    assert (honest["n_into"], honest["n_out"], honest["p_value"]) == (0, 0, 1.0) and honest["passed"]
    assert honest["accuracy_before"] == honest["accuracy_after"] == 1.0


def test_missing_level_check_without_gaps_has_nothing_to_read():
    lin = _rows_with_gaps()
    lin["status"] = "ok"
    t = leakage.missing_levels_table(lin, _GapReader("cubic_hardening", True))
    assert list(t.columns) == list(leakage.MISSING_COLUMNS)
    r = t.iloc[0]
    assert r["sources"] == "" and r["n_patterns"] == 0 and r["n_curves"] == 0 and r["passed"]
