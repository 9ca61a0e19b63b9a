"""Measured plots with measurements beyond the linearity plot (issue 12 item 5):
optional CSV columns u_mean, h2, h3, h2_phase, h3_phase, fs_u, fs_v, fs_r, their
validation, the features (equal to build_features' at noise 0), the choice of the
technique and of its classifier (results/techniques/<technique>/model beside
results/model). No study run: the classifiers are fitted on closed-form tables."""

import io
import json
import re

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from obsstudy.cli import main
from obsstudy.learn import classify as C
from obsstudy.learn import features as F
from obsstudy.learn import measured as Mz
from obsstudy.learn import measured_csv as Mc
from obsstudy.learn import techniques
from obsstudy.physics import models as M
from synthetic import synthetic_linearity
from test_measured import IDS  # the same labels

# the combination's parameter sets are distinct curves: the held-out groups of the
# cross-validation (every other label's normalised curves coincide, one group each)

CFG = {"candidates": ["extra_trees"], "folds": 3, "extra_trees": {"n_estimators": 30}}
LEVELS = 8
#: points of the synthetic force-state snapshots
NPTS = 16
PHI = 2 * np.pi * np.arange(NPTS) / NPTS
#: sign of the cubic term (harmonic phase) per model
KNL = {"cubic_hardening": 1.0, "cubic_softening": -1.0}
GROUP_COLS = Mc.GROUP_COLUMNS


# --------------------------------------------------------------------------
# synthetic measurements and classifiers
# --------------------------------------------------------------------------


def with_measurements(lin: pd.DataFrame) -> pd.DataFrame:
    """``lin`` with deterministic measurement columns: an offset on every ok row; on the
    time rows harmonics (a cubic's 3rd harmonic grows with the level, its sign sets the
    phase) and force-state snapshots of a harmonic cycle u = A sin, v = A w cos through
    the model's own forces r = f_s(u) + f_d(v)."""
    lin = lin.copy()
    t = (lin["method"] == "time").to_numpy()
    ok = np.isfinite(lin["u_amp"].to_numpy(float))
    lev = lin["level"].to_numpy(float)
    s = lin["model"].map(KNL).fillna(0.0).to_numpy(float)
    u = lin["u_amp"].to_numpy(float)
    lin["u_mean"] = np.where(ok, u * (0.002 + 0.01 * np.abs(s) * lev / LEVELS), np.nan)
    lin["h2"] = np.where(t & ok, 1e-4 * (1 + lev / LEVELS), np.nan)
    lin["h3"] = np.where(t & ok, 0.02 * np.abs(s) * (lev + 1) / LEVELS + 1e-4, np.nan)
    lin["h2_phase"] = np.where(t & ok, 0.5, np.nan)
    lin["h3_phase"] = np.where(t & ok, np.where(s < 0, np.pi, 0.0), np.nan)
    fs = {c: [None] * len(lin) for c in F.FS_COLUMNS}
    for i, r in enumerate(lin.itertuples(index=False)):
        if not (t[i] and ok[i]):
            continue
        model = M.get_model(r.model, json.loads(r.params))
        A, w = r.u_amp, 2 * np.pi * r.f_res
        uu, vv = A * np.sin(PHI - 0.3), A * w * np.cos(PHI - 0.3)
        for c, a in zip(F.FS_COLUMNS, (uu, vv, model.f_s(uu) + model.f_d(vv)), strict=True):
            fs[c][i] = a
    for c, v in fs.items():
        col = np.empty(len(v), object)
        col[:] = v
        lin[c] = col
    return lin


@pytest.fixture(scope="module")
def lin():
    return with_measurements(synthetic_linearity(IDS, n_params=4, levels=LEVELS, seed=1))


@pytest.fixture(scope="module")
def results(lin, tmp_path_factory):
    """A study-like results/ directory: results/model (plot) and results/techniques/<t>/model."""
    root = tmp_path_factory.mktemp("study") / "results"
    fe = F.build_features(lin, {"noise": [0.0, 0.01], "n_levels": [4, LEVELS], "replicates": 1}, seed=2)
    for t in techniques.TECHNIQUES:
        _, bundle = C.fit_evaluate(fe, CFG, seed=3, technique=t)
        assert bundle.technique == t
        C.save_model(bundle, Mz.technique_model_dir(root / "model", t))
    return root


def one_experiment(lin, model_id, method, design="low") -> pd.DataFrame:
    """The rows of the default parameter set of ``model_id`` in one design and method."""
    m = (lin["model"] == model_id) & (lin["grid_point"] == 0) & (lin["design"] == design)
    return lin[m & (lin["method"] == method)]


def curve_rows(lin, model_id, method, design="low") -> pd.DataFrame:
    """The default-parameter curve(s) of ``model_id`` as measured rows (up, then down)."""
    one = one_experiment(lin, model_id, method, design)
    pts = F.curve_points(one)
    pts = pts.sort_values(["sweep", "p_amp"], ascending=[False, True], kind="mergesort")
    return pts.reset_index(drop=True)


def measured(
    lin, model_id="cubic_hardening", method="time", groups=(), fs_ends_only=False, design="low"
) -> pd.DataFrame:
    """A measured plot (DataFrame of CSV cells as text) with the columns of ``groups``."""
    pts = curve_rows(lin, model_id, method, design)
    cols = ["p_amp", "u_amp", "f_res"] + (["sweep"] if method == "time" else [])
    cols += [c for g in groups for c in GROUP_COLS[g]]
    out = pd.DataFrame(
        {c: pts[c].map(num) if c != "sweep" else pts[c] for c in cols if c not in F.FS_COLUMNS}
    )
    for c in F.FS_COLUMNS if "force_state" in groups else ():
        cells = [" ".join(map(num, a)) for a in pts[c]]
        if fs_ends_only:
            for _, g in pts.groupby("sweep"):
                for i in g.index:
                    if i not in (g["p_amp"].idxmin(), g["p_amp"].idxmax()):
                        cells[i] = ""
        out[c] = cells
    return out[cols]


def num(x) -> str:
    """A float as CSV text that reads back exactly."""
    return repr(float(x))


def write(path, df: pd.DataFrame):
    df.to_csv(path, index=False)
    return path


def listing(d):
    return {str(p.relative_to(d)): p.stat().st_mtime_ns for p in d.rglob("*")}


# --------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------


def test_read_optional_columns(lin, tmp_path):
    df = measured(lin, groups=("offset", "harmonics", "force_state"), fs_ends_only=True)
    got = Mc.read_measured(write(tmp_path / "m.csv", df))
    assert list(got.columns) == list(df.columns)
    for c in ("u_mean", "h2", "h3", "h2_phase", "h3_phase"):
        assert got[c].dtype == np.float64
        np.testing.assert_array_equal(got[c], df[c].astype(float))
    ends = got["fs_u"].map(lambda a: a is not None)
    assert ends.sum() == 4  # the lowest and the largest force of each sweep
    assert all(a.dtype == np.float64 and a.shape == (NPTS,) for a in got.loc[ends, "fs_r"])
    assert Mc.measurement_groups(got.columns) == ("offset", "harmonics", "force_state")
    assert Mc.measurement_groups(["p_amp", "u_amp", "f_res"]) == ()
    # a DataFrame may hold the snapshots as arrays and NaN / None where there is none
    arr = got.copy()
    arr.loc[~ends, ["fs_u", "fs_v"]] = np.nan
    same = Mc.validate_measured(arr)
    assert same.loc[ends, "fs_v"].map(len).tolist() == [NPTS] * 4
    assert same.loc[~ends, "fs_v"].isna().all()


def test_allowed_columns_name_the_measurements(tmp_path):
    f = write(tmp_path / "m.csv", pd.DataFrame({"p_amp": [1, 2, 3], "u_amp": [1, 2, 3], "f_res": 1, "x": 0}))
    with pytest.raises(Mc.MeasuredInputError) as exc:
        Mc.read_measured(f)
    assert (
        "allowed columns: p_amp [N], u_amp [m], f_res [Hz], sweep (optional: up|down); optional "
        "measurements (each group complete): u_mean [m]; h2 [-], h3 [-], h2_phase [rad], "
        "h3_phase [rad]; fs_u [m], fs_v [m/s], fs_r [N] (space-separated lists)"
    ) in str(exc.value)


def _set(df, row, col, value):
    df = df.copy()
    df.loc[row, col] = value
    return df


def _lists(df, row, fn):
    """``df`` with the snapshot lists of ``row`` replaced by fn(u, v, r) -> (u, v, r) text."""
    u, v, r = (np.array(df.loc[row, c].split(), float) for c in F.FS_COLUMNS)
    df = df.copy()
    for c, a in zip(F.FS_COLUMNS, fn(u, v, r), strict=True):
        df.loc[row, c] = a if isinstance(a, str) else " ".join(map(num, a))
    return df


ALL = ("offset", "harmonics", "force_state")
# name -> (groups of the base plot, mutation of the base DataFrame, message fragment)
BAD = {
    "u_mean_not_a_number": (
        ("offset",),
        lambda d: _set(d, 1, "u_mean", "abc"),
        "column 'u_mean', data row 2 (line 3): 'abc' is not a number; allowed: a finite number [m] "
        "(mean offset of the response) on every row",
    ),
    "u_mean_empty": (
        ("offset",),
        lambda d: _set(d, 3, "u_mean", ""),
        "column 'u_mean', data row 4 (line 5): empty value",
    ),
    "u_mean_nan": (
        ("offset",),
        lambda d: _set(d, 0, "u_mean", "nan"),
        "column 'u_mean', data row 1 (line 2): 'nan' is not finite",
    ),
    "h2_negative": (
        ("harmonics",),
        lambda d: _set(d, 2, "h2", "-0.01"),
        "column 'h2', data row 3 (line 4): -0.01 is not >= 0; allowed: a finite number >= 0 [-] "
        "(2nd harmonic |U2|/|U1|)",
    ),
    "h3_nan": (
        ("harmonics",),
        lambda d: _set(d, 2, "h3", "NaN"),
        "column 'h3', data row 3 (line 4): 'NaN' is not finite",
    ),
    "h2_phase_inf": (
        ("harmonics",),
        lambda d: _set(d, 5, "h2_phase", "inf"),
        "column 'h2_phase', data row 6 (line 7): 'inf' is not finite (NaN or infinite); "
        "allowed: a finite number [rad]",
    ),
    "h3_phase_empty": (
        ("harmonics",),
        lambda d: _set(d, 9, "h3_phase", " "),
        "column 'h3_phase', data row 10 (line 11): empty value",
    ),
    "phase_without_amplitude": (
        (),
        lambda d: d.assign(h2_phase="0.1"),
        "column 'h2_phase' without 'h2', 'h3', 'h3_phase': the harmonics measurement needs all of the "
        "columns h2, h3, h2_phase, h3_phase; allowed columns: p_amp [N]",
    ),
    "amplitudes_without_phases": (
        (),
        lambda d: d.assign(h2="0.1", h3="0.01"),
        "column 'h2' without 'h2_phase', 'h3_phase'",
    ),
    "fs_u_alone": (
        (),
        lambda d: d.assign(fs_u=" ".join(["1"] * 8)),
        "column 'fs_u' without 'fs_v', 'fs_r': the force-state measurement needs all of the "
        "columns fs_u, fs_v, fs_r",
    ),
    "misspelt_measurement": (
        ("offset",),
        lambda d: d.rename(columns={"u_mean": "u_maen"}),
        "unknown column 'u_maen' (did you mean 'u_mean'?)",
    ),
    "misspelt_phase": (
        ("harmonics",),
        lambda d: d.rename(columns={"h2_phase": "h2phase"}),
        "unknown column 'h2phase' (did you mean 'h2_phase'?)",
    ),
    "fs_lengths_differ": (
        ("force_state",),
        lambda d: _lists(d, 0, lambda u, v, r: (u, v[:-1], r)),
        f"column 'fs_v', data row 1 (line 2): {NPTS - 1} values, fs_u has {NPTS}; allowed: 8 or more finite "
        "numbers separated by spaces [m/s] (velocity",
    ),
    "fs_too_short": (
        ("force_state",),
        lambda d: _lists(d, 3, lambda u, v, r: (u[:7], v[:7], r[:7])),
        "column 'fs_u', data row 4 (line 5): 7 values, fewer than 8; allowed: 8 or more finite numbers",
    ),
    "fs_not_a_number": (
        ("force_state",),
        lambda d: _lists(d, 2, lambda u, v, r: (u, v, " ".join(["1", "2", "x"] + ["3"] * 10))),
        "column 'fs_r', data row 3 (line 4): value 3 'x' is not a number; allowed: 8 or more finite numbers "
        "separated by spaces [N] (restoring force p - m a",
    ),
    "fs_nan": (
        ("force_state",),
        lambda d: _lists(d, 2, lambda u, v, r: (np.where(np.arange(len(u)) == 4, np.nan, u), v, r)),
        "column 'fs_u', data row 3 (line 4): value 5 'nan' is not finite",
    ),
    "fs_comma_separated": (
        ("force_state",),
        lambda d: _lists(d, 1, lambda u, v, r: (",".join(map(num, u)), v, r)),
        "column 'fs_u', data row 2 (line 3): value 1 ",
    ),
    "fs_missing_at_lowest": (
        ("force_state",),
        lambda d: _lists(d, 0, lambda u, v, r: ("", "", "")),
        "column 'fs_u', data row 1 (line 2): empty value at the lowest force of sweep 'up'",
    ),
    "fs_missing_at_largest": (
        ("force_state",),
        lambda d: _lists(d, LEVELS + LEVELS - 1, lambda u, v, r: ("", "", "")),
        f"column 'fs_u', data row {2 * LEVELS} (line {2 * LEVELS + 1}): empty value at the largest force of "
        "sweep 'down'",
    ),
    "fs_partial_row": (
        ("force_state",),
        lambda d: _lists(d, 2, lambda u, v, r: (u, "", r)),
        "column 'fs_v', data row 3 (line 4): empty value while fs_u holds a snapshot",
    ),
    "fs_no_motion": (
        ("force_state",),
        lambda d: _lists(d, 2, lambda u, v, r: (np.full_like(u, 1e-3), v, r)),
        "column 'fs_u', data row 3 (line 4): the displacement does not vary over the cycle",
    ),
    "fs_velocity_one_sign": (
        ("force_state",),
        lambda d: _lists(d, 2, lambda u, v, r: (u, np.abs(v) + 1.0, r)),
        "column 'fs_v', data row 3 (line 4): the velocity is not positive at 2 points and "
        "negative at 2 points",
    ),
    "fs_constant_force": (
        ("force_state",),
        lambda d: _lists(d, 2, lambda u, v, r: (u, v, np.ones_like(r))),
        "column 'fs_r', data row 3 (line 4): the snapshot gives no force-state map",
    ),
}


def _bad_file(lin, tmp_path, case):
    groups, mutate, msg = BAD[case]
    return write(tmp_path / "plot.csv", mutate(measured(lin, groups=groups))), msg


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_measurement_read_measured(lin, tmp_path, case):
    f, msg = _bad_file(lin, tmp_path, case)
    with pytest.raises(Mc.MeasuredInputError) as exc:
        Mc.read_measured(f)
    text = str(exc.value)
    assert text.startswith(f"measured plot {f}: ") and "\n" not in text
    assert msg in text


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_measurement_cli_exit_2_writes_nothing(lin, results, tmp_path, monkeypatch, capsys, case):
    work = tmp_path / "work"
    work.mkdir()
    f, msg = _bad_file(lin, work, case)
    monkeypatch.chdir(work)
    before = listing(work)
    for extra in ([], ["--json"]):
        rc = main(["classify", f.name, "--model-dir", str(results / "model"), *extra])
        out, err = capsys.readouterr()
        assert rc == 2 and out == ""
        assert err.startswith("obsstudy: error: measured plot ") and err.count("\n") == 1
        assert msg in err
    assert listing(work) == before


def test_offset_overflow_is_an_input_error(lin, results, capsys, tmp_path):
    df = _set(measured(lin, groups=("offset",)), 2, "u_mean", "1e308")
    msg = "column 'u_mean', data row 3: the offset ratio u_mean / u_amp = 1e+308 / "
    with pytest.raises(Mc.MeasuredInputError, match=re.escape(msg)):
        Mz.measured_features(df)
    f = write(tmp_path / "m.csv", df)
    assert main(["classify", str(f), "--model-dir", str(results / "model")]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and "overflows" in err and "(line 4)" in err


# --------------------------------------------------------------------------
# features are build_features'
# --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "model_id,method,design,groups",
    [
        ("cubic_hardening", "time", "low", ALL),
        ("coulomb_friction", "time", "high", ALL),
        ("cubic_hardening+quadratic_damping", "time", "high", ("force_state",)),
        # 6 of the 8 levels have a root: the valid levels only
        ("cubic_softening", "time", "low", ("offset", "harmonics")),
        ("coulomb_friction", "hb", "low", ("offset",)),
        ("cubic_hardening", "hb", "high", ("offset",)),
    ],
)
@pytest.mark.parametrize("fs_ends_only", [False, True])
def test_features_equal_build_features(lin, tmp_path, model_id, method, design, groups, fs_ends_only):
    one = one_experiment(lin, model_id, method, design)
    ref = F.build_features(one, {"noise": [0.0], "n_levels": [LEVELS]}, seed=0)
    ref = ref.set_index(ref["sweep"].replace("phase_resonance", "curve"))
    df = measured(lin, model_id, method, groups, fs_ends_only, design)
    got = Mz.measured_features(Mc.read_measured(write(tmp_path / "m.csv", df)))
    cols = [k for g in groups for k in techniques.GROUP_FEATURES[g]]
    assert [c for c in got if c.startswith("feat_")] == list(F.FEATURES) + cols
    assert len(got) == len(ref)
    for _, r in got.iterrows():
        e = ref.loc[r["sweep"]]
        assert r["n_levels"] == e["n_valid"] >= (LEVELS if "force_state" in groups else 3)
        for k in list(F.FEATURES) + cols:
            assert np.isfinite(r[k]), k
            assert r[k] == pytest.approx(e[k], rel=1e-9, abs=1e-12), k


def test_snapshots_of_different_lengths(lin):
    """Each snapshot has its own number of points: the features are those of each cycle alone."""
    df = Mc.validate_measured(measured(lin, groups=("force_state",)))
    ref = Mz.measured_features(df)
    longer = df.copy()
    model = M.get_model("cubic_hardening")
    A, w = longer.at[0, "u_amp"], 2 * np.pi * longer.at[0, "f_res"]
    phi = 2 * np.pi * np.arange(2 * NPTS + 3) / (2 * NPTS + 3)
    u, v = A * np.sin(phi), A * w * np.cos(phi)
    cyc = (u, v, model.f_s(u) + model.f_d(v))
    for c, a in zip(F.FS_COLUMNS, cyc, strict=True):
        longer.at[0, c] = a
    got = Mz.measured_features(Mc.validate_measured(longer))
    want = techniques.force_state_features(np.broadcast_to(np.stack(cyc), (1, 2, 3, len(phi))))
    for k in techniques.FORCE_STATE_FEATURES:
        if k.startswith("feat_fs_lo_"):  # the up sweep's lowest level: the new cycle
            assert got.loc[0, k] == pytest.approx(want[k][0], rel=1e-12, abs=1e-15), k
            assert got.loc[0, k] == pytest.approx(ref.loc[0, k], abs=0.02), k  # the same cycle, finer
        else:
            assert got.loc[0, k] == ref.loc[0, k], k
    assert (got.loc[1] == ref.loc[1]).all()  # the down sweep


# --------------------------------------------------------------------------
# choice of the technique and of its classifier
# --------------------------------------------------------------------------


def test_technique_model_dir():
    assert Mz.technique_model_dir("results/model", "plot") == Mz.Path("results/model")
    assert str(Mz.technique_model_dir("results/model", "harmonics")) == "results/techniques/harmonics/model"
    assert str(Mz.technique_model_dir("results/model/", "all")) == "results/techniques/all/model"


@pytest.mark.parametrize(
    "method,groups,technique,measurements",
    [
        ("time", (), "plot", ["plot"]),
        ("time", ("offset",), "offset", ["plot", "offset"]),
        ("time", ("harmonics",), "harmonics", ["plot", "harmonics"]),
        ("time", ("force_state",), "force_state", ["plot", "force_state"]),
        ("time", ALL, "all", ["plot", *ALL]),
        ("hb", (), "plot", ["plot"]),
        ("hb", ("offset",), "offset", ["plot", "offset"]),
    ],
)
def test_technique_follows_the_columns(lin, results, method, groups, technique, measurements):
    model_id = "cubic_hardening"
    res = Mz.classify_measured(measured(lin, model_id, method, groups), results / "model")
    assert res["technique"] == technique and res["measurements"] == measurements
    assert res["method"] == method
    assert res["model_dir"] == str(Mz.technique_model_dir(results / "model", technique))
    assert res["ranking"][0]["model"] == model_id  # a training curve
    text = Mz.format_result(res)
    words = " + ".join(measurements) + (" only" if technique == "plot" else "")
    assert text.splitlines()[0] == f"technique: {technique} ({words}), classifier {res['model_dir']}"
    json.dumps(res)


def test_cli_names_the_technique(lin, results, tmp_path, monkeypatch, capsys):
    f = write(tmp_path / "h.csv", measured(lin, groups=("harmonics",)))
    monkeypatch.chdir(tmp_path)
    before = listing(tmp_path)
    assert main(["classify", f.name, "--model-dir", str(results / "model")]) == 0
    out = capsys.readouterr().out
    d = results / "techniques" / "harmonics" / "model"
    assert f"technique: harmonics (plot + harmonics), classifier {d}\n" in out
    assert main(["classify", f.name, "--model-dir", str(results / "model"), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["technique"] == "harmonics" and res["model_dir"] == str(d)
    assert listing(tmp_path) == before


# (groups, method, message fragment)
NOT_AVAILABLE = {
    "force_state_hb": (
        ("force_state",),
        "both",
        "hb",
        "which the 'hb' classifier does not use: hb has plot, offset only; choose --method time",
    ),
    "offset_hb_paper": (
        ("offset",),
        "both",
        "hb_paper",
        "the measured plot has offset columns (u_mean), which the 'hb_paper' classifier does not use: "
        "hb_paper has plot only; choose --method hb or time, or leave out the column u_mean",
    ),
    "two_groups_not_all": (
        ("offset", "harmonics"),
        "both",
        "time",
        "the measured plot has offset columns (u_mean) and harmonics columns (h2, h3, h2_phase, h3_phase); "
        "the 'time' classifiers see one measurement each (offset, harmonics, force_state) or all of them "
        "(all: offset + harmonics + force_state): add the columns fs_u, fs_v, fs_r or leave out the "
        "columns of all but one measurement",
    ),
}


@pytest.mark.parametrize("case", sorted(NOT_AVAILABLE))
def test_method_without_the_technique(lin, results, tmp_path, capsys, case):
    groups, sweeps, method, msg = NOT_AVAILABLE[case]
    df = measured(lin, groups=groups)
    if sweeps == "up":
        df = df[df["sweep"] == "up"]
    with pytest.raises(Mz.MeasuredInputError) as exc:
        Mz.classify_measured(df, results / "model", method=method)
    assert msg in str(exc.value) and "\n" not in str(exc.value)
    f = write(tmp_path / "m.csv", df)
    assert main(["classify", str(f), "--model-dir", str(results / "model"), "--method", method]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err == f"obsstudy: error: {exc.value}\n"


def test_missing_technique_classifier(lin, results, tmp_path, capsys):
    part = tmp_path / "results"
    for t in ("plot", "offset"):
        src, dst = Mz.technique_model_dir(results / "model", t), Mz.technique_model_dir(part / "model", t)
        dst.mkdir(parents=True)
        for p in src.iterdir():
            (dst / p.name).write_bytes(p.read_bytes())
    f = write(tmp_path / "h.csv", measured(lin, groups=("harmonics",)))
    before = listing(tmp_path)
    with pytest.raises(Mz.MeasuredInputError) as exc:
        Mz.classify_measured(f, part / "model")
    d = part / "techniques" / "harmonics" / "model"
    assert str(exc.value) == (
        f"no classifier for technique 'harmonics': {d} does not exist (technique classifiers are taken "
        f"from DIR/../techniques/<technique>/model beside the plot classifier DIR = {part / 'model'}); "
        f"classifiers found: plot ({part / 'model'}), offset ({part / 'techniques' / 'offset' / 'model'}); "
        "train it with the study (snakemake -j2 results/techniques/harmonics/model) or leave out the "
        "columns h2, h3, h2_phase, h3_phase"
    )
    assert main(["classify", str(f), "--model-dir", str(part / "model")]) == 2
    assert capsys.readouterr().err == f"obsstudy: error: {exc.value}\n"
    # the offset classifier is there; the plot's own too
    assert Mz.classify_measured(measured(lin, groups=("offset",)), part / "model")["technique"] == "offset"
    assert listing(tmp_path) == before


def test_model_dir_of_another_technique(lin, results):
    with pytest.raises(
        Mz.MeasuredInputError, match="is the 'offset' technique's, the measured plot needs the 'plot' one"
    ):
        Mz.classify_measured(measured(lin), results / "techniques" / "offset" / "model")


def test_technique_classifier_without_the_method(lin, tmp_path):
    """A technique classifier trained on hb only: the time plot is refused naming what it has."""
    hb = lin[lin["method"] == "hb"]
    fe = F.build_features(hb, {"noise": [0.0], "n_levels": [4, LEVELS]}, seed=2)
    root = tmp_path / "results"
    for t in ("plot", "offset"):
        C.save_model(
            C.fit_evaluate(fe, CFG, seed=3, technique=t)[1], Mz.technique_model_dir(root / "model", t)
        )
    with pytest.raises(
        Mz.MeasuredInputError, match=r"techniques/offset/model has no 'time' method \(it has: hb\)"
    ):
        Mz.classify_measured(measured(lin, groups=("offset",)), root / "model")


def test_choose_technique():
    assert Mz.choose_technique((), "hb_paper") == "plot"
    assert Mz.choose_technique(("offset",), "hb") == "offset"
    assert Mz.choose_technique(("force_state", "harmonics", "offset"), "time") == "all"
    with pytest.raises(Mz.MeasuredInputError, match="add the columns u_mean"):
        Mz.choose_technique(("force_state", "harmonics"), "time")


# --------------------------------------------------------------------------
# property-based: poisoned measurement cells give a MeasuredInputError or a valid frame
# --------------------------------------------------------------------------

TOKENS = ["nan", "inf", "-1", "0", "", " ", "abc", "1e999", "1", "2.5", "-0.3", "1,2", '"', "１", "\t"]
cell = st.one_of(st.sampled_from(TOKENS), st.text(max_size=4), st.floats().map(repr))
fs_cell = st.one_of(
    st.lists(cell, max_size=20).map(" ".join), st.sampled_from(["", "1 2 3", " ".join(["1"] * 20)])
)


@st.composite
def poisoned(draw, base):
    df = base.copy()
    for _ in range(draw(st.integers(1, 3))):
        row = draw(st.integers(0, len(df) - 1))
        col = draw(st.sampled_from(list(Mc.OPTIONAL_COLUMNS)))
        df.loc[row, col] = draw(fs_cell if col in F.FS_COLUMNS else cell)
    return df


@pytest.fixture(scope="module")
def base(lin):
    return measured(lin, groups=ALL, design="high")


@settings(max_examples=150, deadline=None, database=None, suppress_health_check=list(HealthCheck))
@given(data=st.data())
def test_property_poisoned_measurements(base, data):
    df = data.draw(poisoned(base))
    text = df.to_csv(index=False)
    try:
        got = Mc.read_measured(io.StringIO(text))
    except Mc.MeasuredInputError as exc:
        assert str(exc).startswith("measured plot <buffer>: ") and "\n" not in str(exc)
        return
    assert list(got.columns) == list(base.columns)
    for c in Mc.MEASUREMENT_COLUMNS:
        assert np.isfinite(got[c]).all()
    assert (got[["h2", "h3"]] >= 0).all().all()
    try:
        fe = Mz.measured_features(got)
    except Mc.MeasuredInputError as exc:
        assert "out of range (overflow)" in str(exc)
        return
    assert np.isfinite(fe[list(techniques.all_features())].to_numpy()).all()


def test_auto_takes_the_swept_sine_for_its_measurements(lin, results):
    """A single curve with harmonics: only a swept sine records them, so auto means time."""
    df = measured(lin, groups=("harmonics",))
    df = df[df["sweep"] == "up"]
    res = Mz.classify_measured(df, model_dir=results / "model")
    assert res["method"] == "time"
    assert res["technique"] == "harmonics"
