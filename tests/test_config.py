"""Study configuration: schema, obsstudy.study.grid.validate_study and the grid.

A bad configuration must fail at once (at Snakefile parse time, before any
job runs) with a message that names the key, the bad value and what is
allowed. Checked here by calling the validation directly for many variants,
and through ``snakemake -n`` in a copy of the workflow for a few.
"""

from __future__ import annotations

import copy
import json
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from snakemake.utils import update_config, validate

from conftest import run_snakemake
from obsstudy.errors import InputError
from obsstudy.physics import models
from obsstudy.study import config as study_config
from obsstudy.study import grid

ROOT = Path(__file__).resolve().parents[1]
SCHEMA = Path(study_config.SCHEMA_PATH)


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
    assert set(c["methods"]) == {"hb", "hb_paper", "time"}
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
    assert c["forces"]["designs"] == {"onset": [0.02, 0.08], "strong": [0.08, 0.4]}
    assert c["forces"]["rule"] == "blind" and c["forces"]["span"] == [1.0, 1.5]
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


# --------------------------------------------------------------------------
# the schema: the one place where study defaults and vocabularies are written
# --------------------------------------------------------------------------


def test_schema_is_the_package_data_file_the_workflow_validates_against():
    assert SCHEMA.is_file() and SCHEMA.parent == Path(grid.__file__).parent
    assert not list((ROOT / "workflow").rglob("*schema*"))  # no second copy
    common = (ROOT / "workflow" / "rules" / "common.smk").read_text()
    assert "validate(config, study_config.SCHEMA_PATH)" in common
    assert "validate(" not in (ROOT / "Snakefile").read_text()


STUDY_FILES = ["{}", "config.yaml", "config/quick.yaml", "config.yaml + config/quick.yaml"]


@pytest.mark.parametrize("name", STUDY_FILES)
def test_with_defaults_fills_what_snakemake_validate_fills(name):
    """The schema accepts the study files; with_defaults gives the config Snakemake's validate gives."""
    raw = {
        "{}": {},
        "config.yaml": load(),
        "config/quick.yaml": quick(),
        "config.yaml + config/quick.yaml": load(quick()),
    }[name]
    filled = copy.deepcopy(raw)
    validate(filled, str(SCHEMA))  # raises on a schema violation
    assert study_config.with_defaults(raw) == filled
    assert study_config.with_defaults(filled) == filled
    if name == "{}":
        assert filled == study_config.defaults()


def test_verdict_precision_is_a_schema_key_with_its_default():
    d = study_config.defaults()["verdict"]
    assert d["precision"] == 0.5 and d["noise"] is None and d["n_levels"] is None
    assert check(load(_set("verdict.precision", 0.3)))["verdict"]["precision"] == 0.3
    with pytest.raises(Exception, match="precision"):
        check(load(_set("verdict.precision", 1.5)))


def test_setting_falls_back_to_the_schema_default():
    d = study_config.defaults()
    assert study_config.setting({}, "forces", "levels") == d["forces"]["levels"] == 10
    assert study_config.setting({"forces": {"levels": 7}}, "forces", "levels") == 7
    assert study_config.setting({"forces": {"levels": 7}}, "forces", "spacing") == "log"
    # a partial per-method mapping: the missing method keeps its default
    assert grid.chunk_size({"chunk_size": {"hb": 5}}, "time") == d["chunk_size"]["time"] == 8
    assert grid.chunk_size({"chunk_size": 5}, "time") == 5
    with pytest.raises(KeyError, match="sweep.lag"):
        study_config.setting({}, "sweep", "lag")  # no schema default: SweepSettings' own


PARTIAL = [
    {},
    {"forces": {"levels": 12}, "chunk_size": {"time": 2}},
    {"grid": {"models": {"cubic_hardening": {"knl": [0.5, 1.0]}, "quadratic_damping": {"cnl": [1.0, 2.0]}}}},
    {"models": ["coulomb_friction"], "forces": {"reference": "own", "spacing": "linear"}},
]


@pytest.mark.parametrize("partial", PARTIAL, ids=range(len(PARTIAL)))
def test_grid_on_a_partial_config_is_the_grid_of_the_filled_config(partial):
    """Every default the grid functions use is the schema's: a partial configuration
    and the same configuration with the schema defaults filled in give the same study."""
    full = study_config.with_defaults(partial)
    assert grid.model_ids(partial) == grid.model_ids(full)
    assert grid.methods(partial) == grid.methods(full) == list(grid.METHODS)
    assert grid.jobs(partial) == grid.jobs(full)
    grid.validate_study(partial)
    for mid in ("linear", "coulomb_friction", "cubic_hardening+quadratic_damping"):
        assert grid.model_config(partial, mid) == grid.model_config(full, mid)
        assert grid.grid_points(partial, mid) == grid.grid_points(full, mid)
    assert grid.sweep_settings(partial) == grid.sweep_settings(full)
    assert grid.scaling(partial) == grid.scaling(full) == models.HysteresisScaling()
    lo, hi = full["forces"]["designs"]["onset"]
    np.testing.assert_array_equal(grid.force_factors(partial, lo, hi), grid.force_factors(full, lo, hi))
    assert grid.force_factors(partial, lo, hi).size == full["forces"]["levels"]


def test_learn_defaults_are_the_schema_defaults():
    from obsstudy.learn import classify, features, observability

    d = study_config.defaults()
    assert features._cfg({}) == d["features"]
    assert features._cfg({})["noise"] == [0.0, 0.01, 0.03]
    c = classify._cfg({})
    assert c.pop("extra_trees")["n_jobs"] == d["classifier"]["threads"]  # n_jobs: threads
    want = copy.deepcopy(d["classifier"])
    want.pop("extra_trees")
    assert c == want
    assert c["candidates"] == ["hgb", "logreg"] and c["max_train_rows"] == 60000
    assert observability._cfg({}) == d["verdict"]


def _literal_defaults(path: Path, keys: set[str]) -> list[str]:
    """``X.get("key", LITERAL)`` calls in ``path`` with ``key`` a schema key (X not
    ``meta``: a saved classifier's metadata, not a configuration)."""
    import ast

    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr in ("get", "setdefault")
            and not (isinstance(node.func.value, ast.Name) and node.func.value.id == "meta")
            and len(node.args) == 2
            and isinstance(node.args[0], ast.Constant)
            and node.args[0].value in keys
            and isinstance(node.args[1], (ast.Constant, ast.List, ast.Tuple, ast.Dict))
            and not (isinstance(node.args[1], ast.Constant) and node.args[1].value is None)
        ):
            out.append(f"{path.name}:{node.lineno}: {ast.unparse(node)}")
    return out


def test_package_writes_no_study_default_of_its_own():
    """No ``cfg.get("key", LITERAL)`` for a schema key left in the study and learn code."""

    def names(sub) -> set[str]:
        sub = study_config._resolve(sub)
        props = sub.get("properties") or {}
        return set(props).union(*(names(v) for v in props.values()))

    keys = names(study_config.schema())
    assert {"levels", "noise", "candidates", "max_train_rows", "precision", "chunk_size"} <= keys
    src = Path(grid.__file__).parents[1]
    files = sorted((src / "study").glob("*.py")) + sorted((src / "learn").glob("*.py"))
    found = [hit for f in files for hit in _literal_defaults(f, keys)]
    assert found == []
    for f in files:
        assert "DEFAULT_CFG = {" not in f.read_text(), f.name


def test_vocabularies_are_written_once():
    import dataclasses

    from obsstudy import io as obs_io
    from obsstudy.physics import engine, linearity, simulate
    from obsstudy.study import jobs

    schema = study_config.schema()["properties"]
    assert schema["methods"]["items"]["enum"] == list(grid.METHODS)
    assert grid.METHODS is obs_io.METHODS is simulate.METHODS
    assert simulate.SWEEPS is linearity.SWEEPS is obs_io.SWEEPS
    assert set(schema["chunk_size"]["oneOf"][1]["properties"]) == set(grid.METHODS)
    assert set(schema["scaling"]["properties"]) == {
        f.name for f in dataclasses.fields(models.HysteresisScaling)
    }
    for code, name in engine.STATUS_NAMES.items():
        if code:
            assert linearity.time_status(code, 1.0, 1.0, 0.5, 2.0, 0.1, 1.0) == name
    common = (ROOT / "workflow" / "rules" / "common.smk").read_text()
    report = (ROOT / "workflow" / "rules" / "report.smk").read_text()
    assert 'method="|".join(grid.METHODS)' in common and 'x="|".join(jobs.TREND_BY)' in common
    assert "n_levels" not in report and set(jobs.TREND_BY) == {"noise", "levels"}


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
        "per-model window with the blind rule",
        _set("forces.models.clearance.onset", [0.1, 1.0]),
        ["forces.models", "clearance", "not allowed with forces.rule blind", "forces.rule: reference"],
    ),
    (
        "reference noise not simulated",
        {"verdict": {"noise": 0.02}},
        ["verdict.noise", "0.02", "features.noise", "allowed: one of those"],
    ),
    (
        "reversed span",
        _set("forces.span", [1.5, 1.0]),
        ["forces.span", "0 < lo <= hi"],
    ),
    (
        "zero force in a model override",
        _set("forces.models.clearance.low", [0.0, 1.0]),
        ["['forces']['models']['clearance']['low'][0]"],
    ),
    (
        "force range reversed",
        _set("forces.designs.strong", [0.6, 0.15]),
        ["forces.designs.strong", "0 < lo < hi", "HB departures"],
    ),
    (
        "unknown design in override",
        {"forces": {"rule": "reference", "models": {"clearance": {"mid": [0.5, 1.0]}}}},
        ["forces.models.clearance", "unknown force design 'mid'", "allowed: onset, strong"],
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
    r = run_snakemake(workflow_copy, "-n", "--configfile", "bad.yaml", "--cores", "1", timeout=120)
    out = r.stdout + r.stderr
    assert r.returncode != 0, out
    for s in expected:
        assert s in out, f"{s!r} not in snakemake output:\n{out[-3000:]}"
    assert "Job stats" not in out and "rule " not in out.split("Error")[0]
    assert not (workflow_copy / "results").exists()
    assert time.perf_counter() - t0 < 60


def test_snakemake_dry_run_of_default_study(workflow_copy):
    r = run_snakemake(workflow_copy, "-n", "--quiet", "rules", "--cores", "2", timeout=300)
    out = r.stdout + r.stderr
    assert r.returncode == 0, out[-3000:]
    counts = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 2 and parts[1].isdigit():
            counts[parts[0]] = int(parts[1])
    assert counts.get("simulate", 0) == len(grid.jobs(check(load())))
    assert counts["total"] <= 380, counts  # 374: 180 simulations (hb, hb_paper, time: one chunk each)


# --------------------------------------------------------------------------
# the grid: deterministic, stable ids, chunks, designs
# --------------------------------------------------------------------------


def test_grid_points_are_the_cartesian_product_in_order():
    c = check(load())
    pts = grid.grid_points(c, "cubic_hardening")
    assert [p.index for p in pts] == list(range(9))
    d = models.defaults("cubic_hardening")
    knl = (0.5, 1.0, 2.0)
    assert [(p.coords["c"], p.coords["knl"]) for p in pts] == [
        (cc, kk) for cc in (1.5, 2.5, 4.0) for kk in knl
    ]  # first parameter slowest
    assert pts[8].params == {"c": 4.0 * d["c"], "knl": 2.0 * d["knl"]}
    assert pts[1].param_id == models.get_model("cubic_hardening", pts[1].params).param_id
    assert len({p.param_id for p in pts}) == 9


def test_grid_ids_are_stable_across_calls_and_configs():
    a = grid.grid_points(check(load()), "cubic_hardening+coulomb_friction")
    b = grid.grid_points(check(load()), "cubic_hardening+coulomb_friction")
    assert a == b
    # the same grid point gets the same param_id in another study
    c = check(load(_set("grid.models.cubic_hardening", {"c": [2.5], "knl": [1.0, 3.0]})))
    q = {p.param_id for p in grid.grid_points(c, "cubic_hardening")}
    full = {p.param_id for p in grid.grid_points(check(load()), "cubic_hardening")}
    assert q & full


def test_combination_inherits_the_grids_of_its_parts():
    c = check(load())
    # default study: the damping part's strength grid and c from grid.default
    spec = grid.grid_spec(c, "cubic_hardening+elasto_slip")
    assert spec == {"c": ("scale", (1.5, 2.5, 4.0)), "Nf": ("scale", (0.1, 0.3, 1.0))}
    c2 = check(load({"grid": {"combinations": "both"}}))
    assert grid.grid_spec(c2, "cubic_hardening+elasto_slip") == dict(spec, knl=("scale", (0.5, 1.0, 2.0)))
    c6 = check(load({"grid": {"combinations": "stiffness"}}))
    want = {"c": spec["c"], "knl": ("scale", (0.5, 1.0, 2.0))}
    assert grid.grid_spec(c6, "cubic_hardening+elasto_slip") == want
    # grid.combination_default applies to combinations only, over grid.default
    assert grid.grid_spec(c, "cubic_hardening")["c"] == ("scale", (1.5, 2.5, 4.0))
    c5 = check(load({"grid": {"combination_default": {"c": [3.0]}}}))
    assert grid.grid_spec(c5, "clearance+valanis")["c"] == ("scale", (3.0,))
    # an own entry takes precedence over the parts'
    c3 = check(load(_set("grid.models.cubic_hardening+elasto_slip", {"Nf": [1.0]})))
    assert grid.grid_spec(c3, "cubic_hardening+elasto_slip")["Nf"] == ("scale", (1.0,))
    # elasto-slip's stick stiffness is k1 alone but k1_es in a combination
    c4 = check(load({"grid": {"combinations": "both", "models": {"elasto_slip": {"k1": [1.0, 2.0]}}}}))
    assert "k1_es" in grid.grid_spec(c4, "piecewise_linear+elasto_slip")


def test_values_entries_are_absolute():
    c = check(load(_set("grid.models.saturation.k2", {"values": [0.0, 1000.0]})))
    pts = grid.grid_points(c, "saturation")
    assert sorted({p.params["k2"] for p in pts}) == [0.0, 1000.0]


def test_designs_precedence():
    # rule blind: the same designs for every model, no override exists
    c = check(load())
    assert grid.designs(c, "linear") == {"onset": (0.02, 0.08), "strong": (0.08, 0.4)}
    assert all(grid.designs(c, m) == grid.designs(c, "linear") for m in models.ALL_IDS)
    # rule reference: per-model overrides, a combination takes its stiffness part's before its damping part's
    ref = {
        "forces": {
            "rule": "reference",
            "designs": {"low": [0.05, 1.0], "high": [0.25, 5.0]},
            "models": {
                "coulomb_friction": {"low": [0.4, 5.0]},
                "cubic_softening": {"low": [0.02, 0.3]},
                "cubic_softening+coulomb_friction": {"low": [0.55, 0.8], "high": [0.6, 0.95]},
            },
        }
    }
    r = check(copy.deepcopy(ref))  # not merged over config.yaml: its designs are strengths
    assert grid.designs(r, "linear") == {"low": (0.05, 1.0), "high": (0.25, 5.0)}
    assert grid.designs(r, "coulomb_friction")["low"] == (0.4, 5.0)
    assert grid.designs(r, "cubic_softening+elasto_slip") == grid.designs(r, "cubic_softening")
    assert grid.designs(r, "cubic_softening+coulomb_friction") == {"low": (0.55, 0.8), "high": (0.6, 0.95)}
    assert grid.designs(r, "cubic_hardening+coulomb_friction") == grid.designs(r, "coulomb_friction")


def test_chunks_cover_the_grid_exactly_once():
    c = check(load({"chunk_size": {"hb": 5, "time": 4}}))
    mid = "cubic_hardening+quadratic_damping"
    pts = grid.study_points(c, mid)  # the grid's, then the test set's
    t = grid.table(c, mid)
    for method, cs in (("hb", 5), ("time", 4)):
        n = grid.n_chunks(c, mid, method)
        assert n == -(-len(pts) // cs) == t["chunks"][method]
        got = [p.index for ch in range(n) for p in grid.batch(t, method, ch).points]
        assert got == list(range(len(pts)))
    with pytest.raises(InputError, match="out of range"):
        grid.batch(t, "time", grid.n_chunks(c, mid, "time"))


def test_reference_rule_forces_are_multiples_of_p_ref():
    ref = {
        "grid": load()["grid"],
        "forces": {"rule": "reference", "designs": {"low": [0.4, 5.0], "high": [2.0, 20.0]}},
    }
    c = check(copy.deepcopy(ref))  # not merged over config.yaml: its designs are strengths
    b = grid.batch(grid.table(c, "coulomb_friction"), "time", 0)
    assert [d.name for d in b.designs] == ["low", "high"]
    low = b.designs[0]
    assert low.p_amp.shape == (len(b.points), 10)
    np.testing.assert_allclose(low.factors, np.tile(np.geomspace(0.4, 5.0, 10), (len(b.points), 1)))
    assert np.isnan(low.window["departure"]).all()  # no window figures under this rule
    # reference 'default': one p_ref for all points = HB force at u_ref of the defaults
    assert np.ptp(low.p_ref) == 0
    m = models.get_model("coulomb_friction")
    fc = models.defaults("coulomb_friction")["Fc"]
    # coulomb: p_ref = w c u_ref + 4 Fc/pi = 8 Fc/pi; the low design starts below 4 Fc/pi
    np.testing.assert_allclose(low.p_ref[0], 8 * fc / np.pi, rtol=1e-6)
    assert low.p_amp[0, 0] < 4 * fc / np.pi < low.p_amp[0, 2]
    assert m.u_ref > 0
    own = check({"grid": load()["grid"], "forces": dict(ref["forces"], reference="own")})
    b2 = grid.batch(grid.table(own, "coulomb_friction"), "time", 0)
    assert np.ptp(b2.designs[0].p_ref) > 0
    for d in b2.designs:  # p_amp = p_ref x factors, per grid point
        np.testing.assert_allclose(d.p_amp, d.p_ref[:, None] * d.factors, rtol=1e-15)


def test_simulation_job_takes_everything_from_the_grid_table(monkeypatch):
    """grid.batch and jobs.simulate_job use the table as read back from its JSON file:
    no reference force is recomputed; the forces are the table's p_amp, bit for bit."""
    from obsstudy.study import jobs

    c = check(load(quick()))
    t = json.loads(json.dumps(grid.table(c, "linear"), indent=1, sort_keys=True))  # as jobs.run_grid

    def no_hb(*_a, **_k):
        raise AssertionError("the simulation job recomputed a reference force")

    monkeypatch.setattr(grid, "reference_force", no_hb)
    assert set(t["designs"]) == set(c["forces"]["designs"])
    b = grid.batch(t, "hb", 0)
    assert [d.name for d in b.designs] == list(t["designs"])
    assert b.sweep_settings(1) == grid.sweep_settings(c, 1)
    df = jobs.simulate_job(t, "hb", 0)
    pos = {p["grid_point"]: i for i, p in enumerate(t["points"])}
    keys = zip(df["design"], df["grid_point"], df["level"])
    want = [t["designs"][d]["p_amp"][pos[g]][lv] for d, g, lv in keys]
    assert df["p_amp"].tolist() == want
    assert set(df["design"]) == set(t["designs"]) and len(set(df["grid_point"])) == len(t["points"])


def test_cubic_softening_forces_stay_below_the_fold():
    """Every softening grid point's top force is below its maximum HB phase-resonance force
    (the blind rule's fold clip, the same rule for every model)."""
    from obsstudy.physics import hb

    c = check(load())
    for mid in ("cubic_softening", "cubic_softening+quadratic_damping", "cubic_softening+coulomb_friction"):
        t = grid.table(c, mid)
        for ch in range(grid.n_chunks(c, mid, "time")):
            b = grid.batch(t, "time", ch)
            for i, p in enumerate(b.points):
                m = models.get_model(mid, p.params)
                A = np.geomspace(1e-3, 1.2, 2000) * m.u_ref
                p_max = np.nanmax(hb.phase_resonance(m, A, with_bias=True)["p_amp"])
                top = max(np.nanmax(d.p_amp[i]) for d in b.designs if np.isfinite(d.p_amp[i]).any())
                assert top < 0.99 * p_max, (mid, p.coords, top, p_max)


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
