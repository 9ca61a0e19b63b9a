"""Study configuration: schema, obsstudy.study.grid.validate_study and the grid.

A bad configuration must fail at once (at Snakefile parse time, before any
job runs) with a message that names the key, the bad value and what is
allowed. Checked here by calling the validation directly for many variants,
and through ``snakemake -n`` in a copy of the workflow for a few.
"""

from __future__ import annotations

import copy
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from snakemake.utils import update_config, validate

from obsstudy.errors import InputError
from obsstudy.physics import models
from obsstudy.study import grid

ROOT = Path(__file__).resolve().parents[1]
SCHEMA = ROOT / "workflow" / "schemas" / "config.schema.yaml"
SNAKEMAKE = Path(sys.executable).with_name("snakemake")


def load(*overrides: dict) -> dict:
    """config.yaml deep-merged with overrides (as Snakemake merges --configfile)."""
    c = yaml.safe_load((ROOT / "config.yaml").read_text())
    for o in overrides:
        update_config(c, copy.deepcopy(o))
    return c


def quick() -> dict:
    return yaml.safe_load((ROOT / "config" / "quick.yaml").read_text())


def check(config: dict) -> dict:
    """What the Snakefile does at parse time: schema (with defaults), then validate_study."""
    validate(config, str(SCHEMA))
    grid.validate_study(config)
    return config


# --------------------------------------------------------------------------
# valid configurations
# --------------------------------------------------------------------------


def test_default_config_is_valid_and_complete():
    c = check(load())
    assert grid.model_ids(c) == list(models.ALL_IDS)
    assert len(grid.model_ids(c)) == 60
    assert c["forces"]["levels"] == 10
    assert set(c["methods"]) == {"hb", "time"}
    assert max(c["features"]["n_levels"]) <= c["forces"]["levels"]


def test_quick_config_is_valid_and_small():
    c = check(load(quick()))
    ids = grid.model_ids(c)
    assert ids == quick()["models"]  # explicit ids
    assert c["forces"]["levels"] == 7 and c["features"]["n_levels"] == [4, 7]
    assert sum(len(grid.grid_points(c, m)) for m in ids) <= 30


def test_empty_config_gets_schema_defaults():
    c = check({})
    assert c["models"] == "all"
    assert c["forces"]["designs"] == {"low": [0.05, 1.0], "high": [0.25, 5.0]}
    assert c["features"]["n_levels"] == [4, 7, 10]
    assert c["seed"] == 20050101
    # no grid: one parameter set (the defaults) per model
    assert len(grid.grid_points(c, "cubic_hardening")) == 1


def test_schema_sweep_keys_are_the_sweep_settings():
    """The schema lists exactly the SweepSettings fields (the job sets threads)."""
    import dataclasses

    from obsstudy.physics.sweep import SweepSettings

    schema = yaml.safe_load(SCHEMA.read_text())
    keys = set(schema["properties"]["sweep"]["properties"])
    assert keys == {f.name for f in dataclasses.fields(SweepSettings)} - {"threads"}


def test_default_study_job_count_is_a_few_hundred():
    c = check(load())
    n = len(grid.jobs(c))
    assert 60 <= n <= 300, n


# --------------------------------------------------------------------------
# bad configurations fail with a message naming the key
# --------------------------------------------------------------------------


def _set(path: str, value):
    """An override dict setting the dotted ``path`` to ``value``."""
    keys = path.split(".")
    d = value
    for k in reversed(keys):
        d = {k: d}
    return d


BAD = [
    # (id, override, substrings the message must contain)
    (
        "unknown model id",
        {"models": ["linear", "cubic_hardenin"]},
        ["models[1]", "'cubic_hardenin'", "did you mean 'cubic_hardening'", "allowed: linear"],
    ),
    (
        "unknown combination",
        {"models": ["cubic_hardening+linear"]},
        ["models[0]", "'cubic_hardening+linear'", "STIFFNESS+DAMPING"],
    ),
    (
        "unknown model id in grid",
        _set("grid.models.cubic_hardnening", {"knl": [1.0]}),
        ["grid.models.cubic_hardnening", "unknown model id"],
    ),
    (
        "unknown parameter",
        _set("grid.models.cubic_hardening.kk", [1.0]),
        ["grid.models.cubic_hardening", "unknown parameter 'kk'", "allowed: m, c, k, knl"],
    ),
    (
        "unknown default parameter",
        _set("grid.default.cc", [1.0]),
        ["grid.default", "unknown parameter 'cc'", "allowed:"],
    ),
    (
        "unknown combination-default parameter",
        _set("grid.combination_default.knll", [1.0]),
        ["grid.combination_default", "unknown parameter 'knll'", "did you mean 'knl'", "allowed:"],
    ),
    ("negative force", _set("forces.designs.low", [-0.1, 1.0]), ["['forces']['designs']['low'][0]", "-0.1"]),
    (
        "zero force in a model override",
        _set("forces.models.clearance.low", [0.0, 1.0]),
        ["['forces']['models']['clearance']['low'][0]"],
    ),
    ("force range reversed", _set("forces.designs.high", [5.0, 1.0]), ["forces.designs.high", "0 < lo < hi"]),
    (
        "unknown design in override",
        _set("forces.models.clearance.mid", [0.5, 1.0]),
        ["forces.models.clearance", "unknown force design 'mid'", "allowed: low, high"],
    ),
    (
        "empty grid list",
        _set("grid.models.cubic_hardening.knl", []),
        ["['grid']['models']['cubic_hardening']['knl']"],
    ),
    (
        "empty model grid",
        _set("grid.models.cubic_hardening+valanis", {}),
        ["['grid']['models']['cubic_hardening+valanis']"],
    ),
    ("empty model list", {"models": []}, ["['models']"]),
    (
        "negative scale factor",
        _set("grid.models.cubic_hardening.knl", [-1.0, 1.0]),
        ["['grid']['models']['cubic_hardening']['knl']"],
    ),
    (
        "wrong type: levels",
        _set("forces.levels", "ten"),
        ["'ten' is not of type 'integer'", "['forces']['levels']"],
    ),
    (
        "wrong type: grid list",
        _set("grid.models.cubic_hardening.knl", "0.5, 1"),
        ["['grid']['models']['cubic_hardening']['knl']"],
    ),
    ("wrong type: methods", {"methods": "hb"}, ["['methods']"]),
    ("wrong type: chunk size", {"chunk_size": 2.5}, ["['chunk_size']"]),
    ("unknown method", {"methods": ["hb", "fem"]}, ["['methods'][1]", "'fem'"]),
    ("unknown top-level key", {"modles": "all"}, ["Additional properties", "'modles'"]),
    ("unknown sweep setting", _set("sweep.lagg", 0.1), ["Additional properties", "'lagg'"]),
    ("bad sweep setting", _set("sweep.points_per_cycle", 4), ["['sweep']['points_per_cycle']"]),
    (
        "grid point out of range",
        _set("grid.models.arctan_neg.alpha", [1.0, 200.0]),
        ["grid.models.arctan_neg.alpha", "k + alpha beta > 0"],
    ),
    (
        "cross-parameter check",
        _set("grid.models.preloaded_piecewise_linear.b", [1.0, 3.0]),
        ["grid.models.preloaded_piecewise_linear.b", "needs b < g"],
    ),
    (
        "scale of a zero default",
        _set("grid.models.saturation.k2", [1.0, 2.0]),
        ["grid.models.saturation.k2", "default is 0", "values"],
    ),
    (
        "absolute value out of range",
        _set("grid.models.saturation.k2", {"values": [-1.0]}),
        ["grid.models.saturation.k2", "'k2' = -1.0", "outside the allowed range"],
    ),
    (
        "n_levels above levels",
        _set("features.n_levels", [4, 12]),
        ["features.n_levels", "12", "forces.levels = 10"],
    ),
    ("negative noise", _set("features.noise", [0.0, -0.01]), ["['features']['noise'][1]"]),
    (
        "bad classifier candidate",
        _set("classifier.candidates", ["svm"]),
        ["['classifier']['candidates'][0]", "'svm'"],
    ),
    ("bad verdict threshold", _set("verdict.recall_lower", 1.5), ["['verdict']['recall_lower']"]),
    ("bad inheritance mode", _set("grid.combinations", "all"), ["['grid']['combinations']"]),
]


@pytest.mark.parametrize("override,expected", [(o, e) for _, o, e in BAD], ids=[b[0] for b in BAD])
def test_bad_config_fails_naming_the_key(override, expected):
    c = load(override)
    with pytest.raises(Exception) as info:
        check(c)
    msg = str(info.value)
    assert isinstance(info.value, InputError) or type(info.value).__name__ == "WorkflowError", msg
    for s in expected:
        assert s in msg, f"{s!r} not in message:\n{msg}"


# --------------------------------------------------------------------------
# through snakemake: fails at parse time, before any job
# --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def workflow_copy(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("wf_config")
    shutil.copy(ROOT / "Snakefile", d)
    shutil.copy(ROOT / "config.yaml", d)
    shutil.copytree(ROOT / "config", d / "config")
    shutil.copytree(ROOT / "workflow", d / "workflow")
    return d


SNAKEMAKE_BAD = [
    (
        "unknown parameter",
        "grid:\n  models:\n    cubic_hardening: {kk: [1.0]}\n",
        ["grid.models.cubic_hardening", "unknown parameter 'kk'", "allowed: m, c, k, knl"],
    ),
    (
        "unknown model id",
        "models: [linear, cubic_hardenin]\n",
        ["models[1]", "unknown model id 'cubic_hardenin'"],
    ),
    (
        "negative force",
        "forces:\n  designs:\n    low: [-0.1, 1.0]\n",
        ["Error validating config file", "['forces']['designs']['low'][0]", "-0.1"],
    ),
    (
        "empty grid",
        "grid:\n  models:\n    cubic_hardening: {knl: []}\n",
        ["Error validating config file", "['grid']['models']['cubic_hardening']['knl']"],
    ),
    ("wrong type", "forces:\n  levels: ten\n", ["'ten' is not of type 'integer'", "['forces']['levels']"]),
]


@pytest.mark.parametrize(
    "text,expected", [(t, e) for _, t, e in SNAKEMAKE_BAD], ids=[b[0] for b in SNAKEMAKE_BAD]
)
def test_snakemake_rejects_bad_config_before_any_job(workflow_copy, text, expected):
    bad = workflow_copy / "bad.yaml"
    bad.write_text(text)
    t0 = time.perf_counter()
    r = subprocess.run(
        [str(SNAKEMAKE), "-n", "--configfile", "bad.yaml", "--cores", "1"],
        cwd=workflow_copy,
        capture_output=True,
        text=True,
        timeout=120,
    )
    out = r.stdout + r.stderr
    assert r.returncode != 0, out
    for s in expected:
        assert s in out, f"{s!r} not in snakemake output:\n{out[-3000:]}"
    assert "Job stats" not in out and "rule " not in out.split("Error")[0]
    assert not (workflow_copy / "results").exists()
    assert time.perf_counter() - t0 < 60


def test_snakemake_dry_run_of_default_study(workflow_copy):
    r = subprocess.run(
        [str(SNAKEMAKE), "-n", "--quiet", "rules", "--cores", "2"],
        cwd=workflow_copy,
        capture_output=True,
        text=True,
        timeout=300,
    )
    out = r.stdout + r.stderr
    assert r.returncode == 0, out[-3000:]
    counts = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 2 and parts[1].isdigit():
            counts[parts[0]] = int(parts[1])
    assert counts.get("simulate", 0) == len(grid.jobs(check(load())))
    assert counts["total"] <= 400, counts


# --------------------------------------------------------------------------
# the grid: deterministic, stable ids, chunks, designs
# --------------------------------------------------------------------------


def test_grid_points_are_the_cartesian_product_in_order():
    c = check(load())
    pts = grid.grid_points(c, "cubic_hardening")
    assert [p.index for p in pts] == list(range(15))
    d = models.defaults("cubic_hardening")
    knl = (0.5, 0.7, 1.0, 1.4, 2.0)
    assert [(p.coords["c"], p.coords["knl"]) for p in pts] == [
        (cc, kk) for cc in (0.5, 1.0, 2.0) for kk in knl
    ]  # first parameter slowest
    assert pts[14].params == {"c": 2.0 * d["c"], "knl": 2.0 * d["knl"]}
    assert pts[7].param_id == models.get_model("cubic_hardening").param_id  # defaults
    assert len({p.param_id for p in pts}) == 15


def test_grid_ids_are_stable_across_calls_and_configs():
    a = grid.grid_points(check(load()), "cubic_hardening+coulomb_friction")
    b = grid.grid_points(check(load()), "cubic_hardening+coulomb_friction")
    assert a == b
    # the same grid point gets the same param_id in another study
    c = check(load(quick()))
    q = {p.param_id for p in grid.grid_points(c, "cubic_hardening")}
    full = {p.param_id for p in grid.grid_points(check(load()), "cubic_hardening")}
    assert q & full


def test_combination_inherits_the_grids_of_its_parts():
    c = check(load())
    # default study: the stiffness part's grid, c from grid.combination_default
    spec = grid.grid_spec(c, "cubic_hardening+elasto_slip")
    assert spec == {"c": ("scale", (1.0,)), "knl": ("scale", (0.5, 0.7, 1.0, 1.4, 2.0))}
    c2 = check(load({"grid": {"combinations": "both"}}))
    assert grid.grid_spec(c2, "cubic_hardening+elasto_slip") == dict(
        spec, Nf=("scale", (0.5, 0.7, 1.0, 1.4, 2.0))
    )
    # grid.combination_default applies to combinations only, over grid.default
    assert grid.grid_spec(c, "cubic_hardening")["c"] == ("scale", (0.5, 1.0, 2.0))
    c5 = check(load({"grid": {"combination_default": {"c": [3.0]}}}))
    assert grid.grid_spec(c5, "clearance+valanis")["c"] == ("scale", (3.0,))
    # an own entry takes precedence over the parts'
    assert grid.grid_spec(c, "cubic_softening+elasto_slip")["Nf"] == ("scale", (0.5, 0.75, 1.0))
    c3 = check(load(_set("grid.models.cubic_hardening+elasto_slip", {"knl": [1.0]})))
    assert grid.grid_spec(c3, "cubic_hardening+elasto_slip")["knl"] == ("scale", (1.0,))
    # elasto-slip's stick stiffness is k1 alone but k1_es in a combination
    c4 = check(load({"grid": {"combinations": "both", "models": {"elasto_slip": {"k1": [1.0, 2.0]}}}}))
    assert "k1_es" in grid.grid_spec(c4, "piecewise_linear+elasto_slip")


def test_values_entries_are_absolute():
    c = check(load(_set("grid.models.saturation.k2", {"values": [0.0, 1000.0]})))
    pts = grid.grid_points(c, "saturation")
    assert sorted({p.params["k2"] for p in pts}) == [0.0, 1000.0]


def test_designs_precedence():
    c = check(load())
    assert grid.designs(c, "linear") == {"low": (0.05, 1.0), "high": (0.25, 5.0)}
    assert grid.designs(c, "coulomb_friction")["low"] == (0.4, 5.0)
    # a combination takes its stiffness part's override before its damping part's
    assert grid.designs(c, "cubic_softening+elasto_slip") == grid.designs(c, "cubic_softening")
    assert grid.designs(c, "cubic_softening+coulomb_friction") == {
        "low": (0.55, 0.8),
        "high": (0.6, 0.95),
    }  # own
    assert grid.designs(c, "cubic_hardening+coulomb_friction") == grid.designs(c, "coulomb_friction")


def test_chunks_cover_the_grid_exactly_once():
    c = check(load({"chunk_size": {"hb": 5, "time": 4}}))
    mid = "cubic_hardening+quadratic_damping"
    pts = grid.grid_points(c, mid)
    for method, cs in (("hb", 5), ("time", 4)):
        n = grid.n_chunks(c, mid, method)
        assert n == -(-len(pts) // cs)
        got = [p.index for ch in range(n) for p in grid.batch(c, mid, method, ch).points]
        assert got == list(range(len(pts)))
    with pytest.raises(InputError, match="out of range"):
        grid.batch(c, mid, "time", grid.n_chunks(c, mid, "time"))


def test_batch_forces_are_multiples_of_p_ref():
    c = check(load())
    b = grid.batch(c, "coulomb_friction", "time", 0)
    assert [d.name for d in b.designs] == ["low", "high"]
    low = b.designs[0]
    assert low.p_amp.shape == (len(b.points), 10)
    np.testing.assert_allclose(low.factors, np.geomspace(0.4, 5.0, 10))
    # reference 'default': one p_ref for all points = HB force at u_ref of the defaults
    assert np.ptp(low.p_ref) == 0
    m = models.get_model("coulomb_friction")
    fc = models.defaults("coulomb_friction")["Fc"]
    # coulomb: p_ref = w c u_ref + 4 Fc/pi = 8 Fc/pi; the low design starts below 4 Fc/pi
    np.testing.assert_allclose(low.p_ref[0], 8 * fc / np.pi, rtol=1e-6)
    assert low.p_amp[0, 0] < 4 * fc / np.pi < low.p_amp[0, 2]
    assert m.u_ref > 0
    own = check(load(_set("forces.reference", "own")))
    b2 = grid.batch(own, "coulomb_friction", "time", 0)
    assert np.ptp(b2.designs[0].p_ref) > 0


def test_cubic_softening_forces_stay_below_the_fold():
    """Every softening grid point's top force is below its maximum HB phase-resonance force."""
    from obsstudy.physics import hb

    c = check(load())
    for mid in ("cubic_softening", "cubic_softening+quadratic_damping"):
        for ch in range(grid.n_chunks(c, mid, "time")):
            b = grid.batch(c, mid, "time", ch)
            for i, p in enumerate(b.points):
                m = models.get_model(mid, p.params)
                A = np.linspace(0.01, 1.15, 400) * m.u_ref
                p_max = np.nanmax(hb.phase_resonance(m, A)["p_amp"])
                top = max(d.p_amp[i].max() for d in b.designs)
                assert top < 0.9 * p_max, (mid, p.coords, top, p_max)


def test_model_config_reproduces_the_batches():
    c = check(load())
    for mid in ("linear", "cubic_hardening+elasto_slip", "coulomb_friction"):
        mc = grid.model_config(c, mid)
        check(copy.deepcopy(mc))  # a valid study configuration by itself
        assert grid.grid_points(mc, mid) == grid.grid_points(c, mid)
        assert grid.designs(mc, mid) == grid.designs(c, mid)
        for meth in ("hb", "time"):
            assert grid.n_chunks(mc, mid, meth) == grid.n_chunks(c, mid, meth)
    # independent of other models' entries
    other = check(load(_set("grid.models.clearance.b", [1.0])))
    assert grid.model_config(other, "linear") == grid.model_config(c, "linear")


def test_linearity_path_is_hive_partitioned():
    assert (
        grid.linearity_path("cubic_hardening+quadratic_damping", "time", 3)
        == "results/linearity/model=cubic_hardening+quadratic_damping/time-chunk003.parquet"
    )
