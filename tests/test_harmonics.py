"""Harmonic distortion and force-state snapshot of the resonant cycle (engine.py).

The swept-sine engine projects the response of the excitation cycle that
holds the resonance peak onto its harmonics (h2, h3 and their phases) and
samples (u, v, r) at 32 phases of that cycle. References are independent of
the engine: scipy's DOP853 integration of the same forced system at the
engine's f_res, run to steady state from the engine's state at the start of
the cycle, and the FFT of one period of its dense output; the force laws
are the model's own (``elements.py``).

Tolerances (measured values in brackets, the test fails well above them):

* linear model: h2, h3 < 1e-4 [2.5e-5, 1.0e-5] at a slow sweep; the floor is
  the sweep's own non-stationarity, about 0.65 and 0.26 times the phase
  drift per cycle r / (2 pi zeta f^2), not the quadrature (1e-12 at a fixed
  frequency);
* cubic hardening (zeta = 0.05, amplitude 8 mm): h3 within 1 % of the
  steady state at f_res [0.35 %], its phase within 0.01 rad [3e-4], h2 < 1e-4
  [1.7e-5]; the snapshot's u, v and r (against p - m a of the reference)
  within 1e-3 of their amplitudes [6e-4];
* bilinear (asymmetric): h2 = 0.028, within 3 % of the steady state [1.2 %];
* Coulomb friction: h3 within 2 % of the friction square wave's 3rd
  harmonic through the dynamic stiffness at 3 omega [0.4 %], phase pi/2
  within 0.05 rad [0.01];
* the snapshot's r follows the element laws at the sampled state to
  rounding (cubic, Coulomb away from v = 0, clearance inside and outside
  the gap, the Jenkins element within its slip limit).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from scipy.integrate import solve_ivp

from obsstudy import io
from obsstudy.physics import elements as el
from obsstudy.physics import engine as E
from obsstudy.physics import hb
from obsstudy.physics.models import get_model
from obsstudy.physics.simulate import simulate_batch
from obsstudy.physics.sweep import SweepSettings

N_SNAP = E.SNAPSHOT_POINTS


def sweep(model, p_amp, f0, f1, T, ppc, t_settle=10.0):
    """run_sweeps at ppc steps per period of the highest frequency."""
    return E.run_sweeps(
        model.kinds, model.pars, model.m, p_amp, f0, f1, T, 1.0 / (ppc * max(f0, f1)), t_settle, threads=1
    )


def steady_state(model, p_amp, f, u0, v0, n_periods=150, n_fft=256):
    """Steady state of m u'' + f_s(u) + f_d(u') = p_amp sin(2 pi f t) from (u0, v0)
    at phase 0: DOP853 (rtol 1e-10) over n_periods, then the last period on
    n_fft points. Returns (U_1..U_3 complex [m] with u ~ Re sum U_k e^{i k phi},
    phases phi_j / 2 pi, u, v, r = p - m a on those points)."""
    w = 2 * math.pi * f

    def accel(t, u, v):
        force = el.static_force_sum(model.kinds, model.pars, u)
        force += el.rate_force_sum(model.kinds, model.pars, v)
        return (p_amp * math.sin(w * t) - force) / model.m

    sol = solve_ivp(
        lambda t, y: [y[1], accel(t, y[0], y[1])],
        (0.0, n_periods / f),
        [u0, v0],
        method="DOP853",
        rtol=1e-10,
        atol=[1e-13, 1e-13 * w],
        dense_output=True,
    )
    assert sol.success
    t = (n_periods - 1 + np.arange(n_fft) / n_fft) / f
    u, v = sol.sol(t)
    a = np.array([accel(tt, uu, vv) for tt, uu, vv in zip(t, u, v)])
    U = 2.0 * np.fft.fft(u)[1:4] / n_fft
    return U, np.arange(n_fft) / n_fft, u, v, p_amp * np.sin(w * t) - model.m * a


def distortion(U):
    """(h2, h3), (phase2, phase3) of complex amplitudes U_1..U_3, as the engine defines them."""
    return (
        np.abs(U[1:]) / abs(U[0]),
        np.angle(U[1:] * np.conj(U[0]) ** np.array([2, 3])),
    )


def wrap(x):
    return (x + math.pi) % (2 * math.pi) - math.pi


# --------------------------------------------------------------------------
# harmonic distortion
# --------------------------------------------------------------------------


def test_linear_distortion_floor():
    """A linear oscillator has no harmonics: what is left is the slow sweep's
    own drift, far below 1e-4; both sweep directions, two force levels (h
    does not depend on the force)."""
    M = get_model("linear")
    f0 = np.array([9.8, 10.4, 9.8])
    f1 = np.array([10.4, 9.8, 10.4])
    r = E.run_sweeps(M.kinds, M.pars, M.m, [0.1, 0.1, 0.3], f0, f1, 6000.0, 1 / (40 * 10.4), 20.0, threads=1)
    assert np.all(r.status == 0)
    assert np.all(r.h2 < 1e-4) and np.all(r.h3 < 1e-4), (r.h2, r.h3)
    # U_1 is the response amplitude (the envelope is flat at resonance)
    np.testing.assert_allclose(np.abs(r.harmonics[:, 0]), r.u_amp, rtol=1e-3)
    assert r.h2[2] == pytest.approx(r.h2[0], rel=1e-6)
    assert r.h3[2] == pytest.approx(r.h3[0], rel=1e-6)


def test_linear_fixed_frequency_quadrature_floor():
    """At a fixed frequency the steady cycle is periodic: the projection's own
    error is at rounding level, also at 20 steps per period."""
    M = get_model("linear")
    r = E.run_sweeps(M.kinds, M.pars, M.m, 0.1, 10.0, 10.0, 300.0, [1 / 200, 1 / 400], 150.0, threads=1)
    assert np.all(np.isfinite(r.h2)), "the largest steady peak fell in the last, unfinished cycle"
    assert np.all(r.h2 < 1e-9) and np.all(r.h3 < 1e-9), (r.h2, r.h3)


@pytest.fixture(scope="module")
def cubic():
    """Cubic hardening, zeta = 0.05 (single-valued response), amplitude 8 mm:
    a slow up sweep and the steady state at its f_res."""
    M = get_model("cubic_hardening", {"c": 9.5})
    p = 5.0
    r = sweep(M, p, 8.0, 13.0, 6000.0, 40)
    assert r.status[0] == 0
    ref = steady_state(M, p, r.f_res[0], r.fs_u[0, 0], r.fs_v[0, 0])
    return M, r, ref


def test_cubic_h3_against_steady_state(cubic):
    M, r, (U, _, u, _, _) = cubic
    (h2_ref, h3_ref), (_, ph3_ref) = distortion(U)
    assert 1e-3 < h3_ref < 1e-2 and h2_ref < 1e-9  # odd law: no even harmonics
    assert r.h3[0] == pytest.approx(h3_ref, rel=1e-2)
    assert abs(wrap(r.h3_phase[0] - ph3_ref)) < 1e-2
    assert r.h2[0] < 1e-4  # symmetric law
    assert abs(r.harmonics[0, 0]) == pytest.approx(abs(U[0]), rel=1e-3)


def test_asymmetric_law_has_second_harmonic():
    """Bilinear stiffness (k1 for u < 0, k2 for u > 0): a strong 2nd harmonic,
    as in the steady state; amplitude-independent (the law is homogeneous)."""
    M = get_model("bilinear")
    r = sweep(M, [1.0, 3.0], 9.0, 13.0, 3000.0, 40)
    assert np.all(r.status == 0)
    assert np.all(r.h2 > 0.02), r.h2
    U, *_ = steady_state(M, 1.0, r.f_res[0], r.fs_u[0, 0], r.fs_v[0, 0])
    (h2_ref, _), (ph2_ref, _) = distortion(U)
    assert r.h2[0] == pytest.approx(h2_ref, rel=3e-2)
    assert abs(wrap(r.h2_phase[0] - ph2_ref)) < 2e-2
    assert r.h2[1] == pytest.approx(r.h2[0], rel=1e-6)


def test_harmonic_distortion_definition():
    """h_k = |U_k| / |U_1|, phase = arg U_k - k arg U_1 in (-pi, pi]: invariant
    to a time shift of the cycle (U_k -> U_k e^{i k d})."""
    U = np.array([[0.01 * np.exp(0.3j), 2e-4 * np.exp(-1.0j), 5e-5 * np.exp(2.5j)]])
    h, ph = E.harmonic_distortion(U)
    np.testing.assert_allclose(h[0], [0.02, 0.005])
    np.testing.assert_allclose(ph[0], [wrap(-1.0 - 0.6), wrap(2.5 - 0.9)])
    shifted = U * np.exp(1j * 0.7 * np.arange(1, 4))
    np.testing.assert_allclose(E.harmonic_distortion(shifted)[1], ph, atol=1e-12)
    h, ph = E.harmonic_distortion(np.array([[0.0, 1.0, 1.0], [-1.0, -1.0, -1.0]]))
    assert np.isnan(h[0]).all() and np.isnan(ph[0]).all()
    assert ph[1, 0] == math.pi  # arg(-1) is pi, never -pi


# --------------------------------------------------------------------------
# force-state snapshot
# --------------------------------------------------------------------------


def test_cubic_snapshot_against_steady_state(cubic):
    M, r, (_, phase, u, v, r_ref) = cubic
    k, knl, c = 6e3, 7e6, 9.5
    idx = np.arange(N_SNAP) * (phase.size // N_SNAP)  # the reference at phases j / 32
    amp_u, amp_v, amp_r = np.abs(u).max(), np.abs(v).max(), np.abs(r_ref).max()
    assert np.abs(r.fs_u[0] - u[idx]).max() < 1e-3 * amp_u
    assert np.abs(r.fs_v[0] - v[idx]).max() < 1e-3 * amp_v
    assert np.abs(r.fs_r[0] - r_ref[idx]).max() < 1e-3 * amp_r
    # r - c v is the elastic law at the sampled state
    np.testing.assert_allclose(
        r.fs_r[0] - c * r.fs_v[0], k * r.fs_u[0] + knl * r.fs_u[0] ** 3, rtol=0, atol=1e-12 * amp_r
    )


def test_coulomb_snapshot_friction_force():
    """coulomb_friction: r - k u - c v = Fc sgn(v) away from v = 0. The 3rd
    harmonic is that of the friction square wave, 4 Fc / (3 pi), through the
    dynamic stiffness at 3 omega, k - 9 m omega^2, a quarter period ahead."""
    M = get_model("coulomb_friction")
    k, c, fc = 6e3, 0.8, 0.85
    r = sweep(M, 2.0, 9.5, 10.5, 2000.0, 40, t_settle=5.0)
    assert r.status[0] == 0 and np.isfinite(r.fs_r[0]).all()
    v = r.fs_v[0]
    away = np.abs(v) > 0.05 * np.abs(v).max()
    assert away.sum() >= 24
    fr = r.fs_r[0] - k * r.fs_u[0] - c * v
    np.testing.assert_allclose(fr[away], fc * np.sign(v[away]), rtol=0, atol=1e-9)
    assert set(np.sign(v[away])) == {-1.0, 1.0}
    w = 2 * math.pi * r.f_res[0]
    h3 = 4 * fc / (3 * math.pi) / abs(k - 9 * M.m * w**2) / abs(r.harmonics[0, 0])
    assert r.h3[0] == pytest.approx(h3, rel=2e-2)
    assert r.h3_phase[0] == pytest.approx(math.pi / 2, abs=5e-2)
    assert r.h2[0] < 1e-4  # symmetric law: odd harmonics only


def test_coulomb_with_state_element_snapshot():
    """COULOMB with a state element (the scalar automaton path): a record too,
    with r - k u - c v = z + Fc sgn(v), |z| <= Fs."""
    kinds = np.array([el.SPRING, el.JENKINS, el.COULOMB, el.VISCOUS])
    pars = np.array([[6e3, 0, 0, 0], [3e3, 2.0, 0, 0], [0.5, 0, 0, 0], [0.8, 0, 0, 0]], float)
    r = E.run_sweeps(kinds, pars, 1.5, [3.0, 8.0], 9.0, 14.0, 20.0, 1 / 560, 2.0)
    assert np.all(r.status == 0) and np.isfinite(r.fs_r).all() and np.isfinite(r.h3).all()
    rest = r.fs_r - 6e3 * r.fs_u - 0.8 * r.fs_v
    assert np.all(np.abs(rest) <= 2.0 + 0.5 + 1e-9)


def test_clearance_and_hb_rows_through_simulate_batch():
    """clearance via simulate_batch: r - c v is 0 inside the gap and k2 (|u| - b)
    sgn(u) outside; HB rows have no harmonics (NaN) and no snapshot (null)."""
    k2, b, c = 6e3, 0.2, 0.8
    M = get_model("clearance")
    p = float(hb.phase_resonance(M, np.array([0.4]))["p_amp"][0])
    df = simulate_batch("clearance", [{}], [p], "time", settings=SweepSettings(duration=300.0))
    assert list(df.columns) == list(io.COLUMNS)
    assert len(df) == 2
    for _, row in df.iterrows():
        assert row["status"] == "ok" and np.isfinite([row["h2"], row["h3"]]).all()
        u, v, r = (np.asarray(row[f"fs_{x}"]) for x in "uvr")
        assert u.shape == v.shape == r.shape == (N_SNAP,)
        elastic = r - c * v
        inside = np.abs(u) < b
        assert inside.any() and (~inside).any()
        np.testing.assert_allclose(elastic[inside], 0.0, atol=1e-12)
        out = ~inside
        np.testing.assert_allclose(elastic[out], k2 * (np.abs(u[out]) - b) * np.sign(u[out]), atol=1e-9)
    for method in ("hb", "hb_paper"):
        h = simulate_batch("clearance", [{}], [p], method)
        assert list(h.columns) == list(io.COLUMNS)
        assert h[["h2", "h3", "h2_phase", "h3_phase"]].isna().all().all()
        assert h[["fs_u", "fs_v", "fs_r"]].isna().all().all()


def test_jenkins_snapshot_within_slip_limit():
    """elasto_slip: r - k0 u - c v is the Jenkins force, within +-Fs and at the
    limit while slipping."""
    M = get_model("elasto_slip")
    k0, c, fs = 100.0, 1.0, 0.3 * 40.0
    a = 3 * fs / 80.0
    pr = hb.phase_resonance(M, np.array([a]))
    f = float(pr["f_res"][0])
    r = sweep(M, float(pr["p_amp"][0]), 0.7 * f, 1.4 * f, 400.0, 40, t_settle=20.0)
    assert r.status[0] == 0 and np.isfinite(r.fs_r[0]).all()
    z = r.fs_r[0] - k0 * r.fs_u[0] - c * r.fs_v[0]
    assert np.all(np.abs(z) <= fs * (1 + 1e-12))
    assert np.isclose(z, fs, rtol=1e-9).any() and np.isclose(z, -fs, rtol=1e-9).any()


def test_parquet_list_columns_roundtrip(tmp_path):
    """fs_* are list<double> columns of 32 values (null for HB rows); the
    distortion columns carry their units."""
    M = get_model("linear")
    p = float(hb.phase_resonance(M, np.array([0.01]))["p_amp"][0])
    settings = SweepSettings(duration=120.0)
    df = pd.concat(
        [simulate_batch("linear", [{}], [p], m, settings=settings) for m in ("time", "hb")], ignore_index=True
    )
    path = io.write_parquet(df, tmp_path / "x.parquet")
    schema = pq.read_schema(path)
    for name in ("fs_u", "fs_v", "fs_r"):
        assert schema.field(name).type == pa.list_(pa.float64())
    assert schema.field("fs_r").metadata[b"unit"] == b"N"
    assert schema.field("h2").metadata[b"unit"] == b"-"
    assert schema.field("h3_phase").metadata[b"unit"] == b"rad"
    back = pq.read_table(path).to_pandas()
    t = back[back["method"] == "time"]
    assert all(len(x) == N_SNAP for x in t["fs_u"])
    assert back.loc[back["method"] == "hb", "fs_u"].isna().all()
    written = np.stack(df.loc[t.index, "fs_r"].to_numpy())
    np.testing.assert_array_equal(np.stack(t["fs_r"].to_numpy()), written)


def test_data_dictionary_documents_the_columns():
    """docs/data.md names every column of io.COLUMNS with its Arrow type and
    unit (the quick study's files are checked in tests/test_data_docs.py)."""
    from test_data_docs import _section, _table, _type

    rows = _table(_section("results/linearity/"))
    for name, (typ, unit, _) in io.COLUMNS.items():
        assert name in rows, name
        assert rows[name][0] == _type(typ), (name, rows[name][0], typ)
        if name != "model":
            assert rows[name][1] == unit, (name, rows[name][1], unit)
