"""Swept-sine time integration against harmonic balance, and its convergence.

Uses the automatic sweep design (obsstudy.physics.sweep) at its defaults: these are
the numbers the study runs on.
"""

import numpy as np
import pytest

from obsstudy.physics.simulate import simulate_batch
from obsstudy.physics.sweep import SweepSettings

BASE = SweepSettings(threads=1)


def branch_row(df, level):
    """The sweep that rides the resonant branch: the larger response."""
    rows = df[(df["level"] == level) & (df["status"] == "ok")]
    return rows.loc[rows["u_amp"].idxmax()]


# lightly damped smooth models; forces give up to ~35 % frequency change
SMOOTH = {
    "linear": [0.5, 2.0],
    "cubic_hardening": [0.5, 1.5],
    "cubic_softening": [0.3, 0.6],
    "arctan_pos": [0.05, 0.5],
    "arctan_neg": [0.05, 0.5],
    "quadratic_damping": [0.5, 3.0],
}


@pytest.mark.parametrize("mid", sorted(SMOOTH))
def test_time_matches_hb_for_lightly_damped_smooth_models(mid):
    forces = np.array(SMOOTH[mid])
    hb = simulate_batch(mid, None, forces, "hb")
    tm = simulate_batch(mid, None, forces, "time", settings=BASE)
    assert (tm["status"] == "ok").all()
    for level in range(forces.size):
        h = hb[(hb["level"] == level) & (hb["status"] == "ok")]
        h = h.loc[h["u_amp"].idxmax()]
        t = branch_row(tm, level)
        assert t["f_res"] == pytest.approx(h["f_res"], rel=5e-3)
        assert t["u_amp"] == pytest.approx(h["u_amp"], rel=2e-2)


# the convergence criterion on the default design, smooth and non-smooth
CONVERGENCE = {
    "linear": [1.0],
    "cubic_hardening": [1.5],
    "quadratic_damping": [3.0],
    "coulomb_friction": [2.0, 6.0],
    "elasto_slip": [10.0],
    "piecewise_linear": [3.0],
    # near critical damping: the step is set by the damping rate at power_velocity
    "clearance+quadratic_damping": [2000.0],
}


def _changes(mid, forces, **kw):
    base = simulate_batch(mid, None, forces, "time", settings=BASE)
    other = simulate_batch(mid, None, forces, "time", settings=BASE.with_(**kw))
    out = []
    for level in range(len(forces)):
        b = branch_row(base, level)
        o = other[(other["level"] == level) & (other["sweep"] == b["sweep"])].iloc[0]
        out.append((abs(o["f_res"] / b["f_res"] - 1), abs(o["u_amp"] / b["u_amp"] - 1)))
        # where the two sweeps agree (no jump) the other sweep must converge too
        if not b["jump"]:
            b2 = base[(base["level"] == level) & (base["sweep"] != b["sweep"])].iloc[0]
            o2 = other[(other["level"] == level) & (other["sweep"] == b2["sweep"])].iloc[0]
            out.append((abs(o2["f_res"] / b2["f_res"] - 1), abs(o2["u_amp"] / b2["u_amp"] - 1)))
    return np.array(out)


@pytest.mark.parametrize("mid", sorted(CONVERGENCE))
def test_halving_the_sweep_rate_does_not_move_the_answer(mid):
    ch = _changes(mid, CONVERGENCE[mid], lag=BASE.lag / 2, lag_rel=BASE.lag_rel / 2)
    assert ch[:, 0].max() < 2e-3, ch
    assert ch[:, 1].max() < 5e-3, ch


@pytest.mark.parametrize("mid", sorted(CONVERGENCE))
def test_halving_the_time_step_does_not_move_the_answer(mid):
    ch = _changes(mid, CONVERGENCE[mid], points_per_cycle=2 * BASE.points_per_cycle)
    assert ch[:, 0].max() < 2e-3, ch
    assert ch[:, 1].max() < 5e-3, ch


@pytest.mark.parametrize(
    ("mid", "forces"), [("quadratic_damping", [0.5, 3.0]), ("clearance+quadratic_damping", [20.0, 2000.0])]
)
def test_the_swept_sine_moves_slower_than_the_power_balance_allows(mid, forces):
    """power_velocity(p) solves c V + 8 cnl V^2 / (3 pi) = p (closed form), and the
    velocity amplitude of the response, 2 pi f_res u_amp, does not exceed it: it is V at
    phase resonance (all the input dissipated: lightly damped, measured 0.999-1.0001 V), below
    where the stops store energy (measured 0.45-0.69 V): the design may take its damping
    rate at 1.5 V. At 2000 N the clearance with quadratic damping is near critical
    damping, where 2 pi f_fast A_top is 2x V."""
    from obsstudy.physics import elements as el
    from obsstudy.physics.models import get_model
    from obsstudy.physics.sweep import _fastest_stiffness, design, power_velocity

    m = get_model(mid, {})
    coef = {int(k): float(p[0]) for k, p in zip(m.kinds, m.pars)}
    c, cnl = coef[el.VISCOUS], coef[el.QUADRATIC]
    tm = simulate_batch(mid, None, np.array(forces), "time", settings=BASE)
    assert (tm["status"] == "ok").all()
    for level, p in enumerate(forces):
        v = power_velocity(m, p)
        assert c * v + 8 * cnl * v**2 / (3 * np.pi) == pytest.approx(p, rel=1e-12)
        rows = tm[tm["level"] == level]
        assert (2 * np.pi * rows["f_res"] * rows["u_amp"] < 1.01 * v).all()
    d = design(m, np.array([forces[-1]]), BASE)
    a = max(d.A_top[0], m.u_ref)
    f_fast = max(d.f_hi[0], np.sqrt(_fastest_stiffness(m, 1.5 * a) / m.m) / (2 * np.pi))
    if mid != "quadratic_damping":
        assert 2 * np.pi * f_fast * a > 1.9 * power_velocity(m, forces[-1])


def test_up_sweep_of_strong_hardening_climbs_the_upper_branch():
    """The band starts below the small-amplitude resonance, so the up sweep at
    a force far into the hardening (f_res twice the linear one) rides the
    upper branch to its top (regression: the band used to start at
    band_ratio x f_peak, above it, and the sweep stayed on the lower branch
    at 1/25 of HB's amplitude with status 'ok')."""
    from obsstudy.physics import models
    from obsstudy.physics.sweep import design
    from obsstudy.study import grid

    p = 5.0 * grid.reference_force({}, "cubic_hardening")
    params = {"knl": 7e6}
    m = models.get_model("cubic_hardening", params)
    f_small = np.sqrt(m.k_small() / m.m) / (2 * np.pi)
    d = design(m, np.array([p]), BASE)
    assert d.f_lo[0] < f_small < 2.0 * f_small < d.f_peak[0] < d.f_hi[0]
    hb = simulate_batch("cubic_hardening", [params], [p], "hb")
    h = hb[hb["status"] == "ok"]
    h = h.loc[h["u_amp"].idxmax()]
    up = simulate_batch("cubic_hardening", [params], [p], "time", sweeps=("up",), settings=BASE).iloc[0]
    assert up["status"] == "ok"
    assert up["u_amp"] == pytest.approx(h["u_amp"], rel=3e-2)  # measured: +2.2 %
    assert up["f_res"] == pytest.approx(h["f_res"], rel=1e-2)  # measured: 0.3 %


@pytest.mark.parametrize(
    "mid, factor, sweeps, tol_u",
    [
        ("valanis", 3.0, ("up", "down"), 5e-3),  # measured: 1e-4
        ("clearance+valanis", 20.0, ("up",), 2e-2),  # measured: 1.2e-3
    ],
)
def test_valanis_time_matches_hb_at_large_amplitude(mid, factor, sweeps, tol_u):
    """Valanis elements moved by hundreds of relaxation lengths per cycle
    (regression: one RK4 step in u per time step was unstable there and the
    clearance+valanis sweeps peaked at the band edges, 100 m off HB)."""
    from obsstudy.study import grid

    p = factor * grid.reference_force({}, mid)
    hb = simulate_batch(mid, None, [p], "hb")
    h = hb[hb["status"] == "ok"]
    h = h.loc[h["u_amp"].idxmax()]
    tm = simulate_batch(mid, None, [p], "time", sweeps=sweeps, settings=BASE)
    assert (tm["status"] == "ok").all()
    t = branch_row(tm, 0)
    assert t["u_amp"] == pytest.approx(h["u_amp"], rel=tol_u)
    assert t["f_res"] == pytest.approx(h["f_res"], rel=5e-3)
