"""The engine benchmark (benchmarks/bench_engine.py): its plain RK4 kernel
against the closed-form linear steady state, and its committed report.

The benchmark is a script, not part of the package; it is loaded from its file.
"""

from __future__ import annotations

import importlib.util
import json
import math
import statistics
from pathlib import Path

import numpy as np
import pytest

from obsstudy.physics.models import get_model

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks" / "bench_engine.py"
PROFILE = ROOT / "benchmarks" / "profile_kink_step.py"
JUMP_PHASE = ROOT / "benchmarks" / "jump_phase.py"


def _load(path: Path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def bench():
    return _load(BENCH)


def test_kink_step_profile_runs(capsys):
    """benchmarks/profile_kink_step.py still calls the engine's kink pieces as they are
    (a smoke run of 10 calls: the figures themselves are for docs/physics.md, by hand)."""
    res = _load(PROFILE).main(["--calls", "10", "--repeat", "1"])
    names = [n for n, _ in res]
    assert len(names) == 8 and "RK4 written out for this law (baseline)" in names
    assert all(np.isfinite(ns) and ns > 0 for _, ns in res)
    table = capsys.readouterr().out
    assert "| RK4 written out for this law (baseline) |" in table and table.count("\n| ") == 9


def test_jump_phase_script_runs(capsys):
    """benchmarks/jump_phase.py (docs/physics.md's phase table) on its short case: the
    value after the jump moves by > 2 % with the phase, the step changes it by < 2e-4."""
    res = _load(JUMP_PHASE).main(["--short", "--threads", "1"])
    assert sorted(res) == [40, 160] and all(u.shape == (8,) for u in res.values())
    assert res[160].max() / res[160].min() - 1 > 0.02
    np.testing.assert_allclose(res[40], res[160], rtol=2e-4)
    assert len(capsys.readouterr().out.strip().splitlines()) == 4  # header, rule, 2 rows


def test_plain_kernel_linear_steady_state(bench):
    """Linear oscillator, damping ratio ~0.1, sweep 8 <-> 12 Hz in 200 s (0.02 Hz/s):
    the swept peak is the steady-state resonance u_amp = p / sqrt((k - m w^2)^2 + (c w)^2)
    at w_r = sqrt(k/m - c^2/(2 m^2)) up to the sweep lag (measured: 1.5e-4 in u_amp,
    6e-4 in f_res, opposite signs up and down, falling like the sweep rate); the
    mean of the up and the down sweep cancels the lag to first order."""
    model = get_model("linear", {"c": 20.0})
    k, c, m = float(model.pars[0, 0]), float(model.pars[1, 0]), model.m
    w_r = math.sqrt(k / m - c * c / (2.0 * m * m))
    p = np.array([0.5, 2.0])
    u_ss = p / math.sqrt((k - m * w_r**2) ** 2 + (c * w_r) ** 2)
    f_ss = w_r / (2.0 * math.pi)
    dt = 1.0 / (40 * 12.0)
    up = bench.plain_sweeps(model, p, 8.0, 12.0, 200.0, dt, 2.0)
    down = bench.plain_sweeps(model, p, 12.0, 8.0, 200.0, dt, 2.0)
    for r in (up, down):
        assert r["n_steps"] == 96000
        np.testing.assert_allclose(r["u_amp"], u_ss, rtol=5e-4)
        np.testing.assert_allclose(r["f_res"], f_ss, rtol=1.5e-3)
        np.testing.assert_allclose(r["u_max"], -r["u_min"], rtol=1e-3)
    assert (up["f_res"] > f_ss).all() and (down["f_res"] < f_ss).all()  # the lag's sign
    np.testing.assert_allclose(0.5 * (up["u_amp"] + down["u_amp"]), u_ss, rtol=2e-5)
    np.testing.assert_allclose(0.5 * (up["f_res"] + down["f_res"]), f_ss, rtol=1e-4)


def test_reference_pwl_matches_plain_kernel_without_kinks(bench):
    """Below the kink (|u| < b everywhere) the kink-located reference and the
    plain kernel integrate the same linear law with the same steps: same result."""
    model = get_model("saturation")
    p = np.array([0.2, 0.5])  # resonance amplitude p / (c w) ~ 1 cm < b = 4 cm
    args = (9.5, 8.5, 40.0, 1.0 / (40 * 9.5), 2.0)
    ref = bench.reference_pwl(model, p, *args)
    plain = bench.plain_sweeps(model, p, *args)
    assert ref["u_amp"].max() < 0.04
    np.testing.assert_allclose(ref["u_amp"], plain["u_amp"], rtol=1e-12)
    np.testing.assert_allclose(ref["f_res"], plain["f_res"], rtol=1e-12)


def test_committed_markdown_is_rendered_from_committed_json(bench):
    results = json.loads((bench.RESULTS / bench.JSON_NAME).read_text())
    assert (bench.RESULTS / bench.MD_NAME).read_text() == bench.render_markdown(results)


@pytest.mark.slow
def test_quick_mode_runs_and_writes_consistent_outputs(bench, tmp_path):
    assert bench.main(["--quick", "--out", str(tmp_path)]) == 0
    results = json.loads((tmp_path / bench.JSON_NAME).read_text())
    md = (tmp_path / bench.MD_NAME).read_text()
    assert md == bench.render_markdown(results)
    assert [c["name"] for c in results["cases"]] == ["cubic", "saturation"]
    for case in results["cases"]:
        for d in case["solvers"].values():
            assert d["ppc"] is not None and max(d["err_u_amp"], d["err_f_res"]) <= results["meta"]["target"]
        # the chosen steps timed again in two fresh processes, PYTHONHASHSEED 0 and 1
        assert [r["seed"] for r in case["processes"]] == [0, 1]
        assert all(
            r["engine_ns_per_system_step"] > 0 and r["plain_ns_per_system_step"] > 0
            for r in case["processes"]
        )
        assert f"| {case['name']} | 1 | {case['processes'][1]['engine_ns_per_system_step']:.2f} |" in md


def test_goals_table_states_the_committed_figures(bench):
    """The goals table is computed from the committed JSON: each figure is the ratio of the
    tables' wall times, and 'met' follows the goal."""
    results = json.loads((bench.RESULTS / bench.JSON_NAME).read_text())
    md = bench.render_markdown(results)
    cases = {c["name"]: c for c in results["cases"]}
    for name, measure, op, bound in bench.GOALS:
        c = cases[name]
        x = bench.goal_figures(c)[measure]
        eng, plain = c["solvers"]["engine"], c["solvers"]["plain"]
        if measure.startswith("engine / plain"):
            assert x == pytest.approx(eng["wall_s"] / plain["wall_s"], rel=1e-12)
        if measure.startswith("median over processes"):
            ratios = [r["engine_wall_s"] / r["plain_wall_s"] for r in c["processes"]]
            assert len(ratios) == results["meta"]["processes"] >= 3
            assert x == pytest.approx(statistics.median(ratios), rel=1e-12)
        met = {"<=": x <= bound, "<": x < bound, ">=": x >= bound}[op]
        line = f"| {name} | {measure} | {op} {bound:g} | {x:,.2f} | {'yes' if met else '**no**'} |"
        assert line in md
