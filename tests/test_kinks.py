"""Kink-aware stepping of the stops (STOP_UP / STOP_DOWN, force dk (u - a)
beyond u = a) and of the exact Jenkins element at its slip onset: the engine
ends a time step at every kink crossing and restarts on the other branch, so
RK4 keeps its fourth order on the piecewise-linear models (issue 10)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from obsstudy.physics import engine as E
from obsstudy.physics.models import get_model
from obsstudy.physics.simulate import simulate_batch
from obsstudy.physics.sweep import SweepSettings


def _time_row(model_id, force, sweep, **settings):
    df = simulate_batch(
        model_id, None, [force], "time", sweeps=(sweep,), settings=SweepSettings(threads=1, **settings)
    )
    assert df.status[0] == "ok"
    return float(df.u_amp[0]), float(df.f_res[0])


def test_saturation_down_sweep_stays_on_upper_branch_at_default_step():
    # saturation at its paper parameters, down sweep through the fold: an
    # independent converged solver gives u_amp 0.14191 m, f_res 5.3946 Hz;
    # before kink-aware stepping the default step gave 0.134 m / 5.57 Hz
    u_amp, f_res = _time_row("saturation", 4.0128, "down", band=(5.0408, 9.4701), duration=6150.0)
    assert u_amp == pytest.approx(0.14191, rel=5e-3)
    assert f_res == pytest.approx(5.3946, rel=1e-3)


@pytest.mark.parametrize(("model_id", "force"), [("clearance", 10.0), ("piecewise_linear", 8.0)])
def test_jumping_up_sweep_is_step_converged(model_id, force):
    # hardening up sweeps ride the upper branch and jump down at the peak:
    # the default step agrees with a 4x finer one
    u_amp, f_res = _time_row(model_id, force, "up")
    u_fine, f_fine = _time_row(model_id, force, "up", points_per_cycle=160.0)
    assert u_amp == pytest.approx(u_fine, rel=5e-3)
    assert f_res == pytest.approx(f_fine, rel=1e-3)


def _sweep(model_id, p, f0, f1, duration, ppc):
    m = get_model(model_id)
    dt = 1.0 / (ppc * 1.5 * max(f0, f1))
    r = E.run_sweeps(m.kinds, m.pars, m.m, p, f0, f1, duration, dt, 1.0, threads=1)
    assert r.status[0] == 0
    return r.u_amp[0]


def test_fourth_order_across_the_stops():
    # clearance up sweep 2 -> 5 Hz in 30 s at 20 N: the mass hits both stops
    # (gap 0.2 m, u_amp 0.33 m) twice a cycle; errors against 1280 steps per
    # period of 1.5 f_max fall by > 10 per halving (RK4: 16)
    ref = _sweep("clearance", 20.0, 2.0, 5.0, 30.0, 1280)
    assert ref == pytest.approx(0.33059395, rel=1e-7)  # event-located DOP853 reference (rtol 1e-11)
    err = [abs(_sweep("clearance", 20.0, 2.0, 5.0, 30.0, n) - ref) for n in (40, 80, 160)]
    assert err[0] / err[1] > 10.0
    assert err[1] / err[2] > 10.0
    assert err[2] / ref < 1e-7


@pytest.mark.parametrize("p", [15.18, 29.06])
def test_jenkins_slip_onset_is_located(p):
    # elasto_slip (exact Jenkins element: z = clip(z_n + k1 du, -Fs, Fs)), up sweep
    # 1.0 -> 2.6 Hz in 30 s through its resonance, at 3 and 10 slip lengths Fs/k1: the
    # force z(t) has a slope jump where the element starts to slip. With the onset
    # located (a kink of the stuck branch), 40 and 80 steps per period agree with 1280
    # to 1e-6 (measured 1.1e-7 / 3.1e-8 at 15.18 N, 2.9e-7 / 3.9e-9 at 29.06 N); with
    # the onset stepped across they were 3.6e-6 / 1.2e-5 and 1.7e-5 / 5.1e-6
    ref = _sweep("elasto_slip", p, 1.0, 2.6, 30.0, 1280)
    assert ref > 2 * 0.15  # beyond the slip length Fs/k1 = 0.15 m: the element slips every cycle
    for n in (40, 80):
        assert _sweep("elasto_slip", p, 1.0, 2.6, 30.0, n) == pytest.approx(ref, rel=1e-6)


def test_no_kink_crossed_keeps_the_vector_path_bitwise():
    # saturation whose motion stays inside |u| < b never enters the kink
    # path: its stops add exactly 0.0, so it equals the linear spring k1 bit
    # for bit (the stops change nothing when they are not crossed)
    sat = get_model("saturation")
    lin = get_model("linear", {"k": sat.params["k1"], "c": sat.params["c"], "m": sat.params["m"]})
    p = np.linspace(0.02, 0.2, 40)  # u_amp up to ~0.03 m < b = 0.04 m
    args = (1.5, p, 8.0, 11.0, 20.0, 1.0 / 500.0, 1.0)
    a = E.run_sweeps(sat.kinds, sat.pars, *args, threads=1)
    b = E.run_sweeps(lin.kinds, lin.pars, *args, threads=1)
    assert a.u_amp.max() < 0.04
    for name in ("u_max", "u_min", "t_res"):
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name


@pytest.mark.parametrize(
    ("model_id", "p", "f0", "f1"),
    [
        ("clearance+coulomb_friction", 20.0, 2.0, 5.0),
        ("piecewise_linear+elasto_slip", 90.0, 6.0, 16.0),
        ("saturation+valanis", 300.0, 8.0, 24.0),
    ],
)
def test_kinks_with_friction_and_hysteresis_converge(model_id, p, f0, f1):
    # the kink sub-steps run inside the Coulomb automaton and with the
    # Jenkins / Valanis commit: 40 steps per period agree with 640
    m = get_model(model_id)
    fine = _sweep(model_id, p, f0, f1, 30.0, 640)
    assert fine > max(abs(m.pars[1, 1]), 1e-3)  # the motion crosses the stops
    assert _sweep(model_id, p, f0, f1, 30.0, 40) == pytest.approx(fine, rel=1e-4)
    assert math.isfinite(fine)


def test_fourth_order_with_saturation_and_sliding():
    # saturation+coulomb_friction at the study's extreme grid point (the one model the
    # default study's gate fails, docs/physics.md): up sweep 6 -> 9 Hz in 30 s at 37.84 N,
    # saturated (u_amp 0.105 m against b = 0.04 m) and sliding. Locally the step keeps its
    # fourth order (measured: errors against 2560 steps per period fall by 15.6 and 15.9
    # per halving from 40 to 160): the gate's failure there is not a loss of order
    m = get_model("saturation+coulomb_friction", {"Fc": 0.85, "b": 0.04, "c": 1.2, "k1": 5000.0, "m": 1.5})

    def u_amp(ppc):
        r = E.run_sweeps(m.kinds, m.pars, m.m, 37.84, 6.0, 9.0, 30.0, 1.0 / (ppc * 13.5), 1.0, threads=1)
        assert r.status[0] == 0
        return r.u_amp[0]

    ref = u_amp(1280)
    assert ref == pytest.approx(0.104943, rel=1e-5)
    err = [abs(u_amp(n) - ref) for n in (40, 80, 160)]
    assert err[0] / err[1] > 12.0
    assert err[1] / err[2] > 12.0
