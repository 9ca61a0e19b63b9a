"""Measured linearity plots: reading, validation, classification, CLI (obsstudy.learn.measured),
plus property-based tests of the CSV reader and of models.get_model."""

import io
import json
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from obsstudy.cli import main
from obsstudy.errors import InputError
from obsstudy.learn import classify as C
from obsstudy.learn import features as F
from obsstudy.learn import measured as Mz
from obsstudy.learn import measured_csv as Mc
from obsstudy.physics import models as M
from synthetic import synthetic_linearity

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "measured_cubic_hardening.csv"
IDS = [
    "linear",
    "cubic_hardening",
    "cubic_softening",
    "coulomb_friction",
    "quadratic_damping",
    "cubic_hardening+quadratic_damping",
]
TRAIN_LEVELS = [4, 7, 10]
CFG = {"candidates": ["extra_trees"], "folds": 3, "extra_trees": {"n_estimators": 30}}
KEYS = {
    "ranking",
    "stiffness",
    "damping",
    "method",
    "n_levels",
    "warnings",
    "technique",
    "measurements",
    "model_dir",
    "classifier",
}


# --------------------------------------------------------------------------
# fixtures and helpers
# --------------------------------------------------------------------------


def train_bundle(methods=("hb", "time")) -> C.ClassifierBundle:
    """A small classifier from closed-form linearity tables (no simulation, ~1 s)."""
    lin = synthetic_linearity(IDS, n_params=5, levels=10, seed=1, methods=methods)
    fe = F.build_features(lin, {"noise": [0.0, 0.01], "n_levels": TRAIN_LEVELS, "replicates": 1}, seed=2)
    return C.fit_evaluate(fe, CFG, seed=3)[1]


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    return C.save_model(train_bundle(), tmp_path_factory.mktemp("bundle") / "model")


def plot_of(model_id, method="time", levels=7, design="low") -> pd.DataFrame:
    """The default-parameter curve(s) of a synthetic table as a measured plot."""
    lin = synthetic_linearity([model_id], n_params=1, levels=levels, seed=0, methods=(method,))
    pts = F.curve_points(lin[lin["design"] == design])
    cols = ["p_amp", "u_amp", "f_res"] + (["sweep"] if method == "time" else [])
    return pts[cols].reset_index(drop=True)


def write(path: Path, df: pd.DataFrame) -> Path:
    df.to_csv(path, index=False)
    return path


def listing(d: Path) -> dict:
    return {str(p.relative_to(d)): p.stat().st_mtime_ns for p in d.rglob("*")}


def run(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "obsstudy.cli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd,
    )


# --------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------


def test_read_example_file():
    df = Mz.read_measured(EXAMPLE)
    assert list(df.columns) == ["p_amp", "u_amp", "f_res", "sweep"]
    assert df["sweep"].value_counts().to_dict() == {"up": 7, "down": 7}
    assert (df[["p_amp", "u_amp", "f_res"]] > 0).all().all()
    assert df.dtypes["p_amp"] == np.float64


def test_read_buffers_whitespace_bom_and_blank_lines():
    text = "\ufeff p_amp , u_amp,f_res\n\n1, 1e-3 ,10\n2,2e-3,10.1\n\n4,4e-3,10.2\n\n"
    for buf in (io.StringIO(text), io.BytesIO(text.encode())):
        df = Mz.read_measured(buf)
        assert list(df.columns) == ["p_amp", "u_amp", "f_res"]
        assert df["u_amp"].tolist() == [1e-3, 2e-3, 4e-3]
    # only one sweep direction: a single curve
    one = Mz.read_measured(io.StringIO("p_amp,u_amp,f_res,sweep\n1,1,1,up\n2,2,1,up\n3,3,1,up\n"))
    assert set(one["sweep"]) == {"up"}


# (CSV text, message fragment); None text = no such file
BAD = {
    "missing_file": (None, "no such file"),
    "zero_bytes": ("", "the file is empty (0 bytes)"),
    "blank_only": ("\n \n", "no header line"),
    "header_only": ("p_amp,u_amp,f_res\n", "no data rows after the header"),
    "misspelt": (
        "p_amp,u_ampl,f_res\n1,1,1\n2,2,1\n3,3,1\n",
        "unknown column 'u_ampl' (did you mean 'u_amp'?); allowed columns: "
        "p_amp [N], u_amp [m], f_res [Hz], sweep (optional: up|down)",
    ),
    "upper_case": (
        "P_AMP,u_amp,f_res\n1,1,1\n2,2,1\n3,3,1\n",
        "unknown column 'P_AMP' (did you mean 'p_amp'?)",
    ),
    "extra_column": (
        "p_amp,u_amp,f_res,temperature\n1,1,1,20\n2,2,1,20\n3,3,1,20\n",
        "unknown column 'temperature'; allowed columns: p_amp [N]",
    ),
    "missing_column": (
        "p_amp,u_amp\n1,1\n2,2\n3,3\n",
        "missing column 'f_res' (resonance frequency [Hz]); allowed columns",
    ),
    "duplicate_column": (
        "p_amp,u_amp,u_amp,f_res\n1,1,1,1\n2,2,2,1\n3,3,3,1\n",
        "column 'u_amp' appears twice",
    ),
    "unnamed_column": ("p_amp,u_amp,f_res,\n1,1,1,\n2,2,1,\n3,3,1,\n", "column 4 of the header has no name"),
    "not_a_number": (
        "p_amp,u_amp,f_res\n1,1,1\n2,abc,1\n3,3,1\n",
        "column 'u_amp', data row 2 (line 3): 'abc' is not a number; allowed: a finite number > 0 [m]",
    ),
    "nan": (
        "p_amp,u_amp,f_res\n1,1,1\n2,2,nan\n3,3,1\n",
        "column 'f_res', data row 2 (line 3): 'nan' is not finite (NaN or infinite); "
        "allowed: a finite number > 0 [Hz]",
    ),
    "inf": (
        "p_amp,u_amp,f_res\ninf,1,1\n2,2,1\n3,3,1\n",
        "column 'p_amp', data row 1 (line 2): 'inf' is not finite",
    ),
    "overflow": ("p_amp,u_amp,f_res\n1e999,1,1\n2,2,1\n3,3,1\n", "'1e999' is not finite"),
    "negative_force": (
        "p_amp,u_amp,f_res\n-1,1,1\n2,2,1\n3,3,1\n",
        "column 'p_amp', data row 1 (line 2): -1 is not > 0; allowed: a finite number > 0 [N]",
    ),
    "zero_amplitude": (
        "p_amp,u_amp,f_res\n1,0,1\n2,2,1\n3,3,1\n",
        "column 'u_amp', data row 1 (line 2): 0 is not > 0",
    ),
    "zero_frequency": (
        "p_amp,u_amp,f_res\n1,1,1\n2,2,1\n3,3,0\n",
        "column 'f_res', data row 3 (line 4): 0 is not > 0",
    ),
    "empty_value": (
        "p_amp,u_amp,f_res\n1,1,1\n2,,1\n3,3,1\n",
        "column 'u_amp', data row 2 (line 3): empty value",
    ),
    "too_few_levels": (
        "p_amp,u_amp,f_res\n1,1,1\n2,2,1\n",
        "the plot has 2 force levels; at least 3 are needed",
    ),
    "too_few_per_sweep": (
        "p_amp,u_amp,f_res,sweep\n1,1,1,up\n2,2,1,up\n3,3,1,up\n1,1,1,down\n2,2,1,down\n",
        "sweep 'down' has 2 force levels",
    ),
    "duplicate_force": (
        "p_amp,u_amp,f_res\n1,1,1\n2,2,1\n1,3,1\n",
        "column 'p_amp': data row 1 (line 2) and data row 3 (line 4) of the plot "
        "have the same force 1 N; allowed: one row per force level",
    ),
    "duplicate_force_in_sweep": (
        "p_amp,u_amp,f_res,sweep\n1,1,1,up\n2,2,1,up\n3,3,1,up\n1,1,1,down\n2,2,1,down\n2,3,1,down\n",
        "of sweep 'down' have the same force 2 N",
    ),
    "unknown_sweep": (
        "p_amp,u_amp,f_res,sweep\n1,1,1,up\n2,2,1,sideways\n3,3,1,up\n",
        "column 'sweep', data row 2 (line 3): 'sideways' is not a sweep direction; allowed: 'up', 'down'",
    ),
    "empty_sweep": (
        "p_amp,u_amp,f_res,sweep\n1,1,1,up\n2,2,1,\n3,3,1,up\n",
        "column 'sweep', data row 2 (line 3): '' is not a sweep direction",
    ),
    "field_count": (
        "p_amp,u_amp,f_res\n1,1,1\n2,2,1,7\n3,3,1\n",
        "line 3 (data row 2) has 4 fields, the header has 3 ('p_amp,u_amp,f_res')",
    ),
    "bad_quote": ('p_amp,u_amp,f_res\n1,1,1\n2,"2"x,1\n3,3,1\n', "line 3: not valid CSV"),
    "not_utf8": (b"p_amp,u_amp,f_res\n1,1,1\n\xff\xfe,2,1\n3,3,1\n", "not UTF-8 text"),
}


def _make(tmp_path: Path, text) -> Path:
    f = tmp_path / "plot.csv"
    if text is None:
        return tmp_path / "missing.csv"
    if isinstance(text, bytes):
        f.write_bytes(text)
    else:
        f.write_text(text)
    return f


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_plot_read_measured(tmp_path, case):
    text, msg = BAD[case]
    f = _make(tmp_path, text)
    with pytest.raises(Mz.MeasuredInputError) as exc:
        Mz.read_measured(f)
    assert msg in str(exc.value)
    assert str(exc.value).startswith(f"measured plot {f}: ")
    assert "\n" not in str(exc.value)
    assert isinstance(exc.value, InputError)


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_plot_cli_exit_2_writes_nothing(tmp_path, monkeypatch, capsys, model_dir, case):
    text, msg = BAD[case]
    work = tmp_path / "work"
    work.mkdir()
    f = _make(work, text)
    monkeypatch.chdir(work)
    before = listing(work)
    for extra in ([], ["--json"]):
        rc = main(["classify", f.name, "--model-dir", str(model_dir), *extra])
        out, err = capsys.readouterr()
        assert rc == 2
        assert out == ""
        assert err.startswith("obsstudy: error: measured plot ") and err.count("\n") == 1
        assert msg in err
    assert listing(work) == before


def test_directory_as_plot(tmp_path):
    with pytest.raises(Mz.MeasuredInputError, match="is a directory, expected a CSV file"):
        Mz.read_measured(tmp_path)


def test_dataframe_input_is_validated(model_dir):
    df = plot_of("linear", "hb")
    bad = df.copy()
    bad.loc[1, "u_amp"] = np.nan
    with pytest.raises(
        Mz.MeasuredInputError, match=r"<DataFrame>: column 'u_amp', data row 2: nan is not finite"
    ):
        Mz.classify_measured(bad, model_dir)
    with pytest.raises(Mz.MeasuredInputError, match="unknown column 'level'"):
        Mz.classify_measured(df.assign(level=1), model_dir)
    with pytest.raises(Mz.MeasuredInputError, match="data row 3: 'x' is not a number"):
        Mz.validate_measured(df.astype(object).assign(p_amp=[1, 2, "x"] + [4] * (len(df) - 3)))
    with pytest.raises(Mz.MeasuredInputError, match="expected a pandas DataFrame"):
        Mz.validate_measured([1, 2, 3])


# --------------------------------------------------------------------------
# features are the study's
# --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "model_id,method",
    [
        ("cubic_hardening", "time"),
        ("quadratic_damping", "time"),
        ("cubic_softening", "hb"),
        ("coulomb_friction", "hb"),
    ],
)
def test_features_equal_build_features(model_id, method):
    lin = synthetic_linearity([model_id], n_params=1, levels=8, seed=0, methods=(method,))
    lin = lin[lin["design"] == "low"]
    ref = F.build_features(lin, {"noise": [0.0], "n_levels": [8]}, seed=0)
    plot = plot_of(model_id, method, levels=8)
    got = Mz.measured_features(plot)
    assert len(got) == len(ref)
    ref = ref.set_index(ref["sweep"].replace("phase_resonance", "curve"))
    for _, r in got.iterrows():
        e = ref.loc[r["sweep"]]
        assert r["n_levels"] == e["n_valid"] and e["n_valid"] >= 3
        assert r["p_span"] == pytest.approx(e["p_span"], rel=1e-12)
        for k in F.FEATURES:
            assert r[k] == pytest.approx(e[k], rel=1e-9, abs=1e-12), k


def test_build_features_p_span_is_not_a_feature():
    lin = synthetic_linearity(["linear", "coulomb_friction"], n_params=1, levels=10, seed=0)
    fe = F.build_features(lin, {"noise": [0.0, 0.02], "n_levels": [4, 10]}, seed=0)
    assert "p_span" in fe and "p_span" not in F.feature_columns(fe)
    lin_rows = F.usable(fe[(fe["model"] == "linear") & (fe["noise"] == 0)])
    span = lin_rows["design"].map({"low": np.log10(2.0 / 0.2), "high": np.log10(20.0 / 1.0)})
    np.testing.assert_allclose(lin_rows["p_span"], span, rtol=1e-12)  # the designs' hi/lo
    assert fe.loc[fe["exclude_reason"] != "", "p_span"].isna().all()
    assert F.force_span([1.0, 10.0, np.nan, 100.0], [1, 1, 1, 1], [1, 1, 1, 1]).tolist() == [2.0]
    assert np.isnan(F.force_span([1.0, 10.0], [1, 1], [1, 1])[0])


def test_jump_criterion_amplitude_and_frequency():
    """jumps.up_down_jump, the one criterion of simulated (flag_jumps) and measured plots."""
    from obsstudy.jumps import JUMP_U_TOL, ZETA_UNKNOWN, up_down_jump

    assert JUMP_U_TOL == 0.05
    # |du| / max(u): 0, 4 %, 6 %, NaN (missing level: never a jump)
    got = up_down_jump([1.0, 1.0, 1.0, np.nan], [1.0, 0.96, 0.94, 1.0], JUMP_U_TOL)
    assert got.tolist() == [False, False, True, False]
    # frequency: |df| / (zeta f_mean) = 0.05/(0.01*10.025) = 0.50 and 0.2/(0.01*10.1) = 1.98 against 1
    u = np.ones(2)
    assert up_down_jump(u, u, 0.05, [10.0, 10.0], [10.05, 10.2], [0.01, 0.01], 1.0).tolist() == [False, True]
    # unknown zeta: ZETA_UNKNOWN = 1e-3, so 0.005/(1e-3*10.0025) = 0.50 and 0.011/(1e-3*10.0055) = 1.10
    assert ZETA_UNKNOWN == 1e-3
    got = up_down_jump(u, u, 0.05, [10.0, 10.0], [10.005, 10.011], [np.nan, np.nan], 1.0)
    assert got.tolist() == [False, True]


def test_up_down_pairing_and_jump_flags():
    p = np.array([1.0, 2.0, 4.0, 8.0])
    assert Mz.pair_levels(p, p[::-1] * 1.02).tolist() == [3, 2, 1, 0]
    assert Mz.pair_levels(p, [1.0, 2.5, 8.0]).tolist() == [0, -1, -1, 2]
    up = pd.DataFrame({"p_amp": p, "u_amp": [1.0, 2.0, 4.0, 8.0], "f_res": 10.0, "sweep": "up"})
    down = up.assign(sweep="down", u_amp=[1.0, 2.0, 3.0, 4.0])
    fe = Mz.measured_features(pd.concat([up, down], ignore_index=True)).set_index("sweep")
    # levels 3 and 4 differ by 25 % and 50 % > jump_u_tol = 5 %
    assert fe.loc["up", "feat_ud_jump"] == pytest.approx(0.5)
    assert fe.loc["down", "feat_ud_du"] == pytest.approx(0.5)
    alone = Mz.measured_features(pd.concat([up, down]), with_partner=False)
    assert (alone[["feat_ud_jump", "feat_ud_df", "feat_ud_du"]] == 0).all().all()


# --------------------------------------------------------------------------
# classification
# --------------------------------------------------------------------------


def _check_result(res, model_dir, labels):
    assert set(res) == KEYS
    json.dumps(res)
    probs = [r["probability"] for r in res["ranking"]]
    assert probs == sorted(probs, reverse=True)
    assert all(0.0 <= p <= 1.0 for p in probs)
    assert {r["model"] for r in res["ranking"]} <= set(labels)
    for level, k in (("stiffness", 0), ("damping", 1)):
        fam = res[level]["probabilities"]
        assert sum(fam.values()) == pytest.approx(1.0, abs=1e-9)
        assert res[level]["verdict"] == max(fam, key=fam.get)
        assert set(fam) == {C.families(l)[k] for l in labels}
    assert res["model_dir"] == str(model_dir)
    assert res["classifier"] == "extra_trees"
    assert res["technique"] == "plot" and res["measurements"] == ["plot"]


def test_classify_structure_and_probabilities(model_dir):
    labels = C.load_model(model_dir).methods["time"].labels
    res = Mz.classify_measured(plot_of("cubic_hardening"), model_dir, top=3)
    _check_result(res, model_dir, labels)
    assert len(res["ranking"]) == 3 and res["method"] == "time" and res["n_levels"] == 7
    full = Mz.classify_measured(plot_of("cubic_hardening"), model_dir, top=1000)
    assert [r["model"] for r in full["ranking"]][:3] == [r["model"] for r in res["ranking"]]
    assert len(full["ranking"]) == len(labels)
    assert sum(r["probability"] for r in full["ranking"]) == pytest.approx(1.0, abs=1e-9)
    # family probability = sum of its labels' probabilities
    for level, k in (("stiffness", 0), ("damping", 1)):
        for fam, p in full[level]["probabilities"].items():
            s = sum(r["probability"] for r in full["ranking"] if C.families(r["model"])[k] == fam)
            assert p == pytest.approx(s, abs=1e-12)


@pytest.mark.parametrize("model_id", ["cubic_hardening", "coulomb_friction", "linear"])
def test_training_curve_is_recognised(model_dir, model_id):
    res = Mz.classify_measured(plot_of(model_id, "hb", levels=10), model_dir)
    assert res["method"] == "hb"
    assert res["ranking"][0]["model"] == model_id
    assert res["stiffness"]["verdict"] == C.families(model_id)[0]
    assert res["damping"]["verdict"] == C.families(model_id)[1]


def test_method_choice(model_dir):
    both = plot_of("cubic_softening")
    assert Mz.classify_measured(both, model_dir)["method"] == "time"
    assert Mz.classify_measured(both, model_dir, method="hb")["method"] == "hb"
    up = both[both["sweep"] == "up"]
    assert Mz.classify_measured(up, model_dir)["method"] == "hb"
    forced = Mz.classify_measured(up, model_dir, method="time")
    assert forced["method"] == "time"
    assert any("one sweep only" in w for w in forced["warnings"])
    with pytest.raises(Mz.MeasuredInputError, match="method must be one of auto, hb, hb_paper, time"):
        Mz.classify_measured(both, model_dir, method="fft")
    for top in (0, -1, 2.5, True):
        with pytest.raises(Mz.MeasuredInputError, match="top must be an integer >= 1"):
            Mz.classify_measured(both, model_dir, top=top)


def test_bundle_without_the_method(tmp_path, monkeypatch, capsys):
    d = C.save_model(train_bundle(methods=("hb",)), tmp_path / "hbonly")
    with pytest.raises(Mz.MeasuredInputError, match=r"has no 'time' method \(it has: hb\)"):
        Mz.classify_measured(plot_of("linear"), d)
    f = write(tmp_path / "p.csv", plot_of("linear"))
    assert main(["classify", str(f), "--model-dir", str(d), "--method", "time"]) == 2
    assert "has no 'time' method" in capsys.readouterr().err
    assert main(["classify", str(f), "--model-dir", str(d), "--json"]) == 2  # auto -> time
    assert main(["classify", str(f), "--model-dir", str(d), "--method", "hb", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["method"] == "hb"


def test_warning_too_few_levels(model_dir):
    res = Mz.classify_measured(plot_of("cubic_hardening", "hb", levels=3), model_dir)
    assert res["n_levels"] == 3
    w = [x for x in res["warnings"] if "force levels" in x]
    assert w == [
        "The plot has 3 force levels, fewer than the classifier was trained on (at "
        "least 4; trained on 4, 7, 10 levels): the probabilities are less reliable."
    ]
    ok = Mz.classify_measured(plot_of("cubic_hardening", "hb", levels=7), model_dir)
    assert not [x for x in ok["warnings"] if "force levels" in x]


def test_warning_far_out_of_range_plot(model_dir):
    p = np.geomspace(1e-3, 1e3, 6)  # 6 decades; amplitude ~ p^3; frequency halves
    plot = pd.DataFrame({"p_amp": p, "u_amp": p**3, "f_res": np.geomspace(20, 10, 6)})
    res = Mz.classify_measured(plot, model_dir)
    text = " ".join(res["warnings"])
    assert (
        "The force span log10(p_max/p_min) of the plot (6.00 decades) is outside the training range" in text
    )
    assert "log-log slope of the amplitude against the force (feat_u_logslope = 3)" in text
    assert all(w.endswith(".") and "\n" not in w for w in res["warnings"])
    assert len(res["ranking"]) == 5  # still classified


def test_warning_unpaired_sweeps(model_dir):
    plot = plot_of("cubic_hardening")
    down = plot["sweep"] == "down"
    shifted = plot.assign(p_amp=np.where(down, plot["p_amp"] * 1.3, plot["p_amp"]))
    res = Mz.classify_measured(shifted, model_dir)
    assert any(
        w.startswith("No force level of the up sweep pairs with one of the down sweep (forces within 10 %)")
        for w in res["warnings"]
    )
    half = plot.assign(p_amp=np.where(down & (plot.index % 2 == 0), plot["p_amp"] * 1.3, plot["p_amp"]))
    res = Mz.classify_measured(half, model_dir)
    assert any(w.startswith("Only 3 force levels of the up and down sweeps pair up") for w in res["warnings"])
    assert not [w for w in Mz.classify_measured(plot, model_dir)["warnings"] if "pair" in w]


def test_feature_words_cover_every_feature():
    from obsstudy.learn import techniques

    assert set(Mz.FEATURE_WORDS) == set(F.FEATURES)
    assert set(techniques.FEATURE_WORDS) == set(techniques.all_features())


def test_training_summary_in_model_json(model_dir):
    meta = json.loads((model_dir / "model.json").read_text())
    assert meta["format"] == C.FORMAT_VERSION == 2
    for m in ("hb", "time"):
        tr = meta["methods"][m]["training"]
        assert tr["quantiles"] == [0.005, 0.995]
        assert tr["n_levels"] == TRAIN_LEVELS and tr["noise"] == [0.0, 0.01]
        assert 0 < tr["p_span"]["min"] < tr["p_span"]["max"]
        assert set(tr["features"]) == set(F.FEATURES)
        for st_ in tr["features"].values():
            assert st_["min"] <= st_["q_lo"] <= st_["q_hi"] <= st_["max"]
    assert C.load_model(model_dir).methods["hb"].training == meta["methods"]["hb"]["training"]


def test_example_file_is_classified(model_dir):
    res = Mz.classify_measured(EXAMPLE, model_dir)
    _check_result(res, model_dir, C.load_model(model_dir).methods["time"].labels)
    assert res["method"] == "time" and res["n_levels"] == 7


# --------------------------------------------------------------------------
# command line
# --------------------------------------------------------------------------


def test_cli_json_is_one_object(tmp_path, model_dir):
    r = run("classify", EXAMPLE, "--model-dir", model_dir, "--json", "--top", "2", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.count("\n") == 1 and r.stdout.endswith("}\n")
    res = json.loads(r.stdout)
    assert set(res) == KEYS and len(res["ranking"]) == 2
    assert list(tmp_path.iterdir()) == []


def test_cli_text_output(capsys, model_dir):
    assert main(["classify", str(EXAMPLE), "--model-dir", str(model_dir)]) == 0
    out = capsys.readouterr().out
    res = Mz.classify_measured(EXAMPLE, model_dir)
    assert f"measured plot: {EXAMPLE}" in out
    assert f"technique: plot (plot only), classifier {model_dir}\n" in out
    assert f"method: time ({res['classifier']}); 7 force levels\n" in out
    assert "rank  model" in out and "probability" in out
    assert f"   1  {res['ranking'][0]['model']}" in out
    assert f"stiffness family:  {res['stiffness']['verdict']} (" in out
    assert f"damping family:    {res['damping']['verdict']} (" in out
    assert "warnings:" in out


def test_cli_bad_options(tmp_path, capsys, model_dir):
    f = write(tmp_path / "p.csv", plot_of("linear"))
    assert main(["classify", str(f), "--model-dir", str(model_dir), "--top", "0"]) == 2
    assert capsys.readouterr().err == "obsstudy: error: top must be an integer >= 1, got 0\n"
    r = run("classify", f, "--model-dir", model_dir, "--method", "fft")
    assert r.returncode == 2 and "obsstudy: error: argument --method: invalid choice" in r.stderr
    assert r.stdout == ""


def _copy_bundle(src: Path, dst: Path) -> Path:
    dst.mkdir()
    for p in src.iterdir():
        (dst / p.name).write_bytes(p.read_bytes())
    return dst


@pytest.mark.parametrize(
    "case,msg",
    [
        (
            "missing",
            "does not exist; train one with the study (snakemake -j2 results/model) or pass --model-dir DIR",
        ),
        ("no_model_json", "has no model.json"),
        ("not_a_dir", "is not a directory"),
        ("format", "was saved with bundle format 1 (this obsstudy reads 2)"),
        ("sklearn", "was saved with scikit-learn 0.1.0"),
        ("feature_version", "feature definitions version 0"),
        ("corrupt", "model.json is not valid JSON"),
        ("not_object", "model.json does not describe a classifier"),
        ("no_joblib", "is incomplete"),
    ],
)
def test_unusable_classifier_directory(tmp_path, monkeypatch, capsys, model_dir, case, msg):
    f = write(tmp_path / "p.csv", plot_of("linear"))
    d = tmp_path / "model"
    if case == "no_model_json":
        d.mkdir()
    elif case == "not_a_dir":
        d.write_text("x")
    elif case != "missing":
        _copy_bundle(model_dir, d)
        meta = json.loads((d / "model.json").read_text())
        if case == "format":
            meta["format"] = 1
        elif case == "sklearn":
            meta["versions"]["scikit-learn"] = "0.1.0"
        elif case == "feature_version":
            meta["versions"]["feature_version"] = 0
        (d / "model.json").write_text(json.dumps(meta))
        if case == "corrupt":
            (d / "model.json").write_text("{not json")
        if case == "not_object":
            (d / "model.json").write_text("[1, 2]")
        if case == "no_joblib":
            (d / "time.joblib").unlink()
    monkeypatch.chdir(tmp_path)
    before = listing(tmp_path)
    with pytest.raises(Mz.MeasuredInputError, match="classifier"):
        Mz.classify_measured(f, d)
    assert main(["classify", str(f), "--model-dir", str(d), "--json"]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.startswith("obsstudy: error: ") and err.count("\n") == 1
    assert msg in err and str(d) in err
    assert listing(tmp_path) == before


# --------------------------------------------------------------------------
# property-based: the reader never fails with anything but MeasuredInputError
# --------------------------------------------------------------------------

#: hypothesis settings: no example database (nothing written), no deadline
PROP = dict(deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
COLS = ["p_amp", "u_amp", "f_res", "sweep"]
TOKENS = [
    "nan",
    "NaN",
    "inf",
    "-inf",
    "-1",
    "0",
    "-0",
    "",
    " ",
    "abc",
    "1e999",
    "1e-320",
    "1",
    "2.5",
    "3",
    ".5",
    "1e3",
    "+4",
    "1_0",
    "0x10",
    "１",
    "é",
    "∞",
    "up",
    "down",
    "UP",
    '"',
    '"1"',
    "'",
    ";",
    "\t",
    "\x00",
    "\r",
    "1,5",
    "\n",
]
cells = st.one_of(
    st.sampled_from(TOKENS),
    st.text(max_size=4),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.floats(min_value=1e-6, max_value=1e6).map(str),
)
names = st.one_of(
    st.sampled_from(COLS + ["P_AMP", "u_ampl", "freq", "", " sweep", "level"]), st.text(max_size=6)
)


@st.composite
def csv_text(draw):
    if draw(st.booleans()) and draw(st.booleans()):
        return draw(st.text(max_size=60))
    header = draw(st.lists(names, min_size=0, max_size=5))
    if draw(st.booleans()):
        header = draw(st.permutations(COLS[:3] + draw(st.sampled_from([[], ["sweep"]]))))
    ncol = len(header)
    rows = draw(st.lists(st.lists(cells, min_size=max(ncol - 1, 0), max_size=ncol + 1), max_size=8))
    sep = draw(st.sampled_from(["\n", "\r\n"]))
    return sep.join([",".join(header)] + [",".join(r) for r in rows]) + draw(
        st.sampled_from(["", sep, sep + sep])
    )


@st.composite
def valid_like_text(draw):
    """Mostly well-formed plots with a few poisoned cells."""
    n = draw(st.integers(0, 8))
    sweep = draw(st.booleans())
    header = COLS if sweep else COLS[:3]
    rows = []
    for i in range(n):
        row = [f"{(i + 1) * 1.5:g}" if draw(st.integers(0, 19)) else draw(cells) for _ in range(3)]
        if sweep:
            row.append(draw(st.sampled_from(["up", "down", "up ", "down", "Down", ""])))
        rows.append(",".join(row))
    return "\n".join([",".join(header)] + rows) + "\n"


def _valid_frame(df: pd.DataFrame):
    assert set(df.columns) <= set(COLS) | set(Mc.OPTIONAL_COLUMNS)
    assert {"p_amp", "u_amp", "f_res"} <= set(df.columns)
    v = df[["p_amp", "u_amp", "f_res"]].to_numpy(np.float64)
    assert np.isfinite(v).all() and (v > 0).all()
    groups = df.groupby("sweep") if "sweep" in df else [(None, df)]
    for _, g in groups:
        assert len(g) >= F.MIN_LEVELS and g["p_amp"].is_unique
    if "sweep" in df:
        assert set(df["sweep"]) <= {"up", "down"}


def _read_property(text):
    try:
        df = Mz.read_measured(io.StringIO(text))
    except Mz.MeasuredInputError as exc:
        assert str(exc).startswith("measured plot <buffer>: ") and "\n" not in str(exc)
        return
    _valid_frame(df)


@settings(max_examples=200, **PROP)
@given(csv_text())
def test_property_random_csv_text(text):
    _read_property(text)


@settings(max_examples=200, **PROP)
@given(valid_like_text())
def test_property_nearly_valid_csv(text):
    _read_property(text)


@settings(max_examples=100, **PROP)
@given(st.binary(max_size=80))
def test_property_random_bytes(raw):
    try:
        df = Mz.read_measured(io.BytesIO(raw))
    except Mz.MeasuredInputError:
        return
    _valid_frame(df)


# --------------------------------------------------------------------------
# property-based: models.get_model never fails with anything but ModelError
# --------------------------------------------------------------------------

PARAM_NAMES = sorted({p.name for mid in M.ALL_IDS for p in M.definition(mid).params})
plain_values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-1e308, 1e308),
    st.sampled_from([0.0, -0.0, 1e-320, 5e-324, 1e308, -1e308, 1e300, float("nan")]),
    st.integers(-(10**6), 10**6),
    st.none(),
    st.booleans(),
    st.text(max_size=5),
    st.sampled_from(["nan", "1e3", "-1", "inf", "knl"]),
    st.decimals(allow_nan=True),
    st.fractions(max_denominator=1000),
    st.complex_numbers(),
    st.lists(st.floats(), max_size=2),
    st.dictionaries(st.text(max_size=2), st.integers(), max_size=1),
    st.builds(np.float64, st.floats()),
    st.builds(np.array, st.lists(st.floats(), max_size=2)),
)
# integers and fractions beyond the float range (float() raises OverflowError)
huge_values = st.one_of(
    st.integers(min_value=10**309, max_value=10**400),
    st.integers(min_value=10**309).map(lambda n: Fraction(-n, 7)),
)


def _case(values):
    @st.composite
    def case(draw):
        mid = draw(
            st.one_of(
                st.sampled_from(M.ALL_IDS),
                st.sampled_from(M.ALL_IDS).map(lambda s: s[:-1] + "x"),
                st.text(max_size=12),
            )
        )
        own = [p.name for p in M.definition(mid).params] if mid in M.ALL_IDS else []
        keys = st.one_of(
            st.sampled_from(own or PARAM_NAMES),
            st.sampled_from(PARAM_NAMES),
            st.sampled_from(own or PARAM_NAMES).map(lambda s: s.upper() + "_"),
            st.text(max_size=6),
            st.integers(0, 3),
        )
        return mid, draw(st.dictionaries(keys, values, max_size=4))

    return case()


def _get_model_property(case):
    mid, params = case
    try:
        model = M.get_model(mid, params)
    except (M.ModelError, InputError):
        return
    assert isinstance(model, M.Model) and model.id == mid
    assert all(np.isfinite(v) for v in model.params.values())


@settings(max_examples=200, **PROP)
@given(_case(plain_values))
def test_property_get_model_random_overrides(case):
    _get_model_property(case)


@st.composite
def _huge_case(draw):
    mid = draw(st.sampled_from(M.ALL_IDS))
    names = [p.name for p in M.definition(mid).params]
    return mid, draw(
        st.dictionaries(st.sampled_from(names), st.one_of(plain_values, huge_values), min_size=1, max_size=3)
    )


@settings(max_examples=100, **PROP)
@given(_huge_case())
def test_property_get_model_huge_numbers(case):
    _get_model_property(case)


@pytest.mark.parametrize("value", [10**400, Fraction(10**400, 3)], ids=["int", "fraction"])
def test_get_model_value_beyond_float_range(value):
    with pytest.raises(M.ModelError, match="knl"):
        M.get_model("cubic_hardening", {"knl": value})
