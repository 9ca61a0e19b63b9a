"""Command line: models listing, simulate into Parquet, and clear input errors."""

import json
import subprocess
import sys

import pandas as pd
import pytest

from obsstudy import io
from obsstudy.cli import main


def run(*args):
    return subprocess.run(
        [sys.executable, "-m", "obsstudy.cli", *args], capture_output=True, text=True, timeout=600
    )


def test_models_lists_every_id_with_units(capsys):
    assert main(["models"]) == 0
    out = capsys.readouterr().out
    assert "cubic_hardening+quadratic_damping  [combination]" in out
    assert "knl     = 7e+06" in out and "N/m^3" in out
    assert main(["models", "--json"]) == 0
    cat = json.loads(capsys.readouterr().out)
    assert len(cat) == 60


def test_docs_models_md_is_generated_from_the_catalogue():
    from pathlib import Path

    from obsstudy.cli import catalogue_markdown

    doc = Path(__file__).resolve().parents[1] / "docs" / "models.md"
    assert doc.read_text() == catalogue_markdown(), "regenerate: obsstudy models --markdown > docs/models.md"


def test_simulate_hb_writes_documented_parquet(tmp_path, capsys):
    out = tmp_path / "hb.parquet"
    rc = main(
        [
            "simulate",
            "--model",
            "cubic_hardening",
            "--param",
            "knl=5e6",
            "--method",
            "hb",
            "--force",
            "0.5",
            "1",
            "2",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    df = pd.read_parquet(out)
    assert list(df.columns) == list(io.COLUMNS)
    assert (df["method"] == "hb").all() and (df["sweep"] == "phase_resonance").all()
    assert list(df["level"]) == [0, 1, 2] and (df["status"] == "ok").all()
    assert json.loads(df["params"][0])["knl"] == 5e6
    assert df["u_amp"].is_monotonic_increasing and df["f_res"].is_monotonic_increasing
    meta = io.read_metadata(out)
    assert "simulate" in meta["command"] and meta["obsstudy_version"]
    printed = capsys.readouterr().out
    assert "phase_resonance" in printed


def test_simulate_time_both_sweeps(tmp_path):
    out = tmp_path / "t.parquet"
    r = run(
        "simulate",
        "--model",
        "linear",
        "--method",
        "time",
        "--force",
        "0.1",
        "0.2",
        "--band",
        "9.5",
        "10.6",
        "--duration",
        "120",
        "--out",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    df = pd.read_parquet(out)
    assert sorted(df["sweep"]) == ["down", "down", "up", "up"]
    assert (df["status"] == "ok").all()
    assert (df["f_start"][df["sweep"] == "up"] == 9.5).all()
    assert (df["duration"] == 120).all()
    # linear: amplitude proportional to force
    up = df[df["sweep"] == "up"].sort_values("level")
    assert up["u_amp"].iloc[1] / up["u_amp"].iloc[0] == pytest.approx(2.0, rel=1e-6)


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--model", "cubic"], "unknown model id 'cubic'"),
        (["--model", "linear", "--param", "kk=3"], "unknown parameter 'kk'; allowed: m, c, k"),
        (["--model", "linear", "--param", "k=abc"], "--param k: value must be a number"),
        (["--model", "linear", "--param", "k"], "--param expects NAME=VALUE"),
        (["--model", "linear", "--param", "m=-1"], "'m' = -1.0 [kg] is outside the allowed range"),
        (["--model", "valanis", "--param", "kappa=1.5"], "'kappa'"),
        (["--model", "linear", "--force", "-1"], "argument --force: must be finite and > 0"),
        (["--model", "linear", "--method", "rk4"], "argument --method: invalid choice"),
        (["--model", "linear", "--method", "time", "--band", "12", "9"], "F_LO must be below F_HI"),
        (["--model", "linear", "--method", "hb", "--duration", "10"], "apply to --method time only"),
        (["--model", "linear", "--out", "x.csv"], "--out must name a .parquet file"),
    ],
)
def test_bad_input_one_line_error_exit_2(tmp_path, args, needle):
    base = {"--method": "hb", "--force": "1", "--out": str(tmp_path / "o.parquet")}
    argv = ["simulate"] + args
    for k, v in base.items():
        if k not in args:
            argv += [k, v]
    r = run(*argv)
    assert r.returncode == 2
    assert needle in r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "o.parquet").exists()


ALLOWED_SETTINGS = "allowed: points_per_cycle, lag, lag_rel, margin_bandwidths"


@pytest.mark.parametrize(
    "sets, needle",
    [
        (
            ["--set", "pointspercycle=48"],
            "--set: unknown sweep setting 'pointspercycle'; " + ALLOWED_SETTINGS,
        ),
        (["--set", "lag"], "--set expects NAME=VALUE, got 'lag'; names: points_per_cycle, lag"),
        (["--set", "lag=fast"], "--set lag: expected a number, got 'fast'"),
        (["--set", "hb_bias=maybe"], "--set hb_bias: expected true or false, got 'maybe'"),
        (["--set", "threads=2.5"], "--set threads: expected an integer or none, got '2.5'"),
        (["--set", "band=9"], "--set band: expected two numbers F_LO,F_HI or none, got '9'"),
        (["--set", "lag_rel=-1"], "sweep setting 'lag_rel' must be a positive number, got -1.0"),
        (["--set", "points_per_cycle=4"], "'points_per_cycle' must be >= 8"),
        (["--set", "duration=5", "--duration", "5"], "--set duration and --duration given"),
    ],
)
def test_set_bad_name_or_value_one_line_exit_2(tmp_path, capsys, sets, needle):
    out = tmp_path / "o.parquet"
    argv = ["simulate", "--model", "linear", "--method", "time", "--force", "1", "--out", str(out)]
    assert main(argv + sets) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("obsstudy: error: ") and needle in err, err
    assert not out.exists()


def test_set_changes_the_sweep(tmp_path):
    """--set points_per_cycle refines the step (dt x 1/2) and moves the result; --set values
    are parsed by the setting's type (band, none, bool) and recorded in the provenance."""
    common = ["simulate", "--model", "cubic_hardening", "--method", "time", "--force", "2", "--sweep", "up"]
    common += [
        "--set",
        "band=9.5,12",
        "--set",
        "duration=60",
        "--set",
        "hb_bias=true",
        "--set",
        "threads=none",
    ]
    a, b = tmp_path / "a.parquet", tmp_path / "b.parquet"
    assert main(common + ["--set", "points_per_cycle=20", "--out", str(a)]) == 0
    assert main(common + ["--set", "points_per_cycle=40", "--out", str(b)]) == 0
    da, db = pd.read_parquet(a), pd.read_parquet(b)
    assert (da["f_start"] == 9.5).all() and (da["f_end"] == 12.0).all() and (da["duration"] == 60).all()
    assert db["dt"].iloc[0] / da["dt"].iloc[0] == pytest.approx(0.5, rel=1e-12)
    assert db["u_amp"].iloc[0] != da["u_amp"].iloc[0]
    assert db["u_amp"].iloc[0] == pytest.approx(
        da["u_amp"].iloc[0], rel=0.02
    )  # a refinement, not a new answer
    meta = io.read_metadata(b)
    assert "points_per_cycle=40" in meta["command"]
    assert '"points_per_cycle": 40.0' in meta["settings"]
